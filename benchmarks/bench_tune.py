"""Wall time of the thesis-size PSO tuning (50 particles × 200 iterations, 15 s at 1 kHz).

    python benchmarks/bench_tune.py [--iters N] [--plant thrust|ideal|analytic] [--threads K] [--out FILE.json]

1.5·10⁸ environment-steps at the thesis size. With ``--iters N < 200`` it
measures N iterations and also prints the projection to 200 (the cost per
iteration is constant: one batched run of the whole swarm). Prints a Markdown
table with µs per environment-step and the ratio to MuJoCo's raw mj_step floor
measured in the same process. Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

from bench_closed_loop import floor_us  # noqa: E402

from heli_mj.io import atomic_write_text  # noqa: E402
from heli_mj.plant import PLANTS  # noqa: E402
from heli_mj.tuning.core import TuneConfig, tune  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=200)
    ap.add_argument("--particles", type=int, default=50)
    ap.add_argument("--controller", default="fsmc")
    ap.add_argument("--plant", default="thrust", choices=PLANTS)
    ap.add_argument("--threads", type=int, default=0)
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
    )
    floor = floor_us("ideal" if args.plant == "analytic" else args.plant)
    if args.keep:
        r = tune(cfg, args.keep, progress=True)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            r = tune(cfg, tmp, progress=True)
    per = r.elapsed / r.env_steps * 1e6
    full_steps = args.particles * 200 * 15000
    proj = per * full_steps / 1e6
    row = {
        "controller": args.controller,
        "plant": args.plant,
        "particles": args.particles,
        "iters_measured": args.iters,
        "threads": args.threads or os.cpu_count(),
        "env_steps": r.env_steps,
        "wall_s": r.elapsed,
        "us_per_env_step": per,
        "floor_us_per_step": floor,
        "ratio_to_floor": per / floor,
        "projected_wall_s_thesis_size": proj,
        "best_cost": r.best_cost,
    }
    head = ["controller", "plant", "particles × iters measured", "env-steps", "wall [s]", "µs/env-step (× floor)"]
    print("| " + " | ".join(head + ["50 × 200 [min]"]) + " |")
    print("|---|---|---|---|---|---|---|")
    kind = "measured" if args.iters == 200 and args.particles == 50 else "projected"
    print(
        f"| {args.controller} | {args.plant} | {args.particles} × {args.iters} | {r.env_steps:.3g} | {r.elapsed:.1f} | "
        f"{per:.2f} ({per / floor:.2f}×) | {proj / 60:.1f} ({kind}) |"
    )
    if args.out:
        atomic_write_text(Path(args.out), json.dumps(row, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
