"""The viewer under hostile input: every message value is checked for type and magnitude before
any arithmetic (a Hypothesis schema of the messages), a flood of `set`s takes one queue place a
key and never holds frames back, malformed HTTP gets 400 with one log line, a client that
connects to a swamped server is told so and removed, and the controls alone cannot fill the
pool (the rain and the trails scale back and come back)."""

from __future__ import annotations

import asyncio
import json
import logging
import queue
import socket
import time
from urllib.parse import urlsplit

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dropsim.io.scenefile import parse_scene
from dropsim.viewer.server import TYPES, SimThread
from dropsim.viewer.session import CONTROLS, CommandError, LiveSim
from test_viewer import Served, plane_spec

HUGE = 10 ** 400
values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.sampled_from([HUGE, -HUGE, 2 ** 63, -2 ** 64])
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner,
                                                                max_size=3),
    max_leaves=8)
keys = st.sampled_from(list(CONTROLS)) | values


@pytest.fixture(scope="module")
def sim():
    return LiveSim(plane_spec(), resolution=32)


@pytest.mark.slow
@settings(max_examples=300, deadline=None, database=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(key=keys, value=values)
def test_any_set_message_is_applied_or_refused_with_a_message(sim, key, value):
    before = json.dumps(sim.controls, sort_keys=True)
    try:
        v = sim.set(key, value)
    except CommandError as exc:
        assert str(exc) and len(str(exc)) < 400            # named, short (huge values cut)
        assert json.dumps(sim.controls, sort_keys=True) == before   # nothing changed
        return
    assert sim.controls[key] == v
    assert np.isfinite(np.asarray(v, dtype=float)).all()


@pytest.mark.slow
@settings(max_examples=200, deadline=None, database=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(body=values, uv=values, radius=values)
def test_any_drop_message_is_placed_or_refused_with_a_message(sim, body, uv, radius):
    n = sim.scene.counts()["surface"]
    try:
        sim.add_drop(body, uv, radius)
    except CommandError as exc:
        assert str(exc) and len(str(exc)) < 400
        assert sim.scene.counts()["surface"] == n
        return
    assert sim.scene.counts()["surface"] == n + 1


@pytest.mark.slow
@settings(max_examples=200, deadline=None, database=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(msg=st.dictionaries(st.sampled_from(["type", "key", "value", "body", "uv", "radius"]),
                           values | st.sampled_from(sorted(TYPES)), max_size=4) | values)
def test_any_websocket_text_gets_an_answer_and_never_an_exception(msg):
    """The server's parser: any JSON text is queued or answered with an error message."""
    from dropsim.viewer.server import Viewer

    class C:
        id = 1
        texts = []

        class wake:
            @staticmethod
            def set():
                pass

    v = Viewer.__new__(Viewer)
    v.thread = SimThread.__new__(SimThread)
    v.thread.commands = queue.Queue(4)
    v.thread._sets, v.thread._sets_lock = {}, __import__("threading").Lock()
    c = C()
    c.texts = []
    try:
        text = json.dumps(msg)
    except (ValueError, OverflowError):
        return
    v._command(c, text)
    queued = v.thread.commands.qsize()
    assert queued == 1 or (len(c.texts) == 1 and json.loads(c.texts[0])["type"] == "error")


def test_a_flood_of_sets_takes_one_place_a_key_and_runs_the_newest():
    sim = LiveSim(plane_spec(), resolution=32)
    t = SimThread(sim, publish=lambda data: None, reply=lambda c, m: None, paused=True)
    for k in range(2000):
        t.put("set", {"type": "set", "key": "mu_kinetic", "value": k / 4000}, None)
        t.put("set", {"type": "set", "key": "wind", "value": [k / 400, 0, 0]}, None)
    assert t.commands.qsize() == 2
    while not t.commands.empty():
        t._handle(*t.commands.get_nowait())
    assert sim.controls["mu_kinetic"] == 1999 / 4000 and sim.controls["wind"][0] == 1999 / 400
    for k in range(300):                       # other commands still fill the bounded queue
        try:
            t.put("ping", {"type": "ping"}, None)
        except queue.Full:
            break
    assert k < 300


@pytest.mark.slow
def test_frames_keep_coming_while_commands_flood_in():
    sim = LiveSim(plane_spec(), resolution=32)
    sent = []
    t = SimThread(sim, publish=lambda data: sent.append(time.perf_counter()),
                  reply=lambda c, m: None, paused=False)
    slow = sim.reset

    def reset_slowly():                         # a command that takes a frame's time
        time.sleep(sim.frame_dt)
        slow()

    sim.reset = reset_slowly
    for _ in range(200):
        t.commands.put_nowait(("reset", {"type": "reset"}, None))
    t.start()
    left = None
    try:                                        # (a busy machine takes longer: 60 s at most)
        t0 = time.perf_counter()
        while len(sent) <= 21 and time.perf_counter() - t0 < 60:
            time.sleep(0.01)
        left = t.commands.qsize()
    finally:
        t.stop_flag.set()
        t.join(10)
    assert len(sent) > 21, len(sent)            # frames went on (a reset sends one too)
    assert left > 100, left                     # ... while most of the flood still waited
    gaps = np.diff(sent[1:22])                  # (after the first, which compiles kernels)
    assert gaps.max() < 6 * sim.frame_dt + 0.5, gaps.max()


def test_malformed_http_gets_400_and_one_log_line(caplog):
    s = Served(LiveSim(plane_spec(), resolution=32), paused=True)
    u = urlsplit(s.url)
    try:
        caplog.set_level(logging.DEBUG, logger="aiohttp.server")
        for raw in (b"GET /" + b"a" * 9000 + b" HTTP/1.1\r\nHost: x\r\n\r\n",
                    "GET /\u00e9 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode(),
                    b"GET / HTTP/1.1\r\nHost: a\r\nHost: b\r\n\r\n",
                    b"GET / HTTP/1.1\nHost: a\n\n", b"\x00\x01garbage\r\n\r\n"):
            c = socket.create_connection((u.hostname, u.port), timeout=5)
            c.sendall(raw)
            assert c.recv(200).startswith(b"HTTP/1.0 400"), raw[:30]
            c.close()
        time.sleep(0.3)
    finally:
        s.close()
    recs = [r for r in caplog.records if r.name == "aiohttp.server"]
    assert recs and all(r.exc_info is None and "malformed HTTP request" in r.getMessage()
                        for r in recs)
    assert all("\n" not in r.getMessage() for r in recs)


@pytest.mark.slow
def test_a_client_of_a_swamped_server_is_told_and_removed():
    import aiohttp

    s = Served(LiveSim(plane_spec(), resolution=32), paused=True)
    th = s.viewer.thread

    def block():
        time.sleep(2.0)
    th.call(block)                                # the thread is busy for 2 s
    time.sleep(0.2)
    while True:                                   # and its queue is full
        try:
            th.commands.put_nowait(("ping", {"type": "ping"}, None))
        except queue.Full:
            break

    async def connect():
        async with aiohttp.ClientSession() as cs:
            async with cs.ws_connect(s.url.rstrip("/") + "/ws",
                                     headers={"Origin": s.url.rstrip("/")}) as ws:
                m = await ws.receive(timeout=10)
                return m
    try:
        m = asyncio.run(connect())
        assert m.type == aiohttp.WSMsgType.TEXT and "busy" in json.loads(m.data)["message"]
        time.sleep(0.2)
        assert not s.viewer.clients
    finally:
        time.sleep(2.0)
        s.close()


@pytest.mark.slow
def test_the_controls_alone_cannot_fill_the_pool():
    data = {"name": "storm", "simulation": {"fps": 30, "substeps": 5, "capacity": 3000},
            "environment": {"kill_plane": -1.0},
            "bodies": [{"name": "plate", "mesh": "builtin:plane", "scale": 0.3,
                        "resolution": 64, "material": {"pinning": 0.5}}],
            "emitters": [{"type": "rain", "intensity": 10.0, "height": 0.2,
                          "size": [0.3, 0.3]}]}
    sim = LiveSim(parse_scene(data, None, name="storm"), resolution=64)
    sim.set("rain", 1000.0)
    sim.set("trail_subdivision", 6)
    sim.set("tilt", [40.0, 0.0])
    scales, used = [], []
    for _ in range(90):
        sim.step_frame()                        # PoolFull here would fail the test
        scales.append(sim.guard)
        used.append(1 - sim.snapshot().counts()["free"] / 3000)
    assert min(scales) < 1.0 and max(used) < 0.95, (min(scales), max(used))
    assert sim.controls["rain"] == 1000.0       # the user's value is kept
    st_ = sim.stats()["guard"]
    assert (st_["scale"] < 1) == (st_["note"] is not None)
    sim.set("rain", 0.0)                         # the rain stops: the guard gives it back
    for _ in range(200):
        sim.step_frame()
        if sim.guard == 1.0:
            break
    assert sim.guard == 1.0 and sim.guard_note is None
