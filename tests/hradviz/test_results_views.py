"""The images the solver gathers at view cameras, saved and read back as a Result."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from hradviz.errors import ResultError
from hradviz.results import Result, load_result
from solver import analytic, solve
from solver.cameras import CameraPath
from solver.scene import Camera

# two frames looking down at the lit square, a third from the side
PATH = CameraPath("walk", np.array([[0.5, 0.5, 0.9], [0.2, 0.5, 0.8]]),
                  np.array([[0.5, 0.5, 0.0], [0.6, 0.5, 0.0]]), np.array([0.0, 1.0, 0.0]),
                  50.0, (10, 6), 3)
SIDE = Camera("side", np.array([0.5, -0.5, 0.5]), np.array([0.5, 0.5, 0.5]),
              np.array([0.0, 0.0, 1.0]), 60.0, (8, 8))


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("views") / "out"
    solution = solve(analytic.parallel_squares(E=2.0, rho=0.5), method="hr", tol=1e-2,
                     views=[PATH, SIDE])
    solution.save(folder)
    return solution, folder


def test_view_images_round_trip_through_the_folder(solved):
    solution, folder = solved
    names = ["walk[0]", "walk[1]", "walk[2]", "side"]
    assert sorted(p.name for p in folder.glob("image_*.npy")) == sorted(
        f"image_{n}.npy" for n in names)
    for result in (load_result(folder), Result.from_solution(solution)):
        assert [v.name for v in result.views] == names
        assert_array_equal(result.views[0].eye, PATH.eyes[0])
        assert result.sources == []
        for name in names:
            assert_array_equal(result.images[name], solution.images[name])
    assert load_result(folder).images["walk[0]"].max() > 0, "the lit square is in view"


@pytest.mark.parametrize("edit, expected", [
    (lambda s: s.update(views={"a": 1}), "field 'views' must be a JSON list, not dict"),
    (lambda s: s["views"][0].update(fov=400.0), "(in field 'views')"),
    (lambda s: s["views"][0].update(type="path", eyes=[[0, 0, 0.5]] * 2, targets=[[0, 1, 0.5]] * 2,
                                    frames=2), "field 'views' must hold cameras only"),
])
def test_a_bad_views_record_is_one_error_naming_the_field(solved, tmp_path, edit, expected):
    copy = tmp_path / "copy"
    shutil.copytree(solved[1], copy)
    (copy / "manifest.json").unlink()  # stats.json changes size: a hand-made folder
    stats = json.loads((copy / "stats.json").read_text())
    edit(stats)
    (copy / "stats.json").write_text(json.dumps(stats))
    with pytest.raises(ResultError, match="stats.json") as error:
        load_result(copy)
    assert expected in str(error.value) and "\n" not in str(error.value)
