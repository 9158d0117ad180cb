"""The paper check's rows on its general statements: lemmas, remarks, the theorem, eq. (14) and the captions.

Several are tested on Example 3's runs (the SMC law of eq. (14), the robust law during its
reaching phase); :func:`rows` builds them in the order of :func:`ssmc.paper.check_rows`.
"""
from __future__ import annotations

import sympy as sp

from .paper_row import Row


def rows():
    """The rows of the paper's general statements, in the paper check's order.

    Returns
    -------
    list of Row
    """
    from . import examples
    from .simulation import simulate
    from .control import RobustController

    out = []
    out.append(Row("lemma1.norm_ineq", "Lemma 1 proof: ||sigma_bar_sf|| vs sqrt(lambda_min(g0 g0^T)) ||sigma - phi||",
                    "<=", ">=", False, "||g0^T e|| >= sqrt(lambda_min(g0 g0^T)) ||e||; only >= lets dV/dt <= -q||.|| conclude",
                    kind="editorial"))
    # remark on unknown initial conditions: T from dV/dt <= -c sqrt(V), c = q sqrt(2 lambda_min)
    e0, q, lmin = sp.symbols("e0 q lambda_min", positive=True)
    V0 = e0 ** 2 / 2
    c = q * sp.sqrt(2 * lmin)
    T = sp.simplify(2 * sp.sqrt(V0) / c)
    paper_T = e0 / (q * sp.sqrt(2) * sp.sqrt(lmin))
    out.append(Row("remark2.T", "Remark 2: reaching time T", str(paper_T), str(T), sp.simplify(T - paper_T) == 0,
                    f"comparison lemma on dV/dt <= -c sqrt(V): T = 2 sqrt(V(0))/c; the paper's T is {sp.simplify(paper_T / T)} of it",
                    kind="computed"))
    out.append(Row("eq14.sign", "Ex. 3, eq. (14): SMC without phi", "u_nom + k sigma_bar^T/||sigma_bar||",
                    "u_nom - k sigma_bar^T/||sigma_bar||", False,
                    "with +, d/dt ||sigma||^2/2 = +k||g0^T sigma|| + ...; only - makes sigma converge (as in the robust law u_rob, eq. (7))",
                    kind="editorial"))
    ex = examples.get("example3")
    x0 = ex.initial_conditions[0]
    from .control import UnitSMC
    tr = simulate(ex.manifold, UnitSMC(q=ex.q), x0, 2.0, step_check=False)
    out.append(Row("ex3.smc_crosses_D", "Ex. 3 / Fig. 7: the green trajectory (eq. (14)) crosses D", "crosses D",
                    f"enters D at t = {tr.summary.first_unsafe_time:.4g} s" if tr.summary.entered_unsafe else "stays out of D",
                    bool(tr.summary.entered_unsafe), "with the minus sign; min signed distance to dD "
                    f"{tr.summary.min_barrier_margin:.3g}", kind="computed"))
    tr = simulate(ex.manifold, RobustController(ex.default_transient(x0), q=ex.q), x0, 2.0, step_check=False)
    out.append(Row("ex3.robust_safe", "Ex. 3 / Fig. 7: the blue trajectory avoids D", "avoids D",
                    "avoids D" if not tr.summary.entered_unsafe else "enters D", not tr.summary.entered_unsafe,
                    f"min signed distance to dD {tr.summary.min_barrier_margin:.3g}", kind="computed"))
    out += [Row(*fields, kind="editorial") for fields in (
        ('remark3.inclusion', "Remark 3: 'F = D0 subset D'", 'D0 subset D', 'D subset D0', False, 'D0 = {W0 > 0} contains D (W0 > 0 on D by construction); the inclusion is reversed'),
        ('lemma1.sigma_dot_bracket', 'Lemma 1 proof: sigma_dot', 'g0((I + Delta_g u_rob + ...))', 'g0((I + Delta_g) u_rob + Delta_g u_nom + delta)', False, 'misplaced parenthesis'),
        ('fig7.caption', 'Fig. 7 caption', '(red), (blue) and the SMC law without phi, eq. (14), without a colour', 'green for the SMC law without phi, eq. (14)', False, 'the text says the SMC law without phi, eq. (14), is drawn in green'),
        ('fig3.caption_W', 'Fig. 3 caption: D0 = {x in X : W(x) > 0}', 'W', 'W0', False, 'W is W0'),
        ('sec4.X_compact', "Sec. IV: X 'a compact and connected set'", 'compact', 'open box', False, 'X = (1,3) x (-1,1) is open (and must be: x0 = (2, 1) on dX is used as a start)'),
        ('lemma1.sigma_bar_order', 'Sec. III-B and Lemma 1 proof: sigma_bar_sf = sigma_bar - phi g0', 'phi(t) g0(x) in the definition, g0(x) phi(t) in the proof of Lemma 1', 'phi(t) g0(x) only: phi is a 1 x m row', False, 'a slip: the proof of Lemma 1 writes g0 phi, which is not defined for m > 1; the definition order phi g0 is the consistent one'),
        ('def1.closure', 'Definition 1 vs Lemma 1', 'x(t) not in [D] (closure)', 'x(t) not in D', False, 'Lemma 1 and Theorem 1 conclude x not in D; Definition 1 asks for the closure'),
        ('thm1.missing_term', 'Theorem 1 proof: dW0/dt', 'two terms', 'three terms', False, 'a term sigma g0^-1 sigma_dot^T is dropped; it vanishes for t >= t_f, so the conclusion stands'),
        ('ex3.gradV_zero_notation', 'Ex. 3: {grad V . g = 0} = {x1 = x3 = 0} n D = {}', '= {}', '{x1 = x3 = 0} (the x2-axis)', False, 'the set is the x2-axis; its intersection with D is empty'),
    )]
    tr = simulate(ex.manifold, RobustController(ex.default_transient(x0), q=ex.q), x0, 2.0, step_check=False)
    enteredF = tr.summary.entered_F_time
    out.append(Row("ex3.reaching_in_F", "Ex. 3 / Lemma 1 proof: where its inequalities hold (F_r = F = X)",
                    "the lemma states no condition on x(t); its proof argues only for x outside F_r",
                    "enters X at t = %.4g s" % enteredF if enteredF is not None else "stays outside X",
                    enteredF is None, "the book's extra condition (chapter 6, Remark 6.1: x(t) outside F_r for "
                    "t < t_f) fails: the robust trajectory clips X during the reaching phase (far from D)",
                    kind="computed"))
    return out
