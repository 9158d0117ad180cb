"""The three controllers of the paper (and the safety filters of :mod:`ssmc.filters`, beside them).

* :class:`NominalController` -- the Sontag-like law of Section IV,
  ``u_nom = -(a + sqrt(a^2 + gamma |b|^4)) / (b b^T) b^T`` with ``a = grad W0 . f`` and
  ``b = grad W0 . g`` (``u_nom = 0`` where ``b = 0``).
* :class:`RobustController` -- ``u = u_nom + u_rob`` with the unit vector
  ``u_rob = -k(t, x) s / ||s||``, ``s = g0^T (sigma - phi(t))`` (Section III-B, eq. (7)).
* :class:`UnitSMC` -- the same unit control with ``phi = 0``: plain SMC without a planned
  transient, the paper's third controller of Example 3 (eq. (14)).

**Sign.**  With ``s = g0^T (sigma - phi)`` the paper's Lemma 1 computes
``d/dt (||sigma - phi||^2 / 2) = (sigma - phi)^T g0 ((I + Delta_g) u_rob + delta_0) - ...``, and
only the *minus* sign in ``u_rob = -k s/||s||`` makes the first term ``-k ||s|| (1 + ...)``.
The paper prints ``+k`` in eq. (14) for the controller without ``phi``; that sign drives
``sigma`` away from zero, so here all unit controls use the minus sign (see the errata).

**Gain (Lemma 1).**  ``k = (rho_0 + ||g0^{-1} phi'|| + q) / (1 + mu)`` with
``rho_0 = ||g0^{-1} (d sigma/dx)(f + g u_nom)|| + eps ||u_nom|| + rho(t)``, taken at its bound.

The arithmetic is in the generated loop (:mod:`ssmc.codegen`); these classes hold and validate
the parameters, and hand them to the loop as :class:`LoopArgs` (:func:`loop_args`).
"""
from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from . import digits
from .loop_codes import LoopArgs, MODE_NOMINAL, MODE_ROBUST, MODE_SMC
from .errors import check_number, SSMCError
from .filters import FILTERS, SafetyFilter
from .transient import TrigTransient


def _no_transient(mode, q, gamma, boundary_layer, m):
    return LoopArgs(mode, float(q), float(gamma), float(boundary_layer), np.zeros(m), np.zeros(m), np.zeros(m), 0.0)


def _positive(name, value):
    # a design parameter: perturbed by value when a digits study perturbs them (ssmc.digits)
    return digits.parameter(check_number(name, value, positive=True))


def _nonnegative(name, value):
    return digits.parameter(check_number(name, value, nonnegative=True))


@dataclass(frozen=True)
class NominalController:
    """Sontag-like nominal control with parameter ``gamma > 0`` (the paper sets 2).

    Parameters
    ----------
    gamma : float, optional
        The ``gamma > 0`` of the paper's Sontag-like formula for ``u_nom`` (default 2).

    Raises
    ------
    SSMCError
        For a ``gamma`` that is not a finite positive number.

    Notes
    -----
    ``u_nom`` is built on ``W0``: it contains the barrier and is unbounded where
    ``b = grad W0 . g`` vanishes near ``D``.
    """

    gamma: float = 2.0
    name = "nominal"

    def __post_init__(self):
        object.__setattr__(self, "gamma", _positive("gamma", self.gamma))

    def loop_args(self, m):
        """:class:`LoopArgs` for a system with ``m`` inputs.

        Parameters
        ----------
        m : int
            The system's number of inputs.

        Returns
        -------
        LoopArgs
            Mode nominal, ``q = 1.0``, this law's ``gamma``, no boundary layer, ``phi = 0``.
        """
        return _no_transient(MODE_NOMINAL, 1.0, self.gamma, 0.0, m)


@dataclass(frozen=True)
class RobustController:
    """``u_nom + u_rob`` with the planned transient ``phi`` (Lemma 1, Theorem 1).

    Parameters
    ----------
    phi : TrigTransient
        The planned transient the sliding variable follows while reaching (P.1-P.3), with one
        component per input.
    q : float
        The paper's ``q > 0``: the gain ``k(t, x)`` exceeds what the disturbance, the input-gain
        uncertainty and ``phi``'s rate need by ``q / (1 + mu)``.
    gamma : float, optional
        The nominal law's ``gamma > 0`` (default 2).
    boundary_layer : float, optional
        ``> 0`` replaces ``s/||s||`` by ``s / max(||s||, boundary_layer)`` (a saturated unit
        control); 0, the default, is the discontinuous law of the paper.

    Raises
    ------
    SSMCError
        For a ``phi`` that is not a :class:`~ssmc.transient.TrigTransient`, a ``q`` or
        ``gamma`` that is not finite and positive, or a negative ``boundary_layer``; at run time,
        for a ``phi`` whose number of components is not the system's ``m``.
    """

    phi: TrigTransient
    q: float
    gamma: float = 2.0
    boundary_layer: float = 0.0
    name = "robust"

    def __post_init__(self):
        if not isinstance(self.phi, TrigTransient):
            raise SSMCError(f"phi: expected a TrigTransient, got {type(self.phi).__name__}")
        object.__setattr__(self, "q", _positive("q", self.q))
        object.__setattr__(self, "gamma", _positive("gamma", self.gamma))
        object.__setattr__(self, "boundary_layer", _nonnegative("boundary_layer", self.boundary_layer))

    def loop_args(self, m):
        """:class:`LoopArgs` for a system with ``m`` inputs; ``phi`` must have ``m`` components.

        Parameters
        ----------
        m : int
            The system's number of inputs.

        Returns
        -------
        LoopArgs
            Mode robust, this law's ``q``, ``gamma``, boundary layer and ``phi``.

        Raises
        ------
        SSMCError
            When ``phi`` does not have ``m`` components.
        """
        if self.phi.m != m:
            raise SSMCError(f"phi: has {self.phi.m} components, the system has m = {m} inputs")
        pa, pb, pc, tf = self.phi.as_arrays()
        return LoopArgs(MODE_ROBUST, self.q, self.gamma, self.boundary_layer, pa, pb, pc, tf)


@dataclass(frozen=True)
class UnitSMC:
    """``u_nom - k g0^T sigma / ||g0^T sigma||``: unit-vector SMC with no planned transient.

    The robust law with ``phi = 0``: its reaching phase is not planned, so it may cross ``D``.

    Parameters
    ----------
    q : float
        The paper's ``q > 0`` in the gain ``k(t, x)``, as for :class:`RobustController`.
    gamma : float, optional
        The nominal law's ``gamma > 0`` (default 2).
    boundary_layer : float, optional
        ``> 0`` saturates the unit control as for :class:`RobustController` (default 0).

    Raises
    ------
    SSMCError
        For a ``q`` or ``gamma`` that is not finite and positive, or a negative
        ``boundary_layer``.
    """

    q: float
    gamma: float = 2.0
    boundary_layer: float = 0.0
    name = "smc"

    def __post_init__(self):
        object.__setattr__(self, "q", _positive("q", self.q))
        object.__setattr__(self, "gamma", _positive("gamma", self.gamma))
        object.__setattr__(self, "boundary_layer", _nonnegative("boundary_layer", self.boundary_layer))

    def loop_args(self, m):
        """:class:`LoopArgs` for a system with ``m`` inputs (``phi = 0``).

        Parameters
        ----------
        m : int
            The system's number of inputs.

        Returns
        -------
        LoopArgs
            Mode SMC, this law's ``q``, ``gamma`` and boundary layer, ``phi = 0``.
        """
        return _no_transient(MODE_SMC, self.q, self.gamma, self.boundary_layer, m)


#: The laws by name: the paper's three and the safety filters (:mod:`ssmc.filters`).
CONTROLLERS = ("nominal", "robust", "smc") + tuple(FILTERS)

#: The controller classes the generated loop implements.
CONTROLLER_TYPES = (NominalController, RobustController, UnitSMC, SafetyFilter)


def loop_args(controller, m):
    """``controller.loop_args(m)`` for one of :data:`CONTROLLER_TYPES`; a ValueError otherwise.

    Parameters
    ----------
    controller : NominalController, RobustController, UnitSMC or SafetyFilter
        The law.
    m : int
        The system's number of inputs.

    Returns
    -------
    LoopArgs

    Raises
    ------
    SSMCError
        A ``ValueError``: for another kind of controller, or a robust law whose ``phi`` does not
        have ``m`` components.
    """
    if not isinstance(controller, CONTROLLER_TYPES):
        raise SSMCError(f"controller: expected NominalController, RobustController, UnitSMC or SafetyFilter, "
                         f"got {type(controller).__name__}")
    return controller.loop_args(int(m))
