"""A scene: bodies (atlas + rigid transform + material), emitters, the environment and one
droplet pool.

``Scene.step(dt)`` reads like the algorithm box::

    emit               new droplets: rain in the air, sources on surfaces
    update_bodies      gravity, wind and the frame's acceleration, in each body's frame
    integrate_air      air droplets: drag, Velocity-Verlet, ray casts -> attach, kill plane
    integrate_surface  forces, Velocity-Verlet in uv, seam jumps, detachment
    emit_trails        trail droplets behind fast ones
    coalesce           neighbours in object space: attract and merge
"""

from __future__ import annotations

import math
import os

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ._warp import warp
from .atlas import Atlas, bake_cached, uv_barycentric
from .cap import contact_radius
from .droplets import AIR, FREE, SURFACE, TRAIL, DropletPool
from .mesh import Mesh
from .params import Environment, Material, ParameterError, SurfaceParams, Water

wp = warp()

__all__ = ["Scene", "Body"]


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

    def matrix(self, t: float) -> np.ndarray:
        m = self.transform(t) if callable(self.transform) else self.transform
        m = np.asarray(m, dtype=float)
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise ParameterError(f"body {self.name!r}: transform must be a finite 4x4 matrix")
        R = m[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or abs(np.linalg.det(R) - 1) > 1e-6:
            raise ParameterError(f"body {self.name!r}: the transform must be rigid (rotation and "
                                 "translation); scale the mesh to metres when loading it instead")
        return m


def _rigid(m):
    return m[:3, :3], m[:3, 3]


class Scene:
    """Bodies, environment and droplets; see the module docstring for one step.

    Parameters
    ----------
    capacity : int
        Most droplets alive at once (the pool is allocated once).
    params, environment, water : parameter dataclasses (validated).
    device : Warp device name ("cpu", "cuda:0"); None is Warp's default.
    seed : int
        Seed of every random choice the scene makes (``scatter``).
    """

    def __init__(self, capacity: int = 100_000, params: SurfaceParams | None = None,
                 environment: Environment | None = None, water: Water | None = None,
                 device: str | None = None, seed: int = 0):
        self.device = wp.get_device(device) if device is not None else wp.get_device("cpu")
        self.params = params or SurfaceParams()
        self.environment = environment or Environment()
        self.water = water or Water()
        self.pool = DropletPool(capacity, device=self.device)
        self.bodies: list[Body] = []
        self.time = 0.0
        self.steps = 0
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self._model = None
        self._events = wp.zeros(4, dtype=wp.int32, device=self.device)
        N = self.pool.capacity
        d = self.device
        self._ext = wp.zeros(N, dtype=wp.vec3, device=d)
        self._trail_face = wp.zeros(N, dtype=wp.int32, device=d)
        self._trail_uv = wp.zeros(N, dtype=wp.vec2, device=d)
        self._trail_d = wp.zeros(N, dtype=wp.vec3, device=d)
        self._trail_n = wp.zeros(N, dtype=wp.int32, device=d)
        self._partner = wp.zeros(N, dtype=wp.int32, device=d)
        self._points = wp.zeros(N, dtype=wp.vec3, device=d)
        self._groups = wp.zeros(N, dtype=wp.int32, device=d)
        self._radius = wp.zeros(N, dtype=float, device=d)
        self._grid = wp.HashGrid(64, 64, 64, device=d)
        # [lost to the ground, absorbed normal momentum, attached mass, -]
        self._stats = wp.zeros(4, dtype=wp.float64, device=d)
        self.added_mass = 0.0          # every kilogram ever put into the scene
        # stand-ins for the corner tables while the scene has no body (air droplets only)
        self._no_uv = wp.zeros(3, dtype=wp.vec2, device=d)
        self._no_nrm = wp.zeros(3, dtype=wp.vec3, device=d)
        self.emitters = []

    # ------------------------------------------------------------------ building
    def add_body(self, source, *, resolution: int = 512, transform=None,
                 material: Material | None = None, name: str | None = None) -> Body:
        """Add a body from a :class:`Mesh` (baked, cached), an :class:`Atlas`, an atlas file
        (``atlas.npz`` from ``dropsim bake``) or a mesh file / ``builtin:NAME``."""
        if isinstance(source, (str, os.PathLike)):
            if str(source).endswith(".npz"):
                source = Atlas.load(source)
            else:
                from .mesh import load_mesh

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
        body.wp_mesh = wp.Mesh(points=wp.array(atlas.vertices.astype(np.float32), dtype=wp.vec3,
                                               device=self.device),
                               indices=wp.array(atlas.faces.reshape(-1).astype(np.int32),
                                                dtype=wp.int32, device=self.device))
        self.bodies.append(body)
        self._model = None
        self._bs_key = None
        return body

    @property
    def model(self):
        if self._model is None:
            from .surface import build_model

            self._model, _, _ = build_model([b.atlas for b in self.bodies], device=self.device)
        return self._model

    def _body(self, body) -> Body:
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
        b = self._body(body)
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
            raise ValueError(f"{bad.sum()} uv points are not on the surface of body {b.name!r} "
                             f"(first: {uv[k].tolist()}); pick uv inside an island")
        return faces

    def add_droplets(self, body, uv, mass, velocity=None) -> np.ndarray:
        """Put droplets on a body at uv points (object-space tangent ``velocity``, m/s).

        Returns their slots. ``mass`` is in kg (scalar or one per droplet)."""
        b = self._body(body)
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        m = np.asarray(mass, dtype=float)
        if not np.isfinite(m).all() or (m <= 0).any():
            raise ParameterError("droplet mass must be positive and finite (kg)")
        return self._add_on_faces(b, self.locate_uv(b, uv), uv, mass, velocity)

    def _add_on_faces(self, b, faces, uv, mass, velocity):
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
        b = self._body(body)
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if not np.isfinite(pts).all():
            raise ValueError("points have NaN or infinite values")
        face, bary = closest_points(b, pts, self.device)
        a = b.atlas
        uv = np.einsum("nk,nkd->nd", bary, a.uvs[a.face_uvs[face]])
        return self._add_on_faces(b, face, uv, mass, velocity)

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
        b = self._body(body)
        a = b.atlas
        t = a.vertices[a.faces]
        area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
        f = self.rng.choice(len(area), size=n, p=area / area.sum())
        r1, r2 = self.rng.random(n), self.rng.random(n)
        s = np.sqrt(r1)
        bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)
        uv = np.einsum("nk,nkd->nd", bary, a.uvs[a.face_uvs[f]])
        m = mass(self.rng, n) if callable(mass) else mass
        return self._add_on_faces(b, f, uv, m, None)

    # ------------------------------------------------------------------ stepping
    def _frames(self, dt):
        """Per body: rotation, translation, velocity, effective gravity and relative wind."""
        env = self.environment
        g = np.asarray(env.gravity)
        wind = env.wind_at(self.time)
        B = len(self.bodies)
        out = np.zeros((B, 5, 3, 3))  # packed: rot | trans, vel, gravity, wind
        for b in self.bodies:
            i = b.index
            R0, t0 = _rigid(b.matrix(self.time))
            if callable(b.transform):
                _, tm = _rigid(b.matrix(self.time - dt))
                _, tp = _rigid(b.matrix(self.time + dt))
                vel = (tp - tm) / (2 * dt)
                acc = (tp - 2 * t0 + tm) / (dt * dt)
            else:
                vel = acc = np.zeros(3)
            out[i, 0] = R0
            out[i, 1, 0], out[i, 1, 1] = t0, vel
            out[i, 1, 2] = R0.T @ (g - acc)    # droplets ride along: the frame's acceleration
            out[i, 2, 0] = R0.T @ (wind - vel)
        return out

    def _body_state(self, dt, frames=None):
        """The device-side body state; materials are written once, frames when they change."""
        from .surface import BodyState

        d = self.device
        B = len(self.bodies)
        key = (B, id(self.environment))
        if getattr(self, "_bs_key", None) != key:
            mats = {k: np.zeros(B) for k in ("mu_k", "mu_s", "cap", "sin", "cos", "th", "dc",
                                             "beta", "adh")}
            for b in self.bodies:
                i, m = b.index, b.material
                th = math.radians(m.contact_angle)
                c = math.cos(th)
                mats["mu_k"][i], mats["mu_s"][i] = m.mu_kinetic, m.mu_static
                mats["cap"][i] = math.pi * (2 - 3 * c + c ** 3) / 3
                mats["sin"][i], mats["cos"][i], mats["th"][i] = math.sin(th), c, th
                mats["dc"][i] = m.pinning * (math.cos(math.radians(m.receding_angle)) -
                                             math.cos(math.radians(m.advancing_angle)))
                mats["beta"][i], mats["adh"][i] = m.beta, m.adhesion
            f32 = lambda a, t: wp.array(np.asarray(a, np.float32), dtype=t, device=d)  # noqa: E731
            bs = BodyState()
            z3 = np.zeros((B, 3))
            bs.rot = f32(np.zeros((B, 3, 3)), wp.mat33)
            bs.trans, bs.lin_vel = f32(z3, wp.vec3), f32(z3, wp.vec3)
            bs.gravity, bs.wind = f32(z3, wp.vec3), f32(z3, wp.vec3)
            bs.mu_k, bs.mu_s = f32(mats["mu_k"], float), f32(mats["mu_s"], float)
            bs.cap_factor, bs.sin_theta = f32(mats["cap"], float), f32(mats["sin"], float)
            bs.cos_theta, bs.theta = f32(mats["cos"], float), f32(mats["th"], float)
            bs.delta_cos, bs.beta = f32(mats["dc"], float), f32(mats["beta"], float)
            bs.adhesion = f32(mats["adh"], float)
            self._bs, self._bs_key, self._bs_frames = bs, key, None
        bs = self._bs
        fr = self._frames(dt) if frames is None else frames
        if self._bs_frames is None or not np.array_equal(fr, self._bs_frames):
            bs.rot.assign(fr[:, 0].astype(np.float32))
            bs.trans.assign(fr[:, 1, 0].astype(np.float32))
            bs.lin_vel.assign(fr[:, 1, 1].astype(np.float32))
            bs.gravity.assign(fr[:, 1, 2].astype(np.float32))
            bs.wind.assign(fr[:, 2, 0].astype(np.float32))
            self._bs_frames = fr
        return bs

    def _step_params(self, dt):
        from .surface import StepParams

        key = (dt, id(self.params), id(self.water), id(self.environment))
        if getattr(self, "_sp_key", None) == key:
            return self._sp
        p, w = self.params, self.water
        sp = StepParams()
        sp.dt, sp.rho, sp.gamma, sp.eta = dt, w.density, w.surface_tension, w.viscosity
        sp.rho_air, sp.cd = w.air_density, self.environment.drag_coefficient
        sp.radius_law = 1 if p.radius_law == "paper" else 0
        sp.paper_k = p.paper_radius_per_mass
        sp.seam_mode = 1 if p.seam_mode == "paper" else 0
        sp.rest_speed, sp.trail_speed = p.rest_speed, p.trail_speed
        sp.trail_count = (1 << p.trail_subdivision) - 1
        sp.trail_fraction, sp.trail_min_mass = p.trail_mass_fraction, p.trail_min_mass
        sp.trail_spacing = p.trail_spacing
        sp.evaporation, sp.min_mass, sp.max_walk = p.evaporation, p.min_mass, p.max_walk
        self._sp, self._sp_key = sp, key
        return sp

    def step(self, dt: float):
        """Advance every droplet by ``dt`` seconds."""
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= 1.0):
            raise ParameterError(f"dt={dt!r}: must be in (0, 1] s")
        from . import surface as S

        for e in self.emitters:
            e.emit(self, self.time, dt)
        P = self.pool
        N = self.high_water()
        d = self.device
        frames = self._frames(dt) if self.bodies else None   # once per step, for both
        self._integrate_air(dt, N, frames)
        if not self.bodies:
            self.time += dt
            self.steps += 1
            return
        model = self.model
        bs = self._body_state(dt, frames)
        sp = self._step_params(dt)
        wp.launch(S.integrate_surface, dim=N, inputs=[model, bs, sp, self._ext],
                  outputs=[P.phase, P.face, P.uv, P.position, P.velocity, P.accel, P.mass,
                           P.flags, P.age, P.id, P.evaporated, P.trail_acc, P.free_stack,
                           P.free_top,
                           self._trail_face, self._trail_uv, self._trail_d, self._trail_n,
                           self._events], device=d)
        if sp.trail_count > 0:
            wp.launch(S.emit_trails, dim=N, inputs=[model, bs, sp, self._trail_face,
                                                    self._trail_uv, self._trail_d, self._trail_n],
                      outputs=[P.phase, P.face, P.uv, P.position, P.velocity, P.accel, P.mass,
                               P.flags, P.age, P.id, P.trail_acc, P.free_stack, P.free_top,
                               P.next_id, P.overflow], device=d)
        if self.params.coalescence and self.steps % self.params.coalesce_every == 0:
            self._coalesce(model, bs, sp, self.high_water())
        self.time += dt
        self.steps += 1

    def high_water(self) -> int:
        """Slots that kernels must visit: every slot ever used (slots above it are all free).

        Free slots are popped from a stack whose bottom holds the never-used slots in
        descending order, so the never-used region is stack[:lowest top ever]. On CUDA the
        kernels visit the whole capacity instead, so a step needs no read-back.
        """
        P = self.pool
        if not self.device.is_cpu:
            return P.capacity
        top = int(P.free_top.numpy()[0])
        self._min_top = min(getattr(self, "_min_top", P.capacity), top)
        return max(P.capacity - self._min_top, 1)

    def _integrate_air(self, dt, n=None, frames=None):
        from . import air as A

        P, d = self.pool, self.device
        env, w = self.environment, self.water
        ap = A.AirParams()
        ap.dt, ap.rho, ap.rho_air, ap.mu_air = dt, w.density, w.air_density, A.MU_AIR
        ap.gravity = wp.vec3(*env.gravity)
        ap.wind = wp.vec3(*env.wind_at(self.time))
        ap.drag_law = {"raindrop": 0, "sphere": 1, "none": 2}[env.drag_law]
        ap.kill_y = env.kill_plane
        ap.lo, ap.hi = wp.vec3(-env.bounds, -env.bounds, -env.bounds), wp.vec3(*(env.bounds,) * 3)
        ap.n_bodies = len(self.bodies)
        ab = self._air_bodies(dt, frames)
        model = self.model if self.bodies else None
        cuv = model.corner_uv if model is not None else self._no_uv
        cn = model.corner_nrm if model is not None else self._no_nrm
        wp.launch(A.integrate_air, dim=n or P.capacity, inputs=[ap, ab, cuv, cn],
                  outputs=[P.phase, P.body, P.face, P.uv, P.position, P.velocity, P.accel,
                           P.mass, P.flags, P.age, P.id, P.trail_acc, P.free_stack, P.free_top,
                           self._stats, self._events], device=d)

    def _air_bodies(self, dt, frames=None):
        from .air import AirBodies

        d = self.device
        B = max(len(self.bodies), 1)
        if getattr(self, "_ab_n", None) != len(self.bodies):
            ab = AirBodies()
            ab.mesh = wp.array(np.array([b.wp_mesh.id for b in self.bodies] or [0], np.uint64),
                               dtype=wp.uint64, device=d)
            ab.face_offset = wp.array(np.array([b.face_offset for b in self.bodies] or [0],
                                               np.int32), dtype=wp.int32, device=d)
            ab.rot = wp.zeros(B, dtype=wp.mat33, device=d)
            ab.trans = wp.zeros(B, dtype=wp.vec3, device=d)
            ab.lin_vel = wp.zeros(B, dtype=wp.vec3, device=d)
            self._ab, self._ab_n, self._ab_frames = ab, len(self.bodies), None
        ab = self._ab
        if self.bodies:
            fr = self._frames(dt) if frames is None else frames
            if self._ab_frames is None or not np.array_equal(fr[:, :2], self._ab_frames):
                ab.rot.assign(fr[:, 0].astype(np.float32))
                ab.trans.assign(fr[:, 1, 0].astype(np.float32))
                ab.lin_vel.assign(fr[:, 1, 1].astype(np.float32))
                self._ab_frames = fr[:, :2].copy()
        return ab

    def _coalesce(self, model, bs, sp, N):
        from . import surface as S

        P, d = self.pool, self.device
        m = P.mass.numpy()[:N]
        ph = P.phase.numpy()[:N]
        live = ph == SURFACE
        if not live.any():
            self._ext.zero_()
            return
        mmax = float(m[live].max())
        if self.params.radius_law == "paper":
            amax = self.params.paper_radius_per_mass * mmax
        else:
            amax = max(float(contact_radius(mmax / self.water.density,
                                            math.radians(b.material.contact_angle)))
                       for b in self.bodies)
        amax = max(amax, 1e-7)
        wp.launch(S.grid_points, dim=N, inputs=[model, bs, sp, P.phase, P.face, P.position,
                                                P.mass],
                  outputs=[self._points, self._groups, self._radius], device=d)
        self._grid.build(self._points[:N], 2.0 * amax, groups=self._groups[:N])
        p = self.params
        wp.launch(S.find_partners, dim=N,
                  inputs=[self._grid.id, model, sp, amax, p.attraction, p.merge_distance,
                          P.phase, P.face, self._points, self._radius],
                  outputs=[self._partner, self._ext], device=d)
        wp.launch(S.merge_pairs, dim=N, inputs=[model, sp, self._partner, self._points],
                  outputs=[P.phase, P.face, P.uv, P.position, P.velocity, P.mass, P.flags, P.id,
                           P.free_stack, P.free_top, self._events], device=d)

    def run(self, steps: int, dt: float, callback=None):
        for k in range(int(steps)):
            self.step(dt)
            if callback is not None:
                callback(self, k)

    # ------------------------------------------------------------------ reading
    def droplets(self) -> dict:
        """Live droplets as numpy arrays, plus ``world`` positions (m)."""
        out = self.pool.numpy(live_only=True)
        if self.bodies:
            out["body"] = np.where(out["phase"] == SURFACE, self._face_body(out["face"]),
                                   out["body"])
        world = out["position"].astype(float).copy()
        for b in self.bodies:
            sel = (out["phase"] == SURFACE) & (out["body"] == b.index)
            R, t = _rigid(b.matrix(self.time))
            world[sel] = world[sel] @ R.T + t
        out["world"] = world
        return out

    def _face_body(self, faces):
        offs = np.array([b.face_offset for b in self.bodies] + [1 << 62])
        return np.searchsorted(offs, faces, side="right") - 1

    def mass_budget(self) -> dict:
        """Where every kilogram is (float64 sums): surface, trails, air, lost to the ground,
        evaporated; their ``total`` equals ``added`` (all mass ever put in) to round-off."""
        ph = self.pool.phase.numpy()
        m = self.pool.mass.numpy()
        fl = self.pool.flags.numpy()
        surf = ph == SURFACE
        trail = surf & ((fl & TRAIL) != 0)
        st = self._stats.numpy()
        out = {"surface": float(m[surf & ~trail].sum()), "trails": float(m[trail].sum()),
               "air": float(m[ph == AIR].sum()), "lost": float(st[0]),
               "evaporated": float(self.pool.evaporated.numpy().sum())}
        out["total"] = (out["surface"] + out["trails"] + out["air"] + out["lost"] +
                        out["evaporated"])
        out["added"] = self.added_mass
        out["absorbed_momentum"] = float(st[1])
        out["attached_mass"] = float(st[2])
        return out

    def counts(self) -> dict:
        ph = self.pool.phase.numpy()
        fl = self.pool.flags.numpy()
        ev = self._events.numpy()
        return {"surface": int((ph == SURFACE).sum()),
                "trails": int(((ph == SURFACE) & ((fl & TRAIL) != 0)).sum()),
                "air": int((ph == AIR).sum()), "free": int((ph == FREE).sum()),
                "detached_total": int(ev[0]), "merged_total": int(ev[1]),
                "attached_total": int(ev[2]), "lost_total": int(ev[3]),
                "trails_dropped_pool_full": int(self.pool.overflow.numpy()[0])}


@wp.kernel
def _closest(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), face: wp.array(dtype=wp.int32),
             bary: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    q = wp.mesh_query_point_no_sign(mesh, pts[i], 1.0e10)
    face[i] = q.face
    bary[i] = wp.vec3(q.u, q.v, 1.0 - q.u - q.v)


def closest_points(body: Body, pts: np.ndarray, device):
    """(faces, barycentrics) of the surface points closest to object-space points."""
    n = len(pts)
    face = wp.zeros(n, dtype=wp.int32, device=device)
    bary = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(_closest, dim=n, inputs=[body.wp_mesh.id, wp.array(pts.astype(np.float32),
                                                                 dtype=wp.vec3, device=device)],
              outputs=[face, bary], device=device)
    return face.numpy().astype(np.int64), bary.numpy().astype(float)





def _pool_fields():
    from .droplets import FIELDS

    return list(FIELDS) + ["free_stack", "free_top", "next_id", "overflow"]


def get_state(scene: Scene) -> dict:
    """Everything needed to continue the scene exactly (numpy arrays and plain values)."""
    st = {f"pool.{k}": getattr(scene.pool, k).numpy().copy() for k in _pool_fields()}
    st.update({"ext": scene._ext.numpy().copy(), "stats": scene._stats.numpy().copy(),
               "events": scene._events.numpy().copy()})
    st["meta"] = {"time": scene.time, "steps": scene.steps, "added_mass": scene.added_mass,
                  "min_top": getattr(scene, "_min_top", scene.pool.capacity),
                  "rng": scene.rng.bit_generator.state,
                  "emitters": [e.get_state() for e in scene.emitters]}
    return st


def set_state(scene: Scene, st: dict):
    """Restore a state from :func:`get_state` into a scene built from the same spec."""
    for k in _pool_fields():
        getattr(scene.pool, k).assign(st[f"pool.{k}"])
    scene._ext.assign(st["ext"])
    scene._stats.assign(st["stats"])
    scene._events.assign(st["events"])
    m = st["meta"]
    scene.time, scene.steps, scene.added_mass = m["time"], m["steps"], m["added_mass"]
    scene._min_top = m["min_top"]
    scene.rng.bit_generator.state = m["rng"]
    for e, es in zip(scene.emitters, m["emitters"]):
        e.set_state(es)
