"""The scene as the solver sees it: surfaces with materials and planar faces, importance sources.

All geometry is in metres (the loader converts from the scene's ``unit``);
emission is radiant exitance in W/m^2, reflectance is dimensionless.

The importance source types (``Camera`` and ``CameraPath`` of ``solver.cameras``,
``ViewVolume``, ``ObjectImportance``) derive from ``sources.ImportanceSource``:
each carries its rays (``sense``), its scene-file ``kind``, how it is named, the
views it offers (``cameras``) and how a picture draws it (``overlay``).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from .cameras import Camera, CameraPath
from .config import TOLERANCES
from .errors import NonFiniteError, SceneError
from .importance_sources import SurfaceImportance
from .overlays import Overlay, arrow_lines, box_lines
from .sources import ImportanceSource

#: A volume's cone axis is drawn this share of the scene's size long.
AXIS_LENGTH = 0.15


@dataclass(frozen=True)
class Surface:
    """One named surface: a material and a set of planar faces.

    Attributes
    ----------
    name : str
    rho : (3,) float64
        RGB reflectance in [0, 1).
    E : (3,) float64, W/m^2
        RGB emission (radiant exitance), >= 0.
    two_sided : bool
        False: only the front side (right-hand rule on the vertex order)
        reflects and emits.
    vertices : (m, 3) float64, m
    faces : (k, 4) int64
        Indices into ``vertices``; triangles repeat their last vertex
        (``faces[:, 3] == faces[:, 2]``), quads are planar and convex.
    remesh : float or None, m
        Target edge length of an isotropic remesh requested in the scene.
    split : tuple of int
        The polygons (numbered as in the scene file) the loader split into
        triangles because they were slightly bent (``Tolerances.split_planarity``).
    """

    name: str
    rho: np.ndarray
    E: np.ndarray
    two_sided: bool
    vertices: np.ndarray
    faces: np.ndarray
    remesh: float | None = None
    split: tuple[int, ...] = ()


@dataclass(frozen=True)
class ViewVolume(ImportanceSource):
    """An audience: viewers anywhere in the box ``[lo, hi]``, optionally looking into a cone.

    As an importance source it senses through ``samples`` random viewers, one
    random direction each (``rays``), drawn with the solve's seed.
    """

    name: str
    lo: np.ndarray
    hi: np.ndarray
    direction: np.ndarray | None
    half_angle: float | None
    samples: int

    kind: ClassVar[str] = "volume"
    label: ClassVar[str] = "audience volume"
    seen_field: ClassVar[str] = "min"
    seeded: ClassVar[bool] = True

    def ray_budget(self, subpixels):
        """Its viewers, one ray each, one frame (``ImportanceSource.ray_budget``)."""
        return self.samples, self.samples, 1, "viewers", "samples"

    def sense(self, scene, trace, rng, pixel_rays):
        """Its one frame: ``trace`` of its viewers' rays."""
        return [trace(*self.rays(rng))]

    def rays(self, rng):
        """``samples`` viewers uniform in the box, one direction each: (N, 3) origins, m,
        and unit directions, float64; directions uniform on the sphere, or in the cone
        of ``half_angle`` degrees about ``direction``."""
        n = self.samples
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        origins = lo + (hi - lo) * rng.random((n, 3))
        if self.direction is None:
            return origins, _cone_directions(rng, n, (0.0, 0.0, 1.0), 180.0)
        return origins, _cone_directions(rng, n, self.direction, self.half_angle)

    def overlay(self, size):
        """Its box, and its cone's axis as an arrow ``AXIS_LENGTH`` of ``size`` (m) long from
        the box's centre (``ImportanceSource.overlay``)."""
        lines = (box_lines(self.lo, self.hi),)
        if self.direction is not None:
            lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
            direction = np.asarray(self.direction, float)
            lines += (arrow_lines((lo + hi) / 2, direction / np.linalg.norm(direction),
                                  AXIS_LENGTH * size),)
        return Overlay("box", lines)


@dataclass(frozen=True)
class ObjectImportance(ImportanceSource):
    """Uniform importance per unit area on the named surfaces.

    As an importance source it casts no rays: its one frame is the uniform
    field (``SurfaceImportance``).
    """

    name: str
    surfaces: tuple[str, ...]

    kind: ClassVar[str] = "object"
    label: ClassVar[str] = "object"
    seen_field: ClassVar[str] = "surfaces"
    over_area: ClassVar[bool] = True

    def sense(self, scene, trace, rng, pixel_rays):
        """Its one frame, uniform on its surfaces; a SceneError for a name that is no
        surface of ``scene``."""
        names = [s.name for s in scene.surfaces]
        for name in self.surfaces:
            if name not in names:
                raise SceneError(scene.path, f"the scene has no surface {name!r}",
                                 where=f"importance {self.name!r}", field="surfaces")
        return [SurfaceImportance([names.index(name) for name in self.surfaces])]

    def overlay(self, size):
        """The outline of its surfaces (``ImportanceSource.overlay``)."""
        return Overlay("outline", surfaces=self.surfaces)


def _cone_directions(rng, n, axis, half_angle):
    """(n, 3) float64 unit directions uniform in the cone of ``half_angle`` degrees about ``axis``.

    Uniform in solid angle: cos(theta) uniform in [cos(half_angle), 1]; 180
    degrees is the whole sphere.
    """
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.eye(3)[np.argmin(np.abs(axis))]  # the axis least parallel to ``axis``
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    cos_max = np.cos(np.radians(half_angle))
    z = 1 - rng.random(n) * (1 - cos_max)
    phi = 2 * np.pi * rng.random(n)
    r = np.sqrt(np.clip(1 - z * z, 0, None))
    return (z[:, None] * axis + (r * np.cos(phi))[:, None] * u
            + (r * np.sin(phi))[:, None] * v)


@dataclass(frozen=True)
class Scene:
    """A loaded, validated scene.

    Attributes
    ----------
    name : str
    path : str
        The file it was read from ("" for scenes built in code).
    surfaces : tuple of Surface
    importance : tuple of Camera, CameraPath, ViewVolume or ObjectImportance
        The importance sources (``sources.ImportanceSource``).
    combine : str
        How several importance sources combine per element: "max" or "sum".
    """

    name: str
    surfaces: tuple[Surface, ...]
    path: str = ""
    importance: tuple = field(default_factory=tuple)
    combine: str = "max"


SOURCE_TYPES = {cls.kind: cls for cls in (Camera, CameraPath, ViewVolume, ObjectImportance)}
"""Each importance source type by its ``type`` in scene files and records."""


def source_record(source):
    """A JSON-ready dict of an importance source: its ``type`` and fields (arrays as lists).

    Examples
    --------
    >>> cam = Camera("c", np.zeros(3), np.ones(3), np.array([0, 0, 1.0]), 45.0, (4, 3))
    >>> source_from_record(source_record(cam)).resolution
    (4, 3)
    """
    record = {"type": source.kind}
    for f in fields(source):
        value = getattr(source, f.name)
        record[f.name] = value.tolist() if isinstance(value, np.ndarray) else value
    return record


def source_from_record(record):
    """The importance source a ``source_record`` dict describes."""
    cls = SOURCE_TYPES[record["type"]]
    values = {}
    for f in fields(cls):
        if f.name not in record:  # a field with a default, added after the record
            continue
        value = record[f.name]
        values[f.name] = (tuple(value) if f.name in ("resolution", "surfaces") else
                          np.asarray(value, float) if isinstance(value, list) else value)
    return cls(**values)


def materials(scene, grey_channels=True):
    """Reflectance and emission per surface: two (s, c) float64 arrays.

    c is 1 when every reflectance and emission is grey (and ``grey_channels``):
    the three channels would be three copies of one solve.
    """
    rho = np.array([s.rho for s in scene.surfaces], dtype=np.float64)
    E = np.array([s.E for s in scene.surfaces], dtype=np.float64)
    bad = ~(np.isfinite(rho).all(axis=1) & np.isfinite(E).all(axis=1))
    if bad.any():
        # a Surface built in code skips the loader's checks; NaN would spread to every leaf
        raise NonFiniteError(f"surface {scene.surfaces[int(np.argmax(bad))].name!r} has a "
                             "non-finite reflectance or emission")
    # the MGF reader's emission is ed / 683 of any ed, and code skips the loader's checks
    for values, field_name, out, within in (
            (rho, "reflectance", (rho < 0) | (rho >= 1), "[0, 1)"),
            (E, "emission", (E < 0) | (E > TOLERANCES.max_emission),
             f"[0, {TOLERANCES.max_emission:g}] W/m^2")):
        out = out.any(axis=1)
        if out.any():
            raise SceneError(scene.path or "<code>", f"must be in {within}, not "
                             f"{values[np.argmax(out)].tolist()}",
                             f"surface {scene.surfaces[int(np.argmax(out))].name!r}", field_name)
    grey = np.all(rho == rho[:, :1]) and np.all(E == E[:, :1])
    return (rho[:, :1], E[:, :1]) if grey and grey_channels else (rho, E)
