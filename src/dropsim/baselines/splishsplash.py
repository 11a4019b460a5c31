"""The 3D SPH peer: SPlisHSPlasH (``pip install pysplishsplash==2.19.0``), run headless in a
child process, with the settings and traps of ../shared/bench/SPH-PEER.md:

- cubes of 8 x 8 x 8 particles (radius 0.01 m) falling on a static icosphere of radius 0.5 m
  (20,480 triangles, volume-map boundary, map resolution 40^3);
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


def available() -> str | None:
    """None when the peer can run, else why not."""
    if importlib.util.find_spec("pysplishsplash") is None:
        return "pysplishsplash is not installed (pip install pysplishsplash==2.19.0)"
    return None


def scene(folder: Path, particles: int, variant: str, dt: float = 5e-4) -> Path:
    """Write the scene (JSON and the sphere's OBJ) into ``folder``; returns the JSON path."""
    import numpy as np
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.5)
    sphere.export(folder / "sphere.obj")
    r = 0.01
    side = 8.5 * 2 * r            # SPlisHSPlasH fills floor(side / 2r) = 8 particles a side
    cubes = max(1, round(particles / 512))
    k = int(np.ceil(np.sqrt(cubes)))
    blocks = []
    for c in range(cubes):
        x, z = (c % k - (k - 1) / 2) * (side + 0.04), (c // k - (k - 1) / 2) * (side + 0.04)
        y = np.sqrt(max(0.25 - x * x - z * z, 0.0)) + 0.05
        blocks.append({"denseMode": 0, "start": [x - side / 2, y, z - side / 2],
                       "end": [x + side / 2, y + side, z + side / 2]})
    material = {"id": "Fluid", "density0": 1000.0, "viscosityMethod": 0,
                "surfaceTensionMethod": 0}
    if variant == "improved":
        material.update({"viscosityMethod": 1, "Standard viscosity": {"viscosity": 0.01},
                         "surfaceTensionMethod": 2,
                         "Akinci et al. 2013": {"surfaceTension": 0.2,
                                                "surfaceTensionBoundary": 0.05}})
    data = {
        "Configuration": {"particleRadius": r, "simulationMethod": 0,
                          "WCSPH": {"stiffness": 50000, "exponent": 7},
                          "timeStepSize": dt, "cflMethod": 0, "boundaryHandlingMethod": 2,
                          "gravitation": [0.0, -9.81, 0.0],
                          "numberOfStepsPerRenderUpdate": 1},
        "Materials": [material],
        "RigidBodies": [{"geometryFile": "sphere.obj", "translation": [0, 0, 0],
                         "rotationAxis": [1, 0, 0], "rotationAngle": 0, "scale": [1, 1, 1],
                         "isDynamic": False, "isWall": False, "mapInvert": False,
                         "mapThickness": 0.0, "mapResolution": [40, 40, 40]}],
        "FluidBlocks": blocks,
    }
    p = folder / f"scene-{variant}-{particles}.json"
    p.write_text(json.dumps(data, indent=1))
    return p


_CHILD = r"""
import json, sys, time, math
import pysplishsplash as sph
scene, warm, timed, dt = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
stamps = []
base = sph.Exec.SimulatorBase()
base.init(sceneFile=scene, useGui=False, useCache=True, initialPause=False,
          outputDir=sys.argv[5], stopAt=(warm + timed) * dt + 0.5 * dt)
def cb():
    stamps.append(time.perf_counter())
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
base.cleanup()
t = stamps[warm:]
print(json.dumps({"steps": len(t) - 1, "seconds": t[-1] - t[0] if len(t) > 1 else float("nan"),
                  "particles": n, "nan_particles": bad}))
"""


def run_peer(particles: int, variant: str, warm: int = 20, timed: int = 100, dt: float = 5e-4,
             threads: int = 2, timeout: float = 900.0) -> dict:
    """Run the peer in a child process; returns steps_per_s, particles, nan_particles (or
    ``skipped`` / ``failed`` with the reason)."""
    why = available()
    if why:
        return {"skipped": why}
    with tempfile.TemporaryDirectory() as tmp:
        path = scene(Path(tmp), particles, variant, dt)
        env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY="passive")
        if os.path.exists(GLDISPATCH):
            env["LD_PRELOAD"] = GLDISPATCH
        try:
            r = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(warm), str(timed),
                                str(dt), str(Path(tmp) / "out")], capture_output=True,
                               text=True, timeout=timeout, env=env)
        except subprocess.TimeoutExpired:
            return {"failed": f"SPlisHSPlasH did not finish in {timeout:.0f} s"}
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
        if r.returncode != 0 or not lines:
            return {"failed": f"SPlisHSPlasH exited with {r.returncode}: "
                              f"{(r.stderr or r.stdout).strip()[-300:]}"}
        out = json.loads(lines[-1])
    sps = out["steps"] / out["seconds"] if out["seconds"] > 0 else float("nan")
    res = {"steps_per_s": sps, "dt_s": dt, "threads": threads, "particles": out["particles"],
           "nan_particles": out["nan_particles"]}
    if out["nan_particles"]:
        res["blew_up"] = f"{out['nan_particles']} particles are NaN at the end"
    return res
