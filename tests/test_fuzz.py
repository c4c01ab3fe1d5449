"""Fuzzing every reader and the command line (hypothesis): success, or one clear line — nothing else.

Each reader gets random and mutated bytes and values: scenario TOML (text and
parsed values), gains JSON for every built-in controller, reference CSV files,
``.fis`` files, saved run folders, tuning checkpoints, Monte-Carlo chunks,
acceptance specs, the rig link's URLs and the loop's and emulator's configs, and
log manifests (read, predicted, checked for a closed-loop prediction).
The property is the project's error contract: the call succeeds, or raises a
:class:`~heli_mj.errors.HeliMjError` whose message is one line; any other
exception fails the test with its traceback. The command line is run
in-process (``heli_mj.cli.main``) on argument lists drawn per subcommand, with
tiny scenarios: the exit code is 0, 1 or 2, and a 2 prints
exactly one stderr line ``heli-mj: error: …``.

Examples are derandomised (the same ones on every run, as CI needs) and few
per test, so the file runs in well under a minute; ``HELI_MJ_FUZZ_SCALE=N``
multiplies them for a deeper search (and, being other examples, new ones).
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import write_scenario
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from heli_mj import controllers
from heli_mj import io as hio
from heli_mj.apps import montecarlo as mc
from heli_mj.apps.check import load_spec
from heli_mj.cli import main
from heli_mj.controllers import fuzzy
from heli_mj.errors import HeliMjError
from heli_mj.model.mjcf import default_mjcf
from heli_mj.sim import runner
from heli_mj.sim import scenario as S

HERE = Path(__file__).resolve().parent
FIS_FILES = sorted((HERE / "data" / "fis").glob("*.fis")) + sorted(fuzzy.data_path("").glob("*.fis"))


SCALE = int(os.environ.get("HELI_MJ_FUZZ_SCALE", "1"))
"""``HELI_MJ_FUZZ_SCALE=20 pytest tests/test_fuzz.py``: twenty times the examples, for a deeper hunt than CI's."""


def fuzz(n: int = 40):
    """Hypothesis settings of this file: ``n`` derandomised examples (× SCALE), no deadline, no example database."""
    return settings(
        max_examples=n * SCALE,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large],
    )


def accepts_or_refuses(fn, *args, **kwargs):
    """``fn(*args)``'s value, or None when it raised a HeliMjError with a one-line message.

    Any other exception propagates and fails the test. The outcome is a
    hypothesis event (``--hypothesis-show-statistics`` shows how deep the examples went).
    """
    try:
        value = fn(*args, **kwargs)
    except HeliMjError as exc:
        msg = str(exc)
        assert msg.strip(), f"{type(exc).__name__} with an empty message"
        assert "\n" not in msg and "\r" not in msg, f"{type(exc).__name__} message is not one line: {msg!r}"
        event(f"{getattr(fn, '__name__', fn)}: {type(exc).__name__}")
        return None
    event(f"{getattr(fn, '__name__', fn)}: ok")
    return value


# ------------------------------------------------------------- mutations
SPECIAL = (
    "nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "1e-320", "99999999999999999999999999", "1e999",
    '"x"', "true", "[]", "{}", "[1, 2, 3]", "[[1], [2, [3]]]", "", "=", "[", '"', "\\", "\x00", "\u00e9", "nul",
)  # fmt: skip
TOKEN = re.compile(r"-?\d+(\.\d+)?([eE][-+]?\d+)?|[A-Za-z_]+|'[^']*'|\"[^\"]*\"")


@st.composite
def mutated_bytes(draw, data: bytes, max_ops: int = 3) -> bytes:
    """``data`` with 1..max_ops byte edits: flips, insertions (also invalid UTF-8), deletions, truncation, copies."""
    buf = bytearray(data)
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(("flip", "insert", "delete", "truncate", "copy")))
        i = draw(st.integers(0, max(len(buf) - 1, 0)))
        if op == "flip" and buf:
            buf[i] ^= draw(st.integers(1, 255))
        elif op == "insert":
            buf[i:i] = draw(st.sampled_from((b"\xff", b"\xc3(", b"\x00", b"\r\n", b"\xef\xbb\xbf"))) + draw(
                st.binary(max_size=8)
            )
        elif op == "delete":
            del buf[i : i + draw(st.integers(1, 64))]
        elif op == "truncate":
            del buf[i:]
        else:
            j = draw(st.integers(0, max(len(buf) - 1, 0)))
            buf[j:j] = buf[i : i + draw(st.integers(1, 64))]
    return bytes(buf)


@st.composite
def mutated_text(draw, text: str, max_ops: int = 3) -> bytes:
    """``text`` with token and line edits (numbers → NaN, inf, huge, strings; lines deleted, repeated, swapped),
    sometimes followed by byte edits."""
    lines = text.splitlines(keepends=True) or [""]
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(("token", "token", "token", "delete", "repeat", "swap", "insert")))
        i = draw(st.integers(0, len(lines) - 1))
        if op == "token":
            tokens = list(TOKEN.finditer(lines[i]))
            if tokens:
                m = draw(st.sampled_from(tokens))
                lines[i] = lines[i][: m.start()] + draw(st.sampled_from(SPECIAL)) + lines[i][m.end() :]
        elif op == "delete" and len(lines) > 1:
            del lines[i]
        elif op == "repeat":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        else:
            lines.insert(i, draw(st.sampled_from(SPECIAL)) + draw(st.sampled_from(("\n", " = 1\n", "]\n"))))
    data = "".join(lines).encode("utf-8")
    if draw(st.integers(0, 4)) == 0:
        data = draw(mutated_bytes(data, 2))
    return data


def _finite_or_huge():
    return st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from((0.0, -0.0, 1e-320, 1e308, -1e308, 5e-324)),
        st.integers(-(2**70), 2**70),
        st.sampled_from((-1, 0, 1, 2**63, -(2**63) - 1, 10**400)),
    )


PLAUSIBLE = st.one_of(  # values a field may well hold: the examples then get past the first check
    st.floats(0.0, 2.0),
    st.integers(0, 3),
    st.sampled_from(("step", "sine", "none", "constant", "kalman", "thrust", "analytic", "file")),
    st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2),
)
WEIRD = st.one_of(
    PLAUSIBLE,
    PLAUSIBLE,
    _finite_or_huge(),
    st.none(),
    st.booleans(),
    st.text(max_size=6),
    st.lists(_finite_or_huge(), max_size=5),
    st.lists(st.one_of(st.text(max_size=3), st.none(), st.lists(st.integers(), max_size=2)), max_size=3),
    st.dictionaries(st.text(max_size=4), _finite_or_huge(), max_size=3),
)


# ------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """A workspace of valid inputs, made once: tiny scenarios, gains, a run folder, a checkpoint, a spec."""
    d = tmp_path_factory.mktemp("fuzz")
    tiny = write_scenario(d, "tiny", base="step", duration=0.05, plant="analytic")
    write_scenario(d, "tiny_thrust", base="step", duration=0.05)
    (d / "notutf8.toml").write_bytes(b'name = "caf\xe9"\nduration = 0.05\n')
    (d / "afile").write_text("a regular file\n")
    (d / "adir").mkdir()
    for name in controllers.NAMES:
        cls = controllers.get(name)
        cls.default_gains().save(d / f"gains_{name}.json", controller=name)
    (d / "gains_notutf8.json").write_bytes(b'{"controller": "\xff"}')
    sc = S.load(tiny)
    res = runner.run(sc, controllers.make_controller("fsmc", scenario=sc), n=2)
    res.save(d / "run")
    from heli_mj.tuning.core import TuneConfig, tune

    cfg = TuneConfig(controller="sta", scenario=tiny, particles=2, iters=3, seed=1, nthread=1, checkpoint_every=1)
    tune(cfg, d / "tuned", progress=False, stop_after=2)
    spec = d / "spec.toml"
    spec.write_text(
        'name = "tiny"\ncontroller = "sta"\n\n[[case]]\nname = "tracks"\nscenario = "tiny.toml"\n\n'
        '[case.expect]\n"iae.total" = "<= 10"\n"max_error.pitch@t>=0.01" = "<= 5"\ndiverged = "== 0"\n'
    )
    return d


_counter = itertools.count()


def fresh(base: Path, name: str = "x") -> Path:
    """A new path under ``base`` (never used before in this session)."""
    return base / f"{name}{next(_counter)}"


# ------------------------------------------------------------- scenario TOML
PRESET_TEXTS = {p: (S.scenarios_dir() / f"{p}.toml").read_text() for p in S.presets()}
RICH = S.load("step").replace(
    name="rich",
    duration=0.05,
    **{
        "sensors.encoder_counts": 4096,
        "sensors.noise": (1e-4, 1e-4),
        "sensors.delay": 1,
        "sensors.estimator": "kalman",
        "actuator.motor_tau": 0.02,
        "payload.mass": 0.05,
        "limits.rate": 40.0,
    },
).to_toml()


@fuzz(60)
@given(data=st.data())
def test_scenario_text_mutations(tmp_path, data):
    text = data.draw(st.sampled_from([*PRESET_TEXTS.values(), RICH]))
    path = tmp_path / "s.toml"
    path.write_bytes(data.draw(mutated_text(text)))
    sc = accepts_or_refuses(S.load, path)
    if sc is not None:
        accepts_or_refuses(S.resolve, sc)


def _paths(d, prefix=()) -> list[tuple]:
    """Every key path of nested tables, into lists of tables too (``("case", 0, "expect")``)."""
    out = []
    for k, v in d.items() if isinstance(d, dict) else enumerate(d):
        out.append((*prefix, k))
        if isinstance(v, dict) or (isinstance(v, list) and v and all(isinstance(x, dict) for x in v)):
            out += _paths(v, (*prefix, k))
    return out


OPTIONAL = [
    ("dt",), ("control_rate",), ("plant",), ("initial_state",), ("plant_mjcf",), ("controller_model",),
    ("sensors", "delay"), ("sensors", "noise"), ("sensors", "encoder_counts"), ("sensors", "estimator"),
    ("sensors", "derivative_tau"), ("sensors", "kalman_accel_std"), ("sensors", "seed"), ("actuator", "Vp_max"),
    ("actuator", "Vy_max"), ("actuator", "motor_tau"), ("limits", "pitch"), ("limits", "rate"), ("payload", "mass"),
    ("payload", "position"), ("disturbance", "start"), ("disturbance", "stop"), ("disturbance", "type"),
    ("disturbance", "value"), ("reference", "pitch", "rise"), ("reference", "pitch", "period"),
    ("reference", "yaw", "type"), ("reference", "yaw", "file"),
]  # fmt: skip


def _set(d: dict, path: tuple, value, delete: bool = False) -> None:
    """Set (or delete) the value at ``path``, making tables on the way where there are none."""
    cur = d
    for k in path[:-1]:
        if isinstance(cur, list):
            cur = cur[k]
            continue
        if not isinstance(cur.get(k), (dict, list)):
            cur[k] = {}
        cur = cur[k]
    last = path[-1]
    if isinstance(cur, list):
        if delete:
            del cur[last]
        else:
            cur[last] = value
    elif delete:
        cur.pop(last, None)
    else:
        cur[last] = value


@fuzz(60)
@given(data=st.data())
def test_scenario_values(data):
    """Parsed-TOML values of any type at any field (also missing and unknown keys), then resolved and,
    when small, run: success or one line, at every stage."""
    import tomllib

    base = tomllib.loads(data.draw(st.sampled_from([*PRESET_TEXTS.values(), RICH])))
    base["duration"] = 0.05
    for _ in range(data.draw(st.integers(1, 2))):
        path = data.draw(st.sampled_from(_paths(base) + OPTIONAL))
        op = data.draw(st.sampled_from(("value", "value", "value", "delete", "unknown")))
        if op == "unknown":
            path = (*path[:-1], data.draw(st.sampled_from(("colour", "Duration", ""))))
        _set(base, path, data.draw(WEIRD), delete=op == "delete")
    sc = accepts_or_refuses(S.from_dict, base)
    setup = sc and accepts_or_refuses(S.resolve, sc)
    if setup is None:
        return
    t = setup.times()[:1000]  # a scenario that resolves has a finite reference (and its rates) and disturbance
    assert all(np.all(np.isfinite(r)) for r in setup.reference(t)) and np.all(np.isfinite(setup.disturbance_at(t)))
    needed, _ = runner.run_memory(setup, 2, 3)
    if setup.n_ticks * setup.substeps <= 500 or needed > runner.memory_limit()[0]:
        ctrl = accepts_or_refuses(controllers.make_controller, "smc", scenario=setup)
        if ctrl is not None:
            res = accepts_or_refuses(runner.run, setup, ctrl, 2)
            if res is not None:  # a run that finished: every environment has an outcome
                assert len(res.status) == 2 and res.state.shape == (setup.n_ticks, 2, 4)


# ------------------------------------------------------------- gains JSON
JSON = st.recursive(
    st.one_of(st.none(), st.booleans(), _finite_or_huge(), st.text(max_size=5)),
    lambda inner: st.one_of(st.lists(inner, max_size=8), st.dictionaries(st.text(max_size=8), inner, max_size=8)),
    max_leaves=20,
)


@st.composite
def gains_json(draw, cls) -> object:
    names = list(cls.Gains.names())
    value = st.one_of(_finite_or_huge(), st.none(), st.booleans(), st.text(max_size=3), st.lists(st.integers()))
    shape = draw(st.sampled_from(("almost", "almost", "object", "list", "nested", "wrapped", "any")))
    if shape == "almost":  # a good record with one value replaced
        good = {n: draw(st.floats(0.0, 50.0)) for n in names}
        good[draw(st.sampled_from(names))] = draw(st.one_of(value, st.floats(0.0, 50.0)))
        return good if draw(st.booleans()) else {"controller": cls.name, "gains": good}
    if shape == "object":
        keys = draw(st.lists(st.sampled_from([*names, "extra", "gains"]), max_size=len(names) + 2, unique=True))
        return {k: draw(value) for k in keys}
    if shape == "list":
        return draw(st.lists(value, min_size=max(len(names) - 1, 0), max_size=len(names) + 1))
    if shape == "nested":
        return {"controller": draw(st.sampled_from([cls.name, "smc", None, 3])), "gains": draw(JSON)}
    if shape == "wrapped":
        return {"gains": {n: draw(value) for n in names}}
    return draw(JSON)


@fuzz(60)
@given(name=st.sampled_from(controllers.NAMES), data=st.data())
def test_gains_json_values(tmp_path, name, data):
    cls = controllers.get(name)
    path = tmp_path / "g.json"
    path.write_text(json.dumps(data.draw(gains_json(cls)), allow_nan=True))
    g = accepts_or_refuses(cls.Gains.load, path)
    if g is not None:
        v = g.to_vector()
        assert isinstance(g, cls.Gains) and v.size == len(cls.Gains.names())
        assert np.all(np.isfinite(v)) and np.all(v >= 0)


@fuzz(40)
@given(name=st.sampled_from(controllers.NAMES), data=st.data())
def test_gains_file_bytes(ws, tmp_path, name, data):
    cls = controllers.get(name)
    path = tmp_path / "g.json"
    path.write_bytes(data.draw(mutated_text((ws / f"gains_{name}.json").read_text())))
    accepts_or_refuses(cls.Gains.load, path)


# ------------------------------------------------------------- reference CSV
CELL = st.one_of(
    st.sampled_from(("0", "0.5", "1", "2", "nan", "inf", "-inf", "1e999", "", " ", "x", "1,2", '"3"', "0x10", "\x00")),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


@st.composite
def reference_csv(draw) -> bytes:
    if draw(st.booleans()):
        rows = ["t,pitch"] + [f"{0.01 * i:g},{0.1 * i:g}" for i in range(10)]
        return draw(mutated_text("\n".join(rows) + "\n"))
    header = draw(st.sampled_from(("t,pitch", "t,pitch,yaw", "pitch,t", "t;pitch", "time,pitch", "t,t", "", "t")))
    rows = draw(st.lists(st.lists(CELL, min_size=0, max_size=4), max_size=6))
    return ("\n".join([header, *(",".join(r) for r in rows)]) + "\n").encode()


@fuzz(50)
@given(body=reference_csv())
def test_reference_csv_files(tmp_path, body):
    (tmp_path / "ref.csv").write_bytes(body)
    table = {"name": "csv", "duration": 0.05, "plant": "analytic", "reference": {"pitch": {"type": "file"}}}
    table["reference"]["pitch"]["file"] = "ref.csv"
    sc = accepts_or_refuses(S.from_dict, table, source=str(tmp_path / "s.toml"))
    setup = sc and accepts_or_refuses(S.resolve, sc)
    if setup is not None:
        q_d, q_d_dot, q_d_ddot = setup.reference(setup.times())
        assert np.all(np.isfinite(q_d)) and np.all(np.isfinite(q_d_dot)) and np.all(np.isfinite(q_d_ddot))


# ------------------------------------------------------------- .fis files
@fuzz(60)
@given(src=st.sampled_from(FIS_FILES), data=st.data())
def test_fis_files(tmp_path, src, data):
    path = tmp_path / "f.fis"
    path.write_bytes(data.draw(mutated_text(src.read_text(encoding="utf-8-sig"), 4)))
    system = accepts_or_refuses(fuzzy.load, path)
    if system is not None:  # a system that loads evaluates at its range ends and middle
        lo = np.array([v.range[0] for v in system.inputs])
        hi = np.array([v.range[1] for v in system.inputs])
        x = np.stack([lo, hi, (lo + hi) / 2])
        for mode in fuzzy.MODES:
            accepts_or_refuses(system.evaluate, x, mode=mode)


# ------------------------------------------------------------- saved runs
def _npz_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


@st.composite
def mutated_arrays(draw, arrays: dict) -> dict:
    """Structural edits of an npz's arrays: one removed, re-shaped, re-typed, filled with NaN, or one added."""
    out = dict(arrays)
    for _ in range(draw(st.integers(1, 2))):
        key = draw(st.sampled_from(sorted(out) or ["x"]))
        op = draw(st.sampled_from(("remove", "reshape", "retype", "nan", "add", "scalar", "empty", "values", "values")))
        a = out.get(key, np.zeros(1))
        if op == "remove":
            out.pop(key, None)
        elif op == "reshape":
            out[key] = a.reshape(-1)[: max(a.size - 1, 0)]
        elif op == "retype":
            out[key] = a.astype(str) if a.dtype.kind != "U" else np.zeros(a.shape)
        elif op == "nan" and a.dtype.kind == "f":
            out[key] = np.full_like(a, np.nan)
        elif op == "add":
            out[draw(st.sampled_from(("extra", "signal_x", "start")))] = np.zeros(3)
        elif op == "values" and a.dtype.kind in "fiu" and a.size:
            flat = a.astype(float).ravel()
            flat[draw(st.integers(0, a.size - 1))] = draw(st.sampled_from((-1.0, 0.0, 1e300, -1e300, np.nan, np.inf)))
            out[key] = flat.reshape(a.shape).astype(a.dtype) if a.dtype.kind == "f" else flat.reshape(a.shape)
        elif op == "scalar":
            out[key] = np.array(draw(st.sampled_from((0, -5, 10**12, 0.5))))
        else:
            out[key] = np.zeros((0,) + a.shape[1:], dtype=a.dtype)
    return out


@fuzz(50)
@given(data=st.data())
def test_saved_run_folders(ws, tmp_path, data):
    folder = tmp_path / "run"
    shutil.rmtree(folder, ignore_errors=True)
    shutil.copytree(ws / "run", folder)
    target = data.draw(st.sampled_from(("timeseries.npz", "timeseries.npz", "metrics.json", "metrics.json")))
    path = folder / target
    if target == "metrics.json" and data.draw(st.booleans()):
        summary = json.loads(path.read_text())
        _set(summary, data.draw(st.sampled_from(_paths(summary))), data.draw(JSON))
        path.write_text(json.dumps(summary, allow_nan=True))
    elif target == "metrics.json":
        path.write_bytes(data.draw(mutated_text(path.read_text())))
    elif data.draw(st.booleans()):
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        path.write_bytes(_npz_bytes(data.draw(mutated_arrays(arrays))))
    else:
        path.write_bytes(data.draw(mutated_bytes(path.read_bytes())))
    run = accepts_or_refuses(hio.load_run, folder)
    if run is not None:  # what the report reads is there, with consistent shapes
        from heli_mj.viz.report import metrics_table

        n = len(run.summary["envs"])
        assert run.arrays["state"].shape == (run.arrays["t"].size, n, 4)
        metrics_table([run.summary])


# ------------------------------------------------------------- tuning checkpoints
@fuzz(30)
@given(data=st.data())
def test_tuning_checkpoints(ws, tmp_path, data):
    from heli_mj.tuning.core import load_config_from_checkpoint, tune

    folder = tmp_path / "tuned"
    shutil.rmtree(folder, ignore_errors=True)
    shutil.copytree(ws / "tuned", folder)
    path = folder / "checkpoint.npz"
    how = data.draw(st.sampled_from(("bytes", "arrays", "arrays", "config", "truncate")))
    if how == "bytes":
        path.write_bytes(data.draw(mutated_bytes(path.read_bytes())))
    elif how == "truncate":
        raw = path.read_bytes()
        path.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
    else:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        if how == "arrays":
            arrays = data.draw(mutated_arrays(arrays))
        else:
            text = str(arrays["config"])
            arrays["config"] = np.array(data.draw(mutated_text(text, 2)).decode("utf-8", "replace"))
        path.write_bytes(_npz_bytes(arrays))
    config = accepts_or_refuses(load_config_from_checkpoint, folder)
    if config is not None and config.iters <= 3:  # a checkpoint that loads resumes (to its end: one more iteration)
        accepts_or_refuses(tune, config, folder, resume=True, progress=False)


# ------------------------------------------------------------- Monte-Carlo chunks
@pytest.fixture(scope="module")
def campaign(ws, tmp_path_factory):
    cfg = mc.CampaignConfig(controller="sta", scenario=str(ws / "tiny.toml"), n=4, spread=0.1, seed=2, chunk=2)
    d = tmp_path_factory.mktemp("chunks")
    return cfg, mc.run_campaign(cfg, checkpoint_dir=d), d


@fuzz(30)
@given(data=st.data())
def test_monte_carlo_chunks(campaign, tmp_path, capsys, data):
    """A damaged chunk is computed again (and said so on stderr): the campaign's results are unchanged."""
    cfg, clean, src = campaign
    d = tmp_path / "chunks"
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(src, d)
    chunk = data.draw(st.sampled_from(sorted(d.glob("chunk_*.npz"))))
    if data.draw(st.booleans()):
        chunk.write_bytes(data.draw(mutated_bytes(chunk.read_bytes())))
    else:
        with np.load(chunk) as z:
            arrays = {k: z[k] for k in z.files}
        chunk.write_bytes(_npz_bytes(data.draw(mutated_arrays(arrays))))
    capsys.readouterr()
    again = accepts_or_refuses(mc.run_campaign, cfg, checkpoint_dir=d)
    assert again is not None, "a damaged chunk must be recomputed, not refuse the campaign"
    for name in ("iae", "tv", "factors", "status", "fail_time"):
        np.testing.assert_array_equal(getattr(again, name), getattr(clean, name))
    err = capsys.readouterr().err
    assert err.count("\n") <= 1 and all(line.startswith("heli-mj: note: ") for line in err.splitlines())


# ------------------------------------------------------------- acceptance specs
SPEC_TEXT = (Path(__file__).resolve().parents[1] / "specs" / "thesis.toml").read_text()


@fuzz(40)
@given(data=st.data())
def test_acceptance_specs(ws, data):
    text = data.draw(st.sampled_from((SPEC_TEXT, (ws / "spec.toml").read_text())))
    path = ws / f"spec_fuzz{next(_counter)}.toml"  # beside tiny.toml, which the small spec names
    path.write_bytes(data.draw(mutated_text(text, 3)))
    accepts_or_refuses(load_spec, path)


@fuzz(40)
@given(data=st.data())
def test_acceptance_spec_values(ws, data):
    import tomllib

    table = tomllib.loads(SPEC_TEXT)
    for _ in range(data.draw(st.integers(1, 2))):
        path = data.draw(st.sampled_from(_paths(table) + [("gains",), ("case", 0, "plants"), ("case", 3, "gains")]))
        _set(table, path, data.draw(st.one_of(WEIRD, st.lists(WEIRD, max_size=2))), delete=data.draw(st.booleans()))
    accepts_or_refuses(load_spec, table)


# ------------------------------------------------------------- the command line
def run_cli(argv: list[str]) -> tuple[int, str]:
    """``heli-mj ARGV`` in this process: (exit code, stderr)."""
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse: --help, or a usage error
            code = exc.code if isinstance(exc.code, int) else 2
    return code, err.getvalue()


def assert_contract(argv, code: int, err: str) -> None:
    event(f"{argv[0]}: exit {code}")
    assert code in (0, 1, 2), f"heli-mj {' '.join(map(str, argv))}: exit {code}\n{err}"
    assert "Traceback" not in err, err
    if code == 2:  # one error line (after any "heli-mj: note: …" said before the input was found bad)
        lines = [ln for ln in err.splitlines() if not ln.startswith("heli-mj: note: ")]
        assert len(lines) == 1 and lines[0].startswith("heli-mj: error: "), f"{argv}: {err!r}"
        assert err.endswith(lines[0] + "\n"), f"{argv}: {err!r}"


def _scenarios(ws):
    return st.sampled_from(
        [
            *[ws / "tiny.toml"] * 6,
            *[ws / "tiny_thrust.toml"] * 3,
            ws / "notutf8.toml",
            ws / "adir",
            ws / "missing.toml",
            ws / "afile" / "x.toml",
            "nonexistent_preset",
            "",
        ]
    )


def _targets(ws, folder: bool):
    """Output targets: fresh (also with missing parents), an existing folder or file, a path under a regular file
    (unwritable even for root)."""

    def existing_dir() -> Path:
        path = fresh(ws / "out", "e")
        path.mkdir(parents=True)
        return path

    return st.sampled_from(("fresh", "fresh_nested", "existing_dir", "afile", "under_file")).map(
        lambda k: {
            "fresh": lambda: fresh(ws / "out", "o") if folder else fresh(ws, "o").with_suffix(".rrd"),
            "fresh_nested": lambda: fresh(ws / "out", "p") / "deeper" / ("d" if folder else "x.rrd"),
            "existing_dir": existing_dir,
            "afile": lambda: ws / "afile",
            "under_file": lambda: ws / "afile" / "sub",
        }[k]()
    )


def _gains(ws):
    return st.sampled_from(
        [*(ws / f"gains_{n}.json" for n in controllers.NAMES), ws / "gains_notutf8.json", ws / "adir", ws / "nope.json"]
    )


PLANT_ARG = st.sampled_from(("thrust", "ideal", "analytic", "analytic-thrust") * 2 + ("mars",))
CONTROLLER_ARG = st.sampled_from(controllers.NAMES * 2 + ("nope", "missing.py:Cls", "os:path", ""))


@st.composite
def options(draw, table: dict) -> list:
    """A subset of ``table``'s options, each with a value drawn from its strategy (None: a flag)."""
    argv = []
    for flag in sorted(table):
        if draw(st.integers(0, 2)) == 0:  # each option in one example of three
            value = table[flag]
            argv += [flag] if value is None else [flag, draw(value)]
    return argv


def _number(*good):
    """Mostly one of ``good``, else a bad number (0, negative, NaN, inf, not a number)."""
    return st.sampled_from(good * 4 + ("0", "-1", "nan", "inf", "1e999", "x", ""))


@fuzz(40)
@given(data=st.data())
def test_cli_run_and_compare(ws, data):
    cmd = data.draw(st.sampled_from(("run", "compare")))
    table = {
        "--plant": PLANT_ARG,
        "--gains": _gains(ws),
        "--out": _targets(ws, folder=True),
        "--json": None,
        "--controller": CONTROLLER_ARG if cmd == "run" else st.sampled_from(("smc,sta", "fsmc", ",", "smc,nope")),
    }
    argv = [cmd, "--scenario", data.draw(_scenarios(ws)), *data.draw(options(table))]
    code, err = run_cli(argv)
    assert_contract(argv, code, err)


@fuzz(25)
@given(data=st.data())
def test_cli_run_recording_targets(ws, data):
    argv = ["run", "--scenario", ws / "tiny.toml", "--controller", "smc", "--rrd", data.draw(_targets(ws, False))]
    code, err = run_cli(argv)
    assert_contract(argv, code, err)


@fuzz(30)
@given(data=st.data())
def test_cli_montecarlo(ws, data):
    table = {
        "--n": _number("1", "3", "2000000000", "99999999999999999999"),
        "--spread": _number("0", "0.1", "0.99", "1.5", "-0.1"),
        "--seed": _number("0", "7", "-3", "99999999999999999999999"),
        "--chunk": _number("1", "2", "1000000000"),
        "--plant": PLANT_ARG,
        "--controller": CONTROLLER_ARG,
        "--gains": _gains(ws),
        "--threads": _number("1", "2", "0"),
        "--dask": st.sampled_from(("tcp://::::x", "garbage address", "tcp://host", "foo://a:1", "tcp://127.0.0.1:1")),
        "--out": _targets(ws, folder=True),
        "--json": None,
    }
    argv = ["montecarlo", "--scenario", data.draw(_scenarios(ws)), *data.draw(options(table))]
    if "--n" not in argv:  # not the default 1000 plants
        argv += ["--n", "3"]
    code, err = run_cli(argv)
    assert_contract(argv, code, err)


@fuzz(25)
@given(data=st.data())
def test_cli_tune(ws, data):
    table = {
        "--particles": _number("2", "3", "1"),
        "--iters": _number("1", "2"),
        "--bounds": st.sampled_from(("0,10", "1:2,3:4", "10,0", "nan,inf", "a,b", "0:1", "-1,5")),
        "--seed": st.sampled_from(("0", "3", "x", "-3", "4294967296")),
        "--objective": st.sampled_from(("iae", "ise", "itae", "mse")),
        "--chatter-weight": st.sampled_from(("0", "0.01", "-1", "nan", "inf", "x")),
        "--optimizer": st.sampled_from(("pso", "de", "ga")),
        "--checkpoint-every": _number("1", "2"),
        "--plant": st.sampled_from(("analytic", "analytic-thrust", "mars")),
        "--controller": st.sampled_from(("sta", "smc", "pid", "nope")),
        "--out": _targets(ws, folder=True),
        "--resume": st.sampled_from((ws / "tuned", ws / "adir", ws / "afile", ws / "missing")),
        "--json": None,
        "--dask": st.sampled_from(("tcp://::::x", "garbage", "tcp://127.0.0.1:1")),
    }
    argv = ["tune", "--quiet", "--scenario", data.draw(_scenarios(ws)), *data.draw(options(table))]
    if "--resume" in argv:  # a resumed run continues the shared checkpoint: give it a copy
        i = argv.index("--resume") + 1
        if argv[i] == ws / "tuned":
            argv[i] = fresh(ws / "out", "resume")
            shutil.copytree(ws / "tuned", argv[i])
    if "--particles" not in argv or "--iters" not in argv:
        argv += ["--particles", "2", "--iters", "1"]
    code, err = run_cli(argv)
    assert_contract(argv, code, err)


@fuzz(25)
@given(data=st.data())
def test_cli_check(ws, data):
    spec = data.draw(st.sampled_from((ws / "spec.toml",) * 4 + (ws / "afile", ws / "adir", ws / "nope.toml", "specs")))
    table = {
        "--controller": st.sampled_from(("sta", "smc", "nope")),
        "--gains": _gains(ws),
        "--junit": _targets(ws, folder=False),
        "--summary": _targets(ws, folder=False),
        "--quiet": None,
    }
    argv = ["check", spec, *data.draw(options(table))]
    code, err = run_cli(argv)
    assert_contract(argv, code, err)


@fuzz(15)
@given(data=st.data())
def test_cli_report(ws, data):
    results = data.draw(st.sampled_from((ws / "adir", ws / "afile", ws / "missing", ws / "tuned", ws / "run")))
    bad_out = (ws / "afile", ws / "afile" / "sub", ws / "afile" / "a" / "b")
    if results in (ws / "run", ws / "tuned"):  # writing figures is slow: mostly targets that must be refused
        out = data.draw(st.sampled_from((*bad_out, *bad_out, "fresh")))
    else:
        out = data.draw(st.sampled_from((*bad_out, None, "fresh")))
    argv = ["report", results] + ([] if out is None else ["--out", fresh(ws / "out", "r") if out == "fresh" else out])
    code, err = run_cli(argv)
    assert_contract(argv, code, err)


@fuzz(15)
@given(data=st.data())
def test_cli_validate_and_render(ws, data):
    if data.draw(st.booleans()):
        argv = ["validate", "--duration", data.draw(_number("1e300", "1e30")), "--mjcf", ws / "afile"]
        if data.draw(st.booleans()):
            argv = argv[:3]
    else:
        out = data.draw(st.sampled_from((ws / "adir", ws / "afile" / "v.mp4", ws / "nodir" / "v.mp4")))
        argv = ["render", "--scenario", ws / "tiny.toml", "--out", out, "--fps", data.draw(_number("30", "1"))]
    code, err = run_cli(argv)
    assert_contract(argv, code, err)


def test_fuzz_helpers_mutate():
    """The mutation strategies change their input (else the tests above would test nothing)."""
    text = PRESET_TEXTS["step"]
    changed = []

    @fuzz(20)
    @given(data=st.data())
    def collect(data):
        changed.append(data.draw(mutated_text(text)) != text.encode())

    collect()
    assert sum(changed) >= 15
    assert len(FIS_FILES) >= 6 and all(p.is_file() for p in FIS_FILES)
    table = {"case": [{"name": "a", "expect": {"x": 1}}]}
    assert ("case", 0, "expect", "x") in _paths(table)
    _set(table, ("case", 0, "name"), 5)
    assert table["case"][0]["name"] == 5


# ----------------------------------------------------------- users' controllers that misbehave
USER_BEHAVIOURS = {
    "import_raises": ("raise ValueError('at import')", "", ""),
    "init_raises": ("", "raise KeyError('in init')", ""),
    "tick_raises": ("", "", "if t > {at}: raise RuntimeError('in tick')"),
    "nan": ("", "", "if t > {at}: out[{env}] = float('nan')"),
    "inf": ("", "", "if t > {at}: out[:] = float('inf')"),
    "exits": ("", "", "if t > {at}: sys.exit({code})"),
    "prints": ("print('at import')", "print('in init')", "print('tick', t)"),
    "fine": ("", "", ""),
}


def user_controller(kind: str, at: float, env: int, code: int) -> str:
    top, init, tick = (s.format(at=at, env=env, code=code) for s in USER_BEHAVIOURS[kind])
    lines = ["import sys", "", "from heli_mj.controllers.linear import PID", "", top, "", "", "class Mine(PID):",
             "    name = 'mine'", "", "    def __init__(self, *a, **k):", "        super().__init__(*a, **k)",
             f"        {init}", "", "    def compute_into(self, t, q, q_dot, q_d, q_d_dot, q_d_ddot, out):",
             "        super().compute_into(t, q, q_dot, q_d, q_d_dot, q_d_ddot, out)", f"        {tick}"]  # fmt: skip
    return "\n".join(line for line in lines if line.strip() or not line) + "\n"


@fuzz(25)
@given(kind=st.sampled_from(sorted(USER_BEHAVIOURS)), at=st.sampled_from((-1.0, 0.0, 0.004, 0.03)),
       env=st.integers(0, 1), code=st.sampled_from((0, 1, 2, 3, None)),
       cmd=st.sampled_from(("run", "run-json", "montecarlo", "tune")))  # fmt: skip
def test_cli_user_controllers_that_raise_return_nan_exit_or_print(ws, kind, at, env, code, cmd):
    """Whatever a user's controller does, the contract holds: exit 0, 1 or 2 (one line), never 3, never a
    traceback, never the controller's own exit code for a half-finished run, and --json stays parseable."""
    path = fresh(ws / "out", "user").with_suffix(".py")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(user_controller(kind, at, env, code))
    spec = f"{path}:Mine"
    argv = {
        "run": ["run", "--controller", spec, "--scenario", ws / "tiny.toml"],
        "run-json": ["run", "--controller", spec, "--scenario", ws / "tiny.toml", "--json"],
        "montecarlo": ["montecarlo", "--controller", spec, "--scenario", ws / "tiny.toml", "--n", "2"],
        "tune": ["tune", "--controller", spec, "--scenario", ws / "tiny.toml", "--particles", "2", "--iters", "1",
                 "--quiet", "--bounds", "0,10"],  # fmt: skip
    }[cmd]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            got = main([str(a) for a in argv])
        except SystemExit as exc:
            got = exc.code if isinstance(exc.code, int) else 2
    assert_contract(argv, got, err.getvalue())
    if kind in ("import_raises", "init_raises", "tick_raises", "exits"):  # every tick of tiny.toml is < 0.05 s
        assert got == 2, (kind, at, err.getvalue())
    if cmd == "run-json" and got == 0:
        json.loads(out.getvalue())  # the user's prints went to stderr


# ----------------------------------------------------------- sizes beyond any machine, everywhere
HUGE = ("1000000000000", "99999999999999999999", "1e12", "4294967296")


@fuzz(30)
@given(data=st.data())
def test_huge_sizes_are_refused_at_once_everywhere(ws, data):
    """Counts and durations far beyond memory, through every door that takes one: options, scenario fields,
    a check spec's campaign. One line, at once (a hang is caught by the bound), never an allocation attempt."""
    from helpers import within

    huge = data.draw(st.sampled_from(HUGE))
    door = data.draw(st.sampled_from(("montecarlo", "tune-particles", "tune-robust", "excite", "check", "scenario")))
    if door == "montecarlo":
        argv = ["montecarlo", "--scenario", ws / "tiny.toml", "--n", huge, "--chunk", data.draw(st.sampled_from(
            ("1", "250", huge)))]  # fmt: skip
    elif door == "tune-particles":
        argv = ["tune", "--scenario", ws / "tiny.toml", "--particles", huge, "--iters", "1", "--quiet"]
    elif door == "tune-robust":
        argv = ["tune", "--scenario", ws / "tiny.toml", "--robust", f"{huge},0.2", "--particles", "2", "--iters", "1",
                "--quiet"]  # fmt: skip
    elif door == "excite":
        argv = ["excite", "--duration", huge, "--out", fresh(ws / "out", "exc").with_suffix(".csv")]
    elif door == "check":
        spec = fresh(ws / "out", "spec").with_suffix(".toml")
        spec.parent.mkdir(parents=True, exist_ok=True)
        spec.write_text(f'controller = "sta"\n[[case]]\nname = "a"\nscenario = "{ws / "tiny.toml"}"\n'
                        f'[case.montecarlo]\nn = {huge}\nspread = 0.1\n[case.expect]\ndiverged = "== 0"\n')  # fmt: skip
        argv = ["check", spec, "--quiet"]
    else:
        path = write_scenario(ws / "out", fresh(ws / "out", "big").name, base="step", plant="analytic",
                              duration=float(huge))  # fmt: skip
        argv = ["run", "--scenario", path, "--controller", "smc"]
    code, err = within(120, run_cli, argv)
    assert_contract(argv, code, err)
    assert code == 2, (argv, err)


# ----------------------------------------------------------- export and the exported C
@pytest.fixture(scope="module")
def c_dirs(ws, tmp_path_factory):
    """Folders for ``--controller c:DIR``: an export, and one of each way a folder of C can be wrong."""
    from heli_mj.apps import export as ex

    d = tmp_path_factory.mktemp("cdirs")
    ex.export("pid", d / "good")
    ex.export("smc", d / "smc")
    (d / "empty").mkdir()
    for name in ("header_only", "old", "mixed", "broken", "not_utf8", "no_limits"):
        shutil.copytree(d / "good", d / name)
    (d / "header_only" / "heli_ctrl.c").unlink()
    header = d / "old" / "heli_ctrl.h"  # an older heli-mj's export: no interface version
    header.write_text(re.sub(r"^#define HELI_CTRL_ABI .*\n", "", header.read_text(), flags=re.M))
    shutil.copy(d / "smc" / "heli_ctrl.h", d / "mixed" / "heli_ctrl.h")
    with open(d / "broken" / "heli_ctrl.c", "a") as fh:
        fh.write("\nint broken(void) { return }\n")
    with open(d / "not_utf8" / "heli_ctrl.c", "ab") as fh:
        fh.write(b"\n/* caf\xe9 */\n")
    source = d / "no_limits" / "heli_ctrl.c"
    source.write_text(re.sub(r"^void heli_ctrl_limits\(.*?\}\n", "", source.read_text(), flags=re.M | re.S))
    (d / "afile").write_text("not a folder\n")
    (d / "failing_cc").write_text("#!/bin/sh\necho 'cc: error: no such target' >&2\nexit 1\n")
    (d / "failing_cc").chmod(0o755)
    return d


CC_VALUES = (None, None, None, "", "   ", 'gcc "-O2', "gcc '", "cc \\", "no-such-cc", "false", "true",
             "cc -Werror=no-such-warning", "failing_cc", "cc -x c++")  # fmt: skip
C_DIRS = ("good", "good", "smc", "missing", "empty", "header_only", "old", "mixed", "broken", "not_utf8", "no_limits",
          "afile")  # fmt: skip


def _snapshot(path: Path) -> dict | None:
    """Every file under ``path`` with its bytes (None: no such folder)."""
    if not path.is_dir():
        return None
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def _staged_beside(target: Path) -> list[str]:
    """Folders a result-folder writer staged beside ``target`` and left (``.NAME.<pid>.….tmp`` / ``.old``)."""
    if not target.parent.is_dir():
        return []
    return [n for n in os.listdir(target.parent) if n.startswith(f".{target.name}.") and n.endswith((".tmp", ".old"))]


@pytest.fixture(scope="module")
def own_cache(tmp_path_factory):
    """A cache of this module's own (``$HELI_MJ_CACHE``): another test process building in the user's cache at the
    same moment has a ``.build.`` folder there that is not this test's litter."""
    return tmp_path_factory.mktemp("cache")


@fuzz(40)
@given(data=st.data())
def test_cli_export_and_exported_c(ws, c_dirs, own_cache, tmp_path_factory, data):
    """``export`` with drawn arguments and ``--out`` folders (new, an earlier export, someone else's files, a file),
    and ``run --controller c:DIR`` with drawn folders of C and drawn ``$CC``: exit 0, 1 or 2 with one line, no
    traceback, and no litter: nothing in the working folder, nothing staged left beside the target, a refused
    folder untouched."""
    from heli_mj.apps import export as ex

    cwd = tmp_path_factory.mktemp("cwd")
    if data.draw(st.booleans()):  # export
        kind = data.draw(st.sampled_from(("fresh", "fresh", "earlier", "foreign", "empty", "afile", "under_file")))
        out = fresh(ws / "out", "x")
        if kind == "earlier":
            shutil.copytree(c_dirs / "smc", out)
        elif kind == "foreign":
            out.mkdir(parents=True)
            (out / "main.c").write_text("int main(void) { return 0; }\n")
            (out / "heli_ctrl.h").write_text("/* mine */\n")
        elif kind == "empty":
            out.mkdir(parents=True)
        elif kind in ("afile", "under_file"):
            out = ws / "afile" if kind == "afile" else ws / "afile" / "sub"
        controller = data.draw(st.sampled_from((*controllers.NAMES, "pid", "pid", "nope", "", "mine.py:X",
                                                f"c:{c_dirs / 'good'}")))  # fmt: skip
        own = ws / f"gains_{controller}.json"
        table = {  # mostly good values: what follows a good argument gets its turn
            "--gains": st.sampled_from((own,) * 6) | _gains(ws) if own.is_file() else _gains(ws),
            "--fis": st.sampled_from((*map(str, FIS_FILES[:3]), f"{FIS_FILES[0]},{FIS_FILES[1]}", "a,b,c", ",",
                                      str(ws / "afile"), str(ws / "missing.fis"))),  # fmt: skip
            "--fis-mode": st.sampled_from(("default", "matlab") * 3 + ("exact", "")),
            "--scenario": _scenarios(ws),
            "--mjcf": st.sampled_from((str(default_mjcf()),) * 4 + (str(ws / "afile"), str(ws / "missing.xml"),
                                                                    str(ws / "adir"))),  # fmt: skip
            "--controller-model": st.sampled_from(("plant", "shipped") * 3 + ("other",)),
        }
        argv = ["export", "--controller", controller, "--out", out, *data.draw(options(table))]
        env = {}
    else:  # the exported C in heli-mj's loop
        argv = ["run", "--controller", f"c:{c_dirs / data.draw(st.sampled_from(C_DIRS))}", "--scenario",
                ws / "tiny.toml"]  # fmt: skip
        cc = data.draw(st.sampled_from(CC_VALUES))
        env = {} if cc is None else {"CC": str(c_dirs / cc) if cc == "failing_cc" else cc}
        out, kind = None, None
    before = _snapshot(out) if out is not None else None
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(cwd)
        mp.delenv("CC", raising=False)
        mp.setenv("HELI_MJ_CACHE", str(own_cache))
        for key, value in env.items():
            mp.setenv(key, value)
        code, err = run_cli(argv)
    assert_contract(argv, code, err)
    event(f"{argv[0]} {kind or env.get('CC', 'cc')}: exit {code}")
    assert os.listdir(cwd) == [], os.listdir(cwd)
    if out is not None:
        assert _staged_beside(out) == []
        if code != 0:
            assert _snapshot(out) == before  # refused: as it was
        else:
            assert sorted(os.listdir(out)) == sorted(ex.FILES) and kind != "foreign"
    cache = own_cache / "c"
    assert not cache.is_dir() or not [n for n in os.listdir(cache) if n.startswith(".build.")]


# ----------------------------------------------------------- the rig link, the emulator and hil
NOBODY = "udp://127.0.0.1:9"  # a valid rig URL (the discard port: no rig answers there)


def _bad_urls(server: bool):
    """URLs no rig or emulator can be reached by: each is refused, whatever else the draw holds."""
    word = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), min_size=1, max_size=8)
    name = st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=6)
    host = st.sampled_from(["127.0.0.1", "localhost", "[::1]", "h"])
    bad_port = st.one_of(st.integers(65536, 10**30).map(str), st.integers(-(10**6), -1).map(str),
                         word.filter(lambda w: not (w.isascii() and w.isdigit())),
                         *([] if server else [st.just("0"), st.just("00")]))  # fmt: skip
    option = st.tuples(name, word).map(lambda kv: f"{kv[0]}={kv[1]}")
    return st.one_of(
        st.builds(lambda h, p: f"udp://{h}:{p}", host, bad_port),
        st.builds(lambda h, o: f"udp://{h}:5000?{o}", host, option),  # udp:// takes no options
        st.builds(lambda w: f"udp://[{w}:5000", word),  # an unclosed IPv6 bracket
        st.builds(lambda n, w: f"serial:///dev/ttyX?{n}x={w}", name, word),  # an option serial:// does not take
        st.builds(lambda b: f"serial:///dev/ttyX?baud={b}", st.one_of(word, st.floats().map(repr))
                  .filter(lambda b: not (b.isascii() and b.isdigit()))),  # fmt: skip
        st.builds(lambda n, w: f"quanser://aero/0?{n}x={w}", name, word),
        st.builds(lambda s, w: f"{s}://{w}", st.sampled_from(["tcp", "http", "", "udp6", "UDP"]), word),
        word.filter(lambda w: "://" not in w),
    )


_BAD_NUMBERS = st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e309", "", "x", "0x10", "1,5"]),
                         st.floats(max_value=0.0).map(repr), st.integers(max_value=0).map(str))  # fmt: skip
_BAD_CPUS = st.one_of(st.integers(max_value=-1), st.integers(min_value=4096)).map(str) | st.sampled_from(
    ["x", "1.5", "", "0x1"])  # fmt: skip
_BAD_SEEDS = st.one_of(st.integers(max_value=-1), st.integers(min_value=2**32)).map(str) | st.sampled_from(
    ["x", "2.5", "", "1e3"])  # fmt: skip


def _rig_argv(data, ws) -> list[str]:
    """``hil`` or ``emulate`` with exactly one bad input drawn (a URL, a CPU, a duration, a seed, counts), the
    rest valid and short: a bad value let through runs 0.05 s (emulate) or fails to connect (hil), and fails the
    test. Values are given as ``--option=VALUE`` (a drawn ``-1`` is the option's value, not an option)."""
    cmd = data.draw(st.sampled_from(["hil", "emulate"]))
    bad = data.draw(st.sampled_from(["url", "duration", "cpu" if cmd == "hil" else "seed"]
                                    + (["counts"] if cmd == "emulate" else ["connect-timeout"])))  # fmt: skip
    valid = NOBODY if cmd == "hil" else "udp://127.0.0.1:0"
    url = data.draw(_bad_urls(server=cmd == "emulate")) if bad == "url" else valid
    argv = [cmd, f"{'--connect' if cmd == 'hil' else '--listen'}={url}", f"--scenario={ws / 'tiny.toml'}",
            f"--duration={data.draw(_BAD_NUMBERS) if bad == 'duration' else '0.05'}", "--no-realtime"]  # fmt: skip
    if cmd == "hil":
        argv.append(f"--connect-timeout={data.draw(_BAD_NUMBERS) if bad == 'connect-timeout' else '0.2'}")
        if bad == "cpu":
            argv.append(f"--cpu={data.draw(_BAD_CPUS)}")
    else:
        argv.append("--watchdog=0")
        if bad == "seed":
            argv.append(f"--seed={data.draw(_BAD_SEEDS)}")
        if bad == "counts":
            argv.append(f"--counts={data.draw(st.sampled_from(['2.5', '-1', '1,2,3', 'x', '2880,', ',', '1e3']))}")
    event(f"rig: {cmd} bad {bad}")
    return argv


@fuzz(60)
@given(data=st.data())
def test_rig_urls_and_configs_from_python_are_accepted_or_one_line(data):
    """open_rig, EmulatorConfig and HilConfig: any URL and any field value of any type is taken or refused
    with a HeliMjError of one line, never a raw ValueError/TypeError/OverflowError; an accepted rig URL has a
    port a rig can answer on."""
    from heli_mj.rig import link as rigio
    from heli_mj.rig.emulate import EmulatorConfig
    from heli_mj.rig.hil import HilConfig

    anything = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(), st.text(max_size=6),
                         st.tuples(st.integers(-3, 5000), st.floats(0, 5000)), st.lists(st.integers(0, 9), max_size=3))
    url = data.draw(st.one_of(_bad_urls(server=False), _bad_urls(server=True), st.just(NOBODY), anything))
    rig = accepts_or_refuses(rigio.open_rig, url)
    if rig is not None and isinstance(rig, rigio.FrameRig):
        assert 1 <= int(str(url).rsplit(":", 1)[1]) <= 65535
    field = data.draw(st.sampled_from(["latency", "jitter", "loss", "seed", "watchdog", "duration", "lockstep",
                                       "counts", "realtime", "listen"]))  # fmt: skip
    accepts_or_refuses(EmulatorConfig, **{"listen": "udp://127.0.0.1:0", field: data.draw(anything)})
    field = data.draw(st.sampled_from(["link_timeout", "connect_timeout", "realtime", "priority", "cpu",
                                       "estimator"]))  # fmt: skip
    accepts_or_refuses(HilConfig, **{field: data.draw(anything)})


@fuzz(40)
@given(data=st.data())
def test_cli_rig_bad_input_is_exit_2_and_one_line(ws, data):
    """``hil`` and ``emulate`` with a bad URL, option, CPU, duration, seed or counts: exit 2, one line, no
    traceback, before any connection (in this process, bounded: a hang fails)."""
    from helpers import within

    argv = _rig_argv(data, ws)
    err = io.StringIO()

    def call():
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                return main(argv)
            except SystemExit as exc:
                return exc.code if isinstance(exc.code, int) else 2

    got = within(60, call)
    assert_contract(argv, got, err.getvalue())
    assert got == 2, (argv, err.getvalue())


@fuzz(6)
@given(data=st.data())
def test_cli_rig_bad_input_in_a_child_leaves_nothing_and_never_hangs(ws, tmp_path_factory, data):
    """The same in a child process (a subprocess timeout bounds it: a hang is a failure), run in an empty folder,
    which stays empty."""
    import subprocess
    import sys

    argv = _rig_argv(data, ws)
    here = tmp_path_factory.mktemp("rigcwd")
    out = subprocess.run([sys.executable, "-m", "heli_mj.cli", *argv], capture_output=True, text=True, cwd=here,
                         timeout=60, env={**os.environ, "PYTHONPATH": str(HERE.parent)})  # fmt: skip
    assert_contract(argv, out.returncode, out.stderr)
    assert out.returncode == 2 and out.stdout == "" and list(here.iterdir()) == [], (argv, out.stderr)


# ------------------------------------------------------------------ log manifests
MANIFEST_BASE = """name = "fuzzed session"
range = [0.0, 0.5]
[signals]
t = { file = "s.csv", column = "t" }
Vp = { file = "s.csv", column = "Vp", clip = 24.0 }
Vy = { file = "s.csv", column = "Vy" }
theta = { file = "s.csv", column = "theta" }
phi = { file = "s.csv", column = "phi" }
theta_dot = { file = "s.csv", column = "theta_dot" }
phi_dot = { file = "s.csv", column = "phi_dot" }
theta_ref = { file = "s.csv", column = "theta_ref" }
phi_ref = { file = "s.csv", column = "phi_ref" }
[sensors]
encoder_counts = [2048, 4096]
filter = { kind = "lowpass2", omega = 50.0, zeta = 0.8 }
"""
MANIFEST_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70), st.booleans(),
    st.text(max_size=8), st.lists(st.floats(allow_nan=True), max_size=3), st.just({}),
    st.just({"kind": "lowpass2", "omega": 1e300, "zeta": 0.8}), st.just({"file": "s.csv", "row": 2}),
)  # fmt: skip


def _manifest_csv(folder: Path) -> None:
    t = np.arange(400) * 0.002
    cols = {"t": t, "Vp": 5 * np.sin(t), "Vy": 3 * np.cos(t), "theta": 0.1 * np.sin(t), "phi": 0.2 * t,
            "theta_dot": 0.1 * np.cos(t), "phi_dot": 0.2 + 0 * t, "theta_ref": 0 * t, "phi_ref": 0 * t}  # fmt: skip
    np.savetxt(folder / "s.csv", np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols),
               comments="")  # fmt: skip


@fuzz(50)
@given(data=st.data())
def test_log_manifests_are_read_or_refused_in_one_line(tmp_path_factory, data):
    """Mutated manifest text, or one field of a closed-loop manifest set to a drawn value (or removed): read,
    fitted on (one iteration), predicted open and closed loop, or one line of the project's errors."""
    import tomllib

    from heli_mj.sysid.closed_loop import check_closed_loop_log
    from heli_mj.sysid.manifest import read_manifest
    from heli_mj.sysid.predict import predict

    folder = tmp_path_factory.mktemp("manifest")
    _manifest_csv(folder)
    if data.draw(st.booleans()):
        text = data.draw(mutated_text(MANIFEST_BASE)).decode("utf-8", "replace")
    else:
        doc = tomllib.loads(MANIFEST_BASE)
        path = data.draw(st.sampled_from(_paths(doc)))
        _set(doc, path, data.draw(MANIFEST_VALUES), delete=data.draw(st.booleans()))
        text = _toml(doc)
    (folder / "log.toml").write_text(text, encoding="utf-8")
    lg = accepts_or_refuses(read_manifest, folder / "log.toml")
    if lg is None:
        return
    accepts_or_refuses(predict, [lg], window=0.1)
    accepts_or_refuses(check_closed_loop_log, lg)


def _toml(doc: dict) -> str:
    """A manifest dict as TOML (inline tables for the signals; enough for the manifest's shapes)."""
    def value(v) -> str:
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if v != v else ("inf" if v == float("inf") else "-inf" if v == float("-inf") else repr(v))
        return json.dumps(v) if isinstance(v, str) else str(v)

    top = [f"{k} = {value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    tables = [f"[{k}]\n" + "\n".join(f"{kk} = {value(vv)}" for kk, vv in v.items()) for k, v in doc.items()
              if isinstance(v, dict)]  # fmt: skip
    return "\n".join(top + tables) + "\n"
