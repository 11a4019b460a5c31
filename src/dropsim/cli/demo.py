"""`dropsim demo`: the quick start's main job.

Three shots, each simulated with its maps and rendered headless (``--scene all``, the default):

- **pane**: rain blown onto a window pane (glass) in front of the Stanford bunny; the camera
  is close to the glass, so the drops are large on screen, refract (each shows the scene
  behind it upside down), slide and leave wet streaks;
- **bunny**: rain with a breeze on the bunny itself (its discontinuous xatlas atlas), close
  enough that drops and trails are legible;
- **windshield**: driving at 25 m/s through rain, seen from the driver's seat: the drops land,
  run up the glass in the air's boundary layer and are blown off its top, and two wipers
  sweep them aside; the road moves under the car.

Writes ``out/demo.mp4`` (the pane, the bunny, the windshield), ``out/demo_sheet.png`` (six
frames), ``out/demo_still.png`` (the pane's last frame), ``out/demo_bunny.png``,
``out/demo_windshield.png``, the runs with all their maps in ``out/demo-pane/``,
``out/demo/`` (the bunny) and ``out/demo-windshield/``, and the bake's textures and contact
sheet in ``out/bake/``.

``--scene face``: the paper's face experiments on MediaPipe's canonical face: tears from the
inner corners of the eyes running down the cheeks (figure 17) and sweat beading on the forehead
and running in 5 m/s of air (figure 19): ``out/demo_tears.png``, ``out/demo_sweat.png``,
``out/demo.mp4`` of both, the runs in ``out/demo-tears/`` and ``out/demo-sweat/``.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from .common import console, user_errors

def main(out: Path = typer.Option(Path("out"), "-o", "--out", help="Output folder."),
         seconds: float = typer.Option(5.0, "--seconds", help="Length of each shot (s)."),
         fps: float = typer.Option(30.0, "--fps", help="Frames per second."),
         size: str = typer.Option("960x540", "--size", help="Video size WIDTHxHEIGHT."),
         resolution: int = typer.Option(512, "-r", "--resolution", help="Map resolution."),
         scene: str = typer.Option("all", "--scene", help="pane, bunny, windshield or all (the "
                                                          "pane, the bunny, the windshield); "
                                                          "face: tears and sweat on a face "
                                                          "(the paper's figures 17-19).")):
    """Rain on a window pane, on the bunny and on a windshield at 90 km/h: maps, a video, a
    contact sheet and the bake's textures in out/."""
    import numpy as np

    from ..base.files import read_png, write_png
    from ..render.gl import RenderError
    from ..render.video import contact_sheet_of, render_run, run_bodies
    from ..io.run import read_manifest
    from ..io.builtins import demo_scene, face_scenes, pane_scene, windshield_scene
    from ..io.export import bake_to_folder
    from ..render.cameras import (bunny_camera, face_camera, pane_camera, road_stage,
                                  windshield_camera)
    from ..io.run import run_summary
    from .common import parse_size, print_summary, run_with_bar

    if not (0 < seconds <= 600) or not (1 <= fps <= 120):
        raise typer.BadParameter("--seconds must be in (0, 600] and --fps in [1, 120]")
    if scene not in ("pane", "bunny", "windshield", "face", "all"):
        raise typer.BadParameter(f"{scene!r}: give pane, bunny, windshield, face or all",
                                 param_hint="--scene")
    w, h = parse_size(size)
    shots = ([s for s in ("pane", "bunny", "windshield") if scene in (s, "all")]
             if scene != "face" else ["tears", "sweat"])
    make = {"pane": pane_scene, "bunny": demo_scene, "windshield": windshield_scene,
            "tears": lambda *a: face_scenes(*a)[0], "sweat": lambda *a: face_scenes(*a)[1]}
    folders = {"pane": "demo-pane", "bunny": "demo", "windshield": "demo-windshield",
               "tears": "demo-tears", "sweat": "demo-sweat"}
    with user_errors():
        bake_to_folder("builtin:face" if scene == "face" else "builtin:bunny", resolution,
                       out / "bake", say=console.print)
        frames = {}
        for shot in shots:
            spec = make[shot](seconds, fps, resolution)
            folder = out / folders[shot]
            sc, manifest = run_with_bar(spec, folder, True, False, None, None)
            print_summary(run_summary(spec, sc, manifest))
            stage = None
            if shot == "pane":
                cam = pane_camera(w, h)
            elif shot == "windshield":
                cam, stage = windshield_camera(w, h), road_stage()
            elif shot in ("tears", "sweat"):
                cam = face_camera(shot)
            else:
                cam = bunny_camera(run_bodies(read_manifest(folder)))
            try:
                paths, _ = render_run(folder, folder / "render", (w, h), fps, camera=cam,
                                      video=False, stage=stage)
            except RenderError as exc:
                console.print(f"[yellow]no video:[/] {escape(str(exc))}")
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
        for s in ("bunny", "windshield", "tears", "sweat"):
            if s in frames:
                write_png(out / f"demo_{s}.png", read_png(frames[s][-1], flip=False)[0],
                          bits=8, flip=False)
    console.print(f"wrote [bold]{out / 'demo.mp4'}[/], {out / 'demo_sheet.png'}, "
                  f"{out / 'demo_still.png'}, maps in "
                  f"{', '.join(str(out / folders[s]) for s in shots)}/,"
                  f" bake in {out / 'bake'}/")
