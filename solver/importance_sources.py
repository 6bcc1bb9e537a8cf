"""Direct importance S on the leaves, from cameras, camera paths, audience volumes and objects.

Every source is normalised so that the sensor response <S, B> = sum_i A_i S_i B_i
is the mean radiance (W/m^2/sr) the sensor sees, radiance being B / pi (docs/design.md
section 1): a ray that hits leaf i contributes 1 / (pi N A_i) to S_i, N the rays
cast, misses and black back faces included (they see nothing, i.e. radiance 0).
Fields are (n_leaves,) float64 in the order of ``Hierarchy.leaves``, in 1/(sr m^2),
so that A S B is in W/m^2/sr.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import geometry
from .cameras import cell_rays
from .config import TOLERANCES
from .errors import SceneError
from .kernels import compiled_loops

#: Points of one ``locate`` call from which the compiled loop (``solver.compiled``)
#: descends: numpy's gathers of 16 edges per point and level took 5 times the loop on
#: the Cornell importance solve's calls (6.5M points: 5.2 s against 0.9-1.2 s, load 7),
#: but importing numba costs more than a small call. The Cornell solve's sensor (244k
#: points) passes it; the cube's calls do not.
COMPILED_LOCATE = 200_000


def _edge_planes(h):
    """Each element's edges as in-plane lines: unit inward normals and offsets.

    Returns
    -------
    inward : (3, 4 n) float64
        Unit, in the element's plane, pointing inside (left of a CCW edge),
        one row per component; element e's edges are columns 4 e to 4 e + 3.
    offset : (4 n,) float64, m
        ``inward . vertex``: a point's signed distance to the edge is
        ``inward . point - offset``, the off-plane part ignored (the
        projection). A triangle's repeated vertex makes a zero-length edge
        that bounds nothing: its offset is -inf.
    """
    inward, real = geometry.inward_edges(h.vertices, h.normal)
    offset = np.where(real, np.einsum("nvj,nvj->nv", inward, h.vertices), -np.inf)
    return inward.reshape(-1, 3).T.copy(), offset.reshape(-1)


def locate(h, roots, points):
    """The leaf under each point, descending from its root.

    Parameters
    ----------
    h : Hierarchy
    roots : (n,) int64
        Element each point lies on (any element, usually a root).
    points : (n, 3) float64, m
        On the planes of ``roots`` up to float32 ray rounding.

    Returns
    -------
    (n,) int64
        Leaf element ids. At each level the child with the largest minimum
        edge distance is taken, so points on a shared edge or slightly outside
        (rounding) still land on a neighbouring leaf rather than nowhere.
    """
    node = np.array(roots, dtype=np.int64)
    points = np.asarray(points, float)
    todo = np.flatnonzero(h.first_child[node] >= 0)
    if not len(todo):
        return node
    inward, offset = _edge_planes(h)
    loops = compiled_loops(len(todo), COMPILED_LOCATE, COMPILED_LOCATE // 100)
    descend = _descend if loops is None else loops.descend
    descend(h.first_child, inward, offset, node, points, todo)
    return node


def _descend(first_child, inward, offset, node, points, todo):
    """``locate``'s descent: ``node[todo]`` replaced by the leaf under ``points[todo]``.

    Parameters
    ----------
    first_child : (n,) int64
        ``Hierarchy.first_child``.
    inward : (3, 4 n) float64
    offset : (4 n,) float64, m
        ``_edge_planes``.
    node : (k,) int64
        Element under each point, overwritten with the leaf under it.
    points : (k, 3) float64, m
    todo : (t,) int64
        The points whose element has children.
    """
    while len(todo):
        first = first_child[node[todo]]
        # the four children are consecutive elements: their 16 edges, consecutive columns
        edge = (4 * first)[:, None] + np.arange(16)
        p = points[todo]
        # (m, 16) gathers of each component, not one (m, 4, 4, 3) gather and an einsum;
        # summed in einsum's order, (x + z) + y, so the leaves found are the same
        depth = inward[0][edge] * p[:, :1]
        depth += inward[2][edge] * p[:, 2:]
        depth += inward[1][edge] * p[:, 1:2]
        depth -= offset[edge]
        # smallest signed distance to a child's edges: positive inside it
        node[todo] = first + depth.reshape(-1, 4, 4).min(axis=2).argmax(axis=1)
        todo = todo[first_child[node[todo]] >= 0]


def trace_leaves(h, tris, occluders, origins, directions, descend=True):
    """Leaves (roots, without ``descend``) seen along rays, and which rays hit anything.

    Parameters
    ----------
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
        Built from ``tris.triangles``.
    origins : (N, 3) float64, m
    directions : (N, 3) float64
        Unit directions.

    Returns
    -------
    leaf : (N,) int64
        Leaf element seen, -1 for a miss or the back of a one-sided surface.
    hit : (N,) bool
        The ray hit a triangle (front or back).
    points : (k, 3) float64, m
        Where the rays with ``leaf >= 0`` hit, in ray order.
    """
    prim, t = occluders.first_hits(origins, directions)
    hit = prim >= 0
    root = tris.seen_root(prim[hit], directions[hit])
    leaf = np.full(len(prim), -1, np.int64)
    seen = np.flatnonzero(hit)[root >= 0]
    points = origins[seen] + t[seen, None] * directions[seen]
    leaf[seen] = locate(h, root[root >= 0], points) if descend else root[root >= 0]
    return leaf, hit, points


@dataclass
class Hits:
    """Where a sensor's fixed rays first see a front, re-located as the leaves split.

    A point's leaf after a split is a child of its leaf before, so each pass
    descends from the last pass's leaves instead of from the roots.

    Attributes
    ----------
    node : (k,) int64
        Element containing each seen point (a leaf after ``density``).
    points : (k, 3) float64, m
    n_rays : int
        All rays, misses included (they see black).
    ray : (k,) int64
        Which of the rays (in the sensor's ray order) each point belongs to.
    weight : (k,) float64 or None
        Each point's weight in the sensor, in rays (a point's share of it is
        ``weight / n_rays``); None: 1 each. A camera's cells in the pixels
        its ``edge`` rays measure weigh 0.
    edge : Hits or None
        The stratified rays of the pixels an emitter's edge may cross
        (``sensors.edge_hits``), weighted to their pixel's share, over the
        same ``n_rays``.
    """

    node: np.ndarray
    points: np.ndarray
    n_rays: int
    ray: np.ndarray
    weight: np.ndarray | None = None
    edge: Hits | None = None

    def density(self, h):
        """S (n_leaves,) float64, 1/(sr m^2), on the current leaves of ``h``."""
        leaf, _, weight = self.shares(h)
        return _density(h, leaf, self.n_rays, weight)

    def shares(self, h):
        """Every point the sensor weighs, on the current leaves of ``h``.

        Returns
        -------
        leaf : (k,) int64
        points : (k, 3) float64, m
        weight : (k,) float64 or None
            In rays, over ``n_rays`` (None: 1 each); the cells' first, then
            the edge rays'.
        """
        self.node = locate(h, self.node, self.points)
        if self.edge is None:
            return self.node, self.points, self.weight
        leaf, points, weight = self.edge.shares(h)
        return (np.concatenate([self.node, leaf]), np.concatenate([self.points, points]),
                np.concatenate([self.weight, weight]))

    def radiance(self, h, leaves, B):
        """(n_rays, c) float64, W/(m^2 sr): B / pi of the leaf each ray sees, 0 for misses.

        Parameters
        ----------
        h : Hierarchy
        leaves : (n_l,) int64
            Sorted leaf element ids, the rows of ``B``.
        B : (n_l, c) float64, W/m^2
        """
        self.node = locate(h, self.node, self.points)
        image = np.zeros((self.n_rays, B.shape[1]))
        image[self.ray] = B[np.searchsorted(leaves, self.node)] / np.pi
        return image

    def sensor_points(self, h, count, rng):
        """Where its sensor is the mean radiance: the seen points, over all its rays.

        Parameters
        ----------
        h : Hierarchy
        count, rng
            Not used: the rays are fixed.

        Returns
        -------
        leaf : (k,) int64
            The leaf under each point.
        x : (k, 3) float64, m
        n : int
            What the sum over the points is divided by: every ray (misses see black).
        """
        return locate(h, self.node, self.points), self.points, self.n_rays


@dataclass
class SurfaceImportance:
    """The frame of an ``ObjectImportance``: uniform importance on some surfaces.

    Attributes
    ----------
    surfaces : list of int
        Their numbers in the scene.
    """

    surfaces: list

    def density(self, h):
        """S (n_leaves,) float64, 1/(sr m^2), on the current leaves of ``h``: 1 / (pi A)
        on the leaves of the surfaces (both sides of two-sided ones), A their total leaf
        area (m^2), 0 elsewhere. <S, B> is the mean radiance over the object."""
        leaves = h.leaves
        on = np.isin(h.surface[leaves], self.surfaces)
        area = h.area[leaves]
        return np.where(on, 1.0 / (np.pi * area[on].sum()), 0.0)

    def sensor_points(self, h, count, rng):
        """Where its sensor is the mean radiance: ``count`` points stratified in area
        over its surfaces' roots (``object_points``), as ``Hits.sensor_points``."""
        roots = np.flatnonzero(np.isin(h.surface, self.surfaces) & (h.level == 0))
        leaf, x = object_points(h, roots, count, rng)
        return leaf, x, count


def object_points(h, roots, count, rng):
    """Points stratified in area over some roots, and the leaf under each.

    An object's sensor is its mean radiance; a final gather estimates it at
    points spread over the object, one per stratum of equal area (the
    cumulative area of the roots, in their order).

    Parameters
    ----------
    h : Hierarchy
    roots : (r,) int64
        The object's roots.
    count : int
    rng : numpy.random.Generator

    Returns
    -------
    leaf : (count,) int64
    x : (count, 3) float64, m
    """
    cumulative = np.cumsum(h.area[roots])
    wanted = (np.arange(count) + rng.random(count)) / count * cumulative[-1]
    root = roots[np.minimum(np.searchsorted(cumulative, wanted), len(roots) - 1)]
    x = geometry.random_points(h.vertices, 1, rng, TOLERANCES.sample_shrink, index=root)[:, 0]
    return locate(h, root, x), x


def sensor_hits(source, scene, h, tris, occluders, rng, subpixels=1, pixel_rng=None):
    """What a source senses, traced once: its frames (``source.sense``).

    Parameters
    ----------
    source : Camera, CameraPath, ViewVolume or ObjectImportance
    scene : Scene
        For error messages (its ``path``) and an object's surfaces.
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
        Built from ``tris.triangles``.
    rng : numpy.random.Generator
        For sources whose rays are random (a volume's viewers).
    subpixels : int
        A camera's (and a path frame's) rays: ``subpixels`` x ``subpixels``
        cells per pixel (``camera_rays``), so that S integrates each pixel's
        area instead of sampling its centre.
    pixel_rng : numpy.random.Generator, optional
        Jitters each cell's ray uniformly in it (stratified sampling) when
        there are several cells per pixel; None, or one cell per pixel:
        through the cells' centres.

    Returns
    -------
    list
        A Hits per set of rays (a camera's pixels, each frame of a path in
        order, a volume's viewers), or an object's ``SurfaceImportance``; each
        frame's ``density(h)`` is its direct importance.

    Raises
    ------
    SceneError
        Rays that see nothing, or only backs of one-sided surfaces.
    """
    seen = {"rays": False, "front": False, "any": False}

    def trace(origins, directions):
        hits, hit = _hits(h, tris, occluders, origins, directions)
        seen.update(rays=True, front=seen["front"] or bool(len(hits.ray)),
                    any=seen["any"] or bool(hit.any()))
        return hits
    frames = source.sense(scene, trace, rng,
                          lambda camera: cell_rays(camera, subpixels, pixel_rng))
    if seen["rays"]:
        _check_seen(scene, source.name, source.seen_field, seen["front"], seen["any"])
    return frames


def camera_hits(camera, h, tris, occluders, subpixels=1, pixel_rng=None):
    """Where a camera's cell rays first see a front: its frame as a sensor traces it.

    Parameters
    ----------
    camera : Camera
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
        Built from ``tris.triangles``.
    subpixels : int
    pixel_rng : numpy.random.Generator, optional
        As for ``sensor_hits``: the cells' jitter.

    Returns
    -------
    Hits
        On the roots seen (``Hits.radiance`` descends to the leaves, the final
        gather only at the cells it gathers); a camera that sees nothing has
        no points (no error: a view, unlike a sensor, may look at nothing).
    """
    return _hits(h, tris, occluders, *cell_rays(camera, subpixels, pixel_rng), False)[0]


def _hits(h, tris, occluders, origins, directions, descend=True):
    """The Hits of some rays, and (N,) bool: which rays hit a triangle at all."""
    leaf, hit, points = trace_leaves(h, tris, occluders, origins, directions, descend)
    return Hits(leaf[leaf >= 0], points, len(leaf), np.flatnonzero(leaf >= 0)), hit


def direct_importance(frames, h, combine="max"):
    """A source's direct importance on the current leaves: its frames' densities combined.

    Parameters
    ----------
    frames : list
        ``sensor_hits`` of the source.
    h : Hierarchy
    combine : {"max", "sum"}
        How a path's frames combine (the scene's ``combine``).

    Returns
    -------
    (n_leaves,) float64, 1/(sr m^2)
        Aligned with ``h.leaves``; <S, B> is the mean radiance the source sees
        (misses counted as black).
    """
    return combine_sources([frame.density(h) for frame in frames], combine)


def _density(h, leaf, n_rays, weight=None):
    """S (n_leaves,) float64, 1/(sr m^2): rays per leaf (``weight`` (k,) each, None: 1)
    over pi * n_rays * area."""
    leaves = h.leaves
    on = leaf >= 0
    counts = np.bincount(np.searchsorted(leaves, leaf[on]),
                         None if weight is None else weight[on], minlength=len(leaves))
    return counts / (np.pi * n_rays * h.area[leaves])


def _check_seen(scene, name, field, seen_front, seen_any):
    """Raise a SceneError for a sensor that would give an all-zero field."""
    if not seen_any:
        message = "sees nothing: every ray misses the scene"
    elif not seen_front:
        message = "sees only the backs of one-sided surfaces"
    else:
        return
    raise SceneError(scene.path, message, where=f"importance {name!r}", field=field)


def combine_sources(fields, how="max"):
    """Combine several sources' S per leaf.

    Parameters
    ----------
    fields : sequence of (n_leaves,) float64, 1/(sr m^2)
    how : {"max", "sum"}
        "max": a leaf seen by two sensors is not twice as important.

    Returns
    -------
    (n_leaves,) float64, 1/(sr m^2)
    """
    if how not in ("max", "sum"):
        raise ValueError(f"combine must be 'max' or 'sum', not {how!r}")
    if len(fields) == 0:
        raise ValueError("no importance fields to combine")
    stack = np.asarray(fields, dtype=np.float64)
    return stack.max(axis=0) if how == "max" else stack.sum(axis=0)


