"""Cost of a 49-rule two-input fuzzy system per environment-step: compiled table against the exact engine.

    python benchmarks/bench_fuzzy.py [--out FILE.json] [--quick]

For the shipped fuzzy PD system (``controllers/data/FuzzyPD.fis``: 7×7 rules,
two inputs, min/max, centroid) in both evaluation modes it times, in µs per
environment-step (both axes, so two evaluations of the system):

* ``table``: the compiled bilinear evaluation of the tabulated surface
  (:func:`heli_mj.controllers.fuzzy_pd.bilinear`), driven by a compiled loop
  over ticks as the fused closed loop drives it;
* ``law``: the whole fuzzy-PD law kernel (both axes' fuzzy values, the
  nominal inverse dynamics, clipping), driven the same way;
* ``compute_into``: the law called once per tick from Python (the runner's
  Python loop), so numba's per-call overhead is in it;
* ``naive``: :meth:`FuzzySystem.evaluate` (numpy), the two axes' samples in
  one call per tick;

at N = 1 and N = 500 environments, each the median of the repeats, on inputs
drawn uniformly over the input ranges (seed 0). It also reports the table's
build time (cold cache) and its maximum deviation from the exact engine on
20 000 random points. Prints a Markdown table and writes JSON. Not a test:
the numbers depend on the machine.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from _report import write_result  # benchmarks/: the script's own folder

from heli_mj.cli.parser import Parser
from heli_mj.controllers import fuzzy
from heli_mj.controllers.fuzzy_pd import FuzzyPD, _fuzzy_pd_kernel, bilinear, default_system, surface

NS = (1, 500)


@numba.njit(cache=False)
def _drive_table(tables, grid, x, y):
    """Every tick's bilinear evaluations, both axes: ``x``, ``y`` ``(T, N, 2)``."""
    acc = 0.0
    for k in range(x.shape[0]):
        for i in range(x.shape[1]):
            for a in range(2):
                acc += bilinear(tables[a], grid[a, 0], grid[a, 1], grid[a, 2], grid[a, 3], x[k, i, a], y[k, i, a])
    return acc


@numba.njit(cache=False)
def _drive_law(q, qd, qr, qrd, qrdd, ke, kd, ku, tables, grid, f_in, nom, out, sig):
    """The law kernel once per tick for ``q``, ``qd`` ``(T, N, 2)``, as the fused loop calls it."""
    acc = 0.0
    on = np.ones(q.shape[1], dtype=np.bool_)
    for k in range(q.shape[0]):
        _fuzzy_pd_kernel(q[k], qd[k], qr, qrd, qrdd, ke, kd, ku, tables, grid, f_in, False, nom, out, sig, on)
        acc += out[0, 0]
    return acc


def _median_us(fn, steps: int, repeats: int) -> float:
    fn()  # warm-up (compilation)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) / steps * 1e6


def measure(mode: str, quick: bool) -> list[dict]:
    """The four timings at each N of :data:`NS` for ``mode``."""
    return [_measure_n(mode, n, quick) for n in NS]


def _measure_n(mode: str, n: int, quick: bool) -> dict:
    system = default_system()
    ctrl = FuzzyPD(fis_mode=mode)
    rng = np.random.default_rng(0)
    lo = np.array([v.range[0] for v in system.inputs])
    hi = np.array([v.range[1] for v in system.inputs])
    repeats = 3 if quick else 7
    steps = 20_000 if quick else 200_000  # environment-steps per timing
    ticks = max(steps // n, 1)
    steps = ticks * n
    ctrl.reset(n)
    ke, kd, ku = ctrl._gain_pairs()
    xy = rng.uniform(lo, hi, (ticks, n, 2, 2))  # (T, N, axis, input): scaled inputs in the ranges
    x, y = np.ascontiguousarray(xy[..., 0]), np.ascontiguousarray(xy[..., 1])
    # the states giving those inputs with the reference at rest (e = q, ė = q̇)
    q, qd = np.ascontiguousarray(x / ke), np.ascontiguousarray(y / kd)
    z2 = np.zeros((1, 2))
    out = np.empty((n, 2))
    sig = np.zeros((3, n, 2))
    tables, grid = ctrl._tables, ctrl._grid
    row = {"mode": mode, "n": n, "env_steps": steps}
    row["table_us"] = _median_us(lambda: _drive_table(tables, grid, x, y), steps, repeats)
    row["law_us"] = _median_us(
        lambda: _drive_law(q, qd, z2, z2, z2, ke, kd, ku, tables, grid, ke, ctrl._nom, out, sig), steps, repeats
    )

    def python_loop():
        for k in range(ticks):
            ctrl.compute_into(0.0, q[k], qd[k], z2, z2, z2, out)

    row["compute_into_us"] = _median_us(python_loop, steps, repeats)
    naive_ticks = max(min(ticks, (200 if quick else 2000) // n), 1)

    def naive():
        for k in range(naive_ticks):
            system.evaluate(np.stack([x[k].ravel(), y[k].ravel()], axis=1), mode=mode)

    row["naive_us"] = _median_us(naive, naive_ticks * n, 3)
    row["naive_over_table"] = row["naive_us"] / row["table_us"]
    return row


def accuracy(mode: str) -> dict:
    """Table build time on a cold cache and the largest deviation from the engine on 20 000 points."""
    system = default_system()
    with tempfile.TemporaryDirectory() as cold:
        old = os.environ.get("HELI_MJ_CACHE")
        os.environ["HELI_MJ_CACHE"] = cold
        try:
            surface.cache_clear()
            t0 = time.perf_counter()
            table = surface(system, mode=mode)
            build = time.perf_counter() - t0
        finally:
            surface.cache_clear()
            if old is None:
                os.environ.pop("HELI_MJ_CACHE")
            else:
                os.environ["HELI_MJ_CACHE"] = old
    rng = np.random.default_rng(1)
    lo = np.array([v.range[0] for v in system.inputs])
    hi = np.array([v.range[1] for v in system.inputs])
    pts = rng.uniform(lo, hi, (20_000, 2))
    err = np.abs(table(pts[:, 0], pts[:, 1]) - system.evaluate(pts, mode=mode)[:, 0])
    return {"mode": mode, "nodes": f"{len(table.x)}x{len(table.y)}", "build_s": build,
            "max_error": float(err.max()), "mean_error": float(err.mean())}  # fmt: skip


def main(argv=None) -> int:
    ap = Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(Path(__file__).with_name("fuzzy.json")), help="JSON file to write")
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats (a smoke run)")
    args = ap.parse_args(argv)
    rows, acc = [], []
    for mode in fuzzy.MODES:
        acc.append(accuracy(mode))
        rows += measure(mode, args.quick)
    print("µs per environment-step (both axes):")
    print("| mode | N | table | law | compute_into | naive | naive/table |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['mode']} | {r['n']} | {r['table_us']:.4f} | {r['law_us']:.4f} | {r['compute_into_us']:.3f} | "
              f"{r['naive_us']:.1f} | {r['naive_over_table']:.3g} |")  # fmt: skip
    print()
    for a in acc:
        print(f"{a['mode']}: {a['nodes']} table built in {a['build_s']:.2f} s (cold cache), max |table − engine| "
              f"{a['max_error']:.2e}, mean {a['mean_error']:.2e} on 20 000 points in the input ranges")  # fmt: skip
    body = {
        "machine": {
            "python": platform.python_version(),
            "numba": numba.__version__,
            "cpus": os.cpu_count(),
            "cpu": platform.machine(),
            "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        },
        "system": "controllers/data/FuzzyPD.fis (49 rules, 2 inputs, min/max, centroid)",
        "unit": "µs per environment-step (both axes: two evaluations of the system)",
        "quick": args.quick,
        "rows": rows,
        "accuracy": acc,
    }
    write_result(args.out, body)
    print(f"written to {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
