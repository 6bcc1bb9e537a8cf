"""Refinement's criteria: the seen leaves held to a share of the sensor."""
from __future__ import annotations

import numpy as np
import pytest

from solver import solve
from solver.path_tracing import trace_sensor
from solver.refinement import over_share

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
