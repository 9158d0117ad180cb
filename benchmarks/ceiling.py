"""How fast can this closed loop go on this machine?  ``python benchmarks/ceiling.py [--json] [--repeat K]``.

Issue 11 asked for the compiled loop at >= 12 M steps/s (recording every step) and a batch at
>= 25 M steps/s on 2 cores, from a hand-inlined numba loop said to reach 14.8-15.4 M steps/s on
one core.  This benchmark rebuilds that reference: Example 2 from x0 = (3.5, 1.5), robust
controller with the paper's phi, disturbance on, dt = 1e-4, 15 s, as straight-line numba code
that keeps only the state (no recording, no statistics, no region or finiteness tests), with
the generated loop's expressions in the generated loop's operation order.  It times, in one run
and interleaved (best and median of ``--repeat`` calls each):

* ``package``: the package's compiled ``run()`` recording every step (as ``simulate()`` runs it);
* ``package_norec``: the same, recording only the first step (as the batch runs it);
* ``inlined``: the hand-inlined loop;
* ``inlined_all_cores``: ``2 x cores`` copies of it in a ``numba.prange`` loop, as the batch
  spreads its runs: the aggregate rate the hardware allows for this arithmetic (the batch's
  ceiling);
* ``inlined_path`` and ``inlined_path_all_cores``: the same two with the one piece of
  bookkeeping every step of every run must do, the batch's included: the length of the Euler
  path (``h ||x'||``, a square root per step), which bounds the distance to ``D`` between the
  kept states (the search between steps of ``ssmc.simulate`` and ``ssmc.batch`` needs it); the
  second ceiling of the batch (``benchmarks/batch.py`` reads its rate against both);

and prints the ratios, and whether the hand-inlined loop ends at the package's final state bit
for bit (it must: the same arithmetic in the same order), path length included.  The transcendental calls every step
(tanh, exp twice, sin, and cos/sin of phi while reaching; glibc's, which numba calls) are the
same in both, so the ratio shows what the package's bookkeeping costs on top of the arithmetic.
This is a measurement, not a test: nothing is asserted.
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

import numpy as np
from numba import njit, prange


@njit(cache=False, nogil=True, error_model="numpy")
def inlined(x0, dt, nsteps, pa, pb, pc, tf, q, gamma, eps, mu, bl, path=False):
    """Euler on Example 2's robust closed loop; only the state is kept (see the module doc), and
    with ``path`` the length of the Euler path.  Returns ``[x0, x1, path length]`` (0 without)."""
    _x0, _x1 = x0[0], x0[1]
    _path = 0.0
    _ci1 = math.exp(-4)
    for k in range(nsteps):
        _t = k * dt
        _f0 = _x1
        _f1 = -_x0 - _x1 - (1.0/5.0)*(4 + math.exp(-100*abs(_x1)))*math.tanh(10*_x1)
        _dl0 = -5*math.sin(10*_t)
        if _t < tf:
            _cos = math.cos(_t)
            _sin = math.sin(_t)
            _phi0 = pa + pb * _cos + pc * _sin
            _dphi0 = -pb * _sin + pc * _cos
        else:
            _phi0 = 0.0
            _dphi0 = 0.0
        if (1 - _x0 < 0.0) and (_x0 - 3 < 0.0) and (-_x1 - 1 < 0.0) and (_x1 - 1 < 0.0):
            _ci0 = _x1**2
            _ci2 = _ci0 - 1
            _ci3 = _x0 - 2
            _ci4 = _ci3**2 - 1
            _ci5 = math.exp(1/_ci4 + 1/_ci2)
            _ci6 = 1000*_ci5
            _ci7 = 2000*_ci5
            _ci8 = _ci3/_ci4**2
            _ci9 = _ci2**(-2)
            _ci10 = _ci9*_x1
            _ci11 = -_ci10*_ci7 + _x0 + 2*_x1
            _ci12 = 4000*_ci5
            _e2 = -_ci7*_ci8 + 2*_x0 + _x1
            _e3 = _ci11
            _e5 = _ci10*_ci12*_ci8 + 1
            _e6 = 2*_ci0*_ci12/_ci2**3 + 2*_ci0*_ci7/_ci2**4 - 2*_ci6*_ci9 + 2
        else:
            _e2 = 2*_x0 + _x1
            _e3 = _x0 + 2*_x1
            _e5 = 1.0
            _e6 = 2.0
        _a = 0.0 + _e2 * _f0 + _e3 * _f1
        _b0 = 0.0 + _e2 * 0.0 + _e3 * 1.0
        _bb = 0.0 + _b0 * _b0
        _un0 = 0.0
        if _bb > 0.0:
            r = math.sqrt(_a * _a + gamma * _bb * _bb)
            _num = _a + r if _a > 0.0 else gamma * _bb * _bb / (r - _a)
            _un0 = -_num / _bb * _b0
        _gs0_0 = 0.0 + _e5 * 0.0 + _e6 * 1.0
        _s0 = 0.0 + _gs0_0 * (_e3 - _phi0)
        _v0 = 0.0 + _e5 * (_f0 + 0.0 * _un0) + _e6 * (_f1 + 1.0 * _un0)
        _w0 = _v0 / _gs0_0
        _z0 = _dphi0 / _gs0_0
        _rho0 = abs(_w0) + eps * abs(_un0) + 5.0
        gain = (_rho0 + abs(_z0) + q) / (1.0 + mu)
        _qs = abs(_s0)
        _den = _qs if _qs > bl else bl
        _u0 = _un0 - gain * _s0 / _den if _den > 0.0 else _un0
        _tmp0 = _u0 + _dl0 + 0.0 * _u0
        _xd0 = _f0 + 0.0 * _tmp0
        _xd1 = _f1 + 1.0 * _tmp0
        _x0 = _x0 + dt * _xd0
        _x1 = _x1 + dt * _xd1
        if path:
            _path += dt * math.sqrt(0.0 + _xd0 * _xd0 + _xd1 * _xd1)
    return np.array([_x0, _x1, _path])


@njit(cache=False, parallel=True)
def inlined_parallel(x0, dt, nsteps, pa, pb, pc, tf, q, gamma, eps, mu, bl, runs, path=False):
    """``runs`` copies of :func:`inlined` spread over the cores (numba prange): the batch's ceiling."""
    out = np.empty((runs, 3))
    for r in prange(runs):
        out[r] = inlined(x0, dt, nsteps, pa, pb, pc, tf, q, gamma, eps, mu, bl, path)
    return out


def loop_arguments():
    """The generated module of Example 2, the arguments of its ``run()`` for the ceiling's run
    (captured from ``simulate``), and those of :func:`inlined` (without ``path``)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import simulate as bench            # benchmarks/simulate.py: the timer that captures run()'s arguments
    from ssmc import codegen, examples
    from ssmc.control import RobustController

    ex = examples.get("example2")
    x0, horizon = (3.5, 1.5), 15.0
    ctrl = RobustController(ex.default_transient(x0), q=ex.q)
    mod = codegen.load(ex.manifold, "numba")
    with bench._RunTimer(mod) as timer:
        bench._simulate(ex, ctrl, x0, horizon, record_every=1)
    args = list(timer.args)
    (x_0, _k0, dt, nsteps, dt_last, mode, pa, pb, pc, tf, q, gamma, eps, mu, scale, bl) = args[:16]
    if not (dt_last == dt and mode == 1 and scale == 1.0 and len(pa) == 1):
        raise SystemExit("ceiling.py: unexpected loop arguments; the hand-inlined loop is Example 2's robust loop")
    return mod, args, (x_0, dt, nsteps, pa[0], pb[0], pc[0], tf, q, gamma, eps, mu, bl)


def all_cores(inl, path, runs=None):
    """One timed call of :func:`inlined_parallel` (``runs`` copies, default ``2 x cores``), with or
    without the path length: its aggregate rate in Euler steps per second."""
    runs = runs or 2 * (os.cpu_count() or 1)
    t = time.perf_counter()
    inlined_parallel(*inl, runs, path)
    return runs * inl[2] / (time.perf_counter() - t)


def compile_all_cores(inl):
    """Compile :func:`inlined` and :func:`inlined_parallel` (both values of ``path``) on a short run."""
    short = inl[:2] + (10,) + inl[3:]
    for path in (False, True):
        inlined(*short, path)
        inlined_parallel(*short, 2, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=15)
    a = ap.parse_args(argv)
    if a.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {a.repeat}")
    mod, args, inl = loop_arguments()
    from ssmc import loop_codes
    nsteps = inl[2]

    def fresh(rec_all):
        b = [v.copy() if isinstance(v, np.ndarray) else v for v in args]
        if not rec_all:
            b[18] = nsteps + 1                        # rec_every: only step 0 recorded (the batch's way)
        return b

    ref = mod.run(*fresh(True))
    b = fresh(False)
    mod.run(*b)
    path_ref = b[32][loop_codes.STATS.index("path_since_record")]   # after the record of step 0 only: the whole path
    xi = inlined(*inl, True)
    runs = 2 * (os.cpu_count() or 1)
    compile_all_cores(inl)
    names = ("package", "package_norec", "inlined", "inlined_path", "inlined_all_cores", "inlined_path_all_cores")
    times = {name: [] for name in names}
    for _ in range(a.repeat):
        for name in times:
            b = fresh(name == "package")
            path = "path" in name
            t = time.perf_counter()
            if name.startswith("inlined") and name.endswith("all_cores"):
                inlined_parallel(*inl, runs, path)
            elif name.startswith("inlined"):
                inlined(*inl, path)
            else:
                mod.run(*b)
            times[name].append(time.perf_counter() - t)
    per = {k: nsteps * (runs if k.endswith("all_cores") else 1) for k in times}
    rate = {k: {"best": per[k] / min(v), "median": per[k] / statistics.median(v)} for k, v in times.items()}
    out = {"steps": int(nsteps), "repeat": a.repeat, "cpus": os.cpu_count(), "load": os.getloadavg()[0],
           "steps_per_s": rate, "same_final_state": bool(np.array_equal(ref, xi[:2])),
           "same_path_length": bool(path_ref == xi[2]),
           "package_over_inlined_best": rate["package"]["best"] / rate["inlined"]["best"],
           "norec_over_inlined_best": rate["package_norec"]["best"] / rate["inlined"]["best"],
           "norec_over_inlined_path_best": rate["package_norec"]["best"] / rate["inlined_path"]["best"]}
    if a.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"Example 2, robust, {nsteps:,} Euler steps; {out['cpus']} CPUs, load {out['load']:.2f}; best / median of {a.repeat}")
    for k, v in rate.items():
        print(f"  {k:22s} {v['best'] / 1e6:6.2f} / {v['median'] / 1e6:6.2f} M steps/s")
    print(f"  package / inlined (best): {out['package_over_inlined_best']:.3f}; without recording "
          f"{out['norec_over_inlined_best']:.3f} (against the ceiling with the path length "
          f"{out['norec_over_inlined_path_best']:.3f}); same final state bit for bit: {out['same_final_state']}, "
          f"same path length: {out['same_path_length']}")
    return 0


if __name__ == "__main__":
    warnings.simplefilter("ignore")
    sys.exit(main())
