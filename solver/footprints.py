"""Footprints: where a closed object rests on a face, the outline of the part it covers.

An open box standing on a floor (the museum's pedestals and benches, no
bottom face) covers a part of the floor that no light reaches. A leaf
straddling the footprint spreads its mean radiosity over the dark part too,
and sends that part's share into the box's inside, onto the backs of its
faces: the light next to the box, which its sides and the camera see, is
too low (the museum's visitor: the floor 0.8%, the pedestals 2.7%, the
benches 7.5% low in its image, docs/design.md section 13 item 12). The
contact lines of ``solver.contacts`` let refinement split leaves along the
outline, but it runs off the elements' dyadic grid lines, so some leaf always
straddles it. Cut into the face when the scene is prepared, like the outline
of a face hovering in front of another (``prepare.imprint_hovering``), the
covered part is faces of its own, which receive and send nothing.

A footprint is a ring of three or four contact edges on a base face's plane
(edges of other faces lying in it, those faces in front of it), convex, whose
faces all face away from the ring's inside: the outline of a closed object's
bottom. Objects with more sides to their footprint are left to the contact
lines.
"""
from __future__ import annotations

import numpy as np

from .geometry import area_normal, inward_edges
from .polygons import near_pairs

# the footprints cut: rings of at most this many contact edges (an outline of imprint's
# (f, 4, 3) faces)
_RING = 4


def contact_edges(poly, tol, max_pairs=1 << 18):
    """Edges of faces lying in another face's plane, the face in front of it.

    Parameters
    ----------
    poly : (f, 4, 3) float64, m
        Every face; triangles repeat their last vertex.
    tol : float, m
        A vertex this near a plane lies in it.
    max_pairs : int
        Pairs of faces whose bounding spheres meet, tested at once
        (``polygons.near_pairs``).

    Returns
    -------
    base : (e,) int64
        The face in whose plane each edge lies.
    face : (e,) int64
        The face it is an edge of.
    a, b : (e, 3) float64, m
        Its ends.
    """
    _, normal = area_normal(poly)
    centre = poly.mean(axis=1)
    radius = np.linalg.norm(poly - centre[:, None], axis=2).max(axis=1)
    base, face = near_pairs(centre, radius, centre, radius, tol, max_pairs)
    s = np.einsum("pkj,pj->pk", poly[face] - poly[base, :1], normal[base])
    # not coplanar, and wholly on the base's front side
    keep = ((np.abs(np.einsum("pj,pj->p", normal[face], normal[base])) < 1 - 1e-9)
            & (s >= -tol).all(axis=1) & (base != face))
    base, face, s = base[keep], face[keep], s[keep]
    on = np.abs(s) <= tol
    edge = on & np.roll(on, -1, axis=1)
    a, b = poly[face], np.roll(poly[face], -1, axis=1)
    edge &= np.linalg.norm(b - a, axis=2) > tol
    p, k = np.nonzero(edge)
    return base[p], face[p], a[p, k], b[p, k]


def footprints(poly, tol):
    """The outlines of closed objects resting on faces: (outline, base).

    Parameters
    ----------
    poly : (f, 4, 3) float64, m
        Every face; triangles repeat their last vertex.
    tol : float, m

    Returns
    -------
    outline : (k, 4, 3) float64, m
        Convex rings of 3 or 4 contact edges (a triangle repeats its last
        vertex), in the base's plane, whose faces all face out of the ring.
    base : (k,) int64
        The face each lies on; sorted.
    """
    base, face, a, b = contact_edges(poly, tol)
    if not len(base):
        return np.zeros((0, _RING, 3)), np.zeros(0, np.int64)
    # a node per base and end; ends of one vertex agree to well within tol
    key = np.round(np.concatenate([a, b]) / tol).astype(np.int64)
    nodes, node = np.unique(np.column_stack([np.tile(base, 2), key]), axis=0,
                            return_inverse=True)
    node = node.reshape(2, -1)
    ring, size = _rings(node, len(nodes))
    keep = (size >= 3) & (size <= _RING)
    _, normal = area_normal(poly)
    outline, ok, owner = [], [], []
    for n in (3, 4):
        which = np.flatnonzero(keep & (size == n))
        if not len(which):
            continue
        mine = np.flatnonzero(np.isin(ring, which))
        e = mine[np.argsort(ring[mine], kind="stable")].reshape(-1, n)    # (r, n) edges
        # each node is the end of two of its ring's edges: one of each pair of ends
        ends = np.concatenate([a[e], b[e]], axis=1)
        by_node = np.argsort(np.concatenate([node[0][e], node[1][e]], axis=1), axis=1)
        corner = np.take_along_axis(ends, by_node[:, ::2, None], axis=1)   # (r, n, 3)
        base_r = base[e[:, 0]]
        centre = corner.mean(axis=1)
        out = np.einsum("rnj,rnj->rn", normal[face[e]],
                        0.5 * (a[e] + b[e]) - centre[:, None]) > 0
        # the corners by angle about the centre, counter-clockwise about the base's normal
        u = corner - centre[:, None]
        e1 = u[:, 0] / np.linalg.norm(u[:, 0], axis=1)[:, None]
        e2 = np.cross(normal[base_r], e1)
        angle = np.arctan2(np.einsum("rnj,rj->rn", u, e2), np.einsum("rnj,rj->rn", u, e1))
        ordered = np.take_along_axis(corner, np.argsort(angle, axis=1)[..., None], axis=1)
        outline.append(np.concatenate([ordered, ordered[:, -1:].repeat(_RING - n, axis=1)],
                                      axis=1))
        ok.append(out.all(axis=1) & _convex_ring(ordered, normal[base_r], tol)
                  & _sides_match(ordered, a[e], b[e], tol))
        owner.append(base_r)
    if not outline:
        return np.zeros((0, _RING, 3)), np.zeros(0, np.int64)
    outline, ok, owner = (np.concatenate(x) for x in (outline, ok, owner))
    order = np.argsort(owner[ok], kind="stable")
    return outline[ok][order], owner[ok][order]


def _rings(node, n_nodes):
    """Connected components of the contact edges (2, e) over their end nodes that are
    simple cycles: (e,) int64 component of each edge, and (c,) int64 edges per component,
    0 for a component that is not a cycle (a node of another degree than 2)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = node.shape[1]
    graph = coo_matrix((np.ones(e), (node[0], node[1])), shape=(n_nodes, n_nodes))
    count, label = connected_components(graph, directed=False)
    degree = np.bincount(node.ravel(), minlength=n_nodes)
    ring = label[node[0]]
    edges = np.bincount(ring, minlength=count)
    cycle = (np.bincount(label, minlength=count) == edges) & (
        np.bincount(label, degree == 2, minlength=count) == np.bincount(label, minlength=count))
    return ring, np.where(cycle, edges, 0)


def _convex_ring(ring, normal, tol):
    """(r,) bool: rings (r, n, 3), ordered about ``normal`` (r, 3), that are convex."""
    inward, real = inward_edges(ring, normal)
    d = np.einsum("rqkj,rkj->rqk", ring[:, :, None] - ring[:, None], inward)
    return ((d >= -tol) | ~real[:, None]).all(axis=(1, 2))


def _sides_match(ordered, a, b, tol):
    """(r,) bool: every side of each ordered ring (r, n, 3) is one of its contact edges
    (a, b) (r, n, 3): the angular order walks the cycle."""
    p, q = ordered, np.roll(ordered, -1, axis=1)

    def same(x, y):
        return np.linalg.norm(x[:, :, None] - y[:, None], axis=3) <= tol
    match = (same(p, a) & same(q, b)) | (same(p, b) & same(q, a))
    return match.any(axis=2).all(axis=1)
