"""An experiment on the Aero's closed loops: friction that holds more at rest than it takes sliding, judged left out.

``python benchmarks/stiction_study.py --data DIR [--pitch "0.25,0.5,0.75"] [--yaw "0.25,0.5,0.75"] [--speed 0.02]
[--locked LOG:AXIS,…] [--out JSON] [--md FILE]``

A joint's friction may hold more at rest than it takes once it slides (``heli_mj.model.params.RigParams.stiction_p``,
``stiction_y``: MuJoCo's ``frictionloss`` is the level at rest, and a passive torque gives back the stiction along
a Stribeck curve as the joint speeds up past ``--speed``). The fit's Coulomb level is one level for both: the free
swing and the coasting yaw slide through it, the closed loops at rest stick inside it. So here the closed loops ask
whether part of it is stiction, by ``_choice.choose_and_judge`` (the protocol of ``creep_study.py``): per
closed-loop experiment, the member fitted on every other log; every pair of shares of each joint's fitted Coulomb
level made stiction (``--pitch`` × ``--yaw``, and 0: the level at rest kept, the sliding friction the rest of it)
runs the other experiment's closed loops (each log's own controller, with aero.xml's torque ripple); the pair with
the lowest geometric mean of the pooled RMS is judged on the loops left out.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _choice import choose_and_judge, fold_lines, mrad, numbers, own_controllers, pair, pair_grid  # noqa: E402
from _report import heading, report_main, run_record  # noqa: E402
from bench_real_rig import locked_argument, locked_words  # noqa: E402

PITCH, YAW, SPEED = "0.25,0.5,0.75", "0.25,0.5,0.75", 0.02
"""The shares of each joint's fitted Coulomb level tried as stiction beside 0 (``--pitch``, ``--yaw``), and the
Stribeck speed, rad/s (``--speed``)."""


def shares(spec: str, what: str) -> list[float]:
    """``"0.25,0.5"`` → ``[0.25, 0.5]``: one or more shares, each once, each within 0..1 (1: no sliding friction)."""
    return numbers(spec, what, "shares of the fitted Coulomb level", (0.0, 1.0))



def sticking(params, share: tuple, speed: float):
    """``params`` with ``share`` (pitch, yaw) of each joint's Coulomb level as stiction (the level at rest kept), at
    the Stribeck speed ``speed``, and aero.xml's torque ripple (the folds are fitted without it)."""
    import dataclasses

    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params
    from heli_mj.model.terms import RIPPLE_FIELDS

    shipped = rig_params(load_rig(rig_mjcf("aero")))
    return dataclasses.replace(
        params, **{n: getattr(shipped, n) for n in RIPPLE_FIELDS},
        Fp=(1 - share[0]) * params.Fp, stiction_p=share[0] * params.Fp, stribeck_p=speed,
        Fy=(1 - share[1]) * params.Fy, stiction_y=share[1] * params.Fy, stribeck_y=speed,
    )  # fmt: skip


def runner(speed: float):
    """The closed loops of :func:`_choice.choose_and_judge` at the Stribeck speed ``speed``."""

    def closed_loops(logs: list, params, tmp: Path, share: tuple) -> list[dict]:
        from heli_mj.model.mjcf import rig_mjcf
        from heli_mj.sysid.results import member_xml

        mjcf = tmp / "member.xml"
        mjcf.write_text(member_xml(sticking(params, share, speed), rig_mjcf("aero")), encoding="utf-8")
        return own_controllers(logs, mjcf)

    return closed_loops


def measure(args) -> dict:
    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise SystemExit(f"--speed {args.speed!r}: the Stribeck speed, rad/s, > 0")
    candidates = pair_grid(shares(args.pitch, "pitch"), shares(args.yaw, "yaw"))
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    folds = choose_and_judge(Path(args.data), candidates, runner(args.speed), key="share",
                             extra=lambda fit: {"coulomb": [fit.params.Fp, fit.params.Fy]},
                             locked=args.locked)  # fmt: skip
    load_after = os.getloadavg()
    return {**run_record(load_before, load_after), "settings": {"pitch": args.pitch, "yaw": args.yaw,
                                                                "speed_rad_s": args.speed,
                                                                "locked": list(args.locked)},
            "seconds": time.perf_counter() - t0, "folds": folds}  # fmt: skip


HEADER = "stiction, share of the Coulomb level: pitch / yaw"


def render(r: dict) -> str:
    s = r["settings"]
    lines = heading(
        "The Aero's closed loops with stiction (an experiment)",
        f"python benchmarks/stiction_study.py --data DIR --pitch {s['pitch']!r} --yaw {s['yaw']!r} --speed "
        f"{s['speed_rad_s']:g}{locked_words(s)}", r,
        "Per experiment of closed loops: the member fitted on every other log; the share of each joint's fitted "
        "Coulomb level that is stiction (the level at rest kept, the sliding friction the rest; Stribeck speed "
        f"{s['speed_rad_s']:g} rad/s) chosen by the other experiment's closed loops (lowest geometric mean of the "
        "pooled RMS), then judged on the loops left out. Every loop runs with aero.xml's torque ripple.",
    )  # fmt: skip
    for f in r["folds"]:
        c = f["coulomb"]
        lines += [f"The fold's Coulomb levels: pitch {1e3 * c[0]:.3g}, yaw {1e3 * c[1]:.3g} mN·m.", ""]
        lines += fold_lines(f, "share", HEADER, pair, mrad, first="none")
    return "\n".join(lines)


def add_arguments(ap) -> None:
    from heli_mj.argtypes import finite_positive

    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--pitch", default=PITCH, help="the pitch friction's stiction shares to try (beside 0), ','")
    ap.add_argument("--yaw", default=YAW, help="the yaw friction's stiction shares to try (beside 0), ','")
    ap.add_argument("--speed", type=finite_positive("a finite Stribeck speed (rad/s)"), default=SPEED,
                    help="the Stribeck speed, rad/s (default 0.02)")  # fmt: skip
    locked_argument(ap)


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
