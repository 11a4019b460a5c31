"""Air droplets per second through a step with ray casts (10,000 and 100,000 air droplets over
the bunny subdivided to 14,696 triangles), and whole-scene steps/s of the built-in `bunny` rain
scene.

    python benchmarks/bench_air.py [--device cpu] [--out benchmarks/results/air.json]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, write_json, yardstick  # noqa: E402


def air_case(atlas, n, steps, device):
    import warp as wp

    from dropsim.physics.pool import AIR
    from dropsim.params import Environment, SurfaceParams
    from dropsim.scene import Scene

    sc = Scene(capacity=n + 16, params=SurfaceParams(coalescence=False), device=device, seed=1,
               environment=Environment(kill_plane=-10.0))
    sc.add_body(atlas)
    rng = np.random.default_rng(0)
    lo, hi = atlas.vertices.min(0) - 0.05, atlas.vertices.max(0) + 0.05
    pos = lo + rng.random((n, 3)) * (hi - lo)
    pos[:, 1] += 0.1
    vel = np.tile([0.5, -5.0, 0.2], (n, 1))
    sc.add_air_droplets(pos, vel, rng.uniform(1e-7, 3e-5, n))
    m, s, c = sc.model, sc.state, sc.control
    sc.body_frames.step(m, s, c, 1e-3)            # the bodies' frames, once (they are fixed)
    sc.air.step(m, s, c, 1e-3)                    # compile
    air_steps = 0
    wp.synchronize_device(device)
    t = time.perf_counter()
    for _ in range(steps):
        air_steps += int((sc.pool.phase.numpy() == AIR).sum())
        sc.air.step(m, s, c, 1e-3)
        s.time += 1e-3
    wp.synchronize_device(device)
    dt = time.perf_counter() - t
    return {"air_droplets": n, "steps": steps, "seconds": dt,
            "air_droplet_steps_per_s": air_steps / dt,
            "attached": sc.counts()["attached_total"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--out", default="benchmarks/results/air.json")
    args = ap.parse_args()
    from dropsim import shapes
    from dropsim.geometry.atlas import bake
    from dropsim.cli.simulate import run_spec
    from dropsim.io.builtins import builtin_scene
    from dropsim.geometry.mesh import subdivide

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = subdivide(shapes.bunny(), 1)
    atlas = bake(mesh, 512)
    ref = yardstick()
    rows = [air_case(atlas, n, 40 if n <= 10000 else 10, args.device) for n in (10000, 100000)]
    (spec,) = builtin_scene("bunny")
    _, s = run_spec(spec, None, device=args.device, progress=False, frames=args.frames)
    table = [{"case": f"{r['air_droplets']} air droplets",
              "M air droplet-steps/s": f"{r['air_droplet_steps_per_s'] / 1e6:.2f}",
              "step / yardstick": f"{r['seconds'] / r['steps'] / ref:.3f}"} for r in rows]
    table.append({"case": f"builtin bunny scene ({args.frames} frames)",
                  "M air droplet-steps/s": "",
                  "step / yardstick": f"{s['wall_s'] / s['steps'] / ref:.3f}",
                  "steps/s": f"{s['steps_per_s']:.0f}"})
    print(f"mesh: bunny subdivided, {mesh.n_faces} triangles; yardstick {ref * 1e3:.1f} ms")
    print_table(table, ["case", "M air droplet-steps/s", "step / yardstick", "steps/s"])
    write_json(args.out, {"benchmark": "air", "device": args.device, "yardstick_s": ref,
                          "air": rows, "bunny_scene": {k: s[k] for k in (
                              "steps", "wall_s", "steps_per_s", "counts", "mass_budget")}})


if __name__ == "__main__":
    main()
