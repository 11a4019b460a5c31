"""How full the droplet pool gets over a long run: live droplets, trails, free slots, trails
dropped and the mass that joined the wetness film, every so many frames of a built-in scene
(default: `sphere`, 9,000 frames = 5 minutes simulated). Before trail droplets joined the film
the `sphere` scene filled its 20,000-slot pool at frame 348.

    python benchmarks/pool_occupancy.py [--scene sphere] [--frames 9000] [--every 500]
                                        [--out benchmarks/results/pool_occupancy.json]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, write_json  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="sphere")
    ap.add_argument("--frames", type=int, default=9000)
    ap.add_argument("--every", type=int, default=500)
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default="benchmarks/results/pool_occupancy.json")
    args = ap.parse_args(argv)

    from dropsim.io.scenefile import build_scene
    from dropsim.io.builtins import builtin_scene

    spec = builtin_scene(args.scene)[0]
    sc = build_scene(spec, device=args.device)
    rows, t0 = [], time.perf_counter()
    for f in sc.run_frames(args.frames, spec.dt, spec.substeps):
        if f % args.every == 0 or f == args.frames:
            c, mb = sc.counts(), sc.mass_budget()
            rows.append({"frame": f, "sim_s": round(sc.time, 2), "live": c["surface"] + c["air"],
                         "trails": c["trails"], "free_pct": round(100 * c["free"] /
                                                                 spec.capacity, 1),
                         "trails_dropped": c["trails_dropped_pool_full"],
                         "film_kg": f"{mb['film']:.3g}",
                         "mass_err": f"{abs(mb['total'] - mb['added']) / mb['added']:.1e}",
                         "wall_s": round(time.perf_counter() - t0, 1)})
            print(rows[-1], flush=True)
    print_table(rows, list(rows[0]))
    write_json(args.out, {"scene": args.scene, "capacity": spec.capacity, "rows": rows})


if __name__ == "__main__":
    main()
