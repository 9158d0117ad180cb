"""The digits the book prints hold under perturbations the digits study never saw.

The study (``dev/digits_study.py``) chose every printed digit from runs with seeds
``ssmc/book/digits.json["study"]["seeds"]``.  Here three of its studies are rerun with a fresh
seed, in a subprocess under the second floating-point environment (the one of
``make test-portable``), and every string they print must be the one the book prints:

* a chattering robust margin: the robust run of chapter 2 (Figure 1), sliding along ``dD``;
* a nominal verdict near ``b = 0``: the nominal run of chapter 6 from ``(2.5, 1.25)``, whose
  Euler iterates jump across ``{b = 0}``;
* a map count: the cells of chapter 9's nominal map that enter ``D``, with its sensitive cells.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SECOND_ENV = {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX", "NPY_DISABLE_CPU_FEATURES": "X86_V3"}

# Each study prints {glue key: the text the book would print for this run} as JSON.
SCRIPT = r'''
import json
import numpy as np
from ssmc import batch, examples, maps
from ssmc.book import construction, example_runs, map_studies, portable_value

out = {}
ex = examples.get("example2")

# chapter 2: the robust run of Figure 1 (chattering along dD); its margin is glued as c_margin
runs = construction.figure1_runs(ex, pole=-0.25)
study = construction.figure1_study(runs, ex.energy.cbf.unsafe)
out["c_margin"] = portable_value("c_margin", study.glued["c_margin"])

# chapter 6: the nominal run from (2.5, 1.25), its verdict in table tab_ex2_metrics (row 5: robust rows 0-2, then nominal)
nominal = example_runs.run(ex, (2.5, 1.25), "nominal")
out["tab_ex2_metrics[5].safe"] = portable_value("tab_ex2_metrics[5].safe", "yes" if nominal.summary.safe else "no")

# chapter 9: the nominal map's cells entering D, with its sensitive cells
bounds, k = [(-1.0, 5.0), (-2.0, 4.0)], 26
m = maps.safety_map(ex, "nominal", bounds, k, horizon=ex.horizon)
sens = map_studies.map_sensitivity(m, map_studies.overview_key("nominal"))
row = map_studies.count_rows({"nominal": m}, {"nominal": sens})[0]
col = batch.VERDICTS[map_studies.ENTERED_D]
out["maps_nominal_in"] = portable_value("maps_nominal_in", map_studies.count_phrase(row[col], row["sensitive"][col]))
print(json.dumps(out))
'''


def _stored_glue(notebook, key):
    """The text chapter ``notebook`` glued under ``key``, as stored in the notebook."""
    import ast

    nb = json.loads((ROOT / "book" / notebook).read_text(encoding="utf-8"))
    for cell in nb["cells"]:
        for o in cell.get("outputs", []):
            if o.get("metadata", {}).get("scrapbook", {}).get("name") == key:
                return ast.literal_eval("".join(o["data"]["application/papermill.record/text/plain"]))
    raise KeyError(key)


def _study_seeds():
    from ssmc.book import DIGITS_FILE

    return json.loads(DIGITS_FILE.read_text(encoding="utf-8"))["study"]["seeds"]


@pytest.mark.slow
def test_fresh_perturbations_in_the_second_environment_print_what_the_book_prints():
    from ssmc.book import digits_table

    fresh = 9001
    assert fresh not in _study_seeds()             # a perturbation the study never saw
    env = dict(os.environ) | SECOND_ENV | {"SSMC_PERTURB_SEED": str(fresh)}
    env.pop("SSMC_DIGITS_RECORD", None)
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, cwd=ROOT, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    printed = json.loads(proc.stdout.strip().splitlines()[-1])
    book = digits_table()
    expected = {key: book[key]["text"] for key in printed if key != "maps_nominal_in"}
    # a map count is derived from the judged cells (ssmc.book.CellCount): the book's own text
    expected["maps_nominal_in"] = _stored_glue("09_maps.ipynb", "maps_nominal_in")
    assert printed == expected
    # what these three strings are: a margin with its portable digits, and a verdict and a count
    # that are the same in every run or say that they are not
    assert printed["c_margin"][0].isdigit() or printed["c_margin"].startswith("between ")


@pytest.mark.parametrize("key", ["c_margin", "tab_ex2_metrics[5].safe", "cells_maps_nominal"])
def test_the_study_saw_each_of_these_strings_in_every_run(key):
    from ssmc.book import DIGITS_FILE, digits_table

    study = json.loads(DIGITS_FILE.read_text(encoding="utf-8"))["study"]
    # the two environments of the rule (a third, numpy's AVX2 kernels on an AVX-512 CPU, may add runs)
    assert {"default", "second"} <= set(study["environments"]) and study["seeds_per_environment"] >= 8
    # unperturbed and every seed, in both environments
    assert digits_table()[key]["runs"] >= 2 * (1 + study["seeds_per_environment"])
