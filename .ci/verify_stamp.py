#!/usr/bin/env python3
"""The nbval verification stamp: the book renders stored outputs only after nbval proved them.

The book is built with ``execute_notebooks: off``: it renders the outputs stored in
book/*.ipynb.  Those outputs are only trusted when nbval has just shown that a fresh run in
this environment gives the same outputs.  ``make nbval`` therefore writes a stamp,
``_build/.nbval-verified``, only when nbval passed; it records a SHA-256 of every input the
stored outputs depend on:

* every notebook book/*.ipynb,
* every file under ssmc/ (the package the chapters call; caches excluded),
* requirements.txt (the pinned environment) and pyproject.toml,
* tests/nbval_sanitize.cfg and tests/nbval_strict.py (what nbval compares),
* .ci/ipython_kernel_config.py (kernel start-up),
* the Python version and the nbval command-line flags.

``make book`` calls ``ensure``: when the stamp matches the current files it builds at once;
otherwise it runs nbval first, exactly as ``make nbval`` does (writing the stamp), and builds
only if nbval passes.  When nbval already failed
for exactly the current files (``_build/.nbval-failed``), it refuses without re-running.

Usage (from the repository root; the Makefile does this):

    verify_stamp.py run    [--salt S] -- CMD...   run CMD (nbval); write the stamp iff it passed
    verify_stamp.py ensure [--salt S] -- CMD...   stamp current? say so; else `run` CMD first
    verify_stamp.py check  [--salt S]             exit 0 iff the stamp is current (one-line reason)
    verify_stamp.py hash   [--salt S]             print the digest of the current inputs
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FORMAT = 1  # bump when what is hashed changes

STAMP = Path("_build/.nbval-verified")
FAILED = Path("_build/.nbval-failed")

# Inputs the stored outputs depend on (relative to the root).
NOTEBOOK_GLOB = "book/*.ipynb"
PACKAGE_DIR = "ssmc"
SINGLE_FILES = (
    "requirements.txt",
    "pyproject.toml",
    "tests/nbval_sanitize.cfg",
    "tests/nbval_strict.py",
    "book/executed_on.json",
    ".ci/ipython_kernel_config.py",
)
# Never part of the hash: byte-code and numba caches that running the code writes.
SKIP_DIRS = {"__pycache__", ".ipynb_checkpoints"}
SKIP_SUFFIXES = (".pyc", ".pyo", ".nbi", ".nbc")


def input_files(root: Path) -> list[Path]:
    """Every file (relative to ``root``) whose content the stored outputs depend on."""
    files = sorted(root.glob(NOTEBOOK_GLOB))
    pkg = root / PACKAGE_DIR
    if pkg.is_dir():
        for dirpath, dirnames, filenames in os.walk(pkg):
            dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS)
            for name in sorted(filenames):
                if not name.endswith(SKIP_SUFFIXES):
                    files.append(Path(dirpath) / name)
    files += [root / f for f in SINGLE_FILES if (root / f).is_file()]
    return [f.relative_to(root) for f in files]


def manifest(root: Path, salt: str = "") -> dict[str, str]:
    """``{name: sha256}`` of every input, plus the interpreter and the nbval flags."""
    out = {str(f): hashlib.sha256((root / f).read_bytes()).hexdigest() for f in input_files(root)}
    out["<python>"] = sys.version.split()[0] + " " + sys.implementation.name
    out["<nbval flags>"] = " ".join(salt.split())
    out["<format>"] = str(FORMAT)
    return out


def digest(files: dict[str, str]) -> str:
    return hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()


def read(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
        return data if isinstance(data, dict) and "digest" in data else None
    except (OSError, ValueError):
        return None


def write(path: Path, files: dict[str, str], **extra) -> None:
    """Write the stamp atomically: a temporary file in the same directory, flushed, renamed.
    An interrupted or failed write leaves the old stamp or none, never a cut one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    text = json.dumps({"digest": digest(files), "written": time.strftime("%Y-%m-%d %H:%M:%S"),
                       **extra, "files": files}, indent=1, sort_keys=True) + "\n"
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_places(root: Path) -> str | None:
    """A one-line reason when the stamp's place holds something that is not a stamp file."""
    for p in (STAMP, FAILED):
        full = root / p
        if full.exists() and not full.is_file():
            return f"{p} is not a file (a directory or another object is in its place); remove it and run again"
    return None


def differences(old: dict[str, str], new: dict[str, str], limit: int = 4) -> str:
    """'book/03.ipynb changed, ssmc/x.py added, ...' (at most ``limit`` names)."""
    changes = ([f"{k} changed" for k in sorted(new) if k in old and old[k] != new[k]]
               + [f"{k} added" for k in sorted(new) if k not in old]
               + [f"{k} removed" for k in sorted(old) if k not in new])
    more = f", ... ({len(changes)} in all)" if len(changes) > limit else ""
    return ", ".join(changes[:limit]) + more


def status(root: Path, salt: str) -> tuple[str, str, dict[str, str]]:
    """(state, one-line reason, current manifest); state is 'verified', 'failed' or 'stale'."""
    files = manifest(root, salt)
    now = digest(files)
    stamp = read(root / STAMP)
    if stamp is not None and stamp["digest"] == now:
        return "verified", f"nbval passed on exactly these inputs ({STAMP}, {stamp.get('written', '?')})", files
    failed = read(root / FAILED)
    if failed is not None and failed["digest"] == now:
        return "failed", f"nbval FAILED on exactly these inputs ({FAILED}, {failed.get('written', '?')})", files
    if stamp is None:
        return "stale", f"no nbval stamp ({STAMP} missing)", files
    return "stale", "nbval stamp is stale: " + differences(stamp.get("files", {}), files), files


def cmd_run(root: Path, salt: str, command: list[str]) -> int:
    """Run nbval; write the stamp only if it passed and no input changed meanwhile."""
    for p in (STAMP, FAILED):
        (root / p).unlink(missing_ok=True)
    before = manifest(root, salt)
    missing = sorted(str(p.relative_to(root)) for p in root.glob(NOTEBOOK_GLOB)
                     if str(p.relative_to(root)) not in {os.path.normpath(a) for a in command})
    rc = subprocess.call(command, cwd=root)
    after = manifest(root, salt)
    if rc == 0 and missing:
        print(f"nbval: passed on a subset of the notebooks (not {', '.join(missing)}); no stamp written")
    elif rc == 0 and after == before:
        write(root / STAMP, before)
        print(f"nbval: passed; wrote {STAMP} ({len(before) - 3} input files hashed)")
    elif rc == 0:
        print(f"nbval: passed, but inputs changed while it ran ({differences(before, after)}); "
              f"no stamp written, `make book` will verify again")
    elif rc == 1:  # pytest: some test failed (not interrupted / usage error / internal error)
        write(root / FAILED, before, exit_code=rc)
        print(f"nbval: FAILED; no stamp (recorded in {FAILED}: `make book` refuses these inputs)")
    return rc


def cmd_ensure(root: Path, salt: str, command: list[str]) -> int:
    state, why, _ = status(root, salt)
    if state == "verified":
        print(f"book: stored outputs verified -- {why}; rendering them without executing")
        return 0
    if state == "failed":
        print(f"book: refusing to build -- {why}; fix the notebooks or the code and run `make nbval`")
        return 1
    print(f"book: {why} -- running nbval first", flush=True)
    rc = cmd_run(root, salt, command)
    if rc != 0:
        print("book: refusing to build -- nbval failed: the stored outputs do not match a fresh run")
        return rc
    state, why, _ = status(root, salt)
    if state != "verified":
        print(f"book: refusing to build -- nbval passed but the stamp is not current ({why})")
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, command = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("action", choices=["run", "ensure", "check", "hash"])
    ap.add_argument("--salt", default="", help="extra text hashed in (the nbval flags)")
    ap.add_argument("--root", default=str(ROOT), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    root = Path(args.root).resolve()
    if args.action in ("run", "ensure") and not command:
        ap.error(f"{args.action} needs a command after --")
    bad = check_places(root)
    if bad is not None:
        print(f"verify_stamp: error: {bad}", file=sys.stderr)
        return 2
    try:
        return _action(args, root, command)
    except OSError as exc:   # the stamp's directory refused: one line, no traceback
        print(f"verify_stamp: error: {exc.strerror or exc}: {exc.filename or STAMP}", file=sys.stderr)
        return 2


def _action(args, root: Path, command: list[str]) -> int:
    if args.action == "run":
        return cmd_run(root, args.salt, command)
    if args.action == "ensure":
        return cmd_ensure(root, args.salt, command)
    if args.action == "hash":
        print(digest(manifest(root, args.salt)))
        return 0
    state, why, _ = status(root, args.salt)
    print(f"{state}: {why}")
    return 0 if state == "verified" else 1


if __name__ == "__main__":
    sys.exit(main())
