"""Frame textures and whole frames.

A. Texture time per frame (splat + bridge + normal + wetness, CPU path) at 512^2, 1024^2 and
   2048^2 with 1,000, 5,000 and 10,000 droplets on the bunny subdivided to 14,696 triangles,
   over 60 Hz frames after 10 frames of settling: repainting only what changed (the default)
   against repainting everything (MapParams(repaint="all")), both in the same frames, with
   the share of tiles redrawn.
B. The paper's table 2: frames/s for 500 to 10,000 droplets on a >10k-triangle model (the
   subdivided bunny), a frame being one physics step of 1/60 s plus the 512^2 maps.
C. The paper's table 3: frames/s with 5,000 droplets on models of about 300, 1,300, 15,000 and
   20,000 triangles (icospheres and the bunny), same frame.

    python benchmarks/bench_maps.py [--quick] [--smoke] [--device cpu]

--smoke: one row a table (512^2 with 1,000 droplets; 500 droplets; the coarsest model), to
check that the benchmark runs, not to quote.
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

PAPER_T2 = {500: 200, 1000: 143, 5000: 85, 10000: 65}
PAPER_T3 = {200: 85, 1000: 85, 12000: 81, 23000: 79}


def _median_time(fn, reps):
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="one row a table: does it run?")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="benchmarks/results/maps.json")
    ap.add_argument("--frames", type=int, default=8, help="timed frames a case (a smoke "
                    "run: 1); it settles for frames + 2 (at most 10) before")
    args = ap.parse_args()
    if args.frames < 1:
        ap.error("--frames must be at least 1")
    settle, repeats = min(10, args.frames + 2), args.frames + 2
    from dropsim import shapes
    from dropsim.geometry.atlas import bake
    from dropsim.geometry.mesh import subdivide
    from dropsim.maps.painter import Painter

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bunny15 = subdivide(shapes.bunny(), 1)
    ref = yardstick()
    res = {"yardstick_s": ref, "textures": [], "table2": [], "table3": []}
    sizes = [512] if args.smoke else [512, 1024] if args.quick else [512, 1024, 2048]
    counts = (1000,) if args.smoke else (1000, 5000, 10000)
    from dropsim.params import MapParams

    for R in sizes:
        atlas = bake(bunny15, R)
        for n in counts:
            sc, b = frame_scene(atlas, n, args.device)
            changed = Painter.for_body(sc, b)
            every = Painter.for_body(sc, b, MapParams(repaint="all"))
            for _ in range(settle):
                sc.step(1 / 60)
                changed.paint(1 / 60, copy=False), every.paint(1 / 60, copy=False)
            tc, ta, share = [], [], []
            for _ in range(args.frames):
                sc.step(1 / 60)
                t = time.perf_counter()
                changed.paint(1 / 60, copy=False)
                tc.append(time.perf_counter() - t)
                t = time.perf_counter()
                every.paint(1 / 60, copy=False)
                ta.append(time.perf_counter() - t)
                st = changed.changed_tiles()
                share.append(st["splat"] / st["tiles"])
            t, t_all = float(np.median(tc)), float(np.median(ta))
            res["textures"].append({"R": R, "droplets": n, "paint_s": t, "paint_all_s": t_all,
                                    "tiles_redrawn": float(np.median(share))})
            print(f"  maps {R}^2, {n} droplets: {t * 1e3:.1f} ms ({t_all * 1e3:.1f} ms "
                  "repainting everything)", flush=True)

    def frames_per_s(atlas, n):
        sc, b = frame_scene(atlas, n, args.device)
        p = Painter.for_body(sc, b)
        sc.step(1 / 60)
        p.paint()

        def frame():
            sc.step(1 / 60)
            p.paint(1 / 60, copy=False)

        return 1.0 / _median_time(frame, repeats)

    atlas512 = bake(bunny15, 512)
    for n in list(PAPER_T2)[:1 if args.smoke else None]:
        fps = frames_per_s(atlas512, n)
        res["table2"].append({"droplets": n, "fps": fps, "paper_fps": PAPER_T2[n]})
        print(f"  table 2: {n} droplets {fps:.0f} fps (paper {PAPER_T2[n]})", flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = [("icosphere-2", shapes.icosphere(0.1, 2)), ("icosphere-3", shapes.icosphere(0.1, 3)),
                  ("bunny-sub1", bunny15)]
        if not args.quick:
            models.append(("icosphere-5", shapes.icosphere(0.1, 5)))
    for (name, mesh), paper_n in list(zip(models, PAPER_T3))[:1 if args.smoke else None]:
        fps = frames_per_s(bake(mesh, 512), 5000)
        res["table3"].append({"model": name, "triangles": mesh.n_faces, "fps": fps,
                              "paper_triangles": paper_n, "paper_fps": PAPER_T3[paper_n]})
        print(f"  table 3: {name} ({mesh.n_faces} triangles) {fps:.0f} fps "
              f"(paper {PAPER_T3[paper_n]} at {paper_n})", flush=True)
    print(f"\nyardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms")
    print_table([{"R": r["R"], "droplets": r["droplets"], "maps_ms": f"{r['paint_s'] * 1e3:.1f}",
                  "repaint_all_ms": f"{r['paint_all_s'] * 1e3:.1f}",
                  "speed-up": f"{r['paint_all_s'] / r['paint_s']:.1f}x",
                  "tiles redrawn": f"{r['tiles_redrawn']:.0%}",
                  "maps/yardstick": f"{r['paint_s'] / ref:.2f}"} for r in res["textures"]],
                ["R", "droplets", "maps_ms", "repaint_all_ms", "speed-up", "tiles redrawn",
                 "maps/yardstick"])
    print_table([{"table": "2", "case": f"{r['droplets']} droplets", "fps": f"{r['fps']:.0f}",
                  "paper_fps": r["paper_fps"]} for r in res["table2"]] +
                [{"table": "3", "case": f"{r['triangles']} triangles", "fps": f"{r['fps']:.0f}",
                  "paper_fps": r["paper_fps"]} for r in res["table3"]],
                ["table", "case", "fps", "paper_fps"])
    write_json(args.out, {"benchmark": "maps", "device": args.device, **res})


if __name__ == "__main__":
    main()
