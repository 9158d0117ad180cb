"""The sympy -> numeric bridge: generate the closed-loop Euler integrator as a Python module.

For one :class:`~ssmc.manifold.SafeManifold` (system + energy + ``F``) the package prints every
expression the loop needs (``f``, ``g``, ``delta``, ``Delta_g``, ``rho``, ``W0``, ``B``,
``grad W0``, ``sigma``, ``d sigma/dx``, the region and unsafe-set tests) with common
subexpressions eliminated (:mod:`ssmc.codegen.printer`), makes the dimension-dependent lines of
every hole of the template :mod:`ssmc.loop_template` (:mod:`ssmc.codegen.snippets`), fills the
template (:mod:`ssmc.codegen.fill`) and writes the result, sealed, to a module file named by a
hash of the expressions, the generator and the template (:mod:`ssmc.codegen.store`).  The same
source is imported twice:

* with ``jit = numba.njit(cache=True)`` -- the compiled integrator (numba caches only functions
  defined in files, which is why the code is written to disk; the cache survives processes);
* with ``jit = identity`` -- the *same* loop as plain Python, used as the reference and in the
  benchmark.

Nothing here re-types a formula: every expression comes from the symbolic core, and the fixed
part of the loop (signatures, initialisation, the loop skeleton, the stop logic, the
statistics, the helpers ``evaluate`` and ``solve``, the parallel driver ``run_batch`` of
:mod:`ssmc.batch`, and the Sontag-like law :func:`~ssmc.loop_template.sontag_numerator`) is
the template's Python text.  The codes of controller mode and run status the loop and its
readers share are :mod:`ssmc.loop_codes`.

How the loop is written (performance; the numbers are in docs/performance.md): ``run()`` is
straight-line scalar code -- every vector of the step (``f``, ``g``, ``W0`` and its gradient,
``sigma``, ``g0``, ``u``...) is a set of local floats and every loop over ``N`` and ``M`` is
unrolled by the generator, with the floating-point operations in the order of the original array
loops, so the results are bit for bit those of the array version.  There are no arrays inside
the step and no calls but the scalar ``sontag_numerator``, which the compiler inlines: passing
arrays between compiled functions costs an atomic reference-count increment and decrement per
argument and call, which was ~40% of the step.  Work that does not depend on the state (the
disturbance, ``phi``) is done only when needed, the region test once per step, and recording
needs no division per step.  The array functions (``dyn``, ``energy_inner``, ``evaluate``...)
are still generated for callers outside the loop, and ``closed_loop()`` is the loop's step as a
vector field (for other integrators), made of the same template block.
"""
from __future__ import annotations

from .fill import fill_template, generate_source
from .store import (ModuleCache, cache, cache_dir, call_compiled, install, load, model_key, module_text, notice,
                    verified, write_sealed)

__all__ = ["ModuleCache", "cache", "cache_dir", "call_compiled", "fill_template", "generate_source", "install",
           "load", "model_key", "module_text", "notice", "verified", "write_sealed"]
