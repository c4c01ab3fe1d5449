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
from typing import Iterator

import mujoco
import numba
from numba import types


@numba.cfunc(types.void(types.voidptr), cache=True)
def _ignore(message):  # pragma: no cover - called from C
    return


def _slot() -> ctypes.c_void_p | None:
    """The library's ``mju_user_warning`` pointer, or None where it cannot be found."""
    here = os.path.dirname(mujoco.__file__)
    for path in sorted(glob.glob(os.path.join(here, "libmujoco*"))) + sorted(
        glob.glob(os.path.join(here, "mujoco*.dll"))
    ):
        try:
            return ctypes.c_void_p.in_dll(ctypes.CDLL(path), "mju_user_warning")
        except (OSError, ValueError):
            continue
    return None


_SLOT = _slot()


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """MuJoCo's warning handler is a no-op inside the block (nesting is fine)."""
    if _SLOT is None:
        yield
        return
    previous = _SLOT.value
    _SLOT.value = _ignore.address
    try:
        yield
    finally:
        _SLOT.value = previous
