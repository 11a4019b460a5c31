"""`dropsim render RUN_DIR`: PNG frames and an MP4 of a finished run."""

from __future__ import annotations

from pathlib import Path

import typer

from .common import console, finite, parse_size, user_errors


def run_render(run_dir, out=None, size=(640, 480), fps=None, azimuth=35.0, elevation=15.0,
               video=True, overwrite=False, layer="full"):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from ..render.video import render_run

    cols = [TextColumn("render"), BarColumn(), TextColumn("{task.completed}/{task.total} frames"),
            TimeRemainingColumn()]
    state = {}                  # the bar appears with the first frame, never before an error

    def tick(f, n):
        if "bar" not in state:
            state["bar"] = Progress(*cols, console=console)
            state["bar"].start()
            state["task"] = state["bar"].add_task("render", total=n)
        state["bar"].update(state["task"], completed=f, total=n)

    try:
        return render_run(run_dir, out, size=size, fps=fps, azimuth=azimuth, elevation=elevation,
                          video=video, progress=tick, overwrite=overwrite, layer=layer)
    finally:
        if "bar" in state:
            state["bar"].stop()


def main(run_dir: Path = typer.Argument(..., help="A folder written by dropsim simulate."),
         out: Path = typer.Option(None, "-o", "--out", help="Output folder (default "
                                                            "RUN_DIR/render)."),
         size: str = typer.Option("640x480", "--size", help="Image size WIDTHxHEIGHT."),
         fps: float = typer.Option(None, "--fps", help="Video frame rate (default: the run's)."),
         azimuth: float = typer.Option(35.0, "--azimuth", help="Camera azimuth, degrees."),
         elevation: float = typer.Option(15.0, "--elevation", help="Camera elevation, degrees."),
         no_video: bool = typer.Option(False, "--no-video", help="PNG frames only."),
         overwrite: bool = typer.Option(False, "--overwrite", help="Replace an earlier render "
                                        "in a -o folder (files dropsim did not write are "
                                        "kept; RUN_DIR/render is always re-rendered)."),
         layer: str = typer.Option("full", "--layer", help="full (the picture) or drops (RGBA "
                                   "frames of the water alone, alpha from its coverage, to "
                                   "composite over your own render; no video).")):
    """Render a finished run: PNG frames and an MP4 (needs EGL: libegl1, libgl1-mesa-dri)."""
    from ..render.gl import RenderError

    w, h = parse_size(size)
    finite(fps, "--fps", 0, 240, lo_open=True)
    finite(azimuth, "--azimuth", -360, 360)
    finite(elevation, "--elevation", -89, 89)
    if layer not in ("full", "drops"):
        raise typer.BadParameter(f"{layer!r}: give full or drops", param_hint="--layer")
    with user_errors():
        try:
            paths, video = run_render(run_dir, out, (w, h), fps, azimuth, elevation,
                                      not no_video, overwrite, layer)
        except RenderError as exc:
            raise ValueError(str(exc)) from None
    console.print(f"wrote {len(paths)} frames to {paths[0].parent if paths else out}"
                  + (f" and {video}" if video else ""))
