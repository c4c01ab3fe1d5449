"""What the benchmarks share: the command line of a measure-and-report script and the line on the machine's load."""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

from heli_mj.cli.parser import Parser
from heli_mj.errors import InputError
from heli_mj.io import atomic_write_json, atomic_write_text

GOALS = {
    "mujoco_n1_ratio": 1.6,  # fsmc, thrust, N = 1, per tick against the floor
    "mujoco_n50_ratio": 1.25,  # every controller, thrust, N = 50, two threads
    "mujoco_n500_ratio": 1.2,  # the same at N = 500
    "twin_us": 0.15,  # the fused twin, µs per env-step, one thread
    "pso_mujoco_min": 4.5,  # thesis-size PSO on the MuJoCo thrust plant, two cores, minutes
    "pso_twin_s": 20.0,  # the same on the twin plus the MuJoCo re-evaluation, seconds
    "cli_s": 1.5,  # `heli-mj run --scenario thesis_sine`, warm cache, seconds
    "help_ratio": 2.5,  # `heli-mj --help`, `COMMAND --help`, a bad option: at most this × `python -c "import numpy"`
    "real_rig_window_ratio": 3.0,  # real-rig prediction: window RMS this many times lower than the author's model
    "real_rig_free_run_pitch_ratio": 3.0,  # … the open-loop free run in pitch
    "real_rig_free_run_yaw_ratio": 10.0,  # … and in yaw
    "real_rig_fit_all_s": 60.0,  # identify --rig aero on every log of the folder together, 2 threads, its defaults
    "real_rig_closed_loop_iae": 0.15,  # every closed-loop log: the model's IAE within this share of the rig's
    "real_rig_closed_loop_pd_rms": 6e-3,  # rad: the PD logs' closed-loop trajectory RMS, each axis
    "real_rig_replay_volts": 0.01,  # V: the example controllers' volts on the logged measurements vs the logged
}
"""The project's goals (speed, and prediction on a real rig), which the reports and the README compare with."""

GOAL_MACHINE_FLOOR_US = 2.82
"""MuJoCo's floor, µs per RK4 step (N = 50, two threads), on the machine the goals were set on (a 2-core
machine of this project's kind, 2026-12-14): a goal in minutes holds for that floor."""

LOADED_SHARE = 0.25
"""Figures are provisional when the 1-minute load average at the start exceeded this share of the CPUs."""


ROOT = Path(__file__).resolve().parents[1]
MEASURED_CODE = ("heli_mj", "controllers", "tuning", "mjcf", "scenarios", "pyproject.toml")
"""What every benchmark measures: the package's code and models. A result is older than the code when any of
these changed after the commit it was measured on."""


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def cpu_model() -> str:
    """The processor's model name as the kernel reports it (``platform.machine()`` where it does not)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def commit(short: bool = True) -> str | None:
    """The commit measured (``+changes`` when the measured code differed from it), or None outside git."""
    sha = _git("rev-parse", "--short" if short else "HEAD", *(["HEAD"] if short else []))
    if sha is None:
        return None
    return sha + ("+changes" if _git("status", "--porcelain", "--", *MEASURED_CODE) else "")


def provenance() -> dict:
    """Where and on what a result was measured: the commit (and whether the measured code differed from it), the
    machine's cores and processor, Python, the date."""
    commit = _git("rev-parse", "HEAD")
    dirty = _git("status", "--porcelain", "--", *MEASURED_CODE)
    return {
        "commit": commit,
        "code_differs_from_commit": bool(dirty) if dirty is not None else None,
        "cpus": os.cpu_count(),
        "cpu_model": cpu_model(),
        "python": platform.python_version(),
        "date": datetime.date.today().isoformat(),
    }


def write_result(path: str, result: dict) -> None:
    """Write a benchmark's result as JSON (atomically), with its :func:`provenance` when it has none."""
    result.setdefault("provenance", provenance())
    atomic_write_json(path, result)


def stale(result: dict) -> bool | None:
    """Whether the measured code changed after the result's commit (None: no commit, or git cannot tell)."""
    prov = result.get("provenance") or {}
    commit = prov.get("commit")
    if not commit or _git("cat-file", "-e", f"{commit}^{{commit}}") is None:
        return None
    try:
        done = subprocess.run(["git", "-C", str(ROOT), "diff", "--quiet", commit, "--", *MEASURED_CODE],
                              capture_output=True, timeout=30)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired):
        return None
    return {0: bool(prov.get("code_differs_from_commit")), 1: True}.get(done.returncode)


def provenance_note(result: dict) -> str:
    """The report's sentence on where the figures come from (commit, machine)."""
    prov = result.get("provenance") or {}
    if not prov.get("commit"):
        return "Commit and processor not recorded."
    how = " (backfilled: the commit that added this result)" if prov.get("backfilled") else ""
    dirty = " with uncommitted changes to the measured code" if prov.get("code_differs_from_commit") else ""
    cpu = prov.get("cpu_model") or "processor not recorded"
    return f"Measured at commit {prov['commit'][:10]}{how}{dirty}, {prov.get('cpus', '?')} CPUs ({cpu})."


def run_record(load_before, load_after) -> dict:
    """What a result says of its run, first: when, the commit, the machine (platform, CPU, CPUs, Python,
    MuJoCo), the load average (1, 5, 15 min) before and after, and whether the load makes it provisional."""
    import sys

    import mujoco

    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "commit": commit(),
        "machine": {"platform": platform.platform(), "cpu": cpu_model(), "cpus": os.cpu_count(),
                    "python": sys.version.split()[0], "mujoco": mujoco.__version__},  # fmt: skip
        "cpus": os.cpu_count(),
        "load_average_before_after": [[round(v, 2) for v in load_before], [round(v, 2) for v in load_after]],
        "provisional": loaded(load_before[0], os.cpu_count()),
    }


def loaded(load_1min: float, cpus: int | None) -> bool:
    """Whether other work was running when a benchmark started (see :data:`LOADED_SHARE`)."""
    return load_1min > LOADED_SHARE * (cpus or 1)


def measured(result: dict) -> str:
    """``(date, commit …, CPU, N CPUs, MuJoCo …; S s)``: where and when a study's result was measured, for its
    heading."""
    m = result["machine"]
    return (f"({result['date']}, commit {result['commit']}, {m['cpu']}, {m['cpus']} CPUs, MuJoCo {m['mujoco']}; "
            f"{result['seconds']:.0f} s)")  # fmt: skip


def heading(title: str, command: str, result: dict, description: str) -> list[str]:
    """A study report's first lines: ``# title``, the command with where it was measured (:func:`measured`), what
    it does, and the load note (:func:`load_note`)."""
    return [f"# {title}", "", f"`{command}` {measured(result)}. {description}", "", load_note(result), ""]


def load_note(result: dict) -> str:
    """The report's sentence on the load average, saying when the figures are provisional (:func:`loaded`)."""
    (l1, l5, l15), after = result["load_average_before_after"]
    is_loaded = loaded(l1, result.get("cpus"))
    return (
        f"Load average (1, 5, 15 min) before / after: {l1:.2f}, {l5:.2f}, {l15:.2f} / "
        + ", ".join(f"{v:.2f}" for v in after)
        + (" — the machine was loaded at the start: provisional figures." if is_loaded else ".")
        + (" " + provenance_note(result) if "provenance" in result else "")  # others name theirs in their heading
    )


def report_main(argv, description: str, measure, render, add_arguments=None) -> int:
    """``--out JSON`` / ``--md FILE`` / ``--render JSON``: measure (``measure(args)`` → a JSON-able dict) or read a
    result again, print its Markdown (``render(result)``) and write both atomically where asked."""
    ap = Parser(description=description)
    ap.add_argument("--out", help="write the results as JSON here")
    ap.add_argument("--md", help="write the Markdown report here")
    ap.add_argument("--render", metavar="JSON", help="only write the Markdown again from a result JSON of this script")
    if add_arguments is not None:
        add_arguments(ap)
    args = ap.parse_args(argv)
    try:
        if args.render:
            with open(args.render, encoding="utf-8") as f:
                result = json.load(f)
        else:
            result = measure(args)
            result.setdefault("provenance", provenance())
            if args.out:
                write_result(args.out, result)
    except SystemExit as exc:  # a measure's bad input: its one line, exit 2 (argparse's own errors exit 2 too)
        if not isinstance(exc.code, str):
            raise
        print(f"{ap.prog}: {exc.code}", file=sys.stderr)
        return 2
    except InputError as exc:  # bad input the package found (a malformed log.toml in the data folder …)
        print(f"{ap.prog}: {exc}", file=sys.stderr)
        return 2
    emit(result, render, args.md)
    return 0


def emit(result: dict, render, md: str | None) -> None:
    """Print the Markdown of ``result`` and write it to ``md`` (atomically) when given."""
    text = render(result)
    print(text)
    if md:
        atomic_write_text(md, text)
