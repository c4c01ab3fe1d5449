"""What holds the Aero's beam at rest on its reference: each plant's static torques there (an experiment).

``python benchmarks/rest_balance.py --data DIR [--locked LOG:AXIS,…] [--out JSON] [--md FILE]``

Each closed loop of the shared logs ends at rest on its reference, and the rig holds one pair of angles there with two
pairs of volts: its PID with more on the main rotor and less on the tail rotor than its other laws
(``docs/identification.md``, "Where the loops come to rest"). A beam at rest is held by its joints' friction: the
static torque a plant puts on each joint there (its rotors at the speeds the logged volts drive them to, gravity),
friction left out, must lie within its Coulomb level. No loop is simulated and nothing is fitted to this: per plant
(the preset ``mjcf/aero.xml``, and the member calibrated on every log by ``identify --rig aero``'s defaults), over
each closed loop's samples from ``bench_real_rig.SETTLE_S`` after its reference's last step, the mean static torque
on the pitch from the main rotor, from the tail rotor (its reaction torque acts about the pitch axis) and from
gravity, their sum, and the mean sum on the yaw. Then the pair of scales of the two rotors' pitch torques that puts
every log's sum nearest 0 (least squares): how far each rotor's torque on the pitch would have to move for the rig's
rest states to need no more friction than the largest sum left.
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

from _choice import experiments_of  # noqa: E402
from _report import heading, report_main, run_record  # noqa: E402
from bench_real_rig import SETTLE_S, locked_argument, locked_words, settled_samples  # noqa: E402

PARTS = ("main rotor", "tail rotor", "gravity")
"""The pitch torques at rest, in the order the result keeps them."""


def static_torques(model, theta: np.ndarray, phi: np.ndarray, volts: np.ndarray, speeds: np.ndarray) -> dict:
    """Per sample, the static torques on the joints of the compiled member ``model`` at angles ``theta``, ``phi``
    (rad), at rest (no joint speed), with its rotors at ``speeds`` ``(n, 2)`` (``heli_mj.model.rotor_states``)
    driven by ``volts`` ``(n, 2)`` (the rotors' spin-up reaction follows from both): ``{"pitch": (n, 3)`` main
    rotor, tail rotor, gravity ``, "yaw": (n,)`` their sum on the yaw ``}``, N·m. Friction and damping are left out
    (what friction must hold is the question) and so is the rotors' torque ripple (a shake about 0 at the rotors'
    speed). MuJoCo is the reference here, three forwards a sample (some 0.3 s for a log's 15 s at rest)."""
    import mujoco

    m = model
    m.dof_frictionloss[:] = 0.0
    m.dof_damping[:] = 0.0
    m.actuator_gainprm[:, 3] = 0.0  # the torque ripple's amplitude: a shake about 0, not a torque that holds
    d = mujoco.MjData(m)
    pitch, yaw = m.joint("pitch"), m.joint("yaw")
    qp, qy, vp, vy = pitch.qposadr[0], yaw.qposadr[0], pitch.dofadr[0], yaw.dofadr[0]
    n = len(theta)
    out_p, out_y = np.zeros((n, 3)), np.zeros(n)

    def net(k: int, on: tuple[bool, bool]) -> tuple[float, float]:
        mujoco.mj_resetData(m, d)
        d.qpos[qp], d.qpos[qy] = theta[k], phi[k]
        d.ctrl[:] = np.where(on, volts[k], 0.0)
        if m.na:  # rotors with a lag: their speeds are the actuators' states
            d.act[:] = np.where(on, speeds[k], 0.0)
        mujoco.mj_forward(m, d)
        f = d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias
        return float(f[vp]), float(f[vy])

    for k in range(n):
        g_p, g_y = net(k, (False, False))
        main_p, main_y = net(k, (True, False))
        tail_p, tail_y = net(k, (False, True))
        out_p[k] = (main_p - g_p, tail_p - g_p, g_p)
        out_y[k] = (main_y - g_y) + (tail_y - g_y) + g_y
    return {"pitch": out_p, "yaw": out_y}


def balance_scales(parts: np.ndarray) -> tuple[list[float], np.ndarray]:
    """The scales ``(s_main, s_tail)`` of the rotors' pitch torques that put every row's sum
    ``s_main·main + s_tail·tail + gravity`` nearest 0 (least squares over the rows of ``parts`` ``(L, 3)``), and
    the sums they leave ``(L,)``."""
    a, b = parts[:, :2], -parts[:, 2]
    s, *_ = np.linalg.lstsq(a, b, rcond=None)
    return [float(v) for v in s], a @ s - b


def member_model(params, base: Path):
    """The compiled member of ``base`` with ``params`` written into its file (``member_xml``, in a temporary folder
    removed after): ``apply_params`` cannot give a friction to a joint the base compiled without."""
    from heli_mj.model.mjcf import load_rig
    from heli_mj.sysid.results import member_xml

    with tempfile.TemporaryDirectory(prefix="heli-mj-rest-") as tmp:
        path = Path(tmp) / base.name
        path.write_text(member_xml(params, base), encoding="utf-8")
        return load_rig(path)


def plant_rows(model, loops: dict) -> dict:
    """One plant's (a compiled member, its own parameters read back from it) rest balance over the closed loops
    ``loops`` (name → log)."""
    import math

    from heli_mj.model.params import rig_params, rotor_states

    params = rig_params(model)  # before static_torques takes its friction out
    rows = {}
    for name, lg in loops.items():
        rest = settled_samples(lg.t, lg.reference)
        if not rest.any():
            raise SystemExit(f"{name}: ends before {SETTLE_S:g} s after its reference's last step: no rest to weigh")
        n_sub = max(1, math.ceil(lg.period / float(model.opt.timestep) - 1e-9))  # MuJoCo's steps a sample
        speeds = rotor_states(lg.volts, params, lg.period / n_sub, n_sub)  # as predict replays the log
        st = static_torques(model, lg.angles[rest, 0], lg.angles[rest, 1], lg.volts[rest], speeds[rest])
        mean = st["pitch"].mean(axis=0)
        rows[name] = {"samples": int(rest.sum()), "volts": lg.volts[rest].mean(axis=0).tolist(),
                      "pitch": dict(zip(PARTS, mean.tolist())), "pitch_sum": float(mean.sum()),
                      "yaw_sum": float(st["yaw"].mean())}  # fmt: skip
    parts = np.array([[r["pitch"][k] for k in PARTS] for r in rows.values()])
    scales, left = balance_scales(parts)
    sums = parts.sum(axis=1)
    return {"Fp": params.Fp, "Fy": params.Fy, "logs": rows,
            "pitch_band": float(np.abs(sums).max()), "yaw_band": float(max(abs(r["yaw_sum"]) for r in rows.values())),
            "scales": scales, "scaled_sums": dict(zip(rows, left.tolist())),
            "scaled_band": float(np.abs(left).max())}  # fmt: skip


def measure(args) -> dict:
    if not args.data:
        raise SystemExit("--data DIR is required (the folder of log.toml manifests)")
    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.sysid.member import identify_member

    manifests, logs, experiment, closed = experiments_of(Path(args.data), args.locked)
    data = Path(args.data)
    loops = {str(p.parent.relative_to(data)): logs[p] for p in manifests if experiment[p] in closed}
    if any(lg.reference is None for lg in loops.values()):
        raise SystemExit(f"{args.data}: every closed-loop log needs its reference (theta_ref, phi_ref) to find its "
                         "rest after the last step")  # fmt: skip
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    member = rig_mjcf("aero")
    fit = identify_member([logs[p] for p in manifests], member)
    plants = {"preset": plant_rows(load_rig(member), loops),
              "calibrated": plant_rows(member_model(fit.params, member), loops)}  # fmt: skip
    load_after = os.getloadavg()
    return {**run_record(load_before, load_after), "settings": {"locked": list(args.locked), "settle_s": SETTLE_S},
            "seconds": time.perf_counter() - t0, "fit_status": fit.status, "plants": plants}  # fmt: skip


def mnm(v: float) -> str:
    return f"{1e3 * v:+.2f}"


def render(r: dict) -> str:
    lines = heading(
        "What holds the Aero's beam at rest on its reference (an experiment)",
        f"python benchmarks/rest_balance.py --data DIR{locked_words(r['settings'])}", r,
        f"Per closed loop, from {r['settings']['settle_s']:g} s after its reference's last step: the mean static "
        "torque on the pitch (friction left out) of the main rotor, the tail rotor and gravity, at the logged angles "
        "and the rotor speeds the logged volts drive; their sum, and the sum on the yaw. A beam at rest needs a "
        "Coulomb level at least as large as each sum. Plants: the preset `aero.xml` and the member calibrated on "
        f"every log (identify --rig aero's defaults: {r['fit_status']}).",
    )  # fmt: skip
    for who, p in r["plants"].items():
        lines += [f"## {who}", "", "| log | volts Vp, Vy [V] | main rotor [mN·m] | tail rotor [mN·m] | "
                  "gravity [mN·m] | sum on the pitch [mN·m] | sum on the yaw [mN·m] | sum, rotors scaled [mN·m] |",
                  "|---|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
        for name, row in p["logs"].items():
            v = row["volts"]
            lines.append(f"| {name} | {v[0]:.2f}, {v[1]:.2f} | " + " | ".join(mnm(row["pitch"][k]) for k in PARTS)
                         + f" | {mnm(row['pitch_sum'])} | {mnm(row['yaw_sum'])} | {mnm(p['scaled_sums'][name])} |")
        s = p["scales"]
        lines += ["", f"Its Coulomb friction: pitch {1e3 * p['Fp']:.3g}, yaw {1e3 * p['Fy']:.3g} mN·m. Holding every "
                  f"log's rest takes at least {1e3 * p['pitch_band']:.3g} mN·m on the pitch and "
                  f"{1e3 * p['yaw_band']:.3g} on the yaw; with the main rotor's pitch torque × {s[0]:.3f} and the "
                  f"tail rotor's × {s[1]:.3f} (least squares), {1e3 * p['scaled_band']:.3g} on the pitch.", ""]
    return "\n".join(lines).rstrip() + "\n"


def add_arguments(ap) -> None:
    ap.add_argument("--data", help="the folder of Quanser Aero logs with log.toml manifests")
    locked_argument(ap)


if __name__ == "__main__":
    sys.exit(report_main(sys.argv[1:], __doc__.splitlines()[0], measure, render, add_arguments))
