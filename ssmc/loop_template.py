"""The template of the generated closed-loop module (see :mod:`ssmc.codegen`).

:func:`ssmc.codegen.generate_source` copies this file and fills it in for one problem:

* the module docstring is replaced by a "generated, do not edit" line, and the import of the
  decorators ``jit`` and ``jit_parallel`` by the backend's (numba's or the identity);
* the constants ``N``, ``M``, ``E_SIZE``, ``DY_SIZE`` and ``F_LEVEL`` are rewritten with the
  problem's values (the ones below are placeholders);
* every marker line ``# @insert NAME`` (or ``pass  # @insert NAME``, where Python needs a
  statement) is replaced by generated lines at the marker's indentation: the expressions of
  the symbolic core, printed with common subexpressions eliminated, and every loop over ``N``
  and ``M`` unrolled into scalar locals (``_x0``, ``_e3``, ``_u1``...);
* the lines between ``# @begin NAME`` and ``# @end NAME`` in :func:`run` are a block that
  :func:`closed_loop` reuses at its ``# @insert NAME``, so the vector field is the loop's step
  by construction (the marker lines themselves are dropped).

The codes of controller mode and run status are the names of :mod:`ssmc.loop_codes`, which
numba reads as compile-time constants (the same machine code as the bare numbers).
:func:`run_batch` is the parallel driver of :mod:`ssmc.batch` (``run`` over many initial
conditions in a ``prange`` loop), so that one generated module holds everything a problem
compiles.

This file is also an ordinary module: :func:`sontag_numerator` is the one source of the
Sontag-like law, called by the generated loop and importable as plain Python
(``from ssmc.loop_template import sontag_numerator``); imported directly, ``jit`` is the
identity.  ``run``, ``closed_loop`` and ``run_batch`` here are templates, not callable.

The text of this file is part of the cache key of the generated modules
(:func:`ssmc.codegen.model_key`).
"""
import math

import numpy as np
from numba import prange

# the backend's decorators: the generator rewrites this import (numba.njit for the compiled loop)
from ssmc.codegen_runtime import jit_python as jit, jit_parallel_python as jit_parallel
from ssmc.loop_codes import (FP_ALPHA, FP_EPS, FP_EPS0, FP_RATE, FP_ROBUST_TERM, FP_TOL, MODE_CBF_QP, MODE_ISSF,
                             MODE_NOMINAL, MODE_ROBUST, MODE_ROBUST_CBF, MODE_SMC, STATUS_CONVERGED, STATUS_DIVERGED,
                             STATUS_INFEASIBLE, STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR, STATUS_UNSAFE_STOP)

# placeholders: the generator writes the problem's values
N = 0
M = 0
E_SIZE = 0
DY_SIZE = 0
F_LEVEL = -math.inf

# the pieces as separate functions (array in, array out) for callers outside the loop:
# dyn(_t, x, out), energy_inner(x, out), energy_outer(x, out), in_region(x)
# @insert functions


@jit
def sontag_numerator(a, bb, gamma):
    """Numerator of the Sontag-like ``u_nom`` (Section IV) in cancellation-free form.

    With ``a = grad W0 . f``, ``b = grad W0 . g``, ``bb = b b^T > 0`` and ``r = sqrt(a^2 +
    gamma bb^2)``, the nominal control is ``u_nom = -(a + r) / bb * b``; this returns
    ``a + r``, written for ``a <= 0`` as ``gamma bb^2 / (r - a)`` (the same number, without
    the cancellation of ``a + r`` when ``a`` is large and negative).  The caller forms
    ``u_nom_j = -num / bb * b_j`` (and ``u_nom = 0`` where ``bb = 0``).
    """
    r = math.sqrt(a * a + gamma * bb * bb)
    if a > 0.0:
        return a + r
    return gamma * bb * bb / (r - a)


@jit
def exact_reciprocal(v):
    """``(True, 1/v)`` if ``v`` is a power of two (then ``y / v == y * (1/v)`` exactly for every
    double ``y``), else ``(False, 0.0)``."""
    if 1e-300 < abs(v) < 1e300:
        mant, _ = math.frexp(v)
        if abs(mant) == 0.5:
            return True, 1.0 / v
    return False, 0.0


@jit
def filter_margin(mode, lf, au, na, aa, psi, rho, fp):
    """The constraint value ``c = L_f psi + a.u - r + alpha psi`` of the safety filter ``mode``
    (:mod:`ssmc.filters`) at ``u`` (``au = a.u``, ``na = ||a||``, ``aa = a a^T``): ``r = 0``
    (CBF-QP), ``rho ||a||`` (robust CBF), ``||a||^2 / eps`` (ISSf) or
    ``||a||^2 / (eps0 exp(rate psi))`` (tunable ISSf)."""
    if mode == MODE_CBF_QP:
        r = 0.0
    elif mode == MODE_ROBUST_CBF:
        r = rho * na
    elif mode == MODE_ISSF:
        r = aa / fp[FP_EPS]
    else:
        # eps(psi) = eps0 exp(rate psi); beyond exp's range eps is infinite and r is 0 (tested
        # here, so that the interpreted loop does not raise where the compiled one gives inf)
        z = fp[FP_RATE] * psi
        r = 0.0 if z > 709.0 else aa / (fp[FP_EPS0] * math.exp(z))
    return lf + au - r + fp[FP_ALPHA] * psi


@jit
def cone_value(mu, u0, a, beta, c0, out):
    """The robust constraint ``a.u - beta ||u|| + c0`` at ``u(mu)``, the minimiser of
    ``||u - u0||^2 / 2 - mu (a.u - beta ||u|| + c0)``, written into ``out``: ``u(mu)`` is
    ``w (||w|| - mu beta) / ||w||`` with ``w = u0 + mu a``, or 0 where ``||w|| <= mu beta``."""
    ww = 0.0
    for j in range(M):
        out[j] = u0[j] + mu * a[j]
        ww += out[j] * out[j]
    nw = math.sqrt(ww)
    r = nw - mu * beta
    if not r > 0.0:
        for j in range(M):
            out[j] = 0.0
        return c0
    au = 0.0
    for j in range(M):
        out[j] = out[j] * (r / nw)
        au += a[j] * out[j]
    return au - beta * r + c0


@jit
def cone_project(u0, a, beta, c0, out, work):
    """The nearest ``u`` to ``u0`` with ``a.u - beta ||u|| + c0 >= 0`` (a second-order cone: the
    robust CBF's constraint under the input-gain bound ``||Delta_g|| <= eps``, ``beta = eps ||a||``),
    written into ``out``; False when no multiplier up to 2^200 reaches the set (infeasible).

    The constraint at the minimiser ``u(mu)`` (:func:`cone_value`) does not decrease with the
    multiplier ``mu >= 0`` (the dual of a projection onto a convex set), so ``mu`` is bracketed
    by doubling and bisected until the bracket stops shrinking; ``out`` is ``u`` at the bracket's
    upper end, which satisfies the constraint."""
    hi = 1.0
    for _ in range(200):
        if cone_value(hi, u0, a, beta, c0, out) >= 0.0:
            break
        hi *= 2.0
    else:
        return False
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        if cone_value(mid, u0, a, beta, c0, work) >= 0.0:
            hi = mid
        else:
            lo = mid
    cone_value(hi, u0, a, beta, c0, out)
    return True


@jit
def evaluate(x, e):
    """Fill e with [W0, B, grad W0 (N), sigma (M), J (M*N)]; return whether x is in X."""
    inX = in_region(x)
    if inX:
        energy_inner(x, e)
        ok = True
        for i in range(E_SIZE):
            if not math.isfinite(e[i]):
                ok = False
        if ok:
            return True
    energy_outer(x, e)
    return inX


@jit
def pivot_row(a, c):
    """Partial pivoting at column c of a (M x M): the row p >= c with the largest |a[p, c]|
    (the first of equals) is swapped into row c.  Returns (p, |a[c, c]|) after the swap."""
    p = c
    best = abs(a[c, c])
    for i in range(c + 1, M):
        if abs(a[i, c]) > best:
            best = abs(a[i, c])
            p = i
    if p != c:
        for j in range(M):
            tmp = a[c, j]
            a[c, j] = a[p, j]
            a[p, j] = tmp
    return p, best


@jit
def solve(A, b, out, a, r):
    """Solve A out = b (M x M); False if A is singular.  a, r: workspaces (M x M, M).

    M = 1 and M = 2 are closed forms (no work arrays touched); larger M uses Gaussian
    elimination with partial pivoting.  M is a module constant, so numba keeps one branch.
    Whether A is singular depends on A alone (the pivots), not on b.
    """
    if M == 1:
        if not abs(A[0, 0]) > 1e-300:
            return False
        out[0] = b[0] / A[0, 0]
        return True
    if M == 2:
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        if not abs(det) > 1e-300:
            return False
        out[0] = (b[0] * A[1, 1] - A[0, 1] * b[1]) / det
        out[1] = (A[0, 0] * b[1] - A[1, 0] * b[0]) / det
        return True
    for i in range(M):
        r[i] = b[i]
        for j in range(M):
            a[i, j] = A[i, j]
    for c in range(M):
        p, best = pivot_row(a, c)
        if not best > 1e-300:
            return False
        if p != c:
            tmp = r[c]
            r[c] = r[p]
            r[p] = tmp
        for i in range(c + 1, M):
            fct = a[i, c] / a[c, c]
            for j in range(c, M):
                a[i, j] -= fct * a[c, j]
            r[i] -= fct * r[c]
    for i in range(M - 1, -1, -1):
        acc = r[i]
        for j in range(i + 1, M):
            acc -= a[i, j] * out[j]
        out[i] = acc / a[i, i]
    return True


@jit
def det(A, a):
    """det A (M x M) by Gaussian elimination with partial pivoting, on the workspace a (M x M).

    Used for M > 2 only (M = 1 and M = 2 have closed forms in the loop)."""
    for i in range(M):
        for j in range(M):
            a[i, j] = A[i, j]
    d = 1.0
    for c in range(M):
        p, best = pivot_row(a, c)
        if not best > 0.0:
            return 0.0
        if p != c:
            d = -d
        d *= a[c, c]
        for i in range(c + 1, M):
            fct = a[i, c] / a[c, c]
            for j in range(c, M):
                a[i, j] -= fct * a[c, j]
    return d


@jit
def run(x0, k0, dt, nsteps, dt_last, mode, pa, pb, pc, tf, q, gamma, eps, mu, dist_scale, bl, fp, band_factor,
        rec_every, stop_unsafe, conv_tol, div_lo, div_hi, X_rec, U_rec, UN_rec, S_rec, P_rec, W_rec, B_rec, K_rec, L_rec,
        stats):
    """Forward Euler on the closed loop; see ssmc.simulate for the meaning of every argument.

    Straight-line scalar code generated by ssmc.codegen: no arrays and no allocation inside
    the loop, and no calls but sontag_numerator (inlined by the compiler); every step is
    checked, every rec_every-th one recorded.  The last step has length dt_last (dt_last = dt
    when the horizon is a whole number of steps), so the run ends exactly at the horizon.  x0
    is the state at step k0 (0 for a run from the start; a later step to repeat a stretch of a
    run bit for bit: the time of step k is (k0 + k) dt).  L_rec[i] is the length of the path
    from the previous recorded step to the i-th (the margin's bound, see ssmc.simulate)."""
    x = x0.copy()
    _t_end = (k0 + nsteps) * dt if dt_last == dt else (k0 + nsteps - 1) * dt + dt_last
    _path = 0.0
    # @insert load
    # @insert load_box
    # the state where the last tenth of the run begins: a run still approaching the origin moves
    # over that stretch, one at rest does not (ssmc.verdict: a stall is never converged)
    k_tail = nsteps - (nsteps + 9) // 10
    # @insert save_tail
    _pow2, _inv_one_mu = exact_reciprocal(1.0 + mu)
    # @insert work_arrays
    # phi stays 0 (and is recorded as 0) for the nominal controller
    # @insert phi_zero
    entered = 0
    first_unsafe = -1
    first_F = -1
    last_out = -1
    max_u = 0.0
    min_level = math.inf
    status = STATUS_OK
    steps = 0
    max_rise = -math.inf
    W_prev = math.nan
    rec_next = 0
    ri = 0
    # the bounds of Section II along the run (with the disturbance on): the largest excess of
    # ||delta|| over rho, of ||Delta_g|| over eps and of mu over lambda_min((Delta_g + Delta_g^T)/2)
    max_dexc = -math.inf
    dexc_step = -1
    max_gexc = -math.inf
    gexc_step = -1
    max_mexc = -math.inf
    mexc_step = -1
    # g0 along the run (robust and SMC laws, which invert it): the smallest |det g0|, and the
    # first step at which det g0 has the other sign than at the start (the run crossed g0 = 0)
    g0_min = math.inf
    g0_min_step = -1
    g0_sign0 = 0.0
    g0_start = math.nan
    g0_flip = -1
    # the safety filters (mode >= MODE_CBF_QP): the steps where the constraint was active, and the
    # smallest ||L_g psi|| there
    f_active = 0
    f_min_a = math.inf
    for k in range(nsteps + 1):
        _t = (k0 + k) * dt if k < nsteps else _t_end
        _h = dt if k < nsteps - 1 else dt_last
        # @begin evaluate
        # f, g, rho first and in one basic block (LLVM then evaluates sin and cos of one argument
        # with a single sincos call); then what depends on t alone (disturbance, phi), only when used
        # @insert dynamics
        if dist_scale != 0.0:
            pass  # @insert disturbance
        if mode == MODE_ROBUST and _t < tf:
            _cos = math.cos(_t)
            _sin = math.sin(_t)
            # @insert phi
        else:
            pass  # @insert phi_zero
        # X membership (_inX) and the energy quantities _e = [W0, B, grad W0, sigma, d sigma/dx]:
        # the inner branch unless outside X or non-finite
        # @insert region
        _outer = True
        if _inX:
            # @insert inner_branch
            if _inner_finite:
                _outer = False
        if _outer:
            pass  # @insert outer_branch
        # @end evaluate
        if dist_scale != 0.0:
            # @insert disturbance_bounds
            if _dexc > max_dexc:
                max_dexc = _dexc
                dexc_step = k
            if _gexc > max_gexc:
                max_gexc = _gexc
                gexc_step = k
            if _mexc > max_mexc:
                max_mexc = _mexc
                mexc_step = k
        W0 = _e0
        # safety: the state must stay out of D = {x in X : d(x) < 0}
        if _inX:
            # @insert unsafe_level
            if lev < min_level:
                min_level = lev
            if lev < 0.0 and entered == 0:
                entered = 1
                first_unsafe = k
            if first_F < 0 and W0 > F_LEVEL:
                first_F = k
        # @begin control
        # the unit-vector term: the robust law, plain SMC, and a filter on the CLF law plus that term
        _unit = mode == MODE_ROBUST or mode == MODE_SMC or (mode >= MODE_CBF_QP and fp[FP_ROBUST_TERM] != 0.0)
        if mode >= MODE_CBF_QP:
            # the filters' nominal law: Sontag's on V alone (a = grad V . f, b = grad V . g), which
            # knows nothing of D; grad B (for psi = -B) is 0 where the energy takes its outer branch
            pass  # @insert filter_gradients
        else:
            # Sontag-like nominal control (Section IV), in a cancellation-free form
            # a = grad W0 . f; b = grad W0 . g (equal to sigma when the manifold is built from W0,
            # not when from V); bb = b b^T
            pass  # @insert sontag_terms
        if _bb > 0.0:
            _num = sontag_numerator(_a, _bb, gamma)
            # @insert u_nom
        else:
            pass  # @insert u_nom_zero
        gain = 0.0
        _err = 0.0
        # @insert u_is_u_nom
        if _unit:
            # g0 = (d sigma/dx) g; s = g0^T (sigma - phi), the transpose of the paper's row vector
            # sigma_bar_sf; v = (d sigma/dx)(f + g u_nom)
            # @insert g0_s_v
            # w = g0^-1 v, z = g0^-1 phi' (the same matrix: one singularity test), and det g0
            # @insert g0_singular
            if abs(_gdet) < g0_min:
                g0_min = abs(_gdet)
                g0_min_step = k
            if g0_sign0 == 0.0:
                g0_sign0 = 1.0 if _gdet > 0.0 else -1.0
                g0_start = abs(_gdet)
            elif g0_flip < 0 and _gdet * g0_sign0 < 0.0:
                g0_flip = k
            if _singular:
                status = STATUS_SINGULAR
                steps = k
                break
            # w and z; ||sigma - phi||^2 and the Euclidean norms ||w||, ||z||, ||u_nom||, ||s||, ||g0||_F^2
            # @insert g0_solve
            _rho0 = _qw + eps * _qun + _rho
            if _pow2:   # 1 + mu = 2^k: dividing and multiplying by 2^-k give the same double
                gain = (_rho0 + _qz + q) * _inv_one_mu
            else:
                gain = (_rho0 + _qz + q) / (1.0 + mu)
            _err = math.sqrt(_err)
            _den = _qs if _qs > bl else bl
            if _den > 0.0:
                pass  # @insert u_robust
        if mode >= MODE_CBF_QP:
            # the safety filter on psi = -B: a = L_g psi, c = L_f psi + a.u - r + alpha psi; u is kept
            # where c >= 0, else moved to the constraint's boundary (ssmc.filters)
            # @insert filter_terms
            _psi = -_e1
            _fc = filter_margin(mode, _lf, _au, _na, _aa, _psi, _rho, fp)
            if mode == MODE_ROBUST_CBF and eps > 0.0:
                # the input-gain bound ||Delta_g|| <= eps adds -eps ||a|| ||u||: a cone, not a half-space
                _fc = _fc - eps * _na * _nu
            if _fc < 0.0:
                f_active += 1
                if _na < f_min_a:
                    f_min_a = _na
                if not _na > fp[FP_TOL]:
                    status = STATUS_INFEASIBLE
                    steps = k
                    break
                if mode == MODE_ROBUST_CBF and eps > 0.0:
                    # @insert filter_cone
                    if not _cone_ok:
                        status = STATUS_INFEASIBLE
                        steps = k
                        break
                else:
                    pass  # @insert filter_half_space
        # @end control
        # reaching: sigma - phi inside the band one Euler step can cross
        if _unit and _err > band_factor * dt * math.sqrt(_ng) * gain:
            last_out = k
        # @insert max_u
        # Theorem 1: W0 decreases from t_f on (the largest one-step rise is recorded)
        if k > 0 and _t >= tf and W0 - W_prev > max_rise:
            max_rise = W0 - W_prev
        W_prev = W0
        if k == rec_next:   # k % rec_every == 0, without a division per step
            # @insert record
            W_rec[ri] = W0
            B_rec[ri] = _e1
            K_rec[ri] = gain
            L_rec[ri] = _path
            _path = 0.0
            ri += 1
            rec_next += rec_every
        steps = k
        if k == k_tail:
            pass  # @insert save_tail
        if k == nsteps:
            break
        if stop_unsafe and entered == 1:
            status = STATUS_UNSAFE_STOP
            break
        if conv_tol > 0.0:
            # @insert norm2_x
            if math.sqrt(_nx) < conv_tol:
                status = STATUS_CONVERGED
                break
        # @begin xdot
        # x' = f + g ((I + Delta_g) u + delta)
        if dist_scale != 0.0:
            pass  # @insert input_disturbed
        else:
            pass  # @insert input_nominal
        # @insert velocity
        # @end xdot
        # @insert euler
        if not _x_finite:
            status = STATUS_NONFINITE
            steps = k + 1
            break
        # escape: the state left the box div_lo < x < div_hi (diverged; see ssmc.verdict)
        # @insert in_box
        if not _in_box:
            status = STATUS_DIVERGED
            steps = k + 1
            break
    # the final state and its norm, how far it moved over the tail, and the loop's findings (in the
    # order of ssmc.loop_codes.STATS)
    # @insert finish
    return x


@jit
def closed_loop(_t, x, mode, pa, pb, pc, tf, q, gamma, eps, mu, dist_scale, bl, fp, xdot, u, u_nom, sigma, phi, aux):
    """The closed loop of run() at (t, x), for other integrators: one step of run's loop.

    Writes the vector field x' into xdot (N) and u, u_nom, sigma, phi into the arrays of
    length M; aux[0] = gain, aux[1] = ||sigma - phi|| (both 0 for the nominal controller,
    MODE_NOMINAL and the filters without the robust term).  Returns STATUS_OK, STATUS_SINGULAR if
    g0 is singular, or STATUS_INFEASIBLE if a filter's active constraint has ||L_g psi|| at most
    its tolerance (then nothing is written)."""
    # @insert load
    _pow2, _inv_one_mu = exact_reciprocal(1.0 + mu)
    # @insert work_arrays
    status = STATUS_OK
    g0_min = math.inf   # run()'s record of g0 along the run, unused here
    g0_min_step = -1
    g0_sign0 = 0.0
    g0_start = math.nan
    g0_flip = -1
    f_active = 0
    f_min_a = math.inf
    steps = 0
    for k in range(1):   # the body of run()'s loop, once: a singular g0 (an infeasible filter) breaks out
        # @insert evaluate
        # @insert control
        # @insert xdot
        # @insert outputs
        aux[0] = gain
        aux[1] = _err
    return status


@jit_parallel
def run_batch(X0, dt, nsteps, dt_last, mode, PA, PB, PC, TF, q, gamma, eps, mu, dist_scale, bl, fp, band_factor,
              stop_unsafe, conv_tol, DLO, DHI, rec_every, threads, STATS, XF, XR, LR):
    """run() from every row of X0, in parallel over the cores (the driver of ssmc.batch).

    Row r runs with the transient PA[r], PB[r], PC[r], TF[r] and the divergence box DLO[r],
    DHI[r]; its statistics go to STATS[r], its final state to XF[r], and the states it records
    (every rec_every-th step) and their path lengths to XR[r] and LR[r].

    The rows are dealt to the T = threads (numba's thread count) in turn, row r to thread
    r mod T, not split into T blocks of consecutive rows (prange's static split): neighbouring
    starts stop early at similar lengths, so blocks of them leave one thread idle while the
    other finishes, and dealt rows do not.  Every row is independent, so the results do not
    depend on T."""
    nrec = XR.shape[1]
    rows = X0.shape[0]
    T = max(1, min(threads, rows))
    for t in prange(T):
        for r in range(t, rows, T):
            X_rec = np.zeros((nrec, N))
            U_rec = np.zeros((nrec, M))
            UN_rec = np.zeros((nrec, M))
            S_rec = np.zeros((nrec, M))
            P_rec = np.zeros((nrec, M))
            W_rec = np.zeros(nrec)
            B_rec = np.zeros(nrec)
            K_rec = np.zeros(nrec)
            L_rec = np.zeros(nrec)
            st = np.zeros(STATS.shape[1])
            xf = run(X0[r], 0, dt, nsteps, dt_last, mode, PA[r], PB[r], PC[r], TF[r], q, gamma, eps, mu, dist_scale, bl,
                     fp, band_factor, rec_every, stop_unsafe, conv_tol, DLO[r], DHI[r], X_rec, U_rec, UN_rec, S_rec, P_rec,
                     W_rec, B_rec, K_rec, L_rec, st)
            for j in range(STATS.shape[1]):
                STATS[r, j] = st[j]
            for i in range(N):
                XF[r, i] = xf[i]
            for k in range(nrec):
                LR[r, k] = L_rec[k]
                for i in range(N):
                    XR[r, k, i] = X_rec[k, i]
