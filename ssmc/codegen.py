"""The sympy -> numeric bridge: generate the closed-loop Euler integrator as a Python module.

For one :class:`~ssmc.manifold.SafeManifold` (system + energy + ``F``) this module prints every
expression the loop needs (``f``, ``g``, ``delta``, ``Delta_g``, ``rho``, ``W0``, ``B``,
``grad W0``, ``sigma``, ``d sigma/dx``, the region and unsafe-set tests) with common
subexpressions eliminated, pastes them into one loop and writes the result to a module file
named by a hash of the expressions.  The same source is imported twice:

* with ``jit = numba.njit(cache=True)`` -- the compiled integrator (numba caches only functions
  defined in files, which is why the code is written to disk; the cache survives processes);
* with ``jit = identity`` -- the *same* loop as plain Python, used as the reference and in the
  benchmark.

Nothing here re-types a formula: every expression comes from the symbolic core.

How the loop is written (performance; the numbers are in the README's Performance section):
``run()`` is straight-line scalar code -- every vector of the step (``f``, ``g``, ``W0`` and its
gradient, ``sigma``, ``g0``, ``u``...) is a set of local floats and every loop over ``N`` and
``M`` is unrolled here, in Python, with the floating-point operations in the order of the
original array loops, so the results are bit for bit those of the array version.  There are no
calls and no arrays inside the step: passing arrays between compiled functions costs an atomic
reference-count increment and decrement per argument and call, which was ~40% of the step.
Work that does not depend on the state (the disturbance, ``phi``) is done only when needed, the
region test once per step, and recording needs no division per step.  The array functions
(``dyn``, ``energy_inner``, ``evaluate``...) are still generated for callers outside the loop,
and ``closed_loop()`` is the loop's step as a vector field (for other integrators).
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import sys
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .systems import t as t_symbol

#: Bump when the template changes so stale cached modules are never used.
TEMPLATE_VERSION = "5"

MODE_NOMINAL, MODE_ROBUST, MODE_SMC = 0, 1, 2
MODES = {"nominal": MODE_NOMINAL, "robust": MODE_ROBUST, "smc": MODE_SMC}

# stats layout written by the loop
STATS = ("entered", "first_unsafe_step", "last_outside_band", "max_abs_u", "min_level", "steps",
         "status", "first_F_step", "final_norm", "max_W0_increase_after_tf")
STATUS_OK, STATUS_NONFINITE, STATUS_SINGULAR, STATUS_CONVERGED, STATUS_UNSAFE_STOP = 0, 1, 2, 3, 4


def cache_dir():
    """Where generated modules live: ``$SSMC_CACHE_DIR`` or ``~/.cache/ssmc``."""
    d = os.environ.get("SSMC_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "ssmc")
    Path(d).mkdir(parents=True, exist_ok=True)
    return d


class _Printer(PythonCodePrinter):
    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "standard": "python3"})

    def _print_Rational(self, expr):  # keep floats: 4/5 -> 0.8 exactly as Python would divide
        return f"({expr.p}.0/{expr.q}.0)"


def _cse(exprs, subs):
    """Common subexpressions of ``exprs``: ``(reps, reduced)`` as sympy returns them."""
    exprs = [sp.sympify(e).xreplace(subs) for e in exprs]
    return sp.cse(exprs, symbols=sp.numbered_symbols("_c"), optimizations="basic")


def _block(exprs, targets, subs, indent="    "):
    """Lines computing ``targets[i] = exprs[i]`` with common subexpressions eliminated."""
    printer = _Printer()
    reps, reduced = _cse(exprs, subs)
    lines = [f"{indent}{printer.doprint(sym)} = {printer.doprint(val)}" for sym, val in reps]
    lines += [f"{indent}{tgt} = {printer.doprint(val)}" for tgt, val in zip(targets, reduced)]
    return lines


def _scalar_block(exprs, targets, subs, tag, indent, groups=None):
    """Like :func:`_block`, but for scalar targets inside the generated loop.

    The expressions are printed exactly as :func:`_block` prints them (same CSE, same operand
    order), then the CSE temporaries ``_cK`` are renamed ``_c<tag>K`` so that blocks pasted
    into one function cannot collide.  A target whose value is a bare number is wrapped in
    ``float()`` (the array version converted it on store).

    ``groups``: optional list of index lists partitioning ``targets``.  The result is then
    ``(shared, [lines of group 0, lines of group 1, ...])``: ``shared`` computes the temporaries
    more than one group needs, each group's lines only its own, so that any group can be
    emitted conditionally (after ``shared``).  Without ``groups``: one list of lines.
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
    shared = {s for s in deps if sum(s in nd for nd in needs) > 1}
    out = [[line for sym, line in rep_lines if sym in nd and sym not in shared] + [assign(i) for i in group]
           for group, nd in zip(groups, needs)]
    return [line for sym, line in rep_lines if sym in shared], out


def _energy_exprs(manifold, branch):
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


def _dyn_exprs(sys_):
    n, m = sys_.n, sys_.m
    return list(sys_.f) + [sys_.g[i, j] for i in range(n) for j in range(m)] + list(sys_.delta) + \
        [sys_.Delta_g[i, j] for i in range(m) for j in range(m)] + [sys_.rho]


def generate_source(manifold):
    """The module source for ``manifold`` (see module docstring)."""
    sys_ = manifold.system
    n, m = sys_.n, sys_.m
    xs = [sp.Symbol(f"_x{i}") for i in range(n)]
    tt = sp.Symbol("_t")
    subs = {s: x for s, x in zip(sys_.states, xs)}
    subs[t_symbol] = tt
    unpack = "    " + "; ".join(f"_x{i} = x[{i}]" for i in range(n))
    E = 2 + n + m + m * n
    DY = n + n * m + m + m * m + 1
    src = [
        '"""Generated by ssmc.codegen -- do not edit.  One Euler loop for one closed-loop problem."""',
        "import math",
        "import numpy as np",
        "from ssmc.codegen_runtime import jit",
        f"N = {n}",
        f"M = {m}",
        f"E_SIZE = {E}",
        f"DY_SIZE = {DY}",
        "",
    ]
    # the pieces as separate functions (array in, array out): for callers outside the loop
    # (the benchmark's right-hand side, debugging); run() below does not call them.
    dyn = _dyn_exprs(sys_)
    src += ["@jit", "def dyn(_t, x, out):", unpack]
    src += _block(dyn, [f"out[{k}]" for k in range(DY)], subs)
    src += ["", "@jit", "def energy_inner(x, out):", unpack]
    src += _block(_energy_exprs(manifold, "inner"), [f"out[{k}]" for k in range(E)], subs)
    src += ["", "@jit", "def energy_outer(x, out):", unpack]
    src += _block(_energy_exprs(manifold, "outer"), [f"out[{k}]" for k in range(E)], subs)
    cons = list(manifold.region.constraints)
    src += ["", "@jit", "def in_region(x):", unpack]
    src += _block(cons, [f"_r{k}" for k in range(len(cons))], subs)
    src += ["    return " + " and ".join(f"(_r{k} < 0.0)" for k in range(len(cons)))]
    src += ["", "@jit", "def unsafe_level(x):", unpack]
    src += _block([manifold.energy.cbf.unsafe.level], ["_d"], subs)
    src += ["    return _d", ""]
    # F membership used to record the first entry into F
    if manifold.F_kind == "X":
        src += ["F_LEVEL = -math.inf"]
    elif manifold.F_kind == "D0":
        src += ["F_LEVEL = 0.0"]
    else:
        src += [f"F_LEVEL = {-float(manifold.eta)!r}"]
    src += ["", _HELPERS]
    src += _loop_source(manifold, subs)
    return "\n".join(src) + "\n"


_HELPERS = r'''
@jit
def evaluate(x, e):
    """Fill e with [W0, B, grad W0 (N), sigma (M), J (M*N)]; return whether x is in X."""
    inX = in_region(x)
    if inX:
        energy_inner(x, e)
        ok = True
        for i in range(E_SIZE):
            if not math.isfinite(e[i]):
                ok = False
        if ok:
            return True
    energy_outer(x, e)
    return inX


@jit
def solve(A, b, out, a, r):
    """Solve A out = b (M x M); False if A is singular.  a, r: workspaces (M x M, M).

    M = 1 and M = 2 are closed forms (no work arrays touched); larger M uses Gaussian
    elimination with partial pivoting.  M is a module constant, so numba keeps one branch.
    """
    if M == 1:
        if not abs(A[0, 0]) > 1e-300:
            return False
        out[0] = b[0] / A[0, 0]
        return True
    if M == 2:
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        if not abs(det) > 1e-300:
            return False
        out[0] = (b[0] * A[1, 1] - A[0, 1] * b[1]) / det
        out[1] = (A[0, 0] * b[1] - A[1, 0] * b[0]) / det
        return True
    for i in range(M):
        r[i] = b[i]
        for j in range(M):
            a[i, j] = A[i, j]
    for c in range(M):
        p = c
        best = abs(a[c, c])
        for i in range(c + 1, M):
            if abs(a[i, c]) > best:
                best = abs(a[i, c])
                p = i
        if not best > 1e-300:
            return False
        if p != c:
            for j in range(M):
                tmp = a[c, j]
                a[c, j] = a[p, j]
                a[p, j] = tmp
            tmp = r[c]
            r[c] = r[p]
            r[p] = tmp
        for i in range(c + 1, M):
            fct = a[i, c] / a[c, c]
            for j in range(c, M):
                a[i, j] -= fct * a[c, j]
            r[i] -= fct * r[c]
    for i in range(M - 1, -1, -1):
        acc = r[i]
        for j in range(i + 1, M):
            acc -= a[i, j] * out[j]
        out[i] = acc / a[i, i]
    return True
'''


#: Largest M whose g0 solves are unrolled in closed form (M = 1, 2, as in solve()); larger M
#: calls solve() on work arrays.  Tests lower it to exercise the general path.
_CLOSED_FORM_M = 2

_POW2 = ["    _pow2 = False", "    _inv_one_mu = 0.0", "    if 1e-300 < abs(1.0 + mu) < 1e300:",
         "        _mant, _ex = math.frexp(1.0 + mu)", "        if abs(_mant) == 0.5:",
         "            _pow2 = True", "            _inv_one_mu = 1.0 / (1.0 + mu)"]


def _sum0(terms):
    """``0.0 + t0 + t1 + ...``: the order of ``acc = 0.0; for ...: acc += t``."""
    return " + ".join(["0.0"] + [f"{t}" for t in terms])


def _step_lines(manifold, subs, ind, *, loop):
    """One evaluation of the closed loop at (``_t``, ``_x0..``) as straight-line scalar code.

    Every quantity of the array template (``dy``, ``e``, ``g0``, ``u``...) is a scalar local
    ``_name{i}``; the loops over N and M are unrolled here, with the floating-point operations
    in exactly the order the array loops performed them, so the results are bit for bit the
    same.  ``loop=True`` adds the bookkeeping of :func:`run` (reaching band); a singular
    ``g0`` executes ``status = 2; steps = k; break`` there and ``return 2`` otherwise.
    """
    sys_ = manifold.system
    n, m = sys_.n, sys_.m
    N, M = range(n), range(m)
    E = 2 + n + m + m * n
    L = []
    a = L.append
    # f, g, rho every step; delta and Delta_g only when the disturbance is on
    f_t = [f"_f{i}" for i in N]
    g_t = [f"_g{i}_{j}" for i in N for j in M]
    dl_t = [f"_dl{j}" for j in M]
    dg_t = [f"_Dg{j}_{l}" for j in M for l in M]
    dyn_targets = f_t + g_t + dl_t + dg_t + ["_rho"]
    nf = n + n * m
    always = list(range(nf)) + [len(dyn_targets) - 1]
    dist = list(range(nf, nf + m + m * m))
    dyn_shared, (dyn_always, dyn_dist) = _scalar_block(_dyn_exprs(sys_), dyn_targets, subs, "d", ind,
                                                        groups=[always, dist])
    # f, g, rho first and in one basic block (LLVM then evaluates sin and cos of one argument
    # with a single sincos call); then what depends on t alone (disturbance, phi), only when used
    L += dyn_shared + dyn_always
    a(f"{ind}if use_dist:")
    L += ["    " + line for line in dyn_dist]
    a(f"{ind}if mode == 1 and _t < tf:")
    a(f"{ind}    _cos = math.cos(_t)")
    a(f"{ind}    _sin = math.sin(_t)")
    for j in M:
        a(f"{ind}    _phi{j} = _pa{j} + _pb{j} * _cos + _pc{j} * _sin")
        a(f"{ind}    _dphi{j} = -_pb{j} * _sin + _pc{j} * _cos")
    a(f"{ind}else:")
    for j in M:
        a(f"{ind}    _phi{j} = 0.0")
        a(f"{ind}    _dphi{j} = 0.0")
    # X membership and the energy quantities (inner branch unless outside X or non-finite)
    cons = list(manifold.region.constraints)
    L += _scalar_block(cons, [f"_r{k}" for k in range(len(cons))], subs, "r", ind)
    a(f"{ind}_inX = " + " and ".join(f"(_r{k} < 0.0)" for k in range(len(cons))))
    e_t = [f"_e{k}" for k in range(E)]
    a(f"{ind}_outer = True")
    a(f"{ind}if _inX:")
    L += _scalar_block(_energy_exprs(manifold, "inner"), e_t, subs, "i", ind + "    ")
    a(f"{ind}    if " + " and ".join(f"math.isfinite({v})" for v in e_t) + ":")
    a(f"{ind}        _outer = False")
    a(f"{ind}if _outer:")
    L += _scalar_block(_energy_exprs(manifold, "outer"), e_t, subs, "o", ind + "    ")
    G = [f"_e{2 + i}" for i in N]                       # grad W0
    S = [f"_e{2 + n + j}" for j in M]                   # sigma
    J = [[f"_e{2 + n + m + i * n + l}" for l in N] for i in M]
    g = [[f"_g{l}_{j}" for j in M] for l in N]
    if loop:
        a(f"{ind}W0 = _e0")
        a(f"{ind}# safety: the state must stay out of D = {{x in X : d(x) < 0}}")
        a(f"{ind}if _inX:")
        L += _scalar_block([manifold.energy.cbf.unsafe.level], ["lev"], subs, "u", ind + "    ")
        a(f"{ind}    if lev < min_level:")
        a(f"{ind}        min_level = lev")
        a(f"{ind}    if lev < 0.0 and entered == 0:")
        a(f"{ind}        entered = 1")
        a(f"{ind}        first_unsafe = k")
        a(f"{ind}    if first_F < 0 and W0 > F_LEVEL:")
        a(f"{ind}        first_F = k")
    # Sontag-like nominal control (Section IV), in a cancellation-free form
    a(f"{ind}# Sontag-like nominal control (Section IV), in a cancellation-free form")
    a(f"{ind}_a = " + _sum0(f"{G[i]} * _f{i}" for i in N))
    a(f"{ind}# b = grad W0 . g (equal to sigma when the manifold is built from W0, not when from V)")
    for j in M:
        a(f"{ind}_b{j} = " + _sum0(f"{G[i]} * {g[i][j]}" for i in N))
    a(f"{ind}_bb = " + _sum0(f"_b{j} * _b{j}" for j in M))
    a(f"{ind}if _bb > 0.0:")
    a(f"{ind}    _r = math.sqrt(_a * _a + gamma * _bb * _bb)")
    a(f"{ind}    if _a > 0.0:")
    a(f"{ind}        _num = _a + _r")
    a(f"{ind}    else:")
    a(f"{ind}        _num = gamma * _bb * _bb / (_r - _a)")
    for j in M:
        a(f"{ind}    _un{j} = -_num / _bb * _b{j}")
    a(f"{ind}else:")
    for j in M:
        a(f"{ind}    _un{j} = 0.0")
    a(f"{ind}gain = 0.0")
    a(f"{ind}_err = 0.0")
    for j in M:
        a(f"{ind}_u{j} = _un{j}")
    a(f"{ind}if mode != 0:")
    i2 = ind + "    "
    a(f"{i2}# g0 = (d sigma/dx) g")
    for i in M:
        for j in M:
            a(f"{i2}_gs{i}_{j} = " + _sum0(f"{J[i][l]} * {g[l][j]}" for l in N))
    a(f"{i2}# s = g0^T (sigma - phi): the transpose of the paper's row vector sigma_bar_sf")
    for j in M:
        a(f"{i2}_s{j} = " + _sum0(f"_gs{i}_{j} * ({S[i]} - _phi{i})" for i in M))
    a(f"{i2}# v = (d sigma/dx)(f + g u_nom)")
    for l in N:
        a(f"{i2}_fl{l} = " + " + ".join([f"_f{l}"] + [f"{g[l][j]} * _un{j}" for j in M]))
    for i in M:
        a(f"{i2}_v{i} = " + _sum0(f"{J[i][l]} * _fl{l}" for l in N))
    # w = g0^-1 v, z = g0^-1 dphi (the same matrix: one singularity test)
    fail = ["status = 2", "steps = k", "break"] if loop else ["return 2"]
    if m == 1 and _CLOSED_FORM_M >= 1:
        a(f"{i2}if not abs(_gs0_0) > 1e-300:")
        L += [f"{i2}    {s}" for s in fail]
        a(f"{i2}_w0 = _v0 / _gs0_0")
        a(f"{i2}_z0 = _dphi0 / _gs0_0")
    elif m == 2 and _CLOSED_FORM_M >= 2:
        a(f"{i2}_det = _gs0_0 * _gs1_1 - _gs0_1 * _gs1_0")
        a(f"{i2}if not abs(_det) > 1e-300:")
        L += [f"{i2}    {s}" for s in fail]
        for o, b in (("_w", "_v"), ("_z", "_dphi")):
            a(f"{i2}{o}0 = ({b}0 * _gs1_1 - _gs0_1 * {b}1) / _det")
            a(f"{i2}{o}1 = (_gs0_0 * {b}1 - _gs1_0 * {b}0) / _det")
    else:   # general M: Gaussian elimination on work arrays allocated outside the loop
        for i in M:
            for j in M:
                a(f"{i2}_A[{i}, {j}] = _gs{i}_{j}")
        for o, b in (("_w", "_v"), ("_z", "_dphi")):
            for j in M:
                a(f"{i2}_rhs[{j}] = {b}{j}")
            a(f"{i2}if not solve(_A, _rhs, _sol, _wa, _wr):")
            L += [f"{i2}    {s}" for s in fail]
            for j in M:
                a(f"{i2}{o}{j} = _sol[{j}]")
    for j in M:
        a(f"{i2}_err += ({S[j]} - _phi{j}) ** 2")
    # Euclidean norms ||w||, ||z||, ||u_nom||, ||s|| (on the step's critical path)
    for nm, v in (("w", "_w"), ("z", "_z"), ("un", "_un"), ("s", "_s")):
        if m == 1:
            # sqrt(0.0 + v*v) == |v| exactly in binary64 with rounding to nearest unless v*v
            # under- or overflows (Boldo 2015); outside that range take the square root
            a(f"{i2}_q{nm} = abs({v}0)")
            a(f"{i2}if not 1e-150 < _q{nm} < 1e150:")
            a(f"{i2}    _q{nm} = math.sqrt(0.0 + {v}0 * {v}0)")
        else:
            a(f"{i2}_q{nm} = math.sqrt(" + _sum0(f"{v}{j} * {v}{j}" for j in M) + ")")
    a(f"{i2}_ng = " + _sum0(f"_gs{i}_{j} * _gs{i}_{j}" for j in M for i in M))
    a(f"{i2}_rho0 = _qw + eps * _qun + _rho")
    a(f"{i2}if _pow2:   # 1 + mu = 2^k: dividing and multiplying by 2^-k give the same double")
    a(f"{i2}    gain = (_rho0 + _qz + q) * _inv_one_mu")
    a(f"{i2}else:")
    a(f"{i2}    gain = (_rho0 + _qz + q) / (1.0 + mu)")
    a(f"{i2}_ns = _qs")
    a(f"{i2}_err = math.sqrt(_err)")
    a(f"{i2}_den = _ns if _ns > bl else bl")
    a(f"{i2}if _den > 0.0:")
    for j in M:
        a(f"{i2}    _u{j} = _un{j} - gain * _s{j} / _den")
    if loop:
        a(f"{i2}# reaching: sigma - phi inside the band one Euler step can cross")
        a(f"{i2}if _err > band_factor * dt * math.sqrt(_ng) * gain:")
        a(f"{i2}    last_out = k")
    return L


def _xdot_lines(manifold, ind):
    """x' = f + g ((I + Delta_g) u + delta) into ``_xd0..``."""
    n, m = manifold.system.n, manifold.system.m
    L = [f"{ind}if use_dist:"]
    for j in range(m):
        L.append(f"{ind}    _tmp{j} = " + " + ".join([f"_u{j}", f"_dl{j}"] + [f"_Dg{j}_{l} * _u{l}" for l in range(m)]))
    L.append(f"{ind}else:")
    for j in range(m):
        L.append(f"{ind}    _tmp{j} = _u{j}")
    for i in range(n):
        L.append(f"{ind}_xd{i} = " + " + ".join([f"_f{i}"] + [f"_g{i}_{j} * _tmp{j}" for j in range(m)]))
    return L


def _loop_source(manifold, subs):
    n, m = manifold.system.n, manifold.system.m
    N, M = range(n), range(m)
    ind = "        "
    step = _step_lines(manifold, subs, ind, loop=True)
    xdot = _xdot_lines(manifold, ind)
    L = ["", "@jit",
         "def run(x0, dt, nsteps, mode, pa, pb, pc, tf, q, gamma, eps, mu, use_dist, bl, band_factor,",
         "        rec_every, stop_unsafe, conv_tol, X_rec, U_rec, UN_rec, S_rec, P_rec, W_rec, B_rec, K_rec, stats):",
         '    """Forward Euler on the closed loop; see ssmc.simulate for the meaning of every argument.',
         "",
         "    Straight-line scalar code generated by ssmc.codegen: no calls, no arrays and no",
         '    allocation inside the loop; every step is checked, every rec_every-th one recorded."""',
         "    x = x0.copy()"]
    L += [f"    _x{i} = x[{i}]" for i in N]
    L += [f"    _pa{j} = pa[{j}]; _pb{j} = pb[{j}]; _pc{j} = pc[{j}]" for j in M]
    L += _POW2
    if m > _CLOSED_FORM_M:
        L += ["    _A = np.zeros((M, M))", "    _rhs = np.zeros(M)", "    _sol = np.zeros(M)",
              "    _wa = np.zeros((M, M))", "    _wr = np.zeros(M)"]
    L += [f"    _phi{j} = 0.0" for j in M]   # stays 0 (and is recorded as 0) for the nominal controller
    L += ["    entered = 0", "    first_unsafe = -1", "    first_F = -1", "    last_out = -1", "    max_u = 0.0",
          "    min_level = math.inf", "    status = 0", "    steps = 0", "    max_rise = -math.inf",
          "    W_prev = math.nan", "    rec_next = 0", "    ri = 0",
          "    for k in range(nsteps + 1):",
          f"{ind}_t = k * dt"]
    L += step
    for j in M:
        L += [f"{ind}if abs(_u{j}) > max_u:", f"{ind}    max_u = abs(_u{j})"]
    L += [f"{ind}# Theorem 1: W0 decreases from t_f on (the largest one-step rise is recorded)",
          f"{ind}if k > 0 and _t >= tf and W0 - W_prev > max_rise:",
          f"{ind}    max_rise = W0 - W_prev",
          f"{ind}W_prev = W0",
          f"{ind}if k == rec_next:   # k % rec_every == 0, without a division per step"]
    i2 = ind + "    "
    L += [f"{i2}X_rec[ri, {i}] = _x{i}" for i in N]
    for j in M:
        L += [f"{i2}U_rec[ri, {j}] = _u{j}", f"{i2}UN_rec[ri, {j}] = _un{j}", f"{i2}S_rec[ri, {j}] = _e{2 + n + j}",
              f"{i2}P_rec[ri, {j}] = _phi{j}"]
    L += [f"{i2}W_rec[ri] = W0", f"{i2}B_rec[ri] = _e1", f"{i2}K_rec[ri] = gain",
          f"{i2}ri += 1", f"{i2}rec_next += rec_every",
          f"{ind}steps = k",
          f"{ind}if k == nsteps:", f"{ind}    break",
          f"{ind}if stop_unsafe and entered == 1:", f"{ind}    status = 4", f"{ind}    break",
          f"{ind}if conv_tol > 0.0:",
          f"{ind}    _nx = " + _sum0(f"_x{i} * _x{i}" for i in N),
          f"{ind}    if math.sqrt(_nx) < conv_tol:", f"{ind}        status = 3", f"{ind}        break",
          f"{ind}# x' = f + g ((I + Delta_g) u + delta)"]
    L += xdot
    L += [f"{ind}_x{i} = _x{i} + dt * _xd{i}" for i in N]
    L += [f"{ind}if not (" + " and ".join(f"math.isfinite(_x{i})" for i in N) + "):",
          f"{ind}    status = 1", f"{ind}    steps = k + 1", f"{ind}    break"]
    L += [f"    x[{i}] = _x{i}" for i in N]
    L += ["    _nx = " + _sum0(f"_x{i} * _x{i}" for i in N),
          "    stats[0] = entered", "    stats[1] = first_unsafe", "    stats[2] = last_out", "    stats[3] = max_u",
          "    stats[4] = min_level", "    stats[5] = steps", "    stats[6] = status", "    stats[7] = first_F",
          "    stats[8] = math.sqrt(_nx)", "    stats[9] = max_rise", "    return x", ""]
    # the same closed loop as a vector field (for other integrators: see benchmarks/simulate.py)
    ind = "    "
    step = _step_lines(manifold, subs, ind, loop=False)
    L += ["", "@jit",
          "def closed_loop(_t, x, mode, pa, pb, pc, tf, q, gamma, eps, mu, use_dist, bl, xdot, u):",
          '    """The closed-loop vector field of run() at (t, x) into xdot (and the control into u);',
          '    returns 0, or 2 if g0 is singular."""']
    L += [f"    _x{i} = x[{i}]" for i in N]
    L += [f"    _pa{j} = pa[{j}]; _pb{j} = pb[{j}]; _pc{j} = pc[{j}]" for j in M]
    L += _POW2
    if m > _CLOSED_FORM_M:
        L += ["    _A = np.zeros((M, M))", "    _rhs = np.zeros(M)", "    _sol = np.zeros(M)",
              "    _wa = np.zeros((M, M))", "    _wr = np.zeros(M)"]
    L += step
    L += _xdot_lines(manifold, ind)
    L += [f"    xdot[{i}] = _xd{i}" for i in N]
    L += [f"    u[{j}] = _u{j}" for j in M]
    L += ["    return 0", ""]
    return L


def _import(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


_LOADED = {}


#: This file as it was when imported: the key must describe the generator that is running, not a
#: later edit of the file (another process would otherwise store old output under the new key).
_THIS_SOURCE = Path(__file__).read_text()


def model_key(manifold):
    """A hash of everything the generated module depends on: the expressions, ``F`` and this file."""
    sys_ = manifold.system
    e = manifold.energy
    parts = [_THIS_SOURCE, TEMPLATE_VERSION]
    parts += [sp.srepr(v) for v in (sys_.f, sys_.g, sys_.delta, sys_.Delta_g, sys_.rho, tuple(sys_.states))]
    parts += [sp.srepr(v) for v in (e.split.inner, e.split.outer, e.cbf.split.inner, e.cbf.split.outer,
                                    e.cbf.unsafe.level, tuple(manifold.region.constraints))]
    parts += [manifold.F_kind, repr(manifold.eta), manifold.sigma_from, sp.srepr(manifold.sigma.inner),
              sp.srepr(manifold.sigma.outer)]
    return hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:20]


def load(manifold, backend="numba"):
    """The generated module for ``manifold``; ``backend`` is ``"numba"`` or ``"python"``."""
    if backend not in ("numba", "python"):
        raise ValueError(f"backend: expected 'numba' or 'python', got {backend!r}")
    digest = model_key(manifold)
    key = (digest, backend)
    if key in _LOADED:
        return _LOADED[key]
    d = Path(cache_dir())
    fname = f"ssmc_model_{digest}_{backend}"
    path = d / f"{fname}.py"
    if not path.exists():
        header = "from ssmc.codegen_runtime import jit_numba as jit\n" if backend == "numba" else \
            "from ssmc.codegen_runtime import jit_python as jit\n"
        body = generate_source(manifold).replace("from ssmc.codegen_runtime import jit\n", header)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(body)
        os.replace(tmp, path)
    mod = _import(path, fname)
    _LOADED[key] = mod
    return mod
