"""How long the Aero's fit windows should be: ``bench_real_rig.py`` results for several ``--fit-window``, side by side.

``for w in 1 2 2.5 3 3.5 4 5; do python benchmarks/bench_real_rig.py --data DIR --fit-window $w --max-iter 25
--out fw$w.json; done`` (the committed study adds the default run, ``benchmarks/real_rig.json``: 3.5 s, 60
iterations at most), then ``python benchmarks/fit_window.py fw*.json --out benchmarks/fit_window.json --md
benchmarks/fit_window.md``.

Each result is a full leave-one-experiment-out run (calibrate on the other experiments with windows of that
length, predict the left-out logs with 1-s windows, free runs and each closed-loop log's own controller). This
script only reads them: it gathers, per fit window, the pooled figures the issue's goals are stated in, the
pitch and yaw dissipation the folds take, and a score that weighs the six pooled prediction errors alike (the
geometric mean of each over its value at the shortest window), and names the window with the lowest score.
The predictions are deterministic (independent of threads and load); the fit times are not.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from heli_mj.io import atomic_write_json, atomic_write_text  # noqa: E402

KEYS = ("closed loop θ", "closed loop φ", "windows θ", "windows φ", "free run θ", "free run φ")
"""The six pooled prediction errors the score weighs alike (mrad)."""


def row(path: Path) -> dict:
    r = json.loads(path.read_text(encoding="utf-8"))
    s, cl = r["summary"], r["closed_loop"]["plants"]["heli_mj"]
    errors = [*cl["rms"], *s["window_rms"]["heli_mj"], *s["free_run_open_loop"]["heli_mj"]]
    folds = r["folds"]
    pd = {g["log"]: g["closed_loop"]["heli_mj"]["rms"] for g in r["logs"] if g["log"].endswith("/pd")}
    return {
        "result": path.name,
        "commit": r["commit"],
        "fit_window_s": r["settings"].get("fit_window_s", r["settings"]["window_s"]),
        "max_iter": r["settings"]["max_iter"],
        "errors_mrad": dict(zip(KEYS, [1e3 * v for v in errors])),
        "iae_worst": cl["iae_worst"],
        "pd_rms_mrad": {k: [1e3 * v for v in p] for k, p in pd.items()},
        "folds_converged": sum(f["fit_status"] == "identified" for f in folds),
        "folds": len(folds),
        "fit_all": {k: r["fit_all"][k] for k in ("status", "seconds", "iterations")},
    } | {n: [min(f["params"][n] for f in folds), max(f["params"][n] for f in folds)] for n in ("Bp", "Fp", "By", "Fy")}


def gather(paths: list[Path]) -> dict:
    rows = sorted((row(p) for p in paths), key=lambda x: (x["fit_window_s"], x["max_iter"]))
    base = rows[0]["errors_mrad"]
    for x in rows:
        x["score"] = math.exp(sum(math.log(x["errors_mrad"][k] / base[k]) for k in KEYS) / len(KEYS))
    best = min(rows, key=lambda x: x["score"])
    return {"rows": rows, "best": {"fit_window_s": best["fit_window_s"], "max_iter": best["max_iter"]}}


def render(g: dict) -> str:
    lines = [
        "# The Aero's fit window, chosen by prediction on logs left out",
        "",
        "`python benchmarks/fit_window.py fw*.json --out benchmarks/fit_window.json --md benchmarks/fit_window.md` "
        "over `bench_real_rig.py --fit-window S` results (commit " + ", ".join(sorted({x["commit"] for x in g["rows"]}))
        + "). Every figure is a left-out prediction (1-s windows, free runs, each closed-loop log's own controller), "
        "pooled over the folds, in mrad; the score is the geometric mean of the six over their values at the "
        "shortest window (lower is better).",
        "",
        "| fit window [s] | max iter | closed loop θ, φ | IAE worst θ, φ | windows θ, φ | free run θ, φ | score "
        "| folds converged | all logs: status, s | Bp [1e-3 N·m·s] | Fp [mN·m] | By [1e-3 N·m·s] | Fy [mN·m] |",
        "|---:|---:|---|---|---|---|---:|---|---|---|---|---|---|",
    ]
    def span(v) -> str:
        return f"{1e3 * v[0]:.2g}–{1e3 * v[1]:.2g}"

    for x in g["rows"]:
        e = x["errors_mrad"]

        def pair(a: str, b: str, e=e) -> str:
            return f"{e[a]:.3g}, {e[b]:.3g}"

        lines.append(
            f"| {x['fit_window_s']:g} | {x['max_iter']} | {pair('closed loop θ', 'closed loop φ')} | "
            f"{100 * x['iae_worst'][0]:.0f} %, {100 * x['iae_worst'][1]:.0f} % | {pair('windows θ', 'windows φ')} | "
            f"{pair('free run θ', 'free run φ')} | {x['score']:.3f} | {x['folds_converged']} of {x['folds']} | "
            f"{x['fit_all']['status']}, {x['fit_all']['seconds']:.0f} | {span(x['Bp'])} | {span(x['Fp'])} | "
            f"{span(x['By'])} | {span(x['Fy'])} |"
        )
    b = g["best"]
    lines += ["", f"Lowest score: fit windows of {b['fit_window_s']:g} s ({b['max_iter']} iterations at most).", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    from heli_mj.cli.parser import Parser

    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", help="bench_real_rig.py result JSONs")
    ap.add_argument("--out", help="write the table as JSON here")
    ap.add_argument("--md", help="write the Markdown here")
    args = ap.parse_args(argv)
    paths = [Path(p) for p in args.results]
    for p in paths:
        if not p.is_file():
            print(f"fit_window: {p}: no such result", file=sys.stderr)
            return 2
    g = gather(paths)
    text = render(g)
    if args.out:
        atomic_write_json(args.out, g)
    if args.md:
        atomic_write_text(args.md, text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
