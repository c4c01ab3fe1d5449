"""The project's exceptions, all in one place.

Every error heli-mj raises on bad input is a :class:`HeliMjError`, and also
derives from the standard exception of its meaning, so code that does not know
heli-mj can still catch it:

==========================  =========================  ==========================================
class                       also a                     raised for
==========================  =========================  ==========================================
:class:`InputError`         ``ValueError``             an array of the wrong shape or with NaN/inf
:class:`ParameterError`     ``ValueError``             a non-finite or non-physical parameter
:class:`ModelFileError`     ``ValueError``             a malformed MJCF or one lacking a named element
:class:`ScenarioError`      ``ValueError``             a scenario field that is missing, unknown or invalid
:class:`SensorError`        ``ValueError``             invalid sensor settings
:class:`GainError`          ``ValueError``             gains that are not finite, negative or of the wrong length
:class:`FuzzyError`         ``ValueError``             a malformed fuzzy system or ``.fis`` file
:class:`TuningError`        ``ValueError``             bad tuning settings or checkpoint
:class:`CampaignError`      ``ValueError``             bad Monte-Carlo settings
:class:`SpecError`          ``ValueError``             a malformed ``heli-mj check`` spec
:class:`MissingFileError`   ``FileNotFoundError``      a file named by the user that does not exist
:class:`MissingDependency`  ``ImportError``            an optional dependency that is not installed
:class:`RenderUnavailable`  ``RuntimeError``           no headless OpenGL for ``heli-mj render``
:class:`UserCodeError`      ``RuntimeError``           a user's controller that raised, exited or failed
:class:`Terminated`         ``KeyboardInterrupt``      SIGTERM, as the command line turns it into an exception
==========================  =========================  ==========================================

Each message names what was wrong and what is allowed.
"""

from __future__ import annotations


class HeliMjError(Exception):
    """Base class of every error heli-mj raises on bad input or a missing resource."""


class InputError(HeliMjError, ValueError):
    """An argument with the wrong shape, type or a NaN/inf entry."""


class ParameterError(InputError):
    """A physical parameter is non-finite or non-physical."""


class ModelFileError(InputError):
    """An MJCF file is malformed or lacks an element heli-mj needs."""


class ScenarioError(InputError):
    """A scenario file or preset with a missing, unknown or invalid field."""


class SensorError(InputError):
    """Invalid sensor settings."""


class GainError(InputError):
    """Gains that are not finite, negative, or of the wrong length."""


class FuzzyError(InputError):
    """A malformed fuzzy system or fuzzy-system file."""


class TuningError(InputError):
    """Bad tuning configuration or checkpoint."""


class CampaignError(InputError):
    """Bad Monte-Carlo campaign settings."""


class MissingFileError(HeliMjError, FileNotFoundError):
    """A file the user named does not exist."""


class MissingDependency(HeliMjError, ImportError):
    """An optional dependency is not installed; the message says which extra to install."""


class RenderUnavailable(HeliMjError, RuntimeError):
    """No headless OpenGL backend (or no video encoder) for rendering."""


class SpecError(InputError):
    """An acceptance spec (``heli-mj check``) with an unknown key, metric or controller, or a malformed bound."""


class UserCodeError(HeliMjError, RuntimeError):
    """A user's controller (``--controller file.py:Class``) raised, or called ``sys.exit``: its file and line."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, ``timeout``, a scheduler ending a job) while ``heli-mj`` runs: handled as Ctrl-C is,
    so every checkpoint and atomic write is left as an interrupt leaves it; exit 143."""
