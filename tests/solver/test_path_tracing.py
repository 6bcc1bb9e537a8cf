"""The path-traced sensor reference against closed forms."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import analytic, make_surface, path_tracing
from solver.cameras import camera_rays
from solver.errors import SceneError
from solver.form_factors import point_to_polygon
from solver.path_tracing import trace_object, trace_sensor, trace_source
from solver.scene import Camera, CameraPath, ObjectImportance, Scene, ViewVolume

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


#: One source of each kind inside the furnace box (1 x 1.5 x 0.7 m), and its settings:
#: enough paths for a standard error under 1% of B / pi at rho 0.9.
FURNACE_SOURCES = [
    (CameraPath("path", np.array([[0.2, 0.3, 0.2], [0.8, 1.2, 0.5]]),
                np.array([[0.9, 1.4, 0.1], [0.9, 0.1, 0.3]]), np.array([0.0, 0.0, 1.0]), 60.0,
                (8, 8), 3), {"samples": 64}),
    (ViewVolume("audience", np.array([0.1, 0.1, 0.1]), np.array([0.9, 1.4, 0.6]), None, None,
                512), {"samples": 32}),
    (ViewVolume("cone", np.array([0.1, 0.1, 0.1]), np.array([0.9, 1.4, 0.6]),
                np.array([0.0, 1.0, 0.0]), 30.0, 512), {"samples": 32}),
    (ObjectImportance("walls", ("face0", "face3")), {"points": 16384}),
]


@pytest.mark.parametrize("source, settings", FURNACE_SOURCES, ids=lambda s: getattr(s, "name", ""))
def test_every_sensor_kind_sees_E_over_1_minus_rho_in_the_furnace(source, settings):
    # B = E / (1 - rho) on every face: whatever a sensor looks at or averages
    # over, its mean radiance is B / pi
    rho = 0.9
    scene = analytic.furnace(rho, E=1.0, hi=(1.0, 1.5, 0.7))
    traced = trace_source(scene, source, seed=2, **settings)
    exact = 1.0 / (1.0 - rho) / np.pi
    assert (traced.stderr < 0.01 * exact).all(), "enough paths to mean something"
    assert (np.abs(traced.mean - exact) < SIGMAS * traced.stderr).all()


def test_object_under_a_square_light_has_rho_E_F():
    # the receiver's mean radiosity is rho E F, F the parallel unit squares'
    # form factor at distance 1 (Howell C-11); the emitter is black, so no
    # light comes back; the emitter's own mean radiosity is its E exactly
    rho, E = 0.5, 2.0
    scene = analytic.parallel_squares(E=E, rho=rho)
    receiver = trace_object(scene, ObjectImportance("r", ("receiver",)), points=65536, seed=1)
    exact = rho * E * analytic.F_PARALLEL_SQUARES / np.pi
    assert (receiver.stderr < 0.01 * exact).all()
    # Howell's F is given to 5 digits: its rounding (2.5e-6 relative) is far inside the error
    assert (np.abs(receiver.mean - exact) < SIGMAS * receiver.stderr).all()
    emitter = trace_object(scene, ObjectImportance("e", ("emitter",)), points=256)
    assert_allclose(emitter.mean, E / np.pi, rtol=1e-12)  # E at every point, nothing reflected


def test_object_of_an_unknown_surface_is_a_scene_error():
    with pytest.raises(SceneError, match="no surface 'nowhere'"):
        trace_object(analytic.parallel_squares(), ObjectImportance("o", ("nowhere",)))


@pytest.mark.parametrize("batch", [None, 500])
def test_receiver_under_a_square_light_sees_rho_E_F(batch, monkeypatch):
    # one bounce: the receiver point x sends rho E F(x) / pi, F the exact point
    # factor to the emitter (closed form), and the emitter's black back is unseen;
    # in batches of 500 paths (3 per pixel) the sums over batches give the same estimate
    if batch is not None:
        monkeypatch.setattr(path_tracing, "_BATCH_PATHS", batch)
    rho, E = 0.5, 2.0
    scene = analytic.parallel_squares(E=E, rho=rho)
    cam = camera((0.5, 0.5, 0.6), (0.5, 0.5, 0.0), resolution=(12, 12), fov=70.0)
    traced = trace_sensor(scene, cam, samples=64)
    # the pixels' areas, by the midpoint rule on 8 x 8 cells of each: F is smooth,
    # the rule's error (~1e-4 of the mean) far below the 1% standard error
    origin, direction = camera_rays(cam, subpixels=8)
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
