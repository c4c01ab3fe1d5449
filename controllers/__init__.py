"""Controllers for the 2-DOF helicopter, vectorised over N environments.

``make(name, gains=None, **options)`` builds one by its CLI name:
``smc``, ``bl-smc``, ``sta``, ``fsmc``, ``pid``, ``lqr``.
"""

from __future__ import annotations

from controllers.base import Controller, GainError, Gains
from controllers.linear import LQR, PID, LQRGains, PIDGains
from controllers.smc import (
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


def make(name: str, gains=None, **options) -> Controller:
    """Build controller ``name`` with ``gains`` (a record, a sequence of records, or None for the defaults)."""
    return get(name)(gains, **options)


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
    "make",
]
