"""``hradviz prepare SCENE``: one line per surface, exit status 0; bad input: status 2."""
from __future__ import annotations

import warnings

import pytest

from hradviz.cli import main
from solver.errors import SceneWarning

SCENE = """
[scene]
name = "room"
unit = "cm"

[[surface]]
name = "floor"
reflectance = 0.5
polygons = [[[0, 0, 0], [100, 0, 0], [100, 100, 0], [0, 100, 0]]]

[[surface]]
name = "tile"
reflectance = [0.2, 0.3, 0.4]
remesh = 50
polygons = [[[0, 0, 1], [100, 0, 1], [100, 100, 1], [0, 100, 1]]]
"""


def test_prepare_prints_one_line_per_surface(tmp_path, capsys):
    path = tmp_path / "room.toml"
    path.write_text(SCENE)
    assert main(["prepare", str(path)]) == 0
    out, err = capsys.readouterr()
    floor, tile = out.splitlines()
    assert err == ""
    assert floor == "floor: faces 1 -> 1, vertices 4 -> 4: unchanged"
    assert tile.startswith("tile: faces 1 -> ") and tile.endswith("remeshed to 0.5 m edges")


@pytest.mark.parametrize("name, text, expected", [
    ("missing.toml", None, "no such file"),
    ("room.toml", SCENE.replace("0.5", "1.5"), "surface 'floor': field 'reflectance'"),
    ("room.toml", SCENE + "[lights]\n", "field 'lights': unknown key"),
    ("room.toml", SCENE.replace('name = "room"', 'name = "room'), "malformed TOML"),
    ("room.dae", SCENE, "unknown scene format '.dae'"),
])
def test_bad_scene_is_one_line_on_stderr_and_status_2(tmp_path, capsys, name, text, expected):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    assert main(["prepare", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"hradviz prepare: error: {path}: ") and expected in err


def test_prepare_lists_a_polygon_split_for_being_bent(tmp_path, capsys):
    # the published Cornell box's red wall, 0.1% of its diameter off its plane
    path = tmp_path / "wall.toml"
    path.write_text(SCENE.replace("[[0, 0, 1], [100, 0, 1], [100, 100, 1], [0, 100, 1]]",
                                  "[[55.28, 0, 0], [54.96, 0, 55.92], [55.6, 54.88, 55.92], "
                                  "[55.6, 54.88, 0]]").replace("remesh = 50\n", ""))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SceneWarning)  # recorded (or shown by the CLI)
        assert main(["prepare", str(path)]) == 0
    out, err = capsys.readouterr()
    floor, tile = out.splitlines()
    assert tile == ("tile: faces 2 -> 2, vertices 4 -> 4: split non-planar polygon 0 into "
                    "triangles")
    said = err + "".join(str(w.message) for w in caught)
    assert f"{path}: surface 'tile': field 'polygons': polygon 0 is not planar" in said
