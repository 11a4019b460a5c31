"""Running a scene spec into an output folder: per-frame maps, air droplets, manifest, resume.

Per body and frame (``NAME.####.EXT``, frames counted from 1)::

    BODY_height.####.exr     float height in metres (channel Y)
    BODY_normal.####.png     tangent-space normal map (8-bit, or 16-bit), OpenGL +Y by default
    BODY_wetness.####.png    8-bit wetness
    BODY_coverage.####.png   8-bit coverage
    BODY.obj, BODY.glb       the body's mesh with the UVs the maps use (object space, metres)
    air.####.npz             air droplets (positions, radii, ids): always, small
    air.####.ply             air droplets as a PLY point cloud (outputs.ply = true)
    air.usdc                 the run as a USD stage: air droplets as a point cache, bodies as
                             meshes with their map sequences in a UsdPreviewSurface material
                             (outputs.usd = true; usd-core)
    manifest.json            scene, seed, versions, frames, per-frame mass budget and counts
    state.npz                the simulation state after the last whole frame (for --resume)

Every file is written to a temporary name and renamed; the manifest and the state are written
after all of a frame's files, so they only ever describe whole frames. ``resume=True`` continues
from the last frame in the manifest (files of later, unfinished frames are replaced), giving the
same result as an uninterrupted run.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import platform
import re
import time
import warnings
from pathlib import Path

import numpy as np

from ..physics.pool import AIR
from ..physics.shape import free_radius
from ..version import __version__
from ..base.files import atomic_path, write_exr, write_json, write_png
from ..base.safety import FileProblem, FolderLock, inside, read_json
from .state import load_state, save_state

__all__ = ["run_to_folder", "RunError", "RunWarning", "write_ply", "write_usd_points",
           "read_manifest", "listed_files", "scene_hash", "MARKER"]


class RunError(ValueError):
    """An output folder that cannot be used as asked (not empty, nothing to resume, ...)."""


class RunWarning(UserWarning):
    """Something about a run folder the user should know (files kept on --overwrite)."""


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


def write_usd_points(path, frames, fps, bodies=(), frame_dt=None):
    """The run's USD stage: air droplets as a point cache (and bodies with their maps); see
    :mod:`dropsim.io.usd`."""
    from .usd import UsdMissing, write_usd

    try:
        return write_usd(path, frames, fps, bodies, frame_dt)
    except UsdMissing as exc:
        raise RunError(str(exc)) from None


def air_droplets(scene):
    """(points (n, 3) world m, radii (n,) m of the free sphere, ids (n,)) of the scene's air
    droplets, float32 / int32: what every frame's ``air.NNNN.npz`` holds."""
    d = scene.pool.numpy(live_only=True)
    air = d["phase"] == AIR
    p = d["position"][air].astype(np.float32)
    r = free_radius(d["mass"][air], scene.water.density).astype(np.float32)
    return p, r, d["id"][air].astype(np.int32)


# ---------------------------------------------------------------------- the run folder
MARKER = ".dropsim-run"
#: files of a run folder that are not per frame
FIXED = ("manifest.json", "state.npz", "summary.json", "air.usdc", MARKER)
_FRAME_FILE = re.compile(r"^(?P<body>[A-Za-z0-9_][A-Za-z0-9_.\-]*)_(height|normal|wetness|"
                         r"coverage)\.\d{4,}\.(exr|png)$")
_MESH_FILE = re.compile(r"^(?P<body>[A-Za-z0-9_][A-Za-z0-9_.\-]*)\.(obj|glb)$")
_AIR_FILE = re.compile(r"^air\.\d{4,}\.(npz|ply)$")
_RENDER_FILE = re.compile(r"^(frame\.\d{4,}\.png|video\.mp4)$")


def scene_hash(spec) -> str:
    """SHA-256 of the scene's data without ``simulation.frames`` (a run may be extended)."""
    raw = copy.deepcopy(spec.raw)
    if isinstance(raw.get("simulation"), dict):
        raw["simulation"].pop("frames", None)
    text = json.dumps(raw, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def read_manifest(out: Path):
    """The manifest of a run folder, checked to be one; None when the folder has none."""
    p = out / "manifest.json"
    if not p.exists():
        return None
    man = read_json(p, "run manifest")
    if not isinstance(man, dict) or man.get("format") != "dropsim-run":
        raise RunError(f"{p}: not a dropsim run manifest")
    per = man.get("per_frame", [])
    if not isinstance(per, list) or not all(isinstance(r, dict) for r in per):
        raise RunError(f"{p}: per_frame must be a list of frame records; the manifest is "
                       "damaged")
    return man


def listed_files(out: Path, man) -> list[Path]:
    """Every file a manifest lists, each checked to lie inside the run folder."""
    out_files = []
    for r in (man or {}).get("per_frame", []):
        files = r.get("files", [])
        if not isinstance(files, list):
            raise RunError(f"{out / 'manifest.json'}: frame {r.get('frame')!r}: files must be "
                           "a list; the manifest is damaged")
        out_files += [inside(out, f, "manifest entry") for f in files]
    return out_files


def _marker(out: Path):
    p = out / MARKER
    if not p.exists():
        return None
    try:
        m = read_json(p, "run folder marker")
    except FileProblem:
        return {}
    return m if isinstance(m, dict) else {}


def _owned(out: Path, man, marker) -> set[Path]:
    """Files of ``out`` that dropsim wrote: the manifest's, the fixed names, per-frame files of
    the bodies the folder's marker names, temporary files, preview and render frames."""
    owned = {f for f in listed_files(out, man) if f.parent == out and (
        _FRAME_FILE.match(f.name) or _AIR_FILE.match(f.name))}
    bodies = set((marker or {}).get("bodies", []) if isinstance(marker, dict) else [])
    bodies |= {b.get("name") for b in (man or {}).get("bodies", []) if isinstance(b, dict)}
    for f in out.iterdir():
        m = _FRAME_FILE.match(f.name) or _MESH_FILE.match(f.name)
        if f.name in FIXED or _AIR_FILE.match(f.name) or (m and m["body"] in bodies) or (
                f.name.startswith(".") and f.name.endswith(".part")):
            owned.add(f)
    for sub in ("preview", "render"):
        d = out / sub
        if d.is_dir() and not d.is_symlink():
            owned |= {f for f in d.iterdir() if _RENDER_FILE.match(f.name) or (
                f.name.startswith(".") and ".tmp" in f.name)}
    return {f for f in owned if f.is_symlink() or f.is_file()}


def _foreign(out: Path, owned) -> list[str]:
    keep = []
    for f in sorted(out.rglob("*")):
        if f.name == FolderLock.NAME or f in owned or (f.is_dir() and not f.is_symlink()):
            continue
        keep.append(str(f.relative_to(out)))
    return keep


def _open_folder(out: Path, spec, overwrite: bool, resume: bool):
    """Make or check the run folder and lock it; returns (lock, manifest or None)."""
    if overwrite and resume:
        raise RunError("give --overwrite (start over) or --resume (continue), not both")
    if out.exists() and not out.is_dir():
        raise RunError(f"{out}: exists and is not a folder; choose another output folder (-o)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"{out}: cannot make the output folder ({exc.strerror or exc}); check "
                       "the parent folder's permissions or choose another -o") from None
    lock = FolderLock(out).acquire()
    try:
        entries = [f for f in out.iterdir() if f.name not in (FolderLock.NAME, MARKER)]
        man = None
        if entries:
            marker = _marker(out)
            try:
                man = read_manifest(out)
            except (RunError, FileProblem):
                if resume or marker is None:
                    raise
                man = None        # a damaged manifest in our own folder: overwrite may go on
            if not (overwrite or resume):
                raise RunError(f"{out} is not empty; pass --overwrite to replace the run in it "
                               "or --resume to continue an interrupted run")
            owned = _owned(out, man, marker) if (marker is not None or man is not None) else set()
            if marker is None and man is None:
                foreign = _foreign(out, owned)
                raise RunError(f"{out}: not a dropsim run folder, and it holds files dropsim did "
                               f"not write ({', '.join(foreign[:5])}"
                               f"{', ...' if len(foreign) > 5 else ''}); refusing to "
                               f"{'overwrite' if overwrite else 'resume'} it. Choose another "
                               "output folder (-o)")
            if overwrite:
                for f in owned:
                    f.unlink(missing_ok=True)
                for sub in ("preview", "render"):
                    d = out / sub
                    if d.is_dir() and not d.is_symlink() and not any(d.iterdir()):
                        d.rmdir()
                foreign = _foreign(out, set())
                if foreign:
                    warnings.warn(f"{out}: kept {len(foreign)} files dropsim did not write "
                                  f"({', '.join(foreign[:5])}{', ...' if len(foreign) > 5 else ''})",
                                  RunWarning, stacklevel=3)
                man = None
        elif resume:
            raise RunError(f"{out}: nothing to resume (the folder is empty); run without --resume")
        if not resume:
            write_json(out / MARKER, {"format": "dropsim-run-folder", "dropsim": __version__,
                                      "bodies": [b.name for b in spec.bodies]})
        return lock, man
    except BaseException:
        lock.release()
        raise


def _check_resumable(out: Path, man, spec, sc):
    if man is None:
        raise RunError(f"{out}: nothing to resume (no manifest.json); run without --resume")
    if not (out / "state.npz").exists():
        raise RunError(f"{out}: nothing to resume (no state.npz); run without --resume")
    diffs = []
    if man.get("scene_hash") not in (None, scene_hash(spec)):
        diffs = _differences(man.get("scene_data"), spec.raw) or ["the scene data"]
    for key, now in (("seed", spec.seed), ("capacity", spec.capacity)):
        if key in man and man[key] != now:
            diffs.append(f"{key} {man[key]!r} -> {now!r}")
    names = [b.get("name") for b in man.get("bodies", []) if isinstance(b, dict)]
    if names != [b.name for b in sc.bodies]:
        diffs.append(f"bodies {names} -> {[b.name for b in sc.bodies]}")
    if diffs:
        raise RunError(f"{out}: the run was made with another scene ({'; '.join(diffs[:6])}); "
                       "resume it with the scene it was made with, or start over with "
                       "--overwrite")


def _differences(a, b, where="", out=None, limit=6):
    """Dotted keys where two scene mappings differ (``simulation.frames`` ignored)."""
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            key = f"{where}.{k}" if where else str(k)
            if key == "simulation.frames":
                continue
            if k not in a or k not in b:
                out.append(f"{key} {'added' if k in b else 'removed'}")
            else:
                _differences(a[k], b[k], key, out, limit)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for k, (x, y) in enumerate(zip(a, b)):
            _differences(x, y, f"{where}[{k}]", out, limit)
    elif a != b:
        out.append(f"{where or 'scene'} {a!r:.40} -> {b!r:.40}")
    return out[:limit]


def run_to_folder(spec, out, *, overwrite=False, resume=False, frames=None, device=None,
                  progress=None, on_file=None):
    """Run ``spec`` writing every output to ``out``; returns (scene, manifest).

    The folder is dropsim's: it gets a marker file and, while the run lasts, a lock
    (:class:`dropsim.base.safety.FolderLock`). ``overwrite`` removes only what dropsim wrote
    there; ``resume`` checks that the scene is the one the run was made with and validates
    ``state.npz`` before loading it. Resuming a run that already has the frames asked for
    changes nothing (the manifest returned has ``"unchanged": True``).

    ``progress(frame, frames, counts)`` is called after each whole frame; ``on_file(frame,
    path)`` after each file is written (a test uses it to kill a run in the middle of a frame).
    """
    from ..maps.painter import Painter
    from .scenefile import build_scene

    out = Path(out)
    n_frames = frames or spec.frames
    existed = out.exists()
    lock, man = _open_folder(out, spec, overwrite, resume)
    try:
        try:
            sc = build_scene(spec, device=device)
        except BaseException:
            if not existed:        # leave no trace of a run that never started
                lock.release()
                (out / MARKER).unlink(missing_ok=True)
                with contextlib.suppress(OSError):
                    out.rmdir()
            raise
        painters = ({b.name: Painter.for_body(sc, b, spec.maps) for b in sc.bodies}
                    if spec.write_maps else {})
        records, start = [], 0
        if resume:
            _check_resumable(out, man, spec, sc)
            meta, arrays = load_state(out / "state.npz", sc, painters)
            st = {k: v for k, v in arrays.items() if not k.startswith("wetness.")}
            st["meta"] = meta
            try:
                sc.set_state(st)
            except (KeyError, TypeError, ValueError) as exc:
                raise FileProblem(f"{out / 'state.npz'}: the random generators' or emitters' "
                                  f"state is damaged ({type(exc).__name__}: {exc}); start over "
                                  "with --overwrite") from None
            for name, p in painters.items():
                p.wetness = arrays[f"wetness.{name}"].copy()
            records, start = meta["records"], meta["frame"]
            if start >= n_frames:
                man = dict(man)
                man["unchanged"] = True
                return sc, man
            for f in out.iterdir():   # leftovers of the interrupted frame
                if f.name.startswith(".") and f.name.endswith(".part"):
                    f.unlink()
        return sc, _run(spec, sc, painters, out, n_frames, records, start, progress, on_file)
    finally:
        lock.release()


def _run(spec, sc, painters, out, n_frames, records, start, progress, on_file):
    from .export import encode_normal_png

    frame_dt = spec.dt * spec.substeps
    manifest = {
        "format": "dropsim-run", "version": 1, "scene": spec.name, "source": spec.source,
        "scene_data": spec.raw, "scene_dir": spec.base_dir, "scene_hash": scene_hash(spec),
        "seed": spec.seed, "capacity": spec.capacity,
        "versions": _versions(), "frames_planned": n_frames, "dt": spec.dt,
        "substeps": spec.substeps, "fps": spec.fps,
        "bodies": [{"name": b.name, "resolution": b.atlas.resolution} for b in sc.bodies],
        "maps": {"normal_convention": spec.maps.normal_convention,
                 "normal_bits": spec.maps.normal_bits, "height_unit": "m",
                 "orientation": "row 0 is v = 1 (top)", "profile": spec.maps.profile},
        "outputs": {"maps": spec.write_maps, "ply": spec.write_ply, "usd": spec.write_usd},
    }
    from .meshfile import export_mesh

    if spec.write_maps:                 # the mesh with the UVs the maps use, once per run
        manifest["meshes"] = {b.name: [p.name for p in export_mesh(b.atlas, out, b.name)]
                              for b in sc.bodies}
    t0 = time.perf_counter()
    done = start

    def wrote(f, name):
        files.append(name)
        if on_file is not None:
            on_file(f, out / name)

    try:
        for f in sc.run_frames(n_frames, spec.dt, spec.substeps, start):
            try:
                sc.check_finite(f)
            except ValueError as exc:
                raise RunError(f"{exc}. Frames 1-{done} in {out} are kept") from None
            files = []
            for name, p in painters.items():
                fm = p.paint(frame_dt, copy=False)          # written out at once
                write_exr(out / f"{name}_height.{f:04d}.exr", {"Y": fm.height})
                wrote(f, f"{name}_height.{f:04d}.exr")
                encode_normal_png(out / f"{name}_normal.{f:04d}.png", fm, spec.maps)
                wrote(f, f"{name}_normal.{f:04d}.png")
                write_png(out / f"{name}_wetness.{f:04d}.png", fm.wetness, bits=8)
                wrote(f, f"{name}_wetness.{f:04d}.png")
                write_png(out / f"{name}_coverage.{f:04d}.png", fm.coverage, bits=8)
                wrote(f, f"{name}_coverage.{f:04d}.png")
            p_, r_, i_ = air_droplets(sc)
            with atomic_path(out / f"air.{f:04d}.npz") as tmp, open(tmp, "wb") as fh:
                np.savez(fh, points=p_, radii=r_, ids=i_)
            wrote(f, f"air.{f:04d}.npz")
            if spec.write_ply:
                write_ply(out / f"air.{f:04d}.ply", p_, r_, i_)
                wrote(f, f"air.{f:04d}.ply")
            c, mb = sc.counts(), sc.mass_budget()
            records.append({"frame": f, "time": sc.time, "counts": c, "mass_budget": mb,
                            "files": files, "transforms": {   # world-from-object, row-major
                                b.name: [float(x) for x in b.matrix(sc.time).reshape(-1)]
                                for b in sc.bodies}})
            manifest.update({"frames": f, "per_frame": records,
                             "wall_s": time.perf_counter() - t0})
            write_json(out / "manifest.json", manifest)
            save_state(out / "state.npz", sc, painters, f, records)
            done = f
            if progress is not None:
                progress(f, n_frames, c)
        if spec.write_usd:
            data = []
            for f in range(1, n_frames + 1):
                with np.load(inside(out, f"air.{f:04d}.npz"), allow_pickle=False) as z:
                    data.append((z["points"], z["radii"], z["ids"]))
            bodies = [(b.name, b.atlas, b.matrix) for b in sc.bodies] if spec.write_maps else []
            write_usd_points(out / "air.usdc", data, spec.fps, bodies, frame_dt)
            manifest["usd"] = "air.usdc"
            write_json(out / "manifest.json", manifest)
    except OSError as exc:
        where = exc.filename or out
        raise RunError(f"{where}: cannot write ({exc.strerror or exc}); free disk space or fix "
                       f"the folder's permissions. Frames 1-{done} are complete; continue with "
                       "--resume") from None
    return manifest
