#!/usr/bin/env python3
"""Check the built book the way a reader sees it, with headless Chromium.

Usage:  .venv/bin/python .ci/check_html.py [_build/html] [--toc _toc.yml] [--screenshots DIR]

For every page listed in _toc.yml (book/foo -> <html>/book/foo.html) this
  * saves a screenshot to _build/screenshots/<page>.png,
  * dumps the DOM after JavaScript (MathJax) has run, and
  * FAILS the page when
      - math is left unrendered: an element of class "math" without MathJax
        output (mjx-container), a MathJax error (mjx-merror), or raw TeX
        delimiters ($$, \\(, \\[, \\begin{) in visible text outside code;
      - an <img> does not point to a readable, non-empty, valid image file
        (remote images fail too: the book must work offline);
      - a notebook output shows an error/traceback or stderr stream, or
        docutils left an error message in the page;
      - the page raised an uncaught JavaScript error (except known-harmless ones);
      - Chromium could not load the page in time.
Prints a per-page OK/FAIL table and exits 1 if any page failed.

Environment: CHROMIUM (browser binary), CHECK_HTML_TIMEOUT (seconds per
Chromium run, default 120), CHECK_HTML_BUDGET (virtual-time budget in ms,
default 10000).
"""

from __future__ import annotations

import argparse
import base64
import io
import os
import re
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlsplit

import yaml
from bs4 import BeautifulSoup

ROOT = Path(__file__).resolve().parent.parent
TIMEOUT = float(os.environ.get("CHECK_HTML_TIMEOUT", "120"))
BUDGET_MS = int(os.environ.get("CHECK_HTML_BUDGET", "10000"))
WINDOW = os.environ.get("CHECK_HTML_WINDOW", "1280,1400")

CHROME_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-quic",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--hide-scrollbars",
    "--mute-audio",
]

# Raw TeX that must never be visible once MathJax has run.
RAW_TEX = [
    ("$$", re.compile(r"\$\$")),
    ("\\(", re.compile(r"\\\(")),
    ("\\[", re.compile(r"\\\[")),
    ("\\begin{", re.compile(r"\\begin\{")),
]

# Uncaught JS errors that are known and harmless.
#  * sphinx-thebe 0.3.1 + sphinx-book-theme 1.3.0 inject the thebe config
#    <script> twice, so `const THEBE_JS_URL` is declared twice.  Thebe (live
#    code) is disabled in this book, so nothing depends on that script.
KNOWN_JS_ERRORS = [re.compile(r"Identifier 'THEBE_JS_URL' has already been declared")]

CONSOLE_RE = re.compile(r'INFO:CONSOLE(?:\(\d+\))?[^\]]*\]\s*"(?P<msg>.*)", source: (?P<src>\S*)')


# --------------------------------------------------------------------------
# pages from _toc.yml


def toc_pages(toc_file: Path) -> list[str]:
    """Return the docnames (e.g. 'book/intro') listed in a jb-book _toc.yml."""
    data = yaml.safe_load(toc_file.read_text(encoding="utf8"))
    pages: list[str] = []

    def add(name: str) -> None:
        name = re.sub(r"\.(md|ipynb|rst)$", "", str(name).strip().lstrip("./"))
        if name not in pages:
            pages.append(name)

    def walk(node) -> None:
        if isinstance(node, list):
            for item in node:
                walk(item)
        elif isinstance(node, dict):
            if "file" in node:
                add(node["file"])
            for key in ("parts", "chapters", "sections"):
                if key in node:
                    walk(node[key])
            # "glob" and "url" entries have no single page to check.

    if "root" in data:
        add(data["root"])
    walk(data)
    return pages


# --------------------------------------------------------------------------
# chromium


def find_chromium() -> str:
    cands = [os.environ.get("CHROMIUM"), "chromium", "chromium-browser", "google-chrome", "google-chrome-stable"]
    for c in cands:
        if c and shutil.which(c):
            return shutil.which(c)
    sys.exit("check_html: no chromium found (apt-get install -y chromium, or set CHROMIUM=/path)")


def run_chromium(chrome: str, url: str, extra: list[str]) -> tuple[int, str, str]:
    """Run one headless Chromium with a fresh profile; return (rc, stdout, stderr)."""
    profile = tempfile.mkdtemp(prefix="check_html_profile_")
    cmd = [chrome, *CHROME_FLAGS, f"--user-data-dir={profile}",
           f"--virtual-time-budget={BUDGET_MS}", *extra, url]
    try:
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              stdin=subprocess.DEVNULL, timeout=TIMEOUT, cwd=profile)
        return proc.returncode, proc.stdout.decode("utf8", "replace"), proc.stderr.decode("utf8", "replace")
    except subprocess.TimeoutExpired as exc:
        err = (exc.stderr or b"").decode("utf8", "replace")
        return -1, (exc.stdout or b"").decode("utf8", "replace"), err + f"\n[timeout after {TIMEOUT:.0f}s]"
    finally:
        shutil.rmtree(profile, ignore_errors=True)


# --------------------------------------------------------------------------
# checks


@dataclass
class Result:
    page: str
    math: str = "-"
    images: str = "-"
    outputs: str = "-"
    js: str = "-"
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def visible_text(soup: BeautifulSoup) -> str:
    """Text a reader sees, minus code, scripts, and MathJax's own output."""
    soup = BeautifulSoup(str(soup), "html.parser")  # work on a copy
    for sel in ["script", "style", "noscript", "template", "textarea", "pre", "code", "kbd", "samp",
                "mjx-container", "mjx-assistive-mml", "math", ".highlight", ".cell_input"]:
        # NB: do not drop .mathjax_ignore/.tex2jax_ignore: myst-nb puts those classes on the
        # whole page body (so MathJax ignores stray $), i.e. that is exactly the text to check.
        for t in soup.select(sel):
            t.decompose()
    main = soup.select_one("main") or soup.select_one("article") or soup
    return main.get_text(" ")


def check_math(src: BeautifulSoup, dom: BeautifulSoup, r: Result) -> None:
    src_math = [t for t in src.find_all(class_="math")]
    dom_math = [t for t in dom.find_all(class_="math")]
    mjx = dom.find_all("mjx-container")
    problems = []
    if src_math and not mjx:
        problems.append(f"page has {len(src_math)} math element(s) but the rendered DOM has no MathJax "
                        "output (mjx-container): MathJax did not run/load")
    else:
        unrendered = [t for t in dom_math if t.find("mjx-container") is None and t.name != "mjx-container"]
        for t in unrendered[:5]:
            problems.append(f"unrendered math: {t.get_text(' ', strip=True)[:80]!r}")
        if len(unrendered) > 5:
            problems.append(f"... and {len(unrendered) - 5} more unrendered math element(s)")
    for err in dom.find_all("mjx-merror")[:5]:
        msg = err.get("data-mjx-error") or err.get_text(" ", strip=True)
        problems.append(f"MathJax error: {msg[:120]}")
    # MathJax's `noundefined` extension renders an unknown macro as red text instead
    # of an error; the assistive MathML keeps it as <mtext mathcolor="red">\macro</mtext>.
    for t in dom.find_all("mtext", attrs={"mathcolor": "red"})[:5]:
        problems.append(f"undefined TeX macro in math: {t.get_text(strip=True)[:80]!r}")
    text = visible_text(dom)
    for label, rx in RAW_TEX:
        m = rx.search(text)
        if m:
            ctx = text[max(0, m.start() - 40): m.end() + 40].replace("\n", " ")
            problems.append(f"raw TeX {label!r} visible in text: ...{ctx.strip()}...")
    r.problems += problems
    r.math = "FAIL" if problems else (f"{len(mjx)} ok" if mjx else "none")


def valid_image(data: bytes, name: str) -> str | None:
    """Return None when `data` is a valid image, else a reason."""
    if not data:
        return "empty file"
    head = data[:512].lstrip()
    if name.lower().endswith((".svg", ".svgz")) or head.startswith((b"<?xml", b"<svg")):
        try:
            root = ET.fromstring(data)
        except ET.ParseError as exc:
            return f"invalid SVG ({exc})"
        if not root.tag.endswith("svg"):
            return f"not an SVG (root <{root.tag}>)"
        return None
    try:
        from PIL import Image

        with Image.open(io.BytesIO(data)) as im:
            im.verify()
            if im.size[0] == 0 or im.size[1] == 0:
                return "image has zero size"
    except Exception as exc:  # noqa: BLE001 -- any decoder error means "broken image"
        return f"not a valid image ({type(exc).__name__}: {exc})"
    return None


def check_images(html_file: Path, html_root: Path, dom: BeautifulSoup, r: Result) -> None:
    problems, n = [], 0
    for img in dom.find_all("img"):
        src = (img.get("src") or "").strip()
        n += 1
        if not src:
            problems.append("<img> without src")
            continue
        if src.startswith("data:"):
            try:
                meta, payload = src[5:].split(",", 1)
                data = base64.b64decode(payload) if meta.endswith(";base64") else unquote(payload).encode()
            except Exception as exc:  # noqa: BLE001
                problems.append(f"undecodable data: image ({exc})")
                continue
            why = valid_image(data, ".svg" if "svg" in meta else "")
            if why:
                problems.append(f"inline image: {why}")
            continue
        parts = urlsplit(src)
        if parts.scheme in ("http", "https") or src.startswith("//"):
            problems.append(f"remote image (does not load offline): {src}")
            continue
        if parts.scheme == "file":
            path = Path(unquote(parts.path))
        else:
            path = (html_file.parent / unquote(parts.path)).resolve()
        if not path.is_file():
            problems.append(f"missing image file: {src}")
            continue
        try:
            path.relative_to(html_root.resolve())
        except ValueError:
            problems.append(f"image outside the built site: {src}")
        why = valid_image(path.read_bytes(), path.name)
        if why:
            problems.append(f"broken image {src}: {why}")
    r.problems += problems
    r.images = "FAIL" if problems else f"{n} ok"


def check_outputs(dom: BeautifulSoup, r: Result) -> None:
    problems = []
    for t in dom.find_all(class_="output"):
        classes = t.get("class") or []
        kind = next((k for k in ("traceback", "error", "stderr") if k in classes), None)
        if kind:
            problems.append(f"notebook output '{kind}': {t.get_text(' ', strip=True)[:160]!r}")
    for t in dom.find_all(class_=re.compile(r"^(system-message|problematic)$")):
        problems.append(f"docutils error in page: {t.get_text(' ', strip=True)[:160]!r}")
    r.problems += problems
    r.outputs = "FAIL" if problems else "ok"


def check_console(stderr: str, r: Result) -> None:
    problems = []
    for m in CONSOLE_RE.finditer(stderr):
        msg = m.group("msg")
        if "Uncaught" in msg and not any(k.search(msg) for k in KNOWN_JS_ERRORS):
            problems.append(f"JavaScript error: {msg[:160]} ({m.group('src')})")
    r.problems += problems
    r.js = "FAIL" if problems else "ok"


def check_page(chrome: str, html_root: Path, shots: Path, page: str) -> Result:
    r = Result(page)
    html_file = html_root / f"{page}.html"
    if not html_file.is_file():
        r.problems.append(f"page listed in _toc.yml was not built: {html_file}")
        return r
    url = html_file.resolve().as_uri()

    shot = shots / f"{page.replace('/', '__')}.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    if shot.exists():
        shot.unlink()
    rc, _, err = run_chromium(chrome, url, [f"--window-size={WINDOW}", f"--screenshot={shot}"])
    if rc != 0 or not shot.is_file() or shot.stat().st_size == 0:
        r.problems.append(f"screenshot failed (chromium rc={rc}): {err.strip().splitlines()[-1:] }")

    rc, out, err = run_chromium(chrome, url, ["--enable-logging=stderr", "--v=0", "--dump-dom"])
    if rc != 0 or "<body" not in out:
        r.problems.append(f"--dump-dom failed (chromium rc={rc}, {len(out)} bytes): "
                          f"{err.strip().splitlines()[-1:]}")
        return r

    src = BeautifulSoup(html_file.read_text(encoding="utf8"), "html.parser")
    dom = BeautifulSoup(out, "html.parser")
    check_math(src, dom, r)
    check_images(html_file, html_root, dom, r)
    check_outputs(dom, r)
    check_console(err, r)
    return r


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("html", nargs="?", default=str(ROOT / "_build" / "html"), help="built HTML folder")
    ap.add_argument("--toc", default=str(ROOT / "_toc.yml"), help="jb-book table of contents")
    ap.add_argument("--screenshots", default=None, help="where to save PNGs (default: <html>/../screenshots)")
    args = ap.parse_args(argv[1:])
    html_root = Path(args.html).resolve()
    toc = Path(args.toc).resolve()
    shots = Path(args.screenshots).resolve() if args.screenshots else html_root.parent / "screenshots"
    if not html_root.is_dir():
        print(f"check_html: {html_root} does not exist -- run `make book` first", file=sys.stderr)
        return 1
    pages = toc_pages(toc)
    if not pages:
        print(f"check_html: no pages found in {toc}", file=sys.stderr)
        return 1
    chrome = find_chromium()
    print(f"check_html: {len(pages)} page(s) from {toc.name}, html in {html_root}, browser {chrome}")

    results = []
    for page in pages:
        r = check_page(chrome, html_root, shots, page)
        results.append(r)
        print(f"  checked {page}: {'OK' if r.ok else 'FAIL'}", flush=True)

    w = max(len("page"), *(len(r.page) for r in results))
    header = f"{'page':<{w}}  {'math':<10} {'images':<8} {'outputs':<8} {'js':<5} result"
    print()
    print(header)
    print("-" * len(header))
    for r in results:
        print(f"{r.page:<{w}}  {r.math:<10} {r.images:<8} {r.outputs:<8} {r.js:<5} {'OK' if r.ok else 'FAIL'}")
    failed = [r for r in results if not r.ok]
    print()
    for r in failed:
        for p in r.problems:
            print(f"FAIL {r.page}: {p}")
    verdict = f"all {len(results)} page(s) OK" if not failed else f"{len(failed)} of {len(results)} page(s) FAILED"
    print(f"check_html: {verdict} (screenshots in {shots})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
