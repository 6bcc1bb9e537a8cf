"""Footprints of closed objects resting on a face (solver.footprints), cut into it."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from solver import make_surface, solve
from solver.audit import power_ledger
from solver.footprints import footprints
from solver.geometry import area_normal
from solver.prepare import prepare_scene
from solver.scene import Scene
from tests.solver.test_prepare import FLOOR, HOVER, inside

TOL = 1e-6


def prism(ring, height, z=0.0, outward=True):
    """An open-bottomed prism on the ring (n, 2) of xy corners, counter-clockwise from
    above: its sides and its top (a fan of triangles past 4 corners), facing out (or in)."""
    ring = np.asarray(ring, float)
    low = np.column_stack([ring, np.full(len(ring), z)])
    high = low + [0, 0, height]
    sides = [[low[k], low[(k + 1) % len(ring)], high[(k + 1) % len(ring)], high[k]]
             for k in range(len(ring))]
    top = [high] if len(ring) <= 4 else [high[[0, k, k + 1]] for k in range(1, len(ring) - 1)]
    polys = [*sides, *top]
    return [np.asarray(p)[::1 if outward else -1] for p in polys]


def found(objects):
    """``footprints`` of the floor with ``objects`` (lists of polygons) on it."""
    faces = [FLOOR] + [p for polys in objects for p in polys]
    poly = np.array([np.concatenate([p, p[-1:].repeat(4 - len(p), axis=0)]) for p in faces])
    return footprints(poly, TOL)


BOX = [[0.5, 0.5], [1.1, 0.5], [1.1, 0.9], [0.5, 0.9]]
RESTING = {
    "a box": BOX,
    "a turned box": [[1.0, 0.4], [1.5, 0.8], [1.1, 1.3], [0.6, 0.9]],
    "a triangular prism": [[0.3, 0.3], [0.9, 0.4], [0.5, 0.8]],
}


@pytest.mark.parametrize("name", RESTING)
def test_a_closed_object_resting_on_the_floor_has_its_outline_as_footprint(name):
    ring = np.array(RESTING[name], float)
    outline, base = found([prism(ring, 0.4)])
    assert_array_equal(base, [0])
    corners = np.unique(outline[0].round(9), axis=0)
    assert_allclose(corners, np.unique(np.column_stack([ring, np.zeros(len(ring))]).round(9),
                                       axis=0), atol=1e-12)
    # counter-clockwise about the floor's normal, as imprint takes its outlines
    assert area_normal(outline)[1][0, 2] > 0


@pytest.mark.parametrize("name, polys", [
    ("a well: its sides face in", prism(BOX, 0.4, outward=False)),
    ("a side missing", prism(BOX, 0.4)[1:]),
    ("1 cm above the floor", prism(BOX, 0.4, z=0.01)),
    ("a pentagon: left to the contact lines",
     prism([[0.5, 0.5], [1.1, 0.5], [1.3, 0.8], [0.8, 1.1], [0.4, 0.9]], 0.4)),
])
def test_what_is_no_closed_footprint_is_not_cut(name, polys):
    outline, base = found([polys])
    assert len(outline) == 0 and len(base) == 0


def floor_with(objects, hover=HOVER):
    """The floor's prepared faces (k, 4, 3) with ``objects`` (lists of polygons) on it."""
    surfaces = (make_surface("floor", [FLOOR], 0.5),
                *(make_surface(f"box{i}", polys, 0.5) for i, polys in enumerate(objects)))
    prepared, _ = prepare_scene(Scene("boxes", surfaces), hover=hover)
    floor = prepared.surfaces[0]
    return floor.vertices[floor.faces]


def test_the_floor_is_cut_along_the_footprint():
    ring = np.array(RESTING["a turned box"])
    faces = floor_with([prism(ring, 0.4)])
    area, _ = area_normal(faces)
    # the pieces tile the floor (its area to rounding, each point in one piece) and the
    # pieces under the box add up to its footprint, 0.41 m^2 by the shoelace formula
    assert_allclose(area.sum(), 4.0, rtol=1e-12)
    points = np.column_stack([np.random.default_rng(0).random((20000, 2)) * 2, np.zeros(20000)])
    assert_array_equal(inside(faces, points).sum(axis=0), 1)
    footprint = np.column_stack([ring, np.zeros(4)])[None]
    under = inside(footprint, faces.mean(axis=1))[0]
    x, y = ring.T
    # (the cuts' corners are found to the contact tolerance, 1e-5 of the diagonal)
    assert_allclose(area[under].sum(), 0.5 * abs(x @ np.roll(y, -1) - y @ np.roll(x, -1)),
                    rtol=1e-6)
    assert len(floor_with([prism(ring, 0.4)], hover=0.0)) == 1, "hover 0: not cut"


def test_the_footprint_sends_nothing_into_the_box():
    # a floor leaf straddling the box's footprint spreads its radiosity over the covered
    # part, and that part's share goes into the box's black insides (the backs of its
    # faces): 1.2% of the emitted power at hr 1e-1 uncut (0.14% at 1e-2, where the
    # floor is split finer), none once cut
    light = np.array([[0.8, 0.8, 1.5], [0.8, 1.2, 1.5], [1.2, 1.2, 1.5], [1.2, 0.8, 1.5]])
    scene = Scene("box", (make_surface("floor", [FLOOR], 0.5),
                          make_surface("box", prism(RESTING["a turned box"], 0.4), 0.5),
                          make_surface("light", [light], 0.0, 100.0)))
    backs = {}
    for hover in (0.0, HOVER):
        ledger = power_ledger(solve(scene, method="hr", tol=1e-1, hover=hover), rays=256,
                              seed=1)
        backs[hover] = ledger.onto_backs / ledger.emitted
        assert_allclose(ledger.balance(), 0.0, atol=1e-5 * ledger.emitted.max())
    assert (backs[0.0] > 0.01).all(), "uncut, the footprint leaks into the box"
    # nothing but the rounding of the ledger's sums
    assert_allclose(backs[HOVER], 0.0, atol=1e-9)
