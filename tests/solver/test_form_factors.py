"""Form factors against Howell's catalogue: the closed form alone, and through solved scenes."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import SolverConfig, analytic, solve
from solver.form_factors import clip_to_front, point_factors, point_to_polygon
from solver.hierarchy import roots_from_scene
from solver.links import evaluate
from solver.visibility import Occluders

CASES = [(analytic.parallel_squares, analytic.F_PARALLEL_SQUARES),
         (analytic.perpendicular_squares, analytic.F_PERPENDICULAR_SQUARES),
         (analytic.coaxial_disks, analytic.F_COAXIAL_DISKS)]


def polygon_form_factor(scene, quadrature_level):
    """F receiver -> emitter summed over their faces, through ``links.evaluate``."""
    h, tris = roots_from_scene(scene)
    occluders = Occluders(tris.triangles)
    emitter = np.flatnonzero(h.surface == 0)
    receiver = np.flatnonzero(h.surface == 1)
    r, s = (a.ravel() for a in np.meshgrid(receiver, emitter, indexing="ij"))
    config = SolverConfig(rays_per_link=4 ** quadrature_level, quadrature_level=quadrature_level)
    links = evaluate(h, r, s, occluders, np.random.default_rng(0), config)
    assert np.all(links.V == 1.0), "nothing occludes these pairs"
    return (h.area[links.receiver] * links.F).sum() / h.area[receiver].sum()


@pytest.mark.parametrize("build, level, expected", [
    (analytic.parallel_squares, 4, analytic.F_PARALLEL_SQUARES),
    (analytic.perpendicular_squares, 4, analytic.F_PERPENDICULAR_SQUARES),
    (lambda: analytic.coaxial_disks(sides=128), 2, analytic.F_COAXIAL_DISKS)])
def test_closed_form_matches_howell(build, level, expected):
    # 4**4 receiver points per square: the midpoint rule is then within 0.05%;
    # the disks are 128-gons (area 0.04% short of the disk), each fan triangle
    # with 16 points
    assert_allclose(polygon_form_factor(build(), level), expected, rtol=5e-3)


@pytest.mark.parametrize("build, expected", CASES)
def test_solved_receiver_is_half_F_E(build, expected):
    # the emitter has reflectance 0, so the receiver (rho 0.5) sees only it once:
    # its mean radiosity is 0.5 * F * E, with refinement doing the integration
    solution = solve(build(E=2.0), method="hr")
    mean = solution.stats["surfaces"]["receiver"]["radiosity"]
    assert_allclose(mean, 0.5 * expected * 2.0, rtol=5e-3)


def test_point_factor_of_a_hemisphere_covering_square_is_one():
    # a huge square just above a point covers its whole hemisphere: F -> 1
    x = np.zeros((1, 1, 3))
    big = np.array([[[-1e4, -1e4, 1.0], [-1e4, 1e4, 1.0], [1e4, 1e4, 1.0], [1e4, -1e4, 1.0]]])
    F = point_to_polygon(x, np.array([[0.0, 0.0, 1.0]]), big)
    assert_allclose(F, 1.0, atol=1e-4)  # the square misses a ring of solid angle ~1e-4


def test_back_of_a_one_sided_source_gives_nothing():
    x = np.zeros((1, 1, 3))
    n = np.array([[0.0, 0.0, 1.0]])
    facing_away = analytic.square(1.0)[None]  # front towards +z, away from x
    clipped, cut = clip_to_front(facing_away, x[:, 0], n)
    assert point_factors(x, n, clipped, cut) == 0.0


def test_clip_keeps_only_the_part_above_the_horizon():
    # a wall crossing the receiver's plane counts only above it: the same F as the
    # wall's upper half alone (the perpendicular squares' value)
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(0.05, 1, 16), rng.uniform(0, 1, 16), np.zeros(16)])[None]
    n = np.array([[0.0, 0.0, 1.0]])
    full = np.array([[[0, 0, -1], [0, 1, -1], [0, 1, 1], [0, 0, 1]]], dtype=float)
    upper = np.array([[[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]]], dtype=float)
    F_full = point_factors(x, n, *clip_to_front(full, x[:, 0], n))
    F_upper = point_factors(x, n, *clip_to_front(upper, x[:, 0], n))
    assert_allclose(F_full, F_upper, rtol=1e-12)
    assert np.all(F_full > 0)
