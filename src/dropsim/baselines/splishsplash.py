"""The 3D SPH peer: SPlisHSPlasH (``pip install pysplishsplash==2.19.0``), run headless in a
child process, with the settings and traps of ../shared/bench/SPH-PEER.md:

- cubes of 8 x 8 x 8 particles (radius 0.01 m) falling on a static icosphere of radius 0.5 m
  (20,480 triangles), or on any mesh scaled to a bounding radius of 0.5 m (the bunny), with a
  volume-map boundary (map resolution 40^3);
- fixed time step 0.5 ms (cflMethod 0); warm-up steps left out of the timing;
- "plain": WCSPH (stiffness 50000, exponent 7), no viscosity, no surface tension;
  "improved": the same plus Akinci 2013 surface tension (0.2, boundary 0.05) and standard
  viscosity 0.01;
- the child gets ``LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0`` (the wheel's own
  libGLdispatch clashes with the system's), ``OMP_NUM_THREADS`` and
  ``OMP_WAIT_POLICY=passive`` (on a shared 2-core machine it collapses otherwise);
- runs that end with NaN particles are reported as blown up, not hidden.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["available", "run_peer", "scene"]

GLDISPATCH = "/lib/x86_64-linux-gnu/libGLdispatch.so.0"
#: the volume map's cells a side in quick benchmark runs (40, as the settings were measured, else)
PEER_MAP_QUICK = 20


def available() -> str | None:
    """None when the peer can run, else why not."""
    if importlib.util.find_spec("pysplishsplash") is None:
        return "pysplishsplash is not installed (pip install pysplishsplash==2.19.0)"
    return None


def _peer_mesh(mesh):
    """A trimesh of ``mesh`` (None: the 20,480-triangle icosphere of radius 0.5 m; else anything
    with ``vertices`` and ``faces``), centred and scaled to a bounding radius of 0.5 m, the
    scale the peer's settings were measured at."""
    import numpy as np
    import trimesh

    if mesh is None:
        return trimesh.creation.icosphere(subdivisions=5, radius=0.5)
    v = np.asarray(mesh.vertices, float)
    c = 0.5 * (v.min(0) + v.max(0))
    r = float(np.linalg.norm(v - c, axis=1).max())
    if not r > 0:
        raise ValueError("the peer's mesh has no extent")
    return trimesh.Trimesh((v - c) * (0.5 / r), np.asarray(mesh.faces), process=False)


def scene(folder: Path, particles: int, variant: str, dt: float = 5e-4, mesh=None,
          directions=None, mesh_name: str = "sphere", map_resolution: int = 40) -> Path:
    """Write the scene (JSON and the mesh's OBJ) into ``folder``; returns the JSON path.

    Cubes of 512 particles start 5 cm above the surface: at the unit ``directions`` from the
    centre when given (one cube each, ``particles`` is then ignored), else on a grid over the
    mesh's top."""
    import numpy as np

    folder.mkdir(parents=True, exist_ok=True)
    tm = _peer_mesh(mesh)
    obj = folder / f"{mesh_name}.obj"
    if not obj.exists():
        tm.export(obj)
    r = 0.01
    side = 8.5 * 2 * r            # SPlisHSPlasH fills floor(side / 2r) = 8 particles a side
    V = np.asarray(tm.vertices)
    centres = []
    if directions is not None:
        for d in np.atleast_2d(np.asarray(directions, float)):
            d = d / np.linalg.norm(d)
            hit = V @ d                         # the surface's extent along d
            centres.append(d * (hit.max() + 0.05 + side * 0.5 * np.abs(d).sum()))
    else:
        cubes = max(1, round(particles / 512))
        k = int(np.ceil(np.sqrt(cubes)))
        for c in range(cubes):
            x = (c % k - (k - 1) / 2) * (side + 0.04)
            z = (c // k - (k - 1) / 2) * (side + 0.04)
            under = (np.abs(V[:, 0] - x) < side) & (np.abs(V[:, 2] - z) < side)
            top = V[under, 1].max() if under.any() else V[:, 1].min()
            centres.append(np.array([x, top + 0.05 + side / 2, z]))
    blocks = [{"denseMode": 0, "start": (c - side / 2).tolist(), "end": (c + side / 2).tolist()}
              for c in centres]
    material = {"id": "Fluid", "density0": 1000.0, "viscosityMethod": 0,
                "surfaceTensionMethod": 0}
    if variant == "improved":
        material.update({"viscosityMethod": 1, "Standard viscosity": {"viscosity": 0.01},
                         "surfaceTensionMethod": 2,
                         "Akinci et al. 2013": {"surfaceTension": 0.2,
                                                "surfaceTensionBoundary": 0.05}})
    elif variant != "plain":
        raise ValueError(f"variant {variant!r}: use 'plain' or 'improved'")
    data = {
        "Configuration": {"particleRadius": r, "simulationMethod": 0,
                          "WCSPH": {"stiffness": 50000, "exponent": 7},
                          "timeStepSize": dt, "cflMethod": 0, "boundaryHandlingMethod": 2,
                          "gravitation": [0.0, -9.81, 0.0],
                          "numberOfStepsPerRenderUpdate": 1},
        "Materials": [material],
        "RigidBodies": [{"geometryFile": obj.name, "translation": [0, 0, 0],
                         "rotationAxis": [1, 0, 0], "rotationAngle": 0, "scale": [1, 1, 1],
                         "isDynamic": False, "isWall": False, "mapInvert": False,
                         "mapThickness": 0.0,
                         "mapResolution": [int(map_resolution)] * 3}],
        "FluidBlocks": blocks,
    }
    p = folder / f"scene-{mesh_name}-{variant}-{len(blocks)}.json"
    p.write_text(json.dumps(data, indent=1))
    return p


_CHILD = r"""
import json, sys, time, math
import pysplishsplash as sph
scene, warm, timed, dt = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
where = sys.argv[6] if len(sys.argv) > 6 else ""
every = int(sys.argv[7]) if len(sys.argv) > 7 else 0
stamps = []
first = []
samples = []
def positions():
    fm = sph.Simulation.getCurrent().getFluidModel(0)
    return [[float(x) for x in fm.getPosition(i)] for i in range(fm.numActiveParticles())]
base = sph.Exec.SimulatorBase()
base.init(sceneFile=scene, useGui=False, useCache=True, initialPause=False,
          outputDir=sys.argv[5], stopAt=(warm + timed) * dt + 0.5 * dt)
def cb():
    stamps.append(time.perf_counter())
    if where and not first:
        first.append(positions())
    if where and every and len(stamps) % every == 0:
        samples.append(positions())
base.setTimeStepCB(cb)
base.initSimulation()
base.runSimulation()
sim = sph.Simulation.getCurrent()
fm = sim.getFluidModel(0)
n = fm.numActiveParticles()
bad = 0
for i in range(n):
    p = fm.getPosition(i)
    if not all(math.isfinite(float(x)) for x in p):
        bad += 1
if where:
    with open(where, "w") as fh:
        json.dump({"initial": first[0] if first else [], "final": positions(),
                   "samples": samples}, fh)
base.cleanup()
t = stamps[warm:]
print(json.dumps({"steps": len(t) - 1, "seconds": t[-1] - t[0] if len(t) > 1 else float("nan"),
                  "particles": n, "nan_particles": bad}))
"""


def run_peer(particles: int, variant: str, warm: int = 20, timed: int = 100, dt: float = 5e-4,
             threads: int = 2, timeout: float = 900.0, mesh=None, mesh_name: str = "sphere",
             directions=None, folder=None, positions: bool = False,
             sample_every: int = 0, map_resolution: int = 40) -> dict:
    """Run the peer in a child process; returns steps_per_s, particles, nan_particles (or
    ``skipped`` / ``failed`` with the reason); with ``positions`` also ``initial`` and
    ``final`` (n, 3) particle positions (m, the mesh scaled to a bounding radius of 0.5 m),
    and with ``sample_every`` K, ``samples``: the positions after every K steps.

    ``folder``: where the scene and the peer's volume-map cache go (reused across calls with
    the same mesh; a temporary folder when None). ``map_resolution``: the volume map's cells
    a side (40, as the settings were measured; fewer build faster, for smoke runs)."""
    import numpy as np

    why = available()
    if why:
        return {"skipped": why}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(folder) if folder is not None else Path(tmp)
        path = scene(work, particles, variant, dt, mesh=mesh, directions=directions,
                     mesh_name=mesh_name, map_resolution=map_resolution).resolve()
        env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY="passive")
        if os.path.exists(GLDISPATCH):
            env["LD_PRELOAD"] = GLDISPATCH
        pos_file = Path(tmp) / "positions.json"
        args = [sys.executable, "-c", _CHILD, str(path), str(warm), str(timed), str(dt),
                str(Path(tmp) / "out")] + ([str(pos_file), str(int(sample_every))]
                                           if positions else [])
        try:
            r = subprocess.run(args, capture_output=True, text=True, timeout=timeout, env=env)
        except subprocess.TimeoutExpired:
            return {"failed": f"SPlisHSPlasH did not finish in {timeout:.0f} s"}
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
        if r.returncode != 0 or not lines:
            return {"failed": f"SPlisHSPlasH exited with {r.returncode}: "
                              f"{(r.stderr or r.stdout).strip()[-300:]}"}
        out = json.loads(lines[-1])
        pos = json.loads(pos_file.read_text()) if positions else None
    sps = out["steps"] / out["seconds"] if out["seconds"] > 0 else float("nan")
    res = {"steps_per_s": sps, "dt_s": dt, "threads": threads, "particles": out["particles"],
           "nan_particles": out["nan_particles"], "mesh": mesh_name,
           "simulated_s": (warm + timed) * dt}
    if pos is not None:
        res["initial"] = np.asarray(pos["initial"], float).reshape(-1, 3)
        res["final"] = np.asarray(pos["final"], float).reshape(-1, 3)
        res["samples"] = [np.asarray(x, float).reshape(-1, 3) for x in pos["samples"]]
    if out["nan_particles"]:
        res["blew_up"] = f"{out['nan_particles']} particles are NaN at the end"
    return res
