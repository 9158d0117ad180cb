"""Word count of the book's prose: Markdown cells of book/*.ipynb and the .md pages (code excluded).

    python dev/word_count.py [--json] [--git REV]

Counted: whitespace-separated words of Markdown cells, after dropping fenced code blocks, HTML
comments, and the opening line and option lines (``:name: ...``) of MyST directives, whose
bodies (figure captions, admonitions) are prose and are counted.  A ``{glue:text}`` role counts
as one word (a reader sees one number).  ``--git REV`` counts the files as
they were at a revision instead of the working tree, for before/after totals.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# a code fence (``` or ~~~, info string not a MyST directive) and its content
FENCE = re.compile(r"^(`{3,}|~{3,})(?!\s*\{)[^\n]*\n.*?^\1\s*$", re.S | re.M)
# the opening line of a MyST directive ({glue:figure}, {note}, ...): its body (a caption, a
# note) is prose and is counted; the directive's name and argument are not
DIRECTIVE = re.compile(r"^(`{3,}|~{3,}|:{3,})\s*\{[^\n]*$|^(`{3,}|~{3,}|:{3,})\s*$", re.M)
COMMENT = re.compile(r"<!--.*?-->", re.S)
OPTION = re.compile(r"^:[\w-]+:.*$", re.M)


def prose_words(text):
    """Words of one Markdown text, code fences, comments and directive options removed."""
    text = COMMENT.sub(" ", FENCE.sub(" ", text))
    text = OPTION.sub(" ", DIRECTIVE.sub(" ", text))
    return len(re.findall(r"\S+", text))


def _read(path, rev):
    if rev is None:
        return (ROOT / path).read_text(encoding="utf-8")
    out = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode:
        return None
    return out.stdout


def _files(rev):
    if rev is None:
        return sorted(str(p.relative_to(ROOT)) for p in (ROOT / "book").glob("*") if p.suffix in (".ipynb", ".md"))
    out = subprocess.run(["git", "ls-tree", "--name-only", rev, "book/"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode:
        print(f"word_count.py: --git {rev}: not a revision of this repository ({out.stderr.strip()})", file=sys.stderr)
        raise SystemExit(2)
    return sorted(f for f in out.stdout.split() if f.endswith((".ipynb", ".md")))


def count(rev=None):
    """``{file: words}`` for every book page at ``rev`` (None: the working tree)."""
    out = {}
    for f in _files(rev):
        text = _read(f, rev)
        if text is None:
            continue
        if f.endswith(".ipynb"):
            nb = json.loads(text)
            out[f] = sum(prose_words("".join(c["source"])) for c in nb["cells"] if c["cell_type"] == "markdown")
        else:
            out[f] = prose_words(text)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--git", metavar="REV", default=None)
    a = ap.parse_args(argv)
    words = count(a.git)
    total = sum(words.values())
    if a.json:
        print(json.dumps({"files": words, "total": total}, indent=1))
    else:
        for f, w in words.items():
            print(f"{w:7d}  {f}")
        print(f"{total:7d}  total")
    return 0


if __name__ == "__main__":
    sys.exit(main())
