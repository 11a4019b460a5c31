"""Validate and summarise any file dropsim writes: ``inspect(path) -> (summary, problems)``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["inspect"]


def inspect(path) -> tuple[dict, list[str]]:
    """Return a summary dictionary and the list of problems found (empty when valid)."""
    p = Path(path)
    if not p.exists():
        return {"path": str(p)}, [f"{p}: no such file"]
    if p.is_dir():
        if (p / "manifest.json").exists():
            return _manifest(p / "manifest.json")
        if (p / "bake.json").exists():
            return _bake_json(p / "bake.json")
        return {"path": str(p)}, [f"{p}: a folder without bake.json; give a file dropsim wrote"]
    kind = p.suffix.lower()
    try:
        if kind == ".npz":
            return _npz(p)
        if kind == ".ply":
            return _ply(p)
        if kind in (".usd", ".usdc", ".usda"):
            return _usd(p)
        if kind == ".json":
            return _bake_json(p)
        if kind == ".png":
            return _png(p)
        if kind == ".exr":
            return _exr(p)
    except Exception as exc:  # a broken file: report it, do not crash
        return {"path": str(p)}, [f"{p}: could not be read ({type(exc).__name__}: {exc})"]
    return {"path": str(p)}, [f"{p}: not a file type dropsim writes (.npz, .json, .png, .exr, "
                              ".ply, .usdc)"]


def _npz(p: Path):
    """An atlas, a run's state.npz, or a frame's air droplets."""
    with np.load(p, allow_pickle=False) as z:
        files = set(z.files)
        if "points" in files and "radii" in files and "ids" in files:
            pts, r, ids = z["points"], z["radii"], z["ids"]
            probs = []
            if pts.ndim != 2 or pts.shape[1:] != (3,) or len(r) != len(pts) or len(ids) != len(pts):
                probs.append("points, radii and ids do not match")
            if not (np.isfinite(pts).all() and np.isfinite(r).all()):
                probs.append("NaN or infinite positions or radii")
            if len(np.unique(ids)) != len(ids):
                probs.append("ids are not unique")
            return {"path": str(p), "kind": "air droplets", "count": int(len(pts))}, probs
        if "pool.phase" in files:
            meta = json.loads(str(z["__meta__"]))
            probs = []
            mass = z["pool.mass"]
            if not np.isfinite(mass).all() or (mass < 0).any():
                probs.append("negative or NaN masses in the pool")
            return {"path": str(p), "kind": "run state", "frame": meta.get("frame"),
                    "time": meta.get("time"), "capacity": int(len(mass))}, probs
    return _atlas(p)


def _ply(p: Path):
    raw = p.read_bytes()
    if not raw.startswith(b"ply\n") or b"end_header\n" not in raw:
        return {"path": str(p)}, [f"{p}: not a PLY file"]
    head, body = raw.split(b"end_header\n", 1)
    n = int([ln for ln in head.split(b"\n") if ln.startswith(b"element vertex")][0].split()[-1])
    probs = [] if len(body) == n * 20 else [f"expected {n} points of 20 bytes, found {len(body)} bytes"]
    return {"path": str(p), "kind": "air droplets (PLY)", "count": n}, probs


def _usd(p: Path):
    try:
        from pxr import Usd, UsdGeom
    except ImportError:
        return {"path": str(p)}, ["reading USD needs usd-core: pip install 'dropsim[usd]'"]
    stage = Usd.Stage.Open(str(p))
    prim = stage.GetPrimAtPath("/air_droplets")
    if not prim:
        return {"path": str(p)}, ["no /air_droplets points in the stage"]
    pts = UsdGeom.Points(prim)
    times = pts.GetPointsAttr().GetTimeSamples()
    return {"path": str(p), "kind": "USD point cache", "time_samples": len(times),
            "fps": stage.GetTimeCodesPerSecond()}, []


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


def _manifest(p: Path):
    """A run folder: every listed file exists and reads, mass is conserved frame by frame."""
    meta = json.loads(p.read_text())
    probs = []
    per = meta.get("per_frame", [])
    if [r["frame"] for r in per] != list(range(1, len(per) + 1)):
        probs.append("frames in the manifest are not 1, 2, ... in order")
    for r in per:
        mb = r["mass_budget"]
        if mb["added"] and abs(mb["total"] - mb["added"]) > 1e-6 * mb["added"]:
            probs.append(f"frame {r['frame']}: mass budget off by "
                         f"{abs(mb['total'] - mb['added']) / mb['added']:.2e}")
        for name in r["files"]:
            q = p.parent / name
            if not q.exists():
                probs.append(f"{name}: listed in the manifest but missing")
            elif q.suffix in (".png", ".exr"):
                probs += [f"{name}: {x}" for x in (_png(q) if q.suffix == ".png" else _exr(q))[1]]
    last = per[-1] if per else {}
    return {"path": str(p), "scene": meta.get("scene"), "frames": len(per),
            "planned": meta.get("frames_planned"), "bodies": [b["name"] for b in
                                                             meta.get("bodies", [])],
            "last_counts": last.get("counts"), "versions": meta.get("versions")}, probs


def _bake_json(p: Path):
    meta = json.loads(p.read_text())
    probs = []
    if meta.get("format") == "dropsim-run":
        return _manifest(p)
    if "mass_budget" in meta and "steps" in meta:      # summary.json of a run
        mb = meta["mass_budget"]
        if mb.get("added") and abs(mb["total"] - mb["added"]) > 1e-6 * mb["added"]:
            probs.append("mass budget does not add up")
        return {"path": str(p), "kind": "run summary", "scene": meta.get("scene"),
                "steps": meta.get("steps"), "steps_per_s": meta.get("steps_per_s")}, probs
    if meta.get("format") != "dropsim-bake":
        return {"path": str(p)}, [f"{p}: not a dropsim bake sidecar"]
    for name in list(meta.get("files", {})) + [meta.get("atlas", "atlas.npz")]:
        if not (p.parent / name).exists():
            probs.append(f"{name}: listed in bake.json but missing")
    a = p.parent / meta.get("atlas", "atlas.npz")
    if a.exists():
        s, pr = _atlas(a)
        probs += pr
        if s.get("key") and s["key"] != meta.get("key"):
            probs.append("atlas.npz was baked with other settings than the textures")
    for name, f in meta.get("files", {}).items():
        q = p.parent / name
        if q.exists():
            probs += [f"{name}: {x}" for x in _png(q)[1]] if q.suffix == ".png" else []
            probs += [f"{name}: {x}" for x in _exr(q)[1]] if q.suffix == ".exr" else []
    return {"path": str(p), "resolution": meta.get("resolution"), "v_max": meta.get("v_max"),
            "files": sorted(meta.get("files", {})), "summary": meta.get("summary", {})}, probs


def _sidecar(p: Path):
    side = p.parent / "bake.json"
    if side.exists():
        try:
            return json.loads(side.read_text()).get("files", {}).get(p.name)
        except json.JSONDecodeError:
            return None
    return None


def _png(p: Path):
    from .export import decode_sign_alpha
    from .files import read_png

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


def _exr(p: Path):
    from .files import read_exr

    ch = read_exr(p)
    shapes = {k: v.shape for k, v in ch.items()}
    probs = [f"channel {k} has NaN or infinite values" for k, v in ch.items() if not np.isfinite(v).all()]
    if len(set(shapes.values())) > 1:
        probs.append("channels differ in size")
    first = next(iter(ch.values()))
    return {"path": str(p), "width": first.shape[1], "height": first.shape[0],
            "channels": sorted(ch)}, probs
