"""Prediction on a real rig's logs the fit never saw: heli-mj's Aero model against the dataset author's.

``python benchmarks/bench_real_rig.py --data DIR [--out JSON] [--md FILE] [--params LIST|+LIST|-LIST]
[--mjcf FILE] [--fit-window S]`` takes a folder of Quanser Aero logs with ``log.toml`` manifests (the shared
data set: not part of the project, no licence to copy it), groups them by experiment (the folder under DIR:
``pitch-impulse``, ``yaw-pulse``, ``closed-loop-nominal``, ``closed-loop-added-mass``), and for each experiment
in turn

1. calibrates ``mjcf/aero.xml`` on the logs of the other experiments (``heli_mj.sysid.member``, the default
   free parameters and fit windows, ``heli_mj.sysid.member.FIT_WINDOW``), and
2. predicts every log of the left-out experiment with it (``heli-mj predict``'s figures: RMS of 1-s windows
   from the measured state, and of a free run from the first state; through each log's filter),

and does the same with the dataset author's model (equations and parameters in the data set's README, RK4
at 1 ms, volts clipped to ±24 V; no calibration), on the same logs, windows, starting states and filter.
On the closed-loop logs it also runs each log's own controller against three plants (the fold's calibration, the
preset, the author's model), and measures the rig against itself: two runs of one controller with one reference
(``closed-loop-nominal`` and ``closed-loop-added-mass`` are the same rig until the mass goes on at 31.4 s) set how
close any one model can come to both (:func:`rig_repeats`). The goals, on logs left out of the fit: window RMS
at least 3× lower than the author's model on both axes (pooled over every left-out sample), and on the
open-loop logs (``pitch-impulse``: pitch, ``yaw-pulse``: yaw) a free run at least 3× lower in pitch and 10×
lower in yaw.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _report import GOALS, load_note, report_main, run_record  # noqa: E402

# the dataset author's model, as its README gives it (symbols of their code)
AUTHOR = dict(g=9.81, d_t=0.158, d_x=0.016, m_e=0.2, I_byy=0.01837, I_fyzz=1.05e-4, K_w=17.38, K_mth=1.26e-6,
              K_tth=1.08e-6, d_th=0.0031, d_psi=0.0075, v_max=24.0)  # fmt: skip
OPEN_LOOP = {"pitch-impulse": 0, "yaw-pulse": 1}  # experiment → the axis its free run is judged on
CLOSED_LOOP = ("closed-loop-nominal", "closed-loop-added-mass")  # experiments whose logs name their controller
EXAMPLE = HERE.parent / "examples" / "aero_double_integrator.py"  # the logs' controllers, as heli-mj controllers
COUNTS = (2048, 4096)  # the Aero's encoders, pitch and yaw (the data set's README: 2π/2048, 2π/4096 rad a count)
ENSEMBLE = 16  # start states per closed loop: the log's first and 15 within half a count of it (--ensemble)
LOCKED = ("pitch-impulse:yaw",)
"""``LOG:AXIS``: logs of the shared set whose manifests leave out an axis that was locked while they ran: what to
give ``--locked`` (its default replays every log as its manifest gives it; :meth:`heli_mj.sysid.riglog.RigLog.locked`).
The pitch impulse logs no yaw. Replayed with it free, the main rotor's reaction torque at −20 V turns the model's
yaw, whose centrifugal torque stiffens the swing, and the impulse alone then fits a motor lag twice its logged rotor
speeds' and a thrust per V² half as large again as the closed loops'; replayed with the yaw held, a lag near the
logged one and a thrust within 10 % of the closed loops' (``benchmarks/locked_study.py``;
``docs/identification.md``, "A real rig"). The yaw pulse logs no pitch, and its free run is predicted better with
it free: it is not listed."""


def author_accel(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The author's ``(θ̈, ψ̈)`` for states ``(N, 4)`` and volts ``(N, 2)`` (already clipped)."""
    a = AUTHOR
    th, thd, phd = x[:, 0], x[:, 1], x[:, 3]
    s, c = np.sin(th), np.cos(th)
    vm, vt = v[:, 0] * np.abs(v[:, 0]), v[:, 1] * np.abs(v[:, 1])
    k = a["d_t"] * a["K_w"] ** 2
    ddth = (k * (a["K_mth"] * vm + a["K_tth"] * vt) - a["I_byy"] * s * c * phd**2 - a["d_th"] * thd
            - a["m_e"] * a["g"] * a["d_x"] * s) / a["I_byy"]  # fmt: skip
    ddph = (k * c * (a["K_mth"] * vt - a["K_tth"] * vm) + 2 * a["I_byy"] * s * c * thd * phd - a["d_psi"] * phd) / (
        a["I_fyzz"] + a["I_byy"] * c * c
    )
    return np.column_stack([ddth, ddph])


def _flow(y: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
    acc = np.where(held, 0.0, author_accel(y, v))
    return np.column_stack([y[:, 1], acc[:, 0], y[:, 3], acc[:, 1]])


def author_steps(x: np.ndarray, v: np.ndarray, h: float, n: int, held=(False, False)) -> np.ndarray:
    """``n`` RK4 steps of ``h`` s of the author's model from states ``x`` ``(N, 4)`` under volts ``v`` (clipped);
    an axis ``held`` (a log's :attr:`~heli_mj.sysid.riglog.RigLog.held`) does not accelerate, as the family's
    replays hold it."""
    held = np.asarray(held, dtype=bool)
    for _ in range(n):
        k1 = _flow(x, v, held)
        k2 = _flow(x + 0.5 * h * k1, v, held)
        k3 = _flow(x + 0.5 * h * k2, v, held)
        k4 = _flow(x + h * k3, v, held)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def author_predict(lg, window: float) -> dict:
    """The author's model on ``lg``: ``heli_mj.sysid.member.predict_twin``'s figures (same windows, starts, filter)."""
    from heli_mj.sysid.identify import assemble_windows

    m = int(round(window / lg.period))
    n_sub = max(1, math.ceil(lg.period / 1e-3 - 1e-9))
    h = lg.period / n_sub
    out = {}
    for key, starts in (("windowed", np.arange(0, lg.n, m)), ("free_run", np.array([0]))):
        lengths = np.minimum(m if key == "windowed" else lg.n, lg.n - starts)
        win = assemble_windows([lg], np.zeros(starts.size, dtype=int), starts, lengths, lg.period,
                               smooth_angles=False, rest=(0.0, 0.0))  # fmt: skip
        x = win.x0.copy()
        ang = np.empty((win.steps, win.n, 2))
        rates = np.empty((win.steps, win.n, 2))  # compared on a rate-only axis (the coupling logs' yaw)
        ang[0], rates[0] = x[:, [0, 2]], x[:, [1, 3]]
        volts = np.clip(win.volts, -AUTHOR["v_max"], AUTHOR["v_max"])
        with np.errstate(all="ignore"):
            for k in range(win.steps - 1):
                x = author_steps(x, volts[k], h, n_sub, lg.held)
                ang[k + 1], rates[k + 1] = x[:, [0, 2]], x[:, [1, 3]]
        pred_w = win.observe(ang.transpose(1, 0, 2)[None], rates.transpose(1, 0, 2)[None])[0]
        pred = np.full((lg.n, 2), np.nan)
        for w in range(win.n):
            s0, n = int(starts[w]), int(lengths[w])
            pred[s0 : s0 + n] = pred_w[w, :n]
        pred[:, ~np.array(lg.axes)] = np.nan
        err = pred - lg.observed
        out[key.replace("windowed", "window") + "_rms"] = [
            float(np.sqrt(np.mean(err[:, a] ** 2))) if lg.axes[a] else None for a in range(2)
        ]
        out[key] = pred
    return out


def author_closed_loop(lg, controller: str, ensemble: int = 1, seed: int = 0):
    """The log's own ``controller`` against the author's model (RK4 at 1 ms), with the closed-loop prediction's
    reference, encoders, filter, limits and ensemble of start states (:func:`heli_mj.sysid.closed_loop.
    predict_closed_loop` on MuJoCo, :func:`heli_mj.sysid.closed_loop.ensemble_starts`)."""
    from heli_mj import controllers
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sim.sensors import Sensors
    from heli_mj.sysid import closed_loop as cl

    setup = cl.closed_loop_setup(lg, mjcf=rig_mjcf("aero"), encoder_counts=COUNTS)  # the controller's side only
    ctrl = controllers.make_controller(controller, scenario=setup)
    ctrl.reset(ensemble)
    ref = cl.log_reference(lg)
    sensors = Sensors(setup.scenario.sensors, ensemble, setup.control_dt)
    x = cl.ensemble_starts(setup.scenario.initial_state, setup.scenario.sensors.counts, ensemble, seed)
    n_sub = max(1, math.ceil(lg.period / 1e-3 - 1e-9))
    h = lg.period / n_sub
    t = setup.times()
    pred, volts = np.empty((lg.n, ensemble, 2)), np.empty((lg.n, ensemble, 2))
    with np.errstate(all="ignore"):
        for k in range(lg.n):
            q, qd = sensors.measure(x[:, 0::2], x[:, 1::2])
            pred[k] = q
            v = np.clip(ctrl(t[k], q, qd, ref[0][k], ref[1][k], ref[2][k]), -AUTHOR["v_max"], AUTHOR["v_max"])
            volts[k] = v
            x = author_steps(x, v, h, n_sub)
    ok = np.all(np.isfinite(pred), axis=(0, 2))
    logged = np.clip(lg.volts, -AUTHOR["v_max"], AUTHOR["v_max"])
    return cl.ensemble_record(lg, controller, ref[0], logged, pred, volts, cl.replay_volts(ctrl, lg, ref, t),
                              tuple("" if g else "not finite" for g in ok), setup.scenario.sensors.encoder_counts,
                              seed)  # fmt: skip


def fold_ripple(params, loops: list) -> tuple:
    """``params`` with the rotors' torque ripple chosen by the fold's own closed loops ``loops`` (``(name, log)``,
    each log's own controller; ``ripple_study.py``'s grid and choice) and the record of that choice."""
    from _choice import choose
    from ripple_study import PITCH_ROTOR, SCALE, YAW_ROTOR, closed_loops, grid, levels, rippled

    with tempfile.TemporaryDirectory() as tmp:
        rows, best = choose(loops, params, Path(tmp), grid(levels(PITCH_ROTOR, "p"), levels(YAW_ROTOR, "y")),
                            closed_loops, "ripple")  # fmt: skip
    return rippled(params, tuple(best)), {"from": "the fold's closed loops", "chosen_on": [n for n, _ in loops],
                                          "ripple": [SCALE * v for v in best], "grid": rows}  # fmt: skip


def closed_loops(lg, path: Path, params, member: Path, ensemble: int = 1) -> dict:
    """The log's own controller (named by its folder: pd, pid, cft, rft, srft) in closed loop on the fold's
    calibration (``params``), the preset and the author's model, each over ``ensemble`` start states: each
    :meth:`ClosedLoop.as_dict`, and the volts at rest (every member's)."""
    import tempfile

    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.closed_loop import predict_closed_loop
    from heli_mj.sysid.results import member_xml

    controller = f"{EXAMPLE}:{path.parent.name.upper()}"
    with tempfile.TemporaryDirectory() as tmp:
        fold = Path(tmp) / "aero_fold.xml"
        fold.write_text(member_xml(params, member), encoding="utf-8")
        ours = predict_closed_loop(lg, controller, mjcf=fold, encoder_counts=COUNTS, ensemble=ensemble)
    preset = predict_closed_loop(lg, controller, mjcf=rig_mjcf("aero"), encoder_counts=COUNTS, ensemble=ensemble)
    runs = {"heli_mj": ours, "preset": preset, "author": author_closed_loop(lg, controller, ensemble)}
    out = {"controller": path.parent.name, **{who: cl.as_dict() for who, cl in runs.items()}}
    k = settled(ours)
    out["settled_from_s"] = float(ours.t[k][0]) if k.any() else None
    out["settled_volts_sd"] = {"rig": volts_sd(ours.volts_log, k),
                               **{who: volts_sd(cl.member_volts(), k) for who, cl in runs.items()}}  # fmt: skip
    out["settled_volts_mean"] = {"rig": volts_mean(ours.volts_log, k),
                                 **{who: volts_mean(cl.member_volts(), k) for who, cl in runs.items()}}  # fmt: skip
    return out


SETTLE_S = 10.0  # s after the reference's last jump: the closed loops are at rest on their reference by then


def reference_moves(reference: np.ndarray) -> np.ndarray:
    """The samples ``k`` where a log's reference ``(n, 2)`` differs from sample ``k − 1`` (NaN read as 0)."""
    ref = np.nan_to_num(reference, nan=0.0)
    return np.flatnonzero(np.any(np.diff(ref, axis=0) != 0, axis=1)) + 1


def settled(cl) -> np.ndarray:
    """The samples of a closed loop from :data:`SETTLE_S` after its reference last changed (bool ``(n,)``)."""
    return settled_samples(cl.t, cl.reference)


def settled_samples(t: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The samples of times ``t`` ``(n,)`` from :data:`SETTLE_S` after ``reference`` ``(n, 2)`` last changed."""
    moved = reference_moves(reference)
    return t >= (t[moved[-1]] if moved.size else t[0]) + SETTLE_S


def _per_axis(stat, volts: np.ndarray, k: np.ndarray) -> list[float | None]:
    """``stat`` of each axis' volts over the samples ``k``; volts ``(n, 2)``, or ``(n, M, 2)`` an ensemble's:
    the members' mean of each member's ``stat`` (None: no samples, or a run that diverged)."""
    v = volts[k] if volts.ndim == 3 else volts[k][:, None, :]
    return [float(np.mean([stat(v[:, m, a]) for m in range(v.shape[1])]))
            if len(v) and np.all(np.isfinite(v[..., a])) else None for a in range(2)]  # fmt: skip


def volts_sd(volts: np.ndarray, k: np.ndarray) -> list[float | None]:
    """The standard deviation of each axis' volts over the samples ``k`` (V): how much a loop at rest on its
    reference still works (None: no samples, or a run that diverged)."""
    return _per_axis(np.std, volts, k)


def volts_mean(volts: np.ndarray, k: np.ndarray) -> list[float | None]:
    """The mean of each axis' volts over the samples ``k`` (V): where in its joints' friction a loop at rest on its
    reference holds the beam (None: no samples, or a run that diverged)."""
    return _per_axis(np.mean, volts, k)


def measure(args) -> dict:
    from heli_mj import mjlog
    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params
    from heli_mj.model.terms import RIPPLE_FIELDS
    from heli_mj.sysid.logs import read_log
    from heli_mj.sysid.member import FIT_WINDOW, MEMBER_DEFAULT, freed, identify_member, predict_twin

    if not args.data:
        raise SystemExit("--data DIR is required to measure (the folder of log.toml manifests)")
    data = Path(args.data)
    manifests = sorted(data.rglob("log.toml"))
    if not manifests:
        raise SystemExit(f"{data}: no log.toml manifests")
    logs = {p: read_log(p) for p in manifests}
    for rel, axis in locked_logs(args.locked, data, manifests):  # single-axis logs whose other axis was locked
        logs[rel] = logs[rel].locked(axis)
    groups: dict[str, list[Path]] = {}
    for p in manifests:
        groups.setdefault(p.relative_to(data).parts[0], []).append(p)
    groups_of = {p: p.relative_to(data).parts[0] for p in manifests}
    load_before = os.getloadavg()
    fit_window = args.fit_window or FIT_WINDOW
    names = freed(args.params, MEMBER_DEFAULT)  # heli_mj.sysid.member.freed: identify --rig's --params too
    member = Path(args.mjcf) if args.mjcf else rig_mjcf("aero")  # the member the folds calibrate
    with mjlog.quiet():
        preset_params = rig_params(load_rig(member))  # the uncalibrated member, beside each fold's calibration
    folds = []
    per_log = []
    t_all = time.perf_counter()
    scratch = tempfile.TemporaryDirectory()
    fit_member = member
    if args.ripple:  # the folds fit the member without its ripple (chosen by every closed loop, the left-out too)
        from _choice import without_ripple

        fit_member = without_ripple(member, Path(scratch.name) / member.name)
    for held, paths in groups.items():
        train = [logs[p] for p in manifests if p not in paths]
        t0 = time.perf_counter()
        fit = identify_member(train, fit_member, params=names, window=fit_window, max_iter=args.max_iter,
                              states=args.window_states)  # fmt: skip
        elapsed = time.perf_counter() - t0
        params = fit.params  # a physical member's always (the last iterate when not converged)
        ripple = {"from": "the member", "ripple": [preset_params.ripple_p, preset_params.ripple_y]}
        if args.ripple and held in CLOSED_LOOP:  # the fold's own closed loops choose the rotors' ripple
            params, ripple = fold_ripple(params, [(str(q.relative_to(data).parent), logs[q]) for q in manifests
                                                  if q not in paths and groups_of[q] in CLOSED_LOOP])  # fmt: skip
        elif args.ripple:  # the member's: it moves none of an open-loop experiment's logs (no shake they log)
            params = dataclasses.replace(params, **{n: getattr(preset_params, n) for n in RIPPLE_FIELDS})
        folds.append({"held_out": held, "fit_status": fit.status, "fit_s": elapsed, "held": sorted(fit.held),
                      "iterations": fit.fit["iterations"],
                      "train_logs": len(train), "params": {n: float(getattr(params, n)) for n in fit.names},
                      "fit_rms": fit.fit["rms"], "ripple": ripple,
                      "not_identifiable": sorted(fit.not_identifiable)})  # fmt: skip
        for p in paths:
            lg = logs[p]
            ours = predict_twin(lg, params, args.window)
            theirs = author_predict(lg, args.window)
            preset = predict_twin(lg, preset_params, args.window)
            record = {
                "log": str(p.relative_to(data).parent), "experiment": held, "samples": lg.n, "axes": list(lg.axes),
                "held_axes": list(lg.held),
                **{who: predicted(figs, lg) for who, figs in (("heli_mj", ours), ("preset", preset),
                                                             ("author", theirs))},
            }  # fmt: skip
            if held in CLOSED_LOOP:  # the log's own controller in closed loop, on three plants
                record["closed_loop"] = closed_loops(lg, p, params, member, args.ensemble)
            per_log.append(record)
    # every log together, as `heli-mj identify --rig aero` fits a folder: its defaults, on 2 threads
    defaults = {k: v.default for k, v in inspect.signature(identify_member).parameters.items()}
    t0 = time.perf_counter()
    whole = identify_member([logs[p] for p in manifests], member, params=names, window=fit_window,
                            states=args.window_states)  # fmt: skip
    fit_all = {"seconds": time.perf_counter() - t0, "logs": len(manifests), "threads": defaults["threads"],
               "iterations": whole.fit["iterations"], "fit_rms": whole.fit["rms"], "max_iter": defaults["max_iter"],
               "status": whole.status, "held": sorted(whole.held)}  # fmt: skip
    scratch.cleanup()
    total = time.perf_counter() - t_all

    def pooled(who: str, key: str, axis: int, only=None) -> float | None:
        num = den = 0
        for r in per_log:
            v = r[who][key][axis]
            if v is None or (only is not None and r["experiment"] != only):
                continue
            num += r["samples"] * v * v
            den += r["samples"]
        return math.sqrt(num / den) if den else None

    summary = {
        "window_rms": {w: [pooled(w, "window_rms", a) for a in range(2)] for w in ("heli_mj", "author")},
        "free_run_open_loop": {w: [pooled(w, "free_run_rms", a, only=e) for e, a in OPEN_LOOP.items()]
                               for w in ("heli_mj", "author")},  # fmt: skip
    }
    ratio = lambda a, b: (b / a) if a and b is not None else None  # noqa: E731
    w_ratio = [ratio(summary["window_rms"]["heli_mj"][a], summary["window_rms"]["author"][a]) for a in range(2)]
    f_ratio = [ratio(summary["free_run_open_loop"]["heli_mj"][a], summary["free_run_open_loop"]["author"][a])
               for a in range(2)]  # fmt: skip
    goals = {
        "window_rms_3x_both_axes": bool(all(r is not None and r >= GOALS["real_rig_window_ratio"] for r in w_ratio)),
        "free_run_pitch_3x": bool(f_ratio[0] is not None and f_ratio[0] >= GOALS["real_rig_free_run_pitch_ratio"]),
        "free_run_yaw_10x": bool(f_ratio[1] is not None and f_ratio[1] >= GOALS["real_rig_free_run_yaw_ratio"]),
        "fit_all_within_goal": bool(fit_all["seconds"] <= GOALS["real_rig_fit_all_s"]),
    }
    closed = closed_loop_summary([r for r in per_log if "closed_loop" in r])
    goals |= closed.pop("goals")
    worse = worse_than_preset(per_log)
    goals["every_log_better_than_preset"] = not worse
    closed["repeats"] = rig_repeats(logs, data)
    load_after = os.getloadavg()
    return {
        **run_record(load_before, load_after),
        "data": {"folder": data.name, "source": "finnferdinand/orbital-stabilization-quanser-aero (Chapter 4)",
                 "logs": len(manifests)},  # fmt: skip
        "settings": {"window_s": args.window, "fit_window_s": fit_window, "params": list(names), "mjcf": member.name,
                     "max_iter": args.max_iter, "window_states": args.window_states, "ripple": args.ripple,
                     "ensemble": args.ensemble, "locked": list(args.locked)},
        "seconds": total,
        "folds": folds,
        "fit_all": fit_all,
        "logs": per_log,
        "summary": summary,
        "ratios": {"window_rms": w_ratio, "free_run_open_loop": f_ratio},
        "worse_than_preset": worse,
        "closed_loop": closed,
        "goals": goals,
    }


def worse_than_preset(per_log: list[dict]) -> list[str]:
    """Where a left-out log is predicted worse by its fold's calibration than by the uncalibrated member: its
    1-s windows on either axis, its free run on the axis an open-loop log is judged on (:data:`OPEN_LOOP`), its
    own controller's closed loop on either axis (trajectory RMS). Each as ``"log: what"``."""
    out = []
    for r in per_log:
        checks = [("windows", "window_rms", a) for a in range(2)]
        if r["experiment"] in OPEN_LOOP:
            checks.append(("free run", "free_run_rms", OPEN_LOOP[r["experiment"]]))
        for what, key, a in checks:
            ours, base = r["heli_mj"][key][a], r["preset"][key][a]
            if ours is not None and base is not None and ours > base:
                out.append(f"{r['log']}: {what} {'θφ'[a]}")
        cl = r.get("closed_loop")
        for a in range(2) if cl else ():
            ours, base = cl["heli_mj"]["rms"][a], cl["preset"]["rms"][a]
            if ours is None or (base is not None and ours > base):
                out.append(f"{r['log']}: closed loop {'θφ'[a]}")
    return out


def rig_repeats(logs: dict, data: Path) -> list[dict]:
    """The rig against itself: every pair of closed-loop logs of one controller (the log's folder name) with the
    same sample period and the same reference over the samples they share.

    Per pair, over those samples: ``rms`` ``[θ, φ]``, the RMS of the difference between the two runs' angles
    (rad), and ``iae`` ``[[θ, φ] of the first, [θ, φ] of the second]`` (rad·s, as the closed-loop prediction
    counts it). Any one model's trajectory is, on one of the two runs at least, half that RMS away (the triangle
    inequality), and its IAE differs from one of the two runs' by ``|b − a| / (a + b)`` at least (the model's
    ``2ab / (a + b)`` is the closest to both): ``floor_rms`` and ``floor_iae``. If each run departs from what
    the rig does on average independently and alike, even a model of that average is ``rms / √2`` from each
    run: ``noise_rms``.
    """
    by_controller: dict[str, list[Path]] = {}
    for p in sorted(logs):
        if p.relative_to(data).parts[0] in CLOSED_LOOP and logs[p].reference is not None:
            by_controller.setdefault(p.parent.name, []).append(p)
    out = []
    for name, paths in sorted(by_controller.items()):
        for i, pa in enumerate(paths):
            for pb in paths[i + 1 :]:
                a, b = logs[pa], logs[pb]
                n = min(a.n, b.n)
                if (a.period != b.period or a.t[0] != b.t[0]
                        or not np.array_equal(a.reference[:n], b.reference[:n])):  # fmt: skip
                    continue
                rms = np.sqrt(np.mean((a.angles[:n] - b.angles[:n]) ** 2, axis=0))
                iae = [np.sum(np.abs(lg.angles[:n] - lg.reference[:n]), axis=0) * lg.period for lg in (a, b)]
                out.append({
                    "controller": name, "logs": [str(q.relative_to(data).parent) for q in (pa, pb)], "samples": n,
                    "rms": rms.tolist(), "iae": [v.tolist() for v in iae], "floor_rms": (rms / 2).tolist(),
                    "noise_rms": (rms / math.sqrt(2)).tolist(),
                    "floor_iae": (np.abs(iae[1] - iae[0]) / (iae[0] + iae[1])).tolist(),
                })  # fmt: skip
    return out


def closed_loop_summary(records: list[dict], plants: tuple[str, ...] = ("heli_mj", "preset", "author")) -> dict:
    """Pooled closed-loop figures per plant (the trajectory RMS over every closed-loop sample, the largest IAE
    difference from the rig's, the largest replay RMS) and the goals on the shared logs, met or not (records:
    ``{"samples": n, "closed_loop": {"controller": name, plant: ClosedLoop.as_dict(), …}}``; ``heli_mj`` among
    the plants)."""
    out: dict = {"plants": {}}
    for who in plants:
        num, den, worst = np.zeros(2), 0, [0.0, 0.0]
        for r in records:
            d = r["closed_loop"][who]
            if None in d["rms"] or None in d["iae_model"]:
                worst = [math.inf, math.inf]
                continue
            num += r["samples"] * np.square(d["rms"])
            den += r["samples"]
            worst = [max(w, abs(m / g - 1)) for w, m, g in zip(worst, d["iae_model"], d["iae_rig"])]
        out["plants"][who] = {"rms": (np.sqrt(num / den).tolist() if den else [None, None]), "iae_worst": worst}
    ours = [r["closed_loop"]["heli_mj"] for r in records]
    pd = [d for r, d in zip(records, ours) if r["closed_loop"]["controller"] == "pd"]
    replay = max((max(r["closed_loop"]["heli_mj"]["replay_volts_rms"]) for r in records), default=None)
    out["replay_volts_worst"] = replay
    out["goals"] = {
        "closed_loop_iae_within_15pct": bool(records) and max(out["plants"]["heli_mj"]["iae_worst"])
        <= GOALS["real_rig_closed_loop_iae"],
        "closed_loop_pd_rms_6mrad": bool(pd) and all(
            None not in d["rms"] and max(d["rms"]) <= GOALS["real_rig_closed_loop_pd_rms"] for d in pd
        ),
        "replay_volts_10mV": replay is not None and replay <= GOALS["real_rig_replay_volts"],
    }
    return out


def predicted(figs: dict, lg) -> dict:
    """A model's window and free-run RMS on ``lg``, None on an axis the replay holds still
    (:attr:`~heli_mj.sysid.riglog.RigLog.held`): the log holds it, so its error is 0 by construction and no
    prediction; left in, its samples would lower every pooled figure."""
    return {k: [None if h else v for v, h in zip(figs[k], lg.held)] for k in ("window_rms", "free_run_rms")}


def locked_logs(spec: tuple[str, ...], data: Path, manifests: list[Path]) -> list[tuple[Path, str]]:
    """``--locked``'s ``LOG:AXIS`` entries (:func:`locked_option`) as (manifest, axis): ``LOG`` the manifest's folder
    under ``data``. A name no manifest of the folder has is refused in one line naming the folder's logs (a typo
    would otherwise leave the log free while the report says it was held)."""
    by_name = {str(p.relative_to(data).parent): p for p in manifests}
    out = []
    for item in spec:
        name, _, axis = item.rpartition(":")
        if name not in by_name:
            raise SystemExit(f"--locked: {name!r} is no log of {data}; its logs: {', '.join(sorted(by_name))}")
        out.append((by_name[name], axis))
    return out


def locked_option(text: str) -> tuple[str, ...]:
    """``--locked``: ``LOG:AXIS[,LOG:AXIS…]`` (each log once), or ``none``."""
    import argparse

    if text.strip() == "none":
        return ()
    items = tuple(s.strip() for s in text.split(",") if s.strip())
    for item in items:
        name, sep, axis = item.rpartition(":")
        if not sep or not name or axis not in ("pitch", "yaw"):
            raise argparse.ArgumentTypeError(f"{item!r}: expected LOG:AXIS, a log's folder under --data and pitch or "
                                             "yaw (or none)")  # fmt: skip
    names = [i.rpartition(":")[0] for i in items]
    if not items or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"{text!r}: give each log once, as LOG:AXIS,… (or none)")
    return items


def locked_argument(ap) -> None:
    """``--locked`` on ``ap``: this benchmark's and the closed-loop studies' (``_choice.py``), one option alike."""
    ap.add_argument("--locked", type=locked_option, default=(),
                    help=f"LOG:AXIS,…: logs whose manifest leaves out an axis that was locked, replayed with it held "
                         f"(default none: every log as its manifest gives it; the shared Aero logs': "
                         f"{','.join(LOCKED)}, bench_real_rig.LOCKED)")  # fmt: skip


def locked_words(settings: dict) -> str:
    """A result's ``--locked`` as its command line gives it (`` --locked LOG:AXIS,…``), or "" when it held none (a
    result without the setting replayed every log as its manifest gives it)."""
    locked = settings.get("locked")
    return f" --locked {','.join(locked)}" if locked else ""


def command(settings: dict) -> str:
    """The command line that runs a result's ``settings`` again: the options that differ from their defaults."""
    from heli_mj.sysid.member import FIT_WINDOW, MAX_ITER, MEMBER_DEFAULT, freed
    from heli_mj.sysid.predict import WINDOW

    words = ["python benchmarks/bench_real_rig.py --data DIR"]
    params = tuple(settings.get("params") or MEMBER_DEFAULT)
    if params != MEMBER_DEFAULT:  # the shortest of --params' forms that reads back to these
        more = "+" + ",".join(n for n in params if n not in MEMBER_DEFAULT)
        less = "-" + ",".join(n for n in MEMBER_DEFAULT if n not in params)
        spec = next(s for s in (more, less, ",".join(params)) if freed(s) == params)
        words.append(f"--params={spec}" if spec[0] == "-" else f"--params {spec}")
    if settings.get("mjcf", "aero.xml") != "aero.xml":
        words.append(f"--mjcf {settings['mjcf']}")
    for option, key, default in (("--window", "window_s", WINDOW), ("--fit-window", "fit_window_s", FIT_WINDOW),
                                 ("--max-iter", "max_iter", MAX_ITER), ("--window-states", "window_states", "auto")):
        if settings.get(key, default) != default:
            words.append(f"{option} {settings[key]:g}" if isinstance(default, float) else f"{option} {settings[key]}")
    if settings.get("ripple") is False:
        words.append("--no-ripple")
    if settings.get("ensemble", 1) != ENSEMBLE:  # a result without it ran each closed loop from its first state
        words.append(f"--ensemble {settings.get('ensemble', 1)}")
    return " ".join(words) + locked_words(settings)


def render(r: dict) -> str:
    def mrad(v):
        return "—" if v is None else f"{1e3 * v:.3g}"

    def x(v):
        return "—" if v is None else f"{v:.2f}×"

    lines = [
        "# Prediction on a real rig's logs the fit never saw (Quanser Aero)",
        "",
        f"`{command(r['settings'])}` ({r['date']}, commit {r['commit']}, {r['machine']['cpu']}, "
        f"{r['machine']['cpus']} CPUs, MuJoCo {r['machine']['mujoco']}; {r['seconds']:.0f} s in all). Data: "
        f"{r['data']['logs']} logs of a real Quanser Aero from `{r['data']['source']}` (no licence: read in place, "
        "not copied). Leave one experiment out: calibrate `mjcf/aero.xml` on the others, predict its logs; the "
        "dataset author's model on the same logs, windows, starting states and filter.",
        "",
        load_note(r),
        "",
        f"Fit: windows of {r['settings'].get('fit_window_s', r['settings']['window_s']):g} s (their starting states "
        f"{r['settings'].get('window_states', 'auto')}), at most "
        f"{r['settings']['max_iter']} iterations, freeing "
        f"{', '.join(r['settings'].get('params') or ['the defaults'])}; "
        f"predictions: windows of {r['settings']['window_s']:g} s. "
        + ("The rotors' torque ripple, which the windows do not see: a closed-loop fold's chosen by its own closed "
           "loops (`ripple_study.py`'s grid), the others keep the member's (aero.xml's, chosen by every closed loop)."
           if r["settings"].get("ripple") else "The rotors' torque ripple: the member's in every fold.")
        + (" Replayed with an axis held still, locked while they ran though their manifests leave it out: "
           + ", ".join(f"`{e.rpartition(':')[0]}` ({e.rpartition(':')[2]})" for e in r["settings"]["locked"])
           + " (`--locked`; bench_real_rig.LOCKED says why)." if r["settings"].get("locked") else ""),
        "",
        "| experiment left out | fit | iterations | fit time [s] | in-sample residual θ, φ [mrad] | rotors' ripple "
        "[1e-5 N·m/V²] |",
        "|---|---|---:|---:|---|---|",
    ]
    for f in r["folds"]:
        res = f.get("fit_rms", [None, None])
        rip = f.get("ripple", {"from": "the member", "ripple": [0.0, 0.0]})
        lines.append(f"| {f['held_out']} | {f['fit_status']} | {f['iterations']} | {f['fit_s']:.1f} | "
                     f"{mrad(res[0])}, {mrad(res[1])} | {1e5 * rip['ripple'][0]:.3g} / {1e5 * rip['ripple'][1]:.3g} "
                     f"({rip['from']}) |")  # fmt: skip
    met = lambda ok: "**met**" if ok else "**not met**"  # noqa: E731
    if "fit_all" in r:
        fa = r["fit_all"]
        lines += ["", f"All {fa['logs']} logs together (`heli-mj identify --rig aero`'s defaults, at most "
                  f"{fa['max_iter']} iterations, {fa['threads']} threads): {fa['seconds']:.1f} s, {fa['iterations']} "
                  f"iterations, {fa['status']}, residual {mrad(fa['fit_rms'][0])}, {mrad(fa['fit_rms'][1])} mrad "
                  f"(goal ≤ {GOALS['real_rig_fit_all_s']:g} s: {met(r['goals']['fit_all_within_goal'])})."]
    plants = [w for w in ("heli_mj", "preset", "author") if all(w in g for g in r["logs"])]
    label = {"heli_mj": "heli-mj", "preset": "preset", "author": "author"}
    lines += ["", "| log | " + " | ".join(f"window RMS θ, φ: {label[w]} [mrad]" for w in plants) + " | "
              + " | ".join(f"free run θ, φ: {label[w]}" for w in plants) + " |",
              "|---|" + "---|" * (2 * len(plants))]  # fmt: skip
    for g in r["logs"]:
        cells = [f"{mrad(g[w]['window_rms'][0])}, {mrad(g[w]['window_rms'][1])}" for w in plants]
        cells += [f"{mrad(g[w]['free_run_rms'][0])}, {mrad(g[w]['free_run_rms'][1])}" for w in plants]
        lines.append(f"| {g['log']} | " + " | ".join(cells) + " |")
    s, q, goals = r["summary"], r["ratios"], r["goals"]
    lines += [
        "",
        f"Pooled over every left-out log, window RMS: heli-mj {mrad(s['window_rms']['heli_mj'][0])} (pitch), "
        f"{mrad(s['window_rms']['heli_mj'][1])} (yaw) mrad; the author's model {mrad(s['window_rms']['author'][0])}, "
        f"{mrad(s['window_rms']['author'][1])} mrad: {x(q['window_rms'][0])} and {x(q['window_rms'][1])} lower.",
        f"Free run on the open-loop logs (pitch-impulse: pitch, yaw-pulse: yaw): heli-mj "
        f"{mrad(s['free_run_open_loop']['heli_mj'][0])}, {mrad(s['free_run_open_loop']['heli_mj'][1])} mrad; the "
        f"author's model {mrad(s['free_run_open_loop']['author'][0])}, {mrad(s['free_run_open_loop']['author'][1])} "
        f"mrad: {x(q['free_run_open_loop'][0])} and {x(q['free_run_open_loop'][1])} lower"
        + (" (below 1×: the author's model lower)." if min(v or 1 for v in q["free_run_open_loop"]) < 1 else "."),
        "",
        f"Goals: window RMS ≥ 3× lower on both axes: {met(goals['window_rms_3x_both_axes'])}; open-loop free run "
        f"≥ 3× lower in pitch: {met(goals['free_run_pitch_3x'])}; ≥ 10× lower in yaw: "
        f"{met(goals['free_run_yaw_10x'])}.",
    ]
    if "worse_than_preset" in r:
        worse = r["worse_than_preset"]
        lines += ["", "Every left-out log predicted better than by the preset (its windows, an open-loop log's free "
                  "run, a closed-loop log's own controller): "
                  + met(not worse) + (f" (worse: {'; '.join(worse)})" if worse else "") + "."]
    if r.get("closed_loop"):
        lines += closed_loop_lines(r, met)
    return "\n".join(lines) + "\n"


def closed_loop_lines(r: dict, met) -> list[str]:
    """The closed-loop table and its goals (:func:`closed_loop_summary`)."""
    def mrad(v):
        return "—" if v is None else f"{1e3 * v:.3g}"

    def pct(d, a):
        m, g = d["iae_model"][a], d["iae_rig"][a]
        return "—" if m is None or not g else f"{100 * (m / g - 1):+.0f} %"

    members = r["settings"].get("ensemble", 1)
    starts = ("from the log's first state" if members == 1 else
              f"from {members} start states (the log's first, and {members - 1} within half an encoder count of it, "
              "seed 0: no encoder tells them apart; the figures are over every member's samples, the IAE the "
              "members' mean)")  # fmt: skip
    lines = ["", "## Closed loop: each log's own controller against the model", "",
             f"`examples/aero_double_integrator.py`'s controller named by the log's folder, {starts}, with its "
             "reference, the Aero's encoders (2048, 4096 counts) and QUARC's filter, on three "
             "plants: the calibration of the fold that left the log's experiment out, the preset `aero.xml`, and "
             "the author's model. Trajectory RMS of the model's filtered angles against the rig's; IAE of the "
             "model against the rig's (relative difference); replay: the controller's volts on the logged "
             "measurements against the logged volts (the controller under test is the one the rig ran).", "",
             "| log | RMS θ, φ [mrad]: calibrated | preset | author | IAE θ, φ vs rig: calibrated | preset | author "
             "| replay [V] |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for g in r["logs"]:
        c = g.get("closed_loop")
        if not c:
            continue
        cells = [", ".join(mrad(v) for v in c[w]["rms"]) for w in ("heli_mj", "preset", "author")]
        cells += [f"{pct(c[w], 0)}, {pct(c[w], 1)}" for w in ("heli_mj", "preset", "author")]
        replay = max(c["heli_mj"]["replay_volts_rms"])
        lines.append(f"| {g['log']} | " + " | ".join(cells) + f" | {replay:.1e} |")
    cl = r["closed_loop"]
    pl = cl["plants"]
    lines += ["", "Pooled over every closed-loop sample, trajectory RMS θ, φ: calibrated "
              f"{mrad(pl['heli_mj']['rms'][0])}, {mrad(pl['heli_mj']['rms'][1])} mrad; preset "
              f"{mrad(pl['preset']['rms'][0])}, {mrad(pl['preset']['rms'][1])}; author {mrad(pl['author']['rms'][0])}, "
              f"{mrad(pl['author']['rms'][1])}. Largest IAE difference from the rig's: calibrated "
              + ", ".join(f"{100 * v:.0f} %" for v in pl["heli_mj"]["iae_worst"]) + "; preset "
              + ", ".join(f"{100 * v:.0f} %" for v in pl["preset"]["iae_worst"]) + "; author "
              + ", ".join(f"{100 * v:.0f} %" for v in pl["author"]["iae_worst"]) + ".", "",
              f"Goals on these logs: every IAE within ±{100 * GOALS['real_rig_closed_loop_iae']:.0f} % of the rig's: "
              f"{met(r['goals']['closed_loop_iae_within_15pct'])}; the PD logs' trajectory RMS ≤ "
              f"{1e3 * GOALS['real_rig_closed_loop_pd_rms']:g} mrad on both axes: "
              f"{met(r['goals']['closed_loop_pd_rms_6mrad'])}; replay ≤ {GOALS['real_rig_replay_volts']:g} V "
              f"(worst {cl['replay_volts_worst']:.1e} V): {met(r['goals']['replay_volts_10mV'])}."]  # fmt: skip
    return lines + spread_lines(r) + settled_lines(r) + repeat_lines(r)


def spread_lines(r: dict) -> list[str]:
    """How far apart the members of each closed loop's ensemble come out (:func:`heli_mj.sysid.closed_loop.
    ensemble_starts`): their trajectory RMS, lowest to highest, per plant."""
    rows = [(g["log"], g["closed_loop"]) for g in r["logs"]
            if "ensemble" in g.get("closed_loop", {}).get("heli_mj", {})]
    if not rows:
        return []

    def span(e, a):
        lo, hi = e["rms"]["min"][a], e["rms"]["max"][a]
        return "—" if lo is None else f"{1e3 * lo:.3g}–{1e3 * hi:.3g}"

    def first(e):
        v = e.get("first", {}).get("rms", [None, None])  # results from before member 0's own figures: —
        return "; ".join("—" if x is None else f"{1e3 * x:.3g}" for x in v)

    members = rows[0][1]["heli_mj"]["ensemble"]["members"]
    lines = ["", "## The ensemble's spread", "",
             f"Each member's trajectory RMS, lowest to highest over the {members} start states: where a law switches "
             "or hunts over the counts at rest, starts no encoder tells apart part within seconds, and one run is "
             "one draw of what the model predicts. Then member 0's own, the run from the log's first state alone "
             "(`--ensemble 1`).", "",
             "| log | members' RMS θ; φ [mrad]: calibrated | preset | author | member 0: calibrated | preset |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for log, c in rows:
        lines.append(f"| {log} | " + " | ".join(f"{span(c[w]['ensemble'], 0)}; {span(c[w]['ensemble'], 1)}"
                                               for w in ("heli_mj", "preset", "author"))
                     + " | " + " | ".join(first(c[w]["ensemble"]) for w in ("heli_mj", "preset")) + " |")  # fmt: skip
    return lines


def settled_lines(r: dict) -> list[str]:
    """The closed loops at rest on their reference: how much each still works (:func:`volts_sd`; an ensemble's:
    its members' mean)."""
    rows = [(g["log"], g["closed_loop"]) for g in r["logs"] if g.get("closed_loop", {}).get("settled_volts_sd")]
    if not rows:
        return []

    def pair(v):
        return ", ".join("—" if x is None else f"{x:.2f}" for x in v)

    lines = ["", "## At rest on the reference", "",
             f"From {SETTLE_S:g} s after the reference's last step to the log's end: the standard deviation of the "
             "volts (Vp, Vy) of the rig and of each plant's closed loop, and their mean (where the loop holds the "
             "beam: one pair of angles is held by any volts whose torques the joints' friction takes up)"
             + ("." if r["settings"].get("ensemble", 1) == 1 else "; each plant's the mean over its members."),
             "",
             "| log | rig [V] | calibrated [V] | preset [V] | author [V] | mean: rig [V] | calibrated [V] | preset [V] "
             "| author [V] |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    plants = ("rig", "heli_mj", "preset", "author")
    for log, c in rows:
        cells = [pair(c[stat][w]) for stat in ("settled_volts_sd", "settled_volts_mean") for w in plants]
        lines.append(f"| {log} | " + " | ".join(cells) + " |")
    return lines


def repeat_lines(r: dict) -> list[str]:
    """The rig against itself (:func:`rig_repeats`), and the calibrated model's figures on the same pairs."""
    reps = r["closed_loop"].get("repeats") or []
    if not reps:
        return []
    logs = {g["log"]: g["closed_loop"]["heli_mj"] for g in r["logs"] if g.get("closed_loop")}
    lines = ["", "## The rig against itself", "",
             "Two runs of one controller with one reference, over the samples they share: the RMS of the "
             "difference between their angles, each run's IAE, and what that leaves any one model: half that RMS "
             "on one of the two runs at least, and an IAE off by |b − a| / (a + b) at least on one of them; a model "
             "of the rig's average, the runs departing from it independently and alike: that RMS / √2 from each. "
             "Beside them, the calibrated model's worse figure on the two (over each log's own range).", "",
             "| controller | runs | RMS θ, φ between the runs [mrad] | IAE θ, φ [rad·s] | any model, at best: RMS "
             "[mrad], IAE | the average's RMS [mrad] | calibrated: RMS [mrad], IAE |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for p in reps:
        m = [logs.get(k) for k in p["logs"]]
        if None in m:
            ours = "—"
        else:
            rms = [max(d["rms"][a] for d in m) for a in range(2)]
            iae = [max(abs(d["iae_model"][a] / d["iae_rig"][a] - 1) for d in m) for a in range(2)]
            ours = f"{1e3 * rms[0]:.3g}, {1e3 * rms[1]:.3g}; {100 * iae[0]:.0f} %, {100 * iae[1]:.0f} %"
        runs = " / ".join(p["logs"])
        lines.append(f"| {p['controller']} | {runs} | {1e3 * p['rms'][0]:.3g}, {1e3 * p['rms'][1]:.3g} "
                     f"| {p['iae'][0][0]:.3f} / {p['iae'][1][0]:.3f}, {p['iae'][0][1]:.3f} / {p['iae'][1][1]:.3f} | "
                     f"{1e3 * p['floor_rms'][0]:.3g}, {1e3 * p['floor_rms'][1]:.3g}; {100 * p['floor_iae'][0]:.0f} %, "
                     f"{100 * p['floor_iae'][1]:.0f} % | {1e3 * p['noise_rms'][0]:.3g}, "
                     f"{1e3 * p['noise_rms'][1]:.3g} | {ours} |")  # fmt: skip
    return lines


def add_arguments(ap) -> None:
    from heli_mj.argtypes import positive_int, seconds
    from heli_mj.sysid.member import MAX_ITER
    from heli_mj.sysid.predict import WINDOW

    ap.add_argument("--no-ripple", dest="ripple", action="store_false",
                    help="keep the member's torque ripple in every fold (default: a closed-loop fold's own closed "
                         "loops choose it, ripple_study.py's grid)")  # fmt: skip
    ap.add_argument("--data", required=False, help="the folder of Quanser Aero logs with log.toml manifests")
    ap.add_argument("--window", type=seconds, default=WINDOW,
                    help=f"the predictions' window length, s (default {WINDOW:g})")
    ap.add_argument("--max-iter", type=positive_int, default=MAX_ITER,
                    help=f"largest number of fit iterations (default {MAX_ITER})")
    ap.add_argument("--fit-window", type=seconds, default=None,
                    help="the fit's window, s (default: identify --rig's, heli_mj.sysid.member.FIT_WINDOW)")
    ap.add_argument("--mjcf", default=None, help="the member MJCF the folds calibrate (default mjcf/aero.xml)")
    ap.add_argument("--params", default=None,
                    help="the parameters freed: a list, +LIST (besides identify --rig's defaults) or -LIST (without)")
    ap.add_argument("--ensemble", type=positive_int, default=ENSEMBLE,
                    help=f"start states per closed loop, the log's first and others within half an encoder count "
                         f"of it, on every plant (heli-mj predict --ensemble; default {ENSEMBLE})")  # fmt: skip
    ap.add_argument("--window-states", choices=("auto", "free", "measured"), default="auto",
                    help="the fit's window states (identify --window-states; default auto)")
    locked_argument(ap)


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
