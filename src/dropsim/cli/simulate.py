"""`dropsim simulate SCENE.toml` / `--builtin NAME`, and `dropsim scenes`."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from .common import console, print_summary, run_with_bar, user_errors


def main(
    scene: Path = typer.Argument(None, help="Scene file (TOML)."),
    builtin: str = typer.Option(None, "--builtin", "-b", help="Run a built-in scene instead "
                                                              "(see `dropsim scenes`)."),
    out: Path = typer.Option(None, "-o", "--out", help="Output folder (default: the scene's "
                                                       "outputs.dir, else out/NAME)."),
    frames: int = typer.Option(None, "--frames", help="Override the number of frames."),
    device: str = typer.Option(None, "--device", help="Engine: a Warp device (cpu, cuda:0) or wgpu (WGSL on the WebGPU adapter wgpu picks)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the files in a "
                                                              "non-empty output folder."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted run from its "
                                                        "last whole frame."),
    preview: bool = typer.Option(False, "--preview", help="Render each frame while simulating "
                                                          "(OUT/preview/frame.####.png, video.mp4)."),
    usd: bool = typer.Option(False, "--usd", help="Also write the run as a USD stage (air.usdc; "
                                                  "as [outputs] usd = true)."),
    ply: bool = typer.Option(False, "--ply", help="Also write air droplets as PLY (as [outputs] "
                                                  "ply = true)."),
):
    """Run a scene: per-frame maps, air droplets, manifest.json; prints its summary (mass
    budget, droplet counts, steps/s)."""
    from ..base.files import write_json
    from ..io import layout
    from ..io.run import RunInterrupted, run_summary
    from ..io.scenefile import load_scene
    from ..io.builtins import builtin_scene

    if (scene is None) == (builtin is None):
        raise typer.BadParameter("give a scene file or --builtin NAME (not both)")
    if frames is not None and not 1 <= frames <= 10 ** 7:
        raise typer.BadParameter(f"{frames}: must be in [1, 10000000]", param_hint="--frames")
    if overwrite and resume:
        raise typer.BadParameter("give --overwrite (start over) or --resume (continue), not both")
    with user_errors():
        specs = builtin_scene(builtin) if builtin else [load_scene(scene)]
        for spec in specs:
            spec.write_usd = spec.write_usd or usd
            spec.write_ply = spec.write_ply or ply
            base = out if out is not None else Path(spec.out_dir or f"out/{spec.name}")
            target = base / spec.name if len(specs) > 1 else base
            try:
                sc, manifest = run_with_bar(spec, target, overwrite, resume, frames, device,
                                            preview)
            except RunInterrupted as exc:
                console.print(f"[yellow]interrupted:[/] {escape(str(exc))}")
                raise typer.Exit(130) from None
            s = run_summary(spec, sc, manifest)
            if manifest.get("adapter"):
                console.print(f"WebGPU adapter: {escape(manifest['adapter'])}")
            if manifest.get("unchanged"):
                console.print(f"{target}: the run already has {manifest.get('frames', 0)} frames "
                              f"(asked for {frames or spec.frames}); nothing to resume, nothing "
                              "changed")
                print_summary(s)
                continue
            write_json(target / layout.SUMMARY, s)
            print_summary(s)
            console.print(f"  wrote {target}/ (manifest.json, summary.json, frames.jsonl, "
                          f"{manifest.get('frames', 0)} frames of maps)")


def scenes():
    """List the built-in scenes."""
    from ..io.builtins import describe_builtins

    for name, desc in describe_builtins():
        print(f"{name:>14}  {desc}")


__all__ = ["main", "scenes"]



def scene_reference(out: Path = typer.Option(None, "-o", "--out", help="Write the Markdown "
                                                                        "here (default: print "
                                                                        "it).")):
    """Print (or write) the reference of every scene-file key: type, unit, default, range."""
    from ..base.files import atomic_path
    from ..io.reference import scene_reference as make

    text = make()
    if out is None:
        typer.echo(text, nl=False)
        return
    if out.is_dir():
        raise typer.BadParameter(f"{out}: is a folder; give a file name such as "
                                 "docs/scene-reference.md", param_hint="-o")
    with user_errors():
        with atomic_path(out) as tmp:
            Path(tmp).write_text(text)
    console.print(f"wrote {out}")
