"""`dropsim view` in a real browser: Playwright for Python driving Debian's chromium (WebGL
through SwiftShader). The page loads, frames arrive (waited on by the page's frame counter),
a screenshot shows the model with its droplets, a click puts a droplet where clicked, the
tilt control turns the direction the droplets run, bad input is refused while the stream
goes on, and two pages get frames at once.

.ci/run installs chromium; Playwright comes with the test extra. Elsewhere the tests are
skipped with the reason.
"""

import io
import shutil

import numpy as np
import pytest

from dropsim.viewer.session import LiveSim
from test_viewer import Served, downhill, plane_spec

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
try:
    from playwright.sync_api import sync_playwright
except ImportError:                                 # pragma: no cover
    sync_playwright = None

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    CHROMIUM is None or sync_playwright is None,
    reason="needs Debian's chromium (apt-get install chromium; .ci/run installs it) and "
           "playwright (in the test extra)")]

ARGS = ["--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--no-sandbox", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
VIEW = {"width": 720, "height": 480}            # the 3D view is 720 - 300 (panel) wide


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture
def served():
    s = Served(LiveSim(plane_spec(), resolution=128), paused=True)
    yield s
    s.close()


def open_page(browser, url):
    page = browser.new_page(viewport=VIEW)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url, timeout=120000)        # (SwiftShader compiles the shaders on a busy CPU)
    page.wait_for_function("() => window.dropsim && window.dropsim.ready && "
                           "window.dropsim.frames > 0 && window.dropsim.drawn === window.dropsim.frames",
                           timeout=90000)
    return page, errors


def frames(page):
    return page.evaluate("() => window.dropsim.frames")


def wait_frames(page, n, timeout=90000):
    start = frames(page)
    page.wait_for_function(f"() => window.dropsim.frames >= {start + n} && "
                           f"window.dropsim.drawn >= {start + n}", timeout=timeout)


def call(served, fn, *args):
    """Run fn(*args) on the simulation's thread (it owns the scene)."""
    return served.viewer.thread.call(fn, *args).result(30)


def drops(page, uvs):
    """Droplets through the page's own messages (what its click handler sends)."""
    for uv in uvs:
        page.evaluate(f"() => window.dropsim.send({{type: 'drop', body: 0, uv: {uv}}})")
    page.wait_for_function(f"() => window.dropsim.lastFrame.stats.counts.surface === "
                           f"{len(uvs)}", timeout=60000)


def test_the_page_shows_the_model_with_droplets_a_click_puts_one_there(browser, served):
    page, errors = open_page(browser, served.url)
    drops(page, ([0.3, 0.3], [0.7, 0.35], [0.5, 0.7]))
    # a click on the middle of the plate, seen from the page's camera
    centre = page.evaluate("() => window.dropsim.project([0, 0, 0])")
    page.mouse.click(centre[0] + 20, centre[1] + 10)
    page.wait_for_function("() => window.dropsim.lastFrame.stats.counts.surface === 4",
                           timeout=60000)
    pick = page.evaluate("() => window.dropsim.lastPick")
    assert pick is not None and pick["body"] == 0
    d = call(served, served.viewer.sim.scene.droplets)
    k = int(np.argmin(np.linalg.norm(d["uv"] - np.array(pick["uv"]), axis=1)))
    assert np.linalg.norm(d["uv"][k] - pick["uv"]) < 1e-6           # at the uv sent
    # ... which is where the click was: its world point projects back onto the click
    xy = page.evaluate(f"() => window.dropsim.project({d['world'][k].tolist()})")
    assert abs(xy[0] - (centre[0] + 20)) < 3 and abs(xy[1] - (centre[1] + 10)) < 3
    # the following frames have it at that uv (a level plate: it stays)
    page.click("#step")
    page.wait_for_function("() => window.dropsim.lastFrame.stats.frame >= 1", timeout=60000)
    d = call(served, served.viewer.sim.scene.droplets)
    assert np.linalg.norm(d["uv"] - np.array(pick["uv"]), axis=1).min() < 1e-3
    # the screenshot: the plate (lit, not the background) with the drops' coverage drawn
    from PIL import Image

    page.evaluate("() => { document.getElementById('tex-name').value = 'coverage'; "
                  "document.getElementById('tex-name').dispatchEvent(new Event('change')); }")
    page.wait_for_timeout(1500)
    shot = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB")).astype(int)
    view = shot[:, :VIEW["width"] - 300]
    bg = view[5, 5]
    model = np.abs(view - bg).sum(-1) > 40
    assert model.mean() > 0.05                                       # the model is drawn
    flat = page.evaluate("() => { const c = document.getElementById('tex-flat'); const d = "
                         "c.getContext('2d').getImageData(0, 0, 256, 256).data; let n = 0; "
                         "for (let i = 0; i < d.length; i += 4) n += d[i] > 128; return n; }")
    assert flat > 20                               # the coverage map shows the 4 droplets
    assert not errors, errors
    page.close()


def test_the_tilt_control_turns_the_way_droplets_run(browser, served):
    page, errors = open_page(browser, served.url)
    drops(page, ([0.4, 0.4], [0.6, 0.5], [0.5, 0.6]))
    directions = []
    for tilt in (25, -25):
        # the slider, as a user moves it: its value, then its change event
        page.evaluate(f"() => {{ const s = document.getElementById('ctl-tilt-1'); "
                      f"s.value = {tilt}; s.dispatchEvent(new Event('change')); }}")
        page.wait_for_function(f"() => window.dropsim.hello.controls.tilt[1] === {tilt}",
                               timeout=30000)
        for _ in range(3):                            # three frames, one "step" click each
            f = page.evaluate("() => window.dropsim.lastFrame.stats.frame")
            page.click("#step")
            page.wait_for_function(f"() => window.dropsim.lastFrame.stats.frame > {f}",
                                   timeout=30000)
        sim = served.viewer.sim
        d = call(served, sim.scene.droplets)
        v = d["world_velocity"][d["phase"] == 1].mean(0)
        down = call(served, downhill, sim)
        assert v @ down / np.linalg.norm(v) > 0.9, (tilt, v, down)
        h = v[[0, 2]]
        directions.append(h / np.linalg.norm(h))
    assert directions[0] @ directions[1] < -0.95            # opposite ways, seen from above
    assert not errors, errors
    page.close()


def test_bad_requests_are_refused_and_two_pages_stream_at_once(browser, served):
    import urllib.request

    page, errors = open_page(browser, served.url)
    other, errors2 = open_page(browser, served.url)
    page.click("#pause")                                             # resume
    for bad in ("'not json'", "JSON.stringify({type: 'set', key: 'tilt', value: [0, 1e6]})",
                "JSON.stringify({type: 'drop', body: 0, uv: [5, 5]})"):
        n = page.evaluate("() => window.dropsim.errors.length")
        page.evaluate(f"() => window.dropsim.send({bad})")
        page.wait_for_function(f"() => window.dropsim.errors.length > {n}", timeout=30000)
    msgs = page.evaluate("() => window.dropsim.errors")
    assert "not JSON" in msgs[0] and "tilt" in msgs[1] and "uv" in msgs[2]
    assert page.evaluate("() => document.getElementById('messages').textContent").count("tilt")
    wait_frames(page, 2)                                             # the stream goes on
    wait_frames(other, 2)                                            # ... to both pages
    assert other.evaluate("() => window.dropsim.errors.length") == 0   # errors: to one only
    for path in ("/static/../server.py", "/static/%2e%2e/session.py", "/static/vendor/../../x"):
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(served.url.rstrip("/") + path, timeout=10)
        assert e.value.code == 404
    wait_frames(page, 1)
    assert not errors and not errors2, errors + errors2
    page.close()
    other.close()


def test_a_baked_texture_on_the_model_and_the_save_buttons_download(browser, tmp_path):
    from PIL import Image

    from dropsim.io.scenefile import load_scene

    s = Served(LiveSim(plane_spec(), resolution=128, out_dir=tmp_path / "saves"), paused=True)
    try:
        ctx = browser.new_context(viewport=VIEW, accept_downloads=True)
        page = ctx.new_page()
        page.goto(s.url, timeout=120000)
        page.wait_for_function("() => window.dropsim.ready && window.dropsim.frames > 0",
                               timeout=90000)
        view = lambda: np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"))[
            :, :VIEW["width"] - 300].astype(int)
        before = view()
        page.select_option("#tex-name", "position")          # the plate's x, z as colours
        page.check("#tex-on-model")
        page.wait_for_timeout(1500)
        after = view()
        changed = np.abs(after - before).sum(-1) > 60
        assert changed.mean() > 0.05                          # the model now shows it
        red = after[changed][:, 0]
        assert red.max() - red.min() > 60                     # x varies across the plate
        with page.expect_download(timeout=30000) as dl:
            page.click("#save-scene")
        got = tmp_path / dl.value.suggested_filename
        dl.value.save_as(got)
        assert load_scene(got).bodies[0].name == "plate"
        with page.expect_download(timeout=30000) as dl:
            page.click("#save-maps")
        assert dl.value.suggested_filename.endswith("-maps.zip")
        ctx.close()
    finally:
        s.close()
