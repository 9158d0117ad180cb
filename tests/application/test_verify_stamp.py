"""The nbval stamp that lets `make book` render stored outputs (.ci/verify_stamp.py).

These tests never run nbval: the "nbval" command is a tiny Python stand-in that records that
it ran and exits with a chosen status.  Also the pure helpers of tests/nbval_strict.py.
"""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


vs = _load("ci_verify_stamp", REPO / ".ci" / "verify_stamp.py")
SALT = "--nbval -n 2"


@pytest.fixture
def tree(tmp_path):
    """A minimal repository: two notebooks, a package with a sub-package, pins, sanitizer."""
    (tmp_path / "book").mkdir()
    for name in ("01_a.ipynb", "02_b.ipynb"):
        (tmp_path / "book" / name).write_text(json.dumps({"cells": [], "name": name}))
    (tmp_path / "book" / "intro.md").write_text("# Intro\n")
    (tmp_path / "ssmc" / "book").mkdir(parents=True)
    (tmp_path / "ssmc" / "__init__.py").write_text("")
    (tmp_path / "ssmc" / "core.py").write_text("X = 1\n")
    (tmp_path / "ssmc" / "book" / "study.py").write_text("Y = 2\n")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "nbval_sanitize.cfg").write_text("regex: a\nreplace: b\n")
    (tmp_path / "requirements.txt").write_text("numpy==2.4.6\n")
    return tmp_path


def fake_nbval(tmp_path, rc=0, notebooks=("book/01_a.ipynb", "book/02_b.ipynb")):
    """A command standing in for nbval: appends a line to ran.txt, exits with ``rc``."""
    log = tmp_path / "ran.txt"
    code = f"open({str(log)!r}, 'a').write('ran\\n'); raise SystemExit({rc})"
    return [sys.executable, "-c", code, *notebooks], log


def runs(log):
    return len(log.read_text().splitlines()) if log.exists() else 0


def test_inputs_are_notebooks_package_pins_and_sanitizer(tree):
    names = {str(p) for p in vs.input_files(tree)}
    assert {"book/01_a.ipynb", "book/02_b.ipynb", "ssmc/__init__.py", "ssmc/core.py",
            "ssmc/book/study.py", "requirements.txt", "tests/nbval_sanitize.cfg"} <= names
    assert "book/intro.md" not in names


@pytest.mark.parametrize("path", ["book/02_b.ipynb", "ssmc/core.py", "ssmc/book/study.py",
                                  "requirements.txt", "tests/nbval_sanitize.cfg"])
def test_digest_changes_when_an_input_changes(tree, path):
    before = vs.digest(vs.manifest(tree, SALT))
    (tree / path).write_text((tree / path).read_text() + " ")
    assert vs.digest(vs.manifest(tree, SALT)) != before


def test_digest_changes_with_a_new_package_file_and_with_the_flags(tree):
    before = vs.digest(vs.manifest(tree, SALT))
    assert vs.digest(vs.manifest(tree, SALT + " --nbval-lax")) != before
    (tree / "ssmc" / "new.py").write_text("")
    assert vs.digest(vs.manifest(tree, SALT)) != before


def test_digest_ignores_caches_and_whitespace_of_the_flags(tree):
    before = vs.digest(vs.manifest(tree, SALT))
    (tree / "ssmc" / "__pycache__").mkdir()
    (tree / "ssmc" / "__pycache__" / "core.cpython-311.pyc").write_bytes(b"\0")
    (tree / "ssmc" / "core.nbi").write_bytes(b"\0")
    assert vs.digest(vs.manifest(tree, "  --nbval   -n 2 ")) == before


def test_run_writes_the_stamp_only_when_nbval_passes(tree):
    cmd, log = fake_nbval(tree, rc=1)
    assert vs.cmd_run(tree, SALT, cmd) == 1
    assert not (tree / vs.STAMP).exists()
    assert vs.status(tree, SALT)[0] == "failed"
    cmd, log = fake_nbval(tree, rc=0)
    assert vs.cmd_run(tree, SALT, cmd) == 0
    assert vs.status(tree, SALT)[0] == "verified"
    assert not (tree / vs.FAILED).exists()


def test_run_on_a_subset_of_the_notebooks_writes_no_stamp(tree):
    cmd, _ = fake_nbval(tree, notebooks=("book/01_a.ipynb",))
    assert vs.cmd_run(tree, SALT, cmd) == 0
    assert vs.status(tree, SALT)[0] == "stale"


def test_an_interrupted_nbval_is_not_recorded_as_a_failure(tree):
    cmd, _ = fake_nbval(tree, rc=2)  # pytest: interrupted
    assert vs.cmd_run(tree, SALT, cmd) == 2
    assert vs.status(tree, SALT)[0] == "stale"


def test_ensure_verifies_when_stamp_missing_then_trusts_it(tree, capsys):
    cmd, log = fake_nbval(tree)
    assert vs.cmd_ensure(tree, SALT, cmd) == 0
    assert runs(log) == 1
    assert "no nbval stamp" in capsys.readouterr().out
    assert vs.cmd_ensure(tree, SALT, cmd) == 0  # stamp current: nbval not run again
    assert runs(log) == 1
    assert "verified" in capsys.readouterr().out


@pytest.mark.parametrize("path", ["book/01_a.ipynb", "ssmc/book/study.py"])
def test_a_stale_stamp_triggers_verification(tree, capsys, path):
    cmd, log = fake_nbval(tree)
    vs.cmd_run(tree, SALT, cmd)
    capsys.readouterr()
    (tree / path).write_text((tree / path).read_text() + "\n")  # e.g. an edited stored output
    assert vs.status(tree, SALT)[:2] == ("stale", f"nbval stamp is stale: {path} changed")
    assert vs.cmd_ensure(tree, SALT, cmd) == 0
    assert runs(log) == 2
    assert f"nbval stamp is stale: {path} changed -- running nbval first" in capsys.readouterr().out


def test_ensure_refuses_when_verification_fails(tree, capsys):
    cmd, log = fake_nbval(tree, rc=1)
    assert vs.cmd_ensure(tree, SALT, cmd) == 1
    assert "refusing to build" in capsys.readouterr().out
    assert not (tree / vs.STAMP).exists()
    # nbval already failed on exactly these inputs: refuse at once, without re-running it
    assert vs.cmd_ensure(tree, SALT, cmd) == 1
    assert runs(log) == 1
    assert "nbval FAILED on exactly these inputs" in capsys.readouterr().out
    # any change to the inputs: verify again
    (tree / "ssmc" / "core.py").write_text("X = 2\n")
    ok, _ = fake_nbval(tree, rc=0)
    assert vs.cmd_ensure(tree, SALT, ok) == 0
    assert runs(log) == 2 and vs.status(tree, SALT)[0] == "verified"


def test_check_and_hash_from_the_command_line(tree, capsys):
    assert vs.main(["check", "--salt", SALT, "--root", str(tree)]) == 1
    assert capsys.readouterr().out.startswith("stale: no nbval stamp")
    cmd, _ = fake_nbval(tree)
    assert vs.main(["run", "--salt", SALT, "--root", str(tree), "--", *cmd]) == 0
    assert vs.main(["check", "--salt", SALT, "--root", str(tree)]) == 0
    capsys.readouterr()
    vs.main(["hash", "--salt", SALT, "--root", str(tree)])
    assert capsys.readouterr().out.strip() == vs.digest(vs.manifest(tree, SALT))


def test_the_makefile_builds_the_book_through_the_stamp():
    make = (REPO / "Makefile").read_text()
    book = make.split("\nbook:", 1)[1].split("\n\n", 1)[0]
    assert "verify_stamp.py" in make and "ensure --" in book
    assert book.index("ensure --") < book.index("jupyter-book build")
    assert "run -- $(BIN)/python -m pytest $(NBVAL_FLAGS) $(NBVAL_NOTEBOOKS)" in make
    assert "-p tests.nbval_strict" in make
    config = (REPO / "_config.yml").read_text()
    assert 'execute_notebooks: "off"' in config


def test_nbval_verifies_every_notebook_once_the_longest_first():
    """NBVAL_NOTEBOOKS, the list nbval and test-portable run: every book/*.ipynb exactly once,
    NBVAL_FIRST first and in its own order (the longest notebook starts on a worker at once)."""
    import subprocess

    def var(name):
        out = subprocess.run(["make", "-s", "--no-print-directory", "--eval", f"print-var: ; @echo $({name})",
                              "print-var"], cwd=REPO, capture_output=True, text=True, check=True)
        return out.stdout.split()

    first, listed = var("NBVAL_FIRST"), var("NBVAL_NOTEBOOKS")
    assert sorted(listed) == sorted(str(p.relative_to(REPO)) for p in (REPO / "book").glob("*.ipynb"))
    assert listed[:len(first)] == first and first[0] == "book/09_maps.ipynb"


# ---------------------------------------------------------------------------
# tests/nbval_strict.py

strict = _load("nbval_strict_for_tests", REPO / "tests" / "nbval_strict.py")


def test_glue_names_in_order():
    outs = [{"output_type": "stream", "text": "x"},
            {"output_type": "display_data", "metadata": {"scrapbook": {"name": "b", "mime_prefix": ""}}},
            {"output_type": "display_data", "metadata": {"scrapbook": {"name": "a", "mime_prefix": ""}}},
            {"output_type": "display_data", "metadata": {}}]
    assert strict.glue_names(outs) == ["b", "a"]


@pytest.mark.parametrize("cell, options, bad", [
    ({"execution_count": 3, "source": "x = 1"}, {"check": True}, None),
    ({"execution_count": None, "source": "  \n"}, {"check": True}, None),
    ({"execution_count": None, "source": "x = 1"}, {"check": True}, "unexecuted"),
    ({"execution_count": 3, "source": "x = 1"}, {"check": False}, "NBVAL_IGNORE_OUTPUT"),
    ({"execution_count": 3, "source": "x = 1"}, {"check": True, "skip": True}, "NBVAL_SKIP"),
])
def test_cells_nbval_would_not_check_are_refused(cell, options, bad):
    why = strict.unverifiable(cell, options)
    assert (why is None) if bad is None else (bad in why)


def test_chattering_figures_are_compared_byte_for_byte_only_where_their_notebook_was_executed(tmp_path, monkeypatch):
    from ssmc import memo

    monkeypatch.delenv("SSMC_NBVAL_PORTABLE", raising=False)
    here, other = tmp_path / "here.json", tmp_path / "other.json"
    here.write_text(json.dumps({"notebooks": {"06_example2.ipynb": memo.fingerprint()}}))
    other.write_text(json.dumps({"notebooks": {"06_example2.ipynb": "0" * 16}}))
    assert strict.executed_here("06_example2.ipynb", here)
    assert not strict.executed_here("06_example2.ipynb", other)            # another CPU or libm
    assert not strict.executed_here("07_example3.ipynb", here)             # not recorded
    assert not strict.executed_here("06_example2.ipynb", tmp_path / "missing.json")
    (tmp_path / "cut.json").write_text('{"notebooks": {"06_ex')
    assert not strict.executed_here("06_example2.ipynb", tmp_path / "cut.json")
    # the committed record names every notebook; under make test-portable the exclusions always apply
    record = json.loads((REPO / "book" / "executed_on.json").read_text())
    assert sorted(record["notebooks"]) == sorted(p.name for p in (REPO / "book").glob("*.ipynb"))
    assert set(record["notebooks"].values()) <= set(record["environments"])
    monkeypatch.setenv("SSMC_NBVAL_PORTABLE", "1")
    assert all(strict.image_exclusions_apply(name) for name in record["notebooks"])


def _png(array):
    import base64
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(array.astype("uint8"), "RGBA").save(buf, format="PNG")
    return base64.b64encode(buf.getvalue()).decode()


def test_figures_compared_to_the_eye_on_another_machine():
    """Away from the executing machine, a figure passes when at most 0.2 % of its pixels differ by
    more than 16 levels (a line's antialiasing moved by a level passes); another curve, a shifted
    band of 1 % of the pixels or another size fails, and nbval then sees the fresh bytes."""
    import numpy as np

    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, size=(100, 100, 4))
    a[..., 3] = 255
    nudged = a.copy()
    nudged[10, 10:30, 0] = np.clip(nudged[10, 10:30, 0] + 3, 0, 255)    # 20 pixels, 3 levels
    spot = a.copy()
    spot[50, 50, :3] = 255 - spot[50, 50, :3]                            # 1 pixel (0.01 %) far off
    band = a.copy()
    band[:, 40, :3] = 255 - band[:, 40, :3]                               # 100 pixels (1 %) far off
    assert strict.same_to_the_eye(_png(a), _png(nudged)) and strict.same_to_the_eye(_png(a), _png(spot))
    assert not strict.same_to_the_eye(_png(a), _png(band))
    assert not strict.same_to_the_eye(_png(a), _png(a[:90]))
    key = "application/papermill.record/image/png"
    ref = [{"output_type": "display_data", "data": {key: _png(a), "text/plain": "<Figure>"}}]
    ok = [{"output_type": "display_data", "data": {key: _png(nudged), "text/plain": "<Figure>"}}]
    bad = [{"output_type": "display_data", "data": {key: _png(band), "text/plain": "<Figure>"}}]
    assert strict.eye_matched(ok, ref)[0]["data"][key] == ref[0]["data"][key]
    assert strict.eye_matched(bad, ref)[0]["data"][key] == bad[0]["data"][key]
    assert ok[0]["data"][key] == _png(nudged)                                 # the fresh output is not changed
