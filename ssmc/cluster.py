"""A Dask adaptor: run a task callable on the workers of a ``dask.distributed`` cluster.

:func:`ssmc.batch.simulate_batch` and :func:`ssmc.maps.safety_map` take ``client=``; with one,
:mod:`ssmc.batch_cluster` splits each prepared batch into chunks of rows and hands this module a
task (:func:`ssmc.batch_cluster.run_chunk`) and one argument tuple per chunk.  This module knows
nothing of batches: it connects, submits, watches and gathers.

* :func:`connect` -- a client of an existing scheduler (short timeout, one-line error) or of a
  new :class:`distributed.LocalCluster` (:func:`local_cluster`);
* :func:`probe_scheduler` -- refuse in one sentence an address where no Dask scheduler answers;
* :func:`thread_count` -- the worker threads of a client (refused when it has none);
* :func:`run_tasks` -- submit every task at once, report progress as tasks complete, gather in
  order; a cluster that cannot finish ends in an :class:`~ssmc.errors.SSMCError`, never a wait
  without end.

Dask is imported here, lazily: the package runs without it unless a client is passed.
"""
from __future__ import annotations

import contextlib
import os
import threading


from .errors import SSMCError, check_count

#: Seconds to wait for a scheduler before giving up (:func:`connect`).
CONNECT_TIMEOUT = 5.0


def _distributed():
    try:
        import distributed
    except ImportError as exc:   # pragma: no cover - the pins install it
        raise SSMCError(f"client: running on Dask needs the packages dask and distributed ({exc}); "
                        "install them (requirements.txt pins them) or run without a client") from None
    return distributed


def check_client(client):
    """``client`` if it is a running ``distributed.Client``; an :class:`SSMCError` otherwise.

    Parameters
    ----------
    client : distributed.Client
        The client to check.

    Returns
    -------
    distributed.Client
        ``client`` itself.

    Raises
    ------
    SSMCError
        When ``distributed`` is not installed, ``client`` is not a ``distributed.Client``, or it is
        not running.
    """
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
    port (two clusters on one machine do not collide).

    Parameters
    ----------
    n_workers : int
        Worker processes.
    threads_per_worker : int, optional
        Threads per worker (default 1).
    quiet : bool, optional
        The workers log nothing below CRITICAL (see :func:`connect`).

    Returns
    -------
    distributed.LocalCluster
        Started; use it in a ``with`` block, or close it.
    """
    import logging

    distributed = _distributed()
    n = check_count("workers", n_workers)
    threads = check_count("threads_per_worker", threads_per_worker)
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

    Returns
    -------
    context manager
        Yields the client (``None`` with neither ``scheduler`` nor ``workers``: the caller runs
        locally) and closes it, and a local cluster it started, on exit.

    Raises
    ------
    SSMCError
        Both ``scheduler`` and ``workers`` given, an address where no Dask scheduler answers
        within ``timeout`` (:func:`probe_scheduler`), or a bad worker count.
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
            n = check_count(wname, workers)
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

    Parameters
    ----------
    address : str
        The scheduler's address, e.g. ``tcp://host:8786`` (port 8786 when none is given).
    timeout : float, optional
        Seconds to wait for the connection and the greeting (default :data:`CONNECT_TIMEOUT`).
    name : str, optional
        How the errors name the address (default ``"scheduler"``).

    Raises
    ------
    SSMCError
        For an ``inproc://`` address, an IPv6 address without brackets, a bad port, no
        connection, no greeting within ``timeout``, or an answer that is not a Dask scheduler's.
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


#: Seconds a run waits while the cluster has no worker before giving up (:func:`run_tasks`).
NO_WORKERS_TIMEOUT = 30.0
#: Seconds a run waits for a scheduler it lost before giving up (:func:`run_tasks`).
SCHEDULER_LOST_TIMEOUT = 10.0
#: How often (seconds) a waiting run looks at the cluster's health.
_POLL = 0.5


def _watch(client, futures, on_done, *, no_workers_timeout=None):
    """Wait for ``futures``, calling ``on_done(count)`` as each completes, and raise an
    :class:`SSMCError` when the cluster has had no worker, or the client no scheduler, for too
    long (see :func:`run_tasks`).  A future that failed is left to ``gather`` to report."""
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


def thread_count(client):
    """The number of worker threads of ``client``'s cluster; an :class:`SSMCError` when it has none.

    Parameters
    ----------
    client : distributed.Client
        A running client.

    Returns
    -------
    int

    Raises
    ------
    SSMCError
        When ``client`` is refused (:func:`check_client`) or its cluster has no workers.
    """
    check_client(client)
    threads = sum(client.nthreads().values())
    if threads == 0:
        raise SSMCError(f"client: the scheduler at {client.scheduler.address} has no workers; start some "
                        "(dask worker ADDRESS) or use a LocalCluster")
    return threads


def run_tasks(client, task, arguments, *, progress=None, stage="batch", no_workers_timeout=None):
    """``[task(*args) for args in arguments]``, computed on ``client``'s workers, in order.

    Parameters
    ----------
    client : distributed.Client
        A connected client (:func:`connect`).
    task : callable
        A module-level function (the workers import it by name).
    arguments : sequence of tuple
        One argument tuple per task; every task is submitted at once.
    progress : callable, optional
        ``progress(stage, done, total)`` as each task completes.
    stage : str
        The name passed to ``progress``.
    no_workers_timeout : float, optional
        Seconds without any worker before giving up (default :data:`NO_WORKERS_TIMEOUT`).

    Returns
    -------
    list
        The tasks' results, in the order of ``arguments``.

    Raises
    ------
    SSMCError
        Naming the scheduler, when the cluster has had no worker for ``no_workers_timeout``
        seconds, when the scheduler has been unreachable for :data:`SCHEDULER_LOST_TIMEOUT`
        seconds, or when a worker failed.  The remaining tasks are cancelled; so they are on
        ``KeyboardInterrupt``.
    """
    distributed = _distributed()
    thread_count(client)
    futures = [client.submit(task, *args, pure=False) for args in arguments]
    if not futures:
        return []
    total = len(futures)
    address = client.scheduler.address
    try:
        _watch(client, futures, lambda done: progress(stage, done, total) if progress is not None else None,
               no_workers_timeout=no_workers_timeout)
        return client.gather(futures)
    except (SSMCError, KeyboardInterrupt):
        _cancel(client, futures)
        raise
    except (OSError, TimeoutError, distributed.client.FutureCancelledError, distributed.client.FuturesCancelledError,
            distributed.client.CancelledError, distributed.KilledWorker) as exc:
        _cancel(client, futures)
        if client.status != "running":
            raise SSMCError(f"client: lost the Dask scheduler at {address} during the run ({len(futures)} tasks "
                            "submitted); restart it and run again, or run locally") from None
        raise SSMCError(f"client: the Dask cluster at {address} failed during the run "
                        f"({type(exc).__name__}: {_first_line(exc)}); check its workers and run again") from None
