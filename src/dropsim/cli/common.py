"""Shared console, error handling and option parsing for the subcommands.

Every command runs inside :func:`user_errors`: the library's errors (bad values, files that
cannot be read or written, memory that cannot be had) become one ``error:`` line naming the
problem and the fix, and exit code 2; anything else is an internal error, one line and exit
code 1. ``dropsim --debug COMMAND`` shows the traceback instead.
"""

from __future__ import annotations

import contextlib
import math
import sys
import warnings

import typer
from rich.console import Console
from rich.markup import escape

console = Console(stderr=True, highlight=False, soft_wrap=True)

#: set by ``dropsim --debug``: let tracebacks through
DEBUG = {"on": False}

#: set by a command whose work is all on disk when it returns (``view`` after Ctrl-C): the
#: process then leaves without the interpreter's teardown of the native libraries (Warp's
#: takes about 0.3 s, more on a loaded machine), so that Ctrl-C stops at once
LEAVE_AT_ONCE = False


def parse_vec3(text: str, option: str) -> tuple[float, float, float]:
    """'x,y,z' -> three finite floats, or a usage error that names the option."""
    try:
        v = tuple(float(s) for s in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise typer.BadParameter(f"{text!r}: expected three finite numbers 'x,y,z'",
                                 param_hint=option)
    return v  # type: ignore[return-value]


def finite(value, option: str, lo=None, hi=None, lo_open=False):
    """A finite number in [lo, hi] (lo open when told), or a usage error naming the option."""
    if value is None:
        return value
    ok = math.isfinite(value) and (lo is None or value > lo or (value == lo and not lo_open)) \
        and (hi is None or value <= hi)
    if not ok:
        lb = "(" if lo_open else "["
        rng = f" in {lb}{lo}, {hi}]" if lo is not None or hi is not None else ""
        raise typer.BadParameter(f"{value}: must be a finite number{rng}", param_hint=option)
    return value


def _os_message(exc: OSError) -> str:
    import errno

    where = exc.filename or "a file"
    fix = {errno.ENOSPC: "free some disk space", errno.EDQUOT: "free some disk space (quota)",
           errno.EFBIG: "the file-size limit (ulimit -f) is too small",
           errno.EROFS: "the file system is read-only; choose another folder",
           errno.EACCES: "check the permissions", errno.EPERM: "check the permissions",
           errno.ENOENT: "check the path", errno.ENOTDIR: "a part of the path is not a folder",
           errno.EISDIR: "give a file, not a folder"}.get(exc.errno, "check the path")
    return f"{where}: {exc.strerror or exc} ({fix})"


@contextlib.contextmanager
def user_errors():
    """Show warnings as 'warning:' lines and turn errors into one line and an exit code."""
    from ..base.safety import UserError

    def show(message, category, filename, lineno, file=None, line=None):
        console.print(f"[yellow]warning:[/] {escape(str(message))}")

    old = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    except (typer.Exit, typer.Abort, SystemExit, KeyboardInterrupt):
        raise
    except Exception as exc:
        if DEBUG["on"]:
            raise
        if isinstance(exc, OSError):
            msg, code = _os_message(exc), 2
        elif isinstance(exc, MemoryError):
            msg, code = ("out of memory; lower the capacity, the resolution or the number of "
                         "droplets"), 2
        elif isinstance(exc, RecursionError):
            msg, code = "input nested too deep to be one dropsim reads", 2
        elif isinstance(exc, (ValueError, UserError)):
            msg, code = str(exc), 2
        else:
            msg, code = (f"internal error ({type(exc).__name__}: {exc}); run `dropsim --debug "
                         "...` for the traceback and please report it"), 1
        console.print(f"[red]error:[/] {escape(msg)}")
        sys.exit(code)
    finally:
        warnings.showwarning = old


def parse_size(text: str, option: str = "--size"):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        w = h = 0
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise typer.BadParameter(f"{text!r}: expected WIDTHxHEIGHT, 16 to 8192 each",
                                 param_hint=option)
    return w, h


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
