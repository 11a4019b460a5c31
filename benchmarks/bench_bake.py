"""Bake time and peak memory on the bunny (3.7k triangles) and on it subdivided (15k, 59k),
at R = 256, 512, 1024, 2048. Each case runs in a fresh process so its peak memory is its own.

    python benchmarks/bench_bake.py [--quick | --smoke] [--repeats N] [--device cpu] [--out benchmarks/results/bake.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import peak_rss_mb, print_table, write_json, yardstick  # noqa: E402


def one_case(levels: int, R: int, device: str, repeat: int) -> dict:
    import warnings

    from dropsim import shapes
    from dropsim.geometry.atlas import bake
    from dropsim.geometry.mesh import subdivide

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = shapes.bunny()
        if levels:
            mesh = subdivide(mesh, levels)
    bake(mesh, 64, device=device)          # compile / load kernels, warm caches
    rss0 = peak_rss_mb()
    best, phases = float("inf"), {}
    for _ in range(repeat):
        tm = {}
        t = time.perf_counter()
        atlas = bake(mesh, R, device=device, timings=tm)
        dt = time.perf_counter() - t
        if dt < best:
            best, phases = dt, tm
    return {"faces": int(mesh.n_faces), "R": R, "seconds": best,
            "peak_rss_mb": peak_rss_mb(), "rss_growth_mb": peak_rss_mb() - rss0,
            "phases": phases, "coverage": float(atlas.mask.mean())}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="only R = 256, 512 on 3.7k and 15k")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="benchmarks/results/bake.json")
    ap.add_argument("--smoke", action="store_true",
                    help="one case (3.7k faces at 256^2, one bake): that it runs, not a timing")
    ap.add_argument("--repeats", type=int, default=None,
                    help="bakes per case, best kept (default 3, 1 at 2048^2)")
    ap.add_argument("--case", nargs=3, type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        lv, R, repeats = args.case
        print(json.dumps(one_case(lv, R, args.device, repeats)))
        return
    if args.repeats is not None and args.repeats < 1:
        ap.error(f"--repeats {args.repeats}: give 1 or more")
    levels = [0] if args.smoke else [0, 1] if args.quick else [0, 1, 2]
    sizes = [256] if args.smoke else [256, 512] if args.quick else [256, 512, 1024, 2048]
    if args.smoke:
        args.repeats = 1
    ref = yardstick()
    rows = []
    for lv in levels:
        for R in sizes:
            repeats = args.repeats or (3 if R <= 1024 else 1)
            r = subprocess.run([sys.executable, __file__, "--case", str(lv), str(R), str(repeats),
                                "--device", args.device], capture_output=True, text=True,
                               check=True)
            res = json.loads(r.stdout.strip().splitlines()[-1])
            res["x_yardstick"] = res["seconds"] / ref
            rows.append(res)
            ph = res["phases"]
            top = max(ph, key=ph.get)
            print(f"  {res['faces']:>6} faces  {R:>4}^2  {res['seconds']:.3f} s  "
                  f"({top} {ph[top] / res['seconds']:.0%})  peak {res['peak_rss_mb']:.0f} MB",
                  flush=True)
    table = [{"faces": r["faces"], "R": r["R"], "bake_s": f"{r['seconds']:.3f}",
              "x_yardstick": f"{r['x_yardstick']:.1f}", "x_first": f"{r['seconds'] / rows[0]['seconds']:.1f}",
              "peak_MB": f"{r['peak_rss_mb']:.0f}",
              **{k: f"{v / r['seconds']:.0%}" for k, v in r["phases"].items()}} for r in rows]
    print(f"\nyardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms")
    print_table(table, ["faces", "R", "bake_s", "x_yardstick", "x_first", "peak_MB", "geometry",
                        "raster", "texels", "seams", "jump"])
    write_json(args.out, {"benchmark": "bake", "device": args.device, "yardstick_s": ref,
                          "cases": rows})


if __name__ == "__main__":
    main()
