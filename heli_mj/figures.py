"""Thesis-style figures with matplotlib's non-interactive Agg backend (no display needed)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)  # never needs a display; leaves a backend chosen earlier alone
    from matplotlib.figure import Figure

    return Figure


def _save(fig, path: Path) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    os.replace(tmp, path)
    return path


def convergence_figure(history: Sequence[Sequence[float]], path: str | os.PathLike, title: str = "") -> Path:
    """Best and mean cost per iteration (thesis Figures 5-11 / 5-12)."""
    Figure = _pyplot()
    h = np.asarray(history, dtype=float).reshape(-1, 4)
    it = np.arange(1, h.shape[0] + 1)
    fig = Figure(figsize=(6.4, 3.6))
    ax = fig.add_subplot()
    ax.plot(it, h[:, 0], label="best cost", lw=2)
    ax.plot(it, h[:, 1], label="mean personal best", lw=1, alpha=0.7)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective")
    ax.set_title(title or "objective function minimised")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return _save(fig, Path(path))
