"""The compiled kernels (``solver.compiled``) equal their numpy references.

Same inputs, the same random numbers. ``clip_to_front`` is held to rtol 1e-12
(the same arithmetic; a height within rounding of 0 could flip a vertex, and the
random planes put none there). ``points_in_fans`` in float64 is held to
rtol 1e-12 (the same products and sums, maybe fused differently), in float32
to 2 ulp of the coordinates' scale (atol 2.4e-7 m on a unit polygon): float32
rounding of each product is where a fused multiply-add may differ. ``descend``
(``locate``) is held to the same leaves, ties between children included: it sums
in the reference's order, and any other order flips some ties; so is
``smooth_along`` (``smooth_over_surfaces``) to the same values.
"""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import form_factors, geometry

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


def _reference_clip(poly, point, normal, monkeypatch):
    monkeypatch.setattr(form_factors, "COMPILED_VERTICES", np.inf)
    return form_factors.clip_to_front(poly, point, normal)


@pytest.mark.parametrize("seed", [0, 1])
def test_clip_to_front_equals_the_numpy_reference(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    poly = _polygons(rng, 400)
    point = poly.mean(axis=1) + rng.normal(scale=0.3, size=(400, 3))
    normal = rng.normal(size=(400, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    point[:50] -= 10 * normal[:50]  # wholly in front
    point[50:100] += 10 * normal[50:100]  # wholly behind
    clipped, straddles = _reference_clip(poly, point, normal, monkeypatch)
    assert not straddles[:50].any() and straddles[50:100].all() and not straddles[100:].all()
    got_clipped, got_straddles = compiled.clip_to_front(poly, point, normal)
    np.testing.assert_array_equal(got_straddles, straddles)
    assert_allclose(got_clipped, clipped, rtol=1e-12, atol=1e-15)


def test_a_large_clip_goes_through_the_compiled_kernel(monkeypatch):
    rng = np.random.default_rng(6)
    poly = _polygons(rng, 30)
    point, normal = poly.mean(axis=1), np.tile([0.0, 0.0, 1.0], (30, 1))
    expected = _reference_clip(poly, point, normal, monkeypatch)
    calls, kernel = [], compiled.clip_to_front

    def counted(*args):
        calls.append(len(args[0]))
        return kernel(*args)
    monkeypatch.setattr(compiled, "clip_to_front", counted)
    monkeypatch.setattr(form_factors, "COMPILED_VERTICES", 30 * 4)
    got = form_factors.clip_to_front(poly, point, normal)
    assert calls == [30]
    for a, b in zip(got, expected):
        assert_allclose(a, b, rtol=1e-12, atol=1e-15)


def _split_hierarchy(rng):
    """A quad wall and a tilted triangle, split everywhere twice, then some leaves again."""
    from solver import make_surface
    from solver.hierarchy import roots_from_scene
    from solver.scene import Scene

    wall = make_surface("wall", [[(0, 0, 0), (2, 0, 0), (2, 1, 0.5), (0, 1, 0.5)]], 0.5)
    tri = make_surface("tri", [[(0, 0, 1), (1, 0, 2), (0, 1, 3)]], 0.5)
    h, _ = roots_from_scene(Scene("test", (wall, tri)))
    for _ in range(2):
        h.split(h.leaves)
    h.split(rng.choice(h.leaves, 10, replace=False))
    return h


def test_locate_descends_as_the_numpy_reference(monkeypatch):
    # random points on the leaves, the points where the leaves' vertices and edge
    # midpoints meet (ties between children, decided by the last bit) and points
    # a little off the plane or outside their root: the same leaf for every one
    from solver import importance_sources

    rng = np.random.default_rng(8)
    h = _split_hierarchy(rng)
    leaves = np.repeat(h.leaves, 3)
    inside = geometry.random_points(h.vertices[h.leaves], 3, rng).reshape(-1, 3)
    corner = h.vertices[leaves, rng.integers(0, 4, len(leaves))]
    mid = 0.5 * (corner + h.vertices[leaves, rng.integers(0, 4, len(leaves))])
    points = np.concatenate([inside, corner, mid, mid + rng.normal(0, 1e-3, mid.shape)])
    roots = np.tile(leaves, 4)
    while (h.parent[roots] >= 0).any():
        roots = np.where(h.parent[roots] >= 0, h.parent[roots], roots)
    monkeypatch.setattr(importance_sources, "COMPILED_LOCATE", np.inf)
    expected = importance_sources.locate(h, roots, points)
    assert_array_equal(expected[:len(inside)], leaves)
    calls, kernel = [], compiled.descend

    def counted(*args):
        calls.append(len(args[-1]))
        return kernel(*args)
    monkeypatch.setattr(compiled, "descend", counted)
    monkeypatch.setattr(importance_sources, "COMPILED_LOCATE", len(points))
    assert_array_equal(importance_sources.locate(h, roots, points), expected)
    assert calls == [len(points)]


@pytest.mark.parametrize("radius, cut", [(1, True), (4, True), (4, False)])
def test_smoothing_equals_the_numpy_reference(radius, cut, monkeypatch):
    # surfaces in runs along the rows, normals turned at random about two directions
    # so that some pairs fall either side of the alike threshold: the same bits; without
    # a cut by distance (no points and reaches) as with one that never cuts
    from solver import final_gather

    rng = np.random.default_rng(9)
    key = np.sort(rng.integers(-1, 4, (12, 17)), axis=1)
    normal = np.where(rng.random((12, 17, 1)) < 0.5, [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    normal = normal + rng.normal(0, 0.3, normal.shape)
    normal /= np.linalg.norm(normal, axis=2, keepdims=True)
    H = rng.random((12, 17, 3))
    # points a pixel apart, reaches cutting some pairs and not others
    points = np.stack([*np.meshgrid(np.arange(17.0), np.arange(12.0)), np.zeros((12, 17))], -1)
    reach = rng.uniform(0.5, 3.0, key.shape)
    monkeypatch.setattr(final_gather, "COMPILED_SMOOTH", np.inf)
    if not cut:
        uncut = final_gather.smooth_over_surfaces(H, key, normal, radius, points,
                                                  np.full(key.shape, np.inf))
        points, reach = None, None
    expected = final_gather.smooth_over_surfaces(H, key, normal, radius, points, reach)
    if not cut:
        assert_array_equal(expected, uncut)
    calls, kernel = [], compiled.smooth_along

    def counted(*args):
        calls.append(args[6])  # the axis
        return kernel(*args)
    monkeypatch.setattr(compiled, "smooth_along", counted)
    monkeypatch.setattr(final_gather, "COMPILED_SMOOTH", key.size * (2 * radius + 1))
    assert_array_equal(final_gather.smooth_over_surfaces(H, key, normal, radius, points, reach),
                       expected)
    assert calls == [1, 0]


@pytest.mark.parametrize("k", [4, 8, 9])
def test_point_to_polygon_equals_the_numpy_reference(k, monkeypatch):
    # random receivers and polygons (k = 9: numpy's pairwise sum past 8 terms), one
    # point on a vertex (0/0: point_factors drops it) and one in a polygon's plane;
    # rtol 1e-12: numpy's vectorised arctan2 and libm's differ in the last bit
    rng = np.random.default_rng(10)
    poly = np.concatenate([_polygons(rng, 60), _polygons(rng, 60)[:, : k - 4]], axis=1)
    x = rng.random((60, 5, 3)) + [0.0, 0.0, 1.0]
    x[0, 0] = poly[0, 1]
    x[1, 0] = poly[1].mean(axis=0)
    n = rng.normal(size=(60, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    monkeypatch.setattr(form_factors, "COMPILED_FACTORS", np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        expected = form_factors.point_to_polygon(x, n, poly)
        monkeypatch.setattr(form_factors, "COMPILED_FACTORS", x.size // 3 * k)
        got = form_factors.point_to_polygon(x, n, poly)
    assert np.isnan(expected[0, 0]) and np.isnan(got[0, 0])
    assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
