"""Gauss–Newton on window residuals with the window states eliminated (the Schur complement, as in bundle
adjustment): the normal equations every rig's fit forms, and the two ways a step is kept trusted.

* :func:`gauss_newton`: a trust region on the parameters (:func:`tr_step`), then, with an encoder model,
  chord steps on the quantised residuals (:func:`quantised_chords`) — the thesis rig's fit;
* :func:`levenberg_marquardt`: damping on the parameters and the window states alike (:func:`lm_step`), with a
  weak pull towards the start — a family member's fit, whose held or poorly started window states a trust
  region on the parameters alone leaves undamped (``docs/identification.md``).

Both take an objective (:class:`Residuals`: the residuals and their Jacobian, each one batched replay) and
return a :class:`Fit`; neither knows which rig it fits.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from heli_mj.sim.sensors import quantise
from heli_mj.sysid._windows import Windows

MAX_CHORD = 8
"""Largest number of chord steps on the quantised residuals."""
TOLERANCE = 5e-3
"""Converged when a Gauss–Newton step would lower the cost by less than this × σ² (a step of a tenth of the
standard errors: ``½·0.1² = 5e-3``)."""


class Residuals(Protocol):
    """What the solvers need of an objective (:class:`heli_mj.sysid._stages.Objective`, or a test's stand-in).

    ``prob`` has ``dof`` (residual degrees of freedom), ``win.n`` (windows), ``n_axis`` (``(2,)`` residuals
    per axis) and, for the chord steps and :func:`levenberg_marquardt`, ``quantum``, ``q_offset``, ``win`` and
    ``weight`` (:class:`heli_mj.sysid._stages.Problem`).
    """

    prob: object

    def residual(self, z: np.ndarray, s: np.ndarray) -> np.ndarray | None:
        """``(W, 2L)`` residuals, rad, at relative parameters ``z`` and window states ``s``; None: not physical."""

    def jacobian(self, z: np.ndarray, s: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(jg, jl)``: ``(W, 2L, p)`` and ``(W, 2L, 4)`` derivatives of the residuals ``r`` at ``(z, s)``."""


@dataclass(frozen=True)
class Fit:
    """Where the fit ends, with what the covariance needs.

    Attributes:
      z: ``(p,)`` the relative parameters (log scale, dimensionless).
      s: ``(W, 4)`` the window states ``[θ, θ̇, φ, φ̇]``, rad and rad/s.
      r: ``(W, 2L)`` the residuals of the (smooth) predictions at ``(z, s)``, rad.
      r_fit: the residuals the fit is judged on, rad: ``r``, or those of the
        quantised predictions after the chord steps.
      cost: ``½·Σ r_fit²``, rad².
      iterations: Gauss–Newton iterations taken.
      converged: whether they converged (else the last iterate).
      chord: chord steps on the quantised residuals.
      jg, jl: the Jacobian the covariance uses (:meth:`Residuals.jacobian`).
      s_mat, b_blk, dinv: the reduced normal equations at ``r_fit`` (:func:`normal_equations`).
      prior: with a pull towards the start (:func:`levenberg_marquardt`), whether the fit ended with it
        (``kept``) or without (``released``); None: no pull.
    """

    z: np.ndarray
    s: np.ndarray
    r: np.ndarray
    r_fit: np.ndarray
    cost: float
    iterations: int
    converged: bool
    chord: int
    jg: np.ndarray
    jl: np.ndarray
    s_mat: np.ndarray
    b_blk: np.ndarray
    dinv: np.ndarray
    prior: str | None = None


@dataclass(frozen=True)
class Step:
    """An accepted trust-region step: ``dz`` ``(p,)``, ``ds`` ``(W, 4)``, the residuals ``r`` (rad) and
    ``cost`` (rad²) after it, the multiplier ``mu`` (0: the full Gauss–Newton step), the ``predicted``
    decrease of the cost (rad²) and ``rho``, the actual decrease over the predicted one."""

    dz: np.ndarray
    ds: np.ndarray
    r: np.ndarray
    cost: float
    mu: float
    predicted: float
    rho: float


def rms(r: np.ndarray, n_w: int, n_axis: np.ndarray) -> np.ndarray:
    """``(2,)`` per-axis RMS of residuals ``r`` ``(W, 2L)`` over ``n_axis`` residuals each, rad."""
    return np.sqrt(np.sum(r.reshape(n_w, -1, 2) ** 2, axis=(0, 1)) / n_axis)


def yaw_unit(win) -> str:
    """The unit of the yaw's residuals in progress lines: ``mrad``; ``mrad/s`` where every log gives the yaw by
    its rate alone; both, pooled, where some do."""
    only = getattr(win, "rate_only", None)
    if only is None or not only[:, 1].any():
        return "mrad"
    return "mrad/s" if only[win.axes[:, 1], 1].all() else "mrad and mrad/s pooled"


def quantised(r: np.ndarray, win: Windows, quantum: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """The residual of quantised predictions: ``Q(ŷ) − y`` from ``r = ŷ − y`` ``(W, 2L)``."""
    n_w, n_l = win.mask.shape
    qpred = quantise(r.reshape(n_w, n_l, 2) + win.angles, quantum[:, None, :], offset[:, None, :])
    return ((qpred - win.angles) * win.weight).reshape(n_w, -1)


# ------------------------------------------------------- the normal equations
def blocks(r: np.ndarray, jg: np.ndarray, jl: np.ndarray) -> tuple[np.ndarray, ...]:
    """The blocks of the full normal equations: ``(A, B, D, bg, bl)``.

    ``r`` ``(W, R)``, ``jg`` ``(W, R, p)``, ``jl`` ``(W, R, 4)``: ``A = Σ jgᵀjg`` ``(p, p)``, per window
    ``B_w = jg_wᵀjl_w`` ``(W, p, 4)`` and ``D_w = jl_wᵀjl_w`` ``(W, 4, 4)``, ``bg = Σ jgᵀr`` ``(p,)``,
    ``bl_w = jl_wᵀr_w`` ``(W, 4)``.
    """
    a = np.einsum("wrp,wrq->pq", jg, jg)
    b = np.einsum("wrp,wrq->wpq", jg, jl)
    d = np.einsum("wrp,wrq->wpq", jl, jl)
    bg = np.einsum("wrp,wr->p", jg, r)
    bl = np.einsum("wrp,wr->wp", jl, r)
    return a, b, d, bg, bl


def reduced(
    a: np.ndarray, b: np.ndarray, dinv: np.ndarray, bg: np.ndarray, bl: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The window states eliminated: ``S = A − Σ B_w·Dinv_w·B_wᵀ`` and ``rhs = −bg + Σ B_w·Dinv_w·bl_w``."""
    s_mat = a - np.einsum("wpi,wij,wqj->pq", b, dinv, b)
    rhs = -bg + np.einsum("wpi,wij,wj->p", b, dinv, bl)
    return s_mat, rhs


def normal_equations(r: np.ndarray, jg: np.ndarray, jl: np.ndarray):
    """Reduced normal equations with the window states eliminated (Schur complement).

    ``r`` ``(W, R)``, ``jg`` ``(W, R, p)``, ``jl`` ``(W, R, 4)``. Returns
    ``(S, rhs, B, Dinv, bl)``: the global step solves ``S·dz = rhs``, then
    ``ds_w = −Dinv_w·(bl_w + B_wᵀ·dz)``.
    """
    a, b, d, bg, bl = blocks(r, jg, jl)
    dinv = np.linalg.pinv(d, hermitian=True)
    s_mat, rhs = reduced(a, b, dinv, bg, bl)
    return 0.5 * (s_mat + s_mat.T), rhs, b, dinv, bl


def window_steps(dinv: np.ndarray, bl: np.ndarray, b_blk: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """The window states' step ``(W, 4)`` that goes with the parameters' step ``dz``: ``−Dinv_w·(bl_w + B_wᵀ·dz)``."""
    return -np.einsum("wij,wj->wi", dinv, bl + np.einsum("wpi,p->wi", b_blk, dz))


# ------------------------------------------------------------- trust region
def tr_step(s_mat: np.ndarray, rhs: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    """Minimise ``½·dᵀSd − rhsᵀd`` subject to ``|d| ≤ radius``: ``(S + μI)·d = rhs``; returns (d, μ).

    Directions of (numerically) zero information are left out of the step: the
    data say nothing there (the identifiability check reports them).
    """
    ev, vec = np.linalg.eigh(s_mat)
    keep = ev > 1e-12 * max(float(ev.max()), 1e-300)
    c = np.where(keep, vec.T @ rhs, 0.0)
    ev = np.where(keep, ev, 1.0)

    def step(mu: float) -> np.ndarray:
        return vec @ (c / (ev + mu))

    d = step(0.0)
    if np.linalg.norm(d) <= radius:
        return d, 0.0
    lo, hi = 0.0, max(float(ev.max()), 1e-30)
    while np.linalg.norm(step(hi)) > radius:
        hi *= 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.linalg.norm(step(mid)) > radius:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-9 * hi:
            break
    return step(hi), hi


def trust_region_step(
    obj: Residuals, z: np.ndarray, s: np.ndarray, cost: float, normal: tuple, radius: float
) -> tuple[Step | None, float]:
    """A step that lowers the cost, from the reduced normal equations ``normal`` (:func:`normal_equations`).

    Tries up to 12 radii (relative units): a step whose actual decrease is below a
    quarter of the predicted one shrinks the radius to a quarter of its length, one
    above three quarters that the radius limited doubles it. Returns the accepted
    step (None when none lowers the cost) and the radius to start from next.
    """
    s_mat, rhs, b_blk, dinv, bl = normal
    for _ in range(12):
        dz, mu = tr_step(s_mat, rhs, radius)
        ds = window_steps(dinv, bl, b_blk, dz)
        predicted = float(rhs @ dz - 0.5 * dz @ s_mat @ dz)
        r_new = obj.residual(z + dz, s + ds)
        c_new = math.inf if r_new is None else 0.5 * float(np.sum(r_new * r_new))
        rho = (cost - c_new) / predicted if predicted > 0 else -1.0
        if rho < 0.25:
            radius = 0.25 * float(np.linalg.norm(dz))
        elif rho > 0.75 and mu > 0:
            radius *= 2.0
        if rho > 0:
            return Step(dz, ds, r_new, c_new, mu, predicted, rho), radius
    return None, radius


def gauss_newton(
    obj: Residuals,
    z: np.ndarray,
    s: np.ndarray,
    r: np.ndarray,
    max_iter: int,
    progress: Callable[[str], None] | None,
    t_start: float,
) -> Fit:
    """Gauss–Newton with a trust region from ``(z, s)`` with residuals ``r``, the window states eliminated.

    Converged when the full Gauss–Newton step would lower the cost by less than
    :data:`TOLERANCE` × σ², when no step lowers it, or after a full step that
    small (its Jacobian, taken before the step, then serves the covariance).
    After ``max_iter`` iterations the Jacobian is taken at the last iterate.
    ``t_start`` (``time.perf_counter()``, s) times the progress lines.
    """
    prob = obj.prob
    cost = 0.5 * float(np.sum(r * r))
    radius = 0.5
    iterations = 0
    converged = False
    for it in range(max_iter):
        jg, jl = obj.jacobian(z, s, r)
        s_mat, rhs, b_blk, dinv, bl = normal_equations(r, jg, jl)
        sigma2 = 2 * cost / prob.dof
        dz_gn, _ = tr_step(s_mat, rhs, math.inf)  # the Gauss-Newton step: is there anything left to gain?
        gain = float(rhs @ dz_gn - 0.5 * dz_gn @ s_mat @ dz_gn)
        if gain <= TOLERANCE * sigma2 or np.abs(dz_gn).max() < 1e-10 or cost == 0.0:
            converged = True
            break
        step, radius = trust_region_step(obj, z, s, cost, (s_mat, rhs, b_blk, dinv, bl), radius)
        iterations = it + 1
        if step is None:
            converged = True  # no step decreases the cost: the iterate is a minimum to round-off
            break
        z, s, r, cost = z + step.dz, s + step.ds, step.r, step.cost
        if progress:
            per_axis = rms(r, prob.win.n, prob.n_axis)
            progress(
                f"iteration {iterations}: residual RMS pitch {1e3 * per_axis[0]:.4g} mrad, "
                f"yaw {1e3 * per_axis[1]:.4g} {yaw_unit(prob.win)}, "
                f"step {np.abs(step.dz).max():.2e} (relative), {time.perf_counter() - t_start:.1f} s"
            )
        if step.mu == 0.0 and step.predicted <= TOLERANCE * 2 * cost / prob.dof and step.rho > 0.5:
            # a full Gauss-Newton step smaller than a tenth of the standard errors: the Jacobian
            # before it serves the covariance (it changes by O(step))
            converged = True
            break
    else:
        jg, jl = obj.jacobian(z, s, r)
        s_mat, rhs, b_blk, dinv, bl = normal_equations(r, jg, jl)
    return Fit(z, s, r, r, cost, iterations, converged, 0, jg, jl, s_mat, b_blk, dinv)


def quantised_chords(obj: Residuals, fit: Fit, progress: Callable[[str], None] | None, t_start: float) -> Fit:
    """The measurement model ``y = Q(x) + n``: compare the angles with quantised predictions.

    Up to :data:`MAX_CHORD` chord steps with the fit's last Jacobian (the
    quantised residual has no derivative of its own), until a step's predicted
    decrease is below :data:`TOLERANCE` × σ²; the normal equations are then
    formed at the quantised residuals.
    """
    prob = obj.prob
    win, quantum, q_offset = prob.win, prob.quantum, prob.q_offset
    z, s, r, jg, jl = fit.z, fit.s, fit.r, fit.jg, fit.jl
    r_fit, chord = quantised(r, win, quantum, q_offset), 0
    for _ in range(MAX_CHORD):
        s_mat, rhs, b_blk, dinv, bl = normal_equations(r_fit, jg, jl)
        dz, _ = tr_step(s_mat, rhs, math.inf)
        ds = window_steps(dinv, bl, b_blk, dz)
        sigma2_q = max(float(np.sum(r_fit * r_fit)) / prob.dof, 1e-300)
        r_new = obj.residual(z + dz, s + ds)
        if r_new is None:
            break
        z, s, r = z + dz, s + ds, r_new
        r_fit = quantised(r, win, quantum, q_offset)
        chord += 1
        if progress:
            per_axis = rms(r_fit, win.n, prob.n_axis)
            progress(
                f"quantised predictions, step {chord}: residual RMS pitch {1e3 * per_axis[0]:.4g} mrad, "
                f"yaw {1e3 * per_axis[1]:.4g} {yaw_unit(win)}, {time.perf_counter() - t_start:.1f} s"
            )
        if float(dz @ s_mat @ dz) <= 2 * TOLERANCE * sigma2_q:
            break
    s_mat, _rhs, b_blk, dinv, _bl = normal_equations(r_fit, jg, jl)
    cost = 0.5 * float(np.sum(r_fit * r_fit))
    return dataclasses.replace(fit, z=z, s=s, r=r, r_fit=r_fit, cost=cost, chord=chord, s_mat=s_mat, b_blk=b_blk,
                               dinv=dinv)  # fmt: skip


# ---------------------------------------------------------- Levenberg–Marquardt
def lm_step(r: np.ndarray, jg: np.ndarray, jl: np.ndarray, lam: float, mu: float = 0.0, z: np.ndarray | None = None,
            project: Callable[[np.ndarray], np.ndarray] | None = None):  # fmt: skip
    """A Levenberg–Marquardt step on the parameters and the window states together, damped by
    ``lam·diag`` on both blocks (the states eliminated by the Schur complement): ``(dz, ds, predicted)``.

    Damping the states too keeps a step small where the windows' own states are far from their optimum
    (a trust region on the parameters alone leaves their step undamped). ``mu``, ``z``: the pull
    ``½·mu·|z|²`` towards the start (:func:`levenberg_marquardt`). ``project``: where ``z + dz`` may pass a
    physical bound, the point on it; the window states' step and the predicted decrease are then the projected
    step's.
    """
    a, b, d, bg, bl = blocks(r, jg, jl)
    if mu:
        a = a + mu * np.eye(a.shape[0])
        bg = bg + mu * z
    a_l = a + lam * np.diag(np.maximum(np.diag(a), 1e-300))
    dd = np.einsum("wii->wi", d)
    d_l = d + lam * np.einsum("wi,ij->wij", np.maximum(dd, 1e-300), np.eye(d.shape[1]))
    d_l = d_l + np.einsum("wi,ij->wij", (dd == 0) * 1.0, np.eye(d.shape[1]))  # a state no residual sees stays
    dinv = np.linalg.inv(d_l)
    s_mat, rhs = reduced(a_l, b, dinv, bg, bl)
    sym = 0.5 * (s_mat + s_mat.T)
    dz = np.linalg.solve(sym, rhs)
    if project is not None:  # the parameters a bound stops held on it, the others' step solved again around them
        z0 = np.zeros_like(dz) if z is None else z
        held = np.zeros(len(dz), dtype=bool)
        for _ in range(len(dz)):
            trial = z0 + dz
            target = project(trial)
            stopped = (target != trial) & ~held
            if not stopped.any():
                break
            held |= stopped
            dz = np.where(stopped, target - z0, dz)
            free = ~held
            if free.any():
                dz[free] = np.linalg.solve(sym[np.ix_(free, free)], rhs[free] - sym[np.ix_(free, held)] @ dz[held])
        trial = z0 + dz  # a bound that moved with the others' re-solved step (Jc's with Mpp): onto it once more
        target = project(trial)
        dz = np.where(target != trial, target - z0, dz)
    ds = window_steps(dinv, bl, b, dz)
    jd = np.einsum("wrp,p->wr", jg, dz) + np.einsum("wrq,wq->wr", jl, ds)
    predicted = -float(np.sum(r * jd) + 0.5 * np.sum(jd * jd))
    if mu:
        predicted -= float(mu * (z @ dz) + 0.5 * mu * (dz @ dz))
    return dz, ds, predicted


def levenberg_marquardt(
    obj: Residuals,
    z: np.ndarray,
    s: np.ndarray,
    r: np.ndarray,
    share: float,
    budget: int,
    progress: Callable[[str], None] | None,
    t_start: float,
    round_off: float,
) -> Fit:
    """Levenberg–Marquardt from ``(z, s)`` with residuals ``r`` for at most ``budget`` iterations.

    ``share``: the pull towards the start, ``½·mu·|z|²`` with ``mu = share·Σr²`` re-estimated at every
    iteration (0: none). Each iteration tries up to 16 dampings (divided by 3 after a step that lowers the
    cost, multiplied by 8 after one that does not). Converged when no damped step lowers the cost, when the
    residuals are all below ``round_off`` (rad), or when a step lowered the cost, and predicted to, by less than
    :data:`TOLERANCE` × σ². A trial step past a physical bound is moved onto it (``obj.project``, where the
    objective has one), so the other parameters' steps are not shrunk to keep inside it. The Jacobian and the
    normal equations are taken at the last iterate.
    """
    prob = obj.prob
    n_w, n_axis, dof = prob.win.n, prob.n_axis, prob.dof
    project = getattr(obj, "project", None)
    lam, iterations, converged = 1e-3, 0, False
    for it in range(budget):
        jg, jl = obj.jacobian(z, s, r)
        data_cost = 0.5 * float(np.sum(r * r))
        sigma2 = 2 * data_cost / dof
        mu = share * 2.0 * data_cost
        cost = data_cost + 0.5 * mu * float(z @ z)
        accepted = False
        for _ in range(16):
            dz, ds, predicted = lm_step(r, jg, jl, lam, mu, z, project)  # past a physical bound: along it
            zn = z + dz
            r_new = obj.residual(zn, s + ds)
            c_new = math.inf if r_new is None else 0.5 * float(np.sum(r_new * r_new)) + 0.5 * mu * float(zn @ zn)
            if c_new < cost:
                accepted = True
                lam = max(lam / 3.0, 1e-9)
                break
            lam *= 8.0
        iterations = it + 1
        if not accepted:
            converged = True  # no damped step lowers the cost: a minimum to round-off
            break
        z, s, r, gain_c = z + dz, s + ds, r_new, cost - c_new
        if progress:
            per_axis = rms(r, n_w, n_axis)
            progress(f"iteration {iterations}: residual RMS pitch {1e3 * per_axis[0]:.4g} mrad, yaw "
                     f"{1e3 * per_axis[1]:.4g} {yaw_unit(prob.win)}, step {np.abs(dz).max():.2e}, "
                     f"{time.perf_counter() - t_start:.1f} s")  # fmt: skip
        exact = 0.5 * float(np.sum(r * r)) <= 0.5 * round_off**2 * float(prob.weight.sum())  # residuals at round-off
        if exact or (gain_c <= TOLERANCE * sigma2 and predicted <= 2 * TOLERANCE * sigma2):
            converged = True
            break
    jg, jl = obj.jacobian(z, s, r)
    s_mat, _rhs, b_blk, dinv, _bl = normal_equations(r, jg, jl)
    return Fit(z, s, r, r, 0.5 * float(np.sum(r * r)), iterations, converged, 0, jg, jl, s_mat, b_blk, dinv)
