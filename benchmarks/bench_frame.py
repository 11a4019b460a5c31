"""Whole frames with the time of every stage: one ``Scene.step(1/60)`` (substeps as the physics
needs them) and then the 512^2 maps, in the shape of the paper's tables 2 and 3.

A. droplets 500 / 1k / 5k / 10k (/ 100k without --quick) on the bunny subdivided to 14,696
   triangles;
B. 5,000 droplets on models of about 300, 1,300, 15,000 (and 20,000) triangles;
C. 10,000 droplets on the subdivided bunny with maps of 512^2, 1024^2, 2048^2 (and 4096^2 with
   --big), with the painter's set-up time and its memory per texel.
D. While it rains, at 512^2, 1024^2 and 2048^2 (``--rain``; ``--rain-only`` for D alone):
   "rain" is the demo's bunny shot (a downpour with a breeze) measured after 2 s of rain;
   "sliding" is 10,000 droplets scattered on the subdivided bunny with no pinning, measured in
   the frames just after they are put down, while they slide, merge and shed trails. Each row
   gives the memory floor (one R^2 float32 image copied) and the maps over it, and the whole
   frame three ways, frame by frame in turn: with one thread (stepped, then painted), in turn
   with every thread, and ahead (its maps painted from its snapshot while the next frame is
   simulated), each checked to give the same maps; ``dropsim simulate`` tries the three ways
   and keeps the quickest, so "frames/s" and "frame/yardstick" are the quickest.

The droplets are scattered at rest and settle; the frames measured are frames 11 to 10 +
--frames. A row also says how many droplets moved in its median frame and how many of the
painter's tiles that frame redrew (the maps repaint only what changed, MapParams.repaint).

Each row: ms per stage (emit, bodies, air, surface, trails, coalescence; splat, bridge+normals,
wetness and gutter), steps/s of the physics alone, frames/s, and the frame time over the
yardstick (the numpy sort of ``_common.yardstick``) measured in the same run. JSON to --out.

    python benchmarks/bench_frame.py [--quick] [--smoke] [--big] [--rain | --rain-only]
                                     [--device cpu|cuda] [--maps numpy|warp|wgpu]
                                     [--frames 12]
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

#: the maps' parameters the painters use (None: the defaults; --maps sets the backend)
MAPS = [None]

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
    sc, b = frame_scene(atlas, n, device)
    return measure(sc, b, device, frames, settle, n=n)


def memory_floor(R: int, repeat: int = 20) -> float:
    """Seconds to copy one R^2 float32 image (the least a full-image pass can cost)."""
    a = np.random.default_rng(0).random((R, R), dtype=np.float32)
    b = np.empty_like(a)
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        np.copyto(b, a)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def measure(sc, b, device, frames, settle, n=None, dt=1 / 60, substeps=1, one_thread=False):
    """Time ``frames`` frames of ``sc`` (``substeps`` steps of ``dt`` each, then body ``b``'s
    maps) after ``settle`` untimed ones.
    ``one_thread``: a second painter paints the same frames with one thread, in turn with
    the first (which uses them all), and its maps are checked to be the same."""
    import warp as wp

    from dropsim.maps.painter import Painter

    try:
        from dropsim.base.threads import set_threads, threads
    except ImportError:                   # (a release without threads, measured as a baseline)
        one_thread, n_threads = False, 1
    else:
        n_threads = threads()

    def sync():
        if device != "wgpu":              # (the WebGPU engine reads its results back)
            wp.synchronize_device(device)

    def step():
        for _ in range(substeps):
            sc.step(dt)

    atlas = sc.body(b).atlas
    frame_dt = dt * substeps
    rss0 = rss_mb()
    t = time.perf_counter()
    p = Painter.for_body(sc, b, MAPS[0])
    p.paint(frame_dt, copy=False)         # compile, stencils, first full paint
    setup = time.perf_counter() - t
    painter_mb = rss_mb() - rss0
    p1 = Painter.for_body(sc, b, MAPS[0]) if one_thread else None

    def paint_one():                      # the same frame with one thread; seconds
        set_threads(1)
        try:
            t = time.perf_counter()
            m = p1.paint(frame_dt, copy=False)
            return time.perf_counter() - t, m
        finally:
            set_threads(n_threads)

    if p1 is not None:
        paint_one()
    for _ in range(settle):
        step()
        p.paint(frame_dt, copy=False)
        if p1 is not None:
            paint_one()
    acc: dict = {}
    for name in STAGES:
        _timed(sc, name, acc, sync)
    totals, steps_s, moved, tiles, ones = [], [], [], [], []
    per_stage = {k: [] for k in STAGES + MAP_STAGES}
    for f in range(frames):
        before = sc.pool.uv.numpy().copy()
        acc.clear()
        t0 = time.perf_counter()
        step()
        sync()
        t1 = time.perf_counter()
        if p1 is not None and f % 2:          # (which painter goes first alternates)
            ones.append(paint_one())
        maps: dict = {}
        t3 = time.perf_counter()
        fm = p.paint(frame_dt, timings=maps, copy=False)
        t4 = time.perf_counter()
        if p1 is not None:
            if f % 2 == 0:
                ones.append(paint_one())
            for key in ("height", "coverage", "normal", "wetness"):
                if not np.array_equal(getattr(fm, key), getattr(ones[-1][1], key)):
                    raise AssertionError(f"frame {f}: the {key} of {n_threads} threads is not "
                                         "the one of 1 thread")
            ones[-1] = ones[-1][0]
        totals.append(t1 - t0 + t4 - t3)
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
    floor = memory_floor(R)
    maps_s = totals[k] - steps_s[k]
    extra = {"threads": 1, "maps_1thread_s": maps_s, "frame_1thread_s": totals[k],
             "maps_all_threads_s": maps_s, "frame_all_threads_s": totals[k],
             "frame_in_turn_s": totals[k]}
    if p1 is not None:
        w = _whole_frames(sc, p, p1, step, sync, frames, frame_dt, n_threads)
        extra = {"threads": n_threads, "maps_1thread_s": float(np.median(ones)),
                 "maps_all_threads_s": float(np.median(np.subtract(totals, steps_s))),
                 "frame_1thread_s": w["1 thread"], "frame_in_turn_s": w["in turn"],
                 "frame_ahead_s": w["ahead"],
                 # (simulate tries the three ways and keeps the quickest: PaintAhead.TRIAL)
                 "frame_all_threads_s": min(w.values())}
    return {"droplets": n if n is not None else c["surface"], "triangles": int(len(atlas.faces)),
            "R": R, "alive": c["surface"], "memory_floor_s": floor,
            "moved": moved[k], "tiles": tiles[k],
            "frame_s": totals[k], "physics_s": steps_s[k], "fps": 1.0 / totals[k],
            "steps_per_s": 1.0 / steps_s[k], "painter_setup_s": setup,
            "painter_bytes_per_texel": painter_mb * 2 ** 20 / R ** 2,
            "stages_ms": {s: 1e3 * per_stage[s][k] for s in STAGES + MAP_STAGES}, **extra}


def _whole_frames(sc, p, p1, step, sync, frames, frame_dt, n_threads):
    """Median seconds of a whole frame (one frame stepped, one painted) three ways, in turn
    frame by frame so that each sees the same machine: "ahead", as ``dropsim simulate`` runs
    it with every thread (a frame's maps painted from its snapshot by
    :class:`~dropsim.maps.painter.PaintAhead` while the next frame is simulated); "in turn"
    with every thread (painted, then the next stepped); and "1 thread" in turn. Painter
    ``p1`` paints every snapshot again with one thread, untimed, and its maps are checked to
    be those painted."""
    from dropsim.base.threads import set_threads
    from dropsim.maps.painter import PaintAhead

    ahead = PaintAhead({"b": p}, threaded=n_threads > 1, tune=False)
    ahead._warm = True                    # (p painted before: its kernels are loaded)
    walls = {"ahead": [], "in turn": [], "1 thread": []}
    snap = sc.snapshot()
    for f in range(3 * frames):
        kind = list(walls)[f % 3]
        set_threads(1 if kind == "1 thread" else n_threads)
        try:
            t = time.perf_counter()
            if kind == "ahead":
                ahead.start(snap, frame_dt, copy=False)
                step()
                sync()
                nxt = sc.snapshot()
                fm = ahead.result()["b"]
            else:
                fm = p.paint(frame_dt, copy=False, source=snap.as_pool())
                step()
                sync()
                nxt = sc.snapshot()
            walls[kind].append(time.perf_counter() - t)
            set_threads(1)
            one = p1.paint(frame_dt, copy=False, source=snap.as_pool())
        finally:
            set_threads(n_threads)
        for key in ("height", "coverage", "normal", "wetness"):
            if not np.array_equal(getattr(fm, key), getattr(one, key)):
                raise AssertionError(f"frame {f} ({kind}): its {key} is not the one painted "
                                     "in turn with one thread")
        snap = nxt
    ahead.close()
    return {k: float(np.median(v)) for k, v in walls.items()}


#: seconds of rain before the raining case is measured
RAIN_SECONDS = 2.0


def rain_row(R, device, frames, rain_seconds=RAIN_SECONDS):
    """Case D "rain": the demo's bunny shot (its rain, wind and material) in 1/60 s frames with
    R^2 maps, measured after ``rain_seconds`` of rain (the frames before are simulated and
    painted, untimed)."""
    import warnings as _w

    from dropsim.io.builtins import demo_scene
    from dropsim.io.scenefile import build_scene

    spec = demo_scene(rain_seconds, 60.0, R)
    with _w.catch_warnings():
        _w.simplefilter("ignore")
        sc = build_scene(spec, device=device)
    # the demo's own timing, as `dropsim demo --fps 60` runs it (17 steps a frame: its rain
    # lands, slides and sheds trails as the demo shows them)
    row = measure(sc, 0, device, frames, settle=int(round(rain_seconds * 60)),
                  dt=spec.dt, substeps=spec.substeps, one_thread=True)
    return {"case": "rain", **row}


def sliding_row(atlas, n, device, frames, settle=1):
    """Case D "sliding": ``n`` droplets scattered on the atlas's mesh as for table A but with
    no pinning, measured from the frame after they are put down (sliding, merging, trails)."""
    try:
        sc, b = frame_scene(atlas, n, device, pinning=0.0)
    except TypeError:                     # (a release before pinning=, as a baseline)
        import dropsim.params as P

        real = P.Material
        P.Material = lambda **kw: real(**{**kw, "pinning": 0.0})
        try:
            sc, b = frame_scene(atlas, n, device)
        finally:
            P.Material = real
    return {"case": "sliding", **measure(sc, b, device, frames, settle, n=n, one_thread=True)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="no 100k row, no 20k-triangle model")
    ap.add_argument("--big", action="store_true", help="add 4096^2 maps to table C")
    ap.add_argument("--smoke", action="store_true", help="one row a table, 2 settling frames "
                    "(that it runs: the test suite's)")
    ap.add_argument("--device", default="cpu", help="cpu or cuda (the same kernels), or wgpu "
                    "(the WebGPU engine)")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--out", default="benchmarks/results/frame.json")
    ap.add_argument("--rain", action="store_true", help="add table D (while it rains)")
    ap.add_argument("--rain-only", action="store_true", help="table D alone")
    ap.add_argument("--sizes", default="512,1024,2048", help="table D's map sizes")
    ap.add_argument("--rain-seconds", type=float, default=RAIN_SECONDS,
                    help="seconds of rain before the raining case is measured")
    ap.add_argument("--maps", default="auto", choices=("auto", "numpy", "warp", "wgpu"),
                    help="the maps' engine (MapParams.backend; wgpu: WGSL on the WebGPU "
                    "adapter wgpu picks)")
    args = ap.parse_args(argv)
    if args.maps != "auto":
        from dropsim.params import MapParams

        MAPS[0] = MapParams(backend=args.maps)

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
    rows_d = []
    if args.rain or args.rain_only:
        for R in (int(x) for x in args.sizes.split(",")):
            for case in ("rain", "sliding"):
                if case == "rain":
                    r = rain_row(R, args.device, args.frames, args.rain_seconds)
                else:
                    r = sliding_row(bake_cached(bunny, R)[0], 10000, args.device, args.frames)
                rows_d.append(r)
                print(f"  {case} {R}^2: {1 / r['frame_all_threads_s']:.0f} frames/s",
                      flush=True)
    if args.rain_only:
        print(f"\nyardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms; stages in ms")
        _table_d(rows_d, ref)
        write_json(args.out, {"benchmark": "frame", "device": args.device, "maps": args.maps,
                              **_adapter("wgpu" if args.device == "wgpu" else args.maps), "yardstick_s": ref,
                              "while_raining": rows_d})
        return
    atlas = bake_cached(bunny, 512)[0]
    counts = [500, 1000, 5000, 10000] + ([] if args.quick else [100000])
    settle = 2 if args.smoke else 10
    if args.smoke:
        counts, models = counts[:1], models[:1]
    rows_a = []
    for n in counts:
        r = frame_row(atlas, n, args.device, args.frames, settle)
        rows_a.append(r)
        print(f"  {n} droplets: {r['fps']:.0f} frames/s", flush=True)
    rows_b = []
    for mesh in models:
        r = frame_row(bake_cached(mesh, 512)[0], 5000, args.device, args.frames, settle)
        rows_b.append(r)
        print(f"  {r['triangles']} triangles: {r['fps']:.0f} frames/s", flush=True)

    rows_c = []
    for R in [512] if args.smoke else [512, 1024, 2048] + ([4096] if args.big else []):
        r = frame_row(bake_cached(bunny, R)[0], 10000, args.device, args.frames, settle)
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
    if rows_d:
        _table_d(rows_d, ref)
    write_json(args.out, {"benchmark": "frame", "device": args.device, "maps": args.maps,
                          **_adapter("wgpu" if args.device == "wgpu" else args.maps), "yardstick_s": ref,
                          "by_droplets": rows_a, "by_triangles": rows_b, "by_resolution": rows_c,
                          **({"while_raining": rows_d} if rows_d else {})})


def _adapter(maps) -> dict:
    """The WebGPU adapter the maps ran on (with --maps wgpu), as the JSON names it."""
    if maps != "wgpu":
        return {}
    from dropsim.webgpu import engine

    name = engine().name
    print(f"maps on WebGPU: {name}")
    return {"wgpu_adapter": name}


def _table_d(rows, ref):
    print("D. while it rains: the demo's bunny shot after 2 s of rain, and 10,000 droplets "
          "sliding on the subdivided bunny; 60 Hz frames")
    out = []
    for r in rows:
        row = {"case": r["case"], "R": r["R"], "on surface": r["alive"], "moved": r["moved"],
               "frames/s": f"{1 / r['frame_all_threads_s']:.0f}",
               "frame/yardstick": f"{r['frame_all_threads_s'] / ref:.2f}",
               "1-thread frame/yardstick": f"{r['frame_1thread_s'] / ref:.2f}",
               "ahead/yardstick": f"{r.get('frame_ahead_s', r['frame_s']) / ref:.2f}",
               "in turn/yardstick": f"{r.get('frame_in_turn_s', r['frame_s']) / ref:.2f}",
               f"{r['threads']} threads vs 1": f"{r['frame_1thread_s'] / r['frame_all_threads_s']:.2f}x",
               "physics ms": f"{1e3 * r['physics_s']:.2f}",
               "maps ms": f"{1e3 * r['maps_all_threads_s']:.2f}",
               "maps ms 1 thread": f"{1e3 * r['maps_1thread_s']:.2f}",
               "floor ms": f"{1e3 * r['memory_floor_s']:.3f}",
               "maps/floor": f"{r['maps_all_threads_s'] / r['memory_floor_s']:.0f}",
               "maps/yardstick": f"{r['maps_all_threads_s'] / ref:.3f}"}
        row.update({k: f"{r['stages_ms'][k]:.2f}" for k in MAP_STAGES})
        out.append(row)
    print_table(out, list(out[0]))


if __name__ == "__main__":
    main()
