"""The small system with three inputs of the tests: ``tests/library/test_codegen.py`` runs it (the general-M
path of the loop), ``tests/library/test_golden_sources.py`` keeps its generated source."""
from __future__ import annotations

import sympy as sp

from ssmc.barrier import ControlBarrierFunction
from ssmc.energy import EnergyFunction
from ssmc.manifold import SafeManifold
from ssmc.systems import Region, UncertainSystem, t
from ssmc.transient import TrigTransient


def three_input_problem():
    """n = 3, m = 3: a state-dependent g (singular on x1 = 5, where its last column vanishes),
    disturbances in every channel, a box X = (1,3) x (-1,1)^2 and a ball D of radius 1/2 in it.
    Returns ``{"manifold", "x0", "phi", "q"}``."""
    x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)
    S = (x1, x2, x3)
    plant = UncertainSystem(S, f=[x2, -x1 + x3 / 2, -x3 + sp.sin(x1) / 4],
                            g=[[1, x3 / 4, 0], [0, 1, 0], [x2 / 4, 0, x1 - 5]],
                            delta=[sp.sin(3 * t) / 2, sp.cos(t) / 4, -sp.sin(t) / 3],
                            Delta_g=[[sp.sin(t) / 10, 0, 0], [0, 0, sp.cos(t) / 20], [0, 0, 0]],
                            rho=1 + sp.sin(t) ** 2 / 2, eps=0.12, mu=-0.1)
    X = Region.box(S, [(1, 3), (-1, 1), (-1, 1)])
    h = 1 / (1 - (x1 - 2) ** 2) + 1 / (1 - x2 ** 2) + 1 / (1 - x3 ** 2)   # -> oo on dX: a C^2 join
    cbf = ControlBarrierFunction(S, sp.exp(-h) - sp.exp(-sp.Rational(7, 2)), X, eps=sp.exp(-sp.Rational(7, 2)),
                                 unsafe_level=h - sp.Rational(7, 2))
    energy = EnergyFunction(plant, x1 ** 2 + x2 ** 2 + x3 ** 2, cbf, lam=10, kappa=-1)
    manifold = SafeManifold(energy, F="X")
    x0 = (3.5, 0.5, 0.8)
    phi = TrigTransient.cosine(manifold.sigma_at(x0))
    return {"manifold": manifold, "x0": x0, "phi": phi, "q": 1.0}
