"""Energy balance of the Cornell box, and reproducibility of the jittered visibility."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import load_scene, make_surface, solve
from solver.config import TOLERANCES

CORNELL = Path(__file__).parents[2] / "data" / "cornell.toml"
WHITE = (0.725, 0.71, 0.68)


@pytest.fixture(scope="module")
def cornell():
    return load_scene(CORNELL)


def closed(scene, without=()):
    """The scene with a white front wall closing the box, less the named surfaces.

    Without its camera: the camera stands outside, where it would see only
    the front wall's back.
    """
    front = make_surface("front_wall", [[(0, 0, 0), (0.556, 0, 0), (0.556, 0.5488, 0),
                                         (0, 0.5488, 0)]], WHITE)
    kept = tuple(s for s in scene.surfaces if s.name not in without)
    return replace(scene, surfaces=kept + (front,), importance=())


def test_closed_empty_box_absorbs_what_it_emits(cornell):
    # no object rests on anything, nothing is one-sided-backed towards light:
    # every watt emitted is absorbed somewhere (1% as the issue asks)
    solution = solve(closed(cornell, without=("short_block", "tall_block")), method="hr")
    assert_allclose(solution.absorbed_power(), solution.emitted_power(), rtol=1e-2)


def test_emitted_is_absorbed_plus_escaped(cornell):
    # with the blocks, part of each floor leaf that straddles a block's footprint
    # is buried: the power it "reflects" there reaches nothing, as does the power
    # through the open front; the balanced operator must account for every watt
    escaped = {}
    for name, scene in (("closed", closed(cornell)), ("open", cornell)):
        solution = solve(scene, method="hr")
        total = solution.absorbed_power() + solution.escaped_power()
        assert_allclose(total, solution.emitted_power(), rtol=1e-4)  # solve rtol is 1e-6
        escaped[name] = solution.escaped_power() / solution.emitted_power()
    # the open front lets out a quarter or more; closing it leaves only the buried strips
    assert np.all(escaped["open"] > 0.2)
    assert np.all(escaped["closed"] < 0.1 * escaped["open"])


def test_same_seed_same_numbers_other_seed_close(cornell):
    a, b = solve(cornell, method="hr", seed=3), solve(cornell, method="hr", seed=3)
    np.testing.assert_array_equal(a.B, b.B)
    c = solve(cornell, method="hr", seed=4)
    mean = {k: np.array(v["radiosity"]) for k, v in a.stats["surfaces"].items()}
    other = {k: np.array(v["radiosity"]) for k, v in c.stats["surfaces"].items()}
    assert any(not np.array_equal(mean[k], other[k]) for k in mean), "the seed is used"
    for name in mean:
        # the default tolerance promises surface means within 2% of converged;
        # two seeds, each within 2%, then differ by at most 4%
        assert_allclose(other[name], mean[name], rtol=4e-2, err_msg=name)


def test_links_from_the_light_are_not_scaled_with_the_rest_of_a_row(cornell):
    # Transport.normalise makes each row of the closed box sum to 1 from its
    # links to reflecting leaves; the light's links keep the factors their
    # quadrature gave (capped only where they alone exceed the row), so the
    # direct irradiance is the unscaled gather of the emission
    solution = solve(closed(cornell, without=("short_block", "tall_block")), method="hr",
                     tol=1e-2)
    T = solution.transport
    E = solution.E
    assert T.emits.sum() > 0 and (T.tau_e <= 1).all()
    raw = T._gather(E)
    capped = T.tau_e < 1
    assert capped.mean() < 0.05, "the light's links rarely exceed a row"
    assert_allclose(T.irradiance(E)[~capped], raw[~capped], rtol=1e-12)
    # the rest makes up each row to the share of its hemisphere that its rays
    # found filled (visibility.covered), to the rounding of the sweeps that
    # balance the columns, where that share is near 1: 1 for most leaves, less
    # for those that also see the light's black back (the ceiling around it) or
    # a gap at an edge; a leaf that sees more of the opening keeps its links'
    row = T.row_sums()
    near = T.covered >= TOLERANCES.closed_share
    assert_allclose(row[near], T.covered[near], rtol=1e-3)
    assert_allclose(row[~near], T.coverage()[~near], rtol=1e-9)
    assert (T.covered == 1).mean() > 0.9 and (T.covered[near] < 1).any()
    assert (np.abs(T.tau - 1) > 1e-3).any(), "the rows were scaled"
