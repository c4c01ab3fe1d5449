"""Identification of a family member the thesis record cannot express (``heli-mj identify --rig aero``).

The method is ``heli_mj.identify``'s (windows from the measured state,
Gauss–Newton with the window states eliminated, the same covariance and
identifiability tests); what differs is the model and how it is replayed:

* **the family's analytic twin** (:class:`heli_mj.rig.RigTwin`), which
  ``heli-mj validate --rig`` shows equal to the member's MJCF to round-off,
  steps every window under every parameter set in one compiled call per
  sample (about 0.1 µs an environment-step, against MuJoCo's 2–3);
* **the rotor states** at each window's start are not unknowns: they are
  where the logged volts (clipped to the limits) have driven each rotor's lag
  from rest at the log's first volts, recomputed for every parameter set
  (they depend on the time constants being fitted);
* **parameters** (:data:`MEMBER_FREE`) on a relative log scale around the
  member's values; one that is 0 there starts at :data:`ZERO_START`.

With the moving mass fixed (weighed), scaling every inertia, damping,
friction and thrust coefficient together with the centre-of-mass offset
leaves the motion unchanged but for the centre of mass's own ``m·lz²·sin²θ``
in the yaw inertia, so the offset is fixed by default and the report says so.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from heli_mj.errors import InputError, ParameterError

MEMBER_FREE: tuple[str, ...] = ("Mpp", "Jy", "Jc", "Bp", "By", "Fp", "Fy", "gain_p", "gain_y", "Kpy", "Kyp", "tau_p",
                                "tau_y", "lz", "lx", "Kpp", "Kyy", "m", "g")  # fmt: skip
"""Parameters ``--params`` may free for a member."""
MEMBER_DEFAULT: tuple[str, ...] = ("Mpp", "Bp", "By", "Fp", "Fy", "gain_p", "gain_y", "Kpy", "Kyp", "tau_p", "tau_y")
"""Identified by default: inertias, damping, friction, thrust coefficients (and couplings), motor lags."""
WHY_FIXED = {
    "Jc": "it follows the pitch inertia (Jc − Mpp stays the preset's: a planar beam's inertia about its normal is "
    "that about the pitch axis); freed, the yaw equation's scale (Jc, By, Fy, gain_y, Kyp together) shows only "
    "in the Jc·sinθ·cosθ·φ̇² torque on pitch",
    "Jy": "the yaw inertia's constant part is about 1 % of its cos²θ part (Jc) on the Aero: pitch angles of a few "
    "tenths of a rad cannot tell them apart (the preset's)",
    "lz": "with the mass fixed, scaling every inertia, damping, friction and thrust coefficient with the "
    "centre-of-mass offset changes only m·lz²·sin²θ: the logs do not set both (the preset's offset fixes the scale)",
    "lx": "the preset's (0: the beam balanced along its length)",
    "Kpp": "the rotor arms are geometry (the thrust coefficients carry the scale)",
    "Kyy": "the rotor arms are geometry (the thrust coefficients carry the scale)",
    "m": "weighed",
    "g": "known",
}
ROUND_OFF = 1e-12
"""rad: residuals all this small (a noise-free log of the model itself) end the fit as converged."""
MAX_LOG = 30.0
"""A parameter stays within ``e^±30`` of its start (a step beyond is clipped there, and fails on its cost)."""
ZERO_START = {"Fp": 1e-4, "Fy": 1e-4}
"""Start values (N·m) of parameters that are 0 in the member's MJCF: a log scale needs a non-zero start."""


@dataclass(frozen=True)
class MemberFit:
    """What :func:`identify_member` found.

    Attributes:
      ok: identified (converged, every freed parameter determined).
      names: the freed parameters.
      base, params: the member's parameters and the identified ones (None when not identifiable).
      ci95, std_rel: 95 % interval and relative standard error of each freed parameter.
      not_identifiable: name → why (empty when identified).
      fixed: the parameters held, name → why.
      fit: residual RMS per axis before and after (rad), windows, samples, iterations, seconds, …
    """

    ok: bool
    names: tuple[str, ...]
    base: object
    params: object | None
    ci95: dict
    std_rel: dict
    not_identifiable: dict
    fixed: dict
    fit: dict

    def table(self) -> str:
        lines = []
        if self.params is None:
            lines.append(f"NOT IDENTIFIABLE from these logs ({len(self.not_identifiable)} of {len(self.names)}):")
            lines += [f"  {n}: {why}" for n, why in self.not_identifiable.items()]
        else:
            head = f"{'param':<7} {'base':>12} {'identified':>12} {'95 % interval':>27} {'change':>8}"
            lines += [head, "-" * len(head)]
            for n in self.names:
                b, v = getattr(self.base, n), getattr(self.params, n)
                lo, hi = self.ci95[n]
                rel = f"{100 * (v / b - 1):>+7.1f}%" if b else "    new"
                lines.append(f"{n:<7} {b:>12.6g} {v:>12.6g}   [{lo:>11.6g}, {hi:>11.6g}] {rel}")
        f = self.fit
        lines.append("fixed: " + "; ".join(f"{k} ({why})" for k, why in self.fixed.items()))
        lines.append(
            f"residual RMS: pitch {_mrad(f['rms'][0])} mrad, yaw {_mrad(f['rms'][1])} mrad (base model "
            f"{_mrad(f['rms_base'][0])}, {_mrad(f['rms_base'][1])}); {f['windows']} windows, {f['iterations']} "
            f"iterations, {f['elapsed_s']:.1f} s"
        )
        if not f["converged"]:
            lines.append(f"NOT CONVERGED in {f['iterations']} iterations: the numbers are the last iterate")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        out = {"status": "identified" if self.ok else ("not converged" if self.params else "not identifiable")}
        if self.params is not None:
            out["params"] = {n: {"value": float(getattr(self.params, n)), "ci95": list(self.ci95[n]),
                                 "std_rel": self.std_rel[n], "base": float(getattr(self.base, n))}
                             for n in self.names}  # fmt: skip
            out["all"] = {k: v for k, v in self.params.as_dict().items()}
        out["not_identifiable"] = dict(self.not_identifiable)
        out["fixed"] = dict(self.fixed)
        out["fit"] = self.fit
        return out


def _mrad(v) -> str:
    return "—" if v is None else f"{1e3 * v:.4g}"


def with_inertias(p, **changes):
    """``p`` with ``changes``: ``Jc`` follows ``Mpp`` unless given (``Jc − Mpp`` kept: a planar beam), and the
    friction regularisers follow the new level inertias as MuJoCo's do (``R = (1 − d₀)/d₀ / M(0)`` for a
    diagonal mass matrix)."""
    if "Mpp" in changes and "Jc" not in changes:
        changes = dict(changes, Jc=p.Jc + (changes["Mpp"] - p.Mpp))
    q = dataclasses.replace(p, **changes)
    m_p0 = p.Mpp
    m_y0 = p.Jy + p.Jc + p.m * p.lx * p.lx
    return dataclasses.replace(
        q, Rp=p.Rp * m_p0 / q.Mpp, Ry=p.Ry * m_y0 / (q.Jy + q.Jc + q.m * q.lx * q.lx)
    )


class _TwinReplay:
    """Windows × parameter sets through the family's twin: :meth:`run` as ``identify``'s MuJoCo replay."""

    def __init__(self, records, win, n_sets: int, dt: float, n_sub: int) -> None:
        self.records, self.win, self.n_sets, self.dt, self.n_sub = records, win, n_sets, dt, n_sub
        self.volts = np.ascontiguousarray(np.tile(win.volts, (1, n_sets, 1)))  # (L, S·W, 2)
        self.env_steps = 0

    def rotor_starts(self, p) -> np.ndarray:
        """``(W, 2)`` rotor states at each window's start under ``p``'s lags (:func:`heli_mj.rig.rotor_states`)."""
        from heli_mj.rig import rotor_states

        per_log = [rotor_states(lg.volts, p, self.dt, self.n_sub) for lg in self.records]
        return np.array([per_log[i][s] for i, s in zip(self.win.log, self.win.start)])

    def run(self, sets: Sequence, x0: np.ndarray) -> tuple[np.ndarray, bool]:
        from heli_mj.rig import kernels

        w, n_s = self.win.n, len(sets)
        rk4 = kernels()[0]
        table = np.concatenate([np.repeat(p.table(), w, axis=0) for p in sets])
        x = np.empty((n_s * w, 6))
        x[:, :4] = x0.reshape(-1, 4)
        x[:, 4:] = np.concatenate([self.rotor_starts(p) for p in sets])
        n_l = self.win.steps
        out = np.empty((n_l, n_s * w, 2))
        out[0] = x[:, 0::2][:, :2]
        buf = np.empty_like(x)
        for k in range(n_l - 1):
            rk4(x, self.volts[k, : n_s * w], table, self.dt, self.n_sub, buf)
            x, buf = buf, x
            out[k + 1, :, 0], out[k + 1, :, 1] = x[:, 0], x[:, 2]
        self.env_steps += (n_l - 1) * self.n_sub * n_s * w
        ok = bool(np.all(np.isfinite(out)))
        return out.reshape(n_l, n_s, w, 2).transpose(1, 2, 0, 3), ok


def _lm_step(r: np.ndarray, jg: np.ndarray, jl: np.ndarray, lam: float):
    """A Levenberg–Marquardt step on the parameters and the window states together, damped by
    ``lam·diag`` on both blocks (the states eliminated by the Schur complement): ``(dz, ds, predicted)``.

    Damping the states too keeps a step small where the windows' own states are far from their optimum
    (a trust region on the parameters alone leaves their step undamped).
    """
    a = np.einsum("wrp,wrq->pq", jg, jg)
    b = np.einsum("wrp,wrq->wpq", jg, jl)
    d = np.einsum("wrp,wrq->wpq", jl, jl)
    bg = np.einsum("wrp,wr->p", jg, r)
    bl = np.einsum("wrp,wr->wp", jl, r)
    a_l = a + lam * np.diag(np.maximum(np.diag(a), 1e-300))
    dd = np.einsum("wii->wi", d)
    d_l = d + lam * np.einsum("wi,ij->wij", np.maximum(dd, 1e-300), np.eye(d.shape[1]))
    d_l = d_l + np.einsum("wi,ij->wij", (dd == 0) * 1.0, np.eye(d.shape[1]))  # a state no residual sees stays
    dinv = np.linalg.inv(d_l)
    s_mat = a_l - np.einsum("wpi,wij,wqj->pq", b, dinv, b)
    rhs = -bg + np.einsum("wpi,wij,wj->p", b, dinv, bl)
    dz = np.linalg.solve(0.5 * (s_mat + s_mat.T), rhs)
    ds = -np.einsum("wij,wj->wi", dinv, bl + np.einsum("wpi,p->wi", b, dz))
    jd = np.einsum("wrp,p->wr", jg, dz) + np.einsum("wrq,wq->wr", jl, ds)
    predicted = -float(np.sum(r * jd) + 0.5 * np.sum(jd * jd))
    return dz, ds, predicted


def identify_member(
    logs: Sequence,
    path,
    *,
    params: Sequence[str] = MEMBER_DEFAULT,
    window: float = 1.0,
    max_iter: int = 30,
    progress=None,
) -> MemberFit:
    """Fit a member's parameters to the logs (all sharing one sample period)."""
    from heli_mj import mjlog
    from heli_mj.identify import (
        MIN_WINDOW_SAMPLES,
        STEP_STATE,
        STEP_Z,
        TOLERANCE,
        _check_radians,
        _check_window,
        _covariance,
        _cut,
        _distinct_logs,
        _identifiability,
        _normal_equations,
        rest_angles,
    )  # fmt: skip
    from heli_mj.rig import load_rig, rig_params

    t0 = time.perf_counter()
    names = tuple(n.strip() for n in (params.split(",") if isinstance(params, str) else params) if n.strip())
    for n in names:
        if n not in MEMBER_FREE:
            raise ParameterError(f"--params: unknown parameter {n!r} for this rig; allowed: {', '.join(MEMBER_FREE)}")
    if len(set(names)) != len(names) or not names:
        raise ParameterError("--params: name each parameter once (at least one)")
    with mjlog.quiet():
        base = rig_params(load_rig(path))
    records = _distinct_logs(logs)
    for lg in records:
        _check_radians(lg)
    period = records[0].period
    for lg in records[1:]:
        if abs(lg.period - period) > 1e-6 * period:
            raise InputError(f"{lg.source}: sampled every {lg.period:.6g} s, {records[0].source} every {period:.6g} s: "
                             "the logs of one fit must share a sample period")  # fmt: skip
    _check_window(window, period)
    if any(lg.n < MIN_WINDOW_SAMPLES for lg in records):
        raise InputError("a log is too short to identify from (at least 20 samples)")
    n_sub = max(1, math.ceil(period / 1e-3 - 1e-9))
    dt = period / n_sub
    win = _cut(records, window, period, rest_angles(base.lx, base.lz))
    start = {n: (getattr(base, n) or ZERO_START.get(n, 0.0)) for n in names}
    zero = [n for n in names if start[n] == 0.0]
    if zero:
        raise ParameterError(f"{zero[0]} is 0 in the member's MJCF: give it a non-zero start value there")
    sim_base = dataclasses.replace(base, Vp_max=base.Vp_max, Vy_max=base.Vy_max)
    b0 = np.array([start[n] for n in names])
    p = len(names)

    def at(z):
        vals = {n: float(b0[i] * math.exp(min(max(z[i], -MAX_LOG), MAX_LOG))) for i, n in enumerate(names)}
        return with_inertias(sim_base, **vals)

    mask = win.weight
    n_axis = np.maximum(mask.sum(axis=(0, 1)), 1)
    n_w = win.n
    dof = max(1, int(mask.sum()) - p - 4 * n_w)
    fixed_states = np.repeat(~win.axes, 2, axis=1)
    trial = _TwinReplay(records, win, 1, dt, n_sub)
    jac = _TwinReplay(records, win, p + 4, dt, n_sub)

    def residual(z, s):
        ang, ok = trial.run([at(z)], s[None])
        return ((win.observe(ang)[0] - win.angles) * mask).reshape(n_w, -1) if ok else None

    def jacobian(z, s, r):
        sets = []
        for i in range(p):
            e = z.copy()
            e[i] += STEP_Z
            sets.append(at(e))
        sets += [at(z)] * 4
        x0 = np.repeat(s[None], p + 4, axis=0)
        for j in range(4):
            x0[p + j, :, j] += STEP_STATE[j]
        ang, ok = jac.run(sets, x0)
        if not ok:
            raise InputError("the model became unstable while differentiating: the logs or the start are far off")
        rr = ((win.observe(ang) - win.angles[None]) * mask[None]).reshape(p + 4, n_w, -1)
        jg = np.moveaxis((rr[:p] - r[None]) / STEP_Z, 0, -1)
        jl = np.where(fixed_states[:, None, :], 0.0, np.moveaxis((rr[p:] - r[None]) / STEP_STATE[:, None, None], 0, -1))
        return jg, jl

    z, s = np.zeros(p), win.x0.copy()
    r = residual(z, s)
    if r is None:
        raise InputError("the member's replay of the logs is unstable: check units (V, rad) and signs")
    r_base = r.copy()
    cost = 0.5 * float(np.sum(r * r))
    lam, iterations, converged = 1e-3, 0, False
    for it in range(max_iter):
        jg, jl = jacobian(z, s, r)
        s_mat, rhs, b_blk, dinv, bl = _normal_equations(r, jg, jl)
        sigma2 = 2 * cost / dof
        accepted = False
        for _ in range(16):
            dz, ds, predicted = _lm_step(r, jg, jl, lam)
            r_new = residual(z + dz, s + ds)
            c_new = math.inf if r_new is None else 0.5 * float(np.sum(r_new * r_new))
            if c_new < cost:
                accepted = True
                lam = max(lam / 3.0, 1e-9)
                break
            lam *= 8.0
        iterations = it + 1
        if not accepted:
            converged = True  # no damped step lowers the cost: a minimum to round-off
            break
        z, s, r, gain_c, cost = z + dz, s + ds, r_new, cost - c_new, c_new
        if progress:
            rms = np.sqrt(np.sum(r.reshape(n_w, -1, 2) ** 2, axis=(0, 1)) / n_axis)
            progress(f"iteration {iterations}: residual RMS pitch {1e3 * rms[0]:.4g} mrad, yaw {1e3 * rms[1]:.4g} "
                     f"mrad, step {np.abs(dz).max():.2e}, {time.perf_counter() - t0:.1f} s")  # fmt: skip
        exact = cost <= 0.5 * ROUND_OFF**2 * float(mask.sum())  # residuals at round-off: nothing left to fit
        if exact or (gain_c <= TOLERANCE * sigma2 and predicted <= 2 * TOLERANCE * sigma2):
            converged = True
            jg, jl = jacobian(z, s, r)
            s_mat, rhs, b_blk, dinv, bl = _normal_equations(r, jg, jl)
            break
    else:
        jg, jl = jacobian(z, s, r)
        s_mat, rhs, b_blk, dinv, bl = _normal_equations(r, jg, jl)
    cov, *_rest = _covariance(r, jg, jl, s_mat, b_blk, dinv, win, dof, period, None)
    t_q = _rest[2]
    lacking, _subset = _identifiability(list(names), s_mat, cov, t_q)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    axes = win.axes.any(axis=0)
    rms = np.sqrt(np.sum(r.reshape(n_w, -1, 2) ** 2, axis=(0, 1)) / n_axis)
    rms_b = np.sqrt(np.sum(r_base.reshape(n_w, -1, 2) ** 2, axis=(0, 1)) / n_axis)
    fit = {
        "rms": [float(v) if a else None for v, a in zip(rms, axes)],
        "rms_base": [float(v) if a else None for v, a in zip(rms_b, axes)],
        "windows": n_w, "samples": int(win.mask.sum()), "iterations": iterations, "converged": converged,
        "window_s": float(np.median(win.length) * period), "physics_step_s": dt,
        "env_steps": int(trial.env_steps + jac.env_steps), "elapsed_s": time.perf_counter() - t0,
        "model": "the family's analytic twin (equal to the MJCF to round-off: heli-mj validate --rig)",
    }  # fmt: skip
    fixed = {n: WHY_FIXED.get(n, "the preset's") for n in MEMBER_FREE if n not in names}
    fit["last_iterate"] = {n: float(getattr(at(z), n)) for n in names}
    if lacking:
        return MemberFit(False, names, base, None, {}, {}, lacking, fixed, fit)
    ident = at(z)
    ci = {}
    for i, n in enumerate(names):
        v = getattr(ident, n)
        lo, hi = v * math.exp(-t_q * std[i]), v * math.exp(t_q * std[i])
        ci[n] = (min(lo, hi), max(lo, hi))
    return MemberFit(converged, names, base, ident, ci, dict(zip(names, map(float, std))), {}, fixed, fit)


def member_xml(params, base_path) -> str:
    """The member's MJCF with ``params`` written into its named elements (inertias, damping, friction, rotors)."""
    import xml.etree.ElementTree as ET

    from heli_mj.rig import load_rig

    model = load_rig(base_path)
    a_x = float(model.body_inertia[model.body("beam").id][0])
    text = open(base_path, encoding="utf-8").read()
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.fromstring(text, parser=parser)

    def named(tag, name):
        el = root.find(f".//{tag}[@name='{name}']")
        if el is None:
            raise InputError(f"{base_path}: no <{tag} name={name!r}> to write into")
        return el

    num = lambda v: repr(float(v))  # noqa: E731
    p = params
    jp = p.Mpp - p.m * (p.lx**2 + p.lz**2)
    a_z = a_x + p.Jc
    if jp <= 0 or a_x + jp < a_z * (1 - 1e-12) or p.Jy - a_x <= 0:
        raise ParameterError(
            f"the identified inertias (Mpp {p.Mpp:.6g}, Jy {p.Jy:.6g}, Jc {p.Jc:.6g}) are no rigid beam's: "
            "fix Jc or Jy and identify again"
        )
    beam = named("body", "beam").find("inertial")
    beam.set("pos", f"{num(p.lx)} 0 {num(p.lz)}")
    beam.set("mass", num(p.m))
    beam.set("diaginertia", f"{num(a_x)} {num(jp)} {num(a_z)}")
    named("body", "yaw_frame").find("inertial").set("diaginertia", " ".join([num(p.Jy - a_x)] * 3))
    named("joint", "pitch").set("damping", num(p.Bp))
    named("joint", "pitch").set("frictionloss", num(p.Fp))
    named("joint", "yaw").set("damping", num(p.By))
    named("joint", "yaw").set("frictionloss", num(p.Fy))
    for act, gain, tau, k_own, k_cross in (("Vp", p.gain_p, p.tau_p, p.Kpp, p.Kyp), ("Vy", p.gain_y, p.tau_y, p.Kyy,
                                                                                   p.Kpy)):  # fmt: skip
        el = named("general", act)
        site = named("site", "pitch_rotor" if act == "Vp" else "yaw_rotor")
        arm = abs(float(site.get("pos").split()[0]))
        el.set("gainprm", num(gain * k_own / arm))
        el.set("gear", f"0 0 1 0 0 {num(k_cross / k_own * arm)}")
        el.set("dynprm", num(tau))
    return ET.tostring(root, encoding="unicode") + "\n"


def predict_twin(lg, params, window: float = 1.0) -> dict:
    """``heli-mj predict``'s two figures for one log on a member's parameters, through the family's twin.

    The same windows, starting states, rotor states and filter as :func:`heli_mj.predict.predict` on the
    member's MJCF (which the twin equals to round-off). Returns ``{"window_rms": [θ, φ], "free_run_rms":
    [θ, φ], "windowed": (n, 2), "free_run": (n, 2)}`` (None for an axis the log lacks).
    """
    from heli_mj.identify import assemble_windows, rest_angles

    m = int(round(window / lg.period))
    if m < 2:
        raise ParameterError(f"window {window:g} s is under 2 samples of {lg.source}")
    n_sub = max(1, math.ceil(lg.period / 1e-3 - 1e-9))
    dt = lg.period / n_sub
    rest = rest_angles(params.lx, params.lz)
    out = {}
    for key, starts in (("windowed", np.arange(0, lg.n, m)), ("free_run", np.array([0]))):
        lengths = np.minimum(m if key == "windowed" else lg.n, lg.n - starts)
        win = assemble_windows([lg], np.zeros(starts.size, dtype=int), starts, lengths, lg.period,
                               smooth_angles=False, rest=rest)  # fmt: skip
        ang, ok = _TwinReplay([lg], win, 1, dt, n_sub).run([params], win.x0[None])
        ang = win.observe(ang)[0]
        pred = np.full((lg.n, 2), np.nan)
        for w in range(win.n):
            s0, n = int(starts[w]), int(lengths[w])
            pred[s0 : s0 + n] = ang[w, :n]
        pred[:, ~np.array(lg.axes)] = np.nan
        out[key] = pred
        err = pred - lg.angles
        out[key.replace("windowed", "window") + "_rms"] = [
            float(np.sqrt(np.mean(err[:, a] ** 2))) if lg.axes[a] and ok else None for a in range(2)
        ]
    return out
