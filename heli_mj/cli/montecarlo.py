"""``heli-mj montecarlo``: one controller against many perturbed plants, and the campaign's summary."""

from __future__ import annotations

import argparse
import contextlib

from heli_mj.argtypes import positive_int, seed, threads
from heli_mj.cli.options import add_gains, add_json, add_out, add_rrd, add_run_args
from heli_mj.cli.runsetup import dask_session, set_up


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from heli_mj.apps import montecarlo as mc

    rs = set_up(args, [args.controller], out="folder")
    config = mc.CampaignConfig(
        controller=args.controller,
        scenario=rs.setup,
        n=args.n,
        spread=args.spread,
        seed=args.seed,
        chunk=args.chunk,
        gains=rs.gains[args.controller],
        nthread=args.threads,
        fis=rs.fis,
    )
    mc.check_campaign_memory(config)  # before connecting to a cluster
    from heli_mj.io import folder_lock

    with folder_lock(args.out, "--out") if args.out else contextlib.nullcontext(), dask_session(args.dask) as client:
        ckpt = Path(args.out) / "chunks" if args.out else None
        result = mc.run_campaign(config, client, checkpoint_dir=ckpt)
        summary = result.summary()
        if args.out:
            result.save(args.out)
    if args.rrd:
        from heli_mj.viz.recording import record_runs

        record_runs(mc.rerun_envs(config, result.worst(args.worst)), args.rrd)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{config.controller} on {summary['n']} plants perturbed by ±{100 * config.spread:g} % (seed {config.seed})")
    print(f"failed: {summary['failed']} ({100 * summary['failure_rate']:.1f} %)")
    head = "metric      " + "".join(f"{'p' + str(p):>10}" for p in mc.PERCENTILES) + f"{'mean':>10}{'max':>10}"
    print(head)
    from heli_mj.sim.metrics import METRICS

    for name in ("iae", "tv"):
        unit = METRICS[name].unit
        row = summary[name]
        if row is None:
            print(f"{name:<12}(no healthy environment)")
            continue
        cells = "".join(f"{row['p' + str(p)]:>10.4g}" for p in mc.PERCENTILES)
        print(f"{name + ' [' + unit + ']':<12}{cells}{row['mean']:>10.4g}{row['max']:>10.4g}")
    if args.out:
        print(f"results written to {args.out}")
    return 0


def add_parser(sub) -> None:
    """Register ``heli-mj montecarlo``."""
    p = sub.add_parser(
        "montecarlo",
        help="robustness campaign: one controller against many perturbed plants",
        description="Perturb the plant's parameters (m, l_cm, Jp, Jy, Bp, By, Kpp, Kyy, Kpy, Kyp) uniformly by "
        "±spread around Table 5-1 while the controller keeps its nominal model; report percentiles of IAE and "
        "chattering index and the failure rate.",
    )
    add_run_args(p)
    p.add_argument("--n", type=positive_int, default=1000, help="number of plants (default 1000)")
    p.add_argument("--spread", type=float, default=0.2, help="relative perturbation half-width (default 0.2)")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--chunk", type=positive_int, default=250, help="environments per batched run / Dask task")
    add_gains(p)
    p.add_argument("--threads", type=threads, default=1, help="MuJoCo threads per chunk (default 1)")
    p.add_argument("--dask", metavar="ADDRESS", help="run the chunks on a Dask cluster ('local': a LocalCluster here)")
    add_out(
        p,
        "campaign.json, environments.csv and histogram.png",
        "; finished chunks are kept in DIR/chunks, so running the same command again after a crash only computes "
        "the missing ones",
    )
    add_rrd(p, "the worst environments")
    p.add_argument("--worst", type=positive_int, default=3, help="how many worst environments to record")
    add_json(p, "the campaign's summary")
    p.set_defaults(func=_cmd_montecarlo)
