"""Whole frames with the time of every stage: one ``Scene.step(1/60)`` (substeps as the physics
needs them) and then the 512^2 maps, in the shape of the paper's tables 2 and 3.

A. droplets 500 / 1k / 5k / 10k (/ 100k without --quick) on the bunny subdivided to 14,696
   triangles;
B. 5,000 droplets on models of about 300, 1,300, 15,000 (and 20,000) triangles.

Each row: ms per stage (emit, bodies, air, surface, trails, coalescence; splat, bridge+normals,
wetness and gutter), steps/s of the physics alone, frames/s, and the frame time over the
yardstick (the numpy sort of ``_common.yardstick``) measured in the same run. JSON to --out.

    python benchmarks/bench_frame.py [--quick] [--device cpu] [--frames 12]
                                     [--out benchmarks/results/frame.json]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import frame_scene, print_table, write_json, yardstick  # noqa: E402

STAGES = ("emit", "update_bodies", "integrate_air", "integrate_surface", "emit_trails",
          "coalesce")
MAP_STAGES = ("splat", "passes", "wetness+gutter")


def _timed(obj, name, acc, sync):
    fn = getattr(obj, name)

    def wrapper(*a, **k):
        t = time.perf_counter()
        r = fn(*a, **k)
        sync()
        acc[name] = acc.get(name, 0.0) + time.perf_counter() - t
        return r

    setattr(obj, name, wrapper)


def frame_row(atlas, n, device, frames):
    """Per-stage ms of a frame (median frame of ``frames``), steps/s and frames/s."""
    import warp as wp

    from dropsim.maps.painter import Painter

    def sync():
        wp.synchronize_device(device)

    sc, b = frame_scene(atlas, n, device)
    p = Painter.for_body(sc, b)
    sc.step(1 / 60)
    p.paint(1 / 60)                       # compile, stencils
    acc: dict = {}
    for name in STAGES:
        _timed(sc, name, acc, sync)
    totals, steps_s = [], []
    per_stage = {k: [] for k in STAGES + MAP_STAGES}
    for _ in range(frames):
        acc.clear()
        t0 = time.perf_counter()
        sc.step(1 / 60)
        sync()
        t1 = time.perf_counter()
        maps: dict = {}
        p.paint(1 / 60, timings=maps)
        t4 = time.perf_counter()
        totals.append(t4 - t0)
        steps_s.append(t1 - t0)
        for k in STAGES:
            per_stage[k].append(acc.get(k, 0.0))
        for s_ in MAP_STAGES:
            per_stage[s_].append(maps[s_])
    k = int(np.argsort(totals)[len(totals) // 2])            # the median frame
    c = sc.counts()
    return {"droplets": n, "triangles": int(len(atlas.faces)), "alive": c["surface"],
            "frame_s": totals[k], "physics_s": steps_s[k], "fps": 1.0 / totals[k],
            "steps_per_s": 1.0 / steps_s[k],
            "stages_ms": {s: 1e3 * per_stage[s][k] for s in STAGES + MAP_STAGES}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="no 100k row, no 20k-triangle model")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--out", default="benchmarks/results/frame.json")
    args = ap.parse_args(argv)

    from dropsim import shapes
    from dropsim.geometry.atlas import bake_cached
    from dropsim.geometry.mesh import subdivide

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bunny = subdivide(shapes.bunny(), 1)
        models = [shapes.icosphere(0.1, 2), shapes.icosphere(0.1, 3), bunny]
        if not args.quick:
            models.append(shapes.icosphere(0.1, 5))
    ref = yardstick()
    atlas = bake_cached(bunny, 512)[0]
    counts = [500, 1000, 5000, 10000] + ([] if args.quick else [100000])
    rows_a = []
    for n in counts:
        r = frame_row(atlas, n, args.device, args.frames)
        rows_a.append(r)
        print(f"  {n} droplets: {r['fps']:.0f} frames/s", flush=True)
    rows_b = []
    for mesh in models:
        r = frame_row(bake_cached(mesh, 512)[0], 5000, args.device, args.frames)
        rows_b.append(r)
        print(f"  {r['triangles']} triangles: {r['fps']:.0f} frames/s", flush=True)

    def table(rows, first):
        out = []
        for r in rows:
            row = {first: r[first], "frames/s": f"{r['fps']:.0f}",
                   "steps/s": f"{r['steps_per_s']:.0f}",
                   "frame/yardstick": f"{r['frame_s'] / ref:.2f}"}
            row.update({k: f"{v:.2f}" for k, v in r["stages_ms"].items()})
            out.append(row)
        print_table(out, list(out[0]))

    print(f"\nyardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms; stage columns in ms")
    print("A. 512^2 maps, bunny subdivided (14,696 triangles), 60 Hz frames")
    table(rows_a, "droplets")
    print("B. 5,000 droplets, 512^2 maps")
    table(rows_b, "triangles")
    write_json(args.out, {"benchmark": "frame", "device": args.device, "yardstick_s": ref,
                          "by_droplets": rows_a, "by_triangles": rows_b})


if __name__ == "__main__":
    main()
