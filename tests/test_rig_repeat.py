"""benchmarks/rig_repeat.py: the rig against itself, on generated logs (two noisy runs of one controller)."""

from __future__ import annotations

import json
import math
import runpy
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from helpers import aero_closed_loop_log, benchmark_module, one_line_exit_2

from heli_mj.sysid.manifest import read_manifest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Two experiments' folders as the public set lays them out: the PD run twice (encoder noise of two seeds),
    the PID once (in one experiment only: nothing to compare)."""
    root = tmp_path_factory.mktemp("aero")
    for experiment, seed in (("closed-loop-nominal", 1), ("closed-loop-added-mass", 2)):
        aero_closed_loop_log(root / experiment / "pd", duration=11.5, noise=2e-4, seed=seed)
    aero_closed_loop_log(root / "closed-loop-nominal" / "pid", controller="examples/aero_double_integrator.py:PID",
                         duration=3.0)  # fmt: skip
    return root


def _run(*args: str) -> None:
    path = ROOT / "benchmarks" / "rig_repeat.py"
    with mock.patch.object(sys, "argv", [str(path), *args]), mock.patch.object(sys, "path", [str(path.parent),
                                                                                             *sys.path]):  # fmt: skip
        with pytest.raises(SystemExit) as done:
            runpy.run_path(str(path), run_name="__main__")
    assert done.value.code == 0


def test_two_runs_of_one_controller_against_a_hand_computation(data, tmp_path, capsys):
    _run("--data", str(data), "--out", str(tmp_path / "r.json"), "--md", str(tmp_path / "r.md"))
    r = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))
    (p,) = r["pairs"]  # the PID ran in one experiment only
    assert p["controller"] == "pd" and p["logs"] == ["closed-loop-nominal/pd", "closed-loop-added-mass/pd"]
    a, b = (read_manifest(data / e / "pd" / "log.toml") for e in ("closed-loop-nominal", "closed-loop-added-mass"))
    ref = np.column_stack([np.loadtxt(data / "closed-loop-nominal" / "pd" / "session.csv", delimiter=",",
                                      skiprows=1, usecols=c) for c in (7, 8)])  # fmt: skip
    dt = a.period
    iae = [[sum(abs(float(q[k, i]) - float(ref[k, i])) for k in range(a.n)) * dt for i in range(2)]
           for q in (a.angles, b.angles)]  # fmt: skip
    assert p["samples"] == a.n and p["span_s"] == pytest.approx(a.n * dt, rel=1e-12)
    assert np.allclose(p["iae"], iae, rtol=1e-12, atol=0)
    assert p["iae_diff"] == pytest.approx([iae[1][i] / iae[0][i] - 1 for i in range(2)], rel=1e-9)
    rms = [math.sqrt(sum((float(b.angles[k, i]) - float(a.angles[k, i])) ** 2 for k in range(a.n)) / a.n)
           for i in range(2)]  # fmt: skip
    assert p["rms_between"] == pytest.approx(rms, rel=1e-12) and min(rms) > 0  # the noise parts the runs
    # at rest: from SETTLE_S after the reference's last step, each run's mean offset from the reference
    settle = benchmark_module("bench_real_rig").SETTLE_S
    t = a.t - a.t[0]
    last = np.flatnonzero(np.any(np.diff(ref, axis=0) != 0, axis=1))[-1] + 1  # the step's first sample
    rest = t >= t[last] + settle
    assert 0.5 < t[last] + settle < t[-1] - 0.5  # a second at rest
    for k, run in enumerate((a, b)):
        assert p["rest_offset"][k] == pytest.approx((run.angles[rest] - ref[rest]).mean(axis=0).tolist(), rel=1e-9)
    assert r["iae_diff_worst"] == pytest.approx([abs(v) for v in p["iae_diff"]], rel=1e-12)
    md = (tmp_path / "r.md").read_text(encoding="utf-8")
    assert md.startswith("# The rig against itself") and "| pd | 11.5 |" in md
    assert f"{100 * p['iae_diff'][0]:+.1f} %" in md
    assert not [f for f in tmp_path.iterdir() if f.name not in ("r.json", "r.md")]  # written atomically


def test_the_same_run_twice_is_the_rig_repeating_itself_exactly(data, tmp_path):
    twice = tmp_path / "twice"
    for e in ("closed-loop-nominal", "closed-loop-added-mass"):
        (twice / e / "pd").mkdir(parents=True)
        for f in ("log.toml", "session.csv"):
            (twice / e / "pd" / f).write_bytes((data / "closed-loop-nominal" / "pd" / f).read_bytes())
    _run("--data", str(twice), "--out", str(tmp_path / "r.json"))
    (p,) = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))["pairs"]
    assert p["iae_diff"] == [0.0, 0.0] and p["rms_between"] == [0.0, 0.0] and p["iae"][0] == p["iae"][1]


def test_beside_a_benchmark_result_pools_its_closed_loops_on_the_same_logs(data, tmp_path):
    """--beside JSON: a bench_real_rig result's calibrated closed loops on the pairs' logs, pooled by hand."""
    logs = [{"log": "closed-loop-nominal/pd", "samples": 100, "closed_loop": {"heli_mj": {
                "rms": [3e-3, 1e-3], "iae_model": [1.1, 2.0], "iae_rig": [1.0, 2.5]}}},
            {"log": "closed-loop-added-mass/pd", "samples": 300, "closed_loop": {"heli_mj": {
                "rms": [5e-3, 2e-3], "iae_model": [0.9, 2.0], "iae_rig": [1.0, 2.0]}}},
            {"log": "pitch-impulse", "samples": 50}]  # fmt: skip
    (tmp_path / "bench.json").write_text(json.dumps({"commit": "abc1234", "logs": logs}), encoding="utf-8")
    _run("--data", str(data), "--beside", str(tmp_path / "bench.json"), "--out", str(tmp_path / "r.json"),
         "--md", str(tmp_path / "r.md"))  # fmt: skip
    r = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))
    m = r["beside"]
    assert m["commit"] == "abc1234" and m["file"] == str(tmp_path / "bench.json")
    assert m["rms_pooled"] == pytest.approx([math.sqrt((100 * 9e-6 + 300 * 25e-6) / 400),
                                             math.sqrt((100 * 1e-6 + 300 * 4e-6) / 400)], rel=1e-12)  # fmt: skip
    assert m["iae_diff"] == {"closed-loop-nominal/pd": pytest.approx([0.1, -0.2]),
                             "closed-loop-added-mass/pd": pytest.approx([-0.1, 0.0])}  # fmt: skip
    md = (tmp_path / "r.md").read_text(encoding="utf-8")
    assert f"--beside {tmp_path / 'bench.json'}" in md.splitlines()[2]
    ratio = m["rms_pooled"][0] / r["rms_between_pooled"][0]
    assert f"{ratio:.2f}× and" in md and "closed-loop-nominal/pd +10 % / -20 %" in md
    (tmp_path / "short.json").write_text(json.dumps({"commit": "x", "logs": logs[1:]}), encoding="utf-8")
    line = one_line_exit_2("rig_repeat.py", "--data", str(data), "--beside", str(tmp_path / "short.json"))
    assert "no closed loop of closed-loop-nominal/pd" in line
    line = one_line_exit_2("rig_repeat.py", "--data", str(data), "--beside", str(tmp_path / "r.md"))
    assert "not a result of bench_real_rig.py" in line


def test_bad_data_is_one_line_and_exit_2(data, tmp_path):
    assert "--data DIR is required" in one_line_exit_2("rig_repeat.py")
    assert "not a folder" in one_line_exit_2("rig_repeat.py", "--data", str(tmp_path / "none"))
    assert "no controller ran in both" in one_line_exit_2("rig_repeat.py", "--data", str(tmp_path))
    other = tmp_path / "other"  # the same controller against another reference: not a repeat
    aero_closed_loop_log(other / "closed-loop-nominal" / "pd", duration=2.0)
    aero_closed_loop_log(other / "closed-loop-added-mass" / "pd", duration=2.0, step=(0.3, 0.6))
    assert "no controller ran the same reference" in one_line_exit_2("rig_repeat.py", "--data", str(other))
    bare = tmp_path / "bare"  # a log without a reference: no closed loop to compare
    for e in ("closed-loop-nominal", "closed-loop-added-mass"):
        src = aero_closed_loop_log(bare / e / "pd", duration=1.0)
        src.write_text("\n".join(ln for ln in src.read_text(encoding="utf-8").splitlines() if "_ref" not in ln),
                       encoding="utf-8")  # fmt: skip
    assert "needs the log's reference" in one_line_exit_2("rig_repeat.py", "--data", str(bare))


def test_the_committed_result_is_the_scripts_rendering():
    """benchmarks/rig_repeat.md is what the script renders from its committed JSON."""
    mod = benchmark_module("rig_repeat")
    r = json.loads((ROOT / "benchmarks" / "rig_repeat.json").read_text(encoding="utf-8"))
    assert (ROOT / "benchmarks" / "rig_repeat.md").read_text(encoding="utf-8") == mod.render(r)
