"""A batch prepared for the parallel driver: per-row arrays, the one call of the driver, the search between steps.

:func:`prepare` checks the inputs of :func:`ssmc.simulate_batch` and builds a :class:`BatchJob`
(the per-row arrays of :data:`ROW_ARRAYS` and the scalars every row shares); :func:`execute` is
the one call of the compiled driver ``run_batch`` of the generated module (for the whole batch
and for each chunk of it on a Dask worker, :mod:`ssmc.batch_cluster`); :func:`between_steps`
searches the states the driver kept (:func:`record_spacing`) for crossings of ``D`` between two
steps, as :func:`ssmc.simulate` does.  :func:`batch_bytes` estimates a batch's memory before
anything is allocated.  :mod:`ssmc.batch` assembles the result.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import codegen, loop_codes, digits, metrics, verdict
from .control import loop_args
from .manifold import SafeManifold
from .steps import validate_step
from .errors import SSMCError, check_finite_vector, check_number
from .transient import TrigTransient


def _phi_arrays(controller, args, phis, k, m):
    """One row of (a, b, c) and one t_f per initial condition (zeros unless robust)."""
    PA, PB, PC = np.zeros((k, m)), np.zeros((k, m)), np.zeros((k, m))
    TF = np.zeros(k)
    if args.mode != loop_codes.MODE_ROBUST:
        return PA, PB, PC, TF
    if phis is None:
        phis = [controller.phi] * k
    if len(phis) != k:
        raise SSMCError(f"phis: expected {k} transients (one per initial condition), got {len(phis)}")
    for i, phi in enumerate(phis):
        if phi is None:  # sigma(x0) = 0: already on the manifold, no reaching phase
            continue
        if not isinstance(phi, TrigTransient) or phi.m != m:
            raise SSMCError(f"phis: entry {i} must be a TrigTransient with {m} components")
        PA[i], PB[i], PC[i], TF[i] = phi.as_arrays()
    return PA, PB, PC, TF


#: States a batch keeps of each run (evenly spaced, plus the start), at most: the polygon
#: between them is searched for crossings of ``D`` between two steps (:func:`between_steps`),
#: repeating the stretches that could hold one, as :func:`ssmc.simulation.simulate` does.  More
#: kept states make shorter stretches, fewer of them near ``D``; a batch of many rows keeps
#: fewer (:func:`records_for`), so that the kept states take at most :data:`RECORD_BYTES`.
RECORDS = 512
RECORD_BYTES = 64 * 2 ** 20


def records_for(rows, n):
    """The states a batch of ``rows`` runs of ``n`` states keeps of each (between 32 and
    :data:`RECORDS`), a function of the whole batch, not of a chunk of it."""
    per = RECORD_BYTES // max(1, int(rows) * 8 * (n + 1))
    return int(max(32, min(RECORDS, per)))


def batch_bytes(rows, n, m):
    """An upper estimate of the memory (bytes) one batch of ``rows`` runs of ``n`` states and
    ``m`` inputs takes from :func:`prepare` to its :class:`~ssmc.batch.BatchResult`: the rows' inputs, the
    driver's outputs, the kept states (:func:`records_for`) twice over (the search between
    steps reads them), and the result's arrays.  ``tests/application/test_faults.py`` checks measured peaks
    against it (:func:`ssmc.maps.map_bytes`)."""
    rec = records_for(rows, n)
    per_row = 2 * rec * (n + 1) + len(loop_codes.STATS) + 4 * n + 3 * m + 1 + 32
    return int(rows) * 8 * per_row


def check_batch_memory(need, max_memory, what, *, fix, name="max_memory"):
    """Refuse (:class:`SSMCError`) a computation of ``what`` that needs ``need`` bytes over the
    budget ``max_memory`` (:func:`ssmc.records.check_max_memory`), before anything is allocated;
    ``fix`` says what to change."""
    from .records import check_max_memory, fmt_bytes

    budget = check_max_memory(max_memory, name)
    if need > budget:
        raise SSMCError(f"{name}: {what} needs about {fmt_bytes(need)}, more than the memory budget of "
                        f"{fmt_bytes(budget)}; {fix}")
    return budget


def record_spacing(nsteps, records=RECORDS):
    """The step spacing of the states a batch keeps of a run of ``nsteps`` steps, and their number."""
    rec = max(1, -(-int(nsteps) // int(records)))
    return rec, int(nsteps) // rec + 1


#: The per-row arrays of a :class:`BatchJob`, in the order the driver takes them.
ROW_ARRAYS = ("X0", "PA", "PB", "PC", "TF", "DLO", "DHI")


@dataclass(frozen=True)
class BatchJob:
    """A batch ready to run: the checked inputs of :func:`ssmc.simulate_batch` as the driver takes them.

    Made by :func:`prepare`; run by :func:`execute` (locally) or :mod:`ssmc.batch_cluster` (in chunks
    of rows, on Dask workers); turned into a :class:`~ssmc.batch.BatchResult` by :func:`ssmc.batch.assemble`.

    Attributes
    ----------
    manifold : SafeManifold
        The problem (its generated module runs the rows).
    rows : dict of str to numpy.ndarray
        The per-row arrays of :data:`ROW_ARRAYS`, each with one row per initial condition:
        ``X0`` (k, n), the transient's ``PA``, ``PB``, ``PC`` (k, m) and ``TF`` (k,), the
        divergence box ``DLO``, ``DHI`` (k, n).
    scalars : tuple
        The driver's other arguments, the same for every row: ``dt, nsteps, dt_last, mode, q, gamma,
        eps, mu, disturbance scale (0: off), boundary_layer, band_factor, stop_on_unsafe, conv_tol``.
    horizon, conv_tol, radius : float
        The final time, the early-stop radius and the convergence radius of :mod:`ssmc.verdict`.
    records : int
        The states kept of each run for the search between steps (:func:`records_for` of the
        whole batch, so that every chunk keeps the same).
    """

    manifold: SafeManifold
    rows: dict
    scalars: tuple
    horizon: float
    conv_tol: float
    radius: float
    records: int = RECORDS

    @property
    def k(self):
        """The number of rows (initial conditions)."""
        return len(self.rows["X0"])

    @property
    def dt(self):
        return self.scalars[0]

    @property
    def mode(self):
        return self.scalars[3]

    @property
    def filter_params(self):
        """The safety filters' parameters of the loop (zeros for the paper's laws)."""
        return self.scalars[10]


def prepare(manifold: SafeManifold, controller, X0, horizon, dt=1e-4, *, phis=None, disturbance=True,
            stop_on_unsafe=True, conv_tol=None, band_factor=4.0, disturbance_scale=1.0):
    """Check the inputs of :func:`ssmc.simulate_batch` and build its :class:`BatchJob` (nothing runs)."""
    if not isinstance(manifold, SafeManifold):
        raise SSMCError(f"manifold: expected a SafeManifold, got {type(manifold).__name__}")
    dt, nsteps, dt_last = validate_step(dt, horizon)
    X0 = np.asarray(X0, dtype=float)
    n, m = manifold.system.n, manifold.system.m
    if X0.ndim != 2 or X0.shape[1] != n:
        raise SSMCError(f"X0: expected shape (k, {n}), got {X0.shape}")
    if len(X0) == 0:
        raise SSMCError("X0: no initial conditions")
    for i, x in enumerate(X0):
        check_finite_vector(x, n, f"X0[{i}]")
    lev = manifold.energy.cbf.unsafe.level_value(X0)
    if np.any(lev <= 0):
        i = int(np.flatnonzero(lev <= 0)[0])
        raise SSMCError(f"X0: row {i} = {X0[i].tolist()} lies in the closure of the unsafe set D")
    X0 = digits.perturbed(X0)   # the identity unless a digits study perturbs the inputs (ssmc.digits)
    args = loop_args(controller, m)
    band_factor = check_number("band_factor", band_factor, positive=True)
    radius = verdict.convergence_radius(manifold.region)
    conv_tol = 0.0 if conv_tol is None else check_number("conv_tol", conv_tol, nonnegative=True)
    k = len(X0)
    DLO, DHI = np.zeros((k, n)), np.zeros((k, n))
    for i, x in enumerate(X0):
        DLO[i], DHI[i] = verdict.divergence_box(manifold.region, x, verdict.ESCAPE_FACTOR)
    PA, PB, PC, TF = _phi_arrays(controller, args, phis, k, m)
    sysm = manifold.system
    scale = check_number("disturbance_scale", disturbance_scale, nonnegative=True) if disturbance else 0.0
    scalars = (dt, nsteps, dt_last, args.mode, args.q, args.gamma, digits.parameter(sysm.eps), digits.parameter(sysm.mu), scale, args.boundary_layer,
               np.asarray(args.filter_params, dtype=float), float(band_factor), bool(stop_on_unsafe), conv_tol)
    rows = dict(X0=np.ascontiguousarray(X0.copy()), PA=PA, PB=PB, PC=PC, TF=TF, DLO=DLO, DHI=DHI)
    return BatchJob(manifold=manifold, rows=rows, scalars=scalars, horizon=float(horizon), conv_tol=conv_tol,
                    radius=radius, records=records_for(k, n))


def execute(run_batch, scalars, rows, records=RECORDS):
    """Run the compiled driver ``run_batch`` on ``rows`` (a dict of :data:`ROW_ARRAYS`, any number
    of rows); returns the arrays ``STATS`` (rows x ``len(loop_codes.STATS)``), ``XF`` (rows x n),
    and the states kept of every run ``XR`` (rows x kept x n) with their path lengths ``LR``
    (rows x kept; :func:`record_spacing` of ``records``, the job's :attr:`BatchJob.records`).

    The one call of the driver, for the whole batch (:func:`ssmc.simulate_batch`) and for each
    chunk of it on a Dask worker (:func:`ssmc.batch_cluster.run_on_cluster`).  ``run_batch`` is
    the generated module's (:mod:`ssmc.loop_template`): if numba's cache of that module does not
    load, it is dropped and the driver recompiled (:func:`ssmc.codegen.call_compiled`).  The
    driver deals the rows to numba's threads in turn (``numba.get_num_threads()``, passed in:
    a cached function cannot read it); the arrays do not depend on the thread count.
    """
    from numba import get_num_threads

    X0, PA, PB, PC, TF, DLO, DHI = (rows[name] for name in ROW_ARRAYS)
    dt, nsteps, dt_last, mode, q, gamma, eps, mu, dist_scale, bl, fp, band_factor, stop_unsafe, conv_tol = scalars
    rec, nrec = record_spacing(nsteps, records)
    STATS = np.zeros((len(X0), len(loop_codes.STATS)))
    XF = np.zeros((len(X0), X0.shape[1]))
    XR = np.zeros((len(X0), nrec, X0.shape[1]))
    LR = np.zeros((len(X0), nrec))
    codegen.call_compiled(run_batch, X0, dt, nsteps, dt_last, mode, PA, PB, PC, TF, q, gamma, eps, mu, dist_scale, bl,
                          fp, band_factor, stop_unsafe, conv_tol, DLO, DHI, rec, get_num_threads(), STATS, XF, XR, LR)
    return STATS, XF, XR, LR


def run_local(job):
    """:func:`execute` of the whole ``job`` on this machine's cores; returns its arrays (``STATS, XF, XR, LR``)."""
    return execute(codegen.load(job.manifold, "numba").run_batch, job.scalars, job.rows, records=job.records)


def between_steps(job, STATS, XF, XR, LR):
    """The first crossing into ``D`` between two steps outside it of every run of ``job`` with no
    step in ``D`` (as a fractional step, ``nan`` where none), by the search of :func:`ssmc.simulation.simulate`
    (:func:`ssmc.polygon.margin_every_step` without the margin) over the states the driver
    kept (:func:`record_spacing`), repeating the stretches that could hold one with the run's
    own loop.  So a run's verdict is its ``simulate`` verdict, crossings included."""
    from . import simulation as sim

    manifold = job.manifold
    unsafe = manifold.energy.cbf.unsafe
    mod = codegen.load(manifold, "numba")
    n, m = manifold.system.n, manifold.system.m
    dt, nsteps, dt_last, mode, q, gamma, eps, mu, dist_scale, bl, fp, band_factor, stop_unsafe, conv_tol = job.scalars
    rec, _ = record_spacing(nsteps, job.records)
    st_index = {name: i for i, name in enumerate(loop_codes.STATS)}
    out = np.full(len(STATS), np.nan)
    # the runs with no step in D, and of those the ones with a stretch between two kept states that
    # could reach D (its Lipschitz bound below the slack of the sampled distances): only these are
    # searched, one by one (the bound of the stretch after the last kept state is left to the search)
    steps_all = STATS[:, st_index["steps"]].astype(np.int64)
    codes = STATS[:, st_index["status"]].astype(int)
    keep_all = np.array([sim.kept_records(c, k, rec) for c, k in zip(codes, steps_all)], dtype=np.int64)
    clear = STATS[:, st_index["entered"]] > 0
    sd = None
    if len(XR):
        flat = XR.reshape(-1, XR.shape[2])
        with np.errstate(all="ignore"):
            sd = metrics.signed_distances(unsafe, np.where(np.isfinite(flat), flat, 1e300)).reshape(XR.shape[:2])
        low = (sd[:, :-1] + sd[:, 1:] - LR[:, 1:]) / 2
        slack = 2 * metrics.sample_gap(unsafe) + 1e-9
        # a stretch beyond the kept states (k >= keep) does not count; the tail after the last
        # kept state is unknown here, so a run whose last kept state is near D is searched
        j = np.arange(low.shape[1])[None, :]
        near = np.any((low < slack) & (j + 1 < keep_all[:, None]), axis=1)
        last = sd[np.arange(len(sd)), keep_all - 1]
        clear |= ~near & (last > slack + STATS[:, st_index["path_since_record"]])
    for r in np.flatnonzero(~clear):
        keep = int(keep_all[r])
        X, L = XR[r, :keep], LR[r, :keep]
        loop = (mode, job.rows["PA"][r], job.rows["PB"][r], job.rows["PC"][r], job.rows["TF"][r], q, gamma, eps, mu,
                dist_scale, bl, fp, band_factor)
        lo, hi = job.rows["DLO"][r], job.rows["DHI"][r]

        def segment(k_start, x_start, count, rr, loop=loop, lo=lo, hi=hi):
            return sim.repeat_steps(mod, loop, k_start, x_start, count, rr, dt, nsteps, dt_last, lo, hi, n, m)
        k_end, x_end, tail = sim.polygon_end(codes[r], int(steps_all[r]), XF[r],
                                             STATS[r, st_index["path_since_record"]], X, rec)
        _, _, crossing = sim.margin_every_step(unsafe, X, L, rec, k_end, x_end, tail, segment, margin=False,
                                                sd=sd[r, :keep])
        if crossing is not None:
            out[r] = crossing
    return out
