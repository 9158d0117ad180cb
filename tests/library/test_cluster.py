"""Batches and maps on Dask (ssmc.cluster): the same numbers as the local path, bit for bit.

* a small map of each controller on a ``LocalCluster(n_workers=2, processes=True)`` equals the
  local map cell by cell (verdicts at both steps, every array of both BatchResults, the design);
* ``simulate_batch`` gives the same result for any chunk size, and reports every chunk;
* workers with an empty cache of their own build the loop from the shipped source alone;
* without a client nothing imports Dask; bad clients, chunks and shipped sources are refused.
"""
from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from ssmc import batch, codegen, maps
from ssmc.control import UnitSMC
from ssmc.errors import SSMCError, SSMCWarning

distributed = pytest.importorskip("distributed")

SMALL = [(0.9, 3.1), (-1.1, 1.6)]   # the window of tests/library/test_maps.py: every verdict of interest
HORIZON = 2.0

RESULT_FIELDS = ("x0", "entered_unsafe", "first_unsafe_time", "min_level", "final_norm", "final_x", "steps",
                 "status", "reach_time", "ended_outside")


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=":0") as lc, distributed.Client(lc) as c:
        yield c


def _assert_same_result(a, b):
    for f in RESULT_FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype, f
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f
    for f in ("dt", "horizon", "conv_tol", "convergence_radius"):
        assert getattr(a, f) == getattr(b, f), f


@pytest.mark.slow
@pytest.mark.parametrize("kind", maps.KINDS)
def test_dask_map_equals_local_map(ex2, client, kind):
    local = maps.safety_map(ex2, kind, SMALL, 6, horizon=HORIZON)
    seen = []
    dist = maps.safety_map(ex2, kind, SMALL, 6, horizon=HORIZON, client=client,
                           progress=lambda stage, done, total: seen.append((stage, done, total)))
    assert np.array_equal(local.points, dist.points) and np.array_equal(local.excluded, dist.excluded)
    assert np.array_equal(local.verdict, dist.verdict)
    assert np.array_equal(local.verdict_half, dist.verdict_half)
    _assert_same_result(local.result, dist.result)
    _assert_same_result(local.result_half, dist.result_half)
    if kind == "robust":
        assert np.array_equal(local.ratio, dist.ratio, equal_nan=True)
    assert local.counts() == dist.counts()
    # one report per completed chunk, counted up to the total, per stage
    stages = ["design", "map"] if kind == "robust" else ["map"]
    assert [s for s in dict.fromkeys(st for st, _, _ in seen)] == stages
    for st in stages:
        done = [d for s, d, _ in seen if s == st]
        total = {t for s, _, t in seen if s == st}
        assert len(total) == 1 and done == list(range(1, total.pop() + 1))
        assert len(done) > 2   # really split


@pytest.mark.slow
@pytest.mark.parametrize("chunks", [1, 5, 1000])
def test_simulate_batch_any_chunk_size(ex2, client, chunks):
    pts, _ = batch.grid(SMALL, 5)
    pts = pts[ex2.energy.cbf.unsafe.level_value(pts) > 0]
    ctrl = UnitSMC(q=ex2.q)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        local = batch.simulate_batch(ex2.manifold, ctrl, pts, 1.0)
        seen = []
        dist = batch.simulate_batch(ex2.manifold, ctrl, pts, 1.0, client=client, chunks=chunks,
                                    progress=lambda *a: seen.append(a))
    _assert_same_result(local, dist)
    assert len(seen) == -(-len(pts) // chunks)


@pytest.mark.slow
def test_workers_build_the_loop_from_the_shipped_source(ex2, tmp_path):
    """A worker whose cache is empty (its own SSMC_CACHE_DIR) writes, verifies and compiles the
    module (one worker: the compilation is the cost, and two workers are the fixture's)."""
    wcache = tmp_path / "worker-cache"
    local = maps.safety_map(ex2, "smc", SMALL, 4, horizon=0.5)
    with distributed.LocalCluster(n_workers=1, processes=True, threads_per_worker=1, dashboard_address=":0",
                                  env={"SSMC_CACHE_DIR": str(wcache)}) as lc, distributed.Client(lc) as c:
        dist = maps.safety_map(ex2, "smc", SMALL, 4, horizon=0.5, client=c)
        dirs = set(c.run(lambda: __import__("ssmc.codegen").codegen.cache_dir()).values())
    assert dirs == {str(wcache)}
    name, text = codegen.module_text(ex2.manifold)
    assert (wcache / f"{name}.py").read_text() == text
    assert sorted(p.name for p in wcache.glob("*.py")) == [f"{name}.py"]   # the driver is part of the module
    assert np.array_equal(local.verdict, dist.verdict)
    _assert_same_result(local.result, dist.result)
    _assert_same_result(local.result_half, dist.result_half)


@pytest.mark.slow
def test_no_dask_without_a_client():
    code = ("import sys, warnings\n"
            "from ssmc import batch, examples, maps\n"
            "ex = examples.get('example2')\n"
            "warnings.simplefilter('ignore')\n"
            "m = maps.safety_map(ex, 'smc', [(0.9, 3.1), (-1.1, 1.6)], 3, horizon=0.05)\n"
            "print([k for k in sys.modules if k.split('.')[0] in ('dask', 'distributed')])\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout.replace("'", '"')) == []


def test_install_refuses_foreign_or_damaged_sources(ex2):
    name, text = codegen.module_text(ex2.manifold)
    assert text.startswith("# ssmc-source-sha256: ")
    with pytest.raises(SSMCError, match="not a generated module's name"):
        codegen.install("os", text)
    with pytest.raises(SSMCError, match="does not match its seal"):
        codegen.install(name, text.replace("def run(", "def run_(", 1))
    with pytest.raises(SSMCError, match="does not match its seal"):
        codegen.install(name, text[: len(text) // 2])
    assert codegen.install(name, text) is codegen.load(ex2.manifold)


def test_bad_client_and_chunks_are_refused(ex2):
    pts = np.array([[3.0, 1.0]])
    with pytest.raises(SSMCError, match="client: expected a distributed.Client"):
        batch.simulate_batch(ex2.manifold, UnitSMC(q=ex2.q), pts, 0.01, client="tcp://127.0.0.1:8786")
    with pytest.raises(SSMCError, match="chunks: splits a batch"):
        batch.simulate_batch(ex2.manifold, UnitSMC(q=ex2.q), pts, 0.01, chunks=4)
    with pytest.raises(SSMCError, match="client: expected a distributed.Client"):
        maps.safety_map(ex2, "smc", SMALL, 3, horizon=0.01, client=object())


def test_bad_chunks_with_a_client(ex2, client):
    with pytest.raises(SSMCError, match="chunks: must be between 1 and"):
        batch.simulate_batch(ex2.manifold, UnitSMC(q=ex2.q), np.array([[3.0, 1.0]]), 0.01, client=client, chunks=0)


@pytest.mark.slow
def test_unreachable_scheduler_is_one_error_naming_it():
    from ssmc import cluster

    with pytest.raises(SSMCError, match=r"scheduler: cannot connect to tcp://127.0.0.1:1 \(") as info:
        with cluster.connect(scheduler="tcp://127.0.0.1:1", timeout=1):
            pass
    assert "\n" not in str(info.value)
