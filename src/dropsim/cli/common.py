"""Shared console, error handling and option parsing for the subcommands."""

from __future__ import annotations

import contextlib
import math
import sys
import warnings

import typer
from rich.console import Console

console = Console(stderr=True, highlight=False, soft_wrap=True)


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


@contextlib.contextmanager
def user_errors():
    """Show warnings as 'warning:' lines and turn the library's user errors into exit code 2."""
    from ..geometry.atlas import AtlasError
    from ..geometry.mesh import MeshError

    def show(message, category, filename, lineno, file=None, line=None):
        console.print(f"[yellow]warning:[/] {message}")

    old = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    except (MeshError, AtlasError, ValueError, FileNotFoundError) as exc:
        console.print(f"[red]error:[/] {exc}")
        sys.exit(2)
    finally:
        warnings.showwarning = old
