"""The Euler steps of a run: the step grid that ends exactly at the horizon, the time of a step, and Euler's stability at the start.

A run of :func:`ssmc.simulation.simulate` (and of :mod:`ssmc.batch`) takes ``nsteps`` steps of
``dt``, the last one shortened to end at the horizon (:func:`validate_step`); the times of its
steps are the loop's own formula (:func:`step_time`), so the numbers agree bit for bit.
"""
from __future__ import annotations

import math

import numpy as np

from . import loop_codes
from .errors import check_number, SSMCError

#: At most this many Euler steps per run.
MAX_STEPS = 2_000_000_000


def validate_step(dt, horizon):
    """``(dt, nsteps, dt_last)`` for a run that ends exactly at ``horizon``.

    A horizon that is a whole number of steps (to 1e-9 relative) takes ``nsteps`` steps of
    ``dt`` (``dt_last = dt``); otherwise the last of ``nsteps = ceil(horizon / dt)`` steps is
    shortened to ``dt_last = horizon - (nsteps - 1) dt``.  ``dt > horizon`` is refused.

    Parameters
    ----------
    dt : float
        The Euler step, finite and ``> 0``.
    horizon : float
        The final time, finite and ``> 0``.

    Returns
    -------
    dt : float
    nsteps : int
    dt_last : float
        The length of the last step.

    Raises
    ------
    SSMCError
        When ``dt`` or ``horizon`` is not a finite positive number, ``dt > horizon``, or the run
        would take more than :data:`MAX_STEPS` steps.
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
    last one has length ``dt_last`` (the loop's own formula, so the numbers agree bit for bit).

    Parameters
    ----------
    k : int or numpy.ndarray of int
        The step(s).
    dt : float
        The step length.
    nsteps : int
        The run's number of steps.
    dt_last : float
        The length of its last step.

    Returns
    -------
    float or numpy.ndarray
        ``k dt``, or ``(nsteps - 1) dt + dt_last`` for ``k >= nsteps`` when the last step is short.
    """
    if np.ndim(k):
        return k * dt if dt_last == dt else np.where(k < nsteps, k * dt, (nsteps - 1) * dt + dt_last)
    if k < nsteps or dt_last == dt:
        return k * dt
    return (nsteps - 1) * dt + dt_last


def fractional_step_time(k, dt, nsteps, dt_last):
    """The time of a point of the Euler polygon given as a fractional step ``k`` (the point
    ``x_j + (k - j)(x_{j+1} - x_j)``, ``j = floor k``): :func:`step_time` at a whole step, else
    interpolated along the step.

    Parameters
    ----------
    k : float
        The fractional step.
    dt, nsteps, dt_last
        As for :func:`step_time`.

    Returns
    -------
    float
    """
    j = int(math.floor(k))
    t0 = step_time(j, dt, nsteps, dt_last)
    if k == j:
        return float(t0)
    return float(t0 + (k - j) * (step_time(j + 1, dt, nsteps, dt_last) - t0))


def euler_stability(mod, loop, x0, dt, n, m):
    """A warning (a string, or ``None``) when ``dt`` is beyond Euler's stability at ``x0``.

    The Jacobian ``J`` of the smooth part of the closed loop, ``f + g u_nom`` (the nominal law,
    without the disturbance: the unit control is discontinuous where ``sigma = phi``), is taken
    at ``x0`` by central differences.  A mode with ``Re lambda < 0`` decays in the flow, but Euler
    multiplies it by ``1 + dt lambda`` per step: where ``|1 + dt lambda| > 1`` the steps grow
    instead, and the verdict is the step's, not the closed loop's.  The largest step that keeps
    every stable mode stable is ``min 2 |Re lambda| / |lambda|^2``.  It is an estimate at one
    point, said before the run; :attr:`Summary.step_check` is the run's own evidence.

    Parameters
    ----------
    mod : module
        The generated module (its ``closed_loop``).
    loop : tuple
        The loop's arguments: ``mode, pa, pb, pc, tf, q, gamma, eps, mu, scale, bl, band``.
    x0 : array_like
        The start.
    dt : float
        The Euler step.
    n, m : int
        The system's states and inputs.

    Returns
    -------
    str or None
        The warning, or ``None`` when every stable mode stays stable, or the Jacobian cannot be
        taken (a singular ``g0`` or a value that is not finite near ``x0``).
    """
    mode, pa, pb, pc, tf, q, gamma, eps, mu, scale, bl, fparams, band = loop
    xdot = np.zeros(n)
    work = [np.zeros(m) for _ in range(4)]
    aux = np.zeros(2)

    # the nominal law's field (the unit control is not differentiable); a safety filter's nominal
    # law is its own CLF law, filtered
    nominal = mode if mode >= loop_codes.MODE_CBF_QP else loop_codes.MODE_NOMINAL

    def field(x):
        st = mod.closed_loop(0.0, np.array(x, dtype=float), nominal, pa, pb, pc, tf, q, gamma, eps, mu, 0.0, bl, fparams, xdot,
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

