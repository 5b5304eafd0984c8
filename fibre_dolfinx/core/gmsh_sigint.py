"""gmsh's hold on SIGINT, released (no FE stack here: the geometry floor uses it too).

gmsh 4.8's Python module sets SIGINT to its default action when it is imported and puts the
handler of that moment back at every ``gmsh.finalize()``: a handler installed in between (a
run's, which must stop cleanly) would be replaced by an old one, and until then a Ctrl-C would
kill the process (docs/dolfinx-0.5.2.md).
"""

from __future__ import annotations

import contextlib
import signal
import sys


def keep_sigint_from_gmsh() -> None:
    """Put the SIGINT handler back that gmsh's import replaced, and let gmsh.finalize() leave
    SIGINT alone from now on (nothing to do if gmsh is not imported)."""
    module = sys.modules.get("gmsh")
    if module is None or getattr(module, "oldsig", None) is None:
        return
    with contextlib.suppress(ValueError):   # not the main thread: nothing was changed there
        signal.signal(signal.SIGINT, module.oldsig)
    module.oldsig = None
