"""Views: the final gather at cameras that are not importance sources, after the solve."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import analytic, load_scene, make_surface, solve
from solver.cameras import CameraPath, camera_rays, path_cameras
from solver.errors import ConfigError
from solver.form_factors import point_to_polygon
from solver.scene import Camera, Scene, ViewVolume
from solver.views import gather_views, view_cameras
from tests.solver.test_final_gather import LIGHT_COLUMNS, LIGHT_ROWS, light_in_view


def camera(name, eye, target, resolution=(16, 12), fov=40.0):
    return Camera(name, np.asarray(eye, float), np.asarray(target, float),
                  np.array([0.0, 1.0, 0.0]), fov, resolution)


def shadowed_floor(importance=()):
    """A 2 x 2 m floor under a 0.5 m square light; a plate at z = 0.5 hides the floor's left
    half from it: the floor has a penumbra, whose gather casts random rays."""
    floor = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], float)
    light = np.array([[0.75, 0.75, 1], [0.75, 1.25, 1], [1.25, 1.25, 1], [1.25, 0.75, 1]], float)
    plate = np.array([[-1, -1, 0.5], [1.0, -1, 0.5], [1.0, 3, 0.5], [-1, 3, 0.5]], float)
    return Scene("shadow", (make_surface("light", [light], 0.0, 10.0),
                            make_surface("floor", [floor], 0.5),
                            make_surface("plate", [plate], 0.3)), importance=tuple(importance))


# sees the lit and the shadowed floor, the penumbra between them and the plate's edge
SEEN = camera("camera", (1.2, 1.0, 2.5), (1.2, 1.0, 0.0), fov=50.0)


@pytest.mark.parametrize("method", ["hr", "importance"])
def test_a_view_is_gathered_as_the_same_camera_as_a_source(method):
    # the view draws from fresh copies of the pixels' and the gather's streams, which
    # the scene's only camera source drew from first: the same rays, the same image
    sol = solve(shadowed_floor([SEEN]), method=method, tol=1e-2 if method == "hr" else 0.1,
                seed=3)
    image = gather_views(sol, [replace(SEEN, name="view")])["view"]
    assert_array_equal(image, sol.images["camera"])
    assert np.ptp(image) > 0.5 * image.mean(), "light, penumbra and shadow are in the view"


def test_an_hr_view_without_a_camera_source_is_the_camera_source_image():
    # hr refines by BF alone, so a camera source changes nothing but its own image:
    # the same solve with the camera only as a view gathers the same pixels
    with_source = solve(shadowed_floor([SEEN]), method="hr", tol=1e-2, seed=1)
    view = replace(SEEN, name="view")
    as_view = solve(shadowed_floor(), method="hr", tol=1e-2, seed=1, views=[view])
    assert_array_equal(as_view.images["view"], with_source.images["camera"])
    assert as_view.stats["views"][0]["name"] == "view"
    assert as_view.views == [view]


def test_a_view_pixel_is_rho_E_F_at_the_point_seen():
    # one receiver leaf (hr at a huge tolerance splits nothing): each pixel of a view
    # seeing the receiver is rho E F(x) / pi at the point x its ray meets, F the
    # closed-form point factor to the emitter, times the transport's row scaling
    rho, E = 0.5, 2.0
    cam = camera("view", (0.5, 0.5, 0.9), (0.5, 0.5, 0.0), resolution=(12, 12), fov=50.0)
    scene = analytic.parallel_squares(E=E, rho=rho)
    sol = solve(scene, method="hr", tol=1e9, subpixels=1, views=[cam])
    assert len(sol.leaves) == 2, "nothing refined: the receiver is one leaf"
    origin, direction = camera_rays(cam)
    x = origin + (-origin[:, 2] / direction[:, 2])[:, None] * direction
    emitter = scene.surfaces[0].vertices[scene.surfaces[0].faces[0]]
    F = point_to_polygon(x[:, None], np.tile([0.0, 0.0, 1.0], (len(x), 1)),
                         np.repeat(emitter[None], len(x), axis=0))[:, 0]
    receiver = np.flatnonzero(sol.E[:, 0] == 0)[0]
    expected = sol.transport.tau_e[receiver] * rho * E * F / np.pi
    # the same closed form at points that differ by embree's float32 hit distances
    assert_allclose(sol.images["view"][..., 0].ravel(), expected, rtol=1e-6)


def test_pixels_a_light_edge_crosses_take_cells_enough_at_any_subpixels():
    # a black square light (E = 1) 2 m in front of a view, parallel to its image
    # (test_final_gather's): each pixel's radiance is E / pi times the share of it the
    # light covers, exactly known.
    # Jittered cells estimate that share where an edge crosses a pixel. The pixels an edge
    # crosses take m x m cells whatever the view's subpixels (``final_gather.edge_cells``;
    # m = 10 for this light's contrast), so the error's RMS over the image at 2 x 2 cells
    # is about that at 8 x 8 (1.09x), where the 2 x 2 cells alone left it 4.8-5.4x larger
    scene, _ = light_in_view()
    view = replace(scene.importance[0], name="view")
    width, height = view.resolution
    sol = solve(replace(scene, importance=()), method="hr", tol=1e9)

    def overlap(lo_hi, n):
        return np.clip(np.minimum(lo_hi[1], np.arange(n) + 1) - np.maximum(lo_hi[0], np.arange(n)),
                       0, 1)
    share = overlap(LIGHT_ROWS, height)[:, None] * overlap(LIGHT_COLUMNS, width)
    error = {s: gather_views(sol, [view], subpixels=s)["view"][..., 0] * np.pi - share
             for s in (2, 8)}
    rms = {s: np.sqrt(np.mean(e ** 2)) for s, e in error.items()}
    assert rms[2] < 1.5 * rms[8], rms
    # the light's 876.4 pixels within 1 (0.3 at seeds 0-2)
    assert_allclose(error[2].sum(), 0.0, atol=1.0)
    assert_allclose(error[8].sum(), 0.0, atol=1.0)


@pytest.mark.parametrize("subpixels", [None, 4])
def test_a_view_inside_the_furnace_sees_E_over_one_minus_rho(subpixels):
    # every face emits E = 1 W/m^2 with rho = 0.9: the radiance everywhere is
    # E / (pi (1 - rho)); the audience volume's importance is not the view's camera
    scene = load_scene("data/furnace.toml")
    volume = ViewVolume("inside", np.array([0.3, 0.5, 0.2]), np.array([0.7, 1.0, 0.5]),
                        None, None, 2000)
    view = Camera("view", np.array([0.5, 0.2, 0.35]), np.array([0.6, 1.5, 0.2]),
                  np.array([0.0, 0.0, 1.0]), 80.0, (24, 16))
    sol = solve(replace(scene, importance=(volume,)), method="importance", tol=0.05)
    gather_views(sol, [view], subpixels)
    # exact but for rounding (1e-8 at seeds 0-2): every indirect ray finds B - E = 9 on
    # the leaves it meets, and the closed-form point factors from a point to the faces
    # of a closed box sum to 1 (at 4 x 4 cells smoothed on every other cell and read back)
    assert_allclose(sol.images["view"], 10.0 / np.pi, rtol=1e-6)


def test_a_path_view_gathers_each_frame():
    path = CameraPath("walk", np.array([[1.2, 1.0, 2.5], [0.8, 1.0, 2.0]]),
                      np.array([[1.2, 1.0, 0.0], [0.8, 1.2, 0.0]]), np.array([0.0, 1.0, 0.0]),
                      50.0, (12, 8), 3)
    sol = solve(shadowed_floor(), method="hr", tol=1e-2, views=[path])
    frames = path_cameras(path)
    assert [v.name for v in sol.views] == ["walk[0]", "walk[1]", "walk[2]"]
    assert all(sol.images[f.name].shape == (8, 12, 3) for f in frames)
    # a call's streams start afresh: the first frame alone is the first frame of the path
    assert_array_equal(gather_views(sol, frames[:1])["walk[0]"], sol.images["walk[0]"])
    assert [v.name for v in sol.views] == ["walk[1]", "walk[2]", "walk[0]"]
    assert not np.array_equal(sol.images["walk[0]"], sol.images["walk[2]"])


def test_an_on_pass_snapshot_gathers_while_its_hook_runs_only():
    seen, snapshots = {}, []

    def on_pass(snapshot):
        seen[len(seen)] = gather_views(snapshot, [replace(SEEN, name="view")])["view"]
        snapshots.append(snapshot)
    final = solve(shadowed_floor([SEEN]), method="importance", tol=0.1, on_pass=on_pass)
    assert len(seen) == final.stats["passes"] > 1
    assert all(image.shape == (12, 16, 3) for image in seen.values())
    with pytest.raises(ValueError, match="refined after"):
        gather_views(snapshots[0], [replace(SEEN, name="view")])


@pytest.mark.parametrize("views, message", [
    ([SEEN], "'camera', an importance source"),
    ([replace(SEEN, name="a"), replace(SEEN, name="a")], "camera 'a' twice"),
    (["camera"], "must hold Camera or CameraPath, not str"),
    ([ViewVolume("seats", np.zeros(3), np.ones(3), None, None, 10)],
     "must hold Camera or CameraPath, not ViewVolume"),
])
def test_bad_views_are_refused_before_the_solve(views, message):
    with pytest.raises(ConfigError, match=message):
        solve(shadowed_floor([SEEN]), method="hr", tol=1e9, views=views)
    with pytest.raises(ConfigError, match=message):
        view_cameras(views, ["camera"])
