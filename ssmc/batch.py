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

A batch is prepared once (:func:`ssmc.batch_job.prepare`: the checks and the per-row arrays, a
:class:`~ssmc.batch_job.BatchJob`), run (:func:`ssmc.batch_job.execute`, on the local cores or,
split into chunks of rows, on the workers of a ``dask.distributed`` client:
:func:`ssmc.batch_cluster.run_on_cluster`) and assembled here (:func:`assemble`, into a
:class:`BatchResult`); both paths share these three steps, so their results cannot drift apart.
"""
from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass

import numpy as np

from . import loop_codes, sampling, verdict
from .batch_cluster import run_on_cluster
from .filters import has_unit_term
from .batch_job import batch_bytes, between_steps, check_batch_memory, prepare, run_local
from .manifold import SafeManifold
from .steps import fractional_step_time, step_time
from .errors import SSMCError, SSMCWarning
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
        The steps taken and the loop's status code (``ssmc.loop_codes.STATUS_*``).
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
    status: np.ndarray                 # loop_codes.STATUS_* codes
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
        :func:`ssmc.verdict.classify`, the same as :class:`ssmc.trajectory.Summary`'s.

        Returns
        -------
        numpy.ndarray of int
            One code per run.
        """
        out = False if self.ended_outside is None else self.ended_outside
        return np.asarray(verdict.classify(self.status, self.entered_unsafe, self.final_norm,
                                           self.convergence_radius, out, self.tail_moved), dtype=int)


VERDICTS = verdict.VERDICTS


def assemble(job, STATS, XF, XR, LR):
    """The :class:`BatchResult` of ``job`` from the driver's arrays (all rows, in order; see
    :func:`ssmc.batch_job.execute`), with the crossings between steps of
    :func:`ssmc.batch_job.between_steps`.

    Parameters
    ----------
    job : BatchJob
        The prepared batch (:func:`ssmc.batch_job.prepare`).
    STATS : numpy.ndarray
        One row of the loop's statistics (:data:`ssmc.loop_codes.STATS`) per run.
    XF : numpy.ndarray
        The final states, one row per run.
    XR, LR : numpy.ndarray
        The driver's recorded states and levels, searched for crossings of ``D`` between steps.

    Returns
    -------
    BatchResult
        One entry per row; a crossing between steps counts as entering ``D``, at its time.
    """
    X0 = job.rows["X0"]
    dt, mode, region = job.dt, job.mode, job.manifold.region
    st = {name: STATS[:, i] for i, name in enumerate(loop_codes.STATS)}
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
    # a reaching time for the laws with the unit term (the robust law, SMC, a filter's tier B)
    unit = has_unit_term(mode, job.filter_params)
    reach = np.where(unit & (last_out < steps), at(last_out + 1), np.nan)
    return BatchResult(x0=X0.copy(), entered_unsafe=entered, first_unsafe_time=first, entered_between_steps=between,
                       min_level=np.where(between, -np.inf, st["min_level"]), final_norm=st["final_norm"], final_x=XF,
                       steps=steps, status=st["status"].astype(int), reach_time=reach, dt=dt, horizon=job.horizon,
                       conv_tol=job.conv_tol, convergence_radius=job.radius,
                       ended_outside=np.array([bool(verdict.outside(verdict.divergence_box(region, x), xf))
                                               for x, xf in zip(X0, XF)]),
                       tail_moved=st["tail_moved"])


def print_progress(stage, done, total):
    """The default progress report: ``ssmc: <stage>: chunk <done>/<total> done`` on stderr.

    Parameters
    ----------
    stage : str
        The name of the stage.
    done, total : int
        Chunks completed, and in all.
    """
    print(f"ssmc: {stage}: chunk {done}/{total} done", file=sys.stderr, flush=True)


def run_jobs(jobs, *, client=None, chunks=None, progress=None, stage="batch", no_workers_timeout=None):
    """Run prepared :class:`~ssmc.batch_job.BatchJob` s and return their :class:`BatchResult` s, in order.

    Parameters
    ----------
    jobs : list of BatchJob
        From :func:`ssmc.batch_job.prepare`.
    client : distributed.Client, optional
        Run on its workers, every job split into chunks of rows, all chunks submitted at once
        (:func:`ssmc.batch_cluster.run_on_cluster`); without one, every job runs here
        (:func:`ssmc.batch_job.run_local`).
        The results are the same bit for bit.
    chunks : int, optional
        Rows per chunk (Dask only; default: :func:`ssmc.batch_cluster.default_chunk_rows`).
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

    Raises
    ------
    SSMCError
        For ``chunks`` without ``client``, or a Dask cluster that cannot finish.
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
    controller : NominalController, RobustController, UnitSMC or SafetyFilter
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
        (:func:`ssmc.batch_cluster.run_on_cluster`), with the same result bit for bit.
    progress : callable or bool, optional
        See :func:`run_jobs`.
    max_memory : int, optional
        The memory budget in bytes (default :data:`ssmc.records.DEFAULT_MAX_MEMORY`).

    Returns
    -------
    BatchResult
        One entry per row of ``X0``.

    Raises
    ------
    SSMCError
        For a row inside the closure of ``D``, a batch whose estimate
        (:func:`ssmc.batch_job.batch_bytes`) is larger than ``max_memory`` (refused before
        anything is allocated), bad arguments, or a Dask cluster that cannot finish.
    """
    from .records import DEFAULT_MAX_MEMORY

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
    ``sigma(x0) cos t`` (several inputs).

    Parameters
    ----------
    example : Problem
        The problem whose ``sigma`` is used.
    X0 : array_like
        The starts, one per row, shape (k, n).
    beta : float, optional
        The ``beta`` of the 2-D family (default 0).

    Returns
    -------
    list of TrigTransient or None
        One per row; ``None`` for a row that starts on the manifold (``sigma(x0) = 0`` to
        ``1e-12``).
    """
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
    """A ``k x k`` (x ``k``) grid of points over ``bounds`` [(lo, hi), ...], as rows, and the axes
    (:func:`ssmc.sampling.grid`).

    Parameters
    ----------
    bounds : sequence of (lo, hi)
        The box, one pair per state.
    k : int
        Points per axis, ends included.

    Returns
    -------
    points : numpy.ndarray
        Shape (k**n, n), in C order of the axes.
    axes : list of numpy.ndarray
        The ``k`` values of each axis.
    """
    return sampling.grid(bounds, k)


def quiet(fn, *args, **kw):
    """Call ``fn`` with SSMCWarnings silenced (batch designs warn per cell otherwise).

    Parameters
    ----------
    fn : callable
        The function to call.
    *args, **kw
        Its arguments.

    Returns
    -------
    object
        What ``fn`` returns.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return fn(*args, **kw)
