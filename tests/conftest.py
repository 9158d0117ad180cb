"""Shared fixtures for the ssmc unit tests.

Everything expensive is built once per session:

* the two paper examples (``ex2``, ``ex3``);
* closed-loop simulations, through the ``sim`` fixture: ``sim(example, controller, x0, dt)``
  runs once per distinct argument set and is then served from a cache.  Warnings emitted by
  the run (e.g. the SSMCWarning for ``x0 = (3.5, 1.5)``) are kept in ``tr.caught_warnings`` and
  not re-emitted, so tests that are about warnings call :func:`ssmc.simulate.simulate` directly.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from ssmc import examples
from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.simulate import simulate


@pytest.fixture(scope="session")
def ex2():
    return examples.get("example2")


@pytest.fixture(scope="session")
def ex3():
    return examples.get("example3")


@pytest.fixture(scope="session")
def sim(ex2, ex3):
    """``sim(name, kind, x0, dt=1e-4, horizon=None, **kw)`` -> cached Trajectory.

    ``name`` is "example2" or "example3"; ``kind`` is "robust" (the paper's phi for ``x0``),
    "nominal" or "smc".
    """
    cache = {}
    exs = {"example2": ex2, "example3": ex3}

    def run(name, kind, x0, dt=1e-4, horizon=None, **kw):
        key = (name, kind, tuple(float(v) for v in x0), float(dt), horizon, tuple(sorted(kw.items())))
        if key not in cache:
            ex = exs[name]
            if kind == "robust":
                ctrl = RobustController(ex.default_transient(x0), ex.q, gamma=ex.gamma)
            elif kind == "nominal":
                ctrl = NominalController(gamma=ex.gamma)
            elif kind == "smc":
                ctrl = UnitSMC(ex.q, gamma=ex.gamma)
            else:  # pragma: no cover - test-suite misuse
                raise KeyError(kind)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                tr = simulate(ex.manifold, ctrl, x0, ex.horizon if horizon is None else horizon, dt=dt, **kw)
            tr.caught_warnings = list(caught)
            cache[key] = tr
        return cache[key]

    return run


@pytest.fixture(scope="session")
def rng_points():
    """Deterministic uniform samples in a box: ``rng_points(bounds, count, seed)``."""

    def make(bounds, count, seed=0):
        b = np.asarray(bounds, dtype=float)
        rng = np.random.default_rng(seed)
        return rng.uniform(b[:, 0], b[:, 1], size=(count, len(b)))

    return make
