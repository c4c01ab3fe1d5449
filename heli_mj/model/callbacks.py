"""MuJoCo callbacks for a family member's rotors: the signed-square gain and the rotor inertia's torques.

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
from dataclasses import dataclass

import numpy as np

from heli_mj.errors import ModelFileError
from heli_mj.model.terms import JOINT_USER

# ------------------------------------------------------- the signed square
_GAIN_STRIDE = 10  # mjNGAIN: gainprm values per actuator


def _pointer_offset(struct_address: int, target: int, what: str, limit: int) -> int:
    """Byte offset of the pointer field holding ``target`` in a MuJoCo struct (scanned word by word, first hit)."""
    words = (ctypes.c_uint64 * 1).from_address
    for i in range(limit):
        if words(struct_address + 8 * i)[0] == target:
            return 8 * i
    raise ModelFileError(f"cannot locate {what} in this MuJoCo's structs: the rotors' callbacks are unavailable")


_PROBE = (
    '<mujoco><size nuser_jnt="3"/><worldbody><body><joint name="j" user="1 2 3"/><geom size="1"/><site name="s"/>'
    '</body></worldbody><actuator><general site="s" dyntype="filter" gainprm="1" ctrlrange="-1 1"/></actuator>'
    '</mujoco>'
)
_PROBE_B = (  # another joint and two more user values: where nv and nuser_jnt sit
    '<mujoco><size nuser_jnt="5"/><worldbody><body><joint name="j"/><geom size="1"/><body><joint name="k"/>'
    '<geom size="1"/></body></body></worldbody></mujoco>'
)
_PROBE_TIME = 1234.56789012345  # s: mjData.time is found where a probe's data holds it
_NU_OFFSET = 16  # mjModel: mjtSize nq, nv, nu, … (mjmodel.h); checked against a probe below
_NV_OFFSET = 8


@dataclass(frozen=True)
class _Layout:
    """Byte offsets of the fields the callbacks read in this MuJoCo's ``mjModel`` and ``mjData``, and its enums.

    Attributes:
      model: ``mjModel`` field name → offset of its pointer (``actuator_gainprm`` …).
      data: ``mjData`` field name → offset of its pointer (``act`` …).
      time: offset of ``mjData.time`` (a value, not a pointer).
      nuser_jnt: offset of ``mjModel.nuser_jnt`` (a value).
      user, filt: ``mjGAIN_USER`` and ``mjDYN_FILTER``.
      stride_dyn: ``dynprm`` values per actuator (mjNDYN).
    """

    model: dict[str, int]
    data: dict[str, int]
    time: int
    nuser_jnt: int
    user: int
    filt: int
    stride_dyn: int


_MODEL_FIELDS = ("actuator_gainprm", "actuator_actadr", "actuator_gaintype", "actuator_dyntype", "actuator_dynprm",
                 "actuator_trnid", "actuator_ctrlrange", "actuator_ctrllimited", "site_bodyid", "dof_jntid",
                 "jnt_user")  # fmt: skip
_DATA_FIELDS = ("act", "ctrl", "site_xpos", "site_xmat", "qfrc_passive", "cvel", "qvel")


def _struct_layout() -> _Layout:
    """Locate the callbacks' fields in this MuJoCo's structs, on a one-actuator probe model."""
    import mujoco

    probe, other = mujoco.MjModel.from_xml_string(_PROBE), mujoco.MjModel.from_xml_string(_PROBE_B)
    data = mujoco.MjData(probe)
    mp, dp = probe._address, data._address
    if ctypes.c_int64.from_address(mp + _NU_OFFSET).value != probe.nu or probe.nu != 1:
        raise ModelFileError("cannot locate mjModel.nu in this MuJoCo: the rotor callbacks are unavailable")
    sizes = [(ctypes.c_int64.from_address(mp + 8 * i).value, ctypes.c_int64.from_address(other._address + 8 * i).value)
             for i in range(256)]  # fmt: skip
    if sizes[_NV_OFFSET // 8] != (probe.nv, other.nv) or (probe.nv, other.nv) != (1, 2):
        raise ModelFileError("cannot locate mjModel.nv in this MuJoCo: the rotors' and joints' callbacks are "
                             "unavailable")  # fmt: skip
    at = [i for i, pair in enumerate(sizes) if pair == (probe.nuser_jnt, other.nuser_jnt)]
    if (probe.nuser_jnt, other.nuser_jnt) != (3, 5) or len(at) != 1:
        raise ModelFileError("cannot locate mjModel.nuser_jnt in this MuJoCo: the rotors' and joints' callbacks are "
                             "unavailable")  # fmt: skip
    model = {f: _pointer_offset(mp, getattr(probe, f).ctypes.data, f"mjModel.{f}", 8192) for f in _MODEL_FIELDS}
    dat = {f: _pointer_offset(dp, getattr(data, f).ctypes.data, f"mjData.{f}", 1 << 17) for f in _DATA_FIELDS}
    data.time = _PROBE_TIME  # a value no other word of a fresh mjData holds
    time = _pointer_offset(dp, ctypes.c_uint64.from_buffer(ctypes.c_double(_PROBE_TIME)).value, "mjData.time", 1 << 17)
    data.time = 2.0 * _PROBE_TIME
    if ctypes.c_double.from_address(dp + time).value != 2.0 * _PROBE_TIME:
        raise ModelFileError("cannot locate mjData.time in this MuJoCo: the rotors' torque ripple is unavailable")
    user, filt = int(mujoco.mjtGain.mjGAIN_USER), int(mujoco.mjtDyn.mjDYN_FILTER)
    return _Layout(model, dat, time, 8 * at[0], user, filt, probe.actuator_dynprm.shape[1])


def _apply_ft():
    """MuJoCo's ``mj_applyFT`` as a ctypes function the compiled passive callback calls."""
    from heli_mj.mjlog import library_symbol

    apply_ft = library_symbol(lambda lib: ctypes.cast(lib.mj_applyFT, ctypes.c_void_p).value)
    if not apply_ft:
        raise ModelFileError("cannot reach MuJoCo's mj_applyFT: the rotors' spin reaction is unavailable")
    return ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                            ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p)(apply_ft)  # fmt: skip


def _memory_reads():
    """Numba intrinsics that read MuJoCo's structs, each a few lines of LLVM IR.

    ``word(base, offset)``: the 64-bit word at byte ``offset`` of ``base`` (a struct's pointer field);
    ``field64(base, offset)``: the double there (a struct's scalar field);
    ``f64``, ``i32``, ``u8`` (widened to int32): the value at an address; ``ptr``: an address as a pointer;
    ``set64(address, value)``: write a double there.
    """
    import llvmlite.ir as ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def _word(typingctx, base, offset):
        def codegen(context, builder, signature, args):
            ptr = builder.gep(builder.bitcast(args[0], ir.IntType(8).as_pointer()), [args[1]])
            return builder.load(builder.bitcast(ptr, ir.IntType(64).as_pointer()))

        return types.uint64(types.voidptr, types.int64), codegen

    @intrinsic
    def _field64(typingctx, base, offset):
        def codegen(context, builder, signature, args):
            ptr = builder.gep(builder.bitcast(args[0], ir.IntType(8).as_pointer()), [args[1]])
            return builder.load(builder.bitcast(ptr, ir.DoubleType().as_pointer()))

        return types.float64(types.voidptr, types.int64), codegen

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
    def _set64(typingctx, address, value):
        def codegen(context, builder, signature, args):
            builder.store(args[1], builder.inttoptr(args[0], ir.DoubleType().as_pointer()))

        return types.void(types.uint64, types.float64), codegen

    @intrinsic
    def _ptr(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], ir.IntType(8).as_pointer())

        return types.voidptr(types.uint64), codegen

    return _word, _f64, _i32, _u8, _ptr, _field64, _set64


def _gain_callback(layout: _Layout, reads):
    """The compiled ``mjcb_act_gain``: ``gain = gainprm[0]·|act|``, times ``gainprm[2]`` (when > 0) while the
    rotor turns backwards (``act < 0``)."""
    import numba
    from numba import types

    _word, _f64, _i32 = reads[:3]
    off_gain, off_adr = layout.model["actuator_gainprm"], layout.model["actuator_actadr"]
    off_act = layout.data["act"]

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), nopython=True)
    def signed_square_gain(m, d, i):
        k = _f64(_word(m, off_gain) + numba.uint64(i * _GAIN_STRIDE * 8))
        adr = _i32(_word(m, off_adr) + numba.uint64(i * 4))
        a = _f64(_word(d, off_act) + numba.uint64(adr * 8))
        if a < 0.0:  # turning backwards: gainprm[2] of the forward thrust (0: the same)
            rev = _f64(_word(m, off_gain) + numba.uint64((i * _GAIN_STRIDE + 2) * 8))
            if rev > 0.0:
                k = k * rev
        return k * abs(a)

    return signed_square_gain


def _spin_callback(layout: _Layout, reads, apply_ft_fn):
    """The compiled ``mjcb_passive``: each signed-square rotor's spin reaction, through ``mj_applyFT``."""
    import numba
    from numba import types

    _word, _f64, _i32, _u8, _ptr, _field64, _set64 = reads
    mo, do = layout.model, layout.data
    off_gain, off_adr, off_gtype = mo["actuator_gainprm"], mo["actuator_actadr"], mo["actuator_gaintype"]
    off_dtype, off_dyn, off_trn = mo["actuator_dyntype"], mo["actuator_dynprm"], mo["actuator_trnid"]
    off_range, off_lim, off_sbody = mo["actuator_ctrlrange"], mo["actuator_ctrllimited"], mo["site_bodyid"]
    off_act, off_ctrl, off_sxpos, off_sxmat = do["act"], do["ctrl"], do["site_xpos"], do["site_xmat"]
    off_passive, off_cvel, off_qvel = do["qfrc_passive"], do["cvel"], do["qvel"]
    off_jntid, off_juser, off_nuser = mo["dof_jntid"], mo["jnt_user"], layout.nuser_jnt
    user, filt, stride_dyn, off_time = layout.user, layout.filt, layout.stride_dyn, layout.time
    joint_user = JOINT_USER

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def spin_reaction(m, d):
        # a signed-square rotor with gainprm[1] = w: a torque w·ȧ about its site's z axis n, ȧ = (u − a)/τ,
        # and the gyroscopic w·a·(ω × n) of the beam's rotation ω; with gainprm[3:6] = (r, Ω, φ) its torque
        # ripple r·a·|a|·sin(Ω·t + φ) about n too
        nu = numba.int64(_word(m, _NU_OFFSET))
        t = _field64(d, off_time)
        buf = np.zeros(9)
        for i in range(nu):
            if _i32(_word(m, off_gtype) + numba.uint64(i * 4)) != user:
                continue
            if _i32(_word(m, off_dtype) + numba.uint64(i * 4)) != filt:
                continue
            w = _f64(_word(m, off_gain) + numba.uint64((i * _GAIN_STRIDE + 1) * 8))
            r = _f64(_word(m, off_gain) + numba.uint64((i * _GAIN_STRIDE + 3) * 8))
            tau = _f64(_word(m, off_dyn) + numba.uint64(i * stride_dyn * 8))
            if (w == 0.0 and r == 0.0) or tau <= 0.0:
                continue
            u = _f64(_word(d, off_ctrl) + numba.uint64(i * 8))
            if _u8(_word(m, off_lim) + numba.uint64(i)) != 0:
                lo = _f64(_word(m, off_range) + numba.uint64(i * 16))
                hi = _f64(_word(m, off_range) + numba.uint64(i * 16 + 8))
                u = min(max(u, lo), hi)
            adr = _i32(_word(m, off_adr) + numba.uint64(i * 4))
            a = _f64(_word(d, off_act) + numba.uint64(adr * 8))
            torque = w * (u - a) / tau
            if r != 0.0:
                big_w = _f64(_word(m, off_gain) + numba.uint64((i * _GAIN_STRIDE + 4) * 8))
                phase = _f64(_word(m, off_gain) + numba.uint64((i * _GAIN_STRIDE + 5) * 8))
                torque += r * a * abs(a) * math.sin(big_w * t + phase)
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
        # a joint whose user data is (s, v_s), s > 0: its friction gives back s·(1 − exp(−(q̇/v_s)²)) as it slides
        nuser = numba.int64(_word(m, off_nuser))
        if nuser == joint_user:
            for k in range(numba.int64(_word(m, _NV_OFFSET))):
                j = _i32(_word(m, off_jntid) + numba.uint64(k * 4))
                st = _f64(_word(m, off_juser) + numba.uint64((j * nuser) * 8))
                if st <= 0.0:
                    continue
                speed = _f64(_word(m, off_juser) + numba.uint64((j * nuser + 1) * 8))
                if not speed > 0.0:  # none the family's joints can have (rig_params refuses it): no torque
                    continue
                v = _f64(_word(d, off_qvel) + numba.uint64(k * 8))
                g = st * (1.0 - math.exp(-(v / speed) * (v / speed)))
                adr = _word(d, off_passive) + numba.uint64(k * 8)
                _set64(adr, _f64(adr) + (g if v > 0.0 else -g))

    return spin_reaction


@functools.lru_cache(maxsize=1)
def _callback_addresses() -> tuple[int, int]:
    """Compile the gain and passive callbacks for this MuJoCo's struct layout; their C addresses."""
    layout = _struct_layout()
    apply_ft_fn = _apply_ft()
    reads = _memory_reads()
    signed_square_gain = _gain_callback(layout, reads)
    spin_reaction = _spin_callback(layout, reads, apply_ft_fn)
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


def needs_callbacks(model) -> bool:
    """Whether a compiled model needs :func:`install_signed_square`'s callbacks: a signed-square rotor, or a joint
    with stiction (``nuser_jnt`` 2, a first ``user`` value > 0)."""
    return needs_signed_square(model) or bool(model.nuser_jnt == JOINT_USER and np.any(model.jnt_user[:, 0] > 0))
