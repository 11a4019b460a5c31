"""Surface steps per second with and without sleeping droplets (``SurfaceParams.sleep``), in the
same run: the bunny subdivided to 14,696 triangles, 10,000 and 100,000 droplets covering 20 %
of it, trails and merging every step, 1 ms steps; two alternating repetitions each, the median
ratio reported. Results are bit-identical either way (tests/test_physics.py).

    python benchmarks/bench_sleep.py [--quick] [--device cpu] [--out benchmarks/results/sleep.json]

``--quick``: 10,000 droplets only, one repetition.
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
from _common import print_table, write_json, yardstick  # noqa: E402


def case(atlas, n, sleep, device):
    from dropsim.params import Material, SurfaceParams
    from dropsim.scene import Scene

    t = atlas.vertices[atlas.faces]
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()
    a = math.sqrt(0.2 * area / (n * math.pi))
    m_mid = 1000 * 2 / 3 * math.pi * a ** 3
    sc = Scene(capacity=2 * n + 1000, device=device, seed=1,
               params=SurfaceParams(trail_subdivision=2, trail_speed=0.02, sleep=sleep))
    b = sc.add_body(atlas, material=Material(mu_kinetic=0.05, pinning=0.5))
    sc.scatter(b, n, lambda rng, k: m_mid * np.exp(rng.uniform(-1, 1, k) * math.log(8) / 2))
    sc.run(30, 1e-3)                              # compile, first merges, droplets settle
    steps = 100 if n <= 10000 else 20
    t0 = time.perf_counter()
    sc.run(steps, 1e-3)
    dt = (time.perf_counter() - t0) / steps
    d = sc.droplets()
    return dt, float(((d["flags"] & 4) != 0).mean())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10,000 droplets, one repetition")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="benchmarks/results/sleep.json")
    args = ap.parse_args(argv)
    from dropsim import shapes
    from dropsim.geometry.atlas import bake_cached
    from dropsim.geometry.mesh import subdivide

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        atlas = bake_cached(subdivide(shapes.bunny(), 1), 512)[0]
    ref = yardstick()
    rows = []
    for n in (10000,) if args.quick else (10000, 100000):
        t = {False: [], True: []}
        asleep = 0.0
        for _ in range(1 if args.quick else 2):
            for sleep in (False, True):
                dt, frac = case(atlas, n, sleep, args.device)
                t[sleep].append(dt)
                asleep = frac if sleep else asleep
        off, on = float(np.median(t[False])), float(np.median(t[True]))
        rows.append({"droplets": n, "steps/s off": f"{1 / off:.0f}", "steps/s on": f"{1 / on:.0f}",
                     "step/yardstick off": f"{off / ref:.3f}", "step/yardstick on": f"{on / ref:.3f}",
                     "speed-up": f"{off / on:.2f}", "asleep": f"{asleep:.0%}"})
        print(rows[-1], flush=True)
    print(f"yardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms")
    print_table(rows, list(rows[0]))
    write_json(args.out, {"benchmark": "sleep", "device": args.device, "yardstick_s": ref,
                          "rows": rows})


if __name__ == "__main__":
    main()
