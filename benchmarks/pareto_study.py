"""The IAE–chattering fronts of sta and fsmc, and nominal- vs robust-tuned knee gains on 1000 perturbed plants.

    python benchmarks/pareto_study.py [--root results/pareto] [--particles 50] [--iters 100] [--robust 8,0.2]
                                      [--campaign-n 1000] [--threads 2] [--docs]

Runs, through the CLI (each command is printed as a user would type it, and a
step whose output exists is skipped, so the script can be re-run after a
crash):

1. ``heli-mj tune --optimizer nsga2 --objectives iae,tv`` for sta and fsmc on
   ``thesis_sine``, tuned on the ``analytic-thrust`` twin (the front is then
   re-evaluated on the MuJoCo thrust plant by the command itself);
2. the same with ``--robust N,SPREAD`` (mean over N plants of the Monte-Carlo
   perturbation, seed 1);
3. ``heli-mj montecarlo`` on the MuJoCo thrust plant (seed 0: other plants
   than the robust tuning's) with the thesis' gains, the nominal knee and the
   robust knee of each controller;

then prints the Markdown tables of ``docs/thesis_reproduction.md`` and, with
``--docs``, writes ``docs/img/pareto_*.png`` and copies the fronts and knee
gains to ``docs/tuned/<controller>_nsga2/`` and ``docs/tuned/<controller>_robust/``.
"""

from __future__ import annotations

import contextlib
import io
import json
import shlex
import shutil
import sys
from pathlib import Path

import numpy as np

from heli_mj import cli
from heli_mj.io import atomic_write_text
from heli_mj.tuning.moo import log_ticks, non_dominated, pareto_figure, read_pareto

REPO = Path(__file__).resolve().parents[1]
CONTROLLERS = ("sta", "fsmc")
LABEL = {"sta": "super-twisting (sta)", "fsmc": "fuzzy SMC (fsmc)"}
COLOR = {"sta": "C0", "fsmc": "C3"}


def heli(argv: list[str], capture: Path | None = None) -> None:
    """``heli-mj ARGV`` in this process (printed first); its stdout saved to ``capture`` when given."""
    print("$ heli-mj " + " ".join(shlex.quote(a) for a in argv), flush=True)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = cli.main(argv)
    if code != 0:
        raise SystemExit(f"heli-mj {' '.join(argv)} exited with {code}")
    if capture is not None:
        atomic_write_text(capture, buf.getvalue())


def tune(root: Path, name: str, args, robust: bool) -> Path:
    out = root / (f"{name}_robust" if robust else name)
    if (out / "tune.json").is_file():
        return out
    argv = ["tune", "--controller", name, "--scenario", "thesis_sine", "--plant", "analytic-thrust",
            "--optimizer", "nsga2", "--objectives", "iae,tv", "--particles", str(args.particles),
            "--iters", str(args.iters), "--seed", "0", "--threads", str(args.threads), "--quiet", "--json"]  # fmt: skip
    if robust:
        argv += ["--robust", args.robust, "--robust-stat", "mean"]
    if (out / "checkpoint.npz").is_file():
        argv = ["tune", "--resume", str(out), "--quiet", "--json"]
    else:
        argv += ["--out", str(out)]
    heli(argv, capture=out / "tune.json")
    return out


def campaign(root: Path, name: str, label: str, gains: Path | None, args) -> Path:
    out = root / "mc" / f"{name}_{label}"
    if (out / "campaign.json").is_file():
        return out
    argv = ["montecarlo", "--controller", name, "--scenario", "thesis_sine", "--n", str(args.campaign_n),
            "--spread", "0.2", "--seed", "0", "--threads", str(args.threads), "--out", str(out), "--json"]  # fmt: skip
    if gains is not None:
        argv += ["--gains", str(gains)]
    heli(argv)
    return out


# --------------------------------------------------------------- analysis
def front(folder: Path, thrust: bool = True) -> dict:
    """A front from ``pareto.csv`` (on MuJoCo thrust, or on the tuning plant) and the run's JSON summary."""
    cols = read_pareto(folder / "pareto.csv")
    suffix = "_thrust" if thrust else ""
    summary = json.loads((folder / "tune.json").read_text())
    refs = {k: v["objectives_on_thrust" if thrust else "objectives"] for k, v in summary["references"].items()}
    return {
        "F": np.column_stack([cols["iae" + suffix], cols["tv" + suffix]]),
        "knee": int(np.flatnonzero(cols["knee"])[0]),
        "refs": {k: np.array([v["iae"], v["tv"]]) for k, v in refs.items()},
        "summary": summary,
    }


def attained_tv(F: np.ndarray, iae: np.ndarray) -> np.ndarray:
    """Lowest TV the front reaches with an IAE at most ``iae`` (inf below its smallest IAE)."""
    order = np.argsort(F[:, 0])
    best = np.minimum.accumulate(F[order, 1])
    idx = np.searchsorted(F[order, 0], iae, side="right") - 1
    return np.where(idx >= 0, best[np.maximum(idx, 0)], np.inf)


def dominated_by(points: np.ndarray, F: np.ndarray) -> np.ndarray:
    """For each of ``points``, whether some row of ``F`` dominates it."""
    return np.array([((F <= p).all(axis=1) & (F < p).any(axis=1)).any() for p in np.atleast_2d(points)])


def where_better(a: np.ndarray, b: np.ndarray) -> list[tuple[float, float]]:
    """IAE intervals (on a log grid over both fronts' range) where front ``a`` attains a lower TV than ``b``."""
    lo = max(a[:, 0].min(), b[:, 0].min())
    hi = min(a[:, 0].max(), b[:, 0].max())
    if not lo < hi:
        return []  # no common IAE range
    grid = np.geomspace(lo, hi, 4000)
    better = attained_tv(a, grid) < attained_tv(b, grid)
    edges = np.flatnonzero(np.diff(np.r_[False, better, False].astype(int)))  # starts, ends alternate
    return [(grid[i], grid[j - 1]) for i, j in zip(edges[::2], edges[1::2])]


def fmt_point(p) -> str:
    return f"({p[0]:.4f}, {p[1]:.3g})"


def fronts_table(fr: dict) -> str:
    rows = [
        "| controller | front points | IAE range [rad·s] | TV range [V/s] | knee (IAE, TV) "
        "| lowest TV with IAE ≤ 1.01 × best | thesis' gains (IAE, TV) | dominated by the front? "
        "| front's TV at the thesis' IAE | front's IAE at the thesis' TV |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, f in fr.items():
        F = f["F"]
        th = f["refs"]["thesis"]
        eq = F[F[:, 0] <= 1.01 * F[:, 0].min()]
        eq = eq[np.argmin(eq[:, 1])]
        tv_at = attained_tv(F, np.array([th[0]]))[0]
        at_tv = F[F[:, 1] <= th[1], 0]
        n_dom = int(((F <= th).all(axis=1) & (F < th).any(axis=1)).sum())
        tv_text = "—" if not np.isfinite(tv_at) else f"{tv_at:.3g} ({th[1] / tv_at:.2g}× lower)"
        rows.append(
            f"| {name} | {len(F)} | {F[:, 0].min():.4f} – {F[:, 0].max():.3g} | {F[:, 1].min():.3g} – "
            f"{F[:, 1].max():.4g} | {fmt_point(F[f['knee']])} | {fmt_point(eq)} | {fmt_point(th)} | "
            f"{'yes' if dominated_by(th, F)[0] else 'no'} "
            f"({n_dom} points dominate it) | {tv_text} | "
            f"{f'{at_tv.min():.4f}' if at_tv.size else '—'} |"
        )
    return "\n".join(rows)


def campaign_rows(runs: list[tuple[str, str, Path]]) -> str:
    rows = [
        "| controller | gains | failed | IAE p5 | IAE p50 | IAE p95 | IAE max | TV p5 | TV p50 | TV p95 | TV max |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, label, d in runs:
        s = json.loads((d / "campaign.json").read_text())
        iae, tv = s["iae"], s["tv"]
        rows.append(
            f"| {name} | {label} | {s['failed']} ({100 * s['failure_rate']:.1f} %) | {iae['p5']:.4f} | "
            f"{iae['p50']:.4f} | {iae['p95']:.4f} | {iae['max']:.3g} | {tv['p5']:.3g} | {tv['p50']:.3g} | "
            f"{tv['p95']:.3g} | {tv['max']:.3g} |"
        )
    return "\n".join(rows)


def knee_rows(root: Path) -> str:
    rows = ["| run | gains [C1, C2, K1, K2, K3, K4] | objectives on the twin | on MuJoCo thrust (same plants) |",
            "|---|---|---|---|"]  # fmt: skip
    for name in CONTROLLERS:
        for tag in ("", "_robust"):
            k = json.loads((root / f"{name}{tag}" / "knee_gains.json").read_text())
            gains = ", ".join(f"{v:.4g}" for v in k["gains"].values())
            vals = ", ".join(f"{n} {v:.4g}" for n, v in k["values"].items())
            thr = ", ".join(f"{n} {v:.4g}" for n, v in k["values_on_thrust"].items())
            where = f"mean over {k['robust']['plants']} plants ±{100 * k['robust']['spread']:g} %" if tag else "nominal"
            rows.append(f"| {name}{tag or ' (nominal)'} | [{gains}] | {vals} ({where}) | {thr} |")
    return "\n".join(rows)


# ----------------------------------------------------------------- figures
def figures(fr: dict, runs: list[tuple[str, str, Path]], img: Path) -> None:
    fronts = [{"label": f"{LABEL[n]}", "F": f["F"], "knee": f["knee"], "color": COLOR[n]} for n, f in fr.items()]
    marks = {}
    for n, f in fr.items():
        for ref, marker in (("thesis", "s"), ("PSO, iae only", "D")):
            if ref in f["refs"]:
                marks[f"{n}: {'thesis gains' if ref == 'thesis' else 'PSO, IAE only (docs/tuned)'}"] = {
                    "F": f["refs"][ref], "color": COLOR[n], "marker": marker}  # fmt: skip
    s = next(iter(fr.values()))["summary"]
    title = (f"NSGA-II fronts on thesis_sine, re-evaluated on MuJoCo thrust (tuned on the twin, "
             f"{s['population']} × {s['generations']})")  # fmt: skip
    pareto_figure(fronts, marks, ("iae", "tv"), img / "pareto_fronts.png", title=title, log=True, legend_outside=True)
    lo = min(f["F"][:, 0].min() for f in fr.values())
    pareto_figure(fronts, marks, ("iae", "tv"), img / "pareto_fronts_zoom.png", title=title + ": low-IAE end",
                  log=(False, True), limits=((0.995 * lo, 0.30), None), legend_outside=True)  # fmt: skip
    from heli_mj.viz.figures import agg_figure, save_figure

    Figure = agg_figure()
    fig = Figure(figsize=(10.0, 4.2))
    axes = fig.subplots(1, 2)
    labels, iae, tv = [], [], []
    for name, label, d in runs:
        body = np.genfromtxt(d / "environments.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
        ok = body["status"] == "ok"
        labels.append(f"{name}\n{label.replace(' gains', '').replace(' ', chr(10))}")
        iae.append(body["iae"][ok])
        tv.append(body["tv"][ok])
    for ax, data, title in ((axes[0], iae, "IAE θ+φ [rad·s]"), (axes[1], tv, "TV Vp+Vy [V/s]")):
        ax.boxplot(data, whis=(5, 95), showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.set_yscale("log")
        log_ticks(ax.yaxis)
        ax.set_title(f"{title}: {len(body)} plants ±20 % (whiskers p5–p95)", fontsize=9)
        ax.grid(True, which="both", axis="y", alpha=0.3)
    save_figure(fig, img / "pareto_campaigns.png")


def main(argv=None) -> int:
    from heli_mj.argtypes import positive_int
    from heli_mj.cli.parser import Parser

    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="results/pareto", type=Path)
    ap.add_argument("--particles", type=positive_int, default=50)
    ap.add_argument("--iters", type=positive_int, default=100)
    ap.add_argument("--robust", default="8,0.2")
    ap.add_argument("--campaign-n", type=positive_int, default=1000)
    ap.add_argument("--threads", type=positive_int, default=2)
    ap.add_argument("--docs", action="store_true", help="write docs/img/pareto_*.png and docs/tuned/*_nsga2|_robust")
    ap.add_argument("--docs-dir", type=Path, default=REPO / "docs", help="the docs folder --docs writes into")
    args = ap.parse_args(argv)
    root = args.root
    folders = {(n, r): tune(root, n, args, r) for n in CONTROLLERS for r in (False, True)}
    runs = []
    for n in CONTROLLERS:
        runs.append((n, "thesis gains", campaign(root, n, "thesis", None, args)))
        runs.append(
            (n, "nominal knee", campaign(root, n, "nominal_knee", folders[(n, False)] / "knee_gains.json", args))
        )
        runs.append((n, "robust knee", campaign(root, n, "robust_knee", folders[(n, True)] / "knee_gains.json", args)))
    fr = {n: front(folders[(n, False)]) for n in CONTROLLERS}
    print("\n### Fronts on MuJoCo thrust\n")
    print(fronts_table(fr))
    a, b = fr["fsmc"]["F"], fr["sta"]["F"]
    print(f"\nfsmc front points dominated by the sta front: {int(dominated_by(a, b).sum())} of {len(a)}; "
          f"sta points dominated by the fsmc front: {int(dominated_by(b, a).sum())} of {len(b)}")  # fmt: skip
    for x, y, who in ((a, b, "fsmc"), (b, a, "sta")):
        spans = ", ".join(f"{p:.4g}–{q:.4g}" for p, q in where_better(x, y))
        print(f"IAE ranges where the {who} front reaches a lower TV: {spans or 'none'}")
    both = np.vstack([a, b])
    nd = non_dominated(both)
    print(f"joint front: {int(nd[: len(a)].sum())} fsmc points and {int(nd[len(a) :].sum())} sta points")
    for n, f in fr.items():
        twin = front(folders[(n, False)], thrust=False)["F"]
        rel = np.max(np.abs(twin / f["F"] - 1), axis=0)
        print(f"{n}: largest relative twin–thrust difference on the front: IAE {rel[0]:.1e}, TV {rel[1]:.1e}")
    print("\n### Knee gains\n")
    print(knee_rows(root))
    print("\n### Campaigns (MuJoCo thrust, seed 0)\n")
    print(campaign_rows(runs))
    for n in CONTROLLERS:
        s = json.loads((folders[(n, False)] / "tune.json").read_text())
        r = json.loads((folders[(n, True)] / "tune.json").read_text())
        print(
            f"{n}: nominal run {s['elapsed_s']:.0f} s, {s['env_steps']:.3g} env-steps; robust run "
            f"{r['elapsed_s']:.0f} s, {r['env_steps']:.3g} env-steps; failed candidates "
            f"{s['failed_candidates']} / {r['failed_candidates']}"
        )
    if args.docs:
        img = args.docs_dir / "img"
        figures(fr, runs, img)
        for n in CONTROLLERS:
            for tag in ("_nsga2", "_robust"):
                src = folders[(n, tag == "_robust")]
                dst = args.docs_dir / "tuned" / f"{n}{tag}"
                dst.mkdir(parents=True, exist_ok=True)
                for f in ("pareto.csv", "knee_gains.json", "history.csv", "pareto.png"):
                    shutil.copyfile(src / f, dst / f)
        print(f"\nfigures in {img}, fronts and knee gains in docs/tuned/{{sta,fsmc}}_{{nsga2,robust}}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
