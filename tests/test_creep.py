"""A friction that creeps (``RigParams.creep_p``, ``creep_y``): MuJoCo's soft friction constraint below its Coulomb
level, read, written, simulated and bounded alike in the MJCF and the twin."""

from __future__ import annotations

import mujoco
import pytest

from heli_mj.apps import validate
from heli_mj.errors import ParameterError
from heli_mj.model.mjcf import load_rig, rig_mjcf
from heli_mj.model.params import IMPEDANCE, apply_params, model_ids, rig_params
from heli_mj.sysid.member import MEMBER_DEFAULT, WHY_FIXED, creep_bounds, freed, with_inertias
from heli_mj.sysid.results import member_xml, not_rigid


def _base():
    return rig_params(load_rig(rig_mjcf("aero")))


def _member(tmp_path, name: str, **changes):
    p = with_inertias(_base(), **changes)
    path = tmp_path / f"{name}.xml"
    path.write_text(member_xml(p, rig_mjcf("aero")))
    return path, p


def test_the_preset_sticks_and_its_member_file_says_nothing_of_creep(tmp_path):
    """aero.xml's friction is MuJoCo's default (d₀ = 0.9, timeconst 0.02 s): a creep damping of some N·m·s, far
    above the joints' viscous damping. A member that keeps it writes no ``solimpfriction``."""
    p = _base()
    assert p.impedance(0) == pytest.approx(0.9, rel=1e-12) and p.impedance(1) == pytest.approx(0.9, rel=1e-12)
    assert p.creep_p == pytest.approx(17.4, rel=1e-2) and p.creep_y == pytest.approx(17.5, rel=1e-2)  # mjcf/README
    assert p.creep_p > 1000 * p.Bp and p.creep_y > 100 * p.By
    path, _ = _member(tmp_path, "m", Mpp=1.1 * p.Mpp, Fp=2e-3)
    assert "solimpfriction" not in path.read_text()
    assert rig_params(load_rig(path)).impedance(0) == pytest.approx(0.9, rel=1e-12)


@pytest.mark.parametrize("creep", [{"creep_p": 0.2}, {"creep_y": 0.05}, {"creep_p": 3e-3, "creep_y": 0.5, "Mpp": 0.02}])
def test_a_creep_written_into_the_mjcf_reads_back(tmp_path, creep):
    path, p = _member(tmp_path, "m", Fp=2e-3, Fy=4e-3, **creep)
    back = rig_params(load_rig(path))
    for n, v in creep.items():
        assert getattr(back, n) == pytest.approx(v, rel=1e-9), n
    for n in ("creep_p", "creep_y"):
        if n not in creep:  # the other joint keeps the preset's impedance
            assert back.impedance(("creep_p", "creep_y").index(n)) == pytest.approx(0.9, rel=1e-12)
    # the same through a compiled model (apply_params) of a member with friction that sticks
    sticking, _ = _member(tmp_path, "sticks", Fp=1e-3, Fy=3e-3)
    model = load_rig(sticking)
    apply_params(model, p)
    again = rig_params(model)
    for n, v in creep.items():
        assert getattr(again, n) == pytest.approx(v, rel=1e-9), n


def test_a_steady_torque_below_the_friction_turns_the_joint_at_its_creep_speed(tmp_path):
    """By hand: below its Coulomb level the friction constraint's force is ``−(a₀ + b·v)/(R + 1/M)``; at rest in
    the turning (``v̇ = 0``) that is ``−(τ − B·v)``, so a steady torque ``τ < F`` turns the joint at
    ``v = τ/(creep + B)`` with ``creep = b/R``. MuJoCo does, from rest, within round-off of that speed; the preset
    (creep of some N·m·s) hardly turns."""
    for creep, F in ((0.05, 2e-3), (0.4, 1e-3)):
        path, p = _member(tmp_path, "m", Fp=F, creep_p=creep)
        model = load_rig(path)
        model.opt.gravity[:] = 0.0
        ids = model_ids(model)
        data = mujoco.MjData(model)
        tau = 0.5 * F
        data.qfrc_applied[ids["pitch_dof"]] = tau
        while data.time < 8.0:
            mujoco.mj_step(model, data)
        v = data.qvel[ids["pitch_dof"]]
        assert v == pytest.approx(tau / (creep + p.Bp), rel=1e-9), creep
        assert abs(data.qvel[ids["yaw_dof"]]) < 1e-12
    assert _base().creep_p > 40 * 0.4  # the preset's: a turning 40 times slower and more under the same torque


def test_a_creeping_member_validates_to_round_off(tmp_path):
    """MuJoCo against the twin on a member whose joints creep (both frictions soft, one much softer), under the
    steps and the random profile: every row holds."""
    path, _ = _member(tmp_path, "m", Fp=2e-3, Fy=4e-3, creep_p=0.2, creep_y=0.03)
    report = validate.run_member(path, duration=4.0, label="creeping")
    assert report.ok, report.table()
    assert any("MuJoCo vs the family's twin" in r.check for r in report.rows)


def test_a_creep_beyond_what_mujoco_can_hold_is_refused_in_one_line(tmp_path):
    """MuJoCo clamps an impedance outside 0.0001..0.9999; a member asking for one would run as another. The
    bounds (``creep_bounds``) are where the impedance meets them."""
    sticking, p = _member(tmp_path, "sticks", Fp=2e-3, Fy=3e-3)
    lo, hi = creep_bounds(p)["creep_p"]
    for creep, d0 in ((lo, IMPEDANCE[0]), (hi, IMPEDANCE[1])):
        q = with_inertias(p, creep_p=creep)
        assert q.impedance(0) == pytest.approx(d0, rel=1e-6)
        assert not_rigid(q, 1e-6) is None
    for creep in (lo / 2, 2 * hi):
        q = with_inertias(p, creep_p=creep)
        why = not_rigid(q, 1e-6)
        assert why is not None and why.startswith("creep_p = ") and "impedance" in why
        with pytest.raises(ParameterError, match="creep"):
            member_xml(q, rig_mjcf("aero"))
        with pytest.raises(ParameterError, match="impedance"):
            apply_params(load_rig(sticking), q)


def test_the_creep_is_held_by_default_with_its_reason_and_freed_by_name():
    assert "creep_p" not in MEMBER_DEFAULT and "creep_y" not in MEMBER_DEFAULT
    assert "creep_study" in WHY_FIXED["creep_p"]
    assert freed("+creep_p") == (*MEMBER_DEFAULT, "creep_p")
    q = with_inertias(_base(), creep_p=0.1, Mpp=0.02)  # the creep given wins over the inertia's rescaling
    assert q.creep_p == pytest.approx(0.1, rel=1e-12)
    assert q.impedance(1) == pytest.approx(0.9, rel=1e-12)  # the yaw keeps the preset's impedance
