"""Certified checks of a design by interval arithmetic: proved, refuted (at a verified point) or undecided (with the boxes left).

Every other check of the package is sampled or optimised: it is true at the points it looked
at.  This module proves inequalities over whole sets, with the outward-rounded interval
arithmetic of ``codac`` (a C++ library of the IBEX lineage):

* :func:`interval_function` turns sympy expressions into one interval function of a box.
  Exact numbers (``pi``, rationals, ``exp(-4)``, ``sqrt(2)``) become intervals that contain
  them, never floats;
* :func:`prove` is a best-first branch and bound for ``e(x) > m`` (or ``>= m``) on a box
  intersected with ``{w_j(x) <= 0}``, with a time and a box budget.  It returns a
  :class:`Certificate`: ``"proved"`` (every box discharged), ``"refuted"`` (a point where the
  negation holds, verified again by interval evaluation on the degenerate box) or
  ``"undecided"`` (the boxes left: their count, volume, largest width and location);
* :func:`enclose_minimum` encloses ``min e`` over such a set (``c4``): a lower bound from the
  live boxes, an upper bound from a verified feasible point; :func:`krawczyk_kkt` and
  :func:`tighten_c4` then prove the optimiser's KKT point unique in a box holding every live box
  that may hold the minimiser, which encloses ``c4`` to rounding;
* :func:`certify_design` certifies the statements of :func:`ssmc.checks.check_design` that are
  inequalities over sets, on the same sets: the CBF conditions (i) and (ii), ``c4`` with ``c3``
  and the ``lambda`` bound, Assumption 1 items 1-3, ``g0`` non-singular outside ``F`` and ``D``
  inside ``X``.

What is not certified here: a thin wall crossed between two Euler steps (a property of a run,
not of the design) and ``Delta_g`` outside ``X`` (an unbounded domain).
"""
from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from .errors import SSMCError
from .tables import fmt_point

__all__ = ["interval_mode", "Certificate", "IntervalFunction", "interval_function", "exact_interval", "prove", "enclose_minimum",
           "reduce_to_unsafe_box", "certify_D_inside_X", "certify_design", "check_budget", "outward",
           "pole_aware_function", "krawczyk_kkt", "krawczyk_critical", "tighten_c4"]

#: The default time budget of :func:`certify_design`, in seconds.
DEFAULT_SECONDS = 60.0

#: Status words of a :class:`Certificate`.
STATUSES = ("proved", "refuted", "undecided")


# --- the floating-point environment --------------------------------------------------------
# codac's interval arithmetic (gaol underneath) needs the processor's rounding mode set upward,
# and sets it so when imported, with the x87 unit's precision cut to 53 bits, and leaves both so:
# a float computation after it in the same thread (numpy, numba, libm, CPython's own arithmetic)
# would round upward, or lose the extended precision libm uses inside, and differ in its last
# bits from the same computation before it.  So codac is imported, and every function of this
# module runs, in the environment codac sets, and the caller's whole floating-point environment
# (fegetenv/fesetenv: rounding, precision, the SSE control register) is restored on the way out.
# Arithmetic on codac objects outside these functions runs in the caller's environment, where
# codac's results are not outward rounded: use them through this module.

_FENV = []          # [(fegetenv, fesetenv)] once found
_CODAC = []         # [(module, the environment it needs)] once imported
_ENV_BYTES = 256    # more than any platform's fenv_t (glibc x86-64: 32 bytes)


def _fenv():
    """The C library's ``fegetenv`` and ``fesetenv``, or an :class:`SSMCError`."""
    if not _FENV:
        import ctypes
        import ctypes.util

        for name in (ctypes.util.find_library("m"), ctypes.util.find_library("c"), "ucrtbase", "msvcrt"):
            if not name:
                continue
            try:
                lib = ctypes.CDLL(name)
                get, put = lib.fegetenv, lib.fesetenv
            except (OSError, AttributeError):
                continue
            get.restype = put.restype = ctypes.c_int
            _FENV.append((get, put))
            break
        else:
            raise SSMCError("ssmc.certify: cannot save and restore the processor's floating-point environment "
                            "here (no fegetenv/fesetenv in the C library); codac changes it, and the package's "
                            "other results would change with it, so certification is refused on this platform")
    return _FENV[0]


def _saved_env():
    import ctypes

    get, _ = _fenv()
    buf = ctypes.create_string_buffer(_ENV_BYTES)
    if get(buf) != 0:
        raise SSMCError("ssmc.certify: fegetenv failed; certification is refused (codac would change the "
                        "floating-point environment of the rest of the process)")
    return buf


def _restore_env(buf):
    if _fenv()[1](buf) != 0:
        raise SSMCError("ssmc.certify: fesetenv failed to restore the floating-point environment; the "
                        "process's later float results may differ in their last bits: restart it")


def _codac():
    if not _CODAC:
        before = _saved_env()
        try:
            import codac
        except ImportError as exc:
            raise SSMCError(f"ssmc.certify needs codac ({exc}); install the pinned requirements "
                            "(pip install -r requirements.txt)") from None
        finally:
            needed = _saved_env()
            _restore_env(before)
        _CODAC.append((codac, needed))
    return _CODAC[0][0]


class _IntervalMode:
    """A context that runs its body in the floating-point environment codac needs and restores
    the caller's."""

    def __enter__(self):
        _codac()
        self._saved = _saved_env()
        _restore_env(_CODAC[0][1])
        return self

    def __exit__(self, *exc):
        _restore_env(self._saved)
        return False


def interval_mode():
    """A context for using codac objects this module returned (their methods, arithmetic): inside
    it codac's floating-point environment is set, and the caller's is restored on exit.

    codac's methods set the rounding mode upward themselves (``Interval.diam``, arithmetic) and
    leave it so; outside this context they would change the last bits of the process's later
    float computations, and arithmetic would not be outward rounded.

    Returns
    -------
    context manager

    Raises
    ------
    SSMCError
        Where the C library cannot save and restore the floating-point environment.
    """
    return _IntervalMode()


def _in_interval_mode(fun):
    import functools

    @functools.wraps(fun)
    def wrapper(*args, **kwargs):
        with _IntervalMode():
            return fun(*args, **kwargs)
    return wrapper


def check_budget(name, value, *, integer=False):
    """A positive finite budget (seconds or boxes), or an :class:`SSMCError` naming it.

    Parameters
    ----------
    name : str
        What the budget is, named in the error.
    value : object
        The budget.
    integer : bool, optional
        Ask for a whole number (a box budget).

    Returns
    -------
    float or int

    Raises
    ------
    SSMCError
        For a boolean, a non-number, nan, an infinite value or one that is not positive.
    """
    fix = "pass a positive number of " + ("boxes" if integer else "seconds")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SSMCError(f"{name}: expected a number, got {value!r}; {fix}")
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise SSMCError(f"{name}: must be a positive finite number, got {value!r}; {fix}")
    if integer:
        if v != int(v):
            raise SSMCError(f"{name}: must be a whole number, got {value!r}; {fix}")
        return int(v)
    return v


# --- exact numbers and sympy expressions as interval functions ------------------------------

def _float_interval(v):
    c = _codac()
    v = float(v)
    # one ulp either side: a float that stands for a decimal (487.5263) is enclosed with it
    return c.Interval(c.prev_float(v), c.next_float(v))


def _int_interval(p):
    c = _codac()
    p = int(p)
    if abs(p) <= 2 ** 53:
        return c.Interval(float(p))
    return _float_interval(p)


def exact_interval(number):
    """An interval that contains the exact value of a sympy number (outward rounded).

    Parameters
    ----------
    number : sympy expression or number
        Free of symbols: ``pi``, ``Rational(1, 3)``, ``exp(-4)``, ``sqrt(2)``, ``pi / 2 + 1``, a float.

    Returns
    -------
    codac.Interval
        Contains the exact value; a rational ``p/q`` is ``Interval(p) / Interval(q)``, ``pi`` is
        ``Interval.pi()``, never the nearest float.

    Raises
    ------
    SSMCError
        For an expression with symbols, or a function this module cannot enclose.
    """
    e = sp.sympify(number)
    if e.free_symbols:
        raise SSMCError(f"exact_interval: {e} has symbols {sorted(map(str, e.free_symbols))}; pass a number")
    return interval_function([e], [])([])[0]


class _Emitter:
    """Python source for an interval expression: constants kept aside as intervals, functions from codac."""

    FUNCS = {sp.exp: "exp", sp.log: "log", sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.tanh: "tanh",
             sp.sinh: "sinh", sp.cosh: "cosh", sp.atan: "atan", sp.asin: "asin", sp.acos: "acos",
             sp.Abs: "abs", sp.asinh: "asinh", sp.acosh: "acosh", sp.atanh: "atanh"}

    def __init__(self, names):
        self.names = dict(names)       # symbol -> source name
        self.consts = []

    def const(self, iv):
        self.consts.append(iv)
        return f"_c[{len(self.consts) - 1}]"

    def emit(self, e):
        c = _codac()
        if e in self.names:
            return self.names[e]
        if e.is_Integer:
            return self.const(_int_interval(e))
        if e.is_Rational:
            return self.const(_int_interval(e.p) / _int_interval(e.q))
        if e.is_Float:
            return self.const(_float_interval(e))
        if e is sp.pi:
            return self.const(c.Interval.pi())
        if e is sp.E:
            return self.const(c.exp(c.Interval(1.0)))
        if e.is_Symbol:
            raise SSMCError(f"interval_function: the symbol {e} is not a state; pass an expression of the states only")
        if e.is_Add:
            return "(" + " + ".join(self.emit(a) for a in e.args) + ")"
        if e.is_Mul:
            num, den = [], []
            for a in e.args:
                if a.is_Pow and a.exp.is_Integer and a.exp < 0:
                    den.append(self.emit(a.base) if a.exp == -1 else self._pow(a.base, -a.exp))
                else:
                    num.append(self.emit(a))
            top = " * ".join(num) if num else self.const(c.Interval(1.0))
            return f"({top})" if not den else f"(({top}) / ({' * '.join(den)}))"
        if e.is_Pow:
            b, k = e.base, e.exp
            if b is sp.E:
                return f"_f.exp({self.emit(k)})"
            if k.is_Integer:
                if k > 0:
                    return self._pow(b, k)
                return f"({self.const(c.Interval(1.0))} / {self._pow(b, -k)})"
            if k == sp.Rational(1, 2):
                return f"_f.sqrt({self.emit(b)})"
            if k == -sp.Rational(1, 2):
                return f"({self.const(c.Interval(1.0))} / _f.sqrt({self.emit(b)}))"
            # b^k = exp(k log b), b > 0 (log of an interval reaching 0 or below is refused by codac's domain)
            return f"_f.exp({self.emit(k)} * _f.log({self.emit(b)}))"
        for fun, name in self.FUNCS.items():
            if isinstance(e, fun):
                return f"_f.{name}({self.emit(e.args[0])})"
        if isinstance(e, _Phi):
            a, b, t = e.args
            return f"_f.phi({int(a)}, {int(b)}, {self.emit(t)})"
        if isinstance(e, (sp.Max, sp.Min)):
            name = "max" if isinstance(e, sp.Max) else "min"
            out = self.emit(e.args[0])
            for a in e.args[1:]:
                out = f"_f.{name}({out}, {self.emit(a)})"
            return out
        raise SSMCError(f"interval_function: cannot enclose {type(e).__name__} ({e}); write it with exp, log, "
                        "sin, cos, tanh, Abs, powers and rationals")

    def _pow(self, b, k):
        k = int(k)
        if k == 1:
            return self.emit(b)
        if k == 2:
            return f"_f.sqr({self.emit(b)})"
        return f"_f.pow({self.emit(b)}, {k})"


class IntervalFunction:
    """Sympy expressions of the states as one interval function: a list of intervals in, a list out.

    Built by :func:`interval_function`; the expressions share their common subexpressions.

    Attributes
    ----------
    states : tuple of sympy.Symbol
    exprs : tuple of sympy expressions
    source : str
        The generated Python code (codac's outward-rounded operations only).
    """

    def __init__(self, exprs, states):
        self.states = tuple(states)
        self.exprs = tuple(sp.sympify(e) for e in exprs)
        names = {s: f"_x[{i}]" for i, s in enumerate(self.states)}
        subs, reduced = sp.cse(list(self.exprs), symbols=(sp.Symbol(f"_t{i}") for i in itertools.count()))
        em = _Emitter(names)
        lines = ["def _fun(_x):"]
        for sym, sub in subs:
            lines.append(f"    {sym.name} = {em.emit(sub)}")
            em.names[sym] = sym.name
        lines.append("    return [" + ", ".join(em.emit(r) for r in reduced) + "]")
        self.source = "\n".join(lines)
        scope = {"_c": em.consts, "_f": _codac()}
        exec(compile(self.source, "<ssmc.certify>", "exec"), scope)   # noqa: S102 (our own generated code)
        self._fun = scope["_fun"]

    def __call__(self, box):
        """The enclosures of the expressions over ``box``.

        Parameters
        ----------
        box : sequence of codac.Interval or of (lo, hi) pairs
            One interval per state.

        Returns
        -------
        list of codac.Interval
        """
        c = _codac()
        box = [b if isinstance(b, c.Interval) else c.Interval(float(b[0]), float(b[1])) for b in box]
        return self._fun(box)


def interval_function(exprs, states):
    """Sympy expressions of ``states`` as one interval function (:class:`IntervalFunction`).

    Parameters
    ----------
    exprs : sequence of sympy expressions
    states : sequence of sympy.Symbol

    Returns
    -------
    IntervalFunction

    Raises
    ------
    SSMCError
        For a symbol that is not a state, or a function codac has no enclosure of (e.g. Piecewise).
    """
    return IntervalFunction(exprs, states)


def outward(lo, hi, digits=7):
    """``[lo, hi]`` printed with ``digits`` significant digits, the lower end rounded down and the upper up.

    Parameters
    ----------
    lo, hi : float
    digits : int, optional

    Returns
    -------
    str
    """
    from decimal import Decimal, ROUND_CEILING, ROUND_FLOOR

    def one(v, rounding):
        if not math.isfinite(v):
            return str(v)
        if v == 0:
            return "0"
        d = Decimal(v)
        q = Decimal(1).scaleb(d.adjusted() - digits + 1)
        r = d.quantize(q, rounding=rounding)
        # plain digits for ordinary magnitudes, an exponent for tiny or huge ones (never re-rounded)
        return f"{r.normalize():f}" if -5 <= r.adjusted() <= 15 else f"{r:g}"
    return f"[{one(lo, ROUND_FLOOR)}, {one(hi, ROUND_CEILING)}]"


# --- results --------------------------------------------------------------------------------

@dataclass
class Certificate:
    """What a certified check found, and how.

    Attributes
    ----------
    statement : str
        The inequality and its set.
    status : str
        ``"proved"``, ``"refuted"`` or ``"undecided"``.
    how : str
        How it was obtained, e.g. ``"proved by interval branch and bound over X minus D, 812 boxes"``.
    boxes : int
        Boxes evaluated.
    seconds : float
        Time spent.
    point : list of float or None
        For ``"refuted"``: where the negation holds (verified again by interval evaluation).
    point_value : tuple or None
        The enclosure of the expression at ``point``.
    remaining : dict or None
        For ``"undecided"``: ``count``, ``volume``, ``largest_width``, ``bounding_box`` and
        ``worst_box`` of the boxes left.
    enclosure : tuple or None
        For an enclosure (``c4``): ``(lower, upper)``.
    bound : float or None
        The certified margin: the smallest lower bound of the expression over the discharged boxes.
    notes : list of str
        What else the result rests on (a symbolic reduction, a part that is not proved).
    segment : list or None
        For a refuted ``!= 0``: the two ends, inside the set, where the signs were verified opposite.
    """

    statement: str
    status: str
    how: str
    boxes: int = 0
    seconds: float = 0.0
    point: object = None
    point_value: object = None
    remaining: object = None
    enclosure: object = None
    bound: object = None
    notes: list = field(default_factory=list)
    segment: object = None

    def as_dict(self):
        """The certificate as plain data (for :mod:`ssmc.memo` and JSON).

        Returns
        -------
        dict
        """
        return {"statement": self.statement, "status": self.status, "how": self.how, "boxes": self.boxes,
                "seconds": self.seconds, "point": self.point, "point_value": self.point_value,
                "remaining": self.remaining, "enclosure": self.enclosure, "bound": self.bound,
                "notes": list(self.notes), "segment": self.segment}

    @classmethod
    def from_dict(cls, d):
        """The certificate of :meth:`as_dict`'s data.

        Parameters
        ----------
        d : dict

        Returns
        -------
        Certificate
        """
        d = dict(d)
        for k in ("point_value", "enclosure"):
            if d.get(k) is not None:
                d[k] = tuple(d[k])
        return cls(**d)

    def __str__(self):
        out = f"{self.status}: {self.statement} -- {self.how}"
        if self.enclosure is not None:
            out += f"; enclosure {outward(*self.enclosure)}"
        if self.point is not None:
            out += f"; at x = {fmt_point(self.point, '.9g')}"
        if self.remaining:
            r = self.remaining
            out += (f"; {r['count']} boxes left, volume {r['volume']:.3g}, largest width {r['largest_width']:.3g}, "
                    f"inside {_box_text(r['bounding_box'])}")
        for n in self.notes:
            out += f"; {n}"
        return out


def _box_text(box):
    return " x ".join(f"[{a:.6g}, {b:.6g}]" for a, b in box)


# --- branch and bound -----------------------------------------------------------------------

def _as_box(box):
    """Exact bounds (sympy numbers or floats) as codac intervals: the hull of each bound's enclosure."""
    c = _codac()
    out = []
    for lo, hi in box:
        a, b = exact_interval(lo), exact_interval(hi)
        out.append(c.Interval(a.lb(), b.ub()))
    return out


def _split(box, widths0, fixed):
    i = max((j for j in range(len(box)) if j not in fixed), key=lambda j: box[j].diam() / widths0[j], default=None)
    if i is None or box[i].diam() == 0:
        return None
    c = _codac()
    m = box[i].mid()
    left, right = list(box), list(box)
    left[i] = c.Interval(box[i].lb(), m)
    right[i] = c.Interval(m, box[i].ub())
    return left, right


def _remaining(boxes, fixed=()):
    if not boxes:
        return None
    free = lambda b: [iv for j, iv in enumerate(b) if j not in fixed]   # noqa: E731
    vol = sum(float(np.prod([iv.diam() for iv in free(b)])) for b in boxes)
    lo = np.min([[iv.lb() for iv in b] for b in boxes], axis=0)
    hi = np.max([[iv.ub() for iv in b] for b in boxes], axis=0)
    return {"count": len(boxes), "volume": vol, "largest_width": max(max([iv.diam() for iv in free(b)] or [0.0])
                                                                    for b in boxes),
            "bounding_box": [[float(a), float(b)] for a, b in zip(lo, hi)],
            "worst_box": [[iv.lb(), iv.ub()] for iv in boxes[0]]}


def _point_box(box, fixed):
    """The midpoint of ``box`` as a degenerate box (a fixed coordinate keeps its exact enclosure)."""
    c = _codac()
    return [iv if j in fixed else c.Interval(iv.mid()) for j, iv in enumerate(box)]


def prove(expr, states, box, *, above=0.0, strict=True, where=(), open_box=None, set_name="the box",
          statement=None, seconds=10.0, max_boxes=10 ** 6, min_width=0.0, fixed=(), fun=None, two_sided=False):
    """Prove ``expr > above`` (``>=`` when not ``strict``; ``|expr| > above`` when ``two_sided``) on ``S = {x in box : w(x) <= 0 for w in where}``.

    Best-first branch and bound: a box is discharged when ``expr``'s enclosure is above
    ``above`` on it, or some ``w`` is positive on all of it (outside ``S``); else it is split
    along its widest side (relative to the first box).  The box with the lowest enclosure is
    split first.  At the midpoint of an undecided box the negation is tried on the degenerate
    box: where it holds, with the point inside ``S`` (every ``w`` negative) and inside
    ``open_box``, the statement is refuted there.

    Parameters
    ----------
    expr : sympy expression
    states : sequence of sympy.Symbol
    box : sequence of (lo, hi)
        Exact bounds (sympy numbers or floats); the search starts from their outward hull.
    above : float, optional
        The margin ``m`` (default 0).
    strict : bool, optional
        ``expr > above`` (default) or ``expr >= above``.
    where : sequence of sympy expressions, optional
        ``S``'s constraints ``w(x) <= 0``.
    open_box : sequence of (lo, hi), optional
        An open box a refuting point must lie in strictly (default: ``box``).
    set_name : str, optional
        ``S`` in the result's words.
    statement : str, optional
        The statement in the result's words.
    seconds : float, optional
        The time budget (default 10).
    max_boxes : int, optional
        The box budget.
    min_width : float, optional
        A box narrower than this (in every free side) is not split: it is left undecided.
    fixed : sequence of int, optional
        Coordinates that are never split (a face of ``X``: its exact coordinate).
    fun : IntervalFunction, optional
        ``[expr, *where]`` already compiled.
    two_sided : bool, optional
        Prove ``|expr| > above`` instead: a box is discharged when ``expr`` is above ``above`` or
        below ``-above`` on all of it (e.g. ``det g0 != 0``, whatever its sign on each part).

    Returns
    -------
    Certificate

    Raises
    ------
    SSMCError
        For a bad budget.
    """
    seconds = check_budget("prove: seconds", seconds)
    max_boxes = check_budget("prove: max_boxes", max_boxes, integer=True)
    c = _codac()
    t0 = time.monotonic()
    fixed = set(fixed)
    fun = fun or interval_function([expr, *where], states)
    start = _as_box(box)
    inner = [(exact_interval(a).ub(), exact_interval(b).lb()) for a, b in (open_box or box)]
    widths0 = [max(iv.diam(), 1e-300) for iv in start]
    statement = statement or f"{expr} {'>' if strict else '>='} {above} on {set_name}"
    rel = ">" if strict else ">="

    def discharged(v):
        if two_sided and v.ub() < -above:
            return True
        return (v.lb() > above) if strict else (v.lb() >= above)

    def mig(v):
        # the smallest |expr| over the box (0 when its enclosure holds 0)
        if not two_sided:
            return v.lb()
        return 0.0 if v.lb() <= 0 <= v.ub() else min(abs(v.lb()), abs(v.ub()))

    heap = [(0.0, 0, start)]
    count, tick, bound = 0, itertools.count(1), math.inf
    left = []
    while heap:
        if time.monotonic() - t0 > seconds or count >= max_boxes:
            break
        _, _, b = heapq.heappop(heap)
        vals = fun(b)
        count += 1
        if any(v.is_empty() for v in vals) or any(w.lb() > 0 for w in vals[1:]):
            continue
        if discharged(vals[0]):
            bound = min(bound, mig(vals[0]))
            continue
        if vals[0].is_empty():
            continue
        # try the negation at the midpoint (always when the box violates everywhere)
        if vals[0].ub() <= above or count % 4 == 0:
            p = _point_box(b, fixed)
            pv = fun(p)
            inside = all(lo < q.lb() and q.ub() < hi for q, (lo, hi), j in zip(p, inner, itertools.count())
                         if j not in fixed)
            if two_sided:
                neg = pv[0].lb() >= -above and pv[0].ub() <= above
            else:
                neg = pv[0].ub() <= above if strict else pv[0].ub() < above
            if inside and neg and all(w.ub() < 0 for w in pv[1:]):
                return Certificate(statement, "refuted",
                                   f"refuted by interval evaluation at a point of {set_name} (expr in "
                                   f"[{pv[0].lb():.9g}, {pv[0].ub():.9g}], not {rel} {above:g}), after {count} boxes",
                                   count, time.monotonic() - t0, [q.mid() for q in p], (pv[0].lb(), pv[0].ub()))
        if two_sided and vals[0].lb() <= 0 <= vals[0].ub() and all(w.ub() < 0 for w in vals[1:]):
            # the box lies inside S: opposite signs verified at two corners give a zero on the
            # diagonal between them (intermediate values; the diagonal is inside the box)
            lo_c = [iv if j in fixed else c.Interval(iv.lb()) for j, iv in enumerate(b)]
            hi_c = [iv if j in fixed else c.Interval(iv.ub()) for j, iv in enumerate(b)]
            a_, b_ = fun(lo_c)[0], fun(hi_c)[0]
            inside = all(lo < q.lb() and q.ub() < hi for q, (lo, hi), j in
                         zip(b, inner, itertools.count()) if j not in fixed)
            if inside and ((a_.ub() < -above and b_.lb() > above) or (a_.lb() > above and b_.ub() < -above)):
                ends = [[q.mid() for q in lo_c], [q.mid() for q in hi_c]]
                return Certificate(statement, "refuted",
                                   f"refuted by interval evaluation: a zero of the expression on the segment from "
                                   f"{fmt_point(ends[0], '.9g')} to "
                                   f"{fmt_point(ends[1], '.9g')} inside {set_name}: its signs at the "
                                   f"two ends verified opposite by interval evaluation ([{a_.lb():.3g}, {a_.ub():.3g}] "
                                   f"and [{b_.lb():.3g}, {b_.ub():.3g}]), the whole box inside the set, after {count} "
                                   "boxes", count, time.monotonic() - t0, [0.5 * (u + v) for u, v in zip(*ends)],
                                   segment=ends)
        free_w = [iv.diam() for j, iv in enumerate(b) if j not in fixed]
        if min_width and max(free_w or [0.0]) < min_width:
            left.append(b)
            continue
        parts = _split(b, widths0, fixed)
        if parts is None:
            left.append(b)
            continue
        for part in parts:
            heapq.heappush(heap, (mig(vals[0]) if two_sided else vals[0].lb(), next(tick), part))
    rest = left + [b for _, _, b in sorted(heap, key=lambda e: e[0])]
    took = time.monotonic() - t0
    if not rest:
        return Certificate(statement, "proved", f"proved by interval branch and bound over {set_name}, {count} boxes",
                           count, took, bound=None if bound == math.inf else float(bound))
    why = "the time budget ran out" if took > seconds else ("the box budget ran out" if count >= max_boxes else
                                                             f"boxes narrower than {min_width:g} stay undecided")
    return Certificate(statement, "undecided", f"undecided by interval branch and bound over {set_name} after "
                       f"{count} boxes ({why})", count, took, remaining=_remaining(rest, fixed))


def enclose_minimum(expr, states, box, *, where=(), feasible=None, tol=1e-6, seconds=10.0, max_boxes=10 ** 7,
                    set_name="the set", statement=None):
    """Enclose ``min expr`` over ``S = {x in box : w(x) <= 0}``: ``[L, U]`` with ``L <= min <= U``.

    ``L`` is the lowest enclosure over the boxes not yet discarded (best first); ``U`` is
    ``expr``'s upper bound at a point verified by interval evaluation to satisfy every ``w < 0`` (``feasible``,
    and the midpoints of the boxes as they are split).  Stops when ``U - L <= tol``.

    Parameters
    ----------
    expr : sympy expression
    states : sequence of sympy.Symbol
    box : sequence of (lo, hi)
        Exact bounds.
    where : sequence of sympy expressions, optional
        ``S``'s constraints ``w(x) <= 0``.
    feasible : sequence of array_like, optional
        Candidate points of ``S`` (e.g. an optimiser's minimiser moved slightly inside).
    tol : float, optional
        The width asked for (default ``1e-6``).
    seconds : float, optional
    max_boxes : int, optional
    set_name, statement : str, optional

    Returns
    -------
    Certificate
        ``"proved"`` with ``enclosure = (L, U)`` when ``U - L <= tol``, else ``"undecided"`` with the
        enclosure reached (``U`` infinite without a feasible point).
    """
    seconds = check_budget("enclose_minimum: seconds", seconds)
    tol = check_budget("enclose_minimum: tol", tol)
    c = _codac()
    t0 = time.monotonic()
    fun = interval_function([expr, *where], states)
    start = _as_box(box)
    widths0 = [max(iv.diam(), 1e-300) for iv in start]
    U, argU = math.inf, None

    def try_point(p):
        nonlocal U, argU
        v = fun(p)
        # strictly inside (w < 0: a point of the open set, never a touching point of {w = 0})
        if all(w.ub() < 0 for w in v[1:]) and all(s.lb() <= q.lb() and q.ub() <= s.ub() for q, s in zip(p, start)) \
                and v[0].ub() < U:
            U, argU = v[0].ub(), [q.mid() for q in p]
    for p in feasible or ():
        try_point([c.Interval(float(v)) for v in p])
    heap = [(-math.inf, 0, start)]
    count, tick = 0, itertools.count(1)
    L = -math.inf
    while heap:
        lb, _, b = heap[0]
        L = max(L, lb)
        if U - L <= tol or time.monotonic() - t0 > seconds or count >= max_boxes:
            break
        heapq.heappop(heap)
        parts = _split(b, widths0, ())
        if parts is None:
            heapq.heappush(heap, (lb, next(tick), b))
            break
        for part in parts:
            v = fun(part)
            count += 1
            if any(w.lb() > 0 for w in v[1:]) or v[0].lb() >= U:
                continue
            heapq.heappush(heap, (v[0].lb(), next(tick), part))
            if count % 16 == 0:
                try_point(_point_box(part, ()))
    if not heap:
        L = U if U < math.inf else math.inf
    took = time.monotonic() - t0
    statement = statement or f"min {expr} over {set_name}"
    done = U - L <= tol
    how = (f"{'proved' if done else 'undecided'} by interval branch and bound over {set_name}, {count} boxes: lower "
           f"bound from the live boxes, upper bound at a feasible point verified by interval evaluation"
           + ("" if done else f" (width {U - L:.3g} > {tol:g} when the budget ran out)"))
    cert = Certificate(statement, "proved" if done else "undecided", how, count, took, enclosure=(float(L), float(U)),
                       point=argU)
    cert.live = [b for _, _, b in heap]        # the boxes that may hold the minimiser (not part of as_dict)
    if not done:
        cert.remaining = _remaining([b for _, _, b in sorted(heap, key=lambda e: e[0])])
    return cert


# --- the design's statements ----------------------------------------------------------------

def _separable_terms(level, states):
    """``level = c0 + sum_i T_i(x_i)``: ``(c0, {i: T_i})``, or ``None`` when a term mixes states."""
    c0, parts = sp.Integer(0), {}
    for term in sp.Add.make_args(sp.expand(level, deep=False, mul=False, multinomial=False)):
        used = [i for i, s in enumerate(states) if term.has(s)]
        if not used:
            c0 += term
        elif len(used) == 1:
            parts[used[0]] = parts.get(used[0], 0) + term
        else:
            return None
    return c0, parts


def reduce_to_unsafe_box(level, states, bounds):
    """A box ``R`` that holds ``D = {x in X : d(x) < 0}``, derived symbolically, or ``None``.

    When ``d = c0 + sum_i T_i(x_i)`` is separable, each ``T_i`` rational, ``inf T_i = m_i`` over the open side
    ``X_i`` (sympy's ``minimum``), so inside ``D`` each ``T_i(x_i) < -c0 - sum_{j != i} m_j``;
    sympy solves that one-variable inequality on ``X_i`` exactly (``solve_univariate_inequality``)
    and ``R_i`` is the hull of its solution.  For the paper's barriers (each term ``1/(1 - u^2)``
    is at least 1 on ``X``) this is ``|x_i - c_i| < sqrt(1 - 1/(4 - (n - 1)))``: the poles of
    ``d`` on ``dX`` lie outside ``R``.

    Parameters
    ----------
    level : sympy expression
        ``d``.
    states : sequence of sympy.Symbol
    bounds : sequence of (lo, hi)
        ``X``'s exact bounds.

    Returns
    -------
    dict or None
        ``box`` (exact bounds of ``R``), ``inside_X`` (the closure of ``R`` inside the open ``X``,
        compared with exact intervals) and ``derivation`` (in words); ``None`` when ``d`` is not
        separable or sympy cannot decide a step.
    """
    sep = _separable_terms(level, states)
    if sep is None:
        return None
    c0, parts = sep
    if not all(parts[i].is_rational_function(states[i]) for i in parts):
        return None       # sympy's minimum and inequality solver decide rational functions quickly; not others
    from sympy.calculus.util import minimum

    mins = {}
    try:
        for i, s in enumerate(states):
            if i not in parts:
                mins[i] = sp.Integer(0)
                continue
            dom = sp.Interval.open(*bounds[i])
            mins[i] = minimum(parts[i], s, dom)
            if not mins[i].is_finite:
                return None
        box = []
        for i, s in enumerate(states):
            if i not in parts:
                box.append(tuple(bounds[i]))
                continue
            rhs = -c0 - sum(mins[j] for j in range(len(states)) if j != i)
            sol = sp.solve_univariate_inequality(parts[i] < rhs, s, relational=False, domain=sp.Interval.open(*bounds[i]))
            if sol is sp.S.EmptySet:
                return None
            lo, hi = sol.inf, sol.sup
            if not (lo.is_finite and hi.is_finite):
                return None
            box.append((sp.nsimplify(lo) if lo.is_Float else lo, sp.nsimplify(hi) if hi.is_Float else hi))
    except (NotImplementedError, ValueError, TypeError):
        return None
    inside = all(exact_interval(a).lb() > exact_interval(lo).ub() and exact_interval(b).ub() < exact_interval(hi).lb()
                 for (a, b), (lo, hi) in zip(box, bounds))
    words = ("d = c0 + sum_i T_i(x_i) with inf T_i over X_i = " + ", ".join(f"{mins[i]}" for i in sorted(parts))
             + "; inside D each T_i(x_i) < -c0 - sum_{j != i} inf T_j, solved by sympy: R = "
             + " x ".join(f"[{a}, {b}]" for a, b in box))
    return {"box": box, "inside_X": inside, "derivation": words}


def certify_D_inside_X(level, states, bounds, *, seconds=10.0, shrink=sp.Rational(1, 50), max_boxes=None):
    """Certify that ``D = {x in X : d(x) < 0}`` stays inside the open box ``X``: its closure misses ``dX``.

    First the symbolic reduction :func:`reduce_to_unsafe_box`: a box ``R`` holding ``D`` whose
    closure lies inside the open ``X`` proves it.  Otherwise ``d > 0`` is proved by branch and
    bound on the collar ``[X]`` minus ``X`` shrunk by ``shrink`` of its width per side: then ``D``
    lies in the shrunk box, and a needle of ``D`` reaching ``dX`` must cross the collar, where it
    is refuted at a verified point (``d < 0`` there).

    Parameters
    ----------
    level : sympy expression
        ``d``.
    states : sequence of sympy.Symbol
    bounds : sequence of (lo, hi)
        ``X``'s exact bounds.
    seconds : float, optional
        The time budget of the collar's branch and bound (default 10).
    shrink : number, optional
        The collar's width, as a fraction of each side (default 1/50).
    max_boxes : int, optional
        The box budget of the collar's branch and bound, shared by its ``2 n`` slabs (default:
        :func:`prove`'s per slab).

    Returns
    -------
    certificate : Certificate
    box : list of (lo, hi)
        A box proved to hold ``D`` (``R``, or the shrunk box), or ``X`` when neither is proved.

    Raises
    ------
    SSMCError
        For a bad budget.
    """
    seconds = check_budget("certify_D_inside_X: seconds", seconds)
    per_slab = 10 ** 6 if max_boxes is None else max(
        1, check_budget("certify_D_inside_X: max_boxes", max_boxes, integer=True) // (2 * len(states)))
    t0 = time.monotonic()
    bounds = [tuple(sp.sympify(v) for v in b) for b in bounds]
    n = len(states)
    red = reduce_to_unsafe_box(level, states, bounds)
    if red is not None and red["inside_X"]:
        return Certificate("the closure of D lies inside the open X", "proved", "proved symbolically (sympy): "
                           + red["derivation"], 0, time.monotonic() - t0), red["box"]
    left = max(seconds - (time.monotonic() - t0), 1e-3)
    inner = [(a + (b - a) * shrink, b - (b - a) * shrink) for a, b in bounds]
    parts = []
    for slab in _collar(bounds, inner):
        parts.append(prove(level, states, slab, open_box=bounds, set_name="the collar", seconds=left / (2 * n),
                           min_width=1e-9, max_boxes=per_slab))
        if parts[-1].status == "refuted":
            break
    name = (f"the collar [X] minus X shrunk by {shrink} of each side, " + " x ".join(f"({a}, {b})" for a, b in inner))
    cert = _join(parts, "d > 0 on the collar next to dX (so D stays inside X)", name)
    if red is not None:
        cert.notes.append("the symbolic reduction gave a box reaching dX: " + red["derivation"])
    else:
        cert.notes.append("no symbolic reduction (d is not a sum of one-state terms, or sympy could not decide)")
    return cert, (inner if cert.status == "proved" else bounds)


def _collar(bounds, inner):
    """The closed box ``bounds`` minus the open box ``inner``, as ``2n`` boxes (slabs)."""
    out = []
    n = len(bounds)
    for i in range(n):
        for side in (0, 1):
            b = []
            for j in range(n):
                if j < i:
                    b.append(tuple(inner[j]))
                elif j == i:
                    b.append((bounds[i][0], inner[i][0]) if side == 0 else (inner[i][1], bounds[i][1]))
                else:
                    b.append(tuple(bounds[j]))
            out.append(b)
    return out


def _faces(bounds):
    """The ``2n`` faces of a box: ``(box, fixed coordinate)``, the fixed side degenerate at its exact bound."""
    out = []
    for i in range(len(bounds)):
        for side in (0, 1):
            b = [tuple(p) for p in bounds]
            b[i] = (bounds[i][side], bounds[i][side])
            out.append((b, i))
    return out


def _join(certs, statement, set_name):
    """One certificate of several parts: proved when all are, refuted when one is, else undecided."""
    boxes = sum(c.boxes for c in certs)
    secs = sum(c.seconds for c in certs)
    bad = [c for c in certs if c.status == "refuted"]
    if bad:
        c = bad[0]
        return Certificate(statement, "refuted", c.how, boxes, secs, c.point, c.point_value, notes=c.notes,
                           segment=c.segment)
    und = [c for c in certs if c.status == "undecided"]
    bounds = [c.bound for c in certs if c.bound is not None]
    if not und:
        return Certificate(statement, "proved", f"proved by interval branch and bound over {set_name}, {boxes} boxes",
                           boxes, secs, bound=min(bounds) if bounds else None)
    rem = [c.remaining for c in und if c.remaining]
    merged = None
    if rem:
        lo = np.min([[a for a, _ in r["bounding_box"]] for r in rem], axis=0)
        hi = np.max([[b for _, b in r["bounding_box"]] for r in rem], axis=0)
        merged = {"count": sum(r["count"] for r in rem), "volume": sum(r["volume"] for r in rem),
                  "largest_width": max(r["largest_width"] for r in rem),
                  "bounding_box": [[float(a), float(b)] for a, b in zip(lo, hi)], "worst_box": rem[0]["worst_box"]}
    return Certificate(statement, "undecided", f"undecided by interval branch and bound over {set_name} after {boxes} "
                       f"boxes ({len(und)} of {len(certs)} parts left undecided)", boxes, secs, remaining=merged)


class _Clock:
    """The time left of a total budget, shared by the statements, and an optional total box
    budget, of which each statement gets a fixed share (not a share of what is left, so the
    shares do not depend on the machine's speed)."""

    def __init__(self, seconds, max_boxes=None):
        self.t0, self.total, self.max_boxes = time.monotonic(), seconds, max_boxes

    def left(self):
        return max(self.total - (time.monotonic() - self.t0), 1e-3)

    def share(self, fraction):
        return max(self.left() * fraction, 1e-3)

    def boxes(self, fraction, default=10 ** 6):
        """``fraction`` of the box budget (at least 1 box), or ``default`` without one."""
        return default if self.max_boxes is None else max(1, int(self.max_boxes * fraction))


def _never_zero(f):
    """A factor that cannot vanish where the expression is defined: a nonzero number, ``exp(.)``,
    a negative power."""
    if f.is_number:
        return f != 0
    if isinstance(f, sp.exp):
        return True
    if f.is_Pow and f.exp.is_number and f.exp.is_negative:
        return True
    if f.is_Pow and f.base is sp.E:
        return True
    return False


def _factors(expr, states):
    """The factors of ``expr`` that can vanish (a polynomial factor is factored further by sympy)."""
    out = []
    for f in sp.Mul.make_args(sp.factor_terms(sp.together(expr))):
        if f.is_Pow and f.exp.is_Integer and f.exp > 0:
            f = f.base
        if _never_zero(f):
            continue
        if f.is_Add and f.is_polynomial(*states) and sp.Poly(f, *states).total_degree() <= 6:
            for g, _ in sp.factor_list(f, *states)[1]:
                out.append(g.as_expr())
        else:
            out.append(f)
    return out


def _zero(e):
    """``e`` identically 0 (after expansion; never a guess: False when sympy cannot tell)."""
    e = sp.expand(e)
    return e == 0 or sp.together(e) == 0


def _linear_root(f, states):
    """``(i, value)`` when ``f = 0`` is ``x_i = value`` (``f`` linear in one state with a constant slope)."""
    used = [s for s in states if f.has(s)]
    if len(used) != 1:
        return None
    s = used[0]
    if not f.is_polynomial(s) or sp.degree(f, s) != 1:
        return None
    a, b = sp.Poly(f, s).all_coeffs()
    if a.free_symbols or b.free_symbols:
        return None
    return states.index(s), sp.nsimplify(-b / a) if (-b / a).is_Float else -b / a


def _cbf_ii(Lg, Lf, states, bounds, d, clock, depth=0, notes=None):
    """CBF (ii) on ``{x in X : d >= 0}``: every zero of ``Lg`` (a list) has ``Lf <= 0``.

    A factor of a component of ``Lg`` that is ``x_i - c`` gives a branch ``x_i = c`` (substituted,
    one dimension less); ``Lf`` identically 0 there proves the branch symbolically.  Every other
    factor must be proved nonzero by branch and bound; a branch that stays open is undecided."""
    notes = notes if notes is not None else []
    if _zero(Lf):
        return [], notes
    Lg = [sp.expand(g) for g in Lg]
    if any(g.is_number and g != 0 for g in Lg):
        notes.append(f"grad B . g has a nonzero constant entry on {_where_text(bounds, states)}")
        return [], notes
    certs = []
    for j, g in enumerate(Lg):
        if g == 0:
            continue
        fs = _factors(g, states)
        roots = [(_linear_root(f, states), f) for f in fs]
        if not any(r is not None for r, _ in roots):
            continue
        for r, f in roots:
            if r is None:
                # this factor must not vanish on X minus D: |f| > 0 by branch and bound.  A zero of it
                # (refuted) is a zero of grad B . g where grad B . f is not known: undecided there
                cert = prove(f, states, bounds, where=[-d], set_name=f"X minus D ({_where_text(bounds, states)})",
                             statement=f"{f} != 0", seconds=clock.share(0.3), min_width=1e-9, two_sided=True,
                             max_boxes=clock.boxes(0.05))
                if cert.status != "proved":
                    cert = Certificate(cert.statement, "undecided", f"undecided on a set of measure zero: the factor "
                                       f"{f} of grad B . g is not proved nonzero ({cert.how})", cert.boxes, cert.seconds)
                certs.append(cert)
                notes.append(f"the factor {f} of grad B . g: {'nonzero, proved' if cert.status == 'proved' else 'undecided'}")
                continue
            i, value = r
            lo, hi = bounds[i]
            vi, li, hi_ = exact_interval(value), exact_interval(lo), exact_interval(hi)
            if vi.ub() <= li.lb() or vi.lb() >= hi_.ub():
                notes.append(f"{states[i]} = {value} lies outside X: no zero there")
                continue
            sub = {states[i]: value}
            nb = [tuple(p) for p in bounds]
            nb[i] = (value, value)
            notes.append(f"grad B . g vanishes where {states[i]} = {value}")
            rest = [gg.subs(sub) for k, gg in enumerate(Lg) if k != j]
            lf = Lf.subs(sub)
            if _zero(lf):
                notes.append("there grad B . f = 0 identically (symbolic)")
                continue
            if depth < 3 and rest:
                more, _ = _cbf_ii(rest, lf, states, nb, d.subs(sub), clock, depth + 1, notes)
                certs.extend(more)
            elif rest:
                certs.append(Certificate("CBF (ii)", "undecided", "undecided on a set of measure zero: too many "
                                         "components of grad B . g to follow", 0, 0.0))
            else:
                cert = prove(-lf, states, nb, strict=False, where=[-d.subs(sub)], fixed=[i],
                             set_name=f"{states[i]} = {value} off D", statement="grad B . f <= 0",
                             seconds=clock.share(0.3), min_width=1e-9, max_boxes=clock.boxes(0.05))
                certs.append(cert)
        return certs, notes
    certs.append(Certificate("CBF (ii)", "undecided", f"undecided on a set of measure zero: no factor of grad B . g "
                             f"on {_where_text(bounds, states)} gives its zeros in closed form", 0, 0.0))
    return certs, notes


def _where_text(bounds, states):
    return ", ".join(f"{s} = {a}" for s, (a, b) in zip(states, bounds) if a == b) or "X"


def _quadratic_eigen(V, states):
    """Exact ``(c1, c2)`` of a quadratic form ``V = x^T P x`` as intervals (sympy's eigenvalues), or None."""
    P = sp.hessian(V, states) / 2
    if any(e.free_symbols for e in P) or sp.expand(V - (sp.Matrix([states]) * P * sp.Matrix(states))[0]) != 0:
        return None
    try:
        ev = list(P.eigenvals(multiple=True))
        ivs = sorted((exact_interval(e) for e in ev), key=lambda i: i.mid())
    except (SSMCError, NotImplementedError, TypeError):
        return None
    # the enclosures of the smallest and the largest eigenvalue
    return ivs[0], ivs[-1]


def certify_design(manifold, seconds=DEFAULT_SECONDS, *, c4_tol=None, max_boxes=None):
    """Certify the design statements of :func:`ssmc.checks.check_design` that are inequalities over sets.

    Each statement gets a share of the time budget (what one leaves is passed on):

    * ``D inside X``: the symbolic reduction :func:`reduce_to_unsafe_box` (its closure inside the
      open ``X``), else ``d > 0`` on ``X`` minus ``X`` shrunk by 2 % per side (branch and bound);
    * ``c4``: an enclosure of ``min ||x||^2`` over ``{d <= 0}`` (on ``R``), to ``c4_tol``
      (default ``1e-6`` for n = 2, ``1e-3`` otherwise); ``c3`` (a closed form: the largest
      vertex of ``X``), ``c1, c2`` (sympy's exact eigenvalues) and the ``lambda`` bound from them;
    * ``CBF (i)``: symbolic when ``B_in = exp(-(d + k)) - exp(-k)``, and ``B > 0`` on
      ``{d <= -1e-3}`` by branch and bound;
    * ``CBF (ii)``: the zeros of ``grad B . g`` by factoring (sympy), ``grad B . f`` there;
    * ``Assumption 1``: item 1 (``W0 > 0`` on ``{d <= -1e-3}``), item 2 (``W0(0) <= 0`` at the
      origin), item 3 (``W0 < 0`` on every face of ``X``);
    * ``g0 non-singular``: ``|det g0| > 0`` on the checks' box (:meth:`SafeManifold.default_bounds`)
      outside ``F``, with its certified lower bound ``m``.
    * ``no spurious local minimum of W0``: each critical point the sampled search lists
      (:meth:`~ssmc.energy.EnergyFunction.critical_points`) verified by :func:`krawczyk_critical`;
      a verified minimum refutes it, otherwise it stays undecided (nothing excludes others).

    Parameters
    ----------
    manifold : SafeManifold
    seconds : float, optional
        The total time budget (default :data:`DEFAULT_SECONDS`).
    c4_tol : float, optional
        The width asked of ``c4``'s enclosure.
    max_boxes : int, optional
        A total box budget, of which each statement's branch and bound gets a fixed share (``c4``
        half, CBF (i)'s cross-check 20 %, Assumption 1's item 1 and ``g0`` 10 %
        each, ``D inside X`` 5 %, ...).  With it, and ``seconds`` large enough not to run out, the verdicts and
        enclosures do not depend on the machine's speed; without it (the default) only the
        time budget bounds the work, and a slower machine may leave more undecided.

    Returns
    -------
    dict
        ``{name: Certificate}`` keyed by the check's name in :data:`ssmc.checklist.CHECKS`
        (``"CBF (i)"``, ``"c4"``, ...), plus ``"D inside X"``, ``"c3"`` and ``"lambda bound"``.

    Raises
    ------
    SSMCError
        For a bad budget, or a region that is not a box.
    """
    seconds = check_budget("certify_design: seconds", seconds)
    if max_boxes is not None:
        max_boxes = check_budget("certify_design: max_boxes", max_boxes, integer=True)
    clock = _Clock(seconds, max_boxes)
    energy = manifold.energy
    cbf = energy.cbf
    states = tuple(manifold.states)
    n = len(states)
    reg = manifold.region
    if not reg.is_box:
        raise SSMCError(f"certify_design: {reg.name} is not a box; the certifier searches boxes. Use Region.box")
    bounds = [tuple(b) for b in reg.bounds]
    d = cbf.unsafe.level
    c4_tol = (1e-6 if n == 2 else 1e-3) if c4_tol is None else check_budget("certify_design: c4_tol", c4_tol)
    out = {}
    cc = _codac()

    # D inside X, and the box R that holds D (the poles of d on dX lie outside it)
    out["D inside X"], R = certify_D_inside_X(d, states, bounds, seconds=clock.share(0.1),
                                                 max_boxes=clock.boxes(0.05))
    Rname = "R = " + " x ".join(f"[{a}, {b}]" for a, b in R)

    # c4 = min ||x||^2 over dD = min over {d <= 0} (the origin is outside [X], so outside [D])
    k = energy.constants()
    sq = sum(s ** 2 for s in states)
    x4 = np.asarray(k.c4_argmin, dtype=float)
    ctr = np.asarray(cbf.unsafe.center, dtype=float)
    feas = [x4 + t * (ctr - x4) for t in (1e-10, 1e-9, 1e-8, 1e-6, 1e-4)]
    c4 = enclose_minimum(sq, states, R, where=[d], feasible=feas, tol=c4_tol, seconds=clock.share(0.35),
                         max_boxes=clock.boxes(0.5, 10 ** 7),
                         set_name=f"{{d <= 0}} in {Rname}", statement="c4 = min ||x||^2 over dD")
    if c4.status == "proved" and c4.enclosure[1] - c4.enclosure[0] > 1e-9:
        c4 = tighten_c4(c4, d, states, x4, seconds=clock.share(0.1))
    c4.notes.append(f"the optimiser's c4 = {k.c4:.12g} (SLSQP)")
    out["c4"] = c4
    L4, U4 = c4.enclosure

    # c3 (closed form), c1, c2 (exact eigenvalues) and the lambda bound
    c3 = sum((cc.max(cc.sqr(exact_interval(a)), cc.sqr(exact_interval(b))) for a, b in bounds), cc.Interval(0.0))
    out["c3"] = Certificate("c3 = max ||x||^2 over dX <= U", "proved", "closed form (the largest vertex of X, "
                            "||x||^2 being convex), enclosed by interval arithmetic", 0, 0.0,
                            enclosure=(c3.lb(), c3.ub()), bound=c3.ub())
    eig = _quadratic_eigen(energy.V, states)
    if eig is not None and L4 > -math.inf:
        c1, c2 = eig
        eps = exact_interval(cbf.eps)
        lb = (c2 * c3 - c1 * cc.Interval(L4, max(U4, L4))) / eps
        lam = exact_interval(energy.lam)
        st = "proved" if lam.lb() > lb.ub() else ("refuted" if lam.ub() <= lb.lb() else "undecided")
        out["lambda bound"] = Certificate(
            f"lambda = {float(energy.lam):.10g} > (c2 c3 - c1 c4) / eps", st,
            f"{st} from the closed forms c1 = {c1.mid():.10g}, c2 = {c2.mid():.10g} (sympy's exact eigenvalues of V's "
            "matrix), c3 (a vertex of X) and the certified enclosure of c4, in interval arithmetic", 0, 0.0,
            enclosure=(lb.lb(), lb.ub()))

    # CBF (i): B > 0 on D
    B = cbf.inner
    dl = 1e-3
    notes = []
    consts = [a for a in sp.Add.make_args(B) if not a.free_symbols]
    if len(consts) == 1 and (-consts[0]).is_positive:
        kk = -sp.log(-consts[0])
        if _zero(B - (sp.exp(-(d + kk)) - sp.exp(-kk))):
            notes.append(f"on all of D: B = exp(-(d + {kk})) - exp(-{kk}) > 0 exactly where d < 0")
    def cbf_i():
        ci = prove(B, states, R, where=[d + 10 * dl if notes else d + dl], open_box=bounds,
                   set_name=f"{{d <= -{10 * dl if notes else dl:g}}} in {Rname}",
                   statement=f"B > 0 on D away from dD (on d <= -{10 * dl if notes else dl:g})",
                   seconds=clock.share(0.1 if not notes else 0.5), max_boxes=clock.boxes(0.2))
        if notes:
            # the symbolic argument covers all of D; the branch and bound is a cross-check away from dD
            ci = Certificate("B > 0 on D", "proved" if ci.status != "refuted" else "refuted",
                             f"proved symbolically {notes[0]}; cross-check: {ci.status}, {ci.how}", ci.boxes,
                             ci.seconds, ci.point, ci.point_value)
        elif ci.status == "proved":
            ci.notes.append(f"not proved on the neighbourhood -{dl:g} < d < 0 of dD (B = 0 on dD)")
        out["CBF (i)"] = ci
    if not notes:
        cbf_i()
    else:
        out["CBF (i)"] = None        # proved symbolically: the cross-check runs last, on what time is left

    # CBF (ii): grad B . g = 0 => grad B . f <= 0 off D (outside X grad B = 0: it holds with equality)
    sys_ = manifold.system
    grad = sp.Matrix([B]).jacobian(states)
    Lg = list(grad * sys_.g)
    Lf = (grad * sys_.f)[0]
    t_ii = time.monotonic()
    try:
        parts, nts = _cbf_ii(Lg, Lf, states, bounds, d, clock)
    except (SSMCError, NotImplementedError, sp.PolynomialError) as exc:
        parts, nts = [Certificate("CBF (ii)", "undecided", f"undecided on a set of measure zero ({exc})", 0, 0.0)], []
    took = time.monotonic() - t_ii
    st = "refuted" if any(p.status == "refuted" for p in parts) else (
        "undecided" if any(p.status == "undecided" for p in parts) else "proved")
    how = {"proved": "proved by factoring with sympy: " + "; ".join(nts) if nts else "proved symbolically",
           "refuted": next((p.how for p in parts if p.status == "refuted"), ""),
           "undecided": "; ".join(p.how for p in parts if p.status == "undecided")}[st]
    cii = Certificate("grad B . g = 0 => grad B . f <= 0 off D", st, how, sum(p.boxes for p in parts), took,
                      point=next((p.point for p in parts if p.status == "refuted"), None),
                      notes=["outside X, B is constant: grad B = 0 and the condition holds with equality"])
    if st != "proved":
        cii.notes.extend(nts)
    out["CBF (ii)"] = cii

    # Assumption 1
    W_in, W_out = energy.split.inner, energy.split.outer
    item1 = prove(W_in, states, R, where=[d + dl], open_box=bounds, set_name=f"{{d <= -{dl:g}}} in {Rname}",
                  statement=f"W0 > 0 on D away from dD (on d <= -{dl:g})", seconds=clock.share(0.1),
                  max_boxes=clock.boxes(0.1))
    # on all of D, in closed form: W0 = V + lambda B + kappa > c1 ||x||^2 + kappa >= c1 c4 + kappa
    # (B > 0 on D, proved symbolically above; V >= c1 ||x||^2, c1 the smallest eigenvalue of V's
    # matrix; ||x||^2 >= c4 >= L on D), so a positive c1 L + kappa proves item 1 everywhere on D
    closed = None
    if notes and eig is not None and c4.status == "proved" and float(energy.lam) > 0:
        closed = eig[0] * cc.Interval(L4) + exact_interval(energy.kappa)
    if closed is not None and closed.lb() > 0 and item1.status != "refuted":
        item1 = Certificate("W0 > 0 on D", "proved", "proved in closed form on all of D: W0 = V + lambda B + kappa > "
                            f"c1 ||x||^2 + kappa >= c1 L + kappa in {outward(closed.lb(), closed.ub(), 6)} > 0 (B > 0 "
                            "on D symbolically, V >= c1 ||x||^2 with c1 the smallest eigenvalue of V's matrix, "
                            f"||x||^2 >= c4 >= L = {L4:.12g} certified); cross-check: {item1.how}",
                            item1.boxes, item1.seconds)
    elif item1.status != "refuted":
        item1.notes.append(f"not proved on -{dl:g} < d < 0, next to dD, where W0 tends to V + kappa"
                           + ("" if closed is None else f" (c1 L + kappa in {outward(closed.lb(), closed.ub(), 6)}, "
                              "not positive: zero margin)"))
    out["Assumption 1, item 1"] = item1
    w0 = interval_function([W_out], states)([cc.Interval(0.0)] * n)[0]
    st = "proved" if w0.ub() <= 0 else ("refuted" if w0.lb() > 0 else "undecided")
    out["Assumption 1, item 2"] = Certificate("W0(0) <= 0", st, f"{st} by interval evaluation at the origin: W0(0) "
                                              f"in {outward(w0.lb(), w0.ub(), 8)}", 1, 0.0,
                                              point=[0.0] * n if st == "refuted" else None)
    faces = [prove(-W_out, states, fb, fixed=[i], open_box=[(lo, hi) for lo, hi in fb],
                   set_name=f"the face {states[i]} = {fb[i][0]}", seconds=clock.share(0.1) / (2 * n), min_width=1e-9,
                   max_boxes=clock.boxes(0.05 / (2 * n)))
             for fb, i in _faces(bounds)]
    out["Assumption 1, item 3"] = _join(faces, "W0 < 0 on dX", "the 2n faces of X (W0 = V - lambda eps + kappa there)")

    # g0 non-singular outside F, on the checks' box
    out["g0 non-singular"] = _certify_g0(manifold, bounds, states, clock, share=0.6 if notes else 0.9)
    out["no spurious local minimum of W0"] = _certify_critical(manifold, states)
    if notes:
        cbf_i()
    return out


def _certify_critical(manifold, states):
    """The critical points of ``W0`` the sampled search lists (other than the origin), each
    verified by :func:`krawczyk_critical`: a verified minimum refutes "no spurious local minimum";
    otherwise the statement stays undecided, since no search excludes other critical points."""
    t0 = time.monotonic()
    cp = manifold.energy.critical_points()
    W = manifold.energy.split.inner
    statement = "no local minimum of W0 in X outside [D] other than the origin"
    verified, failed = [], []
    for p in cp["points"]:
        kr = krawczyk_critical(W, states, p["x"])
        (verified if kr is not None and kr["kind"] == p["kind"] else failed).append((p, kr))
    notes = [f"{p['kind']} at x = {fmt_point(kr['point'], '.9g')}: the Krawczyk test proves one critical point in "
             f"the box of radius 1e-6 around it, and the interval Hessian there its kind; W0 in "
             f"{outward(kr['value'].lb(), kr['value'].ub(), 8)}" for p, kr in verified]
    notes += [f"{p['kind']} at x = {fmt_point(p['x'], '.9g')}: not verified by the Krawczyk test" for p, _ in failed]
    listed = (f"the sampled search lists {len(cp['points'])} critical point(s) other than 0 ({cp['samples']} points, "
              f"{cp['seeds']} solves)")
    took = time.monotonic() - t0
    minima = [(p, kr) for p, kr in verified if kr["kind"] == "minimum"]
    if minima:
        p, kr = minima[0]
        return Certificate(statement, "refuted", f"refuted by the Krawczyk test: a unique critical point of W0 in a box "
                           f"of radius 1e-6 around x = {fmt_point(kr['point'], '.9g')}, a minimum (the interval "
                           f"Hessian's leading minors are positive there); {listed}", 0, took, point=kr["point"],
                           point_value=(kr["value"].lb(), kr["value"].ub()), notes=notes)
    return Certificate(statement, "undecided", f"undecided by the Krawczyk test of the listed points ({listed}): "
                       f"{len(verified)} of them verified, none a minimum; no search excludes other critical points",
                       0, took, notes=notes)


def _det(M):
    return M[0, 0] if M.shape == (1, 1) else M.det()


def _certify_g0(manifold, bounds, states, clock, share=0.9):
    n = len(states)
    box = manifold.default_bounds()
    big = [(sp.Rational(float(a)), sp.Rational(float(b))) for a, b in box]
    g0 = manifold.g0
    det_out = sp.expand(_det(g0.outer))
    parts = []
    for slab in _collar(big, bounds):
        parts.append(prove(det_out, states, slab, set_name="outside X", seconds=clock.share(0.15) / (2 * n),
                           min_width=1e-9, two_sided=True, max_boxes=clock.boxes(0.05 / (2 * n))))
    setname = f"the checks' box {_box_text(box)} outside X"
    kind = manifold.F_kind
    if kind != "X":
        level = 0.0 if kind == "D0" else -float(manifold.eta)
        W_in = manifold.energy.split.inner
        det_in = _det(g0.inner)
        # X minus F = {x in X : W0 <= level}; next to dX the barrier's derivatives have poles,
        # enclosed whole as t^a exp(-b t) where the barrier allows it (_pole_form)
        exprs = [det_in, W_in - sp.Float(level)]
        fun = pole_aware_function(exprs, states, manifold.energy.cbf.unsafe.level, bounds)
        cert = prove(det_in, states, bounds, where=exprs[1:], open_box=bounds, fun=fun,
                     set_name=f"X minus F = {{W0 <= {level:.6g}}}", seconds=clock.share(share), min_width=1e-6,
                     two_sided=True, max_boxes=clock.boxes(0.1))
        cert.notes.append("next to dX, t_i = 1/q_i enclosed with t^a exp(-b t) whole" if fun is not None else
                          "no pole-aware form: boxes touching dX may stay undecided")
        parts.append(cert)
        setname += " and inside X minus F"
    cert = _join(parts, "det g0 != 0 outside F", setname)
    if cert.status == "proved" and cert.bound is not None:
        cert.statement = f"|det g0| >= {cert.bound:.6g} > 0 outside F"
        cert.how += f": |det g0| >= m = {cert.bound:.6g}"
    return cert


# --- the poles of the barrier on dX: exp(-t) t^a, enclosed by its shape ----------------------

class _Phi(sp.Function):
    """``_Phi(a, b, t) = t^a exp(-b t)`` (``a >= 0``, ``b > 0``), kept whole for its enclosure."""

    nargs = 3


def _phi_interval(a, b, t):
    """An enclosure of ``t^a exp(-b t)`` over the interval ``t`` (``t >= 0``): it rises up to
    ``t* = a / b`` and falls after, so its range is spanned by the ends and, inside, by ``t*``."""
    c = _codac()
    lo, hi = max(t.lb(), 0.0), t.ub()

    def at(v):
        if v == math.inf:
            return c.Interval(0.0)
        iv = c.Interval(v)
        return c.pow(iv, a) * c.exp(-b * iv) if a else c.exp(-b * iv)
    ends = [at(lo), at(hi)]
    lb = min(e.lb() for e in ends)
    ub = max(e.ub() for e in ends)
    if a and lo < a / b < hi:
        ub = max(ub, at(a / b).ub() * (1 + 1e-15) + 1e-300)
    return c.Interval(max(lb, 0.0), ub)


class _PoleFunction:
    """Expressions of the states whose poles on ``dX`` come as ``t_i = 1/q_i(x_i)`` inside
    ``exp(-sum t_i)``: rewritten in ``(x, t)`` with every ``t_i^a exp(-b t_i)`` kept whole
    (:func:`_phi_interval`), so a box touching ``dX`` (``t_i`` up to infinity) still gets a finite
    enclosure.  ``t_i``'s enclosure is ``1 / q_i`` over the box, with ``q_i > 0`` on the open
    ``X`` proved by sympy (so ``t_i`` is positive and unbounded only at ``dX``)."""

    def __init__(self, exprs, states, qs, tsyms):
        self.states, self.qs, self.tsyms = tuple(states), qs, tsyms
        self.q_fun = interval_function([q for q in qs.values()], self.states)
        self.order = list(qs)
        self.fun = interval_function(exprs, self.states + tuple(tsyms[i] for i in self.order))
        # the emitter's _f namespace gets _Phi
        self.fun._fun.__globals__["_f"] = _PhiNamespace()

    def __call__(self, box):
        c = _codac()
        box = [b if isinstance(b, c.Interval) else c.Interval(float(b[0]), float(b[1])) for b in box]
        ts = []
        for q in self.q_fun(box):
            if q.ub() <= 0:
                return [c.Interval.empty()] * len(self.fun.exprs)
            ts.append(c.Interval(1.0 / q.ub() * (1 - 1e-15), math.inf) if q.lb() <= 0 else
                      c.Interval(1.0) / q)
        return self.fun._fun(box + ts)


class _PhiNamespace:
    """codac's functions, and ``phi`` for :class:`_Phi`."""

    def __getattr__(self, name):
        return getattr(_codac(), name)

    @staticmethod
    def phi(a, b, t):
        return _phi_interval(a, b, t)


def _pole_form(exprs, states, level, bounds):
    """``exprs`` rewritten for :class:`_PoleFunction`, or ``None`` when the rewriting does not apply.

    The level ``d = c0 + sum_i 1/q_i(x_i)`` (the paper's barriers) gives ``t_i = 1/q_i``; every
    ``q_i`` is replaced by ``1/t_i``, the exponentials split (``exp(-t_1 - t_2) = exp(-t_1)
    exp(-t_2)``), and each product ``t_i^a exp(-b t_i)`` of the expanded sum becomes
    ``_Phi(a, b, t_i)``.  Anything left with a pole (a power of ``t_i`` without its exponential,
    a negative power of a state's expression) refuses the rewriting."""
    sep = _separable_terms(level, states)
    if sep is None:
        return None
    qs, tsyms = {}, {}
    for i, T in sep[1].items():
        if not (T.is_Pow and T.exp == -1):
            return None
        q = T.base
        sol = sp.solve_univariate_inequality(q > 0, states[i], relational=False)
        if not sp.Interval.open(*bounds[i]).is_subset(sol):
            return None
        qs[i], tsyms[i] = q, sp.Symbol(f"_pole_t{i}", positive=True)
    out = []
    for e in exprs:
        f = e
        for i, q in qs.items():
            f = f.subs(q, 1 / tsyms[i])
        f = sp.expand(f, power_exp=True)
        terms = []
        for term in sp.Add.make_args(f):
            factors, powers, rates = [], {i: 0 for i in qs}, {i: 0 for i in qs}
            for fac in sp.Mul.make_args(term):
                base, k = fac.as_base_exp()
                hit = [i for i in qs if base == tsyms[i]]
                if hit and k.is_Integer:
                    powers[hit[0]] += int(k)
                    continue
                if isinstance(fac, sp.exp) or base is sp.E:
                    arg = fac.args[0] if isinstance(fac, sp.exp) else k
                    hit = [i for i in qs if arg.has(tsyms[i])]
                    if len(hit) == 1:
                        rate = -sp.expand(arg).coeff(tsyms[hit[0]])
                        rest = sp.expand(arg + rate * tsyms[hit[0]])
                        if rate.is_number and not rest.has(tsyms[hit[0]]):
                            rates[hit[0]] += rate
                            factors.append(sp.exp(rest))
                            continue
                    if hit:
                        return None
                if any(fac.has(tsyms[i]) for i in qs):
                    return None
                factors.append(fac)
            for i in qs:
                a, b = powers[i], rates[i]
                if a < 0:
                    return None
                if a == 0 and b == 0:
                    continue
                if not (b.is_Integer and b > 0):
                    return None
                factors.append(_Phi(a, b, tsyms[i]))
            terms.append(sp.Mul(*factors))
        g = sp.Add(*terms)
        # no pole left: every negative power is of a base that does not vanish on the box (a number)
        for p in g.atoms(sp.Pow):
            if p.exp.is_negative and p.base.free_symbols & set(states):
                return None
        out.append(g)
    return out, qs, tsyms


def pole_aware_function(exprs, states, level, bounds):
    """An interval function of ``exprs`` that stays finite on boxes touching ``dX``, or ``None``.

    For a barrier ``exp(-h)`` with ``h = d - c0 = sum_i 1/q_i(x_i)`` (the paper's), the
    derivatives of ``B`` have poles on ``dX`` that plain interval arithmetic turns into
    ``[0, inf] * [.., inf]``.  Rewritten in ``t_i = 1/q_i``, each product ``t_i^a exp(-b t_i)`` is
    enclosed whole, by its shape (it rises up to ``a / b``, then falls to 0), and ``t_i`` over a
    box touching ``dX`` is ``[1/max q_i, inf]``, with ``q_i > 0`` on the open ``X`` proved by sympy.

    Parameters
    ----------
    exprs : sequence of sympy expressions
    states : sequence of sympy.Symbol
    level : sympy expression
        ``d``, the level of ``D``.
    bounds : sequence of (lo, hi)
        ``X``'s exact bounds.

    Returns
    -------
    callable or None
        ``f(box)``, a list of intervals like :class:`IntervalFunction`'s (empty intervals for a box
        outside ``X``); ``None`` when ``d`` is not of that form or a pole is left after the rewriting.
    """
    pf = _pole_form(list(exprs), tuple(states), level, [tuple(sp.sympify(v) for v in b) for b in bounds])
    return None if pf is None else _PoleFunction(pf[0], tuple(states), pf[1], pf[2])



# --- Krawczyk: the KKT point of c4, unique in a box ------------------------------------------

def krawczyk_kkt(level, states, x0, radius=1e-6, iterations=8):
    """Verify a KKT point of ``min ||x||^2`` on ``{d = 0}`` by the Krawczyk test: unique in a box.

    ``F(x, nu) = (2 x - nu grad d(x), d(x))``; around the point ``z = (x0, nu0)`` (refined by a
    few Newton steps in floats), with ``Y`` the inverse of ``F``'s Jacobian at ``z``, the Krawczyk
    operator ``K(Z) = z - Y F(z) + (I - Y J(Z)) (Z - z)`` over ``Z = z +- radius`` is evaluated
    in interval arithmetic.  ``K(Z)`` inside the interior of ``Z`` proves that ``Z`` holds exactly
    one zero of ``F`` (a KKT point), inside ``K(Z)``.

    Parameters
    ----------
    level : sympy expression
        ``d``.
    states : sequence of sympy.Symbol
    x0 : array_like
        The optimiser's minimiser.
    radius : float, optional
        The half-width of ``Z`` (default ``1e-6``).
    iterations : int, optional
        The float Newton steps before the test.

    Returns
    -------
    dict or None
        ``box`` (``Z``, a list of intervals: ``x`` then ``nu``), ``K`` (``K(Z)``) and ``value``
        (the enclosure of ``||x||^2`` over ``K``'s ``x``); ``None`` when the test fails.
    """
    states = tuple(states)
    n = len(states)
    nu = sp.Symbol("_kkt_nu")
    grad = [sp.diff(level, s) for s in states]
    F = [2 * s - nu * g for s, g in zip(states, grad)] + [level]
    x = np.asarray(x0, dtype=float)
    gd = np.asarray([float(g.subs(dict(zip(states, x)))) for g in grad])
    z = np.append(x, 2 * x @ gd / (gd @ gd))
    out = _krawczyk(F, states + (nu,), z, radius, iterations)
    if out is None:
        return None
    c = _codac()
    K = out["K"]
    value = sum((c.sqr(K[i]) for i in range(n)), c.Interval(0.0))
    return {"box": out["box"], "K": K, "value": value, "point": out["point"]}


def _krawczyk(F, variables, z, radius, iterations):
    """The Krawczyk test of ``F = 0`` (sympy expressions of ``variables``) around the float start
    ``z``, refined first by ``iterations`` Newton steps: ``{"box": Z, "K": K(Z) narrowed, "point":
    the refined z}`` when ``Z = z +- radius`` holds exactly one zero (inside ``K``), else ``None``."""
    c = _codac()
    variables = tuple(variables)
    J = [[sp.diff(f, v) for v in variables] for f in F]
    fF = interval_function(F, variables)
    fJ = interval_function([e for row in J for e in row], variables)
    nF = sp.lambdify(variables, F, "math")
    nJ = sp.lambdify(variables, J, "math")
    z = np.asarray(z, dtype=float)
    try:
        for _ in range(iterations):
            z = z - np.linalg.solve(np.array(nJ(*z), dtype=float), np.array(nF(*z), dtype=float))
        Y = np.linalg.inv(np.array(nJ(*z), dtype=float))
    except (np.linalg.LinAlgError, ValueError, ZeroDivisionError, OverflowError):
        return None
    m = len(variables)

    def krawczyk(Z):
        zc = [Zi.mid() for Zi in Z]
        Fz = fF([c.Interval(v) for v in zc])
        JZ = fJ(Z)
        K = []
        for i in range(m):
            acc = c.Interval(float(zc[i]))
            for k in range(m):
                acc = acc - c.Interval(float(Y[i, k])) * Fz[k]
            for j in range(m):
                # (I - Y J(Z))_ij
                e = c.Interval(1.0 if i == j else 0.0)
                for k in range(m):
                    e = e - c.Interval(float(Y[i, k])) * JZ[k * m + j]
                acc = acc + e * (Z[j] - c.Interval(float(zc[j])))
            K.append(acc)
        return K
    Z0 = [c.Interval(v - radius, v + radius) for v in z]
    K = krawczyk(Z0)
    if not all(Zi.lb() < Ki.lb() and Ki.ub() < Zi.ub() for Ki, Zi in zip(K, Z0)):
        return None
    # unique in Z0; K holds it, and so does every K(K) intersected with it (tighter)
    for _ in range(6):
        K2 = krawczyk(K)
        K = [a & b for a, b in zip(K, K2)]
        if any(k.is_empty() for k in K):
            return None
    return {"box": Z0, "K": K, "point": [float(v) for v in z]}


def _interval_det(M):
    """The determinant of a small square matrix of intervals (cofactor expansion): an enclosure."""
    if len(M) == 1:
        return M[0][0]
    acc = None
    for j in range(len(M)):
        term = M[0][j] * _interval_det([row[:j] + row[j + 1:] for row in M[1:]])
        acc = term if acc is None else (acc - term if j % 2 else acc + term)
    return acc


def krawczyk_critical(expr, states, x0, radius=1e-6, iterations=8):
    """Verify a critical point of ``expr`` (``grad expr = 0``) near ``x0`` by the Krawczyk test,
    and its kind from the interval Hessian over the box that holds it.

    Parameters
    ----------
    expr : sympy expression
        ``W0`` (its part inside ``X``), smooth near ``x0``.
    states : sequence of sympy.Symbol
    x0 : array_like
        The float critical point (e.g. of :meth:`ssmc.energy.EnergyFunction.critical_points`).
    radius : float, optional
        The half-width of the box tested (default ``1e-6``).
    iterations : int, optional
        The float Newton steps before the test.

    Returns
    -------
    dict or None
        ``box`` (the box tested), ``K`` (a box inside it holding the unique critical point),
        ``kind`` (``"minimum"``, ``"maximum"`` or ``"saddle"`` when the interval Hessian over ``K``
        proves it: definite by its leading minors; indefinite by a negative principal 2 x 2 minor
        or diagonal entries of both signs, and non-singular; ``None`` when it does not) and ``value`` (``expr``'s enclosure over
        ``K``); ``None`` when the test fails.
    """
    c = _codac()
    states = tuple(states)
    n = len(states)
    grad = [sp.diff(expr, s) for s in states]
    out = _krawczyk(grad, states, np.asarray(x0, dtype=float), radius, iterations)
    if out is None:
        return None
    K = out["K"]
    h = interval_function(list(sp.hessian(expr, states)), states)(K)
    # the leading minors of the interval Hessian, by cofactor expansion in interval arithmetic
    minors = [_interval_det([[h[i * n + j] for j in range(k)] for i in range(k)]) for k in range(1, n + 1)]
    kind = None
    if all(mk.lb() > 0 for mk in minors):
        kind = "minimum"
    elif all((mk.ub() < 0) if k % 2 == 1 else (mk.lb() > 0) for k, mk in enumerate(minors, start=1)):
        kind = "maximum"
    else:
        # indefinite: a principal 2 x 2 minor below 0, or diagonal entries of both signs (a semidefinite
        # matrix has neither); non-degenerate: its determinant excludes 0
        pair = any((h[i * n + i] * h[j * n + j] - c.sqr(h[i * n + j])).ub() < 0
                   for i in range(n) for j in range(i + 1, n))
        signs = any(h[i * n + i].lb() > 0 for i in range(n)) and any(h[i * n + i].ub() < 0 for i in range(n))
        if (pair or signs) and (minors[-1].lb() > 0 or minors[-1].ub() < 0):
            kind = "saddle"
    value = interval_function([expr], states)(K)[0]
    return {"box": out["box"], "K": K, "kind": kind, "value": value, "point": out["point"]}


def _kkt_excluded(box, level, states, fun_cache):
    """No KKT point of ``min ||x||^2`` on ``{d = 0}`` in ``box``: ``d`` excludes 0, or the
    stationarity residual ``2 x - nu grad d`` with ``nu = 2 x . grad d / |grad d|^2`` excludes 0
    in some component (``fun_cache``: the compiled functions)."""
    if "f" not in fun_cache:
        grad = [sp.diff(level, s) for s in states]
        g2 = sum(g ** 2 for g in grad)
        nu = 2 * sum(s * g for s, g in zip(states, grad)) / g2
        fun_cache["f"] = interval_function([level, g2] + [2 * s - nu * g for s, g in zip(states, grad)], states)
    v = fun_cache["f"](box)
    if v[0].lb() > 0 or v[0].ub() < 0:
        return True
    if v[1].lb() <= 0:
        return False
    return any(r.lb() > 0 or r.ub() < 0 for r in v[2:])


def tighten_c4(cert, level, states, x0, seconds=30.0):
    """A tighter ``c4``: the Krawczyk-verified KKT point (:func:`krawczyk_kkt`) when every box
    the branch and bound left either holds no KKT point or lies inside the Krawczyk box.

    The minimiser of ``||x||^2`` over ``closure(D)`` lies on ``dD`` in one of the live boxes.  A
    live box either holds no KKT point (``d`` or the stationarity residual excludes 0 on it), or
    lies inside the Krawczyk box ``Z`` with its multiplier ``2 x . grad d / |grad d|^2`` inside
    ``Z``'s (split until one of the two holds).  In ``Z`` every Jacobian is non-singular (the
    Krawczyk test proves it), so ``grad d != 0`` and the minimiser there is a KKT point: the
    unique one.

    Parameters
    ----------
    cert : Certificate
        :func:`enclose_minimum`'s, with its live boxes.
    level : sympy expression
    states : sequence of sympy.Symbol
    x0 : array_like
        The optimiser's minimiser.
    seconds : float, optional
        The time budget of the splitting (default 30).

    Returns
    -------
    Certificate
        ``cert`` with the tighter enclosure and the argument in ``how``, or ``cert`` unchanged.
    """
    seconds = check_budget("tighten_c4: seconds", seconds)
    live = getattr(cert, "live", None)
    if not live or cert.enclosure is None:
        return cert
    t0 = time.monotonic()
    states = tuple(states)
    n = len(states)
    cache = {}
    kept = [b for b in live if not _kkt_excluded(b, level, states, cache)]
    L, U = cert.enclosure
    for radius in (0.05, 0.03, 0.02, 0.015, 0.012, 1e-2, 3e-3, 1e-3, 1e-4, 1e-6):
        kr = krawczyk_kkt(level, states, x0, radius)
        if kr is None:
            continue
        Zx = kr["box"][:n]

        Znu = kr["box"][n]
        grad = [sp.diff(level, st) for st in states]
        fnu = cache.setdefault("nu", interval_function([2 * sum(a * g for a, g in zip(states, grad))
                                                         / sum(g ** 2 for g in grad)], states))

        def inside(b):
            # inside Z: x in Z's x and the multiplier nu = 2 x . grad d / |grad d|^2 in Z's nu, so
            # a KKT point in b is a zero of F in Z (the unique one)
            if not all(Zi.lb() <= b[i].lb() and b[i].ub() <= Zi.ub() for i, Zi in enumerate(Zx)):
                return False
            v = fnu(b)[0]
            return Znu.lb() <= v.lb() and v.ub() <= Znu.ub()
        # a live box reaching out of Z is split until each part is inside Z or holds no KKT point
        work, covered = [(b, 0) for b in kept], True
        w0 = [max(iv.diam(), 1e-300) for iv in kept[0]] if kept else []
        while work and covered:
            b, depth = work.pop()
            if inside(b) or _kkt_excluded(b, level, states, cache):
                continue
            parts = _split(b, w0, ()) if depth < 4 * n + 8 else None
            if parts is None or time.monotonic() - t0 > seconds:
                covered = False
                break
            work.extend((p, depth + 1) for p in parts)
        if covered:
            v = kr["value"]
            lo, hi = min(v.lb(), U), min(v.ub(), U)
            out = Certificate(cert.statement, "proved", cert.how + f"; then the Krawczyk test (interval Newton) proved "
                              f"one KKT point in a box of radius {radius:g} around the optimiser's, holding every one "
                              f"of the {len(kept)} live boxes that are not excluded by the KKT conditions "
                              f"({len(live) - len(kept)} are): c4 is its ||x||^2", cert.boxes,
                              cert.seconds + time.monotonic() - t0, enclosure=(float(lo), float(hi)), point=cert.point,
                              notes=list(cert.notes))
            return out
    cert.notes.append(f"the Krawczyk test did not cover the {len(kept)} live boxes: the enclosure is the branch "
                      "and bound's")
    return cert


# every public function, and the interval functions' evaluation, run in codac's rounding mode
for _name in ("interval_function", "exact_interval", "prove", "enclose_minimum", "reduce_to_unsafe_box",
              "certify_D_inside_X", "certify_design", "pole_aware_function", "krawczyk_kkt", "krawczyk_critical",
              "tighten_c4"):
    globals()[_name] = _in_interval_mode(globals()[_name])
for _cls in (IntervalFunction, _PoleFunction):
    for _meth in ("__init__", "__call__"):
        if _meth in _cls.__dict__:
            setattr(_cls, _meth, _in_interval_mode(_cls.__dict__[_meth]))
del _name, _cls, _meth

