"""`dropsim bench`: the paper's tables 2 and 3 (frames/s of a 60 Hz animation against the
number of particles and of triangles), dropsim against its baselines, measured in one run, and
its figures 15 and 16 (what each method does with the same water on a sphere and on the
bunny's discontinuous atlas; :mod:`dropsim.bench.figures`). The command is ``dropsim
bench`` (:mod:`dropsim.cli.bench`).

Rows:

- **dropsim, physics**: one surface step of 1/60 s a frame (its implicit friction is exact
  at that step);
- **dropsim, physics + maps**: the same, plus the frame's height, normal, wetness and
  coverage maps (512^2, bridges on);
- **texture-space SPH** (:mod:`dropsim.baselines.texture_sph`, the paper's [23]): as many
  steps of its CFL time step as make 1/60 s (about 50 us at 1 mm spacing), physics only;
- **3D SPH, plain / improved** (SPlisHSPlasH through ``pysplishsplash``,
  ``pip install pysplishsplash==2.19.0``; :mod:`dropsim.baselines.splishsplash`): cubes of
  512 particles falling on the row's mesh (scaled to a 0.5 m bounding radius) at its 0.5 ms
  step, 2 threads, timed once they have landed; skipped with the reason when it is not
  installed, reported as blown up when it ends with NaN.

Each row gives frames/s, the real-time factor (simulated / wall seconds) and its ratio to
dropsim's physics row. Timing is the median frame after a few settling frames, on this
machine, all rows in the same run (``--device`` for dropsim's rows).
"""

from __future__ import annotations

import importlib.util
import math
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np


FRAME = 1.0 / 60.0


def _surface_mesh(name: str):
    from ..geometry import shapes
    from ..geometry.mesh import subdivide

    if name.startswith("icosphere-"):
        return shapes.icosphere(radius=0.1, subdivisions=int(name.split("-")[1]))
    if name == "bunny-x4":
        return subdivide(shapes.bunny(), 1)
    return shapes.bunny()


def _median(ts):
    return float(np.median(ts)) if ts else float("nan")


def frame_scene(atlas, n, device=None, pinning=0.5):
    """(scene, body): ``n`` droplets scattered over the atlas's mesh, covering about 15 % of it
    (masses spread by e around the size that does), trails n = 1, the frame benchmarks'
    material (the settings of the paper's tables 2 and 3; ``pinning`` 0: they all slide)."""
    from ..params import Material, SurfaceParams
    from ..scene import Scene

    t = atlas.vertices[atlas.faces]
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()
    a = math.sqrt(0.15 * area / (n * math.pi))
    m = 1000 * 2 / 3 * math.pi * a ** 3
    sc = Scene(capacity=2 * n + 1000, params=SurfaceParams(trail_subdivision=1), device=device,
               seed=2)
    b = sc.add_body(atlas, material=Material(mu_kinetic=0.05, pinning=pinning))
    sc.scatter(b, n, lambda rng, k: m * np.exp(rng.uniform(-1, 1, k)))
    return sc, b


def dropsim_row(atlas, n, frames, maps, device=None, settle=3):
    """Frames/s of the physics (droplets settling, as the paper measures) or, with ``maps``,
    of the physics and the maps while it rains: the same droplets with no pinning, measured
    from the frame after they are put down, while they slide, merge and shed trails (every
    frame's maps change: the settled case repaints almost nothing)."""
    from ..maps.painter import Painter

    sc, b = frame_scene(atlas, n, device, pinning=0.0 if maps else 0.5)
    if maps:
        settle = 1
    p = Painter.for_body(sc, b) if maps else None
    ts, t0 = [], time.perf_counter()
    for k, _ in enumerate(sc.run_frames(settle + frames, FRAME, 1)):   # the one frame loop
        if p is not None:
            p.paint(FRAME, copy=False)
        if k >= settle:
            ts.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
    return _median(ts), {"steps_per_frame": 1, "dt_s": FRAME}


def tsph_row(atlas, n, frames, settle=1):
    from ..baselines.texture_sph import TextureSPH

    s = TextureSPH(atlas, gravity=(0.0, -9.81, 0.0), spacing=1e-3)
    rng = np.random.default_rng(5)
    F = len(atlas.faces)
    tries = 0
    while s.n < n and tries < 50 * n:
        f = int(rng.integers(F))
        uv = atlas.uvs[atlas.face_uvs[f]].mean(0)
        try:
            s.add_drop(uv, 3e-3)
        except ValueError:
            pass
        tries += 1
    if s.n > n:
        s.uv, s.vel, s.island = s.uv[:n], s.vel[:n], s.island[:n]
    dt = s.stable_dt()
    per = max(1, math.ceil(FRAME / dt))
    ts = []
    for k in range(settle + frames):
        t0 = time.perf_counter()
        for _ in range(per):
            s.step(FRAME / per)
        if k >= settle:
            ts.append(time.perf_counter() - t0)
    return _median(ts), {"steps_per_frame": per, "dt_s": FRAME / per, "particles": s.n,
                         "leaked": s.leaked}



def _peer_map(quick):
    from ..baselines.splishsplash import PEER_MAP_QUICK

    return PEER_MAP_QUICK if quick else 40


ROWS = ("dropsim, physics", "dropsim, physics + maps", "texture-space SPH",
        "3D SPH plain (SPlisHSPlasH)", "3D SPH improved (SPlisHSPlasH)")


def sph_row(n, variant, quick, cache, mesh_name="icosphere-5", folder=None):
    """The SPlisHSPlasH peer at about n particles (cubes of 512) falling on ``mesh_name``
    (scaled to a bounding radius of 0.5 m): frames/s of 1/60 s. The timed steps start once
    the cubes (5 cm above the surface) have landed."""
    from ..baselines.splishsplash import PEER_MAP_QUICK, run_peer

    cubes = max(1, round(n / 512))                 # the peer's fluid comes in cubes of 512
    if quick:                                      # (a smoke run: one mesh for every row)
        mesh_name = "icosphere-2"
    key = (cubes, variant, mesh_name)
    if key not in cache:
        mesh = None if mesh_name == "icosphere-5" else _surface_mesh(mesh_name)
        cache[key] = run_peer(512 * cubes, variant, warm=5 if quick else 200,
                              timed=10 if quick else 400, mesh=mesh, mesh_name=mesh_name,
                              folder=folder, map_resolution=PEER_MAP_QUICK if quick else 40)
    r = dict(cache[key])
    if "steps_per_s" in r:
        r["frame_s"] = (FRAME / r["dt_s"]) / r["steps_per_s"]
        r["fps"] = 1.0 / r["frame_s"]
        r["realtime"] = FRAME / r["frame_s"]
        r["steps_per_frame"] = round(FRAME / r["dt_s"])
    elif "failed" in r:
        r["skipped"] = f"failed: {r['failed']}"
    else:
        r["skipped"] = f"skipped: {r['skipped']}"
    return r


def _measure(atlas, n, frames, device, quick=False, cache=None, mesh_name="icosphere-5",
             folder=None):
    out = {}
    for name in ROWS:
        if name.startswith("3D SPH"):
            out[name] = sph_row(n, "plain" if "plain" in name else "improved", quick,
                                cache if cache is not None else {}, mesh_name, folder)
            continue
        if name.startswith("dropsim"):
            s, info = dropsim_row(atlas, n, frames, "maps" in name, device)
        else:
            s, info = tsph_row(atlas, n, frames, settle=0 if quick else 1)
        out[name] = {"frame_s": s, "fps": 1.0 / s, "realtime": FRAME / s, **info}
    base = out[ROWS[0]]["fps"]
    for r in out.values():
        if "fps" in r:
            r["ratio_to_dropsim"] = r["fps"] / base
    return out


def run_bench(quick=False, device=None, out=None, frames=None, figures=True, say=print):
    """Measure tables 2 and 3; returns the result dictionary (also written as JSON).
    ``say(text)`` reports each part as it starts."""
    from ..geometry.atlas import bake_cached

    frames = frames or (2 if quick else 8)
    parts = [200, 500] if quick else [500, 1000, 5000, 10000]
    meshes = ["icosphere-2", "icosphere-3"] if quick else ["icosphere-2", "icosphere-3",
                                                            "bunny-x4", "icosphere-5"]
    res = 256 if quick else 512
    atlases = {}

    def atlas(name):
        if name not in atlases:
            atlases[name] = bake_cached(_surface_mesh(name), res)[0]
        return atlases[name]

    big = "icosphere-3" if quick else "bunny-x4"
    cache = {}
    t2, t3 = [], []
    n3 = 500 if quick else 5000
    with tempfile.TemporaryDirectory() as peer:     # the peer's scenes and volume maps
        for n in parts:
            say(f"table 2: {n} particles on {big}")
            t2.append({"particles": n, "mesh": big, "triangles": len(atlas(big).faces),
                       "rows": _measure(atlas(big), n, frames, device, quick, cache, big,
                                        peer)})
        for name in meshes:
            say(f"table 3: {n3} particles on {name}")
            t3.append({"particles": n3, "mesh": name, "triangles": len(atlas(name).faces),
                       "rows": _measure(atlas(name), n3, frames, device, quick, cache, name,
                                        peer)})
        figs = {}
        if out is not None and figures:
            from .figures import figure15, figure16

            Path(out).mkdir(parents=True, exist_ok=True)
            say("figure 15: four methods on a sphere")
            figs["figure15"] = figure15(Path(out) / "figure15.png", quick, Path(peer))
            say("figure 16: texture-space SPH and dropsim on the bunny's atlas")
            figs["figure16"] = figure16(Path(out) / "figure16.png", quick)
    result = {"format": "dropsim-bench", "version": 1, "quick": quick, "frames": frames,
              "frame_s": FRAME, "device": device or "cpu", "map_resolution": res,
              "machine": {"python": platform.python_version(), "processor": platform.machine(),
                          "cpus": os.cpu_count()},
              "includes": {ROWS[0]: "surface physics, one 1/60 s step a frame",
                           ROWS[1]: f"surface physics and the {res}^2 maps (bridges on) "
                                    "while it rains: the droplets unpinned, sliding, merging "
                                    "and shedding trails, measured from their second frame",
                           ROWS[2]: "physics only, its CFL step (about 50 us)",
                           ROWS[3]: "WCSPH, no viscosity or surface tension; cubes of 512 "
                                    "particles (r 1 cm) falling on the row's mesh scaled to "
                                    "a bounding radius of 0.5 m, volume-map boundary "
                                    f"({_peer_map(quick)}^3), "
                                    + ("timed from the start, on icosphere-2 in every row "
                                       "(quick)" if quick else
                                       "timed from 0.1 s, once they land") +
                                    "; 0.5 ms steps, 2 threads",
                           ROWS[4]: "WCSPH + Akinci 2013 surface tension + standard "
                                    "viscosity, as plain"},
              "table2": t2, "table3": t3, **figs}
    if out is not None:
        from ..base.files import write_json

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        _plot(result, out / "bench.png")
        write_json(out / "bench.json", result)
    return result


def _plot(result, path):
    """Frames/s against triangles (the paper's figure 21), when matplotlib is installed."""
    if importlib.util.find_spec("matplotlib") is None:
        result["plot"] = "skipped: matplotlib is not installed (pip install 'dropsim[bench]')"
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    tri = [r["triangles"] for r in result["table3"]]
    for name in ROWS:
        fps = [r["rows"][name].get("fps") for r in result["table3"]]
        if all(f is not None for f in fps):
            ax.plot(tri, fps, marker="o", label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("triangles")
    ax.set_ylabel("frames/s (60 Hz animation)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    from ..base.files import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    result["plot"] = str(path)
