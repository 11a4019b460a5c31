"""Rendering a finished run folder: PNG frames, an MP4 and a contact sheet."""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .gl import RenderError, Renderer, orbit_camera
from ..base.safety import writable_target
from ..io import layout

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

    path = writable_target(path)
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
            os.replace(tmp, writable_target(path))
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


def _map_png(run, name, resolution):
    """A map PNG of a run folder: inside it, a regular file, of the body's size."""
    from ..base.files import read_png
    from ..base.safety import inside, png_header

    p = inside(run, name, "map")
    if not os.path.lexists(p):
        raise RenderError(f"{p}: missing; the run folder is incomplete: simulate it again, or "
                          "--resume it")
    w, h = png_header(p)[:2]
    if (w, h) != (resolution, resolution):
        raise RenderError(f"{p}: {w}x{h}, but the body's maps are {resolution}x{resolution}; "
                          "the run folder is damaged, simulate it again")
    return read_png(p)


def _maps(run, name, f, convention, resolution):
    files = layout.map_files(name, f)
    n, bits = _map_png(run, files["normal"], resolution)
    n = n[..., :3].astype(np.float32) / (2 ** bits - 1)
    if convention == "directx":
        n[..., 1] = 1.0 - n[..., 1]
    elif convention != "opengl":
        raise RenderError(f"the preview renderer reads OpenGL or DirectX normal maps, not "
                          f"{convention!r}")
    cov, _ = _map_png(run, files["coverage"], resolution)
    wet, _ = _map_png(run, files["wetness"], resolution)
    if n.ndim != 3 or cov.ndim != 2 or wet.ndim != 2:
        raise RenderError(f"{run}: frame {f} of {name}: the maps have the wrong channels; the run "
                          "folder is damaged, simulate it again")
    from ..base.files import read_exr
    from ..base.safety import inside, regular_file

    hp = inside(run, files["height"], "map")
    if not os.path.lexists(hp):
        raise RenderError(f"{hp}: missing (frame {f} of {name}); the run folder is incomplete: "
                          "simulate it again, or --resume it")
    height = read_exr(regular_file(hp, "height map", 1 << 30)).get("Y")
    if height is None or height.shape != (resolution, resolution) or \
            not np.isfinite(height).all():
        raise RenderError(f"{hp}: not a {resolution}x{resolution} height map of finite values "
                          "(channel Y); the run folder is damaged, simulate it again")
    return (n * 255).round().astype(np.uint8), cov.astype(np.float32) / 255, \
        wet.astype(np.float32) / 255, height


@dataclass
class RenderBody:
    """What the renderer needs of a body: its name, atlas and transform (no pool, no BVH)."""

    name: str
    atlas: object
    transform: object
    look: str = "opaque"
    color: tuple = (0.82, 0.78, 0.72)
    #: a deforming body's :class:`dropsim.deform.DeformedBody` (None: rigid)
    deform: object = None

    def matrix(self, t: float) -> np.ndarray:
        m = np.asarray(self.transform(t) if callable(self.transform) else self.transform,
                       dtype=float)
        return m if self.deform is None else m @ self.deform.pose(t)


def run_bodies(manifest) -> list[RenderBody]:
    """The bodies of a run folder's scene, as the renderer draws them."""
    from ..io.scenefile import build_bodies, parse_scene

    data = manifest.get("scene_data")
    if not isinstance(data, dict):
        raise RenderError("the run's manifest.json has no scene_data (the scene it ran); "
                          "simulate the scene again")
    name = manifest.get("scene")
    spec = parse_scene(data, base_dir=str(manifest.get("scene_dir", ".")),
                       name=name if isinstance(name, str) else "scene",
                       source=str(manifest.get("source", "")))
    from ..deform import DeformedBody

    return [RenderBody(b.name, atlas, tf, b.look, tuple(b.color),
                       None if d is None else DeformedBody(d, atlas, b.fit_rigid))
            for b, atlas, tf, d in build_bodies(spec)]


def stage_for(bodies, t: float = 0.0):
    """The floor under the bodies (at their lowest point at time t), its checker scaled to
    them, and a soft contact shadow under each opaque one."""
    from .gl import Stage

    pts, shadows = [], []
    for b in bodies:
        m = b.matrix(t)
        w = b.atlas.vertices @ m[:3, :3].T + m[:3, 3]
        pts.append(w)
        if b.look != "glass":
            c = w.mean(0)
            r = 0.5 * float(np.hypot(*np.ptp(w[:, [0, 2]], axis=0)))
            shadows.append((float(c[0]), float(c[2]), 0.8 * r, 0.55))
    p = np.concatenate(pts)
    size = float(np.ptp(p, axis=0).max())
    return Stage(kind="ground", floor_y=float(p[:, 1].min()) - 1e-3 * size,
                 period=size / 6.0, shadows=tuple(shadows))


def views_for(renderer, bodies):
    """The renderer's views of the bodies, with their looks."""
    views = {}
    for b in bodies:
        v = renderer.body(b.atlas, base_color=b.color)
        v.glass = b.look == "glass"
        views[b.name] = v
    return views


class AirTracks:
    """Air droplets frame by frame with velocities from the last frame (by id), for the
    renderer's motion-blurred streaks."""

    def __init__(self, frame_dt):
        self.dt, self.prev = frame_dt, {}

    def __call__(self, run, f):
        got = _air_of(run, f)
        if got is None:
            return None
        pts, r, ids = got
        vel = np.zeros_like(pts)
        for k, i in enumerate(ids.tolist()):
            q = self.prev.get(i)
            if q is not None:
                vel[k] = (pts[k] - q) / self.dt
        self.prev = dict(zip(ids.tolist(), pts))
        return pts, r, vel


def _timing(man, run):
    """(frame dt, normal convention, fps) of a manifest, checked."""
    dt, sub, fps = man.get("dt"), man.get("substeps"), man.get("fps", 30)
    conv = (man.get("maps") or {}).get("normal_convention") if isinstance(man.get("maps"), dict) \
        else None
    ok = all(isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) and x > 0
             for x in (dt, sub, fps))
    if not ok or not isinstance(conv, str):
        raise RenderError(f"{run}: manifest.json lacks dt, substeps, fps or maps.normal_convention; "
                          "the run folder is damaged")
    return dt * sub, conv, fps


def _air_of(run, f):
    """(points, radii, ids) of frame f's air droplets, or None."""
    from ..base.safety import inside, npz_members

    ap = inside(run, layout.air_file(f), "air droplets")
    if not ap.exists():
        return None
    m = npz_members(ap, 1 << 30)
    if "points" not in m or "radii" not in m or len(m["points"][1]) != 2 or \
            m["points"][1][1:] != (3,) or m["radii"][1] != m["points"][1][:1]:
        raise RenderError(f"{ap}: not a frame of air droplets; the run folder is damaged")
    with np.load(ap, allow_pickle=False) as z:
        pts, r = z["points"], z["radii"]
        i = z["ids"] if "ids" in z.files and z["ids"].shape == r.shape else np.arange(len(r))
    keep = np.isfinite(pts).all(axis=1) & np.isfinite(r)
    return pts[keep], r[keep], i[keep]


class RunFrames:
    """A run folder ready to render: its bodies and their views on one renderer (stage, looks),
    the camera and the air droplets' tracks; :meth:`image` draws a frame (in order, for the
    streaks' velocities)."""

    def __init__(self, run, man, size=(640, 480), samples=4, azimuth=35.0, elevation=15.0,
                 camera=None, stage=None):
        self.run = Path(run)
        self.frame_dt, self.conv, self.fps = _timing(man, self.run)
        self.bodies = run_bodies(man)
        self.renderer = Renderer(*size, samples=samples)
        self.stage = stage
        self.renderer.stage = stage_for(self.bodies) if stage is None else \
            (stage(0.0) if callable(stage) else stage)
        self.views = views_for(self.renderer, self.bodies)
        self.cam = camera or frame_camera(self.bodies, azimuth, elevation)
        self.air = AirTracks(self.frame_dt)
        self.blades = Blades(man, self.bodies)

    def image(self, f: int, layer: str = "full") -> np.ndarray:
        """Frame ``f`` as an (H, W, 3) uint8 image; ``layer="drops"``: the surface water
        alone, (H, W, 4) with alpha (:meth:`~dropsim.render.gl.Renderer.render_drops`)."""
        if callable(self.stage):                   # a stage that moves (a road under a car)
            self.renderer.stage = self.stage(f * self.frame_dt)
        for b in self.bodies:
            self.views[b.name].set_maps(*_maps(self.run, b.name, f, self.conv,
                                               b.atlas.resolution))
        t = f * self.frame_dt
        for b in self.bodies:
            if b.deform is not None:               # the surface as it is at the frame
                self.views[b.name].set_points(b.deform.object_points(t))
        posed = [(self.views[b.name], b.matrix(t)) for b in self.bodies]
        if layer == "drops":
            return self.renderer.render_drops(self.cam, posed)
        img = self.renderer.render(self.cam, posed, air=self.air(self.run, f))
        return self.blades.draw(img, self.cam, t)


class Blades:
    """The scene's wipers (from the run's scene), drawn over a frame as dark rubber blades on
    their arms, in perspective (on the glass, nearest the camera: nothing hides them)."""

    def __init__(self, man, bodies):
        from ..geometry.bvh import mesh_bvh
        from ..wipers import Wiper, wiper_frame

        self.items = []
        data = man.get("scene_data") if isinstance(man.get("scene_data"), dict) else {}
        wipers = data.get("wipers") or []
        names = [b.name for b in bodies]
        for k, kw in enumerate(wipers if isinstance(wipers, list) else []):
            try:
                w = Wiper(**kw)
                b = bodies[w.body] if isinstance(w.body, int) else bodies[names.index(w.body)]
            except (TypeError, ValueError, IndexError) as exc:
                warnings.warn(f"wipers[{k}] of the run's scene: {exc}; not drawn", RenderWarning,
                              stacklevel=2)
                continue
            mesh = mesh_bvh(b.atlas, "cpu")
            self.items.append((w, b, mesh, wiper_frame(w, b.atlas, mesh)))

    def draw(self, img, cam, t):
        if not self.items:
            return img
        import cv2

        from ..wipers import blade_points

        h, w_ = img.shape[:2]
        img = np.ascontiguousarray(img)
        focal = 0.5 * h / np.tan(np.radians(cam.fov) / 2)
        eye = np.asarray(cam.eye, float)
        for w, b, mesh, frame in self.items:
            blade, arm = blade_points(w, frame, mesh, b.atlas, t)
            m = b.matrix(t)
            for pts, width in ((arm, 0.008), (blade, 0.012)):
                world = pts @ m[:3, :3].T + m[:3, 3]
                px = cam.project(world, w_, h)
                dist = np.linalg.norm(world - eye, axis=1).mean()
                thick = int(max(1, round(width * focal / max(dist, 1e-6))))
                if not np.isfinite(px).all():
                    continue
                cv2.polylines(img, [np.round(px * 16).astype(np.int32)], False, (18, 18, 20),
                              thick, cv2.LINE_AA, shift=4)
        return img


class RenderWarning(UserWarning):
    """Something about a run folder the render does not need but the user should know."""


def check_mesh_copies(run: Path, bodies):
    """Warn (:class:`RenderWarning`) for each body's mesh copy in the run folder (BODY.obj,
    BODY.glb, for other tools) that is damaged or does not match the body: the render draws
    the body from the scene's own mesh, so it would look right while the copy is not."""
    import warnings

    from ..io.info import inspect

    for b in bodies:
        for ext in ("obj", "glb"):
            p = run / layout.mesh_file(b.name, ext)
            if not os.path.lexists(p):
                continue
            summary, problems = inspect(p)
            n = len(b.atlas.faces)
            if not problems and summary.get("faces") not in (None, n):
                problems = [f"{p}: {summary['faces']} faces, but the body has {n}"]
            for msg in problems[:1]:
                warnings.warn(f"{msg}; the render draws {b.name} from the scene's mesh, not "
                              f"from this copy (export it again: dropsim export-mesh {run})",
                              RenderWarning, stacklevel=3)


def claim_render_folder(out: Path, run: Path, overwrite: bool):
    """Make ``out`` a folder of render output, as ``simulate`` makes its run folder: an empty
    (or new) folder gets the marker (:data:`layout.RENDER_MARKER`); a folder holding an earlier
    render is refused unless ``overwrite``, which removes only the rendered frames and video;
    files dropsim did not write are never touched, and refused where the render would write
    over them. RUN/render (the default) is the run's own: an earlier render there is replaced
    without ``overwrite`` (it is the run's, made from it)."""
    own_default = out.resolve() == (run / "render").resolve() and (run / layout.MARKER).is_file()
    try:
        out.mkdir(parents=True, exist_ok=True)
        entries = [f for f in out.iterdir() if f.name != layout.RENDER_MARKER]
    except OSError as exc:
        raise RenderError(f"{out}: cannot be used as the output folder ({exc.strerror or exc}); "
                          "choose another -o") from None
    ours = (out / layout.RENDER_MARKER).is_file() or own_default
    mine = [f for f in entries if ours and layout.RENDER_FILE.match(f.name) and f.is_file()
            and not f.is_symlink()]
    foreign = sorted(f.name for f in entries if f not in mine)
    clash = [n for n in foreign if layout.RENDER_FILE.match(n)]
    if clash:
        raise RenderError(f"{out}: holds {', '.join(clash[:3])}{', ...' if len(clash) > 3 else ''}"
                          ", which dropsim did not write (no render marker); refusing to replace "
                          "them: move them away or choose another -o")
    if (foreign or (mine and not own_default)) and not overwrite:
        what = (f"an earlier render ({len(mine)} files)" if mine else
                f"files dropsim did not write ({', '.join(foreign[:3])}"
                f"{', ...' if len(foreign) > 3 else ''})")
        raise RenderError(f"{out}: holds {what}; pass --overwrite to replace the render (files "
                          "dropsim did not write are kept), or choose another -o")
    for f in mine:
        f.unlink(missing_ok=True)
    from ..base.files import write_json

    write_json(out / layout.RENDER_MARKER, {"format": "dropsim-render-folder",
                                            "run": str(run.resolve())})


def render_run(run_dir, out_dir=None, size=(640, 480), fps=None, azimuth=35.0, elevation=15.0,
               samples=4, video=True, progress=None, camera=None, overwrite=False, stage=None,
               layer="full"):
    """Render every frame of a run folder into ``out_dir`` (default RUN_DIR/render): PNG frames
    and ``video.mp4``. ``camera``: a :class:`Camera` (default: an orbit camera at ``azimuth``,
    ``elevation`` framing the bodies). ``stage``: a :class:`~dropsim.render.gl.Stage`, or a
    function of the frame's time giving one (default: a floor under the bodies).
    ``layer``: "full" (the picture), or "drops": RGBA frames of the surface water alone, alpha
    from its coverage, to composite over a render of one's own (no video: MP4 has no alpha). The folder is claimed as :func:`claim_render_folder`
    says (``overwrite`` replaces an earlier render). Returns the list of frame paths and the
    video path (or None)."""
    from ..base.files import write_png

    from ..io.run import frames_done, read_manifest

    run = Path(run_dir)
    if not run.is_dir():
        raise RenderError(f"{run}: not a folder; give a folder written by dropsim simulate")
    man = read_manifest(run)
    if man is None:
        raise RenderError(f"{run}: no manifest.json; give a folder written by dropsim simulate")
    outs = man.get("outputs", {})
    if not isinstance(outs, dict) or not outs.get("maps", True):
        raise RenderError(f"{run}: the run wrote no maps (outputs.maps = false)")
    n = frames_done(man)
    if not n:
        raise RenderError(f"{run}: the run has no finished frame to render (its manifest "
                          "counts none); run dropsim simulate (or --resume it) first")
    if layer not in ("full", "drops"):
        raise RenderError(f"layer={layer!r}: give 'full' (the picture) or 'drops' (the water "
                          "alone, RGBA)")
    if layer == "drops":
        video = False
    rf = RunFrames(run, man, size, samples, azimuth, elevation, camera, stage)
    check_mesh_copies(run, rf.bodies)
    out = Path(out_dir) if out_dir is not None else run / "render"
    claim_render_folder(out, run, overwrite)
    paths = []

    def frames():
        for f in range(1, n + 1):
            img = rf.image(f, layer)
            p = out / layout.render_frame_file(f)
            write_png(p, img, bits=8, flip=False)
            paths.append(p)
            if progress is not None:
                progress(f, n)
            yield img

    vpath = None
    if video and n:
        vpath = write_video(out / layout.VIDEO, frames(), fps or rf.fps)
    else:
        for _ in frames():
            pass
    return paths, vpath


def render_frame(run_dir, frame: int | None = None, size=(320, 180), azimuth=35.0,
                 elevation=15.0, samples=4):
    """One frame of a run folder (the last when ``frame`` is None) as an (H, W, 3) uint8
    image, at the orbit camera that frames its bodies."""
    from ..io.run import frames_done, read_manifest

    run = Path(run_dir)
    man = read_manifest(run)
    if man is None or not frames_done(man):
        raise RenderError(f"{run}: no finished frame to render")
    if not man.get("outputs", {}).get("maps", True):
        raise RenderError(f"{run}: the run wrote no maps (outputs.maps = false)")
    n = frames_done(man)
    f = n if frame is None else int(frame)
    if not 1 <= f <= n:
        raise RenderError(f"{run}: frame {f}: the run has frames 1-{n}")
    return RunFrames(run, man, size, samples, azimuth, elevation).image(f)


class Previewer:
    """Renders a run's frames while it is being simulated (``dropsim simulate --preview``):
    call it after each whole frame; ``close()`` finishes ``RUN_DIR/preview/video.mp4``."""

    def __init__(self, run_dir, size=(640, 480), azimuth=35.0, elevation=15.0):
        self.run = Path(run_dir)
        self.size, self.az, self.el = size, azimuth, elevation
        self.frames = None                    # a RunFrames once the first frame is there
        self._writer = None

    def _setup(self):
        from ..io.run import read_manifest

        self.frames = RunFrames(self.run, read_manifest(self.run), self.size, azimuth=self.az,
                                elevation=self.el)
        self.out = self.run / "preview"
        self.out.mkdir(parents=True, exist_ok=True)

    def __call__(self, f: int):
        import imageio_ffmpeg

        from ..base.files import write_png

        if self.frames is None:
            self._setup()
        img = self.frames.image(f)
        write_png(self.out / layout.render_frame_file(f), img, bits=8, flip=False)
        if self._writer is None:
            self._tmp = self.out / f".video.{os.getpid()}.tmp.mp4"
            h, w = img.shape[:2]
            self._writer = imageio_ffmpeg.write_frames(str(self._tmp), (w, h),
                                                       fps=self.frames.fps,
                                                       codec="libx264", pix_fmt_out="yuv420p",
                                                       macro_block_size=2, quality=7)
            self._writer.send(None)
        self._writer.send(np.ascontiguousarray(img))
        return img

    def close(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, writable_target(self.out / layout.VIDEO))
