"""Outputs of every built-in scene (and the demo scene), fingerprinted, to show that a refactor
changed nothing: maps byte for byte, air droplets array for array, per-frame mass budgets and
counts value for value.

    python benchmarks/layout_regression.py --record benchmarks/layout_baseline.json
    python benchmarks/layout_regression.py --check  benchmarks/layout_baseline.json

Each scene variant runs ``--frames`` frames (default 6) into a temporary run folder through
``run_to_folder``. PNG maps are hashed by their pixels (depth, shape, values: the encoder's
compression level is not an output); EXR maps and PLY files as bytes; ``air.####.npz`` by the bytes of each
array (an npz's zip headers carry a timestamp); ``manifest.json``'s per-frame records (time,
counts, mass budget, file list) are hashed as canonical JSON. ``--check`` exits 1 and names every
file or record that differs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np


def _first(*candidates):
    """The first (module, name) of ``candidates`` that imports: where this version keeps it."""
    import importlib

    for mod, name in candidates:
        try:
            return getattr(importlib.import_module(mod), name)
        except (ImportError, AttributeError):
            continue
    raise ImportError(f"none of {candidates}")


def _run_api():
    """(builtin_scene, run_to_folder, demo_scene) wherever this version of dropsim keeps them
    (io.builtins since the Model/State split, io.scenefile before it, the flat 0.1.0 layout)."""
    return (_first(("dropsim.io.builtins", "builtin_scene"), ("dropsim.io.scenefile", "builtin_scene"),
                   ("dropsim.config", "builtin_scene")),
            _first(("dropsim.io.run", "run_to_folder"), ("dropsim.run", "run_to_folder")),
            _first(("dropsim.io.builtins", "demo_scene"), ("dropsim.cli.demo", "demo_scene")))


def _specs():
    builtin_scene, _, demo_scene = _run_api()
    BUILTINS = _first(("dropsim.io.builtins", "BUILTINS"), ("dropsim.io.scenefile", "BUILTINS"),
                      ("dropsim.config", "BUILTINS"))
    for name in BUILTINS:
        for spec in builtin_scene(name):
            yield f"{name}/{spec.name}", spec
    yield "demo", demo_scene(1.0, 30.0, 256)


def fingerprint(folder: Path) -> dict:
    out = {}
    for f in sorted(folder.iterdir()):
        if f.suffix == ".png":
            import png

            w, h, rows, info = png.Reader(filename=str(f)).read()
            hp = hashlib.sha256(f"{w}x{h}x{info['planes']}@{info['bitdepth']}".encode())
            for row in rows:
                hp.update(np.asarray(row, dtype=np.uint16).tobytes())
            out[f.name] = hp.hexdigest()
        elif f.suffix in (".exr", ".ply"):
            out[f.name] = hashlib.sha256(f.read_bytes()).hexdigest()
        elif f.suffix == ".npz" and f.name.startswith("air."):
            h = hashlib.sha256()
            with np.load(f) as z:
                for k in sorted(z.files):
                    a = z[k]
                    h.update(k.encode() + str(a.dtype).encode() + str(a.shape).encode())
                    h.update(np.ascontiguousarray(a).tobytes())
            out[f.name] = h.hexdigest()
    man = json.loads((folder / "manifest.json").read_text())
    if "per_frame" in man:                      # records in the manifest (manifest version 1)
        records = man["per_frame"]
    else:                                       # frames.jsonl, one record a line
        records = [json.loads(line) for line in (folder / man["records"]).read_text().splitlines()
                   if line.strip()][: man["frames"]]
    for r in records:
        r = {k: v for k, v in r.items() if k != "transforms"}    # a record, not a result
        out[f"record.{r['frame']:04d}"] = hashlib.sha256(
            json.dumps(r, sort_keys=True).encode()).hexdigest()
    return out


def run_all(frames: int) -> dict:
    _, run_to_folder, _ = _run_api()
    result = {}
    for key, spec in _specs():
        with tempfile.TemporaryDirectory() as tmp:
            run_to_folder(spec, Path(tmp) / "run", frames=frames, device="cpu")
            result[key] = fingerprint(Path(tmp) / "run")
        print(f"{key}: {len(result[key])} fingerprints", flush=True)
    return result


def versions() -> dict:
    """The versions of the libraries whose arithmetic the fingerprints depend on (a newer Warp
    or numpy may round a kernel or a reduction differently: record the fingerprints again
    after checking that the code did not change them)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("warp-lang", "numpy", "scipy", "opencv-python-headless", "trimesh"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--record", type=Path, help="write the fingerprints to this JSON file")
    g.add_argument("--check", type=Path, help="compare with fingerprints recorded earlier")
    ap.add_argument("--frames", type=int, default=None)
    a = ap.parse_args(argv)
    if a.record:
        frames = a.frames or 6
        res = {"frames": frames, "versions": versions(), "scenes": run_all(frames)}
        a.record.write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")
        print(f"recorded {sum(map(len, res['scenes'].values()))} fingerprints in {a.record}")
        return 0
    ref = json.loads(a.check.read_text())
    have, had = versions(), ref.get("versions")
    if had != have:
        print(f"note: these fingerprints were recorded with {had or 'unrecorded versions'}; "
              f"this run has {have}: a difference may be the libraries', not the code's "
              "(check the code's against its parent's fingerprints in this environment)")
    res = run_all(a.frames or ref["frames"])
    bad = []
    for scene, fps in ref["scenes"].items():
        got = res.get(scene, {})
        for name, h in fps.items():
            if got.get(name) != h:
                bad.append(f"{scene}: {name} differs" if name in got else
                           f"{scene}: {name} missing")
        for name in set(got) - set(fps):
            bad.append(f"{scene}: {name} is new")
    for scene in set(res) - set(ref["scenes"]):
        bad.append(f"{scene}: a scene the fingerprints do not have (record them again)")
    n = sum(map(len, ref["scenes"].values()))
    print(f"| scenes | fingerprints | identical |\n|---|---|---|\n"
          f"| {len(ref['scenes'])} | {n} | {n - len(bad)} |")
    per = {}
    for b in bad:
        per[b.split(": ")[0]] = per.get(b.split(": ")[0], 0) + 1
    for scene, k in per.items():
        if scene in ref["scenes"]:
            print(f"  {scene}: {k} of {len(ref['scenes'][scene])} differ")
    for b in bad[:50]:
        print("  " + b)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
