"""Batch simulation throughput: a 50 x 50 grid of initial conditions, 10 s each at dt = 1e-4.

    python benchmarks/batch.py [--json] [--k 50] [--horizon 10] [--no-early-stop] [--ceiling-repeat 5]

Compares, in one run:

* the parallel batch (:func:`ssmc.batch.simulate_batch`, numba ``prange`` over all cores), as a
  whole call and its compiled driver alone (``run_batch``; the rest is preparing the rows and,
  after the driver, the search for crossings of ``D`` between the kept states);
* the two-core ceiling of ``benchmarks/ceiling.py`` (the hand-inlined loop on every core), state
  only and with the path length every run must measure, ``--ceiling-repeat`` calls of each just
  before the batch and as many just after it; the ratios are to their medians;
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

import statistics
import sys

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
    ap.add_argument("--ceiling-repeat", type=int, default=5,
                    help="calls of the two-core ceiling before and after the batch (each; default 5)")
    args = ap.parse_args(argv)
    if args.ceiling_repeat < 1:
        ap.error(f"--ceiling-repeat must be at least 1, got {args.ceiling_repeat}")
    warnings.simplefilter("ignore", SSMCWarning)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import ceiling                      # benchmarks/ceiling.py: the hand-inlined loop on every core

    _, _, inl = ceiling.loop_arguments()
    ceiling.compile_all_cores(inl)
    ceil = {"state_only": [], "with_path": []}

    def sample_ceiling():
        for _ in range(args.ceiling_repeat):
            for name, path in (("state_only", False), ("with_path", True)):
                ceil[name].append(ceiling.all_cores(inl, path))

    ex = examples.get("example2")
    pts, _ = batch.grid([(-1.0, 5.0), (-2.5, 2.5)], args.k)
    pts = pts[ex.energy.cbf.unsafe.level_value(pts) > 0]
    phis = batch.default_transients(ex, pts)
    ctrl = RobustController(next(p for p in phis if p is not None), q=ex.q)
    conv = 0.0 if args.no_early_stop else 0.1
    stop = not args.no_early_stop

    # warm-up: compile / load caches on a tiny batch
    batch.simulate_batch(ex.manifold, ctrl, pts[:4], 0.01, args.dt, phis=phis[:4])
    driver = []
    local = batch.run_local

    def timed_driver(job):              # the compiled driver's call inside simulate_batch
        t = time.perf_counter()
        out = local(job)
        driver.append(time.perf_counter() - t)
        return out
    load_before = os.getloadavg()[0]
    sample_ceiling()
    batch.run_local = timed_driver
    try:
        t0 = time.perf_counter()
        res = batch.simulate_batch(ex.manifold, ctrl, pts, args.horizon, args.dt, phis=phis, stop_on_unsafe=stop,
                                   conv_tol=conv)
        seconds = time.perf_counter() - t0
    finally:
        batch.run_local = local
    sample_ceiling()
    load_after = os.getloadavg()[0]
    steps = res.total_steps
    ceiling_rate = {k: {"best": max(v), "median": statistics.median(v)} for k, v in ceil.items()}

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
        "driver_seconds": driver[0],
        "driver_steps_per_s": steps / driver[0],
        "ceiling_steps_per_s": ceiling_rate,
        "ratio_to_ceiling": {k: {"batch": steps / seconds / v["median"], "driver": steps / driver[0] / v["median"]}
                             for k, v in ceiling_rate.items()},
        "load": [load_before, load_after],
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
    print(f"  batch (parallel, compiled): {steps:,} steps in {seconds:.2f} s = "
          f"{out['steps_per_s'] / 1e6:.1f} M steps/s; "
          f"its driver alone {driver[0]:.2f} s = {out['driver_steps_per_s'] / 1e6:.1f} M steps/s")
    for k, v in ceiling_rate.items():
        r = out["ratio_to_ceiling"][k]
        print(f"  two-core ceiling, {k.replace('_', ' ')}: median {v['median'] / 1e6:.1f} M steps/s (best "
              f"{v['best'] / 1e6:.1f}); batch / ceiling {r['batch']:.3f}, driver / ceiling {r['driver']:.3f}")
    print(f"  simulate() in a loop ({len(sample)} sampled runs): {loop_steps:,} steps in {loop_seconds:.2f} s = "
          f"{out['loop_steps_per_s'] / 1e6:.1f} M steps/s")
    print(f"  ratio batch / loop: {out['speedup']:.1f}x")
    print(f"  verdicts: {out['verdicts']}")
    print(f"  load {load_before:.2f} before the batch, {load_after:.2f} after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
