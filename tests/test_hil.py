"""The rig link, the emulator and the real-time loop.

Frames here are built from the byte table of docs/hil.md with ``struct`` and
``binascii``, not with heli_mj.rig.link's encoders. Nothing here sleeps for a
result: tests wait for an event (a frame seen, a state reported, a process's line
on stderr), each wait bounded by a thread join or subprocess timeout; the loop's
stops run either against the emulator in ``--lockstep`` or against a scripted rig
on a simulated clock, so their counts are exact; nothing asserts on wall-clock time.
"""

from __future__ import annotations

import binascii
import dataclasses
import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import heli_mj
from heli_mj import controllers
from heli_mj.rig import link as rigio
from heli_mj.rig.emulate import EmulatorConfig, emulate
from heli_mj.rig.hil import EXIT, HilConfig, Stop, rig_log, run_hil
from heli_mj.sim import runner
from heli_mj.sim.scenario import Limits, Scenario, load, resolve
from heli_mj.sim.sensors import SensorConfig

TIMEOUT = 60  # s: the bound of every thread and subprocess here


# ------------------------------------------------------------- frames from the document
def doc_crc(body: bytes) -> int:
    """CRC-16/CCITT-FALSE as docs/hil.md specifies it, bit by bit."""
    crc = 0xFFFF
    for byte in body:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def doc_frame(kind: int, payload: bytes) -> bytes:
    body = bytes([1, kind]) + len(payload).to_bytes(2, "little") + payload
    return b"\xa5\x5a" + body + doc_crc(body).to_bytes(2, "little")


def doc_command(seq: int, flags: int, vp: float, vy: float, t_us: int = 0) -> bytes:
    # offset 0 seq u32 | 4 t_us u64 | 12 flags u16 | 14 reserved u16 | 16 Vp f64 | 24 Vy f64
    return doc_frame(0x02, struct.pack("<IQHHdd", seq, t_us, flags, 0, vp, vy))


def doc_measurement(seq: int, cmd_seq: int, flags: int, q=(0.0, 0.0), qd=(0.0, 0.0)) -> bytes:
    # 0 seq u32 | 4 t_us u64 | 12 cmd_seq u32 | 16 flags u16 | 18 reserved u16 | 20 counts i32 ×2 |
    # 28 θ f64 | 36 φ f64 | 44 θ̇ f64 | 52 φ̇ f64 | 60 Vp f64 | 68 Vy f64
    payload = struct.pack("<IQIHHii6d", seq, 123, cmd_seq, flags, 0, 0, 0, *q, *qd, 0.0, 0.0)
    return doc_frame(0x01, payload)


def parse_doc_measurement(frame: bytes) -> dict:
    assert frame[:2] == b"\xa5\x5a" and frame[2] == 1 and frame[3] == 0x01
    length = int.from_bytes(frame[4:6], "little")
    assert length == 76 and len(frame) == 6 + length + 2
    assert int.from_bytes(frame[-2:], "little") == doc_crc(frame[2:-2])
    seq, t_us, cmd_seq, flags, _, c0, c1, th, ph, thd, phd, vp, vy = struct.unpack("<IQIHHii6d", frame[6:-2])
    return {"seq": seq, "cmd_seq": cmd_seq, "flags": flags, "q": (th, ph), "qd": (thd, phd), "volts": (vp, vy)}


def test_crc_is_ccitt_false_and_the_frames_match_the_document():
    assert rigio.crc16(b"123456789") == 0x29B1 == doc_crc(b"123456789")  # the catalogued check value
    assert binascii.crc_hqx(b"", 0xFFFF) == 0xFFFF
    c = rigio.Command(7, 99, rigio.C_ARM, (1.5, -2.25))
    assert rigio.encode_command(c) == doc_command(7, 1, 1.5, -2.25, 99)
    (m,) = rigio.Decoder().feed(doc_measurement(5, 4, rigio.M_RATES, (0.1, -0.2), (1.0, 2.0)))
    assert (m.seq, m.cmd_seq, m.q, m.q_dot) == (5, 4, (0.1, -0.2), (1.0, 2.0))


def test_decoder_drops_corrupted_frames_and_resynchronises():
    good = doc_measurement(1, 0, 0)
    bad = bytearray(doc_measurement(2, 0, 0))
    bad[30] ^= 0x01  # one bit of θ flipped: the CRC no longer matches
    wrong_len = doc_frame(0x01, b"\x00" * 10)  # a measurement must be 76 bytes
    stats = rigio.LinkStats()
    dec = rigio.Decoder(stats)
    stream = b"\x00\x13garbage" + good + bytes(bad) + wrong_len + doc_measurement(3, 0, 0)
    frames = []
    for i in range(0, len(stream), 7):  # a serial line delivers arbitrary chunks
        frames += dec.feed(stream[i : i + 7])
    assert [f.seq for f in frames] == [1, 3]
    assert stats.bad_frames == 3  # the garbage before the first frame, the bad CRC, the wrong length: one each


def test_sequence_numbers_wrap_and_one_starts_a_session():
    assert rigio.newer(2, 0xFFFFFFFF) and rigio.newer(3, None) and not rigio.newer(5, 5) and not rigio.newer(4, 5)
    assert rigio.newer(1, 123456) and not rigio.newer(1, 1)
    assert [rigio.next_seq(s) for s in (0, 1, 7, 0xFFFFFFFF)] == [1, 2, 8, 2]


def test_one_frame_filter_keeps_what_the_document_says_for_both_ends():
    """docs/hil.md §1.4, the one rule both receivers use: the other direction is a bad frame, the last accepted
    number again a duplicate, an older one stale, a command with non-finite volts dropped without becoming
    the last, and sequence number 1 starts a session."""
    stats = rigio.LinkStats()
    rig_end = rigio.FrameFilter(rigio.Command, stats)
    dec = rigio.Decoder()
    frames = dec.feed(
        doc_command(4, 1, 1.0, 2.0)
        + doc_command(4, 1, 9.0, 9.0)  # duplicate
        + doc_command(3, 1, 9.0, 9.0)  # stale
        + doc_measurement(5, 4, 0)  # the other direction
        + doc_command(5, 1, float("nan"), 0.0)  # not a valid command
        + doc_command(5, 1, 1.0, float("inf"))
        + doc_command(5, 1, 3.0, 4.0)  # 5 again: the non-finite ones did not become the last
        + doc_command(1, 0, 0.0, 0.0)  # a new session
    )
    kept = [f for f in frames if rig_end.accept(f)]
    assert [(f.seq, f.volts) for f in kept] == [(4, (1.0, 2.0)), (5, (3.0, 4.0)), (1, (0.0, 0.0))]
    assert (stats.frames_in, stats.duplicates, stats.stale, stats.bad_frames, rig_end.rejected) == (3, 1, 1, 1, 2)
    assert rig_end.last == 1
    loop_end = rigio.FrameFilter(rigio.Measurement, rigio.LinkStats())
    lost = iter([True, False, False])  # the first frame of the filter's direction is lost on the way
    kept = [f for f in dec.feed(doc_measurement(7, 0, 0) + doc_command(8, 0, 0, 0) + doc_measurement(7, 0, 0)
                                + doc_measurement(8, 0, 0)) if loop_end.accept(f, lambda: next(lost))]  # fmt: skip
    assert [f.seq for f in kept] == [7, 8] and loop_end.stats.bad_frames == 1 and loop_end.stats.duplicates == 0


def test_the_emulator_drops_a_non_finite_command_and_takes_its_number_again(short):
    master, slave = os.openpty()
    path = os.ttyname(slave)
    setup = resolve(short)
    try:
        with EmulatorThread(setup, lockstep=True, watchdog=0.0, listen=f"serial://{path}") as emu:
            os.write(master, doc_command(1, 0, 0.0, 0.0))  # a poll: answered
            os.write(master, doc_command(2, 1, float("nan"), 1.0))  # not valid: no answer, not advanced
            os.write(master, doc_command(2, 1, 5.0, 1.0))  # the same number, valid: accepted
            frames, buf = [], b""
            reads = 0
            while len(frames) < 2 and reads < 200:
                import select

                if select.select([master], [], [], 0.1)[0]:
                    buf += os.read(master, 4096)
                while len(buf) >= 84:
                    frames.append(parse_doc_measurement(buf[:84]))
                    buf = buf[84:]
                reads += 1
            report = emu.stop()
    finally:
        os.close(slave)
        os.close(master)
    assert [f["cmd_seq"] for f in frames] == [1, 2] and frames[1]["volts"] == (5.0, 1.0)
    assert (report["rejected"], report["stale"], report["duplicates"], report["periods"]) == (1, 0, 0, 1)


def test_a_signal_flag_names_the_signal_it_got():
    from heli_mj.signals import SignalFlag

    before = signal.getsignal(signal.SIGTERM)
    with SignalFlag() as flag:
        assert flag.got is None and flag.name is None
        signal.raise_signal(signal.SIGTERM)  # its handler has run when raise_signal returns
        assert flag.got == signal.SIGTERM and flag.name == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is before  # restored on the way out


def test_a_second_session_on_the_same_rig_is_heard(short):
    setup = _realtime(short, duration=0.3)
    sent = 0
    with EmulatorThread(setup) as emu:
        for spin, said in ((None, 0.1), (math.inf, "all")):  # the second spins the whole wait (hil --spin all)
            config = dataclasses.replace(NO_RT, spin=spin)
            res = run_hil(setup, heli_mj.make_controller("fsmc", scenario=setup), rigio.open_rig(emu.url), config)
            assert res.stop is Stop.COMPLETED and res.timing["spin_ms"] == said
            sent += res.link["frames_out"]
        report = emu.stop()
    # every command of both sessions was accepted: the second's numbers start again at 1 (a new session)
    assert (report["stale"], report["duplicates"], report["packets_in"]) == (0, 0, sent)


def _fake_rig():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(TIMEOUT)
    return sock, f"udp://127.0.0.1:{sock.getsockname()[1]}"


def test_loop_end_keeps_only_fresh_measurements():
    sock, url = _fake_rig()
    rig = rigio.open_rig(url)
    rig.open()
    try:
        rig.disarm()
        _, peer = sock.recvfrom(4096)  # where the loop listens
        bad = bytearray(doc_measurement(9, 1, 0))
        bad[-1] ^= 0xFF
        for frame in (
            doc_measurement(5, 1, 0, (0.5, 0.0)),
            doc_measurement(5, 1, 0),
            doc_measurement(4, 1, 0),
            bytes(bad),
        ):
            sock.sendto(frame, peer)
        m = rig.read(timeout=5.0)
        while rig.stats.frames_in + rig.stats.duplicates + rig.stats.stale + rig.stats.bad_frames < 4:
            assert rig.read(timeout=1.0) is None
        assert m.seq == 5 and m.q == (0.5, 0.0)
        assert (rig.stats.duplicates, rig.stats.stale, rig.stats.bad_frames) == (1, 1, 1)
    finally:
        rig.close()
        sock.close()


# ------------------------------------------------------------- emulator threads
@pytest.fixture(scope="module")
def short() -> Scenario:
    return load("thesis_sine").replace(name="short", duration=0.3)


class EmulatorThread:
    """``emulate`` on a UDP port (or a given transport) in a thread, stopped and joined at the end."""

    def __init__(self, setup, transport=None, **kw) -> None:
        self.done = threading.Event()
        self.ready = threading.Event()
        self.report: dict | None = None
        self.error: BaseException | None = None
        listen = kw.pop("listen", "udp://127.0.0.1:0")
        self.config = EmulatorConfig(listen=listen, **kw)
        self.transport = transport
        self.url = ""

        def body():
            try:
                self.report = emulate(
                    setup, self.config, transport=self.transport, announce=self._announce, should_stop=self.done.is_set
                )
            except BaseException as exc:  # noqa: BLE001 - surfaced by stop()
                self.error = exc
                self.ready.set()

        self.thread = threading.Thread(target=body, daemon=True)

    def _announce(self, url: str) -> None:
        self.url = url
        self.ready.set()

    def __enter__(self) -> "EmulatorThread":
        self.thread.start()
        assert self.ready.wait(TIMEOUT)
        if self.error:
            raise self.error
        return self

    def stop(self) -> dict:
        self.done.set()
        self.thread.join(TIMEOUT)
        assert not self.thread.is_alive()
        if self.error:
            raise self.error
        return self.report

    def __exit__(self, *exc) -> None:
        if self.thread.is_alive():
            self.stop()


NO_RT = HilConfig(realtime=False, link_timeout=1.0, connect_timeout=20.0)  # a loaded machine can stall a thread 50 ms


@pytest.mark.parametrize("name", controllers.NAMES)
def test_lockstep_is_heli_mj_run_bit_for_bit(short, name):
    setup = resolve(short)
    ref = runner.run(setup, heli_mj.make_controller(name, scenario=setup))
    with EmulatorThread(setup, lockstep=True, watchdog=1.0) as emu:
        res = run_hil(setup, heli_mj.make_controller(name, scenario=setup), rigio.open_rig(emu.url), NO_RT)
        report = emu.stop()
    assert res.stop is Stop.COMPLETED and res.timing["lockstep"]
    np.testing.assert_array_equal(res.run.state, ref.state)
    np.testing.assert_array_equal(res.run.volts, ref.volts)
    for key in ref.signals:
        np.testing.assert_array_equal(res.run.signals[key], ref.signals[key])
    assert json.dumps(res.run.summary()["envs"]) == json.dumps(ref.summary()["envs"])
    assert report["watchdog_trips"] == 0 and report["bad_frames"] == 0 and not report["armed_at_exit"]
    assert report["volts_at_exit"] == [0.0, 0.0]  # the loop disarmed on its way out
    log, info = rig_log(res)  # in lockstep the rig's samples are the run's ticks
    assert info["rows"] == setup.n_ticks
    np.testing.assert_array_equal(log.volts, ref.volts[:, 0])
    np.testing.assert_array_equal(log.angles, ref.state[:, 0, 0::2])
    np.testing.assert_allclose(log.t, ref.t, rtol=0, atol=1e-12)


def test_lockstep_with_encoders_and_an_estimator_is_heli_mj_run(short):
    sc = short.replace(sensors=SensorConfig(encoder_counts=2048, noise=(1e-3, 2e-3), estimator="derivative", seed=3))
    setup = resolve(sc)
    ref = runner.run(setup, heli_mj.make_controller("sta", scenario=setup))
    with EmulatorThread(setup, lockstep=True, watchdog=1.0) as emu:
        res = run_hil(setup, heli_mj.make_controller("sta", scenario=setup), rigio.open_rig(emu.url), NO_RT)
    np.testing.assert_array_equal(res.run.volts, ref.volts)
    np.testing.assert_array_equal(res.run.signals["q_measured"], ref.signals["q_measured"])
    np.testing.assert_array_equal(res.run.signals["q_dot_estimated"], ref.signals["q_dot_estimated"])
    assert res.rates_source == "derivative"


class PtyTransport(rigio.SerialTransport):
    """The master end of a pseudo-terminal as the emulator's serial line."""

    def __init__(self, fd: int) -> None:  # noqa: D107 - no termios set-up on the master
        self.fd, self.url = fd, "pty master"


def test_serial_round_trip_on_a_pty(short):
    master, slave = os.openpty()
    path = os.ttyname(slave)
    os.set_blocking(master, False)
    setup = resolve(short.replace(duration=0.1))
    ref = runner.run(setup, heli_mj.make_controller("fsmc", scenario=setup))
    try:
        with EmulatorThread(
            setup, transport=PtyTransport(master), lockstep=True, watchdog=1.0, listen=f"serial://{path}"
        ) as emu:
            res = run_hil(
                setup,
                heli_mj.make_controller("fsmc", scenario=setup),
                rigio.open_rig(f"serial://{path}?baud=115200"),
                NO_RT,
            )
            report = emu.stop()
    finally:
        os.close(slave)
        os.close(master)
    assert res.stop is Stop.COMPLETED
    np.testing.assert_array_equal(res.run.volts, ref.volts)
    assert report["packets_in"] == res.link["frames_out"] and report["bad_frames"] == 0


def test_emulator_over_a_pty_answers_frames_built_from_the_document(short):
    master, slave = os.openpty()
    path = os.ttyname(slave)
    setup = resolve(short)
    try:
        with EmulatorThread(setup, lockstep=True, watchdog=0.0, listen=f"serial://{path}") as emu:
            os.write(master, doc_command(1, 0, 0.0, 0.0))  # a poll: answered without advancing
            bad = bytearray(doc_command(2, 1, 5.0, 5.0))
            bad[20] ^= 0x40
            os.write(master, bytes(bad))  # corrupted: ignored
            os.write(master, doc_command(3, 1, 5.0, 1.0))  # armed: one period at 5 V, 1 V
            os.write(master, doc_command(3, 1, 9.0, 9.0))  # duplicated: ignored
            os.write(master, doc_command(2, 1, 9.0, 9.0))  # stale: ignored
            frames, buf = [], b""
            deadline_reads = 0
            while len(frames) < 2 and deadline_reads < 200:
                import select

                if select.select([master], [], [], 0.1)[0]:
                    buf += os.read(master, 4096)
                while len(buf) >= 84:
                    frames.append(parse_doc_measurement(buf[:84]))
                    buf = buf[84:]
                deadline_reads += 1
            report = emu.stop()
    finally:
        os.close(slave)
        os.close(master)
    assert [f["cmd_seq"] for f in frames] == [1, 3]
    assert frames[0]["q"] == (0.0, 0.0) and frames[1]["volts"] == (5.0, 1.0)
    assert frames[1]["flags"] & 0x01 and frames[1]["flags"] & 0x08  # armed, lockstep
    sim = setup.make_plant(1)  # one control period of the plant at 5 V, 1 V from the initial state
    x = sim.reset(np.zeros((1, 4)))
    for _ in range(setup.substeps):
        x = sim.step(np.array([[5.0, 1.0]]))
    assert frames[1]["q"] == (x[0, 0], x[0, 2]) and frames[1]["qd"] == (x[0, 1], x[0, 3])
    assert (report["bad_frames"], report["duplicates"], report["stale"]) == (1, 1, 1)
    assert report["periods"] == 1


# ------------------------------------------------------------- safety stops
def _realtime(short, **changes):
    return resolve(short.replace(**{"duration": 3.0, **changes}))


def test_leaving_the_envelope_stops_with_zero_volts_where_heli_mj_run_says_it_diverged(short):
    setup = _realtime(short, limits=Limits(pitch=0.05, rate=50.0))
    ref = runner.run(setup, heli_mj.make_controller("fsmc", scenario=setup))
    with EmulatorThread(setup, lockstep=True, watchdog=1.0) as emu:
        res = run_hil(setup, heli_mj.make_controller("fsmc", scenario=setup), rigio.open_rig(emu.url), NO_RT)
        report = emu.stop()  # it reads what arrived before it stops: the loop's last disarm
    assert res.stop is Stop.ENVELOPE and res.exit_code == EXIT[Stop.ENVELOPE] == 4
    assert "|pitch| = 0.051 rad > 0.05 rad at t = 0.063 s" in res.message and "\n" not in res.message
    assert res.run.status[0].value == ref.status[0].value == "diverged"
    assert res.run.fail_time[0] == ref.fail_time[0] == 0.063 and res.executed.sum() == 64  # ticks 0 … 63
    np.testing.assert_array_equal(res.run.state[:63], ref.state[:63])
    assert report["volts_at_exit"] == [0.0, 0.0] and not report["armed_at_exit"]


class SimClock:
    """A simulated monotonic clock, s: ``now``, and ``sleep_until`` that moves it (late by ``overshoot[n]`` s on
    its n-th wait, as a loaded machine wakes a sleeper late)."""

    def __init__(self, overshoot: dict | None = None) -> None:
        self.t, self.waits, self.overshoot = 100.0, 0, overshoot or {}

    def now(self) -> float:
        return self.t

    def sleep_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline) + self.overshoot.get(self.waits, 0.0)
        self.waits += 1


class ScriptedRig(rigio.Rig):
    """A rig on a :class:`SimClock`: every read answers at once with a fresh measurement of the rest state that
    acknowledges the last command, until ``fresh`` reads have been answered (then it is silent: a read waits its
    timeout out and gets nothing); from the ``trip``-th read on it says ``TRIPPED``."""

    url = "scripted://rig"

    def __init__(self, clock: SimClock, fresh: int = 10**9, trip: int | None = None) -> None:
        self.clock, self.fresh, self.trip = clock, fresh, trip
        self.stats = rigio.LinkStats()
        self.reads = self.seq = 0
        self.commands: list = []  # (armed, volts) of every command

    def open(self) -> None:
        self.armed = False

    def read(self, timeout: float = 0.0):
        if self.reads >= self.fresh:
            self.clock.t += timeout
            return None
        self.reads += 1
        flags = rigio.M_RATES | (rigio.M_ARMED if self.armed else 0)
        flags |= rigio.M_TRIPPED if self.trip is not None and self.reads >= self.trip else 0
        return rigio.Measurement(self.reads, self.reads * 1000, self.seq, flags, (0, 0), (0.0, 0.0), (0.0, 0.0),
                                 (0.0, 0.0), self.clock.now())  # fmt: skip

    def write(self, volts) -> int:
        self.seq += 1
        self.commands.append((self.armed, tuple(volts) if self.armed else (0.0, 0.0)))
        return self.seq

    def arm(self) -> None:
        self.armed = True

    def disarm(self) -> int:
        self.armed = False
        return self.write((0.0, 0.0))

    def close(self) -> None:
        self.disarm()


SIM = HilConfig(realtime=False)  # the loop on a simulated clock asks for nothing of the system


def _scripted(short, rig_kw: dict, stall=None, overshoot=None, config: HilConfig = SIM):
    """The loop against a :class:`ScriptedRig` at 1 kHz on one simulated clock; ``stall(tick, clock)`` runs in
    each tick's controller call."""
    clock = SimClock(overshoot)
    rig = ScriptedRig(clock, **rig_kw)
    setup = resolve(short)
    ctrl = heli_mj.make_controller("pid", scenario=setup)
    real, calls = ctrl.compute_into, []

    def compute_into(t, *args):
        real(t, *args)
        calls.append(t)  # the first call compiles, before the rig opens
        if stall is not None and len(calls) > 1:
            stall(len(calls) - 2, clock)

    ctrl.compute_into = compute_into
    res = run_hil(setup, ctrl, rig, config, announce=lambda line: None, clock=clock)
    return res, rig, clock


def test_the_loop_skips_the_ticks_a_stall_made_it_miss_and_counts_a_late_one(short):
    def stall(tick, clock):
        if tick == 100:
            clock.t += 3.5e-3  # tick 100 ends 3.5 periods after it began: 101, 102 and 103 are missed

    res, rig, clock = _scripted(short, {}, stall, overshoot={200: 0.15e-3})  # the 201st wait (tick 203's) ends late
    tm = res.timing
    assert tm["clock"] == "host" and (tm["scheduled"], tm["ticks"], tm["skipped"], tm["late"]) == (300, 297, 3, 1)
    assert list(np.flatnonzero(~res.executed)) == [101, 102, 103]  # skipped, never run in a burst
    assert tm["skipped_fraction"] == 0.01 and tm["late_fraction"] == 1 / 300
    assert tm["period_ms"]["max"] == pytest.approx(1.15) and tm["stale_ticks"] == 0


def test_the_loops_ticks_make_no_reference_cycles_so_pausing_the_collector_frees_their_memory(short):
    import gc

    found = []
    was = gc.isenabled()
    try:
        for seconds in (0.1, 0.1, 1.0):  # (the first pays for what is built once) 100 and 1000 ticks: what is
            # left for the collector does not grow with the ticks
            gc.collect()
            gc.disable()
            res, rig, clock = _scripted(short.replace(duration=seconds), {})
            assert res.timing["gc_collections"] == 0 and res.timing["ticks"] == round(seconds * 1000)
            found.append(gc.collect())
    finally:
        if was:
            gc.enable()
    assert found[1] == found[2]


def test_losing_the_link_stops_after_exactly_the_link_timeout(short):
    config = HilConfig(realtime=False, link_timeout=0.0505)  # 50.5 periods
    res, rig, clock = _scripted(short, {"fresh": 100}, config=config)  # the connection's and ticks 0 … 98
    assert res.stop is Stop.LINK_LOST and res.exit_code == 5
    # ticks 99 … 148 held the last measurement; tick 149 found none for 51 ms
    assert res.executed.sum() == 149 and res.timing["stale_ticks"] == 51
    assert res.message == "no fresh measurement from scripted://rig for 51 ms at t = 0.149 s; 0 V sent"
    assert rig.commands[-1] == (False, (0.0, 0.0)) and len(rig.commands) == 1 + 149 + 1  # poll, ticks, close


def test_the_rigs_watchdog_tripped_stops_the_loop_at_that_tick(short):
    res, rig, clock = _scripted(short, {"trip": 41})  # the 41st read: tick 39's measurement
    assert res.stop is Stop.RIG_WATCHDOG and res.exit_code == 6
    assert res.message == "the rig's watchdog tripped (0 V held) at t = 0.039 s" and res.executed.sum() == 39
    assert rig.commands[-1] == (False, (0.0, 0.0))


def test_the_emulators_watchdog_trips_without_commands_and_holds_0_v_until_re_armed(short):
    """The emulator (real time, 5 ms watchdog) armed by one command built from the document and then left
    alone: its measurements say TRIPPED, with 0 V applied, until a disarm and an arm; the test waits for
    frames, not for time."""
    setup = _realtime(short)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(TIMEOUT)

    def until(flag: int, present: bool) -> list:
        frames = []
        while True:
            f = parse_doc_measurement(sock.recv(4096))
            frames.append(f)
            if bool(f["flags"] & flag) is present:
                return frames

    with EmulatorThread(setup, watchdog=0.005) as emu:
        host, port = emu.url.removeprefix("udp://").rsplit(":", 1)
        sock.connect((host, int(port)))
        sock.send(doc_command(1, 0, 0.0, 0.0))  # a session's first command: disarmed
        sock.send(doc_command(2, 1, 3.0, 2.0))  # armed, then nothing more
        armed = until(rigio.M_ARMED, True)
        tripped = until(rigio.M_TRIPPED, True)
        after = until(rigio.M_TRIPPED, True) + until(rigio.M_TRIPPED, True)  # two more periods, still tripped
        sock.send(doc_command(3, 0, 0.0, 0.0))  # disarm: clears the trip
        cleared = until(rigio.M_TRIPPED, False)
        sock.send(doc_command(4, 1, 1.0, 1.0))  # armed again
        rearmed = until(rigio.M_ARMED, True)
        report = emu.stop()
    sock.close()
    assert armed[-1]["cmd_seq"] == 2 and tripped[-1]["cmd_seq"] == 2 and not tripped[-1]["flags"] & rigio.M_ARMED
    assert all(f["volts"] == (0.0, 0.0) for f in after)  # 0 V held after the trip
    assert cleared[-1]["cmd_seq"] == 3 and rearmed[-1]["cmd_seq"] == 4
    assert report["watchdog_trips"] == 1 and report["volts_after_trip"] == 0.0 and not report["tripped_at_exit"]


def test_a_non_finite_controller_output_stops(short):
    setup = _realtime(short)
    ctrl = heli_mj.make_controller("pid", scenario=setup)
    real = ctrl.compute_into
    calls = []

    def broken(t, q, qd, a, b, c, out):
        real(t, q, qd, a, b, c, out)
        calls.append(t)
        if len(calls) > 51:  # the first call compiles; ticks 0 … 49 are finite, tick 50 is not
            out[0, 0] = np.nan

    ctrl.compute_into = broken
    with EmulatorThread(setup, lockstep=True, watchdog=1.0) as emu:
        res = run_hil(setup, ctrl, rigio.open_rig(emu.url), NO_RT)
        report = emu.stop()
    assert res.stop is Stop.CONTROLLER and res.exit_code == 7
    assert res.message == "the controller's output is not finite at t = 0.050 s; 0 V sent"
    assert res.executed.sum() == 50 and report["armed_periods"] == 50 and report["volts_at_exit"] == [0.0, 0.0]


class Raising:
    """A controller's ``compute_into`` that raises ``sig`` in this process in its ``at``-th tick."""

    def __init__(self, ctrl, sig: int, at: int) -> None:
        self.real, self.sig, self.at, self.calls = ctrl.compute_into, sig, at, -1  # the first call compiles

    def __call__(self, *args) -> None:
        self.real(*args)
        if self.calls == self.at:
            signal.raise_signal(self.sig)
        self.calls += 1


@pytest.mark.parametrize("sig, stop", [(signal.SIGINT, Stop.SIGINT), (signal.SIGTERM, Stop.SIGTERM)])
def test_a_signal_stops_with_zero_volts(short, sig, stop):
    setup = _realtime(short)
    ctrl = heli_mj.make_controller("sta", scenario=setup)
    ctrl.compute_into = Raising(ctrl, sig, at=30)
    with EmulatorThread(setup, lockstep=True, watchdog=1.0) as emu:
        res = run_hil(setup, ctrl, rigio.open_rig(emu.url), NO_RT, announce=lambda line: None)
        report = emu.stop()
    assert res.stop is stop and res.exit_code == {Stop.SIGINT: 130, Stop.SIGTERM: 143}[stop]
    assert res.message == f"{signal.Signals(sig).name} at t = 0.031 s; 0 V sent" and res.executed.sum() == 31
    assert report["volts_at_exit"] == [0.0, 0.0] and not report["armed_at_exit"] and report["armed_periods"] == 31


def test_no_rig_means_nothing_is_armed(short):
    sock, url = _fake_rig()  # a port that answers nothing
    setup = resolve(short)
    res = run_hil(
        setup,
        heli_mj.make_controller("fsmc", scenario=setup),
        rigio.open_rig(url),
        HilConfig(realtime=False, connect_timeout=0.3),
    )
    frames = []
    sock.setblocking(False)  # every command the loop sent is here already
    try:
        while True:
            frames.append(sock.recv(4096))
    except BlockingIOError:
        pass
    sock.close()
    assert res.stop is Stop.LINK_LOST and res.executed.sum() == 0
    assert res.message == f"no measurement from {url} within 0.3 s; nothing armed"
    assert len(frames) == res.link["frames_out"] and all(f[16] & rigio.C_ARM == 0 for f in frames)  # flags at 6+12


# ------------------------------------------------------------- the command line
def _cli(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "heli_mj.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    )


def test_missing_quanser_sdk_and_bad_urls_are_one_line(capsys):
    from heli_mj.cli import main

    assert main(["hil", "--connect", "quanser://quanser_aero2_usb/0", "--scenario", "step"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Quanser HIL SDK" in err and err.startswith("heli-mj: error: ")
    assert main(["hil", "--connect", "tcp://x:1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "udp://HOST:PORT" in err
    assert main(["emulate", "--listen", "udp://127.0.0.1:99999"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def _wait_line(stream, text: str) -> str:
    out = []
    for line in stream:  # bounded by the subprocess timeout of the caller (the process ends)
        out.append(line)
        if text in line:
            return line
    raise AssertionError("".join(out))


def test_kill_9_of_the_loop_makes_the_emulators_watchdog_apply_zero_volts(tmp_path):
    emu = _cli("emulate", "--listen", "udp://127.0.0.1:0", "--scenario", "step", "--json")
    try:
        url = _wait_line(emu.stderr, "listening on").split()[-1]
        loop = _cli(
            "hil",
            "--connect",
            url,
            "--scenario",
            "step",
            "--controller",
            "fsmc",
            "--no-realtime",
            "--out",
            str(tmp_path / "run"),
        )
        try:
            _wait_line(loop.stderr, "armed")
            loop.send_signal(signal.SIGKILL)
            loop.wait(TIMEOUT)
        finally:
            loop.kill()
        line = _wait_line(emu.stderr, "watchdog tripped")  # 100 ms after the loop's last command
        emu.send_signal(signal.SIGTERM)
        out, _ = emu.communicate(timeout=TIMEOUT)
    finally:
        emu.kill()
    assert line.startswith("heli-mj emulate: watchdog tripped at t = ") and "0 V held until re-armed" in line
    report = json.loads(out)
    assert report["watchdog_trips"] == 1 and report["volts_after_trip"] == 0.0
    assert report["volts_at_exit"] == [0.0, 0.0] and report["tripped_at_exit"]
    assert not (tmp_path / "run" / "log.csv").exists()  # killed: no log (files are written at the end, atomically)


SIGTERM_AT = """
import os, signal
from heli_mj.controllers import get

STA = get("sta")


class SigtermSTA(STA):
    \"\"\"The super-twisting law, and SIGTERM to its own process in tick {at}.\"\"\"

    def reset(self, n=1):
        super().reset(n)
        self.ticks = 0

    def compute_into(self, *args):
        super().compute_into(*args)
        if self.ticks == {at}:
            os.kill(os.getpid(), signal.SIGTERM)
        self.ticks += 1
"""


def test_sigterm_of_the_cli_loop_is_one_line_and_its_log_is_a_rig_log(tmp_path):
    (tmp_path / "sigterm_sta.py").write_text(SIGTERM_AT.format(at=99))
    emu = _cli("emulate", "--listen", "udp://127.0.0.1:0", "--scenario", "step", "--duration", str(TIMEOUT))
    try:
        url = _wait_line(emu.stderr, "listening on").split()[-1]
        loop = _cli(
            "hil",
            "--connect",
            url,
            "--scenario",
            "step",
            "--controller",
            f"{tmp_path / 'sigterm_sta.py'}:SigtermSTA",
            "--no-realtime",
            "--rate",
            "200",
            "--out",
            str(tmp_path / "run"),
            "--json",
        )
        try:
            out, err = loop.communicate(timeout=TIMEOUT)
        finally:
            loop.kill()
    finally:
        emu.kill()
        emu.communicate(timeout=TIMEOUT)
    assert loop.returncode == 143, err
    assert err.strip().count("\n") == 1 and err.splitlines()[0].startswith("heli-mj hil: armed on")
    doc = json.loads(out)
    assert doc["stop"] == "sigterm" and doc["envs"][0]["iae"]["total"] > 0
    tm = doc["timing"]
    assert tm["ticks"] == 100  # the controller's 100 ticks, the last one sent SIGTERM; the next tick stops
    at = (tm["ticks"] + tm["skipped"]) / 200  # the tick after the last one run: 0.500 s unless some were skipped
    assert err.splitlines()[1] == f"heli-mj hil: stopped: SIGTERM at t = {at:.3f} s; 0 V sent"
    assert set(doc["timing"]["period_ms"]) == {"p50", "p99", "max", "n"}
    from heli_mj.sysid.logs import read_log

    log = read_log(tmp_path / "run" / "log.csv")  # the rig's own samples: at its 1 kHz, the loop at 200 Hz
    timing = json.loads((tmp_path / "run" / "timing.json").read_text())
    assert timing["log"]["source"] == "rig samples" and timing["log"]["rows"] == log.n
    assert abs(log.period - 1e-3) < 1e-9 and log.rates is not None


def test_live_streaming_leaves_the_session_unchanged(short):
    setup = resolve(short)
    ref = runner.run(setup, heli_mj.make_controller("fsmc", scenario=setup))
    lines = []
    with socket.socket() as s:  # a free port for rerun's gRPC server
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with EmulatorThread(setup, lockstep=True, watchdog=1.0) as emu:
        res = run_hil(setup, heli_mj.make_controller("fsmc", scenario=setup), rigio.open_rig(emu.url), NO_RT,
                      announce=lines.append, live=f"serve:{port}")  # fmt: skip
    np.testing.assert_array_equal(res.run.volts, ref.volts)
    live = res.timing["live"]
    assert live["rows_sent"] == setup.n_ticks and live["url"] == f"rerun+http://127.0.0.1:{port}/proxy"
    assert any(line.startswith("heli-mj hil: live on rerun+http://") for line in lines)


def test_the_documents_example_driver_works_with_the_loop(short):
    """The example rig driver of docs/hil.md, run as written with a stub board, drives a real-time session."""
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "hil.md").read_text(encoding="utf-8")
    code = text.split("### 1.7")[1].split("```python\n")[1].split("```")[0]
    code = code.replace('sock.bind(("0.0.0.0", 5005))', 'sock.bind(("127.0.0.1", 0)); bound.set(sock)')
    written: list = []
    done = threading.Event()

    class Finished(Exception):
        pass

    def read_board():
        if done.is_set() and len(written) > 200 and written[-1] == (0.0, 0.0):
            raise Finished
        time.sleep(0.002)  # the stub board's sample period, as a board paces its driver (no result waits on it)
        return rigio.now_us(), (0, 0), (0.0, 0.0)

    class Bound:
        def __init__(self):
            self.ev, self.sock = threading.Event(), None

        def set(self, sock):
            self.sock = sock
            self.ev.set()

    bound = Bound()
    env = {"read_board": read_board, "write_board": written.append, "bound": bound}

    def driver():
        try:
            exec(compile(code, "docs/hil.md", "exec"), env)  # noqa: S102 - the document's own example
        except Finished:
            pass

    th = threading.Thread(target=driver, daemon=True)
    th.start()
    assert bound.ev.wait(TIMEOUT)
    url = f"udp://127.0.0.1:{bound.sock.getsockname()[1]}"
    setup = resolve(short.replace(control_rate=200.0, duration=0.5))
    res = run_hil(setup, heli_mj.make_controller("pid", scenario=setup), rigio.open_rig(url),
                  HilConfig(realtime=False, link_timeout=0.5, connect_timeout=20.0))  # fmt: skip
    done.set()
    th.join(TIMEOUT)
    bound.sock.close()
    assert res.stop is Stop.COMPLETED and res.rates_source == "derivative"  # the example sends no rates
    assert any(v != (0.0, 0.0) for v in written)  # it was armed and applied the loop's volts
    assert written[-1] == (0.0, 0.0) and not th.is_alive()  # and the loop's way out left it at 0 V


def test_the_exported_c_runs_in_the_loop_as_heli_mj_run(short, tmp_path):
    """``hil --controller c:DIR``: the C written by ``heli-mj export``, compiled and loaded, drives the rig; in
    lockstep it gives the built-in law's run bit for bit (the code that goes onto the rig is what ran here)."""
    import shutil

    from heli_mj.apps.export import export

    if not any(shutil.which(c) for c in ("cc", "gcc", "clang")):
        pytest.skip("no C compiler")
    setup = resolve(short)
    (tmp_path / "short.toml").write_text(short.to_toml())
    export("fsmc", tmp_path / "c", scenario=str(tmp_path / "short.toml"))
    ref = runner.run(setup, heli_mj.make_controller("fsmc", scenario=setup))
    with EmulatorThread(setup, lockstep=True, watchdog=1.0) as emu:
        res = run_hil(setup, heli_mj.make_controller(f"c:{tmp_path / 'c'}", scenario=setup), rigio.open_rig(emu.url),
                      NO_RT)  # fmt: skip
        emu.stop()
    assert res.stop is Stop.COMPLETED
    np.testing.assert_array_equal(res.run.state, ref.state)
    np.testing.assert_array_equal(res.run.volts, ref.volts)


def test_the_hil_figures_in_the_docs_are_the_committed_benchmark_result():
    """docs/hil.md §6 and the rig tutorial (once the README's "On a rig") quote ``benchmarks/hil.json``: after a
    re-run of ``benchmarks/bench_hil.py`` every figure they give must be its, or this fails."""
    from pathlib import Path

    root = Path(__file__).parents[1]
    r = json.loads((root / "benchmarks" / "hil.json").read_text(encoding="utf-8"))
    text = (root / "docs" / "hil.md").read_text(encoding="utf-8")
    docs = " ".join(text[text.index("## 6. Measured") :].split())
    readme = " ".join((root / "docs" / "tutorials" / "rig.md").read_text(encoding="utf-8").split())

    def ticks(tm: dict) -> str:
        p99 = tm["period_ms"]["p99"]
        return f"{tm['skipped']} of {tm['scheduled']} ticks skipped, {tm['late']} late, period p99 {p99:.3f} ms"

    (l1, _, _), (after, _, _) = r["load_average_before_after"]
    machine = f"commit {r['commit']}"
    assert machine in docs and machine in readme
    cores = f"{r['cpus']} cores of an {r['cpu_model']}"
    assert f"on {cores}, with a 1-minute load average of {l1:.2f} at the start and {after:.2f} at the end" in docs
    assert f"{cores}, a 1-minute load average of {l1:.2f} at the start" in readme
    # (rate, privileges asked, spin): a result of before `hil --spin` spun 0.1 ms
    rows = {(t["rate_hz"], t["asked_realtime"], t["timing"].get("spin_ms", 0.1)): t["timing"] for t in r["timing"]}
    latency = {t["rate_hz"]: t["latency_ms"]["p50"] for t in r["timing"]
               if not t["asked_realtime"] and t["timing"].get("spin_ms", 0.1) == 0.1}  # fmt: skip
    bare = {b["asked_realtime"]: b for b in r["bare"]}
    assert (f"At 1 kHz without privileges (neither process asked for any): {ticks(rows[1000.0, False, 0.1])}; with "
            f"the whole wait spun (`hil --spin all`): {ticks(rows[1000.0, False, 'all'])}; with SCHED_FIFO and "
            f"`mlockall`: {ticks(rows[1000.0, True, 0.1])}.") in docs  # fmt: skip
    met = all(
        tm["skipped"] <= 1e-3 * tm["scheduled"] and tm["period_ms"]["p99"] <= 1.02
        for tm in (rows[1000.0, False, "all"], rows[1000.0, True, 0.1])
    )
    assert ("Both are within the goal" in docs) == met
    assert f"gave {ticks(bare[False])} without privileges and {ticks(bare[True])} with them" in docs
    assert (f"At 500 Hz: {ticks(rows[500.0, False, 0.1])} without privileges; {ticks(rows[500.0, True, 0.1])} with "
            "them.") in docs  # fmt: skip
    assert f"The longest tick with SCHED_FIFO took {rows[1000.0, True, 0.1]['exec_ms']['max']:.2f} ms at 1 kHz" in docs
    assert ("no garbage collection ran in any session" in docs) == (
        all(t["gc_collections"] == 0 for t in rows.values()) and r["acceptance"]["timing"]["gc_collections"] == 0
    )
    assert (f"at 1 kHz had {ticks(rows[1000.0, False, 0.1])} without privileges, "
            f"{ticks(rows[1000.0, False, 'all'])} with `--spin all` and {ticks(rows[1000.0, True, 0.1])} with "
            "SCHED_FIFO") in readme  # fmt: skip
    a = r["acceptance"]
    tm, sim = a["timing"], a["simulated_iae_scenario_rate"]
    run = (f"{tm['skipped']} of {tm['scheduled']} ticks skipped and {tm['late']} late, period p99 "
           f"{tm['period_ms']['p99']:.3f} ms and an IAE of {a['iae']:.4g} against `heli-mj run`'s "
           f"{sim:.4g}")  # fmt: skip
    assert run in docs and run in readme
    assert f"the emulator's {a['log']['rows']} samples at 1 kHz" in docs
    assert f"latency p50 {latency[500.0]:.2f} ms at 500 Hz and {latency[1000.0]:.2f} ms at 1 kHz" in docs

    def rise(label: str) -> list[float]:
        return [100 * (x["iae"] / x["simulated_iae"]["500"] - 1) for x in r["links"] if x["link_label"] == label]

    jitter = rise("latency 5 ms, jitter 2 ms")
    worst = [x["controller"] for x in r["links"] if x["link_label"] == "latency 5 ms, jitter 2 ms"][
        jitter.index(max(jitter))
    ]
    spread = f"IAE rose by {min(jitter):.0f}–{max(jitter):.0f} %"
    assert f"{spread} ({worst} the most)" in docs and spread in readme
    assert f"with 2 ms by at most {max(rise('latency 2 ms')):.0f} %" in docs
    lost = max(rise("loss 5 %") + rise("loss 20 %"))
    assert f"lost by at most {lost:.0f} %" in docs
    assert f"20 % of the frames lost by at most {max(rise('loss 20 %')):.0f} %" in readme
