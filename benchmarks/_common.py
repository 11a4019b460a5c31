"""Helpers shared by the benchmarks: a machine yardstick, peak memory, table printing."""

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
