"""The closed loop compiled whole: controller law, plant step, recording, divergence checks and running cost.

:func:`closed_loop` is one numba function, cached on disk, that runs every
tick of a run without returning to Python: the controller's own kernel
(:meth:`Controller.law`: the sliding-mode, PID, LQR or fuzzy-PD kernel), then the plant:
the analytic model's RK4 kernel, or ``mj_step`` of a MuJoCo ``MjData``
called through its C address, then the runner's recording, checks and cost
kernels. The same kernels run in the same order as in the runner's Python
loop, so the results are bit-identical to it (``tests/test_twin.py``). The
runner uses it when it can (no sensor model, a built-in controller): the
analytic plants step their environments tick by tick, a range of them per
thread (:func:`run_ranges`); on MuJoCo each worker
thread runs whole environments one after another on its own ``MjData``
(:func:`run_env_major`), so a tick costs no Python and no synchronisation
between threads. :mod:`heli_mj.twin` uses it without recording for tuning
on the analytic plants.

Each law family and plant kind has its argument tuple; the ones not in use get
placeholders of the same types (:func:`law_args`, :func:`plant_args`), so one
compiled specialisation serves every run. It releases the GIL: tuning runs
chunks of a population on several threads at once.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

import mujoco
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from heli_mj.analytic import rk4_kernel
from heli_mj.controllers.fuzzy_pd import _fuzzy_pd_kernel
from heli_mj.controllers.linear import _lqr_kernel, _pid_kernel
from heli_mj.controllers.smc import _sliding_mode_kernel
from heli_mj.plant import _gather, _write_inputs

LAW_SLIDING, LAW_PID, LAW_LQR, LAW_FUZZY_PD = 0, 1, 2, 3
PLANT_ANALYTIC, PLANT_MUJOCO = 0, 1
OK, DIVERGED, STOPPED = 0, 1, 2


@intrinsic
def _call_pp(typingctx, fn, a, b):
    """Call the C function at address ``fn`` as ``void f(void*, void*)`` with addresses ``a``, ``b``."""
    sig = types.void(fn, a, b)

    def codegen(context, builder, signature, args):
        f, x, y = args
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i8p])
        builder.call(builder.inttoptr(f, fnty.as_pointer()), [builder.inttoptr(x, i8p), builder.inttoptr(y, i8p)])
        return context.get_dummy_value()

    return sig, codegen


def _mj_step_address() -> int:
    """Address of ``mj_step`` in the MuJoCo library the ``mujoco`` package loaded (0 if not found)."""
    here = os.path.dirname(mujoco.__file__)
    for path in sorted(glob.glob(os.path.join(here, "libmujoco*"))) + sorted(
        glob.glob(os.path.join(here, "mujoco*.dll"))
    ):
        try:
            return int(ctypes.cast(ctypes.CDLL(path).mj_step, ctypes.c_void_p).value or 0)
        except (OSError, AttributeError):
            continue
    return 0


MJ_STEP = _mj_step_address()

_Z2 = np.zeros((1, 2))
_NOM = np.zeros(13)
_IDX = np.zeros(2, dtype=np.int64)
_DUMMY_LAW = (
    (0, _Z2, _Z2, _Z2, _Z2, np.ones(2), _Z2, _Z2, _Z2, _Z2, _NOM, 1.0),  # sliding mode
    (_Z2, _Z2, _Z2, _Z2, np.zeros((2, 2)), _Z2, _NOM, 1.0),  # PID
    (np.zeros((1, 2, 6)), _Z2, _NOM, 1.0),  # LQR
    (_Z2, _Z2, _Z2, np.zeros((2, 2, 2)), np.ones((2, 4)), _NOM),  # fuzzy PD: Ke, Kd, Ku, tables, grid, nominal
)
_DUMMY_PLANT = (
    (np.zeros((1, 12)), False, 1.0),  # analytic: parameter table, yaw projection, dt
    (0, 0, 0, _Z2, _Z2, _Z2, _Z2, _IDX, _IDX, _IDX, _IDX),  # MuJoCo: mj_step, m, d, ctrl, qfrc, qpos, qvel, ids
)


def law_args(family: int, args: tuple) -> tuple:
    """The law tuples of :func:`closed_loop`: ``args`` in its family's place, placeholders elsewhere."""
    return tuple(args if f == family else _DUMMY_LAW[f] for f in range(len(_DUMMY_LAW)))


def plant_args(kind: int, args: tuple) -> tuple:
    """The two plant tuples of :func:`closed_loop`."""
    return tuple(args if k == kind else _DUMMY_PLANT[k] for k in range(2))


def mujoco_args(model, data, iq, iv, act) -> tuple:
    """The MuJoCo tuple of :func:`closed_loop`: ``model`` stepping on ``data`` (one environment at a time).

    ``iq``, ``iv``: the pitch and yaw ``qpos`` / ``dof`` indices; ``act``: the
    two actuators'. The views are live: ``data`` must outlive the call.
    """
    iq, iv, act = (np.asarray(a, dtype=np.int64) for a in (iq, iv, act))
    return (
        MJ_STEP, model._address, data._address, data.ctrl.reshape(1, -1), data.qfrc_applied.reshape(1, -1),
        data.qpos.reshape(1, -1), data.qvel.reshape(1, -1), act, iv, iq, iv,
    )  # fmt: skip


def _workers(n: int, nthread: int) -> int:
    return max(1, min(n, nthread if nthread > 0 else (os.cpu_count() or 1)))


def _on_threads(k: int, work) -> None:
    """``work(j, stop)`` for j < k, on k threads (the caller's alone for k = 1); the first error is re-raised here.

    ``stop`` is a :class:`threading.Event` set when any thread fails or the
    caller is interrupted (Ctrl-C): a worker checks it between environments,
    and the caller waits for every worker before it re-raises, so nothing runs
    on in the background.
    """
    import threading

    stop = threading.Event()
    if k == 1:
        work(0, stop)
        return
    errors: list[BaseException] = []

    def guarded(j: int) -> None:
        try:
            work(j, stop)
        except BaseException as exc:  # re-raised in the calling thread
            errors.append(exc)
            stop.set()

    threads = [threading.Thread(target=guarded, args=(j,), name=f"heli-mj-loop-{j}", daemon=True) for j in range(k)]
    try:
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    except BaseException:
        stop.set()
        for th in threads:
            if th.is_alive():
                th.join()
        raise
    if errors:
        raise errors[0]


def run_ranges(n: int, nthread: int, body) -> None:
    """``body(lo, hi)`` over contiguous ranges of the n environments, one range per thread (``nthread`` 0: every CPU).

    For :func:`closed_loop` on an analytic plant: each range is independent of
    the others, so the results do not depend on the split.
    """
    k = _workers(n, nthread)
    bounds = np.linspace(0, n, k + 1).round().astype(int)
    _on_threads(k, lambda j, stop: body(int(bounds[j]), int(bounds[j + 1])))


def run_env_major(plant, x0: np.ndarray, nthread: int, body) -> None:
    """Run each environment of a MuJoCo plant in the compiled loop, one after another on each of ``nthread`` threads.

    ``plant``: a :class:`~heli_mj.plant.MujocoPlant` (built with or without
    stepping; only its models are used). Every worker thread has one
    ``MjData``; for environment i it resets it on the environment's model
    (:meth:`~heli_mj.plant.MujocoPlant.env_model`), sets the state ``x0[i]``
    and calls ``body(i, mj, warnings, warn0)`` with the MuJoCo tuple of
    :func:`closed_loop` and the data's live warning counts ``(1, K)`` and their
    sum ``(1,)``. Environments are independent, and each runs alone on its
    data, so results do not depend on the thread count or on which thread ran
    which environment. ``nthread`` 0: every CPU.
    """
    import threading

    order = iter(range(plant.n))
    lock = threading.Lock()

    def work(_j: int, stop) -> None:
        data = mujoco.MjData(plant.mj_model)
        qpos, qvel = data.qpos, data.qvel
        warn = data.warning.number.reshape(1, -1)
        while not stop.is_set():
            with lock:
                i = next(order, None)
            if i is None:
                return
            model = plant.env_model(i)
            mujoco.mj_resetData(model, data)
            qpos[plant._iq] = x0[i, 0::2]
            qvel[plant._iv] = x0[i, 1::2]
            body(i, mujoco_args(model, data, plant._iq, plant._iv, plant._act), warn,
                 warn.sum(axis=1).astype(np.int64))  # fmt: skip

    _on_threads(_workers(plant.n, nthread), work)


@numba.njit(cache=True)
def _record(k, x, v, signals, active, state, volts, recorded):
    """Store tick ``k``'s state, volts and controller signals of the active environments."""
    for i in range(x.shape[0]):
        if not active[i]:
            continue
        for c in range(4):
            state[k, i, c] = x[i, c]
        for a in range(2):
            volts[k, i, a] = v[i, a]
            for j in range(signals.shape[0]):
                recorded[j, k, i, a] = signals[j, i, a]


@numba.njit(cache=True, inline="always")
def _cost(acc, i, dt, duration, weight):
    """The cost from the running sums, in :func:`heli_mj.metrics.compute`'s arithmetic."""
    c = acc[i, 0] * dt + acc[i, 1] * dt
    if weight != 0.0:
        c = c + weight * (acc[i, 2] / duration + acc[i, 3] / duration)
    return c


SUMS = ("iae", "ise", "itae", "energy")
"""The running sums an accumulator of :data:`N_ACC_SUMS` columns keeps besides the cost (:func:`_accumulate`)."""
N_ACC, N_ACC_SUMS = 4, 4 + 2 * len(SUMS)


@numba.njit(cache=True)
def _accumulate(k, t_k, x, qr, v, v_prev, active, kind, dt, duration, weight, acc, limit, code):
    """Add tick ``k`` to the running cost of the active environments; flag (code 6) those at their bound.

    ``acc[i]`` holds per axis the sums of ``|e|`` (iae), ``e²`` (ise) or
    ``t·|e|`` (itae) and of the voltage variation ``|Δu|``, added tick by tick
    as :func:`heli_mj.metrics.compute` sums them, so the final cost equals the
    metrics' ``{objective}_total + weight·tv_total`` bit for bit. Returns how
    many environments reached their bound. With :data:`N_ACC_SUMS` columns
    instead of :data:`N_ACC`, ``acc[i, 4:]`` also keeps, per axis, every sum of
    :data:`SUMS` (``|e|``, ``e²``, ``t·|e|``, ``u²``), whatever ``kind``:
    :func:`running_totals` turns them into the metrics' totals.
    """
    hit = 0
    every = acc.shape[1] >= N_ACC_SUMS
    for i in range(x.shape[0]):
        if not active[i]:
            continue
        for a in range(2):
            e = abs(x[i, 2 * a] - qr[a])
            if kind == 0:
                acc[i, a] = acc[i, a] + e
            elif kind == 1:
                acc[i, a] = acc[i, a] + e * e
            else:
                acc[i, a] = acc[i, a] + t_k * e
            if k > 0:
                acc[i, 2 + a] = acc[i, 2 + a] + abs(v[i, a] - v_prev[i, a])
            if every:
                acc[i, 4 + a] = acc[i, 4 + a] + e
                acc[i, 6 + a] = acc[i, 6 + a] + e * e
                acc[i, 8 + a] = acc[i, 8 + a] + t_k * e
                acc[i, 10 + a] = acc[i, 10 + a] + v[i, a] * v[i, a]
            v_prev[i, a] = v[i, a]
        if _cost(acc, i, dt, duration, weight) >= limit[i]:
            code[i] = 6
            hit += 1
    return hit


@numba.njit(cache=True)
def _costs(acc, dt, duration, weight, out):
    for i in range(acc.shape[0]):
        out[i] = _cost(acc, i, dt, duration, weight)


def running_totals(acc: np.ndarray, dt: float, duration: float) -> dict[str, np.ndarray]:
    """``{name}_total`` of :data:`SUMS` and ``tv`` from an accumulator of :data:`N_ACC_SUMS` columns.

    In :func:`heli_mj.metrics.compute`'s arithmetic (each axis' sum times
    ``dt``, or divided by ``duration`` for ``tv``, then pitch + yaw), so they
    equal its ``{name}_total`` bit for bit for an environment that ran to the
    end (``tests/test_moo.py``).
    """
    out = {f"{name}_total": acc[:, 4 + 2 * j] * dt + acc[:, 5 + 2 * j] * dt for j, name in enumerate(SUMS)}
    out["tv_total"] = acc[:, 2] / duration + acc[:, 3] / duration
    return out


@numba.njit(cache=True)
def _check(x_new, x, v, active, lim_p, lim_r, warnings, warn0, code):
    """Flag the active environments that failed this tick (``code``: a key of ``_REASONS``); returns how many.

    A failed or stopped environment keeps its last good state: the runner's own
    copy, whatever the plant holds for it.
    """
    bad = 0
    for i in range(x_new.shape[0]):
        if active[i]:
            w = 0
            for j in range(warnings.shape[1]):
                w += warnings[i, j]
            finite = True
            for c in range(4):
                if not math.isfinite(x_new[i, c]):
                    finite = False
            if not (math.isfinite(v[i, 0]) and math.isfinite(v[i, 1])):
                code[i] = 5
            elif w > warn0[i]:
                code[i] = 1
            elif not finite:
                code[i] = 2
            elif abs(x_new[i, 0]) > lim_p:
                code[i] = 3
            elif abs(x_new[i, 1]) > lim_r or abs(x_new[i, 3]) > lim_r:
                code[i] = 4
            else:
                continue
            bad += 1
        for c in range(4):
            x_new[i, c] = x[i, c]
    return bad


NO_RECORDING = (np.zeros((0, 0, 4)), np.zeros((0, 0, 2)), np.zeros((0, 0, 0, 2)))


@numba.njit(cache=True, inline="always")
def _rows(a, lo, hi):
    """Rows ``lo … hi−1`` of a per-environment array; an array of one row is shared by every environment."""
    return a[lo:hi] if a.shape[0] > 1 else a[0:1]


@numba.njit(cache=True, nogil=True)
def closed_loop(law_id, sl, pid, lqr, fpd, plant_id, an, mj, x0, t, qr, qrd, qrdd, dist, lim_p, lim_r, warnings, warn0,
                kind, weight, dt_m, duration, limit, sig, record, state, volts, sigrec, acc, status, reason, at_tick,
                sub, lo, hi):  # fmt: skip
    """Every tick of environments ``lo … hi−1`` of a run (see the module docstring).

    Fills ``status``, ``reason``, ``at_tick``, ``acc`` (and the recordings) of
    those environments only, so threads may run disjoint ranges of one run at
    once. Per-environment arrays have a row per environment of the run; gains
    and plant parameters one row (shared) or one per environment; the MuJoCo
    tuple and ``warnings`` / ``warn0`` describe the ``MjData`` that steps these
    environments (one row: one environment at a time). ``kind`` < 0
    accumulates no cost. ``at_tick[i]`` is the tick at which environment i
    failed or stopped (−1: never).
    """
    n = hi - lo
    x = x0[lo:hi].copy()
    limit = limit[lo:hi]
    acc = acc[lo:hi]
    status = status[lo:hi]
    reason = reason[lo:hi]
    at_tick = at_tick[lo:hi]
    warnings = _rows(warnings, lo, hi)
    warn0 = _rows(warn0, lo, hi)
    sig = sig[:, lo:hi]
    if record:
        state = state[:, lo:hi]
        volts = volts[:, lo:hi]
        sigrec = sigrec[:, :, lo:hi]
    # the controllers' per-environment rows (gains of G = N rows, integrator states); see _DUMMY_LAW
    s_c, s_h, s_p1, s_p2, s_w = (_rows(sl[1], lo, hi), _rows(sl[2], lo, hi), _rows(sl[3], lo, hi),
                                 _rows(sl[4], lo, hi), _rows(sl[6], lo, hi))  # fmt: skip
    p_kp, p_ki, p_kd, p_lim, p_int = (_rows(pid[0], lo, hi), _rows(pid[1], lo, hi), _rows(pid[2], lo, hi),
                                      _rows(pid[3], lo, hi), _rows(pid[5], lo, hi))  # fmt: skip
    l_fb, l_int = _rows(lqr[0], lo, hi), _rows(lqr[1], lo, hi)
    f_ke, f_kd, f_ku = _rows(fpd[0], lo, hi), _rows(fpd[1], lo, hi), _rows(fpd[2], lo, hi)
    table = _rows(an[0], lo, hi)
    x_new = np.empty_like(x)
    v = np.empty((n, 2))
    v_prev = np.zeros((n, 2))
    active = np.ones(n, dtype=np.bool_)
    code = np.zeros(n, dtype=np.int64)
    left = n
    for k in range(t.shape[0]):
        q = x[:, 0::2]
        qd = x[:, 1::2]
        if law_id == LAW_SLIDING:
            _sliding_mode_kernel(sl[0], q, qd, qr[k : k + 1], qrd[k : k + 1], qrdd[k : k + 1], s_c, s_h, s_p1,
                                 s_p2, sl[5], s_w, sl[7], sl[8], sl[9], False, sl[10], sl[11], v, sig,
                                 active)  # fmt: skip
        elif law_id == LAW_PID:
            _pid_kernel(q, qd, qr[k : k + 1], qrd[k : k + 1], p_kp, p_ki, p_kd, p_lim, pid[4], p_int, pid[6],
                        pid[7], v, sig, active)  # fmt: skip
        elif law_id == LAW_LQR:
            _lqr_kernel(q, qd, qr[k : k + 1], qrd[k : k + 1], qrdd[k : k + 1], l_fb, l_int, lqr[2], lqr[3], v, sig,
                        active)  # fmt: skip
        else:
            _fuzzy_pd_kernel(q, qd, qr[k : k + 1], qrd[k : k + 1], qrdd[k : k + 1], f_ke, f_kd, f_ku, fpd[3],
                             fpd[4], f_ke, False, fpd[5], v, sig, active)  # fmt: skip
        if record:
            _record(k, x, v, sig, active, state, volts, sigrec)
        if kind >= 0:
            if _accumulate(k, t[k], x, qr[k], v, v_prev, active, kind, dt_m, duration, weight, acc, limit, code):
                for i in range(n):
                    if code[i] == 6:
                        active[i] = False
                        status[i] = STOPPED
                        at_tick[i] = k
                        code[i] = 0
                        left -= 1
                if left == 0:
                    break
        for j in range(sub):
            if plant_id == PLANT_ANALYTIC:
                rk4_kernel(x if j == 0 else x_new, v, _rows(dist[k, j], lo, hi), table, an[1], an[2], 1, True, active,
                           x_new)  # fmt: skip
            else:
                _write_inputs(mj[3], mj[7], v, mj[4], mj[8], _rows(dist[k, j], lo, hi))
                if active[0]:
                    _call_pp(mj[0], mj[1], mj[2])
                _gather(mj[5], mj[6], mj[9], mj[10], x_new)
        if _check(x_new, x, v, active, lim_p, lim_r, warnings, warn0, code):
            for i in range(n):
                if code[i] != 0:
                    active[i] = False
                    status[i] = DIVERGED
                    reason[i] = code[i]
                    at_tick[i] = k
                    code[i] = 0
                    left -= 1
        x, x_new = x_new, x
        if left == 0:
            break
