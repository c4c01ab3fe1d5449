"""Monte-Carlo robustness campaigns: one controller against many perturbed plants.

Each environment's plant parameters (:data:`PERTURBED`) are the Table 5-1
values times ``1 + spread·u`` with ``u ~ U(−1, 1)`` drawn independently per
parameter; the controller keeps its nominal model. All randomness comes from
one ``numpy.random.SeedSequence(seed)``, split per environment (``spawn``):
environment i's parameters and sensor noise depend only on ``(seed, i)``, so
the campaign's results do not depend on chunking, on the number of workers,
or on whether it ran locally or on a Dask cluster.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from dataclasses import InitVar, dataclass, field
from pathlib import Path

import numpy as np

from heli_mj import controllers, runner
from heli_mj import io as hio
from heli_mj.controllers.base import Gains
from heli_mj.errors import CampaignError, MissingDependency, ParameterError
from heli_mj.params import HeliParams
from heli_mj.plant import PLANTS
from heli_mj.scenario import ResolvedScenario, Scenario, resolve

PERTURBED = ("m", "l_cm", "Jp", "Jy", "Bp", "By", "Kpp", "Kyy", "Kpy", "Kyp")
PERCENTILES = (5, 25, 50, 75, 95)


@dataclass(frozen=True)
class CampaignConfig:
    """A Monte-Carlo campaign.

    Attributes:
      controller: controller name.
      scenario: the resolved scenario (a preset name, TOML path or
        :class:`~heli_mj.scenario.Scenario` given here is resolved once).
      n: number of perturbed plants.
      spread: relative half-width of the uniform perturbation (0.2: ±20 %).
      seed: the campaign's seed.
      plant: (init only) plant override (thrust | ideal | analytic), or None for the scenario's.
      chunk: environments per batched run (a Dask task).
      gains: the controller's gain record (a gains JSON path given here is
        read once), or None for its defaults.
      nthread: MuJoCo batch threads per chunk.
    """

    controller: str = "fsmc"
    scenario: ResolvedScenario | Scenario | str = "thesis_sine"
    n: int = 1000
    spread: float = 0.2
    seed: int = 0
    plant: InitVar[str | None] = None
    chunk: int = 250
    gains: Gains | str | None = None
    nthread: int = 1

    def __post_init__(self, plant):
        cls = controllers.get(self.controller)
        if plant is not None and plant not in PLANTS:
            raise CampaignError(f"plant must be one of {', '.join(PLANTS)}, got {plant!r}")
        object.__setattr__(self, "scenario", resolve(self.scenario, plant=plant))
        if isinstance(self.gains, (str, os.PathLike)):
            object.__setattr__(self, "gains", cls.Gains.load(self.gains))
        if self.gains is not None and not isinstance(self.gains, cls.Gains):
            raise CampaignError(f"gains must be a {cls.Gains.__name__} for {self.controller}")
        if not isinstance(self.n, int) or self.n < 1:
            raise CampaignError(f"n must be a whole number >= 1, got {self.n!r}")
        if not isinstance(self.chunk, int) or self.chunk < 1:
            raise CampaignError(f"chunk must be a whole number >= 1, got {self.chunk!r}")
        if not (math.isfinite(self.spread) and 0 <= self.spread < 1):
            raise CampaignError(f"spread must be in [0, 1), got {self.spread}")

    def as_dict(self) -> dict:
        """JSON-ready summary of the settings (``campaign.json``, the chunk key)."""
        return {
            "controller": self.controller,
            "scenario": self.scenario.label,
            "plant": self.scenario.plant,
            "n": self.n,
            "spread": self.spread,
            "seed": self.seed,
            "chunk": self.chunk,
            "gains": None if self.gains is None else self.gains.as_dict(),
            "nthread": self.nthread,
        }


def env_seeds(seed: int, n: int, start: int = 0) -> list[np.random.SeedSequence]:
    """Seed sequences of environments ``start … start + n - 1`` of a campaign.

    Environment ``i``'s sequence is the ``i``-th child that
    ``SeedSequence(seed).spawn`` would give (the same ``spawn_key``), built
    directly: a chunk costs O(chunk), not O(campaign).
    """
    return [np.random.SeedSequence(seed, spawn_key=(i,)) for i in range(start, start + n)]


def draw(config: CampaignConfig, start: int, stop: int) -> tuple[np.ndarray, list[HeliParams], list]:
    """Factors ``(k, len(PERTURBED))``, plant records and sensor seeds of environments ``start:stop``."""
    base = config.scenario.plant_params
    factors, plants, noise = [], [], []
    for seq in env_seeds(config.seed, stop - start, start):
        param_seq, noise_seq = seq.spawn(2)
        f = 1.0 + config.spread * np.random.default_rng(param_seq).uniform(-1.0, 1.0, len(PERTURBED))
        try:
            plants.append(base.replace(**{k: getattr(base, k) * fk for k, fk in zip(PERTURBED, f)}))
        except ParameterError as exc:
            raise CampaignError(f"spread {config.spread} gives a non-physical plant: {exc}") from None
        factors.append(f)
        noise.append(noise_seq)
    return np.array(factors), plants, noise


def _controller(config: CampaignConfig):
    return controllers.make_controller(config.controller, config.gains, scenario=config.scenario)


def run_chunk(config: CampaignConfig, start: int, stop: int) -> dict:
    """Run environments ``start:stop`` as one batch; a plain function so Dask can ship it."""
    factors, plants, noise = draw(config, start, stop)
    res = runner.run(
        config.scenario,
        _controller(config),
        n=stop - start,
        params=plants,
        nthread=config.nthread,
        env_seeds=noise,
    )
    m = res.metrics
    return {
        "start": start,
        "factors": factors,
        "iae": m["iae_total"],
        "tv": m["tv_total"],
        "max_error": m["max_error"],
        "status": np.array([s.value for s in res.status]),
        "fail_time": res.fail_time,
        "fail_reason": np.array(res.fail_reason, dtype=object),
    }


@dataclass
class CampaignResult:
    """Per-environment outcomes of a campaign (arrays of length n).

    Attributes:
      config: the campaign.
      factors: parameter factors ``(n, len(PERTURBED))``.
      iae, tv: summed IAE (rad·s) and chattering index (V/s).
      max_error: ``(n, 2)`` largest pitch and yaw error, rad.
      status, fail_time, fail_reason: as in :class:`heli_mj.runner.RunResult`.
    """

    config: CampaignConfig
    factors: np.ndarray
    iae: np.ndarray
    tv: np.ndarray
    max_error: np.ndarray
    status: np.ndarray
    fail_time: np.ndarray
    fail_reason: np.ndarray
    extra: dict = field(default_factory=dict)

    @property
    def ok(self) -> np.ndarray:
        return self.status == runner.Status.OK.value

    def summary(self) -> dict:
        ok = self.ok
        out = {
            "config": self.config.as_dict(),
            "perturbed": list(PERTURBED),
            "n": int(self.status.size),
            "failed": int((~ok).sum()),
            "failure_rate": float((~ok).mean()),
            "failures": [
                {"env": int(i), "fail_time": float(self.fail_time[i]), "reason": str(self.fail_reason[i])}
                for i in np.flatnonzero(~ok)[:20]
            ],
        }
        for name, values in (("iae", self.iae), ("tv", self.tv)):
            v = values[ok]
            out[name] = (
                {f"p{p}": float(np.percentile(v, p)) for p in PERCENTILES}
                | {"mean": float(v.mean()), "max": float(v.max())}
                if v.size
                else None
            )
        out["worst"] = [int(i) for i in self.worst(5)]
        return out

    def worst(self, k: int) -> np.ndarray:
        """The k environments with the highest IAE (failed ones first)."""
        key = np.where(self.ok, self.iae, np.inf)
        return np.argsort(-key, kind="stable")[:k]

    def save(self, out_dir: str | os.PathLike) -> Path:
        """``campaign.json``, ``environments.csv`` and ``histogram.png`` (atomic writes)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        hio.atomic_write_json(out / "campaign.json", self.summary())
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["env", *[f"{p}_factor" for p in PERTURBED], "iae", "tv", "status", "fail_time", "fail_reason"])
        for i in range(self.status.size):
            w.writerow(
                [
                    i,
                    *[f"{f:.9g}" for f in self.factors[i]],
                    f"{self.iae[i]:.9g}",
                    f"{self.tv[i]:.9g}",
                    self.status[i],
                    "" if math.isnan(self.fail_time[i]) else f"{self.fail_time[i]:.6g}",
                    self.fail_reason[i],
                ]
            )
        hio.atomic_write_text(out / "environments.csv", buf.getvalue())
        from heli_mj.figures import campaign_histogram

        campaign_histogram(self, out / "histogram.png")
        return out


def _chunk_path(directory: Path, config: CampaignConfig, start: int, stop: int) -> Path:
    scenario = config.scenario.to_toml()
    if config.scenario.mjcf is not None:  # the model's bytes, not only its path
        scenario += "\n# mjcf_sha256 " + config.scenario.mjcf_sha256
    key = json.dumps({**config.as_dict(), "scenario": scenario}, sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    return directory / f"chunk_{digest}_{start:07d}_{stop:07d}.npz"


def _save_chunk(path: Path, part: dict) -> None:
    hio.atomic_write_npz(path, **{k: (np.asarray(v).astype(str) if k == "fail_reason" else v) for k, v in part.items()})


def _load_chunk(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        part = {k: z[k] for k in z.files}
    part["start"] = int(part["start"])
    part["fail_reason"] = part["fail_reason"].astype(object)
    return part


def run_campaign(
    config: CampaignConfig, client=None, checkpoint_dir: str | os.PathLike | None = None
) -> CampaignResult:
    """Run the campaign locally in chunks, or on a Dask ``client`` (one task per chunk).

    With ``checkpoint_dir``, every finished chunk is saved there (atomically) and
    chunks already saved by an earlier, interrupted run of the same campaign are
    loaded instead of recomputed.
    """
    bounds = [(s, min(s + config.chunk, config.n)) for s in range(0, config.n, config.chunk)]
    ckpt = Path(checkpoint_dir) if checkpoint_dir is not None else None
    if ckpt is not None:
        ckpt.mkdir(parents=True, exist_ok=True)
    parts, todo = [], []
    for a, b in bounds:
        path = _chunk_path(ckpt, config, a, b) if ckpt is not None else None
        if path is not None and path.is_file():
            parts.append(_load_chunk(path))
        else:
            todo.append((a, b))
    if client is None:
        for a, b in todo:
            part = run_chunk(config, a, b)
            if ckpt is not None:
                _save_chunk(_chunk_path(ckpt, config, a, b), part)
            parts.append(part)
    elif todo:
        from distributed import as_completed

        futures = client.map(run_chunk, [config] * len(todo), [a for a, _ in todo], [b for _, b in todo], pure=False)
        for future in as_completed(futures):
            part = future.result()
            if ckpt is not None:
                a = part["start"]
                _save_chunk(_chunk_path(ckpt, config, a, a + len(part["iae"])), part)
            parts.append(part)
    parts.sort(key=lambda p: p["start"])
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "start"}
    return CampaignResult(config=config, **cat)


def rerun_envs(config: CampaignConfig, envs) -> list:
    """Re-run single environments of a campaign (for recordings): a RunResult each."""
    out = []
    for i in envs:
        _, plants, noise = draw(config, int(i), int(i) + 1)
        r = runner.run(config.scenario, _controller(config), n=1, params=plants, env_seeds=noise)
        r.controller = f"{config.controller}_env{int(i)}"
        out.append(r)
    return out


def dask_client(address: str):
    """A ``distributed.Client``: ``"local"`` starts a two-worker ``LocalCluster`` on this machine."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise MissingDependency("--dask needs the distributed package: pip install 'heli-mj[dask]'") from None
    if address == "local":
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster)
    try:
        return Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise CampaignError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
