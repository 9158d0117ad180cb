"""The planned transient phi (ssmc.transient): t_f, values, P.1-P.3, the SSMCWarning.

phi(t) = alpha + alpha cos t + beta sin t = 2 cos(t/2) (alpha cos(t/2) + beta sin(t/2)), so its
zeros are t = pi and tan(t/2) = -alpha/beta:
(alpha, beta) = (3, -1) -> t_f = 2 atan 3 = 2.49809 (the paper: 2.5); (2, 2), (2.5, 0.75) -> pi.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from ssmc.errors import SSMCWarning
from ssmc.transient import TrigTransient


@pytest.mark.parametrize("alpha, beta, tf", [(3, -1, 2 * math.atan(3)), (2, 2, math.pi), (2.5, 0.75, math.pi),
                                             (1, -1, math.pi / 2), (1, 0, math.pi), (-2, 1, 2 * math.atan(2))])
def test_paper_family_tf_closed_form(alpha, beta, tf):
    phi = TrigTransient.paper_family(alpha, beta)
    assert phi.tf == pytest.approx(tf, rel=1e-13)


def test_paper_tf_values(ex2):
    phi = ex2.transients[(3.5, 1.5)]
    assert phi.tf == pytest.approx(2.498091544796509, abs=1e-14)
    assert phi.tf == pytest.approx(2.5, abs=0.002)                   # the paper rounds to 2.5
    assert phi.tf != 2.5
    assert ex2.transients[(2.0, 1.0)].tf == pytest.approx(math.pi, abs=1e-14)
    assert ex2.transients[(2.5, 1.25)].tf == pytest.approx(math.pi, abs=1e-14)


def test_example3_cosine_tf(ex3):
    phi = ex3.transients[(2.0, 2.5, math.pi)]
    assert phi.tf == pytest.approx(math.pi / 2, abs=1e-14)
    np.testing.assert_allclose(phi(0.0), [-2.0, math.pi], atol=0)
    t = 0.7
    np.testing.assert_allclose(phi(t), [-2 * math.cos(t), math.pi * math.cos(t)], rtol=1e-15)


def test_phi_values_and_zero_after_tf():
    phi = TrigTransient.paper_family(3, -1)
    assert phi(0.0) == pytest.approx([6.0], abs=0)
    t = np.array([0.3, 1.0, 2.0])
    np.testing.assert_allclose(phi(t)[:, 0], 3 + 3 * np.cos(t) - np.sin(t), rtol=1e-15)
    assert phi(t).shape == (3, 1)
    # P.3: zero from t_f on, continuous at t_f
    np.testing.assert_array_equal(phi(np.array([phi.tf, phi.tf + 0.1, 10.0, 100.0])), 0.0)
    assert abs(phi(phi.tf - 1e-9)[0]) < 1e-8
    # no earlier zero in (0, t_f)
    ts = np.linspace(1e-6, phi.tf - 1e-6, 10001)
    assert np.all(phi(ts)[:, 0] > 0)


def test_phi_derivative_matches_finite_differences():
    # 0.5 + cos t + 2 sin t and 1 + 2 cos t + 4 sin t = 2 x (first): common zeros by construction
    phi = TrigTransient([0.5, 1.0], [1.0, 2.0], [2.0, 4.0])
    assert 0 < phi.tf < 2 * math.pi
    assert abs(0.5 + math.cos(phi.tf) + 2 * math.sin(phi.tf)) < 1e-12
    ts = np.linspace(0.05, phi.tf - 0.05, 25)
    h = 1e-6
    fd = (phi(ts + h) - phi(ts - h)) / (2 * h)
    np.testing.assert_allclose(phi.derivative(ts), fd, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(phi.derivative(np.array([phi.tf, phi.tf + 1])), 0.0)


def test_vector_tf_is_first_common_zero():
    # component 1: 1 + cos t (zero at pi), component 2: sin t (zeros at pi, 2 pi) -> t_f = pi
    phi = TrigTransient([1.0, 0.0], [1.0, 0.0], [0.0, 1.0])
    assert phi.tf == pytest.approx(math.pi, abs=1e-12)
    # cos t and 2 cos t: first common zero pi/2
    phi2 = TrigTransient([0.0, 0.0], [1.0, 2.0], [0.0, 0.0])
    assert phi2.tf == pytest.approx(math.pi / 2, abs=1e-12)


def test_identically_zero_component_is_ignored():
    phi = TrigTransient([0.0, 1.0], [0.0, 1.0], [0.0, 0.0])
    assert phi.tf == pytest.approx(math.pi, abs=1e-12)


def test_as_arrays_roundtrip():
    phi = TrigTransient.paper_family(2.5, 0.75)
    a, b, c, tf = phi.as_arrays()
    np.testing.assert_array_equal(a, [2.5])
    np.testing.assert_array_equal(b, [2.5])
    np.testing.assert_array_equal(c, [0.75])
    assert tf == phi.tf
    a[0] = 99.0
    assert phi.a[0] == 2.5                                   # copies, not views


# ----------------------------------------------------------------------------- P.1-P.3 checks
@pytest.mark.parametrize("x0", [(2.0, 1.0), (2.5, 1.25)])
def test_check_paper_phi_properties(ex2, x0):
    phi = ex2.transients[x0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")                        # P.2 holds: no warning
        r = phi.check(ex2.manifold, x0)
    assert r["P2"] is True and r["P3"] is True and r["P1"] is True
    assert r["mismatch"] == pytest.approx(0.0, abs=1e-14)
    assert r["tf"] == pytest.approx(math.pi, abs=1e-14)


def test_check_paper_phi_x0_3p5_warns_and_p2_fails(ex2):
    phi = ex2.transients[(3.5, 1.5)]
    with pytest.warns(SSMCWarning, match=r"phi\(0\).*differs from sigma\(x0\)"):
        r = phi.check(ex2.manifold, (3.5, 1.5))
    assert r["P2"] is False
    assert r["mismatch"] == pytest.approx(0.5, abs=1e-14)
    assert r["phi0"] == [6.0] and r["sigma0"] == [pytest.approx(6.5, abs=1e-14)]
    assert r["P3"] is True


def test_check_warn_false_is_silent(ex2):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = ex2.transients[(3.5, 1.5)].check(ex2.manifold, (3.5, 1.5), warn=False)
    assert r["P2"] is False


def test_check_example3(ex3):
    x0 = (2.0, 2.5, math.pi)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = ex3.transients[x0].check(ex3.manifold, x0)
    assert r["P2"] and r["P3"] and r["P1"]


def test_check_p1_detects_image_outside_sigma_range(ex2):
    """P.1 needs phi's image inside Sigma; a huge amplitude leaves the sampled range of sigma."""
    x0 = (2.0, 1.0)
    phi = TrigTransient([0.0], [4.0], [1e6])       # phi(0) = 4 = sigma(x0), then swings to ~1e6
    with pytest.warns(SSMCWarning, match=r"phi spans \[.*\] on \[0, t_f\], outside the range .* P.1 fails") as w:
        r = phi.check(ex2.manifold, x0, samples=np.random.default_rng(0).uniform(-5, 5, size=(5000, 2)))
    assert len(w) == 1                              # P.2 holds: only P.1 is warned about
    assert r["P2"] is True
    assert r["P1"] is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert phi.check(ex2.manifold, x0, warn=False, samples=np.zeros((10, 2)) + 3)["P1"] is False


def test_default_transient(ex2, ex3):
    for x0 in ex2.initial_conditions:
        assert ex2.default_transient(x0) is ex2.transients[x0]
    phi = ex2.default_transient((4.0, 2.0))                   # sigma = 8: alpha = 4, beta = 0
    np.testing.assert_array_equal(phi.a, [4.0])
    np.testing.assert_array_equal(phi.b, [4.0])
    np.testing.assert_array_equal(phi.c, [0.0])
    assert phi.tf == pytest.approx(math.pi, abs=1e-14)
    x0 = (0.5, -1.0, 0.3)
    phi3 = ex3.default_transient(x0)
    np.testing.assert_allclose(phi3(0.0), ex3.manifold.sigma_at(x0), rtol=1e-15)
    assert phi3.tf == pytest.approx(math.pi / 2, abs=1e-14)


def test_repr_mentions_tf():
    assert "tf=3.14159" in repr(TrigTransient.paper_family(2, 2))


# ----------------------------------------------------------------------------- a typed t_f (the paper's 2.5)
def test_typed_tf_warns_and_records_jump(ex2):
    with pytest.warns(SSMCWarning, match=r"tf = 2.5 is not the first zero of phi .* so P.3 fails"):
        phi = TrigTransient.paper_family(3, -1, tf=2.5)
    assert phi.tf == 2.5
    assert phi.tf_exact == pytest.approx(2 * math.atan(3), rel=1e-14)
    jump = abs(3 + 3 * math.cos(2.5) - math.sin(2.5))
    assert phi.jump_at_tf == pytest.approx(jump, rel=1e-12)
    assert jump == pytest.approx(1.9e-3, abs=1e-4)
    # phi goes slightly negative between the true zero and the typed t_f, then jumps to 0
    assert phi(2.499)[0] < 0 and phi(2.5)[0] == 0.0
    r = phi.check(ex2.manifold, (2.0, 1.0), warn=False)
    assert r["P3"] is False


def test_typed_tf_equal_to_exact_is_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        phi = TrigTransient.paper_family(2, 2, tf=math.pi)
    assert phi.tf == math.pi and phi.jump_at_tf == pytest.approx(0.0, abs=1e-12)


def test_typed_tf_before_exact_zero_fails_P3(ex2):
    with pytest.warns(SSMCWarning):
        phi = TrigTransient.paper_family(2, 2, tf=3.0)
    assert phi.check(ex2.manifold, (2.0, 1.0), warn=False)["P3"] is False
