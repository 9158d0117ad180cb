"""The planned transient ``phi(t)`` of the reaching phase (Section III-B, properties P.1-P.3).

:class:`TrigTransient` is the family both examples use, componentwise

    phi_i(t) = a_i + b_i cos t + c_i sin t   for 0 <= t < t_f,     phi(t) = 0 for t >= t_f,

with ``t_f`` the exact first positive time at which every component vanishes (P.3).  The
paper's scalar family ``alpha + alpha cos t + beta sin t`` is :meth:`TrigTransient.paper_family`;
Example 3's ``sigma(0) cos t`` is :meth:`TrigTransient.cosine`.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from .errors import check_finite_vector, check_number, SSMCError, SSMCWarning
from . import digits
from .digits import rounded


def _positive_zeros(a, b, c, upto):
    """All zeros of ``a + b cos t + c sin t`` in ``(0, upto]``, exactly (closed form)."""
    R = math.hypot(b, c)
    if R == 0.0:
        return None if a == 0.0 else []  # None: identically zero
    if abs(a) > R:
        return []
    theta = math.atan2(c, b)
    base = math.acos(max(-1.0, min(1.0, -a / R)))
    zs = []
    kmax = int(upto / (2 * math.pi)) + 2
    for k in range(-1, kmax + 1):
        for sgn in (1.0, -1.0):
            tz = theta + sgn * base + 2 * math.pi * k
            if 1e-12 < tz <= upto:
                zs.append(tz)
    return sorted(set(zs))


class TrigTransient:
    """``phi(t) = a + b cos t + c sin t`` (componentwise) until ``t_f``, then 0.

    ``t_f`` is computed, never typed: the first ``t > 0`` that zeroes every component.

    Parameters
    ----------
    a, b, c : array_like
        The coefficients, one per input (scalars for one input); finite.
    label : str, optional
        A name for tables and legends.
    tf : float, optional
        A hand-typed ``t_f``.  When it is not the first common zero, ``phi`` jumps at ``tf``:
        an :class:`~ssmc.errors.SSMCWarning` says that P.3 fails, and ``jump_at_tf`` holds the
        jump.

    Raises
    ------
    SSMCError
        For coefficients of different lengths or not finite, a ``tf`` that is not positive,
        or no common zero within ``4 pi`` (P.3 cannot hold).

    See Also
    --------
    paper_family : Example 2's family ``alpha + alpha cos t + beta sin t``.
    cosine : ``sigma(x0) cos t``, the default for several inputs.
    """

    def __init__(self, a, b, c, label=None, tf=None):
        # perturbed by value when a digits study perturbs the problem's parameters (ssmc.digits):
        # equal coefficients (alpha + alpha cos t) stay equal, so phi keeps its zeros' structure
        self.a, self.b, self.c = (np.vectorize(digits.parameter, otypes=[float])(np.atleast_1d(np.asarray(w, dtype=float)))
                                  for w in (a, b, c))
        if not (self.a.shape == self.b.shape == self.c.shape) or self.a.ndim != 1:
            raise SSMCError(f"phi: a, b, c must be vectors of one length, got {self.a.shape}, {self.b.shape}, {self.c.shape}")
        for name, v in (("a", self.a), ("b", self.b), ("c", self.c)):
            if not np.all(np.isfinite(v)):
                raise SSMCError(f"phi: coefficient {name} must be finite, got {v.tolist()}")
        self.label = label
        self.tf_exact = self._first_common_zero()
        self.tf = self.tf_exact
        self.jump_at_tf = 0.0
        if tf is not None:
            tfv = check_number("tf", tf, positive=True)
            self.tf = tfv
            left = self.a + self.b * math.cos(tfv) + self.c * math.sin(tfv)
            self.jump_at_tf = float(np.linalg.norm(left))
            if abs(tfv - self.tf_exact) > 1e-12:
                warnings.warn(f"tf = {tfv:g} is not the first zero of phi ({self.tf_exact:.10g}); phi jumps by "
                              f"{self.jump_at_tf:.3g} at tf, so P.3 fails (phi is not continuous at t_f)",
                              SSMCWarning, stacklevel=2)

    # -------------------------------------------------------------- constructors
    @classmethod
    def paper_family(cls, alpha, beta, tf=None):
        """The scalar family of Example 2, ``alpha + alpha cos t + beta sin t``.

        Since ``phi = 2 cos(t/2) (alpha cos(t/2) + beta sin(t/2))`` its zeros are ``t = pi``
        and ``tan(t/2) = -alpha/beta``; ``t_f = 2 atan(-alpha/beta)`` when ``alpha`` and
        ``beta`` have opposite signs, else ``pi``.

        Parameters
        ----------
        alpha, beta : float
            The family's coefficients.
        tf : float, optional
            ``t_f`` given by hand (default: the first zero, as above).

        Returns
        -------
        TrigTransient
            A scalar transient (m = 1).

        Raises
        ------
        SSMCError
            When ``alpha`` or ``beta`` is not a finite number.
        """
        alpha, beta = check_number("alpha", alpha), check_number("beta", beta)
        return cls([alpha], [alpha], [beta], label=f"alpha={alpha:g}, beta={beta:g}", tf=tf)

    @classmethod
    def cosine(cls, amplitude):
        """``phi(t) = amplitude cos t`` (Example 3), ``t_f = pi/2``.

        Parameters
        ----------
        amplitude : float or array_like
            The amplitude of each component (e.g. ``sigma(x0)``).

        Returns
        -------
        TrigTransient
            Labelled ``"cos"``.
        """
        amp = np.atleast_1d(np.asarray(amplitude, dtype=float))
        return cls(np.zeros_like(amp), amp, np.zeros_like(amp), label="cos")

    # -------------------------------------------------------------- values
    @property
    def m(self):
        return len(self.a)

    def _first_common_zero(self, upto=4 * math.pi):
        common = None
        for a, b, c in zip(self.a, self.b, self.c):
            zs = _positive_zeros(float(a), float(b), float(c), upto)
            if zs is None:
                continue
            if common is None:
                common = zs
            else:
                common = [z for z in common if any(abs(z - w) < 1e-9 for w in zs)]
        if common is None:
            raise SSMCError("phi: identically zero; use the controller without phi instead")
        if not common:
            raise SSMCError(f"phi: the components have no common zero in (0, 4 pi]; P.3 cannot hold for a={self.a.tolist()}, b={self.b.tolist()}, c={self.c.tolist()}")
        return float(common[0])

    def __call__(self, t):
        """``phi(t)`` for scalar or array ``t``; shape ``(m,)`` or ``(len(t), m)``."""
        tt = np.asarray(t, dtype=float)
        val = self.a + self.b * np.cos(tt)[..., None] + self.c * np.sin(tt)[..., None]
        return np.where((tt < self.tf)[..., None], val, 0.0)

    def derivative(self, t):
        """``phi'(t)``; zero from ``t_f`` on (``phi'`` jumps at ``t_f``).

        Parameters
        ----------
        t : float or array_like
            Times.

        Returns
        -------
        numpy.ndarray
            Shape ``t.shape + (m,)``.
        """
        tt = np.asarray(t, dtype=float)
        val = -self.b * np.sin(tt)[..., None] + self.c * np.cos(tt)[..., None]
        return np.where((tt < self.tf)[..., None], val, 0.0)

    def as_arrays(self):
        """(a, b, c, t_f) for the compiled loop.

        Returns
        -------
        a, b, c : numpy.ndarray
            Copies of the coefficients of ``phi(t) = a + b cos t + c sin t``, length m.
        tf : float
            ``t_f``.
        """
        return self.a.copy(), self.b.copy(), self.c.copy(), float(self.tf)

    def __repr__(self):
        return f"TrigTransient(a={self.a.tolist()}, b={self.b.tolist()}, c={self.c.tolist()}, tf={self.tf:.6g})"

    # -------------------------------------------------------------- properties P.1-P.3
    def check(self, manifold, x0, *, warn=True, samples=None):
        """Check P.1-P.3 for the initial condition ``x0``.

        * P.2: ``phi(0) = sigma(x0)``; when it fails a :class:`~ssmc.errors.SSMCWarning` is
          issued (the remark on unknown initial conditions applies: ``sigma`` meets ``phi``
          only after a time ``T``).
        * P.3: ``phi(t) = 0`` for ``t >= t_f`` and ``phi`` continuous at ``t_f`` (a ``t_f``
          given by hand that is not a zero of ``phi`` is warned about when the transient is made).
        * P.1: the image of ``phi`` on ``[0, t_f]`` lies in ``Sigma = {sigma(x) : x not in F}``,
          tested against ``sigma`` on sample points outside ``F`` (a box of samples; with a
          coarse sampling this is a necessary check, not a proof); a failure is warned about.

        Parameters
        ----------
        manifold : SafeManifold
            The manifold whose ``sigma`` and ``F`` the properties use.
        x0 : array_like
            The initial condition.
        warn : bool, optional
            Issue the warnings of P.1 and P.2 (default True).
        samples : array_like, optional
            The points of P.1, shape (k, n) (default: 40000 uniform points of the box
            ``manifold.default_bounds(2.0)``, seed 0).

        Returns
        -------
        dict
            ``P1``, ``P2``, ``P3`` (bool), ``tf``, ``phi0``, ``sigma0``, their ``mismatch`` and
            ``sigma_range_outside_F`` (the sampled range of ``sigma`` off ``F``).

        Raises
        ------
        SSMCError
            When ``x0`` is not n finite numbers, ``phi`` does not have m components, or (without
            ``samples``) ``X`` is not a box.
        """
        x0 = check_finite_vector(x0, len(manifold.states), "x0")
        if len(self.a) != manifold.system.m:
            raise SSMCError(f"phi: has {len(self.a)} components, the system has m = {manifold.system.m} inputs")
        s0 = manifold.sigma_at(x0)
        p0 = self(0.0)
        mismatch = float(np.linalg.norm(s0 - p0))
        p2 = mismatch <= 1e-9 * max(1.0, float(np.linalg.norm(s0)))
        if not p2 and warn:
            # 10 significant digits: the message reads the same on every machine (last bits differ)
            vec = lambda v: str([float(f"{c:.10g}") for c in v])  # noqa: E731
            warnings.warn(f"phi(0) = {vec(p0)} differs from sigma(x0) = {vec(s0)} by {mismatch:.4g}: "
                          "P.2 fails, so sigma reaches phi only after a time T (remark on unknown initial conditions)",
                          SSMCWarning, stacklevel=2)
        left = self.a + self.b * math.cos(self.tf) + self.c * math.sin(self.tf)
        p3 = bool(np.all(np.abs(left) < 1e-12 * max(1.0, float(np.abs(np.r_[self.a, self.b, self.c]).max()))))
        # phi must not vanish identically before t_f either: t_f is the *first* common zero
        p3 = p3 and self.tf <= self.tf_exact + 1e-12
        ts = np.linspace(0, self.tf, 400)
        img = self(ts)
        if samples is None:
            b = manifold.default_bounds(2.0)
            rng = np.random.default_rng(0)
            samples = rng.uniform(b[:, 0], b[:, 1], size=(40000, len(b)))
        samples = np.asarray(samples, dtype=float)
        out = samples[~manifold.F_contains(samples)]
        S = manifold.numeric("sigma")(out).reshape(len(out), -1)
        lo, hi = S.min(axis=0), S.max(axis=0)
        p1 = bool(np.all((img.min(axis=0) >= lo) & (img.max(axis=0) <= hi)))
        if not p1 and warn:
            warnings.warn(f"phi spans {rounded(img.min(axis=0), 4)} .. {rounded(img.max(axis=0), 4)} "
                          f"on [0, t_f], outside the range {rounded(lo, 4)} .. {rounded(hi, 4)} "
                          "of sigma off F (sampled): P.1 fails, so sigma can follow phi only inside F, if at all",
                          SSMCWarning, stacklevel=2)
        return {"P1": p1, "P2": bool(p2), "P3": p3, "tf": self.tf, "phi0": p0.tolist(), "sigma0": s0.tolist(),
                "mismatch": mismatch, "sigma_range_outside_F": [lo.tolist(), hi.tolist()]}
