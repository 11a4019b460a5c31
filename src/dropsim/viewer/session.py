"""The live simulation behind ``dropsim view``: a scene, its painters, the controls a page may
change, and each frame encoded for the wire. No networking here (see :mod:`.server`).

Every change a client asks for goes through :meth:`LiveSim.apply`, which validates it with
the same parameter classes as scene files (their messages name the problem) and raises
:class:`CommandError` for anything else; nothing is changed when it raises.

The wire format of a frame (:meth:`LiveSim.frame_message`) is one binary WebSocket message:
a little-endian uint32 header length, the header (UTF-8 JSON) and the payloads it points to
by ``[offset, length]`` (bytes after the header): per body a normal-map PNG (tangent space,
OpenGL convention, row 0 at v = 1 like every image) and a data PNG (R wetness, G coverage,
B height / ``height_scale``), and the air droplets as float32 (x, y, z, radius) in world
metres.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import struct
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np

from dataclasses import dataclass

from ..emitters import Rain
from ..geometry.transforms import rigid
from ..io.run import air_droplets
from ..params import (Environment, MapParams, Material, ParameterError, SurfaceParams, check,
                      is_number, param, short, vector)

__all__ = ["LiveSim", "LiveTransform", "CommandError", "pack", "unpack", "BAKED", "LIVE_MAPS"]

MAX_AIR_SENT = 20000          # air droplets streamed per frame at most (the largest)
GUARD_HIGH = 0.7              # pool fraction in use above which rain and trails scale back
GUARD_LOW = 0.35              # and below which they come back
GUARD_STOP = 0.85             # above which both stop until the pool empties
MAX_SAVES = 200               # saves (maps zips, scene files) a viewer session may write
MAX_SAVE_BYTES = 2 << 30      # and their bytes in all
BAKED = ("jump", "position", "islands", "force")        # textures a page may ask for
LIVE_MAPS = ("height", "normal", "wetness", "coverage")  # streamed every frame
DROP_RADIUS = 2.5e-3          # m: a clicked droplet's default radius (a hemisphere's)


class CommandError(ValueError):
    """A client's message that cannot be carried out (the message says why)."""


def pack(header: dict, blobs=()) -> bytes:
    """uint32 header length + JSON header + payloads (see the module docstring)."""
    h = json.dumps(header, separators=(",", ":"), allow_nan=False).encode()
    return struct.pack("<I", len(h)) + h + b"".join(blobs)


def unpack(data: bytes):
    """(header, payload bytes) of a :func:`pack` message."""
    (n,) = struct.unpack_from("<I", data)
    return json.loads(data[4:4 + n]), data[4 + n:]


def _png(img: np.ndarray) -> bytes:
    """PNG bytes of a (R, R[, 3]) uint8 array whose row 0 is v = 0 (flipped: images put v = 1
    at the top)."""
    import cv2

    a = np.ascontiguousarray(img[::-1])
    if a.ndim == 3:
        a = np.ascontiguousarray(a[..., ::-1])            # OpenCV writes BGR
    ok, buf = cv2.imencode(".png", a, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def _u8(x):
    return np.clip(np.asarray(x, np.float32) * 255.0 + 0.5, 0, 255).astype(np.uint8)


class LiveTransform:
    """A body's transform under the page's controls: its scene-file placement ``base`` (4x4),
    then a tilt (degrees about the world x and z axes, about the body's origin), then a spin
    about the world y axis through the origin at ``omega`` rad/s. The settings in force apply
    at every time (so the step's finite differences never see a jump); a change of spin keeps
    the angle reached."""

    def __init__(self, base: np.ndarray):
        self.base = np.asarray(base, float).copy()
        self.tilt = (0.0, 0.0)
        self.omega = 0.0
        self._phase, self._t0 = 0.0, 0.0
        self._tilt_R = np.eye(3)

    def set_tilt(self, x_deg: float, z_deg: float):
        from ..geometry.transforms import euler_matrix

        self.tilt = (float(x_deg), float(z_deg))
        self._tilt_R = euler_matrix(self.tilt, "xz")

    def set_spin(self, omega: float, t: float):
        self._phase = self.angle(t)
        self.omega, self._t0 = float(omega), float(t)

    def angle(self, t: float) -> float:
        return self._phase + self.omega * (float(t) - self._t0)

    def rotation(self, t: float) -> np.ndarray:
        c, s = math.cos(self.angle(t)), math.sin(self.angle(t))
        Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        return Ry @ self._tilt_R @ self.base[:3, :3]

    def __call__(self, t: float) -> np.ndarray:
        T = self.base.copy()
        T[:3, :3] = self.rotation(t)
        return T

    def angular(self, t: float):
        return np.array([0.0, self.omega, 0.0]), np.zeros(3)

    def scene_rotate(self) -> list:
        """Euler degrees (extrinsic x-y-z, as scene files take them) of the tilted rotation at
        spin angle 0: what a scene file needs to start where this starts."""
        from ..geometry.transforms import euler_angles

        R = self._tilt_R @ self.base[:3, :3]
        return [float(x) for x in euler_angles(R)]


def _number(v, what, lo, hi):
    """A number for a command that is not a scene field (a clicked droplet's uv and radius)."""
    if not is_number(v) or not math.isfinite(v):
        raise CommandError(f"{what}={short(v)}: must be a finite number")
    if not lo <= v <= hi:
        raise CommandError(f"{what}={short(v)}: must be in [{lo:g}, {hi:g}]")
    return float(v)


def _vector(v, what, n, most):
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise CommandError(f"{what}={short(v)}: must be a list of {n} numbers")
    return tuple(_number(x, f"{what}[{i}]", -most, most) for i, x in enumerate(v))


@dataclass(frozen=True)
class ViewControls:
    """The viewer's own controls, which no scene-file key holds (validated like them)."""

    tilt: tuple = vector((0.0, 0.0), 2, "body tilt about the world x and z axes", unit="deg",
                         lo=-180.0, hi=180.0)
    spin: float = param(0.0, "rad/s", -50.0, 50.0, "body spin about the world y axis")


#: control name -> the dataclass field it sets (and is validated by: one declaration, one
#: validator, the scene file's messages); rain 0 turns the rain off
CONTROLS = {
    "rain": (Rain, "intensity"),
    "wind": (Environment, "wind"),
    "tilt": (ViewControls, "tilt"),
    "spin": (ViewControls, "spin"),
    "mu_kinetic": (Material, "mu_kinetic"),
    "contact_angle": (Material, "contact_angle"),
    "advancing_angle": (Material, "advancing_angle"),
    "receding_angle": (Material, "receding_angle"),
    "trail_subdivision": (SurfaceParams, "trail_subdivision"),
    "bridge_radius": (MapParams, "bridge_radius"),
}


def _field(key):
    cls, name = CONTROLS[key]
    return next(f for f in dataclasses.fields(cls) if f.name == name)


def control_limits(key) -> dict:
    """What a page needs to draw a control: its text, unit and range (a vector's per number)."""
    f = _field(key)
    md = f.metadata
    lo, hi = md.get("lo"), md.get("hi")
    if "vector" in md and lo is None:
        b = md.get("most") or md.get("length")
        lo, hi = (-b, b) if b is not None else (None, None)
    elif "vector" not in md and isinstance(f.default, tuple):      # a length-bounded 3-vector
        lo, hi = -hi, hi
    if key == "rain":
        lo = 0.0
    return {"doc": md.get("doc", ""), "unit": md.get("unit") or md.get("vunit") or "",
            "lo": lo, "hi": hi, "n": md.get("vector", 3) if isinstance(f.default, tuple) else 1}


def _validated(key, value):
    """``value`` checked by the field of ``key`` alone (CommandError with the field's message);
    rules between fields (receding <= advancing) are checked when the change is made."""
    cls, name = CONTROLS[key]
    if key == "rain" and is_number(value) and value == 0:
        return 0.0
    probe = copy.copy(_DEFAULTS[cls])
    object.__setattr__(probe, name, value)
    try:
        check(probe)
    except ParameterError as exc:
        raise CommandError(str(exc)) from None
    v = getattr(probe, name)
    return list(v) if isinstance(v, tuple) else v


_DEFAULTS = {cls: cls() for cls, _ in CONTROLS.values()}


class LiveSim:
    """One scene running under a page's controls (not thread-safe: one thread drives it)."""

    def __init__(self, spec, *, resolution: int | None = 512, device=None, out_dir=None):
        self.spec0 = copy.deepcopy(spec)
        self.resolution = resolution
        self.device = device
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.saved: dict[str, Path] = {}          # download name -> file this server wrote
        self._texture_cache: dict = {}
        self.reset()

    # ------------------------------------------------------------------ building
    def reset(self):
        """Start over from the scene as given, keeping the controls' current values."""
        from ..io.scenefile import build_scene
        from ..maps.painter import Painter

        spec = copy.deepcopy(self.spec0)
        if self.resolution:
            for b in spec.bodies:
                b.resolution = min(b.resolution, int(self.resolution))
        self.spec = spec
        sc = build_scene(spec, device=self.device)
        self.transforms = []
        for b, bs in zip(sc.bodies, spec.bodies):
            if bs.keyframes or (bs.velocity is not None and any(bs.velocity)):
                self.transforms.append(None)          # keyframed or moving: not tilted here
                continue
            base = rigid(bs.translate, bs.rotate)
            lt = LiveTransform(base)
            if bs.angular_velocity is not None:
                w = np.asarray(bs.angular_velocity, float)
                if np.allclose(w[[0, 2]], 0.0):
                    lt.set_spin(w[1], 0.0)
                else:                                 # a spin about another axis: keep it
                    self.transforms.append(None)
                    continue
            b.transform = lt
            self.transforms.append(lt)
        self.scene = sc
        self._snap = None
        self.painters = [Painter.for_body(sc, b, spec.maps) for b in sc.bodies]
        self._rain = [e for e in sc.emitters if type(e).__name__ == "Rain"]
        self._rain_off = False
        self.guard, self.guard_note = 1.0, None     # the pool guard (see _guard_pool)
        self._used = 0.0
        self._params0 = sc.params
        self.frame = 0
        self.wall_per_frame = 0.0
        self._last_maps = [None] * len(sc.bodies)
        if hasattr(self, "controls"):
            keep = self.controls
            self.controls = self._initial_controls()
            for k, v in keep.items():
                if v != self.controls[k]:
                    self.set(k, v)
        else:
            self.controls = self._initial_controls()
        self.paint(0.0)

    def _initial_controls(self) -> dict:
        sc = self.scene
        m = sc.bodies[0].material if sc.bodies else Material()
        rain = self._rain[0].intensity if self._rain else 0.0
        lt = next((t for t in self.transforms if t is not None), None)
        return {"rain": rain, "wind": list(sc.environment.wind),
                "tilt": list(lt.tilt) if lt else [0.0, 0.0],
                "spin": lt.omega if lt else 0.0, "mu_kinetic": m.mu_kinetic,
                "contact_angle": m.contact_angle, "advancing_angle": m.advancing_angle,
                "receding_angle": m.receding_angle,
                "trail_subdivision": sc.params.trail_subdivision,
                "bridge_radius": self.spec.maps.bridge_radius}

    @property
    def frame_dt(self) -> float:
        return self.spec.dt * self.spec.substeps

    # ------------------------------------------------------------------ controls
    def set(self, key: str, value):
        """Change one control (validated by its field; nothing changes when it raises
        CommandError)."""
        if not isinstance(key, str) or key not in CONTROLS:
            raise CommandError(f"unknown control {short(key)}; the controls are: "
                               f"{', '.join(CONTROLS)}")
        v = _validated(key, value)
        sc = self.scene
        try:
            if key == "rain":
                if not self._rain:
                    if v > 0:
                        raise CommandError("this scene has no rain emitter; add a "
                                           "[[emitters]] of type 'rain' to its scene file")
                else:
                    self._rain_at(v)
            elif key == "wind":
                sc.control.set_wind(v)
            elif key == "tilt":
                self._movable()
                for t in self.transforms:
                    if t is not None:
                        t.set_tilt(*v)
            elif key == "spin":
                self._movable()
                for t in self.transforms:
                    if t is not None:
                        t.set_spin(v, sc.time)
            elif key in ("mu_kinetic", "contact_angle", "advancing_angle", "receding_angle"):
                new = [dataclasses.replace(b.material, **{key: v}) for b in sc.bodies]
                for b, m in zip(sc.bodies, new):
                    sc.set_material(b, m)
                self._new_painters()
            elif key == "trail_subdivision":
                sc.params = dataclasses.replace(sc.params, trail_subdivision=v)
            elif key == "bridge_radius":
                self.spec.maps = dataclasses.replace(self.spec.maps, bridge_radius=v)
                self._new_painters()
        except ParameterError as exc:
            raise CommandError(str(exc)) from None
        self.controls[key] = v
        if self.guard < 1.0 and key in ("rain", "trail_subdivision"):
            self._apply_guard(self.guard, self._used)       # the guard's scale still holds
        return v

    def _movable(self):
        if not any(t is not None for t in self.transforms):
            raise CommandError("no body here can be tilted or spun (keyframed bodies, and "
                               "bodies spinning about an axis other than y, keep their motion)")
        for i, t in enumerate(self.transforms):
            if t is not None:
                self.scene.control.moved(i)   # a turning body reaches further: the kill plane

    def _rain_at(self, v: float):
        """The user's rain ``v`` (mm/h; 0: off) through the pool guard's scale."""
        if v <= 0 or self.guard > 0:
            self._set_rain(v * self.guard if v > 0 else v)
        else:
            self._set_rain(0.0)                     # stopped by the guard, not by the user
            self._rain_off = False

    def _set_rain(self, v: float):
        sc = self.scene
        if v <= 0:
            sc.emitters = [e for e in sc.emitters if e not in self._rain]
            self._rain_off = True
            return
        new = []
        for e in self._rain:
            n = dataclasses.replace(e, intensity=v)
            n.bind(sc)
            n.emitted, n.emitted_mass = e.emitted, e.emitted_mass
            new.append(n)
        others = [e for e in sc.emitters if e not in self._rain]
        self._rain = new
        sc.emitters = others + new
        sc.check_emitters(self.spec.dt)
        self._rain_off = False

    def _new_painters(self):
        from ..maps.painter import Painter

        sc = self.scene
        wet = [p.wetness for p in self.painters]
        self.painters = [Painter.for_body(sc, b, self.spec.maps) for b in sc.bodies]
        for p, w in zip(self.painters, wet):
            p.wetness = w

    # ------------------------------------------------------------------ commands
    def add_drop(self, body, uv, radius=DROP_RADIUS):
        """A droplet at ``uv`` on ``body`` (index), at rest; returns its slot."""
        sc = self.scene
        if isinstance(body, bool) or not isinstance(body, int) or not 0 <= body < len(sc.bodies):
            raise CommandError(f"body={short(body)}: must be a body index in "
                               f"[0, {len(sc.bodies) - 1}]")
        uv = _vector(uv, "uv", 2, 1.0)
        if not all(0.0 <= x <= 1.0 for x in uv):
            raise CommandError(f"uv={list(uv)}: must be in [0, 1]")
        r = _number(radius, "radius", 1e-4, 0.02)
        m = 1000.0 * 2.0 / 3.0 * math.pi * r ** 3
        try:
            slot = sc.add_droplets(body, np.array([uv]), np.array([m]))
            self._snap = None
        except ValueError as exc:
            raise CommandError(f"uv={list(uv)} on body {body}: {exc}") from None
        return int(np.asarray(slot).reshape(-1)[0])

    def step_frame(self):
        """One frame of the scene (its substeps, through the scene's one frame loop) and its
        maps; the pool is read once for the frame (finite check, stats, air droplets)."""
        t0 = time.perf_counter()
        sc = self.scene
        self.frame = next(sc.run_frames(self.frame + 1, self.spec.dt, self.spec.substeps,
                                        start=self.frame))
        self._snap = sc.snapshot()
        sc.check_finite(self.frame, self._snap)
        self._guard_pool()
        self.paint(self.frame_dt)
        dt = time.perf_counter() - t0
        self.wall_per_frame = dt if self.wall_per_frame == 0 else 0.8 * self.wall_per_frame + 0.2 * dt

    def _guard_pool(self):
        """Keep the simulation running whatever the controls say: when the droplets fill more
        than :data:`GUARD_HIGH` of the pool (or would in two frames at this rate), the rain and
        the trail shedding are halved, a frame at a time, down to 1/64 (fewer trail droplets a
        shedding too); above :data:`GUARD_STOP` (now or in two frames) both stop. They come back, doubling a frame,
        once the pool empties below :data:`GUARD_LOW`. ``guard_note`` says so on the page; the
        controls keep the values the user chose."""
        free = self._snap.counts()["free"]
        used = 1.0 - free / max(self.spec.capacity, 1)
        grew, self._used = used - self._used, used
        g = self.guard
        ahead = used + 2 * max(grew, 0.0)          # where two more frames like this one lead
        if ahead > GUARD_STOP:
            g = 0.0
        elif ahead > GUARD_HIGH:
            g = g / 2 if g > 1 / 64 else g
        elif used < GUARD_LOW and g < 1.0:
            g = 1 / 64 if g == 0 else min(1.0, g * 2)
        if g != self.guard:
            self._apply_guard(g, used)

    def _apply_guard(self, g: float, used: float):
        sc = self.scene
        self.guard = g
        if self._rain:
            with warnings.catch_warnings():        # (the aim warning was given when set)
                warnings.simplefilter("ignore")
                self._rain_at(float(self.controls["rain"]))
        halvings = 0 if g >= 1 else (7 if g == 0 else round(math.log2(1 / g)))
        p = self._params0
        sc.params = dataclasses.replace(
            sc.params, trail_spacing=min(p.trail_spacing * 2 ** halvings, 100.0),
            trail_subdivision=max(0, int(self.controls["trail_subdivision"]) - halvings),
            trail_speed=p.trail_speed if g > 0 else 1e3)
        self.guard_note = None if g == 1.0 else (
            f"the droplet pool is {used:.0%} full: rain and trail shedding "
            + ("stopped" if g == 0 else f"run at {g:.3g} of the controls' rate")
            + " until it empties (raise capacity in the scene file for more)")

    def snapshot(self):
        """The pool as of now, read once until something changes it."""
        if self._snap is None:
            self._snap = self.scene.snapshot()
        return self._snap

    def paint(self, dt_frame: float):
        self._last_maps = [p.paint(dt_frame, frame_time=self.scene.time) for p in self.painters]

    # ------------------------------------------------------------------ wire
    def stats(self) -> dict:
        sc = self.scene
        snap = self.snapshot()
        c, mb = snap.counts(), snap.mass_budget(sc.added_mass)
        return {"frame": self.frame, "time": sc.time, "counts": c,
                "mass_g": {k: v * 1e3 for k, v in mb.items()
                           if k in ("surface", "trails", "air", "lost", "evaporated", "film",
                                    "added")},
                "sim_fps": (1.0 / self.wall_per_frame) if self.wall_per_frame > 0 else None,
                "guard": {"scale": self.guard, "note": self.guard_note}}

    def frame_message(self, paused: bool = False) -> bytes:
        sc = self.scene
        blobs, off = [], 0

        def add(b: bytes):
            nonlocal off
            blobs.append(b)
            off += len(b)
            return [off - len(b), len(b)]

        bodies = []
        for b, fm in zip(sc.bodies, self._last_maps):
            hmax = float(max(fm.height.max(), 1e-4))
            nrm = _u8(fm.normal * 0.5 + 0.5)
            data = np.stack([_u8(fm.wetness), _u8(fm.coverage), _u8(fm.height / hmax)], -1)
            bodies.append({"matrix": [float(x) for x in b.matrix(sc.time).T.reshape(-1)],
                           "normal": add(_png(nrm)), "data": add(_png(data)),
                           "height_scale": hmax})
            if b.deformation is not None:          # its surface as it is, vertex by vertex
                rows = 3 * b.face_offset + self._render_corners(b)
                s = sc.model.surface
                bodies[-1]["points"] = add(s.corner_pos.numpy()[rows].astype("<f4").tobytes())
                bodies[-1]["normals"] = add(s.corner_nrm.numpy()[rows].astype("<f4").tobytes())
        pos, rad, _ = air_droplets(sc, self.snapshot())
        if len(pos) > MAX_AIR_SENT:
            keep = np.argsort(-rad)[:MAX_AIR_SENT]
            pos, rad = pos[keep], rad[keep]
        arr = np.concatenate([pos, rad[:, None]], 1).astype("<f4") if len(pos) else \
            np.zeros((0, 4), "<f4")
        header = {"type": "frame", "paused": paused, "stats": self.stats(), "bodies": bodies,
                  "air": {"count": int(len(arr)), "data": add(arr.tobytes())}}
        return pack(header, blobs)

    def hello(self) -> dict:
        sc = self.scene
        return {"type": "hello", "scene": self.spec.name, "fps": self.spec.fps,
                "frame_dt": self.frame_dt,
                "bodies": [{"index": b.index, "name": b.name, "resolution": b.atlas.resolution,
                            "look": bs.look, "color": list(bs.color),
                            "movable": t is not None}
                           for b, bs, t in zip(sc.bodies, self.spec.bodies, self.transforms)],
                "controls": self.controls,
                "limits": {k: control_limits(k) for k in CONTROLS},
                "textures": {"baked": list(BAKED), "live": list(LIVE_MAPS)}}

    def _render_corners(self, b):
        """The face corner each render vertex of body ``b``'s mesh message is taken from."""
        cache = self.__dict__.setdefault("_corners", {})
        if b.index not in cache:
            from ..io.meshfile import corner_vertices

            cache[b.index] = corner_vertices(b.atlas)["corner"]
        return cache[b.index]

    def mesh_message(self, body: int) -> bytes:
        """The body's render mesh (object space): float32 position, normal, tangent (xyzw),
        uv (v up) and uint32 indices."""
        from ..io.meshfile import corner_vertices

        b = self.scene.bodies[body]
        cv = corner_vertices(b.atlas)
        blobs, header, off = [], {"type": "mesh", "body": body}, 0
        for k, dt in (("position", "<f4"), ("normal", "<f4"), ("tangent", "<f4"), ("uv", "<f4"),
                      ("indices", "<u4")):
            a = np.ascontiguousarray(cv[k].astype(dt)).tobytes()
            header[k] = [off, len(a)]
            blobs.append(a)
            off += len(a)
        return pack(header, blobs)

    def texture_png(self, body: int, name: str) -> bytes:
        """A baked texture (``BAKED``) or a current frame map (``LIVE_MAPS``) of a body, as
        PNG (row 0 at v = 1)."""
        sc = self.scene
        if isinstance(body, bool) or not isinstance(body, int) or not 0 <= body < len(sc.bodies):
            raise CommandError(f"body={short(body)}: must be a body index in "
                               f"[0, {len(sc.bodies) - 1}]")
        if name not in BAKED + LIVE_MAPS:
            raise CommandError(f"texture {name!r}: choose from {', '.join(BAKED + LIVE_MAPS)}")
        b = sc.bodies[body]
        a = b.atlas
        if name in LIVE_MAPS:
            fm = self._last_maps[body]
            x = {"height": fm.height / max(float(fm.height.max()), 1e-4),
                 "normal": fm.normal * 0.5 + 0.5, "wetness": fm.wetness,
                 "coverage": fm.coverage}[name]
            return _png(_u8(x))
        if name == "force":                   # depends on the tilt: not cached
            from ..physics.forces import force_field

            R = b.matrix(sc.time)[:3, :3]
            env = sc.environment
            F = force_field(a, R.T @ np.asarray(env.gravity), R.T @ np.asarray(env.wind))
            fmax = float(np.abs(F).max()) or 1.0
            return _png(_u8(np.where(a.mask[..., None], 0.5 + 0.5 * F / fmax, 0.0)))
        key = (body, name)
        if key not in self._texture_cache:
            from ..io.export import encode_coords, encode_jump, island_colours

            if name == "jump":
                img = _u8(encode_jump(a))
            elif name == "position":
                img = _u8(encode_coords(a.position, a.mask, a.v_max)[..., :3])
            else:
                col = island_colours(a.n_islands).astype(np.uint8)
                img = np.where(a.mask[..., None], col[np.maximum(a.island, 0)], 0).astype(np.uint8)
            self._texture_cache[key] = _png(img)
        return self._texture_cache[key]

    # ------------------------------------------------------------------ saving
    def _out(self) -> Path:
        if self.out_dir is None:
            raise CommandError("this viewer was started without an output folder")
        if len(self.saved) >= MAX_SAVES:
            raise CommandError(f"this viewer has saved {len(self.saved)} files, the most one "
                               "session may; restart dropsim view to save more")
        used = sum(p.stat().st_size for p in self.saved.values() if p.is_file())
        if used >= MAX_SAVE_BYTES:
            raise CommandError(f"this viewer's saves hold {used / 2**30:.1f} GiB, the most one "
                               "session may; restart dropsim view to save more")
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CommandError(f"cannot save: the output folder {self.out_dir} cannot be made "
                               f"({exc.strerror or exc}; is it a file?)") from None
        if not self.out_dir.is_dir():
            raise CommandError(f"cannot save: {self.out_dir} is not a folder")
        return self.out_dir

    def _unique(self, stem: str, suffix: str) -> Path:
        out = self._out()
        p = out / f"{stem}{suffix}"
        k = 1
        while os.path.lexists(p):      # (a dangling link is taken too: never written through)
            p = out / f"{stem}-{k}{suffix}"
            k += 1
        return p

    def save_maps(self) -> str:
        """Write the current frame's maps (height EXR, normal/wetness/coverage PNG, as
        ``dropsim simulate`` writes them), the meshes with their UVs and the air droplets into
        one zip in the output folder; returns its download name."""
        import tempfile

        from ..base.files import atomic_path
        from ..io.writers import FrameOutput, write_frame, write_meshes

        sc = self.scene
        dest = self._unique(f"{self.spec.name}-frame{self.frame:05d}-maps", ".zip")
        with tempfile.TemporaryDirectory() as tmp:
            t = Path(tmp)
            f = self.frame
            fo = FrameOutput(f, {b.name: fm for b, fm in zip(sc.bodies, self._last_maps)},
                             air_droplets(sc, self.snapshot()), self.spec.maps)
            write_frame(t, fo, ["maps", "air"])        # as a run's frames hold them
            write_meshes(t, sc.bodies)
            (t / "frame.json").write_text(json.dumps({"frame": f, **self.stats(),
                                                      "controls": self.controls}, indent=1))
            with atomic_path(dest) as part, zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
                for p in sorted(t.iterdir()):
                    z.write(p, p.name)
        self.saved[dest.name] = dest
        return dest.name

    def scene_data(self) -> dict:
        """The scene as given, with the controls' current values written in: a scene file's
        table (loads back with ``dropsim simulate``)."""
        data = copy.deepcopy(self.spec0.raw)
        c = self.controls
        env = data.setdefault("environment", {})
        env["wind"] = [float(x) for x in c["wind"]]
        sim = data.setdefault("simulation", {})
        sim.setdefault("surface", {})["trail_subdivision"] = int(c["trail_subdivision"])
        data.setdefault("maps", {})["bridge_radius"] = float(c["bridge_radius"])
        for e in data.get("emitters", []):
            if e.get("type") == "rain" and c["rain"] > 0:
                e["intensity"] = float(c["rain"])
        if c["rain"] <= 0:
            data["emitters"] = [e for e in data.get("emitters", []) if e.get("type") != "rain"]
        for bd, b, t in zip(data.get("bodies", []), self.scene.bodies, self.transforms):
            mat = bd.setdefault("material", {})
            mat.update({"mu_kinetic": float(b.material.mu_kinetic),
                        "contact_angle": float(b.material.contact_angle),
                        "advancing_angle": float(b.material.advancing_angle),
                        "receding_angle": float(b.material.receding_angle)})
            if t is not None:
                bd["rotate"] = t.scene_rotate()
                if t.omega:
                    bd["angular_velocity"] = [0.0, float(t.omega), 0.0]
                else:
                    bd.pop("angular_velocity", None)
        return data

    def save_scene(self) -> str:
        """The scene with the current controls as a TOML file in the output folder; returns
        its download name."""
        from ..base.files import atomic_path
        from ..io.scenefile import scene_toml

        dest = self._unique(f"{self.spec.name}-frame{self.frame:05d}", ".toml")
        text = scene_toml(self.scene_data(), self.spec0.base_dir,
                          f"written by dropsim view at frame {self.frame}")
        with atomic_path(dest) as part:
            Path(part).write_text(text)
        self.saved[dest.name] = dest
        return dest.name
