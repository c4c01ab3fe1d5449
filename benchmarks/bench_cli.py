"""Wall time of what a user types first: ``heli-mj --help`` and ``heli-mj run --scenario thesis_sine``, warm caches.

    python benchmarks/bench_cli.py [--repeats 5] [--out benchmarks/cli.json] [--md benchmarks/cli.md]
    python benchmarks/bench_cli.py --render benchmarks/cli.json --md benchmarks/cli.md

Each repeat is a fresh process of this environment's ``heli-mj`` (the console
script beside this interpreter), timed from start to exit, after one warm-up
run (numba's kernel cache and Python's bytecode are then warm). Beside it,
``heli-mj --help``, ``heli-mj run --help`` and a bad option (which must answer
without importing MuJoCo, numba or the compiled loop), each as a ratio to
``python -c "import numpy"`` timed in the same rounds, and a process that only
imports ``heli_mj.cli``. The project's goals: 1.5 s for the run, help within
2.5× numpy's import. Nothing is written to the working directory (the runs
print their metrics; ``--out`` is not used). Not a test: the numbers depend on
the machine.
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


def _timed(cmd: list[str], code: int = 0) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=os.path.expanduser("~"))
    elapsed = time.perf_counter() - t0
    if done.returncode != code:
        raise SystemExit(f"bench_cli: {' '.join(cmd)} exited {done.returncode}, not {code}")
    return elapsed


def measure(repeats: int) -> dict:
    exe = Path(sys.executable).with_name("heli-mj")
    if not exe.exists():
        raise SystemExit(f"bench_cli: no heli-mj console script beside {sys.executable} (pip install -e .)")
    run = [str(exe), "run", "--scenario", "thesis_sine"]
    quick = {  # what answers before any work, and its exit code
        "help": ([str(exe), "--help"], 0),
        "run_help": ([str(exe), "run", "--help"], 0),
        "bad_option": ([str(exe), "run", "--no-such-option"], 2),
        "numpy": ([sys.executable, "-c", "import numpy"], 0),
        "import_cli": ([sys.executable, "-c", "import heli_mj.cli"], 0),
    }
    load_before = os.getloadavg()
    _timed(run)  # warm-up: the kernel cache and the bytecode
    for cmd, code in quick.values():
        _timed(cmd, code)
    times: dict[str, list[float]] = {"run": [], **{k: [] for k in quick}}
    for _ in range(repeats):  # in rounds, so a change of load hits every process alike
        times["run"].append(_timed(run))
        for key, (cmd, code) in quick.items():
            times[key].append(_timed(cmd, code))
    return {
        "date": datetime.date.today().isoformat(),
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "pythondontwritebytecode": bool(os.environ.get("PYTHONDONTWRITEBYTECODE")),
        "run_s": times["run"],
        "import_s": times["import_cli"],
        "help_s": times["help"],
        "run_help_s": times["run_help"],
        "bad_option_s": times["bad_option"],
        "numpy_import_s": times["numpy"],
        "load_average_before_after": [load_before, os.getloadavg()],
    }


def help_ratio(r: dict) -> float:
    """The slowest of the three quick answers, median over the rounds, over numpy's import's median."""
    med = statistics.median
    return max(med(r[k]) for k in ("help_s", "run_help_s", "bad_option_s")) / med(r["numpy_import_s"])


def render(r: dict) -> str:
    run_med, imp_med = statistics.median(r["run_s"]), statistics.median(r["import_s"])
    lines = [
        "# `heli-mj run` and `heli-mj --help` wall time",
        "",
        f"`{COMMAND}`, {r['date']}, {r['cpus']} CPUs, Python {r['python']}"
        + (", `PYTHONDONTWRITEBYTECODE` set (bytecode is read where it exists, never written)" if
           r["pythondontwritebytecode"] else "") + ".",  # fmt: skip
        "",
        f"Fresh processes after one warm-up, {len(r['run_s'])} rounds (median, min–max). The project's goal is",
        f"{GOALS['cli_s']:g} s for the run.",
        "",
        "| process | median | min–max |",
        "|---|---|---|",
        f"| `heli-mj run --scenario thesis_sine` (fsmc, thrust, 15 s) | **{run_med:.2f} s** | "
        f"{min(r['run_s']):.2f}–{max(r['run_s']):.2f} s |",
        f"| `python -c \"import heli_mj.cli\"` | {imp_med:.2f} s | "
        f"{min(r['import_s']):.2f}–{max(r['import_s']):.2f} s |",
        *(
            f"| {label} | {statistics.median(r[key]):.3f} s | {min(r[key]):.3f}–{max(r[key]):.3f} s |"
            for key, label in (
                ("help_s", "`heli-mj --help`"),
                ("run_help_s", "`heli-mj run --help`"),
                ("bad_option_s", "`heli-mj run --no-such-option` (exit 2)"),
                ("numpy_import_s", "`python -c \"import numpy\"`"),
            )
            if key in r
        ),
        "",
        *(
            [f"Help and a bad option take at most **{help_ratio(r):.2f}×** numpy's import (goal "
             f"≤ {GOALS['help_ratio']:g}×).", ""]
            if "help_s" in r else []
        ),  # fmt: skip
        load_note(r),
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    def repeats(ap):
        from heli_mj.argtypes import positive_int

        ap.add_argument("--repeats", type=positive_int, default=5)

    return report_main(argv, __doc__.splitlines()[0], lambda args: measure(args.repeats), render, repeats)


if __name__ == "__main__":
    sys.exit(main())
