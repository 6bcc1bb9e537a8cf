"""Read a scene in the Materials and Geometry Format (MGF 2.0, Greg Ward, LBL).

:func:`load_mgf` returns a :class:`~solver.scene.Scene`; :func:`solver.scene_loader.load_scene`
calls it for files ending in ``.mgf``.

What is read
------------
Contexts
    ``o`` (nested object names), ``xf`` (``-t -rx -ry -rz -s -mx -my -mz``, ``-i N`` and
    arrays ``-a N``; nested: an enclosed transform acts first, then the enclosing one),
    ``i`` (includes, relative to the including file, with an optional transform),
    ``c`` / ``m`` / ``v`` named contexts in all four forms (``x``, ``x id``,
    ``x id =``, ``x id = template``), the unnamed context being a fresh default each time.
Vertices
    ``p`` and ``n`` set the current vertex. A vertex is looked up by name when a geometric
    entity uses it, and transformed by the transform in effect *then* (not when it was
    defined); redefining a name (``v a =`` again, or ``p`` after ``v a``) changes only the
    geometry that follows.
Geometry
    ``f`` (a polygon of 3 or more named vertices, front side by the right-hand rule; vertex
    normals shade, so they are not used here), and the primitives ``sph``, ``cyl``, ``cone``,
    ``ring``, ``torus`` (tessellated, see below) and ``prism`` (exact: its two end faces and
    one quadrilateral per edge). Polygons of more than 4 vertices, non-convex or non-planar
    quadrilaterals are split into triangles that keep their orientation
    (:func:`solver.polygons.polygon_faces`, in its lenient mode: degenerate faces are kept
    for :func:`solver.prepare.prepare_scene` to remove and report). A transform that mirrors
    (an odd number of ``-m*`` or a negative ``-s``) reverses the vertex order, so that the
    front side of the mirror image is the mirror image of the front side.
Materials
    ``sides``, ``rd``, ``td``, ``ed``, ``rs``, ``ts``, each of ``rd td ed rs ts`` taking the
    current colour (``cxy``, ``cspec``, ``cct``, ``cmix``). The solver is diffuse, so a
    surface's reflectance is the ``rd`` component alone; ``rs``, ``td`` and ``ts`` are read
    and checked (each value in [0, 1]; a material used with ``rd + rs + td + ts > 1``, which
    the specification forbids, is reported once as an :class:`MGFWarning`: ``cube.mgf`` has
    one) but not transported.

Anything else (``ir``, ``ies``, ``fh``, unknown keywords) is ignored and reported in one
:class:`MGFWarning` at the end: the first such keyword with its file and line, and how many
other keywords and uses there were.
A malformed line is a :class:`~solver.errors.SceneError` naming the file, ``where="line
N"`` and the entity as ``field``.

Conventions
-----------
Units
    MGF coordinates are metres by convention (the specification's default; a scene in other
    units carries a global ``xf -s``), so no unit conversion is made.
Sides
    A surface is one-sided unless its material says ``sides 2``. (The MGF specification's
    default is two-sided; this reader follows RenderPark, which treats the standard scenes as
    one-sided. ``default_sides=2`` gives the specification's default.)
Surfaces
    One :class:`~solver.scene.Surface` per (object path, material) pair, named
    ``"object/subobject/material"`` (just the material outside any object; ``"unnamed"`` for
    the unnamed material). A material redefined with different values, or the same path and
    name reached twice with different values, gets a suffix ``#2``, ``#3``... so that names
    are unique.
Colour
    Every colour is held as CIE 1931 XYZ with Y = 1. ``cxy x y`` is (x/y, 1, (1-x-y)/y)
    (x = 0, outside the spectrum locus but found in real scenes, is accepted);
    ``cspec`` (linear between its samples, zero outside its range) and ``cct T`` (Planck's
    law) are integrated at 1 nm over 380-780 nm against the CIE 1931 2-degree colour
    matching functions in the multi-lobe Gaussian fit of Wyman, Sloan and Shirley (JCGT
    2(2), 2013), rescaled so that an equal-energy spectrum has x = y = 1/3 exactly (black
    bodies come within 0.001 in x and y of the CIE tables: illuminant A, 2856 K, is
    (0.4467, 0.4082) for (0.4476, 0.4074)); ``cmix`` adds colours in proportion to
    their weights as luminances (exactly what mixing their spectra gives). XYZ is converted
    to linear RGB with the sRGB primaries (0.64, 0.33), (0.30, 0.60), (0.15, 0.06) and the
    **equal-energy white** (x = y = 1/3; MGF's neutral grey, so ``cxy 0.3333 0.3333`` is
    R = G = B), not D65. Negative channels (colours outside the gamut) are set to 0 and the
    triple rescaled to keep its luminance.
Reflectance
    ``rho = clip(rgb * rd, 0, 0.999)`` with ``rgb`` of luminance
    ``RGB_LUMINANCE @ rgb = 1``: the luminance of rho is ``rd`` unless the clip bites (a
    saturated colour of high ``rd``).
Emission
    ``ed`` is in lumens per square metre (luminous emittance). With the luminous efficacy
    K = 683 lm/W of the photometric definition, the RGB radiant exitance is
    ``E = rgb * ed / 683`` W/m^2, ``rgb`` of luminance 1 as above: the luminance-weighted
    sum ``RGB_LUMINANCE @ E`` is ``ed / 683`` W/m^2. (So a grey ``ed 683`` is E = 1 W/m^2 in
    every channel. Radiance's translators use the 179 lm/W of white light instead, which
    gives 683/179 = 3.8 times more power.)
Tessellation
    Curved primitives have their vertices on the exact surface, at :data:`SEGMENTS` (16)
    steps of 360/16 degrees around every circle: ``cyl`` and ``cone`` give 16 quadrilaterals
    (triangles at an apex), ``ring`` 16 (triangles when the inner radius is 0), ``sph`` 16
    around x 8 from pole to pole (triangles at the poles, 128 faces), ``torus`` 16 around
    its axis x 16 around its tube (256). Every face is planar. Inscribed facets fall short of
    the analytic area by less than (pi/16)^2 = 3.9%: a circle's inscribed 16-gon has
    sin(2 pi/16) / (2 pi/16) = 1 - 2.6% of its area, and a cylinder keeps 1 - 0.6% of its
    area, a sphere 1 - 3.2%, a torus 1 - 2.2%. ``segments=`` chooses another resolution.
"""
from __future__ import annotations

import math
import warnings
from collections import Counter
from itertools import chain
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .budget import BYTES_PER_FACE, budget_mb
from .config import TOLERANCES
from .errors import SceneError
from .polygons import Polygons, bounding_diagonal, polygon_faces
from .scene import Scene, Surface

SEGMENTS = 16
"""Facets around every circle of a tessellated ``sph``, ``cyl``, ``cone``, ``ring`` or ``torus``
(a sphere has ``SEGMENTS // 2`` bands from pole to pole, a torus ``SEGMENTS`` around its tube)."""

LUMINOUS_EFFICACY = 683.0
"""lm/W: ``ed`` (lm/m^2) / 683 is the luminance of the emission in W/m^2."""

MAX_REFLECTANCE = 0.999
"""Each reflectance channel is clipped into [0, MAX_REFLECTANCE]."""

RGB_PRIMARIES = ((0.64, 0.33), (0.30, 0.60), (0.15, 0.06))
"""CIE xy of the red, green and blue primaries (those of sRGB)."""

MAX_INCLUDE_DEPTH = 64
"""Most files open at once through ``i`` (each included by the one before)."""

MAX_INCLUDES = 1024
"""Most files read through ``i`` in all: files that include the next one twice, 20 deep,
would be read 2^20 times."""

WHITE = (1.0 / 3.0, 1.0 / 3.0)
"""CIE xy of RGB (1, 1, 1): the equal-energy white (MGF's neutral grey), not D65."""


def _rgb_matrices():
    """(3, 3) linear RGB -> XYZ for the primaries and white above, and its inverse."""
    chroma = np.array([[x / y, 1.0, (1 - x - y) / y] for x, y in RGB_PRIMARIES]).T
    white = np.array([WHITE[0] / WHITE[1], 1.0, (1 - WHITE[0] - WHITE[1]) / WHITE[1]])
    to_xyz = chroma * np.linalg.solve(chroma, white)
    return to_xyz, np.linalg.inv(to_xyz)


RGB_TO_XYZ, XYZ_TO_RGB = _rgb_matrices()
RGB_LUMINANCE = RGB_TO_XYZ[1]
"""(3,) weights of R, G, B in the luminance Y (they sum to 1)."""

_WAVELENGTHS = np.arange(380.0, 781.0)  # nm, the visible range of the specification


def _lobe(wavelength, mean, below, above):
    sigma = np.where(wavelength < mean, below, above)
    return np.exp(-0.5 * ((wavelength - mean) / sigma) ** 2)


def _matching_functions(wavelength):
    """(n, 3) CIE 1931 2-degree x, y, z bar at ``wavelength`` (nm): Wyman et al. (2013)."""
    w = wavelength
    x = 1.056 * _lobe(w, 599.8, 37.9, 31.0) + 0.362 * _lobe(w, 442.0, 16.0, 26.7) \
        - 0.065 * _lobe(w, 501.1, 20.4, 26.2)
    y = 0.821 * _lobe(w, 568.8, 46.9, 40.5) + 0.286 * _lobe(w, 530.9, 16.3, 31.1)
    z = 1.217 * _lobe(w, 437.0, 11.8, 36.0) + 0.681 * _lobe(w, 459.0, 26.0, 13.8)
    cmf = np.stack([x, y, z], axis=-1)
    # The tabulated functions have equal integrals (equal-energy white is x = y = 1/3).
    return cmf * (cmf[:, 1].sum() / cmf.sum(axis=0))


_CMF = _matching_functions(_WAVELENGTHS)


def spectrum_xyz(power):
    """CIE XYZ (3,) of a spectrum sampled at 380, 381, ..., 780 nm (401 values)."""
    return power @ _CMF


def blackbody_xyz(temperature):
    """CIE XYZ (3,) of a black body at ``temperature`` K, scaled so that Y = 1.

    Examples
    --------
    >>> xyz = blackbody_xyz(2856.0)  # CIE illuminant A: x, y = 0.4476, 0.4074
    >>> [round(float(c), 3) for c in xyz[:2] / xyz.sum()]
    [0.447, 0.408]
    """
    metres = _WAVELENGTHS * 1e-9
    ratio = 1.4387769e-2 / (metres * temperature)  # c2 / (lambda T)
    # log of lambda^-5 / (exp(ratio) - 1), without overflow at low temperatures
    log_power = -5.0 * np.log(metres) - ratio - np.log(-np.expm1(-ratio))
    xyz = spectrum_xyz(np.exp(log_power - log_power.max()))
    return xyz / xyz[1]


def xyz_to_rgb(xyz):
    """Linear RGB (3,) of luminance 1 with the chromaticity of XYZ (3,), out-of-gamut
    channels raised to 0 (then rescaled to luminance 1).

    Examples
    --------
    >>> [round(float(c), 6) for c in xyz_to_rgb(np.array([1.0, 1.0, 1.0]))]
    [1.0, 1.0, 1.0]
    """
    rgb = np.maximum(XYZ_TO_RGB @ xyz, 0.0)
    luminance = RGB_LUMINANCE @ rgb
    return rgb / luminance if luminance > 0 else np.ones(3)


class MGFWarning(UserWarning):
    """MGF entities this reader does not support (one warning for them all), a material
    that reflects and transmits more than it receives (once per material), or a context
    left open at the end of a file."""


@dataclass(frozen=True)
class MGFResult:
    """A loaded MGF scene and what it was made of.

    Attributes
    ----------
    scene : Scene
    faces : int
        ``f`` entities read, each counted once per array instance it is made in.
    facets : int
        Faces made by the primitives (``sph`` etc.), per instance.
    primitives : dict of str to int
        Primitive entities read, per instance, by keyword.
    """

    scene: Scene
    faces: int
    facets: int
    primitives: dict


def load_mgf(path, *, default_sides=1, segments=SEGMENTS, memory_budget_mb=None):
    """Read an MGF file (and the files it includes) into a Scene.

    Parameters
    ----------
    path : str or os.PathLike
    default_sides : {1, 2}
        Sides of a material that has no ``sides`` entity (see the module docstring).
    segments : int
        Facets around every circle of a tessellated primitive (>= 3).
    memory_budget_mb : float, optional
        MiB the reader may hold (``solver.budget``; None: a share of the available
        memory): its faces, counted once per array instance, are limited to it.

    Returns
    -------
    Scene
        Named after the file's stem; metres, reflectance and emission as described in the
        module docstring; no importance sources.

    Raises
    ------
    SceneError
        A malformed line: the file, ``line N`` and the entity; includes nested deeper
        than ``MAX_INCLUDE_DEPTH`` or more than ``MAX_INCLUDES`` in all; transforms or faces
        of more instances than the memory budget holds.

    Warns
    -----
    MGFWarning
        One for all unsupported entity keywords: the first, with its file and line, and
        how many others there are.
    """
    return read_mgf(path, default_sides=default_sides, segments=segments,
                    memory_budget_mb=memory_budget_mb).scene


def read_mgf(path, *, default_sides=1, segments=SEGMENTS, memory_budget_mb=None):
    """:func:`load_mgf` with the counts of what was read: an :class:`MGFResult`."""
    if default_sides not in (1, 2):
        raise ValueError(f"default_sides must be 1 or 2, not {default_sides!r}")
    if int(segments) != segments or segments < 3:
        raise ValueError(f"segments must be an integer >= 3, not {segments!r}")
    path = Path(path)
    if not path.is_file():
        raise SceneError(path, "no such file")
    reader = _Reader(default_sides, int(segments),
                     int(budget_mb(memory_budget_mb) * 2**20 // BYTES_PER_FACE))
    reader.read_file(path, [])
    reader.report_unsupported()
    return reader.result(path)


def mgf_geometry(path, memory_budget_mb=None):
    """All the faces of an MGF file as one mesh, for a TOML surface's ``mesh = "x.mgf"``.

    Returns
    -------
    vertices : (m, 3) float64, m
    polygons : solver.polygons.Polygons
        Triangles and planar convex quads, front side as in the MGF file.
    """
    scene = load_mgf(path, memory_budget_mb=memory_budget_mb)
    vertices, lists, base = [], [], 0
    for surface in scene.surfaces:
        vertices.append(surface.vertices)
        for face in (surface.faces + base).tolist():
            lists.append(face[:3] if face[3] == face[2] else face)
        base += len(surface.vertices)
    return np.concatenate(vertices), Polygons.from_lists(lists)


# --- Contexts -------------------------------------------------------------------------------


class _Vertex:
    __slots__ = ("p", "n", "stamp")

    def __init__(self, stamp, p=(0.0, 0.0, 0.0), n=None):
        self.p, self.n, self.stamp = p, n, stamp


class _Colour:
    __slots__ = ("xyz",)

    def __init__(self, xyz=None):
        self.xyz = np.ones(3) if xyz is None else xyz.copy()


@dataclass
class _Material:
    """A material's fields; each colour is XYZ (3,) with Y = 1."""

    name: str
    sides: int
    rd: float = 0.0
    rd_xyz: np.ndarray = field(default_factory=lambda: np.ones(3))
    ed: float = 0.0
    ed_xyz: np.ndarray = field(default_factory=lambda: np.ones(3))
    other: dict = field(default_factory=dict)  # rs, td, ts: value
    changed: tuple = ("", 0, "m")  # file, line and entity of the last change
    resolved: tuple | None = None

    def copy(self, name):
        return _Material(name, self.sides, self.rd, self.rd_xyz.copy(), self.ed,
                         self.ed_xyz.copy(), dict(self.other), self.changed)


@dataclass
class _Group:
    """The faces of one surface being read, before they are transformed and triangulated."""

    name: str
    rho: np.ndarray
    E: np.ndarray
    two_sided: bool
    points: list = field(default_factory=list)  # untransformed (x, y, z)
    instances: list = field(default_factory=list)  # transform of each point
    index: dict = field(default_factory=dict)  # (vertex stamp, instance) -> point
    faces: list = field(default_factory=list)  # index lists
    origins: list = field(default_factory=list)  # (file, line, entity) of each face

    def vertex(self, vertex, instance):
        key = (vertex.stamp, instance)
        index = self.index.get(key)
        if index is None:
            index = self.index[key] = len(self.points)
            self.points.append(vertex.p)
            self.instances.append(instance)
        return index


class _Reader:
    """The state of the MGF interpreter while files are read."""

    def __init__(self, default_sides, segments, max_faces):
        self.default_sides, self.segments, self.max_faces = default_sides, segments, max_faces
        self.stamps = 0
        self.vertices = {}
        self.vertex = self._new_vertex()
        self.colours = {}
        self.colour = _Colour()
        self.materials = {}
        self.material = _Material("unnamed", default_sides)
        self.objects = []
        self.matrices = [np.eye(4)]
        self.mirrors = [False]
        self.transforms = [[0]]  # stack of instance lists
        self.groups = {}
        self.names = set()
        self.unsupported = Counter()  # uses of each unsupported keyword
        self.first_unsupported = None  # (file, line, keyword) of the first
        self.reads = 0  # files read, includes and all
        self.excessive = set()  # materials reported for rd + rs + td + ts > 1
        self.faces = 0
        self.primitives = Counter()
        self.facets = 0
        self.file, self.line, self.entity = "", 0, ""
        self.floor, self.chain = (0, 1), []  # context depths at the file's start, includers
        self.current = None  # the group of the current objects and material
        self.handlers = {
            "v": self._v, "p": self._p, "n": self._n, "f": self._f, "o": self._o,
            "m": self._m, "c": self._c, "cxy": self._cxy, "cspec": self._cspec,
            "cct": self._cct, "cmix": self._cmix, "rd": self._rd, "ed": self._ed,
            "td": self._other, "rs": self._other, "ts": self._other, "sides": self._sides,
            "xf": self._xf, "i": self._i, "sph": self._sph, "cyl": self._cyl,
            "cone": self._cone, "ring": self._ring, "torus": self._torus, "prism": self._prism,
        }

    # --- reading ---

    def error(self, message, entity=None):
        return SceneError(self.file, message, f"line {self.line}", entity or self.entity)

    def read_file(self, path, chain):
        """Interpret one file; ``chain`` lists the files that include it (resolved)."""
        resolved = path.resolve()
        if resolved in chain:
            raise self.error(f"{path.name!r} includes itself")
        if len(chain) >= MAX_INCLUDE_DEPTH:
            raise self.error(f"includes nest deeper than {MAX_INCLUDE_DEPTH} files")
        self.reads += 1
        if self.reads > MAX_INCLUDES:
            raise self.error(f"more than {MAX_INCLUDES} files read through includes (a file "
                             "included several times is read each time)")
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
        except OSError as error:
            raise SceneError(path, f"cannot be read: {error.strerror}") from None
        outer = self.file, self.line, self.entity, self.floor, self.chain
        self.file, self.chain = path, chain + [resolved]
        self.floor = (len(self.objects), len(self.transforms))
        handlers = self.handlers
        for self.line, words in _entities(text):
            self.entity = words[0]
            handler = handlers.get(words[0])
            if handler is not None:
                handler(words)
            elif not words[0].startswith("#"):
                self._unsupported(words[0])
        self._close(self.floor)
        self.file, self.line, self.entity, self.floor, self.chain = outer

    def _close(self, depths):
        """Close the contexts a file left open, with a warning."""
        for kind, stack, depth in (("o", self.objects, depths[0]),
                                   ("xf", self.transforms, depths[1])):
            if len(stack) > depth:
                warnings.warn(MGFWarning(
                    f"{self.file}: {len(stack) - depth} '{kind}' context(s) not ended in this "
                    "file; ended at its end"), stacklevel=4)
                del stack[depth:]
                self.current = None

    def _unsupported(self, entity):
        if not self.unsupported:
            self.first_unsupported = (self.file, self.line, entity)
        self.unsupported[entity] += 1

    def report_unsupported(self):
        """One MGFWarning for all the unsupported keywords read (random bytes read as MGF
        would give thousands of them)."""
        if not self.unsupported:
            return
        file, line, entity = self.first_unsupported
        others = len(self.unsupported) - 1
        uses = sum(self.unsupported.values()) - self.unsupported[entity]
        more = (f"; {_plural(others, 'other unsupported keyword')} ({_plural(uses, 'use')}) too"
                if others else "")
        warnings.warn(MGFWarning(
            f"{file}: line {line}: entity {entity!r} is not supported and is ignored (here and "
            f"in its {_plural(self.unsupported[entity] - 1, 'other use')}){more}"), stacklevel=4)

    def _count(self, faces):
        """Count ``faces`` more faces (all instances), refusing more than the budget holds."""
        total = self.faces + self.facets + faces
        if total > self.max_faces:
            raise self.error(f"the faces come to more than {self.max_faces} with their array "
                             "instances, more than the memory budget can solve "
                             "(--memory-budget)")

    # --- argument parsing ---

    def numbers(self, words, count):
        """The ``count`` finite numbers after the keyword, (count,) float."""
        if len(words) != count + 1:
            raise self.error(f"expected {count} number{'s' * (count > 1)}, got "
                             f"{len(words) - 1} argument{'s' * (len(words) != 2)}")
        try:
            values = [float(word) for word in words[1:]]
        except ValueError:
            raise self.error(f"expected {count} number{'s' * (count > 1)}, got "
                             f"{' '.join(words[1:])!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise self.error("numbers must be finite")
        return values

    def number(self, word, what):
        try:
            value = float(word)
        except ValueError:
            raise self.error(f"{what} must be a number, not {word!r}") from None
        if not math.isfinite(value):
            raise self.error(f"{what} must be finite")
        return value

    def named_vertex(self, name):
        vertex = self.vertices.get(name)
        if vertex is None:
            raise self.error(f"vertex {name!r} is not defined")
        return vertex

    def _new_vertex(self, p=(0.0, 0.0, 0.0), n=None):
        self.stamps += 1
        return _Vertex(self.stamps, p, n)

    # --- named contexts ---

    def _context(self, words, table, make, copy, kind):
        """The four forms of ``v``, ``c`` and ``m``: the context they make current."""
        if len(words) == 1:
            return make(None)
        name = words[1]
        if len(words) == 2:
            if name not in table:
                raise self.error(f"{kind} {name!r} is not defined")
            return table[name]
        if words[2] != "=" or len(words) > 4:
            raise self.error(f"expected '{words[0]} name', '{words[0]} name =' or "
                             f"'{words[0]} name = template'")
        if len(words) == 4:
            if words[3] not in table:
                raise self.error(f"{kind} {words[3]!r} is not defined")
            context = copy(table[words[3]], name)
        else:
            context = make(name)
        table[name] = context
        return context

    def _v(self, words):
        self.vertex = self._context(
            words, self.vertices, lambda name: self._new_vertex(),
            lambda v, name: self._new_vertex(v.p, v.n), "vertex")

    def _p(self, words):
        vertex = self.vertex
        vertex.p = tuple(self.numbers(words, 3))
        self.stamps += 1
        vertex.stamp = self.stamps

    def _n(self, words):
        vertex = self.vertex
        normal = tuple(self.numbers(words, 3))
        vertex.n = normal if any(normal) else None
        self.stamps += 1
        vertex.stamp = self.stamps

    def _c(self, words):
        self.colour = self._context(words, self.colours, lambda name: _Colour(),
                                    lambda c, name: _Colour(c.xyz), "colour")

    def _m(self, words):
        self.current = None
        self.material = self._context(
            words, self.materials, lambda name: _Material(name or "unnamed", self.default_sides),
            lambda m, name: m.copy(name), "material")

    # --- colour ---

    def _set_colour(self, xyz):
        if not (np.isfinite(xyz).all() and xyz[1] > 0):
            raise self.error("the colour has no positive luminance")
        self.colour.xyz = xyz / xyz[1]

    def _cxy(self, words):
        x, y = self.numbers(words, 2)
        # The specification asks for x, y > 0; real scenes have x = 0 (cube.mgf, graz.mgf).
        if not (x >= 0 and y > 0 and x + y <= 1):
            raise self.error("expected x >= 0, y > 0 and x + y <= 1")
        self._set_colour(np.array([x / y, 1.0, (1 - x - y) / y]))

    def _cspec(self, words):
        if len(words) < 5:
            raise self.error("expected l_min l_max and at least two values")
        values = np.array([self.number(word, "each argument") for word in words[1:]])
        low, high, samples = values[0], values[1], values[2:]
        if not 0 < low < high:
            raise self.error("expected 0 < l_min < l_max (nm)")
        power = np.interp(_WAVELENGTHS, np.linspace(low, high, len(samples)), samples,
                          left=0.0, right=0.0)
        self._set_colour(spectrum_xyz(power))

    def _cct(self, words):
        (temperature,) = self.numbers(words, 1)
        if temperature <= 0:
            raise self.error("the temperature must be > 0 K")
        self._set_colour(blackbody_xyz(temperature))

    def _cmix(self, words):
        pairs = words[1:]
        if len(pairs) < 2 or len(pairs) % 2:
            raise self.error("expected pairs of a weight and a colour name")
        xyz = np.zeros(3)
        for weight, name in zip(pairs[::2], pairs[1::2]):
            if name not in self.colours:
                raise self.error(f"colour {name!r} is not defined")
            xyz = xyz + self.number(weight, "each weight") * self.colours[name].xyz
        self._set_colour(xyz)

    # --- material fields ---

    def _changed(self, material):
        material.changed = (self.file, self.line, self.entity)
        material.resolved = self.current = None

    def _fraction(self, value, what):
        if not 0 <= value <= 1:
            raise self.error(f"{what} must be in [0, 1]")
        return value

    def _rd(self, words):
        material = self.material
        material.rd = self._fraction(self.numbers(words, 1)[0], "the reflectance")
        material.rd_xyz = self.colour.xyz.copy()
        self._changed(material)

    def _ed(self, words):
        (value,) = self.numbers(words, 1)
        if value < 0:
            raise self.error("the emittance must be >= 0 (lm/m^2)")
        material = self.material
        material.ed, material.ed_xyz = value, self.colour.xyz.copy()
        self._changed(material)

    def _other(self, words):
        values = self.numbers(words, 1 if words[0] == "td" else 2)
        self.material.other[words[0]] = self._fraction(values[0], f"the {words[0]} value")
        if len(values) == 2 and values[1] < 0:
            raise self.error("the roughness must be >= 0")
        self._changed(self.material)

    def _sides(self, words):
        if len(words) != 2 or words[1] not in ("1", "2"):
            raise self.error("expected 'sides 1' or 'sides 2'")
        self.material.sides = int(words[1])
        self._changed(self.material)

    def _resolve(self, material):
        """(rho, E, two_sided) of the current material, checked."""
        if material.resolved is None:
            total = material.rd + sum(material.other.values())
            if total > 1 + 1e-6 and material.name not in self.excessive:
                self.excessive.add(material.name)
                file, line, entity = material.changed
                warnings.warn(MGFWarning(
                    f"{file}: line {line}: material {material.name!r} has rd + rs + td + ts = "
                    f"{total:g}, more than the 1 the specification allows; the solver uses its "
                    f"rd ({material.rd:g}) alone"), stacklevel=5)
            rho = np.clip(xyz_to_rgb(material.rd_xyz) * material.rd, 0.0, MAX_REFLECTANCE)
            emission = xyz_to_rgb(material.ed_xyz) * (material.ed / LUMINOUS_EFFICACY)
            material.resolved = (rho, emission, material.sides == 2)
        return material.resolved

    def group(self):
        """The group the next geometry joins: current objects and material."""
        if self.current is not None:
            return self.current
        material = self.material
        rho, emission, two_sided = self._resolve(material)
        key = (tuple(self.objects), material.name, rho.tobytes(), emission.tobytes(), two_sided)
        group = self.groups.get(key)
        if group is None:
            base = "/".join([*self.objects, material.name])
            name, k = base, 1
            while name in self.names:
                k += 1
                name = f"{base}#{k}"
            self.names.add(name)
            group = self.groups[key] = _Group(name, rho, emission, two_sided)
        self.current = group
        return group

    # --- hierarchical contexts ---

    def _o(self, words):
        self.current = None
        if len(words) == 1:
            if len(self.objects) <= self.floor[0]:
                raise self.error("'o' ends an object, but none was begun in this file")
            self.objects.pop()
        elif len(words) == 2:
            self.objects.append(words[1])
        else:
            raise self.error("expected 'o name' or 'o'")

    def _xf(self, words):
        if len(words) == 1:
            if len(self.transforms) <= self.floor[1]:
                raise self.error("'xf' ends a transform, but none was begun in this file")
            self.transforms.pop()
        else:
            self._push_transform(words[1:])

    def _push_transform(self, args):
        """Push the instances of the transform ``args`` composed with the enclosing ones."""
        outer = self.transforms[-1]
        inner = _instances(args, self.error, max(1, self.max_faces // len(outer)))
        total = (np.array([self.matrices[k] for k in outer])[:, None] @ inner).reshape(-1, 4, 4)
        self.transforms.append(list(range(len(self.matrices), len(self.matrices) + len(total))))
        self.matrices.extend(total)
        self.mirrors.extend((np.linalg.det(total[:, :3, :3]) < 0).tolist())

    def _i(self, words):
        if len(words) < 2:
            raise self.error("expected a file name")
        name = words[1]
        if name.startswith("/") or (len(name) > 1 and name[1] == ":"):
            raise self.error(f"{name!r}: include paths must be relative to the including file")
        target = Path(self.file).parent / name
        if not target.is_file():
            raise self.error(f"{name!r} does not exist (relative to the including file)")
        if len(words) > 2:
            self._push_transform(words[2:])
        self.read_file(target, self.chain)
        if len(words) > 2:
            self.transforms.pop()

    # --- geometry ---

    def _f(self, words):
        if len(words) < 4:
            raise self.error(f"a face needs at least 3 vertices, got {len(words) - 1}")
        vertices = [self.named_vertex(name) for name in words[1:]]
        self._count(len(self.transforms[-1]))
        group = self.group()
        origin = (self.file, self.line, "f")
        for instance in self.transforms[-1]:
            face = [group.vertex(v, instance) for v in vertices]
            group.faces.append(face[::-1] if self.mirrors[instance] else face)
            group.origins.append(origin)
            self.faces += 1

    def _add(self, points, faces):
        """Add a primitive's faces (index lists into ``points`` (q, 3)) to every instance."""
        self._count(len(self.transforms[-1]) * len(faces))
        group = self.group()
        rows = [tuple(p) for p in points.tolist()]
        origin = (self.file, self.line, self.entity)
        for instance in self.transforms[-1]:
            base = len(group.points)
            group.points.extend(rows)
            group.instances.extend([instance] * len(rows))
            flip = self.mirrors[instance]
            for face in faces:
                face = [base + k for k in face]
                group.faces.append(face[::-1] if flip else face)
                group.origins.append(origin)
            self.primitives[self.entity] += 1
            self.facets += len(faces)

    def _revolve(self, centre, axis, profile, inward, closed=False):
        """Tessellate a surface of revolution and add it.

        ``profile`` is a list of (radius, height) along ``axis`` from ``centre``; its faces
        face outward (away from the axis for a cylinder) when the profile runs against the
        axis, so the caller orders it that way; ``inward`` reverses them."""
        n = self.segments
        u, v, w = _frame(axis)
        angle = 2 * np.pi * np.arange(n) / n
        around = np.outer(np.cos(angle), u) + np.outer(np.sin(angle), v)
        points, rings = [], []
        for radius, height in profile:
            start = sum(len(p) for p in points)
            if radius == 0:
                points.append((np.asarray(centre) + height * w)[None])
                rings.append([start] * n)
            else:
                points.append(np.asarray(centre) + height * w + radius * around)
                rings.append(list(range(start, start + n)))
        pairs = list(zip(rings, rings[1:] + rings[:1] if closed else rings[1:]))
        faces = []
        for top, bottom in pairs:
            if top[0] == top[1] and bottom[0] == bottom[1]:
                continue
            for i in range(n):
                j = (i + 1) % n
                face = _distinct([top[i], bottom[i], bottom[j], top[j]])
                faces.append(face[::-1] if inward else face)
        self._add(np.concatenate(points), faces)

    def _sph(self, words):
        if len(words) != 3:
            raise self.error("expected 'sph vertex radius'")
        centre = self.named_vertex(words[1]).p
        radius = self.number(words[2], "the radius")
        if radius == 0:
            raise self.error("the radius must not be 0")
        bands = max(2, self.segments // 2)
        theta = np.pi * np.arange(bands + 1) / bands
        size = abs(radius)
        profile = [(0.0 if k in (0, bands) else size * math.sin(t), size * math.cos(t))
                   for k, t in enumerate(theta)]
        self._revolve(centre, (0.0, 0.0, 1.0), profile, radius < 0)

    def _axis(self, start, end):
        p, q = np.array(self.named_vertex(start).p), np.array(self.named_vertex(end).p)
        axis = q - p
        height = float(np.linalg.norm(axis))
        if height == 0:
            raise self.error(f"the end vertices {start!r} and {end!r} must differ")
        return p, axis, height

    def _cyl(self, words):
        if len(words) != 4:
            raise self.error("expected 'cyl vertex radius vertex'")
        radius = self.number(words[2], "the radius")
        if radius == 0:
            raise self.error("the radius must not be 0")
        start, axis, height = self._axis(words[1], words[3])
        self._revolve(start, axis, [(abs(radius), height), (abs(radius), 0.0)], radius < 0)

    def _cone(self, words):
        if len(words) != 5:
            raise self.error("expected 'cone vertex radius vertex radius'")
        r1 = self.number(words[2], "the first radius")
        r2 = self.number(words[4], "the second radius")
        if r1 * r2 < 0 or r1 == r2 == 0:
            raise self.error("the radii must have the same sign and not both be 0")
        start, axis, height = self._axis(words[1], words[3])
        self._revolve(start, axis, [(abs(r2), height), (abs(r1), 0.0)], r1 < 0 or r2 < 0)

    def _normal(self, name):
        vertex = self.named_vertex(name)
        if vertex.n is None:
            raise self.error(f"vertex {name!r} needs a normal ('n')")
        return vertex.p, vertex.n

    def _ring(self, words):
        if len(words) != 4:
            raise self.error("expected 'ring vertex r_min r_max'")
        centre, normal = self._normal(words[1])
        inner, outer = self.number(words[2], "r_min"), self.number(words[3], "r_max")
        if not 0 <= inner < outer:
            raise self.error("expected 0 <= r_min < r_max")
        self._revolve(centre, normal, [(inner, 0.0), (outer, 0.0)], False)

    def _torus(self, words):
        if len(words) != 4:
            raise self.error("expected 'torus vertex r_min r_max'")
        centre, normal = self._normal(words[1])
        inner, outer = self.number(words[2], "r_min"), self.number(words[3], "r_max")
        if inner * outer < 0 or not abs(inner) < abs(outer):
            raise self.error("r_min and r_max must not have opposite signs, and "
                             "|r_min| < |r_max|")
        major, minor = (abs(inner) + abs(outer)) / 2, (abs(outer) - abs(inner)) / 2
        t = -2 * np.pi * np.arange(self.segments) / self.segments
        profile = [(major + minor * math.cos(a), minor * math.sin(a)) for a in t]
        self._revolve(centre, normal, profile, outer < 0, closed=True)

    def _prism(self, words):
        if len(words) < 5:
            raise self.error("expected 'prism v1 v2 v3 ... length' with at least 3 vertices")
        base = np.array([self.named_vertex(name).p for name in words[1:-1]])
        length = self.number(words[-1], "the length")
        if length == 0:
            raise self.error("the length must not be 0")
        twice = _newell(base)
        size = np.linalg.norm(twice)
        if size == 0:
            raise self.error("the end face has no area, so no direction to extrude in")
        far = base - length * twice / size
        n = len(base)
        faces = [list(range(n)), list(range(2 * n - 1, n - 1, -1))]
        faces += [[i, n + i, n + (i + 1) % n, (i + 1) % n] for i in range(n)]
        self._add(np.concatenate([base, far]), faces)

    # --- the scene ---

    def result(self, path):
        groups = [g for g in self.groups.values() if g.faces]
        if not groups:
            raise SceneError(path, "has no faces", field="f")
        for group in groups:
            points = np.array(group.points, dtype=np.float64).reshape(-1, 3)
            used, at = np.unique(np.array(group.instances, dtype=np.int64), return_inverse=True)
            matrix = np.array([self.matrices[k] for k in used])[at.reshape(-1)]
            with np.errstate(over="ignore", invalid="ignore"):  # checked just below
                points = np.einsum("pij,pj->pi", matrix[:, :3, :3], points) + matrix[:, :3, 3]
            if not (np.abs(points) <= TOLERANCES.max_coordinate).all():
                file, line, entity = group.origins[0]
                raise SceneError(file, "coordinates must be finite and within "
                                       f"±{TOLERANCES.max_coordinate:g} m after transforms",
                                 f"line {line}", entity)
            group.points = points
        min_area = TOLERANCES.min_face_area * bounding_diagonal(g.points for g in groups) ** 2
        # One call for all the faces: polygon_faces is vectorised over faces, not surfaces.
        starts = np.cumsum([0] + [len(g.points) for g in groups])
        sizes = np.array([len(face) for g in groups for face in g.faces], dtype=np.int64)
        connectivity = np.concatenate([
            np.fromiter(chain.from_iterable(g.faces), np.int64) + start
            for g, start in zip(groups, starts)])
        origins = [origin for g in groups for origin in g.origins]

        def error(row, message):
            file, line, entity = origins[row]
            return SceneError(file, f"the face {message}", f"line {line}", entity)

        polygons = Polygons(np.concatenate([[0], np.cumsum(sizes)]), connectivity)
        faces = polygon_faces(np.concatenate([g.points for g in groups]), polygons, min_area,
                              False, error)
        # Faces come in polygon order, so the faces of each group are contiguous.
        owner = np.searchsorted(starts, faces[:, 0], side="right") - 1
        ends = np.searchsorted(owner, np.arange(len(groups) + 1))
        surfaces = [Surface(name=g.name, rho=g.rho, E=g.E, two_sided=g.two_sided,
                            vertices=g.points, faces=faces[ends[k]:ends[k + 1]] - starts[k])
                    for k, g in enumerate(groups)]
        scene = Scene(name=path.stem, surfaces=tuple(surfaces), path=str(path))
        return MGFResult(scene, self.faces, self.facets, dict(self.primitives))


# --- Helpers ----------------------------------------------------------------------------------


def _entities(text):
    """(line number, words) of each entity; a backslash at a line's end continues it."""
    pending, first = [], 0
    for number, line in enumerate(text.splitlines(), 1):
        if line.endswith("\\"):
            if not pending:
                first = number
            pending.append(line[:-1])
            continue
        if pending:
            pending.append(line)
            line, number_of = " ".join(pending), first
            pending = []
        else:
            number_of = number
        words = line.split()
        if words:
            yield number_of, words
    if pending:
        words = " ".join(pending).split()
        if words:
            yield first, words


def _plural(count, noun):
    """``count`` and ``noun``, with an s unless count is 1: '2 uses'."""
    return f"{count} {noun}{'s' * (count != 1)}"


def _distinct(face):
    """The indices of a face without consecutive repeats (cyclically)."""
    out = [k for i, k in enumerate(face) if k != face[i - 1]]
    return out or face[:1]


def _frame(axis):
    """Unit (u, v, w), right-handed, w along ``axis``."""
    w = np.asarray(axis, dtype=np.float64)
    w = w / np.linalg.norm(w)
    helper = np.eye(3)[np.argmin(np.abs(w))]
    u = np.cross(helper, w)
    u /= np.linalg.norm(u)
    return u, np.cross(w, u), w


def _newell(points):
    """Twice the vector area of a polygon (n, 3)."""
    return np.cross(points, np.roll(points, -1, axis=0)).sum(axis=0)


def _rotation(axis, degrees):
    """(4, 4) rotation by ``degrees`` counter-clockwise about coordinate ``axis``."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    matrix = np.eye(4)
    matrix[i, i] = matrix[j, j] = c
    matrix[j, i], matrix[i, j] = s, -s
    return matrix


_MIRRORS = {"-mx": 0, "-my": 1, "-mz": 2}
_ROTATIONS = {"-rx": 0, "-ry": 1, "-rz": 2}


def _instances(args, error, most):
    """The (k, 4, 4) matrices, one per array instance, of the transform arguments ``args``.

    Each argument acts on the geometry after the ones before it; ``-a N`` starts a
    segment whose transform is applied 0, 1, ..., N-1 times (one instance each), ``-i N``
    one applied N times; a segment lasts until the next ``-a`` or ``-i``. More than
    ``most`` instances in all is an error, raised before any is made."""
    segments = [[1, False, np.eye(4)]]  # count, array, matrix
    k = 0

    def take(count, what):
        nonlocal k
        values = args[k + 1:k + 1 + count]
        if len(values) != count:
            raise error(f"{args[k]} needs {count} {what}")
        try:
            numbers = [float(x) for x in values]
        except ValueError:
            raise error(f"{args[k]} needs {count} {what}, got {' '.join(values)!r}") from None
        if not all(math.isfinite(x) for x in numbers):
            raise error(f"{args[k]}: numbers must be finite")
        k += count + 1
        return numbers

    while k < len(args):
        flag = args[k]
        matrix = np.eye(4)
        if flag == "-t":
            matrix[:3, 3] = take(3, "numbers")
        elif flag in _ROTATIONS:
            matrix = _rotation(_ROTATIONS[flag], take(1, "number (degrees)")[0])
        elif flag == "-s":
            (scale,) = take(1, "number")
            if scale == 0:
                raise error("-s: the scale factor must not be 0")
            matrix[:3, :3] *= scale
        elif flag in _MIRRORS:
            matrix[_MIRRORS[flag], _MIRRORS[flag]] = -1.0
            k += 1
        elif flag in ("-a", "-i"):
            (count,) = take(1, "integer")
            if count != int(count) or count < (1 if flag == "-a" else 0):
                raise error(f"{flag} needs an integer >= {1 if flag == '-a' else 0}")
            segments.append([int(count), flag == "-a", np.eye(4)])
            continue
        else:
            raise error(f"unknown transform argument {flag!r}; expected -t, -rx, -ry, -rz, "
                        "-s, -mx, -my, -mz, -i or -a")
        segments[-1][2] = matrix @ segments[-1][2]
    total = math.prod(count for count, array, _ in segments if array)
    if total > most:
        raise error(f"the -a arrays make {total:g} instances, more than the {most} the memory "
                    "budget holds with the enclosing transforms (--memory-budget)")
    instances = np.eye(4)[None]
    for count, array, matrix in segments:
        powers = _powers(matrix, count) if array else np.linalg.matrix_power(matrix, count)[None]
        instances = (powers[:, None] @ instances[None]).reshape(-1, 4, 4)
    return instances


def _powers(matrix, count):
    """(count, 4, 4) float64: ``matrix`` to the powers 0, 1, ..., count - 1, by doubling."""
    powers = np.eye(4)[None]
    while len(powers) < count:
        powers = np.concatenate([powers, np.linalg.matrix_power(matrix, len(powers)) @ powers])
    return powers[:count]
