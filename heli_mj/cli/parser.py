"""The ``heli-mj`` parser, assembled from each command module's ``add_parser``.

Building it imports the command modules, which import their heavy dependencies (MuJoCo, numba, the compiled
loop) inside their command functions only: ``heli-mj --help`` and a bad option answer from the parser alone.
"""

from __future__ import annotations

import argparse
import importlib

COMMANDS = (
    "validate",
    "run",  # run and compare
    "tune",
    "render",
    "montecarlo",
    "report",
    "check",
    "export",
    "hil",
    "emulate",
    "identify",
    "excite",
    "predict",
)
"""The modules of :mod:`heli_mj.cli` that register the commands, in the order ``heli-mj --help`` lists them."""


class Parser(argparse.ArgumentParser):
    """argparse with the project's one-line errors instead of usage + error, exit 2: ``heli-mj: error: …`` for
    ``heli-mj`` and its commands, ``PROG: error: …`` for another program built on it (the benchmarks' scripts)."""

    def error(self, message: str):
        prog = self.prog
        if prog != "heli-mj" and not prog.startswith("heli-mj "):
            self.exit(2, f"{prog}: error: {message} (see {prog} --help)\n")
        where = "" if prog == "heli-mj" else f"{prog.removeprefix('heli-mj ')}: "
        self.exit(2, f"heli-mj: error: {where}{message} (see {prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``heli-mj`` parser: ``--debug`` and one subcommand per command, each with ``func`` to run it."""
    parser = Parser(prog="heli-mj", description="MuJoCo testbed for the 2-DOF laboratory helicopter.")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an internal error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    for name in COMMANDS:
        importlib.import_module(f"heli_mj.cli.{name}").add_parser(sub)
    return parser
