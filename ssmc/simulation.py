"""Fixed-step simulation of the closed loop: :func:`simulate`, the run driver.

The integrator is forward Euler at the paper's step ``dt = 1e-4`` by default.  It is
deterministic (no random numbers, no threads inside a run), so a run reproduces bit for bit.
Every step is checked for entry into the unsafe set ``D``, not only the recorded ones.

The driver puts a run's parts together, each in its own home: the steps and their times
(:mod:`ssmc.steps`), what the run records within its memory budget (:mod:`ssmc.records`), the
margin and the crossings over the whole Euler polygon (:mod:`ssmc.polygon`), and the result,
a :class:`~ssmc.trajectory.Trajectory` and its :class:`~ssmc.trajectory.Summary`
(:mod:`ssmc.trajectory`).  Each name has one home: import it from there.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from . import codegen, digits, distance, loop_codes, verdict
from .control import loop_args
from .filters import has_unit_term
from .errors import check_count, check_finite_vector, check_number, SSMCError, SSMCWarning
from .hypotheses import failed_hypotheses
from .manifold import SafeManifold
from .polygon import margin_every_step, margin_from_records, polygon_end
from .records import (DEFAULT_MAX_MEMORY, check_max_memory, kept_records, plan_records, record_arrays, repeat_steps,
                      spare_bytes)
from .steps import euler_stability, fractional_step_time, step_time, validate_step
from .trajectory import BOUND_TOL, STATUS_NAMES, Summary, Trajectory, bound_report, g0_along, verdict_reason

#: The driver and the validation of a start.
__all__ = ["simulate", "validate_x0"]


def validate_x0(manifold: SafeManifold, x0):
    """``x0`` as a finite vector of the state's dimension, refused (:class:`SSMCError`) in the
    closure of ``D``.

    Parameters
    ----------
    manifold : SafeManifold
        The design (its system's ``n`` and its unsafe set ``D``).
    x0 : array_like
        The start.

    Returns
    -------
    numpy.ndarray
        ``x0`` as floats, shape (n,).

    Raises
    ------
    SSMCError
        When ``x0`` is not n finite numbers, or lies in ``D`` or on ``dD`` (``d(x0) <= 0``).
    """
    x0 = check_finite_vector(x0, manifold.system.n, "x0")
    unsafe = manifold.energy.cbf.unsafe
    lev = float(unsafe.level_value(x0))
    if lev <= 0:
        where = "inside" if lev < 0 else "on the boundary of"
        raise SSMCError(f"x0: {x0.tolist()} lies {where} the unsafe set D (d(x0) = {lev:.6g}); a safe start needs x0 outside [D]")
    return x0


def simulate(manifold: SafeManifold, controller, x0, horizon, dt=1e-4, *, disturbance=True, record_every=1,
             backend="numba", band_factor=4.0, stop_on_unsafe=False, conv_tol=0.0, check_phi=True,
             max_memory=DEFAULT_MAX_MEMORY, disturbance_scale=1.0, step_check=True):
    """Integrate the closed loop from ``x0`` for ``horizon`` seconds.

    Parameters
    ----------
    manifold : the :class:`~ssmc.manifold.SafeManifold` (system, ``W0``, ``F``).
    controller : :class:`~ssmc.control.NominalController`, :class:`~ssmc.control.RobustController`,
        :class:`~ssmc.control.UnitSMC` or a safety filter, :class:`~ssmc.filters.SafetyFilter`.
    x0 : the initial state; it must lie outside the closure of ``D``.
    horizon, dt : final time and Euler step (both > 0).
    disturbance : apply the system's ``delta`` and ``Delta_g`` (False: the nominal plant).
    disturbance_scale : multiplies ``delta`` (not ``Delta_g``); 1.0, the default, is the
        system as given, bit for bit.  A runtime argument of the loop: sweeps do not recompile.
    record_every : keep every k-th step in the returned time series (safety is checked at
        every step regardless).
    backend : ``"numba"`` (compiled) or ``"python"`` (the same loop, interpreted).
    band_factor : width of the reaching band in units of one Euler step's reach.
    stop_on_unsafe, conv_tol : stop early on entering ``D`` or once ``||x|| < conv_tol``.
    max_memory : bytes the time series and the summary may take (default
        :data:`DEFAULT_MAX_MEMORY`, 2 GiB).  A run that would take more records every k-th
        step instead, with a warning and a note in ``Summary.notes`` (:func:`plan_records`);
        a budget too small for the summary is refused.
    step_check : when the verdict is not ``"safe and converged"``, run again at ``dt/2`` (the
        same start, horizon and options, recording only what the summary needs, silently) and
        report it in ``Summary.step_check`` and in the reason: a verdict that changes with the
        step is an artefact of Euler's discretisation, not a property of the closed loop.
        False skips it (a study that runs its own steps).

    Returns
    -------
    Trajectory
        The recorded time series and its :class:`Summary` (``.summary``): the verdict, its
        reason and how it was obtained, the barrier margin over every segment, the reaching
        time, the hypotheses of the paper that fail for this run.

    Raises
    ------
    SSMCError
        For an ``x0`` in the closure of ``D`` or outside the state's dimension, a step or
        horizon that is not positive and finite, a budget too small for the summary, an
        unknown backend, or a loop that reports an impossible step count.

    Notes
    -----
    Safety is judged on the whole Euler polygon, whatever ``record_every`` is.  The Euler
    solution is the polygon through the steps, so a segment whose two steps lie outside ``D``
    can still cross it (a wall thinner than one step): the run then "entered D"
    (``Summary.entered_between_steps``), at the crossing on that segment.  The barrier margin is
    the minimum over every segment, never above the minimum over the steps and below it by at
    most half a step's length.

    It is found in bounded memory.  The signed distance ``sd`` to ``dD`` is 1-Lipschitz, and the
    loop measures the path length between recorded steps, so a stretch of the run between two
    recorded states ``a``, ``b`` with path length ``P`` comes no closer than
    ``(sd(a) + sd(b) - P) / 2``.  Stretches whose bound is below the best margin found so far
    (or below 0: they could cross ``D``) are repeated bit for bit from their first state (the
    loop takes a step offset) at a finer recording, until every step that could hold the
    minimum or a crossing has been looked at; the repeat must reproduce the recorded end state
    (checked).  Each segment that could is then searched by branch and bound
    (:func:`ssmc.metrics.polygon_minimum`, :func:`ssmc.metrics.polygon_entry`) on two
    second-order bounds of the exact distance: ``dist(p, S)^2 - ||p||^2`` is concave along a
    segment, and the feet of its ends bound it from above.  The search keeps about 40 bytes per
    recorded step and one repeated stretch of at most ``FINE + 1`` recorded steps at a time, both
    counted in the memory budget.  A run that failed ends its polygon at its last finite state
    inside the divergence box.  With every step recorded the result is the same number at the
    same time.
    """
    x0_given = x0          # the dt/2 rerun starts from the start as given (a digits study perturbs it anew)
    run = _prepare(manifold, controller, x0, horizon, dt, disturbance=disturbance, record_every=record_every,
                   backend=backend, band_factor=band_factor, conv_tol=conv_tol, check_phi=check_phi,
                   max_memory=max_memory, disturbance_scale=disturbance_scale)
    st, x_end, tvec, rows = _execute(run, stop_on_unsafe)
    v, summary = _summarise(run, controller, st, x_end, tvec, rows[0], rows[-1])
    tr = Trajectory(tvec, *rows[:-1], summary)
    summary.reason = verdict_reason(v, summary, int(st["status"]), x_end, run.radius, tr)
    if step_check and v != verdict.SAFE_CONVERGED:
        # (the step, band_factor, conv_tol and max_memory as validated)
        summary.step_check = _half_step(manifold, controller, x0_given, horizon, run.dt, summary,
                                        dict(disturbance=disturbance, backend=backend, band_factor=run.band_factor,
                                             stop_on_unsafe=stop_on_unsafe, conv_tol=run.conv_tol,
                                             check_phi=check_phi, max_memory=run.max_memory,
                                             disturbance_scale=disturbance_scale))
        half = summary.step_check
        summary.reason += (f"; at dt/2 = {half['dt']:g} s: {half['verdict']}"
                           + (": the verdict depends on the step" if half["verdict"] != summary.verdict else
                              ", the same verdict"))
    summary._hypotheses = lambda: failed_hypotheses(manifold, controller, run.x0, tr)
    return tr


@dataclass
class _Run:
    """One run's inputs, validated, and what its steps need: the grid, the plan, the loop."""

    manifold: SafeManifold
    x0: np.ndarray
    dt: float
    nsteps: int
    dt_last: float
    record_every: int
    nrec: int
    record_note: str | None
    mode: int
    tf: float
    scale: float
    conv_tol: float
    band_factor: float
    max_memory: int
    n: int
    m: int
    mod: object
    loop: tuple
    radius: float
    div_box: object
    div_lo: object
    div_hi: object

    def at(self, k):
        """The time of step ``k``."""
        return step_time(int(k), self.dt, self.nsteps, self.dt_last)


def _prepare(manifold, controller, x0, horizon, dt, *, disturbance, record_every, backend, band_factor, conv_tol,
             check_phi, max_memory, disturbance_scale):
    """Validate a run's inputs, plan its records, load its loop and warn (for :func:`simulate`'s
    caller) about what the run cannot vouch for."""
    if not isinstance(manifold, SafeManifold):
        raise SSMCError(f"manifold: expected a SafeManifold, got {type(manifold).__name__}")
    dt, nsteps, dt_last = validate_step(dt, horizon)
    # the identity unless a digits study perturbs the inputs (ssmc.digits)
    x0 = digits.perturbed(validate_x0(manifold, x0))
    record_every = check_count("record_every", record_every)
    max_memory = check_max_memory(max_memory)
    band_factor = check_number("band_factor", band_factor, positive=True)
    conv_tol = check_number("conv_tol", conv_tol, nonnegative=True)
    scale = check_number("disturbance_scale", disturbance_scale, nonnegative=True) if disturbance else 0.0
    m = manifold.system.m
    sysm = manifold.system
    n = sysm.n
    record_every, nrec, record_note = plan_records(nsteps, record_every, n, m, max_memory)
    args = loop_args(controller, m)
    mode, tf = args.mode, args.tf
    if mode == loop_codes.MODE_ROBUST and check_phi:
        controller.phi.check(manifold, x0, warn=True)
    W0x0 = float(manifold.energy.numeric("W0")(x0))
    if manifold.region.contains(x0) and W0x0 > 0:
        warnings.warn(f"x0 = {x0.tolist()} lies in D0 (W0 = {W0x0:.4g} > 0); Lemma 1 assumes x0 outside D0",
                      SSMCWarning, stacklevel=3)
    if record_note:
        warnings.warn(record_note, SSMCWarning, stacklevel=3)
    mod = codegen.load(manifold, backend)
    radius = verdict.convergence_radius(manifold.region)
    div_box = verdict.divergence_box(manifold.region, x0)
    div_lo, div_hi = verdict.divergence_box(manifold.region, x0, verdict.ESCAPE_FACTOR)
    loop = (mode, args.pa, args.pb, args.pc, tf, args.q, args.gamma, digits.parameter(sysm.eps), digits.parameter(sysm.mu), scale, args.boundary_layer,
            np.asarray(args.filter_params, dtype=float), float(band_factor))
    # the interpreted loop's closed_loop (the same generated code, nothing to compile)
    note = euler_stability(codegen.load(manifold, "python"), loop, x0, dt, n, m)
    if note:
        warnings.warn(note, SSMCWarning, stacklevel=3)
    return _Run(manifold, x0, dt, nsteps, dt_last, record_every, nrec, record_note, mode, tf, scale, conv_tol,
                band_factor, max_memory, n, m, mod, loop, radius, div_box, div_lo, div_hi)


def _execute(run, stop_on_unsafe):
    """Run the compiled loop: ``(statistics by name, last state, recorded times, the record
    arrays kept)``; a loop that reports an impossible run is refused."""
    mod, nsteps, record_every, dt, dt_last = run.mod, run.nsteps, run.record_every, run.dt, run.dt_last
    X, U, UN, S, P, W, Bv, K, Lp = record_arrays(run.nrec, run.n, run.m)
    stats = np.zeros(len(loop_codes.STATS))
    x_end = codegen.call_compiled(mod.run, run.x0, 0, dt, nsteps, dt_last, *run.loop, record_every,
                                  bool(stop_on_unsafe), float(run.conv_tol), run.div_lo, run.div_hi, X, U, UN, S, P,
                                  W, Bv, K, Lp, stats)
    st = dict(zip(loop_codes.STATS, stats.tolist()))
    steps = int(st["steps"])
    code = int(st["status"])
    keep = kept_records(code, steps, record_every)
    if code not in STATUS_NAMES or not 0 <= steps <= nsteps or (code == loop_codes.STATUS_OK and steps != nsteps):
        raise SSMCError(f"simulate: the loop of {getattr(mod, '__file__', mod.__name__)} reported {steps} steps "
                        f"and status {code} for a run of {nsteps} steps; the module is not the one generated "
                        f"for this problem: delete it (or the cache directory {codegen.cache_dir()}) and run again")
    if code in loop_codes.FAILED_STATUSES:
        warnings.warn(f"simulation stopped at t = {step_time(steps, dt, nsteps, dt_last):.6g}: {STATUS_NAMES[code]}",
                      SSMCWarning, stacklevel=3)
    tvec = np.arange(keep, dtype=float)   # (k * record_every) * dt, as before, in one array
    tvec *= record_every
    tvec *= dt
    if keep and (keep - 1) * record_every == nsteps:
        tvec[-1] = step_time(nsteps, dt, nsteps, dt_last)
    rows = [a[:keep] for a in (X, U, UN, S, P, W, Bv, K, Lp)]
    return st, x_end, tvec, rows


def _margin(run, st, x_end, X, Lp):
    """The barrier margin over the whole Euler polygon, where (a fractional step), and the first
    crossing into ``D`` between two steps outside it (:mod:`ssmc.polygon`)."""
    steps, code, record_every = int(st["steps"]), int(st["status"]), run.record_every
    unsafe = run.manifold.energy.cbf.unsafe
    # a crossing between two steps outside D is looked for when no step lies in D (a run with a
    # step in D entered it; its first time in D is that step's)
    first_in = 0 if st["entered"] else steps + 1
    k_end, xe, tail = polygon_end(code, steps, x_end, st["path_since_record"], X, record_every)
    # the states the search refines more than once are remembered in what the budget leaves
    with distance.remembering(unsafe, spare_bytes(run.nrec, run.n, run.m, run.max_memory)):
        return _search(run, unsafe, X, Lp, k_end, xe, tail, first_in)


def _search(run, unsafe, X, Lp, k_end, xe, tail, first_in):
    """:func:`_margin` once the polygon's end is known."""
    record_every = run.record_every
    if record_every == 1:
        # every step recorded (a run that failed: up to its last finite state): the stretches are
        # looked up in the records instead of repeated
        return margin_from_records(unsafe, X, xe, k_end, first_in)

    def segment(k_start, x_start, count, rec):
        """Repeat steps k_start .. k_start + count of this run (bit for bit), recording every rec-th."""
        return repeat_steps(run.mod, run.loop, k_start, x_start, count, rec, run.dt, run.nsteps, run.dt_last,
                            run.div_lo, run.div_hi, run.n, run.m)

    return margin_every_step(unsafe, X, Lp, record_every, k_end, xe, tail, segment, entry_before=first_in)


def _summarise(run, controller, st, x_end, tvec, X, Lp):
    """The verdict (:func:`ssmc.verdict.classify`) and the :class:`Summary` of a run, but its
    reason; warns (for :func:`simulate`'s caller) about a bound of Section II exceeded."""
    dt, nsteps, dt_last, mode = run.dt, run.nsteps, run.dt_last, run.mode
    steps, code = int(st["steps"]), int(st["status"])
    margin, kmin, crossing = _margin(run, st, x_end, X, Lp)
    margin_time = fractional_step_time(kmin, dt, nsteps, dt_last)
    between = crossing is not None
    entered_any = bool(st["entered"]) or between
    first_time = (fractional_step_time(crossing, dt, nsteps, dt_last) if between else
                  (step_time(st["first_unsafe_step"], dt, nsteps, dt_last) if st["entered"] else None))
    last_out = int(st["last_outside_band"])
    filtered = mode >= loop_codes.MODE_CBF_QP
    unit = has_unit_term(mode, loop_args(controller, run.m).filter_params)
    if not unit or code in loop_codes.FAILED_STATUSES:
        reach = None   # no reaching time for a law without the unit term, nor for a run that failed
    elif last_out >= steps:
        reach = None
    else:
        reach = step_time(last_out + 1, dt, nsteps, dt_last)
    final = x_end
    v = verdict.classify(code, entered_any, st["final_norm"], run.radius, verdict.outside(run.div_box, final),
                         st["tail_moved"])
    at = run.at
    bounds = bound_report(st, at) if run.scale else {}
    for key, b in bounds.items():
        if b["excess"] > BOUND_TOL:
            warnings.warn(f"{key}: exceeded along the run by up to {b['excess']:.4g} (at t = {b['t']:.6g} s); "
                          "the paper's bound of Section II fails, so Lemma 1's guarantee does not apply",
                          SSMCWarning, stacklevel=3)
    record_note = run.record_note
    summary = Summary(
        controller=controller.name, entered_unsafe=entered_any, first_unsafe_time=first_time,
        entered_between_steps=between,
        min_barrier_margin=float(margin), min_barrier_margin_time=float(margin_time), reach_time=reach,
        final_norm=float(st["final_norm"]), max_abs_u=float(st["max_abs_u"]), steps=steps, dt=dt,
        status=STATUS_NAMES[code],
        entered_F_time=(at(st["first_F_step"]) if st["first_F_step"] >= 0 else None), final_time=at(steps),
        max_W0_rise_after_tf=(st["max_W0_increase_after_tf"] if np.isfinite(st["max_W0_increase_after_tf"]) else None),
        tf=(run.tf if mode == loop_codes.MODE_ROBUST else None), x0=run.x0.tolist(),
        recorded_every=run.record_every,
        verdict=verdict.VERDICTS[v], converged=(v == verdict.SAFE_CONVERGED), convergence_radius=run.radius,
        final_state=final.tolist(), bounds=bounds, notes=[record_note] if record_note else [],
        g0_along=g0_along(st, at, mode if unit else loop_codes.MODE_NOMINAL, tvec, X),
        safety_filter=_filter_report(controller, st) if filtered else None)
    return v, summary


def _filter_report(controller, st):
    """:attr:`Summary.safety_filter` of a filter's run."""
    active = int(st["filter_active_steps"])
    return {"name": controller.name, "a_tol": controller.a_tol,
            "parameters": controller.used_parameters(),
            "active_steps": active, "min_active_Lg_psi": float(st["min_active_Lg_psi"]) if active else None}


def _half_step(manifold, controller, x0, horizon, dt, summary, kwargs):
    """The run again at ``dt/2`` (silent; it records what its summary needs), for
    :attr:`Summary.step_check`: its step, verdict, reason and first time in ``D``."""
    half = dt / 2
    nsteps = int(math.ceil(float(horizon) / half))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s2 = simulate(manifold, controller, x0, horizon, half, record_every=max(1, nsteps // 2000), step_check=False,
                      **kwargs).summary
    return {"dt": half, "verdict": s2.verdict, "reason": s2.reason, "first_unsafe_time": s2.first_unsafe_time,
            "min_barrier_margin": s2.min_barrier_margin, "same": s2.verdict == summary.verdict}
