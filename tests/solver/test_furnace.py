"""The furnace: a closed box with uniform E and rho has B = E / (1 - rho) everywhere."""
from __future__ import annotations

import pytest
from numpy.testing import assert_allclose

from solver import analytic, solve


@pytest.mark.parametrize("rho", [0.5, 0.9, 0.99])
@pytest.mark.parametrize("method, settings", [("uniform", {"level": 2}), ("hr", {"tol": 1e-2})])
def test_every_leaf_reaches_E_over_one_minus_rho(rho, method, settings):
    # a non-cubic box, so that the faces differ in size and shape; hr at a coarse
    # tolerance still refines several levels (the furnace's B is large)
    solution = solve(analytic.furnace(rho, E=1.0, hi=(1.0, 1.5, 0.7)), method=method,
                     **settings)
    assert solution.stats["residual"] < 1e-5
    # 0.5% as the issue asks; at rho = 0.99 a form-factor row sum off by 5e-5
    # would already break it, so this checks that each leaf's links cover its
    # hemisphere exactly once
    assert_allclose(solution.B, 1.0 / (1.0 - rho), rtol=5e-3)
