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

import importlib

from heli_mj import _startup

if _startup.is_command():  # `heli-mj …`: a Ctrl-C while it starts is one line, not a traceback
    _startup.install()
# Nothing heavy is imported here: ``import heli_mj`` (and so ``heli-mj --help``) costs about what numpy's
# import does. Each public name is imported from its module on first use (PEP 562), and MuJoCo, wherever
# it is first imported, goes through :mod:`heli_mj._mujoco_gl` (whatever ``MUJOCO_GL`` says).
from heli_mj import _mujoco_gl
from heli_mj.errors import (
    HeliMjError,
    InputError,
    MissingDependency,
    MissingFileError,
    ModelFileError,
    ParameterError,
    ScenarioError,
)

_mujoco_gl.install()

_LAZY = {
    "AnalyticModel": "heli_mj.analytic",
    "Controller": "heli_mj.controllers",
    "Gains": "heli_mj.controllers",
    "make_controller": "heli_mj.controllers",
    "linearize": "heli_mj.linear_model",
    "METRICS": "heli_mj.metrics",
    "Metric": "heli_mj.metrics",
    "MODES": "heli_mj.model",
    "default_mjcf": "heli_mj.model",
    "load_model": "heli_mj.model",
    "nominal_params": "heli_mj.model",
    "scene_mjcf": "heli_mj.model",
    "HeliParams": "heli_mj.model",
    "torque_matrix": "heli_mj.model",
    "PLANTS": "heli_mj.plant",
    "AnalyticPlant": "heli_mj.plant",
    "MujocoPlant": "heli_mj.plant",
    "Plant": "heli_mj.plant",
    "RunResult": "heli_mj.runner",
    "Status": "heli_mj.runner",
    "run": "heli_mj.runner",
    "ResolvedScenario": "heli_mj.scenario",
    "Scenario": "heli_mj.scenario",
    "resolve": "heli_mj.scenario",
    "load_scenario": ("heli_mj.scenario", "load"),
}


def __getattr__(name: str):
    target = _LAZY.get(name)
    if target is None:
        raise AttributeError(f"module 'heli_mj' has no attribute {name!r}")
    module, attr = target if isinstance(target, tuple) else (target, name)
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value  # once: later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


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
