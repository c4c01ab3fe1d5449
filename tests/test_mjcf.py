import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from heli_mj import ModelFileError, ParameterError, default_mjcf, load_model, scene_mjcf
from heli_mj.mjcf import mjcf_dir

NAMED = ("body", "joint", "geom", "site", "motor", "general", "jointpos", "jointvel", "key", "tendon")


@pytest.mark.parametrize("path", [default_mjcf, scene_mjcf])
def test_every_element_is_named(path):
    root = ET.parse(path()).getroot()
    sections = [el for el in root if el.tag != "default"]  # <default> children are templates
    unnamed = [el.tag for sec in sections for el in sec.iter() if el.tag in NAMED and not el.get("name")]
    assert unnamed == []


@pytest.mark.parametrize(
    "make",
    [
        lambda: mujoco.MjModel.from_xml_path(str(scene_mjcf())),
        lambda: load_model("thrust"),
        lambda: load_model("ideal"),
        lambda: load_model("ideal", motor_tau=0.05),
    ],
    ids=["scene", "thrust", "ideal", "ideal+lag"],
)
def test_steps_under_random_controls_without_warning(make):
    model = make()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange.T
    for _ in range(2000):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    assert data.warning.number.sum() == 0


def test_mjcf_files_are_found_as_package_data():
    names = {p.name for p in mjcf_dir().iterdir()}
    assert {"heli2dof.xml", "scene.xml", "README.md"} <= names


def test_missing_and_malformed_files_raise_one_line(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        load_model(path=tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody>")
    with pytest.raises(ModelFileError, match="cannot parse") as info:
        load_model(path=bad)
    assert "\n" not in str(info.value)
    other = tmp_path / "other.xml"
    other.write_text('<mujoco><worldbody><body><joint name="pitch"/><geom size="0.1"/></body></worldbody></mujoco>')
    with pytest.raises(ModelFileError, match="no joint named 'yaw'"):
        load_model(path=other)


def test_bad_options_raise():
    with pytest.raises(ParameterError, match="allowed: thrust, ideal"):
        load_model("magic")
    with pytest.raises(ParameterError, match="motor_tau"):
        load_model(motor_tau=-1.0)


@pytest.mark.parametrize("mode", ["thrust", "ideal"])
def test_motor_lag_is_first_order(mode):
    tau = 0.05
    model = load_model(mode, motor_tau=tau)
    data = mujoco.MjData(model)
    data.ctrl[:] = [10.0, 0.0]
    n = int(round(3 * tau / model.opt.timestep))
    for _ in range(n):
        mujoco.mj_step(model, data)
    # forward-Euler filter recursion under MuJoCo's RK4 matches exp(-t/tau) to O(dt)
    np.testing.assert_allclose(data.act[0], 10.0 * (1 - np.exp(-3)), rtol=2e-2)
    assert data.act[1] == 0.0
