"""``hradviz serve`` in a real headless browser: the page, the field switch, a baseline, Ctrl-C.

The server runs as the command line runs it, in a subprocess; Debian's chromium
(``/usr/bin/chromium``, installed by ``.ci/run``) loads the page through
playwright. To re-make the baseline after a deliberate change of the pictures,
run ``HRADVIZ_UPDATE_BASELINE=1 pytest tests/hradviz/test_serve.py`` and look at
the image before committing it.
"""
from __future__ import annotations

import io
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import solver
from hradviz.cli import main

ROOT = Path(__file__).resolve().parents[2]
BASELINE = Path(__file__).resolve().parent / "baseline" / "serve_radiosity.png"
UPDATE = os.environ.get("HRADVIZ_UPDATE_BASELINE") == "1"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
#: The flags of the project's rules: no GPU, no network but localhost, a fresh profile.
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1000, "height": 640}
#: Seconds to wait for the server to print its address (imports VTK and trame, reads the
#: folder) and to stop after SIGINT; generous for two shared, loaded cores.
START_S, STOP_S = 90, 30
#: Milliseconds a page waits for a picture or a message (playwright's default is 30 s): a
#: picture is rendered by llvmpipe, which two loaded cores can slow several times.
PAGE_MS = 120_000
#: Mean absolute difference (0-255 levels, over the view's pixels and channels) below which
#: the view matches its baseline. The picture is rendered by llvmpipe on the server, sent
#: as an image and drawn by chromium, all on the CPU: on one machine a reload gives 0. Another
#: Mesa build or CPU may rasterise polygon edges differently and the page may place the view a
#: pixel apart; that moves edge pixels only, well under 2 levels on average. A real change
#: costs far more: the importance field instead of radiance is measured by the test itself
#: (over 25 levels), and so is the outside view.
BASELINE_TOLERANCE = 2.0
#: Least mean absolute difference that counts as a different picture.
CHANGED = 10.0

@pytest.fixture(scope="module")
def cornell(tmp_path_factory):
    """The Cornell box importance-solved coarsely, without the final gather, and saved."""
    folder = tmp_path_factory.mktemp("serve_cornell")
    scene = solver.load_scene(str(ROOT / "data" / "cornell.toml"))
    solver.solve(scene, method="importance", tol=1e-2, final_gather=False).save(folder)
    return folder


class Server:
    """``hradviz serve FOLDER --port 0`` in a subprocess; ``url`` once it has said it."""

    def __init__(self, *folders):
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.process = subprocess.Popen(
            [sys.executable, "-m", "hradviz.cli", "serve", *map(str, folders), "--port", "0"],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = []
        reader = threading.Thread(target=lambda: first.append(self.process.stdout.readline()))
        reader.start()
        reader.join(START_S)
        line = first[0] if first else ""
        match = re.fullmatch(r"hradviz serve: (http://127\.0\.0\.1:(\d+)/) \(Ctrl-C stops it\)\n",
                             line)
        if match is None:
            self.process.kill()
            pytest.fail(f"no address line in {START_S} s: {line!r}; stderr "
                        f"{self.process.stderr.read()!r}")
        self.url = match.group(1)

    def interrupt(self):
        """Ctrl-C: the exit status and what the server wrote after its address."""
        self.process.send_signal(signal.SIGINT)
        out, err = self.process.communicate(timeout=STOP_S)
        return self.process.returncode, out, err


@pytest.fixture
def browser(tmp_path):
    """A page of Debian's chromium, headless, with a fresh profile in tmp_path."""
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"no chromium at {CHROMIUM}: apt-get install chromium (.ci/run does)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=CHROMIUM, args=CHROMIUM_FLAGS,
            viewport=VIEWPORT)
        try:
            page = context.new_page()
            page.set_default_timeout(PAGE_MS)
            yield page
        finally:
            context.close()


def _image_src(page, k=0):
    return page.evaluate(f"document.querySelector('#view{k} img')?.src ?? ''")


def settled_view(page, before="", k=0):
    """The picture of view k once a new one has arrived and no other follows: (h, w, 3) uint8."""
    page.wait_for_function(
        "([k, before]) => { const img = document.querySelector(`#view${k} img`);"
        " return img && img.src.startsWith('blob:') && img.src !== before"
        " && img.complete && img.naturalWidth > 0; }", arg=[k, before])
    src = _image_src(page, k)
    while True:  # a change may push more than one picture: wait for the last
        page.wait_for_timeout(700)
        if _image_src(page, k) == src:
            break
        src = _image_src(page, k)
    shot = page.locator(f"#view{k}").screenshot()
    return np.asarray(Image.open(io.BytesIO(shot)).convert("RGB")), src


def difference(a, b):
    """Mean absolute difference of two pictures, 0-255 levels."""
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


def choose(page, select_id, option):
    """Pick ``option`` in the page's vuetify select ``select_id``."""
    page.locator("div.v-field", has=page.locator(f"#{select_id}")).click()
    page.get_by_role("option", name=option, exact=True).click()


def test_page_fields_links_and_ctrl_c(cornell, browser):
    server = Server(cornell)
    page = browser
    try:
        page.goto(server.url)
        radiance, src = settled_view(page)
        assert page.locator("#stats0").inner_text().startswith("cornell: method importance, ")
        if UPDATE:
            Image.fromarray(radiance).save(BASELINE)
        baseline = np.asarray(Image.open(BASELINE).convert("RGB"))
        assert difference(radiance, baseline) < BASELINE_TOLERANCE

        choose(page, "field", "importance")
        importance, src = settled_view(page, src)
        assert difference(importance, radiance) > CHANGED

        choose(page, "camera", "isometric")
        outside, src = settled_view(page, src)
        assert difference(outside, importance) > CHANGED

        page.locator("#links").click()
        page.wait_for_function("document.querySelector('#message').innerText.includes('click')")
        box = page.locator("#view0").bounding_box()
        page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.wait_for_function(
            "document.querySelector('#message').innerText.includes('links ending')")
        message = page.locator("#message").inner_text()
        count = int(re.search(r"leaf \d+ \(\w+\), (\d+) links ending on it", message).group(1))
        assert count > 0, message
        with_links, src = settled_view(page, src)
        assert difference(with_links, outside) > 0
    finally:
        page.close()
        status, out, err = server.interrupt()
    assert (status, out, err) == (0, "", "hradviz serve: stopped\n")


def test_bad_folder_is_one_line_naming_the_file(tmp_path, capsys):
    (tmp_path / "stats.json").write_text("{}")
    assert main(["serve", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == (f"hradviz serve: error: {tmp_path / 'solution.vtp'}: missing "
                   f"(is {tmp_path} the output of 'hradviz solve'?)\n")


def test_three_folders_are_refused(tmp_path, capsys):
    assert main(["serve", *(str(tmp_path),) * 3]) == 2
    assert capsys.readouterr().err == "hradviz serve: error: one or two result folders, not 3\n"


def test_port_in_use_is_one_line(cornell, capsys):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["serve", str(cornell), "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert re.fullmatch(rf"hradviz serve: error: --port {port}: .*address already in use\n", err)


# --------------------------------------------------------------------------- the library

def _quads_and_links(ends):
    """A Result of the unit square z = 0 split into 4 quads (cell k: x >= k % 2 / 2, y >= k // 2
    / 2), with one link per row of ``ends`` ((m, 2, 3) receiver and source ends, m)."""
    import pyvista as pv

    from hradviz.results import Result

    grid = pv.Plane(center=(0.5, 0.5, 0), i_size=1, j_size=1, i_resolution=2, j_resolution=2)
    centres = np.asarray(grid.cell_centers().points)
    order = np.lexsort((centres[:, 0], centres[:, 1]))  # cell k as the docstring says
    mesh = pv.PolyData(np.asarray(grid.points), faces=np.asarray(grid.faces).reshape(-1, 5)[order])
    m = len(ends)
    lines = np.column_stack([np.full(m, 2), 2 * np.arange(m), 2 * np.arange(m) + 1])
    links = pv.PolyData(np.asarray(ends, float).reshape(-1, 3), lines=lines.ravel())
    links.cell_data["error"] = np.arange(1.0, m + 1)
    return Result(None, mesh, links)


@pytest.mark.parametrize("cell, expected", [(0, [0, 1, 3]), (1, [1, 2, 3]), (2, [1]), (3, [1])])
def test_element_links_ends_on_the_leaf(cell, expected):
    from hradviz.serve import element_links

    up = [0.5, 0.5, 1.0]  # a source above the square, on no leaf
    ends = [[[0.25, 0.25, 0], up],        # cell 0's own centroid
            [[0.5, 0.5, 0], up],          # the root's centroid: the corner of every quad
            [up, [0.75, 0.25, 0]],        # a source end on cell 1
            [[0.5, 0.1, 0], up],          # on the edge between cells 0 and 1
            [[0.25, 0.25, 1e-3], up]]     # above cell 0, off its plane by more than rounding
    assert element_links(_quads_and_links(ends), cell).tolist() == expected


def test_explorer_two_panes_share_the_camera(cornell):
    from hradviz.results import load_result
    from hradviz.plotting import cell_normals
    from hradviz.serve import build_app, element_links

    result = load_result(cornell)
    app = build_app([result, cornell])
    state = app.server.state
    first, second = (pane.plotter for pane in app.panes)
    assert second.camera is first.camera
    camera = next(s for s in result.sources if s.name == state.camera)
    np.testing.assert_allclose(first.camera.position, camera.eye, rtol=0, atol=1e-12)

    first.camera.Azimuth(20)  # as a drag in the page: kept by a redraw of another field
    moved = first.camera.position
    state.field, state.edges = "level", True
    app.redraw()
    np.testing.assert_allclose(first.camera.position, moved, rtol=0, atol=1e-12)
    assert all(len(pane.extra_actors) == 1 for pane in app.panes)  # the edges
    state.camera = "isometric"
    app.redraw(moved_camera=True)
    assert not np.allclose(first.camera.position, moved, rtol=0, atol=1e-3)

    state.links = True
    width, height = first.window_size
    app.on_moved()  # the press and release of a click, the camera unmoved
    app.on_click(1, {"position": {"x": width / 2, "y": height / 2}})
    picked = state.picked[0]
    assert state.picked == [picked, picked]  # the same solution: the same leaf in both
    assert 0 <= picked < result.mesh.n_cells
    # the outside view looks through the near walls (culled): the leaf hit faces the eye
    centre = np.asarray(result.mesh.cell_centers().points)[picked]
    assert (np.asarray(first.camera.position) - centre) @ cell_normals(result.mesh)[picked] > 0
    surface = result.surface_names[int(result.mesh.cell_data["surface"][picked])]
    links = len(element_links(result, picked))
    assert links > 0
    title = f"{cornell.name} (importance)"
    assert app.describe_pick() == "; ".join(
        [f"{title}: leaf {picked} ({surface}), {links} links ending on it"] * 2)
    assert all(len(pane.extra_actors) == 2 for pane in app.panes)  # edges and links
    first.camera.Azimuth(5)
    app.on_moved()  # a drag: its release is no click on a leaf
    app.on_click(0, {"position": {"x": 1, "y": 1}})
    assert state.picked == [picked, picked]


def test_every_camera_and_path_frame_is_a_choice_find_camera_reads(cornell):
    from hradviz.plotting import find_camera
    from hradviz.results import load_result
    from hradviz.serve import _camera_choices
    from solver.scene import Camera, CameraPath

    result = load_result(cornell)
    walk = CameraPath("walk", np.array([(0.1, 0.2, -0.5), (0.4, 0.3, -0.6)]),
                      np.array([(0.28, 0.27, 0.3)] * 2), np.array([0.0, 1.0, 0.0]), 40.0,
                      (32, 24), 3)
    result.sources.append(walk)
    # a view of the solve is a choice too, once (a path frame's view is the frame's)
    balcony = Camera("balcony", np.array([0.3, 0.3, -0.8]), np.array([0.28, 0.27, 0.3]),
                     np.array([0.0, 1.0, 0.0]), 40.0, (32, 24))
    result.views += [find_camera(result, "walk[1]"), balcony]
    choices = _camera_choices(result)
    assert choices == ["isometric", "camera", "walk[0]", "walk[1]", "walk[2]", "balcony"]
    assert find_camera(result, "balcony") is balcony
    assert find_camera(result, "isometric") is None
    eyes = [find_camera(result, name).eye for name in choices[2:]]
    np.testing.assert_allclose([eyes[0], eyes[2]], walk.eyes, rtol=0, atol=1e-12)  # keyframes
