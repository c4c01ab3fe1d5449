import numpy as np
import pytest
from scipy.integrate import solve_ivp

from heli_mj import AnalyticModel, InputError


def test_shapes_and_bad_input(params):
    am = AnalyticModel(params)
    x = np.zeros((3, 4))
    assert am.accel(x, np.zeros((3, 2))).shape == (3, 2)
    assert am.step(x, np.zeros((3, 2)), None, 1e-3).shape == (3, 4)
    with pytest.raises(InputError, match=r"state must have shape \(N, 4\)"):
        am.accel(np.zeros(4), np.zeros((1, 2)))
    with pytest.raises(InputError, match=r"volts must have shape \(3, 2\)"):
        am.accel(x, np.zeros((2, 2)))
    with pytest.raises(InputError, match="non-finite value at row 1"):
        am.accel(x, np.array([[0, 0], [np.nan, 0], [0, 0]]))


def test_equilibrium_and_gravity(params):
    am = AnalyticModel(params)
    # at rest and level, gravity pulls the nose down with m·g·l / (Jp + m·l²)
    acc = am.accel(np.zeros((1, 4)), np.zeros((1, 2)))
    np.testing.assert_allclose(acc[0, 0], -params.m * params.g * params.l_cm / (params.Jp + params.m * params.l_cm**2))
    # hanging straight down with no input is an equilibrium
    acc = am.accel(np.array([[-np.pi / 2, 0, 0.3, 0]]), np.zeros((1, 2)))
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)


def test_volts_are_clipped_to_limits(params):
    am = AnalyticModel(params)
    x = np.zeros((1, 4))
    np.testing.assert_array_equal(am.accel(x, [[100.0, -100.0]]), am.accel(x, [[params.Vp_max, -params.Vy_max]]))


def test_yaw_projection_scales_yaw_torque(params):
    x = np.array([[0.7, 0, 0, 0]])
    v = np.array([[0.0, 10.0]])
    a_on = AnalyticModel(params, yaw_projection=True).accel(x, v)
    a_off = AnalyticModel(params, yaw_projection=False).accel(x, v)
    np.testing.assert_allclose(a_on[0, 1], np.cos(0.7) * a_off[0, 1], rtol=1e-12)
    np.testing.assert_allclose(a_on[0, 0], a_off[0, 0], rtol=1e-12)


def test_disturbance_enters_with_minus_sign(params):
    am = AnalyticModel(params)
    x = np.zeros((1, 4))
    d = np.array([[1.0, 0.5]])
    diff = am.accel(x, np.zeros((1, 2)), d) - am.accel(x, np.zeros((1, 2)))
    m = am.mass_matrix(np.zeros(1))[0]
    np.testing.assert_allclose(diff[0], -d[0] / np.diag(m), rtol=1e-12)


def test_energy_balance_without_input_or_damping(params):
    """With B = 0 and no input the Lagrangian energy is conserved (checks the Coriolis terms)."""
    p = params.replace(Bp=0.0, By=0.0)
    am = AnalyticModel(p)
    x = np.array([[0.4, 1.0, 0.0, 2.0]])

    def energy(x):
        m = am.mass_matrix(x[:, 0])
        return 0.5 * (m[:, 0, 0] * x[:, 1] ** 2 + m[:, 1, 1] * x[:, 3] ** 2) + p.m * p.g * p.l_cm * np.sin(x[:, 0])

    e0 = energy(x)
    for _ in range(2000):
        x = am.step(x, np.zeros((1, 2)), None, 1e-3)
    np.testing.assert_allclose(energy(x), e0, rtol=1e-9)


def test_rk4_converges_at_order_four(params):
    am = AnalyticModel(params, yaw_projection=True)
    x0 = np.array([[0.3, -0.2, 0.5, 0.4]])
    v, d = np.array([[14.0, 6.0]]), np.array([[0.5, -0.3]])
    ref = solve_ivp(
        lambda _t, y: am.derivative(y[None], v, d)[0], (0, 1.0), x0[0], method="DOP853", rtol=1e-13, atol=1e-14
    ).y[:, -1]
    errs = []
    for dt in (0.01, 0.005, 0.0025):
        x = x0
        for _ in range(int(round(1.0 / dt))):
            x = am.step(x, v, d, dt)
        errs.append(np.abs(x[0] - ref).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.5) & (orders < 4.5)), orders
