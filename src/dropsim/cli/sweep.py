"""`dropsim sweep SCENE.toml --set KEY=V1;V2 ... -o DIR`: variations of a scene in parallel."""

from __future__ import annotations

import contextlib
import importlib.util
import signal
from pathlib import Path

import typer

from rich.markup import escape

from .common import console, user_errors


@contextlib.contextmanager
def _sigterm_as_ctrl_c():
    """SIGTERM stops a sweep as Ctrl-C does (the finished variants are recorded)."""
    def stop(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def main(scene: Path = typer.Argument(..., help="A scene file (TOML), or a sweep file "
                                                "(scene = ..., [set], [[variants]])."),
         sets: list[str] = typer.Option(None, "--set", help="KEY=V1;V2;... : a scene-file key "
                                        "(environment.wind, emitters.0.intensity, "
                                        "bodies.0.material.mu_kinetic) and TOML values; "
                                        "repeat for more keys or values."),
         zip_: bool = typer.Option(False, "--zip", help="Pair the keys' values (the i-th of "
                                   "each together) instead of every combination."),
         out: Path = typer.Option(..., "-o", "--out", help="Folder of the sweep: one run "
                                  "folder a variant, sweep.json, sheet.png."),
         scheduler: str = typer.Option(None, "--scheduler", help="Address of a running Dask "
                                       "scheduler (tcp://host:8786); default: a LocalCluster "
                                       "on this machine."),
         workers: int = typer.Option(None, "--workers", help="LocalCluster worker processes "
                                     "(default: one per core)."),
         memory_limit: str = typer.Option("auto", "--memory-limit", help="Memory a local "
                                          "worker may use (e.g. 4GB; auto: an equal share)."),
         frames: int = typer.Option(None, "--frames", help="Override every variant's frames."),
         device: str = typer.Option(None, "--device", help="Engine: a Warp device (cpu, cuda:0) or wgpu (WGSL on the WebGPU adapter wgpu picks)."),
         overwrite: bool = typer.Option(False, "--overwrite", help="Run every variant again "
                                        "from the start (removes their run folders)."),
         print_commands: bool = typer.Option(False, "--print-commands", help="Write each "
                                             "variant's scene file and print one `dropsim "
                                             "simulate` line a variant instead of running."),
         no_sheet: bool = typer.Option(False, "--no-sheet", help="Do not render the contact "
                                       "sheet.")):
    """Run variants of a scene (a Cartesian product, or pairs with --zip) through Dask; rerun
    the same command to finish an interrupted sweep."""
    import dropsim.sweep as S

    if workers is not None and not 1 <= workers <= 256:
        raise typer.BadParameter(f"{workers}: must be in [1, 256]", param_hint="--workers")
    if frames is not None and not 1 <= frames <= 10 ** 7:
        raise typer.BadParameter(f"{frames}: must be in [1, 10000000]", param_hint="--frames")
    if scheduler is not None and workers is not None:
        raise typer.BadParameter("--workers sizes a local cluster; a --scheduler has its own")
    with user_errors():
        if not scene.is_file():
            raise S.SweepError(f"{scene}: no such file (give a scene file or a sweep file)")
        if S.is_sweep_file(scene):
            if sets:
                raise S.SweepError(f"{scene} is a sweep file: its [set] and [[variants]] say "
                                   "what to vary; --set is for a scene file")
            base_path, _, variants = S.plan_file(scene)
        else:
            if not sets:
                raise S.SweepError("nothing to sweep: give --set KEY=V1;V2 (or a sweep file)")
            base_path = scene.resolve()
            base = S.load_table(base_path)
            variants = S.plan(base, base_path.parent, S.parse_set(sets),
                              "zip" if zip_ else "product", name=base_path.stem,
                              source=str(base_path))
        name = base_path.stem
        if print_commands:
            for line in S.sweep_commands(variants, out, base_path.parent, frames):
                print(line)
            return
        if importlib.util.find_spec("distributed") is None:
            raise S.SweepError("dropsim sweep runs through Dask: pip install 'dropsim[sweep]' "
                               "(dask.distributed)")
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        cols = [TextColumn("sweep"), BarColumn(), TextColumn("{task.completed}/{task.total} "
                                                             "variants"),
                TextColumn("{task.fields[info]}"), TimeElapsedColumn()]
        with Progress(*cols, console=console) as bar:
            task = bar.add_task("sweep", total=len(variants), info="")

            def on_start():          # (from here, a Ctrl-C stops the sweep cleanly)
                bar.console.print(f"{len(variants)} variants of {base_path.name} into {out}/",
                                  highlight=False)

            def on_client(client, record):
                bar.console.print(f"Dask: {record['scheduler']}, {record['workers']} workers, "
                                  f"dashboard {record['dashboard']}", highlight=False)

            def tick(done, total, rec):
                msg = (f"{rec['name']}: {rec['status']}" +
                       (f" ({rec['error'][:80]})" if rec["status"] == "failed" else ""))
                bar.update(task, completed=done, info=escape(msg))
                for w in rec.get("warnings", []):
                    bar.console.print(f"[yellow]warning:[/] {escape(rec['name'])}: {escape(w)}",
                                      highlight=False)
                if rec["status"] == "failed":
                    bar.console.print(f"[red]failed:[/] {escape(rec['name'])}: "
                                      f"{escape(rec['error'])}", highlight=False)

            try:
                with _sigterm_as_ctrl_c():
                    record = S.run_sweep(variants, out, base_path.parent, name, str(base_path),
                                         scheduler=scheduler, workers=workers,
                                         memory_limit=memory_limit, device=device,
                                         frames=frames, overwrite=overwrite, progress=tick,
                                         on_client=on_client, on_start=on_start,
                                         thumbs=not no_sheet)
            except S.SweepInterrupted as exc:
                bar.stop()
                console.print(f"[yellow]{escape(str(exc))}[/]", highlight=False)
                raise typer.Exit(130) from None
        ok = [r for r in record["variants"] if r["status"] == "done"]
        skipped = sum(r.get("state_before") == "done" for r in ok)
        console.print(f"{len(ok)} of {len(variants)} variants done ({skipped} were already), "
                      f"{record['failed']} failed, in {record['wall_s']:.1f} s; "
                      f"{out / 'sweep.json'}" + (f", {record['sheet']}" if "sheet" in record
                                                 else ""), highlight=False)
        if record["failed"]:
            raise typer.Exit(1)
