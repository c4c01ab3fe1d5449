"""``heli-mj hil``: its options and the session's set-up, outputs and summary."""

from __future__ import annotations

import argparse
import sys

from heli_mj.argtypes import milliseconds, seconds, spin
from heli_mj.cli.options import (
    RUN_FILES_TEXT,
    add_controller,
    add_fis,
    add_gains,
    add_json,
    add_out,
    add_rrd,
    add_scenario_args,
)
from heli_mj.cli.runsetup import set_up
from heli_mj.names import ESTIMATORS

HIL_FILES = ("log.csv", "timing.json")
"""What ``hil --out DIR`` holds beyond a run's files (:func:`heli_mj.rig.hil.write_outputs`)."""


def _cmd_hil(args: argparse.Namespace) -> int:
    import json

    from heli_mj.rig import link as rigio
    from heli_mj.rig.hil import HilConfig, run_hil, write_outputs

    config = HilConfig(  # its bounds, then the URL (the rig is not opened yet), before the set-up
        link_timeout=args.link_timeout,
        connect_timeout=args.connect_timeout,
        realtime=not args.no_realtime,
        cpu=args.cpu,
        spin=args.spin,
        estimator=args.estimator,
    )
    rig = rigio.open_rig(args.connect)
    rs = set_up(args, [args.controller], known=HIL_FILES)
    ctrl = rs.controller(args.controller)
    res = run_hil(rs.setup, ctrl, rig, config, duration=args.duration, live=args.live)
    if args.out:
        write_outputs(res, args.out)
    if args.rrd:
        from heli_mj.viz.recording import record_runs

        record_runs([res.run], args.rrd)
    if args.json:
        print(json.dumps(res.summary(), indent=2))
    else:
        from heli_mj.viz.report import metrics_table

        if res.run.metrics:
            print(metrics_table([res.run.summary()]))
        tm = res.timing
        p = {k: ("-" if v is None else f"{v:.3f}") for k, v in tm["period_ms"].items()}
        how = (
            " (lockstep)"
            if tm["lockstep"]
            else (
                f" ({tm['clock']}-timed): period p50 {p['p50']} ms, p99 {p['p99']} ms, max {p['max']} ms; "
                f"{tm['skipped']} of {tm['scheduled']} skipped, {tm['late']} late"
            )
        )
        print(f"{tm['ticks']} ticks at {tm['rate_hz']:g} Hz{how}")
    if res.message:
        print(f"heli-mj hil: stopped: {res.message}", file=sys.stderr)
    return res.exit_code


def add_parser(sub) -> None:
    """Register ``heli-mj hil``."""
    p = sub.add_parser(
        "hil",
        help="run a controller in real time against a rig (udp://, serial://, quanser://)",
        description="Run a controller in real time against a rig: absolute deadlines on a monotonic clock, "
        "missed periods skipped and counted, 0 V on every way out. Exit 0 completed, 2 bad input or the "
        "user's controller raised or exited, 4 left the envelope, "
        "5 link lost, 6 the rig's watchdog tripped, 7 non-finite controller output, 130 SIGINT, 143 SIGTERM.",
    )
    p.add_argument(
        "--connect", required=True, metavar="URL", help="udp://HOST:PORT, serial:///dev/X?baud=N or quanser://BOARD/ID"
    )
    add_scenario_args(p)
    add_controller(p)
    add_gains(p)
    add_fis(p)
    p.add_argument("--duration", type=seconds, default=None, metavar="S", help="run S s (default: the scenario's)")
    p.add_argument(
        "--link-timeout",
        type=milliseconds,
        default=0.05,
        metavar="MS",
        help="stop when no fresh measurement came for MS ms (default 50)",
    )
    p.add_argument(
        "--connect-timeout",
        type=seconds,
        default=5.0,
        metavar="S",
        help="wait S s for the first measurement (default 5)",
    )
    p.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default=None,
        help="rate estimator (default: the scenario's; derivative when the rig sends no rates)",
    )
    p.add_argument("--no-realtime", action="store_true", help="do not ask for SCHED_FIFO and mlockall")
    p.add_argument("--cpu", type=int, default=None, help="pin the loop to this CPU")
    p.add_argument(
        "--spin",
        type=spin,
        default=None,
        metavar="MS|all",
        help="spin the last MS ms of each wait rather than sleep (default 0.1); all: the whole wait, one core kept "
        "busy, which holds 1 kHz without SCHED_FIFO",
    )
    add_out(p, f"log.csv (rig-log format), timing.json and a run's files ({RUN_FILES_TEXT})")
    add_json(p, "the metrics with timing, latency and stop")
    add_rrd(p, "the session")
    p.add_argument(
        "--live",
        nargs="?",
        const="serve",
        metavar="URL",
        help="stream the session to rerun while it runs: alone, serve it here (gRPC, port 9876; serve:PORT another) "
        "for `rerun --connect`; or a rerun+http://HOST:PORT/proxy URL to send it to",
    )
    p.set_defaults(func=_cmd_hil)
