"""An experiment on the Aero's closed loops: a friction that creeps at rest, chosen by the loops and judged left out.

``python benchmarks/creep_study.py --data DIR [--pitch "2,0.8,0.45,0.2,0.1"] [--yaw "2"] [--locked LOG:AXIS,…]
[--out JSON] [--md FILE]``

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
left out, beside the fit's own. A run that diverges counts as an infinite error (its axis' pooled RMS too).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _choice import choose_and_judge, experiments_of, fold_lines, mrad, numbers, own_controllers  # noqa: E402
from _report import load_note, report_main, run_record  # noqa: E402
from bench_real_rig import locked_argument, locked_words  # noqa: E402

FIT = "fit"  # the grid's name for the fitted member's own creep (the preset's impedance)


def dampings(spec: str, what: str, allowed: tuple[float, float]) -> list[float]:
    """``"2,0.5"`` → ``[2.0, 0.5]`` N·m·s: one or more, each once, each within ``allowed`` (what MuJoCo's friction
    can be on that joint of the preset, :meth:`~heli_mj.model.params.RigParams.creep_range`)."""
    return numbers(spec, what, "creep dampings in N·m·s", allowed)


def closed_loops(logs: list, params, tmp: Path, creep: tuple) -> list[dict]:
    """Each closed-loop log's own controller on ``params`` with the creep dampings ``creep`` (pitch, yaw; FIT: the
    member's own), as :func:`bench_real_rig.closed_loop_summary` takes them."""
    from heli_mj.errors import ParameterError
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.model.terms import CREEPS
    from heli_mj.sysid.member import with_inertias
    from heli_mj.sysid.results import member_xml

    changes = {n: v for n, v in zip(CREEPS, creep) if v != FIT}
    mjcf = tmp / "member.xml"
    try:
        mjcf.write_text(member_xml(with_inertias(params, **changes), rig_mjcf("aero")), encoding="utf-8")
    except ParameterError as exc:  # a creep the fitted inertias cannot hold
        raise SystemExit(f"creep dampings {list(creep)}: {exc}") from None
    return own_controllers(logs, mjcf)


def measure(args) -> dict:
    from heli_mj import mjlog
    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params
    from heli_mj.model.terms import CREEPS
    from heli_mj.sysid.member import freed, identify_member

    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    data = Path(args.data)
    with mjlog.quiet():
        preset = rig_params(load_rig(rig_mjcf("aero")))
    pitch, yaw = (dampings(spec, what, preset.creep_range(a)) for a, (spec, what) in
                  enumerate(((args.pitch, "pitch"), (args.yaw, "yaw"))))  # fmt: skip
    grid = [(FIT, FIT)] + [(p, y) for p in [FIT, *pitch] for y in [FIT, *yaw] if (p, y) != (FIT, FIT)]
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    folds = choose_and_judge(data, grid, closed_loops, key="creep",
                             extra=lambda fit: {"fit_creep": [fit.params.creep_p, fit.params.creep_y]},
                             locked=args.locked)  # fmt: skip
    logs = experiments_of(data, args.locked)[1]
    # what the windows say of the creep: both freed beside the defaults on every log
    freed_fit = identify_member(list(logs.values()), rig_mjcf("aero"), params=freed("+" + ",".join(CREEPS)))
    windows = {"status": freed_fit.status, "iterations": freed_fit.fit["iterations"],
               "start": [getattr(freed_fit.base, n) for n in CREEPS],
               "end": [getattr(freed_fit.params, n) for n in CREEPS],
               "ci95": [freed_fit.ci95[n] for n in CREEPS],
               "weakly_determined": sorted(set(freed_fit.not_identifiable) & set(CREEPS))}  # fmt: skip
    load_after = os.getloadavg()
    return {
        **run_record(load_before, load_after),
        "settings": {"pitch": args.pitch, "yaw": args.yaw, "locked": list(args.locked)},
        "seconds": time.perf_counter() - t0,
        "folds": folds,
        "windows": windows,
    }


def render(r: dict) -> str:
    def creep(c, own):
        return " / ".join(f"{own[a]:.3g} (the fit's)" if v == FIT else f"{v:g}" for a, v in enumerate(c))

    lines = [
        "# The Aero's closed loops with a friction that creeps (an experiment)",
        "",
        f"`python benchmarks/creep_study.py --data DIR --pitch {r['settings']['pitch']!r} --yaw "
        f"{r['settings']['yaw']!r}{locked_words(r['settings'])}` ({r['date']}, commit {r['commit']}, "
        f"{r['machine']['cpu']}, "
        f"{r['machine']['cpus']} CPUs, MuJoCo {r['machine']['mujoco']}; {r['seconds']:.0f} s). Per experiment of "
        "closed loops: the member fitted on every other log; the creep dampings (pitch / yaw, N·m·s) chosen by the "
        "other experiment's closed loops (lowest geometric mean of the pooled RMS), then judged on the loops left "
        "out.",
        "",
        load_note(r),
        "",
    ]
    w = r["windows"]
    lines += [f"Freed beside the defaults on every log (`identify --rig aero DIR/*/log.toml DIR/*/*/log.toml --params "
              f"+creep_p,creep_y`: {w['status']}, {w['iterations']} iterations), the windows take the creep dampings "
              f"from {w['start'][0]:.4g} / {w['start'][1]:.4g} to {w['end'][0]:.4g} / {w['end'][1]:.4g} N·m·s "
              f"(95 %: {w['ci95'][0][0]:.3g}..{w['ci95'][0][1]:.3g} and {w['ci95'][1][0]:.3g}..{w['ci95'][1][1]:.3g}; "
              f"weakly determined: {', '.join(w['weakly_determined']) or 'none'}).", ""]  # fmt: skip
    for f in r["folds"]:
        lines += fold_lines(f, "creep", "creep, pitch / yaw [N·m·s]", lambda c, own=f["fit_creep"]: creep(c, own), mrad)
    return "\n".join(lines)


def add_arguments(ap) -> None:
    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--pitch", default="2,0.8,0.45,0.2,0.1",
                    help="the pitch friction's creep dampings to try, N·m·s, separated by ','")  # fmt: skip
    ap.add_argument("--yaw", default="2", help="the yaw friction's creep dampings to try, N·m·s, separated by ','")
    locked_argument(ap)


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
