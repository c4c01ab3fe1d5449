"""Cross-validation of the MJCF against the analytic Euler–Lagrange model.

Run as ``heli-mj validate``. Checks (bounds in :data:`BOUNDS`):

1. mass matrix and bias forces (Coriolis, centrifugal, gravity; damping) of
   MuJoCo against the Lagrangian terms at random states, both modes;
2. open-loop voltage profiles through MuJoCo and the analytic model, same RK4,
   same dt: ideal mode vs the thesis model, thrust mode vs the model with the
   ``cos θ`` yaw projection, and thrust mode vs the thesis model (a model-error
   figure, reported without a bound);
3. convergence against ``scipy.integrate.solve_ivp`` (DOP853, tight tolerances)
   under constant inputs: the error must shrink at RK4's order 4.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from heli_mj.model.analytic import AnalyticModel
from heli_mj.model.mjcf import MODES, load_model
from heli_mj.model.params import HeliParams, model_ids
from heli_mj.sim.plant import MujocoPlant

BOUNDS = {
    "terms": 1e-10,  # relative error of M, bias and damping torques
    "trajectory": 1e-8,  # rad, same integrator and dt, over the profile duration
    "order": (3.5, 4.5),  # observed convergence order of RK4
}


@dataclass(frozen=True)
class Row:
    """One line of the validation table.

    Attributes:
      check: what is compared.
      profile: the input profile (or ``random states``).
      pitch: largest pitch deviation (rad), relative error or observed order.
      yaw: the same for yaw.
      bound: the bound, or None when the figure is only reported.
      ok: whether the bound holds (True when there is none).
    """

    check: str
    profile: str
    pitch: float
    yaw: float
    bound: str | None
    ok: bool


@dataclass
class Report:
    rows: list[Row] = field(default_factory=list)
    warnings: int = 0

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.rows) and self.warnings == 0

    def table(self) -> str:
        head = f"{'check':<46} {'profile':<18} {'pitch':>10} {'yaw':>10}  {'bound':<14} result"
        lines = [head, "-" * len(head)]
        for r in self.rows:
            res = "ok" if r.ok else "FAIL"
            if r.bound is None:
                res = "reported"
            lines.append(f"{r.check:<46} {r.profile:<18} {r.pitch:>10.3g} {r.yaw:>10.3g}  {r.bound or '-':<14} {res}")
        lines.append(f"MuJoCo warnings: {self.warnings}")
        lines.append("PASS" if self.ok else "FAIL")
        return "\n".join(lines)


# --------------------------------------------------------------- profiles
def profiles(duration: float, dt: float, vmax: np.ndarray, seed: int = 0) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Open-loop test inputs: name -> (volts (T, 2), disturbance (T, 2)), ZOH per step.

    ``vmax`` are the actuator limits; the random profile spans them (the others stay inside).
    """
    t = np.arange(int(round(duration / dt))) * dt
    rng = np.random.default_rng(seed)
    steps = np.stack(
        [np.where(t < 1, 0.0, np.where(t < 5, 15.0, 20.0)), np.where(t < 2, 0.0, np.where(t < 6, 8.0, -8.0))],
        axis=1,
    )
    chirp = np.stack(
        [12 + 10 * np.sin(2 * np.pi * (0.1 * t + 0.2 * t**2)), 10 * np.sin(2 * np.pi * (0.05 * t + 0.15 * t**2))],
        axis=1,
    )
    hold = int(round(0.25 / dt))
    levels = rng.uniform(-vmax, vmax, size=(len(t) // hold + 1, 2))
    random = np.repeat(levels, hold, axis=0)[: len(t)]
    wind = np.stack([np.sin(t), np.cos(t)], axis=1)
    none = np.zeros_like(wind)
    return {
        "steps": (steps, none),
        "chirp": (chirp, none),
        "random": (random, none),
        "steps+wind": (steps, wind),
        "random+wind": (random, wind),
    }


def _initial_states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed + 1)
    return rng.uniform([-0.5, -0.5, -1.0, -0.5], [0.5, 0.5, 1.0, 0.5], size=(n, 4))


def simulate_mujoco(plant: MujocoPlant, x0: np.ndarray, volts: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """States after each step, ``(T+1, N, 4)``; volts/disturbance ``(T, N, 2)``."""
    out = np.empty((volts.shape[0] + 1,) + x0.shape)
    out[0] = plant.reset(x0)
    for k in range(volts.shape[0]):
        out[k + 1] = plant.step(volts[k], dist[k])
    return out


def simulate_analytic(model: AnalyticModel, x0: np.ndarray, volts, dist, dt: float) -> np.ndarray:
    """RK4 states after each step, ``(T+1, N, 4)``."""
    out = np.empty((volts.shape[0] + 1,) + x0.shape)
    out[0] = x = x0
    for k in range(volts.shape[0]):
        out[k + 1] = x = model.step(x, volts[k], dist[k], dt)
    return out


# ----------------------------------------------------------------- checks
def check_terms(n_states: int = 200, seed: int = 0, path: str | None = None) -> list[Row]:
    """MuJoCo's M, bias and damping torques vs the Lagrangian terms."""
    rng = np.random.default_rng(seed)
    rows = []
    for mode in MODES:
        model = load_model(mode, path=path)
        params = HeliParams.from_model(model)
        am = AnalyticModel(params)
        ids = model_ids(model)
        data = mujoco.MjData(model)
        iq = [ids["pitch_qpos"], ids["yaw_qpos"]]
        iv = [ids["pitch_dof"], ids["yaw_dof"]]
        x = rng.uniform([-np.pi, -5, -np.pi, -5], [np.pi, 5, np.pi, 5], size=(n_states, 4))
        err_m = np.zeros(2)
        err_h = np.zeros(2)
        full = np.zeros((model.nv, model.nv))
        for i in range(n_states):
            data.qpos[iq] = x[i, 0::2]
            data.qvel[iv] = x[i, 1::2]
            mujoco.mj_forward(model, data)
            mujoco.mj_fullM(model, data, full)
            m_mj = full[np.ix_(iv, iv)]
            m_an = am.mass_matrix(x[i : i + 1, 0])[0]
            err_m = np.maximum(err_m, np.abs(m_mj - m_an).max(axis=1) / np.abs(m_an).max())
            # bias (Coriolis/centrifugal/gravity) and damping, as generalised forces
            h_mj = data.qfrc_bias[iv] - data.qfrc_passive[iv]
            h_an = am.bias(x[i : i + 1])[0] + np.array([params.Bp * x[i, 1], params.By * x[i, 3]])
            scale = max(np.abs(h_an).max(), params.m * params.g * params.l_cm)
            err_h = np.maximum(err_h, np.abs(h_mj - h_an) / scale)
        b = BOUNDS["terms"]
        rows.append(Row(f"{mode}: mass matrix (rel.)", "random states", *err_m, f"<= {b:g}", bool(err_m.max() <= b)))
        rows.append(Row(f"{mode}: bias + damping (rel.)", "random states", *err_h, f"<= {b:g}", bool(err_h.max() <= b)))
    return rows


def check_trajectories(duration: float = 10.0, seed: int = 0, path: str | None = None) -> tuple[list[Row], int]:
    """Open-loop profiles through MuJoCo and the analytic model (one batch of profiles)."""
    rows: list[Row] = []
    warnings = 0
    cases = (
        ("ideal vs thesis model", "ideal", False, True),
        ("thrust vs model with cos(theta) yaw", "thrust", True, True),
        ("thrust vs thesis model (model error)", "thrust", False, False),
    )
    plants = {mode: MujocoPlant(5, mode, path=path) for mode in ("ideal", "thrust")}
    dt = plants["thrust"].dt
    prof = profiles(duration, dt, plants["thrust"].params[0].v_max, seed)
    names = list(prof)
    volts = np.stack([prof[k][0] for k in names], axis=1)  # (T, P, 2)
    dist = np.stack([prof[k][1] for k in names], axis=1)
    x0 = _initial_states(len(names), seed)
    runs = {mode: simulate_mujoco(p, x0, volts, dist) for mode, p in plants.items()}
    warnings = int(sum(p.warning_count.sum() for p in plants.values()))
    b = BOUNDS["trajectory"]
    for label, mode, proj, bounded in cases:
        am = AnalyticModel(plants[mode].params[0], yaw_projection=proj)
        ref = simulate_analytic(am, x0, volts, dist, dt)
        dev = np.abs(runs[mode] - ref).max(axis=0)  # (P, 4)
        for j, name in enumerate(names):
            ok = bool(max(dev[j, 0], dev[j, 2]) <= b) if bounded else True
            rows.append(Row(label, name, dev[j, 0], dev[j, 2], f"<= {b:g} rad" if bounded else None, ok))
    return rows, warnings


def check_convergence(
    duration: float = 2.0, dts: tuple[float, ...] = (0.008, 0.004, 0.002), path: str | None = None
) -> list[Row]:
    """Error against DOP853 at decreasing dt; the observed order must be about 4."""
    from scipy.integrate import solve_ivp

    rows = []
    x0 = np.array([[0.3, -0.2, 0.5, 0.4]])
    v = np.array([[14.0, 6.0]])
    d = np.array([[0.5, -0.3]])
    for label, mode, proj in (("ideal", "ideal", False), ("thrust", "thrust", True)):
        base = HeliParams.from_model(load_model(mode, path=path))
        am = AnalyticModel(base, yaw_projection=proj)
        sol = solve_ivp(
            lambda _t, y, am=am: am.derivative(y[None, :], v, d)[0],
            (0.0, duration),
            x0[0],
            method="DOP853",
            rtol=1e-13,
            atol=1e-14,
        )
        exact = sol.y[:, -1]
        errs = {f"analytic RK4 ({label} params)": [], f"MuJoCo {label} RK4": []}
        for dt in dts:
            n = int(round(duration / dt))
            vs, ds = np.repeat(v[None], n, 0), np.repeat(d[None], n, 0)
            xa = simulate_analytic(am, x0, vs, ds, dt)[-1, 0]
            plant = MujocoPlant(1, mode, timestep=dt, path=path)
            xm = simulate_mujoco(plant, x0, vs, ds)[-1, 0]
            errs[f"analytic RK4 ({label} params)"].append(np.abs(xa - exact)[[0, 2]])
            errs[f"MuJoCo {label} RK4"].append(np.abs(xm - exact)[[0, 2]])
        lo, hi = BOUNDS["order"]
        for who, e in errs.items():
            e = np.array(e)  # (len(dts), 2)
            order = np.log(e[:-1] / e[1:]) / np.log(np.array(dts[:-1]) / np.array(dts[1:]))[:, None]
            worst = order.min(axis=0), order.max(axis=0)
            ok = bool(np.all(order >= lo) and np.all(order <= hi))
            rows.append(
                Row(
                    f"{who} vs DOP853: order",
                    f"dt {dts[0] * 1e3:g}..{dts[-1] * 1e3:g} ms",
                    float(worst[0][0]),
                    float(worst[0][1]),
                    f"in [{lo}, {hi}]",
                    ok,
                )
            )
    return rows


def run(duration: float = 10.0, seed: int = 0, path: str | None = None) -> Report:
    """All checks; ``report.ok`` is False when any bound is missed or MuJoCo warned.

    ``path`` validates another MJCF file with the same named elements.
    """
    from heli_mj import mjlog

    report = Report()
    with mjlog.quiet():  # MuJoCo's warnings are counted (report.warnings), not printed or logged to the cwd
        report.rows += check_terms(seed=seed, path=path)
        rows, warnings = check_trajectories(duration, seed, path)
        report.rows += rows
        report.warnings = warnings
        report.rows += check_convergence(path=path)
    return report


# ------------------------------------------------------------ family members
def simulate_member(model, x0: np.ndarray, volts: np.ndarray) -> np.ndarray:
    """A member's MJCF stepped from ``x0`` ``(N, 6)`` (θ, θ̇, φ, φ̇, rotor states) under ``volts`` ``(T, N, 2)``."""
    from heli_mj.model.params import model_ids

    ids = model_ids(model)
    iq, iv = [ids["pitch_qpos"], ids["yaw_qpos"]], [ids["pitch_dof"], ids["yaw_dof"]]
    acts = [int(model.actuator_actadr[ids[a]]) for a in ("Vp", "Vy")]
    ctrl = [ids["Vp"], ids["Vy"]]
    out = np.empty((volts.shape[0] + 1,) + x0.shape)
    out[0] = x0
    for n in range(x0.shape[0]):
        data = mujoco.MjData(model)
        data.qpos[iq], data.qvel[iv] = x0[n, 0::2][:2], x0[n, 1::2][:2]
        for j, a in enumerate(acts):
            if a >= 0:
                data.act[a] = x0[n, 4 + j]
        for k in range(volts.shape[0]):
            data.ctrl[ctrl] = volts[k, n]
            mujoco.mj_step(model, data)
            out[k + 1, n, :4] = data.qpos[iq[0]], data.qvel[iv[0]], data.qpos[iq[1]], data.qvel[iv[1]]
            out[k + 1, n, 4:] = [data.act[a] if a >= 0 else 0.0 for a in acts]
    return out


def run_member(path, duration: float = 10.0, seed: int = 0, label: str = "member") -> Report:
    """MuJoCo against the family's analytic twin (:mod:`heli_mj.model`) for one member's MJCF.

    The same checks as :func:`run`: terms (mass matrix, bias and damping, the accelerations with the
    rotors and the friction) at random states, open-loop profiles through both with the same RK4 and
    dt, and RK4's order against DOP853.
    """
    from heli_mj import mjlog
    from heli_mj.model.kernels import RigTwin
    from heli_mj.model.mjcf import load_rig
    from heli_mj.model.params import model_ids, rig_params

    report = Report()
    with mjlog.quiet():
        model = load_rig(path)
        params = rig_params(model)
        twin = RigTwin(params)
        ids = model_ids(model)
        iq, iv = [ids["pitch_qpos"], ids["yaw_qpos"]], [ids["pitch_dof"], ids["yaw_dof"]]
        acts = [int(model.actuator_actadr[ids[a]]) for a in ("Vp", "Vy")]
        rng = np.random.default_rng(seed)
        vmax = np.array([params.Vp_max, params.Vy_max])
        data = mujoco.MjData(model)
        full = np.zeros((model.nv, model.nv))
        err_m, err_h, err_a = np.zeros(2), np.zeros(2), np.zeros(2)
        for k in range(200):
            x = np.concatenate([rng.uniform([-1.5, -5, -np.pi, -5], [1.5, 5, np.pi, 5]), rng.uniform(-vmax, vmax)])
            v = rng.uniform(-vmax, vmax)
            data.time = t = 0.0173 * k  # the rotors' torque ripple follows the time
            data.qpos[iq], data.qvel[iv] = x[0::2][:2], x[1::2][:2]
            for j, a in enumerate(acts):
                if a >= 0:
                    data.act[a] = x[4 + j]
            data.ctrl[[ids["Vp"], ids["Vy"]]] = v
            mujoco.mj_forward(model, data)
            mujoco.mj_fullM(model, data, full)
            m_an = twin.mass_matrix(x[0])
            err_m = np.maximum(err_m, np.abs(full[np.ix_(iv, iv)] - m_an).max(axis=1) / np.abs(m_an).max())
            h_an = (twin.bias(x) + np.array([params.Bp * x[1], params.By * x[3]]) - twin.spin_torques(x, v, t)
                    - twin.slip_torques(x))  # fmt: skip
            h_mj = data.qfrc_bias[iv] - data.qfrc_passive[iv]  # passive: damping, the rotors' spin reaction, the slip
            scale = max(np.abs(h_an).max(), params.m * params.g * max(abs(params.lx), abs(params.lz)), 1e-300)
            err_h = np.maximum(err_h, np.abs(h_mj - h_an) / scale)
            acc = twin.derivative(x[None], v[None], t)[0][[1, 3]]
            err_a = np.maximum(err_a, np.abs(data.qacc[iv] - acc) / max(np.abs(acc).max(), 1e-300))
        b = BOUNDS["terms"]
        for what, e in (("mass matrix", err_m), ("bias, damping, spin reaction", err_h),
                        ("accelerations (rotors, friction)", err_a)):  # fmt: skip
            report.rows.append(Row(f"{label}: {what} (rel.)", "random states", *e, f"<= {b:g}", bool(e.max() <= b)))
        dt = float(model.opt.timestep)
        prof = profiles(duration, dt, vmax, seed)
        names = [n for n in prof if "wind" not in n]  # a member's twin takes no disturbance torques
        volts = np.stack([prof[k][0] for k in names], axis=1)
        x0 = np.concatenate([_initial_states(len(names), seed), np.zeros((len(names), 2))], axis=1)
        mj = simulate_member(model, x0, volts)
        ref = np.empty_like(mj)
        ref[0] = x = x0
        for k in range(volts.shape[0]):
            ref[k + 1] = x = twin.step(x, volts[k], dt, t=k * dt)
        dev = np.abs(mj - ref).max(axis=0)
        bt = BOUNDS["trajectory"]
        for j, name in enumerate(names):
            ok = bool(max(dev[j, 0], dev[j, 2]) <= bt)
            report.rows.append(Row(f"{label}: MuJoCo vs the family's twin", name, dev[j, 0], dev[j, 2],
                                   f"<= {bt:g} rad", ok))  # fmt: skip
        report.rows += _member_convergence(path, twin, vmax, label)
    return report


def _member_convergence(path, twin, vmax, label: str, duration: float = 0.5, dts=(0.004, 0.002, 0.001)) -> list[Row]:
    from scipy.integrate import solve_ivp

    from heli_mj.model.mjcf import load_rig

    # both axes keep turning one way (pitch from −1.5 rad/s, yaw from 2 rad/s, over half a second): any Coulomb
    # friction stays saturated, a smooth flow whose RK4 error goes as dt⁴ (a joint that stops and sticks would
    # not be one; nor is a calibrated member's stiff friction constraint at steps of 8 ms)
    x0 = np.array([[0.3, -1.5, 0.5, 2.0, 0.0, 0.0]])
    v = np.array([[0.3, 0.8]]) * vmax
    sol = solve_ivp(lambda t, y: twin.derivative(y[None], v, t)[0], (0.0, duration), x0[0], method="DOP853",
                    rtol=1e-13, atol=1e-14)  # fmt: skip
    exact = sol.y[:, -1]
    errs = {f"{label}: the family's twin RK4": [], f"{label}: MuJoCo RK4": []}
    for dt in dts:
        n = int(round(duration / dt))
        x = x0
        for k in range(n):
            x = twin.step(x, v, dt, t=k * dt)
        model = load_rig(path, timestep=dt)
        xm = simulate_member(model, x0, np.repeat(v[None], n, 0))[-1, 0]
        errs[f"{label}: the family's twin RK4"].append(np.abs(x[0] - exact)[[0, 2]])
        errs[f"{label}: MuJoCo RK4"].append(np.abs(xm - exact)[[0, 2]])
    lo, hi = BOUNDS["order"]
    rows = []
    for who, e in errs.items():
        e = np.array(e)
        order = np.log(e[:-1] / e[1:]) / np.log(np.array(dts[:-1]) / np.array(dts[1:]))[:, None]
        ok = bool(np.all(order >= lo) and np.all(order <= hi))
        rows.append(Row(f"{who} vs DOP853: order", f"dt {dts[0] * 1e3:g}..{dts[-1] * 1e3:g} ms",
                        float(order.min(axis=0)[0]), float(order.min(axis=0)[1]), f"in [{lo}, {hi}]", ok))  # fmt: skip
    return rows
