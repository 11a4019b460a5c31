import functools
import warnings

import numpy as np
import pytest

from dropsim import shapes
from dropsim.geometry.atlas import bake
from dropsim.backend import cuda_available

DEVICES = ["cpu"] + (["cuda:0"] if cuda_available() else [])


def pytest_collection_modifyitems(config, items):
    """The slow tests first (in their order), then the others: with pytest-xdist the long
    ones start while the short ones fill the gaps, instead of one long test running alone at
    the end (the longest-first rule of scheduling)."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@functools.lru_cache(maxsize=None)
def baked(name: str, resolution: int = 256, **kw):
    """Bake a built-in mesh once per test session (atlases are read-only in the tests)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = shapes.builtin(name) if not kw else getattr(shapes, name.replace("-", "_"))(**kw)
    return mesh, bake(mesh, resolution)


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


LIT_SCENE = """
name = "lit"
[simulation]
fps = 30
substeps = 10
frames = 3
[[bodies]]
name = "plate"
mesh = "builtin:plane"
scale = 0.1
resolution = 256
[bodies.material]
contact_angle = 60.0
[[emitters]]
type = "drops"
positions = [%s]
mass = 4e-5
[maps]
bridge = false
"""
#: droplet centres (x, z) on the 0.1 m plate; u = x / 0.1 + 1/2, v = 1/2 - z / 0.1
LIT_XZ = [(x, z) for x in (-0.025, 0.0, 0.025) for z in (-0.025, 0.0, 0.025)]


@pytest.fixture(scope="session")
def lit_run(tmp_path_factory):
    """A run folder: nine resting droplets on a 0.1 m plate, 3 frames (for the renderers of
    other tools: each droplet must look lit from the light's side)."""
    import subprocess
    import sys

    root = tmp_path_factory.mktemp("lit")
    pos = ", ".join(f"[{x}, 0.004, {z}]" for x, z in LIT_XZ)
    (root / "lit.toml").write_text(LIT_SCENE % pos)
    r = subprocess.run([sys.executable, "-m", "dropsim", "simulate", str(root / "lit.toml"),
                        "-o", str(root / "run")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return root / "run"


def records(folder) -> list:
    """Every frame record of a run folder (frames.jsonl, or a version-1 manifest's)."""
    from dropsim.io.run import read_manifest, read_records

    return list(read_records(folder, read_manifest(folder)))


def rewrite_records(folder, recs):
    """Replace a run folder's records (frames.jsonl and its index) with ``recs`` (tests that
    damage a record)."""
    import json
    from pathlib import Path

    from dropsim.io.records import RecordWriter

    folder = Path(folder)
    (folder / "frames.jsonl").unlink()
    (folder / "frames.idx").unlink()
    with RecordWriter(folder) as w:
        for r in recs:
            w.append(r)
    man = json.loads((folder / "manifest.json").read_text())
    man["frames"] = len(recs)
    (folder / "manifest.json").write_text(json.dumps(man))


class InThread:
    """A server with ``async start()`` (returning its URL) and ``async stop()``, run on a
    free port in a thread with its own event loop: ``.url``, ``.close()``."""

    def __init__(self, server):
        import asyncio
        import threading

        self.server = server
        self.loop = asyncio.new_event_loop()
        ready = threading.Event()

        def run():
            asyncio.set_event_loop(self.loop)
            self.url = self.loop.run_until_complete(self.server.start())
            ready.set()
            self.loop.run_forever()

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        assert ready.wait(60)

    def close(self):
        import asyncio

        asyncio.run_coroutine_threadsafe(self.server.stop(), self.loop).result(10)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


def wait_for_url(proc, timeout: float = 120.0):
    """(the first http://127.0.0.1 URL a command prints, every line it printed until then);
    the URL is None when none came within ``timeout`` seconds."""
    import time

    lines = []
    t0 = time.time()
    while time.time() - t0 < timeout:
        line = proc.stdout.readline()
        lines.append(line)
        if "http://127.0.0.1:" in line:
            return line.split()[2], lines
    return None, lines
