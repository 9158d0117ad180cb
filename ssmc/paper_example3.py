"""The paper check's rows on Example 3: constants and lambda, Assumption 1, the transient, gradients and bounds.

:func:`rows` builds them in the order of :func:`ssmc.paper.check_rows`, one function per group
of rows.
"""
from __future__ import annotations

import math

import numpy as np
import sympy as sp

from .digits import rounded
from .paper_row import Row, agree, as_floats


def rows():
    """The rows of Example 3, in the paper check's order.

    Returns
    -------
    list of Row
    """
    from . import examples

    ex = examples.get("example3")
    k = ex.energy.constants()
    return (_constants(ex, k) + _assumption1(ex, k) + _transient(ex) + _gradients(ex) + _bounds(ex))


def _constants(ex, k):
    """c1-c4, kappa and the lambda bound, as printed and as reconstructed."""
    lam = float(ex.energy.lam)
    eps = k.eps
    rows = []
    rows.append(Row("ex3.c1", "Ex. 3: c1", 1.0, k.c1, agree(1.0, k.c1, 0), "V = ||x||^2/2 gives c1 = c2 = 1/2",
                    kind="computed", paper_text="1"))
    rows.append(Row("ex3.c2", "Ex. 3: c2", 2.0, k.c2, agree(2.0, k.c2, 0), "V = ||x||^2/2 gives c1 = c2 = 1/2",
                    kind="computed", paper_text="2"))
    rows.append(Row("ex3.c3", "Ex. 3: c3 = max_dX ||x||^2", 24.6, k.c3, agree(24.6, k.c3, 1),
                    f"corner {tuple(rounded(k.c3_argmax, 4))}: 18 + (pi/2 + 1)^2", kind="computed",
                    paper_text="24.6"))
    rows.append(Row("ex3.c4", "Ex. 3: c4 = min_dD ||x||^2", 8.74, k.c4, agree(8.74, k.c4, 2),
                    f"KKT point {tuple(rounded(k.c4_argmin, 4))} on z = 4", kind="computed", paper_text="8.74"))
    rows.append(Row("ex3.kappa", "Ex. 3: kappa = -c1 c4", -8.7462, k.kappa, agree(-8.7462, k.kappa, 4),
                    "with the true c1 = 1/2 and c4; the printed -8.7462 is -c1 c4 with the printed c1 = 1, c4 = 8.7462",
                    kind="computed", paper_text="-8.7462"))
    printed = (2.0 * 8.7462 - 1.0 * 8.7462) / eps
    rows.append(Row("ex3.lambda_printed_formula", "Ex. 3: lambda > (c2 c4 - c1 c4)/e^-4 (as printed)", 487.5263, printed,
                    lam > printed, "a reconstruction: the printed formula has c4 where Sec. IV has c3; with the paper's "
                    "constants it gives this bound, which the printed lambda clears",
                    kind="reconstruction", paper_text="487.5263"))
    sec4 = (2.0 * 24.6 - 1.0 * 8.7462) / eps
    sec4_874 = (2.0 * 24.6 - 1.0 * 8.74) / eps
    rows.append(Row("ex3.lambda_sec4_paper_consts",
                    "Ex. 3: (c2 c3 - c1 c4)/eps with the paper's c1, c2, c3 and c4 = 8.7462 (the value kappa implies)",
                    487.5263, sec4,
                    lam > sec4, f"Section IV's bound with the printed constants: lambda = 487.5263 is below it. "
                    f"Used: c4 = 8.7462 (= -kappa/c1, the value the printed kappa uses), {sec4:.1f}; with the "
                    f"printed c4 = 8.74 it is {sec4_874:.1f}", kind="computed", paper_text="487.5263"))
    rows.append(Row("ex3.lambda", "Ex. 3: (c2 c3 - c1 c4)/eps with the true c's", 487.5263, k.lam_bound, lam > k.lam_bound,
                    "Section IV's bound with c1 = c2 = 1/2 and the true c4", kind="computed", paper_text="487.5263"))
    origin_pt = np.array([2.0, 2.0, math.pi / 2 - 1 / math.sqrt(2)])
    lev = float(ex.energy.cbf.unsafe.level_value(origin_pt))
    rows.append(Row("ex3.c4_origin", "Ex. 3: where 8.74 comes from", 8.74, float(origin_pt @ origin_pt),
                    abs(8.74 - float(origin_pt @ origin_pt)) < 0.01 and abs(lev) < 1e-9,
                    "a reconstruction: truncated to 3 digits, ||x||^2 at the point of dD straight below D's centre, "
                    "(2, 2, pi/2 - 1/sqrt 2); not the minimum", kind="reconstruction", paper_text="8.74"))
    lam_origin = 8.7462 / eps + 10
    rows.append(Row("ex3.lambda_origin", "Ex. 3: where 487.5263 comes from", 487.5263, lam_origin,
                    agree(487.5263, lam_origin, 4), "a reconstruction: the printed (typo) bound 8.7462 e^4 plus a margin of 10",
                    kind="reconstruction", paper_text="487.5263"))
    return rows


def _assumption1(ex, k):
    """Item 1 of Assumption 1 with the paper's lambda and kappa, and the corrected pair."""
    from . import examples

    rows = []
    a1 = ex.energy.assumption1()
    i1 = a1["1"]
    rows.append(Row("ex3.D_in_D0", "Ex. 3 / Assumption 1.1: D inside D0 with the paper's lambda, kappa", "holds",
                    i1["min_W0_on_dD"], bool(i1["holds"]),
                    f"min of W0 over dD, used from the closed form c1 c4 + kappa = {i1['min_W0_on_dD_closed_form']:.5f} "
                    f"(B = 0 on dD, V = c1 ||x||^2); the {i1['boundary_samples']} boundary samples give "
                    f"{i1['min_W0_on_dD_sampled']:.5f} (not below it); negative means part of D lies outside "
                    "D0 = {W0 > 0}", kind="computed"))
    fixed = examples.example3(lam=k.lam_bound + 10, kappa=k.kappa)
    f1 = fixed.energy.assumption1()
    c1_ = f1["1"]
    rows.append(Row("ex3.corrected_pair", "Ex. 3: lambda = bound + 10, kappa = -c1 c4 with the true constants",
                    None, [k.lam_bound + 10, k.kappa], bool(f1["1"]["holds"] and f1["3"]["holds"]),
                    f"Assumption 1.1 holds with zero margin on the closure of D: min W0 on dD = c1 c4 + kappa = "
                    f"{_zero_to_rounding(c1_['min_W0_on_dD'], k.kappa)} by construction (closed form; the samples give "
                    f"{c1_['min_W0_on_dD_sampled']:.3g}), W0 = 0 at the point of dD nearest the origin; 1.3 holds "
                    f"(max W0 on dX {f1['3']['max_W0_on_dX']:.3g}); the book also offers this corrected pair",
                    kind="not printed"))
    return rows


def _transient(ex):
    """sigma(0) = phi(0) and t_f from the paper's start."""
    rows = []
    s0 = ex.manifold.sigma_at((2.0, 2.5, math.pi))
    phi = ex.default_transient((2.0, 2.5, math.pi))
    rows.append(Row("ex3.sigma0", "Ex. 3: sigma(0) = phi(0)", [-2.0, math.pi], as_floats(s0), agree([-2.0, math.pi], s0, 9),
                    "sigma = (x1 cos x3 + x2 sin x3, x3) at (2, 2.5, pi); phi(0) = (-2 cos 0, pi cos 0)",
                    kind="computed", paper_text="(-2, π)"))
    rows.append(Row("ex3.tf", "Ex. 3: t_f", math.pi / 2, phi.tf, agree(math.pi / 2, phi.tf, 9), "first zero of cos t",
                    kind="computed", paper_text=ex.notes["paper_tf_text"][tuple(ex.initial_conditions[0])]))
    return rows


def _gradients(ex):
    """grad B . g, its zero set, and grad V . g."""
    x1, x2, x3 = ex.states
    rows = []
    # grad B . g, second component: the paper prints +dz/dx3 e^-z
    z = ex.notes["z"]
    gB = sp.Matrix([ex.energy.cbf.inner]).jacobian(ex.states) * ex.system.g
    second = sp.simplify(gB[1] - (-sp.diff(z, x3) * sp.exp(-z)))
    rows.append(Row("ex3.gradB_g_sign", "Ex. 3: grad B . g, second entry", "+dz/dx3 e^-z", "-dz/dx3 e^-z",
                    False, f"d/dx3 e^-z = -dz/dx3 e^-z (sympy residual {second})", kind="editorial"))
    # the zero set of grad B . g in X
    rows.append(Row("ex3.gradB_g_zero", "Ex. 3: {grad B . g = 0} in X", "{x3 = pi/2}", "{x2 = 2, x3 = pi/2}", False,
                    "dz/dx3 = 0 forces x3 = pi/2, and then the first entry forces dz/dx2 = 0, i.e. x2 = 2",
                    kind="editorial"))
    gV = (sp.Matrix([ex.energy.V]).jacobian(ex.states) * ex.system.g)
    ok = sp.simplify(gV[0] - (sp.cos(x3) * x1 + sp.sin(x3) * x2)) == 0 and sp.simplify(gV[1] - x3) == 0
    rows.append(Row("ex3.gradV_g", "Ex. 3: grad V . g", "(x1 cos x3 + x2 sin x3, x3)", str(list(gV)), bool(ok), "sympy",
                    kind="computed"))
    return rows


def _bounds(ex):
    """mu, eps and the channel of delta (Section II's bounds)."""
    rows = []
    bnd = ex.system.check_bounds(np.array([[0, 0, th] for th in np.linspace(-math.pi, math.pi, 73)]), np.linspace(0, 1, 41))
    rows.append(Row("ex3.mu", "Ex. 3: mu = -0.5", -0.5, bnd["lambda_min_ge_mu"]["worst_lambda_min"],
                    bool(bnd["lambda_min_ge_mu"]["holds"]), "lambda_min of sym(Delta_g) = min(0.5 cos x3, 0) >= -0.5",
                    kind="computed", paper_text="-0.5"))
    rows.append(Row("ex3.eps", "Ex. 3: eps (not printed)", None, bnd["Delta_g_le_eps"]["worst_norm"], True,
                    "||Delta_g|| = 0.5 |cos x3| <= 0.5; we take eps = 0.5", kind="not printed"))
    rows.append(Row("ex3.delta_channel", "Ex. 3: delta(t) = -5 sin 10t for m = 2", "a scalar", "2 entries needed", False,
                    "the channel is not stated; through both, ||delta|| = 5 sqrt(2) |sin 10t| exceeds rho = 5; we use the first",
                    kind="editorial"))
    return rows


def _zero_to_rounding(v, scale):
    """``v`` to 3 significant digits, or ``"0 to rounding"`` when it is a difference of two equal
    numbers of size ``scale`` that rounding alone left nonzero (its sign is then noise)."""
    v = float(v)
    return "0 to rounding" if abs(v) <= 1e-12 * max(1.0, abs(float(scale))) else f"{v:.3g}"
