"""The paper's seven figures and where the book rebuilds them (chapter 1 and the errata)."""
from __future__ import annotations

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
     "checks": ("fig7.caption", "eq16.sign", "ex3.smc_crosses_D", "ex3.robust_safe"),
     "shows": "Example 3 in (x1, x2, x3): nominal, robust and SMC without phi"},
)


def figure_rows(check_rows, available=None):
    """The status of each paper figure, from the check table.

    ``available`` is the set of book documents that exist (e.g. read from ``_toc.yml``); a
    figure whose chapter is missing is reported as not rebuilt yet.  ``status`` lists the ids of
    the related check rows that do not agree with the paper, or says that all of them agree.
    """
    by_id = {r.id: r for r in check_rows}
    out = []
    for f in PAPER_FIGURES:
        rel = [by_id[i] for i in f["checks"] if i in by_id]
        bad = [r.id for r in rel if not r.agrees]
        built = available is None or f["chapter"] in available
        if not built:
            status = "not rebuilt yet"
        elif bad:
            status = "rebuilt; related disagreements: " + ", ".join(f"`{i}`" for i in bad)
        elif rel:
            status = "rebuilt; the related checks agree (" + ", ".join(f"`{r.id}`" for r in rel) + ")"
        else:
            status = "rebuilt"
        out.append({"number": f["number"], "label": f["label"], "shows": f["shows"], "chapter": f["chapter"],
                    "built": built, "status": status})
    return out

