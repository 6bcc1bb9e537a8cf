"""How much of each leaf's hemisphere surfaces fill (``visibility.covered``)."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import analytic, make_surface
from solver.hierarchy import roots_from_scene
from solver.scene import Scene
from solver.visibility import Occluders, covered


def cover(scene, rays=256):
    h, tris = roots_from_scene(scene)
    return h, covered(h, tris, Occluders(tris.triangles), h.roots, rays,
                      np.random.default_rng(0))


def test_the_faces_of_a_closed_box_are_covered():
    _, share = cover(analytic.furnace(0.5))
    assert_allclose(share, 1.0, rtol=0, atol=0)  # every ray meets a front


@pytest.mark.parametrize("two_sided", [False, True])
def test_a_box_seen_from_inside_its_one_sided_backs_is_not(two_sided):
    # faces turned outwards: from inside each sees only backs, black unless two-sided
    faces = [f[::-1] for f in analytic.box_faces()]
    panel = analytic.square(0.5)[None] * [0.2, 0.2, 1] + [0.4, 0.4, 0]  # inside, facing up
    scene = Scene("inverted", (make_surface("box", faces, 0.5, two_sided=two_sided),
                               make_surface("panel", panel, 0.5)))
    h, share = cover(scene)
    assert_allclose(share[h.surface == 1], 1.0 if two_sided else 0.0, rtol=0, atol=0)


def test_a_box_without_its_lid_covers_all_but_the_opening():
    # unit cube, lid removed: the floor sees the opening with the form factor of
    # two parallel unit squares 1 apart (0.19982, Howell C-11), each wall with
    # that of two perpendicular unit squares sharing an edge (0.20004, C-14);
    # the rays' share estimates the rest without bias
    faces = analytic.box_faces()
    scene = Scene("open", (make_surface("box", np.delete(faces, 1, axis=0), 0.5),))
    rays = 4096
    h, share = cover(scene, rays)
    floor = np.isclose(h.normal[h.roots, 2], 1.0)
    expected = np.where(floor, 1 - 0.19982, 1 - 0.20004)
    # 4 binomial standard errors of a share near 0.8 at 4096 rays (0.0063)
    assert_allclose(share, expected, rtol=0, atol=4 * np.sqrt(0.16 / rays))
