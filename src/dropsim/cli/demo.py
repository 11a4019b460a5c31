"""`dropsim demo`: the quick start's main job (for now: bake the bundled bunny)."""

from __future__ import annotations

from pathlib import Path

import typer

from .bake import run_bake
from .common import console, user_errors


def main(out: Path = typer.Option(Path("out"), "-o", "--out", help="Output folder."),
         resolution: int = typer.Option(1024, "-r", "--resolution", help="Texture size.")):
    """Bake the Stanford bunny's discontinuous atlas and write its textures and contact sheet."""
    with user_errors():
        run_bake("builtin:bunny", resolution, out)
    console.print(f"open [bold]{out / 'contact_sheet.png'}[/] to see the islands, seams and "
                  "partner mapping")
