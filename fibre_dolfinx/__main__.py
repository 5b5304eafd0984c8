"""python3 -m fibre_dolfinx run SCENE.toml (and the `fibre-dolfinx` command)."""

import os
import signal
import sys


def _starting(signal_number: int, frame) -> None:
    """SIGINT or SIGTERM while Python imports dolfinx (seconds on a loaded machine), before
    the command line installs its own handlers: one line, 128 + the signal, at once."""
    if os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMIX_RANK", "0")) == "0":
        print(f"fibre-dolfinx: interrupted by {signal.Signals(signal_number).name} while "
              "starting: nothing was solved or written", file=sys.stderr, flush=True)
    os._exit(128 + signal_number)


def run() -> int:
    """The command line, with the signals handled from its first instruction."""
    previous = {handled: signal.signal(handled, _starting)
                for handled in (signal.SIGINT, signal.SIGTERM)}
    from . import cli
    for handled, handler in previous.items():      # `run` and `check` install their own
        signal.signal(handled, handler)
    status = cli.main()
    if cli.EXIT_AT_ONCE:                           # stopped in set-up: no teardown
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


if __name__ == "__main__":
    sys.exit(run())
