"""Types of the command line's numeric options, shared by every command (standard library only).

Each turns the text of an option into its value or raises ``argparse.ArgumentTypeError``
with what is allowed, which the parser prints as one line (exit 2).
"""

from __future__ import annotations

import argparse
import math


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number > 0, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number > 0, got {text!r}")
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


def finite_positive(what: str, scale: float = 1.0):
    """The type of an option taking a finite number > 0 (``what`` names it in the error), times ``scale``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"expected {what} > 0, got {text!r}")
        return value * scale

    return parse


positive_float = finite_positive("a finite number")
"""A finite number > 0."""
