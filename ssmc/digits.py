"""Portable digits: print only what holds on every machine.

Last bits differ between machines (the C library's ``libm``, with or without FMA; numpy's SIMD
kernels; OpenBLAS), and a chattering run or the nominal law near ``b = 0`` amplifies them.  A
number is therefore printed with the digits that survive a relative ``1e-12`` perturbation of
its inputs, never with a float's ``repr``.  This module holds the one rule that decides them,
:func:`shown`, and the perturbation that measures the spread, :func:`perturbed`.

The rule
--------
Let ``[lo, hi]`` be the range of a number over several perturbed runs (in more than one
floating-point environment), widened on each side by ``10 (hi - lo)`` and by at least
``1e-12 |v|``.  The number prints with the largest count of significant digits, at most
:data:`MAX_DIGITS`, at which every point of the widened range prints the same.  If fewer than
2 digits hold, the range the runs gave is printed, rounded outward at the leading digit of its
width (``"between 0.147 and 0.150"``).

* an integer that is the same in every run prints exactly; one that varies (steps to an event,
  crossings of a chattering run) follows the float rule, as ``"about 1.3·10⁵"``;
* a verdict or any other text prints only if it is the same in every run; otherwise
  ``"sensitive: both X and Y occur under 1e-12 perturbations"``.

:data:`MAX_DIGITS` is a presentation limit, the same for every number of the book; the rule
may only lower it.

The perturbation
----------------
:func:`perturbed` is the identity, unless a perturbation is active: inside
``with perturbation(seed):`` or in a process started with ``SSMC_PERTURB_SEED=<seed>``.  Then
each call multiplies its argument by ``1 + 1e-12 u``, ``u`` uniform in ``[-1, 1]`` from a
generator seeded by ``seed`` (so a perturbed run is reproducible on one machine).  The package
calls it on

* the initial state of every run: :func:`ssmc.simulation.simulate`, batches and maps, and the
  continuous-time solvers (:func:`ssmc.filippov.nominal_filippov`,
  :func:`~ssmc.continuous.variable_step_run`, :func:`~ssmc.sliding.sliding_reference`);
* the start points of the optimisers behind the design numbers: the centre of ``D``
  (Nelder-Mead), ``c4`` (SLSQP from the nearest boundary samples), the critical points of the
  barrier (a root finder), the singular points of ``g0`` (Nelder-Mead), and the bracket of the
  bounded search along a branch of ``{sigma = 0}``.

* the problem's own parameters, by :func:`perturbed_expr` and :func:`parameter`: every number
  in an expression where it becomes numeric code (``lambdify`` through
  :func:`ssmc.symbolic.lambdify`, and the generated loop of :mod:`ssmc.codegen`) -- the
  coefficients of ``f``, ``g``, ``delta``, ``V`` and ``B``, the box of ``X``, ``lambda``,
  ``kappa``, ``rho`` -- and the scalar parameters of a design: ``phi``'s ``alpha`` and ``beta``
  (or its amplitude), the controllers' ``q`` and ``gamma``.  A parameter is perturbed by its
  value: every occurrence of one number gets the same factor in one run, so ``f``, its
  gradient's coefficients and the loop stay one problem.  Exponents are not perturbed (``x**2``
  stays a square), nor is the geometry: the numbers of ``X`` and of ``B`` (with its level set
  ``D``) stay exact, since ``B``'s poles are ``dX`` by construction (:func:`protect`).  The symbolic layer (identities, exact checks against the paper's formulas)
  is never perturbed: it is exact on every machine.

Not perturbed: the bounded search for ``beta`` in :mod:`ssmc.design` (its start is a bracket
that the problem's numbers, perturbed, move).
"""
from __future__ import annotations

import contextlib
import hashlib
import math
import os
import re
from dataclasses import dataclass

import numpy as np

from .errors import SSMCError

__all__ = ["REL", "MAX_DIGITS", "WIDEN", "Spread", "spread_of", "portable_digits", "shown",
           "format_sig", "rounded", "perturbed", "perturbation", "active_seed", "sensitive_text",
           "parameter", "perturbed_expr", "protect"]

#: The relative size of the perturbation of every numeric input.
REL = 1e-12
#: The most significant digits any number prints with (a presentation limit: the check table's
#: recomputed values need 7, as the paper prints lambda = 487.5263).
MAX_DIGITS = 7
#: How far the observed range is widened on each side, in multiples of its width.
WIDEN = 10.0

_SUPER = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


# --------------------------------------------------------------------------- formatting
def format_sig(v, digits):
    """``v`` to ``digits`` significant digits, trailing zeros dropped (never padded).

    Plain decimals from ``1e-4`` up to ``1e6`` where every written digit is significant (so
    ``1000`` at 4 digits); otherwise ``m·10ᵉ`` with a Unicode superscript exponent
    (``132668`` at 2 digits is ``1.3·10⁵``, ``2.5·10⁻⁶``).  ``inf``/``nan`` are spelled out.

    Parameters
    ----------
    v : float
        The number.
    digits : int
        Significant digits (at least 1 is used).

    Returns
    -------
    str
    """
    v = float(v)
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if v == 0:
        return "0"
    digits = max(1, int(digits))
    s = f"{v:.{digits - 1}e}"          # d.ddd e±XX: exactly `digits` significant digits
    mant, exp = s.split("e")
    e = int(exp)
    if -4 <= e < max(digits, 1) and e < 6:
        # the same rounding, written positionally (every digit written is significant)
        decimals = max(0, digits - 1 - e)
        out = f"{float(s):.{decimals}f}"
        if "." in out:
            out = out.rstrip("0").rstrip(".")
        return out
    if "." in mant:
        mant = mant.rstrip("0").rstrip(".")
    return f"{mant}·10{str(e).translate(_SUPER)}"


def rounded(values, decimals):
    """``np.round(values, decimals).tolist()`` without negative zeros: ``[1.183503, 0.0]``,
    never ``[1.183503, -0.0]`` (nested lists keep the array's shape; a scalar gives a float).
    For coordinates quoted in a message, whose sign of zero follows the last bits.

    Parameters
    ----------
    values : float or array_like
        The numbers.
    decimals : int
        Decimals kept.

    Returns
    -------
    float or list
    """
    import numpy as np

    return (np.round(np.asarray(values, dtype=float), int(decimals)) + 0.0).tolist()   # -0.0 + 0.0 == +0.0


@dataclass(frozen=True)
class Spread:
    """The range of a number over perturbed runs: ``lo <= hi``, from ``runs`` runs.

    Attributes
    ----------
    lo, hi : float
        The smallest and largest value seen.
    runs : int
        The number of runs (default 1).
    """

    lo: float
    hi: float
    runs: int = 1

    def widened(self, value=None):
        """``[lo, hi]`` widened by ``WIDEN (hi - lo)`` and by at least ``REL |v|`` per side.

        Parameters
        ----------
        value : float, optional
            ``v``, the value whose size sets the least widening (default ``hi``); the scale is the
            largest of ``|lo|``, ``|hi|`` and ``|v|``.

        Returns
        -------
        lo, hi : float
            The widened ends.
        """
        v = self.hi if value is None else float(value)
        scale = max(abs(self.lo), abs(self.hi), abs(v))
        pad = max(WIDEN * (self.hi - self.lo), REL * scale)
        return self.lo - pad, self.hi + pad


def spread_of(values):
    """The :class:`Spread` of a sequence of numbers (all finite), or ``None`` if any is not.

    Parameters
    ----------
    values : iterable of float
        The values seen.

    Returns
    -------
    Spread or None
        ``None`` also for an empty sequence.
    """
    vals = [float(v) for v in values]
    if not vals or not all(math.isfinite(v) for v in vals):
        return None
    return Spread(min(vals), max(vals), len(vals))


def portable_digits(spread, max_digits=MAX_DIGITS):
    """The largest count of significant digits ``d <= max_digits`` at which both ends of the
    widened ``spread`` print the same (rounding to ``d`` significant digits is monotone on a
    range of one sign, so then every point between them prints the same); 0 if not even one
    digit holds or the range changes sign.

    Parameters
    ----------
    spread : Spread
        The range of the number.
    max_digits : int, optional
        The most digits (default :data:`MAX_DIGITS`).

    Returns
    -------
    int
        ``max_digits`` when both widened ends are 0.
    """
    lo, hi = spread.widened()
    if lo == 0 and hi == 0:
        return max_digits
    if lo < 0 < hi or (lo == 0) != (hi == 0):
        return 0
    for d in range(max_digits, 0, -1):
        if format_sig(lo, d) == format_sig(hi, d):
            return d
    return 0


def _outward(lo, hi):
    """``[lo, hi]`` rounded outward at the leading digit of its width, as two texts
    (``[0.1478, 0.1499]`` -> ``("0.147", "0.150")``), in exact decimal arithmetic on the binary
    values, so the printed ends enclose them."""
    from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal

    width = hi - lo
    mag = width if width > 0 else max(abs(lo), abs(hi))
    if mag == 0:
        return "0", "0"
    e = math.floor(math.log10(mag))
    q = Decimal(1).scaleb(e)
    ends = (Decimal(lo).quantize(q, rounding=ROUND_FLOOR), Decimal(hi).quantize(q, rounding=ROUND_CEILING))
    if -6 <= e <= 6:
        return tuple(f"{x:f}" if x != 0 else "0" for x in ends)
    top = max(abs(x) for x in ends)
    sig = max(1, math.floor(math.log10(top)) - e + 1)
    return tuple(format_sig(float(x), sig) for x in ends)


def shown(value, spread=None, *, integer=False, max_digits=MAX_DIGITS):
    """The text a number prints as, by the rule of this module.

    Parameters
    ----------
    value : float
        The number computed in this run.
    spread : Spread, optional
        Its range over the perturbed runs (``None``: only this run, widened by ``REL |value|``).
    integer : bool, optional
        The number is an integer; if the spread has zero width it prints exactly.
    max_digits : int, optional
        The most significant digits (default :data:`MAX_DIGITS`).

    Returns
    -------
    str
        The number at :func:`portable_digits` digits (``"about "`` before an integer whose runs
        differ), or, when fewer than two digits hold, ``"between a and b"``: the range rounded
        outward.  A value that is not finite is spelled out.

    Raises
    ------
    SSMCError
        If ``value`` lies outside the widened spread: the digits chosen for it do not cover this
        machine's result.
    """
    v = float(value)
    if spread is None:
        spread = Spread(v, v, 1) if math.isfinite(v) else None
    if spread is None or not math.isfinite(v):
        return format_sig(v, max_digits)
    lo, hi = spread.widened(v)
    if not (lo <= v <= hi):
        raise SSMCError(f"digits: the value {v!r} lies outside the range [{spread.lo!r}, {spread.hi!r}] "
                        f"(widened to [{lo!r}, {hi!r}]) that chose its digits; rerun the digits study "
                        "(dev/digits_study.py) or report the machine")
    if integer and spread.lo == spread.hi:
        return str(int(round(v)))
    d = portable_digits(spread, max_digits)
    prefix = "about " if integer else ""
    if d >= 2:
        return prefix + format_sig(v, d)
    # fewer than two digits hold: the range the runs gave, rounded outward
    a, b = _outward(spread.lo, spread.hi)
    return f"between {a} and {b}"


_NUMBER = re.compile(r"(-?\d+(?:\.\d+)?(?:[eE][+-]?\d+)?)")


def sensitive_text(values):
    """The text printed for a verdict or phrase that differs between runs (``values``: the
    texts seen), never a count of them:

    * two texts: ``"sensitive: both X and Y occur under 1e-12 perturbations"``;
    * more, all the same words around their numbers (a phrase with a number that varies): the
      phrase with each varying number replaced by the interval of its values, ``"sensitive:
      enters X at t = [0.6119, 0.6128] s under 1e-12 perturbations"``;
    * otherwise every text: ``"sensitive: A, B and C occur under 1e-12 perturbations"`` (the
      first five and the last when there are more; ``;`` between texts that hold a comma).

    Texts that contain " and " are quoted (“…”), so that the list reads unambiguously.

    Parameters
    ----------
    values : iterable
        The texts seen (converted with ``str``; repeats count once).

    Returns
    -------
    str

    Raises
    ------
    SSMCError
        When fewer than two different texts are given.
    """
    vals = sorted({str(v) for v in values})
    if len(vals) < 2:
        raise SSMCError("sensitive_text: needs at least two different values")
    if len(vals) == 2:
        a, b = (f"“{v}”" for v in vals) if any(" and " in v for v in vals) else vals
        return f"sensitive: both {a} and {b} occur under 1e-12 perturbations"
    parts = [_NUMBER.split(v) for v in vals]
    if len({len(p) for p in parts}) == 1 and all(len({p[i] for p in parts}) == 1 for i in range(0, len(parts[0]), 2)):
        out = []
        for i, piece in enumerate(parts[0]):
            if i % 2 == 0 or len({p[i] for p in parts}) == 1:
                out.append(piece)
            else:
                seen = sorted({p[i] for p in parts}, key=float)
                out.append(f"[{seen[0]}, {seen[-1]}]")
        return f"sensitive: {''.join(out)} under 1e-12 perturbations"
    if any(" and " in v for v in vals):
        vals = [f"“{v}”" for v in vals]
    shown = vals if len(vals) <= 6 else vals[:5] + ["…", vals[-1]]
    sep = "; " if any("," in v for v in vals) else ", "
    return f"sensitive: {sep.join(shown[:-1])} and {shown[-1]} occur under 1e-12 perturbations"


# --------------------------------------------------------------------------- perturbation
_state = {"seed": None, "rng": None, "calls": 0}


def _env_seed():
    s = os.environ.get("SSMC_PERTURB_SEED", "").strip()
    if not s:
        return None
    try:
        return int(s)
    except ValueError:
        raise SSMCError(f"SSMC_PERTURB_SEED: expected an integer seed, got {s!r}") from None


def active_seed():
    """The seed of the active perturbation, or ``None``.

    Without an active :func:`perturbation` block, the seed of ``SSMC_PERTURB_SEED`` when that is
    set (it is then activated).

    Returns
    -------
    int or None
    """
    if _state["seed"] is None and _state["rng"] is None:
        seed = _env_seed()
        if seed is not None:
            _state["seed"], _state["rng"] = seed, np.random.default_rng(seed)
    return _state["seed"]


def perturbed(x):
    """``x`` times ``1 + REL u`` elementwise (``u`` uniform in ``[-1, 1]``) when a perturbation
    is active (:func:`perturbation`, ``SSMC_PERTURB_SEED``), else ``x`` unchanged.

    Parameters
    ----------
    x : float or array_like
        The number(s).

    Returns
    -------
    float or numpy.ndarray
        A float (for a scalar) or a new float array; with no perturbation, the argument
        converted the same way, so callers see one type either way.
    """
    scalar = np.ndim(x) == 0
    arr = np.array(x, dtype=float)
    if active_seed() is not None:
        u = _state["rng"].uniform(-1.0, 1.0, size=arr.shape)
        arr = arr * (1.0 + REL * u)
        _state["calls"] += 1
    return float(arr) if scalar else arr


def _factor(value):
    """``1 + REL u`` with ``u`` in ``[-1, 1]`` a function of the active seed and of ``value``
    alone: one problem parameter gets one factor wherever it occurs in a run."""
    digest = hashlib.sha256(repr(abs(float(value))).encode()).digest()   # v and -v alike: a = -b stays so
    u = np.random.default_rng([_state["seed"] % 2 ** 63, int.from_bytes(digest[:8], "little")]).uniform(-1.0, 1.0)
    return 1.0 + REL * u


def parameter(value):
    """A scalar problem parameter (``alpha``, ``q``, ...) as a float, perturbed by its value
    (the same factor as every other occurrence of that number) when a perturbation is active,
    unless it is a number of the geometry (:func:`protect`); else ``float(value)``.

    Parameters
    ----------
    value : float
        The parameter.

    Returns
    -------
    float
        ``0`` and numbers that are not finite are never perturbed.
    """
    v = float(value)
    if active_seed() is None or v == 0.0 or not math.isfinite(v) or abs(v) in _GEOMETRY:
        return v     # a number of the geometry stays exact here too (protect): eps = 0.5 and a 1/2 of X
    return v * _factor(v)


#: The numbers of every region and barrier built in this process (``abs``, as floats): the
#: geometry of ``X``, ``B`` and ``D``, which :func:`perturbed_expr` leaves exact.
_GEOMETRY = set()


def _numbers(expr):
    """The absolute values of the finite non-zero numbers of ``expr`` that are not exponents."""
    import sympy as sp

    out, stack = set(), [sp.sympify(expr)]
    while stack:
        e = stack.pop()
        if isinstance(e, sp.MatrixBase):
            stack.extend(e)
        elif e.is_Number:
            if e.is_finite and e != 0:
                out.add(abs(float(e)))
        elif isinstance(e, sp.Pow):
            stack.append(e.base)
        else:
            stack.extend(a for a in e.args if isinstance(a, sp.Basic))
    return out


def protect(*exprs):
    """Keep the numbers of ``exprs`` exact under :func:`perturbed_expr` in this process.

    A region ``X`` and a barrier ``B`` are one geometry: ``B``'s poles are ``dX`` by
    construction, and perturbing one of their numbers apart from the others would give ``B``
    a pole inside ``X``.  :class:`ssmc.systems.Region` and
    :class:`ssmc.barrier.ControlBarrierFunction` protect their numbers; a parameter elsewhere
    (in ``f``, ``lambda``) with the same value as one of them is then not perturbed either.

    Parameters
    ----------
    *exprs : sympy expression
        The expressions whose numbers are kept exact.
    """
    for e in exprs:
        _GEOMETRY.update(_numbers(e))


def perturbed_expr(expr):
    """``expr`` (a sympy expression, matrix, list or tuple of them) with every finite non-zero
    number that is neither an exponent nor a number of the geometry (:func:`protect`)
    multiplied by its :func:`parameter` factor, when a perturbation is active; else ``expr``
    itself.  Perturbed numbers become 53-bit sympy Floats.

    Parameters
    ----------
    expr : sympy expression, matrix, list or tuple of them
        The expression.

    Returns
    -------
    object
        Of the same kind (a list stays a list, a matrix a matrix).
    """
    if active_seed() is None:
        return expr
    import sympy as sp

    if isinstance(expr, (list, tuple)):
        return type(expr)(perturbed_expr(e) for e in expr)
    expr = sp.sympify(expr)
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(perturbed_expr)
    memo = {}

    def walk(e):
        if e in memo:
            return memo[e]
        if e.is_Number:
            v = float(e) if e.is_finite else 0.0
            out = (e if v == 0.0 or not math.isfinite(v) or abs(v) in _GEOMETRY
                   else sp.Float(parameter(v), precision=53))
        elif not e.args or isinstance(e, sp.Symbol):
            out = e
        elif isinstance(e, sp.Pow):
            out = sp.Pow(walk(e.base), e.exp)    # x**2 stays a square
        else:
            out = e.func(*[walk(a) for a in e.args])
        memo[e] = out
        return out

    return walk(expr)


@contextlib.contextmanager
def perturbation(seed):
    """Within the block, :func:`perturbed` perturbs its arguments with a generator seeded by
    ``seed`` (an int); ``None`` switches perturbation off.  Nested blocks restore the outer
    state on exit.

    Parameters
    ----------
    seed : int or None
        The seed, or ``None`` (also hides ``SSMC_PERTURB_SEED`` within the block).

    Returns
    -------
    contextlib.AbstractContextManager
        The block (``with perturbation(seed): ...``).

    Raises
    ------
    SSMCError
        When ``seed`` is neither an integer nor ``None``.
    """
    if seed is not None and not isinstance(seed, (int, np.integer)):
        raise SSMCError(f"perturbation: expected an integer seed or None, got {seed!r}")
    saved = dict(_state)
    if seed is None:
        _state.update(seed=None, rng=None)
        os_seed = os.environ.pop("SSMC_PERTURB_SEED", None)
    else:
        _state.update(seed=int(seed), rng=np.random.default_rng(int(seed)), calls=0)
        os_seed = None
    try:
        yield
    finally:
        _state.clear()
        _state.update(saved)
        if os_seed is not None:
            os.environ["SSMC_PERTURB_SEED"] = os_seed
