import tomllib

import numpy as np
import pytest

from heli_mj.errors import HeliMjError
from heli_mj.sim import scenario as S
from heli_mj.sim.references import axis_reference
from heli_mj.sim.scenario import ScenarioError


@pytest.mark.parametrize("name", ["thesis_sine", "thesis_sine_wind", "step", "square"])
def test_presets_load_and_round_trip(name):
    sc = S.load(name)
    again = S.from_dict(tomllib.loads(sc.to_toml()), source=sc.source)
    assert again == sc


def test_thesis_reference_and_wind():
    sc = S.resolve("thesis_sine_wind")
    t = np.array([0.0, 1.0, 5.0, 6.0, 25.0, 26.0])
    q, qd, qdd = sc.reference(t)
    np.testing.assert_allclose(q[:, 0], np.sin(2 * t), atol=1e-15)
    np.testing.assert_allclose(q[:, 1], np.cos(0.5 * t), atol=1e-15)
    np.testing.assert_allclose(qd[:, 1], -0.5 * np.sin(0.5 * t), atol=1e-15)
    np.testing.assert_allclose(qdd[:, 0], -4 * np.sin(2 * t), atol=1e-14)
    d = sc.disturbance_at(t)
    np.testing.assert_allclose(d[3], [np.sin(6.0), np.cos(6.0)], atol=1e-15)
    assert np.all(d[[0, 1, 2, 4, 5]] == 0)  # 5 < t < 25 only
    assert sc.duration == 30.0 and S.load("thesis_sine").duration == 15.0


def test_smooth_step_derivatives_are_consistent():
    ref = S.AxisReference(type="smooth_step", value=0.5, time=1.0, rise=2.0)
    t = np.linspace(0, 4, 40001)
    pos, vel, acc = axis_reference(ref, t, "pitch", None)
    np.testing.assert_allclose(np.gradient(pos, t), vel, atol=1e-6)
    np.testing.assert_allclose(np.gradient(vel, t), acc, atol=1e-3)
    assert pos[0] == 0 and abs(pos[-1] - 0.5) < 1e-15


def test_square_and_file_references(tmp_path):
    sq = S.AxisReference(type="square", amplitude=0.3, period=4.0)
    pos, _, _ = axis_reference(sq, np.array([0.0, 1.9, 2.1, 4.1]), "pitch", None)
    np.testing.assert_array_equal(pos, [0.3, 0.3, -0.3, 0.3])
    csv = tmp_path / "ref.csv"
    csv.write_text("t,pitch,yaw\n0,0,0\n1,0.5,1\n2,0.5,2\n")
    toml = tmp_path / "s.toml"
    toml.write_text(
        'name = "f"\nduration = 2.0\n[reference.pitch]\ntype = "file"\nfile = "ref.csv"\n'
        '[reference.yaw]\ntype = "file"\nfile = "ref.csv"\n'
    )
    sc = S.resolve(S.load(toml))
    q, qd, _ = sc.reference(np.array([0.5, 1.5]))
    np.testing.assert_allclose(q, [[0.25, 0.5], [0.5, 1.5]])
    np.testing.assert_allclose(qd, [[0.5, 1.0], [0.0, 1.0]], atol=1e-9)


def test_a_reference_file_is_read_again_when_its_bytes_change(tmp_path):
    """A reference file's columns are kept by its bytes (a scenario reads its file at load and on every time grid):
    the same bytes give the same read-only arrays, a file rewritten at once (the same size, the same second) its new
    values, and a copy elsewhere the same values."""
    from heli_mj.sim.references import read_reference_csv

    csv = tmp_path / "ref.csv"
    csv.write_text("t,pitch\n0,1\n1,2\n")
    first = read_reference_csv(csv, "pitch")
    assert read_reference_csv(csv, "pitch")[1] is first[1] and not first[1].flags.writeable
    csv.write_text("t,pitch\n0,1\n1,3\n")
    np.testing.assert_array_equal(read_reference_csv(csv, "pitch")[1], [1.0, 3.0])
    (tmp_path / "copy.csv").write_bytes(csv.read_bytes())
    np.testing.assert_array_equal(read_reference_csv(tmp_path / "copy.csv", "pitch")[1], [1.0, 3.0])
    csv.write_text("t,pitch\n0,1\n1,x\n")
    with pytest.raises(ScenarioError, match="ref.csv:3: column 'pitch' must be a number, got 'x'"):
        read_reference_csv(csv, "pitch")


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('name = "x"\nduration = 1\nplant = "real"\n', "plant must be one of thrust, ideal, analytic, analytic-thrust"),
        ('name = "x"\nduration = -1\n', "duration must be a finite number > 0"),
        ('name = "x"\nduration = 1\n[reference.pitch]\ntype = "ramp"\n', "reference.pitch.type must be one of sine"),
        ('name = "x"\nduration = 1\n[reference.roll]\ntype = "sine"\n', r"reference: unknown field\(s\) \['roll'\]"),
        ('name = "x"\nduration = 1\n[disturbance]\ntype = "gust"\n', "disturbance.type must be one of none"),
        ('name = "x"\nduration = 1\n[disturbance]\namplitude = 1\n', "disturbance.amplitude must be a list"),
        ('name = "x"\nduration = 1\ndt = 0.001\ncontrol_rate = 300\n', "whole multiple of dt"),
        ('name = "x"\nduration = 1\nspeed = 3\n', "unknown field"),
        ('name = "x"\n', "missing field 'duration'"),
        ('name = "x"\nduration = "long"\n', "duration must be a number"),
        ("name = [\n", "invalid TOML"),
    ],
)
def test_bad_scenarios_name_the_field(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=fragment) as info:
        S.load(path)
    assert "\n" not in str(info.value)


def test_missing_reference_file_is_a_file_not_found_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\nduration = 1\n[reference.pitch]\ntype = "file"\nfile = "no.csv"\n')
    with pytest.raises(FileNotFoundError, match="reference.pitch.file: file not found") as info:
        S.load(path)
    assert isinstance(info.value, HeliMjError)


def test_nested_tables_are_dataclasses_and_replace_takes_dotted_names():
    sc = S.load("thesis_sine")
    assert isinstance(sc.actuator, S.Actuator) and isinstance(sc.limits, S.Limits)
    tight = sc.replace(duration=2.0, **{"limits.pitch": 0.5, "actuator.Vp_max": 20.0})
    assert (tight.duration, tight.limits.pitch, tight.actuator.Vp_max) == (2.0, 0.5, 20.0)
    assert tight.limits.rate == sc.limits.rate
    with pytest.raises(ScenarioError, match="limits: unknown field"):
        sc.replace(**{"limits.roll": 1.0})
    with pytest.raises(ScenarioError, match="limits.pitch must be a finite number > 0"):
        sc.replace(**{"limits.pitch": float("nan")})


def test_resolve_fills_the_model_defaults_once():
    raw = S.from_dict({"name": "x", "duration": 1.0})
    assert raw.dt is None and raw.actuator.Vp_max is None and raw.payload.position is None
    r = S.resolve(raw)
    assert (r.dt, r.substeps, r.control_dt, r.n_ticks) == (0.001, 1, 0.001, 1000)
    assert r.scenario.actuator.Vp_max == 25.0 and r.nominal.Vy_max == 15.0
    assert S.resolve(r) is r and S.resolve(r, plant="analytic").plant == "analytic"
    with pytest.raises(ScenarioError, match="needs a MuJoCo plant"):
        S.resolve(raw.replace(**{"payload.mass": 0.1}), plant="analytic")


def test_unknown_preset_lists_presets():
    with pytest.raises(ScenarioError, match="presets: aero_sine, square, step, thesis_sine, thesis_sine_wind"):
        S.load("nope")


LOWPASS2 = '[sensors]\nencoder_counts = 4096\nestimator = "lowpass2"\nomega = 50.0\nzeta = 0.8\n'


def test_sensors_lowpass2_reads_round_trips_and_is_left_out_when_unset(tmp_path):
    path = tmp_path / "lp.toml"
    path.write_text('name = "lp"\nduration = 1\n' + LOWPASS2)
    sc = S.load(path)
    assert (sc.sensors.estimator, sc.sensors.omega, sc.sensors.zeta) == ("lowpass2", 50.0, 0.8)
    assert S.from_dict(tomllib.loads(sc.to_toml()), source=sc.source) == sc
    assert "omega" not in S.load("thesis_sine").to_toml() and "zeta" not in S.load("thesis_sine").to_toml()
    assert S.resolve(sc).scenario.sensors == sc.sensors


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('[sensors]\nestimator = "lowpass2"\nomega = 50.0\n', "lowpass2 needs sensors.zeta"),
        ('[sensors]\nestimator = "kalman"\nomega = 50.0\nzeta = 0.8\n', "only for estimator lowpass2, not 'kalman'"),
        ('[sensors]\nomega = 50.0\n', "sensors.omega: only for estimator lowpass2, not 'none'"),
        ('[sensors]\nestimator = "lowpass2"\nomega = "50"\nzeta = 0.8\n', "sensors.omega must be a number"),
        ('[sensors]\nestimator = "lowpass2"\nomega = 50.0\nzeta = true\n', "sensors.zeta must be a number"),
        ('[sensors]\nestimator = "lowpass2"\nomega = nan\nzeta = 0.8\n', "sensors.omega must be a finite number > 0"),
        ('[sensors]\nestimator = "lowpass2"\nomega = 50.0\nzeta = -inf\n', "sensors.zeta must be a finite number > 0"),
        ('[sensors]\nestimator = "lowpass2"\nomega = 1e300\nzeta = 0.8\n', r"omega·Δt = 1e\+297 .*Δt = 0.001 s"),
        ('[sensors]\nestimator = "lowpass2"\nomega = 1e-300\nzeta = 0.8\n', r"omega·Δt = 1e-303 .*Δt = 0.001 s"),
        ('control_rate = 100.0\n[sensors]\nestimator = "lowpass2"\nomega = 315.0\nzeta = 0.8\n',
         r"omega from 0.0001 to the Nyquist frequency 314.159 rad/s"),
    ],
)  # fmt: skip
def test_bad_lowpass2_tables_are_one_line(tmp_path, text, fragment):
    import warnings

    path = tmp_path / "s.toml"
    head, _, sensors = text.rpartition("[sensors]\n")
    path.write_text(f'name = "x"\nduration = 1\n{head}[sensors]\n{sensors}')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(HeliMjError, match=fragment) as info:
            S.load(path)
    assert "\n" not in str(info.value)


def test_lowpass2_takes_omega_up_to_the_nyquist_frequency_of_the_control_rate():
    sc = S.load("thesis_sine").replace(
        control_rate=100.0, **{"sensors.estimator": "lowpass2", "sensors.omega": 314.0, "sensors.zeta": 0.8}
    )
    assert S.resolve(sc).control_dt == pytest.approx(0.01)
    with pytest.raises(HeliMjError, match="Nyquist frequency 311.018 rad/s"):  # π·99 Hz: a slower controller
        sc.replace(control_rate=99.0)
