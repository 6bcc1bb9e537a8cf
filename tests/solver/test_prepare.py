"""Geometry preparation: cleaning counts, remeshing, quads kept."""
from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from numpy.testing import assert_allclose

from solver.errors import SceneError
from solver.geometry import area_normal
from solver.prepare import SurfaceReport, prepare_scene
from solver.scene import Scene, Surface
from solver.scene_loader import load_scene, make_surface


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
