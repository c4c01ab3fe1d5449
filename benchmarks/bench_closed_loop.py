"""Closed-loop cost per environment-step, against MuJoCo's own floor at the same N and thread count.

    python benchmarks/bench_closed_loop.py [--out FILE.json] [--quick] [--controllers NAME,…] [--rig thesis|aero]

For each controller, plant (thrust, ideal, analytic), N in (1, 50, 500) and
thread count (1, and 2 from N = 50 on) it times ``heli_mj.run`` on the thesis
trajectory (µs per environment-step: wall time / (N × physics steps)), the
whole 15 s at N = 1, its first 3 s at N = 50 and 0.6 s at N = 500 (each run
then includes what a user waits for besides the ticks: plant set-up, result
arrays, metrics). The
floor is ``mujoco.batch.Batch(model, nsim=N, nthread=k).step(nstep=T)``: the
same compiled model, the same N and threads, all T steps in one C call, no
Python and no controller. Floor and closed loop are timed alternately in the
same process (median of the repeats). The analytic plant is compared with the
thrust model's floor (it is the thrust plant's twin). Prints a Markdown table
and writes JSON. Not a test: the numbers depend on the machine.

``--rig aero`` does the same on the Quanser Aero's member (``mjcf/aero.xml``, the
``aero_sine`` scenario, the thrust plant only, every controller that runs on
it): its floor is the same ``Batch`` call on that model, with the callbacks it
cannot be stepped without (the signed-square gain and the rotors' spin
reaction, :func:`heli_mj.model.callbacks.install_signed_square`) installed, so the ratio is
what the closed loop adds to MuJoCo's own step of that model
(``benchmarks/closed_loop_aero.md``).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time

import mujoco
import mujoco.batch
import numpy as np
from _report import load_note, provenance, write_result  # benchmarks/: the script's own folder

import heli_mj
import heli_mj.sim.plant
from heli_mj import controllers
from heli_mj.cli.parser import Parser
from heli_mj.io import atomic_write_text
from heli_mj.model.mjcf import load_rig, rig_mjcf
from heli_mj.model.params import rig_params
from heli_mj.model.rigopt import RIG_SCENARIOS

CASES = ((1, 1), (50, 1), (50, 2), (500, 1), (500, 2))  # (N, threads)

MD = """# Closed loop against MuJoCo's floor{title}

`python benchmarks/bench_closed_loop.py {command}`
{make}{date}, {cpus} CPUs. {what}, µs per
environment-step = wall time of `heli_mj.run` / (N × physics steps), including everything the call does
besides the ticks (plant set-up, result arrays, the metrics after the loop); control ticks per run
(1 kHz, one physics step each): {ticks}. The floor is
`mujoco.batch.Batch(model, nsim=N, nthread=k).step(nstep=T)` with the same N and thread count and the
same T, timed alternately with the closed loop in the same process (median of
the repeats); the analytic plants are divided by the thrust model's floor (they are its twin). Every run
here is the whole loop compiled (`heli_mj.sim.loop`): on MuJoCo each of the k worker threads runs whole
environments on its own `MjData`; on the analytic plants each thread runs a contiguous range of the
environments, one after another through all its ticks.

{table}

{tail}
"""


RIGS = {  # rig: (its default scenario, MJCF or None for the shipped heli2dof.xml, plants)
    "thesis": (RIG_SCENARIOS["thesis"], None, heli_mj.PLANTS),
    "aero": (RIG_SCENARIOS["aero"], "aero", ("thrust",)),
}


def floor_us(mode: str, n: int, nthread: int, nstep: int, mjcf=None) -> float:
    """µs per environment-step of ``Batch(model, nsim=n, nthread=nthread).step(nstep=nstep)``."""
    batch = mujoco.batch.Batch(heli_mj.load_model(mode, path=mjcf), nsim=n, nthread=nthread)
    t0 = time.perf_counter()
    batch.step(nstep=nstep)
    return (time.perf_counter() - t0) / (n * nstep) * 1e6


def loop_us(setup, name: str, n: int, nthread: int) -> float:
    ctrl = heli_mj.make_controller(name, scenario=setup)
    t0 = time.perf_counter()
    heli_mj.run(setup, ctrl, n=n, nthread=nthread)
    return (time.perf_counter() - t0) / (n * setup.n_ticks * setup.substeps) * 1e6


def measure(name: str, plant: str, n: int, nthread: int, ticks: int, repeats: int, rig: str = "thesis") -> dict:
    scenario, member, _ = RIGS[rig]
    mjcf = None if member is None else rig_mjcf(member)
    setup = heli_mj.resolve(heli_mj.load_scenario(scenario).replace(duration=ticks / 1000.0), plant=plant, mjcf=mjcf)
    mode = "thrust" if plant in heli_mj.sim.plant.ANALYTIC_PLANTS else plant
    loop_us(setup, name, n, nthread)  # warm-up: compiled kernels loaded, caches filled (and callbacks installed)
    loops, floors = [], []
    for _ in range(repeats):
        floors.append(floor_us(mode, n, nthread, setup.n_ticks * setup.substeps, mjcf))
        loops.append(loop_us(setup, name, n, nthread))
    us, fl = float(np.median(loops)), float(np.median(floors))
    return {"controller": name, "plant": plant, "n": n, "threads": nthread, "us_per_env_step": us,
            "floor_us_per_env_step": fl, "ratio_to_floor": us / fl}  # fmt: skip


def main(argv=None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the results as JSON here")
    ap.add_argument("--md", help="write the Markdown report (benchmarks/closed_loop.md) here")
    ap.add_argument("--quick", action="store_true", help="fewer ticks and repeats (a smoke run)")
    ap.add_argument("--controllers", help="comma-separated subset of the controllers (default: all)")
    ap.add_argument("--rig", choices=sorted(RIGS), default="thesis", help="the rig member (default: thesis)")
    ap.add_argument("--render", metavar="JSON", help="only write the Markdown again from a result JSON of this script")
    args = ap.parse_args(argv)
    if args.render:
        with open(args.render, encoding="utf-8") as f:
            body = json.load(f)
        body.setdefault("date", time.strftime("%Y-%m-%d", time.localtime(os.path.getmtime(args.render))))
        md = render(body)
        print(md)
        if args.md:
            atomic_write_text(args.md, md)
        return 0
    ticks = {1: 15000, 50: 3000, 500: 600} if not args.quick else {1: 200, 50: 100, 500: 20}
    repeats = 1 if args.quick else 3
    _, member, plants = RIGS[args.rig]
    allowed = controllers.NAMES
    if member is not None:
        rig_record = rig_params(load_rig(rig_mjcf(member)))
        allowed = tuple(n for n in controllers.NAMES if controllers.get(n).refusal(rig_record) is None)
    names = allowed if not args.controllers else tuple(args.controllers.split(","))
    unknown = sorted(set(names) - set(allowed))
    if unknown:
        ap.error(f"controller(s) {', '.join(unknown)} not on the {args.rig} rig; allowed: {', '.join(allowed)}")
    load_before = os.getloadavg()
    rows = []
    for name in names:
        for plant in plants:
            for n, k in CASES:
                row = measure(name, plant, n, k, ticks[n], repeats, args.rig)
                rows.append(row)
                print(
                    f"{name:7s} {plant:8s} N={n:<4d} threads={k}  {row['us_per_env_step']:8.2f} µs  "
                    f"floor {row['floor_us_per_env_step']:6.2f}  {row['ratio_to_floor']:5.2f}×",
                    file=sys.stderr,
                )
    load_after = os.getloadavg()
    body = {
        "date": time.strftime("%Y-%m-%d"),
        "rig": args.rig,
        "machine": {
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "cpus": os.cpu_count(),
            "cpu": platform.processor() or platform.machine(),
        },  # fmt: skip
        "provenance": provenance(),
        "floor": "mujoco.batch.Batch(model, nsim=N, nthread=k).step(nstep=T), same N and k, same process",
        "ticks": {str(n): t for n, t in ticks.items()},
        "repeats": repeats,
        "load_average_before_after": [list(load_before), list(load_after)],
        "rows": rows,
    }
    md = render(body)
    print(md)
    if args.md:
        atomic_write_text(args.md, md)
    if args.out:
        write_result(args.out, body)
    return 0


def render(body: dict) -> str:
    """The Markdown report of a result of :func:`main`."""
    rows = body["rows"]
    names = list(dict.fromkeys(r["controller"] for r in rows))
    head = " | ".join(f"N={n}, {k} thr." for n, k in CASES)
    lines = [f"| controller | plant | {head} |", "|---|---|" + "---|" * len(CASES)]
    rig = body.get("rig", "thesis")
    plants = RIGS[rig][2]
    for name in names:
        for plant in plants:
            cells = [r for r in rows if r["controller"] == name and r["plant"] == plant]
            txt = " | ".join(f"{r['us_per_env_step']:.2f} ({r['ratio_to_floor']:.2f}×)" for r in cells)
            lines.append(f"| {name} | {plant} | {txt} |")
    floors = {}
    for n, k in CASES:
        same = [r["floor_us_per_env_step"] for r in rows if (r["n"], r["threads"], r["plant"]) == (n, k, "thrust")]
        floors[f"N={n}, {k} thr."] = float(np.median(same))
    tail = (
        "thrust floor, µs per env-step: " + ", ".join(f"{c} {v:.2f}" for c, v in floors.items()) + "\n\n"
        + load_note({**body, "cpus": body["machine"]["cpus"]})
    )
    ticks = ", ".join(f"N = {n}: {t}" for n, t in body["ticks"].items())
    if rig == "thesis":
        head = dict(title="", command="--out benchmarks/closed_loop.json --md benchmarks/closed_loop.md",
                    make="(`make bench`), ", what="Every controller on every plant, thesis trajectory")
    else:
        head = dict(title=f": the {rig} rig ({RIGS[rig][1]}.xml)",
                    command=f"--rig {rig} --out benchmarks/closed_loop_{rig}.json --md benchmarks/closed_loop_{rig}.md",
                    make="", what=f"Every controller that runs on it, thrust plant, `{RIGS[rig][0]}` trajectory, "
                    "the floor with the model's callbacks installed (the signed-square gain, the rotors' spin "
                    "reaction)")
    return MD.format(date=body.get("date", "?"), cpus=body["machine"]["cpus"], ticks=ticks, table="\n".join(lines),
                     tail=tail, **head)  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
