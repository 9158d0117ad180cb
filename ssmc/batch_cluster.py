"""A batch on a Dask cluster: its rows split into chunks, each chunk one task that ships the generated module.

:func:`run_on_cluster` splits every prepared :class:`~ssmc.batch_job.BatchJob` into chunks of
rows and hands :func:`ssmc.cluster.run_tasks` one :func:`run_chunk` task per chunk; a worker
installs the shipped module (:func:`ssmc.codegen.install`) and runs its rows through the same
call as the local path (:func:`ssmc.batch_job.execute`), so the gathered result is the local one
bit for bit.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from . import cluster, codegen
from .batch_job import ROW_ARRAYS, execute
from .errors import check_count


#: Chunks per worker thread when the chunk size is not given: enough to balance rows of unequal
#: cost (early stops), few enough that the per-task cost stays small.
CHUNKS_PER_THREAD = 4

#: One compiled driver call at a time per worker process: numba's parallel layers are not all
#: safe for concurrent launches from several threads, and each call already uses the cores.
_WORKER_LOCK = threading.Lock()


def default_chunk_rows(k, threads):
    """Rows per chunk for ``k`` rows on ``threads`` worker threads: about
    :data:`CHUNKS_PER_THREAD` chunks per thread, at least one row each."""
    return max(1, math.ceil(k / (CHUNKS_PER_THREAD * max(1, threads))))


def chunk_bounds(k, rows):
    """``[(start, stop), ...]`` splitting ``range(k)`` into consecutive chunks of ``rows`` rows
    (the last may be shorter)."""
    return [(a, min(a + rows, k)) for a in range(0, k, rows)]


def run_chunk(model_name, model_text, scalars, rows, records):
    """The task a Dask worker runs: install the shipped module, run ``rows`` through its driver.

    The task carries the generated module's sealed source text and its name (the model's hash,
    :func:`ssmc.codegen.module_text`), never the sympy model: the worker writes the text into
    its own cache directory (atomically, verified against its seal: :func:`ssmc.codegen.install`)
    and runs the chunk's rows through the module's parallel driver ``run_batch``, by the same
    call as the local path (:func:`ssmc.batch_job.execute`).  Every row is independent and
    deterministic, so gathering the chunks in order gives the local result bit for bit (same
    machine, same pins).

    Returns the arrays of the chunk (:func:`ssmc.batch_job.execute`: ``STATS, XF, XR, LR``).  The arrays are
    copied first: what arrives may be read-only buffers, and the compiled driver is typed on
    writeable C-contiguous arrays (the local path's), so the same machine code runs.
    """
    rows = {name: np.array(a, dtype=float, order="C", copy=True) for name, a in rows.items()}
    with _WORKER_LOCK:
        model = codegen.install(model_name, model_text)
        return execute(model.run_batch, scalars, rows, records=records)


def run_on_cluster(client, jobs, *, chunks=None, progress=None, stage="batch", no_workers_timeout=None):
    """Run prepared :class:`~ssmc.batch_job.BatchJob` s on ``client``'s workers; ``[(STATS, XF, XR, LR), ...]``.

    Every job is split into chunks of ``chunks`` rows (default :func:`default_chunk_rows` over
    all the cluster's threads), each chunk one :func:`run_chunk` task
    (:func:`ssmc.cluster.run_tasks`: all submitted at once, progress as each completes); the
    chunks are gathered back in row order.
    """
    cluster.check_client(client)
    if not jobs:
        return []
    threads = cluster.thread_count(client)
    if chunks is not None:
        chunks = check_count("chunks", chunks)
    texts, plan, arguments = {}, [], []
    total_rows = sum(job.k for job in jobs)
    for j, job in enumerate(jobs):
        key = id(job.manifold)
        if key not in texts:
            texts[key] = codegen.module_text(job.manifold, "numba")
        name, text = texts[key]
        size = chunks or default_chunk_rows(total_rows, threads)
        for a, b in chunk_bounds(job.k, size):
            plan.append(j)
            arguments.append((name, text, job.scalars, {nm: job.rows[nm][a:b] for nm in ROW_ARRAYS}, job.records))
    results = cluster.run_tasks(client, run_chunk, arguments, progress=progress, stage=stage,
                                no_workers_timeout=no_workers_timeout)
    outs = []
    for j, job in enumerate(jobs):
        parts = [res for jj, res in zip(plan, results) if jj == j]
        outs.append(tuple(np.concatenate([p[i] for p in parts], axis=0) for i in range(len(parts[0]))))
    return outs
