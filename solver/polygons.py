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
from .geometry import area_normal, inward_edges
from .hierarchy import ranks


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


def polygon_faces(vertices, polygons, min_area, strict, error, split=None):
    """Faces of polygons: triangles and planar convex quads as they are, the rest ear-clipped.

    Parameters
    ----------
    vertices : (m, 3) float64, m
    polygons : Polygons
        Indices into ``vertices``.
    min_area : float, m^2
        Polygons of this area or less are degenerate.
    strict : bool
        True (inline polygons): a degenerate polygon is an error, and so is a
        non-planar one, except one within ``TOLERANCES.split_planarity``,
        which is triangulated and reported to ``split``.
        False (faces of mesh files): a non-planar polygon is triangulated and a
        degenerate one is kept as a fan of (near) zero-area triangles, which
        :func:`solver.prepare.prepare_scene` removes and reports.
    error : callable (int, str) -> Exception
        Builds the exception to raise for polygon number ``int``.
    split : callable (int, str) -> None, optional
        Told of each polygon a strict read splits into triangles, with why.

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
    blocks = [_faces_of_size(vertices, polygons, n, min_area, strict, error, split)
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


def _faces_of_size(vertices, polygons, n, min_area, strict, error, split):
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
        bent = shape.bend > TOLERANCES.split_planarity
        if bent.any():
            j = np.argmax(bent)
            raise error(rows[j], f"is not planar: a vertex is {shape.bend[j]:.3g} of its "
                                 f"diameter off its plane (tolerance {TOLERANCES.planarity:g}; "
                                 f"up to {TOLERANCES.split_planarity:g} it would be split into "
                                 "triangles)")
        for j in np.flatnonzero(~flat):
            split(rows[j], f"is not planar (a vertex is {shape.bend[j]:.3g} of its diameter "
                           f"off its plane, more than {TOLERANCES.planarity:g}): split into "
                           "triangles")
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

    A face with a hole written as a seam (MGF 2.0 allows it: the ring runs to the
    hole along an edge, round the hole the other way, and back along the same edge)
    is weakly simple: its seam edges coincide and the ring visits their ends twice.
    It is clipped like any simple ring, an ear's own corners' second visits not
    counting as vertices inside it.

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
    """Whether a 2D ring (r, 2) is simple, or weakly simple by seams.

    No two non-adjacent edges may cross or touch, except two that run between the
    same two points in opposite directions (a seam) or that meet, not along a line,
    at a point the ring visits twice (a seam's end).
    """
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
    seam = _same(p, q) & _same(q, p)
    collinear = (sides[0] == 0) & (sides[1] == 0)
    at_visit = ((_same(p, p) | _same(p, q) | _same(q, p) | _same(q, q))
                & ~collinear & ~collinear.T)
    return not (straddles & straddles.T & boxes_meet & apart & ~seam & ~at_visit).any()


def _same(a, b):
    """(r, r) bool: whether point i of ``a`` (r, 2) is point j of ``b`` (r, 2)."""
    return (a[:, None] == b[None]).all(axis=-1)


def _best_ear(p, eps):
    """The corner of a 2D ring (r, 2) that is the best-shaped ear, or None if none is.

    An ear is a corner turning left (twice its area above ``eps``) whose triangle holds
    no other vertex, even on its boundary (which keeps collinear vertices out of ears);
    a vertex at one of its corners is that corner visited again (a seam), not inside.
    """
    a, c = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
    corners = ((a, p), (p, c), (c, a))
    inside = np.logical_and.reduce(
        [_cross2((v - u)[:, None], p[None] - u[:, None]) >= -eps for u, v in corners])
    step = _ring_steps(len(p))
    own = (step <= 1) | (step == len(p) - 1) | _same(a, p) | _same(p, p) | _same(c, p)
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


def near_pairs(a_centre, a_radius, b_centre, b_radius, tol, max_pairs, limit=None):
    """Pairs of spheres from two sets that meet: (p,) int64 indices into each.

    k-d trees of the centres per octave of radius, paired by
    ``sparse_distance_matrix`` within the two octaves' largest radii, keep
    the test near-linear in the faces (graz: 28k roots x 27k triangles
    tested pairwise took 80 s), while a few walls do not widen every query.
    Up to ``max_pairs`` pairs are tested all at once instead: importing
    scipy.spatial alone takes 0.4-0.8 s, a tenth of a small scene's solve.

    Parameters
    ----------
    a_centre, b_centre : (n, 3) and (m, 3) float64, m
    a_radius, b_radius : (n,) and (m,) float64, m
    tol : float, m
        Spheres this far apart still meet.
    max_pairs : int
    limit : int, optional
        When the octaves' pairs within their largest radii (an upper bound on
        p) come to more than this, None is returned instead, before any pair is
        made.

    Returns
    -------
    ia, ib : (p,) int64
        Or None (``limit``).
    """
    if len(a_centre) * len(b_centre) <= max_pairs:
        gap = np.linalg.norm(a_centre[:, None] - b_centre[None], axis=2)
        return np.nonzero(gap <= a_radius[:, None] + b_radius[None] + tol)
    from scipy.spatial import cKDTree

    def octaves(radius):
        key = np.floor(np.log2(np.maximum(radius, tol + 1e-300))).astype(np.int64)
        return [np.flatnonzero(key == k) for k in np.unique(key)]
    b_groups = [(g, cKDTree(b_centre[g]), b_radius[g].max()) for g in octaves(b_radius)]
    a_groups = [(g, cKDTree(a_centre[g]), a_radius[g].max()) for g in octaves(a_radius)]
    if limit is not None and sum(a_tree.count_neighbors(b_tree, a_max + b_max + tol)
                                 for _, a_tree, a_max in a_groups
                                 for _, b_tree, b_max in b_groups) > limit:
        return None
    ia, ib = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    for ag, a_tree, a_max in a_groups:
        for bg, b_tree, b_max in b_groups:
            found = a_tree.sparse_distance_matrix(b_tree, a_max + b_max + tol,
                                                  output_type="ndarray")
            near = found["v"] <= a_radius[ag][found["i"]] + b_radius[bg][found["j"]] + tol
            ia.append(ag[found["i"][near]])
            ib.append(bg[found["j"][near]])
    return np.concatenate(ia), np.concatenate(ib)


def hovering_pairs(poly, reach, tol, max_pairs=1 << 18):
    """Which faces hover just in front of which: (base, face) pairs.

    A face hovers over a base when every vertex of it lies in front of the
    base's plane, farther than ``tol`` and nearer than ``reach`` times the
    face's longest edge (a picture 1 cm off a wall, a light 5 cm below the
    ceiling). Whether its outline falls on the base is for :func:`imprint` to find.

    Parameters
    ----------
    poly : (f, 4, 3) float64, m
        Every face of the scene; triangles repeat their last vertex.
    reach : float
    tol : float, m
    max_pairs : int
        Pairs of faces whose bounding spheres meet, tested per chunk.

    Returns
    -------
    base, face : (p,) int64
        Sorted by base. None when the faces' bounding spheres meet more than
        ``max_pairs`` + 64 times per face (a stack of thousands of copies of one
        face would make millions of pairs; no scene of ``data/`` or the MGF
        scenes comes near it): such a scene is left uncut.
    """
    _, normal = area_normal(poly)
    centre = poly.mean(axis=1)
    radius = np.linalg.norm(poly - centre[:, None], axis=2).max(axis=1)
    longest = np.linalg.norm(poly - np.roll(poly, -1, axis=1), axis=2).max(axis=1)
    near = near_pairs(centre, radius, centre, radius, tol, max_pairs,
                      limit=max_pairs + 64 * len(poly))
    if near is None:
        return None
    b_all, f_all = near
    keep = []
    for lo in range(0, len(b_all), max_pairs):
        b, f = b_all[lo:lo + max_pairs], f_all[lo:lo + max_pairs]
        s = np.einsum("pkj,pj->pk", poly[f] - poly[b, :1], normal[b])
        over = ((s > tol) & (s <= reach * longest[f, None])).all(axis=1) & (b != f)
        over[over] = ~_covers(poly[f[over]] - s[over, :, None] * normal[b[over], None],
                              normal[b[over]], poly[b[over]], tol)
        keep.append(over)
    keep = np.concatenate([np.zeros(0, bool)] + keep)
    order = np.argsort(b_all[keep], kind="stable")
    return b_all[keep][order], f_all[keep][order]


def _covers(outline, normal, poly, tol):
    """(p,) bool: whether each convex outline (p, 4, 3), in the plane of ``normal`` (p, 3),
    holds every vertex of ``poly`` (p, 4, 3) within ``tol``: then it cuts nothing (a stack
    of copies of one face, each over the next, would otherwise be cut once per copy)."""
    facing = np.sign(np.einsum("pj,pj->p", area_normal(outline)[1], normal))
    inward, real = inward_edges(outline, facing[:, None] * normal)
    d = np.einsum("pqkj,pkj->pqk", poly[:, :, None] - outline[:, None], inward)
    return ((d >= -tol) | ~real[:, None]).all(axis=(1, 2))


def imprint(poly, base, face, tol, min_area):
    """Cut each base face along the outlines of the faces hovering over it.

    The part of a face under one hovering just in front of it is nearly as
    dark as the inside of a box: light reaches it only through the gap. A
    leaf straddling the outline would spread its mean radiosity over the dark
    part as well and send that part's share into the hovering face's back
    (the gallery's walls and ceiling lost 5% of the emitted power so,
    docs/design.md section 13 item 5). Cut along the projected outline, the
    dark part is faces of its own, which receive and so send next to nothing.
    Each outline cuts a convex piece P into P inside it and, for each of its
    edges e_k, P inside e_1 .. e_k-1 and outside e_k (all convex).

    Parameters
    ----------
    poly : (f, 4, 3) float64, m
        Every face; triangles repeat their last vertex; convex,
        counter-clockwise about their normals.
    base, face : (p,) int64
        ``hovering_pairs``: sorted by base.
    tol : float, m
        A vertex this near a cutting line lies on it.
    min_area : float, m^2
        Pieces of this area or less are dropped (a cut along a base's edge).

    Returns
    -------
    owner : (q,) int64
        The base face each piece comes from.
    pieces : (q, n, 3) float64, m
        Convex pieces, counter-clockwise like their base, vertices past
        ``count`` repeating the last.
    count : (q,) int64
        Vertices of each piece (3 or more).
    """
    area, normal = area_normal(poly)
    e1 = poly[:, 1] - poly[:, 0]
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    basis = np.stack([e1, np.cross(normal, e1)], axis=1)              # (f, 2, 3)

    def flat(points, b):
        return np.einsum("pkj,pij->pki", points - poly[b, :1], basis[b])
    sides = 4 - np.all(poly[:, 3] == poly[:, 2], axis=1)
    owner = np.unique(base)
    xy, count = flat(poly[owner], owner), sides[owner]
    outline = _counter_clockwise(flat(poly[face], base), sides[face])
    rank = np.arange(len(base)) - np.searchsorted(base, base)
    for j in range(rank.max() + 1 if len(rank) else 0):
        which = np.full(len(poly), -1)
        which[base[rank == j]] = np.flatnonzero(rank == j)
        cut = which[owner] >= 0
        o, x, c = _cut(owner[cut], xy[cut], count[cut], outline[which[owner[cut]]],
                       sides[face[which[owner[cut]]]], tol, min_area)
        owner, xy, count = (np.concatenate([a[~cut], b]) for a, b in
                            ((owner, o), (_pad(xy, x.shape[1]), _pad(x, xy.shape[1])),
                             (count, c)))
    pieces = poly[owner, :1] + np.einsum("pki,pij->pkj", xy, basis[owner])
    return owner, pieces, count


def _counter_clockwise(xy, count):
    """2D polygons (p, 4, 2) of ``count`` (p,) vertices, reversed where clockwise."""
    k = np.arange(xy.shape[1])
    reverse = np.where(k < count[:, None], count[:, None] - 1 - k, k)
    clockwise = _area2(xy, count) < 0
    return np.where(clockwise[:, None, None], np.take_along_axis(xy, reverse[..., None], 1), xy)


def _cut(owner, xy, count, outline, sides, tol, min_area):
    """Pieces (q, n, 2) of the convex polygons ``xy`` cut by ``outline`` (p, 4, 2) of
    ``sides`` (p,) vertices: (owner (q,), xy, count (q,)), those left whole as they were."""
    rest, parts = (xy, count), []
    for k in range(4):
        a, b = outline[:, k], np.take_along_axis(
            outline, ((k + 1) % sides)[:, None, None].repeat(2, axis=2), axis=1)[:, 0]
        m = np.stack([a[:, 1] - b[:, 1], b[:, 0] - a[:, 0]], axis=1)
        length = np.linalg.norm(m, axis=1)
        # a triangle has no fourth edge, and a repeated vertex bounds nothing
        real = (k < sides) & (length > 0)
        m /= np.where(real, length, 1.0)[:, None]
        d = np.where(real[:, None], np.einsum("pki,pi->pk", rest[0] - a[:, None], m), 1.0)
        parts.append(_clip_half_plane(*rest, -d, tol))
        rest = _clip_half_plane(*rest, d, tol)
    hidden = _area2(*rest) > 2 * min_area
    pieces = [(np.flatnonzero(~hidden), xy[~hidden], count[~hidden])]
    for x, c in parts + [rest]:
        big = hidden & (_area2(x, c) > 2 * min_area)
        pieces.append((np.flatnonzero(big), x[big], c[big]))
    width = max(p[1].shape[1] for p in pieces)
    at = np.concatenate([p[0] for p in pieces])
    return (owner[at], np.concatenate([_pad(p[1], width) for p in pieces]),
            np.concatenate([p[2] for p in pieces]))


def _clip_half_plane(xy, count, d, tol):
    """Convex 2D polygons (q, n, 2) of ``count`` (q,) vertices clipped to where the
    signed distance ``d`` (q, n), m, of their vertices is >= 0 (Sutherland-Hodgman).
    Returns the clipped (q, n', 2) and their counts (q,); fewer than 3: nothing left."""
    k = np.arange(xy.shape[1])
    valid = k < count[:, None]
    nxt = np.where(k + 1 < count[:, None], k + 1, 0)
    d = np.where(np.abs(d) <= tol, 0.0, d)
    dn = np.take_along_axis(d, nxt, axis=1)
    vn = np.take_along_axis(xy, nxt[..., None], axis=1)
    crossing = valid & (d * dn < 0)
    t = np.where(crossing, d / np.where(crossing, d - dn, 1.0), 0.0)
    points = np.stack([xy, xy + t[..., None] * (vn - xy)], axis=2).reshape(len(xy), -1, 2)
    kept = np.stack([valid & (d >= 0), crossing], axis=2).reshape(len(xy), -1)
    order = np.argsort(~kept, axis=1, kind="stable")
    new_count = kept.sum(axis=1)
    width = max(int(new_count.max(initial=0)), 3)
    out = np.take_along_axis(points, order[:, :width, None], axis=1)
    last = np.take_along_axis(out, np.maximum(new_count - 1, 0)[:, None, None], axis=1)
    out = np.where((np.arange(width) < new_count[:, None])[..., None], out, last)
    return out, np.where(new_count >= 3, new_count, 0)


def _area2(xy, count):
    """(q,) float64, m^2: twice the signed area of 2D polygons (q, n, 2) of ``count`` vertices."""
    k = np.arange(xy.shape[1])
    nxt = np.take_along_axis(xy, np.where(k + 1 < count[:, None], k + 1, 0)[..., None], axis=1)
    return np.where(k < count[:, None], _cross2(xy, nxt), 0.0).sum(axis=1)


def _pad(xy, width):
    """(q, n, 2) polygons widened to ``width`` vertices by repeating the last."""
    return np.concatenate([xy, xy[:, -1:].repeat(max(width - xy.shape[1], 0), axis=1)], axis=1)


def fan_faces(count):
    """Convex polygons as fans of quads from their first vertex (a triangle last if odd).

    Parameters
    ----------
    count : (q,) int64
        Vertices of each polygon, 3 or more.

    Returns
    -------
    piece : (k,) int64
        The polygon each face comes from.
    faces : (k, 4) int64
        Vertex numbers within the polygon; a last triangle repeats its last vertex.
    """
    n = (count - 1) // 2
    piece = np.repeat(np.arange(len(count)), n)
    j = 2 * ranks(n) + 1
    last = np.minimum(j + 2, count[piece] - 1)
    return piece, np.stack([np.zeros_like(j), j, j + 1, last], axis=1)
