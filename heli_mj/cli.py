"""Command line: ``heli-mj COMMAND …`` (``heli-mj --help``).

Bad input prints one line, ``heli-mj: error: …``, and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from heli_mj.errors import HeliMjError


def _cmd_validate(args: argparse.Namespace) -> int:
    from heli_mj import validate

    report = validate.run(duration=args.duration, seed=args.seed, path=args.mjcf)
    print(report.table())
    return 0 if report.ok else 1


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="heli-mj", description="MuJoCo testbed for the 2-DOF laboratory helicopter.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser(
        "validate",
        help="cross-validate the MJCF against the analytic model",
        description="Cross-validate the MJCF (thrust and ideal modes) against the analytic "
        "Euler-Lagrange model and print the table; exit 1 when a bound is missed.",
    )
    p.add_argument("--duration", type=_positive_float, default=10.0, help="profile length, s (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random profiles (default 0)")
    p.add_argument("--mjcf", metavar="PATH", default=None, help="MJCF file to validate (default: heli2dof.xml)")
    p.set_defaults(func=_cmd_validate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except HeliMjError as exc:
        print(f"heli-mj: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("heli-mj: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
