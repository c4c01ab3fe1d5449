"""What the benchmarks share: the command line of a measure-and-report script and the line on the machine's load."""

from __future__ import annotations

import argparse
import json

from heli_mj.io import atomic_write_json, atomic_write_text

GOALS = {
    "mujoco_n1_ratio": 1.6,  # fsmc, thrust, N = 1, per tick against the floor
    "mujoco_n50_ratio": 1.25,  # every controller, thrust, N = 50, two threads
    "mujoco_n500_ratio": 1.2,  # the same at N = 500
    "twin_us": 0.15,  # the fused twin, µs per env-step, one thread
    "pso_mujoco_min": 4.5,  # thesis-size PSO on the MuJoCo thrust plant, two cores, minutes
    "pso_twin_s": 20.0,  # the same on the twin plus the MuJoCo re-evaluation, seconds
    "cli_s": 1.5,  # `heli-mj run --scenario thesis_sine`, warm cache, seconds
}
"""Issue 12's speed goals, which the reports and the README compare their figures with."""

GOAL_MACHINE_FLOOR_US = 2.82
"""MuJoCo's floor, µs per RK4 step (N = 50, two threads), on the machine of issue 12's goals (its field notes)."""

LOADED_SHARE = 0.25
"""Figures are provisional when the 1-minute load average at the start exceeded this share of the CPUs."""


def loaded(load_1min: float, cpus: int | None) -> bool:
    """Whether other work was running when a benchmark started (see :data:`LOADED_SHARE`)."""
    return load_1min > LOADED_SHARE * (cpus or 1)


def load_note(result: dict) -> str:
    """The report's sentence on the load average, saying when the figures are provisional (:func:`loaded`)."""
    (l1, l5, l15), after = result["load_average_before_after"]
    is_loaded = loaded(l1, result.get("cpus"))
    return (
        f"Load average (1, 5, 15 min) before / after: {l1:.2f}, {l5:.2f}, {l15:.2f} / "
        + ", ".join(f"{v:.2f}" for v in after)
        + (" — the machine was loaded at the start: provisional figures." if is_loaded else ".")
    )


def report_main(argv, description: str, measure, render, add_arguments=None) -> int:
    """``--out JSON`` / ``--md FILE`` / ``--render JSON``: measure (``measure(args)`` → a JSON-able dict) or read a
    result again, print its Markdown (``render(result)``) and write both atomically where asked."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", help="write the results as JSON here")
    ap.add_argument("--md", help="write the Markdown report here")
    ap.add_argument("--render", metavar="JSON", help="only write the Markdown again from a result JSON of this script")
    if add_arguments is not None:
        add_arguments(ap)
    args = ap.parse_args(argv)
    if args.render:
        with open(args.render, encoding="utf-8") as f:
            result = json.load(f)
    else:
        result = measure(args)
        if args.out:
            atomic_write_json(args.out, result)
    emit(result, render, args.md)
    return 0


def emit(result: dict, render, md: str | None) -> None:
    """Print the Markdown of ``result`` and write it to ``md`` (atomically) when given."""
    text = render(result)
    print(text)
    if md:
        atomic_write_text(md, text)
