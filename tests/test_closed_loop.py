"""Closed-loop prediction (``heli-mj predict --controller``) on logs the project generates."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import aero_closed_loop_log, cli

from heli_mj.errors import InputError
from heli_mj.model.mjcf import rig_mjcf
from heli_mj.sysid.closed_loop import closed_loop_table, log_reference, predict_closed_loop
from heli_mj.sysid.manifest import read_manifest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "aero_double_integrator.py"
PD, PID = f"{EXAMPLE}:PD", f"{EXAMPLE}:PID"


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A 4-s closed loop of the example PD on aero.xml, through 2048/4096-count encoders and QUARC's filter."""
    return aero_closed_loop_log(tmp_path_factory.mktemp("session"), controller=PD)


def test_the_controller_on_the_plant_that_made_the_log_reproduces_it_exactly(session):
    lg = read_manifest(session)
    cl = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"))
    d = cl.as_dict()
    assert d["status"] == "ok"
    assert d["rms"] == [0.0, 0.0] and d["volts_rms"] == [0.0, 0.0] and d["replay_volts_rms"] == [0.0, 0.0]
    # the IAE by hand from the log's own columns: the sum of |angle − reference| times the period
    raw = np.genfromtxt(session.parent / "session.csv", delimiter=",", names=True)
    for a, (q, r) in enumerate((("theta", "theta_ref"), ("phi", "phi_ref"))):
        hand = float(np.sum(np.abs(raw[q] - raw[r])) * np.median(np.diff(raw["t"])))
        assert d["iae_rig"][a] == pytest.approx(hand, rel=1e-12)
        assert d["iae_model"][a] == d["iae_rig"][a] > 0.05  # the step is tracked, with an error
    # a controller the rig did not run: its replay says so, in volts
    other = predict_closed_loop(lg, PID, mjcf=rig_mjcf("aero")).as_dict()
    assert min(other["replay_volts_rms"]) > 0.05 and max(other["rms"]) > 0


def test_another_plant_predicts_another_trajectory_and_the_encoders_count(session, tmp_path):
    from heli_mj.model.mjcf import load_rig
    from heli_mj.model.params import rig_params
    from heli_mj.sysid.member import with_inertias
    from heli_mj.sysid.results import member_xml

    base = rig_params(load_rig(rig_mjcf("aero")))
    heavier = tmp_path / "heavier.xml"
    heavier.write_text(member_xml(with_inertias(base, Mpp=1.3 * base.Mpp), rig_mjcf("aero")), encoding="utf-8")
    lg = read_manifest(session)
    d = predict_closed_loop(lg, PD, mjcf=heavier).as_dict()
    assert d["rms"][0] > 1e-3 and d["replay_volts_rms"] == [0.0, 0.0]  # the same controller, another plant
    plain = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), encoder_counts=0)
    d0 = plain.as_dict()
    assert 0 < max(d0["rms"]) < d["rms"][0]  # without the encoders' counts: near, not exact
    assert d["encoder_counts"] == [2048, 4096] and d0["encoder_counts"] == [0, 0]  # the log's, and none
    # loops seen through different encoders: the table says so under each; one axis' encoder alone, which is 0
    pitch_only = dataclasses.replace(plain, source="pitch-only", encoder_counts=(2048, 0))
    rows = closed_loop_table([plain, pitch_only]).splitlines()
    assert rows[4] == "  the controller saw the model's angles unquantised (no encoders: the log's [sensors] " \
                      "encoder_counts or --encoder-counts N,M gives the rig's)"  # fmt: skip
    assert rows[6] == "  the controller saw the model's angles through encoders of 2048, 0 counts a turn (θ, φ; 0: " \
                      "not quantised)"  # fmt: skip
    assert len(rows) == 7 and rows[5].startswith("pitch-only")


def test_a_disturbance_on_the_model_shifts_the_pd_by_its_stiffness(session):
    """predict_closed_loop(disturbance=…): a torque on the model besides the volts. None is the prediction
    without one, to the bit. A constant pitch disturbance d (a torque −d, the thesis' sign, eq. 3.12) moves the
    PD's settled pitch by −d / (I·κ·(μ − κ)): the author's cancellation makes aero.xml (their figures) a double
    integrator of inertia I = I_byy with the PD's stiffness κ·(μ − κ) = 6 /s² (encoders off, so the shift is not
    rounded to counts)."""
    from heli_mj.sim.scenario import Disturbance

    lg = read_manifest(session)
    plain = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), encoder_counts=0)
    none = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), encoder_counts=0, disturbance=None)
    assert np.array_equal(plain.predicted, none.predicted) and np.array_equal(plain.volts_model, none.volts_model)
    d = 1e-3  # N·m
    pushed = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), encoder_counts=0,
                                 disturbance=Disturbance(type="constant", value=(d, 0.0)))  # fmt: skip
    shift = pushed.predicted[-1, 0] - plain.predicted[-1, 0]
    assert shift == pytest.approx(-d / (0.01837 * 3.0 * (5.0 - 3.0)), rel=0.03)
    assert pushed.as_dict()["replay_volts_rms"] == plain.as_dict()["replay_volts_rms"]  # the replay has no model


def test_the_logged_reference_steps_have_no_rates_and_a_smooth_one_its_differences():
    class Log:
        period = 0.01
        reference = np.column_stack([np.where(np.arange(200) >= 50, 0.5, 0.0), np.sin(0.01 * np.arange(200))])

    r, rd, rdd = log_reference(Log)
    assert np.array_equal(r, Log.reference)
    assert not rd[:, 0].any() and not rdd[:, 0].any()
    t = 0.01 * np.arange(200)
    assert np.allclose(rd[1:-1, 1], np.cos(t[1:-1]), atol=1e-4)
    assert np.allclose(rdd[2:-2, 1], -np.sin(t[2:-2]), atol=1e-3)


def test_predict_controller_on_the_command_line(session, tmp_path):
    out = cli("predict", "--rig", "aero", session, "--controller", PD, "--json", "--out", tmp_path / "p")
    assert out.returncode == 0, out.stderr
    (entry,) = json.loads(out.stdout)["logs"]
    assert set(entry["closed_loop"]) >= {"rms", "iae_model", "iae_rig", "volts_rms", "replay_volts_rms"}
    assert entry["closed_loop"]["rms"] == [0.0, 0.0] and "window_rms" in entry  # the open-loop figures stay
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["closed_loop.png", "predict.json", "predict.png"]
    assert entry["closed_loop"]["encoder_counts"] == [2048, 4096]  # the manifest's [sensors] encoder_counts
    table = cli("predict", "--rig", "aero", session, "--controller", PID)
    assert table.returncode == 0 and "closed loop: " + PID in table.stdout and "replay" in table.stdout
    assert "the controller saw the model's angles through encoders of 2048, 4096 counts a turn (θ, φ)" in table.stdout
    # a loop the controller sees unquantised says so, and how to give it the rig's encoders
    plain = cli("predict", "--rig", "aero", session, "--controller", PID, "--encoder-counts", "0")
    assert plain.returncode == 0 and "the controller saw the model's angles unquantised" in plain.stdout
    assert "--encoder-counts N,M" in plain.stdout


def test_predict_controller_refuses_in_one_line(session, tmp_path):
    bare = tmp_path / "bare"
    bare.mkdir()
    text = session.read_text(encoding="utf-8").replace('"session.csv"', f'"{session.parent / "session.csv"}"')
    (bare / "log.toml").write_text("\n".join(l for l in text.splitlines() if "_ref" not in l), encoding="utf-8")
    with pytest.raises(InputError, match="needs the log's reference"):
        predict_closed_loop(read_manifest(bare / "log.toml"), PD)
    for args, msg in (((bare / "log.toml", "--controller", PD), "needs the log's reference"),
                      ((session, "--gains", tmp_path / "g.json"), "give --controller"),
                      ((session, "--controller", PD, "--encoder-counts", "2.5"), "--encoder-counts"),
                      ((session, "--controller", "nosuch"), "nosuch")):  # fmt: skip
        out = cli("predict", "--rig", "aero", *args, cwd=tmp_path)
        assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, (args, out.stderr)
        assert msg in out.stderr, (args, out.stderr)


def test_an_ensemble_of_starts_within_a_count(session):
    """predict_closed_loop(ensemble=M): member 0 is the run from the log's first state, to the bit; member k's
    start is the log's first state with its angles moved by less than half a count, the same whatever M; the
    figures are over every member's samples, checked here by hand from the members' trajectories."""
    from heli_mj.sysid.closed_loop import ensemble_starts

    lg = read_manifest(session)
    one = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"))
    four = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), ensemble=4, seed=7)
    six = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), ensemble=6, seed=7)
    assert one.size == 1 and four.size == 4 and four.members.shape == (lg.n, 4, 2)
    assert np.array_equal(four.predicted, one.predicted) and np.array_equal(four.volts_model, one.volts_model)
    assert np.array_equal(four.members[:, 0], one.predicted)
    assert np.array_equal(six.members[:, :4], four.members) and np.array_equal(six.members_volts[:, :4],
                                                                               four.members_volts)  # fmt: skip
    x0 = np.array([lg.angles[0, 0], lg.rates[0, 0], lg.angles[0, 1], lg.rates[0, 1]])
    starts = ensemble_starts(x0, (2048, 4096), 6, seed=7)
    assert np.array_equal(starts[0], x0) and np.array_equal(starts[:, 1::2], np.tile(x0[1::2], (6, 1)))
    step = 2 * np.pi / np.array([2048, 4096])
    moved = np.abs(starts[1:, 0::2] - np.round(x0[0::2] / step) * step) / step  # from the count x0 reads
    assert np.all(moved <= 0.5) and np.all(moved > 0) and len({tuple(s) for s in starts}) == 6
    assert np.array_equal(ensemble_starts(x0, (2048, 4096), 4, seed=7), starts[:4])
    assert not np.array_equal(ensemble_starts(x0, (2048, 4096), 4, seed=8)[1:], starts[1:4])
    assert np.array_equal(ensemble_starts(x0, (2048, 0), 3, seed=7)[:, 2], np.full(3, x0[2]))  # no yaw encoder
    # each member's RMS and IAE by hand, then the ensemble's figures from them
    d = four.as_dict()
    err = four.members - lg.angles[:, None, :]
    per = np.sqrt(np.mean(err**2, axis=0))
    assert per[0].tolist() == [0.0, 0.0] and np.all(per[1:] > 0)  # the plant that made the log, then other starts
    assert d["rms"] == pytest.approx(np.sqrt(np.mean(per**2, axis=0)).tolist(), rel=1e-12)
    iae = np.array([[np.sum(np.abs(four.members[:, k, a] - one.reference[:, a])) * one.period for a in range(2)]
                    for k in range(4)])  # fmt: skip
    assert d["iae_model"] == pytest.approx(iae.mean(axis=0).tolist(), rel=1e-12)
    assert d["iae_rig"] == pytest.approx(one.as_dict()["iae_rig"], rel=1e-12)
    e = d["ensemble"]
    assert e["members"] == 4 and e["seed"] == 7 and e["diverged"] == 0
    # member 0's own figures are the single run's, to the bit
    assert e["first"] == {"rms": one.as_dict()["rms"], "iae_model": one.as_dict()["iae_model"]}
    assert e["rms"]["min"] == [0.0, 0.0] and e["rms"]["max"] == pytest.approx(per.max(axis=0).tolist(), rel=1e-12)
    assert e["rms"]["sd"] == pytest.approx(per.std(axis=0).tolist(), rel=1e-9)
    assert e["iae_model"]["min"] == pytest.approx(iae.min(axis=0).tolist(), rel=1e-12)
    assert "ensemble" not in one.as_dict()
    rows = closed_loop_table([four]).splitlines()
    assert rows[4].startswith("  over 4 starts within half a count of the first (seed 7): the members' RMS θ 0–")


def test_an_ensemble_starts_within_the_count_an_off_grid_first_state_reads():
    """A first state between two counts: every member starts within half a count of the count it reads (an
    encoder rounds to the nearest count), not of the angle itself, so every member reads what member 0 reads."""
    from heli_mj.sim.sensors import quantise
    from heli_mj.sysid.closed_loop import ensemble_starts

    counts = (2048, 4096)
    step = 2 * np.pi / np.array(counts)
    x0 = np.array([(-97 + 0.45) * step[0], 0.2, (65 - 0.4) * step[1], -0.1])  # 0.45 and -0.4 of a count off the grid
    read = quantise(x0[0::2], step)
    assert np.all(np.abs(read - x0[0::2]) > 0.39 * step)
    starts = ensemble_starts(x0, counts, 64, seed=3)
    assert np.array_equal(starts[0], x0) and np.array_equal(starts[:, 1::2], np.tile(x0[1::2], (64, 1)))
    assert np.all(np.abs(starts[1:, 0::2] - read) <= 0.5 * step)
    assert np.array_equal(quantise(starts[:, 0::2], step), np.tile(read, (64, 1)))  # every member reads the same
    # they fill the count: some on either side of x0's own angle by more than its offset from the grid
    assert np.any(starts[1:, 0] < read[0] - 0.3 * step[0]) and np.any(starts[1:, 2] > read[1] + 0.3 * step[1])


def test_an_ensemble_is_the_same_on_any_number_of_threads(session):
    lg = read_manifest(session)
    one = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), ensemble=3, seed=2)
    two = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), ensemble=3, seed=2, nthread=2)
    assert np.array_equal(one.members, two.members) and np.array_equal(one.members_volts, two.members_volts)


def test_a_member_that_diverged_blanks_its_axis_and_is_counted(session):
    """One member that diverged (NaN from there on) blanks the pooled figures and the spread of its axis, as a
    single run that diverged does; ``diverged`` counts them, and the table says so."""
    lg = read_manifest(session)
    cl = predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), ensemble=3, seed=2)
    members = cl.members.copy()
    members[lg.n // 2 :, 2, 0] = np.nan
    gone = dataclasses.replace(cl, members=members, status="diverged", reasons=("", "", "pitch beyond pi rad"))
    d = gone.as_dict()
    assert d["rms"][0] is None and d["iae_model"][0] is None and d["rms"][1] == cl.as_dict()["rms"][1]
    e = d["ensemble"]
    assert e["diverged"] == 1 and e["rms"]["max"][0] is None and e["rms"]["max"][1] is not None
    assert e["first"] == cl.as_dict()["ensemble"]["first"]  # member 0 ran through
    assert "(seed 2; 1 diverged)" in closed_loop_table([gone])


def test_a_single_run_sums_its_iae_as_one_axis_at_a_time(session):
    """M = 1: the IAE is each axis's sum on its own (numpy's pairwise sum of one column), the figure predictions
    gave before ensembles, to the bit."""
    lg = read_manifest(session)
    cl = predict_closed_loop(lg, "examples/aero_double_integrator.py:PID", mjcf=rig_mjcf("aero"))
    e = np.abs(cl.predicted - cl.reference)
    r = cl.predicted - cl.measured
    d = cl.as_dict()
    assert d["iae_model"] == [float(np.sum(e[:, i]) * cl.period) for i in range(2)]
    assert d["rms"] == [float(np.sqrt(np.mean(r[:, i] ** 2))) for i in range(2)]


def test_an_ensemble_too_large_for_memory_is_refused_before_it_is_drawn(session, tmp_path):
    lg = read_manifest(session)
    with pytest.raises(InputError, match="give a smaller --ensemble"):
        predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), ensemble=10**10)
    out = cli("predict", "--rig", "aero", session, "--controller", PD, "--ensemble", str(10**10), cwd=tmp_path)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "give a smaller --ensemble" in out.stderr and "10000000000 start state(s)" in out.stderr


def test_an_ensemble_is_refused_in_one_line(session):
    from heli_mj.sysid.closed_loop import check_ensemble

    lg = read_manifest(session)
    for members, seed, msg in ((0, 0, "ensemble 0: a whole number >= 1"), (2.5, 0, "ensemble 2.5"),
                               (True, 0, "ensemble True"), (2, -1, "seed -1: a whole number >= 0")):  # fmt: skip
        with pytest.raises(InputError, match=msg):
            check_ensemble(members, seed, (2048, 4096))
    with pytest.raises(InputError, match="an ensemble of 3 start states needs an encoder on one angle at least"):
        predict_closed_loop(lg, PD, mjcf=rig_mjcf("aero"), encoder_counts=0, ensemble=3)
    check_ensemble(1, 0, (0, 0))  # one member needs no encoder


def test_predict_ensemble_on_the_command_line(session, tmp_path):
    out = cli("predict", "--rig", "aero", session, "--controller", PD, "--ensemble", "3", "--seed", "5", "--json",
              "--out", tmp_path / "p")  # fmt: skip
    assert out.returncode == 0, out.stderr
    (entry,) = json.loads(out.stdout)["logs"]
    e = entry["closed_loop"]["ensemble"]
    assert e["members"] == 3 and e["seed"] == 5 and e["rms"]["min"] == [0.0, 0.0] and max(e["rms"]["max"]) > 0
    assert (tmp_path / "p" / "closed_loop.png").stat().st_size > 0
    table = cli("predict", "--rig", "aero", session, "--controller", PD, "--ensemble", "3")
    assert table.returncode == 0 and "  over 3 starts within half a count of the first (seed 0)" in table.stdout
    for args, msg in ((("--ensemble", "2"), "give --controller"), (("--seed", "2"), "give --controller"),
                      (("--controller", PD, "--ensemble", "0"), "--ensemble"),
                      (("--controller", PD, "--ensemble", "x"), "--ensemble"),
                      (("--controller", PD, "--seed", "-3"), "--seed"),
                      (("--controller", PD, "--seed", "3"), "--seed 3 draws the starts of an ensemble"),
                      (("--controller", PD, "--ensemble", "1", "--seed", "3"), "give --ensemble M with M > 1"),
                      (("--controller", PD, "--threads", "-1"), "--threads"),
                      (("--controller", PD, "--ensemble", "2", "--encoder-counts", "0"),
                       "--ensemble 2: an ensemble of 2 start states needs an encoder")):  # fmt: skip
        bad = cli("predict", "--rig", "aero", session, *args, cwd=tmp_path)
        assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, (args, bad.stderr)
        assert msg in bad.stderr, (args, bad.stderr)
