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

from .cameras import camera_rays, path_cameras
from .errors import SceneError
from .geometry import inward_edges
from .scene import Camera, CameraPath, ObjectImportance, ViewVolume


def _edge_planes(h):
    """Each element's edges as in-plane lines: unit inward normals and offsets.

    Returns
    -------
    inward : (n, 4, 3) float64
        Unit, in the element's plane, pointing inside (left of a CCW edge).
    offset : (n, 4) float64, m
        ``inward . vertex``: a point's signed distance to the edge is
        ``inward . point - offset``, the off-plane part ignored (the
        projection). A triangle's repeated vertex makes a zero-length edge
        that bounds nothing: its offset is -inf.
    """
    inward, real = inward_edges(h.vertices, h.normal)
    return inward, np.where(real, np.einsum("nvj,nvj->nv", inward, h.vertices), -np.inf)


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
    while len(todo):
        kids = h.first_child[node[todo]][:, None] + np.arange(4)
        # smallest signed distance to a child's edges: positive inside it
        depth = (np.einsum("mcvj,mj->mcv", inward[kids], points[todo])
                 - offset[kids]).min(axis=-1)
        node[todo] = kids[np.arange(len(todo)), depth.argmax(axis=1)]
        todo = todo[h.first_child[node[todo]] >= 0]
    return node


def _trace(h, tris, occluders, origins, directions):
    """Leaves seen along rays, and which rays hit anything at all.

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
    leaf[seen] = locate(h, root[root >= 0], points)
    return leaf, hit, points


def hit_leaves(h, tris, occluders, origins, directions):
    """The leaf each ray sees first.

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
    (N,) int64
        Leaf element ids; -1 for a miss or the back of a one-sided surface.
    """
    return _trace(h, tris, occluders, np.asarray(origins, float),
                  np.asarray(directions, float))[0]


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
    """

    node: np.ndarray
    points: np.ndarray
    n_rays: int
    ray: np.ndarray

    def density(self, h):
        """S (n_leaves,) float64, 1/(sr m^2), on the current leaves of ``h``."""
        self.node = locate(h, self.node, self.points)
        return _density(h, self.node, self.n_rays)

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


def sensor_hits(source, scene, h, tris, occluders, rng):
    """Trace the rays of a camera, path or volume once.

    Parameters
    ----------
    source : Camera, CameraPath or ViewVolume
    scene, h, tris, occluders
        As for ``direct_importance``.
    rng : numpy.random.Generator
        The volume's viewers.

    Returns
    -------
    list of Hits
        One per camera (a path's frames in order).

    Raises
    ------
    SceneError
        Nothing seen, or only backs of one-sided surfaces.
    """
    if isinstance(source, Camera):
        rays, field = [camera_rays(source)], "target"
    elif isinstance(source, CameraPath):
        rays, field = (camera_rays(c) for c in path_cameras(source)), "keyframes"
    else:
        rays, field = [volume_rays(source, rng)], "min"
    hits, front, anything = [], False, False
    # one camera at a time: memory stays at one image of rays
    for origins, directions in rays:
        leaf, hit, points = _trace(h, tris, occluders, origins, directions)
        front, anything = front or (leaf >= 0).any(), anything or hit.any()
        hits.append(Hits(leaf[leaf >= 0], points, len(leaf), np.flatnonzero(leaf >= 0)))
    _check_seen(scene, source.name, field, front, anything)
    return hits


def _density(h, leaf, n_rays):
    """S (n_leaves,) float64, 1/(sr m^2): rays per leaf over pi * n_rays * area."""
    leaves = h.leaves
    counts = np.bincount(np.searchsorted(leaves, leaf[leaf >= 0]), minlength=len(leaves))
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


def camera_importance(camera, scene, h, tris, occluders):
    """Direct importance of one pinhole camera: S_i = n_i / (pi N A_i).

    Parameters
    ----------
    camera : Camera
    scene : Scene
        For error messages (its ``path``).
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders

    Returns
    -------
    (n_leaves,) float64, 1/(sr m^2)
        <S, B> is the mean radiance over the N pixels, misses counted as black.

    Raises
    ------
    SceneError
        The camera sees nothing, or only backs of one-sided surfaces.
    """
    return sensor_hits(camera, scene, h, tris, occluders, None)[0].density(h)


def path_importance(path, scene, h, tris, occluders, combine="max"):
    """Direct importance of an animation path: its frames' cameras combined per leaf.

    Parameters
    ----------
    path : CameraPath
    scene : Scene
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
    combine : {"max", "sum"}

    Returns
    -------
    (n_leaves,) float64, 1/(sr m^2)

    Raises
    ------
    SceneError
        No frame sees the front of any surface (single frames may see nothing).
    """
    hits = sensor_hits(path, scene, h, tris, occluders, None)
    return combine_sources([frame.density(h) for frame in hits], combine)


def _cone_directions(rng, n, axis, half_angle):
    """(n, 3) float64 unit directions uniform in the cone of ``half_angle`` degrees about ``axis``.

    Uniform in solid angle: cos(theta) uniform in [cos(half_angle), 1]; 180
    degrees is the whole sphere.
    """
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.eye(3)[np.argmin(np.abs(axis))]  # the axis least parallel to ``axis``
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    cos_max = np.cos(np.radians(half_angle))
    z = 1 - rng.random(n) * (1 - cos_max)
    phi = 2 * np.pi * rng.random(n)
    r = np.sqrt(np.clip(1 - z * z, 0, None))
    return (z[:, None] * axis + (r * np.cos(phi))[:, None] * u
            + (r * np.sin(phi))[:, None] * v)


def volume_importance(volume, scene, h, tris, occluders, rng):
    """Direct importance of an audience: random viewers in a box, one random direction each.

    Parameters
    ----------
    volume : ViewVolume
        ``samples`` viewers uniform in [lo, hi] (m); directions uniform on the
        sphere, or in the cone of ``half_angle`` degrees about ``direction``.
    scene : Scene
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
    rng : numpy.random.Generator
        Seeded by the caller, so that a solve is reproducible.

    Returns
    -------
    (n_leaves,) float64, 1/(sr m^2)
        S_i = n_i / (pi N A_i), N = ``samples``.

    Raises
    ------
    SceneError
        No viewer sees the front of any surface.
    """
    return sensor_hits(volume, scene, h, tris, occluders, rng)[0].density(h)


def volume_rays(volume, rng):
    """``samples`` viewers uniform in the box, one direction each: (N, 3) origins, directions."""
    n = volume.samples
    lo, hi = np.asarray(volume.lo, float), np.asarray(volume.hi, float)
    origins = lo + (hi - lo) * rng.random((n, 3))
    if volume.direction is None:
        return origins, _cone_directions(rng, n, (0.0, 0.0, 1.0), 180.0)
    return origins, _cone_directions(rng, n, volume.direction, volume.half_angle)


def object_importance(obj, scene, h):
    """Uniform importance per unit area on the named surfaces.

    Parameters
    ----------
    obj : ObjectImportance
    scene : Scene
    h : Hierarchy

    Returns
    -------
    (n_leaves,) float64, 1/(sr m^2)
        1 / (pi A_obj) on the leaves of the surfaces (both sides of two-sided
        ones), A_obj their total leaf area (m^2); 0 elsewhere. <S, B> is the
        mean radiance over the object.

    Raises
    ------
    SceneError
        A name that is no surface of the scene.
    """
    names = [s.name for s in scene.surfaces]
    for name in obj.surfaces:
        if name not in names:
            raise SceneError(scene.path, f"the scene has no surface {name!r}",
                             where=f"importance {obj.name!r}", field="surfaces")
    leaves = h.leaves
    on = np.isin(h.surface[leaves], [names.index(name) for name in obj.surfaces])
    area = h.area[leaves]
    return np.where(on, 1.0 / (np.pi * area[on].sum()), 0.0)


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


def direct_importance(source, scene, h, tris, occluders, rng, combine="max"):
    """Direct importance of one source, dispatching on its type.

    Parameters
    ----------
    source : Camera, CameraPath, ViewVolume or ObjectImportance
    scene : Scene
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
    rng : numpy.random.Generator
        Used by volumes only.
    combine : {"max", "sum"}
        How a path's frames combine.

    Returns
    -------
    (n_leaves,) float64, 1/(sr m^2)
        Aligned with ``h.leaves``.
    """
    if isinstance(source, Camera):
        return camera_importance(source, scene, h, tris, occluders)
    if isinstance(source, CameraPath):
        return path_importance(source, scene, h, tris, occluders, combine)
    if isinstance(source, ViewVolume):
        return volume_importance(source, scene, h, tris, occluders, rng)
    if isinstance(source, ObjectImportance):
        return object_importance(source, scene, h)
    raise TypeError(f"not an importance source: {type(source).__name__}")


def render_radiance(camera, h, tris, occluders, leaves, B):
    """Radiance image by ray casting: B / pi of the leaf each pixel sees.

    Parameters
    ----------
    camera : Camera
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
    leaves : (n_l,) int64
        Leaf element ids, in the row order of ``B``.
    B : (n_l, c) float64, W/m^2
        Radiosity per leaf and channel.

    Returns
    -------
    (height, width, c) float64, W/m^2/sr
        0 where a pixel misses or sees the back of a one-sided surface.
    """
    B = np.asarray(B, float)
    B = B[:, None] if B.ndim == 1 else B
    leaf = hit_leaves(h, tris, occluders, *camera_rays(camera))
    row = np.full(len(h), -1, np.int64)
    row[np.asarray(leaves, np.int64)] = np.arange(len(B))
    seen = row[np.where(leaf >= 0, leaf, 0)]
    if ((leaf >= 0) & (seen < 0)).any():
        raise ValueError("a pixel sees an element that is not in 'leaves'")
    image = np.where((leaf >= 0)[:, None], B[np.maximum(seen, 0)] / np.pi, 0.0)
    width, height = camera.resolution
    return image.reshape(height, width, B.shape[1])


def image_mean(camera, h, tris, occluders, leaves, B):
    """Mean radiance over the pixels of ``render_radiance``.

    Returns
    -------
    (c,) float64, W/m^2/sr
        Equal to <S, B> for this camera's S, up to which leaf a pixel on a
        shared edge is given.
    """
    return render_radiance(camera, h, tris, occluders, leaves, B).mean(axis=(0, 1))
