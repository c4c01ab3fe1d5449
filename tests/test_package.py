"""Packaging and the public surface: one installed namespace, modules that import alone, the example controller."""

import os
import pkgutil
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import heli_mj

ROOT = Path(__file__).resolve().parents[1]


def _public_modules() -> list[str]:
    # the subpackages live in their own source folders (package-dir), so walk each package's own path
    import heli_mj.controllers
    import heli_mj.tuning

    names = {"heli_mj"}
    for pkg in (heli_mj, heli_mj.controllers, heli_mj.tuning):
        names.add(pkg.__name__)
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if not any(part.startswith("_") for part in info.name.split(".")):
                names.add(info.name)
    return sorted(names)


def test_the_public_modules_include_the_subpackages():
    names = _public_modules()
    assert {"heli_mj.controllers", "heli_mj.controllers.fuzzy", "heli_mj.tuning.core", "heli_mj.io"} <= set(names)


# One interpreter loads numpy, numba and MuJoCo (with what they import themselves, some two hundred modules of the
# standard library and theirs; none of them imports heli_mj, which it checks) and sets up numba's compiler, then
# forks a child a module: each child imports its module first, as a fresh interpreter would, without paying those
# imports again, one child at a time (a hundred interpreters at once would take the machine from the tests beside
# this one). A module that leans on one of those being imported already would pass here: the fresh interpreters of
# HELI_MJ_FRESH_IMPORTS=1 (and of a platform without fork) would catch it. A child's stdout is its stderr, so that a
# module printing at import cannot garble the results; it reports on a descriptor of its own, runs the exit handlers
# a fresh interpreter would run, and is ended by an alarm if its import hangs.
_FORK_IMPORTS = r"""
import atexit, os, signal, sys, traceback
for dep in ("numpy", "numba", "mujoco"):
    __import__(dep)
sys.modules["numba"].njit(lambda x: x + 1)(1)  # numba's compiler set up once, not in every child
loaded = sorted(m for m in sys.modules if m == "heli_mj" or m.startswith("heli_mj."))
if loaded:
    sys.exit(f"the preloaded libraries imported {loaded}")
for line in sys.stdin:
    name = line.strip()
    sys.stdout.flush()
    pid = os.fork()
    if pid == 0:
        report = os.fdopen(os.dup(1), "w", encoding="ascii", errors="backslashreplace")
        os.dup2(2, 1)
        signal.alarm(120)
        try:
            __import__(name)
            atexit._run_exitfuncs()
        except BaseException as exc:
            traceback.print_exc()
            why = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
            report.write(f"{name} 1 {why}\n")
            report.flush()
            os._exit(1)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
    code = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    if code == 0:
        print(name, 0, flush=True)
    elif code != 1:
        print(name, code, "ended by signal " + str(-code) if code < 0 else "exited", flush=True)
"""


def test_every_public_module_imports_first_in_a_fresh_interpreter(tmp_path):
    names = _public_modules()
    if sys.platform.startswith("linux") and not os.environ.get("HELI_MJ_FRESH_IMPORTS"):
        done = subprocess.run([sys.executable, "-c", _FORK_IMPORTS], input="\n".join(names) + "\n", cwd=tmp_path,
                              capture_output=True, text=True, errors="backslashreplace", timeout=900)  # fmt: skip
        assert done.returncode == 0, done.stderr[-2000:]
        results = {}
        for line in done.stdout.splitlines():
            name, code, *why = line.split(" ", 2)
            results[name] = (int(code), why)
        assert sorted(results) == names, (done.stdout[-2000:], done.stderr[-2000:])
        failed = {name: why for name, (code, why) in results.items() if code != 0}
        assert not failed, (failed, done.stderr[-4000:])
    else:  # a fresh interpreter a module, one at a time
        failed = {}
        for name in names:
            p = subprocess.run([sys.executable, "-c", f"import {name}"], cwd=tmp_path, capture_output=True, text=True,
                               errors="backslashreplace")  # fmt: skip
            if p.returncode != 0:
                failed[name] = p.stderr.strip().splitlines()[-1:]
        assert not failed, failed
    assert list(tmp_path.iterdir()) == []  # importing writes nothing to the working directory


def test_the_exported_names_exist():
    for name in heli_mj.__all__:
        assert hasattr(heli_mj, name), name
    for name in ("load_scenario", "make_controller", "run", "RunResult", "Plant", "MujocoPlant", "AnalyticPlant",
                 "AnalyticModel", "HeliParams", "load_model"):  # fmt: skip
        assert name in heli_mj.__all__
    assert isinstance(heli_mj.MujocoPlant(1), heli_mj.Plant)
    assert isinstance(heli_mj.AnalyticPlant(1), heli_mj.Plant)


def test_no_module_imports_another_packages_private_module():
    pattern = re.compile(r"^\s*(?:from|import)\s+(heli_mj(?:\.\w+)*)", re.M)
    for path in [*ROOT.glob("heli_mj/**/*.py"), *ROOT.glob("controllers/**/*.py"), *ROOT.glob("tuning/**/*.py")]:
        for mod in pattern.findall(path.read_text()):
            parts = mod.split(".")
            private = [i for i, p in enumerate(parts) if p.startswith("_")]
            if private:
                owner = ".".join(parts[: private[0]])  # the package holding the private module
                rel = path.relative_to(ROOT)
                root = {"controllers": "heli_mj.controllers", "tuning": "heli_mj.tuning"}.get(rel.parts[0], "heli_mj")
                here = ".".join([root, *rel.parts[1:-1]])  # the importing module's own package
                # a package's private module serves that package and the wings inside it, nobody else
                assert here == owner or here.startswith(owner + "."), f"{path}: imports {mod}"


def test_a_wheel_holds_only_heli_mj(tmp_path):
    pytest.importorskip("setuptools")
    src = tmp_path / "src"  # build from a copy: setuptools writes build/ and egg-info beside the sources
    for name in ("heli_mj", "controllers", "tuning", "mjcf", "scenarios"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(src),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    (wheel,) = tmp_path.glob("heli_mj-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"heli_mj", f"{wheel.name.split('-')[0]}-{wheel.name.split('-')[1]}.dist-info"}, tops
    for needed in ("heli_mj/controllers/smc.py", "heli_mj/controllers/data/VpFuzzy.fis", "heli_mj/tuning/core.py",
                   "heli_mj/tuning/data/pyswarms_logging.yaml", "heli_mj/_mjcf/heli2dof.xml",
                   "heli_mj/_scenarios/thesis_sine.toml"):  # fmt: skip
        assert needed in names, needed


def test_readme_user_controller_runs_through_run_tune_and_montecarlo(tmp_path):
    """The example controller file and commands of the controller tutorial (once the README's), exactly as
    printed."""
    text = (ROOT / "docs" / "tutorials" / "controller.md").read_text()
    ((name, code),) = re.findall(r"<!-- file: (\S+) -->\n```python\n(.*?)```", text, flags=re.S)
    (commands,) = re.findall(r"<!-- run: pd_gravity -->\n```sh\n(.*?)```", text, flags=re.S)
    (tmp_path / name).write_text(code)
    for line in commands.strip().splitlines():
        argv = line.split()
        assert argv[0] == "heli-mj"
        out = subprocess.run([sys.executable, "-m", "heli_mj.cli", *argv[1:]], cwd=tmp_path, capture_output=True,
                             text=True)  # fmt: skip
        assert out.returncode == 0, (line, out.stderr)
        if argv[1] == "run":
            assert "pd-gravity" in out.stdout and " ok " in out.stdout
    best = (tmp_path / "tuned_pd" / "best_gains.json").read_text()
    assert '"controller": "pd_gravity.py:PDGravity"' in best
    assert sorted(p.name for p in tmp_path.iterdir()) == [name, "tuned_pd"]  # nothing else in the cwd


def test_unknown_or_broken_user_controllers_are_one_line_errors(tmp_path):
    from helpers import cli

    (tmp_path / "bad.py").write_text("raise RuntimeError('boom')\n")
    (tmp_path / "notc.py").write_text("class X: pass\n")
    for spec, fragment in (
        ("nope.py:X", "file not found"),
        ("bad.py:X", "'bad.py:X' raised RuntimeError: boom (" + str(tmp_path / "bad.py") + ", line 1, in <module>)"),
        ("notc.py:X", "not a heli_mj Controller subclass"),
        ("notc.py:Y", "has no 'Y'"),
        ("no_such_module:X", "cannot import 'no_such_module'"),
        ("pdq", "unknown controller 'pdq'"),
    ):
        out = cli("run", "--controller", spec, cwd=tmp_path)
        assert out.returncode == 2 and fragment in out.stderr and "Traceback" not in out.stderr, (spec, out.stderr)


def test_readme_speed_figures_are_the_committed_benchmark_results():
    # the README's list of speed figures is rendered from benchmarks/*.json (benchmarks/readme.py); after a
    # benchmark is re-run, `python benchmarks/readme.py` rewrites it, and this fails until it does
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "readme.py"), "--check"], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("wing", ["model", "sim", "sysid", "rig", "viz", "apps"])
def test_every_name_a_wing_exports_imports(wing):
    """Each name of a wing's export table resolves to its module's attribute (a moved name would be a stale entry)."""
    import importlib

    package = importlib.import_module(f"heli_mj.{wing}")
    missing = [name for name in package.__all__ if not hasattr(importlib.import_module(package._EXPORTS[name]), name)]
    assert missing == []
    assert set(package.__all__) <= set(dir(package))
