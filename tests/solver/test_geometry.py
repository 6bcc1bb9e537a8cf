"""Cosine-distributed directions (``geometry.cosine_directions``) and which side a ray
sees (``SceneTriangles.seen_root``)."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import analytic, geometry, make_surface
from solver.hierarchy import roots_from_scene
from solver.scene import Scene


def _normals(rng, k):
    n = rng.normal(size=(k, 3))
    n[0] = [1.0, 0.0, 0.0]  # the other branch of the tangent frame's helper axis
    return n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.mark.parametrize("rays", [1, 3, 16])
def test_directions_about_a_normal_each_are_its_repeats_bits(rays):
    rng = np.random.default_rng(5)
    n = _normals(rng, 7)
    u = rng.random((2, 7 * rays))
    once = geometry.cosine_directions(rng, n, u, rays)
    assert_array_equal(once, geometry.cosine_directions(rng, np.repeat(n, rays, axis=0), u))


def test_directions_are_unit_and_cosine_distributed_about_their_normal():
    rng = np.random.default_rng(6)
    n, rays = _normals(rng, 4), 20_000
    d = geometry.cosine_directions(rng, n, rays=rays).reshape(4, rays, 3)
    # unit vectors up to the rounding of a few products and sums
    assert_allclose(np.linalg.norm(d, axis=2), 1.0, rtol=1e-12)
    cos = np.einsum("krj,kj->kr", d, n)
    assert (cos >= 0).all()
    # density cos / pi: mean cosine 2/3, its standard error sqrt(1/18 / rays) = 0.0017
    assert_allclose(cos.mean(axis=1), 2 / 3, atol=0.01)


@pytest.mark.parametrize("two_sided", [False, True])
def test_a_ray_against_a_face_s_normal_sees_its_front_else_its_back(two_sided):
    scene = Scene("square", (make_surface("floor", analytic.square(1.0)[None], 0.5,
                                          two_sided=two_sided),))
    h, tris = roots_from_scene(scene)
    prim = np.arange(len(tris.triangles))
    down, up = np.tile([0.0, 0.0, -1.0], (len(prim), 1)), np.tile([0.0, 0.0, 1.0], (len(prim), 1))
    assert_array_equal(tris.seen_root(prim, down), tris.front)
    assert_array_equal(tris.seen_root(prim, up), tris.back if two_sided else -1)
