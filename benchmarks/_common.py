"""Helpers shared by the benchmarks: a machine yardstick, peak memory, table printing, the
scattered-droplet scene of the frame benchmarks."""

from __future__ import annotations

import json
import platform
import resource
import time
from pathlib import Path

import numpy as np


def yardstick(repeat: int = 5) -> float:
    """Seconds for a fixed numpy workload (sort 2^22 float32), best of ``repeat``.

    Every benchmark reports its times also as multiples of this, measured in the same run, so
    numbers from different (shared, noisy) machines can be compared.
    """
    x = np.random.default_rng(0).random(1 << 22, dtype=np.float32)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        np.sort(x)
        best = min(best, time.perf_counter() - t)
    return best


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def rss_mb() -> float:
    """Resident memory of this process now (MB)."""
    import os

    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def warp_bytes(*objs) -> int:
    """Bytes of every Warp array reachable from ``objs`` (attributes, Warp struct fields,
    lists, tuples, dicts; hash grids by their point capacity), each array counted once."""
    import warp as wp

    seen, total, stack = set(), 0, list(objs)
    while stack:
        o = stack.pop()
        if id(o) in seen or o is None or isinstance(o, (int, float, str, bytes, np.ndarray)):
            continue
        seen.add(id(o))
        if isinstance(o, wp.array):
            total += o.capacity if o.capacity else o.size * wp.types.type_size_in_bytes(o.dtype)
            continue
        if isinstance(o, (list, tuple, set)):
            stack.extend(o)
        elif isinstance(o, dict):
            stack.extend(o.values())
        elif hasattr(o, "_cls") and hasattr(o, "_ctype"):           # a Warp struct instance
            stack.extend(getattr(o, k) for k in o._cls.vars)
        elif hasattr(o, "__dict__") and type(o).__module__.startswith("dropsim"):
            stack.extend(vars(o).values())
    return total


def print_table(rows: list[dict], cols: list[str]):
    w = {c: max(len(c), *(len(str(r.get(c, ""))) for r in rows)) for c in cols}
    print("  ".join(c.rjust(w[c]) for c in cols))
    for r in rows:
        print("  ".join(str(r.get(c, "")).rjust(w[c]) for c in cols))


def write_json(path, payload):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"machine": {"python": platform.python_version(), "platform": platform.platform(),
                           "processor": platform.processor()}, **payload}
    path.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {path}")


def frame_scene(atlas, n, device, pinning=0.5):
    """(scene, body) of the frame benchmarks: the scene `dropsim bench` measures (the settings
    of the paper's tables 2 and 3; :func:`dropsim.bench.tables.frame_scene`)."""
    from dropsim.bench.tables import frame_scene as scene

    return scene(atlas, n, device) if pinning == 0.5 else scene(atlas, n, device,
                                                                 pinning=pinning)
