"""The three controllers of the paper.

* :class:`NominalController` -- the Sontag-like law of Section IV,
  ``u_nom = -(a + sqrt(a^2 + gamma |b|^4)) / (b b^T) b^T`` with ``a = grad W0 . f`` and
  ``b = grad W0 . g`` (``u_nom = 0`` where ``b = 0``).
* :class:`RobustController` -- ``u = u_nom + u_rob`` with the unit vector
  ``u_rob = -k(t, x) s / ||s||``, ``s = g0^T (sigma - phi(t))`` (Section III-B, eq. (6)).
* :class:`UnitSMC` -- the same unit control with ``phi = 0``: plain SMC without a planned
  transient, the paper's third controller of Example 3 (eq. (16)).

**Sign.**  With ``s = g0^T (sigma - phi)`` the paper's Lemma 1 computes
``d/dt (||sigma - phi||^2 / 2) = (sigma - phi)^T g0 ((I + Delta_g) u_rob + delta_0) - ...``, and
only the *minus* sign in ``u_rob = -k s/||s||`` makes the first term ``-k ||s|| (1 + ...)``.
The paper prints ``+k`` in eq. (16) for the controller without ``phi``; that sign drives
``sigma`` away from zero, so here all unit controls use the minus sign (see the errata).

**Gain (Lemma 1).**  ``k = (rho_0 + ||g0^{-1} phi'|| + q) / (1 + mu)`` with
``rho_0 = ||g0^{-1} (d sigma/dx)(f + g u_nom)|| + eps ||u_nom|| + rho(t)``, taken at its bound.

The arithmetic is in the generated loop (:mod:`ssmc.codegen`); these classes hold and validate
the parameters.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .transient import TrigTransient


def _positive(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: must be positive and finite, got {value!r}")
    return v


def _nonnegative(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{name}: must be >= 0 and finite, got {value!r}")
    return v


@dataclass(frozen=True)
class NominalController:
    """Sontag-like nominal control with parameter ``gamma > 0`` (the paper sets 2)."""

    gamma: float = 2.0
    name = "nominal"

    def __post_init__(self):
        object.__setattr__(self, "gamma", _positive("gamma", self.gamma))


@dataclass(frozen=True)
class RobustController:
    """``u_nom + u_rob`` with the planned transient ``phi`` (Lemma 1, Theorem 1).

    ``boundary_layer > 0`` replaces ``s/||s||`` by ``s / max(||s||, boundary_layer)``
    (a saturated unit control); 0 is the discontinuous law of the paper.
    """

    phi: TrigTransient
    q: float
    gamma: float = 2.0
    boundary_layer: float = 0.0
    name = "robust"

    def __post_init__(self):
        if not isinstance(self.phi, TrigTransient):
            raise ValueError(f"phi: expected a TrigTransient, got {type(self.phi).__name__}")
        object.__setattr__(self, "q", _positive("q", self.q))
        object.__setattr__(self, "gamma", _positive("gamma", self.gamma))
        object.__setattr__(self, "boundary_layer", _nonnegative("boundary_layer", self.boundary_layer))


@dataclass(frozen=True)
class UnitSMC:
    """``u_nom - k g0^T sigma / ||g0^T sigma||``: unit-vector SMC with no planned transient."""

    q: float
    gamma: float = 2.0
    boundary_layer: float = 0.0
    name = "smc"

    def __post_init__(self):
        object.__setattr__(self, "q", _positive("q", self.q))
        object.__setattr__(self, "gamma", _positive("gamma", self.gamma))
        object.__setattr__(self, "boundary_layer", _nonnegative("boundary_layer", self.boundary_layer))


CONTROLLERS = ("nominal", "robust", "smc")
