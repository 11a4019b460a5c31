"""`dropsim view` without a browser: the live session's controls (validated like scene files,
physically right), the frame format, saving, and the server's robustness (files, hosts,
malformed and oversized messages, two clients, reconnects, Ctrl-C)."""

import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import InThread, wait_for_url

from dropsim.io.scenefile import load_scene, parse_scene
from dropsim.viewer.session import CommandError, LiveSim, LiveTransform, unpack


def plane_spec(tmp_path=None, **material):
    data = {"name": "slope",
            "simulation": {"fps": 30, "substeps": 10, "capacity": 500},
            "environment": {"kill_plane": -1.0},
            "bodies": [{"name": "plate", "mesh": "builtin:plane", "scale": 0.2,
                        "resolution": 128,
                        "material": {"pinning": 0.0, "mu_kinetic": 0.02, "beta": 5.0,
                                     **material}}]}
    return parse_scene(data, tmp_path, name="slope")


def downhill(sim):
    """World direction gravity pulls along the (tilted) plate."""
    b = sim.scene.bodies[0]
    n = b.matrix(sim.scene.time)[:3, :3] @ np.array([0.0, 1.0, 0.0])
    g = np.array(sim.scene.environment.gravity)
    gt = g - (g @ n) * n
    return gt / np.linalg.norm(gt)


@pytest.mark.parametrize("tilt", [[0.0, 25.0], [0.0, -25.0], [30.0, 0.0], [-15.0, 40.0]])
def test_the_tilt_control_turns_the_body_and_the_drops_run_downhill(tilt):
    sim = LiveSim(plane_spec(), resolution=128)
    for uv in ([0.5, 0.5], [0.3, 0.6], [0.7, 0.4]):
        sim.add_drop(0, uv, radius=2e-3)
    sim.set("tilt", tilt)
    for _ in range(4):
        sim.step_frame()
    d = sim.scene.droplets()
    on = d["phase"] == 1
    v = d["world_velocity"][on & (d["mass"] > 1e-6)]
    assert len(v) >= 3
    mean = v.mean(0)
    assert np.linalg.norm(mean) > 0.01                       # they slide
    cos = mean @ downhill(sim) / np.linalg.norm(mean)
    assert cos > 0.95, (tilt, mean, downhill(sim))
    # the body turned by the tilt: its normal is R_x R_z (0, 1, 0)
    from scipy.spatial.transform import Rotation

    n = sim.scene.bodies[0].matrix(0.0)[:3, :3] @ [0, 1, 0]
    want = Rotation.from_euler("xz", tilt, degrees=True).as_matrix() @ [0, 1, 0]
    assert np.allclose(n, want, atol=1e-9)


def test_spin_keeps_its_angle_when_changed_and_reports_its_rate():
    t = LiveTransform(np.eye(4))
    t.set_spin(2.0, 0.0)
    a1 = t.angle(0.5)
    t.set_spin(-1.0, 0.5)
    assert t.angle(0.5) == pytest.approx(a1) and t.angle(1.5) == pytest.approx(a1 - 1.0)
    assert np.allclose(t.angular(1.0)[0], [0, -1.0, 0])
    R = t(1.5)[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)


def test_bad_control_values_are_refused_with_the_reason_and_change_nothing():
    sim = LiveSim(plane_spec(), resolution=64)
    before = json.dumps(sim.controls)
    bad = [("tilt", [0]), ("tilt", "up"), ("wind", [1, 2]), ("wind", [1, 2, float("nan")]),
           ("wind", [1e9, 0, 0]), ("rain", 5.0), ("rain", -1), ("spin", True),
           ("mu_kinetic", 11), ("contact_angle", 0), ("receding_angle", 150),
           ("trail_subdivision", 2.5), ("trail_subdivision", 7), ("bridge_radius", "x"),
           ("nonsense", 1), (None, 1)]
    for key, value in bad:
        with pytest.raises(CommandError) as e:
            sim.set(key, value)
        assert str(e.value), (key, value)
    assert json.dumps(sim.controls) == before
    with pytest.raises(CommandError, match="no rain"):
        sim.set("rain", 5.0)
    with pytest.raises(CommandError, match="receding_angle"):
        sim.set("receding_angle", 150)            # above the advancing angle (100)
    for body, uv in ((1, [0.5, 0.5]), (0, [2, 0.5]), (0, [0.5]), ("0", [0.5, 0.5]),
                     (0, [float("inf"), 0.5])):
        with pytest.raises(CommandError):
            sim.add_drop(body, uv)
    assert sim.scene.counts()["surface"] == 0


def test_controls_change_the_simulation():
    sim = LiveSim(plane_spec(), resolution=64)
    sim.set("mu_kinetic", 0.5)
    sim.set("contact_angle", 60)
    assert sim.scene.bodies[0].material.mu_kinetic == 0.5
    assert sim.scene.bodies[0].material.contact_angle == 60
    sim.set("wind", [4, 0, 1])
    assert sim.scene.environment.wind == (4.0, 0.0, 1.0)
    sim.set("trail_subdivision", 2)
    assert sim.scene.params.trail_subdivision == 2
    sim.set("bridge_radius", 7.5)
    assert sim.painters[0].params.bridge_radius == 7.5
    sim.set("tilt", [0, 20])
    sim.reset()                                   # starts over, keeps the settings
    assert sim.scene.time == 0 and sim.controls["tilt"] == [0.0, 20.0]
    assert sim.scene.bodies[0].material.mu_kinetic == 0.5


def test_rain_intensity_control_scales_the_rain():
    from dropsim.io.builtins import builtin_scene

    sim = LiveSim(builtin_scene("bunny")[0], resolution=64)
    r0 = sim._rain[0].water_flux
    sim.set("rain", 40.0)
    assert sim._rain[0].water_flux == pytest.approx(4 * r0, rel=1e-6)
    sim.set("rain", 0.0)
    added = sim.scene.added_mass
    sim.step_frame()
    assert sim.scene.added_mass == added          # rain off: nothing falls
    sim.set("rain", 10.0)
    for _ in range(3):
        sim.step_frame()
    assert sim.scene.added_mass > added


def test_frame_message_carries_maps_air_and_the_body_matrix():
    import cv2

    sim = LiveSim(plane_spec(), resolution=64)
    sim.add_drop(0, [0.25, 0.75], radius=3e-3)
    sim.scene.add_air_droplets([[0.0, 0.3, 0.0]], [[0.0, -1.0, 0.0]], 1e-5)
    sim.paint(0.0)
    h, payload = unpack(sim.frame_message())
    assert h["type"] == "frame" and h["stats"]["counts"]["surface"] == 1
    b = h["bodies"][0]
    M = np.array(b["matrix"]).reshape(4, 4).T                  # column-major, as three.js
    assert np.allclose(M, sim.scene.bodies[0].matrix(sim.scene.time))
    data = cv2.imdecode(np.frombuffer(payload[b["data"][0]:sum(b["data"])], np.uint8), 1)
    cov = data[::-1, :, 1]                                      # G; image row 0 is v = 1
    j, i = np.unravel_index(np.argmax(cov), cov.shape)
    assert abs((i + 0.5) / 64 - 0.25) < 0.05 and abs((j + 0.5) / 64 - 0.75) < 0.05
    air = np.frombuffer(payload[h["air"]["data"][0]:sum(h["air"]["data"])], "<f4").reshape(-1, 4)
    assert h["air"]["count"] == 1 and np.allclose(air[0, :3], [0, 0.3, 0], atol=1e-6)
    assert air[0, 3] == pytest.approx((3e-5 / (4 * math.pi * 1000)) ** (1 / 3) * 1.0, rel=0.5)
    for name in ("jump", "position", "islands", "force", "height", "normal", "wetness",
                 "coverage"):
        img = cv2.imdecode(np.frombuffer(sim.texture_png(0, name), np.uint8), -1)
        assert img.shape[:2] == (64, 64), name
    with pytest.raises(CommandError):
        sim.texture_png(0, "../etc/passwd")


def test_saved_scene_loads_back_with_the_live_settings(tmp_path):
    sim = LiveSim(plane_spec(tmp_path), resolution=64, out_dir=tmp_path / "saves")
    sim.set("tilt", [10, -20])
    sim.set("spin", 0.5)
    sim.set("mu_kinetic", 0.3)
    sim.set("wind", [2, 0, 0])
    name = sim.save_scene()
    spec = load_scene(tmp_path / "saves" / name)
    b = spec.bodies[0]
    assert b.material.mu_kinetic == 0.3 and spec.environment.wind == (2.0, 0.0, 0.0)
    assert b.angular_velocity == (0.0, 0.5, 0.0)
    from dropsim.geometry.transforms import rigid

    start = LiveTransform(rigid((0, 0, 0), (0, 0, 0)))      # the plate's placement
    start.set_tilt(10, -20)                                  # at spin angle 0
    assert np.allclose(rigid(b.translate, b.rotate), start(0.0), atol=1e-9)
    # a second save never overwrites the first
    name2 = sim.save_scene()
    assert name2 != name and (tmp_path / "saves" / name).exists()
    z = sim.save_maps()
    import zipfile

    with zipfile.ZipFile(tmp_path / "saves" / z) as zf:
        names = zf.namelist()
    assert {"plate_height.0000.exr", "plate_normal.0000.png", "plate_wetness.0000.png",
            "plate_coverage.0000.png", "plate.obj", "plate.glb", "air.0000.npz",
            "frame.json"} <= set(names)


# ---------------------------------------------------------------------- the server
class Served(InThread):
    """The viewer on a free port, in a thread with its own event loop."""

    def __init__(self, sim, **kw):
        from dropsim.viewer.server import Viewer

        self.viewer = Viewer(sim, **kw)
        super().__init__(self.viewer)


@pytest.fixture
def served():
    s = Served(LiveSim(plane_spec(), resolution=64))
    yield s
    s.close()


def _get(url, path, host=None):
    import http.client
    from urllib.parse import urlsplit

    u = urlsplit(url)
    c = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
    c.putrequest("GET", path, skip_host=host is not None)
    if host is not None:
        c.putheader("Host", host)
    c.endheaders()
    r = c.getresponse()
    return r.status, r.read()


def test_only_the_servers_own_files_are_served(served):
    assert _get(served.url, "/")[0] == 200
    assert _get(served.url, "/static/viewer.js")[0] == 200
    for path in ("/static/../server.py", "/static/..%2fserver.py", "/static/%2e%2e/session.py",
                 "/static//etc/passwd", "/static/vendor/../../server.py", "/../../etc/passwd",
                 "/static/vendor", "/download/../session.py", "/download/x.zip",
                 "/texture/0/../../x", "/texture/9/jump.png", "/mesh/-1", "/mesh/x"):
        status, body = _get(served.url, path)
        assert status == 404, (path, status)
        assert b"import" not in body
    assert _get(served.url, "/texture/0/jump.png")[0] == 200
    # a page on another host name (DNS rebinding) is refused
    assert _get(served.url, "/", host="evil.example:80")[0] == 403


def _ws_session(url, script):
    """Run ``script(ws, recv_text, recv_frame)`` against the server."""
    import aiohttp

    async def main():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url + "ws") as ws:
                async def recv(kind, want=None, limit=60):
                    for _ in range(limit):
                        m = await asyncio.wait_for(ws.receive(), 30)
                        if kind == "text" and m.type == aiohttp.WSMsgType.TEXT:
                            d = json.loads(m.data)
                            if want is None or d["type"] == want:
                                return d
                        if kind == "frame" and m.type == aiohttp.WSMsgType.BINARY:
                            return unpack(m.data)[0]
                    raise AssertionError(f"no {kind} {want or ''} message")
                return await script(ws, recv)
    return asyncio.run(main())


def test_malformed_oversized_and_out_of_range_messages_are_refused_and_frames_go_on(served):
    async def script(ws, recv):
        hello = await recv("text", "hello")
        assert hello["bodies"][0]["name"] == "plate"
        f0 = (await recv("frame"))["stats"]["frame"]
        for bad, says in (("not json", "not JSON"), ("[1, 2]", "JSON object"),
                          ('{"type": "launch"}', "unknown message type"),
                          ("{" * 100000, "refused"),
                          ('{"type": "set", "key": "tilt", "value": [0, 999]}', "tilt"),
                          ('{"type": "set", "key": "wind", "value": "storm"}', "wind"),
                          ('{"type": "drop", "body": 0, "uv": [7, 7]}', "uv"),
                          ('{"type": "drop", "body": 3, "uv": [0.5, 0.5]}', "body")):
            await ws.send_str(bad)
            err = await recv("text", "error")
            assert says in err["message"], (bad[:40], err)
        await ws.send_bytes(b"\x00\x01")
        assert "binary" in (await recv("text", "error"))["message"]
        f1 = (await recv("frame"))["stats"]["frame"]
        f2 = (await recv("frame"))["stats"]["frame"]
        assert f2 > f1 >= f0                          # the simulation went on
        await ws.send_str('{"type": "set", "key": "tilt", "value": [0, 15]}')
        ok = await recv("text", "controls")
        assert ok["controls"]["tilt"] == [0.0, 15.0]
    _ws_session(served.url, script)


def test_two_clients_get_frames_and_a_reconnect_works(served):
    async def both():
        import aiohttp

        async with aiohttp.ClientSession() as s:
            a = await s.ws_connect(served.url + "ws")
            b = await s.ws_connect(served.url + "ws")
            seen = {id(a): 0, id(b): 0}

            async def count(ws):
                while seen[id(ws)] < 5:
                    m = await asyncio.wait_for(ws.receive(), 30)
                    if m.type == aiohttp.WSMsgType.BINARY:
                        seen[id(ws)] += 1
            await asyncio.gather(count(a), count(b))
            await a.close()
            c = await s.ws_connect(served.url + "ws")         # a reconnect
            await count(c) if seen.setdefault(id(c), 0) == 0 else None
            await b.close()
            await c.close()
            return list(seen.values())
    assert all(n >= 5 for n in asyncio.run(both()))


def test_pause_step_drop_and_save_over_the_socket(served, tmp_path):
    served.viewer.sim.out_dir = tmp_path

    async def script(ws, recv):
        await recv("text", "hello")
        await ws.send_str('{"type": "pause"}')
        while not (await recv("frame"))["paused"]:
            pass
        await ws.send_str('{"type": "drop", "body": 0, "uv": [0.4, 0.6]}')
        d = await recv("text", "dropped")
        assert d["uv"] == [0.4, 0.6]
        fr = await recv("frame")
        n = fr["stats"]["frame"]
        assert fr["stats"]["counts"]["surface"] == 1
        await ws.send_str('{"type": "step"}')
        while (fr := await recv("frame"))["stats"]["frame"] == n:
            pass
        assert fr["stats"]["frame"] == n + 1 and fr["paused"]
        await ws.send_str('{"type": "save_scene"}')
        s = await recv("text", "saved")
        return s
    s = _ws_session(served.url, script)
    status, body = _get(served.url, s["url"])
    assert status == 200 and b"[[bodies]]" in body
    assert load_scene(tmp_path / s["name"]).bodies[0].name == "plate"


@pytest.mark.slow
def test_dropsim_view_prints_its_url_and_stops_on_ctrl_c_within_a_second(tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "dropsim", "view", "--builtin", "facet",
                          "--resolution", "64", "-o", str(tmp_path)], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, env=env)
    url, lines = wait_for_url(p)
    assert url, "".join(lines)
    assert _get(url, "/")[0] == 200
    t = time.time()
    p.send_signal(signal.SIGINT)
    p.wait(10)
    assert time.time() - t < 1.0 and p.returncode == 0, p.stdout.read()


def test_view_refuses_bad_arguments_with_the_reason(tmp_path):
    from typer.testing import CliRunner

    from dropsim.cli.main import app

    r = CliRunner().invoke(app, ["view", str(tmp_path / "nothing.toml")])
    assert r.exit_code == 2 and "no such file" in r.output
    (tmp_path / "x.txt").write_text("hello")
    r = CliRunner().invoke(app, ["view", str(tmp_path / "x.txt")])
    assert r.exit_code == 2 and "not a scene" in r.output
    r = CliRunner().invoke(app, ["view"])
    assert r.exit_code != 0 and "--builtin" in r.output
    r = CliRunner().invoke(app, ["view", "--builtin", "bunnny"])
    assert r.exit_code == 2 and "did you mean 'bunny'" in r.output
    r = CliRunner().invoke(app, ["view", "--builtin", "bunny", "--port", "70000"])
    assert r.exit_code != 0 and "--port" in r.output


def test_a_taken_port_is_a_clear_error(served):
    from dropsim.viewer.server import Viewer, ViewerError

    port = served.viewer.port

    async def go():
        v = Viewer(served.viewer.sim, port=port)
        with pytest.raises(ViewerError, match="--port"):
            await v.start()
    asyncio.run(go())


def test_another_host_is_warned_about(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from dropsim.cli import view
    from dropsim.cli.main import app

    seen = {}

    async def fake_serve(sim, host, port, paused, open_browser):
        seen["host"] = host
    monkeypatch.setattr(view, "_serve", fake_serve)
    r = CliRunner().invoke(app, ["view", "--builtin", "facet", "--resolution", "32",
                                 "--host", "0.0.0.0", "-o", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert "warning" in r.output and "anyone who can reach" in r.output
    assert seen["host"] == "0.0.0.0"


def test_cross_origin_requests_are_refused_and_a_wildcard_host_accepts_any_name(served):
    import aiohttp
    from aiohttp.test_utils import make_mocked_request

    from dropsim.viewer.server import Viewer

    async def ws_from(origin):
        async with aiohttp.ClientSession() as s:
            try:
                async with s.ws_connect(served.url + "ws", headers={"Origin": origin}):
                    return "open"
            except aiohttp.WSServerHandshakeError as exc:
                return exc.status
    assert asyncio.run(ws_from("http://evil.example")) == 403        # another site's page
    assert asyncio.run(ws_from(served.url.rstrip("/"))) == "open"     # the viewer's own page

    async def ok(request):
        from aiohttp import web
        return web.Response(text="ok")

    async def guard(v, host, origin=None):
        headers = {"Host": host, **({"Origin": origin} if origin else {})}
        return (await v._guard(make_mocked_request("GET", "/", headers=headers), ok)).status
    wide = Viewer(served.viewer.sim, host="0.0.0.0", port=8000)        # not started
    wide.hosts = {"0.0.0.0:8000", "127.0.0.1:8000"}
    assert asyncio.run(guard(wide, "192.168.1.20:8000")) == 200        # --host 0.0.0.0: LAN
    assert asyncio.run(guard(wide, "192.168.1.20:8000", "http://evil.example")) == 403
    assert asyncio.run(guard(served.viewer, "192.168.1.20:8000")) == 403   # loopback only


def test_a_bare_mesh_gets_rain_over_it():
    from pathlib import Path

    from dropsim.cli.view import load_target

    mesh = Path(__file__).parent / "data" / "blender" / "sphere.glb"
    spec, note = load_target(str(mesh), None)
    assert "rain" in note and spec.emitters[0][0] == "rain"
    sim = LiveSim(spec, resolution=32)
    top = float((sim.scene.bodies[0].atlas.vertices[:, 1]).max())
    assert spec.emitters[0][1]["height"] > top                   # it falls onto the mesh
    for _ in range(3):
        sim.step_frame()
    assert sim.scene.counts()["air"] + sim.scene.counts()["surface"] > 0
