"""The computations of the errata chapter (chapter 8): each function returns the named results
one section of the chapter glues (``glue name -> value``, for :func:`ssmc.book.glue_all`).

* :func:`check_entries` -- the paper's value as printed, the recomputed value, the note and the
  verdict of every row of :func:`ssmc.paper.check_rows`, and the row counts per kind;
* :func:`figure4_and_first_transient` -- Example 2's first run: the caption's ``x0``, the
  printed ``alpha``, the reaching time of Remark 2 and ``t_f = 2.5``;
* :func:`nominal_item4_and_step` -- item 4 of Assumption 1 along the nominal Filippov
  solutions, and the step dependence of the nominal Euler runs;
* :func:`reaching_paths_in_F` -- the robust reaching phases of Example 2 inside ``F``;
* :func:`lambda_sec4_bounds` -- Section IV's bound on ``lambda`` of Example 3 with the printed
  constants, with ``c4`` as ``kappa`` implies it and as printed;
* :func:`example3_D0_and_cbf` -- ``D`` against ``D0 = {W0 > 0}`` and ``grad B . f`` (Example 3);
* :func:`g0_singular` -- where ``g0`` of Example 2 is singular outside ``F`` (the paper assumes
  it is not);
* :func:`eq14_sign_and_sigma` -- the sign of eq. (14) on a scalar toy and ``sigma`` from ``V``
  against ``W0`` along Example 3's robust run;
* :func:`signed_smc_study` -- the controller without ``phi`` with the printed ``+k`` and with
  ``-k`` on both examples (:func:`signed_smc_run`);
* :func:`lemma1_checks` -- the norm inequality and the bracket of ``sigma_dot`` in the proof of
  Lemma 1;
* :func:`implementation_choices` -- the numbers of the remark on implementation choices;
* :func:`complete_table` -- every check row as one Markdown table, with its kind.

The values (types and rounding included) are exactly those the chapter glues, so the prose can
cite them by name.
"""
from __future__ import annotations

import inspect
import math
import re

import numpy as np
import sympy as sp

from .. import continuous, manifold_checks
from ..control import NominalController, UnitSMC
from ..paper import KINDS, counts_by_kind, paper_shown, verdict
from ..simulation import simulate
from ..symbolic import lambdify
from ..errors import SSMCError
from ..tables import fmt_point, format_value, markdown_table
from ..transient import TrigTransient
from . import Shown, Table, Template, captured, construction, example_runs, markdown

#: Example 2's initial conditions as the paper prints them (the first run, and the two whose
#: nominal closed loop slides).
X0_FIRST, X0_SECOND, X0_THIRD = (3.5, 1.5), (2.0, 1.0), (2.5, 1.25)
#: The point the caption of Figure 4 gives instead of ``X0_FIRST``.
X0_FIG4_CAPTION = (3.5, -2.5)


def show(v):
    """A check-row value as the chapter prints it: :func:`ssmc.tables.format_value` (six
    significant digits, ``yes``/``no``, sequences in parentheses) with ``None`` shown as
    ``not printed``."""
    return format_value(v, 6, missing="not printed")


def glue_key(rid):
    """The glue-name stem of a check row: its id with every non-word character replaced by
    ``_`` (``"ex2.alpha[3.5,1.5]"`` -> ``"ex2_alpha_3_5_1_5_"``)."""
    return re.sub(r"\W", "_", rid)


def paper_text(row):
    """The paper's value of a check row as the chapter prints it: its printed text
    (:func:`ssmc.paper.paper_shown`: ``487.5263``, ``π/2``), else :func:`show`."""
    return paper_shown(row, 6, missing="not printed")


def check_entries(rows):
    """The four entries of each check row and the row counts per kind.

    For a row with key ``k`` (:func:`glue_key`): ``p_k`` the paper's value as printed
    (:func:`paper_text`) and ``c_k`` the recomputed one (:func:`show`), both Markdown code, ``n_k``
    the note (``*`` escaped) and ``a_k`` the verdict (:func:`verdict_text`: ``agrees`` or
    ``**disagrees**``, ``reproduces`` or ``**does not reproduce**`` for a reconstruction, ``passes``
    or ``**fails**`` for a value the paper does not print).  Then ``n_rows`` (all rows) and, per kind of
    :data:`ssmc.paper.KINDS` (``not printed`` as ``not_printed``), ``n_<kind>_rows``,
    ``n_<kind>_agree`` and ``n_<kind>_disagree`` (ints, :func:`ssmc.paper.counts_by_kind`).
    There is deliberately no count of agreements over all kinds.
    """
    out = {}
    for r in rows:
        k = glue_key(r.id)
        out[f"p_{k}"] = markdown(f"`{paper_text(r)}`")
        out[f"c_{k}"] = Shown(_number_or_text(r.computed), "`{}`")
        out[f"n_{k}"] = markdown(r.note.replace("*", r"\*"))
        out[f"a_{k}"] = markdown(verdict_text(r))
    out["n_rows"] = len(rows)
    for kind, c in counts_by_kind(rows).items():
        name = kind.replace(" ", "_")
        out.update({f"n_{name}_rows": c["rows"], f"n_{name}_agree": c["agree"], f"n_{name}_disagree": c["disagree"]})
    return out


def figure4_and_first_transient(ex2):
    """Example 2's first run (``x0 = (3.5, 1.5)``) against the paper's statements about it.

    ``e_sig_caption``: ``sigma`` at the caption's point of Figure 4, ``(3.5, -2.5)``;
    ``e_sig0``: ``sigma(x0)`` (twice the consistent ``alpha``); ``e_T_ours`` and ``e_T_paper``:
    the reaching-time bound of Remark 2, ``|sigma(0) - phi(0)| / (q |g0(x0)|)``, and the printed
    formula's extra ``sqrt(2)`` in the denominator; ``e_reach``: the simulated reaching time
    (robust controller, 3 s); ``e_tf_jump``: the jump of ``phi`` when it is set to zero from the
    printed ``t_f = 2.5`` with ``(alpha, beta) = (3, -1)`` (property P.3); ``e_tf_exact``: the
    exact first zero of that ``phi`` (``2 arctan 3``); ``e_tf_consistent``: the first zero with
    the consistent ``alpha = 3.25``.
    """
    s0 = float(ex2.manifold.sigma_at(X0_FIRST)[0])
    phi = ex2.default_transient(X0_FIRST)
    e0 = abs(s0 - float(phi(0.0)[0]))
    g0_0 = float(ex2.manifold.numeric("g0")(np.array(X0_FIRST)).ravel()[0])
    first = example_runs.run(ex2, X0_FIRST, "robust", horizon=3.0)
    jump = captured(TrigTransient.paper_family, 3, -1, tf=2.5)[0].jump_at_tf  # warns: P.3 fails
    return {
        "e_sig_caption": float(ex2.manifold.sigma_at(X0_FIG4_CAPTION)[0]),
        "e_sig0": s0,
        "e_T_ours": e0 / (ex2.q * abs(g0_0)),
        "e_T_paper": e0 / (ex2.q * math.sqrt(2) * abs(g0_0)),
        "e_reach": float(first.summary.reach_time),
        "e_tf_jump": float(jump),
        "e_tf_exact": float(phi.tf),
        "e_tf_consistent": float(TrigTransient.paper_family(3.25, -1).tf),
    }


def euler_verdict(run):
    """``safe``, or when a run of :func:`ssmc.book.example_runs.run` enters ``D``, the time of
    its first unsafe step (as Markdown math, four decimals)."""
    s = run.summary
    return "safe" if s.safe else f"enters $\\mathcal{{D}}$ at $t = {s.first_unsafe_time:.4f}$ s"


def nominal_item4_and_step(ex2, horizon=3.0):
    """Item 4 of Assumption 1 along Example 2's nominal closed loop, and its step dependence.

    The Filippov solutions (:func:`ssmc.continuous.nominal_filippov`, without disturbance) from
    the paper's three initial states: ``e_sl1``/``e_sl2`` the total sliding time from ``(2, 1)``
    and ``(2.5, 1.25)`` and ``e_rise1``/``e_rise2`` the largest rise of ``W0`` (item 4 fails
    where it is positive); ``e_sl0`` whether the solution from ``(3.5, 1.5)`` slides;
    ``e_fil_safe`` whether all three are safe and ``e_fild_safe`` whether the two sliding ones
    are safe with the disturbance.  ``e_eu1``-``e_eu4``: :func:`euler_verdict` of the nominal
    Euler runs from ``(2, 1)`` and ``(2.5, 1.25)`` at ``dt = 1e-4`` and ``5e-5``.
    """
    out = {}
    fil = {x0: continuous.nominal_filippov(ex2, x0, horizon, disturbance=False) for x0 in ex2.initial_conditions}
    for name, x0 in (("1", X0_SECOND), ("2", X0_THIRD)):
        fr = fil[x0]
        out[f"e_sl{name}"] = float(sum(b - a for a, b in fr.sliding_intervals))
        out[f"e_rise{name}"] = float(fr.max_W0_rise)
    fild = [continuous.nominal_filippov(ex2, x0, horizon) for x0 in (X0_SECOND, X0_THIRD)]
    out["e_fild_safe"] = markdown("safe" if all(fr.safe for fr in fild) else "not all safe")
    out["e_fil_safe"] = markdown("safe" if all(fr.safe for fr in fil.values()) else "not all safe")
    out["e_sl0"] = markdown("never slides" if not fil[X0_FIRST].sliding_intervals else "slides too")
    for name, (x0, dt) in (("1", (X0_SECOND, 1e-4)), ("2", (X0_SECOND, 5e-5)),
                           ("3", (X0_THIRD, 1e-4)), ("4", (X0_THIRD, 5e-5))):
        out[f"e_eu{name}"] = markdown(euler_verdict(example_runs.run(ex2, x0, "nominal", dt=dt, horizon=horizon)))
    return out


def nominal_step_dependence(step_runs):
    """The verdicts of the nominal Euler runs from ``(2, 1)`` and ``(2.5, 1.25)`` over all the
    steps of chapter 6's step study (``step_runs``: :func:`ssmc.book.example_runs.example2_step_runs`),
    as :func:`ssmc.book.example_runs.step_dependence_phrase`: ``e_steps21``, ``e_steps22``
    (Markdown); ``e_steps_n`` the number of steps, ``e_steps_lo``/``e_steps_hi`` the smallest and
    the largest."""
    runs21, runs22 = step_runs[("nominal", X0_SECOND)], step_runs[("nominal", X0_THIRD)]
    dts = [r.dt for r in runs21]
    return {"e_steps21": markdown(example_runs.step_dependence_phrase(runs21)),
            "e_steps22": markdown(example_runs.step_dependence_phrase(runs22)),
            "e_steps_n": len(dts), "e_steps_lo": float(min(dts)), "e_steps_hi": float(max(dts))}


def reaching_paths_in_F(ex2):
    """Example 2's robust runs from ``(2, 1)`` and ``(2.5, 1.25)`` against Lemma 1's argument,
    which needs the reaching phase outside ``F``.

    ``e_F21``/``e_F22``: the time spent in ``F`` before ``t_f`` (steps in ``F`` times ``dt``);
    ``e_m21``/``e_m22``: the minimum barrier margin of each run; ``e_sig21``: ``sigma(2, 1)``
    from the exterior formula (``(2, 1)`` is on ``dX``, outside the open ``X``).
    """
    out = {}
    for name, x0 in (("21", X0_SECOND), ("22", X0_THIRD)):
        r = example_runs.run(ex2, x0, "robust")
        tr = r.trajectory
        reach = tr.t < r.summary.tf
        out[f"e_F{name}"] = float(ex2.manifold.F_contains(tr.x[reach]).sum() * r.dt)
        out[f"e_m{name}"] = float(r.summary.min_barrier_margin)
    out["e_sig21"] = float(ex2.manifold.sigma_at(X0_SECOND)[0])
    return out


def lambda_sec4_bounds(ex2, ex3, rows):
    """Section IV's bound on ``lambda`` of Example 3, ``(c2 c3 - c1 c4)/eps``, with the printed
    constants, as chapter 3 glues it (:func:`ssmc.book.construction.constants_numbers`, on the
    check rows ``rows``): ``e_lam_sec4`` with ``c4 = -kappa/c1`` (the value the printed ``kappa``
    implies, ``e_c4_kappa``), ``e_lam_sec4_874`` with the printed ``c4`` (``e_c4_printed``)."""
    by_id = {r.id: r for r in rows}
    k = construction.constants_numbers(ex2, ex3, by_id)
    return {"e_lam_sec4": k["k3_lam_sec4"], "e_lam_sec4_874": k["k3_lam_sec4_874"],
            "e_c4_kappa": float(-by_id["ex3.kappa"].paper / by_id["ex3.c1"].paper),
            "e_c4_printed": float(by_id["ex3.c4"].paper)}


def example3_D0_and_cbf(ex3, k=81):
    """Example 3's energy function against item 1 of Assumption 1, and the CBF condition (ii).

    ``e_frac_D``: the percentage of the interior points of a ``k``-per-axis grid over ``X`` that
    lie in ``D`` and have ``W0 <= 0`` (with the printed ``lambda``, ``kappa``), i.e. the part of
    ``D`` outside ``D0 = {W0 > 0}``; ``e_gBf``: ``grad B . f`` at ``(2, 2.5, pi/2)``, on the
    paper's claimed zero set ``{x3 = pi/2}`` of ``grad B . g`` but off the true one, with
    ``B = exp(-z) - exp(-4)``.
    """
    grid = [np.linspace(lo, hi, k)[1:-1] for lo, hi in ex3.energy.region.bounds_float()]
    P = np.stack(np.meshgrid(*grid, indexing="ij"), axis=-1).reshape(-1, 3)
    inD = ex3.energy.cbf.unsafe.contains(P)
    W = ex3.energy.numeric("W0")(P[inD])
    x1, x2, x3 = ex3.states
    B = sp.exp(-ex3.notes["z"]) - sp.exp(-4)
    gradB_f = (sp.Matrix([B]).jacobian(ex3.states) * ex3.system.f)[0]
    return {"e_frac_D": float(100 * np.mean(W <= 0)),
            "e_gBf": float(gradB_f.subs({x1: 2, x2: 2.5, x3: sp.pi / 2}))}


def eq14_toy(sign, steps=20000, dt=1e-4, k=2.0, g0=2.0):
    """``sigma`` after ``steps`` Euler steps of the scalar toy of the controller without
    ``phi``, eq. (14): ``sigma_dot = g0 u + 0.5 sin(10 t)`` with ``u = sign k sign(sigma g0)``
    and ``sigma(0) = 1``.  ``sign = +1`` is the paper's eq. (14), which drives ``sigma`` away
    from zero; ``sign = -1`` (the package's :class:`~ssmc.control.UnitSMC`) drives it to zero.
    """
    s = 1.0
    for i in range(steps):
        s += dt * (g0 * sign * k * np.sign(s * g0) + 0.5 * math.sin(10 * i * dt))
    return float(s)


def eq14_sign_and_sigma(ex3, horizon=2.0):
    """The sign of eq. (14) and the manifold used inside ``X`` (Example 3).

    ``e_toy_plus``/``e_toy_minus``: :func:`eq14_toy` with the paper's and with the opposite
    sign; ``e_sig_diff``: the largest difference, along the robust run (``horizon`` s) where it
    is inside ``X``, between ``sigma = grad V . g`` (Remark 1, used by the book) and
    ``grad W0 . g``.
    """
    r3 = example_runs.run(ex3, ex3.initial_conditions[0], "robust", horizon=horizon)
    x_in = r3.trajectory.x[ex3.energy.region.contains(r3.trajectory.x)]
    sigV = ex3.manifold.numeric("sigma")(x_in).reshape(-1, 2)
    gW = ex3.energy.numeric("grad")(x_in).reshape(-1, 1, 3)
    g = lambdify(ex3.states, ex3.system.g, "numpy")
    G = np.stack([np.asarray(g(*p), dtype=float) for p in x_in])
    sigW = np.einsum("kij,kjl->kl", gW, G)
    return {"e_toy_plus": eq14_toy(+1), "e_toy_minus": eq14_toy(-1),
            "e_sig_diff": float(np.abs(sigW - sigV).max())}


def g0_singular(ex2, rows=None):
    """Where ``g0 = (d sigma/dx) g`` of Example 2 is singular outside ``F``
    (:func:`ssmc.manifold_checks.g0_singularity` on its default grid).

    The paper assumes ``g0`` non-singular "from now on" (Section III-B): ``s = g0^T (sigma - phi)``
    of ``u_rob`` and the gain's ``g0^-1`` need ``g0 g0^T`` invertible.  ``e_g0_cells``: the grid
    cells outside ``F`` where ``det g0`` changes sign; ``e_g0_x1lo``/``e_g0_x1hi`` and
    ``e_g0_x2lo``/``e_g0_x2hi``: their box; ``e_g0_grid``: the grid side; ``e_g0_mindet``: the
    smallest ``|det g0|`` the refinement finds, and ``e_g0_inv``: its reciprocal (the factor
    ``g0^-1`` of the gain there); ``e_g0_row``: the verdict of the check row ``ex2.g0_singular``
    when ``rows`` has it (Markdown), else ``not in the table``.
    """
    sing = manifold_checks.g0_singularity(ex2.manifold)
    pts = np.asarray(sing["singular_points"], dtype=float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mindet = float(sing["min_abs_det_refined"])
    row = next((r for r in (rows or []) if r.id == "ex2.g0_singular"), None)
    word = "not in the table" if row is None else verdict_text(row)
    return {"e_g0_cells": int(sing["count"]), "e_g0_grid": int(sing["grid"]),
            "e_g0_x1lo": float(lo[0]), "e_g0_x1hi": float(hi[0]),
            "e_g0_x2lo": float(lo[1]), "e_g0_x2hi": float(hi[1]),
            "e_g0_mindet": mindet, "e_g0_inv": 1.0 / mindet, "e_g0_row": markdown(word)}


def signed_smc_run(ex, x0, sign, horizon, *, dt=None, stop=1e3):
    """Forward Euler on the controller without ``phi`` (eq. (14)) with ``u_nom + sign k s/||s||``,
    ``s = g0^T sigma``, from ``x0`` over ``horizon`` s.

    ``sign = -1`` is :class:`~ssmc.control.UnitSMC` (its Euler step is the generated loop's,
    bit for bit); ``sign = +1`` is the paper's printed eq. (14).  The closed loop is affine in
    ``u``, so the ``+k`` field is ``2 F_nom - F_smc`` with ``F_nom`` and ``F_smc`` the generated
    vector fields (:class:`ssmc.continuous.ClosedLoop`) of the nominal law and of ``UnitSMC``
    (same ``u_nom``, same disturbance).  The run stops at the horizon, at a singular ``g0`` or
    when ``||x|| > stop``.  Returns ``(t, x, status)`` with ``status`` one of ``"horizon"``,
    ``"g0 singular"``, ``"diverged"``.
    """
    if sign not in (-1, 1):
        raise SSMCError(f"sign: expected +1 or -1, got {sign!r}")
    dt = ex.dt if dt is None else float(dt)
    smc = continuous.ClosedLoop(ex.manifold, UnitSMC(q=ex.q, gamma=ex.gamma))
    nom = continuous.ClosedLoop(ex.manifold, NominalController(gamma=ex.gamma))
    steps = int(round(horizon / dt))
    xs = np.empty((steps + 1, len(x0)))
    xs[0] = x0
    F, Fn = np.zeros(len(x0)), np.zeros(len(x0))
    x, status, done = xs[0].copy(), "horizon", steps
    for i in range(steps):
        t = i * dt
        try:
            smc.xdot(t, x, F)
            if sign > 0:
                nom.xdot(t, x, Fn)
        except SSMCError:
            status, done = "g0 singular", i
            break
        x = x + dt * (F if sign < 0 else 2.0 * Fn - F)
        xs[i + 1] = x
        if not (math.isfinite(x @ x) and x @ x <= stop * stop):     # (a non-finite x gives a non-finite x @ x)
            status, done = "diverged", i + 1
            break
    return np.arange(done + 1) * dt, xs[:done + 1], status


def _signed_runs(ex2, ex3, horizon, dt):
    """``{(example name, x0, sign): (t, x)}`` of :func:`signed_smc_run` from the paper's initial conditions."""
    out = {}
    for ex in (ex2, ex3):
        for x0 in ex.initial_conditions:
            for sign in (1, -1):
                t, x, status = signed_smc_run(ex, x0, sign, horizon, dt=dt)
                if status != "horizon":
                    raise SSMCError(f"{ex.name} from {x0} with sign {sign}: run stopped ({status})")
                out[(ex.name, tuple(x0), sign)] = (t, x)
    return out


def _fmt_x0s(x0s):
    return markdown(", ".join(f"${fmt_point(x0)}$" for x0 in x0s) or "none")


def signed_smc_study(ex2, ex3, horizon=5.0, level=10.0, dt=None, check_dt=None):
    """Both examples under eq. (14) with the printed ``+k`` and with ``-k``, from the paper's
    initial conditions (Example 2's three, Example 3's one), over ``horizon`` s at the step ``dt``
    (default the examples' ``1e-4``; :func:`signed_smc_run`, a run is not stopped in ``D``).

    Returns ``(glued, curves)``.  ``curves``: ``{(example name, x0, sign): (t, ||x(t)||, t_D)}``
    (every 50th step; ``t_D`` the first time in ``D`` or ``None``).  Glued: ``e_pk2_lo``/
    ``e_pk2_hi`` the range of ``||x(horizon)||`` over Example 2's ``+k`` runs and ``e_pk3``
    Example 3's; ``e_pk2_t``/``e_pk3_t`` the latest time at which a ``+k`` run of each example
    passes ``||x|| = level`` (``e_pk_level``); ``e_pk_unsafe``/``e_mk_unsafe``: how many ``+k``
    and ``-k`` runs enter ``D``; ``e_mk_safe_hi``: the largest ``||x(horizon)||`` of the ``-k``
    runs that stay out of ``D``; ``e_pk_T``: the horizon.

    With ``check_dt`` every run is repeated at that step, and a verdict is stated with both:
    ``e_pk_unsafe_2``/``e_mk_unsafe_2`` the counts there, ``e_mk_both`` the ``-k`` starts (Markdown)
    that enter ``D`` at both steps, ``e_mk_flip`` those that enter at one step only, ``e_pk3_2``,
    ``e_pk2_lo_2``/``e_pk2_hi_2`` and ``e_pk_t_2`` (latest crossing of ``level``, both examples) at
    ``check_dt``, and ``e_check_dt`` the step.
    """
    exs = {ex2.name: ex2, ex3.name: ex3}

    def numbers(runs, suffix=""):
        final, cross, unsafe, safe_final = {}, [], {1: [], -1: []}, []
        for (name, x0, sign), (t, x) in runs.items():
            ex = exs[name]
            nx = np.linalg.norm(x, axis=1)
            if ex.energy.cbf.unsafe.contains(x).any():
                unsafe[sign].append(x0)
            elif sign < 0:
                safe_final.append(float(nx[-1]))
            final.setdefault((ex is ex2, sign), []).append(float(nx[-1]))
            if sign > 0:
                cross.append((ex is ex2, float(t[np.argmax(nx > level)]) if nx.max() > level else math.inf))
        g = {f"e_pk2_lo{suffix}": min(final[True, 1]), f"e_pk2_hi{suffix}": max(final[True, 1]),
             f"e_pk3{suffix}": final[False, 1][0], f"e_pk_unsafe{suffix}": len(unsafe[1]),
             f"e_mk_unsafe{suffix}": len(unsafe[-1])}
        return g, cross, unsafe, safe_final

    runs = _signed_runs(ex2, ex3, horizon, dt)
    glued, cross, unsafe, safe_final = numbers(runs)
    glued.update(e_pk_T=float(horizon), e_pk_level=float(level), e_mk_safe_hi=max(safe_final),
                 e_pk2_t=max(c for is2, c in cross if is2), e_pk3_t=max(c for is2, c in cross if not is2))
    curves = {}
    for (name, x0, sign), (t, x) in runs.items():
        inD = exs[name].energy.cbf.unsafe.contains(x)
        curves[(name, x0, sign)] = (t[::50], np.linalg.norm(x, axis=1)[::50],
                                       float(t[np.argmax(inD)]) if inD.any() else None)
    if check_dt is not None:
        g2, cross2, unsafe2, _ = numbers(_signed_runs(ex2, ex3, horizon, check_dt), "_2")
        glued.update(g2)
        both = [x0 for x0 in unsafe[-1] if x0 in unsafe2[-1]]
        flip = [x0 for x0 in unsafe[-1] + unsafe2[-1] if x0 not in both]
        glued.update(e_mk_both=_fmt_x0s(both), e_mk_flip=_fmt_x0s(list(dict.fromkeys(flip))),
                     e_pk_t_2=max(c for _, c in cross2), e_check_dt=float(check_dt))
    return glued, curves


def norm_inequality_trials(n_trials=20000, seed=0, tol=1e-12):
    """Random tests of the norm inequality in the proof of Lemma 1,
    ``||v g0|| <= sqrt(lambda_min(g0 g0^T)) ||v||``, for a row ``v`` and a square ``g0`` with
    ``m = 1, 2, 3`` (normal entries, ``numpy`` generator ``seed``).

    Returns ``(fail_le, fail_ge)``: how many trials violate the printed ``<=`` and how many the
    reversed ``>=`` (which always holds), with tolerance ``tol``.
    """
    rng = np.random.default_rng(seed)
    fail_le, fail_ge = 0, 0
    for _ in range(n_trials):
        m = int(rng.integers(1, 4))
        G0 = rng.normal(size=(m, m))
        v = rng.normal(size=(1, m))
        lhs = np.linalg.norm(v @ G0)
        rhs = math.sqrt(max(np.linalg.eigvalsh(G0 @ G0.T).min(), 0.0)) * np.linalg.norm(v)
        fail_le += lhs > rhs + tol
        fail_ge += lhs < rhs - tol
    return int(fail_le), int(fail_ge)


def sigma_dot_bracket():
    """The difference, for one input, between the bracket of the paper's first display of
    ``sigma_dot`` in the proof of Lemma 1, ``g0 (1 + Delta_g u_rob + Delta_g u_nom + delta)``, and
    the correct ``g0 ((1 + Delta_g) u_rob + Delta_g u_nom + delta)`` (a factored sympy
    expression)."""
    Dg, ur, un, dl, g0s = sp.symbols("Delta_g u_rob u_nom delta g_0")
    return sp.factor(sp.expand(g0s * (1 + Dg * ur + Dg * un + dl) - g0s * ((1 + Dg) * ur + Dg * un + dl)))


def lemma1_checks(n_trials=20000, seed=0):
    """The proof of Lemma 1: ``e_ntrials``, ``e_fail_le`` and ``e_fail_ge`` from
    :func:`norm_inequality_trials`, and ``e_bracket``, :func:`sigma_dot_bracket` as Markdown math."""
    fail_le, fail_ge = norm_inequality_trials(n_trials, seed)
    return {"e_ntrials": n_trials, "e_fail_le": fail_le, "e_fail_ge": fail_ge,
            "e_bracket": markdown(f"${sp.latex(sigma_dot_bracket())}$")}


def implementation_choices(ex2, ex3):
    """The numbers of the chapter's remark on implementation choices.

    ``i_contains21``: whether the open ``X`` of Example 2 contains ``(2, 1)``; ``i_tfs``: the
    exact ``t_f`` of the four default transients (Example 2's three, Example 3's), six decimals;
    ``i_k2``/``i_k3``: the robust gain at ``t = 0`` (Lemma 1's bound with equality) for
    Example 2's first run and Example 3; ``i_band``: the reaching-band factor, the default
    ``band_factor`` of :func:`ssmc.simulation.simulate`; ``i_band2``/``i_band3``: the band at
    ``t = 0``, ``band_factor dt ||g0|| k``.
    """
    tfs = [ex2.default_transient(x0).tf for x0 in ex2.initial_conditions]
    tfs.append(ex3.default_transient(ex3.initial_conditions[0]).tf)
    r2 = example_runs.run(ex2, X0_FIRST, "robust", horizon=0.01)
    r3 = example_runs.run(ex3, ex3.initial_conditions[0], "robust", horizon=0.01)
    band = float(inspect.signature(simulate).parameters["band_factor"].default)
    out = {"i_contains21": markdown("`" + str(bool(ex2.energy.region.contains(np.array(X0_SECOND)))) + "`"),
           "i_tfs": markdown(", ".join(f"{t:.6f}" for t in tfs)),
           "i_k2": float(r2.trajectory.gain[0]), "i_k3": float(r3.trajectory.gain[0]), "i_band": band}
    for name, ex, r in (("2", ex2, r2), ("3", ex3, r3)):
        G0 = ex.manifold.numeric("g0")(r.trajectory.x[0]).reshape(ex.system.m, ex.system.m)
        out[f"i_band{name}"] = float(band * ex.dt * np.linalg.norm(G0) * r.trajectory.gain[0])
    return out


def verdict_text(row):
    """The verdict of a check row as the complete table shows it (:func:`ssmc.paper.verdict`),
    the negative one in bold: ``agrees`` / ``**disagrees**`` for a value the paper prints
    (computed or editorial), ``reproduces`` / ``**does not reproduce**`` for a reconstruction of
    a wrong printed number (not an agreement), ``passes`` / ``**fails**`` for one it does not
    print, where the row is the package's own check."""
    word = verdict(row)
    return word if row.agrees else f"**{word}**"


def _number_or_text(v):
    """A scalar number as it is (its digits chosen by the digits study), anything else as the
    text of :func:`show`."""
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)):
        return v
    return show(v)


def check_table_text(rows):
    """Every check row as a Markdown table: id, kind (:data:`ssmc.paper.KINDS`), where, the
    paper's value as printed (:func:`paper_text`) and the recomputed one (:func:`show`), as code,
    and the verdict (:func:`verdict_text`)."""
    code = lambda v: f"`{v}`"  # noqa: E731
    table = [{"id": r.id, "kind": r.kind, "where": r.where, "paper": None if r.paper is None else paper_text(r),
              "computed": _number_or_text(r.computed), "verdict": verdict_text(r)} for r in rows]
    return Table(table, [("id", "id", lambda v: f"`{v}`"), ("kind", "kind", show), ("where", "where", show),
                         ("paper", "paper", code), ("computed", "computed", Template("`{}`")),
                         ("verdict", "verdict", str)],
                 missing="`not printed`")


def complete_table(rows):
    """``tab_check``: :func:`check_table_text` as Markdown, for the chapter's last table."""
    return {"tab_check": check_table_text(rows)}
