"""An experiment on the Aero's closed loops: a friction that creeps at rest, chosen by the loops and judged left out.

``python benchmarks/creep_study.py --data DIR [--pitch "2,0.8,0.45,0.2,0.1"] [--yaw "2"] [--out JSON] [--md FILE]``

Below its Coulomb level a joint's friction is MuJoCo's soft constraint; its creep damping
(``heli_mj.model.params.RigParams.creep_p``, ``creep_y``: N·m·s) says how fast a steady torque under that level
turns the joint. aero.xml's, MuJoCo's default impedance, is some 17 N·m·s: the joint sticks. A bearing shaken by
the spinning rotors would creep instead. The fit's windows hardly see it (``identify --rig aero --params
+creep_p,creep_y`` leaves both where they start, weakly determined), so here the closed loops choose it, the way
a user would tune it to logs of their own rig's controllers:

For each experiment of closed-loop logs (``closed-loop-nominal``, ``closed-loop-added-mass``), the member is fitted
on every other log of DIR (``identify --rig aero``'s defaults, as ``benchmarks/bench_real_rig.py``'s folds), then
every pair of creep dampings (the fit's own, i.e. the preset's impedance, and each of ``--pitch`` × ``--yaw``)
runs the other experiment's closed loops (each log's own controller, ``examples/aero_double_integrator.py``). The
pair with the lowest geometric mean of the pooled pitch and yaw RMS is chosen and then judged on the experiment
left out, beside the fit's own. A run that diverges counts as an infinite error.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _report import load_note, report_main, run_record  # noqa: E402
from bench_real_rig import CLOSED_LOOP, COUNTS, EXAMPLE  # noqa: E402

FIT = "fit"  # the grid's name for the fitted member's own creep (the preset's impedance)


def dampings(spec: str, what: str) -> list[float]:
    """``"2,0.5"`` → ``[2.0, 0.5]`` N·m·s (each finite and > 0; an empty string: none)."""
    out = []
    for v in (s for s in spec.split(",") if s.strip()):
        try:
            x = float(v)
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and x > 0):
            raise SystemExit(f"--{what} {spec!r}: creep dampings in N·m·s, each > 0, separated by ','")
        out.append(x)
    return out


def pooled(runs: list[tuple[int, list]]) -> list[float]:
    """Pitch and yaw RMS over logs ``(samples, rms)``, weighed by their samples (inf where one diverged)."""
    n = sum(k for k, _ in runs)
    return [math.sqrt(sum(k * (math.inf if r[a] is None else r[a]) ** 2 for k, r in runs) / n) for a in range(2)]


def closed_loops(logs: list, params, tmp: Path, creep: tuple) -> dict:
    """Each closed-loop log's own controller on ``params`` with the creep dampings ``creep`` (pitch, yaw; FIT: the
    member's own): ``{log: {"samples", "rms", "iae"}}`` (``iae``: the model's over the rig's, less 1)."""
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.closed_loop import predict_closed_loop
    from heli_mj.sysid.member import with_inertias
    from heli_mj.sysid.results import member_xml

    changes = {n: v for n, v in zip(("creep_p", "creep_y"), creep) if v != FIT}
    mjcf = tmp / "member.xml"
    mjcf.write_text(member_xml(with_inertias(params, **changes), rig_mjcf("aero")), encoding="utf-8")
    out = {}
    for name, lg in logs:
        cl = predict_closed_loop(lg, f"{EXAMPLE}:{Path(name).name.upper()}", mjcf=mjcf, encoder_counts=COUNTS)
        d = cl.as_dict()
        iae = [None if m is None or r is None else m / r - 1 for m, r in zip(d["iae_model"], d["iae_rig"])]
        out[name] = {"samples": lg.n, "rms": d["rms"], "iae": iae}
    return out


def summary(runs: dict) -> dict:
    worst = [max((math.inf if v["iae"][a] is None else abs(v["iae"][a])) for v in runs.values()) for a in range(2)]
    return {"pooled_rms": pooled([(v["samples"], v["rms"]) for v in runs.values()]), "iae_worst": worst}


def measure(args) -> dict:
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.manifest import read_manifest
    from heli_mj.sysid.member import identify_member

    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    data = Path(args.data)
    grid = [(FIT, FIT)] + [(p, y) for p in [FIT, *dampings(args.pitch, "pitch")]
                           for y in [FIT, *dampings(args.yaw, "yaw")] if (p, y) != (FIT, FIT)]  # fmt: skip
    manifests = sorted(data.rglob("log.toml"))
    logs = {p: read_manifest(p) for p in manifests}
    experiments = [e for e in CLOSED_LOOP if any(p.relative_to(data).parts[0] == e for p in manifests)]
    if len(experiments) < 2:
        raise SystemExit(f"{data}: needs closed-loop logs of both {' and '.join(CLOSED_LOOP)}")
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    folds = []
    with tempfile.TemporaryDirectory() as tmp:
        for held in experiments:
            train = [logs[p] for p in manifests if p.relative_to(data).parts[0] != held]
            fit = identify_member(train, rig_mjcf("aero"))
            name = lambda p: str(p.parent.relative_to(data))  # noqa: E731
            choose = [(name(p), logs[p]) for p in manifests if p.relative_to(data).parts[0] in experiments
                      and p.relative_to(data).parts[0] != held]  # fmt: skip
            judge = [(name(p), logs[p]) for p in manifests if p.relative_to(data).parts[0] == held]
            rows = []
            for creep in grid:
                s = summary(closed_loops(choose, fit.params, Path(tmp), creep))
                rows.append({"creep": list(creep), **s, "score": math.sqrt(s["pooled_rms"][0] * s["pooled_rms"][1])})
            best = min(rows, key=lambda r: r["score"])
            judged = {}
            for label, creep in (("fit", (FIT, FIT)), ("chosen", tuple(best["creep"]))):
                runs = closed_loops(judge, fit.params, Path(tmp), creep)
                judged[label] = {"creep": list(creep), **summary(runs), "logs": runs}
            folds.append({"held_out": held, "fit_status": fit.status, "fit_creep": [fit.params.creep_p,
                          fit.params.creep_y], "chosen_on": [n for n, _ in choose], "grid": rows,
                          "chosen": best["creep"], "left_out": judged})  # fmt: skip
    load_after = os.getloadavg()
    return {
        **run_record(load_before, load_after),
        "settings": {"pitch": args.pitch, "yaw": args.yaw},
        "seconds": time.perf_counter() - t0,
        "folds": folds,
    }


def render(r: dict) -> str:
    def mrad(v):
        return "∞" if v == math.inf else f"{1e3 * v:.3g}"

    def creep(c, own):
        return " / ".join(f"{own[a]:.3g} (the fit's)" if v == FIT else f"{v:g}" for a, v in enumerate(c))

    lines = [
        "# The Aero's closed loops with a friction that creeps (an experiment)",
        "",
        f"`python benchmarks/creep_study.py --data DIR --pitch {r['settings']['pitch']!r} --yaw "
        f"{r['settings']['yaw']!r}` ({r['date']}, commit {r['commit']}, {r['machine']['cpu']}, "
        f"{r['machine']['cpus']} CPUs, MuJoCo {r['machine']['mujoco']}; {r['seconds']:.0f} s). Per experiment of "
        "closed loops: the member fitted on every other log; the creep dampings (pitch / yaw, N·m·s) chosen by the "
        "other experiment's closed loops (lowest geometric mean of the pooled RMS), then judged on the loops left "
        "out.",
        "",
        load_note(r),
        "",
    ]
    for f in r["folds"]:
        own = f["fit_creep"]
        lines += [f"## Left out: {f['held_out']} (fit {f['fit_status']})", "",
                  "| creep, pitch / yaw [N·m·s] | chosen on: pooled RMS θ, φ [mrad] | worst IAE θ, φ |",
                  "|---|---|---|"]
        for g in f["grid"]:
            mark = " **chosen**" if g["creep"] == f["chosen"] else ""
            p, w = g["pooled_rms"], g["iae_worst"]
            lines.append(f"| {creep(g['creep'], own)}{mark} | {mrad(p[0])}, {mrad(p[1])} | "
                         f"{100 * w[0]:.0f} %, {100 * w[1]:.0f} % |")  # fmt: skip
        lines += ["", "| left out | creep, pitch / yaw [N·m·s] | pooled RMS θ, φ [mrad] | worst IAE θ, φ |",
                  "|---|---|---|---|"]  # fmt: skip
        for label, j in f["left_out"].items():
            p, w = j["pooled_rms"], j["iae_worst"]
            lines.append(f"| {label} | {creep(j['creep'], own)} | {mrad(p[0])}, {mrad(p[1])} | "
                         f"{100 * w[0]:.0f} %, {100 * w[1]:.0f} % |")  # fmt: skip
        lines.append("")
    return "\n".join(lines)


def add_arguments(ap) -> None:
    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--pitch", default="2,0.8,0.45,0.2,0.1",
                    help="the pitch friction's creep dampings to try, N·m·s, separated by ','")  # fmt: skip
    ap.add_argument("--yaw", default="2", help="the yaw friction's creep dampings to try, N·m·s, separated by ','")


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
