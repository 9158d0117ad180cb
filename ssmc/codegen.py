"""The sympy -> numeric bridge: generate the closed-loop Euler integrator as a Python module.

For one :class:`~ssmc.manifold.SafeManifold` (system + energy + ``F``) this module prints every
expression the loop needs (``f``, ``g``, ``delta``, ``Delta_g``, ``rho``, ``W0``, ``B``,
``grad W0``, ``sigma``, ``d sigma/dx``, the region and unsafe-set tests) with common
subexpressions eliminated, pastes them into the template :mod:`ssmc.loop_template` and writes
the result to a module file named by a hash of the expressions, this file and the template.
The same source is imported twice:

* with ``jit = numba.njit(cache=True)`` -- the compiled integrator (numba caches only functions
  defined in files, which is why the code is written to disk; the cache survives processes);
* with ``jit = identity`` -- the *same* loop as plain Python, used as the reference and in the
  benchmark.

Nothing here re-types a formula: every expression comes from the symbolic core, and the fixed
part of the loop (signatures, initialisation, the loop skeleton, the stop logic, the
statistics, the helpers ``evaluate`` and ``solve``, and the Sontag-like law
:func:`~ssmc.loop_template.sontag_numerator`) is the template's Python text.  Here are only the
dimension-dependent lines, one snippet per ``# @insert NAME`` marker of the template.

How the loop is written (performance; the numbers are in the README's Performance section):
``run()`` is straight-line scalar code -- every vector of the step (``f``, ``g``, ``W0`` and its
gradient, ``sigma``, ``g0``, ``u``...) is a set of local floats and every loop over ``N`` and
``M`` is unrolled here, in Python, with the floating-point operations in the order of the
original array loops, so the results are bit for bit those of the array version.  There are no
arrays inside the step and no calls but the scalar ``sontag_numerator``, which the compiler
inlines: passing arrays between compiled functions costs an atomic reference-count increment
and decrement per argument and call, which was ~40% of the step.  Work that does not depend on
the state (the disturbance, ``phi``) is done only when needed, the region test once per step,
and recording needs no division per step.  The array functions (``dyn``, ``energy_inner``,
``evaluate``...) are still generated for callers outside the loop, and ``closed_loop()`` is the
loop's step as a vector field (for other integrators), made of the same template block.
"""
from __future__ import annotations

import ast
import errno
import hashlib
import importlib.util
import os
import re
import shutil
import sys
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from . import digits
from .systems import t as t_symbol
from .errors import SSMCError

#: Bump when the template changes so stale cached modules are never used.
TEMPLATE_VERSION = "12"

MODE_NOMINAL, MODE_ROBUST, MODE_SMC = 0, 1, 2
MODES = {"nominal": MODE_NOMINAL, "robust": MODE_ROBUST, "smc": MODE_SMC}

# stats layout written by the loop
STATS = ("entered", "first_unsafe_step", "last_outside_band", "max_abs_u", "min_level", "steps",
         "status", "first_F_step", "final_norm", "max_W0_increase_after_tf",
         "max_delta_excess", "delta_excess_step", "max_Delta_g_excess", "Delta_g_excess_step",
         "max_mu_excess", "mu_excess_step", "path_since_record", "min_abs_det_g0", "min_abs_det_g0_step",
         "det_g0_sign_change_step", "abs_det_g0_start", "tail_moved")
#: The local of run() that each entry of STATS is read from.
_STATS_LOCALS = {"entered": "entered", "first_unsafe_step": "first_unsafe", "last_outside_band": "last_out",
                 "max_abs_u": "max_u", "min_level": "min_level", "steps": "steps", "status": "status",
                 "first_F_step": "first_F", "final_norm": "math.sqrt(_nx)", "max_W0_increase_after_tf": "max_rise",
                 "max_delta_excess": "max_dexc", "delta_excess_step": "dexc_step",
                 "max_Delta_g_excess": "max_gexc", "Delta_g_excess_step": "gexc_step",
                 "max_mu_excess": "max_mexc", "mu_excess_step": "mexc_step", "path_since_record": "_path",
                 "min_abs_det_g0": "g0_min", "min_abs_det_g0_step": "g0_min_step",
                 "det_g0_sign_change_step": "g0_flip", "abs_det_g0_start": "g0_start",
                 "tail_moved": "tail_moved"}
#: Why the loop stopped: at the horizon, a non-finite state, a singular g0, ||x|| < conv_tol
#: (early stop), entry into D (early stop), or the state left the divergence box.
STATUS_OK, STATUS_NONFINITE, STATUS_SINGULAR, STATUS_CONVERGED, STATUS_UNSAFE_STOP, STATUS_DIVERGED = 0, 1, 2, 3, 4, 5
#: The statuses of a run that failed (its last state is not followed by the summary's search).
FAILED_STATUSES = (STATUS_NONFINITE, STATUS_SINGULAR, STATUS_DIVERGED)


class ModuleCache:
    """What this process keeps of the generated code, so that each model is loaded once.

    Attributes
    ----------
    modules : dict
        ``(model key, backend) -> module``: the generated modules loaded (or installed) so far.
    drivers : dict
        ``model module name -> run_batch``: the parallel drivers built by :mod:`ssmc.batch`.
    fallback : dict
        ``cache directory -> private temporary directory`` for a cache that could not be used.

    :meth:`clear` forgets all three, so that the next load looks at the cache directory (and
    verifies what it finds) afresh.
    """

    def __init__(self):
        self.modules, self.drivers, self.fallback = {}, {}, {}

    def clear(self):
        """Forget every loaded module, driver and fallback directory of this process."""
        self.modules.clear()
        self.drivers.clear()
        self.fallback.clear()


#: The one :class:`ModuleCache` of this process.
cache = ModuleCache()


def notice(message):
    """One line on stderr (the cache's repairs and fallbacks; never a traceback)."""
    print(f"ssmc: {message}", file=sys.stderr)


#: A cache directory with less free space than this is not used: a generated module and numba's
#: compilations of it take a few MiB, and a write cut by a full disk must never be the outcome.
MIN_FREE_BYTES = 64 * 2 ** 20


def _cache_home():
    return os.environ.get("SSMC_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "ssmc")


def cache_dir():
    """Where generated modules live: ``$SSMC_CACHE_DIR`` or ``~/.cache/ssmc``, created if it is
    missing (also when it vanished during a run).  If it cannot be created or written (a
    read-only place, a file in its way, a HOME that cannot be written) or has less than
    :data:`MIN_FREE_BYTES` free, a private temporary directory is used instead, with a one-line
    notice."""
    d = _cache_home()
    if d in cache.fallback:
        return cache.fallback[d]
    try:
        if os.path.exists(d) and not os.path.isdir(d):
            raise NotADirectoryError(errno.ENOTDIR, "a file is in its place")
        Path(d).mkdir(parents=True, exist_ok=True)
        probe = Path(d) / f".probe{os.getpid()}"
        probe.write_text("")
        probe.unlink()
        free = shutil.disk_usage(d).free
        if free < MIN_FREE_BYTES:
            raise OSError(errno.ENOSPC, f"only {free // 1024} KiB free, {MIN_FREE_BYTES // 2 ** 20} MiB needed")
        return d
    except OSError as exc:
        return _fall_back(d, exc)


def _fall_back(d, exc):
    """Use a private temporary directory instead of the cache directory ``d`` for this process."""
    from .files import private_tempdir

    alt = private_tempdir("ssmc-cache-", f"cache directory {d}")
    notice(f"cache directory {d} is not usable ({exc.strerror or exc}); using {alt} for this process")
    cache.fallback[d] = alt
    return alt


_HASH_LINE = "# ssmc-source-sha256: "


def _sealed(body):
    """``body`` with a first line carrying the hash of the rest (verified before every import)."""
    return _HASH_LINE + hashlib.sha256(body.encode()).hexdigest() + "\n" + body


def verified(path):
    """Whether the module file at ``path`` is complete: its first line's hash matches the rest."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return False
    head, _, body = text.partition("\n")
    return head.startswith(_HASH_LINE) and head[len(_HASH_LINE):] == hashlib.sha256(body.encode()).hexdigest()


def call_compiled(fn, *args, also=()):
    """Call ``fn``, a function of a generated module; if it is compiled and its first call fails
    while numba loads its on-disk cache (a damaged ``.nbi``/``.nbc`` file), drop numba's cached
    compilations of its module (and of the modules in ``also``) and call it again, once, with a
    one-line notice.  A failure that repeats is a real error and is raised."""
    try:
        return fn(*args)
    except Exception as exc:
        if not hasattr(fn, "py_func"):     # interpreted: nothing cached to drop
            raise
        import inspect

        paths = [Path(inspect.getsourcefile(fn.py_func))] + [Path(p) for p in also]
        notice(f"numba's cache of {paths[0].name} did not load ({type(exc).__name__}: {exc}); recompiled")
        for p in paths:
            _drop_numba_cache(p)
        return fn(*args)


def _drop_numba_cache(path):
    """Remove numba's cached compilations of the module at ``path`` (they belong to its source)."""
    pycache = path.parent / "__pycache__"
    for f in pycache.glob(path.stem + ".*"):
        try:
            f.unlink()
        except OSError:
            pass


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


#: The template the generated module is written from, as it was when this module was imported
#: (like :data:`_THIS_SOURCE`, it is part of the cache key).
_TEMPLATE_PATH = Path(__file__).with_name("loop_template.py")
TEMPLATE_SOURCE = _TEMPLATE_PATH.read_text()

#: The first line of every generated module; ``load`` swaps the import for the backend's.
_HEADER = ['"""Generated by ssmc.codegen from ssmc/loop_template.py -- do not edit.  One Euler loop for one '
           'closed-loop problem."""']
_JIT_IMPORT = "from ssmc.codegen_runtime import jit"
_TEMPLATE_JIT_IMPORT = "from ssmc.codegen_runtime import jit_python as jit"
_CONSTANTS = ("N", "M", "E_SIZE", "DY_SIZE", "F_LEVEL")

_INSERT = re.compile(r"^(?P<ind>[ ]*)(?P<pass>pass[ ]+)?# @insert (?P<name>\w+)[ ]*$")
_BLOCK = re.compile(r"^(?P<ind>[ ]*)# @(?P<kind>begin|end) (?P<name>\w+)[ ]*$")


def generate_source(manifold):
    """The module source for ``manifold``: :mod:`ssmc.loop_template` filled in (see its docstring)."""
    sys_ = manifold.system
    n, m = sys_.n, sys_.m
    xs = [sp.Symbol(f"_x{i}") for i in range(n)]
    subs = {s: x for s, x in zip(sys_.states, xs)}
    subs[t_symbol] = sp.Symbol("_t")
    E = 2 + n + m + m * n
    DY = n + n * m + m + m * m + 1
    if manifold.F_kind == "X":       # F membership, used to record the first entry into F
        f_level = "-math.inf"
    elif manifold.F_kind == "D0":
        f_level = "0.0"
    else:
        f_level = repr(-float(manifold.eta))
    constants = {"N": str(n), "M": str(m), "E_SIZE": str(E), "DY_SIZE": str(DY), "F_LEVEL": f_level}
    return fill_template(TEMPLATE_SOURCE, constants, _snippets(manifold, subs))


def fill_template(template, constants, snippets):
    """``template`` with its docstring, ``jit`` import and constants replaced and every marker
    expanded (see :mod:`ssmc.loop_template`)."""
    tree = ast.parse(template)
    first = tree.body[0]
    lines = template.splitlines()
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        lines = lines[first.end_lineno:]
    seen = set()
    for i, line in enumerate(lines):
        if line == _TEMPLATE_JIT_IMPORT:
            lines[i] = _JIT_IMPORT
            seen.add("jit")
        name = line.split(" = ", 1)[0]
        if name in constants and line.startswith(name + " = "):
            if name in seen:
                raise SSMCError(f"loop template: {name} is assigned twice")
            lines[i] = f"{name} = {constants[name]}"
            seen.add(name)
    missing = {"jit", *constants} - seen
    if missing:
        raise SSMCError(f"loop template: no line for {', '.join(sorted(missing))}")
    # blocks: the lines between "# @begin NAME" and "# @end NAME", dedented
    blocks, stack = {}, []
    for line in lines:
        mb = _BLOCK.match(line)
        if mb and mb["kind"] == "begin":
            stack.append((mb["name"], len(mb["ind"]), []))
            continue
        if mb:
            name, ind, body = stack.pop()
            if name != mb["name"]:
                raise SSMCError(f"loop template: '# @end {mb['name']}' closes '# @begin {name}'")
            blocks[name] = (ind, body)
            continue
        for _, ind, body in stack:
            body.append(line)
    if stack:
        raise SSMCError(f"loop template: '# @begin {stack[-1][0]}' is not closed")
    if set(blocks) & set(snippets):
        raise SSMCError(f"loop template: block and snippet names collide: {set(blocks) & set(snippets)}")
    used = set()

    def expand(src, shift):
        """``src`` with markers expanded; ``shift`` characters of indentation removed first."""
        out = []
        for line in src:
            if _BLOCK.match(line):
                continue
            line = line[shift:] if line[:shift].strip() == "" else line.lstrip()
            mi = _INSERT.match(line)
            if not mi:
                out.append(line)
                continue
            ind, name = mi["ind"], mi["name"]
            if name in blocks:
                bind, body = blocks[name]
                new = [ind + s if s else s for s in expand(body, bind)]
            elif name in snippets:
                new = [ind + s for s in snippets[name]]
            else:
                raise SSMCError(f"loop template: no snippet or block named {name!r}")
            used.add(name)
            if not new and mi["pass"]:
                new = [ind + "pass"]
            out += new
        return out

    body = expand(lines, 0)
    unused = set(snippets) - used
    if unused:
        raise SSMCError(f"loop template: generated snippets never inserted: {', '.join(sorted(unused))}")
    return "\n".join(_HEADER + body).rstrip("\n") + "\n"


#: Largest M whose g0 solves are unrolled in closed form (M = 1, 2, as in solve()); larger M
#: calls solve() on work arrays.  Tests lower it to exercise the general path.
CLOSED_FORM_M = 2


def _sum0(terms):
    """``0.0 + t0 + t1 + ...``: the order of ``acc = 0.0; for ...: acc += t``."""
    return " + ".join(["0.0"] + [f"{t}" for t in terms])


def _functions(manifold, subs):
    """The array functions ``dyn``, ``energy_inner``, ``energy_outer``, ``in_region`` and
    ``unsafe_level`` (for callers outside the loop; ``run`` does not call them)."""
    sys_ = manifold.system
    n, m = sys_.n, sys_.m
    E = 2 + n + m + m * n
    DY = n + n * m + m + m * m + 1
    unpack = "    " + "; ".join(f"_x{i} = x[{i}]" for i in range(n))
    src = ["@jit", "def dyn(_t, x, out):", unpack]
    src += _block(_dyn_exprs(sys_), [f"out[{k}]" for k in range(DY)], subs)
    src += ["", "", "@jit", "def energy_inner(x, out):", unpack]
    src += _block(_energy_exprs(manifold, "inner"), [f"out[{k}]" for k in range(E)], subs)
    src += ["", "", "@jit", "def energy_outer(x, out):", unpack]
    src += _block(_energy_exprs(manifold, "outer"), [f"out[{k}]" for k in range(E)], subs)
    cons = list(manifold.region.constraints)
    src += ["", "", "@jit", "def in_region(x):", unpack]
    src += _block(cons, [f"_r{k}" for k in range(len(cons))], subs)
    src += ["    return " + " and ".join(f"(_r{k} < 0.0)" for k in range(len(cons)))]
    src += ["", "", "@jit", "def unsafe_level(x):", unpack]
    src += _block([manifold.energy.cbf.unsafe.level], ["_d"], subs)
    src += ["    return _d"]
    return src


def _snippets(manifold, subs):
    """The generated lines for every ``# @insert NAME`` of the template, by name.

    Every vector of the step (``f``, ``g``, ``W0`` and its gradient, ``sigma``, ``g0``, ``u``...)
    is a set of scalar locals ``_name{i}`` and every loop over N and M is unrolled here, with the
    floating-point operations in exactly the order of the original array loops, so the results
    are bit for bit those of the array version.  Lines are unindented (the marker's indentation
    is added).
    """
    sys_ = manifold.system
    n, m = sys_.n, sys_.m
    N, M = range(n), range(m)
    E = 2 + n + m + m * n
    S = {}
    S["functions"] = _functions(manifold, subs)
    S["load_state"] = [f"_x{i} = x[{i}]" for i in N]
    S["load_phi"] = [f"_pa{j} = pa[{j}]; _pb{j} = pb[{j}]; _pc{j} = pc[{j}]" for j in M]
    S["load_box"] = [f"_dlo{i} = div_lo[{i}]; _dhi{i} = div_hi[{i}]" for i in N]
    S["in_box"] = ["_in_box = " + " and ".join(f"(_dlo{i} < _x{i} < _dhi{i})" for i in N)]
    # ||delta|| - rho, ||Delta_g||_F - eps (the Frobenius norm bounds the spectral norm; equal for
    # m = 1) and mu - (a lower bound of lambda_min of the symmetric part: exact for m = 1,
    # Gershgorin's for m > 1)
    if m == 1:
        L = ["_dexc = abs(_dl0) - _rho", "_gexc = abs(_Dg0_0) - eps", "_mexc = mu - _Dg0_0"]
    else:
        L = ["_dexc = math.sqrt(" + _sum0(f"_dl{j} * _dl{j}" for j in M) + ") - _rho",
             "_gexc = math.sqrt(" + _sum0(f"_Dg{j}_{l} * _Dg{j}_{l}" for j in M for l in M) + ") - eps"]
        for j in M:
            off = " + ".join(f"abs(0.5 * (_Dg{j}_{l} + _Dg{l}_{j}))" for l in M if l != j)
            L.append(f"_gl{j} = _Dg{j}_{j} - ({off})")
        L.append("_mexc = mu - min(" + ", ".join(f"_gl{j}" for j in M) + ")")
    S["disturbance_bounds"] = L
    S["work_arrays"] = (["_A = np.zeros((M, M))", "_rhs = np.zeros(M)", "_sol = np.zeros(M)",
                         "_wa = np.zeros((M, M))", "_wr = np.zeros(M)", "_wd = np.zeros((M, M))"] if m > CLOSED_FORM_M else [])
    # f, g, rho every step; delta and Delta_g only when the disturbance is on
    f_t = [f"_f{i}" for i in N]
    g_t = [f"_g{i}_{j}" for i in N for j in M]
    dl_t = [f"_dl{j}" for j in M]
    dg_t = [f"_Dg{j}_{l}" for j in M for l in M]
    dyn_targets = f_t + g_t + dl_t + dg_t + ["_rho"]
    nf = n + n * m
    always = list(range(nf)) + [len(dyn_targets) - 1]
    dist = list(range(nf, nf + m + m * m))
    dyn_shared, (dyn_always, dyn_dist) = _scalar_block(_dyn_exprs(sys_), dyn_targets, subs, "d", "",
                                                        groups=[always, dist])
    S["dynamics"] = dyn_shared + dyn_always
    S["disturbance"] = dyn_dist
    # the disturbance scale (1.0: delta as given, and the same doubles: x * 1.0 == x)
    S["disturbance_scale"] = [f"_dl{j} = _dl{j} * dist_scale" for j in M]
    S["phi"] = [line for j in M for line in (f"_phi{j} = _pa{j} + _pb{j} * _cos + _pc{j} * _sin",
                                             f"_dphi{j} = -_pb{j} * _sin + _pc{j} * _cos")]
    S["phi_zero"] = [line for j in M for line in (f"_phi{j} = 0.0", f"_dphi{j} = 0.0")]
    cons = list(manifold.region.constraints)
    S["region"] = _scalar_block(cons, [f"_r{k}" for k in range(len(cons))], subs, "r", "") + \
        ["_inX = " + " and ".join(f"(_r{k} < 0.0)" for k in range(len(cons)))]
    e_t = [f"_e{k}" for k in range(E)]
    S["inner_branch"] = _scalar_block(_energy_exprs(manifold, "inner"), e_t, subs, "i", "") + \
        ["_inner_finite = " + " and ".join(f"math.isfinite({v})" for v in e_t)]
    S["outer_branch"] = _scalar_block(_energy_exprs(manifold, "outer"), e_t, subs, "o", "")
    S["unsafe_level"] = _scalar_block([manifold.energy.cbf.unsafe.level], ["lev"], subs, "u", "")
    G = [f"_e{2 + i}" for i in N]                       # grad W0
    Sg = [f"_e{2 + n + j}" for j in M]                  # sigma
    J = [[f"_e{2 + n + m + i * n + l}" for l in N] for i in M]
    g = [[f"_g{l}_{j}" for j in M] for l in N]
    S["sontag_terms"] = (["_a = " + _sum0(f"{G[i]} * _f{i}" for i in N)]
                         + [f"_b{j} = " + _sum0(f"{G[i]} * {g[i][j]}" for i in N) for j in M]
                         + ["_bb = " + _sum0(f"_b{j} * _b{j}" for j in M)])
    S["u_nom"] = [f"_un{j} = -_num / _bb * _b{j}" for j in M]
    S["u_nom_zero"] = [f"_un{j} = 0.0" for j in M]
    S["u_is_u_nom"] = [f"_u{j} = _un{j}" for j in M]
    L = [f"_gs{i}_{j} = " + _sum0(f"{J[i][l]} * {g[l][j]}" for l in N) for i in M for j in M]
    L += [f"_s{j} = " + _sum0(f"_gs{i}_{j} * ({Sg[i]} - _phi{i})" for i in M) for j in M]
    L += [f"_fl{l} = " + " + ".join([f"_f{l}"] + [f"{g[l][j]} * _un{j}" for j in M]) for l in N]
    L += [f"_v{i} = " + _sum0(f"{J[i][l]} * _fl{l}" for l in N) for i in M]
    S["g0_s_v"] = L
    # w = g0^-1 v, z = g0^-1 dphi
    if m == 1 and CLOSED_FORM_M >= 1:
        S["g0_singular"] = ["_singular = not abs(_gs0_0) > 1e-300"]
        S["g0_det"] = ["_gdet = _gs0_0"]
        S["g0_solve"] = ["_w0 = _v0 / _gs0_0", "_z0 = _dphi0 / _gs0_0"]
    elif m == 2 and CLOSED_FORM_M >= 2:
        S["g0_singular"] = ["_det = _gs0_0 * _gs1_1 - _gs0_1 * _gs1_0", "_singular = not abs(_det) > 1e-300"]
        S["g0_det"] = ["_gdet = _det"]
        S["g0_solve"] = [line for o, b in (("_w", "_v"), ("_z", "_dphi"))
                         for line in (f"{o}0 = ({b}0 * _gs1_1 - _gs0_1 * {b}1) / _det",
                                      f"{o}1 = (_gs0_0 * {b}1 - _gs1_0 * {b}0) / _det")]
    else:   # general M: Gaussian elimination on work arrays allocated outside the loop
        S["g0_singular"] = ([f"_A[{i}, {j}] = _gs{i}_{j}" for i in M for j in M]
                            + [f"_rhs[{j}] = _v{j}" for j in M]
                            + ["_singular = not solve(_A, _rhs, _sol, _wa, _wr)"])
        S["g0_det"] = ["_gdet = det(_A, _wd)"]
        S["g0_solve"] = ([f"_w{j} = _sol[{j}]" for j in M] + [f"_rhs[{j}] = _dphi{j}" for j in M]
                         + ["solve(_A, _rhs, _sol, _wa, _wr)   # the same A: not singular either"]
                         + [f"_z{j} = _sol[{j}]" for j in M])
    L = [f"_err += ({Sg[j]} - _phi{j}) ** 2" for j in M]
    for nm, v in (("w", "_w"), ("z", "_z"), ("un", "_un"), ("s", "_s")):
        if m == 1:
            # sqrt(0.0 + v*v) == |v| exactly in binary64 with rounding to nearest unless v*v
            # under- or overflows (Boldo 2015); outside that range take the square root
            L += [f"_q{nm} = abs({v}0)", f"if not 1e-150 < _q{nm} < 1e150:",
                  f"    _q{nm} = math.sqrt(0.0 + {v}0 * {v}0)"]
        else:
            L.append(f"_q{nm} = math.sqrt(" + _sum0(f"{v}{j} * {v}{j}" for j in M) + ")")
    L.append("_ng = " + _sum0(f"_gs{i}_{j} * _gs{i}_{j}" for j in M for i in M))
    S["norms"] = L
    S["u_robust"] = [f"_u{j} = _un{j} - gain * _s{j} / _den" for j in M]
    S["max_u"] = [line for j in M for line in (f"if abs(_u{j}) > max_u:", f"    max_u = abs(_u{j})")]
    L = [f"X_rec[ri, {i}] = _x{i}" for i in N]
    for j in M:
        L += [f"U_rec[ri, {j}] = _u{j}", f"UN_rec[ri, {j}] = _un{j}", f"S_rec[ri, {j}] = {Sg[j]}",
              f"P_rec[ri, {j}] = _phi{j}"]
    S["record"] = L
    S["norm2_x"] = ["_nx = " + _sum0(f"_x{i} * _x{i}" for i in N)]
    S["input_disturbed"] = [f"_tmp{j} = " + " + ".join([f"_u{j}", f"_dl{j}"] + [f"_Dg{j}_{l} * _u{l}" for l in M])
                            for j in M]
    S["input_nominal"] = [f"_tmp{j} = _u{j}" for j in M]
    S["velocity"] = [f"_xd{i} = " + " + ".join([f"_f{i}"] + [f"_g{i}_{j} * _tmp{j}" for j in M]) for i in N]
    S["euler"] = [f"_x{i} = _x{i} + _h * _xd{i}" for i in N] + \
        ["_x_finite = " + " and ".join(f"math.isfinite(_x{i})" for i in N)]
    S["path"] = ["_path += _h * math.sqrt(" + _sum0(f"_xd{i} * _xd{i}" for i in N) + ")"]
    S["store_state"] = [f"x[{i}] = _x{i}" for i in N]
    S["save_tail"] = [f"_xt{i} = _x{i}" for i in N]
    S["tail_moved"] = ["tail_moved = math.sqrt(" + _sum0(f"(_x{i} - _xt{i}) * (_x{i} - _xt{i})" for i in N) + ")"]
    S["stats"] = [f"stats[{i}] = {_STATS_LOCALS[name]}" for i, name in enumerate(STATS)]
    S["outputs"] = ([f"xdot[{i}] = _xd{i}" for i in N] + [f"u[{j}] = _u{j}" for j in M]
                    + [f"u_nom[{j}] = _un{j}" for j in M] + [f"sigma[{j}] = {Sg[j]}" for j in M]
                    + [f"phi[{j}] = _phi{j}" for j in M])
    return S



def _import(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


#: This file as it was when imported: the key must describe the generator that is running, not a
#: later edit of the file (another process would otherwise store old output under the new key).
_THIS_SOURCE = Path(__file__).read_text()


def model_key(manifold):
    """A hash of everything the generated module depends on: the expressions, ``F``, this file
    and the template (:mod:`ssmc.loop_template`)."""
    sys_ = manifold.system
    e = manifold.energy
    parts = [_THIS_SOURCE, TEMPLATE_SOURCE, TEMPLATE_VERSION, repr(CLOSED_FORM_M)]
    parts += [sp.srepr(v) for v in (sys_.f, sys_.g, sys_.delta, sys_.Delta_g, sys_.rho, tuple(sys_.states))]
    parts += [sp.srepr(v) for v in (e.split.inner, e.split.outer, e.cbf.split.inner, e.cbf.split.outer,
                                    e.cbf.unsafe.level, tuple(manifold.region.constraints))]
    parts += [manifold.F_kind, repr(manifold.eta), manifold.sigma_from, sp.srepr(manifold.sigma.inner),
              sp.srepr(manifold.sigma.outer)]
    if digits.active_seed() is not None:     # the module's numbers are perturbed (ssmc.digits)
        parts.append(f"perturbed by seed {digits.active_seed()}")
    return hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:20]


def _module_name(digest, backend):
    return f"ssmc_model_{digest}_{backend}"


#: The name of a generated module file: ``ssmc_model_<model_key>_<backend>``.
_MODULE_NAME = re.compile(r"^ssmc_model_(?P<digest>[0-9a-f]{20})_(?P<backend>numba|python)$")


def write_sealed(path, body):
    """Write ``body`` sealed (:func:`_sealed`) to ``path`` atomically (:func:`ssmc.files.write_atomic`),
    dropping numba's cache of the old file first: a process reading ``path`` sees the old file or
    the new, never a part.  Returns the path written: when the cache's disk is full, the
    partial file is removed and the module goes to the private fallback directory instead
    (:func:`cache_dir`, with its one-line notice)."""
    from .files import FULL_ERRNOS, write_atomic

    path = Path(path)
    _drop_numba_cache(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)   # it may have vanished since cache_dir()
        write_atomic(path, _sealed(body))
    except OSError as exc:
        if exc.errno not in FULL_ERRNOS or _cache_home() in cache.fallback:
            raise
        path = Path(_fall_back(_cache_home(), exc)) / path.name
        write_atomic(path, _sealed(body))
    return path


def _backend_body(manifold, backend):
    header = "from ssmc.codegen_runtime import jit_numba as jit\n" if backend == "numba" else \
        "from ssmc.codegen_runtime import jit_python as jit\n"
    return generate_source(manifold).replace("from ssmc.codegen_runtime import jit\n", header)


def load(manifold, backend="numba"):
    """The generated module for ``manifold``; ``backend`` is ``"numba"`` or ``"python"``."""
    if backend not in ("numba", "python"):
        raise SSMCError(f"backend: expected 'numba' or 'python', got {backend!r}")
    digest = model_key(manifold)
    key = (digest, backend)
    if key in cache.modules:
        return cache.modules[key]
    d = Path(cache_dir())
    fname = _module_name(digest, backend)
    path = d / f"{fname}.py"

    def write():
        nonlocal path
        path = write_sealed(path, _backend_body(manifold, backend))
    if not path.exists():
        write()
    elif not verified(path):
        notice(f"cached module {path.name} failed verification (damaged or incomplete); regenerated")
        write()
    try:
        mod = _import(path, fname)
    except Exception as exc:   # a module that verifies but does not import: regenerate once
        notice(f"cached module {path.name} did not import ({type(exc).__name__}); regenerated")
        write()
        mod = _import(path, fname)
    cache.modules[key] = mod
    return mod


def module_text(manifold, backend="numba"):
    """The generated module of ``manifold`` as text, to be run where the model is not built.

    Parameters
    ----------
    manifold : SafeManifold
        The problem whose loop is wanted.
    backend : {"numba", "python"}
        As in :func:`load`.

    Returns
    -------
    name : str
        The module's name, ``ssmc_model_<model_key>_<backend>`` (the hash of everything it
        depends on, :func:`model_key`).
    text : str
        The file's text, sealed: its first line carries the hash of the rest
        (:func:`install` checks it before writing or importing anything).
    """
    mod = load(manifold, backend)
    path = Path(mod.__file__)
    if verified(path):
        return mod.__name__, path.read_text()
    # damaged after it was imported: the module itself is sound, send a fresh copy
    return mod.__name__, _sealed(_backend_body(manifold, backend))


def install(name, text):
    """Import the generated module ``name`` from its sealed ``text`` (:func:`module_text`).

    The counterpart of :func:`load` on a machine that has the package but not the model (a
    Dask worker): ``text`` is written atomically into this process's :func:`cache_dir` unless
    the file there already holds exactly ``text`` (so numba's on-disk cache of it is reused),
    then imported.  The module is cached per process like :func:`load`'s.

    Raises
    ------
    SSMCError
        If ``name`` is not a generated module's name or ``text`` does not verify against its
        own seal (a truncated or altered transfer).
    """
    mt = _MODULE_NAME.match(name) if isinstance(name, str) else None
    if mt is None:
        raise SSMCError(f"name: {name!r} is not a generated module's name (ssmc_model_<20 hex digits>_numba|python); "
                        "pass the name returned by codegen.module_text")
    head, _, body = text.partition("\n") if isinstance(text, str) else ("", "", "")
    if not (head.startswith(_HASH_LINE) and head[len(_HASH_LINE):] == hashlib.sha256(body.encode()).hexdigest()):
        raise SSMCError(f"text: the source of {name} does not match its seal (damaged or incomplete in transfer); "
                        "send the text returned by codegen.module_text unchanged")
    key = (mt["digest"], mt["backend"])
    if key in cache.modules:
        return cache.modules[key]
    path = Path(cache_dir()) / f"{name}.py"
    try:
        same = path.read_text() == text
    except (OSError, UnicodeDecodeError):
        same = False
    if not same:
        path = write_sealed(path, body)
    mod = _import(path, name)
    cache.modules[key] = mod
    return mod
