"""Shared fixtures: Table 5-1 as the thesis prints it (the oracle for read-back tests)."""

from __future__ import annotations

import pytest

from heli_mj import HeliParams, load_model

# Thesis Table 5-1 (and Appendix B for the voltage limits), typed here only as
# the test oracle: the code reads these numbers from mjcf/heli2dof.xml.
TABLE_5_1 = {
    "Jp": 0.0384,
    "Jy": 0.0432,
    "Bp": 0.800,
    "By": 0.318,
    "Kpp": 0.204,
    "Kyy": 0.072,
    "Kpy": 0.0068,
    "Kyp": 0.0219,
    "m": 1.3872,
    "l_cm": 0.186,
    "g": 9.81,
    "Vp_max": 25.0,
    "Vy_max": 15.0,
}


@pytest.fixture(scope="session")
def params() -> HeliParams:
    return HeliParams.from_model(load_model("thrust"))


def write_scenario(directory, name: str = "short", base: str = "thesis_sine", **changes) -> str:
    """A preset with some fields changed, written as TOML in ``directory``; returns its path."""
    from heli_mj import scenario as S

    path = directory / f"{name}.toml"
    path.write_text(S.load(base).replace(name=name, **changes).to_toml())
    return str(path)
