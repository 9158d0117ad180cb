"""Printing sympy as Python for the generated loop: the printer, common subexpressions, assignment blocks.

Every expression of the generated module is printed here, once: :func:`block` for the array
functions (``out[k] = ...``) and :func:`scalar_block` for the scalar locals of the loop, both
with the same common-subexpression elimination and the same operand order, so that the loop and
the array functions compute the same doubles.  :func:`dyn_exprs` and :func:`energy_exprs` list
the expressions of one problem in the order of the generated arrays.
"""
from __future__ import annotations

import re

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .. import digits


class _Printer(PythonCodePrinter):
    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "standard": "python3"})

    def _print_Rational(self, expr):  # keep floats: 4/5 -> 0.8 exactly as Python would divide
        return f"({expr.p}.0/{expr.q}.0)"


def _cse(exprs, subs):
    """Common subexpressions of ``exprs``: ``(reps, reduced)`` as sympy returns them."""
    # the problem's numbers perturbed by value when a digits study perturbs inputs (ssmc.digits)
    exprs = [digits.perturbed_expr(sp.sympify(e)).xreplace(subs) for e in exprs]
    return sp.cse(exprs, symbols=sp.numbered_symbols("_c"), optimizations="basic")


def sum0(terms):
    """``0.0 + t0 + t1 + ...``: the order of ``acc = 0.0; for ...: acc += t``.

    Parameters
    ----------
    terms : iterable of str
        The printed terms, in the order of the array loop.

    Returns
    -------
    str
        The sum as one expression, evaluated left to right as the loop accumulated it.
    """
    return " + ".join(["0.0"] + [f"{t}" for t in terms])


def block(exprs, targets, subs, indent="    "):
    """Lines computing ``targets[i] = exprs[i]`` with common subexpressions eliminated.

    Parameters
    ----------
    exprs : list of sympy expressions
        The values.
    targets : list of str
        Where each value is stored (``out[3]``, ``_r0``...).
    subs : dict
        The problem's symbols to the generated names (``x1 -> _x1``, ``t -> _t``).
    indent : str
        Put before every line.

    Returns
    -------
    list of str
        The temporaries ``_cK = ...`` first, then one line per target.
    """
    printer = _Printer()
    reps, reduced = _cse(exprs, subs)
    lines = [f"{indent}{printer.doprint(sym)} = {printer.doprint(val)}" for sym, val in reps]
    lines += [f"{indent}{tgt} = {printer.doprint(val)}" for tgt, val in zip(targets, reduced)]
    return lines


def _group_needs(groups, reduced, deps):
    """For each group of targets, the temporaries its values need (transitively)."""
    needs = []
    for group in groups:
        need = set()
        stack = [s for i in group for s in reduced[i].free_symbols if s in deps]
        while stack:
            s = stack.pop()
            if s not in need:
                need.add(s)
                stack.extend(deps[s])
        needs.append(need)
    return needs


def scalar_block(exprs, targets, subs, tag, indent, groups=None):
    """Like :func:`block`, but for scalar targets inside the generated loop.

    The expressions are printed exactly as :func:`block` prints them (same CSE, same operand
    order), then the CSE temporaries ``_cK`` are renamed ``_c<tag>K`` so that blocks pasted
    into one function cannot collide.  A target whose value is a bare number is wrapped in
    ``float()`` (the array version converted it on store).

    Parameters
    ----------
    exprs, targets, subs, indent
        As in :func:`block`.
    tag : str
        The temporaries' tag (``_c<tag>K``), one per block of a function.
    groups : list of list of int, optional
        Index lists partitioning ``targets``: then ``shared`` computes the temporaries more
        than one group needs, each group's lines only its own, so that any group can be
        emitted conditionally (after ``shared``).

    Returns
    -------
    list of str, or (list of str, list of list of str)
        Without ``groups``: one list of lines; with: ``(shared, [lines of group 0, ...])``.
    """
    printer = _Printer()
    reps, reduced = _cse(exprs, subs)
    rename = re.compile(r"\b_c(\d+)\b")

    def text(expr):
        return rename.sub(lambda mt: f"_c{tag}{mt.group(1)}", printer.doprint(expr))

    def assign(i):
        val = reduced[i]
        rhs = text(val)
        if not val.free_symbols:
            rhs = f"float({rhs})"
        return f"{indent}{targets[i]} = {rhs}"

    rep_lines = [(sym, f"{indent}{text(sym)} = {text(val)}") for sym, val in reps]
    if groups is None:
        return [line for _, line in rep_lines] + [assign(i) for i in range(len(targets))]
    deps = {sym: val.free_symbols & {s for s, _ in reps} for sym, val in reps}
    needs = _group_needs(groups, reduced, deps)
    shared = {s for s in deps if sum(s in nd for nd in needs) > 1}
    out = [[line for sym, line in rep_lines if sym in nd and sym not in shared] + [assign(i) for i in group]
           for group, nd in zip(groups, needs)]
    return [line for sym, line in rep_lines if sym in shared], out


def energy_exprs(manifold, branch):
    """``[W0, B, grad W0 (n), sigma (m), d sigma/dx (m x n, by rows)]`` of ``branch``.

    Parameters
    ----------
    manifold : SafeManifold
        The problem.
    branch : {"inner", "outer"}
        The expressions on ``X`` or off it.

    Returns
    -------
    list of sympy expressions
        In the order of the generated energy array ``e``.
    """
    e = manifold.energy
    n, m = manifold.system.n, manifold.system.m
    W = getattr(e.split, branch)
    B = getattr(e.cbf.split, branch)
    G = getattr(e.grad, branch)
    S = getattr(manifold.sigma, branch)
    J = getattr(manifold.jacobian, branch)
    exprs = [W, B] + [G[0, i] for i in range(n)] + [S[i, 0] for i in range(m)] + \
            [J[i, j] for i in range(m) for j in range(n)]
    return exprs


def dyn_exprs(sys_):
    """``[f (n), g (n x m, by rows), delta (m), Delta_g (m x m, by rows), rho]`` of ``sys_``.

    Parameters
    ----------
    sys_ : UncertainSystem
        The system.

    Returns
    -------
    list of sympy expressions
        In the order of the generated dynamics array.
    """
    n, m = sys_.n, sys_.m
    return list(sys_.f) + [sys_.g[i, j] for i in range(n) for j in range(m)] + list(sys_.delta) + \
        [sys_.Delta_g[i, j] for i in range(m) for j in range(m)] + [sys_.rho]
