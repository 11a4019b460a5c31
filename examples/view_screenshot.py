"""The README's screenshot of `dropsim view`: the bunny in the rain, seen by Debian's chromium
through Playwright (the browser tests' setup). Run from the repository root:

    python examples/view_screenshot.py docs/view.jpg
"""

import asyncio
import shutil
import sys
import threading

from playwright.sync_api import sync_playwright

from dropsim.io.builtins import builtin_scene
from dropsim.viewer.server import Viewer
from dropsim.viewer.session import LiveSim

ARGS = ["--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--no-sandbox", "--disable-background-networking", "--no-first-run"]


def main(out="docs/view.jpg", seconds=20.0):
    sim = LiveSim(builtin_scene("bunny")[0], resolution=512)
    sim.set("rain", 60.0)
    loop = asyncio.new_event_loop()
    viewer = Viewer(sim)
    url = loop.run_until_complete(viewer.start())
    threading.Thread(target=loop.run_forever, daemon=True).start()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=shutil.which("chromium"), args=ARGS)
        page = b.new_page(viewport={"width": 1280, "height": 760})
        page.goto(url)
        page.wait_for_function("() => window.dropsim.ready && window.dropsim.frames > 2",
                               timeout=120000)
        page.evaluate("() => { const s = document.getElementById('tex-name'); "
                      "s.value = 'height'; s.dispatchEvent(new Event('change')); }")
        page.wait_for_timeout(seconds * 1000)
        page.screenshot(path=out, type="jpeg", quality=88)
        b.close()
    asyncio.run_coroutine_threadsafe(viewer.stop(), loop).result(10)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
