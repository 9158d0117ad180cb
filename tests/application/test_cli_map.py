"""``python -m ssmc map``: refusals are one line with status 2, the JSON is strict, the figure is drawn.

The command lives in :mod:`ssmc.cli_map`, registered on the parser of :mod:`ssmc.cli` by
``cli.build_parser``.  One test runs the real entry point, ``python -m ssmc map`` in a new
interpreter (:func:`run`); the others call ``ssmc.cli.main(["map", ...])`` in this process
(the ``cli_main`` fixture of ``conftest.py``): the same exit status, stdout and stderr.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ssmc import general_plots, maps

from figure_checks import assert_figure_legends_clear

SMALL = ["--bounds", "0.9", "3.1", "-1.1", "1.6"]


def run(*args):
    """``python -m ssmc map ARGS`` in a new interpreter: (exit status, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "ssmc", "map", *args], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def _strict_json(s):
    def refuse(const):
        raise ValueError(f"non-strict JSON constant {const}")
    return json.loads(s, parse_constant=refuse)


@pytest.mark.parametrize("args, fragment", [
    (["example2", "--controller", "smc", "--grid", "1"], "--grid: needs K >= 2"),
    (["example2", "--controller", "smc", "--grid", "x"], "argument --grid: invalid int value"),
    (["example2", "--controller", "smc", "--grid", "4", "--bounds"], "argument --bounds: expected at least one"),
    (["example2", "--controller", "smc", "--grid", "4", "--bounds", "1", "1", "0", "1"], "needs lo < hi, got 1 1"),
    (["example2", "--controller", "smc", "--grid", "4", "--bounds", "3", "1", "0", "1"], "needs lo < hi, got 3 1"),
    (["example2", "--controller", "smc", "--grid", "4", "--bounds", "0", "one", "0", "1"], "invalid float value: 'one'"),
    (["example2", "--controller", "smc", "--grid", "4", "--bounds", "0", "1"], "give 4 numbers"),
    (["example2", "--controller", "smc", "--grid", "4", "--bounds", "0", "inf", "0", "1"], "must be finite"),
    (["example2", "--controller", "smc", "--grid", "4", "--horizon", "nan"], "--horizon: must be a finite number"),
    (["example2", "--controller", "fast", "--grid", "4"], "--controller: unknown controller 'fast'"),
    (["example9", "--controller", "smc", "--grid", "4"], "example: unknown example 'example9'"),
    (["example2", "--controller", "smc", "--grid", "4", "--workers", "0"], "--workers: needs N >= 1"),
    (["example2", "--controller", "smc", "--grid", "4", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
     "not allowed with argument"),
    (["example2", "--controller", "smc", "--grid", "4", "--out", "/nonexistent-dir/map.png"], "does not exist"),
    (["example2", "--controller", "smc", "--grid", "4", "--out", "map.txt"], "name it .png, .pdf or .svg"),
    (["example2", "--controller", "smc", "--grid", "4", "--scheduler", "tcp://127.0.0.1:1"],
     "--scheduler: cannot connect to tcp://127.0.0.1:1"),
])
def test_refusals_are_one_line_with_status_2(cli_main, args, fragment):
    rc, out, err = cli_main("map", *args)
    assert rc == 2, (out, err)
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ssmc: error: "), err
    assert fragment in lines[0]
    assert "Traceback" not in err


@pytest.mark.slow
def test_json_is_strict_and_complete():      # a real process
    rc, out, err = run("example2", "--controller", "robust", "--grid", "4", "--horizon", "1", *SMALL, "--json")
    assert rc == 0, err
    d = _strict_json(out)
    assert d["example"] == "example2" and d["controller"] == "robust" and d["grid"] == 4
    assert d["backend"] == {"kind": "local", "workers": None, "scheduler": None}
    assert d["bounds"] == [[0.9, 3.1], [-1.1, 1.6]] and len(d["verdict"]) == 16
    inc = [not e for e in d["excluded"]]
    assert d["counts"]["cells"] == sum(inc)
    assert all((v == -1) != i for v, i in zip(d["verdict"], inc))
    # what JSON cannot hold is null: excluded cells, times that did not happen, levels never seen
    assert any(v is None for v in d["min_level"]) and any(v is None for v in d["first_unsafe_time"])
    assert all(v is None for v, i in zip(d["ratio"], inc) if not i)
    # progress: one line per completed chunk on stderr
    assert "ssmc: design: chunk 5/5 done" in err and "ssmc: map: chunk 2/2 done" in err


@pytest.mark.slow
def test_cli_on_local_workers_gives_the_local_map(cli_main, tmp_path):
    args = ["map", "example2", "--controller", "smc", "--grid", "5", "--horizon", "1", *SMALL, "--json"]
    rc, out, err = cli_main(*args)
    assert rc == 0, err
    out_png = tmp_path / "map.png"
    rc2, out2, err2 = cli_main(*args, "--workers", "2", "--out", str(out_png))
    assert rc2 == 0, err2
    local, dist = _strict_json(out), _strict_json(out2)
    assert dist["backend"]["kind"] == "dask" and dist["backend"]["workers"] == 2
    local.pop("backend"), dist.pop("backend")
    assert local == dist
    assert "ssmc: map: chunk 1/" in err2 and "Traceback" not in err2
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_text_output_names_the_counts(cli_main):
    rc, out, err = cli_main("map", "example2", "--controller", "nominal", "--grid", "3", "--horizon", "0.5", *SMALL,
                       "--no-progress")
    assert rc == 0, err
    assert err == ""
    assert out.startswith("example2  controller=nominal  grid 3 x 3 over [0.9, 3.1] x [-1.1, 1.6]")
    for name in ("safe and converged", "entered D", "changes at dt/2"):
        assert name in out


@pytest.mark.parametrize("name, k", [("example2", 5), ("example3", 3)])
def test_plot_map_any_n(name, k):
    import warnings

    from ssmc import examples
    from ssmc.errors import SSMCWarning

    ex = examples.get(name)
    b = ex.manifold.region.bounds_float()
    bounds = [(lo - 0.5, hi + 0.5) for lo, hi in b]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        smap = maps.safety_map(ex, "smc", bounds, k, horizon=0.2)
    fig = general_plots.plot_map(ex.manifold, smap)
    assert_figure_legends_clear(fig)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    present = set(smap.verdict[~smap.excluded].tolist())
    shown = {c for c, lab in enumerate(general_plots.VERDICT_LABELS) if lab in labels}
    # n = 2: every verdict is a cell; n = 3: a cell of the plane shows its line's most frequent one
    assert shown == present if ex.system.n == 2 else (shown <= present and shown)
    mesh = next(c for c in fig.axes[0].collections if c.get_gid() == "verdicts")
    assert np.ma.count(mesh.get_array()) <= k * k
