"""Monte-Carlo robustness campaigns: one controller against many perturbed plants.

Each environment's plant parameters (:data:`PERTURBED`; a family member's
:data:`RIG_PERTURBED`) are the model's (Table 5-1 for the thesis rig)
values times ``1 + spread·u`` with ``u ~ U(−1, 1)`` drawn independently per
parameter; the controller keeps its nominal model. All randomness comes from
one ``numpy.random.SeedSequence(seed)``, split per environment (``spawn``):
environment i's parameters and sensor noise depend only on ``(seed, i)``, so
the campaign's results do not depend on chunking, on the number of workers,
or on whether it ran locally or on a Dask cluster.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import sys
from dataclasses import InitVar, dataclass, field
from pathlib import Path

import numpy as np

from heli_mj import controllers
from heli_mj import io as hio
from heli_mj.controllers.base import Gains
from heli_mj.controllers.fuzzy import FisOption
from heli_mj.errors import CampaignError, MissingDependency, ParameterError
from heli_mj.model.params import HeliParams, RigParams
from heli_mj.sim import runner
from heli_mj.sim.plant import PLANTS
from heli_mj.sim.scenario import ResolvedScenario, Scenario, resolve

PERTURBED = ("m", "l_cm", "Jp", "Jy", "Bp", "By", "Kpp", "Kyy", "Kpy", "Kyp")
"""The thesis record's perturbed parameters."""
RIG_PERTURBED = ("m", "lz", "Mpp", "Jy", "Bp", "By", "Fp", "Fy", "Kpp", "Kyy", "Kpy", "Kyp", "gain_p", "gain_y",
                 "tau_p", "tau_y", "spin_p", "spin_y", "lin_p", "lin_y")  # fmt: skip
"""A family member's (:class:`~heli_mj.model.RigParams`): its rigid body, friction, torque map, thrust maps (their
gains and linear terms) and rotor lags. ``Jc``, the beam's inertia about its normal less that about its axis, takes
``Mpp``'s factor (the beam's inertias about the pitch axis and its normal scale together, which keeps the inertia
physical); a parameter that is 0 (``lx`` and ``Fp`` on the Aero, the linear terms on the shipped rigs) stays 0.
Each environment draws its factors in this order from its own stream: a name appended here leaves every earlier
factor of a campaign as it was."""


def perturbed_names(base: HeliParams | RigParams) -> tuple[str, ...]:
    """The parameters a campaign around ``base`` perturbs: :data:`PERTURBED` or :data:`RIG_PERTURBED`."""
    return RIG_PERTURBED if isinstance(base, RigParams) else PERTURBED


PERCENTILES = (5, 25, 50, 75, 95)


@dataclass(frozen=True)
class CampaignConfig:
    """A Monte-Carlo campaign.

    Attributes:
      controller: controller name.
      scenario: the resolved scenario (a preset name, TOML path or
        :class:`~heli_mj.sim.scenario.Scenario` given here is resolved once).
      n: number of perturbed plants.
      spread: relative half-width of the uniform perturbation (0.2: ±20 %).
      seed: the campaign's seed.
      plant: (init only) plant override (thrust | ideal | analytic), or None for the scenario's.
      chunk: environments per batched run (a Dask task).
      gains: the controller's gain record (a gains JSON path given here is
        read once), or None for its defaults.
      nthread: MuJoCo batch threads per chunk.
      fis: the controller's fuzzy systems and mode (``--fis``, ``--fis-mode``),
        a :class:`~heli_mj.controllers.fuzzy.FisOption`, or None for its own.
        The files' SHA-256 is part of :meth:`as_dict`, so of every chunk's key:
        a chunk computed with another file's content is never taken for this one.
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
    fis: FisOption | None = None

    def __post_init__(self, plant):
        cls = controllers.get(self.controller)
        if self.fis is not None:
            controllers.check_fis(self.controller, self.fis)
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
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:  # as SeedSequence takes
            raise CampaignError(f"seed must be a whole number >= 0, got {self.seed!r}")
        if not (math.isfinite(self.spread) and 0 <= self.spread < 1):
            raise CampaignError(f"spread must be in [0, 1), got {self.spread}")

    @property
    def perturbed(self) -> tuple[str, ...]:
        """The parameters this campaign perturbs (:func:`perturbed_names` of the plant's record)."""
        return perturbed_names(self.scenario.plant_params)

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
            **({} if self.fis is None else {"controller_options": self.fis.record()}),
        }


def env_seeds(seed: int, n: int, start: int = 0) -> list[np.random.SeedSequence]:
    """Seed sequences of environments ``start … start + n - 1`` of a campaign.

    Environment ``i``'s sequence is the ``i``-th child that
    ``SeedSequence(seed).spawn`` would give (the same ``spawn_key``), built
    directly: a chunk costs O(chunk), not O(campaign).
    """
    return [np.random.SeedSequence(seed, spawn_key=(i,)) for i in range(start, start + n)]


def draw(config: CampaignConfig, start: int, stop: int) -> tuple[np.ndarray, list[HeliParams], list]:
    """Factors ``(k, len(perturbed))``, plant records and sensor seeds of environments ``start:stop``."""
    return perturb(config.scenario.plant_params, config.spread, config.seed, start, stop)


def perturb(
    base: HeliParams | RigParams, spread: float, seed: int, start: int, stop: int
) -> tuple[np.ndarray, list, list[np.random.SeedSequence]]:
    """Environments ``start:stop`` of a campaign around ``base``: factors, plant records and sensor seeds.

    The campaign's perturbation (module docstring), usable without a
    campaign: ``heli-mj tune --robust N,SPREAD`` evaluates every candidate on
    environments ``0:N`` of the campaign of its ``robust_seed``.
    """
    from heli_mj.sysid.member import with_inertias  # a member's friction impedance kept as its inertias move

    names = perturbed_names(base)
    factors, plants, noise = [], [], []
    for seq in env_seeds(seed, stop - start, start):
        param_seq, noise_seq = seq.spawn(2)
        f = 1.0 + spread * np.random.default_rng(param_seq).uniform(-1.0, 1.0, len(names))
        changes = {k: getattr(base, k) * fk for k, fk in zip(names, f)}
        try:
            if isinstance(base, RigParams):
                plants.append(with_inertias(base, **dict(changes, Jc=base.Jc * changes["Mpp"] / base.Mpp)))
            else:
                plants.append(dataclasses.replace(base, **changes))
        except ParameterError as exc:
            raise CampaignError(f"spread {spread} gives a non-physical plant: {exc}") from None
        factors.append(f)
        noise.append(noise_seq)
    return np.array(factors), plants, noise


def _controller(config: CampaignConfig):
    opts = {} if config.fis is None else {"fis": config.fis}
    return controllers.make_controller(config.controller, config.gains, scenario=config.scenario, **opts)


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
      factors: parameter factors ``(n, len(perturbed))`` (:meth:`CampaignConfig.perturbed`).
      iae, tv: summed IAE (rad·s) and chattering index (V/s).
      max_error: ``(n, 2)`` largest pitch and yaw error, rad.
      status, fail_time, fail_reason: as in :class:`heli_mj.sim.runner.RunResult`.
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
            "perturbed": list(self.config.perturbed),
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
        w.writerow(["env", *[f"{p}_factor" for p in self.config.perturbed], "iae", "tv", "status", "fail_time",
                    "fail_reason"])  # fmt: skip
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
        from heli_mj.viz.figures import campaign_histogram

        campaign_histogram(self, out / "histogram.png")
        return out


def _chunk_digest(config: CampaignConfig) -> str:
    """The campaign's key in chunk file names: settings, resolved scenario and the model's bytes."""
    scenario = config.scenario.to_toml()
    if config.scenario.mjcf is not None:  # the model's bytes, not only its path
        scenario += "\n# mjcf_sha256 " + config.scenario.mjcf_sha256
    key = json.dumps({**config.as_dict(), "scenario": scenario}, sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:12]


def _chunk_path(directory: Path, config: CampaignConfig, start: int, stop: int, digest: str | None = None) -> Path:
    digest = digest or _chunk_digest(config)
    return directory / f"chunk_{digest}_{start:07d}_{stop:07d}.npz"


def _chunk_checksum(arrays: dict) -> str:
    """SHA-256 of a chunk's arrays (names, dtypes, shapes and bytes), saved with it and checked on loading."""
    h = hashlib.sha256()
    for name in sorted(k for k in arrays if k != "checksum"):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _save_chunk(path: Path, part: dict) -> None:
    arrays = {k: (np.asarray(v).astype(str) if k == "fail_reason" else np.asarray(v)) for k, v in part.items()}
    hio.atomic_write_npz(path, **arrays, checksum=np.array(_chunk_checksum(arrays)))


_CHUNK_FIELDS = {  # name: (dtype kinds, trailing shape)
    "factors": ("f", (-1,)),  # (perturbed parameters,)
    "iae": ("f", ()),
    "tv": ("f", ()),
    "max_error": ("f", (2,)),
    "status": ("U", ()),
    "fail_time": ("f", ()),
    "fail_reason": ("U", ()),
}


def _load_chunk(path: Path, start: int, stop: int, n_factors: int = len(PERTURBED)) -> dict:
    """A saved chunk of environments ``start:stop``; a CampaignError (one line) when it is damaged or not that chunk."""
    try:
        with np.load(path, allow_pickle=False) as z:
            part = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile, EOF, format and pickle errors: all a damaged file
        raise CampaignError(f"{path}: unreadable ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") from None
    k = stop - start
    stored = part.pop("checksum", None)
    if stored is None or stored.shape != () or str(stored) != _chunk_checksum(part):
        raise CampaignError(f"{path}: its checksum does not match its contents")
    missing = sorted((set(_CHUNK_FIELDS) | {"start"}) - set(part))
    if missing:
        raise CampaignError(f"{path}: lacks {', '.join(missing)}")
    s = part["start"]
    if s.shape != () or s.dtype.kind not in "iu" or int(s) != start:
        raise CampaignError(f"{path}: holds environments from {s!r}, not {start}")
    for name, (kinds, tail) in _CHUNK_FIELDS.items():
        tail = tuple(n_factors if d == -1 else d for d in tail)
        a = part[name]
        if a.dtype.kind not in kinds or a.shape != (k, *tail):
            raise CampaignError(f"{path}: {name} is {a.dtype} {a.shape}, expected shape {(k, *tail)}")
    statuses = {st.value for st in runner.Status}
    if not set(part["status"].tolist()) <= statuses:
        raise CampaignError(f"{path}: status holds values other than {', '.join(sorted(statuses))}")
    ok = part["status"] == runner.Status.OK.value
    metrics_ok = all(np.all(np.isfinite(part[name]) & (part[name] >= 0)) for name in ("iae", "tv", "max_error"))
    if not metrics_ok or not np.array_equal(np.isnan(part["fail_time"]), ok):
        raise CampaignError(f"{path}: its metrics or failure times are not those of a finished chunk")
    part["start"] = start
    part["fail_reason"] = part["fail_reason"].astype(object)
    return part


def campaign_memory(config: CampaignConfig) -> float:
    """Bytes a campaign's results hold (per environment: factors, metrics, status and reason), before any chunk runs."""
    return config.n * (8.0 * (len(config.perturbed) + 6) + 4 * 8 + 64)


def check_campaign_memory(config: CampaignConfig) -> None:
    """A CampaignError (how much, the limit, what to reduce) when the results or one chunk's run would not fit."""
    runner.check_memory(
        campaign_memory(config),
        f"a campaign of {config.n} plants (its per-plant results)",
        "use a smaller --n",
        CampaignError,
    )
    ctrl = controllers.get(config.controller)
    needed, how = runner.run_memory(config.scenario, min(config.chunk, config.n), len(ctrl.signal_names))
    runner.check_memory(
        needed,
        f"one chunk ({how})",
        "use a smaller --chunk, a shorter duration or a lower control_rate",
        CampaignError,
    )


def run_campaign(
    config: CampaignConfig, client=None, checkpoint_dir: str | os.PathLike | None = None
) -> CampaignResult:
    """Run the campaign locally in chunks, or on a Dask ``client`` (one task per chunk).

    With ``checkpoint_dir``, every finished chunk is saved there (atomically) and
    chunks already saved by an earlier, interrupted run of the same campaign are
    loaded instead of recomputed.
    """
    check_campaign_memory(config)
    bounds = [(s, min(s + config.chunk, config.n)) for s in range(0, config.n, config.chunk)]
    ckpt = Path(checkpoint_dir) if checkpoint_dir is not None else None
    digest = _chunk_digest(config)
    if ckpt is not None:
        ckpt.mkdir(parents=True, exist_ok=True)
    parts, todo = [], []
    for a, b in bounds:
        path = _chunk_path(ckpt, config, a, b, digest) if ckpt is not None else None
        if path is not None and path.is_file():
            try:
                parts.append(_load_chunk(path, a, b, len(config.perturbed)))
                continue
            except CampaignError as exc:  # a damaged chunk is computed again (and replaced)
                print(f"heli-mj: note: {exc}: computing environments {a}:{b} again", file=sys.stderr)
        todo.append((a, b))
    if client is None:
        for a, b in todo:
            part = run_chunk(config, a, b)
            if ckpt is not None:
                _save_chunk(_chunk_path(ckpt, config, a, b, digest), part)
            parts.append(part)
    elif todo:
        from distributed import as_completed

        futures = client.map(run_chunk, [config] * len(todo), [a for a, _ in todo], [b for _, b in todo], pure=False)
        for future in as_completed(futures):
            part = future.result()
            if ckpt is not None:
                a = part["start"]
                _save_chunk(_chunk_path(ckpt, config, a, a + len(part["iae"]), digest), part)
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


DASK_TIMEOUT_ENV = "HELI_MJ_DASK_TIMEOUT"
"""Environment variable: seconds allowed for reaching a Dask scheduler and its handshake (default 10)."""
DASK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def _dask_timeout() -> float:
    text = os.environ.get(DASK_TIMEOUT_ENV, "").strip()
    if not text:
        return 10.0
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise CampaignError(f"{DASK_TIMEOUT_ENV}={text!r} must be a number of seconds > 0")
    return value


def parse_dask_address(address: str) -> tuple[str, str, int]:
    """``(scheme, host, port)`` of ``[scheme://]host:port``; a CampaignError naming what is wrong otherwise."""
    form = f"'local' or [{'|'.join(DASK_SCHEMES)}://]HOST:PORT, e.g. tcp://10.0.0.5:8786 or tcp://[::1]:8786"
    text = address.strip() if isinstance(address, str) else ""
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in DASK_SCHEMES:
        raise CampaignError(f"--dask {address!r}: unknown protocol {scheme!r}; expected {form}")
    host, colon, port = rest.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    bad_host = not host or any(c.isspace() or c in "/[]@?#" for c in host) or (":" in host and "[" not in rest)
    if not colon or bad_host or not port.isdigit() or not 0 < int(port) < 65536:
        raise CampaignError(f"--dask {address!r}: not a scheduler address; expected {form}")
    return scheme, host, int(port)


def _probe_scheduler(address: str, host: str, port: int, deadline: float, allowed: float) -> None:
    """Connect to ``host:port`` and read a Dask handshake before ``deadline`` (``time.monotonic``), which is
    ``allowed`` seconds (the setting, for the message) after the connection attempt began.

    A Dask scheduler greets every connection with a framed handshake message;
    a listener that is not one (or says nothing) is a CampaignError within the
    deadline instead of a hang.
    """
    import socket
    import struct
    import time

    def left() -> float:
        return max(deadline - time.monotonic(), 1e-3)

    def read(sock, n: int) -> bytes:
        data = b""
        while len(data) < n:
            sock.settimeout(left())
            chunk = sock.recv(n - len(data))
            if not chunk:
                raise ConnectionError("the connection was closed")
            data += chunk
        return data

    try:
        with socket.create_connection((host, port), timeout=left()) as sock:
            (size,) = struct.unpack("<Q", read(sock, 8))
            if not 16 <= size <= 1 << 20:
                raise ValueError("its first message is not a Dask handshake")
            body = read(sock, size)
            (frames,) = struct.unpack("<Q", body[:8])
            lengths = struct.unpack(f"<{frames}Q", body[8 : 8 + 8 * frames]) if 1 <= frames <= 64 else None
            if lengths is None or 8 * (frames + 1) + sum(lengths) != size:
                raise ValueError("its first message is not a Dask handshake")
    except TimeoutError:
        raise CampaignError(
            f"--dask {address}: no Dask scheduler answered within {allowed:.3g} s (something may listen there that "
            f"is not one; {DASK_TIMEOUT_ENV} sets the deadline)"
        ) from None
    except (OSError, ValueError, struct.error) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise CampaignError(f"--dask {address}: no Dask scheduler there ({reason})") from None


def dask_client(address: str, timeout: float | None = None):
    """A ``distributed.Client``: ``"local"`` starts a two-worker ``LocalCluster`` on this machine.

    Any other address must read ``[scheme://]host:port``; reaching the scheduler
    and its handshake have one deadline, ``timeout`` seconds (default:
    ``$HELI_MJ_DASK_TIMEOUT`` or 10 s), after which a CampaignError says so.
    """
    import importlib.util
    import time

    if importlib.util.find_spec("distributed") is None:
        raise MissingDependency("--dask needs the distributed package: pip install 'heli-mj[dask]'")
    if address != "local":
        scheme, host, port = parse_dask_address(address)
        timeout = _dask_timeout() if timeout is None else float(timeout)
        deadline = time.monotonic() + timeout
        if scheme == "tcp":  # before importing distributed (seconds): a wrong address fails fast
            _probe_scheduler(address, host, port, deadline, timeout)
    from distributed import Client, LocalCluster

    if address == "local":
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster)
    try:
        return Client(address, timeout=max(deadline - time.monotonic(), 1.0))
    except (OSError, TimeoutError, ValueError) as exc:
        raise CampaignError(f"cannot reach the Dask scheduler at {address}: {' '.join(str(exc).split())}") from None
