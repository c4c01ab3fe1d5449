"""Files: one atomic writer for everything heli-mj writes, and saving / loading runs.

Every file goes through :func:`atomic_write` (or its text / bytes / JSON / npz
shortcuts): it is written to a temporary file in the target's folder, flushed
to disk and renamed over the target, so a reader never sees half a file and a
crash leaves the old one. The temporary file is removed on any failure
(including ``KeyboardInterrupt``), and the final file gets the permissions the
user's umask gives a new file (``0o666 & ~umask``), not ``mkstemp``'s 0600.

A run folder (``heli-mj run --out DIR``) holds ``metrics.json``,
``timeseries.npz``, ``timeseries.csv`` and ``scenario.toml``; :func:`save_run`
writes it and :func:`load_run` reads it back for figures and reports.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Callable, Iterator

import numpy as np

from heli_mj.errors import InputError, MissingFileError

__all__ = [
    "RUN_FILES",
    "LoadedRun",
    "atomic_path",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_npz",
    "atomic_write_text",
    "check_target",
    "load_run",
    "save_run",
]

RUN_FILES = ("metrics.json", "timeseries.npz", "timeseries.csv", "scenario.toml")


def _umask() -> int:
    """The process umask, read without changing it where the OS allows."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)  # no read-only way elsewhere: set and restore at once
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` for a writer that takes a file name (matplotlib, rerun, ffmpeg).

    It keeps ``path``'s suffix (writers pick the format from it); on success the
    file replaces ``path`` with the umask's permissions, on failure it is removed.
    """
    target = Path(path)
    if target.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder; give a file name", str(target))
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}")
    except OSError as exc:  # name the file asked for, not the temporary one
        raise type(exc)(exc.errno, exc.strerror, str(target)) from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success it replaces ``path``, on failure it is removed.

    ``mode`` is ``"w"`` (text, UTF-8) or ``"wb"``.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as tmp:
        try:
            with open(tmp, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as fh:
                yield fh
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:  # a full disk, a file-size limit: name the file asked for, not the temporary one
            if exc.filename not in (None, str(tmp)):
                raise
            raise type(exc)(exc.errno, exc.strerror or str(exc), os.fspath(path)) from None


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_write(path, "w") as fh:
        fh.write(text)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def atomic_write_json(path: str | os.PathLike, body) -> None:
    """Write ``body`` as indented JSON (and a final newline) atomically."""
    atomic_write_text(path, json.dumps(body, indent=2) + "\n")


def atomic_write_npz(path: str | os.PathLike, compressed: bool = False, **arrays: np.ndarray) -> None:
    """Write arrays as ``.npz`` atomically."""
    save: Callable = np.savez_compressed if compressed else np.savez
    buf = io.BytesIO()
    save(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def check_target(path: str | os.PathLike, what: str, *, folder: bool = False, parents: bool = True) -> Path:
    """Check, before any work, that ``path`` can be written; an InputError (one line) says why not.

    Args:
      path: the output file, or folder with ``folder=True``.
      what: how the user named it, for the message (``--out``, ``--rrd``).
      folder: the target is a folder (created with its parents when missing).
      parents: missing parent folders will be created by the writer; False:
        the parent must exist.

    Nothing is created here.
    """
    target = Path(path)
    label = f"{what} {os.fspath(path)}"
    try:
        if target.exists():
            if folder and not target.is_dir():
                raise InputError(f"{label}: is a file, not a folder")
            if not folder and target.is_dir():
                raise InputError(f"{label}: is a folder; give a file name")
            where = target if folder else target.parent
        else:
            where, missing = target.parent, []
            while not where.exists():
                missing.append(where)
                where = where.parent
            if not where.is_dir():
                raise InputError(f"{label}: {where} is a file, not a folder")
            if missing and not parents:
                raise InputError(f"{label}: folder {missing[0]} does not exist; create it first")
    except InputError:
        raise
    except ValueError as exc:  # an embedded NUL byte
        raise InputError(f"{what} {os.fspath(path)!r}: not a valid path ({exc})") from None
    if not os.access(where, os.W_OK | os.X_OK):
        raise InputError(f"{label}: cannot write in {where} (permission denied)")
    return target


# ------------------------------------------------------------------ runs
def save_run(result, out_dir: str | os.PathLike, prefix: str = "") -> Path:
    """Write a :class:`~heli_mj.runner.RunResult` as metrics.json, timeseries.npz and .csv, scenario.toml."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / f"{prefix}metrics.json", result.summary())
    atomic_write_text(out / f"{prefix}scenario.toml", result.setup.to_toml())
    atomic_write_npz(out / f"{prefix}timeseries.npz", compressed=True, **result.arrays())
    atomic_write_text(out / f"{prefix}timeseries.csv", result.csv_text())
    return out


@dataclass(frozen=True)
class LoadedRun:
    """A run folder read back.

    Attributes:
      path: the folder.
      summary: ``metrics.json`` (scenario, controller, plant, per-environment metrics).
      arrays: ``timeseries.npz`` (``t``, ``state``, ``reference``, ``volts``, ``signal_*`` …).
    """

    path: Path
    summary: dict
    arrays: dict[str, np.ndarray]

    @property
    def controller(self) -> str:
        return str(self.summary.get("controller", self.path.name))


def load_run(folder: str | os.PathLike) -> LoadedRun:
    """Read a folder written by :func:`save_run` (``heli-mj run --out``)."""
    root = Path(folder)
    metrics, series = root / "metrics.json", root / "timeseries.npz"
    for f in (metrics, series):
        if not f.is_file():
            raise MissingFileError(f"{root} is not a run folder: {f.name} not found")
    try:
        summary = json.loads(metrics.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InputError(f"{metrics}: not valid JSON ({_one_line(exc)})") from None
    if not isinstance(summary, dict):
        raise InputError(f"{metrics}: expected a JSON object")
    try:
        with np.load(series, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile, EOF and format errors all mean a damaged file
        raise InputError(f"{series}: unreadable ({type(exc).__name__}: {_one_line(exc)})") from None
    _check_summary(metrics, summary)
    _check_arrays(series, arrays, len(summary["envs"]))
    return LoadedRun(root, summary, arrays)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:300]


_STATUS = ("ok", "diverged", "stopped")


def _check_summary(path: Path, s: dict) -> None:
    """The fields of ``metrics.json`` that reports read, with their types (InputError naming the first bad one)."""

    def bad(field: str, want: str):
        return InputError(f"{path}: {field} must be {want}, got {json.dumps(_get(s, field))[:80]}")

    for key in ("scenario", "controller", "plant"):
        if not isinstance(s.get(key), str):
            raise bad(key, "a string")
    for key in ("duration", "control_rate", "dt"):
        v = s.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < float("inf")):
            raise bad(key, "a number > 0")
    envs = s.get("envs")
    if not isinstance(envs, list) or not envs:
        raise bad("envs", "a non-empty list of environments")
    for i, env in enumerate(envs):
        where = f"envs[{i}]"
        if not isinstance(env, dict):
            raise bad(where, "an object")
        if env.get("status") not in _STATUS:
            raise bad(f"{where}.status", " or ".join(_STATUS))
        ft = env.get("fail_time")
        if env["status"] == "diverged" and (isinstance(ft, bool) or not isinstance(ft, (int, float))):
            raise bad(f"{where}.fail_time", "a number for a diverged environment")
        if env.get("fail_reason") is not None and not isinstance(env["fail_reason"], str):
            raise bad(f"{where}.fail_reason", "a string or null")
        for name, value in env.items():
            if name in ("status", "fail_time", "fail_reason"):
                continue
            if not isinstance(value, dict) or not all(
                v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in value.values()
            ):
                raise bad(f"{where}.{name}", "an object of numbers (or null)")


def _get(s: dict, field: str):
    """``s``'s value at a dotted ``field`` with ``[i]`` indices (None where it is missing)."""
    cur = s
    for part in field.replace("[", ".").replace("]", "").split("."):
        if isinstance(cur, dict):
            cur = cur.get(part)
        elif isinstance(cur, list) and part.isdigit() and int(part) < len(cur):
            cur = cur[int(part)]
        else:
            return None
    return cur


def _check_arrays(path: Path, arrays: dict[str, np.ndarray], n: int) -> None:
    """The arrays of ``timeseries.npz`` reports read, with shapes consistent with ``n`` environments."""
    t = arrays.get("t")
    if t is None or t.ndim != 1 or t.size < 1:
        raise InputError(f"{path}: needs 't', the tick times (T,)")
    shapes = {
        "t": (t.size,),
        "state": (t.size, n, 4),
        "reference": (t.size, 2),
        "reference_rate": (t.size, 2),
        "volts": (t.size, n, 2),
        "disturbance": (t.size, 2),
    }
    for name in list(arrays):
        if name.startswith("signal_"):
            shapes[name] = (t.size, n, 2)
    for name, shape in shapes.items():
        a = arrays.get(name)
        if a is None:
            raise InputError(f"{path}: has no array {name!r}; is it a folder written by heli-mj run --out?")
        if a.shape != shape or a.dtype.kind not in "fiu":
            raise InputError(
                f"{path}: {name} must be numbers of shape {shape} (T ticks, {n} environments as in metrics.json), "
                f"got {a.dtype} {a.shape}"
            )
