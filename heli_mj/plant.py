"""Batched MuJoCo plant: N helicopters stepped together by ``mujoco.batch``.

State is exposed as ``(N, 4)`` arrays ``[θ, θ̇, φ, φ̇]`` assembled by joint
name; volts ``(N, 2)`` ``[Vp, Vy]`` go to the actuators ``Vp``/``Vy``;
disturbance torques ``(N, 2)`` ``[dθ, dφ]`` enter through ``qfrc_applied``
with the thesis' minus sign (eq. 3.12), exactly as in :class:`AnalyticModel`.
"""

from __future__ import annotations

from typing import Sequence

import mujoco
import mujoco.batch
import numpy as np

from heli_mj._checks import batch_array
from heli_mj.errors import InputError
from heli_mj.mjcf import Mode, load_model
from heli_mj.params import HeliParams, model_ids, param_writes


class MujocoPlant:
    """N simulations of the helicopter MJCF.

    Args:
      n_envs: number of environments N (>= 1).
      mode: ``"thrust"`` or ``"ideal"`` (see :func:`heli_mj.mjcf.load_model`).
      params: None (the MJCF's own Table 5-1 values), one record for all
        environments, or a sequence of N records (per-environment plants).
      motor_tau: first-order motor lag, s, or None.
      timestep: physics step, s, or None for the MJCF's (1 ms).
      nthread: threads of the batch (0: all CPUs). Results do not depend on it.
      path: an MJCF file other than ``heli2dof.xml`` (same named elements).
      payload_mass, payload_position: a point mass on the beam (see :func:`load_model`).

    Attributes:
      model: the compiled template model.
      params: the per-environment parameters, a tuple of N records.
    """

    def __init__(
        self,
        n_envs: int,
        mode: Mode = "thrust",
        *,
        params: HeliParams | Sequence[HeliParams] | None = None,
        motor_tau: float | None = None,
        timestep: float | None = None,
        nthread: int = 1,
        path: str | None = None,
        payload_mass: float = 0.0,
        payload_position: float | None = None,
    ) -> None:
        if not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise InputError(f"n_envs must be a positive integer, got {n_envs!r}")
        self.n = int(n_envs)
        self.mode = mode
        self.model = load_model(
            mode,
            path=path,
            motor_tau=motor_tau,
            timestep=timestep,
            payload_mass=payload_mass,
            payload_position=payload_position,
        )
        self.dt = float(self.model.opt.timestep)
        nominal = HeliParams.from_model(self.model)
        if params is None:
            per_env: tuple[HeliParams, ...] = (nominal,) * self.n
        elif isinstance(params, HeliParams):
            per_env = (params,) * self.n
        else:
            per_env = tuple(params)
            if len(per_env) != self.n or not all(isinstance(p, HeliParams) for p in per_env):
                raise InputError(f"params must be one HeliParams or a sequence of {self.n}, got {len(per_env)}")
        self.params = per_env
        self.batch = mujoco.batch.Batch(self.model, nsim=self.n, nthread=nthread)
        if any(p != nominal for p in per_env):
            self._expand_params(per_env, nominal)
        ids = model_ids(self.model)
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._qfrc = self.batch.bind("qfrc_applied")
        self._time = self.batch.bind("time")
        self._iq = np.array([ids["pitch_qpos"], ids["yaw_qpos"]])
        self._iv = np.array([ids["pitch_dof"], ids["yaw_dof"]])
        self._act = np.array([ids["Vp"], ids["Vy"]])
        self.reset()

    def _expand_params(self, per_env: Sequence[HeliParams], nominal: HeliParams) -> None:
        # environments with the file's own parameters keep its compiled values bit for bit
        for i, p in enumerate(per_env):
            if p == nominal:
                continue
            for field, index, value in list(param_writes(self.model, p)):
                self.batch.expand(field)[(i,) + index] = value
        self.batch.set_const()

    # ----------------------------------------------------------- state
    @property
    def state(self) -> np.ndarray:
        """Copy of the state ``[θ, θ̇, φ, φ̇]``, shape ``(N, 4)``."""
        x = np.empty((self.n, 4))
        x[:, 0::2] = self._qpos[:, self._iq]
        x[:, 1::2] = self._qvel[:, self._iv]
        return x

    @property
    def time(self) -> np.ndarray:
        """Simulation time of each environment, s, shape ``(N,)``."""
        return np.array(self._time).reshape(self.n)

    def reset(self, x0: np.ndarray | None = None) -> np.ndarray:
        """Reset time, controls and actuator states; set the state (default zeros)."""
        self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        x0 = np.zeros((self.n, 4)) if x0 is None else batch_array("x0", np.atleast_2d(x0), 4)
        if x0.shape[0] == 1 and self.n > 1:
            x0 = np.repeat(x0, self.n, axis=0)
        if x0.shape[0] != self.n:
            raise InputError(f"x0 must have shape ({self.n}, 4) or (4,), got {x0.shape}")
        self._qpos[:, self._iq] = x0[:, 0::2]
        self._qvel[:, self._iv] = x0[:, 1::2]
        return self.state

    def step(
        self,
        volts: np.ndarray,
        disturbance: np.ndarray | None = None,
        nstep: int = 1,
        active: np.ndarray | None = None,
    ) -> np.ndarray:
        """Hold ``volts`` (and ``disturbance``) for ``nstep`` physics steps; return the state.

        ``active`` ``(N,)`` bool steps only those environments (the others keep their state).
        """
        v = batch_array("volts", volts, 2, self.n)
        self._ctrl[:, self._act] = v
        if disturbance is None:
            self._qfrc[:] = 0.0
        else:
            self._qfrc[:, self._iv] = -batch_array("disturbance", disturbance, 2, self.n)
        ids = None if active is None else np.flatnonzero(active)
        self.batch.step(ids=ids, nstep=int(nstep))
        return self.state

    @property
    def warning_count(self) -> np.ndarray:
        """MuJoCo warnings raised so far per environment, shape ``(N,)``.

        MuJoCo resets an environment whose state becomes NaN/inf/huge and counts a
        warning: a rising count means that environment diverged.
        """
        return self.batch.warning[:, :, 1].sum(axis=1)

    def get_model(self, env: int) -> mujoco.MjModel:
        """Environment ``env``'s model (with its own parameters), for rendering or analysis."""
        return self.batch.get_model(env)
