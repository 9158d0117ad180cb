"""The errata chapter's own code (chapter 8): the check rows' entries its prose quotes, the
complete check table, and the controller without ``phi`` with either sign.

The errata's short computations are the chapter's visible cells; eq. (14), the controller
without ``phi``, is run here with the printed ``+k`` and with ``-k`` (:func:`signed_smc_study`).
"""
from __future__ import annotations

import math
import re

import numpy as np

from .. import continuous
from ..control import NominalController, UnitSMC
from ..paper import counts_by_kind
from ..paper_row import paper_shown, verdict
from ..errors import SSMCError
from ..tables import fmt_point, format_value
from . import Shown, Table, Template, markdown

#: The entries of a check row (by id) that the chapter's prose quotes: ``p`` the paper's value,
#: ``c`` the recomputed one, ``n`` the note, ``a`` the verdict.
QUOTED = {
    "p": """
        ex2.kappa ex2.eta ex2.alpha[3.5,1.5] ex2.tf[3.5,1.5] ex2.x0_on_dX ex2.fig4_x0 ex2.assumption2
        ex2.dW0_on_Ssf lemma1.P1_vacuous ex3.c1 ex3.c2 ex3.c4 ex3.kappa ex3.lambda ex3.gradB_g_sign
        ex3.gradB_g_zero ex3.delta_channel lemma1.norm_ineq remark2.T eq14.sign remark3.inclusion
        lemma1.sigma_dot_bracket fig7.caption fig3.caption_W lemma1.sigma_bar_order def1.closure
        thm1.missing_term ex3.reaching_in_F
        """.split(),
    "c": """
        ex2.c1 ex2.c4 ex2.kappa ex2.lambda ex2.crossings ex2.W0_2m1 ex2.W0_1m05 ex2.eta ex2.alpha[3.5,1.5]
        ex2.x0_on_dX ex2.assumption1_item4 ex2.assumption2 ex2.dW0_on_Ssf lemma1.P1_vacuous ex3.c1 ex3.c2 ex3.c4
        ex3.kappa ex3.lambda_printed_formula ex3.lambda ex3.c4_origin ex3.lambda_origin ex3.D_in_D0
        ex3.corrected_pair ex3.gradB_g_sign ex3.gradB_g_zero ex3.delta_channel lemma1.norm_ineq remark2.T
        eq14.sign remark3.inclusion lemma1.sigma_dot_bracket fig7.caption fig3.caption_W sec4.X_compact
        lemma1.sigma_bar_order def1.closure thm1.missing_term ex3.gradV_zero_notation ex3.reaching_in_F
        """.split(),
    "n": """
        ex2.kappa ex2.alpha[3.5,1.5] ex2.x0_on_dX ex2.assumption2 ex2.dW0_on_Ssf lemma1.P1_vacuous ex3.c4
        ex3.kappa ex3.c4_origin ex3.lambda_origin ex3.D_in_D0 ex3.corrected_pair ex3.gradB_g_zero
        ex3.delta_channel lemma1.norm_ineq remark2.T eq14.sign remark3.inclusion lemma1.sigma_dot_bracket
        sec4.X_compact def1.closure thm1.missing_term ex3.reaching_in_F
        """.split(),
    "a": "ex2.kappa ex2.crossings ex2.tf[3.5,1.5] ex2.x0_on_dX ex2.g0_singular lemma1.sigma_bar_order".split(),
}


def show(v):
    """A check-row value as the chapter prints it: :func:`ssmc.tables.format_value` (six
    significant digits, ``yes``/``no``, sequences in parentheses), ``None`` as ``not printed``."""
    return format_value(v, 6, missing="not printed")


def glue_key(rid):
    """The glue-name stem of a check row: its id with every non-word character replaced by
    ``_`` (``"ex2.alpha[3.5,1.5]"`` -> ``"ex2_alpha_3_5_1_5_"``)."""
    return re.sub(r"\W", "_", rid)


def paper_text(row):
    """The paper's value of a check row as printed (:func:`ssmc.paper_row.paper_shown`: ``487.5263``,
    ``π/2``), else :func:`show`."""
    return paper_shown(row, 6, missing="not printed")


def verdict_text(row):
    """The verdict of a check row (:func:`ssmc.paper_row.verdict`: ``agrees``, ``reproduces`` for a
    reconstruction, ``passes`` for a value the paper does not print), the negative one in bold."""
    word = verdict(row)
    return word if row.agrees else f"**{word}**"


def _number_or_text(v):
    """A scalar number as it is (its digits chosen by the digits study), anything else as :func:`show`."""
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)):
        return v
    return show(v)


_ENTRIES = {"p": lambda r: markdown(f"`{paper_text(r)}`"), "c": lambda r: Shown(_number_or_text(r.computed), "`{}`"),
            "n": lambda r: markdown(r.note.replace("*", r"\*")), "a": lambda r: markdown(verdict_text(r))}


def check_entries(rows, quoted=QUOTED):
    """The quoted entries of the check rows and the row counts per kind.

    For each letter of ``quoted`` (:data:`QUOTED`) and each row id under it, with ``k`` its
    :func:`glue_key`: ``p_k`` the paper's value (:func:`paper_text`), ``c_k`` the recomputed one,
    both Markdown code, ``n_k`` the note (``*`` escaped), ``a_k`` the verdict (:func:`verdict_text`).
    Then ``n_rows`` and, per kind of :data:`ssmc.paper_row.KINDS` (``not printed`` as ``not_printed``),
    ``n_<kind>_rows``, ``n_<kind>_agree``, ``n_<kind>_disagree`` (:func:`ssmc.paper.counts_by_kind`).
    There is deliberately no count of agreements over all kinds.
    """
    by_id = {r.id: r for r in rows}
    out = {f"{letter}_{glue_key(rid)}": _ENTRIES[letter](by_id[rid]) for letter, ids in quoted.items() for rid in ids}
    out["n_rows"] = len(rows)
    for kind, c in counts_by_kind(rows).items():
        name = kind.replace(" ", "_")
        out.update({f"n_{name}_rows": c["rows"], f"n_{name}_agree": c["agree"], f"n_{name}_disagree": c["disagree"]})
    return out


def check_table(rows):
    """Every check row as a :class:`~ssmc.book.Table`: id, kind, where, the paper's value
    (:func:`paper_text`) and the recomputed one, as code, and the verdict (:func:`verdict_text`)."""
    code = lambda v: f"`{v}`"  # noqa: E731
    table = [{"id": r.id, "kind": r.kind, "where": r.where, "paper": None if r.paper is None else paper_text(r),
              "computed": _number_or_text(r.computed), "verdict": verdict_text(r)} for r in rows]
    return Table(table, [("id", "id", code), ("kind", "kind", show), ("where", "where", show),
                         ("paper", "paper", code), ("computed", "computed", Template("`{}`")),
                         ("verdict", "verdict", str)],
                 missing="`not printed`")


def signed_smc_run(ex, x0, sign, horizon, *, dt=None, stop=1e3):
    """Forward Euler on eq. (14), ``u_nom + sign k s/||s||`` with ``s = g0^T sigma``, from ``x0``
    over ``horizon`` s: ``sign = -1`` is :class:`~ssmc.control.UnitSMC` (the generated loop's
    step, bit for bit), ``+1`` the printed sign, whose field is ``2 F_nom - F_smc`` (the loop is
    affine in ``u``).  Stops at a singular ``g0`` or at ``||x|| > stop``.  Returns ``(t, x,
    status)``, ``status`` one of ``"horizon"``, ``"g0 singular"``, ``"diverged"``.
    """
    if sign not in (-1, 1):
        raise SSMCError(f"sign: expected +1 or -1, got {sign!r}")
    dt = ex.dt if dt is None else float(dt)
    smc = continuous.ClosedLoop(ex.manifold, UnitSMC(q=ex.q, gamma=ex.gamma))
    nom = continuous.ClosedLoop(ex.manifold, NominalController(gamma=ex.gamma))
    steps = int(round(horizon / dt))
    xs = np.empty((steps + 1, len(x0)))
    xs[0] = x0
    F, Fn = np.zeros(len(x0)), np.zeros(len(x0))
    x, status, done = xs[0].copy(), "horizon", steps
    for i in range(steps):
        t = i * dt
        try:
            smc.xdot(t, x, F)
            if sign > 0:
                nom.xdot(t, x, Fn)
        except SSMCError:
            status, done = "g0 singular", i
            break
        x = x + dt * (F if sign < 0 else 2.0 * Fn - F)
        xs[i + 1] = x
        if not (math.isfinite(x @ x) and x @ x <= stop * stop):     # (a non-finite x gives a non-finite x @ x)
            status, done = "diverged", i + 1
            break
    return np.arange(done + 1) * dt, xs[:done + 1], status


def _signed_runs(ex2, ex3, horizon, dt):
    """``{(example name, x0, sign): (t, x)}`` of :func:`signed_smc_run` from the paper's initial conditions."""
    out = {}
    for ex in (ex2, ex3):
        for x0 in ex.initial_conditions:
            for sign in (1, -1):
                t, x, status = signed_smc_run(ex, x0, sign, horizon, dt=dt)
                if status != "horizon":
                    raise SSMCError(f"{ex.name} from {x0} with sign {sign}: run stopped ({status})")
                out[(ex.name, tuple(x0), sign)] = (t, x)
    return out


def _fmt_x0s(x0s):
    return markdown(", ".join(f"${fmt_point(x0)}$" for x0 in x0s) or "none")


def signed_smc_study(ex2, ex3, horizon=5.0, level=10.0, check_dt=None):
    """Both examples under eq. (14) with the printed ``+k`` and with ``-k``, from the paper's
    initial conditions, over ``horizon`` s at the examples' step (:func:`signed_smc_run`; a run
    is not stopped in ``D``), and at ``check_dt`` too if given.

    Returns ``(glued, curves)``.  ``curves``: ``{(example name, x0, sign): (t, ||x(t)||, t_D)}``
    (every 50th step; ``t_D`` the first time in ``D`` or ``None``).  Glued: ``e_pk2_lo``/``e_pk2_hi``
    the range of ``||x(horizon)||`` over Example 2's ``+k`` runs and ``e_pk3`` Example 3's;
    ``e_pk2_t``/``e_pk3_t`` the latest time a ``+k`` run of each example passes ``||x|| = level``
    (``e_pk_level``); ``e_pk_unsafe`` how many ``+k`` runs enter ``D``; ``e_pk_T`` the horizon.  With
    ``check_dt``: ``e_pk3_2`` and ``e_pk_unsafe_2`` there, and the ``-k`` starts (Markdown) that
    enter ``D`` at both steps (``e_mk_both``) or at one only (``e_mk_flip``).
    """
    exs, passes = {ex2.name: ex2, ex3.name: ex3}, []
    for dt in (None,) if check_dt is None else (None, check_dt):
        runs = _signed_runs(ex2, ex3, horizon, dt)
        final, cross, unsafe = {}, {}, {1: [], -1: []}
        for (name, x0, sign), (t, x) in runs.items():
            nx = np.linalg.norm(x, axis=1)
            if exs[name].energy.cbf.unsafe.contains(x).any():
                unsafe[sign].append(x0)
            if sign > 0:
                final.setdefault(name, []).append(float(nx[-1]))
                cross.setdefault(name, []).append(float(t[np.argmax(nx > level)]) if nx.max() > level else math.inf)
        passes.append((final, unsafe))
        if dt is None:
            curves = {}
            for (name, x0, sign), (t, x) in runs.items():
                inD = exs[name].energy.cbf.unsafe.contains(x)
                curves[(name, x0, sign)] = (t[::50], np.linalg.norm(x, axis=1)[::50],
                                            float(t[np.argmax(inD)]) if inD.any() else None)
            glued = {"e_pk2_lo": min(final[ex2.name]), "e_pk2_hi": max(final[ex2.name]), "e_pk3": final[ex3.name][0],
                     "e_pk_unsafe": len(unsafe[1]), "e_pk_T": float(horizon), "e_pk_level": float(level),
                     "e_pk2_t": max(cross[ex2.name]), "e_pk3_t": max(cross[ex3.name])}
    if check_dt is not None:
        (_, unsafe), (final2, unsafe2) = passes
        both = [x0 for x0 in unsafe[-1] if x0 in unsafe2[-1]]
        flip = [x0 for x0 in unsafe[-1] + unsafe2[-1] if x0 not in both]
        glued.update(e_pk3_2=final2[ex3.name][0], e_pk_unsafe_2=len(unsafe2[1]), e_mk_both=_fmt_x0s(both),
                     e_mk_flip=_fmt_x0s(list(dict.fromkeys(flip))))
    return glued, curves
