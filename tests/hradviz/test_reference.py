"""``hradviz.reference``: the path-traced truth of a chart, planned by a pilot, cached."""
from __future__ import annotations

import numpy as np
import pytest

from hradviz.reference import (PILOT, around, cache_paths, emitter_pixels, pixel_error, plan,
                               traced_reference)
from solver import analytic
from solver.scene import ObjectImportance, ViewVolume

from tests.solver.test_final_gather import light_square

# A traced value must land within this many of its standard errors of the truth:
# by chance once in ~16,000 runs.
SIGMAS = 4.0
RHO = 0.5
EXACT = 1.0 / (1.0 - RHO) / np.pi  # the furnace's radiance, B / pi = E / (1 - rho) / pi

AUDIENCE = ViewVolume("audience", np.array([0.2, 0.2, 0.2]), np.array([0.8, 0.8, 0.8]), None,
                      None, 256)
WALL = ObjectImportance("wall", ("face0",))


@pytest.mark.parametrize("source", [AUDIENCE, WALL], ids=["volume", "object"])
def test_plan_scales_the_pilot_to_the_target(source):
    # the error falls as one over the square root of the paths: a target a quarter of the
    # pilot's error needs sixteen times its paths (the same seed: the same pilot)
    scene, pilot = analytic.furnace(RHO), PILOT["object" if source is WALL else "ray"]
    count, seconds, said = plan(scene, source, 0, 1.0)
    assert count == pilot, "a loose target: the pilot is enough"
    assert seconds > 0 and "pilot of" in said
    relative = float(said.rsplit("standard error ", 1)[1].rstrip("%")) / 100
    count, _, _ = plan(scene, source, 0, relative / 4)
    # the message rounds the pilot's error to 2 digits: 16 within (1 +- 0.05)^2
    assert 14 * pilot <= count <= 18 * pilot


def test_a_volume_is_traced_per_seed_and_cached(tmp_path):
    scene = analytic.furnace(RHO)
    told = []
    first = traced_reference(scene, AUDIENCE, 1, 0.01, tmp_path, True, say=told.append)
    assert abs(first.value - EXACT) < SIGMAS * first.stderr
    assert first.relative_stderr < 0.015  # the target, within the pilot's noise
    assert first.image is None and np.isnan(first.noise)  # no image but a camera's
    assert told[0].startswith("reference: path-tracing 'audience' to a standard error of 1%")
    record, _ = cache_paths(tmp_path, "audience", 1, True)
    assert record.name == "traced_audience_seed1.json" and record.is_file()
    # taken again with --reuse: nothing said, the same value; another seed is traced anew
    again = traced_reference(scene, AUDIENCE, 1, 0.01, tmp_path, True, reuse=True,
                             say=told.append)
    assert len(told) == 1 and again.value == first.value
    traced_reference(scene, AUDIENCE, 2, 0.01, tmp_path, True, reuse=True, say=told.append)
    assert len(told) == 2 and cache_paths(tmp_path, "audience", 2, True)[0].is_file()


# A 40 x 30 image; the light's outline (in pixel units) runs more than an eighth of a
# pixel inside its first and last columns and rows, where the 4 x 4 cell centres find it.
COLUMNS, ROWS, WIDTH, HEIGHT = (10.3, 20.7), (5.3, 12.7), 40, 30


def light_facing(facing):
    """``light_square`` over COLUMNS x ROWS of a WIDTH x HEIGHT camera, its front towards
    the camera (``facing`` 1) or away (-1): the scene and its camera."""
    return light_square(COLUMNS, ROWS, WIDTH, HEIGHT, facing)


def test_emitter_pixels_are_those_the_light_covers():
    scene, cam = light_facing(1)
    expected = np.zeros((HEIGHT, WIDTH), bool)
    expected[5:13, 10:21] = True
    np.testing.assert_array_equal(emitter_pixels(scene, cam), expected)
    # its black back is no emitter (a one-sided light emits from its front only)
    scene, cam = light_facing(-1)
    assert not emitter_pixels(scene, cam).any()


def test_around_takes_the_eight_neighbours_inside_the_image():
    mask = np.zeros((4, 5), bool)
    mask[0, 0] = mask[2, 3] = True
    grown = around(mask)
    expected = np.zeros((4, 5), bool)
    expected[0:2, 0:2] = True
    expected[1:4, 2:5] = True
    np.testing.assert_array_equal(grown, expected)


def test_pixel_error_of_an_image_one_standard_error_off_is_the_floor():
    rng = np.random.default_rng(3)
    traced = rng.uniform(1.0, 2.0, (6, 7, 3))
    stderr = rng.uniform(0.01, 0.1, (6, 7, 3))
    image = traced + np.where(rng.random((6, 7, 3)) < 0.5, -1, 1) * stderr
    keep = np.ones((6, 7), bool)
    keep[2, 2] = False
    image[2, 2] += 100.0  # left out: no effect
    error = pixel_error(image, traced, stderr, keep)
    # |image - traced| is each pixel's stderr: RMSE and floor are one sum (rounding only)
    np.testing.assert_allclose(error["ratio"], 1.0, rtol=1e-12)
    np.testing.assert_allclose(error["rmse"], np.sqrt(np.mean(stderr[keep] ** 2)), rtol=1e-12)
    assert error["kept"] == 41
    # twice as far off: twice the floor
    doubled = pixel_error(traced + 2 * (image - traced), traced, stderr, keep)
    np.testing.assert_allclose(doubled["ratio"], 2.0, rtol=1e-12)
