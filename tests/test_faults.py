"""A process that survives a damaged cache: every fault injected into a private cache directory
ends in the right result (identical to a clean run), with one line on stderr saying what was
repaired."""
from __future__ import annotations

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from ssmc import codegen, examples
from ssmc.control import RobustController
from ssmc.simulate import simulate
from ssmc.systems import SSMCWarning


@pytest.fixture()
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMC_CACHE_DIR", str(tmp_path))
    codegen._LOADED.clear()
    yield tmp_path
    codegen._LOADED.clear()


def _run(ex, x0=(2.0, 1.0)):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return simulate(ex.manifold, RobustController(ex.default_transient(x0), ex.q), x0, 0.05, backend="python")


def _module(cache):
    (path,) = sorted(cache.glob("ssmc_model_*_python.py"))
    return path


def _same(a, b):
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("t", "x", "u", "sigma", "W0")) and \
        a.summary.as_dict() == b.summary.as_dict()


def test_damaged_modules_are_regenerated(private_cache, capfd):
    ex = examples.get("example2")
    clean = _run(ex)
    path = _module(private_cache)
    text = path.read_bytes()
    lines = np.cumsum([len(line) for line in text.splitlines(keepends=True)])
    cuts = sorted(set(int(c) for c in np.linspace(0, len(text) - 1, 12)) | {int(lines[len(lines) // 2])})
    faults = [("truncated at %d" % c, text[:c]) for c in cuts] + [("garbage", b"\x00\xff garbage(" * 40), ("empty", b"")]
    for label, content in faults:
        path.write_bytes(content)
        codegen._LOADED.clear()
        sys.modules.pop(path.stem, None)
        again = _run(ex)
        assert _same(clean, again), label
        err = capfd.readouterr().err
        assert err.count("\n") == 1 and "failed verification" in err, (label, err)
    assert path.read_bytes() == text        # the repaired module is the original, byte for byte


def test_a_verified_module_is_imported_without_notice(private_cache, capfd):
    ex = examples.get("example2")
    _run(ex)
    codegen._LOADED.clear()
    _run(ex)
    assert capfd.readouterr().err == ""


def test_an_unwritable_cache_falls_back(monkeypatch, capfd):
    # /proc cannot be written, not even by root (a chmod'ed directory can)
    monkeypatch.setenv("SSMC_CACHE_DIR", "/proc/ssmc-cache")
    codegen._LOADED.clear()
    try:
        s = _run(examples.get("example2")).summary
    finally:
        codegen._LOADED.clear()
        codegen._FALLBACK.clear()
    assert s.steps == 500
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "cache directory /proc/ssmc-cache is not usable" in err


def test_a_file_in_place_of_the_cache_falls_back(tmp_path, monkeypatch, capfd):
    blocker = tmp_path / "cache"
    blocker.write_text("not a directory")
    monkeypatch.setenv("SSMC_CACHE_DIR", str(blocker))
    codegen._LOADED.clear()
    try:
        ex = examples.get("example2")
        s = _run(ex).summary
    finally:
        codegen._LOADED.clear()
        codegen._FALLBACK.clear()
    assert s.verdict in ("safe and converged", "safe, not converged") and s.steps == 500
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and f"cache directory {blocker} is not usable" in err


def test_cli_with_an_unusable_cache_and_home(tmp_path):
    # a HOME that cannot be written and SSMC_CACHE_DIR under a file: one notice, the right answer
    blocker = tmp_path / "file"
    blocker.write_text("x")
    env = dict(os.environ, SSMC_CACHE_DIR=str(blocker / "cache"), HOME=str(blocker / "home"))
    p = subprocess.run([sys.executable, "-m", "ssmc", "simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "0.1",
                        "--json"], capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr and "is not usable" in p.stderr


def test_damaged_numba_cache_files_are_recompiled(tmp_path):
    # garbage index (.nbi) and empty data (.nbc) files: one line, then the same result as a clean run
    env = dict(os.environ, SSMC_CACHE_DIR=str(tmp_path))
    cmd = [sys.executable, "-m", "ssmc", "simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "0.2", "--json"]
    clean = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, check=True).stdout
    for pattern, content in (("*.nbi", b"garbage\n"), ("*.nbc", b"")):
        files = sorted((tmp_path / "__pycache__").glob(pattern))
        assert files
        for f in files:
            f.write_bytes(content)
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
        assert p.returncode == 0 and p.stdout == clean, p.stderr
        notes = [ln for ln in p.stderr.splitlines() if ln.startswith("ssmc:")]
        assert len(notes) == 1 and "did not load" in notes[0] and "recompiled" in notes[0], p.stderr
