"""Closed-form point-to-polygon form factors (Lambert's contour integral).

For a differential area at x with unit normal n and a polygon with vertices
v_k ordered by the right-hand rule about its front normal,

    F(x) = -1/(2 pi) * sum_k  n . (unit(r_k x r_k+1) * angle(r_k, r_k+1)),  r_k = v_k - x,

exact when the polygon lies wholly above the tangent plane of x; the polygon is
therefore clipped to that half-space first (Sutherland-Hodgman, one plane).
The sign convention makes F > 0 when the polygon's front faces x; a negative
value means x sees its back, and a one-sided polygon gives nothing there.
Unlike the point-to-disk approximation this stays bounded (F <= 1) for
adjacent and touching elements.
"""
from __future__ import annotations

import numpy as np

from .kernels import compiled_loops

#: Polygon vertices (L * k) of one ``clip_to_front`` call from which the compiled
#: loop (``solver.compiled``) clips them: numpy's masks, copies and fancy indexing
#: took 11% of an office2 solve, but importing numba costs more than a small call.
COMPILED_VERTICES = 400_000
#: Point-edge pairs (L * m * k) of one ``point_to_polygon`` call from which the
#: compiled loop takes it: numpy's 30 passes over (L, m, k) temporaries took 3.1-3.6
#: times the loop (1M pairs, load 15); the Cornell hr solve's CPU fell from 30.2 s to
#: 19.4 s with it (load 17-18), the same links, leaves and rays, B to 5e-12.
#: The loop's arctan2 (libm) differs from numpy's vectorised one in the last bit of
#: 8% of its values, so the factors agree to rounding, not bit for bit; the cube's and
#: the Cornell importance solve's calls (up to 240k pairs) stay below.
COMPILED_FACTORS = 1_000_000


def clip_above_plane(poly, point, normal):
    """Clip convex polygons to the open half-space in front of a plane.

    Parameters
    ----------
    poly : (L, k, 3) float64, m
        Convex polygons; repeated vertices are allowed.
    point : (L, 3) float64, m
        A point of each clipping plane.
    normal : (L, 3) float64
        Unit normal of each plane; the kept side is where it points.

    Returns
    -------
    (L, 2k, 3) float64, m
        The clipped polygons; dropped rows repeat the previous kept vertex
        (zero-length edges), a polygon wholly behind collapses to one point.
    """
    return _clip_at_heights(poly, np.einsum("lkj,lj->lk", poly - point[:, None, :], normal))


def _clip_at_heights(poly, d):
    """``clip_above_plane`` given each vertex's height ``d`` (L, k) float64, m, above the
    plane (``clip_to_front`` has them already)."""
    nxt, d_next = np.roll(poly, -1, axis=1), np.roll(d, -1, axis=1)
    keep, crosses = d > 0, (d > 0) != (d_next > 0)
    denom = np.where(crosses, d - d_next, 1.0)
    cut = poly + (d / denom)[..., None] * (nxt - poly)
    rows = 2 * poly.shape[1]
    out = np.stack([poly, cut], axis=2).reshape(len(poly), rows, 3)
    valid = np.stack([keep, crosses], axis=2).reshape(len(poly), rows)
    index = np.where(valid, np.arange(valid.shape[1]), -1)
    filled = np.maximum.accumulate(index, axis=1)
    # a leading dropped row takes the last kept vertex: the polygon is cyclic
    filled = np.where(filled < 0, index.max(axis=1, keepdims=True), filled)
    return np.take_along_axis(out, np.maximum(filled, 0)[..., None], axis=1)


def point_to_polygon(x, n, poly):
    """Signed form factor from differential areas to whole polygons.

    Parameters
    ----------
    x : (L, m, 3) float64, m
        Receiver points, ``m`` per polygon.
    n : (L, 3) float64
        Unit receiver normal, one per polygon row.
    poly : (L, k, 3) float64, m
        Source polygons, already clipped to the receiver's front half-space.

    Returns
    -------
    (L, m) float64
        Form factor dA(x) -> polygon; negative where x sees the polygon's back.
    """
    loops = compiled_loops(x.shape[0] * x.shape[1] * poly.shape[1], COMPILED_FACTORS)
    if loops is not None:
        return loops.point_to_polygon(x, n, poly)
    # component-major (3, L, m, k + 1) with the first vertex again at the end: each
    # component and the next vertex's are contiguous views, not np.roll's copies
    closed = np.concatenate([poly, poly[:, :1]], axis=1).transpose(2, 0, 1)
    r = closed[:, :, None, :] - x.transpose(2, 0, 1)[..., None]
    # the squared length summed in einsum's order (x + z) + y: the same bits as before
    r /= np.sqrt((r[0] * r[0] + r[2] * r[2]) + r[1] * r[1])
    a, b = r[..., :-1], r[..., 1:]
    # n . (r x r') and |r x r'| component by component (np.cross is slower here), each
    # sum and difference accumulated in place in the same order as written out
    c = [a[i] * b[j] for i, j in ((1, 2), (2, 0), (0, 1))]
    for c_i, (i, j) in zip(c, ((2, 1), (0, 2), (1, 0))):
        c_i -= a[i] * b[j]
    sin, cos, projected = c[0] * c[0], a[0] * b[0], c[0] * n[:, None, None, 0]
    for j in (1, 2):
        sin += c[j] * c[j]
        cos += a[j] * b[j]
        projected += c[j] * n[:, None, None, j]
    np.sqrt(sin, out=sin)
    scale = np.arctan2(sin, cos, out=cos)
    some = sin > 1e-300
    np.divide(scale, sin, out=scale, where=some)
    scale[~some] = 0.0
    projected *= scale
    return -projected.sum(axis=2) / (2.0 * np.pi)


def clip_to_front(poly, point, normal):
    """``clip_above_plane`` where a polygon crosses the plane; the rest padded.

    Parameters
    ----------
    poly : (L, k, 3) float64, m
    point : (L, 3) float64, m
    normal : (L, 3) float64

    Returns
    -------
    clipped : (L, 2k, 3) float64, m
        Rows that lie wholly in front keep their k vertices first and repeat
        the last one (zero-length edges, zero-area fan triangles).
    straddles : (L,) bool
        Where the plane cut the polygon (or it lies wholly behind).
    """
    loops = compiled_loops(poly.shape[0] * poly.shape[1], COMPILED_VERTICES)
    if loops is not None:
        return loops.clip_to_front(poly, point, normal)
    height = np.einsum("lkj,lj->lk", poly - point[:, None, :], normal)
    straddles = (height <= 0).any(axis=1)
    k = poly.shape[1]
    clipped = np.empty((len(poly), 2 * k, 3), poly.dtype)
    clipped[:, :k], clipped[:, k:] = poly, poly[:, -1:]
    clipped[straddles] = _clip_at_heights(poly[straddles], height[straddles])
    return clipped, straddles


def point_factors(x, n_receiver, clipped, straddles):
    """One-sided form factors from receiver points to source polygons.

    Parameters
    ----------
    x : (L, m, 3) float64, m
        Receiver points (on one planar receiver per row).
    n_receiver : (L, 3) float64
        Receiver unit normals.
    clipped, straddles
        The sources clipped to the receivers' front half-spaces (``clip_to_front``).

    Returns
    -------
    (L, m) float64
        ``max(0, F)``: the receiver takes light only on its front side (the
        clip) from the source's front side (the clamp).
    """
    F = np.empty(x.shape[:2])
    k = clipped.shape[1] // 2
    s = straddles
    with np.errstate(invalid="ignore", divide="ignore"):
        # unclipped rows need only their first k vertices: half the edges
        F[~s] = point_to_polygon(x[~s], n_receiver[~s], clipped[~s, :k])
        F[s] = point_to_polygon(x[s], n_receiver[s], clipped[s])
    return np.maximum(np.nan_to_num(F, nan=0.0), 0.0)


def clipped_children(h, receiver, source):
    """The four children of each link's split source, clipped to the front of its receiver.

    Parameters
    ----------
    h : Hierarchy
    receiver, source : (L,) int64
        Face elements; every source has been split (four children, as a
        face always is).

    Returns
    -------
    x, n : (L * 4, 3) float64
        Each receiver's centroid (m) and unit normal, once per child.
    seen : (L * 4, 8, 3) float64, m
        Each child clipped to the front of its receiver (``clip_to_front``).
    straddles : (L * 4,) bool
    """
    kids = h.first_child[source][:, None] + np.arange(4)
    x, n = np.repeat(h.centroid[receiver], 4, axis=0), np.repeat(h.normal[receiver], 4, axis=0)
    seen, straddles = clip_to_front(h.vertices[kids].reshape(-1, 4, 3), x, n)
    return x, n, seen, straddles


def child_factors(h, receiver, source):
    """(L, 4) float64: the unoccluded point factors from each receiver's centroid to the
    four children of its split source (``clipped_children``'s parameters)."""
    x, n, seen, straddles = clipped_children(h, receiver, source)
    return point_factors(x[:, None], n, seen, straddles)[:, 0].reshape(-1, 4)
