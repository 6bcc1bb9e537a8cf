"""``hradviz solve SCENE --out DIR``: solution.vtp and stats.json, analytic answers, errors."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from numpy.testing import assert_allclose, assert_array_equal

from hradviz.cli import build_parser, main
from hradviz.cli.solve import camera_arguments, option_camera
from solver.solution import names_from_field

ROOT = Path(__file__).resolve().parents[2]
TWO_SQUARES = str(ROOT / "data" / "two_squares.toml")
FURNACE = str(ROOT / "data" / "furnace.toml")
CORNELL = str(ROOT / "data" / "cornell.toml")
F_C11 = 0.19982  # Howell C-11: directly opposed unit squares at distance 1
FILES = ("solution.vtp", "stats.json", "manifest.json")


def solve(scene, out, *options):
    """Run ``hradviz solve`` in-process, quietly; returns the exit status."""
    return main(["solve", scene, "--out", str(out), "--quiet", *options])


def read(out):
    """The solution.vtp mesh and the stats.json dict written into ``out``."""
    return pv.read(out / "solution.vtp"), json.loads((out / "stats.json").read_text())


def assert_one_line_error(err, *expected):
    """``err`` is one ``hradviz solve: error:`` line holding every ``expected`` string."""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith("hradviz solve: error: "), err
    assert "Traceback" not in err
    for text in expected:
        assert text in err, (text, err)


def test_two_squares_writes_the_solution_and_its_stats(tmp_path, capsys):
    out = tmp_path / "out"
    assert solve(TWO_SQUARES, out) == 0
    stdout, _ = capsys.readouterr()
    assert stdout.startswith("two_squares: method hr, ")
    assert "residual " in stdout and "emitter" in stdout and "receiver" in stdout
    assert f"wrote {out / 'solution.vtp'}" in stdout and f"wrote {out / 'stats.json'}" in stdout

    mesh, stats = read(out)
    n = mesh.n_cells
    assert n > 2  # hr refined the two roots
    for name, shape in [("radiosity", (n, 3)), ("reflectance", (n, 3)), ("emission", (n, 3)),
                        ("area", (n,)), ("level", (n,)), ("surface", (n,))]:
        assert name in mesh.cell_data, name
        assert mesh.cell_data[name].shape == shape, name
    assert names_from_field(mesh.field_data) == ["emitter", "receiver"]
    surface = mesh.cell_data["surface"]
    assert set(np.unique(surface)) == {0, 1}
    area = mesh.cell_data["area"]
    assert_allclose(np.bincount(surface, area), [1.0, 1.0], rtol=1e-9)
    assert_allclose(area, mesh.compute_cell_sizes(length=False, volume=False)["Area"], rtol=1e-9)
    assert_allclose(mesh.cell_data["reflectance"][surface == 1], 0.5)
    assert_allclose(mesh.cell_data["emission"][surface == 0], 1.0)
    assert_allclose(mesh.cell_data["emission"][surface == 1], 0.0)
    assert_allclose(mesh.cell_data["radiosity"][surface == 0], 1.0)  # rho = 0: B = E

    receiver = surface == 1
    mean = (area[receiver, None] * mesh.cell_data["radiosity"][receiver]).sum(axis=0) \
        / area[receiver].sum()
    assert_allclose(mean, 0.5 * F_C11, rtol=5e-3)
    assert_allclose(mean, stats["surfaces"]["receiver"]["radiosity"], rtol=1e-9)

    for key in ("method", "tol", "elements", "leaves", "links", "rays", "iterations",
                "residual", "time_s", "peak_memory_mb", "surfaces"):
        assert key in stats, key
    assert stats["method"] == "hr"
    assert stats["leaves"] == n
    assert stats["elements"] >= n and stats["links"] > 0
    # nothing can stand between two facing squares: the shaft test casts no ray
    assert stats["rays"] == 0
    assert {"total", "prepare", "links", "solve"} <= set(stats["time_s"])
    assert all(t >= 0 for t in stats["time_s"].values())
    assert stats["peak_memory_mb"] > 0
    assert list(stats["surfaces"]) == ["emitter", "receiver"]
    for name in ("emitter", "receiver"):
        assert stats["surfaces"][name]["area"] == pytest.approx(1.0)
        assert len(stats["surfaces"][name]["radiosity"]) == 3
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)


@pytest.mark.parametrize("options", [("--method", "uniform", "--level", "1"),
                                     # a coarse tolerance: the default one takes ~15 s here
                                     ("--method", "hr", "--tol", "1e-2")])
def test_furnace_is_E_over_one_minus_rho_on_every_cell(tmp_path, options):
    out = tmp_path / "out"
    assert solve(FURNACE, out, *options) == 0
    mesh, stats = read(out)
    assert mesh.n_cells == stats["leaves"]
    if "uniform" in options:
        assert mesh.n_cells == 6 * 4  # every face split once
    else:
        assert mesh.n_cells > 6  # refined below the roots
    assert_allclose(mesh.cell_data["radiosity"], 10.0, rtol=5e-3)
    for name in ("bottom", "top", "left", "right", "front", "back"):
        assert_allclose(stats["surfaces"][name]["radiosity"], 10.0, rtol=5e-3)


def test_failed_run_leaves_earlier_output_untouched(tmp_path, capsys):
    out = tmp_path / "out"
    assert solve(TWO_SQUARES, out) == 0
    before = {name: (out / name).read_bytes() for name in FILES}
    bad = tmp_path / "bad.toml"
    text = Path(TWO_SQUARES).read_text()
    assert text.count("reflectance = 0.5") == 1
    bad.write_text(text.replace("reflectance = 0.5", "reflectance = 1.5"))
    capsys.readouterr()

    assert solve(str(bad), out) == 2
    stdout, err = capsys.readouterr()
    assert stdout == ""
    assert_one_line_error(err, str(bad), "surface 'receiver'", "field 'reflectance'")
    assert {name: (out / name).read_bytes() for name in FILES} == before
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)


def test_failure_while_saving_leaves_no_temporary_files(tmp_path, monkeypatch):
    # stats.json is written after solution.vtp: a failure there must remove the staged vtp
    out = tmp_path / "out"
    assert solve(TWO_SQUARES, out) == 0
    before = {name: (out / name).read_bytes() for name in FILES}

    class BrokenJson:
        @staticmethod
        def dumps(*args, **kwargs):
            raise RuntimeError("disk full")

    monkeypatch.setattr("solver.solution.json", BrokenJson)
    with pytest.raises(RuntimeError, match="disk full"):
        solve(TWO_SQUARES, out, "--method", "uniform", "--level", "1")
    assert {name: (out / name).read_bytes() for name in FILES} == before
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)


def test_link_budget_stops_refinement_with_a_message(tmp_path, capsys):
    out = tmp_path / "out"
    # Cornell's 34 roots (its floor cut along the blocks' footprints) start with 34 * 33 = 1,122
    budget = 1500
    assert solve(CORNELL, out, "--max-links", str(budget)) == 0
    _, err = capsys.readouterr()
    mesh, stats = read(out)
    assert stats["budget_reached"] is True
    assert 0 < stats["links"] <= budget
    assert mesh.n_cells == stats["leaves"]
    assert "link budget" in err and "reached" in err and str(budget) in err
    assert "Traceback" not in err


def test_initial_links_over_the_budget_are_an_error(tmp_path, capsys):
    out = tmp_path / "out"
    # level 3: 2 * 64 leaves, 128 * 127 = 16256 ordered pairs
    assert solve(TWO_SQUARES, out, "--method", "uniform", "--level", "3",
                 "--max-links", "1000") == 2
    stdout, err = capsys.readouterr()
    assert stdout == ""
    assert_one_line_error(err, "link budget of 1000", "--max-links")
    assert not out.exists() or not any(out.iterdir())


def test_seed_fixes_the_visibility_jitter(tmp_path):
    # the Cornell blocks occlude, so visibility (and refinement) depend on the rays
    radiosity = []
    for run, seed in enumerate((1, 1, 2)):
        out = tmp_path / f"run{run}"
        assert solve(CORNELL, out, "--max-links", "2000", "--seed", str(seed)) == 0
        mesh, stats = read(out)
        assert stats["seed"] == seed
        radiosity.append(mesh.cell_data["radiosity"])
    assert_array_equal(radiosity[0], radiosity[1])
    assert radiosity[0].shape != radiosity[2].shape or not np.array_equal(radiosity[0],
                                                                          radiosity[2])


def test_missing_scene_file_is_status_2_naming_it(tmp_path, capsys):
    missing = tmp_path / "nowhere" / "scene.toml"
    out = tmp_path / "out"
    assert solve(str(missing), out) == 2
    stdout, err = capsys.readouterr()
    assert stdout == ""
    assert_one_line_error(err, str(missing), "no such file")
    assert not out.exists()


def test_python_dash_m_runs_the_solve(tmp_path):
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, "-m", "hradviz.cli", "solve", "data/two_squares.toml",
         "--out", str(out), "--quiet"],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stdout.startswith("two_squares: ")
    for name in FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0


@pytest.mark.parametrize("option", [["--tol", "-1"], ["--level", "-1"], ["--rays-per-link", "0"],
                                    ["--max-links", "0"]])
def test_out_of_range_numbers_are_usage_errors(tmp_path, option, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["solve", str(ROOT / "data" / "two_squares.toml"), "--out", str(tmp_path), *option])
    assert stop.value.code == 2
    assert "must be >=" in capsys.readouterr().err


def test_out_pointing_at_a_file_is_a_one_line_error(tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("keep me")
    assert main(["solve", str(ROOT / "data" / "two_squares.toml"), "--out", str(target),
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "a_file" in err
    assert target.read_text() == "keep me"


# --- Camera importance from the command line, and TOML scenes including MGF ones ---------------

#: Inside tests.scenes.BOX_MGF, looking at the far wall from near the near one.
EYE, TARGET = ("0.5", "0.1", "0.5"), ("0.5", "1", "0.5")
#: A small, quick solve: the box converges in a few passes at this tolerance.
QUICK = ("--rays-per-link", "8", "--tol", "1e-2")
#: A TOML beside box.mgf: its camera and an object naming one of the MGF's surfaces.
BOX_VIEW = """include = "box.mgf"

[scene]
name = "box_view"

[[importance]]
type = "camera"
name = "cam"
eye = [0.5, 0.9, 0.5]
target = [0.5, 0.0, 0.5]
up = [0, 0, 1]
fov = 50
resolution = [8, 8]

[[importance]]
type = "object"
name = "walls"
surfaces = ["white"]
"""


def assert_direct_is_adjoint(sensor):
    """<S, B> and <I, E> of one stats.json sensor agree, channel by channel."""
    # both come from the same converged solve: they differ by the iteration's residual
    # (stats.json 'residual' ~1e-6 here), not by the discretisation
    assert_allclose(sensor["adjoint"], sensor["direct"], rtol=1e-5)
    assert min(sensor["direct"]) > 0


@pytest.mark.parametrize("options, name", [
    ((), "cli_camera"),
    (("--camera-name", "doorway", "--up", "0", "0", "2", "--fov", "60", "--resolution", "32",
      "18", "--near", "0.05"), "doorway"),
])
def test_cli_camera_drives_the_importance_method_on_an_mgf(tmp_path, box_mgf, options, name):
    out = tmp_path / "out"
    assert solve(str(box_mgf), out, "--method", "importance", "--eye", *EYE, "--target", *TARGET,
                 *options, *QUICK) == 0
    _, stats = read(out)
    assert list(stats["sensors"]) == [name]
    assert_direct_is_adjoint(stats["sensors"][name])
    (record,) = stats["importance_sources"]
    width, height = (32, 18) if options else (160, 90)  # the 16:9 default
    assert record == {"type": "camera", "name": name, "eye": [0.5, 0.1, 0.5],
                      "target": [0.5, 1.0, 0.5], "up": [0.0, 0.0, 2.0 if options else 1.0],
                      "fov": 60.0 if options else 45.0, "resolution": [width, height],
                      "near": 0.05 if options else 0.0}
    assert np.load(out / f"image_{name}.npy").shape == (height, width, 3)


@pytest.mark.parametrize("options, seen", [((), False), (("--seen-response",), True)])
def test_seen_response_option_adds_the_seen_sensor(tmp_path, box_mgf, options, seen):
    # the seen response is a diagnostic, reported only when asked for
    out = tmp_path / "out"
    assert solve(str(box_mgf), out, "--method", "importance", "--eye", *EYE, "--target", *TARGET,
                 "--resolution", "32", "18", *options, *QUICK) == 0
    _, stats = read(out)
    assert ("seen" in stats["sensors"]["cli_camera"]) == seen


def test_corner_gather_option_reaches_the_final_gather(tmp_path, box_mgf):
    # off by default (docs/design.md section 13 item 8): the flag must change the gathered
    # image, which takes the near hits' own radiosity only with it
    images = []
    for options in ((), ("--corner-gather",)):
        out = tmp_path / f"out{len(options)}"
        assert solve(str(box_mgf), out, "--method", "importance", "--eye", *EYE, "--target",
                     *TARGET, "--resolution", "32", "18", *options, *QUICK) == 0
        images.append(np.load(out / "image_cli_camera.npy"))
    assert np.all(np.isfinite(images[1])) and images[1].min() >= 0
    assert not np.array_equal(images[0], images[1])


@pytest.mark.parametrize("options, gathered", [((), True), (("--no-final-gather",), False),
                                              (("--gather-rays", "0"), True),
                                              (("--indirect-rays", "0"), True)])
def test_final_gather_options_choose_the_image(tmp_path, box_mgf, options, gathered):
    # the saved image is the final gather (its mean the "gathered" sensor) unless
    # turned off, when it is the leaves' values (the "image_mean" sensor)
    out = tmp_path / "out"
    assert solve(str(box_mgf), out, "--method", "importance", "--eye", *EYE, "--target", *TARGET,
                 "--resolution", "32", "18", *options, *QUICK) == 0
    _, stats = read(out)
    sensor = stats["sensors"]["cli_camera"]
    assert ("gathered" in sensor) == gathered
    image = np.load(out / "image_cli_camera.npy")
    assert_allclose(image.mean(axis=(0, 1)), sensor["gathered" if gathered else "image_mean"],
                    rtol=1e-12)


def test_importance_selects_the_cli_camera_beside_the_toml_sources(tmp_path, box_mgf):
    scene = tmp_path / "view.toml"
    scene.write_text(BOX_VIEW)
    out = tmp_path / "out"
    assert solve(str(scene), out, "--method", "importance", "--eye", *EYE, "--target", *TARGET,
                 "--importance", "cli_camera", "walls", *QUICK) == 0
    _, stats = read(out)
    assert list(stats["sensors"]) == ["cli_camera", "walls"]  # not the TOML's "cam"
    for sensor in stats["sensors"].values():
        assert_direct_is_adjoint(sensor)
    assert [r["name"] for r in stats["importance_sources"]] == ["cam", "walls", "cli_camera"]
    assert list(stats["surfaces"]) == ["white", "lamp"]  # from box.mgf, with its materials


BAD_CAMERA_OPTIONS = [  # id, options, expected in the message
    ("eye alone", ("--eye", *EYE), ["--target is missing", "--eye and --target go together"]),
    ("target alone", ("--target", *TARGET), ["--eye is missing"]),
    ("fov without a camera", ("--fov", "30"), ["--fov needs --eye and --target"]),
    ("eye at the target", ("--eye", *TARGET, "--target", *TARGET),
     ["--target 0.5 1 0.5: must differ from 'eye'"]),
    ("default up along the view", ("--eye", "0.5", "0.5", "0.9", "--target", "0.5", "0.5", "0.1"),
     ["--up 0 0 1 (the default): must not be parallel to target - eye"]),
    ("up along the view", ("--eye", *EYE, "--target", *TARGET, "--up", "0", "-1", "0"),
     ["--up 0 -1 0: must not be parallel"]),
    ("fov 180", ("--eye", *EYE, "--target", *TARGET, "--fov", "180"),
     ["--fov 180: must be in (0, 180) degrees"]),
    ("no pixels", ("--eye", *EYE, "--target", *TARGET, "--resolution", "0", "9"),
     ["--resolution 0 9: width and height must be > 0"]),
    ("NaN eye", ("--eye", "nan", "0", "0", "--target", *TARGET), ["--eye nan 0 0: ", "finite"]),
    ("empty name", ("--eye", *EYE, "--target", *TARGET, "--camera-name="),
     ["--camera-name '': must not be empty"]),
]


@pytest.mark.parametrize("options, expected", [case[1:] for case in BAD_CAMERA_OPTIONS],
                         ids=[case[0] for case in BAD_CAMERA_OPTIONS])
def test_bad_camera_options_are_one_line_and_status_2(tmp_path, box_mgf, capsys, options,
                                                      expected):
    out = tmp_path / "out"
    assert solve(str(box_mgf), out, "--method", "importance", *options, *QUICK) == 2
    stdout, err = capsys.readouterr()
    assert stdout == ""
    assert_one_line_error(err, *expected)
    assert not out.exists()


def test_a_cli_camera_named_like_a_scene_source_is_an_error(tmp_path, box_mgf, capsys):
    scene = tmp_path / "view.toml"
    scene.write_text(BOX_VIEW)
    assert solve(str(scene), tmp_path / "out", "--eye", *EYE, "--target", *TARGET,
                 "--camera-name", "cam") == 2
    assert_one_line_error(capsys.readouterr().err, "--camera-name 'cam'", "already has")


def test_the_importance_method_without_a_source_says_so(tmp_path, box_mgf, capsys):
    assert solve(str(box_mgf), tmp_path / "out", "--method", "importance", *QUICK) == 2
    assert_one_line_error(capsys.readouterr().err, str(box_mgf), "needs an [[importance]]")


def test_a_missing_include_is_status_2_naming_the_toml_and_the_field(tmp_path, capsys):
    scene = tmp_path / "view.toml"
    scene.write_text(BOX_VIEW)  # no box.mgf beside it
    assert solve(str(scene), tmp_path / "out") == 2
    assert_one_line_error(capsys.readouterr().err, f"{scene}: field 'include': 'box.mgf' does "
                                                   "not exist")


def test_camera_arguments_give_the_same_camera_in_another_process():
    # what chart hands its solves: a negative coordinate and a name starting with '-'
    words = ["--eye", "3.7311", "-0.011", "2.3034", "--target", "1.0023", "8.9229", "-1.113",
             "--fov", "1e-3", "--near", "0.05", "--camera-name=-graz"]
    parser = build_parser()
    args = parser.parse_args(["solve", "s.mgf", "--out", "o", *words])
    again = parser.parse_args(["solve", "s.mgf", "--out", "o", *camera_arguments(args)])
    first, second = option_camera(args), option_camera(again)
    assert first.name == second.name == "-graz"
    for field in ("eye", "target", "up", "fov", "resolution", "near"):
        assert_array_equal(getattr(first, field), getattr(second, field), err_msg=field)


@pytest.mark.parametrize("choice, clustered", [("auto", False), ("on", True), ("off", False)])
def test_clusters_option_chooses_the_cluster_tree(tmp_path, choice, clustered):
    # two squares are 2 roots, below cluster_roots: auto starts from root pairs
    out = tmp_path / choice
    assert solve(str(ROOT / "data" / "two_squares.toml"), out, "--clusters", choice,
                 "--tol", "1e-2") == 0
    _, stats = read(out)
    assert stats["roots"] == 2
    assert (stats["clusters"] > 0) == clustered  # the top cluster holds both squares
    assert stats["memory_bytes"]["links"] > 0 and stats["bytes_per_link"] > 0
    # clusters or not, the receiver sees the emitter: 0.5 * F(C-11) * E
    mean = stats["surfaces"]["receiver"]["radiosity"]
    assert_allclose(mean, 0.5 * F_C11 * 1.0, rtol=0.02)
