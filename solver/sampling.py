"""Ray ends: random points on link ends and on clipped polygons, and the rays cast to them.

The links (``links``), the final gather (``final_gather``) and the cluster
weights (``visibility.visible_weights``) draw their ray ends here: uniform in
area or by solid angle on a polygon, or from the defensive mixture over the
faces of a cluster, kept off the edges by a few ray offsets.
"""
from __future__ import annotations

import numpy as np

from . import geometry, spherical
from .clusters import orientation_weights
from .config import TOLERANCES


def sample_surfaces(h, ids, others, count, rng, offset, weights=None):
    """Random points on the surfaces of link ends, from the mixture of cluster links
    (``links._evaluate_clustered``).

    Parameters
    ----------
    h : Hierarchy
    ids : (L,) int64
        The ends sampled: a face element draws on itself, a cluster on its roots.
    others : (L,) int64
        The other end of each link.
    count : int
        Points per end, stratified over the mixture.
    rng : numpy.random.Generator
    offset : float, m
        The ray offset; points keep off the edges by ``shrink_for_area``.
    weights : tuple of (k,) arrays, optional
        ``clusters.orientation_weights(h, ids, ...)`` towards ``others``,
        when the caller has them.

    Returns
    -------
    points : (L, count, 3) float32, m
    normal : (L, count, 3) float64
        Of the face each point lies on.
    g : (L, count) float64
        Uniform density over the mixture's at each point (at most 2).
    """
    q, l, w = (orientation_weights(h, ids, h.centroid[others], h.radius[others])
               if weights is None else weights)
    # mixture mass of each (root, link) entry; each link's entries sum to 1
    mass = h.area[q] * (0.5 + 0.5 * w) / h.area[ids][l]
    cumulative = np.concatenate([[0.0], np.cumsum(mass)])
    first = np.searchsorted(l, np.arange(len(ids)))
    last = np.append(first[1:], len(l)) - 1
    # stratified, in random order: pairs of two draws stay independent
    strata = rng.permuted(np.arange(count) + rng.random((len(ids), count)), axis=1) / count
    start, total = cumulative[first], cumulative[last + 1] - cumulative[first]
    target = start[:, None] + strata * total[:, None]
    entry = np.clip(np.searchsorted(cumulative, target, side="right") - 1,
                    first[:, None], last[:, None]).ravel()
    face = q[entry]
    points = geometry.random_points(h.vertices, 1, rng, shrink_for_area(h.area[face], offset),
                                    np.float32, index=face)
    return (points.reshape(len(ids), count, 3), h.normal[face].reshape(len(ids), count, 3),
            (1.0 / (0.5 + 0.5 * w[entry])).reshape(len(ids), count))


def near_field(h, receiver, source):
    """Links whose ray ends are drawn by solid angle rather than by area (``cast_to``).

    Area sampling is as good as any while the kernel cos_s / r^2 varies
    little over the source; it fails where the receiver is near the source
    compared with the source's size, a small part of the source then
    carrying most of the kernel (a wall 2 cm below a 2.5 m ceiling element).
    Solid-angle sampling costs about three times more per ray, so it is kept
    to links over whose ends the distance r varies by more than
    TOLERANCES.near_field (the 1/r^2 of the kernel then by its square): 8.5%
    of the final Cornell box links (2% at 16, 44% at 2).

    Parameters
    ----------
    h : Hierarchy
    receiver, source : (L,) int64

    Returns
    -------
    (L,) bool
        r_max > near_field * r_min, with r_max the centre distance plus both
        radii and r_min the distance from the receiver's centroid to the
        source polygon less the receiver's radius (0 if negative).
    """
    c_r, radius_r = h.centroid[receiver], h.radius[receiver]
    far = np.linalg.norm(c_r - h.centroid[source], axis=1) + radius_r + h.radius[source]
    near = geometry.distance_to_polygon(c_r, h.vertices[source]) - radius_r
    return far > TOLERANCES.near_field * np.maximum(near, 0.0)


def cast_to(lit, seen, n_r, n_s, k, occluders, rng, near=None):
    """k jittered rays per lit cell to the seen source, weighted by the kernel.

    The point factor counts the whole (clipped) source; what the rays must
    supply is the share of it that is seen, the visible fraction of the
    projected solid angle (what the point factor integrates). Far sources
    take ray ends uniform in area, each ray weighted by cos * cos / r^2;
    near ones (``near``) take them uniform in the solid angle seen from each
    ray start (``spherical.points_by_solid_angle``), each ray weighted by
    cos_r times that solid angle, the cos_s / r^2 being in the density.
    Either way a ratio estimator (consistent, slightly biased) makes the
    share the projected solid angle, so that a leaf's visible factors still
    sum to its covered hemisphere where an occluder hides the near, bright
    part of a source but not its far part. Area sampling would rarely put a
    ray on the small patch of a large source that a nearby occluder hides,
    though it carries most of the kernel (a light 1 mm below a ceiling).

    Parameters
    ----------
    lit : (L, m, 8, 3) float64, m
    seen : (L, 8, 3) float64, m
    n_r, n_s : (L, 3) float64
    k : int
    near : (L,) bool, optional
        Links whose ray ends are drawn by solid angle (``near_field``); none
        when omitted.

    Returns
    -------
    seen_weight, total_weight : (L, m) float64
        Kernel weight of the unblocked rays and of all rays per cell (where the
        kernel vanishes, each ray weighs 1).
    """
    L, m = lit.shape[:2]
    start = _points_on(lit.reshape(L * m, lit.shape[2], 3), k, rng, occluders.offset)
    return cast_from(start.reshape(L, m * k, 3), seen, n_r, n_s, m, k, occluders, rng, near)


def cast_from(start, seen, n_r, n_s, m, k, occluders, rng, near=None):
    """``cast_to`` from given ray starts, k in each of m cells per link.

    Parameters
    ----------
    start : (L, m * k, 3) float32, m
    seen : (L, 8, 3) float64, m
    n_r, n_s : (L, 3) float64
    m, k : int
    near : (L,) bool, optional

    Returns
    -------
    seen_weight, total_weight : (L, m) float64
    """
    L = len(start)
    f32 = np.float32
    near = np.zeros(L, bool) if near is None else near
    end = np.empty_like(start)
    end[~near] = _points_on(seen[~near], m * k, rng, occluders.offset)
    end[near], solid_angle = _points_by_solid_angle(start[near], seen[near], m, k, rng,
                                                    occluders.offset)
    clear = occluders.segments_clear(start, end, n_r.astype(f32)[:, None],
                                     n_s.astype(f32)[:, None]).reshape(L, m, k)
    d = (end - start).astype(np.float64)
    r2 = np.einsum("lij,lij->li", d, d)
    cos_r = np.maximum(np.einsum("lij,lj->li", d, n_r), 0.0)
    cos_s = np.maximum(-np.einsum("lij,lj->li", d, n_s), 0.0)
    G = cos_r * cos_s / np.where(r2 > 0, r2 * r2, 1.0)
    G[near] = cos_r[near] / np.sqrt(np.where(r2[near] > 0, r2[near], 1.0)) * solid_angle
    G = G.reshape(L, m, k)
    G = np.where(G.sum(axis=2, keepdims=True) > 0, G, 1.0)
    return (G * clear).sum(axis=2), G.sum(axis=2)


def _points_by_solid_angle(start, seen, m, k, rng, offset, block=2048):
    """Ray ends by solid angle on clipped polygons, stratified per cell and link.

    Parameters
    ----------
    start : (n, m * k, 3) float32, m
        Ray starts, k in each of m cells.
    seen : (n, 8, 3) float64, m
        ``clip_to_front`` rows; the ones left whole use their first four vertices.
    m, k : int
    rng : numpy.random.Generator
    offset : float, m
    block : int
        Links per call of the sampler (bounds its (8, 3, block, m k) temporaries).

    Returns
    -------
    end : (n, m * k, 3) float32, m
    solid_angle : (n, m * k) float64, sr
        Of the polygon at each start (0 where the end was drawn by area).
    """
    end = np.empty_like(start)
    solid_angle = np.empty(start.shape[:2])
    u_pick, u2 = spherical.stratified(len(start), m, k, rng)
    half = seen.shape[1] // 2
    whole = (seen[:, half:] == seen[:, half - 1:half]).all(axis=(1, 2))
    for rows in (np.flatnonzero(whole), np.flatnonzero(~whole)):
        for part in np.array_split(rows, -(-len(rows) // block)) if len(rows) else ():
            poly = seen[part, :half] if whole[part[0]] else seen[part]
            end[part], solid_angle[part] = spherical.points_by_solid_angle(
                start[part], poly, _shrink(poly, offset), u_pick[part], u2[part])
    return end, solid_angle


def _points_on(poly, count, rng, offset):
    """(n, count, 3) float32 random ray ends on clipped polygons (``clip_to_front`` rows).

    Rows the clip left whole are drawn from their first four vertices: half
    the fan triangles of the padded eight.
    """
    k = poly.shape[1] // 2
    whole = (poly[:, k:] == poly[:, k - 1:k]).all(axis=(1, 2))
    points = np.empty((len(poly), count, 3), np.float32)
    for rows, part in ((whole, poly[whole, :k]), (~whole, poly[~whole])):
        points[rows] = geometry.random_points(part, count, rng, _shrink(part, offset),
                                              np.float32)
    return points


def _shrink(poly, offset):
    """(n,) float64: how far ray ends keep off the edges, as a fraction of each polygon.

    See ``shrink_for_area``.
    """
    area, _ = geometry.area_normal(poly)
    return shrink_for_area(area, offset)


def shrink_for_area(area, offset):
    """(n,) float64: ``_shrink`` of polygons of the given areas (m^2).

    At least TOLERANCES.sample_shrink, and at least a few ray offsets: far
    from the origin float32 rounding moves a point by up to the offset, which
    must not carry a ray start across a neighbour's plane (a wall beside a
    floor element 10 km out).
    """
    size = np.sqrt(np.maximum(area, 1e-300))
    return np.clip(np.maximum(TOLERANCES.sample_shrink, 3.0 * offset / size), 0.0, 0.5)
