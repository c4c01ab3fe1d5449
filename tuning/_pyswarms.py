"""Import and construct pyswarms without letting it touch the user's logging or cwd.

pyswarms 1.3 builds a ``Reporter`` at import and in every optimiser; each one
calls ``logging.config.dictConfig`` with a config that replaces the root
handlers and writes ``report.log`` in the working directory, unless the
environment variable ``LOG_CFG`` names a YAML config. :func:`quiet` points
``LOG_CFG`` at an incremental no-op config for the duration and restores the
variable afterwards.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

_CFG = Path(__file__).resolve().parent / "data" / "pyswarms_logging.yaml"


@contextlib.contextmanager
def quiet():
    old = os.environ.get("LOG_CFG")
    os.environ["LOG_CFG"] = str(_CFG)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("LOG_CFG", None)
        else:
            os.environ["LOG_CFG"] = old


def global_best_pso(**kwargs):
    """``pyswarms.single.GlobalBestPSO(**kwargs)``, built quietly."""
    with quiet():
        from pyswarms.single import GlobalBestPSO

        return GlobalBestPSO(**kwargs)


def backend():
    """``(compute_pbest,)`` from pyswarms' backend, imported quietly."""
    with quiet():
        from pyswarms.backend.operators import compute_pbest

    return compute_pbest
