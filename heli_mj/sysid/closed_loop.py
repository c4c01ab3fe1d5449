"""Closed-loop prediction of a rig log: the rig's own controller against the model (``heli-mj predict
--controller``).

An open-loop prediction replays the logged volts; a closed-loop one asks the question a control engineer
brings: *would my controller do on the rig what it does here?* It runs the controller against the model
from the log's first state, with what the rig's controller had:

* **the log's reference** (a manifest's ``theta_ref``, ``phi_ref``), sample by sample; its rates are 0
  where it is a sequence of steps (every sample-to-sample change 0 but a few jumps: a step's rates on either
  side of its jump), else the central differences of the samples (:func:`log_reference`);
* **the sensor chain**: the model's angles quantised by the log's encoders (its ``encoder_counts``, or
  ``counts``), then the log's filter (QUARC's "Generate Current State", the ``lowpass2`` estimator): the
  controller sees that filter's angle and rate, as the rig's did (:mod:`heli_mj.sim.sensors`);
* **the model's voltage limits**, and its control period the log's sample period.

It then compares the model's angles *as the log measures them* (the same filter's output) with the logged
ones, and each trajectory's tracking error with the rig's: ``rms`` ``[θ, φ]`` (rad) of model − log, the
integral of absolute error ``∫|angle − reference| dt`` of the model (``iae_model``) and of the rig
(``iae_rig``), rad·s, and ``volts_rms`` (V), the model's volts against the logged ones.

**An ensemble of start states** (``ensemble`` M > 1, ``heli-mj predict --ensemble M``). The log's first
state is known to one encoder count: every true angle within half a count of the first reading reads the same.
A loop whose law switches (a robust finite-time controller's sign terms) or hunts over the counts at rest is
chaotic there: starts a fraction of a count apart, or a parameter one unit in its last digit away, part within a
few seconds and give trajectory RMS up to about 1.7 mrad apart in pitch on the Aero's logs. One run from the
first reading is then one draw of what the model predicts. Member 0 starts at the log's first state; member ``k``
>= 1 at the count that state reads, its angles moved by ``u·(one count)``, ``u`` uniform in [−½, ½) per quantised
axis, drawn from its own stream (``seed``, ``k``), so a member's start does not depend on how many there are
(:func:`ensemble_starts`). The figures are then over every member's samples: ``rms`` and ``volts_rms`` the root
mean square over all of them, ``iae_model`` the members' mean, and ``ensemble`` gives each figure's spread over
the members and member 0's own. A member that diverged blanks the pooled figures of its axis (None), as a single
run that diverged does: the ensemble is one prediction, and ``diverged`` counts them.

``replay_volts_rms`` answers a question before all of these: *is the controller under test the one the rig
ran?* It feeds the controller the logged measurements and reference, tick by tick from the log's start (its
integrators from 0), and compares its volts with the logged volts (both within the voltage limits). A few
millivolts say it is; volts say the gains, the law or its cancellation differ, and the closed-loop figures
are then of another controller.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass

import numpy as np

from heli_mj.errors import InputError

__all__ = ["STEP_SHARE", "ClosedLoop", "check_closed_loop_log", "check_ensemble", "closed_loop_plan",
           "closed_loop_setup", "closed_loop_table", "ensemble_record", "ensemble_starts", "log_reference",
           "loop_counts", "predict_closed_loop", "replay_volts", "write_closed_loop_figure"]

STEP_SHARE = 0.01
"""A logged reference axis whose samples change at no more than this share of the sample steps is a sequence of
steps: its rates are 0 (:func:`log_reference`)."""


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """One log's closed-loop prediction (:func:`predict_closed_loop`).

    Attributes:
      source: the log's source.
      controller: the controller's name (``FILE.py:Class`` for a user's).
      t: ``(n,)`` the log's sample times, s.
      measured: ``(n, 2)`` the logged angles ``[θ, φ]``, rad.
      predicted: ``(n, 2)`` the model's angles as the log measures them, rad (NaN after a divergence).
      reference: ``(n, 2)`` the log's reference, rad.
      volts_log: ``(n, 2)`` the logged volts within the voltage limits, V.
      volts_model: ``(n, 2)`` the model's volts, V.
      volts_replay: ``(n, 2)`` the controller's volts on the logged measurements, V.
      status: the model's run: ``ok`` or ``diverged`` (``reason`` says where).
      reason: why the run diverged ('' if it did not).
      encoder_counts: ``(pitch, yaw)`` the encoders the controller saw the model through, counts a revolution
        (0: not quantised).
      members: ``(n, M, 2)`` every ensemble member's angles as the log measures them, member 0 ``predicted``
        (None: M = 1, ``predicted`` alone).
      members_volts: ``(n, M, 2)`` every member's volts, member 0 ``volts_model`` (None: M = 1).
      seed: the ensemble's seed (:func:`ensemble_starts`).
      reasons: ``(M,)`` why each member diverged ('' where it did not; None: M = 1, ``reason``).
    """

    source: str
    controller: str
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    reference: np.ndarray
    volts_log: np.ndarray
    volts_model: np.ndarray
    volts_replay: np.ndarray
    status: str
    reason: str
    encoder_counts: tuple[int, int]
    members: np.ndarray | None = None
    members_volts: np.ndarray | None = None
    seed: int = 0
    reasons: tuple[str, ...] | None = None

    @property
    def period(self) -> float:
        return float(np.median(np.diff(self.t)))

    @property
    def size(self) -> int:
        """The ensemble's members M (1: the run from the log's first state alone)."""
        return 1 if self.members is None else int(self.members.shape[1])

    def member_angles(self) -> np.ndarray:
        """``(n, M, 2)`` every member's angles as the log measures them."""
        return self.predicted[:, None, :] if self.members is None else self.members

    def member_volts(self) -> np.ndarray:
        """``(n, M, 2)`` every member's volts."""
        return self.volts_model[:, None, :] if self.members_volts is None else self.members_volts

    def as_dict(self) -> dict:
        """``{"rms", "iae_model", "iae_rig", "volts_rms", "replay_volts_rms"}``, each ``[θ or Vp, φ or Vy]``
        (rad, rad·s, V), with the controller, the encoders it saw the model through, the run's status and why it
        diverged. Over an ensemble (M > 1) ``rms`` and ``volts_rms`` are over every member's samples, ``iae_model``
        the members' mean, and ``ensemble`` gives ``members``, ``seed``, how many ``diverged``, per figure (``rms``,
        ``iae_model``) the members' ``sd`` (ddof 0), ``min`` and ``max``, and under ``first`` member 0's own (the
        run from the log's first state): each ``[θ, φ]``, None on an axis where a member is not finite (one member
        that diverged blanks that axis's spread and pooled figures: the ensemble is one prediction)."""
        angles, volts = self.member_angles(), self.member_volts()

        def rms(a: np.ndarray) -> list[float | None]:  # (n, M, 2): over every member's samples
            return [float(math.sqrt(np.mean(np.ravel(a[..., i]) ** 2))) if np.all(np.isfinite(a[..., i])) else None
                    for i in range(2)]  # fmt: skip

        def member_sums(a: np.ndarray) -> np.ndarray:  # (n, M, 2) -> (M, 2), each a sum over one member's axis
            return np.array([[np.sum(a[:, k, i]) for i in range(2)] for k in range(a.shape[1])]).reshape(-1, 2)

        def iae_members(a: np.ndarray) -> np.ndarray:  # (M, 2)
            return member_sums(np.abs(a - self.reference[:, None, :])) * self.period

        def stats(per: np.ndarray) -> dict:  # (M, 2) per member
            ok = [bool(np.all(np.isfinite(per[:, i]))) for i in range(2)]
            return {k: [float(f(per[:, i])) if ok[i] else None for i in range(2)]
                    for k, f in (("sd", np.std), ("min", np.min), ("max", np.max))}  # fmt: skip

        def first(per: np.ndarray) -> list[float | None]:
            return [float(v) if np.isfinite(v) else None for v in per[0]]

        iae_m = iae_members(angles)
        out = {
            "controller": self.controller,
            "encoder_counts": [int(c) for c in self.encoder_counts],
            "status": self.status,
            "reason": self.reason,
            "rms": rms(angles - self.measured[:, None, :]),
            "iae_model": [float(np.mean(iae_m[:, i])) if np.all(np.isfinite(iae_m[:, i])) else None
                          for i in range(2)],  # fmt: skip
            "iae_rig": [float(v) if np.isfinite(v) else None for v in iae_members(self.measured[:, None, :])[0]],
            "volts_rms": rms(volts - self.volts_log[:, None, :]),
            "replay_volts_rms": rms((self.volts_replay - self.volts_log)[:, None, :]),
        }
        if self.size > 1:
            err = angles - self.measured[:, None, :]
            per_rms = np.sqrt(member_sums(err**2) / err.shape[0])
            diverged = sum(bool(r) for r in self.reasons) if self.reasons is not None else 0
            out["ensemble"] = {"members": self.size, "seed": self.seed, "diverged": diverged, "rms": stats(per_rms),
                               "iae_model": stats(iae_m),
                               "first": {"rms": first(per_rms), "iae_model": first(iae_m)}}  # fmt: skip
        return out


def check_closed_loop_log(lg) -> None:
    """An InputError, one line, unless ``lg`` holds what a closed-loop prediction needs: a reference, both
    angles and rates, and one filter on the angles (what the rig's controller saw)."""
    if lg.reference is None:
        raise InputError(f"{lg.source}: a closed-loop prediction needs the log's reference (theta_ref and phi_ref "
                         "in its log.toml)")  # fmt: skip
    if not all(lg.axes) or any(lg.rate_only) or lg.rates is None or not np.all(np.isfinite(lg.rates)):
        raise InputError(f"{lg.source}: a closed-loop prediction needs both angles and both rates logged (what the "
                         "rig's controller saw)")  # fmt: skip
    filters = {id(lg.filter_of(s)) for s in ("theta", "phi", "theta_dot", "phi_dot")}
    f = lg.filter_of("theta")
    if f is None or len(filters) != 1:
        raise InputError(f"{lg.source}: a closed-loop prediction needs the filter the rig's controller saw its "
                         "angles and rates through, one for all four ([sensors] filter in its log.toml)")  # fmt: skip


def log_reference(lg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q_d, q̇_d, q̈_d)``, each ``(n, 2)``, of the log's reference: the samples; per axis rates of 0 where
    the samples are a sequence of steps (at most :data:`STEP_SHARE` of the sample steps change it), else
    central differences of the samples (``numpy.gradient``) and of those."""
    r = np.asarray(lg.reference, dtype=float)
    rd, rdd = np.zeros_like(r), np.zeros_like(r)
    for a in range(2):
        changes = np.count_nonzero(np.diff(r[:, a]))
        if r.shape[0] > 2 and changes > STEP_SHARE * (r.shape[0] - 1):
            rd[:, a] = np.gradient(r[:, a], lg.period)
            rdd[:, a] = np.gradient(rd[:, a], lg.period)
    return r, rd, rdd


def loop_counts(lg, counts) -> tuple[int, int]:
    """``counts`` (one whole number >= 0 or a pair) as ``(pitch, yaw)``; None: the log's."""
    if counts is None:
        return lg.encoder_counts
    c = (counts, counts) if np.ndim(counts) == 0 else tuple(counts)
    if len(c) != 2 or any(not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 0 for v in c):
        raise InputError(f"encoder counts {counts!r}: a whole number >= 0 or two, pitch and yaw")
    return int(c[0]), int(c[1])


def closed_loop_setup(lg, *, mjcf: str | os.PathLike | None = None,
                      encoder_counts: int | tuple[int, int] | None = None, disturbance=None):  # fmt: skip
    """The resolved scenario of a closed-loop prediction of ``lg`` on ``mjcf``: the log's duration and sample
    period as the control period, its first state, its encoders (``encoder_counts`` in their place) and filter as
    the controller's sensor chain, divergence limits far beyond the rig's (``check_closed_loop_log`` first).
    ``disturbance``: a :class:`heli_mj.sim.scenario.Disturbance` on the model besides the log's volts, entering
    as the torque ``−d`` as in every scenario (the thesis' sign, eq. 3.12; None: none), to ask what an effect the
    model lacks would do to the loop."""
    from heli_mj.sim.scenario import Disturbance, Limits, Scenario, resolve
    from heli_mj.sim.sensors import SensorConfig

    check_closed_loop_log(lg)
    f = lg.filter_of("theta")
    rate = 1.0 / lg.period
    x0 = (float(lg.angles[0, 0]), float(lg.rates[0, 0]), float(lg.angles[0, 1]), float(lg.rates[0, 1]))
    sensors = SensorConfig(encoder_counts=loop_counts(lg, encoder_counts), estimator="lowpass2", omega=f.omega,
                           zeta=f.zeta)  # fmt: skip
    scenario = Scenario(name=f"closed loop of {lg.source}", duration=lg.n / rate, control_rate=rate,
                        plant="thrust", initial_state=x0, sensors=sensors, limits=Limits(pitch=math.pi, rate=1e3),
                        disturbance=Disturbance() if disturbance is None else disturbance)  # fmt: skip
    setup = resolve(scenario, mjcf=mjcf)
    if setup.n_ticks != lg.n:
        raise InputError(f"{lg.source}: its {lg.n} samples at {rate:.6g} Hz are {setup.n_ticks} control ticks")
    return setup


def replay_volts(ctrl, lg, ref, t: np.ndarray) -> np.ndarray:
    """``(n, 2)`` the volts of controller ``ctrl`` (reset here) fed the log's measurements and reference
    ``ref`` (:func:`log_reference`) at the ticks ``t``, from the log's first sample."""
    from heli_mj import usercode

    ctrl.reset(1)
    out = np.empty((lg.n, 2))
    q, qd = np.ascontiguousarray(lg.angles), np.ascontiguousarray(lg.rates)
    with usercode.boundary(type(ctrl)):
        for k in range(lg.n):
            out[k] = ctrl(t[k], q[k : k + 1], qd[k : k + 1], ref[0][k], ref[1][k], ref[2][k])[0]
    return out


def check_ensemble(members, seed, counts: tuple[int, int]) -> None:
    """An ensemble's size and seed, refused in one line: ``members`` a whole number >= 1, ``seed`` one >= 0, and
    more than one member only where an encoder quantises an angle (its starts differ within one count)."""
    for name, v, low in (("ensemble", members, 1), ("seed", seed, 0)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < low:
            raise InputError(f"{name} {v!r}: a whole number >= {low}")
    if members > 1 and not any(counts):
        raise InputError(f"an ensemble of {members} start states needs an encoder on one angle at least (the "
                         "log's [sensors] encoder_counts, or --encoder-counts N,M): its starts differ within one "
                         "count")  # fmt: skip


def ensemble_starts(x0, counts: tuple[int, int], members: int, seed: int = 0) -> np.ndarray:
    """``(members, 4)`` start states ``[θ, θ̇, φ, φ̇]`` no encoder of ``counts`` ``(pitch, yaw)`` tells from
    ``x0``: member 0 is ``x0``; member ``k`` >= 1 has each quantised angle moved by ``u`` counts, ``u`` uniform in
    [−½, ½), drawn from its own stream ``SeedSequence(seed, spawn_key=(k,))`` (so member ``k``'s start is the
    same whatever the ensemble's size); an axis without an encoder (0) and the rates are not moved. The move is
    from the count ``x0`` reads (its angle rounded to the encoder's grid, :func:`heli_mj.sim.sensors.quantise`),
    so every member starts within the count member 0 reads, wherever in that count ``x0`` lies."""
    from heli_mj.sim.sensors import encoder_resolution, quantise

    check_ensemble(members, seed, counts)
    x = np.tile(np.asarray(x0, dtype=float), (members, 1))
    step = np.array([encoder_resolution(int(c)) for c in counts])
    read = quantise(x[0, 0::2], step)
    for k in range(1, members):
        u = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,))).uniform(-0.5, 0.5, 2)
        x[k, 0::2] = read + u * step
    return x


def closed_loop_plan(lg, controller: str, *, mjcf: str | os.PathLike | None = None, gains=None,
                     encoder_counts: int | tuple[int, int] | None = None, disturbance=None, ensemble: int = 1,
                     seed: int = 0):  # fmt: skip
    """``(setup, ctrl)``: the scenario of :func:`closed_loop_setup` and the controller built for it, once the
    ensemble is refused or allowed (:func:`check_ensemble`) and its batch fits in memory
    (:func:`heli_mj.sim.runner.check_memory`). Everything a closed-loop prediction checks before it simulates,
    so a command checks every log before its first run."""
    from heli_mj import controllers
    from heli_mj.sim.runner import check_memory, run_memory

    setup = closed_loop_setup(lg, mjcf=mjcf, encoder_counts=encoder_counts, disturbance=disturbance)
    check_ensemble(ensemble, seed, setup.scenario.sensors.counts)
    ctrl = controllers.make_controller(controller, gains, scenario=setup)
    needed, how = run_memory(setup, int(ensemble), len(ctrl.signal_names), False)
    check_memory(needed, f"{lg.source}: a closed loop of {ensemble} start state(s) ({how})",
                 "give a smaller --ensemble, or a shorter log")  # fmt: skip
    return setup, ctrl


def predict_closed_loop(
    lg,
    controller: str,
    *,
    mjcf: str | os.PathLike | None = None,
    gains=None,
    encoder_counts: int | tuple[int, int] | None = None,
    disturbance=None,
    ensemble: int = 1,
    seed: int = 0,
    nthread: int = 1,
) -> ClosedLoop:
    """The closed-loop prediction of log ``lg`` (see the module docstring) with ``controller`` (a name,
    ``module:Class`` or ``FILE.py:Class``) and its ``gains`` (a record, or None: its defaults) on the model
    ``mjcf`` (None: the shipped default). ``encoder_counts``: the rig's encoders ``(pitch, yaw)``, in place of
    the log's (0: not quantised). ``disturbance``: a torque on the model besides the volts
    (:func:`closed_loop_setup`). ``ensemble``: how many start states, the log's first and others within half a
    count of it (:func:`ensemble_starts`, from ``seed``), run as one batch on ``nthread`` threads (0: every CPU;
    the figures do not depend on it).

    Raises:
      InputError: a log without what the prediction needs (:func:`check_closed_loop_log`), an ensemble
        refused by :func:`check_ensemble` or too large for the memory limit (:func:`closed_loop_plan`).
      UserCodeError: an error in a user's controller, naming its file and line.
    """
    from heli_mj import mjlog
    from heli_mj.sim.runner import run

    setup, ctrl = closed_loop_plan(lg, controller, mjcf=mjcf, gains=gains, encoder_counts=encoder_counts,
                                   disturbance=disturbance, ensemble=ensemble, seed=seed)  # fmt: skip
    x0 = ensemble_starts(setup.scenario.initial_state, setup.scenario.sensors.counts, ensemble, seed)
    ref = log_reference(lg)
    with mjlog.quiet():
        res = run(setup, ctrl, ensemble, reference=ref, metrics=False, x0=x0, nthread=nthread)
    volts_log = np.clip(lg.volts, -setup.v_max, setup.v_max)
    return ensemble_record(lg, str(controller), ref[0], volts_log, res.signals["q_measured"], res.volts,
                           replay_volts(ctrl, lg, ref, setup.times()), tuple(str(r) for r in res.fail_reason),
                           setup.scenario.sensors.encoder_counts, seed)  # fmt: skip


def ensemble_record(lg, controller: str, reference: np.ndarray, volts_log: np.ndarray, angles: np.ndarray,
                    volts: np.ndarray, replay: np.ndarray, reasons: tuple[str, ...], encoder_counts: tuple[int, int],
                    seed: int = 0) -> ClosedLoop:  # fmt: skip
    """The :class:`ClosedLoop` of ``lg``'s closed loop run by any plant: every member's ``angles`` as the log
    measures them and ``volts``, each ``(n, M, 2)``, and why each diverged (``reasons``, '' where it did not);
    member 0's are the record's own, and the members' are kept where there are more than one."""
    bad = [k for k, r in enumerate(reasons) if r]
    m = len(reasons)
    reason = "" if not bad else (reasons[0] if m == 1 else
                                 f"{len(bad)} of {m} members, the first (member {bad[0]}): {reasons[bad[0]]}")
    many = m > 1
    return ClosedLoop(lg.source, controller, lg.t.copy(), lg.angles.copy(), angles[:, 0, :].copy(), reference,
                      volts_log, volts[:, 0, :].copy(), replay, "diverged" if bad else "ok", reason, encoder_counts,
                      angles if many else None, volts if many else None, seed,
                      reasons if many else None)  # fmt: skip


# ------------------------------------------------------------------ outputs
def closed_loop_table(preds) -> str:
    """The closed-loop figures of :class:`ClosedLoop` records as a table: trajectory RMS (mrad), IAE of model
    and rig (rad·s, and the model's relative difference), the volts' RMS and the replay's (V); under an
    ensemble's row, its members' spread."""
    head = (f"{'log':<34} {'RMS θ, φ [mrad]':>17} {'IAE model / rig θ [rad·s]':>27} {'φ':>21} "
            f"{'volts RMS [V]':>14} {'replay [V]':>18}")  # fmt: skip
    lines = ["closed loop: " + ", ".join(sorted({p.controller for p in preds})), head, "-" * len(head)]
    seen = [_seen_through(p.encoder_counts) for p in preds]
    mixed = len(set(seen)) > 1  # a line under each loop; else one under the table

    def num(v, scale=1.0, fmt=".3g"):
        return "—" if v is None else f"{scale * v:{fmt}}"

    for p, angles in zip(preds, seen):
        d = p.as_dict()
        src = p.source if len(p.source) <= 34 else "…" + p.source[-33:]
        iae = []
        for a in range(2):
            m, r = d["iae_model"][a], d["iae_rig"][a]
            rel = f" ({100 * (m / r - 1):+.0f} %)" if m is not None and r else ""
            iae.append(f"{num(m)} / {num(r)}{rel}")
        rms = f"{num(d['rms'][0], 1e3, '.4g')}, {num(d['rms'][1], 1e3, '.4g')}"
        volts = f"{num(d['volts_rms'][0])}, {num(d['volts_rms'][1])}"
        replay = f"{num(d['replay_volts_rms'][0], 1.0, '.2g')}, {num(d['replay_volts_rms'][1], 1.0, '.2g')}"
        lines.append(f"{src:<34} {rms:>17} {iae[0]:>27} {iae[1]:>21} {volts:>14} {replay:>18}")
        if "ensemble" in d:
            lines.append(_spread_line(d["ensemble"]))
        if mixed:
            lines.append(f"  the controller saw the model's angles {angles}")
        if p.status != "ok":
            lines.append(f"  the model's run {p.status}: {p.reason}")
    if seen and not mixed:
        lines.append(f"the controller saw the model's angles {seen[0]}")
    return "\n".join(lines)


def _spread_line(e: dict) -> str:
    """The line under an ensemble's row: its members' RMS and IAE, lowest to highest."""

    def span(fig, a, scale, fmt):
        lo, hi = e[fig]["min"][a], e[fig]["max"][a]
        return "—" if lo is None else f"{scale * lo:{fmt}}–{scale * hi:{fmt}}"

    gone = f"; {e['diverged']} diverged" if e.get("diverged") else ""
    return (f"  over {e['members']} starts within half a count of the first (seed {e['seed']}{gone}): the members' "
            f"RMS θ {span('rms', 0, 1e3, '.3g')}, φ {span('rms', 1, 1e3, '.3g')} mrad, IAE θ "
            f"{span('iae_model', 0, 1.0, '.4g')}, φ {span('iae_model', 1, 1.0, '.4g')} rad·s")  # fmt: skip


def _seen_through(counts: tuple[int, int]) -> str:
    """How the controller saw the model's angles: through which encoders, or unquantised."""
    if not any(counts):
        return "unquantised (no encoders: the log's [sensors] encoder_counts or --encoder-counts N,M gives the rig's)"
    return (f"through encoders of {counts[0]}, {counts[1]} counts a turn (θ, φ"
            + ("; 0: not quantised)" if not all(counts) else ")"))  # fmt: skip


def write_closed_loop_figure(preds, path) -> object:
    """Measured against predicted angles (with the reference) and volts, one log after another."""
    from heli_mj.viz.figures import agg_figure, save_figure

    fig = agg_figure()(figsize=(11, 10))
    axes = fig.subplots(4, 1, sharex=True)
    offset = 0.0
    for i, p in enumerate(preds):
        t = p.t - p.t[0] + offset
        first = i == 0
        for a, label in enumerate(("pitch θ [rad]", "yaw φ [rad]")):
            ax = axes[a]
            ax.plot(t, p.reference[:, a], color="0.6", lw=0.8, ls=":", label="reference" if first else None)
            ax.plot(t, p.measured[:, a], color="0.2", lw=1.0, label="rig" if first else None)
            if p.size > 1:  # the ensemble's range behind the run from the log's first state
                m = p.member_angles()[:, :, a]
                with warnings.catch_warnings():  # a member that diverged: NaN from there on
                    warnings.simplefilter("ignore", RuntimeWarning)
                    ax.fill_between(t, np.nanmin(m, axis=1), np.nanmax(m, axis=1), color="tab:blue", alpha=0.25,
                                    lw=0, label=f"model, {p.size} starts within half a count" if first else None)
            ax.plot(t, p.predicted[:, a], color="tab:blue", lw=0.9, label="model, closed loop" if first else None)
            ax.set_ylabel(label)
        for a, label in enumerate(("Vp [V]", "Vy [V]")):
            ax = axes[2 + a]
            ax.plot(t, p.volts_log[:, a], color="0.2", lw=0.7, label="rig" if first else None)
            ax.plot(t, p.volts_model[:, a], color="tab:blue", lw=0.7, label="model, closed loop" if first else None)
            ax.set_ylabel(label)
        offset = t[-1] + 2 * p.period
    axes[0].legend(loc="upper right", fontsize=8)
    axes[2].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s] (logs one after another)")
    fig.suptitle(f"heli-mj predict --controller {preds[0].controller}: the rig against the model's closed loop")
    fig.tight_layout()
    return save_figure(fig, path)
