"""The scene loader: TOML and OBJ+MTL scenes, validation, triangulation, importance tables."""
from __future__ import annotations

import copy
import errno
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from hradviz.cli import main
from solver.errors import SceneError
from solver.mgf import RGB_LUMINANCE, load_mgf
from solver.scene import Camera, CameraPath, ObjectImportance, Scene, ViewVolume
from solver.scene_loader import load_scene, make_camera, make_surface
from tests.scenes import BOX_MGF

SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]


# --- Writing scenes -------------------------------------------------------------------------


def toml_value(value):
    """``value`` (bool, int, float, str, list, dict) as inline TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # JSON string escapes are TOML basic-string escapes
    if isinstance(value, list):
        return "[" + ", ".join(map(toml_value, value)) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_text(document):
    """A TOML document with one ``key = inline value`` line per top-level key."""
    return "".join(f"{json.dumps(key)} = {toml_value(value)}\n" for key, value in document.items())


def write(folder, document, name="scene.toml"):
    """Write ``document`` (a dict, or TOML text) to ``folder/name``; returns the path."""
    path = folder / name
    path.write_text(document if isinstance(document, str) else toml_text(document))
    return path


def scene_document():
    """A small valid scene: a floor quad, a light triangle, one importance source of each type."""
    document = {
        "scene": {"name": "room"},
        "surface": [
            {"name": "floor", "reflectance": 0.5, "polygons": [SQUARE]},
            {"name": "light", "reflectance": [0.1, 0.2, 0.3], "emission": 10.0,
             "polygons": [[[0, 0, 2], [0, 1, 2], [1, 0, 2]]]},
        ],
        "importance": [
            {"type": "camera", "name": "cam", "eye": [0.5, 0.5, 1], "target": [0.5, 0.5, 0],
             "up": [0, 1, 0], "fov": 40, "resolution": [32, 24]},
            {"type": "path", "name": "walk", "up": [0, 0, 1], "fov": 60, "resolution": [8, 8],
             "frames": 10, "keyframes": [{"eye": [0, -2, 1], "target": [0, 0, 0]},
                                         {"eye": [2, 0, 1], "target": [0, 0, 0]}]},
            {"type": "volume", "name": "seats", "min": [0, 0, 0], "max": [1, 1, 1]},
            {"type": "object", "name": "statue", "surfaces": ["floor"]},
        ],
    }
    return copy.deepcopy(document)


def unit_normals(surface):
    """(k, 3) unit normals of a surface's triangle faces by the right-hand rule."""
    v = surface.vertices[surface.faces[:, :3]]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def face_area_sum(surface):
    """Total area of a surface's faces (triangles and planar quads), m^2."""
    v = surface.vertices[surface.faces]
    e1, e2, e3 = (v[:, k] - v[:, 0] for k in (1, 2, 3))
    twice = np.cross(e1, e2) + np.cross(e2, e3)
    return 0.5 * np.linalg.norm(twice, axis=1).sum()


# --- Valid TOML scenes -----------------------------------------------------------------------


def test_round_trip_units_padding_and_defaults(tmp_path):
    quads = [[[0, 0, 0], [1000, 0, 0], [1000, 0, 1000], [0, 0, 1000]],
             [[0, 0, 0], [0, 0, 1000], [0, 1000, 1000], [0, 1000, 0]]]
    triangle = [[0, 0, 0], [0, 1000, 0], [1000, 0, 0]]
    path = write(tmp_path, {"scene": {"name": "mm", "unit": "mm"}, "surface": [
        {"name": "walls", "reflectance": 0.25, "polygons": quads},
        {"name": "floor", "reflectance": [0.1, 0.2, 0.3], "emission": [1, 2, 3],
         "two_sided": True, "polygons": [triangle]}]})
    scene = load_scene(path)
    walls, floor = scene.surfaces
    assert (scene.name, scene.path, scene.combine) == ("mm", str(path), "max")
    assert scene.importance == ()
    assert walls.faces.shape == (2, 4) and walls.faces.dtype == np.int64
    assert floor.faces.shape == (1, 4) and floor.faces[0, 3] == floor.faces[0, 2]
    for surface, polygons in ((walls, quads), (floor, [triangle + [triangle[-1]]])):
        assert_allclose(surface.vertices[surface.faces], 1e-3 * np.array(polygons), rtol=1e-15)
    assert len(walls.vertices) == 6, "equal vertices of the two quads are shared"
    assert_allclose(walls.rho, [0.25] * 3)
    assert_allclose(walls.E, 0)
    assert not walls.two_sided and walls.remesh is None
    assert_allclose(floor.rho, [0.1, 0.2, 0.3])
    assert_allclose(floor.E, [1, 2, 3])
    assert floor.two_sided


def test_transform_scale_rotate_translate(tmp_path):
    document = {"scene": {"name": "t"}, "surface": [
        {"name": "square", "reflectance": 0.5, "polygons": [SQUARE],
         "transform": {"scale": 2, "rotate": [0, 0, 90], "translate": [1, 2, 3]}}]}
    surface = load_scene(write(tmp_path, document)).surfaces[0]
    expected = [[1, 2, 3], [1, 4, 3], [-1, 4, 3], [-1, 2, 3]]
    assert_allclose(surface.vertices[surface.faces[0]], expected, atol=1e-12)


def test_rotation_is_about_x_then_y_then_z(tmp_path):
    triangle = [[0, 1, 0], [1, 1, 0], [0, 1, 1]]
    document = {"scene": {"name": "r"}, "surface": [
        {"name": "t", "reflectance": 0.5, "polygons": [triangle],
         "transform": {"rotate": [90, 90, 0]}}]}
    surface = load_scene(write(tmp_path, document)).surfaces[0]
    # x by 90: (x, y, z) -> (x, -z, y); then y by 90: (x, y, z) -> (z, y, -x)
    assert_allclose(surface.vertices[surface.faces[0, :3]],
                    [[1, 0, 0], [1, 0, -1], [1, -1, 0]], atol=1e-12)


def test_mirroring_keeps_the_front_side(tmp_path):
    document = {"scene": {"name": "m"}, "surface": [
        {"name": "square", "reflectance": 0.5, "polygons": [SQUARE],
         "transform": {"scale": [-1, 1, 1]}}]}
    surface = load_scene(write(tmp_path, document)).surfaces[0]
    assert_allclose(unit_normals(surface), [[0, 0, 1]], atol=1e-12)


def tilted(points_2d):
    """Planar 2D polygon vertices placed in a tilted plane: (n, 3) and that plane's normal."""
    c, s = np.cos(0.7), np.sin(0.7)
    about_z = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    rotation = about_z @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    flat = np.column_stack([points_2d, np.zeros(len(points_2d))])
    return flat @ rotation.T + [1, 2, 3], rotation @ [0, 0, 1]


@pytest.mark.parametrize("name, points, area", [
    ("pentagon", [[0, 0], [2, 0], [3, 1], [1, 3], [-1, 1]], 7.0),
    ("L hexagon", [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], 3.0),
    ("dart quad", [[0, 0], [2, 1], [0, 2], [0.5, 1]], 1.5),
])
def test_triangulation_keeps_area_and_orientation(tmp_path, name, points, area):
    polygon, normal = tilted(np.array(points, dtype=float))
    document = {"scene": {"name": "p"}, "surface": [
        {"name": name, "reflectance": 0.5, "polygons": [polygon.tolist()]}]}
    surface = load_scene(write(tmp_path, document)).surfaces[0]
    assert len(surface.faces) == len(points) - 2
    assert (surface.faces[:, 3] == surface.faces[:, 2]).all(), "all triangles"
    assert face_area_sum(surface) == pytest.approx(area, rel=1e-12)
    assert_allclose(unit_normals(surface), np.tile(normal, (len(points) - 2, 1)), atol=1e-12)


def test_make_surface_validates_like_inline_polygons():
    surface = make_surface("s", [SQUARE], [0.1, 0.2, 0.3], E=1.0, two_sided=True, remesh=0.5)
    assert surface.faces.shape == (1, 4) and surface.two_sided and surface.remesh == 0.5
    assert_allclose(surface.E, [1, 1, 1])
    with pytest.raises(SceneError, match=r"<code>: surface 's': field 'reflectance'"):
        make_surface("s", [SQUARE], 1.0)


# --- Mesh files and OBJ scenes -------------------------------------------------------------


OBJ = """# two materials; v/vt/vn forms and a negative index
mtllib room.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
vt 0 0
vn 0 0 1
usemtl white
f 1/1/1 2/1/1 3/1/1 4/1/1
usemtl lamp
f 1//1 2//1 -1//1
usemtl white
f 1 4 5
"""
MTL = """newmtl white
Kd 0.7 0.6 0.5
d 1.0
illum 2
newmtl lamp
Kd 0.2
Ke 5 4 3
"""


def test_obj_scene_one_surface_per_material(tmp_path):
    (tmp_path / "room.mtl").write_text(MTL)
    scene = load_scene(write(tmp_path, OBJ, "room.obj"))
    assert scene.name == "room" and [s.name for s in scene.surfaces] == ["white", "lamp"]
    white, lamp = scene.surfaces
    assert_allclose(white.rho, [0.7, 0.6, 0.5])
    assert_allclose(white.E, 0)
    assert_allclose(lamp.rho, [0.2] * 3)
    assert_allclose(lamp.E, [5, 4, 3])
    assert white.faces.shape == (2, 4) and lamp.faces.shape == (1, 4)
    assert_allclose(lamp.vertices[lamp.faces[0, :3]], [[0, 0, 0], [1, 0, 0], [0, 0, 1]])
    assert len(white.vertices) == 5 and len(lamp.vertices) == 3, "only the vertices used"


def test_obj_as_the_mesh_of_a_toml_surface(tmp_path):
    write(tmp_path, OBJ.replace("mtllib room.mtl\n", ""), "part.obj")
    document = {"scene": {"name": "s", "unit": "cm"},
                "surface": [{"name": "part", "reflectance": 0.3, "mesh": "part.obj"}]}
    surface = load_scene(write(tmp_path, document)).surfaces[0]
    assert len(surface.faces) == 3 and surface.vertices.max() == pytest.approx(0.01)
    assert_allclose(surface.rho, 0.3)


@pytest.mark.parametrize("extension", ["ply", "stl"])
def test_ply_and_stl_meshes(tmp_path, extension):
    pv.Plane(i_resolution=3, j_resolution=2).triangulate().save(tmp_path / f"plane.{extension}")
    document = {"scene": {"name": "s"},
                "surface": [{"name": "plane", "reflectance": 0.3, "mesh": f"plane.{extension}"}]}
    surface = load_scene(write(tmp_path, document)).surfaces[0]
    assert surface.faces.shape == (12, 4)
    assert face_area_sum(surface) == pytest.approx(1.0, rel=1e-6)


def test_degenerate_mesh_faces_are_kept_for_prepare(tmp_path):
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 0, 0]], dtype=float)
    pv.PolyData(points, faces=[3, 0, 1, 2, 3, 0, 1, 3]).save(tmp_path / "m.ply")
    document = {"scene": {"name": "s"},
                "surface": [{"name": "m", "reflectance": 0.3, "mesh": "m.ply"}]}
    assert len(load_scene(write(tmp_path, document)).surfaces[0].faces) == 2


# --- Including MGF scenes ------------------------------------------------------------------


def assert_same_surfaces(got, expected):
    """Surfaces equal field by field: the same reader on the same file, so to the bit."""
    assert len(got) == len(expected)
    for a, b in zip(got, expected):
        assert (a.name, a.two_sided, a.remesh) == (b.name, b.two_sided, b.remesh)
        for field in ("rho", "E", "vertices", "faces"):
            assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{a.name}.{field}")


@pytest.mark.parametrize("include", ["box.mgf", ["box.mgf"]])
def test_include_brings_the_mgf_surfaces_with_their_materials(tmp_path, box_mgf, include):
    path = write(tmp_path, {"scene": {"name": "box"}, "include": include, "importance": [
        {"type": "camera", "name": "cam", "eye": [0.5, 0.1, 0.5], "target": [0.5, 1, 0.5],
         "up": [0, 0, 1], "fov": 60, "resolution": [16, 9]},
        {"type": "object", "name": "walls", "surfaces": ["white"]}]})
    scene = load_scene(path)
    assert (scene.name, scene.path, scene.combine) == ("box", str(path), "max")
    assert_same_surfaces(scene.surfaces, load_mgf(box_mgf).surfaces)
    white, lamp = scene.surfaces
    assert (white.name, lamp.name) == ("white", "lamp")
    assert not white.two_sided and lamp.two_sided  # sides 1, sides 2
    assert_allclose(white.rho, 0.5, atol=1e-3)  # cxy 0.3333 is not quite the white 1/3
    assert_allclose(white.E, 0.0)
    assert_allclose(RGB_LUMINANCE @ lamp.E, 1.0, rtol=1e-12)  # rounding only
    assert lamp.E[0] > lamp.E[2] > 0  # 3000 K is warm
    camera, walls = scene.importance
    assert isinstance(camera, Camera) and camera.name == "cam"
    assert_allclose(camera.target, [0.5, 1, 0.5])
    assert camera.resolution == (16, 9)
    assert walls == ObjectImportance("walls", ("white",))


def test_toml_surfaces_follow_the_included_ones_in_the_toml_unit(tmp_path, box_mgf):
    (tmp_path / "parts").mkdir()
    other = write(tmp_path, BOX_MGF.replace("white", "grey").replace("lamp", "bulb"),
                  "parts/other.mgf")
    path = write(tmp_path, {
        "scene": {"name": "room", "unit": "cm"}, "include": ["box.mgf", "parts/other.mgf"],
        "surface": [{"name": "shelf", "reflectance": 0.3,
                     "polygons": [[[10, 10, 50], [90, 10, 50], [90, 90, 50], [10, 90, 50]]]}],
        "importance": [
            {"type": "object", "name": "things", "surfaces": ["shelf", "bulb", "white"]},
            {"type": "volume", "name": "seats", "min": [10, 10, 10], "max": [90, 90, 90]}]})
    scene = load_scene(path)
    assert [s.name for s in scene.surfaces] == ["white", "lamp", "grey", "bulb", "shelf"]
    assert_same_surfaces(scene.surfaces[:2], load_mgf(box_mgf).surfaces)
    assert_same_surfaces(scene.surfaces[2:4], load_mgf(other).surfaces)
    # MGF is in metres whatever the TOML's unit; the TOML's own geometry is in its unit
    assert scene.surfaces[0].vertices.max() == 1.0
    assert_allclose(scene.surfaces[-1].vertices[:, 2], 0.5, rtol=1e-15)  # 50 cm, rounding
    things, seats = scene.importance
    assert things.surfaces == ("shelf", "bulb", "white")
    assert_allclose(seats.lo, 0.1, rtol=1e-15)


def test_a_malformed_included_mgf_names_its_own_file_and_line(tmp_path, box_mgf):
    box_mgf.write_text(BOX_MGF.replace("f e h g f", "f e h zz f"))
    line = BOX_MGF.splitlines().index("f e h g f") + 1
    path = write(tmp_path, {"scene": {"name": "box"}, "include": "box.mgf"})
    with pytest.raises(SceneError) as caught:
        load_scene(path)
    assert str(caught.value).startswith(f"{box_mgf}: line {line}: field 'f': ")
    assert "\n" not in str(caught.value)


def test_an_unreadable_include_names_the_toml_and_the_field(tmp_path, box_mgf, monkeypatch):
    # chmod cannot make a file unreadable to root: let opening it fail instead
    def guarded_open(file, *args, **kwargs):
        if Path(file).name == "box.mgf":
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(file))
        return open(file, *args, **kwargs)

    monkeypatch.setattr("solver.scene_loader.open", guarded_open, raising=False)
    path = write(tmp_path, {"scene": {"name": "box"}, "include": "box.mgf"})
    with pytest.raises(SceneError) as caught:
        load_scene(path)
    assert str(caught.value) == (f"{path}: field 'include': 'box.mgf' cannot be read: "
                                 f"{os.strerror(errno.EACCES)}")


def test_make_camera_validates_like_a_toml_camera():
    camera = make_camera("c", (3.7311, -0.011, 2.3034), (1.0023, 8.9229, -1.113), (0, 0, 1),
                         45, (160, 90))
    assert isinstance(camera, Camera) and (camera.fov, camera.resolution) == (45.0, (160, 90))
    with pytest.raises(SceneError) as caught:
        make_camera("c", (0, 0, 1), (0, 0, 0), (0, 0, 2), 45, (160, 90))
    assert (caught.value.field, caught.value.message) == ("up", "must not be parallel to "
                                                                "target - eye")
    assert str(caught.value).startswith("<code>: importance 'c': field 'up': ")


# --- Bad input -----------------------------------------------------------------------------


def edit(path, value):
    """A scene document with ``value`` at ``path`` (a tuple of keys and indices);
    ``value`` None deletes the entry."""
    document = scene_document()
    *parents, last = path
    table = document
    for key in parents:
        table = table[key]
    if value is None:
        del table[last]
    else:
        table[last] = value
    return document


def floor(**fields):
    """The scene with the floor surface's fields replaced."""
    document = scene_document()
    document["surface"][0].update(fields)
    return document


def mesh(name):
    """A scene of one surface 'floor' whose geometry is the mesh file ``name``."""
    return {"scene": {"name": "s"},
            "surface": [{"name": "floor", "reflectance": 0.5, "mesh": name}]}


def garbage_mesh(folder):
    (folder / "bad.ply").write_text("this is not a PLY file\n")
    return mesh("bad.ply")


def point_cloud(folder):
    pv.PolyData(np.eye(3)).save(folder / "points.ply")
    return mesh("points.ply")


def including(document, *files):
    """``document`` with ``include`` naming ``files`` (one: as a string), each BOX_MGF."""
    def make(folder):
        for name in files:
            write(folder, BOX_MGF, name)
        return dict(document, include=list(files) if len(files) > 1 else files[0])
    return make


def include_folder(folder):
    (folder / "box.mgf").mkdir()
    return dict(scene_document(), include="box.mgf")


FLOOR = "surface 'floor'"
BAD_SCENES = [  # id, document (or function of the folder), where, field
    ("malformed TOML", "[scene\nname = 1\n", None, None),
    ("missing [scene]", edit(("scene",), None), None, "scene"),
    ("missing scene name", edit(("scene", "name"), None), "[scene]", "name"),
    ("scene name a number", edit(("scene", "name"), 3), "[scene]", "name"),
    ("unknown unit", edit(("scene", "unit"), "km"), "[scene]", "unit"),
    ("unknown combine", edit(("scene", "combine"), "mean"), "[scene]", "combine"),
    ("mgf_sides 3", edit(("scene", "mgf_sides"), 3), "[scene]", "mgf_sides"),
    ("unknown [scene] key", edit(("scene", "colour"), 1), "[scene]", "colour"),
    ("unknown top-level table", edit(("lights",), {"a": 1}), None, "lights"),
    ("no surfaces", edit(("surface",), None), None, "surface"),
    ("empty surfaces", edit(("surface",), []), None, "surface"),
    ("no geometry", edit(("surface", 0, "polygons"), None), FLOOR, "polygons"),
    ("both geometries", floor(mesh="floor.ply"), FLOOR, "polygons"),
    ("polygon of 2 vertices", floor(polygons=[SQUARE[:2]]), FLOOR, "polygons"),
    ("NaN coordinate", floor(polygons=[[[0, 0, math.nan]] + SQUARE[1:]]), FLOOR, "polygons"),
    ("infinite coordinate", floor(polygons=[[[math.inf, 0, 0]] + SQUARE[1:]]), FLOOR, "polygons"),
    ("string coordinate", floor(polygons=[[["0", 0, 0]] + SQUARE[1:]]), FLOOR, "polygons"),
    ("non-planar quad", floor(polygons=[SQUARE[:3] + [[0, 1, 0.01]]]), FLOOR, "polygons"),
    ("zero-area triangle", floor(polygons=[[[0, 0, 0], [1, 0, 0], [2, 0, 0]]]), FLOOR, "polygons"),
    ("self-crossing polygon", floor(polygons=[[[0, 0, 0], [2, 0, 0], [2, 2, 0], [1, -1, 0],
                                               [0, 2, 0]]]), FLOOR, "polygons"),
    ("reflectance 1", floor(reflectance=1.0), FLOOR, "reflectance"),
    ("negative reflectance", floor(reflectance=[0.5, -0.1, 0.5]), FLOOR, "reflectance"),
    ("reflectance of 2", floor(reflectance=[0.5, 0.5]), FLOOR, "reflectance"),
    ("reflectance a string", floor(reflectance="red"), FLOOR, "reflectance"),
    ("reflectance missing", edit(("surface", 0, "reflectance"), None), FLOOR, "reflectance"),
    ("negative emission", floor(emission=-1.0), FLOOR, "emission"),
    ("NaN emission", floor(emission=[1, math.nan, 1]), FLOOR, "emission"),
    ("two_sided a string", floor(two_sided="yes"), FLOOR, "two_sided"),
    ("zero remesh", floor(remesh=0), FLOOR, "remesh"),
    ("unknown surface key", floor(colour=1), FLOOR, "colour"),
    ("unknown transform key", floor(transform={"shear": 1}), FLOOR, "transform.shear"),
    ("zero scale", floor(transform={"scale": [1, 0, 1]}), FLOOR, "transform.scale"),
    ("rotate of 2", floor(transform={"rotate": [1, 2]}), FLOOR, "transform.rotate"),
    ("duplicate surface name", edit(("surface", 1, "name"), "floor"), FLOOR, "name"),
    ("missing mesh file", mesh("nowhere.ply"), FLOOR, "mesh"),
    ("unsupported mesh format", mesh("floor.gltf"), FLOOR, "mesh"),
    ("unparsable mesh", garbage_mesh, FLOOR, "mesh"),
    ("mesh without faces", point_cloud, FLOOR, "mesh"),
    ("unknown importance type", edit(("importance", 0, "type"), "lamp"), "importance #0", "type"),
    ("unknown surface of an object", edit(("importance", 3, "surfaces"), ["floor", "roof"]),
     "importance 'statue'", "surfaces"),
    ("missing include", edit(("include",), "nowhere.mgf"), None, "include"),
    ("include a folder", include_folder, None, "include"),
    ("include not a scene format", edit(("include",), "box.ply"), None, "include"),
    ("include a number", edit(("include",), 3), None, "include"),
    ("include an empty list", edit(("include",), []), None, "include"),
    ("include an empty name", edit(("include",), ["box.mgf", ""]), None, "include"),
    ("two includes of the same surfaces", including(scene_document(), "box.mgf", "copy.mgf"),
     None, "include"),
    ("surface named as an included one", including(edit(("surface", 1, "name"), "white"),
                                                   "box.mgf"), "surface 'white'", "name"),
    ("object of an included surface missing", including(
        edit(("importance", 3, "surfaces"), ["lamp", "shade"]), "box.mgf"),
     "importance 'statue'", "surfaces"),
]


def bad_scene(folder, document):
    return write(folder, document(folder) if callable(document) else document)


@pytest.mark.parametrize("document, where, field", [case[1:] for case in BAD_SCENES],
                         ids=[case[0] for case in BAD_SCENES])
def test_bad_scene_is_a_scene_error_naming_file_table_and_field(tmp_path, document, where, field):
    path = bad_scene(tmp_path, copy.deepcopy(document))
    with pytest.raises(SceneError) as caught:
        load_scene(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    assert where is None or f": {where}: " in message
    assert field is None or f"field '{field}'" in message


def test_malformed_toml_gives_the_line(tmp_path):
    with pytest.raises(SceneError, match=r"malformed TOML: .*line 2"):
        load_scene(write(tmp_path, "[scene]\nname = \n"))


@pytest.mark.parametrize("document, where, field", [case[1:] for case in BAD_SCENES],
                         ids=[case[0] for case in BAD_SCENES])
def test_bad_scene_via_the_cli_is_one_line_and_status_2(tmp_path, capsys, document, where, field):
    path = bad_scene(tmp_path, copy.deepcopy(document))
    assert main(["prepare", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err and (field is None or f"field '{field}'" in err)


def obj_scene(folder, obj=OBJ, mtl=MTL):
    if mtl is not None:
        (folder / "room.mtl").write_text(mtl)
    return write(folder, obj, "room.obj")


BAD_OBJ = [  # id, obj text, mtl text, the file at fault, where, field
    ("no mtllib", OBJ.replace("mtllib room.mtl\n", ""), MTL, "room.obj", None, "mtllib"),
    ("missing MTL", OBJ, None, "room.obj", None, "mtllib"),
    ("unknown material", OBJ.replace("usemtl lamp", "usemtl glass"), MTL, "room.obj",
     "surface 'glass'", "usemtl"),
    ("face before usemtl", "mtllib room.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", MTL,
     "room.obj", None, "usemtl"),
    ("vertex index out of range", OBJ.replace("f 1 4 5", "f 1 4 9"), MTL, "room.obj", None, "f"),
    ("bad vertex", OBJ.replace("v 0 0 1", "v 0 zero 1"), MTL, "room.obj", None, "v"),
    ("Kd of 1", OBJ, MTL.replace("Kd 0.2", "Kd 1.0"), "room.mtl", "surface 'lamp'", "Kd"),
    ("negative Ke", OBJ, MTL.replace("Ke 5 4 3", "Ke 5 -4 3"), "room.mtl", "surface 'lamp'", "Ke"),
    ("no Kd", OBJ, MTL.replace("Kd 0.2\n", ""), "room.mtl", "surface 'lamp'", "Kd"),
]


@pytest.mark.parametrize("obj, mtl, culprit, where, field", [case[1:] for case in BAD_OBJ],
                         ids=[case[0] for case in BAD_OBJ])
def test_bad_obj_scene(tmp_path, obj, mtl, culprit, where, field):
    with pytest.raises(SceneError) as caught:
        load_scene(obj_scene(tmp_path, obj, mtl))
    message = str(caught.value)
    assert message.startswith(f"{tmp_path / culprit}: ") and f"field '{field}'" in message
    assert where is None or f": {where}: " in message


# --- Importance ---------------------------------------------------------------------------


def test_importance_tables_parse_into_dataclasses(tmp_path):
    document = scene_document()
    document["scene"].update(unit="cm", combine="sum")
    document["importance"][2].update(direction=[0, 0, 2], half_angle=30, samples=100)
    document["importance"].append({"type": "camera", "eye": [0, 0, 1], "target": [0, 0, 0],
                                   "up": [0, 1, 0], "fov": 30, "resolution": [4, 4]})
    scene = load_scene(write(tmp_path, document))
    camera, path, volume, statue, unnamed = scene.importance
    assert scene.combine == "sum"
    assert isinstance(camera, Camera) and camera.name == "cam"
    assert_allclose(camera.eye, [0.005, 0.005, 0.01])
    assert_allclose(camera.up, [0, 1, 0])
    assert (camera.fov, camera.resolution) == (40.0, (32, 24))
    assert isinstance(path, CameraPath) and path.frames == 10 and path.eyes.shape == (2, 3)
    assert_allclose(path.eyes[1], [0.02, 0, 0.01])
    assert_allclose(path.targets, 0)
    assert isinstance(volume, ViewVolume) and volume.samples == 100
    assert_allclose(volume.hi, 0.01)
    assert_allclose(volume.direction, [0, 0, 1])
    assert volume.half_angle == 30.0
    assert statue == ObjectImportance("statue", ("floor",))
    assert unnamed.name == "camera4"


@pytest.fixture
def load_scene_of(tmp_path):
    """Load the scene document with ``source`` as its only importance source; return it."""
    def load(source):
        document = scene_document()
        document["importance"] = [source]
        return load_scene(write(tmp_path, document)).importance[0]
    return load


def test_volume_defaults(load_scene_of):
    volume = load_scene_of({"type": "volume", "name": "v", "min": [0, 0, 0], "max": [1, 2, 3]})
    assert (volume.direction, volume.half_angle, volume.samples) == (None, None, 4096)


def source(index, **fields):
    """Importance source ``index`` of the scene document, with ``fields`` replaced
    (a value None deletes the field)."""
    table = dict(scene_document()["importance"][index], **fields)
    return {key: value for key, value in table.items() if value is not None}


BAD_IMPORTANCE = [  # id, table, name, field
    ("fov 0", source(0, fov=0), "cam", "fov"),
    ("fov 180", source(0, fov=180), "cam", "fov"),
    ("resolution 0", source(0, resolution=[0, 24]), "cam", "resolution"),
    ("resolution float", source(0, resolution=[32.0, 24]), "cam", "resolution"),
    ("up parallel to view", source(0, up=[0, 0, -3]), "cam", "up"),
    ("up zero", source(0, up=[0, 0, 0]), "cam", "up"),
    ("eye at target", source(0, eye=[0.5, 0.5, 0]), "cam", "target"),
    ("near negative", source(0, near=-0.1), "cam", "near"),
    ("eye missing", source(0, eye=None), "cam", "eye"),
    ("eye a string", source(0, eye="origin"), "cam", "eye"),
    ("unknown camera key", source(0, aperture=2), "cam", "aperture"),
    ("one keyframe", source(1, keyframes=[{"eye": [0, 1, 0], "target": [0, 0, 0]}]),
     "walk", "keyframes"),
    ("frames 1", source(1, frames=1), "walk", "frames"),
    ("unknown keyframe key", source(1, keyframes=[{"eye": [0, 1, 0], "target": [0, 0, 0]},
                                                  {"eye": [1, 0, 0], "at": [0, 0, 0]}]),
     "walk", "keyframes[1].at"),
    ("keyframe up parallel", source(1, keyframes=[{"eye": [0, 1, 0], "target": [0, 0, 0]},
                                                  {"eye": [0, 0, 1], "target": [0, 0, 0]}]),
     "walk", "up"),
    ("min not below max", source(2, max=[1, 0, 1]), "seats", "max"),
    ("direction without half_angle", source(2, direction=[0, 0, 1]), "seats", "direction"),
    ("zero direction", source(2, direction=[0, 0, 0], half_angle=10), "seats", "direction"),
    ("half_angle 0", source(2, direction=[0, 0, 1], half_angle=0), "seats", "half_angle"),
    ("half_angle 181", source(2, direction=[0, 0, 1], half_angle=181), "seats", "half_angle"),
    ("samples 0", source(2, samples=0), "seats", "samples"),
    ("no surfaces", source(3, surfaces=[]), "statue", "surfaces"),
    ("unknown surface", source(3, surfaces=["roof"]), "statue", "surfaces"),
    ("name not a string", source(3, name=7), "importance #0", "name"),
]


@pytest.mark.parametrize("table, name, field", [case[1:] for case in BAD_IMPORTANCE],
                         ids=[case[0] for case in BAD_IMPORTANCE])
def test_bad_importance_names_the_source_and_field(load_scene_of, table, name, field):
    with pytest.raises(SceneError) as caught:
        load_scene_of(table)
    where = name if name.startswith("importance #") else f"importance '{name}'"
    assert f": {where}: field '{field}': " in str(caught.value)


def test_duplicate_importance_names(tmp_path):
    document = scene_document()
    document["importance"][1]["name"] = "cam"
    with pytest.raises(SceneError, match=r"importance 'cam': field 'name'"):
        load_scene(write(tmp_path, document))


# --- Fuzzing --------------------------------------------------------------------------------


KEYS = ["scene", "surface", "importance", "include", "name", "unit", "combine", "reflectance",
        "emission", "two_sided", "polygons", "mesh", "transform", "scale", "rotate", "translate",
        "remesh", "type", "eye", "target", "up", "fov", "resolution", "keyframes", "frames", "min",
        "max", "direction", "half_angle", "samples", "surfaces"]
scalars = st.one_of(st.booleans(), st.integers(-2 ** 63, 2 ** 63 - 1), st.floats(),
                    st.text(max_size=6), st.sampled_from(["m", "mm", "max", "camera", "volume",
                                                          "object", "path", "floor", "x.ply",
                                                          "x.mgf"]))
vectors = st.lists(st.floats(-10, 10) | st.integers(-3, 3), min_size=3, max_size=3)
values = st.recursive(
    scalars | vectors,
    lambda inner: st.lists(inner, max_size=5)
    | st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=4), inner, max_size=4),
    max_leaves=16)


def locations(document):
    """Every (table, key) of a document's tables, items of lists included."""
    found, stack = [], [document]
    while stack:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for key, value in items:
            found.append((node, key))
            if isinstance(value, (dict, list)):
                stack.append(value)
    return found


def assert_scene_or_scene_error(path):
    try:
        assert isinstance(load_scene(path), Scene)
    except SceneError:
        pass


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_field_values(tmp_path_factory, data):
    document = scene_document()
    for _ in range(data.draw(st.integers(1, 3))):
        table, key = data.draw(st.sampled_from(locations(document)))
        table[key] = data.draw(values)
    assert_scene_or_scene_error(write(tmp_path_factory.getbasetemp(), document, "fuzz.toml"))


@settings(max_examples=100, deadline=None)
@given(document=st.dictionaries(st.sampled_from(KEYS[:4]) | st.text(max_size=4), values,
                                max_size=3))
def test_fuzz_documents(tmp_path_factory, document):
    assert_scene_or_scene_error(write(tmp_path_factory.getbasetemp(), document, "random.toml"))


@settings(max_examples=50, deadline=None)
@given(text=st.text(max_size=60))
def test_fuzz_text(tmp_path_factory, text):
    path = write(tmp_path_factory.getbasetemp(), "[scene]\n" + text, "text.toml")
    assert_scene_or_scene_error(path)


@pytest.mark.parametrize("mgf_sides", [None, 1, 2])
def test_mgf_sides_is_the_default_of_included_materials_that_do_not_say(tmp_path, mgf_sides):
    # white loses its 'sides 1' line; lamp keeps 'sides 2' whatever the default
    write(tmp_path, BOX_MGF.replace("\tsides 1\n", ""), "box.mgf")
    header = {"name": "box"} if mgf_sides is None else {"name": "box", "mgf_sides": mgf_sides}
    scene = load_scene(write(tmp_path, {"scene": header, "include": "box.mgf"}))
    white, lamp = scene.surfaces
    assert white.two_sided == (mgf_sides == 2) and lamp.two_sided


def test_a_camera_near_plane_is_read_in_the_scene_unit(tmp_path):
    document = scene_document()
    document["scene"]["unit"] = "cm"
    document["importance"] = [
        {"type": "camera", "name": "cam", "eye": [50, 10, 50], "target": [50, 100, 50],
         "up": [0, 0, 1], "fov": 60, "resolution": [16, 9], "near": 5}]
    path = write(tmp_path, document)
    (camera,) = load_scene(path).importance
    assert camera.near == pytest.approx(0.05)  # 5 cm
