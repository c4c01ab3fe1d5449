"""A small vectorised fuzzy inference engine (Mamdani and Sugeno).

Membership functions: ``trimf``, ``trapmf``, ``gaussmf`` (MATLAB's names and
parameter orders), and for Sugeno outputs ``constant`` and ``linear``.
Mamdani systems use min/prod for AND and implication, max/probor for OR, max/sum
aggregation, and ``centroid``, ``bisector``, ``mom``, ``som`` or ``lom``
defuzzification over a sampled output universe; Sugeno systems use the weighted
average (``wtaver``) or weighted sum (``wtsum``) of the rule outputs.

Everything is evaluated on arrays of samples at once (no Python loop per
sample). Inputs outside a variable's range are clipped to it, as scikit-fuzzy's
``ControlSystemSimulation`` does. When no rule fires, the output is the middle
of its range (MATLAB's convention).

Systems are data: :func:`load` / :func:`save` read and write JSON (this
project's format) and MATLAB's text ``.fis`` format (``[System]``,
``[Input1]``, ``[Output1]``, ``[Rules]``).
"""

from __future__ import annotations

import functools
import json
import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from heli_mj.errors import FuzzyError, MissingFileError

_MF_PARAMS = {"trimf": 3, "trapmf": 4, "gaussmf": 2, "constant": 1}
DEFUZZ_MAMDANI = ("centroid", "bisector", "mom", "som", "lom")
DEFUZZ_SUGENO = ("wtaver", "wtsum")


@dataclass(frozen=True)
class MF:
    """A membership function.

    Attributes:
      name: linguistic label, e.g. ``"NB"``.
      kind: ``trimf`` [a b c], ``trapmf`` [a b c d], ``gaussmf`` [sigma c];
        Sugeno outputs: ``constant`` [c] or ``linear`` [a1 … an c].
      params: the parameters in MATLAB's order.
    """

    name: str
    kind: str
    params: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", tuple(float(p) for p in self.params))
        p = self.params
        if self.kind not in _MF_PARAMS and self.kind != "linear":
            raise FuzzyError(
                f"membership function {self.name!r}: unknown type {self.kind!r}; "
                f"allowed: {', '.join([*_MF_PARAMS, 'linear'])}"
            )
        if self.kind in _MF_PARAMS and len(p) != _MF_PARAMS[self.kind]:
            raise FuzzyError(
                f"membership function {self.name!r}: {self.kind} takes {_MF_PARAMS[self.kind]} parameters, got {len(p)}"
            )
        if not all(np.isfinite(p)):
            raise FuzzyError(f"membership function {self.name!r}: parameters must be finite, got {p}")
        if self.kind in ("trimf", "trapmf") and any(a > b for a, b in zip(p, p[1:])):
            raise FuzzyError(
                f"membership function {self.name!r}: {self.kind} parameters must be non-decreasing, got {p}"
            )
        if self.kind == "gaussmf" and p[0] <= 0:
            raise FuzzyError(f"membership function {self.name!r}: gaussmf sigma must be > 0, got {p[0]}")

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Membership grades of ``x`` (any shape)."""
        x = np.asarray(x, dtype=float)
        p = self.params
        if self.kind == "trimf":
            return _trap(x, p[0], p[1], p[1], p[2])
        if self.kind == "trapmf":
            return _trap(x, *p)
        if self.kind == "gaussmf":
            return np.exp(-((x - p[1]) ** 2) / (2.0 * p[0] ** 2))
        raise FuzzyError(f"membership function {self.name!r} ({self.kind}) is a Sugeno output, not a fuzzy set")


def _trap(x: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    """Trapezoid with feet a, d and shoulders b, c (a vertical side where a == b or c == d)."""
    y = np.zeros_like(x)
    y[(x >= b) & (x <= c)] = 1.0
    if a < b:
        m = (x > a) & (x < b)
        y[m] = (x[m] - a) / (b - a)
    if c < d:
        m = (x > c) & (x < d)
        y[m] = (d - x[m]) / (d - c)
    return y


@dataclass(frozen=True)
class Variable:
    """A linguistic variable.

    Attributes:
      name: its name.
      range: ``(lo, hi)``, the universe of discourse.
      mfs: its membership functions (or Sugeno output functions).
    """

    name: str
    range: tuple[float, float]
    mfs: tuple[MF, ...]

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.range)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise FuzzyError(f"variable {self.name!r}: range must be finite with lo < hi, got {self.range}")
        object.__setattr__(self, "range", (lo, hi))
        object.__setattr__(self, "mfs", tuple(self.mfs))
        if not self.mfs:
            raise FuzzyError(f"variable {self.name!r} has no membership functions")


@dataclass(frozen=True)
class Rule:
    """``IF in1 is A AND/OR in2 is B … THEN out1 is C …`` (MATLAB's index form).

    Attributes:
      antecedent: per input, the 1-based MF index, its negative for NOT, 0 for none.
      consequent: per output, the 1-based MF index (negative: NOT), 0 for none.
      weight: rule weight in [0, 1].
      connection: ``"and"`` or ``"or"``.
    """

    antecedent: tuple[int, ...]
    consequent: tuple[int, ...]
    weight: float = 1.0
    connection: str = "and"

    def __post_init__(self) -> None:
        object.__setattr__(self, "antecedent", tuple(int(i) for i in self.antecedent))
        object.__setattr__(self, "consequent", tuple(int(i) for i in self.consequent))
        if not 0.0 <= float(self.weight) <= 1.0:
            raise FuzzyError(f"rule weight must be in [0, 1], got {self.weight}")
        if self.connection not in ("and", "or"):
            raise FuzzyError(f"rule connection must be 'and' or 'or', got {self.connection!r}")


@dataclass(frozen=True)
class FuzzySystem:
    """A fuzzy inference system.

    Attributes:
      name: its name.
      type: ``"mamdani"`` or ``"sugeno"``.
      inputs, outputs: the variables.
      rules: the rule base.
      and_method: ``"min"`` or ``"prod"``; or_method: ``"max"`` or ``"probor"``.
      imp_method: ``"min"`` or ``"prod"``; agg_method: ``"max"``, ``"sum"`` or ``"probor"``.
      defuzz_method: Mamdani ``centroid|bisector|mom|som|lom``; Sugeno ``wtaver|wtsum``.
      n_points: samples of each output universe (Mamdani).
    """

    name: str
    type: str
    inputs: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    rules: tuple[Rule, ...]
    and_method: str = "min"
    or_method: str = "max"
    imp_method: str = "min"
    agg_method: str = "max"
    defuzz_method: str = "centroid"
    n_points: int = 1001
    _grids: dict = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for attr, allowed in (
            ("type", ("mamdani", "sugeno")),
            ("and_method", ("min", "prod")),
            ("or_method", ("max", "probor")),
            ("imp_method", ("min", "prod")),
            ("agg_method", ("max", "sum", "probor")),
        ):
            if getattr(self, attr) not in allowed:
                raise FuzzyError(f"{attr} must be one of {', '.join(allowed)}, got {getattr(self, attr)!r}")
        allowed = DEFUZZ_MAMDANI if self.type == "mamdani" else DEFUZZ_SUGENO
        if self.defuzz_method not in allowed:
            raise FuzzyError(
                f"defuzz_method for a {self.type} system must be one of {', '.join(allowed)}, "
                f"got {self.defuzz_method!r}"
            )
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "outputs", tuple(self.outputs))
        object.__setattr__(self, "rules", tuple(self.rules))
        if not self.inputs or not self.outputs or not self.rules:
            raise FuzzyError(f"fuzzy system {self.name!r} needs inputs, outputs and rules")
        for k, r in enumerate(self.rules, 1):
            if len(r.antecedent) != len(self.inputs) or len(r.consequent) != len(self.outputs):
                raise FuzzyError(
                    f"rule {k} names {len(r.antecedent)} inputs and {len(r.consequent)} outputs; "
                    f"the system has {len(self.inputs)} and {len(self.outputs)}"
                )
            for idx, var in [*zip(r.antecedent, self.inputs), *zip(r.consequent, self.outputs)]:
                if abs(idx) > len(var.mfs):
                    raise FuzzyError(f"rule {k}: variable {var.name!r} has no membership function {abs(idx)}")
        for var in self.outputs:
            for mf in var.mfs:
                sugeno_mf = mf.kind in ("constant", "linear")
                if sugeno_mf != (self.type == "sugeno"):
                    raise FuzzyError(f"output {var.name!r}: {mf.kind} does not belong in a {self.type} system")
                if mf.kind == "linear" and len(mf.params) != len(self.inputs) + 1:
                    raise FuzzyError(f"output MF {mf.name!r}: linear takes {len(self.inputs) + 1} parameters")
        if self.type == "mamdani":
            if int(self.n_points) < 3:
                raise FuzzyError(f"n_points must be >= 3, got {self.n_points}")
            grids = {}
            for o, var in enumerate(self.outputs):
                u = np.linspace(*var.range, int(self.n_points))
                grids[o] = (u, np.stack([mf(u) for mf in var.mfs]))
            object.__setattr__(self, "_grids", grids)

    # ----------------------------------------------------------- inference
    def firing(self, x: np.ndarray) -> np.ndarray:
        """Rule firing strengths (times rule weights), shape ``(S, R)``, for inputs ``(S, n_in)``."""
        x = self._inputs(x)
        w = np.empty((x.shape[0], len(self.rules)))
        for r, rule in enumerate(self.rules):
            grades = []
            for j, idx in enumerate(rule.antecedent):
                if idx == 0:
                    continue
                mu = self.inputs[j].mfs[abs(idx) - 1](x[:, j])
                grades.append(1.0 - mu if idx < 0 else mu)
            if not grades:
                acc = np.ones(x.shape[0])
            elif rule.connection == "and":
                acc = grades[0]
                for g in grades[1:]:
                    acc = np.fmin(acc, g) if self.and_method == "min" else acc * g
            else:
                acc = grades[0]
                for g in grades[1:]:
                    acc = np.fmax(acc, g) if self.or_method == "max" else acc + g - acc * g
            w[:, r] = acc * rule.weight
        return w

    def aggregate(self, x: np.ndarray, output: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Mamdani: the output universe ``(P,)`` and aggregated membership ``(S, P)``."""
        if self.type != "mamdani":
            raise FuzzyError("aggregate() is for Mamdani systems")
        w = self.firing(x)
        u, grid = self._grids[output]
        agg = np.zeros((w.shape[0], u.size))
        for r, rule in enumerate(self.rules):
            idx = rule.consequent[output]
            if idx == 0:
                continue
            mf = grid[abs(idx) - 1]
            mf = 1.0 - mf if idx < 0 else mf
            imp = np.fmin(w[:, r, None], mf) if self.imp_method == "min" else w[:, r, None] * mf
            if self.agg_method == "max":
                agg = np.fmax(agg, imp)
            elif self.agg_method == "sum":
                agg = agg + imp
            else:
                agg = agg + imp - agg * imp
        return u, agg

    def evaluate(self, x: np.ndarray, chunk: int = 2048) -> np.ndarray:
        """Crisp outputs ``(S, n_out)`` for inputs ``(S, n_in)`` (or ``(S,)`` with one input)."""
        x = self._inputs(x)
        out = np.empty((x.shape[0], len(self.outputs)))
        for start in range(0, x.shape[0], chunk):
            xs = x[start : start + chunk]
            for o, var in enumerate(self.outputs):
                if self.type == "mamdani":
                    u, agg = self.aggregate(xs, o)
                    out[start : start + chunk, o] = defuzzify(u, agg, self.defuzz_method, var.range)
                else:
                    out[start : start + chunk, o] = self._sugeno(xs, o, var)
        return out

    def _sugeno(self, x: np.ndarray, o: int, var: Variable) -> np.ndarray:
        w = self.firing(x)
        z = np.zeros_like(w)
        for r, rule in enumerate(self.rules):
            idx = rule.consequent[o]
            if idx == 0:
                w[:, r] = 0.0
                continue
            mf = var.mfs[abs(idx) - 1]
            z[:, r] = (
                mf.params[0] if mf.kind == "constant" else (x * np.array(mf.params[:-1])).sum(axis=1) + mf.params[-1]
            )
        num = (w * z).sum(axis=1)
        if self.defuzz_method == "wtsum":
            return num
        den = w.sum(axis=1)
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.5 * (var.range[0] + var.range[1]))

    def _inputs(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 1 and len(self.inputs) == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != len(self.inputs):
            raise FuzzyError(f"inputs must have shape (S, {len(self.inputs)}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise FuzzyError("fuzzy inputs must be finite")
        lo = np.array([v.range[0] for v in self.inputs])
        hi = np.array([v.range[1] for v in self.inputs])
        return np.clip(x, lo, hi)

    def curve(self, n: int = 8001) -> "FuzzyCurve":
        """The input-output curve of a one-input, one-output system, sampled at ``n`` points (cached)."""
        if len(self.inputs) != 1 or len(self.outputs) != 1:
            raise FuzzyError("curve() needs a one-input, one-output system")
        return _tabulate(self, int(n))

    # ---------------------------------------------------------------- data
    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("_grids", None)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "FuzzySystem":
        try:

            def var(v):
                return Variable(
                    v["name"], tuple(v["range"]), tuple(MF(m["name"], m["kind"], tuple(m["params"])) for m in v["mfs"])
                )

            kw = {
                k: d[k]
                for k in ("and_method", "or_method", "imp_method", "agg_method", "defuzz_method", "n_points")
                if k in d
            }
            return cls(
                name=d["name"],
                type=d["type"],
                inputs=tuple(var(v) for v in d["inputs"]),
                outputs=tuple(var(v) for v in d["outputs"]),
                rules=tuple(
                    Rule(
                        tuple(r["antecedent"]), tuple(r["consequent"]), r.get("weight", 1.0), r.get("connection", "and")
                    )
                    for r in d["rules"]
                ),
                **kw,
            )
        except (KeyError, TypeError) as exc:
            raise FuzzyError(f"fuzzy system description lacks or mistypes {exc}") from None


@dataclass(frozen=True)
class FuzzyCurve:
    """A one-input fuzzy system precomputed as a table, evaluated with ``np.interp``.

    Attributes:
      x: sample inputs (increasing), y: the system's outputs there.
    """

    x: np.ndarray
    y: np.ndarray

    def __call__(self, s: np.ndarray) -> np.ndarray:
        return np.interp(s, self.x, self.y)


@functools.lru_cache(maxsize=32)
def _tabulate(system: FuzzySystem, n: int) -> FuzzyCurve:
    xs = np.linspace(*system.inputs[0].range, n)
    ys = system.evaluate(xs)[:, 0]
    xs.flags.writeable = False
    ys.flags.writeable = False
    return FuzzyCurve(xs, ys)


# ------------------------------------------------------------ defuzzification
def defuzzify(u: np.ndarray, mu: np.ndarray, method: str, out_range: tuple[float, float] | None = None) -> np.ndarray:
    """Defuzzify aggregated memberships ``mu`` ``(S, P)`` over the universe ``u`` ``(P,)``.

    ``centroid`` and ``bisector`` integrate the piecewise-linear membership
    exactly (as scikit-fuzzy does); ``mom``/``som``/``lom`` are the mean,
    smallest and largest universe point of maximal membership. Rows with no
    membership give the middle of ``out_range`` (default: of ``u``).
    """
    mu = np.atleast_2d(mu)
    lo, hi = out_range if out_range is not None else (u[0], u[-1])
    empty = mu.sum(axis=1) == 0
    if method in ("centroid", "bisector"):
        h = np.diff(u)
        y1, y2 = mu[:, :-1], mu[:, 1:]
        area = 0.5 * h * (y1 + y2)
        if method == "centroid":
            moment = u[:-1] * area + h**2 * (y1 + 2.0 * y2) / 6.0
            tot = area.sum(axis=1)
            res = moment.sum(axis=1) / np.where(empty, 1.0, tot)
        else:
            res = _bisector(u, h, y1, y2, area)
    elif method in ("mom", "som", "lom"):
        at_max = mu == mu.max(axis=1, keepdims=True)
        if method == "mom":
            res = (at_max * u).sum(axis=1) / at_max.sum(axis=1)
        elif method == "som":
            res = u[np.argmax(at_max, axis=1)]
        else:
            res = u[u.size - 1 - np.argmax(at_max[:, ::-1], axis=1)]
    else:
        raise FuzzyError(f"unknown defuzzification {method!r}; allowed: {', '.join(DEFUZZ_MAMDANI)}")
    return np.where(empty, 0.5 * (lo + hi), res)


def _bisector(u, h, y1, y2, area):
    cum = np.cumsum(area, axis=1)
    half = cum[:, -1:] / 2.0
    idx = np.argmax(cum >= half, axis=1)
    rows = np.arange(area.shape[0])
    before = np.where(idx > 0, cum[rows, np.maximum(idx - 1, 0)], 0.0)
    sub = half[:, 0] - before
    x1, dx = u[idx], h[idx]
    a, b = y1[rows, idx], y2[rows, idx]
    with np.errstate(divide="ignore", invalid="ignore"):
        rect = sub / a + x1
        rise = x1 + np.sqrt(2.0 * sub * dx / b)
        fall = u[idx + 1] - np.sqrt(dx * dx - 2.0 * sub * dx / a)
        m = (b - a) / dx
        general = x1 - (a - np.sqrt(a * a + 2.0 * m * sub)) / m
    return np.where(a == b, rect, np.where(a == 0.0, rise, np.where(b == 0.0, fall, general)))


# ------------------------------------------------------------------- files
def load(path: str | os.PathLike) -> FuzzySystem:
    """Read a fuzzy system from ``.json`` (this project's format) or MATLAB ``.fis``."""
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"fuzzy system file not found: {p}")
    text = p.read_text()
    if p.suffix.lower() == ".fis":
        return parse_fis(text)
    try:
        return FuzzySystem.from_dict(json.loads(text))
    except json.JSONDecodeError as exc:
        raise FuzzyError(f"{p}: not valid JSON ({exc.msg} at line {exc.lineno})") from None


def save(system: FuzzySystem, path: str | os.PathLike) -> None:
    """Write ``system`` as ``.fis`` or ``.json`` (by suffix), atomically."""
    p = Path(path)
    text = to_fis(system) if p.suffix.lower() == ".fis" else json.dumps(system.to_dict(), indent=2) + "\n"
    from heli_mj.io import atomic_write_text

    atomic_write_text(p, text)


def _fmt(v: float) -> str:
    return f"{v:.10g}"


def to_fis(system: FuzzySystem) -> str:
    """MATLAB ``.fis`` text (version 2.0) of ``system``."""
    lines = [
        "[System]",
        f"Name='{system.name}'",
        f"Type='{system.type}'",
        "Version=2.0",
        f"NumInputs={len(system.inputs)}",
        f"NumOutputs={len(system.outputs)}",
        f"NumRules={len(system.rules)}",
        f"AndMethod='{system.and_method}'",
        f"OrMethod='{system.or_method}'",
        f"ImpMethod='{system.imp_method}'",
        f"AggMethod='{system.agg_method}'",
        f"DefuzzMethod='{system.defuzz_method}'",
    ]
    for head, variables in (("Input", system.inputs), ("Output", system.outputs)):
        for i, v in enumerate(variables, 1):
            lines += [
                "",
                f"[{head}{i}]",
                f"Name='{v.name}'",
                f"Range=[{_fmt(v.range[0])} {_fmt(v.range[1])}]",
                f"NumMFs={len(v.mfs)}",
            ]
            for k, mf in enumerate(v.mfs, 1):
                lines.append(f"MF{k}='{mf.name}':'{mf.kind}',[{' '.join(_fmt(p) for p in mf.params)}]")
    lines += ["", "[Rules]"]
    for r in system.rules:
        ante = " ".join(str(i) for i in r.antecedent)
        cons = " ".join(str(i) for i in r.consequent)
        lines.append(f"{ante}, {cons} ({_fmt(r.weight)}) : {1 if r.connection == 'and' else 2}")
    return "\n".join(lines) + "\n"


_SECTION = re.compile(r"^\[(\w+)\]\s*$")
_MF_LINE = re.compile(r"^MF\d+\s*=\s*'([^']*)'\s*:\s*'([^']*)'\s*,\s*\[([^\]]*)\]\s*$")
_RULE_LINE = re.compile(r"^([-\d\s]+),([-\d\s]+)\(\s*([\d.eE+-]+)\s*\)\s*:\s*([12])\s*$")


def parse_fis(text: str) -> FuzzySystem:
    """Parse MATLAB ``.fis`` text (the fields this engine supports)."""
    sections: list[tuple[str, dict, list]] = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("%") or line.startswith("#"):
            continue
        m = _SECTION.match(line)
        if m:
            sections.append((m.group(1), {}, []))
            continue
        if not sections:
            raise FuzzyError(f".fis line {n}: text before the first [section]")
        name, kv, body = sections[-1]
        if name == "Rules":
            body.append((n, line))
        elif (mm := _MF_LINE.match(line)) is not None:
            body.append(MF(mm.group(1), mm.group(2), tuple(float(t) for t in mm.group(3).split())))
        elif "=" in line:
            k, v = line.split("=", 1)
            kv[k.strip()] = v.strip().strip("'")
        else:
            raise FuzzyError(f".fis line {n}: cannot read {line!r}")
    table = {name: (kv, body) for name, kv, body in sections}
    if "System" not in table or "Rules" not in table:
        raise FuzzyError(".fis text needs [System] and [Rules] sections")
    sysd = table["System"][0]

    def variables(prefix: str) -> tuple[Variable, ...]:
        out = []
        count = int(sysd.get(f"Num{prefix}s", 0))
        for i in range(1, count + 1):
            if f"{prefix}{i}" not in table:
                raise FuzzyError(f".fis text lacks the [{prefix}{i}] section")
            kv, mfs = table[f"{prefix}{i}"]
            rng = [float(t) for t in kv.get("Range", "").strip("[]").split()]
            if len(rng) != 2:
                raise FuzzyError(f"[{prefix}{i}] needs Range=[lo hi]")
            out.append(Variable(kv.get("Name", f"{prefix.lower()}{i}"), (rng[0], rng[1]), tuple(mfs)))
        return tuple(out)

    inputs, outputs = variables("Input"), variables("Output")
    rules = []
    for n, line in table["Rules"][1]:
        m = _RULE_LINE.match(line)
        if m is None:
            raise FuzzyError(f".fis line {n}: rule must read 'i1 i2 …, o1 … (weight) : 1|2', got {line!r}")
        rules.append(
            Rule(
                tuple(int(t) for t in m.group(1).split()),
                tuple(int(t) for t in m.group(2).split()),
                float(m.group(3)),
                "and" if m.group(4) == "1" else "or",
            )
        )
    try:
        return FuzzySystem(
            name=sysd.get("Name", "fis"),
            type=sysd.get("Type", "mamdani").lower(),
            inputs=inputs,
            outputs=outputs,
            rules=tuple(rules),
            and_method=sysd.get("AndMethod", "min"),
            or_method=sysd.get("OrMethod", "max"),
            imp_method=sysd.get("ImpMethod", "min"),
            agg_method=sysd.get("AggMethod", "max"),
            defuzz_method=sysd.get("DefuzzMethod", "centroid"),
        )
    except ValueError as exc:
        raise FuzzyError(f".fis: {exc}") from None


def data_path(name: str) -> Path:
    """Path of a fuzzy system shipped with the package (``controllers/data``)."""
    return Path(__file__).resolve().parent / "data" / name


@functools.lru_cache(maxsize=2)
def thesis_system(axis: str) -> FuzzySystem:
    """The thesis' one-input system for ``axis`` ``"pitch"`` (VpFuzzy) or ``"yaw"`` (VyFuzzy)."""
    files = {"pitch": "VpFuzzy.fis", "yaw": "VyFuzzy.fis"}
    if axis not in files:
        raise FuzzyError(f"axis must be 'pitch' or 'yaw', got {axis!r}")
    return load(data_path(files[axis]))
