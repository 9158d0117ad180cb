"""Fixed-step simulation of the closed loop and its safety summary.

The integrator is forward Euler at the paper's step ``dt = 1e-4`` by default.  It is
deterministic (no random numbers, no threads inside a run), so a run reproduces bit for bit.
Every step is checked for entry into the unsafe set ``D``, not only the recorded ones.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from . import codegen, metrics
from .control import loop_args
from .manifold import SafeManifold
from .systems import SSMCWarning, check_finite_vector, check_number

_STATUS = {codegen.STATUS_OK: "ok", codegen.STATUS_NONFINITE: "nonfinite state",
           codegen.STATUS_SINGULAR: "singular g0", codegen.STATUS_CONVERGED: "converged",
           codegen.STATUS_UNSAFE_STOP: "stopped in D"}


@dataclass
class Summary:
    """What a run did.

    ``min_barrier_margin`` is the smallest signed distance to ``dD`` (negative inside ``D``)
    over the *recorded* states (every ``margin_sampled_every``-th step; ``entered_unsafe`` is
    checked at every step regardless, so keep ``record_every=1`` when the margin matters);
    ``reach_time`` the time from which ``||sigma - phi||`` stays inside the band one Euler
    step can cross, ``band_factor * dt * ||g0|| * k`` (``None`` for the nominal controller, or
    if it never settles); ``max_W0_rise_after_tf`` the largest one-step increase of ``W0``
    from ``t_f`` on (Theorem 1 says it decreases).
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

    def as_dict(self):
        return asdict(self)

    @property
    def safe(self):
        return not self.entered_unsafe

    def cli_dict(self):
        """The keys the command line's ``--json`` promises."""
        d = self.as_dict()
        return {k: d[k] for k in ("entered_unsafe", "first_unsafe_time", "min_barrier_margin", "reach_time",
                                  "final_norm", "max_abs_u", "steps")} | {"status": self.status}


@dataclass
class Trajectory:
    """The recorded time series of one run (every ``record_every``-th step)."""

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


def validate_step(dt, horizon):
    for name, v in (("dt", dt), ("horizon", horizon)):
        check_number(name, v, positive=True)
    nsteps = int(round(float(horizon) / float(dt)))
    if nsteps < 1:
        raise ValueError(f"dt: must not exceed the horizon ({dt} > {horizon})")
    if nsteps > 2_000_000_000:
        raise ValueError(f"dt: {dt} gives {nsteps} steps over {horizon} s; too many")
    return float(dt), nsteps


def validate_x0(manifold: SafeManifold, x0):
    x0 = check_finite_vector(x0, manifold.system.n, "x0")
    unsafe = manifold.energy.cbf.unsafe
    lev = float(unsafe.level_value(x0))
    if lev <= 0:
        where = "inside" if lev < 0 else "on the boundary of"
        raise ValueError(f"x0: {x0.tolist()} lies {where} the unsafe set D (d(x0) = {lev:.6g}); a safe start needs x0 outside [D]")
    return x0


def simulate(manifold: SafeManifold, controller, x0, horizon, dt=1e-4, *, disturbance=True, record_every=1,
             backend="numba", band_factor=4.0, stop_on_unsafe=False, conv_tol=0.0, check_phi=True):
    """Integrate the closed loop from ``x0`` for ``horizon`` seconds.

    Parameters
    ----------
    manifold : the :class:`~ssmc.manifold.SafeManifold` (system, ``W0``, ``F``).
    controller : :class:`~ssmc.control.NominalController`, :class:`~ssmc.control.RobustController`
        or :class:`~ssmc.control.UnitSMC`.
    x0 : the initial state; it must lie outside the closure of ``D``.
    horizon, dt : final time and Euler step (both > 0).
    disturbance : apply the system's ``delta`` and ``Delta_g`` (False: the nominal plant).
    record_every : keep every k-th step in the returned time series (safety is checked at
        every step regardless).
    backend : ``"numba"`` (compiled) or ``"python"`` (the same loop, interpreted).
    band_factor : width of the reaching band in units of one Euler step's reach.
    stop_on_unsafe, conv_tol : stop early on entering ``D`` or once ``||x|| < conv_tol``.
    """
    if not isinstance(manifold, SafeManifold):
        raise ValueError(f"manifold: expected a SafeManifold, got {type(manifold).__name__}")
    dt, nsteps = validate_step(dt, horizon)
    x0 = validate_x0(manifold, x0)
    try:
        record_every = int(record_every)
    except (TypeError, ValueError):
        raise ValueError(f"record_every: expected a positive integer, got {record_every!r}") from None
    if record_every < 1:
        raise ValueError(f"record_every: expected a positive integer, got {record_every}")
    m = manifold.system.m
    sysm = manifold.system
    args = loop_args(controller, m)
    mode, tf = args.mode, args.tf
    if mode == codegen.MODE_ROBUST and check_phi:
        controller.phi.check(manifold, x0, warn=True)
    W0x0 = float(manifold.energy.numeric("W0")(x0))
    if manifold.region.contains(x0) and W0x0 > 0:
        warnings.warn(f"x0 = {x0.tolist()} lies in D0 (W0 = {W0x0:.4g} > 0); Lemma 1 assumes x0 outside D0",
                      SSMCWarning, stacklevel=2)
    mod = codegen.load(manifold, backend)
    nrec = nsteps // record_every + 1
    n = sysm.n
    X = np.zeros((nrec, n))
    U = np.zeros((nrec, m))
    UN = np.zeros((nrec, m))
    S = np.zeros((nrec, m))
    P = np.zeros((nrec, m))
    W = np.zeros(nrec)
    Bv = np.zeros(nrec)
    K = np.zeros(nrec)
    stats = np.zeros(len(codegen.STATS))
    mod.run(x0, dt, nsteps, mode, args.pa, args.pb, args.pc, tf, args.q, args.gamma, sysm.eps, sysm.mu,
            bool(disturbance), args.boundary_layer, float(band_factor), record_every, bool(stop_on_unsafe),
            float(conv_tol), X, U, UN, S, P, W, Bv, K, stats)
    st = dict(zip(codegen.STATS, stats.tolist()))
    steps = int(st["steps"])
    keep = steps // record_every + 1
    status = _STATUS[int(st["status"])]
    if status in ("nonfinite state", "singular g0"):
        keep = max(1, (steps - 1) // record_every + 1)
        warnings.warn(f"simulation stopped at t = {steps * dt:.6g}: {status}", SSMCWarning, stacklevel=2)
    tvec = np.arange(keep) * record_every * dt
    X, U, UN, S, P, W, Bv, K = (a[:keep] for a in (X, U, UN, S, P, W, Bv, K))
    margin, imin = metrics.min_margin(manifold.energy.cbf.unsafe, X)
    last_out = int(st["last_outside_band"])
    if mode == codegen.MODE_NOMINAL:
        reach = None
    elif last_out >= steps:
        reach = None
    else:
        reach = (last_out + 1) * dt
    summary = Summary(
        controller=controller.name, entered_unsafe=bool(st["entered"]),
        first_unsafe_time=(st["first_unsafe_step"] * dt if st["entered"] else None),
        min_barrier_margin=float(margin), min_barrier_margin_time=float(tvec[imin]), reach_time=reach,
        final_norm=float(st["final_norm"]), max_abs_u=float(st["max_abs_u"]), steps=steps, dt=dt, status=status,
        entered_F_time=(st["first_F_step"] * dt if st["first_F_step"] >= 0 else None),
        max_W0_rise_after_tf=(st["max_W0_increase_after_tf"] if np.isfinite(st["max_W0_increase_after_tf"]) else None),
        tf=(tf if mode == codegen.MODE_ROBUST else None), x0=x0.tolist(), margin_sampled_every=record_every)
    return Trajectory(tvec, X, U, UN, S, P, W, Bv, K, summary)
