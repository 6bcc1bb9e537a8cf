"""The scene as the solver sees it: surfaces with materials and planar faces, importance sources.

All geometry is in metres (the loader converts from the scene's ``unit``);
emission is radiant exitance in W/m^2, reflectance is dimensionless.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from .errors import NonFiniteError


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
    """

    name: str
    rho: np.ndarray
    E: np.ndarray
    two_sided: bool
    vertices: np.ndarray
    faces: np.ndarray
    remesh: float | None = None


@dataclass(frozen=True)
class Camera:
    """A pinhole camera; pixel (0, 0) is the top left, aspect = width / height.

    ``near`` (m) is the distance of the near clipping plane, as in OpenGL:
    what lies closer to the eye along the view direction is not seen (a view
    set up with an eye just behind a wall, as RenderPark's office view is).
    """

    name: str
    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov: float
    resolution: tuple[int, int]
    near: float = 0.0


@dataclass(frozen=True)
class CameraPath:
    """Keyframes ``(eye, target)`` interpolated smoothly over ``frames`` frames."""

    name: str
    eyes: np.ndarray
    targets: np.ndarray
    up: np.ndarray
    fov: float
    resolution: tuple[int, int]
    frames: int


@dataclass(frozen=True)
class ViewVolume:
    """An audience: viewers anywhere in the box ``[lo, hi]``, optionally looking into a cone."""

    name: str
    lo: np.ndarray
    hi: np.ndarray
    direction: np.ndarray | None
    half_angle: float | None
    samples: int


@dataclass(frozen=True)
class ObjectImportance:
    """Uniform importance per unit area on the named surfaces."""

    name: str
    surfaces: tuple[str, ...]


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
    combine : str
        How several importance sources combine per element: "max" or "sum".
    """

    name: str
    surfaces: tuple[Surface, ...]
    path: str = ""
    importance: tuple = field(default_factory=tuple)
    combine: str = "max"


SOURCE_TYPES = {"camera": Camera, "path": CameraPath, "volume": ViewVolume,
                "object": ObjectImportance}


def source_record(source):
    """A JSON-ready dict of an importance source: its ``type`` and fields (arrays as lists).

    Examples
    --------
    >>> cam = Camera("c", np.zeros(3), np.ones(3), np.array([0, 0, 1.0]), 45.0, (4, 3))
    >>> source_from_record(source_record(cam)).resolution
    (4, 3)
    """
    kind = next(k for k, cls in SOURCE_TYPES.items() if isinstance(source, cls))
    record = {"type": kind}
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
    grey = np.all(rho == rho[:, :1]) and np.all(E == E[:, :1])
    return (rho[:, :1], E[:, :1]) if grey and grey_channels else (rho, E)
