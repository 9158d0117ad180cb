"""The margin search is sized by need and gives the numbers a full search gives: the ray casting
in bounded chunks casts the same samples, a batch of rows refines each row as it would alone,
min_margin is the minimum (and its first row) over the exact distances of all the rows, and
metrics.lower_bounds never exceeds an exact distance and is exact where it could be below its
target.
"""
from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from ssmc import SSMCError, distance, metrics
from ssmc.barrier import UnsafeSet
from ssmc.systems import Region

x, y, z = sp.symbols("x y z", real=True)


def _square():
    """Example 2's rounded square in the box (1, 3) x (-1, 1)."""
    h = 1 / (1 - (x - 2) ** 2) + 1 / (1 - y ** 2)
    return UnsafeSet((x, y), h - 4, Region.box((x, y), [(1, 3), (-1, 1)]))


def _cube():
    """Its 3-D analogue, a rounded cube in (1, 3) x (-1, 1)^2."""
    h = 1 / (1 - (x - 2) ** 2) + 1 / (1 - y ** 2) + 1 / (1 - z ** 2)
    return UnsafeSet((x, y, z), h - 6, Region.box((x, y, z), [(1, 3), (-1, 1), (-1, 1)]))


def _path(n, rows=600):
    """Rows along a curve that passes the rounded square (cube) outside it, closest near the middle."""
    s = np.linspace(-1.0, 1.0, rows)
    P = np.column_stack([2.0 + 0.9 * s, 0.75 + 0.2 * s ** 2] + ([0.3 * s] if n == 3 else []))
    return P


@pytest.mark.parametrize("make", [_square, _cube])
def test_the_chunked_ray_casting_casts_the_same_samples(make):
    whole, chunked = make(), make()
    chunked.RAY_BYTES = 8 * chunked.RAY_SAMPLES * 3 * 7        # seven rays at a time
    for count in (500, 2001):
        assert np.array_equal(whole.boundary_points(count), chunked.boundary_points(count))


def test_the_chunked_ray_casting_still_refuses_a_set_not_star_shaped():
    # two discs side by side: rays from the deeper one cross dD more than once
    level = sp.Min((x - 1.6) ** 2 + y ** 2 - 0.09, (x - 2.4) ** 2 + y ** 2 - 0.0801)
    D = UnsafeSet((x, y), level, Region.box((x, y), [(1, 3), (-1, 1)]))
    D.RAY_BYTES = 8 * D.RAY_SAMPLES * 2 * 5
    with pytest.raises(SSMCError, match="not star-shaped"):
        D.boundary_points(400)


@pytest.mark.parametrize("make", [_square, _cube])
def test_a_row_is_refined_as_it_would_be_alone(make):
    D = make()
    n = len(D.states)
    rng = np.random.default_rng(3)
    S = distance.boundary_samples(D)
    P = S[rng.integers(0, len(S), 60)] + rng.normal(scale=0.05, size=(60, n))
    P = np.vstack([P, P[:5]])                                   # repeated rows
    v, f, m, s = distance.refine(D, P)
    assert np.array_equal(v[-5:], v[:5]) and np.array_equal(f[-5:], f[:5])
    E = make()                                                  # a new set: nothing kept
    for i in range(0, 60, 6):
        bd = distance.boundary_distance(E, P[i])
        assert (bd.value, bd.method, bd.sampled) == (v[i], m[i], s[i]) and np.array_equal(bd.foot, f[i])


@pytest.mark.parametrize("make", [_square, _cube])
def test_remembered_rows_are_the_rows_refined_again_and_go_with_their_scope(make):
    import tracemalloc

    D = make()
    n = len(D.states)
    P = _path(n, 300)
    v, f, m, s = distance.refine(D, P)                          # outside a scope: nothing kept
    same = []

    def measured(room):
        """Refine P twice in a scope of ``room`` bytes: the memory kept in it and after it."""
        base = tracemalloc.get_traced_memory()[0]
        with distance.remembering(D, room):
            for _ in range(2):                                  # the second time looked up
                got = distance.refine(D, P)
                same.append(np.array_equal(got[0], v) and np.array_equal(got[1], f) and got[2] == m
                            and np.array_equal(got[3], s))
                del got
            inside = tracemalloc.get_traced_memory()[0] - base
        return inside, tracemalloc.get_traced_memory()[0] - base

    tracemalloc.start()
    try:
        kept, left = measured(10 ** 7)
        small, _ = measured(10 * distance.memo_row_bytes(n))    # room for ten rows
    finally:
        tracemalloc.stop()
    assert same == [True] * 4
    # each kept row within its stated size; nothing kept once the scope ends; a small room keeps
    # at most what fits
    assert 150 * distance.memo_row_bytes(n) < kept <= 300 * distance.memo_row_bytes(n)
    assert left < 5000 and small < 10 * distance.memo_row_bytes(n) + 5000


@pytest.mark.parametrize("make", [_square, _cube])
def test_min_margin_is_the_minimum_of_every_rows_exact_distance(make):
    D = make()
    P = _path(len(D.states))
    exact, _ = metrics.exact_signed(make(), P)                   # every row refined
    m, i = metrics.min_margin(D, P)
    assert m == exact.min() and i == int(np.flatnonzero(exact == exact.min())[0])
    assert distance.boundary_distance(D, P[i]).method == "refined"


@pytest.mark.parametrize("make", [_square, _cube])
def test_lower_bounds_are_below_the_exact_distances_and_exact_near_the_target(make):
    D = make()
    P = _path(len(D.states))
    exact, _ = metrics.exact_signed(make(), P)
    sd = metrics.signed_distances(D, P)
    target = float(exact.min()) + 0.05
    low = metrics.lower_bounds(D, P, sd, target)
    assert np.all(low <= exact)
    # a bound that could be below the target and the smallest exact value is the exact value
    assert np.all((low > min(target, exact.min())) | (low == exact))
    assert np.count_nonzero(low == exact) < len(P)               # and not every row needed refining
    assert np.array_equal(metrics.lower_bounds(D, P, sd, -np.inf), metrics.margin_bounds(D, sd)[0])
    with pytest.raises(SSMCError, match="sampled distances"):
        metrics.lower_bounds(D, P, sd[:-1], target)
