"""Decorators the generated modules import (see :mod:`ssmc.codegen`)."""
from numba import njit

#: Compiled, cached on disk next to the generated module.
jit_numba = njit(cache=True, nogil=True, error_model="numpy")


def jit_python(fn):
    """Leave the function as plain Python (the reference loop)."""
    return fn
