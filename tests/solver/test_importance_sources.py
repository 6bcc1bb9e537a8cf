"""Direct importance from cameras, paths, volumes and objects (solver.importance_sources)."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import analytic, solve, visibility
from solver.cameras import camera_rays, path_cameras, pixel_jitter, pixel_means
from solver.errors import SceneError
from solver.geometry import random_points
from solver.hierarchy import roots_from_scene
from solver.path_tracing import trace_source
from solver.importance_sources import (
    combine_sources, direct_importance, locate, sensor_hits, trace_leaves)
from solver.scene import Camera, CameraPath, ObjectImportance, Scene, ViewVolume
from solver.scene_loader import make_surface
from solver.sensors import edge_hits
from solver.sources import ImportanceSource
from solver.visibility import Occluders


def square(z, x0=-1.0, x1=1.0, y0=-1.0, y1=1.0, up=True):
    """An axis-aligned rectangle in the plane z, facing +z (up) or -z."""
    quad = [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]
    return quad if up else quad[::-1]


def box_faces(lo, hi, inward=True):
    """The six faces of an axis-aligned box, fronts facing inwards (or outwards)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    faces = {}
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side, sign in ((lo, 1.0), (hi, -1.0)):
            corners = []
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = np.empty(3)
                p[axis], p[u], p[v] = side[axis], (lo, hi)[a][u], (lo, hi)[b][v]
                corners.append(p)
            normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
            want = sign if inward else -sign
            if normal[axis] * want < 0:
                corners = corners[::-1]
            faces[f"{'xyz'[axis]}{'-' if sign > 0 else '+'}"] = corners
    return faces


def build(surfaces, levels=2, importance=()):
    """Scene, hierarchy split ``levels`` times everywhere, triangles and occluders."""
    scene = Scene("test", tuple(surfaces), importance=tuple(importance))
    h, tris = roots_from_scene(scene)
    for _ in range(levels):
        h.split(h.leaves)
    return scene, h, tris, Occluders(tris.triangles)


def direct(source, scene, h, tris, occ, rng=None, combine="max"):
    """The direct importance S of one source on the leaves of ``h``, as a solve finds it."""
    return direct_importance(sensor_hits(source, scene, h, tris, occ, rng), h, combine)


def camera(eye, target, up=(0, 1, 0), fov=60.0, resolution=(16, 12), name="cam"):
    return Camera(name, np.asarray(eye, float), np.asarray(target, float),
                  np.asarray(up, float), fov, resolution)


def plane_hits(cam, z, x0=-1.0, x1=1.0, y0=-1.0, y1=1.0):
    """Analytic: which primary rays cross the rectangle at height z, with their margin."""
    origins, directions = camera_rays(cam)
    t = (z - origins[:, 2]) / directions[:, 2]
    p = origins + t[:, None] * directions
    margin = np.minimum.reduce([p[:, 0] - x0, x1 - p[:, 0], p[:, 1] - y0, y1 - p[:, 1]])
    return (t > 0) & (margin > 0), np.abs(margin)


def leaf_surface(h):
    return h.surface[h.leaves]


# ---------------------------------------------------------------- first hits


def test_first_hits_distance_miss_and_ray_count():
    _, _, tris, occ = build([make_surface("w", [square(0.0)], 0.5)], levels=0)
    prim, t = occ.first_hits(np.array([[0.2, 0.3, 2.0], [5.0, 5.0, 2.0]]),
                             np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]]))
    assert prim.dtype == np.int64 and t.dtype == np.float64
    assert prim[0] >= 0 and prim[1] == -1
    assert_allclose(t[0], 2.0, rtol=1e-6)
    assert occ.sensor_rays == 2 and occ.rays == 0  # counted apart from visibility rays


def test_first_hits_threaded_batches_match_one_call(monkeypatch):
    _, _, tris, occ = build([make_surface("w", [square(0.0)], 0.5)], levels=0)
    rng = np.random.default_rng(1)
    origins = np.c_[rng.uniform(-2, 2, (500, 2)), np.full(500, 1.0)]
    directions = np.tile([0.0, 0.0, -1.0], (500, 1))
    one = occ.first_hits(origins, directions)
    monkeypatch.setattr(visibility, "_THREAD_MIN_RAYS", 10)
    split = occ.first_hits(origins, directions)
    assert_array_equal(one[0], split[0])
    assert_array_equal(one[1], split[1])
    assert occ.sensor_rays == 1000


# ---------------------------------------------------------------- locate


def test_locate_finds_the_leaf_of_random_points_on_quads_and_triangles():
    rng = np.random.default_rng(7)
    wall = make_surface("wall", [square(0.0, 0, 2, 0, 1)], 0.5)
    tri = make_surface("tri", [[(0, 0, 1), (1, 0, 2), (0, 1, 3)]], 0.5)
    _, h, _, _ = build([wall, tri], levels=1)
    h.split(rng.choice(h.leaves, 5, replace=False))  # three levels, uneven depth
    assert h.level.max() == 2 and h.is_tri[h.leaves].any() and (~h.is_tri[h.leaves]).any()
    leaves = rng.choice(h.leaves, 40)
    points = random_points(h.vertices[leaves], 3, rng, shrink=1e-3).reshape(-1, 3)
    leaves = np.repeat(leaves, 3)
    roots = leaves.copy()
    while (h.parent[roots] >= 0).any():
        roots = np.where(h.parent[roots] >= 0, h.parent[roots], roots)
    assert_array_equal(locate(h, roots, points), leaves)


# ---------------------------------------------------------------- camera


def test_camera_normalisation_is_the_fraction_of_pixels_that_hit():
    scene, h, tris, occ = build([make_surface("wall", [square(0.0)], 0.5)])
    cam = camera((0.3, 0.1, 3.0), (0.3, 0.1, 0.0), resolution=(16, 12))
    hits, margin = plane_hits(cam, 0.0)
    assert margin.min() > 1e-4  # no pixel grazes an edge of the wall
    fraction = hits.mean()
    assert 0 < fraction < 1
    S = direct(cam, scene, h, tris, occ)
    assert S.shape == h.leaves.shape and S.dtype == np.float64
    assert_allclose(np.pi * (h.area[h.leaves] * S).sum(), fraction, rtol=1e-12)


def test_surfaces_behind_the_camera_get_no_importance():
    front = make_surface("front", [square(0.0)], 0.5)
    behind = make_surface("behind", [square(6.0, -5, 5, -5, 5, up=False)], 0.5)
    scene, h, tris, occ = build([front, behind])
    S = direct(camera((0, 0, 3.0), (0, 0, 0)), scene, h, tris, occ)
    assert (S[leaf_surface(h) == 1] == 0).all()
    assert (S[leaf_surface(h) == 0] > 0).any()


def test_back_of_a_one_sided_wall_gets_no_importance():
    near = make_surface("near", [square(0.0, -0.5, 0.5, -0.5, 0.5)], 0.5)  # faces +z
    far = make_surface("far", [square(5.0, -20, 20, -20, 20, up=False)], 0.5)
    scene, h, tris, occ = build([near, far])
    cam = camera((0, 0, -3.0), (0, 0, 0))
    S = direct(cam, scene, h, tris, occ)
    leaf = trace_leaves(h, tris, occ, *camera_rays(cam))[0]
    assert (leaf == -1).any()  # the pixels on the near wall's back see black
    assert (S[leaf_surface(h) == 0] == 0).all()
    assert (S[leaf_surface(h) == 1] > 0).any()
    assert_allclose(np.pi * (h.area[h.leaves] * S).sum(), (leaf >= 0).mean(), rtol=1e-12)


def test_back_of_a_two_sided_wall_is_its_reversed_root():
    wall = make_surface("wall", [square(0.0)], 0.5, two_sided=True)
    scene, h, tris, occ = build([wall])
    cam = camera((0.3, 0.1, -3.0), (0.3, 0.1, 0.0))
    S = direct(cam, scene, h, tris, occ)
    facing_camera = h.normal[h.leaves, 2] < 0  # the reversed copy faces -z
    assert facing_camera.any() and (~facing_camera).any()
    assert (S[~facing_camera] == 0).all()
    assert (S[facing_camera] > 0).any()
    assert_allclose(np.pi * (h.area[h.leaves] * S).sum(), plane_hits(cam, 0.0)[0].mean(),
                    rtol=1e-12)


def test_pixel_0_0_is_the_top_left():
    left = make_surface("left", [square(0.0, -5, 0, -5, 5)], 0.5)
    top_right = make_surface("top_right", [square(0.0, 0, 5, 0, 5)], 0.5)
    bottom_right = make_surface("bottom_right", [square(0.0, 0, 5, -5, 0)], 0.5)
    _, h, tris, occ = build([left, top_right, bottom_right], levels=1)
    cam = camera((0, 0, 3.0), (0, 0, 0), resolution=(8, 6))
    leaf = trace_leaves(h, tris, occ, *camera_rays(cam))[0].reshape(6, 8)
    assert (leaf >= 0).all()
    names = h.surface[leaf]
    assert (names[:, 0] == 0).all()  # first column: the left surface as seen
    assert names[0, -1] == 1 and names[-1, -1] == 2  # rows run top to bottom


def test_camera_rays_are_unit_and_span_the_vertical_fov():
    cam = camera((0, 0, 0), (0, 0, -1), fov=90.0, resolution=(4, 2))
    origins, d = camera_rays(cam)
    assert origins.shape == d.shape == (8, 3)
    assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    # rows of a 2-pixel-high image sit at +-tan(45 deg)/2 of the vertical half-height
    assert_allclose(d[:, 1] / -d[:, 2], np.repeat([0.5, -0.5], 4))
    assert_allclose(d[:4, 0] / -d[:4, 2], [-1.5, -0.5, 0.5, 1.5])


@pytest.mark.parametrize("subpixels", [2, 3])
def test_cells_tile_their_pixels(subpixels):
    # on the image plane (distance 1) a cell ray lands in its pixel's square, and a
    # pixel's cells average to its centre (centred cells); jittered ones stay in it
    cam = camera((0, 0, 0), (0, 0, -1), fov=90.0, resolution=(4, 2))
    centre = camera_rays(cam)[1]
    plane = lambda d: (d[:, :2] / -d[:, 2:])  # noqa: E731  (x, y) on the plane z = -1
    cells = plane(camera_rays(cam, subpixels)[1])
    assert_allclose(pixel_means(cells, cam, subpixels).reshape(-1, 2), plane(centre),
                    atol=1e-12)
    rng = np.random.default_rng(0)
    jittered = plane(camera_rays(cam, subpixels, pixel_jitter(cam, subpixels, rng))[1])
    pixel = 1.0  # a pixel's side on the plane: 2 tan(45 deg) / 2 rows
    offset = jittered.reshape(2, subpixels, 4, subpixels, 2) - plane(centre).reshape(
        2, 1, 4, 1, 2)
    assert (np.abs(offset) < pixel / 2).all()


@pytest.mark.parametrize("seed", range(4))
def test_a_light_of_a_few_pixels_takes_its_true_share_of_the_camera(seed):
    # 7.6 pixels of light (3.0 x 2.5): 2 x 2 jittered cells a pixel give it its share to
    # about 6%, its edge pixels' 16 x 16 stratified rays to about 0.3% (1%: three sigma)
    wall = make_surface("wall", [square(0.0, -5, 5, -5, 5)], 0.5)
    light = make_surface("light", [square(0.01, 0.13, 1.0, -0.07, 0.65)], 0.0, E=100.0)
    scene, h, tris, occ = build([wall, light])
    cam = camera((0, 0, 3.0), (0, 0, 0), resolution=(16, 12))
    rng = np.random.default_rng(seed)
    (frame,) = sensor_hits(cam, scene, h, tris, occ, None, 2, rng)
    frame = edge_hits(frame, cam, h, tris, occ, np.array([0.0, 100.0]), 2, rng)
    assert frame.edge is not None and frame.weight.min() == 0.0
    share = np.pi * h.area[h.leaves] * direct_importance([frame], h)
    # the light's image on the image plane at distance 1, over the image's area there
    half = np.tan(np.radians(30.0))
    true = (0.87 / 2.99) * (0.72 / 2.99) / (4 * half ** 2 * 16 / 12)
    assert_allclose(share.sum(), 1.0, rtol=1e-12)  # every ray sees the wall or the light
    assert_allclose(share[leaf_surface(h) == 1].sum(), true, rtol=0.01)


# ---------------------------------------------------------------- several cameras, paths


def test_max_of_coinciding_cameras_is_one_camera_and_sum_is_twice():
    scene, h, tris, occ = build([make_surface("wall", [square(0.0)], 0.5)])
    one = direct(camera((0.3, 0.1, 3.0), (0, 0, 0)), scene, h, tris, occ)
    other = direct(camera((0.3, 0.1, 3.0), (0, 0, 0), name="b"), scene, h, tris,
                              occ)
    assert_array_equal(combine_sources([one, other], "max"), one)
    assert_allclose(combine_sources([one, other], "sum"), 2 * one, rtol=1e-15)
    shifted = direct(camera((-0.5, 0.0, 2.0), (0, 0, 0)), scene, h, tris, occ)
    assert_array_equal(combine_sources([one, shifted], "max"), np.maximum(one, shifted))
    with pytest.raises(ValueError, match="combine"):
        combine_sources([one], "mean")


def test_path_with_equal_keyframes_is_one_camera():
    scene, h, tris, occ = build([make_surface("wall", [square(0.0)], 0.5)])
    eye, target = np.array([0.3, 0.1, 3.0]), np.zeros(3)
    cam = camera(eye, target, resolution=(8, 6))
    path = CameraPath("walk", np.array([eye, eye, eye]), np.array([target] * 3),
                      np.array([0.0, 1.0, 0.0]), 60.0, (8, 6), 4)
    one = direct(cam, scene, h, tris, occ)
    rng = np.random.default_rng(0)
    assert_allclose(direct(path, scene, h, tris, occ, rng, "max"), one, rtol=1e-15)
    assert_allclose(direct(path, scene, h, tris, occ, rng, "sum"), 4 * one,
                    rtol=1e-14)


def test_path_interpolation_passes_through_the_keyframes():
    eyes = np.array([[0.0, 0.0, 3.0], [1.0, 0.5, 2.5], [2.0, 0.0, 1.7], [2.5, 1.0, 1.0]])
    targets = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.3, 0.2, 0.0], [0.0, 0.0, 0.1]])
    path = CameraPath("walk", eyes, targets, np.array([0.0, 1.0, 0.0]), 45.0, (4, 3), 7)
    cams = path_cameras(path)
    assert [c.name for c in cams] == [f"walk[{i}]" for i in range(7)]
    assert_array_equal(np.array([c.eye for c in cams[::2]]), eyes)
    assert_array_equal(np.array([c.target for c in cams[::2]]), targets)
    # between keyframes the spline is smooth, not the chord: it bends with the neighbours
    chord = (eyes[1] + eyes[2]) / 2
    assert np.linalg.norm(cams[3].eye - chord) > 1e-3
    assert all(c.resolution == (4, 3) and c.fov == 45.0 for c in cams)


# ---------------------------------------------------------------- volumes, objects


ROOM = (0.0, 0.0, 0.0), (4.0, 3.0, 2.5)


def room_surfaces(inward=True):
    return [make_surface(name, [quad], 0.5) for name, quad in
            box_faces(*ROOM, inward=inward).items()]


def test_volume_in_a_closed_room_sees_everything():
    volume = ViewVolume("audience", np.array([1.0, 1.0, 0.5]), np.array([3.0, 2.0, 1.5]),
                        None, None, 2000)
    scene, h, tris, occ = build(room_surfaces(), importance=[volume])
    S = direct(volume, scene, h, tris, occ, np.random.default_rng(3))
    assert_allclose(np.pi * (h.area[h.leaves] * S).sum(), 1.0, rtol=1e-12)
    assert (S > 0).sum() > len(S) // 4  # the sphere of directions reaches every wall
    assert all((S[leaf_surface(h) == k] > 0).any() for k in range(6))


def test_volume_cone_never_sees_behind_the_viewers():
    volume = ViewVolume("stage", np.array([1.0, 1.0, 0.5]), np.array([3.0, 2.0, 1.5]),
                        np.array([1.0, 0.0, 0.0]), 30.0, 2000)
    scene, h, tris, occ = build(room_surfaces(), importance=[volume])
    S = direct(volume, scene, h, tris, occ, np.random.default_rng(4))
    names = [s.name for s in scene.surfaces]
    assert (S[leaf_surface(h) == names.index("x-")] == 0).all()
    assert (S[leaf_surface(h) == names.index("x+")] > 0).any()
    assert_allclose(np.pi * (h.area[h.leaves] * S).sum(), 1.0, rtol=1e-12)


def test_volume_is_reproducible_from_the_seed():
    volume = ViewVolume("v", np.array([1.0, 1.0, 0.5]), np.array([3.0, 2.0, 1.5]), None,
                        None, 300)
    scene, h, tris, occ = build(room_surfaces(), levels=1)
    a = direct(volume, scene, h, tris, occ, np.random.default_rng(5))
    b = direct(volume, scene, h, tris, occ, np.random.default_rng(5))
    assert_array_equal(a, b)


def test_object_importance_is_uniform_on_the_named_surfaces():
    obj = ObjectImportance("statue", ("y-", "z+"))
    scene, h, tris, occ = build(room_surfaces(), importance=[obj])
    S = direct(obj, scene, h, tris, occ, np.random.default_rng(0))
    names = [s.name for s in scene.surfaces]
    on = np.isin(leaf_surface(h), [names.index("y-"), names.index("z+")])
    assert (S[~on] == 0).all()
    assert_allclose(S[on], S[on][0], rtol=1e-15)
    assert_allclose(np.pi * (h.area[h.leaves] * S).sum(), 1.0, rtol=1e-12)


# ---------------------------------------------------------------- errors


def test_camera_that_sees_nothing_is_an_error():
    scene, h, tris, occ = build([make_surface("wall", [square(0.0)], 0.5)])
    away = camera((0, 0, 3.0), (0, 0, 6.0), name="lost")
    with pytest.raises(SceneError, match="'lost'.*sees nothing"):
        direct(away, scene, h, tris, occ, np.random.default_rng(0))


def test_camera_that_sees_only_backs_is_an_error():
    scene, h, tris, occ = build([make_surface("wall", [square(0.0, -9, 9, -9, 9)], 0.5)])
    with pytest.raises(SceneError, match="'under'.*only the backs"):
        direct(camera((0, 0, -3.0), (0, 0, 0), name="under"), scene, h, tris, occ)


def test_volume_outside_a_one_sided_box_is_an_error():
    volume = ViewVolume("outside", np.array([5.0, 0.0, 0.0]), np.array([6.0, 3.0, 2.5]),
                        None, None, 500)
    scene, h, tris, occ = build(room_surfaces(inward=True), levels=1)
    leaf = trace_leaves(h, tris, occ, np.array([[5.5, 1.5, 1.0]]), np.array([[-1.0, 0, 0]]))[0]
    assert_array_equal(leaf, [-1])  # the box's outside is the back of its walls
    with pytest.raises(SceneError, match="'outside'.*only the backs"):
        direct(volume, scene, h, tris, occ, np.random.default_rng(0))


def test_object_naming_an_unknown_surface_is_an_error():
    scene, h, tris, occ = build(room_surfaces(), levels=0)
    obj = ObjectImportance("statue", ("y-", "plinth"))
    with pytest.raises(SceneError, match="'statue'.*'plinth'"):
        direct(obj, scene, h, tris, occ, np.random.default_rng(0))


# ---------------------------------------------------------------- rendering


def test_the_camera_image_of_a_uniform_wall():
    scene, h, tris, occ = build([make_surface("wall", [square(0.0)], 0.5)])
    cam = camera((0.3, 0.1, 3.0), (0.3, 0.1, 0.0), resolution=(16, 12))
    B = np.tile([1.0, 2.0, 3.0], (len(h.leaves), 1))
    (frame,) = sensor_hits(cam, scene, h, tris, occ, None)
    image = frame.radiance(h, h.leaves, B).reshape(12, 16, 3)
    hits = plane_hits(cam, 0.0)[0].reshape(12, 16)
    assert_allclose(image[hits], np.tile([1.0, 2.0, 3.0], (hits.sum(), 1)) / np.pi,
                    rtol=1e-15)
    assert (image[~hits] == 0).all()


def test_the_camera_image_mean_is_the_camera_response():
    scene, h, tris, occ = build([make_surface("wall", [square(0.0)], 0.5)])
    cam = camera((0.3, 0.1, 3.0), (0.3, 0.1, 0.0), resolution=(16, 12))
    leaves = h.leaves
    B = np.c_[h.centroid[leaves, 0] + 2, h.centroid[leaves, 1] + 3]
    (frame,) = sensor_hits(cam, scene, h, tris, occ, None)
    S = frame.density(h)
    mean = frame.radiance(h, leaves, B).mean(axis=0)
    assert mean.shape == (2,)
    assert_allclose(mean, (h.area[leaves] * S) @ B, rtol=1e-12)


@pytest.mark.parametrize("near", [0.0, 0.05])
def test_near_plane_starts_the_pixel_rays_past_a_wall_just_in_front_of_the_eye(near):
    # RenderPark's office view puts the eye 1.1 cm behind a wall: OpenGL's near
    # plane clips that wall away, and so must ``near`` here
    cam = Camera("c", np.array([0.0, 0.0, -0.01]), np.array([0.0, 0.0, 1.0]),
                 np.array([0.0, 1.0, 0.0]), 40.0, (8, 6), near)
    origins, directions = camera_rays(cam)
    assert_allclose((origins - cam.eye) @ np.array([0.0, 0.0, 1.0]), near, atol=1e-12)
    assert_allclose(np.cross(origins - cam.eye, directions), 0.0, atol=1e-12)  # on the rays
    wall = make_surface("wall", [square(0.0, up=False)], 0.5)
    far = make_surface("far", [square(1.0, x0=-5, x1=5, y0=-5, y1=5, up=False)], 0.5)
    scene, h, tris, occ = build([wall, far], levels=0)
    seen = h.surface[trace_leaves(h, tris, occ, origins, directions)[0]]
    assert_array_equal(seen, 1 if near else 0)


# ---------------------------------------------------------------- a new source type


@dataclass(frozen=True)
class Pencil(ImportanceSource):
    """Parallel rays straight down from the unit square at height z: a source type written
    here alone, and solved with."""

    name: str
    z: float

    kind: ClassVar[str] = "pencil"
    label: ClassVar[str] = "pencil"
    seen_field: ClassVar[str] = "z"

    def sense(self, scene, trace, rng, pixel_rays):
        x, y = np.meshgrid(*2 * [(np.arange(8) + 0.5) / 8])
        origins = np.c_[x.ravel(), y.ravel(), np.full(x.size, self.z)]
        return [trace(origins, np.tile([0.0, 0.0, -1.0], (x.size, 1)))]


def test_a_source_type_is_written_in_one_place():
    """Nothing in the solver names the source types: a new one needs no change there."""
    base = analytic.parallel_squares()
    scene = replace(base, importance=(Pencil("p", 0.5),))
    solution = solve(scene, method="importance", progress=False)
    sensor = solution.stats["sensors"]["p"]
    receiver = solution.surface == [s.name for s in scene.surfaces].index("receiver")
    radiance = solution.B[receiver].mean(axis=1) / np.pi
    # every ray lands on the receiver: <S, B> is a mean of its leaves' radiance
    assert sensor["type"] == "pencil"
    assert radiance.min() <= np.mean(sensor["direct"]) <= radiance.max()
    # it offers no view and draws nothing until it says so; the path tracer names its kind
    assert Pencil("p", 0.5).cameras() == {} and Pencil("p", 0.5).overlay(1.0) is None
    with pytest.raises(ValueError, match="no path tracer .* kind 'pencil'"):
        trace_source(scene, Pencil("p", 0.5))
    with pytest.raises(SceneError, match="sees nothing") as error:
        solve(replace(base, importance=(Pencil("p", -0.5),)), method="importance",
              progress=False)
    assert "'z'" in str(error.value)
