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
from ssmc.simulation import simulate
from ssmc.errors import SSMCError, SSMCWarning


@pytest.fixture()
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMC_CACHE_DIR", str(tmp_path))
    codegen.cache.clear()
    yield tmp_path
    codegen.cache.clear()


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


@pytest.mark.slow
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
        codegen.cache.clear()
        sys.modules.pop(path.stem, None)
        again = _run(ex)
        assert _same(clean, again), label
        err = capfd.readouterr().err
        assert err.count("\n") == 1 and "failed verification" in err, (label, err)
    assert path.read_bytes() == text        # the repaired module is the original, byte for byte


def test_a_verified_module_is_imported_without_notice(private_cache, capfd):
    ex = examples.get("example2")
    _run(ex)
    codegen.cache.clear()
    _run(ex)
    assert capfd.readouterr().err == ""


def _run_with_cache(monkeypatch, where):
    """Example 2's short run with ``SSMC_CACHE_DIR`` at ``where``, this process's module and
    fallback caches cleared before and after (so the cache directory is looked at afresh)."""
    monkeypatch.setenv("SSMC_CACHE_DIR", str(where))
    codegen.cache.clear()
    try:
        return _run(examples.get("example2")).summary
    finally:
        codegen.cache.clear()


def test_an_unwritable_cache_falls_back(monkeypatch, capfd):
    # /proc cannot be written, not even by root (a chmod'ed directory can)
    s = _run_with_cache(monkeypatch, "/proc/ssmc-cache")
    assert s.steps == 500
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "cache directory /proc/ssmc-cache is not usable" in err


def test_a_file_in_place_of_the_cache_falls_back(tmp_path, monkeypatch, capfd):
    blocker = tmp_path / "cache"
    blocker.write_text("not a directory")
    s = _run_with_cache(monkeypatch, blocker)
    assert s.verdict in ("safe and converged", "safe, not converged") and s.steps == 500
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and f"cache directory {blocker} is not usable" in err


@pytest.mark.slow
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
        assert not codegen.verified(path), c
    path.write_bytes(text)
    assert codegen.verified(path)


def test_a_cache_directory_deleted_during_a_run_is_recreated(private_cache, capfd):
    import shutil

    ex = examples.get("example2")
    clean = _run(ex)
    # deleted after the module was imported (the process goes on), then after a run (the next load)
    shutil.rmtree(private_cache)
    again = _run(ex)
    codegen.cache.clear()
    sys.modules.pop(_module_name(ex), None)
    shutil.rmtree(private_cache, ignore_errors=True)   # (still gone: nothing needed it since)
    third = _run(ex)
    assert _same(clean, again) and _same(clean, third)
    assert private_cache.is_dir() and _module(private_cache).exists()
    assert "Traceback" not in capfd.readouterr().err


def _module_name(ex):
    return f"ssmc_model_{codegen.model_key(ex.manifold)}_python"


@pytest.mark.slow
def test_the_compiled_loop_survives_a_deleted_cache_directory(tmp_path):
    # numba: the module is imported, its directory deleted before the first (compiling) call and
    # again before the batch; the result is this process's own (same machine: bit for bit)
    code = ("import shutil, sys, warnings, json; warnings.simplefilter('ignore')\n"
            "from ssmc import codegen, examples, batch\n"
            "from ssmc.control import RobustController, UnitSMC\n"
            "from ssmc.simulation import simulate\n"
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
    from ssmc.polygon import FINE, SEARCH_BYTES
    from ssmc.records import MIN_RECORDS, row_bytes, plan_records, record_bytes, summary_bytes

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
    least = (FINE + 1) * plan + (MIN_RECORDS + 1) * (plan + row_bytes(n, m))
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


@pytest.mark.slow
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


@pytest.mark.slow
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
    p = subprocess.run([sys.executable, "-c", "import ssmc.plotting, matplotlib; print(matplotlib.get_configdir())"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0
    assert p.stderr.count("\n") == 1 and "matplotlib's config directory" in p.stderr, p.stderr
    assert "ssmc-matplotlib-" in p.stdout
    assert not os.path.exists(p.stdout.strip())      # private, and removed when the process ends


@pytest.mark.slow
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


@pytest.mark.slow
def test_a_damaged_module_is_regenerated_for_a_batch(private_cache, capfd):
    # the batch's parallel driver is part of the generated module: one sealed file, one repair
    from ssmc import batch
    from ssmc.control import UnitSMC

    ex = examples.get("example2")
    X0 = [[3.5, 1.5], [3.0, 1.0]]
    codegen.cache.clear()                 # (another test of this process may have built it elsewhere)
    clean = batch.simulate_batch(ex.manifold, UnitSMC(ex.q), X0, 0.05)
    assert sorted(p.name for p in private_cache.glob("*.py")) == [f"ssmc_model_{codegen.model_key(ex.manifold)}_numba.py"]
    (path,) = sorted(private_cache.glob("ssmc_model_*_numba.py"))
    text = path.read_bytes()
    capfd.readouterr()
    # one fault: every kind of damage goes through the same seal check, which
    # test_damaged_modules_are_regenerated drives through 15 of them; each repair here costs a
    # numba compilation of the batch driver
    for label, content in (("truncated", text[: len(text) // 2]),):
        path.write_bytes(content)
        codegen.cache.clear()
        sys.modules.pop(path.stem, None)
        again = batch.simulate_batch(ex.manifold, UnitSMC(ex.q), X0, 0.05)
        assert np.array_equal(again.final_x, clean.final_x) and np.array_equal(again.steps, clean.steps), label
        err = capfd.readouterr().err
        assert err.count("\n") == 1 and "cached module" in err and "regenerated" in err, (label, err)
    assert path.read_bytes() == text


# ---------------------------------------------------------------------------------------------
# Round two: signals, full disks, Dask that never answers, sizes the machine cannot hold,
# tracebacks and messages that named the wrong thing.
# ---------------------------------------------------------------------------------------------
import contextlib
import errno
import signal
import socket
import threading

from pathlib import Path

from ssmc import batch, batch_job, cluster, files, maps


def _tmp_leftovers(*dirs):
    return sorted(p.name for d in dirs for p in Path(d).iterdir() if ".tmp" in p.name)


@contextlib.contextmanager
def _full_tmpfs(tmp_path, size="256k", leave=0):
    """A small tmpfs filled to within ``leave`` bytes (root only; skipped otherwise)."""
    mnt = tmp_path / "full"
    mnt.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
                                           capture_output=True).returncode != 0:
        pytest.skip("a full disk needs a small tmpfs, and mounting one needs root")
    try:
        with open(mnt / "filler", "wb", buffering=0) as f:
            with contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * 4096)
        if leave:
            os.truncate(mnt / "filler", max(0, os.path.getsize(mnt / "filler") - leave))
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_an_interrupted_or_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "map.svg"
    target.write_bytes(b"old")
    real_write = os.write
    for fault in (KeyboardInterrupt(), OSError(errno.ENOSPC, "No space left on device")):
        def write(fd, data, fault=fault):
            real_write(fd, bytes(data[: len(data) // 2]))
            raise fault
        monkeypatch.setattr(files.os, "write", write)
        with pytest.raises(type(fault)) as info:
            files.write_atomic(target, b"new" * 1000)
        monkeypatch.setattr(files.os, "write", real_write)
        assert target.read_bytes() == b"old" and _tmp_leftovers(tmp_path) == []
        if isinstance(fault, OSError):
            assert info.value.filename == str(target)
    files.write_atomic(target, b"new")
    assert target.read_bytes() == b"new" and _tmp_leftovers(tmp_path) == []


def test_a_write_through_a_symbolic_link_replaces_the_file_it_names_and_keeps_its_mode(tmp_path):
    (tmp_path / "real.svg").write_bytes(b"old")
    (tmp_path / "real.svg").chmod(0o600)
    (tmp_path / "link.svg").symlink_to("real.svg")
    files.write_atomic(tmp_path / "link.svg", b"new")
    assert (tmp_path / "link.svg").is_symlink() and (tmp_path / "real.svg").read_bytes() == b"new"
    assert (tmp_path / "real.svg").stat().st_mode & 0o777 == 0o600 and _tmp_leftovers(tmp_path) == []


def test_a_write_into_a_vanished_directory_names_the_users_file(tmp_path):
    with pytest.raises(FileNotFoundError) as info:
        files.write_atomic(tmp_path / "gone" / "fig5.svg", b"x")
    assert info.value.filename == str(tmp_path / "gone" / "fig5.svg")


def test_a_dangling_link_as_out_is_refused_before_the_map_runs(tmp_path, cli_main):
    (tmp_path / "m.png").symlink_to(tmp_path / "nodir" / "m.png")
    rc, out, err = cli_main("map", "example2", "--controller", "nominal", "--grid", "3", "--out", str(tmp_path / "m.png"))
    assert rc == 2 and out == "" and "does not exist" in err and err.count("\n") == 1, err


def test_a_full_disk_keeps_the_old_map_figure_and_still_prints_the_map(tmp_path, cli_main):
    with _full_tmpfs(tmp_path, leave=6000) as mnt:
        old = mnt / "map.svg"
        old.write_bytes(b"<svg/>\n")
        for extra in ([], ["--json"]):
            rc, out, err = cli_main("map", "example2", "--controller", "nominal", "--grid", "4", "--horizon", "0.05",
                                    "--no-progress", "--out", str(old), *extra)
            assert rc == 2 and err.count("\n") == 1, err
            assert "could not be written" in err and "No space left on device" in err and str(old) in err
            assert old.read_bytes() == b"<svg/>\n" and _tmp_leftovers(mnt) == []
            if extra:
                assert len(json.loads(out)["excluded"]) == 16
            else:
                assert "cells simulated" in out


@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130), (signal.SIGHUP, 129)])
def test_a_signal_during_a_write_ends_in_one_line_and_leaves_no_cut_file(tmp_path, cli_main, monkeypatch, sig, status):
    # the signal arrives while the figure's bytes are being written: the handler raises at the
    # next bytecode, the temporary file is removed, the old file stays
    target = tmp_path / "map.svg"
    target.write_bytes(b"<svg/>\n")
    real_write = os.write

    def write(fd, data):
        n = real_write(fd, bytes(data[:100]))
        os.kill(os.getpid(), sig)
        return n
    monkeypatch.setattr(files.os, "write", write)
    # as a terminal starts us: under nohup SIGHUP is ignored, and the command line keeps it so
    inherited = signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)
    try:
        before = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGHUP))
        rc, out, err = cli_main("map", "example2", "--controller", "nominal", "--grid", "3", "--horizon", "0.05",
                                "--no-progress", "--out", str(target))
        after = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGHUP))
    finally:
        signal.signal(sig, inherited)
    assert rc == status and err.strip().splitlines()[-1].startswith(f"ssmc: interrupted ({sig.name})"), err
    assert "Traceback" not in err and target.read_bytes() == b"<svg/>\n" and _tmp_leftovers(tmp_path) == []
    assert after == before   # handlers restored


@pytest.mark.slow
def test_ctrl_c_during_a_run_is_one_line_and_status_130():
    # a whole process, its whole group signalled, as a terminal's Ctrl-C does
    # SIGINT at its default, as in a terminal: a suite started in the background (`make test &`)
    # passes SIGINT on ignored, and the command rightly keeps an inherited ignore (as for nohup)
    p = subprocess.Popen([sys.executable, "-m", "ssmc", "simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "3000"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        first = p.stderr.readline()          # the P.2 warning, printed before the loop starts
        assert first.startswith("warning: "), first
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130 and out == "" and err.strip() == "ssmc: interrupted (SIGINT); no partial file left behind", err


def test_a_full_cache_falls_back_and_leaves_no_partial_file(tmp_path, monkeypatch, capfd):
    with _full_tmpfs(tmp_path, size="1m", leave=8192) as mnt:
        s = _run_with_cache(monkeypatch, mnt / "cache")
        assert s.steps == 500
        err = capfd.readouterr().err
        assert err.count("\n") == 1 and f"cache directory {mnt / 'cache'} is not usable" in err and "free" in err, err
        assert sorted(p.name for p in mnt.rglob("*") if p.is_file()) == ["filler"]


def test_a_cache_that_fills_during_a_write_falls_back_and_removes_the_partial_file(tmp_path, monkeypatch, capfd):
    # the free-space check passed, the disk filled meanwhile: the module's write fails half-way
    with _full_tmpfs(tmp_path, size="1m", leave=16384) as mnt:
        monkeypatch.setattr(codegen.store, "MIN_FREE_BYTES", 0)
        s = _run_with_cache(monkeypatch, mnt / "cache")
        assert s.steps == 500
        err = capfd.readouterr().err
        assert err.count("\n") == 1 and "No space left on device" in err and "using" in err, err
        assert [p.name for p in (mnt / "cache").iterdir() if p.is_file()] == []


def test_a_silent_listener_and_a_foreign_server_are_refused_in_one_line():
    def serve(reply):
        srv = socket.socket()
        srv.bind(("127.0.0.1", 0))
        srv.listen()

        def loop():
            with contextlib.suppress(OSError):
                conn, _ = srv.accept()
                if reply:
                    conn.sendall(reply)
                threading.Event().wait(3)
                conn.close()
        threading.Thread(target=loop, daemon=True).start()
        return srv, f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    for address, fragment in (("tcp://127.0.0.1:99999", "the port must be between 1 and 65535, got 99999"),
                              ("inproc://x", "names a scheduler inside one process"),
                              ("::1", "write an IPv6 address in brackets")):
        with pytest.raises(SSMCError, match=r"^scheduler: ") as info:
            with cluster.connect(scheduler=address, timeout=0.5):
                pass
        assert fragment in str(info.value)
    for reply, fragment in ((b"", "accepted the connection but sent nothing in 0.5 s"),
                            (b"HTTP/1.0 400 Bad Request\r\n\r\n", "answered, but not as a Dask scheduler does")):
        srv, address = serve(reply)
        with srv, pytest.raises(SSMCError, match=r"^scheduler: ") as info:
            with cluster.connect(scheduler=address, timeout=0.5):
                pass
        assert fragment in str(info.value) and address in str(info.value) and "\n" not in str(info.value)


@pytest.mark.slow
def test_a_cluster_that_loses_its_last_worker_ends_in_one_error():
    import distributed
    from ssmc.control import RobustController

    ex = examples.get("example2")
    job = batch_job.prepare(ex.manifold, RobustController(ex.default_transient((3.5, 1.5)), ex.q), [[3.5, 1.5]] * 400, 30.0)
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1, dashboard_address=":0") as lc, \
            distributed.Client(lc) as client:
        threading.Timer(0.5, lambda: lc.scale(0)).start()
        with pytest.raises(SSMCError, match=r"has had no worker for 1 s \(the last one was lost\)") as info:
            batch.run_jobs([job], client=client, chunks=1, no_workers_timeout=1)
    assert client.scheduler is None or "\n" not in str(info.value)


def test_a_map_too_large_for_the_budget_is_refused_with_the_largest_grid_that_fits():
    ex3 = examples.get("example3")
    with pytest.raises(SSMCError, match=r"^k: a 2000 x 2000 x 2000 grid of example3 \(nominal\) needs about") as info:
        maps.safety_map(ex3, "nominal", [(-1, 5), (-1, 5), (-1, 5)], 2000, horizon=0.01)
    fit = int(str(info.value).split("the largest grid that fits is k ")[1].split(";")[0])
    budget = 2 * 2 ** 30
    assert maps.map_bytes(3, 2, "nominal", fit) <= budget < maps.map_bytes(3, 2, "nominal", fit + 1)
    with pytest.raises(SSMCError, match=r"^max_memory: .* is more than this machine's memory"):
        maps.safety_map(ex3, "nominal", [(-1, 5), (-1, 5), (-1, 5)], 4, max_memory=2 ** 60)
    with pytest.raises(SSMCError, match=r"^max_memory: a batch of 100,000 runs needs about"):
        batch.simulate_batch(ex3.manifold, _nominal(), np.full((100_000, 3), 3.0), 0.01, max_memory=2 ** 20)


def _nominal():
    from ssmc.control import NominalController

    return NominalController()


@pytest.mark.slow
@pytest.mark.parametrize("name, kind, k", [("example2", "nominal", 40), ("example3", "nominal", 9),
                                           ("example2", "robust", 6)])
def test_the_map_memory_estimate_bounds_what_a_map_allocates(name, kind, k):
    import tracemalloc

    from ssmc.cli_map import default_bounds

    ex = examples.get(name)
    b = default_bounds(ex)
    maps.safety_map(ex, kind, b, 3, horizon=0.01)          # compiled and designed once, outside the count
    tracemalloc.start()
    try:
        maps.safety_map(ex, kind, b, k, horizon=0.01)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    est = maps.map_bytes(ex.system.n, ex.system.m, kind, k)
    assert peak <= est <= 4 * peak, (peak, est)


@pytest.mark.parametrize("args, fragment", [
    (["--bounds", "-1e308", "1.7e308", "-1", "1"], "--bounds: the pair of x1, -1e+308 1.7e+308, is wider than the "
                                                   "largest float"),
    (["--bounds", "1.99", "2.01", "-0.01", "0.01"], "--bounds: all 9 grid points lie in the closure of D"),
    (["--grid", "20000"], "--grid: a 20000 x 20000 grid of example2 (smc) needs about"),
    (["--max-memory", "1T"], "--max-memory: 1 TiB is more than this machine's memory"),
])
def test_map_messages_name_what_the_user_gave(cli_main, args, fragment):
    base = {"--grid": "3"}
    argv = ["map", "example2", "--controller", "smc", "--horizon", "0.05", "--no-progress"]
    if "--grid" not in args:
        argv += ["--grid", base["--grid"]]
    rc, out, err = cli_main(*argv, *args)
    assert rc == 2 and out == "" and err.count("\n") == 1 and fragment in err, err


@pytest.mark.slow
def test_warnings_are_printed_under_W_error_and_a_closed_stdout_is_refused():
    cmd = [sys.executable, "-W", "error", "-m", "ssmc", "simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "0.05"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "verdict:" in p.stdout, p.stderr
    assert p.stderr.startswith("warning: ") and "P.2 fails" in p.stderr and "Traceback" not in p.stderr
    p = subprocess.run(cmd[:1] + cmd[3:], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=300,
                       preexec_fn=lambda: os.close(1))
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "standard output is closed" in p.stderr, p.stderr


@pytest.mark.slow
def test_import_ssmc_and_check_need_no_temporary_directory(tmp_path):
    # tempfile finds no usable directory at all; HOME is a file, so matplotlib's place is unusable too
    blocker = tmp_path / "home"
    blocker.write_text("x")
    code = ("import tempfile\n"
            "def none(*a, **k): raise FileNotFoundError(2, 'No usable temporary directory found')\n"
            "real = tempfile.mkstemp\n"
            "tempfile.mkstemp = lambda *a, dir=None, **k: real(*a, dir=dir, **k) if dir else none()\n"
            "tempfile.mkdtemp = tempfile.gettempdir = none\n"
            "import ssmc, ssmc.cli, sys\n"
            "sys.exit(ssmc.cli.main(['check', '--json']))\n")
    env = {k: v for k, v in os.environ.items() if k not in ("MPLCONFIGDIR", "XDG_CONFIG_HOME")}
    env.update(HOME=str(blocker), SSMC_CACHE_DIR=codegen.cache_dir())   # the usual cache: check is warm
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0 and p.stderr == "", p.stderr
    assert len(json.loads(p.stdout)) > 20


def test_a_stamp_that_is_a_directory_is_one_line(tmp_path):
    (tmp_path / "_build" / ".nbval-verified").mkdir(parents=True)
    script = Path(__file__).resolve().parents[2] / ".ci" / "verify_stamp.py"
    for action in (["check"], ["run"], ["ensure"]):
        tail = [] if action == ["check"] else ["--", "true"]
        p = subprocess.run([sys.executable, str(script), *action, "--root", str(tmp_path), *tail], capture_output=True,
                           text=True, timeout=60)
        assert p.returncode == 2 and p.stdout == "" and p.stderr.count("\n") == 1, (action, p.stderr)
        assert "_build/.nbval-verified is not a file" in p.stderr


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no SIGHUP on this platform")
def test_a_hangup_ignored_by_who_started_us_stays_ignored(tmp_path, cli_main, monkeypatch):
    # under nohup SIGHUP is ignored when the command starts: a hangup during the write changes nothing
    target = tmp_path / "map.svg"
    real_write = os.write

    def write(fd, data):
        n = real_write(fd, data)
        os.kill(os.getpid(), signal.SIGHUP)
        return n
    monkeypatch.setattr(files.os, "write", write)
    inherited = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        rc, out, err = cli_main("map", "example2", "--controller", "nominal", "--grid", "3", "--horizon", "0.05",
                                "--no-progress", "--out", str(target))
        still = signal.getsignal(signal.SIGHUP)
    finally:
        signal.signal(signal.SIGHUP, inherited)
    assert rc == 0 and still is signal.SIG_IGN and "interrupted" not in err, err
    assert target.read_bytes().rstrip().endswith(b"</svg>") and _tmp_leftovers(tmp_path) == []
