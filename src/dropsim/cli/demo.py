"""`dropsim demo`: the quick start's main job.

Rain with some wind on the Stanford bunny (its discontinuous xatlas atlas): simulate 10 s at
30 fps with maps, render it, and write ``out/demo/`` (maps, manifest), ``out/demo.mp4``, a
contact sheet ``out/demo_sheet.png``, a still ``out/demo_still.png`` and the bake's textures
and contact sheet in ``out/bake/``.
"""

from __future__ import annotations

from pathlib import Path

import typer

from .common import console, user_errors


def demo_scene(seconds: float, fps: float, resolution: int):
    from ..io.scenefile import parse_scene

    substeps = 17
    frames = max(int(round(seconds * fps)), 1)
    return parse_scene({
        "name": "demo",
        "description": "moderate rain and a breeze on the Stanford bunny",
        "simulation": {"fps": fps, "substeps": substeps, "frames": frames,
                       "seed": 7, "capacity": 40000,
                       "surface": {"trail_subdivision": 1, "coalesce_every": 2}},
        "environment": {"wind": [1.5, 0.0, 0.4], "gust": [1.0, 0.0, 0.0], "gust_period": 3.0,
                        "kill_plane": -0.3},
        "bodies": [{"name": "bunny", "mesh": "builtin:bunny", "resolution": resolution,
                    "material": {"mu_kinetic": 0.02, "pinning": 0.3, "beta": 30.0,
                                 "adhesion": 1.5}}],
        "emitters": [{"type": "rain", "intensity": 20.0, "height": 0.35, "size": [0.28, 0.22],
                      "center": [-0.03, 0.0]}],
    }, name="demo", source="dropsim demo")


def main(out: Path = typer.Option(Path("out"), "-o", "--out", help="Output folder."),
         seconds: float = typer.Option(10.0, "--seconds", help="Length of the animation."),
         fps: float = typer.Option(30.0, "--fps", help="Frames per second."),
         size: str = typer.Option("640x480", "--size", help="Video size WIDTHxHEIGHT."),
         resolution: int = typer.Option(512, "-r", "--resolution", help="Map resolution.")):
    """Rain on the bunny: maps, a video, a contact sheet and the bake's textures in out/."""
    import numpy as np

    from ..io.files import write_png
    from ..render.gl import RenderError
    from ..render.video import contact_sheet_of
    from .bake import run_bake
    from .render import parse_size, run_render
    from .simulate import run_with_bar, print_summary, summary_of

    if not (0 < seconds <= 600) or not (1 <= fps <= 120):
        raise typer.BadParameter("--seconds must be in (0, 600] and --fps in [1, 120]")
    w, h = parse_size(size)
    with user_errors():
        run_bake("builtin:bunny", resolution, out / "bake")
        spec = demo_scene(seconds, fps, resolution)
        sc, manifest = run_with_bar(spec, out / "demo", True, False, None, None)
        print_summary(summary_of(spec, sc, manifest))
        try:
            paths, video = run_render(out / "demo", out / "demo" / "render", (w, h), fps)
        except RenderError as exc:
            console.print(f"[yellow]no video:[/] {exc}")
            console.print(f"the maps are in {out / 'demo'}/")
            return
        from ..io.files import read_png

        pick = np.linspace(0, len(paths) - 1, 6).round().astype(int)
        imgs = [read_png(paths[k], flip=False)[0] for k in pick]
        write_png(out / "demo_sheet.png", contact_sheet_of(imgs), bits=8, flip=False)
        write_png(out / "demo_still.png", imgs[-1], bits=8, flip=False)
        (out / "demo.mp4").unlink(missing_ok=True)
        video.replace(out / "demo.mp4")
    console.print(f"wrote [bold]{out / 'demo.mp4'}[/], {out / 'demo_sheet.png'}, "
                  f"{out / 'demo_still.png'}, maps in {out / 'demo'}/, bake in {out / 'bake'}/")
