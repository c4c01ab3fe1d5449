"""Which samples of the Aero's closed loops set the fitted pitch friction (an experiment).

``python benchmarks/friction_pull.py --data DIR [--split 14] [--locked LOG:AXIS,…] [--out JSON] [--md FILE]``

Fitted on every log, the member's pitch Coulomb friction is about twice what the free swing of ``pitch-impulse``
takes alone, and that swing, predicted by the logs that leave it out, dies out too soon (``docs/identification.md``,
"One log pulls the pitch friction"). Here the member (``mjcf/aero.xml`` and ``identify --rig aero``'s defaults) is
fitted on every log but ``pitch-impulse`` three times: with each closed loop whole, with its samples before
``--split`` s alone (at rest until the reference steps, the steps and the settling after them), and with
those from ``--split`` s on
alone (at rest on the reference); and once on ``pitch-impulse`` alone. Per fit: its pitch friction and damping, its
residual, and ``pitch-impulse``'s 1-s windows and free run as ``heli-mj predict`` gives them (left out by the first
three, in sample for the last). A cut part is a log of its own, as a manifest's ``range`` makes one: its samples
keep their times, but its rotor states start at its first volts and its windows' clock (the rotors' torque ripple
follows it) at 0.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _choice import experiments_of, mrad  # noqa: E402
from _report import heading, report_main, run_record  # noqa: E402
from bench_real_rig import locked_argument, locked_words, reference_moves  # noqa: E402

SPLIT = 14.0
"""Where the closed loops are cut by default, s: nine seconds after the shared logs' references step (the result
records when they do, :func:`step_times`)."""

MIN_PART = 1.0
"""The least of a closed loop each side of the cut keeps, s: one of the predictions' 1-s windows (shorter than a fit
window, which then ends at the part's end)."""

IMPULSE = "pitch-impulse"
SETS = ("whole", "before", "after", "impulse alone")
"""The fits, in order: every log but the impulse with the closed loops whole, before the split only, after it only;
the impulse alone."""


def cut(lg, start: float, end: float):
    """The samples of log ``lg`` at ``start <= t < end`` s as a log of their own, named by the cut (their times kept,
    as a manifest's ``range`` keeps them; the fit starts the part's rotors and ripple afresh, as it does a
    manifest's)."""
    import dataclasses

    keep = (lg.t >= start) & (lg.t < end)

    def part(a):
        return None if a is None else a[keep]

    return dataclasses.replace(lg, source=f"{lg.source} [{start:g}, {end:g}) s", t=lg.t[keep], volts=lg.volts[keep],
                               angles=lg.angles[keep], rates=part(lg.rates), disturbance=part(lg.disturbance),
                               reference=part(lg.reference))  # fmt: skip


def step_times(loops) -> list[float]:
    """The earliest and latest time, s, at which a closed loop's reference first moves
    (:func:`bench_real_rig.reference_moves`)."""
    times = []
    for lg in loops:
        moved = reference_moves(lg.reference)
        if moved.size:
            times.append(float(lg.t[moved[0]]))
    if not times:
        raise SystemExit("the closed-loop logs' references never step: nothing to cut before and after")
    return [min(times), max(times)]


def fit_sets(logs: dict, experiment: dict, closed: list[str], split: float) -> dict:
    """``{set name: [logs]}`` of :data:`SETS` (``logs``: manifest → log; ``closed``: the closed-loop experiments)."""
    others = [lg for p, lg in logs.items() if experiment[p] != IMPULSE]
    loops = {id(lg) for p, lg in logs.items() if experiment[p] in closed}
    impulse = [lg for p, lg in logs.items() if experiment[p] == IMPULSE]
    parts = {"before": [], "after": []}
    for lg in others:
        if id(lg) not in loops:
            parts["before"].append(lg)
            parts["after"].append(lg)
            continue
        for key, (start, end) in (("before", (-math.inf, split)), ("after", (split, math.inf))):
            kept = lg.t[(lg.t >= start) & (lg.t < end)]
            if kept.size < 2 or kept[-1] - kept[0] < MIN_PART:
                raise SystemExit(f"--split {split:g} s leaves under {MIN_PART:g} s of {lg.source} {key} it; cut "
                                 f"{MIN_PART:g} s or more inside {lg.t[0]:g}–{lg.t[-1]:g} s")  # fmt: skip
            part = cut(lg, start, end)
            if part.held != lg.held:  # a part at rest would be replayed with the pitch held still: not this study
                raise SystemExit(f"--split {split:g} s: {lg.source} {key} it never moves on an axis the whole log "
                                 "moves on; cut elsewhere")  # fmt: skip
            parts[key].append(part)
    return {
        "whole": others,
        "before": parts["before"],
        "after": parts["after"],
        "impulse alone": impulse,
    }


def measure(args) -> dict:
    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    split = args.split
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.member import identify_member, predict_twin

    manifests, logs, experiment, closed = experiments_of(Path(args.data), args.locked)
    impulse = [logs[p] for p in manifests if experiment[p] == IMPULSE]
    if len(impulse) != 1:
        raise SystemExit(f"{args.data}: needs the one log of {IMPULSE} (its free swing is what this study predicts)")
    sets = fit_sets(logs, experiment, closed, split)
    steps = step_times([logs[p] for p in manifests if experiment[p] in closed])
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    member = rig_mjcf("aero")
    rows = []
    for name in SETS:
        fit = identify_member(sets[name], member)
        pred = predict_twin(impulse[0], fit.params, 1.0, mjcf=member)
        rows.append({"set": name, "logs": len(sets[name]), "fit_status": fit.status,
                     "iterations": fit.fit["iterations"], "Fp": fit.params.Fp, "Bp": fit.params.Bp,
                     "residual": fit.fit["rms"], "impulse_windows": pred["window_rms"][0],
                     "impulse_free_run": pred["free_run_rms"][0]})  # fmt: skip
    load_after = os.getloadavg()
    return {**run_record(load_before, load_after), "settings": {"split_s": split, "locked": list(args.locked)},
            "steps_s": steps,
            "seconds": time.perf_counter() - t0, "fits": rows}  # fmt: skip


WHAT = {
    "whole": "every log but pitch-impulse, the closed loops whole",
    "before": "the same, the closed loops before the split",
    "after": "the same, the closed loops from the split on",
    "impulse alone": "pitch-impulse alone (in sample)",
}


def steps_text(steps: list[float]) -> str:
    """When the references step, as the report and the docs say it: ``5 s`` or ``5–5.5 s``."""
    return f"{steps[0]:g} s" if steps[0] == steps[1] else f"{steps[0]:g}–{steps[1]:g} s"


def render(r: dict) -> str:
    split = r["settings"]["split_s"]
    lines = heading(
        "Which samples of the Aero's closed loops set the fitted pitch friction (an experiment)",
        f"python benchmarks/friction_pull.py --data DIR --split {split:g}{locked_words(r['settings'])}", r,
        f"The member (aero.xml, identify --rig aero's defaults) fitted on every log but pitch-impulse, its closed "
        f"loops whole, before {split:g} s only (at rest until the steps at {steps_text(r['steps_s'])}, the steps and "
        f"their settling), from "
        f"{split:g} s on only (at rest); "
        "and on pitch-impulse alone. Per fit: the pitch Coulomb friction and viscous damping, the residual, and "
        "pitch-impulse's 1-s windows and free run (heli-mj predict's figures).",
    )  # fmt: skip
    lines += ["| fitted on | logs | fit | iterations | Fp [mN·m] | Bp [1e-3 N·m·s] | residual θ, φ [mrad] | "
              "pitch-impulse: windows θ [mrad] | free run θ [mrad] |", "|---|---:|---|---:|---:|---:|---|---:|---:|"]
    for f in r["fits"]:
        res = ", ".join("—" if v is None else mrad(v) for v in f["residual"])  # no yaw in pitch-impulse
        lines.append(f"| {WHAT[f['set']]} | {f['logs']} | {f['fit_status']} | {f['iterations']} | "
                     f"{1e3 * f['Fp']:.3g} | {1e3 * f['Bp']:.3g} | {res} | {mrad(f['impulse_windows'])} | "
                     f"{mrad(f['impulse_free_run'])} |")  # fmt: skip
    return "\n".join(lines)


def add_arguments(ap) -> None:
    from heli_mj.argtypes import seconds

    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--split", type=seconds, default=SPLIT,
                    help=f"where to cut the closed loops, s (default {SPLIT:g})")  # fmt: skip
    locked_argument(ap)


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
