"""A process that survives a damaged cache: every fault injected into a private cache directory
ends in the right result (identical to a clean run), with one line on stderr saying what was
repaired."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from ssmc import codegen, examples
from ssmc.control import RobustController
from ssmc.simulate import simulate
from ssmc.systems import SSMCError, SSMCWarning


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


def test_every_truncation_at_a_line_boundary_fails_verification(private_cache):
    # the runs above repair a dozen cuts; here every cut at a line boundary is refused before import
    _run(examples.get("example2"))
    path = _module(private_cache)
    text = path.read_bytes()
    ends = np.cumsum([len(line) for line in text.splitlines(keepends=True)])[:-1]
    assert len(ends) > 100
    for c in ends:
        path.write_bytes(text[:c])
        assert not codegen._verified(path), c
    path.write_bytes(text)
    assert codegen._verified(path)


def test_a_cache_directory_deleted_during_a_run_is_recreated(private_cache, capfd):
    import shutil

    ex = examples.get("example2")
    clean = _run(ex)
    # deleted after the module was imported (the process goes on), then after a run (the next load)
    shutil.rmtree(private_cache)
    again = _run(ex)
    codegen._LOADED.clear()
    sys.modules.pop(_module_name(ex), None)
    shutil.rmtree(private_cache, ignore_errors=True)   # (still gone: nothing needed it since)
    third = _run(ex)
    assert _same(clean, again) and _same(clean, third)
    assert private_cache.is_dir() and _module(private_cache).exists()
    assert "Traceback" not in capfd.readouterr().err


def _module_name(ex):
    return f"ssmc_model_{codegen.model_key(ex.manifold)}_python"


def test_the_compiled_loop_survives_a_deleted_cache_directory(tmp_path):
    # numba: the module is imported, its directory deleted before the first (compiling) call and
    # again before the batch; the result is this process's own (same machine: bit for bit)
    code = ("import shutil, sys, warnings, json; warnings.simplefilter('ignore')\n"
            "from ssmc import codegen, examples, batch\n"
            "from ssmc.control import RobustController, UnitSMC\n"
            "from ssmc.simulate import simulate\n"
            "ex = examples.get('example2')\n"
            "codegen.load(ex.manifold, 'numba')\n"
            "shutil.rmtree(sys.argv[1])\n"
            "s = simulate(ex.manifold, RobustController(ex.default_transient((3.5, 1.5)), ex.q), (3.5, 1.5), 0.2).summary\n"
            "shutil.rmtree(sys.argv[1])\n"
            "b = batch.simulate_batch(ex.manifold, UnitSMC(ex.q), [[3.5, 1.5], [3.0, 1.0]], 0.2)\n"
            "print(json.dumps([s.final_state, b.final_x.tolist(), b.steps.tolist()]))\n")
    from ssmc import batch
    from ssmc.control import UnitSMC

    ex = examples.get("example2")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = simulate(ex.manifold, RobustController(ex.default_transient((3.5, 1.5)), ex.q), (3.5, 1.5), 0.2).summary
        b = batch.simulate_batch(ex.manifold, UnitSMC(ex.q), [[3.5, 1.5], [3.0, 1.0]], 0.2)
    here = json.dumps([s.final_state, b.final_x.tolist(), b.steps.tolist()])
    env = dict(os.environ, SSMC_CACHE_DIR=str(tmp_path / "cache"))
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path / "cache")], capture_output=True, text=True,
                       timeout=900, env=env)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert p.stdout.strip() == here


# ----------------------------------------------------------------------------- the memory budget
def test_the_record_plan_honours_the_budget():
    from ssmc.simulate import (_FINE, MIN_RECORDS, SEARCH_BYTES, _row_bytes, plan_records, record_bytes,
                               summary_bytes)

    n, m = 2, 1
    assert plan_records(1000, 1, n, m, 2 ** 31) == (1, 1001, None)
    per = record_bytes(n, m)
    budget = 10 ** 6
    k, rows, note = plan_records(10 ** 6, 1, n, m, budget)
    assert rows == 10 ** 6 // k + 1 and rows * per + summary_bytes(n, m, rows) <= budget
    assert plan_records(10 ** 6, k - 1, n, m, budget)[0] == k          # the smallest k that fits
    assert "recording one step in" in note and "977 KiB" in note and "taken over every step" in note
    # a coarser record_every asked for is kept
    assert plan_records(10 ** 6, 10 * k, n, m, budget)[:2] == (10 * k, 10 ** 6 // (10 * k) + 1)
    with pytest.raises(SSMCError, match=r"max_memory: 1000 B cannot hold .* give at least"):
        plan_records(10 ** 6, 1, n, m, 1000)
    plan = per + SEARCH_BYTES                  # a recorded step and the margin search's share of it
    least = (_FINE + 1) * plan + (MIN_RECORDS + 1) * (plan + _row_bytes(n, m))
    assert plan_records(10 ** 6, 1, n, m, least)[1] >= MIN_RECORDS


def _peak(fn):
    import tracemalloc

    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        fn()
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("kind", ["robust", "nominal", "smc near D"])
def test_a_thinned_run_keeps_its_verdict_within_the_budget(kind):
    from ssmc.control import NominalController, UnitSMC

    ex = examples.get("example2")
    # "smc near D" slides just inside D for seconds: many stretches of the margin search are
    # repeated, and each repeat must stay within the budget too
    x0 = (1.2, 0.7) if kind == "smc near D" else (2.0, 1.0)
    ctrl = {"robust": RobustController(ex.default_transient(x0), ex.q), "nominal": NominalController(ex.gamma),
            "smc near D": UnitSMC(ex.q)}[kind]

    def go(horizon, **kw):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always", SSMCWarning)
            tr = simulate(ex.manifold, ctrl, x0, horizon, **kw)
            tr.summary.hypotheses
        return tr, [str(x.message) for x in w if "recording one step in" in str(x.message)]

    full, notes = go(20.0)
    assert notes == [] and full.summary.notes == [] and full.summary.recorded_every == 1
    budget = 2 ** 20
    fixed = _peak(lambda: go(1e-3, max_memory=budget))          # what does not grow with the run
    peak = _peak(lambda: go(20.0, max_memory=budget))
    thin, notes = go(20.0, max_memory=budget)
    assert peak - fixed <= budget, (peak, fixed)
    s, f = thin.summary, full.summary
    assert len(notes) == 1 and s.notes == notes and s.recorded_every > 1 and s.margin_sampled_every == 1
    assert len(thin.t) <= 2 ** 20 // 88
    # the loop still checks every step: the same verdict, steps, final state and entry into D
    for key in ("verdict", "steps", "final_state", "entered_unsafe", "first_unsafe_time", "status", "reach_time"):
        assert getattr(s, key) == getattr(f, key), key
    # the margin is still over every step: the same number at the same time
    assert (s.min_barrier_margin, s.min_barrier_margin_time) == (f.min_barrier_margin, f.min_barrier_margin_time)
    np.testing.assert_array_equal(thin.x, full.x[::s.recorded_every])


def test_the_cli_refuses_a_budget_too_small_in_one_line():
    for size, msg in (("10KiB", "cannot hold this run's summary"), ("lots", "expected a size such as 2GiB"),
                      ("0", "must be between 1 byte")):
        p = subprocess.run([sys.executable, "-m", "ssmc", "simulate", "example2", "--x0", "3.5", "1.5",
                            "--max-memory", size], capture_output=True, text=True, timeout=600)
        assert p.returncode == 2 and p.stdout == "", p.stderr
        assert p.stderr.count("\n") == 1 and msg in p.stderr, p.stderr


def test_matplotlib_gets_a_private_config_dir_when_home_is_a_file(tmp_path):
    blocker = tmp_path / "home"
    blocker.write_text("x")
    env = {k: v for k, v in os.environ.items() if k not in ("MPLCONFIGDIR", "XDG_CONFIG_HOME")}
    env["HOME"] = str(blocker)
    p = subprocess.run([sys.executable, "-c", "import ssmc, matplotlib; print(matplotlib.get_configdir())"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0
    assert p.stderr.count("\n") == 1 and "matplotlib's config directory" in p.stderr, p.stderr
    assert "ssmc-matplotlib-" in p.stdout and os.path.isdir(p.stdout.strip())


def test_a_closed_pipe_ends_quietly():
    # ~30 KB of JSON: the reader closes the pipe after the first 8 KiB block, the writer's next
    # block meets the closed pipe
    p = subprocess.Popen([sys.executable, "-m", "ssmc", "map", "example2", "--controller", "smc", "--grid", "24",
                          "--horizon", "0.01", "--json", "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout.read(100)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=600) == 0 and "Traceback" not in err and "Exception" not in err, err


# the CLI without any writable cache: test_cli_with_an_unusable_cache_and_home above


def test_a_damaged_batch_driver_is_regenerated(private_cache, capfd):
    from ssmc import batch
    from ssmc.control import UnitSMC

    ex = examples.get("example2")
    X0 = [[3.5, 1.5], [3.0, 1.0]]
    batch._DRIVERS.clear()                 # (another test of this process may have built it elsewhere)
    clean = batch.simulate_batch(ex.manifold, UnitSMC(ex.q), X0, 0.05)
    (path,) = sorted(private_cache.glob("ssmc_batch_*.py"))
    text = path.read_bytes()
    capfd.readouterr()
    for label, content in (("truncated", text[: len(text) // 2]), ("empty", b""), ("garbage", b"\x00(" * 50)):
        path.write_bytes(content)
        batch._DRIVERS.clear()
        sys.modules.pop(path.stem, None)
        again = batch.simulate_batch(ex.manifold, UnitSMC(ex.q), X0, 0.05)
        assert np.array_equal(again.final_x, clean.final_x) and np.array_equal(again.steps, clean.steps), label
        err = capfd.readouterr().err
        assert err.count("\n") == 1 and "cached driver" in err and "regenerated" in err, (label, err)
    assert path.read_bytes() == text
