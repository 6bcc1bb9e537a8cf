"""The MGF reader: contexts, colours, transforms, includes, primitives, errors, real scenes."""
from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver.errors import SceneError
from solver.geometry import area_normal
from solver.mgf import (LUMINOUS_EFFICACY, MAX_INCLUDE_DEPTH, MAX_INCLUDES, MAX_REFLECTANCE,
                        RGB_LUMINANCE, SEGMENTS, MGFWarning, load_mgf, mgf_geometry, read_mgf)
from solver.scene_loader import load_scene

GREY = "m grey =\n\tc\n\t\tcxy 0.3333 0.3333\n\trd 0.6\n"
SQUARE = "v a =\n\tp 0 0 0\nv b =\n\tp 1 0 0\nv c =\n\tp 1 1 0\nv d =\n\tp 0 1 0\n"


def write(folder, text, name="scene.mgf"):
    """Write MGF ``text`` to ``folder/name`` (folders made as needed); returns the path."""
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def load(folder, text, **options):
    return load_mgf(write(folder, text), **options)


def surface(scene, name):
    return next(s for s in scene.surfaces if s.name == name)


def corners(s):
    """(k, 4, 3) vertices of the faces of a surface."""
    return s.vertices[s.faces]


def area(s):
    return float(area_normal(corners(s))[0].sum())


def volume(s):
    """Signed volume enclosed by a closed surface: > 0 when its faces face outward."""
    a, normal = area_normal(corners(s))
    centre = corners(s).mean(axis=1)  # on each (planar) face's plane
    return float((a * np.einsum("ki,ki->k", centre, normal)).sum() / 3)


def sorted_points(points):
    points = np.round(np.asarray(points, float), 9) + 0.0
    return points[np.lexsort(points.T[::-1])]


# --- Materials and colour ----------------------------------------------------------------------


def test_grey_unit_square_has_rd_in_every_channel(tmp_path):
    scene = load(tmp_path, GREY + SQUARE + "f a b c d\n")
    (floor,) = scene.surfaces
    assert floor.name == "grey" and scene.name == "scene"
    assert_allclose(floor.rho, 0.6, atol=1e-3)  # 0.3333 is not quite 1/3
    assert_allclose(floor.E, 0.0)
    assert not floor.two_sided
    assert floor.faces.tolist() == [[0, 1, 2, 3]]
    assert_allclose(floor.vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    a, normal = area_normal(corners(floor))
    assert_allclose(a, [1.0])
    assert_allclose(normal, [[0, 0, 1]])


def test_coloured_reflectance_has_the_luminance_rd(tmp_path):
    text = ("m green =\n\tc\n\t\tcxy 0.30 0.60\n\trd 0.3\n" + SQUARE + "f a b c d\n"
            "m blue =\n\tc\n\t\tcxy 0.15 0.06\n\trd 0.5\nf a b c d\n")
    scene = load(tmp_path, text)
    green, blue = surface(scene, "green"), surface(scene, "blue")
    assert_allclose(green.rho, [0, 0.3 / RGB_LUMINANCE[1], 0], atol=1e-9)
    assert_allclose(RGB_LUMINANCE @ green.rho, 0.3)
    # The blue primary at luminance 0.5 would need B = 7.6: clipped.
    assert_allclose(blue.rho, [0, 0, MAX_REFLECTANCE], atol=1e-9)


def test_emittance_in_lumens_becomes_watts(tmp_path):
    text = (SQUARE + f"m lamp =\n\tc\n\t\tcxy 0.3333 0.3333\n\ted {LUMINOUS_EFFICACY}\n"
            "f a b c d\nm bulb =\n\tc\n\t\tcct 3000\n\ted 1366\nf a b c d\n")
    scene = load(tmp_path, text)
    lamp, bulb = surface(scene, "lamp"), surface(scene, "bulb")
    assert_allclose(lamp.E, 1.0, atol=1e-3)  # 683 lm/m^2 of grey: 1 W/m^2 in each channel
    assert_allclose(lamp.rho, 0.0)  # the unnamed material's defaults: black
    assert_allclose(RGB_LUMINANCE @ bulb.E, 1366 / LUMINOUS_EFFICACY)
    assert bulb.E[0] > bulb.E[1] > bulb.E[2] > 0  # 3000 K is orange


def test_spectra_and_mixtures(tmp_path):
    weights = " ".join(f"{w} {c}" for w, c in zip(RGB_LUMINANCE, "RGB"))
    text = (SQUARE + "c R =\n\tcxy 0.64 0.33\nc G =\n\tcxy 0.30 0.60\nc B =\n\tcxy 0.15 0.06\n"
            f"m flat =\n\tc\n\t\tcspec 380 780 1 1 1 1\n\trd 0.4\nf a b c d\n"
            f"m mixed =\n\tc\n\t\tcmix {weights}\n\trd 0.4\nf a b c d\n"
            "m alias =\n\tc named = G\n\trd 0.4\nf a b c d\n")
    scene = load(tmp_path, text)
    assert_allclose(surface(scene, "flat").rho, 0.4, atol=1e-9)  # equal energy is grey
    assert_allclose(surface(scene, "mixed").rho, 0.4, atol=1e-9)  # R + G + B is white
    assert_allclose(surface(scene, "alias").rho, [0, 0.4 / RGB_LUMINANCE[1], 0], atol=1e-9)


def test_sides(tmp_path):
    text = SQUARE + "m one =\n\trd .5\nf a b c d\nm two =\n\tsides 2\n\trd .5\nf a b c d\n"
    scene = load(tmp_path, text)
    assert not surface(scene, "one").two_sided
    assert surface(scene, "two").two_sided
    spec = load(tmp_path, text, default_sides=2)  # the MGF specification's default
    assert surface(spec, "one").two_sided


def test_material_templates_and_redefinition(tmp_path):
    text = (SQUARE + GREY + "m copy = grey\nf a b c d\n"  # a copy of grey
            "m copy\n\trd 0.2\nf a b c d\n"  # changed: a surface of its own
            "m grey\nf a b c d\n"  # grey is unchanged by the changes to its copy
            "m grey =\n\trd 0.1\nf a b c d\n")  # redefined: a new surface, a new name
    scene = load(tmp_path, text)
    by_name = {s.name: s for s in scene.surfaces}
    assert sorted(by_name) == ["copy", "copy#2", "grey", "grey#2"]
    assert_allclose(by_name["copy"].rho, 0.6, atol=1e-3)
    assert_allclose(by_name["copy#2"].rho, 0.2, atol=1e-3)
    assert len(by_name["grey"].faces) == 1
    assert_allclose(by_name["grey#2"].rho, 0.1, atol=1e-3)


def test_objects_name_surfaces_with_their_material(tmp_path):
    text = (GREY + SQUARE + "o room\n\tf a b c d\n\to chair\n\t\tf a b c d\n\t\tf a c d\n\to\n"
            "\tf a b d\no\nf b c d\n")
    scene = load(tmp_path, text)
    faces = {s.name: len(s.faces) for s in scene.surfaces}
    assert faces == {"room/grey": 2, "room/chair/grey": 2, "grey": 1}


def test_vertices_are_read_when_used(tmp_path):
    text = (GREY + SQUARE + "f a b c d\n"
            "v a =\n\tp 0 0 5\nv b =\n\tp 1 0 5\nv c = b\n\tp 1 1 5\nv d\n\tp 0 1 5\n"
            "f a b c d\n")
    (s,) = load(tmp_path, text).surfaces
    z = s.vertices[s.faces][:, :, 2]
    assert z.tolist() == [[0] * 4, [5] * 4]
    assert_allclose(s.vertices[s.faces[1]], [[0, 0, 5], [1, 0, 5], [1, 1, 5], [0, 1, 5]])


def test_polygons_are_split_keeping_their_orientation(tmp_path):
    text = (GREY + SQUARE + "v e =\n\tp 0.5 1.5 0\nv lift =\n\tp 0 1 0.5\n"
            "f a b c e d\n"  # five vertices: three triangles
            "f a b c lift\n")  # a non-planar quad: two triangles
    (s,) = load(tmp_path, text).surfaces
    assert len(s.faces) == 5 and (s.faces[:, 3] == s.faces[:, 2]).all()
    a, normal = area_normal(corners(s))
    assert_allclose(a[:3].sum(), 1.25)
    assert (normal[:, 2] > 0).all()


def test_line_continuation(tmp_path):
    text = GREY + SQUARE + "# a comment \\\n continued\nf a b \\\n  c d\n"
    (s,) = load(tmp_path, text).surfaces
    assert s.faces.tolist() == [[0, 1, 2, 3]]


# --- Transforms and includes ----------------------------------------------------------------


TRIANGLE = "v p =\n\tp 1 0 0\nv q =\n\tp 2 0 0\nv r =\n\tp 1 1 0\n"


def transformed(tmp_path, args, geometry="f p q r\n"):
    scene = load(tmp_path, GREY + TRIANGLE + f"xf {args}\n{geometry}xf\n")
    (s,) = scene.surfaces
    return s


@pytest.mark.parametrize("args, expected", [
    ("-t 1 2 3", [[2, 2, 3], [3, 2, 3], [2, 3, 3]]),
    ("-rz 90", [[0, 1, 0], [0, 2, 0], [-1, 1, 0]]),
    ("-s 2", [[2, 0, 0], [4, 0, 0], [2, 2, 0]]),
    ("-rz 90 -t 1 0 0", [[1, 1, 0], [1, 2, 0], [0, 1, 0]]),  # rotated, then moved
    ("-t 1 0 0 -rz 90", [[0, 2, 0], [0, 3, 0], [-1, 2, 0]]),  # moved, then rotated
    ("-rx 90", [[1, 0, 0], [2, 0, 0], [1, 0, 1]]),
    ("-ry 90", [[0, 0, -1], [0, 0, -2], [0, 1, -1]]),
])
def test_transform_arguments(tmp_path, args, expected):
    s = transformed(tmp_path, args)
    assert_allclose(s.vertices[s.faces[0, :3]], expected, atol=1e-12)


def test_arrays(tmp_path):
    s = transformed(tmp_path, "-a 3 -t 0 0 2")
    assert len(s.faces) == 3
    assert_allclose(sorted(s.vertices[s.faces[:, 0], 2]), [0, 2, 4])
    s = transformed(tmp_path, "-a 3 -rz 90")
    assert_allclose(sorted_points(s.vertices[s.faces[:, 0]]),
                    sorted_points([[1, 0, 0], [0, 1, 0], [-1, 0, 0]]), atol=1e-12)
    # The specification's 3 x 4 x 5 array, then moved by a final transform after -i 1
    s = transformed(tmp_path, "-a 3 -t 1 0 0 -a 4 -t 0 1 0 -a 5 -t 0 0 1 -i 1 -t 15 30 45")
    first = s.vertices[s.faces[:, 0]]
    assert len(first) == 60
    assert_allclose(first.min(axis=0), [16, 30, 45])
    assert_allclose(first.max(axis=0), [18, 33, 49])


def test_mirrors_keep_the_front_side_the_mirror_image(tmp_path):
    s = transformed(tmp_path, "-mx")
    a, normal = area_normal(corners(s))
    assert_allclose(normal, [[0, 0, 1]], atol=1e-12)  # the plane z = 0 mirrors onto itself
    assert_allclose(sorted_points(s.vertices), sorted_points([[-1, 0, 0], [-2, 0, 0], [-1, 1, 0]]))
    s = transformed(tmp_path, "-mz")
    assert_allclose(area_normal(corners(s))[1], [[0, 0, -1]], atol=1e-12)


def test_nested_transforms_apply_when_geometry_is_made(tmp_path):
    # The specification's example: the ring's centre is (5, -10, 0), its normal (0, 0, -1).
    text = (GREY + "xf -t 5 0 0\nv v1 =\n\tp 0 10 0\n\tn 0 0 1\nxf -rx 180\nring v1 0 2\n"
            "xf\nxf\n")
    (s,) = load(tmp_path, text).surfaces
    assert_allclose(s.vertices.mean(axis=0), [5, -10, 0], atol=1e-9)
    assert_allclose(area_normal(corners(s))[1], np.tile([0, 0, -1], (SEGMENTS, 1)), atol=1e-9)


def test_includes_are_relative_with_transforms(tmp_path):
    write(tmp_path, TRIANGLE + "f p q r\ni deeper/leaf.mgf -t 0 0 1\n", "parts/part.mgf")
    write(tmp_path, "o leaf\nf p q r\no\n", "parts/deeper/leaf.mgf")
    main = write(tmp_path, GREY + "o top\ni parts/part.mgf -t 10 0 0\nf p q r\no\n")
    scene = load_mgf(main)
    top, leaf = surface(scene, "top/grey"), surface(scene, "top/leaf/grey")
    assert_allclose(sorted_points(top.vertices),
                    sorted_points([[1, 0, 0], [2, 0, 0], [1, 1, 0], [11, 0, 0], [12, 0, 0],
                                   [11, 1, 0]]))
    assert_allclose(sorted_points(leaf.vertices),
                    sorted_points([[11, 0, 1], [12, 0, 1], [11, 1, 1]]))


def test_include_errors(tmp_path):
    main = write(tmp_path, GREY + "i missing.mgf\n")
    with pytest.raises(SceneError, match=r"scene\.mgf: line 5: field 'i': 'missing\.mgf' does "):
        load_mgf(main)
    write(tmp_path, "i scene.mgf\n", "loop.mgf")
    main = write(tmp_path, GREY + "i loop.mgf\n")
    with pytest.raises(SceneError, match=r"loop\.mgf: line 1: field 'i': 'scene\.mgf' includes"):
        load_mgf(main)


# --- Primitives --------------------------------------------------------------------------------


TOLERANCE = (math.pi / SEGMENTS) ** 2
"""Inscribed facets lose a fraction of the area of order (pi/n)^2 for n segments around: an
inscribed regular n-gon keeps sin(2 pi/n) / (2 pi/n) = 1 - (2/3)(pi/n)^2 + ... of a disc."""

R, H = 0.7, 1.3
PRIMITIVES = {
    "sph": ("v c =\n\tp 1 2 3\nsph c 0.7\n", 4 * math.pi * R ** 2, 4 / 3 * math.pi * R ** 3),
    "cyl": ("v e =\n\tp 1 1 1\ncyl o 0.7 e\n", 2 * math.pi * R * math.sqrt(3), None),
    "cone": ("v e =\n\tp 0 0 1.3\ncone o 0.7 e 0.2\n",
             math.pi * (R + 0.2) * math.hypot(R - 0.2, H), None),
    "cone to a point": ("v e =\n\tp 0 0 1.3\ncone o 0 e 0.7\n",
                        math.pi * R * math.hypot(R, H), None),
    "ring": ("v c =\n\tp 0 0 0\n\tn 0 1 1\nring c 0.2 0.7\n", math.pi * (R ** 2 - 0.04), None),
    "disc": ("v c =\n\tp 0 0 0\n\tn 0 1 1\nring c 0 0.7\n", math.pi * R ** 2, None),
    "torus": ("v c =\n\tp 0 0 0\n\tn 1 0 0\ntorus c 0.2 0.7\n", math.pi ** 2 * (R ** 2 - 0.04),
              2 * math.pi ** 2 * 0.45 * 0.25 ** 2),
}


@pytest.mark.parametrize("name", PRIMITIVES)
def test_primitive_areas(tmp_path, name):
    text, exact_area, exact_volume = PRIMITIVES[name]
    result = read_mgf(write(tmp_path, GREY + "v o =\n\tp 0 0 0\n" + text))
    (s,) = result.scene.surfaces
    assert 1 - TOLERANCE <= area(s) / exact_area <= 1 + 1e-12
    assert result.faces == 0 and result.facets == len(s.faces)
    if exact_volume is not None:  # closed: faces outward
        assert 1 - 2 * TOLERANCE <= volume(s) / exact_volume <= 1 + 1e-12


def test_primitive_resolution_and_inward_normals(tmp_path):
    finer = load(tmp_path, GREY + "v c =\n\tp 0 0 0\nsph c 1\n", segments=4 * SEGMENTS)
    (s,) = finer.surfaces
    assert 1 - TOLERANCE / 16 <= area(s) / (4 * math.pi) <= 1
    assert len(s.faces) == 4 * SEGMENTS * 2 * SEGMENTS
    (s,) = load(tmp_path, GREY + "v c =\n\tp 0 0 0\nsph c -1\n").surfaces
    assert volume(s) < 0
    (s,) = load(tmp_path, GREY + "v c =\n\tp 0 0 0\n\tn 0 0 1\ntorus c -1 -2\n").surfaces
    assert volume(s) < 0


def test_prism(tmp_path):
    # The specification's example: the unit cube, its faces all outward.
    text = (GREY + "v cv0 =\n\tp 0 0 0\nv cv1 =\n\tp 0 1 0\nv cv2 =\n\tp 1 1 0\n"
            "v cv3 =\n\tp 1 0 0\nprism cv0 cv1 cv2 cv3 1\n")
    (s,) = load(tmp_path, text).surfaces
    assert len(s.faces) == 6
    assert_allclose(area(s), 6.0)
    assert_allclose(volume(s), 1.0)
    assert_allclose(s.vertices.max(axis=0), [1, 1, 1])  # extruded away from the -z normal


def test_primitives_under_transforms(tmp_path):
    text = GREY + "v c =\n\tp 1 0 0\nxf -s 2 -t 0 0 1 -a 2 -t 10 0 0\nsph c 1\nxf\n"
    result = read_mgf(write(tmp_path, text))
    (s,) = result.scene.surfaces
    assert result.primitives == {"sph": 2} and result.facets == 2 * SEGMENTS ** 2 // 2
    assert 1 - TOLERANCE <= area(s) / (2 * 16 * math.pi) <= 1
    assert_allclose(sorted(s.vertices[:, 0])[0], 0.0, atol=1e-12)  # sphere (2, 0, 1), radius 2
    assert_allclose(s.vertices[:, 0].max(), 14.0, atol=1e-12)


# --- Warnings and errors ------------------------------------------------------------------------


def test_unsupported_entities_warn_once_for_all(tmp_path):
    text = GREY + "\tir 1.5 0\n\tir 1.6 0\n" + SQUARE + "fh a b c d\nfh a b c d\nf a b c d\n"
    with pytest.warns(MGFWarning) as record:
        scene = load(tmp_path, text)
    (message,) = [str(w.message) for w in record]
    assert "line 5: entity 'ir' is not supported" in message
    assert "its 1 other use)" in message and "1 other unsupported keyword (2 uses)" in message
    assert len(scene.surfaces[0].faces) == 1


def test_material_reflecting_too_much_warns(tmp_path):
    text = GREY + "\trs 0.5 0.01\n" + SQUARE + "f a b c d\nf a b c d\n"
    with pytest.warns(MGFWarning, match=r"line 5: material 'grey' has rd \+ rs \+ td \+ ts = 1\.1"):
        (s,) = load(tmp_path, text).surfaces
    assert_allclose(s.rho, 0.6, atol=1e-3)


def test_unclosed_context_warns(tmp_path):
    with pytest.warns(MGFWarning, match="1 'o' context"):
        load(tmp_path, GREY + SQUARE + "o box\nf a b c d\n")


@pytest.mark.parametrize("line, field, message", [
    ("p 1 2", "p", "expected 3 numbers, got 2 arguments"),
    ("p 1 2 x", "p", "expected 3 numbers"),
    ("n 1 nan 0", "n", "finite"),
    ("f a b", "f", "at least 3 vertices"),
    ("f a b nowhere", "f", "vertex 'nowhere' is not defined"),
    ("v nowhere", "v", "vertex 'nowhere' is not defined"),
    ("v x = y z", "v", "expected"),
    ("m nothing", "m", "material 'nothing' is not defined"),
    ("c nothing", "c", "colour 'nothing' is not defined"),
    ("cxy 0.7 0.5", "cxy", "x + y <= 1"),
    ("cmix 1 R", "cmix", "colour 'R' is not defined"),
    ("cct -5", "cct", "> 0 K"),
    ("rd 1.5", "rd", "in [0, 1]"),
    ("ed -1", "ed", ">= 0"),
    ("sides 3", "sides", "'sides 1' or 'sides 2'"),
    ("xf -q 1", "xf", "unknown transform argument '-q'"),
    ("xf -t 1 2", "xf", "-t needs 3 numbers"),
    ("xf -a 0 -t 1 0 0", "xf", "-a needs an integer >= 1"),
    ("xf", "xf", "none was begun in this file"),
    ("o", "o", "none was begun in this file"),
    ("sph a 0", "sph", "must not be 0"),
    ("ring a 0 1", "ring", "needs a normal"),
    ("cone a 1 b -1", "cone", "same sign"),
    ("cyl a 1 a", "cyl", "must differ"),
    ("i /etc/passwd", "i", "relative"),
])
def test_malformed_lines_name_file_line_and_entity(tmp_path, line, field, message):
    path = write(tmp_path, GREY + SQUARE + "f a b c d\n" + line + "\nf a b c d\n")
    number = (GREY + SQUARE).count("\n") + 2
    with pytest.raises(SceneError) as caught:
        load_mgf(path)
    error = caught.value
    assert (error.path, error.where, error.field) == (str(path), f"line {number}", field)
    assert message in str(error)
    assert str(error).startswith(f"{path}: line {number}: field '{field}': ")


def test_a_file_without_faces(tmp_path):
    with pytest.raises(SceneError, match="has no faces"):
        load(tmp_path, GREY)


# --- The scene loader ---------------------------------------------------------------------


def test_load_scene_reads_mgf(tmp_path):
    scene = load_scene(write(tmp_path, GREY + SQUARE + "f a b c d\n"))
    assert [s.name for s in scene.surfaces] == ["grey"]


def test_toml_mesh_takes_the_mgf_geometry(tmp_path):
    write(tmp_path, GREY + SQUARE + "f a b c d\nv e =\n\tp 0 0 1\nf a b e\n", "shape.mgf")
    toml = write(tmp_path, '[scene]\nname = "t"\n[[surface]]\nname = "shape"\n'
                           'reflectance = 0.3\nmesh = "shape.mgf"\n'
                           'transform = { translate = [0, 0, 2] }\n', "scene.toml")
    (s,) = load_scene(toml).surfaces
    assert s.name == "shape"
    assert_allclose(s.rho, 0.3)
    assert_allclose(area(s), 1.5)
    assert_allclose(s.vertices[:, 2].min(), 2.0)
    vertices, polygons = mgf_geometry(tmp_path / "shape.mgf")
    assert polygons.sizes.tolist() == [4, 3]


# --- Real scenes ---------------------------------------------------------------------------------


SCENES = Path(os.environ.get("HRADVIZ_MGF_DIR",
                             Path(__file__).resolve().parents[3] / "shared/scenes/mgf"))

# Faces of the README table: the number of ``f`` entities (none is in an array). The
# primitive facets (MGFResult.facets) come on top: graz has one ``ring`` (16 facets).
# Emitters are faces of surfaces with E > 0. graz's README says 84, but its only material
# with ``ed`` ('light_light', defined four times) is used by the four lamps lt1-lt4 of two
# faces each (lines 71-214), so the file has 8.
REAL = {
    "cube": (66, 0, 2, ["material 'geel' has rd + rs + td + ts = 1.1"]),
    "office2": (422, 0, 1, []),
    "classroom": (5250, 0, 24, []),
    "graz": (13780, SEGMENTS, 8, ["entity 'ir'", "3 other unsupported keywords (3 uses)"]),
}


@pytest.mark.skipif(not SCENES.is_dir(), reason=f"the MGF scenes are not in {SCENES} "
                                                 "(set HRADVIZ_MGF_DIR to their folder)")
@pytest.mark.parametrize("name", REAL)
def test_real_scenes(name):
    faces, facets, emitters, expected_warnings = REAL[name]
    if expected_warnings:
        with pytest.warns(MGFWarning) as record:
            result = read_mgf(SCENES / f"{name}.mgf")
        messages = [str(w.message) for w in record]
        for expected in expected_warnings:
            assert any(expected in m for m in messages), (expected, messages)
    else:
        result = read_mgf(SCENES / f"{name}.mgf")
    scene = result.scene
    assert (result.faces, result.facets) == (faces, facets)
    assert sum(len(s.faces) for s in scene.surfaces) >= faces + facets
    lit = [s for s in scene.surfaces if s.E.max() > 0]
    assert sum(len(s.faces) for s in lit) == emitters
    names = [s.name for s in scene.surfaces]
    assert len(set(names)) == len(names)
    for s in scene.surfaces:
        assert (s.rho >= 0).all() and (s.rho < 1).all() and (s.E >= 0).all()
        assert 0 <= s.faces.min() and s.faces.max() < len(s.vertices)


# --- Limits: includes, arrays, the memory budget ------------------------------------------------


def test_includes_that_double_twenty_deep_stop_at_the_include_limit(tmp_path):
    # each of 20 files includes the next twice: 2^20 reads without a limit
    for k in range(20):
        write(tmp_path, f"i f{k + 1}.mgf\ni f{k + 1}.mgf\n", f"f{k}.mgf")
    write(tmp_path, GREY + SQUARE + "f a b c d\n", "f20.mgf")
    with pytest.raises(SceneError, match=rf"more than {MAX_INCLUDES} files read"):
        load_mgf(tmp_path / "f0.mgf")


def test_includes_nested_too_deep_are_an_error(tmp_path):
    for k in range(MAX_INCLUDE_DEPTH + 1):
        write(tmp_path, f"i f{k + 1}.mgf\n", f"f{k}.mgf")
    write(tmp_path, GREY + SQUARE + "f a b c d\n", f"f{MAX_INCLUDE_DEPTH + 1}.mgf")
    with pytest.raises(SceneError, match=f"nest deeper than {MAX_INCLUDE_DEPTH}"):
        load_mgf(tmp_path / "f0.mgf")


def test_a_cycle_of_includes_is_an_error(tmp_path):
    write(tmp_path, "i b.mgf\n", "a.mgf")
    write(tmp_path, "i a.mgf\n", "b.mgf")
    with pytest.raises(SceneError, match="'a.mgf' includes itself"):
        load_mgf(tmp_path / "a.mgf")


@pytest.mark.parametrize("arrays, budget", [
    ("xf -a 1e15 -t 1 0 0\n", None),
    ("xf -a 1000000 -t 1 0 0\n", None),
    ("xf -a 1000 -t 1 0 0\nxf -a 1000 -t 0 1 0\nxf -a 1000 -t 0 0 1\n", None),
    ("xf -a 100 -t 1 0 0\n", 1.0),  # 1 MiB solves at most 64 faces
])
def test_arrays_beyond_the_budget_are_refused_before_they_are_made(tmp_path, arrays, budget):
    text = GREY + SQUARE + arrays + "f a b c d\n"
    with pytest.raises(SceneError, match=r"instances.*(--memory-budget)") as raised:
        load(tmp_path, text, memory_budget_mb=budget)
    assert "line " in str(raised.value)


def test_faces_beyond_the_budget_are_refused_where_they_pass_it(tmp_path):
    # 1 MiB at BYTES_PER_FACE: 64 faces; the 65th face is refused, naming its line
    text = GREY + SQUARE + "xf -a 8 -t 1 0 0\n" + "f a b c d\n" * 9 + "xf\n"
    with pytest.raises(SceneError, match=r"line 22: field 'f': the faces come to more than 64"):
        load(tmp_path, text, memory_budget_mb=1.0)
    assert len(load(tmp_path, text, memory_budget_mb=2.0).surfaces[0].faces) == 72


def test_unicode_object_names_are_kept(tmp_path):
    scene = load(tmp_path, "o café\n" + GREY + SQUARE + "f a b c d\no\n")
    assert [s.name for s in scene.surfaces] == ["café/grey"]


def test_random_bytes_give_at_most_one_warning(tmp_path):
    path = tmp_path / "noise.mgf"
    path.write_bytes(np.random.default_rng(1).bytes(200_000))
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        try:
            load_mgf(path)
        except SceneError as error:
            assert "\n" not in str(error)
    assert len(record) <= 1
