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

from pathlib import Path

import typer
from rich.markup import escape

from .common import console, user_errors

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
    from ..io.builtins import demo_scene, pane_scene
    from ..io.export import bake_to_folder
    from ..render.cameras import bunny_camera, pane_camera
    from ..io.run import run_summary
    from .common import parse_size, print_summary, run_with_bar

    if not (0 < seconds <= 600) or not (1 <= fps <= 120):
        raise typer.BadParameter("--seconds must be in (0, 600] and --fps in [1, 120]")
    if scene not in ("pane", "bunny", "all"):
        raise typer.BadParameter(f"{scene!r}: give pane, bunny or all", param_hint="--scene")
    w, h = parse_size(size)
    shots = [s for s in ("pane", "bunny") if scene in (s, "all")]
    with user_errors():
        bake_to_folder("builtin:bunny", resolution, out / "bake", say=console.print)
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
        if "bunny" in frames:
            write_png(out / "demo_bunny.png", read_png(frames["bunny"][-1], flip=False)[0],
                      bits=8, flip=False)
    console.print(f"wrote [bold]{out / 'demo.mp4'}[/], {out / 'demo_sheet.png'}, "
                  f"{out / 'demo_still.png'}, maps in "
                  f"{', '.join(str(out / ('demo-pane' if s == 'pane' else 'demo')) for s in shots)}/,"
                  f" bake in {out / 'bake'}/")
