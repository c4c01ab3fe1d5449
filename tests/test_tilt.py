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
