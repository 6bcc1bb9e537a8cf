"""``hradviz animate``, ``view`` (driven off screen) and ``demo`` (end to end, --quick)."""
from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import pyvista as pv
from PIL import Image

import solver
from hradviz.cli import main
from hradviz.cli.animate import draw, gathered_frames, gathered_pass, pass_exposure, pass_view
from hradviz.cli.demo import DEMOS, data_folder
from hradviz.cli.view import KEYS, KEYS_TEXT, LINKS_TITLE, VIEW_LINKS, build_viewer
from hradviz.results import Result
from solver.cameras import path_cameras
from solver.scene import Camera

pv.OFF_SCREEN = True

ROOT = Path(__file__).resolve().parents[2]
TOL = "1e-2"

#: A floor, a back wall, a side wall and a lamp (z up), seen by a camera and a 4-frame walk.
TINY = """
[scene]
name = "tiny"
unit = "m"

[[surface]]
name = "floor"
reflectance = 0.6
polygons = [[[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]]]

[[surface]]
name = "wall"
reflectance = [0.6, 0.3, 0.2]
polygons = [[[0, 2, 0], [2, 2, 0], [2, 2, 1.5], [0, 2, 1.5]]]

[[surface]]
name = "side"
reflectance = [0.2, 0.5, 0.3]
polygons = [[[0, 0, 0], [0, 2, 0], [0, 2, 1.5], [0, 0, 1.5]]]

[[surface]]
name = "light"
reflectance = 0.5
emission = 10.0
polygons = [[[0.7, 0.7, 1.5], [0.7, 1.3, 1.5], [1.3, 1.3, 1.5], [1.3, 0.7, 1.5]]]

[[importance]]
type = "camera"
name = "eye"
eye = [1.0, -1.5, 1.0]
target = [1.0, 1.0, 0.4]
up = [0.0, 0.0, 1.0]
fov = 50.0
resolution = [24, 24]

[[importance]]
type = "path"
name = "walk"
keyframes = [
    { eye = [0.4, -1.2, 0.9], target = [1.0, 1.5, 0.3] },
    { eye = [1.6, -1.2, 0.9], target = [1.0, 1.5, 0.3] },
]
up = [0.0, 0.0, 1.0]
fov = 50.0
resolution = [24, 24]
frames = 4
"""


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("scene") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def passes(tiny_scene):
    """The solutions ``on_pass`` sees for the tiny scene at TOL, and the final one."""
    seen = []
    final = solver.solve(solver.load_scene(str(tiny_scene)), method="importance",
                         tol=float(TOL), on_pass=lambda s: seen.append(Result.from_solution(s)))
    assert len(seen) >= 2, "the tiny scene should refine at least once"
    return seen, final


def animate(scene, out, *options):
    return main(["animate", str(scene), "--out", str(out), "--size", "96x96", "--tol", TOL,
                 "--quiet", *options])


# --------------------------------------------------------------------------- animate

def test_animate_writes_a_gif_with_one_frame_per_pass(tiny_scene, passes, tmp_path, capsys):
    out = tmp_path / "movie" / "tiny.gif"
    assert animate(tiny_scene, out, "--fps", "5") == 0
    with Image.open(out) as gif:
        assert gif.n_frames == len(passes[0])
        assert gif.size == (96, 96)
        assert gif.info["duration"] == 200
        frames = []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB"), int))
    # the frames differ (the mesh and the caption change) and are not blank
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(frames, frames[1:]))
    assert all(f.std() > 10 for f in frames)
    assert f"wrote {out}" in capsys.readouterr().out
    assert [p.name for p in out.parent.iterdir()] == ["tiny.gif"], "temporary file left behind"


def test_animate_importance_frames_carry_each_pass_importance(passes):
    seen, final = passes
    for result in seen:
        mesh = result.mesh
        for name in ("importance", "direct_importance", "error"):
            values = np.asarray(mesh.cell_data[name])
            assert len(values) == mesh.n_cells and np.all(np.isfinite(values))
            assert values.min() >= 0 and values.max() > 0, name
    # each pass's fields are its own: later passes have more, smaller elements
    assert seen[-1].mesh.n_cells > seen[0].mesh.n_cells


def test_animate_importance_field_gif(tiny_scene, passes, tmp_path):
    out = tmp_path / "importance.gif"
    assert animate(tiny_scene, out, "--field", "importance", "--camera", "isometric") == 0
    with Image.open(out) as gif:
        assert gif.n_frames == len(passes[0])


def test_animate_writes_an_mp4_with_the_walk(tiny_scene, passes, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg",
                                         reason="imageio-ffmpeg is not installed: no MP4")
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as error:
        pytest.skip(f"no ffmpeg from imageio-ffmpeg: {error}")
    out = tmp_path / "tiny.mp4"
    # an odd size: H.264 in yuv420p needs even ones, the frames are padded
    assert main(["animate", str(tiny_scene), "--out", str(out), "--size", "95x71",
                 "--tol", TOL, "--path", "walk", "--fps", "4", "--quiet"]) == 0
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == len(passes[0]) + 4
    assert seconds == pytest.approx(frames / 4, abs=0.3)
    reader = imageio_ffmpeg.read_frames(str(out))
    assert next(reader)["size"] == (96, 72)
    reader.close()


def test_animate_walk_frames_are_the_final_gather_at_each_camera(tiny_scene, tmp_path):
    out = tmp_path / "walk.gif"
    assert animate(tiny_scene, out, "--path", "walk") == 0
    scene = solver.load_scene(str(tiny_scene))
    cameras = path_cameras(scene.importance[1])
    final = solver.solve(scene, method="importance", tol=float(TOL), views=cameras)
    expected = gathered_frames(final, cameras, (96, 96), lambda cam: (
        f"{cam.name}: final gather, {final.stats['leaves']} elements"))
    with Image.open(out) as gif:
        walk = []
        for k in range(gif.n_frames - len(cameras), gif.n_frames):
            gif.seek(k)
            walk.append(np.asarray(gif.convert("RGB"), int))
    for got, want in zip(walk, expected):
        # the lower half is image, under the title; GIF's palette of 256 colours moves a
        # pixel by a few levels
        assert np.abs(got[48:] - want[48:].astype(int)).mean() < 3
    assert not np.array_equal(walk[0], walk[-1])


def test_animate_pass_frames_are_each_pass_final_gather(tiny_scene, tmp_path):
    out = tmp_path / "passes.gif"
    assert animate(tiny_scene, out, "--camera", "eye") == 0
    scene = solver.load_scene(str(tiny_scene))
    at = pass_view(next(s for s in scene.importance if s.name == "eye"))
    seen = []

    def keep(snapshot):
        solver.gather_views(snapshot, [at])
        seen.append(Result.from_solution(snapshot))
    solver.solve(scene, method="importance", tol=float(TOL), on_pass=keep)
    exposure = pass_exposure(seen, at)
    with Image.open(out) as gif:
        assert gif.n_frames == len(seen)
        got = []
        for k in range(gif.n_frames):
            gif.seek(k)
            got.append(np.asarray(gif.convert("RGB"), int))
    for k, (frame, result) in enumerate(zip(got, seen)):
        title = (f"pass {k + 1} of {len(seen)}: {result.stats['leaves']} elements, "
                 f"{result.stats['links']} links")
        want = gathered_pass(result, at, (96, 96), exposure, title).astype(int)
        leaves = draw(result, "radiosity", at, (96, 96), exposure, None, title).astype(int)
        # the lower half is picture, under the title; GIF's 256-colour palette moves a pixel
        # by a few levels, while the leaves' picture of the same pass is far off
        assert np.abs(frame[48:] - want[48:]).mean() < 3
        assert np.abs(frame[48:] - leaves[48:]).mean() > 6


def test_solve_views_gathers_path_frames_and_render_shows_them(tiny_scene, tmp_path, capsys):
    from hradviz import load_result
    from hradviz.figures import radiance_view
    from hradviz.plotting import find_camera
    from hradviz.sweep import Job, Screenshot

    out = tmp_path / "solved"
    # a camera source is gathered anyway: naming it is no error, and no view of its name
    assert main(["solve", str(tiny_scene), "--tol", TOL, "--quiet", "--out", str(out),
                 "--views", "walk[1]", "eye"]) == 0
    result = load_result(out)
    assert [v.name for v in result.views] == ["walk[1]"]
    assert (out / "image_walk[1].npy").is_file()
    image, how = radiance_view(result, find_camera(result, "walk[1]"), (48, 48))
    assert how == "final gather"
    assert radiance_view(result, find_camera(result, "walk[2]"), (48, 48))[1] != "final gather"
    for bad in ("nowhere", "isometric"):
        assert main(["solve", str(tiny_scene), "--quiet", "--out", str(tmp_path / bad),
                     "--views", bad]) == 2
        assert f"--views {bad!r}" in capsys.readouterr().err
    # batch: the solve gathers where a radiance screenshot looks from
    job = Job(scene=str(tiny_scene), method="importance", tol=None, level=None,
              importance=(), seed=0, out=str(out), screenshots=(
                  Screenshot("a.png", camera="walk[3]"), Screenshot("b.png", "importance",
                                                                    camera="walk[0]"),
                  Screenshot("c.png", camera="isometric")))
    command = job.command()
    assert command[command.index("--views") + 1:] == ["walk[3]"]


def test_gathered_frames_keep_the_aspect_and_one_exposure(passes):
    cam = Camera("c", np.zeros(3), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), 50.0, (8, 4))
    dim = replace(cam, name="dim")
    final = SimpleNamespace(images={"c": np.full((4, 8, 3), 2.0), "dim": np.full((4, 8, 3), 1.0)})
    # a long title: a small font, a band of about 12 pixels
    bright, faint = gathered_frames(final, [cam, dim], (64, 64), lambda c: "a" * 20)
    assert bright.shape == faint.shape == (64, 64, 3)
    # the 2:1 image fills the width of the box under the band, black above and below it
    lit = (bright > 0).any(axis=(1, 2))
    rows = np.flatnonzero(lit[20:]) + 20
    assert len(rows) == 32 and np.ptp(rows) == 31 and not lit[-1]
    assert (bright[rows] > 0).all(), "the image is 64 pixels wide"
    assert faint[rows].mean() < bright[rows].mean(), "one exposure for the walk: dim stays dim"


@pytest.mark.parametrize("options, message", [
    (["--out", "movie.avi"], "unknown movie format '.avi'"),
    (["--out", "movie"], "unknown movie format '(no suffix)'"),
    (["--out", "m.gif", "--camera", "nowhere"], "no camera named 'nowhere'"),
    (["--out", "m.gif", "--path", "eye"], "no camera path named 'eye' (available: walk)"),
    (["--out", "m.gif", "--field", "nonsense"], "cannot be animated"),
    (["--out", "m.gif", "--field", "error", "--method", "hr"], "needs --method importance"),
    (["--out", "m.gif", "--field", "importance", "--method", "hr"], "needs --method importance"),
    (["--out", "m.gif", "--fps", "0"], "--fps"),
    (["--out", "m.gif", "--size", "10x10"], "--size"),
])
def test_animate_bad_arguments_are_one_line_exit_2(tiny_scene, tmp_path, capsys, monkeypatch,
                                                   options, message):
    monkeypatch.chdir(tmp_path)
    assert main(["animate", str(tiny_scene), "--quiet", *options]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hradviz animate: error: ") and err.count("\n") == 1, err
    assert message in err
    assert list(tmp_path.iterdir()) == [], "nothing is written"


# --------------------------------------------------------------------------- view

def test_view_build_viewer_off_screen(passes, tmp_path):
    result = Result.from_solution(passes[1])
    plotter, state = build_viewer(result, off_screen=True, camera="isometric", size=(300, 240),
                                  screenshot_dir=tmp_path)
    try:
        # every key is registered with the interactor
        callbacks = plotter.iren._key_press_event_callbacks
        for key, method, _, _ in KEYS:
            assert getattr(state, method) in callbacks[key], key
            assert state.keys[key] == getattr(state, method)

        # f: the next field, drawn with its own scalars
        assert state.field == "radiosity"
        assert state.field_actor.mapper.GetArrayName() == "display_rgb"
        state.cycle_field()
        assert state.field == state.fields[1] == "importance"
        assert state.field_actor.mapper.GetArrayName() == "importance"
        assert "importance, 1/(sr m²)" in plotter.scalar_bars.keys()

        # e: the mesh is one more actor
        drawn = len(state.visible_actors())
        state.toggle_edges()
        assert state.edges and len(state.visible_actors()) == drawn + 1
        assert state.edge_actor.mapper.dataset.n_lines > 0
        state.toggle_edges()
        assert not state.edges and len(state.visible_actors()) == drawn

        # l: the links of largest error, coloured by it on a log scale, with their own bar
        state.toggle_links()
        assert state.links and state.links_actor.GetVisibility()
        assert state.links_actor.mapper.GetArrayName() == "error"
        assert state.links_actor.mapper.GetLookupTable().GetScale() == 1  # VTK_SCALE_LOG10
        error = np.asarray(result.links.cell_data["error"])
        shown = state.links_actor.mapper.dataset
        assert shown.n_cells == min(VIEW_LINKS, int((error > 0).sum()))
        assert np.min(shown.cell_data["error"]) >= np.sort(error)[::-1][shown.n_cells - 1]
        assert plotter.scalar_bars[LINKS_TITLE].GetVisibility()
        # the status says so, in the margin under the view, not over it
        keys = plotter.renderers[1].actors[KEYS_TEXT].input
        assert f"links the {shown.n_cells} of {result.links.n_cells:,}" in keys
        assert KEYS_TEXT not in plotter.renderers[0].actors
        state.toggle_links()
        assert not state.links_actor.GetVisibility()
        assert "links off" in plotter.renderers[1].actors[KEYS_TEXT].input

        # i: the camera frustum and the walk are drawn from outside, and hidden
        assert state.overlays and len(state.overlay_actors) >= 2
        before = len(state.visible_actors())
        state.toggle_overlays()
        assert len(state.visible_actors()) == before - len(state.overlay_actors)
        state.toggle_overlays()
        assert len(state.visible_actors()) == before

        # a real key press reaches the same callbacks
        plotter.iren.interactor.SetKeySym("f")
        plotter.iren.interactor.InvokeEvent("KeyPressEvent")
        assert state.field == state.fields[2]
        assert state.field_actor.mapper.GetArrayName() == state.field

        # s and h
        path = state.save_screenshot()
        assert path.parent == tmp_path and path.name.startswith("screenshot_")
        with Image.open(path) as image:
            assert image.size == (300, 240)
        state.print_help()
        assert "s  save a screenshot" in state.messages[-1]
        # the key list is drawn
        assert "f field" in plotter.renderers[1].actors[KEYS_TEXT].input
    finally:
        plotter.close()


def display_point(renderer, point):
    """Where a world point (3,) m is drawn in the window: VTK display (x, y), y up."""
    renderer.SetWorldPoint(*point, 1.0)
    renderer.WorldToDisplay()
    return renderer.GetDisplayPoint()[:2]


def test_view_picks_the_leaf_under_a_point_and_draws_its_links(passes):
    from hradviz.serve import element_links

    result = Result.from_solution(passes[1])
    # opened on the camera's final gather: a pick turns to the leaves, which are picked
    plotter, state = build_viewer(result, off_screen=True, camera="eye", size=(300, 300))
    try:
        assert state.gathered
        on_floor = np.array([1.2, 0.4, 0.0])
        leaf = int(result.mesh.find_closest_cell(on_floor))
        x, y = display_point(plotter.renderers[0], on_floor)
        assert state.pick(x, y) == leaf and state.picked == leaf and not state.gathered
        expected = len(element_links(result, leaf))
        assert expected > 0, "the tiny scene's floor leaves receive links"
        outline, links = state.pick_actors
        assert links.mapper.dataset.n_cells == expected
        assert outline.mapper.dataset.n_cells == result.mesh.get_cell(leaf).n_edges
        text = plotter.renderers[1].actors[KEYS_TEXT].input
        assert f"picked leaf {leaf} (floor), {expected} links ending on it" in text
        importance = float(np.mean(result.mesh.cell_data["importance"][leaf]))
        assert f"importance, 1/(sr m²): {importance:.3g}" in text
        # p at the mouse pointer is the same pick; above the walls there is no leaf, and
        # what was picked is cleared
        plotter.iren.interactor.SetEventPosition(int(round(x)), int(round(y)))
        state.keys["p"]()
        assert state.picked == leaf and state.messages[-1].startswith(f"picked leaf {leaf}")
        x, y = display_point(plotter.renderers[0], [1.0, 2.0, 3.5])
        plotter.iren.interactor.SetEventPosition(int(round(x)), int(round(y)))
        state.keys["p"]()
        assert state.picked == -1 and state.pick_actors == []
        assert state.messages[-1] == "no leaf there"
        assert "p over a leaf" in plotter.renderers[1].actors[KEYS_TEXT].input
    finally:
        plotter.close()


def test_view_opens_on_the_final_gather_then_turns_to_the_leaves(tmp_path):
    folder = tmp_path / "cornell"
    solver.solve(solver.load_scene(str(ROOT / "data" / "cornell.toml")), method="importance",
                 tol=3e-2).save(folder)
    plotter, state = build_viewer(str(folder), off_screen=True, size=(200, 260))
    try:
        assert state.gathered and "final gather" in plotter.renderers[1].actors[KEYS_TEXT].input
        assert not state.field_actor.GetVisibility()
        state.toggle_edges()
        assert not state.gathered and state.field_actor.GetVisibility()
        assert "radiosity" in plotter.renderers[1].actors[KEYS_TEXT].input
    finally:
        plotter.close()


def test_view_keeps_the_camera_when_the_field_changes(passes):
    plotter, state = build_viewer(Result.from_solution(passes[1]), off_screen=True,
                                  size=(200, 200))
    try:
        plotter.camera.azimuth = 25.0
        where = plotter.camera_position
        state.cycle_field()
        assert np.allclose(plotter.camera_position.position, where.position)
    finally:
        plotter.close()


def test_view_without_links_says_so(tmp_path):
    folder = tmp_path / "hr"
    solution = solver.solve(solver.load_scene(str(ROOT / "data" / "two_squares.toml")),
                            method="hr", tol=1e-2)
    solution.save(folder)
    plotter, state = build_viewer(str(folder), off_screen=True, size=(200, 200))
    try:
        assert "importance" not in state.fields
        state.toggle_links()
        assert not state.links and "no links.vtp" in state.messages[-1]
    finally:
        plotter.close()


def test_view_errors_are_exit_2(tmp_path, capsys):
    assert main(["view", str(tmp_path / "missing")]) == 2
    assert "no such result folder" in capsys.readouterr().err


# --------------------------------------------------------------------------- demo

def test_demo_data_is_found():
    folder = data_folder()
    assert (folder / "cornell.toml").is_file()


def test_demo_quick_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    written = [Path(p) for p in re.findall(r"^wrote (.+)$", printed, flags=re.M)]
    assert written and all(p.is_file() for p in written), printed
    present = [d for d in DEMOS if (data_folder() / f"{d.name}.toml").is_file()]
    assert {"cornell", "museum", "theater"} <= {d.name for d in present}
    for demo in present:
        folder = out / demo.name
        for name in ("solution.vtp", "stats.json", "links.vtp", "figure.png", "figure.pdf",
                     "radiance.png", "importance.png"):
            assert folder / name in written, f"{demo.name}/{name} not written"
        with Image.open(folder / "figure.png") as image:
            assert image.size[0] == 320
            assert np.asarray(image.convert("RGB")).std() > 10
        assert (folder / "figure.pdf").read_bytes().startswith(b"%PDF")
        with Image.open(folder / "importance.png") as image:
            assert image.size == (320, round(320 / demo.aspect))
        with Image.open(folder / "radiance.png") as image:
            radiance = np.asarray(image.convert("RGB"))
        # no clipped channel: 255 is the white point, the lamps' few pixels (it was 8-11%)
        assert (radiance == 255).any(axis=2).mean() < 0.01, demo.name
    assert (out / "cornell" / "image_camera.npy") in written
    assert (out / "museum" / "image_visitor.npy") in written


def test_demo_unknown_scene_is_exit_2(tmp_path, capsys):
    assert main(["demo", "--quick", "--out", str(tmp_path), "--scenes", "atlantis"]) == 2
    assert "no demo scene 'atlantis'" in capsys.readouterr().err
