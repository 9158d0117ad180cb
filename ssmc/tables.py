"""Tables and number formats: one place for everything the CLI, the check table and the book print.

* :func:`markdown_table` -- a GitHub/MyST Markdown table from rows (dicts or objects);
* :func:`sig` -- a number rounded to significant digits (glued numbers stay stable against
  last-bit changes of the arithmetic);
* :func:`format_value` -- the compact text form of a check-table value;
* :func:`fmt_point` -- a point as ``(1.091, 0.7358)``, each coordinate in one format;
* :func:`fmt_x0` -- an initial condition as ``(3.5, 1.5)``;
* :func:`fmt_number` -- a number for a message or the CLI (``1e+06``, ``0.0001``, ``-inf``);
* :func:`fmt_tex` -- a number as TeX for a figure label (``5 \\cdot 10^{-5}``).
"""
from __future__ import annotations

import math

import numpy as np

from .errors import SSMCError


def sig(value, digits=6):
    """``value`` rounded to ``digits`` significant digits (``None`` stays ``None``).

    Glued numbers are stored in the notebook with their full ``repr``; rounding them keeps the
    stored outputs stable against last-bit changes of the arithmetic.

    Parameters
    ----------
    value : float or None
        The number.
    digits : int, optional
        Significant digits (default 6).

    Returns
    -------
    float or None
        0 and numbers that are not finite are returned as they are.
    """
    if value is None:
        return None
    v = float(value)
    if v == 0 or not math.isfinite(v):
        return v
    return float(f"{v:.{digits}g}")


def markdown_table(rows, columns, formats=None, *, missing="", css_class=None):
    """A Markdown table of ``rows`` (dicts or objects).

    ``columns`` is a list of ``(key, header)`` or ``(key, header, fmt)``.  A column's format
    (the third entry, or ``formats[key]``) is a format spec (``".4g"``) or a callable; without
    one a value prints with ``str``.  Booleans print as ``yes``/``no`` unless a format says
    otherwise, ``None`` as ``missing``.  ``|`` in a cell is escaped and newlines become spaces.
    With ``css_class`` the table is wrapped in a MyST ``{table}`` directive carrying that class
    (the book's ``_static/ssmc-tables.css`` gives ``ssmc-checks`` tables fixed column widths).

    Parameters
    ----------
    rows : iterable of dict or object
        One per table row; a key is looked up in a dict, else as an attribute.
    columns : list of tuple
        As above.
    formats : dict, optional
        ``key -> format`` for columns without their own.
    missing : str, optional
        The text of ``None`` (default empty).
    css_class : str, optional
        The class of the MyST ``{table}`` directive.

    Returns
    -------
    str

    Raises
    ------
    SSMCError
        For a column that is not ``(key, header)`` or ``(key, header, fmt)``.
    """
    formats = dict(formats or {})
    cols = []
    for col in columns:
        if len(col) == 3:
            key, header, fmt = col
        elif len(col) == 2:
            (key, header), fmt = col, None
        else:
            raise SSMCError(f"columns: expected (key, header) or (key, header, fmt), got {col!r}")
        cols.append((key, header, fmt if fmt is not None else formats.get(key)))

    def get(r, key):
        return r.get(key) if isinstance(r, dict) else getattr(r, key)

    def cell(v, fmt):
        if v is None:
            s = missing
        elif callable(fmt):
            s = fmt(v)
        elif isinstance(v, (bool, np.bool_)):
            s = "yes" if v else "no"
        elif fmt:
            s = format(v, fmt)
        else:
            s = str(v)
        return s.replace("|", "\\|").replace("\n", " ")

    head = "| " + " | ".join(h for _, h, _ in cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    body = ["| " + " | ".join(cell(get(r, k), f) for k, _, f in cols) + " |" for r in rows]
    table = "\n".join([head, sep] + body)
    if css_class is None:
        return table
    return "```{table}\n:class: " + str(css_class) + "\n\n" + table + "\n```"


def format_value(v, digits=6, missing="(not printed)"):
    """A compact text form of a value: numbers to ``digits`` significant digits, booleans as
    ``yes``/``no``, sequences in parentheses, ``None`` as ``missing``.

    Parameters
    ----------
    v : object
        The value; anything else prints with ``str``.
    digits : int, optional
        Significant digits (default 6).
    missing : str, optional
        The text of ``None`` (default ``"(not printed)"``).

    Returns
    -------
    str
    """
    if v is None:
        return missing
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, float, np.floating, np.integer)):
        return f"{float(v):.{digits}g}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "(" + ", ".join(format_value(x, digits, missing) for x in v) + ")"
    return str(v)


def fmt_point(x, spec=".4g", sep=", "):
    """A point as ``(1.091, 0.7358)``: every coordinate formatted with the format spec ``spec``
    (``".4g"``, ``".4f"``, ``"g"``), joined by ``sep``.  The one point formatter of the package.

    Parameters
    ----------
    x : iterable of float
        The coordinates.
    spec : str, optional
        The format spec (default ``".4g"``).
    sep : str, optional
        The separator (default ``", "``).

    Returns
    -------
    str
    """
    return "(" + sep.join(format(v, spec) for v in x) + ")"


def fmt_x0(x0, compact=False):
    """``(3.5, 1.5)``; ``compact=True`` drops the space (for narrow table columns).

    Parameters
    ----------
    x0 : iterable of float
        The start.
    compact : bool, optional
        No space after the commas (default False).

    Returns
    -------
    str
    """
    return fmt_point(x0, "g", "," if compact else ", ")


def fmt_number(v, digits=6):
    """A number for a message: ``digits`` significant digits, ``inf``/``nan`` spelled out, and
    zero without a sign (``-0.0`` is a last-bit accident of the arithmetic, not a result).

    Parameters
    ----------
    v : float
        The number.
    digits : int, optional
        Significant digits (default 6).

    Returns
    -------
    str
    """
    v = float(v)
    if not math.isfinite(v):
        return str(v)
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"


def fmt_tex(v):
    r"""``v`` as TeX for a label: ``10^{-5}``, ``5 \cdot 10^{-5}`` or ``0.3``.

    Parameters
    ----------
    v : float
        The number; 0 and magnitudes in ``[1e-2, 1e3)`` print with ``g``.

    Returns
    -------
    str
    """
    v = float(v)
    if v == 0 or 1e-2 <= abs(v) < 1e3:
        return f"{v:g}"
    e = int(np.floor(np.log10(abs(v))))
    m = v / 10 ** e
    if abs(m - round(m)) < 1e-9:
        m = round(m)
    return (f"10^{{{e}}}" if m == 1 else f"{m:g} \\cdot 10^{{{e}}}")
