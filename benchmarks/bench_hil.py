"""The real-time loop against the rig emulator on loopback: skipped and late ticks, period, latency, and IAE
under a bad link.

    python benchmarks/bench_hil.py --out benchmarks/hil.json --md benchmarks/hil.md

Each session runs ``heli-mj emulate`` in a subprocess (its own interpreter,
as a rig is its own machine) on ``udp://127.0.0.1:0`` and the loop
(:func:`heli_mj.rig.hil.run_hil`) in this process, both from this checkout:

* timing: fsmc on the whole ``thesis_sine`` (``--timing-s`` to shorten it) at
  500 Hz and 1 kHz, once with neither process asking for privileges
  (``--no-realtime``, as an ordinary user runs them) and once with both asking
  for SCHED_FIFO and mlockall (``timing.realtime`` says which held);
* the floor: a bare Python loop at 1 kHz, paced as the loop is (the same clock,
  timer slack, garbage collector paused), sending one datagram per period to an
  echo process and reading its answers, without and with privileges: what the
  machine allows a Python loop;
* the link: every built-in controller at 500 Hz for ``--link-s`` seconds with
  no injected fault, 2 ms latency, 5 ms latency with 2 ms jitter, 5 % and 20 %
  loss (seed 0), its IAE against ``heli-mj run``'s over the same seconds at the
  loop's rate and at the scenario's 1 kHz.

Records the commit, the CPU and its core count, the load average before and after. Not a test.
"""

from __future__ import annotations

import datetime
import math
import os
import platform
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.dirname(os.path.abspath(__file__)), REPO]  # this checkout's heli_mj, not an installed one

from _report import commit, cpu_model, load_note, report_main  # noqa: E402

import heli_mj  # noqa: E402
from heli_mj.rig import link as rigio  # noqa: E402
from heli_mj.rig.hil import LATE, SPIN, HilConfig, MonotonicClock, run_hil  # noqa: E402
from heli_mj.rig.realtime import gc_paused, realtime_setup  # noqa: E402
from heli_mj.sim import runner  # noqa: E402
from heli_mj.sim.scenario import load, resolve  # noqa: E402

ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [REPO, os.environ.get("PYTHONPATH")]))}
"""The subprocesses' environment: this checkout's heli_mj."""
LINKS = (
    ("none", []),
    ("latency 2 ms", ["--latency", "2"]),
    ("latency 5 ms, jitter 2 ms", ["--latency", "5", "--jitter", "2"]),
    ("loss 5 %", ["--loss", "0.05"]),
    ("loss 20 %", ["--loss", "0.2"]),
)


def session(scenario, name: str, rate: float, seconds: float | None, emu_args, realtime: bool, out_dir=None,
            spin: float | None = None) -> dict:
    """One emulator subprocess and one loop here (``spin``: :attr:`HilConfig.spin`, ``hil --spin``); the loop's
    timing, latency, stop and IAE."""
    sc_path = os.path.join(REPO, "scenarios", f"{scenario.name}.toml")
    emu = subprocess.Popen(
        [sys.executable, "-m", "heli_mj.cli", "emulate", "--listen", "udp://127.0.0.1:0", "--scenario", sc_path,
         "--duration", str((seconds or scenario.duration) + 60), "--json", *emu_args,
         *([] if realtime else ["--no-realtime"])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    try:
        line = emu.stderr.readline()
        if "listening on" not in line:
            raise RuntimeError(f"the emulator did not start: {line}")
        url = line.split()[-1]
        setup = resolve(scenario.replace(control_rate=rate))
        ctrl = heli_mj.make_controller(name, scenario=setup)
        res = run_hil(setup, ctrl, rigio.open_rig(url), HilConfig(realtime=realtime, connect_timeout=30.0, spin=spin),
                      duration=seconds, announce=lambda s: None)  # fmt: skip
    finally:
        emu.terminate()
        try:
            out, _ = emu.communicate(timeout=30)  # the emulator's JSON report
        except subprocess.TimeoutExpired:
            emu.kill()
            out = "{}"
    import json

    rig = json.loads(out or "{}")
    env = res.run.summary()["envs"][0]
    log = None
    if out_dir is not None:
        from heli_mj.rig.hil import write_outputs
        from heli_mj.sysid.logs import read_log

        info = write_outputs(res, out_dir)
        lg = read_log(os.path.join(out_dir, "log.csv"))  # what heli-mj identify reads first
        log = {**info, "read_by_identify": True, "samples": lg.n, "period_s": lg.period}
    return {
        "log": log,
        "controller": name,
        "rate_hz": rate,
        "seconds": seconds,
        "emulator": emu_args,
        "stop": res.stop.value,
        "iae": (env.get("iae") or {}).get("total"),
        "timing": res.timing,
        "latency_ms": res.latency_ms,
        "link": res.link,
        "rig": {
            k: rig.get(k)
            for k in ("packets_in", "packets_out", "lost_in", "lost_out", "watchdog_trips", "late_ticks", "overruns",
                      "realtime")
        },  # fmt: skip
    }


ECHO = """
import os, socket, sys
if sys.argv[1] == "1":
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    except OSError:
        pass
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
while True:
    data, addr = s.recvfrom(128)
    if data == b"stop":
        break
    s.sendto(data, addr)
"""


def bare_session(rate: float, seconds: float, realtime: bool) -> dict:
    """The floor: a bare loop here against a UDP echo process, paced as :func:`heli_mj.rig.hil.run_hil` paces
    its ticks (absolute deadlines on :class:`MonotonicClock` with its spin, missed ticks skipped),
    one 40-byte datagram sent and the answers read each tick."""
    import math
    import socket

    import numpy as np

    echo = subprocess.Popen([sys.executable, "-c", ECHO, "1" if realtime else "0"], stdout=subprocess.PIPE, text=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.connect(("127.0.0.1", int(echo.stdout.readline())))
        sock.setblocking(False)
        period, n = 1.0 / rate, int(round(seconds * rate))
        payload = bytes(40)
        wakes, execs = np.full(n, np.nan), np.full(n, np.nan)
        skipped = late = answers = 0
        info, restore = realtime_setup(realtime, 50, None)
        clock = MonotonicClock(SPIN)
        try:
            with gc_paused() as pause:
                t0, k = clock.now(), 0
                while k < n:
                    due = t0 + k * period
                    clock.sleep_until(due)
                    wake = clock.now()
                    late += wake - due > LATE * period
                    sock.send(payload)
                    while True:
                        try:
                            sock.recv(128)
                            answers += 1
                        except BlockingIOError:
                            break
                    wakes[k], execs[k] = wake, clock.now() - wake
                    k += 1
                    now = clock.now()
                    if now >= t0 + k * period:  # as the loop: skip, never burst
                        missed = min(math.floor((now - t0) / period) + 1, n) - k
                        skipped += missed
                        k += missed
        finally:
            restore()
        sock.send(b"stop")
    finally:
        sock.close()
        try:
            echo.wait(timeout=30)
        except subprocess.TimeoutExpired:
            echo.kill()
    from heli_mj.rig.hil import _stats_ms

    ran = np.flatnonzero(np.isfinite(wakes))
    return {
        "rate_hz": rate,
        "seconds": seconds,
        "asked_realtime": realtime,
        "realtime": info,
        "scheduled": int(ran[-1] + 1),
        "ticks": int(ran.size),
        "skipped": int(skipped),
        "late": int(late),
        "answers": answers,
        "gc_collections": pause.collections,
        "period_ms": _stats_ms(np.diff(wakes[ran]) / np.diff(ran)),
        "exec_ms": _stats_ms(execs[ran]),
    }


def simulated_iae(scenario, name: str, rate: float, seconds: float) -> float:
    setup = resolve(scenario.replace(control_rate=rate, duration=seconds))
    return float(runner.run(setup, heli_mj.make_controller(name, scenario=setup)).metrics["iae_total"][0])


def measure(args) -> dict:
    load_before = os.getloadavg()
    sc = load("thesis_sine")
    seconds = args.timing_s or sc.duration
    timing, bare = [], []
    for realtime in (False, True):
        # without privileges, 1 kHz also with the whole wait spun (hil --spin all): a sleeping loop wakes when the
        # scheduler lets it
        for rate, spin in ((500.0, None), (1000.0, None), *(() if realtime else ((1000.0, math.inf),))):
            r = session(sc, "fsmc", rate, seconds, [], realtime, spin=spin)
            r["asked_realtime"] = realtime
            timing.append(r)
            tm = r["timing"]
            print(f"timing {rate:g} Hz realtime={realtime} spin={tm.get('spin_ms')}: skipped {tm['skipped']}, late "
                  f"{tm['late']} of {tm['scheduled']}, period {tm['period_ms']}", file=sys.stderr)  # fmt: skip
        b = bare_session(1000.0, seconds, realtime)
        bare.append(b)
        print(f"bare 1000 Hz realtime={realtime}: skipped {b['skipped']}, late {b['late']}, period {b['period_ms']}",
              file=sys.stderr)  # fmt: skip
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        accept = session(sc, "fsmc", 500.0, None, [], True, out_dir=os.path.join(tmp, "session"))
    accept["simulated_iae_scenario_rate"] = simulated_iae(sc, "fsmc", sc.control_rate, sc.duration)
    print(f"acceptance: {accept['timing']['period_ms']} IAE {accept['iae']}", file=sys.stderr)
    links = []
    for name in args.controllers.split(",") if args.controllers else heli_mj.controllers.NAMES:
        sim = {"500": simulated_iae(sc, name, 500.0, args.link_s), "1000": simulated_iae(sc, name, 1000.0, args.link_s)}
        for label, emu_args in LINKS:
            r = session(sc, name, 500.0, args.link_s, emu_args, True)
            r["link_label"] = label
            r["simulated_iae"] = sim
            links.append(r)
            print(f"{name} {label}: IAE {r['iae']} (sim {sim['500']:.4g}) stop {r['stop']}", file=sys.stderr)
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="minutes"),
        "commit": commit() or "unknown",
        "cpus": os.cpu_count(),
        "cpu_model": cpu_model(),
        "python": platform.python_version(),
        "kernel": platform.release(),
        "timing": timing,
        "bare": bare,
        "acceptance": accept,
        "links": links,
        "load_average_before_after": [load_before, os.getloadavg()],
    }


def _f(v, fmt=".3f") -> str:
    return "—" if v is None else format(v, fmt)


def _skipped(tm: dict) -> int:
    """The ticks skipped (a result of before they were named so calls them ``overruns``)."""
    return tm["skipped"] if "skipped" in tm else tm["overruns"]


def _spin(tm: dict) -> str:
    """The loop's spin at the end of each wait (a result of before ``hil --spin`` spun 0.1 ms)."""
    sp = tm.get("spin_ms", 0.1)
    return "all" if sp == "all" else f"{sp:g} ms"


def _late(tm: dict) -> int:
    return tm["late"]


GOAL_1KHZ = {"skipped_share": 1e-3, "period_p99_ms": 1.02}
"""At 1 kHz, with or without privileges: at most this share of the ticks skipped, and this period p99."""


def _goal(tm: dict) -> str:
    if tm["rate_hz"] != 1000.0:
        return ""
    ok = _skipped(tm) <= GOAL_1KHZ["skipped_share"] * tm["scheduled"] and (
        tm["period_ms"]["p99"] is not None and tm["period_ms"]["p99"] <= GOAL_1KHZ["period_p99_ms"]
    )
    return "met" if ok else "not met"


def _acceptance(a: dict | None) -> list[str]:
    if a is None:
        return ["(not measured in this result)"]
    tm, p = a["timing"], a["timing"]["period_ms"]
    sim = a["simulated_iae_scenario_rate"]
    log = a.get("log") or {}
    skipped, late, n = _skipped(tm), _late(tm), tm["scheduled"]
    return [
        f"fsmc on the whole `thesis_sine` ({n / tm['rate_hz']:g} s) at 500 Hz with SCHED_FIFO: "
        f"stop `{a['stop']}`, period p99 {_f(p['p99'])} ms (goal ≤ 2.5), {skipped} of {n} ticks skipped and "
        f"{late} late ({100 * (skipped + late) / n:.2f} % together, goal ≤ 1 %), IAE {a['iae']:.4g} against "
        f"`heli-mj run`'s {sim:.4g} at the scenario's 1 kHz ({100 * (a['iae'] / sim - 1):+.1f} %, goal within "
        f"±20 %); `log.csv`: {log.get('rows')} rows of {log.get('source')} every "
        f"{1000 * (log.get('period_s') or float('nan')):.3g} ms, read by `heli_mj.sysid.logs.read_log` (what "
        "`heli-mj identify` reads).",
    ]


def _privileges(r: dict) -> tuple[str, str]:
    rt = r["timing"]["realtime"] if "timing" in r else r["realtime"]
    held = ", ".join(k for k in ("sched_fifo", "mlockall") if rt.get(k)) or "none"
    return ("SCHED_FIFO, mlockall" if r["asked_realtime"] else "none"), held


def render(result: dict) -> str:
    (l1, l5, l15), _ = result["load_average_before_after"]
    lines = [
        "# The real-time loop against the rig emulator (loopback UDP)",
        "",
        "`python benchmarks/bench_hil.py --out benchmarks/hil.json --md benchmarks/hil.md`, "
        f"{result['date']}, commit {result['commit']}, on {result['cpus']} cores of an {result['cpu_model']} "
        f"(Linux {result['kernel']}, Python {result['python']}), load average {l1:.2f}, {l5:.2f}, {l15:.2f} "
        "(1, 5, 15 min) at the start.",
        "",
        "The emulator (`heli-mj emulate`, its own process) serves `thesis_sine`'s MuJoCo thrust plant at 1 kHz; "
        "the loop (`heli_mj.rig.hil.run_hil`) runs in the benchmark's process. Without privileges neither asks "
        "for any (`--no-realtime`); with them both ask for SCHED_FIFO and mlockall.",
        "",
        "## Skipped and late ticks (fsmc)",
        "",
        "A tick is **skipped** when its deadline had passed before the tick before it ended: it does not run "
        "(never in a burst). A tick is **late** when it starts more than 10 % of a period after its deadline: it "
        f"runs. The 1 kHz goal: at most {100 * GOAL_1KHZ['skipped_share']:g} % of the ticks skipped and a period "
        f"p99 ≤ {GOAL_1KHZ['period_p99_ms']:g} ms, with or without privileges. Latency: from sending a command to "
        "the loop's first tick holding a measurement that answers it (up to one loop period of waiting included).",
        "",
        "Spin: the last part of each wait the loop spins on the clock rather than sleeps (`hil --spin`; 0.1 ms "
        "by default; all: the whole wait, one core kept busy).",
        "",
        "| rate | privileges asked | in effect (loop) | spin | skipped | late | period p50 / p99 / max, ms "
        "| exec p99, ms | latency p50 / p99, ms | IAE | 1 kHz goal |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["timing"]:
        tm, lat, p = r["timing"], r["latency_ms"], r["timing"]["period_ms"]
        asked, held = _privileges(r)
        lines.append(
            f"| {r['rate_hz']:g} Hz | {asked} | {held} | {_spin(tm)} | {_skipped(tm)} of {tm['scheduled']} | "
            f"{_late(tm)} | "
            f"{_f(p['p50'])} / {_f(p['p99'])} / {_f(p['max'])} | {_f(tm['exec_ms']['p99'])} | "
            f"{_f(lat['p50'])} / {_f(lat['p99'])} | {_f(r['iae'], '.4g')} | {_goal(tm)} |"
        )
    if result.get("bare"):
        lines += [
            "",
            "## The floor: a bare Python loop",
            "",
            "The same pacing (absolute deadlines, the last 0.1 ms of each wait spun, the timer slack, the garbage "
            "collector paused) with nothing in the tick but one datagram to an echo process and its answers read:",
            "",
            "| rate | privileges asked | in effect | skipped | late | period p50 / p99 / max, ms | exec p99, ms |",
            "|---|---|---|---|---|---|---|",
        ]
        for b in result["bare"]:
            asked, held = _privileges(b)
            p = b["period_ms"]
            lines.append(
                f"| {b['rate_hz']:g} Hz | {asked} | {held} | {b['skipped']} of {b['scheduled']} | {b['late']} | "
                f"{_f(p['p50'])} / {_f(p['p99'])} / {_f(p['max'])} | {_f(b['exec_ms']['p99'])} |"
            )
    lines += [
        "",
        "## The acceptance run",
        "",
        *_acceptance(result.get("acceptance")),
        "",
        f"## IAE under injected latency and loss (500 Hz, {result['links'][0]['seconds']:g} s, SCHED_FIFO)",
        "",
        "IAE in rad·s over both axes; `sim 500 Hz` and `sim 1 kHz` are `heli-mj run` on the same seconds with "
        "the controller at that rate; the ratio is the loop's IAE over `sim 500 Hz`.",
        "",
        "| controller | sim 500 Hz | sim 1 kHz | " + " | ".join(label for label, _ in LINKS) + " |",
        "|---|---|---|" + "---|" * len(LINKS),
    ]
    by = {}
    for r in result["links"]:
        by.setdefault(r["controller"], {})[r["link_label"]] = r
    for name, row in by.items():
        sim = next(iter(row.values()))["simulated_iae"]
        cells = []
        for label, _ in LINKS:
            r = row.get(label)
            if r is None:
                cells.append("—")
            elif r["stop"] != "completed":
                cells.append(f"{_f(r['iae'], '.4g')} ({r['stop']})")
            else:
                cells.append(f"{r['iae']:.4g} ({r['iae'] / sim['500']:.2f}×)")
        lines.append(f"| {name} | {sim['500']:.4g} | {sim['1000']:.4g} | " + " | ".join(cells) + " |")
    lines += ["", load_note(result), ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    def extra(ap):
        from heli_mj.argtypes import seconds

        ap.add_argument("--timing-s", type=seconds, default=None,
                        help="seconds of each timing session (default: the whole thesis_sine, 15 s)")  # fmt: skip
        ap.add_argument("--link-s", type=seconds, default=5.0, help="seconds of each link session (default 5)")
        ap.add_argument("--controllers", default="", help="comma list (default: every built-in controller)")

    return report_main(argv, __doc__.splitlines()[0], measure, render, extra)


if __name__ == "__main__":
    t0 = time.monotonic()
    code = main()
    print(f"{time.monotonic() - t0:.0f} s", file=sys.stderr)
    sys.exit(code)
