"""The command line's first moments: a Ctrl-C or SIGTERM before ``heli_mj.cli.main`` runs ends quietly.

Python turns Ctrl-C into a ``KeyboardInterrupt`` wherever it lands; during the
imports that precede ``main`` (the package, the interpreter's own modules) no
handler of ours is there to catch it, and Python prints a traceback. When this
process is the ``heli-mj`` command (its console script, or ``python -m
heli_mj.cli``), :func:`install` sets both signals to print the command's one line
and exit at once (130 or 143): nothing has been written yet. ``main`` then
takes the signals over for the command itself. A library import of heli_mj
changes nothing.
"""

from __future__ import annotations

import _signal  # the C module: `signal`'s own import (its enums) would widen the window this closes
import os
import sys


def is_command() -> bool:
    """Whether this process is the ``heli-mj`` command line."""
    argv0 = os.path.basename(sys.argv[0]) if sys.argv else ""
    orig = getattr(sys, "orig_argv", [])
    return argv0 in ("heli-mj", "heli-mj.exe") or orig[1:3] == ["-m", "heli_mj.cli"]


def _quit(signum, frame) -> None:  # pragma: no cover - a signal during start-up
    word, code = ("terminated", 143) if signum == _signal.SIGTERM else ("interrupted", 130)
    os.write(2, f"heli-mj: {word}\n".encode())
    os._exit(code)


def install() -> None:
    """Quiet start-up signals for the command line (main thread only; a no-op anywhere else)."""
    try:
        _signal.signal(_signal.SIGINT, _quit)
        _signal.signal(_signal.SIGTERM, _quit)
    except ValueError:  # not the main thread
        pass
