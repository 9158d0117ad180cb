"""Every number the paper states, where it appears, and how it is recomputed (``python -m ssmc check``).

Each :class:`Row` holds the paper's printed value (typed here, since it *is* the paper), the
book's value, whether they agree, a one-line reason, and the row's ``kind``, one of
:data:`KINDS`:

``"computed"``
    ``computed`` comes from running :mod:`ssmc` (numbers, sympy expressions, simulations) and
    ``agrees`` is the comparison of that value with the paper's, to the precision it prints.  A
    slip (a rounding where the text states an identity, a set written so that it is empty) never
    agrees, even when the intended value is right.
``"reconstruction"``
    how one of the paper's *wrong* numbers arises: ``computed`` recomputes the printed number
    from a formula the paper did not mean (a typo'd bound, a point that is not the minimiser);
    ``agrees`` says whether the reconstruction reproduces the printed number.  Reproducing an
    error is not an agreement with the paper, so these rows are counted apart.
``"editorial"``
    a reading of the text -- a sign convention, a caption, an inclusion or inequality stated in
    words.  Both ``paper`` and ``computed`` are short statements typed here, and so is
    ``agrees``; nothing is computed, so these rows are counted apart from the computed ones.  A
    slip never agrees.
``"not printed"``
    a value the book computes that the paper never states (``paper`` is None); ``agrees`` is
    the package's own check of it (e.g. a KKT certificate).

``paper`` is the value compared (a float for a number); ``paper_text``, where set, is the
paper's printed text of it (``"487.5263"``, ``"π"``, ``"π/2"``), which tables show
(:func:`paper_shown`).  Use :func:`counts_by_kind` rather than counting ``agrees`` over all rows.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import sympy as sp

from .errors import SSMCError
from .digits import rounded


#: The kinds of :class:`Row`, in the order :func:`counts_by_kind` reports them.
KINDS = ("computed", "reconstruction", "editorial", "not printed")


#: The paper's numbered equations, as its LaTeX source numbers them: label -> (number, content).
#: The source has 14 numbered displays (13 ``equation`` and one ``multline``, eq. (3), the time derivative of W0); three
#: have no label and are keyed ``"unlabelled:<content>"``.  Cite them through :func:`eq`.
EQUATIONS = {
    "ec:sys": (1, "the uncertain system x' = f + g (I + Delta_g) u + g delta"),
    "ec:sys_nom": (2, "the nominal system x' = f + g u"),
    "ec:time_derivative": (3, "dW0/dt along eq. (1) with u = u_nom, bounded by the residual term"),
    "eq:nomprob": (4, "the redesigned input u = u_nom + u_rob"),
    "ec:unsafe_set_ex": (5, "Example 1's unsafe set D"),
    "ec:function_W_ex": (6, "Example 1's W0 = V + lambda B + kappa"),
    "ec:robust_control": (7, "the robust unit-vector law u_rob"),
    "ec:sigma_sys": (8, "the sliding-variable dynamics sigma_dot"),
    "ec:delta0": (9, "the lumped disturbance delta_0"),
    "unlabelled:rho0": (10, "the bound ||delta_0|| <= rho_0(t)"),
    "unlabelled:reaching_time": (11, "Remark 2's reaching time T"),
    "ec:nominal_control": (12, "the nominal law u_nom of Section IV"),
    "unlabelled:unicycle": (13, "Example 3's f and g (the unicycle with drift)"),
    "ec:robust_SMC": (14, "the robust SMC law without phi"),
}

#: number -> content, the inverse view of :data:`EQUATIONS`
EQUATIONS_BY_NUMBER = {n: content for n, content in EQUATIONS.values()}


def eq(label):
    """``"eq. (n)"`` for the paper's equation ``label`` (a key of :data:`EQUATIONS`)."""
    try:
        return f"eq. ({EQUATIONS[label][0]})"
    except KeyError:
        raise SSMCError(f"unknown equation label {label!r}; the paper's labels are {sorted(EQUATIONS)}") from None


@dataclass
class Row:
    id: str
    where: str
    paper: object
    computed: object
    agrees: bool
    note: str
    #: one of :data:`KINDS`; ``None`` only for rows built outside :func:`check_rows` (e.g. in tests)
    kind: str | None = None
    #: the paper's printed text of ``paper`` (``"π/2"`` for ``math.pi / 2``), or None when
    #: ``paper`` is itself the text (a statement) or absent
    paper_text: str | None = None

    def __post_init__(self):
        if self.kind is not None and self.kind not in KINDS:
            raise SSMCError(f"Row {self.id!r}: kind must be one of {KINDS}, got {self.kind!r}")
        if self.paper_text is not None and self.paper is None:
            raise SSMCError(f"Row {self.id!r}: paper_text {self.paper_text!r} without a paper value")

    def as_dict(self):
        return asdict(self)


def paper_shown(row, digits=10, missing="not printed"):
    """The paper's value of ``row`` as the paper prints it: ``row.paper_text`` when set, else
    ``row.paper`` through :func:`ssmc.tables.format_value` (``digits`` significant digits),
    ``missing`` when the paper prints nothing."""
    from .tables import format_value

    if row.paper_text is not None:
        return row.paper_text
    return format_value(row.paper, digits, missing=missing)


#: The verdict of a row of each kind: (word when ``agrees``, word when not).
VERDICT_WORDS = {"computed": ("agrees", "disagrees"), "reconstruction": ("reproduces", "does not reproduce"),
                 "editorial": ("agrees", "disagrees"), "not printed": ("passes", "fails")}


def verdict(row):
    """The verdict of ``row`` in words (:data:`VERDICT_WORDS`): ``agrees``/``disagrees`` for a value
    or statement the paper prints, ``reproduces``/``does not reproduce`` for a reconstruction of a
    wrong printed number, ``passes``/``fails`` for the package's own check of a value the paper
    does not print."""
    if row.kind not in VERDICT_WORDS:
        raise SSMCError(f"Row {row.id!r}: kind {row.kind!r} is not one of {KINDS}")
    yes, no = VERDICT_WORDS[row.kind]
    return yes if row.agrees else no


def jsonable(v):
    """``json.dumps`` default for numpy values."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def _num(v):
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_num(x) for x in v]
    return float(v)


def _agree(paper, computed, decimals):
    """Agreement to the paper's printed precision: half a unit of its last printed digit."""
    return bool(np.all(np.abs(np.asarray(paper, dtype=float) - np.asarray(computed, dtype=float)) < 0.5 * 10.0 ** -decimals))


def _rows_example2():
    from . import examples
    from .transient import TrigTransient

    ex = examples.get("example2")
    x1, x2 = ex.states
    k = ex.energy.constants()
    lam = float(ex.energy.lam)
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
    # the closed-form directional derivative of Example 1
    lamS, h = sp.Symbol("lambda"), ex.notes["h"]
    paper_in = x1 + 2 * x2 - 2 * lamS * x2 * sp.exp(-h) / (x2 ** 2 - 1) ** 2
    ours = ex.manifold.sigma.inner[0].subs(ex.energy.lam, lamS)
    ours = sp.diff(ex.energy.V + lamS * ex.energy.cbf.inner, x2)
    diff_in = sp.simplify(paper_in - ours)
    diff_out = sp.simplify((x1 + 2 * x2) - ex.manifold.sigma.outer[0])
    rows.append(Row("ex1.grad_e2", "Ex. 1: grad W0 . e2 closed form", "x1+2x2-2 lam x2 e^-h/(x2^2-1)^2",
                    f"difference {diff_in}, outside X {diff_out}", diff_in == 0 and diff_out == 0,
                    "sympy: the paper's expression equals the derived one in X and outside", kind="computed"))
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
    rows.append(Row("ex2.W0_2m1", "Ex. 2: W0(2, -1)", -16.0156, float(eta["W0"][0]), _agree(-16.0156, eta["W0"][0], 4),
                    "V(2,-1) - lambda e^-4 + kappa = 3 - 18.3156 - 0.7", kind="computed", paper_text="-16.0156"))
    rows.append(Row("ex2.W0_1m05", "Ex. 2: W0(1, -1/2) (not printed)", None, float(eta["W0"][1]), True,
                    "the other crossing is lower, so eta is set by (2, -1)", kind="not printed"))
    rows.append(Row("ex2.eta", "Ex. 2: eta", 16.0156, eta["eta"], _agree(16.0156, eta["eta"], 4), "eta = -max W0 over the crossings",
                    kind="computed", paper_text="16.0156"))
    # the paper's (alpha, beta) and t_f per initial state, with the text it prints for alpha and t_f
    paper_ab = {(3.5, 1.5): (3.0, -1.0, 2.5), (2.0, 1.0): (2.0, 2.0, math.pi), (2.5, 1.25): (2.5, 0.75, math.pi)}
    printed_alpha = {(3.5, 1.5): "3", (2.0, 1.0): "2", (2.5, 1.25): "2.5"}
    for x0, (a, b, tfp) in paper_ab.items():
        a_text, tf_text = printed_alpha[x0], ex.notes["paper_tf_text"][x0]
        s0 = float(ex.manifold.sigma_at(x0)[0])
        tag = f"{x0[0]:g},{x0[1]:g}"
        rows.append(Row(f"ex2.alpha[{tag}]", f"Ex. 2: alpha = sigma(0)/2 for x0=({tag})", a, s0 / 2, _agree(a, s0 / 2, 2),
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
                            _agree(tfp, phi.tf, 6), "first zero of phi is pi (alpha, beta same sign)", kind="computed",
                            paper_text=tf_text))
    x0b = (2.0, 1.0)
    onb = not ex.energy.region.contains(np.array(x0b)) and abs(x0b[1] - 1.0) == 0
    rows.append(Row("ex2.x0_on_dX", "Ex. 2: x0 = (2, 1)", "an initial state outside D0", "on dX (x2 = 1)", False,
                    "a slip: allowed (X is open, so x0 is outside X and outside D0), but it sits on the edge of the box "
                    "where h is infinite and the barrier is defined only as a limit" if onb else "?",
                    kind="editorial"))
    rows.append(Row("ex2.fig4_x0", "Fig. 4 caption: x0", "(3.5, -2.5)", "(3.5, 1.5)", False,
                    "the text simulates x0 = (3.5, 1.5); the caption's (3.5, -2.5) is a typo", kind="editorial"))
    rows.append(_row_start_outside_U(ex))
    from . import manifold_checks, zero_set
    from .control import NominalController
    from .simulation import simulate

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
    sing = manifold_checks.g0_singularity(ex.manifold)
    sp_ = np.asarray(sing["singular_points"])
    where = (f"singular on a curve in X \\ F: {sing['count']} grid cells with x1 in [{sp_[:, 0].min():.3f}, "
             f"{sp_[:, 0].max():.3f}], x2 in [{sp_[:, 1].min():.3f}, {sp_[:, 1].max():.3f}]") if len(sp_) else "non-singular"
    rows.append(Row("ex2.g0_singular", "Sec. III-B, opening: 'from now on' g0 is non-singular", "g0 non-singular", where,
                    bool(sing["holds"]), "det g0 = d sigma/dx2 changes sign outside F (SafeManifold.g0_singularity, "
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


def start_outside_U(ex, x0=None, samples=2000, inward=1e-4):
    """Where Figure 4's start ``x0`` (default the example's first initial condition) lies among the
    sets of Assumption 1, for Example 2.

    Returns ``W0_x0`` (``W0(x0)``); ``in_X`` (``x0`` in the open ``X``); ``dD_min`` and ``dD_argmin``,
    the smallest ``W0`` over ``samples`` points of ``dD`` (an upper bound of the minimum over
    ``dD``, enough to show ``{W0 <= W0(x0)}`` reaches ``dD``); ``inD_point`` and ``inD_W0``, the
    point ``inward`` of the way from that minimiser to the centre of ``D`` (a point of the open
    ``D``), and ``W0`` there; ``inD`` whether it is in ``D``; ``dX_max``, the maximum of ``W0`` on
    ``dX`` (item 3 holds when it is negative: then ``R^n \\ (D0 u U)``, which holds ``x0`` when
    ``W0(x0) > 0``, has a closure disjoint from ``[D0]``).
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


def _rows_example3():
    from . import examples

    ex = examples.get("example3")
    x1, x2, x3 = ex.states
    k = ex.energy.constants()
    lam = float(ex.energy.lam)
    eps = k.eps
    rows = []
    rows.append(Row("ex3.c1", "Ex. 3: c1", 1.0, k.c1, _agree(1.0, k.c1, 0), "V = ||x||^2/2 gives c1 = c2 = 1/2",
                    kind="computed", paper_text="1"))
    rows.append(Row("ex3.c2", "Ex. 3: c2", 2.0, k.c2, _agree(2.0, k.c2, 0), "V = ||x||^2/2 gives c1 = c2 = 1/2",
                    kind="computed", paper_text="2"))
    rows.append(Row("ex3.c3", "Ex. 3: c3 = max_dX ||x||^2", 24.6, k.c3, _agree(24.6, k.c3, 1),
                    f"corner {tuple(rounded(k.c3_argmax, 4))}: 18 + (pi/2 + 1)^2", kind="computed",
                    paper_text="24.6"))
    rows.append(Row("ex3.c4", "Ex. 3: c4 = min_dD ||x||^2", 8.74, k.c4, _agree(8.74, k.c4, 2),
                    f"KKT point {tuple(rounded(k.c4_argmin, 4))} on z = 4", kind="computed", paper_text="8.74"))
    rows.append(Row("ex3.kappa", "Ex. 3: kappa = -c1 c4", -8.7462, k.kappa, _agree(-8.7462, k.kappa, 4),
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
                    _agree(487.5263, lam_origin, 4), "a reconstruction: the printed (typo) bound 8.7462 e^4 plus a margin of 10",
                    kind="reconstruction", paper_text="487.5263"))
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
    s0 = ex.manifold.sigma_at((2.0, 2.5, math.pi))
    phi = ex.default_transient((2.0, 2.5, math.pi))
    rows.append(Row("ex3.sigma0", "Ex. 3: sigma(0) = phi(0)", [-2.0, math.pi], _num(s0), _agree([-2.0, math.pi], s0, 9),
                    "sigma = (x1 cos x3 + x2 sin x3, x3) at (2, 2.5, pi); phi(0) = (-2 cos 0, pi cos 0)",
                    kind="computed", paper_text="(-2, π)"))
    rows.append(Row("ex3.tf", "Ex. 3: t_f", math.pi / 2, phi.tf, _agree(math.pi / 2, phi.tf, 9), "first zero of cos t",
                    kind="computed", paper_text=ex.notes["paper_tf_text"][tuple(ex.initial_conditions[0])]))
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


def _rows_general():
    from . import examples
    from .simulation import simulate
    from .control import RobustController

    rows = []
    rows.append(Row("lemma1.norm_ineq", "Lemma 1 proof: ||sigma_bar_sf|| vs sqrt(lambda_min(g0 g0^T)) ||sigma - phi||",
                    "<=", ">=", False, "||g0^T e|| >= sqrt(lambda_min(g0 g0^T)) ||e||; only >= lets dV/dt <= -q||.|| conclude",
                    kind="editorial"))
    # remark on unknown initial conditions: T from dV/dt <= -c sqrt(V), c = q sqrt(2 lambda_min)
    e0, q, lmin = sp.symbols("e0 q lambda_min", positive=True)
    V0 = e0 ** 2 / 2
    c = q * sp.sqrt(2 * lmin)
    T = sp.simplify(2 * sp.sqrt(V0) / c)
    paper_T = e0 / (q * sp.sqrt(2) * sp.sqrt(lmin))
    rows.append(Row("remark2.T", "Remark 2: reaching time T", str(paper_T), str(T), sp.simplify(T - paper_T) == 0,
                    f"comparison lemma on dV/dt <= -c sqrt(V): T = 2 sqrt(V(0))/c; the paper's T is {sp.simplify(paper_T / T)} of it",
                    kind="computed"))
    rows.append(Row("eq14.sign", "Ex. 3, eq. (14): SMC without phi", "u_nom + k sigma_bar^T/||sigma_bar||",
                    "u_nom - k sigma_bar^T/||sigma_bar||", False,
                    "with +, d/dt ||sigma||^2/2 = +k||g0^T sigma|| + ...; only - makes sigma converge (as in the robust law u_rob, eq. (7))",
                    kind="editorial"))
    ex = examples.get("example3")
    x0 = ex.initial_conditions[0]
    from .control import UnitSMC
    tr = simulate(ex.manifold, UnitSMC(q=ex.q), x0, 2.0, step_check=False)
    rows.append(Row("ex3.smc_crosses_D", "Ex. 3 / Fig. 7: the green trajectory (eq. (14)) crosses D", "crosses D",
                    f"enters D at t = {tr.summary.first_unsafe_time:.4g} s" if tr.summary.entered_unsafe else "stays out of D",
                    bool(tr.summary.entered_unsafe), "with the minus sign; min signed distance to dD "
                    f"{tr.summary.min_barrier_margin:.3g}", kind="computed"))
    tr = simulate(ex.manifold, RobustController(ex.default_transient(x0), q=ex.q), x0, 2.0, step_check=False)
    rows.append(Row("ex3.robust_safe", "Ex. 3 / Fig. 7: the blue trajectory avoids D", "avoids D",
                    "avoids D" if not tr.summary.entered_unsafe else "enters D", not tr.summary.entered_unsafe,
                    f"min signed distance to dD {tr.summary.min_barrier_margin:.3g}", kind="computed"))
    rows += [Row(*fields, kind="editorial") for fields in (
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
    rows.append(Row("ex3.reaching_in_F", "Ex. 3 / Lemma 1 proof: where its inequalities hold (F_r = F = X)",
                    "the lemma states no condition on x(t); its proof argues only for x outside F_r",
                    "enters X at t = %.4g s" % enteredF if enteredF is not None else "stays outside X",
                    enteredF is None, "the book's extra condition (chapter 6, Remark 6.1: x(t) outside F_r for "
                    "t < t_f) fails: the robust trajectory clips X during the reaching phase (far from D)",
                    kind="computed"))
    return rows


_ROWS = []


def _zero_to_rounding(v, scale):
    """``v`` to 3 significant digits, or ``"0 to rounding"`` when it is a difference of two equal
    numbers of size ``scale`` that rounding alone left nonzero (its sign is then noise)."""
    v = float(v)
    return "0 to rounding" if abs(v) <= 1e-12 * max(1.0, abs(float(scale))) else f"{v:.3g}"


def _computed_rows():
    return [r.as_dict() for r in _rows_example2() + _rows_example3() + _rows_general()]


def check_rows(cache=True):
    """All rows, Example 2 first, then Example 3, then formulas and captions.

    They depend on nothing but the package's code and the machine, so they are computed once
    per process and kept on disk by :func:`ssmc.memo.cached` (keyed on the code, the library
    versions and the floating-point environment); later processes read them back.

    Parameters
    ----------
    cache : bool
        ``False`` computes every row afresh (and stores the result), whatever this process or
        the disk holds.

    Returns
    -------
    list of Row
        New objects on every call (a caller may change them).
    """
    from . import memo

    if not cache:
        _ROWS[:] = [Row(**d) for d in memo.cached("paper.check_rows", _computed_rows, refresh=True)]
    elif not _ROWS:
        _ROWS.extend(Row(**d) for d in memo.cached("paper.check_rows", _computed_rows))
    return [Row(**r.as_dict()) for r in _ROWS]


def counts_by_kind(rows=None):
    """Per kind of :data:`KINDS`: ``{"rows": n, "agree": a, "disagree": d}`` over ``rows``
    (default :func:`check_rows`).  A row without a kind in :data:`KINDS` raises ``ValueError``."""
    rows = check_rows() if rows is None else list(rows)
    out = {k: {"rows": 0, "agree": 0, "disagree": 0} for k in KINDS}
    for r in rows:
        if r.kind not in out:
            raise SSMCError(f"Row {r.id!r}: kind {r.kind!r} is not one of {KINDS}")
        c = out[r.kind]
        c["rows"] += 1
        c["agree" if r.agrees else "disagree"] += 1
    return out
