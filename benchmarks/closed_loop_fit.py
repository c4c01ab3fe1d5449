"""An experiment on the Aero's physics: fit a few parameters by the closed loop itself, no window states at all.

``python benchmarks/closed_loop_fit.py --data DIR [--logs closed-loop-nominal/pd,closed-loop-nominal/pid]
[--params Mpp,Bp,gain_p,tau_p,By,Fy,gain_y] [--out JSON] [--md FILE]``

``identify --rig`` fits windows replayed open loop from states recovered from the logs. On a closed loop
logged through a quantised encoder and QUARC's filter, those states carry errors that pass into the
parameters (``tests/test_rig.py``: the pitch damping comes out far too high on generated logs). Here each
named log is instead simulated whole in closed loop with its own controller
(``examples/aero_double_integrator.py``, named by the log's folder), from rest, with the log's reference,
the Aero's encoders and filter (``heli_mj.sysid.closed_loop.predict_closed_loop``); the freed parameters
(log scale around the preset ``mjcf/aero.xml``) minimise the trajectories' squared error (every 5th
sample), by ``scipy.optimize.least_squares`` with finite differences of 3 % (the quantised loop is not
smooth on a finer scale). It then predicts every closed-loop log of the folder (those fitted and the others)
and the open-loop logs' windows and free runs (``heli_mj.sysid.member.predict_twin``), beside the preset.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _report import load_note, report_main, run_record  # noqa: E402
from bench_real_rig import COUNTS, EXAMPLE  # noqa: E402  (the logs' controllers and the Aero's encoders)


def _closed(lg, log_dir: Path, mjcf) -> dict:
    from heli_mj.sysid.closed_loop import predict_closed_loop

    return predict_closed_loop(lg, f"{EXAMPLE}:{log_dir.name.upper()}", mjcf=mjcf, encoder_counts=COUNTS).as_dict()


def evaluate(data: Path, mjcf) -> dict:
    """Every closed-loop log in closed loop and every open-loop log's windows and free run on ``mjcf``."""
    from heli_mj.model.mjcf import load_rig
    from heli_mj.model.params import rig_params
    from heli_mj.sysid.manifest import read_manifest
    from heli_mj.sysid.member import predict_twin

    params = rig_params(load_rig(mjcf))
    out = {}
    for p in sorted(data.rglob("log.toml")):
        key = str(p.parent.relative_to(data))
        lg = read_manifest(p)
        if lg.reference is not None:
            out[key] = {"closed_loop": _closed(lg, p.parent, mjcf)}
        else:
            r = predict_twin(lg, params, 1.0, mjcf=mjcf)
            out[key] = {"window_rms": r["window_rms"], "free_run_rms": r["free_run_rms"]}
    return out


def measure(args) -> dict:
    from scipy.optimize import least_squares

    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params
    from heli_mj.sysid.closed_loop import predict_closed_loop
    from heli_mj.sysid.manifest import read_manifest
    from heli_mj.sysid.member import with_inertias
    from heli_mj.sysid.results import member_xml

    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    data = Path(args.data)
    names = [n.strip() for n in args.params.split(",") if n.strip()]
    fitted = [(data / k, read_manifest(data / k / "log.toml")) for k in args.logs.split(",")]
    base = rig_params(load_rig(rig_mjcf("aero")))
    start = {n: (getattr(base, n) or 1e-4) for n in names}
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "aero_fit.xml"

        def model(z):
            return with_inertias(base, **{n: start[n] * float(np.exp(zi - 1.0)) for n, zi in zip(names, z)})

        def residual(z):
            path.write_text(member_xml(model(z), rig_mjcf("aero")), encoding="utf-8")
            out = []
            for folder, lg in fitted:
                cl = predict_closed_loop(lg, f"{EXAMPLE}:{folder.name.upper()}", mjcf=path, encoder_counts=COUNTS)
                out.append(np.nan_to_num((cl.predicted - cl.measured)[::5].ravel(), nan=1.0))
            return np.concatenate(out)

        res = least_squares(residual, np.ones(len(names)), diff_step=3e-2, max_nfev=args.max_nfev)
        found = model(res.x)
        path.write_text(member_xml(found, rig_mjcf("aero")), encoding="utf-8")
        ours = evaluate(data, path)
    preset = evaluate(data, rig_mjcf("aero"))
    load_after = os.getloadavg()
    return {
        **run_record(load_before, load_after),
        "settings": {"logs": args.logs, "params": names, "max_nfev": args.max_nfev},
        "seconds": time.perf_counter() - t0,
        "evaluations": int(res.nfev),
        "fit_rms": float(np.sqrt(np.mean(res.fun**2))),
        "params": {n: {"value": float(getattr(found, n)), "preset": float(getattr(base, n))} for n in names},
        "calibrated": ours,
        "preset": preset,
    }


def render(r: dict) -> str:
    def mrad(v):
        return "—" if v is None else f"{1e3 * v:.3g}"

    def pct(d, a):
        m, g = d["iae_model"][a], d["iae_rig"][a]
        return "—" if m is None or not g else f"{100 * (m / g - 1):+.0f} %"

    lines = [
        "# The Aero's parameters from its closed loops alone (an experiment)",
        "",
        f"`python benchmarks/closed_loop_fit.py --data DIR` ({r['date']}, commit {r['commit']}, "
        f"{r['machine']['cpu']}, {r['machine']['cpus']} CPUs, MuJoCo {r['machine']['mujoco']}; "
        f"{r['seconds']:.0f} s, {r['evaluations']} evaluations). Fitted on `{r['settings']['logs']}` by the closed "
        f"loop of each log's own controller (trajectory RMS {mrad(r['fit_rms'])} mrad at the end).",
        "",
        load_note(r),
        "",
        "| parameter | preset | from the closed loops |",
        "|---|---:|---:|",
    ]
    for n, v in r["params"].items():
        lines.append(f"| {n} | {v['preset']:.4g} | {v['value']:.4g} |")
    lines += ["", "| log | closed loop RMS θ, φ [mrad]: fitted | preset | IAE θ, φ vs rig: fitted | preset |",
              "|---|---|---|---|---|"]  # fmt: skip
    opened = []
    for key, ours in r["calibrated"].items():
        theirs = r["preset"][key]
        if "closed_loop" in ours:
            a, b = ours["closed_loop"], theirs["closed_loop"]
            lines.append(f"| {key} | {mrad(a['rms'][0])}, {mrad(a['rms'][1])} | {mrad(b['rms'][0])}, "
                         f"{mrad(b['rms'][1])} | {pct(a, 0)}, {pct(a, 1)} | {pct(b, 0)}, {pct(b, 1)} |")  # fmt: skip
        else:
            opened.append((key, ours, theirs))
    lines += ["", "| open-loop log | windows θ, φ [mrad]: fitted | preset | free run: fitted | preset |",
              "|---|---|---|---|---|"]  # fmt: skip
    for key, a, b in opened:
        lines.append(f"| {key} | {mrad(a['window_rms'][0])}, {mrad(a['window_rms'][1])} | "
                     f"{mrad(b['window_rms'][0])}, {mrad(b['window_rms'][1])} | {mrad(a['free_run_rms'][0])}, "
                     f"{mrad(a['free_run_rms'][1])} | {mrad(b['free_run_rms'][0])}, {mrad(b['free_run_rms'][1])} |")
    lines += ["", "Rates given alone (the coupling logs' yaw) are in mrad/s."]
    return "\n".join(lines) + "\n"


def add_arguments(ap) -> None:
    from heli_mj.argtypes import positive_int

    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--logs", default="closed-loop-nominal/pd,closed-loop-nominal/pid",
                    help="the closed-loop logs fitted (folders under --data)")  # fmt: skip
    ap.add_argument("--params", default="Mpp,Bp,gain_p,tau_p,By,Fy,gain_y", help="the parameters freed")
    ap.add_argument("--max-nfev", type=positive_int, default=100, help="largest number of closed-loop evaluations")


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
