"""Whole frames with the time of every stage: one ``Scene.step(1/60)`` (substeps as the physics
needs them) and then the 512^2 maps, in the shape of the paper's tables 2 and 3.

A. droplets 500 / 1k / 5k / 10k (/ 100k without --quick) on the bunny subdivided to 14,696
   triangles;
B. 5,000 droplets on models of about 300, 1,300, 15,000 (and 20,000) triangles;
C. 10,000 droplets on the subdivided bunny with maps of 512^2, 1024^2, 2048^2 (and 4096^2 with
   --big), with the painter's set-up time and its memory per texel.

The droplets are scattered at rest and settle; the frames measured are frames 11 to 10 +
--frames. A row also says how many droplets moved in its median frame and how many of the
painter's tiles that frame redrew (the maps repaint only what changed, MapParams.repaint).

Each row: ms per stage (emit, bodies, air, surface, trails, coalescence; splat, bridge+normals,
wetness and gutter), steps/s of the physics alone, frames/s, and the frame time over the
yardstick (the numpy sort of ``_common.yardstick``) measured in the same run. JSON to --out.

    python benchmarks/bench_frame.py [--quick] [--big] [--device cpu|cuda] [--frames 12]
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
from _common import frame_scene, print_table, rss_mb, write_json, yardstick  # noqa: E402

STAGES = ("emit", "body_frames", "air", "surface", "trails", "coalesce")   # Scene.stages()
MAP_STAGES = ("splat", "passes", "wetness+gutter")


def _timed(scene, name, acc, sync):
    """Time the stage ``scene.NAME`` (its ``step``) into ``acc[name]``."""
    obj = getattr(scene, name)
    fn = obj.step

    def wrapper(*a, **k):
        t = time.perf_counter()
        r = fn(*a, **k)
        sync()
        acc[name] = acc.get(name, 0.0) + time.perf_counter() - t
        return r

    obj.step = wrapper


def frame_row(atlas, n, device, frames, settle=10):
    """Per-stage ms of a frame (median frame of ``frames``), steps/s and frames/s."""
    import warp as wp

    from dropsim.maps.painter import Painter

    def sync():
        wp.synchronize_device(device)

    sc, b = frame_scene(atlas, n, device)
    rss0 = rss_mb()
    t = time.perf_counter()
    p = Painter.for_body(sc, b)
    p.paint(1 / 60, copy=False)           # compile, stencils, first full paint
    setup = time.perf_counter() - t
    painter_mb = rss_mb() - rss0
    for _ in range(settle):
        sc.step(1 / 60)
        p.paint(1 / 60, copy=False)
    acc: dict = {}
    for name in STAGES:
        _timed(sc, name, acc, sync)
    totals, steps_s, moved, tiles = [], [], [], []
    per_stage = {k: [] for k in STAGES + MAP_STAGES}
    for _ in range(frames):
        before = sc.pool.uv.numpy().copy()
        acc.clear()
        t0 = time.perf_counter()
        sc.step(1 / 60)
        sync()
        t1 = time.perf_counter()
        maps: dict = {}
        p.paint(1 / 60, timings=maps, copy=False)
        t4 = time.perf_counter()
        totals.append(t4 - t0)
        steps_s.append(t1 - t0)
        moved.append(int((sc.pool.uv.numpy() != before).any(axis=1).sum()))
        tiles.append(p.changed_tiles())
        for k in STAGES:
            per_stage[k].append(acc.get(k, 0.0))
        for s_ in MAP_STAGES:
            per_stage[s_].append(maps[s_])
    k = int(np.argsort(totals)[len(totals) // 2])            # the median frame
    c = sc.counts()
    R = atlas.resolution
    return {"droplets": n, "triangles": int(len(atlas.faces)), "R": R, "alive": c["surface"],
            "moved": moved[k], "tiles": tiles[k],
            "frame_s": totals[k], "physics_s": steps_s[k], "fps": 1.0 / totals[k],
            "steps_per_s": 1.0 / steps_s[k], "painter_setup_s": setup,
            "painter_bytes_per_texel": painter_mb * 2 ** 20 / R ** 2,
            "stages_ms": {s: 1e3 * per_stage[s][k] for s in STAGES + MAP_STAGES}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="no 100k row, no 20k-triangle model")
    ap.add_argument("--big", action="store_true", help="add 4096^2 maps to table C")
    ap.add_argument("--device", default="cpu", help="cpu or cuda (the same kernels)")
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

    rows_c = []
    for R in [512, 1024, 2048] + ([4096] if args.big else []):
        r = frame_row(bake_cached(bunny, R)[0], 10000, args.device, args.frames)
        rows_c.append(r)
        print(f"  {R}^2 maps: {r['fps']:.0f} frames/s", flush=True)

    def table(rows, first):
        out = []
        for r in rows:
            row = {first: r[first], "frames/s": f"{r['fps']:.0f}",
                   "steps/s": f"{r['steps_per_s']:.0f}",
                   "frame/yardstick": f"{r['frame_s'] / ref:.2f}",
                   "moved": r["moved"], "tiles redrawn": f"{r['tiles'].get('splat', 0)}/"
                   f"{r['tiles']['tiles']}"}
            row.update({k: f"{v:.2f}" for k, v in r["stages_ms"].items()})
            if first == "R":
                row["set-up s"] = f"{r['painter_setup_s']:.1f}"
                row["B/texel"] = f"{r['painter_bytes_per_texel']:.0f}"
            out.append(row)
        print_table(out, list(out[0]))

    print(f"\nyardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms; stage columns in ms")
    print("A. 512^2 maps, bunny subdivided (14,696 triangles), 60 Hz frames")
    table(rows_a, "droplets")
    print("B. 5,000 droplets, 512^2 maps")
    table(rows_b, "triangles")
    print("C. 10,000 droplets, bunny subdivided, maps of R^2 texels")
    table(rows_c, "R")
    write_json(args.out, {"benchmark": "frame", "device": args.device, "yardstick_s": ref,
                          "by_droplets": rows_a, "by_triangles": rows_b, "by_resolution": rows_c})


if __name__ == "__main__":
    main()
