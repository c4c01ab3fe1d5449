"""Acceptance checks: ``heli-mj check SPEC.toml`` and ``heli_mj.testing``.

Short scenarios on the analytic plant, except the project's own spec
(``specs/thesis.toml``), which runs as CI runs it.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from helpers import cli, write_scenario

from heli_mj import controllers
from heli_mj.apps import montecarlo as mc
from heli_mj.apps.check import Bound, Window, load_spec
from heli_mj.cli import main
from heli_mj.controllers.linear import PID
from heli_mj.errors import SpecError
from heli_mj.sim import runner
from heli_mj.sim import scenario as S
from heli_mj.testing import assert_meets, check

ROOT = Path(__file__).resolve().parents[1]

SPEC = """
controller = "fsmc"

[[case]]
name = "tracks"
scenario = "short.toml"
plant = "analytic"

[case.expect]
"iae.total" = "{iae}"
"tv.Vp" = "<= 1000"
"max_error.pitch@t>=0.5" = "<= 0.5"
diverged = "== 0"

[[case]]
name = "two plants"
scenario = "short.toml"
plants = ["analytic", "ideal"]

[case.expect]
"rms.pitch" = "<= 1"
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("check")
    write_scenario(d, "short", duration=1.0)
    return d


def spec_file(folder: Path, text: str = SPEC, name: str = "spec", **fmt) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(text.format(**({"iae": "<= 10"} | fmt)) if "{iae}" in text else text)
    return path


def short(folder: Path, plant: str = "analytic"):
    return S.resolve(str(folder / "short.toml"), plant=plant)


# ------------------------------------------------------------- exit codes and outputs
def test_passing_spec_exits_0_with_the_table(folder):
    out = cli("check", spec_file(folder), "--quiet")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[1].split() == ["case", "controller", "plant", "criterion", "measured", "bound", "margin", "unit"] + [
        "result"
    ]
    rows = [ln for ln in lines if ln.startswith(("tracks", "two plants"))]
    assert len(rows) == 4 + 2  # 4 criteria on one plant, 1 criterion on two plants
    assert all(ln.rstrip().endswith("pass") for ln in rows)
    assert any("ideal" in ln and "rms.pitch" in ln for ln in rows)
    assert "all 6 criteria hold" in lines[-1]
    assert out.stderr == ""


def test_failing_spec_exits_1_shows_the_criterion_and_writes_reports(folder, tmp_path):
    path = spec_file(folder, name="failing", iae="<= 0.001")
    junit, summary, rrd = tmp_path / "ci" / "report.xml", tmp_path / "summary.md", tmp_path / "rrd"
    out = cli("check", path, "--junit", junit, "--summary", summary, "--rrd-failures", rrd)
    assert out.returncode == 1, out.stderr
    row = next(ln for ln in out.stdout.splitlines() if "iae.total" in ln)
    assert "FAIL" in row and "<= 0.001" in row
    measured = float(row.split()[4])
    assert measured > 0.001
    margin = float(row.split()[7])
    assert margin == pytest.approx(0.001 - measured, rel=1e-3)
    assert "1 of 6 criteria FAILED" in out.stdout
    assert "tracks: fsmc on short [analytic], 1 run" in out.stderr  # progress goes to stderr

    # JUnit: one suite, one testcase per case × plant × criterion, the failure with value and bound
    root = ET.parse(junit).getroot()
    suites = root.findall("testsuite")
    assert len(suites) == 1 and suites[0].get("name") == "failing"
    assert suites[0].get("tests") == "6" and suites[0].get("failures") == "1"
    cases = suites[0].findall("testcase")
    assert [(c.get("classname"), c.get("name")) for c in cases] == [
        ("failing.tracks", "analytic: iae.total"),
        ("failing.tracks", "analytic: tv.Vp"),
        ("failing.tracks", "analytic: max_error.pitch@t>=0.5"),
        ("failing.tracks", "analytic: diverged"),
        ("failing.two plants", "analytic: rms.pitch"),
        ("failing.two plants", "ideal: rms.pitch"),
    ]
    failures = [c for c in cases if c.find("failure") is not None]
    assert len(failures) == 1 and failures[0].get("name") == "analytic: iae.total"
    message = failures[0].find("failure").get("message")
    assert f"{measured:.4g} rad·s" in message and "<= 0.001" in message
    assert all(float(c.get("time")) >= 0 for c in cases)

    # Markdown summary
    md = summary.read_text()
    assert md.startswith("### ❌ heli-mj check") and "1 of 6 criteria failed" in md
    md_rows = [ln for ln in md.splitlines() if ln.startswith("| tracks")]
    assert len(md_rows) == 4 and sum("❌" in ln for ln in md_rows) == 1
    assert "`iae.total`" in next(ln for ln in md_rows if "❌" in ln)

    # a recording of the failing case only
    assert sorted(p.name for p in rrd.iterdir()) == ["tracks_analytic.rrd"]
    assert (rrd / "tracks_analytic.rrd").stat().st_size > 0


def _case(body: str, head: str = 'controller = "fsmc"\n') -> str:
    return f'{head}[[case]]\nname = "c"\nscenario = "short.toml"\nplant = "analytic"\n{body}'


@pytest.mark.parametrize(
    "text, needle",
    [
        (_case('[case.expect]\n"iaee.total" = "<= 1"'), "unknown metric 'iaee'"),
        (_case('plnat = "thrust"\n[case.expect]\n"iae.total" = "<= 1"'), "unknown key 'plnat'"),
        (_case('[case.expect]\n"iae.total" = "<= 1"', head='controler = "fsmc"\n'), "unknown key 'controler'"),
        (_case('[case.expect]\n"iae.total" = "<= abc"'), "malformed bound '<= abc'"),
        (_case('[case.expect]\n"iae.total" = "0.35"'), "malformed bound '0.35'"),
        (_case('[case.expect]\n"iae.total" = 0.35'), "bound 0.35 must be a string"),
        (_case('[case.expect]\n"iae.total" = "<= nan"'), "malformed bound '<= nan'"),
        (_case('[case.expect]\n"max_error.total" = "<= 1"'), "max_error has no part 'total'"),
        (_case('[case.expect]\n"iae.total.p95" = "<= 1"'), "needs a [case.montecarlo] block"),
        (_case('[case.expect]\n"iae.total@t>=5" = "<= 1"'), "window t>=5 holds fewer than 2 control ticks"),
        (_case('[case.expect]\n"iae.total@t=>0.5" = "<= 1"'), "malformed window 't=>0.5'"),
        (_case('[case.expect]\n"iae.total" = "< baseline"'), "relative to a baseline"),
        (_case('[case.montecarlo]\nn = 2\nspread = 0.1\n[case.expect]\n"iae.total" = "<= 1"'), "iae.total.p95"),
        (_case('[case.montecarlo]\nn = 0\nspread = 0.1\n[case.expect]\ndiverged = "== 0"'), "n must be"),
        (_case('[case.expect]\n"iae.total" = "<= 1"', head='controller = "nope"\n'), "unknown controller 'nope'"),
        (_case('[case.expect]\n"iae.total" = "<= 1"').replace("short.toml", "nope"), "unknown scenario 'nope'"),
    ],
)
def test_bad_spec_exits_2_with_one_line(folder, tmp_path, capsys, text, needle):
    path = tmp_path / "bad.toml"
    (tmp_path / "short.toml").write_text((folder / "short.toml").read_text())
    path.write_text(text)
    assert main(["check", str(path)]) == 2  # in-process: any other exception would fail the test
    out = capsys.readouterr()
    assert out.out == ""
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("heli-mj: error: "), out.err
    assert needle in lines[0] and str(path) in lines[0]
    with pytest.raises(SpecError, match=r"bad\.toml"):
        load_spec(path)


def test_bad_spec_in_a_child_process(folder):
    """As a user runs it: unknown metric, unknown key, malformed bound."""
    for body, needle in (
        ('[case.expect]\n"iaee.total" = "<= 1"', "unknown metric 'iaee'"),
        ('plnat = "thrust"\n[case.expect]\n"iae.total" = "<= 1"', "unknown key 'plnat'"),
        ('[case.expect]\n"iae.total" = "<= abc"', "malformed bound '<= abc'"),
    ):
        path = folder / "bad.toml"
        path.write_text(_case(body))
        out = cli("check", path, process=True)
        assert out.returncode == 2 and out.stdout == "" and "Traceback" not in out.stderr
        assert out.stderr.count("\n") == 1 and out.stderr.startswith("heli-mj: error: ") and needle in out.stderr


def test_bad_overrides_exit_2(folder, tmp_path):
    path = spec_file(folder)
    gains = tmp_path / "g.json"
    controllers.get("fsmc").default_gains().save(gains, controller="fsmc")
    for args, needle in (
        (("--controller", "nope"), "unknown controller 'nope'"),
        (("--controller", "sta", "--gains", gains), "holds gains for controller 'fsmc', not 'sta'"),
        (("--gains", tmp_path / "missing.json"), "gains file not found"),
    ):
        out = cli("check", path, *args)
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2 and len(lines) == 1 and needle in lines[0], (args, out.stderr)


# ------------------------------------------------------------- what is measured
def test_controller_and_gains_overrides(folder, tmp_path):
    path = spec_file(folder)
    setup = short(folder)
    sta = controllers.get("sta")
    gains = sta.Gains.from_vector(sta.default_gains().to_vector() * 0.5)
    gains_file = tmp_path / "sta.json"
    gains.save(gains_file, controller="sta")
    direct = runner.run(setup, controllers.make_controller("sta", gains, scenario=setup))
    default = runner.run(setup, controllers.make_controller("sta", scenario=setup))

    result = check(path, controller="sta", gains=gains_file)
    assert result.controller == "sta" and {c.controller for c in result.criteria} == {"sta"}
    iae = next(c for c in result.criteria if c.criterion == "iae.total")
    assert iae.measured == pytest.approx(direct.metrics["iae_total"][0], rel=1e-12)
    assert iae.measured != pytest.approx(default.metrics["iae_total"][0], rel=1e-6)

    out = cli("check", path, "--controller", "sta", "--gains", gains_file, "--quiet")
    assert out.returncode == 0, out.stderr
    row = next(ln for ln in out.stdout.splitlines() if "iae.total" in ln)
    assert row.split()[1:3] == ["sta", "analytic"] and float(row.split()[4]) == pytest.approx(iae.measured, 1e-3)


def test_time_window_is_the_metric_on_those_ticks(folder):
    setup = short(folder)
    res = runner.run(setup, controllers.make_controller("fsmc", scenario=setup))
    err = np.abs(res.state[:, 0, 0::2] - res.reference)
    later = res.t >= 0.5
    spec = {
        "controller": "fsmc",
        "case": [
            {
                "name": "windows",
                "scenario": str(folder / "short.toml"),
                "plant": "analytic",
                "expect": {
                    "max_error.pitch@t>=0.5": "<= 1",
                    "max_error.yaw@ 0.25 <= t < 0.5": "<= 1",
                    "iae.pitch@t<0.5": "<= 1",
                    "max_error.pitch": "<= 1",
                },
            }
        ],
    }
    got = {c.criterion: c.measured for c in check(spec).criteria}
    assert got["max_error.pitch@t>=0.5"] == err[later, 0].max()
    assert got["max_error.yaw@ 0.25 <= t < 0.5"] == err[(res.t >= 0.25) & (res.t < 0.5), 1].max()
    assert got["iae.pitch@t<0.5"] == pytest.approx(err[res.t < 0.5, 0].sum() * setup.control_dt, rel=1e-12)
    assert got["max_error.pitch"] == err[:, 0].max() > got["max_error.pitch@t>=0.5"]


def test_montecarlo_percentiles_are_over_the_campaigns_plants(folder):
    setup = short(folder)
    campaign = mc.run_campaign(mc.CampaignConfig(controller="fsmc", scenario=setup, n=5, spread=0.2, seed=3))
    assert campaign.ok.all()
    spec = {
        "controller": "fsmc",
        "case": [
            {
                "name": "robust",
                "scenario": str(folder / "short.toml"),
                "plant": "analytic",
                "montecarlo": {"n": 5, "spread": 0.2, "seed": 3},
                "expect": {
                    "iae.total.p95": "<= 10",
                    "iae.total.p50": "<= 10",
                    "tv.total.max": "<= 1e6",
                    "max_error.yaw.mean": "<= 10",
                    "diverged": "== 0",
                },
            }
        ],
    }
    got = {c.criterion: c.measured for c in check(spec).criteria}
    assert got["iae.total.p95"] == pytest.approx(np.percentile(campaign.iae, 95), rel=1e-12)
    assert got["iae.total.p50"] == pytest.approx(np.median(campaign.iae), rel=1e-12)
    assert got["tv.total.max"] == pytest.approx(campaign.tv.max(), rel=1e-12)
    assert got["max_error.yaw.mean"] == pytest.approx(campaign.max_error[:, 1].mean(), rel=1e-12)
    assert got["diverged"] == 0


def test_diverged_environments_are_counted_and_fail_single_run_metrics(folder, tmp_path):
    tight = write_scenario(tmp_path, "tight", base=str(folder / "short.toml"), **{"limits.pitch": 0.05})
    spec = {
        "controller": "fsmc",
        "case": [
            {
                "name": "one",
                "scenario": tight,
                "plant": "analytic",
                "expect": {"diverged": "== 0", "iae.total": "<= 9"},
            },
            {
                "name": "set",
                "scenario": tight,
                "plant": "analytic",
                "montecarlo": {"n": 3, "spread": 0.1},
                "expect": {"diverged": "<= 3", "iae.total.p95": "<= 9"},
            },
        ],
    }
    result = check(spec)
    res = {(c.case, c.criterion): c for c in result.criteria}
    assert res["one", "diverged"].measured == 1 and not res["one", "diverged"].passed
    assert not res["one", "iae.total"].passed and "diverged at t=" in res["one", "iae.total"].note
    assert res["set", "diverged"].measured == 3 and res["set", "diverged"].passed
    assert (
        not res["set", "iae.total.p95"].passed and "no environment stayed healthy" in res["set", "iae.total.p95"].note
    )
    paths = result.record_failures(tmp_path / "rrd")  # the single run as it ran, the set's first diverged plant
    assert [p.name for p in paths] == ["one_analytic.rrd", "set_analytic.rrd"] and all(p.is_file() for p in paths)


def test_relative_bound_against_a_baseline(folder):
    setup = short(folder)
    sta = runner.run(setup, controllers.make_controller("sta", scenario=setup))
    spec = {
        "controller": "fsmc",
        "case": [
            {
                "name": "smoother",
                "scenario": str(folder / "short.toml"),
                "plant": "analytic",
                "baseline": "sta",
                "expect": {"tv.total": "< baseline", "tv.Vp": "<= 0.5 * baseline", "iae.total": ">= 1e3 * baseline"},
            }
        ],
    }
    res = {c.criterion: c for c in check(spec).criteria}
    assert res["tv.total"].threshold == sta.metrics["tv_total"][0] and res["tv.total"].passed
    assert res["tv.Vp"].threshold == 0.5 * sta.metrics["tv"][0, 0]
    assert res["tv.total"].bound_text.endswith("(sta)") and "(0.5 × sta)" in res["tv.Vp"].bound_text
    assert not res["iae.total"].passed and res["iae.total"].margin < 0


def test_a_controller_class_from_python(folder):
    class SlowPID(PID):
        """A user's controller: not registered, given as a class."""

    r = check(spec_file(folder), controller=SlowPID)
    assert r.controller.endswith(":test_a_controller_class_from_python.<locals>.SlowPID")
    assert len(r.criteria) == 6


def test_bounds_and_windows_parse():
    assert Bound.parse(" <= 0.35 ", "k") == Bound("<=", 0.35, False, "<= 0.35")
    assert Bound.parse(">= -1e-3", "k").margin(0.0, -1e-3) == pytest.approx(1e-3)
    b = Bound.parse("<= 0.5 * baseline", "k")
    assert b.relative and b.threshold(4.0) == 2.0 and b.holds(2.0, 2.0) and not Bound.parse("< 2", "k").holds(2.0, 2.0)
    assert Bound.parse("== 0", "k").margin(0.0, 0.0) == 0 and Bound.parse("== 0", "k").margin(2.0, 0.0) == -2
    for bad in ("<= 1 baseline", "=< 1", "<=", "< inf", "<= 1e999", "about 3"):
        with pytest.raises(SpecError, match="k"):
            Bound.parse(bad, "k")
    t = np.arange(10) * 1.0
    assert Window.parse("t>=5", "k").mask(t).tolist() == [False] * 5 + [True] * 5
    assert Window.parse("2<t<=4", "k").mask(t).sum() == 2
    assert Window.parse("t<3", "k").mask(t).sum() == 3
    for bad in ("t>=5>", "5<=t", "t>=-1", "4<=t<2"):
        with pytest.raises(SpecError):
            Window.parse(bad, "k")


def test_criteria_parse_alone():
    """heli_mj.apps.check_criteria reads a key and its bound with no spec, scenario or controller around it."""
    from heli_mj.apps.check_criteria import DIVERGED, parse_criterion

    c = parse_criterion("max_error.pitch.p95@t>=5", "<= 0.01", True, False, "here")
    assert (c.metric, c.part, c.stat, c.window.start, c.bound.op, c.bound.value) == ("max_error", "pitch", "p95", 5,
                                                                                     "<=", 0.01)  # fmt: skip
    assert parse_criterion("diverged", "== 0", False, False, "here").metric == DIVERGED
    for key, text, mc_case, fragment in (("iae.total.p95", "<= 1", False, "needs a [case.montecarlo]"),
                                         ("iae.total", "<= 1", True, "bounds a statistic"),
                                         ("iae.total", "< baseline", False, "relative to a baseline"),
                                         ("nope.total", "<= 1", False, "unknown metric 'nope'")):  # fmt: skip
        with pytest.raises(SpecError, match=re.escape(fragment)):
            parse_criterion(key, text, mc_case, False, "here")


def test_the_check_module_exports_what_it_did_as_one_module():
    import heli_mj.apps
    from heli_mj.apps import check as module

    assert module.__all__ == ["Bound", "Case", "CheckResult", "ControllerRef", "Criterion", "CriterionResult",
                              "MonteCarlo", "Spec", "Window", "command", "load_spec", "run_check"]  # fmt: skip
    for name in (*module.__all__, "OPS", "STATS", "DIVERGED", "SPEC_KEYS", "CASE_KEYS", "MONTECARLO_KEYS"):
        assert hasattr(module, name), name
    assert all(getattr(heli_mj.apps, name) is getattr(module, name) for name in module.__all__)


# ------------------------------------------------------------- pytest helper
def test_assert_meets_names_the_failing_criterion_and_measured_value(folder):
    path = spec_file(folder, name="tight", iae="<= 0.001")
    with pytest.raises(AssertionError) as info:
        assert_meets("fsmc", path)
    text = str(info.value)
    result = check(path, controller="fsmc")
    (fail,) = result.failures
    assert fail.criterion == "iae.total" and fail.measured > 0.001
    assert "1 of 6 criteria failed" in text and "iae.total" in text and "tracks" in text
    assert f"{fail.measured:.4g} rad·s" in text and "<= 0.001" in text and "analytic" in text
    assert text == result.message()
    ok = assert_meets("fsmc", spec_file(folder))
    assert ok.passed and "all 6 criteria hold" in ok.message()


# ------------------------------------------------------------- the project's own spec
def test_thesis_spec_passes():
    result = check(ROOT / "specs" / "thesis.toml")
    assert result.passed, result.message()
    cases = {c.case for c in result.criteria}
    assert {"fsmc", "sta"} == {c.controller for c in result.criteria}
    assert any(c.criterion == "tv.total" and c.baseline == "sta" for c in result.criteria)
    assert any(c.criterion == "diverged" and "±10 %" in c.case for c in result.criteria)
    assert len(cases) >= 4
