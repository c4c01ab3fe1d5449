"""System identification of a 60 s log at 1 kHz, on 2 threads, against MuJoCo's floor.

    python benchmarks/bench_identify.py [--out benchmarks/identify.json] [--md benchmarks/identify.md]
                                        [--duration 60] [--seeds 1] [--threads 2]

The log is the round trip of ``tests/test_identify.py``: ``heli-mj excite``'s
profile (seed 0) tracked by the nominal ``pid`` on a thrust plant whose nine
identified parameters are perturbed by up to ±20 % (seeds 0 … K−1 with ``--seeds K``), with
4096-count encoders, 0.5 mrad noise and a one-tick delay, saved as a run and
read back from its ``timeseries.csv``. It times :func:`heli_mj.sysid.identify.identify`
(default settings: 1 s windows, ``nthread`` 2) from the read log to the result.

The floor is ``mujoco.batch.Batch(model, nsim=N, nthread=k).step(nstep=1000)``
for the Jacobian's N environments, timed right after in the same process:
``env_steps × floor`` is what the physics alone costs. On a machine that other
processes load, both rise together: compare the ratio, not only the seconds.
With ``--seeds K`` it also reports, over the K round trips, the largest
error, the RMS of the normalised errors ``log(estimate/truth)/σ`` and how many
95 % intervals cover the truth (the figures of ``docs/identification.md``).
Writes JSON and a Markdown summary; not a test.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np
from _report import commit, loaded, write_result  # benchmarks/: the script's own folder

from heli_mj import controllers
from heli_mj.cli.parser import Parser
from heli_mj.io import atomic_write_text
from heli_mj.model.mjcf import load_model, nominal_params
from heli_mj.sim import runner
from heli_mj.sim import scenario as S
from heli_mj.sim.sensors import SensorConfig
from heli_mj.sysid import excite
from heli_mj.sysid.identify import DEFAULT_PARAMS, identify
from heli_mj.sysid.logs import read_log

HERE = Path(__file__).resolve().parent
SENSORS = dict(encoder_counts=4096, noise=(5e-4, 5e-4), delay=1, estimator="kalman")


def truth(seed: int, spread: float = 0.2):
    """The same perturbation as tests/test_identify.py's ``perturbed``."""
    nom = nominal_params()
    f = np.random.default_rng(1000 + seed).uniform(1 - spread, 1 + spread, len(DEFAULT_PARAMS))
    return nom.replace(**{n: getattr(nom, n) * fi for n, fi in zip(DEFAULT_PARAMS, f)})


def make_log(duration: float, seed: int, folder: Path):
    exc = excite.design(60.0 if duration <= 60 else duration, seed=0)
    toml = excite.write(exc, folder / "excite.csv")
    sc = S.load(toml).replace(duration=duration, sensors=SensorConfig(seed=seed, **SENSORS))
    setup = S.resolve(sc)
    true = truth(seed)
    res = runner.run(setup, controllers.make_controller("pid", scenario=setup), params=true)
    res.save(folder / "run")
    return read_log(folder / "run" / "timeseries.csv"), true


def floor_us(n: int, nthread: int, nstep: int = 1000) -> float:
    batch = mujoco.batch.Batch(load_model("thrust"), nsim=n, nthread=nthread)
    batch.step(nstep=10)
    t0 = time.perf_counter()
    batch.step(nstep=nstep)
    return (time.perf_counter() - t0) / (n * nstep) * 1e6


def one(duration: float, seed: int, threads: int) -> dict:
    """Make the log of ``seed``, identify it, and compare with the truth."""
    with tempfile.TemporaryDirectory(prefix="bench-identify-") as tmp:
        t0 = time.perf_counter()
        log, true = make_log(duration, seed, Path(tmp))
        t_log = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = identify([log], nthread=threads)
        elapsed = time.perf_counter() - t0
    errs = {n: res.value(n) / getattr(true, n) - 1 for n in res.names}
    return {
        "seed": seed,
        "log": {"duration_s": log.duration, "rate_hz": 1 / log.period, "samples": log.n, "seconds_to_make": t_log},
        "status": res.status.value,
        "elapsed_s": elapsed,
        "iterations": res.fit["iterations"],
        "windows": res.fit["windows"],
        "env_steps": res.fit["env_steps"],
        "rms_rad": res.fit["rms"],
        "relative_error": errs,
        # normalised error: log(estimate / truth) in standard errors of the intervals
        "z": {n: math.log(res.value(n) / getattr(true, n)) / res.std_rel[n] for n in res.names},
        "covered": {n: bool(res.ci95[n][0] <= getattr(true, n) <= res.ci95[n][1]) for n in res.names},
        "ci95_half_width": {n: res.ci95[n][1] / res.value(n) - 1 for n in res.names},
        "t_quantile": res.fit["t_quantile"],
        "params": list(res.names),
    }


def main(argv=None) -> int:
    from heli_mj.argtypes import positive_int, seconds

    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "identify.json"))
    ap.add_argument("--md", default=str(HERE / "identify.md"))
    ap.add_argument("--duration", type=seconds, default=60.0)
    ap.add_argument("--seeds", type=positive_int, default=1, help="round trips with seeds 0..K-1 (timing: seed 0)")
    ap.add_argument("--threads", type=positive_int, default=2)
    ap.add_argument("--render", metavar="JSON", help="only write the Markdown again from a result JSON of this script")
    args = ap.parse_args(argv)
    if args.render:
        body = json.loads(Path(args.render).read_text(encoding="utf-8"))
        atomic_write_text(args.md, render(body))
        return 0

    load_before = os.getloadavg()
    runs = [one(args.duration, seed, args.threads) for seed in range(args.seeds)]
    load_after = os.getloadavg()
    first = runs[0]
    n_jac = (len(first["params"]) + 4) * first["windows"]
    floor = floor_us(n_jac, args.threads)
    names = first["params"]
    elapsed = first["elapsed_s"]
    env_steps = first["env_steps"]
    accuracy = {
        "seeds": len(runs),
        "max_abs_relative_error": {n: max(abs(r["relative_error"][n]) for r in runs) for n in names},
        "rms_z": {n: math.sqrt(sum(r["z"][n] ** 2 for r in runs) / len(runs)) for n in names},
        "intervals_covering": sum(sum(r["covered"].values()) for r in runs),
        "intervals": len(runs) * len(names),
        "max_ci95_half_width": {n: max(r["ci95_half_width"][n] for r in runs) for n in names},
    }
    body = {
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "commit": commit(),
        # another process was running: the 1-min load average before the start above a quarter of the CPUs
        "provisional": loaded(load_before[0], os.cpu_count()),
        "machine": {
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "mujoco": mujoco.__version__,
            "cpus": os.cpu_count(),
            "load_average_before": [round(v, 2) for v in load_before],
            "load_average_after": [round(v, 2) for v in load_after],
        },
        "settings": {"threads": args.threads, "duration_s": args.duration, "params": names, "seeds": args.seeds},
        "result": {
            "status": first["status"],
            "elapsed_s": elapsed,
            "goal_s": 30.0,
            "iterations": first["iterations"],
            "windows": first["windows"],
            "env_steps": env_steps,
            "us_per_env_step": elapsed / env_steps * 1e6,
            "floor_us_per_env_step": floor,
            "floor_n_envs": n_jac,
            "physics_floor_s": env_steps * floor * 1e-6,
            "ratio_to_floor": elapsed / (env_steps * floor * 1e-6),
        },
        "accuracy": accuracy,
        "runs": runs,
    }
    write_result(args.out, body)
    md = render(body)
    atomic_write_text(args.md, md)
    print(md)
    accuracy = body["accuracy"]
    ok = all(x["status"] == "identified" for x in runs) and accuracy["intervals_covering"] == accuracy["intervals"]
    return 0 if ok and elapsed <= 30.0 else 1


def render(body: dict) -> str:
    """The Markdown report of a result of :func:`main`."""
    r = body["result"]
    runs = body["runs"]
    first = runs[0]
    log = first["log"]
    names = first["params"]
    accuracy = body["accuracy"]
    threads = body["settings"]["threads"]
    seeds = body["settings"].get("seeds", len(runs))
    load = body["machine"]
    if body.get("provisional"):
        note = (
            "**Provisional**: other processes loaded the machine when it started (load average above). The wall "
            "time scales with the floor: on an idle machine of this kind (floor about 5 µs per environment-step "
            f"on 2 threads, `benchmarks/closed_loop.md`) the same fit would take about "
            f"{r['ratio_to_floor'] * r['env_steps'] * 5e-6:.0f} s."
        )
    else:
        note = "Measured on an otherwise idle machine (load average above, before the start)."
    md = [
        "# System identification benchmark",
        "",
        f"`python benchmarks/bench_identify.py --seeds {seeds}` ({body['date']}, commit {body['commit']}, "
        f"{body['machine']['cpus']} CPUs, MuJoCo {body['machine']['mujoco']}): a {log['duration_s']:.0f} s log at "
        f"{log['rate_hz']:.0f} Hz ({log['samples']} samples; closed loop, perturbed thrust plant, 4096 counts, "
        f"0.5 mrad noise, one-tick delay) identified with the default settings on {threads} threads.",
        "",
        "## Time (seed 0)",
        "",
        "| | value |",
        "|---|---|",
        f"| wall time of `identify` | **{r['elapsed_s']:.1f} s** (goal ≤ {r['goal_s']:g} s) |",
        *(
            [f"| wall time over the {len(runs)} seeds (min–max) | {min(x['elapsed_s'] for x in runs):.1f}–"
             f"{max(x['elapsed_s'] for x in runs):.1f} s, {min(x['iterations'] for x in runs)}–"
             f"{max(x['iterations'] for x in runs)} iterations |"]
            if len(runs) > 1 else []
        ),
        f"| Gauss–Newton iterations | {r['iterations']} |",
        f"| windows | {r['windows']} |",
        f"| environment-steps simulated | {r['env_steps']:.3g} |",
        f"| µs per environment-step | {r['us_per_env_step']:.2f} |",
        f"| MuJoCo floor, Batch N = {r['floor_n_envs']}, {threads} threads, same process | "
        f"{r['floor_us_per_env_step']:.2f} µs per env-step |",
        f"| physics floor of the fit (env-steps × floor) | {r['physics_floor_s']:.1f} s |",
        f"| wall time / physics floor | {r['ratio_to_floor']:.2f}× |",
        f"| load average before / after (1, 5, 15 min) | {load['load_average_before']} / "
        f"{load['load_average_after']} |",
        "",
        note,
        "",
        f"## Accuracy ({len(runs)} seed{'s' if len(runs) > 1 else ''}: {', '.join(str(x['seed']) for x in runs)})",
        "",
        "z = log(estimate / truth) / σ, the standard error behind the interval; its RMS is 1 for calibrated "
        f"intervals, below 1 for conservative ones. {accuracy['intervals_covering']} of {accuracy['intervals']} "
        "95 % intervals cover the truth.",
        "",
        "| parameter | largest error | RMS z | largest 95 % half-width |",
        "|---|---:|---:|---:|",
    ]
    for n in names:
        md.append(
            f"| {n} | {100 * accuracy['max_abs_relative_error'][n]:.2f} % | {accuracy['rms_z'][n]:.2f} | "
            f"{100 * accuracy['max_ci95_half_width'][n]:.2f} % |"
        )
    md.append("")
    return "\n".join(md)


if __name__ == "__main__":
    sys.exit(main())
