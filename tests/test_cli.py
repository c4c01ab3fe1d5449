"""The command line as a user types it: most cases through ``main``, the console script's entry point, in this
process (``helpers.cli``); the README's exit codes and one-line errors in a child interpreter too, as a user runs it
(``python -m heli_mj.cli``)."""

import argparse
import json
import subprocess
import sys

import pytest
from helpers import cli, write_scenario

from heli_mj import controllers
from heli_mj.errors import Terminated
from heli_mj.sim import scenario as S


def test_validate_bad_input_is_one_line_exit_2(tmp_path):
    out = cli("validate", "--mjcf", str(tmp_path / "missing.xml"))
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "MJCF file not found" in out.stderr
    assert "Traceback" not in out.stderr
    out = cli("validate", "--duration", "-1")
    assert out.returncode == 2 and "Traceback" not in out.stderr


def test_help():
    out = cli("validate", "--help")
    assert out.returncode == 0 and "--mjcf" in out.stdout


def test_cli_compare_and_errors(tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(S.load("thesis_sine").replace(duration=0.5).to_toml())
    out = cli(
        "compare", "--scenario", str(scen), "--controller", "smc,fsmc", "--out", str(tmp_path / "o"), cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    assert "smc" in out.stdout and "fsmc" in out.stdout
    assert (tmp_path / "o" / "fsmc" / "metrics.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "s.toml"]  # nothing else in the cwd
    out = cli("run", "--scenario", str(scen), "--controller", "sta", "--json")
    assert json.loads(out.stdout)["controller"] == "sta"
    for bad in (
        ("run", "--scenario", "nope"),
        ("run", "--controller", "x"),
        ("run", "--gains", str(tmp_path / "no.json")),
    ):
        out = cli(*bad)
        assert out.returncode == 2 and "Traceback" not in out.stderr, bad
    gains = tmp_path / "g.json"
    controllers.SMCGains(1, 1, 1, 1).save(gains, controller="smc")
    out = cli("run", "--controller", "sta", "--gains", str(gains))
    assert out.returncode == 2 and "smc" in out.stderr


def test_montecarlo_cli(tmp_path):
    scn = write_scenario(tmp_path, duration=1.5)
    out = cli(
        "montecarlo",
        "--scenario",
        scn,
        "--n",
        "8",
        "--plant",
        "analytic",
        "--json",
        "--out",
        str(tmp_path / "o"),
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["n"] == 8
    bad = cli("montecarlo", "--spread", "1.5")
    assert bad.returncode == 2 and "spread must be in [0, 1)" in bad.stderr


def test_report_cli_errors(tmp_path):
    out = cli("report", tmp_path)
    assert out.returncode == 2 and "no run" in out.stderr and "Traceback" not in out.stderr


def test_tune_writes_gains_that_run_and_montecarlo_accept(tmp_path):
    scn = write_scenario(tmp_path, duration=0.5)
    out = cli(
        "tune", "--scenario", scn, "--controller", "sta", "--plant", "analytic-thrust", "--particles", 4, "--iters", 2,
        "--quiet", "--json", "--out", tmp_path / "t", cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    body = json.loads(out.stdout)
    assert body["controller"] == "sta" and body["env_steps_full"] == 4 * 2 * 500 >= body["env_steps"]
    assert body["plant"] == "analytic-thrust" and body["cost_on_thrust"] > 0  # re-evaluated on MuJoCo
    best = json.loads((tmp_path / "t" / "best_gains.json").read_text())
    assert best["plant"] == "analytic-thrust" and best["scenario"] == scn
    assert best["cost_on_thrust"] == body["cost_on_thrust"]
    gains = tmp_path / "t" / "best_gains.json"
    out = cli("run", "--scenario", scn, "--controller", "sta", "--gains", gains, "--json")
    assert out.returncode == 0, out.stderr
    out = cli("montecarlo", "--scenario", scn, "--controller", "sta", "--gains", gains, "--n", 2, "--json")
    assert out.returncode == 0 and json.loads(out.stdout)["config"]["gains"] == best["gains"], out.stderr
    out = cli("montecarlo", "--scenario", scn, "--controller", "fsmc", "--gains", gains, "--n", 2)
    assert out.returncode == 2 and "for controller 'sta', not 'fsmc'" in out.stderr


def test_the_suites_in_process_command_line_answers_as_the_child_interpreter_does(tmp_path, monkeypatch):
    """``helpers.cli`` runs most cases in the test's process: there a command answers as ``python -m heli_mj.cli``
    does, exit code, stdout and stderr alike (a run's figures to the bit; only its wall time differs), and a
    warning the command lets through reaches its stderr."""
    scn = write_scenario(tmp_path, duration=0.3)
    for argv in (("run", "--controller", "nope"), ("frobnicate",), ("run", "--no-such-option"), ("--help",),
                 ("run", "--scenario", scn, "--controller", "pid", "--json")):  # fmt: skip
        here, child = cli(*argv), cli(*argv, process=True)
        assert (here.returncode, here.stderr) == (child.returncode, child.stderr), argv
        if argv[-1] == "--json":
            mine, theirs = json.loads(here.stdout), json.loads(child.stdout)
            assert [e["iae"] for e in mine["envs"]] == [e["iae"] for e in theirs["envs"]]
        else:
            assert here.stdout == child.stdout, argv
    import warnings

    import heli_mj.cli as command_line

    def warn(args):
        warnings.warn("a warning the command lets through", UserWarning, stacklevel=1)
        return 0

    build_parser = command_line.build_parser

    def warning_parser():  # validate runs warn
        p = build_parser()
        _command_parser(p, "validate").set_defaults(func=warn)
        return p

    monkeypatch.setattr(command_line, "build_parser", warning_parser)
    out = cli("validate")
    assert out.returncode == 0 and "UserWarning: a warning the command lets through" in out.stderr, out


def test_errors_are_one_line_with_the_exit_codes_of_the_readme(tmp_path):
    """In a child interpreter, as a user runs it."""
    out = cli("run", "--controller", "nope", process=True)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and out.stderr.startswith("heli-mj: error: run: ")
    out = cli("frobnicate", process=True)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "invalid choice" in out.stderr
    (tmp_path / "file").write_text("x")
    out = cli("run", "--scenario", "step", "--out", tmp_path / "file" / "sub", process=True)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "file" in out.stderr
    assert "Traceback" not in out.stderr


def test_an_internal_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    from heli_mj import cli as cli_mod
    from heli_mj.cli import validate

    def boom(args):
        raise ZeroDivisionError("deliberate")

    monkeypatch.setattr(validate, "_cmd_validate", boom)
    assert cli_mod.main(["validate"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error ZeroDivisionError: deliberate" in err and "--debug" in err
    import pytest

    with pytest.raises(ZeroDivisionError):
        cli_mod.main(["--debug", "validate"])


HEAVY = ("mujoco", "numba", "heli_mj.sim.loop", "heli_mj.sim.runner", "heli_mj.sim.plant", "scipy", "matplotlib")
PROBE = """
import sys
from heli_mj.cli import build_parser, main
commands = sorted(build_parser()._subparsers._group_actions[0].choices)
for argv in [["--help"], *[[c, "--help"] for c in commands], ["run", "--no-such-option"], ["tune", "--seed", "x"]]:
    try:
        main(argv)
    except SystemExit:
        pass
print(",".join(m for m in {heavy!r} if m in sys.modules))
print(len(commands))
"""


def test_help_and_a_bad_option_load_no_mujoco_numba_or_compiled_loop():
    """``heli-mj --help``, every ``heli-mj COMMAND --help`` and a bad option answer from the parser alone: what
    they cost is numpy's import at most (``benchmarks/bench_cli.py`` times it)."""
    out = subprocess.run([sys.executable, "-c", PROBE.format(heavy=HEAVY)], capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr
    loaded, commands = out.stdout.strip().splitlines()[-2:]
    assert loaded == "" and int(commands) >= 10, (loaded, commands)


# ----------------------------------------------------------------- the parser's parts
def _in_process(*argv) -> tuple[int, str, str]:
    import contextlib
    import io

    from heli_mj.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def _command_parser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    """The sub-parser of ``heli-mj COMMAND`` in ``parser``."""
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]


def _actions(command: str) -> dict:
    from heli_mj.cli import build_parser

    return {a.option_strings[0]: a for a in _command_parser(build_parser(), command)._actions if a.option_strings}


def test_the_parser_is_each_command_modules_add_parser():
    import importlib

    from heli_mj.cli import build_parser
    from heli_mj.cli.parser import COMMANDS

    commands = list(build_parser()._subparsers._group_actions[0].choices)
    assert commands[:3] == ["validate", "run", "compare"] and len(commands) == len(COMMANDS) + 1  # run: 2
    for name in COMMANDS:
        assert callable(importlib.import_module(f"heli_mj.cli.{name}").add_parser)


def test_shared_options_have_one_definition():
    """The same option on run, compare, hil and the other commands taking it: one help text, type and default."""

    def same(option, commands, fields=("help", "type", "default", "metavar", "choices")):
        seen = {c: tuple(getattr(_actions(c)[option], f) for f in fields) for c in commands}
        assert len(set(seen.values())) == 1, (option, seen)

    simulating = ("run", "compare", "tune", "render", "montecarlo", "hil")
    for option in ("--scenario", "--plant", "--mjcf", "--rig", "--fis", "--fis-mode"):
        same(option, simulating)
    for option in ("--plant", "--mjcf", "--rig", "--rate"):
        same(option, ("hil", "emulate"))
    same("--controller", ("run", "tune", "render", "montecarlo", "hil"))
    same("--gains", ("render", "montecarlo", "hil", "export"))
    same("--gains", ("run", "compare"))
    same("--fis", ("run", "export"))
    same("--controller-model", ("run", "export"))
    for option in ("--out", "--json", "--rrd"):
        same(option, ("run", "compare"))


def test_seconds_and_milliseconds_have_one_rule_each():
    import argparse

    import pytest

    from heli_mj.argtypes import milliseconds, seconds

    assert seconds("2.5") == 2.5 and milliseconds("50") == 0.05 and milliseconds("0") == 0.0
    for bad in ("0", "-1", "inf", "nan", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="finite number > 0 s"):
            seconds(bad)
    for bad in ("-1", "inf", "nan", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="finite number >= 0 ms"):
            milliseconds(bad)
    assert _actions("hil")["--link-timeout"].type is milliseconds is _actions("emulate")["--watchdog"].type
    for command, option in (("hil", "--duration"), ("hil", "--connect-timeout"), ("emulate", "--duration"),
                            ("validate", "--duration"), ("excite", "--duration")):  # fmt: skip
        assert _actions(command)[option].type is seconds, (command, option)


def test_hil_takes_the_run_set_up_before_opening_the_rig(tmp_path, monkeypatch):
    """hil checks its --out folder, refuses a law the rig's model cannot carry and checks its gains file and its
    bounds as run does, all before the rig is opened."""
    import pytest

    from heli_mj.rig import link

    monkeypatch.setattr(link.FrameRig, "open", lambda self: pytest.fail("opened the rig"))
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "notes.txt").write_text("not heli-mj's\n")
    url = "udp://127.0.0.1:9"
    for argv, words in (
        (("--scenario", "step", "--out", theirs), "did not write there (notes.txt)"),
        (("--rig", "aero", "--controller", "lqr"), "lqr cannot run on this rig"),
        (("--scenario", "step", "--gains", tmp_path / "none.json"), "none.json"),
        (("--scenario", "step", "--link-timeout", "0"), "--link-timeout must be a finite number > 0 ms"),
        (("--scenario", "step", "--spin", "-1"), "--spin: expected a finite number >= 0 ms or 'all'"),
        (("--controller", "nope"), "unknown controller 'nope'"),
        (("--rig", "aero", "--scenario", "step", "--out", theirs), "did not write there"),  # no note first
    ):
        code, _, err = _in_process("hil", "--connect", url, *argv)
        assert code == 2 and err.count("\n") == 1 and err.startswith("heli-mj: error: ") and words in err, argv
    code, _, err = _in_process("hil", "--connect", "tcp://x:1", "--rig", "aero", "--out", theirs)
    assert code == 2 and err.count("\n") == 1 and "udp://HOST:PORT" in err  # the URL first, no note before it


def test_an_earlier_hil_session_is_a_folder_hil_may_write_again(tmp_path):
    import argparse

    import pytest

    from heli_mj.cli.hil import HIL_FILES
    from heli_mj.cli.runsetup import check_outputs
    from heli_mj.errors import InputError

    out = tmp_path / "session"
    out.mkdir()
    for name in ("log.csv", "timing.json", "metrics.json", "timeseries.npz", "timeseries.csv", "scenario.toml"):
        (out / name).write_text("")
    args = argparse.Namespace(out=str(out), rrd=None)
    check_outputs(args, known=HIL_FILES)
    with pytest.raises(InputError, match="log.csv"):  # run's folder is not a hil session's
        check_outputs(args)


def test_import_of_the_command_line_loads_no_numpy():
    out = subprocess.run([sys.executable, "-c", "import sys, heli_mj.cli; print(sorted(m for m in sys.modules if "
                          "m.split('.')[0] in ('numpy', 'mujoco', 'numba')))"], capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert out.returncode == 0 and out.stdout.strip() == "[]", out


def _raising(exc_factory):
    """A parser whose one command raises what ``exc_factory()`` raises (for main's exception handling)."""
    import argparse

    class Parser:
        def parse_args(self, argv):
            def command(args):
                exc_factory()

            return argparse.Namespace(func=command)

    return Parser


def _import_failed_during(interrupt):
    """What a C extension does when Ctrl-C or SIGTERM lands while it initialises: an ImportError raised while
    handling the interrupt (so the interrupt is its context, not its cause)."""
    try:
        raise interrupt
    except KeyboardInterrupt:
        raise ImportError("initialization failed")  # noqa: B904 (the interrupt is the context, as in C)


@pytest.mark.parametrize("behind, code, line", [
    (KeyboardInterrupt, 130, "heli-mj: interrupted"),
    (Terminated, 143, "heli-mj: terminated"),
])  # fmt: skip
def test_an_interrupt_behind_an_import_error_ends_as_the_interrupt(monkeypatch, capsys, behind, code, line):
    """cli._interrupt_behind: the Ctrl-C or SIGTERM an error was raised in handling of (its __context__, or its
    __cause__, however deep) is what ends the command, not an internal error; a chain without one stays a bug."""
    from heli_mj import cli as cli_mod

    def context():
        _import_failed_during(behind())

    def cause():
        try:
            _import_failed_during(behind())
        except ImportError as exc:
            raise RuntimeError("the module that imported it failed") from exc

    for raiser in (context, cause):
        monkeypatch.setattr(cli_mod, "build_parser", _raising(raiser))
        assert cli_mod.main([]) == code
        assert capsys.readouterr().err == line + "\n"

    def loop():  # a chain that cycles back on itself, with no interrupt in it: exit 3, and no hang
        a, b = ValueError("a"), ValueError("b")
        a.__context__, b.__context__ = b, a
        raise a

    monkeypatch.setattr(cli_mod, "build_parser", _raising(loop))
    assert cli_mod.main([]) == 3 and "internal error ValueError: a" in capsys.readouterr().err
