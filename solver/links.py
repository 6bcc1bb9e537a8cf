"""Links: rows of (receiver <- source) pairs with their form factors and visibility.

A link's form factor is the closed-form point-to-polygon factor at the
receiver's quadrature points, each weighted by the visible fraction of jittered
rays from its quadrature cell to the source (DESIGN.md section 3).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from . import geometry
from .config import TOLERANCES
from .form_factors import clip_to_front, point_factors


@dataclass
class Links:
    """Active links; the light goes from ``source`` to ``receiver``.

    Attributes
    ----------
    receiver, source : (L,) int64
        Element indices.
    F : (L,) float64
        Form factor receiver -> source with visibility (the fraction of the
        power leaving the receiver that reaches the source; by reciprocity the
        coefficient with which the receiver gathers the source's radiosity).
    F0 : (L,) float64
        The same without occlusion.
    spread : (L,) float64
        max - min over the receiver's cells of the visible point factor:
        the estimate dF of the link's form-factor error (Lischinski et al. 1994).
    V : (L,) float64
        Fraction of the link's rays that were not blocked.
    """

    receiver: np.ndarray
    source: np.ndarray
    F: np.ndarray
    F0: np.ndarray
    spread: np.ndarray
    V: np.ndarray

    def __len__(self):
        return len(self.receiver)

    def take(self, index):
        """The links selected by a mask or index array."""
        return Links(*(getattr(self, f.name)[index] for f in fields(self)))

    @classmethod
    def concat(cls, parts):
        """One Links from several."""
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)))

    @classmethod
    def empty(cls):
        i, x = np.zeros(0, np.int64), np.zeros(0)
        return cls(i, i.copy(), x, x.copy(), x.copy(), x.copy())


def facing(h, receiver, source):
    """Whether each pair can exchange light at all (a cheap cull before the integral).

    Parameters
    ----------
    h : Hierarchy
    receiver, source : (L,) int64

    Returns
    -------
    (L,) bool
        Some vertex of each element lies strictly in front of the other's plane.
    """
    tol = 1e-9 * np.sqrt(np.maximum(h.area[receiver], h.area[source]))
    def in_front(a, b):
        d = np.einsum("lkj,lj->lk", h.vertices[b] - h.centroid[a][:, None], h.normal[a])
        return (d > tol[:, None]).any(axis=1)
    return in_front(receiver, source) & in_front(source, receiver) & (receiver != source)


def evaluate(h, receiver, source, occluders, rng, rays_per_link, quadrature_level):
    """Form factors and visibility of new links (one batch, one embree call).

    Parameters
    ----------
    h : Hierarchy
    receiver, source : (L,) int64
    occluders : Occluders
    rng : numpy.random.Generator
        Jitter of the ray ends.
    rays_per_link : int
        Rays per link, at least one per receiver cell.
    quadrature_level : int

    Returns
    -------
    Links
        Pairs that do not face each other, and links whose source the receiver
        cannot see at all, are dropped.
    """
    pairs = facing(h, receiver, source)
    receiver, source = receiver[pairs], source[pairs]
    # quadrature depends on the receiver alone: once per distinct receiver
    ids, inverse = np.unique(receiver, return_inverse=True)
    x, w, cells = (a[inverse] for a in geometry.quadrature(h.vertices[ids], h.is_tri[ids],
                                                            quadrature_level))
    L, m = w.shape
    n_r, n_s = h.normal[receiver], h.normal[source]
    # Light arrives only on the part of each receiver cell in front of the
    # source, and leaves only the part of the source in front of the receiver.
    # Each cell is integrated at the centroid of its lit part, weighted by its
    # area; the sources are clipped to the receiver's horizon. Rays to or from
    # the parts behind would count as blocked, and a receiver whose cell
    # centroids all lie behind would lose a link it needs.
    lit, cut = clip_to_front(cells.reshape(L * m, 4, 3), np.repeat(h.vertices[source, 0], m, axis=0),
                             np.repeat(n_s, m, axis=0))
    lit_area, _ = geometry.area_normal(lit[cut])
    cell_area, _ = geometry.area_normal(cells.reshape(L * m, 4, 3)[cut])
    w, x = w.reshape(-1).copy(), x.reshape(-1, 3).copy()
    w[cut] *= lit_area / np.where(cell_area > 0, cell_area, 1.0)
    x[cut] = geometry.centroid(lit[cut])
    w, x = w.reshape(L, m), x.reshape(L, m, 3)
    seen, straddles = clip_to_front(h.vertices[source], h.vertices[receiver, 0], n_r)
    F_points = np.where(w > 0, point_factors(x, n_r, seen, straddles), 0.0)
    k = max(1, rays_per_link // m)
    f32, shrink = np.float32, TOLERANCES.sample_shrink
    start = geometry.random_points(lit, k, rng, shrink, f32)
    end = geometry.random_points(seen, m * k, rng, shrink, f32)
    start = start.reshape(L, m * k, 3)
    clear = occluders.segments_clear(start, end, n_r.astype(f32)[:, None],
                                     n_s.astype(f32)[:, None])
    V_cells = kernel_weighted(clear.reshape(L, m, k), start, end, n_r, n_s)
    visible = F_points * V_cells
    lit_cells = w > 0
    spread = (np.where(lit_cells, visible, -np.inf).max(axis=1)
              - np.where(lit_cells, visible, np.inf).min(axis=1))
    links = Links(receiver, source, (w * visible).sum(axis=1), (w * F_points).sum(axis=1),
                  np.where(lit_cells.any(axis=1), spread, 0.0), V_cells.mean(axis=1))
    return links.take(links.F > 0)


def kernel_weighted(clear, start, end, n_receiver, n_source):
    """Visible fraction of each cell's rays, weighted by the form-factor kernel.

    The point factor counts the whole (clipped) source; what the rays must
    supply is the share of it that is seen. Weighting each ray by
    cos * cos / r^2 makes that share the projected solid angle rather than
    the source area, so that a leaf's visible factors still sum to its
    covered hemisphere where an occluder hides the near, bright part of a
    source but not its far part (a ratio estimator: consistent, slightly biased).

    Parameters
    ----------
    clear : (L, m, k) bool
    start, end : (L, m * k, 3) float32, m
    n_receiver, n_source : (L, 3) float64

    Returns
    -------
    (L, m) float64
    """
    d = (end - start).astype(np.float64)
    r2 = np.einsum("lij,lij->li", d, d)
    cos_r = np.maximum(np.einsum("lij,lj->li", d, n_receiver), 0.0)
    cos_s = np.maximum(-np.einsum("lij,lj->li", d, n_source), 0.0)
    G = (cos_r * cos_s / np.where(r2 > 0, r2 * r2, 1.0)).reshape(clear.shape)
    total = G.sum(axis=2)
    weighted = (G * clear).sum(axis=2) / np.where(total > 0, total, 1.0)
    return np.where(total > 0, weighted, clear.mean(axis=2))


def evaluate_batches(h, receiver, source, occluders, rng, config, progress=None):
    """``evaluate`` over chunks of ``config.link_chunk`` pairs (bounded temporaries).

    Parameters
    ----------
    h : Hierarchy
    receiver, source : (L,) int64
    occluders : Occluders
    rng : numpy.random.Generator
    config : SolverConfig
    progress : tqdm.tqdm, optional
        Advanced by the pairs done.

    Returns
    -------
    Links
    """
    parts = [Links.empty()]
    for lo in range(0, len(receiver), config.link_chunk):
        hi = lo + config.link_chunk
        parts.append(evaluate(h, receiver[lo:hi], source[lo:hi], occluders, rng,
                              config.rays_per_link, config.quadrature_level))
        if progress is not None:
            progress.update(len(receiver[lo:hi]))
    return Links.concat(parts)
