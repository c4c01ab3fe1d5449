"""Text tables of run metrics (the terminal output of ``heli-mj run|compare``)."""

from __future__ import annotations

import math
from typing import Sequence

COLUMNS = (
    ("IAE θ", "iae", "pitch", "rad·s"),
    ("IAE φ", "iae", "yaw", "rad·s"),
    ("IAE", "iae", "total", "rad·s"),
    ("max abs e θ", "max_error", "pitch", "rad"),
    ("max abs e φ", "max_error", "yaw", "rad"),
    ("TV Vp", "tv", "Vp", "V/s"),
    ("TV Vy", "tv", "Vy", "V/s"),
    ("HF Vp", "hf_share", "Vp", "1"),
    ("HF Vy", "hf_share", "Vy", "1"),
    ("energy", "energy", "total", "V²·s"),
    ("sat Vp", "saturation", "Vp", "s"),
    ("sat Vy", "saturation", "Vy", "s"),
)


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.4g}"


def metrics_table(summaries: Sequence[dict], markdown: bool = False) -> str:
    """One row per controller (and environment) of run summaries (``RunResult.summary()``
    or a ``metrics.json``), the columns of :data:`COLUMNS`."""
    head = ["controller", "plant", "status"] + [f"{c[0]} [{c[3]}]" for c in COLUMNS]
    rows = []
    for r in summaries:
        envs = r["envs"]
        for i, m in enumerate(envs):
            status = (
                m["status"] if m["status"] == "ok" else f"{m['status']} t={m['fail_time']:.3g}s ({m['fail_reason']})"
            )
            label = r["controller"] if len(envs) == 1 else f"{r['controller']}[{i}]"
            rows.append([label, r["plant"], status] + [_fmt(m.get(key, {}).get(part)) for _, key, part, _ in COLUMNS])
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        return "\n".join(lines)
    widths = [max(len(h), *(len(row[j]) for row in rows)) for j, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if j < 3 else f"{{:>{w}}}" for j, w in enumerate(widths))
    lines = [fmt.format(*head), "-" * (sum(widths) + 2 * (len(widths) - 1))]
    lines += [fmt.format(*row) for row in rows]
    return "\n".join(lines)
