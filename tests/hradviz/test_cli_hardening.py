"""Every bad input solves or fails with one line and exit 2; the output folder is never half
written: the cases of issue 15 (Unicode names, budgets, ranges, full disks, signals)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hradviz.cli import main
from hradviz.results import ResultError, load_result
from solver.solution import names_from_field
from tests.scenes import BOX_MGF

ROOT = Path(__file__).resolve().parents[2]
TWO_SQUARES = ROOT / "data" / "two_squares.toml"
F_C11 = 0.19982  # Howell C-11: directly opposed unit squares at distance 1
EYE, TARGET = ("0.5", "0.1", "0.5"), ("0.5", "1", "0.5")  # inside BOX_MGF
QUICK = ("--rays-per-link", "8", "--tol", "1e-2")


def run(*words):
    """``hradviz WORDS...`` in-process; returns the exit status."""
    return main([str(w) for w in words])


def solve(scene, out, *options):
    return run("solve", scene, "--out", out, "--quiet", *options)


def one_line(err, *expected, command="solve"):
    """``err`` is one ``hradviz COMMAND: error:`` line holding every ``expected`` string."""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith(f"hradviz {command}: error: "), err
    for text in expected:
        assert text in err, (text, err)


def two_squares(tmp_path, old, new, name="scene.toml"):
    """two_squares.toml with ``old`` replaced by ``new`` (once), written to tmp_path/name."""
    text = TWO_SQUARES.read_text()
    assert text.count(old) >= 1, old
    path = tmp_path / name
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


# --- Names --------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["solve", "prepare", "render", "figure", "animate", "view",
                                     "serve", "demo", "chart", "batch"])
def test_every_subcommand_prints_its_help(command, capsys):
    # argparse expands % in help strings: a bare one (50% of...) crashed --help
    with pytest.raises(SystemExit) as stop:
        main([command, "--help"])
    assert stop.value.code == 0
    assert f"usage: hradviz {command}" in capsys.readouterr().out


def test_a_unicode_surface_name_round_trips_through_the_files(tmp_path, capsys):
    name = "床 ☃\u00e9\U0001F600"
    scene = two_squares(tmp_path, 'name = "emitter"', f'name = "{name}"')
    out = tmp_path / "out"
    assert solve(scene, out) == 0
    result = load_result(out)
    assert result.surface_names == [name, "receiver"]
    assert names_from_field(result.mesh.field_data) == [name, "receiver"]
    stats = json.loads((out / "stats.json").read_text(encoding="utf-8"))
    assert list(stats["surfaces"]) == [name, "receiver"]
    assert_allclose(stats["surfaces"]["receiver"]["radiosity"], 0.5 * F_C11, rtol=5e-3)


def test_a_unicode_mgf_object_name_round_trips(tmp_path):
    mgf = tmp_path / "box.mgf"
    mgf.write_text("o café\n" + BOX_MGF + "o\n", encoding="utf-8")
    out = tmp_path / "out"
    assert solve(mgf, out, *QUICK) == 0
    assert load_result(out).surface_names == ["café/white", "café/lamp"]


# --- Numbers and settings -----------------------------------------------------------------------


@pytest.mark.parametrize("options, expected", [
    (("--seed", "-1"), "argument --seed: must be >= 0"),
    (("--tol", "nan"), "argument --tol: must be >= 1e-300 and finite, got nan"),
    (("--tol", "inf"), "argument --tol: must be >= 1e-300 and finite, got inf"),
    (("--tol", "x"), "argument --tol: must be >= 1e-300, got 'x'"),
    (("--memory-budget", "0"), "argument --memory-budget: must be >= 1.0"),
])
def test_bad_numbers_are_one_line_usage_errors(tmp_path, capsys, options, expected):
    with pytest.raises(SystemExit) as stop:
        solve(TWO_SQUARES, tmp_path / "out", *options)
    assert stop.value.code == 2
    one_line(capsys.readouterr().err, expected)
    assert not (tmp_path / "out").exists()


def test_emission_of_1e308_names_the_field(tmp_path, capsys):
    # it used to solve to radiosity 0 everywhere and a NaN residual, exit 0
    scene = two_squares(tmp_path, "emission = 1.0", "emission = 1e308")
    assert solve(scene, tmp_path / "out") == 2
    one_line(capsys.readouterr().err, "surface 'emitter': field 'emission': each component "
                                      "must be in [0, 1e+100]")


def test_coordinates_of_1e49_feet_name_the_field(tmp_path, capsys):
    # they used to blame surface 'emitter' for a zero area
    text = TWO_SQUARES.read_text().replace("1.0, ", "1e49, ").replace("1.0]", "1e49]")
    (tmp_path / "scene.toml").write_text(text.replace('unit = "m"', 'unit = "ft"'))
    assert solve(tmp_path / "scene.toml", tmp_path / "out") == 2
    one_line(capsys.readouterr().err, "surface 'emitter': field 'polygons': polygon 0: vertex 0: "
                                      "components must be within ±1e+12")


def test_squares_scaled_by_1e45_name_the_field_without_warnings(tmp_path, capsys):
    scene = two_squares(tmp_path, 'unit = "m"', 'unit = "m"')
    text = scene.read_text().replace('polygons = [[[0.0, 0.0, 0.0]',
                                     'transform = { scale = 1e45 }\npolygons = [[[0.0, 0.0, 0.0]')
    scene.write_text(text)
    assert solve(scene, tmp_path / "out") == 2
    one_line(capsys.readouterr().err, "surface 'receiver': field 'polygons': coordinates must be "
                                      "finite and within ±1e+12 m after transform and unit")


def test_a_binary_stl_of_random_triangles_blames_its_mesh(tmp_path, capsys):
    rng = np.random.default_rng(3)
    # 80-byte header, 2 triangles of 50 random bytes each (normal, 3 vertices, attribute)
    (tmp_path / "noise.stl").write_bytes(bytes(80) + np.uint32(2).tobytes() + rng.bytes(100))
    scene = two_squares(tmp_path, 'polygons = [[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, '
                                  '0.0], [0.0, 1.0, 0.0]]]', 'mesh = "noise.stl"')
    assert solve(scene, tmp_path / "out") == 2
    err = capsys.readouterr().err
    one_line(err, "surface 'receiver': field 'mesh'")
    assert "emitter" not in err


def test_random_bytes_as_mgf_give_one_line(tmp_path, capsys):
    noise = tmp_path / "noise.mgf"
    noise.write_bytes(np.random.default_rng(0).bytes(300_000))
    assert solve(noise, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err.count("\n") <= 2 and "error: " in err.splitlines()[-1], err


def test_a_file_name_with_a_newline_stays_on_one_line(tmp_path, capsys):
    assert solve(tmp_path / "two\nlines.toml", tmp_path / "out") == 2
    one_line(capsys.readouterr().err, "two\\nlines.toml: no such file")


# --- The memory budget --------------------------------------------------------------------------


def test_a_camera_of_ten_billion_pixels_is_refused(tmp_path, capsys):
    (tmp_path / "box.mgf").write_text(BOX_MGF)
    assert solve(tmp_path / "box.mgf", tmp_path / "out", "--method", "importance", "--eye", *EYE,
                 "--target", *TARGET, "--resolution", "100000", "100000") == 2
    one_line(capsys.readouterr().err, "the 1e+10 pixels of camera 'cli_camera'",
             "lower its resolution, or raise --memory-budget")


def test_uniform_level_30_is_refused(tmp_path, capsys):
    assert solve(TWO_SQUARES, tmp_path / "out", "--method", "uniform", "--level", "30") == 2
    one_line(capsys.readouterr().err, "--level 30", "lower --level")


@pytest.mark.parametrize("options, expected", [
    ((), "the initial cluster links come to more than"),
    (("--clusters", "off"), "use --clusters on"),
])
def test_a_stack_of_copies_of_one_face_is_refused(tmp_path, capsys, options, expected):
    # 0.1 mm apart, no cluster of copies is ever separated from the next: all 2.5e7 pairs
    # are asked for (issue 15's 20,000 copies, 4e8 pairs, are refused the same way in 27 s)
    square = "v a =\n\tp 0 0 0\nv b =\n\tp 1 0 0\nv c =\n\tp 1 1 0\nv d =\n\tp 0 1 0\n"
    text = BOX_MGF + square + "m white\nxf -a 5000 -t 0 0 0.0001\nf a b c d\nxf\n"
    (tmp_path / "stack.mgf").write_text(text)
    assert solve(tmp_path / "stack.mgf", tmp_path / "out", "--memory-budget", "256",
                 *options) == 2
    one_line(capsys.readouterr().err, expected)


@pytest.mark.parametrize("arrays", ["xf -a 1e15\n", "xf -a 1000000\n",
                                    "xf -a 1000\nxf -a 1000\nxf -a 1000\n"])
def test_huge_mgf_arrays_are_refused(tmp_path, capsys, arrays):
    (tmp_path / "a.mgf").write_text(BOX_MGF + arrays + "f a b c d\n")
    assert solve(tmp_path / "a.mgf", tmp_path / "out", "--memory-budget", "8192") == 2
    one_line(capsys.readouterr().err, "instances", "--memory-budget")


def test_fifty_thousand_small_triangles_in_a_room_are_refused_at_8_gib(tmp_path, capsys):
    # the room of issue 15: MemoryError after 95 s at 7.1 GB before the budget was checked;
    # now refused once the initial cluster links are known (~7 s at load 1)
    import pyvista as pv

    rng = np.random.default_rng(0)
    n = 50_000
    centre = rng.uniform([0.5, 0.5, 0.3], [5.5, 5.5, 2.7], (n, 3))
    a, b = rng.normal(size=(2, n, 3))
    a /= np.linalg.norm(a, axis=1)[:, None]
    b -= (b * a).sum(axis=1)[:, None] * a
    b /= np.linalg.norm(b, axis=1)[:, None]
    points = np.stack([centre, centre + 0.02 * a, centre + 0.02 * b], axis=1).reshape(-1, 3)
    faces = np.column_stack([np.full(n, 3), np.arange(3 * n).reshape(-1, 3)])
    pv.PolyData(points, faces=faces.ravel()).save(tmp_path / "bits.ply")
    (tmp_path / "room.toml").write_text(ROOM)
    assert solve(tmp_path / "room.toml", tmp_path / "out", "--memory-budget", "8192") == 2
    one_line(capsys.readouterr().err, "the initial cluster links'", "face weights",
             "memory budget of 8,192 MiB", "raise --memory-budget")
    assert not (tmp_path / "out").exists()


ROOM = textwrap.dedent("""\
    [scene]
    name = "room"

    [[surface]]
    name = "shell"
    reflectance = 0.5
    polygons = [[[0, 0, 0], [6, 0, 0], [6, 6, 0], [0, 6, 0]], [[0, 0, 3], [0, 6, 3], [6, 6, 3],
                [6, 0, 3]], [[0, 0, 0], [0, 0, 3], [6, 0, 3], [6, 0, 0]], [[6, 0, 0], [6, 0, 3],
                [6, 6, 3], [6, 6, 0]], [[6, 6, 0], [6, 6, 3], [0, 6, 3], [0, 6, 0]],
                [[0, 6, 0], [0, 6, 3], [0, 0, 3], [0, 0, 0]]]

    [[surface]]
    name = "lamp"
    reflectance = 0.0
    emission = 10.0
    polygons = [[[2.5, 2.5, 2.99], [2.5, 3.5, 2.99], [3.5, 3.5, 2.99], [3.5, 2.5, 2.99]]]

    [[surface]]
    name = "bits"
    reflectance = 0.5
    two_sided = true
    mesh = "bits.ply"
    """)


# --- Output folders -----------------------------------------------------------------------------


def test_a_solve_without_a_camera_removes_the_old_camera_files(tmp_path):
    (tmp_path / "box.mgf").write_text(BOX_MGF)
    out = tmp_path / "out"
    assert solve(tmp_path / "box.mgf", out, "--method", "importance", "--eye", *EYE,
                 "--target", *TARGET, "--resolution", "16", "9", *QUICK) == 0
    assert {"links.vtp", "image_cli_camera.npy"} <= {p.name for p in out.iterdir()}
    (out / "notes.txt").write_text("the user's")
    assert solve(TWO_SQUARES, out) == 0
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "notes.txt",
                                                     "solution.vtp", "stats.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.mgf", "out"]  # no staging left
    assert load_result(out).links is None


KILLER = textwrap.dedent("""\
    import os, signal, sys
    from pathlib import Path
    out = Path(sys.argv[1]).resolve()
    real, moved = os.replace, []

    def replace(source, target):
        # SIGKILL at the third rename into the folder: after the manifest's mark and
        # solution.vtp, before stats.json
        if Path(target).resolve().parent == out:
            moved.append(target)
            if len(moved) == 3:
                os.kill(os.getpid(), signal.SIGKILL)
        real(source, target)
    os.replace = replace
    from hradviz.cli import main
    main(["solve", "data/two_squares.toml", "--out", str(out), "--quiet", "--method",
          "uniform", "--level", "1"])
    """)


def test_a_kill_between_the_renames_leaves_no_solution_a_reader_takes(tmp_path, capsys):
    out = tmp_path / "out"
    assert solve(TWO_SQUARES, out) == 0
    old = (out / "stats.json").read_bytes()
    killed = subprocess.run([sys.executable, "-c", KILLER, str(out)], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert (out / "stats.json").read_bytes() == old  # the new solution.vtp beside the old stats
    with pytest.raises(ResultError, match="did not finish"):
        load_result(out)
    assert run("render", out, "--out", tmp_path / "x.png") == 2
    one_line(capsys.readouterr().err, "a solve into it did not finish", command="render")
    assert solve(TWO_SQUARES, out) == 0  # solved again, whole
    assert load_result(out).stats["method"] == "hr"


def test_no_free_space_is_refused_before_anything_is_written(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    assert solve(TWO_SQUARES, out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    class Usage:
        free = 1000
    monkeypatch.setattr("solver.solution.shutil.disk_usage", lambda path: Usage)
    assert solve(TWO_SQUARES, out, "--method", "uniform", "--level", "1") == 2
    one_line(capsys.readouterr().err, f"{out}: the solution needs", "MiB free")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_write_failing_on_a_full_disk_names_the_file(tmp_path, capsys, monkeypatch):
    # simulated: open() of the staged files fails as a full disk does (ENOSPC)
    out = tmp_path / "out"
    assert solve(TWO_SQUARES, out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def full(path, mode="r", *args, **kwargs):
        if "w" in mode and Path(path).name == "stats.json":
            raise OSError(28, "No space left on device")
        return open(path, mode, *args, **kwargs)
    monkeypatch.setattr("solver.solution.open", full, raising=False)
    assert solve(TWO_SQUARES, out, "--method", "uniform", "--level", "1") == 2
    one_line(capsys.readouterr().err, f"{out / 'stats.json'}: cannot be written: No space left")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.fixture
def tiny_disk(tmp_path):
    """A 256 KiB tmpfs at tmp_path/disk (root only), unmounted afterwards."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = os.geteuid() == 0 and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)],
        capture_output=True).returncode == 0
    if not mounted:
        pytest.skip("mounting a tmpfs needs root")
    yield disk
    subprocess.run(["umount", str(disk)], check=True)


def test_a_real_full_disk_fails_cleanly_naming_the_folder(tiny_disk, capsys, monkeypatch):
    # an 8 KB tmpfs crashed VTK's writer (SIGSEGV); here the disk fills for real
    out = tiny_disk / "out"
    assert solve(TWO_SQUARES, out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    free = os.statvfs(tiny_disk).f_bavail * os.statvfs(tiny_disk).f_frsize
    (tiny_disk / "filler").write_bytes(bytes(free - 4096))
    assert solve(TWO_SQUARES, out) == 2
    one_line(capsys.readouterr().err, f"{out}: the solution needs")
    # past the free-space check, the writes themselves fail: the file is named
    monkeypatch.setattr("solver.solution._SPACE_MARGIN", -2**30)
    assert solve(TWO_SQUARES, out) == 2
    one_line(capsys.readouterr().err, f"{out}/", "cannot be written: No space left on device")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["filler", "out"]
    assert load_result(out).stats["method"] == "hr"


def test_ctrl_c_ends_with_one_line_and_status_130(tmp_path):
    process = subprocess.Popen(
        [sys.executable, "-m", "hradviz.cli", "solve", "data/cornell.toml", "--out",
         str(tmp_path / "out"), "--tol", "1e-6"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = b""
    while b"refining" not in seen:  # the progress bar: the solve has begun
        chunk = os.read(process.stderr.fileno(), 4096)
        assert chunk, seen
        seen += chunk
    process.send_signal(signal.SIGINT)
    _, rest = process.communicate(timeout=120)
    err = (seen + rest).decode()
    assert process.returncode == 130, err
    assert "Traceback" not in err
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert last == "hradviz solve: interrupted; nothing more was written"
    assert not (tmp_path / "out").exists()


# --- stats.json read back -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def camera_result(tmp_path_factory):
    """A solved folder with a camera: BOX_MGF seen from inside."""
    folder = tmp_path_factory.mktemp("camera")
    (folder / "box.mgf").write_text(BOX_MGF)
    out = folder / "out"
    assert solve(folder / "box.mgf", out, "--method", "importance", "--eye", *EYE, "--target",
                 *TARGET, "--resolution", "16", "9", *QUICK) == 0
    return out


@pytest.mark.parametrize("edit, expected", [
    (lambda s: s["importance_sources"][0].update(eye=[0.5, 0.1, 0.5, 1.0]),
     "importance 'cli_camera': field 'eye': must have 3 items, not 4"),
    (lambda s: s["importance_sources"][0].update(eye=[float("nan")] * 3), "NaN is not JSON"),
    (lambda s: s["importance_sources"][0].update(resolution=[16]), "field 'resolution'"),
    (lambda s: s["importance_sources"][0].update(type="lamp"), "field 'type'"),
    (lambda s: s.clear(), "field 'scene' missing"),
    (lambda s: s.update(leaves=3), "field 'leaves' is 3"),
    (lambda s: s.update(method="magic"), "field 'method' must be one of"),
])
@pytest.mark.parametrize("command", ["render", "figure"])
def test_render_and_figure_check_stats_json(camera_result, tmp_path, capsys, edit, expected,
                                            command):
    folder = tmp_path / "result"
    folder.mkdir()
    for name in ("solution.vtp", "stats.json"):  # a hand-made folder: no manifest
        (folder / name).write_bytes((camera_result / name).read_bytes())
    stats = json.loads((folder / "stats.json").read_text())
    edit(stats)
    (folder / "stats.json").write_text(json.dumps(stats))
    assert run(command, folder, "--out", tmp_path / "x.png") == 2
    one_line(capsys.readouterr().err, "stats.json", expected, command=command)
    assert not (tmp_path / "x.png").exists()


def test_a_file_changed_after_the_solve_is_refused(camera_result, capsys):
    stats = camera_result / "stats.json"
    text = stats.read_text()
    try:
        stats.write_text(text + " ")
        with pytest.raises(ResultError, match="not the file manifest.json lists"):
            load_result(camera_result)
    finally:
        stats.write_text(text)
    assert load_result(camera_result).sources[0].name == "cli_camera"
