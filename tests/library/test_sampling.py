"""The grids every sampled check is built from (ssmc.sampling): a box, its interior, a face."""
import numpy as np
import pytest

from ssmc import sampling

BOX = np.array([(-1.0, 5.0), (-2.5, 2.5), (0.0, 1.0)])


def test_grid_rows_are_the_axes_in_c_order():
    pts, axes = sampling.grid(BOX, 4)
    assert pts.shape == (64, 3) and [len(a) for a in axes] == [4, 4, 4]
    # the last axis varies fastest; the ends of every axis are grid values
    assert np.array_equal(pts[:4, 2], axes[2]) and np.all(pts[:16, 0] == BOX[0, 0])
    assert np.array_equal(axes[1][[0, -1]], BOX[1])
    assert {tuple(p) for p in pts} == {(a, b, c) for a in axes[0] for b in axes[1] for c in axes[2]}


def test_interior_grid_is_the_finer_grid_without_its_ends():
    inner, axes = sampling.grid(BOX, 3, interior=True)
    full, full_axes = sampling.grid(BOX, 5)
    assert all(np.array_equal(a, f[1:-1]) for a, f in zip(axes, full_axes))
    assert np.all((inner > BOX[:, 0]) & (inner < BOX[:, 1]))
    keep = np.all((full > BOX[:, 0]) & (full < BOX[:, 1]), axis=1)
    assert np.array_equal(inner, full[keep])


@pytest.mark.parametrize("interior", [False, True])
@pytest.mark.parametrize("i, side", [(0, 0), (1, 1), (2, 0)])
def test_face_grid_lies_on_its_face_and_spans_the_other_axes(i, side, interior):
    P = sampling.face_grid(BOX, i, side, 4, interior=interior)
    others = [j for j in range(3) if j != i]
    assert P.shape == (16, 3) and np.all(P[:, i] == BOX[i, side])
    assert np.array_equal(P[:, others], sampling.grid(BOX[others], 4, interior=interior)[0])


def test_face_grid_of_an_interval_is_its_end():
    assert np.array_equal(sampling.face_grid([(2.0, 3.0)], 0, 1, 7), [[3.0]])


def test_points_use_the_grid_within_the_budget_and_quasi_random_points_beyond():
    # an interior grid counts against the budget with its ends: 8 inside of 10 per axis
    pts, info = sampling.points(BOX, 8, budget=1000, interior=True)
    assert info == {"kind": "grid", "points": 512, "side": 8}
    assert np.array_equal(pts, sampling.grid(BOX, 8, interior=True)[0])
    pts, info = sampling.points(BOX, 11, budget=1000)
    assert info["kind"] == "sobol" and len(pts) == info["points"] == 512
    assert np.all((pts >= BOX[:, 0]) & (pts <= BOX[:, 1]))


def test_face_points_are_the_interior_face_grid_within_the_budget_and_quasi_random_beyond():
    P, info = sampling.face_points(BOX, 1, 0, 8, budget=1000)
    assert info == {"kind": "grid", "points": 64, "side": 8}
    assert np.array_equal(P, sampling.face_grid(BOX, 1, 0, 8, interior=True))
    # 41^2 > 1000: the largest power of 2 of quasi-random points of the face, strictly inside it
    P, info = sampling.face_points(BOX, 2, 1, 41, budget=1000)
    assert info == {"kind": "sobol", "points": 512, "side": None} and P.shape == (512, 3)
    assert np.all(P[:, 2] == BOX[2, 1])
    assert np.all((P[:, :2] > BOX[:2, 0]) & (P[:, :2] < BOX[:2, 1]))
    assert np.array_equal(P, sampling.face_points(BOX, 2, 1, 41, budget=1000)[0])     # deterministic
