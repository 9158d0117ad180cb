"""The codes the generated loop and the Python that reads it share: controller mode, run status, statistics.

The loop (:mod:`ssmc.loop_template`) imports the mode and status codes by name; numba reads a
module-level integer as a compile-time constant, so a named code compiles to the same machine
code as the bare number.  The readers (:mod:`ssmc.simulation`, :mod:`ssmc.batch`,
:mod:`ssmc.verdict`) compare with the same names, re-exported by :mod:`ssmc.codegen`.  The text
of this file is part of the cache key of the generated modules (:func:`ssmc.codegen.model_key`).
"""

#: The controller a run uses (``LoopArgs.mode``): the nominal law, the robust law with its
#: planned transient, or plain unit-vector SMC.
MODE_NOMINAL, MODE_ROBUST, MODE_SMC = 0, 1, 2

#: Why the loop stopped: at the horizon, a non-finite state, a singular g0, ||x|| < conv_tol
#: (early stop), entry into D (early stop), or the state left the divergence box.
STATUS_OK, STATUS_NONFINITE, STATUS_SINGULAR, STATUS_CONVERGED, STATUS_UNSAFE_STOP, STATUS_DIVERGED = 0, 1, 2, 3, 4, 5
#: The statuses of a run that failed (its last state is not followed by the summary's search).
FAILED_STATUSES = (STATUS_NONFINITE, STATUS_SINGULAR, STATUS_DIVERGED)

#: The layout of the statistics array the loop writes (``stats[i]`` is the entry ``STATS[i]``).
STATS = ("entered", "first_unsafe_step", "last_outside_band", "max_abs_u", "min_level", "steps",
         "status", "first_F_step", "final_norm", "max_W0_increase_after_tf",
         "max_delta_excess", "delta_excess_step", "max_Delta_g_excess", "Delta_g_excess_step",
         "max_mu_excess", "mu_excess_step", "path_since_record", "min_abs_det_g0", "min_abs_det_g0_step",
         "det_g0_sign_change_step", "abs_det_g0_start", "tail_moved")
