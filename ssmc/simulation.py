"""Fixed-step simulation of the closed loop and its safety summary.

The integrator is forward Euler at the paper's step ``dt = 1e-4`` by default.  It is
deterministic (no random numbers, no threads inside a run), so a run reproduces bit for bit.
Every step is checked for entry into the unsafe set ``D``, not only the recorded ones.
"""
from __future__ import annotations

import math
import os
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from . import codegen, digits, metrics, verdict
from .control import loop_args
from .hypotheses import failed_hypotheses
from .manifold import SafeManifold
from .errors import check_count, check_finite_vector, check_number, SSMCError, SSMCWarning

#: The loop's stop reasons (``Summary.status``).
STATUS_NAMES = {codegen.STATUS_OK: "horizon reached", codegen.STATUS_NONFINITE: "nonfinite state",
                codegen.STATUS_SINGULAR: "singular g0", codegen.STATUS_CONVERGED: "converged (early stop)",
                codegen.STATUS_UNSAFE_STOP: "stopped in D", codegen.STATUS_DIVERGED: "escaped (diverged)"}


@dataclass
class Summary:
    """What a run did, and the verdict on it.

    The Euler solution is the polygon through the steps, and safety is judged on all of it
    (see the Notes of :func:`simulate`).

    Attributes
    ----------
    verdict : str
        One of :data:`ssmc.verdict.VERDICTS`: ``"safe and converged"``, ``"safe, not
        converged"``, ``"entered D"``, ``"diverged"``, ``"numerical failure"``.
    reason : str
        Why, in words; it says whether the verdict depends on the step (``step_check``).
    how : str
        How the verdict was obtained (along the run, every step and every segment).
    converged : bool
        The rule of :mod:`ssmc.verdict`: the run ended within ``convergence_radius`` of the
        origin, still approaching it.
    safe : bool
        The paper's meaning (Definition 1): never in ``[D]``; ``not entered_unsafe``.
    status : str
        Why the loop stopped (:data:`STATUS_NAMES`).
    entered_unsafe : bool
        A step lies in ``D`` (checked by the loop at every step), or a segment between two steps
        outside ``D`` crosses it (``entered_between_steps``: a wall thinner than one step,
        searched for when no step lies in ``D``).
    first_unsafe_time : float or None
        The first step inside ``D``, or else the first crossing on such a segment.
    min_barrier_margin, min_barrier_margin_time : float
        The smallest signed distance to ``dD`` (negative inside ``D``) over *every segment* of
        the run, whatever ``record_every`` is, and when; ``margin_over`` says so (``"every
        segment"``) and ``margin_sampled_every`` is 1, for every run.  The polygon of a run that
        failed ends at its last finite state inside the divergence box.
    recorded_every : int
        The spacing of the returned time series.
    reach_time : float or None
        The time from which ``||sigma - phi||`` stays inside the band one Euler step can cross,
        ``band_factor * dt * ||g0|| * k`` (``None`` for the nominal law, or if it never
        settles).
    max_W0_rise_after_tf : float or None
        The largest one-step increase of ``W0`` from ``t_f`` on (Theorem 1 says it decreases).
    bounds : dict
        With the disturbance on, the largest excess along the run of ``||delta||`` over ``rho``,
        of ``||Delta_g||`` over ``eps`` and of ``mu`` over ``lambda_min`` of the symmetric part
        of ``Delta_g`` (Section II; positive: violated), each with its time.
    hypotheses : list of dict
        The paper's hypotheses that fail for this design and start, with their evidence
        (:func:`ssmc.hypotheses.failed_hypotheses`); computed on first access.
    g0_along : dict or None
        Robust and SMC laws, which invert ``g0``: the smallest ``|det g0|`` at the steps with its
        time and state, and the first time ``det g0`` has the other sign than at the start
        (``None`` if never), with the state there; ``None`` for the nominal law.
    step_check : dict or None
        For a run whose verdict is not "safe and converged", the same run at ``dt/2`` (its
        ``dt``, ``verdict``, ``reason``, ``first_unsafe_time``, ``min_barrier_margin`` and
        whether the verdict is the ``same``); ``None`` otherwise.
    notes : list of str
        What the run did differently from what was asked (recording thinned by the memory
        budget).
    """

    controller: str
    entered_unsafe: bool
    first_unsafe_time: float | None
    min_barrier_margin: float
    min_barrier_margin_time: float
    reach_time: float | None
    final_norm: float
    max_abs_u: float
    steps: int
    dt: float
    status: str
    entered_F_time: float | None = None
    max_W0_rise_after_tf: float | None = None
    tf: float | None = None
    x0: list = field(default_factory=list)
    margin_sampled_every: int = 1
    margin_over: str = "every segment"
    entered_between_steps: bool = False
    recorded_every: int = 1
    verdict: str = ""
    reason: str = ""
    converged: bool = False
    convergence_radius: float | None = None
    final_state: list = field(default_factory=list)
    bounds: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    final_time: float | None = None
    g0_along: dict | None = None
    step_check: dict | None = None
    _hypotheses: object = field(default=None, repr=False, compare=False)

    @property
    def hypotheses(self):
        if callable(self._hypotheses):
            self._hypotheses = self._hypotheses()
        return [] if self._hypotheses is None else self._hypotheses

    def as_dict(self):
        d = {k: v for k, v in asdict(self).items() if k != "_hypotheses"}
        d["hypotheses"] = self.hypotheses
        d["how"] = self.how
        return d

    @property
    def how(self):
        """How the verdict was obtained, in words: along the run, at every step and segment."""
        return (f"along the run (dt = {self.dt:g}, {self.steps} steps): every step tested for D in the loop, every "
                f"segment of the Euler polygon between two steps outside D searched for a crossing, the margin over "
                f"{self.margin_over}")

    @property
    def safe(self):
        return not self.entered_unsafe

    def cli_dict(self):
        """The keys the command line's ``--json`` promises."""
        d = self.as_dict()
        keys = ("verdict", "reason", "converged", "entered_unsafe", "first_unsafe_time", "min_barrier_margin",
                "reach_time", "final_norm", "max_abs_u", "steps", "status", "margin_sampled_every", "margin_over",
                "entered_between_steps", "how", "recorded_every", "bounds",
                "hypotheses", "notes", "step_check")
        return {k: d[k] for k in keys}


@dataclass
class Trajectory:
    """The recorded time series of one run (every ``record_every``-th step), and its summary.

    Attributes
    ----------
    t : ndarray, shape (N,)
        The recorded times.
    x : ndarray, shape (N, n)
        The states.
    u, u_nom : ndarray, shape (N, m)
        The applied input and its nominal part ``u_nom``.
    sigma, phi : ndarray, shape (N, m)
        The sliding variable and the planned transient (0 after ``t_f``, and for laws without
        one).
    W0, B : ndarray, shape (N,)
        The energy ``W0`` and the barrier ``B`` along the run.
    gain : ndarray, shape (N,)
        The robust gain ``k(t, x)`` (0 for the nominal law).
    summary : Summary
        The verdict and everything judged over every step and segment, not only the recorded
        ones.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_nom: np.ndarray
    sigma: np.ndarray
    phi: np.ndarray
    W0: np.ndarray
    B: np.ndarray
    gain: np.ndarray
    summary: Summary

    def __len__(self):
        return len(self.t)

    @property
    def norm(self):
        return np.linalg.norm(self.x, axis=1)


#: At most this many Euler steps per run.
MAX_STEPS = 2_000_000_000


def validate_step(dt, horizon):
    """``(dt, nsteps, dt_last)`` for a run that ends exactly at ``horizon``.

    A horizon that is a whole number of steps (to 1e-9 relative) takes ``nsteps`` steps of
    ``dt`` (``dt_last = dt``); otherwise the last of ``nsteps = ceil(horizon / dt)`` steps is
    shortened to ``dt_last = horizon - (nsteps - 1) dt``.  ``dt > horizon`` is refused.
    """
    dt = check_number("dt", dt, positive=True)
    horizon = check_number("horizon", horizon, positive=True)
    if dt > horizon:
        raise SSMCError(f"dt: {dt:g} exceeds the horizon {horizon:g} s; a run needs dt <= horizon")
    r = horizon / dt
    if r > MAX_STEPS:
        raise SSMCError(f"dt: {dt:.4g} gives {r:.3g} steps over {horizon:.4g} s; at most {MAX_STEPS:.0e} "
                        f"(take dt >= {horizon / MAX_STEPS:.3g})")
    n = round(r)
    if n >= 1 and abs(r - n) <= 1e-9 * r:
        return dt, int(n), dt
    n = math.ceil(r)
    dt_last = horizon - (n - 1) * dt
    if not dt_last > 0.0:          # rounding put the horizon on the last whole step after all
        return dt, int(n - 1), dt
    return dt, int(n), dt_last


def step_time(k, dt, nsteps, dt_last):
    """The time of step ``k`` (an int, or an array of steps) of a run of ``nsteps`` steps whose
    last one has length ``dt_last`` (the loop's own formula, so the numbers agree bit for bit)."""
    if np.ndim(k):
        return k * dt if dt_last == dt else np.where(k < nsteps, k * dt, (nsteps - 1) * dt + dt_last)
    if k < nsteps or dt_last == dt:
        return k * dt
    return (nsteps - 1) * dt + dt_last


def fractional_step_time(k, dt, nsteps, dt_last):
    """The time of a point of the Euler polygon given as a fractional step ``k`` (the point
    ``x_j + (k - j)(x_{j+1} - x_j)``, ``j = floor k``): :func:`step_time` at a whole step, else
    interpolated along the step."""
    j = int(math.floor(k))
    t0 = step_time(j, dt, nsteps, dt_last)
    if k == j:
        return float(t0)
    return float(t0 + (k - j) * (step_time(j + 1, dt, nsteps, dt_last) - t0))


#: The default memory budget of one run (bytes): a fixed number, so that what is recorded does
#: not depend on the machine.  See :func:`plan_records`.
DEFAULT_MAX_MEMORY = 2 * 2 ** 30

#: A budget must hold at least this many recorded states (the summary reads the start, the end
#: and the last tenth of the run).
MIN_RECORDS = 20


def record_bytes(n, m):
    """Bytes of one recorded step: the time, the state (``n``), ``u``, ``u_nom``, ``sigma`` and
    ``phi`` (``m`` each), ``W0``, ``B``, the gain and the path length since the last record, as
    float64."""
    return 8 * (n + 4 * m + 5)


def row_bytes(n, m):
    return 8 * (16 * n + 8 * m + 32)


def summary_bytes(n, m, rows):
    """An upper bound of the summary's working memory over ``rows`` recorded steps: the margin
    and the item-4 reading evaluate functions :data:`ssmc.metrics.CHUNK` rows at a time.
    Measured with ``tracemalloc``: about 14 float64 temporaries per row for Example 2 (n = 2)
    and 19 for Example 3 (n = 3); the bound allows ``16 n + 8 m + 32``
    (``tests/test_faults.py`` checks it).  Plus one repeated stretch of the margin search
    (:func:`margin_every_step`): at most ``FINE + 1`` recorded steps."""
    return min(rows, metrics.CHUNK + 1) * row_bytes(n, m) + (FINE + 1) * record_bytes(n, m)


def fmt_bytes(b):
    """``b`` bytes in words: ``'512 B'``, ``'3.2 MiB'``, ``'134 GiB'``."""
    for unit, size in (("EiB", 2 ** 60), ("PiB", 2 ** 50), ("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20),
                       ("KiB", 2 ** 10)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{int(b)} B"


def machine_memory():
    """This machine's physical memory in bytes, or ``None`` where the OS does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def check_max_memory(max_memory, name="max_memory"):
    """``max_memory`` as a whole number of bytes, refused (:class:`SSMCError`) unless it is at
    least 1 and at most this machine's memory (:func:`machine_memory`): a budget the machine
    cannot hold would let an allocation fail instead of the plan that fits."""
    b = check_count(name, max_memory)
    phys = machine_memory()
    if phys is not None and b > phys:
        raise SSMCError(f"{name}: {fmt_bytes(b)} is more than this machine's memory ({fmt_bytes(phys)}); "
                        f"give at most {fmt_bytes(phys)}, or leave the default ({fmt_bytes(DEFAULT_MAX_MEMORY)})")
    return b


def plan_records(nsteps, record_every, n, m, max_memory=DEFAULT_MAX_MEMORY):
    """How often a run of ``nsteps`` steps can record within ``max_memory`` bytes.

    Returns ``(k, rows, note)``: record every ``k``-th step (``k >= record_every``), ``rows``
    recorded states, and ``None`` or, when the budget forced a larger ``k``, one sentence
    saying so.  The estimate is :func:`record_bytes` and :data:`SEARCH_BYTES` per row plus
    :func:`summary_bytes`; the
    interpreter and the compiled code come on top.  Raises :class:`SSMCError` (with the
    numbers) when the budget cannot hold :data:`MIN_RECORDS` rows and the summary.
    """
    per = record_bytes(n, m) + SEARCH_BYTES
    rows = nsteps // record_every + 1
    need = rows * per + summary_bytes(n, m, rows)
    if need <= max_memory:
        return record_every, rows, None
    full = metrics.CHUNK + 1
    w = row_bytes(n, m)                         # per row, up to `full` rows
    fixed = (FINE + 1) * per                    # one repeated stretch of the margin search
    avail = max_memory - fixed
    fit = max(0, avail) // (per + w)
    if fit > full:
        fit = (avail - full * w) // per
    if fit < MIN_RECORDS + 1:       # (then at least MIN_RECORDS rows, whatever the rounding of k)
        least = fixed + (MIN_RECORDS + 1) * (per + w)
        raise SSMCError(f"max_memory: {fmt_bytes(max_memory)} cannot hold this run's summary ({MIN_RECORDS} recorded "
                        f"steps of {per} bytes and {w} bytes of working memory each, and {fmt_bytes(fixed)} for "
                        f"the margin's repeated stretches); give at least {fmt_bytes(least)} ({least} bytes)")
    k = max(record_every, -(-nsteps // (int(fit) - 1)))

    def fits(kk):
        r = nsteps // kk + 1
        return r * per + summary_bytes(n, m, r) <= max_memory
    while k > record_every and fits(k - 1):      # the smallest k that fits (the estimate above is safe)
        k -= 1
    rows = nsteps // k + 1
    note = (f"recording one step in {k:,}: all {nsteps + 1:,} steps would take {fmt_bytes(need)}, over the memory "
            f"budget of {fmt_bytes(max_memory)} (max_memory); entry into D, the verdict and the barrier margin are "
            f"still taken over every step and every segment between them, the item-4 reading along a nominal run "
            "comes from the recorded steps")
    return k, rows, note


def validate_x0(manifold: SafeManifold, x0):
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
    controller : :class:`~ssmc.control.NominalController`, :class:`~ssmc.control.RobustController`
        or :class:`~ssmc.control.UnitSMC`.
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
    x0_given = x0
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
    if mode == codegen.MODE_ROBUST and check_phi:
        controller.phi.check(manifold, x0, warn=True)
    W0x0 = float(manifold.energy.numeric("W0")(x0))
    if manifold.region.contains(x0) and W0x0 > 0:
        warnings.warn(f"x0 = {x0.tolist()} lies in D0 (W0 = {W0x0:.4g} > 0); Lemma 1 assumes x0 outside D0",
                      SSMCWarning, stacklevel=2)
    if record_note:
        warnings.warn(record_note, SSMCWarning, stacklevel=2)
    mod = codegen.load(manifold, backend)
    X, U, UN, S, P, W, Bv, K, Lp = record_arrays(nrec, n, m)
    stats = np.zeros(len(codegen.STATS))
    radius = verdict.convergence_radius(manifold.region)
    div_box = verdict.divergence_box(manifold.region, x0)
    div_lo, div_hi = verdict.divergence_box(manifold.region, x0, verdict.ESCAPE_FACTOR)
    loop = (mode, args.pa, args.pb, args.pc, tf, args.q, args.gamma, digits.parameter(sysm.eps), digits.parameter(sysm.mu), scale, args.boundary_layer,
            float(band_factor))
    # the interpreted loop's closed_loop (the same generated code, nothing to compile)
    note = euler_stability(codegen.load(manifold, "python"), loop, x0, dt, n, m)
    if note:
        warnings.warn(note, SSMCWarning, stacklevel=2)
    x_end = codegen.call_compiled(mod.run, x0, 0, dt, nsteps, dt_last, *loop, record_every, bool(stop_on_unsafe),
                                  float(conv_tol), div_lo, div_hi, X, U, UN, S, P, W, Bv, K, Lp, stats)
    st = dict(zip(codegen.STATS, stats.tolist()))
    steps = int(st["steps"])
    code = int(st["status"])
    keep = kept_records(code, steps, record_every)
    if code not in STATUS_NAMES or not 0 <= steps <= nsteps or (code == codegen.STATUS_OK and steps != nsteps):
        raise SSMCError(f"simulate: the loop of {getattr(mod, '__file__', mod.__name__)} reported {steps} steps "
                        f"and status {code} for a run of {nsteps} steps; the module is not the one generated "
                        f"for this problem: delete it (or the cache directory {codegen.cache_dir()}) and run again")
    status = STATUS_NAMES[code]
    if code in codegen.FAILED_STATUSES:
        warnings.warn(f"simulation stopped at t = {step_time(steps, dt, nsteps, dt_last):.6g}: {status}",
                      SSMCWarning, stacklevel=2)
    tvec = np.arange(keep, dtype=float)   # (k * record_every) * dt, as before, in one array
    tvec *= record_every
    tvec *= dt
    if keep and (keep - 1) * record_every == nsteps:
        tvec[-1] = step_time(nsteps, dt, nsteps, dt_last)
    X, U, UN, S, P, W, Bv, K, Lp = (a[:keep] for a in (X, U, UN, S, P, W, Bv, K, Lp))
    unsafe = manifold.energy.cbf.unsafe
    # a crossing between two steps outside D is looked for when no step lies in D (a run with a
    # step in D entered it; its first time in D is that step's)
    first_in = 0 if st["entered"] else steps + 1
    k_end, xe, tail = polygon_end(code, steps, x_end, st["path_since_record"], X, record_every)
    if record_every == 1:
        # every step recorded (a run that failed: up to its last finite state): the stretches are
        # looked up in the records instead of repeated
        Xp = X if k_end == len(X) - 1 else np.vstack([X, xe[None, :]])
        path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Xp, axis=0), axis=1))])
        A = 1 if len(Xp) <= FINE else FINE // 16

        def recorded(k_start, x_start, count, rec):
            rows = Xp[k_start:k_start + count + 1:rec]
            P_rows = np.diff(path[k_start:k_start + count + 1:rec], prepend=0.0)
            last = k_start + (len(rows) - 1) * rec
            return rows, P_rows, Xp[k_start + count], float(path[k_start + count] - path[last])

        anchors = Xp[::A]
        P_anchor = np.diff(path[::A], prepend=0.0)
        last = (len(anchors) - 1) * A
        margin, kmin, crossing = margin_every_step(unsafe, anchors, P_anchor, A, len(Xp) - 1, Xp[-1],
                                                    float(path[len(Xp) - 1] - path[last]), recorded,
                                                    entry_before=first_in)
    else:
        def segment(k_start, x_start, count, rec):
            """Repeat steps k_start .. k_start + count of this run (bit for bit), recording every rec-th."""
            return repeat_steps(mod, loop, k_start, x_start, count, rec, dt, nsteps, dt_last, div_lo, div_hi, n, m)

        margin, kmin, crossing = margin_every_step(unsafe, X, Lp, record_every, k_end, xe, tail, segment,
                                                    entry_before=first_in)
    margin_time = fractional_step_time(kmin, dt, nsteps, dt_last)
    between = crossing is not None
    entered_any = bool(st["entered"]) or between
    first_time = (fractional_step_time(crossing, dt, nsteps, dt_last) if between else
                  (step_time(st["first_unsafe_step"], dt, nsteps, dt_last) if st["entered"] else None))
    last_out = int(st["last_outside_band"])
    if mode == codegen.MODE_NOMINAL or code in codegen.FAILED_STATUSES:
        reach = None   # no reaching time for the nominal law, nor for a run that failed
    elif last_out >= steps:
        reach = None
    else:
        reach = step_time(last_out + 1, dt, nsteps, dt_last)
    final = x_end
    v = verdict.classify(code, entered_any, st["final_norm"], radius, verdict.outside(div_box, final),
                         st["tail_moved"])
    at = lambda k: step_time(int(k), dt, nsteps, dt_last)   # noqa: E731
    bounds = _bound_report(st, at) if scale else {}
    for key, b in bounds.items():
        if b["excess"] > BOUND_TOL:
            warnings.warn(f"{key}: exceeded along the run by up to {b['excess']:.4g} (at t = {b['t']:.6g} s); "
                          "the paper's bound of Section II fails, so Lemma 1's guarantee does not apply",
                          SSMCWarning, stacklevel=2)
    summary = Summary(
        controller=controller.name, entered_unsafe=entered_any, first_unsafe_time=first_time,
        entered_between_steps=between,
        min_barrier_margin=float(margin), min_barrier_margin_time=float(margin_time), reach_time=reach,
        final_norm=float(st["final_norm"]), max_abs_u=float(st["max_abs_u"]), steps=steps, dt=dt, status=status,
        entered_F_time=(at(st["first_F_step"]) if st["first_F_step"] >= 0 else None), final_time=at(steps),
        max_W0_rise_after_tf=(st["max_W0_increase_after_tf"] if np.isfinite(st["max_W0_increase_after_tf"]) else None),
        tf=(tf if mode == codegen.MODE_ROBUST else None), x0=x0.tolist(),
        recorded_every=record_every,
        verdict=verdict.VERDICTS[v], converged=(v == verdict.SAFE_CONVERGED), convergence_radius=radius,
        final_state=final.tolist(), bounds=bounds, notes=[record_note] if record_note else [],
        g0_along=_g0_along(st, at, mode, tvec, X))
    tr = Trajectory(tvec, X, U, UN, S, P, W, Bv, K, summary)
    summary.reason = _reason(v, summary, code, final, radius, tr)
    if step_check and v != verdict.SAFE_CONVERGED:
        summary.step_check = _half_step(manifold, controller, x0_given, horizon, dt, summary,
                                        dict(disturbance=disturbance, backend=backend, band_factor=band_factor,
                                             stop_on_unsafe=stop_on_unsafe, conv_tol=conv_tol, check_phi=check_phi,
                                             max_memory=max_memory, disturbance_scale=disturbance_scale))
        half = summary.step_check
        summary.reason += (f"; at dt/2 = {half['dt']:g} s: {half['verdict']}"
                           + (": the verdict depends on the step" if half["verdict"] != summary.verdict else
                              ", the same verdict"))
    summary._hypotheses = lambda: failed_hypotheses(manifold, controller, x0, tr)
    return tr



def euler_stability(mod, loop, x0, dt, n, m):
    """A warning (a string, or ``None``) when ``dt`` is beyond Euler's stability at ``x0``.

    The Jacobian ``J`` of the smooth part of the closed loop, ``f + g u_nom`` (the nominal law,
    without the disturbance: the unit control is discontinuous where ``sigma = phi``), is taken
    at ``x0`` by central differences.  A mode with ``Re lambda < 0`` decays in the flow, but Euler
    multiplies it by ``1 + dt lambda`` per step: where ``|1 + dt lambda| > 1`` the steps grow
    instead, and the verdict is the step's, not the closed loop's.  The largest step that keeps
    every stable mode stable is ``min 2 |Re lambda| / |lambda|^2``.  It is an estimate at one
    point, said before the run; :attr:`Summary.step_check` is the run's own evidence."""
    mode, pa, pb, pc, tf, q, gamma, eps, mu, scale, bl, band = loop
    xdot = np.zeros(n)
    work = [np.zeros(m) for _ in range(4)]
    aux = np.zeros(2)

    def field(x):
        st = mod.closed_loop(0.0, np.array(x, dtype=float), 0, pa, pb, pc, tf, q, gamma, eps, mu, 0.0, bl, xdot,
                             *work, aux)
        return xdot.copy() if st == 0 else None

    x0 = np.asarray(x0, dtype=float)
    J = np.zeros((n, n))
    with np.errstate(all="ignore"):
        for j in range(n):
            h = 1e-6 * max(1.0, abs(x0[j]))
            e = np.zeros(n)
            e[j] = h
            fp, fm = field(x0 + e), field(x0 - e)
            if fp is None or fm is None:
                return None
            J[:, j] = (fp - fm) / (2 * h)
        if not np.all(np.isfinite(J)):
            return None
        lam = np.linalg.eigvals(J)
    stable = lam[lam.real < 0]
    if not len(stable):
        return None
    growth = np.abs(1 + dt * stable)
    if not np.any(growth > 1):
        return None
    worst = stable[int(np.argmax(growth))]
    largest = float(np.min(2 * np.abs(stable.real) / np.abs(stable) ** 2))
    return (f"dt = {dt:g} is beyond Euler's stability at x0 = {x0.tolist()}: the closed loop's Jacobian there (the "
            f"nominal law, no disturbance) has the stable eigenvalue {worst:.4g}, and |1 + dt lambda| = "
            f"{float(np.max(growth)):.3g} > 1, so the Euler steps grow where the flow decays; dt < {largest:.3g} "
            "keeps every stable mode there stable")


def record_arrays(rows, n, m):
    """The loop's record arrays for ``rows`` recorded steps, in the order ``run`` takes them: the
    state (n), ``u``, ``u_nom``, ``sigma``, ``phi`` (m each), ``W0``, ``B``, the gain and the path
    length since the previous record."""
    return [np.zeros((rows, n))] + [np.zeros((rows, m)) for _ in range(4)] + [np.zeros(rows) for _ in range(4)]


def kept_records(code, steps, rec):
    """How many recorded states a run of ``steps`` steps with loop status ``code``, recorded
    every ``rec``-th step, keeps: those up to its last step, or, for a run that failed, up to the
    step before (its last state is not a state of the run)."""
    return max(1, (steps - 1) // rec + 1) if code in codegen.FAILED_STATUSES else steps // rec + 1


def polygon_end(code, steps, x_end, path_tail, X, rec):
    """Where the Euler polygon of a run ends, as ``(step, state, path since the last record)``:
    at its last state ``x_end``, unless that is not finite or escaped the divergence box (the
    escaping step is not followed); then at its last recorded state, ``X[-1]`` (``X`` recorded
    every ``rec``-th step)."""
    if np.all(np.isfinite(x_end)) and code != codegen.STATUS_DIVERGED:
        return steps, np.asarray(x_end, dtype=float), float(path_tail)
    return (len(X) - 1) * rec, X[-1], 0.0


def repeat_steps(mod, loop, k_start, x_start, count, rec, dt, nsteps, dt_last, div_lo, div_hi, n, m):
    """Repeat steps ``k_start .. k_start + count`` of a run of the generated module ``mod`` with the
    loop arguments ``loop`` (bit for bit: the loop is deterministic), recording every ``rec``-th;
    returns the recorded states, their path lengths, the last state and the path after the last
    record.  A repeat that ends where its run failed records up to the step before."""
    rows = count // rec + 1
    arrays = record_arrays(rows, n, m)
    st2 = np.zeros(len(codegen.STATS))
    last = dt_last if k_start + count == nsteps else dt
    xe = mod.run(np.array(x_start), k_start, dt, count, last, *loop, rec, False, 0.0, div_lo, div_hi, *arrays, st2)
    rows = min(rows, kept_records(int(st2[codegen.STATS.index("status")]), int(st2[codegen.STATS.index("steps")]), rec))
    return arrays[0][:rows], arrays[-1][:rows], xe, float(st2[codegen.STATS.index("path_since_record")])


#: A stretch of a run that could hold the minimum is repeated recording every step if it has
#: at most ``FINE`` steps, else split into ``SPLIT`` recorded pieces (and those refined again).
FINE, SPLIT = 4096, 64

#: Segments between two steps are searched this many at a time (their pieces are the working
#: memory of :func:`ssmc.metrics.polygon_minimum`).
_SEGMENTS = 256


def margin_every_step(unsafe, X, L, rec, steps, x_end, path_tail, segment, *, margin=True, entry_before=None,
                       sd=None):
    """The smallest barrier margin over the Euler polygon of a run recorded every ``rec``-th
    step (every segment between two steps, not only the steps), and the first point where the
    polygon enters ``D`` between two steps outside it.

    Returns ``(value, k, entry)``: the margin and where it occurs as a fractional step ``k``
    (the point ``x_k + (k - floor k)(x_{k+1} - x_k)``; ``nan`` and ``None`` when ``margin`` is
    false), and the first crossing into ``D`` on a segment whose two steps lie outside it, as a
    fractional step before ``entry_before`` (the first step inside ``D``, if any), or ``None``.
    ``sd``: the sampled signed distances of the rows of ``X``, when the caller has them.

    The signed distance to ``dD`` is 1-Lipschitz, so along a stretch of the run between two
    known states ``a`` and ``b`` whose path has length ``P`` (``L``, measured by the loop at
    every step) no state is closer than ``(sd(a) + sd(b) - P) / 2``.  Stretches whose bound is
    below the smallest exact margin found so far (or below 0 before ``entry_before``: they could
    cross ``D``), with the slack of :func:`ssmc.metrics.sample_gap` for the sampled distances,
    are repeated bit for bit by ``segment`` (the same loop from the stretch's first state) at a
    finer recording, until every step of the stretches that remain is recorded.  The states of
    every level are measured exactly by :func:`ssmc.metrics.min_margin` (not only the one
    nearest the samples, which need not be the nearest to ``dD``), and the segments between two
    consecutive steps that could hold a smaller value, or a crossing, by
    :func:`ssmc.metrics.polygon_minimum` and :func:`ssmc.metrics.polygon_entry`; the smallest
    exact value is kept (the earliest on a tie).
    The repeat of each stretch must end at the state the run recorded there (checked).  The
    search keeps about 40 bytes per recorded step (:data:`SEARCH_BYTES`) and one repeat of at
    most ``FINE + 1`` recorded steps at a time.
    """
    x_end = np.asarray(x_end, dtype=float)
    ks = np.arange(len(X), dtype=np.int64) * rec
    sd = metrics.signed_distances(unsafe, X) if sd is None else np.asarray(sd, dtype=float)
    P = np.asarray(L[1:], dtype=float)
    if ks[-1] != steps:                     # the final state, after the last record
        ks = np.append(ks, steps)
        sd = np.append(sd, metrics.signed_distances(unsafe, x_end[None, :]))
        P = np.append(P, path_tail)
    slack = 2 * metrics.sample_gap(unsafe) + 1e-9
    top = lambda j: X[j] if j < len(X) else x_end   # noqa: E731
    # best: the smallest exact (refined) margin so far, where (a fractional step) and the state.
    # The bounds below come from sampled distances, which exceed the exact ones by sample_gap at
    # most: slack
    best = [-np.inf, None]
    if margin:
        v, i = metrics.min_margin(unsafe, X)
        best = [float(v), float(ks[i])]
        if len(ks) > len(X):
            v = metrics.min_margin(unsafe, x_end[None, :])[0]
            if v < best[0]:
                best = [float(v), float(ks[-1])]
    entry = [None, steps + 1 if entry_before is None else int(entry_before)]   # the crossing, the limit

    def wanted(low, ka):
        return (margin and low < best[0] + slack) | ((low < slack) & (ka < entry[1]))

    def segments(kk, xx, ssd):
        """The single steps among the stretches of one level: their segments."""
        one = np.flatnonzero(np.diff(kk) == 1)
        if not len(one):
            return
        a, b = xx[one], xx[one + 1]
        # lower bounds from the sampled distances (Lipschitz and concavity, ssmc.metrics)
        lower = metrics.margin_bounds(unsafe, ssd)[0]
        low, _ = metrics.piece_bounds(a, b, lower[one], lower[one + 1])
        c_min = (low < best[0]) if margin else np.zeros(len(one), dtype=bool)
        c_in = (low <= 0) & (kk[one] < entry[1]) & (ssd[one] > 0) & (ssd[one + 1] > 0)
        c_all = np.flatnonzero(c_min | c_in)
        # in chunks of _SEGMENTS (a bounded working memory), the most promising first
        c_all = c_all[np.argsort(low[c_all], kind="stable")]
        for lo in range(0, len(c_all), _SEGMENTS):
            c = np.sort(c_all[lo:lo + _SEGMENTS])
            keep = (c_in[c] & (kk[one[c]] < entry[1])) | (c_min[c] & (low[c] < best[0]))
            c = c[keep]
            if not len(c):
                continue
            # the exact values at the segments' ends, once per step
            ends, where = np.unique(np.concatenate([one[c], one[c] + 1]), return_inverse=True)
            v_end, f_end = metrics.exact_signed(unsafe, xx[ends])
            vA, vB = v_end[where[:len(c)]], v_end[where[len(c):]]
            fA, fB = f_end[where[:len(c)]], f_end[where[len(c):]]
            e = np.flatnonzero(c_in[c] & (kk[one[c]] < entry[1]))
            if len(e):
                hit = metrics.polygon_entry(unsafe, a[c[e]], b[c[e]], vA[e], vB[e], fA[e], fB[e])
                if hit is not None:
                    k = float(kk[one[c[e[hit[0]]]]]) + hit[1]
                    if entry[0] is None or k < entry[0]:
                        entry[0] = k
                        entry[1] = int(kk[one[c[e[hit[0]]]]])
            mm = np.flatnonzero(c_min[c])
            if margin and len(mm):
                found = metrics.polygon_minimum(unsafe, a[c[mm]], b[c[mm]], vA[mm], vB[mm], fA[mm], fB[mm], best[0])
                if found is not None:
                    best[:] = [found[0], float(kk[one[c[mm[found[1]]]]]) + found[2]]

    def refine(ks, state, sd, P):
        lb = (sd[:-1] + sd[1:] - P) / 2
        cand = np.flatnonzero(wanted(lb, ks[:-1]) & (np.diff(ks) > 1))
        runs, c = [], 0
        while c < len(cand):                # runs of at most SPLIT consecutive stretches
            a = e = int(cand[c])
            c += 1
            while c < len(cand) and cand[c] == e + 1 and e + 1 - a < SPLIT:
                e = int(cand[c])
                c += 1
            runs.append((float(lb[a:e + 1].min()), a, e))
        for low, a, e in sorted(runs):      # the most promising first: the best falls sooner
            if not wanted(low, int(ks[a])):
                continue
            ka, kb = int(ks[a]), int(ks[e + 1])
            count = kb - ka
            # at most FINE + 1 rows per repeat (the memory budget counts one), and finer at every
            # level (a run of at most SPLIT stretches of s steps has count <= SPLIT s, so
            # r <= ceil(s / SPLIT) < s): it ends
            r = max(1, -(-count // FINE))
            xb = state(e + 1)
            Xs, Ls, xe, tail = segment(ka, state(a), count, r)
            if not np.array_equal(xe, xb):
                raise SSMCError(f"simulate: repeating steps {ka}..{kb} did not reproduce the recorded state "
                                f"({xe.tolist()} != {np.asarray(xb).tolist()}); the loop is not deterministic here")
            sub_k = ka + r * np.arange(len(Xs), dtype=np.int64)
            sub_x, sub_p = Xs, np.asarray(Ls[1:], dtype=float)
            if sub_k[-1] != kb:
                sub_k = np.append(sub_k, kb)
                sub_x = np.vstack([Xs, xb])
                sub_p = np.append(sub_p, tail)
            ssd = metrics.signed_distances(unsafe, sub_x)
            if margin:
                near = np.flatnonzero(metrics.margin_bounds(unsafe, ssd)[0] <= best[0])   # could be below best
                if len(near):
                    v, q = metrics.min_margin(unsafe, sub_x[near])
                    q = int(near[q])
                    if v < best[0] or (v == best[0] and sub_k[q] < best[1]):
                        best[:] = [float(v), float(sub_k[q])]
            segments(sub_k, sub_x, ssd)
            if r > 1:
                refine(sub_k, lambda j, sx=sub_x: sx[j], ssd, sub_p)

    if rec == 1:
        segments(ks, np.vstack([X, x_end[None, :]]) if len(ks) > len(X) else X, sd)
    refine(ks, top, sd, P)
    return (best[0] if margin else np.nan), (best[1] if margin else None), entry[0]


#: Bytes per recorded step of the margin search (:func:`margin_every_step`): the signed
#: distance, the step index, the path length and the bound of each stretch, and a flag.
SEARCH_BYTES = 40

_BOUNDS = (("||delta|| <= rho", "max_delta_excess", "delta_excess_step"),
           ("||Delta_g|| <= eps", "max_Delta_g_excess", "Delta_g_excess_step"),
           ("lambda_min(sym Delta_g) >= mu", "max_mu_excess", "mu_excess_step"))


#: A bound of Section II counts as exceeded along a run when its excess is above this: a bound
#: that holds with equality (``||Delta_g|| = eps`` where ``|cos x3| = 1``) may come out 1e-16
#: over in floating point; ``check_bounds`` allows the same.
BOUND_TOL = 1e-12


#: ``|det g0|`` below this fraction of its value at the start counts as singular along a run
#: (``g0 = 0`` touched without a change of sign; the unit control's gain grows as its inverse).
NEAR_SINGULAR = 1e-9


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


def _g0_along(st, at, mode, tvec, X):
    """What the loop recorded of ``det g0`` along the run (see :class:`Summary`); the state at a
    step is the recorded one nearest in time."""
    if mode == codegen.MODE_NOMINAL or not st["min_abs_det_g0_step"] >= 0:
        return None

    def state(k):
        t_k = float(at(k))
        return t_k, X[int(np.argmin(np.abs(tvec - t_k)))].tolist()
    t_min, x_min = state(st["min_abs_det_g0_step"])
    out = {"min_abs_det": float(st["min_abs_det_g0"]), "t_min": t_min, "x_min": x_min,
           "abs_det_start": float(st["abs_det_g0_start"]), "sign_change_time": None, "x_sign_change": None}
    # nearly singular: |det g0| fell below NEAR_SINGULAR times its value at the start
    out["near_singular"] = bool(out["min_abs_det"] <= NEAR_SINGULAR * out["abs_det_start"])
    if st["det_g0_sign_change_step"] >= 0:
        out["sign_change_time"], out["x_sign_change"] = state(st["det_g0_sign_change_step"])
    return out


def _bound_report(st, at):
    out = {}
    for name, key, step in _BOUNDS:
        if st[step] >= 0:
            out[name] = {"excess": float(st[key]), "t": float(at(st[step]))}
    return out


def _fmt_x(x):
    return "(" + ", ".join(f"{v:.4g}" for v in x) + ")"


def _reason(v, s, code, final, radius, tr):
    """The verdict in words."""
    if v == verdict.ENTERED_D:
        if s.entered_between_steps:
            return (f"entered D between two steps outside it (a segment of the Euler polygon crosses D) at "
                    f"t = {s.first_unsafe_time:.6g} s (deepest: {-s.min_barrier_margin:.4g} inside dD)")
        return f"entered D at t = {s.first_unsafe_time:.6g} s (deepest: {-s.min_barrier_margin:.4g} inside dD)"
    if v == verdict.NUMERICAL_FAILURE:
        what = "the state became non-finite" if code == codegen.STATUS_NONFINITE else \
            "g0 became singular (the unit control needs its inverse)"
        return f"{what} at t = {s.final_time:.6g} s, near x = {_fmt_x(tr.x[-1])}"
    if v == verdict.DIVERGED:
        if code == codegen.STATUS_DIVERGED:
            return (f"the state escaped ({verdict.ESCAPE_FACTOR:g} times the box around X, x0 and 0) at "
                    f"t = {s.final_time:.6g} s, ||x|| = {s.final_norm:.4g}")
        return (f"the run ended outside the divergence box ({verdict.DIVERGENCE_FACTOR:g} times the box around "
                f"X, x0 and 0) at t = {s.final_time:.6g} s, ||x|| = {s.final_norm:.4g}")
    where = f"||x|| = {s.final_norm:.4g} at t = {s.final_time:.6g} s"
    if v == verdict.SAFE_CONVERGED:
        return f"stayed out of [D] and ended within the convergence radius {radius:.4g} of the origin ({where})"
    n = len(tr.t)
    tail = tr.x[n - max(2, n // 10):]
    moved = max(float(np.max(np.linalg.norm(tail[lo:lo + metrics.CHUNK] - tail[-1], axis=1)))
                for lo in range(0, len(tail), metrics.CHUNK))
    span = float(tr.t[-1] - tr.t[n - max(2, n // 10)])
    if s.final_norm <= radius:      # within the radius, but at rest away from the origin (ssmc.verdict)
        return (f"stayed out of [D] and came to rest at x = {_fmt_x(final)} ({where}): within the convergence "
                f"radius {radius:.4g} but not at the origin; it moved by only {moved:.3g} over its last {span:.3g} s, "
                "a zero of the closed-loop field away from 0 (a stall is never converged)")
    stall = (f"; it moved by only {moved:.3g} over its last {span:.3g} s: stalled at x = {_fmt_x(final)}"
             if moved < 0.1 * radius else f"; still moving at x = {_fmt_x(final)}")
    return (f"stayed out of [D] but did not reach the convergence radius {radius:.4g} of the origin "
            f"({where}){stall}")
