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

from . import batch
from .control import NominalController, RobustController, UnitSMC
from .design import family
from .simulate import simulate
from .transient import TrigTransient
from .systems import SSMCError

KINDS = ("nominal", "robust", "smc")


@dataclass
class SafetyMap:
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
        """Per-row ``values`` (one per included cell, like :attr:`result`) spread over all points."""
        values = np.asarray(values)
        out = np.full((len(self.points),) + values.shape[1:], fill,
                      dtype=np.result_type(values.dtype, np.asarray(fill).dtype))
        out[~self.excluded] = values
        return out

    def nearest(self, x):
        """Index of the grid point nearest ``x``."""
        return int(np.argmin(np.linalg.norm(self.points - np.asarray(x, dtype=float), axis=1)))

    def counts(self):
        inc = ~self.excluded
        return {name: int(np.sum(self.verdict[inc] == code)) for code, name in enumerate(batch.VERDICTS)} | \
            {"changes at dt/2": int(np.sum(~self.consistent[inc])), "cells": int(inc.sum())}


def batch_design(example, X0, ratios=(-1.0, -0.3, 0.0, 0.3, 1.0), dt=None, *, client=None, progress=None):
    """Per-row ``phi`` for the robust controller (see module docstring); returns (phis, r).

    The runs of all ratios are independent; with ``client`` they run together on its workers
    (:func:`ssmc.batch.run_jobs`), and are compared in the same order as locally.
    """
    dt = example.dt if dt is None else dt
    X0 = np.asarray(X0, dtype=float)
    S = example.manifold.numeric("sigma")(X0).reshape(len(X0), -1)
    order = sorted(ratios, key=abs)  # smallest |r| first, so ties keep it
    designs, jobs = [], []
    for r in order:
        phis = [None if np.allclose(s, 0) else family(s, -r * s / 2) for s in S]
        ctrl = RobustController(_any_phi(phis, example.system.m), q=example.q, gamma=example.gamma)
        designs.append(phis)
        jobs.append(batch.quiet(batch.prepare, example.manifold, ctrl, X0, math.pi, dt, phis=phis,
                                stop_on_unsafe=True, conv_tol=0.0))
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


def safety_map(example, kind, bounds, k, horizon=10.0, dt=None, *, conv_tol=None, ratios=(-1.0, -0.3, 0.0, 0.3, 1.0),
               client=None, progress=None):
    """The map of ``kind`` (``"nominal"``, ``"robust"`` or ``"smc"``) on a ``k x k`` grid over ``bounds``.

    Every cell is run at ``dt`` and ``dt/2`` and gets the verdict of :mod:`ssmc.verdict`;
    ``conv_tol`` (default: the convergence radius) stops a run once ``||x||`` falls below it.

    ``client``: a ``dask.distributed`` client; the cells are then run in chunks on its workers
    (:mod:`ssmc.cluster`), with the same map bit for bit.  ``progress``: ``progress(stage,
    done, total)`` after every completed chunk (``stage`` is ``"design"`` or ``"map"``), or
    ``True`` for one line per chunk on stderr; quiet by default.
    """
    if kind not in KINDS:
        raise SSMCError(f"kind: expected one of {KINDS}, got {kind!r}")
    if client is not None:
        from .cluster import check_client

        check_client(client)
    dt = example.dt if dt is None else float(dt)
    pts, axes = batch.grid(bounds, k)
    excluded = example.energy.cbf.unsafe.level_value(pts) <= 0
    inc = pts[~excluded]
    ratio = None
    phis = None
    if kind == "nominal":
        ctrl = NominalController(gamma=example.gamma)
    elif kind == "smc":
        ctrl = UnitSMC(q=example.q, gamma=example.gamma)
    else:
        phis, ratio = batch_design(example, inc, ratios, dt, client=client, progress=progress)
        ctrl = RobustController(_any_phi(phis, example.system.m), q=example.q, gamma=example.gamma)
    steps = (dt, dt / 2)
    jobs = [batch.quiet(batch.prepare, example.manifold, ctrl, inc, horizon, h, phis=phis, stop_on_unsafe=True,
                        conv_tol=conv_tol) for h in steps]
    runs = dict(zip(steps, batch.quiet(batch.run_jobs, jobs, client=client, progress=progress, stage="map")))
    v = np.full(len(pts), -1)
    vh = np.full(len(pts), -1)
    v[~excluded] = runs[dt].verdict()
    vh[~excluded] = runs[dt / 2].verdict()
    return SafetyMap(kind=kind, axes=axes, points=pts, excluded=excluded, verdict=v, verdict_half=vh,
                     result=runs[dt], result_half=runs[dt / 2], dt=dt, horizon=float(horizon), ratio=ratio,
                     notes={"conv_tol": runs[dt].conv_tol, "ratios": tuple(ratios)})


def cell_controller(example, smap, i):
    """The controller that reproduces cell ``i`` (an index into ``smap.points``) in a single run.

    For safe SMC this is the cell's designed ``phi`` (``r`` from :attr:`SafetyMap.ratio`).  A cell
    with no safe ratio, or starting on ``{sigma = 0}``, was run without a transient (``phi = 0``):
    the same loop as :class:`~ssmc.control.UnitSMC`, which is what is returned for it.
    """
    if smap.excluded[i]:
        raise SSMCError(f"i: cell {i} at {smap.points[i].tolist()} lies in the closure of D; it was not simulated")
    if smap.kind == "nominal":
        return NominalController(gamma=example.gamma)
    if smap.kind == "smc":
        return UnitSMC(q=example.q, gamma=example.gamma)
    r = smap.ratio[smap.row[i]]
    s = example.manifold.numeric("sigma")(smap.points[i][None, :]).reshape(-1)
    if not np.isfinite(r) or np.allclose(s, 0):
        return UnitSMC(q=example.q, gamma=example.gamma)
    return RobustController(family(s, -r * s / 2), q=example.q, gamma=example.gamma)


def cell_run(example, smap, i, dt=None, horizon=None, *, early_stop=True, record_every=1):
    """:func:`ssmc.simulate.simulate` from cell ``i`` with the cell's controller.

    ``early_stop``: stop on entering ``D`` and below ``conv_tol`` as the map does (then the
    summary reproduces the map's cell exactly); ``False`` runs the whole horizon.
    """
    ctrl = cell_controller(example, smap, i)
    kw = {"stop_on_unsafe": True, "conv_tol": smap.notes["conv_tol"]} if early_stop else {}
    return batch.quiet(simulate, example.manifold, ctrl, smap.points[i], smap.horizon if horizon is None else horizon,
                       dt=smap.dt if dt is None else dt, record_every=record_every, check_phi=False, **kw)
