"""The fused closed loop: analytic model, controller law and running cost in one compiled loop.

The analytic model with the ``cos θ`` yaw projection reproduces the thrust
MJCF to round-off in open loop (``heli-mj validate``), so it serves as a fast
*twin* of the thrust plant (plant ``analytic-thrust``; ``analytic`` is the
thesis' model). :func:`evaluate` runs N environments of a scenario on it with
the controller's own compiled kernel (:meth:`Controller.law`), the RK4 kernel
of :class:`~heli_mj.analytic.AnalyticModel` and the runner's cost and
divergence kernels, all inside one numba loop: no Python per tick. It gives
exactly what :func:`heli_mj.run` gives on the same analytic plant (the same
kernels in the same order; ``tests/test_twin.py``), without the time series:
the costs, the status of each environment and the steps simulated. Tuning
uses it for analytic plants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from heli_mj.analytic import rk4_kernel
from heli_mj.controllers.base import Controller
from heli_mj.errors import InputError
from heli_mj.plant import ANALYTIC_PLANTS
from heli_mj.runner import COSTS, _accumulate, _check, _final_costs
from heli_mj.scenario import ResolvedScenario, resolve

OK, DIVERGED, STOPPED = 0, 1, 2


@dataclass(frozen=True)
class TwinResult:
    """Outcome of :func:`evaluate`.

    Attributes:
      cost: per environment, the running cost (as ``RunResult.cost``).
      status: per environment, 0 ok, 1 diverged, 2 stopped at its bound.
      reason: per environment, the failure code of the runner (0 none; see ``heli_mj.runner._REASONS``).
      env_steps: physics steps simulated, summed over the environments.
    """

    cost: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    env_steps: int

    @property
    def failed(self) -> np.ndarray:
        return self.status == DIVERGED

    @property
    def stopped(self) -> np.ndarray:
        return self.status == STOPPED


def supports(setup: ResolvedScenario, controller: Controller) -> bool:
    """Whether the fused loop can run this: an analytic plant, no sensor model, a compiled law."""
    sc = setup.scenario
    if setup.plant not in ANALYTIC_PLANTS or sc.sensors.active or sc.sensors.delay:
        return False
    controller.reset(controller._G.shape[0])
    return controller.law() is not None


def evaluate(
    scenario,
    controller: Controller,
    n: int,
    *,
    cost: str,
    chatter_weight: float = 0.0,
    bound: np.ndarray | None = None,
    params=None,
) -> TwinResult:
    """Run ``controller`` on ``n`` environments of ``scenario`` (an analytic plant) in the fused loop.

    Args:
      scenario: resolved or not; its plant must be ``analytic`` or ``analytic-thrust``.
      controller: built for the scenario; reset here.
      n: environments.
      cost, chatter_weight, bound: as :func:`heli_mj.run`.
      params: per-environment plant parameters (default: the nominal ones).
    """
    setup = resolve(scenario)
    if not supports(setup, controller):
        raise InputError(
            "the fused loop needs an analytic plant (analytic, analytic-thrust), no sensors or delay, "
            f"and a controller with a compiled law; got plant {setup.plant!r}, controller {controller.name!r}"
        )
    if cost not in COSTS:
        raise InputError(f"cost must be one of {', '.join(COSTS)}, got {cost!r}")
    if abs(controller.dt - setup.control_dt) > 1e-12 or not np.array_equal(controller.nominal.v_max, setup.v_max):
        raise InputError("controller not built for this scenario: use make_controller(name, scenario=...)")
    plant = setup.make_plant(n, params=params)
    controller.reset(n)
    law, args = controller.law()
    t = setup.times()
    q_d, q_d_dot, q_d_ddot = setup.reference(t)
    sub = setup.substeps
    phys_t = (t[:, None] + np.arange(sub)[None, :] * setup.dt).ravel()
    dist = np.ascontiguousarray(setup.disturbance_at(phys_t).reshape(t.size, sub, 1, 2))
    x0 = np.ascontiguousarray(np.broadcast_to(np.asarray(setup.scenario.initial_state, dtype=float), (n, 4)))
    limit = np.full(n, np.inf) if bound is None else np.array(np.broadcast_to(bound, (n,)), dtype=float)
    dt_m = float(t[1] - t[0]) if t.size > 1 else 1.0
    lim = setup.scenario.limits
    dyn = plant.dynamics
    acc = np.zeros((n, 4))
    status = np.zeros(n, dtype=np.int64)
    reason = np.zeros(n, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    sig = np.zeros((len(controller.signal_names), n, 2))
    _loop(
        law, args, x0, t, q_d, q_d_dot, q_d_ddot, dist, dyn.table, dyn.yaw_projection, setup.dt, sub,
        lim.pitch, lim.rate, COSTS.index(cost), float(chatter_weight), dt_m, t.size * dt_m, limit, sig,
        acc, status, reason, steps,
    )  # fmt: skip
    return TwinResult(_final_costs(acc, dt_m, t.size * dt_m, float(chatter_weight)), status, reason, int(steps.sum()))


@numba.njit(cache=True)
def _loop(law, args, x0, t, qr, qrd, qrdd, dist, P, proj, dt, sub, lim_p, lim_r, kind, weight, dt_m, duration, limit,
          sig, acc, status, reason, steps):  # fmt: skip
    """The runner's tick (controller, cost, RK4 substeps, checks) for every tick, compiled as one loop."""
    n = x0.shape[0]
    x = x0.copy()
    x_new = np.empty_like(x)
    v = np.empty((n, 2))
    v_prev = np.zeros((n, 2))
    active = np.ones(n, dtype=np.bool_)
    code = np.zeros(n, dtype=np.int64)
    warnings = np.zeros((n, 1), dtype=np.int32)  # the analytic model never warns
    warn0 = np.zeros(n, dtype=np.int64)
    left = n
    for k in range(t.shape[0]):
        law(x[:, 0::2], x[:, 1::2], qr[k : k + 1], qrd[k : k + 1], qrdd[k : k + 1], args, v, sig)
        if _accumulate(k, t[k], x, qr[k], v, v_prev, active, kind, dt_m, duration, weight, acc, limit, code):
            for i in range(n):
                if code[i] == 6:
                    active[i] = False
                    status[i] = STOPPED
                    code[i] = 0
                    left -= 1
            if left == 0:
                break
        for i in range(n):
            if active[i]:
                steps[i] += sub
        for j in range(sub):
            rk4_kernel(x if j == 0 else x_new, v, dist[k, j], P, proj, dt, 1, True, active, x_new)
        if _check(x_new, x, v, active, lim_p, lim_r, warnings, warn0, code):
            for i in range(n):
                if code[i] != 0:
                    active[i] = False
                    status[i] = DIVERGED
                    reason[i] = code[i]
                    code[i] = 0
                    left -= 1
        x, x_new = x_new, x
        if left == 0:
            break
