"""Closed-loop cost per environment-step, beside MuJoCo's raw mj_step floor.

    python benchmarks/bench_closed_loop.py [--out FILE.json] [--quick]

For each controller, plant (thrust, ideal, analytic) and N in (1, 50, 500) it
times ``heli_mj.runner.run`` on the thesis trajectory and divides by
N × physics steps. The floor is ``mujoco.rollout`` stepping the same compiled
model in C (one thread, no Python per step), measured in the same process.
Prints a Markdown table (µs per environment-step and the ratio to the floor)
and writes JSON. Not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from heli_mj import controllers, load_model, runner
from heli_mj import scenario as S
from heli_mj.io import atomic_write_text
from heli_mj.mjcf import MODES
from heli_mj.plant import PLANTS

NS = (1, 50, 500)


def floor_us(mode: str, nstep: int = 20000, repeats: int = 5) -> float:
    """Median µs per mj_step of the model in a C loop (mujoco.rollout, one thread)."""
    model = load_model(mode)
    data = mujoco.MjData(model)
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0 = np.zeros((1, nstate))
    mujoco.mj_getState(model, data, state0[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.tile([12.0, 3.0], (1, nstep, 1))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        rollout.rollout(model, data, state0, ctrl)
        times.append((time.perf_counter() - t0) / nstep * 1e6)
    return float(np.median(times))


def closed_loop_us(name: str, plant: str, n: int, ticks: int, repeats: int) -> float:
    sc = S.load("thesis_sine").replace(duration=ticks / 1000.0)
    times = []
    for _ in range(repeats):
        ctrl = controllers.make_controller(name)
        t0 = time.perf_counter()
        runner.run(sc, ctrl, n=n, plant=plant)
        times.append((time.perf_counter() - t0) / (n * sc.n_ticks * sc.substeps) * 1e6)
    return float(np.median(times))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the results as JSON here")
    ap.add_argument("--quick", action="store_true", help="fewer ticks and repeats (a smoke run)")
    args = ap.parse_args(argv)
    ticks = {1: 2000, 50: 1000, 500: 300} if not args.quick else {1: 200, 50: 100, 500: 20}
    repeats = 1 if args.quick else 3
    floors = {mode: floor_us(mode, repeats=1 if args.quick else 5) for mode in MODES}
    rows = []
    for name in controllers.NAMES:
        for plant in PLANTS:
            for n in NS:
                us = closed_loop_us(name, plant, n, ticks[n], repeats)
                floor = floors["ideal" if plant == "analytic" else plant]
                rows.append(
                    {"controller": name, "plant": plant, "n": n, "us_per_env_step": us, "ratio_to_floor": us / floor}
                )
                print(f"{name:7s} {plant:8s} N={n:<4d} {us:8.2f} µs  {us / floor:6.2f}× floor", file=sys.stderr)
    print(
        "MuJoCo floor (mujoco.rollout, RK4, dt 1 ms): " + ", ".join(f"{k} {v:.2f} µs/step" for k, v in floors.items())
    )
    print()
    print("| controller | plant | " + " | ".join(f"N={n} µs (× floor)" for n in NS) + " |")
    print("|---|---|" + "---|" * len(NS))
    for name in controllers.NAMES:
        for plant in PLANTS:
            cells = [r for r in rows if r["controller"] == name and r["plant"] == plant]
            print(
                f"| {name} | {plant} | "
                + " | ".join(f"{r['us_per_env_step']:.2f} ({r['ratio_to_floor']:.2f}×)" for r in cells)
                + " |"
            )
    body = {
        "machine": {
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "cpu": platform.processor() or platform.machine(),
        },
        "floor_us_per_step": floors,
        "rows": rows,
    }
    if args.out:
        atomic_write_text(Path(args.out), json.dumps(body, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
