"""Vendor the viewer's front-end libraries into the package (a build step).

``dropsim view`` serves three.js from ``src/dropsim/viewer/static/vendor/`` so that it works
offline and ``pip install`` alone is enough. This script installs the versions pinned in
``frontend/package-lock.json`` with ``npm ci`` (integrity-checked by npm) and copies the files
the page imports, with three's licence, into the package. ``setup.py`` runs it before every
build; run it by hand after an editable install (``pip install -e .``):

    python tools/vendor_frontend.py

It does nothing when the vendored files already match the lock file.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FRONTEND = ROOT / "frontend"
VENDOR = ROOT / "src" / "dropsim" / "viewer" / "static" / "vendor"

# (package, files inside it) that the page imports
FILES = {"three": ["build/three.module.js", "build/three.core.js", "build/three.webgpu.js",
                   "build/three.tsl.js",
                   "examples/jsm/controls/OrbitControls.js",
                   "examples/jsm/environments/RoomEnvironment.js", "LICENSE"]}


def locked() -> dict:
    """{package: version} pinned in frontend/package-lock.json."""
    lock = json.loads((FRONTEND / "package-lock.json").read_text())
    return {name: lock["packages"][f"node_modules/{name}"]["version"] for name in FILES}


def stamp() -> dict:
    p = VENDOR / "versions.json"
    return json.loads(p.read_text()) if p.exists() else {}


def vendor(quiet: bool = False) -> Path:
    """Make VENDOR match the lock file; returns VENDOR. RuntimeError when npm is missing or
    fails (the message says what to do)."""
    want = locked()
    if stamp() == want and all((VENDOR / n / f).exists() for n, fs in FILES.items() for f in fs):
        return VENDOR
    have = {}
    for name in FILES:
        pj = FRONTEND / "node_modules" / name / "package.json"
        have[name] = json.loads(pj.read_text())["version"] if pj.exists() else None
    if have != want:
        npm = shutil.which("npm")
        if npm is None:
            raise RuntimeError("building dropsim's viewer needs npm (Node.js) to fetch "
                               f"{', '.join(f'{k}@{v}' for k, v in want.items())} from the npm "
                               "registry: install Node.js, or build on a machine that has it")
        r = subprocess.run([npm, "ci", "--ignore-scripts", "--no-audit", "--no-fund",
                            "--loglevel=error"], cwd=FRONTEND, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"npm ci in {FRONTEND} failed: {(r.stderr or r.stdout)[-500:]}")
    for name, files in FILES.items():
        for f in files:
            src = FRONTEND / "node_modules" / name / f
            dst = VENDOR / name / f
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
    (VENDOR / "versions.json").write_text(json.dumps(want, indent=1) + "\n")
    if not quiet:
        print(f"vendored {want} into {VENDOR}")
    return VENDOR


if __name__ == "__main__":
    try:
        vendor()
    except RuntimeError as exc:
        sys.exit(str(exc))
