"""Final gather: the irradiance at the points a camera sees, from the solution's links.

The solution is constant on each leaf, and ``<S, B>`` (or an image drawn
from leaf values) weights each leaf by the share of the camera's rays that
land on it as if its radiosity were even over it. Where a leaf is seen only
in part and its irradiance varies, the part seen is not the mean: a camera
near the lights sees the lit floor in front of a desk, not the shadow under
it (graz: the direct light is 15% brighter at the points the camera sees
than over the leaves it sees, both path-traced). A final gather
(Lischinski, Tampieri and Greenberg 1993; the local pass of Smits, Arvo and
Greenberg 1994) evaluates every link of the seen leaf and of its ancestors
at the seen point itself: the closed-form point-to-polygon factor to the
source, times the share of rays from the point that reach it where the
link's own rays found it partly hidden. The links, and the sources'
radiosity, are the solution's; only the receiver end becomes a point.

Links with a cluster at one end keep what they hand the leaf, but for the
emitted light (``gather_at(..., cluster_points=True)``): its sources are few,
and on an object among other faces the share a cluster link hands a face is
off where the object's faces turn, so each root of the source is gathered at
the point like a face link's source.

That is for the emitted light. The light the leaves reflect is gathered by
rays into the leaves themselves (``indirect_at``): over the links, each
source's mean radiosity stands for the part of it a point sees, and the
parts a point sees tend to be the lit ones. The rays' noise is smoothed
over each surface in the image (``smooth_over_surfaces``).
"""
from __future__ import annotations

import numpy as np

from . import spherical
from .budget import batches
from .config import TOLERANCES
from .form_factors import clip_to_front, point_factors
from .hierarchy import ranks
from .importance_sources import trace_leaves
from .kernels import compiled_loops
from .sampling import cast_from, near_field

# (point, link) pairs per batch: bounds the (pairs, 16, 3) float64 clipped sources
_CHUNK = 65536
# rays per batch of the indirect gather: bounds locate's (rays, 4, 4, 3) float64 arrays
_RAY_CHUNK = 1 << 16
# normals this close (cosine) count as one side of one surface to the smoothing
_ALIKE = 0.9
#: Pixels times shifts of one smoothing pass from which the compiled loop
#: (``solver.compiled``) smooths: numpy took 0.06 us a pixel and shift, the loop a
#: fifth of it (512 x 512 pixels, radius 6, load 7), importing numba 1.5-2 s.
COMPILED_SMOOTH = 30_000_000


def gather_at(h, links, T, B, leaf, x, occluders, rng, rays, cluster_points=False,
              progress=None):
    """Irradiance at points on leaves, gathered over the links above each point.

    Parameters
    ----------
    h : Hierarchy
    links : Links
        The links the transport ``T`` was built from.
    T : Transport
    B : (n_l, c) float64, W/m^2
        Leaf radiosity on ``T.leaves``.
    leaf : (k,) int64
        Leaf element under each point.
    x : (k, 3) float64, m
        Points, on the front of their leaves.
    occluders : Occluders
    rng : numpy.random.Generator
    rays : int
        Rays per point to each source its link saw only partly; 0 takes the
        link's own visible fraction for all of them.
    cluster_points : bool
        Gather the links with a cluster at an end at the points too, root by
        root of their sources (``_clusters_at``), rather than take the share
        they hand the leaf: for the emitted light, whose sources are few.
    progress : callable, optional
        Called with the number of points done after each batch (they add up to k).

    Returns
    -------
    (k, c) float64, W/m^2
        The gathered face links, each scaled as ``T`` scales its row, plus the
        cluster links' share: the point version of ``T.irradiance(B)``.
    """
    pulled, clustered = T.parts(B)
    row = np.searchsorted(T.leaves, leaf)
    # what each point's leaf gathers: the scale a link's share is judged against
    enough = TOLERANCES.gather_share * T.irradiance(B).mean(axis=1)[row]
    # links from sources that send nothing (all but the lights, gathering E) are skipped
    sends = np.logical_or.reduce([(R != 0).any(axis=1) for _, R in pulled])
    faces = links.take(~links.clustered(h) & sends[links.source])
    near, known = np.zeros(len(faces), bool), np.zeros(len(faces), bool)
    H = np.zeros((len(leaf), B.shape[1]))
    count = np.bincount(faces.receiver, minlength=len(h))
    p, e = _point_faces(h, leaf)
    # the (point, link) pairs of points in batches the budget holds (Occluders.max_rays)
    bounds = batches(np.bincount(p, count[e], minlength=len(leaf)), occluders.max_rays)
    for first, end in zip(bounds[:-1], bounds[1:]):
        point, link = _point_links(h, faces, leaf[first:end], count)
        point += first
        partial = np.unique(link[faces.V[link] < 1])
        partial = partial[~known[partial]]
        near[partial] = near_field(h, faces.receiver[partial], faces.source[partial])
        known[partial] = True
        for lo in range(0, len(point), _CHUNK):
            p, l = point[lo:lo + _CHUNK], link[lo:lo + _CHUNK]
            sent = sum(scale[row[p], None] * R[faces.source[l]] for scale, R in pulled)
            F = _visible_factors(h, faces, near, p, l, x, h.normal[leaf], occluders, rng, rays,
                                 sent.mean(axis=1), enough[p])
            for c in range(B.shape[1]):
                H[:, c] += np.bincount(p, F * sent[:, c], minlength=len(leaf))
        if progress is not None:
            progress(end - first)
    if cluster_points:
        return H + _clusters_at(h, links.take(links.clustered(h) & sends[links.source]),
                                pulled, row, leaf, x, occluders, rng, rays)
    return H + clustered[row]


def _clusters_at(h, links, pulled, row, leaf, x, occluders, rng, rays):
    """(k, c) float64, W/m^2: what links with a cluster at an end bring points, root by root.

    A cluster link hands each face of a receiving cluster a share by its
    orientation and by a few rays from its cells, and a cluster source sends
    the projected-area mean of its roots: on an object among others the
    share is off where the object's faces turn (hr on the museum: the
    sculpture took 2.8% too much direct light, 92% of it over cluster
    links). At a point, the link's transfer is the sum over the source's
    roots of the closed-form point factor to each, times the share of
    ``rays`` rays from the point that reach it, times what the root sends.
    """
    point, link = _point_links(h, links, leaf, np.bincount(links.receiver, minlength=len(h)),
                               clusters=True)
    source = links.source[link]
    cluster = h.is_cluster[source]
    lo, hi = np.where(cluster[:, None], h.span[source], np.stack([source, source + 1], 1)).T
    count = hi - lo
    point, cluster, source = (np.repeat(a, count) for a in (point, cluster, source))
    q = np.where(cluster, np.repeat(lo, count) + ranks(count), source)
    sends = np.logical_or.reduce([(R[q] != 0).any(axis=1) for _, R in pulled])
    point, q = point[sends], q[sends]
    H = np.zeros((len(leaf), pulled[0][1].shape[1]))
    n, k = h.normal[leaf], max(rays, 1)
    for start in range(0, len(point), _CHUNK):
        p, e = point[start:start + _CHUNK], q[start:start + _CHUNK]
        seen, straddles = clip_to_front(h.vertices[e], x[p], n[p])
        F = point_factors(x[p][:, None], n[p], seen, straddles)[:, 0]
        lit = np.flatnonzero(F > 0)
        visible, total = cast_from(np.repeat(x[p[lit], None].astype(np.float32), k, axis=1),
                                   seen[lit], n[p[lit]], h.normal[e[lit]], 1, k, occluders,
                                   rng, near_field(h, leaf[p[lit]], e[lit]))
        F[lit] *= visible[:, 0] / total[:, 0]
        sent = sum(scale[row[p], None] * R[e] for scale, R in pulled)
        for c in range(H.shape[1]):
            H[:, c] += np.bincount(p, F * sent[:, c], minlength=len(leaf))
    return H


def indirect_at(h, tris, occluders, R, leaves, x, n, rng, rays, near=None, progress=None):
    """Irradiance at points from the reflected radiosity of the leaves their rays see.

    The links hand a point each source's mean radiosity, seen through the
    share of its rays that arrive. Where an element is partly hidden, the
    parts a point sees are, more often than not, the parts a light sees
    (what is under a desk is dark and hidden alike): gathered from element
    means, the light reflected once reached graz's view 7-9% short of what
    rays from the same points into the same leaf radiosity found. Rays
    cosine-distributed over each point's hemisphere (stratified) look the
    leaves up instead: the one-level final gather of Lischinski, Tampieri
    and Greenberg (1993), for the light the leaves reflect; the emitted
    light keeps its links, whose point factors have no noise.

    A ray that hits a leaf nearer than ``TOLERANCES.near_hit`` times the
    leaf's side sees only a part of it, the part next to the point: near a
    corner, the strip of a wall just below a ceiling lit from the ceiling's
    plane, darker than the wall leaf's mean (the MGF cube's ceiling beside
    its walls 7-20% too bright). Such a ray takes ``near``: in the final
    gather (``sensors.gathered_at``) the leaf's reflected radiosity with its
    direct part gathered at the hit point, a second level of the gather where
    the first one's rays are short.

    Parameters
    ----------
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
        Built from ``tris.triangles``.
    R : (n_l, c) float64, W/m^2
        Reflected radiosity of the leaves ``leaves`` (B - E).
    leaves : (n_l,) int64
    x : (k, 3) float64, m
        Points, on the front of their leaves.
    n : (k, 3) float64
        Their normals.
    rng : numpy.random.Generator
    rays : int
    near : callable, optional
        ``near(leaf, y)`` -> (m, c) float64, W/m^2: the reflected radiosity at
        points y (m, 3) m on leaves ``leaf`` (m,) int64; None takes the leaf's
        ``R`` for every ray.
    progress : callable, optional
        Called with the number of points done after each batch (they add up to k).

    Returns
    -------
    H : (k, c) float64, W/m^2
    distance : (k,) float64, m
        The harmonic mean of each point's rays' distances to what they hit
        (a miss as infinitely far; inf when all miss): the scale over which
        its gathered light stays valid (Ward, Rubinstein and Clear 1988),
        short near a corner.
    """
    H = np.zeros((len(x), R.shape[1]))
    inverse = np.zeros(len(x))
    for c in np.array_split(np.arange(len(x)), max(1, len(x) * rays // _RAY_CHUNK)):
        d = spherical.stratified_cosine(n[c], rays, rng)
        normal = np.repeat(n[c], rays, axis=0)
        origin = np.repeat(x[c], rays, axis=0)
        seen, _, y = trace_leaves(h, tris, occluders, origin + occluders.offset * normal, d)
        value = np.where((seen >= 0)[:, None], R[np.searchsorted(leaves, seen)], 0.0)
        hit = np.flatnonzero(seen >= 0)
        length = np.linalg.norm(y - origin[hit], axis=1)
        if near is not None:
            close = length < TOLERANCES.near_hit * np.sqrt(h.area[seen[hit]])
            if close.any():
                value[hit[close]] = near(seen[hit[close]], y[close])
        H[c] = value.reshape(len(c), rays, -1).mean(axis=1)
        inverse[c] = np.bincount(hit // rays, 1 / np.maximum(length, np.finfo(float).tiny),
                                 minlength=len(c)) / rays
        if progress is not None:
            progress(len(c))
    with np.errstate(divide="ignore"):
        return H, 1 / inverse


def representatives(root, shape, subpixels, rng):
    """Which cell's gathered irradiance stands for each cell of a camera's image.

    Over the part of a pixel that one root (one planar face, one side) covers
    the irradiance varies smoothly: one of the cells that see it, drawn at
    random, is gathered for all of them (a point uniform over that part,
    since each cell's ray is uniform in its cell). A pixel an edge cuts (a
    light's outline) gathers once per root it sees, so that its cells, which
    carry the edge's coverage, cost rays only where they see something new:
    the gallery's walk at 4 x 4 cells gathered a third fewer points than
    with every cell of a cut pixel gathered, with the same per-pixel error
    against path tracing. The emission stays each cell's own.

    Parameters
    ----------
    root : (H * W,) int64
        Root element each cell's ray sees (-1 for none), in
        ``camera_rays(camera, subpixels)`` order.
    shape : (int, int)
        The image's (height, width) in pixels; H = height * subpixels.
    subpixels : int
    rng : numpy.random.Generator

    Returns
    -------
    (H * W,) int64
        The cell whose gather each cell takes: one of the cells of its pixel
        that see its root.
    """
    height, width = shape
    s = subpixels
    # each cell's pixel, from the row-major fine grid of (height * s, width * s) cells
    row, col = np.divmod(np.arange(len(root)), width * s)
    key = ((row // s) * width + col // s) * (int(root.max(initial=0)) + 2) + root + 1
    # cells by (pixel, root), in random order within each: the first stands for the rest
    # (a float64 key keeps 52 - log2(key) bits of the random fraction; a fraction rounded
    # up to the next key splits a run of equal keys, and each part still takes a cell of
    # its own key: one gather more, never a wrong one)
    order = np.argsort(key + rng.random(len(root)))
    first = np.flatnonzero(np.r_[True, key[order][1:] != key[order][:-1]])
    stand = np.empty(len(root), np.int64)
    stand[order] = np.repeat(order[first], np.diff(np.r_[first, len(root)]))
    return stand


def edge_cells(key, normal, value, shape, subpixels):
    """How many cells per side each pixel needs for the shares of the surfaces it sees.

    A pixel's cells give each surface in it the share of cells that see it,
    which at 2 x 2 cells is off by up to a quarter of the pixel where an edge
    crosses it: a light a few pixels in size, 700 times brighter than the
    image's mean, was 6% off the path tracer in the sensor. A pixel an edge
    may cross (one of its cells sees another surface than a cell beside it,
    in the pixel or the next, or the same surface facing elsewhere; or a
    neighbour's does) takes m x m stratified cells, whose share of a straight edge is
    off by about 0.4 m^-1.5 of the pixel (Bernoulli cells along it); times
    the edge's contrast c (the range of the cells' values around the pixel
    over the image's mean) that is the pixel's error, held to
    ``TOLERANCES.edge_error`` by m = (0.4 c / edge_error)^(2/3), at most
    ``TOLERANCES.edge_cells``.

    Parameters
    ----------
    key : (H * W,) int64
        The surface each cell sees, -1 for none, in ``camera_rays(camera,
        subpixels)`` order.
    normal : (H * W, 3) float64
        Its normal there (any, where it sees none).
    value : (H * W,) float64, W/(m^2 sr)
        Each cell's radiance (its channels' mean).
    shape : (int, int)
        The image's (height, width) in pixels; H = height * subpixels.
    subpixels : int

    Returns
    -------
    (height, width) int64
        Cells per side: ``subpixels`` where the cells suffice.
    """
    height, width = shape
    s = subpixels
    key, normal = key.reshape(height * s, width * s), normal.reshape(height * s, width * s, 3)
    # cells that see another surface than a cell beside them, or the same one facing
    # elsewhere: the edge lies between the two, in either's pixel
    cut = np.zeros(key.shape, bool)
    for here, there in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                        ((slice(None, -1), slice(None)), (slice(1, None), slice(None)))):
        differ = ((key[here] != key[there])
                  | ((key[here] >= 0)
                     & (np.einsum("ijk,ijk->ij", normal[here], normal[there]) < _ALIKE)))
        cut[here] |= differ
        cut[there] |= differ
    cut = cut.reshape(height, s, width, s).any(axis=(1, 3))
    value = np.moveaxis(value.reshape(height, s, width, s), 2, 1).reshape(height, width, -1)
    contrast = (_around(value.max(axis=-1), np.max) - _around(value.min(axis=-1), np.min)) / max(
        value.mean(), np.finfo(float).tiny)
    m = np.ceil((0.4 * contrast / TOLERANCES.edge_error) ** (2 / 3))
    # with its neighbours, where a thin face can fall between the cells
    return np.where(_around(cut, np.max), np.clip(m, s, TOLERANCES.edge_cells), s).astype(
        np.int64)


def _around(a, reduce):
    """(height, width): ``reduce`` (np.max or np.min) of each pixel of ``a`` and its 8
    neighbours (those inside the image)."""
    padded = np.pad(a, 1, mode="edge")
    return reduce([padded[i:i + a.shape[0], j:j + a.shape[1]] for i in range(3)
                   for j in range(3)], axis=0)


def smooth_over_surfaces(H, key, normal, radius, points=None, reach=None):
    """Average each pixel's value with its neighbours on the same surface, facing alike.

    The indirect gather's few rays per point leave noise whose scale is the
    pixel; what they estimate, light reflected by the room, varies slowly
    across a surface, but for near a corner, where it varies on the scale
    of the distance to the corner. A box of (2 radius + 1)^2 pixels, cut at
    every change of surface or of normal (an edge-aware filter), and, with
    ``points`` and ``reach``, between pixels farther apart than the smaller
    of their reaches (the gathered light's scale at each: Ward, Rubinstein
    and Clear 1988), averages the noise down without blurring light across
    edges or into corners. It is applied as a row pass and then a column
    pass, each cut where the surface changes: the cost grows with the
    radius, not its square.

    Parameters
    ----------
    H : (height, width, c) float64
    key : (height, width) int64
        The surface seen at each pixel, -1 for none.
    normal : (height, width, 3) float64
    radius : int
    points : (height, width, 3) float64, m, optional
        The point each pixel sees.
    reach : (height, width) float64, m, optional
        How far from its point each pixel's value may be averaged; None: any distance.

    Returns
    -------
    (height, width, c) float64
    """
    for axis in (1, 0):
        H = _smooth_along(H, key, normal, points, reach, radius, axis)
    return H


def _smooth_along(H, key, normal, points, reach, radius, axis):
    """One pass of ``smooth_over_surfaces`` along image axis 0 (columns) or 1 (rows);
    ``points`` and ``reach`` None: no cut by distance, and none of its arithmetic."""
    loops = compiled_loops(key.size * (2 * radius + 1), COMPILED_SMOOTH,
                           COMPILED_SMOOTH // 100)
    if loops is not None:
        if reach is None:
            points, reach = np.zeros(normal.shape), np.full(key.shape, np.inf)
        return loops.smooth_along(H, key, normal, points, reach, radius, axis, _ALIKE)
    if axis == 0:
        turned = (None if a is None else a.swapaxes(0, 1) for a in (H, key, normal, points,
                                                                     reach))
        return _smooth_along(*turned, radius, 1).swapaxes(0, 1)
    total, count = np.zeros_like(H), np.zeros(key.shape)
    width = key.shape[1]
    for shift in range(-radius, radius + 1):
        # pixel j takes its neighbour j - shift where there is one: slices of the overlap,
        # not np.roll's wrapped copies of all three arrays
        to = slice(max(shift, 0), width + min(shift, 0))
        fro = slice(max(-shift, 0), width + min(-shift, 0))
        alike = ((key[:, fro] == key[:, to]) & (key[:, to] >= 0)
                 & (np.einsum("ijk,ijk->ij", normal[:, fro], normal[:, to]) > _ALIKE))
        if reach is not None:
            apart = points[:, fro] - points[:, to]
            alike &= (np.einsum("ijk,ijk->ij", apart, apart)
                      <= np.minimum(reach[:, fro], reach[:, to]) ** 2)
        total[:, to] += np.where(alike[..., None], H[:, fro], 0.0)
        count[:, to] += alike
    return np.where(count[..., None] > 0, total / np.maximum(count, 1)[..., None], H)


def _point_faces(h, leaf, clusters=False):
    """Every (point, element) pair of a point's leaf and the faces above it (every element
    above it, clusters too, with ``clusters``): (q,) int64 each."""
    points, elements = [], []
    p, e = np.arange(len(leaf)), np.asarray(leaf)
    while len(p):
        points.append(p)
        elements.append(e)
        up = h.parent[e]
        keep = up >= 0
        if not clusters:
            keep[keep] = ~h.is_cluster[up[keep]]
        p, e = p[keep], up[keep]
    return np.concatenate(points), np.concatenate(elements)


def _point_links(h, faces, leaf, count, clusters=False):
    """Every (point, link) pair whose receiver is a point's leaf or a face above it
    (or a cluster above it, with ``clusters``).

    ``count`` (n,) int64 is the number of ``faces`` links each element receives.

    Returns
    -------
    point, link : (q,) int64
    """
    order = np.argsort(faces.receiver, kind="stable")
    start = np.concatenate([[0], np.cumsum(count)])
    p, e = _point_faces(h, leaf, clusters)
    n = count[e]
    return np.repeat(p, n), order[np.repeat(start[e], n) + ranks(n)]


def _visible_factors(h, faces, near, p, l, x, n, occluders, rng, rays, weight, enough):
    """(q,) float64: point factor from each point p to the source of link l, with visibility.

    A link whose rays all arrived is taken as clear from the point too, and
    one whose unoccluded factor times the source's ``weight`` (q,) (its mean
    radiosity) is below ``enough`` (q,) keeps its own visible fraction; the
    others cast ``rays`` from the point (``sampling.cast_from``, by solid angle
    where the link is in the near field: ``near`` (links,) bool).
    """
    source = faces.source[l]
    seen, straddles = clip_to_front(h.vertices[source], x[p], n[p])
    F = point_factors(x[p][:, None], n[p], seen, straddles)[:, 0]
    hidden = faces.V[l] < 1
    minor = hidden & ((F * weight < enough) | (rays == 0))
    F[minor] *= faces.V[l[minor]]
    partial = np.flatnonzero(hidden & ~minor & (F > 0))
    if len(partial):
        start = np.repeat(x[p[partial], None].astype(np.float32), rays, axis=1)
        visible, total = cast_from(start, seen[partial], n[p[partial]],
                                   h.normal[source[partial]], 1, rays, occluders, rng,
                                   near[l[partial]])
        F[partial] *= visible[:, 0] / total[:, 0]
    return F
