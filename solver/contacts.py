"""Contact lines: where another face touches or cuts through a face's interior.

Where an object rests on a floor or cuts through it, the floor's radiosity
jumps along the line of contact: on one side the floor is lit, on the other it
lies inside the object (or, for a thin panel, sees the panel's other side). The
jump is a discontinuity of the radiosity itself (D0, Heckbert 1992; Lischinski
et al. 1992), and it is known from the geometry alone, before any ray is cast:
it lies on the segments in which the other faces meet the face's plane.
``contact_segments`` finds them once per scene; ``crossed`` tells which
elements such a segment passes through, for ``refinement.receiver_error``.

Segments along an element's edge do not count (a wall meeting the floor along
the floor's boundary, a box's side meeting the floor along the side's bottom
edge): no element straddles them.

A face hovering just in front of another (a picture 1 cm off a wall) touches
nothing; the outline it casts there is cut into the face when the scene is
prepared (``prepare.imprint_hovering``), so it runs along root edges and needs
no contact line.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import inward_edges
from .hierarchy import ranks
from .polygons import near_pairs


@dataclass(frozen=True)
class ContactSegments:
    """Segments in which occluder triangles meet root faces, sorted by root.

    Attributes
    ----------
    root : (s,) int64
        The root element the segment lies on (in its plane, through its interior).
    a, b : (s, 3) float64, m
        Its ends.
    tol : float, m
        Distance within which a point lies on a plane or a line.
    """

    root: np.ndarray
    a: np.ndarray
    b: np.ndarray
    tol: float

    def __len__(self):
        return len(self.root)

    @classmethod
    def empty(cls, tol=0.0):
        z = np.zeros((0, 3))
        return cls(np.zeros(0, np.int64), z, z.copy(), tol)


def contact_segments(h, triangles, tol, twin=None, max_pairs=1 << 18):
    """Where the occluder triangles meet the roots' planes inside the roots.

    Parameters
    ----------
    h : Hierarchy
    triangles : (t, 3, 3) float64, m
        The scene's occluders (``SceneTriangles.triangles``).
    tol : float, m
        A vertex this close to a plane lies on it (an object resting on a
        floor touches it within rounding).
    twin : (r,) int64, optional
        The root on the other side of each root's face, -1 for none
        (``SceneTriangles.twins``): the two sides of a face share its
        segments, found once.
    max_pairs : int
        (root, triangle) pairs tested per chunk (bounds the temporaries,
        about 100 bytes per pair); only pairs whose bounding spheres meet.

    Returns
    -------
    ContactSegments
    """
    roots = h.roots
    roots = roots[~h.is_cluster[roots]]
    if twin is not None:
        roots = roots[(twin[roots] < 0) | (roots < twin[roots])]
    parts = [ContactSegments.empty(tol)]
    ri_all, ti_all = _near_pairs(h, roots, triangles, tol, max_pairs)
    for lo in range(0, len(ri_all), max_pairs):
        r, ti = ri_all[lo:lo + max_pairs], ti_all[lo:lo + max_pairs]
        # the pairs whose triangle reaches both sides of the root's plane, or
        # touches it with an edge
        s = np.einsum("pkj,pj->pk", triangles[ti], h.normal[r]) - np.einsum(
            "pj,pj->p", h.normal[r], h.vertices[r, 0])[:, None]
        on = np.abs(s) <= tol
        above, below = (s > tol).any(axis=1), (s < -tol).any(axis=1)
        meets = (above & below) | ((above | below) & (on.sum(axis=1) == 2))
        r, ti, s, on = r[meets], ti[meets], s[meets], on[meets]
        if not len(r):
            continue
        a, b = _plane_cut(triangles[ti], s, on)
        keep = crosses_interior(h.vertices[r], h.normal[r], a, b, tol)
        parts.append(ContactSegments(r[keep], a[keep], b[keep], tol))
    root, a, b = (np.concatenate([getattr(p, f) for p in parts]) for f in ("root", "a", "b"))
    if twin is not None:
        other = np.flatnonzero(twin[root] >= 0)
        root, a, b = (np.concatenate([root, twin[root[other]]]),
                      *(np.concatenate([x, x[other]]) for x in (a, b)))
    segments = ContactSegments(root, a, b, tol)
    order = np.argsort(segments.root, kind="stable")
    return ContactSegments(segments.root[order], segments.a[order], segments.b[order], tol)


def _near_pairs(h, roots, triangles, tol, max_pairs):
    """(root, triangle) pairs whose bounding spheres meet: (p,) int64 twice."""
    centre = triangles.mean(axis=1)
    t_radius = np.linalg.norm(triangles - centre[:, None], axis=2).max(axis=1)
    r_radius = np.linalg.norm(h.vertices[roots] - h.centroid[roots][:, None], axis=2).max(axis=1)
    ri, ti = near_pairs(h.centroid[roots], r_radius, centre, t_radius, tol, max_pairs)
    return roots[ri], ti


def _plane_cut(tri, s, on):
    """The segment in which triangles meet a plane, from their vertices' heights.

    Parameters
    ----------
    tri : (p, 3, 3) float64, m
    s : (p, 3) float64, m
        Signed height of each vertex above the plane.
    on : (p, 3) bool
        Vertices that lie on the plane.

    Returns
    -------
    a, b : (p, 3) float64, m
        The two ends: the vertices on the plane and the points where edges
        cross it, taken as the extremes along the line they lie on.
    """
    nxt = np.roll(np.arange(3), -1)
    sa, sb = s, s[:, nxt]
    crossing = ~on & ~on[:, nxt] & (sa * sb < 0)
    t = np.where(crossing, sa / np.where(crossing, sa - sb, 1.0), 0.0)
    edge_points = tri + t[..., None] * (tri[:, nxt] - tri)
    points = np.concatenate([tri, edge_points], axis=1)          # (p, 6, 3)
    valid = np.concatenate([on, crossing], axis=1)
    # the extremes along the points' spread (they are collinear)
    first = np.argmax(valid, axis=1)
    anchor = points[np.arange(len(points)), first]
    spread = np.where(valid[..., None], points - anchor[:, None], 0.0)
    direction = spread[np.arange(len(points)), np.argmax(np.linalg.norm(spread, axis=2), axis=1)]
    u = np.einsum("pkj,pj->pk", points - anchor[:, None], direction)
    lo = np.argmin(np.where(valid, u, np.inf), axis=1)
    hi = np.argmax(np.where(valid, u, -np.inf), axis=1)
    rows = np.arange(len(points))
    return points[rows, lo], points[rows, hi]


def crosses_interior(poly, normal, a, b, tol):
    """Whether segments pass through the interior of coplanar convex polygons.

    Parameters
    ----------
    poly : (p, 4, 3) float64, m
        Triangles repeat their last vertex (a zero-length edge, ignored).
    normal : (p, 3) float64
    a, b : (p, 3) float64, m
        Segment ends, in the polygon's plane.
    tol : float, m
        The part inside must keep this far from every edge, and be this long.

    Returns
    -------
    (p,) bool
    """
    inward, real = inward_edges(poly, normal)
    # Cyrus-Beck: the parameter interval of a + u (b - a) inside every edge's half plane
    h0 = np.einsum("pkj,pkj->pk", a[:, None] - poly, inward) - tol
    dh = np.einsum("pj,pkj->pk", b - a, inward)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = -h0 / dh
    enter = np.where(real & (dh > 0), u, -np.inf).max(axis=1)
    leave = np.where(real & (dh < 0), u, np.inf).min(axis=1)
    outside = (real & (dh == 0) & (h0 < 0)).any(axis=1)
    lo, hi = np.maximum(enter, 0.0), np.minimum(leave, 1.0)
    length = np.linalg.norm(b - a, axis=1)
    return ~outside & ((hi - lo) * length > tol)


def crossed(h, ids, segments, max_pairs=1 << 20):
    """Which elements a contact segment passes through.

    Parameters
    ----------
    h : Hierarchy
    ids : (k,) int64
    segments : ContactSegments
    max_pairs : int
        (element, segment) pairs tested at once (bounds the temporaries).

    Returns
    -------
    (k,) bool
        False for clusters.
    """
    out = np.zeros(len(ids), bool)
    if not len(segments) or not len(ids):
        return out
    face = ~h.is_cluster[ids]
    root = np.where(face, h.root[ids], -1)
    start = np.searchsorted(segments.root, root, side="left")
    count = np.where(face, np.searchsorted(segments.root, root, side="right") - start, 0)
    owner = np.repeat(np.arange(len(ids)), count)
    seg = np.repeat(start, count) + ranks(count)
    for lo in range(0, len(owner), max_pairs):
        o, k = owner[lo:lo + max_pairs], seg[lo:lo + max_pairs]
        e = ids[o]
        hit = crosses_interior(h.vertices[e], h.normal[e], segments.a[k], segments.b[k],
                               segments.tol)
        out[o[hit]] = True
    return out


def extend_crossed(h, known, segments):
    """``crossed`` for every element, given it for the first ``len(known)``.

    A child lies inside its parent, so only the children of crossed elements
    are tested: the work follows the contact lines, not the scene.

    Parameters
    ----------
    h : Hierarchy
        Grown since ``known`` was computed.
    known : (m,) bool
    segments : ContactSegments

    Returns
    -------
    (n,) bool
    """
    out = np.zeros(len(h), bool)
    out[:len(known)] = known
    new = np.arange(len(known), len(h))
    candidates = new[out[np.maximum(h.parent[new], 0)] & (h.parent[new] >= 0)]
    out[candidates] = crossed(h, candidates, segments)
    return out
