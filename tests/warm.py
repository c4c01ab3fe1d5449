"""Compile numba's kernels into its on-disk cache before the test workers start (``make test``).

On a fresh clone every pytest-xdist worker would otherwise compile the same kernels at the same time (the
fused loop alone takes about 20 s of a core). ``python tests/warm.py loop`` and ``python tests/warm.py fit``
compile disjoint sets, so the Makefile runs the two side by side. What they compute is thrown away. A kernel
that fails to build, or any other error here, fails loudly: the traceback, exit 1, and ``make test`` stops
before the suite (a test that met it would only say so later, once per worker).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

LOGS = Path(__file__).parent / "data" / "logs"


def loop() -> None:
    """The fused closed loop, every controller, on both rig members."""
    from heli_mj import controllers
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sim import runner
    from heli_mj.sim.scenario import resolve

    for scenario, mjcf in (("thesis_sine", None), ("aero_sine", rig_mjcf("aero"))):
        base = resolve(scenario, mjcf=mjcf)
        setup = resolve(base.scenario.replace(duration=0.05), mjcf=mjcf)
        rng = np.random.default_rng(0)
        q, qd, ref, ref_d, ref_dd = rng.uniform(-0.1, 0.1, (5, 4, 2))
        for name in controllers.NAMES:
            if controllers.get(name).refusal(setup.nominal):  # a law that cannot run on this rig (lqr on the Aero)
                continue
            ctrl = controllers.make_controller(name, scenario=setup)
            runner.run(setup, ctrl)
            ctrl.reset(4)
            ctrl(0.0, q, qd, ref, ref_d, ref_dd)  # the law's batch kernel, outside the fused loop
        if mjcf is None:
            runner.run(setup, controllers.make_controller("pid", scenario=setup), plant="analytic")
    from heli_mj.apps.gym_env import Heli2DOFEnv

    env = Heli2DOFEnv()
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    env.close()


def fit() -> None:
    """Identification on the thesis rig and on the Aero's family member, and ``predict``."""
    from heli_mj.model.kernels import RigTwin
    from heli_mj.model.mjcf import load_rig, rig_mjcf
    from heli_mj.model.params import rig_params
    from heli_mj.sysid.identify import identify
    from heli_mj.sysid.logs import RigLog
    from heli_mj.sysid.member import identify_member, predict_twin
    from heli_mj.sysid.predict import predict

    identify([LOGS / "quarc_tofile.mat"], max_iter=1)
    p = rig_params(load_rig(rig_mjcf("aero")))
    n, period = 1500, 0.002
    v = np.repeat(np.random.default_rng(0).uniform(-18, 18, (n // 200 + 1, 2)), 200, axis=0)[:n]
    at_rest = RigLog("warm", "csv", np.arange(n) * period, v, np.zeros((n, 2)))
    angles = predict_twin(at_rest, p)["free_run"]  # the twin's own response to these volts, in one compiled call
    RigTwin(p).derivative(np.zeros((2, 6)), np.zeros((2, 2)), t=0.0)
    log = RigLog("warm", "csv", at_rest.t, v, angles)
    identify_member([log], rig_mjcf("aero"), max_iter=1)
    predict([log], mjcf=rig_mjcf("aero"))


if __name__ == "__main__":
    {"loop": loop, "fit": fit}[sys.argv[1]]()  # an error: its traceback and exit 1
