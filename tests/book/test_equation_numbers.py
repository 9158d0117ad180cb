"""Every "eq. (n)" of the book, the package and the README is one of the paper's numbers and names
the right equation.

The paper's source numbers 14 displays (``ssmc.paper.EQUATIONS``).  The first edition cited the
robust law as (6), Example 1's W0 as (7) and the SMC law without phi as (16); this test keeps
the numbering right:

* every number cited is a key number of the table (1-14);
* the text round the citation (the same cell or docstring, 300 characters either side) names
  what the table says the equation is: the robust law near (7), W0 near (6), and so on
  (``TOPICS``).  Cite the numbers through ``ssmc.paper.eq(label)`` in code.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from ssmc import paper

ROOT = Path(__file__).resolve().parents[2]

#: a citation: "eq. (7)", "Eq. (7)", "eqs. (7) and (12)", "equation (14)", "eqs. (1)-(2)"
CITE = re.compile(r"\b[Ee]q(?:uation)?s?\.?\s*(\(\d+\)(?:\s*(?:,|and|or|to|-|–)\s*\(\d+\))*)")
#: what the text near a citation of each equation must mention (any one of the words)
TOPICS = {
    1: r"system|uncertain|Delta_g|\\Delta_g|delta|\\delta|plant|f \+ g|dynamics|control-affine",
    2: r"nominal|without uncertainty|\\Delta_g = 0|undisturbed",
    3: r"d/dt|time derivative|dW0|residual|\\dot W|W_?0",
    4: r"u_nom \+ u_rob|u_\{nom\}\s*\+\s*u_\{rob\}|redesign|u = u",
    5: r"unsafe|\bD\b|mathcal\{D\}|\\mathcal D",
    6: r"W0|W_0|W_\{0\}|kappa|\\kappa|κ|lambda|\\lambda|λ|energy",
    7: r"u_rob|u_\{rob\}|u_\{\\rm rob\}|robust|unit.vector|RobustController|gain|-k\b|−k\b|rho_0|\\rho_0|sigma_bar|\\bar\{?\\sigma",
    8: r"sigma|\\sigma|σ|sliding",
    9: r"delta_0|\\delta_0|δ_0|lumped",
    10: r"rho_0|\\rho_0|ρ_0",
    11: r"reaching time|\bT\b|Remark 2",
    12: r"nominal|u_nom|u_\{nom\}|u_\{\\rm nom\}|Sontag",
    13: r"unicycle|Example 3|drift",
    14: r"SMC|without (?:the )?transient|without (?:phi|φ|\\phi|\$\\phi\$)|UnitSMC|\+k|sliding mode",
}
WINDOW = 300


def _texts():
    """(where, text) for every notebook cell, .md page, package module, the README and docs/."""
    for nb in sorted((ROOT / "book").glob("*.ipynb")):
        cells = json.loads(nb.read_text(encoding="utf-8"))["cells"]
        for i, c in enumerate(cells):
            yield f"{nb.name} cell {i}", "".join(c["source"])
    for md in sorted((ROOT / "book").glob("*.md")):
        yield md.name, md.read_text(encoding="utf-8")
    for py in sorted((ROOT / "ssmc").rglob("*.py")):
        yield str(py.relative_to(ROOT)), py.read_text(encoding="utf-8")
    yield "README.md", (ROOT / "README.md").read_text(encoding="utf-8")
    for md in sorted((ROOT / "docs").glob("*.md")):
        yield f"docs/{md.name}", md.read_text(encoding="utf-8")


def _citations():
    out = []
    for where, text in _texts():
        for m in CITE.finditer(text):
            for n in re.findall(r"\((\d+)\)", m.group(1)):
                out.append((where, int(n), text[max(0, m.start() - WINDOW):m.end() + WINDOW]))
    return out


CITATIONS = _citations()


def test_the_table_is_the_papers_numbering():
    numbers = sorted(n for n, _ in paper.EQUATIONS.values())
    assert numbers == list(range(1, 15))
    src = (ROOT.parent / "shared" / "paper" / "safe-sliding-mode-control.tex")
    if src.exists():        # the paper's source beside the repository: count its numbered displays
        tex = src.read_text(encoding="utf-8")
        envs = re.findall(r"\\begin\{(equation|multline|align|gather|eqnarray)\}", tex)
        assert len(envs) == 14
        labels = re.findall(r"\\begin\{(?:equation|multline)\}\s*\\label\{([^}]+)\}", tex)
        by_label = {k: v[0] for k, v in paper.EQUATIONS.items() if not k.startswith("unlabelled")}
        assert [by_label[lab] for lab in labels] == sorted(by_label.values())
    assert paper.eq("ec:robust_control") == "eq. (7)"
    assert paper.eq("ec:function_W_ex") == "eq. (6)"
    assert paper.eq("ec:nominal_control") == "eq. (12)"
    assert paper.eq("ec:robust_SMC") == "eq. (14)"


def test_an_unknown_label_is_refused():
    from ssmc.errors import SSMCError
    with pytest.raises(SSMCError, match="unknown equation label 'ec:robust'"):
        paper.eq("ec:robust")


def test_citations_are_found():
    # the book cites the robust law, W0 and the SMC law without phi many times
    cited = {n for _, n, _ in CITATIONS}
    assert {6, 7, 12, 14} <= cited


@pytest.mark.parametrize("where,n,context", CITATIONS, ids=[f"{w}:({n})" for w, n, _ in CITATIONS])
def test_citation_names_the_right_equation(where, n, context):
    assert n in TOPICS, f"{where}: eq. ({n}) -- the paper numbers 1-14 only"
    assert re.search(TOPICS[n], context), (
        f"{where}: eq. ({n}) is {paper.EQUATIONS_BY_NUMBER[n]!r} in the paper, but the text round it "
        f"names none of {TOPICS[n]!r}:\n...{context}...")
