"""Expressions defined piecewise on a region ``X`` and its complement, and their numeric bridge.

The paper's barrier ``B`` is ``B_in(x)`` inside the open set ``X`` and the constant ``-eps``
outside it.  Every quantity built on top of it (``W0``, its gradient, ``sigma``, the Jacobian,
``g0``) is therefore a pair of smooth expressions, one valid in ``X`` and one outside.  A
:class:`Split` carries that pair; :meth:`Split.piecewise` gives the single sympy ``Piecewise``
for display, and :class:`SplitFunction` is the numeric version (sympy -> lambdify -> numpy).

Numerically, the inner branch is used for points in ``X`` whose inner value is finite, and the
outer branch everywhere else.  The CBFs of the paper are flat at ``dX`` (``exp(-h)`` with
``h -> oo``), so far inside the floating-point range the two branches agree to the last bit; the
fallback only matters where ``inf * 0`` would otherwise produce ``nan``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from . import digits

#: The time symbol shared by every time-varying expression of the package (``ssmc.t``).
t = sp.Symbol("t", real=True)


def lambdify(args, expr, modules="numpy", *, cse=False):
    """``sympy.lambdify(args, expr, modules)`` of ``expr`` with the problem's numbers perturbed
    by :func:`ssmc.digits.perturbed_expr` (the identity unless a digits study perturbs inputs).
    Every numeric function the package makes of an expression is made here.

    Parameters
    ----------
    args : sequence
        The arguments, as for ``sympy.lambdify``.
    expr : sympy expression, matrix or list of them
        The expression.
    modules : str, optional
        As for ``sympy.lambdify`` (default ``"numpy"``).
    cse : bool, optional
        Evaluate common subexpressions once (``sympy.lambdify(..., cse=True)``; default False).
        Faster for many related entries (a Hessian), but the rounding may differ from the
        expressions evaluated one by one in the last bits.

    Returns
    -------
    callable
    """
    return sp.lambdify(args, digits.perturbed_expr(expr), modules, cse=cse)


@dataclass(frozen=True)
class Split:
    """A (matrix or scalar) expression with one branch inside the region and one outside.

    Attributes
    ----------
    inner : sympy expression or matrix
        The branch inside the region.
    outer : sympy expression or matrix
        The branch outside it.
    """

    inner: sp.Basic
    outer: sp.Basic

    def map(self, fn):
        """``fn`` applied to both branches.

        Parameters
        ----------
        fn : callable
            A function of one expression.

        Returns
        -------
        Split
        """
        return Split(fn(self.inner), fn(self.outer))

    def piecewise(self, region):
        """The sympy ``Piecewise`` form (elementwise for matrices).

        Parameters
        ----------
        region : Region
            The region whose condition selects the inner branch.

        Returns
        -------
        sympy.Piecewise or sympy.Matrix
        """
        cond = region.condition
        if isinstance(self.inner, sp.MatrixBase):
            rows, cols = self.inner.shape
            return sp.Matrix(rows, cols, lambda i, j: sp.Piecewise((self.inner[i, j], cond),
                                                                   (self.outer[i, j], True)))
        return sp.Piecewise((self.inner, cond), (self.outer, True))

    def simplify(self):
        """Both branches simplified (elementwise for matrices).

        Returns
        -------
        Split
        """
        simp = (lambda e: e.applyfunc(sp.simplify)) if isinstance(self.inner, sp.MatrixBase) else sp.simplify
        return Split(simp(self.inner), simp(self.outer))


class SplitFunction:
    """Numeric evaluation of a :class:`Split` on arrays of points.

    ``fn(points)`` takes ``points`` of shape ``(..., n)`` and returns an array of shape
    ``(...,) + expr_shape`` (``expr_shape`` is ``()`` for scalars).  A point in the region where
    the inner branch is not finite gets the outer branch's value.

    Parameters
    ----------
    split : Split
        The expression.
    states : sequence of sympy.Symbol
        The state symbols.
    region : Region
        The region of the inner branch.

    Attributes
    ----------
    shape : tuple
        ``expr_shape``.
    """

    def __init__(self, split, states, region):
        self.states = tuple(states)
        self.region = region
        self.shape = tuple(split.inner.shape) if isinstance(split.inner, sp.MatrixBase) else ()
        flat_in = list(split.inner) if self.shape else [split.inner]
        flat_out = list(split.outer) if self.shape else [split.outer]
        self._fin = lambdify([self.states], flat_in, "numpy")
        self._fout = lambdify([self.states], flat_out, "numpy")

    @staticmethod
    def _eval(fn, cols, count, size):
        with np.errstate(all="ignore"):
            vals = fn(cols)
        out = np.empty((size, count))
        for k, v in enumerate(vals):
            out[k] = np.broadcast_to(np.asarray(v, dtype=float), (count,))
        return out.T

    def __call__(self, points):
        pts = np.asarray(points, dtype=float)
        lead = pts.shape[:-1]
        flat = pts.reshape(-1, pts.shape[-1])
        count = flat.shape[0]
        size = int(np.prod(self.shape)) if self.shape else 1
        cols = tuple(flat.T)
        res = self._eval(self._fout, cols, count, size)
        inside = self.region.contains(flat)
        if np.any(inside):
            sub = tuple(c[inside] for c in cols)
            rin = self._eval(self._fin, sub, int(inside.sum()), size)
            ok = np.all(np.isfinite(rin), axis=1)
            idx = np.flatnonzero(inside)[ok]
            res[idx] = rin[ok]
        return res.reshape(lead + (self.shape if self.shape else ()))


def lambdify_points(expr, states):
    """numpy function of points (k, n) -> (k,) + shape for a scalar or matrix expression.

    Parameters
    ----------
    expr : sympy expression or matrix
        The expression.
    states : sequence of sympy.Symbol
        The state symbols.

    Returns
    -------
    callable
        ``call(points)``: points reshaped to (k, n), values of shape ``(k,) + expr.shape``.
    """
    shape = tuple(expr.shape) if isinstance(expr, sp.MatrixBase) else ()
    flat = list(expr) if shape else [expr]
    fn = lambdify([tuple(states)], flat, "numpy")

    def call(points):
        pts = np.asarray(points, dtype=float).reshape(-1, len(states))
        out = SplitFunction._eval(fn, tuple(pts.T), len(pts), len(flat))
        return out.reshape((len(pts),) + shape)
    return call
