"""`dropsim bench`: the paper's tables 2 and 3 and figures 15-16 (the measurements are in
:mod:`dropsim.bench`); prints the tables and writes bench.json, bench.png and the figures."""

from __future__ import annotations

from pathlib import Path

import typer

from ..bench.tables import ROWS, run_bench
from .common import console, user_errors


def _table(title, rows, key):
    console.print(f"\n[bold]{title}[/]")
    head = f"| {key} | triangles | " + " | ".join(ROWS) + " |"
    console.print(head)
    console.print("|" + "---|" * (len(ROWS) + 2))
    for r in rows:
        cells = []
        for name in ROWS:
            x = r["rows"][name]
            cells.append(("failed" if x["skipped"].startswith("failed") else "skipped")
                         if "skipped" in x else
                         f"{x['fps']:.3g} fps, x{x['ratio_to_dropsim']:.2g}"
                         + (" (blew up)" if "blew_up" in x else ""))
        console.print(f"| {r[key]} | {r['triangles']} | " + " | ".join(cells) + " |")


def main(quick: bool = typer.Option(False, "--quick", help="Tiny sizes (a smoke run)."),
         device: str = typer.Option(None, "--device", help="Warp device for dropsim's rows."),
         out: Path = typer.Option(Path("benchmarks/results"), "-o", "--out",
                                  help="Folder for bench.json, bench.png, figure15.png and "
                                       "figure16.png."),
         frames: int = typer.Option(None, "--frames", help="Timed frames a row."),
         no_figures: bool = typer.Option(False, "--no-figures", help="Tables and plot only "
                                         "(figures 15 and 16 take about 1 min).")):
    """Tables 2 and 3 and figures 15-16 of the paper: dropsim against texture-space SPH and
    3D SPH (SPlisHSPlasH, with the bench extra)."""
    if frames is not None and not 1 <= frames <= 10000:
        raise typer.BadParameter(f"{frames}: must be in [1, 10000]", param_hint="--frames")
    with user_errors():
        r = run_bench(quick, device, out, frames, figures=not no_figures, say=console.print)
    _table("Table 2: frames/s against particles", r["table2"], "particles")
    _table("Table 3: frames/s against triangles", r["table3"], "particles")
    for name, what in r["includes"].items():
        console.print(f"  {name}: {what}")
    from rich.markup import escape

    sph = r["table2"][0]["rows"][ROWS[3]]
    if "skipped" in sph:
        console.print(escape(f"3D SPH rows: {sph['skipped']}"))
    for fig in ("figure15", "figure16"):
        if fig in r:
            f = r[fig]
            kept = ", ".join(f"{name} {100 * m['kept'][-1]:.0f} %" if "kept" in m else
                             f"{name} not run" for name, m in f["methods"].items())
            console.print(escape(f"{fig}: water on the surface after {f['seconds']:g} s: "
                                 f"{kept} ({f['figure']})"))
    plot = r.get("plot", "")
    console.print(escape(f"wrote {out / 'bench.json'}" + (
        f" ({plot})" if plot.startswith("skipped") else f" and {plot}")))
