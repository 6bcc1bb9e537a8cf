"""The pyvista front end: every field and overlay, tone mapping, crack-free smoothing, the CLI.

Screenshots are compared with the reference images in ``baseline/`` (200 x 200
PNGs; the figure's layout 400 pixels wide). To re-make them after a deliberate
change of the pictures or of the solver, run
``HRADVIZ_UPDATE_BASELINE=1 pytest tests/hradviz/test_plotting.py`` and look at every
image before committing it.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
import pyvista as pv
from numpy.testing import assert_array_equal
from PIL import Image

import solver
from hradviz import figure, figures, load_result, plot
from hradviz.cli import main
from hradviz.errors import ResultError
from hradviz.plotting import conforming_triangulation, new_plotter
from hradviz.results import Result
from hradviz.tonemap import tone_map
from solver.overlays import Overlay, box_lines
from solver.scene import Camera, CameraPath, ObjectImportance, Scene, ViewVolume
from solver.sources import ImportanceSource

pv.OFF_SCREEN = True

ROOT = Path(__file__).resolve().parents[2]
BASELINE = Path(__file__).resolve().parent / "baseline"
SIZE = (200, 200)
UPDATE = os.environ.get("HRADVIZ_UPDATE_BASELINE") == "1"
# pyvista.compare_images (vtkImageDifference, per-pixel threshold 1). On one machine llvmpipe is
# deterministic: a re-render gives exactly 0. Another CPU or Mesa build may rasterise polygon
# and line edges a little differently: 200 pixels off by 100 levels cost 12 here, so 40 allows
# about 1.5 % of a 200 x 200 picture to change at edges. A real change costs more: exposure
# x 1.05 gives 160, the camera moved by 1 mm 78, the Cornell box solved at tol 2.5e-3
# instead of 3e-3 73, edges on 1150, another field 890.
THRESHOLD = 40.0
FIELD_NAMES = ("radiosity", "importance", "direct_importance", "error", "error_share", "level",
               "area")
#: The overlays' colours (hradviz.plotting), 8-bit RGB.
RED, MAGENTA, ORANGE = (228, 26, 28), (255, 0, 255), (255, 127, 0)


# --------------------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def cornell(tmp_path_factory):
    """The Cornell box, importance-solved once at a coarse tolerance and saved."""
    folder = tmp_path_factory.mktemp("cornell")
    scene = solver.load_scene(str(ROOT / "data" / "cornell.toml"))
    solver.solve(scene, method="importance", tol=3e-3).save(folder)
    return folder


@pytest.fixture(scope="module")
def cornell_result(cornell):
    return load_result(cornell)


def _box(lo, hi):
    """Top and four sides of an axis-aligned box, outward normals."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return [[(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)],
            [(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)],
            [(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)],
            [(x1, y1, z0), (x0, y1, z0), (x0, y1, z1), (x1, y1, z1)],
            [(x0, y1, z0), (x0, y0, z0), (x0, y0, z1), (x0, y1, z1)]]


@pytest.fixture(scope="module")
def tiny():
    """A floor, a wall, a lamp and a 'statue' box (z up), with a path, a volume and an object.

    Solved once, coarsely, in memory: ``plot`` takes the Solution itself.
    """
    surfaces = (
        solver.make_surface("floor", [[(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0)]], 0.6),
        solver.make_surface("wall", [[(0, 2, 0), (2, 2, 0), (2, 2, 1.5), (0, 2, 1.5)]],
                            [0.6, 0.3, 0.2]),
        solver.make_surface("light", [[(0.7, 0.7, 1.5), (0.7, 1.3, 1.5), (1.3, 1.3, 1.5),
                                       (1.3, 0.7, 1.5)]], 0.5, E=10.0),
        solver.make_surface("statue", _box((0.8, 1.0, 0), (1.2, 1.4, 0.5)), [0.3, 0.5, 0.7]),
    )
    importance = (
        CameraPath("walk", np.array([(0.2, -1.5, 0.9), (1.0, -1.8, 1.2), (1.8, -1.5, 0.9)]),
                   np.array([(1.0, 1.0, 0.3)] * 3), np.array([0, 0, 1.0]), 50.0, (24, 24), 8),
        ViewVolume("audience", np.array([0.2, -1.2, 0.2]), np.array([1.8, -0.6, 0.8]),
                   np.array([0, 1.0, 0]), 40.0, 2000),
        ObjectImportance("statue", ("statue",)),
    )
    scene = Scene("tiny", surfaces, importance=importance)
    return solver.solve(scene, method="importance", tol=1e-2)


def only(solution, name):
    """The Result of ``solution`` with one importance source kept (for one overlay)."""
    result = Result.from_solution(solution)
    return dataclasses.replace(result, sources=[s for s in result.sources if s.name == name])


def shot(plotter):
    """The plotter's picture as (h, w, 3) uint8; the plotter is closed."""
    try:
        return plotter.screenshot(return_img=True)
    finally:
        plotter.close()


def check_baseline(image, name):
    """Compare with ``baseline/NAME.png`` (or write it, with HRADVIZ_UPDATE_BASELINE=1)."""
    path = BASELINE / f"{name}.png"
    if UPDATE:
        BASELINE.mkdir(exist_ok=True)
        Image.fromarray(image).save(path)
        return
    assert path.exists(), f"no baseline {path}: make it with HRADVIZ_UPDATE_BASELINE=1"
    error = pv.compare_images(image, str(path))
    assert error <= THRESHOLD, f"{name}: image differs from its baseline by {error:.1f}"


# --------------------------------------------------------------------------- regression

@pytest.mark.parametrize("field", FIELD_NAMES)
def test_each_field_matches_its_baseline(cornell_result, field):
    image = shot(plot(cornell_result, field=field, size=SIZE))
    assert image.shape == (SIZE[1], SIZE[0], 3)
    assert image.std() > 15, "blank picture"
    check_baseline(image, f"cornell_{field}")


def test_edges_and_flat_match_their_baselines(cornell_result):
    # the leaves as they are (the old default) stay drawable: flat, and flat with edges
    check_baseline(shot(plot(cornell_result, size=SIZE, edges=True, smooth=False)),
                   "cornell_edges")
    check_baseline(shot(plot(cornell_result, size=SIZE, smooth=False)), "cornell_flat")


def test_radiance_is_smooth_by_default_and_other_fields_flat(cornell_result):
    smooth = shot(plot(cornell_result, size=SIZE, smooth=True))
    assert pv.compare_images(shot(plot(cornell_result, size=SIZE)), smooth) == 0
    flat = shot(plot(cornell_result, field="importance", size=SIZE, smooth=False))
    assert pv.compare_images(shot(plot(cornell_result, field="importance", size=SIZE)),
                             flat) == 0


def test_camera_frustum_from_an_outside_view(cornell_result):
    image = shot(plot(cornell_result, camera="isometric", size=SIZE))
    check_baseline(image, "overlay_camera")
    red = (np.abs(image.astype(int) - RED).sum(axis=2) < 60).sum()
    assert red > 30, "the camera frustum is not drawn"
    # from the camera itself its own frustum is left out
    own = shot(plot(cornell_result, size=SIZE))
    assert (np.abs(own.astype(int) - RED).sum(axis=2) < 20).sum() < 5


@pytest.mark.parametrize("source, colour", [("walk", RED), ("audience", MAGENTA),
                                            ("statue", ORANGE)])
def test_each_importance_overlay_matches_its_baseline(tiny, source, colour):
    image = shot(plot(only(tiny, source), size=SIZE))
    check_baseline(image, f"overlay_{source}")
    # one-pixel lines: the statue's outline is some 20 pixels of its colour at 200 x 200
    assert (np.abs(image.astype(int) - colour).sum(axis=2) < 40).sum() > 10, "overlay missing"
    bare = shot(plot(only(tiny, source), size=SIZE, overlays=False))
    assert (np.abs(bare.astype(int) - colour).sum(axis=2) < 40).sum() < 5


@dataclasses.dataclass(frozen=True)
class Marker(ImportanceSource):
    """A source type written here alone: a box over the statue, and a view of its own."""

    name: str
    kind: ClassVar[str] = "marker"
    label: ClassVar[str] = "marker"
    seen_field: ClassVar[str] = "name"

    def cameras(self):
        return {"overhead": Camera("overhead", np.array([1.0, 1.2, 4.0]),
                                   np.array([1.0, 1.2, 0.0]), np.array([0.0, 1.0, 0.0]),
                                   40.0, (20, 20))}

    def overlay(self, size):
        return Overlay("box", (box_lines([0.7, 0.9, 0.0], [1.3, 1.5, 0.6]),))


def test_a_source_type_brings_its_own_overlay_and_cameras(tiny):
    """The pictures draw a source and offer its views without knowing its type."""
    from hradviz.plotting import camera_names, find_camera

    result = dataclasses.replace(Result.from_solution(tiny), sources=[Marker("m")])
    assert camera_names(result) == ["overhead"]
    assert find_camera(result, "overhead").name == "overhead"
    with pytest.raises(ResultError, match="available: overhead, isometric"):
        find_camera(result, "walk[0]")
    image = shot(plot(result, camera="overhead", size=SIZE))
    # seen from above, the box's top outline is a ring of magenta lines around the statue
    assert (np.abs(image.astype(int) - MAGENTA).sum(axis=2) < 40).sum() > 40
    bare = shot(plot(result, camera="overhead", size=SIZE, overlays=False))
    assert (np.abs(bare.astype(int) - MAGENTA).sum(axis=2) < 40).sum() < 5


def drawn(fig):
    """The Agg canvas of a matplotlib figure, drawn."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas


def figure_pixels(fig):
    """A matplotlib figure drawn: (h, w, 3) uint8."""
    return np.asarray(drawn(fig).buffer_rgba())[..., :3].copy()


def test_figure_layout_matches_its_baseline(cornell_result):
    fig = figure(cornell_result, size=(400, 400))
    image = figure_pixels(fig)
    assert image.shape[1] == 400 and image.shape[0] <= 400
    check_baseline(image, "cornell_figure")


def margin_texts(fig):
    """Every text a figure draws outside its views: titles and notes, colour-bar labels and
    the tick labels inside each bar's range, the legend's entries."""
    texts = [t for t in fig.texts if t.get_text()]
    for ax in fig.axes:
        if ax.images:
            continue
        lo, hi = sorted(ax.get_xlim())
        texts.append(ax.xaxis.label)
        texts += [t for t in ax.get_xticklabels()
                  if t.get_text() and lo * (1 - 1e-9) <= t.get_position()[0] <= hi * (1 + 1e-9)]
    return texts + [t for legend in fig.legends for t in legend.get_texts()]


@pytest.mark.parametrize("width", [320, 800, 1200])
def test_no_text_overlaps_another_or_a_view(cornell_result, tiny, width):
    # at the demo's sizes (--quick 320, 1200) and between: every text box clear of every
    # other, of the views and of the colour bars, inside the figure, and readable
    for result in (cornell_result, tiny):
        fig = figure(result, size=(width, width))
        renderer = drawn(fig).get_renderer()
        views = [ax for ax in fig.axes if ax.images]
        bars = [ax for ax in fig.axes if not ax.images]
        assert len(views) == 4 and len(bars) == 2, "four views, two colour bars"
        obstacles = [ax.get_window_extent() for ax in views + bars]
        for k, a in enumerate(obstacles):
            assert not any(a.overlaps(b) for b in obstacles[k + 1:]), "views overlap"
        texts = margin_texts(fig)
        boxes = [t.get_window_extent(renderer) for t in texts]
        frame = fig.bbox
        for k, (text, box) in enumerate(zip(texts, boxes)):
            what = f"{text.get_text()!r} at {width} px"
            assert not any(box.overlaps(view) for view in obstacles), what
            assert not any(box.overlaps(other) for other in boxes[k + 1:]), what
            assert frame.x0 <= box.x0 and box.x1 <= frame.x1, what
            assert frame.y0 <= box.y0 and box.y1 <= frame.y1, what
            # 7 pixels high at 320 px: the smallest size that reads on a screen
            assert text.get_fontsize() * figures.DPI / 72 >= 6.9, what


def test_the_figure_radiance_is_the_final_gather(cornell_result):
    from hradviz.figures import radiance_view
    from hradviz.plotting import find_camera
    from hradviz.tonemap import image_exposure

    view = find_camera(cornell_result, "camera")
    gathered = cornell_result.images["camera"]
    image, how = radiance_view(cornell_result, view, (256, 256), overlays=False)
    assert how == "final gather"
    # at the camera's own resolution the picture is the tone-mapped image, pixel for pixel
    assert_array_equal(image, tone_map(gathered, image_exposure(gathered)))
    image = radiance_view(cornell_result, view, (64, 64), overlays=False)[0]
    assert image.shape == (64, 64, 3)
    check_baseline(radiance_view(cornell_result, view, SIZE)[0], "cornell_gathered")
    flat, how = radiance_view(cornell_result, view, (64, 64), flat=True, overlays=False)
    assert how == "leaves, flat" and pv.compare_images(flat, image) > THRESHOLD
    outside, how = radiance_view(cornell_result, None, (64, 64))
    assert how == "leaves, interpolated"


def test_gathered_radiance_has_no_clipped_channel(cornell_result):
    from hradviz.figures import radiance_view
    from hradviz.plotting import find_camera

    image, _ = radiance_view(cornell_result, find_camera(cornell_result, None), (256, 256),
                             overlays=False)
    gathered = cornell_result.images["camera"]
    white = image == 255
    # the lamp's pixels (0.6% of the image) are the white point; the old clipped 8-11%
    assert white.any(axis=2).mean() < 0.01
    # nothing else clips: a channel reaches 255 only where the lamp covers part of the pixel
    # (its antialiased edge pixels hold a quarter of its radiance or more, which the curve
    # puts within the top 8-bit step), at least ten times the brightest lit surface
    surfaces = np.percentile(gathered, 99, axis=(0, 1))
    assert (gathered[white] > 10 * surfaces[np.nonzero(white)[2]]).all()


# --------------------------------------------------------------------------- pictures

def test_pictures_differ_between_fields(cornell_result):
    images = {f: shot(plot(cornell_result, field=f, size=SIZE)) for f in FIELD_NAMES}
    for k, a in enumerate(FIELD_NAMES):
        for b in FIELD_NAMES[k + 1:]:
            assert pv.compare_images(images[a], images[b]) > THRESHOLD, (a, b)


def test_requested_size_and_not_blank(tiny):
    image = shot(plot(tiny, field="importance", size=(240, 160)))
    assert image.shape == (160, 240, 3)
    assert image.std() > 15


def test_cornell_red_wall_left_green_wall_right(cornell_result):
    image = shot(plot(cornell_result, size=SIZE, overlays=False)).astype(float)
    rows = slice(SIZE[1] * 3 // 10, SIZE[1] * 7 // 10)
    left = image[rows, 3:SIZE[0] // 10].reshape(-1, 3).mean(axis=0)
    right = image[rows, -SIZE[0] // 10:-3].reshape(-1, 3).mean(axis=0)
    assert left[0] > 1.5 * left[1] and left[0] > 1.5 * left[2], left
    assert right[1] > 1.2 * right[0] and right[1] > 1.5 * right[2], right


def test_tone_map_exposure_curve_and_srgb():
    # x = 0.5 * [0, 0.5, 4] = [0, 0.25, 2], white point 2: 0.25 (1 + 0.25/4) / 1.25 = 0.2125,
    # sRGB 0.4983 -> 127; the largest value is white and nothing is brighter
    assert tone_map(np.array([[0.0, 0.5, 4.0]]), 0.5).tolist() == [[0, 127, 255]]
    # below x = 1 the white point is 1 and the curve the identity: sRGB of 0.001 is 0.0129
    assert tone_map(np.array([[0.001, 0.001, 0.001]]), 1.0).tolist() == [[3, 3, 3]]
    # a lamp 50 times the key: the largest value is white, and 255 is only the last 8-bit
    # step below it (y = 1 - (1/a - a)/w at x = a w rounds to 255 from a = 0.9 at w = 50)
    x = np.random.default_rng(0).uniform(0.0, 50.0, size=(1000, 3))
    display = tone_map(x, 1.0).astype(int)
    assert display[x == x.max()] == 255, "the largest value is the white point"
    assert (x[display == 255] >= 0.85 * x.max()).all(), "nothing far below it clips"
    order = np.argsort(x[:, 0])
    assert (np.diff(display[order, 0]) >= 0).all(), "the curve is monotonic"


def test_exposure_changes_the_radiance_picture(cornell_result):
    auto = shot(plot(cornell_result, size=SIZE, overlays=False))
    dark = shot(plot(cornell_result, size=SIZE, overlays=False, exposure=1.0))
    assert dark.mean() < auto.mean() - 20


def test_unknown_camera_and_field_are_clear_errors(cornell_result, tiny):
    with pytest.raises(ResultError, match=r"no camera named 'nope'.*available: camera"):
        plot(cornell_result, camera="nope")
    with pytest.raises(ResultError, match=r"unknown field 'bogus'"):
        plot(cornell_result, field="bogus")
    hr = solver.solve(solver.load_scene(str(ROOT / "data" / "two_squares.toml")), method="hr")
    with pytest.raises(ResultError, match=r"no 'importance' field"):
        plot(hr, field="importance")
    # a path frame is a camera too
    frame = shot(plot(only(tiny, "walk"), camera="walk[3]", size=SIZE))
    assert frame.std() > 15


@pytest.mark.parametrize("quiet", [False, True])
def test_the_figure_command_counts_its_four_views(cornell, tmp_path, bar_counts, quiet):
    out = tmp_path / "figure.png"
    assert main(["figure", str(cornell), "--out", str(out), "--size", "200x200"]
                + (["--quiet"] if quiet else [])) == 0
    assert out.is_file()
    counts = bar_counts("drawing")
    if quiet:
        assert counts == []
    else:
        assert counts[0] == (0, 4) and counts[-1] == (4, 4)


def test_figure_without_importance_says_so(tmp_path):
    hr = solver.solve(solver.load_scene(str(ROOT / "data" / "two_squares.toml")), method="hr")
    fig = figure(hr, size=(200, 200))
    texts = " ".join([t.get_text() for t in fig.texts]
                     + [ax.get_xlabel() for ax in fig.axes])
    assert "no importance" in texts and "level" in texts and "area" in texts


# --------------------------------------------------------------------------- smooth display

def two_level_mesh(tilt=True):
    """One unit square next to four half squares along its edge: a T-vertex at (1, 0.5)."""
    big = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    small = [[[1 + x, y, 0], [1.5 + x, y, 0], [1.5 + x, y + 0.5, 0], [1 + x, y + 0.5, 0]]
             for x in (0, 0.5) for y in (0, 0.5)]
    points = np.array([big] + small, float).reshape(-1, 3)
    if tilt:  # no edge along a pixel row or column
        c, s = np.cos(0.4), np.sin(0.4)
        points = points @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    faces = np.hstack([[4, *range(4 * k, 4 * k + 4)] for k in range(5)])
    mesh = pv.PolyData(points, faces=faces)
    radiosity = np.array([[2.0, 1.0, 0.5], [1.0, 2.0, 0.5], [1.5, 1.5, 1.5],
                          [0.5, 1.0, 2.0], [2.0, 2.0, 1.0]])
    mesh.cell_data["radiosity"] = radiosity
    mesh.cell_data["emission"] = np.zeros((5, 3))
    mesh.cell_data["area"] = np.array([1.0, 0.25, 0.25, 0.25, 0.25])
    mesh.cell_data["level"] = np.array([0, 1, 1, 1, 1])
    mesh.cell_data["surface"] = np.zeros(5, np.int64)
    return mesh


def test_smooth_triangulation_is_conforming():
    mesh = two_level_mesh(tilt=False)
    triangles, weights = conforming_triangulation(mesh)
    tri = triangles.regular_faces
    pid = triangles.point_data["point_id"][tri]
    edges = np.sort(np.concatenate([pid[:, [0, 1]], pid[:, [1, 2]], pid[:, [2, 0]]]), axis=1)
    unique, count = np.unique(edges, axis=0, return_counts=True)
    assert count.max() <= 2
    # edges used once lie on the outer boundary of the 2 x 1 rectangle
    by_id = {}
    for k, p in zip(triangles.point_data["point_id"], triangles.points):
        by_id[int(k)] = p
    for a, b in unique[count == 1]:
        pa, pb = by_id[a], by_id[b]
        on_x = np.isclose(pa[0], pb[0]) and (np.isclose(pa[0], 0) or np.isclose(pa[0], 2))
        on_y = np.isclose(pa[1], pb[1]) and (np.isclose(pa[1], 0) or np.isclose(pa[1], 1))
        assert on_x or on_y, ("crack or T-junction at", pa, pb)
    # the hanging vertex (1, 0.5) is a vertex of the big cell's triangles
    hanging = [k for k, p in by_id.items() if np.allclose(p, (1, 0.5, 0))]
    assert len(hanging) == 1
    big = triangles.cell_data["cell"] == 0
    assert hanging[0] in set(pid[big].ravel())
    # area-weighted mean at the hanging vertex: (1 * B_big + 0.25 B_1 + 0.25 B_2) / 1.5
    row = np.flatnonzero(np.all(np.isclose(triangles.points, (1, 0.5, 0)), axis=1))[0]
    expected = (mesh.cell_data["radiosity"][0] + 0.25 * mesh.cell_data["radiosity"][1]
                + 0.25 * mesh.cell_data["radiosity"][2]) / 1.5
    np.testing.assert_allclose((weights @ mesh.cell_data["radiosity"])[row], expected)
    np.testing.assert_allclose(np.asarray(weights.sum(axis=1)).ravel(), 1.0)


def test_smooth_display_has_no_cracks_at_the_t_vertex():
    mesh = two_level_mesh()
    result = Result(None, mesh)
    eye = mesh.center + np.array([0.3, -0.4, 3.2])
    camera = Camera("view", eye, np.array(mesh.center), np.array([0, 1.0, 0]), 40.0, SIZE)
    plotter = new_plotter(SIZE, background="black")
    plot(result, camera=camera, smooth=True, exposure=0.5, plotter=plotter)
    plotter.render()
    renderer = plotter.renderer
    # the shared edge, from (1, 0) to (1, 1) before the tilt, in display pixels
    a, b = mesh.points[1], mesh.points[2]
    pixels = []
    for t in np.linspace(0.05, 0.95, 60):
        renderer.SetWorldPoint(*(a + t * (b - a)), 1.0)
        renderer.WorldToDisplay()
        x, y, _ = renderer.GetDisplayPoint()
        pixels.append((SIZE[1] - 1 - int(round(y)), int(round(x))))
    image = shot(plotter)
    for row, col in pixels:
        patch = image[row - 1:row + 2, col - 1:col + 2].reshape(-1, 3)
        assert (patch.sum(axis=1) > 30).all(), f"crack pixel near {(row, col)}"
    assert (image.sum(axis=2) < 10).mean() > 0.2, "no background around the surface"


# --------------------------------------------------------------------------- CLI

def assert_one_line_error(err, command, *expected):
    assert err.count("\n") == 1 and err.startswith(f"hradviz {command}: error: "), err
    for text in expected:
        assert text in err, (text, err)


def test_cli_render_writes_a_png_of_the_requested_size(cornell, tmp_path, capsys):
    out = tmp_path / "pictures" / "importance.png"
    assert main(["render", str(cornell), "--field", "importance", "--out", str(out),
                 "--size", "240x160"]) == 0
    with Image.open(out) as picture:
        assert picture.size == (240, 160)
    assert capsys.readouterr().out == f"wrote {out}\n"
    assert [p.name for p in out.parent.iterdir()] == ["importance.png"]  # no temporary left


@pytest.mark.parametrize("options, expected", [
    (["--field", "bogus"], "unknown field 'bogus'"),
    (["--camera", "nope"], "no camera named 'nope'"),
    (["--size", "10x"], "--size must be WIDTHxHEIGHT"),
    (["--exposure", "-1"], "--exposure must be a positive number"),
])
def test_cli_render_bad_options_exit_2(cornell, tmp_path, capsys, options, expected):
    out = tmp_path / "x.png"
    assert main(["render", str(cornell), "--out", str(out), *options]) == 2
    assert_one_line_error(capsys.readouterr().err, "render", expected)
    assert not list(tmp_path.iterdir())


def test_cli_render_missing_or_unreadable_result_exit_2(tmp_path, capsys):
    assert main(["render", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x.png")]) == 2
    assert_one_line_error(capsys.readouterr().err, "render", "no such result folder")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "solution.vtp").write_text("not a VTK file")
    (bad / "stats.json").write_text("{}")
    assert main(["render", str(bad), "--out", str(tmp_path / "x.png")]) == 2
    assert_one_line_error(capsys.readouterr().err, "render", "solution.vtp")


def test_cli_figure_writes_png_and_pdf_with_vector_text(cornell, tmp_path, capsys):
    out = tmp_path / "figure.png"
    assert main(["figure", str(cornell), "--out", str(out), "--size", "300x300"]) == 0
    with Image.open(out) as picture:
        assert picture.size[0] == 300 and picture.size[1] <= 300
    pdf = tmp_path / "figure.pdf"
    assert main(["figure", str(cornell), "--out", str(pdf), "--size", "300x300",
                 "--no-overlays", "--links", "0"]) == 0
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF") and b"/FontFile2" in data, "TrueType text, not paths"


def test_cli_render_svg_has_text(cornell, tmp_path):
    out = tmp_path / "importance.svg"
    assert main(["render", str(cornell), "--field", "importance", "--out", str(out),
                 "--size", "200x200"]) == 0
    text = out.read_text()
    assert "<svg" in text and "<text" in text and "importance" in text
    assert [p.name for p in tmp_path.iterdir()] == ["importance.svg"]


def test_cli_render_radiance_png_is_the_gathered_image(cornell, tmp_path):
    out = tmp_path / "radiance.png"
    assert main(["render", str(cornell), "--out", str(out), "--size", "128x128"]) == 0
    with Image.open(out) as picture:
        image = np.asarray(picture.convert("RGB"))
    assert image.shape == (128, 128, 3)
    assert main(["render", str(cornell), "--out", str(out), "--size", "128x128",
                 "--flat"]) == 0
    with Image.open(out) as picture:
        assert pv.compare_images(np.asarray(picture.convert("RGB")), image) > THRESHOLD


@pytest.mark.parametrize("near", [0.0, 0.3])
def test_a_camera_near_plane_clips_the_view_as_the_pixel_rays_do(near):
    # an eye 0.1 m behind a wall: only a near plane past the wall shows what is beyond
    from hradviz.plotting import set_view

    plotter = new_plotter((64, 64))
    plotter.add_mesh(pv.Plane(center=(0, 0, 0.1), direction=(0, 0, -1), i_size=4, j_size=4),
                     color="red")
    plotter.add_mesh(pv.Plane(center=(0, 0, 2.0), direction=(0, 0, -1), i_size=8, j_size=8),
                     color="blue")
    set_view(plotter, Camera("c", np.zeros(3), np.array([0, 0, 1.0]), np.array([0, 1.0, 0]),
                             40.0, (64, 64), near))
    centre = plotter.screenshot(return_img=True)[32, 32]
    plotter.close()
    assert np.argmax(centre) == (2 if near else 0)  # blue beyond the wall, else the red wall
