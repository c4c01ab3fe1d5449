"""Stiction (``RigParams.stiction_p``, ``stiction_y``): a joint's friction holds ``F + s`` at rest and gives ``s``
back along a Stribeck curve as it slides, in the MJCF (the joint's ``user`` data, the passive-force callback) and
the twin alike."""

from __future__ import annotations

import dataclasses
import math
import re

import mujoco
import numpy as np
import pytest

from heli_mj.apps import validate
from heli_mj.errors import ModelFileError, ParameterError
from heli_mj.model.kernels import RigTwin
from heli_mj.model.mjcf import load_rig, rig_mjcf
from heli_mj.model.params import apply_params, model_ids, rig_params
from heli_mj.sysid.member import MemberRig, with_inertias
from heli_mj.sysid.results import member_xml

STICK = {"Fp": 0.6e-3, "stiction_p": 0.8e-3, "stribeck_p": 0.03, "Fy": 2.5e-3, "stiction_y": 2e-3, "stribeck_y": 0.05}


def _member(tmp_path, name: str, **changes):
    p = with_inertias(rig_params(load_rig(rig_mjcf("aero"))), **changes)
    path = tmp_path / f"{name}.xml"
    path.write_text(member_xml(p, rig_mjcf("aero")))
    return path, p


def _runs(path, p, x0, volts, dt, every: int = 100):
    """MuJoCo's states under the held ``volts`` ``(T, 1, 2)`` from ``x0`` at every ``every``-th step, and the twin's
    there (``every`` steps a call, on the same clock)."""
    mj = validate.simulate_member(load_rig(path), x0, volts)
    twin, x, ref = RigTwin(p), x0, [x0]
    for k in range(0, volts.shape[0], every):
        x = twin.step(x, volts[k], dt, every, t=k * dt)
        ref.append(x)
    return mj[::every], np.array(ref)


def test_stiction_is_written_read_and_applied_alike(tmp_path):
    """A member with stiction on both joints: the file holds the level at rest as its frictionloss and the stiction
    and Stribeck speed as the joints' user data, and reads back the same; MuJoCo and the twin agree to round-off
    over 2 s of a swing that slides and sticks; and the stiction moves both joints (neither side can leave it out)."""
    path, p = _member(tmp_path, "stick", **STICK)
    text = path.read_text()
    assert 'nuser_jnt="2"' in text and 'user="0.0008 0.03"' in text and 'frictionloss="0.0014' in text
    back = rig_params(load_rig(path))
    for n, v in STICK.items():
        assert getattr(back, n) == pytest.approx(v, rel=1e-12), n
    x0 = np.array([[0.3, 0.0, 0.0, 0.3, 9.0, 11.0]])
    volts = np.tile([[[9.0, 11.0]]], (2000, 1, 1))  # held: the twin steps them 100 at a time
    mj, twin = _runs(path, p, x0, volts, 1e-3)
    assert np.abs(mj - twin).max() < 1e-10
    slide, _ = _member(tmp_path, "slide", **{**STICK, "stiction_p": 0.0, "stiction_y": 0.0})
    mj0 = validate.simulate_member(load_rig(slide), x0, volts)[::100]
    moved = np.abs(mj - mj0).max(axis=(0, 1))
    assert moved[0] > 1e-3 and moved[2] > 1e-3


def test_the_slip_torque_is_the_stribeck_curve_by_hand(tmp_path):
    """MuJoCo's passive force of a sliding joint, less its damping, is ``s·(1 − exp(−(v/v_s)²))·sign v``: at
    ``v = v_s`` that is ``s·(1 − 1/e)`` (by hand: 0.8e-3 × 0.632 = 0.506 mN·m on the pitch), its sign the speed's."""
    path, p = _member(tmp_path, "stick", **STICK)
    model = load_rig(path)
    ids = model_ids(model)
    data = mujoco.MjData(model)
    for v, want in ((0.03, 0.8e-3 * (1 - math.exp(-1.0))), (-0.03, -0.8e-3 * (1 - math.exp(-1.0))), (0.0, 0.0),
                    (3.0, 0.8e-3)):  # fmt: skip
        data.qvel[:] = 0.0
        data.qvel[ids["pitch_dof"]] = v
        data.act[:] = 0.0
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)
        got = data.qfrc_passive[ids["pitch_dof"]] + p.Bp * v
        assert got == pytest.approx(want, rel=1e-9, abs=1e-15)
        assert RigTwin(p).slip_torques(np.array([0.0, v, 0.0, 0.0, 0.0, 0.0]))[0] == pytest.approx(want, rel=1e-12)
    data.qvel[:] = 0.0
    data.qvel[ids["yaw_dof"]] = -0.05  # the yaw at minus its Stribeck speed: −2e-3 × (1 − 1/e) = −1.264 mN·m
    mujoco.mj_forward(model, data)
    assert data.qfrc_passive[ids["yaw_dof"]] - p.By * 0.05 == pytest.approx(-1.2642e-3, rel=1e-4)


def test_a_joint_at_rest_holds_its_level_and_slides_at_its_sliding_friction(tmp_path):
    """On a level beam with gravity off: a steady torque between the sliding friction and the level at rest leaves
    the joint (nearly) still, as it would a joint without stiction only below its sliding friction; spun at 2 rad/s
    the joint slows at its sliding friction alone."""
    path, p = _member(tmp_path, "stick", **STICK, g=0.0)
    model = load_rig(path)
    ids = model_ids(model)
    pd = ids["pitch_dof"]

    def creep(torque: float, stiction: bool) -> float:
        m = model if stiction else load_rig(_member(tmp_path, "bare", **{**STICK, "stiction_p": 0.0, "g": 0.0})[0])
        d = mujoco.MjData(m)
        d.qfrc_applied[pd] = torque
        for _ in range(1000):
            mujoco.mj_step(m, d)
        return abs(float(d.qpos[ids["pitch_qpos"]]))

    between = 1.1e-3  # above Fp (0.6e-3), below Fp + stiction (1.4e-3)
    assert creep(between, True) < 1e-3 < creep(between, False)
    d = mujoco.MjData(model)
    d.qvel[pd] = 2.0
    mujoco.mj_forward(model, d)
    decel = -(d.qacc[pd] * p.Mpp) - p.Bp * 2.0  # the friction torque while sliding fast
    assert decel == pytest.approx(p.Fp + p.stiction_p * math.exp(-((2.0 / p.stribeck_p) ** 2)), rel=1e-6)


def test_validate_passes_on_a_member_with_stiction(tmp_path):
    path, _ = _member(tmp_path, "stick", **STICK)
    report = validate.run_member(path, duration=2.0)
    assert all(row.ok for row in report.rows)


LINEAR_MEMBER = """
import dataclasses, sys
import mujoco, numpy as np
from heli_mj.model.callbacks import needs_callbacks
from heli_mj.model.kernels import RigTwin
from heli_mj.model.mjcf import load_rig
from heli_mj.model.params import apply_params, model_ids, rig_params
m = load_rig(sys.argv[1])
assert not needs_callbacks(m)  # linear rotors, a stiction of 0: no callback installed in this fresh process
q = dataclasses.replace(rig_params(m), Fp=1e-3, stiction_p=2e-3)
apply_params(m, q)
d = mujoco.MjData(m)
pd = model_ids(m)["pitch_dof"]
d.qvel[pd] = 0.03
mujoco.mj_forward(m, d)
x = np.zeros(6)
x[1] = 0.03
print(d.qfrc_passive[pd] + q.Bp * 0.03, RigTwin(q).slip_torques(x)[0])
"""


def test_a_stiction_written_onto_a_loaded_model_is_applied_by_mujoco(tmp_path):
    """A member whose file has no stiction loads without the callbacks (a linear-rotor member needs none); writing a
    stiction onto it installs them, and MuJoCo then gives the torque the twin does (a fresh process: no other test
    has installed them)."""
    import subprocess
    import sys

    text = rig_mjcf("thesis").read_text(encoding="utf-8")
    compiler = '<compiler angle="radian" autolimits="true"/>'
    pitch = '<joint name="pitch" type="hinge" axis="0 -1 0" damping="0.8"'
    text = text.replace('constraint="disable"', 'constraint="enable"')
    text = text.replace(compiler, compiler + '<size nuser_jnt="2"/>')
    text = text.replace(pitch + "/>", pitch + ' frictionloss="0.003" user="0 0.03"/>')
    assert text.count('user="0 0.03"') == 1
    path = tmp_path / "linear.xml"
    path.write_text(text, encoding="utf-8")
    out = subprocess.run([sys.executable, "-c", LINEAR_MEMBER, str(path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    mj, twin = (float(v) for v in out.stdout.split())
    assert mj == pytest.approx(twin, rel=1e-9) and twin == pytest.approx(2e-3 * (1 - math.exp(-1.0)), rel=1e-12)


def test_stiction_needs_the_callbacks_and_a_model_with_joint_user_data(tmp_path):
    path, p = _member(tmp_path, "stick", **STICK)
    plain_path, _ = _member(tmp_path, "plain", Fp=STICK["Fp"], Fy=STICK["Fy"])  # friction, no joint user data
    assert "nuser_jnt" not in plain_path.read_text()
    plain = load_rig(plain_path)
    with pytest.raises(ParameterError, match="nuser_jnt"):
        apply_params(plain, p)
    model = load_rig(path)
    apply_params(model, dataclasses.replace(p, stiction_y=1e-3))
    assert rig_params(model).stiction_y == pytest.approx(1e-3) and rig_params(model).Fy == pytest.approx(p.Fy)


@pytest.mark.parametrize("user, frictionloss, match", [
    ("-1e-4 0.03", "0.002", ">= 0"),
    ("1e-4 0", "0.002", "Stribeck speed > 0"),
    ("0.003 0.03", "0.002", "at most the frictionloss"),
    ("nan 0.03", "0.002", "finite"),
])  # fmt: skip
def test_a_stiction_no_joint_can_have_is_refused_in_one_line(tmp_path, user, frictionloss, match):
    path, _ = _member(tmp_path, "stick", **STICK)
    text = re.sub(r'(<joint name="pitch"[^>]*?)frictionloss="[^"]*"', rf'\1frictionloss="{frictionloss}"',
                  path.read_text().replace('user="0.0008 0.03"', f'user="{user}"'))  # fmt: skip
    bad = tmp_path / "bad.xml"
    bad.write_text(text)
    with pytest.raises(ModelFileError, match=match) as err:
        rig_params(load_rig(bad))
    assert "\n" not in str(err.value) and "'pitch'" in str(err.value)


def test_freeing_stiction_needs_a_stribeck_speed(tmp_path):
    with pytest.raises(ParameterError, match="Stribeck speed") as err:
        MemberRig(rig_mjcf("aero"), "Fp,stiction_p")
    assert "\n" not in str(err.value)
    path, _ = _member(tmp_path, "stick", **STICK)
    rig = MemberRig(path, "Fp,stiction_p,stiction_y")
    assert rig.start_values["stiction_p"] == pytest.approx(0.8e-3)


CACHED_CALLBACKS = """
import mujoco, numpy as np
from heli_mj.model import callbacks
from heli_mj.model.kernels import RigTwin
from heli_mj.model.mjcf import load_rig, rig_mjcf
from heli_mj.model.params import model_ids, rig_params
m = load_rig(rig_mjcf("aero"))  # installs the callbacks: compiled, or loaded from numba's cache
gain, spin = callbacks._callback_addresses.keep
d, ids, twin = mujoco.MjData(m), model_ids(m), RigTwin(rig_params(m))
x = np.array([0.3, 0.4, 0.0, -0.5, 6.0, -3.0])  # θ, θ̇, φ, φ̇, a_p, a_y
d.qpos[[ids["pitch_qpos"], ids["yaw_qpos"]]] = x[0], x[2]
d.qvel[[ids["pitch_dof"], ids["yaw_dof"]]] = x[1], x[3]
d.act[:] = x[4:]
d.ctrl[:] = [12.0, 9.0]
mujoco.mj_forward(m, d)
want = twin.spin_torques(x, d.ctrl, t=0.0) + [-twin.params.Bp * x[1], -twin.params.By * x[3]]
got = d.qfrc_passive[[ids["pitch_dof"], ids["yaw_dof"]]]
print(gain.cache_hits, spin.cache_hits, float(np.max(np.abs(got - want))))
"""


def test_a_second_process_loads_the_rotors_callbacks_from_the_cache_and_they_still_act():
    """The rotors' callbacks bake in no address of the process that compiled them (MuJoCo's mj_applyFT is called by
    name), so numba's cache holds them: a fresh process loads both instead of compiling them again (about 1.5 s of
    every command on the Aero), and MuJoCo's passive torques are still the twin's spin reaction and damping."""
    import subprocess
    import sys

    runs = [subprocess.run([sys.executable, "-c", CACHED_CALLBACKS], capture_output=True, text=True, timeout=300)
            for _ in range(2)]  # fmt: skip
    assert all(r.returncode == 0 for r in runs), [r.stderr for r in runs]
    gain_hits, spin_hits, err = runs[1].stdout.split()
    assert (gain_hits, spin_hits) == ("1", "1") and float(err) < 1e-12, runs[1].stdout
    assert float(runs[0].stdout.split()[2]) < 1e-12
