"""The safe sliding manifold (Section III-A).

* the sliding variable ``sigma = (grad W0 . g)^T`` (an m-vector; the paper writes it as a row),
* its Jacobian ``d sigma / dx`` and ``g0 = (d sigma / dx) g``,
* the set ``F`` that must hold the unsafe part of ``{sigma = 0}``: ``F = X`` (Example 3),
  ``F = D0`` or ``F = {x in X : W0 > -eta}`` with ``eta`` from the points where ``{sigma = 0}``
  meets ``dX`` (Example 2),
* the box the checks sample (:meth:`SafeManifold.default_bounds`).

The zero set ``{sigma = 0}`` (projections, the traced arcs) is :mod:`ssmc.zero_set`; the checks
of Assumption 2 and of ``g0`` are :mod:`ssmc.manifold_checks`.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from . import sampling
from .smoothness import classical
from .energy import EnergyFunction
from .projection import project_to_zero_set
from .symbolic import Split, SplitFunction, lambdify_points
from .errors import check_finite_vector, SSMCError


class SafeManifold:
    """``sigma``, its Jacobian, ``g0`` and the set ``F`` for an :class:`~ssmc.energy.EnergyFunction`.

    Parameters
    ----------
    energy : the energy function ``W0``.
    F : ``"X"`` (``F = X``), ``"D0"`` (``F = {x in X : W0 > 0}``), ``"eta"`` (``F = {x in X :
        W0 > -eta}`` with ``eta`` computed by :meth:`eta_from_crossings`) or a number ``eta``.
    sigma_from : ``"W0"`` -- ``sigma = grad W0 . g`` (Section III-A), or ``"V"`` --
        ``sigma = grad V . g`` everywhere (Remark 1: when ``{grad V . g = 0}`` avoids ``D`` the
        SSM is built from the CLF alone).  Outside ``X`` the two coincide, since ``B`` is
        constant there; they differ only inside ``F = X``, where the paper leaves ``sigma``
        undefined.  Example 3 uses ``"V"``: the paper writes its sliding variable as
        ``grad V . g``.  The nominal control always uses ``grad W0``.
    """

    def __init__(self, energy: EnergyFunction, F="eta", sigma_from="W0"):
        self.energy = energy
        self.system = energy.system
        self.states = energy.states
        self.region = energy.region
        g = self.system.g
        if sigma_from not in ("W0", "V"):
            raise SSMCError(f"sigma_from: expected 'W0' or 'V', got {sigma_from!r}")
        self.sigma_from = sigma_from
        if sigma_from == "W0":
            self.sigma = energy.grad.map(lambda G: (G * g).T)
        else:
            sV = (sp.Matrix([energy.V]).jacobian(self.states) * g).T
            self.sigma = Split(sV, sV)
        # classical derivatives: off its kink sets a C^2 W0 has no DiracDelta terms (|x|^3 -> 6|x|)
        self.jacobian = self.sigma.map(lambda s: s.jacobian(self.states).applyfunc(classical))
        self.g0 = self.jacobian.map(lambda J: J * g)
        self._num = {}
        self._eta_info = None
        if isinstance(F, str):
            if F not in ("X", "D0", "eta"):
                raise SSMCError(f"F: expected 'X', 'D0', 'eta' or a number, got {F!r}")
            self.F_kind = F
            self.eta = None if F != "eta" else self.eta_from_crossings()["eta"]
        else:
            self.F_kind = "eta"
            self.eta = float(F)
            if not np.isfinite(self.eta):
                raise SSMCError(f"F: eta must be finite, got {F}")

    # ------------------------------------------------------------------ numeric versions
    def numeric(self, which):
        """numpy function of points (..., n) for ``"sigma"``, ``"jacobian"`` or ``"g0"``.

        Parameters
        ----------
        which : {"sigma", "jacobian", "g0"}
            The sliding variable, its Jacobian or ``g0`` (built once, then cached).

        Returns
        -------
        SplitFunction
            The function of points (..., n), each branch where it applies.
        """
        if which not in self._num:
            self._num[which] = SplitFunction(getattr(self, which), self.states, self.region)
        return self._num[which]

    def canonical_inputs(self):
        """The inputs this manifold was built from, for :func:`ssmc.memo.canonical` (results computed
        from it are kept on disk under their exact text).

        Returns
        -------
        tuple
        """
        return self.energy, self.F_kind, self.eta, self.sigma_from

    def sigma_at(self, x):
        """The sliding variable ``sigma`` at one state.

        Parameters
        ----------
        x : array_like
            A state, n finite numbers.

        Returns
        -------
        numpy.ndarray
            ``sigma(x)``, shape (m,).

        Raises
        ------
        SSMCError
            When ``x`` is not n finite numbers.
        """
        x = check_finite_vector(x, len(self.states), "x0")
        return self.numeric("sigma")(x).reshape(-1)

    # ------------------------------------------------------------------ the set F
    def F_contains(self, points):
        """Boolean mask of ``points`` (..., n) in ``F``.

        Parameters
        ----------
        points : array_like
            Shape (..., n).

        Returns
        -------
        numpy.ndarray of bool
            Shape (...): in ``X`` and, unless ``F = X``, ``W0 > 0`` (``F = D0``) or ``W0 > -eta``.
        """
        pts = np.asarray(points, dtype=float)
        inX = self.region.contains(pts)
        if self.F_kind == "X":
            return inX
        W = self.energy.numeric("W0")(pts)
        level = 0.0 if self.F_kind == "D0" else -self.eta
        return inX & (W > level)

    def eta_from_crossings(self):
        r"""The paper's construction of ``eta`` (Example 2).

        Find the points of ``dX`` where the outer sliding variable vanishes, evaluate ``W0``
        there and take ``eta = -max W0``: every crossing then has ``W0 <= -eta`` and lies on the
        closure of ``X \ F``.  Computed once, then cached.

        Returns
        -------
        dict
            ``eta``, the ``points`` (sorted by decreasing ``W0``) and their ``W0``.

        Raises
        ------
        SSMCError
            When ``X`` is not a box, or ``{sigma = 0}`` does not meet ``dX`` (take ``F = 'X'``).
        """
        if self._eta_info is not None:
            return self._eta_info
        reg = self.region
        b = reg.require_box("F = 'eta' (eta from the crossings of {sigma = 0} with dX)")
        n = len(b)
        sig_out = lambdify_points(self.sigma.outer, self.states)
        jac_out = lambdify_points(self.jacobian.outer, self.states)
        found = []
        for i in range(n):
            for side in (0, 1):
                k = sampling.grid_side(2001 if n == 2 else 81, n - 1, sampling.POINT_BUDGET // (2 * n))
                seeds = sampling.face_grid(b, i, side, k)

                def fun(p):
                    return sig_out(p).reshape(len(p), -1)

                def jac(p, i=i):
                    J = jac_out(p).copy()
                    J[:, :, i] = 0.0  # stay on the face
                    return J
                vals = fun(seeds)
                near = np.argsort(np.linalg.norm(vals, axis=1))[:50]
                pts = project_to_zero_set(fun, jac, seeds[near])
                pts = pts[np.all((pts >= b[:, 0] - 1e-12) & (pts <= b[:, 1] + 1e-12), axis=1)]
                found.extend(pts.tolist())
        if not found:
            raise SSMCError("F: {sigma = 0} does not meet dX; take F = 'X' instead")
        pts = np.unique(np.round(np.array(found), 10), axis=0)
        W = self.energy.numeric("W0")(pts)
        order = np.argsort(-W)
        pts, W = pts[order], W[order]
        self._eta_info = {"eta": float(-W[0]), "points": pts, "W0": W}
        return self._eta_info

    # ------------------------------------------------------------------ the checks' box
    def default_bounds(self, scale=1.6):
        """A box holding ``X`` and the origin, ``scale`` times as large.

        Parameters
        ----------
        scale : float, optional
            The factor (default 1.6).

        Returns
        -------
        numpy.ndarray
            Shape (n, 2): ``[-lim, lim]`` on every axis, ``lim = scale * max |bound of X|``.

        Raises
        ------
        SSMCError
            When ``X`` is not a box.
        """
        b = self.region.require_box("the default sample box of the checks")
        lim = np.abs(b).max() * scale
        return np.array([[-lim, lim]] * len(b))
