"""Droplets running over the Stanford bunny across its UV seams.

Scatters droplets on the bunny (discontinuous xatlas atlas, 16 islands), lets them slide for a
few seconds, and writes one PNG with their tracks twice: in the atlas (tracks jump from island to
island where they cross a seam; a ring marks each crossing) and in 3D (the same tracks are
continuous on the model).

    python examples/bunny_tracks.py [--steps 3000] [--droplets 80] [--out out/examples]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np


def simulate(steps: int, n: int, resolution: int, seed: int, every: int = 10):
    from dropsim import shapes
    from dropsim.geometry.atlas import bake_cached
    from dropsim.params import Material, SurfaceParams
    from dropsim.scene import Scene

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = shapes.bunny()
    atlas, _ = bake_cached(mesh, resolution)
    sc = Scene(capacity=4 * n + 100, params=SurfaceParams(coalescence=False), seed=seed)
    body = sc.add_body(atlas, material=Material(mu_kinetic=0.02, pinning=0.05, beta=20.0,
                                                adhesion=2.0))
    sc.scatter(body, n, lambda rng, k: rng.uniform(2e-5, 6e-5, k))
    tracks = {}
    for k in range(steps):
        sc.step(1e-3)
        if k % every == 0:
            d = sc.droplets()
            for i, uid in enumerate(d["id"]):
                if d["phase"][i] != 1:
                    continue
                tracks.setdefault(int(uid), []).append(
                    (d["uv"][i].astype(float), d["position"][i].astype(float),
                     int(atlas.face_island[d["face"][i]])))
    return atlas, tracks, sc


def draw(atlas, tracks, size: int = 900) -> np.ndarray:
    import cv2

    from dropsim.io.export import island_colours

    col = island_colours(atlas.n_islands)
    # -- atlas panel: islands dimmed, tracks in uv
    img_a = np.full((atlas.resolution, atlas.resolution, 3), 30, np.uint8)
    m = atlas.mask
    img_a[m] = (col[atlas.island[m]] * 0.35).astype(np.uint8)
    img_a = cv2.resize(np.ascontiguousarray(img_a[::-1]), (size, size),
                       interpolation=cv2.INTER_NEAREST)
    crossings = 0
    rng = np.random.default_rng(0)
    for tr in tracks.values():
        c = tuple(int(x) for x in rng.integers(120, 256, 3))
        uv = np.array([t[0] for t in tr])
        isl = np.array([t[2] for t in tr])
        px = np.stack([uv[:, 0] * size, (1 - uv[:, 1]) * size], 1).astype(np.int32)
        for a, b, ia, ib in zip(px[:-1], px[1:], isl[:-1], isl[1:]):
            if ia == ib:
                cv2.line(img_a, tuple(map(int, a)), tuple(map(int, b)), c, 2, cv2.LINE_AA)
            else:  # seam jump: ring where it left and where it arrived
                crossings += 1
                cv2.circle(img_a, tuple(map(int, a)), 6, (255, 255, 255), 1, cv2.LINE_AA)
                cv2.circle(img_a, tuple(map(int, b)), 6, (255, 255, 255), 1, cv2.LINE_AA)
    # -- 3D panel: orthographic front view, shaded mesh (painter's order), tracks on top
    v = atlas.vertices
    lo, hi = v.min(0), v.max(0)
    scale = 0.9 * size / float(max(hi[0] - lo[0], hi[1] - lo[1]))
    cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2

    def proj(p):
        p = np.atleast_2d(p)
        return np.stack([(p[:, 0] - cx) * scale + size / 2, size / 2 - (p[:, 1] - cy) * scale],
                        1)

    img_3 = np.full((size, size, 3), 30, np.uint8)
    tri = v[atlas.faces]
    n = atlas.face_normals
    front = n[:, 2] > 0
    order = np.argsort(tri[:, :, 2].mean(1))
    light = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    for f in order[front[order]]:
        shade = 60 + 150 * max(float(n[f] @ light), 0.0)
        c = (col[atlas.face_island[f]] / 255 * shade).astype(int)
        cv2.fillConvexPoly(img_3, proj(tri[f]).astype(np.int32), tuple(int(x) for x in c),
                           cv2.LINE_AA)
    rng = np.random.default_rng(0)
    for tr in tracks.values():
        c = tuple(int(x) for x in rng.integers(120, 256, 3))
        p = np.array([t[1] for t in tr])
        vis = p[:, 2] > cy * 0 + (lo[2] + hi[2]) / 2 - 0.2 * (hi[2] - lo[2])
        q = proj(p).astype(np.int32)
        for k in range(len(q) - 1):
            if vis[k] and vis[k + 1]:
                cv2.line(img_3, tuple(map(int, q[k])), tuple(map(int, q[k + 1])), c, 2,
                         cv2.LINE_AA)
    out = np.concatenate([img_a, np.full((size, 12, 3), 20, np.uint8), img_3], 1)
    cv2.putText(out, "tracks in the atlas (rings: seam crossings)", (10, 24),
                cv2.FONT_HERSHEY_SIMPLEX, 0.6, (235, 235, 235), 1, cv2.LINE_AA)
    cv2.putText(out, "the same tracks on the model (front view)", (size + 22, 24),
                cv2.FONT_HERSHEY_SIMPLEX, 0.6, (235, 235, 235), 1, cv2.LINE_AA)
    return out, crossings


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--droplets", type=int, default=80)
    ap.add_argument("--resolution", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/examples"))
    args = ap.parse_args(argv)
    from dropsim.base.files import write_png

    atlas, tracks, sc = simulate(args.steps, args.droplets, args.resolution, args.seed)
    img, crossings = draw(atlas, tracks)
    path = args.out / "bunny_tracks.png"
    write_png(path, img, bits=8, flip=False)
    mb = sc.mass_budget()
    print(f"{len(tracks)} tracks, {crossings} seam crossings, {sc.counts()['detached_total']} "
          f"droplets left the surface; mass budget {mb['total']:.6g} kg; wrote {path}")
    return path, crossings


if __name__ == "__main__":
    main()
