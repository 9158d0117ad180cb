"""The paper's two numerical examples, as instances of the general API.

* :func:`example2` -- the 2-D system of Examples 1 and 2 (Romdlony and Jayawardhana's Example 1
  with the disturbance ``delta(t) = -5 sin 10 t``).
* :func:`example3` -- the unicycle with drift of Example 3 (after Ong and Cortes).

Every parameter is the one the paper prints.  Where a printed value disagrees with the paper's
own formulas, the printed value is used here (so the trajectories are the paper's) and the
disagreement is recorded in :mod:`ssmc.paper` and on the book's errata page.
"""
from __future__ import annotations


import numpy as np
import sympy as sp

from .barrier import ControlBarrierFunction
from .energy import EnergyFunction
from .manifold import SafeManifold
from .problem import Problem
from .systems import Region, t, UncertainSystem
from .errors import SSMCError
from .transient import TrigTransient

x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)

#: Names accepted by :func:`get`.
NAMES = ("example2", "example3")

#: Where the disturbance of Example 3 enters: the paper prints a scalar for a two-input system.
EXAMPLE3_CHANNELS = {
    "first": (1, 0),     # the velocity input (our choice: see the book's Example 3 chapter)
    "second": (0, 1),    # the turning-rate input
    "both": (1, 1),      # both inputs: ||delta|| reaches 5 sqrt 2 > rho = 5
}




def example2(lam=1000, kappa=-0.7):
    """Examples 1-2: ``f = (x2, -s(x2) - x1)``, ``g = (0, 1)``, ``delta = -5 sin 10t``, ``Delta_g = 0``.

    ``V = x1^2 + x1 x2 + x2^2``, ``h = 1/(1-(x1-2)^2) + 1/(1-x2^2)`` on ``X = (1,3) x (-1,1)``,
    ``D = {h < 4}``, ``B = exp(-h) - exp(-4)``, ``lambda = 1000``, ``kappa = -0.7``,
    ``F = {x in X : W0 > -eta}`` with ``eta`` from the crossings of ``{sigma = 0}`` with ``dX``,
    ``q = 0.5``, ``rho = 5``, ``gamma = 2``.

    Parameters
    ----------
    lam, kappa : float, optional
        The ``lambda`` and ``kappa`` of ``W0 = V + lambda B + kappa`` (default: the paper's).

    Returns
    -------
    Problem
        With the paper's three starts and their transients, horizon 15 s, and ``notes`` holding
        ``h``, ``s`` and the paper's ``t_f``.

    Notes
    -----
    Eq. (5) of the paper is this ``D``, eq. (6) this ``W0``.
    """
    states = (x1, x2)
    s = (sp.Rational(4, 5) + sp.Rational(1, 5) * sp.exp(-100 * sp.Abs(x2))) * sp.tanh(10 * x2) + x2
    system = UncertainSystem(states, f=[x2, -s - x1], g=[[0], [1]], delta=[-5 * sp.sin(10 * t)],
                             rho=5, eps=0, mu=0, name="example2")
    X = Region.box(states, [(1, 3), (-1, 1)])
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2)
    cbf = ControlBarrierFunction(states, sp.exp(-h) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=h - 4)
    V = x1 ** 2 + x1 * x2 + x2 ** 2
    energy = EnergyFunction(system, V, cbf, lam=lam, kappa=kappa)
    manifold = SafeManifold(energy, F="eta")
    ics = [(3.5, 1.5), (2.0, 1.0), (2.5, 1.25)]
    transients = {
        (3.5, 1.5): TrigTransient.paper_family(alpha=3, beta=-1),
        (2.0, 1.0): TrigTransient.paper_family(alpha=2, beta=2),
        (2.5, 1.25): TrigTransient.paper_family(alpha=2.5, beta=0.75),
    }
    return Problem("example2", system, energy, manifold, q=0.5, gamma=2.0, initial_conditions=ics,
                        transients=transients, horizon=15.0,
                        notes={"h": h, "s": s, "paper_tf": {(3.5, 1.5): 2.5, (2.0, 1.0): np.pi, (2.5, 1.25): np.pi},
                               # ... as the paper prints them
                               "paper_tf_text": {(3.5, 1.5): "2.5", (2.0, 1.0): "π", (2.5, 1.25): "π"}})


def example3(lam=487.5263, kappa=-8.7462, channel="first"):
    """Example 3: the unicycle with drift, ``f = (0, -x2, 0)``, ``g = [[cos x3, 0], [sin x3, 0], [0, 1]]``.

    ``delta = -5 sin 10t`` through ``channel`` (see :data:`EXAMPLE3_CHANNELS`),
    ``Delta_g = [[0.5 cos x3, 0], [0, 0]]`` (``eps = 0.5``, ``mu = -0.5``), ``V = ||x||^2 / 2``,
    ``z = sum 1/(1-(x_i - c_i)^2)`` on ``X = (1,3) x (1,3) x (pi/2-1, pi/2+1)``, ``D = {z < 4}``,
    ``lambda = 487.5263``, ``kappa = -8.7462``, ``F = X``, ``q = 2``, ``rho = 5``, ``gamma = 2``.

    Parameters
    ----------
    lam, kappa : float, optional
        The ``lambda`` and ``kappa`` of ``W0`` (default: the paper's).
    channel : {"first", "second", "both"}, optional
        The input(s) ``delta`` enters (default ``"first"``).

    Returns
    -------
    Problem
        With the paper's start ``(2, 2.5, pi)`` and its transient, horizon 10 s; the sliding
        variable comes from ``V`` alone (Remark 1).

    Raises
    ------
    SSMCError
        For an unknown ``channel``.

    Notes
    -----
    Eq. (13) of the paper gives this ``f`` and ``g`` of Example 3 (the unicycle with drift).
    """
    if channel not in EXAMPLE3_CHANNELS:
        raise SSMCError(f"channel: expected one of {sorted(EXAMPLE3_CHANNELS)}, got {channel!r}")
    states = (x1, x2, x3)
    c = EXAMPLE3_CHANNELS[channel]
    d = -5 * sp.sin(10 * t)
    system = UncertainSystem(states, f=[0, -x2, 0], g=[[sp.cos(x3), 0], [sp.sin(x3), 0], [0, 1]],
                             delta=[c[0] * d, c[1] * d], Delta_g=[[sp.Rational(1, 2) * sp.cos(x3), 0], [0, 0]],
                             rho=5, eps=0.5, mu=-0.5, name="example3")
    X = Region.box(states, [(1, 3), (1, 3), (sp.pi / 2 - 1, sp.pi / 2 + 1)])
    z = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - (x2 - 2) ** 2) + 1 / (1 - (x3 - sp.pi / 2) ** 2)
    cbf = ControlBarrierFunction(states, sp.exp(-z) - sp.exp(-4), X, eps=sp.exp(-4), unsafe_level=z - 4)
    V = (x1 ** 2 + x2 ** 2 + x3 ** 2) / 2
    energy = EnergyFunction(system, V, cbf, lam=lam, kappa=kappa)
    # Remark 1: {grad V . g = 0} = {x1 = x3 = 0} misses D, so the SSM comes from the CLF alone
    manifold = SafeManifold(energy, F="X", sigma_from="V")
    x0 = (2.0, 2.5, float(np.pi))
    transients = {x0: TrigTransient.cosine([-2.0, float(np.pi)])}
    return Problem("example3", system, energy, manifold, q=2.0, gamma=2.0, initial_conditions=[x0],
                        transients=transients, horizon=10.0,
                        notes={"z": z, "channel": channel, "paper_tf": {x0: np.pi / 2}, "paper_tf_text": {x0: "π/2"}})


_CACHE = {}


def get(name, **kwargs):
    """The example called ``name`` (one of :data:`NAMES`), built once per argument set.

    Parameters
    ----------
    name : {"example2", "example3"}
        The example.
    **kwargs
        The arguments of :func:`example2` or :func:`example3`.

    Returns
    -------
    Problem
        The same object for the same name and arguments.

    Raises
    ------
    SSMCError
        For an unknown ``name``, or arguments the builder refuses.
    """
    builders = {"example2": example2, "example3": example3}
    if name not in builders:
        raise SSMCError(f"example: unknown example {name!r}; expected one of {', '.join(NAMES)}")
    key = (name, tuple(sorted(kwargs.items())))
    if key not in _CACHE:
        _CACHE[key] = builders[name](**kwargs)
    return _CACHE[key]
