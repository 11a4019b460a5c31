"""A whole `dropsim simulate` frame with its files: a built-in scene run into a folder by
``run_to_folder``, its frames written in the writer thread (the default) against each frame
written in turn (what an ``on_file`` callback makes it do), the two alternating, repeated, the
best of each kept. Also the share of a frame the writing takes when in turn (maps PNG and EXR,
air droplets, record, manifest), timed around ``write_frame``.

    python benchmarks/bench_write.py [--scenes bunny sphere] [--frames 40] [--repeats 2]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, write_json, yardstick  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=["bunny", "sphere"])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/write.json")
    args = ap.parse_args()
    if args.frames < 1 or args.repeats < 1:
        ap.error("--frames and --repeats must be at least 1")
    from dropsim.io import run as run_mod
    from dropsim.io.builtins import builtin_scene

    real = run_mod.write_frame
    spent = [0.0]

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return real(*a, **k)
        finally:
            spent[0] += time.perf_counter() - t

    ref = yardstick()
    rows = []
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in args.scenes:
            spec = builtin_scene(name)[0]
            run_mod.run_to_folder(spec, Path(tmp) / "warm", frames=2)     # bake, kernels
            shutil.rmtree(Path(tmp) / "warm")
            best = {"thread": float("inf"), "in turn": float("inf")}
            write_share = 0.0
            for _ in range(args.repeats):
                for mode in ("in turn", "thread"):
                    out = Path(tmp) / mode.replace(" ", "-")
                    spent[0] = 0.0
                    run_mod.write_frame = timed
                    t = time.perf_counter()
                    try:
                        run_mod.run_to_folder(spec, out, frames=args.frames, on_file=(
                            (lambda f, p: None) if mode == "in turn" else None))
                    finally:
                        run_mod.write_frame = real
                    wall = time.perf_counter() - t
                    if mode == "in turn" and wall < best[mode]:
                        write_share = spent[0] / wall
                    best[mode] = min(best[mode], wall)
                    shutil.rmtree(out)
            rows.append({"scene": name, "frames": args.frames,
                         "in_turn_s_per_frame": best["in turn"] / args.frames,
                         "thread_s_per_frame": best["thread"] / args.frames,
                         "write_share_in_turn": write_share,
                         "speedup": best["in turn"] / best["thread"]})
            print(f"  {name}: {best['in turn'] / args.frames * 1e3:.0f} ms a frame in turn, "
                  f"{best['thread'] / args.frames * 1e3:.0f} ms with the writer thread", flush=True)
    print_table([{"scene": r["scene"], "frames": r["frames"],
                  "in turn (yardsticks/frame)": f"{r['in_turn_s_per_frame'] / ref:.2f}",
                  "writer thread": f"{r['thread_s_per_frame'] / ref:.2f}",
                  "writing's share in turn": f"{r['write_share_in_turn']:.0%}",
                  "speed-up": f"{r['speedup']:.2f}x"} for r in rows],
                ["scene", "frames", "in turn (yardsticks/frame)", "writer thread",
                 "writing's share in turn", "speed-up"])
    print(f"\nyardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms")
    write_json(args.out, {"benchmark": "write", "yardstick_s": ref, "rows": rows})


if __name__ == "__main__":
    main()
