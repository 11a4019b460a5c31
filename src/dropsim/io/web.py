"""A body for the browser package (``web/``): ``dropsim export-web`` and ``dropsim bake --web``.

One binary glTF file, ``NAME.web.glb``, that any glTF loader reads as the mesh with the maps'
UVs (the file :func:`dropsim.io.meshfile.write_glb` writes: POSITION, NORMAL, TANGENT,
TEXCOORD_0, indices), and that the package's engine reads for the tables its WGSL programs
need. The tables are extra buffer views of the same binary chunk, named in
``extras.dropsim.engine``::

    "engine": {"format": "dropsim-web-body", "version": 1,
               "resolution": R, "triangles": F, "islands": I, "area": m^2,
               "tables": {"corners": {"bufferView": k, "rows": 3F, "words": 8}, ...}}

Each table is little-endian 32-bit words, ``rows`` x ``words``, floats with the integers stored
as their bits; the layouts are the ones ``webgpu/wgsl/surface.wgsl`` states in its header
(:func:`dropsim.webgpu.surface.tables` makes them):

- ``corners`` (3 a face): object-space position (3), atlas uv (2, v up), corner normal (3);
- ``faces``: normal, T, B, shape operator, Jacobian, its pseudo-inverse, body, then per edge
  the neighbour face, its corner and the border half-edge (-1: none);
- ``hes`` (border half-edges, at least one row): face, corner, twin, the uvs of both ends and
  of the twin's, the hinge rotation;
- ``bvh_nodes`` and ``bvh_tris``: the bounding volume hierarchy ``air.wgsl`` casts the
  landing rays against (:mod:`dropsim.webgpu.bvh`'s layout);
- ``map_*``: what the maps' programs read (:func:`map_tables`), at the atlas's resolution;
- ``deform_*``: what a deforming body's update reads (:func:`dropsim.webgpu.deform.deform_tables`:
  ``deform_fixed``, ``deform_csr``, ``deform_hinge``), and ``deform_vertex``: the atlas's
  vertex of each of the file's vertices (a vertex split at a seam or a crease is one vertex of
  the atlas), with ``vertices`` (the atlas's count) and ``crease_angle`` in the info.

:func:`params_schema` is the parameters the page accepts, as the scene file names them, with
the same defaults, units and ranges (``webgpu/js/params.js`` is generated from it:
``python -m dropsim.io.web > src/dropsim/webgpu/js/params.js``).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ..emitters import Condensation, Drops, Rain, SurfaceSource, Sweat
from ..wipers import Wiper
from ..params import Environment, MapParams, Material, SurfaceParams, Water
from .meshfile import file_label, write_glb

__all__ = ["write_web_body", "map_tables", "params_schema", "params_module", "WEB_FORMAT", "WEB_VERSION"]

WEB_FORMAT, WEB_VERSION = "dropsim-web-body", 1
#: the parameter tables the page accepts, by their scene file names
SCHEMA_CLASSES = {"water": Water, "material": Material, "surface": SurfaceParams,
                  "environment": Environment, "rain": Rain, "maps": MapParams,
                  "wiper": Wiper, "source": SurfaceSource, "drops": Drops,
                  "condensation": Condensation, "sweat": Sweat}


def write_web_body(atlas, out_dir, name: str | None = None) -> Path:
    """Write ``NAME.web.glb`` for ``atlas`` into ``out_dir``; returns its path."""
    from ..physics.model import build_model
    from ..webgpu.bvh import flat_bvh
    from ..webgpu.deform import deform_tables
    from ..webgpu.surface import tables
    from .meshfile import corner_vertices

    sm = build_model([atlas], device="cpu")[0]
    t = tables(sm)
    t["bvh_nodes"], t["bvh_tris"] = flat_bvh(atlas.vertices, atlas.faces)
    t.update(map_tables(atlas))
    t.update({f"deform_{k}": v for k, v in deform_tables(atlas).items()})
    # (the file's vertices are write_glb's, corner_vertices': each one's atlas vertex)
    t["deform_vertex"] = corner_vertices(atlas)["vertex"].astype(np.int32).reshape(-1, 1)
    a = np.asarray(atlas.vertices, np.float64)[np.asarray(atlas.faces)]
    area = float(0.5 * np.linalg.norm(np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]),
                                      axis=1).sum())
    info = {"format": WEB_FORMAT, "version": WEB_VERSION,
            "resolution": int(atlas.resolution), "triangles": int(len(atlas.faces)),
            "islands": int(atlas.n_islands), "area": area,
            "vertices": int(len(atlas.vertices)),
            "crease_angle": float(atlas.settings.get("crease_angle", 60.0))}
    label = file_label(name or atlas.name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return write_glb(atlas, out / f"{label}.web.glb", label, tables=t, engine=info)


def map_tables(atlas) -> dict:
    """The tables of the page's maps (splat.wgsl, gutter_fill.wgsl, normals.wgsl), as
    :class:`dropsim.webgpu.splat.GpuSplat` and :class:`dropsim.webgpu.maps.MapPasses` upload
    them: "map_texel" (2R, R) int32 (island, then jump edge), "map_face" (F, 8), "map_he"
    (max(H, 1), 16), "map_gutter" (R, R) int32 (each gutter texel's partner, -1: none) and
    "map_G" (4R, R) float32 (the four gradient-frame planes)."""
    from ..maps.gutter import gutter_source
    from ..maps.normal import gradient_frames, gradient_planes
    from ..webgpu.splat import splat_tables

    t = splat_tables(atlas)
    G = gradient_planes(gradient_frames(atlas))
    return {"map_texel": t["texel"], "map_face": t["face"], "map_he": t["he"],
            "map_gutter": np.asarray(gutter_source(atlas), np.int32),
            "map_G": np.concatenate([np.asarray(g, np.float32) for g in G])}


def _field(f):
    md = f.metadata
    d = {"name": f.name, "doc": md.get("doc", "")}
    if "vector" in md or ("unit" in md and isinstance(f.default, tuple)):
        if f.default is None:
            d["optional"] = True              # (None: the engine's own default, e.g. an axis)
        if md.get("many"):
            d["many"] = True
        d.update(kind="vector", n=md.get("vector", 3),
                 default=None if f.default is None else list(f.default),
                 unit=md.get("vunit") or md.get("unit") or "", most=md.get("most"),
                 positive=bool(md.get("positive")),
                 lo=md.get("lo") if "vector" in md else None,
                 hi=md.get("hi") if "vector" in md else None,
                 length=md.get("length") if "vector" in md else md.get("hi"))
        return d
    if md.get("choices"):
        kind = "bool" if isinstance(md["choices"][0], bool) else "choice"
        d.update(kind=kind, choices=list(md["choices"]), default=f.default)
        return d
    whole = isinstance(f.default, int) and not isinstance(f.default, bool)
    d.update(kind="int" if whole else "number", default=f.default, unit=md["unit"],
             lo=md["lo"], hi=md["hi"], lo_open=bool(md["lo_open"]), hi_open=bool(md["hi_open"]),
             inf_ok=bool(md["inf_ok"]), auto=md.get("auto") or "")
    return d


def params_schema() -> dict:
    """{table: {"class": name, "fields": [...]}} of the parameters the browser package takes
    (every field the scene file's table has, with its default, unit and range)."""
    out = {}
    for table, cls in SCHEMA_CLASSES.items():
        fields = [_field(f) for f in dataclasses.fields(cls)
                  if not f.name.startswith("_") and ("unit" in f.metadata
                                                     or "vector" in f.metadata)]
        out[table] = {"class": cls.__name__, "fields": fields}
    return out


def disc_table() -> dict:
    """{r: maps/bridge.py's disc_plan of the liquid bridge's closing disc of radius r as
    OpenCV makes it ([[d, rows]]: widen the row runs by d, then take the rows dy whose run has
    the half-width reached)}, for every radius a pass takes (1 to MAX_PASS_RADIUS): the steps
    of morph_widen.wgsl and morph_rows.wgsl, as webgpu/maps.py's morph_steps runs them."""
    import cv2

    from ..maps.bridge import MAX_PASS_RADIUS, disc_plan

    return {r: [[int(d), [int(y) for y in rows]] for d, rows in disc_plan(
        cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))]
            for r in range(1, MAX_PASS_RADIUS + 1)}


#: how many of the wipers' streak levels params.js holds: a blade up to 1.4 m long
STREAK_LEVELS = 2048


def params_module() -> str:
    """The text of ``webgpu/js/params.js`` (an ES module of :func:`params_schema`, the
    bridge's discs, :func:`disc_table`, the strokes' erf table, maps/splat.py's
    erf_numbers, and the wipers' streak levels, maps/wipe.py's streak_levels)."""
    body = json.dumps(params_schema(), indent=1, sort_keys=True)   # (inf as JS's Infinity)
    discs = json.dumps({str(k): v for k, v in disc_table().items()})
    from ..maps.splat import erf_numbers

    erf = json.dumps([float(x) for x in erf_numbers()])
    from ..maps.wipe import STREAK_PITCH, streak_levels

    levels = json.dumps([float(x) for x in streak_levels(STREAK_LEVELS)])
    return ("// Generated by `python -m dropsim.io.web` from dropsim.params: the parameters the\n"
            "// page takes, with the scene file's names, defaults, units and ranges. Do not edit.\n"
            f"export default {body};\n"
            "// The liquid bridge's closing discs as OpenCV makes them, as maps/bridge.py's\n"
            "// disc_plan steps through them: [[d, rows]] a radius.\n"
            f"export const DISC_PLANS = {discs};\n"
            "// The wet strokes' erf table (maps/splat.py's erf_numbers, float32).\n"
            f"export const ERF_TABLE = {erf};\n"
            "// The wipers' streak levels (maps/wipe.py's streak_levels): ring k of a blade,\n"
            "// STREAK_PITCH m wide, from its inner radius.\n"
            f"export const STREAK_PITCH = {STREAK_PITCH!r};\n"
            f"export const STREAK_LEVELS = {levels};\n")


if __name__ == "__main__":                       # python -m dropsim.io.web > src/dropsim/webgpu/js/params.js
    import sys

    sys.stdout.write(params_module())
