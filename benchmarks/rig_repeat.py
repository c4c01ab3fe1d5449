"""The rig against itself: how closely the Quanser Aero repeats one controller's closed loop from run to run.

``python benchmarks/rig_repeat.py --data DIR [--beside benchmarks/real_rig.json] [--out JSON] [--md FILE]``

The public Aero logs hold two experiments of closed loops (:data:`bench_real_rig.CLOSED_LOOP`) that ran the same
controllers, with the same gains and reference, on the same rig: the second adds a mass only after the range its
manifests take. Where a controller ran in both, this compares the two runs over their common span, as the
closed-loop prediction compares a model with a run (:mod:`heli_mj.sysid.closed_loop`): each run's IAE
``∫|angle − reference| dt`` per axis, the second's relative to the first's, the trajectory RMS between the two
runs, and where each came to rest (the mean of angle − reference from :data:`bench_real_rig.SETTLE_S` after the
reference's last step). No model is run (``--beside`` puts a ``bench_real_rig.py`` result's calibrated closed loops
on the same logs next to it): it is the floor a closed-loop prediction of one run meets when it is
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


def pair(first, second) -> dict | None:
    """The two runs ``first`` and ``second`` (logs of one controller) compared over their common span, or None
    where their references differ there (not the same experiment)."""
    from bench_real_rig import settled_samples

    from heli_mj.sysid.closed_loop import check_closed_loop_log

    runs = []
    for lg in (first, second):
        check_closed_loop_log(lg)  # a reference, both angles: what a closed-loop comparison reads
        runs.append((lg.t - lg.t[0], np.asarray(lg.angles, dtype=float), np.asarray(lg.reference, dtype=float),
                     lg.period))  # fmt: skip
    n = min(len(run[0]) for run in runs)
    if abs(runs[0][3] - runs[1][3]) > 1e-12 or not np.array_equal(runs[0][2][:n], runs[1][2][:n]):
        return None
    iae = [[float(np.sum(np.abs(q[:n, a] - r[:n, a])) * dt) for a in range(2)] for _, q, r, dt in runs]
    between = runs[1][1][:n] - runs[0][1][:n]
    rest = settled_samples(runs[0][0][:n], runs[0][2][:n])  # the common span's, of the common reference
    return {
        "span_s": float(n * runs[0][3]),
        "samples": int(n),
        "iae": iae,
        "iae_diff": [iae[1][a] / iae[0][a] - 1 for a in range(2)],
        "rms_between": [float(np.sqrt(np.mean(between[:, a] ** 2))) for a in range(2)],
        "rest_offset": [
            [float(v) for v in (q[:n][rest] - r[:n][rest]).mean(axis=0)] if rest.any() else [None, None]
            for _, q, r, _ in runs
        ],  # fmt: skip
    }


def beside(result: dict, pairs: list[dict]) -> dict:
    """A ``bench_real_rig.py`` result's calibrated closed loops on the logs of ``pairs``: their trajectory RMS pooled
    over those logs' samples, and each log's IAE relative to the rig's, so the model stands beside the rig's
    repeat."""
    logs = {g["log"]: g for g in result["logs"] if "closed_loop" in g}
    names = [name for p in pairs for name in p["logs"]]
    missing = [name for name in names if name not in logs]
    if missing:
        raise SystemExit(f"--beside: the result has no closed loop of {', '.join(missing)}")
    n = sum(logs[k]["samples"] for k in names)
    rms = [math.sqrt(sum(logs[k]["samples"] * logs[k]["closed_loop"]["heli_mj"]["rms"][a] ** 2 for k in names) / n)
           for a in range(2)]  # fmt: skip
    iae = {k: [m / r - 1 for m, r in zip(logs[k]["closed_loop"]["heli_mj"]["iae_model"],
                                         logs[k]["closed_loop"]["heli_mj"]["iae_rig"])] for k in names}  # fmt: skip
    return {"commit": result.get("commit"), "rms_pooled": rms, "iae_diff": iae}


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
    model = None
    if args.beside:
        import json

        try:
            with open(args.beside, encoding="utf-8") as f:
                model = beside(json.load(f), pairs)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SystemExit(f"--beside {args.beside}: not a result of bench_real_rig.py ({exc})") from None
    worst = [max(abs(p["iae_diff"][a]) for p in pairs) for a in range(2)]
    n = sum(p["samples"] for p in pairs)
    pooled = [math.sqrt(sum(p["samples"] * p["rms_between"][a] ** 2 for p in pairs) / n) for a in range(2)]
    return {**run_record(load_before, os.getloadavg()), "seconds": time.perf_counter() - t0,
            "data": {"folder": str(data), "experiments": list(CLOSED_LOOP)},
            "pairs": pairs, "iae_diff_worst": worst, "rms_between_pooled": pooled,
            "within_goal": [w <= GOALS["real_rig_closed_loop_iae"] for w in worst],
            **({"beside": {"file": str(args.beside), **model}} if model else {})}  # fmt: skip


def render(r: dict) -> str:
    first, second = r["data"]["experiments"]
    goal = GOALS["real_rig_closed_loop_iae"]
    lines = heading(
        "The rig against itself: one controller's closed loop, run twice (Quanser Aero)",
        "python benchmarks/rig_repeat.py --data DIR" + (f" --beside {r['beside']['file']}" if "beside" in r else ""),
        r,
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
    if "beside" in r:
        m = r["beside"]
        lines += ["", f"Beside it, the calibrated model of `{m['file']}` (commit {m['commit']}; each log predicted by "
                  "the fold that left its experiment out): on the same logs its closed loops are "
                  f"{1e3 * m['rms_pooled'][0]:.3g} mrad from the rig in pitch and {1e3 * m['rms_pooled'][1]:.3g} in "
                  f"yaw, {m['rms_pooled'][0] / b[0]:.2f}× and {m['rms_pooled'][1] / b[1]:.2f}× the rig's distance "
                  "from its own other run; its IAE against each run: "
                  + ", ".join(f"{k} {100 * v[0]:+.0f} % / {100 * v[1]:+.0f} %" for k, v in m["iae_diff"].items())
                  + "."]  # fmt: skip
    return "\n".join(lines)


def add_arguments(ap) -> None:
    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--beside", metavar="JSON", help="a result of bench_real_rig.py (e.g. benchmarks/real_rig.json): "
                    "its calibrated closed loops on the same logs, beside the rig's repeat")  # fmt: skip


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
