"""An experiment on the Aero's closed loops: the rotors' torque ripple, chosen by the loops and judged left out.

``python benchmarks/ripple_study.py --data DIR [--pitch-rotor "1,2,3,4,5"] [--yaw-rotor "0.5,1,2"]
[--locked LOG:AXIS,…] [--out JSON] [--md FILE]``

A rotor's drag and its motor's torque are not smooth: about its own axis each rotor torques the beam by
``r·a·|a|·sin(Ω·t + φ)`` (``heli_mj.model.params.RigParams.ripple_p``, ``ripple_y``; ``a`` its speed state in
volts). The main (pitch) rotor's axis is the beam's normal, so its ripple shakes the yaw; the tail (yaw) rotor's is
the pitch axis, so its ripple shakes the pitch. A shake larger than a joint's Coulomb level keeps it from sticking
(``benchmarks/dither_study.md``: a sine torque added to the model's closed loops, judged left out, helps both
experiments). A ripple of 1e-5 N·m/V² at hover moves the beam by a few µrad, far under an encoder count: the
fit's windows cannot see it, so here the closed loops choose it, by ``_choice.choose_and_judge`` (the protocol of
``creep_study.py``): per closed-loop experiment, the member fitted on every other log; every pair of ripples
(``--pitch-rotor`` × ``--yaw-rotor``, ×1e-5 N·m/V², and 0) runs the other experiment's closed loops (each log's own
controller); the pair with the lowest geometric mean of the pooled RMS is judged on the loops left out. Each
ripple turns at the frequency and phase aero.xml gives it (its rotor's speed at rest on the reference, held there;
``mjcf/README.md``, "Torque ripple"): only the amplitudes are chosen.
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

from _choice import (  # noqa: E402
    choose,
    choose_and_judge,
    experiments_of,
    fold_lines,
    grid_lines,
    mrad,
    numbers,
    own_controllers,
    pair,
    without_ripple,
)
from _choice import pair_grid as grid  # noqa: E402  (bench_real_rig takes the study's grid from here)
from _report import heading, report_main, run_record  # noqa: E402
from bench_real_rig import locked_argument, locked_words  # noqa: E402

SCALE = 1e-5  # N·m/V²: the grid's unit

PITCH_ROTOR, YAW_ROTOR = "1,2,3,4,5", "0.5,1,2"
"""The ripples tried beside 0 (×:data:`SCALE` N·m/V²), the defaults of ``--pitch-rotor`` and ``--yaw-rotor``."""



def levels(spec: str, what: str) -> list[float]:
    """``"1,2"`` → ``[1.0, 2.0]`` (×:data:`SCALE` N·m/V²): one or more, each > 0, finite and once."""
    return numbers(spec, what, "ripples in 1e-5 N·m/V²")


def rippled(params, ripple: tuple):
    """``params`` with the rotors' ripple amplitudes ``ripple`` (pitch rotor, yaw rotor; ×:data:`SCALE` N·m/V²), at
    the frequencies and phases ``params`` has (aero.xml's: :func:`_choice.without_ripple` keeps them)."""
    import dataclasses

    return dataclasses.replace(params, ripple_p=SCALE * ripple[0], ripple_y=SCALE * ripple[1])


def closed_loops(logs: list, params, tmp: Path, ripple: tuple) -> list[dict]:
    """Each closed-loop log's own controller on ``params`` with the ripple ``ripple``, as
    :func:`_choice.summary` takes them."""
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.results import member_xml

    mjcf = tmp / "member.xml"
    mjcf.write_text(member_xml(rippled(params, ripple), rig_mjcf("aero")), encoding="utf-8")
    return own_controllers(logs, mjcf)


def windows(logs: dict, params, ripple: tuple) -> dict:
    """The 1-s windows' RMS pooled over every log (pitch, yaw; rates where a log gives its axis by its rate alone
    are left out), without and with ``ripple``, on ``params``: what the fit's windows see of it."""
    import numpy as np

    from heli_mj.sysid.member import predict_twin

    out = {}
    for label, p in (("none", rippled(params, (0.0, 0.0))), ("chosen", rippled(params, ripple))):
        num, den = np.zeros(2), np.zeros(2)
        for lg in logs.values():
            r = predict_twin(lg, p, 1.0)
            for a in range(2):
                if r["window_rms"][a] is not None and not lg.rate_only[a]:
                    num[a] += lg.n * r["window_rms"][a] ** 2
                    den[a] += lg.n
        out[label] = [float(math.sqrt(n / d)) if d else None for n, d in zip(num, den)]
    return out


def measure(args) -> dict:
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.member import identify_member

    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    data = Path(args.data)
    pitch, yaw = levels(args.pitch_rotor, "pitch-rotor"), levels(args.yaw_rotor, "yaw-rotor")
    candidates = grid(pitch, yaw)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    folds = choose_and_judge(data, candidates, closed_loops, key="ripple", locked=args.locked)
    manifests, logs, experiment, experiments = experiments_of(data, args.locked)
    # every log: the fit as `identify --rig aero` gives it, the ripple chosen by every closed loop (aero.xml's)
    loops = [(str(p.parent.relative_to(data)), logs[p]) for p in manifests if experiment[p] in experiments]
    with tempfile.TemporaryDirectory() as tmp:  # the fit as identify gives it on aero.xml less its ripple
        whole = identify_member(list(logs.values()), without_ripple(rig_mjcf("aero"), Path(tmp) / "aero.xml"))
        rows, best = choose(loops, whole.params, Path(tmp), candidates, closed_loops, "ripple")
    load_after = os.getloadavg()
    return {
        **run_record(load_before, load_after),
        "settings": {"pitch_rotor": args.pitch_rotor, "yaw_rotor": args.yaw_rotor, "locked": list(args.locked),
                     "scale_Nm_per_V2": SCALE,
                     "omega_rad_s": [whole.params.ripple_w_p, whole.params.ripple_w_y],
                     "phase_rad": [whole.params.ripple_phase_p, whole.params.ripple_phase_y]},
        "seconds": time.perf_counter() - t0,
        "folds": folds,
        "every_log": {"fit": whole.status, "iterations": whole.fit["iterations"], "grid": rows, "chosen": best},
        "windows": {"fit": whole.status, "ripple": best, **windows(logs, whole.params, tuple(best))},
    }


HEADER = "ripple, pitch / yaw rotor [1e-5 N·m/V²]"


def render(r: dict) -> str:
    s = r["settings"]
    lines = heading(
        "The Aero's closed loops with the rotors' torque ripple (an experiment)",
        f"python benchmarks/ripple_study.py --data DIR --pitch-rotor {s['pitch_rotor']!r} --yaw-rotor "
        f"{s['yaw_rotor']!r}{locked_words(s)}", r,
        "Per experiment of closed loops: the member fitted on every other log; the ripples of the pitch and yaw "
        f"rotors (×1e-5 N·m/V²; at {s['omega_rad_s'][0]:.0f} and {s['omega_rad_s'][1]:.0f} rad/s) chosen by the other "
        "experiment's closed loops (lowest geometric mean of the pooled RMS), then judged on the loops left out. The "
        "pitch rotor's ripple shakes the yaw, the yaw rotor's the pitch.",
    )  # fmt: skip
    w = r["windows"]
    e = r["every_log"]
    lines += [f"## Every log: the ripple aero.xml takes ({e['fit']}, {e['iterations']} iterations)", "",
              "The member fitted on every log; the ripple chosen by every closed loop.", "",
              *grid_lines(e["grid"], e["chosen"], "ripple", HEADER, pair, mrad, on="pooled RMS θ, φ [mrad]"), ""]
    lines += [f"On that member, its ripple ({w['ripple'][0]:g} / "
              f"{w['ripple'][1]:g}) moves the 1-s windows pooled over every log from {mrad(w['none'][0])} / "
              f"{mrad(w['none'][1])} to {mrad(w['chosen'][0])} / {mrad(w['chosen'][1])} mrad: the windows do not "
              "see it.", ""]  # fmt: skip
    for f in r["folds"]:
        lines += fold_lines(f, "ripple", HEADER, pair, mrad, first="none")
    return "\n".join(lines)


def add_arguments(ap) -> None:
    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--pitch-rotor", default=PITCH_ROTOR,
                    help="the pitch rotor's ripples to try (beside 0), 1e-5 N·m/V², separated by ','")  # fmt: skip
    ap.add_argument("--yaw-rotor", default=YAW_ROTOR,
                    help="the yaw rotor's ripples to try (beside 0), 1e-5 N·m/V², separated by ','")  # fmt: skip
    locked_argument(ap)


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
