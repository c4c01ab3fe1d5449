"""Wall time of PSO tuning at the thesis' size (50 particles × 200 iterations on thesis_sine, 15 s at 1 kHz).

    python benchmarks/bench_tune.py [--controller fsmc] [--plant thrust] [--particles 50] [--iters 200]
                                    [--threads 2] [--no-early-stop] [--keep DIR] [--out FILE.json]

Runs ``heli_mj.tuning.core.tune`` and reports the wall time, the environment-
steps simulated and those full evaluations would have cost (early stopping),
µs per simulated environment-step and its ratio to MuJoCo's floor at the same
N (= particles) and thread count, ``Batch(model, nsim=N, nthread=k).step``,
measured in the same process just before. Not a test.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))

from bench_closed_loop import floor_us  # noqa: E402

from heli_mj.io import atomic_write_json  # noqa: E402
from heli_mj.plant import ANALYTIC_PLANTS, PLANTS  # noqa: E402
from heli_mj.tuning.core import TuneConfig, tune  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=200)
    ap.add_argument("--particles", type=int, default=50)
    ap.add_argument("--controller", default="fsmc")
    ap.add_argument("--plant", default="thrust", choices=PLANTS)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-early-stop", action="store_true")
    ap.add_argument("--out", help="write the figures as JSON here")
    ap.add_argument("--keep", metavar="DIR", help="keep the tuning results (best_gains.json, history.csv, …) here")
    args = ap.parse_args(argv)
    cfg = TuneConfig(
        controller=args.controller,
        scenario="thesis_sine",
        plant=args.plant,
        particles=args.particles,
        iters=args.iters,
        seed=0,
        nthread=args.threads,
        early_stop=not args.no_early_stop,
    )
    mode = "thrust" if args.plant in ANALYTIC_PLANTS else args.plant
    floor = min(floor_us(mode, args.particles, args.threads, 3000) for _ in range(3))
    if args.keep:
        r = tune(cfg, args.keep, progress=True)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            r = tune(cfg, tmp, progress=True)
    per = r.elapsed / r.env_steps * 1e6
    row = {
        "controller": args.controller,
        "plant": args.plant,
        "particles": args.particles,
        "iters": args.iters,
        "threads": args.threads,
        "early_stop": cfg.early_stop,
        "env_steps": r.env_steps,
        "env_steps_full": r.env_steps_full,
        "saved": 1 - r.env_steps / r.env_steps_full,
        "wall_s": r.elapsed,
        "us_per_env_step": per,
        "floor_us_per_env_step": floor,
        "ratio_to_floor": per / floor,
        "floor": f"Batch(nsim={args.particles}, nthread={args.threads}).step, same process",
        "best_cost": r.best_cost,
        "cost_on_thrust": r.thrust_cost,
        "best_gains": r.gains.as_dict(),
    }
    head = ["controller", "plant", "particles × iters", "threads", "early stop", "env-steps (of full)", "wall [min]",
            "µs/env-step (× floor)"]  # fmt: skip
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    print(
        f"| {args.controller} | {args.plant} | {args.particles} × {args.iters} | {args.threads} | "
        f"{'on' if cfg.early_stop else 'off'} | {r.env_steps:.3g} ({100 * r.env_steps / r.env_steps_full:.0f} %) | "
        f"{r.elapsed / 60:.2f} | {per:.2f} ({per / floor:.2f}×) |"
    )
    print(f"best cost {r.best_cost:.6g}, gains {r.gains.as_dict()}")
    if r.thrust_cost is not None:
        print(f"the best gains on the MuJoCo thrust plant: {r.thrust_cost:.10g} (twin: {r.best_cost:.10g})")
    if args.out:
        atomic_write_json(args.out, row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
