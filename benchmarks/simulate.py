"""How fast is the simulator?  ``python benchmarks/simulate.py [--json] [--example NAME] [--repeat K]``.

For each example (example2 from x0 = (3.5, 1.5), example3 from x0 = (2, 2.5, pi), robust
controller with the paper's phi, disturbance on, dt = 1e-4) this measures, in one run:

* **package**: Euler steps per second of the compiled loop (``run()`` of the generated module,
  timed *inside* ``ssmc.simulation.simulate``, i.e. exactly as the package runs it, recording
  every step), over the example's horizon; best and median of ``--repeat`` runs after a
  warm-up.  Also the same without recording, and the whole ``simulate()`` call (argument
  checks, output arrays, the summary's barrier-margin metrics);
* **python loop**: the same generated loop interpreted (``simulate(..., backend="python")``)
  over a shorter horizon (0.5 s);
* **solve_ivp**: scipy's RK45 (default tolerances) and LSODA (``max_step = dt``) on the same
  closed-loop vector field (``closed_loop()`` of the generated module: the same code as the
  loop's step, discontinuous unit control included), over 1 s: wall time, right-hand-side
  evaluations, accepted steps and ``||x_end - x_end_euler||`` against the package's Euler
  state at the same time.  Their speed is quoted as "Euler-equivalent steps per second"
  (``(horizon / dt) / wall time``), so it compares directly with the package's figure.

* **end to end**: ``cli_steps_per_s``, the whole-process differential of the command line
  (the same run at ``--horizon 110`` and ``--horizon 10``, medians of 11 interleaved runs;
  also from the fastest of each, less sensitive to a busy machine's start-up jitter), and
  ``simulate_steps_per_s``, steps over the whole in-process ``simulate()`` call (full
  recording and the summary); ``--json`` gives both at the top level next to the loop's own
  rate, ``loop_steps_per_s``.

The machine's core count and load are printed: the numbers only mean something next to them.
This is a measurement, not a test: nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
import warnings

import numpy as np

CASES = {"example2": (3.5, 1.5), "example3": (2.0, 2.5, math.pi)}
HORIZONS = {"example2": 15.0}          # example3: its own horizon (10 s)


def machine():
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except OSError:
        load = None
    import numba
    import scipy
    return {"cores": os.cpu_count(), "usable_cores": affinity, "cpu": model, "load_average": load,
            "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "numba": numba.__version__}


class _RunTimer:
    """Wraps a generated module's ``run`` to time each call and keep its arguments."""

    def __init__(self, mod):
        self.mod, self.inner = mod, mod.run
        self.times, self.args = [], None

    def __call__(self, *args):
        t = time.perf_counter()
        out = self.inner(*args)
        if args[1] == 0 and (self.args is None or args[3] >= self.args[3]):   # the run itself (k0 = 0), not a
            self.args = args                                                   # stretch repeated for the margin
            self.times.append(time.perf_counter() - t)
        return out

    def __enter__(self):
        self.mod.run = self
        return self

    def __exit__(self, *exc):
        self.mod.run = self.inner


def _simulate(ex, ctrl, x0, horizon, **kw):
    from ssmc.simulation import simulate

    with warnings.catch_warnings():
        # x0 = (3.5, 1.5) with the paper's phi warns that phi(0) != sigma(x0) (the paper's own data)
        warnings.simplefilter("ignore")
        return simulate(ex.manifold, ctrl, x0, horizon, dt=ex.dt, **kw)


def bench_package(ex, ctrl, x0, horizon, repeat):
    from ssmc import codegen

    mod = codegen.load(ex.manifold, "numba")
    _simulate(ex, ctrl, x0, 0.01)                       # warm-up: load the compiled loop from the cache
    out = {}
    for label, rec in (("rec", 1), ("norec", None)):
        wall = []
        with _RunTimer(mod) as timer:
            for _ in range(repeat):
                nsteps = int(round(horizon / ex.dt))
                t = time.perf_counter()
                tr = _simulate(ex, ctrl, x0, horizon, record_every=rec or nsteps)
                wall.append(time.perf_counter() - t)
        steps = tr.summary.steps                        # Euler steps (the loop evaluates k = 0..steps)
        out[label] = {"steps": steps, "run_best_s": min(timer.times), "run_median_s": statistics.median(timer.times),
                      "simulate_median_s": statistics.median(wall), "trajectory": tr}
    return out


def bench_python(ex, ctrl, x0, horizon, repeat):
    from ssmc import codegen

    mod = codegen.load(ex.manifold, "python")
    with _RunTimer(mod) as timer:
        for _ in range(repeat):
            tr = _simulate(ex, ctrl, x0, horizon, backend="python")
    return {"steps": tr.summary.steps, "run_best_s": min(timer.times),
            "run_median_s": statistics.median(timer.times), "x_end": tr.x[-1]}


def closed_loop_rhs(ex, ctrl, x0):
    """f(t, x) of the closed loop (the generated module's ``closed_loop``, through
    :class:`ssmc.continuous.ClosedLoop`) and its call counter."""
    from ssmc.continuous import ClosedLoop

    rhs = ClosedLoop(ex.manifold, ctrl)
    rhs(0.0, np.asarray(x0, dtype=float))                # compile / load before timing
    rhs.nfev = 0

    class _Calls:                                        # calls[0] reads and resets rhs.nfev
        def __getitem__(self, i):
            return rhs.nfev

        def __setitem__(self, i, v):
            rhs.nfev = v

    return rhs, _Calls()


def bench_ivp(ex, ctrl, x0, horizon, x_euler):
    from scipy.integrate import solve_ivp

    f, calls = closed_loop_rhs(ex, ctrl, x0)
    out = {}
    for method, opts in (("RK45", {}), ("LSODA", {"max_step": ex.dt})):
        calls[0] = 0
        t = time.perf_counter()
        sol = solve_ivp(f, (0.0, horizon), np.asarray(x0, dtype=float), method=method, **opts)
        wall = time.perf_counter() - t
        x_end = sol.y[:, -1]
        out[method] = {"wall_s": wall, "nfev": int(sol.nfev), "rhs_calls": calls[0], "accepted_steps": len(sol.t) - 1,
                       "success": bool(sol.success), "message": sol.message,
                       "euler_equivalent_steps_per_s": (horizon / ex.dt) / wall,
                       "dist_to_euler": float(np.linalg.norm(x_end - x_euler)), "x_end": x_end.tolist()}
    return out


_STARTUP_PROBE = r"""
import time; T0 = time.perf_counter()
import numpy, scipy.optimize, scipy.spatial; T1 = time.perf_counter()
import sympy; T2 = time.perf_counter()
import numba; T3 = time.perf_counter()
import warnings
from ssmc import examples, codegen, distance
from ssmc.control import RobustController
from ssmc.simulation import simulate; T4 = time.perf_counter()
ex = examples.get("example2"); x0 = (3.5, 1.5)
ctrl = RobustController(ex.default_transient(x0), ex.q, gamma=ex.gamma); T5 = time.perf_counter()
mod = codegen.load(ex.manifold, "numba"); T6 = time.perf_counter()
distance.sample_tree(ex.energy.cbf.unsafe); T7 = time.perf_counter()      # dD samples for the barrier margin
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    simulate(ex.manifold, ctrl, x0, 1e-3, record_every=1000)     # first call: numba loads run() from its cache
    T8 = time.perf_counter()
    simulate(ex.manifold, ctrl, x0, 15.0); T9 = time.perf_counter()
import json
print(json.dumps({"import numpy+scipy": T1 - T0, "import sympy": T2 - T1, "import numba": T3 - T2,
                  "import ssmc": T4 - T3, "build example2 (sympy)": T5 - T4, "codegen.load (key + module import)": T6 - T5,
                  "metrics: sample dD (first use)": T7 - T6, "first simulate(): numba cache load": T8 - T7,
                  "simulate 15 s incl. metrics": T9 - T8, "total in process": T9 - T0}))
"""


def bench_startup(repeat=3):
    """Wall time of ``python -m ssmc simulate example2 ...`` (warm caches) and where it goes."""
    import subprocess

    cmd = [sys.executable, "-m", "ssmc", "simulate", "example2", "--x0", "3.5", "1.5", "--controller", "robust",
           "--horizon", "15"]
    subprocess.run(cmd, capture_output=True, check=False)          # warm the caches
    walls = []
    for _ in range(repeat):
        t = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, check=False)
        walls.append(time.perf_counter() - t)
    parts = []
    for _ in range(repeat):
        q = subprocess.run([sys.executable, "-c", _STARTUP_PROBE], capture_output=True, text=True, check=True)
        parts.append(json.loads(q.stdout.strip().splitlines()[-1]))
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    bare = time.perf_counter() - t
    return {"cli_command": " ".join(["python"] + cmd[1:]), "cli_returncode": p.returncode,
            "cli_wall_median_s": statistics.median(walls), "cli_wall_all_s": walls, "python_bare_start_s": bare,
            "breakdown_median_s": {k: statistics.median(d[k] for d in parts) for k in parts[0]}}


#: The issue's measurement of the whole process: the same run at two horizons; the difference
#: of the medians is what one million Euler steps cost end to end (summary included).
CLI_DIFF = ["simulate", "example2", "--x0", "3.0", "1.5", "--controller", "robust", "--alpha", "3", "--beta", "-1",
            "--tf", "2.5"]
CLI_HORIZONS = (10.0, 110.0)


def bench_cli_differential(repeat=11):
    """``cli_steps_per_s``: (steps at 110 s - steps at 10 s) / (median wall at 110 s - at 10 s),
    whole processes, interleaved, warm caches."""
    import subprocess

    walls = {h: [] for h in CLI_HORIZONS}
    steps = {}
    for h in CLI_HORIZONS:                     # warm the caches
        subprocess.run([sys.executable, "-m", "ssmc", *CLI_DIFF, "--horizon", f"{h:g}"], capture_output=True)
    for _ in range(repeat):
        for h in CLI_HORIZONS:
            cmd = [sys.executable, "-m", "ssmc", *CLI_DIFF, "--horizon", f"{h:g}", "--json"]
            t = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True, check=True)
            walls[h].append(time.perf_counter() - t)
            steps[h] = json.loads(p.stdout)["steps"]
    lo, hi = CLI_HORIZONS
    dt = statistics.median(walls[hi]) - statistics.median(walls[lo])
    dt_min = min(walls[hi]) - min(walls[lo])
    return {"cli_command": " ".join(["python", "-m", "ssmc", *CLI_DIFF, "--horizon", "H"]),
            "cli_wall_median_s": {f"{h:g}": statistics.median(w) for h, w in walls.items()},
            "cli_wall_min_s": {f"{h:g}": min(w) for h, w in walls.items()},
            "cli_steps": {f"{h:g}": steps[h] for h in CLI_HORIZONS},
            "cli_steps_per_s": (steps[hi] - steps[lo]) / dt if dt > 0 else None,
            "cli_steps_per_s_from_fastest": (steps[hi] - steps[lo]) / dt_min if dt_min > 0 else None}


def run(names, repeat, python_horizon, ivp_horizon):
    from ssmc import examples
    from ssmc.control import RobustController

    res = {}
    for name in names:
        x0 = CASES[name]
        ex = examples.get(name)
        ctrl = RobustController(ex.default_transient(x0), ex.q, gamma=ex.gamma)
        horizon = HORIZONS.get(name, ex.horizon)
        pk = bench_package(ex, ctrl, x0, horizon, repeat)
        py = bench_python(ex, ctrl, x0, python_horizon, max(1, repeat // 3))
        tr = pk["rec"]["trajectory"]
        k_ivp = int(round(ivp_horizon / ex.dt))
        x_euler = tr.x[k_ivp]
        ivp = bench_ivp(ex, ctrl, x0, ivp_horizon, x_euler)
        pk_sps = pk["rec"]["steps"] / pk["rec"]["run_median_s"]
        py_sps = py["steps"] / py["run_median_s"]
        r = {"x0": list(x0), "horizon_s": horizon, "dt": ex.dt,
             "package_steps": pk["rec"]["steps"],
             "package_steps_per_s": pk_sps,
             "package_best_steps_per_s": pk["rec"]["steps"] / pk["rec"]["run_best_s"],
             "package_norecord_steps_per_s": pk["norec"]["steps"] / pk["norec"]["run_median_s"],
             "package_run_median_s": pk["rec"]["run_median_s"],
             "simulate_call_median_s": pk["rec"]["simulate_median_s"],
             "simulate_steps_per_s": pk["rec"]["steps"] / pk["rec"]["simulate_median_s"],
             "simulate_call_norecord_median_s": pk["norec"]["simulate_median_s"],
             "python_loop_horizon_s": python_horizon, "python_loop_steps": py["steps"],
             "python_loop_steps_per_s": py_sps,
             "python_loop_dist_to_euler": float(np.linalg.norm(py["x_end"] - tr.x[py["steps"]])),
             "ivp_horizon_s": ivp_horizon, "x_end_euler": x_euler.tolist(),
             "speedup_package_vs_python_loop": pk_sps / py_sps}
        for method, d in ivp.items():
            key = method.lower()
            r[f"{key}_euler_equivalent_steps_per_s"] = d["euler_equivalent_steps_per_s"]
            r[f"{key}_wall_s"] = d["wall_s"]
            r[f"{key}_nfev"] = d["nfev"]
            r[f"{key}_accepted_steps"] = d["accepted_steps"]
            r[f"{key}_dist_to_euler"] = d["dist_to_euler"]
            r[f"{key}_success"] = d["success"]
            r[f"speedup_package_vs_{key}"] = pk_sps / d["euler_equivalent_steps_per_s"]
        res[name] = r
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--example", action="append", choices=sorted(CASES), help="repeatable; default: both")
    ap.add_argument("--repeat", type=int, default=7, help="timed runs of the compiled loop (median reported)")
    ap.add_argument("--python-horizon", type=float, default=0.5)
    ap.add_argument("--ivp-horizon", type=float, default=1.0)
    ap.add_argument("--no-startup", action="store_true", help="skip timing the command-line process")
    args = ap.parse_args(argv)
    names = args.example or list(CASES)
    mach = machine()
    t0 = time.perf_counter()
    res = run(names, max(1, args.repeat), args.python_horizon, args.ivp_horizon)
    startup = None if args.no_startup else bench_startup()
    diff = None if args.no_startup else bench_cli_differential()
    keys = ("simulate_steps_per_s", "package_steps_per_s", "package_best_steps_per_s", "package_norecord_steps_per_s", "python_loop_steps_per_s",
            "rk45_euler_equivalent_steps_per_s", "lsoda_euler_equivalent_steps_per_s")
    if args.json:
        # top level: the slowest example (the figure that must meet a target for *either* one)
        out = {"machine": mach, **{k: min(r[k] for r in res.values()) for k in keys},
               "cli_steps_per_s": diff and diff["cli_steps_per_s"],
               "loop_steps_per_s": min(r["package_steps_per_s"] for r in res.values()),
               "cli_differential": diff, "examples": res, "startup": startup,
               "benchmark_wall_s": time.perf_counter() - t0}
        print(json.dumps(out, indent=1))
        return 0
    print(f"machine: {mach['cores']} cores ({mach['usable_cores']} usable), {mach['cpu']}, "
          f"load average {mach['load_average']}")
    print(f"         python {mach['python']}, numpy {mach['numpy']}, scipy {mach['scipy']}, numba {mach['numba']}")
    for name, r in res.items():
        print(f"\n{name}  x0={tuple(round(v, 6) for v in r['x0'])}  robust controller, disturbance on, dt={r['dt']:g}")
        print(f"  package (compiled loop inside simulate, {r['package_steps']} steps over {r['horizon_s']:g} s, "
              f"recording every step)")
        print(f"    {r['package_steps_per_s'] / 1e6:8.2f} M steps/s median   {r['package_best_steps_per_s'] / 1e6:.2f} best"
              f"   ({r['package_run_median_s'] * 1e3:.1f} ms)")
        print(f"    {r['package_norecord_steps_per_s'] / 1e6:8.2f} M steps/s median without recording")
        print(f"    whole simulate() call incl. summary metrics: {r['simulate_call_median_s'] * 1e3:.0f} ms median "
              f"({r['simulate_call_norecord_median_s'] * 1e3:.0f} ms without recording)")
        print(f"  python loop (same generated loop interpreted, {r['python_loop_horizon_s']:g} s)")
        print(f"    {r['python_loop_steps_per_s'] / 1e3:8.1f} k steps/s      ||x_end - Euler|| = {r['python_loop_dist_to_euler']:.1e}"
              f"   package is {r['speedup_package_vs_python_loop']:.0f}x faster")
        print(f"  scipy solve_ivp on the same closed loop over {r['ivp_horizon_s']:g} s "
              f"(Euler x_end = {np.round(r['x_end_euler'], 6).tolist()})")
        for key, label in (("rk45", "RK45 (default tolerances)"), ("lsoda", "LSODA (max_step = dt)")):
            print(f"    {label:<26} {r[f'{key}_wall_s']:7.2f} s  {r[f'{key}_nfev']:8d} RHS evals  "
                  f"{r[f'{key}_accepted_steps']:7d} steps  ||x_end - Euler|| = {r[f'{key}_dist_to_euler']:.1e}"
                  f"{'' if r[f'{key}_success'] else '  (FAILED)'}")
            print(f"    {'':<26} {r[f'{key}_euler_equivalent_steps_per_s'] / 1e3:7.1f} k Euler-equivalent steps/s;"
                  f" package is {r[f'speedup_package_vs_{key}']:.0f}x faster")
    if startup:
        print(f"\nprocess start-up (warm caches): {startup['cli_command']}")
        print(f"  {startup['cli_wall_median_s']:.2f} s wall, median of {len(startup['cli_wall_all_s'])} "
              f"(bare python start {startup['python_bare_start_s']:.2f} s); where it goes (median, in process):")
        for k, v in startup["breakdown_median_s"].items():
            print(f"    {k:<38} {v:6.2f} s")
    if diff:
        print(f"\nwhole process, end to end: {diff['cli_command']} at H = 10 and 110 s")
        print(f"  median wall {diff['cli_wall_median_s']}; {diff['cli_steps_per_s'] / 1e6:.2f} M steps/s "
              "(differential, summary included)")
    print(f"\n(benchmark took {time.perf_counter() - t0:.0f} s; the machine may be shared: repeat when quiet)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
