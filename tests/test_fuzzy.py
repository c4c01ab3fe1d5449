import numpy as np
import pytest
import skfuzzy as fz
from heli_mj.controllers.fuzzy import (
    DEFUZZ_MAMDANI,
    MF,
    FuzzyError,
    FuzzySystem,
    Rule,
    Variable,
    defuzzify,
    load,
    parse_fis,
    save,
    thesis_system,
    to_fis,
)

FIXTURE = __file__.rsplit("/", 1)[0] + "/data/tipper.fis"


def _random_mf(rng, kind, lo=-5.0, hi=5.0):
    if kind == "trimf":
        return np.sort(rng.uniform(lo, hi, 3))
    if kind == "trapmf":
        return np.sort(rng.uniform(lo, hi, 4))
    return np.array([rng.uniform(0.2, 3.0), rng.uniform(lo, hi)])


@pytest.mark.parametrize("kind", ["trimf", "trapmf", "gaussmf"])
def test_membership_functions_match_scikit_fuzzy(kind):
    rng = np.random.default_rng(0)
    ref = {"trimf": fz.trimf, "trapmf": fz.trapmf, "gaussmf": lambda x, p: fz.gaussmf(x, p[1], p[0])}[kind]
    for _ in range(200):
        p = _random_mf(rng, kind)
        x = np.sort(rng.uniform(-6, 6, 50))
        np.testing.assert_allclose(MF("a", kind, p)(x), ref(x, p), atol=1e-12)


@pytest.mark.parametrize("method", DEFUZZ_MAMDANI)
def test_defuzzifiers_match_scikit_fuzzy(method):
    rng = np.random.default_rng(1)
    u = np.linspace(-1, 1, 201)
    rows = []
    for _ in range(1000):  # aggregated clipped triangles, as min/max inference makes them
        mu = np.zeros_like(u)
        for _ in range(rng.integers(1, 4)):
            a, b, c = np.sort(rng.uniform(-1.5, 1.5, 3))
            mu = np.fmax(mu, np.fmin(rng.uniform(0.05, 1), fz.trimf(u, [a, b, c])))
        if mu.sum() == 0:
            continue
        rows.append(mu)
    mu = np.array(rows)
    ours = defuzzify(u, mu, method)
    theirs = np.array([fz.defuzz(u, m, method) for m in mu])
    np.testing.assert_allclose(ours, theirs, atol=1e-6, rtol=0)
    assert len(rows) > 900


def _skfuzzy_mamdani(system, x):
    """The same inference written with scikit-fuzzy's primitives, one sample at a time."""
    var = system.outputs[0]
    u = np.linspace(*var.range, system.n_points)
    out = []
    ref_mf = {"trimf": fz.trimf, "trapmf": fz.trapmf, "gaussmf": lambda z, p: fz.gaussmf(z, p[1], p[0])}
    for xs in x:
        agg = np.zeros_like(u)
        for rule in system.rules:
            grades = []
            for j, idx in enumerate(rule.antecedent):
                if idx:
                    mf = system.inputs[j].mfs[abs(idx) - 1]
                    lo, hi = system.inputs[j].range
                    g = float(ref_mf[mf.kind](np.array([np.clip(xs[j], lo, hi)]), list(mf.params))[0])
                    grades.append(1 - g if idx < 0 else g)
            w = (min(grades) if rule.connection == "and" else max(grades)) * rule.weight
            omf = var.mfs[rule.consequent[0] - 1]
            agg = np.fmax(agg, np.fmin(w, ref_mf[omf.kind](u, list(omf.params))))
        out.append(fz.defuzz(u, agg, system.defuzz_method) if agg.sum() > 0 else np.mean(var.range))
    return np.array(out)


@pytest.mark.parametrize("method", DEFUZZ_MAMDANI)
def test_whole_mamdani_system_matches_scikit_fuzzy(method):
    base = load(FIXTURE)
    system = FuzzySystem(
        **{
            **base.to_dict(),
            "inputs": base.inputs,
            "outputs": base.outputs,
            "rules": base.rules,
            "defuzz_method": method,
            "n_points": 301,
        }
    )
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 11, size=(1500, 2))  # includes inputs outside the range (clipped)
    np.testing.assert_allclose(system.evaluate(x)[:, 0], _skfuzzy_mamdani(system, x), atol=1e-6)


def test_fis_fixture_round_trips(tmp_path):
    system = load(FIXTURE)
    assert [v.name for v in system.inputs] == ["service", "food"]
    assert system.rules[2] == Rule((3, 2), (3,), 0.8, "or")
    assert system.rules[3].antecedent == (-1, -1)
    again = parse_fis(to_fis(system))
    assert again == system
    for suffix in (".fis", ".json"):
        path = tmp_path / f"tipper{suffix}"
        save(system, path)
        assert load(path) == system
    x = np.random.default_rng(3).uniform(0, 10, size=(100, 2))
    np.testing.assert_array_equal(load(tmp_path / "tipper.json").evaluate(x), system.evaluate(x))


def test_sugeno_weighted_average_by_hand():
    inp = Variable("x", (0, 1), (MF("lo", "trimf", (0, 0, 1)), MF("hi", "trimf", (0, 1, 1))))
    out = Variable("y", (0, 10), (MF("a", "constant", (2.0,)), MF("b", "linear", (4.0, 1.0))))
    fis = FuzzySystem("s", "sugeno", (inp,), (out,), (Rule((1,), (1,)), Rule((2,), (2,))), defuzz_method="wtaver")
    x = np.array([0.0, 0.25, 1.0])
    # w_lo = 1 - x, w_hi = x; y = (w_lo·2 + w_hi·(4x + 1)) / 1
    np.testing.assert_allclose(fis.evaluate(x)[:, 0], (1 - x) * 2 + x * (4 * x + 1))


def test_thesis_systems_are_odd_and_decreasing():
    for axis in ("pitch", "yaw"):
        fis = thesis_system(axis)
        x = np.linspace(-1, 1, 2001)
        y = fis.evaluate(x)[:, 0]
        np.testing.assert_allclose(y, -y[::-1], atol=1e-12)
        assert np.all(np.diff(y) <= 1e-12) and y[0] > 0.5
        curve = fis.curve()
        xs = np.random.default_rng(4).uniform(-1.5, 1.5, 5000)
        assert np.abs(curve(xs) - fis.evaluate(xs)[:, 0]).max() < 1e-6


@pytest.mark.parametrize(
    "build, fragment",
    [
        (lambda: MF("a", "trimf", (1, 0, 2)), "non-decreasing"),
        (lambda: MF("a", "bellmf", (1, 2, 3)), "unknown type"),
        (lambda: MF("a", "gaussmf", (0, 1)), "sigma"),
        (lambda: Variable("v", (1, 0), (MF("a", "trimf", (0, 0, 1)),)), "lo < hi"),
        (lambda: parse_fis("[System]\nName='x'\n[Rules]\n1, 1 (1) : 1\n"), "needs inputs"),
        (lambda: parse_fis("junk"), "before the first"),
    ],
)
def test_malformed_systems_raise_clear_errors(build, fragment):
    with pytest.raises(FuzzyError, match=fragment):
        build()
