"""Compare the outputs of two versions of a notebook: did a refactoring change any number?

    python dev/compare_outputs.py OLD.ipynb NEW.ipynb      # e.g. OLD from `git show HEAD:book/x.ipynb`
    python dev/compare_outputs.py --git REV book/*.ipynb    # each notebook against its version at REV

Two kinds of output are compared, independently of how the cells are cut:

* glued values (myst-nb ``glue``): by name, every mime type except images;
* every other text output (stream text, ``text/plain``, ``text/markdown``, ``text/html``), in
  order of appearance.

Images are compared only with ``--images`` (by SHA-256 of their bytes, glued ones by name, the
others in order of appearance): on one machine a refactoring keeps them byte for byte.  With
``--removed-ok`` a glued value that is gone from NEW is listed, not counted (the prose no longer
quotes it).  The same sanitizers as nbval (``tests/nbval_sanitize.cfg``) are applied first.  Exit
status 1 when anything differs.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEXT = ("text/plain", "text/markdown", "text/html", "text/latex")
IMAGES = ("image/png", "image/svg+xml", "image/jpeg")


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


def _digest(v):
    return hashlib.sha256(("".join(v) if isinstance(v, list) else str(v)).encode()).hexdigest()[:16]


def images(nb):
    """``(glued, other)``: the digests of the glued images by name, and of the others in order."""
    glued, other = {}, []
    for cell in nb["cells"]:
        for out in cell.get("outputs", []) if cell["cell_type"] == "code" else []:
            name = out.get("metadata", {}).get("scrapbook", {}).get("name")
            data = out.get("data", {})
            found = {k.rsplit("/", 2)[-2] + "/" + k.rsplit("/", 1)[-1]: _digest(v) for k, v in data.items()
                     if k.rsplit("application/papermill.record/", 1)[-1] in IMAGES}
            if not found:
                continue
            if name is not None:
                glued[name] = found
            else:
                other.append(found)
    return glued, other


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


def compare(old, new, label, with_images=False, removed_ok=False):
    go, oo = outputs(old)
    gn, on = outputs(new)
    bad = 0
    if with_images:
        (gio, oio), (gin, oin) = images(old), images(new)
        for k in sorted(set(gio) | set(gin)):
            if gio.get(k) != gin.get(k) and not (removed_ok and k not in gin):
                bad += 1
                print(f"{label}: glued image {k!r}: old {gio.get(k)} new {gin.get(k)}")
        for i, (a, b) in enumerate(zip(oio, oin)):
            if a != b:
                bad += 1
                print(f"{label}: image #{i}: old {a} new {b}")
        if len(oio) != len(oin):
            bad += 1
            print(f"{label}: {len(oio)} other images before, {len(oin)} now")
    removed = sorted(k for k in go if k not in gn)
    if removed_ok and removed:
        print(f"{label}: {len(removed)} glued value(s) no longer glued: {', '.join(removed)}")
    for k in sorted(set(go) | set(gn)):
        if removed_ok and k in removed:
            continue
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
    ap.add_argument("--images", action="store_true", help="also compare images, byte for byte")
    ap.add_argument("--removed-ok", action="store_true", help="list glued values gone from NEW, do not count them")
    ap.add_argument("files", nargs="+")
    a = ap.parse_args(argv)
    bad = 0
    if a.git:
        for f in a.files:
            rel = Path(f).resolve().relative_to(ROOT)
            old = json.loads(subprocess.run(["git", "show", f"{a.git}:{rel.as_posix()}"], cwd=ROOT, check=True,
                                            capture_output=True, text=True).stdout)
            bad += compare(old, json.loads(Path(f).read_text()), str(rel), a.images, a.removed_ok)
    else:
        if len(a.files) != 2:
            ap.error("give OLD and NEW, or --git REV and notebooks")
        bad += compare(*(json.loads(Path(f).read_text()) for f in a.files), a.files[1], a.images, a.removed_ok)
    print("identical outputs" if not bad else f"{bad} difference(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
