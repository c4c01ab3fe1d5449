"""The fused compiled loop: the runner's numbers on the analytic plants, and a twin of the thrust plant."""

import numpy as np
import pytest
from helpers import write_scenario

import heli_mj
from heli_mj import controllers, runner, twin
from heli_mj.errors import InputError


@pytest.fixture(scope="module")
def windy(tmp_path_factory):
    return heli_mj.load_scenario(write_scenario(tmp_path_factory.mktemp("tw"), base="thesis_sine_wind", duration=1.5))


def _gains(name, n):
    cls = controllers.get(name)
    d = cls.default_gains().to_vector()
    return [cls.Gains.from_vector(d * f) for f in np.random.default_rng(3).uniform(0.3, 2.0, (n, d.size))]


@pytest.mark.parametrize("plant", ["analytic", "analytic-thrust"])
@pytest.mark.parametrize("name", controllers.NAMES)
def test_fused_loop_equals_the_runner_bit_for_bit(windy, plant, name):
    setup = heli_mj.resolve(windy, plant=plant)
    gains = _gains(name, 4)
    full = runner.run(
        setup, heli_mj.make_controller(name, gains, scenario=setup), n=4, cost="itae", chatter_weight=1e-3
    )
    tw = twin.evaluate(setup, heli_mj.make_controller(name, gains, scenario=setup), 4, cost="itae", chatter_weight=1e-3)
    np.testing.assert_array_equal(tw.failed, full.failed)
    np.testing.assert_array_equal(tw.cost[~tw.failed], full.cost[~full.failed])
    bound = np.where(full.failed, np.inf, full.cost * np.array([0.5, 2.0, 0.8, 1.0]))
    part = runner.run(setup, heli_mj.make_controller(name, gains, scenario=setup), n=4, cost="itae",
                      chatter_weight=1e-3, bound=bound, metrics=False)  # fmt: skip
    tw = twin.evaluate(setup, heli_mj.make_controller(name, gains, scenario=setup), 4, cost="itae",
                       chatter_weight=1e-3, bound=bound)  # fmt: skip
    np.testing.assert_array_equal(tw.stopped, part.stopped)
    np.testing.assert_array_equal(tw.cost, part.cost)
    assert tw.env_steps == part.env_steps


@pytest.mark.parametrize("name", ["sta", "fsmc"])
def test_twin_tracks_the_thrust_plant_in_closed_loop(name):
    """Table 5-3 / 5-5 gains on thesis_sine: the twin's IAE and MuJoCo thrust's agree to 1e-9 relative."""
    mujoco_iae = runner.run(heli_mj.resolve("thesis_sine"), heli_mj.make_controller(name), cost="iae").cost[0]
    setup = heli_mj.resolve("thesis_sine", plant="analytic-thrust")
    twin_iae = twin.evaluate(setup, heli_mj.make_controller(name, scenario=setup), 1, cost="iae").cost[0]
    assert abs(twin_iae - mujoco_iae) <= 1e-9 * mujoco_iae, (twin_iae, mujoco_iae)


def test_fused_loop_refuses_what_it_cannot_run():
    setup = heli_mj.resolve("thesis_sine")  # a MuJoCo plant
    with pytest.raises(InputError, match="analytic plant"):
        twin.evaluate(setup, heli_mj.make_controller("fsmc"), 1, cost="iae")
