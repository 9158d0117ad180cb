"""What a user waits for at the command line: whole ``python -m ssmc`` processes, warm.

    python benchmarks/warm_commands.py [--json] [--repeat 3]

Each command runs ``--repeat`` times as a new process (so imports, numba's start-up and every
per-process computation count), after one warm-up run that fills the caches, in two ways:

* ``memo``: as a user runs it, with the results that depend only on the package and the
  machine read from ``~/.cache/ssmc/memo`` (:mod:`ssmc.memo`: the check rows, the examples'
  design hypotheses);
* ``no memo``: the same with ``SSMC_MEMO=off``, every such result recomputed in the process.

The compiled loop is warm in both (numba's on-disk cache).  Wall times are the median and the
best of the repeats; the machine's load is printed with them, as it moves every figure.  This
is a measurement, not a test: nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

COMMANDS = {
    "simulate": ["simulate", "example2", "--x0", "3.5", "1.5", "--controller", "robust", "--horizon", "15", "--json"],
    "check": ["check", "--json"],
}


def _time(argv, env):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "ssmc", *argv], capture_output=True, text=True, env=env)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"warm_commands: {' '.join(argv)} failed (exit {p.returncode}): {p.stderr.strip()[-300:]}")
    return dt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.repeat < 1:
        ap.error("--repeat must be at least 1")
    out = {"load_before": os.getloadavg()[0], "repeat": a.repeat, "commands": {}}
    for name, cmd in COMMANDS.items():
        res = {}
        for mode, extra in (("memo", {}), ("no memo", {"SSMC_MEMO": "off"})):
            env = dict(os.environ, **extra)
            _time(cmd, env)                                  # warm-up: fills the caches
            ts = [_time(cmd, env) for _ in range(a.repeat)]
            res[mode] = {"median_s": round(statistics.median(ts), 2), "best_s": round(min(ts), 2)}
        out["commands"][name] = res
    out["load_after"] = os.getloadavg()[0]
    if a.json:
        print(json.dumps(out))
        return 0
    print(f"load average {out['load_before']:.2f} before, {out['load_after']:.2f} after; {a.repeat} runs each")
    for name, res in out["commands"].items():
        print(f"python -m ssmc {' '.join(COMMANDS[name])}")
        for mode, r in res.items():
            print(f"  {mode:8s} median {r['median_s']:6.2f} s   best {r['best_s']:6.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
