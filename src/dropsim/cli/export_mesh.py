"""`dropsim export-mesh PATH`: the mesh with the UVs the maps use, for an existing bake or run."""

from __future__ import annotations

from pathlib import Path

import typer

from .common import console, user_errors


def run_export_mesh(path, out=None) -> list[Path]:
    """Write ``NAME.obj`` and ``NAME.glb`` for a bake folder (or its ``atlas.npz``) or for each
    body of a run folder; into ``out`` (default: the folder itself). Returns the paths."""
    from ..geometry.atlas import Atlas
    from ..io.meshfile import export_mesh
    from ..io.run import read_manifest
    from ..base.safety import FileProblem
    from ..io.scenefile import build_bodies, parse_scene

    p = Path(path)
    if not p.exists():
        raise FileProblem(f"{p}: no such file or folder; give a bake folder (with atlas.npz), "
                          "an atlas.npz or a run folder (with manifest.json)")
    folder = p if p.is_dir() else p.parent
    dest = Path(out) if out is not None else folder
    if p.is_file() or (p / "atlas.npz").exists():
        atlas = Atlas.load(p if p.is_file() else p / "atlas.npz")
        return export_mesh(atlas, dest)
    man = read_manifest(p)
    if man is None:
        raise FileProblem(f"{p}: neither a bake folder (atlas.npz) nor a run folder "
                          "(manifest.json)")
    data = man.get("scene_data")
    if not isinstance(data, dict):
        raise FileProblem(f"{p / 'manifest.json'}: no scene_data; the run folder is damaged")
    name = man.get("scene") if isinstance(man.get("scene"), str) else "scene"
    spec = parse_scene(data, base_dir=str(man.get("scene_dir", ".")), name=name)
    paths = []
    for b, atlas, _ in build_bodies(spec):
        paths += export_mesh(atlas, dest, b.name)
    return paths


def main(path: Path = typer.Argument(..., help="A bake folder (or its atlas.npz) or a run "
                                               "folder."),
         out: Path = typer.Option(None, "-o", "--out", help="Output folder (default: PATH's "
                                                            "folder).")):
    """Write the mesh with the UVs the maps use (NAME.obj, NAME.glb with tangents)."""
    with user_errors():
        paths = run_export_mesh(path, out)
    for q in paths:
        console.print(f"wrote {q}")
