"""Refinement: seen leaves held to a share of the sensor; links at leaves; how far faces split."""
from __future__ import annotations

import numpy as np
import pytest

from solver import solve
from solver.path_tracing import trace_sensor
from solver.refinement import over_share

from tests.solver.test_clusters import tiled_furnace
from tests.solver.test_final_gather import camera, shadowed_floor


def test_over_share_picks_the_largest_errors_past_the_share():
    # sorted 1, 1, 3, 5 add up to 1, 2, 5, 10: with 2 allowed, 3 and 5 are over
    error = np.array([5.0, 1.0, 3.0, 1.0])
    assert over_share(error, 100.0, 0.02).tolist() == [True, False, True, False]
    assert not over_share(error, 100.0, 0.1).any()
    assert over_share(error, 100.0, 0.0).all()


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
