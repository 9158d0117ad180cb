"""Continuous-time views of the closed loop: the vector field and its variable-step runs, and the index of the reference solutions.

The Euler loop of :mod:`ssmc.simulation` is one discretisation of a discontinuous closed loop.
This module gives the others, all from the same generated module (:mod:`ssmc.codegen`) or the
same sympy expressions; it holds the first, and the others have their own homes:

* :class:`ClosedLoop` / :func:`closed_loop_rhs` -- the closed-loop vector field ``x' = F(t, x)``
  of the generated loop (its ``closed_loop`` function: one Euler step of ``run`` is
  ``x + dt F(t, x)``), for ``scipy.integrate`` solvers; :func:`variable_step_run` steps such a
  solver under an evaluation budget.
* :func:`sliding_reference` (:mod:`ssmc.sliding`) -- the ideal sliding motion
  ``sigma(t) = phi(t)`` (equivalent control, Theorem 1's proof), the continuous-time solution
  the robust Euler runs approximate when P.2 holds.
* :func:`nominal_fields` (:mod:`ssmc.nominal_law`) -- ``a = grad W0 . f``, ``b = grad W0 . g``
  and the Sontag-like ``u_nom`` (Section IV, eq. (12)) at points;
  :func:`nominal_regularized` -- the nominal loop with ``u_nom`` regularised near ``b = 0``.
* :func:`nominal_filippov` (:mod:`ssmc.filippov`) -- the Filippov solution of the nominal loop
  of a single-input problem, which slides on ``{b = 0, a > 0}`` where ``u_nom`` is unbounded.

The Sontag-like law is written once, as :func:`ssmc.loop_template.sontag_numerator`; the
generated loop and every function here call it.
"""
from __future__ import annotations

import numpy as np

from . import codegen, digits, loop_codes
from .control import loop_args
from .manifold import SafeManifold
from .errors import check_finite_vector, SSMCError

#: The vector field and its runs.
__all__ = ["ClosedLoop", "closed_loop_rhs", "variable_step_run"]


# --------------------------------------------------------------------------- the vector field
class ClosedLoop:
    """``x' = F(t, x)`` of the generated Euler loop, as a Python callable.

    Calls the generated, compiled ``closed_loop`` of :func:`ssmc.codegen.load`: the same
    arithmetic as one step of ``run`` (the Sontag-like ``u_nom``, ``g0 = (d sigma/dx) g``,
    ``phi`` and ``phi'`` (zero from ``t_f`` on, always zero for
    :class:`~ssmc.control.UnitSMC`), ``s = g0^T (sigma - phi)``, the gain of Lemma 1 and
    ``u = u_nom - k s / max(||s||, bl)``), so ``x + dt F(t, x)`` is the loop's Euler step.

    ``nfev`` counts the calls (the work a variable-step solver does).

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    controller : NominalController, RobustController, UnitSMC or SafetyFilter
        The law.
    disturbance : bool, optional
        Apply ``delta`` and ``Delta_g`` (default True).

    Attributes
    ----------
    nfev : int
        The calls of :meth:`xdot` (and of the callable itself) so far.

    Raises
    ------
    SSMCError
        When ``manifold`` is not a :class:`~ssmc.manifold.SafeManifold`, or the controller is
        refused (:func:`ssmc.control.loop_args`).
    """

    def __init__(self, manifold, controller, disturbance=True):
        if not isinstance(manifold, SafeManifold):
            raise SSMCError(f"manifold: expected a SafeManifold, got {type(manifold).__name__}")
        sys_ = manifold.system
        self.manifold = manifold
        self.controller = controller
        self.n, self.m = sys_.n, sys_.m
        self.args = loop_args(controller, self.m)
        self.disturbance = bool(disturbance)
        self._mod = codegen.load(manifold, "numba")
        self._eps, self._mu = digits.parameter(sys_.eps), digits.parameter(sys_.mu)
        self._fp = np.asarray(self.args.filter_params, dtype=float)
        self._out = [np.zeros(self.n)] + [np.zeros(self.m) for _ in range(4)] + [np.zeros(2)]
        self.nfev = 0

    def evaluate(self, t, x):
        """Everything the loop computes at ``(t, x)``: a dict with ``xdot``, ``u``, ``u_nom``,
        ``sigma``, ``phi``, ``gain`` and ``err = ||sigma - phi||``.

        Parameters
        ----------
        t : float
            The time.
        x : array_like
            The state.

        Returns
        -------
        dict
            ``xdot`` (length n), ``u``, ``u_nom``, ``sigma``, ``phi`` (length m), ``gain`` and
            ``err`` (floats).  It does not count in :attr:`nfev`.

        Raises
        ------
        SSMCError
            Where ``g0`` is singular, or a safety filter is infeasible.
        """
        a = self.args
        x = np.ascontiguousarray(x, dtype=float)
        xdot, u, un, sigma, phi, aux = (np.zeros_like(v) for v in self._out)
        rc = self._mod.closed_loop(float(t), x, a.mode, a.pa, a.pb, a.pc, a.tf, a.q, a.gamma, self._eps, self._mu,
                                   1.0 if self.disturbance else 0.0, a.boundary_layer, self._fp, xdot, u, un, sigma, phi, aux)
        if rc == loop_codes.STATUS_SINGULAR:
            raise SSMCError(f"g0 is singular at t = {float(t)}, x = {x.tolist()}")
        if rc == loop_codes.STATUS_INFEASIBLE:
            raise SSMCError(f"the safety filter is infeasible at t = {float(t)}, x = {x.tolist()}: its constraint is "
                            f"active with ||L_g psi|| at most its tolerance")
        return {"xdot": xdot, "u": u, "u_nom": un, "sigma": sigma, "phi": phi, "gain": float(aux[0]),
                "err": float(aux[1])}

    def xdot(self, t, x, out=None):
        """``F(t, x)`` written into ``out`` (a float array of length ``n``, allocated if
        ``None``) and returned: the same compiled call as :meth:`evaluate` without its other
        outputs, for loops that call the field many times.  Raises ``SSMCError`` where ``g0``
        is singular.  ``x`` must be a contiguous float array.

        Parameters
        ----------
        t : float
            The time.
        x : numpy.ndarray
            The state, a contiguous float array of length ``n``.
        out : numpy.ndarray, optional
            Where to write ``F(t, x)``.

        Returns
        -------
        numpy.ndarray
            ``out``.

        Raises
        ------
        SSMCError
            Where ``g0`` is singular, or a safety filter is infeasible.
        """
        a = self.args
        out = np.zeros(self.n) if out is None else out
        _, u, un, sigma, phi, aux = self._out
        rc = self._mod.closed_loop(float(t), x, a.mode, a.pa, a.pb, a.pc, a.tf, a.q, a.gamma, self._eps, self._mu,
                                   1.0 if self.disturbance else 0.0, a.boundary_layer, self._fp, out, u, un, sigma, phi, aux)
        if rc == loop_codes.STATUS_SINGULAR:
            raise SSMCError(f"g0 is singular at t = {float(t)}, x = {np.asarray(x).tolist()}")
        if rc == loop_codes.STATUS_INFEASIBLE:
            raise SSMCError(f"the safety filter is infeasible at t = {float(t)}, x = {np.asarray(x).tolist()}: its "
                            f"constraint is active with ||L_g psi|| at most its tolerance")
        self.nfev += 1
        return out

    def __call__(self, t, x):
        return self.xdot(t, np.ascontiguousarray(x, dtype=float))


def closed_loop_rhs(manifold, controller, disturbance=True):
    """The closed-loop vector field ``f(t, x)`` of :func:`~ssmc.simulation.simulate`.

    Parameters
    ----------
    manifold : SafeManifold
        The design.
    controller : NominalController, RobustController, UnitSMC or SafetyFilter
        The law.
    disturbance : bool, optional
        Apply ``delta`` and ``Delta_g`` (default True).

    Returns
    -------
    ClosedLoop
        A callable ``f(t, x)``, the loop's step as a vector field (the generated, compiled
        ``closed_loop``); pass it to ``scipy.integrate.solve_ivp``.
    """
    return ClosedLoop(manifold, controller, disturbance)


_SOLVERS = {"RK45": "RK45", "LSODA": "LSODA", "DOP853": "DOP853", "Radau": "Radau", "BDF": "BDF", "RK23": "RK23"}


def variable_step_run(manifold, controller, x0, horizon, method="RK45", *, rtol=1e-3, atol=None,
                      budget=150_000, reference=None, disturbance=True):
    """Integrate the closed loop (:func:`closed_loop_rhs`) with a ``scipy.integrate`` solver.

    The solver is stepped by hand so that it can be stopped after ``budget`` right-hand-side
    evaluations; the result says how far it got.

    Parameters
    ----------
    manifold, controller
        As for :func:`closed_loop_rhs`.
    x0 : array_like
        The start.
    horizon : float
        The final time.
    method : {"RK45", "LSODA", "DOP853", "Radau", "BDF", "RK23"}, optional
        The ``scipy.integrate`` solver (default ``"RK45"``).
    rtol, atol : float, optional
        The solver's tolerances (``atol`` defaults to ``rtol * 1e-3``).
    budget : int, optional
        Right-hand-side evaluations before the solver is stopped (default 150 000).
    reference : dict, optional
        A :func:`sliding_reference` to measure the state error against.
    disturbance : bool, optional
        Apply ``delta`` and ``Delta_g`` (default True).

    Returns
    -------
    dict
        The accepted times and states, the step sizes, the evaluation count, ``status``
        (``"finished"``, ``"budget"`` or the solver's failure message) and, with a
        ``reference``, the largest state error over the accepted points.

    Raises
    ------
    SSMCError
        For an unknown ``method``, an ``x0`` that is not n finite numbers, a controller that is
        refused, or a point where ``g0`` is singular.
    """
    from scipy import integrate

    if method not in _SOLVERS:
        raise SSMCError(f"method: expected one of {', '.join(_SOLVERS)}, got {method!r}")
    atol = rtol * 1e-3 if atol is None else atol
    rhs = closed_loop_rhs(manifold, controller, disturbance)
    x0 = digits.perturbed(check_finite_vector(x0, manifold.system.n, "x0"))   # (ssmc.digits)
    cls = getattr(integrate, _SOLVERS[method])
    solver = cls(rhs, 0.0, np.asarray(x0, dtype=float), float(horizon), rtol=rtol, atol=atol)
    ts, xs, counts = [0.0], [np.asarray(x0, dtype=float)], [0]
    status = "finished"
    while solver.status == "running":
        if rhs.nfev >= budget:
            status = "budget"
            break
        msg = solver.step()
        if solver.status == "failed":
            status = f"failed: {msg}"
            break
        ts.append(float(solver.t))
        xs.append(np.array(solver.y))
        counts.append(rhs.nfev)
    t = np.array(ts)
    x = np.array(xs)
    err = np.array([rhs.evaluate(tk, xk)["err"] for tk, xk in zip(t, x)])
    out = {"method": method, "rtol": rtol, "atol": atol, "status": status, "t_end": float(t[-1]),
           "nfev": int(rhs.nfev), "nfev_cum": np.array(counts), "steps": len(t) - 1, "t": t, "x": x, "h": np.diff(t), "err": err,
           "safe": not bool(np.any(manifold.energy.cbf.unsafe.contains(x)))}
    out["h_min"] = float(out["h"].min()) if len(t) > 1 else None
    out["h_median"] = float(np.median(out["h"])) if len(t) > 1 else None
    if reference is not None:
        out["state_err"] = float(np.linalg.norm(x - reference(t), axis=1).max())
    return out
