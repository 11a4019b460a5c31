"""The mesh with the UVs the maps use, for engines: Wavefront OBJ and binary glTF (GLB).

A bake's atlas may come from the file's own UVs or from xatlas; either way the maps only fit
the mesh with *these* UVs, so ``dropsim bake`` and ``dropsim simulate`` write it beside the
maps. Both files are in object space, metres, v up in the UVs (OBJ convention; the glTF file
stores v flipped, as glTF wants, so every loader shows the maps the right way up).

- ``BODY.obj``: ``v``, ``vt``, ``vn`` (the bake's crease-aware corner normals) and ``f
  v/vt/vn``.
- ``BODY.glb``: one mesh with POSITION, NORMAL, TANGENT (xyz = dP/du made orthogonal to the
  normal, w = +1 or -1 so that cross(N, T) w points along dP/dv, as glTF defines the bitangent),
  TEXCOORD_0 and a plain PBR material (so that loaders keep the UVs). A vertex of the file is
  one (position, uv, normal) corner triple of the mesh.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..version import __version__
from ..base.files import atomic_path, glb_pack
from . import layout

__all__ = ["corner_vertices", "write_obj", "write_glb", "export_mesh", "file_label"]


def corner_vertices(atlas):
    """Split the mesh into render vertices, one per distinct (position, uv, normal) corner.

    Returns a dict of ``position`` (N, 3), ``normal`` (N, 3), ``tangent`` (N, 4), ``uv`` (N, 2)
    (v up), ``indices`` (F, 3) into them, ``corner`` (N,): the face corner (3 f + c) each
    is taken from, and ``vertex`` (N,): its vertex of the mesh.
    """
    F = np.asarray(atlas.faces)
    cn = np.asarray(atlas.corner_normals, dtype=np.float64)          # (F, 3, 3)
    nq = np.round(cn * 1e6).astype(np.int64).reshape(-1, 3)
    key = np.concatenate([F.reshape(-1, 1), np.asarray(atlas.face_uvs).reshape(-1, 1), nq], 1)
    uniq, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    pos = np.asarray(atlas.vertices, dtype=np.float64)[uniq[:, 0]]
    uv = np.asarray(atlas.uvs, dtype=np.float64)[uniq[:, 1]]
    nrm = cn.reshape(-1, 3)[first]
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
    # tangents: each face's dP/du and dP/dv, area-weighted onto its corners
    J = np.asarray(atlas.jacobian, dtype=np.float64)                  # (F, 3, 2)
    v = np.asarray(atlas.vertices)[F]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    n = len(uniq)
    tu = np.zeros((n, 3))
    tv = np.zeros((n, 3))
    for c in range(3):
        idx = inv[c::3]
        np.add.at(tu, idx, J[:, :, 0] * area[:, None])
        np.add.at(tv, idx, J[:, :, 1] * area[:, None])
    t = tu - (tu * nrm).sum(1, keepdims=True) * nrm
    tl = np.linalg.norm(t, axis=1, keepdims=True)
    # a corner whose dP/du vanished (a pole): any unit vector in the tangent plane
    fallback = np.cross(nrm, np.where(np.abs(nrm[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    t = np.where(tl > 1e-20, t / np.maximum(tl, 1e-30), fallback /
                 np.maximum(np.linalg.norm(fallback, axis=1, keepdims=True), 1e-30))
    w = np.where((np.cross(nrm, t) * tv).sum(1) < 0, -1.0, 1.0)
    return {"position": pos, "normal": nrm, "tangent": np.concatenate([t, w[:, None]], 1),
            "uv": uv, "indices": inv.reshape(-1, 3), "corner": first, "vertex": uniq[:, 0]}


def write_obj(atlas, path, name: str | None = None) -> Path:
    """Wavefront OBJ with the atlas's UVs and corner normals (object space, metres)."""
    path = Path(path)
    F = np.asarray(atlas.faces)
    cn = np.asarray(atlas.corner_normals, dtype=np.float64).reshape(-1, 3)
    nq = np.round(cn * 1e6).astype(np.int64)
    _, first, ninv = np.unique(nq, axis=0, return_index=True, return_inverse=True)
    ninv = ninv.reshape(-1, 3)
    normals = cn[first]
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    fv, ft = F + 1, np.asarray(atlas.face_uvs) + 1
    fnn = ninv.reshape(F.shape) + 1
    lines = [f"# dropsim {__version__}: the mesh with the UVs the maps use (object space, m)",
             f"o {name or atlas.name}"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(atlas.vertices)]
    lines += [f"vt {u:.9g} {v:.9g}" for u, v in np.asarray(atlas.uvs)]
    lines += [f"vn {x:.7g} {y:.7g} {z:.7g}" for x, y, z in normals]
    lines += ["s off"]
    lines += [f"f {a}/{ta}/{na} {b}/{tb}/{nb} {c}/{tc}/{nc}"
              for (a, b, c), (ta, tb, tc), (na, nb, nc) in zip(fv, ft, fnn)]
    with atomic_path(path) as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")
    return path


def _pad4(b: bytes, fill: bytes = b"\x00") -> bytes:
    return b + fill * (-len(b) % 4)


def write_glb(atlas, path, name: str | None = None, tables: dict | None = None,
              engine: dict | None = None) -> Path:
    """Binary glTF 2.0 with POSITION, NORMAL, TANGENT, TEXCOORD_0 (glTF's v down) and indices.
    ``tables`` ({name: 2-D 32-bit array}) go in as more buffer views, named with ``engine``
    in ``extras.dropsim.engine`` (:mod:`dropsim.io.web`)."""
    path = Path(path)
    cv = corner_vertices(atlas)
    n = len(cv["position"])
    uv = cv["uv"].copy()
    uv[:, 1] = 1.0 - uv[:, 1]                   # glTF: v runs down from the top of the image
    arrays = [("POSITION", cv["position"].astype("<f4"), "VEC3"),
              ("NORMAL", cv["normal"].astype("<f4"), "VEC3"),
              ("TANGENT", cv["tangent"].astype("<f4"), "VEC4"),
              ("TEXCOORD_0", uv.astype("<f4"), "VEC2")]
    big = n > 65535
    idx = cv["indices"].astype("<u4" if big else "<u2").reshape(-1)
    blob, views, accessors, attrs = b"", [], [], {}
    for k, (attr, a, typ) in enumerate(arrays):
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": a.nbytes,
                      "target": 34962})
        acc = {"bufferView": k, "componentType": 5126, "count": n, "type": typ}
        if attr == "POSITION":
            acc["min"] = [float(x) for x in a.min(0)]
            acc["max"] = [float(x) for x in a.max(0)]
        accessors.append(acc)
        attrs[attr] = k
        blob += _pad4(a.tobytes())
    views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": idx.nbytes,
                  "target": 34963})
    accessors.append({"bufferView": len(views) - 1, "componentType": 5125 if big else 5123,
                      "count": int(idx.size), "type": "SCALAR"})
    blob += _pad4(idx.tobytes())
    named = {}
    for key, a in (tables or {}).items():
        a = np.ascontiguousarray(a)
        if a.dtype.itemsize != 4 or a.ndim != 2:
            raise ValueError(f"table {key!r}: need a 2-D array of 32-bit words")
        named[key] = {"bufferView": len(views), "rows": int(a.shape[0]),
                      "words": int(a.shape[1])}
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": a.nbytes})
        blob += _pad4(a.astype(a.dtype.newbyteorder("<")).tobytes())
    label = name or atlas.name
    gltf = {
        "asset": {"version": "2.0", "generator": f"dropsim {__version__}"},
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": label}],
        "meshes": [{"name": label, "primitives": [{"attributes": attrs,
                                                   "indices": len(accessors) - 1,
                                                   "material": 0, "mode": 4}]}],
        "materials": [{"name": f"{label}_water", "doubleSided": False,
                       "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0],
                                                "metallicFactor": 0.0,
                                                "roughnessFactor": 0.6}}],
        "accessors": accessors, "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
        "extras": {"dropsim": {"uv_convention": "the maps' row 0 is glTF v = 0",
                               "space": "object, metres"}},
    }
    if engine is not None or named:
        gltf["extras"]["dropsim"]["engine"] = {**(engine or {}), "tables": named}
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(glb_pack(gltf, blob))
    return path


def file_label(name) -> str:
    """A mesh's name made safe to be a file name (letters, digits, '_', '.', '-')."""
    label = re.sub(r"[^A-Za-z0-9_.\-]", "_", str(name or "mesh")).lstrip(".-")
    return label.replace("..", "_")[:64] or "mesh"


def export_mesh(atlas, out_dir, name: str | None = None) -> list[Path]:
    """Write ``NAME.obj`` and ``NAME.glb`` (name: the atlas's, made file-safe) into
    ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    label = file_label(name or atlas.name)
    return [write_obj(atlas, out / layout.mesh_file(label, "obj"), label),
            write_glb(atlas, out / layout.mesh_file(label, "glb"), label)]
