"""A path-traced reference for camera sensors, independent of any element or link.

A radiosity sensor is the mean radiance B / pi seen along a camera's pixel
rays. Tracing those rays on into diffuse paths (Kajiya 1986) estimates the
same quantity for the exact B of the scene's rendering equation, with no
subdivision, form factor or clustering in it: the truth the hierarchical
solutions converge to, with a standard error that says how close the
estimate is. The scene model is the solver's: Lambertian reflectance
``rho`` and emission ``E``, one-sided surfaces black and opaque from behind,
two-sided ones reflecting and emitting on both sides.

Each vertex of a path adds the light of one point drawn on the emitters
(next-event estimation), and an emitter its cosine-sampled continuation
hits adds its own; the two are weighted by the balance heuristic (Veach and
Guibas 1995). Without it the 1/r^2 of a point drawn on an emitter next to
the vertex (a lit wall beside an emitting one, every corner of a furnace)
gives the estimate an infinite variance. Paths end by Russian roulette on
their throughput.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import geometry
from .cameras import camera_rays
from .hierarchy import roots_from_scene
from .prepare import prepare_scene
from .scene import materials
from .visibility import Occluders

# Bounces before Russian roulette starts; after it a path survives with
# probability min(1, max_c throughput_c), which keeps the estimator unbiased.
_ROULETTE_AFTER = 3
# Each root is cut into 4**_CELL_LEVEL cells for stratifying points in area
# (``_area_points``): 64 strata on a one-quad wall.
_CELL_LEVEL = 3


@dataclass(frozen=True)
class TracedSensor:
    """A path-traced sensor value.

    Attributes
    ----------
    mean : (c,) float64, W/(m^2 sr)
        Mean radiance over the camera's pixel rays, misses and backs black.
    stderr : (c,) float64, W/(m^2 sr)
        Its standard error (stratified by pixel).
    image : (N, c) float64, W/(m^2 sr)
        Mean radiance per pixel ray, in ``camera_rays`` order.
    paths : int
    rays : int
        Intersection and shadow rays cast.
    """

    mean: np.ndarray
    stderr: np.ndarray
    image: np.ndarray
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


def trace_sensor(scene, camera, samples=64, seed=0, max_bounces=100):
    """Path-trace the mean radiance a camera's pixel rays see.

    Parameters
    ----------
    scene : Scene
        Prepared here as the solver prepares it.
    camera : Camera
        Its pixel rays are the solver's sensor rays (``camera_rays``).
    samples : int
        Paths per pixel ray.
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
    prepared, _ = prepare_scene(scene)
    h, tris = roots_from_scene(prepared)
    occluders = Occluders(tris.triangles)
    rho, E = (m[h.surface] for m in materials(prepared, grey_channels=False))
    emitters = _Emitters.of(h, tris, E) if E.any() else None
    rng = np.random.default_rng(seed)
    origin, direction = camera_rays(camera)
    n_pixels = len(origin)
    origin, direction = np.repeat(origin, samples, axis=0), np.repeat(direction, samples, axis=0)
    L = np.zeros((len(origin), rho.shape[1]))
    path, beta = np.arange(len(origin)), np.ones_like(L)
    p_bounce = np.full(len(origin), np.inf)  # the camera's rays are not sampled: weight 1
    for bounce in range(max_bounces):
        if not len(path):
            break
        v = _next_vertex(occluders, tris, h.normal, rho, E, origin, direction)
        path, beta, p_bounce = path[v.ray], beta[v.ray], p_bounce[v.ray]
        if emitters is not None:
            # what the last bounce's ray found itself, against drawing that point
            p_light = emitters.density[v.root] * v.t ** 2 / v.cos
            L[path] += beta * v.E / np.pi / (1.0 + p_light / p_bounce)[:, None]
            # the last vertex a cap allows has no continuation to share its direct light with
            last = bounce == max_bounces - 1
            L[path] += beta * v.rho / np.pi * _direct(occluders, emitters, h.normal, E, v.x,
                                                        v.n, rng, shared=not last)
        elif bounce == 0:
            L[path] += beta * v.E / np.pi
        beta = beta * v.rho
        survive = beta.max(axis=1) > 0
        if bounce >= _ROULETTE_AFTER:
            q = np.minimum(beta.max(axis=1), 1.0)
            survive &= rng.random(len(path)) < q
            beta = beta / np.where(q > 0, q, 1.0)[:, None]
        path, beta, x, n = path[survive], beta[survive], v.x[survive], v.n[survive]
        origin, direction = x + occluders.offset * n, geometry.cosine_directions(rng, n)
        p_bounce = np.einsum("ij,ij->i", direction, n) / np.pi
    per_pixel = L.reshape(n_pixels, samples, -1)
    spread = per_pixel.var(axis=1, ddof=1) if samples > 1 else np.full_like(per_pixel[:, 0], np.nan)
    return TracedSensor(L.mean(axis=0), np.sqrt(spread.mean(axis=0) / len(L)),
                        per_pixel.mean(axis=1), len(L),
                        occluders.rays + occluders.sensor_rays)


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
    prepared, _ = prepare_scene(scene)
    h, tris = roots_from_scene(prepared)
    occluders = Occluders(tris.triangles)
    rho, E = (m[h.surface] for m in materials(prepared, grey_channels=False))
    emitters = _Emitters.of(h, tris, E) if E.any() else None
    rng = np.random.default_rng(seed)
    root, x = _area_points(h, points, rng)
    n = h.normal[root]
    x, n = np.repeat(x, samples, axis=0), np.repeat(n, samples, axis=0)
    H = irradiance_at(occluders, tris, h.normal, rho, E, emitters, x, n, rng, max_bounces)
    # one value per point: its paths' mean, so the spread counts points and paths alike
    per_point = H.reshape(-1, samples, H.shape[1]).mean(axis=1)
    mean = per_point.reshape(-1, points, H.shape[1]).mean(axis=1)
    stderr = _stratified_stderr(per_point, points)
    rho_s, E_s = materials(prepared, grey_channels=False)
    return TracedSurfaces(tuple(s.name for s in prepared.surfaces), mean, stderr,
                          E_s + rho_s * mean, points, occluders.rays + occluders.sensor_rays)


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


def irradiance_at(occluders, tris, normal, rho, E, emitters, x, n, rng, max_bounces=100):
    """(k, c) float64, W/m^2: one path-traced estimate of the irradiance at each point.

    Parameters
    ----------
    occluders : Occluders
    tris : SceneTriangles
    normal : (r, 3) float64
        The roots' normals.
    rho, E : (r, c) float64
        The roots' reflectance and emission, W/m^2.
    emitters : _Emitters or None
    x : (k, 3) float64, m
        Points on surfaces.
    n : (k, 3) float64
        Their normals: the hemisphere the irradiance comes from.
    rng : numpy.random.Generator
    max_bounces : int
    """
    H = np.zeros((len(x), rho.shape[1]))
    if emitters is not None:
        H += _direct(occluders, emitters, normal, E, x, n, rng, shared=max_bounces > 1)
    # a vertex of reflectance 1 reflects H / pi: what follows carries a throughput of pi
    beta = np.full_like(H, np.pi)
    origin, direction = x + occluders.offset * n, geometry.cosine_directions(rng, n)
    p_bounce = np.einsum("ij,ij->i", direction, n) / np.pi
    path = np.arange(len(x))
    for bounce in range(1, max_bounces):
        if not len(path):
            break
        v = _next_vertex(occluders, tris, normal, rho, E, origin, direction)
        path, beta, p_bounce = path[v.ray], beta[v.ray], p_bounce[v.ray]
        if emitters is not None:
            p_light = emitters.density[v.root] * v.t ** 2 / v.cos
            H[path] += beta * v.E / np.pi / (1.0 + p_light / p_bounce)[:, None]
            H[path] += beta * v.rho / np.pi * _direct(occluders, emitters, normal, E, v.x,
                                                        v.n, rng,
                                                        shared=bounce < max_bounces - 1)
        beta = beta * v.rho
        survive = beta.max(axis=1) > 0
        if bounce >= _ROULETTE_AFTER:
            q = np.minimum(beta.max(axis=1) / np.pi, 1.0)
            survive &= rng.random(len(path)) < q
            beta = beta / np.where(q > 0, q, 1.0)[:, None]
        path, beta, x_, n_ = path[survive], beta[survive], v.x[survive], v.n[survive]
        origin, direction = x_ + occluders.offset * n_, geometry.cosine_directions(rng, n_)
        p_bounce = np.einsum("ij,ij->i", direction, n_) / np.pi
    return H
