"""Faces read from OBJ and PLY files are checked as inline polygons are: a bow-tie, whose two
loops' areas cancel, is an error wherever it comes from (it used to load from an OBJ as a fan
of twice its area), while a degenerate face is still kept for ``prepare_scene`` to remove."""
from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from numpy.testing import assert_allclose

from solver.errors import SceneError
from solver.geometry import area_normal
from solver.scene_loader import load_scene

MTL = "newmtl white\nKd 0.5 0.5 0.5\n"
#: The corners of a unit square in the order 0, 2, 1, 3: a bow-tie of zero net area.
BOWTIE = [(0, 0, 0), (1, 1, 0), (1, 0, 0), (0, 1, 0)]


def obj(tmp_path, points, faces):
    """An OBJ of ``points`` and ``faces`` (1-based index lists), material 'white'."""
    (tmp_path / "m.mtl").write_text(MTL)
    lines = ["mtllib m.mtl", *(f"v {x} {y} {z}" for x, y, z in points), "usemtl white",
             *("f " + " ".join(map(str, f)) for f in faces)]
    path = tmp_path / "scene.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_an_obj_bowtie_is_an_error_naming_its_line(tmp_path):
    path = obj(tmp_path, BOWTIE, [[1, 2, 3, 4]])
    with pytest.raises(SceneError, match=r"surface 'white': field 'f': the face on line 7 "
                                         r"crosses itself: its loops' areas cancel"):
        load_scene(path)


def test_the_same_bowtie_inline_is_an_error_too(tmp_path):
    (tmp_path / "s.toml").write_text(
        '[scene]\nname = "s"\n[[surface]]\nname = "white"\nreflectance = 0.5\n'
        f"polygons = [{[list(p) for p in BOWTIE]}]\n")
    with pytest.raises(SceneError, match="field 'polygons': polygon 0 has zero area"):
        load_scene(tmp_path / "s.toml")


def test_a_ply_bowtie_through_a_toml_mesh_is_an_error(tmp_path):
    pv.PolyData(np.array(BOWTIE, float), faces=[4, 0, 1, 2, 3]).save(tmp_path / "bow.ply")
    (tmp_path / "s.toml").write_text('[scene]\nname = "s"\n[[surface]]\nname = "white"\n'
                                     'reflectance = 0.5\nmesh = "bow.ply"\n')
    with pytest.raises(SceneError, match=r"surface 'white': field 'mesh': face 0 crosses itself"):
        load_scene(tmp_path / "s.toml")


def test_degenerate_and_simple_mesh_faces_still_load(tmp_path):
    # a unit square, a zero-area sliver (three collinear points) and an L-shaped hexagon
    points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (3, 0, 0), (4, 0, 0),
              (0, 0, 1), (2, 0, 1), (2, 1, 1), (1, 1, 1), (1, 2, 1), (0, 2, 1)]
    path = obj(tmp_path, points, [[1, 2, 3, 4], [5, 6, 7], [8, 9, 10, 11, 12, 13]])
    (white,) = load_scene(path).surfaces
    area = area_normal(white.vertices[white.faces])[0]
    # square 1, sliver 0 (kept, for prepare_scene), L-shape 3 (2 x 2 less a unit square)
    assert_allclose(area.sum(), 4.0, rtol=1e-12)
    assert (area == 0).sum() == 1
