"""Geometry preparation: cleaning counts, remeshing, quads kept, hovering outlines cut in."""
from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from numpy.testing import assert_allclose, assert_array_equal

from solver import solve
from solver.audit import power_ledger
from solver.config import SolverConfig
from solver.errors import SceneError
from solver.geometry import area_normal, random_points
from solver.hierarchy import roots_from_scene
from solver.prepare import SurfaceReport, prepare_scene
from solver.scene import Scene, Surface
from solver.scene_loader import load_scene, make_surface
from solver.visibility import Occluders


def mesh_scene(vertices, faces, remesh=None):
    """A scene of one mesh surface 'm' with triangles (k, 3)."""
    faces = np.asarray(faces, dtype=np.int64)
    surface = Surface("m", np.full(3, 0.5), np.zeros(3), False, np.asarray(vertices, float),
                      np.concatenate([faces, faces[:, 2:]], axis=1), remesh)
    return Scene("s", (surface,))


def edge_lengths(surface):
    """(k, 3) edge lengths of a triangle-only surface."""
    v = surface.vertices[surface.faces[:, :3]]
    return np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2)


def test_cleaning_removes_and_counts_each_defect():
    # Two unit squares side by side, each two triangles; vertex 6 repeats vertex 4.
    vertices = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0],
                [1, 1, 0],   # a duplicate of vertex 4
                [9, 9, 9]]   # no face uses it
    faces = [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 6],
             [0, 1, 4],      # a duplicate face
             [0, 1, 2]]      # collinear: a null face
    prepared, [report] = prepare_scene(mesh_scene(vertices, faces))
    assert report == SurfaceReport("m", faces_before=6, faces_after=4, vertices_before=8,
                                   vertices_after=6, merged_vertices=1, duplicate_faces=1,
                                   null_faces=1, unreferenced_vertices=1)
    surface = prepared.surfaces[0]
    assert len(np.unique(surface.vertices, axis=0)) == len(surface.vertices) == 6
    area, normal = area_normal(surface.vertices[surface.faces])
    assert area.sum() == pytest.approx(2.0) and area.min() > 0
    assert_allclose(normal, np.tile([0, 0, 1], (4, 1)))
    assert str(report) == ("m: faces 6 -> 4, vertices 8 -> 6: merged 1 close vertex, removed "
                           "1 duplicate face, removed 1 null face, removed 1 unreferenced vertex")


def test_remesh_gives_triangles_of_the_target_length_and_the_same_area():
    square = make_surface("square", [[(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]], 0.5,
                          remesh=0.1)
    prepared, [report] = prepare_scene(Scene("s", (square,)))
    surface = prepared.surfaces[0]
    assert (surface.faces[:, 3] == surface.faces[:, 2]).all()
    mean = edge_lengths(surface).mean()
    assert mean == pytest.approx(0.1, rel=0.3), (
        f"mean edge {mean:.4f} m: isotropic remeshing only approximates its target length")
    area, normal = area_normal(surface.vertices[surface.faces])
    assert area.sum() == pytest.approx(1.0, rel=1e-9)
    assert_allclose(normal, np.tile([0, 0, 1], (len(area), 1)), atol=1e-12)
    assert report.remesh == 0.1 and report.faces_after == len(surface.faces) > 50
    assert "remeshed to 0.1 m edges" in str(report)


def cube_faces():
    """The 6 outward quads of the unit cube, as vertex lists."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return [corners[q] for q in quads]


def cycles(surface):
    """Each face as its corners' coordinates, rotated to start at its smallest corner."""
    faces = []
    for corners in surface.vertices[surface.faces].tolist():
        k = corners.index(min(corners))
        faces.append(corners[k:] + corners[:k])
    return sorted(faces)


def test_quads_of_inline_polygons_stay_quads():
    box = make_surface("box", cube_faces(), 0.5)
    prepared, [report] = prepare_scene(Scene("s", (box,)))
    surface = prepared.surfaces[0]
    assert surface.faces.shape == (6, 4) and (surface.faces[:, 3] != surface.faces[:, 2]).all()
    assert str(report) == "box: faces 6 -> 6, vertices 8 -> 8: unchanged"
    assert cycles(surface) == cycles(box), "the same quads, in the same orientation"


def test_a_surface_of_only_degenerate_faces_is_an_error():
    flat = mesh_scene([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]).surfaces[0]
    scene = Scene("s", (flat, make_surface("ok", [[(0, 0, 0), (1, 0, 0), (0, 1, 0)]], 0.5)))
    with pytest.raises(SceneError, match=r"<code>: surface 'm': all 1 faces have zero area"):
        prepare_scene(scene)


def test_degenerate_faces_of_a_mesh_file_are_removed_and_reported(tmp_path):
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 0, 0]], dtype=float)
    pv.PolyData(points, faces=[3, 0, 1, 2, 3, 0, 1, 3]).save(tmp_path / "m.ply")
    (tmp_path / "s.toml").write_text('[scene]\nname = "s"\n[[surface]]\nname = "m"\n'
                                     'reflectance = 0.5\nmesh = "m.ply"\n')
    scene = load_scene(tmp_path / "s.toml")
    prepared, [report] = prepare_scene(scene)
    assert len(scene.surfaces[0].faces) == 2 and len(prepared.surfaces[0].faces) == 1
    assert (report.null_faces, report.unreferenced_vertices) == (1, 1)


def test_an_isolated_fold_is_undone_by_an_edge_flip():
    grid = pv.Plane(i_resolution=4, j_resolution=4).triangulate()
    vertices = np.array(grid.points, dtype=float)
    vertices[np.argmin(np.linalg.norm(vertices, axis=1))] += [-0.05, -0.22, 0]
    scene = mesh_scene(vertices, grid.regular_faces)
    assert (area_normal(vertices[scene.surfaces[0].faces])[1][:, 2] < 0).sum() == 1, "one fold"
    prepared, [report] = prepare_scene(scene)
    surface = prepared.surfaces[0]
    assert report.folded_faces == 2 and len(surface.faces) == len(scene.surfaces[0].faces)
    assert (area_normal(surface.vertices[surface.faces])[1][:, 2] > 0).all()


# A hovering face's reach: the panels below are 1 cm over a floor with sides of 0.4-0.6 m.
HOVER = SolverConfig.hover
FLOOR = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], float)
PANELS = {
    "a square inside": [[[0.55, 0.65, 0.01], [1.15, 0.65, 0.01], [1.15, 1.25, 0.01],
                         [0.55, 1.25, 0.01]]],
    "a triangle inside": [[[0.3, 0.3, 0.01], [0.9, 0.4, 0.01], [0.5, 0.8, 0.01]]],
    "a turned square over the edge": [[[1.7, 1.0, 0.01], [2.1, 1.3, 0.01], [1.8, 1.7, 0.01],
                                       [1.4, 1.4, 0.01]]],
    "a square facing the floor": [[[0.55, 1.25, 0.01], [1.15, 1.25, 0.01],
                                   [1.15, 0.65, 0.01], [0.55, 0.65, 0.01]]],
    "two overlapping squares": [[[0.5, 0.5, 0.01], [1.1, 0.5, 0.01], [1.1, 1.1, 0.01],
                                 [0.5, 1.1, 0.01]],
                                [[0.8, 0.7, 0.02], [1.3, 0.9, 0.02], [1.1, 1.4, 0.02],
                                 [0.6, 1.2, 0.02]]],
}


def inside(poly, points):
    """(k, n) bool: whether each xy point (n, 3) lies in each convex polygon (k, 4, 3) of
    the z = 0 plane (counter-clockwise from above or below), 1e-9 m in from its edges."""
    edge = np.roll(poly, -1, axis=1) - poly
    side = (edge[:, :, None, 0] * (points[None, None, :, 1] - poly[:, :, None, 1])
            - edge[:, :, None, 1] * (points[None, None, :, 0] - poly[:, :, None, 0]))
    length = np.linalg.norm(edge, axis=2)[:, :, None]
    real = length > 0
    turn = np.sign(area_normal(poly)[1][:, 2])[:, None, None]
    return np.where(real, turn * side > 1e-9 * length, True).all(axis=1)


def imprinted_floor(panels, hover=HOVER):
    """The floor's faces (k, 4, 3) prepared with ``panels`` hovering over it."""
    surfaces = (make_surface("floor", [FLOOR], 0.5),
                *(make_surface(f"panel{i}", [p], 0.5) for i, p in enumerate(panels)))
    prepared, _ = prepare_scene(Scene("panels", surfaces), hover=hover)
    floor = prepared.surfaces[0]
    return floor.vertices[floor.faces]


@pytest.mark.parametrize("name", PANELS)
def test_a_hovering_face_cuts_the_face_behind_it_along_its_outline(name):
    panels = np.array(PANELS[name], float)
    faces = imprinted_floor(panels)
    assert len(faces) > 1
    area, normal = area_normal(faces)
    # the pieces are planar convex polygons facing up that tile the floor: its area to
    # rounding, and every point of it in exactly one of them
    assert_allclose(area.sum(), 4.0, rtol=1e-12)
    assert_allclose(normal, np.tile([0.0, 0.0, 1.0], (len(faces), 1)), atol=1e-12)
    assert_allclose(faces[..., 2], 0.0, atol=1e-15)
    points = np.column_stack([np.random.default_rng(0).random((20000, 2)) * 2, np.zeros(20000)])
    holder = inside(faces, points)
    assert_array_equal(holder.sum(axis=0), 1)
    # no piece straddles an outline: a point is under a panel just when the centroid
    # of the piece holding it is
    centroid = faces.mean(axis=1)
    under = inside(panels, points).any(axis=0)
    under_piece = inside(panels, centroid).any(axis=0)
    assert_array_equal(under_piece[np.argmax(holder, axis=0)], under)
    assert under.any()


@pytest.mark.parametrize("name, panel", [
    ("beyond its reach", [[0.5, 0.5, 0.2], [1.1, 0.5, 0.2], [1.1, 1.1, 0.2], [0.5, 1.1, 0.2]]),
    ("behind the floor", [[0.5, 0.5, -0.01], [1.1, 0.5, -0.01], [1.1, 1.1, -0.01],
                          [0.5, 1.1, -0.01]]),
    ("lying on it", [[0.5, 0.5, 0], [1.1, 0.5, 0], [1.1, 1.1, 0], [0.5, 1.1, 0]]),
    ("tilted", [[0.5, 0.5, 0.01], [1.1, 0.5, 0.01], [1.1, 1.1, 0.3], [0.5, 1.1, 0.3]]),
    ("beside it", [[2.5, 0.5, 0.01], [3.1, 0.5, 0.01], [3.1, 1.1, 0.01], [2.5, 1.1, 0.01]]),
    # its outline holds the whole floor: a copy of it, or of a stack of copies, cuts nothing
    ("over all of it", [[-0.1, -0.1, 0.01], [2.1, -0.1, 0.01], [2.1, 2.1, 0.01],
                        [-0.1, 2.1, 0.01]]),
])
def test_a_face_that_does_not_hover_over_another_leaves_it_whole(name, panel):
    assert_array_equal(imprinted_floor([panel]), imprinted_floor([panel], hover=0.0))


def hidden_power(solution, tris, points=16):
    """(c,) float64, W: what the leaves send from their parts under a face within 5 cm."""
    h, rng = solution.hierarchy, np.random.default_rng(0)
    x = random_points(h.vertices[solution.leaves], points, rng, shrink=1e-6)
    n = np.repeat(h.normal[solution.leaves], points, axis=0)
    _, t = Occluders(tris.triangles).first_hits(x.reshape(-1, 3) + 1e-6 * n, n)
    hidden = (t < 0.05).reshape(len(solution.leaves), points).mean(axis=1)
    return (solution.area[:, None] * solution.B * hidden[:, None]).sum(axis=0)


def test_leaves_under_a_hovering_panel_do_not_send_its_share_into_its_back():
    # a 0.6 m panel 1 cm over a 2 m floor under a light: the floor's leaves that straddle
    # its outline spread their radiosity over the hidden part too, and send that part's
    # share into the panel's black back (1.9% of the floor's power at hr 1e-3). Cut along
    # the outline, the part under the panel is lit through the 1 cm gap alone
    panel = PANELS["a square inside"][0]
    light = np.array([[0.8, 0.8, 1.5], [0.8, 1.2, 1.5], [1.2, 1.2, 1.5], [1.2, 0.8, 1.5]])
    scene = Scene("panel", (make_surface("floor", [FLOOR], 0.5),
                            make_surface("panel", [panel], 0.5),
                            make_surface("light", [light], 0.0, 100.0)))
    _, tris = roots_from_scene(prepare_scene(scene)[0])
    sent, backs = {}, {}
    for hover in (0.0, HOVER):
        solution = solve(scene, method="hr", tol=1e-3, hover=hover)
        on = solution.surface == 0
        sent[hover] = hidden_power(solution, tris) / (
            solution.area[on, None] * solution.B[on]).sum(axis=0)
        ledger = power_ledger(solution, rays=256, seed=1)
        backs[hover] = ledger.onto_backs / ledger.emitted
        # emitted = absorbed + escaped + onto backs - added + reciprocity, to the residual
        assert_allclose(ledger.balance(), 0.0, atol=1e-5 * ledger.emitted.max())
    assert (sent[0.0] > 0.015).all(), "without the cut the floor leaks into the back"
    # what the gap lets in: a share of the floor's power 20 times smaller (0 measured:
    # no link of the pieces under the panel sees the light past its edge)
    assert (sent[HOVER] < 0.05 * sent[0.0]).all()
    # the books: 0.29% of the emitted power onto backs, 0.07% once cut (what is left
    # goes onto the light's black back, which the floor and the panel's front see)
    assert (backs[HOVER] < 0.3 * backs[0.0]).all()
