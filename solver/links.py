"""Links: rows of (receiver <- source) pairs with their form factors and visibility.

A link's form factor is the closed-form point-to-polygon factor at the
receiver's quadrature points, each weighted by the visible fraction of jittered
rays from its quadrature cell to the source (docs/design.md section 5).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields

import numpy as np

from . import geometry
from .config import TOLERANCES
from .errors import NonFiniteError
from .form_factors import child_factors, clip_to_front, point_factors
from .hierarchy import find
from .sampling import cast_to, near_field, sample_surfaces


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
    F_children : (L, 4) float64
        The unoccluded point factors from the receiver's centroid to the four
        children of a split source (``refinement.source_variation``,
        ``transport.face_matrix``), NaN until asked for: geometry no pass
        changes, kept with the link instead of computed again every pass (13% of
        a Cornell box hr solve at tol 3e-4).
        None at construction: all NaN.
    """

    receiver: np.ndarray
    source: np.ndarray
    F: np.ndarray
    F0: np.ndarray
    spread: np.ndarray
    V: np.ndarray
    F_children: np.ndarray | None = None

    def __post_init__(self):
        if self.F_children is None:
            self.F_children = np.full((len(self.receiver), 4), np.nan)

    def __len__(self):
        return len(self.receiver)

    def kept_child_factors(self, h, rows):
        """(k, 4) float64: ``F_children`` of the links ``rows`` (k,) int64, links between
        faces whose sources are split; made (``form_factors.child_factors``) where still NaN."""
        new = rows[np.isnan(self.F_children[rows, 0])]
        if len(new):
            self.F_children[new] = child_factors(h, self.receiver[new], self.source[new])
        return self.F_children[rows]

    def take(self, index):
        """The links selected by a mask or index array."""
        return Links(*(getattr(self, f.name)[index] for f in fields(self)))

    @classmethod
    def concat(cls, parts):
        """One Links from several."""
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)))

    def clustered(self, h):
        """(L,) bool: the links with a cluster at one end (or both)."""
        return h.is_cluster[self.receiver] | h.is_cluster[self.source]

    def reversed(self, h):
        """The same links from the other end: by reciprocity A_i F_ij = A_j F_ji, the
        visibility the same. Exact for the Monte Carlo estimate of a link with a
        cluster at one end, whose point pairs serve either direction
        (``_evaluate_clustered``); not for links between faces, integrated at
        the receiver's cells."""
        ratio = h.area[self.receiver] / h.area[self.source]
        F0 = np.minimum(self.F0 * ratio, 1.0)
        return Links(self.source, self.receiver, F0 * self.V, F0, self.spread * ratio, self.V)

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


def evaluate(h, receiver, source, occluders, rng, config):
    """Form factors and visibility of new links (one batch, one embree call per round).

    Links between faces are integrated at the receiver's cells
    (``_evaluate_faces``); links with a cluster at one end by Monte Carlo
    over point pairs (``_evaluate_clustered``).

    Parameters
    ----------
    h : Hierarchy
    receiver, source : (L,) int64
    occluders : Occluders
    rng : numpy.random.Generator
    config : SolverConfig

    Returns
    -------
    Links
        Pairs that cannot exchange light are dropped.
    """
    clustered = h.is_cluster[receiver] | h.is_cluster[source]
    links = Links.concat([method(h, receiver[mask], source[mask], occluders, rng, config)
                          for method, mask in ((_evaluate_faces, ~clustered),
                                               (_evaluate_clustered, clustered)) if mask.any()]
                         or [Links.empty()])
    check_finite_links(links)
    return links.take(links.F > 0)


def _evaluate_clustered(h, receiver, source, occluders, rng, config):
    """Links with a cluster at one end: Monte Carlo over point pairs.

    x on the receiver's surfaces and y on the source's are drawn half
    uniformly in area and half in proportion to how much each root faces the
    other end (``clusters.orientation_weights``): a defensive mixture
    (Hesterberg 1995), so that the few faces of a cluster turned towards the
    other end carry the estimate, and no weight exceeds twice the uniform
    one. F0 = A_source * mean(g_x g_y cos_x cos_y / (pi r^2)), g the ratio of
    the uniform density to the mixture, is an unbiased estimate of the
    unoccluded form factor between the two sets of faces; it takes
    ``cluster_points`` pairs, which cost no rays. Visibility is the
    kernel-weighted share of the first ``rays_per_link`` pairs that face
    each other whose segment is clear (the ratio estimator of ``sampling.cast_to``). A
    cluster has no receiver cells to spread over: ``spread`` is F itself,
    the whole transfer being in doubt (Hanrahan's bound).
    """
    ahead = _ahead_of_faces(h, receiver, source)
    receiver, source = receiver[ahead], source[ahead]
    n = max(config.cluster_points, config.rays_per_link)
    x, n_x, g_x = sample_surfaces(h, receiver, source, n, rng, occluders.offset)
    y, n_y, g_y = sample_surfaces(h, source, receiver, n, rng, occluders.offset)
    d = (y - x).astype(np.float64)
    r2 = np.maximum(np.einsum("lkj,lkj->lk", d, d), 1e-300)
    G = (np.maximum(np.einsum("lkj,lkj->lk", d, n_x), 0.0)
         * np.maximum(-np.einsum("lkj,lkj->lk", d, n_y), 0.0) / (np.pi * r2 * r2))
    G *= g_x * g_y
    # where point pairs come very close, 1/r^2 can carry the mean past the bound 1
    F0 = np.minimum(h.area[source] * G.mean(axis=1), 1.0)
    # the rays go to the first pairs that face each other: no ray is wasted
    rank = np.cumsum(G > 0, axis=1)
    cast = (G > 0) & (rank <= config.rays_per_link)
    clear = np.zeros_like(cast)
    clear[cast] = occluders.segments_clear(x[cast], y[cast], n_x[cast].astype(np.float32),
                                           n_y[cast].astype(np.float32))
    weight = np.where(cast, G, 0.0).sum(axis=1)
    V = np.where(clear, G, 0.0).sum(axis=1) / np.where(weight > 0, weight, 1.0)
    F = F0 * V
    return Links(receiver, source, F, F0, F.copy(), V)


def _ahead_of_faces(h, receiver, source):
    """(L,) bool: no face end has the other end's bounding sphere wholly behind it."""
    def ahead(face, other):
        height = np.einsum("lj,lj->l", h.centroid[other] - h.vertices[face, 0], h.normal[face])
        return h.is_cluster[face] | (height + h.radius[other] > 0)
    return ahead(receiver, source) & ahead(source, receiver)


def _evaluate_faces(h, receiver, source, occluders, rng, config):
    """Links between faces: point-to-polygon factors at the receiver's cells.

    Parameters
    ----------
    h : Hierarchy
    receiver, source : (L,) int64
    occluders : Occluders
        Links it says need no rays (``Occluders.must_cast``: between roots no
        occluder can come between) cast none.
    rng : numpy.random.Generator
        Jitter of the ray ends.
    config : SolverConfig
        ``rays_per_link`` (at least one per receiver cell), ``quadrature_level``,
        ``partial_rays`` (how many times as many rays a partly visible link gets).

    Returns
    -------
    Links
        Pairs that do not face each other, and links whose source the receiver
        cannot see at all, are dropped.
    """
    pairs = facing(h, receiver, source)
    if not pairs.any():
        return Links.empty()
    receiver, source = receiver[pairs], source[pairs]
    _, w, lit, seen, straddles = _integration_domain(h, receiver, source, config.quadrature_level)
    L, m = w.shape
    n_r, n_s = h.normal[receiver], h.normal[source]
    F_points = _cell_factors(h, receiver, source, seen, straddles, config.quadrature_level, m)
    k = max(1, config.rays_per_link // m)
    lit = lit.reshape(L, m, -1, 3)
    need = occluders.must_cast(h, receiver, source)
    seen_w, total_w = np.ones((L, m)), np.ones((L, m))
    near = np.zeros(L, bool)
    near[need] = near_field(h, receiver[need], source[need])
    seen_w[need], total_w[need] = cast_to(lit[need], seen[need], n_r[need], n_s[need], k,
                                           occluders, rng, near[need])
    # a shadow boundary crosses the link: more rays where the answer is in doubt
    V = seen_w / total_w
    partial = np.flatnonzero(((V > 0) & (V < 1)).any(axis=1))
    for _ in range(config.partial_rays - 1):
        more = cast_to(lit[partial], seen[partial], n_r[partial], n_s[partial], k, occluders,
                       rng, near[partial])
        seen_w[partial] += more[0]
        total_w[partial] += more[1]
    V_cells = seen_w / total_w
    visible = F_points * V_cells
    lit_cells = w > 0
    spread = (np.where(lit_cells, visible, -np.inf).max(axis=1)
              - np.where(lit_cells, visible, np.inf).min(axis=1))
    return Links(receiver, source, (w * visible).sum(axis=1), (w * F_points).sum(axis=1),
                 np.where(lit_cells.any(axis=1), spread, 0.0), V_cells.mean(axis=1))


def _cell_factors(h, receiver, source, seen, straddles, quadrature_level, m):
    """(L, m) float64: the mean unoccluded point factor over the lit part of each cell.

    The closed-form point factor costs no ray, so it is integrated over each
    visibility cell at ``TOLERANCES.factor_level`` finer levels rather than
    at the cell's centroid alone. Near a source's plane the factor rises
    from zero to a peak within one cell, and the midpoint rule, on a hump,
    overestimates: the museum's walls took 4-6% too much direct light from
    the lights 0.1 m below the ceiling, at 16 points per link within 2%.
    """
    level = quadrature_level + TOLERANCES.factor_level
    # the finer lit cells are not kept: at 16 cells a link they are the largest array here
    x, w = _lit_cells(h, receiver, source, level)[:2]
    F = np.where(w > 0, point_factors(x, h.normal[receiver], seen, straddles), 0.0)
    # the finer cells of each cell are consecutive (geometry.quadrature)
    w, F = w.reshape(len(w), m, -1), F.reshape(len(w), m, -1)
    total = w.sum(axis=2)
    return np.where(total > 0, (w * F).sum(axis=2) / np.where(total > 0, total, 1.0), 0.0)


def _integration_domain(h, receiver, source, quadrature_level):
    """Receiver points and weights, and the lit and seen polygons of each link.

    Light arrives only on the part of each receiver cell in front of the
    source, and leaves only the part of the source in front of the receiver.
    Each cell is integrated at the centroid of its lit part, weighted by its
    area; the sources are clipped to the receiver's horizon. Rays to or from
    the parts behind would count as blocked, and a receiver whose cell
    centroids all lie behind would lose a link it needs.

    Returns
    -------
    x : (L, m, 3) float64, m
    w : (L, m) float64
        Lit cell area over receiver area.
    lit : (L * m, 8, 3) float64, m
    seen : (L, 8, 3) float64, m
    straddles : (L,) bool
        The source was clipped.
    """
    x, w, lit = _lit_cells(h, receiver, source, quadrature_level)
    seen, straddles = clip_to_front(h.vertices[source], h.vertices[receiver, 0],
                                    h.normal[receiver])
    return x, w, lit, seen, straddles


def _lit_cells(h, receiver, source, quadrature_level):
    """``_integration_domain``'s receiver points, weights and lit cells, without the
    seen sources (``_cell_factors`` takes them from the coarser level's)."""
    # quadrature depends on the receiver alone: once per distinct receiver
    ids, inverse = np.unique(receiver, return_inverse=True)
    x, w, cells = (a[inverse] for a in geometry.quadrature(h.vertices[ids], h.is_tri[ids],
                                                            quadrature_level))
    L, m = w.shape
    cells = cells.reshape(L * m, 4, 3)
    lit, cut = clip_to_front(cells, np.repeat(h.vertices[source, 0], m, axis=0),
                             np.repeat(h.normal[source], m, axis=0))
    lit_area, _ = geometry.area_normal(lit[cut])
    cell_area, _ = geometry.area_normal(cells[cut])
    # views of the gathered (new) arrays: changed in place
    w, x = w.reshape(-1), x.reshape(-1, 3)
    w[cut] *= lit_area / np.where(cell_area > 0, cell_area, 1.0)
    x[cut] = geometry.centroid(lit[cut])
    return x.reshape(L, m, 3), w.reshape(L, m), lit


def check_finite_links(links):
    """Raise NonFiniteError naming the first link whose form factor is NaN or infinite."""
    bad = ~(np.isfinite(links.F) & np.isfinite(links.F0) & np.isfinite(links.spread))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise NonFiniteError(f"form factor is not finite on {int(bad.sum())} links, first "
                             f"link {k}: receiver element {int(links.receiver[k])} <- source "
                             f"element {int(links.source[k])}")


def _reverse_asked(h, receiver, source, among_r=None, among_s=None):
    """(L,) bool: the links whose reverse is asked for too, the one of each such pair
    with ``receiver > source`` (a link with itself never). With ``among_r, among_s``:
    every link whose reverse is among those pairs instead."""
    n = np.int64(len(h))
    ask = receiver != source
    if among_r is None:
        among_r, among_s = receiver, source
        ask &= receiver > source
    return ask & (find(among_r * n + among_s, source * n + receiver) >= 0)


def _reciprocal(h, receiver, source, later, occluders, rng, config, progress):
    """``evaluate_batches`` of pairs asked both ways, each one way first (``later``: the others).

    A link with a cluster at one end is estimated once and reversed
    (``Links.reversed``). A link between faces is integrated at its
    receiver's cells, so both ways are evaluated, but the second only where
    the first found the source at all: visibility is symmetric, and most of
    the initial pairs are wholly blocked (graz: 196,000 of 241,000 facing
    pairs of faces).
    """
    once = evaluate_batches(h, receiver[~later], source[~later], occluders, rng, config,
                            progress)
    clustered = h.is_cluster[receiver[later]] | h.is_cluster[source[later]]
    r, s = receiver[later][~clustered], source[later][~clustered]
    found = _reverse_asked(h, r, s, once.receiver, once.source)
    if progress is not None:
        progress.update(int(later.sum() - found.sum()))
    second = evaluate_batches(h, r[found], s[found], occluders, rng, config, progress)
    flip = once.take(once.clustered(h) & _reverse_asked(h, once.receiver, once.source,
                                                        receiver[later], source[later]))
    return Links.concat([once, second, flip.reversed(h)])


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

    Notes
    -----
    Several chunks go to ``config.threads`` threads at once: numpy's large
    array operations and embree release the GIL. Each chunk draws from its
    own generator spawned from ``rng``, so the result does not depend on
    which thread finishes first.
    """
    later = _reverse_asked(h, receiver, source)
    if later.any():
        return _reciprocal(h, receiver, source, later, occluders, rng, config, progress)
    chunks = [slice(lo, lo + config.link_chunk)
              for lo in range(0, len(receiver), config.link_chunk)]

    def run(chunk, generator):
        links = evaluate(h, receiver[chunk], source[chunk], occluders, generator, config)
        if progress is not None:
            progress.update(len(receiver[chunk]))
        return links
    if len(chunks) < 2 or config.threads < 2:
        return Links.concat([Links.empty()] + [run(c, rng) for c in chunks])
    occluders.commit()
    with ThreadPoolExecutor(config.threads) as pool:
        try:
            return Links.concat([Links.empty()]
                                + list(pool.map(run, chunks, rng.spawn(len(chunks)))))
        except KeyboardInterrupt:
            # Ctrl-C: drop the chunks not begun, or leaving the pool waits for them all
            pool.shutdown(cancel_futures=True)
            raise
