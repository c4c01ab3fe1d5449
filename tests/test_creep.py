"""A friction that creeps (``RigParams.creep_p``, ``creep_y``): MuJoCo's soft friction constraint below its Coulomb
level, read, written, simulated and bounded alike in the MJCF and the twin."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from helpers import benchmark_module, one_line_exit_2

from heli_mj.apps import validate
from heli_mj.errors import ModelFileError, ParameterError
from heli_mj.model.mjcf import load_rig, rig_mjcf
from heli_mj.model.params import apply_params, model_ids, param_writes, rig_params
from heli_mj.model.terms import IMPEDANCE
from heli_mj.sysid.member import MEMBER_DEFAULT, WHY_FIXED, MemberRig, freed, with_inertias
from heli_mj.sysid.results import member_xml, not_rigid


def _base():
    return rig_params(load_rig(rig_mjcf("aero")))


def _member(tmp_path, name: str, **changes):
    p = with_inertias(_base(), **changes)
    path = tmp_path / f"{name}.xml"
    path.write_text(member_xml(p, rig_mjcf("aero")))
    return path, p


def test_the_preset_sticks_and_its_member_file_says_nothing_of_creep(tmp_path):
    """aero.xml's friction is MuJoCo's default (d₀ = 0.9, timeconst 0.02 s): a creep damping of some 17 N·m·s,
    thousands of times the joints' viscous damping (mjcf/README.md says both). A member that keeps it writes no
    ``solimpfriction``."""
    p = _base()
    assert p.impedance(0) == pytest.approx(0.9, rel=1e-12) and p.impedance(1) == pytest.approx(0.9, rel=1e-12)
    assert p.creep_p == pytest.approx(17.4, rel=1e-2) and p.creep_y == pytest.approx(17.5, rel=1e-2)  # mjcf/README
    assert p.creep_p > 1000 * p.Bp and p.creep_y > 1000 * p.By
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
    (creep of some 17 N·m·s) turns as slowly as that makes it."""
    for creep, F in ((0.05, 2e-3), (0.4, 1e-3), (None, 2e-3)):
        path, p = _member(tmp_path, "m", Fp=F, **({} if creep is None else {"creep_p": creep}))
        creep = p.creep_p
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
    assert tau / (creep + p.Bp) < 1e-4  # the preset's: under 0.1 mrad/s


def test_a_creeping_member_validates_to_round_off(tmp_path):
    """MuJoCo against the twin on a member whose joints creep (both frictions soft, one much softer), under the
    steps and the random profile: every row holds."""
    path, _ = _member(tmp_path, "m", Fp=2e-3, Fy=4e-3, creep_p=0.2, creep_y=0.03)
    report = validate.run_member(path, duration=4.0, label="creeping")
    assert report.ok, report.table()
    assert any("MuJoCo vs the family's twin" in r.check for r in report.rows)


def test_a_creep_beyond_what_mujoco_can_hold_is_refused_in_one_line(tmp_path):
    """MuJoCo clamps an impedance outside 0.0001..0.9999; a member asking for one would run as another. The
    bounds (``RigParams.creep_range``) are where the impedance meets them."""
    sticking, p = _member(tmp_path, "sticks", Fp=2e-3, Fy=3e-3)
    lo, hi = p.creep_range(0)
    for creep, d0 in ((lo, IMPEDANCE[0]), (hi, IMPEDANCE[1])):
        q = with_inertias(p, creep_p=creep)
        assert q.impedance(0) == pytest.approx(d0, rel=1e-6)
        assert not_rigid(q, 1e-6) is None
    for creep in (lo / 2, 2 * hi):
        q = with_inertias(p, creep_p=creep)
        why = not_rigid(q, 1e-6)
        assert why is not None and why.startswith("creep_p = ") and "impedance" in why and "\n" not in why
        with pytest.raises(ParameterError, match="creep"):
            member_xml(q, rig_mjcf("aero"))
        with pytest.raises(ParameterError, match="impedance"):
            apply_params(load_rig(sticking), q)


def test_a_creep_of_zero_or_below_is_refused():
    for creep in (0.0, -1.0):
        with pytest.raises(ParameterError, match="creep dampings must be > 0"):
            with_inertias(_base(), creep_p=creep)
    why = not_rigid(dataclasses.replace(_base(), Ry=-1.0), 1e-6)
    assert why is not None and why.startswith("creep_y must be > 0")


def test_the_creep_is_held_by_default_with_its_reason_and_freed_by_name():
    assert "creep_p" not in MEMBER_DEFAULT and "creep_y" not in MEMBER_DEFAULT
    assert "creep_study" in WHY_FIXED["creep_p"]
    assert freed("+creep_p") == (*MEMBER_DEFAULT, "creep_p")
    q = with_inertias(_base(), creep_p=0.1, Mpp=0.02)  # the creep given wins over the inertia's rescaling
    assert q.creep_p == pytest.approx(0.1, rel=1e-12)
    assert q.impedance(1) == pytest.approx(0.9, rel=1e-12)  # the yaw keeps the preset's impedance


def test_mujoco_applies_the_records_friction_however_its_inertias_moved(tmp_path):
    """Written into a model, a record's friction is its own ``R``: ``with_inertias`` keeps the impedance as the
    inertias move (nothing to write, as a Monte-Carlo campaign perturbs its plants), a record whose inertias moved by
    ``dataclasses.replace`` keeps its ``R`` and creep (its impedance written), and a creep damping given is the one
    MuJoCo applies, also where it equals the model's own at other inertias."""
    from heli_mj.apps.montecarlo import perturb

    model = load_rig(rig_mjcf("aero"))
    base = rig_params(model)
    for p in (with_inertias(base, Mpp=0.8 * base.Mpp), *perturb(base, 0.2, 3, 0, 6)[1]):
        assert not any(field == "dof_solimp" for field, _, _ in param_writes(model, p))
    sticking, _ = _member(tmp_path, "sticks", Fp=2e-3, Fy=3e-3)
    for p in (dataclasses.replace(base, Mpp=1.2 * base.Mpp, Jc=base.Jc + 0.2 * base.Mpp, Jy=1.1 * base.Jy, tilt=0.2,
                                  Fp=2e-3, Fy=3e-3),
              with_inertias(base, Mpp=1.2 * base.Mpp, creep_p=base.creep_p, Fp=2e-3, Fy=3e-3),
              with_inertias(base, creep_y=0.3, Fp=2e-3, Fy=3e-3)):  # fmt: skip
        m = load_rig(sticking)
        apply_params(m, p)
        back = rig_params(m)
        for n in ("creep_p", "creep_y"):
            assert getattr(back, n) == pytest.approx(getattr(p, n), rel=1e-12), n
        path = tmp_path / "written.xml"
        path.write_text(member_xml(p, rig_mjcf("aero")))
        assert rig_params(load_rig(path)).creep_p == pytest.approx(p.creep_p, rel=1e-12)


def test_a_step_past_what_mujocos_friction_can_be_is_held_just_inside_it():
    """``MemberRig.project`` puts a creep damping beyond MuJoCo's impedance bounds just inside them, at the
    inertias of the same step (the pitch inertia moves with it), where the member is physical."""
    rig = MemberRig(rig_mjcf("aero"), ["Mpp", "Fp", "creep_p", "creep_y"])
    prob = SimpleNamespace(names=rig.names, b0=rig.start(), sim_base=rig.base)
    for z in ([0.3, 0.0, 25.0, -25.0], [-0.4, 0.0, -25.0, 25.0], [0.0, 0.0, 0.5, -0.5]):
        y = rig.project(prob, np.array(z))
        p = rig.at(prob, y)  # raises where it is not physical
        for axis, far in enumerate(z[2:]):
            d0 = p.impedance(axis)
            if abs(far) > 10:  # a creep far up or down: d₀ at its top or bottom
                assert d0 == pytest.approx(IMPEDANCE[1] if far > 0 else IMPEDANCE[0], rel=1e-6), (z, axis)
            else:
                assert y[2 + axis] == z[2 + axis]
        assert y[0] == z[0]
    # the yaw's bounds at the tilt the same projection clamps (the yaw inertia at level turns with it)
    rig = MemberRig(rig_mjcf("aero"), ["Mpp", "creep_p", "creep_y", "tilt"])
    prob = SimpleNamespace(names=rig.names, b0=rig.start(), sim_base=rig.base)
    p = rig.at(prob, rig.project(prob, np.array([0.0, 0.0, 20.0, 5.0])))
    assert p.impedance(1) == pytest.approx(IMPEDANCE[1], rel=1e-6) and abs(p.tilt) < math.pi / 4


def test_the_friction_is_read_as_mujoco_applies_it_where_it_clamps_the_time_constant(tmp_path):
    """MuJoCo's refsafe holds a friction's ``timeconst`` to two steps at least, so ``b`` is read from that: a steady
    torque then turns the joint at ``τ/(creep + B)`` with that ``b``. A ``solimpfriction`` width of 0 (MuJoCo then
    weighs the friction by the mean of ``dmin`` and ``dmax``) is refused in one line."""
    text = (rig_mjcf("aero")).read_text(encoding="utf-8")
    pitch = '<joint name="pitch" type="hinge" axis="0 -1 0" damping="0.0031"'
    assert pitch in text
    fast = tmp_path / "fast.xml"
    fast.write_text(text.replace(pitch, pitch + ' frictionloss="0.002" solreffriction="0.0005 1" '
                                 'solimpfriction="0.05 0.95 0.001"'))  # fmt: skip
    model = load_rig(fast)
    p = rig_params(model)
    assert p.bp == pytest.approx(2.0 / (0.95 * 2 * model.opt.timestep), rel=1e-12)
    model.opt.gravity[:] = 0.0
    ids = model_ids(model)
    data = mujoco.MjData(model)
    data.qfrc_applied[ids["pitch_dof"]] = 1e-3
    while data.time < 3.0:
        mujoco.mj_step(model, data)
    assert data.qvel[ids["pitch_dof"]] == pytest.approx(1e-3 / (p.creep_p + p.Bp), rel=1e-9)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_REFSAFE  # then the time constant is the file's
    assert rig_params(model).bp == pytest.approx(2.0 / (0.95 * 0.0005), rel=1e-12)
    for bad in ('solimpfriction="1.2 0.95 0.001"', 'solimpfriction="0.9 1e-5 0.001"'):
        odd = tmp_path / "odd.xml"
        odd.write_text(text.replace(pitch, pitch + f' frictionloss="0.002" {bad}'))
        with pytest.raises(ModelFileError, match="dmin and dmax"):
            rig_params(load_rig(odd))
    flat = tmp_path / "flat.xml"
    flat.write_text(text.replace(pitch, pitch + ' frictionloss="0.002" solimpfriction="0.9 0.95 0"'))
    with pytest.raises(ModelFileError, match="width"):
        rig_params(load_rig(flat))


@pytest.mark.parametrize("bad", ["--pitch=abc", "--pitch=", "--yaw=0", "--pitch=1,1", "--pitch=1e-5"])
def test_the_creep_studys_bad_input_is_one_line_and_exit_2(tmp_path, bad):
    """Every creep the study would try is checked before it fits anything: one or more, each once, each one
    MuJoCo's friction can be on the preset."""
    line = one_line_exit_2("creep_study.py", "--data", str(tmp_path), bad)
    assert "creep dampings" in line
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("bad", ["--choose-pitch=abc", "--choose-pitch=", "--choose-yaw=0", "--choose-yaw=1,1",
                                 "--choose-pitch=inf", "--amplitudes=1"])  # fmt: skip
def test_the_shake_studys_bad_input_is_one_line_and_exit_2(tmp_path, bad):
    """The shake study (benchmarks/dither_study.py) checks every amplitude it would try before it fits anything."""
    assert "mN·m" in one_line_exit_2("dither_study.py", "--data", str(tmp_path), bad)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("script", ["creep_study.py", "dither_study.py", "ripple_study.py", "stiction_study.py",
                                    "friction_pull.py", "bench_real_rig.py"])  # fmt: skip
def test_a_malformed_manifest_in_the_data_folder_is_one_line_and_exit_2(tmp_path, script):
    """A log.toml the package refuses stops a real-rig study with the package's one line, not a traceback."""
    (tmp_path / "log.toml").write_text('[signals]\nt = { file = "x.csv", column = 0 }\n', encoding="utf-8")
    assert "log.toml" in one_line_exit_2(script, "--data", str(tmp_path))


@pytest.mark.parametrize("bad", ["--pitch-rotor=abc", "--yaw-rotor=", "--yaw-rotor=0", "--pitch-rotor=1,1",
                                 "--pitch-rotor=-1"])  # fmt: skip
def test_the_ripple_studys_bad_input_is_one_line_and_exit_2(tmp_path, bad):
    """The ripple study checks every ripple it would try before it fits anything."""
    assert "1e-5 N·m/V²" in one_line_exit_2("ripple_study.py", "--data", str(tmp_path), bad)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("bad, says", [("--pitch=1.5", "shares"), ("--yaw=0", "shares"), ("--pitch=abc", "shares"),
                                       ("--yaw=0.5,0.5", "shares"), ("--speed=0", "Stribeck"),
                                       ("--speed=nan", "Stribeck"), ("--speed=abc", "Stribeck")])  # fmt: skip
def test_the_stiction_studys_bad_input_is_one_line_and_exit_2(tmp_path, bad, says):
    """The stiction study checks every share it would try, and its Stribeck speed, before it fits anything."""
    assert says in one_line_exit_2("stiction_study.py", "--data", str(tmp_path), bad)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("script, bad, says", [("bench_real_rig.py", "--window=abc", "--window"),
                                               ("bench_real_rig.py", "--fit-window=nan", "--fit-window"),
                                               ("bench_real_rig.py", "--max-iter=1.5", "whole number"),
                                               ("closed_loop_fit.py", "--max-nfev=0", "whole number")])  # fmt: skip
def test_a_benchmarks_number_given_a_word_is_one_line_and_exit_2(tmp_path, script, bad, says):
    """Every benchmark's parser (``heli_mj.cli.parser.Parser``, named by the script) gives argparse's errors in one
    line, and its numbers are the package's kinds (``heli_mj.argtypes``): a word, NaN or a fraction where a count
    belongs is refused by name."""
    assert says in one_line_exit_2(script, "--data", str(tmp_path), bad)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("bad", ["--split=0", "--split=nan", "--split=-3", "--split=inf", "--split=abc"])
def test_the_friction_pull_studys_bad_split_is_one_line_and_exit_2(tmp_path, bad):
    """benchmarks/friction_pull.py checks where it would cut the closed loops before it reads or fits anything."""
    assert "--split" in one_line_exit_2("friction_pull.py", "--data", str(tmp_path), bad)
    assert not list(tmp_path.iterdir())


def test_the_friction_pull_study_cuts_a_log_keeping_its_clock_and_reference():
    """The study's cut: the samples in [start, end) s, each signal alike, the log's own clock, named by the cut."""
    from heli_mj.sysid.riglog import RigLog

    study = benchmark_module("friction_pull")
    t = np.arange(100) * 0.01
    ramp = np.stack([t, -t], axis=1)
    lg = RigLog("s.csv", "csv", t, 2 * ramp, ramp, rates=ramp + 1, reference=ramp + 2)
    part = study.cut(lg, 0.25, 0.5)
    assert np.array_equal(part.t, t[25:50]) and part.source == "s.csv [0.25, 0.5) s"
    for got, whole in ((part.volts, lg.volts), (part.angles, lg.angles), (part.rates, lg.rates),
                       (part.reference, lg.reference)):  # fmt: skip
        assert np.array_equal(got, whole[25:50])
    assert part.disturbance is None and study.cut(lg, -np.inf, 0.25).t[-1] == t[24]
    # when the references step: the first sample off the first value, the earliest and latest over the loops
    step = np.where(t[:, None] >= t[30], [0.5, 0.8], 0.0)
    late = np.where(t[:, None] >= t[42], [1.0, 0.0], 0.0)
    later = RigLog("s2.csv", "csv", t, 2 * ramp, ramp, rates=ramp, reference=late)
    stepped = RigLog("s1.csv", "csv", t, 2 * ramp, ramp, rates=ramp, reference=step)
    assert study.step_times([stepped, later]) == [t[30], t[42]]
    assert study.step_times([stepped]) == [t[30], t[30]] and study.steps_text([5.0, 5.0]) == "5 s"
    with pytest.raises(SystemExit, match="never step"):
        study.step_times([RigLog("s3.csv", "csv", t, 2 * ramp, ramp, rates=ramp, reference=np.zeros((100, 2)))])


def test_the_real_rig_benchmark_measures_a_loop_at_rest_from_its_references_last_step():
    """``bench_real_rig``'s "At rest" table: the samples from ``SETTLE_S`` after the reference last changed, and
    over them each axis' volts' standard deviation and mean, against a hand computation; a diverged run is None."""
    import types

    bench = benchmark_module("bench_real_rig")
    t = np.arange(3000) * 0.01  # 30 s; the yaw reference steps at 3 s, the pitch's at 5 s
    reference = np.stack([np.where(t >= 5.0, 0.5, 0.0), np.where(t >= 3.0, 0.8, 0.0)], axis=1)
    loop = types.SimpleNamespace(t=t, reference=reference)
    k = bench.settled(loop)
    assert np.array_equal(k, t >= 5.0 + bench.SETTLE_S) and k.sum() == 3000 - 1500
    volts = np.stack([10.0 + np.sin(t), np.where(np.arange(3000) % 2 == 0, 7.0, 9.0)], axis=1)
    mean, sd = bench.volts_mean(volts, k), bench.volts_sd(volts, k)
    assert mean[0] == np.mean(10.0 + np.sin(t[1500:])) and mean[1] == 8.0
    assert abs(sd[0] - np.std(np.sin(t[1500:]))) < 1e-12  # the mean's 10 V taken off
    assert sd[1] == 1.0
    volts[-1, 1] = np.nan  # a run that diverged
    assert bench.volts_mean(volts, k)[1] is None and bench.volts_sd(volts, k)[1] is None
    assert bench.volts_mean(volts, np.zeros(3000, bool)) == [None, None]
    # an ensemble's volts (n, M, 2): each member's figure, then the members' mean
    members = np.stack([volts, volts + 1.0, 2.0 * volts], axis=1)
    members[-1, :, 1] = 1.0
    sd = bench.volts_sd(members, k)
    hand = [np.mean([np.std(members[k, m, a]) for m in range(3)]) for a in range(2)]
    assert sd == pytest.approx(hand, rel=1e-12) and sd[0] == pytest.approx(np.std(np.sin(t[1500:])) * 4 / 3)
    assert bench.volts_mean(members, k)[0] == pytest.approx(np.mean(10.0 + np.sin(t[1500:])) * 4 / 3 + 1 / 3)
    members[-1, 2, 0] = np.inf  # one member that diverged
    assert bench.volts_sd(members, k)[0] is None


def test_the_real_rig_benchmarks_author_plant_runs_the_ensemble_of_the_closed_loop_prediction(tmp_path):
    """``bench_real_rig.author_closed_loop(ensemble=M)``: the author's model from the same starts as
    ``predict_closed_loop``'s ensemble (member 0 the run of one member, to the bit; member k the same whatever M)."""
    from helpers import aero_closed_loop_log

    from heli_mj.sysid.manifest import read_manifest

    bench = benchmark_module("bench_real_rig")
    pd = f"{bench.EXAMPLE}:PD"
    lg = read_manifest(aero_closed_loop_log(tmp_path, controller=pd, duration=2.0))
    one, three, five = (bench.author_closed_loop(lg, pd, m) for m in (1, 3, 5))
    assert one.size == 1 and three.members.shape == (lg.n, 3, 2)
    assert np.array_equal(three.predicted, one.predicted) and np.array_equal(three.volts_model, one.volts_model)
    assert np.array_equal(five.members[:, :3], three.members) and np.array_equal(five.members_volts[:, :3],
                                                                                 three.members_volts)  # fmt: skip
    d = three.as_dict()
    assert d["status"] == "ok" and d["ensemble"]["members"] == 3
    assert d["ensemble"]["rms"]["min"][0] < d["ensemble"]["rms"]["max"][0]  # the starts part the runs


def test_the_real_rig_reports_command_runs_its_settings_again():
    """``bench_real_rig.command``: the options a result's settings took besides the defaults, in the forms the
    script's own parser reads back to the same settings; the committed results' reports begin with it."""
    import json
    from pathlib import Path

    from heli_mj.sysid.member import MEMBER_DEFAULT, freed

    bench = benchmark_module("bench_real_rig")
    assert bench.command({"params": list(MEMBER_DEFAULT), "mjcf": "aero.xml", "ensemble": bench.ENSEMBLE}) == (
        "python benchmarks/bench_real_rig.py --data DIR")
    # a result from before the ensembles ran each closed loop from its first state alone: one member
    assert bench.command({"params": list(MEMBER_DEFAULT)}).endswith("--data DIR --ensemble 1")
    assert bench.command({"ensemble": 4}).endswith("--data DIR --ensemble 4")
    cases = {"--params +lin_p,lin_y": (*MEMBER_DEFAULT, "lin_p", "lin_y"),
             "--params=-Kyp": tuple(n for n in MEMBER_DEFAULT if n != "Kyp"),
             "--params Kyp,Mpp": ("Kyp", "Mpp")}  # fmt: skip
    for words, params in cases.items():
        line = bench.command({"params": list(params), "ensemble": bench.ENSEMBLE})
        assert line.endswith(words), line
        assert freed(words.split("params", 1)[1].lstrip("= ")) == params  # the script's own reading of it
    line = bench.command({"fit_window_s": 1.0, "max_iter": 25, "window_states": "free", "ripple": False,
                          "mjcf": "other.xml", "window_s": 2.0, "ensemble": 16})  # fmt: skip
    assert line.endswith("--mjcf other.xml --window 2 --fit-window 1 --max-iter 25 --window-states free --no-ripple")
    root = Path(__file__).resolve().parents[1] / "benchmarks"
    for name in ("real_rig", "real_rig_thrust"):
        result = json.loads((root / f"{name}.json").read_text(encoding="utf-8"))
        assert f"`{bench.command(result['settings'])}` (" in (root / f"{name}.md").read_text(encoding="utf-8")
