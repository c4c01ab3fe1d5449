"""The rig against itself: how closely the Quanser Aero repeats one controller's closed loop from run to run.

``python benchmarks/rig_repeat.py --data DIR [--out JSON] [--md FILE]``

The public Aero logs hold two experiments of closed loops (:data:`bench_real_rig.CLOSED_LOOP`) that ran the same
controllers, with the same gains and reference, on the same rig: the second adds a mass only after the range its
manifests take. Where a controller ran in both, this compares the two runs over their common span, as the
closed-loop prediction compares a model with a run (:mod:`heli_mj.sysid.closed_loop`): each run's IAE
``∫|angle − reference| dt`` per axis, the second's relative to the first's, the trajectory RMS between the two
runs, and where each came to rest (the mean of angle − reference from :data:`bench_real_rig.SETTLE_S` after the
reference's last step). No model is run: it is the floor a closed-loop prediction of one run meets when it is
judged on another, and the scale of the ±15 % IAE goal (``_report.GOALS``).
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import GOALS, heading, report_main, run_record  # noqa: E402


def _rest(t: np.ndarray, q: np.ndarray, r: np.ndarray) -> list[float]:
    """The mean of ``q − r`` from :data:`bench_real_rig.SETTLE_S` after ``r`` last changed, per axis (rad)."""
    from bench_real_rig import SETTLE_S

    moved = np.flatnonzero(np.any(np.diff(r, axis=0) != 0, axis=1))
    start = (t[moved[-1] + 1] if moved.size else t[0]) + SETTLE_S
    m = t >= start
    return [float(v) for v in (q[m] - r[m]).mean(axis=0)] if m.any() else [None, None]


def pair(first, second) -> dict | None:
    """The two runs ``first`` and ``second`` (logs of one controller) compared over their common span, or None
    where their references differ there (not the same experiment)."""
    from heli_mj.sysid.closed_loop import log_reference

    runs = []
    for lg in (first, second):
        t = lg.t - lg.t[0]
        runs.append((t, np.asarray(lg.angles, dtype=float), log_reference(lg)[0], lg.period))
    n = min(len(run[0]) for run in runs)
    if abs(runs[0][3] - runs[1][3]) > 1e-12 or not np.array_equal(runs[0][2][:n], runs[1][2][:n]):
        return None
    iae = [[float(np.sum(np.abs(q[:n, a] - r[:n, a])) * dt) for a in range(2)] for _, q, r, dt in runs]
    between = runs[1][1][:n] - runs[0][1][:n]
    return {
        "span_s": float(n * runs[0][3]),
        "samples": int(n),
        "iae": iae,
        "iae_diff": [iae[1][a] / iae[0][a] - 1 for a in range(2)],
        "rms_between": [float(np.sqrt(np.mean(between[:, a] ** 2))) for a in range(2)],
        "rest_offset": [_rest(t[:n], q[:n], r[:n]) for t, q, r, _ in runs],
    }


def measure(args) -> dict:
    from bench_real_rig import CLOSED_LOOP

    from heli_mj.sysid.manifest import read_manifest

    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    data = Path(args.data)
    if not data.is_dir():
        raise SystemExit(f"--data {data}: not a folder")
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    runs = {e: {p.parent.name: p for p in sorted((data / e).glob("*/log.toml"))} for e in CLOSED_LOOP}
    both = sorted(set(runs[CLOSED_LOOP[0]]) & set(runs[CLOSED_LOOP[1]]))
    if not both:
        raise SystemExit(f"{data}: no controller ran in both {' and '.join(CLOSED_LOOP)}")
    pairs = []
    for name in both:
        paths = [runs[e][name] for e in CLOSED_LOOP]
        rec = pair(*(read_manifest(p) for p in paths))
        if rec is not None:
            pairs.append({"controller": name, "logs": [str(p.parent.relative_to(data)) for p in paths], **rec})
    if not pairs:
        raise SystemExit(f"{data}: no controller ran the same reference in both {' and '.join(CLOSED_LOOP)}")
    worst = [max(abs(p["iae_diff"][a]) for p in pairs) for a in range(2)]
    n = sum(p["samples"] for p in pairs)
    pooled = [math.sqrt(sum(p["samples"] * p["rms_between"][a] ** 2 for p in pairs) / n) for a in range(2)]
    return {**run_record(load_before, os.getloadavg()), "seconds": time.perf_counter() - t0,
            "data": {"folder": str(data), "experiments": list(CLOSED_LOOP)},
            "pairs": pairs, "iae_diff_worst": worst, "rms_between_pooled": pooled,
            "within_goal": [w <= GOALS["real_rig_closed_loop_iae"] for w in worst]}  # fmt: skip


def render(r: dict) -> str:
    first, second = r["data"]["experiments"]
    goal = GOALS["real_rig_closed_loop_iae"]
    lines = heading(
        "The rig against itself: one controller's closed loop, run twice (Quanser Aero)",
        "python benchmarks/rig_repeat.py --data DIR", r,
        f"Each controller that ran in both `{first}` and `{second}` (the same rig, gains and reference), over "
        "the two runs' common span: each run's IAE, the second's against the first's, the trajectory RMS between "
        "the runs, and where each came to rest. No model is run.",
    )  # fmt: skip
    lines += ["| controller | span [s] | IAE θ: first / second [rad·s] | φ | second − first θ, φ | RMS between "
              "runs θ, φ [mrad] | rest offset θ: first / second [mrad] | φ |",
              "|---|---:|---|---|---|---|---|---|"]  # fmt: skip
    for p in r["pairs"]:
        i, d, b, rest = p["iae"], p["iae_diff"], p["rms_between"], p["rest_offset"]

        def mr(v):
            return "—" if v is None else f"{1e3 * v:+.1f}"

        lines.append(f"| {p['controller']} | {p['span_s']:.1f} | {i[0][0]:.3f} / {i[1][0]:.3f} | "
                     f"{i[0][1]:.3f} / {i[1][1]:.3f} | {100 * d[0]:+.1f} %, {100 * d[1]:+.1f} % | "
                     f"{1e3 * b[0]:.3g}, {1e3 * b[1]:.3g} | {mr(rest[0][0])} / {mr(rest[1][0])} | "
                     f"{mr(rest[0][1])} / {mr(rest[1][1])} |")  # fmt: skip
    w, b = r["iae_diff_worst"], r["rms_between_pooled"]
    lines += [
        "",
        f"The runs' IAE differ by at most {100 * w[0]:.1f} % in pitch and {100 * w[1]:.1f} % in yaw: "
        + ("within" if all(r["within_goal"]) else "not all within")
        + f" the ±{100 * goal:.0f} % a closed-loop prediction is asked to hold against one run. Pooled over every "
        f"sample, the runs' trajectories are {1e3 * b[0]:.3g} mrad apart in pitch and {1e3 * b[1]:.3g} in yaw.",
    ]
    return "\n".join(lines)


def add_arguments(ap) -> None:
    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
