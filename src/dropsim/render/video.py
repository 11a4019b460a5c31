"""Rendering a finished run folder: PNG frames, an MP4 and a contact sheet."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .gl import RenderError, Renderer, orbit_camera

__all__ = ["render_run", "frame_camera", "write_video", "contact_sheet_of"]


def frame_camera(bodies, azimuth=35.0, elevation=15.0, fov=35.0, margin=0.9):
    """An orbit camera that frames every body (at its transform at time 0)."""
    pts = []
    for b in bodies:
        m = b.matrix(0.0)
        pts.append(b.atlas.vertices @ m[:3, :3].T + m[:3, 3])
    p = np.concatenate(pts)
    lo, hi = p.min(0), p.max(0)
    c = (lo + hi) / 2
    r = float(np.linalg.norm(hi - lo)) / 2
    dist = margin * r / np.sin(np.radians(fov) / 2)
    return orbit_camera(c, dist, azimuth, elevation, fov)


def write_video(path, frames, fps):
    """MP4 (H.264, yuv420p) from (H, W, 3) uint8 frames, through imageio-ffmpeg; written to a
    temporary name and renamed."""
    import imageio_ffmpeg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    writer = None
    try:
        for img in frames:
            if writer is None:
                h, w = img.shape[:2]
                writer = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, codec="libx264",
                                                     pix_fmt_out="yuv420p", macro_block_size=2,
                                                     quality=7)
                writer.send(None)
            writer.send(np.ascontiguousarray(img))
        if writer is not None:
            writer.close()
            writer = None
            os.replace(tmp, path)
    finally:
        if writer is not None:
            writer.close()
        Path(tmp).unlink(missing_ok=True)
    return path


def contact_sheet_of(images, cols=3, label=None):
    """Grid of (H, W, 3) images."""
    imgs = list(images)
    h, w = imgs[0].shape[:2]
    rows = (len(imgs) + cols - 1) // cols
    sheet = np.full((rows * h, cols * w, 3), 20, np.uint8)
    for k, im in enumerate(imgs):
        r, c = divmod(k, cols)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = im
    return sheet


def _maps(run, name, f, convention):
    from ..io.files import read_png

    n, bits = read_png(run / f"{name}_normal.{f:04d}.png")
    n = n[..., :3].astype(np.float32) / (2 ** bits - 1)
    if convention == "directx":
        n[..., 1] = 1.0 - n[..., 1]
    elif convention != "opengl":
        raise RenderError(f"the preview renderer reads OpenGL or DirectX normal maps, not "
                          f"{convention!r}")
    cov, _ = read_png(run / f"{name}_coverage.{f:04d}.png")
    wet, _ = read_png(run / f"{name}_wetness.{f:04d}.png")
    return (n * 255).round().astype(np.uint8), cov.astype(np.float32) / 255, \
        wet.astype(np.float32) / 255


@dataclass
class RenderBody:
    """What the renderer needs of a body: its name, atlas and transform (no pool, no BVH)."""

    name: str
    atlas: object
    transform: object

    def matrix(self, t: float) -> np.ndarray:
        return np.asarray(self.transform(t) if callable(self.transform) else self.transform,
                          dtype=float)


def run_bodies(manifest) -> list[RenderBody]:
    """The bodies of a run folder's scene, as the renderer draws them."""
    from ..io.scenefile import build_bodies, parse_scene

    spec = parse_scene(manifest["scene_data"], base_dir=manifest.get("scene_dir", "."),
                       name=manifest["scene"], source=manifest.get("source", ""))
    return [RenderBody(b.name, atlas, tf) for b, atlas, tf in build_bodies(spec)]


def render_run(run_dir, out_dir=None, size=(640, 480), fps=None, azimuth=35.0, elevation=15.0,
               samples=4, video=True, progress=None):
    """Render every frame of a run folder into ``out_dir`` (default RUN_DIR/render): PNG frames
    and ``video.mp4``. Returns the list of frame paths and the video path (or None)."""
    from ..io.files import write_png

    run = Path(run_dir)
    mpath = run / "manifest.json"
    if not mpath.exists():
        raise RenderError(f"{run}: no manifest.json; give a folder written by dropsim simulate")
    man = json.loads(mpath.read_text())
    if not man.get("outputs", {}).get("maps", True):
        raise RenderError(f"{run}: the run wrote no maps (outputs.maps = false)")
    bodies = run_bodies(man)
    renderer = Renderer(*size, samples=samples)
    views = {b.name: renderer.body(b.atlas) for b in bodies}
    cam = frame_camera(bodies, azimuth, elevation)
    out = Path(out_dir) if out_dir is not None else run / "render"
    out.mkdir(parents=True, exist_ok=True)
    frame_dt = man["dt"] * man["substeps"]
    conv = man["maps"]["normal_convention"]
    paths = []
    n = len(man["per_frame"])

    def frames():
        for f in range(1, n + 1):
            for b in bodies:
                views[b.name].set_maps(*_maps(run, b.name, f, conv))
            air = None
            ap = run / f"air.{f:04d}.npz"
            if ap.exists():
                with np.load(ap) as z:
                    air = (z["points"], z["radii"])
            img = renderer.render(cam, [(views[b.name], b.matrix(f * frame_dt))
                                        for b in bodies], air=air)
            p = out / f"frame.{f:04d}.png"
            write_png(p, img, bits=8, flip=False)
            paths.append(p)
            if progress is not None:
                progress(f, n)
            yield img

    vpath = None
    if video and n:
        vpath = write_video(out / "video.mp4", frames(), fps or man.get("fps", 30))
    else:
        for _ in frames():
            pass
    return paths, vpath


class Previewer:
    """Renders a run's frames while it is being simulated (``dropsim simulate --preview``):
    call it after each whole frame; ``close()`` finishes ``RUN_DIR/preview/video.mp4``."""

    def __init__(self, run_dir, size=(640, 480), azimuth=35.0, elevation=15.0):
        self.run = Path(run_dir)
        self.size, self.az, self.el = size, azimuth, elevation
        self._ready = False
        self._writer = None

    def _setup(self):
        man = json.loads((self.run / "manifest.json").read_text())
        self.bodies = run_bodies(man)
        self.renderer = Renderer(*self.size)
        self.views = {b.name: self.renderer.body(b.atlas) for b in self.bodies}
        self.cam = frame_camera(self.bodies, self.az, self.el)
        self.frame_dt = man["dt"] * man["substeps"]
        self.conv = man["maps"]["normal_convention"]
        self.fps = man.get("fps", 30)
        self.out = self.run / "preview"
        self.out.mkdir(parents=True, exist_ok=True)
        self._ready = True

    def __call__(self, f: int):
        import imageio_ffmpeg

        from ..io.files import write_png

        if not self._ready:
            self._setup()
        for b in self.bodies:
            self.views[b.name].set_maps(*_maps(self.run, b.name, f, self.conv))
        air = None
        ap = self.run / f"air.{f:04d}.npz"
        if ap.exists():
            with np.load(ap) as z:
                air = (z["points"], z["radii"])
        img = self.renderer.render(self.cam, [(self.views[b.name], b.matrix(f * self.frame_dt))
                                              for b in self.bodies], air=air)
        write_png(self.out / f"frame.{f:04d}.png", img, bits=8, flip=False)
        if self._writer is None:
            self._tmp = self.out / f".video.{os.getpid()}.tmp.mp4"
            h, w = img.shape[:2]
            self._writer = imageio_ffmpeg.write_frames(str(self._tmp), (w, h), fps=self.fps,
                                                       codec="libx264", pix_fmt_out="yuv420p",
                                                       macro_block_size=2, quality=7)
            self._writer.send(None)
        self._writer.send(np.ascontiguousarray(img))
        return img

    def close(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, self.out / "video.mp4")
