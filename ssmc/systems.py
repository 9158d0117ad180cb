"""The uncertain control-affine system of the paper, eq. (1), and the regions it lives in.

    x' = f(x) + g(x) ((I + Delta_g(t, x)) u + delta(t, x)),    x(0) = x0,

with the bounds of Section II:

* ``||delta(t, x)|| <= rho(t)``,
* ``||Delta_g(t, x)|| <= eps < 1`` and ``lambda_min((Delta_g + Delta_g^T)/2) >= mu > -1``.

Everything here is symbolic (sympy).  Numeric code is generated from these expressions in
:mod:`ssmc.codegen`; nothing downstream re-types a formula.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from . import digits
from .errors import SSMCError, as_real, check_symbols, real_states
from .smoothness import require as require_smooth
from .symbolic import lambdify, t   # t: the time symbol of every expression in (t, x)


def _matrix(value, shape, name):
    try:
        M = sp.Matrix(value)
    except Exception as exc:  # noqa: BLE001 - re-raise with the argument's name
        raise SSMCError(f"{name}: cannot be read as a matrix ({exc})") from None
    if shape[1] == 1 and M.shape == (1, shape[0]):
        M = M.T
    if M.shape != shape:
        raise SSMCError(f"{name}: expected shape {shape}, got {M.shape}")
    return M


class Region:
    """An open set ``{x : c_i(x) < 0 for every i}``.

    The paper's sets ``X`` are open boxes; :meth:`box` builds one.  The region is open, so a
    point on its boundary (such as the paper's initial condition (2, 1) on the edge of
    ``X = (1, 3) x (-1, 1)``) is *outside* it.

    Parameters
    ----------
    states : sequence of sympy.Symbol
        The state symbols.
    constraints : sequence of sympy expressions
        The ``c_i``; the region is where every one is negative.
    bounds : sequence of (lo, hi), optional
        The box's bounds, when the region is a box (:meth:`box` sets them).
    name : str, optional
        The name in messages and tables (default ``"X"``).
    """

    def __init__(self, states, constraints, *, bounds=None, name="X"):
        self.states, sub = real_states(states)
        self.constraints = tuple(as_real(sp.sympify(c), sub) for c in constraints)
        self.bounds = None if bounds is None else tuple((sp.sympify(lo), sp.sympify(hi)) for lo, hi in bounds)
        self.name = name

        digits.protect(*self.constraints, *(b for pair in (self.bounds or ()) for b in pair))

    @classmethod
    def box(cls, states, bounds, name="X"):
        """The open box ``(lo_1, hi_1) x ... x (lo_n, hi_n)``.

        Parameters
        ----------
        states : sequence of sympy.Symbol
            The state variables, one per axis.
        bounds : sequence of (lo, hi)
            One pair per state, ``lo < hi`` (numbers or sympy expressions that evaluate to floats).
        name : str, optional
            The region's name (default ``"X"``).

        Returns
        -------
        Region
            The box, with constraints ``lo - s < 0`` and ``s - hi < 0`` for each state ``s``.

        Raises
        ------
        SSMCError
            When ``bounds`` does not have one pair per state, or a pair has ``lo >= hi``.
        """
        states = tuple(states)
        if len(bounds) != len(states):
            raise SSMCError(f"bounds: expected {len(states)} (lo, hi) pairs, got {len(bounds)}")
        cons = []
        for s, (lo, hi) in zip(states, bounds):
            lo, hi = sp.sympify(lo), sp.sympify(hi)
            if not float(lo) < float(hi):
                raise SSMCError(f"bounds: need lo < hi for {s}, got ({lo}, {hi})")
            cons += [lo - s, s - hi]
        return cls(states, cons, bounds=bounds, name=name)

    @property
    def is_box(self):
        return self.bounds is not None

    @property
    def condition(self):
        """The sympy condition ``x in region`` (strict inequalities)."""
        return sp.And(*[c < 0 for c in self.constraints])

    def canonical_inputs(self):
        """The inputs this region was built from, for :func:`ssmc.memo.canonical` (results computed
        from it are kept on disk under their exact text).

        Returns
        -------
        tuple
        """
        return tuple(self.states), self.constraints, self.bounds, self.name

    def require_box(self, purpose):
        """The bounds (n x 2 floats) of a box region, or an :class:`SSMCError` saying that
        ``purpose`` needs ``X`` to be a box.

        Parameters
        ----------
        purpose : str
            What needs the box, named in the error.

        Returns
        -------
        numpy.ndarray
            Shape (n, 2): ``lo`` and ``hi`` of each axis (a copy, :meth:`bounds_float`).

        Raises
        ------
        SSMCError
            When the region is not a box (not built by :meth:`box`).
        """
        if not self.is_box:
            raise SSMCError(f"{self.name}: {purpose} needs {self.name} to be a box; {self!r} is not one. "
                            f"Build it with Region.box(states, [(lo, hi), ...])")
        return self.bounds_float()

    def bounds_float(self):
        """The bounds of a box region as floats.

        Returns
        -------
        numpy.ndarray
            Shape (n, 2): ``lo`` and ``hi`` of each axis (a copy: changing it changes nothing here).

        Raises
        ------
        SSMCError
            When the region is not a box (not built by :meth:`box`).
        """
        if not self.is_box:
            raise SSMCError(f"{self.name}: the step that called bounds_float() needs {self.name} to be a box; "
                            f"{self!r} is not one. Build it with Region.box(states, [(lo, hi), ...])")
        if getattr(self, "_bf", None) is None:
            self._bf = np.array([[float(lo), float(hi)] for lo, hi in self.bounds])
        return self._bf.copy()

    def contains(self, points):
        """Boolean mask: which of ``points`` (shape (..., n)) lie in the open region.

        Parameters
        ----------
        points : array_like
            Shape (..., n).

        Returns
        -------
        numpy.ndarray of bool
            Shape (...): True where every constraint is ``< 0``.
        """
        pts = np.asarray(points, dtype=float)
        if getattr(self, "_fn", None) is None:

            self._fn = lambdify([self.states], list(self.constraints), "numpy")
        cols = np.moveaxis(pts, -1, 0)
        vals = [np.broadcast_to(np.asarray(v, dtype=float), pts.shape[:-1]) for v in self._fn(cols)]
        return np.all(np.array(vals) < 0, axis=0)

    def vertices(self):
        """The ``2**n`` corners of a box, as an array (2**n, n).

        Returns
        -------
        numpy.ndarray
            Shape (2**n, n), the corners in the order of ``itertools.product`` over the axes' bounds.

        Raises
        ------
        SSMCError
            When the region is not a box (through :meth:`bounds_float`).
        """
        b = self.bounds_float()
        return np.array(list(itertools.product(*b)))

    def __repr__(self):
        if self.is_box:
            return f"Region.box({self.name} = " + " x ".join(f"({lo}, {hi})" for lo, hi in self.bounds) + ")"
        return f"Region({self.name}: {self.condition})"


@dataclass
class UncertainSystem:
    """The uncertain control-affine system of eq. (1) with the bounds of Section II.

    Parameters
    ----------
    states : sequence of sympy symbols, the state ``x`` (length ``n``).
    f : n-vector, the drift; must vanish at the origin.
    g : n x m matrix, the input matrix.
    delta : m-vector in ``(t, x)``, the matched disturbance used in simulation (default 0).
    Delta_g : m x m matrix in ``(t, x)``, the input-gain uncertainty (default 0).
    rho : number or expression in ``t``, the known bound of ``||delta||``.
    eps : bound of ``||Delta_g||``; the paper asks ``eps < 1``.
    mu : lower bound of ``lambda_min((Delta_g + Delta_g^T)/2)``; the paper asks ``mu > -1``.
    """

    states: tuple
    f: sp.Matrix
    g: sp.Matrix
    delta: sp.Matrix | None = None
    Delta_g: sp.Matrix | None = None
    rho: object = 0
    eps: float = 0.0
    mu: float = 0.0
    name: str = "system"
    notes: dict = field(default_factory=dict)

    def __post_init__(self):
        self.states, sub = real_states(self.states)
        self.f, self.g, self.delta, self.Delta_g = (as_real(v, sub) for v in (self.f, self.g, self.delta, self.Delta_g))
        n = len(self.states)
        if n == 0:
            raise SSMCError("states: need at least one state symbol")
        self.f = _matrix(self.f, (n, 1), "f")
        g = sp.Matrix(self.g)
        if g.shape[0] != n:
            raise SSMCError(f"g: expected {n} rows, got shape {g.shape}")
        self.g = g
        m = g.shape[1]
        self.delta = sp.zeros(m, 1) if self.delta is None else _matrix(self.delta, (m, 1), "delta")
        self.Delta_g = sp.zeros(m, m) if self.Delta_g is None else _matrix(self.Delta_g, (m, m), "Delta_g")
        self.rho = sp.sympify(self.rho)
        if self.rho.free_symbols - {t}:
            raise SSMCError(f"rho: must depend on t only, got {self.rho}")
        if self.rho.has(sp.nan, sp.zoo, sp.oo, -sp.oo) or (self.rho.is_number and not self.rho >= 0):
            raise SSMCError(f"rho: the bound of ||delta|| must be a finite number >= 0 (or a function of t), "
                            f"got {self.rho}")
        self.eps = float(self.eps)
        self.mu = float(self.mu)
        if not 0.0 <= self.eps < 1.0:
            raise SSMCError(f"eps: the paper needs 0 <= eps < 1, got {self.eps}")
        if not self.mu > -1.0:
            raise SSMCError(f"mu: the paper needs mu > -1, got {self.mu}")
        for name in ("f", "g"):
            check_symbols(name, getattr(self, name), self.states)
        for name in ("delta", "Delta_g"):
            check_symbols(name, getattr(self, name), tuple(self.states) + (t,), "the states and t")
        self._check_lipschitz()
        f0 = self.f.subs({s: 0 for s in self.states})
        if any(sp.simplify(v) != 0 for v in f0):
            raise SSMCError(f"f: the paper needs f(0) = 0, got f(0) = {list(f0)}")

    def canonical_inputs(self):
        """The inputs this system was built from, for :func:`ssmc.memo.canonical` (results computed
        from it are kept on disk under their exact text).

        Returns
        -------
        tuple
        """
        return (tuple(self.states), self.f, self.g, self.delta, self.Delta_g, self.rho, self.eps, self.mu,
                self.name)

    def _check_lipschitz(self, half_width=10.0):
        """Refuse an ``f`` or ``g`` that is not locally Lipschitz (Section II), judged from its
        derivatives on the box ``[-half_width, half_width]^n`` (:mod:`ssmc.smoothness`)."""

        box = np.array([[-half_width, half_width]] * len(self.states))
        for name in ("f", "g"):
            expr = list(getattr(self, name))
            require_smooth(expr, self.states, box, order=0, lipschitz=True,
                           refused=f"{name}: not locally Lipschitz, as the paper requires (Section II)",
                           undecided=f"{name}: could not decide whether it is locally Lipschitz",
                           fix="use a Lipschitz expression (e.g. a saturation tanh(k s) instead of sign(s))")

    @property
    def n(self):
        return len(self.states)

    @property
    def m(self):
        return self.g.shape[1]

    def nominal(self):
        """The same system without uncertainty, eq. (2).

        Returns
        -------
        UncertainSystem
            The same states, ``f`` and ``g`` with ``rho = eps = mu = 0`` (no ``delta``, no ``Delta_g``),
            named ``"<name> (nominal)"``, with a copy of the notes.

        Notes
        -----
        Eq. (2) of the paper: the nominal system ``dx/dt = f(x) + g(x) u``.
        """
        return UncertainSystem(self.states, self.f, self.g, rho=0, eps=0, mu=0,
                               name=self.name + " (nominal)", notes=dict(self.notes))

    def with_disturbance(self, delta=None, Delta_g=None, **bounds):
        """A copy with another disturbance (and optionally other bounds).

        Parameters
        ----------
        delta : sympy expression, optional
            The new matched disturbance ``delta(t, x)`` (default: this system's).
        Delta_g : sympy matrix, optional
            The new input uncertainty ``Delta_g(t, x)`` (default: this system's).
        **bounds
            ``rho``, ``eps``, ``mu``, ``name``: the new bounds and name (default: this system's).

        Returns
        -------
        UncertainSystem
            The same states, ``f`` and ``g``, with a copy of the notes; it is checked like any new system.
        """
        kw = dict(delta=self.delta if delta is None else delta,
                  Delta_g=self.Delta_g if Delta_g is None else Delta_g,
                  rho=bounds.get("rho", self.rho), eps=bounds.get("eps", self.eps),
                  mu=bounds.get("mu", self.mu), name=bounds.get("name", self.name),
                  notes=dict(self.notes))
        return UncertainSystem(self.states, self.f, self.g, **kw)

    def check_bounds(self, samples_x, samples_t):
        """Check the Section II bounds on sample points.

        Parameters
        ----------
        samples_x : array_like
            States, shape (k, n).
        samples_t : array_like
            Times; every state is checked at every time.

        Returns
        -------
        dict
            ``"delta_le_rho"``: the worst ``||delta|| - rho`` (``worst_excess``);
            ``"Delta_g_le_eps"``: the worst spectral norm of ``Delta_g`` (``worst_norm``) against ``eps``;
            ``"lambda_min_ge_mu"``: the worst ``lambda_min`` of the symmetric part of ``Delta_g``
            (``worst_lambda_min``) against ``mu``.  Each entry has ``holds`` (bool, to a tolerance of
            ``1e-12``).
        """
        X = np.asarray(samples_x, dtype=float)
        T = np.asarray(samples_t, dtype=float)

        fd = lambdify([t, self.states], self.delta, "numpy")
        fD = lambdify([t, self.states], self.Delta_g, "numpy")
        fr = lambdify([t], self.rho, "numpy")
        worst_delta, worst_norm, worst_mu = -np.inf, 0.0, np.inf
        for tt in T:
            r = float(fr(tt))
            for xx in X:
                d = np.asarray(fd(tt, xx), dtype=float).ravel()
                worst_delta = max(worst_delta, float(np.linalg.norm(d)) - r)
                Dg = np.asarray(fD(tt, xx), dtype=float).reshape(self.m, self.m)
                worst_norm = max(worst_norm, float(np.linalg.norm(Dg, 2)))
                worst_mu = min(worst_mu, float(np.linalg.eigvalsh(0.5 * (Dg + Dg.T)).min()))
        return {
            "delta_le_rho": {"worst_excess": worst_delta, "holds": bool(worst_delta <= 1e-12)},
            "Delta_g_le_eps": {"worst_norm": worst_norm, "eps": self.eps, "holds": bool(worst_norm <= self.eps + 1e-12)},
            "lambda_min_ge_mu": {"worst_lambda_min": worst_mu, "mu": self.mu, "holds": bool(worst_mu >= self.mu - 1e-12)},
        }
