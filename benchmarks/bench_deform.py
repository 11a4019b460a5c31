"""A deforming body's per-step update, per triangle: the surface model's rows made again
(positions, crease-aware normals, tangent frames, curvature, Jacobians, hinge rotations),
the residual motion's corner velocities and accelerations, the writes and the BVH refit
(:class:`dropsim.deform.DeformStage`), on meshes of 898 (the face) to 58,784 triangles (the
bunny subdivided twice), each with 2,000 droplets on it and a travelling wave through it; and
a whole step of the deforming body against the same body rigid, in the same run.

    python benchmarks/bench_deform.py [--quick] [--device cpu] [--out benchmarks/results/deform.json]

``--quick``: fewer steps and the two smaller meshes (a smoke run). Times are also given as
multiples of the yardstick (numpy's sort of 2^22 float32) measured in the same run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import print_table, write_json, yardstick  # noqa: E402


def meshes(quick: bool):
    from dropsim import shapes
    from dropsim.geometry.mesh import subdivide

    out = [("face", shapes.face()), ("bunny", shapes.bunny())]
    if not quick:
        b = shapes.bunny()
        out += [("bunny x1", subdivide(b, 1)), ("bunny x2", subdivide(b, 2))]
    return out


def scene(mesh, deforming: bool, device: str):
    from dropsim.params import Material, SurfaceParams
    from dropsim.scene import Scene

    sc = Scene(capacity=5000, device=device, seed=3, params=SurfaceParams(trail_subdivision=0))
    b = sc.add_body(mesh, resolution=512, material=Material(pinning=0.3))
    if deforming:
        rest = b.atlas.vertices.copy()
        ext = float(np.ptp(rest, axis=0).max())

        def wave(t):                        # a travelling wave, 2 % of the size
            X = rest.copy()
            X[:, 1] += 0.02 * ext * np.sin(12.0 * rest[:, 0] / ext - 8.0 * t)
            return X

        sc.set_deformation(b, wave)
    sc.scatter(b, 2000, lambda rng, k: rng.uniform(2e-7, 2e-5, k))
    sc.run(5, 1 / 600)                      # compile, first merges
    return sc


def timed(fn, steps):
    t = time.perf_counter()
    for _ in range(steps):
        fn()
    return (time.perf_counter() - t) / steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="benchmarks/results/deform.json")
    args = ap.parse_args(argv)
    steps, reps = (20, 1) if args.quick else (60, 3)
    ref = yardstick()
    rows, cases = [], {}
    dt = 1 / 600
    for name, mesh in meshes(args.quick):
        F = mesh.n_faces
        rigid, deform, stage = [], [], []
        for _ in range(reps):
            a = scene(mesh, False, args.device)
            rigid.append(timed(lambda: a.step(dt), steps))
            b = scene(mesh, True, args.device)
            deform.append(timed(lambda: b.step(dt), steps))
            m, s, c = b.model, b.state, b.control

            def only():
                b.deform.step(m, s, c, dt)
                s.time += dt
            stage.append(timed(only, steps))
        r, d, st = (float(np.median(x)) for x in (rigid, deform, stage))
        cases[name] = {"triangles": F, "rigid_step_s": r, "deforming_step_s": d,
                       "deform_stage_s": st, "per_triangle_s": st / F}
        rows.append({"mesh": name, "triangles": f"{F:,}", "rigid step, ms": f"{r * 1e3:.2f}",
                     "deforming step, ms": f"{d * 1e3:.2f}", "ratio": f"{d / r:.2f}",
                     "update, ms": f"{st * 1e3:.2f}",
                     "update per triangle, us": f"{st / F * 1e6:.2f}",
                     "update / yardstick": f"{st / ref:.3f}"})
        print(rows[-1], flush=True)
    print(f"yardstick (numpy sort of 2^22 float32): {ref * 1e3:.1f} ms; 2,000 droplets, "
          f"steps of {dt * 1e3:.3f} ms, median of {reps} x {steps} steps")
    print_table(rows, list(rows[0]))
    write_json(args.out, {"benchmark": "deform", "device": args.device, "yardstick_s": ref,
                          "steps": steps, "repetitions": reps, "cases": cases, "rows": rows})


if __name__ == "__main__":
    main()
