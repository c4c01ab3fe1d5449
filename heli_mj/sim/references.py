"""Reference trajectories and disturbance torques of a scenario, evaluated on a time grid.

:func:`axis_reference` gives one axis' reference and its first two derivatives for each reference type
(``sine``, ``step``, ``square``, ``smooth_step``, ``file``: a CSV read by :func:`read_reference_csv`);
:func:`disturbance_torques` the external torques of a scenario's ``[disturbance]`` table. Both take the
scenario's own dataclasses (:mod:`heli_mj.sim.scenario`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from heli_mj.errors import MissingFileError, ScenarioError

REFERENCE_LIMIT = 1e6
"""Largest magnitude of a reference's angles (rad), rates (rad/s) and phases: beyond it, its derivatives overflow."""
_READ: OrderedDict[tuple[bytes, str], tuple[np.ndarray, np.ndarray]] = OrderedDict()
"""The columns of the reference files read last, by their bytes' digest and the axis (a scenario's file is read at
its load and again on every time grid it is resolved on): a file whose bytes changed is read again."""
_READ_BYTES = 64 << 20
"""At most this many bytes of columns are kept (the oldest go first; a larger file's are not kept)."""
_READ_LOCK = threading.Lock()


def axis_reference(r, t: np.ndarray, axis: str, base: Path | None):
    """``q_d, q̇_d, q̈_d`` of one axis at times ``t`` ``(T,)`` s, each ``(T,)`` rad, rad/s, rad/s².

    ``r`` is the axis' :class:`~heli_mj.sim.scenario.AxisReference`; ``axis`` its name (``pitch``, ``yaw``);
    ``base`` the folder a relative ``file`` is read from (None: the working directory).
    """
    z = np.zeros_like(t)
    if r.type == "sine":
        w = r.frequency
        arg = w * t + r.phase
        sin = np.sin(arg)
        return r.offset + r.amplitude * sin, r.amplitude * w * np.cos(arg), -r.amplitude * w * w * sin
    if r.type == "step":
        return r.offset + np.where(t >= r.time, r.value, 0.0), z, z.copy()
    if r.type == "square":
        phase = np.mod(t, r.period) < 0.5 * r.period
        return r.offset + np.where(phase, r.amplitude, -r.amplitude), z, z.copy()
    if r.type == "smooth_step":
        u = np.clip((t - r.time) / r.rise, 0.0, 1.0)
        inside = (t > r.time) & (t < r.time + r.rise)
        pos = 10 * u**3 - 15 * u**4 + 6 * u**5
        vel = np.where(inside, (30 * u**2 - 60 * u**3 + 30 * u**4) / r.rise, 0.0)
        acc = np.where(inside, (60 * u - 180 * u**2 + 120 * u**3) / r.rise**2, 0.0)
        return r.offset + r.value * pos, r.value * vel, r.value * acc
    # file
    path = Path(r.file)
    if not path.is_absolute():
        path = (base or Path.cwd()) / path
    ts, ys = read_reference_csv(path, axis)
    pos = np.interp(t, ts, ys)
    h = max(1e-4, float(np.min(np.diff(ts))) / 2)
    vel = (np.interp(t + h, ts, ys) - np.interp(t - h, ts, ys)) / (2 * h)
    acc = (np.interp(t + h, ts, ys) - 2 * pos + np.interp(t - h, ts, ys)) / (h * h)
    return r.offset + pos, vel, acc


def read_reference_csv(path: Path, axis: str) -> tuple[np.ndarray, np.ndarray]:
    """The columns ``t`` (s) and ``axis`` (rad) of a reference CSV file, checked: read-only arrays, the same ones
    again while the file's bytes are the same."""
    if not path.is_file():
        raise MissingFileError(f"reference.{axis}.file: file not found: {path}")
    where = f"reference.{axis}.file: {path}"
    raw = path.read_bytes()
    key = (hashlib.blake2b(raw, digest_size=16).digest(), axis)
    with _READ_LOCK:
        if key in _READ:
            _READ.move_to_end(key)
            return _READ[key]
    columns = _read_columns(raw, axis, where)
    for c in columns:
        c.flags.writeable = False  # shared by every caller that reads these bytes
    if 2 * columns[0].nbytes <= _READ_BYTES:
        with _READ_LOCK:
            _READ[key] = columns
            while sum(2 * c[0].nbytes for c in _READ.values()) > _READ_BYTES:
                _READ.popitem(last=False)
    return columns


def _read_columns(raw: bytes, axis: str, where: str) -> tuple[np.ndarray, np.ndarray]:
    """:func:`read_reference_csv` on a file's bytes ``raw``, named ``where`` in its messages."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(f"{where}:{line}: not UTF-8 text (byte 0x{raw[exc.start]:02x}); save it as UTF-8") from None
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise ScenarioError(f"{where}: not a readable CSV file ({exc})") from None
    header, rows = (rows[0], [row for row in rows[1:] if row]) if rows else ([], [])  # csv.DictReader's rows
    if not rows or "t" not in header or axis not in header:
        raise ScenarioError(f"{where} needs a header with columns 't' and '{axis}'")
    ts, ys = _columns(rows, header, ("t", axis), where)
    if ts.size < 2 or not (np.all(np.isfinite(ts)) and np.all(np.diff(ts) > 0)):
        raise ScenarioError(f"{where}: needs two rows or more, and 't' must increase and be finite")
    if not np.all(np.abs(ys) <= REFERENCE_LIMIT):  # NaN too
        raise ScenarioError(f"{where}: column {axis!r} must be finite numbers within ±{REFERENCE_LIMIT:g} rad")
    return ts, ys


def _columns(rows: list[list[str]], header: list[str], names: tuple[str, ...], where: str) -> list[np.ndarray]:
    """The columns ``names`` of a CSV file's rows after its ``header`` (a name given twice: its last column), each
    cell as Python's ``float`` reads it; the first cell it cannot read (or one a row lacks), row by row, is named
    by its line."""
    at = [len(header) - 1 - header[::-1].index(name) for name in names]
    cells = [[row[k] if k < len(row) else None for row in rows] for k in at]
    try:
        return [np.fromiter(map(float, column), dtype=float, count=len(rows)) for column in cells]
    except (TypeError, ValueError, OverflowError):
        for i in range(len(rows)):
            for name, column in zip(names, cells):
                try:
                    float(column[i])
                except (TypeError, ValueError, OverflowError):
                    got = "nothing" if column[i] is None else repr(column[i])
                    raise ScenarioError(f"{where}:{i + 2}: column {name!r} must be a number, got {got}") from None
        raise


def disturbance_torques(d, t: np.ndarray) -> np.ndarray:
    """``d(t)`` ``(T, 2)`` N·m of the scenario's :class:`~heli_mj.sim.scenario.Disturbance` ``d`` at times ``t``."""
    t = np.asarray(t, dtype=float)
    on = ((t > d.start) & (t < d.stop))[:, None]
    if d.type == "none":
        return np.zeros((t.size, 2))
    if d.type == "sine":
        val = np.array(d.amplitude) * np.sin(np.outer(t, d.frequency) + np.array(d.phase))
    else:
        val = np.broadcast_to(np.array(d.value, dtype=float), (t.size, 2))
    return np.where(on, val, 0.0)
