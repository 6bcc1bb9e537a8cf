"""Solid-angle sampling of ray ends (solver.spherical) against closed forms."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import spherical
from solver.sampling import shrink_for_area

# A triangle above a viewpoint at the origin, and the unit square z = 1 padded
# to the 8 rows of a clip_to_front row (repeated last vertex).
TRIANGLE = np.array([[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [0.3, 1.5, 1.0]])
SQUARE = np.array([[-0.5, -0.5, 1.0], [0.5, -0.5, 1.0], [0.5, 0.5, 1.0], [-0.5, 0.5, 1.0]])
PADDED = np.concatenate([SQUARE, np.repeat(SQUARE[-1:], 4, axis=0)])


def square_solid_angle(a, d):
    """Solid angle (sr) of a 2a x 2a square seen from distance d on its axis."""
    return 4.0 * np.arcsin(a * a / (a * a + d * d))


def draw(poly, origin, n, seed=0, shrink=0.0):
    """n solid-angle ray ends on one polygon from one origin: (n, 3) float64 and (n,) sr."""
    rng = np.random.default_rng(seed)
    u_pick, u2 = rng.random((2, 1, n))
    start = np.broadcast_to(np.asarray(origin, np.float64), (1, n, 3))
    end, omega = spherical.points_by_solid_angle(start, np.asarray(poly)[None],
                                                 np.array([shrink]), u_pick, u2)
    return end[0].astype(np.float64), omega[0]


def test_solid_angle_of_an_octant_and_of_a_square():
    # the octant's triangle is an eighth of the sphere exactly
    assert_allclose(spherical.triangle_solid_angle(*np.eye(3)), np.pi / 2, rtol=1e-14)
    # two fan triangles of the square against 4 asin(a^2 / (a^2 + d^2))
    fan = [spherical.triangle_solid_angle(SQUARE[0], SQUARE[t], SQUARE[t + 1]) for t in (1, 2)]
    assert_allclose(sum(fan), square_solid_angle(0.5, 1.0), rtol=1e-14)
    # a repeated vertex gives nothing, not 2 pi
    assert spherical.triangle_solid_angle(SQUARE[0], SQUARE[3], SQUARE[3]) == 0.0


def test_solid_angle_of_a_tiny_triangle_is_its_projected_area():
    # 1e-6 m across at 1 m: Omega = A cos / r^2 to rounding (Arvo's angle sum
    # alpha + beta + gamma - pi would keep no digit of its 5e-13 sr)
    small = TRIANGLE * 1e-6 + np.array([0.0, 0.0, 1.0])
    area = 0.5 * np.linalg.norm(np.cross(small[1] - small[0], small[2] - small[0]))
    centre = small.mean(axis=0)
    expected = area * centre[2] / np.linalg.norm(centre) ** 3
    assert_allclose(spherical.triangle_solid_angle(*small), expected, rtol=1e-5)


def test_sampled_density_integrates_to_the_area_and_the_solid_angle():
    # a point y drawn with density p(y) = cos_s / (r^2 Omega) per unit area
    # has E[1 / p] = A: Omega * mean(r^2 / cos_s) estimates the area, and so
    # checks that the density integrates the Van Oosterom-Strackee Omega
    origin = np.array([0.1, 0.2, 0.0])
    n = 200_000
    end, omega = draw(TRIANGLE, origin, n)
    exact = spherical.triangle_solid_angle(*(TRIANGLE - origin))
    # the start is given in float64; Omega is that of the exact triangle
    assert_allclose(omega, exact, rtol=1e-12)
    d = end - origin
    r2 = np.einsum("ij,ij->i", d, d)
    ratio = r2 / (d[:, 2] / np.sqrt(r2))
    area = 0.5 * np.linalg.norm(np.cross(TRIANGLE[1] - TRIANGLE[0], TRIANGLE[2] - TRIANGLE[0]))
    # Monte Carlo: within 4 standard errors of the mean (and the float32 ends)
    assert abs(exact * ratio.mean() - area) < 4 * exact * ratio.std() / np.sqrt(n) + 1e-6


def test_each_part_gets_its_share_of_the_solid_angle():
    # the fraction of ends in a sub-triangle is its share of the solid angle
    origin = np.array([0.1, 0.2, 0.0])
    n = 200_000
    end, _ = draw(TRIANGLE, origin, n, seed=1)
    sub = np.array([TRIANGLE[0], (TRIANGLE[0] + TRIANGLE[1]) / 2, (TRIANGLE[0] + TRIANGLE[2]) / 2])
    edges = np.stack([sub[1] - sub[0], sub[2] - sub[0]], axis=1)[:2]
    lam = np.linalg.solve(edges, (end - sub[0])[:, :2].T).T
    inside = (lam >= 0).all(axis=1) & (lam.sum(axis=1) <= 1)
    share = (spherical.triangle_solid_angle(*(sub - origin))
             / spherical.triangle_solid_angle(*(TRIANGLE - origin)))
    # binomial: within 4 standard deviations
    assert abs(inside.mean() - share) < 4 * np.sqrt(share * (1 - share) / n)
    # by area it would be 1/4, by solid angle it is not: the test tells them apart
    assert abs(share - 0.25) > 0.1


def test_a_square_is_swept_over_both_fan_triangles():
    # padded 8-row polygon, start off its axis: the two fans get their shares
    origin = np.array([0.3, -0.2, 0.1])
    n = 100_000
    end, omega = draw(PADDED, origin, n, seed=2)
    rel = SQUARE - origin
    fans = [spherical.triangle_solid_angle(rel[0], rel[t], rel[t + 1]) for t in (1, 2)]
    assert_allclose(omega, sum(fans), rtol=1e-12)
    # the diagonal v0-v2 (x = y) separates the fans
    first = end[:, 0] > end[:, 1]
    share = fans[0] / sum(fans)
    assert abs(first.mean() - share) < 4 * np.sqrt(share * (1 - share) / n)
    assert np.all(np.abs(end[:, :2]) < 0.5) and np.allclose(end[:, 2], 1.0)


def test_ends_keep_off_the_edges_by_the_shrink():
    # ends lie in each fan triangle shrunk by s about its centroid: every
    # barycentric coordinate at least s / 3 (what random_points guarantees)
    s = 0.01
    end, _ = draw(TRIANGLE, [0.1, 0.2, 0.0], 20_000, seed=3, shrink=s)
    edges = np.stack([TRIANGLE[1] - TRIANGLE[0], TRIANGLE[2] - TRIANGLE[0]], axis=1)[:2]
    lam = np.linalg.solve(edges, (end - TRIANGLE[0])[:, :2].T).T
    lam = np.column_stack([1 - lam.sum(axis=1), lam])
    # float32 ends: a coordinate of 2 m is rounded by 1.2e-7 m
    assert lam.min() > s / 3 - 1e-6


def test_a_start_in_the_source_plane_falls_back_to_area_sampling():
    # grazing: the start lies in the plane of the square, beside it; the solid
    # angle vanishes and the ends are drawn by area, without NaN or warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        end, omega = draw(PADDED, [2.0, 0.0, 1.0], 1000, seed=4, shrink=1e-4)
    assert np.all(omega == 0.0)
    assert np.all(np.isfinite(end)) and np.all(np.abs(end[:, :2]) < 0.5)
    assert abs(end[:, 0].mean()) < 0.05  # uniform in area: centred


def test_ends_10_km_out_stay_inside_their_polygon_in_float32():
    # a 1 m square 10 km from the origin, seen from 1 mm in front of its edge:
    # float32 spacing there is 1 mm, so ends must be kept in by the shrink,
    # shrink_for_area's 3 ray offsets (64 ulp = 7.7 cm) over the size
    far = SQUARE + np.array([1e4, 1e4, 0.0])
    origin = np.array([1e4 + 0.499, 1e4, 1.0 - 1e-3])
    offset = 64 * float(np.finfo(np.float32).eps) * 1e4
    s = float(shrink_for_area(np.array([1.0]), offset)[0])
    end, omega = draw(far, origin, 5000, seed=5, shrink=s)
    assert np.all(omega > 0)
    local = end - np.array([1e4, 1e4, 0.0])
    # shrunk by s about its centroid, each fan's outer edge is s / 3 m away;
    # float32 rounding moves an end by at most half its 1 mm spacing
    assert np.all(np.abs(local[:, :2]) < 0.5 - s / 3 + 5e-4)
    assert s / 3 > 50 * 1e-3  # far more than the float32 spacing of 1 mm


@pytest.mark.parametrize("m, k", [(4, 8), (1, 16), (4, 1), (2, 6)])
def test_stratified_pairs_fill_every_stratum_of_each_cell_and_link(m, k):
    u_pick, u2 = spherical.stratified(50, m, k, np.random.default_rng(6))
    a = max(d for d in range(1, int(np.sqrt(k)) + 1) if k % d == 0)
    b = k // a
    cells = np.floor(u_pick * b).reshape(50, m, k), np.floor(u2 * a).reshape(50, m, k)
    grid = cells[0] * a + cells[1]
    # each cell: one ray in each of the a x b strata of the unit square
    assert np.all(np.sort(grid, axis=2) == np.arange(k))
    # each link: one u_pick in each of the b m strata per row of the grid
    fine = np.floor(u_pick * b * m).reshape(50, m * k)
    assert np.all([len(np.unique(row)) == b * m for row in fine])
