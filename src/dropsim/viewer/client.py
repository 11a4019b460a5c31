"""``dropsim view --client``: the page runs the simulation itself, on WebGPU.

The server only hands out files: the page (``static/client.html``, ``client.js``), three.js,
the browser package's engine and its WGSL programs (``dropsim/webgpu/js``, ``webgpu/wgsl``),
the scene's bodies as ``NAME.web.glb`` files (:mod:`dropsim.io.web`; ``/body/K.web.glb``, the
first also at ``/body.web.glb``) and the scene's parameters (``/scene.json``, the scene file's
own tables: the first body's placement, motion and material at the top, every body's in
``bodies``). Nothing is simulated here and there is no
WebSocket: the page steps the droplets at its own fixed time step. Without WebGPU the page
says so and names the server mode (``dropsim view`` without ``--client``).

A deforming body's motion (a mesh sequence, a glTF clip) goes to the page sampled: its
vertices at most 60 times a second over its duration, ``/deform/K.bin`` (float32, frame by
frame, the atlas's vertex order), which the page interpolates and hands to
``setDeformation``; what the page's engine does not have is left out of its scene, and
:func:`client_scene` says what was left out. The page draws with three.js's WebGPURenderer on
the simulation's device: each body in its maps' textures (dropsim-web/three), the droplets
placed on the GPU, the wipers' blades.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np

from aiohttp import web

from .server import MIME, ViewerError, csp, guarded, listen, static_files

__all__ = ["client_scene", "ClientServer"]

JS = Path(__file__).resolve().parent.parent / "webgpu" / "js"
WGSL = Path(__file__).resolve().parent.parent / "webgpu" / "wgsl"


def _table(obj) -> dict:
    import dataclasses

    out = {}
    for f in dataclasses.fields(obj):
        if f.name.startswith("_") or not f.init:
            continue
        v = getattr(obj, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def _vector(v):
    return list(v) if isinstance(v, tuple) else v


def client_scene(spec) -> tuple[dict, list[str]]:
    """(the page's options for ``createSimulation``, notes on what was left out) of a scene:
    the first body's placement, motion and material at the top (a simulation of one), each
    body's in ``bodies`` (with its heat image and flow texture, there only), emitters and
    wipers with their body's index."""
    from ..io.scenefile import flow_texture, heat_image

    notes = []
    if not spec.bodies:
        raise ViewerError(f"scene {spec.name!r} has no body: the page simulates droplets on one")
    names = [b.name for b in spec.bodies]

    def index(which):
        """A body key (index or name) as the page's index, or None."""
        if isinstance(which, int) and 0 <= which < len(names):
            return which
        return names.index(which) if which in names else None

    surface = _table(spec.surface)
    wipers = []
    for kw in spec.wipers:
        k = index(kw.get("body", 0))
        if k is None:
            notes.append(f"a wiper on body {kw.get('body')!r}: no such body: left out")
            continue
        wipers.append({**{key: _vector(v) for key, v in kw.items() if key != "body"}, "body": k})
    bodies = []
    for k, b in enumerate(spec.bodies):
        entry = {"name": b.name, "url": f"/body/{k}.web.glb", "rotate": list(b.rotate),
                 "translate": list(b.translate),
                 "angular_velocity": list(b.angular_velocity or (0.0, 0.0, 0.0)),
                 # (the page moves a body as the Python engines do: keyframes, or a velocity)
                 "keyframes": ([{"time": float(t), "translate": list(tr), "rotate": list(r)}
                                for t, tr, r in b.keyframes] if b.keyframes else None),
                 "velocity": list(b.velocity) if b.velocity is not None else None,
                 "material": _table(b.material), "look": b.look}
        if b.heat:
            img = _coarse(heat_image(b.heat), MAX_HEAT_TEXELS, notes, f"{b.name!r}'s heat image")
            entry["heat"] = {"rows": img.tolist(), "rate": float(b.heat_rate)}
        if b.flow:
            flow = _coarse(flow_texture(b.flow), MAX_FLOW_TEXELS, notes,
                           f"{b.name!r}'s flow texture")
            entry["flow"] = flow.tolist()
        bodies.append(entry)
    rain, sources = [], []            # (sources: the page's other emitters, with their type)
    for kind, kw in spec.emitters:
        # (an endless rain's or source's stop = inf is the default: left out)
        table = {k: _vector(v) for k, v in kw.items()
                 if not (isinstance(v, float) and math.isinf(v))}
        if kind == "rain":
            rain.append(table)
        elif kind in ("source", "condensation", "sweat"):
            k = index(table.pop("body", 0))
            if k is None:
                notes.append(f"a {kind} on body {kw.get('body')!r}: no such body: left out")
                continue
            sources.append({"type": kind, **table, "body": k})
        elif kind == "drops":
            sources.append({"type": kind, **table})
        else:
            notes.append(f"a {kind} emitter is not in the page yet: left out")
    env = _table(spec.environment)
    first = {key: bodies[0][key] for key in ("rotate", "translate", "angular_velocity",
                                             "keyframes", "velocity", "material")}
    # a frame-rate step (the surface step's adaptive substeps keep it accurate there; the
    # scene's own small dt is for the Python engines' maps and trails)
    opts = {"name": spec.name, "description": spec.description,
            "dt": min(1.0 / 60.0, 1.0 / spec.fps), "maxStepsPerFrame": 4,
            "capacity": int(min(spec.capacity, 1 << 20)), "seed": int(spec.seed),
            "water": _table(spec.water), "surface": surface, "environment": env, "rain": rain,
            "sources": sources, **first, "bodies": bodies, "fps": spec.fps, "wipers": wipers}
    return opts, notes


#: the heated zone and flow texture go to the page at most this many texels a side (JSON)
MAX_HEAT_TEXELS, MAX_FLOW_TEXELS = 256, 128
#: a deforming body's samples go to the page at most this often (Hz) and this large (bytes)
DEFORM_RATE, DEFORM_BYTES = 60.0, 64 << 20


def deform_samples(deformation, atlas, name: str, notes: list):
    """(times (n,), points (n, V, 3) float32 in the atlas's order, object space, loop) of a
    deforming body for the page: its motion sampled at most DEFORM_RATE times a second over
    its duration (10 s of an endless one), all of it as deformation (the page moves the
    body's frame by its own keys only), thinned to DEFORM_BYTES with a note."""
    from ..deform import DeformedBody

    db = DeformedBody(deformation, atlas, fit_rigid=False)
    dur = float(deformation.duration)
    loop = bool(getattr(deformation, "loop", False)) and dur > 0
    if not (dur > 0 and math.isfinite(dur)):
        dur = 10.0
    V = len(atlas.vertices)
    rate = DEFORM_RATE
    most = max(int(DEFORM_BYTES // (12 * V)), 2)
    if dur * rate + 1 > most:
        rate = (most - 1) / dur
        notes.append(f"{name!r}'s deformation goes to the page {rate:.3g} times a second "
                     f"({DEFORM_BYTES >> 20} MB at most)")
    n = max(int(math.ceil(dur * rate)) + 1, 2)
    times = np.linspace(0.0, dur, n)
    pts = np.stack([db.object_points(t) for t in times]).astype(np.float32)
    return times, pts, loop


def _coarse(a, most: int, notes: list, what: str):
    """``a`` (R, R, ...) at most ``most`` texels a side for the page (every k-th texel, the
    nearest-texel lookup the engines use), with a note when it had to be thinned."""
    R = a.shape[0]
    if R <= most:
        return a
    k = -(-R // most)
    notes.append(f"the {what} goes to the page thinned to one texel in {k} each way ({R} -> "
                 f"{len(range(0, R, k))} a side)")
    return a[::k, ::k]


class ClientServer:
    """The files of the in-page simulation of a scene: ``await start()`` (returns the URL),
    ``await stop()``."""

    def __init__(self, spec, host: str = "127.0.0.1", port: int = 0, resolution: int = 512):
        import dataclasses

        from ..io.scenefile import build_bodies
        from ..io.web import write_web_body

        # (the page needs the atlas's triangles and seams, not its texels: a small bake)
        spec = dataclasses.replace(spec, bodies=[
            dataclasses.replace(b, resolution=min(b.resolution, resolution))
            for b in spec.bodies])
        self.host, self.port = host, port
        self.options, self.notes = client_scene(spec)
        self.files = static_files()
        if "client.html" not in self.files:
            raise ViewerError("the in-page viewer's files are missing (client.html): reinstall "
                              "dropsim")
        self.engine = {p.name: p for p in JS.iterdir() if p.suffix in (".js", ".ts")}
        self.wgsl = {p.name: p for p in WGSL.glob("*.wgsl")}
        self.bodies, self.deforms = [], {}
        with tempfile.TemporaryDirectory() as tmp:
            for k, (b, atlas, _, deformation) in enumerate(build_bodies(spec)):
                # (each in a folder of its own: two bodies may share a file name)
                self.bodies.append(write_web_body(atlas, Path(tmp) / str(k), b.name).read_bytes())
                if deformation is not None:
                    times, pts, loop = deform_samples(deformation, atlas, b.name, self.notes)
                    self.deforms[k] = pts.tobytes()
                    self.options["bodies"][k]["deform"] = {
                        "url": f"/deform/{k}.bin", "times": [float(t) for t in times],
                        "vertices": int(pts.shape[1]), "loop": loop}
        self.body = self.bodies[0]
        self.csp = csp(self.files["client.html"].read_text())
        self.hosts: set[str] = set()
        self.runner = None

    @property
    def wildcard(self) -> bool:
        return self.host in ("0.0.0.0", "::", "")

    @property
    def url(self) -> str:
        h = "127.0.0.1" if self.wildcard else self.host
        return f"http://{h}:{self.port}/"

    async def start(self) -> str:
        @web.middleware
        async def guard(request, handler):
            return await guarded(self, request, handler)

        async def index(request):
            return await self._pick(self.files, "client.html")

        async def static(request):
            return await self._pick(self.files, request.match_info["path"])

        async def engine(request):
            return await self._pick(self.engine, request.match_info["path"])

        async def wgsl(request):
            return await self._pick(self.wgsl, request.match_info["path"])

        app = web.Application(middlewares=[guard])
        app.router.add_get("/", index)
        app.router.add_get("/static/{path:.*}", static)
        app.router.add_get("/engine/js/{path}", engine)
        app.router.add_get("/engine/wgsl/{path}", wgsl)
        app.router.add_get("/body.web.glb", self._body)
        app.router.add_get("/body/{k}.web.glb", self._body)
        app.router.add_get("/deform/{k}.bin", self._deform)
        app.router.add_get("/scene.json", self._scene)
        await listen(self, app)
        return self.url

    async def stop(self):
        if self.runner is not None:
            await self.runner.cleanup()

    @staticmethod
    def _send(p: Path):
        return web.Response(body=p.read_bytes(),
                            content_type=MIME.get(p.suffix, "application/octet-stream"))

    async def _pick(self, table, name):
        p = table.get(name)
        if p is None:
            raise web.HTTPNotFound(text="no such file\n")
        return self._send(p)

    async def _body(self, request):
        k = request.match_info.get("k", "0")
        if not (k.isdigit() and int(k) < len(self.bodies)):
            raise web.HTTPNotFound(text="no such body\n")
        return web.Response(body=self.bodies[int(k)], content_type="model/gltf-binary")

    async def _deform(self, request):
        k = request.match_info["k"]
        if not (k.isdigit() and int(k) in self.deforms):
            raise web.HTTPNotFound(text="no such deformation\n")
        return web.Response(body=self.deforms[int(k)], content_type="application/octet-stream")

    async def _scene(self, request):
        return web.Response(text=json.dumps({**self.options, "notes": self.notes},
                                            allow_nan=False), content_type="application/json")
