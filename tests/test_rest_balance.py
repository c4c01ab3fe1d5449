"""benchmarks/rest_balance.py: the static torques that friction must take up where a closed loop rests."""

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import benchmark_module, one_line_exit_2

ROOT = Path(__file__).resolve().parents[1]


def test_the_static_torques_add_up_and_gravity_is_the_beams():
    """On the preset, the rotors' and gravity's pitch torques at rest add up to what MuJoCo gives with both rotors
    on, gravity's is ``−m·g·(lx·cos θ − lz·sin θ)`` of the preset's beam, and a rotor at rest puts nothing on the
    joints; friction, damping and the torque ripple are left out."""
    import mujoco

    from heli_mj.model.mjcf import load_rig, nominal_params, rig_mjcf

    rb = benchmark_module("rest_balance")
    path = rig_mjcf("aero")
    p = nominal_params(path)
    theta, phi = np.array([0.0, 0.3, 0.55]), np.array([0.0, 0.4, -0.8])
    volts = np.array([[10.0, 11.0], [12.0, 7.0], [0.0, 0.0]])
    speeds = np.array([[9.0, 11.5], [12.0, 7.0], [0.0, 0.0]])
    model = load_rig(path)
    st = rb.static_torques(model, theta, phi, volts, speeds)
    assert not model.dof_frictionloss.any() and not model.dof_damping.any() and not model.actuator_gainprm[:, 3].any()
    hand = -p.m * p.g * (p.lx * np.cos(theta) - p.lz * np.sin(theta))
    assert st["pitch"][:, 2] == pytest.approx(hand, rel=1e-9, abs=1e-15)
    assert st["pitch"][2, :2] == pytest.approx([0.0, 0.0], abs=1e-15) and st["yaw"][2] == pytest.approx(0, abs=1e-15)
    both = load_rig(path)  # both rotors at once, as the rig runs them
    both.dof_frictionloss[:], both.dof_damping[:], both.actuator_gainprm[:, 3] = 0.0, 0.0, 0.0
    d = mujoco.MjData(both)
    for k in range(2):
        d.qpos[both.joint("pitch").qposadr[0]], d.qpos[both.joint("yaw").qposadr[0]] = theta[k], phi[k]
        d.ctrl[:], d.act[:] = volts[k], speeds[k]
        mujoco.mj_forward(both, d)
        f = d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias
        assert st["pitch"][k].sum() == pytest.approx(f[both.joint("pitch").dofadr[0]], rel=1e-9)
        assert st["yaw"][k] == pytest.approx(f[both.joint("yaw").dofadr[0]], rel=1e-9)
    assert st["pitch"][0, 0] > 0 and st["pitch"][0, 1] != 0  # the main rotor lifts; the tail rotor's reaction


def test_the_calibrated_member_keeps_what_its_fit_gives_it():
    """A fitted member with a friction the preset lacks is compiled with it, and a plant's parameters are read back
    from its model before its friction is taken out (the figures a plant's rows carry)."""
    import dataclasses

    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params

    rb = benchmark_module("rest_balance")
    base = rig_mjcf("aero")
    fitted = dataclasses.replace(rig_params(load_rig(base)), Fp=1.5e-3, Fy=4e-3, tau_y=0.05)
    model = rb.member_model(fitted, base)
    back = rig_params(model)
    assert (back.Fp, back.Fy, back.tau_y) == pytest.approx((1.5e-3, 4e-3, 0.05), rel=1e-12)
    def log(n: int, vy: float):
        t = np.arange(n) * 0.002
        return SimpleNamespace(t=t, period=0.002, reference=np.where(t[:, None] >= 1.0, [0.5, 0.7], 0.0),
                               volts=np.full((n, 2), [10.0, vy]), angles=np.tile([0.5, 0.7], (n, 1)))  # fmt: skip

    rows = rb.plant_rows(model, {"one": log(6000, 11.0), "two": log(6000, 8.0)})
    assert (rows["Fp"], rows["Fy"]) == pytest.approx((1.5e-3, 4e-3), rel=1e-12)
    assert rows["logs"]["one"]["samples"] == 500  # from SETTLE_S after the step on: 11–12 s
    assert rows["logs"]["one"]["pitch"]["tail rotor"] > rows["logs"]["two"]["pitch"]["tail rotor"] > 0
    with pytest.raises(SystemExit, match="no rest to weigh"):  # a log that ends before it rests
        rb.plant_rows(model, {"short": log(3000, 11.0)})


def test_the_balance_scales_recover_the_torques_that_hold_every_rest():
    """Rest states held exactly by a main rotor 1.1× and a tail rotor 0.8× as strong: the least-squares scales
    are those, and leave nothing for friction to hold."""
    rb = benchmark_module("rest_balance")
    rng = np.random.default_rng(0)
    main, tail = rng.uniform(5e-3, 15e-3, 8), rng.uniform(3e-3, 12e-3, 8)
    parts = np.column_stack([main, tail, -(1.1 * main + 0.8 * tail)])
    scales, left = rb.balance_scales(parts)
    assert scales == pytest.approx([1.1, 0.8], rel=1e-9) and np.abs(left).max() < 1e-15


def test_bad_input_is_one_line(tmp_path):
    """Without --data, or closed loops without their reference, one line and exit 2, before anything is fitted."""
    assert "--data DIR is required" in one_line_exit_2("rest_balance.py")
    from test_locked import _shared_layout

    _shared_layout(tmp_path)
    assert "needs its reference" in one_line_exit_2("rest_balance.py", "--data", str(tmp_path))


def test_the_committed_study_is_the_scripts_rendering():
    """benchmarks/rest_balance.md is what the script renders from its committed JSON; each log's sum is its parts',
    and the scaled sums are the scales' (as the docs quote them)."""
    rb = benchmark_module("rest_balance")
    r = json.loads((ROOT / "benchmarks" / "rest_balance.json").read_text(encoding="utf-8"))
    assert (ROOT / "benchmarks" / "rest_balance.md").read_text(encoding="utf-8") == rb.render(r)
    for p in r["plants"].values():
        s = p["scales"]
        for name, row in p["logs"].items():
            parts = [row["pitch"][k] for k in rb.PARTS]
            assert row["pitch_sum"] == pytest.approx(sum(parts), rel=1e-9)
            assert p["scaled_sums"][name] == pytest.approx(s[0] * parts[0] + s[1] * parts[1] + parts[2], abs=1e-12)
        assert p["pitch_band"] == max(abs(row["pitch_sum"]) for row in p["logs"].values())


def test_the_docs_quote_the_committed_study():
    """docs/identification.md's "What holds the beam at rest" gives the committed study's figures: the calibrated
    member's sums and band, its fit's Coulomb level, the scales and what they leave, the preset's band, the yaw."""
    r = json.loads((ROOT / "benchmarks" / "rest_balance.json").read_text(encoding="utf-8"))
    flat = " ".join((ROOT / "docs" / "identification.md").read_text(encoding="utf-8").split())
    cal, pre = r["plants"]["calibrated"], r["plants"]["preset"]
    sums = [row["pitch_sum"] for row in cal["logs"].values()]

    def signed(v: float) -> str:
        return f"{1e3 * v:+.2f}".replace("-", "−")

    locked = benchmark_module("bench_real_rig").locked_words(r["settings"])
    assert f"`python benchmarks/rest_balance.py --data DIR{locked}` (`benchmarks/rest_balance.md`)" in flat
    assert f"the sums lie between {signed(min(sums))} and {signed(max(sums))} mN·m" in flat
    assert f"every rest is held by {1e3 * cal['pitch_band']:.3g} mN·m" in flat
    assert f"where that member's fit takes {1e3 * cal['Fp']:.3g}" in flat
    s = cal["scales"]
    assert f"(× {s[0]:.3f} and × {s[1]:.3f} hold every rest within {1e3 * cal['scaled_band']:.3g} mN·m)" in flat
    assert f"without friction, would need {1e3 * pre['pitch_band']:.3g}" in flat and pre["Fp"] == 0
    assert f"over each closed loop's rest (from {r['settings']['settle_s']:g} s after its last step)" in flat
    assert r["settings"]["settle_s"] == benchmark_module("bench_real_rig").SETTLE_S
    assert (f"On the yaw the rests need {1e3 * cal['yaw_band']:.3g} mN·m" in flat
            and f"within the fit's {1e3 * cal['Fy']:.3g}" in flat and cal["yaw_band"] < cal["Fy"])  # fmt: skip
    assert cal["pitch_band"] < cal["Fp"]  # "the rests ask for no more friction than the free swing does"
