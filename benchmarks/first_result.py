"""What a new user waits for: ``python benchmarks/first_result.py [--json] [--repeat K] [--case NAME ...] [--build-only]``.

Each case is a whole process, ``python -c ...``, as a user's first program runs: the imports, the
build of one design, one ``ssmc.check_design`` and one ``ssmc.simulate``.  Measured per process:
the wall time from outside, the build, check and run times from inside, and the peak resident
set size (``ru_maxrss``).

* **cold**: new, empty ``SSMC_CACHE_DIR`` and ``NUMBA_CACHE_DIR`` (nothing generated or compiled
  yet), as on a user's first try;
* **warm**: ``--repeat`` more processes on the same directories (median reported).

With ``--build-only`` each process stops after the build (imports and design; no check, no run).

Cases:

* ``readme-2d``: the README's example (Example 2's system with the construction's own ``lambda``),
  a robust run of 15 s from ``(3.5, 1.5)``;
* ``four-states``: the 4-state double integrator with two inputs round a box
  (``tests/library/test_verdicts.py::four_state_manifold``), a robust run of 5 s;
* ``three-states``: a 3-state system with two inputs (a double integrator and a stable third
  state) round a box-shaped obstacle, written as a user would, a robust run of 5 s;
* ``six-states``: three double integrators (6 states, 3 inputs) round a box-shaped obstacle,
  like ``four-states`` one dimension pair further, a robust run of 3 s;
* ``numpy-2d``: the same 2-D closed loop as ``readme-2d``'s run, written by hand with numpy
  (Euler at ``dt = 1e-4``, the paper's ``u_nom + u_rob`` evaluated from lambdified
  expressions), for the ratio a user would compute (``warm_ratio_to_hand_loop``: each case's warm
  median over this one's, measured in the same run).

This is a measurement, not a test: nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests" / "library"

_README_2D = """
import sympy as sp
import ssmc
x1, x2 = sp.symbols("x1 x2", real=True)
system = ssmc.UncertainSystem((x1, x2), f=[x2, 0], g=[[0], [1]], delta=[sp.sin(ssmc.t)], rho=1)
X = ssmc.Region.box((x1, x2), [(1, 3), (-1, 1)])
h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
cbf = ssmc.ControlBarrierFunction((x1, x2), sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
energy = ssmc.EnergyFunction(system, x1**2 + x1*x2 + x2**2, cbf)
manifold = ssmc.SafeManifold(energy, F="eta")
mark("build")
table = ssmc.check_design(manifold)
mark("check")
x0 = (3.5, 1.5)
phi = ssmc.TrigTransient.paper_family(float(manifold.sigma_at(x0)[0]) / 2, -1.0)
run = ssmc.simulate(manifold, ssmc.RobustController(phi, q=0.5), x0, 15.0)
mark("run")
result = run.summary.verdict
"""

_FOUR_STATES = """
sys.path.insert(0, sys.argv[1])
from test_verdicts import four_state_manifold
import ssmc
manifold = four_state_manifold()
mark("build")
table = ssmc.check_design(manifold)
mark("check")
x0 = (4.5, 1.0, 0.5, 0.0)                 # outside X, so outside D
phi = ssmc.TrigTransient.cosine(manifold.sigma_at(x0))
run = ssmc.simulate(manifold, ssmc.RobustController(phi, q=0.5), x0, 5.0)
mark("run")
result = run.summary.verdict
"""

_THREE_STATES = """
import sympy as sp
import ssmc
x = sp.symbols("x1:4", real=True)
system = ssmc.UncertainSystem(x, f=[x[1], 0, -x[2]], g=[[0, 0], [1, 0], [0, 1]],
                              delta=[sp.sin(ssmc.t) / 2, 0], rho=1)
X = ssmc.Region.box(x, [(1, 4), (-1.5, 1.5), (-1.5, 1.5)])
h = 1 / (1 - ((x[0] - 2.5) / 1.5) ** 2) + 1 / (1 - (x[1] / 1.5) ** 2) + 1 / (1 - (x[2] / 1.5) ** 2)
cbf = ssmc.ControlBarrierFunction(x, sp.exp(-h) - sp.exp(-6), X, eps=sp.exp(-6), unsafe_level=h - 6)
energy = ssmc.EnergyFunction(system, x[0]**2 + x[1]**2 + x[2]**2 + x[0]*x[1], cbf)
manifold = ssmc.SafeManifold(energy, F="X")
mark("build")
table = ssmc.check_design(manifold)
mark("check")
x0 = (4.5, 1.0, 0.5)                      # outside X, so outside D
phi = ssmc.TrigTransient.cosine(manifold.sigma_at(x0))
run = ssmc.simulate(manifold, ssmc.RobustController(phi, q=0.5), x0, 5.0)
mark("run")
result = run.summary.verdict
"""

_SIX_STATES = """
import sympy as sp
import ssmc
y = sp.symbols("y1:7", real=True)
system = ssmc.UncertainSystem(y, f=[y[1], 0, y[3], 0, y[5], 0],
                              g=[[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]],
                              delta=[sp.sin(ssmc.t) / 2, 0, 0], rho=1)
X = ssmc.Region.box(y, [(1, 4)] + [(-1.5, 1.5)] * 5)
h = sum(1 / (1 - ((yi - ci) / 1.5) ** 2) for yi, ci in zip(y, (2.5, 0, 0, 0, 0, 0)))
cbf = ssmc.ControlBarrierFunction(y, sp.exp(-h) - sp.exp(-12), X, eps=sp.exp(-12), unsafe_level=h - 12)
V = sum(yi ** 2 for yi in y) + y[0] * y[1] + y[2] * y[3] + y[4] * y[5]
manifold = ssmc.SafeManifold(ssmc.EnergyFunction(system, V, cbf), F="X")
mark("build")
table = ssmc.check_design(manifold)
mark("check")
x0 = (4.5, 1.0, 0.5, 0.0, 0.0, 0.0)       # outside X, so outside D
phi = ssmc.TrigTransient.cosine(manifold.sigma_at(x0))
run = ssmc.simulate(manifold, ssmc.RobustController(phi, q=0.5), x0, 3.0)
mark("run")
result = run.summary.verdict
"""

# the README's closed loop by hand: the same expressions, lambdified, and an Euler loop in numpy
_NUMPY_2D = """
import numpy as np
import sympy as sp
x1, x2, t = sp.symbols("x1 x2 t", real=True)
X = [x1, x2]
V = x1**2 + x1*x2 + x2**2
h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
B = sp.exp(-h) - sp.exp(-4)
W0 = V + 100 * B - 0.7                      # a fixed lambda and kappa: the loop's cost, not the design
f = sp.Matrix([x2, 0]); g = sp.Matrix([0, 1])
grad = sp.Matrix([W0]).jacobian(X)
a = sp.lambdify(X, (grad * f)[0], "numpy"); b = sp.lambdify(X, (grad * g)[0], "numpy")
mark("build")
mark("check")
x = np.array([3.5, 1.5]); dt = 1e-4
for k in range(150000):
    av, bv = a(*x), b(*x)
    u = -(av + np.sqrt(av * av + 4.0 * bv ** 4)) / bv if bv != 0 else 0.0    # a Sontag-type law
    u = max(min(u, 50.0), -50.0) + np.sin(k * dt)
    x = x + dt * np.array([x[1], u])
mark("run")
result = "done"
"""

_CHILD = """
import json, resource, sys, time
t0 = time.perf_counter(); marks = {}
def mark(name):
    marks[name] = time.perf_counter()
exec(compile(sys.argv[2], "<case>", "exec"))
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * (1 if sys.platform == "darwin" else 1024)
print(json.dumps({"build_s": marks["build"] - t0, "check_s": marks["check"] - marks["build"],
                  "run_s": marks["run"] - marks["check"], "peak_rss_bytes": rss, "result": str(result)}))
"""

CASES = {"readme-2d": _README_2D, "three-states": _THREE_STATES, "four-states": _FOUR_STATES,
         "six-states": _SIX_STATES, "numpy-2d": _NUMPY_2D}


def one(code, env):
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", _CHILD, str(TESTS), code], capture_output=True, text=True, env=env)
    row = {"exit": p.returncode, "wall_s": round(time.perf_counter() - t, 2)}
    if p.returncode == 0:
        d = json.loads(p.stdout.strip().splitlines()[-1])
        row.update(build_s=round(d["build_s"], 2), check_s=round(d["check_s"], 2), run_s=round(d["run_s"], 2),
                   peak_rss_MiB=round(d["peak_rss_bytes"] / 2 ** 20, 1), result=d["result"])
    else:
        row["error"] = p.stderr.strip().splitlines()[-1:]
    return row


def build_only(code):
    """The case's code up to its build, then nothing more (the check and the run marked at once)."""
    head = code.split('mark("build")')[0]
    return head + 'mark("build")\nmark("check")\nmark("run")\nresult = "built"\n'


def measure(name, repeat, build=False):
    with tempfile.TemporaryDirectory(prefix=f"ssmc-bench-{name}-") as tmp:
        env = dict(os.environ, SSMC_CACHE_DIR=os.path.join(tmp, "ssmc"), NUMBA_CACHE_DIR=os.path.join(tmp, "numba"),
                   MPLCONFIGDIR=os.path.join(tmp, "mpl"))
        code = build_only(CASES[name]) if build else CASES[name]
        cold = one(code, env)
        warm = [one(code, env) for _ in range(repeat)]
    ok = [w for w in warm if w["exit"] == 0]
    return {"cold": cold, "warm": warm,
            "warm_wall_median_s": round(statistics.median(w["wall_s"] for w in ok), 2) if ok else None,
            "warm_peak_rss_max_MiB": max(w["peak_rss_MiB"] for w in ok) if ok else None}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeat", type=int, default=5, help="warm processes per case (median reported)")
    ap.add_argument("--case", nargs="+", choices=sorted(CASES), default=list(CASES), help="the cases to run")
    ap.add_argument("--build-only", action="store_true", help="stop each process after the build")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat: needs K >= 1, got {args.repeat}")
    out = {"cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2), "python": sys.version.split()[0],
           "build_only": args.build_only,
           "cases": {name: measure(name, args.repeat, args.build_only) for name in args.case}}
    # each case's warm median over the hand-written numpy loop's, measured in the same run
    hand = out["cases"].get("numpy-2d", {}).get("warm_wall_median_s")
    out["warm_ratio_to_hand_loop"] = {name: round(m["warm_wall_median_s"] / hand, 2)
                                      for name, m in out["cases"].items()
                                      if hand and m["warm_wall_median_s"] and name != "numpy-2d"}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{out['cpus']} cores, load {out['load_1min']:.2f}, python {out['python']}")
    print(f"{'case':>12} {'':>5} {'wall s':>7} {'build s':>8} {'check s':>8} {'run s':>6} {'peak RSS MiB':>13}  result")
    for name, m in out["cases"].items():
        for label, r in [("cold", m["cold"])] + [("warm", w) for w in m["warm"]]:
            if r["exit"] != 0:
                print(f"{name:>12} {label:>5} exit {r['exit']}: {r.get('error')}")
                continue
            print(f"{name:>12} {label:>5} {r['wall_s']:>7.1f} {r['build_s']:>8.1f} {r['check_s']:>8.1f} "
                  f"{r['run_s']:>6.1f} {r['peak_rss_MiB']:>13}  {r['result']}")
        print(f"{name:>12} warm median {m['warm_wall_median_s']} s, peak RSS {m['warm_peak_rss_max_MiB']} MiB")
    for name, ratio in out["warm_ratio_to_hand_loop"].items():
        print(f"{name:>12} warm median / the hand-written numpy loop's: {ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
