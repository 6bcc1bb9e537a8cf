"""The .vtp files written with numpy read back through VTK's reader as pyvista builds them.

The encoding is lossless, so every comparison is exact (``assert_array_equal``).
"""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from solver import analytic, solve
from solver.solution import names_field, names_from_field
from solver.vtp import polydata_bytes

pv = pytest.importorskip("pyvista")


def _read(tmp_path, data, name="mesh.vtp"):
    path = tmp_path / name
    path.write_bytes(data)
    return pv.read(path)


def _assert_same(read, built):
    assert_array_equal(read.points, built.points)
    assert (read.n_cells, read.n_points) == (built.n_cells, built.n_points)
    assert_array_equal(read.faces, built.faces)
    assert_array_equal(read.lines, built.lines)
    assert sorted(read.cell_data) == sorted(built.cell_data)
    for name in built.cell_data:
        assert read.cell_data[name].dtype == built.cell_data[name].dtype, name
        assert_array_equal(read.cell_data[name], built.cell_data[name])


@pytest.mark.parametrize("method", ["uniform", "hr"])
def test_a_saved_solution_reads_back_as_to_polydata_builds_it(tmp_path, method):
    solution = solve(analytic.parallel_squares(), method=method, level=1, progress=False)
    solution.save(tmp_path / "out")
    read = pv.read(tmp_path / "out" / "solution.vtp")
    built = solution.to_polydata()
    _assert_same(read, built)
    assert names_from_field(read.field_data) == [s.name for s in solution.scene.surfaces]


def test_links_read_back_as_links_polydata_builds_them(tmp_path):
    solution = solve(analytic.parallel_squares(), method="hr", progress=False)
    *cells, cell_data = solution.link_lines(links_max=5)
    read = _read(tmp_path, polydata_bytes(*cells, cell_data, cells="Lines"))
    _assert_same(read, solution.links_polydata(links_max=5))
    assert read.n_cells == min(5, len(solution.links))


def test_every_dtype_mixed_cells_and_names_to_escape_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    points = rng.random((7, 3))
    offsets, connectivity = np.array([3, 7]), np.array([0, 1, 2, 3, 4, 5, 6])
    cell_data = {'a "quoted" & <tagged> name': np.array([1.5, -2.0], np.float32),
                 "int8": np.array([-3, 4], np.int8), "uint16": np.array([7, 65535], np.uint16),
                 "rgb": rng.random((2, 3)), "int64": np.array([2**40, -1]),
                 "面積": np.array([0.5, 2.0])}
    names = names_field(["床", 'wall "north"'])
    read = _read(tmp_path, polydata_bytes(points, offsets, connectivity, cell_data, names))
    assert_array_equal(read.points, points)
    assert_array_equal(read.faces, [3, 0, 1, 2, 4, 3, 4, 5, 6])
    for name, values in cell_data.items():
        assert read.cell_data[name].dtype == values.dtype, name
        assert_array_equal(read.cell_data[name], values)
    assert names_from_field(read.field_data) == ["床", 'wall "north"']


def test_bool_arrays_are_written_as_uint8(tmp_path):
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    flags = np.array([True])
    read = _read(tmp_path, polydata_bytes(square, np.array([4]), np.arange(4), {"f": flags}))
    assert read.cell_data["f"].dtype == np.uint8
    assert_array_equal(read.cell_data["f"], [1])
