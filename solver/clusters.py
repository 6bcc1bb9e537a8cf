"""Clusters of roots above the input faces, and the initial links between them.

Linking every pair of input faces is O(n^2): 195 million pairs for the 13,948
face office. Following Smits, Arvo and Greenberg (1994) and Sillion (1995),
the roots are grouped into a bounding-volume tree; the solve starts from the
top cluster's interaction with itself, which is split until every pair with
a cluster at one end is well separated. Refinement then goes on down through
clusters to faces and sub-faces with the same error machinery.

A cluster has no normal: its links are Monte Carlo estimates over points
drawn on the surfaces inside it (``links.evaluate``), and it hands out what
it receives, and sends what its faces emit, in proportion to how much each
face faces the other end (``orientation_weights``; Smits, Arvo and Greenberg
1994), rather than as Sillion's isotropic cluster. The link error bounds
what remains of the approximation.
"""
from __future__ import annotations

import numpy as np

from . import geometry
from .errors import BudgetError
from .hierarchy import Hierarchy, SceneTriangles, ranks


def cluster_roots(h, triangles, leaf_size, group=None):
    """Put the roots in tree order and append the clusters above them.

    Roots are split at the median of their centroids along the longest axis
    of their box, level by level, until at most ``leaf_size`` are left in a
    cluster; every cluster's roots are then consecutive rows.

    Each ``group`` of roots gets a tree of its own. The solver puts the
    emitters in one: a cluster link has one visibility for all its point
    pairs, so in a cluster that mixed a lamp with the fixture and ceiling
    around it, the rays blocked on their way to the dark faces would dim the
    lamp's light too (graz: direct light 32% low against a path-traced
    reference). Among emitters of one emission the visibility is the
    emission-weighted one.

    Parameters
    ----------
    h : Hierarchy
        Roots only.
    triangles : SceneTriangles
    leaf_size : int
    group : (r,) int64, optional
        Group of each root; one tree when None.

    Returns
    -------
    h : Hierarchy
        The roots (reordered, group by group) followed by the clusters, the
        top cluster of each group first.
    triangles : SceneTriangles
        With ``front`` and ``back`` renumbered to the reordered roots.
    """
    group = np.zeros(len(h), np.int64) if group is None else np.asarray(group)
    order, nodes = _tree(h.centroid, leaf_size, group)
    roots = Hierarchy.from_roots(h.vertices[order], h.is_tri[order], h.surface[order])
    new = np.empty(len(order), np.int64)
    new[order] = np.arange(len(order))
    triangles = SceneTriangles(triangles.triangles, new[triangles.front],
                               np.where(triangles.back >= 0, new[np.maximum(triangles.back, 0)],
                                        -1))
    return _append_clusters(roots, *nodes), triangles


def _tree(centroid, leaf_size, group):
    """Median splits of the roots, one level per step, a tree per group.

    Returns
    -------
    order : (r,) int64
        Roots in tree order, group by group.
    nodes : tuple of (c,) int64 arrays
        ``lo``, ``hi`` (range of ``order`` each cluster holds), ``parent``
        (cluster index, -1 for a top) and ``split`` (bool: has two
        cluster children, else its roots are its children), in breadth-first
        order (the tops first) with the two children of a cluster consecutive.
    """
    order = np.argsort(group, kind="stable")
    _, counts = np.unique(group, return_counts=True)
    hi = np.cumsum(counts)
    lo, parent = hi - counts, np.full(len(counts), -1)
    levels, first = [], 0
    while len(lo):
        split = hi - lo > leaf_size
        levels.append((lo, hi, parent, split))
        a, b = lo[split], hi[split]
        if len(a):
            order = _sort_ranges(order, centroid, a, b)
        mid = (a + b) // 2
        parent = np.repeat(first + np.flatnonzero(split), 2)
        lo, hi = np.stack([a, mid], axis=1).ravel(), np.stack([mid, b], axis=1).ravel()
        first += len(split)
    return order, tuple(np.concatenate(k) for k in zip(*levels))


def _sort_ranges(order, centroid, lo, hi):
    """``order`` with each range [lo, hi) sorted along its longest axis of centroids."""
    size = hi - lo
    seg = np.repeat(np.arange(len(lo)), size)
    pos = np.repeat(lo, size) + ranks(size)
    pts = centroid[order[pos]]
    starts = np.cumsum(size) - size
    extent = np.maximum.reduceat(pts, starts) - np.minimum.reduceat(pts, starts)
    key = pts[np.arange(len(pos)), extent.argmax(axis=1)[seg]]
    order = order.copy()
    order[pos] = order[pos[np.lexsort((key, seg))]]
    return order


def _append_clusters(h, lo, hi, parent, split):
    """The hierarchy of roots ``h`` with the clusters of ``_tree`` appended as rows."""
    r, c = len(h), len(lo)
    ids = r + np.arange(c)
    # the two children of a split cluster are consecutive rows of the next level
    child_rank = np.cumsum(split) - 1
    first_child = np.where(split, r + (parent < 0).sum() + 2 * child_rank, lo)
    n_children = np.where(split, 2, hi - lo)
    root_parent = np.repeat(ids[~split], (hi - lo)[~split])[np.argsort(
        np.repeat(lo[~split], (hi - lo)[~split]), kind="stable")]
    vmin = np.minimum.reduceat(np.vstack([h.vertices.min(axis=1), [[0.0] * 3]]),
                               np.stack([lo, hi], 1).ravel())[::2]
    vmax = np.maximum.reduceat(np.vstack([h.vertices.max(axis=1), [[0.0] * 3]]),
                               np.stack([lo, hi], 1).ravel())[::2]
    cumulative = np.concatenate([[0.0], np.cumsum(h.area)])
    centre = 0.5 * (vmin + vmax)
    minus = np.full(c, -1, np.int64)

    def grow(name, extra):
        return np.concatenate([getattr(h, name), extra])
    return Hierarchy(grow("vertices", np.repeat(centre[:, None], 4, axis=1)),
                     grow("is_tri", np.zeros(c, bool)),
                     np.concatenate([root_parent, np.where(parent >= 0, r + parent, -1)]),
                     grow("first_child", first_child), grow("n_children", n_children),
                     grow("level", minus), grow("surface", minus), grow("root", minus),
                     grow("area", cumulative[hi] - cumulative[lo]),
                     grow("normal", np.zeros((c, 3))), grow("centroid", centre),
                     grow("radius", 0.5 * np.linalg.norm(vmax - vmin, axis=1)),
                     grow("span", np.stack([lo, hi], axis=1)))


def initial_pairs(h, separation, small, max_pairs=None):
    """Receiver and source of the initial links, from the top clusters down.

    The top clusters' interactions with themselves and with each other come
    first. A cluster's interaction with itself becomes those of every pair of its
    children (each child with itself too), unless the cluster is small; a
    pair with a cluster at one end is kept when it is well separated or both
    its cluster ends are small, else its larger cluster is split; two faces are
    always kept (``links.evaluate`` integrates them exactly). Well separated:
    for two clusters, centroids farther apart than ``separation`` times the
    sum of their radii; for a face and a cluster, the cluster's centroid
    farther than ``separation`` times its radius from the face (a cluster
    resting on a floor is split down to faces). Small: a radius of at most
    ``small``; the keys of a keyboard exchange too little light to be linked
    one by one before refinement asks for it.

    Parameters
    ----------
    h : Hierarchy
        With clusters (``cluster_roots``).
    separation : float
    small : float, m
    max_pairs : int, optional
        Most links (kept and still to split) the pairs may come to.

    Returns
    -------
    receiver, source : (L,) int64
        Every kept pair in both directions, and each kept self-interaction once.

    Raises
    ------
    BudgetError
        As soon as the pairs would come to more than ``max_pairs``: faces
        packed closer than their clusters can separate (a stack of copies of
        one face) split down to all their pairs.
    """
    tops = np.flatnonzero((h.parent < 0) & h.is_cluster)
    a, b = np.triu_indices(len(tops))
    a, b = tops[a], tops[b]
    keep, own, kept = [], [], 0
    while len(a):
        same, ca, cb = a == b, h.is_cluster[a], h.is_cluster[b]
        tiny = ((h.radius[a] <= small) | ~ca) & ((h.radius[b] <= small) | ~cb)
        far = _separated(h, a, b, separation) | ((ca | cb) & tiny)
        keep.append(np.stack([a, b])[:, ~same & (far | ~(ca | cb))])
        own.append(a[same & ca & tiny])
        inward = ~same & ~far & (ca | cb)
        split_a = np.where(ca & cb, h.radius[a] >= h.radius[b], ca)[inward]
        x, y = a[inward], b[inward]
        big, other = np.where(split_a, x, y), np.where(split_a, y, x)
        kids, owner = h.children(big)
        kept += 2 * keep[-1].shape[1] + len(own[-1])
        pending = _child_pair_count(h, a[same & ca & ~tiny]) + len(kids)
        if max_pairs is not None and kept + 2 * pending > max_pairs:
            raise BudgetError(f"the initial cluster links come to more than {max_pairs} "
                              "(faces closer together than their clusters can separate): "
                              "raise --max-links or --memory-budget, or remove the "
                              "overlapping faces")
        a, b = np.concatenate([_child_pairs(h, a[same & ca & ~tiny]),
                               np.stack([kids, other[owner]])], axis=1)
    pairs, own = np.concatenate(keep, axis=1), np.concatenate(own)
    return (np.concatenate([pairs[0], pairs[1], own]),
            np.concatenate([pairs[1], pairs[0], own]))


def split_self_links(h, clusters):
    """The links that replace the self-interactions of ``clusters``: (2, p) int64.

    Every ordered pair of distinct children, and each child cluster with
    itself (a face does not light itself).
    """
    i, j = _child_pairs(h, clusters)
    off = i != j
    diagonal = (i == j) & h.is_cluster[i]
    return np.stack([np.concatenate([i[off], j[off], i[diagonal]]),
                     np.concatenate([j[off], i[off], i[diagonal]])])


def _separated(h, a, b, separation):
    """(L,) bool: the well-separation test of ``initial_pairs`` (False for two faces)."""
    ca, cb = h.is_cluster[a], h.is_cluster[b]
    both = ca & cb
    gap = np.linalg.norm(h.centroid[a] - h.centroid[b], axis=1)
    one = ca ^ cb
    cluster, face = np.where(ca, a, b)[one], np.where(ca, b, a)[one]
    gap[one] = geometry.distance_to_polygon(h.centroid[cluster], h.vertices[face])
    reach = np.where(both, h.radius[a] + h.radius[b], np.where(ca, h.radius[a], h.radius[b]))
    return (ca | cb) & (gap > separation * reach)


def _child_pair_count(h, clusters):
    """The number of pairs ``_child_pairs`` makes: n (n + 1) / 2 per cluster of n children."""
    n = h.n_children[clusters].astype(np.float64)
    return int((n * (n + 1) / 2).sum())


def _child_pairs(h, clusters):
    """(2, p) int64: each pair i <= j of children of each cluster (the self-interaction)."""
    kids, owner = h.children(clusters)
    n = h.n_children[clusters][owner]
    position = np.arange(len(kids)) - np.searchsorted(owner, owner)
    count = n - position
    i = np.repeat(np.arange(len(kids)), count)
    j = i + ranks(count)
    return np.stack([kids[i], kids[j]])


def orientation_weights(h, ends, toward, reach):
    """How much each root of a link end faces the other end.

    Parameters
    ----------
    h : Hierarchy
    ends : (L,) int64
        One end of each link: a cluster, or a face element.
    toward : (L, 3) float64, m
        The other end's centroid.
    reach : (L,) float64, m
        The other end's radius.

    Returns
    -------
    q : (k,) int64
        The roots of each cluster end (the element itself for a face end),
        link by link.
    l : (k,) int64
        The link of each entry.
    w : (k,) float64
        w_q = c_q A / sum(A_q c_q) over the end, c_q = cos_q / r_q^2 (see
        ``transport.ClusterTransfer``; the other end is a sphere of radius
        ``reach``: cos_q = (height + reach) / (r_q + reach) clipped to [0, 1],
        r_q at least ``reach``); 1 for a face end; uniform where no
        root faces the other end. Its area-weighted mean over an end is 1.
    """
    lo, hi = np.where(h.is_cluster[ends][:, None], h.span[ends], np.stack([ends, ends + 1], 1)).T
    count = hi - lo
    l = np.repeat(np.arange(len(ends)), count)
    q = np.repeat(lo, count) + ranks(count)
    d = toward[l] - h.centroid[q]
    # cos / r^2 from each root's centroid: the point factor, with the other end a
    # sphere rather than a point (r at least its radius; a root whose plane cuts
    # the sphere still sees part of it: the cosine of the nearest of its points)
    r, height, rad = (np.sqrt(np.einsum("kj,kj->k", d, d)),
                      np.einsum("kj,kj->k", d, h.normal[q]), reach[l])
    c = np.clip((height + rad) / np.maximum(r + rad, 1e-300), 0.0, 1.0) / np.maximum(
        np.maximum(r, rad) ** 2, 1e-300)
    c[~h.is_cluster[ends][l]] = 1.0
    projected = np.bincount(l, h.area[q] * c, minlength=len(ends))
    uniform = projected <= 0
    # scaled per link, then per entry: one division per link, not per root
    w = c * np.where(uniform, 0.0, h.area[ends] / np.where(uniform, 1.0, projected))[l]
    w[uniform[l]] = 1.0
    return q, l, w
