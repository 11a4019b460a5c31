"""Surface-droplet steps per second on the bunny subdivided to 14,696 triangles, trails and
merging on, for 500 to 1,000,000 droplets, atlas 512^2 and 1024^2; with where the time goes,
the cost per live droplet and step (ns) and the scene's memory (MB of the Warp arrays it holds:
pool, scratch, grid state, bodies; the pool has room for twice the droplets).

    python benchmarks/bench_surface.py [--quick] [--device cpu|cuda] [--steps 200]

Droplet sizes are chosen so they cover about 20 % of the surface at every count (condensation
to light rain), masses drawn log-uniformly over a factor 8 around that size.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, warp_bytes, write_json, yardstick  # noqa: E402


def run_case(atlas, n, steps, device, every=1):
    import warp as wp

    from dropsim.params import Material, SurfaceParams
    from dropsim.scene import Scene

    area = float(np.linalg.norm(np.cross(*(atlas.vertices[atlas.faces[:, k]] -
                                            atlas.vertices[atlas.faces[:, 0]] for k in (1, 2))),
                                axis=1).sum() / 2)
    a = math.sqrt(0.2 * area / (n * math.pi))          # contact radius for 20 % cover
    m_mid = 1000 * 2 / 3 * math.pi * a ** 3
    params = SurfaceParams(trail_subdivision=2, trail_speed=0.02, coalesce_every=every)
    sc = Scene(capacity=2 * n + 1000, params=params, device=device, seed=1)
    b = sc.add_body(atlas, material=Material(mu_kinetic=0.05, pinning=0.5))
    sc.scatter(b, n, lambda rng, k: m_mid * np.exp(rng.uniform(-1, 1, k) * math.log(8) / 2))
    sc.run(20, 1e-3)                                    # compile, first merges
    mem = warp_bytes(sc) / 2 ** 20
    timing = {}
    orig_launch, orig_build = wp.launch, wp.HashGrid.build

    def launch(kernel, *args, **kw):
        t = time.perf_counter()
        r = orig_launch(kernel, *args, **kw)
        wp.synchronize_device(device)
        timing[kernel.key] = timing.get(kernel.key, 0.0) + time.perf_counter() - t
        return r

    def build(self, *args, **kw):
        t = time.perf_counter()
        orig_build(self, *args, **kw)
        wp.synchronize_device(device)
        timing["grid_build"] = timing.get("grid_build", 0.0) + time.perf_counter() - t

    wp.synchronize_device(device)
    t0 = time.perf_counter()
    sc.run(steps, 1e-3)
    wp.synchronize_device(device)
    plain = time.perf_counter() - t0
    wp.launch, wp.HashGrid.build = launch, build      # a second, profiled pass
    try:
        t1 = time.perf_counter()
        sc.run(max(steps // 4, 10), 1e-3)
        prof_total = time.perf_counter() - t1
    finally:
        wp.launch, wp.HashGrid.build = orig_launch, orig_build
    c = sc.counts()
    share = {k: v / prof_total for k, v in timing.items()}
    share["python"] = 1.0 - sum(share.values())
    return {"droplets": n, "coalesce_every": every, "steps_per_s": steps / plain,
            "s_per_step": plain / steps, "memory_mb": mem,
            "ns_per_droplet_step": 1e9 * plain / steps / max(c["surface"], 1),
            "alive_end": c["surface"], "trails_end": c["trails"], "merged": c["merged_total"],
            "time_share": share}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="512^2 only, up to 10,000 droplets")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--out", default="benchmarks/results/surface.json")
    args = ap.parse_args()
    from dropsim import shapes
    from dropsim.geometry.atlas import bake
    from dropsim.geometry.mesh import subdivide

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = subdivide(shapes.bunny(), 1)
    counts = [500, 1000, 5000, 10000] + ([] if args.quick else [100000, 1000000])
    sizes = [512] if args.quick else [512, 1024]
    ref = yardstick()
    rows = []
    for R in sizes:
        atlas = bake(mesh, R)
        for n in counts:
            if n > 100000 and R != sizes[0]:
                continue
            for every in ((1, 4) if n <= 100000 else (1,)):
                steps = args.steps if n <= 10000 else max(args.steps // (5 if n <= 100000
                                                                          else 20), 10)
                r = run_case(atlas, n, steps, args.device, every)
                r["R"] = R
                r["x_yardstick_per_step"] = r["s_per_step"] / ref
                rows.append(r)
                top = sorted(r["time_share"].items(), key=lambda kv: -kv[1])[:3]
                print(f"  R={R} n={n:>6} coalesce every {every}: {r['steps_per_s']:8.1f} "
                      "steps/s  " + ", ".join(f"{k} {v:.0%}" for k, v in top), flush=True)
    kernels = sorted({k for r in rows for k in r["time_share"]})
    table = [{"R": r["R"], "droplets": r["droplets"], "every": r["coalesce_every"],
              "steps/s": f"{r['steps_per_s']:.0f}",
              "Mdroplet-steps/s": f"{r['steps_per_s'] * r['droplets'] / 1e6:.2f}",
              "ns/droplet": f"{r['ns_per_droplet_step']:.0f}", "MB": f"{r['memory_mb']:.0f}",
              "step/yardstick": f"{r['x_yardstick_per_step']:.3f}",
              **{k: f"{r['time_share'].get(k, 0):.0%}" for k in kernels}} for r in rows]
    print(f"\nmesh: bunny subdivided, {mesh.n_faces} triangles; trails n=2, merging on; dt 1 ms")
    print(f"yardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms")
    print_table(table, ["R", "droplets", "every", "steps/s", "Mdroplet-steps/s", "ns/droplet",
                        "MB", "step/yardstick", *kernels])
    write_json(args.out, {"benchmark": "surface", "device": args.device, "faces": mesh.n_faces,
                          "yardstick_s": ref, "cases": rows})


if __name__ == "__main__":
    main()
