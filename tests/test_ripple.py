"""The rotors' torque ripple (``RigParams.ripple_p``, ``ripple_y``): a torque about each rotor's axis of
``r·a·|a|·sin(Ω·t + φ)``, in the MJCF (the passive-force callback, ``gainprm[3:6]``) and the twin alike."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from heli_mj.apps import validate
from heli_mj.errors import InputError, ModelFileError, ParameterError
from heli_mj.model.kernels import RigTwin
from heli_mj.model.mjcf import load_rig, rig_mjcf
from heli_mj.model.params import apply_params, rig_params
from heli_mj.sysid.member import with_inertias
from heli_mj.sysid.results import member_xml

RIPPLE = {"ripple_p": 2e-5, "ripple_w_p": 170.0, "ripple_phase_p": 0.0,
          "ripple_y": 1e-5, "ripple_w_y": 192.0, "ripple_phase_y": 1.0}  # fmt: skip


def _member(tmp_path, name: str, **changes):
    p = with_inertias(rig_params(load_rig(rig_mjcf("aero"))), **changes)
    path = tmp_path / f"{name}.xml"
    path.write_text(member_xml(p, rig_mjcf("aero")))
    return path, p


def _runs(path, p, x0, volts, dt):
    """MuJoCo's and the twin's states under ``volts`` ``(T, 1, 2)`` from ``x0`` ``(1, 6)``, each from t = 0."""
    mj = validate.simulate_member(load_rig(path), x0, volts)
    twin, x = RigTwin(p), x0
    ref = [x0]
    for k in range(volts.shape[0]):
        x = twin.step(x, volts[k], dt, t=k * dt)
        ref.append(x)
    return mj, np.array(ref)


def test_the_ripple_is_written_read_and_applied_alike(tmp_path):
    """A member with a ripple on both rotors and sticking friction on both joints: the file reads back the same
    ripple; MuJoCo and the twin agree to round-off over 2 s at hover; and the ripple moves both (so neither side can
    leave it out and pass)."""
    path, p = _member(tmp_path, "ripple", Fp=1.3e-3, Fy=4e-3, **RIPPLE)
    back = rig_params(load_rig(path))
    for n, v in RIPPLE.items():
        assert getattr(back, n) == pytest.approx(v, rel=1e-12), n
    assert "gainprm=" in path.read_text() and " 170" in path.read_text()
    x0 = np.array([[0.3, 0.0, 0.0, 0.0, 10.0, 12.0]])
    volts = np.tile([[[10.0, 12.0]]], (2000, 1, 1))
    mj, twin = _runs(path, p, x0, volts, 1e-3)
    assert np.abs(mj - twin).max() < 1e-11
    calm, _ = _member(tmp_path, "calm", Fp=1.3e-3, Fy=4e-3, ripple_p=0.0, ripple_y=0.0)  # no ripple at all
    mj0, _ = _runs(calm, dataclasses.replace(p, ripple_p=0.0, ripple_y=0.0), x0, volts, 1e-3)
    moved = np.abs(mj - mj0).max(axis=(0, 1))
    assert moved[0] > 1e-5 and moved[2] > 1e-5  # both joints


def test_validate_passes_on_a_member_with_a_ripple(tmp_path):
    """``heli-mj validate --mjcf``'s member checks (terms at random states and times, trajectories, RK4's order) on
    a rippling member."""
    path, _ = _member(tmp_path, "ripple", Fp=1.3e-3, Fy=4e-3, **RIPPLE)
    report = validate.run_member(path, duration=2.0)
    assert all(r.ok for r in report.rows), [r for r in report.rows if not r.ok]


def test_the_ripple_goes_through_apply_params_too(tmp_path):
    """A compiled model takes a ripple (``apply_params``) and reads it back; a member written without one has none."""
    model = load_rig(rig_mjcf("aero"))
    p = dataclasses.replace(rig_params(model), **RIPPLE)
    apply_params(model, p)
    back = rig_params(model)
    for n, v in RIPPLE.items():
        assert getattr(back, n) == pytest.approx(v, rel=1e-12), n
    path, _ = _member(tmp_path, "plain", Fp=1e-3, ripple_p=0.0, ripple_y=0.0)
    calm = rig_params(load_rig(path))
    assert calm.ripple_p == calm.ripple_y == 0.0


@pytest.mark.parametrize("bad, match", [
    ({"ripple_p": -1e-5, "ripple_w_p": 170.0}, ">= 0"),
    ({"ripple_y": 1e-5, "ripple_w_y": 0.0}, "frequency"),
    ({"ripple_p": 1e-5, "ripple_w_p": float("inf")}, "finite"),
])  # fmt: skip
def test_a_ripple_no_rotor_can_have_is_refused_in_one_line(tmp_path, bad, match):
    p = dataclasses.replace(rig_params(load_rig(rig_mjcf("aero"))), **bad)
    with pytest.raises(ParameterError, match=match):
        member_xml(p, rig_mjcf("aero"))
    with pytest.raises(ParameterError, match=match):
        apply_params(load_rig(rig_mjcf("aero")), p)
    text = rig_mjcf("aero").read_text()
    odd = tmp_path / "odd.xml"
    # the main rotor's gainprm[3] (its ripple) made negative, whatever aero.xml's values are
    head, gain, tail = re.match(r'(.*?name="Vp".*?gainprm=")([^"]*)(".*)', text, re.S).groups()
    values = gain.split()
    values[3] = "-1e-5"
    odd.write_text(head + " ".join(values) + tail)
    with pytest.raises(ModelFileError, match=">= 0"):
        rig_params(load_rig(odd))


def test_a_controllers_own_model_leaves_the_ripple_out():
    """A zero-mean shake is no torque for a model-based law to cancel: a controller given a rippling member's record
    keeps a model without it, which needs no time (a rippling twin refuses a step or derivative without one)."""
    import controllers

    p = dataclasses.replace(rig_params(load_rig(rig_mjcf("aero"))), **RIPPLE)
    with pytest.raises(InputError, match="give t"):
        RigTwin(p).derivative(np.zeros((1, 6)), np.zeros((1, 2)))
    with pytest.raises(InputError, match="give t"):
        RigTwin(p).spin_torques(np.zeros(6), np.zeros(2))
    for name in ("pid", "smc"):
        ctrl = controllers.make_controller(name, nominal=p)
        assert ctrl.model.params.ripple_p == 0.0 and ctrl.model.params.ripple_y == 0.0
        assert np.all(np.isfinite(ctrl.model.derivative(np.zeros((1, 6)), np.full((1, 2), 10.0))))
        assert ctrl.nominal.ripple_p == RIPPLE["ripple_p"]  # the record itself is the member's


def test_the_replays_rates_come_with_the_same_angles_to_the_bit_on_a_rippling_member(tmp_path):
    """The fit's replay a sample at a time (with the rates) takes each sample's time as the whole replay does, for
    any number of physics steps a sample (3 here: times that are no power of two apart)."""
    from heli_mj.sysid._replay import TwinReplay
    from heli_mj.sysid._windows import assemble_windows
    from heli_mj.sysid.logs import RigLog

    p = dataclasses.replace(rig_params(load_rig(rig_mjcf("aero"))), **RIPPLE, Fp=1.3e-3, Fy=4e-3)
    period, n = 0.003, 600
    rng = np.random.default_rng(2)
    volts = np.repeat(rng.uniform(5, 15, (n // 100 + 1, 2)), 100, axis=0)[:n]
    t = np.arange(n) * period
    lg = RigLog("r", "csv", t, volts, np.column_stack([0.1 * np.sin(t), 0.2 * t]),
                rates=np.column_stack([0.1 * np.cos(t), np.full(n, 0.2)]))  # fmt: skip
    starts = np.arange(0, n, 150)
    win = assemble_windows([lg], np.zeros(starts.size, dtype=int), starts, np.full(starts.size, 150), period,
                           smooth_angles=False, rest=(0.0, 0.0))  # fmt: skip
    replay = TwinReplay([lg], win, 1, period / 3, 3)
    ang, ok = replay.run([p], win.x0[None])
    ang2, _, ok2 = replay.run_states([p], win.x0[None])
    assert ok and ok2 and np.array_equal(ang, ang2)


def test_a_ripple_on_a_rotor_that_cannot_have_one_is_refused_in_the_mjcf(tmp_path):
    """A linear rotor's gainprm[3:6] must be 0 (MuJoCo would apply nothing, the twin nothing: a file saying
    otherwise is refused), and a signed-square rotor needs its lag (dynprm > 0)."""
    aero = rig_mjcf("aero").read_text()
    odd = tmp_path / "linear.xml"
    odd.write_text(aero.replace('name="Vp" site="pitch_rotor" dyntype="filter" dynprm="0.15" gaintype="user"',
                                'name="Vp" site="pitch_rotor" dyntype="filter" dynprm="0.15" gaintype="fixed"'))
    assert odd.read_text() != aero
    with pytest.raises(ModelFileError, match="signed-square"):
        rig_params(load_rig(odd))
    lagless = tmp_path / "lagless.xml"
    lagless.write_text(aero.replace('name="Vp" site="pitch_rotor" dyntype="filter" dynprm="0.15"',
                                    'name="Vp" site="pitch_rotor" dyntype="filter" dynprm="0"'))  # fmt: skip
    assert lagless.read_text() != aero
    with pytest.raises(ModelFileError, match="dynprm > 0"):
        rig_params(load_rig(lagless))


def test_the_presets_ripple_is_the_one_the_shared_closed_loops_choose():
    """aero.xml's ripple is the ripple study's choice on every shared closed loop (benchmarks/ripple_study.json),
    at the study's frequencies and phases; the windows do not see it, and a fit holds it, saying why."""
    import json
    import sys
    from pathlib import Path

    from heli_mj.sysid.member import MEMBER_DEFAULT, MEMBER_FREE, WHY_FIXED

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "benchmarks"))
    import ripple_study

    study = json.loads((root / "benchmarks" / "ripple_study.json").read_text(encoding="utf-8"))
    p = rig_params(load_rig(rig_mjcf("aero")))
    chosen = study["every_log"]["chosen"]
    assert [p.ripple_p, p.ripple_y] == pytest.approx([ripple_study.SCALE * v for v in chosen], rel=1e-12)
    assert [p.ripple_w_p, p.ripple_w_y] == pytest.approx(study["settings"]["omega_rad_s"], rel=1e-12)
    assert [p.ripple_phase_p, p.ripple_phase_y] == pytest.approx(study["settings"]["phase_rad"], abs=0)
    w = study["windows"]
    assert all(abs(a - b) < 0.05 * b for a, b in zip(w["chosen"], w["none"]))  # the windows do not see it
    for f in study["folds"]:  # judged left out, the choice scores better in both folds (the study's geometric mean)
        lo = f["left_out"]
        assert math.prod(lo["chosen"]["pooled_rms"]) < math.prod(lo["fit"]["pooled_rms"]), f["held_out"]
    for n in ("ripple_p", "ripple_y"):
        assert n in MEMBER_FREE and n not in MEMBER_DEFAULT and "ripple_study" in WHY_FIXED[n]


def test_a_logs_windows_run_on_its_clock_so_a_log_of_the_rippling_model_is_its_own_prediction(tmp_path):
    """The ripple follows the time, so every simulation of a log runs on the log's clock (0 at its first sample):
    each window from its start's time, in the fit's twin and in ``predict`` on the member's MJCF alike. On a log of
    the rippling member itself (its exact states and rates, the rotors held at hover volts so the ripple is large)
    both predictions are the log to the integrator's round-off, windows and free run; with the windows' clocks
    from 0 instead, the twin's windows would be off."""
    from heli_mj.sysid.logs import RigLog
    from heli_mj.sysid.member import predict_twin
    from heli_mj.sysid.predict import predict

    path, p = _member(tmp_path, "ripple", Fp=1.3e-3, Fy=4e-3, ripple_p=3e-4, ripple_y=2e-4, ripple_w_p=170.0,
                      ripple_w_y=190.0, ripple_phase_p=0.0, ripple_phase_y=1.0)  # fmt: skip
    period, n = 0.002, 1500
    rng = np.random.default_rng(4)
    volts = np.repeat(rng.uniform(6, 14, (n // 250 + 1, 2)), 250, axis=0)[:n]
    twin, x = RigTwin(p), np.zeros((1, 6))
    x[0, 4:] = volts[0]  # the rotors already at the first volts, as the replays start them from rest at those
    angles, rates = np.empty((n, 2)), np.empty((n, 2))
    for k in range(n):
        angles[k], rates[k] = x[0, [0, 2]], x[0, [1, 3]]
        x = twin.step(x, volts[k : k + 1], period / 2, 2, t=k * period)
    lg = RigLog("rippling", "csv", np.arange(n) * period + 7.0, volts, angles, rates=rates)
    (mj,) = predict([lg], mjcf=path, window=0.5)
    ours = predict_twin(lg, p, 0.5, mjcf=path)
    for window, free in ((mj.window_rms, mj.free_run_rms), (ours["window_rms"], ours["free_run_rms"])):
        assert max(window) < 1e-10 and max(free) < 1e-10, (window, free)
    # the same log with the ripple off in the prediction: the ripple moves it well above that
    calm = predict_twin(lg, dataclasses.replace(p, ripple_p=0.0, ripple_y=0.0), 0.5, mjcf=path)
    assert max(calm["free_run_rms"]) > 1e-6
