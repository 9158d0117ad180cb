"""The result of one run: the recorded time series (:class:`Trajectory`) and its :class:`Summary`, with the summary's readings of the loop's statistics.

:func:`ssmc.simulation.simulate` fills them.  The readings here turn what the loop measured at
every step into the summary's words: the verdict's reason (:func:`verdict_reason`), the
bounds of Section II along the run (:func:`bound_report`) and ``det g0`` along the run
(:func:`g0_along`).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from . import loop_codes, metrics, verdict
from .tables import fmt_point

#: The loop's stop reasons (``Summary.status``).
STATUS_NAMES = {loop_codes.STATUS_OK: "horizon reached", loop_codes.STATUS_NONFINITE: "nonfinite state",
                loop_codes.STATUS_SINGULAR: "singular g0", loop_codes.STATUS_CONVERGED: "converged (early stop)",
                loop_codes.STATUS_UNSAFE_STOP: "stopped in D", loop_codes.STATUS_DIVERGED: "escaped (diverged)",
                loop_codes.STATUS_INFEASIBLE: "filter infeasible"}


@dataclass
class Summary:
    """What a run did, and the verdict on it.

    The Euler solution is the polygon through the steps, and safety is judged on all of it
    (see the Notes of :func:`ssmc.simulation.simulate`).

    Attributes
    ----------
    verdict : str
        One of :data:`ssmc.verdict.VERDICTS`: ``"safe and converged"``, ``"safe, not
        converged"``, ``"entered D"``, ``"diverged"``, ``"numerical failure"``, ``"filter
        infeasible"`` (a safety filter's active constraint with no authority, :mod:`ssmc.filters`).
    reason : str
        Why, in words; it says whether the verdict depends on the step (``step_check``).
    how : str
        How the verdict was obtained (along the run, every step and every segment).
    converged : bool
        The rule of :mod:`ssmc.verdict`: the run ended within ``convergence_radius`` of the
        origin, still approaching it.
    safe : bool
        The paper's meaning (Definition 1): never in ``[D]``; ``not entered_unsafe``.
    status : str
        Why the loop stopped (:data:`STATUS_NAMES`).
    entered_unsafe : bool
        A step lies in ``D`` (checked by the loop at every step), or a segment between two steps
        outside ``D`` crosses it (``entered_between_steps``: a wall thinner than one step,
        searched for when no step lies in ``D``).
    first_unsafe_time : float or None
        The first step inside ``D``, or else the first crossing on such a segment.
    min_barrier_margin, min_barrier_margin_time : float
        The smallest signed distance to ``dD`` (negative inside ``D``) over *every segment* of
        the run, whatever ``record_every`` is, and when; ``margin_over`` says so (``"every
        segment"``) and ``margin_sampled_every`` is 1, for every run.  The polygon of a run that
        failed ends at its last finite state inside the divergence box.
    recorded_every : int
        The spacing of the returned time series.
    reach_time : float or None
        The time from which ``||sigma - phi||`` stays inside the band one Euler step can cross,
        ``band_factor * dt * ||g0|| * k`` (``None`` for the nominal law, or if it never
        settles).
    max_W0_rise_after_tf : float or None
        The largest one-step increase of ``W0`` from ``t_f`` on (Theorem 1 says it decreases).
    bounds : dict
        With the disturbance on, the largest excess along the run of ``||delta||`` over ``rho``,
        of ``||Delta_g||`` over ``eps`` and of ``mu`` over ``lambda_min`` of the symmetric part
        of ``Delta_g`` (Section II; positive: violated), each with its time.
    hypotheses : list of dict
        The paper's hypotheses that fail for this design and start, with their evidence
        (:func:`ssmc.hypotheses.failed_hypotheses`); computed on first access.
    g0_along : dict or None
        Robust and SMC laws, which invert ``g0``: the smallest ``|det g0|`` at the steps with its
        time and state, and the first time ``det g0`` has the other sign than at the start
        (``None`` if never), with the state there; ``None`` for the nominal law.
    step_check : dict or None
        For a run whose verdict is not "safe and converged", the same run at ``dt/2`` (its
        ``dt``, ``verdict``, ``reason``, ``first_unsafe_time``, ``min_barrier_margin`` and
        whether the verdict is the ``same``); ``None`` otherwise.
    notes : list of str
        What the run did differently from what was asked (recording thinned by the memory
        budget).
    safety_filter : dict or None
        A safety filter's run (:mod:`ssmc.filters`): its ``name``, ``parameters`` and
        ``a_tol``, the steps where its constraint was active (``active_steps``) and the smallest
        ``||L_g psi||`` there (``min_active_Lg_psi``, ``None`` if never active); ``None`` for the
        paper's laws (and then left out of :meth:`as_dict`).
    """

    controller: str
    entered_unsafe: bool
    first_unsafe_time: float | None
    min_barrier_margin: float
    min_barrier_margin_time: float
    reach_time: float | None
    final_norm: float
    max_abs_u: float
    steps: int
    dt: float
    status: str
    entered_F_time: float | None = None
    max_W0_rise_after_tf: float | None = None
    tf: float | None = None
    x0: list = field(default_factory=list)
    margin_sampled_every: int = 1
    margin_over: str = "every segment"
    entered_between_steps: bool = False
    recorded_every: int = 1
    verdict: str = ""
    reason: str = ""
    converged: bool = False
    convergence_radius: float | None = None
    final_state: list = field(default_factory=list)
    bounds: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    final_time: float | None = None
    g0_along: dict | None = None
    step_check: dict | None = None
    safety_filter: dict | None = None
    _hypotheses: object = field(default=None, repr=False, compare=False)

    @property
    def hypotheses(self):
        if callable(self._hypotheses):
            self._hypotheses = self._hypotheses()
        return [] if self._hypotheses is None else self._hypotheses

    def as_dict(self):
        """The summary as a dict: every field, with ``hypotheses`` and ``how``.

        Returns
        -------
        dict
        """
        d = {k: v for k, v in asdict(self).items() if k != "_hypotheses" and not (k == "safety_filter" and v is None)}
        d["hypotheses"] = self.hypotheses
        d["how"] = self.how
        return d

    @property
    def how(self):
        """How the verdict was obtained, in words: along the run, at every step and segment."""
        return (f"along the run (dt = {self.dt:g}, {self.steps} steps): every step tested for D in the loop, every "
                f"segment of the Euler polygon between two steps outside D searched for a crossing, the margin over "
                f"{self.margin_over}")

    @property
    def safe(self):
        return not self.entered_unsafe

    def cli_dict(self):
        """The keys the command line's ``--json`` promises.

        Returns
        -------
        dict
            The verdict, its reason and the run's measures, the hypotheses, the notes and
            ``step_check``: a subset of :meth:`as_dict`.
        """
        d = self.as_dict()
        keys = ("verdict", "reason", "converged", "entered_unsafe", "first_unsafe_time", "min_barrier_margin",
                "reach_time", "final_norm", "max_abs_u", "steps", "status", "margin_sampled_every", "margin_over",
                "entered_between_steps", "how", "recorded_every", "bounds",
                "hypotheses", "notes", "step_check")
        return {k: d[k] for k in keys + (("safety_filter",) if self.safety_filter is not None else ())}


@dataclass
class Trajectory:
    """The recorded time series of one run (every ``record_every``-th step), and its summary.

    Attributes
    ----------
    t : ndarray, shape (N,)
        The recorded times.
    x : ndarray, shape (N, n)
        The states.
    u, u_nom : ndarray, shape (N, m)
        The applied input and its nominal part ``u_nom``.
    sigma, phi : ndarray, shape (N, m)
        The sliding variable and the planned transient (0 after ``t_f``, and for laws without
        one).
    W0, B : ndarray, shape (N,)
        The energy ``W0`` and the barrier ``B`` along the run.
    gain : ndarray, shape (N,)
        The robust gain ``k(t, x)`` (0 for the nominal law).
    summary : Summary
        The verdict and everything judged over every step and segment, not only the recorded
        ones.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_nom: np.ndarray
    sigma: np.ndarray
    phi: np.ndarray
    W0: np.ndarray
    B: np.ndarray
    gain: np.ndarray
    summary: Summary

    def __len__(self):
        return len(self.t)

    @property
    def norm(self):
        return np.linalg.norm(self.x, axis=1)


#: The bounds of Section II the loop measures along a run: the name, and the keys of the
#: largest excess and its step in the loop's statistics.
_BOUNDS = (("||delta|| <= rho", "max_delta_excess", "delta_excess_step"),
           ("||Delta_g|| <= eps", "max_Delta_g_excess", "Delta_g_excess_step"),
           ("lambda_min(sym Delta_g) >= mu", "max_mu_excess", "mu_excess_step"))


#: A bound of Section II counts as exceeded along a run when its excess is above this: a bound
#: that holds with equality (``||Delta_g|| = eps`` where ``|cos x3| = 1``) may come out 1e-16
#: over in floating point; ``check_bounds`` allows the same.
BOUND_TOL = 1e-12


#: ``|det g0|`` below this fraction of its value at the start counts as singular along a run
#: (``g0 = 0`` touched without a change of sign; the unit control's gain grows as its inverse).
NEAR_SINGULAR = 1e-9


def g0_along(st, at, mode, tvec, X):
    """What the loop recorded of ``det g0`` along the run (:attr:`Summary.g0_along`).

    Parameters
    ----------
    st : dict
        The loop's statistics (:data:`ssmc.loop_codes.STATS`, by name).
    at : callable
        The time of a step.
    mode : int
        The law (:data:`ssmc.loop_codes.MODE_NOMINAL`, ...).
    tvec, X : ndarray
        The recorded times and states: the state at a step is the recorded one nearest in time.

    Returns
    -------
    dict or None
        ``None`` for the nominal law (or when the loop recorded nothing), else as
        :class:`Summary` says.
    """
    if mode == loop_codes.MODE_NOMINAL or not st["min_abs_det_g0_step"] >= 0:
        return None

    def state(k):
        t_k = float(at(k))
        return t_k, X[int(np.argmin(np.abs(tvec - t_k)))].tolist()
    t_min, x_min = state(st["min_abs_det_g0_step"])
    out = {"min_abs_det": float(st["min_abs_det_g0"]), "t_min": t_min, "x_min": x_min,
           "abs_det_start": float(st["abs_det_g0_start"]), "sign_change_time": None, "x_sign_change": None}
    # nearly singular: |det g0| fell below NEAR_SINGULAR times its value at the start
    out["near_singular"] = bool(out["min_abs_det"] <= NEAR_SINGULAR * out["abs_det_start"])
    if st["det_g0_sign_change_step"] >= 0:
        out["sign_change_time"], out["x_sign_change"] = state(st["det_g0_sign_change_step"])
    return out


def bound_report(st, at):
    """The bounds of Section II exceeded along the run (:attr:`Summary.bounds`).

    Parameters
    ----------
    st : dict
        The loop's statistics (:data:`ssmc.loop_codes.STATS`, by name).
    at : callable
        The time of a step.

    Returns
    -------
    dict
        ``{bound: {"excess": largest excess, "t": its time}}`` for every bound the loop
        measured an excess of.
    """
    out = {}
    for name, key, step in _BOUNDS:
        if st[step] >= 0:
            out[name] = {"excess": float(st[key]), "t": float(at(st[step]))}
    return out


def verdict_reason(v, s, code, final, radius, tr):
    """The verdict in words (:attr:`Summary.reason`, before its step check).

    Parameters
    ----------
    v : int
        The verdict (:func:`ssmc.verdict.classify`).
    s : Summary
        The run's summary.
    code : int
        The loop's status.
    final : ndarray
        The last state.
    radius : float
        The convergence radius.
    tr : Trajectory
        The recorded time series (its last tenth says whether the run came to rest).

    Returns
    -------
    str
    """
    if v == verdict.ENTERED_D:
        if s.entered_between_steps:
            return (f"entered D between two steps outside it (a segment of the Euler polygon crosses D) at "
                    f"t = {s.first_unsafe_time:.6g} s (deepest: {-s.min_barrier_margin:.4g} inside dD)")
        return f"entered D at t = {s.first_unsafe_time:.6g} s (deepest: {-s.min_barrier_margin:.4g} inside dD)"
    if v == verdict.FILTER_INFEASIBLE:
        f = s.safety_filter or {}
        return (f"the safety filter became infeasible at t = {s.final_time:.6g} s, near x = {fmt_point(final)}: its "
                f"constraint was active (c < 0) with ||L_g psi|| at most its tolerance {f.get('a_tol', 0.0):g}, "
                "so no input meets it; the run stops there (never a silent fallback to the nominal input)")
    if v == verdict.NUMERICAL_FAILURE:
        what = "the state became non-finite" if code == loop_codes.STATUS_NONFINITE else \
            "g0 became singular (the unit control needs its inverse)"
        return f"{what} at t = {s.final_time:.6g} s, near x = {fmt_point(tr.x[-1])}"
    if v == verdict.DIVERGED:
        if code == loop_codes.STATUS_DIVERGED:
            return (f"the state escaped ({verdict.ESCAPE_FACTOR:g} times the box around X, x0 and 0) at "
                    f"t = {s.final_time:.6g} s, ||x|| = {s.final_norm:.4g}")
        return (f"the run ended outside the divergence box ({verdict.DIVERGENCE_FACTOR:g} times the box around "
                f"X, x0 and 0) at t = {s.final_time:.6g} s, ||x|| = {s.final_norm:.4g}")
    where = f"||x|| = {s.final_norm:.4g} at t = {s.final_time:.6g} s"
    if v == verdict.SAFE_CONVERGED:
        return f"stayed out of [D] and ended within the convergence radius {radius:.4g} of the origin ({where})"
    n = len(tr.t)
    tail = tr.x[n - max(2, n // 10):]
    moved = max(float(np.max(np.linalg.norm(tail[lo:lo + metrics.CHUNK] - tail[-1], axis=1)))
                for lo in range(0, len(tail), metrics.CHUNK))
    span = float(tr.t[-1] - tr.t[n - max(2, n // 10)])
    if s.final_norm <= radius:      # within the radius, but at rest away from the origin (ssmc.verdict)
        return (f"stayed out of [D] and came to rest at x = {fmt_point(final)} ({where}): within the convergence "
                f"radius {radius:.4g} but not at the origin; it moved by only {moved:.3g} over its last {span:.3g} s, "
                "a zero of the closed-loop field away from 0 (a stall is never converged)")
    stall = (f"; it moved by only {moved:.3g} over its last {span:.3g} s: stalled at x = {fmt_point(final)}"
             if moved < 0.1 * radius else f"; still moving at x = {fmt_point(final)}")
    return (f"stayed out of [D] but did not reach the convergence radius {radius:.4g} of the origin "
            f"({where}){stall}")
