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
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}")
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
        with open(tmp, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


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
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{metrics}: not valid JSON ({exc})") from None
    if not isinstance(summary, dict):
        raise InputError(f"{metrics}: expected a JSON object")
    try:
        with np.load(series, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile, EOF and format errors all mean a damaged file
        raise InputError(f"{series}: unreadable ({type(exc).__name__}: {exc})") from None
    return LoadedRun(root, summary, arrays)
