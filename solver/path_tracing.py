"""Path-traced references for every kind of sensor, independent of any element or link.

A radiosity sensor is the mean radiance B / pi it sees: along a camera's
pixel rays, a path's frames, an audience's viewer rays, or over an object's
area. Tracing on from those rays (or points) into diffuse paths (Kajiya
1986) estimates the same quantity for the exact B of the scene's rendering
equation, with no subdivision, form factor or clustering in it: the truth
the hierarchical solutions converge to, with a standard error that says how
close the estimate is. The scene model is the solver's: Lambertian
reflectance ``rho`` and emission ``E``, one-sided surfaces black and opaque
from behind, two-sided ones reflecting and emitting on both sides.

Each vertex of a path adds the light of one point drawn on the emitters
(next-event estimation), and an emitter its cosine-sampled continuation
hits adds its own; the two are weighted by the balance heuristic (Veach and
Guibas 1995). Without it the 1/r^2 of a point drawn on an emitter next to
the vertex (a lit wall beside an emitting one, every corner of a furnace)
gives the estimate an infinite variance. Paths end by Russian roulette on
their throughput.

One function per kind of sensor: ``trace_sensor`` (a camera),
``trace_path`` (a camera path: the mean of its frames), ``trace_volume``
(an audience: the viewers the solver draws with the same seed) and
``trace_object`` (an object: B = E + rho H at points drawn uniformly over its
area, H the path-traced irradiance); ``trace_source`` picks the one for a
source.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import geometry
from .cameras import camera_rays, path_cameras
from .errors import SceneError
from .hierarchy import roots_from_scene
from .prepare import prepare_scene
from .sampling import streams
from .scene import materials
from .visibility import Occluders

# Bounces before Russian roulette starts; after it a path survives with
# probability min(1, max_c throughput_c), which keeps the estimator unbiased.
_ROULETTE_AFTER = 3
# paths traced at once: bounds the (paths, c) arrays of a batch (~1 kB a path at its peak)
_BATCH_PATHS = 1 << 19
# Each root is cut into 4**_CELL_LEVEL cells for stratifying points in area
# (``_area_points``): 64 strata on a one-quad wall.
_CELL_LEVEL = 3


@dataclass(frozen=True)
class TracedSensor:
    """A path-traced sensor value.

    Attributes
    ----------
    mean : (c,) float64, W/(m^2 sr)
        The sensor's mean radiance: over its rays (misses and backs black),
        or over an object's area.
    stderr : (c,) float64, W/(m^2 sr)
        Its standard error (stratified by ray where the rays are fixed).
    image : (N, c) float64, W/(m^2 sr)
        Mean radiance per ray (per pixel for a camera, in ``camera_rays``
        order; frame after frame for a path; one row, the mean, for an
        object).
    image_stderr : (N, c) float64, W/(m^2 sr)
        The standard error of each row of ``image``: the reference image's
        own noise.
    paths : int
    rays : int
        Intersection and shadow rays cast.
    """

    mean: np.ndarray
    stderr: np.ndarray
    image: np.ndarray
    image_stderr: np.ndarray
    paths: int
    rays: int


@dataclass(frozen=True)
class _Emitters:
    """Emitting triangle sides, drawn in proportion to their power.

    Attributes
    ----------
    triangles : (k, 3, 3) float64, m
    root : (k,) int64
        The root whose side emits (the front's, or a two-sided surface's
        reversed copy): its normal and emission are the side's.
    probability : (k,) float64
        Of drawing each, proportional to area * mean(E).
    density : (r,) float64, 1/m^2
        Area density of the points drawn on each root: mean(E) over the
        total power, the same on every triangle of a root (0 where it does
        not emit).
    """

    triangles: np.ndarray
    root: np.ndarray
    probability: np.ndarray
    density: np.ndarray

    @classmethod
    def of(cls, h, tris, E):
        tri = np.concatenate([np.arange(len(tris.front))] * 2)
        root = np.concatenate([tris.front, tris.back])
        emits = (root >= 0) & (E[np.maximum(root, 0)].max(axis=1) > 0)
        tri, root = tri[emits], root[emits]
        t = tris.triangles[tri]
        area = 0.5 * np.linalg.norm(geometry.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]),
                                    axis=1)
        total = (area * E[root].mean(axis=1)).sum()
        density = E.mean(axis=1) / total
        return cls(t, root, area * density[root], density)

    def sample(self, rng, n):
        """n points on the emitters: index (n,) int64, points (n, 3) float64, m."""
        k = np.minimum(np.searchsorted(np.cumsum(self.probability), rng.random(n)),
                       len(self.probability) - 1)
        u, v = rng.random((2, n))
        flip = u + v > 1
        u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
        t = self.triangles[k]
        return k, t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


@dataclass(frozen=True)
class _Tracer:
    """The scene as the path tracer sees it: roots, occluders, materials, emitters.

    Attributes
    ----------
    prepared : Scene
        The scene as the solver prepares it (``prepare.prepare_scene``).
    h : Hierarchy
        Roots only.
    tris : SceneTriangles
    occluders : Occluders
    rho, E : (r, c) float64
        Per root (E in W/m^2).
    emitters : _Emitters or None
        None when nothing emits.
    """

    prepared: object
    h: object
    tris: object
    occluders: Occluders
    rho: np.ndarray
    E: np.ndarray
    emitters: _Emitters | None

    @classmethod
    def of(cls, scene):
        """The tracer of ``scene``, prepared as the solver prepares it."""
        prepared, _ = prepare_scene(scene)
        h, tris = roots_from_scene(prepared)
        rho, E = (m[h.surface] for m in materials(prepared, grey_channels=False))
        return cls(prepared, h, tris, Occluders(tris.triangles), rho, E,
                   _Emitters.of(h, tris, E) if E.any() else None)

    @property
    def rays(self):
        """Intersection and shadow rays cast so far: int."""
        return self.occluders.rays + self.occluders.sensor_rays

    def along(self, origin, direction, rng, max_bounces):
        """(N, c) float64, W/(m^2 sr): one path's radiance along each ray (N, 3) float64."""
        v = _next_vertex(self.occluders, self.tris, self.h.normal, self.rho, self.E,
                         origin, direction)
        return self.walk(v, len(origin), rng, max_bounces)

    def irradiance(self, root, x, rng, max_bounces):
        """(k, c) float64, W/m^2: one path's estimate of the irradiance at each point.

        Parameters
        ----------
        root : (k,) int64
            The root each point lies on: its front is the hemisphere the
            irradiance comes from.
        x : (k, 3) float64, m
        rng : numpy.random.Generator
        max_bounces : int
        """
        shape = (len(x), self.rho.shape[1])
        # a vertex of reflectance 1 that emits nothing sends H / pi
        v = _Vertex.on(self.h, root, x, np.ones(shape), np.zeros(shape))
        return np.pi * self.walk(v, len(x), rng, max_bounces)

    def walk(self, v, n, rng, max_bounces):
        """(n, c) float64, W/(m^2 sr): radiance leaving the vertices ``v`` towards
        where they were seen from, row ``v.ray`` each, one path per vertex (0 for
        the rows no vertex has).

        The first vertex was not sampled by a bounce: its emission counts whole.
        """
        occluders, normal, emitters = self.occluders, self.h.normal, self.emitters
        L = np.zeros((n, self.rho.shape[1]))
        path, beta = v.ray, np.ones((len(v.ray), self.rho.shape[1]))
        p_bounce = np.full(len(path), np.inf)
        for bounce in range(max_bounces):
            if emitters is not None:
                # what the last bounce's ray found itself, against drawing that point
                p_light = emitters.density[v.root] * v.t ** 2 / v.cos
                L[path] += beta * v.E / np.pi / (1.0 + p_light / p_bounce)[:, None]
                # the last vertex a cap allows has no continuation to share its direct light
                last = bounce == max_bounces - 1
                L[path] += beta * v.rho / np.pi * _direct(occluders, emitters, normal, self.E,
                                                            v.x, v.n, rng, shared=not last)
            elif bounce == 0:
                L[path] += beta * v.E / np.pi
            beta = beta * v.rho
            survive = beta.max(axis=1) > 0
            if bounce >= _ROULETTE_AFTER:
                q = np.minimum(beta.max(axis=1), 1.0)
                survive &= rng.random(len(path)) < q
                beta = beta / np.where(q > 0, q, 1.0)[:, None]
            if bounce == max_bounces - 1 or not survive.any():
                break
            path, beta, x, n_x = path[survive], beta[survive], v.x[survive], v.n[survive]
            direction = geometry.cosine_directions(rng, n_x)
            v = _next_vertex(occluders, self.tris, normal, self.rho, self.E,
                             x + occluders.offset * n_x, direction)
            path, beta = path[v.ray], beta[v.ray]
            p_bounce = np.einsum("ij,ij->i", direction[v.ray], n_x[v.ray]) / np.pi
        return L


def _stratified(draw, rays, samples):
    """Mean radiance over fixed rays of ``samples`` paths each, and its stratified error.

    Parameters
    ----------
    draw : callable
        ``draw(k)`` traces k more paths along each ray: (rays, k, c) float64,
        W/(m^2 sr). Called for batches of at most ``_BATCH_PATHS`` paths.
    rays, samples : int

    Returns
    -------
    mean, stderr : (c,) float64, W/(m^2 sr)
        Over the rays; the error from the spread of each ray's samples (the
        rays are fixed: a stratified estimate).
    per_ray, per_ray_stderr : (rays, c) float64, W/(m^2 sr)
    """
    batch = max(1, min(samples, _BATCH_PATHS // max(rays, 1)))
    total = square = 0.0
    for done in range(0, samples, batch):
        L = draw(min(batch, samples - done))
        total, square = total + L.sum(axis=1), square + (L ** 2).sum(axis=1)
    per_ray = total / samples
    spread = (np.maximum(square - samples * per_ray ** 2, 0.0) / (samples - 1) if samples > 1
              else np.full_like(per_ray, np.nan))
    return (per_ray.mean(axis=0), np.sqrt(spread.mean(axis=0) / (rays * samples)), per_ray,
            np.sqrt(spread / samples))


def _over_pixels(tracer, camera, samples, rng, max_bounces):
    """``_stratified`` over a camera's pixels, each sample through a uniform point of its
    pixel: the pixel's area integral, as the solver's ``subpixels`` approach it."""
    width, height = camera.resolution

    def draw(k):
        origin, direction = camera_rays(camera, jitter=rng.random((2, k, height, width)))
        L = tracer.along(origin, direction, rng, max_bounces)
        return L.reshape(k, width * height, -1).swapaxes(0, 1)
    return _stratified(draw, width * height, samples)


def trace_sensor(scene, camera, samples=64, seed=0, max_bounces=100):
    """Path-trace the mean radiance a camera's pixel rays see.

    Parameters
    ----------
    scene : Scene
        Prepared here as the solver prepares it.
    camera : Camera
        Its pixels are the solver's (``camera_rays``); each path starts
        through a uniform point of its pixel, so that the estimate is of the
        pixels' areas, which the solver's ``subpixels`` integrate.
    samples : int
        Paths per pixel.
    seed : int
    max_bounces : int
        Hard cap on a path's length (Russian roulette ends nearly all sooner).

    Returns
    -------
    TracedSensor

    Examples
    --------
    >>> from solver import load_scene
    >>> scene = load_scene("data/cornell.toml")                    # doctest: +SKIP
    >>> trace_sensor(scene, scene.importance[0], samples=16).mean  # doctest: +SKIP
    array([...])
    """
    tracer = _Tracer.of(scene)
    estimate = _over_pixels(tracer, camera, samples, np.random.default_rng(seed), max_bounces)
    return TracedSensor(*estimate, len(estimate[2]) * samples, tracer.rays)


def trace_path(scene, path, samples=64, seed=0, max_bounces=100):
    """Path-trace a camera path's sensor: the mean over its frames of each frame's.

    Parameters
    ----------
    scene : Scene
    path : CameraPath
        Its frames are the solver's (``cameras.path_cameras``).
    samples, seed, max_bounces
        As for ``trace_sensor``; per pixel ray of every frame.

    Returns
    -------
    TracedSensor
        ``image`` (frames * N, c), frame after frame; the frames are traced
        one at a time (memory stays at one frame's paths).

    Examples
    --------
    >>> trace_path(scene, path, samples=4).stderr  # doctest: +SKIP
    """
    tracer, rng = _Tracer.of(scene), np.random.default_rng(seed)
    frames = [_over_pixels(tracer, c, samples, rng, max_bounces) for c in path_cameras(path)]
    mean = np.mean([f[0] for f in frames], axis=0)
    stderr = np.sqrt(np.sum([f[1] ** 2 for f in frames], axis=0)) / len(frames)
    image, image_stderr = (np.concatenate([f[k] for f in frames]) for k in (2, 3))
    return TracedSensor(mean, stderr, image, image_stderr, len(image) * samples, tracer.rays)


def trace_volume(scene, volume, samples=16, seed=0, max_bounces=100):
    """Path-trace an audience volume's sensor over the solver's viewers.

    Parameters
    ----------
    scene : Scene
    volume : ViewVolume
    samples : int
        Paths per viewer ray.
    seed : int
        The solver's seed: the viewers are those a solve of this one source
        with that seed draws (``ViewVolume.rays`` on the sensors' stream of
        ``sampling.streams(seed)``), so that the reference is of the same
        sensor; the paths take another stream of the same seed.
    max_bounces : int

    Returns
    -------
    TracedSensor
        The error is over the paths for these viewers (other viewers are
        another sensor: a volume's S is itself a sample).

    Examples
    --------
    >>> trace_volume(scene, volume, samples=4, seed=1).mean  # doctest: +SKIP
    """
    tracer, rng = _Tracer.of(scene), np.random.default_rng([seed, 2])
    origin, direction = volume.rays(streams(seed)[1])

    def draw(k):
        L = tracer.along(np.repeat(origin, k, axis=0), np.repeat(direction, k, axis=0), rng,
                         max_bounces)
        return L.reshape(len(origin), k, -1)
    estimate = _stratified(draw, len(origin), samples)
    return TracedSensor(*estimate, len(origin) * samples, tracer.rays)


def trace_object(scene, obj, points=65536, seed=0, max_bounces=100):
    """Path-trace an object's sensor: its mean radiosity over pi, B = E + rho H.

    Parameters
    ----------
    scene : Scene
    obj : ObjectImportance
        Both sides of a two-sided surface count, each by its area, as the
        solver's object importance weights them.
    points : int
        Points drawn uniformly over the object's area, one path each: the
        path from a point estimates rho H / pi there (H its irradiance).
    seed : int
    max_bounces : int

    Returns
    -------
    TracedSensor
        ``image`` (1, c) is the mean: the points are independent draws over
        the whole object, the error their spread over sqrt(points).

    Raises
    ------
    SceneError
        A name that is no surface of the scene.

    Examples
    --------
    >>> trace_object(scene, scene.importance[0], points=4096).mean  # doctest: +SKIP
    """
    tracer, rng = _Tracer.of(scene), np.random.default_rng(seed)
    h = tracer.h
    roots = np.flatnonzero(np.isin(h.surface, _surface_indices(scene, obj)))
    weight = np.cumsum(h.area[roots])

    def draw(k):
        root = roots[np.minimum(np.searchsorted(weight, rng.random(k) * weight[-1]),
                                len(roots) - 1)]
        x = geometry.random_points(h.vertices, 1, rng, index=root)[:, 0]
        v = _Vertex.on(h, root, x, tracer.rho[root], tracer.E[root])
        return tracer.walk(v, k, rng, max_bounces)[None]
    estimate = _stratified(draw, 1, points)
    return TracedSensor(*estimate, points, tracer.rays)


def _surface_indices(scene, obj):
    """(k,) int64: the scene surfaces an object names; a SceneError for an unknown name."""
    names = [s.name for s in scene.surfaces]
    for name in obj.surfaces:
        if name not in names:
            raise SceneError(scene.path, f"the scene has no surface {name!r}",
                             where=f"importance {obj.name!r}", field="surfaces")
    return np.array([names.index(name) for name in obj.surfaces], np.int64)


#: The tracer of each kind of importance source, by its ``kind``.
TRACERS = {"camera": trace_sensor, "path": trace_path, "volume": trace_volume,
           "object": trace_object}


def trace_source(scene, source, seed=0, **settings):
    """Path-trace any importance source's sensor with the function of its kind.

    Parameters
    ----------
    scene : Scene
    source : Camera, CameraPath, ViewVolume or ObjectImportance
    seed : int
    **settings
        ``samples`` (paths per ray) for the ray sensors, ``points`` for an
        object; ``max_bounces``.

    Returns
    -------
    TracedSensor

    Raises
    ------
    ValueError
        A kind of source no tracer is written for.
    """
    if source.kind not in TRACERS:
        raise ValueError(f"no path tracer for importance sources of kind {source.kind!r}")
    return TRACERS[source.kind](scene, source, seed=seed, **settings)


@dataclass(frozen=True)
class _Vertex:
    """Where rays first hit a side that reflects or emits (the other rays end).

    Attributes
    ----------
    ray : (k,) int64
        Which of the rays cast.
    root : (k,) int64
        The root whose side is hit (``SceneTriangles.seen_root``).
    x : (k, 3) float64, m
    n : (k, 3) float64
        Normal of the side hit (towards the ray's origin).
    t : (k,) float64, m
        Distance along the ray.
    cos : (k,) float64
        Cosine between the ray and the normal, > 0.
    rho, E : (k, c) float64
    """

    ray: np.ndarray
    root: np.ndarray
    x: np.ndarray
    n: np.ndarray
    t: np.ndarray
    cos: np.ndarray
    rho: np.ndarray
    E: np.ndarray

    @classmethod
    def on(cls, h, root, x, rho, E):
        """Points ``x`` (k, 3) on the fronts of roots ``root`` (k,) as the first vertices
        of paths (row i of the paths is point i), with their ``rho`` and ``E`` (k, c)."""
        k = len(x)
        return cls(np.arange(k), root, x, h.normal[root], np.zeros(k), np.ones(k), rho, E)


def _next_vertex(occluders, tris, normal, rho, E, origin, direction):
    """The ``_Vertex`` of rays (origin, direction): (N, 3) float64.

    ``normal`` (r, 3), ``rho`` and ``E`` (r, c) are the roots'.
    """
    prim, t = occluders.first_hits(origin, direction)
    ray = np.flatnonzero(prim >= 0)
    root = tris.seen_root(prim[ray], direction[ray])
    ray, root = ray[root >= 0], root[root >= 0]
    n = normal[root]
    cos = -np.einsum("ij,ij->i", direction[ray], n)
    x = origin[ray] + t[ray, None] * direction[ray]
    return _Vertex(ray, root, x, n, t[ray], np.maximum(cos, 1e-300), rho[root], E[root])


def _direct(occluders, emitters, normal, E, x, n, rng, shared=True):
    """(k, c) float64: the emitters' share of the irradiance at x, light-sampled.

    One point y drawn by ``emitters.sample`` and one shadow ray estimate
    the integral of L_e cos_x over the solid angle, L_e = E_y / pi; weighted
    by the balance heuristic against the cosine sampling of the next bounce,
    each sample gives L_e cos_x / (p_light + p_bounce), both densities per
    unit solid angle: at most pi L_e, however close y lies. Not ``shared``
    (no bounce follows), p_bounce is left out: L_e cos_x / p_light.
    ``normal`` (r, 3) and ``E`` (r, c) are the roots'.
    """
    k, y = emitters.sample(rng, len(x))
    root = emitters.root[k]
    d = y - x
    r2 = np.einsum("ij,ij->i", d, d)
    r = np.sqrt(np.maximum(r2, 1e-300))
    cos_x = np.einsum("ij,ij->i", d, n) / r
    cos_y = -np.einsum("ij,ij->i", d, normal[root]) / r
    faces = np.flatnonzero((cos_x > 0) & (cos_y > 0))
    clear = occluders.segments_clear(x[faces], y[faces], n[faces], normal[root[faces]])
    lit = faces[clear]
    p_light = emitters.density[root[lit]] * r2[lit] / cos_y[lit]
    p_bounce = cos_x[lit] / np.pi if shared else 0.0
    H = np.zeros((len(x), E.shape[1]))
    H[lit] = E[root[lit]] / np.pi * (cos_x[lit] / (p_light + p_bounce))[:, None]
    return H


@dataclass(frozen=True)
class TracedSurfaces:
    """Path-traced mean irradiance over each surface of a scene.

    Attributes
    ----------
    names : tuple of str
    H : (s, c) float64, W/m^2
        Mean irradiance over area-stratified points on each surface (both
        sides of a two-sided one), from every direction: emitters, reflected
        light, nothing from the sky.
    stderr : (s, c) float64, W/m^2
        Its standard error, over points and paths alike (``_stratified_stderr``).
    B : (s, c) float64, W/m^2
        ``E + rho H``: the mean radiosity the irradiance gives.
    points : int
        Per surface.
    rays : int
        Intersection and shadow rays cast.
    """

    names: tuple
    H: np.ndarray
    stderr: np.ndarray
    B: np.ndarray
    points: int
    rays: int


def trace_surfaces(scene, points=1024, samples=4, seed=0, max_bounces=100):
    """Path-trace the mean irradiance over every surface, at area-sampled points.

    Each point starts ``samples`` paths as if it were a vertex of
    reflectance 1: its next-event estimate and the light its cosine-sampled
    continuation finds are the irradiance, to within pi. Points are drawn
    one per stratum of equal area over the surface's faces, so the plain mean
    over points estimates the area mean.

    Parameters
    ----------
    scene : Scene
        Prepared here as the solver prepares it.
    points : int
        Points per surface (even), stratified in area (``_area_points``).
    samples : int
        Paths per point.
    seed : int
    max_bounces : int

    Returns
    -------
    TracedSurfaces

    Examples
    --------
    >>> from solver import load_scene
    >>> traced = trace_surfaces(load_scene("data/cornell.toml"), points=256)  # doctest: +SKIP
    >>> dict(zip(traced.names, traced.H[:, 0]))                               # doctest: +SKIP
    """
    if points < 2 or points % 2:
        raise ValueError(f"points must be even and at least 2, not {points}")
    tracer, rng = _Tracer.of(scene), np.random.default_rng(seed)
    root, x = _area_points(tracer.h, points, rng)
    H = tracer.irradiance(np.repeat(root, samples), np.repeat(x, samples, axis=0), rng,
                          max_bounces)
    # one value per point: its paths' mean, so the spread counts points and paths alike
    per_point = H.reshape(-1, samples, H.shape[1]).mean(axis=1)
    mean = per_point.reshape(-1, points, H.shape[1]).mean(axis=1)
    stderr = _stratified_stderr(per_point, points)
    rho_s, E_s = materials(tracer.prepared, grey_channels=False)
    return TracedSurfaces(tuple(s.name for s in tracer.prepared.surfaces), mean, stderr,
                          E_s + rho_s * mean, points, tracer.rays)


def _area_points(h, count, rng):
    """``count`` points per surface, stratified in area over its roots' cells.

    The roots are cut into ``4**_CELL_LEVEL`` cells each (``geometry.quadrature``,
    whose order of cells follows the quadtree, so that consecutive cells are
    neighbours), and the surface's cumulative cell area into ``count`` equal
    strata, one point in each: consecutive points are neighbours in area.

    Returns
    -------
    root : (s * count,) int64
        The root each point lies on, surface by surface, stratum by stratum.
    x : (s * count, 3) float64, m
    """
    roots = np.argsort(h.surface, kind="stable")
    _, weight, cells = geometry.quadrature(h.vertices[roots], h.is_tri[roots], _CELL_LEVEL)
    k = weight.shape[1]
    owner = np.repeat(roots, k)
    surface = h.surface[owner]
    cumulative = np.cumsum((h.area[roots, None] * weight).ravel())
    n_s = surface.max() + 1
    start = np.searchsorted(surface, np.arange(n_s))
    end = np.searchsorted(surface, np.arange(n_s), side="right")
    low = np.where(start > 0, cumulative[np.maximum(start - 1, 0)], 0.0)
    u = (np.arange(count) + rng.random((n_s, count))) / count
    wanted = low[:, None] + u * (cumulative[end - 1] - low)[:, None]
    cell = np.minimum(np.searchsorted(cumulative, wanted.ravel()), len(owner) - 1)
    flat = cells.reshape(-1, 4, 3)
    x = geometry.random_points(flat, 1, rng, index=cell)[:, 0]
    return owner[cell], x


def _stratified_stderr(y, count):
    """(s, c) float64: the standard error of the mean of each surface's ``count``
    stratified values y (s * count, c), from the differences of neighbouring
    strata taken in pairs (collapsed strata: an upper bound on the variance)."""
    y = y.reshape(-1, count // 2, 2, y.shape[1])
    return np.sqrt(((y[:, :, 0] - y[:, :, 1]) ** 2).sum(axis=1)) / count
