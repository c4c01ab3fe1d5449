"""``heli-mj tune``: its options, the tuning's set-up (a fresh run or ``--resume``) and its summary."""

from __future__ import annotations

import argparse
import sys

from heli_mj.argtypes import positive_int, seed, threads
from heli_mj.cli.options import add_json, add_out, add_rrd, add_run_args
from heli_mj.cli.runsetup import dask_session, fis_option, note_nominal, resolved
from heli_mj.errors import HeliMjError


def _check_resumed_fis(args: argparse.Namespace, config) -> None:
    """``tune --resume`` continues with the fuzzy systems stored in the checkpoint: ``--fis`` / ``--fis-mode``
    naming other content is refused; a stored file edited since is noted."""
    from pathlib import Path

    from heli_mj.controllers import FisOption

    fis = fis_option(args, [config.controller])
    stored = config.fis or FisOption()
    if fis is not None and (fis.digests(), fis.mode) != (stored.digests(), stored.mode):
        raise HeliMjError(
            f"--fis/--fis-mode differ from the checkpoint in {args.resume} (it ran {config.controller} with "
            f"{', '.join(stored.paths) or 'its own fuzzy systems'}, mode {stored.mode}); resume with the folder alone"
        )
    for path, text in zip(stored.paths, stored.texts):
        try:
            changed = Path(path).read_text(encoding="utf-8-sig") != text
        except (OSError, UnicodeDecodeError):
            changed = True
        if changed:
            print(f"heli-mj: note: {path} changed since the run began; resuming with the system stored in the "
                  "checkpoint", file=sys.stderr)  # fmt: skip


def _cmd_tune(args: argparse.Namespace) -> int:
    import json

    from heli_mj.tuning.core import TuneConfig, load_config_from_checkpoint, parse_bounds, tune

    if args.resume:
        config = load_config_from_checkpoint(args.resume)
        out = args.resume
        _check_resumed_fis(args, config)
    else:
        if args.rrd and args.optimizer == "nsga2":
            return _tune_nsga2(args, None, None)  # refuses --rrd before anything runs
        note_nominal(args, [args.controller])
        config = TuneConfig(
            controller=args.controller,
            scenario=resolved(args),
            particles=args.particles,
            iters=args.iters,
            bounds=parse_bounds(args.bounds, args.controller) if args.bounds else (),
            seed=args.seed,
            objective=args.objective,
            chatter_weight=args.chatter_weight,
            optimizer=args.optimizer,
            checkpoint_every=args.checkpoint_every,
            nthread=args.threads,
            early_stop=not args.no_early_stop,
            objectives=args.objectives or (),
            robust_n=args.robust[0] if args.robust else 0,
            robust_spread=args.robust[1] if args.robust else 0.0,
            robust_stat=args.robust_stat,
            robust_seed=args.robust_seed,
            fis=fis_option(args, [args.controller]),
        )
        out = args.out
        if out is None:
            print("heli-mj: note: no --out DIR: results and checkpoints are not saved", file=sys.stderr)
    if config.optimizer == "nsga2":
        return _tune_nsga2(args, config, out)
    if config.robust_n and config.optimizer == "pso" and config.early_stop and not args.quiet:
        print("heli-mj: note: early stopping is off with --robust (see heli-mj tune --help)", file=sys.stderr)
    with dask_session(args.dask) as client:
        result = tune(config, out, resume=bool(args.resume), progress=not args.quiet, client=client,
                      overwrite=args.overwrite)  # fmt: skip
    if result.all_diverged:
        return _all_diverged(config)
    if args.rrd:
        from heli_mj.viz.recording import record_tuning

        record_tuning(result, args.rrd)
    per_step = result.elapsed / max(result.env_steps, 1) * 1e6
    body = {
        "controller": config.controller,
        "gains": result.gains.as_dict(),
        "best_cost": result.best_cost,
        "initial_best_cost": result.initial_best,
        "objective": config.objective,
        "elapsed_s": result.elapsed,
        "env_steps": result.env_steps,
        "env_steps_full": result.env_steps_full,
        "plant": config.scenario.plant,
        "cost_on_thrust": result.thrust_cost,
        "early_stop": config.stops_early,
        "robust": config.robust,
        **({} if config.fis is None else {"controller_options": config.fis.record()}),
        "us_per_env_step": per_step,
    }
    if args.json:
        print(json.dumps(body, indent=2))
    else:
        vec = ", ".join(f"{v:.6g}" for v in result.gains.to_vector())
        print(f"best {config.objective} {result.best_cost:.6g} (first swarm {result.initial_best:.6g})")
        print(f"gains [{', '.join(result.gains.names())}] = [{vec}]")
        if result.thrust_cost is not None:
            print(f"the same gains on the MuJoCo thrust plant: {config.objective} {result.thrust_cost:.6g}")
        saved = 1 - result.env_steps / max(result.env_steps_full, 1)
        print(
            f"{result.env_steps:.3g} environment-steps in {result.elapsed:.1f} s: {per_step:.2f} µs each "
            f"({100 * saved:.0f} % of {result.env_steps_full:.3g} saved by early stopping)"
        )
        if out:
            print(f"results written to {out}")
    return 0


def _tune_nsga2(args: argparse.Namespace, config, out) -> int:
    import json

    from heli_mj.errors import TuningError
    from heli_mj.tuning.core import tune

    if args.rrd:
        raise TuningError("--rrd records the cost history of pso and de; nsga2 writes pareto.png and history.csv")
    with dask_session(args.dask) as client:
        result = tune(config, out, resume=bool(args.resume), progress=not args.quiet, client=client,
                      overwrite=args.overwrite)  # fmt: skip
    if result.all_diverged:
        return _all_diverged(config)
    body = result.summary()
    if args.json:
        print(json.dumps(body, indent=2))
        return 0
    names = config.objectives
    robust = f", {config.robust_stat} over {config.robust_n} plants" if config.robust_n else ""
    print(f"front of {len(result.X)} points ({', '.join(names)}{robust}); knee point:")
    knee = body["knee"]
    print("  " + ", ".join(f"{k} {v:.6g}" for k, v in knee["objectives"].items()))
    if "objectives_on_thrust" in knee:
        on = knee["objectives_on_thrust"]
        print("  on the MuJoCo thrust plant: " + ", ".join(f"{k} {v:.6g}" for k, v in on.items()))
    vec = ", ".join(f"{v:.6g}" for v in result.knee_gains.to_vector())
    print(f"  gains [{', '.join(result.knee_gains.names())}] = [{vec}]")
    print(
        f"{result.env_steps:.3g} environment-steps in {result.elapsed:.1f} s: {body['us_per_env_step']:.2f} µs each "
        "(every candidate to the end: no early stopping with nsga2)"
    )
    if out:
        print(f"results written to {out} (pareto.csv, pareto.png, knee_gains.json)")
    return 0


def _all_diverged(config) -> int:
    """Exit 1 (a goal missed): every candidate diverged, so no gains were written."""
    print(
        f"heli-mj: error: every {'candidate' if config.optimizer == 'nsga2' else 'particle'} diverged on "
        f"{config.scenario.label} ({config.scenario.plant}): no gains written; widen the scenario's limits or "
        "change --bounds",
        file=sys.stderr,
    )
    return 1


def _objective_list(text: str) -> tuple[str, ...]:
    """``--objectives iae,tv``: two or more distinct metric names."""
    from heli_mj.tuning.core import check_objectives

    try:
        return check_objectives(t.strip() for t in text.split(","))
    except HeliMjError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _robust_spec(text: str) -> tuple[int, float]:
    """``--robust N,SPREAD``: N ≥ 1 plants perturbed by up to ±SPREAD (0 < SPREAD < 1)."""
    import math

    parts = text.split(",")
    try:
        n, spread = int(parts[0]), float(parts[1])
        if len(parts) != 2:
            raise ValueError
    except (ValueError, IndexError):
        raise argparse.ArgumentTypeError(f"expected N,SPREAD (e.g. 8,0.2), got {text!r}") from None
    if n < 1 or not (math.isfinite(spread) and 0 < spread < 1):
        raise argparse.ArgumentTypeError(f"expected N >= 1 plants and 0 < SPREAD < 1 (e.g. 8,0.2), got {text!r}")
    return n, spread


def add_parser(sub) -> None:
    """Register ``heli-mj tune``."""
    p = sub.add_parser(
        "tune",
        help="tune a controller's gains with PSO (pyswarms) or differential evolution",
        description="Tune a controller's gains: each iteration evaluates the whole swarm as one batched "
        "closed-loop run. Defaults follow the thesis (50 particles, 200 iterations, bounds [0, 50] for sta "
        "and [0, 200] for fsmc, IAE on thesis_sine).",
    )
    add_run_args(p)
    p.add_argument("--particles", type=positive_int, default=50, help="swarm size (default 50)")
    p.add_argument("--iters", type=positive_int, default=200, help="iterations (default 200)")
    p.add_argument("--bounds", help="'LO,HI' for every gain or 'lo:hi,…' per gain (default: thesis Tables 5-2/5-4)")
    p.add_argument("--seed", type=seed, default=0, help="seed (default 0)")
    p.add_argument("--objective", choices=("iae", "ise", "itae"), default="iae", help="summed over both axes")
    p.add_argument(
        "--chatter-weight", type=float, default=0.0, metavar="LAMBDA", help="cost = objective + LAMBDA·TV (V/s)"
    )
    p.add_argument(
        "--optimizer",
        choices=("pso", "de", "nsga2"),
        default="pso",
        help="pso (pyswarms), de (scipy) or nsga2 (pymoo, multi-objective: --objectives; --particles is the "
        "population, --iters the generations)",
    )
    p.add_argument(
        "--objectives",
        type=_objective_list,
        metavar="A,B[,…]",
        help="nsga2's objectives, two or more of iae, ise, itae, tv, energy, hf_share (each summed over both axes, "
        "hf_share averaged; default iae,tv)",
    )
    p.add_argument(
        "--robust",
        type=_robust_spec,
        metavar="N,SPREAD",
        help="evaluate every candidate on the same N plants perturbed by up to ±SPREAD (the montecarlo "
        "perturbation, seed --robust-seed) and minimise --robust-stat of their costs; PSO then runs every "
        "rollout to the end (early stopping needs a bound one plant's cost can reach)",
    )
    p.add_argument("--robust-stat", choices=("mean", "p90"), default="mean", help="statistic over the N plants")
    p.add_argument(
        "--robust-seed",
        type=seed,
        default=1,
        help="seed of the robust plants (default 1; montecarlo's default seed 0 then tests on other plants)",
    )
    p.add_argument(
        "--checkpoint-every", type=positive_int, default=5, metavar="K", help="checkpoint period (default 5)"
    )
    p.add_argument(
        "--threads", type=threads, default=0, help="threads (default 0: all cores; results do not depend on it)"
    )
    p.add_argument(
        "--no-early-stop",
        action="store_true",
        help="simulate every particle to the end (by default a rollout stops once its running cost reaches the "
        "particle's personal best: the result is the same, for fewer steps)",
    )
    add_out(
        p,
        "best_gains.json, history.csv, convergence.png and checkpoints",
        " (nsga2: pareto.csv, pareto.png, knee_gains.json, history.csv and checkpoints)",
    )
    p.add_argument("--resume", metavar="DIR", help="continue the run checkpointed in DIR (its settings are used)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run checkpointed in --out DIR (without it, a folder holding a checkpoint is refused)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_json(p, "the result", "its summary")
    add_rrd(p, "the cost history")
    p.add_argument("--dask", metavar="ADDRESS", help="evaluate the swarm on a Dask cluster ('local': a LocalCluster)")
    p.set_defaults(func=_cmd_tune)
