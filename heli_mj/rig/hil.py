"""The real-time loop: any heli-mj controller against a rig (``heli-mj hil --connect URL``).

One loop owns the clock. Tick k is due at ``t0 + k·period`` on the host's
monotonic clock; the loop waits for that absolute deadline (a sleep, then a spin
of its last :data:`SPIN`), takes the newest fresh measurement, computes the
controller's volts for the scenario's reference at ``t = k·period``, clamps them
to the rig's limits and sends them. A tick that ends after the next one was due
makes the loop skip the missed ticks and count them (``skipped``); it never runs
them in a burst. A tick that starts more than :data:`LATE` of a period after its
deadline runs, and is counted ``late``.

A rig whose own clock paces it (:attr:`heli_mj.rig.interface.Rig.paced`: a Quanser
board's encoder-reader task on its hardware clock) is **hardware-timed**: there
are no host deadlines, each tick's read waits for the board's next sample, and
tick k is the board's k-th sample after the first. A sample that was already
waiting when read and is a whole period old (the next one is waiting too: the
loop fell behind) is skipped, never run in a burst; one read more than
:data:`LATE` of a period after it came is late. Against an emulator in
``--lockstep`` (the measurements say so) there are no deadlines either: each tick
waits for the measurement answering the previous command, so the loop runs
``heli-mj run``'s arithmetic exactly. ``timing["clock"]`` says which: ``host``,
``hardware`` or ``lockstep``.

Nothing in a tick is left to chance: the garbage collector is paused for the
session (:func:`heli_mj.rig.realtime.gc_paused`), every record is preallocated,
and the per-tick checks are scalar arithmetic.

Safety: the motors are armed only after a first fresh measurement; every way
out (the end, an exception, a signal) sends 0 V with the amplifiers off. It
stops, with one line and its own exit code (:data:`EXIT`), when the measured
state leaves the envelope (the scenario's ``[limits]``), when no fresh
measurement came for ``link_timeout`` (or the rig says its link is gone for good), when the rig reports its
watchdog tripped, when the controller's output is not finite, and on SIGINT / SIGTERM.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import numbers
import signal
import sys
import time
from dataclasses import dataclass

import numpy as np

from heli_mj import usercode
from heli_mj.errors import InputError
from heli_mj.rig.interface import flag, number, real, whole
from heli_mj.rig.link import RigLinkLost
from heli_mj.rig.protocol import M_LOCKSTEP, M_RATES, M_TRIPPED, newer
from heli_mj.rig.realtime import gc_paused, realtime_setup
from heli_mj.signals import SignalFlag
from heli_mj.sim.sensors import ESTIMATORS

__all__ = ["EXIT", "HilConfig", "HilResult", "MonotonicClock", "Stop", "run_hil"]


class Stop(str, enum.Enum):
    """Why the loop ended."""

    COMPLETED = "completed"
    ENVELOPE = "envelope"
    LINK_LOST = "link_lost"
    RIG_WATCHDOG = "rig_watchdog"
    CONTROLLER = "controller_output"
    SIGINT = "sigint"
    SIGTERM = "sigterm"


EXIT = {
    Stop.COMPLETED: 0,
    Stop.ENVELOPE: 4,
    Stop.LINK_LOST: 5,
    Stop.RIG_WATCHDOG: 6,
    Stop.CONTROLLER: 7,
    Stop.SIGINT: 130,
    Stop.SIGTERM: 143,
}
"""The exit code of each way the loop ends (2 stays bad input, 3 an internal error)."""

LATE = 0.1
"""A tick is late when it starts more than this fraction of a period after its deadline (hardware-timed: after
its sample came)."""

SPIN = 100e-6
"""s at the end of each wait for a deadline that the loop spins on the clock rather than sleeps: a sleep wakes
some tens of µs late even with the timer slack at 1 ns (a tick 0.1 ms late is late at 1 kHz); the spin costs a
tenth of a core at 1 kHz. :attr:`HilConfig.spin` sets another (``math.inf``: the whole wait)."""

DRIFT = 1e-3
"""Hardware-timed: how fast, in periods per tick, the loop lets its estimate of when the board's samples come
rise (1000 ppm: beyond any board's clock drift), so that a board slower than its nominal rate is not taken
for a loop that fell behind."""


class MonotonicClock:
    """The loop's clock: :func:`time.monotonic`, and a wait until an absolute time on it that sleeps, then spins
    its last ``spin`` s (the loop's: :data:`SPIN`). Tests give the loop a simulated clock with the same two
    methods."""

    def __init__(self, spin: float = 0.0) -> None:
        self.spin = float(spin)

    now = staticmethod(time.monotonic)

    def sleep_until(self, deadline: float) -> None:
        left = deadline - time.monotonic() - self.spin
        if left > 0:
            time.sleep(left)
        while time.monotonic() < deadline:
            pass


@dataclass(frozen=True)
class HilConfig:
    """Settings of the loop.

    Attributes:
      link_timeout: s without a fresh measurement after which the link is lost.
      connect_timeout: s to wait for the first measurement before arming.
      realtime: try SCHED_FIFO and mlockall (each is used only where permitted, and reported).
      priority: the SCHED_FIFO priority.
      cpu: pin the loop to this CPU (None: leave the affinity alone).
      spin: s at the end of each wait the loop spins rather than sleeps (None: :data:`SPIN`; ``math.inf``: the
        whole wait, a core kept busy, which holds the period without SCHED_FIFO, where a sleeping loop wakes when
        the scheduler lets it).
      estimator: one of :data:`heli_mj.sim.sensors.ESTIMATORS` (None: the scenario's ``[sensors] estimator``;
        ``derivative`` when that is ``none`` but the rig sends no rates). ``lowpass2`` takes the scenario's
        ``sensors.omega`` and ``sensors.zeta``.
    """

    link_timeout: float = 0.05
    connect_timeout: float = 5.0
    realtime: bool = True
    priority: int = 50
    cpu: int | None = None
    spin: float | None = None
    estimator: str | None = None

    def __post_init__(self) -> None:
        import os

        lt = real("link_timeout (s)", self.link_timeout)
        if not (0 < lt < math.inf):
            raise InputError(f"--link-timeout must be a finite number > 0 ms, got {lt * 1000:g}")
        ct = real("connect_timeout (s)", self.connect_timeout)
        if not (0 < ct < math.inf):
            raise InputError(f"--connect-timeout must be a finite number > 0 s, got {ct:g}")
        flag("realtime", self.realtime)
        if self.spin is not None:
            sp = real("spin (s)", self.spin)
            if not sp >= 0:
                raise InputError(f"--spin must be a number >= 0 ms or 'all', got {sp * 1000:g}")
            object.__setattr__(self, "spin", sp)
        whole("priority (SCHED_FIFO)", self.priority, 1, 99)
        if self.cpu is not None:
            cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
            allowed = ", ".join(map(str, cpus)) or "none on this system"
            if isinstance(self.cpu, bool) or not isinstance(self.cpu, numbers.Integral) or self.cpu not in cpus:
                raise InputError(f"--cpu {self.cpu!r}: not a CPU this process may run on; allowed: {allowed}")
            object.__setattr__(self, "cpu", int(self.cpu))
        if self.estimator is not None and self.estimator not in ESTIMATORS:
            raise InputError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {self.estimator!r}")


@dataclass
class HilResult:
    """What a session gave.

    Attributes:
      run: the run as :class:`heli_mj.sim.runner.RunResult` (measured state, commanded volts; plant ``rig``).
      stop: why it ended; message: the one line saying so ('' when completed).
      timing: ``rate_hz``, ``clock`` (``host``, ``hardware`` or ``lockstep``: what paced the ticks),
        ``lockstep``, ``ticks`` (run), ``scheduled``, ``skipped`` (ticks not run: their deadline had passed),
        ``late`` (ticks run late), ``skipped_fraction`` and ``late_fraction`` (each of the scheduled ticks),
        ``stale_ticks``, ``period_ms`` and ``exec_ms`` (p50/p99/max/n), ``rates`` (what gave the controller its
        rates: ``rig`` or the estimator's name), ``realtime`` (which of SCHED_FIFO / mlockall / affinity / the
        timer slack were in effect), ``gc_collections`` (garbage collections during the session: 0 unless
        something asked for one) and ``live``.
      latency_ms: command-to-measurement latency (p50/p99/max, n), ms.
      link: the loop end's :class:`heli_mj.rig.link.LinkStats` as a dict.
      executed: ``(T,)`` bool, the ticks that ran (the others were skipped or after the stop).
      rates_source: ``rig`` or the estimator the loop ran.
      rig: the rig's URL.
      samples: every fresh measurement the rig sent (a streaming rig's own log,
        :class:`heli_mj.rig.link.SampleLog`), or None.
    """

    run: object
    stop: Stop
    message: str
    timing: dict
    latency_ms: dict
    link: dict
    executed: np.ndarray
    rates_source: str
    rig: str = ""
    samples: object = None

    @property
    def exit_code(self) -> int:
        return EXIT[self.stop]

    def summary(self) -> dict:
        """``heli-mj run --json``'s document plus ``rig``, ``timing``, ``latency_ms``, ``link`` and ``stop``."""
        out = self.run.summary()
        out["rig"] = self.rig
        out["rates"] = self.rates_source
        out["timing"] = self.timing
        out["latency_ms"] = self.latency_ms
        out["link"] = self.link
        out["stop"] = self.stop.value
        if self.message:
            out["stop_message"] = self.message
        return out


def _stats_ms(values) -> dict:
    a = np.asarray(values, dtype=float) * 1000.0
    if a.size == 0:
        return {"p50": None, "p99": None, "max": None, "n": 0}
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "n": int(a.size),
    }


def run_hil(
    setup,
    controller,
    rig,
    config: HilConfig = HilConfig(),
    duration: float | None = None,
    announce=None,
    live: str | None = None,
    clock=None,
) -> HilResult:
    """Run ``controller`` against ``rig`` (an unopened :class:`heli_mj.rig.link.Rig`) for ``setup``'s duration.

    Args:
      setup: the resolved scenario: control period, reference, limits (the envelope), voltage limits, sensors.
      controller: built for ``setup`` (``make_controller(name, scenario=setup)``); reset here.
      rig: the rig; opened, and always closed (0 V, amplifiers off) before this returns.
      config: the loop's settings.
      duration: s to run instead of the scenario's duration (ticks beyond its reference are not allowed).
      announce: called with one line once armed (default: stderr).
      live: stream the session to rerun while it runs (:class:`heli_mj.viz.live.LiveStream`): ``"serve"`` or
        ``"serve:PORT"`` (a gRPC server here) or a ``rerun+http://…`` URL to connect to.
      clock: the loop's clock, ``now()`` (s) and ``sleep_until(t)`` (default :class:`MonotonicClock`; tests
        give a simulated one).
    """
    from heli_mj.sim.resolved import ResolvedScenario

    if not isinstance(setup, ResolvedScenario):
        raise InputError(f"setup must be a resolved scenario (heli_mj.resolve(...)), got {type(setup).__name__}")
    if not isinstance(config, HilConfig):
        raise InputError(f"config must be a HilConfig, got {type(config).__name__}")
    if not all(callable(getattr(controller, a, None)) for a in ("compute_into", "reset")):
        raise InputError(f"controller must be a heli-mj controller (make_controller(...)), got {controller!r}")
    if duration is not None:
        duration = number("duration (--duration, s)", duration, above=True)
    if live is not None and not isinstance(live, str):
        raise InputError(f"live must be serve, serve:PORT or a rerun+http:// URL, got {live!r}")
    if announce is not None and not callable(announce):
        raise InputError(f"announce must be a function of one line, got {announce!r}")
    if clock is not None and not all(callable(getattr(clock, a, None)) for a in ("now", "sleep_until")):
        raise InputError(f"clock must have now() and sleep_until(t), got {clock!r}")
    # the user's controller is the user's, in the loop too: one line, their file and line (the rig closed first)
    user = usercode.boundary(type(controller))
    with usercode.boundary(type(controller)):
        session = _Session(setup, controller, config, duration)
    if not all(callable(getattr(rig, a, None)) for a in ("open", "read", "write", "arm", "disarm", "close")):
        raise InputError(f"rig must be a heli_mj.rig.link.Rig (open_rig(URL)), got {type(rig).__name__}")
    say = announce or _say
    stream = None if live is None else _open_live(live, session, say)
    rt_info, restore = realtime_setup(config.realtime, config.priority, config.cpu)
    session.clock = clock if clock is not None else MonotonicClock(SPIN if config.spin is None else config.spin)
    try:
        with SignalFlag() as signals, gc_paused() as pause, user:
            session.run(rig, signals, say, stream)
    finally:  # every way out of the session (its end, a stop, an exception, a signal) passes here
        live_rows = _shut_down(rig, restore, stream)
    return session.result(rig, rt_info, stream, live_rows, pause.collections)


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _shut_down(rig, restore, stream) -> int | None:
    """The end of every session: the rig closed first (:meth:`heli_mj.rig.link.Rig.close` sends 0 V with the
    amplifiers off, always), then, whatever that raised, the real-time settings undone and the live stream
    closed; returns the rows the stream sent (None: no stream)."""
    try:
        rig.close()
    finally:
        restore()
        live_rows = stream.close() if stream is not None else None
    return live_rows


def _open_live(live: str, session: _Session, say):
    """The :class:`heli_mj.viz.live.LiveStream` of ``--live`` (``serve``, ``serve:PORT`` or a rerun URL)."""
    from heli_mj.viz.live import LiveStream

    target, _, port = live.partition(":") if live.startswith("serve") else (live, "", "")
    if target == "serve" and port and not (port.isdigit() and 0 < int(port) < 65536):
        raise InputError(f"--live {live}: expected serve, serve:PORT (1..65535) or a rerun+http:// URL")
    if target != "serve" and not target.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        raise InputError(f"--live {live}: expected serve, serve:PORT or a rerun+http://HOST:PORT/proxy URL")
    stream = LiveStream(
        target, session.controller.name, session.t, session.q_d[: session.n_t], session.names,
        port=int(port) if port else None,
    )  # fmt: skip
    say(f"heli-mj hil: live on {stream.url} (rerun --connect {stream.url})")
    return stream


def _signal_stop(signals: SignalFlag) -> Stop:
    return Stop.SIGINT if signals.got == signal.SIGINT else Stop.SIGTERM


def _outside(q_m: np.ndarray, qd_m: np.ndarray, lim_p: float, lim_r: float) -> str:
    """Why the measured state ``(1, 2)`` is outside the envelope (|pitch| ≤ lim_p rad, |rates| ≤ lim_r rad/s),
    or '' when it is inside. Scalar arithmetic: a tick allocates nothing here."""
    p, y, rp, ry = float(q_m[0, 0]), float(q_m[0, 1]), float(qd_m[0, 0]), float(qd_m[0, 1])
    if not (math.isfinite(p) and math.isfinite(y) and math.isfinite(rp) and math.isfinite(ry)):
        return "non-finite measurement"
    if abs(p) > lim_p:
        return f"|pitch| = {_magnitude(abs(p))} rad > {lim_p:g} rad"
    rate = max(abs(rp), abs(ry))
    if rate > lim_r:
        return f"|rate| = {_magnitude(rate)} rad/s > {lim_r:g} rad/s"
    return ""


def _magnitude(x: float) -> str:
    """``x`` to the mrad a reading is read to, or, for a reading no rig can make (1e308), in three digits."""
    return f"{x:.3f}" if x < 1e6 else f"{x:.3g}"


class _Session:
    """One session of the loop: what it records, and its three phases.

    * :meth:`run` — connect (0 V disarmed polls until a first fresh measurement), arm, then tick until the end
      or a stop. It only ever returns or raises: closing the rig (0 V, disarmed) is :func:`run_hil`'s, on
      every way out.
    * :meth:`_measurement` and :meth:`_tick` — one tick: the wait for its deadline (or the rig's sample, or its
      answer) and its measurement; then the rig's watchdog, the sensors, the envelope, the controller and the
      command sent.
    * :meth:`result` — the :class:`HilResult` of what was recorded.

    A stop sets :attr:`stop` and :attr:`message` (:attr:`stop` stays ``COMPLETED`` otherwise).
    """

    def __init__(self, setup, controller, config: HilConfig, duration: float | None) -> None:
        sc = setup.scenario
        self.setup, self.controller, self.config = setup, controller, config
        self.clock = MonotonicClock()  # run_hil sets the session's
        self.period = period = setup.control_dt  # s
        n_t = setup.n_ticks
        if duration is not None:
            if duration > setup.duration + 1e-12:
                raise InputError(f"--duration {duration:g} s is longer than the scenario's {setup.duration:g} s")
            n_t = max(1, int(round(duration / period)))
        self.n_t = n_t
        self.t = t = setup.times()[:n_t]
        self.q_d, self.q_d_dot, self.q_d_ddot = setup.reference(setup.times())
        self.v_max = np.asarray(setup.v_max, dtype=float)
        self.vp_max, self.vy_max = float(self.v_max[0]), float(self.v_max[1])
        self.lim_p, self.lim_r = sc.limits.pitch, sc.limits.rate
        controller.reset(1)
        self.names = list(controller.signal_names)
        self.state = np.full((n_t, 1, 4), np.nan)
        self.volts = np.full((n_t, 1, 2), np.nan)
        self.ctrl_sig = np.full((len(self.names), n_t, 1, 2), np.nan)
        self.q, self.qd, self.v = np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2))
        q_d, q_d_dot, q_d_ddot = self.q_d, self.q_d_dot, self.q_d_ddot
        controller.compute_into(float(t[0]), self.q, self.qd, q_d[:1], q_d_dot[:1], q_d_ddot[:1], self.v)  # compile
        controller.reset(1)  # before arming
        self.executed = np.zeros(n_t, dtype=bool)
        self.wakes = np.full(n_t, np.nan)  # the loop's clock when each tick started, s
        self.execs = np.full(n_t, np.nan)  # s each tick took
        self.stop, self.message = Stop.COMPLETED, ""
        self.fail_time, self.fail_reason = math.nan, ""
        self.skipped = self.late = self.stale_ticks = 0
        self.lockstep = self.paced = False
        self.k = -1  # the tick running (-1: none yet)
        self.estimator = config.estimator if config.estimator is not None else sc.sensors.estimator
        sc.sensors.with_estimator(self.estimator).check_period(period)  # lowpass2 without omega: fails before a rig
        self.rates_source = "rig"
        self.sensors = None
        self.sensing = sc.sensors.active
        self.sig = {name: self.ctrl_sig[j] for j, name in enumerate(self.names)}
        if self.sensing:
            self._sensor_signals()

    def _sensor_signals(self) -> None:
        self.sig["q_measured"] = np.full((self.n_t, 1, 2), np.nan)
        self.sig["q_dot_estimated"] = np.full((self.n_t, 1, 2), np.nan)

    def _end(self, stop: Stop, message: str) -> None:
        """The loop stops here, for this reason (the rig is closed by the way out of :func:`run_hil`)."""
        self.stop, self.message = stop, message

    # ------------------------------------------------------------ connect and arm
    def run(self, rig, signals: SignalFlag, say, stream) -> None:
        """Open the rig, connect, arm and tick until the end or a stop; the caller closes the rig. A rig whose
        link is gone for good (:class:`heli_mj.rig.link.RigLinkLost`) is the stop ``link_lost``, its one line."""
        rig.configure(self.period, self.v_max)  # a board with its own voltage limits refuses ours beyond them
        rig.open()
        try:
            m = self._connect(rig, signals)
            if m is None:
                return  # nothing armed
            self._arm(rig, m)
            self._loop(rig, m, signals, say, stream)
        except RigLinkLost as exc:
            when = f"at t = {self.t[self.k]:.3f} s" if self.k >= 0 else "before the first tick"
            self._end(Stop.LINK_LOST, f"{exc} {when}")

    def _connect(self, rig, signals: SignalFlag):
        """The first fresh measurement, asked for with 0 V disarmed commands (in lockstep: the answer to one
        last such poll); None, with the stop recorded, when none came or a signal did first."""
        timeout = self.config.connect_timeout
        deadline = self.clock.now() + timeout
        m = None
        while m is None and signals.got is None:
            rig.disarm()  # 0 V, amplifiers off; also acknowledges a tripped watchdog
            m = rig.read(timeout=0.02)
            if m is None and self.clock.now() > deadline:
                self._end(Stop.LINK_LOST, f"no measurement from {rig.url} within {timeout:g} s; nothing armed")
                break
        if m is None and signals.got is not None:
            self._end(_signal_stop(signals), f"{signals.name} before arming; nothing armed")
        if m is not None and m.flags & M_LOCKSTEP:  # start from the answer to one last poll
            m = self._answer(rig, rig.disarm(), timeout)
            if m is None:
                self._end(Stop.LINK_LOST, f"no answer from {rig.url} in lockstep within {timeout:g} s; nothing armed")
        return m

    def _arm(self, rig, m) -> None:
        """Lockstep, hardware-timed or host-timed, and the rate estimator, from the first measurement and the
        rig; then arm the rig."""
        from heli_mj.sim.sensors import Sensors

        sc = self.setup.scenario
        self.lockstep = bool(m.flags & M_LOCKSTEP)
        self.paced = bool(getattr(rig, "paced", False)) and not self.lockstep
        if self.estimator == "none" and not m.flags & M_RATES:
            self.estimator = "derivative"
        if self.estimator != "none":
            self.rates_source = self.estimator
        if self.sensing or self.estimator != "none":  # the estimator alone: the rig's encoders and noise are real
            cfg = dataclasses.replace(sc.sensors.with_estimator(self.estimator), encoder_counts=0, noise=(0.0, 0.0))
            self.sensors = Sensors(cfg, 1, self.period)
            if not self.sensing:
                self._sensor_signals()
                self.sensing = True
        rig.arm()

    # ------------------------------------------------------------ the ticks
    def _loop(self, rig, m, signals: SignalFlag, say, stream) -> None:
        """Ticks 0 … n_t − 1, each at its absolute deadline (hardware-timed: on the board's sample; in lockstep:
        on the rig's answer), missed ones skipped and counted, never run in a burst; until the last or a stop."""
        self.m, self.fresh, self.last_fresh = m, True, m.received
        self.armed_seq: int | None = None  # the first armed command's sequence number
        self.q_m = self.qd_m = None
        self.seq = 0  # the last command's sequence number
        self.epoch: float | None = None  # hardware-timed: the loop's clock minus the board's when a sample comes
        self.n0 = 0  # hardware-timed: the board's sample number of tick 0
        self.t0 = self.clock.now()
        k = 0
        while k < self.n_t:
            self.k = k
            if signals.got is not None:
                self._end(_signal_stop(signals), f"{signals.name} at t = {self.t[k]:.3f} s; 0 V sent")
                break
            got = self._measurement(rig, k)
            if got is None:
                break
            k, wake = got
            if k >= self.n_t:  # hardware-timed: the samples left were skipped
                break
            self.k = k
            if not self._tick(rig, k, wake, say, stream):
                break
            k = self._next_tick(k)
            if stream is not None:
                stream.publish(k)
        if self.lockstep and self.stop is Stop.COMPLETED:  # the answer to the last command: the rig's last sample
            self._answer(rig, self.seq, max(self.config.link_timeout, 1.0))

    def _measurement(self, rig, k: int) -> tuple[int, float] | None:
        """Wait for tick ``k`` and take its measurement (:attr:`m`, :attr:`fresh`); returns the tick that runs
        (hardware-timed: the board's sample says which) and the loop's clock when it woke, s; None when the
        link is lost (the stop recorded)."""
        clock = self.clock
        if self.lockstep:
            wake = clock.now()
            if k > 0:
                m = self._answer(rig, self.seq, max(self.config.link_timeout, 1.0))
                if m is None:
                    self._end(
                        Stop.LINK_LOST, f"no measurement from {rig.url} for 1 s in lockstep at t = {self.t[k]:.3f} s"
                    )
                    return None
                self.m = m
            return k, wake
        if self.paced:
            return self._sample(rig, k)
        due = self.t0 + k * self.period
        clock.sleep_until(due)
        wake = clock.now()
        if wake - due > LATE * self.period:
            self.late += 1
        m = rig.read(0.0)
        if m is not None:
            self.m, self.fresh, self.last_fresh = m, True, m.received
            return k, wake
        return (k, wake) if self._stale(rig, k, wake) else None

    def _stale(self, rig, k: int, wake: float) -> bool:
        """Tick ``k`` found no fresh measurement: it holds the last one, unless none came for the link timeout
        (then False, the stop recorded)."""
        self.fresh = False
        self.stale_ticks += 1
        if wake - self.last_fresh > self.config.link_timeout:
            self._end(
                Stop.LINK_LOST,
                f"no fresh measurement from {rig.url} for "
                f"{(wake - self.last_fresh) * 1000:.0f} ms at t = {self.t[k]:.3f} s; 0 V sent",
            )
            return False
        return True

    def _sample(self, rig, k: int) -> tuple[int, float] | None:
        """Hardware-timed: the board's next sample, and its tick. A sample that was already waiting when read and
        is a whole period old is skipped (the next one is waiting too); one the read waited for is never skipped,
        however late the board's driver delivered it. The tick is late when its sample came more than LATE of
        a period before the read returned. The board's clock says when each sample was taken (``t_us``); when it
        comes on the loop's clock is estimated as the earliest arrival seen, let rise by :data:`DRIFT`."""
        period, clock = self.period, self.clock
        while True:
            called = clock.now()
            m = rig.read(self.config.link_timeout)  # waits for the board's next sample
            wake = clock.now()
            if m is None:
                return (k, wake) if self._stale(rig, k, wake) else None
            taken = m.t_us * 1e-6  # s, on the board's clock
            if self.epoch is None:
                self.epoch, self.n0 = wake - taken, round(taken / period)
            else:
                self.epoch = min(self.epoch + DRIFT * period, wake - taken)
            tick = round(taken / period) - self.n0
            age = wake - taken - self.epoch  # s since the sample came
            waited = wake - called > LATE * period  # the sample came during the read
            if m.flags & M_TRIPPED:  # the board has stopped sampling for us: this tick says so and stops
                tick, age = max(tick, k), 0.0
            if tick < k:  # no new sample (none should come): a stale tick
                return (k, wake) if self._stale(rig, k, wake) else None
            if waited or age < period:
                break
            if tick >= self.n_t - 1:  # the last tick's sample is stale too: the session's ticks are over
                self.skipped += self.n_t - k
                return self.n_t, wake
        self.m, self.fresh, self.last_fresh = m, True, wake
        self.skipped += tick - k
        if age > LATE * period:
            self.late += 1
        return tick, wake

    def _tick(self, rig, k: int, wake: float, say, stream) -> bool:
        """Tick ``k`` on its measurement: the rig's watchdog, the sensors, the envelope, the controller, the
        command sent and recorded. False when the loop stops here (the stop recorded)."""
        m, t_k = self.m, self.t[k]
        if self.armed_seq is not None and m.flags & M_TRIPPED and newer(m.cmd_seq, self.armed_seq - 1):
            self._end(Stop.RIG_WATCHDOG, f"the rig's watchdog tripped (0 V held) at t = {t_k:.3f} s")
            return False
        q_m, qd_m = self._sense(k, m)
        why = _outside(q_m, qd_m, self.lim_p, self.lim_r)
        if why:
            self.fail_time, self.fail_reason = float(t_k), why
            self._end(Stop.ENVELOPE, f"left the envelope: {why} at t = {t_k:.3f} s; 0 V sent")
            self.executed[k] = True
            return False
        ctrl, v = self.controller, self.v
        ctrl.compute_into(float(t_k), q_m, qd_m, self.q_d[k : k + 1], self.q_d_dot[k : k + 1],
                          self.q_d_ddot[k : k + 1], v)  # fmt: skip
        vp, vy = float(v[0, 0]), float(v[0, 1])
        if not (math.isfinite(vp) and math.isfinite(vy)):
            self._end(Stop.CONTROLLER, f"the controller's output is not finite at t = {t_k:.3f} s; 0 V sent")
            return False
        vp = min(max(vp, -self.vp_max), self.vp_max)  # the clamp, as np.clip, without its temporaries
        vy = min(max(vy, -self.vy_max), self.vy_max)
        self.seq = rig.write((vp, vy))
        if self.armed_seq is None:  # the first armed command is out
            self.armed_seq = self.seq
            say(f"heli-mj hil: armed on {rig.url} ({'lockstep' if self.lockstep else f'{1 / self.period:g} Hz'})")
        v[0, 0], v[0, 1] = vp, vy
        self.volts[k] = v
        self.ctrl_sig[:, k] = ctrl._sig
        if stream is not None:
            stream.write(k, self.state[k, 0], v[0], {n: ctrl._sig[j, 0] for j, n in enumerate(self.names)})
        self.executed[k] = True
        self.wakes[k] = wake
        self.execs[k] = self.clock.now() - wake
        return True

    def _sense(self, k: int, m) -> tuple[np.ndarray, np.ndarray]:
        """The controller's view of measurement ``m`` (``(1, 2)`` angles, rad, and rates, rad/s), through the
        rate estimator when there is one; records tick ``k``'s state and sensor signals."""
        q, qd = self.q, self.qd
        q[0] = m.q
        qd[0] = m.q_dot
        if self.sensors is not None:
            if self.fresh or self.lockstep or self.q_m is None:  # a stale tick holds the last estimate
                self.q_m, self.qd_m = self.sensors.measure(q, qd)
            self.sig["q_measured"][k] = self.q_m
            self.sig["q_dot_estimated"][k] = self.qd_m
        else:
            self.q_m, self.qd_m = q, qd
        state = self.state[k, 0]
        state[0], state[2] = m.q
        state[1], state[3] = m.q_dot if self.sensors is None or m.flags & M_RATES else self.qd_m[0]
        return self.q_m, self.qd_m

    def _next_tick(self, k: int) -> int:
        """The tick after ``k``: host-timed, the next one whose deadline has not passed (the missed ones
        counted as skipped); hardware-timed and in lockstep, ``k + 1`` (the board's samples say the rest)."""
        k += 1
        if not (self.lockstep or self.paced):
            now = self.clock.now()
            if now >= self.t0 + k * self.period:  # the next deadline has passed: skip, never burst
                missed = min(math.floor((now - self.t0) / self.period) + 1, self.n_t) - k
                self.skipped += missed
                k += missed
        return k

    def _answer(self, rig, seq: int, timeout: float):
        """The first measurement answering command ``seq`` (lockstep), or None after ``timeout`` s."""
        deadline = self.clock.now() + timeout
        while True:
            left = deadline - self.clock.now()
            if left <= 0:
                return None
            m = rig.read(timeout=left)
            if m is not None and m.cmd_seq == seq:
                return m

    # ------------------------------------------------------------ the result
    def result(self, rig, rt_info: dict, stream, live_rows: int | None, collections: int = 0) -> HilResult:
        """What the session gave, as :class:`HilResult`."""
        from heli_mj.io import save_run  # noqa: F401  (imported here so a broken install fails before a session)

        samples = getattr(rig, "samples", None)
        lat = samples.latencies() if samples is not None else []
        return HilResult(
            self._run_result(),
            self.stop,
            self.message,
            self._timing(rt_info, stream, live_rows, collections),
            _stats_ms(lat),
            rig.stats.as_dict(),
            self.executed,
            self.rates_source,
            rig.url,
            samples,
        )

    def _run_result(self):
        """The session as :class:`heli_mj.sim.runner.RunResult` (plant ``rig``), with its metrics."""
        from heli_mj.sim import metrics as metrics_mod
        from heli_mj.sim.runner import RunResult, Status

        setup, n_t, state, volts, sig = self.setup, self.n_t, self.state, self.volts, self.sig
        q_d = self.q_d
        valid = self.executed[:, None] & np.isfinite(state[:, :, 0])
        err = state[:, :, 0::2] - q_d[:n_t, None, :]
        result = RunResult(
            setup=setup,
            controller=self.controller.name,
            plant="rig",
            t=self.t,
            state=state,
            reference=q_d[:n_t],
            reference_rate=self.q_d_dot[:n_t],
            volts=volts,
            signals=sig,
            disturbance=np.full((n_t, 2), np.nan),  # the rig's disturbance is not measured
            status=[Status.DIVERGED if self.stop is Stop.ENVELOPE else Status.OK],
            fail_time=np.array([self.fail_time]),
            fail_reason=[self.fail_reason],
            env_steps=int(self.executed.sum()) * setup.substeps,
            controller_options=dict(getattr(self.controller, "options_record", dict)()),
        )
        if valid.any():
            ok_v = valid & np.isfinite(volts[:, :, 0])
            result.metrics = metrics_mod.compute(
                self.t,
                np.where(valid[:, :, None], err, 0.0),
                np.where(ok_v[:, :, None], volts, 0.0),
                setup.v_max,
                surface=np.where(valid[:, :, None], sig["s"], 0.0) if "s" in sig else None,
                valid=valid,
            )
        return result

    def _timing(self, rt_info: dict, stream, live_rows: int | None, collections: int) -> dict:
        """:attr:`HilResult.timing`: what paced the ticks, their periods and execution times, the skipped, late
        and stale ticks."""
        ran = np.flatnonzero(np.isfinite(self.wakes))
        periods = np.diff(self.wakes[ran]) / np.diff(ran) if ran.size > 1 and not self.lockstep else np.array([])
        scheduled = int(ran[-1] + 1) if ran.size else 0
        timed = scheduled and not self.lockstep
        return {
            "rate_hz": 1.0 / self.period,
            "clock": "lockstep" if self.lockstep else "hardware" if self.paced else "host",
            "lockstep": self.lockstep,
            "ticks": int(self.executed.sum()),
            "scheduled": scheduled,
            "skipped": int(self.skipped),
            "late": int(self.late),
            "skipped_fraction": self.skipped / scheduled if timed else 0.0,
            "late_fraction": self.late / scheduled if timed else 0.0,
            "stale_ticks": int(self.stale_ticks),
            "period_ms": _stats_ms(periods),
            "exec_ms": _stats_ms(self.execs[ran]),
            "rates": self.rates_source,
            "spin_ms": None if self.lockstep or self.paced else _spin_ms(self.clock),
            "realtime": rt_info,
            "gc_collections": int(collections),
            "live": None if stream is None else {"url": stream.url, "rows_sent": live_rows},
        }


def _spin_ms(clock) -> float | str | None:
    """The host clock's spin at the end of each wait, ms (``all``: the whole wait); None for another clock."""
    spin = getattr(clock, "spin", None)
    if isinstance(spin, bool) or not isinstance(spin, numbers.Real):
        return None
    return "all" if math.isinf(spin) else float(spin) * 1000.0


def rig_log(res: HilResult):
    """The session as a rig log (:class:`heli_mj.sysid.logs.RigLog`), and where its rows came from.

    A rig that streams its samples on its own clock (the frames' ``t_us``) gives
    the log at its own rate: sample k's angles with the volts its next sample
    says were applied in between, over the longest stretch without a lost or
    repeated sample (a sample period within 0.5 % of the median) or a non-finite reading. Otherwise the
    loop's ticks: the measurement each tick used and the volts it sent, over the
    longest stretch without a skipped tick. Returns ``(log or None, info)``.
    """
    from heli_mj.sysid.logs import RigLog

    def longest(ok: np.ndarray) -> tuple[int, int]:
        """``[i, j)`` of the longest run of True in ``ok``."""
        best, at, start = 0, 0, None
        for i, v in enumerate(np.append(ok, False)):
            if v and start is None:
                start = i
            elif not v and start is not None:
                if i - start > best:
                    best, at = i - start, start
                start = None
        return at, at + best

    s = res.samples
    if s is not None and len(s) >= 3:
        t_us, seq = s.t_us, s.seq
        dt = np.diff(t_us)
        finite = np.isfinite(s.q).all(1) & np.isfinite(s.q_dot).all(1) & np.isfinite(s.volts).all(1)
        step = ((np.diff(seq) & 0xFFFFFFFF) == 1) & (dt > 0) & finite[:-1] & finite[1:]  # a NaN reading is no row
        if step.any():
            med = float(np.median(dt[step]))
            i, j = longest(step & (np.abs(dt - med) <= 0.005 * med))  # pairs (i, i+1) … (j-1, j)
            if j - i >= 2:
                rates = bool((s.flags[i:j] & M_RATES).all())
                log = RigLog(
                    source="rig samples",
                    kind="csv",
                    t=(t_us[i:j] - t_us[i]) / 1e6,
                    volts=s.volts[i + 1 : j + 1].copy(),
                    angles=s.q[i:j].copy(),
                    rates=s.q_dot[i:j].copy() if rates else None,
                )
                return log, {"source": "rig samples", "rows": j - i, "of": len(s) - 1}
    run = res.run
    ran = res.executed & np.isfinite(run.volts[:, 0, 0])
    i, j = longest(ran)
    if j - i < 2:
        return None, {"source": None, "rows": 0, "of": int(ran.sum())}
    log = RigLog(
        source="loop ticks",
        kind="csv",
        t=run.t[i:j] - run.t[i],
        volts=run.volts[i:j, 0],
        angles=run.state[i:j, 0][:, 0::2],
        rates=run.state[i:j, 0][:, 1::2],
    )
    return log, {"source": "loop ticks", "rows": j - i, "of": int(ran.sum())}


def write_outputs(res: HilResult, out) -> dict:
    """``out``/log.csv (the rig-log format, :func:`rig_log`), timing.json, metrics.json, and the run folder's
    timeseries and scenario (``heli-mj report`` reads it); returns what the log holds.

    The folder is a result folder (:func:`heli_mj.io.result_folder`), as ``heli-mj run --out``'s: written beside
    ``out`` and swapped in whole, so an earlier session's files never stay beside this one's (a session that never
    armed has no log.csv) and ``kill -9`` leaves the earlier session whole. A folder holding files heli-mj did not
    write is refused (``heli-mj hil`` checks it before the session)."""
    from heli_mj.io import atomic_write_json, check_result_folder, check_target, result_folder, save_run
    from heli_mj.sysid.logs import write_log

    if not isinstance(res, HilResult):
        raise InputError(f"write_outputs takes the HilResult of run_hil, got {type(res).__name__}")
    check_target(out, "--out", folder=True)
    check_result_folder(out, "--out", is_session_file)
    log, info = rig_log(res)
    with result_folder(out) as folder:
        save_run(res.run, folder)
        if log is not None:
            write_log(folder / "log.csv", log)
        atomic_write_json(
            folder / "timing.json", {**res.timing, "latency_ms": res.latency_ms, "link": res.link, "log": info}
        )
        atomic_write_json(folder / "metrics.json", res.summary())
    return info


SESSION_FILES = ("log.csv", "timing.json")
"""What a session's folder holds beyond a run's files (:func:`write_outputs`)."""


def is_session_file(path) -> bool:
    """Whether ``path`` in a session's folder is one heli-mj writes there: a run's files, :data:`SESSION_FILES`,
    and what ``heli-mj report`` and ``--rrd`` may have added (report.md, figures, recordings)."""
    from heli_mj.io import RUN_FILES

    own = (*RUN_FILES, *SESSION_FILES, "report.md")
    return path.is_file() and (path.name in own or path.suffix in (".png", ".rrd"))
