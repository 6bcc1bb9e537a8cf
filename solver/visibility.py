"""The one owner of the embree scene: float32 conversion, scale-aware offsets, batching.

Also the ray queries built on it: how much of an element's hemisphere surfaces
fill (``covered``) and which faces of a cluster see the other end of a link
(``visible_weights``).
"""
from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from . import geometry, spherical
from .budget import batches
from .config import TOLERANCES
from .hierarchy import find, ranks
from .sampling import sample_surfaces

# embree releases the GIL: two threads over one batch gave 7.0 M rays/s against
# 5 M for one call on the 2-core machines this runs on; small batches stay on one.
_THREAD_MIN_RAYS = 200_000


class Occluders:
    """Segment and ray queries against the input triangles.

    Parameters
    ----------
    triangles : (t, 3, 3) float64, m
        Every face of the scene (elements are coplanar subdivisions of them,
        so these are the occluders at every level of the hierarchy).
    threads : int
        Threads a large batch is split over.
    max_rays : int or None
        Most rays a caller should build in one batch (from the memory budget,
        ``solver.budget``); None: no bound.
    clear_roots : (r, r) bool, optional
        Pairs of root elements no occluder can come between
        (``unoccluded_roots``): links between them need no rays (``must_cast``).

    Attributes
    ----------
    offset : float, m
        How far ray ends are moved off their surfaces: TOLERANCES.ray_offset
        times the scene diagonal, but never below what float32 can resolve at
        the largest coordinate of the scene.
    rays : int
        Visibility (segment) rays cast so far.
    sensor_rays : int
        Primary rays of cameras and audiences cast so far (``first_hits``).

    Examples
    --------
    >>> tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    >>> occ = Occluders(tri)
    >>> occ.segments_clear(np.array([[0.2, 0.2, 1.0]]), np.array([[0.2, 0.2, -1.0]]))
    array([False])
    """

    def __init__(self, triangles, threads=2, max_rays=None, clear_roots=None):
        lo, hi = triangles.reshape(-1, 3).min(axis=0), triangles.reshape(-1, 3).max(axis=0)
        self.diagonal = float(np.linalg.norm(hi - lo))
        extent = float(np.abs(np.concatenate([lo, hi])).max())
        self.offset = max(TOLERANCES.ray_offset * self.diagonal,
                          64 * float(np.finfo(np.float32).eps) * extent)
        self.scene = rtcore_scene.EmbreeScene()
        vertices = triangles.reshape(-1, 3).astype(np.float32)
        faces = np.arange(len(vertices), dtype=np.int32).reshape(-1, 3)
        self._mesh = TriangleMesh(self.scene, vertices, faces)
        self.threads = threads
        self.max_rays = max_rays
        self.rays = 0
        self.sensor_rays = 0
        self._clear_roots = clear_roots
        self._lock = threading.Lock()

    def must_cast(self, h, receiver, source):
        """(L,) bool: the links whose visibility takes rays, all but those between roots
        no occluder can come between (``clear_roots``).

        Parameters
        ----------
        h : Hierarchy
            Whose roots ``clear_roots`` was made for.
        receiver, source : (L,) int64
        """
        if self._clear_roots is None:
            return np.ones(len(receiver), bool)
        return ~self._clear_roots[h.root[receiver], h.root[source]]

    def commit(self):
        """Build embree's acceleration structure now (its first query would), so that
        queries from several threads do not race to commit it."""
        with self._lock:
            if not self.scene.is_committed:
                self.scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32),
                               dists=np.ones(1, np.float32), query="OCCLUDED")

    def segments_clear(self, start, end, start_normal=None, end_normal=None):
        """Whether the open segments between point pairs are unblocked.

        Parameters
        ----------
        start, end : (..., 3) float32 or float64, m
            Segment ends, on surfaces.
        start_normal, end_normal : (..., 3) float, optional
            Unit normals of the surfaces the ends lie on (broadcast against the
            ends); each end is moved off its surface by ``offset`` along them,
            and by ``offset`` (at most a quarter of the segment) along the segment.

        Returns
        -------
        (N,) bool
            True where nothing lies between the two ends, N the number of
            segments, flattened in C order.
        """
        # in embree's float32 from the start: the offsets are scale-aware already
        start, end = np.asarray(start, np.float32), np.asarray(end, np.float32)
        d = end - start
        length = np.sqrt(np.einsum("...j,...j->...", d, d))[..., None]
        u = d / np.where(length > 0, length, 1)
        # Along the segment as well as off the surface: far from the origin an
        # end a fraction of a float32 ulp from a neighbouring wall rounds onto
        # it, and a move along the normal alone (parallel to that wall) would
        # leave the ray starting on the wall, blocked at t = 0. At most a
        # quarter of the segment, so that the ends of a short one cannot cross.
        along = np.minimum(np.float32(self.offset), 0.25 * length) * u
        a = start + along + (0.0 if start_normal is None
                             else np.float32(self.offset) * np.asarray(start_normal, np.float32))
        b = end - along + (0.0 if end_normal is None
                           else np.float32(self.offset) * np.asarray(end_normal, np.float32))
        return self.clear_between(a, b)

    def clear_between(self, a, b):
        """``segments_clear`` of ends already moved off their surfaces.

        For ends well inside their faces (cell centroids, points kept off the
        edges), moved off by ``offset`` along their normals beforehand.

        Parameters
        ----------
        a, b : (..., 3) float32, m

        Returns
        -------
        (N,) bool
        """
        a = np.asarray(a, np.float32).reshape(-1, 3)
        direction = np.asarray(b, np.float32).reshape(-1, 3) - a
        far = np.sqrt(np.einsum("ij,ij->i", direction, direction))
        direction /= np.where(far > 0, far, 1)[:, None]
        return self._run(a, direction, far)

    def first_hits(self, origins, directions):
        """The first surface along each ray (INTERSECT query).

        Parameters
        ----------
        origins : (N, 3) float, m
            Ray origins; moved off no surface here (give them an offset when
            they lie on one: tnear is 0).
        directions : (N, 3) float
            Unit directions.

        Returns
        -------
        prim : (N,) int64
            Index of the triangle hit (into the ``triangles`` given to the
            constructor), -1 for a miss.
        t : (N,) float64, m
            Distance to the hit along the ray; inf for a miss.
        """
        o = np.ascontiguousarray(np.reshape(origins, (-1, 3)), dtype=np.float32)
        d = np.ascontiguousarray(np.reshape(directions, (-1, 3)), dtype=np.float32)
        if len(o) == 0:
            return np.empty(0, np.int64), np.empty(0, np.float64)
        with self._lock:
            self.sensor_rays += len(o)
        parts = self._map(lambda i: self.scene.run(o[i], d[i], query="INTERSECT", output=1),
                          len(o))
        prim = np.concatenate([p["primID"] for p in parts]).astype(np.int64)
        t = np.concatenate([p["tfar"] for p in parts]).astype(np.float64)
        return prim, np.where(prim >= 0, t, np.inf)

    def _run(self, origins, directions, far):
        """OCCLUDED query in float32, split over threads for large batches."""
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        t = np.ascontiguousarray(far, dtype=np.float32)
        with self._lock:
            self.rays += len(o)
        hits = self._map(lambda i: self.scene.run(o[i], d[i], dists=t[i], query="OCCLUDED"),
                         len(o))
        return np.concatenate(hits) == -1

    def _map(self, query, n):
        """Apply ``query`` (taking an index into the batch) to a batch of ``n`` rays.

        One call for a small batch, else one call per thread on consecutive
        parts; returns the list of the parts' results in order.
        """
        if n < _THREAD_MIN_RAYS or self.threads < 2:
            return [query(slice(None))]
        # Slices are views: each thread owns its part of the arrays, which are
        # this call's own float32 copies (embree overwrites the dists it is given).
        self.commit()
        bounds = np.linspace(0, n, self.threads + 1).astype(int)
        parts = [slice(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:])]
        with ThreadPoolExecutor(self.threads) as pool:
            return list(pool.map(query, parts))


def covered(h, tris, occluders, elements, rays, rng):
    """The share of each element's hemisphere that fronts of surfaces fill.

    The share of rays from random points of each element, cosine-distributed
    and stratified over the hemisphere, that hit a front, or a side of a
    two-sided surface: not the sky, nor the black back of a one-sided
    surface. It estimates, without bias, the sum of the element's form
    factors to everything it can receive light from (1: a closed
    hemisphere), which ``Transport.normalise`` scales its row to.

    Parameters
    ----------
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
        Built from ``tris.triangles``.
    elements : (n,) int64
        Face elements.
    rays : int
        Per element.
    rng : numpy.random.Generator

    Returns
    -------
    (n,) float64
        In [0, 1], a multiple of 1 / ``rays``.
    """
    start = geometry.random_points(h.vertices[elements], rays, rng,
                                   TOLERANCES.sample_shrink).reshape(-1, 3)
    normal = np.repeat(h.normal[elements], rays, axis=0)
    # stratified: a leaf's share is a mean of 0s and 1s, whose noise the
    # scaling would carry into its row
    direction = spherical.stratified_cosine(h.normal[elements], rays, rng)
    prim, _ = occluders.first_hits(start + occluders.offset * normal, direction)
    front = prim >= 0
    front[front] = tris.seen_root(prim[front], direction[front]) >= 0
    return front.reshape(len(elements), rays).mean(axis=1)


def visible_weights(h, weights, ends, others, other_weights, occluders, rng, cells):
    """Orientation weights times the share of each root that reaches the other end.

    A cluster link carries one visibility, the share of its point pairs
    that are clear. Handing its transfer out by orientation alone gives the
    faces the other end cannot see (the inside of a drawer, the underside of
    a desk) a share of the light and takes it from the faces it does see
    (graz: visible faces of receiver clusters gathered half their light).
    A ray from each of a root's ``4**TOLERANCES.weight_level`` cells to a point drawn
    on the other end's surfaces (``sampling.sample_surfaces``) makes the shares
    follow the shadows; renormalised, each link's weights keep their
    area-weighted mean of 1, so that F keeps its meaning. Roots holding less
    than ``TOLERANCES.weight_share`` of a link's weight cast no rays (graz:
    57% of the entries, 0.6% of the weight). A link none of whose rays is
    clear keeps its orientation weights.

    Parameters
    ----------
    h : Hierarchy
    weights : tuple of (k,) int64, int64, float64
        ``orientation_weights`` (q, l, w) of the ends.
    ends, others : (L,) int64
        The weighted end of each link and the other end.
    other_weights : tuple
        ``orientation_weights`` of the other ends, whose points the rays go to.
    occluders : Occluders
    rng : numpy.random.Generator
    cells : (r, 4**TOLERANCES.weight_level, 3) float32, m
        ``root_cells``.

    Returns
    -------
    (k,) float64
    """
    q, l, w = weights
    mass = np.where(h.is_cluster[ends][l], h.area[q] * w, 0.0)
    total = np.bincount(l, mass, minlength=len(ends))
    tested = np.flatnonzero((mass > 0) & (mass >= TOLERANCES.weight_share * total[l]))
    if not len(tested):
        return w
    # entries come link by link: runs of l, no sort needed
    lt = l[tested]
    start = np.concatenate([[True], lt[1:] != lt[:-1]])
    links_tested = lt[start]
    k = 4 ** TOLERANCES.weight_level
    # in batches of whole links, as many rays each as the budget allows (max_rays)
    first = np.flatnonzero(start)
    bounds = batches(k * np.diff(np.append(first, len(tested))), occluders.max_rays)
    seen = w.copy()
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        entries = slice(first[lo], first[hi] if hi < len(first) else len(tested))
        seen[tested[entries]] *= _clear_share(h, q[tested[entries]], lt[entries],
                                              links_tested[lo:hi], ends, others, other_weights,
                                              occluders, rng, cells)
    area = h.area[q] * seen
    total = np.bincount(l, area, minlength=len(ends))
    ok = (total > 0)[l]
    return np.where(ok, seen * h.area[ends][l] / np.where(ok, total[l], 1.0), w)


def _clear_share(h, roots, lt, links, ends, others, other_weights, occluders, rng, cells):
    """(e,) float64: the share of the rays from each entry's root cells (``roots`` (e,) int64,
    of the links ``lt`` (e,), in runs of ``links`` (u,)) to the other end that arrive."""
    at = np.searchsorted(links, lt)
    k = cells.shape[1]
    count = min(2 * k, k * int(np.bincount(at).max()))
    y, n_y, _ = sample_surfaces(h, others[links], ends[links], count, rng, occluders.offset,
                                _restricted(other_weights, links))
    y += np.float32(occluders.offset) * n_y.astype(np.float32)
    # entries come link by link; each takes k consecutive ends of its link's points
    pick = (k * ranks(np.bincount(at)))[:, None] % count + np.arange(k)
    clear = occluders.clear_between(cells[roots], y[at[:, None], pick])
    return clear.reshape(len(roots), k).mean(axis=1)


def _restricted(weights, links):
    """``orientation_weights`` entries (q, l, w) of ``links`` only, l renumbered."""
    q, l, w = weights
    at = find(links, l)
    keep = at >= 0
    return q[keep], at[keep], w[keep]


def root_cells(h, offset):
    """(r, 4**TOLERANCES.weight_level, 3) float32, m: the roots' cell centroids, moved
    ``offset`` off their fronts (the roots are the first rows of ``h``)."""
    n = int(np.count_nonzero(h.level == 0))
    cells = geometry.quadrature(h.vertices[:n], h.is_tri[:n], TOLERANCES.weight_level)[0]
    return (cells + offset * h.normal[:n, None]).astype(np.float32)


def unoccluded_roots(h, triangles, max_pairs=TOLERANCES.shaft_test_size):
    """Pairs of roots that no occluder can come between.

    A segment from the front of root i to the front of root j lies strictly in
    front of both planes, so a triangle can block it only if it has a vertex
    in front of each, and only if the two roots do not lie on one (closed)
    side of the triangle's plane, which the segment would then not cross. A
    pair no triangle can block casts no rays for its links or theirs below
    (every pair of walls of a convex room).

    Parameters
    ----------
    h : Hierarchy
    triangles : (t, 3, 3) float64, m
    max_pairs : int
        Above roots * triangles of this, return None (no shortcut).

    Returns
    -------
    (r, r) bool or None
    """
    roots = h.roots
    if len(roots) * len(triangles) > max_pairs:
        return None
    tol = 1e-9 * np.linalg.norm(np.ptp(triangles.reshape(-1, 3), axis=0))
    n_root, n_tri = h.normal[roots], geometry.cross(triangles[:, 1] - triangles[:, 0],
                                                    triangles[:, 2] - triangles[:, 0])
    n_tri /= np.linalg.norm(n_tri, axis=1, keepdims=True)
    # vertices of each triangle above each root's plane: (r, t)
    up = np.einsum("tkj,rj->rtk", triangles, n_root) - np.einsum(
        "rj,rj->r", n_root, h.vertices[roots, 0])[:, None, None]
    F = (up > tol).any(axis=2).astype(np.float32)
    # each root's vertices against each triangle's plane: (r, t)
    side = np.einsum("rkj,tj->rtk", h.vertices[roots], n_tri) - np.einsum(
        "tj,tj->t", n_tri, triangles[:, 0])[None, :, None]
    above = (side >= -tol).all(axis=2)
    below = (side <= tol).all(axis=2) & ~above
    FA, FB = F * above, F * below
    blockers = F @ F.T - FA @ FA.T - FB @ FB.T
    return blockers < 0.5
