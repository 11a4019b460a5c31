"""The `dropsim` command line: one module per subcommand, registered here."""

from __future__ import annotations

import os
import sys

import typer

from . import bake, bench, common, demo, export_mesh, info, render, simulate, sweep, view

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="dropsim: water droplets on 3D meshes, simulated in texture space.")
app.command("bake")(bake.main)
app.command("info")(info.main)
app.command("demo")(demo.main)
app.command("simulate")(simulate.main)
app.command("scenes")(simulate.scenes)
app.command("scene-reference")(simulate.scene_reference)
app.command("render")(render.main)
app.command("export-mesh")(export_mesh.main)
app.command("export-web")(export_mesh.main_web)
app.command("bench")(bench.main)
app.command("view")(view.main)
app.command("sweep")(sweep.main)


@app.callback()
def _root(debug: bool = typer.Option(False, "--debug", help="Show tracebacks instead of "
                                                            "one-line errors."),
          threads: int = typer.Option(None, "--threads", help="Threads for dropsim's own work "
                                      "(the maps' passes side by side; default: the cores, "
                                      "or DROPSIM_THREADS; 1: in turn). Same results.")):
    """dropsim: water droplets on 3D meshes, simulated in texture space."""
    from ..base import threads as T
    from .common import DEBUG, user_errors

    DEBUG["on"] = debug
    if threads is not None:
        if not 1 <= threads <= T.MAX_THREADS:
            raise typer.BadParameter(f"{threads}: must be in [1, {T.MAX_THREADS}]",
                                     param_hint="--threads")
        T.set_threads(threads)
    with user_errors():              # a bad DROPSIM_THREADS, before any command starts
        T.threads()


def run() -> None:
    """The `dropsim` program: the command, then the exit (at once where the command asked for
    it, :data:`common.LEAVE_AT_ONCE`; output flushed first)."""
    try:
        app()
    except KeyboardInterrupt:           # (a command that handles Ctrl-C says more, and exits)
        print("interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    except SystemExit as exc:
        if not common.LEAVE_AT_ONCE:
            raise
        code = exc.code
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code if isinstance(code, int) else (0 if code is None else 1))


if __name__ == "__main__":  # pragma: no cover
    run()
