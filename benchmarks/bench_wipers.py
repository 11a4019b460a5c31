"""A step's cost with two wipers against the same scene without them, in the same run: a 1.2 m
pane raked 60 degrees with 10,000 drops on it (merging on, no trails), two wipers sweeping 110
degrees each with a 1.2 s stroke, 1 ms steps; the step timed over a whole stroke (both ways:
the blades push drops all the time), the scenes alternated, the median of the repetitions
reported as a ratio. Two cases: "parked" (still air: without wipers every drop is pinned and
asleep, the cheapest step there is, so the ratio is the largest) and "driving" (the air at
30 m/s meeting the glass, in a 2 cm boundary layer, on glass with less pinning: the larger
drops run up it and are blown off with or without the blades). The wipe stage's own time is reported too. The issue's
target: with wipers within 1.2x of without.

    python benchmarks/bench_wipers.py [--quick] [--device cpu] [--out benchmarks/results/wipers.json]

``--quick``: 300 timed steps, one repetition (a smoke run).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, write_json, yardstick  # noqa: E402


def scene(wipers: bool, device: str, case: str = "parked", n: int = 10000):
    from dropsim import shapes
    from dropsim.geometry.transforms import rigid
    from dropsim.params import Environment, Material, SurfaceParams
    from dropsim.scene import Scene
    from dropsim.wipers import Wiper

    env = Environment() if case == "parked" else Environment(
        wind=(0.0, 0.0, 30.0), boundary_layer=0.02)     # the pane faces -z: the air meets it
    sc = Scene(capacity=2 * n + 1000, device=device, seed=2, environment=env,
               params=SurfaceParams(trail_subdivision=0))
    b = sc.add_body(shapes.plane(1.2, 16), resolution=512, transform=rigid((0, 0, 0), (-60, 0, 0)),
                    material=Material(pinning=1.0, mu_static=0.3) if case == "parked" else
                    Material(pinning=0.3, mu_static=0.1))
    sc.scatter(b, n, lambda rng, k: rng.uniform(2e-7, 5e-6, k))
    if wipers:
        for x, s in ((-0.3, 1.0), (0.3, 1.0)):
            sc.add_wiper(Wiper(body=0, pivot=(x, 0.0, 0.58), rest=(1.0, 0.0, 0.0), arm=0.3,
                               blade=0.35, sweep=110.0 * s, period=1.2))
    sc.run(20, 1e-3)                          # compile, first merges
    return sc


def timed(sc, steps):
    t = time.perf_counter()
    sc.run(steps, 1e-3)
    return (time.perf_counter() - t) / steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="300 steps, one repetition")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="benchmarks/results/wipers.json")
    args = ap.parse_args(argv)
    steps, reps = (300, 1) if args.quick else (1200, 3)
    ref = yardstick()
    rows, out = [], {}
    for case in ("parked", "driving"):
        t = {False: [], True: []}
        stage = []
        for _ in range(reps):
            for w in (False, True):
                sc = scene(w, args.device, case)
                t[w].append(timed(sc, steps))
                if w:
                    stage.append(wipe_stage(sc, 100))
        off, on = float(np.median(t[False])), float(np.median(t[True]))
        st = float(np.median(stage))
        out[case] = {"without_s": off, "with_s": on, "wipe_stage_s": st, "ratio": on / off}
        rows.append({"case": case, "without, ms": f"{off * 1e3:.2f}",
                     "with two wipers, ms": f"{on * 1e3:.2f}", "ratio": f"{on / off:.2f}",
                     "wipe stage, ms": f"{st * 1e3:.2f}",
                     "step / yardstick": f"{on / ref:.4f}"})
        print(rows[-1], flush=True)
    print(f"yardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms; 10,000 drops, "
          f"{steps} steps of 1 ms, median of {reps}")
    print_table(rows, list(rows[0]))
    write_json(args.out, {"benchmark": "wipers", "device": args.device, "yardstick_s": ref,
                          "steps": steps, "repetitions": reps, "cases": out, "rows": rows})


def wipe_stage(sc, steps):
    """Seconds a step of the wipe stage alone takes (on the scene as it is)."""
    import warp as wp

    m, s, c = sc.model, sc.state, sc.control
    t0 = s.time
    t = time.perf_counter()
    for k in range(steps):
        sc.wipe.step(m, s, c, 1e-3)
        s.time += 1e-3
    wp.synchronize_device(m.device)
    took = (time.perf_counter() - t) / steps
    s.time = t0
    return took


if __name__ == "__main__":
    main()
