"""What merging along the paths of fast drops costs (``SurfaceParams.swept_merge``, on by
default): the same scenes with the sweep on and off, in the same run, the scenes alternated,
the median of the repetitions reported as a ratio (on / off). Three cases:

- "windshield": the built-in windshield (driving at 25 m/s through 60 mm/h of rain, two
  wipers, merging every second step of 1/510 s), its physics for 1 s of rain after 1 s;
  drops land at speed every step and run up the glass: many fast drops;
- "bunny": the frame benchmarks' 10,000 droplets on the bunny subdivided to 14.7k triangles
  (``dropsim bench``'s scene, no pinning: they slide, merge and shed trails), steps of 1/60 s;
- "pane at 30 m/s": 10,000 drops on a raked pane in 30 m/s of air over a 2 cm boundary
  layer (``bench_wipers.py``'s "driving" case, without wipers), steps of 1 ms.

    python benchmarks/bench_swept.py [--quick] [--device cpu] [--out benchmarks/results/swept.json]

``--quick``: fewer steps, one repetition (a smoke run).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import frame_scene, print_table, write_json, yardstick  # noqa: E402


def _set_sweep(sc, on: bool):
    sc.params = dataclasses.replace(sc.params, swept_merge=on)


def windshield(on: bool, device: str, quick: bool):
    from dropsim.io.builtins import builtin_scene
    from dropsim.io.scenefile import build_scene

    spec = builtin_scene("windshield")[0]
    spec = dataclasses.replace(spec, surface=dataclasses.replace(spec.surface, swept_merge=on))
    sc = build_scene(spec, device=device)
    warm = spec.substeps * (8 if quick else 30)
    sc.run(warm, spec.dt)                    # rain on the glass, the wipers going
    return sc, spec.dt, spec.substeps * (4 if quick else 30)


def bunny(on: bool, device: str, quick: bool):
    from dropsim.bench.tables import _surface_mesh
    from dropsim.geometry.atlas import bake_cached

    sc, _ = frame_scene(bake_cached(_surface_mesh("bunny-x4"), 512)[0], 10000, device,
                        pinning=0.0)
    _set_sweep(sc, on)
    sc.run(2, 1 / 60)
    return sc, 1 / 60, 10 if quick else 60


def pane(on: bool, device: str, quick: bool):
    from bench_wipers import scene

    sc = scene(False, device, "driving")
    _set_sweep(sc, on)
    sc.run(20, 1e-3)
    return sc, 1e-3, 200 if quick else 1000


CASES = {"windshield": windshield, "bunny": bunny, "pane at 30 m/s": pane}


def timed(sc, dt, steps):
    t = time.perf_counter()
    sc.run(steps, dt)
    return (time.perf_counter() - t) / steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps, one repetition")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="benchmarks/results/swept.json")
    args = ap.parse_args(argv)
    reps = 1 if args.quick else 3
    ref = yardstick()
    rows, out = [], {}
    for name, make in CASES.items():
        t = {False: [], True: []}
        info = {}
        for _ in range(reps):
            for on in (False, True):
                sc, dt, steps = make(on, args.device, args.quick)
                t[on].append(timed(sc, dt, steps))
                c = sc.counts()
                info[on] = (c["surface"], c["merged_total"])
        off, on = float(np.median(t[False])), float(np.median(t[True]))
        out[name] = {"off_s": off, "on_s": on, "ratio": on / off,
                     "surface_drops": info[True][0], "merged_on": info[True][1],
                     "merged_off": info[False][1]}
        rows.append({"case": name, "sweep off, ms": f"{off * 1e3:.2f}",
                     "sweep on, ms": f"{on * 1e3:.2f}", "ratio": f"{on / off:.2f}",
                     "surface drops": str(info[True][0]),
                     "merged (on / off)": f"{info[True][1]} / {info[False][1]}",
                     "step / yardstick": f"{on / ref:.4f}"})
        print(rows[-1], flush=True)
    print(f"yardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms; a step's time, "
          f"median of {reps}")
    print_table(rows, list(rows[0]))
    write_json(args.out, {"benchmark": "swept_merge", "device": args.device, "yardstick_s": ref,
                          "repetitions": reps, "cases": out, "rows": rows})


if __name__ == "__main__":
    main()
