import numpy as np
import pytest

from heli_mj import AnalyticModel, InputError, MujocoPlant


def _drive(plant, x0, steps=500, seed=0):
    rng = np.random.default_rng(seed)
    plant.reset(x0)
    for _ in range(steps):
        v = rng.uniform([-25, -15], [25, 15], size=(plant.n, 2))
        d = rng.normal(size=(plant.n, 2))
        plant.step(v, d)
    return plant.state


def test_batch_equals_single_runs():
    rng = np.random.default_rng(1)
    x0 = rng.uniform(-0.5, 0.5, size=(4, 4))
    batch = MujocoPlant(4, "thrust", nthread=2)
    rng_v = np.random.default_rng(0)
    volts = rng_v.uniform([-25, -15], [25, 15], size=(300, 4, 2))
    batch.reset(x0)
    for v in volts:
        batch.step(v)
    for i in range(4):
        single = MujocoPlant(1, "thrust")
        single.reset(x0[i : i + 1])
        for v in volts:
            single.step(v[i : i + 1])
        np.testing.assert_array_equal(single.state[0], batch.state[i])


def test_per_environment_parameters(params):
    heavy = params.replace(m=1.8, Bp=0.5, Kyp=0.03)
    plant = MujocoPlant(2, "ideal", params=[params, heavy])
    x0 = np.array([[0.2, 0, 0.1, 0]] * 2)
    volts = np.array([[12.0, 5.0]] * 2)
    plant.reset(x0)
    models = [AnalyticModel(params), AnalyticModel(heavy)]
    xa = [x0[:1], x0[1:]]
    for _ in range(1000):
        plant.step(volts)
        xa = [m.step(x, volts[:1], None, plant.dt) for m, x in zip(models, xa)]
    np.testing.assert_allclose(plant.state, np.vstack(xa), atol=1e-10)
    assert abs(plant.state[0, 0] - plant.state[1, 0]) > 1e-2


def test_disturbance_sign_matches_analytic(params):
    plant = MujocoPlant(1, "ideal")
    am = AnalyticModel(params)
    d = np.array([[0.8, -0.4]])
    plant.reset()
    x = np.zeros((1, 4))
    for _ in range(200):
        plant.step(np.zeros((1, 2)), d)
        x = am.step(x, np.zeros((1, 2)), d, plant.dt)
    np.testing.assert_allclose(plant.state, x, atol=1e-12)


def test_state_by_name_and_time():
    plant = MujocoPlant(2, "thrust")
    x0 = np.array([[0.1, 0.2, 0.3, 0.4], [0.5, 0.6, 0.7, 0.8]])
    np.testing.assert_array_equal(plant.reset(x0), x0)
    assert plant.batch.joint("pitch").qpos[1, 0] == 0.5
    assert plant.batch.joint("yaw").qvel[0, 0] == 0.4
    plant.step(np.zeros((2, 2)), nstep=10)
    np.testing.assert_allclose(plant.time, 10 * plant.dt)


def test_bad_input():
    plant = MujocoPlant(2)
    with pytest.raises(InputError, match=r"volts must have shape \(2, 2\)"):
        plant.step(np.zeros((3, 2)))
    with pytest.raises(InputError, match="non-finite"):
        plant.step(np.array([[np.inf, 0], [0, 0]]))
    with pytest.raises(InputError, match="n_envs"):
        MujocoPlant(0)


def test_divergence_is_counted(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo's default warning handler appends to ./MUJOCO_LOG.TXT
    plant = MujocoPlant(2)
    plant.reset(np.array([[0, 0, 0, 0], [0, 1e200, 0, 0]]))
    plant.step(np.zeros((2, 2)))
    assert plant.warning_count[0] == 0 and plant.warning_count[1] > 0


@pytest.mark.parametrize("n, nthread", [(1, 1), (4, 1), (4, 2)])  # (4, 1): the next environments reuse its MjData
def test_mujoco_warnings_are_counted_not_printed_or_logged(tmp_path, monkeypatch, n, nthread):
    """A run whose MuJoCo state blows up: that environment is diverged, nothing is printed or written to the cwd."""
    import subprocess
    import sys

    code = (
        "import numpy as np, heli_mj\n"
        "sc = heli_mj.load_scenario('thesis_sine').replace(duration=0.2)\n"
        f"x0 = np.zeros(({n}, 4)); x0[0, 1] = 1e11  # beyond MuJoCo's largest value: it warns and resets\n"
        f"r = heli_mj.run(sc, heli_mj.make_controller('pid', scenario=sc), n={n}, nthread={nthread}, x0=x0)\n"
        "print([s.value for s in r.status], r.fail_reason[0])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    statuses, _, reason = out.stdout.strip().partition("] ")
    assert statuses.startswith("['diverged'") and statuses.count("'ok'") == n - 1
    assert reason == "MuJoCo reported an unstable simulation"
    assert out.stderr == "" and list(tmp_path.iterdir()) == []  # no warning text, no MUJOCO_LOG.TXT


def test_quiet_blocks_overlapping_across_threads_keep_the_handler_until_the_last_closes():
    """Two runs on two threads: the first to finish must not restore MuJoCo's printing handler under the other."""
    import threading

    from heli_mj import mjlog

    if mjlog._SLOT is None:
        pytest.skip("MuJoCo's warning slot is not reachable here")
    before = mjlog._SLOT.value
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    seen = {}

    def a():
        with mjlog.quiet():
            a_in.set()
            b_in.wait()
        a_out.set()

    def b():
        a_in.wait()
        with mjlog.quiet():
            b_in.set()
            a_out.wait()
            seen["after a left"] = mjlog._SLOT.value

    threads = [threading.Thread(target=f) for f in (a, b)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert seen["after a left"] == mjlog._ignore.address
    assert mjlog._SLOT.value == before
