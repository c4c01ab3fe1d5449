"""``heli-mj predict``: its options, and the predictions' table, JSON and figure."""

from __future__ import annotations

import argparse
import json

from heli_mj.argtypes import encoder_counts, positive_int, seed, threads
from heli_mj.errors import InputError
from heli_mj.sysid.predict import WINDOW, predict, predictions_json, predictions_table, write_figure

PREDICT_FILES = ("predict.json", "predict.png", "closed_loop.png")
"""What ``predict --out DIR`` writes (``closed_loop.png`` with ``--controller``)."""


def _cmd_predict(args: argparse.Namespace) -> int:
    from heli_mj.io import atomic_write_json, check_result_folder, check_target, result_folder
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.logs import check_distinct, read_log

    if args.out:
        check_target(args.out, "--out", folder=True)  # before any work
        check_result_folder(args.out, "--out", lambda p: p.name in PREDICT_FILES)
    check_distinct(args.logs)
    mjcf = args.mjcf if args.mjcf is not None else (None if args.rig in (None, "thesis") else rig_mjcf(args.rig))
    if args.controller is None and any(v is not None for v in (args.gains, args.encoder_counts, args.ensemble,
                                                                   args.seed)):
        raise InputError("--gains, --encoder-counts, --ensemble and --seed apply to a closed-loop prediction: give "
                         "--controller")  # fmt: skip
    if args.seed is not None and (args.ensemble or 1) == 1:
        raise InputError(f"--seed {args.seed} draws the starts of an ensemble: give --ensemble M with M > 1 (one run "
                         "starts at the log's first state and draws nothing)")  # fmt: skip
    gains = None
    if args.controller is not None:
        from heli_mj import controllers

        controllers.get(args.controller)  # an unknown controller before any work
        if args.gains is not None:
            gains = controllers.load_gains(args.controller, args.gains)
    counts = args.encoder_counts
    logs = [read_log(p) for p in args.logs]
    loops = []
    if args.controller is not None:
        from heli_mj.sysid import closed_loop as cl

        members, seed_ = args.ensemble or 1, args.seed or 0
        for lg in logs:  # every log before the first simulation
            try:
                cl.check_ensemble(members, seed_, cl.loop_counts(lg, counts))
            except InputError as e:
                raise InputError(f"{lg.source}: --ensemble {members}: {e}") from None
            cl.closed_loop_plan(lg, args.controller, mjcf=mjcf, gains=gains, encoder_counts=counts,
                                ensemble=members, seed=seed_)  # the log, controller, memory  # fmt: skip
        loops = [cl.predict_closed_loop(lg, args.controller, mjcf=mjcf, gains=gains, encoder_counts=counts,
                                        ensemble=members, seed=seed_, nthread=args.threads) for lg in logs]  # fmt: skip
    preds = predict(logs, mjcf=mjcf, plant=args.plant, window=args.window, nthread=args.threads)
    body = predictions_json(preds)
    for entry, loop in zip(body["logs"], loops):
        entry["closed_loop"] = loop.as_dict()
    if args.out:
        with result_folder(args.out) as out:  # whole, or the earlier result stays
            atomic_write_json(out / "predict.json", body)
            write_figure(preds, out / "predict.png")
            if loops:
                from heli_mj.sysid.closed_loop import write_closed_loop_figure

                write_closed_loop_figure(loops, out / "closed_loop.png")
    if args.json:
        print(json.dumps(body, indent=2))
    else:
        print(predictions_table(preds))
        if loops:
            from heli_mj.sysid.closed_loop import closed_loop_table

            print()
            print(closed_loop_table(loops))
        if args.out:
            print(f"results written to {args.out}")
    return 0


def add_parser(sub) -> None:
    """Add ``heli-mj predict`` to the CLI's subcommands."""
    p = sub.add_parser(
        "predict",
        help="how well a model predicts rig logs: window and free-run RMS per axis (MATLAB's compare)",
        description="Replay each log's volts through a model: RMS error of predictions over windows of S s "
        "started from the measured state, and of a free run from the first state, per axis in rad. A log's "
        "filter (log.toml sensors.filter) is applied to the model's angles. With --controller, also the closed "
        "loop: the controller against the model with the log's reference, its trajectory and IAE against the "
        "rig's, and the controller's volts on the logged measurements against the logged volts (replay). See "
        "docs/identification.md.",
    )
    p.add_argument("logs", nargs="+", metavar="LOG", help="rig logs, as identify reads them (CSV, .mat, log.toml, "
                   "a heli-mj run)")  # fmt: skip
    model = p.add_mutually_exclusive_group()
    model.add_argument("--mjcf", metavar="FILE.xml", default=None, help="the model (e.g. identify's output)")
    model.add_argument("--rig", choices=("thesis", "aero"), default=None,
                       help="a shipped member's model (default thesis: heli2dof.xml; aero: the Quanser Aero)")
    p.add_argument("--plant", choices=("thrust", "ideal"), default="thrust", help="MJCF mode (default thrust)")
    p.add_argument("--window", type=float, default=WINDOW, metavar="S", help=f"window length, s (default {WINDOW:g})")
    p.add_argument("--threads", type=threads, default=2, help="MuJoCo batch threads (default 2)")
    p.add_argument("--json", action="store_true", help='print {"logs": [...]} instead of the table')
    p.add_argument("--out", metavar="DIR", help="write predict.json and predict.png (measured vs predicted; with "
                   "--controller also closed_loop.png) here: the folder is replaced whole")  # fmt: skip
    p.add_argument("--controller", metavar="NAME|FILE.py:Class", default=None,
                   help="closed-loop prediction: run this controller against the model from each log's first state, "
                   "with the log's reference, filter and encoders, and compare with the rig (each log needs "
                   "theta_ref, phi_ref and a [sensors] filter; docs/identification.md)")  # fmt: skip
    p.add_argument("--gains", metavar="FILE", default=None, help="the controller's gains (JSON; default its own)")
    p.add_argument("--encoder-counts", metavar="N[,M]", type=encoder_counts, default=None,
                   help="with --controller: the rig's encoder counts per revolution, pitch,yaw (e.g. 2048,4096), in "
                   "place of the log's; 0: not quantised")  # fmt: skip
    p.add_argument("--ensemble", metavar="M", type=positive_int, default=None,
                   help="with --controller: run M start states, the log's first and M − 1 within half an encoder "
                   "count of it, and give the figures over all of them with their spread (default 1; a loop "
                   "that switches or hunts at rest is chaotic: docs/identification.md)")  # fmt: skip
    p.add_argument("--seed", metavar="S", type=seed, default=None,
                   help="with --ensemble M > 1: the seed of the members' starts (default 0)")
    p.set_defaults(func=_cmd_predict)
