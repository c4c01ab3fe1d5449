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

``replay_volts_rms`` answers a question before all of these: *is the controller under test the one the rig
ran?* It feeds the controller the logged measurements and reference, tick by tick from the log's start (its
integrators from 0), and compares its volts with the logged volts (both within the voltage limits). A few
millivolts say it is; volts say the gains, the law or its cancellation differ, and the closed-loop figures
are then of another controller.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from heli_mj.errors import InputError

__all__ = ["STEP_SHARE", "ClosedLoop", "check_closed_loop_log", "closed_loop_setup", "closed_loop_table",
           "log_reference", "predict_closed_loop", "replay_volts", "write_closed_loop_figure"]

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

    @property
    def period(self) -> float:
        return float(np.median(np.diff(self.t)))

    def as_dict(self) -> dict:
        """``{"rms", "iae_model", "iae_rig", "volts_rms", "replay_volts_rms"}``, each ``[θ or Vp, φ or Vy]``
        (rad, rad·s, V), with the controller, the encoders it saw the model through, the run's status and why it
        diverged."""
        def rms(a: np.ndarray) -> list[float | None]:
            return [float(math.sqrt(np.mean(a[:, i] ** 2))) if np.all(np.isfinite(a[:, i])) else None
                    for i in range(2)]  # fmt: skip

        def iae(angles: np.ndarray) -> list[float | None]:
            e = np.abs(angles - self.reference)
            return [float(np.sum(e[:, i]) * self.period) if np.all(np.isfinite(e[:, i])) else None for i in range(2)]

        return {
            "controller": self.controller,
            "encoder_counts": [int(c) for c in self.encoder_counts],
            "status": self.status,
            "reason": self.reason,
            "rms": rms(self.predicted - self.measured),
            "iae_model": iae(self.predicted),
            "iae_rig": iae(self.measured),
            "volts_rms": rms(self.volts_model - self.volts_log),
            "replay_volts_rms": rms(self.volts_replay - self.volts_log),
        }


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


def _counts(lg, counts) -> tuple[int, int]:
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
    sensors = SensorConfig(encoder_counts=_counts(lg, encoder_counts), estimator="lowpass2", omega=f.omega,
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


def predict_closed_loop(
    lg,
    controller: str,
    *,
    mjcf: str | os.PathLike | None = None,
    gains=None,
    encoder_counts: int | tuple[int, int] | None = None,
    disturbance=None,
) -> ClosedLoop:
    """The closed-loop prediction of log ``lg`` (see the module docstring) with ``controller`` (a name,
    ``module:Class`` or ``FILE.py:Class``) and its ``gains`` (a record, or None: its defaults) on the model
    ``mjcf`` (None: the shipped default). ``encoder_counts``: the rig's encoders ``(pitch, yaw)``, in place of
    the log's (0: not quantised). ``disturbance``: a torque on the model besides the volts
    (:func:`closed_loop_setup`).

    Raises:
      InputError: a log without what the prediction needs (:func:`check_closed_loop_log`).
      UserCodeError: an error in a user's controller, naming its file and line.
    """
    from heli_mj import controllers, mjlog
    from heli_mj.sim.runner import run

    setup = closed_loop_setup(lg, mjcf=mjcf, encoder_counts=encoder_counts, disturbance=disturbance)
    ctrl = controllers.make_controller(controller, gains, scenario=setup)
    ref = log_reference(lg)
    with mjlog.quiet():
        res = run(setup, ctrl, 1, reference=ref, metrics=False)
    predicted = res.signals["q_measured"][:, 0, :]
    volts_log = np.clip(lg.volts, -setup.v_max, setup.v_max)
    replay = replay_volts(ctrl, lg, ref, setup.times())
    return ClosedLoop(lg.source, str(controller), lg.t.copy(), lg.angles.copy(), predicted, ref[0], volts_log,
                      res.volts[:, 0, :], replay, res.status[0].value, res.fail_reason[0],
                      setup.scenario.sensors.encoder_counts)  # fmt: skip


# ------------------------------------------------------------------ outputs
def closed_loop_table(preds) -> str:
    """The closed-loop figures of :class:`ClosedLoop` records as a table: trajectory RMS (mrad), IAE of model
    and rig (rad·s, and the model's relative difference), the volts' RMS and the replay's (V)."""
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
        if mixed:
            lines.append(f"  the controller saw the model's angles {angles}")
        if p.status != "ok":
            lines.append(f"  the model's run {p.status}: {p.reason}")
    if seen and not mixed:
        lines.append(f"the controller saw the model's angles {seen[0]}")
    return "\n".join(lines)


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
