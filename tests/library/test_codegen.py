"""The generated loop (ssmc.codegen + ssmc/loop_template.py): the template, the cache key, the
one Sontag formula, closed_loop() as the loop's step, the controllers' loop arguments, and the
general-M path (Gaussian elimination) on a small system with three inputs.
"""
from __future__ import annotations

import ast
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import ssmc
from ssmc import batch, codegen, loop_codes, codegen_runtime, loop_template
from ssmc.control import LoopArgs, NominalController, RobustController, UnitSMC, loop_args
from ssmc.simulation import simulate
from ssmc.systems import t
from ssmc.errors import SSMCWarning
from ssmc.transient import TrigTransient

from three_inputs import three_input_problem  # noqa: E402

TEMPLATE = Path(loop_template.__file__)


# --------------------------------------------------------------------------- a system with m = 3
@pytest.fixture(scope="module")
def three():
    """The three-input system of :mod:`three_inputs` (n = 3, m = 3)."""
    return three_input_problem()


def _controllers(phi, q, gamma=2.0):
    return {"nominal": NominalController(gamma=gamma), "robust": RobustController(phi, q=q, gamma=gamma),
            "smc": UnitSMC(q=q, gamma=gamma),
            "robust_bl": RobustController(phi, q=q, gamma=gamma, boundary_layer=0.05)}


def _quiet_sim(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        return simulate(*args, **kw)


# --------------------------------------------------------------------------- template and key
def test_template_parses_and_is_a_plain_module():
    src = TEMPLATE.read_text()
    ast.parse(src)
    assert re.search(r"^\s*# @insert \w+", src, re.M)
    # imported directly, the template's jit is the identity: sontag_numerator is plain Python
    assert loop_template.jit is codegen_runtime.jit_python
    assert not hasattr(loop_template.sontag_numerator, "py_func")
    assert isinstance(loop_template.sontag_numerator(1.0, 2.0, 2.0), float)


@pytest.mark.slow
def test_generated_sources_parse_without_markers(ex2, ex3, three):
    for man in (ex2.manifold, ex3.manifold, three["manifold"]):
        src = codegen.generate_source(man)
        tree = ast.parse(src)
        names = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
        assert {"run", "closed_loop", "sontag_numerator", "evaluate", "solve", "dyn"} <= names
        assert "@insert" not in src and "@begin" not in src and "@end" not in src
        assert "jit_python" not in src and f"M = {man.system.m}\n" in src


def test_template_text_is_part_of_the_cache_key(ex2, monkeypatch):
    key = codegen.model_key(ex2.manifold)
    assert codegen.fill.TEMPLATE_SOURCE == TEMPLATE.read_text()
    monkeypatch.setattr(codegen.fill, "TEMPLATE_SOURCE", codegen.fill.TEMPLATE_SOURCE + "\n# edited\n")
    assert codegen.model_key(ex2.manifold) != key
    monkeypatch.undo()
    assert codegen.model_key(ex2.manifold) == key
    monkeypatch.setattr(codegen.snippets, "CLOSED_FORM_M", 0)
    assert codegen.model_key(ex2.manifold) != key


def test_fill_checks_the_markers():
    src = codegen.fill.TEMPLATE_SOURCE
    const = {"N": "2", "M": "1", "E_SIZE": "7", "DY_SIZE": "7", "F_LEVEL": "0.0"}
    blocks = set(re.findall(r"^ *# @begin (\w+)$", src, re.M))
    snippets = {name: [] for name in set(re.findall(r"^ *(?:pass  )?# @insert (\w+)$", src, re.M)) - blocks}
    assert blocks == {"evaluate", "control", "xdot"}
    out = codegen.fill_template(src, const, snippets)
    ast.parse(out)
    assert "pass" in out                                              # empty snippets leave the pass
    with pytest.raises(ValueError, match="no snippet or block named 'nothing'"):
        codegen.fill_template(src.replace("# @insert load_box", "# @insert nothing", 1), const, snippets)
    with pytest.raises(ValueError, match="never inserted: spare"):
        codegen.fill_template(src, const, snippets | {"spare": ["x = 1"]})


# --------------------------------------------------------------------------- the Sontag formula
def test_sontag_numerator_matches_numpy():
    rng = np.random.default_rng(3)
    a = np.concatenate([rng.normal(scale=10.0, size=400), [0.0, -0.0, 1e-300, -1e300, 1e150]])
    bb = np.concatenate([rng.uniform(1e-6, 50.0, size=400), [1.0, 2.0, 3.0, 1e-100, 1e-10]])
    for gamma in (0.5, 2.0, 7.0):
        with np.errstate(over="ignore", divide="ignore"):
            r = np.sqrt(a * a + gamma * bb * bb)
            ref = np.where(a > 0, a + r, gamma * bb * bb / (r - a))   # the cancellation-free form
        got = np.array([loop_template.sontag_numerator(float(ai), float(bi), gamma) for ai, bi in zip(a, bb)])
        assert got.tobytes() == ref.tobytes()
        plain = a + r                                                  # the textbook form, where it is accurate
        ok = (a > 0) | (np.abs(a) < 1e3 * gamma * bb * bb)
        np.testing.assert_allclose(got[ok], plain[ok], rtol=1e-9)


def test_sontag_numerator_compiled_equals_plain(ex2):
    mod = codegen.load(ex2.manifold, "numba")
    rng = np.random.default_rng(4)
    for a, bb in zip(rng.normal(scale=5, size=200), rng.uniform(1e-3, 10, size=200)):
        assert mod.sontag_numerator(a, bb, 2.0) == loop_template.sontag_numerator(float(a), float(bb), 2.0)


def test_sontag_formula_is_written_once():
    root = Path(ssmc.__file__).parent
    hits = [p.name for p in root.rglob("*.py") if re.search(r"sqrt\(\s*_?a\s*\*\s*_?a\s*\+\s*gamma", p.read_text())]
    assert hits == ["loop_template.py"]


# --------------------------------------------------------------------------- loop arguments
def test_loop_args_of_each_controller():
    phi = TrigTransient.cosine([1.0, -2.0])
    la = loop_args(NominalController(gamma=3.0), 2)
    assert isinstance(la, LoopArgs) and la.mode == loop_codes.MODE_NOMINAL == 0
    assert (la.q, la.gamma, la.boundary_layer, la.tf) == (1.0, 3.0, 0.0, 0.0)
    assert all(np.array_equal(v, np.zeros(2)) for v in (la.pa, la.pb, la.pc))
    la = RobustController(phi, q=0.5, gamma=2.0, boundary_layer=0.1).loop_args(2)
    assert la.mode == loop_codes.MODE_ROBUST == 1 and (la.q, la.gamma, la.boundary_layer) == (0.5, 2.0, 0.1)
    a, b, c, tf = phi.as_arrays()
    assert np.array_equal(la.pa, a) and np.array_equal(la.pb, b) and np.array_equal(la.pc, c) and la.tf == tf > 0
    la = loop_args(UnitSMC(q=2.0, boundary_layer=0.2), 3)
    assert la.mode == loop_codes.MODE_SMC == 2 and (la.q, la.gamma, la.boundary_layer, la.tf) == (2.0, 2.0, 0.2, 0.0)
    assert all(v.shape == (3,) and not v.any() for v in (la.pa, la.pb, la.pc))
    with pytest.raises(AttributeError):
        la.mode = 0                                                    # immutable


def test_loop_args_errors(ex2):
    with pytest.raises(ValueError, match="phi: has 2 components, the system has m = 1 inputs"):
        RobustController(TrigTransient.cosine([1.0, 2.0]), q=1.0).loop_args(1)
    msg = "controller: expected NominalController, RobustController, UnitSMC or SafetyFilter, got object"
    with pytest.raises(ValueError, match=msg):
        loop_args(object(), 1)
    with pytest.raises(ValueError, match=msg):
        simulate(ex2.manifold, object(), (3.5, 1.5), 0.01)
    with pytest.raises(ValueError, match=msg):
        batch.simulate_batch(ex2.manifold, object(), [(3.5, 1.5)], 0.01)
    with pytest.raises(ValueError, match="phi: has 2 components"):
        simulate(ex2.manifold, RobustController(TrigTransient.cosine([1.0, 2.0]), q=1.0), (3.5, 1.5), 0.01)


# --------------------------------------------------------------------------- closed_loop = one step of run
def _closed_loop(mod, t_, x, la, sys_, use_dist):
    n, m = sys_.n, sys_.m
    out = [np.zeros(n)] + [np.zeros(m) for _ in range(4)] + [np.zeros(2)]
    rc = mod.closed_loop(float(t_), np.ascontiguousarray(x, dtype=float), la.mode, la.pa, la.pb, la.pc, la.tf,
                         la.q, la.gamma, sys_.eps, sys_.mu, use_dist, la.boundary_layer,
                         np.asarray(la.filter_params, dtype=float), *out)
    return rc, out


def _problems(ex2, ex3, three):
    return {"example2": (ex2.manifold, (2.5, 1.25), ex2.default_transient((2.5, 1.25)), ex2.q, 1e-4),
            "example3": (ex3.manifold, (2.0, 2.5, 3.14159265), ex3.default_transient((2.0, 2.5, 3.14159265)),
                         ex3.q, 1e-4),
            "three": (three["manifold"], three["x0"], three["phi"], three["q"], 1e-3)}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["example2", "example3", "three"])
@pytest.mark.parametrize("kind", ["robust", "nominal", "smc", "robust_bl"])
def test_euler_steps_of_closed_loop_reproduce_run(ex2, ex3, three, name, kind):
    man, x0, phi, q, dt = _problems(ex2, ex3, three)[name]
    ctrl = _controllers(phi, q)[kind]
    steps = 300
    tr = _quiet_sim(man, ctrl, x0, steps * dt, dt=dt, check_phi=False)
    assert tr.summary.status == "horizon reached" and len(tr.t) == steps + 1
    mod = codegen.load(man, "numba")
    la = loop_args(ctrl, man.system.m)
    x = np.asarray(x0, dtype=float)
    for k in range(steps + 1):
        assert x.tobytes() == tr.x[k].tobytes(), k
        rc, (xdot, u, un, sigma, phi_, aux) = _closed_loop(mod, k * dt, x, la, man.system, True)
        assert rc == 0
        for got, rec in ((u, tr.u[k]), (un, tr.u_nom[k]), (sigma, tr.sigma[k]), (phi_, tr.phi[k])):
            assert got.tobytes() == rec.tobytes(), k
        assert aux[0] == tr.gain[k]
        x = x + dt * xdot


# --------------------------------------------------------------------------- the general-M path
def test_three_inputs_uses_the_general_path(three):
    src = codegen.generate_source(three["manifold"])
    assert "solve(_A, _rhs, _sol, _wa, _wr)" in src and "_det =" not in src


@pytest.mark.slow
@pytest.mark.parametrize("disturbance", [True, False])
def test_three_inputs_numba_and_python_agree(three, disturbance):
    """The same generated source, compiled and interpreted.  This barrier's derivatives hold
    negative integer powers, which numba evaluates by repeated multiplication and CPython by
    pow(): the two may differ in the last bit, so the runs agree to rounding here (the paper's
    examples agree bit for bit: tests/library/test_simulate.py).  A discontinuous law amplifies a
    last-bit difference once it chatters, so the samples are compared over the first 30 ms."""
    man, x0 = three["manifold"], three["x0"]
    for ctrl in _controllers(three["phi"], three["q"]).values():
        runs = [_quiet_sim(man, ctrl, x0, 0.3, dt=1e-3, record_every=3, disturbance=disturbance, backend=be)
                for be in ("numba", "python")]
        assert runs[0].summary.status == "horizon reached"
        assert runs[0].summary.verdict == runs[1].summary.verdict
        assert runs[0].summary.steps == runs[1].summary.steps
        for f in ("t", "x", "u", "u_nom", "sigma", "phi", "W0", "B", "gain"):
            a, b = getattr(runs[0], f), getattr(runs[1], f)
            assert a.shape == b.shape
            np.testing.assert_allclose(a[:11], b[:11], rtol=1e-9, atol=1e-12, err_msg=f"{ctrl.name}: {f}")


class _Reference:
    """The closed loop evaluated independently: numpy on sp.lambdify of the symbolic expressions."""

    def __init__(self, man):
        sys_, E = man.system, man.energy
        st = sys_.states
        L = lambda e: sp.lambdify((t,) + tuple(st), e, "numpy")     # noqa: E731
        self.n, self.m = sys_.n, sys_.m
        self.f, self.g = L(sys_.f), L(sys_.g)
        self.delta, self.Dg, self.rho = L(sys_.delta), L(sys_.Delta_g), L(sys_.rho)
        self.region = L(list(man.region.constraints))
        self.branch = {b: (L(getattr(E.grad, b)), L(getattr(man.sigma, b)), L(getattr(man.jacobian, b)))
                       for b in ("inner", "outer")}
        self.eps, self.mu = sys_.eps, sys_.mu

    def __call__(self, t_, x, la, use_dist):
        n, m = self.n, self.m
        arg = (t_,) + tuple(x)
        f = np.asarray(self.f(*arg), dtype=float).reshape(n)
        g = np.asarray(self.g(*arg), dtype=float).reshape(n, m)
        inX = all(c < 0 for c in self.region(*arg))
        vals = [np.asarray(h(*arg), dtype=float) for h in self.branch["inner"]]
        if not (inX and all(np.all(np.isfinite(v)) for v in vals)):
            vals = [np.asarray(h(*arg), dtype=float) for h in self.branch["outer"]]
        G, sigma, J = vals[0].reshape(n), vals[1].reshape(m), vals[2].reshape(m, n)
        a, b = G @ f, G @ g
        bb = b @ b
        if bb > 0:
            r = np.sqrt(a * a + la.gamma * bb * bb)
            num = a + r if a > 0 else la.gamma * bb * bb / (r - a)
            u_nom = -num / bb * b
        else:
            u_nom = np.zeros(m)
        on = la.mode == 1 and t_ < la.tf
        phi = la.pa + la.pb * np.cos(t_) + la.pc * np.sin(t_) if on else np.zeros(m)
        dphi = -la.pb * np.sin(t_) + la.pc * np.cos(t_) if on else np.zeros(m)
        u, gain, err = u_nom.copy(), 0.0, 0.0
        if la.mode != 0:
            g0 = J @ g
            s = g0.T @ (sigma - phi)
            w = np.linalg.solve(g0, J @ (f + g @ u_nom))
            z = np.linalg.solve(g0, dphi)
            rho = float(self.rho(*arg))
            gain = (np.linalg.norm(w) + self.eps * np.linalg.norm(u_nom) + rho + np.linalg.norm(z) + la.q) / (1 + self.mu)
            err = np.linalg.norm(sigma - phi)
            den = max(np.linalg.norm(s), la.boundary_layer)
            if den > 0:
                u = u_nom - gain * s / den
            cond = np.linalg.cond(g0)
        else:
            cond = 1.0
        v = u
        if use_dist:
            v = u + np.asarray(self.Dg(*arg), dtype=float).reshape(m, m) @ u + \
                np.asarray(self.delta(*arg), dtype=float).reshape(m)
        xdot = f + g @ v
        return {"xdot": xdot, "u": u, "u_nom": u_nom, "sigma": sigma, "phi": phi, "gain": gain, "err": err,
                "cond": cond}


def _rel(a, b):
    a, b = np.atleast_1d(a), np.atleast_1d(b)
    nb = np.linalg.norm(b)
    return np.linalg.norm(a - b) / nb if nb > 0 else np.linalg.norm(a)


@pytest.mark.slow
def test_three_inputs_closed_loop_matches_an_independent_evaluation(three):
    man = three["manifold"]
    mod = codegen.load(man, "numba")
    ref = _Reference(man)
    rng = np.random.default_rng(11)
    pts = rng.uniform([0.5, -1.5, -1.5], [4.5, 1.5, 1.5], size=(150, 3))
    ctrls = list(_controllers(three["phi"], three["q"], gamma=1.5).values()) + \
        [RobustController(three["phi"], q=0.3, boundary_layer=1e3)]
    worst, checked, inX = 0.0, 0, 0
    for i, x in enumerate(pts):
        ctrl = ctrls[i % len(ctrls)]
        la = loop_args(ctrl, 3)
        t_ = float(rng.uniform(0, 2.5))                               # phi is on for t < pi/2
        use_dist = bool(i % 3)
        rc, (xdot, u, un, sigma, phi, aux) = _closed_loop(mod, t_, x, la, man.system, use_dist)
        want = ref(t_, x, la, use_dist)
        assert rc == 0
        if want["cond"] > 1e6:                                        # near the singular set of g0
            continue
        checked += 1
        inX += bool(man.region.contains(x))
        got = {"xdot": xdot, "u": u, "u_nom": un, "sigma": sigma, "phi": phi, "gain": aux[0], "err": aux[1]}
        for k, v in got.items():
            e = _rel(v, want[k])
            worst = max(worst, e)
            assert e < 1e-9, (i, k, e)
    assert checked > 120 and 20 < inX < checked
    assert worst < 1e-9


@pytest.mark.slow
def test_three_inputs_singular_g0(three):
    man = three["manifold"]
    mod = codegen.load(man, "numba")
    x = np.array([5.0, 0.3, 0.4])                                     # g's last column vanishes: g0 singular
    for ctrl in _controllers(three["phi"], three["q"]).values():
        rc, _ = _closed_loop(mod, 0.1, x, loop_args(ctrl, 3), man.system, True)
        assert rc == (0 if ctrl.name == "nominal" else 2)
    for be in ("numba", "python"):
        with pytest.warns(SSMCWarning, match="singular g0"):
            tr = simulate(man, UnitSMC(q=1.0), tuple(x), 0.1, dt=1e-3, backend=be)
        assert tr.summary.status == "singular g0" and tr.summary.steps == 0 and len(tr.t) == 1


def test_general_path_agrees_with_the_closed_forms(ex3, three, monkeypatch, tmp_path):
    """Lowering codegen.snippets.CLOSED_FORM_M makes the m = 2 problem use Gaussian elimination too."""
    monkeypatch.setenv("SSMC_CACHE_DIR", str(tmp_path))
    man = ex3.manifold
    closed = codegen.load(man, "python")
    monkeypatch.setattr(codegen.snippets, "CLOSED_FORM_M", 0)
    general = codegen.load(man, "python")
    assert general is not closed and "solve(_A, _rhs" in Path(general.__file__).read_text()
    rng = np.random.default_rng(5)
    phi = ex3.default_transient((2.0, 2.5, 3.14159265))
    for i, x in enumerate(rng.uniform([-3, -3, -3], [3, 3, 3], size=(60, 3))):
        ctrl = (RobustController(phi, q=2.0), UnitSMC(q=2.0))[i % 2]
        la = loop_args(ctrl, 2)
        rc1, out1 = _closed_loop(closed, 0.5, x, la, man.system, True)
        rc2, out2 = _closed_loop(general, 0.5, x, la, man.system, True)
        assert rc1 == rc2 == 0
        for a, b in zip(out1, out2):
            assert _rel(a, b) < 1e-10


def test_three_inputs_det_g0_along_the_run_is_the_determinant(three):
    """The general path's det (pivoted elimination in the loop) is det g0: at the start it equals
    numpy's determinant of g0(x0), to rounding."""
    import warnings

    from ssmc.symbolic import SplitFunction
    from ssmc.errors import SSMCWarning

    man = three["manifold"]
    x0 = np.asarray(three["x0"], dtype=float)
    g0 = SplitFunction(man.g0, man.states, man.region)(x0[None, :]).reshape(man.system.m, man.system.m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SSMCWarning)
        s = simulate(man, UnitSMC(q=three["q"]), x0, 0.01, 1e-3, step_check=False).summary
    assert s.g0_along["abs_det_start"] == pytest.approx(abs(np.linalg.det(g0)), rel=1e-12)
    assert s.g0_along["min_abs_det"] <= s.g0_along["abs_det_start"]
