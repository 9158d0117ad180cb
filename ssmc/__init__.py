"""ssmc: safe sliding mode control, after Gomez, Cruz-Ancona and Fridman.

A program needs one import line::

    import ssmc
    ex = ssmc.examples.get("example2")
    tr = ssmc.simulate(ex.manifold, ssmc.RobustController(ex.default_transient((3.5, 1.5)), q=ex.q),
                       (3.5, 1.5), 15.0)

Data flows one way::

    symbolic problem -> compiled problem -> closed loop -> trajectory -> metrics / figures

The symbolic core (:mod:`ssmc.systems`, :mod:`ssmc.energy`, :mod:`ssmc.manifold`) holds every
expression once, in sympy.  :mod:`ssmc.codegen` turns those expressions into numeric code,
:mod:`ssmc.simulation` integrates the closed loop and :mod:`ssmc.metrics` judges it.

The names of :data:`__all__` are resolved on first use (a module ``__getattr__``), so
``import ssmc`` imports nothing else and changes nothing: no sympy, no numba, no files.
Submodules (``ssmc.examples``, ``ssmc.plotting``, ...) are reached the same way.  Plotting is
kept apart: it is ``ssmc.plotting``, never a top-level name.
"""
import importlib

__version__ = "0.1.0"

#: Every public name of the package, and the module that defines it.
_API = {
    # the problem (Section II) and the construction (Section III)
    "t": "systems",
    "Region": "systems",
    "UncertainSystem": "systems",
    "UnsafeSet": "barrier",
    "ControlBarrierFunction": "barrier",
    "EnergyFunction": "energy",
    "SafeManifold": "manifold",
    "TrigTransient": "transient",
    "Problem": "problem",
    # the controllers
    "NominalController": "control",
    "RobustController": "control",
    "UnitSMC": "control",
    # the mainstream beside them: CBF-QP, robust-CBF and ISSf safety filters
    "SafetyFilter": "filters",
    # the checks of a design
    "check_design": "checks",
    "connectivity": "manifold_checks",
    "components": "manifold_checks",
    "g0_singularity": "manifold_checks",
    "zero_set_arcs": "zero_set",
    "design_hypotheses": "hypotheses",
    "failed_hypotheses": "hypotheses",
    "auto_transient": "design",
    "reaching_design": "design",
    # runs: one, many, maps
    "simulate": "simulation",
    "Trajectory": "trajectory",
    "Summary": "trajectory",
    "simulate_batch": "batch",
    "BatchResult": "batch",
    "safety_map": "maps",
    "SafetyMap": "maps",
    "sweep": "maps",
    # reference solutions in continuous time
    "closed_loop_rhs": "continuous",
    "variable_step_run": "continuous",
    "sliding_reference": "sliding",
    "nominal_filippov": "filippov",
    # Dask
    "connect": "cluster",
    "local_cluster": "cluster",
    # refusals
    "SSMCError": "errors",
    "SSMCWarning": "errors",
}

__all__ = sorted(_API)

def _submodules():
    """The package's modules a program may reach as attributes (every one not named ``_*``)."""
    import pkgutil

    return {m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")}


def __getattr__(name):
    if name in _API:
        value = getattr(importlib.import_module(f".{_API[name]}", __name__), name)
        globals()[name] = value
        return value
    if name in _submodules():
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'ssmc' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__) | _submodules())
