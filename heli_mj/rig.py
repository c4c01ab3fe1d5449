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
gives the couplings and their signs). A signed-square rotor may also have an
inertia, ``wᵢ`` = its inertia × speed per volt (``gainprm[1]``, N·m per V/s):
spinning it up torques the beam by ``wᵢ·ȧᵢ`` about the rotor's axis ``nᵢ``,
and the beam's rotation ``ω`` turns the rotor's angular momentum ``−wᵢ·aᵢ·nᵢ``,
a torque ``wᵢ·aᵢ·(ω × nᵢ)``. On the joints these are ``[S_p·wᵢ·ȧᵢ + G·s·φ̇,
c·S_y·wᵢ·ȧᵢ − G·s·θ̇]`` (``G = Σ Gᵢ·wᵢ·aᵢ``, the ``S`` and ``G`` read from the
geometry): the transient couplings a thrust site alone cannot give.
``heli-mj validate --rig aero`` checks MuJoCo against this to round-off.

MuJoCo computes a signed square through its global actuator-gain callback,
and the rotor inertia through its passive-force callback:
:func:`install_signed_square` sets both, in the MuJoCo library itself, to
compiled functions (``gain = gainprm[0]·|act|``; the torques above through
``mj_applyFT`` at the rotor's site), so they hold for ``mj_step``,
``mujoco.batch`` and the compiled loop alike, on any thread. Only actuators
with ``gaintype="user"`` and ``dyntype="filter"`` are affected.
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


_PROBE = (
    '<mujoco><worldbody><body><joint name="j"/><geom size="1"/><site name="s"/></body></worldbody>'
    '<actuator><general site="s" dyntype="filter" gainprm="1" ctrlrange="-1 1"/></actuator></mujoco>'
)
_NU_OFFSET = 16  # mjModel: mjtSize nq, nv, nu, … (mjmodel.h); checked against a probe below


@functools.lru_cache(maxsize=1)
def _callback_addresses() -> tuple[int, int]:
    """Compile the gain and passive callbacks for this MuJoCo's struct layout; their C addresses."""
    import llvmlite.ir as ir
    import mujoco
    import numba
    from numba import types
    from numba.extending import intrinsic

    from heli_mj.mjlog import library_symbol

    probe = mujoco.MjModel.from_xml_string(_PROBE)
    data = mujoco.MjData(probe)
    mp, dp = probe._address, data._address

    def moff(arr, what):
        return _pointer_offset(mp, arr.ctypes.data, f"mjModel.{what}", 8192)

    def doff(arr, what):
        return _pointer_offset(dp, arr.ctypes.data, f"mjData.{what}", 1 << 17)

    if ctypes.c_int64.from_address(mp + _NU_OFFSET).value != probe.nu or probe.nu != 1:
        raise ModelFileError("cannot locate mjModel.nu in this MuJoCo: the rotor callbacks are unavailable")
    off_gain, off_adr = moff(probe.actuator_gainprm, "actuator_gainprm"), moff(probe.actuator_actadr, "actuator_actadr")
    off_gtype = moff(probe.actuator_gaintype, "actuator_gaintype")
    off_dtype = moff(probe.actuator_dyntype, "actuator_dyntype")
    off_dyn, off_trn = moff(probe.actuator_dynprm, "actuator_dynprm"), moff(probe.actuator_trnid, "actuator_trnid")
    off_range = moff(probe.actuator_ctrlrange, "actuator_ctrlrange")
    off_lim = moff(probe.actuator_ctrllimited, "actuator_ctrllimited")
    off_sbody = moff(probe.site_bodyid, "site_bodyid")
    off_act, off_ctrl = doff(data.act, "act"), doff(data.ctrl, "ctrl")
    off_sxpos, off_sxmat = doff(data.site_xpos, "site_xpos"), doff(data.site_xmat, "site_xmat")
    off_passive = doff(data.qfrc_passive, "qfrc_passive")
    off_cvel = doff(data.cvel, "cvel")
    apply_ft = library_symbol(lambda lib: ctypes.cast(lib.mj_applyFT, ctypes.c_void_p).value)
    if not apply_ft:
        raise ModelFileError("cannot reach MuJoCo's mj_applyFT: the rotors' spin reaction is unavailable")
    user, filt = int(mujoco.mjtGain.mjGAIN_USER), int(mujoco.mjtDyn.mjDYN_FILTER)
    stride_dyn = probe.actuator_dynprm.shape[1]
    apply_ft_fn = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                   ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p)(apply_ft)  # fmt: skip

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

    @intrinsic
    def _u8(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.zext(builder.load(builder.inttoptr(args[0], ir.IntType(8).as_pointer())), ir.IntType(32))

        return types.int32(types.uint64), codegen

    @intrinsic
    def _ptr(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], ir.IntType(8).as_pointer())

        return types.voidptr(types.uint64), codegen

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), nopython=True)
    def signed_square_gain(m, d, i):
        k = _f64(_word(m, off_gain) + numba.uint64(i * _GAIN_STRIDE * 8))
        adr = _i32(_word(m, off_adr) + numba.uint64(i * 4))
        a = _f64(_word(d, off_act) + numba.uint64(adr * 8))
        return k * abs(a)

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def spin_reaction(m, d):
        # a signed-square rotor with gainprm[1] = w: a torque w·ȧ about its site's z axis n, ȧ = (u − a)/τ,
        # and the gyroscopic w·a·(ω × n) of the beam's rotation ω
        nu = numba.int64(_word(m, _NU_OFFSET))
        buf = np.zeros(9)
        for i in range(nu):
            if _i32(_word(m, off_gtype) + numba.uint64(i * 4)) != user:
                continue
            if _i32(_word(m, off_dtype) + numba.uint64(i * 4)) != filt:
                continue
            w = _f64(_word(m, off_gain) + numba.uint64((i * _GAIN_STRIDE + 1) * 8))
            tau = _f64(_word(m, off_dyn) + numba.uint64(i * stride_dyn * 8))
            if w == 0.0 or tau <= 0.0:
                continue
            u = _f64(_word(d, off_ctrl) + numba.uint64(i * 8))
            if _u8(_word(m, off_lim) + numba.uint64(i)) != 0:
                lo = _f64(_word(m, off_range) + numba.uint64(i * 16))
                hi = _f64(_word(m, off_range) + numba.uint64(i * 16 + 8))
                u = min(max(u, lo), hi)
            adr = _i32(_word(m, off_adr) + numba.uint64(i * 4))
            a = _f64(_word(d, off_act) + numba.uint64(adr * 8))
            torque = w * (u - a) / tau
            site = _i32(_word(m, off_trn) + numba.uint64(i * 8))
            body = _i32(_word(m, off_sbody) + numba.uint64(site * 4))
            xmat = _word(d, off_sxmat) + numba.uint64(site * 72)
            xpos = _word(d, off_sxpos) + numba.uint64(site * 24)
            cvel = _word(d, off_cvel) + numba.uint64(body * 48)  # [angular; linear], world frame
            n0, n1, n2 = _f64(xmat + numba.uint64(16)), _f64(xmat + numba.uint64(40)), _f64(xmat + numba.uint64(64))
            o0, o1, o2 = _f64(cvel), _f64(cvel + numba.uint64(8)), _f64(cvel + numba.uint64(16))
            h = w * a  # the rotor's angular momentum is −w·a along n: the beam carrying it feels w·a·(ω × n)
            buf[3] = torque * n0 + h * (o1 * n2 - o2 * n1)
            buf[4] = torque * n1 + h * (o2 * n0 - o0 * n2)
            buf[5] = torque * n2 + h * (o0 * n1 - o1 * n0)
            for k in range(3):
                buf[k] = 0.0
                buf[6 + k] = _f64(xpos + numba.uint64(k * 8))
            base = buf.ctypes.data
            apply_ft_fn(m, d, _ptr(numba.uint64(base)), _ptr(numba.uint64(base + 24)), _ptr(numba.uint64(base + 48)),
                        body, _ptr(_word(d, off_passive)))  # fmt: skip

    _callback_addresses.keep = (signed_square_gain, spin_reaction, apply_ft_fn)  # outlive every model using them
    return int(signed_square_gain.address), int(spin_reaction.address)


def install_signed_square() -> None:
    """Point MuJoCo's actuator-gain callback at the signed-square gain and its passive-force callback at the
    rotors' spin reaction (idempotent; process-wide). Only actuators with ``gaintype="user"`` and
    ``dyntype="filter"`` are affected: ``gain = gainprm[0]·|act|``; a torque ``gainprm[1]·(ctrl − act)/τ``
    about the actuator's site z axis ``n`` (the beam's reaction to the rotor spinning up, ``τ = dynprm[0]``),
    plus ``gainprm[1]·act·(ω × n)`` (the rotor's angular momentum carried by the beam turning at ``ω``)."""
    from heli_mj.mjlog import library_symbol

    gain_address, passive_address = _callback_addresses()
    for name, address in (("mjcb_act_gain", gain_address), ("mjcb_passive", passive_address)):
        slot = library_symbol(lambda lib, name=name: ctypes.c_void_p.in_dll(lib, name))
        if slot is None:
            raise ModelFileError(f"cannot reach MuJoCo's {name}: the signed-square rotor is unavailable")
        if slot.value not in (None, 0, address):
            raise ModelFileError(f"MuJoCo's {name} callback is already taken by other code; a signed-square "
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
      spin_p, spin_y: rotor inertia × rotor speed per volt (signed-square rotors), N·m per V/s; 0: none.
      Spp, Syp, Spy, Syy: joint torques [pitch, yaw] at level per unit torque about each rotor's axis.
      Gp, Gy: per rotor, ``(ẑ × n)·e_p / sin θ`` (``n`` its axis, ``e_p`` the pitch axis): the gyroscopic factor.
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
    spin_p: float = 0.0
    spin_y: float = 0.0
    Spp: float = 0.0
    Syp: float = 1.0
    Spy: float = 1.0
    Syy: float = 0.0
    Gp: float = 0.0
    Gy: float = 0.0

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
        # the constraint's R and b even where F is 0: identify may free F from there
        fr[key] = (f, reg, float(2.0 / (dmax * timeconst)) if timeconst > 0 else 0.0)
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
    spins = [float(model.actuator_gainprm[ids[n], 1]) if mp == SIGNED_SQUARE else 0.0
             for n, mp in zip(("Vp", "Vy"), maps)]  # fmt: skip
    k0, s0 = _moments(model, ids, 0.0), _spin_moments(model, ids, 0.0)
    gyro = _gyro_factors(model, ids)
    # the family's geometry: the pitch torques do not depend on θ, the yaw torques go as cos θ
    for th in (0.7, -1.1):
        for got, at0, what in ((_moments(model, ids, th), k0, "thrust"), (_spin_moments(model, ids, th), s0, "spin")):
            want = np.array([at0[0], math.cos(th) * at0[1]])
            if not np.allclose(got, want, rtol=1e-9, atol=1e-12 * max(np.abs(at0).max(), 1e-300)):
                raise ModelFileError(
                    f"the rotors' joint torques ({what}) do not follow the family's geometry (pitch torques constant, "
                    "yaw torques ∝ cos θ): thrust along the beam normal or the pitch axis, reaction torques about them"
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
        spin_p=spins[0], spin_y=spins[1],
        Spp=float(s0[0, 0]), Syp=float(s0[1, 0]), Spy=float(s0[0, 1]), Syy=float(s0[1, 1]),
        Gp=gyro[0], Gy=gyro[1],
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


def _spin_moments(model, ids, theta: float) -> np.ndarray:
    """Joint torques [pitch, yaw] per unit torque about each rotor site's z axis (columns Vp, Vy) at pitch ``theta``."""
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[ids["pitch_qpos"]] = theta
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    out = np.zeros((2, 2))
    jacr = np.zeros((3, model.nv))
    for col, name in enumerate(("Vp", "Vy")):
        site = int(model.actuator_trnid[ids[name], 0])
        mujoco.mj_jacSite(model, data, None, jacr, site)
        q = jacr.T @ data.site_xmat[site].reshape(3, 3)[:, 2]
        out[:, col] = q[[ids["pitch_dof"], ids["yaw_dof"]]]
    return out


def _gyro_factors(model, ids, theta: float = 0.5) -> tuple[float, float]:
    """Per rotor, ``((ẑ × n)·e_p) / sin θ``: ``n`` the rotor's axis (site z) and ``e_p`` the pitch axis, in the
    world frame. The beam's rotation carries each rotor's angular momentum ``−spin·a·n``: the torques on the
    beam are ``spin·a·(ω × n)``, ``±spin·a·G·sin θ`` times the other axis' rate."""
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[ids["pitch_qpos"]] = theta
    mujoco.mj_kinematics(model, data)
    e_p = data.xaxis[ids["pitch_joint"]]
    out = []
    for name in ("Vp", "Vy"):
        n = data.site_xmat[int(model.actuator_trnid[ids[name], 0])].reshape(3, 3)[:, 2]
        g = float(np.dot(np.cross([0.0, 0.0, 1.0], n), e_p) / math.sin(theta))
        out.append(0.0 if abs(g) < 1e-12 else g)
    return out[0], out[1]


def thesis_expressible(path: str | os.PathLike) -> bool:
    """Whether the thesis record (:class:`heli_mj.params.HeliParams`) describes this MJCF: linear rotors without
    lag, no Coulomb friction, the centre of mass on the beam axis."""
    from heli_mj.params import HeliParams

    p = rig_params(load_rig(path))
    if p.lags or p.Fp or p.Fy or p.lz or p.Jc or p.spin_p or p.spin_y or SIGNED_SQUARE in (p.map_p, p.map_y):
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
     "Kpp", "Kyp", "Kpy", "Kyy", "gain_p", "gain_y", "tau_p", "tau_y", "map_p", "map_y", "Vp_max", "Vy_max",
     "spin_p", "spin_y", "Spp", "Syp", "Spy", "Syy", "Gp", "Gy")
)}  # fmt: skip
P_N = len(_COLUMNS)
(Q_MPP, Q_JY, Q_JC, Q_M, Q_LX, Q_LZ, Q_G, Q_BP, Q_BY, Q_FP, Q_FY, Q_RP, Q_RY, Q_BREFP, Q_BREFY,
 Q_KPP, Q_KYP, Q_KPY, Q_KYY, Q_GP, Q_GY, Q_TP, Q_TY, Q_SP, Q_SY, Q_VP, Q_VY,
 Q_WP, Q_WY, Q_SPP, Q_SYP, Q_SPY, Q_SYY, Q_GYP, Q_GYY) = range(P_N)  # fmt: skip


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
        da4 = (u0 - x4) / P[p, Q_TP] if P[p, Q_TP] > 0.0 else 0.0
        da5 = (u1 - x5) / P[p, Q_TY] if P[p, Q_TY] > 0.0 else 0.0
        wp, wy = P[p, Q_WP] * da4, P[p, Q_WY] * da5  # the rotors' spin reaction torques
        tp = P[p, Q_KPP] * fp + P[p, Q_KPY] * fy + P[p, Q_SPP] * wp + P[p, Q_SPY] * wy
        ty = c * (P[p, Q_KYP] * fp + P[p, Q_KYY] * fy + P[p, Q_SYP] * wp + P[p, Q_SYY] * wy)
        gyro = s * (P[p, Q_WP] * x4 * P[p, Q_GYP] + P[p, Q_WY] * x5 * P[p, Q_GYY])  # the rotors' angular momentum
        tp += gyro * x3
        ty -= gyro * x1
        a_p = (tp - P[p, Q_BP] * x1 - m * P[p, Q_G] * d - q * x3 * x3) / P[p, Q_MPP]
        a_y = (ty - P[p, Q_BY] * x3 + 2.0 * q * x1 * x3) / myy
        a_p = friction(a_p, x1, P[p, Q_FP], P[p, Q_RP], P[p, Q_BREFP], P[p, Q_MPP])
        a_y = friction(a_y, x3, P[p, Q_FY], P[p, Q_RY], P[p, Q_BREFY], myy)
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

    @numba.njit(**dict(KERNEL, nogil=True))
    def replay(x, volts, P, dt, nstep, out, scratch):
        """States ``x`` ``(N, 6)`` through ``volts`` ``(L, N, 2)`` (each held a sample: ``nstep`` RK4 steps of
        ``dt``): the angles at every sample into ``out`` ``(L, N, 2)``; ``x`` ends at the last sample
        (``scratch``: ``(N, 6)``). Releases the GIL: chunks of environments may run on threads."""
        for i in range(x.shape[0]):
            row = P[i : i + 1] if P.shape[0] > 1 else P
            a, b = x[i : i + 1], scratch[i : i + 1]
            out[0, i, 0], out[0, i, 1] = a[0, 0], a[0, 2]
            for k in range(volts.shape[0] - 1):
                rk4(a, volts[k, i : i + 1], row, dt, nstep, b)
                for j in range(6):
                    a[0, j] = b[0, j]
                out[k + 1, i, 0], out[k + 1, i, 1] = a[0, 0], a[0, 2]

    return rk4, derivative, replay


@functools.lru_cache(maxsize=1)
def kernels():
    """The twin's compiled ``(rk4, derivative, replay)``."""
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

    def spin_torques(self, x: np.ndarray, volts: np.ndarray) -> np.ndarray:
        """The rotors' spin reaction ``[pitch, yaw]`` torques, N·m, at state ``x`` ``(6,)`` and ``volts`` ``(2,)``
        (clipped): ``spin·ȧ`` about each rotor's axis and the gyroscopic torque of its angular momentum (MuJoCo
        applies both as a passive force)."""
        p = self.params
        u = np.clip(volts, [-p.Vp_max, -p.Vy_max], [p.Vp_max, p.Vy_max])
        wp = p.spin_p * (u[0] - x[4]) / p.tau_p if p.tau_p > 0 else 0.0
        wy = p.spin_y * (u[1] - x[5]) / p.tau_y if p.tau_y > 0 else 0.0
        gyro = math.sin(x[0]) * (p.spin_p * x[4] * p.Gp + p.spin_y * x[5] * p.Gy)
        yaw = math.cos(x[0]) * (p.Syp * wp + p.Syy * wy) - gyro * x[1]
        return np.array([p.Spp * wp + p.Spy * wy + gyro * x[3], yaw])

    def bias(self, x: np.ndarray) -> np.ndarray:
        """Gravity, centrifugal and Coriolis torques ``[m·g·d + q·φ̇², −2·q·θ̇·φ̇]`` (MuJoCo's ``qfrc_bias``)."""
        p = self.params
        c, s = math.cos(x[0]), math.sin(x[0])
        d, h = p.lx * c - p.lz * s, p.lx * s + p.lz * c
        q = p.Jc * s * c + p.m * d * h
        return np.array([p.m * p.g * d + q * x[3] ** 2, -2.0 * q * x[1] * x[3]])
