"""The thesis record and the reading and writing of a rig's parameters: their home is :mod:`heli_mj.model`.

This module keeps the names it had (``from heli_mj.params import HeliParams``);
:mod:`heli_mj.model` holds them with the loading of the MJCF, in one place.
"""

from __future__ import annotations

from heli_mj.model import (
    ACTUATORS,
    BEAM_BODY,
    PITCH,
    ROTOR_SITES,
    YAW,
    YAW_BODY,
    FieldWrite,
    HeliParams,
    apply_params,
    model_ids,
    model_record,
    param_writes,
    torque_matrix,
    v_max,
    with_limits,
)

__all__ = [
    "ACTUATORS",
    "BEAM_BODY",
    "PITCH",
    "ROTOR_SITES",
    "YAW",
    "YAW_BODY",
    "FieldWrite",
    "HeliParams",
    "apply_params",
    "model_ids",
    "model_record",
    "param_writes",
    "torque_matrix",
    "v_max",
    "with_limits",
]
