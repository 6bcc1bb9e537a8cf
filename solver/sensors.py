"""The sensors: each importance source's direct importance, its adjoint solve, and what it reports.

Per source, the sensor response <S, B>, its adjoint <I, E>, the link error
estimate and, for cameras, the image (by ray casting the leaves, or by a
final gather at each pixel's hit point); the importance and error fields of
the solution.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .cameras import pixel_cell_rays, pixel_means
from .config import TOLERANCES
from .final_gather import edge_cells, gather_at, indirect_at, representatives, smooth_over_surfaces
from .hierarchy import warm_start
from .importance_sources import (Hits, combine_sources, direct_importance, locate,
                                 sensor_hits, trace_leaves)
from .path_gather import gathered_path
from .refinement import link_error, seen_response
from .solution import rgb
from .timing import progress_bar
from .transport import solve_fixed_point

# rays per batch of the edge cells (``edge_values``): bounds their hits' (rays, 3) float64
_EDGE_RAYS = 1 << 18


@dataclass
class Sensors:
    """The importance sources of a solve and what their rays found.

    Attributes
    ----------
    sources : tuple of Camera, CameraPath, ViewVolume or ObjectImportance
    rng, gather_rng, pixel_rng : numpy.random.Generator
        The streams of the sources' random rays (a volume's viewers), of the
        final gather and of the pixels' jitter, apart from each other's and the
        links' (``sampling.streams``).
    hits : list or None
        Per source, its frames (``importance_sources.sensor_hits``), once
        ``direct_fields`` has traced them.
    pass_importance : tuple or None
        Direct importance S (n_l,) and importance I (n_l, c), 1/(sr m^2), of the
        last refinement pass: what ``on_pass`` snapshots show.
    """

    sources: tuple
    rng: np.random.Generator
    gather_rng: np.random.Generator
    pixel_rng: np.random.Generator
    hits: list | None = None
    pass_importance: tuple | None = None


def direct_fields(state):
    """Direct importance S of each source on the current leaves: list of (n_l,) float64.

    Sensor rays are traced once (the first call) and their hits re-located
    in the refined leaves on later calls.
    """
    with state.timer("importance"):
        if state.sensors.hits is None:
            state.sensors.hits = [sensor_edges(state, src, sensor_hits(
                src, state.scene, state.h, state.tris, state.occluders, state.sensors.rng,
                state.config.subpixels, state.sensors.pixel_rng))
                for src in state.sensors.sources]
        return [direct_importance(frames, state.h, state.scene.combine)
                for frames in state.sensors.hits]


def sensor_edges(state, source, frames):
    """A source's frames, each camera frame's emitters' edges measured by more rays
    (``edge_hits``) when its cells are jittered, several a pixel.

    A camera's (a path's) frames are its cameras' pixel rays in order
    (``ImportanceSource.cameras``); other sources have no cameras.
    """
    cameras = list(source.cameras().values())
    if state.config.subpixels == 1 or not cameras:
        return frames
    return [edge_hits(frame, camera, state.h, state.tris, state.occluders,
                      state.E.mean(axis=1), state.config.subpixels, state.sensors.pixel_rng)
            for frame, camera in zip(frames, cameras)]


def edge_hits(frame, camera, h, tris, occluders, emitted, subpixels, rng):
    """A camera frame with the pixels an emitter's edge may cross measured by more rays.

    S gives each leaf the share of the camera's cells that land on it; where
    a light's outline crosses a pixel, its 2 x 2 jittered cells give the
    light a share off by up to a quarter of the pixel. The MGF cube's light,
    7.44 pixels seen edge-on and 53% of the sensor, took 6.75 to 7.5 pixels
    of S, and ``<S, B>`` was 7.1% off the path tracer at one seed. The
    pixels the gathered image measures by more cells
    (``final_gather.edge_cells``, ``sensors.edge_values``) are chosen here
    by the emitted radiance alone, over the image's mean of it: before the
    solve that is what is known, and a light's edge is where a share's error
    is the light's radiance (an edge of reflected light has a contrast near
    the image's mean, and its cells' error is noise of either sign, which
    the sensor's many pixels average). Each such pixel's cells weigh 0 and
    its m x m stratified rays (``cameras.pixel_cell_rays``) ``subpixels^2 /
    m^2`` cells each.

    Parameters
    ----------
    frame : Hits
        The frame's cells (``camera_rays(camera, subpixels)`` order), on leaves.
    camera : Camera
    h : Hierarchy
    tris : SceneTriangles
    occluders : Occluders
    emitted : (n_surfaces,) float64, W/m^2
    subpixels : int
    rng : numpy.random.Generator
        The rays' jitter.

    Returns
    -------
    Hits
        ``frame`` with ``weight`` and ``edge`` set; ``frame`` itself where no
        pixel needs more rays.
    """
    width, height = camera.resolution
    s = subpixels
    node = np.full(frame.n_rays, -1, np.int64)
    node[frame.ray] = frame.node
    surface = np.where(node >= 0, h.surface[np.maximum(node, 0)], -1)
    radiance = np.where(node >= 0, emitted[np.maximum(surface, 0)], 0.0) / np.pi
    m = edge_cells(surface, h.normal[np.maximum(node, 0)], radiance, (height, width), s).ravel()
    pixels = np.flatnonzero(m > s)
    if not len(pixels):
        return frame
    sides = m[pixels]
    pixels = pixels[np.argsort(sides, kind="stable")]
    sides = np.sort(sides)
    rays = [pixel_cell_rays(camera, pixels[sides == k], k, rng) for k in np.unique(sides)]
    leaf, _, points = trace_leaves(h, tris, occluders, *(np.concatenate(r) for r in zip(*rays)))
    seen = leaf >= 0
    weight = np.repeat(s ** 2 / sides.astype(float) ** 2, sides ** 2)[seen]
    row, col = np.divmod(frame.ray, width * s)
    cell_weight = np.where(np.isin((row // s) * width + col // s, pixels), 0.0, 1.0)
    return replace(frame, weight=cell_weight,
                   edge=Hits(leaf[seen], points, frame.n_rays, np.flatnonzero(seen), weight))


def solve_importance(state, T, S, warm=True, rtol=None):
    """Solve the adjoint I = S + bounce_adjoint(I) on the same links.

    Parameters
    ----------
    state : SolverState
    T : Transport
    S : (n_l,) float64
        Direct importance, 1/(sr m^2).
    warm : bool
        Start from the previous pass's combined importance.

    Returns
    -------
    (n_l, c) float64
    """
    S3 = np.repeat(S[:, None], state.rho.shape[1], axis=1)
    x0 = warm_start(state.h, state.I_elements, T.leaves) if warm else None
    with state.timer("solve"):
        I, iterations, residual = solve_fixed_point(
            T.bounce_adjoint, S3, x0, state.config.solve_rtol if rtol is None else rtol,
            state.config.max_iterations)
    state.progress.iterations += iterations
    state.progress.importance_residual = residual
    return I


def add_sensors(solution, state, T, B):
    """Per source: <S, B>, <I, E>, the link error estimate and, for cameras, the image mean.

    With ``config.seen_response``, a camera's or a volume's ``seen`` is its
    response with each seen leaf's radiosity at the points its rays see
    (``refinement.seen_response``); a camera path's frames keep ``<S, B>``
    (``frames_mean``).

    Also the cell fields ``importance`` (combined), ``direct_importance`` and
    ``error`` (the link error each leaf receives, shared by area among the
    leaves under a link's receiver).
    """
    fields = direct_fields(state)
    E_leaf = state.E[state.h.surface[T.leaves]]
    sensors, importance = {}, []
    for src, S, hits in zip(state.sensors.sources, fields, state.sensors.hits):
        I = solve_importance(state, T, S, warm=False)
        importance.append(I)
        per_channel = link_error_channels(state, T, I)
        sensors[src.name] = {
            "type": src.kind, "direct": rgb((T.leaf_area * S) @ B).tolist(),
            "adjoint": rgb((T.leaf_area[:, None] * I * E_leaf).sum(axis=0)).tolist(),
            "error_estimate": rgb(per_channel.sum(axis=0)).tolist()}
        if len(hits) > 1:
            # <S, B> of a camera path is of its frames' combined S; what the path shows is
            # the mean over its frames of each frame's mean radiance
            frames = [(T.leaf_area * frame.density(state.h)) @ B for frame in hits]
            sensors[src.name]["frames_mean"] = rgb(np.mean(frames, axis=0)).tolist()
        if src.makes_image:
            # the pixel rays are the camera's importance rays, already traced
            s = state.config.subpixels
            image = leaf_image(state, T, B, src, hits[0], s)
            sensors[src.name]["image_mean"] = image.mean(axis=(0, 1)).tolist()
            if state.config.final_gather:
                image = gathered_camera(state, T, B, src, hits[0], state.sensors.gather_rng, s)
                sensors[src.name]["gathered"] = image.mean(axis=(0, 1)).tolist()
            solution.images[src.name] = image
        elif state.config.final_gather and len(hits) > 1:
            sensors[src.name].update(gathered_path(state, T, B, src, hits, gathered_at))
        elif state.config.final_gather:
            sensors[src.name]["gathered"] = rgb(gathered_sensor(state, T, B, hits)).tolist()
    for src, hits in zip(state.sensors.sources, state.sensors.hits):
        if state.config.seen_response and len(hits) == 1 and isinstance(hits[0], Hits):
            # after every gather, whose draws from its stream stay those of a solve without it
            with state.timer("seen"):
                sensors[src.name]["seen"] = rgb(seen_response(
                    state.h, state.links, T, B, E_leaf, hits, state.occluders,
                    state.sensors.gather_rng, TOLERANCES.seen_rays)).tolist()
    S_all = combine_sources(fields, state.scene.combine)
    I_all = np.maximum.reduce(importance) if state.scene.combine == "max" else sum(importance)
    attach_importance(solution, state, T, S_all, I_all)
    solution.stats["sensors"] = sensors
    for name, mean in zip(solution.stats["surfaces"],
                          solution.surface_mean(solution.fields["importance"])):
        solution.stats["surfaces"][name]["importance"] = mean.tolist()


def leaf_image(state, T, B, camera, hits, subpixels):
    """(height, width, 3) float64, W/(m^2 sr): B / pi of the leaf each of a camera's cells
    sees, averaged over each pixel's ``subpixels``^2 cells.

    ``hits`` are its cell rays' (``importance_sources.camera_hits``), in the order of
    ``camera_rays(camera, subpixels)``; ``B`` (n_l, c) W/m^2 is on ``T.leaves``.
    """
    return pixel_means(rgb(hits.radiance(state.h, T.leaves, B)), camera, subpixels)


def gathered_camera(state, T, B, camera, hits, rng, subpixels):
    """(height, width, 3) float64, W/(m^2 sr): a camera's image by final gather
    (``gathered_image``), averaged over each pixel's cells; as ``leaf_image``, with
    ``rng`` the final gather's stream. With several cells per pixel, the pixels an edge
    may cross take their surfaces' shares from up to ``TOLERANCES.edge_cells``^2 cells
    (``edge_values``)."""
    width, height = camera.resolution
    cells = gathered_image(state, T, B, hits, (height * subpixels, width * subpixels), rng,
                           subpixels)
    cells = cells.reshape(-1, cells.shape[-1])
    image = pixel_means(rgb(cells), camera, subpixels)
    if subpixels > 1 and len(hits.ray):
        pixels, values = edge_values(state, T, B, camera, hits, cells, rng, subpixels)
        image.reshape(-1, 3)[pixels] = rgb(values)
    return image


def _cell_roots(h, hits):
    """(n_rays,) int64: the root each of a frame's rays sees, -1 for none."""
    root = np.full(hits.n_rays, -1, np.int64)
    root[hits.ray] = h.root[hits.node]
    return root


def edge_values(state, T, B, camera, hits, cells, rng, subpixels):
    """The pixels an edge may cross, from many stratified cells each.

    In a pixel, each face its cells see has one gathered value
    (``final_gather.representatives``); what the cells leave uncertain is how
    much of the pixel each face covers. Where an edge may cross, m x m
    jittered rays through the pixel (``final_gather.edge_cells``,
    ``cameras.pixel_cell_rays``) measure it: each takes the value its face
    has in the pixel, and a face the pixel's cells missed is gathered at one
    of the rays that see it, drawn at random (its reflected light
    unsmoothed: such faces are few and thin).

    Parameters
    ----------
    state : SolverState
    T : Transport
    B : (n_l, c) float64, W/m^2
    camera : Camera
    hits : Hits
        Its cells' (``camera_rays(camera, subpixels)`` order).
    cells : (n_rays, c) float64, W/(m^2 sr)
        The gathered value of each cell (``gathered_image``).
    rng : numpy.random.Generator
        The final gather's stream: the rays' jitter and the draws.
    subpixels : int

    Returns
    -------
    pixels : (p,) int64
        Row-major pixel indices.
    values : (p, c) float64, W/(m^2 sr)
    """
    h, (width, height) = state.h, camera.resolution
    root = _cell_roots(h, hits)
    seen = np.maximum(root, 0)
    m = edge_cells(np.where(root >= 0, h.surface[seen], -1), h.normal[seen], cells.mean(axis=1),
                   (height, width), subpixels).ravel()
    pixels = np.flatnonzero(m > subpixels)
    if not len(pixels):
        return pixels, np.zeros((0, B.shape[1]))
    # each (pixel, root) the cells see, and the value its cells hold
    span = len(h) + 1
    row, col = np.divmod(np.arange(hits.n_rays), width * subpixels)
    pixel = (row // subpixels) * width + col // subpixels
    on = (m[pixel] > subpixels) & (root >= 0)
    known, first = np.unique(pixel[on] * span + root[on] + 1, return_index=True)
    with state.timer("gather"):
        chunks, keys, new = [], [], []
        for chunk in _by_cells(pixels, m[pixels]):
            cells_side = m[chunk[0]]
            ray_root, _, points = trace_leaves(h, state.tris, state.occluders,
                                               *pixel_cell_rays(camera, chunk, cells_side, rng),
                                               descend=False)
            hit = ray_root >= 0
            key = np.where(hit, np.repeat(chunk, cells_side ** 2) * span + ray_root + 1, -1)
            chunks.append(chunk)
            keys.append(key.reshape(len(chunk), -1))
            missed = ~np.isin(key[hit], known)
            new.append((key[hit][missed], ray_root[hit][missed], points[missed]))
        key, new_root, points = (np.concatenate(a) for a in zip(*new))
        # a face the cells missed: gathered at one of its rays, drawn at random
        order = rng.permutation(len(key))
        added, at = np.unique(key[order], return_index=True)
        at = order[at]
        gathered = (gathered_at(state, T, B, locate(h, new_root[at], points[at]), points[at], rng)
                    if len(at) else np.zeros((0, B.shape[1])))
    known = np.concatenate([known, added])
    value = np.concatenate([cells[on][first], gathered])[np.argsort(known)]
    known = np.sort(known)

    def mean(key):
        # a ray that sees nothing is black
        found = np.minimum(np.searchsorted(known, key), len(known) - 1)
        return np.where((key >= 0)[..., None], value[found], 0.0).mean(axis=1)
    return np.concatenate(chunks), np.concatenate([mean(k) for k in keys])


def _by_cells(pixels, m):
    """The pixels in batches of one cell count each, of at most ``_EDGE_RAYS`` rays."""
    for count in np.unique(m):
        group = pixels[m == count]
        yield from np.array_split(group, max(1, len(group) * count ** 2 // _EDGE_RAYS))


def gathered_image(state, T, B, hits, shape, rng, subpixels):
    """(H, W, c) float64, W/(m^2 sr): a camera's radiance by final gather, per ray cell.

    ``gathered_at`` one cell per root each pixel sees, for the cells of the pixel
    that see it (``final_gather.representatives``), the reflected light
    smoothed over each surface in the image (``on_pixels``); the random draws
    from ``rng``; ``subpixels`` cells per pixel side.
    """
    h, s = state.h, subpixels
    with state.timer("gather"):
        if not len(hits.ray):
            return np.zeros((*shape, B.shape[1]))
        seen = np.full(hits.n_rays, -1, np.int64)
        seen[hits.ray] = np.arange(len(hits.ray))
        root = _cell_roots(h, hits)
        stand = seen[representatives(root, (shape[0] // s, shape[1] // s), s, rng)[hits.ray]]
        at, take = np.unique(stand, return_inverse=True)
        # a view's hits are on their roots: only the cells gathered need their leaf
        leaf = locate(h, hits.node[at], hits.points[at])

        def smooth(H, distance):
            # smoothed over the seen cells, read back at the cells gathered
            return on_pixels(hits, H[take], shape, h.surface[hits.node], h.normal[hits.node],
                             max(1, s // 2), TOLERANCES.gather_reach * distance[take]
                             if state.config.corner_gather else None)[at]
        image = np.zeros((hits.n_rays, B.shape[1]))
        image[hits.ray] = gathered_at(state, T, B, leaf, hits.points[at], rng, smooth)[take]
        return image.reshape(*shape, -1)


def gathered_sensor(state, T, B, hits):
    """(c,) float64, W/(m^2 sr): a volume's or an object's sensor by final gather.

    The mean of the radiance ``gathered_at`` the points of its one frame
    (``sensor_points``): a volume's over its rays at their hit points
    (misses black); an object's over ``config.object_points`` points
    stratified over its area (``importance_sources.object_points``).
    Gathered at leaf level, an object's sensor takes each source's mean
    radiosity, where it sees the parts it sees: the museum's sculpture
    gathered 4-5% too little (17% too little of the floor's light, whose
    parts it sees are brighter than the floor's mean, and the pedestal's
    light through near cluster links or no link). A camera path's is
    ``path_gather.gathered_path``'s, at a sample of its frames' cells.
    """
    with state.timer("gather"):
        leaf, x, n = hits[0].sensor_points(state.h, state.config.object_points,
                                           state.sensors.gather_rng)
        return gathered_at(state, T, B, leaf, x, state.sensors.gather_rng).sum(axis=0) / n


def gathered_at(state, T, B, leaf, x, rng, smooth=None):
    """(k, c) float64, W/(m^2 sr): the radiance of points on leaves by final gather.

    The emitted light comes over the links (``final_gather.gather_at``), the
    light the leaves reflect by rays into them (``final_gather.indirect_at``,
    then ``smooth``, when given), unless ``config.indirect_rays`` is 0. With
    ``config.corner_gather``, a ray that lands near its origin on the scale of
    the leaf it hits takes the radiosity of its hit point, not the leaf's
    mean: the direct part gathered there over the emitters' links (as at the
    points themselves), the reflected part by ``config.near_rays`` rays into
    the leaves (``_near_hits``).

    Parameters
    ----------
    state : SolverState
    T : Transport
    B : (n_l, c) float64, W/m^2
    leaf : (k,) int64
        The leaf under each point.
    x : (k, 3) float64, m
    rng : numpy.random.Generator
        The final gather's stream.
    smooth : callable, optional
        ``smooth(H, distance)`` -> (k, c): applied to the reflected irradiance
        H (k, c), with the harmonic mean distance (k,) m of each point's rays
        (``final_gather.indirect_at``), which bounds the smoothing with
        ``config.corner_gather``.

    Returns
    -------
    (k, c) float64, W/(m^2 sr)
        Shown as it goes by a "final gather" bar (``config.progress``) counting
        each point once per stage (the links, then the reflected light's rays).
    """
    config, h = state.config, state.h
    row = np.searchsorted(T.leaves, leaf)
    E = state.E[h.surface[T.leaves]]
    # each point once over the links, and once more by rays for the reflected light
    stages = 2 if config.indirect_rays else 1

    near = (_near_hits(state, T, B, E, rng) if config.corner_gather and config.indirect_rays
            else None)
    with progress_bar(config.progress, stages * len(x), "final gather", "point") as bar:
        H = gather_at(h, state.links, T, E if config.indirect_rays else B, leaf, x,
                      state.occluders, rng, config.gather_rays,
                      cluster_points=config.indirect_rays > 0, progress=bar.update)
        if config.indirect_rays:
            reflected, distance = indirect_at(h, state.tris, state.occluders, B - E, T.leaves,
                                              x, h.normal[leaf], rng, config.indirect_rays,
                                              near, progress=bar.update)
            H += reflected if smooth is None else smooth(reflected, distance)
    return (E[row] + T.rho[row] * H) / np.pi


def _near_hits(state, T, B, E, rng):
    """The ``near`` of ``final_gather.indirect_at``: the reflected radiosity at the points
    its rays hit near their start, gathered as a level of its own.

    At each hit point the direct part is gathered over the emitters' links; the
    reflected part by ``config.near_rays`` rays from it into the leaves, whose own near
    hits take their direct light at their points and the leaf's mean for the rest (with
    no ``near_rays`` the hit point takes that). A near hit's rays land near again: the
    strip of a wall under a ceiling sees the strip of the ceiling beside it, as dark as
    itself (the MGF cube's block spread at seeds 0-2 with the leaves' means there 2.03,
    2.04, 2.14x, one level of rays 1.76, 1.67, 1.89x, its near hits' direct light too
    1.67, 1.62, 1.68x).

    Parameters
    ----------
    state : SolverState
    T : Transport
    B, E : (n_l, c) float64, W/m^2
        Radiosity and emission of the leaves ``T.leaves``.
    rng : numpy.random.Generator
        The final gather's stream.

    Returns
    -------
    callable
        ``near(leaf, y)``: leaves (m,) int64 and points on them (m, 3) float64, m, to
        the reflected radiosity there, (m, c) float64, W/m^2.
    """
    config, h = state.config, state.h
    mean = T.irradiance(B - E)

    def level(rays):
        def near(hit, y):
            at = np.searchsorted(T.leaves, hit)
            reflected = (indirect_at(h, state.tris, state.occluders, B - E, T.leaves, y,
                                     h.normal[hit], rng, rays, level(0))[0]
                         if rays else mean[at])
            return T.rho[at] * (gather_at(h, state.links, T, E, hit, y, state.occluders, rng,
                                          config.gather_rays, cluster_points=True) + reflected)
        return near
    return level(config.near_rays)


def on_pixels(hits, H, shape, surface, normal, stride=1, reach=None):
    """``H`` (k, c) at a camera's hit points, smoothed over each surface in its image.

    The smoothing runs on every ``stride``-th cell of each row and column,
    each cell then reading the one of its block when that sees the same
    surface the same way (else keeping its own value): the box's cost grows
    with the cells and its radius in cells, the cube of the cells per pixel
    side, and 2 x 2 cells a pixel smooth the pixel-scale noise as well as
    more (the gallery's walk at 8 x 8 cells: 23 s of a 37 s gather at stride
    1). ``reach`` (k,) m, optional: how far from its hit point each value may
    be averaged (``final_gather.smooth_over_surfaces``).
    """
    def image(values, empty):
        out = np.full((hits.n_rays, *values.shape[1:]), empty, values.dtype)
        out[hits.ray] = values
        return out.reshape(*shape, *values.shape[1:])
    key, n, values = image(surface, -1), image(normal, 0.0), image(H, 0.0)
    coarse = (slice(None, None, stride), slice(None, None, stride))
    far = None if reach is None else image(reach, np.inf)[coarse]
    smooth = smooth_over_surfaces(values[coarse], key[coarse], n[coarse],
                                  max(1, round(TOLERANCES.gather_blur * shape[1] / stride)),
                                  image(hits.points, 0.0)[coarse], far)
    block = np.ix_(np.arange(shape[0]) // stride, np.arange(shape[1]) // stride)
    alike = (key[coarse][block] == key) & (n[coarse][block] == n).all(axis=-1)
    smooth = np.where(alike[..., None], smooth[block], values)
    return smooth.reshape(-1, H.shape[1])[hits.ray]


def attach_importance(solution, state, T, S, I):
    """The cell fields ``importance``, ``direct_importance`` and ``error`` of a solution.

    ``error`` is the link error each leaf receives, shared by area among the
    leaves under a link's receiver; ``solution.link_error`` keeps it per link.

    Parameters
    ----------
    solution : Solution
    state : SolverState
    T : Transport
    S : (n_l,) float64, 1/(sr m^2)
    I : (n_l, c) float64, 1/(sr m^2)
    """
    error = link_error_channels(state, T, I).mean(axis=1)
    density = np.bincount(state.links.receiver, error, minlength=len(state.h)) / state.h.area
    solution.fields.update(importance=rgb(I), direct_importance=S,
                           error=T.P @ density * T.leaf_area)
    solution.link_error = error


def link_error_channels(state, T, I):
    """(L, c) float64: e_ij = A_i I_i rho_i dF_ij B_j per channel, with the config's oracle."""
    return link_error(state.h, state.links, T, state.B_elements, T.pull(I),
                      oracle=state.config.oracle)
