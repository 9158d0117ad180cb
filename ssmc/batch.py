"""Many initial conditions at once: the compiled loop, in parallel over the machine's cores.

:func:`simulate_batch` runs the same generated Euler loop as :func:`ssmc.simulation.simulate`
(one call of ``run`` per initial condition, nothing recorded but the verdicts) inside a
``numba.prange`` loop, so the runs are spread over all cores.  Each run is independent and
deterministic, so the result does not depend on the number of threads.  A run stops early
once it enters ``D`` (optional: its verdict, "entered D", cannot change afterwards); otherwise
it runs to the horizon, so that its verdict is the one :func:`ssmc.simulation.simulate` gives.
A positive ``conv_tol`` also stops a run once ``||x||`` falls below it, faster but not sound: a
state may leave that ball again (the nominal law under a disturbance does), and the verdict
is then "safe and converged" where ``simulate`` says otherwise.

The parallel driver ``run_batch`` is part of the model's generated module (the template
:mod:`ssmc.loop_template`), so numba caches it on disk like the loop itself.

A batch is prepared once (:func:`prepare`: the checks and the per-row arrays, a
:class:`BatchJob`), run (:func:`execute`, on the local cores or, split into chunks of rows, on
the workers of a ``dask.distributed`` client: :func:`run_on_cluster`) and assembled
(:func:`assemble`); both paths share these three steps, so their results cannot drift apart.
"""
from __future__ import annotations

import math
import sys
import threading
import warnings
from dataclasses import dataclass

import numpy as np

from . import cluster, codegen, digits, metrics, verdict
from .control import loop_args
from .manifold import SafeManifold
from .simulation import fractional_step_time, step_time, validate_step
from .errors import SSMCError, SSMCWarning, check_count, check_finite_vector, check_number
from .transient import TrigTransient

@dataclass
class BatchResult:
    """Verdicts of a batch: one entry per initial condition, each the verdict ``simulate`` gives.

    Attributes
    ----------
    x0 : ndarray, shape (k, n)
        The initial conditions, one per row.
    entered_unsafe : ndarray of bool
        The run entered ``D`` at a step or between two steps (``entered_between_steps``).
    first_unsafe_time : ndarray
        When it first did (``nan`` where the run stayed out of ``D``).
    min_level : ndarray
        The smallest level ``d(x)`` at the steps in ``X`` (``+inf``: never in ``X``;
        ``-inf``: crossed ``D`` between steps).
    final_norm, final_x : ndarray
        ``||x||`` and ``x`` at the end of each run.
    steps, status : ndarray of int
        The steps taken and the loop's status code (``ssmc.codegen.STATUS_*``).
    reach_time : ndarray
        When ``sigma`` settled on ``phi`` (``nan`` for the nominal law, or if it never did).
    dt, horizon, conv_tol, convergence_radius : float
        How the batch ran, and the radius of "converged".
    ended_outside, tail_moved : ndarray
        Whether the final state lies outside the divergence box, and how far the state moved
        over the last tenth of the run (a run at rest away from the origin is not converged).

    See Also
    --------
    verdict : the verdict of each run, in :data:`VERDICTS` codes.
    how : how the verdicts were obtained, in words.
    """

    x0: np.ndarray
    entered_unsafe: np.ndarray
    first_unsafe_time: np.ndarray      # nan where the run stayed out of D
    entered_between_steps: np.ndarray  # the polygon crossed D between two steps outside it
    min_level: np.ndarray              # smallest level d(x) at the steps in X (+inf: never in X; -inf: crossed)
    final_norm: np.ndarray
    final_x: np.ndarray
    steps: np.ndarray
    status: np.ndarray                 # codegen.STATUS_* codes
    reach_time: np.ndarray             # nan for the nominal controller or if never settled
    dt: float
    horizon: float
    conv_tol: float
    convergence_radius: float = 0.0
    ended_outside: np.ndarray | None = None   # the final state lies outside the divergence box
    tail_moved: np.ndarray | None = None      # how far the state moved over the last tenth of the run

    @property
    def converged(self):
        """The run ended within the convergence radius of the origin, still approaching it (not at
        rest away from it: :func:`ssmc.verdict.stalled`)."""
        near = self.final_norm <= self.convergence_radius
        if self.tail_moved is None:
            return near
        return near & ~verdict.stalled(self.final_norm, self.tail_moved, self.convergence_radius)

    @property
    def safe_and_converged(self):
        return ~self.entered_unsafe & self.converged

    @property
    def how(self):
        """How the verdicts were obtained, in words."""
        early = (f"stopped once ||x|| < {self.conv_tol:g} (not sound, ssmc.batch)" if self.conv_tol > 0 else
                 "run to the horizon unless it entered D")
        return (f"along the run (dt = {self.dt:g}, horizon {self.horizon:g} s, {early}): every step tested for D in the "
                "loop, and for a run with no step in D, every segment of the Euler polygon that could reach D "
                "searched for a crossing")

    @property
    def total_steps(self):
        return int(self.steps.sum())

    def verdict(self):
        """The verdict code of every run (index into :data:`VERDICTS`): the rule of
        :func:`ssmc.verdict.classify`, the same as :class:`ssmc.simulation.Summary`'s."""
        out = False if self.ended_outside is None else self.ended_outside
        return np.asarray(verdict.classify(self.status, self.entered_unsafe, self.final_norm,
                                           self.convergence_radius, out, self.tail_moved), dtype=int)


VERDICTS = verdict.VERDICTS


def _phi_arrays(controller, args, phis, k, m):
    """One row of (a, b, c) and one t_f per initial condition (zeros unless robust)."""
    PA, PB, PC = np.zeros((k, m)), np.zeros((k, m)), np.zeros((k, m))
    TF = np.zeros(k)
    if args.mode != codegen.MODE_ROBUST:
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
    ``m`` inputs takes from :func:`prepare` to its :class:`BatchResult`: the rows' inputs, the
    driver's outputs, the kept states (:func:`records_for`) twice over (the search between
    steps reads them), and the result's arrays.  ``tests/test_faults.py`` checks measured peaks
    against it (:func:`ssmc.maps.map_bytes`)."""
    rec = records_for(rows, n)
    per_row = 2 * rec * (n + 1) + len(codegen.STATS) + 4 * n + 3 * m + 1 + 32
    return int(rows) * 8 * per_row


def check_batch_memory(need, max_memory, what, *, fix, name="max_memory"):
    """Refuse (:class:`SSMCError`) a computation of ``what`` that needs ``need`` bytes over the
    budget ``max_memory`` (:func:`ssmc.simulation.check_max_memory`), before anything is allocated;
    ``fix`` says what to change."""
    from .simulation import check_max_memory, fmt_bytes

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
    """A batch ready to run: the checked inputs of :func:`simulate_batch` as the driver takes them.

    Made by :func:`prepare`; run by :func:`execute` (locally) or :mod:`ssmc.cluster` (in chunks
    of rows, on Dask workers); turned into a :class:`BatchResult` by :func:`assemble`.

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


def prepare(manifold: SafeManifold, controller, X0, horizon, dt=1e-4, *, phis=None, disturbance=True,
            stop_on_unsafe=True, conv_tol=None, band_factor=4.0, disturbance_scale=1.0):
    """Check the inputs of :func:`simulate_batch` and build its :class:`BatchJob` (nothing runs)."""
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
               float(band_factor), bool(stop_on_unsafe), conv_tol)
    rows = dict(X0=np.ascontiguousarray(X0.copy()), PA=PA, PB=PB, PC=PC, TF=TF, DLO=DLO, DHI=DHI)
    return BatchJob(manifold=manifold, rows=rows, scalars=scalars, horizon=float(horizon), conv_tol=conv_tol,
                    radius=radius, records=records_for(k, n))


def execute(run_batch, scalars, rows, records=RECORDS):
    """Run the compiled driver ``run_batch`` on ``rows`` (a dict of :data:`ROW_ARRAYS`, any number
    of rows); returns the arrays ``STATS`` (rows x ``len(codegen.STATS)``), ``XF`` (rows x n),
    and the states kept of every run ``XR`` (rows x kept x n) with their path lengths ``LR``
    (rows x kept; :func:`record_spacing` of ``records``, the job's :attr:`BatchJob.records`).

    The one call of the driver, for the whole batch (:func:`simulate_batch`) and for each chunk
    of it on a Dask worker (:func:`run_on_cluster`).  ``run_batch`` is the generated module's
    (:mod:`ssmc.loop_template`): if numba's cache of that module does not load, it is dropped
    and the driver recompiled (:func:`ssmc.codegen.call_compiled`).
    """
    X0, PA, PB, PC, TF, DLO, DHI = (rows[name] for name in ROW_ARRAYS)
    dt, nsteps, dt_last, mode, q, gamma, eps, mu, dist_scale, bl, band_factor, stop_unsafe, conv_tol = scalars
    rec, nrec = record_spacing(nsteps, records)
    STATS = np.zeros((len(X0), len(codegen.STATS)))
    XF = np.zeros((len(X0), X0.shape[1]))
    XR = np.zeros((len(X0), nrec, X0.shape[1]))
    LR = np.zeros((len(X0), nrec))
    codegen.call_compiled(run_batch, X0, dt, nsteps, dt_last, mode, PA, PB, PC, TF, q, gamma, eps, mu, dist_scale, bl,
                          band_factor, stop_unsafe, conv_tol, DLO, DHI, rec, STATS, XF, XR, LR)
    return STATS, XF, XR, LR


def run_local(job):
    """:func:`execute` of the whole ``job`` on this machine's cores; returns its arrays (``STATS, XF, XR, LR``)."""
    return execute(codegen.load(job.manifold, "numba").run_batch, job.scalars, job.rows, records=job.records)


def between_steps(job, STATS, XF, XR, LR):
    """The first crossing into ``D`` between two steps outside it of every run of ``job`` with no
    step in ``D`` (as a fractional step, ``nan`` where none), by the search of :func:`ssmc.simulation.simulate`
    (:func:`ssmc.simulation.margin_every_step` without the margin) over the states the driver
    kept (:func:`record_spacing`), repeating the stretches that could hold one with the run's
    own loop.  So a run's verdict is its ``simulate`` verdict, crossings included."""
    from . import simulation as sim

    manifold = job.manifold
    unsafe = manifold.energy.cbf.unsafe
    mod = codegen.load(manifold, "numba")
    n, m = manifold.system.n, manifold.system.m
    dt, nsteps, dt_last, mode, q, gamma, eps, mu, dist_scale, bl, band_factor, stop_unsafe, conv_tol = job.scalars
    rec, _ = record_spacing(nsteps, job.records)
    st_index = {name: i for i, name in enumerate(codegen.STATS)}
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
                dist_scale, bl, band_factor)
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


def assemble(job, STATS, XF, XR, LR):
    """The :class:`BatchResult` of ``job`` from the driver's arrays (all rows, in order; see
    :func:`execute`), with the crossings between steps of :func:`between_steps`."""
    X0 = job.rows["X0"]
    dt, mode, region = job.dt, job.mode, job.manifold.region
    st = {name: STATS[:, i] for i, name in enumerate(codegen.STATS)}
    steps = st["steps"].astype(np.int64)
    nsteps, dt_last = job.scalars[1], job.scalars[2]
    crossing = between_steps(job, STATS, XF, XR, LR)
    between = np.isfinite(crossing)
    entered = (st["entered"] > 0) | between
    last_out = st["last_outside_band"]

    def at(k):
        return step_time(k, dt, nsteps, dt_last)
    first = np.where(st["entered"] > 0, at(st["first_unsafe_step"]), np.nan)
    for r in np.flatnonzero(between):
        first[r] = fractional_step_time(float(crossing[r]), dt, nsteps, dt_last)
    reach = np.where((mode != codegen.MODE_NOMINAL) & (last_out < steps), at(last_out + 1), np.nan)
    return BatchResult(x0=X0.copy(), entered_unsafe=entered, first_unsafe_time=first, entered_between_steps=between,
                       min_level=np.where(between, -np.inf, st["min_level"]), final_norm=st["final_norm"], final_x=XF,
                       steps=steps, status=st["status"].astype(int), reach_time=reach, dt=dt, horizon=job.horizon,
                       conv_tol=job.conv_tol, convergence_radius=job.radius,
                       ended_outside=np.array([bool(verdict.outside(verdict.divergence_box(region, x), xf))
                                               for x, xf in zip(X0, XF)]),
                       tail_moved=st["tail_moved"])


#: Chunks per worker thread when the chunk size is not given: enough to balance rows of unequal
#: cost (early stops), few enough that the per-task cost stays small.
CHUNKS_PER_THREAD = 4

#: One compiled driver call at a time per worker process: numba's parallel layers are not all
#: safe for concurrent launches from several threads, and each call already uses the cores.
_WORKER_LOCK = threading.Lock()


def print_progress(stage, done, total):
    """The default progress report: ``ssmc: <stage>: chunk <done>/<total> done`` on stderr."""
    print(f"ssmc: {stage}: chunk {done}/{total} done", file=sys.stderr, flush=True)


def default_chunk_rows(k, threads):
    """Rows per chunk for ``k`` rows on ``threads`` worker threads: about
    :data:`CHUNKS_PER_THREAD` chunks per thread, at least one row each."""
    return max(1, math.ceil(k / (CHUNKS_PER_THREAD * max(1, threads))))


def chunk_bounds(k, rows):
    """``[(start, stop), ...]`` splitting ``range(k)`` into consecutive chunks of ``rows`` rows
    (the last may be shorter)."""
    return [(a, min(a + rows, k)) for a in range(0, k, rows)]


def run_chunk(model_name, model_text, scalars, rows, records):
    """The task a Dask worker runs: install the shipped module, run ``rows`` through its driver.

    The task carries the generated module's sealed source text and its name (the model's hash,
    :func:`ssmc.codegen.module_text`), never the sympy model: the worker writes the text into
    its own cache directory (atomically, verified against its seal: :func:`ssmc.codegen.install`)
    and runs the chunk's rows through the module's parallel driver ``run_batch``, by the same
    call as the local path (:func:`execute`).  Every row is independent and
    deterministic, so gathering the chunks in order gives the local result bit for bit (same
    machine, same pins).

    Returns the arrays of the chunk (:func:`execute`: ``STATS, XF, XR, LR``).  The arrays are
    copied first: what arrives may be read-only buffers, and the compiled driver is typed on
    writeable C-contiguous arrays (the local path's), so the same machine code runs.
    """
    rows = {name: np.array(a, dtype=float, order="C", copy=True) for name, a in rows.items()}
    with _WORKER_LOCK:
        model = codegen.install(model_name, model_text)
        return execute(model.run_batch, scalars, rows, records=records)


def run_on_cluster(client, jobs, *, chunks=None, progress=None, stage="batch", no_workers_timeout=None):
    """Run prepared :class:`BatchJob` s on ``client``'s workers; ``[(STATS, XF, XR, LR), ...]``.

    Every job is split into chunks of ``chunks`` rows (default :func:`default_chunk_rows` over
    all the cluster's threads), each chunk one :func:`run_chunk` task
    (:func:`ssmc.cluster.run_tasks`: all submitted at once, progress as each completes); the
    chunks are gathered back in row order.
    """
    cluster.check_client(client)
    if not jobs:
        return []
    threads = cluster.thread_count(client)
    if chunks is not None:
        chunks = check_count("chunks", chunks)
    texts, plan, arguments = {}, [], []
    total_rows = sum(job.k for job in jobs)
    for j, job in enumerate(jobs):
        key = id(job.manifold)
        if key not in texts:
            texts[key] = codegen.module_text(job.manifold, "numba")
        name, text = texts[key]
        size = chunks or default_chunk_rows(total_rows, threads)
        for a, b in chunk_bounds(job.k, size):
            plan.append(j)
            arguments.append((name, text, job.scalars, {nm: job.rows[nm][a:b] for nm in ROW_ARRAYS}, job.records))
    results = cluster.run_tasks(client, run_chunk, arguments, progress=progress, stage=stage,
                                no_workers_timeout=no_workers_timeout)
    outs = []
    for j, job in enumerate(jobs):
        parts = [res for jj, res in zip(plan, results) if jj == j]
        outs.append(tuple(np.concatenate([p[i] for p in parts], axis=0) for i in range(len(parts[0]))))
    return outs


def run_jobs(jobs, *, client=None, chunks=None, progress=None, stage="batch", no_workers_timeout=None):
    """Run prepared :class:`BatchJob` s and return their :class:`BatchResult` s, in order.

    Parameters
    ----------
    jobs : list of BatchJob
        From :func:`prepare`.
    client : distributed.Client, optional
        Run on its workers, every job split into chunks of rows, all chunks submitted at once
        (:func:`run_on_cluster`); without one, every job runs here (:func:`run_local`).
        The results are the same bit for bit.
    chunks : int, optional
        Rows per chunk (Dask only; default: :func:`default_chunk_rows`).
    progress : callable or bool, optional
        ``progress(stage, done, total)`` after every completed chunk (locally a job is one
        chunk); ``True`` prints one line per chunk on stderr (:func:`print_progress`).
    stage : str
        The name passed to ``progress``.
    no_workers_timeout : float, optional
        Dask only: seconds without any worker before giving up
        (:data:`ssmc.cluster.NO_WORKERS_TIMEOUT` by default).

    Returns
    -------
    list of BatchResult
        One per job, in order.
    """
    jobs = list(jobs)
    report = _progress_callback(progress)
    if client is not None:
        outs = run_on_cluster(client, jobs, chunks=chunks, progress=report, stage=stage,
                              no_workers_timeout=no_workers_timeout)
    else:
        if chunks is not None:
            raise SSMCError("chunks: splits a batch over the workers of a Dask client; pass client= as well, "
                            "or drop chunks for a local run")
        outs = []
        for i, job in enumerate(jobs):
            outs.append(run_local(job))
            if report is not None:
                report(stage, i + 1, len(jobs))
    return [assemble(job, *out) for job, out in zip(jobs, outs)]


def _progress_callback(progress):
    """``progress`` as a callable (or ``None``): ``True`` prints, ``False``/``None`` is quiet."""
    if progress is None or progress is False:
        return None
    if progress is True:
        return print_progress
    if not callable(progress):
        raise SSMCError(f"progress: expected a callable progress(stage, done, total), True or None, "
                        f"got {type(progress).__name__}")
    return progress


def simulate_batch(manifold: SafeManifold, controller, X0, horizon, dt=1e-4, *, phis=None, disturbance=True,
                   stop_on_unsafe=True, conv_tol=None, band_factor=4.0, client=None, chunks=None, progress=None,
                   disturbance_scale=1.0, max_memory=None):
    """Run the closed loop from every row of ``X0``, on every core (or on a Dask cluster).

    Each run is the one :func:`ssmc.simulate` makes from that row, bit for bit, but only its
    verdict and summary numbers are kept.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    controller : NominalController, RobustController or UnitSMC
        The law of every run.
    X0 : array_like, shape (k, n)
        One initial condition per row; rows inside the closure of ``D`` are refused.
    horizon, dt : float
        Final time and Euler step (both > 0).
    phis : list of TrigTransient, optional
        One planned transient per row for the robust law (default: ``controller.phi`` for every
        row; ``None`` for a row that starts on the manifold).
    disturbance : bool, optional
        Apply ``delta`` and ``Delta_g`` (default True); ``disturbance_scale`` multiplies
        ``delta``, as in :func:`ssmc.simulate`.
    stop_on_unsafe : bool, optional
        Stop a run once it enters ``D`` (default True: its verdict cannot change).
    conv_tol : float, optional
        Stop a run once ``||x|| < conv_tol``.  The default (``None``, or 0) never does, so every
        verdict is ``simulate``'s; a positive value is faster but not sound (a state may leave
        that ball again).
    band_factor : float, optional
        Width of the reaching band in units of one Euler step's reach (default 4).
    client : distributed.Client, optional
        Split the rows into chunks of ``chunks`` rows run on its workers
        (:func:`run_on_cluster`), with the same result bit for bit.
    progress : callable or bool, optional
        See :func:`run_jobs`.
    max_memory : int, optional
        The memory budget in bytes (default :data:`ssmc.simulation.DEFAULT_MAX_MEMORY`).

    Returns
    -------
    BatchResult
        One entry per row of ``X0``.

    Raises
    ------
    SSMCError
        For a row inside the closure of ``D``, a batch whose estimate (:func:`batch_bytes`) is
        larger than ``max_memory`` (refused before anything is allocated), bad arguments, or a
        Dask cluster that cannot finish.
    """
    from .simulation import DEFAULT_MAX_MEMORY

    X0 = np.asarray(X0, dtype=float)
    if isinstance(manifold, SafeManifold) and X0.ndim == 2:
        n, m = manifold.system.n, manifold.system.m
        check_batch_memory(batch_bytes(len(X0), n, m), DEFAULT_MAX_MEMORY if max_memory is None else max_memory,
                           f"a batch of {len(X0):,} runs", fix="run fewer rows at a time, or give a larger max_memory")
    job = prepare(manifold, controller, X0, horizon, dt, phis=phis, disturbance=disturbance,
                  stop_on_unsafe=stop_on_unsafe, conv_tol=conv_tol, band_factor=band_factor,
                  disturbance_scale=disturbance_scale)
    return run_jobs([job], client=client, chunks=chunks, progress=progress)[0]


def default_transients(example, X0, beta=0.0):
    """The default phi per row: ``alpha = sigma(x0)/2`` and the given ``beta`` (2-D family) or
    ``sigma(x0) cos t`` (several inputs)."""
    S = example.manifold.numeric("sigma")(np.asarray(X0, dtype=float)).reshape(len(X0), -1)
    out = []
    for s0 in S:
        if np.allclose(s0, 0.0, atol=1e-12):
            out.append(None)
        elif len(s0) == 1:
            out.append(TrigTransient.paper_family(float(s0[0]) / 2, beta))
        else:
            out.append(TrigTransient.cosine(s0))
    return out


def grid(bounds, k):
    """A ``k x k`` (x ``k``) grid of points over ``bounds`` [(lo, hi), ...], as rows, and the axes."""
    axes = [np.linspace(lo, hi, k) for lo, hi in bounds]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([mm.ravel() for mm in mesh], axis=1), axes


def quiet(fn, *args, **kw):
    """Call ``fn`` with SSMCWarnings silenced (batch designs warn per cell otherwise)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return fn(*args, **kw)
