"""Batches and maps on a ``dask.distributed`` cluster: chunks of rows, run where the workers are.

:func:`ssmc.batch.simulate_batch` and :func:`ssmc.maps.safety_map` take ``client=``; with one,
they come here.  Each prepared batch (:class:`ssmc.batch.BatchJob`) is split into chunks of
rows (initial conditions with their transient parameters and divergence boxes), and each chunk
is one task.  The task carries the generated module's sealed source text and its name (the
model's hash, :func:`ssmc.codegen.module_text`), never the sympy model: the worker writes the
text into its own cache directory (atomically, verified against its seal:
:func:`ssmc.codegen.install`), builds the parallel driver next to it
(:func:`ssmc.batch.driver_for`), and runs the chunk's rows through the same call as the local
path (:func:`ssmc.batch.execute`).  Every row is independent and deterministic, so gathering
the chunks in order gives the local result bit for bit (same machine, same pins).

Dask is imported here, lazily: the package runs without it unless a client is passed.

* :func:`connect` -- a client of an existing scheduler (short timeout, one-line error) or of a
  new :class:`distributed.LocalCluster` (:func:`local_cluster`);
* :func:`run_jobs` -- submit every chunk of every job, report progress as chunks complete,
  gather in order;
* :func:`chunk_bounds`, :func:`default_chunk_rows` -- the split;
* :func:`print_progress` -- the default report, one line per completed chunk on stderr.
"""
from __future__ import annotations

import contextlib
import math
import os
import sys
import threading

import numpy as np

from .systems import SSMCError

#: Seconds to wait for a scheduler before giving up (:func:`connect`).
CONNECT_TIMEOUT = 5.0

#: Chunks per worker thread when the chunk size is not given: enough to balance rows of unequal
#: cost (early stops), few enough that the per-task cost stays small.
CHUNKS_PER_THREAD = 4

#: One compiled driver call at a time per worker process: numba's parallel layers are not all
#: safe for concurrent launches from several threads, and each call already uses the cores.
_WORKER_LOCK = threading.Lock()


def _distributed():
    try:
        import distributed
    except ImportError as exc:   # pragma: no cover - the pins install it
        raise SSMCError(f"client: running on Dask needs the packages dask and distributed ({exc}); "
                        "install them (requirements.txt pins them) or run without a client") from None
    return distributed


def print_progress(stage, done, total):
    """The default progress report: ``ssmc: <stage>: chunk <done>/<total> done`` on stderr."""
    print(f"ssmc: {stage}: chunk {done}/{total} done", file=sys.stderr, flush=True)


def check_client(client):
    """``client`` if it is a running ``distributed.Client``; an :class:`SSMCError` otherwise."""
    distributed = _distributed()
    if not isinstance(client, distributed.Client):
        raise SSMCError(f"client: expected a distributed.Client, got {type(client).__name__}; "
                        "create one with ssmc.cluster.connect(...) or distributed.Client(address)")
    if client.status != "running":
        raise SSMCError(f"client: the Dask client is {client.status}, not running; connect again")
    return client


def local_cluster(n_workers, threads_per_worker=1, *, quiet=False):
    """A :class:`distributed.LocalCluster` of ``n_workers`` processes for the compiled loop.

    Each worker gets ``NUMBA_NUM_THREADS = max(1, cores // n_workers)`` (the driver's
    ``prange`` would otherwise start a thread per core in every worker) and the environment of
    this process (so the same ``SSMC_CACHE_DIR``); the scheduler's HTTP server takes a free
    port (two clusters on one machine do not collide).  ``quiet``: the workers log nothing
    below CRITICAL (see :func:`connect`).
    """
    import logging

    distributed = _distributed()
    n = _count("workers", n_workers)
    threads = _count("threads_per_worker", threads_per_worker)
    numba_threads = max(1, (os.cpu_count() or 1) // n)
    with _workers_ignore_sigint():
        return distributed.LocalCluster(n_workers=n, threads_per_worker=threads, processes=True,
                                        dashboard_address=":0", env={"NUMBA_NUM_THREADS": str(numba_threads)},
                                        silence_logs=logging.CRITICAL if quiet else logging.WARN)


@contextlib.contextmanager
def _workers_ignore_sigint():
    """Start worker processes with SIGINT ignored (a disposition a new process inherits and
    Python keeps): Ctrl-C reaches a terminal's whole process group, and the workers are stopped
    by this process's clean-up, not by tracebacks of their own."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _count(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise SSMCError(f"{name}: expected a whole number >= 1, got {v!r}")
    return int(v)


#: The loggers whose lines a quiet :func:`connect` keeps off stderr (Dask's, and those of the
#: event loop it runs on).
_DASK_LOGGERS = ("distributed", "tornado", "asyncio")


@contextlib.contextmanager
def _quiet_logs(quiet):
    """Raise the level of :data:`_DASK_LOGGERS` above CRITICAL for the block (if ``quiet``): the
    caller reports what went wrong in its own words, in one line."""
    import logging

    if not quiet:
        yield
        return
    # the parents and every child already made (Dask's config gives some a level of their own)
    names = set(_DASK_LOGGERS) | {name for name in logging.root.manager.loggerDict
                                  if name.split(".")[0] in _DASK_LOGGERS}
    loggers = [logging.getLogger(name) for name in sorted(names)]
    old = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, lv in zip(loggers, old):
            lg.setLevel(lv)


@contextlib.contextmanager
def connect(scheduler=None, workers=None, timeout=CONNECT_TIMEOUT, *, names=("scheduler", "workers"), quiet=False):
    """A ``distributed.Client`` for the duration of a ``with`` block, or ``None``.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``).  An unreachable one is an
        :class:`SSMCError` after at most ``timeout`` seconds, naming the address.
    workers : int, optional
        Start a :func:`local_cluster` of this many worker processes (closed on exit).
    timeout : float
        Seconds to wait for the scheduler.
    names : tuple of str
        What the errors call ``scheduler`` and ``workers`` (the CLI passes its options).
    quiet : bool
        Keep Dask's own log lines (of this process and of local workers) off stderr; the
        errors still come as :class:`SSMCError` s.  The CLI sets it.

    With neither, yields ``None``: the caller runs locally.
    """
    sname, wname = names
    if scheduler is not None and workers is not None:
        raise SSMCError(f"{sname}, {wname}: give one (connect to a scheduler, or start local workers), not both")
    if scheduler is None and workers is None:
        yield None
        return
    distributed = _distributed()
    with _quiet_logs(quiet):
        if workers is not None:
            n = _count(wname, workers)
            try:
                lc = local_cluster(n, quiet=quiet)
            except Exception as exc:
                raise SSMCError(f"{wname}: could not start a local Dask cluster of {n} workers ({_first_line(exc)}); "
                                "run without it, or start a scheduler and workers by hand") from None
            with lc, distributed.Client(lc) as client:
                yield client
            return
        yield from _remote(distributed, scheduler, timeout, sname)


def _remote(distributed, scheduler, timeout, sname):
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise SSMCError(f"{sname}: expected an address such as tcp://host:8786, got {scheduler!r}")
    probe_scheduler(scheduler, timeout, name=sname)
    try:
        client = distributed.Client(scheduler, timeout=f"{float(timeout)}s")
    except Exception as exc:   # refused, timed out, malformed: one line naming the address
        detail = _first_line(exc)
        if "timed out" not in detail.lower():
            detail += f"; connect timeout {float(timeout):g} s"
        raise SSMCError(f"{sname}: cannot connect to {scheduler} ({detail}); check the address and that a "
                        "Dask scheduler runs there, or use local workers") from None
    with client:
        yield client


#: Dask's messages start with the length of their frames (8 bytes, little-endian); a scheduler's
#: first message, its handshake, is a few hundred bytes.  A larger length is not Dask talking.
_HANDSHAKE_MAX = 2 ** 20


def probe_scheduler(address, timeout=CONNECT_TIMEOUT, *, name="scheduler"):
    """Check, within ``timeout`` seconds, that a Dask scheduler answers at ``address``.

    A Dask scheduler sends its handshake as soon as it accepts a connection.  For a ``tcp://``
    address (or a bare ``host:port``) this connects with a plain socket and reads the first 8
    bytes, so that a listener that accepts and never speaks, or a server of another protocol
    (HTTP answers nothing until asked, then with text), is refused in one sentence instead of
    hanging ``distributed.Client`` or making it allocate what the text's bytes spell.  Other
    schemes (``tls://``, ``inproc://``) are left to Dask's own timeout.  Raises
    :class:`SSMCError` naming ``address``.
    """
    import socket
    import struct
    import time

    text = address.strip()
    scheme, _, loc = text.rpartition("://")
    if scheme == "inproc":
        raise SSMCError(f"{name}: {address} names a scheduler inside one process, which this one cannot reach; "
                        "give the scheduler's tcp://host:port")
    if scheme not in ("", "tcp"):
        return
    if loc.count(":") > 1 and not loc.startswith("["):
        raise SSMCError(f"{name}: {address!r}: write an IPv6 address in brackets, with its port: tcp://[::1]:8786")
    host, sep, port = loc.rpartition(":")
    host = host.strip("[]") if sep else loc
    try:
        port = int(port) if sep else 8786
    except ValueError:
        raise SSMCError(f"{name}: {address!r} has no port number after the host (tcp://host:8786)") from None
    if not 1 <= port <= 65535:
        raise SSMCError(f"{name}: {address!r}: the port must be between 1 and 65535, got {port}")
    fix = "check the address (a Dask scheduler listens on tcp://host:8786 by default) or use local workers"
    deadline = time.monotonic() + float(timeout)
    try:
        sock = socket.create_connection((host, port), timeout=float(timeout))
    except socket.timeout:
        raise SSMCError(f"{name}: no answer from {address} within {float(timeout):g} s; {fix}") from None
    except OSError as exc:
        raise SSMCError(f"{name}: cannot connect to {address} ({exc.strerror or exc}); {fix}") from None
    with sock:
        head = b""
        try:
            while len(head) < 8:
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                part = sock.recv(8 - len(head))
                if not part:
                    break
                head += part
        except socket.timeout:
            raise SSMCError(f"{name}: {address} accepted the connection but sent nothing in {float(timeout):g} s, "
                            f"so it is not a Dask scheduler (one greets at once); {fix}") from None
        except OSError as exc:
            raise SSMCError(f"{name}: the connection to {address} failed ({exc.strerror or exc}); {fix}") from None
    if len(head) < 8:
        raise SSMCError(f"{name}: {address} closed the connection without a greeting, so it is not a Dask "
                        f"scheduler; {fix}")
    (length,) = struct.unpack("<Q", head)
    if not 0 < length <= _HANDSHAKE_MAX:
        raise SSMCError(f"{name}: {address} answered, but not as a Dask scheduler does; {fix}")


def _first_line(exc):
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


#: Seconds a run waits while the cluster has no worker before giving up (:func:`run_jobs`).
NO_WORKERS_TIMEOUT = 30.0
#: Seconds a run waits for a scheduler it lost before giving up (:func:`run_jobs`).
SCHEDULER_LOST_TIMEOUT = 10.0
#: How often (seconds) a waiting run looks at the cluster's health.
_POLL = 0.5


def _watch(client, futures, on_done, *, no_workers_timeout=None):
    """Wait for ``futures``, calling ``on_done(count)`` as each completes, and raise an
    :class:`SSMCError` when the cluster has had no worker, or the client no scheduler, for too
    long (see :func:`run_jobs`).  A future that failed is left to ``gather`` to report."""
    import time

    distributed = _distributed()
    limit = NO_WORKERS_TIMEOUT if no_workers_timeout is None else float(no_workers_timeout)
    address = client.scheduler.address
    pending = set(futures)
    done = 0
    no_workers_since = lost_since = None
    while pending:
        finished = {f for f in pending if f.done()}
        if not finished:
            try:
                distributed.wait(list(pending), timeout=_POLL, return_when="FIRST_COMPLETED")
            except (TimeoutError, distributed.TimeoutError):
                pass
            except OSError:
                pass
            finished = {f for f in pending if f.done()}
        for _ in finished:
            done += 1
            on_done(done)
        pending -= finished
        if not pending:
            return
        if any(f.status == "error" for f in finished):
            return                      # gather raises the task's error
        now = time.monotonic()
        if client.status != "running":
            lost_since = lost_since or now
            if now - lost_since > SCHEDULER_LOST_TIMEOUT:
                raise SSMCError(f"client: lost the Dask scheduler at {address} with {len(pending)} of "
                                f"{len(futures)} chunks unfinished (no answer for {SCHEDULER_LOST_TIMEOUT:g} s); "
                                "restart it and run again, or run locally")
            continue
        lost_since = None
        try:
            workers = len(client.nthreads())
        except Exception:               # the scheduler went away between two looks
            lost_since = now
            continue
        if workers:
            no_workers_since = None
        else:
            no_workers_since = no_workers_since or now
            if now - no_workers_since > limit:
                raise SSMCError(f"client: the Dask scheduler at {address} has had no worker for {limit:g} s "
                                f"(the last one was lost), with {len(pending)} of {len(futures)} chunks "
                                "unfinished; start workers (dask worker ADDRESS) and run again, or run locally")


def _cancel(client, futures):
    """Cancel ``futures``, quietly: the client may already have lost its scheduler."""
    try:
        client.cancel(futures)
    except Exception:
        pass


def default_chunk_rows(k, threads):
    """Rows per chunk for ``k`` rows on ``threads`` worker threads: about
    :data:`CHUNKS_PER_THREAD` chunks per thread, at least one row each."""
    return max(1, math.ceil(k / (CHUNKS_PER_THREAD * max(1, threads))))


def chunk_bounds(k, rows):
    """``[(start, stop), ...]`` splitting ``range(k)`` into consecutive chunks of ``rows`` rows
    (the last may be shorter)."""
    return [(a, min(a + rows, k)) for a in range(0, k, rows)]


def _run_chunk(model_name, model_text, scalars, rows, records):
    """The worker task: install the shipped module, build its driver, run ``rows``.

    Returns the arrays of the chunk (:func:`ssmc.batch.execute`: ``STATS, XF, XR, LR``).  The arrays are copied
    first: what arrives may be read-only buffers, and the compiled driver is typed on
    writeable C-contiguous arrays (the local path's), so the same machine code runs.
    """
    from . import batch, codegen

    rows = {name: np.array(a, dtype=float, order="C", copy=True) for name, a in rows.items()}
    with _WORKER_LOCK:
        model = codegen.install(model_name, model_text)
        run_batch = batch.driver_for(model)
        return batch.execute(run_batch, scalars, rows, also=(model.__file__,), records=records)


def run_jobs(client, jobs, *, chunks=None, progress=None, stage="batch", no_workers_timeout=None):
    """Run prepared :class:`ssmc.batch.BatchJob` s on ``client``'s workers; ``[(STATS, XF, XR, LR), ...]``.

    Every job is split into chunks of ``chunks`` rows (default :func:`default_chunk_rows` over
    all the cluster's threads); all chunks of all jobs are submitted at once, and
    ``progress(stage, done, total)`` is called as each completes (``True``:
    :func:`print_progress`).  The chunks are gathered back in row order.

    A cluster that cannot finish ends in an :class:`SSMCError` naming the scheduler, never a
    wait without end: when it has had no worker for ``no_workers_timeout`` seconds (default
    :data:`NO_WORKERS_TIMEOUT`), or when the scheduler has been unreachable for
    :data:`SCHEDULER_LOST_TIMEOUT` seconds.  The remaining chunks are cancelled.
    """
    from . import batch, codegen

    distributed = _distributed()
    check_client(client)
    report = batch._progress_callback(progress)
    jobs = list(jobs)
    if not jobs:
        return []
    threads = sum(client.nthreads().values())
    if threads == 0:
        raise SSMCError(f"client: the scheduler at {client.scheduler.address} has no workers; start some "
                        "(dask worker ADDRESS) or use a LocalCluster")
    if chunks is not None:
        chunks = _count("chunks", chunks)
    texts = {}
    plan = []      # (job index, start, stop, future)
    total_rows = sum(job.k for job in jobs)
    for j, job in enumerate(jobs):
        key = id(job.manifold)
        if key not in texts:
            texts[key] = codegen.module_text(job.manifold, "numba")
        name, text = texts[key]
        size = chunks or default_chunk_rows(total_rows, threads)
        for a, b in chunk_bounds(job.k, size):
            rows = {nm: job.rows[nm][a:b] for nm in batch.ROW_ARRAYS}
            fut = client.submit(_run_chunk, name, text, job.scalars, rows, job.records, pure=False)
            plan.append((j, a, b, fut))
    total = len(plan)
    futures = [f for *_, f in plan]
    address = client.scheduler.address
    try:
        _watch(client, futures, lambda done: report(stage, done, total) if report is not None else None,
               no_workers_timeout=no_workers_timeout)
        results = client.gather(futures)
    except (SSMCError, KeyboardInterrupt):
        _cancel(client, futures)
        raise
    except (OSError, TimeoutError, distributed.client.FutureCancelledError, distributed.client.FuturesCancelledError,
            distributed.client.CancelledError, distributed.KilledWorker) as exc:
        _cancel(client, futures)
        if client.status != "running":
            raise SSMCError(f"client: lost the Dask scheduler at {address} during the run ({len(futures)} chunks "
                            "submitted); restart it and run again, or run locally") from None
        raise SSMCError(f"client: the Dask cluster at {address} failed during the run "
                        f"({type(exc).__name__}: {_first_line(exc)}); check its workers and run again") from None
    outs = []
    for j, job in enumerate(jobs):
        parts = [res for (jj, _, _, _), res in zip(plan, results) if jj == j]
        outs.append(tuple(np.concatenate([p[i] for p in parts], axis=0) for i in range(len(parts[0]))))
    return outs
