"""Does the Aero ask for a damping that grows with its rotors' speed (an experiment)?

``python benchmarks/inflow_study.py --data DIR [--levels 0,0.002,…] [--locked LOG:AXIS,…] [--out JSON]
[--md FILE]``

A propeller whose hub moves along its own axis meets the air coming at it and loses thrust in proportion to its
speed and the hub's (``inflow_p``, ``inflow_y``: ``mjcf/README.md``, "Inflow damping"). With the rotors spinning
the beam then swings against more damping than with them still, which would take up what the closed loops ask of
the pitch friction beyond the free swing's (``docs/identification.md``, "One log pulls the pitch friction"). Two
tests on the member (``mjcf/aero.xml``, ``identify --rig aero``'s defaults): freed beside the defaults on every log,
where the fit takes the two; and held at each of ``--levels`` (N·s/m per V, both rotors) while every log but
``pitch-impulse`` is fitted, that fit's pitch friction and damping and ``pitch-impulse``'s 1-s windows and free run
as ``heli-mj predict`` gives them (the level 0 is ``friction_pull.py``'s fit of the closed loops whole).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _choice import experiments_of, mrad  # noqa: E402
from _report import heading, report_main, run_record  # noqa: E402
from bench_real_rig import locked_argument, locked_words  # noqa: E402

LEVELS = (0.0, 2e-3, 5e-3, 1e-2, 2e-2)
"""The inflow dampings held, N·s/m per V (both rotors); the result gives the pitch damping each adds per volt of
the main rotor's speed (``level·Npp²``, the member's arm), beside the fits' viscous damping."""
IMPULSE = "pitch-impulse"
FREED = ("inflow_p", "inflow_y")


def member_with(level: float, folder: Path) -> Path:
    """``aero.xml`` with both rotors' inflow damping at ``level``, written into ``folder`` (at 0 ``aero.xml``
    itself)."""
    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params
    from heli_mj.sysid.results import member_xml

    base = rig_mjcf("aero")
    if level == 0.0:
        return Path(base)
    path = folder / f"aero_inflow_{level:g}.xml"
    p = dataclasses.replace(rig_params(load_rig(base)), inflow_p=level, inflow_y=level)
    path.write_text(member_xml(p, base), encoding="utf-8")
    return path


def measure(args) -> dict:
    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params
    from heli_mj.sysid.member import MEMBER_DEFAULT, ZERO_START, identify_member, predict_twin

    manifests, logs, experiment, _ = experiments_of(Path(args.data), args.locked)
    impulse = [logs[p] for p in manifests if experiment[p] == IMPULSE]
    if len(impulse) != 1:
        raise SystemExit(f"{args.data}: needs the one log of {IMPULSE} (its free swing is what this study predicts)")
    others = [logs[p] for p in manifests if experiment[p] != IMPULSE]
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    free = identify_member([logs[p] for p in manifests], rig_mjcf("aero"), params=(*MEMBER_DEFAULT, *FREED))
    freed = {"status": free.status, "iterations": free.fit["iterations"], "residual": free.fit["rms"],
             "Fp": free.params.Fp,
             "params": {n: {"start": ZERO_START[n], "value": getattr(free.params, n), "ci95": list(free.ci95[n]),
                            "weakly_determined": n in free.not_identifiable} for n in FREED}}  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory(prefix="heli-mj-inflow-") as tmp:
        for level in args.levels:
            member = member_with(level, Path(tmp))
            fit = identify_member(others, member)
            pred = predict_twin(impulse[0], fit.params, 1.0, mjcf=member)
            rows.append({"level": level, "logs": len(others), "fit_status": fit.status,
                         "iterations": fit.fit["iterations"], "Fp": fit.params.Fp, "Bp": fit.params.Bp,
                         "residual": fit.fit["rms"], "impulse_windows": pred["window_rms"][0],
                         "impulse_free_run": pred["free_run_rms"][0]})  # fmt: skip
    load_after = os.getloadavg()
    arm = rig_params(load_rig(rig_mjcf("aero"))).Npp  # m: the main rotor's hub speed along its axis per rad/s
    for row in rows:
        row["pitch_damping_per_volt"] = row["level"] * arm * arm  # N·m·s per V of the main rotor's speed
    return {**run_record(load_before, load_after),
            "settings": {"levels": list(args.levels), "locked": list(args.locked)},
            "seconds": time.perf_counter() - t0, "freed": freed, "held": rows}  # fmt: skip


def render(r: dict) -> str:
    levels = ",".join(f"{v:g}" for v in r["settings"]["levels"])
    lines = heading(
        "Does the Aero ask for a damping that grows with its rotors' speed (an experiment)?",
        f"python benchmarks/inflow_study.py --data DIR --levels {levels}{locked_words(r['settings'])}", r,
        "The member (aero.xml, identify --rig aero's defaults) with both rotors' inflow damping freed beside the "
        "defaults on every log; then held at each level while every log but pitch-impulse is fitted: the pitch "
        "friction, its damping, the residual, and pitch-impulse's 1-s windows and free run (heli-mj predict's "
        "figures, the impulse left out).",
    )  # fmt: skip
    f = r["freed"]
    lines += ["## Freed on every log", "",
              f"{f['status']} in {f['iterations']} iterations, residual θ, φ "
              f"{', '.join(mrad(v) for v in f['residual'])} mrad, Fp {1e3 * f['Fp']:.3g} mN·m.", "",
              "| parameter | start [N·s/m per V] | fitted | 95 % interval | weakly determined |",
              "|---|---:|---:|---|---|"]
    for n, q in f["params"].items():
        lines.append(f"| {n} | {q['start']:.3g} | {q['value']:.3g} | {q['ci95'][0]:.3g} – {q['ci95'][1]:.3g} | "
                     f"{'yes' if q['weakly_determined'] else 'no'} |")  # fmt: skip
    lines += ["", "## Held, pitch-impulse left out", "",
              "| inflow damping [N·s/m per V] | its pitch damping [1e-3 N·m·s per V] | logs | fit | iterations | "
              "Fp [mN·m] | Bp [1e-3 N·m·s] | residual θ, φ [mrad] | pitch-impulse: windows θ [mrad] | "
              "free run θ [mrad] |",
              "|---:|---:|---:|---|---:|---:|---:|---|---:|---:|"]  # fmt: skip
    for h in r["held"]:
        res = ", ".join(mrad(v) for v in h["residual"])
        lines.append(f"| {h['level']:g} | {1e3 * h['pitch_damping_per_volt']:.3g} | {h['logs']} | {h['fit_status']} | "
                     f"{h['iterations']} | "
                     f"{1e3 * h['Fp']:.3g} | {1e3 * h['Bp']:.3g} | {res} | {mrad(h['impulse_windows'])} | "
                     f"{mrad(h['impulse_free_run'])} |")  # fmt: skip
    return "\n".join(lines)


def add_arguments(ap) -> None:
    def levels(text: str) -> tuple[float, ...]:
        import argparse
        import math

        try:
            out = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: give inflow dampings, N·s/m per V, e.g. 0,0.005") from None
        if not out or any(not (0 <= v < math.inf) for v in out):
            raise argparse.ArgumentTypeError(f"{text!r}: each level must be finite and >= 0 N·s/m per V")
        return out

    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--levels", type=levels, default=LEVELS,
                    help=f"inflow dampings to hold, N·s/m per V (default {','.join(f'{v:g}' for v in LEVELS)})")
    locked_argument(ap)


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
