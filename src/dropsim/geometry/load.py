"""Reading meshes: files (OBJ, PLY, STL, glTF/GLB, OFF through trimesh, scenes flattened with
their node transforms) and ``builtin:NAME``; every mesh then goes through
:func:`dropsim.geometry.mesh.from_arrays` (validation and repair)."""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path

import numpy as np

from ..base.safety import FileProblem, regular_file
from .mesh import Mesh, MeshError, from_arrays, warn
from .shapes import builtin, builtin_names

__all__ = ["load_mesh", "LOADERS"]


#: glTF extensions whose data trimesh reads (with DracoPy for Draco); a file that *requires*
#: another one cannot be read correctly and is refused by name
_GLTF_READABLE = {"KHR_draco_mesh_compression", "KHR_materials_pbrSpecularGlossiness",
                  "KHR_texture_transform", "KHR_materials_emissive_strength",
                  "KHR_materials_unlit", "KHR_mesh_quantization"}


def _gltf_prepared(path: Path):
    """(file object, file type, resolver) of a glTF/GLB file for trimesh, its JSON fixed up.

    trimesh keeps TEXCOORD_0 only on primitives with a material, so a primitive with UVs and
    no material gets a plain one here: the file's UVs are kept whatever its materials. A file
    that requires an extension we cannot decode (Draco without DracoPy, meshopt, ...) is
    refused naming it, instead of loading placeholder zeros.
    """
    import io

    import trimesh

    from ..base.files import glb_pack, glb_unpack

    data = path.read_bytes()
    glb = path.suffix.lower() == ".glb"
    try:
        if glb:
            gltf, binary = glb_unpack(data, str(path))
        else:
            gltf, binary = json.loads(data.decode("utf-8")), b""
    except (UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
        raise MeshError(f"{path}: not a readable glTF file ({exc})") from None
    if not isinstance(gltf, dict):
        raise MeshError(f"{path}: not a glTF file (its JSON is not an object)")
    required = gltf.get("extensionsRequired") or []
    used = set(required) | set(gltf.get("extensionsUsed") or [])
    if "KHR_draco_mesh_compression" in used:
        try:
            importlib.import_module("DracoPy")     # trimesh decodes with it
        except ImportError:
            raise MeshError(f"{path}: the mesh is Draco-compressed (KHR_draco_mesh_compression) "
                            "and DracoPy is not installed; pip install DracoPy, or export the "
                            "glTF without compression") from None
    unknown = sorted(set(required) - _GLTF_READABLE)
    if unknown:
        raise MeshError(f"{path}: the file requires the glTF extension(s) {', '.join(unknown)}, "
                        "which dropsim cannot decode; export it without them (in Blender: "
                        "File > Export > glTF, Compression off)")
    fixed = False
    for mesh in gltf.get("meshes") or []:
        for prim in (mesh.get("primitives") or []) if isinstance(mesh, dict) else []:
            if isinstance(prim, dict) and "TEXCOORD_0" in (prim.get("attributes") or {}) \
                    and "material" not in prim:
                mats = gltf.setdefault("materials", [])
                if not fixed:
                    mats.append({"name": "dropsim_default"})
                prim["material"] = len(mats) - 1
                fixed = True
    if glb:
        data = glb_pack(gltf, binary) if fixed else data
    elif fixed:
        data = json.dumps(gltf).encode()
    resolver = trimesh.resolvers.FilePathResolver(str(path))
    return io.BytesIO(data), path.suffix.lower()[1:], resolver


def _load_trimesh(path: Path):
    import trimesh

    try:
        if path.suffix.lower() in (".gltf", ".glb"):
            obj, kind, resolver = _gltf_prepared(path)
            loaded = trimesh.load(obj, file_type=kind, resolver=resolver, process=False)
        else:
            loaded = trimesh.load(str(path), process=False)
    except MeshError:
        raise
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


