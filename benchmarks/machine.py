"""How fast is this machine's interpreter?  ``python benchmarks/machine.py [--json] [--repeat 5]``.

Times a pure-Python loop of 10**7 integer additions, the probe against which the other numbers
of ``docs/performance.md`` are read: most of the test suite's time is interpreted Python
(sympy, the studies' bookkeeping), so a machine whose probe takes twice as long takes about
twice as long for ``make test`` too, while the compiled loop (``benchmarks/ceiling.py``) moves
much less.  The machine's load average is printed with it.  This is a measurement, not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time


def probe():
    t0 = time.perf_counter()
    s = 0
    for i in range(10 ** 7):
        s += i
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat: needs K >= 1, got {args.repeat}")
    times = [probe() for _ in range(args.repeat)]
    out = {"python_loop_1e7_s_median": round(statistics.median(times), 3), "python_loop_1e7_s_best": round(min(times), 3),
           "load_average": [round(x, 2) for x in os.getloadavg()], "cpus": os.cpu_count()}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"pure-Python loop of 10^7 additions: median {out['python_loop_1e7_s_median']} s, best "
              f"{out['python_loop_1e7_s_best']} s ({args.repeat} runs; load {out['load_average']}, {out['cpus']} CPUs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
