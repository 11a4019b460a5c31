"""`dropsim export-mesh PATH`: the mesh with the UVs the maps use, for an existing bake or run."""

from __future__ import annotations

from pathlib import Path

import typer

from .common import console, user_errors


def atlases(path):
    """(atlas, name or None) of a bake folder (or its ``atlas.npz``), or of each body of a run
    folder; and the folder."""
    from ..geometry.atlas import Atlas
    from ..io.run import read_manifest
    from ..base.safety import FileProblem
    from ..io.scenefile import build_bodies, parse_scene

    p = Path(path)
    if not p.exists():
        raise FileProblem(f"{p}: no such file or folder; give a bake folder (with atlas.npz), "
                          "an atlas.npz or a run folder (with manifest.json)")
    folder = p if p.is_dir() else p.parent
    if p.is_file() or (p / "atlas.npz").exists():
        return [(Atlas.load(p if p.is_file() else p / "atlas.npz"), None)], folder
    man = read_manifest(p)
    if man is None:
        raise FileProblem(f"{p}: neither a bake folder (atlas.npz) nor a run folder "
                          "(manifest.json)")
    data = man.get("scene_data")
    if not isinstance(data, dict):
        raise FileProblem(f"{p / 'manifest.json'}: no scene_data; the run folder is damaged")
    name = man.get("scene") if isinstance(man.get("scene"), str) else "scene"
    spec = parse_scene(data, base_dir=str(man.get("scene_dir", ".")), name=name)
    return [(atlas, b.name) for b, atlas, _, _ in build_bodies(spec)], folder


def run_export_mesh(path, out=None, frame: int | None = None) -> list[Path]:
    """Write ``NAME.obj`` and ``NAME.glb`` for a bake folder (or its ``atlas.npz``) or for each
    body of a run folder; into ``out`` (default: the folder itself). ``frame``: a run's
    frame: ``NAME.####.obj`` / ``.glb``, a deforming body as it is at that frame (from its
    ``NAME_points.####.npy``), a rigid one as it is. Returns the paths."""
    from ..base.safety import FileProblem
    from ..io import layout
    from ..io.meshfile import export_mesh

    found, folder = atlases(path)
    dest = Path(out) if out is not None else folder
    if frame is not None and (found and found[0][1] is None):
        raise FileProblem(f"{path}: --frame needs a run folder (a bake has no frames)")
    paths = []
    for atlas, name in found:
        if frame is None:
            paths += export_mesh(atlas, dest, name)
            continue
        import numpy as np

        from ..deform import posed_atlas

        pts = folder / layout.points_file(name, frame)
        if pts.is_file():
            try:
                X = np.load(pts, allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise FileProblem(f"{pts}: not a readable .npy file ({exc}); simulate the run "
                                  "again") from None
            if X.shape != (len(atlas.vertices), 3) or not np.isfinite(X).all():
                raise FileProblem(f"{pts}: {X.shape} points{'' if np.isfinite(X).all() else ', not all finite'}; "
                                  f"{name} has {len(atlas.vertices)} vertices: the run folder "
                                  "is damaged, simulate it again")
            atlas = posed_atlas(atlas, X)
        elif not (folder / layout.map_file(name, "height", frame)).is_file() and not (
                folder / layout.air_file(frame)).is_file():
            raise FileProblem(f"{folder}: no frame {frame} (see dropsim info {folder})")
        paths += export_mesh(atlas, dest, f"{name}.{int(frame):04d}")
    return paths


def run_export_web(path, out=None) -> list[Path]:
    """Write ``NAME.web.glb`` (:mod:`dropsim.io.web`) for a bake folder or for each body of a
    run folder; into ``out`` (default: the folder itself). Returns the paths."""
    from ..io.web import write_web_body

    found, folder = atlases(path)
    dest = Path(out) if out is not None else folder
    return [write_web_body(atlas, dest, name) for atlas, name in found]


def main(path: Path = typer.Argument(..., help="A bake folder (or its atlas.npz) or a run "
                                               "folder."),
         out: Path = typer.Option(None, "-o", "--out", help="Output folder (default: PATH's "
                                                            "folder)."),
         frame: int = typer.Option(None, "--frame", min=1, help="A run's frame: each body as "
                                   "it is then (a deforming body's shape), NAME.####.obj/glb.")):
    """Write the mesh with the UVs the maps use (NAME.obj, NAME.glb with tangents)."""
    with user_errors():
        paths = run_export_mesh(path, out, frame)
    for q in paths:
        console.print(f"wrote {q}")


def main_web(path: Path = typer.Argument(..., help="A bake folder (or its atlas.npz) or a run "
                                                   "folder."),
             out: Path = typer.Option(None, "-o", "--out", help="Output folder (default: "
                                                                "PATH's folder).")):
    """Write NAME.web.glb: the mesh with the maps' UVs and the tables the browser package's
    engine reads (web/)."""
    with user_errors():
        paths = run_export_web(path, out)
    for q in paths:
        console.print(f"wrote {q}")
