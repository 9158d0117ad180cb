"""A safe-SMC problem: a system, its energy function, its safe manifold and a scenario.

:class:`Problem` is the container of any problem: the paper's two examples
(:mod:`ssmc.examples`) as well as a user's own system (the book's chapter 11).  It checks its
design (:meth:`Problem.check`), gives the scenario's planned transient for a start
(:meth:`Problem.default_transient`) and builds any of the three laws by name with its own
parameters (:meth:`Problem.controller`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .control import CONTROLLERS, NominalController, RobustController, UnitSMC
from .filters import FILTERS, SafetyFilter
from .energy import EnergyFunction
from .errors import SSMCError, check_number
from .manifold import SafeManifold
from .systems import UncertainSystem
from .transient import TrigTransient


@dataclass
class Problem:
    """A safe-SMC problem: a system, its energy function, its safe manifold and a scenario.

    The container of any problem, the paper's two examples (:func:`ssmc.examples.example2`,
    :func:`ssmc.examples.example3`) as well as a user's own system (the book's chapter 11).

    Parameters
    ----------
    name : str
        The problem's name.
    system : UncertainSystem
        The plant.
    energy : EnergyFunction
        ``W0``.
    manifold : SafeManifold
        The safe sliding manifold.
    q, gamma : float
        The controller's parameters.
    initial_conditions : list of tuple
        The scenario's starts.
    transients : dict
        ``x0 -> TrigTransient``: the scenario's planned transients (may be empty).
    horizon : float
        The default length of a run.
    dt : float, optional
        The default Euler step (``1e-4``).
    notes : dict, optional
        What a reader must know about the problem (e.g. the paper's printed values).

    Raises
    ------
    SSMCError
        When a part is of the wrong kind or belongs to another problem (the manifold not built on
        this energy, the energy not on this system), or a number is not finite and positive
        (``q``, ``gamma``, ``horizon``, ``dt``; ``dt <= horizon``): refused here, not at the
        first run.
    """

    name: str
    system: UncertainSystem
    energy: EnergyFunction
    manifold: SafeManifold
    q: float
    gamma: float
    initial_conditions: list
    transients: dict
    horizon: float
    dt: float = 1e-4
    notes: dict = field(default_factory=dict)

    def __post_init__(self):
        for part, kind in (("system", UncertainSystem), ("energy", EnergyFunction), ("manifold", SafeManifold)):
            if not isinstance(getattr(self, part), kind):
                raise SSMCError(f"Problem {self.name!r}: {part} must be a {kind.__name__}, got "
                                f"{type(getattr(self, part)).__name__}")
        if self.manifold.energy is not self.energy or self.energy.system is not self.system:
            raise SSMCError(f"Problem {self.name!r}: the manifold, the energy and the system must be one "
                            "construction: build the SafeManifold on this EnergyFunction, and that on this system")
        for name in ("q", "gamma", "horizon", "dt"):
            check_number(f"Problem {self.name!r}: {name}", getattr(self, name), positive=True)
        if float(self.dt) > float(self.horizon):
            raise SSMCError(f"Problem {self.name!r}: dt = {float(self.dt):g} exceeds the horizon "
                            f"{float(self.horizon):g} s; a run needs dt <= horizon")

    @property
    def states(self):
        return self.system.states

    def controller(self, kind, phi=None, *, x0=None, q=None, gamma=None, boundary_layer=0.0, **filter_params):
        """The law ``kind`` with this problem's parameters: the one controller-by-name of the package.

        Parameters
        ----------
        kind : {"nominal", "robust", "smc", "cbf-qp", "robust-cbf", "issf", "tissf"}
            The nominal law, safe SMC (``u_nom + u_rob`` with a planned transient), SMC without
            ``phi``, or a safety filter (:mod:`ssmc.filters`).
        phi : TrigTransient, optional
            The robust law's planned transient.
        x0 : array_like, optional
            Robust law without ``phi``: the start whose scenario transient to use
            (:meth:`default_transient`).
        q, gamma : float, optional
            The controller's parameters (default: this problem's).
        boundary_layer : float, optional
            The unit control's saturation (robust and SMC laws; default 0, the paper's law).
        **filter_params
            For a safety filter (``kind`` one of :data:`ssmc.filters.FILTERS`): ``cbf_alpha``,
            ``issf_eps``, ``tissf_eps0``, ``tissf_rate``, ``robust_term``, ``a_tol`` of
            :class:`ssmc.filters.SafetyFilter` (its defaults where not given).

        Returns
        -------
        NominalController, RobustController, UnitSMC or SafetyFilter

        Raises
        ------
        SSMCError
            For an unknown ``kind``, or a robust law with neither ``phi`` nor ``x0``.
        """
        q = self.q if q is None else q
        gamma = self.gamma if gamma is None else gamma
        if kind in FILTERS:
            return SafetyFilter(kind, q=q, gamma=gamma, **filter_params)
        if filter_params:
            raise SSMCError(f"{', '.join(sorted(filter_params))}: parameters of a safety filter, not of the "
                            f"{kind!r} law")
        if kind == "nominal":
            return NominalController(gamma=gamma)
        if kind == "smc":
            return UnitSMC(q=q, gamma=gamma, boundary_layer=boundary_layer)
        if kind == "robust":
            if phi is None:
                if x0 is None:
                    raise SSMCError("phi: the robust law needs its planned transient; give phi, or x0 for the "
                                    "scenario's (Problem.default_transient)")
                phi = self.default_transient(x0)
            return RobustController(phi, q=q, gamma=gamma, boundary_layer=boundary_layer)
        raise SSMCError(f"kind: expected one of {', '.join(CONTROLLERS)}, got {kind!r}")

    def check(self, budget=None):
        """Every check of the design and of the scenario's transients, as a table
        (:func:`ssmc.checks.check_design`, its time-dependent bounds over the scenario's
        horizon): name, holds, evidence, where it fails.

        Parameters
        ----------
        budget : int, optional
            The points of each sampled check (default: :mod:`ssmc.sampling`'s budget).

        Returns
        -------
        CheckTable
            One :class:`~ssmc.checks.CheckRow` per check, with P.1-P.3 of each of
            :attr:`transients` from its start.

        Raises
        ------
        SSMCError
            When ``budget`` is refused (:func:`ssmc.sampling.resolve_budget`).
        """
        from .checks import check_design

        return check_design(self.manifold, self.transients, budget=budget, horizon=self.horizon)

    def default_transient(self, x0):
        """The paper's phi for a paper initial condition; else the family's default design.

        For the 2-D system the default is ``alpha = sigma(0)/2, beta = 0`` (first zero at pi);
        for the unicycle it is ``phi(t) = sigma(0) cos t`` (first zero at pi/2).

        Parameters
        ----------
        x0 : array_like
            The start.

        Returns
        -------
        TrigTransient
            The scenario's transient of ``x0`` (matched to ``1e-12``), else, for a system with one
            input, :meth:`TrigTransient.paper_family` and otherwise :meth:`TrigTransient.cosine`, from
            ``sigma(x0)``.

        Raises
        ------
        SSMCError
            When ``x0`` is no scenario start and not n finite numbers (:meth:`SafeManifold.sigma_at`).
        """
        key = tuple(np.round(np.asarray(x0, dtype=float), 12))
        for k, phi in self.transients.items():
            if np.allclose(k, key, rtol=0, atol=1e-12):
                return phi
        s0 = self.manifold.sigma_at(x0)
        if self.system.m == 1:
            return TrigTransient.paper_family(alpha=float(s0[0]) / 2, beta=0.0)
        return TrigTransient.cosine(s0)
