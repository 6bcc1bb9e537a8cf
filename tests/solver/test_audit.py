"""The energy audit: its books close, and its references meet closed forms."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import analytic, make_surface, solve
from solver.audit import MECHANISMS, leaf_order, power_ledger, surface_audit
from solver.geometry import subdivide
from solver.path_tracing import trace_surfaces
from solver.scene import Scene

# A Monte Carlo estimate must land within this many standard errors of the truth.
SIGMAS = 4.0


def lit_box(levels=1):
    """A closed 1 x 1.5 x 0.7 m box, faces inward and tiled, its top centre tile a lamp.

    Tiled so that a clustered solve has roots to cluster.
    """
    faces = analytic.box_faces(hi=(1.0, 1.5, 0.7))
    for _ in range(levels):
        faces = subdivide(faces, np.zeros(len(faces), bool)).reshape(-1, 4, 3)
    top = np.isclose(faces[:, :, 2], 0.7).all(axis=1)
    centre = faces.mean(axis=1)
    lamp = top & (np.abs(centre[:, 0] - 0.5) < 0.3) & (np.abs(centre[:, 1] - 0.75) < 0.4)
    return Scene("lit box", (make_surface("walls", faces[~lamp], 0.6),
                             make_surface("lamp", faces[lamp], 0.3, 5.0)))


@pytest.fixture(scope="module")
def closed_ledger():
    solution = solve(lit_box(), method="hr", tol=1e-3, clusters=True, cluster_roots=4)
    return solution, power_ledger(solution, rays=256, seed=1)


def test_closed_box_loses_nothing_and_its_books_close(closed_ledger):
    solution, ledger = closed_ledger
    assert solution.hierarchy.is_cluster.any(), "the solve must have cluster links to book"
    # inward faces of a closed box: every ray from every leaf lands on a front
    assert_array_equal(ledger.escaped, 0.0)
    assert_array_equal(ledger.onto_backs, 0.0)
    # emitted = absorbed + escaped + onto backs - added + reciprocity holds to the
    # residual of the solve (1e-6 relative), whatever the rays found
    assert_allclose(ledger.balance(), 0.0, atol=1e-5 * ledger.emitted.max())
    # the rays leaving and arriving count the same power but for their noise
    # (256 rays per leaf: well under 2% of the emitted power)
    assert np.all(np.abs(ledger.reciprocity) < 0.02 * ledger.emitted)


def test_open_squares_escape_what_the_closed_form_says():
    # uniform: every pair of leaves is linked, so no cluster, unrefined or uncovered
    # link can be booked; the emitter sends 1 - F into the sky, the receiver
    # (B = rho E F) 1 - F of its own; F from Howell's catalogue
    E, rho, F = 1.0, 0.5, analytic.F_PARALLEL_SQUARES
    solution = solve(analytic.parallel_squares(E=E, rho=rho), method="uniform", level=2)
    ledger = power_ledger(solution, rays=1024, seed=2)
    for name in ("cluster", "unrefined", "uncovered"):
        assert_array_equal(ledger.added[MECHANISMS.index(name)], 0.0)
    escaped = E * (1 - F) + rho * E * F * (1 - F)
    # 16 leaves x 1024 rays on each square: the escaping share's standard error is
    # sqrt(F (1 - F) / 16384) ~ 0.003, so 2% is over four of them
    assert_allclose(ledger.escaped, escaped, rtol=0.02)
    assert_allclose(ledger.balance(), 0.0, atol=1e-5)
    # the leaf links' quadrature is within a few 0.1% of the exact transfer
    assert np.all(np.abs(ledger.added[MECHANISMS.index("leaf")]) < 0.01 * ledger.emitted)


def test_leaf_order_gives_every_element_its_leaves(closed_ledger):
    solution, _ = closed_ledger
    h, T = solution.hierarchy, solution.transport
    lo, hi = leaf_order(h, T.P)
    # the leaves' positions are a permutation, and each element's range holds
    # exactly the leaves the push matrix puts under it
    assert_array_equal(np.sort(lo[T.leaves]), np.arange(len(T.leaves)))
    under = (lo[T.leaves][:, None] >= lo[None]) & (lo[T.leaves][:, None] < hi[None])
    assert_array_equal(under, T.P.toarray() > 0)


@pytest.mark.parametrize("rho", [0.5, 0.9])
def test_traced_furnace_irradiance_is_E_over_1_minus_rho(rho):
    # every face emits E: B = H = E / (1 - rho) on every surface
    traced = trace_surfaces(analytic.furnace(rho, E=1.0, hi=(1.0, 1.5, 0.7)), points=256,
                            samples=4, seed=3)
    exact = 1.0 / (1.0 - rho)
    assert np.all(traced.stderr < 0.05 * exact), "enough paths to mean something"
    assert np.all(np.abs(traced.H - exact) < SIGMAS * traced.stderr)


def test_traced_square_under_a_square_light_gathers_E_F():
    # the receiver's mean irradiance is E times the area form factor
    E, F = 2.0, analytic.F_PARALLEL_SQUARES
    traced = trace_surfaces(analytic.parallel_squares(E=E, rho=0.5), points=4096, samples=1,
                            seed=4)
    receiver = traced.names.index("receiver")
    assert np.all(traced.stderr[receiver] < 0.01 * E * F)
    assert np.all(np.abs(traced.H[receiver] - E * F) < SIGMAS * traced.stderr[receiver])
    assert_allclose(traced.B[receiver], 0.5 * traced.H[receiver], rtol=1e-12)


def test_surface_audit_compares_the_solution_with_the_tracer():
    solution = solve(analytic.parallel_squares(E=1.0, rho=0.5), method="hr")
    audit = surface_audit(solution, points=2048, samples=1, seed=5)
    receiver = audit.names.index("receiver")
    assert_allclose(audit.solver[receiver], solution.surface_mean(solution.H)[receiver])
    # hr at its default keeps the receiver's irradiance within 1% of E F
    assert np.all(np.abs(audit.ratio[receiver] - 1) < 0.01 + SIGMAS * audit.stderr[receiver]
                  / audit.traced[receiver])


def test_odd_point_counts_are_refused():
    with pytest.raises(ValueError, match="even"):
        trace_surfaces(analytic.parallel_squares(), points=3)
