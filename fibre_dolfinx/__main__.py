"""python3 -m fibre_dolfinx run SCENE.toml (and the `fibre-dolfinx` command).

Importing dolfinx takes seconds on a loaded machine, before the command line can install its
own signal handlers: the handlers below cover that time (one line, 128 + the signal, at once),
so they are installed before the package's command line is imported."""

import os
import signal
import sys


def _starting(signal_number: int, frame) -> None:
    """SIGINT or SIGTERM while Python imports the stack: nothing has started yet."""
    if os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMIX_RANK", "0")) == "0":
        print(f"fibre-dolfinx: interrupted by {signal.Signals(signal_number).name} while "
              "starting: no step was solved or written", file=sys.stderr, flush=True)
    os._exit(128 + signal_number)


_PREVIOUS = {handled: signal.signal(handled, _starting)
             for handled in (signal.SIGINT, signal.SIGTERM)}

from . import cli  # noqa: E402  (after the handlers, on purpose)


def run() -> int:
    """The command line; `run` and `check` install their own handlers."""
    for handled, handler in _PREVIOUS.items():
        signal.signal(handled, handler)
    status = cli.main()
    if cli.EXIT_AT_ONCE:                           # stopped in set-up: no teardown
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


if __name__ == "__main__":
    sys.exit(run())
