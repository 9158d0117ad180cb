"""The status page's facts come from the repository's files, and a bad file is refused."""
import pytest

from ssmc.book import status
from ssmc.systems import SSMCError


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
