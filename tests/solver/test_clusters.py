"""Clusters of roots: the tree, the initial links, cluster form factors, solves through them."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import analytic, geometry, solve
from solver.clusters import cluster_roots, initial_pairs, split_self_links
from solver.config import SolverConfig
from solver.hierarchy import roots_from_scene
from solver.links import evaluate, evaluate_batches
from solver.scene import Scene
from solver.scene_loader import make_surface
from solver.transport import Transport
from solver.visibility import Occluders


def tiled(faces, levels):
    """(f * 4**levels, 4, 3) float64: quads split ``levels`` times."""
    for _ in range(levels):
        faces = geometry.subdivide(faces, np.zeros(len(faces), bool)).reshape(-1, 4, 3)
    return faces


def tiled_furnace(rho, levels=2):
    """The furnace box (analytic.furnace's proportions) with each face tiled into roots."""
    faces = tiled(analytic.box_faces(hi=(1.0, 1.5, 0.7)), levels)
    return Scene("tiled furnace", (make_surface("box", faces, rho, 1.0),))


def scattered_squares(rng, count=60):
    """Small randomly placed and oriented squares: a cloud for the tree to sort."""
    centre = rng.uniform(-3, 3, (count, 3))
    u = rng.normal(size=(count, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(u, rng.normal(size=(count, 3)))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    size = rng.uniform(0.05, 0.4, (count, 1, 1))
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    quads = centre[:, None] + size * (corners[None, :, :1] * u[:, None]
                                      + corners[None, :, 1:] * v[:, None])
    return Scene("cloud", (make_surface("squares", quads, 0.5, 0.0, two_sided=True),))


def clustered(scene, leaf_size, group=None):
    h, triangles = roots_from_scene(scene)
    return cluster_roots(h, triangles, leaf_size, group)


def halves(scene, seed=7):
    """A random split of the roots into two groups (an emitter tree and the rest)."""
    h, _ = roots_from_scene(scene)
    return np.random.default_rng(seed).random(len(h)) < 0.3


@pytest.mark.parametrize("leaf_size", [1, 3, 8])
def test_every_cluster_covers_consecutive_roots_that_its_children_partition(leaf_size):
    h, triangles = clustered(scattered_squares(np.random.default_rng(4)), leaf_size)
    roots, clusters = h.roots, np.flatnonzero(h.is_cluster)
    assert_array_equal(roots, np.arange(len(roots)))  # roots first, clusters after
    assert ((h.parent < 0) & h.is_cluster).sum() == 1
    assert_array_equal(h.span[np.flatnonzero((h.parent < 0) & h.is_cluster)[0]], [0, len(roots)])
    kids, owner = h.children(clusters)
    # the children of a cluster tile its span, in order, and point back at it
    assert_array_equal(h.parent[kids], clusters[owner])
    first = np.searchsorted(owner, np.arange(len(clusters)))
    last = np.append(first[1:], len(owner)) - 1
    assert_array_equal(h.span[kids[first], 0], h.span[clusters, 0])
    assert_array_equal(h.span[kids[last], 1], h.span[clusters, 1])
    assert_array_equal(h.span[kids[1:], 0][owner[1:] == owner[:-1]],
                       h.span[kids[:-1], 1][owner[1:] == owner[:-1]])
    leaf_clusters = clusters[h.n_children[clusters] != 2] if leaf_size > 2 else clusters[
        ~h.is_cluster[h.first_child[clusters]]]
    assert (h.n_children[leaf_clusters] <= max(leaf_size, 2)).all()
    # area is the roots' total; every root vertex lies in the cluster's sphere
    cumulative = np.concatenate([[0.0], np.cumsum(h.area[roots])])
    lo, hi = h.span[clusters].T
    assert_allclose(h.area[clusters], cumulative[hi] - cumulative[lo], rtol=1e-12)
    owner_of_root = np.repeat(np.arange(len(clusters)), hi - lo)
    member = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)])
    reach = np.linalg.norm(h.vertices[member] - h.centroid[clusters[owner_of_root]][:, None],
                           axis=2).max(axis=1)
    assert (reach <= h.radius[clusters[owner_of_root]] * (1 + 1e-12)).all()
    # the occluder triangles still name the root they belong to
    _, normal = geometry.area_normal(triangles.triangles)
    assert_allclose(normal, h.normal[triangles.front], atol=1e-12)


def test_each_group_gets_a_tree_of_its_own():
    scene = scattered_squares(np.random.default_rng(4))
    group = halves(scene)
    h, triangles = clustered(scene, 3, group)
    tops = np.flatnonzero((h.parent < 0) & h.is_cluster)
    assert len(tops) == 2
    # the reordered roots of each top are those of one group (the triangles name them)
    _, normal = geometry.area_normal(triangles.triangles)
    assert_allclose(normal, h.normal[triangles.front], atol=1e-12)
    member = np.zeros(len(h.roots), int)
    for k, top in enumerate(tops):
        member[h.span[top, 0]:h.span[top, 1]] = k
    original = roots_from_scene(scene)[0]
    def keys(g, ids):  # a two-sided square's roots share a centroid, not a normal
        return [tuple(np.round(np.concatenate([g.centroid[i], g.normal[i]]), 9)) for i in ids]
    key = set(keys(original, np.flatnonzero(group)))
    in_group = np.array([k in key for k in keys(h, h.roots)])
    assert len(set(member[in_group])) == 1 and len(set(member[~in_group])) == 1
    assert set(member[in_group]) != set(member[~in_group])


@pytest.mark.parametrize("grouped", [False, True])
@pytest.mark.parametrize("separation, small", [(1.0, 0.0), (1.5, 0.0), (1.5, 0.5), (3.0, 10.0)])
def test_initial_links_cover_every_ordered_pair_of_distinct_roots_exactly_once(separation, small,
                                                                               grouped):
    scene = scattered_squares(np.random.default_rng(5))
    h, _ = clustered(scene, 4, halves(scene) if grouped else None)
    receiver, source = initial_pairs(h, separation, small)
    r = len(h.roots)
    count = np.zeros((r, r), int)
    for a, b in zip(receiver, source):
        count[h.span[a, 0]:h.span[a, 1], h.span[b, 0]:h.span[b, 1]] += 1
    # a root's own pair is covered only by a small cluster's link with itself
    diagonal = np.diag(count)
    assert_array_equal(count[~np.eye(r, dtype=bool)], 1)
    own = receiver == source
    assert h.is_cluster[receiver[own]].all() and (h.radius[receiver[own]] <= small).all()
    assert set(diagonal) <= {0, 1} and (diagonal.sum() == 0) == (not own.any())
    if small == 0.0:
        kept = h.is_cluster[receiver] | h.is_cluster[source]
        centre = np.linalg.norm(h.centroid[receiver] - h.centroid[source], axis=1)
        both = h.is_cluster[receiver] & h.is_cluster[source]
        assert (centre[both] > separation * (h.radius[receiver] + h.radius[source])[both]).all()
        assert kept.any()


def test_a_split_self_link_covers_the_cluster_with_itself_once():
    h, _ = clustered(scattered_squares(np.random.default_rng(6)), 4)
    top = np.flatnonzero((h.parent < 0) & h.is_cluster)
    receiver, source = split_self_links(h, top)
    r = len(h.roots)
    count = np.zeros((r, r), int)
    for a, b in zip(receiver, source):
        count[h.span[a, 0]:h.span[a, 1], h.span[b, 0]:h.span[b, 1]] += 1
    assert_array_equal(count[~np.eye(r, dtype=bool)], 1)


@pytest.mark.parametrize("build, expected, points", [
    # Howell C-11: the clusters are apart; 20,000 pairs give a standard deviation ~0.4%
    (analytic.parallel_squares, 0.19982, 20_000),
    # Howell C-14: the clusters touch along an edge, where 1/r^2 gives the estimate a
    # heavy tail (at 2,000 pairs, +28% +- 50%): why touching clusters are split
    # rather than linked (clusters.initial_pairs) unless small
    (analytic.perpendicular_squares, 0.20004, 200_000),
])
def test_cluster_link_form_factor_is_an_unbiased_estimate(build, expected, points):
    # each square tiled into 16 roots, the two squares' clusters linked directly
    tiles = tuple(make_surface(s.name, tiled(s.vertices[s.faces], 2), s.rho[0], s.E[0])
                  for s in build().surfaces)
    h, triangles = clustered(Scene("squares", tiles), 16)
    top = np.flatnonzero((h.parent < 0) & h.is_cluster)[0]
    a, b = h.children(np.array([top]))[0]
    config = SolverConfig(cluster_points=points, rays_per_link=64)
    links = evaluate(h, np.repeat([a, b], 4), np.repeat([b, a], 4),
                     Occluders(triangles.triangles), np.random.default_rng(0), config)
    # reciprocity: the two squares have equal areas, so F is the same both ways
    assert_allclose(links.F.mean(), expected, rtol=0.015)  # > 3 standard deviations
    assert_allclose(links.V, 1.0)  # nothing between them


def test_clustered_furnace_keeps_energy_and_stays_near_E_over_one_minus_rho():
    rho = 0.5
    solution = solve(tiled_furnace(rho), method="hr", tol=1e-3, clusters=True)
    h, links = solution.hierarchy, solution.links
    assert (h.is_cluster[links.receiver] | h.is_cluster[links.source]).any()
    stats = solution.stats
    # the balanced operator conserves energy exactly: nothing escapes a closed box
    # but what its links miss, and that is accounted for
    assert_allclose(np.add(stats["absorbed_power_w"], stats["escaped_power_w"]),
                    stats["emitted_power_w"], rtol=1e-5)
    # every leaf of a closed box is enclosed, so its row is scaled to 1
    # (Transport.normalise) whatever its cluster links hand it: the uniform E
    # is then an eigenvector and B = E / (1 - rho) to rounding (without the
    # scaling a face misses its own factor by up to ~5% at separation 1.5)
    assert_allclose(solution.B, 1.0 / (1.0 - rho), rtol=1e-9)


def test_duality_holds_through_cluster_links():
    # <S, B> = <I, E> is linear algebra: the oriented push and pull of the cluster
    # links must be transposed exactly in the adjoint
    faces = tiled(analytic.box_faces(hi=(1.0, 1.5, 0.7)), 2)
    emitter = faces[:16]
    scene = Scene("box", (make_surface("light", emitter, 0.0, 5.0),
                          make_surface("walls", faces[16:], 0.7)),
                  importance=(analytic_camera(),))
    solution = solve(scene, method="importance", tol=1e-2, clusters=True, solve_rtol=1e-12)
    sensor = solution.stats["sensors"]["cam"]
    assert_allclose(sensor["adjoint"], sensor["direct"], rtol=1e-6)


def analytic_camera():
    from solver.scene import Camera
    return Camera("cam", np.array([0.5, 0.75, 0.35]), np.array([0.5, 1.5, 0.3]),
                  np.array([0.0, 0.0, 1.0]), 60.0, (16, 12))


def test_orientation_weights_send_a_clusters_light_only_to_faces_turned_towards_it():
    # a far light above two tiled plates side by side, one facing it and one
    # facing away: the receiving cluster's irradiance goes to the facing plate only
    up = tiled(analytic.square(0.0)[None], 1)
    down = tiled(analytic.square(0.0, facing=-1.0)[None], 1) + np.array([1.5, 0.0, 0.0])
    lamp = tiled(np.stack([analytic.square(0.0, facing=-1.0),
                           analytic.square(0.0, facing=-1.0) + [1.0, 0.0, 0.0]]), 1)
    lamp = lamp * np.array([0.2, 0.2, 1.0]) + np.array([1.05, 0.4, 5.0])
    scene = Scene("plates", (make_surface("up", up, 0.5), make_surface("down", down, 0.5),
                             make_surface("lamp", lamp, 0.0, 1.0)))
    h, triangles = clustered(scene, 8)
    # the tree splits along z, the longest axis: the plates' cluster, then the lamp's
    plates, light = h.children(np.flatnonzero((h.parent < 0) & h.is_cluster))[0]
    assert set(h.surface[h.children(np.array([plates]))[0]]) == {0, 1}
    links = evaluate(h, np.array([plates]), np.array([light]), Occluders(triangles.triangles),
                     np.random.default_rng(1), SolverConfig(cluster_points=4000))
    T = Transport.build(h, links, np.array([[0.5], [0.5], [0.0]]), normalise=False)
    H = T.coverage()
    on = h.surface[T.leaves]
    assert (H[on == 1] == 0).all() and (H[on == 0] > 0).all() and (H[on == 2] == 0).all()
    # and all the link carries: area times mean irradiance is the link's power
    assert_allclose((T.leaf_area * H).sum(), h.area[plates] * links.F[0], rtol=1e-12)


def test_visible_weights_give_a_shadowed_face_nothing():
    # two plates side by side under a lamp, a board between the lamp and the
    # second: orientation alone shares the lamp's light, visibility does not
    up = tiled(analytic.square(0.0)[None], 1)
    lamp = analytic.square(0.0, facing=-1.0)[None] * np.array([0.2, 0.2, 1.0]) + [1.0, 0.4, 5.0]
    board = analytic.square(0.0)[None] * np.array([1.2, 1.2, 1.0]) + [1.4, -0.1, 1.0]
    scene = Scene("shadow", (make_surface("lit", up, 0.5),
                             make_surface("dark", up + [1.5, 0, 0], 0.5),
                             make_surface("board", board, 0.5, two_sided=True),
                             make_surface("lamp", lamp, 0.0, 1.0)))
    # the plates in a tree (one cluster) of their own
    h, triangles = clustered(scene, 8, roots_from_scene(scene)[0].surface >= 2)
    occluders = Occluders(triangles.triangles)
    plates = h.parent[np.flatnonzero(h.surface == 0)[0]]
    assert_array_equal(np.sort(h.surface[h.children(np.array([plates]))[0]]), [0] * 4 + [1] * 4)
    light = np.flatnonzero(h.surface == 3)[0]
    links = evaluate(h, np.array([plates]), np.array([light]), occluders,
                     np.random.default_rng(1), SolverConfig(cluster_points=4000))
    assert 0.2 < links.V[0] < 0.8, "the board hides part of the cluster"
    rho = np.array([[0.5], [0.5], [0.5], [0.0]])
    for seen in (True, False):
        T = Transport.build(h, links, rho, normalise=False,
                            **({"occluders": occluders, "rng": np.random.default_rng(2)}
                               if seen else {}))
        H, on = T.coverage(), h.surface[T.leaves]
        assert (H[on == 0] > 0).all()
        assert (H[on == 1] == 0).all() == seen, "visibility decides the dark plate's share"
        # either way the link's power is all handed out
        assert_allclose((T.leaf_area * H).sum(), h.area[plates] * links.F[0], rtol=1e-12)


def test_links_asked_both_ways_keep_reciprocity_and_skip_blocked_returns():
    # a cluster link's Monte Carlo estimate serves both directions: A_i F_ij = A_j F_ji
    # to rounding (independent estimates would differ by their noise)
    h, triangles = clustered(scattered_squares(np.random.default_rng(4)), 3)
    receiver, source = initial_pairs(h, 1.5, 0.0)
    links = evaluate_batches(h, receiver, source, Occluders(triangles.triangles),
                             np.random.default_rng(0), SolverConfig())
    n = len(h)
    key, reverse = links.receiver * n + links.source, links.source * n + links.receiver
    clustered_ = (h.is_cluster[links.receiver] | h.is_cluster[links.source]) & (reverse != key)
    order = np.argsort(key)
    partner = order[np.searchsorted(key, reverse[clustered_], sorter=order)]
    assert_array_equal(key[partner], reverse[clustered_])
    assert_allclose(h.area[links.receiver[clustered_]] * links.F[clustered_],
                    h.area[links.source[clustered_]] * links.F[partner], rtol=1e-12)
    assert len(np.unique(key)) == len(key)


def test_a_face_pair_blocked_one_way_is_not_cast_the_other_way():
    # two faces hidden from each other by a plate: the second direction casts no rays
    squares = analytic.parallel_squares().surfaces
    plate = make_surface("plate", [[[-1, -1, 0.5], [2, -1, 0.5], [2, 2, 0.5], [-1, 2, 0.5]]],
                         0.0, two_sided=True)
    h, triangles = roots_from_scene(Scene("hidden", squares + (plate,)))
    occluders = Occluders(triangles.triangles)
    a, b = 0, 1
    one_way = evaluate_batches(h, np.array([b]), np.array([a]), occluders,
                               np.random.default_rng(0), SolverConfig())
    rays = occluders.rays
    both = evaluate_batches(h, np.array([a, b]), np.array([b, a]), occluders,
                            np.random.default_rng(0), SolverConfig())
    assert len(one_way) == len(both) == 0
    assert rays > 0 and occluders.rays == 2 * rays
