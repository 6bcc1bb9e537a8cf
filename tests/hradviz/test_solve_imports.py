"""``hradviz solve`` loads no plotting, VTK or dask: they cost seconds of start-up.

Each solve runs in a fresh interpreter (another test's imports would be in this
one's ``sys.modules``), and the modules it loaded are read back from it. On main
before this test (aa30ab6) the same check found pyvista and vtkmodules: the loader
imported VTK at module level and ``Solution.save`` built its files through pyvista.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: top-level packages the solve path must not import; numba only for calls big enough to
#: repay its import (``geometry.COMPILED_POINTS``), none in this small scene
FORBIDDEN = ("pyvista", "vtkmodules", "vtk", "dask", "matplotlib", "PIL", "imageio", "numba",
             "llvmlite")

PROGRAM = """
import json, sys
from hradviz.cli import main
status = main(sys.argv[1:])
print(json.dumps([status, sorted({name.split(".")[0] for name in sys.modules})]))
"""


def _loaded(argv):
    done = subprocess.run([sys.executable, "-c", PROGRAM, *map(str, argv)], cwd=ROOT,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.parametrize("method, camera", [
    ("hr", []),
    ("importance", ["--eye", "0.5", "0.5", "0.9", "--target", "0.5", "0.5", "0",
                    "--up", "0", "1", "0", "--resolution", "16", "9"]),
])
def test_a_solve_and_its_files_load_no_plotting_or_vtk(box_mgf, tmp_path, method, camera):
    out = tmp_path / "out"
    status, modules = _loaded(["solve", box_mgf, "--out", out, "--method", method, "--quiet",
                               "--tol", "0.05", *camera])
    assert status == 0
    assert (out / "solution.vtp").is_file()
    assert (out / "links.vtp").is_file() == (method == "importance")
    assert sorted(set(modules) & set(FORBIDDEN)) == []
    assert "solver" in modules  # the program really ran the solve in that interpreter

