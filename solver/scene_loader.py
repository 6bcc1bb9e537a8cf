"""Read a scene file into a validated :class:`solver.scene.Scene`.

Three formats, chosen by the file's extension:

``.toml``
    ``[scene]`` (``name``; ``unit`` = "m" | "cm" | "mm" | "in" | "ft", default "m";
    ``combine`` = "max" | "sum", default "max"), one ``[[surface]]`` table per surface
    (``name``, ``reflectance``, ``emission``, ``two_sided``, exactly one of ``polygons``
    and ``mesh``, optional ``transform`` {``scale``, ``rotate``, ``translate``} and
    ``remesh``) and ``[[importance]]`` tables of ``type`` "camera", "path", "volume" or
    "object". Geometry, eyes, targets and volume corners are converted to metres.
    A top-level ``include`` (a file name or an array of them, relative to the TOML file;
    ``.mgf`` or ``.obj``) brings in whole scenes with their materials, read as
    :func:`load_scene` reads them (so in their own units, metres): their surfaces come
    first, in order, then the ``[[surface]]`` tables (optional with an ``include``), and
    ``[[importance]]`` objects may name them. Surface names must be unique across all.
    ``[scene] mgf_sides`` (1 or 2, default 1) is the ``sides`` of included MGF
    materials that do not say. A camera may give ``near`` (m, default 0): its near
    clipping plane.
``.obj``
    An OBJ with its MTL: one surface per material, named after it, ``Kd`` its
    reflectance and ``Ke`` its emission (W/m^2); coordinates are in metres.
``.mgf``
    MGF 2.0, read by :func:`solver.mgf.load_mgf` (which documents its conventions).

Every problem is one :class:`~solver.errors.SceneError` naming the file, the table and
the field. Inline polygons are validated strictly (finite, planar, of non-zero area, not
crossing themselves). Faces read from mesh files may be degenerate: they are kept, for
:func:`solver.prepare.prepare_scene` to remove and report; but a face that crosses itself
(a bow-tie, whose loops' areas cancel) is an error from any file. No face is ever dropped here;
faces that are not triangles or planar convex quads are ear-clipped into triangles that
keep the polygon's orientation.
"""
from __future__ import annotations

import datetime
import math
import os
import tomllib
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from .config import TOLERANCES
from .errors import SceneError, SceneWarning
from .mgf import load_mgf, mgf_geometry
from .polygons import Polygons, bounding_diagonal, polygon_faces
from .scene import Camera, CameraPath, ObjectImportance, Scene, Surface, ViewVolume
from .scene import source_from_record as scene_source_from_record

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
"""Metres per scene unit."""

MESH_FORMATS = (".obj", ".ply", ".stl", ".mgf")
"""Extensions of the mesh files a surface's ``mesh`` may name."""

INCLUDE_FORMATS = (".mgf", ".obj")
"""Extensions of the scene files a TOML scene's ``include`` may name."""

IN_CODE = "<code>"
"""The file name in errors about surfaces and cameras built by :func:`make_surface` and
:func:`make_camera`."""

SURFACE_KEYS = ("name", "reflectance", "emission", "two_sided", "polygons", "mesh",
                "transform", "remesh")


# --- Values of TOML fields -------------------------------------------------------------


class _Invalid(ValueError):
    """A value that does not fit its field; the caller names the file, table and field."""


_REQUIRED = object()
_KINDS = ((bool, "a boolean"), (int, "an integer"), (float, "a float"), (str, "a string"),
          (list, "an array"), (dict, "a table"))


def _kind(value):
    """The TOML name of a value's type, for messages (the Python one for values built in
    code that TOML has no name for)."""
    if value is None:
        return "None"
    if isinstance(value, (datetime.date, datetime.time)):
        return "a date or time"
    return next((name for kind, name in _KINDS if isinstance(value, kind)),
                f"a {type(value).__name__}")


def _real(value):
    """A finite number (an integer or a float, not a boolean) as a float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Invalid(f"must be a number, not {_kind(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise _Invalid("is too large") from None
    if not math.isfinite(number):
        raise _Invalid("must be finite")
    return number


def _typed(kind, description):
    """A parser accepting values of Python type ``kind`` (booleans only if ``kind`` is bool)."""
    def read(value):
        if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
            raise _Invalid(f"must be {description}, not {_kind(value)}")
        return value
    return read


_integer = _typed(int, "an integer")
_flag = _typed(bool, "true or false")
_table = _typed(dict, "a table")


def _text(value):
    """A non-empty string."""
    if not _typed(str, "a string")(value):
        raise _Invalid("must not be empty")
    return value


def _file_names(value):
    """A file name, or a non-empty array of them: list of str."""
    if isinstance(value, list):
        return _items(_text, "item", least=1)(value)
    if not isinstance(value, str):
        raise _Invalid(f"must be a file name or an array of them, not {_kind(value)}")
    return [_text(value)]


def _items(parse, label, length=None, least=0):
    """A parser of arrays whose items ``parse`` reads; messages name the item."""
    def read(value):
        if not isinstance(value, list):
            raise _Invalid(f"must be an array, not {_kind(value)}")
        if length is not None and len(value) != length:
            raise _Invalid(f"must have {length} items, not {len(value)}")
        if len(value) < least:
            raise _Invalid(f"must have at least {least} items, not {len(value)}")
        out = []
        for i, item in enumerate(value):
            try:
                out.append(parse(item))
            except _Invalid as error:
                raise _Invalid(f"{label} {i}: {error}") from None
        return out
    return read


def _checked(parse, test, message):
    """``parse``, then ``test`` on the result (true, or all true, when it is good)."""
    def read(value):
        result = parse(value)
        if not np.all(test(result)):
            raise _Invalid(message)
        return result
    return read


def _choice(*options):
    """A parser accepting one of the strings ``options``."""
    def read(value):
        if not isinstance(value, str) or value not in options:
            raise _Invalid(f"must be one of {', '.join(map(repr, options))}")
        return value
    return read


def _vector(value):
    """A 3-vector within ±max_coordinate: (3,) float64."""
    vector = np.array(_items(_real, "component", length=3)(value))
    if not (np.abs(vector) <= TOLERANCES.max_coordinate).all():
        raise _Invalid(f"components must be within ±{TOLERANCES.max_coordinate:g}")
    return vector


def _triple(value):
    """A number (for all three) or an array of three: (3,) float64."""
    if isinstance(value, list):
        return np.array(_items(_real, "component", length=3)(value))
    return np.full(3, _real(value))


_reflectance = _checked(_triple, lambda c: (c >= 0) & (c < 1), "each component must be in [0, 1)")
_emission = _checked(_triple, lambda c: (c >= 0) & (c <= TOLERANCES.max_emission),
                     f"each component must be in [0, {TOLERANCES.max_emission:g}] (W/m^2)")
_scale = _checked(_triple, lambda s: s != 0, "each component must be nonzero")
_positive = _checked(_real, lambda x: x > 0, "must be > 0")
_direction = _checked(_vector, lambda v: np.any(v != 0), "must be nonzero")
_fov = _checked(_real, lambda x: 0 < x < 180, "must be in (0, 180) degrees")
_distance = _checked(_real, lambda x: x >= 0, "must be >= 0")
_half_angle = _checked(_real, lambda x: 0 < x <= 180, "must be in (0, 180] degrees")
_resolution = _checked(_items(_integer, "item", length=2), lambda r: min(r) > 0,
                       "width and height must be > 0")
_frames = _checked(_integer, lambda n: n >= 2, "must be >= 2")
_sides = _checked(_integer, lambda n: n in (1, 2), "must be 1 or 2")
_samples = _checked(_integer, lambda n: n > 0, "must be > 0")
_polygon_list = _items(_items(_vector, "vertex", least=3), "polygon", least=1)


@dataclass(frozen=True)
class _Table:
    """A TOML table being read, and where it is, for error messages."""

    path: Path | str
    where: str | None
    data: dict
    prefix: str = ""

    def error(self, key, message):
        """The SceneError about field ``key`` of this table."""
        return SceneError(self.path, message, self.where, self.prefix + key)

    def only(self, *allowed):
        """Raise a SceneError for the first key not in ``allowed``."""
        for key in self.data:
            if key not in allowed:
                raise self.error(key, f"unknown key; expected one of: {', '.join(allowed)}")

    def get(self, key, parse, default=_REQUIRED):
        """The value of ``key`` read by ``parse``, or ``default`` when absent."""
        if key not in self.data:
            if default is _REQUIRED:
                raise self.error(key, "required but missing")
            return default
        try:
            return parse(self.data[key])
        except _Invalid as error:
            raise self.error(key, str(error)) from None

    def table(self, key, where=None):
        """The sub-table ``key``: a required one called ``where``, or (by default) an
        optional one of this table, empty when absent, its fields named ``key.field``."""
        if where is not None:
            return _Table(self.path, where, self.get(key, _table))
        return _Table(self.path, self.where, self.get(key, _table, {}), f"{self.prefix}{key}.")


def _is_file(path):
    """Whether ``path`` names an existing file (False for names the OS refuses)."""
    try:
        return Path(path).is_file()
    except (OSError, ValueError):
        return False


# --- Surfaces ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Draft:
    """A surface as read, before the scene's size (which sets the zero-area threshold) is known."""

    path: Path | str
    where: str
    field: str
    name: str
    rho: np.ndarray
    E: np.ndarray
    two_sided: bool
    remesh: float | None
    vertices: np.ndarray
    polygons: Polygons
    strict: bool
    label: Callable[[int], str]

    def error(self, index, message):
        """The SceneError about polygon ``index``."""
        return SceneError(self.path, f"{self.label(index)} {message}", self.where, self.field)

    def build(self, min_area):
        """The validated Surface; ``min_area`` (m^2) is the zero-area threshold.

        Each polygon split into triangles for being bent is a ``SceneWarning``
        naming the file, the surface and the polygon, and is listed in the
        Surface's ``split``.
        """
        split = []

        def warn(index, message):
            split.append(int(index))
            warnings.warn(SceneWarning(self.path, f"{self.label(index)} {message}", self.where,
                                       self.field), stacklevel=6)
        faces = polygon_faces(self.vertices, self.polygons, min_area, self.strict, self.error,
                              warn)
        return Surface(name=self.name, rho=self.rho, E=self.E, two_sided=self.two_sided,
                       vertices=self.vertices, faces=faces, remesh=self.remesh,
                       split=tuple(split))


def _build(drafts, others=()):
    """The Surfaces of a scene's drafts, with the zero-area threshold of the whole scene:
    the drafts and the Surfaces ``others`` it already has."""
    if not drafts:
        return ()
    diagonal = bounding_diagonal([d.vertices for d in drafts] + [s.vertices for s in others])
    return tuple(draft.build(TOLERANCES.min_face_area * diagonal ** 2) for draft in drafts)


def _surface_draft(table, unit, memory_budget_mb=None):
    """Read one ``[[surface]]`` table; geometry is converted to metres by ``unit``."""
    name = table.get("name", _text)
    table = replace(table, where=f"surface {name!r}")
    table.only(*SURFACE_KEYS)
    given = [key for key in ("polygons", "mesh") if key in table.data]
    if len(given) != 1:
        raise table.error("polygons", "give exactly one of 'polygons' and 'mesh'")
    field = given[0]
    if field == "polygons":
        vertices, polygons = _inline(table.get("polygons", _polygon_list))
    else:
        vertices, polygons = _mesh_file(table, memory_budget_mb)
    linear, shift, mirrored = _placement(table.table("transform"))
    with np.errstate(over="ignore", invalid="ignore"):
        vertices = (vertices @ linear.T + shift) * unit
    if not (np.abs(vertices) <= TOLERANCES.max_coordinate).all():
        raise table.error(field, "coordinates must be finite and within "
                                 f"±{TOLERANCES.max_coordinate:g} m after transform and unit")
    remesh = table.get("remesh", _positive, None)
    label = "polygon" if field == "polygons" else "face"
    return _Draft(
        table.path, table.where, field, name, table.get("reflectance", _reflectance),
        table.get("emission", _emission, np.zeros(3)), table.get("two_sided", _flag, False),
        None if remesh is None else remesh * unit, vertices,
        polygons.reversed() if mirrored else polygons, field == "polygons",
        lambda i: f"{label} {i}")


def _inline(polygons):
    """Vertices (m, 3) shared where equal, and Polygons, of a list of (n_i, 3) vertex lists."""
    points = np.array([vertex for polygon in polygons for vertex in polygon])
    vertices, inverse = np.unique(points, axis=0, return_inverse=True)
    sizes = [len(polygon) for polygon in polygons]
    return vertices, Polygons(np.concatenate([[0], np.cumsum(sizes)]), inverse.reshape(-1))


def _placement(table):
    """The ``transform`` table as x -> linear @ x + shift, and whether it mirrors.

    Returns
    -------
    linear : (3, 3) float64
        Rotation about x, then y, then z (degrees) after the scale.
    shift : (3,) float64, scene units
    mirrored : bool
        An odd number of negative scale factors: vertex orders are then reversed so
        that the front side is the mirror image of the front side.
    """
    table.only("scale", "rotate", "translate")
    scale = table.get("scale", _scale, np.ones(3))
    rx, ry, rz = np.radians(table.get("rotate", _vector, np.zeros(3)))
    linear = _rotation(2, rz) @ _rotation(1, ry) @ _rotation(0, rx) @ np.diag(scale)
    return linear, table.get("translate", _vector, np.zeros(3)), np.prod(np.sign(scale)) < 0


def _rotation(axis, angle):
    """(3, 3) rotation by ``angle`` radians about coordinate ``axis`` (right-hand rule)."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    rotation = np.eye(3)
    rotation[i, i] = rotation[j, j] = np.cos(angle)
    rotation[j, i] = np.sin(angle)
    rotation[i, j] = -rotation[j, i]
    return rotation


def _mesh_file(table, memory_budget_mb):
    """Vertices (m, 3) float64 (scene units) and Polygons of the file named by ``mesh``."""
    name = table.get("mesh", _text)
    file = _beside(table, "mesh", name, MESH_FORMATS)
    if file.suffix.lower() == ".mgf":  # all its faces; its materials are not used
        return mgf_geometry(file, memory_budget_mb)
    from vtkmodules.util.numpy_support import vtk_to_numpy

    data = _read_polydata(file)
    if data is None or data.GetNumberOfPolys() == 0:
        raise table.error("mesh", f"{name!r} cannot be read as a mesh, or has no faces")
    if data.GetNumberOfStrips():
        raise table.error("mesh", f"{name!r} has triangle strips; save it with plain faces")
    cells = data.GetPolys()
    polygons = Polygons(vtk_to_numpy(cells.GetOffsetsArray()).astype(np.int64),
                        vtk_to_numpy(cells.GetConnectivityArray()).astype(np.int64))
    vertices = np.asarray(data.points, dtype=np.float64).reshape(-1, 3)
    wrong = (polygons.connectivity < 0) | (polygons.connectivity >= len(vertices))
    if wrong.any():
        face = np.searchsorted(polygons.offsets, np.argmax(wrong), side="right") - 1
        raise table.error("mesh", f"{name!r}: face {face} refers to a vertex it does not have")
    return vertices, polygons


def _beside(table, key, name, formats):
    """The Path of the file ``name`` (relative to the scene file) that field ``key`` names,
    checked to have one of the suffixes ``formats`` and to be a file that can be opened."""
    file = Path(table.path).parent / name
    if file.suffix.lower() not in formats:
        raise table.error(key, f"{name!r} is not one of the formats {', '.join(formats)}")
    if not _is_file(file):
        raise table.error(key, f"{name!r} does not exist (relative to the scene file)")
    try:
        with open(file, "rb"):
            pass
    except OSError as error:
        raise table.error(key, f"{name!r} cannot be read: {error.strerror}") from None
    return file


def _read_polydata(file):
    """The mesh in ``file`` as pyvista PolyData, or None if VTK cannot read it."""
    # imported here: pyvista takes seconds to import, and most scenes have no mesh file
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkObject

    shown = vtkObject.GetGlobalWarningDisplay()
    # VTK prints a bad file's errors over several lines; the caller raises one SceneError.
    vtkObject.GlobalWarningDisplayOff()
    try:
        data = pv.read(file)
    except Exception:  # VTK readers fail with assorted types; each means "cannot read"
        return None
    finally:
        vtkObject.SetGlobalWarningDisplay(shown)
    return data if isinstance(data, pv.PolyData) else None


def make_surface(name, polygons, rho, E=0.0, two_sided=False, remesh=None):
    """A validated Surface from polygons given in code, checked as inline TOML polygons are.

    Parameters
    ----------
    name : str
    polygons : sequence of (n_i, 3) array_like, float, m
        Planar polygons of 3 or more vertices; front side by the right-hand rule.
        Polygons of more than 4 vertices and non-convex quads are triangulated.
    rho : float or (3,) array_like
        Reflectance, each in [0, 1).
    E : float or (3,) array_like, W/m^2
        Emission (radiant exitance), each >= 0.
    two_sided : bool
    remesh : float, optional, m
        Target edge length of an isotropic remesh by ``prepare_scene``.

    Returns
    -------
    Surface
        Equal vertices shared; the zero-area threshold is relative to this
        surface's own bounding box.

    Raises
    ------
    SceneError
        Naming ``<code>``, the surface and the field.

    Examples
    --------
    >>> floor = make_surface("floor", [[(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]], 0.5)
    >>> floor.faces.tolist(), floor.rho.tolist()
    ([[0, 2, 3, 1]], [0.5, 0.5, 0.5])
    """
    data = {"name": name, "polygons": _as_toml(polygons), "reflectance": _as_toml(rho),
            "emission": _as_toml(E), "two_sided": two_sided}
    if remesh is not None:
        data["remesh"] = remesh
    draft = _surface_draft(_Table(IN_CODE, "surface", data), unit=1.0)
    return _build([draft])[0]


def _as_toml(value):
    """Values given in code as TOML would give them (arrays and tuples as lists, numpy
    scalars as Python ones), for the TOML parsers to check and word their errors."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_as_toml(v) for v in value]
    return value


# --- Importance sources -------------------------------------------------------------------


def _unit(vector):
    """A nonzero (3,) vector scaled to length 1 (first to its largest component, so that
    no square under- or overflows)."""
    vector = vector / np.abs(vector).max()
    return vector / np.linalg.norm(vector)


def _check_view(target_table, up_table, eye, target, up):
    """Raise if the view direction target - eye (m) is zero or parallel to ``up``."""
    view = target - eye
    if not view.any():
        raise target_table.error("target", "must differ from 'eye'")
    sine = np.linalg.norm(np.cross(_unit(up), _unit(view)))
    if sine < TOLERANCES.parallel:
        raise up_table.error("up", "must not be parallel to target - eye")


def _camera(table, name, unit, surfaces):
    eye, target = table.get("eye", _vector) * unit, table.get("target", _vector) * unit
    up = table.get("up", _direction)
    _check_view(table, table, eye, target, up)
    return Camera(name, eye, target, up, table.get("fov", _fov),
                  tuple(table.get("resolution", _resolution)),
                  table.get("near", _distance, 0.0) * unit)


def make_camera(name, eye, target, up, fov, resolution, near=0.0):
    """A validated Camera from values given in code, checked as a TOML camera table is.

    Parameters
    ----------
    name : str
    eye, target : (3,) array_like, float, m
    up : (3,) array_like, float
        Not parallel to ``target - eye``.
    fov : float, degrees
        Vertical field of view, in (0, 180).
    resolution : (2,) array_like, int
        Width and height in pixels.
    near : float, m
        Distance of the near clipping plane, >= 0.

    Returns
    -------
    Camera

    Raises
    ------
    SceneError
        Naming ``<code>``, the source and the field (``error.field``: "name", "eye",
        "target", "up", "fov", "resolution" or "near"; ``error.message`` the problem alone).

    Examples
    --------
    >>> make_camera("c", (0, 0, 1), (0, 0, 0), (0, 1, 0), 45, (16, 9)).resolution
    (16, 9)
    """
    data = {"name": name, "eye": _as_toml(eye), "target": _as_toml(target), "up": _as_toml(up),
            "fov": _as_toml(fov), "resolution": _as_toml(resolution), "near": _as_toml(near)}
    table = _Table(IN_CODE, "importance", data)
    name = table.get("name", _text)
    return _camera(replace(table, where=f"importance {name!r}"), name, 1.0, ())


def _camera_path(table, name, unit, surfaces):
    keyframes = table.get("keyframes", _items(_table, "keyframe", least=2))
    up = table.get("up", _direction)
    eyes, targets = [], []
    for i, data in enumerate(keyframes):
        key = _Table(table.path, table.where, data, f"keyframes[{i}].")
        key.only("eye", "target")
        eyes.append(key.get("eye", _vector) * unit)
        targets.append(key.get("target", _vector) * unit)
        _check_view(key, table, eyes[-1], targets[-1], up)
    return CameraPath(name, np.array(eyes), np.array(targets), up, table.get("fov", _fov),
                      tuple(table.get("resolution", _resolution)), table.get("frames", _frames))


def _volume(table, name, unit, surfaces):
    lo, hi = table.get("min", _vector) * unit, table.get("max", _vector) * unit
    if not (lo < hi).all():
        raise table.error("max", "must exceed 'min' in every component")
    cone = {"direction", "half_angle"} & table.data.keys()
    if len(cone) == 1:
        raise table.error(cone.pop(), "needs both 'direction' and 'half_angle', or neither")
    direction = table.get("direction", _direction, None)
    if direction is not None:
        direction = _unit(direction)
    return ViewVolume(name, lo, hi, direction, table.get("half_angle", _half_angle, None),
                      table.get("samples", _samples, 4096))


def _object(table, name, unit, surfaces):
    names = table.get("surfaces", _items(_text, "item", least=1))
    unknown = [n for n in names if n not in surfaces]
    if unknown:
        raise table.error("surfaces", f"the scene has no surface {unknown[0]!r}")
    return ObjectImportance(name, tuple(dict.fromkeys(names)))


_SOURCES = {
    "camera": (_camera, ("eye", "target", "up", "fov", "resolution", "near")),
    "path": (_camera_path, ("keyframes", "up", "fov", "resolution", "frames")),
    "volume": (_volume, ("min", "max", "direction", "half_angle", "samples")),
    "object": (_object, ("surfaces",)),
}


def _importance(path, index, data, unit, surfaces):
    """Read one ``[[importance]]`` table (number ``index``) into its dataclass."""
    table = _Table(path, f"importance #{index}", data)
    kind = table.get("type", _choice(*_SOURCES))
    name = table.get("name", _text, f"{kind}{index}")
    table = replace(table, where=f"importance {name!r}")
    read, keys = _SOURCES[kind]
    table.only("type", "name", *keys)
    return read(table, name, unit, surfaces)


#: Per importance source type: the parser of each field of its ``source_record``, with a
#: default where the record may lack it (absent, or JSON null where the field may be None).
_RECORD_FIELDS = {
    "camera": {"eye": _vector, "target": _vector, "up": _direction, "fov": _fov,
               "resolution": _resolution, "near": (_distance, 0.0)},
    "path": {"eyes": _items(_vector, "keyframe", least=2),
             "targets": _items(_vector, "keyframe", least=2), "up": _direction, "fov": _fov,
             "resolution": _resolution, "frames": _frames},
    "volume": {"lo": _vector, "hi": _vector, "direction": (_direction, None),
               "half_angle": (_half_angle, None), "samples": _samples},
    "object": {"surfaces": _items(_text, "item", least=1)},
}


def source_from_record(path, index, record):
    """The importance source of a ``scene.source_record`` read back (from stats.json),
    each field checked by the parser its TOML field has.

    Parameters
    ----------
    path : str or os.PathLike
        The file the record is from, for errors.
    index : int
        Its position there.
    record : object
        The record as JSON gave it.

    Returns
    -------
    Camera, CameraPath, ViewVolume or ObjectImportance

    Raises
    ------
    SceneError
        Naming ``path``, the source and the field.
    """
    if not isinstance(record, dict):
        raise SceneError(path, f"must be a table, not {_kind(record)}",
                         f"importance_sources[{index}]")
    table = _Table(path, f"importance_sources[{index}]", record)
    kind = table.get("type", _choice(*_RECORD_FIELDS))
    name = table.get("name", _text)
    table = replace(table, where=f"importance {name!r}")
    values = {}
    for key, parse in _RECORD_FIELDS[kind].items():
        parse, default = parse if isinstance(parse, tuple) else (parse, _REQUIRED)
        nullable = default is not _REQUIRED and record.get(key, 0) is None
        values[key] = default if nullable else table.get(key, parse, default)
    if kind == "camera":
        _check_view(table, table, values["eye"], values["target"], values["up"])
    if kind == "path" and len(values["eyes"]) != len(values["targets"]):
        raise table.error("targets", "must have as many items as 'eyes'")
    return scene_source_from_record({**record, **values})


def _check_unique(path, names, kind, included=None):
    """Raise a SceneError naming the first name used twice, or (``included``: name -> the
    file of each included surface) used by an included surface."""
    included = included or {}
    seen = set()
    for name in names:
        if name in included:
            raise SceneError(path, f"is also a surface of the included {included[name]!r}; "
                                   "names must be unique", f"{kind} {name!r}", "name")
        if name in seen:
            raise SceneError(path, "is used twice; names must be unique", f"{kind} {name!r}",
                             "name")
        seen.add(name)


# --- Scene files ----------------------------------------------------------------------------


def load_scene(path, memory_budget_mb=None):
    """Read and validate a scene file (``.toml``, ``.obj`` with its MTL, or ``.mgf``).

    Parameters
    ----------
    path : str or os.PathLike
    memory_budget_mb : float, optional
        MiB an MGF file (or one a TOML scene includes) may take as it is read
        (``solver.mgf.load_mgf``); None: a share of the available memory.

    Returns
    -------
    Scene
        Geometry in metres, faces (k, 4) int64 per surface (see the module
        docstring for the formats).

    Raises
    ------
    SceneError
        One line naming the file, the surface or importance source, and the field.
    """
    if not isinstance(path, (str, bytes)) and not hasattr(path, "__fspath__"):
        raise SceneError(IN_CODE, f"the scene file must be a path (str or os.PathLike), "
                                  f"not {type(path).__name__}")
    path = Path(os.fsdecode(path))
    readers = {".toml": _toml_scene, ".mgf": _mgf_scene, ".obj": None}
    if path.suffix.lower() not in readers:
        raise SceneError(path, f"unknown scene format {path.suffix!r}; "
                               "expected .toml, .obj or .mgf")
    if not _is_file(path):
        raise SceneError(path, "no such file")
    reader = readers[path.suffix.lower()]
    # an OBJ's faces are one line each: its size bounds what it holds
    return _obj_scene(path) if reader is None else reader(path, memory_budget_mb)


def _mgf_scene(path, memory_budget_mb):
    return load_mgf(path, memory_budget_mb=memory_budget_mb)


def _toml_scene(path, memory_budget_mb):
    top = _toml_document(path)
    top.only("scene", "include", "surface", "importance")
    header = top.table("scene", where="[scene]")
    header.only("name", "unit", "combine", "mgf_sides")
    name = header.get("name", _text)
    unit = UNITS[header.get("unit", _choice(*UNITS), "m")]
    included, origin = _included(top, header.get("mgf_sides", _sides, 1), memory_budget_mb)
    surfaces = top.get("surface", _items(_table, "surface", least=1),
                       [] if included else _REQUIRED)
    drafts = [_surface_draft(_Table(path, f"surface #{i}", data), unit, memory_budget_mb)
              for i, data in enumerate(surfaces)]
    _check_unique(path, [draft.name for draft in drafts], "surface", origin)
    names = set(origin) | {draft.name for draft in drafts}
    tables = top.get("importance", _items(_table, "importance"), [])
    sources = tuple(_importance(path, i, data, unit, names) for i, data in enumerate(tables))
    _check_unique(path, [source.name for source in sources], "importance")
    return Scene(name=name, surfaces=included + _build(drafts, included), path=str(path),
                 importance=sources, combine=header.get("combine", _choice("max", "sum"), "max"))


def _toml_document(path):
    """The top-level table of a TOML file."""
    try:
        with open(path, "rb") as file:
            return _Table(path, None, tomllib.load(file))
    except tomllib.TOMLDecodeError as error:
        raise SceneError(path, f"malformed TOML: {error}") from None
    except UnicodeDecodeError as error:
        raise SceneError(path, f"not UTF-8 text: {error}") from None


def _included(top, mgf_sides, memory_budget_mb):
    """The surfaces of the scene files ``include`` names, in order, and the name -> file
    (as ``include`` gives it) of each of them; MGF files take ``mgf_sides`` where a
    material says nothing (RenderPark drew the Graz office two-sided)."""

    surfaces, origin = [], {}
    for name in top.get("include", _file_names, []):
        file = _beside(top, "include", name, INCLUDE_FORMATS)
        scene = (load_mgf(file, default_sides=mgf_sides, memory_budget_mb=memory_budget_mb)
                 if file.suffix.lower() == ".mgf" else load_scene(file))
        for surface in scene.surfaces:
            if surface.name in origin:
                raise top.error("include", f"{name!r} and {origin[surface.name]!r} both have a "
                                           f"surface {surface.name!r}; names must be unique")
            origin[surface.name] = name
            surfaces.append(surface)
    return tuple(surfaces), origin


def _obj_statements(path):
    """(line number, words) of each statement of an OBJ or MTL file, comments left out."""
    with open(path, encoding="utf-8", errors="replace") as file:
        for number, line in enumerate(file, 1):
            words = line.split("#", 1)[0].split()
            if words:
                yield number, words


def _obj_scene(path):
    """One surface per material of an OBJ file (metres), Kd and Ke from its MTL files."""
    vertices, groups, libraries = [], {}, []
    material = None
    for number, (key, *args) in _obj_statements(path):
        try:
            if key == "v":
                vertices.append(_obj_numbers(args[:3], (3,)))
            elif key == "f":
                if material is None:
                    raise SceneError(path, f"line {number}: a face before any 'usemtl'",
                                     field="usemtl")
                faces, lines = groups.setdefault(material, ([], []))
                faces.append(_items(_obj_index(len(vertices)), "vertex", least=3)(args))
                lines.append(number)
            elif key == "usemtl":
                material = " ".join(args)
            elif key == "mtllib":
                libraries.append((" ".join(args), number))
        except _Invalid as error:
            raise SceneError(path, f"line {number}: {error}", field=key) from None
    if not groups:
        raise SceneError(path, "has no faces", field="f")
    materials = _obj_materials(path, libraries)
    vertices = np.array(vertices).reshape(-1, 3)
    drafts = [_obj_draft(path, vertices, name, *groups[name], *materials.get(name, (None, {})))
              for name in groups]
    return Scene(name=path.stem, surfaces=_build(drafts), path=str(path))


def _obj_numbers(words, counts):
    """The finite numbers of a statement, as many as one of ``counts``: (n,) float64."""
    try:
        values = np.array([float(word) for word in words])
    except ValueError:
        values = np.empty(0)
    if len(values) not in counts or not np.isfinite(values).all():
        raise _Invalid(f"expected {' or '.join(map(str, counts))} finite numbers")
    return values


def _obj_index(count):
    """A parser of ``f`` items (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``) into 0-based indices
    of the ``count`` vertices defined so far (negative ones count back from the last)."""
    def read(word):
        try:
            index = int(word.split("/")[0])
        except ValueError:
            index = 0
        index = index - 1 if index > 0 else count + index
        if not 0 <= index < count:
            raise _Invalid(f"{word!r} is not one of the {count} vertices defined so far")
        return index
    return read


def _obj_materials(path, libraries):
    """Material name -> (MTL file, {key: (words, line)}) for the ``Kd`` and ``Ke`` of each."""
    if not libraries:
        raise SceneError(path, "no 'mtllib' line; reflectance (Kd) and emission (Ke) come "
                               "from an MTL file", field="mtllib")
    materials = {}
    for name, number in libraries:
        mtl = path.parent / name
        if not _is_file(mtl):
            raise SceneError(path, f"line {number}: MTL file {name!r} not found", field="mtllib")
        current = None
        for line, (key, *args) in _obj_statements(mtl):
            if key == "newmtl":
                current = materials[" ".join(args)] = (mtl, {})
            elif key in ("Kd", "Ke") and current is not None:
                current[1][key] = (args, line)
    return materials


def _obj_draft(path, vertices, name, faces, lines, mtl, entries):
    """The draft surface of material ``name``: its faces (index lists) and their line numbers."""
    where = f"surface {name!r}"
    if mtl is None:
        raise SceneError(path, f"line {lines[0]}: material {name!r} is not defined in any "
                               "MTL file that 'mtllib' names", where, "usemtl")
    polygons = Polygons.from_lists(faces)
    used, local = np.unique(polygons.connectivity, return_inverse=True)
    return _Draft(path, where, "f", name, _mtl_colour(mtl, where, entries, "Kd", _reflectance),
                  _mtl_colour(mtl, where, entries, "Ke", _emission, np.zeros(3)), False, None,
                  vertices[used], Polygons(polygons.offsets, local.reshape(-1)), False,
                  lambda i: f"the face on line {lines[i]}")


def _mtl_colour(mtl, where, entries, key, parse, default=_REQUIRED):
    """The colour ``key`` (1 or 3 numbers) of one material, read by ``parse``."""
    if key not in entries:
        if default is _REQUIRED:
            raise SceneError(mtl, "required but missing", where, key)
        return default
    words, line = entries[key]
    try:
        values = _obj_numbers(words, (1, 3))
        return parse(values.tolist() if len(values) == 3 else values.item())
    except _Invalid as error:
        raise SceneError(mtl, f"line {line}: {error}", where, key) from None
