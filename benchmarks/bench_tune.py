"""Wall time of PSO tuning at the thesis' size (50 particles × 200 iterations on thesis_sine, 15 s at 1 kHz).

    python benchmarks/bench_tune.py --suite --out benchmarks/tune.json --md benchmarks/tune.md
    python benchmarks/bench_tune.py --render benchmarks/tune.json --md benchmarks/tune.md
    python benchmarks/bench_tune.py [--controller fsmc] [--plant thrust] [--particles 50] [--iters 200]
                                    [--threads 2] [--no-early-stop] [--keep DIR] [--out FILE.json]

Runs ``heli_mj.tuning.core.tune`` and reports the wall time, the environment-
steps simulated and those full evaluations would have cost (early stopping),
µs per simulated environment-step and its ratio to MuJoCo's floor at the same
N (= particles) and thread count, ``Batch(model, nsim=N, nthread=k).step``,
measured in the same process just before (the analytic twin is divided by the
thrust model's floor: it stands for it). ``--suite`` runs the three runs of
``benchmarks/tune.md`` one after the other (fsmc on the MuJoCo thrust plant
on two threads, on the ``analytic-thrust`` twin on one and on two) and
compares each result with the gains of ``docs/tuned/fsmc/best_gains.json``,
an earlier full-evaluation run. Not a test.
"""

from __future__ import annotations

import datetime
import json
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

from _report import GOAL_MACHINE_FLOOR_US, GOALS, emit, load_note, write_result  # noqa: E402
from bench_closed_loop import floor_us  # noqa: E402

from heli_mj.cli.parser import Parser  # noqa: E402
from heli_mj.sim.plant import ANALYTIC_PLANTS, PLANTS  # noqa: E402
from heli_mj.tuning.core import TuneConfig, tune  # noqa: E402

REFERENCE = Path(__file__).resolve().parent.parent / "docs" / "tuned" / "fsmc" / "best_gains.json"
SUITE = (("fsmc", "thrust", 2), ("fsmc", "analytic-thrust", 1), ("fsmc", "analytic-thrust", 2))
COMMAND = "python benchmarks/bench_tune.py --suite --out benchmarks/tune.json --md benchmarks/tune.md"


def one(controller: str, plant: str, threads: int, particles: int = 50, iters: int = 200, early_stop: bool = True,
        keep: str | None = None) -> dict:  # fmt: skip
    cfg = TuneConfig(
        controller=controller,
        scenario="thesis_sine",
        plant=plant,
        particles=particles,
        iters=iters,
        seed=0,
        nthread=threads,
        early_stop=early_stop,
    )
    mode = "thrust" if plant in ANALYTIC_PLANTS else plant
    floor = min(floor_us(mode, particles, threads, 3000) for _ in range(3))
    if keep:
        r = tune(cfg, keep, progress=True)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            r = tune(cfg, tmp, progress=True)
    per = r.elapsed / r.env_steps * 1e6
    return {
        "controller": controller,
        "plant": plant,
        "particles": particles,
        "iters": iters,
        "threads": threads,
        "early_stop": cfg.early_stop,
        "env_steps": r.env_steps,
        "env_steps_full": r.env_steps_full,
        "saved": 1 - r.env_steps / r.env_steps_full,
        "wall_s": r.elapsed,
        "us_per_env_step": per,
        "floor_us_per_env_step": floor,
        "ratio_to_floor": per / floor,
        "floor": f"Batch(nsim={particles}, nthread={threads}).step of the {mode} model, same process",
        "best_cost": r.best_cost,
        "cost_on_thrust": r.thrust_cost,
        "best_gains": r.gains.as_dict(),
    }


def _wall(s: float) -> str:
    return f"{s / 60:.1f} min" if s >= 120 else f"{s:.1f} s"


def render(result: dict) -> str:
    rows = result["rows"]
    ref = result.get("reference")
    lines = [
        "# PSO at the thesis' size",
        "",
        f"`{COMMAND}`, {result['date']}, {result['cpus']} CPUs, the runs one after the other.",
        "",
        "50 particles × 200 iterations on `thesis_sine` (15 s at 1 kHz), the fuzzy SMC with the bounds of",
        "Table 5-4, IAE, seed 0: 1.5·10⁸ closed-loop environment-steps if every particle ran to the end.",
        "Early stopping is on: a particle's rollout stops once its running IAE reaches its personal best,",
        "which changes no decision of the swarm. The floor is MuJoCo's `Batch(nsim=50, nthread=k).step`",
        "of the thrust model, measured in the same process just before each run; the twin's rows are",
        "divided by it too (the twin stands for that plant). Twin rows include the re-evaluation of the",
        "best gains on the MuJoCo thrust plant.",
        "",
        "| plant | threads | env-steps simulated (of full) | wall | µs per simulated env-step (× floor) "
        "| best IAE [rad·s] | same gains as the reference |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        same = "—" if ref is None else ("yes" if r["best_gains"] == ref["gains"] and r["best_cost"] == ref["best_cost"]
                                        else "**no**")  # fmt: skip
        lines.append(
            f"| {r['plant']} | {r['threads']} | {r['env_steps']:.3g} of {r['env_steps_full']:.3g} "
            f"({100 * (1 - r['saved']):.0f} %) | {_wall(r['wall_s'])} | {r['us_per_env_step']:.2f} "
            f"({r['ratio_to_floor']:.2f}×) | {r['best_cost']:.10f} | {same} |"
        )
    lines += [""]
    if ref is not None:
        lines += [
            "The reference is [`docs/tuned/fsmc/best_gains.json`](../docs/tuned/fsmc/best_gains.json), a run",
            f"with full evaluations (no early stopping) of an earlier version: best IAE {ref['best_cost']!r};",
            "\"yes\" means every gain and the best cost are equal to the last digit.",
            "",
        ]
    for r in rows:
        if r.get("cost_on_thrust") is not None:
            lines.append(
                f"* {r['plant']}, {r['threads']} thread(s): the best gains give IAE {r['cost_on_thrust']:.10f} on "
                f"the MuJoCo thrust plant (twin: {r['best_cost']:.10f})."
            )
        elif r["plant"] not in ANALYTIC_PLANTS:
            physics = r["env_steps"] * r["floor_us_per_env_step"] * 1e-6
            lines.append(
                f"* {r['plant']}, {r['threads']} thread(s): the physics alone of the {r['env_steps']:.3g} steps "
                f"simulated costs {_wall(physics)} at the floor. The project's goal "
                f"({GOALS['pso_mujoco_min']:g} min) was set on a machine whose floor was {GOAL_MACHINE_FLOOR_US} "
                f"µs per step (N = 50, two threads); at this ratio that floor gives "
                f"{_wall(r['env_steps'] * GOAL_MACHINE_FLOOR_US * 1e-6 * r['ratio_to_floor'])}."
            )
    lines += [
        "",
        load_note(result),
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    from heli_mj.argtypes import positive_int

    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", action="store_true", help="the three runs of benchmarks/tune.md")
    ap.add_argument("--render", metavar="JSON", help="only write the Markdown again from a --suite result")
    ap.add_argument("--md", help="with --suite or --render: write the Markdown report here")
    ap.add_argument("--iters", type=positive_int, default=200)
    ap.add_argument("--particles", type=positive_int, default=50)
    ap.add_argument("--controller", default="fsmc")
    ap.add_argument("--plant", default="thrust", choices=PLANTS)
    ap.add_argument("--threads", type=positive_int, default=2)
    ap.add_argument("--no-early-stop", action="store_true")
    ap.add_argument("--out", help="write the figures as JSON here")
    ap.add_argument("--keep", metavar="DIR", help="keep the tuning results (best_gains.json, history.csv, …) here")
    args = ap.parse_args(argv)
    if args.md and not (args.render or args.suite):
        ap.error("--md writes the report of --suite or --render; a single run prints one line")
    if args.render or args.suite:
        if args.render:
            with open(args.render, encoding="utf-8") as f:
                result = json.load(f)
        else:
            load_before = os.getloadavg()
            rows = [one(c, p, k) for c, p, k in SUITE]
            with open(REFERENCE, encoding="utf-8") as f:
                reference = json.load(f)
            result = {
                "date": datetime.date.today().isoformat(),
                "cpus": os.cpu_count(),
                "rows": rows,
                "reference": {"gains": reference["gains"], "best_cost": reference["best_cost"]},
                "load_average_before_after": [load_before, os.getloadavg()],
            }
            if args.out:
                write_result(args.out, result)
        emit(result, render, args.md)
        return 0
    row = one(args.controller, args.plant, args.threads, args.particles, args.iters, not args.no_early_stop,
              args.keep)  # fmt: skip
    print(
        f"{row['controller']} on {row['plant']}, {row['particles']} × {row['iters']}, {row['threads']} thread(s), "
        f"early stop {'on' if row['early_stop'] else 'off'}: {row['env_steps']:.3g} env-steps of "
        f"{row['env_steps_full']:.3g}, {_wall(row['wall_s'])}, {row['us_per_env_step']:.2f} µs per env-step "
        f"({row['ratio_to_floor']:.2f}× the floor); best cost {row['best_cost']:.10g}"
    )
    if row["cost_on_thrust"] is not None:
        print(f"the best gains on the MuJoCo thrust plant: {row['cost_on_thrust']:.10g}")
    if args.out:
        write_result(args.out, row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
