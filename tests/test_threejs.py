"""The normal maps, loaded into three.js with the README's settings, shade the right way.

Runs the page in examples/threejs in headless Chromium (SwiftShader WebGL). Needs Debian's
chromium and `npm install` in examples/threejs; .ci/run installs both, elsewhere the test is
skipped with the reason.
"""

import functools
import http.server
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

from dropsim.io.export import encode_normal_png
from dropsim.base.files import read_png
from dropsim.maps.painter import Painter
from dropsim.params import MapParams, Material
from dropsim.scene import Scene
from conftest import LIT_XZ, baked

PAGE = Path(__file__).parent.parent / "examples" / "threejs"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
THREE = PAGE / "node_modules" / "three" / "build" / "three.module.js"

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    CHROMIUM is None or not THREE.exists(),
    reason="needs Debian's chromium (apt-get install chromium) and `npm install` in "
           "examples/threejs; .ci/run installs both")]

UV = [(x, y) for x in (0.25, 0.5, 0.75) for y in (0.25, 0.5, 0.75)]
SIZE = 512


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    root = tmp_path_factory.mktemp("page")
    (root / "index.html").symlink_to(PAGE / "index.html")
    (root / "node_modules").symlink_to(PAGE / "node_modules")
    _, atlas = baked("plane", 256, size=0.1, n=8)
    sc = Scene(capacity=64)
    b = sc.add_body(atlas, material=Material(contact_angle=60.0))
    sc.add_droplets(b, UV, 4e-5)
    fm = Painter.for_body(sc, b, MapParams(bridge=False)).paint()
    encode_normal_png(root / "normal.png", fm, MapParams())
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield root, server.server_address[1]
    server.shutdown()


def _shot(root, port, light):
    out = root / f"shot-{light}.png"
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--use-gl=angle",
                    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                    "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", "--no-first-run", f"--user-data-dir={root / 'profile'}",
                    "--hide-scrollbars", f"--window-size={SIZE},{SIZE}",
                    "--virtual-time-budget=20000", f"--screenshot={out}",
                    f"http://127.0.0.1:{port}/index.html?normal=normal.png&light={light}"],
                   capture_output=True, timeout=120, check=True)
    img, _ = read_png(out, flip=False)
    return img[..., :3].astype(float).mean(axis=-1)


def _sides(img, du, dv):
    """Mean brightness at +/- an offset from every droplet centre (screen: x = u, y = 1 - v)."""
    plus, minus = [], []
    for u, v in UV:
        x, y = u * SIZE, (1 - v) * SIZE
        plus.append(img[int(y - dv), int(x + du)])
        minus.append(img[int(y + dv), int(x - du)])
    return np.array(plus), np.array(minus)


def test_threejs_shades_the_normal_map_the_right_way(served):
    root, port = served
    r = 9  # pixels from a droplet's centre, inside its footprint (radius ~ 18 px)
    lit_x = _shot(root, port, "x")
    plus, minus = _sides(lit_x, r, 0)
    assert (plus > minus + 30).all(), (plus, minus)      # light from +u: the +u flank is lit
    lit_y = _shot(root, port, "y")
    plus, minus = _sides(lit_y, 0, r)
    assert (plus > minus + 30).all(), (plus, minus)      # light from +v: the +v flank is lit
    # away from the droplets the plane is flat: the same shade everywhere
    flat = lit_x[[20, 20, 490, 490], [20, 490, 20, 490]]
    assert np.ptp(flat) < 3 and lit_x.std() > 5


def test_player_plays_a_run_with_its_mesh_and_lights_the_drops_right(lit_run, tmp_path):
    """player.html loads the run's glTF (with tangents) and its map sequences; seen from the
    top, each droplet is lit on the side the light comes from (flipY, tangents, green)."""
    root = tmp_path / "site"
    root.mkdir()
    (root / "player.html").symlink_to(PAGE / "player.html")
    (root / "node_modules").symlink_to(PAGE / "node_modules")
    (root / "run").symlink_to(lit_run)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    S, r = 256, 6
    try:
        shots = {}
        for light in ("x", "-x", "z", "-z"):
            out = root / f"shot{light}.png"
            subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--use-gl=angle",
                            "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                            "--disable-background-networking", "--disable-component-update",
                            "--disable-sync", "--no-first-run",
                            f"--user-data-dir={root / 'profile'}", "--hide-scrollbars",
                            f"--window-size={S},{S}", "--virtual-time-budget=20000",
                            f"--screenshot={out}",
                            f"http://127.0.0.1:{server.server_address[1]}/player.html?run=run"
                            f"&frame=3&view=top&light={light}&size={S}"],
                           capture_output=True, timeout=120, check=True)
            img, _ = read_png(out, flip=False)
            shots[light] = img[..., :3].astype(float).mean(axis=-1)
    finally:
        server.shutdown()
    for x, z in LIT_XZ:
        u, v = x / 0.1 + 0.5, 0.5 - z / 0.1
        c, j = int(u * S), int((1 - v) * S)
        east = shots["x"][j, c + r] - shots["x"][j, c - r]
        west = shots["-x"][j, c + r] - shots["-x"][j, c - r]
        assert east > 25 and west < -25, (x, z, east, west)
        # light from +z is light from -v: the lower flank on screen
        south = shots["z"][j + r, c] - shots["z"][j - r, c]
        north = shots["-z"][j + r, c] - shots["-z"][j - r, c]
        assert south > 25 and north < -25, (x, z, south, north)


VALIDATOR = PAGE / "node_modules" / "gltf-validator"


@pytest.mark.parametrize("name", ["bunny", "cube", "sphere", "plane-two-islands"])
def test_written_glb_passes_the_khronos_gltf_validator(tmp_path, name):
    """No errors and no warnings from the Khronos glTF validator (npm gltf-validator, installed
    by `npm install` in examples/threejs)."""
    import json

    if shutil.which("node") is None or not VALIDATOR.exists():
        pytest.skip("needs node and `npm install` in examples/threejs (gltf-validator)")
    from dropsim.io.meshfile import export_mesh

    _, atlas = baked(name, 64)
    glb = export_mesh(atlas, tmp_path)[1]
    r = subprocess.run(["node", str(PAGE / "validate_gltf.mjs"), str(glb)], capture_output=True,
                       text=True, timeout=120)
    rep = json.loads(r.stdout.strip().splitlines()[-1])
    assert r.returncode == 0 and rep["errors"] == 0 and rep["warnings"] == 0, rep
