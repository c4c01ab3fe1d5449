"""The fused analytic twin's own cost: µs per environment-step of ``heli_mj.twin.evaluate`` (tuning's loop).

    python benchmarks/bench_twin.py [--out benchmarks/twin.json]

For every controller with a compiled law, N = 1 and 50, one thread: a whole
``thesis_sine`` run (15 s, 1 kHz) on the ``analytic-thrust`` plant with the
running IAE and no recording or metrics, as PSO evaluates a swarm. Best of 3
after a warm-up. The goal of issue 12 is 0.15 µs per env-step on one thread.
Not a test: the numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import heli_mj
from heli_mj import controllers, twin
from heli_mj.io import atomic_write_json


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the results as JSON here")
    args = ap.parse_args(argv)
    setup = heli_mj.resolve("thesis_sine", plant="analytic-thrust")
    load_before = os.getloadavg()
    rows = []
    for name in controllers.NAMES:
        for n in (1, 50):
            twin.evaluate(setup, heli_mj.make_controller(name, scenario=setup), n, cost="iae")  # warm-up
            best = float("inf")
            for _ in range(3):
                ctrl = heli_mj.make_controller(name, scenario=setup)
                t0 = time.perf_counter()
                twin.evaluate(setup, ctrl, n, cost="iae")
                best = min(best, time.perf_counter() - t0)
            us = best / (n * setup.n_ticks * setup.substeps) * 1e6
            rows.append({"controller": name, "n": n, "threads": 1, "us_per_env_step": us})
            print(f"{name:8s} N={n:<3d} {us:.3f} µs per env-step", file=sys.stderr)
    print("| controller | N = 1 | N = 50 |\n|---|---|---|")
    for name in controllers.NAMES:
        cells = [f"{r['us_per_env_step']:.3f}" for r in rows if r["controller"] == name]
        print(f"| {name} | {' | '.join(cells)} |")
    print(f"\nµs per env-step, one thread; load average before / after: {load_before} / {os.getloadavg()}")
    if args.out:
        atomic_write_json(args.out, {"rows": rows, "load_average_before_after": [load_before, os.getloadavg()]})
    return 0


if __name__ == "__main__":
    sys.exit(main())
