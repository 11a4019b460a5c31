"""`dropsim sweep` against running the same variants one by one on this machine.

Four wind variants of the built-in bunny scene (512^2 maps, ``--frames`` frames each), run
(a) one after another in this process (no start-up costs at all), (b) one after another as
``dropsim simulate`` commands (what a user does by hand: each pays Python's and Warp's start),
and (c) as ``dropsim sweep`` on a LocalCluster of ``--workers`` single-threaded processes.
Prints a table with the ratios to (b) and writes JSON.

    python benchmarks/bench_sweep.py [--frames 30] [--workers 2] [--out benchmarks/results/sweep.json]
"""

from __future__ import annotations

import argparse
import copy
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, write_json, yardstick  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/sweep.json")
    a = ap.parse_args()

    from dropsim import sweep as S
    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import parse_scene
    from dropsim.io.builtins import builtin_scene

    base = copy.deepcopy(builtin_scene("bunny")[0].raw)
    base["simulation"]["frames"] = a.frames
    for b in base["bodies"]:
        b["resolution"] = 512
    variants = S.plan(base, Path("."), {"environment.wind": [[0, 0, 0], [2, 0, 0], [4, 0, 0],
                                                             [0, 0, 3]]}, name="bunny")
    ys = yardstick()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        for v in variants:
            run_to_folder(parse_scene(copy.deepcopy(v.data), Path("."), name="bunny"),
                          tmp / "inproc" / v.name)
        inproc = time.perf_counter() - t
        lines = S.sweep_commands(variants, tmp / "cli", Path("."))
        t = time.perf_counter()
        for line in lines:
            argv = shlex.split(line)
            subprocess.run([sys.executable, "-m", "dropsim", *argv[1:]], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cli = time.perf_counter() - t
        t = time.perf_counter()
        rec = S.run_sweep(variants, tmp / "sweep", Path("."), "bunny", "builtin:bunny",
                          workers=a.workers, thumbs=False)
        sweep = time.perf_counter() - t
        assert rec["failed"] == 0, rec
    for name, s in (("one by one, in one process", inproc),
                    ("one by one, dropsim simulate each", cli),
                    (f"dropsim sweep, {a.workers} workers", sweep)):
        rows.append({"how": name, "seconds": round(s, 2), "x yardstick": round(s / ys, 1),
                     "speed-up vs simulate each": round(cli / s, 2)})
    print(f"4 variants of the bunny scene, {a.frames} frames each, 512^2 maps; "
          f"{os.cpu_count()} cores")
    print_table(rows, ["how", "seconds", "x yardstick", "speed-up vs simulate each"])
    write_json(a.out, {"benchmark": "sweep", "frames": a.frames, "workers": a.workers,
                       "cpus": os.cpu_count(), "yardstick_s": ys, "rows": rows})


if __name__ == "__main__":
    main()
