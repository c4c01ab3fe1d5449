"""Types of the command line's option values, shared by every command (standard library only).

Each turns the text of an option into its value or raises ``argparse.ArgumentTypeError``
with what is allowed, which the parser prints as one line (exit 2). One parser per kind of
value: every command's durations are :func:`seconds`, its delays and timeouts in ms
:func:`milliseconds`, its rates :func:`hertz`, its seeds :func:`seed`.
"""

from __future__ import annotations

import argparse
import math


def positive_int(text: str) -> int:
    """A whole number > 0 (a count: particles, iterations, environments, pixels)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number > 0, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number > 0, got {text!r}")
    return value


def threads(text: str) -> int:
    """A thread count: a whole number >= 0, 0 meaning every CPU."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0 (0: every CPU), got {text!r}")
    return value


def seed(text: str) -> int:
    """A seed every generator heli-mj seeds takes (numpy's legacy one included): a whole number in [0, 2**32)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"expected a whole number from 0 to {2**32 - 1}, got {text!r}")
    return value


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def finite_positive(what: str, scale: float = 1.0):
    """The type of an option taking a finite number > 0 (``what`` names it in the error), times ``scale``."""

    def parse(text: str) -> float:
        value = _number(text)
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"expected {what} > 0, got {text!r}")
        return value * scale

    return parse


positive_float = finite_positive("a finite number")
"""A finite number > 0."""


def seconds(text: str) -> float:
    """A duration in seconds (``--duration S``, ``--connect-timeout S``): a finite number > 0, in s, returned in s."""
    value = _number(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0 s, got {text!r}")
    return value


def milliseconds(text: str) -> float:
    """A delay or timeout in milliseconds (``--latency MS``, ``--watchdog MS``, ``--link-timeout MS``): a finite
    number >= 0, in ms (0: none, or off, where the option says so), returned in seconds.

    An option for which 0 means nothing (``hil --link-timeout``) is refused by the object it configures.
    """
    value = _number(text)
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0 ms, got {text!r}")
    return value / 1000.0


def spin(text: str) -> float:
    """``hil --spin MS|all``: ms of each wait spun rather than slept, a finite number >= 0, or ``all`` (the whole
    wait); returned in seconds (``all``: ``math.inf``)."""
    if text.strip().lower() == "all":
        return math.inf
    try:
        return milliseconds(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0 ms or 'all', got {text!r}") from None


hertz = finite_positive("a rate in Hz")
"""A rate in Hz (``--rate HZ``): a finite number > 0, in Hz."""


def encoder_counts(text: str) -> tuple[int, int]:
    """Encoder counts per revolution: one whole number >= 0 for both encoders, or two, ``pitch,yaw`` (0: none)."""
    try:
        vals = [int(t) for t in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (1, 2) or any(not 0 <= v <= 2**53 for v in vals):
        raise argparse.ArgumentTypeError(
            f"expected a whole number >= 0 or two, pitch,yaw (e.g. 2048,4096; 0: none), got {text!r}"
        )
    return (vals[0], vals[0]) if len(vals) == 1 else (vals[0], vals[1])
