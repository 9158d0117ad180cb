"""Command line for maps: ``python -m ssmc map EXAMPLE --controller KIND --grid K [...]``.

A safety map (:func:`ssmc.maps.safety_map`) of one of the paper's examples, locally, on a new
local Dask cluster (``--workers N``) or on a running one (``--scheduler ADDRESS``); the verdicts
are the same bit for bit.  Progress goes to stderr, one line per completed chunk; the counts
(or ``--json``) to stdout; ``--out`` writes the map as a figure (:func:`ssmc.general_plots.plot_map`).

Registered by :mod:`ssmc.cli` through :func:`add_parser`.  Bad input exits with status 2 and
one line (``ssmc: error: ...``), never a traceback: the errors are :class:`SSMCError`, which
the CLI's ``main`` prints.
"""
from __future__ import annotations

import math
import os
import sys
import time

from .cli_common import add_filter_options, dumps, filter_kwargs, parse_bytes
from .errors import SSMCError

#: The figure formats ``--out`` accepts (by the file's extension).
OUT_FORMATS = ("png", "pdf", "svg")


def add_parser(subparsers):
    """Add the ``map`` command to ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    p = subparsers.add_parser(
        "map", help="a safety map of a grid of initial conditions, locally or on a Dask cluster",
        description="Verdicts of every cell of a K x K (x K) grid at dt and dt/2 (see ssmc.maps). "
                    "Without --scheduler or --workers it runs on this machine.")
    p.add_argument("example", metavar="{example2,example3}", help="the paper's example")
    p.add_argument("--controller", required=True, metavar="{nominal,robust,smc,cbf-qp,robust-cbf,issf,tissf}",
                   help="nominal, robust (safe SMC with a designed phi per cell), smc (no phi), or a safety filter")
    p.add_argument("--grid", type=int, required=True, metavar="K", help="points per axis (K >= 2)")
    p.add_argument("--bounds", type=float, nargs="+", metavar="LO HI",
                   help="one LO HI pair per state (default: X widened by half its width on each side)")
    p.add_argument("--horizon", type=float, help="final time in seconds (default: the example's)")
    p.add_argument("--dt", type=float, help="Euler step (default: the example's, 1e-4); every cell also runs at dt/2")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS (tcp://host:8786)")
    where.add_argument("--workers", type=int, metavar="N", help="start a local Dask cluster of N worker processes")
    p.add_argument("--out", metavar="FILE", help="write the map as a figure (.png, .pdf or .svg)")
    p.add_argument("--max-memory", default="2GiB", metavar="SIZE",
                   help="memory budget of the map's arrays (default 2GiB; the interpreter and the compiled code, about "
                        "300 MiB, come on top); a larger grid is refused, naming the largest that fits")
    p.add_argument("--json", action="store_true", help="print the map as JSON (strict: no NaN or Infinity)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    add_filter_options(p)
    p.set_defaults(func=cmd_map)
    return p


def check_out(path):
    """Refuse, before any computation, an ``--out`` that cannot be written (nothing is created)."""
    ext = os.path.splitext(path)[1].lstrip(".").lower()
    if ext not in OUT_FORMATS:
        raise SSMCError(f"--out: {path!r} has no figure extension; name it .png, .pdf or .svg")
    full = os.path.realpath(path)     # a symbolic link is written through, to the file it names
    if os.path.isdir(full):
        raise SSMCError(f"--out: {path} is a directory; give a file name such as {os.path.join(path, 'map.png')}")
    parent = os.path.dirname(full)
    if not os.path.isdir(parent):
        raise SSMCError(f"--out: cannot write {path} (the directory {parent} does not exist); create it first")
    if not os.access(parent, os.W_OK | os.X_OK) or (os.path.exists(full) and not os.access(full, os.W_OK)):
        raise SSMCError(f"--out: cannot write {path} (not writable); choose another place")
    return ext


def default_bounds(example):
    """``X`` widened by half its width on each side, as ``[(lo, hi), ...]``."""
    b = example.manifold.region.require_box("the default map bounds (--bounds)")
    w = b[:, 1] - b[:, 0]
    return [(float(lo - wi / 2), float(hi + wi / 2)) for (lo, hi), wi in zip(b, w)]


def parse_bounds(values, n, example_name):
    """``--bounds`` as ``n`` (lo, hi) pairs, or an :class:`SSMCError` naming the fault; the pairs
    themselves are checked by :func:`ssmc.maps.check_map`."""
    if values is None:
        return None
    if len(values) != 2 * n:
        raise SSMCError(f"--bounds: {example_name} has {n} states, so give {2 * n} numbers (LO HI per state), "
                        f"got {len(values)}")
    return [(float(values[2 * i]), float(values[2 * i + 1])) for i in range(n)]


def _check_args(args):
    from . import maps

    if args.controller not in maps.KINDS:
        raise SSMCError(f"--controller: unknown controller {args.controller!r}; expected one of {', '.join(maps.KINDS)}")
    if args.grid < 2:
        raise SSMCError(f"--grid: needs K >= 2 points per axis, got {args.grid}")
    for name in ("horizon", "dt"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise SSMCError(f"--{name}: must be a finite number > 0, got {v}")
    if args.workers is not None and args.workers < 1:
        raise SSMCError(f"--workers: needs N >= 1 worker processes, got {args.workers}")
    if args.scheduler is not None and not args.scheduler.strip():
        raise SSMCError("--scheduler: empty address; give one such as tcp://127.0.0.1:8786")
    if args.out is not None:
        check_out(args.out)


def map_dict(example, smap, bounds, backend, flt):
    """The JSON of a map: its set-up (``flt``: its filter, :func:`_filter_of`), the counts, and per
    point the verdicts and a few numbers (``null`` for a cell in the closure of ``D``, a time that
    did not happen, or a level never seen)."""
    from . import batch

    res = smap.result
    return {
        "example": example.name, "controller": smap.kind, "grid": len(smap.axes[0]),
        "filter": flt,
        "bounds": [list(b) for b in bounds], "horizon": smap.horizon, "dt": smap.dt,
        "conv_tol": smap.notes["conv_tol"], "convergence_radius": res.convergence_radius,
        "backend": backend,
        "verdicts": list(batch.VERDICTS), "counts": smap.counts(),
        "axes": [a.tolist() for a in smap.axes],
        "excluded": smap.excluded.tolist(),
        "verdict": smap.verdict.tolist(), "verdict_half": smap.verdict_half.tolist(),
        "first_unsafe_time": smap.full(res.first_unsafe_time).tolist(),
        "min_level": smap.full(res.min_level).tolist(),
        "final_norm": smap.full(res.final_norm).tolist(),
        "steps": smap.full(res.steps, fill=-1).tolist(),
        "ratio": None if smap.ratio is None else smap.full(smap.ratio).tolist(),
    }


def _filter_of(example, smap):
    """A filter map's filter and the parameters it used (``None`` for the paper's laws)."""
    import numpy as np

    from . import maps
    from .filters import FILTERS

    if smap.kind not in FILTERS:
        return None
    flt = maps.cell_controller(example, smap, int(np.flatnonzero(~smap.excluded)[0]))
    return {"name": flt.name, "parameters": flt.used_parameters(), "a_tol": flt.a_tol}


def cmd_map(args):
    """Run the ``map`` command; returns the exit status (errors are raised as :class:`SSMCError`)."""
    from . import batch, cluster, examples, maps

    _check_args(args)
    ex = examples.get(args.example)
    n = ex.system.n
    bounds = parse_bounds(args.bounds, n, args.example) or default_bounds(ex)
    horizon = ex.horizon if args.horizon is None else args.horizon
    dt = ex.dt if args.dt is None else args.dt
    from .steps import validate_step

    for h in (dt, dt / 2):   # both steps, before any cluster is started
        validate_step(h, horizon)
    max_memory = parse_bytes(args.max_memory)
    fkw = filter_kwargs(args)
    maps.check_map(ex, args.controller, bounds, args.grid, max_memory=max_memory,
                   names=("--controller", "--bounds", "--grid", "--max-memory"))
    progress = None if args.no_progress else batch.print_progress
    t0 = time.perf_counter()
    with cluster.connect(scheduler=args.scheduler, workers=args.workers,
                         names=("--scheduler", "--workers"), quiet=True) as client:
        if client is None:
            backend = {"kind": "local", "workers": None, "scheduler": None}
        else:
            backend = {"kind": "dask", "workers": len(client.nthreads()), "scheduler": client.scheduler.address}
        smap = maps.safety_map(ex, args.controller, bounds, args.grid, horizon=horizon, dt=dt, client=client,
                               progress=progress, max_memory=max_memory, params=fkw or None)
    seconds = time.perf_counter() - t0
    grid = " x ".join([str(args.grid)] * n)
    flt = _filter_of(ex, smap)
    # the result first: a figure that cannot be written must not lose the map
    if args.json:
        print(dumps(map_dict(ex, smap, bounds, backend, flt)))
    else:
        where = "locally" if client is None else f"on {backend['workers']} Dask workers at {backend['scheduler']}"
        box = " x ".join(f"[{lo:g}, {hi:g}]" for lo, hi in bounds)
        print(f"{args.example}  controller={args.controller}  grid {grid} over {box}  horizon={horizon:g} s  "
              f"dt={dt:g} and dt/2")
        if flt is not None:
            print(f"  filter {flt['name']}: {dumps(flt['parameters'])}, tolerance on ||L_g psi|| {flt['a_tol']:g}")
        counts = smap.counts()
        print(f"  {counts['cells']} cells simulated ({int(smap.excluded.sum())} in the closure of D left out), "
              f"{where}, {seconds:.1f} s")
        for name, c in counts.items():
            if name != "cells":
                print(f"  {name:<22} {c:>6}")
    sys.stdout.flush()
    if args.out is not None:
        from . import general_plots, plotting

        plotting.use_style()
        used = "" if flt is None else "\n" + ", ".join(f"{k} = {v:g}" for k, v in flt["parameters"].items()
                                                      if k != "gamma" and not isinstance(v, bool))
        fig = general_plots.plot_map(ex.manifold, smap, title=f"{args.example}, {args.controller}: {grid} grid{used}")
        try:
            plotting.save(fig, args.out)
        except OSError as exc:
            from .files import describe_os_error

            raise SSMCError(f"--out: the map above was computed, but its figure could not be written "
                            f"({describe_os_error(exc)}); {args.out} is unchanged") from None
        if not args.json:
            print(f"  figure: {args.out}")
    return 0
