"""``heli-mj identify``: its options, their parsing, and the fit's outputs (the thesis rig and a family member)."""

from __future__ import annotations

import argparse
import json
import os
import sys

from heli_mj.argtypes import encoder_counts, threads
from heli_mj.errors import InputError, ParameterError
from heli_mj.sysid.identify import DEFAULT_PARAMS, FREE, WINDOW, check_names, identify, write_results
from heli_mj.sysid.logs import read_log
from heli_mj.sysid.member import FIT_WINDOW, MAX_ITER


def _fixed_arg(items: list[str] | None) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items or []:
        for part in item.split(","):
            part = part.strip()
            if not part:
                continue
            name, eq, value = part.partition("=")
            name = name.strip()
            if not eq:
                raise ParameterError(f"--fixed {part!r}: expected NAME=VALUE, e.g. m=1.3872")
            try:
                out[name] = float(value)
            except ValueError:
                raise ParameterError(f"--fixed {name}: {value.strip()!r} is not a number") from None
    return out


def _max_iter(args: argparse.Namespace) -> dict:
    """``--max-iter`` when given, else nothing: each fit's own default (the thesis rig's, a member's)."""
    return {} if args.max_iter is None else {"max_iter": args.max_iter}


def _cmd_identify(args: argparse.Namespace) -> int:
    from heli_mj.io import check_target

    if args.out:
        check_target(args.out, "--out", folder=True)  # before any work
    from heli_mj.sysid.logs import check_distinct

    check_distinct(args.logs)
    counts = args.encoder_counts
    if args.rig not in (None, "thesis"):
        return _cmd_identify_member(args)
    if args.window_states != "auto":
        raise InputError("--window-states applies with --rig aero; the thesis rig's fit takes each window's state "
                         "as an unknown")  # fmt: skip
    logs = [read_log(p, columns=args.columns, env=args.env, variable=args.variable) for p in args.logs]
    quiet = args.quiet or args.json
    res = identify(
        logs,
        params=check_names(args.params, "--params"),
        fixed=_fixed_arg(args.fixed),
        plant=args.plant,
        mjcf=args.mjcf,
        window=WINDOW if args.window is None else args.window,
        encoder_counts=counts,
        nthread=args.threads,
        **_max_iter(args),
        progress=None if quiet else (lambda line: print(line, file=sys.stderr)),
    )
    if args.out:
        write_results(res, args.out)
    if args.json:
        print(json.dumps(res.as_dict(), indent=2))
    else:
        print(res.table())
        if args.out:
            print(f"results written to {args.out}")
        else:
            print("heli-mj: note: no --out DIR: the calibrated MJCF and the report are not written", file=sys.stderr)
    return 0 if res.ok else 1


def _cmd_identify_member(args: argparse.Namespace) -> int:
    """``identify --rig NAME`` for a member the thesis record cannot express (:mod:`heli_mj.sysid.member`)."""
    from heli_mj.io import check_result_folder
    from heli_mj.model.mjcf import rig_mjcf
    from heli_mj.sysid.member import freed, identify_member
    from heli_mj.sysid.results import member_files, write_member_results

    if args.mjcf is not None:
        raise InputError("--rig and --mjcf name the base model twice: give one")
    if args.fixed or args.plant != "thrust" or args.encoder_counts is not None:
        raise InputError("--fixed, --plant and --encoder-counts apply to the thesis rig; with --rig, free or fix "
                         "parameters with --params (its preset's values are the start)")  # fmt: skip
    path = rig_mjcf(args.rig)
    if args.out:
        check_result_folder(args.out, "--out", lambda p: p.name in member_files(path.stem))  # before any work
    logs = [read_log(p, columns=args.columns, env=args.env, variable=args.variable) for p in args.logs]
    names = freed(None if args.params == ",".join(DEFAULT_PARAMS) else args.params)  # +LIST, -LIST: the defaults
    quiet = args.quiet or args.json
    window = FIT_WINDOW if args.window is None else args.window
    res = identify_member(logs, path, params=names, window=window, **_max_iter(args),
                          states=args.window_states, threads=max(1, args.threads or (os.cpu_count() or 1)),
                          progress=None if quiet else (lambda line: print(line, file=sys.stderr)))  # fmt: skip
    if args.out:
        write_member_results(res, args.out, path, logs)
    print(json.dumps(res.as_dict(), indent=2) if args.json else res.table())
    if args.out and not args.json:
        print(f"results written to {args.out} ({member_files(path.stem)[0]}, params.json, report.md)")
    return 0 if res.ok else 1


def add_parser(sub) -> None:
    """Add ``heli-mj identify`` to the CLI's subcommands."""
    from heli_mj.names import MODES

    p = sub.add_parser(
        "identify",
        help="calibrate the MJCF to rig logs (system identification, with 95 %% intervals)",
        description="Fit the MJCF's parameters to logs of a rig (volts applied, angles measured): windows "
        "replayed from estimated states, Gauss-Newton on MuJoCo batches. Writes heli2dof_identified.xml, "
        "params.json, fit.png and report.md with --out. Exit 0 identified, 1 not identifiable or not "
        "converged (the report says which parameters and why), 2 bad input. See docs/identification.md.",
    )
    p.add_argument("logs", nargs="+", metavar="LOG", help="CSV (t,Vp,Vy,theta,phi[,theta_dot,phi_dot]), a heli-mj "
                   "run's timeseries.csv/.npz or folder, a MATLAB .mat (To File), or a log.toml manifest "
                   "(docs/identification.md)")  # fmt: skip
    p.add_argument(
        "--params",
        default=",".join(DEFAULT_PARAMS),
        help=f"parameters to identify (default {','.join(DEFAULT_PARAMS)}; any of {','.join(FREE)}); with --rig, "
        "the member's (default theirs; +A,B: the defaults and those, -A,B: the defaults without them)",
    )
    p.add_argument(
        "--fixed",
        action="append",
        metavar="NAME=VALUE[,…]",
        help="values of parameters held fixed, e.g. the weighed mass m=1.40 (default: the base model's)",
    )
    p.add_argument("--plant", choices=MODES, default="thrust", help="MJCF mode (default thrust)")
    p.add_argument("--mjcf", metavar="BASE.xml", default=None, help="base MJCF (default: heli2dof.xml)")
    p.add_argument("--rig", choices=("thesis", "aero"), default=None,
                   help="a shipped rig member as the base (aero: the Quanser Aero; its own parameters and defaults, "
                   "heli_mj/sysid/member.py)")  # fmt: skip
    p.add_argument("--out", metavar="DIR", help="write the calibrated MJCF, params.json, fit.png and report.md here")
    p.add_argument("--window-states", choices=("auto", "free", "measured"), default="auto",
                   help="with --rig: fit each window's starting state (free), hold it at the measured state as "
                   "predict does (measured), or auto: measured when every log has logged rates (default auto)")
    p.add_argument("--window", type=float, default=None, metavar="S",
                   help=f"window length, s (default {WINDOW:g}; with --rig {FIT_WINDOW:g})")  # fmt: skip
    p.add_argument(
        "--encoder-counts",
        type=encoder_counts,
        default=None,
        metavar="N[,M]",
        help="counts per revolution of the rig's encoders, one for both or pitch,yaw (e.g. 2048,4096): predictions "
        "are quantised like the measurements (default: what the log says, a heli-mj run's [sensors] or a "
        "manifest's; 0: treat quantisation as noise)",
    )
    p.add_argument("--columns", metavar="LIST", help="rows of a .mat matrix after time (default Vp,Vy,theta,phi; "
                   "_ skips a row)")  # fmt: skip
    p.add_argument("--variable", metavar="NAME", help="the matrix of a .mat file that holds several")
    p.add_argument("--env", type=int, default=None, metavar="I", help="environment of a heli-mj run of several")
    p.add_argument("--threads", type=threads, default=2, help="MuJoCo batch threads (default 2)")
    p.add_argument("--max-iter", type=int, default=None,
                   help=f"largest number of Gauss-Newton iterations (default 30; with --rig {MAX_ITER})")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print params.json instead of the table")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_identify)
