"""SIGINT and SIGTERM while heli-mj works: one home for how a command and a real-time loop take them.

* :class:`SignalFlag` — for a loop that owns the clock (``heli-mj hil``, ``heli-mj emulate``), used as
  ``with SignalFlag() as signals:``: a signal only sets :attr:`SignalFlag.got`, which the loop reads each
  tick, so no exception lands in the middle of a write to the rig; the loop then stops the way it always
  stops (0 V, disarmed).
* :func:`terminating` — for a command's whole run: SIGTERM raises :class:`~heli_mj.errors.Terminated` and
  Ctrl-C ``KeyboardInterrupt``, which ``heli_mj.cli.main`` turns into its one line and exit 143 / 130.

Both install their handlers in the main thread only (Python allows no other), and restore the previous
handlers on the way out. Before either, :mod:`heli_mj._startup` covers the command's first moments.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

from heli_mj.errors import Terminated

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


class SignalFlag:
    """A context in which SIGINT and SIGTERM set :attr:`got` (the signal's number) instead of interrupting.

    Outside the main thread it installs nothing, and :attr:`got` stays None.
    """

    def __init__(self) -> None:
        self.got: int | None = None
        self._old: dict = {}

    def __enter__(self) -> "SignalFlag":
        if _main_thread():
            for s in SIGNALS:
                self._old[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.got = signum

    @property
    def name(self) -> str | None:
        """The name of the signal got (``SIGINT``, ``SIGTERM``), or None."""
        return None if self.got is None else signal.Signals(self.got).name

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()


@contextlib.contextmanager
def terminating():
    """SIGTERM raises :class:`~heli_mj.errors.Terminated` in the main thread for the context's duration, and
    Ctrl-C ``KeyboardInterrupt`` (the previous handlers are restored after); elsewhere (a thread) nothing
    changes."""
    if not _main_thread():
        yield
        return

    def terminate(signum, frame):
        raise Terminated()

    alarm: dict = {"previous": None, "kind": None}  # the re-raise's SIGALRM: the handler it replaced, what it raises

    def install_again() -> None:
        if alarm["previous"] is None:
            old = signal.signal(signal.SIGALRM, again)
            alarm["previous"] = signal.SIG_DFL if old is None else old  # None: a handler not set from Python

    def again(signum, frame):
        kind, alarm["kind"] = alarm["kind"], None
        signal.signal(signal.SIGALRM, alarm["previous"])
        alarm["previous"] = None
        raise kind()

    def unraisable(info) -> None:
        # a Ctrl-C or SIGTERM that lands in a callback from C (numba's compiler, an import lock) would be printed
        # as "Exception ignored …" and lost: it is raised again a millisecond later, outside the callback, in the
        # main thread's own flow, where main() ends with it (or at the context's end, whichever comes first)
        if isinstance(info.exc_value, KeyboardInterrupt):
            alarm["kind"] = type(info.exc_value)
            install_again()
            signal.setitimer(signal.ITIMER_REAL, 0.001)
            return
        previous_hook(info)

    previous = signal.signal(signal.SIGTERM, terminate)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C: KeyboardInterrupt from now on
    previous_hook, sys.unraisablehook = sys.unraisablehook, unraisable
    finished = False
    try:
        yield
        finished = True
    finally:
        try:
            if alarm["previous"] is not None:  # the re-raise not yet done: the timer off, the caller's handler back
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, alarm["previous"])
            pending = alarm["kind"]
        finally:
            sys.unraisablehook = previous_hook
            signal.signal(signal.SIGTERM, previous)
            signal.signal(signal.SIGINT, previous_int)
        if finished and pending is not None:
            raise pending()
