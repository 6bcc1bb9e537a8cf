"""Refinement: seen leaves held to a share of the sensor, the response at the seen points;
links at leaves; how far faces split."""
from __future__ import annotations

import numpy as np
import pytest

from numpy.testing import assert_allclose

from solver import make_surface, solve
from solver.hierarchy import roots_from_scene
from solver.errors import ConfigError
from solver.links import Links
from solver.path_tracing import trace_sensor
from solver.refinement import _seen_points, over_share, source_variation
from solver.scene import Scene
from solver.visibility import Occluders

from tests.solver.test_clusters import tiled_furnace
from tests.solver.test_final_gather import camera, shadowed_floor


def test_over_share_picks_the_largest_errors_past_the_share():
    # sorted 1, 1, 3, 5 add up to 1, 2, 5, 10: with 2 allowed, 3 and 5 are over
    error = np.array([5.0, 1.0, 3.0, 1.0])
    assert over_share(error, 100.0, 0.02).tolist() == [True, False, True, False]
    assert not over_share(error, 100.0, 0.1).any()
    assert over_share(error, 100.0, 0.0).all()


def test_over_share_sums_the_rest_with_its_signs():
    # by magnitude 1, -1, -3, 3, 5: the signed sums -1, 0, -3, 0, 5 (ties in either order
    # of the 1s and 3s end on the same sums); noise of either sign cancels, so only the 5
    # (the bias) is over a share of 2
    error = np.array([5.0, -1.0, 1.0, -3.0, 3.0])
    assert over_share(error, 100.0, 0.02).tolist() == [True, False, False, False, False]
    # magnitudes alone would have put the 3s over too
    assert over_share(np.abs(error), 100.0, 0.02).sum() == 3


SEEN_SHARE = 0.01


@pytest.mark.parametrize("tol", [1.0, 0.1])
def test_sensor_of_a_leaf_seen_in_part_meets_the_seen_share(tol):
    # the camera sees the lit right half of a floor whose left half a plate shadows; at
    # these tolerances the links stop refining with <S, B> 18% (tol 1) and 3.5% (0.1)
    # low, the floor's leaves averaging the shadow in; the seen leaves must be split
    # until their errors add up to seen_share of the sensor
    cam = camera((1.6, 1.0, 1.5), (1.6, 1.0, 0.0), fov=30.0)
    scene = shadowed_floor(cam)
    def direct(**options):
        return np.array(solve(scene, method="importance", tol=tol, seed=0, **options)
                        .stats["sensors"]["camera"]["direct"])
    traced = trace_sensor(scene, cam, samples=64, seed=0)
    assert (traced.stderr < 0.003 * traced.mean).all()
    # seen_share, estimated at each leaf's mean seen point, plus 4 of the tracer's errors
    bound = SEEN_SHARE * traced.mean + 4 * traced.stderr
    assert (np.abs(direct(seen_share=SEEN_SHARE) - traced.mean) < bound).all()
    # off (the default) the same solve misses it: the criterion is what meets it
    assert (np.abs(direct() - traced.mean) > bound).all()


def test_seen_points_are_drawn_by_weight_at_least_one_a_leaf():
    # leaf 0 holds 0.9 of the weight over three points (one of weight 0), leaf 2 0.1 over
    # one, leaf 1 none: of 10 draws, 9 go to leaf 0 and 1 to leaf 2
    row = np.array([2, 0, 0, 0])
    points = np.arange(12.0).reshape(4, 3)
    weight = np.array([0.1, 0.3, 0.0, 0.6])
    drawn, at = _seen_points(row, points, weight, 10, np.random.default_rng(0))
    assert drawn.tolist() == [0] * 9 + [2]
    # leaf 0's 9 strata of 0.1: the first three in its first point (weight 0.3)
    assert_allclose(at[:9], points[[1, 1, 1, 3, 3, 3, 3, 3, 3]])
    assert_allclose(at[9], points[0])


@pytest.mark.parametrize("tol", [1.0, 0.1])
def test_seen_response_reads_the_part_of_a_leaf_the_camera_sees(tol):
    # the same lit half of the shadowed floor, the seen criterion off (the default): <S, B>
    # takes the floor leaves' means, 22% (tol 1) and 4.6% (0.1) low at seed 0; the seen
    # response gathers the leaves' links at 4,096 of the camera's hit points and must
    # read the lit part. Its bound: 1% for the points' noise (0.2-0.3% measured at seeds
    # 0-1) plus 4 of the tracer's errors
    cam = camera((1.6, 1.0, 1.5), (1.6, 1.0, 0.0), fov=30.0)
    scene = shadowed_floor(cam)
    sensor = solve(scene, method="importance", tol=tol, seed=0,
                   seen_response=True).stats["sensors"]["camera"]
    traced = trace_sensor(scene, cam, samples=64, seed=0)
    bound = 0.01 * traced.mean + 4 * traced.stderr
    assert (np.abs(np.array(sensor["seen"]) - traced.mean) < bound).all()
    assert (np.abs(np.array(sensor["direct"]) - traced.mean) > bound).all()


def test_seen_response_is_opt_in_and_changes_nothing_else():
    # it draws from the final gather's stream after every gather: off (the default) the
    # solve's leaves, radiosity, image and other sensors are those of a solve with it, to the bit
    cam = camera((1.6, 1.0, 1.5), (1.6, 1.0, 0.0), fov=30.0)
    scene = shadowed_floor(cam)
    off, on = (solve(scene, method="importance", tol=1.0, seed=0, seen_response=seen)
               for seen in (False, True))
    assert "seen" not in off.stats["sensors"]["camera"]
    seen = on.stats["sensors"]["camera"].pop("seen")
    assert len(seen) == 3
    assert off.stats["sensors"] == on.stats["sensors"]
    assert off.stats["links"] == on.stats["links"]
    np.testing.assert_array_equal(off.B, on.B)
    np.testing.assert_array_equal(off.images["camera"], on.images["camera"])
    with pytest.raises(ConfigError, match="'seen_response' must be one of"):
        solve(scene, method="importance", tol=1.0, seen_response="yes")


def test_seen_leaves_split_below_the_minimum_area_while_their_hits_tell():
    # graz: 200 seen leaves at the minimum area held the 13% of <S, B> refinement left.
    # Here the minimum area stops the floor (4 m^2) at 1 m^2 leaves, which still average
    # the plate's shadow in; the seen criterion must split the lit ones further, as far
    # as the camera's rays on them say where the light is seen
    cam = camera((1.6, 1.0, 1.5), (1.6, 1.0, 0.0), fov=30.0)
    scene = shadowed_floor(cam)
    sol = solve(scene, method="importance", tol=0.1, seed=0, min_area=1.0,
                seen_share=SEEN_SHARE)
    traced = trace_sensor(scene, cam, samples=64, seed=0)
    bound = SEEN_SHARE * traced.mean + 4 * traced.stderr
    assert (np.abs(np.array(sol.stats["sensors"]["camera"]["direct"]) - traced.mean)
            < bound).all()
    floor = sol.leaves[sol.hierarchy.surface[sol.leaves] == 1]
    assert sol.hierarchy.area[floor].min() < 1.0 / 4, "split below the minimum area"


def test_source_variation_sees_the_part_of_a_source_its_link_sees():
    # a unit square source under a parallel unit square receiver 1 m above, split 2 x 2:
    # its children at x < 0.5 dark, the others at 1, and a plate 1 mm above the dark half
    # hides it from the whole receiver. The link (half visible) gathers the mean, 0.5;
    # the part it sees sends 1: dG = V F (1 - 0.5). The point factors alone, blind to
    # the plate, weigh both halves alike (by symmetry) and see nothing
    square = np.array([[0, 0, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0]], float)  # faces +z
    plate = np.array([[-0.5, -0.5, 1e-3], [0.5, -0.5, 1e-3], [0.5, 1.5, 1e-3],
                      [-0.5, 1.5, 1e-3]], float)
    scene = Scene("half", (make_surface("source", [square[::-1]], 0.5),
                           make_surface("receiver", [square + [0, 0, 1]], 0.5),
                           make_surface("plate", [plate], 0.0, two_sided=True)))
    h, tris = roots_from_scene(scene)
    occluders = Occluders(tris.triangles)
    h.split(np.array([0]))
    kids = h.first_child[0] + np.arange(4)
    B = np.zeros((len(h), 1))
    B[kids[h.centroid[kids, 0] > 0.5]] = 1.0
    B[0] = 0.5
    # the point factor at the receiver's centroid, where source_variation takes it: four
    # 0.5 x 0.5 quarters of the square at distance 1, each (1/2pi) 2 a/sqrt(1+a^2) atan(..)
    a = 0.5 / np.sqrt(1.25)
    F = 4 / np.pi * a * np.arctan(a)
    links = Links(np.array([1]), np.array([0]), np.array([F / 2]), np.array([F]),
                  np.zeros(1), np.array([0.5]))
    rng = np.random.default_rng(0)
    # the rays that graze the plate's edge (1 mm above the source) reach at most 0.2% of
    # a child from the wrong side
    assert_allclose(source_variation(h, links, B, occluders, rng)[0, 0], 0.5 * 0.5 * F,
                    rtol=0.01)
    assert_allclose(source_variation(h, links, B)[0, 0], 0.0, atol=1e-12)


def test_the_child_factors_kept_with_the_links_are_those_computed_afresh():
    # Links.F_children holds source_variation's point factors from the passes that
    # computed them; the same arithmetic on the same geometry, so equal to the bit
    sol = solve(shadowed_floor(camera((1.6, 1.0, 1.5), (1.6, 1.0, 0.0), fov=30.0)),
                method="hr", tol=1e-3, seed=0)
    h, links = sol.state.h, sol.state.links
    kept = ~np.isnan(links.F_children[:, 0])
    # most links end at leaf sources; the last pass left 5 at a split one here
    assert kept.any(), "the solve's passes kept no child factors"
    fresh = Links(links.receiver, links.source, links.F, links.F0, links.spread, links.V)
    B = sol.state.B_elements
    np.testing.assert_array_equal(source_variation(h, fresh, B), source_variation(h, links, B))
    np.testing.assert_array_equal(fresh.F_children[kept], links.F_children[kept])


@pytest.mark.parametrize("scene, settings", [
    (lambda: tiled_furnace(0.5, 1), {"clusters": True}),
    (lambda: shadowed_floor(camera((1.6, 1.0, 1.5), (1.6, 1.0, 0.0), fov=30.0)), {}),
])
def test_every_face_receives_its_links_at_a_leaf(scene, settings):
    # a leaf split as a source of another link must take the links it receives down:
    # held at the parent, they hand its children its mean (the museum's pedestal top
    # under the sculpture); before, 32 and 2 parents here still held links
    sol = solve(scene(), method="hr", tol=1e-3, seed=0, **settings)
    h, receiver = sol.state.h, sol.links.receiver
    face = receiver[~h.is_cluster[receiver]]
    assert len(face) and (h.first_child[face] < 0).all()


def test_min_area_is_a_fraction_of_the_faces_area_with_clusters():
    # a cluster's area is that of its faces: summed over every element, the scene's
    # area counts each face once per cluster level above it. At a tolerance every link
    # exceeds, every face must split down to under 4 min_area and no further
    fraction = 0.01
    sol = solve(tiled_furnace(0.5, 1), method="hr", tol=1e-6, seed=0, clusters=True,
                min_area_fraction=fraction)
    h = sol.state.h
    faces = ~h.is_cluster
    min_area = fraction * h.area[faces & (h.level == 0)].sum()
    leaf = h.area[faces & (h.first_child < 0)]
    # exact: areas are quarters of the roots' (float64 sums, relative error ~1e-15)
    assert (leaf >= min_area).all() and (leaf < 4 * min_area).all()
