"""The status page's facts come from the repository's files, and a bad file is refused."""
import pytest

from ssmc.book import status
from ssmc.errors import SSMCError


def test_every_pin_is_exact_and_installed():
    pins = status.pinned_packages()
    names = {n.lower() for n, _, _ in pins}
    assert {"numpy", "numba", "jupyter-book", "nbval", "dask"} <= names
    table, differ = status.pins_table(pins)
    assert differ == []                                     # the environment is the pinned one
    assert table.count("\n") == 2 + (len(pins) + 1) // 2 - 1  # header, rule, two pins per row


def test_a_loose_requirement_is_refused(tmp_path):
    req = tmp_path / "requirements.txt"
    req.write_text("# comment\nnumpy==2.4.6\nscipy>=1.0\n-e .\n")
    with pytest.raises(SSMCError, match=r"requirements.txt:3: 'scipy>=1.0' is not an exact pin"):
        status.pinned_packages(req)


def test_a_differing_version_is_listed(tmp_path):
    req = tmp_path / "requirements.txt"
    req.write_text("numpy==0.0.1\nno-such-package-ssmc==1.0\n")
    _, differ = status.pins_table(status.pinned_packages(req))
    assert differ[0].startswith("numpy (pinned 0.0.1, installed ")
    assert differ[1] == "no-such-package-ssmc (pinned 1.0, installed none)"


def test_key_versions_need_the_key_packages(tmp_path):
    assert status.key_versions().startswith("numpy ")
    with pytest.raises(SSMCError, match="pins none of"):
        status.key_versions([("numpy", "2.4.6", "2.4.6")])


def test_nbval_flags_are_the_makefiles(tmp_path):
    flags = status.nbval_flags()
    assert flags.startswith("--nbval --nbval-current-env") and "nbval_sanitize.cfg" in flags
    mk = tmp_path / "Makefile"
    mk.write_text("X = 1\n")
    with pytest.raises(SSMCError, match="no NBVAL_FLAGS"):
        status.nbval_flags(mk)


def test_python_floor_is_the_strictest_pin_and_pyproject_keeps_it(tmp_path):
    floor, who, own = status.python_floor()
    assert tuple(map(int, floor.split("."))) >= (3, 11) and who
    assert own == f">={floor}"                     # pyproject promises exactly what the pins need
    loose = tmp_path / "pyproject.toml"
    loose.write_text('[project]\nrequires-python = ">=3.10"\n')
    with pytest.raises(SSMCError, match=r"promises less than the pins need \(>=" + floor.replace(".", r"\.")):
        status.python_floor(pyproject=loose)


def test_the_digits_study_is_described_by_exact_counts(tmp_path):
    """The status page's counts of the digits study are counts of the file, glued as they are
    (ssmc.book.Exact): the study that writes the file cannot make them 'sensitive'."""
    import json

    from ssmc.book import Exact

    doc = {"study": {"environments": {"default": {}, "second": {"X": "1"}}, "seeds_per_environment": 2,
                     "per_notebook": {"a.ipynb": {"default": [1, 2, 3, 4], "second": [1, 2, 3, 4]},
                                      "b.ipynb": {"default": [1, 2, 3, 4, 5, 6], "second": [1, 2, 3, 4, 5, 6]}}},
           "keys": {"x": {"kind": "float", "text": "between 0.1 and 0.2"}, "y": {"kind": "int", "text": "about 3"},
                    "v": {"kind": "text", "text": "sensitive: both safe and unsafe occur under 1e-12 perturbations"},
                    "m": {"kind": "cells", "sensitive": [1, 5, 7]}, "z": {"kind": "float", "text": "2.5"}}}
    path = tmp_path / "digits.json"
    path.write_text(json.dumps(doc))
    got = status.digits_study(path)
    assert all(isinstance(v, Exact) for v in got.values())
    assert {k: v.value for k, v in got.items() if k != "dg_envs"} == {
        "dg_keys": "5", "dg_numbers": "3", "dg_ranges": "1", "dg_about": "1", "dg_sensitive": "1", "dg_cells": "3",
        "dg_seeds": "4 to 6"}
    assert got["dg_envs"].value.data == "default and second (`X=1`)"
    # an environment that only some notebooks ran in is named with them
    doc["study"]["environments"]["third"] = {"Y": "2"}
    doc["study"]["per_notebook"]["b.ipynb"]["third"] = [7, 8, 9, 10]
    path.write_text(json.dumps(doc))
    got = status.digits_study(path)
    assert got["dg_envs"].value.data == "default and second (`X=1`), and for `b.ipynb` also third (`Y=2`)"
    assert got["dg_seeds"].value == "4 to 6"


def test_exact_glues_only_text():
    from ssmc.book import Exact

    with pytest.raises(SSMCError, match="Exact: expected a string"):
        Exact(3.5)
