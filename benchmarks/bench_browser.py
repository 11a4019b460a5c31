"""The browser package's engine in headless chromium (WebGPU on SwiftShader here, or the GPU
chromium finds), beside the Python WebGPU engine (wgpu: lavapipe here) and the Warp engine
(CPU) in the same run: surface steps a second for 10k, 100k and 1M droplets resting and
sliding on the bunny (1/60 s steps, the whole step of the page: emission, the air stage,
the surface step and its events; then the same with coalescence, the page's default), and
frames a second of the page's frame (one step and a readback of every droplet, as
`dropsim view --client` draws them).

    python benchmarks/bench_browser.py [--sizes 10000,100000,1000000] [--out FILE]

A second table times the page's maps (`paint()`: splat, bridges, normals, wetness) of 10k
droplets on the bunny baked at 512, 1024 and 2048 texels (`--maps`), with a step and a paint
as a frame, and a drawn frame: a step, a paint and three.js's WebGPURenderer drawing the body
in dropsim-web/three's wet material and the droplets' meshes on a 960 x 540 canvas
(`--canvas W,H`).
"""

from __future__ import annotations

import argparse
import functools
import http.server
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, write_json, yardstick  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ARGS = ["--enable-unsafe-webgpu", "--enable-features=Vulkan", "--use-vulkan=swiftshader",
        "--use-webgpu-adapter=swiftshader", "--use-gl=angle", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--no-sandbox"]
PAGE = """<!doctype html><html><head><meta charset="utf-8"><script type="importmap">
{"imports": {"three": "/three/build/three.module.js",
             "three/webgpu": "/three/build/three.webgpu.js",
             "three/tsl": "/three/build/three.tsl.js",
             "dropsim-web": "/js/dropsim.js", "dropsim-web/three": "/js/three.js"}}
</script></head><body style="margin:0"><script type="module">
import * as D from "/js/dropsim.js";
import * as THREE from "three/webgpu";
import * as DT from "dropsim-web/three";
window.D = D;
window.THREE = THREE;
window.DT = DT;
window.ready = true;
</script></body></html>"""
#: n droplets scattered over the body's faces (a seeded generator), put in the pool
SCATTER = """    const c = body.tables.corners, F = body.faces;
    let seed = 12345;
    const rnd = () => ((seed = (seed * 1664525 + 1013904223) >>> 0) / 4294967296);
    const drops = new Array(n);
    for (let i = 0; i < n; i++) {
        const f = Math.floor(rnd() * F);
        let a = rnd(), b = rnd();
        if (a + b > 1) { a = 1 - a; b = 1 - b; }
        const o = 24 * f;
        drops[i] = {face: f, mass: 2e-7 + 3e-5 * rnd(),
                    uv: [a * c[o + 3] + b * c[o + 11] + (1 - a - b) * c[o + 19],
                         a * c[o + 4] + b * c[o + 12] + (1 - a - b) * c[o + 20]]};
    }
    sim.addDroplets(drops);
    sim.flush();
"""
RUN = """async ([n, steps, frames, merge]) => {
    const body = await D.loadBody('/data/bunny.web.glb');
    const sim = await D.createSimulation(body, {capacity: n, material: {pinning: 0.2},
                                                surface: {coalescence: merge}});
""" + SCATTER + """    sim.step(); sim.step();
    await sim.device.queue.onSubmittedWorkDone();
    let t = performance.now();
    for (let k = 0; k < steps; k++) sim.step();
    await sim.device.queue.onSubmittedWorkDone();
    const step_s = (performance.now() - t) / 1000 / steps;
    t = performance.now();
    for (let k = 0; k < frames; k++) { sim.step(); await sim.readDroplets(); }
    const frame_s = frames ? (performance.now() - t) / 1000 / frames : null;
    const info = sim.device.adapterInfo || {};
    const budget = await sim.massBudget();
    sim.device.destroy();
    return {step_s, frame_s, on_surface: budget.surface > 0, merged: budget.merged,
            adapter: info.description || info.vendor || ''};
}"""


MAPS = """async ([url, n, frames, W, H]) => {
    const body = await D.loadBody(url);
    const sim = await D.createSimulation(body, {capacity: n, material: {pinning: 0.2}});
""" + SCATTER + """    sim.step();
    sim.paint();
    await sim.device.queue.onSubmittedWorkDone();
    let t = performance.now();
    for (let k = 0; k < frames; k++) sim.paint();
    await sim.device.queue.onSubmittedWorkDone();
    const paint_s = (performance.now() - t) / 1000 / frames;
    t = performance.now();
    for (let k = 0; k < frames; k++) { sim.step(); sim.paint(); }
    await sim.device.queue.onSubmittedWorkDone();
    const frame_s = (performance.now() - t) / 1000 / frames;
    // a drawn frame: a step, a paint and three.js's WebGPURenderer drawing the body in its
    // wet material and the droplets' meshes (dropsim-web/three) on a W x H canvas
    const THREE = window.THREE, g = window.DT.bodyGeometry(body);
    const { center, radius } = g.boundingSphere;
    const scene = new THREE.Scene(), sun = new THREE.DirectionalLight(0xffffff, 2.5);
    sun.position.set(1, 3, 2);
    scene.add(new THREE.Mesh(g, window.DT.wetMaterial(sim)), window.DT.airDrops(sim),
              window.DT.surfaceDrops(sim), sun, new THREE.HemisphereLight(0xffffff, 0x223344, 1));
    const camera = new THREE.PerspectiveCamera(40, W / H, radius / 100, radius * 50);
    camera.position.set(center.x + 2 * radius, center.y + 1.5 * radius, center.z + 3 * radius);
    camera.lookAt(center);
    const renderer = new THREE.WebGPURenderer({ device: sim.device, antialias: false });
    renderer.setSize(W, H);
    await renderer.init();
    document.body.appendChild(renderer.domElement);
    sim.paint();
    renderer.render(scene, camera);
    await sim.device.queue.onSubmittedWorkDone();
    t = performance.now();
    for (let k = 0; k < frames; k++) {
      sim.step(); sim.paint(); renderer.render(scene, camera);
      await sim.device.queue.onSubmittedWorkDone();
    }
    const drawn_s = (performance.now() - t) / 1000 / frames;
    renderer.domElement.remove();
    renderer.dispose();
    sim.device.destroy();
    return {paint_s, frame_s, drawn_s};
}"""


class _Files(http.server.SimpleHTTPRequestHandler):
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,
                      ".js": "text/javascript", ".wgsl": "text/plain"}

    def __init__(self, *a, mounts=None, **kw):
        self.mounts = mounts
        super().__init__(*a, **kw)

    def translate_path(self, path):
        path = path.split("?")[0]
        for prefix, folder in self.mounts.items():
            if path.startswith(prefix):
                return str(folder / path[len(prefix):])
        return str(ROOT / "nonexistent")

    def log_message(self, *a):
        pass


def _scene_drops(atlas, n, seed=1):
    rng = np.random.default_rng(seed)
    F = len(atlas.faces)
    faces = rng.integers(0, F, n)
    w = rng.dirichlet([1.0, 1.0, 1.0], n)
    uv = np.einsum("nk,nkd->nd", w, atlas.uvs[atlas.face_uvs[faces]])
    return faces, uv, rng.uniform(2e-7, 3e-5, n)


def python_rows(atlas, n, steps):
    """(Warp CPU s a step, wgpu s a step) of the surface step on n droplets."""
    from dropsim.params import Material, SurfaceParams
    from dropsim.scene import Scene
    from dropsim.webgpu.engine import engine, line_groups
    from dropsim.webgpu.surface import SurfaceStep, _INTS, _STEP

    out = {}
    faces, uv, mass = _scene_drops(atlas, n)
    sc = Scene(capacity=n, params=SurfaceParams(coalescence=False), device="cpu", seed=1)
    b = sc.add_body(atlas, material=Material(pinning=0.2))
    sc.add_droplets_on_faces(b, faces, uv, mass)
    sc.step(1 / 60)
    sc.step(1 / 60)
    t = time.perf_counter()
    for _ in range(steps):
        sc.step(1 / 60)
    out["warp_cpu"] = (time.perf_counter() - t) / steps
    m_, c_ = sc.model, sc.control
    pool = sc.pool
    st = {k: getattr(pool, k).numpy()[:n].copy() for k in
          ("phase", "face", "flags", "sleep_serial", "uv", "velocity", "accel", "position",
           "mass", "age", "trail_acc", "attract", "id")}
    st["mass"] = st["mass"].astype(np.float32)
    e = engine()
    gpu = SurfaceStep(m_.surface, n, e)
    sp = sc.surface.params.get(m_, c_, 1 / 60)
    gpu.step(sp, m_.body_structs, st)                       # (compile, upload)
    vals = [int(getattr(sp, k)) if k in _INTS else float(getattr(sp, k)) for k in _STEP]
    u = e.uniform(*vals, int(n), float(sp.boundary_layer), float(sp.lift_ratio), 0)
    bodies = e.buffer(gpu.bodies(m_.body_structs))
    e.read(gpu.outs, np.float32, (1, 8))
    t = time.perf_counter()
    for _ in range(steps):                 # (SurfaceStep.step's dispatch, without its readback)
        e.run("surface", line_groups(n), u, gpu.corners, gpu.faces, gpu.hes, bodies, gpu.slots,
              gpu.outs, gpu.motion, gpu.heat)
        e.flush()
    e.read(gpu.outs, np.float32, (1, 8))                     # (waits for the GPU)
    out["wgpu"] = (time.perf_counter() - t) / steps
    out["wgpu_adapter"] = e.name
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10000,100000,1000000")
    ap.add_argument("--steps", type=int, default=None, help="timed steps (default: by size)")
    ap.add_argument("--merge-max", type=int, default=100_000,
                    help="time the merging step up to this many droplets")
    ap.add_argument("--maps", default="512,1024,2048",
                    help="map resolutions to time the page's paint() at ('' for none)")
    ap.add_argument("--maps-droplets", type=int, default=10_000)
    ap.add_argument("--canvas", default="960,540",
                    help="the drawn frame's canvas, W,H (three.js's WebGPURenderer)")
    ap.add_argument("--chromium", default=shutil.which("chromium") or "chromium")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "browser.json"))
    a = ap.parse_args()
    try:
        a.canvas = [int(x) for x in a.canvas.split(",")]
        assert len(a.canvas) == 2 and all(0 < x <= 8192 for x in a.canvas)
    except (ValueError, AssertionError):
        ap.error(f"--canvas {a.canvas!r}: give W,H in pixels (1 to 8192), e.g. 960,540")
    from playwright.sync_api import sync_playwright

    from dropsim.geometry import shapes
    from dropsim.geometry.atlas import bake_cached
    from dropsim.io.web import write_web_body

    sizes = [int(x) for x in a.sizes.split(",")]
    atlas = bake_cached(shapes.builtin("bunny"), 64)[0]
    yard = yardstick()
    rows, maps_rows = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_web_body(atlas, tmp, "bunny")
        (tmp / "index.html").write_text(PAGE)
        mounts = {"/js/": ROOT / "src" / "dropsim" / "webgpu" / "js",
                  "/wgsl/": ROOT / "src" / "dropsim" / "webgpu" / "wgsl", "/data/": tmp,
                  "/three/": ROOT / "src" / "dropsim" / "viewer" / "static" / "vendor" / "three",
                  "/": tmp}
        srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                              functools.partial(_Files, mounts=mounts))
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        url = f"http://127.0.0.1:{srv.server_address[1]}/index.html"
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=a.chromium, args=ARGS)
            page = browser.new_page()
            page.goto(url, timeout=120000)
            page.wait_for_function("() => window.ready", timeout=60000)
            for n in sizes:
                steps = a.steps or max(2, min(50, 2_000_000 // n))
                frames = 0 if n > 200_000 else max(2, steps // 2)
                r = page.evaluate(RUN, [n, steps, frames, False])
                # (merging from a scatter this crowded is a first few steps of thousands of
                # merges a step; at 1M that takes the CPU emulation many minutes, so only
                # up to merge_max)
                rm = (page.evaluate(RUN, [n, max(2, steps // 2), 0, True])
                      if n <= a.merge_max else None)
                py = python_rows(atlas, n, steps)
                base = py["warp_cpu"]
                rows.append({"droplets": n, "steps": steps,
                             "page_step_ms": 1e3 * r["step_s"],
                             "page_steps_per_s": 1 / r["step_s"],
                             "page_merging_step_ms": 1e3 * rm["step_s"] if rm else None,
                             "page_merges": rm["merged"] if rm else None,
                             "page_frames_per_s": (1 / r["frame_s"]) if r["frame_s"] else None,
                             "wgpu_step_ms": 1e3 * py["wgpu"],
                             "warp_cpu_step_ms": 1e3 * base,
                             "page_vs_warp_cpu": base / r["step_s"],
                             "wgpu_vs_warp_cpu": base / py["wgpu"],
                             "page_adapter": r["adapter"], "wgpu_adapter": py["wgpu_adapter"]})
                print(f"{n} droplets: page {1e3 * r['step_s']:.2f} ms/step", flush=True)
            for R in [int(x) for x in a.maps.split(",") if x]:
                # (the bunny baked at R: the page's maps are the body's atlas's size)
                write_web_body(bake_cached(shapes.builtin("bunny"), R)[0], tmp, f"bunny{R}")
                frames = 4 if R <= 1024 else 2
                m = page.evaluate(MAPS, [f"/data/bunny{R}.web.glb", a.maps_droplets, frames,
                                         *a.canvas])
                maps_rows.append({"maps": R, "droplets": a.maps_droplets,
                                  "page_paint_ms": 1e3 * m["paint_s"],
                                  "page_frame_ms": 1e3 * m["frame_s"],
                                  "page_frames_per_s": 1 / m["frame_s"],
                                  "drawn_frame_ms": 1e3 * m["drawn_s"],
                                  "drawn_frames_per_s": 1 / m["drawn_s"],
                                  "canvas": "x".join(map(str, a.canvas))})
                print(f"{R}^2 maps: paint {1e3 * m['paint_s']:.1f} ms", flush=True)
            browser.close()
        srv.shutdown()
    shown = [{k: (float(f"{v:.3g}") if isinstance(v, float) else v) for k, v in r.items()}
             for r in rows]
    print_table(shown, ["droplets", "page_step_ms", "page_steps_per_s", "page_merging_step_ms",
                       "page_frames_per_s",
                       "wgpu_step_ms", "warp_cpu_step_ms", "page_vs_warp_cpu",
                       "wgpu_vs_warp_cpu"])
    if maps_rows:
        print_table([{k: (float(f"{v:.3g}") if isinstance(v, float) else v)
                      for k, v in r.items()} for r in maps_rows],
                    ["maps", "droplets", "page_paint_ms", "page_frame_ms", "page_frames_per_s",
                     "drawn_frame_ms", "drawn_frames_per_s", "canvas"])
    print(f"page adapter: {rows[0]['page_adapter'] or 'unnamed'}; wgpu adapter: "
          f"{rows[0]['wgpu_adapter']}; yardstick {yard * 1e3:.1f} ms")
    write_json(a.out, {"benchmark": "browser", "yardstick_s": yard, "rows": rows,
                       "maps_rows": maps_rows,
                       "maps": "page_paint_ms: paint() (splat, bridges, normals, wetness) of "
                               "the droplets on the bunny baked at that size; page_frame_ms: "
                               "a step and a paint; drawn_frame_ms: a step, a paint and "
                               "three.js's WebGPURenderer drawing the body (wetMaterial) and "
                               "the droplets (airDrops, surfaceDrops) on the canvas",
                       "what": "page: a whole step of dropsim-web (emit, air, surface and "
                               "their events), coalescence off; page_merging: the same with "
                               "coalescence every step (the page's default); wgpu: surface.wgsl alone via the Python engine; "
                               "warp_cpu: Scene.step on the CPU (surface, no coalescence)"})


if __name__ == "__main__":
    main()
