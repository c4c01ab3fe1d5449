"""An experiment on the Aero's closed loops at rest: does a vibration the model lacks explain them?

``python benchmarks/dither_study.py --data DIR [--amplitudes "0,0;1,1;3,3;5,3"] [--choose-pitch "1,2,3"]
[--choose-yaw "1,2,3,5"] [--frequency 170] [--out JSON] [--md FILE]``

At rest on its reference the rig's volts keep varying; the calibrated model's continuous loops settle inside
their Coulomb friction (``benchmarks/real_rig.md``, "At rest on the reference"). The spinning rotors shake the
rig; the family has no such vibration. Here the model calibrated on every log of DIR (``identify --rig aero``'s
defaults, as a user would take it home) runs each closed-loop log's own controller
(``examples/aero_double_integrator.py``, named by the log's folder) with a sine torque added on each axis
(``heli_mj.sysid.closed_loop.predict_closed_loop``'s ``disturbance``, which enters as ``−d``, the thesis' sign:
the sign of a sine is its phase): ``A·sin(ω t)`` in pitch and ``A·sin(1.13·ω t + 1)`` in yaw (two frequencies,
so the axes do not shake in step), on from the reference's first step (before it the rotors are still on every
shared log but the added-mass PD's, whose volts move from 0.26 s), for each pair of amplitudes ``A`` (mN·m, pitch
and yaw). A run that diverges counts as an infinite error.
Those figures are in-sample (the calibration saw these logs) and the shake is not fitted with the parameters.
So the shake is then judged on logs left out, as ``creep_study.py`` judges the creep (``_choice.choose_and_judge``):
per closed-loop experiment, the member fitted on every other log, each pair of ``--choose-pitch`` × ``--choose-yaw``
(and 0) run on the other experiment's loops, the pair with the lowest geometric mean of the pooled RMS judged on
the loops left out beside no shake. A lead for the family's physics, not a model of it.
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

from _choice import choose_and_judge, fold_lines, mrad, numbers  # noqa: E402
from _report import load_note, report_main, run_record  # noqa: E402
from bench_real_rig import COUNTS, EXAMPLE, reference_moves, settled, volts_sd  # noqa: E402

SMOOTH = ("pd", "pid", "cft")  # the continuous laws (the robust finite-time ones switch their integrators' sign)
YAW_RATIO = 1.13  # the yaw shake's frequency over the pitch one's


def amplitudes(spec: str) -> list[tuple[float, float]]:
    """``"0,0;3,3"`` → ``[(0.0, 0.0), (3e-3, 3e-3)]`` N·m (pitch, yaw)."""
    out = []
    for pair in spec.split(";"):
        try:
            a = [float(v) * 1e-3 for v in pair.split(",")]
        except ValueError:
            a = []
        if len(a) != 2 or not all(math.isfinite(v) and v >= 0 for v in a):
            raise SystemExit(f"--amplitudes {spec!r}: pairs 'pitch,yaw' of mN·m >= 0, separated by ';'")
        out.append((a[0], a[1]))
    return out


def levels(spec: str, what: str) -> list[float]:
    """``"1,2,3"`` → ``[1.0, 2.0, 3.0]`` mN·m: one or more shake amplitudes, each > 0 and once."""
    return numbers(spec, what, "shake amplitudes in mN·m")


def _err(v) -> float:
    """A figure of a run, or infinity where the run diverged (None)."""
    return math.inf if v is None else float(v)


def shaken_loop(lg, log_dir: Path, mjcf: Path, amp: tuple[float, float], omega: float):
    """One closed-loop log's :class:`~heli_mj.sysid.closed_loop.ClosedLoop` with the shake ``amp`` (N·m) at
    ``omega`` (rad/s), on from the reference's first step."""
    from heli_mj.sim.scenario import Disturbance
    from heli_mj.sysid.closed_loop import predict_closed_loop

    moved = reference_moves(lg.reference)
    start = float(lg.t[moved[0]] - lg.t[0]) if moved.size else 0.0
    shake = Disturbance(type="sine", amplitude=amp, frequency=(omega, YAW_RATIO * omega), phase=(0.0, 1.0),
                        start=start) if any(amp) else None  # fmt: skip
    return predict_closed_loop(lg, f"{EXAMPLE}:{log_dir.name.upper()}", mjcf=mjcf, encoder_counts=COUNTS,
                               disturbance=shake)  # fmt: skip


def shaken(lg, log_dir: Path, mjcf: Path, amp: tuple[float, float], omega: float) -> dict:
    """One closed-loop log's prediction with the shake ``amp`` (N·m) at ``omega`` (rad/s)."""
    cl = shaken_loop(lg, log_dir, mjcf, amp, omega)
    d = cl.as_dict()
    k = settled(cl)
    return {"rms": d["rms"], "iae_model": d["iae_model"], "iae_rig": d["iae_rig"],
            "settled_volts_sd": {"rig": volts_sd(cl.volts_log, k), "model": volts_sd(cl.volts_model, k)}}


def fold_runs(omega: float):
    """The runner :func:`_choice.choose_and_judge` takes: each ``(name, log)`` on the fold's ``params`` with a shake
    of ``amp_mnm`` (mN·m, pitch and yaw)."""
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.results import member_xml

    def run(logs: list, params, tmp: Path, amp_mnm: tuple) -> list[dict]:
        mjcf = tmp / "member.xml"
        mjcf.write_text(member_xml(params, rig_mjcf("aero")), encoding="utf-8")
        out = []
        for name, lg in logs:
            cl = shaken_loop(lg, Path(name), mjcf, (1e-3 * amp_mnm[0], 1e-3 * amp_mnm[1]), omega)
            out.append({"log": name, "samples": lg.n,
                        "closed_loop": {"controller": Path(name).name, "heli_mj": cl.as_dict()}})  # fmt: skip
        return out

    return run


def rig_settled(logs: dict) -> dict:
    """The rig's Vp standard deviation at rest, ``[least, largest]`` V, under the continuous laws (``smooth``) and
    the robust finite-time ones (``robust``)."""
    out = {}
    for name, pick in (("smooth", True), ("robust", False)):
        v = [_err(x["settled_volts_sd"]["rig"][0]) for k, x in logs.items() if (k.rsplit("/", 1)[-1] in SMOOTH) == pick]
        out[name] = [min(v), max(v)] if v else [math.nan, math.nan]
    return out


def measure(args) -> dict:
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.manifest import read_manifest
    from heli_mj.sysid.member import identify_member
    from heli_mj.sysid.results import member_xml

    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    data = Path(args.data)
    pairs = amplitudes(args.amplitudes)
    pitch, yaw = (levels(spec, what) for spec, what in ((args.choose_pitch, "choose-pitch"),
                                                        (args.choose_yaw, "choose-yaw")))  # fmt: skip
    grid = [(0.0, 0.0)] + [(a, b) for a in [0.0, *pitch] for b in [0.0, *yaw] if (a, b) != (0.0, 0.0)]
    manifests = sorted(data.rglob("log.toml"))
    closed = [(p, read_manifest(p)) for p in manifests]
    closed = [(p, lg) for p, lg in closed if lg.reference is not None]
    if not closed:
        raise SystemExit(f"{data}: no closed-loop logs (manifests with theta_ref, phi_ref)")
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    fit = identify_member(manifests, rig_mjcf("aero"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        mjcf = Path(tmp) / "aero_identified.xml"
        mjcf.write_text(member_xml(fit.params, rig_mjcf("aero")), encoding="utf-8")
        for amp in pairs:
            logs = {str(p.parent.relative_to(data)): shaken(lg, p.parent, mjcf, amp, args.frequency)
                    for p, lg in closed}  # fmt: skip
            n = {str(p.parent.relative_to(data)): lg.n for p, lg in closed}
            pooled = [math.sqrt(sum(n[k] * _err(v["rms"][a]) ** 2 for k, v in logs.items()) / sum(n.values()))
                      for a in range(2)]  # fmt: skip
            worst = [max(abs(_err(v["iae_model"][a]) / v["iae_rig"][a] - 1) for v in logs.values()) for a in range(2)]
            vp = {k: _err(v["settled_volts_sd"]["model"][0]) for k, v in logs.items()}
            smooth = [x for k, x in vp.items() if k.rsplit("/", 1)[-1] in SMOOTH]
            robust = [x for k, x in vp.items() if k.rsplit("/", 1)[-1] not in SMOOTH] or [math.nan]
            rows.append({"amplitude_mNm": [1e3 * a for a in amp], "pooled_rms": pooled, "iae_worst": worst,
                         "smooth_settled_vp_sd": [min(smooth), max(smooth)],
                         "robust_settled_vp_sd": [min(robust), max(robust)], "logs": logs})  # fmt: skip
    # left out: each experiment's loops choose the shake on the fold fitted without the other, judged on the other
    folds = choose_and_judge(data, grid, fold_runs(args.frequency), key="amplitude_mNm")
    load_after = os.getloadavg()
    return {
        **run_record(load_before, load_after),
        "settings": {"amplitudes": args.amplitudes, "frequency_rad_s": args.frequency, "yaw_ratio": YAW_RATIO,
                     "choose_pitch": args.choose_pitch, "choose_yaw": args.choose_yaw},
        "seconds": time.perf_counter() - t0,
        "fit": {"status": fit.status, "iterations": fit.fit["iterations"]},
        "rig_settled_vp_sd": rig_settled(rows[0]["logs"]),
        "rows": rows,
        "folds": folds,
    }


def render(r: dict) -> str:
    lines = [
        "# The Aero's closed loops with a shake the model lacks (an experiment)",
        "",
        f"`python benchmarks/dither_study.py --data DIR` ({r['date']}, commit {r['commit']}, {r['machine']['cpu']}, "
        f"{r['machine']['cpus']} CPUs, MuJoCo {r['machine']['mujoco']}; {r['seconds']:.0f} s). The model calibrated "
        f"on every log ({r['fit']['status']}, {r['fit']['iterations']} iterations); each closed-loop log's own "
        f"controller with a sine torque of the amplitudes below on each axis, {r['settings']['frequency_rad_s']:g} "
        f"rad/s in pitch and {r['settings']['yaw_ratio']:g}× that in yaw, from the reference's first step. "
        "In-sample, the shake not fitted; then judged on logs left out (below).",
        "",
        load_note(r),
        "",
        "| shake, pitch / yaw [mN·m] | pooled RMS θ, φ [mrad] | worst IAE θ, φ vs rig | at rest, Vp sd: the "
        "continuous laws [V] | the robust finite-time laws [V] |",
        "|---|---|---|---|---|",
    ]
    for row in r["rows"]:
        a, p, w, s = row["amplitude_mNm"], row["pooled_rms"], row["iae_worst"], row["smooth_settled_vp_sd"]
        q = row["robust_settled_vp_sd"]
        lines.append(f"| {a[0]:g} / {a[1]:g} | {mrad(p[0])}, {mrad(p[1])} | {100 * w[0]:.0f} %, {100 * w[1]:.0f} % | "
                     f"{s[0]:.2f}–{s[1]:.2f} | {q[0]:.2f}–{q[1]:.2f} |")  # fmt: skip
    rig = r["rig_settled_vp_sd"]
    lines += ["", f"The rig at rest: Vp sd {rig['smooth'][0]:.2f}–{rig['smooth'][1]:.2f} V under the continuous "
              f"laws, {rig['robust'][0]:.2f}–{rig['robust'][1]:.2f} V under the robust finite-time ones.", "",
              "| log | " + " | ".join(f"{a['amplitude_mNm'][0]:g} / {a['amplitude_mNm'][1]:g}: RMS θ, φ [mrad]"
                                      for a in r["rows"]) + " |",
              "|---|" + "---|" * len(r["rows"])]  # fmt: skip
    for key in r["rows"][0]["logs"]:
        cells = [", ".join("—" if v is None else mrad(v) for v in row["logs"][key]["rms"]) for row in r["rows"]]
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    for f in r.get("folds", []):
        lines += ["", *fold_lines(f, "amplitude_mNm", "shake, pitch / yaw [mN·m]", lambda c: f"{c[0]:g} / {c[1]:g}",
                                  mrad, first="none")[:-1]]  # fmt: skip
    return "\n".join(lines) + "\n"


def add_arguments(ap) -> None:
    from heli_mj.argtypes import finite_positive

    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--amplitudes", default="0,0;1,1;3,3;5,3",
                    help="pairs 'pitch,yaw' of the shake's amplitude, mN·m, separated by ';' (0,0: none)")  # fmt: skip
    ap.add_argument("--choose-pitch", default="1,2,3",
                    help="left out: the pitch shakes the folds choose from (beside 0), mN·m, separated by ','")
    ap.add_argument("--choose-yaw", default="1,2,3,5",
                    help="left out: the yaw shakes the folds choose from (beside 0), mN·m, separated by ','")
    ap.add_argument("--frequency", type=finite_positive("a finite frequency (rad/s)"), default=170.0,
                    help="the pitch shake's frequency, rad/s (default 170: a rotor at about 10 V)")  # fmt: skip


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
