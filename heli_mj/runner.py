"""Batched closed-loop runs: N environments, one controller, one scenario.

The controller ticks at the scenario's control rate and its volts are held
(zero-order hold) over the physics substeps; the disturbance enters the plant
at every physics step and is never shown to the controller. An environment
whose state becomes non-finite, leaves the scenario's limits, or makes MuJoCo
warn is stopped and marked ``diverged`` with the time and the reason; the
others go on.
"""

from __future__ import annotations

import enum
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numba
import numpy as np

from heli_mj import metrics as metrics_mod
from heli_mj.controllers.base import Controller
from heli_mj.errors import InputError
from heli_mj.params import HeliParams
from heli_mj.scenario import ResolvedScenario, Scenario, resolve
from heli_mj.sensors import DelayLine, Sensors

__all__ = ["RunResult", "Status", "run"]


class Status(str, enum.Enum):
    """Outcome of one environment."""

    OK = "ok"
    DIVERGED = "diverged"
    STOPPED = "stopped"  # its running cost passed the bound it was given (exact early stopping)


COSTS = ("iae", "ise", "itae")
"""Running objectives :func:`run` can accumulate per environment (summed over pitch and yaw)."""


@dataclass
class RunResult:
    """Time series and metrics of one batched run (arrays over control ticks).

    Attributes:
      setup: the resolved scenario run (:class:`~heli_mj.scenario.ResolvedScenario`).
      controller: the controller's name.
      plant: one of heli_mj.PLANTS (thrust | ideal | analytic | analytic-thrust).
      t: tick times ``(T,)``, s.
      state: measured state at each tick ``(T, N, 4)`` (NaN after a failure).
      reference: ``q_d`` ``(T, 2)``; reference_rate: ``q̇_d`` ``(T, 2)``.
      volts: applied volts ``(T, N, 2)``.
      signals: controller signals (``s``, ``switching``, ``fuzzy``, …) ``(T, N, 2)``.
      disturbance: ``d(t)`` at the ticks ``(T, 2)``, N·m.
      status: per environment, :class:`Status`.
      fail_time: per environment, s (NaN when it did not fail).
      fail_reason: per environment ('' when it did not fail).
      metrics: :func:`heli_mj.metrics.compute` output (empty with ``run(metrics=False)``).
      cost: per environment, the running cost ``run(cost=…)`` accumulated (the
        partial cost, a lower bound of the full one, for a stopped environment), or None.
      env_steps: physics steps simulated, summed over the environments.
    """

    setup: ResolvedScenario
    controller: str
    plant: str
    t: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    reference_rate: np.ndarray
    volts: np.ndarray
    signals: dict[str, np.ndarray]
    disturbance: np.ndarray
    status: list[Status]
    fail_time: np.ndarray
    fail_reason: list[str]
    metrics: dict[str, np.ndarray] = field(default_factory=dict)
    cost: np.ndarray | None = None
    env_steps: int = 0

    @property
    def scenario(self) -> Scenario:
        """The scenario run, with the model's defaults filled in."""
        return self.setup.scenario

    @property
    def n(self) -> int:
        return len(self.status)

    @property
    def failed(self) -> np.ndarray:
        """Environments that diverged, ``(N,)`` bool."""
        return np.array([s is Status.DIVERGED for s in self.status])

    @property
    def stopped(self) -> np.ndarray:
        """Environments stopped early because their running cost passed their bound, ``(N,)`` bool."""
        return np.array([s is Status.STOPPED for s in self.status])

    def env_metrics(self, i: int) -> dict:
        """JSON-ready metrics of environment ``i``."""
        m = self.metrics
        out: dict = {
            "status": self.status[i].value,
            "fail_time": None if math.isnan(self.fail_time[i]) else float(self.fail_time[i]),
            "fail_reason": self.fail_reason[i] or None,
        }
        for name, spec in metrics_mod.METRICS.items():
            if name not in m:
                continue
            a, b = spec.axes
            entry = {a: _num(m[name][i, 0]), b: _num(m[name][i, 1])}
            if f"{name}_total" in m:
                entry["total"] = _num(m[f"{name}_total"][i])
            out[name] = entry
        return out

    def summary(self) -> dict:
        return {
            "scenario": self.scenario.name,
            "controller": self.controller,
            "plant": self.plant,
            "duration": self.setup.duration,
            "control_rate": self.setup.control_rate,
            "dt": self.setup.dt,
            "envs": [self.env_metrics(i) for i in range(self.n)],
        }

    def save(self, out_dir: str | os.PathLike, prefix: str = "") -> Path:
        """Write the run folder (:func:`heli_mj.io.save_run`): metrics, time series and the resolved scenario."""
        from heli_mj.io import save_run

        return save_run(self, out_dir, prefix)

    def arrays(self) -> dict[str, np.ndarray]:
        d = {
            "t": self.t,
            "state": self.state,
            "reference": self.reference,
            "reference_rate": self.reference_rate,
            "volts": self.volts,
            "disturbance": self.disturbance,
            "status": np.array([s.value for s in self.status]),
            "fail_time": self.fail_time,
        }
        d.update({f"signal_{k}": v for k, v in self.signals.items()})
        return d

    def csv_text(self) -> str:
        """One row per tick and environment (environments one after another)."""
        import io

        sig = sorted(self.signals)
        head = ["t", "env", "theta", "theta_dot", "phi", "phi_dot", "theta_d", "phi_d", "Vp", "Vy", "d_theta", "d_phi"]
        head += [f"{k}_{ax}" for k in sig for ax in ("pitch", "yaw")]
        n_t = self.t.size
        shared = np.column_stack([self.t, self.reference, self.disturbance])  # (T, 5)
        per_env = np.concatenate([self.state, self.volts, *(self.signals[k] for k in sig)], axis=2)  # (T, N, 6+2k)
        env = np.repeat(np.arange(self.n), n_t)[:, None]
        rows = np.column_stack(
            [
                np.tile(shared[:, :1], (self.n, 1)),
                env,
                per_env[:, :, :4].transpose(1, 0, 2).reshape(-1, 4),
                np.tile(shared[:, 1:3], (self.n, 1)),
                per_env[:, :, 4:6].transpose(1, 0, 2).reshape(-1, 2),
                np.tile(shared[:, 3:5], (self.n, 1)),
                per_env[:, :, 6:].transpose(1, 0, 2).reshape(self.n * n_t, -1),
            ]
        )
        buf = io.StringIO()
        np.savetxt(buf, rows, delimiter=",", fmt="%.9g", header=",".join(head), comments="")
        return buf.getvalue()


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def run(
    scenario: Scenario | ResolvedScenario,
    controller: Controller,
    n: int = 1,
    *,
    plant: str | None = None,
    params: HeliParams | Sequence[HeliParams] | None = None,
    nthread: int = 1,
    x0: np.ndarray | None = None,
    env_seeds: Sequence[np.random.SeedSequence] | None = None,
    cost: str | None = None,
    chatter_weight: float = 0.0,
    bound: np.ndarray | None = None,
    metrics: bool = True,
) -> RunResult:
    """Run ``controller`` on ``n`` environments of ``scenario``.

    Args:
      scenario: the experiment, resolved (:func:`heli_mj.scenario.resolve`) or
        not (it is resolved here).
      controller: a controller (with one gain record or ``n``) built for this
        scenario (:func:`heli_mj.make_controller` with ``scenario=``): its
        control period and voltage limits must be the scenario's. It is reset here.
      n: number of environments.
      plant: override the scenario's plant (thrust | ideal | analytic).
      params: per-environment plant parameters (default: the MJCF's Table 5-1).
      nthread: threads of the MuJoCo batch (results do not depend on it).
      x0: initial states ``(n, 4)`` (default: the scenario's, for all).
      env_seeds: per-environment seeds of the sensor noise (default: spawned
        from ``scenario.sensors.seed``); a campaign passes its own split.
      cost: accumulate a running cost per environment while running: ``iae``,
        ``ise`` or ``itae`` (both axes) plus ``chatter_weight`` × the voltage
        total variation per second (Vp + Vy, over the whole duration). It is
        formed tick by tick (``RunResult.cost``), the same arithmetic whether
        or not environments are stopped, and never decreases with time.
      bound: with ``cost``, per-environment bounds ``(n,)``: an environment whose
        running cost reaches its bound is stopped there (status ``stopped``; its
        cost is then a lower bound). An optimiser that only compares a cost with
        such a bound gets the same decisions as from full runs, for fewer steps.
      metrics: compute :attr:`RunResult.metrics` after the loop (tuning skips them).
    """
    if cost is not None and cost not in COSTS:
        raise InputError(f"cost must be one of {', '.join(COSTS)}, got {cost!r}")
    setup = resolve(scenario, plant=plant)
    scenario = setup.scenario
    if not isinstance(controller, Controller):
        raise InputError(f"controller must be a heli_mj Controller, got {type(controller).__name__}")
    if abs(controller.dt - setup.control_dt) > 1e-12:
        raise InputError(
            f"controller dt {controller.dt} s differs from the scenario's control period {setup.control_dt} s; "
            "build it with make_controller(name, scenario=...)"
        )
    if not np.array_equal(controller.nominal.v_max, setup.v_max):
        raise InputError(
            f"controller voltage limits {controller.nominal.v_max.tolist()} V differ from the scenario's "
            f"{setup.v_max.tolist()} V; build it with make_controller(name, scenario=...)"
        )
    sim = setup.make_plant(n, params=params, nthread=nthread)
    kind = setup.plant
    controller.reset(n)
    t = setup.times()
    q_d, q_d_dot, q_d_ddot = setup.reference(t)
    sub = setup.substeps
    phys_t = (t[:, None] + np.arange(sub)[None, :] * setup.dt).ravel()
    dist_phys = setup.disturbance_at(phys_t).reshape(t.size, sub, 1, 2)  # [k, j] is a shared (1, 2) row
    n_t = t.size
    state = np.full((n_t, n, 4), np.nan)
    volts = np.full((n_t, n, 2), np.nan)
    ctrl_names = list(controller.signal_names)
    ctrl_sig = np.full((len(ctrl_names), n_t, n, 2), np.nan)  # recorded by one kernel call per tick
    sig = {name: ctrl_sig[j] for j, name in enumerate(ctrl_names)}
    sensing = scenario.sensors.active
    if sensing:
        sig["q_measured"] = np.full((n_t, n, 2), np.nan)
        sig["q_dot_estimated"] = np.full((n_t, n, 2), np.nan)
    sensors = Sensors(scenario.sensors, n, setup.control_dt, env_seeds) if sensing else None
    delay = DelayLine(scenario.sensors.delay, n)
    stopped_at = np.full(n, np.nan)
    delayed = scenario.sensors.delay > 0
    x = np.ascontiguousarray(sim.reset(np.broadcast_to(scenario.initial_state if x0 is None else x0, (n, 4))))
    x_new = np.empty_like(x)
    v = np.empty((n, 2))
    active = np.ones(n, dtype=bool)
    ids = None
    fail_time = np.full(n, np.nan)
    reason = [""] * n
    code = np.zeros(n, dtype=np.int64)
    warnings = sim.warnings
    warn0 = warnings.sum(axis=1).astype(np.int64)
    lim_p, lim_r = scenario.limits.pitch, scenario.limits.rate
    cost_kind = -1 if cost is None else COSTS.index(cost)
    acc = np.zeros((n, 4))  # running sums per axis: objective, voltage variation
    v_prev = np.zeros((n, 2))
    limit = np.full(n, np.inf) if bound is None else np.array(np.broadcast_to(bound, (n,)), dtype=float)
    dt_m = float(t[1] - t[0]) if n_t > 1 else 1.0  # the metrics' tick
    duration = n_t * dt_m
    weight = float(chatter_weight)
    q_m, qd_m = x[:, 0::2], x[:, 1::2]  # views: the controller reads the state in place
    ctrl_signals = controller._sig
    for k in range(n_t):
        if sensors is not None:
            q_m, qd_m = sensors.measure(x[:, 0::2], x[:, 1::2])
            sig["q_measured"][k, active] = q_m[active]
            sig["q_dot_estimated"][k, active] = qd_m[active]
        controller.compute_into(t[k], q_m, qd_m, q_d[k : k + 1], q_d_dot[k : k + 1], q_d_ddot[k : k + 1], v)
        applied = delay(v) if delayed else v
        _record(k, x, applied, ctrl_signals, active, state, volts, ctrl_sig)
        if cost_kind >= 0:
            stop = _accumulate(
                k, t[k], x, q_d[k], applied, v_prev, active, cost_kind, dt_m, duration, weight, acc, limit, code
            )
            if stop:
                for i in np.flatnonzero(code):
                    stopped_at[i] = t[k]
                    active[i] = False
                code[:] = 0
                ids = np.flatnonzero(active)
                if ids.size == 0:
                    break
        for j in range(sub):
            sim.advance(applied, dist_phys[k, j], 1, ids, x_new)
        if _check(x_new, x, applied, active, lim_p, lim_r, warnings, warn0, code):
            for i in np.flatnonzero(code):
                fail_time[i] = t[k] + setup.control_dt
                reason[i] = _REASONS[code[i]].format(pitch=lim_p, rate=lim_r)
                active[i] = False
            code[:] = 0
            ids = np.flatnonzero(active)
        x, x_new = x_new, x
        if sensors is None:
            q_m, qd_m = x[:, 0::2], x[:, 1::2]
    status = [
        Status.DIVERGED if not np.isnan(ft) else Status.STOPPED if not np.isnan(st) else Status.OK
        for ft, st in zip(fail_time, stopped_at)
    ]
    valid = ~np.isnan(state[:, :, 0])
    # every recorded tick was stepped, but the one at which an environment was stopped
    steps = (valid.sum(axis=0) - ~np.isnan(stopped_at)) * sub
    err = state[:, :, 0::2] - q_d[:, None, :]
    result = RunResult(
        setup=setup,
        controller=controller.name,
        plant=kind,
        t=t,
        state=state,
        reference=q_d,
        reference_rate=q_d_dot,
        volts=volts,
        signals=sig,
        disturbance=dist_phys[:, 0, 0, :],
        status=status,
        fail_time=fail_time,
        fail_reason=reason,
        cost=None if cost_kind < 0 else _final_costs(acc, dt_m, duration, weight),
        env_steps=int(steps.sum()),
    )
    if not metrics:
        return result
    result.metrics = metrics_mod.compute(
        t,
        np.where(valid[:, :, None], err, 0.0),
        np.where(valid[:, :, None], volts, 0.0),
        setup.v_max,
        surface=np.where(valid[:, :, None], sig["s"], 0.0) if "s" in sig else None,
        valid=valid,
    )
    return result


def _final_costs(acc, dt, duration, weight) -> np.ndarray:
    out = np.empty(acc.shape[0])
    _costs(acc, dt, duration, weight, out)
    return out


_REASONS = {
    1: "MuJoCo reported an unstable simulation",
    2: "non-finite state",
    3: "|pitch| > {pitch:g} rad",
    4: "|rate| > {rate:g} rad/s",
    5: "non-finite controller output",
}


@numba.njit(cache=True)
def _record(k, x, v, signals, active, state, volts, recorded):
    """Store tick ``k``'s state, volts and controller signals of the active environments."""
    for i in range(x.shape[0]):
        if not active[i]:
            continue
        for c in range(4):
            state[k, i, c] = x[i, c]
        for a in range(2):
            volts[k, i, a] = v[i, a]
            for j in range(signals.shape[0]):
                recorded[j, k, i, a] = signals[j, i, a]


@numba.njit(cache=True, inline="always")
def _cost(acc, i, dt, duration, weight):
    """The cost from the running sums, in :func:`heli_mj.metrics.compute`'s arithmetic."""
    c = acc[i, 0] * dt + acc[i, 1] * dt
    if weight != 0.0:
        c = c + weight * (acc[i, 2] / duration + acc[i, 3] / duration)
    return c


@numba.njit(cache=True)
def _accumulate(k, t_k, x, qr, v, v_prev, active, kind, dt, duration, weight, acc, limit, code):
    """Add tick ``k`` to the running cost of the active environments; flag (code 6) those at their bound.

    ``acc[i]`` holds per axis the sums of ``|e|`` (iae), ``e²`` (ise) or
    ``t·|e|`` (itae) and of the voltage variation ``|Δu|``, added tick by tick
    as :func:`heli_mj.metrics.compute` sums them, so the final cost equals the
    metrics' ``{objective}_total + weight·tv_total`` bit for bit. Returns how
    many environments reached their bound.
    """
    hit = 0
    for i in range(x.shape[0]):
        if not active[i]:
            continue
        for a in range(2):
            e = abs(x[i, 2 * a] - qr[a])
            if kind == 0:
                acc[i, a] = acc[i, a] + e
            elif kind == 1:
                acc[i, a] = acc[i, a] + e * e
            else:
                acc[i, a] = acc[i, a] + t_k * e
            if k > 0:
                acc[i, 2 + a] = acc[i, 2 + a] + abs(v[i, a] - v_prev[i, a])
            v_prev[i, a] = v[i, a]
        if _cost(acc, i, dt, duration, weight) >= limit[i]:
            code[i] = 6
            hit += 1
    return hit


@numba.njit(cache=True)
def _costs(acc, dt, duration, weight, out):
    for i in range(acc.shape[0]):
        out[i] = _cost(acc, i, dt, duration, weight)


@numba.njit(cache=True)
def _check(x_new, x, v, active, lim_p, lim_r, warnings, warn0, code):
    """Flag the active environments that failed this tick (``code``: a key of ``_REASONS``); returns how many.

    A failed or stopped environment keeps its last good state: the runner's own
    copy, whatever the plant holds for it.
    """
    bad = 0
    for i in range(x_new.shape[0]):
        if active[i]:
            w = 0
            for j in range(warnings.shape[1]):
                w += warnings[i, j]
            finite = True
            for c in range(4):
                if not math.isfinite(x_new[i, c]):
                    finite = False
            if not (math.isfinite(v[i, 0]) and math.isfinite(v[i, 1])):
                code[i] = 5
            elif w > warn0[i]:
                code[i] = 1
            elif not finite:
                code[i] = 2
            elif abs(x_new[i, 0]) > lim_p:
                code[i] = 3
            elif abs(x_new[i, 1]) > lim_r or abs(x_new[i, 3]) > lim_r:
                code[i] = 4
            else:
                continue
            bad += 1
        for c in range(4):
            x_new[i, c] = x[i, c]
    return bad
