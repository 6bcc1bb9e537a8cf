"""The final gather at a camera's hit points, against closed forms and path tracing."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import analytic, make_surface, solve
from solver.cameras import camera_rays
from solver.final_gather import edge_cells, indirect_at, representatives, smooth_over_surfaces
from solver.form_factors import point_to_polygon
from solver.hierarchy import roots_from_scene
from solver.path_tracing import trace_sensor
from solver.scene import Camera, ObjectImportance, Scene
from solver.sensors import gathered_at
from solver.visibility import Occluders

# The gathered sensor must land within this many standard errors of the path
# tracer, plus the bias of estimating each hit point's visible share of a
# source with a ratio of 4 rays (gather_rays); see the test.
SIGMAS = 4.0


def camera(eye, target, resolution=(16, 16), fov=40.0):
    return Camera("camera", np.asarray(eye, float), np.asarray(target, float),
                  np.array([0.0, 1.0, 0.0]), fov, resolution)


def floor_hits(cam):
    """Where the camera's rays meet the plane z = 0: (N, 3) float64, m."""
    origin, direction = camera_rays(cam)
    return origin + (-origin[:, 2] / direction[:, 2])[:, None] * direction


def test_gathered_pixel_is_rho_E_F_at_the_point_seen():
    # one receiver root, never split: its leaf value is the mean over the
    # square, while each pixel must get rho E F(x) / pi with F the closed-form
    # point factor at the very point it sees through its centre (one ray per pixel;
    # the link is unoccluded: no rays),
    # times the transport's row and column scalings of the two leaves
    rho, E = 0.5, 2.0
    cam = camera((0.5, 0.5, 0.9), (0.5, 0.5, 0.0), resolution=(12, 12), fov=50.0)
    scene = Scene("squares", analytic.parallel_squares(E=E, rho=rho).surfaces, importance=(cam,))
    sol = solve(scene, method="hr", tol=1e9, subpixels=1)
    assert len(sol.leaves) == 2, "nothing refined: the receiver is one leaf"
    x = floor_hits(cam)
    emitter = scene.surfaces[0].vertices[scene.surfaces[0].faces[0]]
    F = point_to_polygon(x[:, None], np.tile([0.0, 0.0, 1.0], (len(x), 1)),
                         np.repeat(emitter[None], len(x), axis=0))[:, 0]
    T = sol.transport
    receiver = np.flatnonzero(sol.E[:, 0] == 0)[0]
    expected = T.tau_e[receiver] * rho * E * F / np.pi
    image = sol.images["camera"][..., 0].ravel()
    # the same closed form at points that differ by embree's float32 hit distances
    assert_allclose(image, expected, rtol=1e-6)
    assert np.ptp(image) > 0.2 * image.mean(), "the gathered image varies over the leaf"
    assert_allclose(sol.stats["sensors"]["camera"]["gathered"][0], image.mean(), rtol=1e-12)


def shadowed_floor(cam):
    """A 2 x 2 m floor under a 0.5 m square light; a plate at z = 0.5 hides the floor's left
    half from it, so a single floor leaf is half dark."""
    floor = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], float)
    light = np.array([[0.75, 0.75, 1], [0.75, 1.25, 1], [1.25, 1.25, 1], [1.25, 0.75, 1]], float)
    plate = np.array([[-1, -1, 0.5], [1.0, -1, 0.5], [1.0, 3, 0.5], [-1, 3, 0.5]], float)
    return Scene("shadow", (make_surface("light", [light], 0.0, 10.0),
                            make_surface("floor", [floor], 0.5),
                            make_surface("plate", [plate], 0.0)), importance=(cam,))


@pytest.mark.parametrize("seed", [0, 1])
def test_gathered_sensor_matches_path_tracing_on_a_leaf_seen_in_part(seed):
    # the camera sees only the lit right half of the floor; the leaf value of the
    # unrefined floor averages it with the shadowed half and must be far off,
    # the final gather not
    cam = camera((1.6, 1.0, 1.5), (1.6, 1.0, 0.0), fov=30.0)
    scene = shadowed_floor(cam)
    sol = solve(scene, method="hr", tol=1e9, seed=seed)
    assert (floor_hits(cam)[:, 0] > 1.0).all(), "the camera sees only the lit half"
    sensor = sol.stats["sensors"]["camera"]
    traced = trace_sensor(scene, cam, samples=64, seed=seed)
    assert (traced.stderr < 0.005 * traced.mean).all()
    # the ratio estimate of the visible share (4 rays per point) is biased
    # by less than 1% of the sensor here (within 0.22% at seeds 0-3 of 1024 paths per pixel)
    bound = SIGMAS * traced.stderr + 0.01 * traced.mean
    assert (np.abs(np.array(sensor["gathered"]) - traced.mean) < bound).all()
    assert (np.abs(np.array(sensor["image_mean"]) / traced.mean - 1) > 0.2).all(), \
        "the leaf value misses what the camera sees"


def test_without_final_gather_the_image_is_the_leaf_values():
    cam = camera((1.6, 1.0, 1.5), (1.6, 1.0, 0.0), fov=30.0)
    sol = solve(shadowed_floor(cam), method="hr", tol=1e9, final_gather=False)
    sensor = sol.stats["sensors"]["camera"]
    assert "gathered" not in sensor
    assert_allclose(sol.images["camera"].mean(axis=(0, 1)), sensor["image_mean"], rtol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_indirect_gather_is_the_point_factor_to_what_reflects(seed):
    # a closed box whose ceiling alone reflects radiosity 1: a floor point's
    # indirect irradiance is its closed-form point factor to the ceiling
    rng = np.random.default_rng(seed)
    h, tris = roots_from_scene(analytic.furnace(0.5))
    ceiling = np.flatnonzero(h.normal[h.leaves, 2] < -0.5)
    floor = np.flatnonzero(h.normal[h.leaves, 2] > 0.5)[0]
    R = np.zeros((len(h.leaves), 1))
    R[ceiling] = 1.0
    x = rng.uniform(0.05, 0.95, (20, 3)) * [1, 1, 0]
    n = np.tile(h.normal[floor], (len(x), 1))
    rays = 1024
    H = indirect_at(h, tris, Occluders(tris.triangles), R, h.leaves, x, n, rng, rays)[0][:, 0]
    F = point_to_polygon(x[:, None], n, np.repeat(h.vertices[ceiling], len(x), axis=0))[:, 0]
    # each point's estimate is a share of ``rays`` stratified rays: within
    # SIGMAS binomial standard errors (stratification only narrows it)
    assert (np.abs(H - F) <= SIGMAS * np.sqrt(F * (1 - F) / rays)).all()
    assert np.ptp(F) > 0.05, "the points see the ceiling at different factors"



def wide_ceiling(height, half=100.0):
    """A floor point's view of a ceiling ``half`` m either side at ``height`` m above it,
    wide enough to be a plane to its cosine rays (those that miss it, within 1e-4 of the
    horizon, weigh less than 1e-8). Returns the hierarchy, triangles, occluders, the
    point (1, 3) and its normal (1, 3)."""
    ceiling = np.array([[-half, -half, height], [-half, half, height], [half, half, height],
                        [half, -half, height]], float)
    h, tris = roots_from_scene(Scene("ceiling", (make_surface("ceiling", [ceiling], 0.5),)))
    return h, tris, Occluders(tris.triangles), np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])


@pytest.mark.parametrize("seed", [0, 1])
def test_indirect_rays_harmonic_mean_distance_is_one_and_a_half_heights(seed):
    # under a plane at height a a cosine ray of angle t travels a / cos t, and the mean
    # of cos t over the cosine-weighted hemisphere is 2/3: the harmonic mean is 1.5 a
    h, tris, occ, x, n = wide_ceiling(0.7)
    R = np.zeros((len(h.leaves), 1))
    _, distance = indirect_at(h, tris, occ, R, h.leaves, x, n, np.random.default_rng(seed), 1024)
    # 1024 independent cosine rays would estimate the mean of cos t to 1.1% (its
    # standard deviation sqrt(1/2 - 4/9) = 0.236 over sqrt(1024), of 2/3); stratified
    # they do better: 0.5% is under half that standard error
    assert_allclose(distance, 1.5 * 0.7, rtol=5e-3)


@pytest.mark.parametrize("near_hit", [0.002, 0.004])
def test_rays_nearer_than_near_hit_sides_take_the_hit_points_value(near_hit, monkeypatch):
    # the ceiling's leaf reflects 0, ``near`` hands every hit point 1: a cosine ray
    # lands within D = near_hit * side of the point where cos t > a / D, a share
    # 1 - (a / D)^2 of the rays; each gets near's value at its own hit point
    from solver import final_gather

    monkeypatch.setattr(final_gather, "TOLERANCES",
                        replace(final_gather.TOLERANCES, near_hit=near_hit))
    height = 0.25
    h, tris, occ, x, n = wide_ceiling(height)
    D = near_hit * np.sqrt(h.area[h.leaves[0]])
    seen = []

    def near(leaf, y):
        seen.append(y)
        return np.ones((len(y), 1))
    R = np.zeros((len(h.leaves), 1))
    H, _ = indirect_at(h, tris, occ, R, h.leaves, x, n, np.random.default_rng(2), 4096, near)
    # stratified rays: the share's error is about the strata an edge cuts, under 1%
    assert_allclose(H[0, 0], 1 - (height / D) ** 2, atol=0.01)
    y = np.concatenate(seen)
    assert_allclose(y[:, 2], height, rtol=1e-6)  # handed the hit points themselves
    assert (np.linalg.norm(y, axis=1) < D * (1 + 1e-6)).all()



@pytest.mark.parametrize("seed", [0, 1])
def test_near_hits_reflect_the_light_their_own_rays_find(seed, monkeypatch):
    # a 1 m patch that alone reflects (radiosity 1) under a wide ceiling 0.5 m above it,
    # one leaf each: at near_hit 0.4 every ray from the patch's centre lands on the
    # ceiling nearer than 0.4 of its side (all but those within 0.4 degrees of the
    # horizon), and none of the hit points' rays on the patch (0.5 m away, its side 1 m);
    # with near_rays the hit point reflects rho F(y -> patch), its own point factor to
    # the patch (above the centre about 0.5); the ceiling leaf's mean irradiance is the
    # patch's light spread over 40,000 m^2
    from solver import final_gather

    monkeypatch.setattr(final_gather, "TOLERANCES",
                        replace(final_gather.TOLERANCES, near_hit=0.4))
    a, half = 0.5, 100.0
    patch = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], float)
    ceiling = np.array([[-half, -half, a], [-half, half, a], [half, half, a],
                        [half, -half, a]], float)
    light = np.array([[0, 0, 10], [1, 0, 10], [1, 1, 10], [0, 1, 10]], float)  # faces away
    cam = camera([0.0, -2.0, 0.25], [0.0, 0.0, 0.0], (4, 4))
    scene = Scene("patch", (make_surface("light", [light], 0.0, 1.0),
                            make_surface("patch", [patch], 0.5),
                            make_surface("ceiling", [ceiling], 0.5)), importance=(cam,))
    solution = solve(scene, method="hr", tol=1e9, seed=seed, corner_gather=True, near_rays=64,
                     indirect_rays=256)
    state, T, h = solution.state, solution.transport, solution.state.h
    leaf = T.leaves[h.surface[T.leaves] == 1]
    B = np.where(h.surface[T.leaves] == 1, 1.0, 0.0)[:, None]
    # the expected irradiance: the mean of rho F(y -> patch) over cosine directions
    # from the centre, y where each meets the ceiling (200,000 stratified directions)
    u, v = (np.arange(200_000) + 0.5) / 200_000, np.random.default_rng(seed).random(200_000)
    d = np.stack([np.sqrt(u) * np.cos(2 * np.pi * v), np.sqrt(u) * np.sin(2 * np.pi * v),
                  np.sqrt(1 - u)], axis=1)
    y = d * (a / d[:, 2:])
    y = y[(np.abs(y[:, :2]) < half).all(axis=1)]
    F = point_to_polygon(y[:, None], np.tile([0.0, 0.0, -1.0], (len(y), 1)),
                         np.repeat(patch[None], len(y), axis=0))[:, 0]
    expected = 0.5 * F.sum() / len(u)

    def gathered(rays):
        state.config = replace(state.config, near_rays=rays)
        x = np.zeros((1, 3))
        return gathered_at(state, T, B, leaf, x, np.random.default_rng(seed))[0, 0] * np.pi / 0.5
    # 64 rays from each of 256 hit points, each reaching the patch with a chance of about
    # 0.3: a binomial standard error of 1.2% of the mean, 4% is over three of them
    assert_allclose(gathered(64), expected, rtol=0.04)
    assert gathered(0) < 0.01 * expected, "the ceiling leaf's mean hardly sees the patch"


def wall_foot(cam):
    """A 1 m wall (x = 0, rho 0.8) lit at its foot by a small light 0.2 m in front of it,
    facing it; behind the light a floor (rho 0.5, x from 0.2 to 1 m) that no light reaches
    directly, between them a black strip: the floor's light is the wall's, brightest at
    its foot, next to the floor."""
    wall = np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], float)
    floor = np.array([[0.2, 0, 0], [1, 0, 0], [1, 1, 0], [0.2, 1, 0]], float)
    strip = np.array([[0, 0, 0], [0.2, 0, 0], [0.2, 1, 0], [0, 1, 0]], float)
    light = np.array([[0.2, 0.4, 0.15], [0.2, 0.6, 0.15], [0.2, 0.6, 0.05], [0.2, 0.4, 0.05]],
                     float)
    return Scene("foot", (make_surface("light", [light], 0.0, 10.0),
                          make_surface("wall", [wall], 0.8), make_surface("floor", [floor], 0.5),
                          make_surface("strip", [strip], 0.0)), importance=(cam,))


@pytest.mark.parametrize("seed", [0, 1])
def test_corner_gather_takes_the_wall_foot_s_light_at_the_points_seen(seed):
    # the wall is one leaf (nothing refined): its mean radiosity is a fraction of what
    # the floor's rays see at its foot, and the gather from leaf means misses the floor's
    # light by a third; the corner gather takes the direct light at each ray's hit point
    cam = Camera("camera", np.array([0.9, 0.5, 0.6]), np.array([0.35, 0.5, 0.0]),
                 np.array([0.0, 0.0, 1.0]), 15.0, (16, 16))
    scene = wall_foot(cam)
    traced = trace_sensor(scene, cam, samples=256, seed=seed)
    gathered = {corner: solve(scene, method="hr", tol=1e9, seed=seed, indirect_rays=64,
                              corner_gather=corner).stats["sensors"]["camera"]["gathered"][0]
                for corner in (False, True)}
    # 64 rays a point into a bright strip a few rays wide: the gathered mean's own noise
    # over the 256 pixels is about 3% (seeds 0-1: -1.0%, +2.6%)
    assert abs(gathered[True] - traced.mean[0]) < SIGMAS * traced.stderr[0] + 0.03 * traced.mean[0]
    assert gathered[False] < 0.75 * traced.mean[0], "the leaf mean misses the wall's foot"


def test_smoothing_averages_within_a_surface_and_never_across():
    # two surfaces side by side, each a constant plus noise: smoothing keeps
    # each surface's level to the last pixel at the edge and cuts the noise
    rng = np.random.default_rng(3)
    key = np.repeat(np.arange(2), 20)[None].repeat(16, axis=0)
    level = np.where(key == 0, 1.0, 5.0)
    H = (level + rng.normal(0, 0.1, key.shape))[..., None]
    normal = np.broadcast_to([0.0, 0.0, 1.0], (*key.shape, 3))
    smooth = smooth_over_surfaces(H, key, normal, 3)[..., 0]
    assert_allclose(smooth, level, atol=0.15)  # no bleed: 5 - 1 would show at the edge
    assert np.std(smooth - level) < 0.3 * np.std(H[..., 0] - level)
    # a pixel facing elsewhere is its own surface
    turned = normal.copy()
    turned[:, :3] = [1.0, 0.0, 0.0]
    H[:, :3] = 9.0
    assert_allclose(smooth_over_surfaces(H, key, turned, 3)[:, :3, 0], 9.0)



@pytest.mark.parametrize("radius", [1, 3])
@pytest.mark.parametrize("reaching", [False, True])
def test_smoothing_passes_are_the_mean_over_alike_neighbours(radius, reaching):
    # the definition pixel by pixel: a row pass, then a column pass on its result, each
    # the mean over the pixels within the radius on that line with the same key (not -1),
    # a normal within _ALIKE and, with a reach, points no farther apart than the smaller
    # of the two pixels' reaches; a pixel with none keeps its value
    rng = np.random.default_rng(5)
    key = rng.integers(-1, 3, (7, 9))
    normal = np.where(rng.random((7, 9, 1)) < 0.8, [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    H = rng.random((7, 9, 2))
    points = np.stack([*np.meshgrid(np.arange(9.0), np.arange(7.0)), np.zeros((7, 9))], -1)
    reach = rng.uniform(0.5, 3.0, key.shape) if reaching else np.full(key.shape, np.inf)

    def one_pass(value, axis):
        out = value.copy()
        for i, j in np.ndindex(key.shape):
            line = np.arange(max((i, j)[axis] - radius, 0),
                             min((i, j)[axis] + radius + 1, key.shape[axis]))
            at = (line, np.full_like(line, j)) if axis == 0 else (np.full_like(line, i), line)
            alike = ((key[at] == key[i, j]) & (key[i, j] >= 0) & (normal[at] @ normal[i, j] > 0.9)
                     & (np.linalg.norm(points[at] - points[i, j], axis=1)
                        <= np.minimum(reach[at], reach[i, j])))
            if alike.any():
                out[i, j] = value[at][alike].mean(axis=0)
        return out
    # the same sums in another order: to rounding
    expected = one_pass(one_pass(H, 1), 0)
    assert_allclose(smooth_over_surfaces(H, key, normal, radius, points, reach), expected,
                    rtol=1e-12)
    if reaching:
        assert not np.allclose(smooth_over_surfaces(H, key, normal, radius), expected), \
            "the reach cuts some pairs"


def test_smoothing_keeps_a_corner_strip_apart():
    # a wall whose reflected light dips to 0.2 in the row of pixels next to a corner
    # (row 0, its points 0.5 from it), 1 elsewhere: each pixel's reach is half its rays'
    # harmonic mean distance, taken as 1.5 times its distance from the corner, so the
    # strip is averaged with nothing and the wall below not with it (the MGF cube's
    # ceiling junctions); without a reach the box mixes them
    rows = np.arange(12.0)
    key = np.zeros((12, 10), np.int64)
    normal = np.broadcast_to([0.0, 0.0, 1.0], (12, 10, 3))
    points = np.stack([*np.meshgrid(np.arange(10.0), rows + 0.5), np.zeros((12, 10))], -1)
    H = np.where(rows[:, None, None] < 1, 0.2, 1.0) * np.ones((12, 10, 1))
    reach = 0.5 * 1.5 * points[..., 1]
    assert_allclose(smooth_over_surfaces(H, key, normal, 3, points, reach), H, rtol=1e-12)
    blurred = smooth_over_surfaces(H, key, normal, 3)
    assert (blurred[0] > 0.7).all() and (blurred[1:3] < 0.9).all()


# The light of the antialiasing test: columns 10.45-40.05 and rows 8.45-38.05 of a
# 64 x 48 image, edges off the pixel centres (one ray per centre counts 30 x 30 pixels,
# 2.7% too many). Jittered cells miss a pixel's share by Bernoulli noise on the cells an
# edge crosses: at 2 x 2 cells per pixel its standard deviation is about 0.2% of the
# light's 876 pixels, so 1% is 5 of them.
LIGHT_COLUMNS, LIGHT_ROWS, WIDTH, HEIGHT = (10.45, 40.05), (8.45, 38.05), 64, 48


def light_square(columns, rows, width, height, facing=1):
    """A square light 2 m before a camera of width x height pixels, parallel to its image
    plane, over the pixel ``columns`` and ``rows`` (pixel units, exact: it is parallel to
    the image plane), its front towards the camera (``facing`` 1) or away (-1); nothing
    else. Returns the scene and its camera."""
    half = np.tan(np.radians(20.0))
    pixel = 2 * half / height  # a pixel's side on the image plane at distance 1
    (x0, x1), (y1, y0) = ((-half * width / height + np.array(columns) * pixel) * 2,
                          (half - np.array(rows) * pixel) * 2)
    light = np.array([[x0, y0, -2], [x1, y0, -2], [x1, y1, -2], [x0, y1, -2]], float)
    cam = Camera("camera", np.zeros(3), np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0]),
                 40.0, (width, height))
    surface = make_surface("light", [light if facing > 0 else light[::-1]], 0.0, 1.0)
    return Scene("light", (surface,), importance=(cam,)), cam


def light_in_view():
    """``light_square`` over LIGHT_COLUMNS x LIGHT_ROWS facing the camera. Returns the
    scene and the pixels it covers, its projection on the image plane over a pixel's area
    there."""
    scene, _ = light_square(LIGHT_COLUMNS, LIGHT_ROWS, WIDTH, HEIGHT)
    return scene, np.ptp(LIGHT_COLUMNS) * np.ptp(LIGHT_ROWS)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_light_covers_its_projected_area_in_the_pixels(seed):
    # the light (E = 1, black) alone: a pixel's radiance is E / pi times the share of
    # it the light covers, in the gathered image and in <S, B> (the importance's cells)
    scene, covered = light_in_view()
    sensor = solve(scene, method="hr", tol=1e9, seed=seed).stats["sensors"]["camera"]
    for value in (sensor["gathered"], sensor["image_mean"]):
        assert_allclose(np.array(value) * np.pi * WIDTH * HEIGHT, covered, rtol=0.01)
    centres = solve(scene, method="hr", tol=1e9, subpixels=1).stats["sensors"]["camera"]
    assert_allclose(np.array(centres["gathered"]) * np.pi * WIDTH * HEIGHT, 900.0, rtol=1e-9,
                    err_msg="one ray per pixel centre counts whole pixels")


# A thin light like the MGF cube's (a 1 m square seen edge-on, 7.4 pixels): columns
# 20.3-28.9 and rows 14.6-15.7, 9.46 pixels, every pixel it touches cut by an edge. At 2 x 2
# cells their shares were off by 7% of the light (standard deviation); at 16 x 16 cells in the
# pixels an edge crosses (``final_gather.edge_cells``) by about 0.3%, so 1% is 3 of them.
THIN_COLUMNS, THIN_ROWS = (20.3, 28.9), (14.6, 15.7)


@pytest.mark.parametrize("seed", range(5))
def test_a_thin_light_covers_its_projected_area_in_the_gathered_image(seed):
    scene, _ = light_square(THIN_COLUMNS, THIN_ROWS, WIDTH, HEIGHT)
    sensor = solve(scene, method="hr", tol=1e9, seed=seed).stats["sensors"]["camera"]
    assert_allclose(np.array(sensor["gathered"]) * np.pi * WIDTH * HEIGHT,
                    np.ptp(THIN_COLUMNS) * np.ptp(THIN_ROWS), rtol=0.01)


def test_edge_pixels_take_cells_by_contrast():
    # a 4 x 6 pixel image at 2 x 2 cells: surface 1 on the left, 2 on the right from column 3,
    # pixel (1, 3) cut by a step of the edge inside it
    s, (height, width) = 2, (4, 6)
    key = np.where(np.arange(width * s) < 3 * s, 1, 2) * np.ones((height * s, 1), np.int64)
    key[2, 6] = 1
    normal = np.broadcast_to([0.0, 0.0, 1.0], (*key.shape, 3)).reshape(-1, 3)
    dim = np.where(key == 1, 1.0, 1.5)
    bright = np.ones(key.shape)
    bright[2, 6] = 1e4
    # the right side 1.5 times the left: contrast 0.5 / 1.25 of the mean, m = ceil((0.4 *
    # 0.4 / 0.05)^(2/3)) = 3 in the pixels either side of the edge (on their border, between
    # their cells) and around the step; one cell 1e4 times the rest: 0.4 * 96 / 0.05 cells
    # (at most 16) around it, and none where nothing differs in value
    around_step, border = (slice(0, 3), slice(2, 5)), (slice(None), slice(2, 4))
    for value, cells, cut in ((dim, 3, (around_step, border)), (bright, 16, (around_step,))):
        m = edge_cells(key.ravel(), normal, value.ravel(), (height, width), s)
        expected = np.full((height, width), s)
        for where in cut:
            expected[where] = cells
        assert_array_equal(m, expected)
    # one surface facing two ways is cut too; one surface facing one way is not
    turned = normal.reshape(height * s, width * s, 3).copy()
    turned[:, 9:] = [1.0, 0.0, 0.0]
    one = np.ones(key.size, np.int64)
    m = edge_cells(one, turned.reshape(-1, 3), np.where(turned[..., 0] > 0, 9.0, 1.0).ravel(),
                   (height, width), s)
    assert (m[:, 3:] > s).all() and (m[:, :3] == s).all()
    assert (edge_cells(one, normal, np.ones(key.size), (height, width), s) == s).all()


def test_a_pixel_gathers_once_per_root_it_sees():
    # a 2 x 3 pixel image at 2 x 2 cells: pixel (0, 1) is cut by an edge (roots 4 and 5),
    # pixel (1, 2) half misses; every other pixel sees one root through all its cells
    s, (height, width) = 2, (2, 3)
    root = np.full((height * s, width * s), 4)
    root[0, 3], root[3, 5] = 5, -1
    stand = representatives(root.ravel(), (height, width), s, np.random.default_rng(0))

    def per_pixel(a):
        return a.reshape(height, s, width, s).transpose(0, 2, 1, 3).reshape(height, width, 4)
    cells, own, seen = (per_pixel(a) for a in (stand, np.arange(root.size), root.ravel()))
    for y in range(height):
        for x in range(width):
            for r in np.unique(seen[y, x]):
                group = seen[y, x] == r
                assert len(set(cells[y, x][group])) == 1, "one cell stands for a root's part"
                assert cells[y, x][group][0] in own[y, x][group], "one of the part's own cells"
    assert cells[0, 1][seen[0, 1] == 5] == own[0, 1][seen[0, 1] == 5], "alone on its root"
    # the cell drawn is uniform over the part's cells: over many draws each is taken
    draws = np.stack([representatives(np.zeros(16, np.int64), (2, 2), 2,
                                      np.random.default_rng(k))[0] for k in range(64)])
    assert set(draws) == {0, 1, 4, 5}
    # a 1 x 2 image: pixel 1's cells 2, 3, 6, 7 see roots 4, 5, 4, 4
    cut = np.array([4, 4, 4, 5, 4, 4, 4, 4])
    draws = np.stack([representatives(cut, (1, 2), 2, np.random.default_rng(k))
                      for k in range(64)])
    assert set(draws[:, 2]) == {2, 6, 7} and (draws[:, 3] == 3).all()


def test_object_sensor_gathered_is_rho_E_F_over_pi():
    # the receiver's mean radiance is rho E F / pi, F Howell's C-11; the gather takes
    # the light at 4,096 points stratified over it by exact point factors (no
    # occluder: V = 1), so only the stratified mean's error remains: 0.3% is ample
    rho, E = 0.5, 1.0
    scene = replace(analytic.parallel_squares(E=E, rho=rho),
                     importance=(ObjectImportance("receiver", ("receiver",)),))
    solution = solve(scene, method="hr")
    gathered = solution.stats["sensors"]["receiver"]["gathered"]
    assert_allclose(gathered, rho * E * analytic.F_PARALLEL_SQUARES / np.pi, rtol=3e-3)


@pytest.mark.parametrize("indirect_rays, stages", [(16, 2), (0, 1)])
def test_the_gather_bar_counts_each_point_once_per_stage(bar_counts, indirect_rays, stages):
    # an object's sensor is gathered at exactly object_points points: once over the links
    # and, with indirect rays, once more for the reflected light
    scene = replace(analytic.parallel_squares(E=1.0, rho=0.5),
                    importance=(ObjectImportance("receiver", ("receiver",)),))
    solve(scene, method="hr", object_points=256, indirect_rays=indirect_rays, progress=True)
    counts = bar_counts("final gather")
    assert counts[-1] == (256 * stages, 256 * stages)
    assert {total for _, total in counts} == {256 * stages}
    assert all(a <= b for (a, _), (b, _) in zip(counts, counts[1:])), "it only counts up"


def test_the_gather_bar_is_silent_without_progress(bar_counts):
    scene = replace(analytic.parallel_squares(E=1.0, rho=0.5),
                    importance=(ObjectImportance("receiver", ("receiver",)),))
    solve(scene, method="hr", object_points=256, progress=False)
    assert bar_counts("final gather") == []
