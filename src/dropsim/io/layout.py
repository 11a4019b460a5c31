"""The run folder's layout: every file name and pattern of a run folder, in one place.

``dropsim simulate`` writes, ``render``, ``info``, ``export-mesh``, USD, the viewer's save
button and ``sweep`` read, and all of them name files through this module::

    BODY_height.####.exr     float height in metres (channel Y)
    BODY_normal.####.png     tangent-space normal map (8-bit, or 16-bit)
    BODY_wetness.####.png    8-bit wetness
    BODY_coverage.####.png   8-bit coverage
    BODY.obj, BODY.glb       the body's mesh with the UVs the maps use
    BODY_points.####.npy     a deforming body's vertices at the frame (object space)
    air.####.npz             air droplets (points, radii, ids)
    air.####.ply             air droplets as a PLY point cloud (outputs.ply)
    air.usdc                 the run as a USD stage (outputs.usd)
    manifest.json            the run's header: scene, seed, versions, bodies, maps, frames done
    frames.jsonl             one JSON record a frame (time, counts, mass budget, files,
                             transforms), appended: frame 100,000 costs what frame 10 costs
    frames.idx               little-endian uint64 byte offset of each record in frames.jsonl
                             (frame N's record is found without reading the others)
    state.npz                the simulation state at the last checkpoint (for --resume)
    summary.json             what ``dropsim simulate`` printed at the end
    .dropsim-run             the marker: this folder is dropsim's
    render/ preview/         frame.####.png and video.mp4 of ``dropsim render``

Frames are numbered from 1 and written with at least four digits.
"""

from __future__ import annotations

import re

__all__ = ["MANIFEST", "RECORDS", "INDEX", "STATE", "SUMMARY", "USD", "MARKER", "VIDEO",
           "MAP_KINDS", "FIXED", "map_file", "map_files", "air_file", "mesh_file", "points_file",
           "render_frame_file", "FRAME_FILE", "MESH_FILE", "AIR_FILE", "RENDER_FILE",
           "RENDER_DIRS", "RENDER_MARKER"]

MANIFEST = "manifest.json"
RECORDS = "frames.jsonl"
INDEX = "frames.idx"
STATE = "state.npz"
SUMMARY = "summary.json"
USD = "air.usdc"
MARKER = ".dropsim-run"
VIDEO = "video.mp4"
RENDER_DIRS = ("preview", "render")
#: the file that marks a folder of `dropsim render` output as dropsim's own
RENDER_MARKER = ".dropsim-render"

#: the per-frame maps of a body, with their file extension
MAP_KINDS = {"height": "exr", "normal": "png", "wetness": "png", "coverage": "png"}

#: files of a run folder that are not per frame
FIXED = (MANIFEST, RECORDS, INDEX, STATE, SUMMARY, USD, MARKER)

_BODY = r"(?P<body>[A-Za-z0-9_][A-Za-z0-9_.\-]*)"
FRAME_FILE = re.compile(rf"^{_BODY}_(?P<kind>height|normal|wetness|coverage|points)\."
                        r"(?P<frame>\d{4,})\.(exr|png|npy)$")
MESH_FILE = re.compile(rf"^{_BODY}\.(obj|glb)$")
AIR_FILE = re.compile(r"^air\.(?P<frame>\d{4,})\.(npz|ply)$")
RENDER_FILE = re.compile(r"^(frame\.\d{4,}\.png|video\.mp4)$")


def map_file(body: str, kind: str, frame: int) -> str:
    """``BODY_KIND.####.EXT``: one of a body's maps (``MAP_KINDS``) at a frame."""
    return f"{body}_{kind}.{int(frame):04d}.{MAP_KINDS[kind]}"


def map_files(body: str, frame: int) -> dict[str, str]:
    """{kind: file name} of every map of a body at a frame."""
    return {k: map_file(body, k, frame) for k in MAP_KINDS}


def air_file(frame: int, ext: str = "npz") -> str:
    """``air.####.npz`` (or ``.ply``): the air droplets at a frame."""
    if ext not in ("npz", "ply"):
        raise ValueError(f"air files are npz or ply, not {ext!r}")
    return f"air.{int(frame):04d}.{ext}"


def points_file(body: str, frame: int) -> str:
    """``BODY_points.####.npy``: a deforming body's vertices at a frame ((V, 3) float32, in
    the order of ``BODY.obj``'s vertices, object space: the frame's record has the
    transform)."""
    return f"{body}_points.{int(frame):04d}.npy"


def mesh_file(body: str, ext: str) -> str:
    """``BODY.obj`` / ``BODY.glb``: a body's mesh with the maps' UVs."""
    if ext not in ("obj", "glb"):
        raise ValueError(f"meshes are obj or glb, not {ext!r}")
    return f"{body}.{ext}"


def render_frame_file(frame: int) -> str:
    """``frame.####.png``: a rendered frame (under ``render/`` or ``preview/``)."""
    return f"frame.{int(frame):04d}.png"
