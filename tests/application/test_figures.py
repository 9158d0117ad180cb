"""``python -m ssmc figures``: every figure file is written, and written deterministically.

The command runs twice, in two processes started together (so the test takes about as long as
one run), at a tenth of the simulation horizons.  Two runs must give byte-identical files in
every format: the simulations are fixed-step and random-free, and ``ssmc.plotting.save`` fixes
the metadata.  Separate processes also catch anything that depends on hash randomisation.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ssmc import figures

#: Every test here builds or reads a study at the chapter's size, or starts processes.
pytestmark = pytest.mark.slow

FORMATS = ("png", "pdf", "svg")
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-", "svg": b"<?xml"}


def _cmd(out, *extra):
    return [sys.executable, "-m", "ssmc", "figures", "--out", str(out), "--format", ",".join(FORMATS),
            "--horizon-scale", "0.1", *extra]


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("figures")
    a, b = base / "a", base / "b"
    env = dict(os.environ, PYTHONHASHSEED="random")
    procs = [subprocess.Popen(_cmd(a), stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env),
             subprocess.Popen(_cmd(b, "--no-progress"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)]
    outs = [p.communicate(timeout=300) for p in procs]
    return {"dirs": (a, b), "codes": [p.returncode for p in procs], "outs": outs}


def test_both_runs_succeed(two_runs):
    for code, (out, err) in zip(two_runs["codes"], two_runs["outs"]):
        assert code == 0, err.decode()


def test_every_file_exists(two_runs):
    for d in two_runs["dirs"]:
        names = sorted(p.name for p in Path(d).iterdir())
        assert names == sorted(f"{n}.{f}" for n in figures.NAMES for f in FORMATS)
        for p in Path(d).iterdir():
            data = p.read_bytes()
            assert data.startswith(MAGIC[p.suffix[1:]]), p.name
            assert len(data) > 5000, p.name


def test_files_are_byte_identical(two_runs):
    a, b = two_runs["dirs"]
    different = [p.name for p in sorted(Path(a).iterdir()) if p.read_bytes() != (Path(b) / p.name).read_bytes()]
    assert different == []


def test_progress_bar_on_stderr_only_when_asked(two_runs):
    """The bar goes to stderr; stdout stays empty.  Without the bar, stderr holds only the
    package's warnings (one line each, e.g. P.2 failing for the paper's phi at (3.5, 1.5))."""
    (out_a, err_a), (out_b, err_b) = two_runs["outs"]
    assert out_a == b"" and out_b == b""
    assert b"figures" in err_a and b"7/7" in err_a      # tqdm's bar, on stderr
    lines = err_b.decode().splitlines()
    assert all(line.startswith("warning: ") for line in lines), lines
    assert any("P.2 fails" in line for line in lines)
    assert len(lines) == len(set(lines))                # each warning once


BAD_ARGUMENTS = [
    (["--format", "png,tiff"], "--format"),
    (["--horizon-scale", "0"], "--horizon-scale"),
    (["--horizon-scale", "nan"], "--horizon-scale"),
]


def test_bad_arguments_exit_2_with_one_line(tmp_path):
    """Through the interpreter (``python -m ssmc``): the exit status a shell sees."""
    args, message = BAD_ARGUMENTS[0]
    cmd = [sys.executable, "-m", "ssmc", "figures", "--out", str(tmp_path / "x"), *args]
    p = subprocess.run(cmd, capture_output=True, timeout=120)
    assert p.returncode == 2
    err = p.stderr.decode().strip()
    assert len(err.splitlines()) == 1 and message in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("args, message", BAD_ARGUMENTS)
def test_bad_arguments_status_2_with_one_line_in_process(tmp_path, capsys, args, message):
    """The same refusals through ``ssmc.cli.main`` (what ``python -m ssmc`` exits with)."""
    from ssmc import cli

    try:
        rc = cli.main(["figures", "--out", str(tmp_path / "x"), *args])
    except SystemExit as exc:        # argparse's own refusals
        rc = exc.code
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    err = err.strip()
    assert len(err.splitlines()) == 1 and message in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_write_figures_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="--format"):
        figures.write_figures(tmp_path, formats=())
    with pytest.raises(ValueError, match="--horizon-scale"):
        figures.write_figures(tmp_path, horizon_scale=2.0)
