"""The two-rotor gimballed-beam family: its members, their parameters read from the MJCF, and its analytic twin.

Every member is an MJCF with the element names of ``mjcf/heli2dof.xml``
(joints ``yaw`` then ``pitch``, bodies ``yaw_frame`` and ``beam``, sites
``pitch_rotor`` and ``yaw_rotor``, actuators ``Vp`` and ``Vy``); :data:`RIGS`
names the shipped ones (``thesis``: ``heli2dof.xml``; ``aero``: the Quanser
Aero, ``aero.xml``, derived in ``mjcf/README.md``). The family's equations of
motion, with ``c = cos θ``, ``s = sin θ``, the centre of mass at ``(lx, lz)``
in the beam frame (x along the beam, z its normal), ``d = lx·c − lz·s`` its
horizontal arm and ``h = lx·s + lz·c`` its height::

    Mpp·θ̈           = τθ − Bp·θ̇ − m·g·d − q·φ̇²  + fθ
    (Jy + Jc·c² + m·d²)·φ̈ = τφ − By·φ̇ + 2·q·θ̇·φ̇  + fφ,     q = Jc·s·c + m·d·h

where ``Mpp`` is the pitch inertia about the axis, ``Jy`` the yaw inertia's
constant part, ``Jc`` the beam's inertia about its normal less that about
its own axis (0 for the thesis rig), and ``f`` the joints' Coulomb friction as
MuJoCo applies it (``frictionloss``, a soft constraint: per joint
``f = clip(−(a₀ + b·q̇)/(R + 1/M), −F, F)``, ``a₀`` the acceleration without
it, ``R`` and ``b`` from the joint's ``solimpfriction``/``solreffriction``).
The rotors: rotor ``i`` has a state ``aᵢ`` (its speed in volts) with
``ȧᵢ = (Vᵢ − aᵢ)/τᵢ`` when it has a motor lag (``dyntype="filter"``), else
``aᵢ = Vᵢ``; its force is ``gᵢ·aᵢ`` (a linear map, the thesis rig) or
``gᵢ·aᵢ·|aᵢ|`` (a signed square of the rotor speed, ``gaintype="user"``, the
Aero); and ``[τθ, τφ] = [Kpp·f_p + Kpy·f_y, c·(Kyp·f_p + Kyy·f_y)]`` with the
``K`` the joint torques per unit rotor force at level, read from MuJoCo's
actuator moments (the geometry of the thrust sites and the reaction torques
gives the couplings and their signs). ``heli-mj validate --rig aero`` checks
MuJoCo against this to round-off.

MuJoCo computes a signed square through its global actuator-gain callback:
:func:`install_signed_square` sets it, in the MuJoCo library itself, to a
compiled function (``gain = gainprm[0]·|act|``), so it holds for
``mj_step``, ``mujoco.batch`` and the compiled loop alike, on any thread. Only
actuators with ``gaintype="user"`` call it.
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from heli_mj.errors import InputError, ModelFileError, ParameterError

__all__ = ["LINEAR", "RIGS", "SIGNED_SQUARE", "RigParams", "install_signed_square", "rig_mjcf", "rig_params"]

RIGS: dict[str, str] = {"thesis": "heli2dof.xml", "aero": "aero.xml"}
"""The shipped members of the family: ``--rig NAME`` → its MJCF in ``mjcf/``."""
LINEAR, SIGNED_SQUARE = "linear", "signed-square"


def rig_mjcf(name: str) -> Path:
    """The MJCF file of a shipped member (:data:`RIGS`); a ParameterError naming the members otherwise."""
    from heli_mj.mjcf import mjcf_dir

    if name not in RIGS:
        raise ParameterError(f"--rig {name!r}: unknown rig; allowed: {', '.join(RIGS)}")
    return mjcf_dir() / RIGS[name]


# ------------------------------------------------------- the signed square
_GAIN_STRIDE = 10  # mjNGAIN: gainprm values per actuator


def _pointer_offset(struct_address: int, target: int, what: str, limit: int) -> int:
    """Byte offset of the pointer field holding ``target`` in a MuJoCo struct (scanned word by word, first hit)."""
    words = (ctypes.c_uint64 * 1).from_address
    for i in range(limit):
        if words(struct_address + 8 * i)[0] == target:
            return 8 * i
    raise ModelFileError(f"cannot locate {what} in this MuJoCo's structs: the signed-square rotor gain is unavailable")


@functools.lru_cache(maxsize=1)
def _callback_address() -> int:
    """Compile the gain callback for this MuJoCo's struct layout; its C address."""
    import llvmlite.ir as ir
    import mujoco
    import numba
    from numba import types
    from numba.extending import intrinsic

    probe = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="j"/><geom size="1"/></body></worldbody>'
        '<actuator><general joint="j" dyntype="filter" gainprm="1"/></actuator></mujoco>'
    )
    data = mujoco.MjData(probe)
    off_gain = _pointer_offset(probe._address, probe.actuator_gainprm.ctypes.data, "mjModel.actuator_gainprm", 8192)
    off_adr = _pointer_offset(probe._address, probe.actuator_actadr.ctypes.data, "mjModel.actuator_actadr", 8192)
    off_act = _pointer_offset(data._address, data.act.ctypes.data, "mjData.act", 1 << 17)

    @intrinsic
    def _word(typingctx, base, offset):
        def codegen(context, builder, signature, args):
            ptr = builder.gep(builder.bitcast(args[0], ir.IntType(8).as_pointer()), [args[1]])
            return builder.load(builder.bitcast(ptr, ir.IntType(64).as_pointer()))

        return types.uint64(types.voidptr, types.int64), codegen

    @intrinsic
    def _f64(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.load(builder.inttoptr(args[0], ir.DoubleType().as_pointer()))

        return types.float64(types.uint64), codegen

    @intrinsic
    def _i32(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.load(builder.inttoptr(args[0], ir.IntType(32).as_pointer()))

        return types.int32(types.uint64), codegen

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), nopython=True)
    def signed_square_gain(m, d, i):
        k = _f64(_word(m, off_gain) + numba.uint64(i * _GAIN_STRIDE * 8))
        adr = _i32(_word(m, off_adr) + numba.uint64(i * 4))
        a = _f64(_word(d, off_act) + numba.uint64(adr * 8))
        return k * abs(a)

    _callback_address.keep = signed_square_gain  # the compiled function must outlive every model using it
    return int(signed_square_gain.address)


def install_signed_square() -> None:
    """Point MuJoCo's actuator-gain callback at the signed-square gain (idempotent; process-wide)."""
    from heli_mj.mjlog import library_symbol

    slot = library_symbol(lambda lib: ctypes.c_void_p.in_dll(lib, "mjcb_act_gain"))
    if slot is None:
        raise ModelFileError("cannot reach MuJoCo's mjcb_act_gain: the signed-square rotor gain is unavailable")
    address = _callback_address()
    if slot.value not in (None, 0, address):
        raise ModelFileError("MuJoCo's actuator-gain callback is already taken by other code; a signed-square "
                             "rotor needs it")  # fmt: skip
    slot.value = address


def needs_signed_square(model) -> bool:
    """Whether a compiled model has a user-gain actuator (a signed-square rotor)."""
    import mujoco

    return bool(np.any(model.actuator_gaintype == mujoco.mjtGain.mjGAIN_USER))


# ------------------------------------------------------------ parameters
@dataclass(frozen=True)
class RigParams:
    """A family member's parameters, as its compiled MJCF gives them (:func:`rig_params`).

    Attributes:
      Mpp: pitch inertia about the pitch axis (centre of mass included), kg·m².
      Jy: constant part of the yaw inertia, kg·m².
      Jc: the yaw inertia's ``cos²θ`` part (beam inertia about its normal minus about its axis), kg·m².
      m: moving mass on the beam, kg.
      lx, lz: the beam's centre of mass along the beam and along its normal, m.
      g: gravitational acceleration, m/s².
      Bp, By: viscous damping, N·m·s/rad.
      Fp, Fy: Coulomb friction (MuJoCo ``frictionloss``), N·m; 0: none.
      Rp, Ry: the friction constraint's regulariser ``R``, (rad/s²)/(N·m).
      bp, by: its reference-acceleration damping ``b``, 1/s.
      Kpp, Kyp: joint torques [pitch, yaw] per unit force of the pitch rotor at level, m (N·m per N).
      Kpy, Kyy: the same for the yaw rotor.
      gain_p, gain_y: rotor force per volt (linear) or per volt² (signed square).
      tau_p, tau_y: first-order motor lag of each rotor, s; 0: none (the force follows the volts).
      map_p, map_y: :data:`LINEAR` or :data:`SIGNED_SQUARE`.
      Vp_max, Vy_max: voltage limits (symmetric), V.
    """

    Mpp: float
    Jy: float
    Jc: float
    m: float
    lx: float
    lz: float
    g: float
    Bp: float
    By: float
    Fp: float
    Fy: float
    Rp: float
    Ry: float
    bp: float
    by: float
    Kpp: float
    Kyp: float
    Kpy: float
    Kyy: float
    gain_p: float
    gain_y: float
    tau_p: float
    tau_y: float
    map_p: str
    map_y: str
    Vp_max: float
    Vy_max: float

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def lags(self) -> bool:
        """Whether any rotor has a motor lag (the state then carries the rotor speeds)."""
        return self.tau_p > 0 or self.tau_y > 0

    def table(self) -> np.ndarray:
        """The twin kernel's parameter row, ``(1, P_N)``."""
        row = np.zeros((1, P_N))
        for name, col in _COLUMNS.items():
            v = getattr(self, name)
            row[0, col] = (1.0 if v == SIGNED_SQUARE else 0.0) if isinstance(v, str) else v
        return row


def rotor_states(volts: np.ndarray, params, dt: float, n_sub: int) -> np.ndarray:
    """``(n, 2)`` rotor states at each sample of ``volts`` ``(n, 2)``: the volts, clipped to ``params``' limits,
    through each rotor's first-order lag as MuJoCo's RK4 steps ``ȧ = (u − a)/τ`` (``n_sub`` steps of ``dt`` a
    sample), from rest at the first volts: ``a[k+1] = keep·a[k] + (1 − keep)·u[k]``, ``a[0] = u[0]``.
    A lag of 0 gives the volts themselves."""
    from scipy.signal import lfilter

    vmax = np.array([params.Vp_max, params.Vy_max])
    u = np.clip(volts, -vmax, vmax)
    out = np.empty_like(u)
    for j, tau in enumerate((params.tau_p, params.tau_y)):
        if tau <= 0:
            out[:, j] = u[:, j]
            continue
        z = -dt / tau
        keep = (1 + z + z * z / 2 + z**3 / 6 + z**4 / 24) ** n_sub  # RK4's factor on a − u over one sample
        y, _ = lfilter([1 - keep], [1, -keep], u[:-1, j], zi=[keep * u[0, j]])
        out[0, j], out[1:, j] = u[0, j], y
    return out


def rig_params(model) -> RigParams:
    """Read a member's parameters from its compiled model (either MJCF of :data:`RIGS`, or a lab's own).

    Raises:
      ModelFileError: a structure the family's equations do not describe (inertia axes not aligned with
        the beam, a centre of mass off the beam's vertical plane, an actuator that is not a motor, a
        filter or a signed square, a rotor geometry whose torques do not follow the family's).
    """
    import mujoco

    from heli_mj.params import model_ids

    ids = model_ids(model)
    beam, yawb = ids["beam"], ids["yaw_body"]
    for b, name in ((beam, "beam"), (yawb, "yaw_frame")):
        if not np.allclose(model.body_iquat[b], [1, 0, 0, 0]):
            raise ModelFileError(f"body {name!r} needs principal axes aligned with its frame")
    lx, ly, lz = model.body_ipos[beam]
    if ly != 0.0:
        raise ModelFileError(f"the beam's centre of mass must lie in its vertical plane (body y = 0), got y = {ly}")
    if np.linalg.norm(model.body_ipos[yawb][:2]) > 0:
        raise ModelFileError("the yaw frame's centre of mass must lie on the yaw axis")
    ax, jp, az = model.body_inertia[beam]
    m = float(model.body_mass[beam])
    pd, yd = ids["pitch_dof"], ids["yaw_dof"]
    constrained = not (model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    friction = constrained and not (model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    fr = {}
    for key, dof in (("p", pd), ("y", yd)):
        f = float(model.dof_frictionloss[dof]) if friction else 0.0
        dmin, dmax = model.dof_solimp[dof, 0], model.dof_solimp[dof, 1]
        timeconst, dampratio = model.dof_solref[dof]
        if f > 0 and (timeconst <= 0 or dampratio != 1.0):
            raise ModelFileError("the family's friction takes solreffriction = (timeconst > 0, 1)")
        reg = float((1 - dmin) / dmin * model.dof_invweight0[dof])
        fr[key] = (f, reg, float(2.0 / (dmax * timeconst)) if f > 0 else 0.0)
    lags, gains, maps = [], [], []
    for name in ("Vp", "Vy"):
        a = ids[name]
        dyn, gain, bias = model.actuator_dyntype[a], model.actuator_gaintype[a], model.actuator_biastype[a]
        if bias != mujoco.mjtBias.mjBIAS_NONE:
            raise ModelFileError(f"actuator {name!r} has a bias; the family's rotors have none")
        if dyn == mujoco.mjtDyn.mjDYN_NONE:
            lags.append(0.0)
        elif dyn == mujoco.mjtDyn.mjDYN_FILTER:
            lags.append(float(model.actuator_dynprm[a, 0]))
        else:
            raise ModelFileError(f"actuator {name!r}: dynamics {mujoco.mjtDyn(dyn).name}; allowed: none, filter")
        if gain == mujoco.mjtGain.mjGAIN_FIXED:
            maps.append(LINEAR)
        elif gain == mujoco.mjtGain.mjGAIN_USER:
            if dyn != mujoco.mjtDyn.mjDYN_FILTER:
                raise ModelFileError(f"actuator {name!r}: a signed-square rotor needs its speed state (dyntype filter)")
            maps.append(SIGNED_SQUARE)
        else:
            raise ModelFileError(f"actuator {name!r}: gain {mujoco.mjtGain(gain).name}; allowed: fixed, user")
        gains.append(float(model.actuator_gainprm[a, 0]))
        lo, hi = model.actuator_ctrlrange[a]
        if lo != -hi or not model.actuator_ctrllimited[a]:
            raise ModelFileError(f"actuator {name!r}: ctrlrange must be symmetric (-V_max V_max)")
    k0 = _moments(model, ids, 0.0)
    # the family's geometry: the pitch torques do not depend on θ, the yaw torques go as cos θ
    for th in (0.7, -1.1):
        k = _moments(model, ids, th)
        want = np.array([k0[0], math.cos(th) * k0[1]])
        if not np.allclose(k, want, rtol=1e-9, atol=1e-12 * max(np.abs(k0).max(), 1e-300)):
            raise ModelFileError(
                "the rotors' joint torques do not follow the family's geometry (pitch torques constant, yaw "
                "torques ∝ cos θ): thrust along the beam normal or the pitch axis, reaction torques about them"
            )
    return RigParams(
        Mpp=float(jp + m * (lx * lx + lz * lz)),
        Jy=float(model.body_inertia[yawb][2] + ax),
        Jc=float(az - ax),
        m=m,
        lx=float(lx),
        lz=float(lz),
        g=float(-model.opt.gravity[2]),
        Bp=float(model.dof_damping[pd]),
        By=float(model.dof_damping[yd]),
        Fp=fr["p"][0], Fy=fr["y"][0], Rp=float(fr["p"][1]), Ry=float(fr["y"][1]), bp=fr["p"][2], by=fr["y"][2],
        Kpp=float(k0[0, 0]), Kyp=float(k0[1, 0]), Kpy=float(k0[0, 1]), Kyy=float(k0[1, 1]),
        gain_p=gains[0], gain_y=gains[1], tau_p=lags[0], tau_y=lags[1], map_p=maps[0], map_y=maps[1],
        Vp_max=float(model.actuator_ctrlrange[ids["Vp"], 1]), Vy_max=float(model.actuator_ctrlrange[ids["Vy"], 1]),
    )  # fmt: skip


def _moments(model, ids, theta: float) -> np.ndarray:
    """Joint torques [pitch, yaw] per unit actuator force (columns Vp, Vy) at pitch ``theta``."""
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[ids["pitch_qpos"]] = theta
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_tendon(model, data)
    mujoco.mj_transmission(model, data)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    return moment[np.ix_([ids["Vp"], ids["Vy"]], [ids["pitch_dof"], ids["yaw_dof"]])].T


def thesis_expressible(path: str | os.PathLike) -> bool:
    """Whether the thesis record (:class:`heli_mj.params.HeliParams`) describes this MJCF: linear rotors without
    lag, no Coulomb friction, the centre of mass on the beam axis."""
    from heli_mj.params import HeliParams

    p = rig_params(load_rig(path))
    if p.lags or p.Fp or p.Fy or p.lz or p.Jc or SIGNED_SQUARE in (p.map_p, p.map_y):
        return False
    HeliParams.from_model(load_rig(path))  # its own checks, with their messages
    return True


def load_rig(path: str | os.PathLike, timestep: float | None = None):
    """Compile a member's MJCF (installing the signed-square gain when it needs one)."""
    from heli_mj.mjcf import load_model

    return load_model("thrust", path=path, timestep=timestep)


# ------------------------------------------------------------- the twin
_COLUMNS = {name: i for i, name in enumerate(
    ("Mpp", "Jy", "Jc", "m", "lx", "lz", "g", "Bp", "By", "Fp", "Fy", "Rp", "Ry", "bp", "by",
     "Kpp", "Kyp", "Kpy", "Kyy", "gain_p", "gain_y", "tau_p", "tau_y", "map_p", "map_y", "Vp_max", "Vy_max")
)}  # fmt: skip
P_N = len(_COLUMNS)
(Q_MPP, Q_JY, Q_JC, Q_M, Q_LX, Q_LZ, Q_G, Q_BP, Q_BY, Q_FP, Q_FY, Q_RP, Q_RY, Q_BREFP, Q_BREFY,
 Q_KPP, Q_KYP, Q_KPY, Q_KYY, Q_GP, Q_GY, Q_TP, Q_TY, Q_SP, Q_SY, Q_VP, Q_VY) = range(P_N)  # fmt: skip


def _kernels():
    import numba

    from heli_mj.jit import KERNEL

    @numba.njit(cache=True, inline="always")
    def force(a, u, gain, tau, sq):
        r = a if tau > 0.0 else u
        return gain * r * abs(r) if sq > 0.0 else gain * r

    @numba.njit(cache=True, inline="always")
    def friction(a0, v, fmax, reg, bref, mass):
        if fmax <= 0.0:
            return a0
        f = -(a0 + bref * v) / (reg + 1.0 / mass)
        f = -fmax if f < -fmax else (fmax if f > fmax else f)
        return a0 + f / mass

    @numba.njit(cache=True, inline="always")
    def deriv(x0, x1, x3, x4, x5, u0, u1, P, p):
        c, s = math.cos(x0), math.sin(x0)
        m = P[p, Q_M]
        d = P[p, Q_LX] * c - P[p, Q_LZ] * s
        h = P[p, Q_LX] * s + P[p, Q_LZ] * c
        q = P[p, Q_JC] * s * c + m * d * h
        myy = P[p, Q_JY] + P[p, Q_JC] * c * c + m * d * d
        fp = force(x4, u0, P[p, Q_GP], P[p, Q_TP], P[p, Q_SP])
        fy = force(x5, u1, P[p, Q_GY], P[p, Q_TY], P[p, Q_SY])
        tp = P[p, Q_KPP] * fp + P[p, Q_KPY] * fy
        ty = c * (P[p, Q_KYP] * fp + P[p, Q_KYY] * fy)
        a_p = (tp - P[p, Q_BP] * x1 - m * P[p, Q_G] * d - q * x3 * x3) / P[p, Q_MPP]
        a_y = (ty - P[p, Q_BY] * x3 + 2.0 * q * x1 * x3) / myy
        a_p = friction(a_p, x1, P[p, Q_FP], P[p, Q_RP], P[p, Q_BREFP], P[p, Q_MPP])
        a_y = friction(a_y, x3, P[p, Q_FY], P[p, Q_RY], P[p, Q_BREFY], myy)
        da4 = (u0 - x4) / P[p, Q_TP] if P[p, Q_TP] > 0.0 else 0.0
        da5 = (u1 - x5) / P[p, Q_TY] if P[p, Q_TY] > 0.0 else 0.0
        return a_p, a_y, da4, da5

    @numba.njit(**KERNEL)
    def rk4(x, v, P, dt, nstep, out):
        """``nstep`` RK4 steps of states ``x`` ``(N, 6)`` (θ, θ̇, φ, φ̇, a_p, a_y), volts ``(N, 2)`` clipped."""
        shared = P.shape[0] == 1
        h2 = 0.5 * dt
        for i in range(x.shape[0]):
            p = 0 if shared else i
            u0 = min(max(v[i, 0], -P[p, Q_VP]), P[p, Q_VP])
            u1 = min(max(v[i, 1], -P[p, Q_VY]), P[p, Q_VY])
            y0, y1, y2, y3, y4, y5 = x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5]
            for _ in range(nstep):
                k1 = deriv(y0, y1, y3, y4, y5, u0, u1, P, p)
                z1, z3 = y1 + h2 * k1[0], y3 + h2 * k1[1]
                k2 = deriv(y0 + h2 * y1, z1, z3, y4 + h2 * k1[2], y5 + h2 * k1[3], u0, u1, P, p)
                w1, w3 = y1 + h2 * k2[0], y3 + h2 * k2[1]
                k3 = deriv(y0 + h2 * z1, w1, w3, y4 + h2 * k2[2], y5 + h2 * k2[3], u0, u1, P, p)
                e1, e3 = y1 + dt * k3[0], y3 + dt * k3[1]
                k4 = deriv(y0 + dt * w1, e1, e3, y4 + dt * k3[2], y5 + dt * k3[3], u0, u1, P, p)
                sixth = dt / 6.0
                y0 = y0 + sixth * (y1 + 2.0 * z1 + 2.0 * w1 + e1)
                y2 = y2 + sixth * (y3 + 2.0 * z3 + 2.0 * w3 + e3)
                y1 = y1 + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
                y3 = y3 + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
                y4 = y4 + sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
                y5 = y5 + sixth * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
            out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = y0, y1, y2, y3, y4, y5

    @numba.njit(**KERNEL)
    def derivative(x, v, P, out):
        shared = P.shape[0] == 1
        for i in range(x.shape[0]):
            p = 0 if shared else i
            u0 = min(max(v[i, 0], -P[p, Q_VP]), P[p, Q_VP])
            u1 = min(max(v[i, 1], -P[p, Q_VY]), P[p, Q_VY])
            a = deriv(x[i, 0], x[i, 1], x[i, 3], x[i, 4], x[i, 5], u0, u1, P, p)
            out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = x[i, 1], a[0], x[i, 3], a[1], a[2], a[3]

    return rk4, derivative


@functools.lru_cache(maxsize=1)
def kernels():
    """The twin's compiled ``(rk4, derivative)``."""
    return _kernels()


class RigTwin:
    """The family's analytic model of one member, batched: states ``(N, 6)`` = θ, θ̇, φ, φ̇, a_p, a_y.

    ``a_p``, ``a_y`` are the rotor states (volts; unused for a rotor without lag).
    """

    def __init__(self, params: RigParams) -> None:
        self.params = params
        self.table = np.ascontiguousarray(params.table())

    def step(self, x: np.ndarray, volts: np.ndarray, dt: float, nstep: int = 1) -> np.ndarray:
        """``nstep`` RK4 steps of ``dt`` s with the volts held (clipped to the limits)."""
        x = np.ascontiguousarray(x, dtype=float)
        v = np.ascontiguousarray(volts, dtype=float)
        if x.ndim != 2 or x.shape[1] != 6 or v.shape != (x.shape[0], 2):
            raise InputError(f"states must be (N, 6) and volts (N, 2), got {x.shape} and {v.shape}")
        out = np.empty_like(x)
        kernels()[0](x, v, self.table, float(dt), int(nstep), out)
        return out

    def derivative(self, x: np.ndarray, volts: np.ndarray) -> np.ndarray:
        """``ẋ`` ``(N, 6)``."""
        x = np.ascontiguousarray(x, dtype=float)
        out = np.empty_like(x)
        kernels()[1](x, np.ascontiguousarray(volts, dtype=float), self.table, out)
        return out

    def mass_matrix(self, theta: float) -> np.ndarray:
        """``diag(Mpp, Jy + Jc·c² + m·d²)``, kg·m²."""
        p = self.params
        c, s = math.cos(theta), math.sin(theta)
        d = p.lx * c - p.lz * s
        return np.diag([p.Mpp, p.Jy + p.Jc * c * c + p.m * d * d])

    def bias(self, x: np.ndarray) -> np.ndarray:
        """Gravity, centrifugal and Coriolis torques ``[m·g·d + q·φ̇², −2·q·θ̇·φ̇]`` (MuJoCo's ``qfrc_bias``)."""
        p = self.params
        c, s = math.cos(x[0]), math.sin(x[0])
        d, h = p.lx * c - p.lz * s, p.lx * s + p.lz * c
        q = p.Jc * s * c + p.m * d * h
        return np.array([p.m * p.g * d + q * x[3] ** 2, -2.0 * q * x[1] * x[3]])
