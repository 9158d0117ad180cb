"""The paper check's rows on Examples 1 and 2: constants, crossings, transients, runs and the zero set.

:func:`rows` builds them in the order of :func:`ssmc.paper.check_rows`, one function per group
of rows; :func:`start_outside_U` is where Figure 4's start lies among the sets of Assumption 1.
"""
from __future__ import annotations

import math

import numpy as np
import sympy as sp

from . import manifold_checks, zero_set
from .digits import rounded
from .paper_row import Row, agree


def rows():
    """The rows of Examples 1 and 2, in the paper check's order.

    Returns
    -------
    list of Row
    """
    from . import examples

    ex = examples.get("example2")
    k = ex.energy.constants()
    lam = float(ex.energy.lam)
    return (_constants(ex, k, lam) + _example1_gradient(ex) + _crossings(ex) + _transients(ex)
            + [_row_start_outside_U(ex)] + _nominal_runs(ex) + _zero_set(ex) + _g0_and_p1(ex))


def _constants(ex, k, lam):
    """c1-c4, kappa and lambda (Section IV and Example 1)."""
    rows = []
    rows.append(Row("ex2.c1", "Sec. IV / Ex. 2: c1 ||x||^2 <= V", None, k.c1, True,
                    "not printed; lambda_min of V's matrix [[1, 1/2], [1/2, 1]]", kind="not printed"))
    rows.append(Row("ex2.c2", "Sec. IV / Ex. 2: V <= c2 ||x||^2", None, k.c2, True,
                    "not printed; lambda_max of V's matrix", kind="not printed"))
    rows.append(Row("ex2.c3", "Sec. IV / Ex. 2: c3 = max_dX ||x||^2", None, k.c3, True,
                    f"not printed; attained at the corner {tuple(k.c3_argmax.tolist())}", kind="not printed"))
    rows.append(Row("ex2.c4", "Sec. IV / Ex. 2: c4 = min_dD ||x||^2", None, k.c4, bool(k.c4_certificate["holds"]),
                    f"not printed; KKT point {tuple(rounded(k.c4_argmin, 6))}, = (2 - sqrt(2/3))^2",
                    kind="not printed"))
    # Section IV states kappa = -c1 c4 as an identity; Example 1 prints kappa = -0.7, -c1 c4 rounded
    rows.append(Row("ex2.kappa", "Ex. 1 (after eq. (6)): kappa = -0.7; Sec. IV, opening: kappa = -c1 c4", -0.7,
                    k.kappa, bool(abs(k.kappa - (-0.7)) < 1e-12),
                    f"a slip: -c1 c4 rounded to one decimal (off by {abs(k.kappa + 0.7):.2g}), where Section IV states "
                    "the identity kappa = -c1 c4; harmless: W0 stays positive on dD (Assumption 1.1)",
                    kind="computed", paper_text="-0.7"))
    rows.append(Row("ex2.lambda", "Ex. 1 (after eq. (6)): lambda = 1000; Sec. IV, opening: lambda > (c2 c3 - c1 c4)/eps",
                    1000.0, k.lam_bound, lam > k.lam_bound, f"the bound is {k.lam_bound:.4f}; lambda = 1000 exceeds it",
                    kind="computed", paper_text="1000"))
    return rows


def _example1_gradient(ex):
    """Example 1's closed-form directional derivative of W0."""
    x1, x2 = ex.states
    rows = []
    lamS, h = sp.Symbol("lambda"), ex.notes["h"]
    paper_in = x1 + 2 * x2 - 2 * lamS * x2 * sp.exp(-h) / (x2 ** 2 - 1) ** 2
    ours = ex.manifold.sigma.inner[0].subs(ex.energy.lam, lamS)
    ours = sp.diff(ex.energy.V + lamS * ex.energy.cbf.inner, x2)
    diff_in = sp.simplify(paper_in - ours)
    diff_out = sp.simplify((x1 + 2 * x2) - ex.manifold.sigma.outer[0])
    rows.append(Row("ex1.grad_e2", "Ex. 1: grad W0 . e2 closed form", "x1+2x2-2 lam x2 e^-h/(x2^2-1)^2",
                    f"difference {diff_in}, outside X {diff_out}", diff_in == 0 and diff_out == 0,
                    "sympy: the paper's expression equals the derived one in X and outside", kind="computed"))
    return rows


def _crossings(ex):
    """Where sigma = 0 meets dX, W0 there and eta."""
    rows = []
    eta = ex.manifold.eta_from_crossings()
    pts = [tuple(rounded(p, 9)) for p in eta["points"]]
    # printed {x in R^2 : x = (2, -1), x = (1, -1/2)}: both equalities at once, so the set is empty
    printed_pts = [(2.0, -1.0), (1.0, -0.5)]
    literal = [p for p in printed_pts if all(p == q for q in printed_pts)]
    rows.append(Row("ex2.crossings", "Ex. 2: {x in dX : sigma = 0}", "{x : x = (2, -1), x = (1, -1/2)}", pts,
                    sorted(pts) == sorted(literal),
                    "a slip: the printed set asks x to be both points at once, so it is empty; the roots of x1 + 2 x2 "
                    "on the edges of X are the two points, {x : x = (2, -1) or x = (1, -1/2)}, and eta uses them "
                    "right" if sorted(pts) == sorted(printed_pts) else "the roots of x1 + 2 x2 on the edges of X differ "
                    "from the printed points", kind="computed"))
    rows.append(Row("ex2.W0_2m1", "Ex. 2: W0(2, -1)", -16.0156, float(eta["W0"][0]), agree(-16.0156, eta["W0"][0], 4),
                    "V(2,-1) - lambda e^-4 + kappa = 3 - 18.3156 - 0.7", kind="computed", paper_text="-16.0156"))
    rows.append(Row("ex2.W0_1m05", "Ex. 2: W0(1, -1/2) (not printed)", None, float(eta["W0"][1]), True,
                    "the other crossing is lower, so eta is set by (2, -1)", kind="not printed"))
    rows.append(Row("ex2.eta", "Ex. 2: eta", 16.0156, eta["eta"], agree(16.0156, eta["eta"], 4), "eta = -max W0 over the crossings",
                    kind="computed", paper_text="16.0156"))
    return rows


def _transients(ex):
    """alpha and t_f of the paper's transients per start, and the starts the text names."""
    from .transient import TrigTransient

    rows = []
    # the paper's (alpha, beta) and t_f per initial state, with the text it prints for alpha and t_f
    paper_ab = {(3.5, 1.5): (3.0, -1.0, 2.5), (2.0, 1.0): (2.0, 2.0, math.pi), (2.5, 1.25): (2.5, 0.75, math.pi)}
    printed_alpha = {(3.5, 1.5): "3", (2.0, 1.0): "2", (2.5, 1.25): "2.5"}
    for x0, (a, b, tfp) in paper_ab.items():
        a_text, tf_text = printed_alpha[x0], ex.notes["paper_tf_text"][x0]
        s0 = float(ex.manifold.sigma_at(x0)[0])
        tag = f"{x0[0]:g},{x0[1]:g}"
        rows.append(Row(f"ex2.alpha[{tag}]", f"Ex. 2: alpha = sigma(0)/2 for x0=({tag})", a, s0 / 2, agree(a, s0 / 2, 2),
                        f"sigma(x0) = {s0:g}" + ("" if abs(a - s0 / 2) < 1e-12 else f", so phi(0) = {2 * a:g} != sigma(0): P.2 fails"),
                        kind="computed", paper_text=a_text))
        phi = TrigTransient.paper_family(a, b)
        if b < 0:
            # the printed t_f is rounded: phi, cut to zero there (P.3), jumps by its value at t_f
            jump = float(a + a * math.cos(tfp) + b * math.sin(tfp))
            rows.append(Row(f"ex2.tf[{tag}]", f"Ex. 2: t_f for (alpha, beta) = ({a:g}, {b:g})", tfp, phi.tf, False,
                            f"first zero of phi: 2 atan(-alpha/beta) = {phi.tf:.6f}; the printed t_f = {tfp:g} is "
                            f"not a zero of phi: phi(t_f) = {jump:.2g}, so phi set to 0 from t_f on jumps by "
                            f"{abs(jump):.2g} there and P.3 (phi continuous, zero from t_f) fails", kind="computed",
                            paper_text=tf_text))
        else:
            rows.append(Row(f"ex2.tf[{tag}]", f"Ex. 2: t_f for (alpha, beta) = ({a:g}, {b:g})", tfp, phi.tf,
                            agree(tfp, phi.tf, 6), "first zero of phi is pi (alpha, beta same sign)", kind="computed",
                            paper_text=tf_text))
    x0b = (2.0, 1.0)
    onb = not ex.energy.region.contains(np.array(x0b)) and abs(x0b[1] - 1.0) == 0
    rows.append(Row("ex2.x0_on_dX", "Ex. 2: x0 = (2, 1)", "an initial state outside D0", "on dX (x2 = 1)", False,
                    "a slip: allowed (X is open, so x0 is outside X and outside D0), but it sits on the edge of the box "
                    "where h is infinite and the barrier is defined only as a limit" if onb else "?",
                    kind="editorial"))
    rows.append(Row("ex2.fig4_x0", "Fig. 4 caption: x0", "(3.5, -2.5)", "(3.5, 1.5)", False,
                    "the text simulates x0 = (3.5, 1.5); the caption's (3.5, -2.5) is a typo", kind="editorial"))
    return rows


def _nominal_runs(ex):
    """Item 4 of Assumption 1 along the nominal run from each start."""
    from .control import NominalController
    from .simulation import simulate

    rows = []
    bad = []
    for x0 in ex.initial_conditions:
        tr = simulate(ex.manifold, NominalController(gamma=ex.gamma), x0, ex.horizon, disturbance=False, step_check=False)
        it4 = ex.energy.assumption1(trajectory=tr.x)["4"]
        if not it4["holds"]:
            bad.append(f"({x0[0]:g}, {x0[1]:g}): max dW0/dt {it4['max_W0dot_along_trajectory']:.3g}")
    rows.append(Row("ex2.assumption1_item4", "Sec. IV: 'Assumption 1 holds for the initial states tested'",
                    "item 4 holds along each nominal trajectory", "fails from " + "; ".join(bad) if bad else "holds",
                    not bad, "the nominal motion slides along {b = 0} where a = grad W0 . f > 0, so W0 rises",
                    kind="computed"))
    return rows


def _zero_set(ex):
    """Assumption 2 (S_sf connected) and dW0/dt on S_sf."""
    rows = []
    arcs = zero_set.zero_set_arcs(ex.manifold)
    iso = zero_set.spurious_arcs(ex.manifold)
    ends = "; ".join(f"from {tuple(rounded(p['start'], 4))} to {tuple(rounded(p['end'], 4))}"
                     for p in iso)
    rows.append(Row("ex2.assumption2", "Ex. 2 / Assumption 2: S_sf connected with F = {W0 > -eta}", "connected",
                    f"{len(arcs)} components", len(arcs) == 1 and arcs[0]["contains_origin"],
                    "the traced curve sigma = 0 outside F: the origin's component and one isolated arc of the closed "
                    f"branch, {ends}, where W0 < -eta"
                    + (f" (min W0 = {min(float(p['W0'].min()) for p in iso):.4f})" if iso else "")
                    + ", so it lies outside F; no eta >= 0 of this form fixes it", kind="computed"))
    amax = max(p["a_max"]["value"] for p in iso) if iso else None
    rows.append(Row("ex2.dW0_on_Ssf", "Sec. IV: dW0/dt = grad W0 . f < 0 on S_sf", "< 0", amax,
                    amax is None or amax < 0, "positive on the isolated arc of S_sf (u_nom = 0 there since b = 0); "
                    "the maximum along the traced arc"
                    + (f", at {tuple(rounded(iso[0]['a_max']['point'], 4))}" if iso else ""),
                    kind="computed"))
    return rows


def _g0_and_p1(ex):
    """g0 non-singular (Section III-B) and whether P.1 keeps x out of D (Lemma 1)."""
    rows = []
    sing = manifold_checks.g0_singularity(ex.manifold)
    sp_ = np.asarray(sing["singular_points"])
    where = (f"singular on a curve in X \\ F: {sing['count']} grid cells with x1 in [{sp_[:, 0].min():.3f}, "
             f"{sp_[:, 0].max():.3f}], x2 in [{sp_[:, 1].min():.3f}, {sp_[:, 1].max():.3f}]") if len(sp_) else "non-singular"
    rows.append(Row("ex2.g0_singular", "Sec. III-B, opening: 'from now on' g0 is non-singular", "g0 non-singular", where,
                    bool(sing["holds"]), "det g0 = d sigma/dx2 changes sign outside F (ssmc.g0_singularity, "
                    f"a {sing['grid']}-point grid per axis); the gain k contains g0^-1", kind="computed"))
    inD = ex.energy.cbf.unsafe.boundary_points(2000)
    c = ex.energy.cbf.unsafe.center
    interior = np.concatenate([c + f * (inD - c) for f in np.linspace(0.02, 0.98, 25)])
    sD = ex.manifold.numeric("sigma")(interior).reshape(-1)
    # the values the paper's three phi take during their reaching phases [0, t_f]
    phis = [ex.default_transient(x0) for x0 in ex.initial_conditions]
    phi_vals = np.concatenate([np.ravel(p(np.linspace(0.0, p.tf, 201))) for p in phis])
    phi_inside = bool(sD.min() <= phi_vals.min() and phi_vals.max() <= sD.max())
    rows.append(Row("lemma1.P1_vacuous", "Sec. III-B, P.1 / Lemma 1: the image of phi in Sigma keeps x out of D",
                    "sigma = phi implies x not in D", f"sigma spans [{sD.min():.3g}, {sD.max():.3g}] on D", not phi_inside,
                    "Sigma is all of R (sigma = x1 + 2 x2 outside X), so P.1 holds for any phi and says nothing about D",
                    kind="computed"))
    return rows
    return rows


def start_outside_U(ex, x0=None, samples=2000, inward=1e-4):
    r"""Where Figure 4's start ``x0`` (default the example's first initial condition) lies among the
    sets of Assumption 1, for Example 2.

    Parameters
    ----------
    ex : Problem
        Example 2.
    x0 : array_like, optional
        The start (default: the example's first initial condition).
    samples : int, optional
        The points of ``dD`` (default 2000).
    inward : float, optional
        How far from the minimiser on ``dD`` towards the centre of ``D`` the point inside is taken,
        as a fraction (default ``1e-4``).

    Returns
    -------
    dict
        ``x0``; ``W0_x0`` (``W0(x0)``); ``in_X`` (``x0`` in the open ``X``); ``dD_min`` and
        ``dD_argmin``, the smallest ``W0`` over ``samples`` points of ``dD`` (an upper bound of the
        minimum over ``dD``, enough to show ``{W0 <= W0(x0)}`` reaches ``dD``), and ``dD_samples``;
        ``inD_point`` and ``inD_W0``, the point ``inward`` of the way from that minimiser to the
        centre of ``D`` (a point of the open ``D``), and ``W0`` there; ``inD`` whether it is in
        ``D``; ``dX_max``, the maximum of ``W0`` on ``dX`` (item 3 holds when it is negative: then
        ``R^n \ (D0 u U)``, which holds ``x0`` when ``W0(x0) > 0``, has a closure disjoint from
        ``[D0]``).
    """
    e = ex.energy
    x0 = np.asarray(ex.initial_conditions[0] if x0 is None else x0, dtype=float)
    W = e.numeric("W0")
    D = e.cbf.unsafe
    bd = D.boundary_points(samples)
    wb = W(bd)
    i = int(np.argmin(wb))
    p = D.center + (1.0 - inward) * (bd[i] - D.center)
    dX_max, _ = e.max_on_boundary_of_X()
    return {"x0": tuple(float(v) for v in x0), "W0_x0": float(W(x0)), "in_X": bool(e.region.contains(x0[None])[0]),
            "dD_min": float(wb[i]), "dD_argmin": bd[i].copy(), "dD_samples": int(len(bd)),
            "inD_point": p, "inD_W0": float(W(p[None])[0]), "inD": bool(D.contains(p[None])[0]),
            "dX_max": float(dX_max)}


def _row_start_outside_U(ex):
    """The row ``ex2.W0_x0``: Figure 4's start lies outside ``U = {W0 <= 0}``, and ``{W0 <= W0(x0)}``
    meets ``D``; item 3 of Assumption 1 is what keeps a nominal solution from it out of ``D0``."""
    s = start_outside_U(ex)
    meets_D = s["inD"] and s["inD_W0"] < s["W0_x0"]
    item3 = (not s["in_X"]) and s["dX_max"] < 0
    x0 = f"({s['x0'][0]:g}, {s['x0'][1]:g})"
    return Row("ex2.W0_x0", f"Ex. 2 / Fig. 4: W0 at the main run's start x0 = {x0} (not printed)", None, s["W0_x0"],
               bool(item3),
               f"W0(x0) {'>' if s['W0_x0'] > 0 else '<='} 0: x0 is {'outside' if s['W0_x0'] > 0 else 'in'} "
               f"U = {{W0 <= 0}}, in R^n \\ (D0 u U); {{W0 <= W0(x0)}} "
               f"{'meets' if meets_D else 'does not meet'} D (min W0 on {s['dD_samples']} points of dD "
               f"{s['dD_min']:.4f}, and {s['inD_W0']:.4f} at a point of D next to it), so a decreasing W0 alone "
               "does not keep the run out of D and the sublevel-set argument does not apply; the check is item 3: "
               f"max W0 on dX = {s['dX_max']:.4f} < 0 separates x0's set from [D0], so a solution along which W0 "
               "decreases enters U before it could reach D0", kind="not printed")
