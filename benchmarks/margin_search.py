"""The barrier margin's search in 4-D and 6-D: ``python benchmarks/margin_search.py [--json] [--repeat K]``.

Each case is a whole process on the current caches (run it once first to fill them): the build of
one design, then one ``ssmc.simulate`` (a robust run of 5 s, with its ``dt/2`` re-run), whose time
is mostly the margin's search of ``dD`` (the ray casting of :meth:`ssmc.barrier.UnsafeSet.boundary_points`,
the refinements of :mod:`ssmc.distance` and the polygon search).  Measured per process: the build
and the run (from inside; the run also as CPU time, which a loaded host disturbs less), the peak
resident set size after the build and at the end (``ru_maxrss``), and the margin, so that a
change of speed can be checked to leave it unchanged.

Cases:

* ``four-states``: the 4-state double integrator with two inputs round a box
  (``tests/library/test_verdicts.py::four_state_manifold``), from ``(4.5, 1, 0.5, 0)``;
* ``six-states``: its 6-state analogue with three inputs (the same box-shaped ``D`` in six
  dimensions), from ``(4.5, 1, 0.5, 0, 0.3, 0)``.

This is a measurement, not a test: nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests" / "library"

_HEAD = """
import json, resource, sys, time
t0 = time.perf_counter()
import sympy as sp
import ssmc
from ssmc import Region, ControlBarrierFunction, UncertainSystem, EnergyFunction, SafeManifold, t
"""

_FOUR = """
sys.path.insert(0, sys.argv[1])
from test_verdicts import four_state_manifold
manifold = four_state_manifold()
x0 = (4.5, 1.0, 0.5, 0.0)
"""

_SIX = """
xs = sp.symbols("y1:7", real=True)
c = (2.5, 0, 0, 0, 0, 0)
X = Region.box(xs, [(1, 4)] + [(-1.5, 1.5)] * 5)
h = sum(1 / (1 - ((x - ci) / 1.5) ** 2) for x, ci in zip(xs, c))
cbf = ControlBarrierFunction(xs, sp.exp(-h) - sp.exp(-12), X, eps=sp.exp(-12), unsafe_level=h - 12)
g = [[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]]
plant = UncertainSystem(xs, f=[xs[1], 0, xs[3], 0, xs[5], 0], g=g, delta=[sp.sin(t) / 2, 0, 0], rho=1)
V = sum(x ** 2 for x in xs) + xs[0] * xs[1] + xs[2] * xs[3] + xs[4] * xs[5]
manifold = SafeManifold(EnergyFunction(plant, V, cbf), F="X")
x0 = (4.5, 1.0, 0.5, 0.0, 0.3, 0.0)
"""

_TAIL = """
t1, c1 = time.perf_counter(), time.process_time()
rss_build = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
phi = ssmc.TrigTransient.cosine(manifold.sigma_at(x0))
run = ssmc.simulate(manifold, ssmc.RobustController(phi, q=0.5), x0, 5.0)
t2, c2 = time.perf_counter(), time.process_time()
k = 1 if sys.platform == "darwin" else 1024          # ru_maxrss: KiB on Linux, bytes on macOS
print(json.dumps({"build_s": t1 - t0, "run_s": t2 - t1, "run_cpu_s": c2 - c1, "rss_build_MiB": rss_build * k / 2 ** 20,
                  "rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * k / 2 ** 20,
                  "margin": repr(run.summary.min_barrier_margin), "verdict": run.summary.verdict}))
"""

CASES = {"four-states": _HEAD + _FOUR + _TAIL, "six-states": _HEAD + _SIX + _TAIL}


def one(code):
    """One whole process of ``code``; its JSON line."""
    out = subprocess.run([sys.executable, "-c", code, str(TESTS)], capture_output=True, text=True, check=True,
                         env=dict(os.environ))
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--case", action="append", choices=sorted(CASES))
    args = ap.parse_args(argv)
    res = {"load": os.getloadavg()}
    for name in args.case or sorted(CASES):
        runs = [one(CASES[name]) for _ in range(max(1, args.repeat))]
        res[name] = {"runs": runs, "run_s_median": statistics.median(r["run_s"] for r in runs),
                     "run_cpu_s_median": statistics.median(r["run_cpu_s"] for r in runs),
                     "rss_MiB_max": max(r["rss_MiB"] for r in runs), "margins": sorted({r["margin"] for r in runs})}
    res["load_after"] = os.getloadavg()
    if args.json:
        print(json.dumps(res, indent=1))
        return
    print(f"load {res['load'][0]:.2f} before, {res['load_after'][0]:.2f} after")
    for name in args.case or sorted(CASES):
        r = res[name]
        print(f"{name}: run {r['run_s_median']:.2f} s wall, {r['run_cpu_s_median']:.2f} s CPU (medians of "
              f"{len(r['runs'])}), peak RSS {r['rss_MiB_max']:.0f} MiB "
              f"(after the build {max(x['rss_build_MiB'] for x in r['runs']):.0f} MiB), margin {', '.join(r['margins'])}")


if __name__ == "__main__":
    main()
