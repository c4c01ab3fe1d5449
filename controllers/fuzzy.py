"""A small vectorised fuzzy inference engine (Mamdani and Sugeno).

Membership functions (MATLAB's names, definitions and parameter orders):

=============  ====================  ==================================================================
kind           params                membership of ``x``
=============  ====================  ==================================================================
``trimf``      ``[a b c]``           triangle, feet ``a``, ``c``, peak ``b`` (``a <= b <= c``)
``trapmf``     ``[a b c d]``         trapezoid, feet ``a``, ``d``, shoulders ``b``, ``c`` (non-decreasing)
``gaussmf``    ``[sigma c]``         ``exp(-(x-c)²/(2 sigma²))``, ``sigma > 0``
``gauss2mf``   ``[s1 c1 s2 c2]``     left Gaussian ``(s1, c1)`` for ``x < c1`` times right Gaussian
                                     ``(s2, c2)`` for ``x > c2`` (1 in between; below 1 when ``c1 > c2``)
``gbellmf``    ``[a b c]``           ``1 / (1 + |(x-c)/a|^(2b))``, ``a != 0``, ``b > 0``
``sigmf``      ``[a c]``             ``1 / (1 + exp(-a (x-c)))``
``dsigmf``     ``[a1 c1 a2 c2]``     ``|sigmf(x; a1, c1) - sigmf(x; a2, c2)|`` (MATLAB takes the abs)
``psigmf``     ``[a1 c1 a2 c2]``     ``sigmf(x; a1, c1) · sigmf(x; a2, c2)``
``smf``        ``[a b]``             spline S-curve from 0 at ``a`` to 1 at ``b``; if ``a >= b`` the
                                     step ``x >= (a+b)/2``
``zmf``        ``[a b]``             spline Z-curve from 1 at ``a`` to 0 at ``b``; if ``a >= b`` the
                                     step ``x <= (a+b)/2``
``pimf``       ``[a b c d]``         ``smf(x; a, b) · zmf(x; c, d)``
``constant``   ``[c]``               Sugeno output ``c``
``linear``     ``[a1 … an c]``       Sugeno output ``a1 x1 + … + an xn + c``
=============  ====================  ==================================================================

Mamdani systems use min/prod for AND and implication, max/probor for OR,
max/sum/probor aggregation, and ``centroid``, ``bisector``, ``mom``, ``som`` or
``lom`` defuzzification over a sampled output universe; Sugeno systems use the
weighted average (``wtaver``) or weighted sum (``wtsum``) of the rule outputs.
A rule's antecedent index is 1-based, negative for NOT (``1 - mu``) and 0 for
"don't care". A hedge raises a membership grade to a power before any NOT, as
Octave's fuzzy-logic toolkit writes it in ``.fis`` rules: the fractional part
of an index, to two digits, times ten is the power (``2.2``: "very", squared;
``-2.3``: NOT "extremely" MF 2, ``1 - mu**3``; ``1.05``: "somewhat", ``mu**0.5``),
on antecedents and Mamdani consequents alike.

Two evaluation modes, chosen per call: ``FuzzySystem.evaluate(x, mode=...)``
(likewise ``firing``, ``aggregate`` and :func:`defuzzify`):

``mode="default"`` (this project's, the default)
    Inputs are clipped to their variables' ranges, as scikit-fuzzy's
    ``ControlSystemSimulation`` does. Each Mamdani output universe is sampled at
    ``FuzzySystem.n_points`` (1001) points and the aggregated membership is
    integrated as a piecewise-linear function (scikit-fuzzy's ``defuzz``).
    A Sugeno rule without a consequent for an output does not count in that
    output's weighted average.

``mode="matlab"`` (what MATLAB's ``evalfis`` computes)
    Inputs are **not** clipped: an input outside its range is evaluated on the
    membership functions as it is (MATLAB warns, and so do rules far from every
    set: none fires). Each Mamdani output universe is sampled at
    :data:`MATLAB_POINTS` (101) points ``lo + k (hi - lo)/100`` and defuzzified
    with sums over the samples: centroid ``Σ μ_k u_k / Σ μ_k``, bisector the
    first sample where the running sum reaches half the total, mom the mean of
    the maximising samples, som/lom the maximising sample of smallest/largest
    ``|u|``. An OR rule's "don't care" input contributes 0 (an AND rule's 1).
    Sugeno ``wtaver`` divides by the total firing strength of all rules.

In both modes an output whose rules do not fire (total firing strength 0, or an
empty aggregated set) is the middle of its range, MATLAB's convention.

Everything is evaluated on arrays of samples at once (no Python loop per
sample; loops run over rules and membership functions).

Systems are data: :func:`load` / :func:`save` read and write JSON (this
project's format) and MATLAB's text ``.fis`` format (``[System]``,
``[Input1]``, ``[Output1]``, ``[Rules]``). The ``.fis`` reader takes the files
found in public repositories: a UTF-8 byte-order mark, CRLF line ends, ``%``
comments (and ``#`` comments, as fuzzylite writes), trailing ``;``, names with
spaces, keys in any order and any case, fuzzylite's rule form
``1.000 1.000 , 1.000 (1.000) : 1`` and its extra keys (``Default``, ``Lock…``,
``Enabled``, ignored). ``NumInputs``, ``NumOutputs``, ``NumRules`` and
``NumMFs``, where given, must agree with what the file holds. Every error is a
one-line :class:`~heli_mj.errors.FuzzyError` ``"<file>:<line>: <what>"``.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from heli_mj.errors import FuzzyError, MissingFileError

#: Number of parameters of each membership-function kind (``linear`` takes n_inputs + 1).
_MF_PARAMS = {
    "trimf": 3,
    "trapmf": 4,
    "gaussmf": 2,
    "gauss2mf": 4,
    "gbellmf": 3,
    "sigmf": 2,
    "dsigmf": 4,
    "psigmf": 4,
    "smf": 2,
    "zmf": 2,
    "pimf": 4,
    "constant": 1,
}
MF_KINDS = (*_MF_PARAMS, "linear")
SUGENO_KINDS = ("constant", "linear")
DEFUZZ_MAMDANI = ("centroid", "bisector", "mom", "som", "lom")
DEFUZZ_SUGENO = ("wtaver", "wtsum")
MODES = ("default", "matlab")
#: Samples of a Mamdani output universe in ``mode="matlab"`` (``evalfis``' ``NumSamplePoints``).
MATLAB_POINTS = 101


# ------------------------------------------------------- membership functions
def _sig(x: np.ndarray, a: float, c: float) -> np.ndarray:
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-a * (x - c)))


def _smf(x: np.ndarray, a: float, b: float) -> np.ndarray:
    if a >= b:
        return (x >= (a + b) / 2.0).astype(float)
    m, w = (a + b) / 2.0, b - a
    rise = 2.0 * ((x - a) / w) ** 2
    top = 1.0 - 2.0 * ((b - x) / w) ** 2
    return np.where(x <= a, 0.0, np.where(x <= m, rise, np.where(x <= b, top, 1.0)))


def _zmf(x: np.ndarray, a: float, b: float) -> np.ndarray:
    if a >= b:
        return (x <= (a + b) / 2.0).astype(float)
    m, w = (a + b) / 2.0, b - a
    top = 1.0 - 2.0 * ((x - a) / w) ** 2
    fall = 2.0 * ((b - x) / w) ** 2
    return np.where(x <= a, 1.0, np.where(x <= m, top, np.where(x <= b, fall, 0.0)))


def _gauss(x: np.ndarray, s: float, c: float) -> np.ndarray:
    return np.exp(-((x - c) ** 2) / (2.0 * s * s))


def _gauss2(x: np.ndarray, s1: float, c1: float, s2: float, c2: float) -> np.ndarray:
    left = np.where(x >= c1, 1.0, _gauss(x, s1, c1))
    right = np.where(x <= c2, 1.0, _gauss(x, s2, c2))
    return left * right


def _gbell(x: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + (((x - c) / a) ** 2) ** b)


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


_MF_FUNCS: dict[str, Callable[..., np.ndarray]] = {
    "trimf": lambda x, a, b, c: _trap(x, a, b, b, c),
    "trapmf": _trap,
    "gaussmf": _gauss,
    "gauss2mf": _gauss2,
    "gbellmf": _gbell,
    "sigmf": _sig,
    "dsigmf": lambda x, a1, c1, a2, c2: np.abs(_sig(x, a1, c1) - _sig(x, a2, c2)),
    "psigmf": lambda x, a1, c1, a2, c2: _sig(x, a1, c1) * _sig(x, a2, c2),
    "smf": _smf,
    "zmf": _zmf,
    "pimf": lambda x, a, b, c, d: _smf(x, a, b) * _zmf(x, c, d),
}


@dataclass(frozen=True)
class MF:
    """A membership function (see the module docstring for every kind's definition).

    Attributes:
      name: linguistic label, e.g. ``"NB"`` (may contain spaces).
      kind: ``trimf``, ``trapmf``, ``gaussmf``, ``gauss2mf``, ``gbellmf``, ``sigmf``,
        ``dsigmf``, ``psigmf``, ``smf``, ``zmf``, ``pimf``; Sugeno outputs ``constant``
        [c] or ``linear`` [a1 … an c].
      params: the parameters in MATLAB's order, in the units of the variable.
    """

    name: str
    kind: str
    params: tuple[float, ...]

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "params", tuple(float(p) for p in self.params))
        except (TypeError, ValueError):
            raise FuzzyError(
                f"membership function {self.name!r}: parameters must be numbers, got {self.params!r}"
            ) from None
        p, what = self.params, f"membership function {self.name!r} ({self.kind})"
        if self.kind not in MF_KINDS:
            raise FuzzyError(
                f"membership function {self.name!r}: unknown type {self.kind!r}; allowed: {', '.join(MF_KINDS)}"
            )
        if self.kind in _MF_PARAMS and len(p) != _MF_PARAMS[self.kind]:
            raise FuzzyError(f"{what} takes {_MF_PARAMS[self.kind]} parameters, got {len(p)}: {list(p)}")
        if self.kind == "linear" and not p:
            raise FuzzyError(f"{what} needs its coefficients and a constant, got none")
        if not all(np.isfinite(p)):
            raise FuzzyError(f"{what}: parameters must be finite, got {list(p)}")
        if self.kind in ("trimf", "trapmf") and any(a > b for a, b in zip(p, p[1:])):
            raise FuzzyError(f"{what}: parameters must be non-decreasing, got {list(p)}")
        if self.kind == "gaussmf" and p[0] <= 0:
            raise FuzzyError(f"{what}: sigma must be > 0, got {p[0]}")
        if self.kind == "gauss2mf" and min(p[0], p[2]) <= 0:
            raise FuzzyError(f"{what}: sigma1 and sigma2 must be > 0, got {p[0]} and {p[2]}")
        if self.kind == "gbellmf" and (p[0] == 0 or p[1] <= 0):
            raise FuzzyError(f"{what}: needs a != 0 (half width) and b > 0 (slope), got a={p[0]}, b={p[1]}")

    @property
    def is_set(self) -> bool:
        """True for a fuzzy set, False for a Sugeno output function."""
        return self.kind not in SUGENO_KINDS

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Membership grades of ``x`` (any shape), in [0, 1]."""
        if not self.is_set:
            raise FuzzyError(f"membership function {self.name!r} ({self.kind}) is a Sugeno output, not a fuzzy set")
        return _MF_FUNCS[self.kind](np.asarray(x, dtype=float), *self.params)


@dataclass(frozen=True)
class Variable:
    """A linguistic variable.

    Attributes:
      name: its name (may contain spaces).
      range: ``(lo, hi)``, the universe of discourse, in the variable's units.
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

    @property
    def middle(self) -> float:
        """The middle of the range: the output when no rule fires."""
        return 0.5 * (self.range[0] + self.range[1])


@dataclass(frozen=True)
class Rule:
    """``IF in1 is A AND/OR in2 is B … THEN out1 is C …`` (MATLAB's index form).

    Attributes:
      antecedent: per input, the 1-based MF index, its negative for NOT, 0 for "don't care".
      consequent: per output, the 1-based MF index (negative: NOT), 0 for none.
      weight: rule weight in [0, 1].
      connection: ``"and"`` or ``"or"``.
      hedges: per antecedent then consequent entry, the power a hedge raises the grade to
        before any NOT (0 or 1: none); empty for a rule without hedges.
    """

    antecedent: tuple[int, ...]
    consequent: tuple[int, ...]
    weight: float = 1.0
    connection: str = "and"
    hedges: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "antecedent", tuple(int(i) for i in self.antecedent))
        object.__setattr__(self, "consequent", tuple(int(i) for i in self.consequent))
        hedges = tuple(float(h) for h in self.hedges)
        if hedges and len(hedges) != len(self.antecedent) + len(self.consequent):
            raise FuzzyError(f"rule hedges must number {len(self.antecedent) + len(self.consequent)}, got {hedges}")
        if not all(math.isfinite(h) and h >= 0 for h in hedges):
            raise FuzzyError(f"rule hedges must be finite powers >= 0, got {list(hedges)}")
        object.__setattr__(self, "hedges", hedges if any(h not in (0.0, 1.0) for h in hedges) else ())

    def hedge(self, k: int) -> float:
        """The power of entry ``k`` (antecedents first, then consequents); 1 where there is no hedge."""
        h = self.hedges[k] if self.hedges else 0.0
        return 1.0 if h == 0.0 else h

    def index_text(self, k: int) -> str:
        """Entry ``k`` as a ``.fis`` rule writes it: the signed index, with its hedge as the fraction."""
        idx = (*self.antecedent, *self.consequent)[k]
        h = self.hedges[k] if self.hedges else 0.0
        if h in (0.0, 1.0) or idx == 0:
            return str(idx)
        return f"{'-' if idx < 0 else ''}{abs(idx)}.{round(10 * h):02d}"
        if not 0.0 <= float(self.weight) <= 1.0:
            raise FuzzyError(f"rule weight must be in [0, 1], got {self.weight}")
        if self.connection not in ("and", "or"):
            raise FuzzyError(f"rule connection must be 'and' or 'or', got {self.connection!r}")


def _check_mode(mode: str) -> None:
    if mode not in MODES:
        raise FuzzyError(f"evaluation mode must be one of {', '.join(MODES)}, got {mode!r}")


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
      n_points: samples of each Mamdani output universe in ``mode="default"``
        (``mode="matlab"`` always uses :data:`MATLAB_POINTS`).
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
        for var in self.inputs:
            for mf in var.mfs:
                if not mf.is_set:
                    raise FuzzyError(f"input {var.name!r}: {mf.kind} ({mf.name!r}) is not a fuzzy set")
        for var in self.outputs:
            for mf in var.mfs:
                if mf.is_set == (self.type == "sugeno"):
                    raise FuzzyError(f"output {var.name!r}: {mf.kind} does not belong in a {self.type} system")
                if mf.kind == "linear" and len(mf.params) != len(self.inputs) + 1:
                    raise FuzzyError(f"output MF {mf.name!r}: linear takes {len(self.inputs) + 1} parameters")
        grids: dict = {}
        if self.type == "mamdani":
            if int(self.n_points) < 3:
                raise FuzzyError(f"n_points must be >= 3, got {self.n_points}")
            for mode, n in (("default", int(self.n_points)), ("matlab", MATLAB_POINTS)):
                for o, var in enumerate(self.outputs):
                    lo, hi = var.range
                    u = np.linspace(lo, hi, n) if mode == "default" else lo + (hi - lo) / (n - 1) * np.arange(n)
                    grids[mode, o] = (u, np.stack([mf(u) for mf in var.mfs]))
        object.__setattr__(self, "_grids", grids)

    # ----------------------------------------------------------- inference
    def firing(self, x: np.ndarray, mode: str = "default") -> np.ndarray:
        """Rule firing strengths (times rule weights), shape ``(S, R)``, for inputs ``(S, n_in)``."""
        _check_mode(mode)
        return self._firing(self._inputs(x, mode), mode)

    def _firing(self, x: np.ndarray, mode: str) -> np.ndarray:
        grades = [np.stack([mf(x[:, j]) for mf in var.mfs]) for j, var in enumerate(self.inputs)]
        w = np.empty((x.shape[0], len(self.rules)))
        for r, rule in enumerate(self.rules):
            acc = None
            for j, idx in enumerate(rule.antecedent):
                if idx == 0:
                    continue
                g = grades[j][abs(idx) - 1]
                power = rule.hedge(j)
                g = g if power == 1.0 else g**power
                g = 1.0 - g if idx < 0 else g
                if acc is None:
                    acc = g
                elif rule.connection == "and":
                    acc = np.fmin(acc, g) if self.and_method == "min" else acc * g
                else:
                    acc = np.fmax(acc, g) if self.or_method == "max" else acc + g - acc * g
            if acc is None:  # every input "don't care": AND of ones, OR of zeros (MATLAB)
                acc = 0.0 if (rule.connection == "or" and mode == "matlab") else 1.0
            w[:, r] = acc * rule.weight
        return w

    def aggregate(self, x: np.ndarray, output: int = 0, mode: str = "default") -> tuple[np.ndarray, np.ndarray]:
        """Mamdani: the output universe ``(P,)`` and aggregated membership ``(S, P)``."""
        if self.type != "mamdani":
            raise FuzzyError("aggregate() is for Mamdani systems")
        _check_mode(mode)
        return self._aggregate(self.firing(x, mode), output, mode)

    def _aggregate(self, w: np.ndarray, output: int, mode: str) -> tuple[np.ndarray, np.ndarray]:
        u, grid = self._grids[mode, output]
        agg = np.zeros((w.shape[0], u.size))
        n_in = len(self.inputs)
        terms = [
            ((rule.consequent[output], rule.hedge(n_in + output)), w[:, r])
            for r, rule in enumerate(self.rules)
            if rule.consequent[output]
        ]
        if self.agg_method == "max":
            # max over rules commutes with min or prod implication (both monotone, and exact or monotonically
            # rounded in floating point): one implication per distinct consequent, the same numbers bit for bit
            strongest: dict[int, np.ndarray] = {}
            for idx, wr in terms:
                strongest[idx] = np.fmax(strongest[idx], wr) if idx in strongest else wr
            terms = list(strongest.items())
        for (idx, power), wr in terms:
            mf = grid[abs(idx) - 1]
            mf = mf if power == 1.0 else mf**power
            mf = 1.0 - mf if idx < 0 else mf
            imp = np.fmin(wr[:, None], mf) if self.imp_method == "min" else wr[:, None] * mf
            if self.agg_method == "max":
                agg = np.fmax(agg, imp)
            elif self.agg_method == "sum":
                agg = agg + imp
            else:
                agg = agg + imp - agg * imp
        return u, agg

    def evaluate(self, x: np.ndarray, chunk: int = 2048, *, mode: str = "default") -> np.ndarray:
        """Crisp outputs ``(S, n_out)`` for inputs ``(S, n_in)`` (or ``(S,)`` with one input).

        ``mode="default"`` clips inputs to their ranges and integrates over
        ``n_points`` samples; ``mode="matlab"`` is MATLAB's ``evalfis`` (inputs
        not clipped, 101-sample sum centroid). See the module docstring.
        ``chunk`` bounds the samples evaluated at once (memory ~ chunk × points).
        """
        _check_mode(mode)
        x = self._inputs(x, mode)
        out = np.empty((x.shape[0], len(self.outputs)))
        for start in range(0, x.shape[0], chunk):
            xs = x[start : start + chunk]
            w = self._firing(xs, mode)
            none_fired = w.sum(axis=1) == 0.0
            for o, var in enumerate(self.outputs):
                if self.type == "mamdani":
                    u, agg = self._aggregate(w, o, mode)
                    y = defuzzify(u, agg, self.defuzz_method, var.range, mode=mode)
                else:
                    y = self._sugeno(xs, w, o, var, mode)
                if mode == "matlab":  # evalfis: no rule fired → every output at mid-range
                    y = np.where(none_fired, var.middle, y)
                out[start : start + chunk, o] = y
        return out

    def _sugeno(self, x: np.ndarray, w: np.ndarray, o: int, var: Variable, mode: str) -> np.ndarray:
        w = w.copy()
        z = np.zeros_like(w)
        for r, rule in enumerate(self.rules):
            idx = rule.consequent[o]
            if idx == 0:
                if mode == "default":  # leaves this output's average (MATLAB keeps it in the denominator)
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
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), var.middle)

    def _inputs(self, x: np.ndarray, mode: str = "default") -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 1 and len(self.inputs) == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != len(self.inputs):
            raise FuzzyError(f"inputs must have shape (S, {len(self.inputs)}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise FuzzyError("fuzzy inputs must be finite")
        if mode == "matlab":
            return x
        lo = np.array([v.range[0] for v in self.inputs])
        hi = np.array([v.range[1] for v in self.inputs])
        return np.clip(x, lo, hi)

    def curve(self, n: int = 8001, mode: str = "default") -> "FuzzyCurve":
        """The input-output curve of a one-input, one-output system, sampled at ``n`` points (cached).

        The samples span :func:`table_domain` of the input for ``mode``: its range
        (``"default"``: inputs are clipped there, so holding the end values
        outside is exact), or in ``"matlab"`` mode the range widened to where
        the sets become flat (at most one range width on each side).
        """
        if len(self.inputs) != 1 or len(self.outputs) != 1:
            raise FuzzyError("curve() needs a one-input, one-output system")
        _check_mode(mode)
        return _tabulate(self, int(n), mode)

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
                        tuple(r["antecedent"]),
                        tuple(r["consequent"]),
                        r.get("weight", 1.0),
                        r.get("connection", "and"),
                        tuple(r.get("hedges", ())),
                    )
                    for r in d["rules"]
                ),
                **kw,
            )
        except (KeyError, TypeError) as exc:
            raise FuzzyError(f"fuzzy system description lacks or mistypes {exc}") from None


#: Beyond ``c ± 7.43 σ`` a Gaussian's membership is below 1e-12; beyond ``|a (x − c)| > 27.6`` a
#: sigmoid is within 1e-12 of 0 or 1 (where :func:`table_domain` treats smooth sets as flat).
_GAUSS_FLAT = math.sqrt(2.0 * math.log(1e12))
_SIGMOID_FLAT = math.log(1e12)


def _varies_within(mf: MF) -> tuple[float, float]:
    """An interval outside which ``mf`` is constant: exactly for the piecewise sets, to 1e-12 for smooth ones."""
    p, k = mf.params, mf.kind
    if k in ("trimf", "trapmf", "smf", "zmf", "pimf"):
        return min(p), max(p)
    if k == "gaussmf":
        return p[1] - _GAUSS_FLAT * p[0], p[1] + _GAUSS_FLAT * p[0]
    if k == "gauss2mf":
        return p[1] - _GAUSS_FLAT * p[0], p[3] + _GAUSS_FLAT * p[2]
    if k == "gbellmf":  # 1 / (1 + |z|^(2b)) < 1e-12 once |z| > 1e12^(1/(2b))
        r = abs(p[0]) * 10.0 ** min(6.0 / p[1], 300.0)
        return p[2] - r, p[2] + r
    pairs = [(p[0], p[1])] if k == "sigmf" else [(p[0], p[1]), (p[2], p[3])]  # sigmf, dsigmf, psigmf
    ends = [c + sgn * _SIGMOID_FLAT / abs(a) for a, c in pairs if a != 0 for sgn in (-1.0, 1.0)]
    ends += [c for _, c in pairs]
    return min(ends), max(ends)


def table_domain(variable: Variable, mode: str = "default") -> tuple[float, float]:
    """The input interval a table of a system samples for ``mode``; outside it the table holds its end values.

    ``"default"``: the variable's range, where inputs are clipped, so holding
    the end values is the engine's own semantics. ``"matlab"`` (inputs not
    clipped): the range widened to where every set of the variable becomes
    flat (exactly for ``trimf``, ``trapmf``, ``smf``, ``zmf``, ``pimf``; within
    1e-12 for the smooth sets), by at most one range width on each side; beyond
    that the held value is this method's approximation of ``evalfis``.
    """
    _check_mode(mode)
    lo, hi = variable.range
    if mode == "default":
        return lo, hi
    width = hi - lo
    ends = [_varies_within(mf) for mf in variable.mfs]
    return max(min(lo, *(a for a, _ in ends)), lo - width), min(max(hi, *(b for _, b in ends)), hi + width)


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
def _tabulate(system: FuzzySystem, n: int, mode: str = "default") -> FuzzyCurve:
    xs = np.linspace(*table_domain(system.inputs[0], mode), n)
    ys = cached_evaluate(system, xs[:, None], mode)
    xs.flags.writeable = False
    ys.flags.writeable = False
    return FuzzyCurve(xs, ys)


def cache_dir() -> Path:
    """Where precomputed fuzzy curves are kept between processes: ``$HELI_MJ_CACHE``, else
    ``$XDG_CACHE_HOME/heli_mj`` (default ``~/.cache/heli_mj``). Never the working directory."""
    if os.environ.get("HELI_MJ_CACHE"):
        return Path(os.environ["HELI_MJ_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "heli_mj"


@functools.cache
def _engine_digest() -> str:
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]


def cached_evaluate(system: FuzzySystem, points: np.ndarray, mode: str = "default") -> np.ndarray:
    """``system.evaluate(points, mode=mode)[:, 0]`` for ``points`` ``(S, n_in)``, from the disk cache when
    this engine computed it before (the tables of :meth:`FuzzySystem.curve` and of the fuzzy PD).

    The key hashes the system, the points, the mode and this module's source,
    so a change to any of them computes the values anew; an unwritable cache is skipped.
    """
    _check_mode(mode)
    points = np.ascontiguousarray(points, dtype=float)
    key = hashlib.sha256(
        json.dumps(system.to_dict(), sort_keys=True).encode()
        + points.tobytes()
        + str(points.shape).encode()
        + mode.encode()
        + _engine_digest().encode()
    ).hexdigest()[:24]
    path = cache_dir() / f"fuzzy-table-{key}.npy"
    try:
        ys = np.load(path, allow_pickle=False)
        if ys.shape == points.shape[:1] and ys.dtype == np.float64:
            return ys
    except (OSError, ValueError, EOFError):
        pass
    ys = np.ascontiguousarray(system.evaluate(points, chunk=256, mode=mode)[:, 0])
    try:
        from heli_mj.io import atomic_write_bytes

        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.save(buf, ys, allow_pickle=False)
        atomic_write_bytes(path, buf.getvalue())
    except OSError:
        pass  # a read-only home: compute each time
    return ys


# ------------------------------------------------------------ defuzzification
def defuzzify(
    u: np.ndarray,
    mu: np.ndarray,
    method: str,
    out_range: tuple[float, float] | None = None,
    *,
    mode: str = "default",
) -> np.ndarray:
    """Defuzzify aggregated memberships ``mu`` ``(S, P)`` over the universe ``u`` ``(P,)``.

    ``mode="default"``: ``centroid`` and ``bisector`` integrate the
    piecewise-linear membership exactly (as scikit-fuzzy does); ``mom``/``som``/
    ``lom`` are the mean, smallest and largest universe point of maximal
    membership. ``mode="matlab"``: MATLAB's sums over the samples (centroid
    ``Σ μ u / Σ μ``; bisector the first sample where the running sum reaches
    half; mom the mean maximising sample; som/lom the maximising sample of
    smallest/largest ``|u|``). Rows with no membership give the middle of
    ``out_range`` (default: of ``u``).
    """
    _check_mode(mode)
    u = np.asarray(u, dtype=float)
    mu = np.atleast_2d(mu)
    lo, hi = out_range if out_range is not None else (u[0], u[-1])
    tot = mu.sum(axis=1)
    empty = tot == 0
    safe = np.where(empty, 1.0, tot)
    if method not in DEFUZZ_MAMDANI:
        raise FuzzyError(f"unknown defuzzification {method!r}; allowed: {', '.join(DEFUZZ_MAMDANI)}")
    at_max = mu == mu.max(axis=1, keepdims=True) if method in ("mom", "som", "lom") else None
    if mode == "matlab":
        if method == "centroid":
            res = (mu * u).sum(axis=1) / safe
        elif method == "bisector":
            res = u[np.argmax(np.cumsum(mu, axis=1) >= 0.5 * tot[:, None], axis=1)]
        elif method == "mom":
            res = (at_max * u).sum(axis=1) / at_max.sum(axis=1)
        elif method == "som":
            res = u[np.argmin(np.where(at_max, np.abs(u), np.inf), axis=1)]
        else:
            res = u[np.argmax(np.where(at_max, np.abs(u), -np.inf), axis=1)]
        return np.where(empty, 0.5 * (lo + hi), res)
    if method in ("centroid", "bisector"):
        h = np.diff(u)
        y1, y2 = mu[:, :-1], mu[:, 1:]
        area = 0.5 * h * (y1 + y2)
        if method == "centroid":
            moment = u[:-1] * area + h**2 * (y1 + 2.0 * y2) / 6.0
            res = moment.sum(axis=1) / np.where(empty, 1.0, area.sum(axis=1))
        else:
            res = _bisector(u, h, y1, y2, area)
    elif method == "mom":
        res = (at_max * u).sum(axis=1) / at_max.sum(axis=1)
    elif method == "som":
        res = u[np.argmax(at_max, axis=1)]
    else:
        res = u[u.size - 1 - np.argmax(at_max[:, ::-1], axis=1)]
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
    """Read a fuzzy system from ``.json`` (this project's format) or MATLAB ``.fis``.

    The file must be UTF-8 (a byte-order mark is allowed); anything else is a
    :class:`FuzzyError` naming the file and the line of the first bad byte.
    """
    return _parse_text(_read_text(path), str(Path(path)))


def _read_text(path: str | os.PathLike) -> str:
    """The text of a fuzzy-system file (UTF-8, a byte-order mark allowed)."""
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"fuzzy system file not found: {p}")
    data = p.read_bytes()
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise FuzzyError(
            f"{p}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); save the file as UTF-8"
        ) from None


def _parse_text(text: str, source: str) -> FuzzySystem:
    """A system from the text of file ``source``: ``.fis`` by its suffix, else this project's JSON."""
    if Path(source).suffix.lower() == ".fis":
        return parse_fis(text, source=source)
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FuzzyError(f"{source}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    try:
        return FuzzySystem.from_dict(d)
    except FuzzyError as exc:
        raise FuzzyError(f"{source}: {exc}") from None


def save(system: FuzzySystem, path: str | os.PathLike) -> None:
    """Write ``system`` as ``.fis`` or ``.json`` (by suffix), atomically."""
    p = Path(path)
    text = to_fis(system) if p.suffix.lower() == ".fis" else json.dumps(system.to_dict(), indent=2) + "\n"
    from heli_mj.io import atomic_write_text

    atomic_write_text(p, text)


def _fmt(v: float) -> str:
    return f"{v:.10g}"


def _quoted(name: str, what: str) -> str:
    if "'" in name or "\n" in name:
        raise FuzzyError(f"{what} {name!r} cannot be written to .fis (it contains a quote or a line break)")
    return f"'{name}'"


def to_fis(system: FuzzySystem) -> str:
    """MATLAB ``.fis`` text (version 2.0) of ``system``."""
    lines = [
        "[System]",
        f"Name={_quoted(system.name, 'system name')}",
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
                f"Name={_quoted(v.name, 'variable name')}",
                f"Range=[{_fmt(v.range[0])} {_fmt(v.range[1])}]",
                f"NumMFs={len(v.mfs)}",
            ]
            for k, mf in enumerate(v.mfs, 1):
                params = " ".join(_fmt(p) for p in mf.params)
                lines.append(f"MF{k}={_quoted(mf.name, 'membership function name')}:'{mf.kind}',[{params}]")
    lines += ["", "[Rules]"]
    for r in system.rules:
        n_in = len(r.antecedent)
        ante = " ".join(r.index_text(k) for k in range(n_in))
        cons = " ".join(r.index_text(n_in + k) for k in range(len(r.consequent)))
        lines.append(f"{ante}, {cons} ({_fmt(r.weight)}) : {1 if r.connection == 'and' else 2}")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------- .fis reader
_SECTION = re.compile(r"^\[\s*([A-Za-z]+)\s*(\d*)\s*\]$")
_KEY = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)\s*=\s*(.*)$")
_MF_LINE = re.compile(r"^MF(\d+)\s*=\s*'([^']*)'\s*:\s*'([^']*)'\s*,?\s*\[([^\]]*)\]$", re.IGNORECASE)
_RULE_LINE = re.compile(r"^([^()]*)\(([^()]*)\)\s*:\s*(\S+)$")
_NUMBERS = re.compile(r"[\s,;]+")
_SYSTEM_KEYS = {
    "andmethod": "and_method",
    "ormethod": "or_method",
    "impmethod": "imp_method",
    "aggmethod": "agg_method",
    "defuzzmethod": "defuzz_method",
}


def _clean(raw: str) -> str:
    """One ``.fis`` line without its ``%``/``#`` comment (outside quotes), spaces and trailing ``;``."""
    quote = None
    for i, ch in enumerate(raw):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "%#":
            raw = raw[:i]
            break
    return raw.strip().rstrip(";").strip()


def _unquote(v: str) -> str:
    v = v.strip()
    if len(v) >= 2 and v[0] == v[-1] and v[0] in "'\"":
        return v[1:-1]
    return v


@dataclass
class _Section:
    """One ``[Section]`` of a ``.fis`` file while it is read: keys with their lines, MF lines, rule lines."""

    name: str
    line: int
    keys: dict = field(default_factory=dict)
    mfs: list = field(default_factory=list)
    rules: list = field(default_factory=list)


class _FisReader:
    """Reads ``.fis`` text into a :class:`FuzzySystem`; every error names ``source`` and a line."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self.sections: dict[str, _Section] = {}
        self.last_line = 1
        self._scan(text.lstrip("\ufeff"))

    def fail(self, line: int, msg: str) -> FuzzyError:
        return FuzzyError(f"{self.source}:{line}: {msg}")

    def _scan(self, text: str) -> None:
        current: _Section | None = None
        for n, raw in enumerate(text.splitlines(), 1):
            self.last_line = n
            line = _clean(raw)
            if not line:
                continue
            m = _SECTION.match(line)
            if m:
                kind = m.group(1).lower()
                key = kind + m.group(2).lstrip("0") if m.group(2) else kind
                if key in self.sections:
                    raise self.fail(
                        n, f"[{m.group(1)}{m.group(2)}] appears twice (first at line {self.sections[key].line})"
                    )
                current = self.sections[key] = _Section(key, n)
                continue
            if current is None:
                raise self.fail(n, f"text before the first [section]: {line!r}")
            if current.name == "rules":
                current.rules.append((n, line))
                continue
            mm = _MF_LINE.match(line)
            if mm:
                current.mfs.append((n, int(mm.group(1)), mm.group(2), mm.group(3).strip().lower(), mm.group(4)))
                continue
            mk = _KEY.match(line)
            if mk is None or mk.group(1).lower().startswith("mf") and mk.group(1)[2:].isdigit():
                want = "MFk='label':'type',[p1 p2 …]" if mk is not None else "Key=value"
                raise self.fail(n, f"cannot read {line!r} in [{current.name}]; expected {want}")
            key = mk.group(1).lower()
            if key in current.keys:
                raise self.fail(
                    n, f"{mk.group(1)} given twice in [{current.name}] (first at line {current.keys[key][0]})"
                )
            current.keys[key] = (n, mk.group(2).strip())

    # ------------------------------------------------------------ helpers
    def _int(self, sec: _Section, key: str) -> int | None:
        if key not in sec.keys:
            return None
        n, v = sec.keys[key]
        try:
            f = float(_unquote(v))
        except ValueError:
            f = float("nan")
        if not (np.isfinite(f) and f == int(f) and f >= 0):
            raise self.fail(n, f"{key} must be a whole number >= 0, got {v!r}")
        return int(f)

    def _numbers(self, n: int, text: str, what: str) -> list[float]:
        toks = [t for t in _NUMBERS.split(text.strip().strip("[]").strip()) if t]
        try:
            return [float(t) for t in toks]
        except ValueError:
            raise self.fail(n, f"{what} must be numbers, got [{text}]") from None

    def _count(self, sysd: _Section, head: str) -> int:
        """Number of [InputN] / [OutputN] sections, checked against NumInputs / NumOutputs."""
        found = sorted(int(k[len(head) :]) for k in self.sections if k.startswith(head) and k[len(head) :].isdigit())
        key = f"num{head}s"
        declared = self._int(sysd, key)
        label = head.capitalize()
        if declared is None:
            for i, k in enumerate(found, 1):
                if k != i:
                    raise self.fail(self.sections[f"{head}{k}"].line, f"[{label}{k}] without [{label}{i}]")
            return len(found)
        line = sysd.keys[key][0]
        for i in range(1, declared + 1):
            if i not in found:
                raise self.fail(line, f"Num{label}s={declared} but the file has no [{label}{i}] section")
        extra = [k for k in found if k > declared]
        if extra:
            sec = self.sections[f"{head}{extra[0]}"]
            raise self.fail(sec.line, f"[{label}{extra[0]}] but Num{label}s={declared} (line {line})")
        return declared

    def _variable(self, head: str, i: int, kind: str, n_inputs: int) -> Variable:
        sec = self.sections[f"{head}{i}"]
        label = f"[{head.capitalize()}{i}]"
        name = _unquote(sec.keys["name"][1]) if "name" in sec.keys else f"{head}{i}"
        if "range" not in sec.keys:
            raise self.fail(sec.line, f"{label} ({name!r}) has no Range=[lo hi]")
        rline, rtext = sec.keys["range"]
        rng = self._numbers(rline, rtext, "Range")
        if len(rng) != 2:
            raise self.fail(rline, f"Range of {label} ({name!r}) must be [lo hi], got [{rtext}]")
        declared = self._int(sec, "nummfs")
        if declared is not None and declared != len(sec.mfs):
            raise self.fail(sec.keys["nummfs"][0], f"NumMFs={declared} but {label} lists {len(sec.mfs)} MF lines")
        if not sec.mfs:
            raise self.fail(sec.line, f"{label} ({name!r}) has no membership functions (MF1=…)")
        mfs: dict[int, MF] = {}
        for n, k, label_mf, mf_kind, ptext in sec.mfs:
            if k in mfs or not 1 <= k <= len(sec.mfs):
                raise self.fail(n, f"MF{k} is repeated or out of sequence in {label} (it has {len(sec.mfs)} MFs)")
            params = self._numbers(n, ptext, f"parameters of MF{k}")
            want = _MF_PARAMS.get(mf_kind.strip().lower() if isinstance(mf_kind, str) else mf_kind)
            if want is not None and len(params) > want and not any(params[want:]):
                params = params[:want]  # older MATLAB files pad every MF's parameters with zeros to one length
            try:
                mf = MF(label_mf, mf_kind, tuple(params))
            except FuzzyError as exc:
                raise self.fail(n, f"{label} {name!r}: {exc}") from None
            if head == "input" and not mf.is_set:
                raise self.fail(n, f"{label} {name!r}: MF{k} {label_mf!r} is {mf_kind}, a Sugeno output, not a set")
            if head == "output" and mf.is_set == (kind == "sugeno"):
                want = "constant or linear" if kind == "sugeno" else "fuzzy sets (trimf, gaussmf, …)"
                raise self.fail(n, f"{label} {name!r}: MF{k} is {mf_kind}; a {kind} system's outputs take {want}")
            if mf.kind == "linear" and len(mf.params) != n_inputs + 1:
                raise self.fail(
                    n, f"{label} {name!r}: linear MF{k} takes {n_inputs + 1} parameters (one per input + c)"
                )
            mfs[k] = mf
        try:
            return Variable(name, (rng[0], rng[1]), tuple(mfs[k] for k in sorted(mfs)))
        except FuzzyError as exc:
            raise self.fail(rline, str(exc)) from None

    def _rule(self, n: int, line: str, inputs: tuple[Variable, ...], outputs: tuple[Variable, ...]) -> Rule:
        form = "'i1 i2 …, o1 … (weight) : 1|2'"
        m = _RULE_LINE.match(line)
        if m is None:
            raise self.fail(n, f"rule must read {form}, got {line!r}")
        body, n_in, n_out = m.group(1), len(inputs), len(outputs)
        toks = [t for t in _NUMBERS.split(body.strip()) if t]
        try:
            vals = [float(t) for t in toks]
            weight = float(m.group(2))
            conn = float(m.group(3))
        except ValueError:
            raise self.fail(n, f"rule must read {form} with numbers, got {line!r}") from None
        if body.count(",") == 1 and len([t for t in body.split(",")[0].split() if t]) != n_in:
            raise self.fail(n, f"rule has {len(body.split(',')[0].split())} antecedent indices; expected {n_in}")
        if len(vals) != n_in + n_out:
            raise self.fail(n, f"rule lists {len(vals)} indices; the system has {n_in} inputs and {n_out} outputs")
        if not all(np.isfinite(vals)):
            raise self.fail(n, f"rule indices must be finite numbers: {line!r}")
        # Octave's hedges: the fraction of |index|, to two digits, times ten is the power (2.3: MF 2 cubed)
        whole = [math.trunc(v) for v in vals]
        hedges = [round(100 * (abs(v) - abs(w))) / 10 if w != 0 else 0.0 for v, w in zip(vals, whole)]
        if any(w == 0 and v != 0 for v, w in zip(vals, whole)):
            raise self.fail(n, f"rule index between -1 and 1 names no membership function: {line!r}")
        if any(not mf.is_set for v in outputs for mf in v.mfs) and any(hedges[n_in:]):
            raise self.fail(n, f"a Sugeno rule's consequent takes no hedge (a fraction of its index): {line!r}")
        if not (np.isfinite(weight) and 0.0 <= weight <= 1.0):
            raise self.fail(n, f"rule weight must be in [0, 1], got {m.group(2).strip()}")
        if conn not in (1.0, 2.0):
            raise self.fail(n, f"rule connection must be 1 (AND) or 2 (OR), got {m.group(3)}")
        idx = whole
        for k, (i, var) in enumerate(zip(idx, (*inputs, *outputs))):
            if abs(i) > len(var.mfs):
                what = f"input {k + 1}" if k < n_in else f"output {k - n_in + 1}"
                raise self.fail(
                    n,
                    f"rule refers to MF {abs(i)} of {what} {var.name!r}, which has {len(var.mfs)} membership functions",
                )
        return Rule(tuple(idx[:n_in]), tuple(idx[n_in:]), weight, "and" if conn == 1.0 else "or", tuple(hedges))

    # --------------------------------------------------------------- read
    def read(self) -> FuzzySystem:
        if "system" not in self.sections:
            raise self.fail(1, "no [System] section")
        sysd = self.sections["system"]
        if "rules" not in self.sections:
            raise self.fail(self.last_line, "no [Rules] section")
        name = _unquote(sysd.keys["name"][1]) if "name" in sysd.keys else "fis"
        kind = _unquote(sysd.keys.get("type", (sysd.line, "mamdani"))[1]).lower() or "mamdani"
        if kind not in ("mamdani", "sugeno"):
            raise self.fail(sysd.keys["type"][0], f"Type must be 'mamdani' or 'sugeno', got {kind!r}")
        n_in, n_out = self._count(sysd, "input"), self._count(sysd, "output")
        rules_sec = self.sections["rules"]
        if not n_in or not n_out or not rules_sec.rules:
            raise self.fail(
                sysd.line,
                f"fuzzy system {name!r} needs inputs, outputs and rules; the file has {n_in} [InputN], "
                f"{n_out} [OutputN] sections and {len(rules_sec.rules)} rules",
            )
        inputs = tuple(self._variable("input", i, kind, n_in) for i in range(1, n_in + 1))
        outputs = tuple(self._variable("output", i, kind, n_in) for i in range(1, n_out + 1))
        declared = self._int(sysd, "numrules")
        if declared is not None and declared != len(rules_sec.rules):
            raise self.fail(
                sysd.keys["numrules"][0],
                f"NumRules={declared} but [Rules] (line {rules_sec.line}) lists {len(rules_sec.rules)} rules",
            )
        rules = tuple(self._rule(n, line, inputs, outputs) for n, line in rules_sec.rules)
        methods = {"defuzz_method": "centroid" if kind == "mamdani" else "wtaver"}
        for key, attr in _SYSTEM_KEYS.items():
            if key in sysd.keys and _unquote(sysd.keys[key][1]):  # fuzzylite writes '' for "not set"
                methods[attr] = _unquote(sysd.keys[key][1]).lower()
        try:
            return FuzzySystem(name=name, type=kind, inputs=inputs, outputs=outputs, rules=rules, **methods)
        except FuzzyError as exc:
            line = sysd.line
            for key, attr in _SYSTEM_KEYS.items():
                if attr in str(exc) and key in sysd.keys:
                    line = sysd.keys[key][0]
            raise self.fail(line, str(exc)) from None


def parse_fis(text: str, source: str = "<fis text>") -> FuzzySystem:
    """Parse MATLAB ``.fis`` text; ``source`` (a file name) prefixes every error with its line number."""
    return _FisReader(text, source).read()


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


# ------------------------------------------------------ --fis / --fis-mode
@dataclass(frozen=True)
class FisOption:
    """Fuzzy systems given to a controller from files (``--fis``) and their evaluation mode (``--fis-mode``).

    The files' text is what identifies the choice: a tuning configuration or
    Monte-Carlo campaign holding it refuses a checkpoint or chunk made with
    other content, whatever the path. The paths are kept for the record.

    Attributes:
      paths: one file for both axes, or the pitch file then the yaw file;
        empty: the controller's own (shipped) systems.
      texts: the files' contents, as read (``.fis``, or this project's JSON
        for any other suffix).
      mode: ``"default"`` or ``"matlab"``, as in :meth:`FuzzySystem.evaluate`.
    """

    paths: tuple[str, ...] = ()
    texts: tuple[str, ...] = ()
    mode: str = "default"

    def __post_init__(self) -> None:
        object.__setattr__(self, "paths", tuple(str(p) for p in self.paths))
        object.__setattr__(self, "texts", tuple(str(t) for t in self.texts))
        _check_mode(self.mode)
        if len(self.paths) != len(self.texts) or len(self.paths) > 2:
            raise FuzzyError(f"--fis takes one file or two (pitch, yaw), got {len(self.paths)} paths")
        self.systems()  # parse now: a bad file is an error here, not in a worker

    @classmethod
    def read(cls, files: str | os.PathLike | Sequence[str | os.PathLike] | None, mode: str = "default") -> "FisOption":
        """Read ``files``: ``"BOTH.fis"``, ``"PITCH.fis,YAW.fis"``, or a sequence of one or two paths (None: none)."""
        if files is None:
            paths: list[str] = []
        elif isinstance(files, (str, os.PathLike)):
            paths = [p.strip() for p in str(files).split(",")]
        else:
            paths = [str(p).strip() for p in files]
        if files is not None and (not paths or len(paths) > 2 or not all(paths)):
            raise FuzzyError(f"--fis takes FILE (both axes) or PITCH_FILE,YAW_FILE, got {files!r}")
        return cls(tuple(paths), tuple(_read_text(p) for p in paths), mode)

    def systems(self) -> tuple[FuzzySystem, FuzzySystem] | None:
        """The ``(pitch, yaw)`` systems (the same one twice for a single file), or None for the controller's own."""
        return _parse_option(self.paths, self.texts)

    def check(self, n_inputs: int, controller: str, inputs: str) -> None:
        """Each system must have ``n_inputs`` inputs (``inputs`` names them) and one output, else one line."""
        for path, system in zip(self.paths, self.systems() or ()):
            n_in, n_out = len(system.inputs), len(system.outputs)
            if n_in != n_inputs or n_out != 1:
                s_in, s_out = "" if n_in == 1 else "s", "" if n_out == 1 else "s"
                raise FuzzyError(
                    f"{path}: {controller} takes a fuzzy system with {n_inputs} input{'' if n_inputs == 1 else 's'} "
                    f"({inputs}) and 1 output; this one has {n_in} input{s_in} and {n_out} output{s_out}"
                )

    def digests(self) -> tuple[str, ...]:
        """SHA-256 of each file's text (UTF-8)."""
        return tuple(hashlib.sha256(t.encode()).hexdigest() for t in self.texts)

    def record(self) -> dict:
        """What a result records: ``{"fis": [{"path", "sha256"}, …] or None, "fis_mode": mode}``."""
        files = [{"path": p, "sha256": h} for p, h in zip(self.paths, self.digests())]
        return {"fis": files or None, "fis_mode": self.mode}

    def as_dict(self) -> dict:
        """JSON-ready, with the texts (a tuning checkpoint); :meth:`from_dict` reads it back."""
        return {"paths": list(self.paths), "texts": list(self.texts), "mode": self.mode}

    @classmethod
    def from_dict(cls, d: dict) -> "FisOption":
        try:
            return cls(tuple(d["paths"]), tuple(d["texts"]), d.get("mode", "default"))
        except (KeyError, TypeError) as exc:
            raise FuzzyError(f"fuzzy-system option lacks or mistypes {exc}") from None


@functools.lru_cache(maxsize=16)
def _parse_option(paths: tuple[str, ...], texts: tuple[str, ...]) -> tuple[FuzzySystem, FuzzySystem] | None:
    if not paths:
        return None
    systems = [_parse_text(t, p) for p, t in zip(paths, texts)]
    return (systems[0], systems[-1])
