"""The local server of ``dropsim view`` (aiohttp): the page and its files, the body meshes and
textures, the downloads, and one WebSocket per client.

The simulation runs in its own thread (:class:`SimThread`): it owns the :class:`LiveSim`,
steps it at the scene's frame rate (never faster than real time), and hands each frame, as
bytes, to the event loop, which gives every client the newest one (a slow client skips
frames; it never holds up the simulation or another client). Everything a client asks for is
queued to that thread; an error is answered to that client alone and the simulation goes on.

What a client may send (JSON text messages, at most ``MAX_MESSAGE`` bytes)::

    {"type": "set", "key": "wind", "value": [3, 0, 0]}    (controls: session.CONTROLS)
    {"type": "pause"} {"type": "resume"} {"type": "step"} {"type": "reset"}
    {"type": "drop", "body": 0, "uv": [0.4, 0.6]}          (a droplet at rest there)
    {"type": "save_maps"} {"type": "save_scene"}            (answered with a download URL)

Requests are accepted only for this server's own host names (a page elsewhere cannot drive
it, nor can a DNS-rebinding one), and files only from the list made at start-up.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import logging
import queue
import threading
import time
import traceback
import warnings
from pathlib import Path

from aiohttp import WSMsgType, web
from aiohttp.http_exceptions import HttpProcessingError

from ..base.safety import UserError
from .session import CommandError, LiveSim

STATIC = Path(__file__).resolve().parent / "static"
MAX_MESSAGE = 16 * 1024          # bytes of one client message
MAX_QUEUED = 256                 # commands waiting for the simulation thread
TYPES = {"set", "pause", "resume", "step", "reset", "drop", "save_maps", "save_scene", "ping"}
MIME = {".html": "text/html", ".js": "text/javascript", ".css": "text/css",
        ".json": "application/json", ".png": "image/png", ".txt": "text/plain",
        ".wgsl": "text/plain", ".ts": "text/plain", ".glb": "model/gltf-binary"}


class ViewerError(UserError, RuntimeError):
    """The viewer cannot start (its files are missing, the port is taken, the host is not an
    address here...); the command line shows its message."""


def static_files(root: Path = STATIC) -> dict[str, Path]:
    """{URL path under /static/: file} of every regular file under ``root`` (no links)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and not p.is_symlink():
            out[p.relative_to(root).as_posix()] = p
    need = ("index.html", "viewer.js", "vendor/three/build/three.module.js",
            "vendor/three/build/three.webgpu.js")
    missing = [n for n in need if n not in out]
    if missing:
        raise ViewerError(f"the viewer's files are missing from {root} ({', '.join(missing)}): "
                          "this install was built without its front end. Reinstall dropsim "
                          "with npm available, or, in a source checkout, run "
                          "python tools/vendor_frontend.py")
    return out


def csp(index_html: str) -> str:
    """The Content-Security-Policy of every response: this server's own scripts, plus the
    page's inline import map (allowed by its hash), and nothing from elsewhere."""
    import base64
    import hashlib
    import re

    hashes = ["'sha256-%s'" % base64.b64encode(hashlib.sha256(m.encode()).digest()).decode()
              for m in re.findall(r'<script type="importmap">(.*?)</script>', index_html, re.S)]
    return ("default-src 'self'; script-src 'self' " + " ".join(hashes) +
            "; img-src 'self' blob: data:; connect-src 'self' ws: wss:; "
            "style-src 'self' 'unsafe-inline'")


class Client:
    """One WebSocket: the newest frame not yet sent, and text messages to send."""

    def __init__(self, ws, cid):
        self.ws, self.id = ws, cid
        self.frame: bytes | None = None
        self.texts: list[str] = []
        self.wake = asyncio.Event()
        self.frames_sent = 0

    async def sender(self):
        while not self.ws.closed:
            await self.wake.wait()
            self.wake.clear()
            texts, self.texts = self.texts, []
            frame, self.frame = self.frame, None
            try:
                for t in texts:
                    await self.ws.send_str(t)
                if frame is not None:
                    await self.ws.send_bytes(frame)
                    self.frames_sent += 1
            except (ConnectionError, RuntimeError):
                return


class _BadRequestLine(logging.Filter):
    """aiohttp answers a malformed HTTP request (a path over 8,190 bytes, raw non-ASCII, a
    duplicate Host, garbage) with 400 and logs it with a traceback; this keeps the log to one
    line a request (any web page can send those at the port)."""

    def filter(self, record):
        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, HttpProcessingError):
            text = str(getattr(exc, "message", "") or type(exc).__name__)
            first = (text.strip().splitlines() or [""])[0][:120]
            record.msg = "dropsim view: refused a malformed HTTP request (400: %s)"
            record.args = (first,)
            record.exc_info = record.exc_text = None
            record.stack_info = None
        return True


def quiet_bad_requests():
    """Install :class:`_BadRequestLine` on aiohttp's server logger (once)."""
    log = logging.getLogger("aiohttp.server")
    if not any(isinstance(f, _BadRequestLine) for f in log.filters):
        log.addFilter(_BadRequestLine())


class SimThread(threading.Thread):
    """Steps the LiveSim; takes commands from a queue; publishes frames to the loop."""

    def __init__(self, sim: LiveSim, publish, reply, paused=False, realtime=True):
        super().__init__(name="dropsim-sim", daemon=True)
        self.sim = sim
        self.publish, self.reply = publish, reply
        self.commands: queue.Queue = queue.Queue(MAX_QUEUED)
        self.paused = paused
        self.realtime = realtime
        self.stop_flag = threading.Event()
        self.error: str | None = None
        self.frames = 0
        # the newest value of each control waiting to be set: a burst of `set`s of one key
        # (a dragged slider, a flood) takes one queue place and runs once
        self._sets: dict[str, tuple] = {}
        self._sets_lock = threading.Lock()

    def put(self, kind, msg, client):
        """Queue a client's command (queue.Full when too many wait); a `set` of a key that
        already waits replaces that one's value."""
        key = msg.get("key") if kind == "set" else None
        if isinstance(key, str):
            with self._sets_lock:
                if key in self._sets:
                    self._sets[key] = (msg, client)
                    return
                self._sets[key] = (msg, client)
            try:
                self.commands.put_nowait(("set-key", key, None))
            except queue.Full:
                with self._sets_lock:
                    self._sets.pop(key, None)
                raise
            return
        self.commands.put_nowait((kind, msg, client))

    def call(self, fn, *args):
        """Run ``fn(*args)`` on this thread; a concurrent Future of its result."""
        fut = concurrent.futures.Future()
        self.commands.put_nowait(("call", (fn, args, fut), None))
        return fut

    def run(self):
        next_t = time.perf_counter()
        self._send_frame()
        while not self.stop_flag.is_set():
            timeout = 0.05 if self.paused or self.error else max(0.0, next_t - time.perf_counter())
            try:
                item = self.commands.get(timeout=timeout) if timeout > 0 else \
                    self.commands.get_nowait()
            except queue.Empty:
                item = None
            if item is not None:
                self._handle(*item)
                # commands never hold frames back by more than a frame's time: once the
                # next frame is due (and a frame's time past it), the frame goes first
                if self.paused or self.error or \
                        time.perf_counter() < next_t + self.sim.frame_dt:
                    continue
            if self.paused or self.error:
                continue
            self._advance()
            next_t = max(next_t + self.sim.frame_dt, time.perf_counter()) if self.realtime \
                else time.perf_counter()

    def _advance(self):
        try:
            self.sim.step_frame()
        except Exception as exc:                   # the scene blew up: say so, keep serving
            self.error = f"{type(exc).__name__}: {exc}"
            self.reply(None, {"type": "error", "message": f"the simulation stopped: "
                                                          f"{self.error}; press reset"})
            return
        self.frames += 1
        self._send_frame()

    def _send_frame(self):
        self.publish(self.sim.frame_message(paused=self.paused or bool(self.error)))

    def _handle(self, kind, msg, client):
        sim = self.sim
        if kind == "set-key":
            with self._sets_lock:
                got = self._sets.pop(msg, None)
            if got is None:
                return
            kind, (msg, client) = "set", got
        if kind == "call":
            fn, args, fut = msg
            try:
                fut.set_result(fn(*args))
            except Exception as exc:
                fut.set_exception(exc)
            return
        t = msg["type"]
        try:
            if t == "set":
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    v = sim.set(msg.get("key"), msg.get("value"))
                self.reply(None, {"type": "controls", "controls": sim.controls,
                                  "changed": msg.get("key"), "value": v,
                                  "warnings": [str(w.message) for w in caught]})
                if self.paused:
                    self._send_frame()
            elif t == "pause":
                self.paused = True
                self._send_frame()
            elif t == "resume":
                self.paused = False
            elif t == "step":
                self.paused = True
                self._advance()
            elif t == "reset":
                sim.reset()
                self.error = None
                self.reply(None, {"type": "controls", "controls": sim.controls,
                                  "changed": "reset"})
                self._send_frame()
            elif t == "drop":
                slot = sim.add_drop(msg.get("body"), msg.get("uv"),
                                    msg.get("radius", 2.5e-3))
                sim.paint(0.0)
                self.reply(client, {"type": "dropped", "slot": slot, "body": msg.get("body"),
                                    "uv": msg.get("uv")})
                self._send_frame()
            elif t in ("save_maps", "save_scene"):
                try:
                    name = sim.save_maps() if t == "save_maps" else sim.save_scene()
                except CommandError:
                    raise
                except (OSError, ValueError) as exc:    # a full disk, a bad target: say so
                    raise CommandError(f"cannot save: {getattr(exc, 'strerror', None) or exc}") \
                        from None
                self.reply(client, {"type": "saved", "what": t[5:], "name": name,
                                    "url": f"/download/{name}"})
            elif t == "ping":
                self.reply(client, {"type": "pong"})
        except CommandError as exc:
            self.reply(client, {"type": "error", "message": str(exc), "request": t})
        except Exception as exc:                    # a bug: report it, keep running
            traceback.print_exc()
            self.reply(client, {"type": "error", "request": t,
                                "message": f"{type(exc).__name__}: {exc}"})


async def listen(server, app):
    """Serve ``app`` on ``server.host``:``server.port`` (a free port for 0): sets
    ``server.runner``, the port taken and ``server.hosts`` (its own host names); ViewerError
    when the address cannot be had."""
    server.runner = web.AppRunner(app, access_log=None, shutdown_timeout=0.25)
    await server.runner.setup()
    site = web.TCPSite(server.runner, server.host, server.port)
    try:
        await site.start()
    except OSError as exc:
        await server.runner.cleanup()
        raise ViewerError(f"cannot listen on {server.host}:{server.port} ({exc.strerror or exc});"
                          " choose another --port, or leave it out for a free one") from None
    server.port = server.runner.addresses[0][1]
    for h in {server.host, "127.0.0.1", "localhost", "[::1]"}:
        server.hosts.add(f"{h}:{server.port}")


async def guarded(server, request, handler):
    """Answer ``request`` only for the server's own host names (``server.hosts``, any with
    ``server.wildcard``) and its own origin, with ``server.csp`` and no caching."""
    if not server.wildcard and request.host not in server.hosts:
        return web.Response(status=403, text="unknown host name\n")
    origin = request.headers.get("Origin")
    if origin is not None and origin.split("://", 1)[-1] != request.host:
        return web.Response(status=403, text="cross-origin requests are refused\n")
    resp = await handler(request)
    resp.headers.setdefault("Content-Security-Policy", server.csp)
    resp.headers.setdefault("X-Content-Type-Options", "nosniff")
    resp.headers.setdefault("Cache-Control", "no-store")
    return resp


class Viewer:
    """The server: ``await start()``, ``url``, ``await stop()``."""

    def __init__(self, sim: LiveSim, host: str = "127.0.0.1", port: int = 0, paused=False,
                 realtime=True):
        self.sim, self.host, self.port = sim, host, port
        self.files = static_files()
        self.clients: dict[int, Client] = {}
        self._next_id = 0
        self._paused, self._realtime = paused, realtime
        self.thread: SimThread | None = None
        self.runner: web.AppRunner | None = None
        self.hosts: set[str] = set()
        self.latest: bytes | None = None
        self.csp = csp(self.files["index.html"].read_text())

    # ------------------------------------------------------------------ life
    async def start(self) -> str:
        self.loop = asyncio.get_running_loop()
        app = web.Application(middlewares=[self._guard], client_max_size=MAX_MESSAGE)
        app.router.add_get("/", self._index)
        app.router.add_get("/static/{path:.*}", self._static)
        app.router.add_get("/mesh/{body}", self._mesh)
        app.router.add_get("/texture/{body}/{name}", self._texture)
        app.router.add_get("/download/{name}", self._download)
        app.router.add_get("/ws", self._ws)
        quiet_bad_requests()
        await listen(self, app)
        # (no await from here on: a handler never runs before the thread exists)
        self.thread = SimThread(self.sim, self._publish_threadsafe, self._reply_threadsafe,
                                self._paused, self._realtime)
        self.thread.start()
        return self.url

    @property
    def url(self) -> str:
        h = "127.0.0.1" if self.host in ("0.0.0.0", "::", "") else self.host
        return f"http://{h}:{self.port}/"

    async def stop(self):
        if self.thread is not None:
            self.thread.stop_flag.set()
        for c in list(self.clients.values()):
            try:
                await asyncio.wait_for(c.ws.close(), 0.25)
            except (asyncio.TimeoutError, ConnectionError, RuntimeError):
                pass
        if self.runner is not None:
            await self.runner.cleanup()
        if self.thread is not None:
            self.thread.join(1.0)

    # ------------------------------------------------------------------ from the thread
    def _publish_threadsafe(self, data: bytes):
        self.loop.call_soon_threadsafe(self._publish, data)

    def _publish(self, data: bytes):
        self.latest = data
        for c in self.clients.values():
            c.frame = data
            c.wake.set()

    def _reply_threadsafe(self, client, msg: dict):
        text = json.dumps(msg, allow_nan=False)
        self.loop.call_soon_threadsafe(self._reply, client, text)

    def _reply(self, client, text: str):
        targets = self.clients.values() if client is None else \
            [self.clients[client]] if client in self.clients else []
        for c in targets:
            c.texts.append(text)
            c.wake.set()

    # ------------------------------------------------------------------ HTTP
    @property
    def wildcard(self) -> bool:
        """Listening on every address (``--host 0.0.0.0``): any host name may reach it."""
        return self.host in ("0.0.0.0", "::", "")

    @web.middleware
    async def _guard(self, request, handler):
        return await guarded(self, request, handler)

    async def _index(self, request):
        return self._file("index.html")

    def _file(self, name):
        p = self.files.get(name)
        if p is None:
            raise web.HTTPNotFound(text="no such file\n")
        return web.Response(body=p.read_bytes(),
                            content_type=MIME.get(p.suffix, "application/octet-stream"))

    async def _static(self, request):
        return self._file(request.match_info["path"])

    def _body_index(self, request):
        try:
            i = int(request.match_info["body"])
        except ValueError:
            raise web.HTTPNotFound(text="no such body\n") from None
        if not 0 <= i < len(self.sim.scene.bodies):
            raise web.HTTPNotFound(text="no such body\n")
        return i

    async def _on_thread(self, fn, *args):
        try:
            return await asyncio.wrap_future(self.thread.call(fn, *args))
        except queue.Full:
            raise web.HTTPServiceUnavailable(text="busy\n") from None

    async def _mesh(self, request):
        i = self._body_index(request)
        data = await self._on_thread(self.sim.mesh_message, i)
        return web.Response(body=data, content_type="application/octet-stream")

    async def _texture(self, request):
        i = self._body_index(request)
        name = request.match_info["name"].removesuffix(".png")
        try:
            data = await self._on_thread(self.sim.texture_png, i, name)
        except CommandError as exc:
            raise web.HTTPNotFound(text=f"{exc}\n") from None
        return web.Response(body=data, content_type="image/png")

    async def _download(self, request):
        p = self.sim.saved.get(request.match_info["name"])
        if p is None or not p.is_file():
            raise web.HTTPNotFound(text="no such download\n")
        return web.FileResponse(p, headers={"Content-Disposition":
                                            f'attachment; filename="{p.name}"'})

    # ------------------------------------------------------------------ WebSocket
    async def _ws(self, request):
        ws = web.WebSocketResponse(max_msg_size=1 << 20, heartbeat=20.0, compress=False)
        await ws.prepare(request)
        cid = self._next_id
        self._next_id += 1
        c = Client(ws, cid)
        self.clients[cid] = c            # registered and removed in one try/finally
        sender = asyncio.create_task(c.sender())
        try:
            try:
                hello = json.dumps(await asyncio.wrap_future(self.thread.call(self.sim.hello)))
            except queue.Full:           # the simulation is swamped: say so in the stream, close
                await ws.send_str(json.dumps({"type": "error", "message": "the viewer is busy "
                                              "(too many requests waiting); reload the page"}))
                await ws.close()
                return ws
            c.texts.append(hello)   # (after the await: the sender swaps the list meanwhile)
            c.frame = self.latest
            c.wake.set()
            async for m in ws:
                if m.type == WSMsgType.TEXT:
                    self._command(c, m.data)
                elif m.type == WSMsgType.BINARY:
                    self._error(c, "binary messages are not accepted; send JSON text")
                elif m.type == WSMsgType.ERROR:
                    break
        finally:
            self.clients.pop(cid, None)
            c.wake.set()
            sender.cancel()
        return ws

    def _error(self, c: Client, message: str):
        c.texts.append(json.dumps({"type": "error", "message": message}))
        c.wake.set()

    def _command(self, c: Client, text: str):
        if len(text.encode()) > MAX_MESSAGE:
            return self._error(c, f"message of {len(text.encode())} bytes refused: at most "
                                  f"{MAX_MESSAGE}")
        try:
            msg = json.loads(text)
        except (ValueError, RecursionError):
            return self._error(c, "not JSON: send a JSON object such as {\"type\": \"pause\"}")
        if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
            return self._error(c, "a message is a JSON object with a \"type\"")
        if msg["type"] not in TYPES:
            return self._error(c, f"unknown message type {msg['type'][:40]!r}; the types are: "
                                  f"{', '.join(sorted(TYPES))}")
        try:
            self.thread.put(msg["type"], msg, c.id)
        except queue.Full:
            self._error(c, "too many requests waiting; slow down")


async def serve(sim: LiveSim, host="127.0.0.1", port=0, paused=False, on_url=None,
                stop: asyncio.Event | None = None):
    """Run the viewer until ``stop`` is set (or the task is cancelled)."""
    v = Viewer(sim, host, port, paused)
    url = await v.start()
    if on_url is not None:
        on_url(url, v)
    try:
        await (stop or asyncio.Event()).wait()
    finally:
        await v.stop()
