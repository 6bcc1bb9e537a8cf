"""The transport's operator against closed-form form factors."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import make_surface
from solver.hierarchy import roots_from_scene
from solver.links import Links, evaluate_batches
from solver.scene import Scene
from solver.solve import configure
from solver.transport import Transport
from solver.visibility import Occluders


def patch_over_a_corner():
    """A 0.1 m patch facing down 0.5 m over one quarter of a 2 x 2 m floor split once.

    Returns the hierarchy, the occluders and the four quarters (the one under
    the patch first).
    """
    floor = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], float)  # faces +z
    patch = np.array([[0.45, 0.45, 0.5], [0.55, 0.45, 0.5], [0.55, 0.55, 0.5],
                      [0.45, 0.55, 0.5]], float)  # faces +z: reversed below
    scene = Scene("corner", (make_surface("floor", [floor], 0.5),
                             make_surface("patch", [patch[::-1]], 0.5)))
    h, tris = roots_from_scene(scene)
    h.split(np.array([0]))
    kids = h.first_child[0] + np.arange(4)
    under = kids[np.argsort(np.linalg.norm(h.centroid[kids, :2] - 0.5, axis=1))]
    return h, Occluders(tris.triangles), under


@pytest.mark.parametrize("bright", [0, 1, 3])
def test_a_link_from_a_split_source_gathers_the_children_it_sees_best(bright):
    # the patch's link to the whole floor, the floor's quarters at 0 but one at 1: the
    # patch over the first quarter takes 0.77 of its floor factor from it, 0.10 from each
    # neighbour and 0.03 from the far one; the mean would hand it 0.25 from each. The
    # truth is the link to the bright quarter alone (both integrated at the patch's
    # cells). The patch is a fifth of its height wide: the centroid's shares of the
    # factor stand for the cells' within 1% (0.14-0.48% here)
    h, occluders, quarters = patch_over_a_corner()
    config = configure(method="importance")
    rng = np.random.default_rng(0)
    link = evaluate_batches(h, np.array([1]), np.array([0]), occluders, rng, config)
    alone = evaluate_batches(h, np.array([1]), quarters[[bright]], occluders, rng, config)
    T = Transport.build(h, link, np.full((2, 1), 0.5), normalise=False)
    B = np.zeros((len(T.leaves), 1))
    B[np.searchsorted(T.leaves, quarters[bright])] = 1.0
    H = T.irradiance(B)[np.searchsorted(T.leaves, 1), 0]
    assert_allclose(H, alone.F[0], rtol=0.01)
    # a link that sees part of its source gathers the mean: which part is unknown
    hidden = Links(*(np.asarray(getattr(link, f)) for f in ("receiver", "source", "F", "F0",
                                                             "spread")), np.array([0.5]))
    T = Transport.build(h, hidden, np.full((2, 1), 0.5), normalise=False)
    assert_allclose(T.irradiance(B)[np.searchsorted(T.leaves, 1), 0], 0.25 * link.F[0],
                    rtol=1e-12)
