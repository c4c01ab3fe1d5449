"""Windows × parameter sets replayed open loop, one batch a call: the replay each kind of rig's identification
runs its residuals and Jacobians on. Both have one interface, ``run(sets, x0) -> (angles, ok)``,
``run_states(sets, x0) -> (angles, rates, ok)`` (for windows that compare a rate) and ``env_steps``:

* :class:`MujocoReplay`: through the MJCF, one :class:`~heli_mj.sim.plant.MujocoPlant` batch (the thesis rig,
  ``heli-mj predict`` too);
* :class:`TwinReplay`: through the family's compiled analytic twin (a family member).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from heli_mj.sysid._windows import Windows
from heli_mj.sysid.riglog import RigLog

if TYPE_CHECKING:  # MuJoCo is imported where a replay first needs it
    from heli_mj.model.params import HeliParams, RigParams


class MujocoReplay:
    """Windows × parameter sets replayed open loop as one :class:`~heli_mj.sim.plant.MujocoPlant` batch.

    Environment ``s·W + w`` is window ``w`` under parameter set ``s``. The
    per-environment parameters are written with :func:`heli_mj.model.params.param_writes`
    (the writes ``MujocoPlant`` itself uses), one slice of environments per set.
    """

    def __init__(self, win: Windows, n_sets: int, mode: str, path, dt: float, n_sub: int, nthread: int) -> None:
        from heli_mj.sim.plant import MujocoPlant

        self.win, self.n_sets, self.n_sub = win, n_sets, n_sub
        self.n_env = max(2, n_sets * win.n)  # a MujocoPlant of one environment has no batch
        self.plant = MujocoPlant(self.n_env, mode, path=path, timestep=dt, nthread=nthread)
        self.batch = self.plant.batch
        pad = self.n_env - n_sets * win.n
        self.volts = np.ascontiguousarray(np.concatenate([np.tile(win.volts, (1, n_sets, 1)), win.volts[:, :pad]], 1))
        self.dist = None
        if win.disturbance is not None:
            d = win.disturbance
            self.dist = np.ascontiguousarray(np.concatenate([np.tile(d, (1, n_sets, 1)), d[:, :pad]], 1))
        self._zero = np.zeros((1, 2))
        self.env_steps = 0

    def run(self, sets: Sequence[HeliParams], x0: np.ndarray) -> tuple[np.ndarray, bool]:
        """Angles ``(S, W, L, 2)`` for parameter sets and initial states ``(S, W, 4)``; ok = no instability."""
        ang, _, ok = self._run(sets, x0, False)
        return ang, ok

    def run_states(self, sets: Sequence[HeliParams], x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """:meth:`run` with the rates too: angles and rates ``(S, W, L, 2)`` each; ok = no instability."""
        return self._run(sets, x0, True)

    def _run(self, sets, x0: np.ndarray, with_rates: bool):
        from heli_mj.model.params import param_writes

        w, n_s = self.win.n, self.n_sets
        model = self.plant.mj_model
        for s, p in enumerate(sets):
            sl = slice(s * w, (s + 1) * w if s < n_s - 1 else self.n_env)
            for fld, index, value in param_writes(model, p):
                self.batch.expand(fld)[(sl,) + tuple(index)] = value
        self.batch.set_const()
        x = np.concatenate([x0.reshape(-1, 4), x0[0, : self.n_env - n_s * w]], 0)
        state = self.plant.reset(x)
        warn0 = self.plant.warning_count.copy()
        n_l = self.win.steps
        out = np.empty((n_l, self.n_env, 2))
        out[0] = state[:, 0::2]
        out_d = np.empty((n_l, self.n_env, 2)) if with_rates else None
        if with_rates:
            out_d[0] = state[:, 1::2]
        buf = np.empty((self.n_env, 4))
        for k in range(n_l - 1):
            d = self._zero if self.dist is None else self.dist[k]
            self.plant.advance(self.volts[k], d, self.n_sub, None, buf)
            out[k + 1] = buf[:, 0::2]
            if with_rates:
                out_d[k + 1] = buf[:, 1::2]
        self.env_steps += (n_l - 1) * self.n_sub * self.n_env
        ok = bool(np.all(self.plant.warning_count == warn0) and np.all(np.isfinite(out)))
        ang = out[:, : n_s * w].reshape(n_l, n_s, w, 2).transpose(1, 2, 0, 3)
        if with_rates:
            ok = ok and bool(np.all(np.isfinite(out_d)))
            return ang, out_d[:, : n_s * w].reshape(n_l, n_s, w, 2).transpose(1, 2, 0, 3), ok
        return ang, None, ok


class TwinReplay:
    """Windows × parameter sets through the family's twin (:func:`heli_mj.model.kernels.kernels`' replay):
    :meth:`run` as :class:`MujocoReplay`'s, environment ``s·W + w`` window ``w`` under set ``s``, split over
    ``threads`` threads (each environment alone: the split changes no bit). ``records`` are the windows' logs:
    each window's rotor states start where its log's volts have driven them (:meth:`rotor_starts`), and an axis
    its log holds still (:attr:`~heli_mj.sysid.riglog.RigLog.held`) is held there."""

    def __init__(
        self, records: Sequence[RigLog], win: Windows, n_sets: int, dt: float, n_sub: int, threads: int = 1
    ) -> None:
        self.records, self.win, self.n_sets, self.dt, self.n_sub = records, win, n_sets, dt, n_sub
        self.threads = max(1, int(threads))
        self.volts = np.ascontiguousarray(np.tile(win.volts, (1, n_sets, 1)))  # (L, S·W, 2)
        held = np.array([lg.held for lg in records], dtype=float).reshape(len(records), 2)  # each log's, once
        self.held = held[np.asarray(win.log, dtype=int)]  # per window
        self.env_steps = 0

    def rotor_starts(self, p: RigParams) -> np.ndarray:
        """``(W, 2)`` rotor states at each window's start under ``p``'s lags (:func:`~heli_mj.model.rotor_states`)."""
        from heli_mj.model.params import rotor_states

        per_log = [rotor_states(lg.volts, p, self.dt, self.n_sub) for lg in self.records]
        return np.array([per_log[i][s] for i, s in zip(self.win.log, self.win.start)])

    def run(self, sets: Sequence[RigParams], x0: np.ndarray) -> tuple[np.ndarray, bool]:
        """Angles ``(S, W, L, 2)`` for parameter sets and initial states ``(S, W, 4)``; ok = all finite."""
        ang, _, ok = self._run(sets, x0, False)
        return ang, ok

    def run_states(self, sets: Sequence[RigParams], x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """:meth:`run` with the rates too: angles and rates ``(S, W, L, 2)`` each; ok = all finite.

        The compiled replay writes the angles alone, so it is called a sample at a time (its state ends at the
        sample: the rates are read there); each environment's arithmetic is :meth:`run`'s, bit for bit."""
        return self._run(sets, x0, True)

    def _run(self, sets, x0: np.ndarray, with_rates: bool):
        from heli_mj.model.kernels import kernels
        from heli_mj.model.params import HELD_COLUMNS

        w, n_s = self.win.n, len(sets)
        replay = kernels()[2]
        table = np.concatenate([np.repeat(p.table(), w, axis=0) for p in sets])
        table[:, HELD_COLUMNS] = np.tile(self.held, (n_s, 1))
        table = np.ascontiguousarray(table)
        x = np.empty((n_s * w, 6))
        x[:, :4] = x0.reshape(-1, 4)
        x[:, 4:] = np.concatenate([self.rotor_starts(p) for p in sets])
        n_l = self.win.steps
        out = np.empty((n_l, n_s * w, 2))
        out_d = np.empty((n_l, n_s * w, 2)) if with_rates else None
        scratch = np.empty_like(x)
        # each window on its log's clock (0 at the log's first sample): the rotors' torque ripple follows it
        t0 = np.tile(self.win.start * (self.dt * self.n_sub), n_s).astype(float)
        volts = self.volts[:, : n_s * w]
        parts = max(1, min(self.threads, n_s * w))  # no empty part: one environment is one part, on 2 threads too
        edges = np.linspace(0, n_s * w, parts + 1).round().astype(int)

        def chunk(c):  # environments edges[c]:edges[c+1]; each alone, so the split changes no bit
            lo, hi = edges[c], edges[c + 1]
            if not with_rates:
                replay(x[lo:hi], np.ascontiguousarray(volts[:, lo:hi]), table[lo:hi], self.dt, self.n_sub,
                       out[:, lo:hi], scratch[lo:hi], t0[lo:hi])  # fmt: skip
                return
            xs, vs = np.ascontiguousarray(x[lo:hi]), np.ascontiguousarray(volts[:, lo:hi])
            pair = np.empty((2, hi - lo, 2))
            out[0, lo:hi], out_d[0, lo:hi] = xs[:, [0, 2]], xs[:, [1, 3]]
            for k in range(n_l - 1):  # one sample a call: xs ends each call at the next sample
                replay(xs, vs[k : k + 2], table[lo:hi], self.dt, self.n_sub, pair, scratch[lo:hi],
                       t0[lo:hi] + k * self.n_sub * self.dt)  # fmt: skip  (the replay's k·nstep·dt: bit for bit)
                out[k + 1, lo:hi], out_d[k + 1, lo:hi] = pair[1], xs[:, [1, 3]]

        if parts > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(parts) as pool:
                list(pool.map(chunk, range(parts)))
        else:
            chunk(0)
        self.env_steps += (n_l - 1) * self.n_sub * n_s * w
        ok = bool(np.all(np.isfinite(out)))
        ang = out.reshape(n_l, n_s, w, 2).transpose(1, 2, 0, 3)
        if with_rates:
            ok = ok and bool(np.all(np.isfinite(out_d)))
            return ang, out_d.reshape(n_l, n_s, w, 2).transpose(1, 2, 0, 3), ok
        return ang, None, ok
