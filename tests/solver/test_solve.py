"""The solve's entry point and its state: settings kept, residuals reached, statistics."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import SolverConfig, analytic, solve
from solver.errors import ConfigError
from solver.hierarchy import roots_from_scene
from solver.links import evaluate
from solver.prepare import prepare_scene
from solver.sensors import solve_importance
from solver.solve import initial_links, prepare_state, solve_radiosity
from solver.visibility import Occluders

QUIET = {"progress": False}


@pytest.mark.parametrize("config, expected", [
    (SolverConfig(method="uniform", level=1, **QUIET), {"method": "uniform", "tol": None}),
    (SolverConfig(tol=0.25, **QUIET), {"method": "hr", "tol": 0.25}),
])
def test_a_config_keeps_its_method_and_tol(config, expected):
    """solve(config=...) once replaced the config's method and tol with "hr" and None."""
    stats = solve(analytic.parallel_squares(), config=config).stats
    assert {key: stats[key] for key in expected} == expected


def test_arguments_override_the_config():
    stats = solve(analytic.parallel_squares(), method="uniform", tol=0.5,
                  config=SolverConfig(method="hr", tol=0.25, **QUIET), level=1).stats
    assert (stats["method"], stats["tol"]) == ("uniform", 0.5)


def test_an_unknown_method_in_the_config_is_refused():
    with pytest.raises(ConfigError, match="'method' must be one of .*not 'bf'"):
        solve(analytic.parallel_squares(), config=SolverConfig(method="bf"))


def test_a_residual_of_zero_is_not_the_default():
    """rtol=0 asks for every digit; ``rtol or default`` read it as the default 1e-6."""
    state = prepare_state(analytic.parallel_squares(), SolverConfig(method="uniform", level=2,
                                                                    **QUIET))
    initial_links(state)
    T, _ = solve_radiosity(state, rtol=0.0)
    # GMRES run to the end of its iterations: the residual is rounding (~1e-16), far
    # below the default 1e-6 that would have been reached instead
    assert state.progress.residual < 1e-12
    solve_importance(state, T, np.ones(len(T.leaves)), warm=False, rtol=0.0)
    assert state.progress.importance_residual < 1e-12


def test_links_between_roots_no_occluder_can_come_between_cast_no_rays():
    """The shaft test's pairs are the occluders' own (``Occluders.must_cast``), not
    state another module sets on them."""
    prepared, _ = prepare_scene(analytic.perpendicular_squares())
    h, tris = roots_from_scene(prepared)
    receiver, source = np.array([0, 1]), np.array([1, 0])
    rng = np.random.default_rng(0)
    clear = Occluders(tris.triangles, clear_roots=np.ones((2, 2), bool))
    cleared = evaluate(h, receiver, source, clear, rng, SolverConfig())
    tested = Occluders(tris.triangles)
    traced = evaluate(h, receiver, source, tested, rng, SolverConfig())
    assert (clear.rays, tested.rays > 0) == (0, True)
    # nothing lies between two faces of a box corner: the rays find every one clear
    assert_allclose(cleared.F, traced.F, rtol=0, atol=0)


def test_each_pass_reports_what_the_final_solution_reports():
    """The solve's statistics are written once, for the passes and the end alike."""
    passes = []
    final = solve(analytic.parallel_squares(), tol=0.05, on_pass=passes.append, **QUIET)
    assert passes and all(set(p.stats) == set(final.stats) for p in passes)
