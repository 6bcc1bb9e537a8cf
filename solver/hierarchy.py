"""The element hierarchy: rows of parallel arrays, roots first, children in blocks of four.

Each input face is a root. A split appends the four children of every element
split in that pass as one block, so refinement is array code. Above the roots
may sit clusters (``solver.clusters``): rows with ``surface`` -1 whose
``n_children`` children (clusters or roots) are consecutive rows.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from . import geometry


@dataclass
class Hierarchy:
    """All elements ever created; the leaves carry the solution.

    Attributes
    ----------
    vertices : (n, 4, 3) float64, m
        Triangles repeat their last vertex.
    is_tri : (n,) bool
    parent : (n,) int64
        -1 for roots (or for the top cluster when there are clusters).
    first_child : (n,) int64
        -1 for leaves.
    n_children : (n,) int64
    level : (n,) int64
        0 for roots, -1 for clusters.
    surface : (n,) int64
        Index of the scene surface the element lies on; -1 for clusters.
    root : (n,) int64
        The root element each element descends from; -1 for clusters.
    area : (n,) float64, m^2
        A cluster's is the total area of the roots in it.
    normal : (n, 3) float64
        Zero for clusters.
    centroid : (n, 3) float64, m
        A cluster's is the centre of its bounding box.
    radius : (n,) float64, m
        Largest distance from the centroid to a vertex (for a cluster, half
        the diagonal of its bounding box).
    span : (n, 2) int64
        The roots ``span[i, 0] <= root < span[i, 1]`` the element covers.
    """

    vertices: np.ndarray
    is_tri: np.ndarray
    parent: np.ndarray
    first_child: np.ndarray
    n_children: np.ndarray
    level: np.ndarray
    surface: np.ndarray
    root: np.ndarray
    area: np.ndarray
    normal: np.ndarray
    centroid: np.ndarray
    radius: np.ndarray
    span: np.ndarray

    @classmethod
    def from_roots(cls, vertices, is_tri, surface):
        """Roots only.

        Parameters
        ----------
        vertices : (r, 4, 3) float64, m
        is_tri : (r,) bool
        surface : (r,) int64
        """
        n = len(vertices)
        area, normal = geometry.area_normal(vertices)
        minus = np.full(n, -1, dtype=np.int64)
        centroid = geometry.centroid(vertices)
        return cls(vertices, is_tri, minus, minus.copy(), np.zeros(n, np.int64),
                   np.zeros(n, np.int64), np.asarray(surface, np.int64), np.arange(n), area,
                   normal, centroid, _radius(vertices, centroid),
                   np.stack([np.arange(n), np.arange(1, n + 1)], axis=1))

    def __len__(self):
        return len(self.area)

    @property
    def is_cluster(self):
        """(n,) bool: the rows that are clusters of roots."""
        return self.surface < 0

    @property
    def roots(self):
        """(r,) int64: the input faces (level 0)."""
        return np.flatnonzero(self.level == 0)

    @property
    def leaves(self):
        """(n_leaves,) int64: indices of the elements without children."""
        return np.flatnonzero(self.first_child < 0)

    def split(self, ids):
        """Give four children to each leaf in ``ids`` (others are left as they are).

        Parameters
        ----------
        ids : (s,) int64
            Elements to split; duplicates and elements already split are ignored.

        Returns
        -------
        (n,) int64
            ``first_child`` of every element after the split.
        """
        ids = np.unique(ids)
        ids = ids[self.first_child[ids] < 0]
        if len(ids) == 0:
            return self.first_child
        start = len(self)
        children = geometry.subdivide(self.vertices[ids], self.is_tri[ids]).reshape(-1, 4, 3)
        area, normal = geometry.area_normal(children)
        k = len(children)
        self.first_child[ids] = start + 4 * np.arange(len(ids))
        self.n_children[ids] = 4
        self.vertices = np.concatenate([self.vertices, children])
        self.is_tri = np.concatenate([self.is_tri, np.repeat(self.is_tri[ids], 4)])
        self.parent = np.concatenate([self.parent, np.repeat(ids, 4)])
        self.first_child = np.concatenate([self.first_child, np.full(k, -1, np.int64)])
        self.n_children = np.concatenate([self.n_children, np.zeros(k, np.int64)])
        self.level = np.concatenate([self.level, np.repeat(self.level[ids] + 1, 4)])
        self.surface = np.concatenate([self.surface, np.repeat(self.surface[ids], 4)])
        self.root = np.concatenate([self.root, np.repeat(self.root[ids], 4)])
        self.area = np.concatenate([self.area, area])
        self.normal = np.concatenate([self.normal, normal])
        centroid = geometry.centroid(children)
        self.centroid = np.concatenate([self.centroid, centroid])
        self.radius = np.concatenate([self.radius, _radius(children, centroid)])
        self.span = np.concatenate([self.span, np.repeat(self.span[ids], 4, axis=0)])
        return self.first_child

    def children(self, ids):
        """The children of split elements or clusters (any number each).

        Returns
        -------
        kids : (k,) int64
        owner : (k,) int64
            Position in ``ids`` of each kid's parent.
        """
        n = self.n_children[ids]
        owner = np.repeat(np.arange(len(ids)), n)
        return self.first_child[ids][owner] + ranks(n), owner

    def push_matrix(self):
        """Sparse ancestry of the leaves.

        Returns
        -------
        leaves : (n_leaves,) int64
        P : (n_leaves, n) scipy.sparse.csr_matrix
            ``P[l, a] = 1`` when element ``a`` is leaf ``l`` or one of its
            ancestors: ``P @ x`` pushes per-element values down to the leaves,
            and ``P.T @ (area * y)`` gathers area-weighted sums up.
        """
        leaves = self.leaves
        rows, cols = [], []
        node, row = leaves, np.arange(len(leaves))
        while len(node):
            rows.append(row)
            cols.append(node)
            up = self.parent[node]
            row, node = row[up >= 0], up[up >= 0]
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        P = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(leaves), len(self)))
        return leaves, P


def ranks(counts):
    """(counts.sum(),) int64: 0, 1, ..., c - 1 for each group of ``counts`` in turn.

    The position of each item within its group, for expanding ranges
    ``start + ranks(count)`` without a Python loop.
    """
    counts = np.asarray(counts, np.int64)
    return np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)


def find(keys, wanted):
    """(k,) int64: the position of each ``wanted`` key in ``keys``, -1 where it is absent."""
    if not len(keys):
        return np.full(len(wanted), -1)
    order = np.argsort(keys)
    at = order[np.minimum(np.searchsorted(keys, wanted, sorter=order), len(order) - 1)]
    return np.where(keys[at] == wanted, at, -1)


def _radius(vertices, centroid):
    """(n,) float64, m: largest vertex distance from the centroid of (n, 4, 3) polygons."""
    return np.linalg.norm(vertices - centroid[:, None], axis=2).max(axis=1)


@dataclass(frozen=True)
class SceneTriangles:
    """The input faces as triangles, for the embree scene, and the roots they belong to.

    Attributes
    ----------
    triangles : (t, 3, 3) float64, m
    front : (t,) int64
        Root element whose front side the triangle is.
    back : (t,) int64
        Root element of the reversed copy (two-sided surfaces), else -1: the
        back of a one-sided surface is opaque and black.
    """

    triangles: np.ndarray
    front: np.ndarray
    back: np.ndarray

    @cached_property
    def normal(self):
        """(t, 3) float64, m^2: each triangle's unnormalised normal, made once: the rays of
        a solve hit the few triangles of a scene millions of times (``seen_root``)."""
        tri = self.triangles
        return geometry.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])

    def seen_root(self, prim, directions):
        """The root whose side rays see on the triangles they hit.

        Parameters
        ----------
        prim : (k,) int64
            Triangles hit (no misses).
        directions : (k, 3) float64
            The rays' directions.

        Returns
        -------
        (k,) int64
            A ray against the triangle's normal sees its front; else the
            reversed copy, or -1 for the black back of a one-sided surface.
        """
        front = np.einsum("ij,ij->i", directions, self.normal[prim]) < 0
        return np.where(front, self.front[prim], self.back[prim])

    def twins(self, n_roots):
        """(n_roots,) int64: the root on the other side of each root's face, -1 if one-sided."""
        twin = np.full(n_roots, -1, np.int64)
        two = self.back >= 0
        twin[self.front[two]] = self.back[two]
        twin[self.back[two]] = self.front[two]
        return twin


def roots_from_scene(scene):
    """Root elements and occluder triangles of a prepared scene.

    A two-sided surface contributes each face twice, the second reversed, so
    that every element has one front: the two sides carry their own radiosity.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    h : Hierarchy
        Roots only, surface by surface (fronts, then the reversed copies).
    triangles : SceneTriangles
        Every input face once, as one or two triangles.
    """
    verts, tris, surf, occluders, front, back = [], [], [], [], [], []
    start = 0
    for index, s in enumerate(scene.surfaces):
        is_tri = s.faces[:, 3] == s.faces[:, 2]
        k = len(s.faces)
        orders = [s.faces]
        if s.two_sided:
            orders.append(np.where(is_tri[:, None], s.faces[:, [0, 2, 1, 1]],
                                   s.faces[:, [0, 3, 2, 1]]))
        for faces in orders:
            verts.append(s.vertices[faces])
            tris.append(is_tri)
            surf.append(np.full(k, index))
        quads = np.flatnonzero(~is_tri)
        occluders += [s.vertices[s.faces[:, :3]], s.vertices[s.faces[quads][:, [0, 2, 3]]]]
        face = np.concatenate([np.arange(k), quads])
        front.append(start + face)
        back.append(start + k + face if s.two_sided else np.full(len(face), -1))
        start += k * len(orders)
    h = Hierarchy.from_roots(np.concatenate(verts), np.concatenate(tris), np.concatenate(surf))
    return h, SceneTriangles(np.concatenate(occluders), np.concatenate(front), np.concatenate(back))


def warm_start(h, previous, leaves):
    """Leaf start values from the last pass: new children take their parent's value.

    A pass splits only elements that existed before it, so one level suffices.

    Parameters
    ----------
    h : Hierarchy
    previous : (n_prev, c) float64 or None
        A value per element of the last pass (its first ``n_prev`` rows).
    leaves : (n_l,) int64
        The leaves now.

    Returns
    -------
    (n_l, c) float64 or None
        None when there is no last pass.
    """
    if previous is None:
        return None
    return np.concatenate([previous, previous[h.parent[len(previous):]]])[leaves]
