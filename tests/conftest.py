"""Shared fixtures (helpers that are not fixtures: ``tests/helpers.py``)."""

from __future__ import annotations

import pytest

from heli_mj import HeliParams, load_model


@pytest.fixture(scope="session")
def params() -> HeliParams:
    return HeliParams.from_model(load_model("thrust"))
