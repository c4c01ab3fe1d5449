"""The thesis' Euler–Lagrange model of the 2-DOF helicopter, batched.

Equations (3.12)–(3.13) with the errata applied (``docs/errata.md``)::

    (Jp + m·l²)·θ̈       = τθ − Bp·θ̇ − m·g·l·cos θ − m·l²·sin θ·cos θ·φ̇² − dθ
    (Jy + m·l²·cos²θ)·φ̈ = τφ − By·φ̇ + 2·m·l²·sin θ·cos θ·θ̇·φ̇        − dφ

with ``[τθ, τφ] = G(θ)·[Vp, Vy]``, ``G = [[Kpp, Kpy], [c·Kyp, c·Kyy]]`` where
``c = cos θ`` when ``yaw_projection`` is on (the tilted rotors of the thrust
MJCF) and ``c = 1`` otherwise (the thesis model). State ``x = [θ, θ̇, φ, φ̇]``
(rad, rad/s), volts ``[Vp, Vy]``, disturbance ``d = [dθ, dφ]`` (N·m) entering
with a minus sign as in eq. (3.12). Volts are clipped to ``±V_max`` as
MuJoCo's ``ctrlrange`` does.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Sequence

import numpy as np

from heli_mj.arrays import batch_array
from heli_mj.errors import InputError
from heli_mj.params import HeliParams


class AnalyticModel:
    """Batched analytic model over N environments.

    Args:
      params: one record shared by every environment, or a sequence of N
        records (per-environment plants; the batch must then have N rows).
      yaw_projection: scale the yaw-axis input torque by ``cos θ``.

    Attributes:
      params: the record or the tuple of records.
      yaw_projection: whether the ``cos θ`` projection is on.
    """

    def __init__(self, params: HeliParams | Sequence[HeliParams], yaw_projection: bool = False) -> None:
        self.yaw_projection = bool(yaw_projection)
        if isinstance(params, HeliParams):
            self.params = params
            self.n_params = None
            p = params
        else:
            self.params = tuple(params)
            if not self.params or not all(isinstance(q, HeliParams) for q in self.params):
                raise InputError("params must be a HeliParams or a non-empty sequence of them")
            self.n_params = len(self.params)
            names = HeliParams.__dataclass_fields__
            p = SimpleNamespace(**{k: np.array([getattr(q, k) for q in self.params]) for k in names})
            p.input_matrix = np.stack([q.input_matrix for q in self.params])
            p.v_max = np.stack([q.v_max for q in self.params])
        self._p = p
        self._ml2 = p.m * p.l_cm**2
        self._mgl = p.m * p.g * p.l_cm

    def _check_n(self, n: int) -> None:
        if self.n_params is not None and n != self.n_params:
            raise InputError(f"this model has {self.n_params} parameter records; got a batch of {n}")

    # -------------------------------------------------------------- terms
    def mass_matrix(self, theta: np.ndarray) -> np.ndarray:
        """``M(θ)``, shape ``(N, 2, 2)``, rows/cols ``[pitch, yaw]``, kg·m²."""
        c = np.cos(np.asarray(theta, dtype=float))
        out = np.zeros(c.shape + (2, 2))
        out[..., 0, 0] = self._p.Jp + self._ml2
        out[..., 1, 1] = self._p.Jy + self._ml2 * c**2
        return out

    def bias(self, x: np.ndarray) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques ``h`` with ``M·q̈ = τ − h − B·q̇ − d``.

        Same sign convention as MuJoCo's ``qfrc_bias``. Shape ``(N, 2)``, N·m.
        """
        th, thd, phd = x[:, 0], x[:, 1], x[:, 3]
        s, c = np.sin(th), np.cos(th)
        h = np.empty((x.shape[0], 2))
        h[:, 0] = self._mgl * c + self._ml2 * s * c * phd**2
        h[:, 1] = -2.0 * self._ml2 * s * c * thd * phd
        return h

    def input_matrix(self, theta: np.ndarray) -> np.ndarray:
        """``G(θ)``: joint torques per volt, shape ``(N, 2, 2)``, N·m/V."""
        theta = np.asarray(theta, dtype=float)
        g = np.broadcast_to(self._p.input_matrix, theta.shape + (2, 2)).copy()
        if self.yaw_projection:
            g[..., 1, :] *= np.cos(theta)[..., None]
        return g

    def clip(self, volts: np.ndarray) -> np.ndarray:
        """Volts clipped to the actuator limits."""
        vmax = self._p.v_max
        return np.clip(volts, -vmax, vmax)

    # ----------------------------------------------------------- dynamics
    # Each method checks its arguments and clips the volts to the limits; with
    # ``check=False`` it trusts them (C-contiguous float64 ``(N, 4)``/``(N, 2)``
    # arrays, finite, volts already within the limits) and skips both, for hot loops.
    def accel(self, x, volts, disturbance=None, *, check: bool = True) -> np.ndarray:
        """``[θ̈, φ̈]`` for states ``(N, 4)``, volts ``(N, 2)``, disturbance ``(N, 2)`` (N·m)."""
        if check:
            x, volts, disturbance = self._checked(x, volts, disturbance)
        elif disturbance is None:
            disturbance = np.zeros_like(volts)
        p = self._p
        th = x[:, 0]
        c = np.cos(th)
        # element-wise, not a matmul: BLAS kernels change with N and would make
        # results depend on the batch size in the last bits
        tau = np.empty_like(volts)
        tau[:, 0] = p.Kpp * volts[:, 0] + p.Kpy * volts[:, 1]
        tau[:, 1] = p.Kyp * volts[:, 0] + p.Kyy * volts[:, 1]
        if self.yaw_projection:
            tau[:, 1] *= c
        rhs = tau - self.bias(x) - disturbance
        rhs[:, 0] -= p.Bp * x[:, 1]
        rhs[:, 1] -= p.By * x[:, 3]
        out = np.empty_like(rhs)
        out[:, 0] = rhs[:, 0] / (p.Jp + self._ml2)
        out[:, 1] = rhs[:, 1] / (p.Jy + self._ml2 * c**2)
        return out

    def derivative(self, x, volts, disturbance=None, *, check: bool = True) -> np.ndarray:
        """``ẋ`` for the state ``[θ, θ̇, φ, φ̇]``, shape ``(N, 4)``."""
        if check:
            x, volts, disturbance = self._checked(x, volts, disturbance)
        acc = self.accel(x, volts, disturbance, check=False)
        dx = np.empty_like(x)
        dx[:, 0] = x[:, 1]
        dx[:, 1] = acc[:, 0]
        dx[:, 2] = x[:, 3]
        dx[:, 3] = acc[:, 1]
        return dx

    def step(self, x, volts, disturbance, dt: float, *, check: bool = True) -> np.ndarray:
        """One classic RK4 step of length ``dt`` (s) with volts and disturbance held."""
        if check:
            x, volts, disturbance = self._checked(x, volts, disturbance)
        elif disturbance is None:
            disturbance = np.zeros_like(volts)
        dt = float(dt)

        def f(y):
            return self.derivative(y, volts, disturbance, check=False)

        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _checked(self, x, volts, disturbance):
        x = batch_array("state", x, 4)
        n = x.shape[0]
        self._check_n(n)
        v = self.clip(batch_array("volts", volts, 2, n))
        d = np.zeros((n, 2)) if disturbance is None else batch_array("disturbance", disturbance, 2, n)
        return x, v, d
