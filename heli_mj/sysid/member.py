"""Identification of a family member the thesis record cannot express (``heli-mj identify --rig aero``).

The pipeline is every rig's (:mod:`heli_mj.sysid._stages`, as ``heli_mj.sysid.identify`` runs it for the
thesis rig: windows from the measured state, Gauss–Newton with the window states eliminated, the same
covariance and identifiability tests); what differs is the member's parameterisation, :class:`MemberRig`:

* **the family's analytic twin** (:class:`heli_mj.model.kernels.RigTwin`), which
  ``heli-mj validate --rig`` shows equal to the member's MJCF to round-off,
  steps every window under every parameter set in one compiled call per
  sample (about 0.1 µs an environment-step, against MuJoCo's 2–3);
* **the rotor states** at each window's start are not unknowns: they are
  where the logged volts (clipped to the limits) have driven each rotor's lag
  from rest at the log's first volts, recomputed for every parameter set
  (they depend on the time constants being fitted);
* **parameters** (:data:`MEMBER_FREE`) on a relative log scale around the
  member's values; one that is 0 there starts at :data:`ZERO_START`; a weak
  prior (:data:`PRIOR`) keeps directions the logs leave flat near the preset;
* **the windows' starting states** (:data:`WINDOW_STATES`): held at the
  measured state for a log with logged rates, so the fit minimises the very
  error ``heli-mj predict`` reports (fitted states absorb what the model
  lacks: on the Aero's logs, a fit with them had 1–2 mrad of residual and
  predicted 15–25 mrad from measured states); fitted for a log without rates,
  whose rates would come from differentiating quantised angles;
* **a yaw given by its rate alone** (the Aero's coupling logs): the model's yaw
  rate, through that signal's filter, is compared with the logged rate
  (:attr:`~heli_mj.sysid.riglog.RigLog.rate_only`); the yaw angle starts each
  window at 0 and is held (nothing depends on it).

With the moving mass fixed (weighed), scaling every inertia, damping,
friction and thrust coefficient together with the centre-of-mass offset
leaves the motion unchanged but for the centre of mass's own ``m·lz²·sin²θ``
in the yaw inertia, so the offset is fixed by default and the report says so.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from heli_mj.errors import ParameterError
from heli_mj.sysid._replay import TwinReplay
from heli_mj.sysid._solve import Fit, levenberg_marquardt
from heli_mj.sysid._stages import (
    Objective,
    Outcome,
    Problem,
    Rig,
    axis_rms,
    content_order,
    fit_logs,
    log_rms,
    prepare_logs,
    rate_summary,
)
from heli_mj.sysid._uncertainty import Uncertainty, intervals, uncertainty
from heli_mj.sysid._windows import Windows, assemble_windows, rest_angles
from heli_mj.sysid.results import MemberFit, member_xml, not_rigid
from heli_mj.sysid.riglog import RigLog

if TYPE_CHECKING:
    from heli_mj.model.params import RigParams

__all__ = ["FIT_WINDOW", "MAX_ITER", "MAX_LOG", "MEMBER_DEFAULT", "MEMBER_FREE", "PLANAR", "PRIOR", "ROUND_OFF",
           "WHY_FIXED", "WINDOW_STATES", "ZERO_START", "MemberFit", "MemberRig", "freed",
           "identify_member", "member_xml", "offsets", "predict_twin", "with_inertias"]  # fmt: skip

MEMBER_FREE: tuple[str, ...] = ("Mpp", "Jy", "Jc", "Bp", "By", "Fp", "Fy", "gain_p", "gain_y", "Kpy", "Kyp", "tau_p",
                                "tau_y", "lz", "lx", "Kpp", "Kyy", "m", "g", "spin_p", "spin_y", "rev_p",
                                "rev_y", "tilt", "creep_p", "creep_y", "ripple_p", "ripple_y", "stiction_p",
                                "stiction_y", "lin_p", "lin_y", "inflow_p", "inflow_y")  # fmt: skip
"""Parameters ``--params`` may free for a member."""
MEMBER_DEFAULT: tuple[str, ...] = ("Mpp", "Bp", "By", "Fp", "Fy", "gain_p", "gain_y", "Kpy", "Kyp", "tau_p", "tau_y",
                                   "spin_p", "spin_y")  # fmt: skip
"""Identified by default: inertias, damping, friction, thrust coefficients (and couplings), motor lags, and the
rotors' spin reaction."""
FIT_WINDOW = 3.5
"""s: the windows a member's fit compares (``identify --rig``'s default ``--window``; predictions keep 1-s
windows). Chosen by prediction on logs left out (``benchmarks/fit_window.md``: the public Aero logs, 1 to 5 s):
over 1-s windows the error of each window's starting state, recovered from filtered, quantised closed-loop
angles, weighs as much as the dynamics, and the fit takes it up as damping (the pitch damping 2–5× the free
swing's); from 2 s on the folds take the free swing's damping, and at 3.5 s the left-out closed loops, windows
and free runs come out best together."""
MAX_ITER = 60
"""A member's fit: the most Levenberg–Marquardt iterations (``identify --rig``'s default ``--max-iter``). Over
3.5-s windows the folds of the public Aero logs take 22–36, one not converging in 60
(``benchmarks/real_rig.md``); the thesis rig's 30 stopped some short."""
WINDOW_STATES = ("auto", "free", "measured")
"""How the windows' starting states enter the fit: ``free`` unknowns (eliminated at each step), ``measured``
(held at the estimates from the log, as ``heli-mj predict`` starts its windows), ``auto``: measured where the log
has logged rates, free where the rates would come from differentiating the angles."""
WHY_FIXED = {
    "Jc": "it follows the pitch inertia (Jc − Mpp stays the preset's: a planar beam's inertia about its normal is "
    "that about the pitch axis); freed, the yaw equation's scale (Jc, By, Fy, gain_y, Kyp together) shows only "
    "in the Jc·sinθ·cosθ·φ̇² torque on pitch",
    "Jy": "the yaw inertia's constant part is about 1 % of its cos²θ part (Jc) on the Aero: pitch angles of a few "
    "tenths of a rad cannot tell them apart, and where a free swing of ±0.9 rad does (with the tilt), every other "
    "kind of log is predicted worse (benchmarks/real_rig_jytilt.md; the preset's)",
    "lz": "with the mass fixed, scaling every inertia, damping, friction and thrust coefficient with the "
    "centre-of-mass offset changes only m·lz²·sin²θ: the logs do not set both (the preset's offset fixes the scale)",
    "lx": "the preset's (0: the beam balanced along its length)",
    "Kpp": "the rotor arms are geometry (the thrust coefficients carry the scale)",
    "Kyy": "the rotor arms are geometry (the thrust coefficients carry the scale)",
    "m": "weighed",
    "g": "known",
    "creep_p": "the preset's impedance (a friction that sticks): windows of a few seconds hardly see how the beam "
    "creeps at rest, and chosen by one experiment's closed loops a creeping pitch helps the other's in one fold of "
    "two (benchmarks/creep_study.md)",
    "creep_y": "the preset's impedance (a friction that sticks; benchmarks/creep_study.md)",
    "ripple_p": "the member's: a shake of a few µrad, far under an encoder count, which the windows do not see; "
    "aero.xml's is the one the shared closed loops choose (benchmarks/ripple_study.md)",
    "ripple_y": "the member's (benchmarks/ripple_study.md: the windows do not see it, the closed loops choose it)",
    "stiction_p": "none (the preset's): chosen by one experiment's closed loops, stiction scores no better on the "
    "other's in either fold (benchmarks/stiction_study.md: the pitch worse, the yaw better in one); free it where the "
    "member's joint has a Stribeck speed",
    "stiction_y": "none (the preset's; benchmarks/stiction_study.md: a sliding yaw friction under its level at rest "
    "predicts each set of closed loops' pooled yaw worse)",
    "lin_p": "the preset's (0: the signed square): freed beside the defaults, the folds of the public Aero logs "
    "disagree on it from fold to fold and predict the left-out closed loops and free runs worse "
    "(benchmarks/real_rig_thrust.md); free it where your rotors' thrust is not a square of their speed",
    "lin_y": "the preset's (0: the signed square; benchmarks/real_rig_thrust.md)",
    "inflow_p": "none (the preset's): freed on the public Aero logs it stays near its start, weakly determined, and "
    "held at any level up to 0.02 N·s/m per V the left-out pitch impulse's free run comes out worse "
    "(benchmarks/inflow_study.md); free it where your closed loops ask for a damping that grows with the rotors' "
    "speed",
    "inflow_y": "none (the preset's; benchmarks/inflow_study.md)",
    "tilt": "the preset's (0): only a large pitch swing with the yaw turning shows it, and closed loops alone "
    "take it the wrong way (benchmarks/real_rig_tilt.md; freed with Jy, benchmarks/real_rig_jytilt.md); free it "
    "where the logs have such a swing",
}
ROUND_OFF = 1e-12
"""rad: residuals all this small (a noise-free log of the model itself) end the fit as converged."""
MAX_LOG = 30.0
"""A parameter stays within ``e^±30`` of its start (a step beyond is clipped there, and fails on its cost)."""
PLANAR = 1e-3
"""A member's beam is planar when twice its axial inertia is below this share of its pitch inertia about its centre
of mass: a rigid beam then keeps ``Jc`` within that much of ``Mpp − m·r²``, and ``--params`` refuses to free it
alone (it follows ``Mpp``)."""
ZERO_START = {"Fp": 1e-4, "Fy": 1e-4, "stiction_p": 1e-4, "stiction_y": 1e-4, "lin_p": 1.0, "lin_y": 1.0,
              "inflow_p": 1e-3, "inflow_y": 1e-3}
"""Start values of parameters that are 0 in the member's MJCF (frictions N·m, the thrusts' linear terms V, the
rotors' inflow dampings N·s/m per V): a log scale needs a non-zero start."""
def offsets() -> dict[str, float]:
    """Parameters of either sign fitted as ``value + offset`` on the relative log scale: the beam's ``tilt`` (rad)
    inside ``±TILT_MAX`` as ``tilt + TILT_MAX`` (:data:`heli_mj.model.terms.TILT_MAX`: 0 in the preset is then a
    start like any other, and the scale's bound is the principal axes'); their ``std_rel`` is of
    ``log(value + offset)``."""
    from heli_mj.model.terms import TILT_MAX

    return {"tilt": TILT_MAX}
PRIOR = 0.01
"""The fit's pull towards the member's preset: a log-normal prior on each free parameter, one e-fold from the
start (``z``, its log-ratio, = 1) costing this share of the residuals' sum of squares (``½·mu·|z|²`` with
``mu = PRIOR·Σr²``, re-estimated at every iteration). Where the logs set a parameter the pull is lost in the
data; where they cannot (closed-loop logs alone hardly tell the pitch inertia from the rotor gains and the
friction: the controller holds the beam where gravity is a constant), the fit stays near the preset instead of
wandering along the flat direction. The intervals and the identifiability test use the data alone, so such a
parameter is still reported; where they find every parameter determined, the fit goes on without the pull to
the data's own optimum (``fit["prior"]["final"]``: ``released``, else ``kept``)."""


def freed(spec: str | None, default: tuple[str, ...] = MEMBER_DEFAULT) -> tuple[str, ...]:
    """A member's ``--params``: None or empty: ``default``; ``+A,B``: ``default`` and those besides; ``-A,B``:
    ``default`` without them; else the list itself (each name checked by :class:`MemberRig`)."""
    if not spec:
        return default
    given = tuple(n.strip() for n in spec[1:].split(",") if n.strip()) if spec[0] in "+-" else ()
    if spec[0] == "+":
        return default + tuple(n for n in given if n not in default)
    if spec[0] == "-":
        return tuple(n for n in default if n not in given)
    return tuple(n.strip() for n in spec.split(",") if n.strip())


def with_inertias(p: RigParams, **changes: float) -> RigParams:
    """``p`` with ``changes``: ``Jc`` follows ``Mpp`` unless given (``Jc − Mpp`` kept: a planar beam), and the
    friction regularisers follow the new level inertias as MuJoCo's do (``R = (1 − d₀)/d₀ / M(0)`` for a
    diagonal mass matrix), unless a creep damping is given (``creep_p``, ``creep_y``: ``R = b/creep``)."""
    from heli_mj.model.terms import CREEPS

    if "Mpp" in changes and "Jc" not in changes:
        changes = dict(changes, Jc=p.Jc + (changes["Mpp"] - p.Mpp))
    creep = {n: changes.pop(n) for n in CREEPS if n in changes}
    if not all(v > 0 for v in creep.values()):
        raise ParameterError(f"creep dampings must be > 0 N·m·s, got {creep}")
    q = dataclasses.replace(p, **changes)
    # MuJoCo weighs the friction constraint at qpos0, θ = 0
    q = dataclasses.replace(q, Rp=p.Rp * p.Mpp / q.Mpp, Ry=p.Ry * p.yaw_inertia(0.0) / q.yaw_inertia(0.0))
    for axis, n in enumerate(CREEPS):  # a creep damping given sets R = b/creep (RigParams.creep_p)
        if n in creep:
            q = dataclasses.replace(q, **{("Rp", "Ry")[axis]: (q.bp, q.by)[axis] / creep[n]})
    return q


def _has_rates(lg: RigLog) -> bool:
    """Whether a log has logged rates on every axis it measured."""
    return lg.rates is not None and bool(np.all(np.isfinite(lg.rates[:, np.array(lg.axes, dtype=bool)])))


# ------------------------------------------------------- the parameterisation
class MemberRig(Rig):
    """A family member's parameterisation: the family's record on its compiled analytic twin.

    The freed parameters (:data:`MEMBER_FREE`) on a relative log scale around the member's values (those 0 there
    from :data:`ZERO_START`), kept within ``e^±``:data:`MAX_LOG`, ``Jc`` and the friction regularisers following
    the inertias (:func:`with_inertias`); the replays through the twin (:class:`~heli_mj.sysid._replay.TwinReplay`),
    which clips the logged volts to the member's limits as the rig did; the windows' starting states fitted or
    held (``states``, :data:`WINDOW_STATES`); predictions not quantised; the physics step read from the MJCF;
    Levenberg–Marquardt with a weak pull towards the preset (:data:`PRIOR`), released when the logs determine
    every parameter.

    Args:
      path: the member's MJCF (its values are the start, its ``<option timestep>`` the physics step).
      names: the freed parameters (names or one comma-separated string), each of :data:`MEMBER_FREE` once.
      states: how the windows' starting states enter the fit (:data:`WINDOW_STATES`).
      threads: the twin replay's threads (the results do not depend on them).

    Raises:
      ParameterError: an unknown or repeated name, a freed parameter with no start value, an unknown ``states``.
      ModelFileError: an MJCF the family's equations do not describe.
    """

    period_advice = ""
    unstable = "the member's replay of the logs is unstable: check units (V, rad) and signs"
    unstable_jacobian = "the model became unstable while differentiating: the logs or the start are far off"
    counts = (0, 0)  # the predictions are not quantised: quantisation is one more noise

    def __init__(
        self, path: str | os.PathLike, names: Sequence[str] | str, *, states: str = "auto", threads: int = 2
    ) -> None:
        from heli_mj import mjlog
        from heli_mj.model.mjcf import load_rig
        from heli_mj.model.params import beam_principal, model_ids, rig_params
        from heli_mj.model.terms import JOINT_USER

        names = tuple(n.strip() for n in (names.split(",") if isinstance(names, str) else names) if n.strip())
        for n in names:
            if n not in MEMBER_FREE:
                raise ParameterError(
                    f"--params: unknown parameter {n!r} for this rig; allowed: {', '.join(MEMBER_FREE)}"
                )
        if len(set(names)) != len(names) or not names:
            raise ParameterError("--params: name each parameter once (at least one)")
        with mjlog.quiet():
            model = load_rig(path)
            base = rig_params(model)
        self.a_x = beam_principal(model, model_ids(model))[1][0]  # the beam's axial inertia (not fitted)
        self.names, self.base, self.dt_base = names, base, float(model.opt.timestep)
        self.offsets = off = offsets()
        self.start_values = {n: (getattr(base, n) + off[n] if n in off else getattr(base, n) or
                                 ZERO_START.get(n, 0.0)) for n in names}  # fmt: skip
        for n, speed, joint in (("stiction_p", base.stribeck_p, "pitch"), ("stiction_y", base.stribeck_y, "yaw")):
            if n in names and not speed > 0:
                raise ParameterError(f"--params {n}: give the {joint} joint its Stribeck speed in the MJCF first "
                                     f'(<size nuser_jnt="{JOINT_USER}"/>, the joint\'s user="0 v_s", v_s in '
                                     "rad/s)")  # fmt: skip
        zero = [n for n in names if self.start_values[n] == 0.0]
        if zero:
            raise ParameterError(f"{zero[0]} is 0 in the member's MJCF: give it a non-zero start value there")
        if states not in WINDOW_STATES:
            raise ParameterError(f"--window-states {states!r}: allowed: {', '.join(WINDOW_STATES)}")
        jp = base.Jp_cm
        if "Jc" in names and 2 * self.a_x < PLANAR * jp:
            raise ParameterError(
                f"--params: Jc cannot move on {Path(path).name}: its beam is planar (axial inertia {self.a_x:.3g} "
                f"kg·m²), so a rigid beam keeps Jc within {2 * self.a_x:.3g} of Mpp − m·r² = {jp:.6g}; free Mpp "
                "(Jc follows it), or give the beam its axial inertia in the MJCF"
            )
        self.states, self.threads = states, threads
        self.rest = rest_angles(base.lx, base.lz)

    def start(self) -> np.ndarray:
        return np.array([self.start_values[n] for n in self.names])

    def sim_base(self, records: Sequence[RigLog]) -> RigParams:
        return self.base  # its own voltage limits: the twin clips the logged volts to them, as MuJoCo's ctrlrange

    def _values(self, prob: Problem, z: np.ndarray) -> dict[str, float]:
        """The freed parameters' values at ``z`` (each within ``e^±MAX_LOG`` of its start; less its offset,
        :func:`offsets`)."""
        return {n: float(prob.b0[i] * math.exp(min(max(z[i], -MAX_LOG), MAX_LOG))) - self.offsets.get(n, 0.0)
                for i, n in enumerate(prob.names)}  # fmt: skip

    def at(self, prob: Problem, z: np.ndarray) -> RigParams:
        p = with_inertias(prob.sim_base, **self._values(prob, z))
        why = not_rigid(p, self.a_x)
        if why is not None:  # the fit stays where a rigid body can be (the objective is not defined elsewhere)
            raise ParameterError(why)
        return p

    def project(self, prob: Problem, z: np.ndarray) -> np.ndarray:
        """Freed inertias back inside the rigid beams: ``Jc`` into ``[jp − 2·a_x, jp]`` (``jp = Mpp − m·r²``; the
        beam's principal inertias ``(a_x, jp, a_x + Jc)`` then each no larger than the other two together),
        ``Jy`` above ``a_x``, ``tilt`` inside ``±π/4`` and the creep dampings inside what MuJoCo's friction can be
        (:meth:`~heli_mj.model.params.RigParams.creep_range`; :func:`~heli_mj.sysid.results.not_rigid`). Where the
        preset's beam is planar (``a_x`` ≈ 0) the band is narrow: a step that moves ``Mpp`` takes ``Jc`` with it, as
        when ``Jc`` is not freed."""
        from heli_mj.model.terms import CREEPS

        names = prob.names
        if not {"Jc", "Jy", "tilt", *CREEPS} & set(names):
            return z
        vals = self._values(prob, z)
        jp = with_inertias(prob.sim_base, **{n: v for n, v in vals.items() if n not in CREEPS}).Jp_cm
        edge = self.offsets["tilt"] * (1 - 1e-9)  # inside the principal axes' bound, where the nearest axis is still x
        out = self._clamped(prob, z, vals, {"Jy": (self.a_x * (1 + 1e-9), math.inf), "Jc": (jp - 2 * self.a_x, jp),
                                            "tilt": (-edge, edge)})  # fmt: skip
        if CREEPS[0] in vals or CREEPS[1] in vals:  # at the inertias just clamped
            vals = self._values(prob, out)
            q = with_inertias(prob.sim_base, **{n: v for n, v in vals.items() if n not in CREEPS})
            out = self._clamped(prob, out, vals, {n: q.creep_range(axis) for axis, n in enumerate(CREEPS)})
        return out

    def _clamped(self, prob: Problem, z: np.ndarray, vals: dict, bounds: dict) -> np.ndarray:
        """``z`` with each freed parameter of ``bounds`` (name: (lo, hi)) moved inside them."""
        names, out = prob.names, np.array(z, dtype=float)
        for n, (lo, hi) in bounds.items():
            off = self.offsets.get(n, 0.0)
            if n in vals and lo <= hi and not lo <= vals[n] <= hi and min(max(vals[n], lo), hi) + off > 0:
                out[names.index(n)] = math.log((min(max(vals[n], lo), hi) + off) / prob.b0[names.index(n)])
        return out

    def fitted(self, records: Sequence[RigLog], win: Windows) -> np.ndarray:
        if self.states == "auto":
            return np.array([not _has_rates(records[i]) for i in win.log])  # per window: its log has no rates
        return np.full(win.n, self.states == "free")

    def replay(self, prob: Problem, n_sets: int) -> TwinReplay:
        return TwinReplay(prob.logs, prob.win, n_sets, prob.dt, prob.n_sub, self.threads)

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
        # with the pull first; where the logs then determine every parameter, without it from there (the data's
        # own optimum, which the intervals describe)
        prob = obj.prob
        fit = levenberg_marquardt(obj, z, s, r, PRIOR, max_iter, progress, t_start, ROUND_OFF)
        unc = uncertainty(prob, fit)
        prior = "kept"
        if not unc.lacking and PRIOR > 0:
            free = levenberg_marquardt(obj, fit.z, fit.s, fit.r, 0.0, max_iter, progress, t_start, ROUND_OFF)
            unc_free = uncertainty(prob, free)
            if not unc_free.lacking:
                fit = dataclasses.replace(free, iterations=fit.iterations + free.iterations)
                unc, prior = unc_free, "released"
        return dataclasses.replace(fit, prior=prior), unc


# ------------------------------------------------------------------ the fit
def identify_member(
    logs: Sequence[RigLog | str | os.PathLike],
    path: str | os.PathLike,
    *,
    params: Sequence[str] | str = MEMBER_DEFAULT,
    window: float = FIT_WINDOW,
    max_iter: int = MAX_ITER,
    progress: Callable[[str], None] | None = None,
    states: str = "auto",
    threads: int = 2,
) -> MemberFit:
    """Fit a member's parameters to the logs (all sharing one sample period).

    ``states`` (:data:`WINDOW_STATES`): whether each window's starting state is fitted with the parameters or
    held at the log's measured state (``threads``: the replay's, results independent of them). Fitted
    states absorb what the model lacks over a window (a fit on a real rig's logs then predicts worse from
    measured states than its residual says); held ones pass the error of their estimate into the
    parameters, which a derivative of noisy angles makes large.
    """
    t0 = time.perf_counter()
    rig = MemberRig(path, params, states=states, threads=threads)
    records = content_order(prepare_logs(logs))  # the result is the same whatever order the logs came in
    if not isinstance(max_iter, int) or isinstance(max_iter, bool) or max_iter < 1:
        raise ParameterError(f"--max-iter must be a whole number >= 1, got {max_iter!r}")
    out = fit_logs(rig, records, window, max_iter, progress, t0)
    held: dict[str, str] = {}
    iterations = out.fit.iterations
    while out.unc.degenerate and len(rig.names) > 1:
        hold = [n for n in rig.names if n not in out.unc.subset]
        if len(hold) >= len(rig.names):  # nothing the logs determine would be left: report what is lacking
            break
        for n in hold:
            held[n] = out.unc.lacking.get(n, "not determined by these logs") + f" (with {len(rig.names)} freed)"
        keep = [i for i, n in enumerate(rig.names) if n not in hold]
        if progress:
            progress(f"holding {', '.join(hold)} at the preset ({held[hold[0]]}); fitting the other {len(keep)} "
                     "again")  # fmt: skip
        z0 = out.fit.z[keep]
        rig = MemberRig(path, [rig.names[i] for i in keep], states=states, threads=threads)
        out = fit_logs(rig, records, window, max_iter, progress, t0, z0=z0)
        iterations += out.fit.iterations
    return _member_fit(out, t0, held, iterations)


def _member_fit(out: Outcome, t0: float, held: dict[str, str], iterations: int) -> MemberFit:
    """The :class:`MemberFit`: RMS per axis before and after (rad), counts, steps, seconds, the parameters held
    at the preset (``held``, name → why) and the values with their 95 % intervals (every fit's iterations
    together: ``iterations``)."""
    prob, fit, unc = out.prob, out.fit, out.unc
    win, names = prob.win, prob.names
    summary = {
        "rms": axis_rms(fit.r, prob),
        "rms_base": axis_rms(out.r_base, prob),
        "windows": win.n, "samples": int(win.mask.sum()), "iterations": iterations, "converged": fit.converged,
        "window_s": float(np.median(win.length) * prob.period), "physics_step_s": prob.dt,
        "env_steps": int(out.env_steps), "elapsed_s": time.perf_counter() - t0,
        "model": "the family's analytic twin (equal to the MJCF to round-off: heli-mj validate --rig)",
        "window_states": {"fitted": int(prob.fitted.sum()), "measured": int((~prob.fitted).sum())},
        "prior": {"share": PRIOR, "final": fit.prior},
        "held_axes": {lg.source: [a for a, h in zip(("pitch", "yaw"), lg.held) if h]
                      for lg in prob.logs if any(lg.held)},  # RigLog.held: held still in the replays
        "unlogged_axes": {lg.source: [a for a, u in zip(("pitch", "yaw"), lg.unlogged) if u]
                          for lg in prob.logs if any(lg.unlogged)},  # RigLog.unlogged: free from rest in the replays
        "logs": [{"source": lg.source, "rms": got, "rms_base": base}
                 for lg, got, base in zip(prob.logs, log_rms(fit.r, prob), log_rms(out.r_base, prob))],
    } | rate_summary(prob, fit.r, out.r_base)  # fmt: skip
    fixed = {n: WHY_FIXED.get(n, "the preset's") for n in MEMBER_FREE if n not in names and n not in held}
    ident = prob.at(fit.z)  # inside the physical members: the fit never leaves them
    ci = intervals(names, ident, unc.std, unc.t_q, offsets())
    ok = fit.converged and not unc.degenerate  # intervals merely wide: determined, weakly (the report says so)
    return MemberFit(ok, names, prob.base, ident, ci, dict(zip(names, map(float, unc.std))), dict(unc.lacking),
                     fixed, summary, held)  # fmt: skip


def predict_twin(
    lg: RigLog, params: RigParams, window: float = 1.0, *, mjcf: str | os.PathLike | None = None
) -> dict:
    """``heli-mj predict``'s two figures for one log on a member's parameters, through the family's twin.

    The same windows, starting states, rotor states and filter as :func:`heli_mj.sysid.predict.predict` on the
    member's MJCF (which the twin equals to round-off), and the same physics step: the largest no longer than
    the MJCF's ``<option timestep>`` that divides the log's sample period (``mjcf``: the member's file; None: the
    shipped default model's, which every shipped member shares). Returns ``{"window_rms": [θ, φ],
    "free_run_rms": [θ, φ], "windowed": (n, 2), "free_run": (n, 2)}`` (None for an axis the log lacks; on a
    rate-only axis the rate, rad/s, as :attr:`~heli_mj.sysid.riglog.RigLog.observed`).
    """
    from heli_mj.model.mjcf import model_timestep

    m = int(round(window / lg.period))
    if m < 2:
        raise ParameterError(f"window {window:g} s is under 2 samples of {lg.source}")
    n_sub = max(1, math.ceil(lg.period / model_timestep(mjcf) - 1e-9))
    dt = lg.period / n_sub
    rest = rest_angles(params.lx, params.lz)
    out = {}
    for key, starts in (("windowed", np.arange(0, lg.n, m)), ("free_run", np.array([0]))):
        lengths = np.minimum(m if key == "windowed" else lg.n, lg.n - starts)
        win = assemble_windows([lg], np.zeros(starts.size, dtype=int), starts, lengths, lg.period,
                               smooth_angles=False, rest=rest)  # fmt: skip
        replay = TwinReplay([lg], win, 1, dt, n_sub)
        if win.needs_rates:
            ang, rates, ok = replay.run_states([params], win.x0[None])
            ang = win.observe(ang, rates)[0]
        else:
            ang, ok = replay.run([params], win.x0[None])
            ang = win.observe(ang)[0]
        pred = np.full((lg.n, 2), np.nan)
        for w in range(win.n):
            s0, n = int(starts[w]), int(lengths[w])
            pred[s0 : s0 + n] = ang[w, :n]
        pred[:, ~np.array(lg.axes)] = np.nan
        out[key] = pred
        err = pred - lg.observed
        out[key.replace("windowed", "window") + "_rms"] = [
            float(np.sqrt(np.mean(err[:, a] ** 2))) if lg.axes[a] and ok else None for a in range(2)
        ]
    return out
