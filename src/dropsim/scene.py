"""A scene: bodies (atlas + rigid transform + material), emitters, the environment and one
droplet pool.

``Scene.step(dt)`` is the algorithm box, one named stage per line::

    self.emit(dt)                  # new droplets: rain in the air, sources on surfaces
    self.update_bodies(dt)         # each body's frame: gravity, wind, its acceleration
    self.integrate_air(dt, n)      # air droplets: drag, Velocity-Verlet, ray casts -> attach
    self.integrate_surface(n)      # forces, Velocity-Verlet in uv, seam jumps, detachment
    self.emit_trails(n)            # trail droplets behind fast ones
    self.coalesce()                # neighbours in object space: attract and merge

Each stage is a launch wrapper of :mod:`dropsim.physics` that owns its kernel's arguments; the
pool goes to every kernel as one struct.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .backend import warp
from .geometry.atlas import Atlas, bake_cached, uv_barycentric
from .geometry.bvh import closest_points, mesh_bvh
from .geometry.mesh import Mesh, triangle_areas
from .geometry.transforms import angular_motion
from .params import Environment, Material, ParameterError, SurfaceParams, Water, check_dt
from .physics import air, model as M, surface
from .physics.coalesce import Coalescer
from .physics.pool import (AIR, EV_ATTACHED, EV_DETACHED, EV_LOST, EV_MERGED, FREE, ST_ABSORBED,
                           ST_ATTACHED, ST_FILM, ST_LOST, SURFACE, TRAIL, DropletPool,
                           PoolFull)
from .physics.trails import Trails

wp = warp()

__all__ = ["Scene", "Body", "NonFinite"]


@dataclass(eq=False)
class Body:
    """One object: its atlas, a rigid transform (4x4 world-from-object, or a callable of time
    returning one) and the material of its surface."""

    atlas: Atlas
    transform: np.ndarray | Callable[[float], np.ndarray]
    material: Material
    name: str
    index: int
    face_offset: int = 0
    wp_mesh: object = field(default=None, repr=False)
    _fixed: tuple | None = field(default=None, init=False, repr=False)   # (matrix given, checked)

    def matrix(self, t: float) -> np.ndarray:
        if not callable(self.transform):
            # a fixed matrix is checked once (again only if it is replaced or changed)
            fixed = self._fixed
            if fixed is not None and fixed[0] is self.transform and \
                    np.array_equal(fixed[1], self.transform):
                return fixed[1]
        m = self.transform(t) if callable(self.transform) else self.transform
        m = np.asarray(m, dtype=float)
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise ParameterError(f"body {self.name!r}: transform must be a finite 4x4 matrix")
        R = m[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or abs(np.linalg.det(R) - 1) > 1e-6:
            raise ParameterError(f"body {self.name!r}: the transform at t = {t:g} s is not rigid "
                                 "(rotation and translation); a constant scale is applied when "
                                 "the body is added, a scale that changes with time cannot be")
        if not callable(self.transform):
            self._fixed = (self.transform, m.copy())
        return m

    def motion(self, t: float, dt: float):
        """(R, origin, velocity, acceleration, angular velocity, angular acceleration) of the
        body's frame at t, world axes: central differences over dt for a callable transform
        (angular ones exact where the transform gives them), zero motion for a fixed one."""
        R0, t0 = _rigid(self.matrix(t))
        if not callable(self.transform):
            z = np.zeros(3)
            return R0, t0, z, z, z, z
        Rm, tm = _rigid(self.matrix(t - dt))
        Rp, tp = _rigid(self.matrix(t + dt))
        vel, acc = (tp - tm) / (2 * dt), (tp - 2 * t0 + tm) / (dt * dt)
        w, al = angular_motion(self.transform, t, dt, rotations=(Rm, R0, Rp))
        return R0, t0, vel, acc, w, al


class NonFinite(ValueError):
    """A droplet's state became NaN or infinite (the simulation blew up)."""


def _rigid(m):
    return m[:3, :3], m[:3, 3]


class Scene:
    """Bodies, environment and droplets; see the module docstring for one step.

    Parameters
    ----------
    capacity : int
        Most droplets alive at once (the pool is allocated once).
    params, environment, water : parameter dataclasses (validated).
    device : Warp device name ("cpu", "cuda:0"); None is Warp's default device.
    seed : int
        Seed of every random choice the scene makes (``scatter``, emitters).
    """

    def __init__(self, capacity: int = 100_000, params: SurfaceParams | None = None,
                 environment: Environment | None = None, water: Water | None = None,
                 device: str | None = None, seed: int = 0):
        self.device = wp.get_device(device)
        self.params = params or SurfaceParams()
        self.environment = environment or Environment()
        self.water = water or Water()
        self.pool = DropletPool(capacity, device=self.device)
        self.trails = Trails(self.pool.capacity, self.device)
        self.coalescer = Coalescer(self.pool.capacity, self.device)
        self.bodies: list[Body] = []
        self.emitters = []
        self.time = 0.0
        self.steps = 0
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.added_mass = 0.0          # every kilogram ever put into the scene
        self._model = None
        self._bs = self._bs_key = self._bs_frames = None
        self._serial = np.zeros(0, np.int32)     # per body: bumped when its frame changes
        self._ab = self._ab_frames = None
        self._sp = self._sp_key = None
        self._ap = self._ap_key = None
        self._kill_y = None
        # stand-ins for the corner tables while the scene has no body (air droplets only)
        self._no_uv = wp.zeros(3, dtype=wp.vec2, device=self.device)
        self._no_nrm = wp.zeros(3, dtype=wp.vec3, device=self.device)

    # ------------------------------------------------------------------ building
    def add_body(self, source, *, resolution: int = 512, transform=None,
                 material: Material | None = None, name: str | None = None) -> Body:
        """Add a body from a :class:`Mesh` (baked, cached), an :class:`Atlas`, an atlas file
        (``atlas.npz`` from ``dropsim bake``) or a mesh file / ``builtin:NAME``.

        ``transform``: a 4x4 world-from-object matrix or a callable of time returning one
        (:class:`dropsim.geometry.transforms.Spin`, ``Keyframes``). A constant matrix may carry a
        uniform or per-axis scale: it is applied to the mesh before baking (a Mesh or a mesh
        file only; a baked Atlas cannot be rescaled) and the body keeps the rigid part. A
        scale that changes with time is refused."""
        if transform is not None and not callable(transform):
            m = np.asarray(transform, dtype=float)
            if m.shape == (4, 4) and np.isfinite(m).all():
                s = np.linalg.norm(m[:3, :3], axis=0)
                if not np.allclose(s, 1.0, rtol=1e-6):
                    if isinstance(source, Atlas) or (isinstance(source, (str, os.PathLike))
                                                     and str(source).endswith(".npz")):
                        raise ParameterError(f"body {name or ''!r}: the transform scales by "
                                             f"{s.round(6).tolist()}, but a baked atlas cannot "
                                             "be rescaled; give the mesh, or bake it scaled")
                    if isinstance(source, (str, os.PathLike)):
                        from .geometry.load import load_mesh

                        source = load_mesh(source)
                    from .geometry.mesh import from_arrays

                    source = from_arrays(source.vertices * s, source.faces, source.uvs,
                                         source.face_uvs, name=source.name,
                                         crease_angle=source.crease_angle, source=source.source)
                    transform = m.copy()
                    transform[:3, :3] = m[:3, :3] / s
        if isinstance(source, (str, os.PathLike)):
            if str(source).endswith(".npz"):
                source = Atlas.load(source)
            else:
                from .geometry.load import load_mesh

                source = load_mesh(source)
        if isinstance(source, Mesh):
            atlas, _ = bake_cached(source, resolution)
        elif isinstance(source, Atlas):
            atlas = source
        else:
            raise TypeError("add_body takes a dropsim Mesh or Atlas")
        off = sum(len(b.atlas.faces) for b in self.bodies)
        body = Body(atlas=atlas, transform=np.eye(4) if transform is None else transform,
                    material=material or Material(), name=name or atlas.name,
                    index=len(self.bodies), face_offset=off)
        body.matrix(self.time)  # validate now
        body.wp_mesh = mesh_bvh(atlas, self.device)
        self.bodies.append(body)
        self._model = None
        self._bs_key = None
        self._ab = None
        return body

    @property
    def model(self) -> M.SurfaceModel:
        """Every body's faces and seams on the device (built when first needed)."""
        if self._model is None:
            self._model, _, _ = M.build_model([b.atlas for b in self.bodies], device=self.device)
        return self._model

    def body(self, body) -> Body:
        """A body by :class:`Body`, index or name."""
        if isinstance(body, Body):
            return body
        if isinstance(body, int) and 0 <= body < len(self.bodies):
            return self.bodies[body]
        for b in self.bodies:
            if b.name == body:
                return b
        raise ValueError(f"no body {body!r} in the scene (bodies: {[b.name for b in self.bodies]})")

    def locate_uv(self, body, uv) -> np.ndarray:
        """Faces (body-local) containing uv points; ValueError for points off the surface."""
        b = self.body(body)
        a = b.atlas
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        if not np.isfinite(uv).all():
            raise ValueError("uv has NaN or infinite values")
        R = a.resolution
        rows, cols = a.uv_to_texel(uv)
        faces = np.full(len(uv), -1, dtype=np.int64)
        tu = a.uvs[a.face_uvs]
        best = np.full(len(uv), -np.inf)
        for dj in (-1, 0, 1):
            for di in (-1, 0, 1):
                f = a.tri[np.clip(rows + dj, 0, R - 1), np.clip(cols + di, 0, R - 1)]
                ok = f >= 0
                lmin = uv_barycentric(tu[np.maximum(f, 0)], uv).min(axis=1)
                better = ok & np.isfinite(lmin) & (lmin > best)
                faces[better], best[better] = f[better], lmin[better]
        bad = (faces < 0) | (best < -1e-6)
        for k in np.flatnonzero(bad):  # tiny triangles own no texel: search them all
            lmin = np.nan_to_num(uv_barycentric(tu, uv[k]).min(axis=1), nan=-np.inf)
            j = int(np.argmax(lmin))
            if lmin[j] >= -1e-6:
                faces[k], bad[k] = j, False
        if bad.any():
            k = np.flatnonzero(bad)[0]
            a = b.atlas
            c = a.uvs[a.face_uvs].mean(axis=1)                  # face centres in the atlas
            near = c[np.argmin(((c - uv[k]) ** 2).sum(axis=1))]
            raise ValueError(f"{bad.sum()} uv points are not on the surface of body {b.name!r} "
                             f"(first: {uv[k].tolist()}; the atlas has no island there, the "
                             f"nearest surface point is near uv {np.round(near, 4).tolist()}); "
                             "pick uv inside an island (body.atlas.mask shows them) or use "
                             "add_droplets_at_points with 3D points")
        return faces

    def add_droplets(self, body, uv, mass, velocity=None) -> np.ndarray:
        """Put droplets on a body at uv points (object-space tangent ``velocity``, m/s).

        Returns their slots. ``mass`` is in kg (scalar or one per droplet)."""
        b = self.body(body)
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        m = np.asarray(mass, dtype=float)
        if not np.isfinite(m).all() or (m <= 0).any():
            raise ParameterError("droplet mass must be positive and finite (kg)")
        return self.add_droplets_on_faces(b, self.locate_uv(b, uv), uv, mass, velocity)

    def add_droplets_on_faces(self, body, faces, uv, mass, velocity=None) -> np.ndarray:
        """Put droplets on body-local ``faces`` at their ``uv`` points (no search)."""
        b = self.body(body)
        n = len(uv)
        mass = np.broadcast_to(np.asarray(mass, dtype=float), (n,)).copy()
        if not np.isfinite(mass).all() or (mass <= 0).any():
            raise ParameterError("droplet mass must be positive and finite (kg)")
        a = b.atlas
        pos = a.point_at(faces, uv)
        vel = np.zeros((n, 3)) if velocity is None else np.broadcast_to(
            np.asarray(velocity, dtype=float), (n, 3)).copy()
        if not np.isfinite(vel).all():
            raise ParameterError("droplet velocity must be finite (m/s)")
        slots = self.pool.allocate(n)
        self.added_mass += float(mass.sum())
        self.pool.write(slots, phase=SURFACE, body=b.index, face=faces + b.face_offset,
                        uv=uv.astype(np.float32), position=pos.astype(np.float32),
                        velocity=vel.astype(np.float32), accel=0.0, mass=mass, flags=0, age=0.0,
                        trail_acc=0.0)
        return slots

    def add_droplets_at_points(self, body, points, mass, velocity=None) -> np.ndarray:
        """Put droplets at the surface points closest to object-space ``points`` (m)."""
        b = self.body(body)
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if not np.isfinite(pts).all():
            raise ValueError("points have NaN or infinite values")
        face, bary = closest_points(b.wp_mesh, pts, self.device)
        a = b.atlas
        uv = np.einsum("nk,nkd->nd", bary, a.uvs[a.face_uvs[face]])
        return self.add_droplets_on_faces(b, face, uv, mass, velocity)

    def add_air_droplets(self, positions, velocities, mass) -> np.ndarray:
        """Put droplets in the air at world ``positions`` (m) with world ``velocities`` (m/s)."""
        x = np.atleast_2d(np.asarray(positions, dtype=float))
        n = len(x)
        v = np.broadcast_to(np.asarray(velocities, dtype=float), (n, 3))
        m = np.broadcast_to(np.asarray(mass, dtype=float), (n,)).copy()
        if not (np.isfinite(x).all() and np.isfinite(v).all()):
            raise ParameterError("air droplet positions and velocities must be finite")
        if not np.isfinite(m).all() or (m <= 0).any():
            raise ParameterError("droplet mass must be positive and finite (kg)")
        if n == 0:
            return np.zeros(0, dtype=np.int32)
        slots = self.pool.allocate(n)
        self.added_mass += float(m.sum())
        self.pool.write(slots, phase=AIR, body=-1, face=-1, uv=0.0,
                        position=x.astype(np.float32), velocity=v.astype(np.float32), accel=0.0,
                        mass=m, flags=0, age=0.0, trail_acc=0.0)
        return slots

    def add_emitter(self, emitter):
        """Add an emitter (see :mod:`dropsim.emitters`); it is called at the start of each step."""
        emitter.bind(self)
        self.emitters.append(emitter)
        return emitter

    def scatter(self, body, n: int, mass) -> np.ndarray:
        """``n`` droplets at uniformly random points of the surface (area-weighted), seeded."""
        b = self.body(body)
        a = b.atlas
        area = triangle_areas(a.vertices[a.faces])
        f = self.rng.choice(len(area), size=n, p=area / area.sum())
        r1, r2 = self.rng.random(n), self.rng.random(n)
        s = np.sqrt(r1)
        bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)
        uv = np.einsum("nk,nkd->nd", bary, a.uvs[a.face_uvs[f]])
        m = mass(self.rng, n) if callable(mass) else mass
        return self.add_droplets_on_faces(b, f, uv, m, None)

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float):
        """Advance every droplet by ``dt`` seconds (the algorithm box)."""
        dt = check_dt(dt)
        self.emit(dt)
        self.update_bodies(dt)
        n = self.pool.high_water()
        self.integrate_air(dt, n)
        if self.bodies:
            self.integrate_surface(dt, n)
            self.emit_trails(n)
            self.coalesce()
        self.time += dt
        self.steps += 1

    def emit(self, dt: float):
        """Stage 1: every emitter adds its droplets for the step starting now."""
        for k, e in enumerate(self.emitters):
            try:
                e.emit(self, self.time, dt)
            except PoolFull as exc:
                raise PoolFull(f"emitters[{k}] ({type(e).__name__}) at t = {self.time:.4g} s: "
                               f"{exc} or lower the emitter's rate "
                               f"({self.pool.capacity - self.pool.n_free} droplets alive: "
                               f"{self.counts_brief()})") from None

    def update_bodies(self, dt: float):
        """Stage 2: each body's frame at this time (rotation, translation, velocity), gravity
        minus the frame's acceleration and the wind relative to it, in its object frame; written
        to the device structs when they change."""
        if not self.bodies:
            return
        env = self.environment
        g = np.asarray(env.gravity)
        wind = env.wind_at(self.time)
        fr = np.zeros((len(self.bodies), 5, 3, 3))  # packed: rot | trans, vel, gravity | wind
        for b in self.bodies:
            i = b.index
            R0, t0, vel, acc, w, al = b.motion(self.time, dt)
            fr[i, 0] = R0
            fr[i, 1, 0], fr[i, 1, 1] = t0, vel
            fr[i, 1, 2] = R0.T @ (g - acc)    # droplets ride along: the frame's acceleration
            fr[i, 2, 0] = R0.T @ (wind - vel)
            # turning frames: the surface step adds -w x (w x r) - dw/dt x r - 2 w x v
            fr[i, 2, 1], fr[i, 2, 2] = R0.T @ w, R0.T @ al
            fr[i, 3, 0] = w
        key = (len(self.bodies), tuple(id(b.material) for b in self.bodies))
        if self._bs_key != key:
            self._bs = M.pack_materials([b.material for b in self.bodies], self.device)
            self._bs_key, self._bs_frames = key, None
        if self._bs_frames is None or not np.array_equal(fr, self._bs_frames):
            M.write_frames(self._bs, fr)
            # a body whose frame (or material) changed wakes its sleeping droplets
            if self._bs_frames is None or len(self._serial) != len(fr):
                changed = np.ones(len(fr), bool)
            else:
                changed = ~np.all(fr == self._bs_frames, axis=(1, 2, 3))
            if len(self._serial) != len(fr):
                self._serial = np.zeros(len(fr), np.int32)
            self._serial = (self._serial + changed).astype(np.int32)
            self._bs.serial.assign(self._serial)
            self._bs_frames = fr
        ab = self._air_bodies()
        if self._ab_frames is None or not np.array_equal(fr[:, :4], self._ab_frames):
            M.write_air_frames(ab, fr)
            self._ab_frames = fr[:, :4].copy()

    def kill_height(self) -> float:
        """Height (m, world y) below which air droplets are lost: ``Environment.kill_plane``,
        or, when that is None, just below the lowest body at t = 0 (5 % of the bodies'
        extent, at least 1 cm; a moving body's reach counted from its bounding sphere)."""
        env = self.environment
        if env.kill_plane is not None:
            return float(env.kill_plane)
        if not self.bodies:
            return -10.0
        if self._kill_y is None or self._kill_y[0] != len(self.bodies):
            lo, hi = self.bodies_height_range()
            self._kill_y = (len(self.bodies), float(lo - max(0.01, 0.05 * (hi - lo))))
        return self._kill_y[1]

    def bodies_moved(self):
        """Call after replacing a body's transform: the automatic kill plane (which a moving
        body's reach sets) is worked out again at the next step."""
        self._kill_y = None
        self._ap_key = None

    def bodies_height_range(self) -> tuple[float, float]:
        """Lowest and highest world y (m) of the bodies at t = 0; a moving body (a callable
        transform) counts with its bounding sphere, since it may turn or move."""
        lows, highs = [], []
        for b in self.bodies:
            v = np.asarray(b.atlas.vertices)
            m = b.matrix(0.0)
            w = v @ m[:3, :3].T + m[:3, 3]
            lo, hi = w[:, 1].min(), w[:, 1].max()
            if callable(b.transform):
                c = w.mean(0)
                r = np.linalg.norm(w - c, axis=1).max()
                lo, hi = min(lo, c[1] - r), max(hi, c[1] + r)
            lows.append(lo)
            highs.append(hi)
        return float(min(lows)), float(max(highs))

    def _air_bodies(self) -> M.AirBodies:
        """The bodies as the air step sees them (rebuilt when a body is added)."""
        if self._ab is None:
            self._ab = M.air_bodies([b.wp_mesh.id for b in self.bodies],
                                    [b.face_offset for b in self.bodies], self.device)
            self._ab_frames = None
        return self._ab

    def integrate_air(self, dt: float, n: int | None = None):
        """Stage 3: air droplets among slots < n (all when None)."""
        ab = self._air_bodies()
        env = self.environment
        key = (dt, id(env), id(self.water), tuple(env.wind_at(self.time)), len(self.bodies))
        if self._ap_key != key:
            self._ap = M.air_params(env, self.water, self.time, dt, len(self.bodies),
                                    self.kill_height())
            self._ap_key = key
        ap = self._ap
        md = self.model if self.bodies else None
        cuv = md.corner_uv if md is not None else self._no_uv
        cn = md.corner_nrm if md is not None else self._no_nrm
        air.integrate(ap, ab, cuv, cn, self.pool.struct, n or self.pool.capacity,
                      self.device)

    def step_params(self, dt: float) -> M.StepParams:
        """The surface step's parameters for ``dt`` (cached while nothing changes)."""
        key = (dt, id(self.params), id(self.water), id(self.environment))
        if self._sp_key != key:
            self._sp = M.step_params(self.params, self.water, self.environment, dt)
            self._sp_key = key
        return self._sp

    def integrate_surface(self, dt: float, n: int):
        """Stage 4: surface droplets among slots < n."""
        surface.integrate(self.model, self._bs, self.step_params(dt), self.pool.struct,
                          self.trails.requests, n, self.device)

    def emit_trails(self, n: int):
        """Stage 5: the trail droplets the surface stage asked for."""
        self.trails.emit(self.model, self._bs, self._sp, self.pool.struct, n)

    def coalesce(self):
        """Stage 6: attraction and merging (every ``coalesce_every`` steps)."""
        p = self.params
        if p.coalescence and self.steps % p.coalesce_every == 0:
            self.coalescer.run(self.model, self._bs, self._sp, self.pool, self.pool.high_water(),
                               p)

    def run(self, steps: int, dt: float, callback=None):
        for k in range(int(steps)):
            self.step(dt)
            if callback is not None:
                callback(self, k)

    def run_frames(self, frames: int, dt: float, substeps: int, start: int = 0):
        """Step frame by frame: yields each frame number (start + 1 .. frames) after its
        ``substeps`` steps of ``dt``. The one frame loop of every command that runs a scene."""
        for f in range(start + 1, int(frames) + 1):
            for _ in range(substeps):
                self.step(dt)
            yield f

    # ------------------------------------------------------------------ reading
    def droplets(self) -> dict:
        """Live droplets as numpy arrays, plus ``world`` positions (m), ``world_velocity``
        (m/s: for a surface droplet its velocity on the body plus the body's v + w x r) and
        ``island`` (the UV island of a surface droplet's triangle, -1 in the air)."""
        out = self.pool.numpy(live_only=True)
        if self.bodies:
            out["body"] = np.where(out["phase"] == SURFACE, self.face_body(out["face"]),
                                   out["body"])
        world = out["position"].astype(float).copy()
        wvel = out["velocity"].astype(float).copy()
        island = np.full(len(world), -1, dtype=np.int64)
        for b in self.bodies:
            sel = (out["phase"] == SURFACE) & (out["body"] == b.index)
            if not sel.any():
                continue
            R, t, v0, _, w, _ = b.motion(self.time, 1e-4)
            x = world[sel]
            world[sel] = x @ R.T + t
            wvel[sel] = wvel[sel] @ R.T + v0 + np.cross(w, x @ R.T)
            island[sel] = b.atlas.face_island[out["face"][sel] - b.face_offset]
        out["world"] = world
        out["world_velocity"] = wvel
        out["island"] = island
        return out

    def face_body(self, faces) -> np.ndarray:
        """Body index of global face indices."""
        offs = np.array([b.face_offset for b in self.bodies] + [1 << 62])
        return np.searchsorted(offs, faces, side="right") - 1

    def mass_budget(self) -> dict:
        """Where every kilogram is (float64 sums): surface, trails, air, lost to the ground,
        evaporated, joined to the wetness film; their ``total`` equals ``added`` (all mass ever
        put in) to round-off."""
        ph = self.pool.phase.numpy()
        m = self.pool.mass.numpy()
        fl = self.pool.flags.numpy()
        surf = ph == SURFACE
        trail = surf & ((fl & TRAIL) != 0)
        st = self.pool.stats.numpy()
        out = {"surface": float(m[surf & ~trail].sum()), "trails": float(m[trail].sum()),
               "air": float(m[ph == AIR].sum()), "lost": float(st[ST_LOST]),
               "evaporated": float(self.pool.evaporated.numpy().sum()),
               "film": float(st[ST_FILM])}
        out["total"] = (out["surface"] + out["trails"] + out["air"] + out["lost"] +
                        out["evaporated"] + out["film"])
        out["added"] = self.added_mass
        out["absorbed_momentum"] = float(st[ST_ABSORBED])
        out["attached_mass"] = float(st[ST_ATTACHED])
        return out

    def counts_brief(self) -> str:
        c = self.counts()
        return f"{c['surface'] - c['trails']} on surfaces, {c['trails']} trails, {c['air']} in the air"

    def check_emitters(self, dt: float):
        """Refuse, before the first step, an emitter that would make more droplets in one step
        of ``dt`` than the pool holds (it could never run); warn (:class:`AimWarning`) about
        rain that the wind carries off the bodies."""
        for k, e in enumerate(self.emitters):
            if hasattr(e, "check_aim"):
                e.check_aim(self, f"emitters[{k}] ({type(e).__name__})")
            per = e.per_step(dt) if hasattr(e, "per_step") else 0.0
            if not per <= self.pool.capacity:
                raise PoolFull(f"emitters[{k}] ({type(e).__name__}) makes about {per:.3g} "
                               f"droplets per step of {dt:g} s, more than the pool's capacity "
                               f"{self.pool.capacity}; lower its rate or raise the capacity "
                               "([simulation] capacity)")

    def first_non_finite(self):
        """None, or (slot, id, phase, field) of the first live droplet with a NaN or infinite
        value (position, velocity, uv, mass)."""
        ph = self.pool.phase.numpy()
        live = ph != FREE
        bad = {}
        for name in ("mass", "position", "velocity", "uv", "accel"):
            a = getattr(self.pool, name).numpy()
            b = np.flatnonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1) & live)
            if len(b):
                bad[name] = int(b[0])
        if not bad:
            return None
        name = min(bad, key=bad.get)
        s = bad[name]
        return s, int(self.pool.id.numpy()[s]), ("surface" if ph[s] == SURFACE else "air"), name

    def check_finite(self, frame: int):
        """Raise :class:`NonFinite` naming the frame and the first live droplet with a NaN or
        infinite value (see :meth:`first_non_finite`)."""
        bad = self.first_non_finite()
        if bad is not None:
            slot, did, phase, name = bad
            raise NonFinite(f"frame {frame}: droplet {did} ({phase}, slot {slot}) has a NaN or "
                            f"infinite {name}: the simulation blew up. Check the scene's extreme "
                            "values (gravity, wind, water, emitter velocities) or use a smaller "
                            "dt")

    def counts(self) -> dict:
        ph = self.pool.phase.numpy()
        fl = self.pool.flags.numpy()
        ev = self.pool.events.numpy()
        return {"surface": int((ph == SURFACE).sum()),
                "trails": int(((ph == SURFACE) & ((fl & TRAIL) != 0)).sum()),
                "air": int((ph == AIR).sum()), "free": int((ph == FREE).sum()),
                "detached_total": int(ev[EV_DETACHED]), "merged_total": int(ev[EV_MERGED]),
                "attached_total": int(ev[EV_ATTACHED]), "lost_total": int(ev[EV_LOST]),
                "trails_dropped_pool_full": int(self.pool.overflow.numpy()[0])}

    # ------------------------------------------------------------------ checkpoints
    def get_state(self) -> dict:
        """Everything needed to continue the scene exactly (numpy arrays and plain values)."""
        st = self.pool.state()
        st["meta"] = {"time": self.time, "steps": self.steps, "added_mass": self.added_mass,
                      "min_top": self.pool.min_top, "rng": self.rng.bit_generator.state,
                      "emitters": [e.get_state() for e in self.emitters]}
        return st

    def set_state(self, st: dict):
        """Restore a state from :meth:`get_state` into a scene built from the same spec."""
        m = st["meta"]
        self.pool.restore(st, m["min_top"])
        self.time, self.steps, self.added_mass = m["time"], m["steps"], m["added_mass"]
        self.rng.bit_generator.state = m["rng"]
        for e, es in zip(self.emitters, m["emitters"]):
            e.set_state(es)
