"""`dropsim simulate SCENE.toml` / `--builtin NAME`, and `dropsim scenes`."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from .common import console, user_errors


def progress_info(c) -> str:
    """The progress line's counts, with the trails the pool had no room for."""
    text = f"{c['surface']} on surface, {c['air']} in air"
    if c.get("trails_dropped_pool_full"):
        text += f", [yellow]{c['trails_dropped_pool_full']} trails dropped (pool full)[/]"
    return text


def print_summary(s):
    mb, c = s["mass_budget"], s["counts"]
    console.print(f"[bold]{s['scene']}[/]: {s['steps']} steps ({s['simulated_s']:.3g} s simulated) "
                  f"in {s['wall_s']:.1f} s, {s['steps_per_s']:.0f} steps/s")
    console.print(f"  droplets: {c['surface']} on surfaces ({c['trails']} trails), {c['air']} in "
                  f"the air; {c['attached_total']} landed, {c['detached_total']} left a surface, "
                  f"{c['merged_total']} merges, {c['lost_total']} lost to the ground")
    console.print(f"  mass (kg): surface {mb['surface']:.4g}, trails {mb['trails']:.4g}, air "
                  f"{mb['air']:.4g}, ground {mb['lost']:.4g}, evaporated {mb['evaporated']:.4g}, "
                  f"film {mb.get('film', 0.0):.4g}; total {mb['total']:.6g} of "
                  f"{mb['added']:.6g} added (error {s['mass_error_rel']:.1e})")
    dropped = c.get("trails_dropped_pool_full", 0)
    if dropped:
        console.print(f"  [yellow]warning:[/] {dropped} trail droplets were not made: the pool "
                      f"was full ({c['surface'] + c['air']} droplets alive); raise [simulation] "
                      "capacity to keep every trail")


def main(
    scene: Path = typer.Argument(None, help="Scene file (TOML)."),
    builtin: str = typer.Option(None, "--builtin", "-b", help="Run a built-in scene instead "
                                                              "(see `dropsim scenes`)."),
    out: Path = typer.Option(None, "-o", "--out", help="Output folder (default: the scene's "
                                                       "outputs.dir, else out/NAME)."),
    frames: int = typer.Option(None, "--frames", help="Override the number of frames."),
    device: str = typer.Option(None, "--device", help="Warp device (cpu, cuda:0)."),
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
    from ..io.run import RunInterrupted, run_summary
    from ..io.scenefile import builtin_scene, load_scene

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
            if manifest.get("unchanged"):
                console.print(f"{target}: the run already has {manifest.get('frames', 0)} frames "
                              f"(asked for {frames or spec.frames}); nothing to resume, nothing "
                              "changed")
                print_summary(s)
                continue
            write_json(target / "summary.json", s)
            print_summary(s)
            console.print(f"  wrote {target}/ (manifest.json, summary.json, frames.jsonl, "
                          f"{manifest.get('frames', 0)} frames of maps)")


def run_with_bar(spec, target, overwrite, resume, frames, device, preview=False):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from ..io.run import run_to_folder

    previewer = None
    if preview:
        from ..render.gl import RenderError, Renderer
        from ..render.video import Previewer

        try:
            Renderer(16, 16)          # fail early, with the install hint, before simulating
        except RenderError as exc:
            raise ValueError(str(exc)) from None
        previewer = Previewer(target)

    n = frames or spec.frames
    cols = [TextColumn(spec.name), BarColumn(), TextColumn("{task.completed}/{task.total} frames"),
            TextColumn("{task.fields[info]}"), TimeRemainingColumn()]
    with Progress(*cols, console=console) as bar:
        task = bar.add_task("sim", total=n, info="")

        def tick(f, total, c):
            if previewer is not None:
                previewer(f)
            bar.update(task, completed=f, info=progress_info(c))

        try:
            return run_to_folder(spec, target, overwrite=overwrite, resume=resume, frames=frames,
                                 device=device, progress=tick)
        finally:
            if previewer is not None:
                previewer.close()


def scenes():
    """List the built-in scenes."""
    from ..io.scenefile import describe_builtins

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
