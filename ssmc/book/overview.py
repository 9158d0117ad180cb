"""Chapter 1's overview: the check table's counts, the paper's seven figures and where the book
rebuilds them.

The counts are per kind (:func:`check_counts`, :func:`kind_summary`), never pooled: a
reconstruction of a wrong number or a package check of an unprinted value is not an agreement
with the paper.
"""
from __future__ import annotations

from .. import paper
from ..tables import markdown_table
from . import Table

#: The paper's seven figures: what each shows, the book chapter that rebuilds it and the rows of
#: :func:`ssmc.paper.check_rows` that concern it.
PAPER_FIGURES = (
    {"number": 1, "label": "fig:sssd", "chapter": "02_problem", "checks": (),
     "shows": "trajectories converging to a classical manifold that pierces D, and to a manifold that avoids D"},
    {"number": 2, "label": "fig:sets", "chapter": "04_manifold", "checks": ("remark3.inclusion",),
     "shows": "the inclusions of F, D0 and D"},
    {"number": 3, "label": "fig:unsafe_set", "chapter": "04_manifold", "checks": ("fig3.caption_W", "ex2.assumption2"),
     "shows": "dX, D and {grad W0 . e2 = 0}; zoom with X minus F and dD0"},
    {"number": 4, "label": "fig:example1_time", "chapter": "06_example2", "checks": ("ex2.fig4_x0", "ex2.alpha[3.5,1.5]"),
     "shows": "Example 2 from (3.5, 1.5): norm of x, W0, sigma and u against time"},
    {"number": 5, "label": "fig:example1_states", "chapter": "06_example2", "checks": (),
     "shows": "Example 2 in the phase plane: robust (left) and nominal (right) controller"},
    {"number": 6, "label": "fig:ex_ong_time", "chapter": "07_example3", "checks": ("ex3.delta_channel", "ex3.D_in_D0"),
     "shows": "Example 3: norm of x, W0, sigma and u against time"},
    {"number": 7, "label": "fig:ex_ong_states", "chapter": "07_example3",
     "checks": ("fig7.caption", "eq14.sign", "ex3.smc_crosses_D", "ex3.robust_safe"),
     "shows": "Example 3 in (x1, x2, x3): nominal, robust and SMC without phi"},
)


def figure_rows(check_rows, available=None):
    """The status of each paper figure, from the check table: ``built`` when its chapter is among
    the book documents ``available`` (all, if ``None``), and ``status``, the ids of the related
    check rows that do not agree with the paper, or that all of them agree."""
    by_id = {r.id: r for r in check_rows}
    out = []
    for f in PAPER_FIGURES:
        rel = [by_id[i] for i in f["checks"] if i in by_id]
        bad = [r.id for r in rel if not r.agrees]
        built = available is None or f["chapter"] in available
        status = ("not rebuilt yet" if not built else
                  "rebuilt; related disagreements: " + ", ".join(f"`{i}`" for i in bad) if bad else
                  "rebuilt; the related checks agree (" + ", ".join(f"`{r.id}`" for r in rel) + ")" if rel else
                  "rebuilt")
        out.append({"number": f["number"], "label": f["label"], "shows": f["shows"], "chapter": f["chapter"],
                    "built": built, "status": status})
    return out


def check_counts(rows):
    """``n_rows``, and ``n_<kind>_rows``, ``n_<kind>_agree``, ``n_<kind>_disagree`` for each kind of
    :func:`ssmc.paper.counts_by_kind` (spaces written ``_``); never a count of agreements over all
    kinds, since ``agree`` means a different thing per kind (:data:`ssmc.paper_row.VERDICT_WORDS`)."""
    rows = list(rows)
    out = {"n_rows": len(rows)}
    for kind, counts in paper.counts_by_kind(rows).items():
        for what, n in counts.items():
            out[f"n_{kind.replace(' ', '_')}_{what}"] = n
    return out


def book_documents(toc_path):
    """The names (no folder, no extension) of the root and of every document of the book's
    ``_toc.yml`` at ``toc_path`` (chapters at the top level or in ``parts``, and their sections)."""
    import yaml

    with open(toc_path) as fh:
        toc = yaml.safe_load(fh)
    names = {toc["root"].split("/")[-1]}

    def walk(entries):
        for e in entries or ():
            if "file" in e:
                names.add(e["file"].split("/")[-1])
            walk(e.get("chapters"))
            walk(e.get("sections"))

    walk(toc.get("parts"))
    walk(toc.get("chapters"))
    return names


def figure_table(check_rows, available=None):
    """Chapter 1's table of the paper's figures (:func:`figure_rows`), with a ``{doc}`` link to
    the chapter that rebuilds each, or "(not in the book yet)"."""
    rows = [r | {"where": f"{{doc}}`{r['chapter']}`" if r["built"] else "(not in the book yet)"}
            for r in figure_rows(check_rows, available)]
    return markdown_table(rows, [("number", "Figure"), ("shows", "what it shows"),
                                 ("where", "rebuilt in"), ("status", "status")])


#: What each kind of check row is, for chapter 1's summary.
KIND_TEXT = {
    "computed": "numbers, formulas and simulations recomputed by the package (a slip never agrees)",
    "reconstruction": "how a wrong printed number arises, recomputed from a formula or point the paper did "
                      "not mean (agree: the reconstruction reproduces the printed number; not an agreement "
                      "with the paper's definitions)",
    "editorial": "readings of the text (a caption, a sign, an inclusion stated in words; a slip never agrees)",
    "not printed": "values the paper never prints (agree: the package's own check passes)",
}


def kind_summary(rows, errata_doc="08_errata"):
    """The counts of :func:`check_counts` per kind (not ``n_rows``) and ``tab_kinds``, their table,
    with a ``{doc}`` link to the errata chapter ``errata_doc``, where the full table is."""
    rows = list(rows)
    out = check_counts(rows)
    del out["n_rows"]
    table = [{"kind": kind, "what": KIND_TEXT[kind], **c, "where": f"{{doc}}`the errata chapter <{errata_doc}>`"}
             for kind, c in paper.counts_by_kind(rows).items()]
    out["tab_kinds"] = Table(table, key="tab_kinds", columns=[("kind", "kind"), ("what", "what the rows are"),
                                                               ("rows", "rows"), ("agree", "agree"),
                                                               ("disagree", "disagree"), ("where", "full table")])
    return out
