"""The boundary around a user's controller code: its output, its errors and its exits.

Built-in controllers are heli-mj's code; a controller given as ``module:Class``,
``file.py:Class`` or an installed plug-in is the user's. Every place heli-mj runs
user code — importing its module, building it, running it in the runner's loop —
goes through :func:`boundary`:

* an exception raised in the user's code becomes one :class:`UserCodeError` that
  names the controller, the exception and the user's file and line (the command
  line prints it on one line and exits 2: it is the controller's fault, not a
  heli-mj bug); an error raised in heli-mj's own code passes unchanged;
* ``sys.exit()`` inside user code is an error of the same kind: a half-finished
  run never ends with the exit code the controller chose;
* while a command owns stdout (``heli-mj … --json``), the user's prints go to
  :data:`stdout` (the command line sets it to stderr); from Python nothing is
  redirected.

Only the standard library is imported here: the command line uses it before
anything heavy is loaded.
"""

from __future__ import annotations

import contextlib
import os
import sys
import traceback
from typing import IO, Iterator

from heli_mj.errors import HeliMjError, UserCodeError

stdout: IO | None = None
"""Where a user's code prints while a command runs (None: wherever it would, as from Python)."""

def is_users(cls) -> bool:
    """Whether ``cls`` is defined outside heli-mj (a user's controller or plug-in)."""
    module = getattr(cls, "__module__", "") or ""
    return not (module == "heli_mj" or module.startswith("heli_mj."))


def _user_frame(tb, files: set[str]):
    """The innermost frame of ``tb`` in one of ``files``: ``(file, line, function)``, or None."""
    found = None
    for frame in traceback.extract_tb(tb):
        if os.path.abspath(frame.filename) in files:
            found = (frame.filename, frame.lineno, frame.name)
    return found


def _files(cls) -> set[str]:
    """The source files of ``cls`` and of the classes it derives from outside heli-mj."""
    out = set()
    for klass in getattr(cls, "__mro__", (cls,)):
        module = sys.modules.get(getattr(klass, "__module__", ""), None)
        path = getattr(module, "__file__", None)
        if path and is_users(klass):
            out.add(os.path.abspath(path))
    return out


@contextlib.contextmanager
def boundary(cls, label: str | None = None, files: set[str] | None = None) -> Iterator[None]:
    """Run the block as the user's code of controller ``cls`` (see the module docstring).

    ``files`` names the user's source files directly (importing a module, before
    its class exists); a built-in ``cls`` (and no ``files``) runs the block as it is.
    """
    files = _files(cls) if files is None else {os.path.abspath(f) for f in files}
    if not files:
        yield
        return
    label = label or _label(cls)
    redirect = contextlib.redirect_stdout(stdout) if stdout is not None else contextlib.nullcontext()
    try:
        with redirect:
            yield
    except HeliMjError:
        raise
    except (SystemExit, Exception) as exc:
        where = _user_frame(exc.__traceback__, files)
        if where is None:
            raise
        if isinstance(exc, SystemExit):
            what = f"called sys.exit({exc.code!r}) ({_at(where)}); a controller returns its volts"
        else:
            text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            what = f"raised {type(exc).__name__}: {text} ({_at(where)})"
        raise UserCodeError(f"controller {label} {what}") from None


def _label(cls) -> str:
    """``file.py:Class`` for a class from a file given by path, ``module:Class`` otherwise."""
    module = getattr(cls, "__module__", "?")
    path = getattr(sys.modules.get(module), "__file__", None)
    if module.startswith("heli_mj_user_") and path:  # controllers/__init__.py's name for a file.py:Class module
        module = os.path.basename(path)
    return f"{module}:{getattr(cls, '__qualname__', cls)}"


def _at(where) -> str:
    file, line, func = where
    return f"{file}, line {line}, in {func}"
