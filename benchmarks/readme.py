"""The speed figures of the README and of the site's performance page, rendered from the benchmarks' results.

    python benchmarks/readme.py            # rewrite them in README.md and docs/performance.md
    python benchmarks/readme.py --check    # exit 1 if either differs from the results

The README's headline sits between its two ``speed:`` markers, the performance page's list between the two
``benchmarks:`` markers of ``docs/performance.md``. Their measured figures are read from
``benchmarks/closed_loop.json``, ``closed_loop_aero.json``, ``twin.json``, ``cli.json`` and ``tune.json`` (each
rewritten by the command named beside it) and compared with the project's speed goals (``_report.GOALS``) as
printed (rounded), so re-running a benchmark and then this script is all the pages need (``make bench`` runs it;
``tests/test_package.py`` and ``tests/test_docs.py`` run ``--check``). The words around them describe the
benchmarks' fixed set-up: ``thesis_sine`` (15 s), at 1 kHz with one physics step per tick, which
``bench_closed_loop.py`` and ``bench_tune.py`` run. It measures nothing.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import textwrap
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

from _report import GOAL_MACHINE_FLOOR_US, GOALS, loaded, stale  # noqa: E402

from heli_mj.cli.parser import Parser  # noqa: E402
from heli_mj.sim.plant import ANALYTIC_PLANTS, PLANTS  # noqa: E402

HERE = Path(__file__).resolve().parent
README = HERE.parent / "README.md"
PERFORMANCE = HERE.parent / "docs" / "performance.md"
BEGIN = "<!-- benchmarks: begin (python benchmarks/readme.py writes this list from benchmarks/*.json) -->"
END = "<!-- benchmarks: end -->"
HEADLINE_BEGIN = "<!-- speed: begin (python benchmarks/readme.py writes this from benchmarks/*.json) -->"
HEADLINE_END = "<!-- speed: end -->"
MUJOCO_PLANTS = tuple(p for p in PLANTS if p not in ANALYTIC_PLANTS)
TICK_S = 1e-3  # the benchmarks' control tick (thesis_sine at 1 kHz, one physics step per tick)


def _load(name: str) -> dict:
    with open(HERE / f"{name}.json", encoding="utf-8") as f:
        return json.load(f)


def _span(values, fmt: str = ".2f") -> str:
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}}" if f"{lo:{fmt}}" == f"{hi:{fmt}}" else f"{lo:{fmt}}–{hi:{fmt}}"


def _wall(seconds: float) -> str:
    return f"{seconds / 60:.1f} minutes" if seconds >= 120 else f"{seconds:.1f} s"


def _para(text: str, first: str = "* ", rest: str = "  ") -> list[str]:
    """``text`` as the pages' wrapped lines: a list item (``first`` = ``"* "``), its continuation (``"  "``) or a
    paragraph (both ``""``)."""
    return textwrap.wrap(text, 100, initial_indent=first, subsequent_indent=rest, break_on_hyphens=False,
                         break_long_words=False)  # fmt: skip


def _sci(x: float) -> str:
    """``1.5·10⁸`` for 1.5e8."""
    mantissa, exponent = f"{x:.2g}".split("e") if "e" in f"{x:.2g}" else (f"{x:.2g}", "0")
    sup = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
    return f"{mantissa}·10{str(int(exponent)).translate(sup)}"


def _threads(k: int) -> str:
    return "one thread" if k == 1 else f"{k} threads"


def _within(value: float, goal: float, fmt: str) -> bool:
    """Whether ``value``, as the list prints it (``fmt``), is within ``goal``."""
    return float(f"{value:{fmt}}") <= goal


def _one(rows: list[dict], what: str, **match) -> dict:
    """The row of ``rows`` matching every ``match``; a missing one is an error naming the result file."""
    for row in rows:
        if all(row.get(k) == v for k, v in match.items()):
            return row
    raise SystemExit(f"benchmarks/{what}.json has no row with {match}: re-run its benchmark")


STALE = "The code it measures has changed since that commit: re-run the benchmark for today's figures."
"""The sentence that marks a result older than the code (``_report.stale``)."""
STALE_SOME = "The code measured has changed since some of those commits: re-run the benchmarks for today's figures."
"""The same for a sentence naming several results."""


def _measured(r: dict, unknown: list) -> str:
    """Where a result comes from (date, commit, processor), and :data:`STALE` when the code changed after it."""
    prov = r.get("provenance") or {}
    commit = (prov.get("commit") or "")[:10] or "an unrecorded commit"
    cpu = f"{prov.get('cpus', '?')} CPUs" + (f", {prov['cpu_model']}" if prov.get("cpu_model") else "")
    text = f"Measured on {str(prov.get('date', '?'))[:10]} at commit {commit} ({cpu})."
    is_stale = stale(r)
    if is_stale is None:
        unknown.append(commit)
    return f"{text} {STALE}" if is_stale else text


def _provenance(results: tuple[dict, ...], unknown: list) -> str:
    """Where several results come from, in one sentence (:func:`_measured` for one), and :data:`STALE` once."""
    commits, cpus, stale_any = [], [], False
    for r in results:
        prov = r.get("provenance") or {}
        commit = (prov.get("commit") or "")[:10] or "an unrecorded commit"
        commits.append(f"{str(prov.get('date', '?'))[:10]} at {commit}")
        cpus.append(f"{prov.get('cpus', '?')} CPUs" + (f", {prov['cpu_model']}" if prov.get("cpu_model") else ""))
        is_stale = stale(r)
        if is_stale is None:
            unknown.append(commit)
        stale_any = stale_any or bool(is_stale)
    where = cpus[0] if len(set(cpus)) == 1 else "; ".join(cpus)
    text = f"Measured on {', '.join(commits)} ({where})."
    return f"{text} {STALE_SOME}" if stale_any else text


def _verdict(met: bool) -> str:
    return "met" if met else "**not met** on this machine"


def closed_loop(r: dict, unknown: list) -> list[str]:
    rows = r["rows"]

    def pick(controller, plant, n, threads):
        for row in rows:
            if (row["controller"], row["plant"], row["n"], row["threads"]) == (controller, plant, n, threads):
                return row
        return None

    def mujoco(n, threads):
        return [row for row in rows if row["plant"] in MUJOCO_PLANTS and row["n"] == n and row["threads"] == threads]

    # the floor as closed_loop.md gives it: the median over the thrust rows at N = 50
    floor1, floor2 = (
        statistics.median(row["floor_us_per_env_step"] for row in rows if (row["plant"], row["n"], row["threads"])
                          == ("thrust", 50, k))
        for k in (1, 2)
    )  # fmt: skip
    cols = ((1, 1), (50, 1), (50, 2), (500, 1), (500, 2))
    head = " | ".join(f"N = {n}" + ("" if n == 1 else f", {k} thr.") for n, k in cols)
    table = [f"  | fuzzy SMC, µs per env-step (× floor) | {head} |", "  |" + "---|" * (len(cols) + 1)]
    for plant, label in (("thrust", "MuJoCo thrust plant"), ("analytic-thrust", "`analytic-thrust` twin")):
        cells = []
        for n, k in cols:
            row = pick("fsmc", plant, n, k)
            cells.append("—" if row is None else f"{row['us_per_env_step']:.2f} ({row['ratio_to_floor']:.2f}×)")
        table.append(f"  | {label} | {' | '.join(cells)} |")
    n1, n50, n500 = mujoco(1, 1), mujoco(50, 2), mujoco(500, 2)
    ticks = r["ticks"]["1"]
    run_s = [row["us_per_env_step"] * ticks * 1e-6 for row in n1]  # one physics step per tick
    realtime = [ticks * TICK_S / s for s in run_s]
    spans = ", ".join(f"{int(k) * TICK_S:g} s at N = {n}" for n, k in r["ticks"].items())
    # the goals: fsmc on thrust at N = 1, every controller on thrust at N = 50 and 500
    thrust = [[row for row in group if row["plant"] == "thrust"] for group in (n50, n500)]
    goals = (
        _within(_one(rows, "closed_loop", controller="fsmc", plant="thrust", n=1, threads=1)["ratio_to_floor"],
                GOALS["mujoco_n1_ratio"], ".2f"),
        all(_within(row["ratio_to_floor"], GOALS["mujoco_n50_ratio"], ".2f") for row in thrust[0]),
        all(_within(row["ratio_to_floor"], GOALS["mujoco_n500_ratio"], ".2f") for row in thrust[1]),
    )  # fmt: skip
    controllers = len({row["controller"] for row in rows})
    return [
        *_para(
            "**Closed loop against MuJoCo's floor**, `make bench` "
            "([`benchmarks/closed_loop.md`](benchmarks/closed_loop.md)): every controller on every plant against "
            "`Batch(model, nsim=N, nthread=k).step(nstep=T)` at the same N, thread count and T, in the same run "
            f"(floor that day, N = 50: {floor1:.1f} µs per RK4 step on one thread, {floor2:.1f} on two). Each figure "
            f"is a whole `heli_mj.run` ({spans}) including the plant's set-up "
            "and the metrics:"
        ),
        "",
        *table,
        "",
        *_para(
            f"Over all {controllers} controllers on the MuJoCo plants: {_span([x['ratio_to_floor'] for x in n1])}× "
            f"at N = 1 (a {ticks * TICK_S:g} s run takes {_span(run_s)} s, {_span(realtime, '.0f')}× real time), "
            f"{_span([x['ratio_to_floor'] for x in n50])}× at N = 50 and "
            f"{_span([x['ratio_to_floor'] for x in n500])}× at N = 500 on two threads (goals on thrust "
            f"≤ {GOALS['mujoco_n1_ratio']:g}×, ≤ {GOALS['mujoco_n50_ratio']:g}×, ≤ {GOALS['mujoco_n500_ratio']:g}×: "
            f"{', '.join(_verdict(g) for g in goals)}). {_measured(r, unknown)}",
            "  ",
        ),
    ]


def closed_loop_aero(r: dict, unknown: list) -> list[str]:
    rows = r["rows"]
    ratios = {case: [row["ratio_to_floor"] for row in rows if (row["n"], row["threads"]) == case]
              for case in ((1, 1), (50, 2), (500, 2))}  # fmt: skip
    floor = statistics.median(row["floor_us_per_env_step"] for row in rows if (row["n"], row["threads"]) == (50, 1))
    busy = loaded(r["load_average_before_after"][0][0], r["machine"]["cpus"])
    provisional = " (provisional: the machine was busy when it started)" if busy else ""
    return _para(
        "**The same on the Quanser Aero's member** (`python benchmarks/bench_closed_loop.py --rig aero`, "
        "[`benchmarks/closed_loop_aero.md`](benchmarks/closed_loop_aero.md); `aero_sine`, the "
        f"{len({row['controller'] for row in rows})} controllers that run on it): against the same `Batch` call on "
        "`aero.xml` with the callbacks it is stepped with (the signed-square gain and the rotors' spin reaction; "
        f"floor that day {floor:.1f} µs per step at N = 50 on one thread), {_span(ratios[(1, 1)])}× at N = 1, "
        f"{_span(ratios[(50, 2)])}× at N = 50 and {_span(ratios[(500, 2)])}× at N = 500 on two threads"
        f"{provisional}. {_measured(r, unknown)}"
    )


def twin(r: dict, unknown: list) -> list[str]:
    at = {n: [row for row in r["rows"] if row["n"] == n and row["threads"] == 1] for n in (1, 50)}
    floor = r["rk4_floor_us_per_env_step"]["50"]
    goal = GOALS["twin_us"]
    n50 = sorted(at[50], key=lambda row: row["us_per_env_step"])
    met = [row["controller"] for row in n50 if _within(row["us_per_env_step"], goal, ".3f")]
    if len(met) == len(n50):
        verdict = f"the goal of {goal:g} µs is met"
    elif met:
        verdict = f"the goal of {goal:g} µs is met by {', '.join(met)} and **not met** by the others on this machine"
    else:
        verdict = f"the goal of {goal:g} µs is **not met** on this machine"
    return _para(
        "**The twin alone** (`python benchmarks/bench_twin.py`, [`benchmarks/twin.md`](benchmarks/twin.md)): "
        f"{_span([x['us_per_env_step'] for x in n50], '.3f')} µs per env-step at N = 50 on one thread "
        f"({n50[0]['controller']} … {n50[-1]['controller']}), {_span([x['us_per_env_step'] for x in at[1]], '.2f')} "
        f"at N = 1 (the call's set-up included), where the analytic model's RK4 step alone costs {floor:.3f} µs: "
        f"{verdict}. {_measured(r, unknown)}"
    )


def cli(r: dict, unknown: list) -> list[str]:
    run, imp = statistics.median(r["run_s"]), statistics.median(r["import_s"])
    if "help_s" in r:
        from bench_cli import help_ratio

        ratio, goal = help_ratio(r), GOALS["help_ratio"]
        quick = (
            f"`heli-mj --help`, `heli-mj run --help` and a bad option answer in at most {ratio:.2f}× the time of "
            f"`python -c \"import numpy\"` (goal {goal:g}×: {_verdict(_within(ratio, goal, '.2f'))})"
        )
    else:
        quick = "the help's start-up time was not measured"
    return _para(
        "**`heli-mj run --scenario thesis_sine`** (`python benchmarks/bench_cli.py`, "
        f"[`benchmarks/cli.md`](benchmarks/cli.md)): {run:.2f} s from start to exit in a fresh process (goal "
        f"{GOALS['cli_s']:g} s: {_verdict(_within(run, GOALS['cli_s'], '.2f'))}); {quick}; a process that only "
        f"imports `heli_mj.cli` takes {imp:.2f} s. {_measured(r, unknown)}"
    )


def tune(r: dict, unknown: list) -> list[str]:
    ref = r.get("reference")
    rows = r["rows"]
    mj = _one(rows, "tune", plant="thrust", threads=2)  # the goal's two cores
    twins = sorted((row for row in rows if row["plant"] == "analytic-thrust"), key=lambda row: -row["threads"])
    twin2 = _one(rows, "tune", plant="analytic-thrust", threads=2)
    physics = mj["env_steps"] * mj["floor_us_per_env_step"] * 1e-6
    on_goal_machine = mj["env_steps"] * GOAL_MACHINE_FLOOR_US * 1e-6 * mj["ratio_to_floor"]
    met_mj = _within(mj["wall_s"] / 60, GOALS["pso_mujoco_min"], ".1f")
    if met_mj:
        mj_verdict = f"within the goal of {GOALS['pso_mujoco_min']:g} minutes"
    elif physics > GOALS["pso_mujoco_min"] * 60:
        mj_verdict = (
            f"the physics alone of those steps takes {_wall(physics)}, so the goal of {GOALS['pso_mujoco_min']:g} "
            f"minutes, set on a machine whose floor was {GOAL_MACHINE_FLOOR_US} µs per step, is out of reach on this "
            f"one; at this ratio that floor gives {_wall(on_goal_machine)}"
        )
    else:
        mj_verdict = f"the goal of {GOALS['pso_mujoco_min']:g} minutes is **not met**"
    twin_walls = " and ".join(f"{_wall(row['wall_s'])} on {_threads(row['threads'])}" for row in twins)
    twin_met = _within(twin2["wall_s"], GOALS["pso_twin_s"], ".1f")  # the goal's two cores
    if ref is None:
        same = "No reference result was given to compare the gains with."
    else:
        equal = all(row["best_gains"] == ref["gains"] and row["best_cost"] == ref["best_cost"] for row in rows)
        same = (
            "Every run ends with the gains and the cost of `docs/tuned/fsmc/best_gains.json`, an earlier "
            "full-evaluation run, to the last digit."
            if equal
            else "**Not every run ends with the gains of `docs/tuned/fsmc/best_gains.json`** (see the report)."
        )
    return _para(
        f"**PSO at the thesis' size** ({mj['particles']} particles × {mj['iters']} iterations on `thesis_sine`, "
        f"{_sci(mj['env_steps_full'])} environment-steps if every rollout ran to the end; "
        "`python benchmarks/bench_tune.py --suite`, "
        f"[`benchmarks/tune.md`](benchmarks/tune.md)): {_wall(mj['wall_s'])} on the MuJoCo thrust plant on "
        f"{_threads(mj['threads'])} ({mj['ratio_to_floor']:.2f}× the floor measured just before, "
        f"{mj['us_per_env_step']:.2f} against {mj['floor_us_per_env_step']:.2f} µs per step, for the "
        f"{100 * (1 - mj['saved']):.0f} % of the steps that early stopping leaves; {mj_verdict}); {twin_walls} on "
        f"the twin, each including the MuJoCo re-evaluation of the best gains (goal {GOALS['pso_twin_s']:g} s on "
        f"two threads: {_verdict(twin_met)}). {same} {_measured(r, unknown)}"
    )


def render(unknown: list | None = None) -> str:
    """The performance page's list (links relative to ``docs/``); the commits whose age git could not tell (a
    shallow clone, no git) are appended to ``unknown``."""
    unknown = [] if unknown is None else unknown
    lines = [BEGIN]
    for part in (closed_loop, closed_loop_aero, twin, cli, tune):
        lines += part(_load(part.__name__), unknown)
    lines.append(END)
    return "\n".join(lines).replace("](benchmarks/", "](../benchmarks/")


def headline(unknown: list | None = None) -> str:
    """The README's few lines: a run on MuJoCo against its floor, the twin, a thesis-size PSO."""
    unknown = [] if unknown is None else unknown
    loop, twin_r, tune_r = _load("closed_loop"), _load("twin"), _load("tune")
    rows = loop["rows"]
    n1 = _one(rows, "closed_loop", controller="fsmc", plant="thrust", n=1, threads=1)
    n500 = _one(rows, "closed_loop", controller="fsmc", plant="thrust", n=500, threads=2)
    ticks = loop["ticks"]["1"]
    twin50 = _one(twin_r["rows"], "twin", controller="fsmc", n=50, threads=1)
    mj = _one(tune_r["rows"], "tune", plant="thrust", threads=2)
    tw = _one(tune_r["rows"], "tune", plant="analytic-thrust", threads=2)
    text = (
        f"A {ticks * TICK_S:g} s run of the fuzzy SMC on the MuJoCo thrust plant takes "
        f"{n1['us_per_env_step'] * ticks * 1e-6:.2f} s, {n1['ratio_to_floor']:.2f}× what MuJoCo's own batched "
        f"stepping takes for the same steps; 500 helicopters on two threads run at "
        f"{n500['us_per_env_step']:.2f} µs per helicopter and step ({n500['ratio_to_floor']:.2f}× that floor). "
        f"The analytic twin steps the same equations in {twin50['us_per_env_step']:.3f} µs per env-step (N = 50, "
        f"one thread). A PSO at the thesis' size ({mj['particles']} particles × {mj['iters']} iterations) takes "
        f"{_wall(mj['wall_s'])} on MuJoCo and {_wall(tw['wall_s'])} on the twin, on two threads. "
        f"{_provenance((loop, twin_r, tune_r), unknown)}"
    )
    return "\n".join([HEADLINE_BEGIN, *_para(text, "", ""), HEADLINE_END])


def _without_age(text: str) -> str:
    """``text`` with its line breaks and :data:`STALE` sentences gone: what --check compares where git cannot tell
    a result's age."""
    return " ".join(text.split()).replace(" " + STALE, "").replace(" " + STALE_SOME, "")


def replaced(text: str, block: str, begin: str = BEGIN, end: str = END, where: Path = PERFORMANCE) -> str:
    """``text`` with its block between the markers replaced by ``block`` (markers included)."""
    start, stop = text.find(begin), text.find(end)
    if start < 0 or stop < start:
        raise SystemExit(f"{where}: the markers {begin!r} … {end!r} are missing")
    return text[:start] + block + text[stop + len(end) :]


def main(argv=None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if README.md's or docs/performance.md's figures differ from the results")  # fmt: skip
    args = ap.parse_args(argv)
    status = 0
    targets = ((README, headline, HEADLINE_BEGIN, HEADLINE_END), (PERFORMANCE, render, BEGIN, END))
    for path, block, begin, end in targets:
        text = path.read_text(encoding="utf-8")
        unknown: list = []
        new = replaced(text, block(unknown), begin, end, path)
        name = path.relative_to(HERE.parent)
        if args.check:
            if new != text and not (unknown and _without_age(new) == _without_age(text)):
                print(f"{name}'s speed figures differ from benchmarks/*.json: run python benchmarks/readme.py",
                      file=sys.stderr)  # fmt: skip
                status = 1
            continue
        if new != text:
            from heli_mj.io import atomic_write_text

            atomic_write_text(str(path), new)
    return status


if __name__ == "__main__":
    sys.exit(main())
