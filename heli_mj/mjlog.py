"""MuJoCo's warnings while heli-mj steps: counted, never printed or written to ``MUJOCO_LOG.TXT``.

MuJoCo counts each warning in ``MjData.warning`` and, the first time, hands its
text to the handler ``mju_user_warning``; when none is set it prints the text
and appends it to ``MUJOCO_LOG.TXT`` in the working directory. :func:`quiet`
sets that handler, for the duration of a run, to a compiled no-op (a numba
``cfunc``: it takes no GIL, so ``mujoco.batch`` threads may call it) and
restores the previous one afterwards. The counters still count, and the runner
reads them to mark an environment diverged ("MuJoCo reported an unstable
simulation"). Nothing else of the process's MuJoCo set-up is touched.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
import threading
from typing import Iterator

import mujoco
import numba
from numba import types


@numba.cfunc(types.void(types.voidptr), cache=True)
def _ignore(message):  # pragma: no cover - called from C
    return


def library_symbol(find):
    """``find(lib)`` for the MuJoCo shared library the ``mujoco`` package loaded, or None where it cannot be found.

    ``find`` returns what it looks up in the ``ctypes.CDLL`` (a symbol's
    address or an exported variable) and may raise ``OSError``,
    ``ValueError`` or ``AttributeError`` for a library that lacks it.
    """
    here = os.path.dirname(mujoco.__file__)
    for path in sorted(glob.glob(os.path.join(here, "libmujoco*"))) + sorted(
        glob.glob(os.path.join(here, "mujoco*.dll"))
    ):
        try:
            return find(ctypes.CDLL(path))
        except (OSError, ValueError, AttributeError):
            continue
    return None


def _slot() -> ctypes.c_void_p | None:
    """The library's ``mju_user_warning`` pointer, or None where it cannot be found."""
    return library_symbol(lambda lib: ctypes.c_void_p.in_dll(lib, "mju_user_warning"))


_SLOT = _slot()


_LOCK = threading.Lock()
_DEPTH = 0  # blocks open in any thread
_PREVIOUS: int | None = None  # the handler before the first of them


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """MuJoCo's warning handler is a no-op inside the block.

    Blocks may nest and overlap across threads (runs on several threads at
    once, a Dask worker's threads): the handler is set when the first block
    opens and the previous one restored when the last closes.
    """
    global _DEPTH, _PREVIOUS
    if _SLOT is None:
        yield
        return
    with _LOCK:
        if _DEPTH == 0:
            _PREVIOUS = _SLOT.value
            _SLOT.value = _ignore.address
        _DEPTH += 1
    try:
        yield
    finally:
        with _LOCK:
            _DEPTH -= 1
            if _DEPTH == 0:
                _SLOT.value = _PREVIOUS
                _PREVIOUS = None
