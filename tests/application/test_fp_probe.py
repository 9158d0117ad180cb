"""The floating-point probe in front of `make test-portable` (.ci/fp_probe.py).

The probe computes fixed numbers in two subprocesses, the current environment and the second
one (Makefile: PORTABLE_ENV), and says which differ.  Here: it finds a difference on a machine
where the second environment changes code paths (Linux, glibc, x86-64 with AVX2 and FMA), and
otherwise, or when told that both environments are the same, fails with one line saying why.
"""
from __future__ import annotations

import importlib.util
import platform
import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # its dataclass looks its module up there
    spec.loader.exec_module(mod)
    return mod


fp = _load("ci_fp_probe", REPO / ".ci" / "fp_probe.py")


@pytest.fixture(autouse=True)
def default_environment(monkeypatch):
    """The probe's baseline is the current environment: make it the default one, also when the
    suite itself runs in the second environment (`make unit-test-portable`)."""
    for name in ("GLIBC_TUNABLES", "NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES"):
        monkeypatch.delenv(name, raising=False)


def _cpu_flags():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _second_env_can_differ():
    """Linux with glibc on an x86-64 CPU with AVX2 and FMA."""
    return (platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"
            and platform.machine().lower() in ("x86_64", "amd64") and {"avx2", "fma"} <= _cpu_flags())


def _one_line(text):
    return "\n" not in text.strip()


@pytest.mark.slow
def test_the_second_environment_differs_where_it_can():
    env = fp.parse_env(fp.DEFAULT_ENV)
    res = fp.probe(env)
    assert _one_line(res.line)
    if _second_env_can_differ():
        assert res.ok, res.line
        assert res.differ, res.line
        assert set(res.differ) | set(res.same) == set(fp.PROBES)
        assert res.line.startswith(f"fp_probe: {len(res.differ)} of {len(fp.PROBES)} probes differ under "
                                   + fp.DEFAULT_ENV + ": " + ", ".join(res.differ))
    else:  # macOS, Windows, arm64, a CPU without AVX2/FMA: the one-line failure, with a reason
        assert not res.ok
        assert res.line.startswith("fp_probe: FAILED -- no probe differs between the default environment and ")
        assert "(" in res.line and "a portable run here would only repeat the default one" in res.line


def test_the_same_environment_twice_fails_in_one_line(capsys):
    res = fp.probe({}, names=["math.exp", "math.tanh", "numpy.tanh"])
    assert not res.ok and res.differ == [] and res.same == ["math.exp", "math.tanh", "numpy.tanh"]
    assert _one_line(res.line)
    assert res.line == ("fp_probe: FAILED -- no probe differs between the default environment and nothing "
                        "(the second environment sets no variable, so it is the default environment); "
                        "a portable run here would only repeat the default one")
    # The command line: exit status 1 and that one line, nothing else.
    assert fp.main(["--env", "", "--only", "math.exp"]) == 1
    out = capsys.readouterr().out
    assert _one_line(out) and out.startswith("fp_probe: FAILED -- no probe differs")


def test_the_probes_are_deterministic_in_one_environment():
    a = fp.run_child(["math.sin", "numpy.exp", "numpy.matmul"], {}, sys.executable)
    b = fp.run_child(["math.sin", "numpy.exp", "numpy.matmul"], {}, sys.executable)
    assert a["hashes"] == b["hashes"]
    assert all(re.fullmatch(r"[0-9a-f]{64}", h) for h in a["hashes"].values())


def test_numpy_refusing_the_environment_is_one_line():
    # numpy refuses both variables at once, on every platform (a baseline feature in
    # NPY_DISABLE_CPU_FEATURES is refused the same way, but baseline names are per platform).
    res = fp.probe({"NPY_DISABLE_CPU_FEATURES": "X86_V3", "NPY_ENABLE_CPU_FEATURES": "X86_V3"},
                   names=["numpy.tanh"])
    assert not res.ok and _one_line(res.line)
    assert res.line.startswith("fp_probe: FAILED -- numpy refuses to start under NPY_DISABLE_CPU_FEATURES=")
    assert "cannot be set simultaneously" in res.line


def test_a_feature_name_numpy_ignores_is_named_in_the_failure():
    res = fp.probe({"NPY_DISABLE_CPU_FEATURES": "NOT_A_CPU_FEATURE"}, names=["numpy.tanh"])
    assert not res.ok and _one_line(res.line)
    assert "numpy ignores it" in res.line and "NOT_A_CPU_FEATURE" in res.line


def test_bad_arguments_are_one_line_exit_2(capsys):
    assert fp.main(["--env", "GLIBC_TUNABLES"]) == 2
    assert capsys.readouterr().out == "fp_probe: FAILED -- not NAME=VALUE: 'GLIBC_TUNABLES'\n"
    assert fp.main(["--only", "math.cos"]) == 2
    assert capsys.readouterr().out.startswith("fp_probe: FAILED -- unknown probe(s) math.cos; known: ")


def test_parse_env():
    assert fp.parse_env(fp.DEFAULT_ENV) == {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX",
                                            "NPY_DISABLE_CPU_FEATURES": "X86_V3"}
    assert fp.parse_env("") == {} and fp.parse_env("A='x y' B=") == {"A": "x y", "B": ""}
    with pytest.raises(ValueError):
        fp.parse_env("=1")


def test_the_makefile_runs_the_probe_then_nbval_and_leaves_the_stamp_alone():
    make = (REPO / "Makefile").read_text()
    m = re.search(r"^PORTABLE_ENV \?= (.+)$", make, re.M)
    assert m and m[1].strip() == fp.DEFAULT_ENV  # one environment, named in both places
    assert "OPENBLAS_CORETYPE" not in m[1]
    recipe = make.split("\ntest-portable:", 1)[1].split("\n\n", 1)[0]
    # the probe, then nbval on an empty results cache (ssmc.memo): the outputs are computed here
    assert (recipe.index("$(FP_PROBE)") < recipe.index("rm -rf $(PORTABLE_MEMO)")
            < recipe.index("env $(PORTABLE_ENV) SSMC_NBVAL_PORTABLE=1 SSMC_MEMO_DIR=$(abspath $(PORTABLE_MEMO)) "
                           "$(BIN)/python -m pytest $(NBVAL_FLAGS) $(NBVAL_NOTEBOOKS)"))
    assert "verify_stamp" not in recipe and "VERIFY" not in recipe and "NBVAL_STAMP" not in recipe
    unit = make.split("\nunit-test-portable:", 1)[1].split("\n\n", 1)[0]
    assert "$(FP_PROBE)" in unit and "env $(PORTABLE_ENV) $(BIN)/python -m pytest $(UNIT_FLAGS)" in unit
    assert 'FP_PROBE     := $(BIN)/python .ci/fp_probe.py --env "$(PORTABLE_ENV)"' in make
    run = (REPO / ".ci" / "run").read_text()
    steps = re.findall(r'^step "([^"]+)"', run, re.M)
    assert steps[:2] == ["make test", "make test-portable"]
    assert "unit-test-portable" not in run
