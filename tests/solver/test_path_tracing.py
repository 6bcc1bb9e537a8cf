"""The path-traced sensor reference against closed forms."""
from __future__ import annotations

import numpy as np
import pytest

from solver import analytic, make_surface
from solver.cameras import camera_rays
from solver.form_factors import point_to_polygon
from solver.path_tracing import trace_sensor
from solver.scene import Camera, Scene

# The estimate must land within this many standard errors of the truth:
# a 4-sigma miss happens by chance once in ~16,000 runs.
SIGMAS = 4.0


def camera(eye, target, resolution=(16, 16), fov=60.0, up=(0.0, 1.0, 0.0)):
    return Camera("camera", np.asarray(eye, float), np.asarray(target, float),
                  np.asarray(up, float), fov, resolution)


@pytest.mark.parametrize("rho", [0.5, 0.9])
def test_furnace_radiance_is_E_over_1_minus_rho(rho):
    # every face emits E: B = E / (1 - rho) everywhere, radiance B / pi
    scene = analytic.furnace(rho, E=1.0, hi=(1.0, 1.5, 0.7))
    traced = trace_sensor(scene, camera((0.5, 0.7, 0.35), (0.9, 1.2, 0.1)), samples=256)
    exact = 1.0 / (1.0 - rho) / np.pi
    assert (traced.stderr < 0.01 * exact).all(), "enough paths to mean something"
    assert (np.abs(traced.mean - exact) < SIGMAS * traced.stderr).all()


def test_receiver_under_a_square_light_sees_rho_E_F():
    # one bounce: the receiver point x sends rho E F(x) / pi, F the exact point
    # factor to the emitter (closed form), and the emitter's black back is unseen
    rho, E = 0.5, 2.0
    scene = analytic.parallel_squares(E=E, rho=rho)
    cam = camera((0.5, 0.5, 0.6), (0.5, 0.5, 0.0), resolution=(12, 12), fov=70.0)
    traced = trace_sensor(scene, cam, samples=64)
    origin, direction = camera_rays(cam)
    t = -origin[:, 2] / direction[:, 2]
    x = origin + t[:, None] * direction
    on = (x[:, :2] >= 0).all(axis=1) & (x[:, :2] <= 1).all(axis=1)
    emitter = scene.surfaces[0].vertices[scene.surfaces[0].faces[0]]
    F = point_to_polygon(x[on][:, None], np.array([[0.0, 0.0, 1.0]]).repeat(on.sum(), 0),
                         emitter[None].repeat(on.sum(), 0))[:, 0]
    exact = rho * E * F.sum() / np.pi / len(x)
    assert (traced.stderr < 0.01 * exact).all()
    assert (np.abs(traced.mean - exact) < SIGMAS * traced.stderr).all()


@pytest.mark.parametrize("two_sided, expected", [(False, 0.0), (True, 3.0 / np.pi)])
def test_back_of_an_emitter_is_black_unless_two_sided(two_sided, expected):
    panel = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)  # faces +z
    scene = Scene("panel", (make_surface("panel", [panel], 0.0, 3.0, two_sided=two_sided),))
    traced = trace_sensor(scene, camera((0.5, 0.5, -1.0), (0.5, 0.5, 0.0), fov=20.0), samples=2)
    np.testing.assert_allclose(traced.mean, expected, rtol=1e-12)  # every ray hits the panel


def test_one_bounce_cap_keeps_all_the_direct_light():
    # capped at the first vertex, next-event estimation must carry all of the
    # direct light (no bounce follows to take the other share of the balance heuristic)
    rho, E = 0.5, 2.0
    scene = analytic.parallel_squares(E=E, rho=rho)
    cam = camera((0.5, 0.5, 0.6), (0.5, 0.5, 0.0), resolution=(12, 12), fov=70.0)
    full = trace_sensor(scene, cam, samples=64)
    capped = trace_sensor(scene, cam, samples=64, seed=1, max_bounces=1)
    # one bounce is all there is here (the emitter is black): the two agree
    assert (np.abs(capped.mean - full.mean) < SIGMAS * np.hypot(capped.stderr, full.stderr)).all()
