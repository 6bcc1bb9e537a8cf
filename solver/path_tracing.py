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
