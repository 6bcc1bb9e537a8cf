"""The memory budget and the settings' ranges: a solve too big fails before it spends memory."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

import solver
from solver import budget
from solver.budget import MemoryBudget
from solver.config import BYTES_PER_LINK, SolverConfig, check_config
from solver.errors import BudgetError, ConfigError, NonFiniteError, SceneError
from solver.scene import Camera, Scene
from solver.solve import solve

SQUARE = [[(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]]
FACING = [[(0, 0, 1), (0, 1, 1), (1, 1, 1), (1, 0, 1)]]


def two_squares(E=1.0, importance=()):
    """The receiver of two_squares.toml under an emitter of ``E`` W/m^2, built in code."""
    return Scene("two", (solver.make_surface("emitter", FACING, 0.0, E),
                         solver.make_surface("receiver", SQUARE, 0.5)), importance=importance)


def test_budget_check_names_the_setting_and_keeps_the_peak():
    memory = MemoryBudget(10)
    memory.check("x", 3 * 2**20, "lower y")
    memory.check("x", 2 * 2**20, "lower y")
    assert memory.peak_mb == 3.0
    with pytest.raises(BudgetError, match=r"x would need about 20 MiB, more than the memory "
                                          r"budget of 10 MiB: lower y, or raise --memory-budget"):
        memory.check("x", 20 * 2**20, "lower y")
    assert memory.batch(2**20) == math.floor(budget.BATCH_SHARE * 10)


def test_default_budget_is_a_share_of_the_available_memory(monkeypatch):
    monkeypatch.setattr(budget, "available_mb", lambda: 1000.0)
    assert MemoryBudget().limit == budget.DEFAULT_SHARE * 1000 * 2**20
    assert MemoryBudget(64).limit == 64 * 2**20


def test_a_camera_of_ten_billion_pixels_is_refused_before_any_ray():
    camera = Camera("big", np.array([0.5, 0.5, 0.5]), np.array([0.5, 0.5, 0.0]),
                    np.array([0.0, 1.0, 0.0]), 45.0, (100_000, 100_000))
    with pytest.raises(BudgetError, match=r"pixels of camera 'big'.*lower its resolution"):
        solve(two_squares(importance=(camera,)), method="importance")


@pytest.mark.parametrize("settings, match", [
    ({"method": "uniform", "level": 30}, r"--level 30.*lower --level"),
    ({"method": "uniform", "level": 5000}, r"--level 5000's more than 6.81e\+38 elements"),
    ({"rays_per_link": 10**9}, r"one link's rays \(2,000,000,004\).*lower --rays-per-link"),
    ({"indirect_rays": 10**10}, r"one pixel's final-gather rays.*lower --indirect-rays"),
    # 2 roots at level 12: 3.4e7 leaves, 1.1e15 pairs, past the link budget
    ({"method": "uniform", "level": 12, "memory_budget_mb": 1e9}, r"initial links.*lower --level"),
])
def test_settings_beyond_the_budget_are_refused_before_any_work(settings, match):
    with pytest.raises(BudgetError, match=match):
        solve(two_squares(), **settings)


def test_stats_report_the_budget_and_the_largest_temporary():
    stats = solve(two_squares(), method="uniform", level=3, memory_budget_mb=512).stats
    assert stats["memory_budget_mb"] == 512.0
    # the largest estimate: the pairs of 2 * 4**3 leaves, at BYTES_PER_PAIR + BYTES_PER_LINK
    pairs = 128 * 127
    assert_allclose(stats["peak_temporaries_mb"],
                    pairs * (budget.BYTES_PER_PAIR + BYTES_PER_LINK) / 2**20, atol=5e-4)


def cluster_weights(max_rays):
    """The receiver weights (n, L) of the theatre's initial cluster links, and the rays cast,
    with visible_weights' rays in batches of at most ``max_rays``."""
    from solver.clusters import cluster_roots, initial_pairs
    from solver.hierarchy import roots_from_scene
    from solver.links import Links
    from solver.prepare import prepare_scene
    from solver.transport import ClusterTransfer
    from solver.visibility import Occluders

    scene, _ = prepare_scene(solver.load_scene("data/theater.toml"))
    h, tris = roots_from_scene(scene)
    h, tris = cluster_roots(h, tris, 8)
    occluders = Occluders(tris.triangles, max_rays=max_rays)
    r, s = initial_pairs(h, 1.5, 0.03 * occluders.diagonal)
    ones = np.ones(len(r))
    links = Links(r, s, ones, ones, 0 * ones, ones)
    links = links.take(links.clustered(h))
    T = ClusterTransfer.build(h, links, occluders=occluders, rng=np.random.default_rng(0))
    return h, links, T.Wr, occluders.rays


def test_visibility_rays_in_batches_from_the_budget():
    h, links, one, rays = cluster_weights(None)
    _, _, fits, rays_fits = cluster_weights(10**9)
    assert (one != fits).nnz == 0 and rays_fits == rays  # a batch that holds all: the same
    _, _, small, rays_small = cluster_weights(256)
    assert rays_small == rays  # every link casts its rays, in 15 batches
    for Wr in (one, small):  # each receiver's weights keep their area-weighted mean of 1
        assert_allclose(Wr.T @ h.area, h.area[links.receiver], rtol=1e-12)
    # other draws of the ray ends: roots seen by one draw and hidden by the other are few
    # (1.9% of the entries are visible, 0.4% of those flip between seeds)
    assert ((one > 0) != (small > 0)).nnz <= 0.05 * (one > 0).nnz


@pytest.mark.parametrize("settings, setting", [
    ({"tol": float("nan")}, "tol"), ({"tol": float("inf")}, "tol"), ({"tol": -1.0}, "tol"),
    ({"method": "foo"}, "method"), ({"seed": -1}, "seed"), ({"level": 1.5}, "level"),
    ({"rays_per_link": 0}, "rays_per_link"), ({"memory_budget_mb": 0}, "memory_budget_mb"),
    ({"oracle": "x"}, "oracle"), ({"max_links": 0}, "max_links"), ({"bogus": 1}, "bogus"),
])
def test_settings_out_of_range_raise_config_errors(settings, setting):
    with pytest.raises(ConfigError) as raised:
        solve(two_squares(), **settings)
    assert raised.value.setting == setting
    assert str(raised.value).startswith(f"setting {setting!r} ")


def test_the_default_config_is_in_range():
    check_config(SolverConfig())


def test_solve_of_something_not_a_scene_is_a_scene_error():
    with pytest.raises(SceneError, match="needs a solver.Scene, not NoneType"):
        solve(None)


@pytest.mark.parametrize("E", [1e101, 1e308])
def test_emission_beyond_the_finite_range_is_refused(E):
    with pytest.raises(SceneError, match=r"surface 'emitter': field 'emission'"):
        solver.make_surface("emitter", FACING, 0.0, E)
    surface = solver.make_surface("emitter", FACING, 0.0, 1.0)
    scene = Scene("two", (replace(surface, E=np.full(3, E)),
                          solver.make_surface("receiver", SQUARE, 0.5)))
    with pytest.raises(SceneError, match=r"surface 'emitter': field 'emission': must be in"):
        solve(scene)


def test_the_largest_emission_solves_to_finite_radiosity():
    # B = E on the emitter, 0.5 F E on the receiver (F = 0.19982, Howell C-11), at 1e100
    solution = solve(two_squares(E=1e100), method="hr")
    receiver = solution.stats["surfaces"]["receiver"]["radiosity"]
    assert_allclose(receiver, 0.5 * 0.19982 * 1e100, rtol=5e-3)
    assert math.isfinite(solution.stats["residual"])


def test_a_non_finite_residual_is_an_error():
    from solver.transport import solve_fixed_point

    def diverges(x):  # what a bounce past float64 gives back
        return np.full_like(x, np.nan)
    with pytest.raises(NonFiniteError, match="diverged"):
        solve_fixed_point(diverges, np.ones((3, 1)), None, 1e-6, 10)


@pytest.mark.parametrize("call, match", [
    (lambda: solver.make_surface("x", None, 0.5), r"field 'polygons': must be an array, not None"),
    (lambda: solver.make_surface("x", SQUARE, "a"), r"field 'reflectance': must be a number"),
    (lambda: solver.make_surface(None, SQUARE, 0.5), r"field 'name': must be a string, not None"),
    (lambda: solver.make_surface("x", SQUARE, 0.5, E="e"), r"field 'emission'"),
    (lambda: solver.load_scene(None), r"must be a path \(str or os.PathLike\), not NoneType"),
    (lambda: solver.load_scene(3), r"not int"),
])
def test_api_misuse_raises_scene_errors(call, match):
    with pytest.raises(SceneError, match=match):
        call()


def test_the_final_gather_in_batches_from_the_budget():
    # rays 0: no random draws, so batches of points give the same sums in another order
    from solver.final_gather import gather_at
    from solver.hierarchy import roots_from_scene
    from solver.visibility import Occluders

    solution = solve(two_squares(), method="hr")
    h, T, leaves = solution.hierarchy, solution.transport, solution.leaves
    B = solution.B[:, :T.rho.shape[1]]
    x = h.centroid[leaves]
    _, triangles = roots_from_scene(solution.scene)
    one = Occluders(triangles.triangles)
    small = Occluders(triangles.triangles, max_rays=200)  # a few points a batch
    H = [gather_at(h, solution.links, T, B, leaves, x, occ, np.random.default_rng(0), 0)
         for occ in (one, small)]
    assert_allclose(H[1], H[0], rtol=1e-12, atol=1e-15)
    # and the points' irradiance is the leaves' (centroids: one quadrature cell's worth)
    assert_allclose(H[0].sum(), T.irradiance(B).sum(), rtol=0.05)
