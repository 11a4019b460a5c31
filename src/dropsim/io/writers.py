"""The output writers: one registry of what a frame (or a run) writes, used by ``dropsim
simulate`` (:mod:`dropsim.io.run`) and the viewer's "save frame maps" button alike.

A :class:`FrameOutput` is one frame's data, read once: each body's maps and the air droplets.
Per-frame writers (``FRAME_WRITERS``) turn it into files named by :mod:`dropsim.io.layout`;
``write_meshes`` writes each body's mesh once per run. Every file is written to a temporary
name and renamed (:mod:`dropsim.base.files`).

    writer   files                                    when
    maps     BODY_{height,normal,wetness,coverage}    outputs.maps (default on)
    air      air.####.npz                             always
    ply      air.####.ply                             outputs.ply
    points   BODY_points.####.npy                     a deforming body (always)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..base.files import atomic_path, write_exr, write_png
from . import layout

__all__ = ["FrameOutput", "FRAME_WRITERS", "writers_for", "write_frame", "write_meshes",
           "write_ply", "write_air_npz"]


@dataclass
class FrameOutput:
    """One frame's data: ``maps`` {body name: FrameMaps}, ``air`` (points (n, 3) world m,
    radii (n,) m, ids (n,)) and ``map_params`` (the scene's MapParams: the normal map's
    convention and depth)."""

    frame: int
    maps: dict
    air: tuple
    map_params: object
    #: {body name: (V, 3) float32 vertices at the frame, object space}: deforming bodies
    points: dict = field(default_factory=dict)


def write_ply(path, points, radii, ids):
    """Binary little-endian PLY point cloud with radius and id properties."""
    n = len(points)
    head = ("ply\nformat binary_little_endian 1.0\n"
            f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
            "property float radius\nproperty int id\nend_header\n").encode()
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "<f4"),
                             ("id", "<i4")])
    if n:
        rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
        rec["r"], rec["id"] = radii, ids
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(head + rec.tobytes())


def write_air_npz(path, points, radii, ids):
    """``air.####.npz``: points, radii, ids."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, points=points, radii=radii, ids=ids)


#: zlib level of the per-frame PNG maps: the fastest (half the time of the default, 6, for
#: files of about 5-20 KB instead of 2-8 KB at 1024^2; the same pixels)
MAP_PNG_LEVEL = 1


def _maps(folder: Path, fo: FrameOutput, done):
    from .export import encode_normal_png

    for name, fm in fo.maps.items():
        files = layout.map_files(name, fo.frame)
        write_exr(folder / files["height"], {"Y": fm.height})
        done(files["height"])
        encode_normal_png(folder / files["normal"], fm, fo.map_params, level=MAP_PNG_LEVEL)
        done(files["normal"])
        write_png(folder / files["wetness"], fm.wetness, bits=8, level=MAP_PNG_LEVEL)
        done(files["wetness"])
        write_png(folder / files["coverage"], fm.coverage, bits=8, level=MAP_PNG_LEVEL)
        done(files["coverage"])


def _air(folder: Path, fo: FrameOutput, done):
    name = layout.air_file(fo.frame, "npz")
    write_air_npz(folder / name, *fo.air)
    done(name)


def _ply(folder: Path, fo: FrameOutput, done):
    name = layout.air_file(fo.frame, "ply")
    write_ply(folder / name, *fo.air)
    done(name)


def _points(folder: Path, fo: FrameOutput, done):
    for name, pts in fo.points.items():
        fname = layout.points_file(name, fo.frame)
        with atomic_path(folder / fname) as tmp, open(tmp, "wb") as fh:
            np.save(fh, np.asarray(pts, np.float32))
        done(fname)


#: per-frame writers in the order a frame's files are written: name -> (outputs key or None
#: for always, function(folder, FrameOutput, done(name)))
FRAME_WRITERS: dict[str, tuple[str | None, Callable]] = {
    "maps": ("maps", _maps),
    "air": (None, _air),
    "ply": ("ply", _ply),
    "points": (None, _points),
}


def writers_for(outputs: dict) -> list[str]:
    """The per-frame writers that ``outputs`` ({"maps": bool, "ply": bool, ...}) turns on."""
    return [k for k, (key, _) in FRAME_WRITERS.items() if key is None or outputs.get(key)]


def write_frame(folder, fo: FrameOutput, writers, on_file=None) -> list[str]:
    """Run the named writers on one frame; returns the file names written, in order
    (``on_file(name)`` is called after each)."""
    names = []

    def done(name):
        names.append(name)
        if on_file is not None:
            on_file(name)

    for w in writers:
        FRAME_WRITERS[w][1](Path(folder), fo, done)
    return names


def write_meshes(folder, bodies) -> dict[str, list[str]]:
    """Each body's mesh with the UVs its maps use (``BODY.obj``, ``BODY.glb``); {body: names}."""
    from .meshfile import export_mesh

    return {b.name: [p.name for p in export_mesh(b.atlas, folder, b.name)] for b in bodies}
