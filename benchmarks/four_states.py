"""How long does the design check of a 4-state system take?  ``python benchmarks/four_states.py [--json] [--repeat K]``.

The system is the one of ``tests/library/test_verdicts.py::four_state_manifold`` (a 4-state double
integrator with two inputs round a box obstacle).  Each case is a whole process,
``python -c ...``: the imports, the sympy build of the manifold and ``ssmc.checks.check_design``
(the CBF conditions on 201^4 points or quasi-random ones, the connectivity cells, ...), which is
what the test runs.  Measured per process: wall time from outside, the time from the first
import to the end of the check from inside, and the peak resident set size (``ru_maxrss``:
KiB on Linux, bytes on macOS).

* **cold**: a new, empty ``SSMC_CACHE_DIR`` and ``NUMBA_CACHE_DIR`` (nothing generated or
  compiled yet);
* **warm**: ``--repeat`` more processes on the same directories, after the cold one filled them.

The first edition of the check needed 11.7 GiB and 32 s; the test keeps the memory bound
(2 GiB, a property of the code's sampling budget), not a time: the time depends on the machine
and on its load, so it is measured here.  This is a measurement, not a test: nothing is asserted.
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

TESTS = Path(__file__).resolve().parents[1] / "tests"

_CHILD = """
import json, resource, sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
from test_verdicts import four_state_manifold
from ssmc import checks
man = four_state_manifold(); t1 = time.perf_counter()
tab = checks.check_design(man); t2 = time.perf_counter()
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * (1 if sys.platform == "darwin" else 1024)
con = next(r for r in tab if r.name.startswith("Assumption 2"))
print(json.dumps({"build_s": t1 - t0, "check_s": t2 - t1, "inside_s": t2 - t0, "peak_rss_bytes": rss,
                  "rows": len(list(tab)), "connectivity": str(con.holds)}))
"""


def one(env):
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", _CHILD, str(TESTS)], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    row = {"exit": p.returncode, "wall_s": round(wall, 2)}
    if p.returncode == 0:
        d = json.loads(p.stdout.strip().splitlines()[-1])
        row.update(build_s=round(d["build_s"], 2), check_s=round(d["check_s"], 2), inside_s=round(d["inside_s"], 2),
                   peak_rss_MiB=round(d["peak_rss_bytes"] / 2 ** 20, 1), rows=d["rows"],
                   connectivity=d["connectivity"])
    else:
        row["error"] = p.stderr.strip().splitlines()[-1:]
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeat", type=int, default=3, help="warm processes (median reported)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat: needs K >= 1, got {args.repeat}")
    with tempfile.TemporaryDirectory(prefix="ssmc-bench-4states-") as tmp:
        env = dict(os.environ, SSMC_CACHE_DIR=os.path.join(tmp, "ssmc"), NUMBA_CACHE_DIR=os.path.join(tmp, "numba"))
        cold = one(env)
        warm = [one(env) for _ in range(args.repeat)]
    ok = [w for w in warm if w["exit"] == 0]
    out = {"cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2), "python": sys.version.split()[0],
           "cold": cold, "warm": warm,
           "warm_wall_median_s": statistics.median(w["wall_s"] for w in ok) if ok else None,
           "warm_peak_rss_max_MiB": max(w["peak_rss_MiB"] for w in ok) if ok else None}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{out['cpus']} cores, load {out['load_1min']:.2f}, python {out['python']}")
    print(f"{'case':>6} {'wall s':>8} {'build s':>8} {'check s':>8} {'peak RSS MiB':>13}  connectivity")
    for label, r in [("cold", cold)] + [("warm", w) for w in warm]:
        if r["exit"] != 0:
            print(f"{label:>6} exit {r['exit']}: {r.get('error')}")
            continue
        print(f"{label:>6} {r['wall_s']:>8.1f} {r['build_s']:>8.1f} {r['check_s']:>8.1f} {r['peak_rss_MiB']:>13}  "
              f"{r['connectivity']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
