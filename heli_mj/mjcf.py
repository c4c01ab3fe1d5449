"""Loading a rig's MJCF (``thrust`` and ``ideal`` modes): its home is :mod:`heli_mj.model`.

This module keeps the names it had (``from heli_mj.mjcf import load_model``);
:mod:`heli_mj.model` holds them with the reading and writing of the parameters, in one place.
"""

from __future__ import annotations

from heli_mj.model import (
    MODES,
    Mode,
    default_mjcf,
    load_model,
    load_spec,
    mjcf_digest,
    mjcf_dir,
    model_timestep,
    nominal_params,
    nose_position,
    scene_mjcf,
)

__all__ = [
    "MODES",
    "Mode",
    "default_mjcf",
    "load_model",
    "load_spec",
    "mjcf_digest",
    "mjcf_dir",
    "model_timestep",
    "nominal_params",
    "nose_position",
    "scene_mjcf",
]
