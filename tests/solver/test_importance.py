"""Importance: the adjoint of radiosity on the same links, and refinement driven by it."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import analytic, load_scene, make_surface, solve
from solver.errors import SceneError

CORNELL = Path(__file__).parents[2] / "data" / "cornell.toml"


@pytest.fixture(scope="module")
def cornell():
    return load_scene(CORNELL)


@pytest.mark.parametrize("method, settings", [("uniform", {"level": 1}), ("hr", {"tol": 1e-3})])
def test_duality_of_radiosity_and_importance(cornell, method, settings):
    # <S, B> = <I, E> is an identity of linear algebra once both systems are
    # solved: any gap beyond the solve tolerance is a bug in the transpose,
    # the areas, the push-pull or the balancing
    solution = solve(cornell, method=method, solve_rtol=1e-11, **settings)
    sensor = solution.stats["sensors"]["camera"]
    assert_allclose(sensor["adjoint"], sensor["direct"], rtol=1e-6)
    assert_allclose(sensor["image_mean"], sensor["direct"], rtol=1e-2)


def test_a_closed_box_no_light_reaches_gets_no_importance(cornell):
    # a sealed box beside the Cornell box: inward faces, invisible from outside
    faces = analytic.box_faces((1.0, 0.0, 0.0), (1.3, 0.3, 0.3))
    box = tuple(make_surface(f"sealed{k}", [f], 0.5) for k, f in enumerate(faces))
    scene = replace(cornell, surfaces=cornell.surfaces + box)
    solution = solve(scene, method="importance")
    sealed = solution.surface >= len(cornell.surfaces)
    assert np.all(solution.fields["importance"][sealed] == 0.0)
    assert solution.fields["importance"][~sealed].max() > 0.0


def test_importance_refines_less_and_meets_two_percent_at_the_sensor(cornell):
    reference = solve(cornell, method="hr", tol=2e-5)
    truth = np.mean(reference.stats["sensors"]["camera"]["direct"])
    solution = solve(cornell, method="importance")
    got = np.mean(solution.stats["sensors"]["camera"]["direct"])
    # the default tolerance's promise: the camera's mean radiance within 2%
    assert abs(got / truth - 1) < 0.02
    assert solution.stats["links"] < reference.stats["links"]


def test_unknown_importance_name_is_an_error(cornell):
    with pytest.raises(SceneError, match="no importance source named 'nope'"):
        solve(cornell, method="importance", importance=("nope",))


def test_importance_method_needs_a_source():
    with pytest.raises(SceneError, match="needs an \\[\\[importance\\]\\] source"):
        solve(analytic.parallel_squares(), method="importance")
