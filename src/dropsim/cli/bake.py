"""`dropsim bake MESH -r 1024 -o DIR`: bake a mesh's atlas and export its textures."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from .common import console, parse_vec3, user_errors


def run_bake(mesh_path: str, resolution: int, out: Path, *, band: int | None = None,
             scale: float = 1.0, unwrap: bool = False, gravity=(0.0, -9.81, 0.0),
             wind=(0.0, 0.0, 0.0), mass: float = 1e-5, bits: int = 16, device: str | None = None):
    """Bake (or reuse the cached bake in ``out/atlas.npz``) and export; returns (atlas, meta)."""
    from ..geometry.atlas import bake_cached
    from ..geometry.load import load_mesh
    from ..io.export import export_bake
    from ..base.safety import check_memory
    from ..io.scenefile import BYTES_PER_TEXEL

    if mass <= 0 or not mass < 1.0:
        raise ValueError(f"--mass={mass}: must be in (0, 1) kg")
    if not 8 <= resolution <= 16384:
        raise ValueError(f"--resolution={resolution}: must be between 8 and 16384 texels")
    check_memory(f"baking and exporting {resolution}x{resolution} textures",
                 resolution ** 2 * BYTES_PER_TEXEL, "lower the resolution (-r)")
    t0 = time.perf_counter()
    with console.status(f"loading {mesh_path}"):
        mesh = load_mesh(mesh_path, scale=scale, unwrap=unwrap)
    s = mesh.summary()
    console.print(f"mesh [bold]{s['name']}[/]: {s['faces']:,} faces, {s['islands']} UV islands, "
                  f"{s['seam_edges']} seam edges, {s['border_edges']} open border edges, "
                  f"{s['extent_m']:.3g} m across")
    with console.status(f"baking {resolution}x{resolution}"):
        atlas, reused = bake_cached(mesh, resolution, band, path=out / "atlas.npz", device=device)
    t1 = time.perf_counter()
    console.print(("reused cached bake " if reused else "baked ") +
                  f"{out / 'atlas.npz'} ({t1 - t0:.2f} s)")
    with console.status("writing textures"):
        meta = export_bake(atlas, out, gravity=gravity, wind=wind, mass=mass, bits=bits)
    console.print(f"wrote {len(meta['files']) + 2} files to {out}/ ({time.perf_counter() - t1:.2f} s)")
    return atlas, meta


def main(
    mesh: str = typer.Argument(..., help="Mesh file (OBJ, PLY, STL, glTF, GLB) or builtin:NAME "
                                         "(plane, plane-two-islands, cube, sphere, icosphere, "
                                         "cylinder, bunny)."),
    resolution: int = typer.Option(512, "-r", "--resolution", help="Texture size in texels "
                                                                   "(512, as a scene's bodies)."),
    out: Path = typer.Option(Path("out/bake"), "-o", "--out", help="Output folder."),
    band: int = typer.Option(None, "--band", help="Jump-band width in texels (default R/128, "
                                                  "at least 4)."),
    scale: float = typer.Option(1.0, "--scale", help="Multiply coordinates to get metres."),
    unwrap: bool = typer.Option(False, "--unwrap", help="Make a new atlas with xatlas even if "
                                                        "the mesh has UVs."),
    gravity: str = typer.Option("0,-9.81,0", "--gravity", help="Gravity x,y,z in m/s^2 for "
                                                               "the force-field texture."),
    wind: str = typer.Option("0,0,0", "--wind", help="Wind velocity x,y,z in m/s for the "
                                                     "force-field texture."),
    mass: float = typer.Option(1e-5, "--mass", help="Droplet mass in kg for the force field."),
    bits: int = typer.Option(16, "--bits", help="Bit depth of the jump and force PNGs (8 or 16)."),
    device: str = typer.Option(None, "--device", help="Warp device (cpu, cuda:0)."),
):
    """Bake a mesh's atlas and write the textures of the paper and their lossless versions."""
    g = parse_vec3(gravity, "--gravity")
    w = parse_vec3(wind, "--wind")
    if bits not in (8, 16):
        raise typer.BadParameter(f"{bits}: must be 8 or 16", param_hint="--bits")
    with user_errors():
        run_bake(mesh, resolution, out, band=band, scale=scale, unwrap=unwrap, gravity=g, wind=w,
                 mass=mass, bits=bits, device=device)
