"""One row of the paper check: the :class:`Row` record, its kinds and the words of its verdict.

The rows themselves are built by :mod:`ssmc.paper_example2`, :mod:`ssmc.paper_example3` and
:mod:`ssmc.paper_statements`; :func:`ssmc.paper.check_rows` gathers them (see :mod:`ssmc.paper`
for what each kind means).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .errors import SSMCError


#: The kinds of :class:`Row`, in the order :func:`counts_by_kind` reports them.
KINDS = ("computed", "reconstruction", "editorial", "not printed")


@dataclass
class Row:
    """One number or statement of the paper: its ``id``, ``where`` it appears, the ``paper``'s
    value, the ``computed`` one, whether they ``agree``, a one-line ``note``, its ``kind`` (one
    of :data:`KINDS`) and the paper's printed text of its value (``paper_text``).

    Attributes
    ----------
    id : str
        The row's identifier.
    where : str
        Where it appears in the paper.
    paper : object
        The paper's value (None when the paper prints none).
    computed : object
        The value computed here.
    agrees : bool
        Whether they agree.
    note : str
        One line about the row.
    kind : str or None
        One of :data:`KINDS`; ``None`` only for rows built outside :func:`check_rows` (e.g. in
        tests).
    paper_text : str or None
        The paper's printed text of ``paper`` (``"π/2"`` for ``math.pi / 2``), or None when
        ``paper`` is itself the text (a statement) or absent.

    Raises
    ------
    SSMCError
        For a ``kind`` that is not one of :data:`KINDS`, or a ``paper_text`` without a ``paper``
        value.
    """

    id: str
    where: str
    paper: object
    computed: object
    agrees: bool
    note: str
    #: one of :data:`KINDS`; ``None`` only for rows built outside :func:`check_rows` (e.g. in tests)
    kind: str | None = None
    #: the paper's printed text of ``paper`` (``"π/2"`` for ``math.pi / 2``), or None when
    #: ``paper`` is itself the text (a statement) or absent
    paper_text: str | None = None

    def __post_init__(self):
        if self.kind is not None and self.kind not in KINDS:
            raise SSMCError(f"Row {self.id!r}: kind must be one of {KINDS}, got {self.kind!r}")
        if self.paper_text is not None and self.paper is None:
            raise SSMCError(f"Row {self.id!r}: paper_text {self.paper_text!r} without a paper value")

    def as_dict(self):
        """The row as a dict (``dataclasses.asdict``).

        Returns
        -------
        dict
        """
        return asdict(self)


def paper_shown(row, digits=10, missing="not printed"):
    """The paper's value of ``row`` as the paper prints it: ``row.paper_text`` when set, else
    ``row.paper`` through :func:`ssmc.tables.format_value` (``digits`` significant digits),
    ``missing`` when the paper prints nothing.

    Parameters
    ----------
    row : Row
        The row.
    digits : int, optional
        Significant digits (default 10).
    missing : str, optional
        The text when the paper prints nothing (default ``"not printed"``).

    Returns
    -------
    str
    """
    from .tables import format_value

    if row.paper_text is not None:
        return row.paper_text
    return format_value(row.paper, digits, missing=missing)


#: The verdict of a row of each kind: (word when ``agrees``, word when not).
VERDICT_WORDS = {"computed": ("agrees", "disagrees"), "reconstruction": ("reproduces", "does not reproduce"),
                 "editorial": ("agrees", "disagrees"), "not printed": ("passes", "fails")}


def verdict(row):
    """The verdict of ``row`` in words (:data:`VERDICT_WORDS`): ``agrees``/``disagrees`` for a value
    or statement the paper prints, ``reproduces``/``does not reproduce`` for a reconstruction of a
    wrong printed number, ``passes``/``fails`` for the package's own check of a value the paper
    does not print.

    Parameters
    ----------
    row : Row
        The row.

    Returns
    -------
    str

    Raises
    ------
    SSMCError
        For a row whose kind is not one of :data:`KINDS`.
    """
    if row.kind not in VERDICT_WORDS:
        raise SSMCError(f"Row {row.id!r}: kind {row.kind!r} is not one of {KINDS}")
    yes, no = VERDICT_WORDS[row.kind]
    return yes if row.agrees else no


def as_floats(v):
    """``v`` as a float, or a (nested) list of floats for a list, tuple or array.

    Parameters
    ----------
    v : float or array_like
        The value.

    Returns
    -------
    float or list
    """
    if isinstance(v, (list, tuple, np.ndarray)):
        return [as_floats(x) for x in v]
    return float(v)


def agree(paper, computed, decimals):
    """Agreement to the paper's printed precision: half a unit of its last printed digit.

    Parameters
    ----------
    paper : float or array_like
        The paper's value(s).
    computed : float or array_like
        The computed value(s).
    decimals : int
        The decimals the paper prints.

    Returns
    -------
    bool
        True when every ``|paper - computed| < 0.5 * 10**-decimals``.
    """
    return bool(np.all(np.abs(np.asarray(paper, dtype=float) - np.asarray(computed, dtype=float)) < 0.5 * 10.0 ** -decimals))
