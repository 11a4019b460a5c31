"""Running a scene spec into an output folder: per-frame maps, air droplets, manifest, resume.

Per body and frame (``NAME.####.EXT``, frames counted from 1)::

    BODY_height.####.exr     float height in metres (channel Y)
    BODY_normal.####.png     tangent-space normal map (8-bit, or 16-bit), OpenGL +Y by default
    BODY_wetness.####.png    8-bit wetness
    BODY_coverage.####.png   8-bit coverage
    air.####.npz             air droplets (positions, radii, ids): always, small
    air.####.ply             air droplets as a PLY point cloud (outputs.ply = true)
    air.usdc                 air droplets as a USD point cache (outputs.usd = true; usd-core)
    manifest.json            scene, seed, versions, frames, per-frame mass budget and counts
    state.npz                the simulation state after the last whole frame (for --resume)

Every file is written to a temporary name and renamed; the manifest and the state are written
after all of a frame's files, so they only ever describe whole frames. ``resume=True`` continues
from the last frame in the manifest (files of later, unfinished frames are replaced), giving the
same result as an uninterrupted run.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from ..physics.pool import AIR
from ..physics.shape import free_radius
from ..version import __version__
from .files import atomic_path, set_default_mode, write_exr, write_json, write_png

__all__ = ["run_to_folder", "RunError", "write_ply", "write_usd_points"]


class RunError(ValueError):
    """An output folder that cannot be used as asked (not empty, nothing to resume, ...)."""


def _versions():
    import warp

    return {"dropsim": __version__, "warp": warp.config.version, "numpy": np.__version__,
            "python": platform.python_version()}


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


def write_usd_points(path, frames, fps):
    """USD point cache: one UsdGeom.Points with time-sampled points, widths and ids."""
    try:
        from pxr import Sdf, Usd, UsdGeom, Vt
    except ImportError as exc:
        raise RunError("USD output needs usd-core: pip install 'dropsim[usd]' "
                       f"({exc})") from None
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")  # USD needs the suffix
    try:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetStartTimeCode(1)
        stage.SetEndTimeCode(max(len(frames), 1))
        stage.SetTimeCodesPerSecond(fps)
        pts = UsdGeom.Points.Define(stage, Sdf.Path("/air_droplets"))
        for k, (p, r, i) in enumerate(frames, start=1):
            pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(p, np.float32)), k)
            pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(2 * np.asarray(r, np.float32)), k)
            pts.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(np.asarray(i, np.int64)), k)
        stage.GetRootLayer().Save()
        del stage
        set_default_mode(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _air(scene):
    d = scene.pool.numpy(live_only=True)
    air = d["phase"] == AIR
    p = d["position"][air].astype(np.float32)
    r = free_radius(d["mass"][air], scene.water.density).astype(np.float32)
    return p, r, d["id"][air].astype(np.int32)


def _save_state(path, scene, painters, frame, records):
    st = scene.get_state()
    meta = st.pop("meta")
    arrays = {k: v for k, v in st.items()}
    for name, p in painters.items():
        arrays[f"wetness.{name}"] = p.wetness
    meta.update({"frame": frame, "records": records})
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)


def _load_state(path):
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["__meta__"]))
        arrays = {k: z[k] for k in z.files if k != "__meta__"}
    return meta, arrays


def run_to_folder(spec, out, *, overwrite=False, resume=False, frames=None, device=None,
                  progress=None, on_file=None):
    """Run ``spec`` writing every output to ``out``; returns (scene, manifest).

    ``progress(frame, frames, counts)`` is called after each whole frame; ``on_file(frame,
    path)`` after each file is written (a test uses it to kill a run in the middle of a frame).
    """
    from ..maps.painter import Painter
    from .export import encode_normal_png
    from .scenefile import build_scene

    out = Path(out)
    n_frames = frames or spec.frames
    if out.exists() and any(out.iterdir()) and not (overwrite or resume):
        raise RunError(f"{out} is not empty; pass --overwrite to replace its contents or "
                       "--resume to continue an interrupted run")
    if resume and not (out / "state.npz").exists():
        raise RunError(f"{out}: nothing to resume (no state.npz); run without --resume")
    if overwrite and out.exists():
        for f in out.iterdir():
            if f.is_file():
                f.unlink()
    out.mkdir(parents=True, exist_ok=True)
    sc = build_scene(spec, device=device)
    painters = ({b.name: Painter.for_body(sc, b, spec.maps) for b in sc.bodies}
                if spec.write_maps else {})
    records, start = [], 0
    if resume:
        meta, arrays = _load_state(out / "state.npz")
        st = {k: v for k, v in arrays.items() if not k.startswith("wetness.")}
        st["meta"] = meta
        sc.set_state(st)
        for name, p in painters.items():
            p.wetness = arrays[f"wetness.{name}"].copy()
        records, start = meta["records"], meta["frame"]
        for f in out.iterdir():   # leftovers of the interrupted frame
            if f.name.endswith(".part"):
                f.unlink()
    frame_dt = spec.dt * spec.substeps
    manifest = {
        "format": "dropsim-run", "version": 1, "scene": spec.name, "source": spec.source,
        "scene_data": spec.raw, "scene_dir": spec.base_dir, "seed": spec.seed,
        "versions": _versions(), "frames_planned": n_frames, "dt": spec.dt,
        "substeps": spec.substeps, "fps": spec.fps,
        "bodies": [{"name": b.name, "resolution": b.atlas.resolution} for b in sc.bodies],
        "maps": {"normal_convention": spec.maps.normal_convention,
                 "normal_bits": spec.maps.normal_bits, "height_unit": "m",
                 "orientation": "row 0 is v = 1 (top)", "profile": spec.maps.profile},
        "outputs": {"maps": spec.write_maps, "ply": spec.write_ply, "usd": spec.write_usd},
    }
    t0 = time.perf_counter()

    def wrote(f, name):
        files.append(name)
        if on_file is not None:
            on_file(f, out / name)

    for f in sc.run_frames(n_frames, spec.dt, spec.substeps, start):
        files = []
        for name, p in painters.items():
            fm = p.paint(frame_dt)
            write_exr(out / f"{name}_height.{f:04d}.exr", {"Y": fm.height})
            wrote(f, f"{name}_height.{f:04d}.exr")
            encode_normal_png(out / f"{name}_normal.{f:04d}.png", fm, spec.maps)
            wrote(f, f"{name}_normal.{f:04d}.png")
            write_png(out / f"{name}_wetness.{f:04d}.png", fm.wetness, bits=8)
            wrote(f, f"{name}_wetness.{f:04d}.png")
            write_png(out / f"{name}_coverage.{f:04d}.png", fm.coverage, bits=8)
            wrote(f, f"{name}_coverage.{f:04d}.png")
        p_, r_, i_ = _air(sc)
        with atomic_path(out / f"air.{f:04d}.npz") as tmp, open(tmp, "wb") as fh:
            np.savez(fh, points=p_, radii=r_, ids=i_)
        wrote(f, f"air.{f:04d}.npz")
        if spec.write_ply:
            write_ply(out / f"air.{f:04d}.ply", p_, r_, i_)
            wrote(f, f"air.{f:04d}.ply")
        c, mb = sc.counts(), sc.mass_budget()
        records.append({"frame": f, "time": sc.time, "counts": c, "mass_budget": mb,
                        "files": files})
        manifest.update({"frames": f, "per_frame": records,
                         "wall_s": time.perf_counter() - t0})
        write_json(out / "manifest.json", manifest)
        _save_state(out / "state.npz", sc, painters, f, records)
        if progress is not None:
            progress(f, n_frames, c)
    if spec.write_usd:
        data = []
        for f in range(1, n_frames + 1):
            with np.load(out / f"air.{f:04d}.npz") as z:
                data.append((z["points"], z["radii"], z["ids"]))
        write_usd_points(out / "air.usdc", data, spec.fps)
        manifest["usd"] = "air.usdc"
        write_json(out / "manifest.json", manifest)
    return sc, manifest
