"""A long run with every output: does frame 20,000 cost what frame 100 costs?

A small scene whose droplet count is steady (droplets condensed on a level plate, where they
stay; the air files are written every frame though empty) runs ``--frames`` frames (default
20,000) through ``run_to_folder`` with maps, air npz and PLY, checkpoints at the default cadence
(every 100 frames). It prints the wall time per frame over the first and the last window of
``--window`` frames (after ``--warmup`` frames), their ratio, the bytes each frame adds to the
records (``frames.jsonl`` + ``frames.idx``), the size of the manifest and of the state file at
the start and at the end, and writes JSON to ``--out``.

    python benchmarks/bench_long_run.py [--frames 20000] [--window 500] [--warmup 200]
                                        [--out benchmarks/results/long_run.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, write_json, yardstick  # noqa: E402

SCENE = """
name = "steady"
[simulation]
fps = 30
substeps = 2
frames = {frames}
seed = 1
capacity = 1000
[[bodies]]
mesh = "builtin:plane"
name = "plate"
resolution = 64
[bodies.material]
pinning = 1.0
[[emitters]]
type = "condensation"
body = "plate"
count = 200
median_diameter = 0.002
[outputs]
ply = true
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20_000)
    ap.add_argument("--window", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--out", default="benchmarks/results/long_run.json")
    args = ap.parse_args(argv)
    if args.frames < args.warmup + 2 * args.window:
        ap.error("--frames must be at least --warmup + 2 --window")

    from dropsim.io import layout
    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import load_scene

    yard = yardstick()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "s.toml").write_text(SCENE.format(frames=args.frames))
        spec = load_scene(tmp / "s.toml")
        run = tmp / "run"
        stamps = np.zeros(args.frames + 1)
        counts = np.zeros(args.frames + 1, int)
        sizes = {}
        t0 = time.perf_counter()

        def progress(f, total, c):
            stamps[f] = time.perf_counter() - t0
            counts[f] = c["surface"] + c["air"]
            if f in (args.warmup + 100, args.frames - 1):       # just after a checkpoint
                sizes[f] = {k: (run / k).stat().st_size for k in
                            (layout.MANIFEST, layout.STATE, layout.RECORDS, layout.INDEX)}
            if f % 1000 == 0:
                print(f"frame {f}: {stamps[f]:.1f} s", flush=True)

        run_to_folder(spec, run, progress=progress)
        per_frame = np.diff(stamps)[1:]            # per_frame[k]: frame k + 2
        a0 = args.warmup
        first = per_frame[a0:a0 + args.window]
        last = per_frame[-args.window:]
        lines = (run / layout.RECORDS).read_bytes().splitlines(keepends=True)
        rec_bytes = np.array([len(x) for x in lines]) + 8            # + its index entry
        s0, s1 = sizes[args.warmup + 100], sizes[args.frames - 1]
    rows = [{"window": f"frames {a0 + 2}-{a0 + 1 + args.window}",
             "ms/frame (median)": round(1e3 * float(np.median(first)), 2),
             "ms/frame (mean)": round(1e3 * float(first.mean()), 2),
             "over yardstick": round(float(np.median(first)) / yard, 2)},
            {"window": f"frames {args.frames - args.window + 1}-{args.frames}",
             "ms/frame (median)": round(1e3 * float(np.median(last)), 2),
             "ms/frame (mean)": round(1e3 * float(last.mean()), 2),
             "over yardstick": round(float(np.median(last)) / yard, 2)}]
    print_table(rows, list(rows[0]))
    ratio = float(np.median(last) / np.median(first))
    print(f"end / start (median ms per frame): {ratio:.3f}")
    print(f"droplets alive: {counts[1:].min()}-{counts[1:].max()}")
    print(f"record + index bytes per frame: {rec_bytes.min()}-{rec_bytes.max()} "
          f"(first {rec_bytes[0]}, last {rec_bytes[-1]})")
    for k in (layout.MANIFEST, layout.STATE):
        print(f"{k}: {s0[k]} bytes at frame {args.warmup + 100}, {s1[k]} at frame "
              f"{args.frames - 1}")
    write_json(args.out, {"frames": args.frames, "yardstick_s": yard, "windows": rows,
                          "end_over_start": ratio,
                          "droplets": [int(counts[1:].min()), int(counts[1:].max())],
                          "record_bytes_per_frame": [int(rec_bytes.min()), int(rec_bytes.max())],
                          "sizes_start": s0, "sizes_end": s1})


if __name__ == "__main__":
    main()
