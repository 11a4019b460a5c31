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
