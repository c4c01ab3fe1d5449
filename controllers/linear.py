"""Linear baselines a user would pick instead of sliding modes: PID and LQR."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Sequence

import numba
import numpy as np

from heli_mj.controllers.base import (
    NOM_MGL,
    NOM_MGZ,
    NOM_VP,
    NOM_VY,
    Controller,
    GainError,
    Gains,
    inverse_dynamics_env,
    level_input_matrix,
    rotor_volts,
)
from heli_mj.errors import InputError
from heli_mj.jit import KERNEL
from heli_mj.model.analytic import clip_volts
from heli_mj.model.params import SIGNED_SQUARE, RigParams


@numba.njit(cache=True, inline="always")
def _pid_axis(a, i, g, e, e_dot, kp, ki, kd, limit, integral, dt, sig):
    """Axis ``a`` of environment ``i``: the PID torque before gravity; updates the clamped integral."""
    j = i if integral.shape[0] > 1 else 0
    x = integral[j, a] + e * dt
    lim = limit[g, a]
    if x < -lim:
        x = -lim
    elif x > lim:
        x = lim
    integral[j, a] = x
    sig[0, i, a] = x
    return -kp[g, a] * e - ki[g, a] * x - kd[g, a] * e_dot


@numba.njit(cache=True, inline="always")
def pid_env(i, r, q0, q1, qd0, qd1, cq, qr, qrd, kp, ki, kd, limit, k_inv, integral, nom, dt, sig):
    """One PID tick of environment ``i``: ``τ = −Kp·e − Ki·∫e − Kd·ė`` (+ gravity on pitch), the rotor forces
    ``F = K⁻¹·τ``, the volts from the nominal thrust maps (:func:`~heli_mj.controllers.base.rotor_volts`; a
    linear map's ``K`` is per volt, so ``V = F``), clipped.

    ``cq = cos q0`` (the caller's: the closed loop shares it with the plant).
    The integral is clamped to ``±limit`` (anti-windup) and written to
    ``sig[0, i]``; the reference is row ``r``; gains ``(G, 2)``, G = 1 or one
    row per environment.
    """
    g = i if kp.shape[0] > 1 else 0
    tau0 = _pid_axis(0, i, g, q0 - qr[r, 0], qd0 - qrd[r, 0], kp, ki, kd, limit, integral, dt, sig)
    tau1 = _pid_axis(1, i, g, q1 - qr[r, 1], qd1 - qrd[r, 1], kp, ki, kd, limit, integral, dt, sig)
    tau0 = tau0 + nom[NOM_MGL] * cq
    if nom[NOM_MGZ] != 0.0:  # a centre of mass off the beam axis: gravity's sin θ part
        tau0 = tau0 - nom[NOM_MGZ] * math.sin(q0)
    v0, v1 = rotor_volts(k_inv[0, 0] * tau0 + k_inv[0, 1] * tau1, k_inv[1, 0] * tau0 + k_inv[1, 1] * tau1, nom)
    return clip_volts(v0, nom[NOM_VP]), clip_volts(v1, nom[NOM_VY])


@numba.njit(**KERNEL)
def _pid_kernel(q, qd, qr, qrd, kp, ki, kd, limit, k_inv, integral, nom, dt, out, sig, active):
    """One PID tick (:func:`pid_env`) for N environments; references ``(1, 2)`` or ``(N, 2)``.

    Environments with ``active[i]`` False are skipped (as in the sliding-mode kernel).
    """
    r_all = qr.shape[0] > 1
    for i in range(q.shape[0]):
        if active[i]:
            out[i, 0], out[i, 1] = pid_env(i, i if r_all else 0, q[i, 0], q[i, 1], qd[i, 0], qd[i, 1],
                                           math.cos(q[i, 0]), qr, qrd, kp, ki, kd, limit, k_inv, integral, nom, dt,
                                           sig)  # fmt: skip


@numba.njit(cache=True, inline="always")
def lqr_env(i, r, q0, q1, qd0, qd1, qr, qrd, qrdd, feedback, integral, nom, dt, sig):
    """One LQR tick of environment ``i``: ``V = V_ff − K·z``, ``z = [e_θ, ė_θ, e_φ, ė_φ, ∫e_θ, ∫e_φ]``, clipped.

    ``V_ff`` is the nominal inverse dynamics along the reference (row ``r``);
    ``feedback`` ``(G, 2, 6)``; the integrals go to ``sig[0, i]``.
    """
    g = i if feedback.shape[0] > 1 else 0
    j = i if integral.shape[0] > 1 else 0
    z0 = q0 - qr[r, 0]
    z1 = qd0 - qrd[r, 0]
    integral[j, 0] = integral[j, 0] + z0 * dt
    z4 = integral[j, 0]
    sig[0, i, 0] = z4
    z2 = q1 - qr[r, 1]
    z3 = qd1 - qrd[r, 1]
    integral[j, 1] = integral[j, 1] + z2 * dt
    z5 = integral[j, 1]
    sig[0, i, 1] = z5
    ff0, ff1 = inverse_dynamics_env(qr[r, 0], qr[r, 1], qrd[r, 0], qrd[r, 1], qrdd[r, 0], qrdd[r, 1], nom)
    f = feedback
    fb0 = f[g, 0, 0] * z0 + f[g, 0, 1] * z1 + f[g, 0, 2] * z2 + f[g, 0, 3] * z3 + f[g, 0, 4] * z4 + f[g, 0, 5] * z5
    fb1 = f[g, 1, 0] * z0 + f[g, 1, 1] * z1 + f[g, 1, 2] * z2 + f[g, 1, 3] * z3 + f[g, 1, 4] * z4 + f[g, 1, 5] * z5
    return clip_volts(ff0 - fb0, nom[NOM_VP]), clip_volts(ff1 - fb1, nom[NOM_VY])


@numba.njit(**KERNEL)
def _lqr_kernel(q, qd, qr, qrd, qrdd, feedback, integral, nom, dt, out, sig, active):
    """One LQR tick (:func:`lqr_env`) for N environments; environments with ``active[i]`` False are skipped."""
    r_all = qr.shape[0] > 1
    for i in range(q.shape[0]):
        if active[i]:
            out[i, 0], out[i, 1] = lqr_env(i, i if r_all else 0, q[i, 0], q[i, 1], qd[i, 0], qd[i, 1], qr, qrd, qrdd,
                                           feedback, integral, nom, dt, sig)  # fmt: skip


@dataclass(frozen=True)
class PIDGains(Gains):
    """Gains of the per-axis PID, in joint-torque units.

    Attributes:
      Kp_theta, Kp_phi: proportional, N·m/rad.
      Ki_theta, Ki_phi: integral, N·m/(rad·s).
      Kd_theta, Kd_phi: derivative, N·m·s/rad.
    """

    Kp_theta: float
    Ki_theta: float
    Kd_theta: float
    Kp_phi: float
    Ki_phi: float
    Kd_phi: float


class PID(Controller):
    """PID per axis with gravity feed-forward and static decoupling.

    Law, per axis with ``e = q − q_d``: ``τ = −Kp·e − Ki·∫e dt − Kd·ė``, plus
    ``m·g·l·cos θ`` on pitch (the nominal gravity torque; a family member's
    ``m·g·d``), mapped to rotor forces by the constant nominal input matrix at
    level, ``F = K⁻¹·τ``, and to volts by the nominal thrust maps (linear: ``V = F``). The integral is clamped
    so that ``|Ki·∫e|`` never exceeds the torque of the axis' own motor at full
    voltage (anti-windup). Not in the thesis: a baseline.

    Gains :class:`PIDGains`; defaults the best IAE of a coarse grid
    (Kp_θ ∈ {10, 20, 40}, Ki_θ ∈ {20, 60, 150}, Kd ∈ {1.5, 3}, Kp_φ ∈ {8, 15, 30},
    Ki_φ ∈ {10, 40, 100}) on the thesis trajectory, nominal analytic plant, 15 s:
    Kp = (40, 15) N·m/rad, Ki = (150, 100) N·m/(rad·s), Kd = (1.5, 1.5) N·m·s/rad.
    """

    name = "pid"
    Gains = PIDGains
    tuning_bounds = ((0.0, 200.0),) * 6  # this project's choice
    signal_names = ("integral",)

    # on the Quanser Aero (--rig aero), whose rotors give about 0.035 N·m: PSO on aero_sine, the MuJoCo thrust
    # plant, IAE, rounded to 6 digits (`heli-mj tune --rig aero --controller pid --particles 20 --iters 40 --seed 0
    # --threads 2`, in these bounds)
    rig_gains = {"aero": (1.99706, 1.99415, 0.45057, 1.82418, 1.9985, 0.406629)}
    rig_tuning_bounds = {"aero": ((0.0, 2.0), (0.0, 2.0), (0.0, 0.5)) * 2}

    @classmethod
    def default_gains(cls) -> PIDGains:
        return PIDGains(40.0, 150.0, 1.5, 15.0, 100.0, 1.5)

    def _reset_state(self):
        self.integral = np.zeros((self.n, 2))
        k, f_max = level_input_matrix(self._nom)
        self._k_inv = np.linalg.inv(k)
        tau_max = np.abs(np.diag(k)) * f_max
        ki = self.gain_pair("Ki_theta", "Ki_phi")
        # |Ki·∫e| never above the axis' own motor torque at full voltage (no clamp where Ki = 0)
        self._limit = np.where(ki > 0, tau_max / np.where(ki > 0, ki, 1.0), np.inf)

    def law(self):
        kp = self.gain_pair("Kp_theta", "Kp_phi")
        ki = self.gain_pair("Ki_theta", "Ki_phi")
        kd = self.gain_pair("Kd_theta", "Kd_phi")
        return 1, (kp, ki, kd, self._limit, self._k_inv, self.integral, self._nom, self.dt)  # heli_mj.sim.loop.LAW_PID

    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out):
        kp = self.gain_pair("Kp_theta", "Kp_phi")
        ki = self.gain_pair("Ki_theta", "Ki_phi")
        kd = self.gain_pair("Kd_theta", "Kd_phi")
        _pid_kernel(
            q, q_dot, q_d, q_d_dot, kp, ki, kd, self._limit, self._k_inv, self.integral, self._nom, self.dt, out,
            self._sig, self._on,
        )  # fmt: skip


@dataclass(frozen=True)
class LQRGains(Gains):
    """LQR weights: ``Q = diag(q…)`` on ``[e_θ, ė_θ, e_φ, ė_φ, ∫e_θ, ∫e_φ]``, ``R = diag(r…)`` on volts.

    Attributes:
      q_theta, q_theta_dot, q_phi, q_phi_dot, q_int_theta, q_int_phi: state weights
        (units 1/rad², s²/rad², 1/(rad²·s²) for the integrals).
      r_Vp, r_Vy: input weights, 1/V² (> 0).
    """

    positive: ClassVar[tuple[str, ...]] = ("r_Vp", "r_Vy")
    q_theta: float
    q_theta_dot: float
    q_phi: float
    q_phi_dot: float
    q_int_theta: float
    q_int_phi: float
    r_Vp: float
    r_Vy: float


class LQR(Controller):
    """LQR with integral action on the linearisation about a trim pitch.

    The nominal model is linearised about ``θ = trim_pitch``, zero rates, at
    the trim voltages that hold it (:func:`heli_mj.model.linear.state_matrices`:
    MuJoCo's finite differences of the MJCF with the nominal parameters); the
    Riccati equation is solved with ``scipy.linalg.solve_continuous_are``.
    Law: ``V = V_ff − K·z``, ``z = [e_θ, ė_θ, e_φ, ė_φ, ∫e_θ, ∫e_φ]``, with the
    feed-forward ``V_ff`` the nominal inverse dynamics along the reference.
    Not in the thesis: a baseline. Gains :class:`LQRGains`; defaults
    ``Q = diag(400, 4, 200, 4, 2000, 500)``, ``R = diag(0.01, 0.01)``.

    Args:
      trim_pitch: linearisation pitch, rad (default 0).
    """

    name = "lqr"
    Gains = LQRGains
    tuning_bounds = ((0.0, 5000.0),) * 6 + ((1e-4, 1.0),) * 2  # this project's choice; R must stay > 0
    signal_names = ("integral",)

    def __init__(self, gains: LQRGains | Sequence[LQRGains] | None = None, *, trim_pitch: float = 0.0, **kw):
        super().__init__(gains, **kw)
        self.trim_pitch = float(trim_pitch)
        refused = self.refusal(self.nominal)
        if refused:
            raise GainError(refused)
        try:
            a, b = self.linearise(self.trim_pitch)
        except InputError as exc:  # a nominal model MuJoCo cannot evaluate (damping of 1e20, …)
            raise GainError(f"lqr: no gain for this nominal model: {exc}") from None
        self.A, self.B = a, b
        # augment with the integrals of the pitch and yaw errors
        aa = np.zeros((6, 6))
        aa[:4, :4] = a
        aa[4, 0] = aa[5, 2] = 1.0
        bb = np.zeros((6, 2))
        bb[:4] = b
        from scipy.linalg import solve_continuous_are  # scipy.linalg is slow to import: only here

        ks = []
        for row in self._G:
            q, r = np.diag(row[:6]), np.diag(row[6:])
            try:
                p = solve_continuous_are(aa, bb, q, r)
                k = np.linalg.solve(r, bb.T @ p)
            except (np.linalg.LinAlgError, ValueError) as exc:
                raise GainError(f"lqr: no gain for this nominal model and weights: the Riccati equation has no "
                                f"stabilising solution ({exc}); check the model's parameters") from None  # fmt: skip
            if not np.all(np.isfinite(k)):
                raise GainError("lqr: no gain for this nominal model and weights: the Riccati solution is not finite")
            ks.append(k)
        self.feedback = np.array(ks)  # (N or 1, 2, 6): V = V_ff − feedback·z

    @classmethod
    def refusal(cls, nominal) -> str | None:
        if not isinstance(nominal, RigParams):
            return None
        if SIGNED_SQUARE in (nominal.map_p, nominal.map_y):
            return ("lqr cannot run on this rig: its gain comes from a linearisation about a trim at rest, which "
                    "writes the thesis record, whose rotors are linear, into the MJCF (and a signed-square rotor's "
                    "thrust has no slope at rest: the linear model would have no input)")  # fmt: skip
        return "lqr takes the thesis rig's model for now: its linearisation writes the thesis record into the MJCF"

    @classmethod
    def default_gains(cls) -> LQRGains:
        return LQRGains(400.0, 4.0, 200.0, 4.0, 2000.0, 500.0, 0.01, 0.01)

    def linearise(self, theta0: float) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` of the nominal model about ``[θ0, 0, 0, 0]`` at trim volts.

        :func:`heli_mj.model.linear.state_matrices`: the MJCF with the nominal
        parameters written in (``thrust`` mode with the yaw projection, else
        ``ideal``, the thesis model), linearised by MuJoCo.
        """
        from heli_mj.model.linear import state_matrices

        x0 = np.array([[theta0, 0.0, 0.0, 0.0]])
        v0 = self.inverse_dynamics(x0[:, 0::2], x0[:, 1::2], np.zeros((1, 2)))[0]
        mode = "thrust" if self.yaw_projection else "ideal"
        return state_matrices(mode, x0=x0[0], u0=v0, params=self.nominal)

    def _reset_state(self):
        self.integral = np.zeros((self.n, 2))

    def law(self):
        return 2, (self.feedback, self.integral, self._nom, self.dt)  # heli_mj.sim.loop.LAW_LQR

    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out):
        _lqr_kernel(
            q, q_dot, q_d, q_d_dot, q_d_ddot, self.feedback, self.integral, self._nom, self.dt, out, self._sig, self._on
        )
