"""Peak memory of long runs under the memory budget: ``python benchmarks/memory.py [--json] [--long]``.

Each case is a whole process, ``python -m ssmc simulate example2 --x0 3.5 1.5 --horizon H
--json`` (robust controller, dt = 1e-4), measured from outside with ``/usr/bin/time -v``:
wall time, peak resident set size, and what the run did (steps, the verdict, one recorded
step in k).  The first case (``--horizon 1``) is the process's baseline: the interpreter,
sympy, numba and the compiled loop, which the budget does not cover.  The budget
(``--max-memory``, default 2 GiB) bounds what the run itself allocates: the time series and the
summary's working memory (:func:`ssmc.records.plan_records`).

``--long`` adds ``--horizon 2e5`` (2e9 Euler steps, several minutes).  This is a measurement,
not a test: nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time

HORIZONS = (1.0, 1e3, 2e4)
LONG = (2e5,)


def measure(horizon, max_memory="2GiB"):
    cmd = ["/usr/bin/time", "-v", sys.executable, "-m", "ssmc", "simulate", "example2", "--x0", "3.5", "1.5",
           "--horizon", f"{horizon:g}", "--max-memory", max_memory, "--json"]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
    row = {"horizon_s": horizon, "max_memory": max_memory, "exit": p.returncode, "wall_s": round(wall, 2),
           "peak_rss_MiB": round(int(rss.group(1)) / 1024, 1) if rss else None}
    if p.returncode == 0:
        s = json.loads(p.stdout)
        row.update(steps=s["steps"], verdict=s["verdict"], recorded_every=s["recorded_every"],
                   note=(s["notes"][0] if s["notes"] else None))
    else:
        row["error"] = [ln for ln in p.stderr.splitlines() if ln.startswith("ssmc:")][:1]
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--long", action="store_true", help="also --horizon 2e5 (2e9 steps)")
    args = ap.parse_args(argv)
    rows = [measure(h) for h in HORIZONS + (LONG if args.long else ())]
    base = rows[0]["peak_rss_MiB"]
    for r in rows:
        r["above_baseline_MiB"] = None if r["peak_rss_MiB"] is None else round(r["peak_rss_MiB"] - base, 1)
    out = {"cpus": os.cpu_count(), "load_1min": os.getloadavg()[0], "cases": rows}
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print(f"{os.cpu_count()} cores, load {out['load_1min']:.2f}")
    print(f"{'horizon':>9} {'wall s':>8} {'peak RSS MiB':>13} {'above base':>11} {'steps':>14}  one in k  verdict")
    for r in rows:
        print(f"{r['horizon_s']:>9g} {r['wall_s']:>8.1f} {r['peak_rss_MiB']:>13} {r['above_baseline_MiB']:>11} "
              f"{r.get('steps', '-'):>14}  {r.get('recorded_every', '-'):>8}  {r.get('verdict', r.get('error'))}")


if __name__ == "__main__":
    main()
