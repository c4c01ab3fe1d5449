"""The freed parameters' uncertainty at the end of a fit, and whether the logs determine them: the same
intervals and identifiability tests for every rig (``docs/identification.md`` says why these).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from heli_mj.sim.sensors import quantisation_variance
from heli_mj.sysid._solve import Fit
from heli_mj.sysid._windows import Windows

NULL_EIGENVALUE = 1e-9
"""An eigenvalue of the normalised information matrix below this is a null direction."""
MAX_EFOLDS = 700.0
"""The most e-folds an interval's exponent is taken to (``exp(700)`` ≈ 1e304: a parameter the logs hardly see spans
the floats without overflowing)."""
MAX_RELATIVE_HALF_WIDTH = 0.5
"""A 95 % interval wider than ±50 % of the value means the logs do not determine the parameter."""
WIDE = "the logs determine it only to"
"""How the reason of a parameter whose interval is too wide begins (the others: it is not determined at all)."""
Z95 = 1.959963984540054  # the normal distribution's 97.5 % quantile
HAC_LAGS = 0.1
"""s, the lags over which the residuals' autocorrelation is summed (an encoder count lingers ~50 ms at a turn)."""


@dataclass(frozen=True)
class Uncertainty:
    """The freed parameters' uncertainty at the end of the fit (relative log scale, dimensionless).

    Attributes:
      cov: ``(p, p)`` the covariance the intervals use (:func:`covariance`).
      cov_white: ``(p, p)`` the white-noise covariance ``σ²·S⁻¹``.
      cov_cluster: ``(p, p)`` the window-clustered sandwich, or None (too few windows).
      t_q: the quantile of the 95 % intervals.
      iat: per axis, the residuals' integrated autocorrelation time, in samples.
      std: ``(p,)`` standard errors of ``log(p)``.
      corr: ``(p, p)`` correlation matrix.
      info_eig: eigenvalues of the information matrix normalised to a unit diagonal.
      lacking: name → why, the parameters these logs do not determine (empty: all determined).
      subset: when something is lacking, a subset of the freed parameters the logs do determine.
      degenerate: whether what is lacking is exact (a parameter the residuals do not depend on, or a null
        combination: holding those outside ``subset`` determines the rest), rather than intervals too wide.
    """

    cov: np.ndarray
    cov_white: np.ndarray
    cov_cluster: np.ndarray | None
    t_q: float
    iat: list
    std: np.ndarray
    corr: np.ndarray
    info_eig: np.ndarray
    lacking: dict[str, str]
    subset: tuple[str, ...]
    degenerate: bool = False


def uncertainty(prob, fit: Fit) -> Uncertainty:
    """Covariance and identifiability from the fit's Jacobian with the window states profiled out.

    ``prob``: the problem fitted (:class:`heli_mj.sysid._stages.Problem`: its ``names``, ``win``, ``dof``,
    ``period`` and encoder ``quantum``). With quantised predictions the residual variance is floored at the
    quantisation error's ``q²/12`` (:func:`covariance`).
    """
    floor = quantisation_variance(prob.quantum) if prob.quantum.any() else None
    cov, cov_white, cov_cluster, t_q, iat = covariance(
        fit.r_fit, fit.jg, fit.jl, fit.s_mat, fit.b_blk, fit.dinv, prob.win, prob.dof, prob.period, floor
    )
    lacking, subset = identifiability(prob.names, fit.s_mat, cov, t_q)
    degenerate = bool(lacking) and any(not why.startswith(WIDE) for why in lacking.values())
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = cov / np.outer(np.where(std > 0, std, 1), np.where(std > 0, std, 1))
    info_eig = normalised_eigenvalues(fit.s_mat)
    return Uncertainty(cov, cov_white, cov_cluster, t_q, iat, std, corr, info_eig, lacking, subset, degenerate)


def covariance(r, jg, jl, s_mat, b_blk, dinv, win: Windows, dof: int, period: float, floor=None):
    """Covariance of the relative parameters and the t quantile.

    Returns ``(cov, cov_white, cov_cluster, t, iat)``:

    * ``cov_white``: ``σ²·S⁻¹`` (one residual variance, white residuals);
    * the correlated-residual estimate: per axis the residual variance times
      its integrated autocorrelation time (Bartlett weights over
      :data:`HAC_LAGS` seconds), i.e. a Newey–West sandwich for sensitivities
      that are smooth on that scale: quantisation errors that linger while an
      angle turns count as the fewer independent samples they are;
    * ``cov_cluster``: a sandwich with the windows as independent clusters
      (None with fewer windows than parameters + 2);
    * ``cov``: per parameter the largest of the last two standard errors, with
      the correlations of the autocorrelation estimate.

    ``floor`` ``(W, 2)``: with a quantiser model, the per-axis residual variance
    is taken no lower than a uniform quantisation error's (``q²/12``): exact
    encoder counts explain the angles to within a count, and their residuals
    would otherwise promise more than a linearised interval can keep.
    """
    from scipy.special import stdtrit  # scipy.stats takes seconds to import

    n_w, n_l = win.mask.shape
    p = s_mat.shape[0]
    s_inv = np.linalg.pinv(s_mat, hermitian=True)
    jt = jg - np.einsum("wri,wij,wpj->wrp", jl, dinv, b_blk)  # the Jacobian with the window states profiled out
    r3 = r.reshape(n_w, n_l, 2)
    jt4 = jt.reshape(n_w, n_l, 2, p)
    weight = win.weight
    inflate = int(weight.sum()) / dof  # residual variances per degree of freedom
    sigma2 = 2 * 0.5 * float(np.sum(r * r)) / dof
    cov_white = sigma2 * s_inv
    lags = max(1, min(int(round(HAC_LAGS / period)), n_l // 4))
    meat = np.zeros((p, p))
    iat = []
    for a in range(2):
        ra = r3[:, :, a]
        m_a = weight[:, :, a] > 0
        n_a = int(m_a.sum())
        if n_a == 0:  # an axis no log measured
            iat.append(1.0)
            continue
        var_a = float(np.sum(ra * ra)) / n_a * inflate
        if floor is not None:
            var_a = max(var_a, float(np.sum(floor[:, a] * m_a.sum(axis=1))) / n_a)
        c0 = float(np.sum(ra * ra)) / n_a
        tau = 1.0
        for j in range(1, lags + 1):
            pairs = int(np.sum(m_a[:, :-j] & m_a[:, j:]))
            if pairs == 0 or c0 == 0.0:
                break
            cj = float(np.sum(ra[:, :-j] * ra[:, j:])) / pairs
            tau += 2.0 * (1.0 - j / (lags + 1)) * cj / c0
        tau = max(1.0, tau)  # never narrower than white residuals
        iat.append(tau)
        ja = jt4[:, :, a, :].reshape(-1, p)
        meat += tau * var_a * (ja.T @ ja)
    cov_hac = s_inv @ meat @ s_inv
    if n_w < max(5, p + 2):  # too few windows for a clustered estimate
        return cov_hac, cov_white, None, Z95, iat
    g = np.einsum("wrp,wr->wp", jt, r)
    cov_cluster = s_inv @ (g.T @ g * (n_w / (n_w - 1))) @ s_inv
    scale = np.sqrt(np.maximum(np.maximum(np.diag(cov_hac), np.diag(cov_cluster)), 0))
    base_sd = np.sqrt(np.maximum(np.diag(cov_hac), 1e-300))
    cov = cov_hac * np.outer(scale / base_sd, scale / base_sd)
    return cov, cov_white, cov_cluster, float(stdtrit(n_w - 1, 0.975)), iat


def normalised_eigenvalues(s_mat: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.maximum(np.diag(s_mat), 0))
    live = d > 1e-12 * max(d.max(), 1e-300)
    if not live.any():
        return np.zeros(0)
    c = s_mat[np.ix_(live, live)] / np.outer(d[live], d[live])
    return np.linalg.eigvalsh(c)


def nullity(c: np.ndarray) -> int:
    return int(np.sum(np.linalg.eigvalsh(c) < NULL_EIGENVALUE)) if c.size else 0


def identifiability(names, s_mat, cov, t_q) -> tuple[dict[str, str], tuple[str, ...]]:
    """Freed parameters the data do not determine, with why, and a largest-first subset they do determine.

    On the information matrix normalised to a unit diagonal (``C``): a parameter
    with no information is dead; a null eigenvalue of ``C`` (below
    :data:`NULL_EIGENVALUE`) is a combination the data do not see, and a
    parameter takes part in one exactly when leaving its column out lowers the
    number of null eigenvalues (a rank test: robust where eigenvectors of nearly
    equal small eigenvalues are not). Without either, a parameter whose 95 %
    interval is wider than ±50 % is reported as not determined in practice.
    """
    out: dict[str, str] = {}
    d = np.sqrt(np.maximum(np.diag(s_mat), 0))
    dead = d <= 1e-9 * max(d.max(), 1e-300)
    for i in np.flatnonzero(dead):
        out[names[i]] = "the logged angles do not depend on it (does that axis move? is its input excited?)"
    live = [int(i) for i in np.flatnonzero(~dead)]
    c = s_mat[np.ix_(live, live)] / np.outer(d[live], d[live]) if live else np.zeros((0, 0))

    def sub(keep: list[int]) -> np.ndarray:
        return c[np.ix_(keep, keep)]

    k0 = nullity(c)
    if k0:
        ev, vec = np.linalg.eigh(c)
        null = vec[:, ev < NULL_EIGENVALUE]
        proj = null @ null.T
        part = [j for j in range(len(live)) if nullity(sub([m for m in range(len(live)) if m != j])) < k0]
        for j in part:
            partners = [
                names[live[m]]
                for m in part
                if m != j and abs(proj[j, m]) > 1e-2 * math.sqrt(max(proj[j, j] * proj[m, m], 1e-300))
            ]
            out[names[live[j]]] = (
                f"only a combination with {', '.join(partners)} is determined by these logs"
                if partners
                else "not determined by these logs"
            )
    if not out:
        sd = np.sqrt(np.maximum(np.diag(cov), 0))
        for i, n in enumerate(names):
            half = math.expm1(min(t_q * sd[i], MAX_EFOLDS))  # a standard error of e-folds: no overflow
            if half > MAX_RELATIVE_HALF_WIDTH:
                out[n] = f"{WIDE} +{100 * half:.0f} % (95 %); excite it more or fix it"
        return out, tuple(n for n in names if n not in out)
    # a subset the logs do determine: fix the least informative parameter of a remaining dependency, repeatedly
    keep = list(range(len(live)))
    while keep and nullity(sub(keep)) > 0:
        k = nullity(sub(keep))
        drops = [j for j in keep if nullity(sub([m for m in keep if m != j])) < k]
        if not drops:
            break
        keep.remove(min(drops, key=lambda j: d[live[j]]))
    return out, tuple(names[live[j]] for j in keep)


def intervals(names: Sequence[str], params, std: np.ndarray, t_q: float,
              offsets: dict[str, float] | None = None) -> dict[str, tuple[float, float]]:  # fmt: skip
    """name → the 95 % interval ``(low, high)`` of each of ``names`` in ``params``: ``value · exp(±t_q·std)``
    (``std`` ``(p,)`` the standard errors of ``log(value)``), in the parameter's unit; a parameter fitted as
    ``value + offset`` (``offsets``, name → offset): ``(value + offset) · exp(±t_q·std) − offset``."""
    ci = {}
    for i, n in enumerate(names):
        off = (offsets or {}).get(n, 0.0)
        v = getattr(params, n) + off
        e = min(t_q * std[i], MAX_EFOLDS)  # a parameter the logs hardly see spans the floats, no overflow
        lo, hi = v * math.exp(-e) - off, v * math.exp(e) - off
        ci[n] = (min(lo, hi), max(lo, hi))
    return ci
