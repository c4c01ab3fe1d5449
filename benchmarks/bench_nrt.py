"""Why the kernels compile without numba's reference counting (``heli_mj/jit.py``): the same kernels both ways.

    python benchmarks/bench_nrt.py

Compiles the fuzzy SMC's batch kernel (``_sliding_mode_kernel``) and the
fused closed loop (``heli_mj.loop.closed_loop``, through ``twin.evaluate`` at
N = 1 on the ``analytic-thrust`` plant) from their Python source twice in
this process: with reference counting (numba's default) and with
``heli_mj.jit.KERNEL``'s ``_nrt=False``, uncached, and prints ns per
environment-tick of each. Best of 5 after a warm-up. Not a test.
"""

from __future__ import annotations

import sys
import time

import numba
import numpy as np

import heli_mj
from heli_mj import twin
from heli_mj.controllers import smc


def kernel_ns(kernel, n: int = 1000, calls: int = 300) -> float:
    setup = heli_mj.resolve("thesis_sine")
    c = heli_mj.make_controller("fsmc", scenario=setup)
    c.reset(n)
    q = np.random.default_rng(0).normal(size=(n, 2)) * 0.1
    qd = q.copy()
    qr = np.zeros((1, 2))
    out = np.empty((n, 2))
    _, (kind, *tail) = c.law()
    C, H, P1, P2, width, w, tx, ty, f_in, nom, dt = tail
    args = (kind, q, qd, qr, qr, qr, C, H, P1, P2, width, w, tx, ty, f_in, False, nom, dt, out, c._sig, c._on)
    kernel(*args)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            kernel(*args)
        best = min(best, time.perf_counter() - t0)
    return best / (calls * n) * 1e9


def loop_ns(loop) -> float:
    setup = heli_mj.resolve("thesis_sine", plant="analytic-thrust")
    saved = twin.closed_loop
    twin.closed_loop = loop
    try:
        twin.evaluate(setup, heli_mj.make_controller("fsmc", scenario=setup), 1, cost="iae")
        best = float("inf")
        for _ in range(5):
            ctrl = heli_mj.make_controller("fsmc", scenario=setup)
            t0 = time.perf_counter()
            twin.evaluate(setup, ctrl, 1, cost="iae")
            best = min(best, time.perf_counter() - t0)
    finally:
        twin.closed_loop = saved
    return best / (setup.n_ticks * setup.substeps) * 1e9


def main() -> int:
    from heli_mj import loop

    rows = []
    for label, opts in (("with reference counting", {}), ("without (heli_mj.jit.KERNEL)", {"_nrt": False})):
        k = numba.njit(**opts)(smc._sliding_mode_kernel.py_func)
        cl = numba.njit(nogil=True, **opts)(loop.closed_loop.py_func)
        rows.append((label, kernel_ns(k), loop_ns(cl)))
        print(f"compiled {label}", file=sys.stderr)
    print("| compiled | fsmc batch kernel, ns per environment (N = 1000) | fused loop, ns per env-step (N = 1) |")
    print("|---|---|---|")
    for label, a, b in rows:
        print(f"| {label} | {a:.0f} | {b:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
