"""A safety map locally and on a 2-worker Dask ``LocalCluster``: wall time, steps/s, overhead.

    python benchmarks/dask_map.py [--json] [--k 20] [--horizon 10] [--controller smc] [--workers 2]

Compares, in one run, the same map (:func:`ssmc.maps.safety_map`, Example 2, every cell at
``dt`` and ``dt/2``, early stop on entering ``D`` or ``||x|| < conv_tol``):

* locally: the numba ``prange`` driver over all cores of this process;
* on a :class:`distributed.LocalCluster` of ``--workers`` processes (one thread each, the
  cores shared out among them: :func:`ssmc.cluster.local_cluster`), the cells split into chunks
  (:mod:`ssmc.cluster`).

Both are timed warm: a small map first loads numba's caches here and in every worker.  The
cluster's start-up and its first (warm-up) map are reported apart.  ``overhead`` is the
cluster's wall time over the local one (1.0: no cost; on one machine the cluster cannot be
faster, the local path already uses every core).  ``identical`` says whether the two maps
agree bit for bit.  For ``--controller robust`` the per-cell design runs (``pi`` seconds per
ratio) are part of the wall time but not of ``steps``.  This is a benchmark, not a test: the
figures depend on the machine and on its load.
"""
from __future__ import annotations

import argparse
import json
import os
import time
import warnings

import numpy as np

from ssmc import cluster, examples, maps
from ssmc.errors import SSMCWarning

BOUNDS = [(-1.0, 5.0), (-2.0, 4.0)]   # the book's overview window (chapter 9)


def _same(a, b):
    if not (np.array_equal(a.verdict, b.verdict) and np.array_equal(a.verdict_half, b.verdict_half)):
        return False
    for ra, rb in ((a.result, b.result), (a.result_half, b.result_half)):
        for f in ("final_x", "steps", "status", "entered_unsafe", "min_level", "final_norm", "first_unsafe_time",
                  "reach_time"):
            x, y = getattr(ra, f), getattr(rb, f)
            if not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
                return False
    return True


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--k", type=int, default=20, help="grid size k x k (default 20)")
    ap.add_argument("--horizon", type=float, default=10.0)
    ap.add_argument("--controller", default="smc", choices=maps.KINDS)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", SSMCWarning)

    ex = examples.get("example2")
    kind = args.controller

    def run(client=None):
        chunks = []
        t0 = time.perf_counter()
        m = maps.safety_map(ex, kind, BOUNDS, args.k, horizon=args.horizon, client=client,
                            progress=lambda stage, done, total: chunks.append((stage, total)))
        return m, time.perf_counter() - t0, sum(total for _, total in set(chunks))

    maps.safety_map(ex, kind, BOUNDS, 4, horizon=0.01)   # warm-up: compile / load caches here
    local, local_s, _ = run()
    steps = local.result.total_steps + local.result_half.total_steps

    t0 = time.perf_counter()
    with cluster.connect(workers=args.workers) as client:
        startup_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        maps.safety_map(ex, kind, BOUNDS, 4, horizon=0.01, client=client)   # warm-up in every worker
        warm_s = time.perf_counter() - t0
        dist, dask_s, nchunks = run(client)
        threads = sum(client.nthreads().values())

    out = {
        "example": "example2",
        "controller": kind,
        "grid": args.k,
        "cells": int((~local.excluded).sum()),
        "runs": 2 * int((~local.excluded).sum()),
        "horizon": args.horizon,
        "dt": local.dt,
        "steps": int(steps),
        "local_seconds": local_s,
        "local_steps_per_s": steps / local_s,
        "dask_workers": args.workers,
        "dask_threads": threads,
        "dask_chunks": nchunks,
        "dask_startup_seconds": startup_s,
        "dask_warmup_seconds": warm_s,
        "dask_seconds": dask_s,
        "dask_steps_per_s": steps / dask_s,
        "overhead": dask_s / local_s,
        "overhead_with_startup": (startup_s + warm_s + dask_s) / local_s,
        "identical": _same(local, dist),
        "cores": os.cpu_count(),
        "counts": local.counts(),
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"Example 2, {kind}, {out['cells']} cells of a {args.k}x{args.k} grid at dt and dt/2 ({out['runs']} runs), "
          f"horizon {args.horizon:g} s, {out['cores']} cores")
    print(f"  local (prange over the cores): {steps:,} steps in {local_s:.2f} s = "
          f"{out['local_steps_per_s'] / 1e6:.1f} M steps/s")
    print(f"  Dask LocalCluster, {args.workers} workers, {nchunks} chunks: {dask_s:.2f} s = "
          f"{out['dask_steps_per_s'] / 1e6:.1f} M steps/s (start-up {startup_s:.1f} s, warm-up map {warm_s:.1f} s)")
    print(f"  overhead Dask / local: {out['overhead']:.2f}x ({out['overhead_with_startup']:.2f}x with start-up and "
          f"warm-up); identical: {out['identical']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
