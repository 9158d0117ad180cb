"""Compare the outputs of two versions of a notebook: did a refactoring change any number?

    python dev/compare_outputs.py OLD.ipynb NEW.ipynb      # e.g. OLD from `git show HEAD:book/x.ipynb`
    python dev/compare_outputs.py --git REV book/*.ipynb    # each notebook against its version at REV

Two kinds of output are compared, independently of how the cells are cut:

* glued values (myst-nb ``glue``): by name, every mime type except images;
* every other text output (stream text, ``text/plain``, ``text/markdown``, ``text/html``), in
  order of appearance.

Images are not compared (nbval does not compare them either); the same sanitizers as nbval
(``tests/nbval_sanitize.cfg``) are applied first.  Exit status 1 when anything differs.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEXT = ("text/plain", "text/markdown", "text/html", "text/latex")


def _sanitizers():
    lines = (ROOT / "tests" / "nbval_sanitize.cfg").read_text().splitlines()
    out = []
    for a, b in zip(lines, lines[1:]):
        if a.startswith("regex: ") and b.startswith("replace: "):
            out.append((re.compile(a[len("regex: "):]), b[len("replace: "):]))
    return out


SAN = _sanitizers()


def _clean(s):
    for rx, rep in SAN:
        s = rx.sub(rep, s)
    return s


def outputs(nb):
    glued, other = {}, []
    for cell in nb["cells"]:
        if cell["cell_type"] != "code":
            continue
        stream = {}
        for out in cell.get("outputs", []):
            name = out.get("metadata", {}).get("scrapbook", {}).get("name")
            if out["output_type"] == "stream":
                # a kernel flushes printed text on a timer: join a cell's chunks per stream
                stream[out["name"]] = stream.get(out["name"], "") + "".join(out["text"])
                continue
            data = out.get("data", {})
            # glued values are stored under "application/papermill.record/<mime>"
            texts = {k: _clean("".join(v) if isinstance(v, list) else str(v)) for k, v in data.items()
                     if k.rsplit("application/papermill.record/", 1)[-1] in TEXT}
            if name is not None:
                glued[name] = texts
            elif texts:
                other.append(("display", texts))
        other += [("stream:" + k, _clean(v)) for k, v in sorted(stream.items())]
    return glued, other


def compare(old, new, label):
    go, oo = outputs(old)
    gn, on = outputs(new)
    bad = 0
    for k in sorted(set(go) | set(gn)):
        if go.get(k) != gn.get(k):
            bad += 1
            print(f"{label}: glue {k!r}:\n  old {go.get(k)!r:.300}\n  new {gn.get(k)!r:.300}")
    if oo != on:
        for i, (a, b) in enumerate(zip(oo, on)):
            if a != b:
                bad += 1
                print(f"{label}: output #{i}:\n  old {a!r:.300}\n  new {b!r:.300}")
        if len(oo) != len(on):
            bad += 1
            print(f"{label}: {len(oo)} other outputs before, {len(on)} now")
    return bad


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--git", metavar="REV", help="compare each notebook with its version at REV")
    ap.add_argument("files", nargs="+")
    a = ap.parse_args(argv)
    bad = 0
    if a.git:
        for f in a.files:
            rel = Path(f).resolve().relative_to(ROOT)
            old = json.loads(subprocess.run(["git", "show", f"{a.git}:{rel.as_posix()}"], cwd=ROOT, check=True,
                                            capture_output=True, text=True).stdout)
            bad += compare(old, json.loads(Path(f).read_text()), str(rel))
    else:
        if len(a.files) != 2:
            ap.error("give OLD and NEW, or --git REV and notebooks")
        bad += compare(*(json.loads(Path(f).read_text()) for f in a.files), a.files[1])
    print("identical outputs" if not bad else f"{bad} difference(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
