"""Reading meshes: files (OBJ, PLY, STL, glTF/GLB, OFF through trimesh, scenes flattened with
their node transforms) and ``builtin:NAME``; every mesh then goes through
:func:`dropsim.geometry.mesh.from_arrays` (validation and repair)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..io.safety import FileProblem, regular_file
from .mesh import Mesh, MeshError, from_arrays, warn
from .shapes import builtin, builtin_names

__all__ = ["load_mesh", "LOADERS"]


def _load_trimesh(path: Path):
    import trimesh

    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many types; keep the original message
        raise MeshError(f"{path}: could not read the file ({type(exc).__name__}: {exc})") from exc
    parts = []
    if isinstance(loaded, trimesh.Scene):
        for node in loaded.graph.nodes_geometry:
            tf, gname = loaded.graph[node]
            g = loaded.geometry[gname]
            if isinstance(g, trimesh.Trimesh):
                g = g.copy()
                g.apply_transform(tf)
                parts.append(g)
    elif isinstance(loaded, trimesh.Trimesh):
        parts = [loaded]
    if not parts:
        raise MeshError(f"{path}: the file holds no triangle mesh")
    verts, faces, uvs, fuv = [], [], [], []
    off = 0
    all_uv = all(_uv_of(p) is not None for p in parts)
    for p in parts:
        verts.append(np.asarray(p.vertices, dtype=np.float64))
        faces.append(np.asarray(p.faces, dtype=np.int64) + off)
        if all_uv:
            uvs.append(_uv_of(p))
            fuv.append(np.asarray(p.faces, dtype=np.int64) + off)
        off += len(p.vertices)
    V, Fc = np.concatenate(verts), np.concatenate(faces)
    if all_uv:
        return V, Fc, np.concatenate(uvs), np.concatenate(fuv)
    return V, Fc, None, None


def _uv_of(m):
    uv = getattr(getattr(m, "visual", None), "uv", None)
    if uv is None or len(uv) != len(m.vertices):
        return None
    return np.asarray(uv, dtype=np.float64)


#: largest mesh file read (bytes)
MAX_MESH_BYTES = 4 << 30

#: loaders by file extension (trimesh reads all of them)
LOADERS = {ext: _load_trimesh for ext in (".obj", ".ply", ".stl", ".gltf", ".glb", ".off")}


def load_mesh(path, *, scale: float = 1.0, unwrap: bool = False, crease_angle: float = 60.0,
              name: str | None = None) -> Mesh:
    """Load OBJ, PLY, STL, glTF/GLB (through trimesh), validate and repair it.

    ``scale`` converts the file's units to metres. UVs are kept when present; without them, or
    with ``unwrap``, a discontinuous atlas is made with xatlas.
    ``builtin:NAME`` loads one of :func:`dropsim.geometry.shapes.builtin_names`.
    """
    s = str(path)
    if s.startswith("builtin:"):
        m = builtin(s.split(":", 1)[1])
        if np.any(np.asarray(scale) != 1.0) or unwrap:
            return from_arrays(m.vertices, m.faces, None if unwrap else m.uvs,
                               None if unwrap else m.face_uvs, name=m.name, scale=scale,
                               unwrap=unwrap, crease_angle=crease_angle, source=s)
        return m
    p = Path(path)
    if not p.exists():
        raise MeshError(f"{p}: no such file. Give a mesh file (OBJ, PLY, STL, glTF, GLB) or one "
                        f"of builtin:{', builtin:'.join(builtin_names())}")
    try:
        regular_file(p, "mesh file", MAX_MESH_BYTES)
    except FileProblem as exc:
        raise MeshError(str(exc)) from None
    loader = LOADERS.get(p.suffix.lower())
    if loader is None:
        raise MeshError(f"{p}: unsupported file type {p.suffix!r}; supported: "
                        f"{', '.join(sorted(LOADERS))}")
    V, Fc, UV, FUV = loader(p)
    if UV is None and not unwrap:
        warn(f"{p.name}: no UVs in the file; made a discontinuous atlas with xatlas")
        unwrap = True
    return from_arrays(V, Fc, UV, FUV, name=name or p.stem, scale=scale, unwrap=unwrap,
                       crease_angle=crease_angle, source=os.fspath(p))


