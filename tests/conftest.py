"""Shared fixtures for the ssmc unit tests.

Everything expensive is built once per session:

* the two paper examples (``ex2``, ``ex3``);
* closed-loop simulations, through the ``sim`` fixture: ``sim(example, controller, x0, dt)``
  runs once per distinct argument set and is then served from a cache.  Warnings emitted by
  the run (e.g. the SSMCWarning for ``x0 = (3.5, 1.5)``) are kept in ``tr.caught_warnings`` and
  not re-emitted, so tests that are about warnings call :func:`ssmc.simulate.simulate` directly.

Under pytest-xdist (``make unit-test`` runs ``-n 2 --dist loadgroup``) a module-scoped fixture
would be built once on *each* worker that runs a test of its module.  So the tests of a file
that defines a module- (or class-) scoped fixture run together on one worker; the tests of the
other files are spread one by one, which keeps both workers busy: xdist's public
``xdist_group`` mark, added by ``pytest_collection_modifyitems`` below.
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from ssmc import examples
from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.simulation import simulate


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


@pytest.fixture()
def cli_main(capsys):
    """``cli_main(*argv)`` -> ``(exit status, stdout, stderr)`` of ``ssmc.cli.main(argv)`` run in this
    process, its streams captured: what ``python -m ssmc ARGV`` exits with and prints, without the
    cost of a new interpreter (imports, the sympy build of an example, loading the compiled loop).
    argparse's own refusals leave ``parse_args`` through ``SystemExit``; its code is the status.
    What ``main`` changes in the process is undone after each call: its one-line warning printer
    (``warnings.showwarning``) and the book's matplotlib style (``map --out``).  The tests of
    ``tests/application/test_cli.py`` and ``tests/application/test_cli_map.py`` keep one real ``python -m ssmc`` per command."""
    from ssmc import cli     # (before matplotlib: ssmc chooses matplotlib's config directory)
    import matplotlib

    def run(*argv):
        capsys.readouterr()                          # what an earlier call printed is not this one's
        with warnings.catch_warnings(), matplotlib.rc_context():
            try:
                rc = cli.main([str(a) for a in argv])
            except SystemExit as exc:
                rc = exc.code
        out, err = capsys.readouterr()
        return rc, out, err

    return run


# --------------------------------------------------------------------------- xdist scheduling
_MODULE_FIXTURE = re.compile(r"@pytest\.fixture\([^)]*scope\s*=\s*[\"'](module|class|package)[\"']")
_shares = {}


def _shares_a_module_fixture(path):
    if path not in _shares:
        try:
            _shares[path] = bool(_MODULE_FIXTURE.search(path.read_text(encoding="utf8")))
        except OSError:
            _shares[path] = False
    return _shares[path]


def pytest_collection_modifyitems(config, items):
    """Under ``--dist loadgroup``: the tests of a file that defines a module- (or class-)
    scoped fixture carry xdist's public ``xdist_group`` mark (the file's path), so the fixture
    is built on one worker only; the tests of the other files are spread one by one."""
    for item in items:
        path = Path(str(item.path))
        if _shares_a_module_fixture(path) and not any(True for _ in item.iter_markers("xdist_group")):
            item.add_marker(pytest.mark.xdist_group(path.name))
