"""Contact lines found from the geometry (solver.contacts)."""
from __future__ import annotations

import numpy as np
import pytest

from solver import analytic, make_surface
from solver.contacts import contact_segments, crossed, crosses_interior, extend_crossed
from solver.hierarchy import roots_from_scene
from solver.prepare import prepare_scene
from solver.scene import Scene

TOL = 1e-6


def room_with_box(z0, z1, lo=(1.2, 1.4), hi=(2.2, 2.4)):
    """A 4 x 4 x 3 m room (faces inwards) and an axis-aligned box (faces outwards)."""
    room = analytic.box_faces((0, 0, 0), (4, 4, 3))
    names = ("floor", "ceiling", "wall_x0", "wall_x1", "wall_y0", "wall_y1")
    surfaces = [make_surface(n, [f], 0.5) for n, f in zip(names, room)]
    box = analytic.box_faces((lo[0], lo[1], z0), (hi[0], hi[1], z1))
    surfaces.append(make_surface("box", [f[::-1] for f in box], 0.5))
    prepared, _ = prepare_scene(Scene("box", tuple(surfaces)))
    h, tris = roots_from_scene(prepared)
    return h, tris, [s.name for s in prepared.surfaces]


def segment_surfaces(h, segments, names):
    return sorted({names[h.surface[r]] for r in segments.root})


def test_a_box_resting_on_the_floor_gives_its_footprint_on_the_floor_only():
    h, tris, names = room_with_box(0.0, 1.0)
    segments = contact_segments(h, tris.triangles, TOL)
    # the walls meet the floor along its edges, the box's sides along theirs: no
    # element can straddle those; the box's bottom edges lie inside the floor
    assert segment_surfaces(h, segments, names) == ["floor"]
    ends = np.concatenate([segments.a, segments.b])[:, :2]
    assert np.allclose(np.concatenate([segments.a, segments.b])[:, 2], 0.0)
    on_edge = (np.isclose(ends[:, 0], 1.2) | np.isclose(ends[:, 0], 2.2)
               | np.isclose(ends[:, 1], 1.4) | np.isclose(ends[:, 1], 2.4))
    assert on_edge.all()
    length = np.linalg.norm(segments.b - segments.a, axis=1).sum()
    assert length == pytest.approx(4.0)  # the footprint's perimeter, each edge once


def test_a_box_cutting_the_floor_gives_the_cut_on_the_floor_and_on_the_box():
    h, tris, names = room_with_box(-0.5, 0.5)
    segments = contact_segments(h, tris.triangles, TOL)
    assert segment_surfaces(h, segments, names) == ["box", "floor"]
    floor = np.array([names[h.surface[r]] == "floor" for r in segments.root])
    # a quad side is two triangles, each crossing the floor's plane: the
    # perimeter may come in pieces, never twice over
    assert np.linalg.norm(segments.b - segments.a, axis=1)[floor].sum() == pytest.approx(4.0)
    assert np.allclose(segments.a[~floor, 2], 0.0) and np.allclose(segments.b[~floor, 2], 0.0)


def test_both_sides_of_a_two_sided_floor_share_its_contact_lines():
    # the reversed copy of a two-sided floor lies in the same plane: with the
    # twins given, its segments are the front's, found once, and none is lost
    room = analytic.box_faces((0, 0, 0), (4, 4, 3))
    box = analytic.box_faces((1.2, 1.4, -0.5), (2.2, 2.4, 0.5))
    surfaces = (make_surface("floor", [room[0]], 0.5, two_sided=True),
                make_surface("box", [f[::-1] for f in box], 0.5))
    prepared, _ = prepare_scene(Scene("panel", surfaces))
    h, tris = roots_from_scene(prepared)
    twin = tris.twins(len(h.roots))
    plain, shared = (contact_segments(h, tris.triangles, TOL, t) for t in (None, twin))
    assert len(shared) == len(plain) > 0
    for segments in (plain, shared):
        floor = np.flatnonzero(h.surface[segments.root] == 0)
        front, back = (floor[np.isin(segments.root[floor], side)]
                       for side in (tris.front, tris.back[tris.back >= 0]))
        lengths = [np.linalg.norm(segments.b[k] - segments.a[k], axis=1).sum()
                   for k in (front, back)]
        assert lengths == pytest.approx([4.0, 4.0])  # the cut's perimeter on each side
    order = [np.lexsort((s.a[:, 1], s.a[:, 0], s.root)) for s in (plain, shared)]
    np.testing.assert_allclose(shared.a[order[1]], plain.a[order[0]], atol=1e-12)


@pytest.mark.parametrize("z0, z1", [(0.0, 1.0), (-0.5, 0.5)])
def test_pairs_tested_at_once_give_the_segments_the_k_d_trees_give(z0, z1):
    h, tris, _ = room_with_box(z0, z1)
    # max_pairs 1: every (root, triangle) pair goes through the k-d trees
    at_once, trees = (contact_segments(h, tris.triangles, TOL, max_pairs=m)
                      for m in (1 << 18, 1))
    assert len(at_once) > 0

    def rows(s):
        return np.unique(np.column_stack([s.root, s.a, s.b]), axis=0)
    # the same triangles cut the same planes: the same arithmetic, to the last bit
    np.testing.assert_array_equal(rows(at_once), rows(trees))


def test_a_room_alone_has_no_contact_lines():
    h, tris, _ = room_with_box(1.0, 2.0)  # the box floats
    assert len(contact_segments(h, tris.triangles, TOL)) == 0


def test_crossed_elements_follow_the_line_and_not_their_edges():
    h, tris, names = room_with_box(0.0, 1.0, lo=(1.0, 1.0), hi=(2.0, 2.0))
    segments = contact_segments(h, tris.triangles, TOL)
    floor = names.index("floor")
    root = int(np.flatnonzero(h.surface == floor)[0])
    h.split(np.array([root]))                     # 2 m quadrants: x = 2 and y = 2 lines
    h.split(h.children(np.array([root]))[0])      # 1 m cells
    cells = np.flatnonzero((h.surface == floor) & (h.level == 2))
    hit = crossed(h, cells, segments)
    # the box's footprint [1, 2]^2 lies on the 1 m grid lines: no cell straddles it
    assert not hit.any()
    h.split(cells)                                # 0.5 m cells: still on lines
    fine = np.flatnonzero((h.surface == floor) & (h.level == 3))
    assert not crossed(h, fine, segments).any()


def test_crossed_elements_are_the_cells_the_footprint_passes_through():
    h, tris, names = room_with_box(0.0, 1.0)      # footprint [1.2, 2.2] x [1.4, 2.4]
    segments = contact_segments(h, tris.triangles, TOL)
    floor = names.index("floor")
    root = int(np.flatnonzero(h.surface == floor)[0])
    h.split(np.array([root]))
    h.split(h.children(np.array([root]))[0])
    cells = np.flatnonzero((h.surface == floor) & (h.level == 2))
    hit = crossed(h, cells, segments)
    lo = h.vertices[cells[hit]].min(axis=1)[:, :2]
    assert sorted(map(tuple, lo.round(6))) == [(1, 1), (1, 2), (2, 1), (2, 2)]
    # testing only the children of crossed elements finds the same
    known = crossed(h, np.arange(len(h)), segments)
    h.split(cells)
    assert np.array_equal(extend_crossed(h, known, segments),
                          crossed(h, np.arange(len(h)), segments))


def test_crosses_interior_rejects_boundary_and_outside_segments():
    square = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]], float)
    n = np.array([[0, 0, 1.0]])
    cases = {"through": ([0.5, -1, 0], [0.5, 2, 0], True),
             "inside": ([0.2, 0.2, 0], [0.4, 0.6, 0], True),
             "on an edge": ([0, -1, 0], [0, 2, 0], False),
             "outside": ([1.5, -1, 0], [1.5, 2, 0], False),
             "a corner only": ([-0.5, 0.5, 0], [0.5, -0.5, 0], False)}
    for name, (a, b, want) in cases.items():
        got = crosses_interior(square, n, np.array([a], float), np.array([b], float), TOL)[0]
        assert got == want, name
