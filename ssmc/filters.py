"""Safety filters, the mainstream alternative to safe SMC: CBF-QP, robust CBF, ISSf-CBF and tunable ISSf-CBF.

A safety filter keeps a nominal input ``u0`` unless it would violate one barrier condition, and
otherwise takes the nearest input that satisfies it,

    u* = argmin ||u - u0||^2   subject to   L_f psi + a u - r(x) + alpha psi >= 0,

with the safe set ``{psi >= 0}``, ``psi = -B`` (the paper's bounded barrier, so ``psi <= eps_B``),
``a = L_g psi`` (a row of ``m``) and ``alpha(psi) = alpha psi``.  With one constraint the
solution is closed-form: with ``c = L_f psi + a u0 - r + alpha psi``,

    u* = u0                      if c >= 0,
    u* = u0 - c a^T / (a a^T)    if c < 0 and a != 0,

and the filter is **infeasible** where ``c < 0`` and ``a = 0`` (the constraint does not depend on
``u``).  ``a = 0`` is never exact in floating point, and near it the input explodes instead, so an
active constraint with ``||a||`` at most a stated tolerance (``a_tol``) is infeasible: the run
stops there with that verdict (never a silent fallback to ``u0``).

========================  ============================  ==========================================
filter                    r(x)                          reference
========================  ============================  ==========================================
``cbf-qp``                0                             Ames, Xu, Grizzle, Tabuada, IEEE TAC 2017
``robust-cbf``            rho(t) ||a||                  Jankovic, Automatica 2018 (matched delta)
``issf``                  ||a||^2 / eps                 Kolathaya and Ames, IEEE L-CSS 2019
``tissf``                 ||a||^2 / (eps0 e^(rate psi)) Alan, Taylor, He, Orosz, Ames, L-CSS 2021
========================  ============================  ==========================================

The robust CBF under the paper's input-gain bound ``||Delta_g|| <= eps`` (Example 3) needs the
condition for every ``(I + Delta_g) u``: ``a (I + Delta_g) u >= a u - eps ||a|| ||u||``, so its
feasible set is ``{a u - beta ||u|| + c0 >= 0}`` with ``beta = eps ||a||``, a second-order cone, not a
half-space.  Its projection is exact: the minimiser for a multiplier ``mu >= 0`` is ``u0 + mu a``
shrunk by ``mu beta`` in norm, and the constraint there does not decrease with ``mu``, so ``mu`` is
found by bisection (:func:`project_cone`; the generated loop's ``cone_project`` is the same
arithmetic).

The nominal law of every filter is the **CLF-only** Sontag-type law on ``V`` (the paper's
formula with ``W0`` replaced by ``V``), which is bounded and knows nothing of ``D``: the
mainstream architecture (tier A).  Tier B adds the unit-vector robust term of the paper's
``UnitSMC`` (no ``phi``) before filtering: a robust stabiliser with a safety filter.

The filters are modes of the one generated loop (:mod:`ssmc.loop_template`); this module holds
:class:`SafetyFilter`, which validates the parameters and hands them to the loop, and the same
closed forms in numpy (:func:`filter_input`) for tests and for readers.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from . import digits, loop_codes
from .errors import check_number, SSMCError

#: The filters by name, with their loop modes.
FILTERS = {"cbf-qp": loop_codes.MODE_CBF_QP, "robust-cbf": loop_codes.MODE_ROBUST_CBF,
           "issf": loop_codes.MODE_ISSF, "tissf": loop_codes.MODE_TISSF}

#: The default tolerance on ``||L_g psi||`` below which an active constraint is infeasible.
A_TOL = 1e-9


def _positive(name, value):
    return digits.parameter(check_number(name, value, positive=True))


@dataclass(frozen=True)
class SafetyFilter:
    """A safety filter on the CLF-only nominal law (tier A), or on that law plus the unit-vector
    robust term (tier B, ``robust_term=True``).

    Parameters
    ----------
    kind : {"cbf-qp", "robust-cbf", "issf", "tissf"}
        The filter (see the module's table).
    cbf_alpha : float, optional
        ``alpha > 0`` of the class-K function ``alpha(psi) = alpha psi`` (default 1).
    issf_eps : float, optional
        ISSf's ``eps > 0`` (``issf``; default 1).
    tissf_eps0, tissf_rate : float, optional
        The tunable ISSf's ``eps(psi) = eps0 exp(rate psi)``: ``eps0 > 0`` and any finite
        ``rate`` (``tissf``; defaults 1 and 1).
    robust_term : bool, optional
        Tier B: add the paper's unit-vector term ``-k g0^T sigma / ||g0^T sigma||`` (without
        ``phi``) to the CLF law before filtering (default False).
    q : float, optional
        The unit term's ``q > 0`` (tier B; default 1).
    gamma : float, optional
        The CLF law's ``gamma > 0`` (default 2).
    a_tol : float, optional
        An active constraint with ``||L_g psi|| <= a_tol`` is infeasible (default
        :data:`A_TOL`).

    Raises
    ------
    SSMCError
        For an unknown ``kind``; a parameter that is not finite and positive (``tissf_rate``:
        not finite; ``a_tol``: not finite or negative); a parameter of another filter given a
        value other than its default (``issf_eps`` to ``cbf-qp``, say).

    Notes
    -----
    A run of a filter lists the paper's hypotheses as not applicable, and the filter's own
    assumptions instead (:func:`assumptions`).  A run records the CLF law as ``u_nom`` and the
    applied input as ``u``; in tier B, ``u`` is the filtered sum of ``u_nom`` and the unit term.

    ``a_tol`` catches a constraint with no authority left; near ``L_g psi = 0`` with ``c < 0`` the
    closed form still exists but the input explodes (``c / ||a||``): ``Summary.max_abs_u`` and
    ``Summary.safety_filter["min_active_Lg_psi"]`` report it.
    """

    kind: str
    cbf_alpha: float = 1.0
    issf_eps: float = 1.0
    tissf_eps0: float = 1.0
    tissf_rate: float = 1.0
    robust_term: bool = False
    q: float = 1.0
    gamma: float = 2.0
    a_tol: float = A_TOL

    def __post_init__(self):
        if not isinstance(self.kind, str) or self.kind not in FILTERS:
            raise SSMCError(f"kind: expected one of {', '.join(FILTERS)}, got {self.kind!r}")
        for name in ("cbf_alpha", "issf_eps", "tissf_eps0", "q", "gamma"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        object.__setattr__(self, "tissf_rate", digits.parameter(check_number("tissf_rate", self.tissf_rate)))
        object.__setattr__(self, "a_tol", check_number("a_tol", self.a_tol, nonnegative=True))
        if not isinstance(self.robust_term, (bool, np.bool_)):
            raise SSMCError(f"robust_term: expected True or False, got {self.robust_term!r}")
        object.__setattr__(self, "robust_term", bool(self.robust_term))
        for name, owner in (("issf_eps", "issf"), ("tissf_eps0", "tissf"), ("tissf_rate", "tissf")):
            if self.kind != owner and getattr(self, name) != defaults()[name]:
                raise SSMCError(f"{name}: a parameter of the {owner} filter, not of {self.kind}; leave it at its "
                                f"default or use kind={owner!r}")

    def used_parameters(self):
        """The parameters this filter uses, by name (the others keep their defaults).

        Returns
        -------
        dict
        """
        out = {"cbf_alpha": self.cbf_alpha}
        if self.kind == "issf":
            out["issf_eps"] = self.issf_eps
        if self.kind == "tissf":
            out |= {"tissf_eps0": self.tissf_eps0, "tissf_rate": self.tissf_rate}
        out |= {"robust_term": self.robust_term, "gamma": self.gamma}
        if self.robust_term:
            out["q"] = self.q
        return out

    @property
    def name(self):
        """The law's name: the filter's, with ``+smc`` for tier B."""
        return self.kind + ("+smc" if self.robust_term else "")

    @property
    def mode(self):
        return FILTERS[self.kind]

    def params(self):
        """The loop's parameter array ``fp``.

        Returns
        -------
        numpy.ndarray
            :data:`ssmc.loop_codes.FP_SIZE` floats, laid out as ``ssmc.loop_codes.FP_*`` say.
        """
        fp = np.zeros(loop_codes.FP_SIZE)
        fp[loop_codes.FP_ALPHA] = self.cbf_alpha
        fp[loop_codes.FP_EPS] = self.issf_eps
        fp[loop_codes.FP_EPS0] = self.tissf_eps0
        fp[loop_codes.FP_RATE] = self.tissf_rate
        fp[loop_codes.FP_TOL] = self.a_tol
        fp[loop_codes.FP_ROBUST_TERM] = 1.0 if self.robust_term else 0.0
        return fp

    def loop_args(self, m):
        """:class:`ssmc.loop_codes.LoopArgs` for a system with ``m`` inputs.

        Parameters
        ----------
        m : int
            The system's number of inputs.

        Returns
        -------
        LoopArgs
            This filter's mode and parameters, ``phi = 0``.
        """
        z = np.zeros(int(m))
        return loop_codes.LoopArgs(self.mode, self.q, self.gamma, 0.0, z, z.copy(), z.copy(), 0.0, self.params())

    def r(self, a_norm, psi, rho):
        """The filter's ``r(x)`` (the module's table).

        Parameters
        ----------
        a_norm : float or array_like
            ``||L_g psi||``.
        psi : float or array_like
            ``psi = -B``.
        rho : float
            The disturbance bound ``rho(t)`` (used by the robust CBF only).

        Returns
        -------
        float or numpy.ndarray
        """
        a_norm, psi = np.asarray(a_norm, dtype=float), np.asarray(psi, dtype=float)
        if self.kind == "cbf-qp":
            return np.zeros_like(a_norm * psi)
        if self.kind == "robust-cbf":
            return rho * a_norm
        if self.kind == "issf":
            return a_norm ** 2 / self.issf_eps
        z = self.tissf_rate * psi
        with np.errstate(over="ignore"):
            return np.where(z > 709.0, 0.0, a_norm ** 2 / (self.tissf_eps0 * np.exp(np.minimum(z, 709.0))))


def defaults():
    """The default of every parameter of :class:`SafetyFilter` but ``kind``, by name.

    Returns
    -------
    dict
    """
    return {f.name: f.default for f in fields(SafetyFilter) if f.name != "kind"}


def has_unit_term(mode, params):
    """Whether the loop's law of ``mode`` (with the filters' parameter array ``params``) has the
    unit-vector term: the robust law, plain SMC and a filter's tier B (then it has a reaching time).

    Parameters
    ----------
    mode : int
        The loop's mode (:mod:`ssmc.loop_codes`).
    params : array_like
        ``LoopArgs.filter_params``.

    Returns
    -------
    bool
    """
    return mode in (loop_codes.MODE_ROBUST, loop_codes.MODE_SMC) or (
        mode >= loop_codes.MODE_CBF_QP and params[loop_codes.FP_ROBUST_TERM] != 0.0)


def filter_input(u0, a, lf, psi, alpha, r, *, a_tol=A_TOL):
    """The filtered input of one state: the closed form of the module docstring.

    Parameters
    ----------
    u0 : array_like, shape (m,)
        The nominal input.
    a : array_like, shape (m,)
        ``L_g psi``.
    lf, psi, alpha, r : float
        ``L_f psi``, ``psi``, the class-K rate and the filter's ``r(x)``.
    a_tol : float, optional
        The tolerance on ``||a||`` (default :data:`A_TOL`).

    Returns
    -------
    u : numpy.ndarray
        The filtered input.
    active : bool
        Whether the constraint was active (``c < 0``).

    Raises
    ------
    SSMCError
        Where the constraint is active and ``||a|| <= a_tol`` (infeasible).
    """
    u0, a = np.asarray(u0, dtype=float), np.asarray(a, dtype=float)
    c = lf + float(a @ u0) - r + alpha * psi
    if not c < 0:
        return u0.copy(), False
    aa = float(a @ a)
    if not np.sqrt(aa) > a_tol:
        raise SSMCError(f"filter infeasible: the constraint is active (c = {c:.6g}) but ||L_g psi|| = "
                        f"{np.sqrt(aa):.3g} <= {a_tol:g}: no input can satisfy it")
    return u0 - c * a / aa, True


def project_cone(u0, a, beta, c0):
    """The nearest ``u`` to ``u0`` with ``a u - beta ||u|| + c0 >= 0`` (the robust CBF under an
    input-gain bound; module docstring), by bisection on the multiplier as the loop does.

    Parameters
    ----------
    u0, a : array_like, shape (m,)
        The nominal input and ``L_g psi``.
    beta, c0 : float
        ``eps ||a||`` and ``L_f psi - rho ||a|| + alpha psi``.

    Returns
    -------
    numpy.ndarray
        The projection (``u0`` itself where it satisfies the constraint).

    Raises
    ------
    SSMCError
        Where no multiplier up to ``2^200`` reaches the set (``beta >= ||a||`` with ``c0 < 0``).
    """
    u0, a = np.asarray(u0, dtype=float), np.asarray(a, dtype=float)

    def at(mu):
        w = u0 + mu * a
        nw = float(np.sqrt(w @ w))
        rr = nw - mu * beta
        if not rr > 0:
            return np.zeros_like(u0), c0
        u = w * (rr / nw)
        return u, float(a @ u) - beta * rr + c0

    if float(a @ u0) - beta * float(np.sqrt(u0 @ u0)) + c0 >= 0:
        return u0.copy()
    hi = 1.0
    for _ in range(200):
        if at(hi)[1] >= 0:
            break
        hi *= 2.0
    else:
        raise SSMCError(f"filter infeasible: the robust constraint cannot be met (beta = {beta:.6g}, "
                        f"||a|| = {float(np.sqrt(a @ a)):.6g}, c0 = {c0:.6g})")
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        if at(mid)[1] >= 0:
            hi = mid
        else:
            lo = mid
    return at(hi)[0]


def assumptions(kind):
    """The filter's own assumptions, each as ``(name, statement)``, for a run's report.

    Parameters
    ----------
    kind : str
        One of :data:`FILTERS`.

    Returns
    -------
    list of tuple of str
    """
    out = [("relative degree one", "a = L_g psi != 0 wherever the constraint is active (c < 0); checked at "
                                   "every step: an active step with ||a|| <= a_tol stops the run as infeasible"),
           ("psi in C^1", "psi = -B is continuously differentiable on X (the paper's bounded barrier)")]
    if kind == "robust-cbf":
        out.append(("a known rho", "the matched disturbance satisfies ||delta|| <= rho(t) (and ||Delta_g|| <= eps): "
                                   "Section II's bounds, checked along the run with the disturbance on"))
    return out


def guarantee(kind):
    """What the filter ``kind`` guarantees, in one sentence (for its results).

    Parameters
    ----------
    kind : str
        One of :data:`FILTERS`.

    Returns
    -------
    str
    """
    return {"cbf-qp": "the safe set {psi >= 0} is forward invariant for the nominal model (no disturbance)",
            "robust-cbf": "{psi >= 0} is forward invariant for every matched disturbance with ||delta|| <= rho "
                          "(and ||Delta_g|| <= eps)",
            "issf": "a larger set, {psi >= -gamma(||delta||_inf)}, is forward invariant, not the safe set itself "
                    "(input-to-state safety)",
            "tissf": "a larger set, {psi >= -gamma(||delta||_inf)}, is forward invariant, with a margin that shrinks "
                     "away from the boundary (tunable input-to-state safety)"}[kind]
