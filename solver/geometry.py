"""Planar convex polygons of 3 or 4 vertices as whole arrays.

A polygon is four rows of vertices; a triangle repeats its last vertex, so that
every formula below (Newell's area, the contour integral of the form factor)
sees a zero-length fourth edge and needs no branch.
"""
from __future__ import annotations

import numpy as np

from .kernels import compiled_loops

#: Points of one ``random_points`` call from which the compiled loop
#: (``solver.compiled``) draws them: numpy's temporaries take 10 times the time
#: of the random numbers, but importing numba costs more than a small call.
COMPILED_POINTS = 1_000_000


def cross(a, b):
    """Cross products of broadcast (..., 3) arrays, component by component.

    Three to four times faster than ``np.cross`` on the millions of short
    vectors of a batch (it moves axes and copies).
    """
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape, np.result_type(a, b))
    np.multiply(a[..., 1], b[..., 2], out=out[..., 0])
    out[..., 0] -= a[..., 2] * b[..., 1]
    np.multiply(a[..., 2], b[..., 0], out=out[..., 1])
    out[..., 1] -= a[..., 0] * b[..., 2]
    np.multiply(a[..., 0], b[..., 1], out=out[..., 2])
    out[..., 2] -= a[..., 1] * b[..., 0]
    return out


def inward_edges(poly, normal):
    """Unit in-plane normals of convex polygons' edges, pointing inside.

    Parameters
    ----------
    poly : (..., k, 3) float64, m
        Counter-clockwise about ``normal``; a triangle may repeat a vertex.
    normal : (..., 3) float64
        Unit normal of each polygon's plane.

    Returns
    -------
    inward : (..., k, 3) float64
        Edge v_i -> v_i+1's normal (left of it), 0 for a zero-length edge.
    real : (..., k) bool
        The edges of non-zero length: a repeated vertex bounds nothing.
    """
    inward = cross(normal[..., None, :], np.roll(poly, -1, axis=-2) - poly)
    length = np.linalg.norm(inward, axis=-1)
    real = length > 0
    return inward / np.where(real, length, 1.0)[..., None], real


def newell(poly):
    """Twice the vector area of planar polygons.

    Parameters
    ----------
    poly : (..., k, 3) float64, m

    Returns
    -------
    (..., 3) float64, m^2
        Normal times twice the area (right-hand rule on the vertex order).
    """
    return cross(poly, np.roll(poly, -1, axis=-2)).sum(axis=-2)


def area_normal(poly):
    """Area and unit normal of planar polygons.

    Parameters
    ----------
    poly : (..., k, 3) float64, m

    Returns
    -------
    area : (...,) float64, m^2
    normal : (..., 3) float64
        Unit normal by the right-hand rule; zero for a degenerate polygon.
    """
    twice = newell(poly)
    norm = np.linalg.norm(twice, axis=-1)
    normal = twice / np.where(norm > 0, norm, 1.0)[..., None]
    return 0.5 * norm, normal


def centroid(poly):
    """Area centroid of convex polygons (fan of triangles from the first vertex).

    Parameters
    ----------
    poly : (..., k, 3) float64, m

    Returns
    -------
    (..., 3) float64, m
        The vertex mean where the polygon has no area.
    """
    v0 = poly[..., :1, :]
    a, b = poly[..., 1:-1, :], poly[..., 2:, :]
    fan = np.linalg.norm(cross(a - v0, b - v0), axis=-1)[..., None]
    total = fan.sum(axis=-2)
    mean = (fan * (v0 + a + b)).sum(axis=-2) / (3.0 * np.where(total > 0, total, 1.0))
    return np.where(total > 0, mean, poly.mean(axis=-2))


def subdivide(poly, is_tri):
    """Split polygons four ways: triangles at edge midpoints, quads bilinearly.

    Children keep the parent's orientation and tile it exactly.

    Parameters
    ----------
    poly : (n, 4, 3) float64, m
    is_tri : (n,) bool

    Returns
    -------
    (n, 4, 4, 3) float64, m
        Four children per polygon, each padded to four rows.
    """
    v0, v1, v2, v3 = (poly[:, k, :] for k in range(4))
    m01, m12, m23, m30 = (v0 + v1) / 2, (v1 + v2) / 2, (v2 + v3) / 2, (v3 + v0) / 2
    m20, c = (v2 + v0) / 2, poly.mean(axis=1)
    quads = np.stack([np.stack(q, axis=1) for q in (
        (v0, m01, c, m30), (m01, v1, m12, c), (c, m12, v2, m23), (m30, c, m23, v3))], axis=1)
    tris = np.stack([np.stack(t, axis=1) for t in (
        (v0, m01, m20, m20), (m01, v1, m12, m12), (m20, m12, v2, v2), (m01, m12, m20, m20))],
        axis=1)
    return np.where(is_tri[:, None, None, None], tris, quads)


def quadrature(poly, is_tri, level):
    """Composite midpoint rule: centroids of the ``4**level`` sub-polygons.

    Parameters
    ----------
    poly : (n, 4, 3) float64, m
    is_tri : (n,) bool
    level : int
        0 is the centroid alone; each level splits every cell four ways.

    Returns
    -------
    points : (n, 4**level, 3) float64, m
    weights : (n, 4**level) float64
        Cell area over polygon area; each row sums to 1.
    cells : (n, 4**level, 4, 3) float64, m
        The cells themselves (visibility rays start inside them).
    """
    n = len(poly)
    cells = poly[:, None]
    for _ in range(level):
        k = cells.shape[1]
        flat = subdivide(cells.reshape(n * k, 4, 3), np.repeat(is_tri, k))
        cells = flat.reshape(n, 4 * k, 4, 3)
    area, _ = area_normal(cells)
    total = area.sum(axis=1, keepdims=True)
    return centroid(cells), area / np.where(total > 0, total, 1.0), cells


def random_points(poly, count, rng, shrink=0.0, dtype=np.float64, index=None):
    """Uniform random points on convex polygons.

    Parameters
    ----------
    poly : (n, k, 3) float64, m
        Convex polygons; repeated vertices (zero-area fan triangles) are allowed.
    count : int
        Points per polygon.
    rng : numpy.random.Generator
    shrink : float or (m,) float
        Each fan triangle is shrunk about its centroid by this fraction, so
        that no ray starts on a shared edge, where float32 rounding could put
        it inside the neighbour.
    dtype : numpy dtype
        float32 for ray ends, which embree takes in float32 anyway.
    index : (m,) int64, optional
        Sample ``poly[index]`` instead, each polygon's fan triangles measured
        once however often it is drawn on (a cluster's roots, millions of
        times over a pass's links).

    Returns
    -------
    (m, count, 3) dtype, m
        m = n without ``index``.
    """
    v0 = poly[:, 0, :]
    edges = poly[:, 1:, :] - v0[:, None, :]
    fan = np.linalg.norm(cross(edges[:, :-1], edges[:, 1:]), axis=-1)
    cumulative = np.cumsum(fan, axis=1)
    rows = np.arange(len(poly)) if index is None else np.asarray(index)
    u, v, pick = rng.random((3, len(rows), count), dtype=dtype)
    shrink = np.broadcast_to(np.asarray(shrink, dtype=dtype).reshape(-1), (len(rows),))
    loops = compiled_loops(u.size, COMPILED_POINTS)
    points = points_in_fans if loops is None else loops.points_in_fans
    return points(v0.astype(dtype), edges.astype(dtype), cumulative, rows, u, v, pick, shrink)


def points_in_fans(v0, edges, cumulative, rows, u, v, pick, shrink):
    """Points of polygons' fan triangles from uniform numbers, for ``random_points``.

    Parameters
    ----------
    v0 : (n, 3) float32 or float64, m
        Each polygon's first vertex.
    edges : (n, k - 1, 3), v0's dtype, m
        The other vertices less v0.
    cumulative : (n, k - 2) float64, m^2
        Running sums of twice the fan triangles' areas.
    rows : (m,) int64
        The polygon of each row of points.
    u, v, pick : (m, count), v0's dtype
        Uniform numbers in [0, 1): the barycentric pair, and the one that picks
        a fan triangle with its share of the area.
    shrink : (m,), v0's dtype
        Each fan triangle shrunk about its centroid by this fraction.

    Returns
    -------
    (m, count, 3), v0's dtype, m
    """
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    shrink = shrink[:, None]
    u, v = (1 - shrink) * u + shrink / 3, (1 - shrink) * v + shrink / 3
    # fan triangle t = (v0, v_t+1, v_t+2), picked with its share of the area: the
    # running sums it passes, counted a column at a time (no (m, count, k - 2) temporary)
    c = cumulative[rows]
    x = pick * c[:, -1:]
    t = np.zeros(u.shape, np.intp)
    for j in range(c.shape[1]):
        t += x > c[:, j:j + 1]
    np.minimum(t, cumulative.shape[1] - 1, out=t)
    # edges t and t + 1 of each point's polygon by flat row: one gather each
    t += (edges.shape[1] * rows)[:, None]
    flat = edges.reshape(-1, 3)
    out = u[..., None] * flat[t]
    out += v0[rows][:, None]
    t += 1
    out += v[..., None] * flat[t]
    return out


def distance_to_polygon(points, poly):
    """Euclidean distance from points to convex planar polygons (their closed areas).

    Parameters
    ----------
    points : (n, 3) float64, m
    poly : (n, k, 3) float64, m
        One polygon per point; repeated vertices are allowed.

    Returns
    -------
    (n,) float64, m
    """
    _, normal = area_normal(poly)
    height = np.einsum("nj,nj->n", points - poly[:, 0], normal)
    foot = points - height[:, None] * normal
    start, edge = poly, np.roll(poly, -1, axis=1) - poly
    # the foot is inside when it lies left of every edge (zero-length edges agree)
    side = np.einsum("nkj,nj->nk", cross(edge, foot[:, None] - start), normal)
    inside = (side >= 0).all(axis=1)
    t = np.einsum("nkj,nkj->nk", points[:, None] - start, edge)
    t = np.clip(t / np.maximum(np.einsum("nkj,nkj->nk", edge, edge), 1e-300), 0.0, 1.0)
    to_edge = np.linalg.norm(points[:, None] - (start + t[..., None] * edge), axis=2).min(axis=1)
    return np.where(inside, np.abs(height), to_edge)


def cosine_directions(rng, normal, u=None, rays=1):
    """Unit directions about normals with density cos / pi (Malley's method).

    Parameters
    ----------
    rng : numpy.random.Generator
    normal : (k, 3) float64
        Unit normals, each the axis of ``rays`` consecutive directions.
    u : (2, k rays) float64, optional
        The uniform numbers in [0, 1) to map (stratified ones, say); drawn
        from ``rng`` when omitted.
    rays : int
        Directions per normal: the tangent frame is made once per normal,
        not once per direction (the final gather's 16-64 rays a point), with
        the bits of a frame made for each of the normal's repeats.

    Returns
    -------
    (k rays, 3) float64
    """
    u1, u2 = rng.random((2, len(normal) * rays)) if u is None else u
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    a = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    s = cross(normal, a)
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    b = cross(normal, s)
    z = np.sqrt(np.maximum(1 - u1, 0.0))
    shape = (len(normal), rays, 1)
    d = ((r * np.cos(phi)).reshape(shape) * s[:, None] + (r * np.sin(phi)).reshape(shape)
         * b[:, None] + z.reshape(shape) * normal[:, None])
    return d.reshape(-1, 3)
