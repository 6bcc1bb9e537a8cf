"""Polygons and their faces: packed vertex-index lists, validation and ear clipping.

The scene readers (``scene_loader``, ``mgf``) and ``prepare`` turn the polygons
they read into faces here: triangles and planar convex quads as they are,
every other polygon ear-clipped into triangles that keep its orientation.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from .config import TOLERANCES
from .geometry import area_normal


@dataclass(frozen=True)
class Polygons:
    """Polygons as vertex-index lists packed end to end (the layout VTK uses too).

    Attributes
    ----------
    offsets : (p + 1,) int64
        Polygon ``i`` is ``connectivity[offsets[i]:offsets[i + 1]]``.
    connectivity : (c,) int64
        Vertex indices, each polygon's in its order (right-hand rule: front side).
    """

    offsets: np.ndarray
    connectivity: np.ndarray

    @classmethod
    def from_lists(cls, lists):
        """Pack a sequence of index sequences (e.g. pymeshlab's polygonal_face_list())."""
        sizes = np.array([len(p) for p in lists], dtype=np.int64)
        flat = np.concatenate(lists) if len(lists) else np.empty(0)
        return cls(np.concatenate([[0], np.cumsum(sizes)]), flat.astype(np.int64))

    @property
    def sizes(self):
        """(p,) int64: the number of vertices of each polygon."""
        return np.diff(self.offsets)

    def of_size(self, n):
        """The polygons of ``n`` vertices: their numbers (q,) and indices (q, n), int64."""
        rows = np.flatnonzero(self.sizes == n)
        return rows, self.connectivity[self.offsets[rows, None] + np.arange(n)]

    def reversed(self):
        """The same polygons with their vertex order (so their front side) reversed."""
        sizes = self.sizes
        owner = np.repeat(np.arange(len(sizes)), sizes)
        mirror = self.offsets[owner] + self.offsets[owner + 1] - 1
        return Polygons(self.offsets, self.connectivity[mirror - np.arange(len(owner))])


def bounding_diagonal(vertex_arrays):
    """Length of the diagonal of the bounding box of all the given vertices.

    Parameters
    ----------
    vertex_arrays : iterable of (m_i, 3) float64, m

    Returns
    -------
    float, m
    """
    points = np.concatenate(list(vertex_arrays))
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))


def polygon_faces(vertices, polygons, min_area, strict, error):
    """Faces of polygons: triangles and planar convex quads as they are, the rest ear-clipped.

    Parameters
    ----------
    vertices : (m, 3) float64, m
    polygons : Polygons
        Indices into ``vertices``.
    min_area : float, m^2
        Polygons of this area or less are degenerate.
    strict : bool
        True (inline polygons): a degenerate or non-planar polygon is an error.
        False (faces of mesh files): a non-planar polygon is triangulated and a
        degenerate one is kept as a fan of (near) zero-area triangles, which
        :func:`solver.prepare.prepare_scene` removes and reports.
    error : callable (int, str) -> Exception
        Builds the exception to raise for polygon number ``int``.

    Returns
    -------
    (k, 4) int64
        Indices into ``vertices``, in polygon order; triangles repeat their last
        index; the triangles of a polygon keep its orientation.

    Raises
    ------
    Exception
        From ``error``, in either mode, for a polygon of fewer than 3 vertices or
        one that crosses itself (in the plane of its normal, or a bow-tie whose loops'
        areas cancel: zero area, but not degenerate).
    """
    blocks = [_faces_of_size(vertices, polygons, n, min_area, strict, error)
              for n in np.unique(polygons.sizes)]
    owners = np.concatenate([np.empty(0, np.int64)] + [owner for owner, _ in blocks])
    faces = np.concatenate([np.empty((0, 4), np.int64)] + [face for _, face in blocks])
    return faces[np.argsort(owners, kind="stable")]


@dataclass(frozen=True)
class _Shape:
    """Measures of q polygons of n vertices each.

    Attributes
    ----------
    centred : (q, n, 3) float64, m
        The vertices about each polygon's vertex mean.
    area : (q,) float64, m^2
    normal : (q, 3) float64
        Unit, by the right-hand rule; zero when degenerate.
    bend : (q,) float64
        Largest distance of a vertex off the polygon's plane over its diameter.
    convex : (q,) bool
        Every corner turns left about ``normal``.
    """

    centred: np.ndarray
    area: np.ndarray
    normal: np.ndarray
    bend: np.ndarray
    convex: np.ndarray

    @classmethod
    def of(cls, points):
        """Measure polygons given as their vertices, (q, n, 3) float64, m."""
        centred = points - points.mean(axis=1, keepdims=True)
        area, normal = area_normal(centred)
        n = points.shape[1]
        # One pair of vertices at a time: a (q, n, n, 3) array would not fit for big meshes.
        diameter = np.zeros(len(points))
        for i, j in combinations(range(n), 2):
            diameter = np.maximum(diameter, np.linalg.norm(centred[:, i] - centred[:, j], axis=1))
        off = np.abs(np.einsum("qni,qi->qn", centred, normal)).max(axis=1)
        edge = np.roll(centred, -1, axis=1) - centred
        turn = np.einsum("qni,qi->qn", np.cross(np.roll(edge, 1, axis=1), edge), normal)
        return cls(centred, area, normal, off / np.where(diameter > 0, diameter, 1.0),
                   (turn > 0).all(axis=1))


def _faces_of_size(vertices, polygons, n, min_area, strict, error):
    """Faces (k, 4) int64 of the polygons of ``n`` vertices, and the polygon (k,) of each."""
    rows, index = polygons.of_size(n)
    if n < 3:
        raise error(rows[0], "has fewer than 3 vertices")
    shape = _Shape.of(vertices[index])
    tiny = shape.area <= min_area
    flat = shape.bend <= TOLERANCES.planarity
    if strict and tiny.any():
        j = np.argmax(tiny)
        raise error(rows[j], f"has zero area ({shape.area[j]:.3g} m^2; faces need more than "
                             f"{min_area:.3g} m^2 in this scene)")
    if strict and not flat.all():
        j = np.argmin(flat)
        raise error(rows[j], f"is not planar: a vertex is {shape.bend[j]:.3g} of its diameter "
                             f"off its plane (tolerance {TOLERANCES.planarity:g})")
    kept = (n == 3) | ((n == 4) & shape.convex & flat)
    fan = tiny & ~kept
    blocks = [_fan(rows[fan], index[fan])]
    _check_cancelling(vertices, *blocks[0], min_area, error)
    if n <= 4:
        blocks.append((rows[kept], _as_faces(index[kept])))
    blocks += [_clip(rows[j], index[j], shape.centred[j], shape.normal[j], error)
               for j in np.flatnonzero(~kept & ~fan)]
    return np.concatenate([b[0] for b in blocks]), np.concatenate([b[1] for b in blocks])


def _check_cancelling(vertices, rows, faces, min_area, error):
    """Raise for a polygon of zero area whose fan triangles (``_fan``) have area: a bow-tie,
    its two loops' areas cancelling, not a degenerate polygon (which is kept, for
    ``prepare_scene`` to remove); as a fan it would count both loops."""
    parts = area_normal(vertices[faces])[0]
    owners, at = np.unique(rows, return_inverse=True)
    total = np.bincount(at.reshape(-1), parts, minlength=len(owners))
    if (total > min_area).any():
        j = np.argmax(total > min_area)
        raise error(owners[j], f"crosses itself: its loops' areas cancel ({total[j]:.3g} m^2 "
                               "in all, none net)")


def _as_faces(index):
    """(k, 3) triangles or (k, 4) quads of int64 indices as (k, 4) faces."""
    return index if index.shape[1] == 4 else np.concatenate([index, index[:, 2:]], axis=1)


def _fan(rows, index):
    """Fan triangles of degenerate polygons (q, n): their polygon (k,) and faces (k, 4)."""
    n = index.shape[1]
    k = np.arange(1, n - 1)
    triangles = np.stack(np.broadcast_arrays(index[:, :1], index[:, k], index[:, k + 1]), -1)
    return np.repeat(rows, n - 2), _as_faces(triangles.reshape(-1, 3))


def _clip(row, index, centred, normal, error):
    """Ear-clipped triangles of one polygon: its number (k,) and faces (k, 4)."""
    local = _ear_clip(centred, normal)
    if local is None:
        raise error(row, "crosses itself or is degenerate, so it cannot be triangulated")
    return np.full(len(local), row), _as_faces(index[local])


def _ear_clip(points, normal):
    """Triangulate a polygon in the plane of its normal; None if it is not simple.

    Parameters
    ----------
    points : (n, 3) float64, m
        About the polygon's centre (for precision).
    normal : (3,) float64
        Unit normal by the right-hand rule.

    Returns
    -------
    (t, 3) int64 or None
        Indices into ``points``, counter-clockwise about ``normal``.
    """
    xy = points @ _plane_basis(normal).T
    # A repeated vertex is a zero-length edge: skip it, or no corner next to it is an ear.
    ring = list(np.flatnonzero(np.any(points != np.roll(points, 1, axis=0), axis=1)))
    if not _simple(xy[ring]):
        return None
    eps = TOLERANCES.min_face_area * (xy ** 2).sum(axis=1).max()
    triangles = []
    while len(ring) > 3:
        ear = _best_ear(xy[ring], eps)
        if ear is None:
            return None
        triangles.append([ring[ear - 1], ring[ear], ring[(ear + 1) % len(ring)]])
        del ring[ear]
    return np.array(triangles + [ring], dtype=np.int64)


def _simple(p):
    """Whether a 2D ring (r, 2) has no two non-adjacent edges that cross or touch."""
    q = np.roll(p, -1, axis=0)
    edge = (q - p)[:, None]
    # [i, j]: the ends of edge j lie on both sides of (or on) the line through edge i.
    sides = [np.sign(_cross2(edge, ends[None] - p[:, None])) for ends in (p, q)]
    straddles = sides[0] * sides[1] <= 0
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    # Needed for collinear edges only, which straddle each other's lines wherever they are.
    boxes_meet = ((lo[:, None] <= hi[None]) & (lo[None] <= hi[:, None])).all(axis=-1)
    step = _ring_steps(len(p))
    apart = (step > 1) & (step < len(p) - 1)
    return not (straddles & straddles.T & boxes_meet & apart).any()


def _best_ear(p, eps):
    """The corner of a 2D ring (r, 2) that is the best-shaped ear, or None if none is.

    An ear is a corner turning left (twice its area above ``eps``) whose triangle holds
    no other vertex, even on its boundary (which keeps collinear vertices out of ears).
    """
    a, c = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
    corners = ((a, p), (p, c), (c, a))
    inside = np.logical_and.reduce(
        [_cross2((v - u)[:, None], p[None] - u[:, None]) >= -eps for u, v in corners])
    step = _ring_steps(len(p))
    own = (step <= 1) | (step == len(p) - 1)
    twice = _cross2(p - a, c - p)
    valid = (twice > eps) & ~(inside & ~own).any(axis=1)
    if not valid.any():
        return None
    quality = twice / sum(((v - u) ** 2).sum(axis=1) for u, v in corners)
    return int(np.argmax(np.where(valid, quality, -np.inf)))


def _ring_steps(r):
    """(r, r) int64: how many steps forward along a ring of r vertices j is from i."""
    return (np.arange(r)[None] - np.arange(r)[:, None]) % r


def _cross2(u, v):
    """z of the cross product of 2D vectors (..., 2)."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _plane_basis(normal):
    """(2, 3) float64: rows u, v with (u, v, normal) right-handed orthonormal."""
    u = np.cross(normal, np.eye(3)[np.argmin(np.abs(normal))])
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(normal, u)])
