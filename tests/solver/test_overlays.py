"""Each importance source type describes its overlay and its cameras (solver.overlays)."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver.cameras import FRUSTUM_LENGTH, PATH_FRUSTUM_LENGTH, frustum, path_cameras
from solver.overlays import SHAPES, arrow_lines, box_lines, polyline
from solver.scene import AXIS_LENGTH, Camera, CameraPath, ObjectImportance, ViewVolume

UP = np.array([0.0, 0.0, 1.0])


def camera(eye=(0.0, -2.0, 0.5), target=(0.0, 0.0, 0.5), fov=90.0, resolution=(2, 1)):
    return Camera("cam", np.array(eye), np.array(target), UP, fov, resolution)


def path(frames):
    eyes = np.array([(-1.0, -2.0, 0.5), (0.0, -2.5, 0.8), (1.0, -2.0, 0.5)])
    return CameraPath("walk", eyes, np.zeros((3, 3)), UP, 50.0, (8, 6), frames)


def lengths(lines):
    """(s,) float64, m: the length of each segment."""
    ends = lines.points[lines.segments]
    return np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)


def test_a_frustum_spans_the_field_of_view_and_aspect():
    # fov 90, 2 x 1 pixels, looking along +y at distance 1: the image is 4 wide, 2 high
    lines = frustum(camera(), 1.0)
    eye, corners = lines.points[0], lines.points[1:5]
    assert_allclose(corners - eye, [[-2, 1, 1], [2, 1, 1], [2, 1, -1], [-2, 1, -1]],
                    atol=1e-12)  # exact up to the rounding of tan(45 degrees)
    # the up tick sits above the top edge (z = 1 above the eye's height)
    assert (lines.points[5:, 2] >= eye[2] + 1 - 1e-12).all()
    assert lines.points[6, 2] == pytest.approx(eye[2] + 1.35, abs=1e-12)
    # four edges from the eye, the rectangle, the tick: 11 segments, all of positive length
    assert len(lines.segments) == 11 and (lengths(lines) > 0).all()
    assert lines.camera.name == "cam"


def test_a_camera_offers_itself_and_draws_its_frustum_scaled_to_the_scene():
    cam = camera()
    assert list(cam.cameras()) == ["cam"] and cam.cameras()["cam"] is cam
    overlay = cam.overlay(8.0)
    assert overlay.shape == "frusta" and overlay.surfaces == ()
    (lines,) = overlay.lines
    # the image rectangle is FRUSTUM_LENGTH of the scene in front of the eye
    forward = np.array([0.0, 1.0, 0.0])
    assert_allclose((lines.points[1:5] - cam.eye) @ forward, FRUSTUM_LENGTH * 8.0, rtol=1e-12)


@pytest.mark.parametrize("frames, drawn", [(1, [0]), (2, [0, 1]), (9, [0, 4, 8])])
def test_a_path_draws_frusta_at_its_ends_and_middle_and_the_curve_of_its_eyes(frames, drawn):
    walk = path(frames)
    cams = path_cameras(walk)
    assert list(walk.cameras()) == [f"walk[{i}]" for i in range(frames)]
    assert_array_equal([c.eye for c in walk.cameras().values()], [c.eye for c in cams])
    overlay = walk.overlay(10.0)
    frusta = [part for part in overlay.lines if part.camera is not None]
    assert [c.name for c in (part.camera for part in frusta)] == [f"walk[{k}]" for k in drawn]
    assert_allclose([part.points[0] for part in frusta], [cams[k].eye for k in drawn])
    assert_allclose([(part.points[1:5] - part.points[0]) @ (c.target - c.eye)
                     / np.linalg.norm(c.target - c.eye) for part, c in
                     zip(frusta, (cams[k] for k in drawn))], PATH_FRUSTUM_LENGTH * 10.0,
                    rtol=1e-12)
    curves = [part for part in overlay.lines if part.camera is None]
    assert len(curves) == (frames > 1)
    if frames > 1:
        assert_array_equal(curves[0].points, [c.eye for c in cams])
        assert len(curves[0].segments) == frames - 1


def test_box_lines_are_the_twelve_edges_of_the_box():
    lo, hi = np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 7.0])
    lines = box_lines(lo, hi)
    # every corner, once; four edges along each axis, each as long as the box is along it
    assert_array_equal(np.unique(lines.points, axis=0).shape, (8, 3))
    assert_allclose(np.sort(lengths(lines)), np.repeat([1.0, 2.0, 4.0], 4))
    assert len({tuple(sorted(s)) for s in lines.segments.tolist()}) == 12
    assert ((lines.points == lo) | (lines.points == hi)).all()


def test_a_volume_draws_its_box_and_its_cone_axis():
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([2.0, 2.0, 1.0])
    volume = ViewVolume("seats", lo, hi, np.array([0.0, 3.0, 0.0]), 30.0, 10)
    overlay = volume.overlay(4.0)
    assert overlay.shape == "box" and volume.cameras() == {}
    box, arrow = overlay.lines
    assert_array_equal(box.points, box_lines(lo, hi).points)
    # the shaft: from the box's centre along the unit direction, AXIS_LENGTH of the scene
    assert_allclose(arrow.points[:2], [[1.0, 1.0, 0.5], [1.0, 1.0 + AXIS_LENGTH * 4.0, 0.5]],
                    atol=1e-12)
    undirected = ViewVolume("all", lo, hi, None, None, 10).overlay(4.0)
    assert len(undirected.lines) == 1


def test_an_arrow_head_is_symmetric_about_its_shaft():
    lines = arrow_lines(np.zeros(3), np.array([0.0, 0.0, 1.0]), 2.0)
    tip = lines.points[1]
    assert_allclose(tip, [0, 0, 2.0])
    heads = lines.points[2:] - tip
    assert_allclose(heads.sum(axis=0), [0, 0, -1.0], atol=1e-12)  # 2 x a quarter of 2, back
    assert_allclose(np.linalg.norm(heads, axis=1), np.hypot(0.5, 0.24))


def test_an_object_draws_the_outline_of_its_surfaces():
    obj = ObjectImportance("statue", ("head", "base"))
    overlay = obj.overlay(1.0)
    assert overlay.shape == "outline" and overlay.lines == ()
    assert overlay.surfaces == ("head", "base")
    assert obj.cameras() == {}
    assert {t.overlay(1.0).shape for t in (camera(), path(3), obj)} <= set(SHAPES)


def test_polyline_joins_consecutive_points():
    lines = polyline(np.arange(12.0).reshape(4, 3))
    assert_array_equal(lines.segments, [[0, 1], [1, 2], [2, 3]])


@pytest.mark.parametrize("module", ["overlays", "sources", "cameras", "scene"])
def test_the_overlay_descriptions_draw_nothing(module):
    """The source types describe their overlays as arrays: none of their modules imports
    the drawing libraries (the pictures, ``hradviz.plotting``, turn them into meshes)."""
    import ast
    from pathlib import Path

    import solver

    tree = ast.parse((Path(solver.__file__).parent / f"{module}.py").read_text())
    names = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
             for alias in node.names}
    names |= {node.module for node in ast.walk(tree)
              if isinstance(node, ast.ImportFrom) and node.module}
    assert not {n for n in names if n.split(".")[0] in ("pyvista", "vtk", "vtkmodules")}
