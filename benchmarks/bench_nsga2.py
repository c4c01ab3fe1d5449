"""Wall time of NSGA-II tuning: 50 × 100 on thesis_sine (15 s at 1 kHz), on the analytic-thrust twin, 2 threads.

    python benchmarks/bench_nsga2.py [--controller fsmc] [--particles 50] [--iters 100] [--threads 2]
                                     [--thrust-generations 2] [--keep DIR] [--out benchmarks/nsga2.json]
                                     [--md benchmarks/nsga2.md]

Runs ``heli-mj tune --optimizer nsga2 --objectives iae,tv`` through
``heli_mj.tuning.core.tune`` on the ``analytic-thrust`` twin (the fused
compiled loop, the population split over ``--threads`` threads) and reports
its wall time, environment-steps and µs per environment-step (NSGA-II runs
every candidate to the end: no early stopping). Then it times
``--thrust-generations`` generations' worth of evaluations (a population of
random gains each) on the MuJoCo thrust plant (``mujoco.batch`` on the same
threads) beside MuJoCo's floor at that N and thread count,
``Batch(nsim=N, nthread=k).step``, and extrapolates the whole run there.
The machine's load average is recorded: on a shared machine the figures are
provisional. Not a test.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

from _report import loaded, write_result  # noqa: E402
from bench_closed_loop import floor_us  # noqa: E402

from heli_mj.cli.parser import Parser  # noqa: E402
from heli_mj.io import atomic_write_text  # noqa: E402
from heli_mj.tuning.core import TuneConfig, evaluate_objectives, on_thrust, tune  # noqa: E402


def thrust_generation_s(cfg: TuneConfig, generations: int) -> tuple[float, int]:
    """Seconds per generation of ``cfg``'s population on the MuJoCo thrust plant, and env-steps per generation."""
    thrust = on_thrust(cfg)
    lo, hi = np.array(cfg.bounds).T
    rng = np.random.default_rng(0)
    times, steps = [], 0
    for _ in range(generations):
        X = rng.uniform(lo, hi, (cfg.particles, lo.size))
        t0 = time.perf_counter()
        _, _, steps = evaluate_objectives(thrust, X)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), steps


def main(argv=None) -> int:
    from heli_mj.argtypes import positive_int

    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="fsmc")
    ap.add_argument("--particles", type=positive_int, default=50)
    ap.add_argument("--iters", type=positive_int, default=100)
    ap.add_argument("--threads", type=positive_int, default=2)
    ap.add_argument("--thrust-generations", type=positive_int, default=2, help="generations timed on MuJoCo thrust")
    ap.add_argument("--keep", metavar="DIR", help="keep the run's folder (pareto.csv, …) here")
    ap.add_argument("--out", help="write the figures as JSON here")
    ap.add_argument("--md", help="write the Markdown page here")
    ap.add_argument("--from-json", metavar="FILE", help="only write --md from the figures of an earlier --out")
    args = ap.parse_args(argv)
    if args.from_json:
        import json

        row = json.loads(Path(args.from_json).read_text())
        atomic_write_text(args.md, page(row, bench_table(row)))
        return 0
    cfg = TuneConfig(
        controller=args.controller,
        scenario="thesis_sine",
        plant="analytic-thrust",
        optimizer="nsga2",
        objectives=("iae", "tv"),
        particles=args.particles,
        iters=args.iters,
        seed=0,
        nthread=args.threads,
    )
    load0 = os.getloadavg()
    if args.keep:
        r = tune(cfg, args.keep, progress=True)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            r = tune(cfg, tmp, progress=True)
    gen_s, gen_steps = thrust_generation_s(cfg, args.thrust_generations)
    floor = min(floor_us("thrust", args.particles, args.threads, 3000) for _ in range(3))
    load1 = os.getloadavg()
    knee = r.point(r.knee)
    row = {
        "controller": args.controller,
        "scenario": "thesis_sine",
        "plant": "analytic-thrust",
        "objectives": list(cfg.objectives),
        "population": args.particles,
        "generations": args.iters,
        "threads": args.threads,
        "env_steps": r.env_steps,
        "wall_s": r.elapsed,
        "us_per_env_step": r.elapsed / r.env_steps * 1e6,
        "front_size": len(r.X),
        "knee": knee,
        "thrust_generation_s": gen_s,
        "thrust_us_per_env_step": gen_s / gen_steps * 1e6,
        "thrust_floor_us_per_env_step": floor,
        "thrust_run_estimate_s": gen_s * args.iters,
        "floor": f"Batch(nsim={args.particles}, nthread={args.threads}).step, same process",
        "load_average_before": load0,
        "load_average_after": load1,
        "cpus": os.cpu_count(),
        "config": {k: v for k, v in dataclasses.asdict(cfg).items() if k in ("seed", "bounds")},
    }
    table = bench_table(row)
    print(table)
    if args.out:
        write_result(args.out, row)
    if args.md:
        atomic_write_text(args.md, page(row, table))
    return 0


def bench_table(row: dict) -> str:
    head = ["controller", "plant", "population × generations", "threads", "env-steps", "wall [s]",
            "µs/env-step", "front points"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines.append(
        f"| {row['controller']} | analytic-thrust (twin) | {row['population']} × {row['generations']} | "
        f"{row['threads']} | {row['env_steps']:.3g} | {row['wall_s']:.1f} | {row['us_per_env_step']:.2f} | "
        f"{row['front_size']} |"
    )
    lines.append(
        f"| {row['controller']} | thrust (MuJoCo), {row['population']} per generation | 1 generation | "
        f"{row['threads']} | {row['env_steps'] / row['generations']:.3g} | {row['thrust_generation_s']:.1f} | "
        f"{row['thrust_us_per_env_step']:.2f} (floor {row['thrust_floor_us_per_env_step']:.2f}) | — |"
    )
    return "\n".join(lines)


def page(row: dict, table: str) -> str:
    k = row["knee"]
    gains = ", ".join(f"{v:.4g}" for v in k["gains"].values())
    obj = ", ".join(f"{n} {v:.4g}" for n, v in k["objectives"].items())
    thrust = ", ".join(f"{n} {v:.4g}" for n, v in k.get("objectives_on_thrust", {}).items())
    la0 = ", ".join(f"{v:.1f}" for v in row["load_average_before"])
    la1 = ", ".join(f"{v:.1f}" for v in row["load_average_after"])
    if loaded(row["load_average_before"][0], row["cpus"]):
        load_note = (f"**Provisional figures.** Other jobs shared the machine: load average {la0} (1, 5, 15 min) "
                     f"before the run and {la1} after it, on {row['cpus']} cores.")  # fmt: skip
    else:
        load_note = f"Load average (1, 5, 15 min) {la0} before the run and {la1} after it, on {row['cpus']} cores."
    return f"""# NSGA-II at 50 × 100

`heli-mj tune --optimizer nsga2 --objectives iae,tv` with a population of {row["population"]} for
{row["generations"]} generations on `thesis_sine` (15 s at 1 kHz), the `{row["controller"]}` controller, the bounds of
its table, seed 0: {row["env_steps"]:.3g} closed-loop environment-steps, every candidate to the end (NSGA-II has no
early stopping: non-dominated sorting compares every objective of every candidate). Tuned on the
`analytic-thrust` twin, {row["threads"]} threads on this {row["cpus"]}-core machine; the front is then re-evaluated on
the MuJoCo thrust plant, as `heli-mj tune --plant analytic-thrust` does.

```sh
python benchmarks/bench_nsga2.py --out benchmarks/nsga2.json --md benchmarks/nsga2.md
```

{table}

* {load_note}
* **On the twin: {row["wall_s"]:.0f} s** for the {row["generations"]} generations
  ({row["us_per_env_step"]:.2f} µs per env-step, {row["us_per_env_step"] / row["thrust_floor_us_per_env_step"]:.3f}×
  the MuJoCo floor measured in the same process, a figure the load affects less than the wall time). The
  re-evaluation of the front ({row["front_size"]} points) and of the thesis' and PSO-tuned gains on MuJoCo thrust
  comes after it.
* **On the MuJoCo thrust plant, one generation** (a population of {row["population"]} for 15 s) costs
  {row["thrust_generation_s"]:.1f} s, {row["thrust_us_per_env_step"]:.2f} µs per env-step against the floor of
  {row["thrust_floor_us_per_env_step"]:.2f} µs (`mujoco.batch` at the same N and thread count): the whole
  run there would take about {row["thrust_run_estimate_s"] / 60:.0f} min.
* The knee (`knee_gains.json`): gains [{gains}]; {obj} on the twin; {thrust} on MuJoCo thrust.
"""


if __name__ == "__main__":
    sys.exit(main())
