"""Ray ends drawn on planar polygons in proportion to the solid angle they subtend.

A point's view of a source polygon is a spherical polygon; fanned from the
polygon's first vertex it is a set of spherical triangles. Their solid angles
come from Van Oosterom and Strackee (1983, IEEE Trans. Biomed. Eng. 30), and a
direction uniform in one of them from Arvo (1995, "Stratified sampling of
spherical triangles", SIGGRAPH), which maps the unit square onto the triangle
with no rejection and so keeps a stratification of the square. The ray end is
where that direction meets the source plane, found from its barycentric
coordinates, so that it lies inside its fan triangle (shrunk off the edges as
``geometry.random_points`` does) whatever the rounding.

Vectors are held component first, ``(3, ...)`` float64: numpy's ``cross`` and
``einsum`` on a trailing axis of 3 cost several times more than the three
products on contiguous components.
"""
from __future__ import annotations

import numpy as np

from .config import TOLERANCES
from .geometry import cosine_directions, cross


def _dot(a, b):
    """(...) float64: a . b of component-first vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    """(3, ...) float64: a x b of component-first vectors."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _norm(v):
    """(...) float64: |v| of component-first vectors."""
    return np.sqrt(_dot(v, v))


def _unit(v):
    """(3, ...) float64: v / |v|, and zero where |v| is zero."""
    norm = _norm(v)
    return v / np.where(norm > 0, norm, 1.0)


def _solid_angle(a, b, c, la, lb, lc):
    """Van Oosterom-Strackee solid angle (sr) of (a, b, c) at the origin, given the lengths.

    tan(Omega / 2) = |a . (b x c)| / (|a||b||c| + (a.b)|c| + (a.c)|b| + (b.c)|a|);
    with atan2 it is accurate for tiny and for nearly hemispherical triangles
    (the denominator is then negative). A repeated vertex gives 0.
    """
    num = np.abs(_dot(a, _cross(b, c)))
    den = la * lb * lc + _dot(a, b) * lc + _dot(a, c) * lb + _dot(b, c) * la
    return np.where(num > 0, 2.0 * np.arctan2(num, den), 0.0)


def triangle_solid_angle(a, b, c):
    """Solid angle subtended by triangles at the origin (Van Oosterom and Strackee 1983).

    Parameters
    ----------
    a, b, c : (..., 3) float64, m
        Vertices relative to the viewpoint.

    Returns
    -------
    (...,) float64, sr
        In [0, 2 pi); 0 for a degenerate triangle (a repeated vertex).
    """
    a, b, c = (np.moveaxis(np.asarray(v, np.float64), -1, 0) for v in (a, b, c))
    return _solid_angle(a, b, c, *(_norm(v) for v in (a, b, c)))


def _arvo(A, B, C, area, u1, u2):
    """Directions uniform in solid angle over spherical triangles (Arvo 1995).

    A, B, C are the unit vertices (3, ...); ``area`` their solid angle from
    Van Oosterom-Strackee (Arvo's alpha + beta + gamma - pi loses its digits
    on small triangles); u1 picks the sub-triangle A B C' of area u1 * area,
    u2 the point on the arc B-C' (uniform in the cosine of its arc from B).
    Returns unit directions (3, ...).
    """
    cos_b, cos_c = _dot(A, C), _dot(A, B)
    # the angle at A between the arcs A-B and A-C (spherical law of cosines)
    sin_b, sin_c = _norm(_cross(A, C)), _norm(_cross(A, B))
    cos_alpha = np.clip((_dot(B, C) - cos_b * cos_c) / np.maximum(sin_b * sin_c, 1e-300),
                        -1.0, 1.0)
    sin_alpha = np.sqrt(1.0 - cos_alpha * cos_alpha)
    phi = u1 * area - np.arccos(cos_alpha)
    s, t = np.sin(phi), np.cos(phi)
    u, v = t - cos_alpha, s + sin_alpha * cos_c
    den = (v * s + u * t) * sin_alpha
    q = np.clip(((v * t - u * s) * cos_alpha - v) / np.where(den != 0, den, 1.0), -1.0, 1.0)
    C2 = q * A + np.sqrt(1.0 - q * q) * _unit(C - cos_b * A)
    z = 1.0 - u2 * (1.0 - _dot(C2, B))
    return z * B + np.sqrt(np.maximum(1.0 - z * z, 0.0)) * _unit(C2 - _dot(C2, B) * B)


def points_by_solid_angle(start, poly, shrink, u_pick, u2):
    """Ray ends on polygons, uniform in the solid angle they subtend at each start.

    u_pick sweeps the whole spherical polygon, fan triangle (v0, v_t, v_t+1)
    after fan triangle, by solid angle: it picks a ray's triangle with its
    share, and what is left of it is Arvo's u1 inside that triangle. The map
    from the unit square is continuous inside each triangle, so stratified
    (u_pick, u2) give stratified directions (``stratified``). A start that
    sees less than TOLERANCES.min_solid_angle of its polygon (in, or next
    to, the source's plane, where the kernel vanishes) draws its end
    uniformly in area instead.

    Parameters
    ----------
    start : (n, r, 3) float32 or float64, m
        Ray starts, r per polygon, in front of it.
    poly : (n, k, 3) float64, m
        Front-facing convex polygons (``clip_to_front`` rows, k >= 3;
        repeated vertices allowed).
    shrink : (n,) float64
        Fraction by which each fan triangle is shrunk about its centroid
        (``sampling.shrink_for_area``): ends keep off the shared edges.
    u_pick, u2 : (n, r) float64
        Uniform in [0, 1).

    Returns
    -------
    end : (n, r, 3) float32, m
    solid_angle : (n, r) float64, sr
        Of the whole polygon at each start; 0 where the end was drawn by area.
    """
    n, r = u_pick.shape
    S = np.moveaxis(start.astype(np.float64), -1, 0)                    # (3, n, r)
    rel = np.moveaxis(poly, -1, 0)[:, :, None, :] - S[..., None]        # (3, n, r, k)
    rel = np.ascontiguousarray(np.moveaxis(rel, -1, 0))                 # (k, 3, n, r)
    length = _norm(rel.transpose(1, 0, 2, 3))                           # (k, n, r)
    fans = np.arange(1, poly.shape[1] - 1)
    omega = np.stack([_solid_angle(rel[0], rel[f], rel[f + 1], length[0], length[f],
                                   length[f + 1]) for f in fans])        # (k - 2, n, r)
    total = omega.sum(axis=0)
    ok = total > TOLERANCES.min_solid_angle
    # by solid angle where the start sees the polygon, else by the fans' areas
    edges = poly - poly[:, :1]
    fan_area = np.linalg.norm(cross(edges[:, fans], edges[:, fans + 1]), axis=-1)
    t, u1 = _pick(np.where(ok, omega, fan_area.T[:, :, None]), u_pick)

    def vertex(j):
        """Vector to and distance of vertex 0, t + 1 or t + 2 of each ray's fan triangle."""
        index = np.zeros_like(t) if j == 0 else t + j
        return (np.take_along_axis(rel, np.broadcast_to(index, (1, 3, n, r)), axis=0)[0],
                np.take_along_axis(length, index[None], axis=0)[0])
    (a, la), (b, lb), (c, lc) = vertex(0), vertex(1), vertex(2)
    area = np.take_along_axis(omega, t[None], axis=0)[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        P = _arvo(a / la, b / lb, c / lc, area, u1, u2)
        lam = _barycentric(P, a, b, c)
    lam = np.where(ok, lam, _uniform_barycentric(u1, u2))
    s = np.asarray(shrink, np.float64).reshape(1, -1, 1)
    lam = (1.0 - s) * lam + s / 3.0
    rows = np.arange(n)[:, None]
    v0, va, vb = poly[:, :1], poly[rows, t + 1], poly[rows, t + 2]      # (n, r, 3)
    end = v0 + lam[1][..., None] * (va - v0) + lam[2][..., None] * (vb - v0)
    return end.astype(np.float32), np.where(ok, total, 0.0)


def _pick(weight, u):
    """Fan triangle of each ray by its share of ``weight``, and what is left of u in it.

    Parameters
    ----------
    weight : (f, n, r) or (f, n, 1) float64
        Non-negative mass of each fan triangle.
    u : (n, r) float64
        Uniform in [0, 1).

    Returns
    -------
    t : (n, r) int64
        Fan index (the triangle of vertices 0, t + 1, t + 2).
    u1 : (n, r) float64
        u rescaled to [0, 1] inside the triangle picked.
    """
    cumulative = np.cumsum(np.broadcast_to(weight, (len(weight),) + u.shape), axis=0)
    target = u * cumulative[-1]
    t = np.minimum((target[None] >= cumulative).sum(axis=0), len(weight) - 1)
    upper = np.take_along_axis(cumulative, t[None], axis=0)[0]
    mass = np.take_along_axis(np.broadcast_to(weight, cumulative.shape), t[None], axis=0)[0]
    u1 = np.clip(1.0 - (upper - target) / np.where(mass > 0, mass, 1.0), 0.0, 1.0)
    return t, u1


def _barycentric(P, a, b, c):
    """Where rays from the origin along P meet the triangles (a, b, c): (3, ...) float64.

    The hit t P = l_a a + l_b b + l_c c has, by Cramer's rule, l_a in
    proportion to P . (b x c) and so on; normalising their sum removes t.
    They are clamped to the closed triangle, so that a direction rounded
    just outside lands on its edge (then moved inside by the shrink), and
    are the centroid's on a degenerate triangle.
    """
    lam = np.stack([_dot(P, _cross(b, c)), _dot(P, _cross(c, a)), _dot(P, _cross(a, b))])
    lam = np.maximum(lam * np.sign(lam.sum(axis=0)), 0.0)
    total = lam.sum(axis=0)
    return np.where(total > 0, lam / np.where(total > 0, total, 1.0), 1.0 / 3.0)


def _uniform_barycentric(u1, u2):
    """(3, ...) float64: barycentric coordinates uniform in area, from two uniforms."""
    root = np.sqrt(u1)
    return np.stack([1.0 - root, root * (1.0 - u2), root * u2])


def stratified_cosine(normal, rays, rng):
    """Cosine-distributed directions about each normal, jittered over a grid of its rays.

    The unit square's ``stratified`` grid (one cell a normal) mapped by
    ``geometry.cosine_directions``: a mean over the rays (a hemisphere's
    covered share, a gathered irradiance) has less noise than with
    independent rays.

    Parameters
    ----------
    normal : (n, 3) float64
        Unit normals.
    rays : int
        Directions per normal.
    rng : numpy.random.Generator

    Returns
    -------
    (n rays, 3) float64
        Normal i's directions at rows [i rays, (i + 1) rays).
    """
    u = np.stack(stratified(len(normal), 1, rays, rng)).reshape(2, -1)
    return cosine_directions(rng, normal, u, rays)


def stratified(n, m, k, rng):
    """Jittered (u_pick, u2) for k rays from each of m cells of n links.

    Each cell's k rays form a jittered a x b grid over the unit square
    (a b = k, a the largest divisor of k up to sqrt(k)), u_pick along the
    finer side; and the m cells' u_pick strata interleave (stratum j of a
    cell is the (j m + c')-th of the link's b m, c' a random order of the
    cells), so that the link's rays are stratified too. Each cell's
    visible fraction is a ratio over its own rays; the link's F, a sum
    over the cells, gains from the finer strata.

    Parameters
    ----------
    n, m, k : int
    rng : numpy.random.Generator

    Returns
    -------
    u_pick, u2 : (n, m * k) float64
        In [0, 1); cell c's rays at [c k, (c + 1) k).
    """
    a = max(d for d in range(1, int(np.sqrt(k)) + 1) if k % d == 0)
    b = k // a
    order = rng.permuted(np.broadcast_to(np.arange(m), (n, b, m)), axis=-1)    # (n, b, m)
    fine = (np.arange(b)[None, :, None] * m + order).transpose(0, 2, 1)       # (n, m, b)
    u_pick = (fine[:, :, None, :] + rng.random((n, m, a, b))) / (b * m)
    u2 = (np.arange(a)[None, None, :, None] + rng.random((n, m, a, b))) / a
    return u_pick.reshape(n, m * k), u2.reshape(n, m * k)
