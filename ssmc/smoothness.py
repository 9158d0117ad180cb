"""Is an expression as smooth as the paper needs?  Decided from its derivatives, not its names.

The paper needs ``W0`` two times continuously differentiable (Assumption 1), so ``V`` and the
barrier ``B`` must be C^2, and ``f``, ``g`` locally Lipschitz (Section II).  An elementary
expression (polynomials, ``exp``, ``sin``, quotients...) is smooth wherever it is finite; what
can break smoothness is a *kink function*: ``Abs``, ``sign``, ``Heaviside``, ``Max``, ``Min``,
``floor``/``ceiling``, a ``Piecewise`` join, or a power with a non-integer exponent whose base
can vanish.  Each kink function has a *kink set* (``{arg = 0}``, ``{a = b}``, a condition's
boundary, ``{base = 0}``).

:func:`smoothness` samples each kink set inside a box (quasi-random points projected onto it),
and at each point compares the classical derivatives of order 0, 1, 2 on the two sides, at
distances ``h`` and ``h/100`` along the normal.  A derivative is continuous there when its jump
shrinks with ``h``; Lipschitz continuity also asks the first derivatives to stay bounded as
``h`` shrinks.  So ``|x|`` is Lipschitz but not C^1, ``|x|^3`` is C^2, ``sign(x)`` is not even
continuous, ``sqrt(|x|)`` is continuous but not Lipschitz.  Where no point of a kink set lies in
the box the expression is smooth there; where the test cannot decide (the projection finds no
point although the kink function is present and changes sign in the box) the result says
``"undecided"``.  :func:`require` is the one place that turns a result into a refusal (decided
not smooth enough) or a warning (undecided), for ``V``, ``B_in``, ``f`` and ``g``.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from .digits import rounded
from .errors import SSMCError, warn
from .symbolic import lambdify

#: The derivative orders, as the refusals name them.
ORDERS = {0: "value", 1: "first derivative", 2: "second derivative"}

_KINKS = (sp.Abs, sp.sign, sp.Heaviside, sp.floor, sp.ceiling)


def kink_sets(expr):
    """The expressions whose zero sets may carry a kink of ``expr`` (a list, possibly empty).

    Parameters
    ----------
    expr : sympy expression
        The expression to scan.

    Returns
    -------
    list of sympy expression
        The arguments of ``Abs``, ``sign``, ``Heaviside``, ``floor`` and ``ceiling``, the
        differences of ``Max``/``Min`` arguments, the ``lhs - rhs`` of ``Piecewise`` conditions and
        the bases of non-integer powers; constants and duplicates (up to sign) are left out.
    """
    expr = sp.sympify(expr)
    out = []
    for node in sp.preorder_traversal(expr):
        if isinstance(node, _KINKS):
            out.append(node.args[0])
        elif isinstance(node, (sp.Max, sp.Min)):
            args = list(node.args)
            out += [a - b for i, a in enumerate(args) for b in args[i + 1:]]
        elif isinstance(node, sp.Piecewise):
            for _, cond in node.args:
                for rel in cond.atoms(sp.core.relational.Relational):
                    out.append(rel.lhs - rel.rhs)
        elif isinstance(node, sp.Pow) and not node.exp.is_integer and node.exp.is_number:
            out.append(node.base)
    uniq = []
    for e in out:
        if e.free_symbols and not any(sp.simplify(e - u) == 0 or sp.simplify(e + u) == 0 for u in uniq):
            uniq.append(e)
    return uniq


def classical(e):
    """Derivatives are taken classically: off the kink sets DiracDelta terms vanish.

    Parameters
    ----------
    e : sympy expression
        A derivative.

    Returns
    -------
    sympy expression
        ``e`` with every ``DiracDelta`` replaced by 0.
    """
    return e.replace(lambda a: isinstance(a, sp.DiracDelta), lambda a: sp.S.Zero)


def _numeric(exprs, states):
    f = lambdify([states], exprs, "numpy")

    def call(P):
        cols = np.moveaxis(np.asarray(P, dtype=float), -1, 0)
        with np.errstate(all="ignore"):
            vals = f(cols)
        return np.stack([np.broadcast_to(np.asarray(v, dtype=float), P.shape[:-1]) for v in vals], axis=-1)
    return call


def _on_set(phi, states, box, samples=2048, seed=7):
    """Points of ``{phi = 0}`` in ``box``, by Newton steps along ``grad phi`` from quasi-random
    points; with the unit normals there."""
    n = len(states)
    fphi = _numeric([phi], states)
    fgrad = _numeric([classical(sp.diff(phi, s)) for s in states], states)
    from scipy.stats import qmc
    P = qmc.scale(qmc.Sobol(n, scramble=True, seed=seed).random(samples), box[:, 0], box[:, 1])
    v0 = fphi(P)[:, 0]
    changes = bool(np.nanmin(v0) < 0 < np.nanmax(v0)) or bool(np.any(v0 == 0))
    for _ in range(30):
        v = fphi(P)[:, 0]
        G = fgrad(P)
        gg = np.sum(G * G, axis=1)
        with np.errstate(all="ignore"):
            P = P - (v / np.where(gg > 0, gg, np.nan))[:, None] * G
        P = P[np.all(np.isfinite(P), axis=1)]
        if not len(P):
            break
    if len(P):
        v = np.abs(fphi(P)[:, 0])
        scale = max(1.0, float(np.max(np.abs(box))))
        P = P[(v < 1e-9 * scale) & np.all((P > box[:, 0]) & (P < box[:, 1]), axis=1)]
    if not len(P):
        return P, P, changes
    P = np.unique(np.round(P, 9), axis=0)[:256]
    G = fgrad(P)
    norm = np.linalg.norm(G, axis=1)
    ok = norm > 0
    return P[ok], G[ok] / norm[ok, None], changes


def smoothness(expr, states, box, order=2, lipschitz=False):
    """Check that the expressions ``expr`` (one or a sequence) are C^``order`` in ``box`` (and,
    with ``lipschitz``, locally Lipschitz: continuous with bounded first derivatives).

    The jumps of the value and of the derivatives are measured across each kink set
    (:func:`kink_sets`) at points of it in ``box``, at two distances.

    Parameters
    ----------
    expr : sympy expression or sequence of them
        The expressions.
    states : sequence of sympy.Symbol
        The state symbols.
    box : array_like
        The box, shape (n, 2).
    order : int, optional
        The order of continuous derivatives asked for (default 2).
    lipschitz : bool, optional
        Also test that the first derivative stays bounded at the kinks (default False).

    Returns
    -------
    dict
        ``holds`` (True, False or ``"undecided"``), the ``kink_sets``, the failing kink set
        (``where``), a ``point`` of it, the derivative ``order_failed`` (0: the value jumps; 1, 2: a
        derivative; ``"lipschitz"``: the first derivative grows without bound) and the ``jump``
        seen.  Kept on disk per expression, box and code (:func:`ssmc.memo.cached`): a design
        built again in another process is not sampled again.
    """
    exprs = [sp.sympify(e) for e in (expr if isinstance(expr, (list, tuple, sp.MatrixBase)) else [expr])]
    states = list(states)
    box = np.asarray(box, dtype=float)
    if not any(kink_sets(e) for e in exprs):      # smooth wherever finite: nothing to sample
        return _smoothness(exprs, states, box, order, lipschitz)
    from . import memo

    return memo.cached("smoothness", lambda: _smoothness(exprs, states, box, order, lipschitz),
                       memo.canonical(exprs, states, box, int(order), bool(lipschitz)))


def _smoothness(exprs, states, box, order, lipschitz):
    kinks = [k for e in exprs for k in kink_sets(e)]
    result = {"holds": True, "kink_sets": [str(k) for k in kinks], "where": None, "point": None,
              "order_failed": None, "jump": None}
    if not kinks:
        return result
    # classical derivatives of every order up to `order` (and 1 for the Lipschitz test)
    top = max(order, 1 if lipschitz else 0)
    levels = [[classical(e) for e in exprs]]
    for _ in range(top):
        levels.append([classical(sp.diff(e, s)) for e in levels[-1] for s in states])
    fun = [_numeric(L, states) for L in levels]
    width = float(np.max(box[:, 1] - box[:, 0]))
    undecided = False
    for k in kinks:
        P, N, changes = _on_set(k, states, box)
        if not len(P):
            undecided = undecided or changes
            continue
        h_big = 1e-3 * width
        h_small = h_big * 1e-2

        def jump(q, h):
            a = fun[q](P + h * N)
            b = fun[q](P - h * N)
            return np.nanmax(np.abs(a - b), axis=1)
        for q in range(order + 1):
            jb, js = jump(q, h_big), jump(q, h_small)
            scale = 1.0 + np.nanmax(np.abs(fun[q](P + h_small * N)), axis=1)
            bad = js > np.maximum(0.2 * jb, 1e-9 * scale)
            bad &= js > 1e-7 * scale
            if np.any(bad):
                i = int(np.argmax(np.where(bad, js, -np.inf)))
                return result | {"holds": False, "where": str(k), "point": P[i].tolist(), "order_failed": q,
                                 "jump": float(js[i])}
        if lipschitz:
            db = np.nanmax(np.abs(fun[1](P + h_big * N)), axis=1)
            ds = np.nanmax(np.abs(fun[1](P + h_small * N)), axis=1)
            db2 = np.nanmax(np.abs(fun[1](P - h_big * N)), axis=1)
            ds2 = np.nanmax(np.abs(fun[1](P - h_small * N)), axis=1)
            grow = np.maximum(ds / np.maximum(db, 1e-300), ds2 / np.maximum(db2, 1e-300))
            bad = (grow > 3.0) & (np.maximum(ds, ds2) > 1e-6)
            if np.any(bad):
                i = int(np.argmax(np.where(bad, grow, -np.inf)))
                return result | {"holds": False, "where": str(k), "point": P[i].tolist(),
                                 "order_failed": "lipschitz", "jump": float(grow[i])}
    if undecided:
        result["holds"] = "undecided"
    return result


def require(expr, states, box, *, refused, undecided, fix, order=2, lipschitz=False, stacklevel=2):
    """:func:`smoothness` of ``expr`` on ``box``, refused when decided not smooth enough and
    warned about when undecided.

    Parameters
    ----------
    expr, states, box, order, lipschitz
        As for :func:`smoothness`.
    refused : str
        The head of the refusal, naming the object and what the paper needs (e.g. ``"V: not
        C^2 (...)"``); the failure, where it happens and ``fix`` follow it.
    undecided : str
        The head of the warning when the test cannot decide (e.g. ``"V: could not decide
        whether V is C^2"``); the kink sets follow it.
    fix : str
        What to do instead, the end of the refusal.

    Returns
    -------
    dict
        The result of :func:`smoothness` (``holds`` is ``True`` or ``"undecided"``).

    Raises
    ------
    SSMCError
        When ``expr`` is decided not smooth enough: its derivative of ``order_failed`` (or, for
        ``lipschitz``, its value or the bound of its first derivative) jumps across a kink set.
    """
    r = smoothness(expr, states, box, order=order, lipschitz=lipschitz)
    if r["holds"] is False:
        if lipschitz:
            failure = "it jumps" if r["order_failed"] == 0 else "it has an unbounded derivative"
        else:
            failure = f"its {ORDERS[r['order_failed']]} jumps"
        raise SSMCError(f"{refused}: {failure} across {{{r['where']} = 0}}, e.g. at x = {rounded(r['point'], 6)}; "
                        f"{fix}")
    if r["holds"] == "undecided":
        warn(f"{undecided} across {r['kink_sets']}")     # from the user's line that built the object
    return r
