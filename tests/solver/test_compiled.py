"""The compiled kernels (``solver.compiled``) equal their numpy references.

Same inputs, the same random numbers. ``points_in_fans`` in float64 is held to
rtol 1e-12 (the same products and sums, maybe fused differently), in float32
to 2 ulp of the coordinates' scale (atol 2.4e-7 m on a unit polygon): float32
rounding of each product is where a fused multiply-add may differ.
"""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import geometry

compiled = pytest.importorskip("solver.compiled")


def _polygons(rng, n):
    """Random convex quads in the unit cube, every third a triangle (its last vertex
    repeated), every fifth of zero area at one fan triangle (two vertices the same)."""
    centre, u, v = rng.random((n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v -= (u * v).sum(axis=1, keepdims=True) * u
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    angle = np.sort(rng.random((n, 4)) * 2 * np.pi, axis=1)
    radius = 0.5 * rng.random((n, 1, 1)) + 0.01
    poly = centre[:, None] + radius * (np.cos(angle)[..., None] * u[:, None]
                                       + np.sin(angle)[..., None] * v[:, None])
    poly[::3, 3] = poly[::3, 2]
    poly[1::5, 1] = poly[1::5, 0]
    return poly


def _both(poly, count, dtype, index, shrink, seed):
    """(numpy, compiled) points on the same random numbers."""
    out = []
    for kernel in (geometry.points_in_fans, compiled.points_in_fans):
        rng = np.random.default_rng(seed)
        original, geometry.points_in_fans = geometry.points_in_fans, kernel
        try:
            out.append(geometry.random_points(poly, count, rng, shrink, dtype, index))
        finally:
            geometry.points_in_fans = original
    return out


@pytest.mark.parametrize("dtype, tol", [(np.float64, {"rtol": 1e-12, "atol": 1e-15}),
                                        (np.float32, {"rtol": 0, "atol": 2.4e-7})])
@pytest.mark.parametrize("indexed", [False, True])
def test_points_in_fans_equal_the_numpy_reference(dtype, tol, indexed):
    rng = np.random.default_rng(0)
    poly = _polygons(rng, 300)
    index = rng.integers(0, len(poly), 500) if indexed else None
    rows = len(poly) if index is None else len(index)
    shrink = rng.random(rows) * 0.01
    expected, got = _both(poly, 16, dtype, index, shrink, seed=1)
    assert got.dtype == expected.dtype == dtype
    assert expected.shape == (rows, 16, 3)
    assert_allclose(got, expected, **tol)


def test_a_scalar_shrink_and_one_point_per_polygon():
    poly = _polygons(np.random.default_rng(2), 50)
    expected, got = _both(poly, 1, np.float64, None, 1e-4, seed=3)
    assert_allclose(got, expected, rtol=1e-12, atol=1e-15)


def test_a_large_call_goes_through_the_compiled_kernel(monkeypatch):
    poly = _polygons(np.random.default_rng(4), 40)
    expected = geometry.random_points(poly, 8, np.random.default_rng(5), 1e-4)
    calls, kernel = [], compiled.points_in_fans

    def counted(*args):
        calls.append(args[4].shape)
        return kernel(*args)
    monkeypatch.setattr(compiled, "points_in_fans", counted)
    monkeypatch.setattr(geometry, "COMPILED_POINTS", 40 * 8)
    got = geometry.random_points(poly, 8, np.random.default_rng(5), 1e-4)
    assert calls == [(40, 8)]
    assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
