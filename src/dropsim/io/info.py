"""Validate and summarise any file dropsim writes: ``inspect(path) -> (summary, problems)``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..base.safety import FileProblem, check_memory, inside, memory_limit, npz_members, png_header, read_json, \
    regular_file
from . import layout

__all__ = ["inspect"]


#: largest image ``info`` decodes (texels); dropsim never writes more than 16384 x 16384
MAX_TEXELS = 16384 * 16384


def inspect(path, all_frames: bool = False) -> tuple[dict, list[str]]:
    """Return a summary dictionary and the list of problems found (empty when valid).

    Never raises for a bad file: every problem (unreadable, damaged, too large, not a regular
    file, a path outside its run folder) is one line in the list. ``all_frames``: check every
    frame record of a long run (not only the first and last ``RECORDS_CHECKED``)."""
    p = Path(path)
    try:
        return _inspect(p, all_frames)
    except Exception as exc:  # a broken file of any kind: report it, never crash
        if isinstance(exc, ValueError):
            msg = str(exc)
            return {"path": str(p)}, [msg if msg.startswith(str(p)) else f"{p}: {msg}"]
        return {"path": str(p)}, [f"{p}: could not be read ({type(exc).__name__}: {exc})"]


def _inspect(p: Path, all_frames=False):
    if not p.exists():
        return {"path": str(p)}, [f"{p}: no such file"]
    if p.is_dir():
        if (p / layout.MANIFEST).exists():
            return _manifest(p / layout.MANIFEST, all_frames)
        if (p / "bake.json").exists():
            return _bake_json(p / "bake.json")
        return {"path": str(p)}, [f"{p}: a folder without manifest.json or bake.json; give a "
                                  "file or folder dropsim wrote"]
    regular_file(p)
    kind = p.suffix.lower()
    if p.name == layout.MANIFEST:
        return _manifest(p, all_frames)
    readers = {".npz": _npz, ".npy": _npy, ".ply": _ply, ".usd": _usd, ".usdc": _usd,
               ".usda": _usd, ".json": _bake_json, ".png": _png, ".exr": _exr, ".obj": _mesh,
               ".glb": _mesh}
    if kind not in readers:
        return {"path": str(p)}, [f"{p}: not a file type dropsim writes (.npz, .npy, .json, "
                                  ".png, .exr, .ply, .usdc, .obj, .glb)"]
    return readers[kind](p)


def _listed(folder: Path, name, lister: str, probs: list) -> Path | None:
    """The path of a file a manifest or sidecar lists, or None with the problem appended (a
    path outside the folder is never returned, a missing file is named)."""
    try:
        q = inside(folder, name, f"{lister} entry")
    except FileProblem as exc:
        probs.append(str(exc))
        return None
    if not q.exists():
        probs.append(f"{name}: listed in {'the manifest' if lister == 'manifest' else lister} "
                     "but missing")
        return None
    return q


def _check(q: Path, name: str) -> list[str]:
    """Problems of one file listed by a manifest or sidecar, each prefixed with its name."""
    _, probs = inspect(q)
    return [x if x.startswith(name) or x.startswith(str(q)) else f"{name}: {x}" for x in probs]


def _npz(p: Path):
    """An atlas, a run's state.npz, or a frame's air droplets."""
    members = npz_members(p, memory_limit() // 2)
    if {"points", "radii", "ids"} <= set(members):
        (_, ps), (_, rs), (_, is_) = members["points"], members["radii"], members["ids"]
        if len(ps) != 2 or ps[1] != 3 or rs != (ps[0],) or is_ != (ps[0],):
            return {"path": str(p), "kind": "air droplets"}, [
                "points, radii and ids do not match"]
        with np.load(p, allow_pickle=False) as z:
            pts, r, ids = z["points"], z["radii"], z["ids"]
        probs = []
        if not (np.isfinite(pts).all() and np.isfinite(r).all()):
            probs.append("NaN or infinite positions or radii")
        if (r < 0).any():
            probs.append("negative radii")
        if len(np.unique(ids)) != len(ids):
            probs.append("ids are not unique")
        return {"path": str(p), "kind": "air droplets", "count": int(len(pts))}, probs
    if "pool.phase" in members:
        with np.load(p, allow_pickle=False) as z:
            if "__meta__" not in z.files or z["__meta__"].dtype.kind != "U":
                return {"path": str(p), "kind": "run state"}, ["no __meta__ record"]
            meta = json.loads(str(z["__meta__"]))
            arrays = {k: z[k] for k in z.files if k != "__meta__"}
        if not isinstance(meta, dict):
            return {"path": str(p), "kind": "run state"}, ["__meta__ is not a mapping"]
        probs = [f"{k} has NaN or infinite values" for k, v in arrays.items()
                 if v.dtype.kind == "f" and not np.isfinite(v).all()]
        mass = arrays.get("pool.mass", np.zeros(0))
        if (mass < 0).any():
            probs.append("negative masses in the pool")
        return {"path": str(p), "kind": "run state", "frame": meta.get("frame"),
                "time": meta.get("time"), "capacity": int(len(mass))}, probs
    return _atlas(p)


def _npy(p: Path):
    """A deforming body's vertices at a frame (``BODY_points.####.npy``: (V, 3) floats,
    object space, m), checked from its header before it is read."""
    kind = "deforming body's points"
    with open(p, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            read = {(1, 0): np.lib.format.read_array_header_1_0,
                    (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            if read is None:
                return {"path": str(p), "kind": kind}, [f"{p}: an .npy of unknown format "
                                                       f"version {version}"]
            shape, _, dtype = read(fh)
        except ValueError as exc:
            return {"path": str(p), "kind": kind}, [f"{p}: not a readable .npy ({exc}); the "
                                                   "file is damaged or not an array"]
    if dtype.hasobject or dtype.kind != "f" or len(shape) != 2 or shape[1] != 3:
        return {"path": str(p), "kind": kind}, [
            f"{p}: holds {dtype} of shape {tuple(shape)}; a body's points are (V, 3) floats"]
    check_memory(f"{p}", float(np.prod(shape, dtype=np.float64)) * dtype.itemsize,
                 "it is larger than any body dropsim writes: is it the file you meant?")
    try:
        X = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        return {"path": str(p), "kind": kind}, [f"{p}: could not be read ({exc}); the file "
                                               "is damaged or truncated"]
    probs = [] if np.isfinite(X).all() else [f"{p}: NaN or infinite points"]
    return {"path": str(p), "kind": kind, "vertices": int(shape[0])}, probs


def _ply(p: Path):
    size = p.stat().st_size
    with open(p, "rb") as fh:
        head = fh.read(4096)
    if not head.startswith(b"ply\n") or b"end_header\n" not in head:
        return {"path": str(p)}, [f"{p}: not a PLY file"]
    head = head.split(b"end_header\n", 1)[0]
    counts = [ln.split()[-1] for ln in head.split(b"\n") if ln.startswith(b"element vertex")]
    if len(counts) != 1 or not counts[0].isdigit():
        return {"path": str(p)}, [f"{p}: PLY header has no vertex count"]
    n = int(counts[0])
    body = size - len(head) - len(b"end_header\n")
    probs = [] if body == n * 20 else [f"expected {n} points of 20 bytes, found {body} bytes"]
    if not probs and n:
        with open(p, "rb") as fh:
            fh.seek(size - body)
            rec = np.frombuffer(fh.read(), dtype=[("xyz", "<f4", 3), ("r", "<f4"), ("id", "<i4")])
        if not (np.isfinite(rec["xyz"]).all() and np.isfinite(rec["r"]).all()):
            probs.append("NaN or infinite positions or radii")
    return {"path": str(p), "kind": "air droplets (PLY)", "count": n}, probs


def _usd(p: Path):
    try:
        from pxr import Usd, UsdGeom
    except ImportError:
        return {"path": str(p)}, ["reading USD needs usd-core: pip install 'dropsim[usd]'"]
    from .usd import validate

    stage = Usd.Stage.Open(str(p))
    prim = stage.GetPrimAtPath("/World/air_droplets")
    if not prim:
        return {"path": str(p)}, ["no /World/air_droplets points in the stage"]
    pts = UsdGeom.Points(prim)
    times = pts.GetPointsAttr().GetTimeSamples()
    probs = [f"{p}: UsdValidation: {e}" for e in validate(p)]
    if stage.GetFramesPerSecond() != stage.GetTimeCodesPerSecond():
        probs.append(f"{p}: framesPerSecond {stage.GetFramesPerSecond():g} differs from "
                     f"timeCodesPerSecond {stage.GetTimeCodesPerSecond():g}")
    meshes = [str(q.GetPath()) for q in stage.Traverse() if q.IsA(UsdGeom.Mesh)]
    return {"path": str(p), "kind": "USD stage", "time_samples": len(times),
            "fps": stage.GetTimeCodesPerSecond(), "meshes": meshes}, probs


def _atlas(p: Path):
    from ..geometry.atlas import Atlas, AtlasError

    try:
        a = Atlas.load(p)
    except AtlasError as exc:
        return {"path": str(p)}, [str(exc)]
    probs = []
    R, F = a.resolution, len(a.faces)
    if a.tri.shape != (R, R):
        probs.append(f"triangle texture is {a.tri.shape}, expected {(R, R)}")
    if a.tri.max() >= F or a.tri.min() < -1:
        probs.append("triangle ids out of range")
    m = a.mask
    if not np.array_equal(a.island[m], a.face_island[a.tri[m]]) or (a.island[~m] != -1).any():
        probs.append("island texture disagrees with the triangles' islands")
    t = a.he_twin
    has = t >= 0
    if has.any() and not np.array_equal(t[t[has]], np.flatnonzero(has)):
        probs.append("border half-edge twins are not symmetric")
    if not np.isfinite(a.position).all() or not np.isfinite(a.jump_uv).all():
        probs.append("NaN or infinite values in position or jump textures")
    j = a.jump_uv[(a.jump_edge >= 0) & (a.jump_uv[..., 0] >= 0)]
    if j.size and ((j < -0.5) | (j > 1.5)).any():
        probs.append("partner uvs far outside [0, 1]")
    s = a.summary()
    s["path"] = str(p)
    return s, probs


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x)


#: a run's records that ``info`` checks one by one at most, at each end (``all_frames``: all)
RECORDS_CHECKED = 1000


def _records_of(p: Path, meta, probs, all_frames):
    """(number of frames, frames checked, records to check) of a run manifest; the records of a
    long run are checked at both ends only (RECORDS_CHECKED each) unless ``all_frames``."""
    from .records import FrameRecords

    if "records" not in meta:                           # dropsim 0.1.0: in the manifest
        per = meta.get("per_frame", [])
        if not isinstance(per, list) or not all(isinstance(r, dict) for r in per):
            return None
        if meta.get("frames", len(per)) != len(per):
            probs.append(f"manifest says {meta.get('frames')!r} frames but has {len(per)} "
                         "records")
        return len(per), list(range(1, len(per) + 1)), per
    recs = FrameRecords(p.parent, meta)
    n = len(recs)
    if all_frames or n <= 2 * RECORDS_CHECKED:
        return n, list(range(1, n + 1)), recs
    which = list(range(1, RECORDS_CHECKED + 1)) + list(range(n - RECORDS_CHECKED + 1, n + 1))
    return n, which, [recs.frame(k) for k in which]


def _manifest(p: Path, all_frames: bool = False):
    """A run folder: every listed file lies inside it, exists and reads; mass is conserved
    frame by frame; the state file is finite. A run of more than 2 x RECORDS_CHECKED frames
    has its first and last RECORDS_CHECKED frames checked (``all_frames``: every frame)."""
    meta = read_json(p, "run manifest")
    if not isinstance(meta, dict) or meta.get("format") != "dropsim-run":
        return {"path": str(p)}, [f"{p}: not a dropsim run manifest"]
    missing = [k for k in ("scene", "frames", "bodies", "dt", "substeps")
               if k not in meta] + ([] if "records" in meta or "per_frame" in meta
                                    else ["per_frame or records"])
    if missing:
        return {"path": str(p)}, [f"{p}: a run manifest without {', '.join(missing)}; the "
                                  "file is damaged"]
    probs = []
    got = _records_of(p, meta, probs, all_frames)
    if got is None:
        return {"path": str(p)}, [f"{p}: per_frame must be a list of frame records"]
    n, which, per = got
    bodies = meta.get("bodies", [])
    if not isinstance(bodies, list) or not all(isinstance(b, dict) for b in bodies):
        probs.append("bodies must be a list of {name, resolution}")
        bodies = []
    res = {b.get("name"): b.get("resolution") for b in bodies}
    last = {}
    for k, r in zip(which, per):
        last = r
        if r.get("frame") != k:
            probs.append("frames in the manifest are not 1, 2, ... in order")
            break
        mb = r.get("mass_budget")
        if not isinstance(mb, dict) or not all(_finite(mb.get(x)) for x in ("added", "total")):
            probs.append(f"frame {k}: mass budget missing or not finite")
        elif mb["added"] and abs(mb["total"] - mb["added"]) > 1e-6 * mb["added"]:
            probs.append(f"frame {k}: mass budget off by "
                         f"{abs(mb['total'] - mb['added']) / mb['added']:.2e}")
        files = r.get("files", [])
        if not isinstance(files, list):
            probs.append(f"frame {k}: files must be a list")
            continue
        for name in files:
            q = _listed(p.parent, name, "manifest", probs)
            if q is None:
                continue
            own = _check(q, name)
            probs += own
            body = name.rsplit("_", 1)[0]
            if q.suffix == ".png" and body in res and not own:
                w, h = png_header(q)[:2]
                if (w, h) != (res[body], res[body]):
                    probs.append(f"{name}: {w}x{h}, the body's maps are "
                                 f"{res[body]}x{res[body]}")
    meshes = meta.get("meshes", {})
    if not isinstance(meshes, dict) or not all(isinstance(v, list) for v in meshes.values()):
        probs.append("meshes must map each body to its mesh files")
        meshes = {}
    for names in meshes.values():
        for name in names:
            q = _listed(p.parent, name, "manifest", probs)
            if q is not None:
                probs += _check(q, name)
    if isinstance(meta.get("usd"), str):
        q = _listed(p.parent, meta["usd"], "manifest", probs)
        if q is not None:
            probs += _check(q, meta["usd"])
    st = p.parent / layout.STATE
    if st.exists():
        probs += _check(st, layout.STATE)
    out = {"path": str(p), "scene": meta.get("scene"), "frames": n,
           "planned": meta.get("frames_planned"), "bodies": list(res),
           "last_counts": last.get("counts") if which and which[-1] == n else None,
           "versions": meta.get("versions")}
    if "records" in meta:
        out["checkpoint"] = meta.get("checkpoint")
    if len(which) < n:
        out["frames_checked"] = (f"1-{RECORDS_CHECKED} and {n - RECORDS_CHECKED + 1}-{n} "
                                 "(--all-frames checks every frame)")
    return out, probs


def _bake_json(p: Path):
    meta = read_json(p, "JSON file")
    if not isinstance(meta, dict):
        return {"path": str(p)}, [f"{p}: not a file dropsim writes (a JSON {type(meta).__name__})"]
    probs = []
    if meta.get("format") == "dropsim-run":
        return _manifest(p)
    if "mass_budget" in meta and "steps" in meta:      # summary.json of a run
        mb = meta["mass_budget"]
        if not isinstance(mb, dict) or not all(_finite(mb.get(x)) for x in ("added", "total")):
            probs.append("mass budget missing or not finite")
        elif mb["added"] and abs(mb["total"] - mb["added"]) > 1e-6 * mb["added"]:
            probs.append("mass budget does not add up")
        return {"path": str(p), "kind": "run summary", "scene": meta.get("scene"),
                "steps": meta.get("steps"), "steps_per_s": meta.get("steps_per_s")}, probs
    if meta.get("format") != "dropsim-bake":
        return {"path": str(p)}, [f"{p}: not a dropsim bake sidecar"]
    files = meta.get("files", {})
    if not isinstance(files, dict):
        return {"path": str(p)}, [f"{p}: files must be a mapping of name to description"]
    atlas = meta.get("atlas", "atlas.npz")
    for name in list(files) + [atlas]:
        q = _listed(p.parent, name, "bake.json", probs)
        if q is None:
            continue
        if name == atlas:
            s, pr = _atlas(q)
            probs += pr
            if s.get("key") and s["key"] != meta.get("key"):
                probs.append("atlas.npz was baked with other settings than the textures")
        elif q.suffix in (".png", ".exr"):
            probs += _check(q, name)
    return {"path": str(p), "resolution": meta.get("resolution"), "v_max": meta.get("v_max"),
            "files": sorted(files), "summary": meta.get("summary", {})}, probs


def _sidecar(p: Path):
    side = p.parent / "bake.json"
    if side.exists():
        try:
            f = read_json(side, "bake sidecar").get("files", {}).get(p.name)
        except (FileProblem, AttributeError):
            return None
        return f if isinstance(f, dict) else None
    return None


def _decode_budget(p: Path, texels: int, channels: int):
    if texels > MAX_TEXELS:
        raise FileProblem(f"{p}: {texels:,} texels, more than any image dropsim writes "
                          f"({MAX_TEXELS:,}); refusing to decode it")
    check_memory(f"decoding {p}", texels * channels * 8, "this is not an image dropsim wrote")


def _png(p: Path):
    from .export import decode_sign_alpha
    from ..base.files import read_png

    w, h, _, ctype = png_header(p)
    _decode_budget(p, w * h, {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}.get(ctype, 4))
    a, bits = read_png(p)
    ch = 1 if a.ndim == 2 else a.shape[2]
    s = {"path": str(p), "width": a.shape[1], "height": a.shape[0], "bits": bits, "channels": ch}
    probs = []
    f = _sidecar(p)
    if f:
        s["kind"] = f.get("kind")
        want = {"RGB": 3, "RGBA": 4}.get(f.get("channels"))
        if want and want != ch:
            probs.append(f"{ch} channels, bake.json says {f['channels']}")
        if f.get("bits") and f["bits"] != bits:
            probs.append(f"{bits}-bit, bake.json says {f['bits']}-bit")
        if f.get("kind") == "coords" and ch == 4:
            alpha = a[..., 3] / (2 ** bits - 1)
            on = alpha > 0
            bad = (decode_sign_alpha(alpha[on]) == 0).any(axis=-1).sum()
            if bad:
                probs.append(f"{bad} texels have an alpha outside the table-1 sign bands")
            s["on_surface"] = float(on.mean())
    return s, probs


def _mesh(p: Path):
    """A mesh dropsim wrote (BODY.obj, BODY.glb): it loads, with its own UVs."""
    import warnings

    from ..geometry.load import load_mesh
    from ..geometry.mesh import MeshError

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            m = load_mesh(p)
        except MeshError as exc:
            return {"path": str(p), "kind": "mesh"}, [str(exc)]
    s = m.summary()
    probs = [f"{p}: {w.message}" for w in caught if "no UVs" in str(w.message)]
    return {"path": str(p), "kind": "mesh", "faces": s["faces"], "islands": s["islands"]}, probs


def _exr(p: Path):
    import OpenEXR

    from ..base.files import read_exr

    with OpenEXR.File(str(p), header_only=True) as f:
        (x0, y0), (x1, y1) = f.header()["dataWindow"]
    n_ch = 4
    w, h = int(x1) - int(x0) + 1, int(y1) - int(y0) + 1
    if w <= 0 or h <= 0:
        return {"path": str(p)}, [f"{p}: EXR data window {w}x{h}; the file is damaged"]
    _decode_budget(p, w * h, n_ch)
    ch = read_exr(p)
    if not ch:
        return {"path": str(p)}, [f"{p}: EXR has no channels"]
    shapes = {k: v.shape for k, v in ch.items()}
    probs = [f"channel {k} has NaN or infinite values" for k, v in ch.items()
             if not np.isfinite(v).all()]
    if len(set(shapes.values())) > 1:
        probs.append("channels differ in size")
    first = next(iter(ch.values()))
    return {"path": str(p), "width": first.shape[1], "height": first.shape[0],
            "channels": sorted(ch)}, probs
