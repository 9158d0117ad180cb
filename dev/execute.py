"""Re-execute the book's notebooks in place and record the environment that executed them.

    .venv/bin/python dev/execute.py                      # every notebook, on an empty cache
    .venv/bin/python dev/execute.py book/06_example2.ipynb --keep-cache

The cache (``~/.cache/ssmc`` or ``SSMC_CACHE_DIR``) is wiped first, unless ``--keep-cache``, so
the stored outputs come from freshly generated and compiled code.  Each notebook runs in a fresh
kernel, two at a time, in ``book/``.  Afterwards ``book/executed_on.json`` records, for each
notebook executed, the floating-point fingerprint of this environment
(:func:`ssmc.memo.fingerprint`), and for that fingerprint the processor and numpy's kernels.  nbval reads it (``tests/nbval_strict.py``): the figures of
chattering runs, which follow the last bits, are compared byte for byte only in an environment
with that fingerprint; elsewhere their numbers are compared, not their pixels.

Then check what moved: ``python dev/compare_outputs.py --git HEAD book/*.ipynb``, and ``make test``.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import glob
import json
import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RECORD = ROOT / "book" / "executed_on.json"


def execute(path):
    import nbformat
    from nbclient import NotebookClient

    t0 = time.time()
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=3600, kernel_name="python3",
                   resources={"metadata": {"path": str(Path(path).parent)}}).execute()
    # an exception in a display formatter (a figure that fails to render) is stored as an error
    # output without failing the cell; a stderr stream fails the strict book build: refuse both
    for i, cell in enumerate(nb.cells):
        for out in cell.get("outputs", []):
            if out.get("output_type") == "error" or (out.get("output_type") == "stream" and out.get("name") == "stderr"):
                what = out.get("ename") or "output on stderr"
                raise RuntimeError(f"cell {i} stored {what}: {(out.get('evalue') or out.get('text') or '')[:200]}")
    nbformat.write(nb, path)
    return path, time.time() - t0


def environment():
    """What ``book/executed_on.json`` records about this environment."""
    import numpy as np

    from ssmc import memo

    return {"fingerprint": memo.fingerprint(), "cpu": memo.describe_machine(),
            "python": sys.version.split()[0], "numpy": np.__version__,
            "variables": {v: os.environ[v] for v in ("GLIBC_TUNABLES", "NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE")
                          if v in os.environ}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("notebooks", nargs="*", help="default: book/*.ipynb")
    p.add_argument("--keep-cache", action="store_true", help="do not wipe the cache first")
    p.add_argument("--jobs", type=int, default=2)
    a = p.parse_args(argv)
    notebooks = a.notebooks or sorted(glob.glob(str(ROOT / "book" / "*.ipynb")))
    if a.jobs < 1:
        print("execute: --jobs must be at least 1", file=sys.stderr)
        return 2
    missing = [n for n in notebooks if not Path(n).is_file()]
    if missing:
        print(f"execute: no such notebook: {', '.join(missing)}", file=sys.stderr)
        return 2
    from ssmc.codegen import cache_dir

    if not a.keep_cache:
        shutil.rmtree(cache_dir(), ignore_errors=True)
        print(f"execute: wiped the cache {cache_dir()}", flush=True)
    os.environ["PATH"] = str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", "")
    failed = []
    with cf.ThreadPoolExecutor(a.jobs) as pool:
        futures = {pool.submit(execute, n): n for n in notebooks}
        for fut in cf.as_completed(futures):
            try:
                path, secs = fut.result()
                print(f"execute: {Path(path).name}: {secs:.0f} s", flush=True)
            except Exception as exc:   # a cell raised: name the notebook, keep the others going
                failed.append(futures[fut])
                print(f"execute: {Path(futures[fut]).name} FAILED: {type(exc).__name__}: "
                      f"{str(exc).splitlines()[0] if str(exc) else ''}", flush=True)
    if failed:
        print(f"execute: {len(failed)} notebook(s) failed; {RECORD.name} not written", file=sys.stderr)
        return 1
    env = environment()
    record = json.loads(RECORD.read_text(encoding="utf-8")) if RECORD.is_file() else {}
    record.setdefault("environments", {})[env["fingerprint"]] = {k: v for k, v in env.items() if k != "fingerprint"}
    record.setdefault("notebooks", {}).update({Path(n).name: env["fingerprint"] for n in notebooks})
    used = set(record["notebooks"].values())
    record["environments"] = {k: v for k, v in record["environments"].items() if k in used}
    RECORD.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"execute: recorded this environment in {RECORD.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
