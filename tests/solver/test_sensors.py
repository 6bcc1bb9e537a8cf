"""What the sensors report (solver.sensors): a camera path's mean over its frames."""
from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from solver import analytic, solve
from solver.scene import CameraPath, Scene


def test_a_path_reports_the_mean_of_its_frames():
    # summed frames, <S, B> is the sum of the frames' sensors: frames_mean is it over the
    # frames (up to the rounding of a sum of products)
    path = CameraPath("walk", np.array([[0.2, 0.3, 0.2], [0.8, 1.2, 0.5]]),
                      np.array([[0.9, 1.4, 0.1], [0.9, 0.1, 0.3]]), np.array([0.0, 0.0, 1.0]),
                      60.0, (8, 6), 3)
    box = analytic.furnace(0.5, hi=(1.0, 1.5, 0.7))
    scene = Scene("box", box.surfaces, importance=(path,), combine="sum")
    sensor = solve(scene, method="hr", tol=1e-2).stats["sensors"]["walk"]
    assert_allclose(np.array(sensor["frames_mean"]) * 3, sensor["direct"], rtol=1e-12)
    # in the furnace every frame sees B = E / (1 - rho) everywhere: the mean is B / pi,
    # to the normalised transport's residual
    assert_allclose(sensor["frames_mean"], 2.0 / np.pi, rtol=1e-4)
