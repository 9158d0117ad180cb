"""The codes the generated loop and the Python that reads it share: controller mode, run status, statistics.

The loop (:mod:`ssmc.loop_template`) imports the mode and status codes by name; numba reads a
module-level integer as a compile-time constant, so a named code compiles to the same machine
code as the bare number.  The readers (:mod:`ssmc.simulation`, :mod:`ssmc.batch`,
:mod:`ssmc.verdict`) compare with the same names, re-exported by :mod:`ssmc.codegen`.  The text
of this file is part of the cache key of the generated modules (:func:`ssmc.codegen.model_key`).
"""

from typing import NamedTuple

import numpy as np


#: The controller a run uses (``LoopArgs.mode``): the nominal law, the robust law with its
#: planned transient, or plain unit-vector SMC.
MODE_NOMINAL, MODE_ROBUST, MODE_SMC = 0, 1, 2
#: The safety filters (:mod:`ssmc.filters`), on the CLF-only nominal law: CBF-QP, robust CBF,
#: ISSf-CBF and tunable ISSf-CBF.  Every mode from ``MODE_CBF_QP`` on is a filter.
MODE_CBF_QP, MODE_ROBUST_CBF, MODE_ISSF, MODE_TISSF = 3, 4, 5, 6

#: The layout of the filters' parameter array ``fp`` (``LoopArgs.filter_params``): the class-K
#: rate ``alpha`` of ``alpha(psi) = alpha psi``, ISSf's ``eps``, the tunable ISSf's ``eps0`` and
#: ``rate`` (``eps(psi) = eps0 exp(rate psi)``), the tolerance on ``||L_g psi||`` below which an
#: active constraint is infeasible, and 1.0 when the unit-vector robust term is added (tier B).
FP_ALPHA, FP_EPS, FP_EPS0, FP_RATE, FP_TOL, FP_ROBUST_TERM = 0, 1, 2, 3, 4, 5
FP_SIZE = 6

#: Why the loop stopped: at the horizon, a non-finite state, a singular g0, ||x|| < conv_tol
#: (early stop), entry into D (early stop), the state left the divergence box, or a safety
#: filter's constraint was active with ``||L_g psi||`` at most its tolerance (infeasible).
STATUS_OK, STATUS_NONFINITE, STATUS_SINGULAR, STATUS_CONVERGED, STATUS_UNSAFE_STOP, STATUS_DIVERGED = 0, 1, 2, 3, 4, 5
STATUS_INFEASIBLE = 6
#: The statuses of a run that failed (its last state is not followed by the summary's search).
FAILED_STATUSES = (STATUS_NONFINITE, STATUS_SINGULAR, STATUS_DIVERGED, STATUS_INFEASIBLE)

#: The layout of the statistics array the loop writes (``stats[i]`` is the entry ``STATS[i]``).
STATS = ("entered", "first_unsafe_step", "last_outside_band", "max_abs_u", "min_level", "steps",
         "status", "first_F_step", "final_norm", "max_W0_increase_after_tf",
         "max_delta_excess", "delta_excess_step", "max_Delta_g_excess", "Delta_g_excess_step",
         "max_mu_excess", "mu_excess_step", "path_since_record", "min_abs_det_g0", "min_abs_det_g0_step",
         "det_g0_sign_change_step", "abs_det_g0_start", "tail_moved",
         "filter_active_steps", "min_active_Lg_psi")


class LoopArgs(NamedTuple):
    """The controller's arguments of the generated ``run`` and ``closed_loop``.

    Attributes
    ----------
    mode : int
        :data:`ssmc.loop_codes.MODE_NOMINAL`, ``MODE_ROBUST`` or ``MODE_SMC`` (0, 1, 2).
    q : float
        The gain margin of Lemma 1 (1.0 for the nominal controller, where it is unused).
    gamma : float
        The ``gamma`` of ``u_nom``.
    boundary_layer : float
        The unit control's saturation (0.0: the paper's law).
    pa, pb, pc : numpy.ndarray
        Length ``m``: the planned transient ``phi(t) = pa + pb cos t + pc sin t`` (zeros unless
        robust).
    tf : float
        ``phi`` applies for ``t < tf`` (0.0 unless robust).
    filter_params : numpy.ndarray
        The safety filters' parameters (:data:`ssmc.loop_codes.FP_SIZE` floats, zeros for the
        paper's laws; :meth:`ssmc.filters.SafetyFilter.params`).
    """

    mode: int
    q: float
    gamma: float
    boundary_layer: float
    pa: np.ndarray
    pb: np.ndarray
    pc: np.ndarray
    tf: float
    filter_params: np.ndarray = np.zeros(FP_SIZE)
