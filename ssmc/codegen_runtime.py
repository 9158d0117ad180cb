"""Decorators the generated modules import (see :mod:`ssmc.codegen`): ``jit`` and ``jit_parallel``, per backend.

``jit_numba`` compiles the loop's functions and ``jit_parallel_numba`` the parallel driver
``run_batch`` (numba's on-disk cache next to the generated module); the ``_python`` pair leaves
them plain Python (the reference loop)."""
from numba import njit

#: Compiled, cached on disk next to the generated module.
jit_numba = njit(cache=True, nogil=True, error_model="numpy")
#: The parallel driver ``run_batch``: compiled with ``prange`` spread over the cores, cached on disk.
jit_parallel_numba = njit(cache=True, parallel=True)


def jit_python(fn):
    """Leave the function as plain Python (the reference loop)."""
    return fn


#: The driver as plain Python too (``prange`` is ``range`` outside numba).
jit_parallel_python = jit_python
