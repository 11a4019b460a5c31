"""`dropsim bake MESH -r 1024 -o DIR`: bake a mesh's atlas and export its textures."""

from __future__ import annotations

from pathlib import Path

import typer

from .common import console, parse_vec3, user_errors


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
    device: str = typer.Option(None, "--device", help="Engine: a Warp device (cpu, cuda:0) or wgpu (WGSL on the WebGPU adapter wgpu picks)."),
    web: bool = typer.Option(False, "--web", help="Also write NAME.web.glb, the body for the "
                                                  "browser package (web/)."),
):
    """Bake a mesh's atlas and write the textures of the paper and their lossless versions."""
    g = parse_vec3(gravity, "--gravity")
    w = parse_vec3(wind, "--wind")
    if bits not in (8, 16):
        raise typer.BadParameter(f"{bits}: must be 8 or 16", param_hint="--bits")
    from ..io.export import bake_to_folder

    with user_errors():
        bake_to_folder(mesh, resolution, out, band=band, scale=scale, unwrap=unwrap, gravity=g,
                       wind=w, mass=mass, bits=bits, device=device, say=console.print)
        if web:
            from .export_mesh import run_export_web

            for q in run_export_web(out):
                console.print(f"wrote {q}")
