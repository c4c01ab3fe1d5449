"""What the closed-loop choice studies share (``creep_study.py``, ``dither_study.py``): a candidate the fit's
windows cannot see, chosen by one experiment's closed loops and judged on the other's.

For each experiment of closed-loop logs (``closed-loop-nominal``, ``closed-loop-added-mass``) the member is
fitted on every other log of the folder (``identify --rig aero``'s defaults, as ``bench_real_rig.py``'s folds).
Each candidate of a grid then runs the other experiment's closed loops (each log's own controller); the one with
the lowest geometric mean of the pooled pitch and yaw RMS is chosen and judged on the experiment left out, beside
the grid's first candidate (the fit as it is). A run that diverges counts as an infinite error.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from bench_real_rig import CLOSED_LOOP, COUNTS, EXAMPLE, closed_loop_summary, locked_logs

Runner = Callable[[list, object, Path, tuple], list]
"""``run(logs, params, tmp, candidate)``: each ``(name, log)`` of ``logs`` in closed loop on the fitted ``params``
with ``candidate``, as records ``{"log", "samples", "closed_loop": {"controller", "heli_mj"}}``."""


def own_controllers(logs: list, mjcf: Path, **options) -> list[dict]:
    """Each ``(name, log)`` of ``logs`` in closed loop with its own controller (named by its folder,
    ``examples/aero_double_integrator.py``) on the model ``mjcf``, through the Aero's encoders (``options``: more of
    :func:`~heli_mj.sysid.closed_loop.predict_closed_loop`'s), as the records :func:`summary` takes."""
    from heli_mj.sysid.closed_loop import predict_closed_loop

    out = []
    for name, lg in logs:
        controller = Path(name).name
        cl = predict_closed_loop(lg, f"{EXAMPLE}:{controller.upper()}", mjcf=mjcf, encoder_counts=COUNTS, **options)
        out.append({"log": name, "samples": lg.n, "closed_loop": {"controller": controller, "heli_mj": cl.as_dict()}})
    return out


def summary(runs: list[dict], logs: bool = False) -> dict:
    """The pooled RMS and worst IAE of ``runs`` (and each log's RMS and IAE off the rig's, with ``logs``)."""
    s = closed_loop_summary(runs, plants=("heli_mj",))["plants"]["heli_mj"]
    diverged = [any(r["closed_loop"]["heli_mj"]["rms"][a] is None for r in runs) for a in range(2)]
    out = {"pooled_rms": [math.inf if d else v for d, v in zip(diverged, s["rms"])], "iae_worst": s["iae_worst"]}
    if logs:
        out["logs"] = {}
        for r in runs:
            d = r["closed_loop"]["heli_mj"]
            iae = [None if m is None else m / g - 1 for m, g in zip(d["iae_model"], d["iae_rig"])]
            out["logs"][r["log"]] = {"rms": d["rms"], "iae": iae}
    return out


def without_ripple(member: Path, out: Path) -> Path:
    """``member``'s MJCF as it is but for its rotors' torque ripple amplitudes (each actuator's ``gainprm[3]`` set to
    0; the frequencies and phases kept), written to ``out``: the same model to the bit otherwise, so a fit of it is
    the fit of the member. The folds fit it: aero.xml's ripple was chosen by every closed loop, the ones a fold leaves
    out too."""
    import xml.etree.ElementTree as ET

    tree = ET.parse(member)
    for el in tree.getroot().iter("general"):
        values = el.get("gainprm", "").split()
        if len(values) > 3:
            el.set("gainprm", " ".join([*values[:3], "0", *values[4:]]))
    tree.write(out, encoding="unicode")
    return out


def experiments_of(data: Path, locked: tuple[str, ...] = ()) -> tuple[list[Path], dict, dict, list[str]]:
    """The folder's manifests, their logs (those ``locked`` names, ``--locked``'s ``LOG:AXIS``, with that axis held
    as :func:`bench_real_rig.measure` holds it), each one's experiment (its folder in ``data``) and the closed-loop
    experiments among them (both of :data:`bench_real_rig.CLOSED_LOOP`, or SystemExit)."""
    from heli_mj.sysid.manifest import read_manifest

    manifests = sorted(data.rglob("log.toml"))
    logs = {p: read_manifest(p) for p in manifests}
    for p, axis in locked_logs(locked, data, manifests):
        logs[p] = logs[p].locked(axis)
    experiment = {p: p.relative_to(data).parts[0] for p in manifests}
    experiments = [e for e in CLOSED_LOOP if e in experiment.values()]
    if len(experiments) < 2:
        raise SystemExit(f"{data}: needs closed-loop logs of both {' and '.join(CLOSED_LOOP)}")
    return manifests, logs, experiment, experiments


def choose(logs: list, params, tmp: Path, grid: Sequence[tuple], run: Runner, key: str) -> tuple[list[dict], list]:
    """Every candidate of ``grid`` on the closed loops ``logs`` (``(name, log)``) of the fitted ``params``: per
    candidate, under ``key``, its pooled RMS, worst IAE and score (the geometric mean of the pooled RMS); and the
    candidate with the lowest score (the first of equals)."""
    rows = []
    for candidate in grid:
        s = summary(run(logs, params, tmp, candidate))
        rows.append({key: list(candidate), **s, "score": math.sqrt(s["pooled_rms"][0] * s["pooled_rms"][1])})
    return rows, min(rows, key=lambda r: r["score"])[key]


def choose_and_judge(data: Path, grid: Sequence[tuple], run: Runner, *, key: str, extra=None,
                     locked: tuple[str, ...] = ()) -> list[dict]:  # fmt: skip
    """Per closed-loop experiment of ``data``: the fold's fit, every candidate of ``grid`` (the first: the fit as it
    is) scored on the other experiment's loops, the chosen one and the first judged on the loops left out.

    The folds fit aero.xml less its ripple (:func:`without_ripple`). Each fold's record: ``held_out``,
    ``fit_status``, ``chosen_on``, ``grid`` (per candidate, under ``key``, its pooled RMS, worst IAE and score),
    ``chosen``, ``left_out`` (``fit`` and ``chosen``: pooled and per log), and what ``extra(fit)`` adds (a dict).
    ``locked``: the logs replayed with an axis held (:func:`experiments_of`).
    """
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.member import identify_member

    manifests, logs, experiment, experiments = experiments_of(data, locked)
    folds = []
    with tempfile.TemporaryDirectory() as tmp:
        calm = without_ripple(rig_mjcf("aero"), Path(tmp) / "aero.xml")
        for held in experiments:
            fit = identify_member([logs[p] for p in manifests if experiment[p] != held], calm)
            loops = [(str(p.parent.relative_to(data)), logs[p], experiment[p]) for p in manifests
                     if experiment[p] in experiments]  # fmt: skip
            choose_on = [(n, lg) for n, lg, e in loops if e != held]
            judge = [(n, lg) for n, lg, e in loops if e == held]
            rows, best = choose(choose_on, fit.params, Path(tmp), grid, run, key)
            judged = {}
            for label, candidate in (("fit", tuple(grid[0])), ("chosen", tuple(best))):
                judged[label] = {key: list(candidate), **summary(run(judge, fit.params, Path(tmp), candidate),
                                                                 logs=True)}  # fmt: skip
            folds.append({"held_out": held, "fit_status": fit.status, **(extra(fit) if extra else {}),
                          "chosen_on": [n for n, _ in choose_on], "grid": rows, "chosen": best,
                          "left_out": judged})  # fmt: skip
    return folds


def numbers(spec: str, what: str, unit: str, allowed: tuple[float, float] = (0.0, math.inf)) -> list[float]:
    """``"1,2"`` → ``[1.0, 2.0]``: one or more numbers, each once, each strictly inside ``allowed`` where a bound is
    0 or infinite and within it otherwise (SystemExit, one line naming ``--what`` and ``unit``, for any other)."""
    lo, hi = allowed
    out = []
    for v in spec.split(","):
        try:
            x = float(v)
        except ValueError:
            x = math.nan
        inside = (lo < x if lo == 0 else lo <= x) and (x < hi if hi == math.inf else x <= hi)
        if not inside or x in out:
            where = "each > 0" if allowed == (0.0, math.inf) else f"each within {lo:.3g}..{hi:.3g}"
            raise SystemExit(f"--{what} {spec!r}: one or more {unit}, each once, separated by ',', {where}")
        out.append(x)
    return out


def pair_grid(pitch: list[float], yaw: list[float]) -> list[tuple[float, float]]:
    """A grid of pairs (pitch, yaw): none (0, 0) first, then every pair of ``[0, *pitch]`` × ``[0, *yaw]``."""
    return [(0.0, 0.0)] + [(a, b) for a in [0.0, *pitch] for b in [0.0, *yaw] if (a, b) != (0.0, 0.0)]


def pair(c) -> str:
    """A pair candidate as a table cell: ``pitch / yaw``."""
    return f"{c[0]:g} / {c[1]:g}"


def mrad(v) -> str:
    """An RMS in rad as a table's mrad (∞ for a run that diverged)."""
    return "∞" if v == math.inf else f"{1e3 * v:.3g}"


def grid_lines(grid: list[dict], chosen, key: str, header: str, cell, mrad, on: str) -> list[str]:
    """A grid's Markdown table: each candidate (``cell(candidate)`` under ``header``, the ``chosen`` one marked), its
    pooled RMS (under ``on``) and worst IAE."""
    lines = [f"| {header} | {on} | worst IAE θ, φ |", "|---|---|---|"]
    for g in grid:
        mark = " **chosen**" if g[key] == chosen else ""
        p, w = g["pooled_rms"], g["iae_worst"]
        lines.append(f"| {cell(g[key])}{mark} | {mrad(p[0])}, {mrad(p[1])} | {100 * w[0]:.0f} %, {100 * w[1]:.0f} % |")
    return lines


def fold_lines(f: dict, key: str, header: str, cell, mrad, first: str = "fit") -> list[str]:
    """A fold's Markdown: its grid (:func:`grid_lines`) and the loops left out, with the choice and with the grid's
    first candidate (named ``first``)."""
    lines = [f"## Left out: {f['held_out']} (fit {f['fit_status']})", "",
             *grid_lines(f["grid"], f["chosen"], key, header, cell, mrad, "chosen on: pooled RMS θ, φ [mrad]")]
    lines += ["", f"| left out | {header} | pooled RMS θ, φ [mrad] | worst IAE θ, φ |", "|---|---|---|---|"]
    for label, j in f["left_out"].items():
        p, w = j["pooled_rms"], j["iae_worst"]
        lines.append(f"| {first if label == 'fit' else label} | {cell(j[key])} | {mrad(p[0])}, {mrad(p[1])} | "
                     f"{100 * w[0]:.0f} %, {100 * w[1]:.0f} % |")  # fmt: skip
    return lines + [""]
