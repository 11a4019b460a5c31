"""`dropsim info FILE`: validate and summarise any file dropsim writes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer
from rich.markup import escape

from .common import console, user_errors


def main(path: Path = typer.Argument(..., help="A file dropsim wrote (atlas.npz, bake.json, "
                                               "a PNG or EXR texture) or a bake folder."),
         as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
         all_frames: bool = typer.Option(False, "--all-frames", help="Check every frame record "
                                         "of a long run (by default the first and last 1,000).")):
    """Validate and summarise a file dropsim wrote; exit 1 when it has problems."""
    from ..io.info import inspect

    with user_errors():
        summary, problems = inspect(path, all_frames=all_frames)
    if as_json:
        print(json.dumps({"summary": summary, "problems": problems}, indent=2, default=str))
    else:
        for k, v in summary.items():
            if isinstance(v, dict):
                v = ", ".join(f"{kk}={vv}" for kk, vv in v.items())
            print(f"{k:>22}: {v}")
        for pr in problems:
            console.print(f"[red]problem:[/] {escape(pr)}")
        console.print("[green]valid[/]" if not problems else f"[red]{len(problems)} problem(s)[/]")
    sys.exit(1 if problems else 0)
