import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from heli_mj import AnalyticModel, InputError, controllers, nominal_params
from heli_mj.controllers import FuzzySMC, GainError, SuperTwistingGains

NAMES = controllers.NAMES


def reference(t):
    return (
        np.array([np.sin(2 * t), np.cos(0.5 * t)]),
        np.array([2 * np.cos(2 * t), -0.5 * np.sin(0.5 * t)]),
        np.array([-4 * np.sin(2 * t), -0.25 * np.cos(0.5 * t)]),
    )


def closed_loop(ctrl, x0, duration, dt=1e-3):
    """Controller on the nominal analytic plant; returns states and volts per tick."""
    plant = AnalyticModel(nominal_params())
    n = x0.shape[0]
    ctrl.reset(n)
    x = x0.copy()
    xs, vs = [], []
    for k in range(int(round(duration / dt))):
        t = k * dt
        v = ctrl(t, x[:, 0::2], x[:, 1::2], *reference(t))
        x = plant.step(x, v, None, dt)
        xs.append(x)
        vs.append(v)
    return np.array(xs), np.array(vs)


def test_registry_names():
    assert set(NAMES) == {"smc", "bl-smc", "sta", "fsmc", "fuzzy-pd", "pid", "lqr"}
    # the command line offers heli_mj.names.CONTROLLERS without importing a controller: the classes' own names,
    # in the registry's order
    assert tuple(controllers.REGISTRY) == NAMES and all(cls.name == n for n, cls in controllers.REGISTRY.items())
    with pytest.raises(GainError, match="allowed: smc"):
        controllers.make_controller("mpc")


@pytest.mark.parametrize("name", NAMES)
def test_n1_and_n50_give_identical_results(name):
    rng = np.random.default_rng(0)
    x0 = rng.uniform(-0.3, 0.3, size=(50, 4))
    xs50, vs50 = closed_loop(controllers.make_controller(name), x0, 0.5)
    for i in (0, 17, 49):
        xs1, vs1 = closed_loop(controllers.make_controller(name), x0[i : i + 1], 0.5)
        np.testing.assert_array_equal(vs1[:, 0], vs50[:, i])
        np.testing.assert_array_equal(xs1[:, 0], xs50[:, i])


@pytest.mark.parametrize("name", NAMES)
def test_tracks_thesis_trajectory_on_nominal_plant(name):
    xs, vs = closed_loop(controllers.make_controller(name), np.zeros((1, 4)), 15.0)
    t = (np.arange(xs.shape[0]) + 1) * 1e-3
    q_d = np.stack([np.sin(2 * t), np.cos(0.5 * t)], axis=1)
    err = np.abs(xs[:, 0, 0::2] - q_d)
    settled = t > 5.0
    bound = 0.2 if name == "pid" else 0.02  # rad, after the 1 rad initial yaw offset has been removed
    assert err[settled].max() < bound, err[settled].max(axis=0)
    assert np.all(np.abs(vs[:, 0]) <= nominal_params().v_max + 1e-12)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=40, deadline=None)
@given(
    q=arrays(np.float64, (5, 2), elements=st.floats(-3, 3)),
    q_dot=arrays(np.float64, (5, 2), elements=st.floats(-20, 20)),
    q_d=arrays(np.float64, (2,), elements=st.floats(-3, 3)),
)
def test_volts_always_within_limits_and_deterministic(name, q, q_dot, q_d):
    outs = []
    for _ in range(2):
        c = controllers.make_controller(name)
        c.reset(5)
        outs.append([c(0.001 * k, q, q_dot, q_d, np.zeros(2), np.zeros(2)) for k in range(3)])
    vmax = nominal_params().v_max
    for v in outs[0]:
        assert v.shape == (5, 2) and np.all(np.isfinite(v)) and np.all(np.abs(v) <= vmax)
    np.testing.assert_array_equal(np.array(outs[0]), np.array(outs[1]))


@pytest.mark.parametrize("name", ["smc", "bl-smc", "sta", "fsmc"])
@settings(max_examples=50, deadline=None)
@given(s=arrays(np.float64, (7, 2), elements=st.floats(-50, 50)))
def test_switching_functions_are_odd(name, s):
    a, b = controllers.make_controller(name), controllers.make_controller(name)
    np.testing.assert_allclose(_switching(a, s), -_switching(b, -s), atol=1e-12)


def _switching(c, s):
    """The switching term at surfaces ``s``: at e = 0 the surface is ``s = ė = q̇``."""
    c.reset(s.shape[0])
    z = np.zeros_like(s)
    c(0.0, z, s, np.zeros(2), np.zeros(2), np.zeros(2))
    np.testing.assert_array_equal(c.signals["s"], s)
    return c.signals["switching"].copy()


@settings(max_examples=50, deadline=None)
@given(s=arrays(np.float64, (9, 2), elements=st.floats(-20, 20).filter(lambda v: abs(v) > 1e-6)))
def test_fuzzy_term_pushes_s_toward_zero(s):
    c = FuzzySMC()
    v = _switching(c, s)
    f = c.signals["fuzzy"]
    np.testing.assert_allclose(f, -c.fuzzy(-s), atol=1e-12)  # odd
    assert np.all(f * s <= 0) and np.all(v * s <= 0)  # restoring: ṡ·s < 0 on the nominal plant
    assert np.all(np.abs(f) <= 1)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_measurements_raise(name, bad):
    c = controllers.make_controller(name)
    c.reset(2)
    q = np.array([[0.0, 0.0], [bad, 0.0]])
    with pytest.raises(InputError, match="q holds a non-finite value at row 1"):
        c(0.0, q, np.zeros((2, 2)), np.zeros(2), np.zeros(2), np.zeros(2))


@pytest.mark.parametrize("name", NAMES)
def test_a_batch_too_large_to_hold_is_one_line_and_the_controller_still_runs(name):
    c = controllers.make_controller(name)
    c.reset(2)
    with pytest.raises(InputError, match=f"controller {name}: cannot hold the state of 10{'0' * 30} environments"):
        c.reset(10**31)  # was numpy's ValueError (beyond its dimensions)
    assert c.n == 2
    out = c(0.0, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2), np.zeros(2), np.zeros(2))
    assert out.shape == (2, 2) and np.all(np.isfinite(out))


def test_gains_records_validate_and_round_trip(tmp_path):
    thesis = [48.886, 8.0911, 50, 46.2291, 50, 9.9101]
    g = SuperTwistingGains.from_vector(thesis)
    assert g == controllers.SuperTwistingSMC.default_gains()
    np.testing.assert_array_equal(g.to_vector(), thesis)
    g.save(tmp_path / "g.json", controller="sta")
    assert SuperTwistingGains.load(tmp_path / "g.json") == g
    with pytest.raises(GainError, match="takes 6 numbers"):
        SuperTwistingGains.from_vector([1, 2, 3])
    with pytest.raises(GainError, match="finite and >= 0"):
        SuperTwistingGains.from_vector([1, 2, 3, -4, 5, 6])
    with pytest.raises(GainError, match="finite and >= 0"):
        SuperTwistingGains.from_vector([1, 2, 3, np.nan, 5, 6])
    with pytest.raises(Exception, match="frozen|cannot assign"):
        g.C_theta = 3.0
    with pytest.raises(GainError, match="Phi_theta must be > 0"):
        controllers.BoundaryLayerGains(1, 1, 1, 1, 0, 1)


def test_per_environment_gains():
    base = controllers.SuperTwistingSMC.default_gains()
    other = SuperTwistingGains.from_vector([10, 5, 20, 10, 20, 5])
    x0 = np.zeros((2, 4))
    _, both = closed_loop(controllers.SuperTwistingSMC([base, other]), x0, 0.3)
    _, first = closed_loop(controllers.SuperTwistingSMC(base), x0[:1], 0.3)
    _, second = closed_loop(controllers.SuperTwistingSMC(other), x0[:1], 0.3)
    np.testing.assert_array_equal(both[:, 0], first[:, 0])
    np.testing.assert_array_equal(both[:, 1], second[:, 0])
    with pytest.raises(InputError, match="2 gain records"):
        controllers.SuperTwistingSMC([base, other]).reset(3)


def test_controller_never_reads_the_disturbance():
    import inspect

    for cls in controllers.REGISTRY.values():
        assert "disturbance" not in inspect.signature(cls.__call__).parameters


def test_exact_and_tabulated_fuzzy_agree():
    s = np.random.default_rng(0).uniform(-3, 3, size=(400, 2))
    a, b = FuzzySMC(exact=True), FuzzySMC()
    np.testing.assert_allclose(a.fuzzy(s), b.fuzzy(s), atol=1e-6)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-3, 3) | st.sampled_from([-1.0, 1.0, 0.0, -0.0]))
def test_compiled_interpolation_is_numpys(x):
    from heli_mj.controllers.smc import interp_table

    curve = FuzzySMC()._curves[0]
    xs = np.r_[x, curve.x[::997], np.nextafter(curve.x[::991], np.inf)]
    expected = np.interp(xs, curve.x, curve.y)
    got = np.array([interp_table(v, curve.x, curve.y) for v in xs])
    np.testing.assert_array_equal(got, expected)


# ------------------------------------------------------------- a rig of the family
def _aero(**changes):
    import dataclasses

    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params

    # no torque ripple unless asked: no law models a shake about the mean (the twin's accelerations then hold at any t)
    return dataclasses.replace(rig_params(load_rig(rig_mjcf("aero"))), **{"ripple_p": 0.0, "ripple_y": 0.0, **changes})


@pytest.mark.parametrize("thrust_map", ["signed-square", "linear"])
def test_a_members_nominal_model_inverts_its_rigid_body_and_thrust_map(thrust_map):
    """The shared inverse dynamics on a family member's record: the volts it gives, held as the rotors' speeds,
    make the family's twin (friction and rotor inertia off: no law models them) accelerate as asked, with the
    centre of mass off the beam axis (gravity's sin θ), the cos² and s·c inertia terms and the signed-square map
    inverted."""
    from heli_mj.model.kernels import RigTwin

    p = _aero(Fp=0.0, Fy=0.0, spin_p=0.0, spin_y=0.0, map_p=thrust_map, map_y=thrust_map, lx=0.01)
    ctrl = controllers.make_controller("smc", nominal=p)
    assert ctrl.yaw_projection
    rng = np.random.default_rng(3)
    n = 64
    q = np.column_stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-3, 3, n)])
    qd = rng.uniform(-2, 2, (n, 2))
    qdd = rng.uniform(-1, 1, (n, 2))
    v = ctrl.inverse_dynamics(q, qd, qdd)
    x = np.column_stack([q[:, 0], qd[:, 0], q[:, 1], qd[:, 1], v])  # rotors at steady state: speed = volts
    acc = RigTwin(p.__class__(**{**p.as_dict(), "Vp_max": 1e9, "Vy_max": 1e9})).derivative(x, v)
    np.testing.assert_allclose(acc[:, [1, 3]], qdd, rtol=1e-9, atol=1e-9)
    if thrust_map == "signed-square":  # the map's inverse is not the identity: V² ∝ force
        assert not np.allclose(np.abs(v), np.abs(ctrl.inverse_dynamics(q, qd, 2 * qdd)) / 2)


def test_pid_holds_a_members_gravity():
    """PID with no feedback on a family member: its volts give the pitch torque m·g·d that gravity asks at θ."""
    from heli_mj.model.kernels import RigTwin

    p = _aero(Fp=0.0, Fy=0.0)
    ctrl = controllers.make_controller("pid", controllers.PIDGains(0, 0, 0, 0, 0, 0), nominal=p)
    ctrl.reset(1)
    q = np.array([[0.4, 0.0]])
    v = ctrl(0.0, q, np.zeros((1, 2)), q, np.zeros(2), np.zeros(2))
    assert np.all(np.abs(v) > 1.0)  # gravity's sin θ part asks for real thrust (the centre of mass sits below)
    acc = RigTwin(p).derivative(np.array([[0.4, 0.0, 0.0, 0.0, *v[0]]]), v)
    assert abs(acc[0, 1]) < 1e-9


def test_what_each_law_leaves_out_of_a_member():
    p = _aero()
    for name in controllers.NAMES:
        cls = controllers.get(name)
        if name == "lqr":
            assert "signed-square" in cls.refusal(p)
            with pytest.raises(GainError, match="lqr cannot run on this rig"):
                controllers.make_controller(name, nominal=p)
        else:
            assert cls.refusal(p) is None
            assert cls.nominal_gaps(p) == (
                "rotor lag (0.15 s)", "rotor inertia (spin-up and gyroscopic torques)", "Coulomb friction")
        assert cls.refusal(nominal_params()) is None and cls.nominal_gaps(nominal_params()) == ()
    lag_only = _aero(tau_y=0.0, Fy=0.0, spin_p=0.0, spin_y=0.0)
    assert controllers.get("fsmc").nominal_gaps(lag_only) == ("rotor lag (0.15 s)",)
