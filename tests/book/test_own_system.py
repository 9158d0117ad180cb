"""The own-system chapter (book/11_own_system.ipynb): a double integrator that must go round a box
obstacle, built through the public API.

The tests run *the code the chapter shows*: the cell tagged ``user-program`` (the user's complete
program, the one cell exempt from the 15-line rule) is read from the notebook and executed, so the chapter and its pins cannot drift apart.
"""
from __future__ import annotations

import contextlib
import io
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.simulation import simulate
from ssmc import continuous, manifold_checks, nominal_law
from ssmc.book import robustness_studies

#: Every test here builds or reads a study at the chapter's size, or starts processes.
pytestmark = pytest.mark.slow

NOTEBOOK = Path(__file__).resolve().parents[2] / "book" / "11_own_system.ipynb"


def user_code():
    nb = json.loads(NOTEBOOK.read_text())
    cells = [c for c in nb["cells"] if "user-program" in c.get("metadata", {}).get("tags", [])]
    assert len(cells) == 1, "the chapter must have exactly one cell tagged user-program"
    return "".join(cells[0]["source"])


@pytest.fixture(scope="module")
def own():
    ns = {}
    out = io.StringIO()
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # the chapter's code must not warn (strict build)
        with contextlib.redirect_stdout(out):
            exec(compile(user_code(), str(NOTEBOOK) + "::user-program", "exec"), ns)
    ns["printed"] = out.getvalue()
    return ns


def test_the_user_program_imports_ssmc_in_one_line():
    lines = [line.strip() for line in user_code().splitlines() if line.strip().startswith(("import ssmc", "from ssmc"))]
    assert lines == ["import ssmc"]


def test_user_code_fits_on_one_screen():
    assert len(user_code().splitlines()) <= 50
    assert max(len(line) for line in user_code().splitlines()) <= 78


def test_robust_run_is_safe_and_converges(own):
    s = own["runs"]["robust"].summary
    assert not s.entered_unsafe and s.status == "horizon reached"
    assert s.min_barrier_margin == pytest.approx(0.5269, abs=2e-3)
    assert s.reach_time == 0.0                   # P.2 holds: sigma starts on phi and stays in the band
    assert s.entered_F_time is None              # F = X: the reaching path goes round X
    assert s.final_norm < 1e-3
    assert s.max_W0_rise_after_tf < 1e-6         # Theorem 1: W0 decreases from t_f on
    assert float(own["design"].beta[0]) == pytest.approx(7.5)
    assert own["design"].tf == pytest.approx(np.pi)


def test_plain_smc_crosses_D(own):
    s = own["runs"]["smc"].summary
    assert s.entered_unsafe
    assert s.first_unsafe_time == pytest.approx(0.119, abs=5e-3)
    assert s.min_barrier_margin < -0.5
    assert s.final_norm < 1e-3                   # it does converge, through D


def test_nominal_run_crosses_D_between_steps_and_does_not_reject_delta(own):
    # the nominal law is unbounded where its run meets {b = 0} with a > 0; there one Euler step at
    # dt = 1e-4 jumps across D with no step inside it (the polygon enters D between two steps),
    # while at dt = 5e-5 a step lands in D: both runs enter D, not the same way
    s = own["runs"]["nominal"].summary
    half = own["half"]["nominal"].summary          # the user program's run at dt = 5e-5
    assert own["half"]["nominal"].t[1] == pytest.approx(2 * 5e-5)   # recorded every second step
    assert s.entered_unsafe and s.entered_between_steps
    assert half.entered_unsafe and not half.entered_between_steps
    assert min(s.min_barrier_margin, half.min_barrier_margin) < 0.1
    assert s.final_norm > 0.05
    fields = nominal_law.nominal_fields(own["problem"], own["runs"]["nominal"].x)
    b = fields["b"][:, 0]
    i = int(np.flatnonzero(np.sign(b[1:]) * np.sign(b[:-1]) < 0)[0]) + 1    # where it first meets {b = 0}
    assert fields["a"][i] > 0                                # item 4 fails there: u_nom is unbounded
    assert own["runs"]["nominal"].t[i] == pytest.approx(0.0666, abs=5e-4)


def test_verdicts_hold_at_half_the_step(own):
    m, x0, q, H = own["manifold"], own["x0"], own["q"], own["horizon"]
    rob = simulate(m, RobustController(own["design"].phi, q), x0, H, dt=5e-5, record_every=2).summary
    smc = simulate(m, UnitSMC(q), x0, H, dt=5e-5, record_every=2).summary
    assert not rob.entered_unsafe and rob.min_barrier_margin == pytest.approx(0.5269, abs=2e-3)
    assert smc.entered_unsafe and smc.first_unsafe_time == pytest.approx(0.119, abs=5e-3)


def test_the_checks_the_chapter_shows(own):
    energy, manifold, plant = own["energy"], own["manifold"], own["plant"]
    assert all(item["holds"] for item in own["cbf"].check_conditions(plant).values())
    # item 4 the paper's way, along the nominal solution from x0: it fails (the run meets b = 0 with a > 0)
    a1 = energy.assumption1(trajectory=own["runs"]["nominal"].x)
    assert all(a1[k]["holds"] for k in "123") and not a1["4"]["holds"]
    assert a1["4"]["max_W0dot_along_trajectory"] > 0 and a1["4"]["crossings_of_b_zero"] > 0
    assert not a1["4"]["holds_everywhere"]
    # the extra reading along the robust run holds
    along_robust = energy.item4_along(own["runs"]["robust"].x[::10])
    assert along_robust["holds"] and along_robust["max_W0dot_along_trajectory"] <= 0
    con = manifold_checks.connectivity(manifold)
    assert con["connected"] and con["components"] == 1
    sing = manifold_checks.g0_singularity(manifold)
    assert sing["holds"] and sing["min_abs_det"] == pytest.approx(2 * np.sqrt(3), rel=1e-9)
    k = energy.constants()
    assert float(energy.lam) == pytest.approx(1.25 * k.lam_bound)
    assert float(energy.kappa) == pytest.approx(-k.c1 * k.c4)


def test_what_the_package_reports_for_bad_choices(own):
    ns = own
    weak = ns["ssmc"].EnergyFunction(ns["plant"], ns["V"], ns["cbf"], lam=0.5 * ns["energy"].constants().lam_bound)
    assert not weak.assumption1()["3"]["holds"]
    with pytest.raises(ValueError, match="does not meet dX"):
        ns["ssmc"].SafeManifold(ns["energy"], F="eta")
    with pytest.raises(ValueError, match="inside the unsafe set D"):
        simulate(ns["manifold"], RobustController(ns["design"].phi, ns["q"]), (3.0, 0.2), ns["horizon"])


@pytest.mark.parametrize("kind", ["robust", "smc", "nominal"])
def test_rhs_euler_steps_equal_simulate(own, kind):
    m, x0, q = own["manifold"], own["x0"], own["q"]
    ctrl = {"robust": RobustController(own["design"].phi, q), "smc": UnitSMC(q), "nominal": NominalController()}[kind]
    dt = 1e-4
    tr = simulate(m, ctrl, x0, 3 * dt, dt=dt)
    rhs = continuous.closed_loop_rhs(m, ctrl)
    x = np.asarray(x0, dtype=float)
    for k in range(3):
        x = x + dt * rhs(k * dt, x)
        assert np.allclose(x, tr.x[k + 1], rtol=0, atol=1e-12)


# ============================================================================= the chapter's tables and phrases
def test_own_constants(own):
    P, energy = own["P"], own["energy"]
    assert P[0, 0] == pytest.approx(np.sqrt(3)) and P[0, 1] == pytest.approx(1.0)   # LQR, Q = I, R = 1
    assert P[1, 1] / P[0, 1] == pytest.approx(np.sqrt(3))                          # the LQR line
    assert float(energy.kappa) == pytest.approx(-3.49019, rel=1e-5)
    text = robustness_studies.own_constants_table(energy).data
    assert len(text.splitlines()) == 2 + 6 and "| 17 | (4, -1) |" in text    # c3 at a vertex of X


def test_own_evidence(own):
    a1 = own["energy"].assumption1(trajectory=own["runs"]["nominal"].x)
    item4 = a1["4"]
    assert item4["max_a_on_b_zero"] > 0                                   # item 4 fails on {b = 0}
    assert own["energy"].region.contains(np.array([item4["counterexample"][:2]], dtype=float))[0]
    assert a1["1"]["min_W0_on_dD"] > 0 and a1["3"]["max_W0_on_dX"] < 0


def test_own_runs_table_and_phrases(own):
    runs, half = own["runs"], own["half"]
    assert float(own["design"].phi.a[0]) == pytest.approx(own["manifold"].sigma_at(own["x0"])[0] / 2)
    # the nominal verdict is stated with both steps, and how each run entered D
    phrases = robustness_studies.nominal_phrases(runs["nominal"].summary, half["nominal"].summary)
    v = phrases["own_nom_verdict"].data
    assert v.startswith("enters $\\mathcal{D}$ between two steps outside it at $dt = 10^{-4}$")
    assert "enters $\\mathcal{D}$ at $dt/2$" in v
    assert "a single Euler step" in phrases["own_nom_step"].data
    assert runs["nominal"].summary.max_abs_u > 1e5 > abs(runs["robust"].u_nom).max()
    assert half["smc"].summary.first_unsafe_time == pytest.approx(runs["smc"].summary.first_unsafe_time, abs=5e-3)
    text = robustness_studies.own_runs_table(runs, half).data
    assert all(name in text for name in robustness_studies.OWN_CONTROLLER_NAMES.values())
    assert "at $dt$ / $dt/2$" in text
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ")[1] for line in text.splitlines()[2:]}
    assert rows == {"$u_{nom} + u_{rob}$ (safe SMC)": "no / no", "SMC without $\\phi$": "yes / yes", "$u_{nom}$": "yes / yes"}
