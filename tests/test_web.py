"""The browser package (web/): `dropsim export-web`'s body file, the parameters the page takes,
and the page's engine in headless chromium on SwiftShader's WebGPU against the Python engines.

The page runs the same WGSL files as `--device wgpu` (surface.wgsl, then surface_events.wgsl
for the pool's events on the GPU). Its droplets are compared with the Python WebGPU engine's
(lavapipe) on the same scene: the two are different drivers compiling the same program (their
sqrt, sin, cos and fused multiply-adds round differently in the last bits), so the droplets
that stay on the surface are compared within 1e-5 m after 30 frame steps, and 98 % of them on
the same face. .ci/run installs chromium; elsewhere the browser tests are skipped with the
reason.
"""

from __future__ import annotations

import functools
import http.server
import json
import shutil
import subprocess
import tarfile
import threading
from pathlib import Path

import numpy as np
import pytest

from conftest import InThread, wait_for_url

from dropsim.base.files import glb_unpack
from dropsim.viewer.server import STATIC

ROOT = Path(__file__).parent.parent
WGSL = ROOT / "src" / "dropsim" / "webgpu" / "wgsl"
JS = ROOT / "src" / "dropsim" / "webgpu" / "js"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
try:
    from playwright.sync_api import sync_playwright
except ImportError:                                 # pragma: no cover
    sync_playwright = None
#: WebGPU in headless chromium on the CPU (../shared/NOTES.md)
#: (--use-angle=swiftshader: WebGL and the compositor on SwiftShader too; without it,
#: presenting a WebGPU canvas (three.js's WebGPURenderer) destroys the device)
ARGS = ["--enable-unsafe-webgpu", "--enable-features=Vulkan", "--use-vulkan=swiftshader",
        "--use-webgpu-adapter=swiftshader", "--use-gl=angle", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--no-sandbox",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run"]
browser_only = pytest.mark.skipif(
    CHROMIUM is None or sync_playwright is None,
    reason="needs Debian's chromium (apt-get install chromium; .ci/run installs it) and "
           "playwright (in the test extra)")


def _body(name="plane", resolution=64):
    from dropsim.geometry import shapes
    from dropsim.geometry.atlas import bake_cached

    return bake_cached(shapes.builtin(name), resolution)[0]


# ------------------------------------------------------------------ the file, the parameters

def test_the_web_body_is_a_gltf_mesh_with_the_tables_the_wgsl_surface_step_reads(tmp_path):
    import trimesh

    from dropsim.io.web import map_tables, write_web_body
    from dropsim.physics.model import build_model
    from dropsim.webgpu.bvh import flat_bvh
    from dropsim.webgpu.deform import deform_tables
    from dropsim.webgpu.surface import tables

    atlas = _body("bunny", 64)
    path = write_web_body(atlas, tmp_path)
    assert path.name == "bunny.web.glb"
    gltf, blob = glb_unpack(path.read_bytes())
    eng = gltf["extras"]["dropsim"]["engine"]
    assert eng["format"] == "dropsim-web-body" and eng["version"] == 1
    assert eng["triangles"] == len(atlas.faces) and eng["islands"] == atlas.n_islands > 1
    want = tables(build_model([atlas], device="cpu")[0])
    want["bvh_nodes"], want["bvh_tris"] = flat_bvh(atlas.vertices, atlas.faces)
    want.update(map_tables(atlas))
    want.update({f"deform_{k}": v for k, v in deform_tables(atlas).items()})
    # (each of the file's vertices is its atlas vertex, at its place)
    pos = np.asarray(trimesh.load(path, force="mesh", process=False).vertices)
    for key, t in eng["tables"].items():
        if key == "deform_vertex":
            v = gltf["bufferViews"][t["bufferView"]]
            dv = np.frombuffer(blob[v["byteOffset"]:v["byteOffset"] + v["byteLength"]], "<i4")
            np.testing.assert_allclose(pos, atlas.vertices[dv], atol=1e-6)
            assert set(dv) == set(range(len(atlas.vertices)))
            continue
        v = gltf["bufferViews"][t["bufferView"]]
        got = np.frombuffer(blob[v["byteOffset"]:v["byteOffset"] + v["byteLength"]], "<f4")
        np.testing.assert_array_equal(got.view("<i4"), want[key].reshape(-1).view(np.int32))
        assert (t["rows"], t["words"]) == want[key].shape
    assert set(eng["tables"]) == {"corners", "faces", "hes", "bvh_nodes", "bvh_tris",
                                  "map_texel", "map_face", "map_he", "map_gutter", "map_G",
                                  "deform_fixed", "deform_csr", "deform_hinge",
                                  "deform_vertex"}
    assert eng["vertices"] == len(atlas.vertices) and eng["crease_angle"] == 60.0
    mesh = trimesh.load(path, force="mesh")               # any glTF loader reads the mesh
    assert len(mesh.faces) == len(atlas.faces)
    np.testing.assert_allclose(mesh.area, eng["area"], rtol=1e-5)


def test_export_web_and_bake_web_write_the_body_and_refuse_what_is_not_a_bake(tmp_path):
    from typer.testing import CliRunner

    from dropsim.cli.main import app

    r = CliRunner().invoke(app, ["bake", "builtin:cube", "-r", "32", "-o", str(tmp_path / "b"),
                                 "--web"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "b" / "cube.web.glb").stat().st_size > 1000
    r = CliRunner().invoke(app, ["export-web", str(tmp_path / "b"), "-o", str(tmp_path / "w")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "w" / "cube.web.glb").read_bytes() == \
        (tmp_path / "b" / "cube.web.glb").read_bytes()
    (tmp_path / "empty").mkdir()
    for bad in (tmp_path / "nothing", tmp_path / "empty"):
        r = CliRunner().invoke(app, ["export-web", str(bad)])
        assert r.exit_code == 2 and "error:" in r.output and "Traceback" not in r.output
        assert "bake folder" in r.output


def test_the_packages_parameters_are_the_scene_files():
    """webgpu/js/params.js is generated from dropsim.params (python -m dropsim.io.web): every
    key of the scene file's water, material, surface, environment and rain tables, with its
    default and range."""
    import dataclasses

    from dropsim.emitters import Rain
    from dropsim.io.web import params_module, params_schema
    from dropsim.params import Environment, Material, SurfaceParams, Water

    assert (JS / "params.js").read_text() == params_module(), \
        "params.js is stale: python -m dropsim.io.web > src/dropsim/webgpu/js/params.js"
    s = params_schema()
    for table, cls in (("water", Water), ("material", Material), ("surface", SurfaceParams),
                       ("environment", Environment), ("rain", Rain)):
        names = {f["name"] for f in s[table]["fields"]}
        assert names == {f.name for f in dataclasses.fields(cls) if f.init}
    ca = next(f for f in s["material"]["fields"] if f["name"] == "contact_angle")
    assert (ca["default"], ca["lo"], ca["hi"], ca["unit"]) == (90.0, 1.0, 170.0, "deg")


def test_the_surface_events_program_applies_events_as_the_python_host_does():
    """surface_events.wgsl (the page's pool on the GPU) against the host's bookkeeping of
    webgpu/stages.py: detached to the air with this step's evaporation counted, evaporated
    away and film freed with their mass in the ledger and their slots on the free stack, the
    others' evaporation added."""
    from dropsim.webgpu.engine import engine, line_groups

    e = engine()
    rng = np.random.default_rng(7)
    n = 1000
    slots = np.zeros((n, 24), np.float32)
    si = slots.view(np.int32)
    si[:, 0] = rng.choice([0, 1, 2], n, p=[0.1, 0.8, 0.1])
    slots[:, 15] = rng.uniform(1e-7, 1e-5, n)
    slots[:, 21] = np.where(si[:, 0] == 1, rng.uniform(0, 1e-9, n), 0)
    si[:, 22] = np.arange(n)
    outs = np.zeros((n, 8), np.float32)
    outs[:, 0] = np.where(si[:, 0] == 1, rng.choice([0, 1, 2, 3], n), 0)
    ledger = rng.uniform(0, 1e-6, (n, 8)).astype(np.float32)
    free = np.zeros(n, np.uint32)
    counters = np.zeros(8, np.uint32)
    counters[0] = 3                                       # three slots already on the stack
    free[:3] = [n + 1, n + 2, n + 3]
    bs, bo, bl = e.buffer(slots), e.buffer(outs), e.buffer(ledger)
    bf, bc = e.buffer(free), e.buffer(counters)
    e.run("surface_events", line_groups(n), e.uniform(n, 0, 0, 0), bs, bo, bl, bf, bc)
    got_s = e.read(bs, np.float32, (n, 24))
    got_l = e.read(bl, np.float32, (n, 8))
    got_f, got_c = e.read(bf, np.uint32, (n,)), e.read(bc, np.uint32, (8,))
    ev = outs[:, 0]
    want_l = ledger.copy()
    want_l[ev == 0, 0] += slots[ev == 0, 21]
    want_l[ev == 1, 0] += slots[ev == 1, 21]
    want_l[ev == 1, 2] += 1
    want_l[ev == 2, 0] += slots[ev == 2, 15]
    want_l[ev == 3, 1] += slots[ev == 3, 15]
    np.testing.assert_array_equal(got_l, want_l)
    gi = got_s.view(np.int32)
    np.testing.assert_array_equal(gi[ev == 1, 0], 2)
    gone = (ev == 2) | (ev == 3)
    assert gone.sum() > 50
    np.testing.assert_array_equal(gi[gone, 0], 0)
    np.testing.assert_array_equal(gi[gone, 22], -1)
    np.testing.assert_array_equal(got_s[gone, 15], 0)
    assert got_c[0] == 3 + gone.sum() and (got_c[1:] == 0).all()
    np.testing.assert_array_equal(got_f[:3], [n + 1, n + 2, n + 3])
    np.testing.assert_array_equal(np.sort(got_f[3:got_c[0]]), np.flatnonzero(gone))
    keep = ev == 0
    np.testing.assert_array_equal(got_s[keep], slots[keep])


def test_the_package_packs_with_the_wgsl_programs_as_they_are(tmp_path):
    npm = shutil.which("npm")
    if npm is None:
        pytest.skip("needs npm (.ci/run has it)")
    r = subprocess.run([npm, "pack", "--pack-destination", str(tmp_path), "--loglevel=error"],
                       cwd=ROOT / "web", capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    (tgz,) = tmp_path.glob("dropsim-web-*.tgz")
    with tarfile.open(tgz) as t:
        names = set(t.getnames())
        for folder, sub in ((WGSL, "wgsl"), (JS, "src")):
            for f in folder.iterdir():
                m = t.extractfile(f"package/{sub}/{f.name}")
                assert m is not None and m.read() == f.read_bytes(), f.name
        assert {"package/src/dropsim.js", "package/src/dropsim.d.ts", "package/src/params.js",
                "package/package.json"} <= names
        pkg = json.loads(t.extractfile("package/package.json").read())
    assert pkg["types"] == "./src/dropsim.d.ts" and pkg["type"] == "module"


@pytest.mark.skipif(shutil.which("node") is None, reason="needs node (.ci/run has it for npm)")
def test_every_script_of_the_package_and_the_pages_parses():
    """A syntax error in the engine or a page's script fails here in a second, not as a page
    that never says it is ready."""
    files = sorted(JS.glob("*.js")) + sorted(STATIC.glob("*.js")) + \
        sorted((ROOT / "examples" / "web").glob("*.js"))
    assert len(files) >= 4
    for f in files:
        r = subprocess.run(["node", "--check", str(f)], capture_output=True, text=True)
        assert r.returncode == 0, f"{f.name}: {r.stderr[-500:]}"


# ------------------------------------------------------------------ the page

class _Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,
                      ".js": "text/javascript", ".wgsl": "text/plain",
                      ".glb": "model/gltf-binary"}

    def __init__(self, *a, mounts=None, **kw):
        self.mounts = mounts
        super().__init__(*a, **kw)

    def translate_path(self, path):
        path = path.split("?")[0].split("#")[0]
        for prefix, folder in self.mounts.items():
            if path.startswith(prefix):
                p = (folder / path[len(prefix):]).resolve()
                if folder.resolve() in p.parents:
                    return str(p)
        return str(ROOT / "nonexistent")

    def log_message(self, *a):
        pass


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The package, the WGSL programs, the test page and the bodies on a local server."""
    bodies = tmp_path_factory.mktemp("bodies")
    mounts = {"/js/": JS, "/wgsl/": WGSL, "/test/": ROOT / "tests" / "web", "/body/": bodies,
              "/three/": STATIC / "vendor" / "three",            # (the installed package's)
              # examples/web/ as `python -m http.server` at the root serves it
              "/src/dropsim/viewer/static/vendor/": STATIC / "vendor", "/src/": ROOT / "src",
              "/examples/": ROOT / "examples"}
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                          functools.partial(_Handler, mounts=mounts))
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}", bodies
    srv.shutdown()


@pytest.fixture(scope="module")
def page(site):
    if CHROMIUM is None or sync_playwright is None:
        pytest.skip("needs Debian's chromium and playwright")
    url, _ = site
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        pg = b.new_page()
        errors = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto(f"{url}/test/engine.html", timeout=120000)
        pg.wait_for_function("() => window.ready", timeout=60000)
        pg.errors = errors
        yield pg
        b.close()


def _scene(atlas, rotate, material, surface=None, device="wgpu", capacity=4096):
    from dropsim.geometry.transforms import rigid
    from dropsim.params import Material, SurfaceParams
    from dropsim.scene import Scene

    sp = SurfaceParams(**{"coalescence": False, **(surface or {})})
    sc = Scene(capacity=capacity, seed=1, params=sp, device=device)
    b = sc.add_body(atlas, transform=rigid((0.0, 0.0, 0.0), rotate),
                    material=Material(**material))
    return sc, b


def _droplets(atlas, n, seed, lo=2e-7, hi=4e-5):
    rng = np.random.default_rng(seed)
    F = len(atlas.faces)
    faces = rng.integers(0, F, n)
    w = rng.dirichlet([2.0, 2.0, 2.0], n)
    uv = np.einsum("nk,nkd->nd", w, atlas.uvs[atlas.face_uvs[faces]])
    return faces, uv, rng.uniform(lo, hi, n)


def _run_page(page, body_url, opts, faces, uv, mass, steps, with_faces=True):
    drops = [{"uv": [float(a), float(b)], "mass": float(m),
              **({"face": int(f)} if with_faces else {})}
             for f, (a, b), m in zip(faces, uv, mass)]
    return page.evaluate("""async ([url, opts, drops, steps]) => {
        const body = await D.loadBody(url);
        const sim = await D.createSimulation(body, {...opts});
        sim.addDroplets(drops);
        sim.flush();
        const start = await sim.readDroplets();
        for (let k = 0; k < steps; k++) sim.step();
        return {start, end: await sim.readDroplets(), budget: await sim.massBudget()};
    }""", [body_url, opts, drops, steps])


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("case", ["tilted plate", "bunny, one step", "bunny, five steps"])
def test_the_pages_engine_is_the_python_webgpu_engine(page, site, case):
    """The same droplets stepped in the page and by Scene(device="wgpu"): after one step every
    droplet within 1e-6 m of the other engine's (float32 round-off of one program on two
    drivers); after 30 frames on a tilted plate and 5 on the bunny (pinning off: fast drops
    crossing many edges a step, where a last-bit difference can send a drop across an edge
    one step earlier), 98 % of the droplets within 1e-5 m and on the same face; the same ones
    leave the surface, and both mass budgets are exact (float32). Over longer runs on a
    curved body the two are compared as statistics (the seam test below)."""
    from dropsim.io.web import write_web_body
    from dropsim.physics.pool import SURFACE

    url, bodies = site
    if case == "tilted plate":
        atlas, rotate, steps = _body("plane", 64), (30.0, 0.0, 12.0), 30
        material = {"pinning": 0.3, "mu_kinetic": 0.05, "contact_angle": 75.0}
        surface = {}
    else:
        atlas, rotate = _body("bunny", 64), (0.0, 0.0, 0.0)
        steps = 1 if case == "bunny, one step" else 5
        material = {"pinning": 0.0}
        surface = {"evaporation": 2e-6}
    name = write_web_body(atlas, bodies, case.replace(" ", "-").replace(",", "")).name
    faces, uv, mass = _droplets(atlas, 400, 3)
    sc, b = _scene(atlas, rotate, material, surface)
    sc.add_droplets_on_faces(b, faces, uv, mass)
    opts = {"rotate": list(rotate), "material": material,
            "surface": {"coalescence": False, **surface}, "capacity": 1024}
    r = _run_page(page, f"/body/{name}", opts, faces, uv, mass, steps)
    start = np.array(r["start"]["position"])
    np.testing.assert_allclose(start, sc.pool.position.numpy()[:400], atol=1e-6)
    for _ in range(steps):
        sc.step(1 / 60)
    pool = sc.pool
    ph_py = pool.phase.numpy()[:400]
    end = r["end"]
    ph_web = np.array(end["phase"])
    on_py, on_web = ph_py == SURFACE, ph_web == SURFACE
    assert (on_py == on_web).mean() >= 0.98, ((on_py != on_web).sum())
    both = on_py & on_web
    assert both.sum() > 100
    moved = np.linalg.norm(np.array(end["position"]) - start, axis=1)
    assert (moved[both] > 1e-4).sum() > 50                  # they slid
    same_face = np.array(end["face"])[both] == pool.face.numpy()[:400][both]
    d = np.linalg.norm(np.array(end["position"])[both] - pool.position.numpy()[:400][both],
                       axis=1)
    if steps == 1:
        assert same_face.all() and d.max() <= 1e-6, np.sort(d)[-5:]
    else:
        assert same_face.mean() >= 0.98
        assert np.quantile(d, 0.98) <= 1e-5, np.sort(d)[-10:]
    bud = r["budget"]
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"], bud
    assert abs(bud["added"] - mass.sum()) <= 1e-12 * mass.sum()
    mb = sc.mass_budget()
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * mb["added"]
    if surface.get("evaporation"):
        assert bud["evaporated"] > 0
        np.testing.assert_allclose(bud["evaporated"], mb["evaporated"], rtol=1e-3)
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_drops_cross_the_bunnys_seams_in_the_page_without_a_jump(page, site):
    """60 frames of unpinned drops on the bunny's 16-island atlas in the page, read every
    frame: many drops change island (cross a seam), and no drop moves farther in 3D in one
    frame than its speed allows (a drop that crossed a seam badly would jump across the
    atlas's gap in object space). The Python WebGPU engine on the same drops makes about as
    many crossings (within 25 %: trajectories part after a few steps, the statistics do not)."""
    from dropsim.io.web import write_web_body
    from dropsim.physics.pool import SURFACE

    url, bodies = site
    atlas = _body("bunny", 64)
    name = write_web_body(atlas, bodies, "bunny-seams").name
    faces, uv, mass = _droplets(atlas, 300, 5, 1e-6, 4e-5)
    drops = [{"uv": [float(a), float(b)], "mass": float(m), "face": int(f)}
             for f, (a, b), m in zip(faces, uv, mass)]
    r = page.evaluate("""async ([url, drops]) => {
        const sim = await D.createSimulation(await D.loadBody(url),
            {material: {pinning: 0}, surface: {coalescence: false}});
        sim.addDroplets(drops);
        sim.flush();
        const frames = [];
        for (let k = 0; k <= 60; k++) {
            const d = await sim.readDroplets();
            frames.push({face: d.face, phase: d.phase, position: d.position,
                         speed: d.velocity.map((v) => Math.hypot(...v))});
            sim.step();
        }
        return {frames, budget: await sim.massBudget()};
    }""", [f"/body/{name}", drops])
    isl = atlas.face_island
    crossings, worst = 0, 0.0
    for a, b in zip(r["frames"], r["frames"][1:]):
        on = (np.array(a["phase"]) == SURFACE) & (np.array(b["phase"]) == SURFACE)
        fa, fb = np.array(a["face"])[on], np.array(b["face"])[on]
        crossed = isl[fa] != isl[fb]
        crossings += int(crossed.sum())
        step = np.linalg.norm(np.array(b["position"])[on] - np.array(a["position"])[on], axis=1)
        vmax = np.maximum(np.array(a["speed"])[on], np.array(b["speed"])[on])
        # at most the faster of the two speeds over the frame, plus 1 mm for the curve
        worst = max(worst, float((step - vmax / 60 - 1e-3).max(initial=-1.0)))
    assert crossings > 30, crossings
    assert worst <= 0.0, worst
    bud = r["budget"]
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"]
    sc, b = _scene(atlas, (0.0, 0.0, 0.0), {"pinning": 0.0})
    sc.add_droplets_on_faces(b, faces, uv, mass)
    py, prev = 0, sc.pool.face.numpy()[:300].copy()
    for _ in range(60):
        sc.step(1 / 60)
        ph = sc.pool.phase.numpy()[:300]
        now = sc.pool.face.numpy()[:300].copy()
        on = (ph == SURFACE) & (prev >= 0) & (now >= 0)
        py += int((isl[prev[on]] != isl[now[on]]).sum())
        prev = np.where(ph == SURFACE, now, -1)
    assert abs(crossings - py) <= 0.25 * py, (crossings, py)


@browser_only
@pytest.mark.slow
def test_the_page_finds_the_face_of_a_uv_as_the_scene_does(page, site):
    from dropsim.io.web import write_web_body
    from dropsim.scene import Scene

    url, bodies = site
    atlas = _body("bunny", 64)
    name = write_web_body(atlas, bodies, "bunny-locate").name
    faces, uv, mass = _droplets(atlas, 200, 11)
    r = _run_page(page, f"/body/{name}", {"capacity": 256}, faces, uv, mass, 0,
                  with_faces=False)
    sc = Scene(capacity=256, device="cpu")
    b = sc.add_body(atlas)
    want = sc.locate_uv(b, uv)
    got = np.array(r["start"]["face"])
    assert (got == want).mean() >= 0.99                  # (a point on a shared edge: either)
    bad = page.evaluate("""async (url) => {
        const sim = await D.createSimulation(await D.loadBody(url), {});
        try { sim.addDroplets([{uv: [5, 5], mass: 1e-6}]); } catch (e) { return e.message; }
        return 'no error';
    }""", f"/body/{name}")
    assert "is not on the surface of body" in bad and "[5, 5]" in bad


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("tilt", [(20.0, 0.0), (45.0, 0.0), (0.0, -35.0), (30.0, 25.0)])
def test_tilting_the_plate_in_the_page_runs_the_drops_downhill_at_g_sin_theta(page, site, tilt):
    """A frictionless, unpinned drop (beta, mu, pinning 0) on a plate tilted by the page's tilt
    control slides straight down the fall line with a = g sin(theta) (x = a t^2 / 2) within
    2 %; a step with no tilt leaves it where it is."""
    from dropsim.io.web import write_web_body
    from scipy.spatial.transform import Rotation

    url, bodies = site
    atlas = _body("plane", 64)
    name = write_web_body(atlas, bodies, "plate").name
    r = page.evaluate("""async ([url, tilt]) => {
        const sim = await D.createSimulation(await D.loadBody(url), {
            material: {pinning: 0, beta: 0, mu_kinetic: 0, mu_static: 0}});
        sim.addDroplets([{uv: [0.5, 0.5], mass: 1e-5}]);
        for (let k = 0; k < 5; k++) sim.step();
        const rest = await sim.readDroplets();
        sim.set('tilt', tilt);
        for (let k = 0; k < 12; k++) sim.step();
        const end = await sim.readDroplets();
        return {rest: rest.position[0], end: end.position[0], R: sim.rotation(), t: 12 * sim.dt};
    }""", [f"/body/{name}", list(tilt)])
    assert np.allclose(r["rest"], [0.0, 0.0, 0.0], atol=1e-7)
    R = Rotation.from_euler("xz", tilt, degrees=True).as_matrix()
    np.testing.assert_allclose(np.array(r["R"]).reshape(3, 3), R, atol=1e-12)
    move = R @ (np.array(r["end"]) - np.array(r["rest"]))          # in the world
    n = R @ [0.0, 1.0, 0.0]
    g = np.array([0.0, -9.81, 0.0])
    along = g - (g @ n) * n                                          # down the fall line
    a = np.linalg.norm(along)
    want = 0.5 * a * r["t"] ** 2
    np.testing.assert_allclose(np.linalg.norm(move), want, rtol=0.02)
    np.testing.assert_allclose(move / np.linalg.norm(move), along / a, atol=1e-3)


@browser_only
@pytest.mark.slow
def test_a_bad_value_from_the_pages_api_is_the_python_message_and_the_run_goes_on(page, site):
    from dropsim.io.web import write_web_body
    from dropsim.params import Environment, Material, ParameterError, SurfaceParams, from_dict

    url, bodies = site
    name = write_web_body(_body("plane", 64), bodies, "plate-bad").name
    cases = [("material.contact_angle", 500, lambda: Material(contact_angle=500)),
             ("material.receding_angle", 120, lambda: Material(receding_angle=120)),
             ("surface.max_walk", 2.5, lambda: SurfaceParams(max_walk=2.5)),
             ("surface.seam_mode", "glue", lambda: SurfaceParams(seam_mode="glue")),
             ("environment.wind", [1, "x", 0], lambda: Environment(wind=[1, "x", 0])),
             ("environment.gravity", [0, -2000, 0], lambda: Environment(gravity=[0, -2000, 0])),
             ("material.mu_kinetc", 0.1, lambda: from_dict(Material, {"mu_kinetc": 0.1}))]
    want = []
    for _, _, make in cases:
        with pytest.raises(ParameterError) as e:
            make()
        want.append(str(e.value))
    got = page.evaluate("""async ([url, cases]) => {
        const sim = await D.createSimulation(await D.loadBody(url),
            {tilt: [40, 0], material: {pinning: 0}});
        sim.addDroplets([{uv: [0.5, 0.5], mass: 2e-5}]);
        const out = [];
        for (const [key, value] of cases) {
            try { sim.set(key, value); out.push('no error'); }
            catch (e) { out.push(e.name + ': ' + e.message); }
            sim.step();
        }
        const bad = [];
        for (const thing of [() => sim.set('tilt', [NaN, 0]), () => sim.set('dt', -1),
                             () => sim.set('spin', 3), () => sim.advance(NaN),
                             () => sim.addDroplets([{uv: [0.5, 0.5], mass: -1}])]) {
            try { thing(); bad.push('no error'); } catch (e) { bad.push(e.message); }
        }
        const d = await sim.readDroplets();
        return {out, bad, pos: d.position[0], contact: sim.material.contact_angle,
                steps: sim.steps};
    }""", [f"/body/{name}", [[k, v] for k, v, _ in cases]])
    for msg, py in zip(got["out"], want):
        assert msg == f"DropsimError: {py}", (msg, py)
    assert all(m != "no error" for m in got["bad"]), got["bad"]
    assert "tilt" in got["bad"][0] and "dt" in got["bad"][1] and "spin" in got["bad"][2]
    assert "mass" in got["bad"][4]
    assert got["contact"] == 90.0 and got["steps"] == len(cases)     # unchanged, and it ran
    assert np.linalg.norm(got["pos"]) > 1e-3                         # the drop slid on


@browser_only
def test_advance_takes_fixed_steps_and_waits_for_the_gpu_instead_of_queueing(page, site):
    """advance(seconds) runs the whole 1/60 s steps due (at most maxStepsPerFrame, the rest of
    the time kept), whatever the display rate; while the GPU has not finished the last call's
    steps it runs none and keeps the time, so a GPU slower than the display makes the run go
    behind real time instead of queueing work without end."""
    from dropsim.io.web import write_web_body

    url, bodies = site
    name = write_web_body(_body("plane"), bodies, "advance-plane").name
    got = page.evaluate("""async (url) => {
        const sim = await D.createSimulation(await D.loadBody(url), {maxStepsPerFrame: 4});
        const dt = sim.dt, out = {};
        out.first = sim.advance(2.5 * dt);                  // two steps, half a step kept
        out.busy = sim.advance(10 * dt);                    // the GPU is on them: none
        out.kept = sim.accumulator / dt;                    // (capped at 4 steps)
        await sim.device.queue.onSubmittedWorkDone();
        await new Promise((r) => setTimeout(r, 0));
        out.after = sim.advance(0);                         // the kept time, 4 at most
        await sim.device.queue.onSubmittedWorkDone();
        await new Promise((r) => setTimeout(r, 0));
        out.small = sim.advance(0.3 * dt);                  // less than a step: none yet
        out.steps = sim.steps;
        out.time = sim.time / dt;
        return out;
    }""", f"/body/{name}")
    assert got["first"] == 2 and got["busy"] == 0 and got["kept"] == 4
    assert got["after"] == 4 and got["small"] == 0
    assert got["steps"] == 6 and abs(got["time"] - 6) < 1e-6


def _plate(size):
    from dropsim.geometry import shapes
    from dropsim.geometry.atlas import bake_cached

    return bake_cached(shapes.plane(size=size, n=8), 64)[0]


@browser_only
@pytest.mark.slow
def test_rain_in_the_page_falls_at_its_intensity_and_a_plate_gathers_rate_times_area(page, site):
    """Rain of 20 mm/h (the scene file's [[rain]] keys) over a horizontal 0.7 m plate in the
    page, 5 ms steps: it spawns the Marshall-Palmer number of drops a second for the intensity
    (the Python Rain's; within 3 sigma of the Poisson count), and the plate gathers rho I A a
    second over 1.5 s within 3 sigma of the rain's own spread plus 1 % (sigma from the
    spectrum: a few big drops carry much of the water, so it is a few per cent here)."""
    from dropsim.emitters import Rain
    from dropsim.io.web import write_web_body
    from dropsim.scene import Scene

    url, bodies = site
    name = write_web_body(_plate(0.7), bodies, "plate-rain").name
    T = 1.5
    r = page.evaluate("""async ([url, T]) => {
        // (coalescence off: merging keeps the water on the plate, and here it would only cost
        // the CPU's emulation of a GPU time; the merge tests are above)
        const sim = await D.createSimulation(await D.loadBody(url), {capacity: 40000, dt: 5e-3,
            seed: 5, rain: [{intensity: 20.0, height: 0.6, size: [0.7, 0.7]}],
            surface: {coalescence: false}});
        const rain = sim.rains[0];
        for (let k = 0; k < 80; k++) sim.step();             // the first drops have landed
        const b1 = await sim.massBudget(), e1 = rain.emitted;
        for (let k = 0; k < Math.round(T / 5e-3); k++) sim.step();
        const b2 = await sim.massBudget(), e2 = rain.emitted;
        return {b1, b2, e1, e2, flux: rain.numberFlux, water: rain.waterFlux};
    }""", [f"/body/{name}", T])
    sc = Scene(capacity=16, device="cpu")
    sc.add_body(_plate(0.7))
    py = sc.add_emitter(Rain(intensity=20.0, height=0.6, size=(0.7, 0.7)))
    np.testing.assert_allclose(r["flux"], py.number_flux, rtol=1e-6)
    np.testing.assert_allclose(r["water"], py.water_flux, rtol=1e-6)
    D = py.sample_diameters(200000, np.random.default_rng(0))
    m = 1000 * np.pi * D ** 3 / 6
    count = py.number_flux * 0.49 * T                           # drops expected in the window
    sigma = np.sqrt(count * np.mean(m ** 2)) / (count * np.mean(m))   # compound Poisson
    want = 1000 * 20.0 / 1000 / 3600 * 0.49                    # kg/s
    got = (r["b2"]["surface"] - r["b1"]["surface"]) / T
    assert 0.005 < sigma < 0.06
    assert abs(got - want) <= (3 * sigma + 0.01) * want, (got, want, sigma)
    n = r["e2"] - r["e1"]
    assert abs(n - count) <= 3 * np.sqrt(count), (n, count)
    for b in (r["b1"], r["b2"]):
        assert abs(b["total"] - b["added"]) <= 1e-6 * b["added"], b
    assert r["b2"]["landed"] > 1000


@browser_only
@pytest.mark.slow
def test_drops_thrown_at_the_bunny_land_where_the_python_engine_lands_them(page, site):
    """The same air drops in the page and in Scene(device="wgpu"), 24 steps of 1/240 s: the same drops land (98 %), on the same faces, at points within 1e-5 m
    (98 %: the landed slide on at up to 3 m/s, across edges), and the same fall past; the
    page's budget counts them as the Python one does."""
    from dropsim.io.web import write_web_body
    from dropsim.physics.pool import AIR, FREE, SURFACE

    url, bodies = site
    atlas = _body("bunny", 64)
    name = write_web_body(atlas, bodies, "bunny-land").name
    rng = np.random.default_rng(9)
    n = 600
    lo, hi = atlas.vertices.min(0), atlas.vertices.max(0)
    x = np.stack([rng.uniform(lo[0], hi[0], n), np.full(n, hi[1] + 0.01),
                  rng.uniform(lo[2], hi[2], n)], 1)
    v = np.stack([rng.normal(0, 0.3, n), rng.uniform(-4, -2, n), rng.normal(0, 0.3, n)], 1)
    m = rng.uniform(1e-7, 3e-5, n)
    drops = [{"position": list(map(float, a)), "velocity": list(map(float, b)), "mass": float(c)}
             for a, b, c in zip(x, v, m)]
    r = page.evaluate("""async ([url, drops]) => {
        const sim = await D.createSimulation(await D.loadBody(url),
            {capacity: 1024, dt: 1 / 240, material: {pinning: 0.5, beta: 1000},
             surface: {coalescence: false}});
        sim.addAirDroplets(drops);
        for (let k = 0; k < 24; k++) sim.step();
        return {d: await sim.readDroplets(), b: await sim.massBudget()};
    }""", [f"/body/{name}", drops])
    sc, b = _scene(atlas, (0.0, 0.0, 0.0), {"pinning": 0.5, "beta": 1000})
    sc.add_air_droplets(x, v, m)
    for _ in range(24):
        sc.step(1 / 240)
    ph = sc.pool.phase.numpy()[:n]
    web = np.array(r["d"]["phase"])[:n]
    assert (ph == web).mean() >= 0.98
    on = (ph == SURFACE) & (web == SURFACE)
    assert on.sum() > 60 and (ph == FREE).sum() > 20            # landed, and fell past
    assert (np.array(r["d"]["face"])[on] == sc.pool.face.numpy()[:n][on]).mean() >= 0.98
    d = np.linalg.norm(np.array(r["d"]["position"])[:n][on] - sc.pool.position.numpy()[:n][on],
                       axis=1)
    assert np.quantile(d, 0.98) <= 1e-5, (np.quantile(d, [0.5, 0.9, 0.98]), np.sort(d)[-5:])
    air = (ph == AIR) & (web == AIR)
    da = np.linalg.norm(np.array(r["d"]["position"])[:n][air] - sc.pool.position.numpy()[:n][air],
                        axis=1)
    # (in the air in both: most never landed; a few landed, slid and left again)
    assert air.sum() > 20 and np.quantile(da, 0.9) <= 1e-5 and da.max() <= 1e-3, np.sort(da)[-5:]
    bud, mb = r["b"], sc.mass_budget()
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"]
    np.testing.assert_allclose(bud["lost"], mb["lost"], rtol=0.05)
    assert abs(bud["landed"] - sc.counts()["attached_total"]) <= 0.02 * n


def _two_bodies():
    """The bunny (turned, moved left) and a 0.3 m plate tilted 30 degrees to its right: the
    two bodies of the page's multi-body tests, with their placements and materials."""
    bunny, plate = _body("bunny", 64), _plate(0.3)
    place = [{"rotate": [0.0, 30.0, 0.0], "translate": [-0.12, 0.0, 0.0],
              "material": {"pinning": 0.5, "beta": 1000.0}},
             {"rotate": [30.0, 0.0, 10.0], "translate": [0.22, 0.02, 0.0],
              "material": {"pinning": 0.3, "mu_kinetic": 0.05, "contact_angle": 70.0}}]
    return [bunny, plate], place


def test_the_pages_tables_of_two_bodies_are_the_python_models():
    """joinTables (the page's several bodies in one set of tables) against the tables of the
    Python engine's model of the same two bodies (physics/model.py's build_model lays them
    out one after the other): the same words, faces' neighbours, border half-edges and
    half-edges' twins moved by where each body's rows start; each BVH as flat_bvh makes it,
    the second after the first. Run in node on the body files' own tables."""
    if shutil.which("node") is None:
        pytest.skip("needs node")
    import tempfile

    from dropsim.io.web import write_web_body
    from dropsim.physics.model import build_model
    from dropsim.webgpu.bvh import flat_bvh
    from dropsim.webgpu.surface import tables

    atlases, _ = _two_bodies()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        paths = [write_web_body(a, tmp, f"b{k}") for k, a in enumerate(atlases)]
        script = tmp / "join.mjs"
        script.write_text(
            f"import {{ readBody, _joinTables }} from {json.dumps((JS / 'dropsim.js').as_uri())};\n"
            "import { readFileSync, writeFileSync } from 'node:fs';\n"
            "const bodies = process.argv.slice(2, 4).map((p, k) => {\n"
            "  const b = readFileSync(p); return readBody(b.buffer.slice(b.byteOffset, "
            "b.byteOffset + b.length), 'b' + k); });\n"
            "const [t, offsets] = _joinTables(bodies);\n"
            "for (const [k, a] of Object.entries(t)) writeFileSync(process.argv[4] + '.' + k, "
            "Buffer.from(a.buffer));\n"
            "writeFileSync(process.argv[4] + '.json', JSON.stringify(offsets));\n")
        out = tmp / "t"
        subprocess.run(["node", str(script), *map(str, paths), str(out)], check=True)
        got = {k: np.fromfile(f"{out}.{k}", "<i4") for k in
               ("corners", "faces", "hes", "bvh_nodes", "bvh_tris")}
        offsets = json.loads(Path(f"{out}.json").read_text())
    model = build_model(atlases, device="cpu")
    want = tables(model[0])
    for key in ("corners", "faces", "hes"):
        np.testing.assert_array_equal(got[key], want[key].reshape(-1).view(np.int32), key)
    F0 = len(atlases[0].faces)
    assert [o["faceOffset"] for o in offsets] == [0, F0]
    assert (want["faces"].view(np.int32)[F0:, 25] == 1).all()
    for key, words in (("bvh_nodes", 8), ("bvh_tris", 12)):
        parts = [flat_bvh(a.vertices, a.faces)[key == "bvh_tris"] for a in atlases]
        np.testing.assert_array_equal(got[key], np.concatenate(parts).reshape(-1).view(np.int32))
        assert offsets[1]["nodeOffset" if key == "bvh_nodes" else "triOffset"] == len(parts[0])


@browser_only
@pytest.mark.slow
def test_two_bodies_in_the_page_are_the_python_webgpu_engines_two_bodies(page, site):
    """The bunny and a tilted plate beside it, each placed and with its own material, in one
    page simulation and in Scene(device="wgpu"): 300 droplets put on each and 500 air drops
    thrown down over both, 12 steps of 1/240 s. The same drops stay on each body (98 %), on
    the same faces (their numbers in the pool: the plate's after the bunny's), within 1e-5 m
    (98 %); drops land on each body where the Python engine lands them; the budgets are exact.
    Each body's maps (readMaps(k)) are the Python WebGPU engine's splat of that body's
    droplets alone (its faces from its offset): the height within 1e-5 of its peak on 99.9 %
    of the texels. The drops texture holds each surface droplet in the world through its own
    body's frame (2e-6 m) with its body's contact angle. A body named twice and a wrong body
    are refused by name."""
    from dropsim.geometry.transforms import rigid
    from dropsim.io.web import write_web_body
    from dropsim.maps.gutter import gutter_source
    from dropsim.maps.normal import gradient_frames, gradient_planes
    from dropsim.maps.splat import drop_shape
    from dropsim.params import MapParams, Material, SurfaceParams, Water, choice_code
    from dropsim.physics.pool import AIR, SURFACE
    from dropsim.scene import Scene
    from dropsim.webgpu.maps import MapPasses
    from dropsim.webgpu.splat import GpuSplat

    url, bodies = site
    atlases, place = _two_bodies()
    names = [write_web_body(a, bodies, f"two-{k}").name for k, a in enumerate(atlases)]
    sc = Scene(capacity=2048, seed=1, params=SurfaceParams(coalescence=False), device="wgpu")
    bs = [sc.add_body(a, transform=rigid(tuple(p["translate"]), tuple(p["rotate"])),
                      material=Material(**p["material"])) for a, p in zip(atlases, place)]
    drops, n_surf = [], 0
    for k, (a, b) in enumerate(zip(atlases, bs)):
        faces, uv, mass = _droplets(a, 300, 5 + k)
        sc.add_droplets_on_faces(b, faces, uv, mass)
        drops += [{"uv": [float(x), float(y)], "mass": float(m), "face": int(f), "body": k}
                  for f, (x, y), m in zip(faces, uv, mass)]
        n_surf += len(faces)
    rng = np.random.default_rng(12)
    na = 500
    x = np.stack([rng.uniform(-0.25, 0.37, na), rng.uniform(0.2, 0.26, na),
                  rng.uniform(-0.1, 0.1, na)], 1)
    v = np.stack([rng.normal(0, 0.2, na), rng.uniform(-4, -2, na), rng.normal(0, 0.2, na)], 1)
    m = rng.uniform(1e-7, 3e-5, na)
    sc.add_air_droplets(x, v, m)
    air = [{"position": list(map(float, a)), "velocity": list(map(float, b)), "mass": float(c)}
           for a, b, c in zip(x, v, m)]
    # each body's maps before the steps, as the Python WebGPU engine splats them
    want_maps = []
    for k, (a, b) in enumerate(zip(atlases, bs)):
        mat = Material(**place[k]["material"])
        gs = GpuSplat(a, b.face_offset, drop_shape(mat, Water(), SurfaceParams(), MapParams()),
                      choice_code(MapParams, "profile", MapParams().profile), 2048)
        passes = MapPasses(a, gutter_source(a), gradient_planes(gradient_frames(a)),
                           MapParams(bridge=False))
        H = passes.run_raw(gs.splat(sc.pool))[0]
        src = gutter_source(a).reshape(-1)
        g = np.flatnonzero(src >= 0)
        H.reshape(-1)[g] = H.reshape(-1)[src[g]]
        want_maps.append(H)
    r = page.evaluate("""async ([urls, place, drops, air]) => {""" + _READ_TEXTURE + """
        const bodies = [];
        for (const u of urls) bodies.push(await D.loadBody(u));
        const bad = [];
        for (const f of [
            () => D.createSimulation([bodies[0], bodies[0]], {}),
            () => D.createSimulation(bodies, { bodies: [{}] }),
            () => D.createSimulation(bodies, { bodies: [{}, { spin: [0, 1, 0] }] }),
            () => D.createSimulation(bodies, { bodies: [{}, { material: { contact_angle: 500 } }] }),
            () => D.createSimulation(bodies, { bodies: [{ rotate: [0, NaN, 0] }, {}] })]) {
          try { await f(); bad.push(null); } catch (e) { bad.push(e.message); }
        }
        const sim = await D.createSimulation(bodies, { capacity: 2048, dt: 1 / 240, bodies: place,
          surface: { coalescence: false, trail_subdivision: 0 }, maps: { bridge: false } });
        for (const f of [() => sim.addDroplets([{ uv: [0.5, 0.5], mass: 1e-6, body: 2 }]),
                         () => sim.addSource({ body: "nobody", uv: [0.5, 0.5] }),
                         () => sim.readMaps(5)]) {
          try { await f(); bad.push(null); } catch (e) { bad.push(e.message); }
        }
        sim.addDroplets(drops);
        sim.addAirDroplets(air);
        sim.flush();
        const maps = [await sim.readMaps(0), await sim.readMaps(1)];
        const tex = sim.textures(1);
        for (let k = 0; k < 12; k++) sim.step();
        sim.paint();
        const d = await sim.readDroplets();
        return { bad, d, b: await sim.massBudget(), H: maps.map((x) => Array.from(x.height)),
          same: sim.textures(0).drops === tex.drops && sim.textures(0).normal !== tex.normal,
          drops: await readTexture(sim.device, tex.drops, 16),
          frames: [sim.frame(sim.time, 0), sim.frame(sim.time, 1)],
          offsets: sim.parts.map((q) => q.faceOffset), name: sim.part(1).name };
    }""", [[f"/body/{x}" for x in names], place, drops, air])
    bad = r["bad"]
    assert "two bodies are named 'two-0'" in bad[0]
    assert "bodies=" in bad[1] and "give a list of 2 tables" in bad[1]
    assert "bodies[1]: unknown key 'spin'" in bad[2] and "angular_velocity" in bad[2]
    assert bad[3].startswith("bodies[1] ('two-1'): Material.contact_angle=500"), bad[3]
    assert bad[4].startswith("bodies[0] ('two-0'): rotate=") and "finite" in bad[4], bad[4]
    assert "droplet 0 body=2" in bad[5] and "0 to 1" in bad[5] and "'two-1'" in bad[5]
    assert "SurfaceSource.body='nobody'" in bad[6]
    assert "readMaps body=5" in bad[7]
    assert r["offsets"] == [0, len(atlases[0].faces)] and r["name"] == "two-1"
    for k in range(2):
        Hw = np.array(r["H"][k], np.float32).reshape(want_maps[k].shape)
        assert want_maps[k].max() > 1e-4
        dh = np.abs(Hw - want_maps[k]) / want_maps[k].max()
        assert np.quantile(dh, 0.999) <= 1e-5, (k, np.sort(dh.reshape(-1))[-5:])
    for _ in range(12):
        sc.step(1 / 240)
    n = n_surf + na
    d = r["d"]
    ph, web = sc.pool.phase.numpy()[:n], np.array(d["phase"])[:n]
    assert (ph == web).mean() >= 0.98
    on = (ph == SURFACE) & (web == SURFACE)
    face_py, face_web = sc.pool.face.numpy()[:n], np.array(d["face"])[:n]
    F0 = len(atlases[0].faces)
    assert (face_web[on] == face_py[on]).mean() >= 0.98
    landed = on & (np.arange(n) >= n_surf)
    assert (face_py[landed] < F0).sum() > 20 and (face_py[landed] >= F0).sum() > 20, \
        "drops land on both bodies"
    dist = np.linalg.norm(np.array(d["position"])[:n][on] - sc.pool.position.numpy()[:n][on],
                          axis=1)
    assert np.quantile(dist, 0.98) <= 1e-5, np.sort(dist)[-5:]
    both_air = (ph == AIR) & (web == AIR)
    assert both_air.sum() > 10
    bud, mb = r["b"], sc.mass_budget()
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"]
    assert abs(bud["landed"] - sc.counts()["attached_total"]) <= 0.02 * na
    np.testing.assert_allclose(bud["lost"], mb["lost"], rtol=0.05, atol=1e-9)
    # the drops texture: each surface droplet through its own body's frame, its own cap
    assert r["same"]
    dt = np.frombuffer(bytes(r["drops"]), np.float32).reshape(-1, 4)
    nn = d["n"]
    pos, mass = np.array(d["position"]), np.array(d["mass"])
    phase, face = np.array(d["phase"]), np.array(d["face"])
    world = pos.copy()
    rad = np.where(phase == AIR, np.cbrt(3 * mass / (4 * np.pi * 1000.0)), 0.0)
    for k in range(2):
        sel = (phase == SURFACE) & ((face >= F0) == (k == 1))
        assert sel.sum() > 50
        Rf = np.asarray(r["frames"][k]["R"]).reshape(3, 3)
        world[sel] = pos[sel] @ Rf.T + np.asarray(r["frames"][k]["origin"])
        th = np.radians(place[k]["material"].get("contact_angle", 90.0))
        cap = np.pi * (2 - 3 * np.cos(th) + np.cos(th) ** 3) / 3
        rad[sel] = -np.cbrt(mass[sel] / 1000.0 / cap) * np.sin(th)
    np.testing.assert_allclose(dt[:nn, :3], world, rtol=0, atol=2e-6)
    np.testing.assert_allclose(dt[:nn, 3], rad, rtol=1e-5, atol=1e-9)
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_the_pages_emitters_wipers_heat_and_controls_name_their_body(page, site):
    """In a page simulation of the bunny and a plate: a source named by the plate's name and
    condensation on body 1 put their droplets on the plate's faces only (their numbers after
    the bunny's); a heated zone on the plate evaporates the plate's drops and not the
    bunny's (no evaporation elsewhere); a wiper on body 1 is placed in the plate's frame
    (wiperBlades' body) and one whose blade misses the plate names it; set("rotate", ..., 1)
    turns the plate and not the bunny, and "material.contact_angle" of body 1 is the plate's
    own."""
    from dropsim.io.web import write_web_body

    url, bodies = site
    atlases, place = _two_bodies()
    names = [write_web_body(a, bodies, f"named-{k}").name for k, a in enumerate(atlases)]
    F0 = len(atlases[0].faces)
    r = page.evaluate("""async ([urls, place]) => {
        const bodies = [];
        for (const u of urls) bodies.push(await D.loadBody(u));
        const sim = await D.createSimulation(bodies, { capacity: 4096, dt: 1 / 120, bodies: place,
          surface: { coalescence: false, trail_subdivision: 0, evaporation: 0 } });
        const src = sim.addSource({ body: "named-1", uv: [0.5, 0.5], mass_rate: 1e-3,
                                    droplet_mass: 1e-6 });
        const cond = sim.addCondensation({ body: 1, count: 80 });
        sim.addCondensation({ count: 80 });                 // (the bunny's)
        const hot = Array.from({ length: 8 }, () => new Array(8).fill(1));
        sim.setHeat(hot, 1e-3, 1);
        const w = sim.addWiper({ body: 1, pivot: [0, 0, -0.2], rest: [1, 0, 0], axis: [0, 1, 0],
                                 arm: 0.2, blade: 0.2, sweep: 90, period: 1 });
        let miss = null;
        try { sim.addWiper({ body: "named-1", pivot: [5, 5, 5], rest: [1, 0, 0], arm: 0.1, blade: 0.05 }); }
        catch (e) { miss = e.message; }
        const m0 = [];
        sim.step();
        const d0 = await sim.readDroplets();
        for (let k = 0; k < 20; k++) sim.step();
        const d = await sim.readDroplets();
        const f0 = [sim.frame(0, 0), sim.frame(0, 1)];
        sim.set("rotate", [0, 0, 45], 1);
        sim.set("material.contact_angle", 40, 1);
        return { src: src.emitted, cond: cond.emitted, d0, d, miss, blade: sim.wiperBlades()[w],
          f0, f1: [sim.frame(0, 0), sim.frame(0, 1)],
          angles: [sim.materialOf(0).contact_angle, sim.materialOf("named-1").contact_angle] };
    }""", [[f"/body/{x}" for x in names], place])
    d0, d = r["d0"], r["d"]
    ids0 = {i: (f, m) for i, f, m, p in zip(d0["id"], d0["face"], d0["mass"], d0["phase"]) if p == 1}
    on_plate = [i for i, (f, _) in ids0.items() if f >= F0]
    on_bunny = [i for i, (f, _) in ids0.items() if f < F0]
    assert len(on_plate) >= 80 + 8 and len(on_bunny) >= 80          # condensation and the source
    assert r["src"] >= 8 and r["cond"] == 80
    # after 20 steps: the plate's drops lost mass to the heat, the bunny's none
    end = {i: (f, m) for i, f, m, p in zip(d["id"], d["face"], d["mass"], d["phase"]) if p == 1}
    lost = lambda ids: [ids0[i][1] - end[i][1] for i in ids if i in end]  # noqa: E731
    assert max(lost(on_bunny)) == 0.0
    assert np.median(lost(on_plate)) > 0
    assert r["blade"]["body"] == 1
    assert "never meets the body 'named-1'" in r["miss"]
    assert r["f1"][0] == r["f0"][0] and r["f1"][1]["R"] != r["f0"][1]["R"]
    assert r["angles"] == [90.0, 40]
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_a_deforming_body_in_the_page_is_the_python_webgpu_engines(page, site):
    """A waving, swaying plate (Scene.set_deformation with fit_rigid=False; the page's
    setDeformation with the same function of the file's vertices) with 400 drops on it, 60
    steps of 1/300 s: its tables made again each step on the GPU (deform_*.wgsl) where the
    Python WebGPU engine uploads the Warp kernels' rows; the corners' motion from central
    differences in both. The same drops stay on (98 %), 98 % of them within 1e-4 m of the
    Python engine's (the surface they ride moves 3 cm; float32 rows from two compilers), on
    the same faces; the budgets exact. Without the deformation they would be centimetres
    off. A wrong function is refused by name, and null puts the plate back at rest."""
    from dropsim.geometry.mesh import subdivide
    from dropsim.geometry.shapes import plane
    from dropsim.geometry.atlas import bake_cached
    from dropsim.io.web import write_web_body
    from dropsim.params import Material, SurfaceParams
    from dropsim.physics.pool import SURFACE
    from dropsim.scene import Scene

    url, bodies = site
    atlas = bake_cached(subdivide(plane(0.3), 3), 64)[0]
    name = write_web_body(atlas, bodies, "waving").name
    material = {"pinning": 0.05, "mu_static": 0.05}
    sc = Scene(capacity=1024, seed=1, device="wgpu",
               params=SurfaceParams(coalescence=False, trail_subdivision=0))
    b = sc.add_body(atlas, material=Material(**material))
    rest = atlas.vertices.copy()

    def wave(t):
        X = rest.copy()
        X[:, 1] += 0.03 * np.sin(25 * X[:, 0] - 12 * t) + 0.3 * X[:, 0] + 0.2 * X[:, 2]
        X[:, 0] += 0.02 * np.sin(7 * t)
        return X

    sc.set_deformation(b, wave, fit_rigid=False)
    faces, uv, mass = _droplets(atlas, 400, 8, 1e-6, 3e-5)
    sc.add_droplets_on_faces(b, faces, uv, mass)
    drops = [{"uv": [float(x), float(y)], "mass": float(m), "face": int(f)}
             for f, (x, y), m in zip(faces, uv, mass)]
    # drops falling onto it while it waves (landing on a moving surface: the cast less its
    # own motion at the nearest point)
    rng = np.random.default_rng(5)
    na = 60
    ax = np.c_[rng.uniform(-0.12, 0.12, na), rng.uniform(0.06, 0.12, na), rng.uniform(-0.12, 0.12, na)]
    av = np.c_[np.zeros(na), rng.uniform(-3, -1, na), np.zeros(na)]
    am = rng.uniform(1e-6, 1e-5, na)
    sc.add_air_droplets(ax, av, am)
    air = [{"position": list(map(float, p)), "velocity": list(map(float, q)), "mass": float(m)}
           for p, q, m in zip(ax, av, am)]
    r = page.evaluate("""async ([url, drops, material, air]) => {
        const body = await D.loadBody(url);
        const sim = await D.createSimulation(body, { capacity: 1024, dt: 1 / 300, material,
          surface: { coalescence: false, trail_subdivision: 0 } });
        const rest = body.mesh.position;
        const wave = (t) => {
          const X = Float64Array.from(rest);
          for (let k = 0; k < X.length; k += 3) {
            const x = X[k], z = X[k + 2];
            X[k + 1] += 0.03 * Math.sin(25 * x - 12 * t) + 0.3 * x + 0.2 * z;
            X[k] += 0.02 * Math.sin(7 * t);
          }
          return X;
        };
        const bad = [];
        for (const f of [(t) => new Float32Array(5), (t) => wave(t).map((x, k) => (k === 7 ? NaN : x)),
                         "wave"]) {
          try { sim.setDeformation(f); bad.push(null); } catch (e) { bad.push(e.message); }
        }
        sim.setDeformation(wave);
        sim.addDroplets(drops);
        sim.addAirDroplets(air);
        for (let k = 0; k < 60; k++) sim.step();
        const d = await sim.readDroplets(), budget = await sim.massBudget();
        sim.setDeformation(null);
        sim.step();
        const back = await sim.readDroplets();
        return { bad, d, budget, back };
    }""", [f"/body/{name}", drops, material, air])
    bad = r["bad"]
    assert "must return body 'waving'" in bad[0] and "not 5 numbers" in bad[0], bad[0]
    assert "gave nan for vertex" in bad[1] and "finite" in bad[1], bad[1]
    assert "give a function of time" in bad[2]
    for _ in range(60):
        sc.step(1 / 300)
    n = len(drops) + na
    assert sc.counts()["attached_total"] >= 30
    assert abs(r["budget"]["landed"] - sc.counts()["attached_total"]) <= 2
    ph, web = sc.pool.phase.numpy()[:n], np.array(r["d"]["phase"])[:n]
    assert (ph == web).mean() >= 0.98
    on = (ph == SURFACE) & (web == SURFACE)
    assert on.sum() > 300
    pw, pp = np.array(r["d"]["position"])[:n], sc.pool.position.numpy()[:n]
    dist = np.linalg.norm(pw - pp, axis=1)
    landed = on & (np.arange(n) >= len(drops))
    assert landed.sum() > 30 and np.quantile(dist[landed], 0.9) <= 1e-4, np.sort(dist[landed])
    assert np.quantile(dist[on], 0.98) <= 1e-4, np.sort(dist[on])[-5:]
    assert (np.array(r["d"]["face"])[:n][on] == sc.pool.face.numpy()[:n][on]).mean() >= 0.98
    # (the plate waved: the drops ride centimetres above where the rest plate has them)
    assert np.median(np.abs(pw[on, 1])) > 0.01
    bud = r["budget"]
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"]
    # rigid again: the drops back on the rest plate (y = 0)
    back = np.array(r["back"]["position"])[:n][np.array(r["back"]["phase"])[:n] == SURFACE]
    assert len(back) > 300 and np.abs(back[:, 1]).max() < 1e-3
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_a_full_pool_refuses_drops_and_the_budget_still_balances(page, site):
    """Heavy rain into a pool of 300 slots: the drops that find it full are counted (their
    mass in picograms, 0.5 pg a drop at most off) and the budget balances to 1e-6; freed slots
    (drops that fell past the plate) are used again."""
    from dropsim.io.web import write_web_body

    url, bodies = site
    name = write_web_body(_plate(0.3), bodies, "plate-full").name
    b = page.evaluate("""async (url) => {
        const sim = await D.createSimulation(await D.loadBody(url), {capacity: 300, dt: 2e-3,
            rain: [{intensity: 200.0, height: 0.3, size: [0.6, 0.6]}]});
        for (let k = 0; k < 400; k++) sim.step();
        return await sim.massBudget();
    }""", f"/body/{name}")
    assert b["refused_count"] > 50 and b["refused"] > 0 and b["lost"] > 0
    assert b["high_water"] == 300
    assert abs(b["total"] - b["added"]) <= 1e-6 * b["added"] + 0.5e-12 * b["refused_count"], b


# ------------------------------------------------------------------ dropsim view --client

class _Client(InThread):
    """ClientServer on a free port, in a thread with its own event loop."""

    def __init__(self, spec, **kw):
        from dropsim.viewer.client import ClientServer

        super().__init__(ClientServer(spec, resolution=64, **kw))


def _open_client(page, c, width, height):
    """(context, page) of `view --client`'s page of ``c`` (a _Client) in a new browser context
    of that viewport, once it is ready and has drawn a few frames."""
    ctx = page.context.browser.new_context(viewport={"width": width, "height": height})
    pg = ctx.new_page()
    pg.goto(c.url, timeout=120000)
    pg.wait_for_function("() => window.dropsimClient && window.dropsimClient.ready && "
                         "window.dropsimClient.frames > 3", timeout=90000)
    return ctx, pg


def _get(url):
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, b""


def test_the_client_mode_serves_the_scene_for_the_page_and_only_its_files():
    from dropsim.io.builtins import builtin_scene

    c = _Client(builtin_scene("bunny")[0])
    try:
        st, body = _get(c.url + "scene.json")
        scene = json.loads(body)
        # (the page merges drops and lays trails: the scene's own values)
        assert st == 200 and scene["surface"]["trail_subdivision"] == 1
        assert scene["surface"]["coalescence"] is True
        assert not any("coalescence" in n or "trail" in n for n in c.server.notes), \
            c.server.notes
        assert scene["rain"] and scene["rain"][0]["intensity"] == 10.0
        assert "stop" not in scene["rain"][0]                  # (endless: the default)
        st, glb = _get(c.url + "body.web.glb")
        gltf, _ = glb_unpack(glb)
        assert gltf["extras"]["dropsim"]["engine"]["triangles"] == 3674
        for path in ("engine/js/dropsim.js", "engine/js/params.js", "engine/wgsl/air.wgsl",
                     "static/client.js", "static/vendor/three/build/three.module.js", ""):
            assert _get(c.url + path)[0] == 200, path
        assert _get(c.url + "body/0.web.glb")[1] == glb         # (every body at /body/K)
        for path in ("engine/js/../client.py", "engine/wgsl/%2e%2e%2fengine.py",
                     "static/../client.py", "engine/js/nothing.js", "mesh/0", "body/1.web.glb",
                     "body/-1.web.glb", "body/%2e%2e.web.glb", "deform/0.bin", "deform/x.bin"):
            assert _get(c.url + path)[0] == 404, path
    finally:
        c.close()


@browser_only
@pytest.mark.slow
def test_view_client_simulates_rain_in_the_page_and_says_so(page, site):
    """`dropsim view --client`'s page in chromium (WebGPU on SwiftShader): it says it simulates
    in the page, steps at its fixed step while it draws, rain lands on the model (droplets
    appear on it in the picture), and a control (the tilt) reaches the simulation."""
    from PIL import Image
    import io

    from dropsim.io.builtins import builtin_scene

    spec = builtin_scene("bunny")[0]
    c = _Client(spec)
    try:
        ctx, pg = _open_client(page, c, 900, 600)
        assert "simulated in this page" in pg.text_content("#mode")
        pg.wait_for_function("() => window.dropsimClient.drops > 30", timeout=90000)
        st = pg.evaluate("() => ({steps: dropsimClient.steps, t: dropsimClient.sim.time, "
                         "dt: dropsimClient.sim.dt, errors: dropsimClient.errors})")
        assert st["errors"] == [] and st["steps"] > 10
        assert abs(st["t"] - st["steps"] * st["dt"]) < 1e-6       # fixed steps
        bg = np.array([0x1b, 0x1f, 0x24])
        for _ in range(20):              # drops drawn on and around it, as the rain goes on
            shot = np.asarray(Image.open(io.BytesIO(pg.screenshot())).convert("RGB"))[:, :600]
            bluish = (shot[..., 2].astype(int) - shot[..., 0] > 25) & (shot[..., 2] > 120)
            if bluish.sum() > 20:
                break
            pg.wait_for_timeout(500)
        assert (np.abs(shot.astype(int) - bg).sum(-1) > 40).mean() > 0.1   # the model is there
        assert bluish.sum() > 20
        pg.eval_on_selector("input[data-control='tilt x (deg)']",
                            "(e) => { e.value = 30; e.dispatchEvent(new Event('input')); }")
        assert pg.evaluate("() => dropsimClient.sim.tilt") == [30, 0]
        ctx.close()
    finally:
        c.close()



def test_view_client_scene_gives_each_body_its_own_placement_material_and_look():
    """client_scene of the pane shot (a glass pane, the bunny behind it): both bodies, each
    with its own placement and material, the pane's look "glass" (the page draws it see-through),
    the first body's keys also at the top (a simulation of one), no note left."""
    from dropsim.io.builtins import pane_scene
    from dropsim.viewer.client import client_scene

    spec = pane_scene(1.0, 30.0, 128)
    opts, notes = client_scene(spec)
    assert [b["name"] for b in opts["bodies"]] == ["pane", "bunny"] and notes == []
    assert [b["look"] for b in opts["bodies"]] == ["glass", "opaque"]
    for b, want in zip(opts["bodies"], spec.bodies):
        assert b["translate"] == list(want.translate) and b["rotate"] == list(want.rotate)
        assert b["material"]["contact_angle"] == want.material.contact_angle
    assert opts["rotate"] == opts["bodies"][0]["rotate"]
    assert opts["material"] == opts["bodies"][0]["material"]

@browser_only
@pytest.mark.slow
def test_view_client_simulates_every_body_of_the_scene(page, site):
    """`view --client` of the built-in two-surfaces scene (a drop falls on a tilted plate,
    runs off its edge and lands on a second one below): /scene.json has both bodies, placed,
    each served at /body/K.web.glb; the page draws both (each in its own maps' material) and
    its simulation has both: stepped there, the drop lands on the upper plate and then on the
    lower one, as the Python engine has it (the lower's faces after the upper's)."""
    from dropsim.io.builtins import builtin_scene
    from dropsim.io.scenefile import build_scene

    spec = builtin_scene("two-surfaces")[0]
    c = _Client(spec)
    try:
        st, scene = _get(c.url + "scene.json")
        scene = json.loads(scene)
        assert [b["name"] for b in scene["bodies"]] == ["upper", "lower"]
        assert scene["bodies"][1]["translate"] == [0.2, 0.2, 0.0]
        assert [b["look"] for b in scene["bodies"]] == ["opaque", "opaque"]
        assert not any("first body" in n for n in c.server.notes), c.server.notes
        assert _get(c.url + "body/1.web.glb")[0] == 200 and _get(c.url + "body/2.web.glb")[0] == 404
        ctx, pg = _open_client(page, c, 600, 400)
        pg.click("#pause")
        r = pg.evaluate("""async () => {
            const s = dropsimClient.sim;
            const seen = [];
            for (let k = 0; k < 90; k++) {
              s.step(1 / 60);
              const d = await s.readDroplets();
              for (let i = 0; i < d.n; i++) if (d.phase[i] === 1) seen.push(d.face[i]);
            }
            return { seen, offsets: s.parts.map((q) => q.faceOffset),
                     models: dropsimClient.models, errors: dropsimClient.errors,
                     names: s.parts.map((q) => q.name) };
        }""")
        ctx.close()
    finally:
        c.close()
    assert r["errors"] == [] and r["models"] == 2 and r["names"] == ["upper", "lower"]
    sc = build_scene(spec, device="cpu")
    F1 = sc.body(1).face_offset
    assert r["offsets"] == [0, F1]
    seen = np.array(r["seen"])
    assert (seen < F1).any() and (seen >= F1).any(), seen          # on the upper, then the lower
    assert np.flatnonzero(seen < F1)[0] < np.flatnonzero(seen >= F1)[0]


@browser_only
@pytest.mark.slow
def test_view_client_deforms_a_body_from_a_mesh_sequence(page, site, tmp_path):
    """`view --client` of a scene whose body is a mesh sequence (a plate rising 1 cm a frame
    at 10 frames/s and bending): /scene.json says so and /deform/0.bin holds its vertices
    sampled over its duration (the atlas's order); the page hands them to setDeformation, so
    a drop put on it rides it (its height the sequence's at its place, within 1e-4 m, the
    vertices interpolated between samples), and the drawn mesh moves with it. No note says
    the body is rigid in the page."""
    import tomllib

    from test_deform import _grid, _write_obj

    from dropsim.deform import MeshSequence
    from dropsim.io.scenefile import parse_scene

    V, F, UV = _grid(8, 0.3)
    for k in range(5):
        X = V.copy()
        X[:, 1] += 0.01 * k + 0.02 * k * X[:, 0] ** 2
        _write_obj(tmp_path / f"lift.{k:03d}.obj", X, F, UV)
    spec = parse_scene(tomllib.loads(
        '[simulation]\nfps = 30\nframes = 12\ncapacity = 500\n'
        '[[bodies]]\nname = "lift"\nmesh = "lift.###.obj"\nsequence_fps = 10\n'
        'resolution = 64\n[bodies.material]\npinning = 2.0\n'), tmp_path)
    c = _Client(spec)
    try:
        assert not any("rigid" in n or "first shape" in n for n in c.server.notes), c.server.notes
        scene = json.loads(_get(c.url + "scene.json")[1])
        d = scene["bodies"][0]["deform"]
        times = np.array(d["times"])
        assert times[0] == 0 and times[-1] == pytest.approx(0.4) and len(times) == 25
        st, raw = _get(c.url + "deform/0.bin")
        pts = np.frombuffer(raw, np.float32).reshape(len(times), d["vertices"], 3)
        seq = MeshSequence(tmp_path / "lift.###.obj", fps=10.0)
        # (the atlas's order: the file's vertices welded by position, np.unique's order)
        _, first = np.unique(np.asarray(seq.rest), axis=0, return_index=True)
        np.testing.assert_allclose(pts[12], seq.points(times[12])[first], atol=1e-6)
        ctx, pg = _open_client(page, c, 500, 400)
        pg.click("#pause")
        r = pg.evaluate("""async () => {
            const s = dropsimClient.sim;
            const y0 = s.time;
            s.addDroplets([{ uv: [0.5, 0.5], mass: 1e-6 }]);
            const ys = [];
            while (s.time < 0.35) {
              s.step(1 / 60);
              const d = await s.readDroplets();
              const k = d.id.indexOf(Math.max(...d.id));
              ys.push([s.time, d.position[k], d.phase[k]]);
            }
            return { ys, deforming: dropsimClient.deforming, errors: dropsimClient.errors,
                     t0: y0 };
        }""")
        ctx.close()
    finally:
        c.close()
    assert r["errors"] == [] and r["deforming"] == 1
    ys = r["ys"]
    assert all(p == 1 for _, _, p in ys)                       # (stays on: pinned)
    for t, x, _ in ys[5:]:
        # (a step uses the surface as it is at its start, as the Python engine's deform stage)
        t = t - 1 / 60
        want = np.interp(t, [0.0, 0.1, 0.2, 0.3, 0.4], [0.0, 0.01, 0.02, 0.03, 0.04])
        assert abs(x[1] - (want + 0.02 * 10 * t * x[0] ** 2)) <= 1e-4, (t, x)
    assert ys[-1][1][1] > 0.025                                # (it rose with the plate)


@browser_only
@pytest.mark.slow
def test_view_client_gives_the_page_the_scene_s_heat_and_flow_textures(page, site, tmp_path):
    """`dropsim view --client` on a plate with a heated zone, a flow texture (the air run
    along +x over it at 2x the wind's speed) and a wiper (parked: its first stroke comes
    later): the page's simulation has all three (the texture's size and rate as the scene
    file gives them), draws the blade where the steps sweep it (wipers.py's angle and frame)
    with no note about it, runs without an error, and its drops run along +x although the
    wind comes straight down at the plate."""
    from dropsim.base.files import write_png
    from dropsim.io.scenefile import parse_scene

    flow = np.zeros((8, 8, 3), np.float32)
    flow[..., 0] = 2.0
    np.save(tmp_path / "flow.npy", flow)
    write_png(tmp_path / "heat.png", np.ones((4, 4), np.float32), flip=False)
    spec = parse_scene({
        "name": "textured", "simulation": {"fps": 60, "substeps": 1, "frames": 100},
        "environment": {"wind": [0.0, -10.0, 0.0], "lift_ratio": 0.0},
        "bodies": [{"name": "plate", "mesh": "builtin:plane", "scale": 0.5, "flow": "flow.npy",
                    "heat": "heat.png", "heat_rate": 1e-6,
                    "material": {"pinning": 0.0, "mu_static": 0.0, "mu_kinetic": 0.0,
                                 "beta": 0.0}}],
        "wipers": [{"body": "plate", "pivot": [0.0, 0.0, 0.24], "arm": 0.1, "blade": 0.1,
                    "period": 2.0, "start": 10.0}],
        "emitters": [{"type": "drops", "positions": [[0.0, 0.3, 0.0]], "mass": 1e-5}]},
        tmp_path)
    c = _Client(spec)
    try:
        ctx, pg = _open_client(page, c, 600, 400)
        st = pg.evaluate("""async () => {
            const s = dropsimClient.sim;
            s.addDroplets([{uv: [0.3, 0.5], mass: 1e-5}]);
            for (let k = 0; k < 5; k++) s.step(1e-3);
            const d = await s.readDroplets();
            const k = d.id.indexOf(Math.max(...d.id));
            const b = s.part(0);
            return {flowR: b._flow && b._flow.R, heatR: b._heat && b._heat.R,
                    rate: b._heat && b._heat.rate, v: d.velocity[k],
                    errors: dropsimClient.errors, wipers: s.wipers.length,
                    notes: document.getElementById("notes").textContent,
                    blades: [0, 10.3, 10.8, 11.9].map((t) => s.wiperBlades(t)[0]),
                    drawn: dropsimClient.blades};
        }""")
        assert st["flowR"] == 8 and st["heatR"] == 4 and st["rate"] == pytest.approx(1e-6)
        assert st["wipers"] == 1 and "wiper" not in st["notes"] and st["drawn"] == 1, st
        # (the drawn blade where the steps sweep it: wipers.py's angle and frame, the plate's
        # normal +y as the axis, its ends at arm -+ blade / 2 from the pivot)
        from dropsim.wipers import Wiper, _frame, wiper_angle

        w = Wiper(**{k: v for k, v in spec.wipers[0].items() if k != "body"})
        axis, e1, e2 = _frame(w, (0.0, 1.0, 0.0))
        for t, b in zip([0, 10.3, 10.8, 11.9], st["blades"]):
            phi = wiper_angle(w, t)
            d = np.cos(phi) * e1 + np.sin(phi) * e2
            assert b["angle"] == pytest.approx(phi, abs=1e-12), (t, b)
            for key, r in (("inner", w.arm - w.blade / 2), ("outer", w.arm + w.blade / 2)):
                np.testing.assert_allclose(b[key], np.asarray(w.pivot) + r * d, atol=1e-9)
            np.testing.assert_allclose(np.abs(b["axis"]), [0, 1, 0], atol=1e-6)
        assert st["blades"][1]["angle"] > 0.1            # (it sweeps: 0.3 s into a stroke)
        assert st["errors"] == []
        assert st["v"][0] > 0.01 and abs(st["v"][2]) < 1e-3 * st["v"][0], st
        ctx.close()
    finally:
        c.close()


def test_view_client_from_the_command_line_prints_its_notes_and_url(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "dropsim", "view", "--client", "--builtin",
                          "two-surfaces", "--resolution", "64"], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, env=env, cwd=tmp_path)
    url, lines = wait_for_url(p)
    assert url, "".join(lines)
    assert "the page simulates" in lines[-1]
    assert not any("first body" in x for x in lines), lines
    assert _get(url + "scene.json")[0] == 200
    p.send_signal(signal.SIGINT)
    p.wait(10)
    assert p.returncode == 0


@browser_only
@pytest.mark.slow
def test_the_readme_snippet_puts_droplets_on_a_users_mesh(page, site):
    """The README's three.js snippet (the block marked ``browser readme-snippet``), as written,
    in a page of a three.js user (their scene, camera and mesh, its geometry the body file's):
    WebGPURenderer draws on the simulation's device, rain lands on the mesh, the mesh wears
    the droplets' material (its normal map the simulation's texture) and the air droplets'
    mesh is in the scene; the drawn frames change as the rain falls."""
    from test_docs import blocks

    from dropsim.io.web import write_web_body

    url, bodies = site
    name = "readme-snippet"                  # (the block's <!-- test: browser NAME -->)
    code = next(c for _, lang, c, d in blocks(ROOT / "README.md")
                if lang == "js" and f"browser {name}" in d)
    write_web_body(_plate(0.4), bodies, "your")          # (the user's mesh, baked --web)
    user = """
import * as THREE from "three/webgpu";
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(40, innerWidth / innerHeight, 0.01, 10);
camera.position.set(0.3, 0.4, 0.5);
camera.lookAt(0, 0, 0);
scene.add(new THREE.HemisphereLight(0xffffff, 0x223344, 2));
const own = (await import("dropsim-web")).readBody(await (await fetch("/body/your.web.glb")).arrayBuffer());
const g = new THREE.BufferGeometry();          // (as a glTF loader gives the user's mesh)
for (const [k, n] of [["position", 3], ["normal", 3], ["uv", 2]]) {
  g.setAttribute(k, new THREE.BufferAttribute(own.mesh[k], n));
}
g.setIndex(new THREE.BufferAttribute(own.mesh.index, 1));
const mesh = new THREE.Mesh(g, new THREE.MeshStandardNodeMaterial());
scene.add(mesh);
window.user = { mesh, scene };
"""
    html = ('<!doctype html><html><head><meta charset="utf-8"><script type="importmap">'
            '{"imports": {"three": "/three/build/three.module.js", '
            '"three/webgpu": "/three/build/three.webgpu.js", '
            '"three/tsl": "/three/build/three.tsl.js", "dropsim-web": "/js/dropsim.js", '
            '"dropsim-web/three": "/js/three.js"}}</script></head>'
            '<body style="margin:0"><script type="module">\n'
            + user + code.replace('"your.web.glb"', '"/body/your.web.glb"') +
            "\nwindow.user.sim = sim;\nwindow.user.started = true;\n</script></body></html>")
    (bodies / "snippet.html").write_text(html)
    pg = page.context.browser.new_page(viewport={"width": 320, "height": 240})
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(f"{url}/body/snippet.html", timeout=120000)
    pg.wait_for_function("() => window.user && window.user.started", timeout=90000)
    first = pg.screenshot()
    pg.wait_for_function("""async () => (await window.user.sim.massBudget()).surface > 2e-5""",
                         timeout=90000, polling=1000)
    got = pg.evaluate("""() => ({
        normalMap: window.user.mesh.material.normalMap &&
          window.user.mesh.material.normalMap.sourceTexture === window.user.sim.textures().normal,
        air: window.user.scene.children.some((c) => c.name === "dropsim air droplets"),
        steps: window.user.sim.steps })""")
    assert got["normalMap"] and got["air"], got
    assert pg.screenshot() != first
    assert not errors, errors
    pg.close()


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("contact_angle, profile, elongation, bridge",
                         [(90.0, "cap", 1.0, 0.0), (60.0, "paper", 1.0, 0.0),
                          (60.0, "cap", 1.6, 0.0), (75.0, "cap", 1.0, 4.0),
                          (75.0, "paper", 1.0, 12.0)])
def test_the_pages_maps_are_the_python_webgpu_engines(page, site, contact_angle, profile,
                                                      elongation, bridge):
    """Height, coverage and normals of the same droplets on the bunny's atlas (seams
    included, a resolution no tile divides) drawn by the page (pack_drops, splat, the
    bridges, gutter_fill, normals on the pool it keeps on the GPU) and by the Python WebGPU
    engine's GpuSplat and MapPasses (gutters filled, as the page hands its maps out): the
    same program on two drivers (their sqrt and pow round differently in the last bits), so
    all but 0.1 % of the texels within 1e-5 of the height's peak (every one within 1e-4) and
    1e-4 in the normals, the coverage equal but where a contact line's texel rounds the other
    way. The third case slides the drops at up to twice the corner speed in random directions
    along their faces, their footprints stretched (elongation 1.6): the page takes each one's
    uv velocity from its face's J^+ on the GPU, the host from numpy. The last two draw the
    liquid bridges (bridge_radius 4: one closing disc; 12: three, 6 texels each): the blur's
    float32 sums and the levels' powers round on each driver, so the height within 1e-4 of
    its peak and the coverage within 1e-4 (99.9 %), the normals within 3e-4."""
    from dropsim.io.web import write_web_body
    from dropsim.maps.gutter import gutter_source
    from dropsim.maps.normal import gradient_frames, gradient_planes
    from dropsim.maps.splat import drop_shape
    from dropsim.params import MapParams, Material, SurfaceParams, Water, choice_code
    from dropsim.scene import Scene
    from dropsim.webgpu.maps import MapPasses
    from dropsim.webgpu.splat import GpuSplat

    from dropsim.geometry import shapes
    from dropsim.geometry.atlas import bake_cached

    url, bodies = site
    atlas = bake_cached(shapes.builtin("bunny"), 100)[0]
    name = write_web_body(atlas, bodies, f"bunny-maps-{profile}").name
    faces, uv, mass = _droplets(atlas, 300, 21, 1e-7, 4e-5)
    material = {"contact_angle": contact_angle}
    vel = np.zeros((len(faces), 3))
    if elongation != 1.0:                 # along each face: J times a random uv direction
        rng = np.random.default_rng(4)
        t = np.einsum("nij,nj->ni", atlas.jacobian[faces], rng.normal(size=(len(faces), 2)))
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        vel = t * rng.uniform(0.0, 0.6, (len(faces), 1))        # corner speed: 0.45 m/s here
    drops = [{"uv": [float(a), float(b)], "mass": float(m), "face": int(f),
              "velocity": [float(x) for x in v]}
             for f, (a, b), m, v in zip(faces, uv, mass, vel)]
    r = page.evaluate("""async ([url, drops, material, profile, elongation, bridge]) => {
        const sim = await D.createSimulation(await D.loadBody(url),
            {capacity: 512, material, maps: {profile, elongation, bridge: bridge > 0,
                                             bridge_radius: bridge || 4}});
        sim.addDroplets(drops);
        sim.flush();
        const m = await sim.readMaps();
        return {R: m.resolution, C: Array.from(m.coverage), H: Array.from(m.height),
                N: Array.from(m.normal)};
    }""", [f"/body/{name}", drops, material, profile, elongation, bridge])
    R = atlas.resolution
    assert r["R"] == R
    sc = Scene(capacity=512, device="cpu")
    mat = Material(**material)
    b = sc.add_body(atlas, material=mat)
    slots = sc.add_droplets_on_faces(b, faces, uv, mass)
    sc.pool.velocity.numpy()[slots] = vel
    gs = GpuSplat(atlas, 0, drop_shape(mat, Water(), SurfaceParams(),
                                       MapParams(elongation=elongation)),
                  choice_code(MapParams, "profile", profile), 512)
    passes = MapPasses(atlas, gutter_source(atlas), gradient_planes(gradient_frames(atlas)),
                       MapParams(bridge=bridge > 0, bridge_radius=bridge or 4.0,
                                 profile=profile))
    H, C, N = passes.run_raw(gs.splat(sc.pool))
    src = gutter_source(atlas).reshape(-1)                # (the page's maps: gutters filled)
    g = np.flatnonzero(src >= 0)
    for img in (H, C):
        img.reshape(-1)[g] = img.reshape(-1)[src[g]]
    Hw = np.array(r["H"], np.float32).reshape(R, R)
    Cw = np.array(r["C"], np.float32).reshape(R, R)
    Nw = np.array(r["N"], np.float32).reshape(R, R, 3)
    assert H.max() > 1e-4 and (C > 0).mean() > 0.02              # drops were drawn
    dh = np.abs(Hw - H) / H.max()
    dn = np.abs(Nw - N).max(axis=-1)
    if bridge:
        assert np.quantile(dh, 0.999) <= 1e-4, np.sort(dh.reshape(-1))[-5:]
        dc = np.abs(Cw - C)
        assert np.quantile(dc, 0.999) <= 1e-4, np.sort(dc.reshape(-1))[-5:]
        assert np.quantile(dn, 0.999) <= 3e-4, np.sort(dn.reshape(-1))[-5:]
        # (the bridge is there: coverage between drops that the splat alone leaves dry)
        plain = MapPasses(atlas, gutter_source(atlas), gradient_planes(gradient_frames(atlas)),
                          MapParams(bridge=False, profile=profile))
        C0 = plain.run_raw(gs.splat(sc.pool))[1]
        assert ((C > 0.05) & (C0 == 0)).sum() > 20
        return
    assert np.quantile(dh, 0.999) <= 1e-5 and dh.max() <= 1e-4, np.sort(dh.reshape(-1))[-5:]
    assert (Cw != C).mean() <= 1e-3
    assert np.quantile(dn, 0.999) <= 1e-4, np.sort(dn.reshape(-1))[-5:]


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("where", [(0.5, 0.5), (0.3, 0.7)])
def test_the_pages_normal_map_lights_each_drop_on_the_lights_side(page, site, where):
    """A drop drawn by the page's maps (readMaps) on a plate seen from the top, its normal map
    on the plate in three.js (a DataTexture, as `view --client` uses it) and a light from +x,
    then -x, then +z, then -z: the half of the drop towards the light is the brighter one
    each time (the normals' axes and the maps' orientation as a renderer reads them)."""
    from PIL import Image
    import io

    from dropsim.io.web import write_web_body
    from dropsim.geometry import shapes
    from dropsim.geometry.atlas import bake_cached

    url, bodies = site
    size = 0.2
    write_web_body(bake_cached(shapes.plane(size=size, n=8), 256)[0], bodies, "lit")
    x, z = (where[0] - 0.5) * size, (0.5 - where[1]) * size      # plane(): u, v from x, z
    html = """<!doctype html><html><head><meta charset="utf-8"><script type="importmap">
{"imports": {"three": "/three/build/three.module.js", "dropsim-web": "/js/dropsim.js"}}
</script></head><body style="margin:0"><script type="module">
import * as THREE from "three";
import * as D from "dropsim-web";
const body = await D.loadBody("/body/lit.web.glb");
const sim = await D.createSimulation(body, {capacity: 16});
sim.addDroplets([{uv: [__U__, __V__], mass: 4e-5}]);
sim.flush();
const m = await sim.readMaps(), R = m.resolution;
const data = new Uint8Array(R * R * 4);
for (let t = 0; t < R * R; t++) {
  for (let c = 0; c < 3; c++) data[4 * t + c] = Math.round(127.5 + 127.5 * m.normal[3 * t + c]);
  data[4 * t + 3] = 255;
}
const tex = new THREE.DataTexture(data, R, R, THREE.RGBAFormat);
tex.magFilter = tex.minFilter = THREE.LinearFilter;
tex.needsUpdate = true;
const g = new THREE.BufferGeometry();
g.setAttribute("position", new THREE.BufferAttribute(body.mesh.position, 3));
g.setAttribute("normal", new THREE.BufferAttribute(body.mesh.normal, 3));
g.setAttribute("uv", new THREE.BufferAttribute(body.mesh.uv, 2));
g.setIndex(new THREE.BufferAttribute(body.mesh.index, 1));
const scene = new THREE.Scene();
scene.add(new THREE.Mesh(g, new THREE.MeshStandardMaterial({color: 0x808080, roughness: 0.6,
  normalMap: tex})));
const light = new THREE.DirectionalLight(0xffffff, 3.0);
scene.add(light);
const cam = new THREE.OrthographicCamera(-0.008, 0.008, 0.008, -0.008, 0.01, 10);
cam.position.set(__X__, 1, __Z__);
cam.up.set(0, 0, -1);
cam.lookAt(__X__, 0, __Z__);
const r = new THREE.WebGLRenderer({preserveDrawingBuffer: true});
r.setSize(256, 256);
document.body.appendChild(r.domElement);
window.show = (lx, lz) => { light.position.set(__X__ + lx, 0.7, __Z__ + lz); r.render(scene, cam); };
window.done = true;
</script></body></html>"""
    for key, value in (("__U__", where[0]), ("__V__", where[1]), ("__X__", x), ("__Z__", z)):
        html = html.replace(key, repr(float(value)))
    (bodies / "lit.html").write_text(html)
    pg = page.context.browser.new_page(viewport={"width": 256, "height": 256})
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(f"{url}/body/lit.html", timeout=120000)
    pg.wait_for_function("() => window.done", timeout=90000)
    yy, xx = np.mgrid[0:256, 0:256] - 127.5
    disc = np.hypot(xx, yy) < 60                     # (the drop's footprint: ~80 px across)
    for lx, lz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        pg.evaluate(f"() => window.show({lx}, {lz})")
        img = np.asarray(Image.open(io.BytesIO(pg.screenshot())).convert("L"), float)
        # image right = +x, image down = +z (the camera's up is -z)
        toward = ((xx * lx + yy * lz) > 5) & disc
        away = ((xx * lx + yy * lz) < -5) & disc
        assert img[toward].mean() > img[away].mean() + 10, (lx, lz, img[toward].mean(),
                                                            img[away].mean())
    assert not errors, errors
    pg.close()


_READ_TEXTURE = """
async function readTexture(device, tex, bpp) {
  const bpr = Math.ceil((tex.width * bpp) / 256) * 256;
  const buf = device.createBuffer({ size: bpr * tex.height,
    usage: GPUBufferUsage.MAP_READ | GPUBufferUsage.COPY_DST });
  const enc = device.createCommandEncoder();
  enc.copyTextureToBuffer({ texture: tex }, { buffer: buf, bytesPerRow: bpr },
    [tex.width, tex.height]);
  device.queue.submit([enc.finish()]);
  await buf.mapAsync(GPUMapMode.READ);
  const all = new Uint8Array(buf.getMappedRange()), row = tex.width * bpp;
  const out = new Uint8Array(row * tex.height);
  for (let y = 0; y < tex.height; y++) out.set(all.subarray(y * bpr, y * bpr + row), y * row);
  buf.unmap();
  buf.destroy();
  return Array.from(out);
}
"""


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("capacity", [3000, 4096])
def test_the_pages_textures_hold_its_maps_and_its_air_droplets(page, site, capacity):
    """Simulation.textures() after paint(): the normal map is 0.5 n + 0.5 of readMaps' normals
    (rgba8unorm: within one step of 1/255), the surface texture holds coverage, height in mm
    and wetness (rgba16float: within half a unit in the last place, 2^-11 relative), row y of
    each the maps' row y; the drops texture holds every slot's world position (a rotated,
    moved bunny: its surface droplets taken from the body's frame) and the radius of a sphere
    of an air droplet's mass, minus the contact radius of a surface droplet's cap at 70
    degrees, 0 for a free slot. A pool that does not fill the texture's last row (3,000
    slots) and one that does."""
    from dropsim.io.web import write_web_body

    url, bodies = site
    write_web_body(_body("bunny", 64), bodies, "tex-bunny")
    got = page.evaluate("""async ([url, capacity]) => {""" + _READ_TEXTURE + """
        const body = await D.loadBody(url);
        const sim = await D.createSimulation(body, { capacity, seed: 3, rotate: [20, 0, 10],
          translate: [0.01, 0.02, -0.03], material: { contact_angle: 70 },
          rain: [{ intensity: 1000, height: 0.25, size: [0.2, 0.2], center: [0, 0] }] });
        const tex = sim.textures();
        for (let k = 0; k < 40; k++) sim.step();
        const maps = await sim.readMaps();           // (a paint: the textures are this paint's)
        const drops = await sim.readDroplets();
        return { R: tex.resolution, width: tex.width, height: tex.height,
          same: sim.textures() === tex,
          normal: await readTexture(sim.device, tex.normal, 4),
          surface: await readTexture(sim.device, tex.surface, 8),
          drops: await readTexture(sim.device, tex.drops, 16),
          normals: await readTexture(sim.device, tex.normals, 8),
          maps: { coverage: Array.from(maps.coverage), height: Array.from(maps.height),
                  normal: Array.from(maps.normal), wetness: Array.from(maps.wetness) },
          slots: { n: drops.n, phase: drops.phase, position: drops.position, mass: drops.mass,
                   face: drops.face },
          frame: sim.frame() };
    }""", [f"{url}/body/tex-bunny.web.glb", capacity])
    R = got["R"]
    assert got["same"] and R == 64
    assert got["width"] == min(capacity, 1024) and got["height"] == -(-capacity // 1024)
    m = {k: np.asarray(v, np.float64) for k, v in got["maps"].items()}
    nt = np.asarray(got["normal"], np.uint8).reshape(R * R, 4).astype(float)
    want = np.clip(0.5 * m["normal"].reshape(R * R, 3) + 0.5, 0, 1) * 255
    assert np.abs(nt[:, :3] - want).max() <= 1.0, np.abs(nt[:, :3] - want).max()
    assert (nt[:, 3] == 255).all()
    st = np.frombuffer(bytes(got["surface"]), np.float16).reshape(R * R, 4).astype(np.float64)
    for c, (key, scale) in enumerate((("coverage", 1.0), ("height", 1000.0), ("wetness", 1.0))):
        w = m[key] * scale
        assert np.all(np.abs(st[:, c] - w) <= np.abs(w) * 2.0 ** -11 + 6e-8), key
    assert (st[:, 3] == 1).all()
    assert (m["coverage"] > 0).sum() > 5 and m["height"].max() > 1e-4   # (drops are drawn)
    dt = np.frombuffer(bytes(got["drops"]), np.float32).reshape(-1, 4)
    s = got["slots"]
    n, phase = s["n"], np.asarray(s["phase"])
    mass, pos = np.asarray(s["mass"]), np.asarray(s["position"])
    air, on = phase == 2, phase == 1
    assert air.sum() > 10 and on.sum() > 2      # (rain in the air and on the bunny)
    Rf, o = np.asarray(got["frame"]["R"]).reshape(3, 3), np.asarray(got["frame"]["origin"])
    world = np.where(on[:, None], pos @ Rf.T + o, pos)
    np.testing.assert_allclose(dt[:n, :3], world, rtol=0, atol=2e-6)
    th = np.radians(70.0)
    cap = np.pi * (2 - 3 * np.cos(th) + np.cos(th) ** 3) / 3
    r = np.where(air, np.cbrt(3 * mass / (4 * np.pi * 1000.0)),
                 np.where(on, -np.cbrt(mass / 1000.0 / cap) * np.sin(th), 0.0))
    np.testing.assert_allclose(dt[:n, 3], r, rtol=1e-5, atol=1e-9)
    assert not dt[n:, 3].any()                  # (the slots above the high-water mark)
    # the normals texture: each surface droplet's face normal in the world (rgba16float)
    nt = np.frombuffer(bytes(got["normals"]), np.float16).reshape(-1, 4).astype(np.float64)
    atlas = _body("bunny", 64)
    fn = np.cross(*(atlas.vertices[atlas.faces[:, k]] - atlas.vertices[atlas.faces[:, 0]]
                    for k in (1, 2)))
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    face = np.asarray(s["face"])
    want = np.zeros((n, 4))
    want[on, :3] = fn[face[on]] @ Rf.T
    want[on, 3] = 1.0
    np.testing.assert_allclose(nt[:n], want, rtol=0, atol=2e-3)


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("where", [(0.5, 0.5), (0.3, 0.7)])
def test_three_webgpu_renderer_draws_the_pages_maps_on_the_model_with_no_copy(page, site,
                                                                              where):
    """dropsim-web/three's wetMaterial on the plate, drawn by three.js's WebGPURenderer on the
    simulation's device (the normal map an ExternalTexture of Simulation.textures(), no copy
    through the CPU), seen from the top with a light from +x, then -x, +z, -z: the half of the
    drop towards the light is the brighter one each time; the wet drop is glossier and darker
    than the dry plate with the material's defaults; an air droplet (airDrops) and the
    surface drop's dome (surfaceDrops) are drawn where the simulation has them, and a bad
    option is refused by name."""
    from PIL import Image
    import io

    from dropsim.io.web import write_web_body
    from dropsim.geometry import shapes
    from dropsim.geometry.atlas import bake_cached

    url, bodies = site
    size = 0.2
    write_web_body(bake_cached(shapes.plane(size=size, n=8), 256)[0], bodies, "lit-gpu")
    x, z = (where[0] - 0.5) * size, (0.5 - where[1]) * size      # plane(): u, v from x, z
    html = """<!doctype html><html><head><meta charset="utf-8"><script type="importmap">
{"imports": {"three": "/three/build/three.module.js",
             "three/webgpu": "/three/build/three.webgpu.js",
             "three/tsl": "/three/build/three.tsl.js",
             "dropsim-web": "/js/dropsim.js", "dropsim-web/three": "/js/three.js"}}
</script></head><body style="margin:0"><script type="module">
import * as THREE from "three/webgpu";
import * as D from "dropsim-web";
import { airDrops, bodyGeometry, wetMaterial } from "dropsim-web/three";
try {
const body = await D.loadBody("/body/lit-gpu.web.glb");
const sim = await D.createSimulation(body, {capacity: 16});
sim.device.lost.then((info) => console.error("lost: " + info.message));
sim.addDroplets([{uv: [__U__, __V__], mass: 4e-5}]);
sim.flush();
const errors = [];
for (const bad of [{wetness: 1}, {roughness: 2}, {darkening: NaN}]) {
  try { wetMaterial(sim, bad); } catch (e) { errors.push(e.message); }
}
try { bodyGeometry({}); } catch (e) { errors.push(e.message); }
try {
  const shared = new THREE.MeshStandardNodeMaterial();
  airDrops(sim, {material: shared});
  airDrops(sim, {material: shared});
} catch (e) { errors.push(e.message); }
const g = bodyGeometry(body);
const scene = new THREE.Scene();
const lit = wetMaterial(sim, {color: 0x808080, roughness: 0.6, wetRoughness: 0.6, darkening: 0});
const plate = new THREE.Mesh(g, lit);
scene.add(plate);
const air = airDrops(sim);
scene.add(air);
const light = new THREE.DirectionalLight(0xffffff, 3.0);
scene.add(light);
const cam = new THREE.OrthographicCamera(-0.008, 0.008, 0.008, -0.008, 0.01, 10);
cam.position.set(__X__, 1, __Z__);
cam.up.set(0, 0, -1);
cam.lookAt(__X__, 0, __Z__);
const r = new THREE.WebGPURenderer({device: sim.device});
r.setSize(256, 256);
await r.init();
document.body.appendChild(r.domElement);
sim.paint();
window.show = async (lx, lz, material) => {
  plate.material = material === "defaults" ? window.defaults : lit;
  light.position.set(__X__ + lx, 0.7, __Z__ + lz);
  r.render(scene, cam);
  await sim.device.queue.onSubmittedWorkDone();
};
window.defaults = wetMaterial(sim, {color: 0x808080});
window.sim = sim;
window.scene = scene;
window.errors = errors;
window.done = true;
} catch (e) { window.failed = String(e && e.stack || e); }
</script></body></html>"""
    for key, value in (("__U__", where[0]), ("__V__", where[1]), ("__X__", x), ("__Z__", z)):
        html = html.replace(key, repr(float(value)))
    (bodies / "lit-gpu.html").write_text(html)
    pg = page.context.browser.new_page(viewport={"width": 256, "height": 256})
    errors, said = [], []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.on("console", lambda m: said.append(m.text) if m.type in ("error", "warning") else None)
    pg.goto(f"{url}/body/lit-gpu.html", timeout=120000)
    pg.wait_for_function("() => window.done || window.failed", timeout=90000)
    assert pg.evaluate("() => window.failed || null") is None, pg.evaluate("() => window.failed")
    refused = pg.evaluate("() => window.errors")
    assert len(refused) == 5 and "unknown option 'wetness'" in refused[0], refused
    assert "roughness=2" in refused[1] and "darkening=NaN" in refused[2], refused
    assert "give a body from loadBody" in refused[3], refused
    assert "already places the instances of airDrops" in refused[4], refused

    def shot(lx, lz, material="lit"):
        try:
            pg.evaluate(f"async () => window.show({lx}, {lz}, {material!r})")
        except Exception as e:
            raise AssertionError(f"{e}; the page said {said[-8:]}") from None
        return np.asarray(Image.open(io.BytesIO(pg.screenshot())).convert("RGB"), float)

    yy, xx = np.mgrid[0:256, 0:256] - 127.5
    disc = np.hypot(xx, yy) < 60                     # (the drop's footprint: ~80 px across)
    for lx, lz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        img = shot(lx, lz).mean(axis=2)
        # image right = +x, image down = +z (the camera's up is -z)
        toward = ((xx * lx + yy * lz) > 5) & disc
        away = ((xx * lx + yy * lz) < -5) & disc
        assert img[toward].mean() > img[away].mean() + 10, (lx, lz, img[toward].mean(),
                                                            img[away].mean())
    # the defaults: the drop (wet) differs from the dry plate far from it
    img = shot(0, 0, "defaults").mean(axis=2)
    far = np.hypot(xx, yy) > 115
    centre = np.hypot(xx, yy) < 8
    assert abs(img[centre].mean() - img[far].mean()) > 5, (img[centre].mean(), img[far].mean())
    # an air droplet over the plate, up and right in the view: drawn where the simulation
    # has it (its sphere's radius, 0.78 mm for 2 mg: 12 px), nothing changes far from it
    before = shot(0, -1)
    at = pg.evaluate("""async ([x, z]) => {
        window.sim.addDrops({positions: [[x, 0.004, z]], mass: 2e-6});
        window.sim.step(1e-4);
        window.sim.paint();
        const d = await window.sim.readDroplets();
        return d.phase.map((p, i) => (p === D.PHASE.AIR ? d.position[i] : null)).filter(Boolean);
    }""".replace("D.PHASE.AIR", "2"), [x + 0.0055, z - 0.0055])
    assert len(at) == 1, at
    after = shot(0, -1)
    px, py = 127.5 + (at[0][0] - x) / 0.008 * 128, 127.5 + (at[0][2] - z) / 0.008 * 128
    dist = np.hypot(xx - (px - 127.5), yy - (py - 127.5))
    change = np.abs(after - before).max(axis=2)
    assert change[dist < 8].mean() > 20, change[dist < 8].mean()
    assert change[dist > 20].max() < 3, change[dist > 20].max()
    # surfaceDrops: the surface drop's dome (4e-5 kg at 90 degrees: a contact radius of
    # 2.67 mm, 43 px) over its place, nothing beyond it
    pg.evaluate("""async () => {
        const { surfaceDrops } = await import("dropsim-web/three");
        window.scene.add(surfaceDrops(window.sim));
    }""")
    domes = shot(0, -1)
    change = np.abs(domes - after).max(axis=2)
    r = np.hypot(xx, yy)
    assert change[r < 30].mean() > 10, change[r < 30].mean()
    assert change[(r > 50) & (dist > 20)].max() < 3, change[(r > 50) & (dist > 20)].max()
    assert not errors, errors
    pg.close()


@browser_only
def test_simulations_share_a_device_and_its_compiled_programs_until_it_is_destroyed(page,
                                                                                    site):
    """createSimulation without a device: the simulations share one device and the programs
    compiled on it once (the same pipeline objects), each with its own pool; one made with
    its own device compiles its own; after the shared device is destroyed, the next
    simulation gets a new one and runs (a step, its droplets read back)."""
    from dropsim.io.web import write_web_body

    url, bodies = site
    write_web_body(_body("plane", 16), bodies, "shared")
    r = page.evaluate("""async (url) => {
        const body = await D.loadBody(url);
        const a = await D.createSimulation(body, {capacity: 64});
        const b = await D.createSimulation(body, {capacity: 128});
        a.addDroplets([{uv: [0.5, 0.5], mass: 1e-5}]);
        a.step();
        const na = (await a.readDroplets()).n, nb = (await b.readDroplets()).n;
        const adapter = await navigator.gpu.requestAdapter();
        const own = await adapter.requestDevice({requiredLimits: {maxStorageBuffersPerShaderStage: 10}});
        const c = await D.createSimulation(body, {capacity: 64, device: own});
        a.device.destroy();
        const d = await D.createSimulation(body, {capacity: 64});
        d.addDroplets([{uv: [0.4, 0.6], mass: 2e-5}]);
        d.step();
        const dd = await d.readDroplets();
        own.destroy();
        return {sameDevice: a.device === b.device, samePrograms: a.programs === b.programs,
                na, nb, ownDevice: c.device === own, ownPrograms: c.programs !== a.programs,
                newDevice: d.device !== a.device, newPrograms: d.programs !== a.programs,
                dn: dd.n, dmass: dd.mass[0]};
    }""", f"/body/shared.web.glb")
    assert r["sameDevice"] and r["samePrograms"] and (r["na"], r["nb"]) == (1, 0), r
    assert r["ownDevice"] and r["ownPrograms"], r
    assert r["newDevice"] and r["newPrograms"] and r["dn"] == 1, r
    assert r["dmass"] == pytest.approx(2e-5, rel=1e-6)
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_the_web_example_rains_on_the_bunny_in_the_page(page, site):
    """examples/web/index.html as the README serves it (from the repository's root): the page
    simulates rain on the bunny itself and three.js's WebGPURenderer draws the bunny (the
    droplets' material) over the background."""
    from PIL import Image
    import io

    from dropsim.io.web import write_web_body

    url, bodies = site
    write_web_body(_body("bunny", 64), bodies, "example-bunny")
    pg = page.context.browser.new_page(viewport={"width": 640, "height": 480})
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(f"{url}/examples/web/index.html?body=/body/example-bunny.web.glb&rain=80",
            timeout=120000)
    pg.wait_for_function("() => window.example && (window.example.drops > 10 || "
                         "window.example.error)", timeout=90000)
    assert pg.evaluate("() => window.example.error") is None
    assert pg.evaluate("() => window.example.steps") > 0
    assert "drops on it" in pg.text_content("#info")
    assert pg.evaluate("() => window.example.frames") > 0
    img = np.asarray(Image.open(io.BytesIO(pg.screenshot())).convert("RGB"), float)
    background = np.array([0x15, 0x18, 0x1c], float)
    assert (np.abs(img - background).max(axis=2) > 30).mean() > 0.05   # (the bunny, lit)
    assert not errors, errors
    pg.close()


@browser_only
@pytest.mark.slow
def test_the_pane_example_rains_onto_the_glass_draws_lenses_and_its_controls_reach_the_physics(
        page, site):
    """examples/web/pane.html as the README serves it: rain blown onto a tilted pane lands on
    it; the drops are drawn as clear, refracting water (they change the street seen through
    them, and not into one flat colour); each slider, moved as a user moves it, sets the
    simulation's control (rain, wind, tilt, spin, contact angle); a bad value is refused with
    the page's message and the run goes on."""
    import io

    from PIL import Image

    from dropsim.io.web import write_web_body

    url, bodies = site
    write_web_body(_plate(0.6), bodies, "example-pane")
    pg = page.context.browser.new_page(viewport={"width": 480, "height": 360})
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(f"{url}/examples/web/pane.html?body=/body/example-pane.web.glb&rain=40&wind=5",
            timeout=120000)
    pg.wait_for_function("() => window.example && (window.example.drops > 15 || "
                         "window.example.error)", timeout=90000)
    assert pg.evaluate("() => window.example.error") is None
    state = pg.evaluate("() => ({tilt: window.example.sim.tilt, wind: "
                        "window.example.sim.environment.wind, rains: window.example.sim.rains.length})")
    assert state == {"tilt": [80, 0], "wind": [0, 0, -5], "rains": 1}

    def move(key, value):                   # a slider, as a user moves it: value, then change
        pg.evaluate(f"() => {{ const s = document.getElementById('{key}'); s.value = {value}; "
                    "s.dispatchEvent(new Event('change')); }")

    move("rain", 0)                         # (the drops there are enough for the pictures)
    assert pg.evaluate("() => window.example.sim.rains.length") == 0
    # the lenses: the frame with the drops against the same frame without them

    def shot(change):
        n = pg.evaluate(f"() => {{ {change}; return window.example.frames; }}")
        pg.wait_for_function(f"() => window.example.frames > {n + 1}", timeout=30000)
        return np.asarray(Image.open(io.BytesIO(pg.screenshot())).convert("RGB")).astype(int)

    with_drops = shot("window.example.layers.air.visible = false")
    without = shot("window.example.layers.drops.visible = false")
    pg.evaluate("() => { window.example.layers.drops.visible = true; "
                "window.example.layers.air.visible = true; }")
    changed = np.abs(with_drops - without).sum(-1) > 30
    assert changed.sum() > 40, changed.sum()                     # the drops are drawn
    assert with_drops[changed].std(0).max() > 12                  # ... not as one flat colour
    assert pg.evaluate("() => window.example.dropMaterial.transmission") == 1.0
    for key, value in (("tilt", 60), ("angle", 40), ("wind", 2), ("spin", 0.5), ("rain", 25)):
        move(key, value)
    state = pg.evaluate("() => { const s = window.example.sim; return {tilt: s.tilt, angle: "
                        "s.material.contact_angle, wind: s.environment.wind, spin: s.spin, "
                        "rain: s.rains.map((r) => r.p.intensity)}; }")
    assert state == {"tilt": [60, 0], "angle": 40, "wind": [0, 0, -2], "spin": [0, 0.5, 0],
                     "rain": [25]}
    move("rain", 0)
    # a value the physics refuses: the page says why and goes on stepping
    pg.evaluate("() => { const s = document.getElementById('angle'); s.min = 0; s.value = 0; "
                "s.dispatchEvent(new Event('change')); }")
    msg = pg.evaluate("() => window.example.error")
    assert msg and "contact_angle" in msg, msg
    assert pg.evaluate("() => window.example.sim.material.contact_angle") == 40
    steps = pg.evaluate("() => window.example.steps")
    pg.wait_for_function(f"() => window.example.steps > {steps}", timeout=30000)
    assert not errors, errors
    pg.close()


@browser_only
@pytest.mark.slow
def test_heat_and_flow_textures_in_the_page_are_the_python_webgpu_engines(page, site):
    """A level plate with a heated zone (a gradient image) and a flow texture (the air
    per unit free-stream speed: +x on one half, -z on the other) under air coming straight
    down at it, set through the page's setHeat and setFlow, 10 steps: each drop's mass and
    velocity are those of Scene(device="wgpu") with set_heat and set_flow (the same program:
    masses within 1e-9 kg of 2e-5, velocities within 1e-4 m/s), the hot drops lost mass and
    every drop moves along its texel's air; a bad image or texture is refused with the
    Python engine's words and the simulation goes on; null removes them."""
    from dropsim.io.web import write_web_body
    from dropsim.params import Environment

    url, bodies = site
    atlas = _body("plane", 64)
    name = write_web_body(atlas, bodies, "heat-flow-plate").name
    R = 16
    heat = np.tile(np.linspace(0.0, 1.0, R, dtype=np.float32), (R, 1))
    flow = np.zeros((R, R, 3), np.float32)
    flow[:, : R // 2] = [1.5, 0.0, 0.0]
    flow[:, R // 2:] = [0.0, 0.0, -1.0]
    faces, uv, mass = _droplets(atlas, 60, 8, 2e-5, 2e-5)
    material = {"pinning": 0.0, "mu_static": 0.0, "mu_kinetic": 0.0, "beta": 0.0}
    env = {"wind": [0.0, -12.0, 0.0], "lift_ratio": 0.0}
    drops = [{"uv": [float(a), float(b)], "mass": float(m), "face": int(f)}
             for f, (a, b), m in zip(faces, uv, mass)]
    r = page.evaluate("""async ([url, drops, material, env, heat, flow]) => {
        const sim = await D.createSimulation(await D.loadBody(url),
            {capacity: 256, material, environment: env, surface: {coalescence: false}});
        const errors = [];
        const cases = [
            ["setHeat", [[[0, 1], [1]], 1e-4]],
            ["setHeat", [[[0, 2], [1, 1]], 1e-4]],
            ["setHeat", [[[0, 1], [1, 1]], NaN]],
            ["setFlow", [[[[0, 0]]]]],
            ["setFlow", [[[[50, 0, 0]]]]],
        ];
        for (const [f, args] of cases) {
            try { sim[f](...args); errors.push(null); } catch (e) { errors.push(String(e.message)); }
        }
        sim.setHeat(heat, 1e-4);
        sim.setFlow(flow);
        sim.addDroplets(drops);
        for (let k = 0; k < 10; k++) sim.step(1e-3);
        const end = await sim.readDroplets();
        sim.setHeat(null);
        sim.setFlow(null);
        sim.step(1e-3);
        return {end, errors, after: await sim.readDroplets()};
    }""", [f"/body/{name}", drops, material, env, heat.tolist(), flow.tolist()])
    e = r["errors"]
    assert e[0] and "heat image of rows of different lengths: give a square (R, R)" in e[0], e
    assert e[1] and "must be finite and in [0, 1]" in e[1], e
    assert e[2] and "heat rate=nan" in e[2], e
    assert e[3] and "flow texture of shape (1, 1, 2): give a square (R, R, 3)" in e[3], e
    assert e[4] and "at most a few times it" in e[4], e
    sc, b = _scene(atlas, (0.0, 0.0, 0.0), material, {})
    sc.environment = Environment(**env)
    sc.set_heat(b, heat, 1e-4)
    sc.set_flow(b, flow)
    slots = sc.add_droplets_on_faces(b, faces, uv, mass)
    for _ in range(10):
        sc.step(1e-3)
    end = r["end"]
    ids = np.array(end["id"])
    k = np.argsort(ids)
    m_web, v_web = np.array(end["mass"])[k], np.array(end["velocity"])[k]
    d = sc.droplets()
    kk = np.argsort(d["id"])
    m_py, v_py = d["mass"][kk], d["velocity"][kk]
    assert len(m_web) == len(m_py) == 60
    assert (m_py < 2e-5).mean() > 0.8                    # the heat took some
    np.testing.assert_allclose(m_web, m_py, atol=1e-9)
    np.testing.assert_allclose(v_web, v_py, atol=1e-4)
    assert np.abs(v_py).max() > 0.05                     # the flow moved them
    u = np.array(end["uv"])[k][:, 0]
    assert (v_web[u < 0.45][:, 0] > 0).all() and (v_web[u > 0.55][:, 2] < 0).all()
    after = np.array(r["after"]["mass"])[np.argsort(np.array(r["after"]["id"]))]
    np.testing.assert_array_equal(after, m_web)          # the heat removed: no more loss
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("case", ["sector", "over the edge"])
def test_a_wiper_in_the_page_is_the_python_webgpu_engines(page, site, case):
    """The same plate, drops and wiper (the scene file's [[wipers]] keys) stepped in the page
    (addWiper: wipe.wgsl and wipe_events.wgsl on the pool it keeps on the GPU) and by
    Scene(device="wgpu"), steps of 5 ms. After 10 steps: the same drops on the plate and in
    the air, each within 1e-4 m of the other engine's, and the film in both mass budgets
    within 5e-4 of each other (float32 on two drivers: a drop at the blade is pushed every
    step, and their sin, cos and atan2 round differently). After the blade's whole way out
    (100 steps; the two drift apart by up to millimetres then) the sector is clean on both and
    both budgets are exact; "over the edge": a blade reaching past the plate's sides sheds
    drops, on both. Bad wipers are refused with the Python engine's words."""
    from dropsim.io.web import write_web_body
    from dropsim.physics.pool import SURFACE
    from dropsim.wipers import Wiper

    url, bodies = site
    atlas = _body("plane", 64)
    name = write_web_body(atlas, bodies, "wiped-plate").name
    faces, uv, mass = _droplets(atlas, 300, 12, 1e-7, 4e-6)
    material = {"pinning": 1.0, "mu_static": 0.3}
    wiper = ({"pivot": [0.0, 0.0, 0.2], "rest": [1.0, 0.0, 0.0], "arm": 0.28, "blade": 0.3,
              "period": 1.0, "sweep": 150.0} if case == "sector" else
             {"pivot": [0.2, 0.0, 0.0], "rest": [0.0, 0.0, -1.0], "arm": 0.35, "blade": 0.3,
              "period": 1.0, "sweep": -150.0})
    drops = [{"uv": [float(a), float(b)], "mass": float(m), "face": int(f)}
             for f, (a, b), m in zip(faces, uv, mass)]
    r = page.evaluate("""async ([url, drops, material, wiper]) => {
        const sim = await D.createSimulation(await D.loadBody(url),
            {capacity: 1024, material, surface: {coalescence: false}});
        const errors = [];
        for (const bad of [{...wiper, sweep: 0}, {...wiper, blade: 1.0}, {...wiper, rest: [0, 1, 0]},
                           {...wiper, pivot: [5, 0, 5]}, {...wiper, colour: 1},
                           {...wiper, pivot: [NaN, 0, 0]}]) {
            try { sim.addWiper(bad); errors.push(null); } catch (e) { errors.push(String(e.message)); }
        }
        sim.addWiper(wiper);
        sim.addDroplets(drops);
        for (let k = 0; k < 10; k++) sim.step(5e-3);
        const early = {end: await sim.readDroplets(), budget: await sim.massBudget()};
        for (let k = 10; k < 100; k++) sim.step(5e-3);
        return {early, end: await sim.readDroplets(), budget: await sim.massBudget(), errors,
                n: sim.wipers.length};
    }""", [f"/body/{name}", drops, material, wiper])
    e = r["errors"]
    assert r["n"] == 1 and all(e), e
    assert "Wiper.sweep=0: must not be 0" in e[0]
    assert "Wiper.blade=1" in e[1] and "must be at most 2 arm" in e[1]
    assert "lies along the axis" in e[2]
    assert "never meets the body" in e[3]
    assert "colour" in e[4]
    assert "Wiper.pivot=" in e[5]
    w = Wiper(body=0, **{k: tuple(v) if isinstance(v, list) else v for k, v in wiper.items()})
    sc, b = _scene(atlas, (0.0, 0.0, 0.0), material, {})
    sc.add_wiper(w)
    sc.add_droplets_on_faces(b, faces, uv, mass)

    def live(d, ids):
        keep = np.asarray(ids) >= 0
        k = np.argsort(np.asarray(ids)[keep])
        return {f: np.asarray(d[f])[keep][k] for f in ("id", "phase", "position", "mass")}

    for _ in range(10):
        sc.step(5e-3)
    web, py = live(r["early"]["end"], r["early"]["end"]["id"]), live(sc.droplets(),
                                                                      sc.droplets()["id"])
    np.testing.assert_array_equal(web["id"], py["id"])
    np.testing.assert_array_equal(web["phase"], py["phase"])
    on = py["phase"] == SURFACE
    np.testing.assert_allclose(web["position"][on], py["position"][on], atol=1e-4)
    f_web, f_py = r["early"]["budget"]["film"], sc.mass_budget()["film"]
    assert f_py > 0 and abs(f_web - f_py) <= 5e-4 * f_py, (f_web, f_py)
    for _ in range(90):
        sc.step(5e-3)
    lo, hi = w.radii
    bw = sc.wipers[0]
    for d in (live(r["end"], r["end"]["id"]), live(sc.droplets(), sc.droplets()["id"])):
        rel = d["position"].astype(float) - np.asarray(w.pivot)
        rad = np.hypot(rel[:, 0], rel[:, 2])
        ang = np.degrees(np.arctan2(rel @ bw.e2, rel @ bw.e1)) * np.sign(w.sweep)
        sel = ((d["phase"] == SURFACE) & (rad > lo + 0.01) & (rad < hi - 0.01) & (ang > 10)
               & (ang < 140))
        assert d["mass"][sel].sum() == 0.0, d["mass"][sel].sum()
    if case == "over the edge":
        assert sc.counts()["detached_total"] > 3
        assert r["budget"]["detached"] > 3                   # shed in the page too
    bud, mb = r["budget"], sc.mass_budget()
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"], bud
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * mb["added"], mb
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("case", ["tilted plate, swept", "bunny, every 2nd step, not swept",
                                  "steep plate, fast drops"])
def test_drops_merge_in_the_page_as_in_the_python_webgpu_engine(page, site, case):
    """Coalescence in the page (coalesce_*.wgsl, the grid and the page's own
    coalesce_setup.wgsl and coalesce_free.wgsl, nothing read back) against Scene(device="wgpu")
    on crowded drops: after the first search the same slots are merged away (float32 on two
    drivers: at most 1 % of the pairs near the merge distance may go the other way) and each
    keeper holds the same mass (float32 sums: 1e-6) at the same place (1e-5 m); after 12
    steps the merge counts agree within 3 %, both budgets are exact and the merged-away slots
    are back on the free stack (new drops fill them)."""
    from dropsim.io.web import write_web_body
    from dropsim.physics.pool import EV_MERGED, FREE, SURFACE

    url, bodies = site
    if case.startswith("bunny"):
        atlas, rotate = _body("bunny", 64), (0.0, 0.0, 0.0)
        surface = {"coalescence": True, "coalesce_every": 2, "swept_merge": False}
        material = {"pinning": 0.0}
        faces, uv, mass = _droplets(atlas, 1500, 21, 1e-6, 3e-5)
    else:
        atlas = _body("plane", 64)
        rotate = (30.0, 0.0, 12.0) if case.startswith("tilted") else (75.0, 0.0, 5.0)
        surface = {"coalescence": True}
        material = ({"pinning": 0.3, "mu_kinetic": 0.05} if case.startswith("tilted") else
                    {"pinning": 0.0, "mu_kinetic": 0.0, "contact_angle": 100.0})
        rng = np.random.default_rng(22)
        uv = rng.uniform(0.45, 0.55, (600, 2))
        mass = rng.uniform(2e-7, 4e-5, 600)
        faces = None
    sc, b = _scene(atlas, rotate, material, surface)
    if faces is None:
        slots = sc.add_droplets(b, uv, mass)
        faces = sc.pool.face.numpy()[slots].copy()
        uv = sc.pool.uv.numpy()[slots].astype(float)
    else:
        sc.add_droplets_on_faces(b, faces, uv, mass)
    n = len(mass)
    name = write_web_body(atlas, bodies, "merge-" + case.split(",")[0].replace(" ", "-")).name
    drops = [{"uv": [float(a), float(c)], "mass": float(m), "face": int(f)}
             for f, (a, c), m in zip(faces, uv, mass)]
    r = page.evaluate("""async ([url, drops, opts]) => {
        const sim = await D.createSimulation(await D.loadBody(url), {capacity: 4096, ...opts});
        sim.addDroplets(drops);
        sim.step();
        const first = {end: await sim.readDroplets(), budget: await sim.massBudget()};
        for (let k = 1; k < 12; k++) sim.step();
        const late = {end: await sim.readDroplets(), budget: await sim.massBudget()};
        sim.addDroplets(drops.slice(0, 50));
        sim.flush();
        return {first, late, refill: await sim.massBudget()};
    }""", [f"/body/{name}", drops, {"rotate": list(rotate), "material": material,
                                    "surface": surface}])
    sc.step(1 / 60)
    pool = sc.pool
    gone_py = pool.phase.numpy()[:n] == FREE
    first = r["first"]["end"]
    gone_web = np.array(first["phase"][:n]) == FREE
    merged_py = int(pool.events.numpy()[EV_MERGED])
    assert merged_py >= 20, merged_py
    assert r["first"]["budget"]["merged"] == gone_web.sum() > 0
    assert (gone_py != gone_web).sum() <= 0.01 * n + 1, (gone_py.sum(), gone_web.sum())
    keep = (pool.phase.numpy()[:n] == SURFACE) & (np.array(first["phase"][:n]) == SURFACE)
    m_web, m_py = np.array(first["mass"][:n]), pool.mass.numpy()[:n]
    close = np.abs(m_web[keep] - m_py[keep]) <= 1e-6 * m_py[keep]
    assert close.mean() >= 0.98, close.mean()
    grew = keep & (m_py > mass * (1 + 1e-6))              # the keepers of a merge
    assert grew.sum() >= 10
    d = np.linalg.norm(np.array(first["position"])[:n] - pool.position.numpy()[:n], axis=1)
    assert np.quantile(d[grew], 0.98) <= 1e-5, np.sort(d[grew])[-5:]
    for _ in range(11):
        sc.step(1 / 60)
    late = r["late"]["budget"]
    merged_py = int(pool.events.numpy()[EV_MERGED])
    assert abs(late["merged"] - merged_py) <= 0.03 * merged_py + 1, (late["merged"], merged_py)
    for bud in (r["first"]["budget"], late, r["refill"]):
        assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"], bud
    mb = sc.mass_budget()
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * mb["added"]
    # every slot merged away is on the free stack: 50 new drops take freed slots, not new ones
    assert late["free_slots"] >= late["merged"] >= 50
    assert r["refill"]["high_water"] == late["high_water"]
    assert r["refill"]["free_slots"] == late["free_slots"] - 50
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("case", ["tilted plate", "bunny, with merging"])
def test_trails_in_the_page_are_the_python_webgpu_engines(page, site, case):
    """Sliding drops lay trails in the page (trails.wgsl's places; the requests gathered, the
    slots taken and the mass moved on the GPU: trail_gather, trail_lay, emit_commit) as
    Scene(device="wgpu") lays them: on a tilted plate, 20 frames, coalescence off, the same
    number of trail droplets (within 2 %: float32 on two drivers), 98 % of the Python
    engine's within 1e-5 m of one of the page's and with its mass (1e-5), each trail
    droplet flagged TRAIL and numbered from 2^30, the droplets that laid them as light as in
    Python (1e-5); on the bunny with merging on and too small a pool, trails laid, merged
    and refused, the counts within 10 %. Both budgets are exact."""
    from dropsim.io.web import write_web_body
    from dropsim.physics.pool import SURFACE, TRAIL

    url, bodies = site
    if case == "tilted plate":
        atlas, rotate, frames = _body("plane", 64), (35.0, 0.0, 10.0), 20
        surface = {"coalescence": False, "trail_subdivision": 2}
        material = {"pinning": 0.1, "mu_kinetic": 0.05, "contact_angle": 80.0}
        faces, uv, mass = _droplets(atlas, 300, 31, 5e-6, 4e-5)
        capacity = 8192                  # (room for every trail droplet: 4,600-odd)
    else:
        atlas, rotate, frames = _body("bunny", 64), (0.0, 0.0, 0.0), 15
        surface = {"coalescence": True, "trail_subdivision": 1}
        material = {"pinning": 0.0}
        faces, uv, mass = _droplets(atlas, 400, 32, 5e-6, 4e-5)
        capacity = 1024                  # (too few: trail droplets are refused)
    n = len(mass)
    name = write_web_body(atlas, bodies, "trails-" + case.split(",")[0].replace(" ", "-")).name
    sc, b = _scene(atlas, rotate, material, surface, capacity=capacity)
    sc.add_droplets_on_faces(b, faces, uv, mass)
    drops = [{"uv": [float(a), float(c)], "mass": float(m), "face": int(f)}
             for f, (a, c), m in zip(faces, uv, mass)]
    r = page.evaluate("""async ([url, drops, opts, frames]) => {
        const sim = await D.createSimulation(await D.loadBody(url), opts);
        sim.addDroplets(drops);
        for (let k = 0; k < frames; k++) sim.step();
        sim.textures();                   // (a paint reads the GPU's high-water mark back)
        sim.paint();
        for (let i = 0; i < 200 && (sim._hwPending || sim._hwSeen === undefined); i++) {
          await new Promise((done) => setTimeout(done, 10));
        }
        return {end: await sim.readDroplets(), budget: await sim.massBudget(),
                drawn: sim.drawnSlots};
    }""", [f"/body/{name}", drops, {"rotate": list(rotate), "material": material,
                                    "surface": surface, "capacity": capacity}, frames])
    for _ in range(frames):
        sc.step(1 / 60)
    d = sc.droplets()
    end = r["end"]
    ph, fl = np.array(end["phase"]), np.array(end["flags"])
    ids = np.array(end["id"])
    web_trail = (ph == SURFACE) & ((fl & TRAIL) != 0) & (ids >= 2 ** 30)
    py_trail = (d["phase"] == SURFACE) & (d["id"] >= n)
    nw, npy = int(web_trail.sum()), int(py_trail.sum())
    bud = r["budget"]
    assert npy >= 30 and nw >= 30, (nw, npy)
    assert bud["trail_drops"] >= nw
    # (what a renderer draws of textures().drops: every slot in use, not the whole pool)
    assert bud["high_water"] <= r["drawn"] <= min(capacity, bud["high_water"] + 256), r["drawn"]
    over = int(sc.pool.overflow.numpy()[0])
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"], bud
    mb = sc.mass_budget()
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * mb["added"]
    if case != "tilted plate":
        # (which requests find the last free slots is the order of the GPU's atomics here,
        # slot order in Python: the counts, not the droplets, compare)
        assert bud["merged"] > 0 and abs(nw - npy) <= 0.1 * npy, (nw, npy)
        assert over > 50 and abs(bud["trail_overflow"] - over) <= 0.1 * over, \
            (bud["trail_overflow"], over)
        assert not page.errors, page.errors
        return
    assert over == 0 and bud["trail_overflow"] == 0
    assert abs(nw - npy) <= 0.02 * npy + 1, (nw, npy)
    assert ((fl[ids >= 2 ** 30] & TRAIL) != 0).all()
    pw = np.array(end["position"])[web_trail]
    mw = np.array(end["mass"])[web_trail]
    pp, mp = d["position"][py_trail], d["mass"][py_trail]
    dist = np.linalg.norm(pp[:, None, :] - pw[None, :, :], axis=-1)
    near = dist.argmin(1)
    ok = (dist.min(1) <= 1e-5) & (np.abs(mw[near] - mp) <= 1e-5 * mp)
    assert ok.mean() >= 0.98, (ok.mean(), np.sort(dist.min(1))[-5:])
    # the droplets that laid them lost what they laid
    m_py = {int(i): m for i, m in zip(d["id"], d["mass"]) if i < n}
    m_web = {int(i): m for i, m in zip(ids, end["mass"]) if 0 <= i < n}
    both = sorted(set(m_py) & set(m_web))
    assert len(both) >= 0.98 * len(m_py)
    a, w = np.array([m_py[i] for i in both]), np.array([m_web[i] for i in both])
    assert (np.abs(w - a) <= 1e-5 * a).mean() >= 0.98
    assert (a < mass[both] * (1 - 1e-6)).sum() >= 20
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_the_pages_wetness_is_the_python_webgpu_engines(page, site):
    """Drops sliding down a tilted plate, a paint every frame for 8 frames, in the page
    (wet_age, strokes, wet_over on its GPU pool) and by Scene(device="wgpu") with its painter
    (maps backend wgpu): the same wetness, within 1e-4 (all but 0.2 % of the texels: where a
    drop's place differs in the last bits, its stroke's edge moves a texel; equal when
    written), with wet streaks behind the drops that their coverage no longer covers; with a
    half-life of 0.05 s instead of 2 s the streaks hold less than 0.8 times the water, on
    both."""
    from dropsim.io.web import write_web_body
    from dropsim.maps.painter import Painter
    from dropsim.params import MapParams

    url, bodies = site
    atlas = _body("plane", 64)
    rotate = (40.0, 0.0, 10.0)
    material = {"pinning": 0.1, "mu_kinetic": 0.05, "contact_angle": 80.0}
    faces, uv, mass = _droplets(atlas, 80, 41, 5e-6, 3e-5)
    name = write_web_body(atlas, bodies, "wet-plate").name
    drops = [{"uv": [float(a), float(c)], "mass": float(m), "face": int(f)}
             for f, (a, c), m in zip(faces, uv, mass)]
    R = atlas.resolution
    held = {}
    for half_life in (2.0, 0.05):
        maps = {"bridge": False, "wetness_half_life": half_life}
        r = page.evaluate("""async ([url, drops, opts]) => {
            const sim = await D.createSimulation(await D.loadBody(url), {capacity: 256, ...opts});
            sim.addDroplets(drops);
            sim.flush();
            sim.paint();
            for (let k = 0; k < 8; k++) { sim.step(); sim.paint(); }
            const m = await sim.readMaps();
            return {W: Array.from(m.wetness)};
        }""", [f"/body/{name}", drops, {"rotate": list(rotate), "material": material,
                                        "surface": {"coalescence": False}, "maps": maps}])
        sc, b = _scene(atlas, rotate, material, {}, capacity=256)
        sc.add_droplets_on_faces(b, faces, uv, mass)
        pa = Painter.for_body(sc, b, MapParams(backend="wgpu", **maps))
        pa.paint(0.0)
        for _ in range(8):
            sc.step(1 / 60)
            fm = pa.paint(1 / 60)
        # (the page's readMaps paints once more, no time after: the same wetness)
        Ww = np.array(r["W"], np.float32).reshape(R, R)
        W = fm.wetness
        streak = (W > 0.05) & (fm.coverage == 0)
        assert streak.sum() > 100, streak.sum()
        d = np.abs(Ww - W)
        assert np.quantile(d, 0.998) <= 1e-4, np.sort(d.reshape(-1))[-8:]
        held[half_life] = (float(W[streak].sum()), float(Ww[streak].sum()))
    for k in (0, 1):      # (0.73 when written: the drops speed up, so the fresh strokes,
        assert held[0.05][k] < 0.8 * held[2.0][k], held     # the least faded, are the longest)
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_a_wipers_blade_dries_the_pages_wetness_as_the_python_webgpu_engines(page, site):
    """A wet plate (1,500 drops on a heated plate: they evaporate within 0.2 s and leave their
    wetness, fading with a half-life of 100 s), then a wiper's stroke from 0.2 s, a paint every
    25 ms to 0.45 s (the blade 75 degrees out), in the page (wipe_wet.wgsl over the texels of the blade's band) and by
    Scene(device="wgpu") with its painter (maps/wipe.py's TexelWipe): the same wetness within
    1e-4 on 99 % of the texels whose centres are on the plate (the page lists those; the bake
    also counts texels half a texel beyond an edge); where the blade passed, the wetness is
    down to its faint streaks (at most ``streaks``, some of them above 0: the same texels and
    values on both), the band ahead of it still wet."""
    from dropsim.io.web import write_web_body
    from dropsim.maps.painter import Painter
    from dropsim.maps.wipe import about_pivot
    from dropsim.params import MapParams
    from dropsim.wipers import Wiper, _frame, wiper_angle

    url, bodies = site
    atlas = _body("plane", 128)
    name = write_web_body(atlas, bodies, "wiped-wet").name
    faces, uv, mass = _droplets(atlas, 1500, 13, 1e-5, 4e-5)
    material = {"pinning": 1.0, "mu_static": 0.3}
    wiper = {"pivot": [0.0, 0.0, 0.2], "rest": [1.0, 0.0, 0.0], "arm": 0.28, "blade": 0.3,
             "period": 1.0, "sweep": 150.0, "streaks": 0.3, "start": 0.2}
    maps = {"bridge": False, "wetness_half_life": 100.0}
    heat = np.ones((4, 4)).tolist()
    drops = [{"uv": [float(a), float(b)], "mass": float(m), "face": int(f)}
             for f, (a, b), m in zip(faces, uv, mass)]
    frames, per = 18, 5                          # (a paint every 5 steps of 5 ms)
    r = page.evaluate("""async ([url, drops, material, wiper, maps, heat, frames, per]) => {
        const sim = await D.createSimulation(await D.loadBody(url),
            {capacity: 2048, material, maps, surface: {coalescence: false}});
        sim.setHeat(heat, 0.3);
        sim.addWiper(wiper);
        sim.addDroplets(drops);
        sim.flush();
        sim.paint();
        let before = null;
        for (let f = 0; f < frames; f++) {
          for (let k = 0; k < per; k++) sim.step(5e-3);
          sim.paint();
          if (f === 7) before = Array.from((await sim.readMaps()).wetness);
        }
        const m = await sim.readMaps();
        const b = await sim.massBudget();
        return {before, W: Array.from(m.wetness), C: Array.from(m.coverage), t: sim.time,
                left: b.surface_count};
    }""", [f"/body/{name}", drops, material, wiper, maps, heat, frames, per])
    w = Wiper(body=0, **{k: tuple(v) if isinstance(v, list) else v for k, v in wiper.items()})
    sc, b = _scene(atlas, (0.0, 0.0, 0.0), material, {}, capacity=2048)
    sc.set_heat(b, np.ones((4, 4)), 0.3)
    sc.add_wiper(w)
    sc.add_droplets_on_faces(b, faces, uv, mass)
    pa = Painter.for_body(sc, b, MapParams(backend="wgpu", **maps))
    pa.paint(0.0, frame_time=0.0)
    for f in range(frames):
        for _ in range(per):
            sc.step(5e-3)
        fm = pa.paint(per * 5e-3, frame_time=sc.time)
        if f == 7:
            pa.paint(0.0, frame_time=sc.time)    # (the page's readMaps: no time after)
    fm = pa.paint(0.0, frame_time=sc.time)
    assert r["t"] == pytest.approx(sc.time, abs=1e-9) and r["left"] == 0   # (all evaporated)
    R = atlas.resolution
    W, C = fm.wetness, fm.coverage
    Ww, before = (np.asarray(r[k], np.float32).reshape(R, R) for k in ("W", "before"))
    assert not C.any() and not np.any(r["C"])
    on = atlas.interior
    d = np.abs(Ww - W)[on]
    assert (d <= 1e-4).mean() >= 0.99, (np.sort(d)[-10:], (d > 1e-4).mean())
    # the band the blade swept (from rest to its angle now), and the band ahead of it
    axis, e1, e2 = _frame(w, (0.0, 1.0, 0.0))
    _, ra, rho = about_pivot(atlas.position.reshape(-1, 3), w.pivot, axis)
    psi = np.arctan2(ra @ e2, ra @ e1).reshape(R, R)
    rho = rho.reshape(R, R)
    lo, hi = w.arm - w.blade / 2, w.arm + w.blade / 2
    phi = wiper_angle(w, sc.time)
    band = on & (rho > lo + 0.01) & (rho < hi - 0.01)
    swept = band & (psi > 0.05) & (psi < phi - 0.05)
    ahead = band & (psi > phi + 0.2) & (psi < np.radians(150.0))
    assert swept.sum() > 100 and ahead.sum() > 100, (swept.sum(), ahead.sum())
    assert before[swept].max() > 0.5 and (before[swept] > 0.01).sum() > 20   # (wet before)
    for X in (W, Ww):
        assert X[swept].max() <= w.streaks + 1e-6
        assert (X[swept] > 0).sum() > 5               # (the streaks)
        assert X[ahead].mean() > 3 * X[swept].mean()
    assert (Ww[swept] == W[swept]).mean() >= 0.99
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("case", ["keyframes", "velocity and spin"])
def test_a_moving_body_in_the_page_is_the_python_webgpu_engines(page, site, case):
    """A plate moved by keyframes (turning 40 degrees and rising over 0.5 s: linear in the
    origin, the short way in the rotation) or driven at a constant velocity while it spins,
    in the page (its frame, velocity, acceleration and turning from central differences over
    the step, as world.py's BodyMotion gives them) and in Scene(device="wgpu") with the same
    transform (geometry/transforms.py's Keyframes, Spin): after one step every drop within
    1e-6 m of the Python engine's (the same frame terms: float32 round-off on two drivers);
    after 30 frames, the drops sliding fast on a plate that turns and speeds up, 98 % within
    1e-4 m (4e-5 when written) and on the same face, the same ones gone into the air; the
    page's frame the transform's (1e-9); bad keyframes get the scene file's words."""
    from dropsim.geometry.transforms import Keyframes, Spin
    from dropsim.io.web import write_web_body
    from dropsim.params import Material, SurfaceParams
    from dropsim.physics.pool import SURFACE
    from dropsim.scene import Scene

    url, bodies = site
    atlas = _body("plane", 64)
    material = {"pinning": 0.2, "mu_kinetic": 0.05, "contact_angle": 80.0}
    faces, uv, mass = _droplets(atlas, 300, 51, 2e-6, 3e-5)
    name = write_web_body(atlas, bodies, "moving-plate").name
    if case == "keyframes":
        keys = [{"time": 0.0, "translate": [0.0, 0.0, 0.0], "rotate": [10.0, 0.0, 0.0]},
                {"time": 0.2, "translate": [0.0, 0.05, 0.02], "rotate": [30.0, 0.0, 10.0]},
                {"time": 0.5, "translate": [0.1, 0.2, 0.0], "rotate": [50.0, 20.0, 5.0]}]
        opts = {"keyframes": keys}
        tf = Keyframes([k["time"] for k in keys], [k["translate"] for k in keys],
                       [k["rotate"] for k in keys])
    else:
        opts = {"velocity": [3.0, 0.0, 1.0], "angular_velocity": [0.0, 0.0, 2.0],
                "rotate": [20.0, 0.0, 0.0], "translate": [0.0, 0.5, 0.0]}
        tf = Spin((0.0, 0.0, 2.0), translate=(0.0, 0.5, 0.0), rotate=(20.0, 0.0, 0.0),
                  velocity=(3.0, 0.0, 1.0))
    drops = [{"uv": [float(a), float(c)], "mass": float(m), "face": int(f)}
             for f, (a, c), m in zip(faces, uv, mass)]
    bad = [{"keyframes": keys, "angular_velocity": [0, 1, 0]},
           {"keyframes": [{"time": 0}, {"time": 0}]},
           {"keyframes": [{"time": 0}, {"time": 1, "rotate": [0, 200, 0]}]},
           {"keyframes": [{"time": 0, "scale": 2}]},
           {"keyframes": keys, "velocity": [1, 0, 0]}] if case == "keyframes" else []
    r = page.evaluate("""async ([url, drops, opts, material, bad]) => {
        const body = await D.loadBody(url);
        const errors = [];
        for (const b of bad) {
            try { await D.createSimulation(body, {capacity: 8, ...b}); errors.push(null); }
            catch (e) { errors.push(String(e.message)); }
        }
        const sim = await D.createSimulation(body, {capacity: 1024, material,
            surface: {coalescence: false}, ...opts});
        sim.addDroplets(drops);
        sim.step();
        const first = await sim.readDroplets();
        for (let k = 1; k < 30; k++) sim.step();
        const frames = [0.1, 0.35, 0.7].map((t) => sim.frame(t));
        return {first, end: await sim.readDroplets(), errors, frames};
    }""", [f"/body/{name}", drops, opts, material, bad])
    sc = Scene(capacity=1024, seed=1, params=SurfaceParams(coalescence=False), device="wgpu")
    b = sc.add_body(atlas, transform=tf, material=Material(**material))
    sc.add_droplets_on_faces(b, faces, uv, mass)
    n = len(mass)
    sc.step(1 / 60)                   # (one step: the same frame terms, float32 round-off)
    d1 = np.linalg.norm(np.array(r["first"]["position"])[:n] - sc.pool.position.numpy()[:n],
                        axis=1)
    assert d1.max() <= 1e-6, np.sort(d1)[-5:]
    for _ in range(29):
        sc.step(1 / 60)
    for t, f in zip([0.1, 0.35, 0.7], r["frames"]):
        m = tf(t)
        np.testing.assert_allclose(np.array(f["R"]).reshape(3, 3), m[:3, :3], atol=1e-9)
        np.testing.assert_allclose(f["origin"], m[:3, 3], atol=1e-9)
    end = r["end"]
    on_web = np.array(end["phase"][:n]) == SURFACE
    on_py = sc.pool.phase.numpy()[:n] == SURFACE
    assert (on_web == on_py).mean() >= 0.98
    both = on_web & on_py
    assert both.sum() > 100
    d = np.linalg.norm(np.array(end["position"])[:n][both] - sc.pool.position.numpy()[:n][both],
                       axis=1)
    assert np.quantile(d, 0.98) <= 1e-4, np.sort(d)[-5:]
    assert (np.array(end["face"][:n])[both] == sc.pool.face.numpy()[:n][both]).mean() >= 0.98
    slid = np.linalg.norm(sc.pool.position.numpy()[:n][both] -
                          np.array(r["first"]["position"])[:n][both], axis=1)
    assert (slid > 1e-3).sum() > 50                      # (they ran on the moving plate)
    e = r["errors"]
    if case == "keyframes":
        assert all(e), e
        assert "give keyframes or angular_velocity, not both" in e[0]
        assert "keyframes: times must increase" in e[1]
        assert "rotate[1] turns +200 degrees" in e[2] and "under 180" in e[2]
        assert "scale" in e[3]
        assert "give keyframes or velocity, not both" in e[4]
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_a_source_in_the_page_is_the_python_engines(page, site):
    """Two sources on a tilted plate (the scene file's type = "source": one at a uv point,
    one at the surface point nearest an object-space point; SurfaceSource), 40 frames, in the
    page (addSource: the count a step from the same float64 sum and floor division, the
    droplets at the same place) and in Scene(device="wgpu"): the same number of droplets
    from each, the same mass, their places after they ran within 1e-5 m (98 %), both
    budgets exact; one that opens late and one that closes early make none outside their
    time; bad sources get the Python engine's words."""
    from dropsim.emitters import SurfaceSource
    from dropsim.geometry.transforms import rigid
    from dropsim.io.web import write_web_body
    from dropsim.params import Material, SurfaceParams
    from dropsim.physics.pool import SURFACE
    from dropsim.scene import Scene

    url, bodies = site
    atlas = _body("plane", 64)
    name = write_web_body(atlas, bodies, "source-plate").name
    material = {"pinning": 0.2, "mu_kinetic": 0.05, "contact_angle": 80.0}
    rotate = (35.0, 0.0, 0.0)
    sources = [{"uv": [0.31, 0.77], "mass_rate": 3e-5, "droplet_mass": 7e-7},
               {"point": [0.123, 0.05, -0.21], "mass_rate": 1.1e-5, "droplet_mass": 4e-7,
                "start": 0.2, "stop": 0.5}]
    bad = [{"mass_rate": 1e-5, "droplet_mass": 1e-6},
           {"uv": [0.5, 0.5], "point": [0, 0, 0]},
           {"uv": [0.5, 0.5], "mass_rate": 0},
           {"uv": [1.5, 0.5]},
           {"uv": [0.5, 0.5], "body": 3},
           {"uv": [0.5, 0.5], "colour": 1}]
    r = page.evaluate("""async ([url, sources, material, rotate, bad]) => {
        const sim = await D.createSimulation(await D.loadBody(url), {capacity: 1024,
            material, rotate, surface: {coalescence: false}});
        const errors = [];
        for (const b of bad) {
            try { sim.addSource(b); errors.push(null); } catch (e) { errors.push(String(e.message)); }
        }
        const made = sources.map((s) => sim.addSource(s));
        for (let k = 0; k < 40; k++) sim.step();
        return {end: await sim.readDroplets(), budget: await sim.massBudget(), errors,
                emitted: made.map((s) => [s.emitted, s.emittedMass]), n: sim.sources.length};
    }""", [f"/body/{name}", sources, material, list(rotate), bad])
    sc = Scene(capacity=1024, seed=1, params=SurfaceParams(coalescence=False), device="wgpu")
    b = sc.add_body(atlas, transform=rigid((0.0, 0.0, 0.0), rotate), material=Material(**material))
    srcs = [SurfaceSource(body=0, **{k: tuple(v) if isinstance(v, list) else v
                                     for k, v in s.items()}) for s in sources]
    for s in srcs:
        sc.add_emitter(s)
    for _ in range(40):
        sc.step(1 / 60)
    assert r["n"] == 2
    assert [e[0] for e in r["emitted"]] == [s.emitted for s in srcs], (r["emitted"],
                                                                       [s.emitted for s in srcs])
    assert srcs[0].emitted == 28 and 0 < srcs[1].emitted < 20     # (3e-5 kg/s x 40/60 s: 28.6)
    for (n, m), s in zip(r["emitted"], srcs):
        assert m == pytest.approx(s.emitted_mass, rel=1e-12)
    end = r["end"]
    on = np.array(end["phase"]) == SURFACE
    pw = np.array(end["position"])[on]
    py = sc.pool.position.numpy()[sc.pool.phase.numpy() == SURFACE]
    assert len(pw) == len(py) == sum(s.emitted for s in srcs)
    dist = np.linalg.norm(py[:, None, :] - pw[None, :, :], axis=-1).min(1)
    assert np.quantile(dist, 0.98) <= 1e-5, np.sort(dist)[-5:]
    bud = r["budget"]
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"], bud
    e = r["errors"]
    assert all(e), e
    assert "give exactly one of uv or point" in e[0] and "give exactly one of uv or point" in e[1]
    assert "SurfaceSource.mass_rate=0" in e[2]
    assert "not on the surface" in e[3]
    assert "SurfaceSource.body=3" in e[4]
    assert "colour" in e[5]
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_drops_and_condensation_in_the_page(page, site):
    """The scene file's type = "drops" and type = "condensation" in the page (addEmitter):
    drops released in the first step that ends after their time fall onto a plate as Scene(device="wgpu")
    drops them (the same number land, 98 % within 1e-5 m); condensation makes its count of
    droplets at the first step, area-weighted over the body (the plate's halves within 4 %
    of half) and log-normal (the median diameter within 4 % and the geometric standard
    deviation within 5 % of the table's); both budgets exact; bad tables get the Python
    engine's words (a list of vectors included)."""
    from dropsim.emitters import Drops
    from dropsim.io.web import write_web_body
    from dropsim.params import Material, SurfaceParams
    from dropsim.physics.pool import SURFACE
    from dropsim.scene import Scene

    url, bodies = site
    atlas = _body("plane", 64)
    name = write_web_body(atlas, bodies, "emit-plate").name
    rng = np.random.default_rng(61)
    pos = np.c_[rng.uniform(-0.4, 0.4, 60), rng.uniform(0.05, 0.3, 60), rng.uniform(-0.4, 0.4, 60)]
    drops = {"type": "drops", "positions": pos.tolist(), "velocity": [0.3, -1.0, 0.0],
             "mass": 2e-6, "time": 0.1}
    cond = {"type": "condensation", "count": 4000, "median_diameter": 6e-4, "sigma": 1.4}
    bad = [{"type": "drops", "positions": []}, {"type": "drops", "positions": [[0, 1]]},
           {"type": "condensation", "count": -1}, {"type": "condensation", "sigma": 0.5},
           {"type": "snow"}, {"type": "drops", "colour": 1}]
    r = page.evaluate("""async ([url, drops, cond, bad]) => {
        const sim = await D.createSimulation(await D.loadBody(url), {capacity: 8192,
            surface: {coalescence: false}, material: {pinning: 1.0}});
        const errors = [];
        for (const b of bad) {
            try { sim.addEmitter(b); errors.push(null); } catch (e) { errors.push(String(e.message)); }
        }
        const d = sim.addEmitter(drops);
        const early = [];
        for (let k = 0; k < 8; k++) { sim.step(); early.push(d.emitted); }
        for (let k = 8; k < 40; k++) sim.step();
        const dropsEnd = await sim.readDroplets();
        const c = sim.addEmitter(cond);
        sim.step();
        return {early, dropsEnd, after: await sim.readDroplets(), budget: await sim.massBudget(),
                errors, condEmitted: c.emitted, condMass: c.emittedMass};
    }""", [f"/body/{name}", drops, cond, bad])
    e = r["errors"]
    assert all(e), e
    assert "Drops.positions=[]: must be a non-empty list of 3-vectors" in e[0]
    assert "item 0 must be 3 finite numbers" in e[1]
    assert "Condensation.count=-1" in e[2] and "Condensation.sigma=0.5" in e[3]
    assert 'one of "rain", "source", "drops", "condensation", "sweat"' in e[4]
    assert "colour" in e[5]
    # (released in the first step that ends past 0.1 s: the 7th of 1/60 s, as in Python,
    # whose clock sums the steps the same way: after 6 it reads 0.09999999999999999)
    assert r["early"] == [0, 0, 0, 0, 0, 0, 60, 60], r["early"]
    sc = Scene(capacity=8192, seed=1, params=SurfaceParams(coalescence=False), device="wgpu")
    sc.add_body(atlas, material=Material(pinning=1.0))
    sc.add_emitter(Drops(positions=tuple(map(tuple, pos)), velocity=(0.3, -1.0, 0.0),
                         mass=2e-6, time=0.1))
    for _ in range(40):
        sc.step(1 / 60)
    de = r["dropsEnd"]
    on_w = np.array(de["phase"]) == SURFACE
    on_p = sc.pool.phase.numpy() == SURFACE
    assert on_w.sum() == on_p.sum() >= 40, (on_w.sum(), on_p.sum())
    pw, pp = np.array(de["position"])[on_w], sc.pool.position.numpy()[on_p]
    dist = np.linalg.norm(pp[:, None, :] - pw[None, :, :], axis=-1).min(1)
    assert np.quantile(dist, 0.98) <= 1e-5, np.sort(dist)[-5:]
    # condensation: its count at the first step, over the plate by area, log-normal
    a = r["after"]
    new = (np.array(a["phase"]) == SURFACE) & (np.array(a["id"]) >= 60)
    assert r["condEmitted"] == new.sum() == 4000
    m = np.array(a["mass"])[new]
    assert np.sum(m) == pytest.approx(r["condMass"], rel=1e-5)
    D = (6 * m / (np.pi * 1000.0)) ** (1 / 3)
    assert np.median(D) == pytest.approx(6e-4, rel=0.04)
    assert np.exp(np.std(np.log(D))) == pytest.approx(1.4, rel=0.05)
    x = np.array(a["position"])[new]
    for k in (0, 2):
        assert abs((x[:, k] > 0).mean() - 0.5) <= 0.04
    bud = r["budget"]
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"], bud
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
def test_sweat_in_the_page(page, site):
    """The scene file's type = "sweat" in the page (addEmitter): its pores on the surface
    within the patch's radius (placed by the page's generator), the droplets released there
    in turn, as many a step as the Python engine's Sweat releases (the same float64 sum and
    floor division), the budget exact; a patch off the body gets Python's words."""
    from dropsim.emitters import Sweat
    from dropsim.io.web import write_web_body
    from dropsim.params import SurfaceParams
    from dropsim.physics.pool import SURFACE
    from dropsim.scene import Scene

    url, bodies = site
    atlas = _body("plane", 64)
    name = write_web_body(atlas, bodies, "sweat-plate").name
    sweat = {"type": "sweat", "point": [0.1, 0.0, -0.05], "radius": 0.09, "pores": 12,
             "mass_rate": 2e-5, "droplet_mass": 3e-7, "start": 0.05}
    r = page.evaluate("""async ([url, sweat]) => {
        const sim = await D.createSimulation(await D.loadBody(url), {capacity: 2048,
            surface: {coalescence: false}, material: {pinning: 1.0}});
        let error = null;
        try { sim.addEmitter({...sweat, point: [3, 0, 3]}); } catch (e) { error = String(e.message); }
        const s = sim.addEmitter(sweat);
        const counts = [];
        for (let k = 0; k < 30; k++) { sim.step(); counts.push(s.emitted); }
        return {counts, end: await sim.readDroplets(), budget: await sim.massBudget(), error,
                pores: s.face.length};
    }""", [f"/body/{name}", sweat])
    sc = Scene(capacity=2048, seed=1, params=SurfaceParams(coalescence=False), device="cpu")
    sc.add_body(atlas)
    sw = Sweat(body=0, **{k: tuple(v) if isinstance(v, list) else v for k, v in sweat.items()
                          if k != "type"})
    sc.add_emitter(sw)
    py = []
    for _ in range(30):
        sc.step(1 / 60)
        py.append(sw.emitted)
    assert r["counts"] == py and py[-1] > 20 and py[2] == 0, (r["counts"], py)
    assert r["pores"] == 12
    d = r["end"]
    on = np.array(d["phase"]) == SURFACE
    x = np.array(d["position"])[on]
    assert on.sum() == py[-1]
    assert (np.linalg.norm(x - np.array(sweat["point"]), axis=1) <= 0.09 + 1e-3).all()
    assert len({tuple(np.round(p, 4)) for p in x}) <= 12       # (pinned: each at its pore)
    bud = r["budget"]
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"], bud
    assert r["error"] and "Sweat: no surface of body" in r["error"] and "widen the radius" in r["error"]
    assert not page.errors, page.errors


@browser_only
@pytest.mark.slow
@pytest.mark.parametrize("name", ["facet", "tears", "sweat"])
def test_the_builtin_scenes_emitters_run_in_the_page(page, site, name):
    """`view --client`'s scene and body (its server's /scene.json and /body.web.glb, the body
    baked at 64 texels) of the built-in scenes with sources, condensation and sweat make a
    simulation in the page whose emitters all add droplets within the scene's first second,
    with no note left about them and the budget exact."""
    from dropsim.io.builtins import builtin_scene

    url, bodies = site
    c = _Client(builtin_scene(name)[0])
    try:
        assert not any("emitter" in n for n in c.server.notes), c.server.notes
        st, scene = _get(c.url + "scene.json")
        st2, glb = _get(c.url + "body.web.glb")
        assert st == st2 == 200
    finally:
        c.close()
    scene = json.loads(scene)
    assert scene["sources"]
    (bodies / f"builtin-{name}.web.glb").write_bytes(glb)
    opts = {k: scene[k] for k in ("capacity", "dt", "seed", "water", "material", "surface",
                                  "environment", "rotate", "translate", "angular_velocity",
                                  "keyframes", "velocity")}
    opts["capacity"] = min(opts["capacity"], 20000)
    r = page.evaluate("""async ([url, opts, emitters]) => {
        const sim = await D.createSimulation(await D.loadBody(url), opts);
        const made = emitters.map((e) => sim.addEmitter(e));
        for (let k = 0; k < 60; k++) sim.step();
        return {emitted: made.map((e) => e.emitted), budget: await sim.massBudget()};
    }""", [f"/body/builtin-{name}.web.glb", opts, scene["sources"]])
    assert all(n > 0 for n in r["emitted"]), r["emitted"]
    bud = r["budget"]
    assert abs(bud["total"] - bud["added"]) <= 1e-6 * bud["added"], bud
    assert not page.errors, page.errors
