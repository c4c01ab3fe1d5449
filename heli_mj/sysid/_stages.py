"""The stages every rig's identification shares, and the one pipeline that runs them (:func:`fit_logs`).

prepare the logs (:func:`prepare_logs`, :func:`sample_period`) → cut the windows
(:func:`heli_mj.sysid._windows.cut`) → set up the problem (:func:`problem`) → the objective
(:class:`Objective`: residuals and Jacobian, each one batched replay) → Gauss–Newton with the window states
eliminated (:mod:`heli_mj.sysid._solve`) → uncertainty (:mod:`heli_mj.sysid._uncertainty`) → the results
(:mod:`heli_mj.sysid.results`).

What differs between kinds of rig is their parameterisation, one small subclass of :class:`Rig` per kind
(as dm_control's suite keeps what differs between domains in one class per domain): the thesis rig's
(:class:`heli_mj.sysid.identify.ThesisRig`: the thesis record on MuJoCo batches) and a family member's
(:class:`heli_mj.sysid.member.MemberRig`: the family's record on its compiled twin).
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from heli_mj.errors import InputError, ParameterError
from heli_mj.sim.sensors import encoder_resolution
from heli_mj.sysid._solve import Fit, rms
from heli_mj.sysid._uncertainty import Uncertainty
from heli_mj.sysid._windows import MIN_WINDOW_SAMPLES, Windows, cut
from heli_mj.sysid.logs import read_log
from heli_mj.sysid.riglog import RigLog

STEP_Z = 1e-6  # finite-difference step of the relative parameters
STEP_STATE = np.array([1e-6, 1e-5, 1e-6, 1e-5])  # rad, rad/s


# ------------------------------------------------------------------ the logs
SHARED_SAMPLES = 20
"""Two logs with this many samples in common (time, volts, angles and rates, where a measurement moves) hold the
same data: one is refused (:func:`distinct_logs`)."""


def _moving_rows(lg: RigLog) -> dict[bytes, int]:
    """The samples of ``lg`` where a measurement moves (an angle or rate other than the sample before: a rig at
    rest under a deterministic controller repeats its volts from one session to the next), each as the bytes of
    ``(t, volts, angles, rates)`` (NaN as one value) → its index."""
    rates = lg.rates if lg.rates is not None else np.full((lg.n, 2), np.nan)
    rows = np.column_stack([lg.t, lg.volts, lg.angles, rates])
    rows = np.where(np.isnan(rows), np.inf, rows) + 0.0  # one NaN, and -0.0 as 0.0
    moving = np.zeros(lg.n, dtype=bool)
    moving[1:] = np.any(rows[1:, 3:] != rows[:-1, 3:], axis=1)
    return {rows[k].tobytes(): k for k in np.flatnonzero(moving)}


def distinct_logs(logs) -> tuple[RigLog, ...]:
    """The logs as records, each once: an empty list, a log given twice by any path, two records of the same
    data (two manifests of the same files, overlapping ranges of one file: :data:`SHARED_SAMPLES` or more
    samples in common) and a log too short to fit or predict from are refused in one line (a sample counted
    twice would shrink every standard error)."""
    seen: dict[str, str] = {}
    records, rows = [], []
    for lg in logs:
        if not isinstance(lg, RigLog):
            key = str(Path(lg).resolve())
            if key in seen:
                raise InputError(f"{lg}: given twice (as {seen[key]}): give each log once")
            seen[key] = str(lg)
            lg = read_log(lg)
        if lg.n < MIN_WINDOW_SAMPLES:
            raise InputError(f"{lg.source}: {lg.n} samples: a log needs at least {MIN_WINDOW_SAMPLES} to be fitted "
                             "or predicted")  # fmt: skip
        mine = _moving_rows(lg)
        for other, theirs in zip(records, rows):
            if other is lg:
                raise InputError(f"{lg.source}: given twice: give each log once")
            common = [mine[k] for k in mine.keys() & theirs.keys()]
            if len(common) >= min(SHARED_SAMPLES, max(1, len(mine))):
                first = lg.t[min(common)] if common else lg.t[0]
                raise InputError(
                    f"{lg.source}: holds the same samples as {other.source} ({len(common)} in common, from t = "
                    f"{first:.6g} s): give each log once"
                )
        records.append(lg)
        rows.append(mine)
    if not records:
        raise InputError("no logs given")
    return tuple(records)


def check_radians(lg: RigLog) -> None:
    """Refuse a pitch beyond ±π: a gimballed beam's pitch stays within ±π/2, so such a log is not in rad."""
    if not lg.axes[0]:
        return
    k = int(np.argmax(np.abs(lg.angles[:, 0])))
    if abs(lg.angles[k, 0]) > math.pi:
        raise InputError(
            f"{lg.source}: pitch {lg.angles[k, 0]:.6g} at sample {k} (t = {lg.t[k]:.6g} s) is beyond ±π rad: "
            "angles must be in rad (a log in degrees: scale it by π/180, a manifest's scale = 0.017453292519943295)"
        )


def check_window(window: float, period: float) -> None:
    """Refuse a window that is not a number of seconds, or shorter than :data:`MIN_WINDOW_SAMPLES` samples (it
    would be widened without a word)."""
    shortest = MIN_WINDOW_SAMPLES * period
    if isinstance(window, bool) or not isinstance(window, (int, float)) or not math.isfinite(window):
        raise ParameterError(f"--window must be a number of seconds > 0, got {window!r}")
    if window < shortest * (1 - 1e-9):
        raise ParameterError(
            f"--window {window:g} s is shorter than {MIN_WINDOW_SAMPLES} samples of these logs "
            f"({period:.6g} s apart); allowed: a window >= {shortest:.6g} s"
        )

def prepare_logs(logs: Sequence[RigLog | str | os.PathLike]) -> tuple[RigLog, ...]:
    """The logs as records, each once (files read), with every pitch checked to be in rad."""
    records = distinct_logs(logs)
    for lg in records:
        check_radians(lg)
    return records


def content_order(records: Sequence[RigLog]) -> tuple[RigLog, ...]:
    """The records in an order set by their data alone (a digest of each log's samples, signals and sensors),
    so that a fit does not depend on the order the logs were given in: its sums run in one order whatever it
    was (before, two orders of the same logs could end a fit at different iterations and slightly different
    points)."""
    import hashlib

    def digest(lg: RigLog) -> bytes:
        h = hashlib.sha256()
        for a in (lg.t, lg.volts, lg.angles, lg.rates, lg.disturbance, lg.reference):
            h.update(b"-" if a is None else np.ascontiguousarray(a, dtype=float).tobytes())
        h.update(repr((lg.encoder_counts, lg.axes, lg.rate_only, lg.filter, sorted(lg.signal_filters.items())))
                 .encode())  # fmt: skip
        return h.digest()

    keyed = sorted(((digest(lg), i) for i, lg in enumerate(records)))
    return tuple(records[i] for _, i in keyed)


def sample_period(records: Sequence[RigLog], window: float, advice: str = "") -> float:
    """The sample period the logs share, s; refuses logs sampled at different rates (the message ending in
    ``advice``) and too short a window."""
    period = records[0].period
    for lg in records[1:]:
        if abs(lg.period - period) > 1e-6 * period:
            raise InputError(
                f"{lg.source}: sampled every {lg.period:.6g} s, {records[0].source} every {period:.6g} s: "
                f"the logs of one fit must share a sample period{advice}"
            )
    check_window(window, period)
    return period


def quantiser(
    records: Sequence[RigLog], win: Windows, counts: tuple[int, int] | None
) -> tuple[np.ndarray, np.ndarray]:
    """Per window and axis, the encoder quantum (rad, 0: none) and the grid offset of its log, ``(W, 2)`` each.

    The quantum is ``2π / counts`` per axis with ``counts`` given, or each log's
    own (``RigLog.encoder_counts``); none for an axis whose compared signal went
    through a filter (its output is not on the encoder's grid), nor for a
    rate-only axis (a rate is not an encoder count). The grid is ``c + k·q``:
    ``c`` is estimated when the logged angles sit on such a grid (no noise added:
    a rig's counts scaled to radians), else 0 (heli-mj's sensors quantise
    ``round(θ/q)·q``).
    """
    q_log, c_log = [], []
    for lg in records:
        per_axis = counts if counts is not None else lg.encoder_counts
        raw = np.array([f is None and not only for f, only in zip(lg.observed_filters, lg.rate_only)])
        q = np.array([encoder_resolution(c) for c in per_axis]) * raw
        c = np.zeros(2)
        for a in range(2):
            if q[a] and lg.axes[a]:
                ph = np.exp(2j * np.pi * lg.angles[:, a] / q[a]).mean()
                c[a] = np.angle(ph) / (2 * np.pi) * q[a] if abs(ph) > 0.99 else 0.0
        q_log.append(q)
        c_log.append(c)
    return np.array([q_log[i] for i in win.log]), np.array([c_log[i] for i in win.log])


# ------------------------------------------------------- the parameterisation
class Rig(ABC):
    """What one kind of rig's identification has of its own: how its parameters are set, started and replayed.

    Every stage is shared (:func:`fit_logs`); a subclass says what differs. It sets the attributes below (in
    its ``__init__``, after checking the request) and the methods.

    Attributes:
      names: the freed parameters, in fit order.
      base: the base model's parameter record.
      dt_base: the base MJCF's physics step, s: the fit's is the largest no longer that divides the sample
        period (``T / ceil(T / dt_base)``).
      counts: encoder counts per axis ``(pitch, yaw)`` the predictions are quantised with (:func:`quantiser`);
        None: each log's own; ``(0, 0)``: none.
      rest: ``(θ, φ)``, rad: where an axis a log lacks starts each window.
      period_advice: what the refusal of logs sampled at different rates advises, after its reason.
      unstable: the message when the base model's replay of the logs is unstable.
      unstable_jacobian: the message when a replay of the Jacobian's perturbations is.
    """

    names: tuple[str, ...]
    base: object
    dt_base: float
    counts: tuple[int, int] | None = None
    rest: tuple[float, float] = (0.0, 0.0)
    period_advice: str = ""
    unstable: str
    unstable_jacobian: str

    def check_logs(self, records: Sequence[RigLog]) -> None:  # noqa: B027 - a hook, by default nothing to check
        """Refuse logs this kind of rig cannot fit, beyond the checks every rig's logs pass (default: none)."""

    @abstractmethod
    def start(self) -> np.ndarray:
        """``(p,)`` the freed parameters' start values (their units), non-zero: ``p = start · exp(z)``."""

    @abstractmethod
    def sim_base(self, records: Sequence[RigLog]) -> object:
        """The parameter record the replays start from (every value not freed is its)."""

    @abstractmethod
    def at(self, prob: Problem, z: np.ndarray) -> object:
        """The parameters at the relative log-scale values ``z`` ``(p,)`` (dimensionless) around ``prob.b0``.

        Raises ParameterError where they are not physical (the objective's residual is then None)."""

    def project(self, prob: Problem, z: np.ndarray) -> np.ndarray:
        """``z`` moved to the nearest physical parameters where a bound of this rig's can be met so (a trial step
        the fit then takes along the bound instead of shrinking every parameter's step to stay inside it).
        Default: ``z`` as it is."""
        return z

    def fitted(self, records: Sequence[RigLog], win: Windows) -> np.ndarray:
        """``(W,)`` bool: the windows whose starting states are unknowns (the others held at the estimates from
        the log). Default: every window's."""
        return np.ones(win.n, dtype=bool)

    def state_unknowns(self, fixed_states: np.ndarray) -> int:
        """The window states the residual degrees of freedom lose, from ``fixed_states`` ``(W, 4)`` (True: held).
        Default: the states not held."""
        return int((~fixed_states).sum())

    @abstractmethod
    def replay(self, prob: Problem, n_sets: int):
        """A replay of ``prob``'s windows under ``n_sets`` parameter sets at once (:mod:`heli_mj.sysid._replay`)."""

    @abstractmethod
    def solve(
        self,
        obj: Objective,
        z: np.ndarray,
        s: np.ndarray,
        r: np.ndarray,
        max_iter: int,
        progress: Callable[[str], None] | None,
        t_start: float,
    ) -> tuple[Fit, Uncertainty]:
        """The fit from ``(z, s)`` with residuals ``r`` (:mod:`heli_mj.sysid._solve`) and its uncertainty
        (:func:`heli_mj.sysid._uncertainty.uncertainty`); ``progress`` gets one line per iteration, timed from
        ``t_start`` (``time.perf_counter()``, s)."""


# ---------------------------------------------------------------- the problem
@dataclass(frozen=True)
class Problem:
    """The least-squares problem a fit solves, set up once.

    Attributes:
      logs: the logs fitted.
      win: their windows, with the starting-state estimates.
      names: the freed parameters, in fit order (``p`` of them).
      base: the base model's parameters (for the thesis rig, ``--fixed`` values written in).
      sim_base: the record the replays start from (:meth:`Rig.sim_base`; the thesis rig's with voltage limits
        that cover every logged volt, so a replay never clips what was applied).
      b0: ``(p,)`` the freed parameters' start values (their own units): ``p = b0 · exp(z)``.
      period: the logs' sample period, s.
      dt: the physics step, s: the largest no longer than the base model's that divides ``period``.
      n_sub: physics steps per sample (``period / dt``).
      quantum: ``(W, 2)`` per window and axis the encoder quantum, rad (0: predictions not quantised).
      q_offset: ``(W, 2)`` the offset of that encoder grid, rad.
      weight: ``(W, L, 2)`` 1 where a residual counts, else 0 (:attr:`Windows.weight`).
      n_axis: ``(2,)`` residuals per axis (at least 1).
      fitted: ``(W,)`` bool, the windows whose starting states are unknowns (:meth:`Rig.fitted`).
      fixed_states: ``(W, 4)`` the window states held: those of an axis the log lacks (at rest), the angle of
        a rate-only axis (at 0: nothing depends on the yaw angle) and every state of a window not ``fitted``.
      dof: residual degrees of freedom, ``residuals − p − window states`` (:meth:`Rig.state_unknowns`; at least 1).
      rig: the parameterisation.
    """

    logs: tuple[RigLog, ...]
    win: Windows
    names: tuple[str, ...]
    base: object
    sim_base: object
    b0: np.ndarray
    period: float
    dt: float
    n_sub: int
    quantum: np.ndarray
    q_offset: np.ndarray
    weight: np.ndarray
    n_axis: np.ndarray
    fitted: np.ndarray
    fixed_states: np.ndarray
    dof: int
    rig: Rig

    def at(self, z: np.ndarray):
        """The parameters at the relative log-scale values ``z`` ``(p,)`` (dimensionless): :meth:`Rig.at`."""
        return self.rig.at(self, z)

    def project(self, z: np.ndarray) -> np.ndarray:
        """``z`` on the physical side of the rig's bounds where it can be put there: :meth:`Rig.project`."""
        return self.rig.project(self, z)


def problem(rig: Rig, records: Sequence[RigLog], win: Windows, period: float) -> Problem:
    """Set up the fit on the windows: physics step, encoder quantisers, parameter scales and residual counts.

    ``period``, the logs' sample period, in s.
    """
    n_sub = max(1, math.ceil(period / rig.dt_base - 1e-9))
    quantum, q_offset = quantiser(records, win, rig.counts)
    weight = win.weight
    fitted = np.asarray(rig.fitted(records, win), dtype=bool)
    fixed_states = np.repeat(~win.axes, 2, axis=1) | ~fitted[:, None]
    if win.rate_only is not None:
        fixed_states[:, 0::2] |= win.rate_only
    return Problem(
        logs=tuple(records),
        win=win,
        names=rig.names,
        base=rig.base,
        sim_base=rig.sim_base(records),
        b0=rig.start(),
        period=period,
        dt=period / n_sub,
        n_sub=n_sub,
        quantum=quantum,
        q_offset=q_offset,
        weight=weight,
        n_axis=np.maximum(weight.sum(axis=(0, 1)), 1),
        fitted=fitted,
        fixed_states=fixed_states,
        dof=max(1, int(weight.sum()) - len(rig.names) - rig.state_unknowns(fixed_states)),
        rig=rig,
    )


class Objective:
    """The residuals of a :class:`Problem` and their Jacobian, each one batched replay (:meth:`Rig.replay`).

    Residuals ``r`` are ``(W, 2L)`` in rad: per window, the model's angles as the
    log measured them (through its filter) minus the logged ones, sample-major
    ``[θ, φ]`` pairs, 0 where a residual does not count. On a rate-only axis (:attr:`RigLog.rate_only`) the
    residual is the model's rate, through that signal's filter, minus the logged rate, in rad/s: it enters the
    sum of squares beside the angles' unweighted.
    """

    def __init__(self, prob: Problem) -> None:
        self.prob = prob
        p = len(prob.names)
        self.trial = prob.rig.replay(prob, 1)
        self.jac = prob.rig.replay(prob, p + 4)

    @property
    def env_steps(self) -> int:
        """Environment-steps simulated so far (physics steps × environments)."""
        return self.trial.env_steps + self.jac.env_steps

    def project(self, z: np.ndarray) -> np.ndarray:
        """A trial point ``z`` moved onto the physical parameters where it can be (:meth:`Problem.project`)."""
        return self.prob.project(z)

    def residual(self, z: np.ndarray, s: np.ndarray) -> np.ndarray | None:
        """Residuals at relative parameters ``z`` ``(p,)`` and window states ``s`` ``(W, 4)`` (rad, rad/s).

        None when those parameters are not physical or the replay is unstable.
        """
        prob = self.prob
        try:
            ps = prob.at(z)
        except ParameterError:
            return None
        obs, ok = self._observed(self.trial, [ps], s[None])
        return ((obs[0] - prob.win.angles) * prob.weight).reshape(prob.win.n, -1) if ok else None

    def _observed(self, replay, sets, x0) -> tuple[np.ndarray, bool]:
        """The replay's angles as the logs measured them (:meth:`Windows.observe`), with the rates where a window
        compares them."""
        win = self.prob.win
        if win.needs_rates:
            ang, rates, ok = replay.run_states(sets, x0)
            return win.observe(ang, rates), ok
        ang, ok = replay.run(sets, x0)
        return win.observe(ang), ok

    def jacobian(self, z: np.ndarray, s: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward differences at ``(z, s)`` with residuals ``r``, all perturbations one batch.

        Returns ``(jg, jl)``: ``(W, 2L, p)`` rad per unit of ``z`` (steps of :data:`STEP_Z`, backwards where
        the forward step leaves the physical parameters) and ``(W, 2L, 4)`` per unit of each window's own state
        (steps of :data:`STEP_STATE`; 0 for states held).
        """
        prob = self.prob
        p, n_w = len(prob.names), prob.win.n
        ps = prob.at(z)
        sets, step = [], np.full(p, STEP_Z)
        for i in range(p):
            e = z.copy()
            e[i] += STEP_Z
            try:
                sets.append(prob.at(e))
            except ParameterError:  # at the edge of the physical: the backward difference
                e[i] -= 2 * STEP_Z
                step[i] = -STEP_Z
                sets.append(prob.at(e))
        sets += [ps] * 4
        x0 = np.repeat(s[None], p + 4, axis=0)
        for j in range(4):
            x0[p + j, :, j] += STEP_STATE[j]
        obs, ok = self._observed(self.jac, sets, x0)
        if not ok:
            raise InputError(prob.rig.unstable_jacobian)
        rr = ((obs - prob.win.angles[None]) * prob.weight[None]).reshape(p + 4, n_w, -1)
        jg = np.moveaxis((rr[:p] - r[None]) / step[:, None, None], 0, -1)
        jl = np.moveaxis((rr[p:] - r[None]) / STEP_STATE[:, None, None], 0, -1)
        jl = np.where(prob.fixed_states[:, None, :], 0.0, jl)
        return jg, jl


# ---------------------------------------------------------------- the pipeline
@dataclass(frozen=True)
class Outcome:
    """What :func:`fit_logs` found.

    Attributes:
      prob: the problem set up.
      fit: where the fit ended (:class:`~heli_mj.sysid._solve.Fit`).
      unc: its uncertainty (:class:`~heli_mj.sysid._uncertainty.Uncertainty`).
      r_base: ``(W, 2L)`` the base model's residuals, rad (windows from the estimated states).
      env_steps: environment-steps simulated (physics steps × environments).
    """

    prob: Problem
    fit: Fit
    unc: Uncertainty
    r_base: np.ndarray
    env_steps: int


def fit_logs(
    rig: Rig,
    records: Sequence[RigLog],
    window: float,
    max_iter: int,
    progress: Callable[[str], None] | None,
    t_start: float,
    z0: np.ndarray | None = None,
) -> Outcome:
    """Identify ``rig``'s freed parameters from the logs (:func:`prepare_logs`' records), windows of about
    ``window`` s, in at most ``max_iter`` iterations: every stage after the logs' preparation. ``z0``: where the
    iterations start, on the relative log scale around the start values (default: at them).

    Raises:
      InputError: logs sampled at different rates, too short, or whose replay by the base model is unstable.
      ParameterError: a window shorter than :data:`~heli_mj.sysid._windows.MIN_WINDOW_SAMPLES` samples.
    """
    from heli_mj import mjlog

    period = sample_period(records, window, rig.period_advice)
    rig.check_logs(records)
    win = cut(records, window, period, rig.rest)  # the windows and their starting states
    prob = problem(rig, records, win, period)
    with mjlog.quiet():
        obj = Objective(prob)
        z, s = np.zeros(len(prob.names)), win.x0.copy()
        r = obj.residual(z, s)
        if r is None:
            raise InputError(rig.unstable)
        r_base = r.copy()
        if z0 is not None:
            r0 = obj.residual(np.asarray(z0, dtype=float), s)
            if r0 is not None and np.sum(r0 * r0) < np.sum(r * r):
                z, r = np.asarray(z0, dtype=float).copy(), r0
        fit, unc = rig.solve(obj, z, s, r, max_iter, progress, t_start)
    return Outcome(prob, fit, unc, r_base, obj.env_steps)


# ---------------------------------------------------------------- the results
def axis_rms(r: np.ndarray, prob: Problem, rates: bool = False) -> list[float | None]:
    """Per axis ``[θ, φ]`` the RMS of residuals ``r`` ``(W, 2L)``, rad; None for an axis no log measured.

    Where some log gives an axis by its rate alone, the angles' residuals (rad) and, with ``rates``, the rates'
    (rad/s) are taken apart; None for an axis without residuals of that kind."""
    win = prob.win
    if win.rate_only is None:
        if rates:
            return [None, None]
        measured = win.axes.any(axis=0)
        return [float(v) if a else None for v, a in zip(rms(r, win.n, prob.n_axis), measured)]
    kind = (win.rate_only == rates) & win.axes  # (W, 2): the windows' axes with residuals of this kind
    r3 = r.reshape(win.n, -1, 2) * kind[:, None, :]
    count = (prob.weight * kind[:, None, :]).sum(axis=(0, 1))
    return [float(math.sqrt(np.sum(r3[..., a] ** 2) / count[a])) if count[a] else None for a in range(2)]


def log_rms(r: np.ndarray, prob: Problem) -> list[list[float | None]]:
    """Per log ``[θ, φ]`` the RMS of its windows' residuals ``r`` ``(W, 2L)`` (rad, or rad/s on an axis the log
    gives by its rate alone); None for an axis the log does not measure: which logs the model meets worst."""
    win = prob.win
    r3 = r.reshape(win.n, -1, 2)
    out = []
    for i in range(len(prob.logs)):
        sel = np.asarray(win.log) == i
        count = prob.weight[sel].sum(axis=(0, 1))
        total = np.sum(r3[sel] ** 2, axis=(0, 1))
        out.append([float(math.sqrt(total[a] / count[a])) if count[a] else None for a in range(2)])
    return out


def rate_summary(prob: Problem, r: np.ndarray, r_base: np.ndarray) -> dict:
    """Where some log gives an axis by its rate alone: ``rate_only`` ``[θ, φ]`` (which axes), ``rms_rate`` and
    ``rms_rate_base`` (:func:`axis_rms` of the rates, rad/s, of ``r`` and ``r_base``); ``rms`` then covers the
    angles alone. Else ``{}``: the results of every other log keep their keys."""
    if prob.win.rate_only is None:
        return {}
    return {"rate_only": [bool(v) for v in (prob.win.rate_only & prob.win.axes).any(axis=0)],
            "rms_rate": axis_rms(r, prob, rates=True), "rms_rate_base": axis_rms(r_base, prob, rates=True)}  # fmt: skip


def per_log(records: Sequence[RigLog], win: Windows, angles: np.ndarray) -> tuple[np.ndarray, ...]:
    """Window angles ``(W, L, 2)`` laid back onto their logs: per log ``(n, 2)``, NaN where no window is."""
    out = [np.full((lg.n, 2), np.nan) for lg in records]
    for w in range(win.n):
        n = int(win.length[w])
        out[win.log[w]][win.start[w] : win.start[w] + n] = angles[w, :n]
    return tuple(out)
