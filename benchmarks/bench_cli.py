"""Wall time of the command a user types first: ``heli-mj run --scenario thesis_sine``, warm caches.

    python benchmarks/bench_cli.py [--repeats 5] [--out benchmarks/cli.json] [--md benchmarks/cli.md]
    python benchmarks/bench_cli.py --render benchmarks/cli.json --md benchmarks/cli.md

Each repeat is a fresh process of this environment's ``heli-mj`` (the console
script beside this interpreter), timed from start to exit, after one warm-up
run (numba's kernel cache and Python's bytecode are then warm). Beside it, a
process that only imports ``heli_mj.cli``: what starting costs before any
work. The goal of issue 12 is 1.5 s for the run. Nothing is written to the
working directory (the runs print their metrics; ``--out`` is not used). Not a
test: the numbers depend on the machine.
"""

from __future__ import annotations

import datetime
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

from _report import GOALS, load_note, report_main  # noqa: E402

COMMAND = "python benchmarks/bench_cli.py --out benchmarks/cli.json --md benchmarks/cli.md"


def _timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=os.path.expanduser("~"))
    return time.perf_counter() - t0


def measure(repeats: int) -> dict:
    exe = Path(sys.executable).with_name("heli-mj")
    if not exe.exists():
        raise SystemExit(f"bench_cli: no heli-mj console script beside {sys.executable} (pip install -e .)")
    run = [str(exe), "run", "--scenario", "thesis_sine"]
    imp = [sys.executable, "-c", "import heli_mj.cli"]
    load_before = os.getloadavg()
    _timed(run)  # warm-up: the kernel cache and the bytecode
    _timed(imp)
    runs, imports = [], []
    for _ in range(repeats):  # alternately, so a change of load hits both
        runs.append(_timed(run))
        imports.append(_timed(imp))
    return {
        "date": datetime.date.today().isoformat(),
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "pythondontwritebytecode": bool(os.environ.get("PYTHONDONTWRITEBYTECODE")),
        "run_s": runs,
        "import_s": imports,
        "load_average_before_after": [load_before, os.getloadavg()],
    }


def render(r: dict) -> str:
    run_med, imp_med = statistics.median(r["run_s"]), statistics.median(r["import_s"])
    lines = [
        "# `heli-mj run` wall time",
        "",
        f"`{COMMAND}`, {r['date']}, {r['cpus']} CPUs, Python {r['python']}"
        + (", `PYTHONDONTWRITEBYTECODE` set (bytecode is read where it exists, never written)" if
           r["pythondontwritebytecode"] else "") + ".",  # fmt: skip
        "",
        f"Fresh processes after one warm-up, {len(r['run_s'])} repeats (median, min–max). The goal of issue 12 is",
        f"{GOALS['cli_s']:g} s for the run.",
        "",
        "| process | median | min–max |",
        "|---|---|---|",
        f"| `heli-mj run --scenario thesis_sine` (fsmc, thrust, 15 s) | **{run_med:.2f} s** | "
        f"{min(r['run_s']):.2f}–{max(r['run_s']):.2f} s |",
        f"| `python -c \"import heli_mj.cli\"` | {imp_med:.2f} s | "
        f"{min(r['import_s']):.2f}–{max(r['import_s']):.2f} s |",
        "",
        load_note(r),
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    def repeats(ap):
        ap.add_argument("--repeats", type=int, default=5)

    return report_main(argv, __doc__.splitlines()[0], lambda args: measure(max(1, args.repeats)), render, repeats)


if __name__ == "__main__":
    sys.exit(main())
