"""Faults and bad input, category by category: one clear line, fast, and nothing lost or left behind.

Where the process matters (a closed pipe, the umask, a file-size limit, an
environment variable read at import, a hang) the command runs in a child
interpreter; elsewhere in this process through ``heli_mj.cli.main``, which is
the same code path without the start-up time. The fuzz tests of the readers
and of every subcommand are in ``tests/test_fuzz.py``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import resource
import shutil
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from helpers import cli, within, write_scenario

from heli_mj import controllers
from heli_mj.apps import montecarlo as mc
from heli_mj.cli import main
from heli_mj.controllers.smc import SuperTwistingSMC
from heli_mj.errors import CampaignError, InputError, ScenarioError, SensorError, Terminated
from heli_mj.io import RUN_FILES
from heli_mj.model.mjcf import default_mjcf
from heli_mj.sim import runner
from heli_mj.sim import scenario as S

ROOT = Path(__file__).resolve().parents[1]
NAN_CONTROLLER = '''
import numpy as np
from heli_mj.controllers.smc import SuperTwistingSMC


class NaNOne(SuperTwistingSMC):
    """Super-twisting, but environment 1 of a batch gets NaN volts from t = 0.01 s on."""

    name = "nan-one"

    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out):
        super().compute_into(t, q, q_dot, q_d, q_d_dot, q_d_ddot, out)
        if t >= 0.01 and out.shape[0] > 1:
            out[1, 0] = np.nan

    def law(self):  # no compiled law: the runner's loop calls compute_into
        return None
'''


def run_cli(*argv) -> tuple[int, str, str]:
    """``heli-mj ARGV`` in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def one_error_line(err: str) -> str:
    """The error of ``err``, asserting it is exactly one line ``heli-mj: error: …``."""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("heli-mj: error: "), err
    return lines[0]


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    d = tmp_path_factory.mktemp("rel")
    write_scenario(d, "tiny", base="step", duration=0.05, plant="analytic")
    write_scenario(d, "tiny_thrust", base="step", duration=0.3)
    write_scenario(d, "long", base="step", duration=3600.0)  # an hour of MuJoCo: minutes to simulate
    (d / "afile").write_text("a regular file\n")
    (d / "nan_ctrl.py").write_text(NAN_CONTROLLER)
    (d / "spec_ok.toml").write_text(
        'controller = "sta"\n[[case]]\nname = "a"\nscenario = "tiny.toml"\n[case.expect]\ndiverged = "== 0"\n'
    )
    return d


# ----------------------------------------------------------- output targets, before simulating
@pytest.mark.parametrize(
    "argv",
    [
        ("run", "--out", "{f}/sub"),
        ("run", "--out", "{f}"),
        ("run", "--rrd", "{f}/x.rrd"),
        ("run", "--rrd", "{d}"),
        ("compare", "--controller", "smc,sta", "--out", "{f}/a/b"),
        ("montecarlo", "--n", "4", "--out", "{f}/sub"),
        ("montecarlo", "--n", "4", "--rrd", "{f}/x.rrd"),
        ("render", "--out", "{f}/v.mp4"),
    ],
)
def test_an_impossible_output_target_fails_before_simulating(ws, monkeypatch, argv):
    calls = []
    monkeypatch.setattr(runner, "_run", lambda *a, **k: calls.append(a) or pytest.fail("simulated"))
    argv = [a.format(f=ws / "afile", d=ws) for a in argv]
    code, _, err = run_cli(argv[0], "--scenario", ws / "long.toml", *argv[1:])
    assert code == 2 and not calls
    line = one_error_line(err)
    assert ("--out" in line or "--rrd" in line) and ("afile" in line or "missing" in line or "folder" in line)


def test_check_and_report_targets_are_checked_first(ws, monkeypatch):
    monkeypatch.setattr(runner, "_run", lambda *a, **k: pytest.fail("simulated"))
    spec = ws / "spec.toml"
    spec.write_text(
        'controller = "sta"\n[[case]]\nname = "a"\nscenario = "long.toml"\n[case.expect]\ndiverged = "== 0"\n'
    )
    for flag in ("--junit", "--summary"):
        code, _, err = run_cli("check", spec, flag, ws / "afile" / "r.xml", "--quiet")
        assert code == 2 and flag in one_error_line(err)
    code, _, err = run_cli("check", spec, "--rrd-failures", ws / "afile", "--quiet")
    assert code == 2 and "is a file, not a folder" in one_error_line(err)
    code, _, err = run_cli("report", ws, "--out", ws / "afile" / "r")
    assert code == 2 and "--out" in one_error_line(err)


def test_a_place_nobody_can_write_is_refused_before_simulating(ws, monkeypatch):
    """A folder where no file can be made, root included (sysfs refuses new files to everyone): the check tries
    to make one rather than trusting permission bits, which say nothing to root."""
    monkeypatch.setattr(runner, "_run", lambda *a, **k: pytest.fail("simulated"))
    for flag, target in (("--out", "/sys/heli-mj/o"), ("--rrd", "/sys/x.rrd")):
        code, _, err = run_cli("run", "--scenario", ws / "long.toml", flag, target)
        assert code == 2 and "cannot write in /sys" in one_error_line(err), err


def test_missing_folders_of_a_target_are_made_by_the_command(ws, tmp_path):
    """A target inside a folder that does not exist yet (`--out results/demo --rrd results/demo/demo.rrd`)."""
    rrd, junit = tmp_path / "new" / "deeper" / "x.rrd", tmp_path / "reports" / "j.xml"
    code, _, err = run_cli("run", "--scenario", ws / "tiny.toml", "--out", tmp_path / "new", "--rrd", rrd)
    assert code == 0, err
    assert rrd.is_file() and (tmp_path / "new" / "metrics.json").is_file()
    spec = ws / "spec_ok.toml"
    spec.write_text(
        'controller = "sta"\n[[case]]\nname = "a"\nscenario = "tiny.toml"\n[case.expect]\ndiverged = "== 0"\n'
    )
    code, _, err = run_cli("check", spec, "--junit", junit, "--summary", tmp_path / "reports" / "s.md", "--quiet")
    assert code == 0, err
    assert junit.is_file() and (tmp_path / "reports" / "s.md").is_file()
    assert sorted(p.name for p in (tmp_path / "reports").iterdir()) == ["j.xml", "s.md"]  # no probe or temporary left


def test_an_hour_of_flight_into_an_impossible_target_ends_at_once(ws):
    """As a user runs it: an hour of simulated flight (minutes of work) into a path under a file: one line, exit 2,
    and the process ends before the hang the timeout stands for."""
    out = cli("run", "--scenario", ws / "long.toml", "--out", ws / "afile" / "sub", timeout=120, process=True)
    assert out.returncode == 2 and "afile" in one_error_line(out.stderr)


# ----------------------------------------------------------- pipes, GL, umask, temporary files
def test_a_closed_output_pipe_exits_quietly(ws):
    """``heli-mj run --json | head -1``: the reader is gone before heli-mj writes: exit 141, nothing on stderr."""
    cmd = [sys.executable, "-m", "heli_mj.cli", "run", "--scenario", str(ws / "tiny.toml"), "--json"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # as `head` does once it has its line
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141 and err == "", err


@pytest.mark.parametrize("backend", ["nonexistent", "osmesa"])  # osmesa: libOSMesa is not installed here
def test_runs_work_whatever_mujoco_gl_says(ws, backend):
    """Only ``render`` needs OpenGL: an unknown MUJOCO_GL must not break ``import mujoco`` for everything else."""
    env = {**os.environ, "MUJOCO_GL": backend}
    out = cli("run", "--scenario", ws / "tiny_thrust.toml", "--json", env=env)
    assert out.returncode == 0 and out.stderr == "", out.stderr
    assert json.loads(out.stdout)["envs"][0]["status"] == "ok"


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield os.umask
    os.umask(old)


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_follow_the_umask(ws, tmp_path, umask, mask, mode):
    umask(mask)
    code, _, err = run_cli("run", "--scenario", ws / "tiny.toml", "--out", tmp_path / "o", "--rrd", tmp_path / "r.rrd")
    assert code == 0, err
    code, _, err = run_cli("montecarlo", "--scenario", ws / "tiny.toml", "--n", 2, "--out", tmp_path / "m")
    assert code == 0, err
    files = sorted(p for p in tmp_path.rglob("*") if p.is_file())
    names = {p.name for p in files}
    assert {"metrics.json", "timeseries.csv", "r.rrd", "campaign.json", "environments.csv", "histogram.png"} <= names
    assert {f.name: oct(stat.S_IMODE(f.stat().st_mode)) for f in files} == {f.name: oct(mode) for f in files}


# several commands in one child interpreter (start-up once), each with its own exit code and stderr
DRIVER = """
import contextlib, io, json, sys
from heli_mj.cli import main
results = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        results.append((main(argv), err.getvalue()))
print(json.dumps(results))
"""


def _file_size_limit(nbytes: int):
    def setup():  # writes beyond nbytes fail with EFBIG, as on a full disk
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return setup


def test_no_temporary_file_survives_a_failed_write(ws, tmp_path):
    """A write that fails half-way (a file-size limit in the child stands in for a full disk): one line naming
    the file, and no ``.*.tmp*`` file left, for a run folder, a tuning checkpoint and a Monte-Carlo chunk."""
    tiny = ws / "tiny.toml"
    cases = [
        (["run", "--scenario", tiny, "--out", tmp_path / "run"], "timeseries.npz"),
        (["tune", "--scenario", tiny, "--controller", "sta", "--particles", 2, "--iters", 1, "--quiet",
          "--out", tmp_path / "tune"], "checkpoint.npz"),
        (["montecarlo", "--scenario", tiny, "--n", 2, "--out", tmp_path / "mc"], "chunk_"),
    ]  # fmt: skip
    # the same commands once before, elsewhere: numba's on-disk cache of the compiled kernels is then written,
    # and the limit hits only heli-mj's own files
    warm = [[str(a).replace(str(tmp_path), str(tmp_path / "warm")) for a in args] for args, _ in cases]
    child = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(warm)], capture_output=True, text=True)
    assert child.returncode == 0 and all(code == 0 for code, _ in json.loads(child.stdout)), child.stdout
    shutil.rmtree(tmp_path / "warm")
    argv = json.dumps([[str(a) for a in args] for args, _ in cases])
    child = subprocess.run(
        [sys.executable, "-c", DRIVER, argv], capture_output=True, text=True, preexec_fn=_file_size_limit(2000)
    )
    assert child.returncode == 0, child.stderr
    for (code, err), (_, name) in zip(json.loads(child.stdout), cases):
        assert code == 2 and name in one_error_line(err) and "File too large" in err, err
    left = [p for p in tmp_path.rglob("*") if ".tmp" in p.name]
    assert not left, left


# ----------------------------------------------------------- sizes
def test_validate_duration_inf_and_huge_are_one_line(monkeypatch):
    code, _, err = run_cli("validate", "--duration", "inf")
    assert code == 2 and "expected a finite number > 0" in one_error_line(err)
    from heli_mj.apps import validate

    monkeypatch.setattr(validate, "run", lambda **kw: pytest.fail("ran"))
    code, _, err = run_cli("validate", "--duration", "1e300")
    assert code == 2 and "memory" in one_error_line(err) and "shorten --duration" in err


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"duration": 1e7}, ("control ticks", "shorten duration")),
        ({"duration": 10.0, "dt": 1e-10}, ("physics steps", "raise dt")),
        ({"duration": 1.0, "sensors.delay": 10**12}, ("sensors.delay",)),
    ],
)
def test_sizes_are_bounded_before_allocating(changes, words):
    """A huge duration, a tiny dt or a huge delay: one line saying how much memory and what to reduce, at once."""
    sc = S.load("step").replace(**changes)
    setup = S.resolve(sc, plant="analytic")
    ctrl = controllers.make_controller("smc", scenario=setup)
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match="would need about .* of memory, above the limit") as info:
            runner.run(setup, ctrl, n=4)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6, peak  # refused before the arrays of the run were allocated
    assert "\n" not in str(info.value) and all(w in str(info.value) for w in words), str(info.value)


@pytest.mark.parametrize(
    "changes", [{"duration": 1e7}, {"duration": 10.0, "dt": 1e-10}, {"duration": 1.0, "sensors.delay": 10**12}]
)
def test_the_cli_says_how_much_memory_a_run_would_need(tmp_path, changes):
    path = write_scenario(tmp_path, "big", base="step", plant="analytic", **changes)
    code, _, err = within(120, run_cli, "run", "--scenario", path, "--controller", "smc", "--out", tmp_path / "o")
    assert code == 2 and "of memory, above the limit" in one_error_line(err)
    assert not (tmp_path / "o").exists()  # nothing written for a run that did not happen


def test_the_memory_limit_is_configurable(monkeypatch):
    setup = S.resolve(S.load("step").replace(duration=1.0), plant="analytic")
    ctrl = controllers.make_controller("smc", scenario=setup)
    monkeypatch.setenv(runner.MEMORY_ENV, "1K")
    with pytest.raises(InputError, match=f"limit of 1 KB \\({runner.MEMORY_ENV}\\)"):
        runner.run(setup, ctrl)
    monkeypatch.setenv(runner.MEMORY_ENV, "lots")
    with pytest.raises(InputError, match=f"{runner.MEMORY_ENV}='lots' must be a number of bytes"):
        runner.run(setup, ctrl)
    monkeypatch.setenv(runner.MEMORY_ENV, "2G")
    assert runner.memory_limit()[0] == 2 * 10**9
    assert runner.run(setup, ctrl).status == [runner.Status.OK]


def test_durations_beyond_any_clock_are_scenario_errors():
    with pytest.raises(ScenarioError, match="too many"):
        S.resolve(S.load("step").replace(duration=1e308))
    with pytest.raises(SensorError, match="sensors.delay"):
        S.load("step").replace(**{"sensors.delay": 10**400})


def test_a_huge_campaign_is_refused_before_any_plant_runs(ws, monkeypatch):
    monkeypatch.setattr(runner, "_run", lambda *a, **k: pytest.fail("simulated"))
    code, _, err = within(120, run_cli, "montecarlo", "--scenario", ws / "tiny.toml", "--n", 2_000_000_000)
    line = one_error_line(err)
    assert code == 2 and "2000000000 plants" in line and "GB of memory" in line and "smaller --n" in line


# ----------------------------------------------------------- Dask
@pytest.mark.parametrize("address", ["tcp://::::x", "garbage address", "tcp://host", "foo://a:1", "tcp://a:99999"])
def test_a_malformed_dask_address_is_one_line(ws, address):
    for cmd in (["montecarlo", "--n", 2], ["tune", "--particles", 2, "--iters", 1, "--quiet"]):
        code, _, err = within(120, run_cli, *cmd, "--scenario", ws / "tiny.toml", "--dask", address)
        lines = [ln for ln in err.splitlines() if not ln.startswith("heli-mj: note: ")]
        assert code == 2 and len(lines) == 1 and "HOST:PORT" in lines[0] and repr(address) in lines[0], err


@pytest.fixture
def silent_listener():
    """A TCP server on a loopback port that accepts connections and never says a word."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns = []

    def serve():
        with contextlib.suppress(OSError):
            while True:
                conns.append(srv.accept()[0])

    threading.Thread(target=serve, daemon=True).start()
    yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    srv.close()
    for c in conns:
        c.close()


def test_a_listener_that_is_not_dask_is_a_clear_error_within_the_deadline(ws, silent_listener):
    pytest.importorskip("distributed")
    env = {**os.environ, mc.DASK_TIMEOUT_ENV: "1"}
    out = subprocess.run(
        [sys.executable, "-m", "heli_mj.cli", "montecarlo", "--scenario", str(ws / "tiny.toml"), "--n", "2",
         "--dask", silent_listener],
        capture_output=True, text=True, env=env, timeout=60,
    )  # fmt: skip  (a timeout here is the hang the deadline must prevent)
    line = one_error_line(out.stderr)
    assert out.returncode == 2 and "no Dask scheduler answered within 1 s" in line and mc.DASK_TIMEOUT_ENV in line


def test_a_real_scheduler_passes_the_handshake_check():
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None) as c:
        client = mc.dask_client(c.scheduler_address, timeout=10)
        try:
            assert client.scheduler_info()["address"] == c.scheduler_address
        finally:
            client.close()


def test_dask_addresses_are_parsed_strictly():
    assert mc.parse_dask_address("tcp://10.0.0.5:8786") == ("tcp", "10.0.0.5", 8786)
    assert mc.parse_dask_address("[::1]:8786") == ("tcp", "::1", 8786)
    assert mc.parse_dask_address("tls://sched.example.org:8786") == ("tls", "sched.example.org", 8786)
    for bad in ("tcp://::1:8786", "tcp://a b:1", "tcp://a:0", "tcp://a:", "ucx://", "local:8786x"):
        with pytest.raises(CampaignError, match="expected 'local' or"):
            mc.parse_dask_address(bad)


# ----------------------------------------------------------- one environment never takes the others down
def test_a_non_finite_controller_output_marks_only_that_environment(ws, monkeypatch):
    monkeypatch.chdir(ws)
    cls = controllers.get("nan_ctrl.py:NaNOne")
    for plant in ("thrust", "analytic"):
        setup = S.resolve(ws / "tiny_thrust.toml", plant=plant)
        res = runner.run(setup, controllers.make_controller(cls, scenario=setup), n=3)
        assert [s.value for s in res.status] == ["ok", "diverged", "ok"], plant
        assert res.fail_reason[1] == "controller output not finite" and abs(res.fail_time[1] - 0.011) < 1e-9
        assert np.all(np.isfinite(res.state[:, [0, 2]])) and np.all(np.isfinite(res.metrics["iae_total"]))
    code, out, err = run_cli("montecarlo", "--controller", "nan_ctrl.py:NaNOne", "--scenario", ws / "tiny_thrust.toml",
                             "--n", 4, "--chunk", 4, "--json")  # fmt: skip
    summary = json.loads(out)
    assert code == 0 and summary["failed"] == 1, err
    failure = {"env": 1, "fail_time": pytest.approx(0.011), "reason": "controller output not finite"}
    assert summary["failures"][0] == failure


def test_tuning_penalises_the_particle_whose_controller_gives_nan(ws, monkeypatch):
    from heli_mj.tuning.core import PENALTY, TuneConfig, evaluate

    monkeypatch.chdir(ws)
    cfg = TuneConfig(controller="nan_ctrl.py:NaNOne", scenario=str(ws / "tiny.toml"), particles=3, iters=1, nthread=1)
    lo = np.array([b[0] for b in cfg.bounds])
    hi = np.array([b[1] for b in cfg.bounds])
    cost, bad, _ = evaluate(cfg, np.stack([lo + 0.5 * (hi - lo)] * 3))
    assert bad == 1 and cost[1] == PENALTY and np.all(cost[[0, 2]] < PENALTY)


def test_a_tuning_in_which_every_particle_diverged_is_not_a_result(ws, tmp_path):
    # the tiny step scenario keeps the pitch within ~4e-7 rad: a 1e-9 rad limit is left by every particle
    tight = write_scenario(tmp_path, "tight", base=str(ws / "tiny.toml"), **{"limits.pitch": 1e-9})
    code, _, err = run_cli("tune", "--scenario", tight, "--controller", "sta", "--particles", 2, "--iters", 1,
                           "--quiet", "--out", tmp_path / "t")  # fmt: skip
    assert code == 1 and "diverged" in err
    assert not (tmp_path / "t" / "best_gains.json").exists()


def test_a_negative_tuning_seed_is_one_line(ws):
    code, _, err = run_cli("tune", "--scenario", ws / "tiny.toml", "--particles", 2, "--iters", 1, "--seed", -1)
    assert code == 2 and "seed" in one_error_line(err)


# ----------------------------------------------------------- damaged files through the CLI
def test_a_corrupt_chunk_is_recomputed_and_said_so(ws, tmp_path):
    args = ("montecarlo", "--scenario", ws / "tiny.toml", "--n", 4, "--chunk", 2, "--json", "--out", tmp_path / "m")
    code, first, _ = run_cli(*args)
    assert code == 0
    chunk = sorted((tmp_path / "m" / "chunks").glob("chunk_*.npz"))[1]
    chunk.write_bytes(chunk.read_bytes()[:100])  # truncated, as by a crash of the disk, not of heli-mj
    code, again, err = run_cli(*args)
    assert code == 0 and json.loads(again) == json.loads(first)
    assert err.count("\n") == 1 and err.startswith("heli-mj: note: ") and "computing environments 2:4 again" in err
    assert np.load(chunk)["start"] == 2  # replaced by a good one


def test_a_corrupt_checkpoint_is_a_clear_error(ws, tmp_path):
    code, _, err = run_cli("tune", "--scenario", ws / "tiny.toml", "--controller", "sta", "--particles", 2,
                           "--iters", 1, "--quiet", "--out", tmp_path / "t")  # fmt: skip
    assert code == 0, err
    ckpt = tmp_path / "t" / "checkpoint.npz"
    raw = ckpt.read_bytes()
    for damage in (raw[: len(raw) // 2], b"", raw.replace(b"position", b"pXsition")):
        ckpt.write_bytes(damage)
        code, _, err = run_cli("tune", "--resume", tmp_path / "t", "--quiet")
        assert code == 2 and "checkpoint" in one_error_line(err) and str(ckpt) in err


@pytest.mark.parametrize(
    "what, body",
    [
        ("scenario", b'name = "caf\xe9"\nduration = 0.05\n'),
        ("gains", b'{"gains": [1, 2, "\xff"]}'),
        ("gains", b"3"),
        ("gains", b"null"),
        ("gains", b'["1", "2", "3", "4", "5", "6"]'),
        ("gains", b"[[1, 2], [3]]"),
        ("csv", b"t,pitch\n0,\xff\n1,1\n"),
        ("csv", b"t,pitch\nnan,0\n1,1\n"),
    ],
)
def test_bad_input_files_are_one_line_naming_the_file(ws, tmp_path, what, body):
    path = tmp_path / {"scenario": "s.toml", "gains": "g.json", "csv": "ref.csv"}[what]
    path.write_bytes(body)
    args = ["run", "--scenario", ws / "tiny.toml", "--controller", "sta"]
    if what == "scenario":
        args[2] = path
    elif what == "gains":
        args += ["--gains", path]
    else:
        args[2] = write_scenario(tmp_path, "withcsv", base=str(ws / "tiny.toml"), **{"reference.pitch.type": "file",
                                 "reference.pitch.file": str(path)})  # fmt: skip
    code, _, err = run_cli(*args)
    assert code == 2 and str(path) in one_error_line(err)


@pytest.mark.parametrize("name, body", [("history.csv", "iteration,best_cost\n1,x\n"), ("comparison.json", "[1, 2]")])
def test_report_reads_tuning_and_comparison_files_it_cannot_trust(ws, tmp_path, name, body):
    folder = tmp_path / "results"
    code, _, _ = run_cli("run", "--scenario", ws / "tiny.toml", "--out", folder / "sta", "--controller", "sta")
    assert code == 0
    (folder / name).write_text(body)
    code, _, err = run_cli("report", folder, "--out", tmp_path / "report")
    assert code == 2 and name in one_error_line(err)


# ----------------------------------------------------------- MuJoCo's log never escapes
def _no_mujoco_output(folder, err: str) -> None:
    assert not (folder / "MUJOCO_LOG.TXT").exists(), "MuJoCo wrote its log into the working directory"
    assert "WARNING" not in err and "Nan, Inf or huge" not in err, err


def test_tuning_on_mujoco_with_absurd_gains_keeps_mujoco_quiet(ws, tmp_path):
    """The compiled evaluation calls mj_step from its threads: MuJoCo's handler is silenced there too, and the
    volts that are not finite (inf·0 at gains of 1e300) never reach MuJoCo."""
    out = cli("tune", "--scenario", ws / "tiny_thrust.toml", "--controller", "sta", "--bounds", "1e300,1e301",
              "--particles", "4", "--iters", "2", "--quiet", cwd=tmp_path, timeout=300)  # fmt: skip
    assert out.returncode == 1 and "every particle diverged" in out.stderr, out.stderr
    _no_mujoco_output(tmp_path, out.stderr)


def test_a_volt_that_is_not_finite_never_reaches_mujoco(ws):
    """Compiled loop (absurd gains give inf·0) and Python loop (a user's controller returning NaN) alike: that
    environment stops as diverged with its reason, and MuJoCo counts no warning for it."""
    setup = S.resolve(S.load(str(ws / "tiny_thrust.toml")))
    huge = SuperTwistingSMC.Gains(*([1e300] * 6))
    fused = runner.run(setup, controllers.make_controller("sta", huge, scenario=setup), n=2)
    python = runner.run(setup, controllers.make_controller(f"{ws / 'nan_ctrl.py'}:NaNOne", scenario=setup), n=2)
    for res, which in ((fused, [0, 1]), (python, [1])):
        for i in which:
            assert res.status[i] == runner.Status.DIVERGED and res.fail_reason[i] == "controller output not finite"
    assert python.status[0] == runner.Status.OK


def test_linearize_refuses_states_mujoco_cannot_evaluate(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from heli_mj import HeliMjError, linearize
    from heli_mj.model.linear import state_matrices

    with pytest.raises(InputError, match="cannot be linearised about") as info:
        state_matrices(x0=[0, 1e200, 0, 1e200])
    assert "\n" not in str(info.value)
    for bad in ([0, 0, 0], [[0, 0], [0, 0], [0, 0]], "abc"):
        with pytest.raises(HeliMjError, match="x0 must be 4 numbers"):
            state_matrices(x0=bad)
    pytest.importorskip("control")
    with pytest.raises(InputError, match="x0 must be 4 numbers"):
        linearize(x0=[0, 0, 0])
    assert list(tmp_path.iterdir()) == []


def test_lqr_on_a_model_it_cannot_stabilise_is_one_line(tmp_path):
    xml = default_mjcf().read_text().replace('axis="0 -1 0" damping="0.8"', 'axis="0 -1 0" damping="1e20"')
    (tmp_path / "stiff.xml").write_text(xml)
    out = cli("run", "--controller", "lqr", "--mjcf", tmp_path / "stiff.xml", "--scenario", "step", cwd=tmp_path)
    assert out.returncode == 2 and "lqr" in one_error_line(out.stderr), out.stderr
    _no_mujoco_output(tmp_path, out.stderr)


# ----------------------------------------------------------- signals
def _started(cmd, cwd, until):
    """``heli-mj CMD…`` in a child; returns it once ``until()`` holds (polling), a hang bounded by 120 s."""
    p = subprocess.Popen([sys.executable, "-m", "heli_mj.cli", *map(str, cmd)], cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)  # fmt: skip
    for _ in range(12000):
        if until() or p.poll() is not None:
            break
        time.sleep(0.01)
    return p


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_signal_while_a_users_module_imports_is_one_line(tmp_path, sig, code, word):
    marker = tmp_path / "started"
    (tmp_path / "slow.py").write_text(f"import pathlib, time\npathlib.Path({str(marker)!r}).touch()\ntime.sleep(30)\n")
    p = _started(["run", "--controller", "slow.py:X"], tmp_path, marker.exists)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code and err.strip() == f"heli-mj: {word}", err


STARTING = r"""
import runpy, sys, time
sys.argv = ["/usr/bin/heli-mj", "--help"]


class Pause:
    # the command line's start-up, inside the package's import (heli_mj.cli imports its parser): say so, then wait
    def find_spec(self, name, path=None, target=None):
        if name == "heli_mj.cli.parser":
            sys.stdout.write("starting\n")
            sys.stdout.flush()
            time.sleep(60)
        return None


sys.meta_path.insert(0, Pause())
runpy.run_module("heli_mj.cli", run_name="__main__")
"""


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_signal_while_the_command_line_starts_is_one_line_and_a_library_import_changes_nothing(sig, code, word):
    """A signal to the ``heli-mj`` process while its modules still import (``main`` not yet running: the window
    ``heli_mj._startup`` covers) prints its one line. The child says when it is there, from an import hook, and
    the signal is sent then. Importing heli_mj as a library leaves the process's signal handlers as they were."""
    p = subprocess.Popen([sys.executable, "-c", STARTING], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline() == "starting\n"  # inside `import heli_mj.cli`, before main
        p.send_signal(sig)
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == code and err == f"heli-mj: {word}\n" and out == "", (p.returncode, out, err)
    # what the process had before (a shell's background job starts with SIGINT ignored), after the import
    library = ("import signal; was = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM); "
               "import heli_mj; print(signal.getsignal(signal.SIGINT) is was[0], "
               "signal.getsignal(signal.SIGTERM) is was[1])")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", library], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["True", "True"], out.stdout + out.stderr


class _RaisesWhenCollected:
    """An object whose finaliser raises ``kind``: Python cannot raise it there, and hands it to sys.unraisablehook
    (as it does a Ctrl-C that lands in a callback from C)."""

    def __init__(self, kind):
        self.kind = kind

    def __del__(self):
        raise self.kind()


@pytest.mark.parametrize("kind", [KeyboardInterrupt, Terminated])
def test_an_interrupt_python_cannot_raise_where_it_lands_is_raised_again_in_the_main_flow(monkeypatch, kind):
    """signals.terminating: a Ctrl-C or SIGTERM that lands where Python can only report it (a finaliser, a callback
    from C) is not lost: it is raised again, of its own kind, in the main thread's flow; anything else that is
    unraisable goes to the hook that was there before."""
    from heli_mj.signals import terminating

    seen = []
    monkeypatch.setattr(sys, "unraisablehook", lambda info: seen.append(type(info.exc_value)))
    alarm = signal.getsignal(signal.SIGALRM)
    waited = threading.Event()
    try:
        with pytest.raises(kind):
            with terminating():
                _RaisesWhenCollected(ValueError)  # collected at once: not an interrupt, the previous hook's
                assert seen == [ValueError]
                _RaisesWhenCollected(kind)
                waited.wait(60)  # the interrupt ends this wait; 60 s would be a hang, never a figure
        assert not waited.is_set() and seen == [ValueError]
        assert signal.getsignal(signal.SIGALRM) == alarm  # the caller's SIGALRM handler is back
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, alarm)
    assert sys.unraisablehook is not None and seen == [ValueError]


@pytest.mark.parametrize("kind", [KeyboardInterrupt, Terminated])
def test_an_interrupt_still_to_be_raised_again_when_the_context_ends_is_raised_there(monkeypatch, kind):
    """signals.terminating: the context may end before the re-raise's millisecond is up; the interrupt is then
    raised as the context ends, the timer is off and the caller's SIGALRM handler is back (none of it is left to
    go off later in the caller's code)."""
    from heli_mj.signals import terminating

    monkeypatch.setattr(sys, "unraisablehook", lambda info: None)
    mine = signal.signal(signal.SIGALRM, signal.SIG_IGN)
    armed = []
    setitimer = signal.setitimer
    monkeypatch.setattr(signal, "setitimer", lambda which, seconds, *a: armed.append(seconds))  # it never goes off
    try:
        with pytest.raises(kind):
            with terminating():
                _RaisesWhenCollected(kind)
                assert armed == [0.001]  # the re-raise is pending, so the body ends before it
        assert armed == [0.001, 0]  # the context put the timer off as it ended, and raised the interrupt itself
        assert signal.getsignal(signal.SIGALRM) == signal.SIG_IGN
    finally:
        setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, mine)


def test_sigterm_ends_tuning_with_a_valid_checkpoint_that_resumes_to_the_same_result(ws, tmp_path):
    args = ["tune", "--scenario", ws / "tiny_thrust.toml", "--controller", "sta", "--particles", "4", "--iters", "150",
            "--checkpoint-every", "1", "--seed", "5", "--quiet", "--json"]  # fmt: skip
    ckpt = tmp_path / "killed" / "checkpoint.npz"
    p = _started([*args, "--out", tmp_path / "killed"], tmp_path, ckpt.exists)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143 and err.strip().splitlines()[-1] == "heli-mj: terminated", err
    assert "Traceback" not in err
    resumed = cli("tune", "--resume", tmp_path / "killed", "--quiet", "--json", timeout=600)
    full = cli(*args, "--out", tmp_path / "full", timeout=600)
    assert resumed.returncode == 0 and full.returncode == 0, resumed.stderr + full.stderr
    assert json.loads(resumed.stdout)["gains"] == json.loads(full.stdout)["gains"]
    assert not [p.name for p in (tmp_path / "killed").iterdir() if p.name.startswith(".")]  # no temporary left


def test_sigterm_ends_a_campaign_with_one_line(ws, tmp_path):
    chunks = tmp_path / "mc" / "chunks"
    p = _started(["montecarlo", "--scenario", ws / "tiny_thrust.toml", "--n", "4000", "--chunk", "20", "--out",
                  tmp_path / "mc"], tmp_path, lambda: chunks.is_dir() and any(chunks.iterdir()))  # fmt: skip
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143 and err.strip().splitlines()[-1] == "heli-mj: terminated", err


# ----------------------------------------------------------- a user's code is the user's
USER_CODE = '''
import sys

import numpy as np
from heli_mj.controllers.linear import PID


class Raises(PID):
    name = "raises"

    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out):
        super().compute_into(t, q, q_dot, q_d, q_d_dot, q_d_ddot, out)
        if t > 0.005:
            raise ZeroDivisionError("my own bug")


class Exits(PID):
    name = "exits"

    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out):
        sys.exit(0)


class Prints(PID):
    name = "prints"

    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out):
        print("debug", t)
        super().compute_into(t, q, q_dot, q_d, q_d_dot, q_d_ddot, out)


class Zero(PID):
    name = "zero"

    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out):
        out[:] = 0.0
'''


@pytest.fixture
def user_code(tmp_path):
    (tmp_path / "mine.py").write_text(USER_CODE)
    return tmp_path


def test_an_exception_in_a_users_controller_is_the_controllers_with_its_line(ws, user_code):
    out = cli("run", "--controller", "mine.py:Raises", "--scenario", ws / "tiny_thrust.toml", cwd=user_code)
    line = one_error_line(out.stderr)
    assert out.returncode == 2 and "mine.py:Raises raised ZeroDivisionError: my own bug" in line, line
    assert "mine.py, line 14, in compute_into" in line and "internal error" not in line


def test_sys_exit_in_a_users_controller_is_an_error_not_a_finished_run(ws, user_code):
    out = cli("run", "--controller", "mine.py:Exits", "--scenario", ws / "tiny_thrust.toml", "--out", "o",
              cwd=user_code)  # fmt: skip
    assert out.returncode == 2 and "called sys.exit(0)" in one_error_line(out.stderr)
    assert not (user_code / "o").exists()


def test_a_users_prints_stay_off_the_json(ws, user_code):
    out = cli("run", "--controller", "mine.py:Prints", "--scenario", ws / "tiny_thrust.toml", "--json",
              cwd=user_code)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["controller"] == "prints" and "debug 0.0" in out.stderr


def test_a_subclass_that_changes_the_tick_runs_its_own_tick(ws, user_code):
    """Overriding compute_into of a built-in law: the compiled loop (which would run the parent's law) is not
    used, so the subclass's volts are the ones applied."""
    out = cli("run", "--controller", "mine.py:Zero", "--scenario", ws / "tiny_thrust.toml", "--json", cwd=user_code)
    pid = cli("run", "--controller", "pid", "--scenario", ws / "tiny_thrust.toml", "--json", cwd=user_code)
    mine, theirs = json.loads(out.stdout)["envs"][0], json.loads(pid.stdout)["envs"][0]
    assert mine["energy"]["total"] == 0.0 and theirs["energy"]["total"] > 0


# ----------------------------------------------------------- a result folder is one run's, whole
def test_a_result_folder_is_replaced_whole_never_mixed(ws, tmp_path):
    out = tmp_path / "r"
    code, _, err = run_cli("compare", "--controller", "smc,sta", "--scenario", ws / "tiny.toml", "--out", out)
    assert code == 0, err
    code, _, err = run_cli("run", "--controller", "pid", "--scenario", ws / "tiny.toml", "--out", out)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(RUN_FILES)  # the comparison is gone, not mixed in
    assert json.loads((out / "metrics.json").read_text())["controller"] == "pid"
    assert [p.name for p in tmp_path.iterdir()] == ["r"]  # no staging folder left beside it


def test_a_folder_of_someone_elses_files_is_refused_before_simulating(ws, tmp_path, monkeypatch):
    (tmp_path / "notes.txt").write_text("mine\n")
    monkeypatch.setattr(runner, "_run", lambda *a, **k: pytest.fail("simulated"))
    code, _, err = run_cli("run", "--scenario", ws / "long.toml", "--out", tmp_path)
    assert code == 2 and "holds files heli-mj did not write there (notes.txt)" in one_error_line(err)
    assert (tmp_path / "notes.txt").read_text() == "mine\n"


TOGETHER = r"""
import contextlib, os, sys, time
from pathlib import Path

import heli_mj.io as hio
from heli_mj.cli import main

gate, n = Path(sys.argv[1]), int(sys.argv[2])
written = hio.result_folder


@contextlib.contextmanager
def together(path):
    # each run writes its whole folder, then waits until every run has: the swaps all come after all the writes
    with written(path) as new:
        yield new
        (gate / str(os.getpid())).touch()
        for _ in range(12000):  # a hang is bounded (120 s), never a figure
            if len(list(gate.iterdir())) >= n:
                break
            time.sleep(0.01)
        else:
            sys.exit("the other runs never came")


hio.result_folder = together
sys.exit(main(sys.argv[3:]))
"""


def test_two_runs_into_one_folder_at_once_leave_one_whole_run(ws, tmp_path):
    """Four runs into one --out, each held after writing its folder until all four have written theirs, so their
    writes overlap for certain and their swaps race: one run's files, whole, and nothing beside them."""
    out, gate = tmp_path / "same", tmp_path / "gate"
    gate.mkdir()
    names = ("smc", "sta", "pid", "lqr")
    cmds = [[sys.executable, "-c", TOGETHER, str(gate), str(len(names)), "run", "--scenario", str(ws / "tiny.toml"),
             "--controller", c, "--out", str(out)] for c in names]  # fmt: skip
    procs = [subprocess.Popen(c, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for c in cmds]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert all(p.returncode == 0 for p in procs), errs
    assert len(list(gate.iterdir())) == len(names)  # every run was held at the gate, all at once
    shutil.rmtree(gate)
    which = json.loads((out / "metrics.json").read_text())["controller"]
    arrays = np.load(out / "timeseries.npz")
    csv_volts = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1, usecols=(8, 9), ndmin=2)
    np.testing.assert_allclose(csv_volts, arrays["volts"][:, 0], rtol=1e-6, atol=1e-9)  # one run's files together
    assert which in ("smc", "sta", "pid", "lqr") and sorted(p.name for p in tmp_path.iterdir()) == ["same"]


def test_kill_9_while_writing_leaves_the_earlier_result_and_the_next_run_cleans_up(ws, tmp_path):
    """A writer killed half-way leaves its staging folder (named with its process id) beside the target; the
    earlier result is untouched, and the next run writing there removes the leftover."""
    out = tmp_path / "r"
    assert run_cli("run", "--scenario", ws / "tiny.toml", "--controller", "smc", "--out", out)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    leftover = tmp_path / f".r.{dead.pid}.abc123.tmp"
    leftover.mkdir()
    (leftover / "metrics.json").write_text("{half")
    stale_tmp = tmp_path / f".junit.{dead.pid}.xyz.tmp.xml"
    stale_tmp.write_text("<half")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert run_cli("run", "--scenario", ws / "tiny.toml", "--controller", "sta", "--out", out)[0] == 0
    assert not leftover.exists()
    spec = ws / "spec_ok.toml"
    assert run_cli("check", spec, "--junit", tmp_path / "junit.xml", "--quiet")[0] == 0
    assert not stale_tmp.exists() and (tmp_path / "junit.xml").is_file()


def test_a_symlinked_target_is_written_through_and_stays_a_link(ws, tmp_path):
    real = tmp_path / "real.md"
    real.write_text("old\n")
    (tmp_path / "link.md").symlink_to(real)
    spec = ws / "spec_ok.toml"
    assert run_cli("check", spec, "--summary", tmp_path / "link.md", "--quiet")[0] == 0
    assert (tmp_path / "link.md").is_symlink() and real.read_text() != "old\n" and "diverged" in real.read_text()


def test_a_dangling_symlink_as_out_is_refused_before_simulating(ws, tmp_path, monkeypatch):
    (tmp_path / "gone").symlink_to(tmp_path / "nowhere")
    monkeypatch.setattr(runner, "_run", lambda *a, **k: pytest.fail("simulated"))
    code, _, err = run_cli("run", "--scenario", ws / "long.toml", "--out", tmp_path / "gone")
    assert code == 2 and "symbolic link" in one_error_line(err)


def test_tuning_into_another_runs_checkpoint_is_refused_unless_resumed_or_overwritten(ws, tmp_path):
    args = ["tune", "--scenario", ws / "tiny.toml", "--controller", "sta", "--particles", "2", "--iters", "2",
            "--quiet", "--out", tmp_path / "t"]  # fmt: skip
    assert run_cli(*args, "--iters", "1")[0] == 0
    ckpt = (tmp_path / "t" / "checkpoint.npz").read_bytes()
    code, _, err = run_cli(*args, "--seed", "9")
    assert code == 2 and "--resume" in one_error_line(err) and "--overwrite" in one_error_line(err)
    assert (tmp_path / "t" / "checkpoint.npz").read_bytes() == ckpt
    assert run_cli(*args, "--seed", "9", "--overwrite")[0] == 0


def test_a_folder_a_running_job_holds_is_refused(ws, tmp_path):
    from heli_mj.io import folder_lock

    with folder_lock(tmp_path / "busy", "--out"):
        code, _, err = within(120, run_cli, "montecarlo", "--scenario", ws / "tiny.toml", "--n", "2", "--out",
                              tmp_path / "busy")  # fmt: skip
        assert code == 2 and "another heli-mj run" in one_error_line(err)
    assert list((tmp_path / "busy").iterdir()) == []  # the lock leaves nothing behind


def test_excite_checks_both_of_its_files_before_writing_either(tmp_path):
    (tmp_path / "x.toml").mkdir()  # the scenario's name is taken by a folder
    code, _, err = within(120, run_cli, "excite", "--out", tmp_path / "x.csv")
    assert code == 2 and "x.toml" in one_error_line(err) and not (tmp_path / "x.csv").exists()


def test_report_on_an_nsga2_folder_draws_its_front_not_a_convergence(tmp_path):
    code, _, err = run_cli("report", ROOT / "docs" / "tuned" / "fsmc_nsga2", "--out", tmp_path / "rep")
    assert code == 0, err
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "NSGA-II front" in text and "convergence" not in text
    assert (tmp_path / "rep" / "nsga2_hypervolume.png").is_file()


# ----------------------------------------------------------- sizes refused where they are refused elsewhere
def test_a_check_spec_campaign_too_large_is_refused_at_once(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "_run", lambda *a, **k: pytest.fail("simulated"))
    spec = tmp_path / "huge.toml"
    spec.write_text('controller = "sta"\n[[case]]\nname = "a"\nscenario = "step"\n[case.montecarlo]\n'
                    'n = 1000000000000\nspread = 0.1\n[case.expect]\ndiverged = "== 0"\n')  # fmt: skip
    code, _, err = within(120, run_cli, "check", spec, "--quiet")
    assert code == 2 and "1000000000000 plants" in one_error_line(err)


def test_robust_tuning_too_large_is_refused_at_once(ws):
    code, _, err = within(120, run_cli, "tune", "--scenario", ws / "tiny.toml", "--robust", "1000000000,0.2")
    assert code == 2 and "of memory, above the limit" in one_error_line(err)


@pytest.mark.parametrize("argv, words", [
    (["excite", "--duration", "1e9"], "of memory, above the limit"),
    (["excite", "--seed", "-1"], "--seed"),
    (["tune", "--seed", "-3"], "--seed"),
    (["montecarlo", "--seed", str(2**40)], "--seed"),
])  # fmt: skip
def test_sizes_and_seeds_out_of_range_are_input_errors(tmp_path, argv, words):
    code, _, err = within(120, run_cli, *argv, *(["--out", tmp_path / "e.csv"] if argv[0] == "excite" else []))
    assert code == 2 and words in one_error_line(err) and "internal error" not in err


def test_python_api_shape_errors_are_the_projects(ws):
    from heli_mj import HeliMjError

    setup = S.resolve(S.load(str(ws / "tiny.toml")))
    ctrl = controllers.make_controller("sta", scenario=setup)
    for x0 in (np.zeros((1, 3)), np.zeros((3, 4)), "abc"):
        with pytest.raises(HeliMjError, match="x0 must"):
            runner.run(setup, ctrl, n=2, x0=x0)


# ----------------------------------------------------------- the rig link, the emulator and hil
class LockstepWire:
    """A rig's end of the link in a list: every command is answered at once by one measurement frame (lockstep),
    whose fields are given by ``fields(n)`` for the n-th answer; nothing waits on a clock. ``answer=False``: a
    rig that never answers."""

    def __init__(self, fields, answer: bool = True) -> None:
        self.fields, self.answer = fields, answer
        self.pending: list[bytes] = []
        self.commands: list[tuple[int, float, float]] = []  # (flags, Vp, Vy) of every command sent
        self.n = 0

    def send(self, data: bytes) -> None:
        from heli_mj.rig import link as rigio

        (c,) = rigio.Decoder(rigio.LinkStats()).feed(data, 0.0)
        self.commands.append((c.flags, *c.volts))
        if self.answer:
            self.n += 1
            t_us, counts, volts = self.fields(self.n)
            flags = rigio.M_LOCKSTEP | rigio.M_RATES | (rigio.M_ARMED if c.flags & rigio.C_ARM else 0)
            m = rigio.Measurement(self.n, t_us, c.seq, flags, counts, (0.0, 0.0), (0.0, 0.0), volts, 0.0)
            self.pending.append(rigio.encode_measurement(m))

    def recv(self) -> bytes:
        out, self.pending = b"".join(self.pending), []
        return out

    def wait(self, timeout: float) -> bool:
        return bool(self.pending)

    def close(self) -> None:
        pass


def wired_rig(wire: LockstepWire):
    """A :class:`heli_mj.rig.link.FrameRig` whose transport is ``wire``."""
    from heli_mj.rig import link as rigio

    class WiredRig(rigio.FrameRig):
        def open(self) -> None:
            self._transport = wire

    return WiredRig("udp://127.0.0.1:9")


class StepClock:
    """A simulated clock: every look at it is 10 ms later; waits return at once."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        self.t += 0.01
        return self.t

    def sleep_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline)


EXTREME = lambda n: (2**64 - 20_000 + 1000 * n, (2**31 - 1, -(2**31)), (1e308, -1e308))  # noqa: E731
"""A rig clock that passes 2**64 mid-session (µs), counts at the int32 limits, volts of ±1e308."""


def hil_session(ws, ctrl="pid", fields=EXTREME, duration=0.05, answer=True, **kw):
    from heli_mj.rig.hil import HilConfig, run_hil

    setup = S.resolve(S.load(str(ws / "tiny.toml")))
    wire = LockstepWire(fields, answer)
    controller = controllers.make_controller(ctrl, scenario=setup)
    config = HilConfig(realtime=False, connect_timeout=0.05, **kw)
    res = run_hil(setup, controller, wired_rig(wire), config, duration=duration, announce=lambda line: None,
                  clock=StepClock())  # fmt: skip
    return res, wire


def test_readings_at_the_limits_of_the_wires_types_are_logged_and_the_folder_is_whole(ws, tmp_path):
    from heli_mj.rig.hil import write_outputs
    from heli_mj.sysid.logs import read_log

    res, wire = hil_session(ws)  # failed before: OverflowError from the sample log, a clock beyond int64
    assert res.exit_code == 0 and res.timing["ticks"] == 50
    assert int(res.samples.t_us.max()) > 2**63 and int(res.samples.t_us.min()) < 1000  # the clock wrapped
    write_outputs(res, tmp_path / "s")
    log = read_log(tmp_path / "s" / "log.csv")
    assert abs(log.period - 1e-3) < 1e-9 and log.n == json.loads((tmp_path / "s" / "timing.json").read_text())[
        "log"]["rows"]  # fmt: skip
    assert np.all(log.volts[:, 0] == 1e308) and sorted(p.name for p in (tmp_path / "s").iterdir()) == sorted(
        (*RUN_FILES, "log.csv", "timing.json"))  # fmt: skip
    assert wire.commands[-1] == (0, 0.0, 0.0)  # 0 V, disarmed, last


USER_HIL = """
import sys
from heli_mj.controllers import get


class Boom(get("pid")):
    def compute_into(self, t, *args):
        super().compute_into(t, *args)
        if t > 0.01:
            raise ZeroDivisionError("the user's own")


class Leave(get("pid")):
    def compute_into(self, t, *args):
        super().compute_into(t, *args)
        if t > 0.01:
            sys.exit(0)
"""


@pytest.mark.parametrize("cls, words", [("Boom", "raised ZeroDivisionError: the user's own"),
                                        ("Leave", "called sys.exit(0)")])  # fmt: skip
def test_a_users_controller_failing_under_hil_is_the_users_with_0_v_first(ws, tmp_path, monkeypatch, cls, words):
    from heli_mj.errors import UserCodeError
    from heli_mj.rig import link as rigio

    path = tmp_path / "mine.py"
    path.write_text(USER_HIL)
    with pytest.raises(UserCodeError, match=re.escape(f"{words} ({path}, line ")):  # was: raw, or exit 0 with no line
        hil_session(ws, f"{path}:{cls}")
    wire = LockstepWire(EXTREME)
    monkeypatch.setattr(rigio, "open_rig", lambda url: wired_rig(wire))
    code, _, err = run_cli("hil", "--connect", "udp://127.0.0.1:9", "--scenario", ws / "tiny.toml", "--controller",
                           f"{path}:{cls}", "--no-realtime", "--duration", "0.05", "--out", tmp_path / "s")  # fmt: skip
    line = [ln for ln in err.splitlines() if not ln.startswith("heli-mj hil: armed")]
    assert code == 2 and len(line) == 1 and words in line[0] and f"{path}, line" in line[0], err
    assert wire.commands[-1] == (0, 0.0, 0.0) and any(f & rigio.C_ARM for f, *_ in wire.commands)
    assert not (tmp_path / "s").exists()  # no result of a session that failed


def test_hil_out_is_a_result_folder(ws, tmp_path, monkeypatch):
    from heli_mj.rig.hil import write_outputs
    from heli_mj.sysid import logs

    out = tmp_path / "s"
    write_outputs(hil_session(ws)[0], out)
    assert (out / "log.csv").is_file()
    never = hil_session(ws, answer=False)[0]
    assert never.exit_code == 5 and never.timing["ticks"] == 0
    write_outputs(never, out)  # was: the earlier session's log.csv beside this one's metrics.json
    assert not (out / "log.csv").exists() and json.loads((out / "metrics.json").read_text())["stop"] == "link_lost"
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    monkeypatch.setattr(logs, "write_log", lambda *a: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError):
        write_outputs(hil_session(ws)[0], out)  # fails half-way: the earlier session stays whole
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["s"]  # nothing staged left beside it
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / f".s.{dead.pid}.abc123.tmp").mkdir()  # what a writer killed (kill -9) half-way leaves
    (tmp_path / f".s.{dead.pid}.abc123.tmp" / "log.csv").write_text("t,Vp")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    write_outputs(never, out)  # the next session writing there removes it
    assert [p.name for p in tmp_path.iterdir()] == ["s"]
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="holds files heli-mj did not write there"):  # was: written into
        write_outputs(never, out)
    assert (out / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("argv, words", [
    (["hil", "--connect", "udp://[::1:5000"], "not a URL"),
    (["emulate", "--listen", "udp://[::1:5000"], "not a URL"),
    (["hil", "--connect", "udp://127.0.0.1:5000", "--cpu", "-1"], "--cpu -1: not a CPU this process may run on"),
    (["hil", "--connect", "udp://127.0.0.1:0"], "port in 1..65535"),
    (["hil", "--connect", "udp://127.0.0.1:5000?loss=0.5"], "unknown option 'loss'; udp:// takes no options"),
    (["emulate", "--listen", "udp://127.0.0.1:0?loss=0.5"], "unknown option 'loss'; udp:// takes no options"),
    (["hil", "--connect", "serial:///dev/null?baud=2.5"], "baud must be a whole number"),
    (["hil", "--connect", "serial:///dev/null?baud"], "malformed options"),
    (["hil", "--connect", "serial:///dev/null?baud=1234"], "baud must be one of 9600,"),
])  # fmt: skip
def test_bad_rig_input_is_exit_2_not_an_internal_error(ws, argv, words):
    code, _, err = within(60, run_cli, *argv, "--scenario", ws / "tiny.toml", "--duration", "0.01")
    assert code == 2 and words in one_error_line(err) and "internal error" not in err


def test_the_rig_python_api_raises_the_projects_errors(ws):
    from heli_mj import HeliMjError
    from heli_mj.rig import link as rigio
    from heli_mj.rig.emulate import EmulatorConfig, emulate
    from heli_mj.rig.hil import HilConfig, run_hil, write_outputs

    setup = S.resolve(S.load(str(ws / "tiny.toml")))
    ctrl = controllers.make_controller("pid", scenario=setup)
    rig = rigio.open_rig("udp://127.0.0.1:9")
    opened = wired_rig(LockstepWire(EXTREME))
    opened.open()
    bad = [
        *(lambda u=u: rigio.open_rig(u) for u in ("udp://[::1:5000", 5, None, "udp://h:0", "udp://h:1?x=1", "udp://h",
                                                  "serial:///dev/x?baud=2.5", "serial:///dev/x?speed=9", "udp://h:1/x",
                                                  "quanser://aero/0?x=1", "udp://h:\u0661")),
        *(lambda u=u: rigio.open_transport(u, server=False) for u in ("udp://a\x00b:1", "serial:///dev/x\x00",
                                                                        "udp://h\n:1", "serial:///" + "x" * 5000)),
        lambda: rig.read(), lambda: rig.write((0.0, 0.0)),  # before open: were AssertionError
        lambda: opened.read(float("inf")), lambda: opened.read("1"), lambda: opened.read(-1),
        lambda: opened.write((float("nan"), 0.0)), lambda: opened.write(1.0), lambda: opened.write((1, 2, 3)),
        lambda: EmulatorConfig("udp://127.0.0.1:0", counts=(2.5, 2880)),  # was accepted
        lambda: EmulatorConfig("udp://127.0.0.1:0", counts=(True, 4)),
        lambda: EmulatorConfig("udp://127.0.0.1:0", duration=-1.0),
        lambda: EmulatorConfig("udp://127.0.0.1:0", duration=float("nan")),
        lambda: EmulatorConfig("udp://127.0.0.1:0", seed=-1), lambda: EmulatorConfig("udp://127.0.0.1:0", seed=2.5),
        lambda: EmulatorConfig("udp://127.0.0.1:0", latency="1"), lambda: EmulatorConfig("udp://[::1", seed=0),
        lambda: EmulatorConfig("udp://127.0.0.1:0", lockstep="yes"), lambda: EmulatorConfig(None),
        lambda: HilConfig(cpu=-1), lambda: HilConfig(cpu="0"), lambda: HilConfig(cpu=True),
        lambda: HilConfig(cpu=10**6), lambda: HilConfig(link_timeout="x"), lambda: HilConfig(priority=0),
        lambda: HilConfig(connect_timeout=None), lambda: HilConfig(realtime=1),
        lambda: HilConfig(spin=-1e-4), lambda: HilConfig(spin=float("nan")), lambda: HilConfig(spin="all"),
        lambda: run_hil(None, ctrl, rig), lambda: run_hil(setup, None, rig), lambda: run_hil(setup, ctrl, "udp://x:1"),
        lambda: run_hil(setup, ctrl, rig, duration=-1.0),  # was accepted
        lambda: run_hil(setup, ctrl, rig, duration="1"), lambda: run_hil(setup, ctrl, rig, config={}),
        lambda: run_hil(setup, ctrl, rig, live=5), lambda: run_hil(setup, ctrl, rig, announce="x"),
        lambda: run_hil(setup, ctrl, rig, clock=1.0),
        lambda: emulate(None, EmulatorConfig("udp://127.0.0.1:0")), lambda: emulate(setup, "udp://127.0.0.1:0"),
        lambda: emulate(setup, EmulatorConfig("udp://127.0.0.1:0"), transport=3),
        lambda: emulate(setup, EmulatorConfig("udp://127.0.0.1:0"), should_stop=True),
        lambda: write_outputs(None, "x"),
    ]  # fmt: skip
    for i, call in enumerate(bad):
        with pytest.raises(HeliMjError) as got:
            call()
        assert "\n" not in str(got.value) and str(got.value), i
    opened.close()
    good = EmulatorConfig("udp://127.0.0.1:0", counts=(np.int64(2880), 4096), duration=math.inf)
    assert good.counts == (2880, 4096) and type(good.counts[0]) is int
    assert HilConfig(cpu=np.int64(min(os.sched_getaffinity(0)))).cpu == min(os.sched_getaffinity(0))
    assert HilConfig(spin=math.inf).spin == math.inf and HilConfig(spin=np.float32(0)).spin == 0.0


class ReadingWire(LockstepWire):
    """A lockstep rig whose every reading is ``q``, ``q_dot`` and applied ``volts``."""

    def __init__(self, q, q_dot, volts) -> None:
        super().__init__(lambda n: (1000 * n, (0, 0), volts))
        self.q, self.q_dot = q, q_dot

    def send(self, data: bytes) -> None:
        super().send(data)
        from heli_mj.rig import link as rigio

        m = rigio.Decoder(rigio.LinkStats()).feed(self.pending.pop(), 0.0)[0]
        m = rigio.Measurement(m.seq, m.t_us, m.cmd_seq, m.flags, m.counts, self.q, self.q_dot, m.volts, 0.0)
        self.pending.append(rigio.encode_measurement(m))


@pytest.mark.parametrize("q, q_dot, volts, code, message, source", [
    ((1e308, 0.0), (0.0, 0.0), (0.0, 0.0), 4, "|pitch| = 1e+308 rad > 1.5708 rad at t = 0.000 s", None),
    ((0.0, 0.0), (0.0, -1e308), (0.0, 0.0), 4, "|rate| = 1e+308 rad/s > 50 rad/s at t = 0.000 s", None),
    ((0.0, 0.0), (0.0, 0.0), (math.nan, math.inf), 0, "", "loop ticks"),
])  # fmt: skip
def test_absurd_rig_readings_are_reported_in_a_line_and_logged_readably(ws, tmp_path, q, q_dot, volts, code, message,
                                                                         source):  # fmt: skip
    from heli_mj.cli.hil import HIL_FILES
    from heli_mj.rig.hil import SESSION_FILES, HilConfig, run_hil, write_outputs
    from heli_mj.sysid.logs import read_log

    assert HIL_FILES == SESSION_FILES  # the command checks the folder for what write_outputs writes
    setup = S.resolve(S.load(str(ws / "tiny.toml")))
    wire = ReadingWire(q, q_dot, volts)
    res = run_hil(setup, controllers.make_controller("pid", scenario=setup), wired_rig(wire), HilConfig(realtime=False),
                  duration=0.05, announce=lambda line: None, clock=StepClock())  # fmt: skip
    assert res.exit_code == code and message in res.message and len(res.message) < 120  # was: 300 digits of 1e308
    write_outputs(res, tmp_path / "s")
    if source is not None:  # was: a log.csv of NaN volts, which read_log refuses
        assert json.loads((tmp_path / "s" / "timing.json").read_text())["log"]["source"] == source
        assert read_log(tmp_path / "s" / "log.csv").n == 50


def test_the_emulators_encoder_counts_wrap_as_a_32_bit_counter_does(ws):
    """An encoder of 2**40 counts per revolution at 0.5 rad: beyond the wire's int32 (was: struct.error, exit 3)."""
    from heli_mj.rig import link as rigio
    from heli_mj.rig.emulate import EmulatorConfig, emulate

    class Capture:
        def __init__(self) -> None:
            self.url, self.sent = "capture://", []

        def send(self, data: bytes) -> None:
            self.sent.append(data)

        def recv(self) -> bytes:
            return b""

        def wait(self, timeout: float) -> bool:
            return False

        def close(self) -> None:
            pass

    wire = Capture()
    setup = S.resolve(S.load(str(ws / "tiny.toml")).replace(initial_state=[0.5, 0.0, -3.0, 0.0]))
    config = EmulatorConfig("udp://127.0.0.1:0", counts=(2**40, 2**40), watchdog=0.0)
    emulate(setup, config, transport=wire, announce=lambda url: None, should_stop=lambda: bool(wire.sent))
    (m,) = rigio.Decoder(rigio.LinkStats()).feed(wire.sent[0], 0.0)
    exact = [round(a / (2 * math.pi / 2**40)) for a in m.q]
    assert m.q == pytest.approx((0.5, -3.0), abs=1e-9) and abs(exact[0]) > 2**31 and abs(exact[1]) > 2**31
    assert list(m.counts) == [(c + 2**31) % 2**32 - 2**31 for c in exact]
