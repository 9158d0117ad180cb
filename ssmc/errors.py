"""Errors, warnings and the validators of inputs: how the package refuses what it cannot vouch for.

Every bad input raises :class:`SSMCError` (a ``ValueError``) whose message names the object,
the fault and the fix; a paper assumption or property that does not hold as stated is an
:class:`SSMCWarning`.  The validators below turn a user's value into what the construction
needs (a finite number, a whole number, a finite vector, real state symbols) or refuse it.
"""
from __future__ import annotations

import math

import numpy as np
import sympy as sp


class SSMCError(ValueError):
    """A refused input: the base of every bad-input error the package raises.

    The message names the object, the fault and what to do instead.  It is a ``ValueError``,
    so code that catches ``ValueError`` keeps working.
    """


class SSMCWarning(UserWarning):
    """A warning about a paper assumption or property that does not hold as stated."""


def warn(message, category=SSMCWarning):
    """Warn ``message`` as raised from the user's line: the first frame of the stack outside the
    ``ssmc`` package (however deep inside the package the warning arises, and also when it is
    given again from a stored result, which has no stack of its own).

    Parameters
    ----------
    message : str or Warning
        The warning.
    category : type, optional
        Its class (default :class:`SSMCWarning`).
    """
    import os
    import sys
    import warnings

    package = os.path.dirname(os.path.abspath(__file__)) + os.sep

    def inside(frame):       # the package's files, and code it generates (a dataclass's __init__)
        name = frame.f_globals.get("__name__") or ""
        return frame.f_code.co_filename.startswith(package) or name == "ssmc" or name.startswith("ssmc.")
    f = sys._getframe(1)
    while f is not None and inside(f):
        f = f.f_back
    if f is None:
        warnings.warn(message, category, stacklevel=2)
        return
    g = f.f_globals
    warnings.warn_explicit(message, category, f.f_code.co_filename, f.f_lineno, g.get("__name__", "__main__"),
                           g.setdefault("__warningregistry__", {}), g)


def check_number(name, value, *, positive=False, nonnegative=False):
    """``value`` as a finite float, or a ``ValueError`` naming ``name`` and showing the value.

    ``positive`` asks for ``> 0``, ``nonnegative`` for ``>= 0``.  Booleans are refused (``True``
    is not a gain).

    Parameters
    ----------
    name : str
        What the value is, named in the error.
    value : object
        The value, anything ``float`` accepts.
    positive, nonnegative : bool, optional
        Ask for ``> 0`` or ``>= 0`` (default: any finite number).

    Returns
    -------
    float

    Raises
    ------
    SSMCError
        A ``ValueError``: for a boolean, a value that is not a number or not finite, or one that
        fails ``positive`` or ``nonnegative``.
    """
    if isinstance(value, (bool, np.bool_)):
        raise SSMCError(f"{name}: expected a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SSMCError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise SSMCError(f"{name}: must be finite, got {value!r}")
    if positive and not v > 0:
        raise SSMCError(f"{name}: must be > 0, got {value!r}")
    if nonnegative and not v >= 0:
        raise SSMCError(f"{name}: must be >= 0, got {value!r}")
    return v


def check_count(name, value, *, low=1, high=2 ** 62):
    """``value`` as an int in ``[low, high]``, or an :class:`SSMCError` showing the value: a float
    with a fraction (``2.7``) or a boolean is refused, not truncated.

    Parameters
    ----------
    name : str
        What the value is, named in the error.
    value : object
        The value, anything ``float`` accepts.
    low, high : int, optional
        The allowed range, both included (default 1 to ``2**62``).

    Returns
    -------
    int

    Raises
    ------
    SSMCError
        For a boolean, a value that is not a finite whole number, or one outside ``[low, high]``.
    """
    if isinstance(value, (bool, np.bool_)):
        raise SSMCError(f"{name}: expected a whole number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise SSMCError(f"{name}: expected a whole number, got {value!r}") from None
    if not math.isfinite(v) or v != math.floor(v):
        raise SSMCError(f"{name}: expected a whole number, got {value!r}")
    if not low <= v <= high:
        raise SSMCError(f"{name}: must be between {low} and {high:.3g}, got {value!r}")
    return int(v)


_WARNED_NOT_REAL = set()


def real_states(states):
    """``states`` with every symbol that is not declared real replaced by the real symbol of the
    same name, and the substitution (``{}`` if none).

    The construction takes ``|x|``, ``sign`` and derivatives of them, which sympy can only print
    as numeric code for real symbols; a state is a real number, so ``Symbol('x1')`` means
    ``Symbol('x1', real=True)`` here.  The first time a name is replaced, an
    :class:`SSMCWarning` says so.

    Parameters
    ----------
    states : sequence of sympy.Symbol
        The state symbols.

    Returns
    -------
    states : tuple
        The states, every one real.
    sub : dict
        ``{old symbol: real symbol}`` for the replaced ones (``{}`` if none).
    """
    import warnings

    states = tuple(states)
    bad = [s for s in states if isinstance(s, sp.Symbol) and s.is_real is not True]
    if not bad:
        return states, {}
    sub = {s: sp.Symbol(s.name, real=True) for s in bad}
    new = [s.name for s in bad if s.name not in _WARNED_NOT_REAL]
    if new:
        _WARNED_NOT_REAL.update(new)
        warnings.warn(f"states: {', '.join(new)} not declared real; the real symbols of the same names are used "
                      f"(sympy.symbols('{' '.join(s.name for s in bad)}', real=True))", SSMCWarning, stacklevel=3)
    return tuple(sub.get(s, s) for s in states), sub


def as_real(expr, sub):
    """``expr`` (an expression, a matrix or a sequence of them) with the substitution of
    :func:`real_states` applied (``expr`` itself when ``sub`` is empty).

    Parameters
    ----------
    expr : sympy expression, matrix, list or tuple of them, number or None
        What to substitute in (a number or None is returned as it is).
    sub : dict
        The substitution returned by :func:`real_states`.

    Returns
    -------
    object
        ``expr`` with the real symbols, of the same kind (a list stays a list).
    """
    if not sub or expr is None:
        return expr
    if isinstance(expr, (list, tuple)):
        return type(expr)(as_real(e, sub) for e in expr)
    if isinstance(expr, (int, float)):
        return expr
    return sp.sympify(expr).xreplace(sub)


def check_symbols(name, expr, allowed, what="the states"):
    """Refuse symbols of ``expr`` other than ``allowed``, naming them (and saying so when a
    symbol only shares its name with an allowed one: sympy tells ``Symbol('x1')`` and
    ``Symbol('x1', real=True)`` apart).

    Parameters
    ----------
    name : str
        What the expression is, named in the error.
    expr : sympy expression or matrix
        The expression to check.
    allowed : iterable of sympy.Symbol
        The symbols that may appear.
    what : str, optional
        How the error names ``allowed`` (default ``"the states"``).

    Raises
    ------
    SSMCError
        When ``expr`` has another free symbol.
    """
    expr = sp.sympify(expr) if not isinstance(expr, sp.MatrixBase) else expr
    extra = sorted(expr.free_symbols - set(allowed), key=str)
    if not extra:
        return
    names = {str(a): a for a in allowed}
    clash = [e for e in extra if str(e) in names]
    if clash:
        e = clash[0]
        mine, state = e.assumptions0, names[str(e)].assumptions0
        diff = sorted(k for k in set(mine) | set(state) if mine.get(k) != state.get(k) and k in ("real", "positive",
                                                                                                 "integer", "finite"))
        told = ", ".join(f"{k}={state.get(k)} for the state, {mine.get(k)} here" for k in diff) or "other assumptions"
        raise SSMCError(f"{name}: the symbol {e} is not the state {e}: same name, other assumptions ({told}); "
                        f"build every expression with the same state symbols, e.g. sympy.symbols('{e}', real=True)")
    raise SSMCError(f"{name}: unknown symbols {[str(e) for e in extra]}; only {what} "
                    f"{[str(a) for a in allowed]} may appear (substitute numbers for parameters)")


def check_box(name, bounds, n):
    """``bounds`` as an (n, 2) float array of finite, increasing ``(lo, hi)`` pairs, or an
    :class:`SSMCError` naming ``name`` and showing the value.

    Parameters
    ----------
    name : str
        What the bounds are, named in the error.
    bounds : array_like
        ``n`` pairs ``(lo, hi)``.
    n : int
        The number of pairs expected.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), floats.

    Raises
    ------
    SSMCError
        When ``bounds`` is not ``n`` pairs of numbers, a bound is not finite, or ``lo >= hi``.
    """
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise SSMCError(f"{name}: expected {n} (lo, hi) pairs, got {bounds!r}") from None
    if b.shape != (n, 2):
        raise SSMCError(f"{name}: expected {n} (lo, hi) pairs (shape ({n}, 2)), got shape {b.shape}")
    if not np.all(np.isfinite(b)) or not np.all(b[:, 0] < b[:, 1]):
        raise SSMCError(f"{name}: expected {n} finite (lo, hi) pairs with lo < hi, got {b.tolist()}")
    return b


def check_finite_vector(value, n, name):
    """Return ``value`` as a float array of length ``n`` or raise a ``ValueError`` naming ``name``.

    Parameters
    ----------
    value : array_like
        The vector.
    n : int
        Its length.
    name : str
        What it is, named in the error.

    Returns
    -------
    numpy.ndarray
        Shape (n,), floats.

    Raises
    ------
    SSMCError
        A ``ValueError``: when ``value`` is not ``n`` numbers in one dimension, or an entry is not
        finite.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SSMCError(f"{name}: expected {n} numbers, got {value!r}") from None
    if arr.ndim != 1 or arr.shape[0] != n:
        raise SSMCError(f"{name}: expected {n} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SSMCError(f"{name}: every entry must be finite, got {arr.tolist()}")
    return arr
