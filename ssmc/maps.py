"""Safety and convergence maps: which initial conditions end safe and converged, per controller.

A map is a grid of initial conditions around ``D``.  Every cell is one closed-loop simulation
(:func:`ssmc.batch.simulate_batch`), repeated at half the step; a cell whose verdict changes
when ``dt`` is halved is marked, because its verdict is a property of the discretisation, not
of the controller.  Cells in the closure of ``D`` are left out.

For safe SMC the transient is designed per cell (:func:`batch_design`): the paper's family
``alpha (1 + cos t) + beta sin t`` with ``alpha = sigma(x0)/2`` and ``beta = -r alpha`` for a
few ratios ``r``, keeping the ``r`` whose first ``pi`` seconds stay deepest outside ``D``
(largest minimum of the unsafe-set level ``d``); ties (never inside ``X``) go to the smallest
``|r|``.  It is the batch counterpart of :func:`ssmc.design.auto_transient`.

With a ``dask.distributed`` client (``client=``), every batch of a map (the design's ratios,
then the two steps) is split into chunks of cells and run on the workers
(:mod:`ssmc.cluster`); the map is the same bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import batch, batch_job, filters
from .filters import FILTERS
from .design import family
from .simulation import simulate
from .transient import TrigTransient
from .errors import SSMCError
from .verdict import SAFE_CONVERGED

KINDS = ("nominal", "robust", "smc") + tuple(FILTERS)


@dataclass
class SafetyMap:
    """The verdicts of one controller on a grid of initial conditions, at ``dt`` and ``dt/2``.

    Attributes
    ----------
    kind : str
        ``"nominal"``, ``"robust"`` or ``"smc"``.
    axes : list of ndarray
        The grid's coordinates along each state.
    points : ndarray, shape (k**n, n)
        The cells' initial conditions, in C order over the axes.
    excluded : ndarray of bool
        The cells in the closure of ``D`` (not simulated).
    verdict, verdict_half : ndarray of int
        Codes of :data:`ssmc.batch.VERDICTS` at ``dt`` and at ``dt/2``; ``-1`` where excluded.
    result, result_half : BatchResult
        The batches behind them (the included cells' rows).
    dt, horizon : float
        The step and the horizon of every run.
    ratio : ndarray, optional
        The chosen ``r`` per included cell (robust maps only).
    notes : dict
        How the verdicts were obtained, and what a reader must know about them.
    """

    kind: str
    axes: list
    points: np.ndarray          # (k*k, n) rows, C order over the axes
    excluded: np.ndarray        # in the closure of D
    verdict: np.ndarray         # batch.VERDICTS codes at dt; -1 where excluded
    verdict_half: np.ndarray    # the same at dt/2
    result: object              # BatchResult at dt (rows of the included cells)
    result_half: object
    dt: float
    horizon: float
    ratio: np.ndarray = None    # chosen r per included cell (robust only)
    notes: dict = field(default_factory=dict)

    @property
    def shape(self):
        return tuple(len(a) for a in self.axes)

    def grid(self, values):
        """``values`` (one per point, like :attr:`verdict`) reshaped to the grid's :attr:`shape`.

        Parameters
        ----------
        values : array_like
            One value per point of the grid (use :meth:`full` for per-row values).

        Returns
        -------
        numpy.ndarray
            Shape :attr:`shape`.
        """
        return np.asarray(values).reshape(self.shape)

    @property
    def consistent(self):
        """True where the verdict at ``dt/2`` equals the one at ``dt`` (or the cell is excluded)."""
        return self.verdict == self.verdict_half

    @property
    def row(self):
        """Index into the rows of :attr:`result` of every point (-1 where excluded)."""
        return np.where(self.excluded, -1, np.cumsum(~self.excluded) - 1)

    def full(self, values, fill=np.nan):
        """Per-row ``values`` (one per included cell, like :attr:`result`) spread over all points.

        Parameters
        ----------
        values : array_like
            One value (or row) per included cell.
        fill : scalar, optional
            The value at the excluded cells (default NaN).

        Returns
        -------
        numpy.ndarray
            One value (or row) per point of the grid.
        """
        values = np.asarray(values)
        out = np.full((len(self.points),) + values.shape[1:], fill,
                      dtype=np.result_type(values.dtype, np.asarray(fill).dtype))
        out[~self.excluded] = values
        return out

    def nearest(self, x):
        """Index of the grid point nearest ``x``.

        Parameters
        ----------
        x : array_like
            A state.

        Returns
        -------
        int
            The index into :attr:`points` (Euclidean distance).
        """
        return int(np.argmin(np.linalg.norm(self.points - np.asarray(x, dtype=float), axis=1)))

    @property
    def how(self):
        """How the verdicts were obtained, in words (:attr:`ssmc.batch.BatchResult.how` of each step)."""
        return (f"{int((~self.excluded).sum())} of {len(self.points)} grid points run (the others in the closure of "
                f"D), each {self.result.how}, at dt = {self.dt:g} and again at dt/2")

    def counts(self):
        """How many included cells got each verdict at ``dt``.

        Returns
        -------
        dict
            ``{verdict: count}`` for every name of :data:`ssmc.batch.VERDICTS`, ``"changes at dt/2"``
            (the cells whose verdict differs at ``dt/2``) and ``"cells"`` (the included ones).
        """
        inc = ~self.excluded
        return {name: int(np.sum(self.verdict[inc] == code)) for code, name in enumerate(batch.VERDICTS)} | \
            {"changes at dt/2": int(np.sum(~self.consistent[inc])), "cells": int(inc.sum())}


#: The safety filters' parameters (:class:`ssmc.filters.SafetyFilter`), runtime arguments too.
FILTER_PARAMS = ("cbf_alpha", "issf_eps", "tissf_eps0", "tissf_rate", "robust_term", "a_tol")

#: Parameters of a map that are runtime arguments of the compiled loop (a sweep over them
#: reuses one compiled module); ``lam`` and ``rho`` are compiled into it.
RUNTIME_PARAMS = ("q", "gamma", "boundary_layer", "disturbance_scale") + FILTER_PARAMS
COMPILED_PARAMS = ("lam", "rho")


def _params(example, params):
    """``params`` checked, over the example's defaults: q, gamma, boundary_layer, disturbance_scale."""
    out = {"q": example.q, "gamma": example.gamma, "boundary_layer": 0.0, "disturbance_scale": 1.0}
    out |= {name: filters.defaults()[name] for name in FILTER_PARAMS}
    for key, value in (params or {}).items():
        if key not in RUNTIME_PARAMS:
            raise SSMCError(f"params: {key!r} is not a runtime parameter of the loop; expected one of "
                            f"{', '.join(RUNTIME_PARAMS)}")
        out[key] = value
    return out


def _controller(example, kind, p, phi=None):
    """:meth:`ssmc.problem.Problem.controller` with the runtime parameters ``p``."""
    if kind in FILTERS:
        return example.controller(kind, q=p["q"], gamma=p["gamma"], **{name: p[name] for name in FILTER_PARAMS})
    return example.controller(kind, phi, q=p["q"], gamma=p["gamma"], boundary_layer=p["boundary_layer"])


def batch_design(example, X0, ratios=(-1.0, -0.3, 0.0, 0.3, 1.0), dt=None, *, client=None, progress=None,
                 params=None):
    """Per-row ``phi`` for the robust controller (see module docstring); returns (phis, r).

    The runs of all ratios are independent; with ``client`` they run together on its workers
    (:func:`ssmc.batch.run_jobs`), and are compared in the same order as locally.

    Parameters
    ----------
    example : Problem
        The problem.
    X0 : array_like
        The starts, one per row, shape (k, n).
    ratios : sequence of float, optional
        The ratios ``r`` tried (``beta = -r alpha``); ties go to the smallest ``|r|``.
    dt : float, optional
        The Euler step of the design runs (default: the example's).  Each run lasts ``pi``
        seconds and stops on entering ``D``.
    client : distributed.Client, optional
        Run the design batches on its workers.
    progress : callable or bool, optional
        As in :func:`ssmc.batch.run_jobs` (stage ``"design"``).
    params : dict, optional
        Values of :data:`RUNTIME_PARAMS` other than the example's.

    Returns
    -------
    phis : list of TrigTransient or None
        The chosen transient per row: ``None`` for a row on ``{sigma = 0}`` or with no ratio
        whose run stays out of ``D``.
    r : numpy.ndarray
        The chosen ratio per row (NaN where none is chosen).

    Raises
    ------
    SSMCError
        For a key of ``params`` that is not a runtime parameter, or a batch refused by
        :func:`ssmc.batch_job.prepare` (e.g. a row in the closure of ``D``).
    """
    dt = example.dt if dt is None else dt
    p = _params(example, params)
    X0 = np.asarray(X0, dtype=float)
    S = example.manifold.numeric("sigma")(X0).reshape(len(X0), -1)
    order = sorted(ratios, key=abs)  # smallest |r| first, so ties keep it
    designs, jobs = [], []
    for r in order:
        phis = [None if np.allclose(s, 0) else family(s, -r * s / 2) for s in S]
        ctrl = _controller(example, "robust", p, _any_phi(phis, example.system.m))
        designs.append(phis)
        jobs.append(batch.quiet(batch_job.prepare, example.manifold, ctrl, X0, math.pi, dt, phis=phis,
                                stop_on_unsafe=True, conv_tol=0.0, disturbance_scale=p["disturbance_scale"]))
    results = batch.quiet(batch.run_jobs, jobs, client=client, progress=progress, stage="design")
    best_level = np.full(len(X0), -np.inf)
    best_r = np.full(len(X0), np.nan)
    best_phi = [None] * len(X0)
    for r, phis, res in zip(order, designs, results):
        level = np.where(res.entered_unsafe, -np.inf, res.min_level)
        better = level > best_level
        best_level = np.where(better, level, best_level)
        best_r = np.where(better, r, best_r)
        for i in np.flatnonzero(better):
            best_phi[i] = phis[i]
    return best_phi, best_r


def _any_phi(phis, m):
    """The controller's own ``phi`` is only a placeholder when per-row ``phis`` are given."""
    return next((p for p in phis if p is not None), TrigTransient.cosine(np.ones(m)))


#: Bytes one designed transient takes (a :class:`~ssmc.transient.TrigTransient`, measured: about
#: 530), with room.
PHI_BYTES = 800


def map_bytes(n, m, kind, k, ratios=5):
    """An upper estimate of the memory (bytes) of a ``k``-per-axis map of ``kind`` for a
    system of ``n`` states and ``m`` inputs: the grid and its levels, the batches held at once
    (:func:`ssmc.batch_job.batch_bytes`: the two steps; for safe SMC first the ``ratios`` design
    batches and their transients), all cells counted (those in ``D`` are not run, but the
    estimate does not know how many).

    Parameters
    ----------
    n, m : int
        The system's states and inputs.
    kind : {"nominal", "robust", "smc", "cbf-qp", "robust-cbf", "issf", "tissf"}
        The law of the map.
    k : int
        Cells per axis.
    ratios : int, optional
        The number of design ratios of a safe SMC map (default 5).

    Returns
    -------
    int
        Bytes.
    """
    cells = int(k) ** int(n)
    need = cells * 8 * (3 * n + 8) + 2 * batch_job.batch_bytes(cells, n, m)
    if kind == "robust":
        need += ratios * (batch_job.batch_bytes(cells, n, m) + cells * PHI_BYTES) + cells * PHI_BYTES
    return need


def check_map(example, kind, bounds, k, *, ratios=5, max_memory=None,
              names=("kind", "bounds", "k", "max_memory")):
    """Check a map's set-up before anything is allocated or run; returns ``(points, axes, excluded)``.

    Refuses (:class:`SSMCError`, naming the argument by ``names``, which the CLI sets to its
    options) an unknown ``kind``; ``bounds`` that are not one increasing finite pair per state,
    or whose width overflows; a grid whose memory estimate (:func:`map_bytes`) is over
    ``max_memory`` (default :data:`ssmc.records.DEFAULT_MAX_MEMORY`), saying the largest ``k``
    that fits; and a grid every point of which lies in the closure of ``D`` (nothing to run).

    Parameters
    ----------
    example : Problem
        The problem.
    kind : {"nominal", "robust", "smc", "cbf-qp", "robust-cbf", "issf", "tissf"}
        The law of the map.
    bounds : sequence of (lo, hi)
        The box of the grid, one pair per state.
    k : int
        Cells per axis, a whole number ``>= 2``.
    ratios : int, optional
        The number of design ratios, for the memory estimate (default 5).
    max_memory : int, optional
        The memory budget in bytes.
    names : tuple of str, optional
        How the errors name ``kind``, ``bounds``, ``k`` and ``max_memory``.

    Returns
    -------
    points : numpy.ndarray
        The grid's points, shape (k**n, n), in C order of the axes.
    axes : list of numpy.ndarray
        The values of each axis.
    excluded : numpy.ndarray of bool
        The points in the closure of ``D`` (``d <= 0``).

    Raises
    ------
    SSMCError
        For an unknown ``kind``, a ``k`` that is not a whole number ``>= 2``, the faults of
        ``bounds`` above, a refused ``max_memory``, a grid over the budget, or a grid entirely in
        the closure of ``D``.
    """
    from .records import DEFAULT_MAX_MEMORY, check_max_memory, fmt_bytes

    kname, bname, gname, mname = names
    if kind not in KINDS:
        raise SSMCError(f"{kname}: expected one of {', '.join(KINDS)}, got {kind!r}")
    n, m = example.system.n, example.system.m
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 2:
        raise SSMCError(f"{gname}: needs a whole number k >= 2 of points per axis, got {k!r}")
    try:
        pairs = [(float(lo), float(hi)) for lo, hi in bounds]
    except (TypeError, ValueError):
        raise SSMCError(f"{bname}: expected one (lo, hi) pair per state, got {bounds!r:.80}") from None
    if len(pairs) != n:
        raise SSMCError(f"{bname}: {example.name} has {n} states, so give {n} (lo, hi) pairs, got {len(pairs)}")
    for i, (lo, hi) in enumerate(pairs):
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise SSMCError(f"{bname}: the pair of x{i + 1} must be finite, got {lo:g} {hi:g}")
        if not lo < hi:
            raise SSMCError(f"{bname}: the pair of x{i + 1} needs lo < hi, got {lo:g} {hi:g}")
        if not math.isfinite(hi - lo):
            raise SSMCError(f"{bname}: the pair of x{i + 1}, {lo:g} {hi:g}, is wider than the largest float "
                            "(hi - lo overflows); give a narrower pair")
    budget = check_max_memory(DEFAULT_MAX_MEMORY if max_memory is None else max_memory, mname)
    need = map_bytes(n, m, kind, k, ratios)
    if need > budget:
        fit = 1
        while map_bytes(n, m, kind, fit + 1, ratios) <= budget:
            fit += 1
        cells = " x ".join([str(int(k))] * n)
        fix = (f"the largest grid that fits is {gname} {fit}; give a smaller {gname} or a larger {mname}" if fit >= 2
               else f"no grid fits in it; give a larger {mname}")
        raise SSMCError(f"{gname}: a {cells} grid of {example.name} ({kind}) needs about {fmt_bytes(need)}, more than "
                        f"the memory budget of {fmt_bytes(budget)}; {fix}")
    pts, axes = batch.grid(pairs, int(k))
    excluded = example.energy.cbf.unsafe.level_value(pts) <= 0
    if excluded.all():
        raise SSMCError(f"{bname}: all {len(pts)} grid points lie in the closure of D, so there is nothing to run; "
                        "give bounds that reach outside D")
    return pts, axes, excluded


def safety_map(example, kind, bounds, k, horizon=10.0, dt=None, *, conv_tol=None, ratios=(-1.0, -0.3, 0.0, 0.3, 1.0),
               client=None, progress=None, params=None, max_memory=None):
    """The map of ``kind`` (``"nominal"``, ``"robust"`` or ``"smc"``) on a ``k x k`` grid over ``bounds``.

    Every cell is run at ``dt`` and ``dt/2`` and gets the verdict of :mod:`ssmc.verdict`, the
    verdict :func:`ssmc.simulate` gives from it: a run stops early only on entering ``D``
    (after which its verdict cannot change), else at the horizon.

    Parameters
    ----------
    example : Problem
        The problem (its manifold, ``q``, ``gamma`` and ``dt``).
    kind : {"nominal", "robust", "smc", "cbf-qp", "robust-cbf", "issf", "tissf"}
        The law of every cell.
    bounds : sequence of (lo, hi)
        The box of the grid, one pair per state.
    k : int
        Cells per axis (``k**n`` in all); cells in the closure of ``D`` are excluded.
    horizon : float, optional
        Length of every run in seconds (default 10).
    dt : float, optional
        The Euler step (default: the example's).
    conv_tol : float, optional
        ``> 0`` also stops a run once ``||x||`` falls below it: faster, not sound (see
        :mod:`ssmc.batch`).
    ratios : sequence of float, optional
        Safe SMC only: each cell's ``phi`` is chosen by a batch design among the paper's family
        with ``beta = -r alpha`` for each ``r`` here (:func:`batch_design`).
    client : distributed.Client, optional
        Run the cells in chunks on its workers (:mod:`ssmc.cluster`), with the same map bit for
        bit.
    progress : callable or bool, optional
        ``progress(stage, done, total)`` after every completed chunk (``stage`` is
        ``"design"`` or ``"map"``), or ``True`` for one line per chunk on stderr; quiet by
        default.
    params : dict, optional
        Values of :data:`RUNTIME_PARAMS` other than the example's (``q``, ``gamma``, a
        ``boundary_layer`` of the unit control, a ``disturbance_scale`` multiplying ``delta``,
        and a safety filter's parameters, :data:`FILTER_PARAMS`: ``cbf_alpha``, ``issf_eps``,
        ``tissf_eps0``, ``tissf_rate``, ``robust_term``, ``a_tol``); by default the example's
        ``q`` and ``gamma``, no boundary layer, scale 1 and :class:`ssmc.filters.SafetyFilter`'s
        defaults.
    max_memory : int, optional
        The memory budget in bytes (default :data:`ssmc.records.DEFAULT_MAX_MEMORY`).

    Returns
    -------
    SafetyMap
        The verdicts at ``dt`` and ``dt/2``, the batches behind them, and how they were obtained.

    Raises
    ------
    SSMCError
        Before anything is allocated (:func:`check_map`): bounds that overflow, a grid entirely
        in ``D``, a grid too large for ``max_memory`` (naming the largest ``k`` that fits), no
        ratio for a safe SMC map, or bad arguments.
    """
    ratios = tuple(ratios)
    if kind == "robust" and not ratios:
        raise SSMCError("ratios: safe SMC designs phi per cell from at least one ratio r (beta = -r alpha); "
                        "give one, e.g. (0.0,), or use kind='smc' for no phi")
    pts, axes, excluded = check_map(example, kind, bounds, k, ratios=len(ratios), max_memory=max_memory)
    return _run_map(example, kind, pts, axes, excluded, horizon, dt, conv_tol=conv_tol, ratios=ratios,
                    client=client, progress=progress, params=params)


def _run_map(example, kind, pts, axes, excluded, horizon, dt, *, conv_tol, ratios, client, progress, params):
    """The verdicts of ``kind`` from the rows ``pts`` (``excluded``: in the closure of ``D``)."""
    if client is not None:
        from .cluster import check_client

        check_client(client)
    dt = example.dt if dt is None else float(dt)
    inc = pts[~excluded]
    ratio = None
    phis = None
    p = _params(example, params)
    if kind == "robust":
        phis, ratio = batch_design(example, inc, ratios, dt, client=client, progress=progress, params=p)
    ctrl = _controller(example, kind, p, None if phis is None else _any_phi(phis, example.system.m))
    steps = (dt, dt / 2)
    jobs = [batch.quiet(batch_job.prepare, example.manifold, ctrl, inc, horizon, h, phis=phis, stop_on_unsafe=True,
                        conv_tol=conv_tol, disturbance_scale=p["disturbance_scale"]) for h in steps]
    runs = dict(zip(steps, batch.quiet(batch.run_jobs, jobs, client=client, progress=progress, stage="map")))
    v = np.full(len(pts), -1)
    vh = np.full(len(pts), -1)
    v[~excluded] = runs[dt].verdict()
    vh[~excluded] = runs[dt / 2].verdict()
    return SafetyMap(kind=kind, axes=axes, points=pts, excluded=excluded, verdict=v, verdict_half=vh,
                     result=runs[dt], result_half=runs[dt / 2], dt=dt, horizon=float(horizon), ratio=ratio,
                     notes={"conv_tol": runs[dt].conv_tol, "ratios": tuple(ratios), "params": p})


def slice_map(example, kind, bounds, k, fixed, horizon=10.0, dt=None, *, conv_tol=None,
              ratios=(-1.0, -0.3, 0.0, 0.3, 1.0), client=None, progress=None, params=None, max_memory=None):
    """The map of ``kind`` on a plane slice of the state space: a ``k x k`` grid over two states,
    the others held at the values ``fixed``.

    The same runs as :func:`safety_map` (at ``dt`` and ``dt/2``, the same verdicts), from starts
    on the slice only: the map of a system with more than two states that a figure can show.

    Parameters
    ----------
    example : Problem
        The problem.
    kind : str
        As for :func:`safety_map`.
    bounds : sequence of two (lo, hi)
        The box of the two free states, in their order.
    k : int
        Cells per free axis (``k**2`` in all).
    fixed : dict
        ``{index: value}`` for every other state (0-based indices), e.g. ``{2: np.pi}``.
    horizon, dt, conv_tol, ratios, client, progress, params, max_memory
        As for :func:`safety_map`.

    Returns
    -------
    SafetyMap
        Two :attr:`~SafetyMap.axes` (the free states'), :attr:`~SafetyMap.points` with all ``n``
        coordinates, and ``notes["slice"]``: the fixed states.

    Raises
    ------
    SSMCError
        For ``fixed`` that does not leave exactly two free states, a fixed value that is not
        finite, or what :func:`safety_map` refuses.
    """
    n = example.system.n
    try:
        fixed = {int(i): float(v) for i, v in dict(fixed).items()}
    except (TypeError, ValueError):
        raise SSMCError(f"fixed: expected {{index: value}}, got {fixed!r:.80}") from None
    free = [i for i in range(n) if i not in fixed]
    if any(not 0 <= i < n for i in fixed) or len(free) != 2:
        raise SSMCError(f"fixed: {example.name} has {n} states; fix all but two of them (indices 0..{n - 1}), "
                        f"got {sorted(fixed)}")
    if not all(math.isfinite(v) for v in fixed.values()):
        raise SSMCError(f"fixed: the values must be finite, got {fixed}")
    if len(list(bounds)) != 2:
        raise SSMCError(f"bounds: give one (lo, hi) pair for each of the two free states, got {bounds!r:.80}")
    box = [None] * n
    for i, b in zip(free, bounds):
        box[i] = b
    for i, v in fixed.items():
        box[i] = (v - 1.0, v + 1.0)      # checked, then replaced by the value
    ratios = tuple(ratios)
    if kind == "robust" and not ratios:
        raise SSMCError("ratios: safe SMC designs phi per cell from at least one ratio r (beta = -r alpha); "
                        "give one, e.g. (0.0,), or use kind='smc' for no phi")
    check_map(example, kind, [box[i] for i in free] + [(0.0, 1.0)] * (n - 2), 2, ratios=len(ratios),
              max_memory=max_memory)
    plane, axes = batch.grid([box[i] for i in free], int(k))
    pts = np.empty((len(plane), n))
    pts[:, free] = plane
    for i, v in fixed.items():
        pts[:, i] = v
    from .records import DEFAULT_MAX_MEMORY, check_max_memory, fmt_bytes

    budget = check_max_memory(DEFAULT_MAX_MEMORY if max_memory is None else max_memory, "max_memory")
    cells, m = int(k) ** 2, example.system.m
    need = cells * 8 * (3 * n + 8) + 2 * batch_job.batch_bytes(cells, n, m)
    if kind == "robust":
        need += len(ratios) * (batch_job.batch_bytes(cells, n, m) + cells * PHI_BYTES) + cells * PHI_BYTES
    if need > budget:
        raise SSMCError(f"k: a {k} x {k} slice of {example.name} ({kind}) needs about {fmt_bytes(need)}, more than "
                        f"the memory budget of {fmt_bytes(budget)}; give a smaller k or a larger max_memory")
    excluded = example.energy.cbf.unsafe.level_value(pts) <= 0
    if excluded.all():
        raise SSMCError(f"bounds: all {len(pts)} points of the slice lie in the closure of D, so there is nothing "
                        "to run; give bounds that reach outside D")
    out = _run_map(example, kind, pts, axes, excluded, horizon, dt, conv_tol=conv_tol, ratios=ratios,
                   client=client, progress=progress, params=params)
    out.notes["slice"] = dict(fixed)
    return out


def cell_controller(example, smap, i):
    """The controller that reproduces cell ``i`` (an index into ``smap.points``) in a single run.

    For safe SMC this is the cell's designed ``phi`` (``r`` from :attr:`SafetyMap.ratio`).  A cell
    with no safe ratio, or starting on ``{sigma = 0}``, was run without a transient (``phi = 0``):
    the same loop as :class:`~ssmc.control.UnitSMC`, which is what is returned for it.

    Parameters
    ----------
    example : Problem
        The problem of the map.
    smap : SafetyMap
        The map.
    i : int
        The cell, an index into ``smap.points``.

    Returns
    -------
    NominalController, RobustController, UnitSMC or SafetyFilter
        With the map's runtime parameters.

    Raises
    ------
    SSMCError
        For a cell in the closure of ``D`` (not simulated).
    """
    if smap.excluded[i]:
        raise SSMCError(f"i: cell {i} at {smap.points[i].tolist()} lies in the closure of D; it was not simulated")
    p = _params(example, smap.notes.get("params"))
    if smap.kind != "robust":          # the nominal law, SMC and the safety filters: no phi per cell
        return _controller(example, smap.kind, p)
    r = smap.ratio[smap.row[i]]
    s = example.manifold.numeric("sigma")(smap.points[i][None, :]).reshape(-1)
    if not np.isfinite(r) or np.allclose(s, 0):
        return _controller(example, "smc", p)
    return _controller(example, "robust", p, family(s, -r * s / 2))


def cell_run(example, smap, i, dt=None, horizon=None, *, early_stop=True, record_every=1):
    """:func:`ssmc.simulation.simulate` from cell ``i`` with the cell's controller.

    ``early_stop``: stop on entering ``D`` (and below ``conv_tol``, if the map used one) as the
    map does (then the summary reproduces the map's cell exactly); ``False`` runs the whole
    horizon.  For a map without conv_tol (the default) the verdict is the same either way.

    Parameters
    ----------
    example : Problem
        The problem of the map.
    smap : SafetyMap
        The map.
    i : int
        The cell, an index into ``smap.points``.
    dt, horizon : float, optional
        The step and the horizon (default: the map's).
    early_stop : bool, optional
        As above (default True).
    record_every : int, optional
        Keep every k-th step in the time series (default 1).

    Returns
    -------
    Trajectory
        The run, with the map's disturbance scale, SSMCWarnings silenced and no check at ``dt/2``.

    Raises
    ------
    SSMCError
        For a cell in the closure of ``D`` (:func:`cell_controller`).
    """
    ctrl = cell_controller(example, smap, i)
    kw = {"stop_on_unsafe": True, "conv_tol": smap.notes["conv_tol"]} if early_stop else {}
    kw["disturbance_scale"] = _params(example, smap.notes.get("params"))["disturbance_scale"]
    return batch.quiet(simulate, example.manifold, ctrl, smap.points[i], smap.horizon if horizon is None else horizon,
                       dt=smap.dt if dt is None else dt, record_every=record_every, check_phi=False, **kw, step_check=False)


@dataclass
class Sweep:
    """Safety maps over the values of one parameter (:func:`sweep`).

    ``maps[i]`` is the :class:`SafetyMap` at ``values[i]``; ``safe_fraction[i]`` the fraction of
    its cells (outside the closure of ``D``) that end safe and converged at ``dt``;
    ``consistent_fraction[i]`` the fraction whose verdict is the same at ``dt/2``;
    ``compiled`` says whether each value needed a module of its own.

    Attributes
    ----------
    param : str
        The parameter swept.
    values : list of float
        Its values.
    maps : list of SafetyMap
        One map per value.
    compiled : bool
        Whether the parameter is compiled into the generated module (one module per value).
    """

    param: str
    values: list
    maps: list
    compiled: bool

    @property
    def safe_fraction(self):
        return np.array([float(np.mean(m.verdict[~m.excluded] == SAFE_CONVERGED)) for m in self.maps])

    @property
    def consistent_fraction(self):
        return np.array([float(np.mean(m.consistent[~m.excluded])) for m in self.maps])

    def table(self):
        """Rows ``(value, safe fraction, consistent fraction, verdict counts)``.

        Returns
        -------
        list of tuple
            One row per value; the counts are :meth:`SafetyMap.counts`.
        """
        return [(v, f, c, m.counts()) for v, f, c, m in zip(self.values, self.safe_fraction,
                                                              self.consistent_fraction, self.maps)]


def sweep(example, kind, param, values, bounds, k, horizon=10.0, dt=None, *, conv_tol=None, client=None,
          progress=None, factory=None):
    """The safety map of ``kind`` over a ``k x k`` grid for every value of one parameter.

    Parameters
    ----------
    example : Problem
        The problem at its default parameters.
    kind : {"nominal", "robust", "smc", "cbf-qp", "robust-cbf", "issf", "tissf"}
    param : str
        One of :data:`RUNTIME_PARAMS` (``q``, ``gamma``, ``boundary_layer``,
        ``disturbance_scale``): runtime arguments of the compiled loop, so every value runs on
        the same module.  Or one of :data:`COMPILED_PARAMS` (``lam``, ``rho``): these are
        compiled into the generated module, so ``factory(value)`` must build the problem at
        that value, and each value compiles a module of its own (a warning says so).
    values : sequence of float
    bounds, k, horizon, dt, conv_tol, client, progress
        As in :func:`safety_map`.

    Returns
    -------
    Sweep

    Raises
    ------
    SSMCError
        For an unknown ``param``, a value that is not a finite number, no values, a compiled
        parameter without ``factory``, or a map refused by :func:`safety_map`.
    """
    from .errors import SSMCWarning, check_number

    if param not in RUNTIME_PARAMS + COMPILED_PARAMS:
        raise SSMCError(f"param: expected one of {', '.join(RUNTIME_PARAMS + COMPILED_PARAMS)}, got {param!r}")
    values = [check_number(f"values[{i}]", v) for i, v in enumerate(values)]
    if not values:
        raise SSMCError("values: no values to sweep")
    compiled = param in COMPILED_PARAMS
    if compiled and factory is None:
        raise SSMCError(f"factory: {param} is compiled into the generated module; pass factory(value) -> Problem "
                        f"(e.g. lambda v: examples.example2({param}=v))")
    if compiled:
        import warnings

        warnings.warn(f"sweep over {param}: {param} is compiled into the generated module, so each of the "
                      f"{len(values)} values builds and compiles a module of its own", SSMCWarning, stacklevel=2)
    maps = []
    for v in values:
        ex = factory(v) if compiled else example
        params = None if compiled else {param: v}
        maps.append(safety_map(ex, kind, bounds, k, horizon, dt, conv_tol=conv_tol, client=client,
                               progress=progress, params=params))
    return Sweep(param=param, values=values, maps=maps, compiled=compiled)
