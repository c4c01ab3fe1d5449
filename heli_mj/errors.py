"""The project's exceptions: each message names what was wrong and what is allowed."""

from __future__ import annotations


class HeliMjError(ValueError):
    """Base class of every error heli-mj raises on bad input."""


class ModelFileError(HeliMjError):
    """An MJCF file is missing, malformed, or lacks an element heli-mj needs."""


class ParameterError(HeliMjError):
    """A physical parameter is non-finite or non-physical."""


class InputError(HeliMjError):
    """An array argument has the wrong shape or holds NaN/inf."""
