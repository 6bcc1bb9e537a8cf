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

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).is_file(),
                                reason=f"no chromium at {CHROMIUM}: apt-get install chromium "
                                       "(.ci/run installs it)")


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
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=CHROMIUM, args=CHROMIUM_FLAGS,
            viewport=VIEWPORT)
        try:
            yield context.new_page()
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
        page.wait_for_function("document.querySelector('#message').innerText.includes('links ending')")
        message = page.locator("#message").inner_text()
        count = int(re.search(r"links ending on it: (\d+) in ", message).group(1))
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
