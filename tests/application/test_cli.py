"""The command line: output contracts and one-line errors with status 2.

One test per command runs the real entry point, ``python -m ssmc`` in a new interpreter
(:func:`run`): ``check --json`` and ``simulate`` with its warning on stderr (``figures`` in
``tests/application/test_figures.py``, ``map`` in ``tests/application/test_cli_map.py``, refusals through a process in
``tests/application/test_faults.py``).  The others call ``ssmc.cli.main(argv)`` in this process (the
``cli_main`` fixture of ``conftest.py``): the same exit status, stdout and stderr, without a new
interpreter's imports and sympy build each time.
"""
import json
import math
import subprocess
import sys

import pytest


def run(*args, env=None):
    """``python -m ssmc ARGS`` in a new interpreter: (exit status, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "ssmc", *args], capture_output=True, text=True, env=env)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.slow
def test_check_json_contract(tmp_path):
    """A real process, with a HOME that cannot be written (matplotlib's config goes to a private
    temporary directory).  The rows come from the cache the suite shares (``ssmc.memo``;
    tests/library/test_memo.py compares it with a fresh computation); the unusable cache directory is
    tried with ``simulate`` in tests/application/test_faults.py."""
    import os

    from ssmc.codegen import cache_dir
    from ssmc.paper_row import KINDS

    blocker = tmp_path / "file"
    blocker.write_text("x")
    env = {k: v for k, v in os.environ.items() if k != "MPLCONFIGDIR"}
    env.update(SSMC_CACHE_DIR=cache_dir(), HOME=str(blocker / "home"))
    rc, out, err = run("check", "--json", env=env)
    assert rc == 0 and "Traceback" not in err, err
    notes = [ln for ln in err.splitlines() if ln.startswith("ssmc:")]
    assert all("not usable" in ln or "not writable" in ln for ln in notes) and len(notes) <= 2, err
    rows = json.loads(out, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    assert len(rows) > 50
    for r in rows:
        assert set(r) == {"id", "where", "paper", "paper_text", "computed", "agrees", "note", "kind"}
        assert isinstance(r["agrees"], bool)
        assert r["kind"] in KINDS
        assert r["paper_text"] is None or (isinstance(r["paper_text"], str) and r["paper"] is not None)
    computed = [r for r in rows if r["kind"] == "computed"]
    assert sum(not r["agrees"] for r in computed) >= 10
    assert all(r["paper"] is None and r["agrees"] for r in rows if r["kind"] == "not printed")


def test_check_table(cli_main):
    from ssmc import paper, paper_row

    rc, out, err = cli_main("check")
    assert rc == 0 and err == "", err
    rows = paper.check_rows()                  # (computed once per process: the table's own rows)
    lines = out.strip().splitlines()
    assert len(rows) >= 59 and len(lines) == 1 + len(rows) + 2      # header, one line per row, blank, counts
    assert [ln.split()[0] for ln in lines[1:1 + len(rows)]] == [r.id for r in rows]
    assert "ex2.eta" in out
    counts = paper.counts_by_kind(rows)
    assert lines[0].split()[:2] == ["id", "where"] and lines[-1].startswith(f"{len(rows)} rows: ")
    for k, c in counts.items():                # every kind with its true counts
        assert f"{k} {c['rows']} ({c['agree']} agree, {c['disagree']} disagree)" in lines[-1]
    assert counts["computed"]["disagree"] >= 10 and counts["editorial"]["rows"] and counts["not printed"]["rows"]
    # the paper's values as printed, and each row's verdict in its own words
    by_id = {ln.split()[0]: ln for ln in lines[1:1 + len(rows)]}
    assert " 487.5263 " in by_id["ex3.lambda"] and " π/2 " in by_id["ex3.tf"]
    for r in rows:
        word = paper_row.verdict(r)
        assert f"  {word if r.agrees else word.upper()}  " in by_id[r.id], r.id


def test_simulate_json_contract(cli_main):
    rc, out, err = cli_main("simulate", "example2", "--x0", "2.5", "1.25", "--controller", "robust", "--horizon", "3",
                            "--json")
    assert rc == 0, err
    d = json.loads(out)
    for key in ("entered_unsafe", "first_unsafe_time", "min_barrier_margin", "reach_time", "final_norm",
                "max_abs_u", "steps"):
        assert key in d
    assert d["entered_unsafe"] is False and d["first_unsafe_time"] is None
    assert d["steps"] == 30000
    assert d["min_barrier_margin"] > 0.1


def test_simulate_example3_smc_enters_D(cli_main):
    rc, out, err = cli_main("simulate", "example3", "--x0", "2", "2.5", repr(math.pi), "--controller", "smc",
                       "--horizon", "1", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["entered_unsafe"] is True and 0 < d["first_unsafe_time"] < 0.1 and d["min_barrier_margin"] < 0


@pytest.mark.slow
def test_simulate_paper_phi_warns_about_P2():      # a real process: its own warning filters and stderr
    rc, out, err = run("simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "1")
    assert rc == 0
    assert "warning: phi(0) = [6.0] differs from sigma(x0) = [6.5]" in err
    assert "Traceback" not in err


def test_simulate_alpha_beta_and_dt(cli_main):
    rc, out, err = cli_main("simulate", "example2", "--x0", "3.5", "1.5", "--alpha", "3.25", "--beta", "-1",
                       "--horizon", "1", "--dt", "2e-4", "--json")
    assert rc == 0, err
    assert json.loads(out)["steps"] == 5000
    assert "warning" not in err  # phi(0) = 6.5 = sigma(0)


@pytest.mark.parametrize("args,fragment", [
    (("simulate", "example2", "--x0", "2", "0"), "x0: [2.0, 0.0] lies inside the unsafe set D"),
    (("simulate", "example2", "--x0", "2"), "--x0: example2 has 2 states, got 1"),
    (("simulate", "example3", "--x0", "2", "2"), "--x0: example3 has 3 states, got 2"),
    (("simulate", "example2", "--x0", "2", "nan"), "--x0: every entry must be finite"),
    (("simulate", "example2", "--x0", "2", "inf"), "--x0: every entry must be finite"),
    (("simulate", "example2", "--x0", "3", "1", "--dt", "0"), "dt: must be > 0"),
    (("simulate", "example2", "--x0", "3", "1", "--dt=-1e-4"), "dt: must be > 0"),
    (("simulate", "example2", "--x0", "3", "1", "--horizon", "0"), "horizon: must be > 0"),
    (("simulate", "example2", "--x0", "3", "1", "--dt", "nan"), "--dt: must be finite"),
    (("simulate", "example9", "--x0", "3", "1"), "unknown example 'example9'"),
    (("simulate", "example2", "--x0", "3", "1", "--controller", "pid"), "unknown controller 'pid'"),
    (("simulate", "example3", "--x0", "2", "2.5", "3", "--alpha", "1"), "--alpha: the alpha/beta family is for example2"),
    (("simulate", "example2", "--x0", "3", "1", "--controller", "nominal", "--beta", "1", "--alpha", "1"), "robust controller only"),
    (("simulate", "example2", "--x0", "3", "1", "--alpha", "1", "--beta", "1", "--tf=-2"), "tf: must be > 0"),
    (("simulate", "example2", "--x0", "3", "1", "--dt", "-1e-4"), "dt: must be > 0, got -0.0001"),
    (("simulate", "example2", "--x0", "-inf", "1"), "--x0: every entry must be finite, got [-inf, 1.0]"),
    (("simulate", "example2", "--x0", "3", "1", "--dt", "1e-300"), "dt: 1e-300 gives 1.5e+301 steps over 15 s"),
    (("simulate", "example2", "--x0", "3.5", "1.5", "--phi-auto", "--alpha", "100"), "--phi-auto: chooses phi itself"),
    (("figures", "--out", "/etc/passwd/figs"), "--out: cannot write figures into /etc/passwd/figs (/etc/passwd is not a directory)"),
    (("bogus",), "invalid choice"),
    (("simulate", "example2", "--x0", "2", "1", "--controller", "cbf-qp", "--cbf-alpha", "0"), "--cbf-alpha: must be > 0"),
    (("simulate", "example2", "--x0", "2", "1", "--controller", "issf", "--issf-eps", "-1"), "--issf-eps: must be > 0"),
    (("simulate", "example2", "--x0", "2", "1", "--controller", "tissf", "--tissf-eps0", "nan"), "--tissf-eps0"),
    (("simulate", "example2", "--x0", "2", "1", "--controller", "issf", "--cbf-tol", "-1"), "--cbf-tol: must be >= 0"),
    (("simulate", "example2", "--x0", "2", "1", "--controller", "robust", "--cbf-alpha", "1"),
     "--cbf-alpha: options of a safety filter"),
    (("simulate", "example2", "--x0", "2", "1", "--controller", "smc", "--robust-term"),
     "--robust-term: options of a safety filter"),
    (("map", "example2", "--controller", "issf", "--grid", "4", "--issf-eps", "0"), "--issf-eps: must be > 0"),
    (("simulate", "example2", "--x0", "2", "1", "--controller", "cbf-qp", "--issf-eps", "2"),
     "--issf-eps: an option of --controller issf, not of --controller cbf-qp"),
    (("simulate", "example2", "--x0", "2", "1", "--controller", "issf", "--tissf-rate", "2"),
     "--tissf-rate: an option of --controller tissf"),
    (("check", "--certify", "--budget", "0"), "--budget: must be a positive finite number, got 0.0"),
    (("check", "--certify", "--budget", "nan"), "--budget: must be a positive finite number, got nan"),
    (("check", "--certify", "--budget", "ten"), "--budget: invalid float value"),
    (("check", "--budget", "5"), "--budget: an option of check --certify"),
    (("check", "--example", "example3"), "--example: an option of check --certify"),
    (("check", "--certify", "--example", "example9"), "example9"),
])
def test_bad_input_one_line_status_2(cli_main, args, fragment):
    rc, out, err = cli_main(*args)
    assert rc == 2, (out, err)
    assert out == ""
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("ssmc: error: "), err
    assert fragment in lines[0]


@pytest.mark.slow
def test_check_certify_example2(cli_main):
    """``check --certify`` within its budget: Example 2's table with proved rows and the closing note."""
    rc, out, err = cli_main("check", "--certify", "--budget", "40")
    assert rc == 0 and "Traceback" not in err, err
    assert "example2, certified by interval arithmetic (codac)" in out
    note = out.strip().splitlines()[-1]
    for name in ("CBF (i)", "D inside X", "c4 = min ||x||^2 on dD"):
        assert name in note.split("refuted")[0], note
    assert "refuted 1 (g0 non-singular outside F)" in note


def _strict_loads(text):
    def refuse(const):
        raise ValueError(f"not JSON: {const}")
    return json.loads(text, parse_constant=refuse)


def test_simulate_json_is_strict_and_carries_the_verdict(cli_main):
    # Euler divergence at dt = 1: the state becomes huge; JSON has no NaN/Infinity, the verdict says why
    rc, out, _ = cli_main("simulate", "example2", "--x0", "3.5", "1.5", "--dt", "1", "--horizon", "250",
                     "--controller", "smc", "--json")
    assert rc == 0
    d = _strict_loads(out)
    assert d["verdict"] == "diverged" and d["reach_time"] is None and "escaped" in d["reason"]
    rc, out, _ = cli_main("simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "3", "--json")
    assert rc == 0
    d = _strict_loads(out)
    assert d["verdict"] in ("safe and converged", "safe, not converged") and d["entered_unsafe"] is False
    assert {h["name"] for h in d["hypotheses"]} >= {"P.2", "Assumption 2"}


def test_an_overflowing_start_ends_in_one_verdict_not_a_traceback(cli_main):
    rc, out, err = cli_main("simulate", "example2", "--x0", "1e155", "1e155", "--controller", "smc", "--horizon", "1",
                            "--json")
    assert rc == 0 and "Traceback" not in err
    d = _strict_loads(out)
    assert d["verdict"] in ("diverged", "numerical failure", "safe, not converged")


@pytest.mark.slow
def test_the_cli_records_sparsely_but_its_margin_is_over_every_step(ex2, cli_main):
    import warnings

    from ssmc.control import RobustController
    from ssmc.simulation import simulate
    from ssmc.errors import SSMCWarning

    rc, out, err = cli_main("simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "4", "--json")
    assert rc == 0, err
    s = json.loads(out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        full = simulate(ex2.manifold, RobustController(ex2.default_transient((3.5, 1.5)), ex2.q, gamma=ex2.gamma),
                        (3.5, 1.5), 4.0).summary
    assert s["recorded_every"] == 200 and s["margin_sampled_every"] == 1
    assert s["min_barrier_margin"] == full.min_barrier_margin and s["steps"] == full.steps
    rc, out, err = cli_main("simulate", "example2", "--x0", "3.5", "1.5", "--horizon", "1", "--controller", "nominal",
                       "--json")
    assert rc == 0 and json.loads(out)["recorded_every"] == 1    # item 4 is read along every step


def test_a_safety_filter_from_the_command_line(cli_main):
    rc, out, err = cli_main("simulate", "example2", "--x0", "2", "1", "--controller", "robust-cbf", "--cbf-alpha", "2",
                            "--horizon", "1", "--json")
    assert rc == 0, err
    s = json.loads(out)
    f = s["safety_filter"]
    assert f["name"] == "robust-cbf" and f["parameters"]["cbf_alpha"] == 2.0 and f["active_steps"] > 0
    hyp = {h["name"]: h["holds"] for h in s["hypotheses"]}
    assert hyp["the paper's hypotheses"] == "not applicable" and hyp["relative degree one"] is True
    assert s["reach_time"] is None and s["verdict"] in ("safe, not converged", "safe and converged")
    rc, out, err = cli_main("simulate", "example2", "--x0", "2", "1", "--controller", "issf", "--horizon", "1")
    assert rc == 0, err
    assert "controller=issf" in out and "the paper's hypotheses: not applicable" in out
    assert "what it guarantees: a larger set" in out


def test_a_filter_map_records_its_filter(cli_main):
    rc, out, err = cli_main("map", "example2", "--controller", "issf", "--issf-eps", "0.5", "--grid", "3",
                            "--horizon", "0.5", "--no-progress", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["filter"] == {"name": "issf", "a_tol": 1e-9, "parameters": {"cbf_alpha": 1.0, "issf_eps": 0.5,
                                                                          "robust_term": False, "gamma": 2.0}}
    assert "filter infeasible" in d["counts"]
    rc, out, err = cli_main("map", "example2", "--controller", "robust", "--grid", "3", "--horizon", "0.5",
                            "--no-progress", "--json")
    assert rc == 0 and json.loads(out)["filter"] is None
