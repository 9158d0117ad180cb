"""The stepping of a Filippov solution of the nominal loop: its regular and sliding phases, by RK45, and the arrival on ``{b = 0}``.

:class:`FilippovSolver` holds one solution while it is computed, phase by phase;
:func:`ssmc.filippov.nominal_filippov` (which says how, in its Notes) runs it and returns the
:class:`~ssmc.filippov.FilippovRun`.
"""
from __future__ import annotations

import math

import numpy as np

from .loop_template import sontag_numerator
from .nominal_law import Branches, lie_splits
from .symbolic import lambdify
from .systems import t as t_symbol


#: Default half-width of the arrival band ``|b| <= h`` of :func:`ssmc.filippov.nominal_filippov`, relative to
#: ``||grad W0(x0)|| ||g(x0)||``.
FILIPPOV_BAND = 1e-6
#: :func:`ssmc.filippov.nominal_filippov`: a solver failure where ``{b = 0}`` attracts and ``|b|`` is within
#: this many band half-widths of it counts as an arrival.
FILIPPOV_FALLBACK = 1e3


def root(fun, lo, hi):
    """The root of ``fun`` in ``[lo, hi]`` (Brent, to 4 eps of ``t``); if the signs at the ends
    do not differ (the root is at an end, to rounding), the end where ``|fun|`` is smaller."""
    f_lo, f_hi = fun(lo), fun(hi)
    if f_lo * f_hi > 0 or not (math.isfinite(f_lo) and math.isfinite(f_hi)):
        return lo if abs(f_lo) < abs(f_hi) else hi
    from scipy.optimize import brentq
    return float(brentq(fun, lo, hi, xtol=4 * np.finfo(float).eps * max(1.0, abs(hi))))


class NotFinite(ArithmeticError):
    """A vector field of :func:`ssmc.filippov.nominal_filippov` is not finite (the solution cannot go on)."""


def step(solver):
    """One step of a ``scipy.integrate`` solver: ``(t, y)`` before it, whether it failed (the
    solver's own failure, or a vector field that is not finite) and why."""
    t_old, y_old = float(solver.t), solver.y.copy()
    try:
        msg = solver.step()
    except NotFinite as e:
        return t_old, y_old, True, str(e)
    return t_old, y_old, solver.status == "failed", msg


def project_along_g(parts, x, scale, max_iter=30):
    """Newton's method for ``b(x) = 0`` along ``g``: ``x <- x - g b / (grad b . g)``.

    Under the unbounded matched input the fast motion onto ``{b = 0}`` is along ``g``; every
    iterate re-evaluates ``g``, ``b`` and ``grad b``.  Stops when ``|b| <= 16 eps scale``
    (``scale``: the size of the terms of ``b``), when the step is at the rounding level of ``x``
    (``||dx|| <= 4 eps ||x||``), or when ``|b|`` stops decreasing.  Returns ``(x, |b|, ok)``;
    ``ok`` is False if ``grad b . g <= 0`` or a value is not finite on the way.
    """
    eps = np.finfo(float).eps
    x = np.array(x, dtype=float)
    _, b, gb, _, g = parts(x)
    for _ in range(max_iter):
        if abs(b) <= 16 * eps * scale:
            break
        lg = sum(gb[i] * g[i] for i in range(len(x)))
        if not (lg > 0 and math.isfinite(lg) and math.isfinite(b)):
            return x, abs(b), False
        dx = -np.asarray(g, dtype=float) * (b / lg)
        y = x + dx
        _, b_new, gb_new, _, g_new = parts(y)
        if not math.isfinite(b_new) or abs(b_new) >= abs(b):
            break                                      # no further progress: rounding level
        x, b, gb, g = y, b_new, gb_new, g_new
        if np.linalg.norm(dx) <= 4 * eps * np.linalg.norm(x):
            break
    return x, abs(b), True


class FilippovSolver:
    """One Filippov solution of the nominal loop of a single-input problem, computed phase by
    phase (:func:`ssmc.filippov.nominal_filippov` says how).

    Parameters
    ----------
    ex : ssmc.problem.Problem
        A single-input problem with ``Delta_g = 0``.
    x0 : numpy.ndarray
        The initial state.
    horizon : float
        The final time.
    max_step, rtol, atol : float
        Of the RK45 steps of both phases.
    disturbance : bool
        Whether ``delta(t)`` acts (it drops out while sliding).
    band : float
        ``h`` relative to ``||grad W0(x0)|| ||g(x0)||``.

    Attributes
    ----------
    T, X, SL, dense : list
        The samples: times, states, sliding flags and, per sample ``k >= 1``, a dense output
        valid on ``[T[k-1], T[k]]`` (for the margin between samples).
    events, intervals : list
        The changes of phase ``(t, kind, x)``, and the sliding phases
        ``((t_start, x_start), (t_end, x_end))``.
    stop : tuple or None
        ``(phase, reason)`` of a solution that could not be continued.
    h : float
        The half-width of the arrival band ``|b| <= h``.
    """

    def __init__(self, ex, x0, horizon, max_step, rtol, atol, disturbance, band):
        S = ex.system
        n = S.n
        self.n, self.horizon, self.disturbance = n, horizon, disturbance
        self.max_step, self.rtol, self.atol = max_step, rtol, atol
        a_s, (b_s,), (gb_s,) = lie_splits(ex)
        self._ev = Branches([a_s, b_s] + [gb_s.map(lambda M, i=i: M[0, i]) for i in range(n)], S.states,
                            ex.energy.region)
        self._gradW = Branches([ex.energy.grad.map(lambda M, i=i: M[0, i]) for i in range(n)], S.states,
                               ex.energy.region)
        self._ff = lambdify(S.states, list(S.f), "math")
        self._gf = lambdify(S.states, list(S.g[:, 0]), "math")
        self._df = lambdify((t_symbol,) + tuple(S.states), S.delta[0], "math")
        self.gamma = float(ex.gamma)
        scale0 = self.term_scale(x0)
        self.h = float(band) * (scale0 if math.isfinite(scale0) and scale0 > 0 else 1.0)
        # samples: times, states, sliding flags and, per sample k >= 1, a dense output valid on
        # [t_{k-1}, t_k] (for the margin between samples)
        self.T, self.X, self.SL, self.dense = [0.0], [x0.copy()], [False], [None]
        self.events, self.intervals = [], []
        self.stop = None                              # (phase, reason)
        self.after_slide = False

    def parts(self, x):
        """``a``, ``b``, ``grad b``, ``f`` and ``g`` at ``x``."""
        v = self._ev(x)
        return v[0], v[1], v[2:], self._ff(*x), self._gf(*x)

    def dot(self, u, v):
        """``u . v`` over the ``n`` states, summed in order."""
        return sum(u[i] * v[i] for i in range(self.n))

    def term_scale(self, x):
        """``||grad W0|| ||g||``: the size of the terms whose sum is ``b = grad W0 . g``."""
        return float(np.linalg.norm(self._gradW(x)) * np.linalg.norm(self._gf(*x)))

    @staticmethod
    def finite(t, x, v, phase):
        """``v``, refused (:class:`NotFinite`) unless every entry is finite."""
        if not all(math.isfinite(c) for c in v):
            raise NotFinite(f"the {phase} vector field is not finite at t = {t:.6g}, x = {np.asarray(x).tolist()}")
        return v

    def rhs_regular(self, t, x):
        """The regular vector field ``x' = f + g (u_nom + delta)``."""
        a, b, gb, f, g = self.parts(x)
        bb = b * b
        u = -sontag_numerator(a, bb, self.gamma) / b if bb > 0.0 else 0.0
        if self.disturbance:
            u += self._df(t, *x)
        return self.finite(t, x, [f[i] + g[i] * u for i in range(self.n)], "regular")

    def rhs_sliding(self, t, x):
        """The sliding vector field (the equivalent dynamics on ``{b = 0}``)."""
        # x' = f - g (grad b . f) / (grad b . g): b' = grad b . x' = 0, and delta drops out
        a, b, gb, f, g = self.parts(x)
        lf, lg = self.dot(gb, f), self.dot(gb, g)
        n = self.n
        return self.finite(t, x, [f[i] - g[i] * lf / lg for i in range(n)] if lg != 0 else [math.inf], "sliding")

    def arrive(self, t, x, how):
        """Project ``x`` onto {b = 0} along g; it replaces the last sample.  The state, or None."""
        y, res, ok = project_along_g(self.parts, x, self.term_scale(x))
        if not ok or res > 1e-3 * self.h:
            return None
        self.X[-1], self.SL[-1] = y, True
        self.events.append((t, f"reaches b = 0 with a > 0 and grad b . g > 0 ({how}): sliding starts", y.copy()))
        return y

    def regular(self, t0, y0):
        """One regular phase from (t0, y0): ("arrival" | "finished" | "failed", t, y, detail).

        With ``after_slide`` the phase starts where a sliding phase ended (a = 0 or
        grad b . g = 0 on {b = 0}): until a < 0, grad b . g < 0 or |b| > h, no arrival is taken
        (the sliding motion has just left that point)."""
        parts, dot, h, max_step = self.parts, self.dot, self.h, self.max_step
        try:
            from scipy.integrate import RK45
            solver = RK45(self.rhs_regular, t0, y0, self.horizon, rtol=self.rtol, atol=self.atol, max_step=max_step)
        except NotFinite as e:
            return "failed", t0, y0, str(e)
        limit, redone, off_slide = max_step, 0, self.after_slide
        a, b, gb, f, g = parts(y0)
        q = 2.0 * b * dot(gb, solver.f)
        while True:
            # heading: {b = 0} attracts and b^2 falls, at q = d(b^2)/dt = 2 b (grad b . x') < 0;
            # then no step is longer than half the time left to the arrival, b^2 / |q|
            heading = a > 0 and dot(gb, g) > 0 and q < 0 and not self.after_slide
            solver.max_step = min(limit, 0.5 * b * b / -q) if heading else limit
            t_old, y_old, failed, msg = step(solver)
            if failed:
                return "failed", t_old, y_old, msg
            t1, y1 = float(solver.t), solver.y.copy()
            a1, b1, gb1, f1, g1 = parts(y1)
            lg1 = dot(gb1, g1)
            q1 = 2.0 * b1 * dot(gb1, solver.f)
            if b * b1 < 0 and heading:
                # the step jumped over the arrival (b cannot change sign where the flow heads
                # onto {b = 0} and it attracts): redo it, four times shorter
                redone += 1
                if redone > 60:
                    return "failed", t_old, y_old, "the steps keep jumping over b = 0 where it attracts"
                limit = 0.25 * (t1 - t_old)
                from scipy.integrate import RK45
                solver = RK45(self.rhs_regular, t_old, y_old, self.horizon, rtol=self.rtol, atol=self.atol,
                              max_step=limit)
                continue
            if self.after_slide and (a1 < 0 or lg1 < 0 or b1 * b1 > h * h):
                self.after_slide = False
            self.record_regular(solver.dense_output(), t_old, t1, y1, b * b1 < 0 and not (off_slide and t_old == t0))
            a, b, gb, g, q = a1, b1, gb1, g1, q1
            if not (a1 > 0 and lg1 > 0 and q1 < 0 and not self.after_slide):
                limit = max_step
            elif b1 * b1 <= h * h:
                return "arrival", t1, y1, "at |b| <= h"
            elif b1 * b1 / -q1 <= 1024 * abs(np.spacing(t1)):
                # the time left to the arrival is at the rounding level of t
                return "arrival", t1, y1, f"{b1 * b1 / -q1:.2g} s before it, at |b| = {abs(b1):.2g}"
            if solver.status == "finished":
                return "finished", t1, y1, None

    def record_regular(self, sol, t_old, t1, y1, crossed):
        """Keep an accepted regular step ending at ``(t1, y1)`` and, if it ``crossed`` {b = 0},
        the crossing at the root of ``b`` on its dense output ``sol``."""
        if crossed:
            # a crossing (not the first step off a sliding phase, which starts at b ~ 0)
            tc = root(lambda s: self.parts(sol(s))[1], t_old, t1)
            self.events.append((tc, "crosses b = 0 where it does not attract", sol(tc)))
        self.T.append(t1), self.X.append(y1), self.SL.append(False), self.dense.append(sol)

    def a_and_lg(self, x):
        """``a`` and ``grad b . g`` at ``x``."""
        a, _, gb, _, g = self.parts(x)
        return a, self.dot(gb, g)

    def sliding(self, t0, y0):
        """One sliding phase from (t0, y0), until a or grad b . g falls to 0 (the root on the
        step's dense output): ("ends" | "finished" | "failed", t, y, detail)."""
        a_and_lg, T, X, SL, dense = self.a_and_lg, self.T, self.X, self.SL, self.dense
        try:
            from scipy.integrate import RK45
            solver = RK45(self.rhs_sliding, t0, y0, self.horizon, rtol=self.rtol, atol=self.atol,
                          max_step=self.max_step)
        except NotFinite as e:
            return "failed", t0, y0, str(e)
        v = a_and_lg(y0)
        if not (v[0] > 0 and v[1] > 0):              # the projected point: it does not attract
            return "ends", t0, y0, "a = 0" if v[0] <= 0 else "grad b . g = 0"
        while True:
            t_old, y_old, failed, msg = step(solver)
            if failed:
                return "failed", t_old, y_old, msg
            t1, y1 = float(solver.t), solver.y.copy()
            v1 = a_and_lg(y1)
            sol = solver.dense_output()
            ends = [k for k in (0, 1) if v1[k] <= 0]
            if ends:
                tr, k = min((root(lambda s, k=k: a_and_lg(sol(s))[k], t_old, t1), k) for k in ends)
                yr = sol(tr)
                T.append(float(tr)), X.append(yr), SL.append(True), dense.append(sol)
                return "ends", float(tr), yr, ("a = 0", "grad b . g = 0")[k]
            T.append(t1), X.append(y1), SL.append(True), dense.append(sol)
            v = v1
            if solver.status == "finished":
                return "finished", t1, y1, None

    def fallback(self, t0, y0, detail):
        """After the regular phase failed at ``(t0, y0)``: the detail of an arrival, where the
        solver cannot continue next to {b = 0} and it attracts; else None (the solution stops)."""
        a, b, gb, _, g = self.parts(y0)
        try:
            q = 2.0 * b * self.dot(gb, self.rhs_regular(t0, y0))
        except NotFinite:
            q = math.nan
        if (a > 0 and self.dot(gb, g) > 0 and q < 0 and abs(b) <= FILIPPOV_FALLBACK * self.h
                and not self.after_slide):
            # the solver cannot continue next to {b = 0} where it attracts: the arrival
            return f"solver fallback at |b| = {abs(b):.3g}: {detail}"
        self.stop = ("regular", f"the solver cannot continue: {detail}")
        return None

    def start(self, x0):
        """The first phase from ``x0``: ``(y0, mode, slide_from)``, sliding at once where x0 lies in
        the arrival band and {b = 0} attracts."""
        a, b, gb, _, g = self.parts(x0)
        if a > 0 and self.dot(gb, g) > 0 and b * b <= self.h * self.h:
            y = self.arrive(0.0, x0, "from x0")
            if y is None:
                self.stop = ("regular", "the projection of x0 onto b = 0 along g failed")
            else:
                return y, "sliding", (0.0, y.copy())
        return x0.copy(), "regular", None

    def solve(self, x0, max_phases):
        """Every phase from ``x0``, up to the horizon, a stop or ``max_phases`` phases; the last
        time computed."""
        t0, (y0, mode, slide_from) = 0.0, self.start(x0)
        phases = 0
        while self.stop is None and t0 < self.horizon:
            if phases >= max_phases:
                self.stop = (mode, f"more than max_phases = {max_phases} phases")
                break
            phases += 1
            if mode == "regular":
                out, t0, y0, detail = self.regular(t0, y0)
                if out == "finished":
                    break
                if out == "failed":
                    detail = self.fallback(t0, y0, detail)
                    if detail is None:
                        break
                y = self.arrive(t0, y0, detail)
                if y is None:
                    self.stop = ("regular", "the projection onto b = 0 along g failed")
                    break
                y0, mode, slide_from = y, "sliding", (t0, y.copy())
            else:
                out, t0, y0, detail = self.sliding(t0, y0)
                self.intervals.append((slide_from, (t0, y0.copy())))
                if out == "failed":
                    self.stop = ("sliding", f"the solver cannot continue: {detail}")
                elif out == "ends":
                    self.events.append((t0, f"sliding ends ({detail})", y0.copy()))
                    mode, self.after_slide = "regular", True
        if self.stop is not None:
            self.events.append((t0, f"stopped: {self.stop[1]}", y0.copy()))
        return t0
