"""A camera path's gathered sensor (solver.path_gather), against closed forms and path tracing."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import analytic, solve
from solver.cameras import camera_rays, path_cameras
from solver.form_factors import point_to_polygon
from solver.path_gather import block_cells, frame_blocks, stratified_mean
from solver.path_tracing import trace_path
from solver.scene import CameraPath, Scene
from tests.solver.test_final_gather import shadowed_floor

DOWN = np.array([0.0, 1.0, 0.0])


def looking_down(eyes, resolution=(8, 6), fov=40.0):
    """A path of ``len(eyes)`` frames, each looking straight down at z = 0."""
    eyes = np.asarray(eyes, float)
    return CameraPath("walk", eyes, eyes * [1, 1, 0], DOWN, fov, resolution, len(eyes))


@pytest.mark.parametrize("shape, blocks", [((6, 8), (3, 4)), ((7, 9), (2, 4)), ((5, 5), (5, 4))])
def test_each_block_draws_one_cell_of_its_own(shape, blocks):
    cell, weight = block_cells(shape, blocks, np.random.default_rng(0))
    # the blocks cut the grid at floor(k n / m): a cell's block from its row and column
    row, col = np.divmod(cell, shape[1])
    cuts = [np.arange(1, m) * n // m for n, m in zip(shape, blocks)]
    owner = (np.searchsorted(cuts[0], row, "right") * blocks[1]
             + np.searchsorted(cuts[1], col, "right"))
    assert_array_equal(owner, np.arange(blocks[0] * blocks[1]))
    # each block's share of the grid's cells, sums of integer counts
    size = [np.diff(np.r_[0, c, n]) for c, n in zip(cuts, shape)]
    assert_allclose(weight, np.outer(*size).ravel() / (shape[0] * shape[1]), rtol=1e-12)


def test_a_block_draws_each_of_its_cells_alike():
    # a 3 x 4 grid in two blocks of 3 x 2: over 24,000 draws each cell is drawn
    # 4,000 times, binomial standard deviation sqrt(24,000 (1/6)(5/6)) = 58; 5 sigma
    rng = np.random.default_rng(1)
    cells = np.concatenate([block_cells((3, 4), (1, 2), rng)[0] for _ in range(24_000)])
    assert_allclose(np.bincount(cells, minlength=12), 4_000,
                    atol=5 * np.sqrt(24_000 * (1 / 6) * (5 / 6)))


def test_frame_blocks_are_about_square_and_pair():
    assert frame_blocks((180, 320), 1024) == (24, 42)
    assert frame_blocks((6, 8), 10_000) == (6, 8)
    assert frame_blocks((5, 5), 10_000) == (5, 4)
    assert frame_blocks((90, 160), 2) == (1, 2)


def test_the_stratified_mean_is_unbiased_and_its_variance_bounds_the_spread():
    # a frame of 48 x 64 cells with a smooth ramp and noise: the estimator over
    # 4,000 draws of 8 x 8 blocks averages to the frame's mean, and the collapsed
    # strata's variance estimate is at least the draws' variance (it overestimates
    # where the frame varies between paired blocks) and within 3x of it here
    rng = np.random.default_rng(2)
    shape, blocks = (48, 64), (8, 8)
    row, col = np.divmod(np.arange(shape[0] * shape[1]), shape[1])
    frame = (1.0 + row / shape[0] + 0.3 * rng.standard_normal(row.size))[:, None]
    draws = [block_cells(shape, blocks, rng) for _ in range(4_000)]
    means, variances = map(np.array, zip(*(stratified_mean(frame[c] - 0.5, w, np.array([0.5]))
                                            for c, w in draws)))
    spread = means.var()
    # the mean of 4,000 draws is within 5 of its standard errors
    assert_allclose(means.mean(), frame.mean(), atol=5 * np.sqrt(spread / 4_000))
    assert spread <= variances.mean() <= 3 * spread


def test_every_cell_drawn_gives_the_mean_gather_at_every_cell():
    # one receiver root, never split: each cell's gathered radiance is the closed
    # form tau rho E F(x) / pi at the point it sees (test_final_gather), so with a
    # block per cell the path's gathered sensor is the mean of the closed form over
    # the frames' cell centres, while the leaf's mean, frames_mean, is far off
    rho, E = 0.5, 2.0
    path = looking_down([[0.3, 0.4, 0.6], [0.6, 0.5, 0.7], [0.5, 0.6, 0.5]], fov=30.0)
    scene = Scene("squares", analytic.parallel_squares(E=E, rho=rho).surfaces,
                  importance=(path,))
    sol = solve(scene, method="hr", tol=1e9, subpixels=1, path_points=48)
    assert len(sol.leaves) == 2, "nothing refined: the receiver is one leaf"
    emitter = scene.surfaces[0].vertices[scene.surfaces[0].faces[0]]
    receiver = np.flatnonzero(sol.E[:, 0] == 0)[0]
    frames = []
    for cam in path_cameras(path):
        origin, direction = camera_rays(cam)
        x = origin + (-origin[:, 2] / direction[:, 2])[:, None] * direction
        assert ((x[:, :2] > 0) & (x[:, :2] < 1)).all(), "every cell sees the receiver"
        F = point_to_polygon(x[:, None], np.tile([0.0, 0.0, 1.0], (len(x), 1)),
                             np.repeat(emitter[None], len(x), axis=0))[:, 0]
        frames.append(F.mean())
    expected = sol.transport.tau_e[receiver] * rho * E * np.mean(frames) / np.pi
    sensor = sol.stats["sensors"]["walk"]
    # embree's float32 hit distances move the points by ~1e-7 m
    assert_allclose(sensor["gathered"], expected, rtol=1e-6)
    assert sensor["gathered_points"] == 3 * 48
    assert np.abs(np.array(sensor["frames_mean"]) / expected - 1).min() > 0.05, \
        "the leaf mean misses what the frames see"


@pytest.mark.parametrize("seed", [0, 1])
def test_a_sampled_path_matches_path_tracing_where_its_leaf_mean_does_not(seed):
    # a floor leaf half in the shadow of a plate (test_final_gather.shadowed_floor, with
    # the path as its importance); the frames see the lit right half only, at 128 of their 256 cells
    # (2 x 2 per pixel): the gathered sensor within 3 standard errors of the tracer's
    # and its own, plus the 0.22% bias of the gather's 4-ray visible shares
    # (test_final_gather); the leaf mean, frames_mean, over 20% off
    path = looking_down([[1.5, 0.8, 1.2], [1.6, 1.2, 1.4]], resolution=(8, 8), fov=30.0)
    scene = shadowed_floor(path)
    sol = solve(scene, method="hr", tol=1e9, seed=seed, path_points=128)
    sensor = sol.stats["sensors"]["walk"]
    traced = trace_path(scene, path, samples=64, seed=seed)
    assert (traced.stderr < 0.005 * traced.mean).all()
    stderr = np.hypot(traced.stderr, sensor["gathered_stderr"])
    assert (np.array(sensor["gathered_stderr"]) < 0.0075 * traced.mean).all()
    assert (np.abs(np.array(sensor["gathered"]) - traced.mean)
            < 3 * stderr + 0.0022 * traced.mean).all()
    assert (np.abs(np.array(sensor["frames_mean"]) / traced.mean - 1) > 0.2).all()
