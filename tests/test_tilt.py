"""The beam's principal axes turned about the pitch axis (``RigParams.tilt``): read, written, simulated, fitted."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from test_rig import aero_session, aero_truth

from heli_mj.apps import validate
from heli_mj.errors import ModelFileError, ParameterError
from heli_mj.model.mjcf import load_rig, rig_mjcf, thesis_expressible
from heli_mj.model.params import apply_params, model_ids, rig_params
from heli_mj.sysid.results import member_xml, not_rigid


def _member(tmp_path, name: str, **changes):
    base = rig_params(load_rig(rig_mjcf("aero")))
    p = dataclasses.replace(base, **changes)
    path = tmp_path / f"{name}.xml"
    path.write_text(member_xml(p, rig_mjcf("aero")))
    return path, p


@pytest.mark.parametrize("tilt", [0.2, -0.5, 0.0])
def test_a_tilt_written_into_the_mjcf_reads_back_with_the_same_principal_inertias(tmp_path, tilt):
    path, p = _member(tmp_path, "m", tilt=tilt)
    back = rig_params(load_rig(path))
    assert back.tilt == pytest.approx(tilt, abs=1e-12)
    for n in ("Mpp", "Jy", "Jc", "m", "lx", "lz"):
        assert getattr(back, n) == pytest.approx(getattr(p, n), rel=1e-12), n
    assert ("quat=" in path.read_text()) == (tilt != 0.0)
    assert thesis_expressible(path) is False


def test_the_yaw_inertia_goes_as_the_cosine_squared_of_pitch_plus_tilt_in_mujoco(tmp_path):
    """By hand: the beam's principal inertias (a, J, a + Jc) on axes turned by the tilt about the pitch axis, the
    yaw frame's Jy − a: MuJoCo's yaw inertia at pitch θ is Jy + Jc·cos²(θ + tilt) + m·lz²·sin²θ."""
    path, p = _member(tmp_path, "m", tilt=0.3)
    model = load_rig(path)
    ids = model_ids(model)
    data = mujoco.MjData(model)
    full = np.zeros((model.nv, model.nv))
    for theta in (-1.0, -0.3, 0.0, 0.3, 1.2):
        data.qpos[ids["pitch_qpos"]] = theta
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        hand = p.Jy + p.Jc * math.cos(theta + 0.3) ** 2 + p.m * (p.lz * math.sin(theta)) ** 2
        assert full[ids["yaw_dof"], ids["yaw_dof"]] == pytest.approx(hand, rel=1e-12), theta
        assert full[ids["yaw_dof"], ids["pitch_dof"]] == pytest.approx(0.0, abs=1e-15)  # the pitch axis stays principal
        assert full[ids["pitch_dof"], ids["pitch_dof"]] == pytest.approx(p.Mpp, rel=1e-12)


def test_a_tilted_member_with_coulomb_friction_validates_to_round_off(tmp_path):
    """MuJoCo against the twin on a calibrated-looking member: the principal axes tilted and Coulomb friction on
    both joints, which stick and slip under the random profile. Every row holds (the solver's tolerance near
    round-off in aero.xml, the order measured on a flow where both joints keep turning)."""
    path, _ = _member(tmp_path, "m", tilt=0.15, Fp=2e-3, Fy=4e-3)
    report = validate.run_member(path, duration=4.0, label="tilted")
    assert report.ok, report.table()
    assert any("MuJoCo vs the family's twin" in r.check for r in report.rows)


def test_a_beam_turned_off_its_pitch_axis_or_beyond_the_bound_is_refused(tmp_path):
    path, p = _member(tmp_path, "m", tilt=0.2)
    text = path.read_text()
    crooked = tmp_path / "crooked.xml"
    crooked.write_text(text.replace(text[text.index('quat="'):].split('"')[1], "0.98 0.1 0.1 0.1"))
    with pytest.raises(ModelFileError, match="pitch axis among its principal axes"):
        rig_params(load_rig(crooked))
    assert "within ±π/4" in not_rigid(dataclasses.replace(p, tilt=1.0), 1e-6)
    with pytest.raises(ParameterError, match="tilt"):
        apply_params(load_rig(path), dataclasses.replace(p, tilt=-0.9))


def test_the_fit_finds_a_tilt_the_preset_lacks():
    """The twin with the beam's principal axes tilted by 0.12 rad, swung hard by both rotors: fitted from the
    preset's 0 with the defaults and ``tilt``, it comes back within 5 mrad and inside its interval; the defaults
    alone leave a residual several times larger."""
    from heli_mj.sysid.member import MEMBER_DEFAULT, identify_member

    truth = dataclasses.replace(aero_truth(), tilt=0.12)
    logs = [aero_session(truth, seed, noise=5e-4) for seed in (1, 2)]
    res = identify_member(logs, rig_mjcf("aero"), params=(*MEMBER_DEFAULT, "tilt"))
    assert res.ok, res.table()
    lo, hi = res.ci95["tilt"]
    assert abs(res.params.tilt - 0.12) < 5e-3 and lo <= 0.12 <= hi, (res.params.tilt, lo, hi)
    without = identify_member(logs, rig_mjcf("aero"))
    assert without.fit["rms"][1] > 3 * res.fit["rms"][1], (without.fit["rms"], res.fit["rms"])


def test_the_controllers_nominal_model_turns_with_the_tilt(tmp_path):
    """The model-based laws' nominal rigid body (``controllers.base.nominal_vector``) against the twin's mass
    matrix and velocity terms on a tilted member with an off-axis centre of mass; at tilt 0 the vector is the
    untilted one to the bit."""
    from controllers.base import NOM_ISC, NOM_ISS, NOM_JY, NOM_ML2, NOM_Q2, NOM_QSC, nominal_vector
    from heli_mj.model.kernels import RigTwin

    base = rig_params(load_rig(rig_mjcf("aero")))
    p = dataclasses.replace(base, tilt=-0.4, lx=0.004)
    nom, twin = nominal_vector(p, True), RigTwin(p)
    for theta in (-1.1, -0.2, 0.0, 0.5, 1.3):
        c, s = math.cos(theta), math.sin(theta)
        m11 = nom[NOM_JY] + nom[NOM_ML2] * c * c + nom[NOM_ISC] * s * c + nom[NOM_ISS] * s * s
        q = nom[NOM_QSC] * s * c + nom[NOM_Q2] * (c * c - s * s)
        assert m11 == pytest.approx(twin.mass_matrix(theta)[1, 1], rel=1e-13), theta
        bias = twin.bias(np.array([theta, 0.0, 0.0, 1.0, 0.0, 0.0]))  # [m·g·d + q·φ̇², ·] at φ̇ = 1
        assert q == pytest.approx(bias[0] - twin.bias(np.array([theta, 0.0, 0.0, 0.0, 0.0, 0.0]))[0], rel=1e-12)
    flat = dataclasses.replace(p, tilt=0.0)
    nom0, m, lx, lz = nominal_vector(flat, True), flat.m, flat.lx, flat.lz
    jc = flat.Jc
    untilted = [jc + m * lx * lx, jc + m * lx * lx - m * lz * lz, m * lx * lz, -2.0 * m * lx * lz, m * lz * lz]
    assert [nom0[i] for i in (NOM_ML2, NOM_QSC, NOM_Q2, NOM_ISC, NOM_ISS)] == untilted  # to the bit


def _locked_log(truth, held: bool = True):
    """The yaw kicked to 4 rad/s and coasting for 6 s with no volts, the pitch held at 0 (``held``) or free: the
    twin at 500 Hz, angles exact."""
    from heli_mj.model.kernels import RigTwin
    from heli_mj.model.params import HELD_COLUMNS
    from heli_mj.sysid.riglog import RigLog

    twin = RigTwin(truth)
    twin.table[0, HELD_COLUMNS[0]] = 1.0 if held else 0.0
    n, period = 3000, 0.002
    x, angles = np.array([[0.0, 0.0, 0.0, 4.0, 0.0, 0.0]]), np.empty((n, 2))
    for k in range(n):
        angles[k] = x[0, [0, 2]]
        x = twin.step(x, np.zeros((1, 2)), period / 2, 2)
    return RigLog("locked", "csv", np.arange(n) * period, np.zeros((n, 2)), angles)


def test_a_pitch_held_still_while_the_yaw_turns_is_held_in_the_replays(tmp_path):
    """A tilted beam's pitch at 0 is no equilibrium while the yaw turns: free, the yaw's centrifugal torque swings
    it. A log whose pitch never moves while its yaw does (the Aero's ``coupling-locked-pitch``: held by hand) is
    replayed with the pitch held, through the twin (exactly: the log is its own) and through MuJoCo."""
    from heli_mj.sysid.member import predict_twin
    from heli_mj.sysid.predict import predict

    path, truth = _member(tmp_path, "m", tilt=0.12, Fy=3e-3)
    truth = rig_params(load_rig(path))
    lg = _locked_log(truth)
    assert lg.held == (True, False) and np.all(lg.angles[:, 0] == 0.0)
    free = _locked_log(truth, held=False)
    assert free.held == (False, False) and np.abs(free.angles[:, 0]).max() > 0.05  # the beam would swing
    twin = predict_twin(lg, truth, 1.0)
    (mj,) = predict([lg], mjcf=path)
    # the yaw's residual is its windows' starting rates, estimated from the angles
    assert twin["window_rms"][0] == 0.0 and twin["free_run_rms"][0] == 0.0 and twin["window_rms"][1] < 1e-4, twin
    assert mj.window_rms[0] < 1e-9 and mj.free_run_rms[0] < 1e-9, (mj.window_rms, mj.free_run_rms)
    assert mj.window_rms[1] == pytest.approx(twin["window_rms"][1], rel=1e-3)
    assert mj.free_run_rms[1] == pytest.approx(twin["free_run_rms"][1], rel=1e-3)
