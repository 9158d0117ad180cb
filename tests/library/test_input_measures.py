"""ssmc.metrics.input_measures on hand-made runs with known answers, on a real run, and its
refusals; ssmc.maps.slice_map against safety_map and its refusals.

* a piecewise-constant input held over unequal steps: the rectangle-rule effort, the largest norm,
  the total variation and the sign switches are the hand-computed numbers (zeros skipped);
* a two-input run: norms are Euclidean over the components, switches summed over them;
* the ultimate bound takes only the samples of the last ``tail`` seconds;
* on a recorded run of simulate, the effort is Euler's sum of ||u||^2 dt and the largest input is
  the summary's max |u|;
* a slice of a two-state example with nothing fixed is the map itself, verdict for verdict.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import ssmc
from ssmc.errors import SSMCError
from ssmc.metrics import input_measures


def _run(t, x, u):
    return SimpleNamespace(t=np.asarray(t, float), x=np.asarray(x, float), u=np.asarray(u, float))


def test_a_held_input_over_unequal_steps():
    # u = 2 on [0, 0.1), 0 on [0.1, 0.4), -3 on [0.4, 1.0), then 1 at t = 1 (not applied)
    run = _run([0.0, 0.1, 0.4, 1.0], [[1.0], [1.0], [1.0], [1.0]], [2.0, 0.0, -3.0, 1.0])
    m = input_measures(run, tail=0.5)
    assert m["effort"] == pytest.approx(4 * 0.1 + 0 * 0.3 + 9 * 0.6, rel=1e-15)
    assert m["max_u"] == 3.0
    assert m["total_variation"] == pytest.approx(2 + 3 + 4, rel=1e-15)
    # signs + 0 - +: the zero is skipped, so + to - and - to +
    assert m["sign_switches"] == 2


def test_two_inputs_norms_and_switches():
    u = [[3.0, 4.0], [-3.0, 4.0], [-3.0, -4.0]]
    run = _run([0.0, 1.0, 3.0], [[0.0, 0.0]] * 3, u)
    m = input_measures(run)
    assert m["effort"] == pytest.approx(25 * 1 + 25 * 2, rel=1e-15)
    assert m["max_u"] == pytest.approx(5.0, rel=1e-15)
    assert m["total_variation"] == pytest.approx(6 + 8, rel=1e-15)
    assert m["sign_switches"] == 2            # one per component


def test_the_ultimate_bound_is_over_the_tail_only():
    t = np.linspace(0.0, 10.0, 1001)
    x = np.column_stack([np.exp(-t), np.zeros_like(t)])
    m = input_measures(_run(t, x, np.zeros_like(t)), tail=2.0)
    assert m["ultimate_bound"] == pytest.approx(np.exp(-8.0), rel=1e-12)
    assert m["sign_switches"] == 0 and m["total_variation"] == 0.0 and m["effort"] == 0.0
    m = input_measures(_run(t, x, np.zeros_like(t)), tail=100.0)
    assert m["ultimate_bound"] == 1.0


def test_on_a_recorded_run():
    ex = ssmc.examples.get("example2")
    ctrl = ex.controller("issf", issf_eps=0.01)
    tr = ssmc.simulate(ex.manifold, ctrl, (3.5, 1.5), 0.5, ex.dt, record_every=1, step_check=False)
    m = input_measures(tr, tail=0.1)
    u = tr.u[:, 0]
    assert m["effort"] == pytest.approx(float(np.sum(u[:-1] ** 2) * ex.dt), rel=1e-9)
    assert m["max_u"] == pytest.approx(tr.summary.max_abs_u, rel=1e-12)
    last = tr.t >= tr.t[-1] - 0.1
    assert m["ultimate_bound"] == pytest.approx(float(np.linalg.norm(tr.x[last], axis=1).max()), rel=1e-15)


@pytest.mark.parametrize("bad, match", [
    (_run([0.0], [[1.0]], [1.0]), "two samples"),
    (_run([0.0, 0.0], [[1.0], [1.0]], [1.0, 1.0]), "increasing"),
    (_run([0.0, 1.0], [[1.0], [np.nan]], [1.0, 1.0]), "finite"),
])
def test_refusals(bad, match):
    with pytest.raises(SSMCError, match=match):
        input_measures(bad)
    with pytest.raises(SSMCError, match="tail"):
        input_measures(_run([0.0, 1.0], [[1.0], [1.0]], [1.0, 1.0]), tail=0.0)


def test_a_slice_with_nothing_fixed_is_the_map():
    ex = ssmc.examples.get("example2")
    bounds = [(-1.0, 5.0), (-2.0, 4.0)]
    whole = ssmc.maps.safety_map(ex, "issf", bounds, 4, horizon=0.2)
    part = ssmc.maps.slice_map(ex, "issf", bounds, 4, {}, horizon=0.2)
    assert np.array_equal(whole.points, part.points)
    assert np.array_equal(whole.verdict, part.verdict) and np.array_equal(whole.verdict_half, part.verdict_half)
    assert part.notes["slice"] == {}


def test_slice_refusals():
    ex = ssmc.examples.get("example3")
    with pytest.raises(SSMCError, match="fix all but two"):
        ssmc.maps.slice_map(ex, "issf", [(0.0, 1.0), (0.0, 1.0)], 3, {})
    with pytest.raises(SSMCError, match="finite"):
        ssmc.maps.slice_map(ex, "issf", [(0.0, 1.0), (0.0, 1.0)], 3, {2: np.inf})
