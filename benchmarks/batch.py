"""Batch simulation throughput: a 50 x 50 grid of initial conditions, 10 s each at dt = 1e-4.

    python benchmarks/batch.py [--json] [--k 50] [--horizon 10] [--no-early-stop]

Compares, in one run:

* the parallel batch (:func:`ssmc.batch.simulate_batch`, numba ``prange`` over all cores);
* calling the single-trajectory path (:func:`ssmc.simulation.simulate`) in a loop, on a sample
  of the same grid (the per-step rate is what is compared, so the sample size does not bias it).

Example 2, robust controller with the default transient of each cell
(``alpha = sigma(x0)/2, beta = 0``).  Cells inside the closure of ``D`` are skipped.
This is a benchmark, not a test: the figures depend on the machine and on its load.
"""
from __future__ import annotations

import argparse
import json
import os
import time
import warnings

import numpy as np

from ssmc import batch, examples
from ssmc.control import RobustController
from ssmc.simulation import simulate
from ssmc.errors import SSMCWarning


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--k", type=int, default=50, help="grid size k x k (default 50)")
    ap.add_argument("--horizon", type=float, default=10.0)
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--loop-sample", type=int, default=40, help="runs timed through simulate() in a loop")
    ap.add_argument("--no-early-stop", action="store_true", help="run every cell to the horizon")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", SSMCWarning)

    ex = examples.get("example2")
    pts, _ = batch.grid([(-1.0, 5.0), (-2.5, 2.5)], args.k)
    pts = pts[ex.energy.cbf.unsafe.level_value(pts) > 0]
    phis = batch.default_transients(ex, pts)
    ctrl = RobustController(next(p for p in phis if p is not None), q=ex.q)
    conv = 0.0 if args.no_early_stop else 0.1
    stop = not args.no_early_stop

    # warm-up: compile / load caches on a tiny batch
    batch.simulate_batch(ex.manifold, ctrl, pts[:4], 0.01, args.dt, phis=phis[:4])
    t0 = time.perf_counter()
    res = batch.simulate_batch(ex.manifold, ctrl, pts, args.horizon, args.dt, phis=phis, stop_on_unsafe=stop,
                               conv_tol=conv)
    seconds = time.perf_counter() - t0
    steps = res.total_steps

    rng = np.random.default_rng(0)
    sample = rng.choice(len(pts), size=min(args.loop_sample, len(pts)), replace=False)
    sample = [i for i in sample if phis[i] is not None]
    simulate(ex.manifold, RobustController(phis[sample[0]], q=ex.q), pts[sample[0]], 0.01, args.dt)  # warm
    t0 = time.perf_counter()
    loop_steps = 0
    for i in sample:
        tr = simulate(ex.manifold, RobustController(phis[i], q=ex.q), pts[i], args.horizon, args.dt,
                      stop_on_unsafe=stop, conv_tol=conv, check_phi=False)
        loop_steps += tr.summary.steps
    loop_seconds = time.perf_counter() - t0

    out = {
        "runs": int(len(pts)),
        "steps": int(steps),
        "seconds": seconds,
        "steps_per_s": steps / seconds,
        "loop_runs": len(sample),
        "loop_steps": int(loop_steps),
        "loop_seconds": loop_seconds,
        "loop_steps_per_s": loop_steps / loop_seconds,
        "speedup": (steps / seconds) / (loop_steps / loop_seconds),
        "early_stop": stop,
        "horizon": args.horizon,
        "dt": args.dt,
        "cores": os.cpu_count(),
        "verdicts": {name: int(np.sum(res.verdict() == c)) for c, name in enumerate(batch.VERDICTS)},
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"Example 2, robust controller, {out['runs']} initial conditions on a {args.k}x{args.k} grid, "
          f"horizon {args.horizon:g} s, dt {args.dt:g}, early stop {'on' if stop else 'off'}, {out['cores']} cores")
    print(f"  batch (parallel, compiled): {steps:,} steps in {seconds:.2f} s = {out['steps_per_s'] / 1e6:.1f} M steps/s")
    print(f"  simulate() in a loop ({len(sample)} sampled runs): {loop_steps:,} steps in {loop_seconds:.2f} s = "
          f"{out['loop_steps_per_s'] / 1e6:.1f} M steps/s")
    print(f"  ratio batch / loop: {out['speedup']:.1f}x")
    print(f"  verdicts: {out['verdicts']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
