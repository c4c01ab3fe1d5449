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
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from controllers.base import Controller
from heli_mj import metrics as metrics_mod
from heli_mj._checks import batch_array
from heli_mj.analytic import AnalyticModel
from heli_mj.errors import InputError, ParameterError
from heli_mj.mjcf import nominal_params
from heli_mj.params import HeliParams
from heli_mj.plant import MujocoPlant
from heli_mj.scenario import Scenario
from heli_mj.sensors import DelayLine, Sensors


class Status(str, enum.Enum):
    """Outcome of one environment."""

    OK = "ok"
    DIVERGED = "diverged"


class AnalyticPlant:
    """The analytic thesis model behind the plant interface of :class:`MujocoPlant`.

    Args:
      n_envs: N.
      params: one record, N records, or None (Table 5-1 from the MJCF).
      timestep: RK4 step, s.
      yaw_projection: the ``cos θ`` yaw-thrust projection (off: the thesis model).
    """

    mode = "analytic"

    def __init__(
        self,
        n_envs: int,
        *,
        params: HeliParams | Sequence[HeliParams] | None = None,
        timestep: float = 1e-3,
        yaw_projection: bool = False,
    ) -> None:
        if not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise InputError(f"n_envs must be a positive integer, got {n_envs!r}")
        self.n = int(n_envs)
        if params is None:
            params = nominal_params()
        self.params = (params,) * self.n if isinstance(params, HeliParams) else tuple(params)
        if len(self.params) != self.n:
            raise InputError(f"params must be one HeliParams or a sequence of {self.n}")
        shared = all(p == self.params[0] for p in self.params)
        self.model = AnalyticModel(self.params[0] if shared else self.params, yaw_projection=yaw_projection)
        self.dt = float(timestep)
        self._x = np.zeros((self.n, 4))
        self._t = np.zeros(self.n)
        self.warning_count = np.zeros(self.n, dtype=int)

    @property
    def state(self) -> np.ndarray:
        return self._x.copy()

    @property
    def time(self) -> np.ndarray:
        return self._t.copy()

    def reset(self, x0: np.ndarray | None = None) -> np.ndarray:
        x0 = np.zeros((self.n, 4)) if x0 is None else np.broadcast_to(np.asarray(x0, dtype=float), (self.n, 4))
        self._x = np.array(x0, dtype=float)
        self._t = np.zeros(self.n)
        return self.state

    def step(self, volts, disturbance=None, nstep: int = 1, active: np.ndarray | None = None) -> np.ndarray:
        x = self._x
        v = self.model.clip(batch_array("volts", volts, 2, self.n))
        d = np.zeros((self.n, 2)) if disturbance is None else batch_array("disturbance", disturbance, 2, self.n)
        # a diverging environment may overflow to inf/NaN: the runner detects and reports it after the
        # tick, so neither numpy nor the state check may stop the other environments here
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(int(nstep)):
                x = self.model._rk4(x, v, d, self.dt)
        if active is not None:
            x = np.where(active[:, None], x, self._x)
            self._t = self._t + np.where(active, nstep * self.dt, 0.0)
        else:
            self._t = self._t + nstep * self.dt
        self._x = x
        return self.state


def make_plant(
    scenario: Scenario,
    n: int,
    *,
    plant: str | None = None,
    params: HeliParams | Sequence[HeliParams] | None = None,
    nthread: int = 1,
):
    """The plant a scenario asks for (``plant`` overrides its ``plant`` field)."""
    kind = plant or scenario.plant
    base = nominal_params().replace(Vp_max=scenario.Vp_max, Vy_max=scenario.Vy_max)
    if params is None:
        params = base
    elif isinstance(params, HeliParams):
        params = params.replace(Vp_max=scenario.Vp_max, Vy_max=scenario.Vy_max)
    else:
        params = [p.replace(Vp_max=scenario.Vp_max, Vy_max=scenario.Vy_max) for p in params]
    tau = scenario.motor_tau if scenario.motor_tau > 0 else None
    if kind == "analytic":
        if tau is not None:
            raise ParameterError("motor lag (actuator.motor_tau) needs a MuJoCo plant: use plant thrust or ideal")
        if scenario.payload_mass:
            raise ParameterError("a payload needs a MuJoCo plant: use plant thrust or ideal")
        return AnalyticPlant(n, params=params, timestep=scenario.dt)
    if kind not in ("thrust", "ideal"):
        raise ParameterError(f"unknown plant {kind!r}; allowed: thrust, ideal, analytic")
    return MujocoPlant(
        n,
        kind,
        params=params,
        motor_tau=tau,
        timestep=scenario.dt,
        nthread=nthread,
        payload_mass=scenario.payload_mass,
        payload_position=scenario.payload_position,
    )


@dataclass
class RunResult:
    """Time series and metrics of one batched run (arrays over control ticks).

    Attributes:
      scenario: the scenario run.
      controller: the controller's name.
      plant: thrust | ideal | analytic.
      t: tick times ``(T,)``, s.
      state: measured state at each tick ``(T, N, 4)`` (NaN after a failure).
      reference: ``q_d`` ``(T, 2)``; reference_rate: ``q̇_d`` ``(T, 2)``.
      volts: applied volts ``(T, N, 2)``.
      signals: controller signals (``s``, ``switching``, ``fuzzy``, …) ``(T, N, 2)``.
      disturbance: ``d(t)`` at the ticks ``(T, 2)``, N·m.
      status: per environment, :class:`Status`.
      fail_time: per environment, s (NaN when it did not fail).
      fail_reason: per environment ('' when it did not fail).
      metrics: :func:`heli_mj.metrics.compute` output.
    """

    scenario: Scenario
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

    @property
    def n(self) -> int:
        return len(self.status)

    @property
    def failed(self) -> np.ndarray:
        return np.array([s is not Status.OK for s in self.status])

    def env_metrics(self, i: int) -> dict:
        """JSON-ready metrics of environment ``i``."""
        m = self.metrics
        out: dict = {
            "status": self.status[i].value,
            "fail_time": None if math.isnan(self.fail_time[i]) else float(self.fail_time[i]),
            "fail_reason": self.fail_reason[i] or None,
        }
        tracking = {"iae", "ise", "itae", "rms", "max_error", "reaching_time"}
        for name in metrics_mod.PER_AXIS:
            if name not in m:
                continue
            a, b = ("pitch", "yaw") if name in tracking else ("Vp", "Vy")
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
            "duration": self.scenario.duration,
            "control_rate": self.scenario.control_rate,
            "dt": self.scenario.dt,
            "envs": [self.env_metrics(i) for i in range(self.n)],
        }

    def save(self, out_dir: str | os.PathLike, prefix: str = "") -> Path:
        """Write ``metrics.json``, ``timeseries.npz``, ``timeseries.csv`` and ``scenario.toml`` atomically."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / f"{prefix}metrics.json", json.dumps(self.summary(), indent=2) + "\n")
        atomic_write_text(out / f"{prefix}scenario.toml", self.scenario.to_toml())
        arrays = self.arrays()
        tmp = out / f".{prefix}timeseries.npz.tmp"
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        os.replace(tmp, out / f"{prefix}timeseries.npz")
        atomic_write_text(out / f"{prefix}timeseries.csv", self.csv_text())
        return out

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


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def run(
    scenario: Scenario,
    controller: Controller,
    n: int = 1,
    *,
    plant: str | None = None,
    params: HeliParams | Sequence[HeliParams] | None = None,
    nthread: int = 1,
    x0: np.ndarray | None = None,
    env_seeds: Sequence[np.random.SeedSequence] | None = None,
) -> RunResult:
    """Run ``controller`` on ``n`` environments of ``scenario``.

    Args:
      scenario: the experiment.
      controller: a controller (with one gain record or ``n``); it is reset here.
        Its nominal actuator limits follow the scenario's.
      n: number of environments.
      plant: override the scenario's plant (thrust | ideal | analytic).
      params: per-environment plant parameters (default: Table 5-1).
      nthread: threads of the MuJoCo batch (results do not depend on it).
      x0: initial states ``(n, 4)`` (default: the scenario's, for all).
      env_seeds: per-environment seeds of the sensor noise (default: spawned
        from ``scenario.sensors.seed``); a campaign passes its own split.
    """
    sim = make_plant(scenario, n, plant=plant, params=params, nthread=nthread)
    kind = plant or scenario.plant
    nominal = controller.nominal
    if (nominal.Vp_max, nominal.Vy_max) != (scenario.Vp_max, scenario.Vy_max):
        controller.nominal = nominal.replace(Vp_max=scenario.Vp_max, Vy_max=scenario.Vy_max)
        controller.model = AnalyticModel(controller.nominal, yaw_projection=controller.model.yaw_projection)
    if abs(controller.dt - scenario.control_dt) > 1e-12:
        raise InputError(
            f"controller dt {controller.dt} s differs from the scenario's control period {scenario.control_dt} s"
        )
    controller.reset(n)
    t = scenario.times()
    q_d, q_d_dot, q_d_ddot = scenario.reference(t)
    sub = scenario.substeps
    phys_t = (t[:, None] + np.arange(sub)[None, :] * scenario.dt).ravel()
    dist_phys = scenario.disturbance_at(phys_t).reshape(t.size, sub, 2)
    n_t = t.size
    state = np.full((n_t, n, 4), np.nan)
    volts = np.full((n_t, n, 2), np.nan)
    names = list(controller.signal_names)
    sensing = scenario.sensors.active
    if sensing:
        names += ["q_measured", "q_dot_estimated"]
    sig = {k: np.full((n_t, n, 2), np.nan) for k in names}
    sensors = Sensors(scenario.sensors, n, scenario.control_dt, env_seeds) if sensing else None
    delay = DelayLine(scenario.sensors.delay, n)
    x = sim.reset(np.broadcast_to(scenario.initial_state if x0 is None else x0, (n, 4)))
    active = np.ones(n, dtype=bool)
    fail_time = np.full(n, np.nan)
    reason = [""] * n
    warn0 = np.array(sim.warning_count)
    lim_p, lim_r = scenario.pitch_limit, scenario.rate_limit
    for k in range(n_t):
        state[k, active] = x[active]
        if sensors is None:
            q_m, qd_m = x[:, 0::2], x[:, 1::2]
        else:
            q_m, qd_m = sensors.measure(x[:, 0::2], x[:, 1::2])
            sig["q_measured"][k, active] = q_m[active]
            sig["q_dot_estimated"][k, active] = qd_m[active]
        v = delay(controller(t[k], q_m, qd_m, q_d[k], q_d_dot[k], q_d_ddot[k]))
        volts[k, active] = v[active]
        for name in controller.signal_names:
            sig[name][k, active] = controller.signals[name][active]
        ids = None if active.all() else active
        if sub == 1:
            x_new = _step(sim, v, np.broadcast_to(dist_phys[k, 0], (n, 2)), ids)
        else:
            for j in range(sub):
                x_new = _step(sim, v, np.broadcast_to(dist_phys[k, j], (n, 2)), ids)
        bad_nan = ~np.isfinite(x_new).all(axis=1)
        bad_pitch = np.abs(x_new[:, 0]) > lim_p
        bad_rate = (np.abs(x_new[:, 1]) > lim_r) | (np.abs(x_new[:, 3]) > lim_r)
        warned = np.array(sim.warning_count) > warn0
        bad = active & (bad_nan | bad_pitch | bad_rate | warned)
        if bad.any():
            for i in np.flatnonzero(bad):
                fail_time[i] = t[k] + scenario.control_dt
                reason[i] = (
                    "MuJoCo reported an unstable simulation"
                    if warned[i]
                    else "non-finite state"
                    if bad_nan[i]
                    else f"|pitch| > {lim_p:g} rad"
                    if bad_pitch[i]
                    else f"|rate| > {lim_r:g} rad/s"
                )
            active &= ~bad
            x_new = np.where(bad[:, None], x, x_new)  # freeze the failed ones at their last good state
        x = x_new
    status = [Status.OK if np.isnan(ft) else Status.DIVERGED for ft in fail_time]
    valid = ~np.isnan(state[:, :, 0])
    err = state[:, :, 0::2] - q_d[:, None, :]
    result = RunResult(
        scenario=scenario,
        controller=controller.name,
        plant=kind,
        t=t,
        state=state,
        reference=q_d,
        reference_rate=q_d_dot,
        volts=volts,
        signals=sig,
        disturbance=dist_phys[:, 0, :],
        status=status,
        fail_time=fail_time,
        fail_reason=reason,
    )
    result.metrics = metrics_mod.compute(
        t,
        np.where(valid[:, :, None], err, 0.0),
        np.where(valid[:, :, None], volts, 0.0),
        np.array([scenario.Vp_max, scenario.Vy_max]),
        surface=np.where(valid[:, :, None], sig["s"], 0.0) if "s" in sig else None,
        valid=valid,
    )
    return result


def _step(sim, v, d, active):
    if active is None:
        return sim.step(v, d)
    return sim.step(v, d, active=active)
