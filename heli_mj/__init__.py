"""heli-mj: MuJoCo testbed for the 2-DOF laboratory helicopter.

Main entry points:

* :func:`heli_mj.load_model` — compile the MJCF (``thrust`` or ``ideal`` mode);
* :class:`heli_mj.HeliParams` — Table 5-1 parameters, read from the model;
* :class:`heli_mj.AnalyticModel` — the thesis' Euler–Lagrange model, batched;
* :class:`heli_mj.MujocoPlant` — N MuJoCo helicopters stepped together.
"""

from heli_mj.analytic import AnalyticModel
from heli_mj.errors import HeliMjError, InputError, ModelFileError, ParameterError
from heli_mj.mjcf import MODES, default_mjcf, load_model, nominal_params, scene_mjcf
from heli_mj.params import HeliParams, torque_matrix
from heli_mj.plant import MujocoPlant

__all__ = [
    "AnalyticModel",
    "HeliMjError",
    "HeliParams",
    "InputError",
    "MODES",
    "ModelFileError",
    "MujocoPlant",
    "ParameterError",
    "default_mjcf",
    "load_model",
    "nominal_params",
    "scene_mjcf",
    "torque_matrix",
]
__version__ = "0.1.0"
