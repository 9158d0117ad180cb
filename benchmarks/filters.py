"""What each law costs per Euler step: ``python benchmarks/filters.py [--json] [--repeat K]``.

Example 2 from x0 = (2, 1), the paper's disturbance on, dt = 1e-4, 5 s (50,000 steps), the
compiled loop alone (``run()`` of the generated module, timed inside ``ssmc.simulate`` as the
package runs it, recording only the first step): safe SMC (the robust law with the scenario's
phi), the nominal law, plain SMC, and the four safety filters of :mod:`ssmc.filters` on the
CLF-only law (tier A), and the ISSf filter with the unit-vector term (tier B).  Example 3
(x0 = (2, 2.5, pi)) adds the robust CBF's cone projection under the input-gain bound.

Each figure is microseconds per step and the rate over the ceiling of ``benchmarks/ceiling.py``
(the hand-inlined robust loop of Example 2), measured in the same run: the filters' cost next
to the loop the package is measured against.  A measurement, not a test: nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def laws(ex, x0):
    from ssmc import filters

    out = {"safe SMC": ex.controller("robust", x0=x0), "nominal": ex.controller("nominal"),
           "smc": ex.controller("smc")}
    for kind in filters.FILTERS:
        out[kind] = ex.controller(kind)
    out["issf+smc"] = ex.controller("issf", robust_term=True)
    return out


def per_step(ex, ctrl, x0, horizon, repeat):
    """The best and median seconds per step of the compiled loop over ``repeat`` runs."""
    import simulate as bench           # benchmarks/simulate.py: the timer inside simulate
    from ssmc import codegen

    mod = codegen.load(ex.manifold, "numba")
    nsteps = int(round(horizon / ex.dt))
    bench._simulate(ex, ctrl, x0, 0.01)                  # warm-up: load the compiled loop
    with bench._RunTimer(mod) as timer:
        for _ in range(repeat):
            tr = bench._simulate(ex, ctrl, x0, horizon, record_every=nsteps, step_check=False)
    steps = tr.summary.steps + 1
    return min(timer.times) / steps, statistics.median(timer.times) / steps, tr.summary.status


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    if a.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {a.repeat}")
    import ceiling
    from ssmc import examples

    mod, args, inl = ceiling.loop_arguments()
    ceiling.inlined(*inl)                                 # compiled
    t = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        ceiling.inlined(*inl)
        t.append(time.perf_counter() - t0)
    ceiling_s = min(t) / inl[2]
    out = {"cpus": os.cpu_count(), "load": os.getloadavg()[0], "repeat": a.repeat,
           "ceiling_us_per_step": ceiling_s * 1e6, "laws": {}}
    cases = (("example2", (2.0, 1.0), 5.0), ("example3", (2.0, 2.5, math.pi), 5.0))
    for name, x0, horizon in cases:
        ex = examples.get(name)
        for label, ctrl in laws(ex, x0).items():
            best, med, status = per_step(ex, ctrl, x0, horizon, a.repeat)
            out["laws"][f"{name} {label}"] = {"us_per_step_best": best * 1e6, "us_per_step_median": med * 1e6,
                                              "ceiling_over_law": ceiling_s / best, "status": status}
    if a.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{out['cpus']} CPUs, load {out['load']:.2f}; ceiling (Example 2's inlined robust loop) "
          f"{out['ceiling_us_per_step']:.3f} us/step; best / median of {a.repeat}")
    for k, v in out["laws"].items():
        print(f"  {k:28s} {v['us_per_step_best']:7.3f} / {v['us_per_step_median']:7.3f} us/step   "
              f"ceiling/law {v['ceiling_over_law']:.3f}   ({v['status']})")
    return 0


if __name__ == "__main__":
    warnings.simplefilter("ignore")
    sys.exit(main())
