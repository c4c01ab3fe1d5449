"""Controllers for the 2-DOF helicopter, vectorised over N environments.

Installed as ``heli_mj.controllers``. :func:`make_controller` builds one by
its CLI name: ``smc``, ``bl-smc``, ``sta``, ``fsmc``, ``pid``, ``lqr``
(:data:`NAMES`); each class carries its own facts (gain record, default tuning
bounds, positivity, signals), see :class:`~heli_mj.controllers.base.Controller`.
"""

from __future__ import annotations

from heli_mj.controllers.base import Controller, GainError, Gains
from heli_mj.controllers.linear import LQR, PID, LQRGains, PIDGains
from heli_mj.controllers.smc import (
    SMC,
    BoundaryLayerGains,
    BoundaryLayerSMC,
    FuzzySMC,
    FuzzySMCGains,
    SMCGains,
    SuperTwistingGains,
    SuperTwistingSMC,
)

REGISTRY: dict[str, type[Controller]] = {
    cls.name: cls for cls in (SMC, BoundaryLayerSMC, SuperTwistingSMC, FuzzySMC, PID, LQR)
}
NAMES: tuple[str, ...] = tuple(REGISTRY)


def get(name: str) -> type[Controller]:
    """The controller class registered under ``name``."""
    if name not in REGISTRY:
        raise GainError(f"unknown controller {name!r}; allowed: {', '.join(NAMES)}")
    return REGISTRY[name]


def make_controller(name: str, gains=None, *, scenario=None, **options) -> Controller:
    """Build controller ``name``.

    Args:
      name: one of :data:`NAMES`.
      gains: a gain record, a sequence of records (one per environment), or None for the defaults.
      scenario: a :class:`~heli_mj.scenario.Scenario` or
        :class:`~heli_mj.scenario.ResolvedScenario`: the controller's control
        period and nominal model (with the scenario's voltage limits) come from
        it. Without it: the MJCF's nominal model and a 1 ms period.
      options: class-specific keyword options (``fuzzy_width=`` …, ``yaw_projection=``).
    """
    cls = get(name)
    if scenario is not None:
        from heli_mj.scenario import resolve

        setup = resolve(scenario)
        options.setdefault("nominal", setup.nominal)
        options.setdefault("dt", setup.control_dt)
    return cls(gains, **options)


__all__ = [
    "LQR",
    "NAMES",
    "PID",
    "REGISTRY",
    "SMC",
    "BoundaryLayerGains",
    "BoundaryLayerSMC",
    "Controller",
    "FuzzySMC",
    "FuzzySMCGains",
    "GainError",
    "Gains",
    "LQRGains",
    "PIDGains",
    "SMCGains",
    "SuperTwistingGains",
    "SuperTwistingSMC",
    "get",
    "make_controller",
]
