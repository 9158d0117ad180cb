"""ssmc.book.robustness_studies: the closed-loop vector field against the generated Euler loop, the rebuilt
examples, and the numerical claims of the robustness chapter (chattering proportional to dt,
step-independent robust verdicts, what a boundary layer buys and costs, uncertainty beyond the
declared bounds)."""
from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from ssmc.control import NominalController, RobustController, UnitSMC
from ssmc.simulation import simulate
from ssmc.systems import t
from ssmc.errors import SSMCWarning
from ssmc import continuous, filippov, nominal_law, sliding
from ssmc.book import captured, robustness_studies

from figure_checks import assert_axes_legends_clear, draw

EX2_X0S = [(3.5, 1.5), (2.0, 1.0), (2.5, 1.25)]
EX3_X0 = (2.0, 2.5, math.pi)


def _steps(manifold, ctrl, x0, dt, steps=2, disturbance=True):
    """``steps`` Euler steps of simulate() (every step recorded)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        tr = simulate(manifold, ctrl, x0, steps * dt, dt=dt, disturbance=disturbance)
    assert len(tr.t) == steps + 1
    return tr


def _robust_run(ex, x0, dt=1e-4, layer=0.0, record_every=None, horizon=None):
    """Chapter 10's robust run: the example's phi for x0, recorded every 1e-4 s, and its metrics."""
    ctrl = ex.controller("robust", x0=x0, boundary_layer=layer)
    tr, _ = captured(simulate, ex.manifold, ctrl, x0, horizon or ex.horizon, dt,
                     record_every=record_every or max(1, round(1e-4 / dt)), step_check=False)
    return robustness_studies.sliding_metrics(ex.manifold, tr) | {"trajectory": tr}


def _uncertainty(ex, cases, x0s, dt=1e-4, horizon=None):
    """Chapter 10's uncertainty study: ``{case label: [robust run per x0]}``."""
    built = [(case.label, case.build(ex)) for case in cases]
    return {label: [_robust_run(exc, x0, dt, horizon=horizon) for x0 in x0s] for label, exc in built}


def _variable_step(ex, solvers, budget, x0=(2.0, 1.0), horizon=0.5):
    """Chapter 10's variable-step study: the solvers' runs and Euler at 1e-4 and 1e-5 s."""
    ctrl = ex.controller("robust", x0=x0)
    ref = sliding.sliding_reference(ex.manifold, ctrl.phi, x0, horizon)
    runs = [continuous.variable_step_run(ex.manifold, ctrl, x0, horizon, m, rtol=r, budget=budget, reference=ref)
            for m, r in solvers]
    euler = []
    for dt in (1e-4, 1e-5):
        tr, _ = captured(simulate, ex.manifold, ctrl, x0, horizon, dt, step_check=False)
        euler.append({"dt": dt, "nfev": tr.summary.steps, "t_end": float(tr.t[-1]), "safe": tr.summary.safe,
                      "state_err": sliding.state_error(tr, ref)})
    return {"reference": ref, "runs": runs, "euler": euler}


def _layer_ratio(ex, tr, bl):
    """``dt k ||g0||^2 / b_l`` along ``tr``: one Euler step of the linear feedback inside the layer
    is stable only where it is below 2."""
    g0 = ex.manifold.numeric("g0")(tr.x).reshape(len(tr.t), -1)
    return tr.summary.dt * tr.gain * np.sum(g0 ** 2, axis=1) / bl


def _first_b_crossing(ex, tr):
    """The first sample where ``b = grad W0 . g`` changes sign along ``tr``: ``(t, a)`` there."""
    fields = nominal_law.nominal_fields(ex, tr.x)
    b = fields["b"][:, 0]
    i = int(np.flatnonzero(np.sign(b[1:]) * np.sign(b[:-1]) < 0)[0]) + 1
    return float(tr.t[i]), float(fields["a"][i])


def _controllers(ex, x0):
    return [RobustController(ex.default_transient(x0), ex.q, gamma=ex.gamma),
            RobustController(ex.default_transient(x0), ex.q, gamma=ex.gamma, boundary_layer=0.05),
            NominalController(gamma=ex.gamma), UnitSMC(ex.q, gamma=ex.gamma)]


# ============================================================================= the vector field
@pytest.mark.slow
@pytest.mark.parametrize("x0", EX2_X0S + [(1.5, -0.8), (0.3, -0.4)])
@pytest.mark.parametrize("disturbance", [True, False])
def test_rhs_euler_step_equals_simulate_example2(ex2, x0, disturbance):
    dt = 1e-4
    for ctrl in _controllers(ex2, x0):
        tr = _steps(ex2.manifold, ctrl, x0, dt, disturbance=disturbance)
        rhs = continuous.closed_loop_rhs(ex2.manifold, ctrl, disturbance=disturbance)
        ev = rhs.evaluate(0.0, x0)
        x1 = np.asarray(x0) + dt * rhs(0.0, x0)
        assert np.array_equal(x1, tr.x[1]), (type(ctrl).__name__, x1 - tr.x[1])   # bit for bit
        assert np.allclose(ev["u"], tr.u[0], rtol=1e-12, atol=1e-12)
        assert np.allclose(ev["u_nom"], tr.u_nom[0], rtol=1e-12, atol=1e-12)
        assert ev["gain"] == pytest.approx(tr.gain[0], rel=1e-12, abs=1e-12)
        # the second step too (t > 0: phi, phi' and delta(t) enter)
        x2 = x1 + dt * rhs(dt, x1)
        assert np.allclose(x2, tr.x[2], rtol=0, atol=1e-12)


def test_rhs_euler_step_equals_simulate_example3(ex3):
    """Two inputs, Delta_g != 0 (the m = 2 branch of the loop)."""
    dt = 1e-4
    for ctrl in _controllers(ex3, EX3_X0):
        tr = _steps(ex3.manifold, ctrl, EX3_X0, dt)
        rhs = continuous.closed_loop_rhs(ex3.manifold, ctrl)
        x = np.asarray(EX3_X0)
        for k in range(2):
            x = x + dt * rhs(k * dt, x)
            assert np.array_equal(x, tr.x[k + 1])   # bit for bit
        assert rhs.nfev == 2


def test_rhs_counts_and_validates(ex2):
    rhs = continuous.closed_loop_rhs(ex2.manifold, NominalController())
    for _ in range(3):
        rhs(0.0, (3.5, 1.5))
    assert rhs.nfev == 3
    with pytest.raises(ValueError, match="controller"):
        continuous.closed_loop_rhs(ex2.manifold, object())
    with pytest.raises(ValueError, match="manifold"):
        continuous.closed_loop_rhs(ex2.energy, NominalController())


# ============================================================================= rebuilt examples
def test_rebuild_keeps_the_construction(ex2):
    mod = robustness_studies.Case("A = 8", delta=robustness_studies.sine_disturbance(8), rho=12).build(ex2)
    assert mod.energy.lam == ex2.energy.lam and mod.energy.kappa == ex2.energy.kappa
    assert mod.manifold.F_kind == ex2.manifold.F_kind and mod.manifold.eta == ex2.manifold.eta
    assert mod.manifold.sigma_from == ex2.manifold.sigma_from
    assert float(mod.system.rho) == 12 and sp.simplify(mod.system.delta[0] + 8 * sp.sin(10 * t)) == 0
    assert ex2.system.delta[0] == -5 * sp.sin(10 * t)          # the original is untouched
    assert mod.q == ex2.q and mod.initial_conditions == ex2.initial_conditions


def test_rebuild_with_the_same_uncertainty_reproduces_the_run(ex2, sim):
    same = robustness_studies.Case("A = 5", delta=robustness_studies.sine_disturbance(5)).build(ex2)
    row = _robust_run(same, (2.0, 1.0), record_every=1)
    ref = sim("example2", "robust", (2.0, 1.0))
    assert np.array_equal(row["trajectory"].x, ref.x)
    assert robustness_studies.Case("unchanged").build(ex2) is ex2


# ============================================================================= the Euler step
@pytest.fixture(scope="module")
def step_rows(ex2):
    x0 = (2.0, 1.0)
    ref = {x0: sliding.sliding_reference(ex2.manifold, ex2.default_transient(x0), x0, 3.0)}
    rows = []
    for dt in [1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5]:
        row = _robust_run(ex2, x0, dt, horizon=3.0)
        rows.append(row | {"state_err": sliding.state_error(row.pop("trajectory"), ref[x0])})
    return rows


def test_chattering_decreases_with_dt(step_rows):
    for key in ("err_max", "err_rms", "state_err"):
        vals = [r[key] for r in step_rows]            # dts in decreasing order
        assert all(b < a for a, b in zip(vals, vals[1:])), (key, vals)


def test_chattering_is_first_order_in_dt(step_rows):
    small = [r for r in step_rows if r["dt"] <= 1e-4]
    for key in ("err_max", "err_rms", "state_err"):
        slope = np.polyfit(np.log([r["dt"] for r in small]), np.log([r[key] for r in small]), 1)[0]
        assert 0.85 < slope < 1.15, (key, slope)
    at = {r["dt"]: r for r in step_rows}
    assert at[1e-4]["err_rms"] == pytest.approx(2.107e-3, rel=0.02)     # 3 s from (2, 1)


@pytest.mark.parametrize("x0", EX2_X0S)
def test_robust_verdicts_agree_at_dt_and_half(sim, x0):
    a, b = (sim("example2", "robust", x0, dt=dt).summary for dt in (1e-4, 5e-5))
    assert a.safe and b.safe
    assert abs(a.min_barrier_margin - b.min_barrier_margin) < 2e-3
    assert a.final_norm < 1e-2 and b.final_norm < 1e-2


def test_sliding_reference_needs_P2(ex2):
    with pytest.raises(ValueError, match="P.2"):
        sliding.sliding_reference(ex2.manifold, ex2.default_transient((3.5, 1.5)), (3.5, 1.5), 1.0)


def test_sliding_reference_stays_on_phi(ex2):
    x0 = (2.5, 1.25)
    phi = ex2.default_transient(x0)
    ref = sliding.sliding_reference(ex2.manifold, phi, x0, 5.0)
    ts = np.linspace(0, 5.0, 101)
    sig = ex2.manifold.numeric("sigma")(ref(ts)).reshape(len(ts), -1)[:, 0]
    assert np.max(np.abs(sig - phi(ts)[:, 0])) < 1e-7


# ============================================================================= boundary layer
@pytest.fixture(scope="module")
def bl_study(ex2):
    return {b: [_robust_run(ex2, (2.0, 1.0), layer=b, record_every=1)] for b in [0.0, 0.01, 0.1, 1.0]}


def test_boundary_layer_trades_switching_for_tracking(ex2, bl_study):
    rows = bl_study
    plain, thin, thick = (rows[b][0] for b in (0.0, 0.1, 1.0))
    assert plain["safe"] and thin["safe"] and thick["safe"]
    # switching: far fewer control jumps where g0 is small (outside X), smaller largest jump
    assert thin["u_tv_outside_X"] < plain["u_tv_outside_X"] / 100
    assert thin["du_max"] < plain["du_max"]
    # tracking and convergence cost grow with the layer
    assert plain["err_rms"] < thin["err_rms"] < thick["err_rms"]
    assert plain["final_norm"] < thin["final_norm"] < thick["final_norm"]
    # where the sliding motion runs along the steep part of S_sf the layer is too thin for the step
    ratio = _layer_ratio(ex2, thin["trajectory"], 0.1)
    inX = ex2.energy.region.contains(thin["trajectory"].x)
    assert ratio[~inX].max() < 2 < ratio.max()


# ============================================================================= beyond the bounds
@pytest.mark.slow
def test_disturbance_beyond_rho_loses_the_sliding_mode(ex2, sim):
    x0 = (2.0, 1.0)
    out = _uncertainty(ex2, [robustness_studies.Case("A = 8", delta=robustness_studies.sine_disturbance(8)),
                             robustness_studies.Case("A = 12, declared", delta=robustness_studies.sine_disturbance(12),
                                                     rho=12)], [x0])
    beyond, declared = out["A = 8"][0], out["A = 12, declared"][0]
    paper = sim("example2", "robust", x0).summary
    assert beyond["frac_out"] > 0.9 * (1 - 2 / math.pi * math.asin(5.5 / 8))   # the time |8 sin 10t| > rho + q
    assert beyond["final_norm"] > 10 * paper.final_norm
    assert declared["frac_out"] == 0.0 and declared["safe"]
    assert declared["final_norm"] < 2 * paper.final_norm


def test_undeclared_loss_of_authority_is_unsafe(ex2):
    x0 = (2.0, 1.0)
    loss = [[-sp.Rational(9, 10)]]
    out = _uncertainty(ex2, [robustness_studies.Case("undeclared", Delta_g=loss),
                             robustness_studies.Case("declared", Delta_g=loss, eps=0.9, mu=-0.9)], [x0])
    assert not out["undeclared"][0]["safe"]
    assert out["declared"][0]["safe"] and out["declared"][0]["frac_out"] == 0.0


# ============================================================================= variable-step solvers
def test_variable_step_budget_and_rows(ex2):
    x0 = (2.0, 1.0)
    ctrl = ex2.controller("robust", x0=x0)
    ref = sliding.sliding_reference(ex2.manifold, ctrl.phi, x0, 0.05)
    run = continuous.variable_step_run(ex2.manifold, ctrl, x0, 0.05, "RK45", rtol=1e-6, budget=3000, reference=ref)
    assert run["status"] == "budget" and run["nfev"] >= 3000 and run["t_end"] < 0.05
    assert np.all(np.diff(run["nfev_cum"]) > 0) and run["state_err"] < 1e-3
    with pytest.raises(ValueError, match="method"):
        continuous.variable_step_run(ex2.manifold, ctrl, x0, 0.05, "Euler")


def test_first_sign_change_of_b(ex2, sim):
    tr = sim("example2", "nominal", (2.0, 1.0))
    t_b0, a = _first_b_crossing(ex2, tr)
    assert a > 0 and t_b0 < 1.0


# ============================================================================= chapter 10's tables
def _fake_rows(**kw):
    """Two rows of sliding_metrics' shape (the keys worst_case reads), ``kw`` added to both."""
    base = {"safe": True, "min_margin": 0.2, "err_max": 0.1, "err_rms": 0.01, "frac_out": 0.0,
            "final_norm": 1e-3, "max_abs_u": 10.0, "u_tv": 1.0, "u_tv_outside_X": None}
    return [base | kw, base | kw | {"min_margin": 0.1, "err_max": 0.3, "final_norm": 2e-3}]


def test_worst_case_and_uncertainty_table():
    w = robustness_studies.worst_case(_fake_rows(err_max=0.1, frac_out=0.4))
    assert w["err_max"] == 0.3 and w["min_margin"] == 0.1 and w["final_norm"] == 2e-3 and w["runs"] == 2
    assert w["u_tv_outside_X"] is None
    labels = ["A = 2", "A = 5", "A = 8"]
    study = {lab: _fake_rows(err_max=0.1 * (i + 1), frac_out=0.2 * i) for i, lab in enumerate(labels)}
    text = robustness_studies.uncertainty_table(study).data
    assert len(text.splitlines()) == 2 + len(labels) and all(lab in text for lab in labels)
    assert "| 40 |" in text                                    # frac_out 0.4 shown in per cent, unpadded


def test_step_table_and_phrases():
    x0s = [(3.5, 1.5), (2.0, 1.0)]
    dts = [1e-3, 1e-4, 1e-5]
    by_dt = [{"dt": dt, "safe": True, "min_margin": 0.14 + dt, "err_max": 1e3 * dt, "err_rms": 1e2 * dt,
              "state_err": 80 * dt, "nominal": (True, dt < 5e-4)} for dt in dts]
    r = robustness_studies.step_phrases(by_dt, x0s)
    assert r["rb_steps_allsafe"].data == "all safe"
    assert r["rb_nom0"].data == "safe at every step" and r["rb_nom_flip"].data == "$(2, 1)$"
    table = robustness_studies.step_table(by_dt, x0s).data
    assert "nominal from (3.5, 1.5), (2, 1)" in table and "safe, enters $\\mathcal{D}$" in table
    assert "nominal_text" not in by_dt[0]                      # the rows are not modified
    assert robustness_studies.nominal_verdicts([True, False]) == "safe, enters $\\mathcal{D}$"


def test_P2_holds_from_two_of_the_three_starts(ex2):
    """The ideal sliding motion starts on phi (sigma(x0) = phi(0)) from (2, 1) and (2.5, 1.25) only."""
    on_phi = [x0 for x0 in ex2.initial_conditions
              if np.allclose(ex2.manifold.sigma_at(x0), ex2.default_transient(x0)(0.0))]
    assert on_phi == [(2.0, 1.0), (2.5, 1.25)]


def test_boundary_layer_ratio_and_g0(ex2, bl_study):
    """The layer ratio dt k |g0|^2 / b_l for b_l = 0.1 from (2, 1), as chapter 10 reports it."""
    tr = bl_study[0.1][0]["trajectory"]
    ratio = _layer_ratio(ex2, tr, 0.1)
    bad = tr.t[ratio > 2]
    assert bad.min() == pytest.approx(3.6738) and bad.max() == pytest.approx(4.522)
    assert ratio[~ex2.energy.region.contains(tr.x)].max() == pytest.approx(0.05687, rel=1e-3)
    g0 = np.abs(ex2.manifold.numeric("g0")(tr.x).reshape(-1))
    i = int(np.argmax(g0))
    assert g0[i] == pytest.approx(131.508, rel=1e-4) and bad.min() <= tr.t[i] <= bad.max()
    # the largest |g0| is met off S_sf (sigma != 0), inside X, not on the safe manifold of chapter 4
    x = tr.x[i]
    assert bool(ex2.energy.region.contains(x[None])[0]) and not bool(ex2.manifold.F_contains(x[None])[0])
    assert abs(ex2.manifold.sigma_at(x)[0]) > 0.05
    table = robustness_studies.boundary_layer_table(bl_study).data
    assert len(table.splitlines()) == 2 + 4


def test_variable_step_study(ex2):
    vs = _variable_step(ex2, [("RK45", 1e-3), ("RK45", 1e-6), ("LSODA", 1e-3), ("LSODA", 1e-6)], budget=4000)
    rk3, rk6 = vs["runs"][0], vs["runs"][1]
    eu4, eu5 = vs["euler"]
    # the reaching of D by RK45 at rtol 1e-3 (before the budget matters) and Euler, as chapter 10 reports
    i_in = int(np.flatnonzero(ex2.energy.cbf.unsafe.contains(rk3["x"]))[0])
    assert rk3["t"][i_in] == pytest.approx(0.206892, abs=1e-6)
    assert rk3["nfev_cum"][i_in] == 1112 and rk3["h"][:i_in].max() == pytest.approx(0.0370423, rel=1e-5)
    assert eu4["nfev"] == 5000 and vs["reference"].nfev == 47
    assert eu5["state_err"] < eu4["state_err"] / 9
    assert rk3["nfev"] >= 4000 and rk6["t_end"] < 0.5
    table = robustness_studies.variable_step_table(vs).data
    assert "(budget)" in table and "Euler, dt 1e-05" in table


def test_boundary_layer_figure_tells_the_layers_apart(bl_study):
    """One qualitative colour and one marker per layer, and a legend under the panels (not on data)."""
    from ssmc.book.plots import robustness_figures

    fig = robustness_figures.boundary_layer_figure({b: rows[0] for b, rows in bl_study.items()})
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1]
        assert len(lines) == len(bl_study)
        assert len({ln.get_color() for ln in lines}) == len(lines)     # distinct colours
        assert len({ln.get_marker() for ln in lines}) == len(lines)    # distinct markers
        assert {ln.get_color() for ln in lines} <= set(robustness_figures.LAYER_COLORS)
        assert ax.get_legend() is None
    assert len(fig.legends) == 1 and len(fig.legends[0].get_texts()) == len(bl_study)
    r = draw(fig)
    leg = fig.legends[0].get_window_extent(r)
    assert not any(leg.overlaps(ax.get_window_extent(r)) for ax in fig.axes)


@pytest.mark.slow
def test_uncertainty_verdicts_at_half_the_step(ex2):
    """Chapter 10's tables state 'all safe' per case at the paper's step; that verdict is the same at
    half the step.  The *number* of unsafe runs under the undeclared loss Delta_g = -0.9 is not
    (the chapter states it with both steps)."""
    import sympy as sp

    cases = [robustness_studies.Case("A = 12", delta=robustness_studies.sine_disturbance(12)),
             robustness_studies.Case("loss", Delta_g=[[-sp.Rational(9, 10)]])]
    full, half = ({label: sum(not r["safe"] for r in rows) for label, rows in study.items()}
                  for study in (_uncertainty(ex2, cases, ex2.initial_conditions, dt) for dt in (1e-4, 5e-5)))
    assert full["A = 12"] == half["A = 12"] == 0
    assert full["loss"] > 0 and half["loss"] > 0 and full["loss"] != half["loss"]


def test_variable_step_figure_legends_cover_no_data(ex2):
    """Every legend of the variable-step figure lies outside all three panels (so over no data)."""
    from ssmc.book.plots import robustness_figures

    vs = _variable_step(ex2, [("RK45", 1e-3), ("LSODA", 1e-3)], budget=20000)
    fig = robustness_figures.variable_step_figure(ex2.manifold, vs)
    assert_axes_legends_clear(fig, 3)


@pytest.mark.slow
def test_disturbance_figure_tells_the_runs_apart(ex2):
    """One qualitative colour and one marker per amplitude, legends under the panels."""
    from ssmc.book.plots import robustness_figures

    cases = [robustness_studies.Case(f"A = {a}", delta=robustness_studies.sine_disturbance(a)) for a in (2, 8, 12)]
    study = _uncertainty(ex2, cases, [(2.0, 1.0)], horizon=1.0)
    fig = robustness_figures.disturbance_figure(ex2.manifold, [study[c.label][0] for c in cases],
                                                [c.label for c in cases])
    for ax in fig.axes:
        runs = [ln for ln in ax.get_lines() if ln.get_label() in {c.label for c in cases}]
        assert len(runs) == 3
        assert len({ln.get_color() for ln in runs}) == 3 and len({ln.get_marker() for ln in runs}) == 3
    assert_axes_legends_clear(fig, 2)


# --------------------------------------------------------------------------- the Filippov solution
#: A second floating-point environment: glibc without its AVX, AVX2 and FMA code paths (so libm
#: may pick other implementations of exp, tanh, sin, ...) and numpy at its baseline SIMD level.
SECOND_FP_ENV = {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX", "NPY_DISABLE_CPU_FEATURES": "X86_V3"}
#: The Filippov solution from (2.5, 1.25) over 1 s (its sliding phase is [0.032, 0.411]), as JSON.
_FILIPPOV_SCRIPT = """
import json
from ssmc import examples, filippov
try:                                  # numpy's dispatch table (None where numpy does not expose it)
    from numpy._core._multiarray_umath import __cpu_features__ as cpu
    v3 = bool(cpu.get("X86_V3"))
except ImportError:
    v3 = None
fr = filippov.nominal_filippov(examples.get("example2"), (2.5, 1.25), 1.0)
print(json.dumps({"status": fr.status, "safe": fr.safe, "intervals": fr.sliding_intervals, "rise": fr.max_W0_rise,
                  "margin": fr.min_margin, "x": fr.events[0][2].tolist(), "x86_v3": v3}))
"""


@pytest.mark.slow
@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="x86-64 glibc/numpy switches")
def test_filippov_agrees_in_a_second_floating_point_environment(ex2):
    """The start whose arrival on {b = 0} used to raise on one CPU and not on another: run in a
    new interpreter under :data:`SECOND_FP_ENV` it gives the same verdict and sliding phase as
    here.  Measured over 1e-12 relative perturbations of x0 in both environments (18 runs per
    start): the sliding start and end spread by < 1e-11 s, the rise of W0 by < 3e-11, the margin
    by < 1e-9; the tolerance here, 1e-7, is far above that and far below the digits printed."""
    env = dict(os.environ, **SECOND_FP_ENV)
    p = subprocess.run([sys.executable, "-c", _FILIPPOV_SCRIPT], capture_output=True, text=True, env=env,
                       cwd=Path(__file__).resolve().parents[2])
    assert p.returncode == 0, p.stderr
    other = json.loads(p.stdout.strip().splitlines()[-1])
    assert not other["x86_v3"]                     # numpy dispatches no X86_V3 (AVX2, FMA) loops there
    fr = filippov.nominal_filippov(ex2, (2.5, 1.25), 1.0)
    assert fr.status == other["status"] == "finished"
    assert fr.safe and other["safe"]
    assert len(fr.sliding_intervals) == len(other["intervals"]) == 1
    np.testing.assert_allclose(other["intervals"], fr.sliding_intervals, rtol=0, atol=1e-7)
    np.testing.assert_allclose(other["x"], fr.events[0][2], rtol=0, atol=1e-7)
    assert other["rise"] == pytest.approx(fr.max_W0_rise, abs=1e-7)
    assert other["margin"] == pytest.approx(fr.min_margin, abs=1e-7)


def test_filippov_stop_is_recorded_not_raised(ex2):
    """Where the solution cannot be continued, nominal_filippov returns what it computed with
    status "stopped", the phase, the time and the reason, and its verdict covers that part."""
    # more phases than allowed: stopped at the arrival on {b = 0}, before the sliding phase
    fr = filippov.nominal_filippov(ex2, (2.0, 1.0), 1.0, max_phases=1)
    assert fr.status == "stopped" and not fr.finished
    assert fr.stop_phase == "sliding" and "max_phases = 1" in fr.stop_reason
    assert fr.t_end == fr.t[-1] == fr.events[0][0] == pytest.approx(0.00716, abs=1e-5)
    assert fr.events[-1][1] == f"stopped: {fr.stop_reason}" and fr.events[-1][0] == fr.t_end
    assert fr.coverage.startswith(f"[0, {fr.t_end:.6g}] only") and fr.safe and not fr.sliding_intervals
    # a vector field that is not finite (W0 overflows): stopped at t = 0 in the regular phase
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fr = filippov.nominal_filippov(ex2, (1e200, 1e200), 1.0)
    assert fr.status == "stopped" and fr.stop_phase == "regular" and fr.t_end == 0.0
    assert "not finite" in fr.stop_reason and len(fr.t) == 1
