"""Energy audit: where a solution's light goes, surface by surface and mechanism by mechanism.

Two comparisons, both against the physics rather than a finer solution:

- **Per surface** (``surface_audit``): the solver's mean irradiance over each
  surface against a path-traced one at area-stratified points on it
  (``path_tracing.trace_surfaces``), with its standard error. This is the end
  result: every error of the method, propagated through every bounce.
- **Per mechanism** (``power_ledger``): one gather of the solution's own
  leaf radiosity B, done twice. Once by the solver's operator, split into
  what each kind of link hands the leaves before ``Transport.normalise``
  (cluster links; links between leaves; *unrefined* links, a face end above
  the leaves, which spread one transfer evenly over the leaves beneath and
  gather the source's mean), and what the normalisation adds on top. Once
  exactly, by cosine rays from points on every leaf into the leaf radiosity
  they see, each ray booked to the link that covers its pair of leaves,
  or to none (*uncovered*: a pair linked by nothing, such as the links
  dropped because all their rays were blocked). A mechanism's error is
  what it hands the leaves minus what its rays find; with B fixed this is
  the error of one bounce, before the solve amplifies it by 1 / (1 - rho).

Because the same rays, cast the other way, say where the power each leaf
sends goes (a front, the black back of a one-sided surface, or nothing), the
ledger closes:

    emitted = absorbed + escaped + onto_backs - sum(added) + reciprocity

with ``added`` the power each mechanism adds (negative: loses), and
``reciprocity`` the difference between the power the rays see leaving
(source side) and arriving (receiver side), zero but for ray noise. The
same errors weighted by importance give, to first order, how much each
mechanism moves the sensor: ``<I, rho dH>`` (the adjoint of the solve).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import geometry
from .clusters import cluster_roots
from .config import TOLERANCES
from .hierarchy import roots_from_scene
from .importance_sources import trace_leaves
from .path_tracing import trace_surfaces
from .transport import face_matrix
from .visibility import Occluders

#: The mechanisms of ``power_ledger``, in the order of its arrays.
MECHANISMS = ("cluster", "leaf", "unrefined", "uncovered", "normalise")
# rays per batch: bounds the (rays, 4, 4, 3) temporaries of locate
_RAY_CHUNK = 1 << 18


@dataclass(frozen=True)
class PowerLedger:
    """Where the power of one gather of a solution's radiosity goes.

    Every power is (c,) float64, W, per channel; ``direct`` arrays are the
    same for the emitted part of B alone (``E``), the rest is reflected light.

    Attributes
    ----------
    emitted, absorbed : (c,) float64, W
        ``sum A E`` and ``sum A (1 - rho) H`` of the solution.
    escaped, onto_backs : (c,) float64, W
        Power the leaves send into nothing, and onto the black backs of
        one-sided surfaces (by the rays, source side).
    reciprocity : (c,) float64, W
        Power the rays see landing (source side) less the power they bring
        in (receiver side): ray noise.
    added : (m, c) float64, W
        Per mechanism (``MECHANISMS``), the power it hands the leaves beyond
        what its rays find.
    added_direct : (m, c) float64, W
        The same for the emitted light alone.
    surface_added : (m, s, c) float64, W/m^2
        Per mechanism and surface, the mean irradiance it adds.
    surface_added_direct : (m, s, c) float64, W/m^2
    sensor : (m, c) float64 or None
        ``<I, rho dH>`` per mechanism: the first-order change of ``<S, B>``
        it makes, with I the solution's combined importance.
    rays : int
        Per leaf.
    """

    emitted: np.ndarray
    absorbed: np.ndarray
    escaped: np.ndarray
    onto_backs: np.ndarray
    reciprocity: np.ndarray
    added: np.ndarray
    added_direct: np.ndarray
    surface_added: np.ndarray
    surface_added_direct: np.ndarray
    sensor: np.ndarray | None
    rays: int

    def balance(self):
        """(c,) float64, W: emitted - (absorbed + escaped + onto_backs - sum(added)
        + reciprocity), zero to the solve's residual."""
        return self.emitted - (self.absorbed + self.escaped + self.onto_backs
                               - self.added.sum(axis=0) + self.reciprocity)


@dataclass(frozen=True)
class SurfaceAudit:
    """The solver's mean irradiance per surface against the path tracer's.

    Attributes
    ----------
    names : tuple of str
    solver : (s, c) float64, W/m^2
        Area-weighted mean of the leaves' irradiance (``Solution.H``).
    traced : (s, c) float64, W/m^2
    stderr : (s, c) float64, W/m^2
        The traced mean's standard error.
    """

    names: tuple
    solver: np.ndarray
    traced: np.ndarray
    stderr: np.ndarray

    @property
    def ratio(self):
        """(s, c) float64: solver over traced (nan where nothing arrives)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.traced > 0, self.solver / self.traced, np.nan)


def surface_audit(solution, points=1024, samples=4, seed=0):
    """Per surface, the solver's mean irradiance against a path-traced one.

    Parameters
    ----------
    solution : Solution
    points : int
        Area-stratified points per surface (even).
    samples : int
        Paths per point.
    seed : int

    Returns
    -------
    SurfaceAudit
    """
    traced = trace_surfaces(solution.scene, points, samples, seed)
    return SurfaceAudit(traced.names, solution.surface_mean(solution.H), traced.H,
                        traced.stderr)


def scene_triangles(solution):
    """The occluder triangles of a solution's roots, numbered as its hierarchy's.

    Rebuilt as ``solve`` builds them (the roots reordered into a cluster tree
    when the solution has clusters).

    Returns
    -------
    tris : SceneTriangles
    occluders : Occluders
    """
    h = solution.hierarchy
    roots, tris = roots_from_scene(solution.scene)
    if h.is_cluster.any():
        E = np.array([s.E for s in solution.scene.surfaces], float)
        roots, tris = cluster_roots(roots, tris, TOLERANCES.cluster_size,
                                    group=(E[roots.surface] > 0).any(axis=1))
    n = int(np.count_nonzero(h.level == 0))
    if len(roots.roots) != n or not np.array_equal(roots.vertices[:n], h.vertices[:n]):
        raise ValueError("the solution's roots are not those its scene gives")
    return tris, Occluders(tris.triangles)


def leaf_order(h, P):
    """Each element's leaves as a range of one depth-first order of all leaves.

    Parameters
    ----------
    h : Hierarchy
    P : (n_l, n) csr_matrix
        ``Transport.P``, the leaves' ancestry.

    Returns
    -------
    lo, hi : (n,) int64
        Element e covers the leaves at positions lo[e] <= p < hi[e]; a
        leaf's own position is its lo.
    """
    count = np.asarray(P.sum(axis=0)).ravel().round().astype(np.int64)
    lo = np.zeros(len(h), np.int64)
    tops = np.flatnonzero(h.parent < 0)
    lo[tops] = np.cumsum(count[tops]) - count[tops]
    frontier = tops[h.first_child[tops] >= 0]
    while len(frontier):
        kids, owner = h.children(frontier)
        within = np.cumsum(count[kids]) - count[kids]
        first = np.concatenate([[0], np.cumsum(h.n_children[frontier])[:-1]])
        lo[kids] = lo[frontier][owner] + within - within[first][owner]
        frontier = kids[h.first_child[kids] >= 0]
    return lo, lo + count


def link_kind(h, links):
    """(L,) int64: index into ``MECHANISMS`` of each link's kind (cluster, leaf, unrefined)."""
    leaf = (h.first_child[links.receiver] < 0) & (h.first_child[links.source] < 0)
    return np.where(links.clustered(h), 0, np.where(leaf, 1, 2))


def covering_link(h, links, lo, hi, receiver, seen):
    """(k,) int64: the link that carries light from leaf ``seen`` to leaf ``receiver``.

    The link whose receiver is ``receiver`` or an ancestor, and whose
    source covers ``seen``; -1 where none does.

    Parameters
    ----------
    h : Hierarchy
    links : Links
    lo, hi : (n,) int64
        ``leaf_order``.
    receiver, seen : (k,) int64
        Leaf elements.
    """
    width = np.int64(lo.max() + 2)
    key = links.receiver * width + lo[links.source]
    order = np.argsort(key)
    key = key[order]
    found = np.full(len(receiver), -1, np.int64)
    ray, node = np.arange(len(receiver)), np.asarray(receiver, np.int64)
    target = lo[seen]
    while len(ray):
        j = np.searchsorted(key, node * width + target[ray], side="right") - 1
        link = order[np.maximum(j, 0)]
        ok = (j >= 0) & (links.receiver[link] == node) & (target[ray] < hi[links.source[link]])
        found[ray[ok]] = link[ok]
        up = h.parent[node]
        live = ~ok & (up >= 0)
        ray, node = ray[live], up[live]
    return found


def _cast(h, tris, occluders, leaves, rays, rng):
    """Cosine rays from area-uniform points on each leaf: what each sees.

    Returns
    -------
    owner : (n_l * rays,) int64
        Row in ``leaves`` of each ray's start.
    x, d : (n_l * rays, 3) float64
        The rays' starts (on their leaves, m) and directions.
    seen : (n_l * rays,) int64
        Leaf element seen, -1 for a miss or a black back.
    hit : (n_l * rays,) bool
        The ray hit a triangle (so a -1 with it is a black back).
    point : (n_l * rays, 3) float64, m
        Where it hit (rows with ``seen`` -1 unset).
    """
    owner = np.repeat(np.arange(len(leaves)), rays)
    x = geometry.random_points(h.vertices, 1, rng, TOLERANCES.sample_shrink,
                               index=leaves[owner])[:, 0]
    d = geometry.cosine_directions(rng, h.normal[leaves[owner]])
    seen, hit = np.full(len(owner), -1, np.int64), np.zeros(len(owner), bool)
    point = np.zeros_like(x)
    for part in np.array_split(np.arange(len(owner)), max(1, len(owner) // _RAY_CHUNK)):
        n = h.normal[leaves[owner[part]]]
        seen[part], hit[part], p = trace_leaves(h, tris, occluders,
                                                x[part] + occluders.offset * n, d[part])
        point[part[seen[part] >= 0]] = p
    return owner, x, d, seen, hit, point


class _Lights:
    """The emitting leaves, drawn in proportion to their power (area times mean E).

    Attributes
    ----------
    leaf : (k,) int64
        Emitting leaf elements.
    density : (n,) float64, 1/m^2
        Area density of a point drawn on each element (0 off the emitters).
    """

    def __init__(self, h, leaves, E):
        emits = E.mean(axis=1) > 0
        self.leaf = leaves[emits]
        power = h.area[self.leaf] * E[emits].mean(axis=1)
        self.cumulative = np.cumsum(power) / power.sum()
        self.density = np.zeros(len(h))
        self.density[self.leaf] = E[emits].mean(axis=1) / power.sum()

    def sample(self, h, rng, n):
        """n points: the leaf (n,) int64 and the point (n, 3) float64, m."""
        k = np.minimum(np.searchsorted(self.cumulative, rng.random(n)), len(self.leaf) - 1)
        leaf = self.leaf[k]
        return leaf, geometry.random_points(h.vertices, 1, rng, TOLERANCES.sample_shrink,
                                            index=leaf)[:, 0]


def _direct_weights(h, lights, occluders, x, n, d, seen, point, rng):
    """The balance heuristic between the cosine rays and one light sample per ray.

    A cosine ray finds a small light rarely (the museum's floor: +-34% of the
    emitted power in the booking at 64 rays per leaf); a point drawn on the
    lights finds it every time but has the 1/r^2 of a light next to the
    start. Weighted by the balance heuristic (Veach and Guibas 1995), as in
    ``path_tracing``, the two share the direct light with a bounded weight.

    Returns
    -------
    w_ray : (k,) float64
        Weight of the emission each ray sees (1 where it sees no light).
    light : (k,) int64
        The leaf each light sample lands on, -1 where it is hidden or behind.
    value : (k,) float64, 1/E
        What the sample contributes to the irradiance per unit of that leaf's E.
    """
    w_ray = np.ones(len(x))
    lit = np.flatnonzero(seen >= 0)
    lit = lit[lights.density[seen[lit]] > 0]
    r = point[lit] - x[lit]
    r2 = np.einsum("ij,ij->i", r, r)
    cos_y = np.abs(np.einsum("ij,ij->i", d[lit], h.normal[seen[lit]]))
    p_light = lights.density[seen[lit]] * r2 / np.maximum(cos_y, 1e-300)
    p_ray = np.einsum("ij,ij->i", d[lit], n[lit]) / np.pi
    w_ray[lit] = p_ray / (p_ray + p_light)
    leaf, y = lights.sample(h, rng, len(x))
    r = y - x
    r2 = np.maximum(np.einsum("ij,ij->i", r, r), 1e-300)
    dist = np.sqrt(r2)
    cos_x = np.einsum("ij,ij->i", r, n) / dist
    cos_y = -np.einsum("ij,ij->i", r, h.normal[leaf]) / dist
    faces = np.flatnonzero((cos_x > 0) & (cos_y > 0))
    clear = faces[occluders.segments_clear(x[faces], y[faces], n[faces], h.normal[leaf[faces]])]
    value = np.zeros(len(x))
    p_light = lights.density[leaf[clear]] * r2[clear] / cos_y[clear]
    value[clear] = cos_x[clear] / np.pi / (p_light + cos_x[clear] / np.pi)
    light = np.full(len(x), -1, np.int64)
    light[clear] = leaf[clear]
    return w_ray, light, value


def _raw_parts(h, links, T, X):
    """(m - 2, n_l, c) float64: what each kind of link hands the leaves, unscaled."""
    pulled = T.pull(X)
    kind = link_kind(h, links)
    parts = [T.P @ T._clustered(pulled)]
    for k in (1, 2):
        parts.append(T.P @ (face_matrix(h, links, np.flatnonzero(kind == k)) @ pulled))
    return np.stack(parts)


def _by_ray(owner, value, mask, n, rays):
    """(n, c) float64: per start leaf, the mean over its rays of value where mask."""
    return np.stack([np.bincount(owner, np.where(mask, value[:, c], 0.0), minlength=n)
                     for c in range(value.shape[1])], axis=1) / rays


def _exact(h, links, T, X, E, tris, occluders, rays, rng):
    """What the rays find, per start leaf and kind of the link that covers each.

    Parameters
    ----------
    h, links, T
        The solution's hierarchy, links and transport.
    X : (n_l, k) float64, W/m^2
        Leaf values to gather (B and E side by side).
    E : (n_l, c) float64, W/m^2
        Emission, whose light is shared with light samples (``_direct_weights``).
    tris, occluders, rays, rng
        As for ``_cast``.

    Returns
    -------
    exact : (4, n_l, k) float64, W/m^2
        Per kind (cluster, leaf, unrefined, uncovered), the irradiance found.
    owner : (n_l * rays,) int64
    lands, hit : (n_l * rays,) bool
        The ray found a front; it found a triangle.
    """
    leaves = T.leaves
    owner, x, d, seen, hit, point = _cast(h, tris, occluders, leaves, rays, rng)
    lo, hi = leaf_order(h, T.P)
    kinds = link_kind(h, links)

    def booked(value, found, element):
        link = covering_link(h, links, lo, hi, leaves[owner[found]], element[found])
        kind = np.full(len(value), 3)
        kind[found] = np.where(link >= 0, kinds[np.maximum(link, 0)], 3)
        return np.stack([_by_ray(owner, value, found & (kind == k), len(leaves), rays)
                         for k in range(4)])
    lands = seen >= 0
    at = np.searchsorted(leaves, seen[lands])
    value = np.zeros((len(seen), X.shape[1]))
    value[lands] = X[at]
    if not E.any():
        return booked(value, lands, seen), owner, lands, hit
    w_ray, light, per_E = _direct_weights(h, _Lights(h, leaves, E), occluders, x,
                                          h.normal[leaves[owner]], d, seen, point, rng)
    E_both = np.concatenate([E, E], axis=1)
    # the emission a ray sees is weighted; its reflected part (B - E) is not
    value[lands] -= (1.0 - w_ray[lands, None]) * E_both[at]
    sampled = light >= 0
    light_value = np.zeros_like(value)
    light_value[sampled] = per_E[sampled, None] * E_both[np.searchsorted(leaves, light[sampled])]
    return booked(value, lands, seen) + booked(light_value, sampled, light), owner, lands, hit


def power_ledger(solution, rays=64, seed=0, tris=None, occluders=None):
    """The power of one gather of a solution's radiosity, booked by mechanism.

    Parameters
    ----------
    solution : Solution
        With its ``transport``.
    rays : int
        Cosine rays per leaf.
    seed : int
    tris, occluders : optional
        ``scene_triangles(solution)``, when already made.

    Returns
    -------
    PowerLedger

    Examples
    --------
    >>> from solver import load_scene, solve
    >>> solution = solve(load_scene("data/cornell.toml"), method="hr")  # doctest: +SKIP
    >>> ledger = power_ledger(solution)                                 # doctest: +SKIP
    >>> dict(zip(MECHANISMS, ledger.added[:, 0]))                       # doctest: +SKIP
    """
    if tris is None:
        tris, occluders = scene_triangles(solution)
    h, links, T = solution.hierarchy, solution.links, solution.transport
    leaves, A = T.leaves, T.leaf_area
    B, E = solution.B, solution.E
    c, n_l = B.shape[1], len(leaves)
    X = np.concatenate([B, E], axis=1)  # the emitted part books the direct light
    exact, owner, lands, hit = _exact(h, links, T, X, E, tris, occluders, rays,
                                      np.random.default_rng(seed))
    raw = _raw_parts(h, links, T, X)
    H = np.concatenate([solution.H, T.irradiance(E)], axis=1)
    added = np.concatenate([raw - exact[:3], -exact[3:], (H - raw.sum(axis=0))[None]])
    # the same rays from the source side: the share of each leaf's power that lands
    share = [np.bincount(owner, mask, minlength=n_l) / rays
             for mask in (lands, hit & ~lands, ~hit)]
    sent = A[:, None] * B
    power = np.einsum("l,mlc->mc", A, added)
    surface = h.surface[leaves]
    area = np.bincount(surface, A, minlength=len(solution.scene.surfaces))
    per_surface = np.stack([[np.bincount(surface, A * a[:, k], minlength=len(area)) / area
                             for k in range(2 * c)] for a in added]).transpose(0, 2, 1)
    importance = solution.fields.get("importance")
    sensor = (None if importance is None else
              np.einsum("l,lc,lc,mlc->mc", A, importance, solution.rho, added[..., :c]))
    return PowerLedger(solution.emitted_power(), solution.absorbed_power(),
                       (share[2][:, None] * sent).sum(axis=0),
                       (share[1][:, None] * sent).sum(axis=0),
                       (share[0][:, None] * sent).sum(axis=0)
                       - (A[:, None] * exact.sum(axis=0)[:, :c]).sum(axis=0),
                       power[:, :c], power[:, c:], per_surface[..., :c], per_surface[..., c:],
                       sensor, rays)
