"""The generated lines that fill the template's holes: one snippet per ``# @insert NAME`` of :mod:`ssmc.loop_template`.

Every vector of the step (``f``, ``g``, ``W0`` and its gradient, ``sigma``, ``g0``, ``u``...) is
a set of scalar locals ``_name{i}`` and every loop over N and M is unrolled here, with the
floating-point operations in exactly the order of the original array loops, so the results are
bit for bit those of the array version.  Lines are unindented (the template's fill adds the
marker's indentation).  :func:`template_snippets` gathers them by name, from one function per
group of holes: the state, the dynamics and disturbance, the energy, the control law, the
solves with ``g0``, and the outputs.  :func:`functions` writes the array functions for callers
outside the loop.
"""
from __future__ import annotations

from ..loop_codes import STATS
from .printer import block, dyn_exprs, energy_exprs, scalar_block, sum0

#: Largest M whose g0 solves are unrolled in closed form (M = 1, 2, as in solve()); larger M
#: calls solve() on work arrays.  Tests lower it to exercise the general path.
CLOSED_FORM_M = 2

#: The local of run() that each entry of STATS is read from.
_STATS_LOCALS = {"entered": "entered", "first_unsafe_step": "first_unsafe", "last_outside_band": "last_out",
                 "max_abs_u": "max_u", "min_level": "min_level", "steps": "steps", "status": "status",
                 "first_F_step": "first_F", "final_norm": "math.sqrt(_nx)", "max_W0_increase_after_tf": "max_rise",
                 "max_delta_excess": "max_dexc", "delta_excess_step": "dexc_step",
                 "max_Delta_g_excess": "max_gexc", "Delta_g_excess_step": "gexc_step",
                 "max_mu_excess": "max_mexc", "mu_excess_step": "mexc_step", "path_since_record": "_path",
                 "min_abs_det_g0": "g0_min", "min_abs_det_g0_step": "g0_min_step",
                 "det_g0_sign_change_step": "g0_flip", "abs_det_g0_start": "g0_start",
                 "tail_moved": "tail_moved", "filter_active_steps": "f_active", "min_active_Lg_psi": "f_min_a"}


def functions(manifold, subs):
    """The array functions ``dyn``, ``energy_inner``, ``energy_outer`` and ``in_region`` (for
    callers outside the loop; ``run`` does not call them).

    Parameters
    ----------
    manifold : SafeManifold
        The problem.
    subs : dict
        Its symbols to the generated names (``x1 -> _x1``, ``t -> _t``).

    Returns
    -------
    list of str
        The source lines of the four functions, for the template's ``# @insert functions``.
    """
    sys_ = manifold.system
    n, m = sys_.n, sys_.m
    E = 2 + n + m + m * n
    DY = n + n * m + m + m * m + 1
    unpack = "    " + "; ".join(f"_x{i} = x[{i}]" for i in range(n))
    src = ["@jit", "def dyn(_t, x, out):", unpack]
    src += block(dyn_exprs(sys_), [f"out[{k}]" for k in range(DY)], subs)
    src += ["", "", "@jit", "def energy_inner(x, out):", unpack]
    src += block(energy_exprs(manifold, "inner"), [f"out[{k}]" for k in range(E)], subs)
    src += ["", "", "@jit", "def energy_outer(x, out):", unpack]
    src += block(energy_exprs(manifold, "outer"), [f"out[{k}]" for k in range(E)], subs)
    cons = list(manifold.region.constraints)
    src += ["", "", "@jit", "def in_region(x):", unpack]
    src += block(cons, [f"_r{k}" for k in range(len(cons))], subs)
    src += ["    return " + " and ".join(f"(_r{k} < 0.0)" for k in range(len(cons)))]
    return src


def _state_snippets(n, m):
    """Loading the state and the transient, the box test, the tail, the Euler step and the end."""
    N, M = range(n), range(m)
    S = {}
    S["load"] = [f"_x{i} = x[{i}]" for i in N] + [f"_pa{j} = pa[{j}]; _pb{j} = pb[{j}]; _pc{j} = pc[{j}]" for j in M]
    S["load_box"] = [f"_dlo{i} = div_lo[{i}]; _dhi{i} = div_hi[{i}]" for i in N]
    S["in_box"] = ["_in_box = " + " and ".join(f"(_dlo{i} < _x{i} < _dhi{i})" for i in N)]
    norm2_x = ["_nx = " + sum0(f"_x{i} * _x{i}" for i in N)]
    S["norm2_x"] = norm2_x
    S["euler"] = [f"_x{i} = _x{i} + _h * _xd{i}" for i in N] + \
        ["_x_finite = " + " and ".join(f"math.isfinite(_x{i})" for i in N)] + \
        ["_path += _h * math.sqrt(" + sum0(f"_xd{i} * _xd{i}" for i in N) + ")"]
    S["save_tail"] = [f"_xt{i} = _x{i}" for i in N]
    S["finish"] = ([f"x[{i}] = _x{i}" for i in N] + norm2_x
                   + ["tail_moved = math.sqrt(" + sum0(f"(_x{i} - _xt{i}) * (_x{i} - _xt{i})" for i in N) + ")"]
                   + [f"stats[{i}] = {_STATS_LOCALS[name]}" for i, name in enumerate(STATS)])
    return S


def _disturbance_bounds(m):
    """||delta|| - rho, ||Delta_g||_F - eps and mu - lambda_min: the excess over Section II's bounds.

    The Frobenius norm bounds the spectral norm (equal for m = 1); the lower bound of lambda_min
    of the symmetric part is exact for m = 1, Gershgorin's for m > 1.
    """
    M = range(m)
    if m == 1:
        return ["_dexc = abs(_dl0) - _rho", "_gexc = abs(_Dg0_0) - eps", "_mexc = mu - _Dg0_0"]
    L = ["_dexc = math.sqrt(" + sum0(f"_dl{j} * _dl{j}" for j in M) + ") - _rho",
         "_gexc = math.sqrt(" + sum0(f"_Dg{j}_{l} * _Dg{j}_{l}" for j in M for l in M) + ") - eps"]
    for j in M:
        off = " + ".join(f"abs(0.5 * (_Dg{j}_{l} + _Dg{l}_{j}))" for l in M if l != j)
        L.append(f"_gl{j} = _Dg{j}_{j} - ({off})")
    L.append("_mexc = mu - min(" + ", ".join(f"_gl{j}" for j in M) + ")")
    return L


def _dynamics_snippets(manifold, subs):
    """f, g and rho every step; delta and Delta_g (scaled) only when the disturbance is on; phi."""
    sys_ = manifold.system
    n, m = sys_.n, sys_.m
    N, M = range(n), range(m)
    S = {"disturbance_bounds": _disturbance_bounds(m)}
    f_t = [f"_f{i}" for i in N]
    g_t = [f"_g{i}_{j}" for i in N for j in M]
    dl_t = [f"_dl{j}" for j in M]
    dg_t = [f"_Dg{j}_{l}" for j in M for l in M]
    dyn_targets = f_t + g_t + dl_t + dg_t + ["_rho"]
    nf = n + n * m
    always = list(range(nf)) + [len(dyn_targets) - 1]
    dist = list(range(nf, nf + m + m * m))
    dyn_shared, (dyn_always, dyn_dist) = scalar_block(dyn_exprs(sys_), dyn_targets, subs, "d", "",
                                                       groups=[always, dist])
    S["dynamics"] = dyn_shared + dyn_always
    # the disturbance scale (1.0: delta as given, and the same doubles: x * 1.0 == x)
    S["disturbance"] = dyn_dist + [f"_dl{j} = _dl{j} * dist_scale" for j in M]
    S["phi"] = [line for j in M for line in (f"_phi{j} = _pa{j} + _pb{j} * _cos + _pc{j} * _sin",
                                             f"_dphi{j} = -_pb{j} * _sin + _pc{j} * _cos")]
    S["phi_zero"] = [line for j in M for line in (f"_phi{j} = 0.0", f"_dphi{j} = 0.0")]
    return S


def _energy_snippets(manifold, subs):
    """The region test, the energy quantities of both branches and the unsafe set's level."""
    n, m = manifold.system.n, manifold.system.m
    E = 2 + n + m + m * n
    S = {}
    cons = list(manifold.region.constraints)
    S["region"] = scalar_block(cons, [f"_r{k}" for k in range(len(cons))], subs, "r", "") + \
        ["_inX = " + " and ".join(f"(_r{k} < 0.0)" for k in range(len(cons)))]
    e_t = [f"_e{k}" for k in range(E)]
    S["inner_branch"] = scalar_block(energy_exprs(manifold, "inner"), e_t, subs, "i", "") + \
        ["_inner_finite = " + " and ".join(f"math.isfinite({v})" for v in e_t)]
    S["outer_branch"] = scalar_block(energy_exprs(manifold, "outer"), e_t, subs, "o", "")
    S["unsafe_level"] = scalar_block([manifold.energy.cbf.unsafe.level], ["lev"], subs, "u", "")
    return S


def _names(n, m):
    """The locals of grad W0, sigma, d sigma/dx and g in the energy array ``_e`` and the dynamics."""
    N, M = range(n), range(m)
    G = [f"_e{2 + i}" for i in N]                       # grad W0
    Sg = [f"_e{2 + n + j}" for j in M]                  # sigma
    J = [[f"_e{2 + n + m + i * n + l}" for l in N] for i in M]
    g = [[f"_g{l}_{j}" for j in M] for l in N]
    return G, Sg, J, g


def _control_snippets(n, m):
    """The Sontag-like law, g0, s and v, the robust law and the largest |u|."""
    N, M = range(n), range(m)
    G, Sg, J, g = _names(n, m)
    S = {}
    S["sontag_terms"] = (["_a = " + sum0(f"{G[i]} * _f{i}" for i in N)]
                         + [f"_b{j} = " + sum0(f"{G[i]} * {g[i][j]}" for i in N) for j in M]
                         + ["_bb = " + sum0(f"_b{j} * _b{j}" for j in M)])
    S["u_nom"] = [f"_un{j} = -_num / _bb * _b{j}" for j in M]
    S["u_nom_zero"] = [f"_un{j} = 0.0" for j in M]
    S["u_is_u_nom"] = [f"_u{j} = _un{j}" for j in M]
    L = [f"_gs{i}_{j} = " + sum0(f"{J[i][l]} * {g[l][j]}" for l in N) for i in M for j in M]
    L += [f"_s{j} = " + sum0(f"_gs{i}_{j} * ({Sg[i]} - _phi{i})" for i in M) for j in M]
    L += [f"_fl{l} = " + " + ".join([f"_f{l}"] + [f"{g[l][j]} * _un{j}" for j in M]) for l in N]
    L += [f"_v{i} = " + sum0(f"{J[i][l]} * _fl{l}" for l in N) for i in M]
    S["g0_s_v"] = L
    S["u_robust"] = [f"_u{j} = _un{j} - gain * _s{j} / _den" for j in M]
    S["max_u"] = [line for j in M for line in (f"if abs(_u{j}) > max_u:", f"    max_u = abs(_u{j})")]
    return S


def _filter_snippets(manifold, subs):
    """The safety filters (:mod:`ssmc.filters`): grad V and grad B, the CLF-only Sontag terms,
    ``a = L_g psi`` and ``L_f psi`` for ``psi = -B``, and the two projections."""
    import sympy as sp

    e = manifold.energy
    n, m = manifold.system.n, manifold.system.m
    N, M = range(n), range(m)
    g = [[f"_g{l}_{j}" for j in M] for l in N]
    states = list(e.states)
    gv = [sp.diff(e.V, s) for s in states]
    gb = [sp.diff(e.cbf.inner, s) for s in states]
    S = {}
    L = scalar_block(gv, [f"_gv{i}" for i in N], subs, "v", "")
    # grad B on X's inner branch, where the energy took it; 0 where B = -eps (outside X)
    L += ["if _outer:"] + [f"    _gb{i} = 0.0" for i in N] + ["else:"]
    L += ["    " + line for line in scalar_block(gb, [f"_gb{i}" for i in N], subs, "b", "")]
    L += ["_a = " + sum0(f"_gv{i} * _f{i}" for i in N)]
    L += [f"_b{j} = " + sum0(f"_gv{i} * {g[i][j]}" for i in N) for j in M]
    L += ["_bb = " + sum0(f"_b{j} * _b{j}" for j in M)]
    S["filter_gradients"] = L
    T = [f"_la{j} = -(" + sum0(f"_gb{i} * {g[i][j]}" for i in N) + ")" for j in M]
    T += ["_lf = -(" + sum0(f"_gb{i} * _f{i}" for i in N) + ")"]
    T += ["_aa = " + sum0(f"_la{j} * _la{j}" for j in M), "_na = math.sqrt(_aa)"]
    T += ["_au = " + sum0(f"_la{j} * _u{j}" for j in M)]
    T += ["_nu = math.sqrt(" + sum0(f"_u{j} * _u{j}" for j in M) + ")"]
    S["filter_terms"] = T
    S["filter_half_space"] = [f"_u{j} = _u{j} - _fc * _la{j} / _aa" for j in M]
    S["filter_cone"] = (["_fc0 = filter_margin(mode, _lf, 0.0, _na, _aa, _psi, _rho, fp)"]
                        + [f"_fu0[{j}] = _u{j}; _fa[{j}] = _la{j}" for j in M]
                        + ["_cone_ok = cone_project(_fu0, _fa, eps * _na, _fc0, _fout, _fwork)"]
                        + [f"_u{j} = _fout[{j}]" for j in M])
    return S


def _g0_solves(m):
    """``(singular test and det g0, the solves w = g0^-1 v and z = g0^-1 dphi)``: closed forms
    for M <= :data:`CLOSED_FORM_M`, else Gaussian elimination on work arrays."""
    M = range(m)
    if m == 1 and CLOSED_FORM_M >= 1:
        return (["_singular = not abs(_gs0_0) > 1e-300", "_gdet = _gs0_0"],
                ["_w0 = _v0 / _gs0_0", "_z0 = _dphi0 / _gs0_0"])
    if m == 2 and CLOSED_FORM_M >= 2:
        return (["_det = _gs0_0 * _gs1_1 - _gs0_1 * _gs1_0", "_singular = not abs(_det) > 1e-300", "_gdet = _det"],
                [line for o, b in (("_w", "_v"), ("_z", "_dphi"))
                 for line in (f"{o}0 = ({b}0 * _gs1_1 - _gs0_1 * {b}1) / _det",
                              f"{o}1 = (_gs0_0 * {b}1 - _gs1_0 * {b}0) / _det")])
    # general M: Gaussian elimination on work arrays allocated outside the loop
    return ([f"_A[{i}, {j}] = _gs{i}_{j}" for i in M for j in M] + [f"_rhs[{j}] = _v{j}" for j in M]
            + ["_singular = not solve(_A, _rhs, _sol, _wa, _wr)", "_gdet = det(_A, _wd)"],
            [f"_w{j} = _sol[{j}]" for j in M] + [f"_rhs[{j}] = _dphi{j}" for j in M]
            + ["solve(_A, _rhs, _sol, _wa, _wr)   # the same A: not singular either"]
            + [f"_z{j} = _sol[{j}]" for j in M])


def _g0_snippets(n, m):
    """The work arrays, the singularity test and det of g0, the solves and the norms after them."""
    M = range(m)
    _, Sg, _, _ = _names(n, m)
    S = {}
    S["work_arrays"] = (["_A = np.zeros((M, M))", "_rhs = np.zeros(M)", "_sol = np.zeros(M)",
                         "_wa = np.zeros((M, M))", "_wr = np.zeros(M)", "_wd = np.zeros((M, M))"]
                        if m > CLOSED_FORM_M else [])
    # the robust CBF's cone projection under the input-gain bound (ssmc.loop_template.cone_project)
    S["work_arrays"] += ["_fu0 = np.zeros(M)", "_fa = np.zeros(M)", "_fout = np.zeros(M)", "_fwork = np.zeros(M)"]
    S["g0_singular"], L = _g0_solves(m)
    L += [f"_err += ({Sg[j]} - _phi{j}) ** 2" for j in M]
    for nm, v in (("w", "_w"), ("z", "_z"), ("un", "_un"), ("s", "_s")):
        if m == 1:
            # sqrt(0.0 + v*v) == |v| exactly in binary64 with rounding to nearest unless v*v
            # under- or overflows (Boldo 2015); outside that range take the square root
            L += [f"_q{nm} = abs({v}0)", f"if not 1e-150 < _q{nm} < 1e150:",
                  f"    _q{nm} = math.sqrt(0.0 + {v}0 * {v}0)"]
        else:
            L.append(f"_q{nm} = math.sqrt(" + sum0(f"{v}{j} * {v}{j}" for j in M) + ")")
    L.append("_ng = " + sum0(f"_gs{i}_{j} * _gs{i}_{j}" for j in M for i in M))
    S["g0_solve"] = L
    return S


def _output_snippets(n, m):
    """The records, the velocity (with or without the disturbance) and closed_loop's outputs."""
    N, M = range(n), range(m)
    _, Sg, _, _ = _names(n, m)
    S = {}
    L = [f"X_rec[ri, {i}] = _x{i}" for i in N]
    for j in M:
        L += [f"U_rec[ri, {j}] = _u{j}", f"UN_rec[ri, {j}] = _un{j}", f"S_rec[ri, {j}] = {Sg[j]}",
              f"P_rec[ri, {j}] = _phi{j}"]
    S["record"] = L
    S["input_disturbed"] = [f"_tmp{j} = " + " + ".join([f"_u{j}", f"_dl{j}"] + [f"_Dg{j}_{l} * _u{l}" for l in M])
                            for j in M]
    S["input_nominal"] = [f"_tmp{j} = _u{j}" for j in M]
    S["velocity"] = [f"_xd{i} = " + " + ".join([f"_f{i}"] + [f"_g{i}_{j} * _tmp{j}" for j in M]) for i in N]
    S["outputs"] = ([f"xdot[{i}] = _xd{i}" for i in N] + [f"u[{j}] = _u{j}" for j in M]
                    + [f"u_nom[{j}] = _un{j}" for j in M] + [f"sigma[{j}] = {Sg[j]}" for j in M]
                    + [f"phi[{j}] = _phi{j}" for j in M])
    return S


def template_snippets(manifold, subs):
    """The generated lines for every ``# @insert NAME`` of the template, by name.

    Parameters
    ----------
    manifold : SafeManifold
        The problem.
    subs : dict
        Its symbols to the generated names (``x1 -> _x1``, ``t -> _t``).

    Returns
    -------
    dict of str to list of str
        The unindented lines of every snippet (the fill adds the marker's indentation).
    """
    n, m = manifold.system.n, manifold.system.m
    S = {"functions": functions(manifold, subs)}
    for part in (_state_snippets(n, m), _dynamics_snippets(manifold, subs), _energy_snippets(manifold, subs),
                 _control_snippets(n, m), _g0_snippets(n, m), _output_snippets(n, m), _filter_snippets(manifold, subs)):
        S.update(part)
    return S
