"""`dropsim demo`: the quick start's main job.

Two shots, each simulated with its maps and rendered headless (``--scene all``, the default):

- **pane**: rain blown onto a window pane (glass) in front of the Stanford bunny; the camera
  is close to the glass, so the drops are large on screen, refract (each shows the scene
  behind it upside down), slide and leave wet streaks;
- **bunny**: rain with a breeze on the bunny itself (its discontinuous xatlas atlas), close
  enough that drops and trails are legible.

Writes ``out/demo.mp4`` (the pane, then the bunny), ``out/demo_sheet.png`` (six frames),
``out/demo_still.png`` (the pane's last frame), ``out/demo_bunny.png``, the runs with all
their maps in ``out/demo-pane/`` and ``out/demo/`` (the bunny), and the bake's textures and
contact sheet in ``out/bake/``.
"""

from __future__ import annotations

import math
from pathlib import Path

import typer

from .common import console, user_errors

#: the pane: 0.3 m of glass standing upright, tilted 12 degrees back, its centre 0.17 m up
PANE_TILT, PANE_SIZE, PANE_CENTRE = 78.0, 0.3, (0.0, 0.17, 0.0)


def demo_scene(seconds: float, fps: float, resolution: int):
    """The bunny shot: moderate rain and a breeze."""
    from ..io.scenefile import parse_scene

    substeps = 17
    frames = max(int(round(seconds * fps)), 1)
    return parse_scene({
        "name": "demo",
        "description": "a downpour with a breeze on the Stanford bunny",
        "simulation": {"fps": fps, "substeps": substeps, "frames": frames,
                       "seed": 7, "capacity": 40000,
                       "surface": {"trail_subdivision": 1, "coalesce_every": 2}},
        "environment": {"wind": [1.5, 0.0, 0.4], "gust": [1.0, 0.0, 0.0], "gust_period": 3.0,
                        "kill_plane": -0.3},
        "bodies": [{"name": "bunny", "mesh": "builtin:bunny", "resolution": resolution,
                    "material": {"mu_kinetic": 0.03, "pinning": 1.2, "beta": 40.0,
                                 "adhesion": 1.5}}],
        "emitters": [{"type": "rain", "intensity": 120.0, "height": 0.35, "size": [0.28, 0.22],
                      "center": [-0.03, 0.0], "d_min": 1.0e-3, "d_max": 5e-3,
                      "aim": "upwind"}],
    }, name="demo", source="dropsim demo")


def pane_scene(seconds: float, fps: float, resolution: int):
    """The pane shot: heavy, large-drop rain blown onto a glass pane, the bunny behind it."""
    from ..io.scenefile import parse_scene

    frames = max(int(round(seconds * fps)), 1)
    return parse_scene({
        "name": "demo-pane",
        "description": "rain blown onto a window pane, the bunny behind the glass",
        "simulation": {"fps": fps, "substeps": 17, "frames": frames, "seed": 11,
                       "capacity": 40000,
                       "surface": {"trail_subdivision": 1, "coalesce_every": 2}},
        "environment": {"wind": [0.3, 0.0, -4.0], "gust": [0.0, 0.0, -1.5], "gust_period": 2.5},
        "bodies": [
            {"name": "pane", "mesh": "builtin:plane", "scale": PANE_SIZE,
             "resolution": resolution, "rotate": [PANE_TILT, 0, 0],
             "translate": list(PANE_CENTRE), "look": "glass",
             "material": {"contact_angle": 75.0, "advancing_angle": 85.0,
                          "receding_angle": 55.0, "mu_kinetic": 0.02, "pinning": 0.6,
                          "beta": 30.0}},
            {"name": "bunny", "mesh": "builtin:bunny", "resolution": max(resolution // 2, 64),
             "translate": [0.0, PANE_CENTRE[1] - 0.5 * PANE_SIZE * math.sin(math.radians(
                 PANE_TILT)) + 1e-4, -0.32], "rotate": [0, 25, 0],
             "color": [0.78, 0.62, 0.45]}],
        "emitters": [{"type": "rain", "intensity": 250.0, "height": 0.7, "size": [0.34, 0.12],
                      "center": [0.0, 0.0], "d_min": 1.3e-3, "d_max": 4.5e-3,
                      "aim": "upwind"}],
    }, name="demo-pane", source="dropsim demo")


def pane_camera(width: int, height: int):
    """Close in front of the glass, looking through it at the bunny."""
    from ..render.gl import Camera

    cx, cy, cz = PANE_CENTRE
    return Camera(eye=(cx + 0.01, cy + 0.01, cz + 0.15), target=(cx, cy - 0.02, cz - 0.3),
                  fov=36.0, near=0.005, far=5.0)


def median_drop_pixels(scene, camera, width, height, body=0):
    """Median width in pixels of the landed drops (trail beads left out) on a body, from
    their world positions and contact radii through the camera; None without drops."""
    import numpy as np

    from ..physics.pool import SURFACE, TRAIL
    from ..physics.shape import droplet_contact_radius

    d = scene.droplets()
    on = (d["phase"] == SURFACE) & (d["body"] == body) & ((d["flags"] & TRAIL) == 0)
    if not on.any():
        return None
    b = scene.bodies[body]
    m = b.material
    a = droplet_contact_radius(d["mass"][on], scene.water.density,
                               np.radians(m.contact_angle), scene.params.radius_law,
                               scene.params.paper_radius_per_mass)
    right = np.asarray(camera.view()[0, :3])
    p = d["world"][on]
    px = camera.project(np.concatenate([p - right * a[:, None], p + right * a[:, None]]),
                        width, height)
    n = len(p)
    return float(np.median(np.linalg.norm(px[n:] - px[:n], axis=1)))


def bunny_camera(bodies):
    from ..render.video import frame_camera

    return frame_camera(bodies, azimuth=35.0, elevation=28.0, margin=0.56)


def main(out: Path = typer.Option(Path("out"), "-o", "--out", help="Output folder."),
         seconds: float = typer.Option(5.0, "--seconds", help="Length of each shot (s)."),
         fps: float = typer.Option(30.0, "--fps", help="Frames per second."),
         size: str = typer.Option("960x540", "--size", help="Video size WIDTHxHEIGHT."),
         resolution: int = typer.Option(512, "-r", "--resolution", help="Map resolution."),
         scene: str = typer.Option("all", "--scene", help="pane, bunny or all (the pane, then "
                                                          "the bunny).")):
    """Rain on a window pane and on the bunny: maps, a video, a contact sheet and the bake's
    textures in out/."""
    import numpy as np

    from ..base.files import read_png, write_png
    from ..render.gl import RenderError
    from ..render.video import contact_sheet_of, render_run, run_bodies
    from ..io.run import read_manifest
    from .bake import run_bake
    from .render import parse_size
    from ..io.run import run_summary
    from .simulate import run_with_bar, print_summary

    if not (0 < seconds <= 600) or not (1 <= fps <= 120):
        raise typer.BadParameter("--seconds must be in (0, 600] and --fps in [1, 120]")
    if scene not in ("pane", "bunny", "all"):
        raise typer.BadParameter(f"{scene!r}: give pane, bunny or all", param_hint="--scene")
    w, h = parse_size(size)
    shots = [s for s in ("pane", "bunny") if scene in (s, "all")]
    with user_errors():
        run_bake("builtin:bunny", resolution, out / "bake")
        frames = {}
        for shot in shots:
            spec = (pane_scene if shot == "pane" else demo_scene)(seconds, fps, resolution)
            folder = out / ("demo-pane" if shot == "pane" else "demo")
            sc, manifest = run_with_bar(spec, folder, True, False, None, None)
            print_summary(run_summary(spec, sc, manifest))
            cam = pane_camera(w, h) if shot == "pane" else \
                bunny_camera(run_bodies(read_manifest(folder)))
            try:
                paths, _ = render_run(folder, folder / "render", (w, h), fps, camera=cam,
                                      video=False)
            except RenderError as exc:
                console.print(f"[yellow]no video:[/] {exc}")
                console.print(f"the maps are in {folder}/")
                return
            frames[shot] = paths
        from ..render.video import write_video

        allp = [p for s in shots for p in frames[s]]
        write_video(out / "demo.mp4", (read_png(p, flip=False)[0] for p in allp), fps)
        pick = []
        for s in shots:
            k = np.linspace(0, len(frames[s]) - 1, 6 // len(shots) + 1)[1:].round().astype(int)
            pick += [frames[s][i] for i in k]
        imgs = [read_png(p, flip=False)[0] for p in pick[:6]]
        write_png(out / "demo_sheet.png", contact_sheet_of(imgs), bits=8, flip=False)
        write_png(out / "demo_still.png", read_png(frames[shots[0]][-1], flip=False)[0], bits=8,
                  flip=False)
        if "bunny" in frames:
            write_png(out / "demo_bunny.png", read_png(frames["bunny"][-1], flip=False)[0],
                      bits=8, flip=False)
    console.print(f"wrote [bold]{out / 'demo.mp4'}[/], {out / 'demo_sheet.png'}, "
                  f"{out / 'demo_still.png'}, maps in "
                  f"{', '.join(str(out / ('demo-pane' if s == 'pane' else 'demo')) for s in shots)}/,"
                  f" bake in {out / 'bake'}/")
