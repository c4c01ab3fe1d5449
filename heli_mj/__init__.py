"""heli-mj: MuJoCo testbed for the 2-DOF laboratory helicopter.

The path a user takes — scenario → controller → run → result::

    import heli_mj

    scenario = heli_mj.load_scenario("thesis_sine")           # a preset or a TOML file
    controller = heli_mj.make_controller("fsmc", scenario=scenario)
    result = heli_mj.run(scenario, controller, n=1)           # a RunResult
    print(result.env_metrics(0)["iae"])

Models and plants:

* :func:`load_model` — compile the MJCF (``thrust`` or ``ideal`` mode);
* :class:`HeliParams` — Table 5-1 parameters, read from the model;
* :class:`AnalyticModel` — the thesis' Euler–Lagrange model, batched;
* :class:`Plant` — the contract of :class:`MujocoPlant` (N MuJoCo helicopters
  stepped together) and :class:`AnalyticPlant` (the analytic model, RK4).

Subpackages: :mod:`heli_mj.controllers` (control laws, fuzzy engine),
:mod:`heli_mj.tuning` (PSO, DE); modules :mod:`heli_mj.scenario`,
:mod:`heli_mj.runner`, :mod:`heli_mj.metrics`, :mod:`heli_mj.io`,
:mod:`heli_mj.montecarlo`, :mod:`heli_mj.validate`, :mod:`heli_mj.cli`.
"""

from heli_mj import _mujoco_gl  # noqa: F401  (first: MuJoCo imports whatever MUJOCO_GL says)
from heli_mj.analytic import AnalyticModel
from heli_mj.controllers import Controller, Gains, make_controller
from heli_mj.errors import (
    HeliMjError,
    InputError,
    MissingDependency,
    MissingFileError,
    ModelFileError,
    ParameterError,
    ScenarioError,
)
from heli_mj.linear_model import linearize
from heli_mj.metrics import METRICS, Metric
from heli_mj.mjcf import MODES, default_mjcf, load_model, nominal_params, scene_mjcf
from heli_mj.params import HeliParams, torque_matrix
from heli_mj.plant import PLANTS, AnalyticPlant, MujocoPlant, Plant
from heli_mj.runner import RunResult, Status, run
from heli_mj.scenario import ResolvedScenario, Scenario, resolve
from heli_mj.scenario import load as load_scenario

__all__ = [
    "METRICS",
    "MODES",
    "PLANTS",
    "AnalyticModel",
    "AnalyticPlant",
    "Controller",
    "Gains",
    "HeliMjError",
    "HeliParams",
    "InputError",
    "Metric",
    "MissingDependency",
    "MissingFileError",
    "ModelFileError",
    "MujocoPlant",
    "ParameterError",
    "Plant",
    "ResolvedScenario",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "Status",
    "default_mjcf",
    "load_model",
    "linearize",
    "load_scenario",
    "make_controller",
    "nominal_params",
    "resolve",
    "run",
    "scene_mjcf",
    "torque_matrix",
]
__version__ = "0.1.0"

# Gymnasium: heli_mj/Heli2DOF-v0 is registered as soon as gymnasium is imported, without importing it here.
from heli_mj import _gym_hook  # noqa: E402

_gym_hook.install()
