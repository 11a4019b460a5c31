"""Frame textures (paper 3.6-3.7): height, coverage, liquid bridges, normal and wetness maps.

``Painter.for_body(scene, body).paint()`` draws every surface droplet of a body into its atlas:

1. **splat** (:mod:`.splat`, a Warp kernel, one thread per droplet): the droplet's profile over
   its contact disc, measured in metres, carried across seams;
2. **liquid bridge** (:mod:`.bridge`): blur + levels of the coverage, mixed back;
3. **normal** (:mod:`.normal`) by central differences of the height in metres, as a
   tangent-space normal in the frame T = dP/du, B towards dP/dv, N; heights across an island
   border are read from the partner island (:mod:`.gutter`), so seams do not show;
4. **wetness**: where water has been, decaying with a half-life.

A painter takes an atlas, the body's material, the water and surface parameters and the pool;
it reads nothing else of a scene. The image passes run with OpenCV/numpy (``backend="numpy"``,
fastest on a CPU) or Warp kernels (``backend="warp"``, for CUDA); a test checks that both give
the same maps.
"""

from __future__ import annotations

import time

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..backend import warp
from ..base.threads import alone, at_once, background, threads
from ..params import MapParams, Material, SurfaceParams, Water
from .bridge import bridge_numpy, bridge_warp
from .gutter import dilate, gutter_rotations, gutter_source
from .normal import (encode_normal, gradient_frames, gradient_planes, normal_stencils,
                     normals_numpy, normals_warp)
from .repaint import TiledPasses, tile_size
from .splat import Splatter, drop_shape, paint_model

wp = warp()

__all__ = ["Painter", "PaintAhead", "FrameMaps", "encode_normal", "age_wetness"]


@dataclass
class FrameMaps:
    """One body's maps for one frame, arrays [row j = v, column i = u]."""

    height: np.ndarray      # (R, R) float32, metres
    coverage: np.ndarray    # (R, R) float32 in [0, 1]
    normal: np.ndarray      # (R, R, 3) float32 unit tangent-space normals
    wetness: np.ndarray     # (R, R) float32 in [0, 1]


def age_wetness(wetness, coverage, dt_frame, half_life):
    """Wetness (in place): decays by half every ``half_life`` seconds, at least the coverage
    (None: the decay alone)."""
    if dt_frame > 0:
        wetness *= np.float32(0.5 ** (dt_frame / half_life))
    if coverage is not None:
        np.maximum(wetness, coverage, out=wetness)
    return wetness


class Painter:
    """Paints one body's droplets; keeps the per-texel frame data and the wetness map.

    ``atlas``: the body's atlas; ``pool``: the droplet pool; the body's faces are
    ``face_offset ..`` in it; ``material``, ``water``, ``surface``: what sizes a droplet.

    Between frames it keeps what it drew: a frame redraws only the tiles a droplet that moved,
    grew, appeared or left touches, before or after, and the image passes follow the change
    there (:mod:`.repaint`; ``MapParams.repaint = "all"`` redraws everything every frame, with
    the same result).
    """

    def __init__(self, atlas, pool, *, face_offset: int = 0, material: Material | None = None,
                 water: Water | None = None, surface: SurfaceParams | None = None,
                 params: MapParams | None = None, device=None):
        self.atlas = a = atlas
        self.pool = pool
        self.params = params or MapParams()
        self.device = pool.device if device is None else device
        R = a.resolution
        self.pm = paint_model(a, face_offset, self.device)
        self.shape = drop_shape(material or Material(), water or Water(),
                                surface or SurfaceParams(), self.params)
        # gutter: off-island band texels read the height at their partner texel
        self.gutter_src = gutter_source(a)
        self._gutter = gutter_rotations(a, self.gutter_src)
        self._G = gradient_planes(gradient_frames(a))
        self._wet = np.zeros((R, R), np.float32)
        self.wipes = []            # .wipe.TexelWipe: blades that clear the wetness
        self._st = None
        self._wp_cache = None
        self._wgpu = None
        self.tile = tile_size(R)
        self.splatter = Splatter(self.pm, self.shape, self.params.profile, pool.capacity,
                                 self.device, self.tile or 32)
        self._tiled = None
        if self._backend() == "numpy" and self.tile is not None:
            self._tiled = TiledPasses(R, self.tile, self.params, self._stencils(),
                                      self._gutter, a.mask)
            self._gutter = (self._tiled.g_dst, self._tiled.g_src, self._tiled.g_table,
                            self._tiled.g_which)

    @classmethod
    def for_body(cls, scene, body, params: MapParams | None = None) -> "Painter":
        """The painter of one body of a scene (a Body, its index or its name). On a scene of
        the WebGPU engine (``Scene(device="wgpu")``) the maps' "auto" backend is "wgpu"."""
        b = scene.body(body)
        params = params or MapParams()
        if getattr(scene, "engine", "warp") == "wgpu" and params.backend == "auto":
            import dataclasses

            params = dataclasses.replace(params, backend="wgpu")
        p = cls(b.atlas, scene.pool, face_offset=b.face_offset, material=b.material,
                water=scene.water, surface=scene.params, params=params, device=scene.device)
        p.wipes = [w.texel_wipe(b.atlas) for w in getattr(scene, "wipers", ())
                   if w.body == b.index]
        return p

    @property
    def wetness(self) -> np.ndarray:
        """(R, R) float32 wetness in [0, 1] (the painter's own array, gutter filled)."""
        return self._wet

    @wetness.setter
    def wetness(self, w):
        w = np.array(w, dtype=np.float32)
        if w.shape != self._wet.shape:
            raise ValueError(f"wetness of shape {w.shape}: the atlas is {self._wet.shape}")
        dst, src = self._gutter[:2]
        w.reshape(-1)[dst] = w.reshape(-1)[src]
        self._wet = w

    #: what the painter keeps of each slot between frames for the wetness strokes (the
    #: droplet's id, uv and face when it was last drawn): part of a checkpoint
    STROKE_FIELDS = ("on", "id", "uv", "face")

    def stroke_state(self) -> dict:
        """{field: array} of what each slot drew last (see ``STROKE_FIELDS``): a resumed run
        that restores it sweeps the same wetness strokes as one that never stopped."""
        if self._backend() == "wgpu":
            return self._gpu()[0].stroke_state()
        return {k: getattr(self.splatter.fp, k).numpy().copy() for k in self.STROKE_FIELDS}

    def set_stroke_state(self, st: dict):
        """Restore :meth:`stroke_state` (the images are drawn afresh at the next paint)."""
        if self._backend() == "wgpu":
            self._gpu()[0].set_stroke_state(st)
            return
        for k in self.STROKE_FIELDS:
            getattr(self.splatter.fp, k).assign(st[k])

    # ------------------------------------------------------------------ passes
    def _backend(self):
        b = self.params.backend
        if b == "auto":
            return "numpy" if self.device.is_cpu else "warp"
        return b

    def paint(self, dt_frame: float = 0.0, timings: dict | None = None,
              copy: bool = True, source=None, frame_time: float | None = None) -> FrameMaps:
        """Maps of the current state; ``dt_frame`` (s) since the last call ages the wetness.
        ``timings``, when given, gets the seconds of each pass added ("splat", "passes": bridge
        and normals, "wetness+gutter"). ``copy=False`` returns the painter's own arrays, valid
        until the next call (no copy: for a caller that writes them out at once).
        ``source``: the droplets to paint, when not the pool's droplets now: a
        :class:`~dropsim.physics.snapshot.SnapshotPool` (a frame painted while the scene steps
        the next one, :class:`PaintAhead`). ``frame_time``: the frame's time (s), for the wipers'
        pass over the wetness over the ``dt_frame`` before it (no wiping without it)."""
        if self._backend() == "wgpu":
            return self._paint_wgpu(dt_frame, timings, copy, source, frame_time)
        t0 = time.perf_counter()
        full = self.params.repaint == "all"
        hw, cw = self.splatter.update(self.pool if source is None else source, full=full)
        if timings is not None:
            wp.synchronize_device(self.device)
        t1 = time.perf_counter()
        took = {}

        def passes():
            t = time.perf_counter()
            if self._tiled is not None:
                out = self._tiled.run(hw.numpy(), cw.numpy(), self.splatter.dirty.numpy())
            elif self._backend() == "numpy":
                out = self._passes_numpy(hw.numpy(), cw.numpy())
                dilate(*out, *self._gutter)
            else:
                out = self._passes_warp(hw, cw)
                dilate(*out, *self._gutter)
            took["passes"] = time.perf_counter() - t
            return out

        def strokes():          # the wetness aged, and this frame's strokes on it
            t = time.perf_counter()
            age_wetness(self._wet, None, dt_frame, self.params.wetness_half_life)
            self._sweep()
            took["wetness+gutter"] = time.perf_counter() - t

        # side by side on a CPU (the coverage's max is taken after: a max is exact in any
        # order); a GPU's launches stay in one thread, in turn
        if self.device.is_cpu:
            (H, C, N), _ = at_once(passes, strokes)
        else:
            H, C, N = passes()
            strokes()
        t2 = time.perf_counter()
        self._wipe(dt_frame, frame_time)
        self._wet_over(C)
        took["wetness+gutter"] += time.perf_counter() - t2
        if copy:
            H, C, N = H.copy(), C.copy(), N.copy()
        fm = FrameMaps(height=H, coverage=C, normal=N,
                       wetness=self._wet.copy() if copy else self._wet)
        if timings is not None:           # (with threads, passes and wetness overlap)
            for k, v in (("splat", t1 - t0), ("passes", took["passes"]),
                         ("wetness+gutter", took["wetness+gutter"])):
                timings[k] = timings.get(k, 0.0) + v
        return fm

    def _wipe(self, dt_frame, t):
        """The wipers' blades over the wetness, over the frame of ``dt_frame`` that ends at
        time t (None: not known, no wiping)."""
        if t is None:
            return
        for w in self.wipes:
            w.apply(self._wet, t - dt_frame, t)

    def _wet_over(self, C):
        """Wetness (in place) at least the coverage, then its gutter, as for the maps."""
        np.maximum(self._wet, C, out=self._wet)
        dst, src = self._gutter[:2]
        w = self._wet.reshape(-1)
        w[dst] = np.maximum(w[dst], w[src])

    def _gpu(self):
        """The WebGPU engine's splat and passes (made at the first paint)."""
        if self._wgpu is None:
            from ..webgpu.maps import MapPasses
            from ..webgpu.splat import GpuSplat

            self._wgpu = (GpuSplat(self.atlas, self.pm.face_offset, self.shape,
                                   self.splatter.profile, self.pool.capacity),
                          MapPasses(self.atlas, self.gutter_src, self._G, self.params))
        return self._wgpu

    def _paint_wgpu(self, dt_frame, timings, copy, source, frame_time):
        """:meth:`paint` with every stage a WGSL program: the splat (drawn afresh), the
        bridge and the normals, the strokes; the gutter and the wetness's max as the other
        engines do them."""
        splat, passes = self._gpu()
        t0 = time.perf_counter()
        raw = splat.splat(self.pool if source is None else source)
        t1 = time.perf_counter()
        H, C, N = passes.run_raw(raw)
        dilate(H, C, N, *self._gutter)
        t2 = time.perf_counter()
        age_wetness(self._wet, None, dt_frame, self.params.wetness_half_life)
        splat.strokes(self._wet)
        self._wipe(dt_frame, frame_time)
        self._wet_over(C)
        t3 = time.perf_counter()
        if timings is not None:
            for k, v in (("splat", t1 - t0), ("passes", t2 - t1), ("wetness+gutter", t3 - t2)):
                timings[k] = timings.get(k, 0.0) + v
        return FrameMaps(height=H, coverage=C, normal=N,
                         wetness=self._wet.copy() if copy else self._wet)

    def _sweep(self):
        """Wet the path each moving droplet took since the last paint: a band as wide as its
        contact disc from its old to its new centre, on its island, so a fast droplet leaves
        one continuous streak rather than a bead per frame (one kernel launch over the
        strokes; :func:`.splat.sweep_strokes`). The gutter is filled after, in :meth:`paint`."""
        d = self.device
        if d.is_cpu:                               # the kernel writes the painter's array
            self.splatter.sweep(wp.array(self._wet, dtype=float, device=d, copy=False))
        else:
            w = wp.array(self._wet, dtype=float, device=d)
            self.splatter.sweep(w)
            self._wet[...] = w.numpy()

    def changed_tiles(self) -> dict:
        """How much the last :meth:`paint` redrew: tiles in all, and tiles splatted, bridged
        and differentiated again (numpy backend; the splat count on every backend)."""
        if self._tiled is not None:
            return dict(self._tiled.stats)
        if self._backend() == "wgpu":            # (drawn afresh every frame)
            n = self.splatter.dirty.size
            return {"tiles": n, "splat": n}
        d = self.splatter.dirty.numpy()
        return {"tiles": int(d.size), "splat": int((d != 0).sum())}

    def _stencils(self):
        if self._st is None:
            self._st = normal_stencils(self.atlas, self.gutter_src, self._G, self._gutter[:2])
        return self._st

    def _passes_numpy(self, H, C):
        """Whole-image passes (atlases whose resolution no tile size divides)."""
        p = self.params
        st = self._stencils()
        if p.bridge and p.bridge_radius > 0:
            H, C = bridge_numpy(H, C, p, st["gutter_dst"], st["gutter_src"], st["mask"])
        N = normals_numpy(H, st, p.normal_strength)
        return H.astype(np.float32), C.astype(np.float32), N

    def _passes_warp(self, hw, cw):
        p, a, d = self.params, self.atlas, self.device
        if self._wp_cache is None:
            R = a.resolution
            gradT = np.stack(self._G, axis=-1).reshape(R, R, 2, 2)
            self._wp_cache = {
                "on": wp.array(a.mask.astype(np.int32), dtype=wp.int32, device=d),
                "src": wp.array(self.gutter_src, dtype=wp.int32, device=d),
                "valid": wp.array((self.gutter_src >= 0).astype(np.int32), dtype=wp.int32,
                                  device=d),
                "gradT": wp.array(gradT, dtype=wp.mat22, device=d),
            }
        c = self._wp_cache
        H, C = hw, cw
        if p.bridge and p.bridge_radius > 0:
            H, C = bridge_warp(H, C, p, c["src"], c["on"], d)
        N = normals_warp(H, c["src"], c["valid"], self.pm.island, c["gradT"], p.normal_strength,
                         d)
        return np.array(H.numpy()), np.array(C.numpy()), np.array(N.numpy())


class PaintAhead:
    """A frame's maps painted in a thread of their own while the caller simulates the next
    frame (the physics and the maps on two cores).

    ``painters``: {name: :class:`Painter`}. :meth:`start` paints the frame of a
    :class:`~dropsim.physics.snapshot.PoolSnapshot` in the background, :meth:`result` waits
    for its maps; :meth:`paint` paints at once. The maps are those of painting each frame in
    turn, bit for bit: a painter sees the same frames in the same order, read from the
    snapshot instead of the pool. Threaded when every painter is on the CPU and
    :func:`~dropsim.base.threads.threads` > 1 (otherwise :meth:`start` paints at once, from the
    pool itself); the first frame is always painted at once (it compiles the kernels).
    ``tune``: try the ways now and then and keep the quickest (:data:`TRIAL`); otherwise
    every frame is painted ahead. Use as a context manager: leaving it waits for a frame
    still being painted.
    """

    #: frames each way is tried for, each in turn twice, and the frames between two trials:
    #: a frame is painted ahead, in turn, or in turn with one thread ("alone"), whichever
    #: made the frames shortest (where both the physics and the maps are mostly Python, the
    #: threads wait on each other for the interpreter and one thread is quickest); the maps
    #: are the same every way
    TRIAL, EVERY = 4, 240
    WAYS = ("ahead", "in turn", "alone")

    def __init__(self, painters: dict, threaded: bool | None = None, tune: bool = True):
        self.painters = dict(painters)
        cpu = all(p.device.is_cpu for p in self.painters.values())
        cpu = cpu and bool(self.painters)
        self.threaded = (cpu and threads() > 1) if threaded is None else bool(threaded and cpu)
        self.tune = bool(tune and self.threaded)
        self._ex = None
        self._job = None
        self._ready = None
        self._warm = False
        self._frames = 0                 # frames started
        self._last = None                # (when, way) of the last start
        self._periods = {w: [] for w in self.WAYS}
        self.way = "ahead"               # the way chosen by the last trial
        self.ways = []                   # the way each frame was started (for tests, tools)

    def _way(self) -> str:
        """The way this frame goes, and the time since the last start given to the last
        frame's way (that interval is its frame: its paint, beside or after the next step)."""
        now = time.perf_counter()
        if self._last is not None:
            self._periods[self._last[1]].append(now - self._last[0])
        k = self._frames % self.EVERY
        self._frames += 1
        trial = 2 * len(self.WAYS) * self.TRIAL
        if self.tune and k < trial:
            way = self.WAYS[(k // self.TRIAL) % len(self.WAYS)]
        else:
            if self.tune and k == trial:
                med = {w: float(np.median(v[1:])) for w, v in self._periods.items() if len(v) > 1}
                if len(med) == len(self.WAYS):
                    self.way = min(med, key=med.get)
                for v in self._periods.values():
                    v.clear()
            way = self.way
        self._last = (now, way)
        self.ways.append(way)
        return way

    def paint(self, snap, dt_frame: float, copy: bool = True) -> dict:
        """{name: FrameMaps} of the frame ``snap`` holds (which must be the pool's state now
        unless threaded), painted now (a frame outside the timing of the two ways)."""
        self._last = None
        return self._paint(snap, dt_frame, copy)

    def _paint(self, snap, dt_frame, copy):
        src = snap.as_pool() if self.threaded else None
        out = {name: p.paint(dt_frame, copy=copy, source=src,
                          frame_time=getattr(snap, "time", None))
               for name, p in self.painters.items()}
        self._warm = True
        return out

    def start(self, snap, dt_frame: float, copy: bool = True):
        """Start painting the frame of ``snap``; :meth:`result` gives its maps. The scene may
        step on at once (the maps read the snapshot, not the pool)."""
        if self._job is not None or self._ready is not None:
            raise RuntimeError("PaintAhead.start: the frame before is not collected")
        way = self._way() if self.threaded and self._warm else "in turn"
        if way == "in turn":
            self._ready = self._paint(snap, dt_frame, copy)
            return
        if way == "alone":
            with alone():
                self._ready = self._paint(snap, dt_frame, copy)
            return
        if self._ex is None:
            self._ex = ThreadPoolExecutor(max_workers=1, thread_name_prefix="dropsim-maps",
                                          initializer=background)
        self._job = self._ex.submit(self._paint, snap, dt_frame, copy)

    def result(self) -> dict:
        """The maps of the frame :meth:`start` began (waits for them; an error in painting is
        raised here)."""
        if self._ready is not None:
            out, self._ready = self._ready, None
            return out
        if self._job is None:
            raise RuntimeError("PaintAhead.result: no frame was started")
        job, self._job = self._job, None
        return job.result()

    def close(self):
        """Wait for a frame still being painted (its maps are dropped); end the thread."""
        job, self._job, self._ready = self._job, None, None
        if job is not None:
            try:
                job.result()
            except BaseException:       # noqa: BLE001 (the caller is leaving on its own error)
                pass
        if self._ex is not None:
            self._ex.shutdown(wait=True)
            self._ex = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
