"""A cold start, on an empty cache: processes started together agree byte for byte, and damaged
numba cache files it leaves are recompiled with one line (the faults of tests/application/test_faults.py;
here because the two tests share one module-scoped cold start, which groups them on one worker)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _env(cache):
    # numba's own NUMBA_CACHE_DIR would move its files out of the cache this test damages
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    return dict(env, SSMC_CACHE_DIR=str(cache))


_SIMULATE = [sys.executable, "-m", "ssmc", "simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "0.3", "--json"]


@pytest.fixture(scope="module")
def cold_runs(tmp_path_factory):
    """Three processes started together on an empty cache (each may compile the loop); the cache
    they leave and their outputs serve the damaged-cache test too (one cold start, not two)."""
    cache = tmp_path_factory.mktemp("cold") / "cache"
    env = _env(cache)
    procs = [subprocess.Popen(_SIMULATE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for _ in range(3)]
    outs = [p.communicate(timeout=900) for p in procs]
    return cache, [p.returncode for p in procs], outs


@pytest.mark.slow
def test_three_processes_on_an_empty_cache_agree_byte_for_byte(cold_runs):
    cache, codes, outs = cold_runs
    assert codes == [0, 0, 0], [e for _, e in outs]
    assert outs[0][0] and outs[0][0] == outs[1][0] == outs[2][0]
    assert not any("Traceback" in e or "ssmc:" in e for _, e in outs), [e for _, e in outs]
    assert len(list(cache.glob("ssmc_model_*_numba.py"))) == 1


@pytest.mark.slow
def test_damaged_numba_cache_files_are_recompiled(cold_runs, tmp_path):
    # garbage index (.nbi) and empty data (.nbc) files: one line, then the same result as a clean run
    import shutil

    cache, codes, outs = cold_runs
    assert codes == [0, 0, 0]
    clean = outs[0][0]
    for pattern, content in (("*.nbi", b"garbage\n"), ("*.nbc", b"")):
        damaged = tmp_path / pattern[2:]
        shutil.copytree(cache, damaged)
        files = sorted((damaged / "__pycache__").glob(pattern))
        assert files
        for f in files:
            f.write_bytes(content)
        p = subprocess.run(_SIMULATE, capture_output=True, text=True, timeout=600,
                           env=_env(damaged))
        assert p.returncode == 0 and p.stdout == clean, p.stderr
        notes = [ln for ln in p.stderr.splitlines() if ln.startswith("ssmc:")]
        assert len(notes) == 1 and "did not load" in notes[0] and "recompiled" in notes[0], p.stderr
