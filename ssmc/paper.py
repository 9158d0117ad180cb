"""Every number the paper states, where it appears, and how it is recomputed (``python -m ssmc check``).

Each :class:`Row` holds the paper's printed value (typed here, since it *is* the paper), the
book's value, whether they agree, a one-line reason, and the row's ``kind``, one of
:data:`KINDS`:

``"computed"``
    ``computed`` comes from running :mod:`ssmc` (numbers, sympy expressions, simulations) and
    ``agrees`` is the comparison of that value with the paper's, to the precision it prints.  A
    slip (a rounding where the text states an identity, a set written so that it is empty) never
    agrees, even when the intended value is right.
``"reconstruction"``
    how one of the paper's *wrong* numbers arises: ``computed`` recomputes the printed number
    from a formula the paper did not mean (a typo'd bound, a point that is not the minimiser);
    ``agrees`` says whether the reconstruction reproduces the printed number.  Reproducing an
    error is not an agreement with the paper, so these rows are counted apart.
``"editorial"``
    a reading of the text -- a sign convention, a caption, an inclusion or inequality stated in
    words.  Both ``paper`` and ``computed`` are short statements typed here, and so is
    ``agrees``; nothing is computed, so these rows are counted apart from the computed ones.  A
    slip never agrees.
``"not printed"``
    a value the book computes that the paper never states (``paper`` is None); ``agrees`` is
    the package's own check of it (e.g. a KKT certificate).

``paper`` is the value compared (a float for a number); ``paper_text``, where set, is the
paper's printed text of it (``"487.5263"``, ``"π"``, ``"π/2"``), which tables show
(:func:`paper_shown`).  Use :func:`counts_by_kind` rather than counting ``agrees`` over all rows.

The record and its verdict words are :mod:`ssmc.paper_row`; the rows are built by
:mod:`ssmc.paper_example2`, :mod:`ssmc.paper_example3` and :mod:`ssmc.paper_statements`, and
gathered here (:func:`check_rows`).
"""
from __future__ import annotations

import numpy as np

from .errors import SSMCError
from .paper_row import KINDS, Row

#: The public names (a row and its verdict words live in :mod:`ssmc.paper_row`).
__all__ = ["EQUATIONS", "EQUATIONS_BY_NUMBER", "check_rows", "counts_by_kind", "eq", "jsonable"]


#: The paper's numbered equations, as its LaTeX source numbers them: label -> (number, content).
#: The source has 14 numbered displays (13 ``equation`` and one ``multline``, eq. (3), the time derivative of W0); three
#: have no label and are keyed ``"unlabelled:<content>"``.  Cite them through :func:`eq`.
EQUATIONS = {
    "ec:sys": (1, "the uncertain system x' = f + g (I + Delta_g) u + g delta"),
    "ec:sys_nom": (2, "the nominal system x' = f + g u"),
    "ec:time_derivative": (3, "dW0/dt along eq. (1) with u = u_nom, bounded by the residual term"),
    "eq:nomprob": (4, "the redesigned input u = u_nom + u_rob"),
    "ec:unsafe_set_ex": (5, "Example 1's unsafe set D"),
    "ec:function_W_ex": (6, "Example 1's W0 = V + lambda B + kappa"),
    "ec:robust_control": (7, "the robust unit-vector law u_rob"),
    "ec:sigma_sys": (8, "the sliding-variable dynamics sigma_dot"),
    "ec:delta0": (9, "the lumped disturbance delta_0"),
    "unlabelled:rho0": (10, "the bound ||delta_0|| <= rho_0(t)"),
    "unlabelled:reaching_time": (11, "Remark 2's reaching time T"),
    "ec:nominal_control": (12, "the nominal law u_nom of Section IV"),
    "unlabelled:unicycle": (13, "Example 3's f and g (the unicycle with drift)"),
    "ec:robust_SMC": (14, "the robust SMC law without phi"),
}

#: number -> content, the inverse view of :data:`EQUATIONS`
EQUATIONS_BY_NUMBER = {n: content for n, content in EQUATIONS.values()}


def eq(label):
    """``"eq. (n)"`` for the paper's equation ``label`` (a key of :data:`EQUATIONS`).

    Parameters
    ----------
    label : str
        The LaTeX label (e.g. ``"ec:robust_control"``) or ``"unlabelled:<content>"``.

    Returns
    -------
    str

    Raises
    ------
    SSMCError
        For a label that is not a key of :data:`EQUATIONS`.
    """
    try:
        return f"eq. ({EQUATIONS[label][0]})"
    except KeyError:
        raise SSMCError(f"unknown equation label {label!r}; the paper's labels are {sorted(EQUATIONS)}") from None


def jsonable(v):
    """``json.dumps`` default for numpy values.

    Parameters
    ----------
    v : object
        A value ``json`` cannot write.

    Returns
    -------
    object
        A numpy scalar's Python value, an array's (nested) list, else ``str(v)``.
    """
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


_ROWS = []


def _computed_rows():
    from . import paper_example2, paper_example3, paper_statements

    return [r.as_dict() for r in paper_example2.rows() + paper_example3.rows() + paper_statements.rows()]


def check_rows(cache=True):
    """All rows, Example 2 first, then Example 3, then formulas and captions.

    They depend on nothing but the package's code and the machine, so they are computed once
    per process and kept on disk by :func:`ssmc.memo.cached` (keyed on the code, the library
    versions and the floating-point environment); later processes read them back.

    Parameters
    ----------
    cache : bool
        ``False`` computes every row afresh (and stores the result), whatever this process or
        the disk holds.

    Returns
    -------
    list of Row
        New objects on every call (a caller may change them).
    """
    from . import memo

    if not cache:
        _ROWS[:] = [Row(**d) for d in memo.cached("paper.check_rows", _computed_rows, refresh=True)]
    elif not _ROWS:
        _ROWS.extend(Row(**d) for d in memo.cached("paper.check_rows", _computed_rows))
    return [Row(**r.as_dict()) for r in _ROWS]


def counts_by_kind(rows=None):
    """Per kind of :data:`KINDS`: ``{"rows": n, "agree": a, "disagree": d}`` over ``rows``
    (default :func:`check_rows`).  A row without a kind in :data:`KINDS` raises ``ValueError``.

    Parameters
    ----------
    rows : iterable of Row, optional
        The rows (default: every row of :func:`check_rows`).

    Returns
    -------
    dict
        ``kind -> {"rows": n, "agree": a, "disagree": d}``, every kind present.

    Raises
    ------
    SSMCError
        A ``ValueError``: for a row whose kind is not one of :data:`KINDS`.
    """
    rows = check_rows() if rows is None else list(rows)
    out = {k: {"rows": 0, "agree": 0, "disagree": 0} for k in KINDS}
    for r in rows:
        if r.kind not in out:
            raise SSMCError(f"Row {r.id!r}: kind {r.kind!r} is not one of {KINDS}")
        c = out[r.kind]
        c["rows"] += 1
        c["agree" if r.agrees else "disagree"] += 1
    return out
