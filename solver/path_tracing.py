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
from .hierarchy import roots_from_scene
from .importance_sources import camera_rays
from .prepare import prepare_scene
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
class _Sides:
    """Materials of both sides of every occluder triangle: side 0 is the front.

    Attributes
    ----------
    normal : (t, 3) float64
        Unit normal of each triangle's front.
    rho, E : (2, t, c) float64
        Reflectance and emission (W/m^2) per side; 0 where a side is the
        black back of a one-sided surface.
    exists : (2, t) bool
        The side reflects or emits at all (fronts always; backs of two-sided surfaces).
    """

    normal: np.ndarray
    rho: np.ndarray
    E: np.ndarray
    exists: np.ndarray

    @classmethod
    def of(cls, scene, h, tris):
        rho_s = np.array([np.broadcast_to(s.rho, 3) for s in scene.surfaces], float)
        E_s = np.array([np.broadcast_to(s.E, 3) for s in scene.surfaces], float)
        root = np.stack([tris.front, tris.back])
        exists = root >= 0
        surface = h.surface[np.where(exists, root, 0)]
        edge = np.cross(tris.triangles[:, 1] - tris.triangles[:, 0],
                        tris.triangles[:, 2] - tris.triangles[:, 0])
        normal = edge / np.linalg.norm(edge, axis=1, keepdims=True)
        return cls(normal, np.where(exists[..., None], rho_s[surface], 0.0),
                   np.where(exists[..., None], E_s[surface], 0.0), exists)


@dataclass(frozen=True)
class _Emitters:
    """Emitting triangle sides, drawn in proportion to their power.

    Attributes
    ----------
    triangles : (k, 3, 3) float64, m
    normal : (k, 3) float64
        Of the emitting side.
    E : (k, c) float64, W/m^2
    probability : (k,) float64
        Of drawing each, proportional to area * mean(E).
    area : (k,) float64, m^2
    density : (2, t) float64, 1/m^2
        Area density of the points drawn, per side of every triangle (0 on
        sides that do not emit).
    """

    triangles: np.ndarray
    normal: np.ndarray
    E: np.ndarray
    probability: np.ndarray
    area: np.ndarray
    density: np.ndarray

    @classmethod
    def of(cls, sides, triangles):
        side, tri = np.nonzero(sides.E.max(axis=2) > 0)
        area = 0.5 * np.linalg.norm(np.cross(triangles[tri, 1] - triangles[tri, 0],
                                             triangles[tri, 2] - triangles[tri, 0]), axis=1)
        power = area * sides.E[side, tri].mean(axis=1)
        normal = sides.normal[tri] * np.where(side == 0, 1.0, -1.0)[:, None]
        probability = power / power.sum()
        density = np.zeros(sides.exists.shape)
        density[side, tri] = probability / area
        return cls(triangles[tri], normal, sides.E[side, tri], probability, area, density)

    def sample(self, rng, n):
        """n points on the emitters: index (n,) int64, points (n, 3) float64, m."""
        k = np.minimum(np.searchsorted(np.cumsum(self.probability), rng.random(n)),
                       len(self.area) - 1)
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
    sides = _Sides.of(prepared, h, tris)
    emitters = _Emitters.of(sides, tris.triangles) if sides.E.any() else None
    rng = np.random.default_rng(seed)
    origin, direction = camera_rays(camera)
    n_pixels = len(origin)
    origin, direction = np.repeat(origin, samples, axis=0), np.repeat(direction, samples, axis=0)
    L = np.zeros((len(origin), sides.rho.shape[2]))
    path, beta = np.arange(len(origin)), np.ones_like(L)
    p_bounce = np.full(len(origin), np.inf)  # the camera's rays are not sampled: weight 1
    for bounce in range(max_bounces):
        if not len(path):
            break
        v = _next_vertex(occluders, sides, origin, direction)
        path, beta, p_bounce = path[v.ray], beta[v.ray], p_bounce[v.ray]
        if emitters is not None:
            # what the last bounce's ray found itself, against drawing that point
            p_light = emitters.density[v.side, v.tri] * v.t ** 2 / v.cos
            L[path] += beta * v.E / np.pi / (1.0 + p_light / p_bounce)[:, None]
            # the last vertex a cap allows has no continuation to share its direct light with
            last = bounce == max_bounces - 1
            L[path] += beta * v.rho / np.pi * _direct(occluders, emitters, v.x, v.n, rng,
                                                        shared=not last)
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
    tri, side : (k,) int64
        The triangle and its side (0 front, 1 back).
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
    tri: np.ndarray
    side: np.ndarray
    x: np.ndarray
    n: np.ndarray
    t: np.ndarray
    cos: np.ndarray
    rho: np.ndarray
    E: np.ndarray


def _next_vertex(occluders, sides, origin, direction):
    """The ``_Vertex`` of rays (origin, direction): (N, 3) float64."""
    prim, t = occluders.first_hits(origin, direction)
    ray = np.flatnonzero(prim >= 0)
    tri = prim[ray]
    cos = -np.einsum("ij,ij->i", direction[ray], sides.normal[tri])
    side = (cos < 0).astype(np.int64)
    keep = sides.exists[side, tri]
    ray, tri, side, cos = ray[keep], tri[keep], side[keep], np.abs(cos[keep])
    n = sides.normal[tri] * np.where(side == 0, 1.0, -1.0)[:, None]
    x = origin[ray] + t[ray, None] * direction[ray]
    return _Vertex(ray, tri, side, x, n, t[ray], np.maximum(cos, 1e-300),
                   sides.rho[side, tri], sides.E[side, tri])


def _direct(occluders, emitters, x, n, rng, shared=True):
    """(k, c) float64: the emitters' share of the irradiance at x, light-sampled.

    One point y drawn by ``emitters.sample`` and one shadow ray estimate
    the integral of L_e cos_x over the solid angle, L_e = E_y / pi; weighted
    by the balance heuristic against the cosine sampling of the next bounce,
    each sample gives L_e cos_x / (p_light + p_bounce), both densities per
    unit solid angle: at most pi L_e, however close y lies. Not ``shared``
    (no bounce follows), p_bounce is left out: L_e cos_x / p_light.
    """
    k, y = emitters.sample(rng, len(x))
    d = y - x
    r2 = np.einsum("ij,ij->i", d, d)
    r = np.sqrt(np.maximum(r2, 1e-300))
    cos_x = np.einsum("ij,ij->i", d, n) / r
    cos_y = -np.einsum("ij,ij->i", d, emitters.normal[k]) / r
    faces = np.flatnonzero((cos_x > 0) & (cos_y > 0))
    clear = occluders.segments_clear(x[faces], y[faces], n[faces], emitters.normal[k[faces]])
    lit = faces[clear]
    p_light = emitters.probability[k[lit]] / emitters.area[k[lit]] * r2[lit] / cos_y[lit]
    p_bounce = cos_x[lit] / np.pi if shared else 0.0
    H = np.zeros((len(x), emitters.E.shape[1]))
    H[lit] = emitters.E[k[lit]] / np.pi * (cos_x[lit] / (p_light + p_bounce))[:, None]
    return H
