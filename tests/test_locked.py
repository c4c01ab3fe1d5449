"""A single-axis log whose other axis was locked while it ran (``RigLog.locked``, a manifest's constant angle), and
one whose other axis is not logged at all: replayed held, or free from rest, and what the fit and ``predict`` say."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import benchmark_module, one_line_exit_2, twin_session

from heli_mj.errors import InputError
from heli_mj.model.mjcf import load_rig, rig_mjcf
from heli_mj.model.params import rig_params

ROOT = Path(__file__).resolve().parents[1]
N, PERIOD = 3000, 0.002  # 6 s at 500 Hz


def _truth():
    base = rig_params(load_rig(rig_mjcf("aero")))
    return dataclasses.replace(base, Fy=4e-3, tau_p=0.15)


def _impulse(truth, yaw_locked: bool = True):
    """The Aero's main rotor at −20 V for 0.75 s from 0.5 s, then 0, with the yaw locked (``yaw_locked``) or free:
    the twin at 500 Hz, the pitch angle exact, the yaw not logged (a single-axis experiment's log)."""
    from heli_mj.sysid.riglog import RigLog

    t = np.arange(N) * PERIOD
    volts = np.zeros((N, 2))
    volts[(t >= 0.5) & (t < 1.25), 0] = -20.0
    states = twin_session(truth, volts, np.zeros(6), held=(False, yaw_locked), period=PERIOD)
    angles = np.column_stack([states[:, 0], np.full(N, np.nan)])
    return RigLog("impulse", "csv", t, volts, angles, axes=(True, False)), states[:, 3]


def test_a_log_without_its_yaw_replays_it_free_and_a_locked_one_holds_it():
    """The main rotor's reaction torque turns a free yaw (its centrifugal torque then stiffens the swing); a log
    that leaves the yaw out is replayed so, free from rest, and a locked one with the yaw held: each predicts the
    rig it came from exactly and the other one's log not."""
    from heli_mj.sysid.member import predict_twin

    truth = _truth()
    lg_locked, still = _impulse(truth, yaw_locked=True)
    lg_free, turning = _impulse(truth, yaw_locked=False)
    assert np.all(still == 0.0) and np.abs(turning).max() > 0.2  # the reaction torque beats the yaw's friction
    assert lg_locked.unlogged == (False, True) and lg_locked.held == (False, False)
    held = lg_locked.locked("yaw")
    assert held.held == (False, True) and held.unlogged == (False, False) and np.all(held.angles[:, 1] == 0.0)
    assert np.array_equal(held.angles[:, 0], lg_locked.angles[:, 0], equal_nan=True)
    own = predict_twin(held, truth)["free_run_rms"][0]
    assert own < 1e-12, own  # the log's own rig: held, the replay is the run
    assert predict_twin(lg_free, truth)["free_run_rms"][0] < 1e-12  # a free yaw, replayed free: its own too
    wrong = predict_twin(lg_locked, truth)["free_run_rms"][0]  # locked, replayed free
    assert wrong > 5e-3, wrong  # some 10 mrad over 6 s


def test_a_locked_axis_is_what_a_manifest_says_with_a_constant_angle(tmp_path):
    """``RigLog.locked`` and a manifest's ``phi = { value = 0.0 }`` give the same log (angles, rates, axes, what is
    held), with a logged pitch rate too: the same replays and the same fit, its window states chosen alike."""
    from heli_mj.sysid.manifest import read_manifest
    from heli_mj.sysid.member import identify_member, predict_twin
    from heli_mj.sysid.riglog import RigLog

    truth = _truth()
    lg, _ = _impulse(truth)
    rate = np.gradient(lg.angles[:, 0], PERIOD)
    lg = RigLog(lg.source, "csv", lg.t, lg.volts, lg.angles, rates=np.column_stack([rate, np.full(lg.n, np.nan)]),
                axes=(True, False))  # fmt: skip
    rows = np.column_stack([lg.t, lg.volts[:, 0], lg.angles[:, 0], rate])
    np.savetxt(tmp_path / "run.csv", rows, delimiter=",", header="t,Vp,theta,theta_dot", comments="", fmt="%.17g")
    (tmp_path / "log.toml").write_text(
        '[signals]\nt = { file = "run.csv", column = "t" }\nVp = { file = "run.csv", column = "Vp" }\n'
        'Vy = { value = 0.0 }\ntheta = { file = "run.csv", column = "theta" }\nphi = { value = 0.0 }\n'
        'theta_dot = { file = "run.csv", column = "theta_dot" }\n'
    )
    from_file = read_manifest(tmp_path / "log.toml")
    held = lg.locked("yaw")
    assert from_file.held == held.held == (False, True) and from_file.axes == held.axes == (True, True)
    assert np.array_equal(from_file.angles, held.angles) and from_file.unlogged == held.unlogged == (False, False)
    assert np.array_equal(from_file.rates, held.rates, equal_nan=True)
    a, b = predict_twin(from_file, truth), predict_twin(held, truth)
    assert a["window_rms"] == b["window_rms"] and a["free_run_rms"] == b["free_run_rms"]
    fits = [identify_member([x], rig_mjcf("aero"), params=("gain_p",), states="auto") for x in (from_file, held)]
    assert fits[0].params.gain_p == fits[1].params.gain_p
    assert fits[0].fit["window_states"] == fits[1].fit["window_states"]


def test_the_fit_replays_a_locked_axis_held_and_says_what_it_did_with_one_not_logged():
    """Fitted on the locked impulse, the motor lag and the thrust come back; replayed with the yaw free, the same
    log gives neither (the fit takes the free yaw's centrifugal stiffening up in them). The report says which
    axis was held and which, not logged, ran free, and how a manifest says it was locked."""
    from heli_mj.sysid.member import identify_member

    truth = _truth()
    lg, _ = _impulse(truth)
    names = ("gain_p", "tau_p")
    held = identify_member([lg.locked("yaw")], rig_mjcf("aero"), params=names)
    for n in names:
        assert getattr(held.params, n) == pytest.approx(getattr(truth, n), rel=1e-6), n
    assert held.fit["held_axes"] == {"impulse": ["yaw"]} and held.fit["unlogged_axes"] == {}
    assert "held still, as the log holds it: yaw of impulse" in held.table()
    free = identify_member([lg], rig_mjcf("aero"), params=names)
    off = max(abs(getattr(free.params, n) / getattr(truth, n) - 1) for n in names)
    assert off > 0.02, off
    assert free.fit["unlogged_axes"] == {"impulse": ["yaw"]}
    line = next(s for s in free.table().splitlines() if s.startswith("not logged"))
    assert line == ("not logged, replayed free from rest: yaw of impulse (if it was locked, give it as a constant "
                    "angle in the manifest: phi = { value = 0.0 })")  # fmt: skip


def test_predict_says_an_axis_not_logged_ran_free():
    from heli_mj.sysid.predict import Prediction, predictions_table

    lg, _ = _impulse(_truth())
    blank = np.zeros((lg.n, 2))
    p = Prediction("impulse", 1.0, (0.01, None), (0.02, None), lg.n, lg.t, blank, blank, blank, np.array([0]))
    assert predictions_table([p]).splitlines()[-1] == "—: not logged (yaw): replayed free from rest"
    q = dataclasses.replace(p, window_rms=(0.01, 0.0), free_run_rms=(0.02, 0.0))
    assert "not logged" not in predictions_table([q])


@pytest.mark.parametrize(
    "axis, angle, words",
    [("pitch", 0.0, "the pitch is measured"), ("roll", 0.0, "locked axis 'roll'; allowed: pitch, yaw"),
     ("yaw", float("nan"), "locked yaw angle must be a finite number"), ("yaw", True, "a finite number")],
)  # fmt: skip
def test_locked_refuses_in_one_line(axis, angle, words):
    lg, _ = _impulse(_truth())
    with pytest.raises(InputError) as e:
        lg.locked(axis, angle)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_the_benchmark_holds_the_logs_it_names_and_the_authors_model_too(tmp_path):
    """``bench_real_rig --locked``: ``LOG:AXIS`` entries matched to the data folder's manifests (one the folder
    lacks is skipped, a malformed one refused in one line); the author's model holds a held axis as the family's
    replays do."""
    bench = benchmark_module("bench_real_rig")
    data = tmp_path / "data"
    for rel in ("pitch-impulse", "closed-loop-nominal/pd"):
        (data / rel).mkdir(parents=True)
        (data / rel / "log.toml").write_text("")
    manifests = sorted(data.rglob("log.toml"))
    got = bench.locked_logs(("pitch-impulse:yaw", "closed-loop-nominal/pd:pitch"), data, manifests)
    assert got == [(data / "pitch-impulse" / "log.toml", "yaw"), (data / "closed-loop-nominal" / "pd" / "log.toml",
                                                                  "pitch")]  # fmt: skip
    with pytest.raises(SystemExit) as e:  # a typo is no log of the folder: refused, not skipped
        bench.locked_logs(("pitch-impuls:yaw",), data, manifests)
    assert str(e.value) == (f"--locked: 'pitch-impuls' is no log of {data}; its logs: closed-loop-nominal/pd, "
                            "pitch-impulse")  # fmt: skip
    import argparse

    for bad, words in (("pitch-impulse", "expected LOG:AXIS"), ("pitch-impulse:roll", "expected LOG:AXIS"),
                       (":yaw", "expected LOG:AXIS"), ("a:yaw,a:pitch", "give each log once"), (",", "each log once")):
        with pytest.raises(argparse.ArgumentTypeError) as e:
            bench.locked_option(bad)
        assert words in str(e.value) and "\n" not in str(e.value)
    assert bench.locked_option("none") == () and bench.locked_option("a:yaw, b:pitch") == ("a:yaw", "b:pitch")
    assert "pitch-impulse:roll" in one_line_exit_2("bench_real_rig.py", "--data", str(data), "--locked",
                                                   "pitch-impulse:roll")  # fmt: skip
    assert bench.command({"ensemble": bench.ENSEMBLE}) == "python benchmarks/bench_real_rig.py --data DIR"
    assert bench.command({"ensemble": bench.ENSEMBLE, "locked": list(bench.LOCKED)}).endswith(
        "--data DIR --locked pitch-impulse:yaw")  # fmt: skip
    x = np.array([[0.3, 0.0, 0.0, 0.0]])
    v = np.array([[-20.0, 0.0]])
    free = bench.author_steps(x, v, 1e-3, 200)
    held = bench.author_steps(x, v, 1e-3, 200, held=(False, True))
    assert abs(free[0, 3]) > 0.05 and held[0, 2] == 0.0 and held[0, 3] == 0.0
    assert held[0, :2] == pytest.approx(free[0, :2], rel=0.2)  # the pitch still swings (a little stiffer free)
    assert bench.author_steps(x, v, 1e-3, 200, held=(False, False))[0] == pytest.approx(free[0], abs=0)


def test_the_studys_yaw_rate_and_swing_periods_by_hand(tmp_path):
    """``locked_study.yaw_rate_peak`` is the fastest a free yaw turns under the log's volts: what MuJoCo gives on the
    member's MJCF (the twin it steps equals it to round-off); ``swing_periods`` finds a sine's period between its
    upward crossings, and its swing, and stops where the swing falls under 3 encoder counts."""
    import mujoco

    from heli_mj.model.mjcf import load_rig
    from heli_mj.sysid.results import member_xml

    study = benchmark_module("locked_study")
    truth = _truth()
    lg, turning = _impulse(truth, yaw_locked=False)
    path = tmp_path / "truth.xml"
    path.write_text(member_xml(truth, rig_mjcf("aero")), encoding="utf-8")
    model = load_rig(path)
    data = mujoco.MjData(model)
    yaw = model.joint("yaw").dofadr[0]
    peak = 0.0
    for k in range(lg.n):  # two 1-ms steps a sample, the volts held
        data.ctrl[:] = lg.volts[k]
        for _ in range(2):
            mujoco.mj_step(model, data)
        peak = max(peak, abs(float(data.qvel[yaw])))
    assert peak > 0.2 and study.yaw_rate_peak(lg, truth) == pytest.approx(peak, rel=1e-9)
    from heli_mj.sysid.riglog import RigLog

    t = np.arange(0.0, 30.0, PERIOD)
    amp = np.where(t < 14.4, 0.5, np.where(t < 24.0, 0.005, 0.0))  # 0.005 rad: under 3 counts of 2π/2048
    th = 0.02 + amp * np.sin(2 * np.pi * t / 4.8)
    swing = RigLog("sine", "csv", t, np.zeros((t.size, 2)), np.column_stack([th, np.full(t.size, np.nan)]),
                   encoder_counts=(2048, 0), axes=(True, False))  # fmt: skip
    periods, swings = study.swing_periods(swing, 1.0)
    assert periods == pytest.approx([4.8, 4.8], abs=1e-5), periods  # from 4.8 s on: 4.8-9.6, 9.6-14.4
    assert swings == pytest.approx([0.5, 0.5], rel=1e-4)


def test_the_study_on_a_malformed_manifest_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "log.toml").write_text('[signals]\nt = { file = "x.csv", column = 0 }\n', encoding="utf-8")
    assert "log.toml" in one_line_exit_2("locked_study.py", "--data", str(tmp_path))


def test_the_committed_study_is_the_scripts_rendering():
    r = json.loads((ROOT / "benchmarks" / "locked_study.json").read_text(encoding="utf-8"))
    assert (ROOT / "benchmarks" / "locked_study.md").read_text(encoding="utf-8") == benchmark_module(
        "locked_study").render(r)  # fmt: skip


def _shared_layout(root: Path) -> None:
    """The shared set's layout in ``root``, each log 200 samples of a slow sine at 0 V: both closed-loop
    experiments (one PD each), a pitch impulse without its yaw and a yaw pulse without its pitch."""
    t = np.arange(200) * PERIOD
    wave = 0.1 * np.sin(t)
    rows = np.column_stack([t, np.zeros_like(t), np.zeros_like(t), wave, wave])
    head = "t,Vp,Vy,theta,phi"
    both = ("Vp", "Vy", "theta", "phi")
    signals = {"closed-loop-nominal/pd": both, "closed-loop-added-mass/pd": both,
               "pitch-impulse": ("Vp", "Vy", "theta"), "yaw-pulse": ("Vp", "Vy", "phi")}  # fmt: skip
    for rel, names in signals.items():
        folder = root / rel
        folder.mkdir(parents=True)
        np.savetxt(folder / "run.csv", rows, delimiter=",", header=head, comments="", fmt="%.17g")
        lines = ["[signals]", 't = { file = "run.csv", column = "t" }']
        lines += [f'{n} = {{ file = "run.csv", column = "{n}" }}' for n in names]
        (folder / "log.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")


def test_the_closed_loop_studies_hold_what_locked_names(tmp_path):
    """The studies' ``--locked`` (``_choice.experiments_of``, which every closed-loop study reads the folder by)
    holds the logs it names as the benchmark does, and leaves the others as their manifests give them; a malformed
    entry is one line and exit 2 in every study."""
    _shared_layout(tmp_path)
    choice = benchmark_module("ripple_study")  # _choice.experiments_of, as the studies import it
    manifests, logs, experiment, _ = choice.experiments_of(tmp_path, ("pitch-impulse:yaw",))
    by = {experiment[p] if experiment[p] in ("pitch-impulse", "yaw-pulse") else str(p.parent.relative_to(tmp_path)):
          logs[p] for p in manifests}  # fmt: skip
    assert by["pitch-impulse"].held == (False, True) and by["pitch-impulse"].unlogged == (False, False)
    assert by["yaw-pulse"].held == (False, False) and by["yaw-pulse"].unlogged == (True, False)
    free = choice.experiments_of(tmp_path)[1]
    imp = tmp_path / "pitch-impulse" / "log.toml"
    assert free[imp].held == (False, False) and free[imp].unlogged == (False, True)
    np.testing.assert_array_equal(free[imp].angles[:, 0], logs[imp].angles[:, 0])
    bench = benchmark_module("bench_real_rig")
    assert bench.locked_words({"locked": ["pitch-impulse:yaw"]}) == " --locked pitch-impulse:yaw"
    assert bench.locked_words({}) == bench.locked_words({"locked": []}) == ""
    for script in ("ripple_study.py", "creep_study.py", "stiction_study.py", "inflow_study.py", "friction_pull.py"):
        assert "expected LOG:AXIS" in one_line_exit_2(script, "--data", str(tmp_path), "--locked", "pitch-impulse")
        assert "is no log of" in one_line_exit_2(script, "--data", str(tmp_path), "--locked", "pitch-impuls:yaw")


def test_the_study_refuses_an_impulse_without_volts_before_fitting(tmp_path):
    """locked_study needs the impulse's volts to time the swing from: a folder whose pitch impulse has none is one
    line and exit 2, before anything is fitted."""
    _shared_layout(tmp_path)
    line = one_line_exit_2("locked_study.py", "--data", str(tmp_path))
    assert line.endswith("pitch-impulse has no volts on its main rotor: no impulse to time the swing from"), line
