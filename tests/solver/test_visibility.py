"""Which leaves have a closed hemisphere (``visibility.enclosed``)."""
from __future__ import annotations

import numpy as np
import pytest

from solver import analytic, make_surface
from solver.hierarchy import roots_from_scene
from solver.scene import Scene
from solver.visibility import Occluders, enclosed


def enclosure(scene, rays=256):
    h, tris = roots_from_scene(scene)
    return h, enclosed(h, tris, Occluders(tris.triangles), h.roots, rays,
                       np.random.default_rng(0))


def test_the_faces_of_a_closed_box_are_enclosed():
    _, inside = enclosure(analytic.furnace(0.5))
    assert inside.all()


@pytest.mark.parametrize("two_sided", [False, True])
def test_a_box_seen_from_inside_its_one_sided_backs_is_not(two_sided):
    # faces turned outwards: from inside each sees only backs, black unless two-sided
    faces = [f[::-1] for f in analytic.box_faces()]
    panel = analytic.square(0.5)[None] * [0.2, 0.2, 1] + [0.4, 0.4, 0]  # inside, facing up
    scene = Scene("inverted", (make_surface("box", faces, 0.5, two_sided=two_sided),
                               make_surface("panel", panel, 0.5)))
    h, inside = enclosure(scene)
    assert inside[h.surface == 1].all() == two_sided


def test_a_box_without_its_lid_is_open_to_the_sky():
    faces = analytic.box_faces()
    scene = Scene("open", (make_surface("box", np.delete(faces, 1, axis=0), 0.5),))
    h, inside = enclosure(scene)
    # the floor and every wall see some of the opening (256 cosine rays each)
    assert not inside.any()
