#!/usr/bin/env python
"""Recompute every number stated in "On the Notion of Safe Sliding Mode Control"
(Gomez, Cruz-Ancona, Fridman) and check its formulas against the paper's own
definitions.

Standalone and deterministic: only numpy / scipy / sympy, no randomness without a
fixed seed, and no I/O other than stdout.

    python dev/paper_recompute.py

Naming: the LaTeX source numbers its examples in order of appearance:
  Example 1 = ex:Jaya_ex (Sec. III, the 2-D set-up),
  Example 2 = ex:ex_Jaya_rev (Sec. IV, the same system with a controller),
  Example 3 = ex:OngCortes (Sec. IV, unicycle with drift).
Figures: 1 sssd, 2 sets, 3 unsafe_set, 4 example1_time, 5 example1_states,
         6 ex_ong_time, 7 ex_ong_states.
"""
import math

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize

np.set_printoptions(precision=6, suppress=True)
E4 = math.exp(-4.0)            # epsilon = e^{-4} (value of -B outside X)

ROWS = []                      # (id, paper value, recomputed value, verdict)


def row(key, paper, ours, verdict):
    ROWS.append((key, str(paper), str(ours), verdict))


def section(title):
    ROWS.append((None, title, "", ""))


def fmt(x, d=6):
    if isinstance(x, (tuple, list, np.ndarray)):
        return "(" + ", ".join(fmt(v, d) for v in x) + ")"
    return f"{float(x):.{d}g}"


def ok(cond):
    return "OK" if cond else "MISMATCH"


def kkt_check(fobj, gobj, hess_f, hess_g, x):
    """Equality-constrained KKT at x: grad f = nu grad g; second-order test of the
    Lagrangian Hessian on the tangent space of {g = 0}."""
    gf, gg = fobj(x), gobj(x)
    nu = float(gf @ gg / (gg @ gg))
    resid = float(np.linalg.norm(gf - nu * gg))
    HL = hess_f(x) - nu * hess_g(x)
    # orthonormal basis of the tangent space (null space of gg^T)
    _, _, vt = np.linalg.svd(gg.reshape(1, -1))
    Z = vt[1:].T
    eig = np.linalg.eigvalsh(Z.T @ HL @ Z)
    return nu, resid, eig


# =============================================================================
# Examples 1 / 2 : 2-D system
# =============================================================================
section("EXAMPLES 1/2  (2-D, V = x1^2 + x1 x2 + x2^2, X = (1,3)x(-1,1), D = {x in X: h < 4})")
x1, x2 = sp.symbols("x1 x2", real=True)
lam1, kap1 = 1000, sp.Rational(-7, 10)
V1 = x1**2 + x1 * x2 + x2**2
h1 = 1 / (1 - (x1 - 2)**2) + 1 / (1 - x2**2)
W_in = V1 + lam1 * (sp.exp(-h1) - sp.exp(-4)) + kap1      # inside X
W_out = V1 - lam1 * sp.exp(-4) + kap1                     # outside X
f1 = sp.Matrix([x2, -((sp.Rational(4, 5) + sp.Rational(1, 5) * sp.exp(-100 * sp.Abs(x2)))
                       * sp.tanh(10 * x2) + x2) - x1])

# --- c1, c2 --------------------------------------------------------------
P = np.array([[1.0, 0.5], [0.5, 1.0]])
c1_e1, c2_e1 = np.linalg.eigvalsh(P)
row("E1.c1 (V >= c1|x|^2)", "not stated", fmt(c1_e1), "= 1/2 (eig of P)")
row("E1.c2 (V <= c2|x|^2)", "not stated", fmt(c2_e1), "= 3/2")

# --- c3 = max over boundary of X of |x|^2 --------------------------------
edges = []
tt = np.linspace(0, 1, 200001)
edges.append(np.c_[1 + 2 * tt, -np.ones_like(tt)])
edges.append(np.c_[1 + 2 * tt, np.ones_like(tt)])
edges.append(np.c_[np.ones_like(tt), -1 + 2 * tt])
edges.append(np.c_[3 * np.ones_like(tt), -1 + 2 * tt])
bX = np.vstack(edges)
c3_e1 = float(np.max(np.sum(bX**2, 1)))
row("E1.c3 = max_{dX}|x|^2", "not stated", fmt(c3_e1), "= 10 at corners (3,+-1)")

# --- c4 = min over boundary of D of |x|^2 ---------------------------------
# dD = {h = 4} (h -> inf at dX so [D] is inside X).  Parametrise by v = x2:
# 1/(1-u^2) = 4 - 1/(1-v^2) needs v^2 < 2/3; the branch nearest the origin is u < 0.
def e1_u_of_v(v):
    r = 4 - 1 / (1 - v**2)
    return -math.sqrt(1 - 1 / r)


vv = np.linspace(-math.sqrt(2 / 3) + 1e-9, math.sqrt(2 / 3) - 1e-9, 400001)
uu = -np.sqrt(1 - 1 / (4 - 1 / (1 - vv**2)))
n2 = (2 + uu)**2 + vv**2
i = int(np.argmin(n2))
c4_e1_grid = float(n2[i])
c4_e1_closed = 14 / 3 - 4 * math.sqrt(2 / 3)            # v = 0, u = -sqrt(2/3)
xstar_e1 = np.array([2 - math.sqrt(2 / 3), 0.0])
# constrained optimisation (SLSQP) from several starts + KKT
hnum = lambda x: 1 / (1 - (x[0] - 2)**2) + 1 / (1 - x[1]**2)
best = None
for s0 in [(1.2, 0.0), (1.3, -0.4), (1.3, 0.4), (1.5, -0.6), (1.5, 0.6)]:
    r = minimize(lambda x: x @ x, np.array(s0), method="SLSQP",
                 constraints=[{"type": "eq", "fun": lambda x: hnum(x) - 4}],
                 bounds=[(1.0001, 2.0), (-0.9999, 0.9999)], options={"ftol": 1e-15, "maxiter": 1000})
    if r.success and abs(hnum(r.x) - 4) < 1e-10 and (best is None or r.fun < best.fun):
        best = r
grad_f = lambda x: 2 * x
grad_h = lambda x: np.array([2 * (x[0] - 2) / (1 - (x[0] - 2)**2)**2, 2 * x[1] / (1 - x[1]**2)**2])
hess_f = lambda x: 2 * np.eye(2)
def hess_h(x):
    u, v = x[0] - 2, x[1]
    d = lambda w: (2 * (1 - w**2) + 8 * w**2) / (1 - w**2)**3
    return np.diag([d(u), d(v)])
nu, res_k, eig_k = kkt_check(grad_f, grad_h, hess_f, hess_h, xstar_e1)
row("E1.c4 = min_{dD}|x|^2 closed form 14/3-4sqrt(2/3)", "not stated (kappa=-0.7 implies c4~1.4)",
    fmt(c4_e1_closed, 10), "at x*=(2-sqrt(2/3),0)")
row("E1.c4 grid over dD / SLSQP", "", f"{c4_e1_grid:.10g} / {best.fun:.10g} at {fmt(best.x)}",
    ok(abs(c4_e1_grid - c4_e1_closed) < 1e-9 and abs(best.fun - c4_e1_closed) < 1e-9))
row("E1.c4 KKT at x* (nu, |resid|, tangent Hess eig)", "",
    f"nu={nu:.6g}, resid={res_k:.1e}, eig={fmt(eig_k)}", ok(res_k < 1e-10 and np.all(eig_k > 0)))

lam_bound_e1 = (c2_e1 * c3_e1 - c1_e1 * c4_e1_closed) / E4
kap_e1 = -c1_e1 * c4_e1_closed
row("E1.lambda bound (c2c3-c1c4)/e^-4", "lambda = 1000", fmt(lam_bound_e1), ok(1000 > lam_bound_e1))
row("E1.kappa = -c1c4", "-0.7", fmt(kap_e1, 8),
    "rounded; -0.7 > -c1c4 by 3.4e-4 (still W0>0 on dD, see next)")
# W0 > 0 on [D]  (D in D0 = {W0>0}) and W0 < 0 on dX
Vnum = lambda x: x[..., 0]**2 + x[..., 0] * x[..., 1] + x[..., 1]**2
xx_dD = np.c_[2 + uu, vv]
minV_dD = float(np.min(Vnum(xx_dD)))
row("E1.min V on dD ; min W0 on dD = minV-0.7", "W0>0 on D0 (Ass.1)",
    f"{minV_dD:.6g} ; {minV_dD - 0.7:.6g}", ok(minV_dD - 0.7 > 0))
maxW_dX = float(np.max(Vnum(bX))) - 1000 * E4 - 0.7
row("E1.max W0 on dX", "<0 needed", fmt(maxW_dX), ok(maxW_dX < 0))

# --- directional derivative -------------------------------------------------
dW_e2 = sp.diff(W_in, x2)
paper_dW = x1 + 2 * x2 - 2 * lam1 * x2 * sp.exp(-h1) / (x2**2 - 1)**2
diff_sym = sp.simplify(dW_e2 - paper_dW)
row("E1.grad W0 . e2 (sympy vs paper, inside X)", "x1+2x2-2lam x2 e^-h/(x2^2-1)^2",
    f"difference = {diff_sym}", ok(diff_sym == 0))
row("E1.grad W0 . e2 outside X", "x1+2x2", str(sp.diff(W_out, x2)), ok(sp.diff(W_out, x2) == x1 + 2 * x2))

# --- sigma = 0 (exterior formula) meets dX ----------------------------------
pts = []
for (xa, xb) in [((1, 3), (-1, -1)), ((1, 3), (1, 1)), ((1, 1), (-1, 1)), ((3, 3), (-1, 1))]:
    if xa[0] == xa[1]:                       # vertical edge x1 = const
        x2s = -xa[0] / 2
        if -1 <= x2s <= 1:
            pts.append((xa[0], x2s))
    else:                                    # horizontal edge x2 = const
        x1s = -2 * xb[0]
        if 1 <= x1s <= 3:
            pts.append((x1s, xb[0]))
Wout_f = sp.lambdify((x1, x2), W_out)
row("E1.{sigma=0} cap dX", "(2,-1), (1,-1/2)", str(pts), ok(sorted(pts) == sorted([(2, -1), (1, -0.5)])))
for p in pts:
    row(f"E1.W0{p}", "-16.0156" if p == (2, -1) else "not stated", fmt(Wout_f(*p), 8), "")
eta = -Wout_f(2, -1)
row("E1.eta", "16.0156", fmt(eta, 8), ok(abs(eta - 16.0156) < 5e-5))

# --- interior branch of {sigma=0} in the corner triangle, and W0 along it ---
sig_in = sp.lambdify((x1, x2), paper_dW, "numpy")
W_in_f = sp.lambdify((x1, x2), W_in, "numpy")
g0_in = sp.lambdify((x1, x2), sp.diff(paper_dW, x2), "numpy")     # g0 = d sigma/dx . g
gradW = [sp.diff(W_in, x1), sp.diff(W_in, x2)]
a_in_expr = gradW[0] * f1[0] + gradW[1] * f1[1]
a_in = sp.lambdify((x1, x2), a_in_expr, "numpy")
br = []
for v in np.linspace(-0.99999, -0.50001, 4001):
    lo, hi = 1 + 1e-12, -2 * v - 1e-12
    if sig_in(lo, v) < 0 < sig_in(hi, v):
        br.append((brentq(lambda s: sig_in(s, v), lo, hi, xtol=1e-14), v))
br = np.array(br)
Wbr = W_in_f(br[:, 0], br[:, 1])
row("E1.max W0 on interior SSM branch (corner), grid x2<=-0.99999", "branch must be in X\\F: W0 <= -eta",
    f"{Wbr.max():.8g} (eta={eta:.6g})", ok(Wbr.max() <= -eta))
row("E1.sup W0 on corner branch (limit at (2,-1))", "-eta", fmt(Wout_f(2, -1), 8),
    "so eta <= 16.0156 is forced (paper's choice is the largest admissible)")
row("E1.g0 = dsigma/dx2 on that branch (min,max)", "non-singular", fmt((g0_in(br[:, 0], br[:, 1]).min(),
    g0_in(br[:, 0], br[:, 1]).max())), ok(np.all(g0_in(br[:, 0], br[:, 1]) > 0)))
abr = a_in(br[:, 0], br[:, 1])
row("E1.max grad W0.f on interior SSM branch", "<0 (Sec IV claim)", fmt(abr.max()), ok(abr.max() < 0))
# exterior part of SSM: x1 = -2 x2  ->  grad V . f = -3 x2^2
row("E1.grad W0.f on exterior SSM x1=-2x2", "<0", "-3 x2^2 (symbolic)",
    ok(sp.simplify((sp.diff(V1, x1) * f1[0] + sp.diff(V1, x2) * f1[1]).subs(x1, -2 * x2) + 3 * x2**2) == 0))

# --- the other (closed) branch in x2 > 0 : must lie in F ----------------------
loop = []
for u1 in np.linspace(1.0001, 2.9999, 4000):
    vs = np.linspace(1e-6, 0.999999, 8001)
    sv = sig_in(u1, vs)
    for k in np.nonzero(np.sign(sv[:-1]) != np.sign(sv[1:]))[0]:
        loop.append((u1, brentq(lambda s: sig_in(u1, s), vs[k], vs[k + 1], xtol=1e-14)))
loop = np.array(loop)
Wl = W_in_f(loop[:, 0], loop[:, 1])
hl = 1 / (1 - (loop[:, 0] - 2)**2) + 1 / (1 - loop[:, 1]**2)
arc = loop[Wl <= -eta]
row("E1.closed sigma=0 loop: min W0 (must be > -eta to lie in F)", "loop in F (Fig.3 right)",
    f"{Wl.min():.8g} at {fmt(loop[int(np.argmin(Wl))])} (exact roots on 4000 x1-lines)", ok(Wl.min() > -eta))
if len(arc):
    harc = 1 / (1 - (arc[:, 0] - 2)**2) + 1 / (1 - arc[:, 1]**2)
    row("E1.spurious SSM arc {sigma=0, W0<=-eta} on the loop", "S_sf connected (Ass.2)",
        f"x1 in [{arc[:, 0].min():.4f},{arc[:, 0].max():.4f}], x2 in [{arc[:, 1].min():.4f},{arc[:, 1].max():.4f}],"
        f" h>={harc.min():.3f}", "S_sf NOT connected for any eta<=16.0156")
    aarc = a_in(arc[:, 0], arc[:, 1])
    row("E1.grad W0.f on spurious arc (min,max)", "dW0/dt=grad W0.f<0 on S_sf (Sec.IV)", fmt((aarc.min(), aarc.max())),
        "POSITIVE: claim fails there (also Ass.1 item 4, b=0)" if aarc.min() > 0 else "")
row("E1.closed loop: fraction of points inside D (h<4)", "'a subset belongs to D'",
    f"{np.mean(hl < 4):.4f}", "part in D, part in X\\D")
row("E1.closed loop: points with W0<=0 (outside D0) and grad W0.f>=0", "Ass.1(4) needs <0 off D0",
    f"{int(np.sum((Wl <= 0) & (a_in(loop[:, 0], loop[:, 1]) >= 0)))} of {len(loop)}",
    "b=0 there so u_nom=0 and dW0/dt=a>=0" if np.any((Wl <= 0) & (a_in(loop[:, 0], loop[:, 1]) >= 0)) else "")
# P.1 is vacuous: sigma takes the phi values inside D as well
Dg1 = np.linspace(1.0005, 2.9995, 1201)
Dg2 = np.linspace(-0.9995, 0.9995, 1201)
G1, G2 = np.meshgrid(Dg1, Dg2)
HD = 1 / (1 - (G1 - 2)**2) + 1 / (1 - G2**2)
SD = sig_in(G1, G2)[HD < 4]
row("E1.range of sigma over D (P.1 / Lemma-1 safety argument)", "sigma=phi in Sigma => x not in D",
    f"[{SD.min():.4g}, {SD.max():.4g}]", "Sigma=R outside X; phi values (0..6.5) are also taken inside D")
x2root = brentq(lambda s: sig_in(2.0, s), 1e-6, 0.05)
row("E1.sample point of {grad W0.e2=0} in D", "exists", f"(2, {x2root:.6g}), h={float(hnum([2, x2root])):.4g}", "OK")

# --- initial conditions, alpha, t_f -------------------------------------------
def in_X_e1(p):
    return 1 < p[0] < 3 and -1 < p[1] < 1


def sigma_e1(p):
    return float(sig_in(*p)) if in_X_e1(p) else p[0] + 2 * p[1]


def first_zero(alpha, beta):
    """exact first positive zero of alpha + alpha cos t + beta sin t
    = 2 cos(t/2) (alpha cos(t/2) + beta sin(t/2))."""
    th = math.atan(-alpha / beta) if beta != 0 else math.pi / 2
    if th <= 0:
        th += math.pi
    return min(math.pi, 2 * th)


phi = lambda t, a, b: a + a * np.cos(t) + b * np.sin(t)
ics = [((3.5, 1.5), (3, -1), 2.5), ((2, 1), (2, 2), math.pi), ((2.5, 1.25), (2.5, 0.75), math.pi)]
for x0, (al, be), tfp in ics:
    s0 = sigma_e1(x0)
    tf = first_zero(al, be)
    # brute-force confirmation of the first zero
    tg = np.linspace(1e-9, 2 * math.pi, 2000001)
    pg = phi(tg, al, be)
    kz = np.nonzero(np.sign(pg[:-1]) != np.sign(pg[1:]))[0][0]
    tf_num = brentq(lambda t: phi(t, al, be), tg[kz], tg[kz + 1], xtol=1e-15)
    onb = (1 <= x0[0] <= 3 and -1 <= x0[1] <= 1) and not in_X_e1(x0)
    row(f"E2.x0={x0}: in X? on dX?", "", f"in X={in_X_e1(x0)}, on dX={onb}", "")
    row(f"E2.x0={x0}: sigma(0), sigma(0)/2", f"alpha={al}", f"{s0:.6g}, {s0 / 2:.6g}", ok(abs(s0 / 2 - al) < 1e-12))
    row(f"E2.x0={x0}: phi(0)=2alpha vs sigma(0)", "phi(0)=sigma(0) (P.2)", f"{2 * al:.6g} vs {s0:.6g}",
        ok(abs(2 * al - s0) < 1e-12))
    row(f"E2.(a,b)=({al},{be}): first zero t_f", fmt(tfp), f"{tf:.10g} (brentq {tf_num:.10g})",
        ok(abs(tf - tfp) < 1e-9))
    row(f"E2.(a,b)=({al},{be}): phi(paper t_f)", "0", f"{phi(tfp, al, be):.4e}", ok(abs(phi(tfp, al, be)) < 1e-9))
# what would be consistent for the first IC
al_c = 6.5 / 2
row("E2.x0=(3.5,1.5): consistent alpha=3.25, beta=-1 -> t_f", "", f"{first_zero(al_c, -1):.8g}", "")
row("E2.beta giving t_f=2.5 with alpha=3.25", "", f"{-al_c / math.tan(1.25):.8g}", "")
row("E2.ICs with x1+2x2=6 (alpha=3)", "", "e.g. (3.5,1.25), (3,1.5)", "")
row("Fig.4 caption IC (3.5,-2.5): sigma(0)", "text says x0=(3.5,1.5)", f"{sigma_e1((3.5, -2.5)):.6g}",
    "caption/text MISMATCH")

# --- Remark 2 time T for the inconsistent IC (3.5,1.5), phi(0)=6 -------------
q2, g0e = 0.5, 2.0
e0 = abs(6.5 - 6.0)
T_true = e0 / (q2 * math.sqrt(g0e**2))
T_paper = e0 / (q2 * math.sqrt(2) * math.sqrt(g0e**2))
row("Rem.2 T for x0=(3.5,1.5), alpha=3 (|sigma(0)-phi(0)|=0.5, q=0.5, g0=2)",
    f"{T_paper:.6g} (|sigma-phi| read) / {2 * T_paper:.6g} (|sigma_bar_sf| read)",
    fmt(T_true), "paper factor sqrt2 too small")

# --- ideal reaching trajectories: sigma(x(t)) == phi(t) exactly -------------
# DAE x1' = x2, sigma(x) = phi(t)  ->  x2' = (phi' - sigma_x1 x2) / sigma_x2.
# sigma = grad W0 . g everywhere (interior formula in X, x1+2x2 outside).
sx1_in = sp.lambdify((x1, x2), sp.diff(paper_dW, x1))
sx2_in = sp.lambdify((x1, x2), sp.diff(paper_dW, x2))
hnum_s = sp.lambdify((x1, x2), h1)


def e2_ideal(x0, al, be):
    tf = first_zero(al, be)

    def rhs(t, y):
        dphi = -al * math.sin(t) + be * math.cos(t)
        gx1, gx2 = (sx1_in(*y), sx2_in(*y)) if in_X_e1(y) else (1.0, 2.0)
        return [y[1], (dphi - gx1 * y[1]) / gx2]
    sol = solve_ivp(rhs, (0, tf), list(x0), rtol=1e-11, atol=1e-13, max_step=1e-3, dense_output=True)
    ts = np.linspace(0, tf, 20001)
    Y = sol.sol(ts).T
    ins = np.array([in_X_e1(p) for p in Y])
    drift = max(abs(sigma_e1(p) - phi(t, al, be)) for p, t in zip(Y, ts))
    Wv = np.array([W_in_f(*p) if in_X_e1(p) else -np.inf for p in Y])
    hv = np.array([hnum_s(*p) if in_X_e1(p) else np.inf for p in Y])
    return ts, Y, ins, Wv, hv, drift, tf


for x0, al, be in [((3.5, 1.5), 3.25, -1), ((3.5, 1.25), 3, -1), ((3, 1.5), 3, -1), ((2, 1), 2, 2),
                   ((2.5, 1.25), 2.5, 0.75)]:
    ts, Y, ins, Wv, hv, drift, tf = e2_ideal(x0, al, be)
    txt = f"enters X={bool(ins.any())}"
    if ins.any():
        txt += (f" t in [{ts[ins].min():.4f},{ts[ins].max():.4f}], max W0 in X={Wv.max():.4f}"
                f" (>-eta => in F), min h={hv.min():.4g}")
    txt += f"; x(t_f)={fmt(Y[-1], 5)}, |sigma-phi|<={drift:.1e}"
    verdict = "OK (stays outside X)" if not ins.any() else (
        "passes through F (not D)" if Wv.max() > -eta and hv.min() >= 4 else "check")
    row(f"E2.ideal sigma==phi path x0={x0}, (a,b)=({al},{be})", "outside F_r, D avoided", txt, verdict)

# =============================================================================
# Example 3 : unicycle with drift
# =============================================================================
section("EXAMPLE 3  (unicycle, V = |x|^2/2, X = (1,3)x(1,3)x(pi/2-1,pi/2+1), D = {x in X: z<4})")
y1, y2, y3 = sp.symbols("x1 x2 x3", real=True)
Y = sp.Matrix([y1, y2, y3])
V3 = (y1**2 + y2**2 + y3**2) / 2
z3 = 1 / (1 - (y1 - 2)**2) + 1 / (1 - (y2 - 2)**2) + 1 / (1 - (y3 - sp.pi / 2)**2)
B3 = sp.exp(-z3) - sp.exp(-4)
f3 = sp.Matrix([0, -y2, 0])
g3 = sp.Matrix([[sp.cos(y3), 0], [sp.sin(y3), 0], [0, 1]])
lam3_p, kap3_p = 487.5263, -8.7462
c1p, c2p, c3p, c4p = 1, 2, 24.6, 8.74

c1_e3 = c2_e3 = 0.5
row("E3.c1, c2 (V=|x|^2/2)", "c1=1, c2=2", f"{c1_e3}, {c2_e3}", "MISMATCH")
c3_e3 = 18 + (math.pi / 2 + 1)**2
row("E3.c3 = max_{dX}|x|^2", "24.6", fmt(c3_e3, 8), ok(abs(c3_e3 - 24.6) < 0.05) + " (rounded)")

ac = np.array([2.0, 2.0, math.pi / 2])
zf = lambda x: float(np.sum(1 / (1 - (x - ac)**2)))
best3 = None
for s in np.linspace(-0.8, 0.8, 5):
    for t in np.linspace(-0.8, 0.8, 5):
        for r in np.linspace(-0.8, 0.8, 5):
            res = minimize(lambda x: x @ x, ac + np.array([s, t, r]), method="SLSQP",
                           constraints=[{"type": "eq", "fun": lambda x: zf(x) - 4}],
                           bounds=[(a_ - 0.9999, a_ + 0.9999) for a_ in ac],
                           options={"ftol": 1e-15, "maxiter": 1000})
            if res.success and abs(zf(res.x) - 4) < 1e-10 and (best3 is None or res.fun < best3.fun):
                best3 = res
x3s = best3.x
grad_z = lambda x: 2 * (x - ac) / (1 - (x - ac)**2)**2
def hess_z(x):
    w = x - ac
    return np.diag((2 * (1 - w**2) + 8 * w**2) / (1 - w**2)**3)
_nu0 = float((2 * x3s) @ grad_z(x3s) / (grad_z(x3s) @ grad_z(x3s)))
def _kkt_jac(w):
    J = np.zeros((4, 4))
    J[:3, :3] = 2 * np.eye(3) - w[3] * hess_z(w[:3])
    J[:3, 3] = -grad_z(w[:3])
    J[3, :3] = grad_z(w[:3])
    return J
_sol = np.r_[x3s, _nu0]
for _ in range(20):                       # plain Newton on the KKT system
    _F = np.r_[2 * _sol[:3] - _sol[3] * grad_z(_sol[:3]), zf(_sol[:3]) - 4]
    if np.linalg.norm(_F) < 1e-15:
        break
    _sol = _sol - np.linalg.solve(_kkt_jac(_sol), _F)
x3s = _sol[:3]
nu3, res3, eig3 = kkt_check(lambda x: 2 * x, grad_z, lambda x: 2 * np.eye(3), hess_z, x3s)
# global check: dD is star-shaped about the centre in u-coordinates (z increases along rays)
golden = (1 + 5**0.5) / 2
N = 200000
kk = np.arange(N) + 0.5
th = np.arccos(1 - 2 * kk / N)
ph = 2 * math.pi * kk / golden
dirs = np.c_[np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]
# vectorised bisection for speed
lo = np.zeros(N)
hi = 1 / np.max(np.abs(dirs), 1) - 1e-12
for _ in range(60):
    mid = (lo + hi) / 2
    val = np.sum(1 / (1 - (mid[:, None] * dirs)**2), 1) - 4
    lo = np.where(val < 0, mid, lo)
    hi = np.where(val < 0, hi, mid)
pts3 = ac + ((lo + hi) / 2)[:, None] * dirs
n3 = np.sum(pts3**2, 1)
row("E3.c4 = min_{dD}|x|^2 (SLSQP 125 starts + Newton on KKT)", "8.74 (kappa uses 8.7462)",
    f"{float(x3s @ x3s):.10g} at {fmt(x3s, 8)}", "MISMATCH")
row("E3.c4 KKT (nu, |resid|, tangent Hess eig)", "", f"nu={nu3:.6g}, resid={res3:.1e}, eig={fmt(eig3)}",
    ok(res3 < 1e-8 and np.all(eig3 > 0)))
row("E3.c4 global check: 2e5 rays over dD", "", f"min={n3.min():.8g}", ok(n3.min() >= float(x3s @ x3s) - 1e-9))
c4_e3 = float(x3s @ x3s)
c4_guess = 8 + (math.pi / 2 - 1 / math.sqrt(2))**2
row("E3.|x|^2 at dD point (2,2,pi/2-1/sqrt2) (x3-axis only)", "8.74 / 8.7462", fmt(c4_guess, 8),
    "likely origin of paper's c4 (not the minimum)")
row("E3.max_{dD}|x|^2 (for reference)", "", fmt(n3.max(), 8), "")

# lambda bounds
lb_printed_paper = (c2p * c4p - c1p * c4p) / E4
lb_printed_paper2 = (c2p * 8.7462 - c1p * 8.7462) / E4
lb_sec4_paper = (c2p * c3p - c1p * c4p) / E4
lb_sec4_true = (c2_e3 * c3_e3 - c1_e3 * c4_e3) / E4
row("E3.lambda: printed (c2c4-c1c4)/e^-4, paper consts c4=8.74", "487.5263 >", fmt(lb_printed_paper, 8),
    "holds but formula is a typo")
row("E3.lambda: printed formula, c4=8.7462", "", fmt(lb_printed_paper2, 10), "")
row("E3.lambda: 8.7462 e^4 + 10", "487.5263", fmt(8.7462 / E4 + 10, 10), ok(abs(8.7462 / E4 + 10 - 487.5263) < 5e-5)
    + " <- reproduces exactly")
row("E3.lambda: Sec.IV (c2c3-c1c4)/eps, paper consts", "487.5263 >", fmt(lb_sec4_paper, 8),
    ok(487.5263 > lb_sec4_paper))
row("E3.lambda: Sec.IV (c2c3-c1c4)/eps, true consts", "487.5263 >", fmt(lb_sec4_true, 8),
    ok(487.5263 > lb_sec4_true))
row("E3.kappa = -c1c4", "-8.7462 (= -1*8.7462; 8.74 printed)", fmt(-c1_e3 * c4_e3, 8), "MISMATCH")

# D in D0 = {W0 > 0}? with paper's lambda/kappa
W3_in = lambda x: 0.5 * np.sum(x**2, -1) + lam3_p * (np.exp(-np.sum(1 / (1 - (x - ac)**2), -1)) - E4) + kap3_p
minW_dD = float(np.min(W3_in(pts3)))
row("E3.min W0 on dD (paper lam,kappa) = min|x|^2/2+kappa", ">0 needed (D in D0)", fmt(minW_dD, 8),
    ok(minW_dD > 0))
# fraction of D where W0 <= 0, on a regular grid in u-coordinates
gg = np.linspace(-0.995, 0.995, 121)
U = np.stack(np.meshgrid(gg, gg, gg, indexing="ij"), -1).reshape(-1, 3)
zU = np.sum(1 / (1 - U**2), 1)
inD = zU < 4
Wg = W3_in(U + ac)
row("E3.fraction of D (grid) with W0<=0, paper consts", "0 (Ass.1 item 1)", f"{np.mean(Wg[inD] <= 0):.4f}",
    ok(not np.any(Wg[inD] <= 0)))
minW_D = float(np.min(Wg[inD]))
row("E3.min W0 over D (grid), paper consts", ">0", fmt(minW_D), ok(minW_D > 0))
# true constants, lambda = 487.5263
kap_true = -c1_e3 * c4_e3
W3_true = lambda x, lam: 0.5 * np.sum(x**2, -1) + lam * (np.exp(-np.sum(1 / (1 - (x - ac)**2), -1)) - E4) + kap_true
row("E3.min W0 on dD with true kappa (ray sample)", ">=0", fmt(float(np.min(W3_true(pts3, lam3_p))), 6),
    "OK (exactly 0 at the c4 minimiser)")
maxW_dX_paper = 0.5 * c3_e3 - lam3_p * E4 + kap3_p
maxW_dX_true = 0.5 * c3_e3 - lam3_p * E4 + kap_true
row("E3.max W0 on dX (paper lam, paper kappa)", "<0 needed", fmt(maxW_dX_paper), ok(maxW_dX_paper < 0))
row("E3.max W0 on dX (paper lam, true kappa)", "<0 needed", fmt(maxW_dX_true), ok(maxW_dX_true < 0))

lam_corr = lb_sec4_true + 10.0          # paper-style "+10" margin on the corrected bound
maxW_dX_corr = 0.5 * c3_e3 - lam_corr * E4 + kap_true
Wc = W3_true(U + ac, lam_corr)
row("E3.corrected variant: lambda=bound+10, kappa=-c1c4", "", f"lambda={lam_corr:.6f}, kappa={kap_true:.6f}", "")
row("E3.corrected: max W0 on dX ; min W0 over D (grid)", "<0 ; >0",
    f"{maxW_dX_corr:.6g} ; {float(np.min(Wc[inD])):.6g}", ok(maxW_dX_corr < 0 and np.min(Wc[inD]) > 0))

# sigma(0), phi(0), t_f
x0_3 = np.array([2, 2.5, math.pi])
inX3 = lambda p: (1 < p[0] < 3) and (1 < p[1] < 3) and (math.pi / 2 - 1 < p[2] < math.pi / 2 + 1)
sig3 = lambda p: np.array([p[0] * math.cos(p[2]) + p[1] * math.sin(p[2]), p[2]])
row("E3.x0=(2,2.5,pi) in X?", "outside F=X", str(inX3(x0_3)), ok(not inX3(x0_3)))
row("E3.sigma(0) vs phi(0)=(-2,pi)", "equal", fmt(sig3(x0_3)), ok(np.allclose(sig3(x0_3), [-2, math.pi])))
row("E3.t_f (first zero of phi=(-2cos t, pi cos t))", "pi/2", fmt(math.acos(0)), "OK")

# symbolic gradients
gB = sp.Matrix([B3]).jacobian(Y) * g3
zx = [sp.diff(z3, v) for v in (y1, y2, y3)]
paper_gB = sp.Matrix([[-zx[0] * sp.exp(-z3) * sp.cos(y3) - zx[1] * sp.exp(-z3) * sp.sin(y3),
                       zx[2] * sp.exp(-z3)]])
d1 = sp.expand(gB[0] - paper_gB[0])
d2 = sp.expand(gB[1] + paper_gB[1])
row("E3.gradB.g component 1 (sympy - paper)", "", str(d1), ok(d1 == 0))
row("E3.gradB.g component 2: sympy = -(paper)", "+dz/dx3 e^-z", f"sympy = -dz/dx3 e^-z ({d2 == 0})",
    "SIGN ERROR" if d2 == 0 else "?")
# zero set of grad B . g in X
solz = sp.solve([sp.diff(z3, y3)], [y3], dict=True)
c1_on = gB[0].subs(y3, sp.pi / 2)
row("E3.{gradB.g=0} in X", "{x3=pi/2}", f"x3 solutions {solz}; comp1|x3=pi/2 = {sp.factor(c1_on)}",
    "zero set is {x2=2, x3=pi/2} (a line), not the plane")
gBf = (sp.Matrix([B3]).jacobian(Y) * f3)[0]
row("E3.gradB.f", "dz/dx2 e^-z x2", str(sp.expand(gBf - zx[1] * sp.exp(-z3) * y2)) + " (difference)",
    ok(sp.expand(gBf - zx[1] * sp.exp(-z3) * y2) == 0))
gBf_num = sp.lambdify((y1, y2, y3), gBf)
row("E3.gradB.f at (2,2.5,pi/2) (on the plane x3=pi/2, x2!=2)", "0 claimed on {x3=pi/2}",
    fmt(gBf_num(2, 2.5, math.pi / 2)), "nonzero >0: plane claim false; CBF cond. (ii) OK only on the line")
gV = (sp.Matrix([V3]).jacobian(Y) * g3)
row("E3.gradV.g", "(cos x3 x1 + sin x3 x2, x3)", str(list(gV)), ok(sp.simplify(gV[0] - (sp.cos(y3) * y1 + sp.sin(y3) * y2)) == 0 and gV[1] == y3))
solV = sp.solve([gV[0], gV[1]], [y1, y3], dict=True)
row("E3.{gradV.g=0}", "{x1=x3=0} cap D = empty", str(solV), "zero set is the x2-axis (nonempty); only its cap with D is empty")
g0_3 = (sp.Matrix(list(gV)).jacobian(Y) * g3).applyfunc(sp.simplify)
row("E3.g0 = dsigma/dx g (outside X)", "non-singular", f"{g0_3.tolist()}, det={sp.simplify(g0_3.det())}", "OK")
row("E3.grad V.f on S_sf={x1=x3=0}", "<0", str(sp.simplify((sp.Matrix([V3]).jacobian(Y) * f3)[0])), "= -x2^2 OK")
# Delta_g bounds
x3g = np.linspace(-math.pi, math.pi, 200001)
epsv = np.max(0.5 * np.abs(np.cos(x3g)))
muv = np.min(np.minimum(0.5 * np.cos(x3g), 0))
row("E3.eps = sup|Delta_g|", "not stated", fmt(epsv), "eps=0.5 <1")
row("E3.mu = inf lambda_min(sym Delta_g)", "mu=-0.5", fmt(muv), ok(abs(muv + 0.5) < 1e-9) + " (tight at x3=pi = x0)")
# disturbance channel
t_ = np.linspace(0, 2 * math.pi / 10, 100001)
d_ = 5 * np.abs(np.sin(10 * t_))
row("E3.delta=-5sin10t in channel 1 or 2 only: max|delta|", "rho=5", fmt(d_.max()), "OK")
row("E3.delta in both channels: max|delta|", "rho=5", fmt(math.sqrt(2) * d_.max()), "VIOLATES rho=5")
# ideal reaching trajectory sigma == phi
def e3_rhs(t, y):
    X1, X2 = y
    x3 = math.pi * math.cos(t)
    w = -math.pi * math.sin(t)
    c, s = math.cos(x3), math.sin(x3)
    v = 2 * math.sin(t) + X2 * s - (X2 * c - X1 * s) * w     # phi1' = 2 sin t
    return [c * v, -X2 + s * v]
sol3 = solve_ivp(e3_rhs, (0, math.pi / 2), [2, 2.5], rtol=1e-12, atol=1e-14, dense_output=True)
ts = np.linspace(0, math.pi / 2, 20001)
Xs = np.vstack([sol3.sol(ts), math.pi * np.cos(ts)]).T
inX_path = np.array([inX3(p) for p in Xs])
cons = np.max(np.abs(Xs[:, 0] * np.cos(Xs[:, 2]) + Xs[:, 1] * np.sin(Xs[:, 2]) + 2 * np.cos(ts)))
zpath = np.array([zf(p) if inX3(p) else np.inf for p in Xs])
row("E3.ideal sigma==phi path (sigma=gradV.g) enters X?", "must stay outside F=X",
    f"{bool(inX_path.any())}" + (f" for t in [{ts[inX_path].min():.4f},{ts[inX_path].max():.4f}], min z={zpath.min():.4f}"
                                if inX_path.any() else "") + f"; x(t_f)={fmt(Xs[-1], 4)}, drift {cons:.1e}",
    "clips a corner of X=F; D (z<4) avoided" if inX_path.any() and zpath.min() >= 4 else ok(not inX_path.any()))
# P.1 vacuity in Ex 3: sigma = (x1 cos x3 + x2 sin x3, x3) over D covers values of phi too
PD = U[inD] + ac
s1D = PD[:, 0] * np.cos(PD[:, 2]) + PD[:, 1] * np.sin(PD[:, 2])
s2D = PD[:, 2]
hits = 0
for tq in np.linspace(0, math.pi / 2, 2001):
    msk = np.abs(s2D - math.pi * math.cos(tq)) < 0.01
    hits += bool(msk.any() and s1D[msk].min() <= -2 * math.cos(tq) <= s1D[msk].max())
row("E3.sigma(D) (gradV.g over D) and whether phi's image meets it", "",
    f"sigma1 in [{s1D.min():.4f},{s1D.max():.4f}], sigma2 in [{s2D.min():.4f},{s2D.max():.4f}]; hits={hits}/2001",
    "phi happens to avoid sigma(D); P.1 itself (Sigma=R^2) does not enforce it")

# =============================================================================
# Sections II-III formulas
# =============================================================================
section("SECTIONS II-III (general formulas)")
rng = np.random.default_rng(0)
viol_le, viol_ge = 0, 0
for _ in range(20000):
    m = rng.integers(1, 4)
    G0 = rng.normal(size=(m, m))
    v = rng.normal(size=(1, m))
    lhs = np.linalg.norm(v @ G0)
    rhs = math.sqrt(max(np.linalg.eigvalsh(G0 @ G0.T).min(), 0)) * np.linalg.norm(v)
    viol_le += lhs > rhs + 1e-12
    viol_ge += lhs < rhs - 1e-12
row("Lem.1: |sigma_sf_bar| <= sqrt(lmin(g0g0^T))|sigma-phi| violated", "'<=' in paper", f"{viol_le}/20000",
    "paper direction WRONG")
row("Lem.1: '>=' direction violated", "", f"{viol_ge}/20000", "correct direction is >=")
# Remark 2 : dV/dt = -c sqrt(V) comparison solution
t, c, V0 = sp.symbols("t c V0", positive=True)
Vsol = (sp.sqrt(V0) - c * t / 2)**2
chk = sp.simplify(sp.diff(Vsol, t) + c * sp.sqrt(Vsol).subs(sp.sqrt(Vsol), sp.sqrt(V0) - c * t / 2))
Tz = sp.solve(sp.Eq(sp.sqrt(V0) - c * t / 2, 0), t)[0]
e0s, qs, ls = sp.symbols("e0 q l", positive=True)
T_sym = sp.simplify(Tz.subs({V0: e0s**2 / 2, c: qs * sp.sqrt(2 * ls)}))
T_pap = e0s / (qs * sp.sqrt(2) * sp.sqrt(ls))
row("Rem.2 T (comparison lemma, V=|e|^2/2, c=q sqrt(2 lmin))", "|e0|/(q sqrt2 sqrt(lmin))", f"{T_sym}  (ODE check {chk})",
    f"ratio true/paper = {sp.simplify(T_sym / T_pap)}")
# sigma-dot bracket (scalar case): paper g0((1 + D u_rob + D u_nom + d)) vs correct g0((1+D)u_rob + D u_nom + d)
D, ur, un, dl, G = sp.symbols("Delta u_rob u_nom delta g0")
paper_br = G * ((1 + D * ur + D * un + dl))
true_br = G * ((1 + D) * ur + D * un + dl)
row("Lem.1 proof sigma-dot bracket (m=1): paper - correct", "g0((I+Dg u_rob+Dg u_nom+delta))",
    str(sp.expand(paper_br - true_br)), "misplaced parenthesis")
# Theorem 1 decomposition xdot = (I - g g0^-1 dsig/dx)(f+g u_nom) + g g0^-1 sigma_dot^T
n, m = 3, 2
Jf = rng.normal(size=(m, n)); gM = rng.normal(size=(n, m)); fv = rng.normal(size=n)
un_v = rng.normal(size=m); ur_v = rng.normal(size=m); Dg = 0.3 * rng.normal(size=(m, m)); dv = rng.normal(size=m)
g0M = Jf @ gM
xdot = fv + gM @ ((np.eye(m) + Dg) @ (un_v + ur_v) + dv)
sigdot = Jf @ xdot
rhs = (np.eye(n) - gM @ np.linalg.solve(g0M, Jf)) @ (fv + gM @ un_v) + gM @ np.linalg.solve(g0M, sigdot)
row("Thm.1 proof: xdot decomposition (random n=3,m=2)", "", f"residual {np.linalg.norm(xdot - rhs):.1e}", "OK")
# nominal control (Sontag-like) dimensions and decrease
for mm in (1, 2):
    a_ = rng.normal(); b_ = rng.normal(size=(1, mm)); gam = 2.0
    u_ = -(a_ + math.sqrt(a_**2 + gam * np.linalg.norm(b_)**4)) / (b_ @ b_.T).item() * b_.T
    dec = a_ + (b_ @ u_).item()
    row(f"u_nom (m={mm}): shape, a+b u_nom vs -sqrt(a^2+gamma|b|^4)", "", f"{u_.shape}, {dec:.6g} vs {-math.sqrt(a_**2 + gam * np.linalg.norm(b_)**4):.6g}", "OK")
# sign of (ec:robust_SMC): scalar sigma' = g0 u_rob + d with u_rob = +k sign(sigma g0)
def smc_toy(sign):
    k, g0v = 2.0, 2.0
    s = 1.0
    dt = 1e-4
    for i in range(20000):
        s += dt * (g0v * sign * k * np.sign(s * g0v) + 0.5 * math.sin(10 * i * dt))
    return s
row("(ec:robust_SMC) '+k' toy sigma'=g0 u+d, sigma(0)=1, t=2", "u=u_nom+k sig^T/|sig|",
    f"+k: sigma(2)={smc_toy(+1):.4g}; -k: sigma(2)={smc_toy(-1):.2e}", "'+' diverges: sign must be '-'")

# =============================================================================
print()
w0, w1, w2 = 62, 34, 44
print(f"{'item':<{w0}} | {'paper':<{w1}} | {'recomputed':<{w2}} | verdict")
print("-" * (w0 + w1 + w2 + 20))
for k_, p_, o_, v_ in ROWS:
    if k_ is None:
        print("=" * (w0 + w1 + w2 + 20))
        print(p_)
        print("=" * (w0 + w1 + w2 + 20))
        continue
    print(f"{k_:<{w0}} | {p_:<{w1}} | {o_:<{w2}} | {v_}")
n_bad = sum(1 for r_ in ROWS if r_[0] is not None and any(w in r_[3] for w in ("MISMATCH", "WRONG", "ERROR", "VIOLATES", "NOT", "POSITIVE", "diverges", "too small", "passes through", "clips")))
print(f"\n{n_bad} rows flag a discrepancy with the paper (see dev/errata_findings.md).")
