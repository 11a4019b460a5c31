"""A scene: bodies (atlas + rigid transform + material), emitters, the environment and one
droplet pool, put together from a frozen model, a droplet state and a control
(:mod:`dropsim.world`), stepped by stages (:mod:`dropsim.stages`).

``Scene.step(dt)`` is the algorithm box, one stage a line (each ``step(model, state, control,
dt)``)::

    emit          new droplets: rain in the air, sources on surfaces (one scatter a step)
    deform        a deforming body's surface as it is now (faces, frames, BVH refit)
    body_frames   each body's frame: gravity, wind, its acceleration, in its object frame
    air           air droplets: drag, Velocity-Verlet, ray casts -> attach
    surface       forces, Velocity-Verlet in uv, seam jumps, detachment
    trails        trail droplets behind fast ones
    coalesce      neighbours in object space: attract and merge

Changing a body's material or the parameters goes through the model's builder
(``body.material = m``, ``scene.params = p``, ``scene.water = w``); steering goes through the
control (``scene.environment = e``, ``body.transform = T``). The method is described in
``docs/method.md``.
"""

from __future__ import annotations

import numpy as np

from .backend import warp
from .geometry.atlas import uv_barycentric
from .geometry.bvh import closest_points
from .geometry.mesh import triangle_areas
from .params import Environment, Material, ParameterError, SurfaceParams, Water, check_dt
from .physics.coalesce import Coalescer
from .physics.pool import SURFACE, PoolFull
from .physics.snapshot import PoolSnapshot
from .physics.trails import Trails
from .deform import DeformStage
from .wipers import WipeStage
from .stages import (AirStep, BodyFrames, CoalesceStep, Emit, StepParamsCache, SurfaceStep,
                     TrailStep, bodies_height_range, scatter)
from .world import Body, Control, DropletState, ModelBuilder, SceneModel, Spawn

wp = warp()

__all__ = ["Scene", "Body", "NonFinite"]


class NonFinite(ValueError):
    """A droplet's state became NaN or infinite (the simulation blew up)."""


class Scene:
    """Bodies, environment and droplets; see the module docstring for one step.

    Parameters
    ----------
    capacity : int
        Most droplets alive at once (the pool is allocated once).
    params, environment, water : parameter dataclasses (validated).
    device : Warp device name ("cpu", "cuda:0"; None is Warp's default device), or "wgpu":
        the air step, the surface step, coalescence and the maps as WGSL programs on the
        WebGPU adapter wgpu picks (:mod:`dropsim.webgpu.stages`).
    seed : int
        Seed of every random choice the scene makes (``scatter``, emitters).
    """

    def __init__(self, capacity: int = 100_000, params: SurfaceParams | None = None,
                 environment: Environment | None = None, water: Water | None = None,
                 device: str | None = None, seed: int = 0):
        #: which engine runs the step: "warp" (Warp's kernels on ``device``) or "wgpu" (WGSL
        #: on the WebGPU adapter wgpu picks, the pool in host memory: device="wgpu")
        self.engine = "wgpu" if device == "wgpu" else "warp"
        self.device = wp.get_device("cpu" if self.engine == "wgpu" else device)
        self.builder = ModelBuilder(self.device, params or SurfaceParams(), water or Water())
        self.state = DropletState(capacity, self.device, seed)
        self.control = Control(environment or Environment())
        self.emitters = []
        shared = StepParamsCache()
        trails = Trails(self.pool.capacity, self.device)
        self.coalescer = Coalescer(self.pool.capacity, self.device)
        self.emit = Emit(self, self.emitters)
        self.deform = DeformStage()
        self.body_frames = BodyFrames()
        self.wipers = []                   # BoundWiper, in the order added
        self.wipe = WipeStage(shared, self.wipers)
        if self.engine == "wgpu":
            from .webgpu import engine
            from .webgpu.stages import (WgpuAirStep, WgpuCoalesceStep, WgpuSurfaceStep,
                                        WgpuTrailStep, WgpuWipeStage)

            engine()                       # (no WebGPU here: say so now, not at the first step)

            self.air = WgpuAirStep()
            self.surface = WgpuSurfaceStep(shared, trails)
            self.trails = WgpuTrailStep(shared, trails, self.surface)
            self.coalesce = WgpuCoalesceStep(shared, self.coalescer, self.surface)
            self.wipe = WgpuWipeStage(shared, self.wipers, self.surface)
        else:
            self.air = AirStep()
            self.surface = SurfaceStep(shared, trails)
            self.trails = TrailStep(shared, trails)
            self.coalesce = CoalesceStep(shared, self.coalescer)

    # ------------------------------------------------------------------ the three parts
    @property
    def model(self) -> SceneModel:
        """The frozen model (made again by the builder after a body, material or parameter
        change)."""
        return self.builder.finalize()

    @property
    def bodies(self) -> list[Body]:
        return self.builder.bodies

    @property
    def params(self) -> SurfaceParams:
        return self.builder.params

    @params.setter
    def params(self, p: SurfaceParams):
        self.builder.set_params(p)

    @property
    def water(self) -> Water:
        return self.builder.water

    @water.setter
    def water(self, w: Water):
        self.builder.set_water(w)

    @property
    def environment(self) -> Environment:
        return self.control.environment

    @environment.setter
    def environment(self, env: Environment):
        self.control.environment = env

    @property
    def emitters(self) -> list:
        return self._emitters

    @emitters.setter
    def emitters(self, es):
        if not hasattr(self, "_emitters"):
            self._emitters = []
        self._emitters[:] = list(es)       # the emit stage holds this list

    @property
    def pool(self):
        return self.state.pool

    @property
    def time(self) -> float:
        return self.state.time

    @property
    def steps(self) -> int:
        return self.state.steps

    @property
    def rng(self):
        return self.state.rng

    @property
    def seed(self) -> int:
        return self.state.seed

    @property
    def added_mass(self) -> float:
        return self.state.added_mass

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
        body = self.builder.add_body(source, resolution=resolution, transform=transform,
                                     material=material, name=name, control=self.control)
        body.matrix(self.time)  # validate now
        return body

    def set_material(self, body, material: Material):
        """Give a body another material (its sleeping droplets wake)."""
        self.builder.set_material(self.body(body).index, material)

    def body(self, body) -> Body:
        """A body by :class:`Body`, index or name."""
        if isinstance(body, Body):
            return body
        if isinstance(body, (int, np.integer)) and not isinstance(body, bool) and \
                0 <= body < len(self.bodies):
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

    # ------------------------------------------------------------------ spawning
    def surface_spawn(self, body, faces, uv, mass, velocity=None) -> Spawn:
        """A batch of droplets on body-local ``faces`` at their ``uv`` points (validated)."""
        b = self.body(body)
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        n = len(uv)
        mass = np.broadcast_to(np.asarray(mass, dtype=float), (n,)).copy()
        if not np.isfinite(mass).all() or (mass <= 0).any():
            raise ParameterError("droplet mass must be positive and finite (kg)")
        faces = np.asarray(faces, dtype=np.int64).reshape(-1)
        pos = b.atlas.point_at(faces, uv)
        vel = np.zeros((n, 3)) if velocity is None else np.broadcast_to(
            np.asarray(velocity, dtype=float), (n, 3)).copy()
        if not np.isfinite(vel).all():
            raise ParameterError("droplet velocity must be finite (m/s)")
        return Spawn(body=b.index, position=pos, velocity=vel, mass=mass, face=faces, uv=uv)

    def air_spawn(self, positions, velocities, mass) -> Spawn:
        """A batch of droplets in the air at world ``positions`` (m) with world ``velocities``
        (m/s) (validated)."""
        x = np.atleast_2d(np.asarray(positions, dtype=float))
        n = len(x)
        v = np.broadcast_to(np.asarray(velocities, dtype=float), (n, 3))
        m = np.broadcast_to(np.asarray(mass, dtype=float), (n,)).copy()
        if not (np.isfinite(x).all() and np.isfinite(v).all()):
            raise ParameterError("air droplet positions and velocities must be finite")
        if not np.isfinite(m).all() or (m <= 0).any():
            raise ParameterError("droplet mass must be positive and finite (kg)")
        return Spawn(body=-1, position=x, velocity=v, mass=m)

    def scatter_spawn(self, body, n: int, mass) -> Spawn:
        """``n`` droplets at uniformly random points of the surface (area-weighted), seeded by
        the scene's generator; ``mass`` a value or a function (rng, n) -> masses."""
        b = self.body(body)
        a = b.atlas
        area = triangle_areas(a.vertices[a.faces])
        f = self.rng.choice(len(area), size=n, p=area / area.sum())
        r1, r2 = self.rng.random(n), self.rng.random(n)
        s = np.sqrt(r1)
        bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)
        uv = np.einsum("nk,nkd->nd", bary, a.uvs[a.face_uvs[f]])
        m = mass(self.rng, n) if callable(mass) else mass
        return self.surface_spawn(b, f, uv, m, None)

    def put(self, *spawns: Spawn) -> np.ndarray:
        """Scatter spawn batches into the pool (one allocation); returns their slots."""
        return scatter(self.model, self.state, [(None, s) for s in spawns if len(s)])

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
        return self.put(self.surface_spawn(body, faces, uv, mass, velocity))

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
        return self.put(self.air_spawn(positions, velocities, mass))

    def add_emitter(self, emitter):
        """Add an emitter (see :mod:`dropsim.emitters`); it is called at the start of each step."""
        emitter.bind(self)
        self.emitters.append(emitter)
        return emitter

    def set_heat(self, body, image, rate: float):
        """A heated zone (a heated windshield's grid, a warm hand): ``image`` (R, R) of values
        in [0, 1] over the body's atlas, rows by v (row 0 at v = 0: flip a picture, whose top
        row is v = 1), adds ``rate`` x image kg/(m s) to the evaporation of the body's drops
        there (dm/dt = -k a, the law of ``SurfaceParams.evaporation``); None removes it. With
        a heated zone no droplet sleeps. Both engines have it (the page does not yet)."""
        self.builder.set_heat(self.body(body).index, image, rate)

    def set_flow(self, body, flow):
        """A flow texture (the air over a car's glass from a CFD run, say): ``flow`` (R, R, 3)
        over the body's atlas, rows by v (row 0 at v = 0), the air's velocity over the surface
        per unit free-stream speed, in the body's frame and relative to its surface; the drops
        there then meet that times the speed of the wind relative to the body (its tangential
        part, in the boundary layer, as the free stream's would be) instead of the free
        stream. None removes it. Both engines have it (the page does not yet)."""
        self.builder.set_flow(self.body(body).index, flow)

    def set_deformation(self, body, deformation, *, fit_rigid: bool = True):
        """Make a body deform: ``deformation`` a :class:`dropsim.deform.Deformation`
        (:class:`~dropsim.deform.MeshSequence`, :class:`~dropsim.deform.GltfAnimation`) whose
        rest shape is the body's mesh, or a callable of time returning the atlas's vertices
        (V, 3, object space); None makes it rigid again. Each step then uses the surface as it
        is at that time (see :mod:`dropsim.deform`); ``fit_rigid``: the least-squares rigid
        motion of the points goes through the body's frame (False: all of it is deformation).
        On the WebGPU engine the GPU's tables are made again by the WGSL update
        (webgpu/deform.py; the Warp kernels keep the host's rows), and the surface and air
        steps and the wipers are WGSL's."""
        from .deform import DeformedBody, Deformation, PointsFunction

        b = self.body(body)
        mo = self.control.motions[b.index]
        if deformation is None:
            if mo.deform is not None:           # back to the rest shape, nothing moving
                mo.deform = None
                from .backend import host_write

                host_write(b.wp_mesh.points, b.atlas.vertices.astype(np.float32))
                b.wp_mesh.refit()
                self.builder.geometry_changed()
        else:
            if not isinstance(deformation, Deformation):
                from .geometry.mesh import Mesh

                a = b.atlas
                deformation = PointsFunction(deformation, Mesh(
                    vertices=a.vertices, faces=a.faces, uvs=a.uvs, face_uvs=a.face_uvs,
                    uv_source=np.zeros(len(a.uvs), np.int64), name=a.name))
            mo.deform = DeformedBody(deformation, b.atlas, fit_rigid=fit_rigid)
            mo.deform.pose(self.time)               # (validated now)
        mo.version += 1
        return mo.deform

    def add_wiper(self, wiper):
        """Add a :class:`dropsim.wipers.Wiper` (its ``body`` a name or index of this scene's
        bodies); it pushes droplets from the next step on, and the painters made after it
        wipe the wetness it passes."""
        from .wipers import BoundWiper, Wiper

        if not isinstance(wiper, Wiper):
            raise TypeError(f"add_wiper takes a dropsim.wipers.Wiper, not {type(wiper).__name__}")
        bw = BoundWiper.bind(wiper, self.body(wiper.body))
        self.wipers.append(bw)
        return bw

    def scatter(self, body, n: int, mass) -> np.ndarray:
        """``n`` droplets at uniformly random points of the surface (area-weighted), seeded."""
        return self.put(self.scatter_spawn(body, n, mass))

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float):
        """Advance every droplet by ``dt`` seconds (the algorithm box)."""
        dt = check_dt(dt)
        m, s, c = self.model, self.state, self.control
        self.emit.step(m, s, c, dt)
        self.deform.step(m, s, c, dt)
        self.body_frames.step(m, s, c, dt)
        self.air.step(m, s, c, dt)
        if m.bodies:
            self.surface.step(m, s, c, dt)
            self.trails.step(m, s, c, dt)
            self.wipe.step(m, s, c, dt)
            self.coalesce.step(m, s, c, dt)
        s.time += dt
        s.steps += 1

    def stages(self) -> tuple:
        """The stages in the order a step runs them."""
        return (self.emit, self.deform, self.body_frames, self.air, self.surface, self.trails, self.wipe,
                self.coalesce)

    def kill_height(self) -> float:
        """Height (m, world y) below which air droplets are lost: ``Environment.kill_plane``,
        or, when that is None, just below the lowest body at t = 0 (5 % of the bodies'
        extent, at least 1 cm; a moving body's reach counted from its bounding sphere)."""
        return self.air.kill_height(self.model, self.control)

    def bodies_height_range(self) -> tuple[float, float]:
        """Lowest and highest world y (m) of the bodies at t = 0; a moving body (a callable
        transform) counts with its bounding sphere, since it may turn or move."""
        return bodies_height_range(self.model)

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
    def snapshot(self) -> PoolSnapshot:
        """The pool read once: counts, mass budget, finite check, air droplets, checkpoint."""
        return self.state.snapshot()

    def droplets(self) -> dict:
        """Live droplets as numpy arrays, plus ``world`` positions (m), ``world_velocity``
        (m/s: for a surface droplet its velocity on the body plus the body's v + w x r) and
        ``island`` (the UV island of a surface droplet's triangle, -1 in the air)."""
        out = self.snapshot().live_fields()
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
            if b.deformation is not None:       # (on the surface as it is now)
                world[sel] = b.atlas.point_at(out["face"][sel] - b.face_offset,
                                              out["uv"][sel], b.points(self.time))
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

    def mass_budget(self, snapshot: PoolSnapshot | None = None) -> dict:
        """Where every kilogram is (float64 sums): surface, trails, air, lost to the ground,
        evaporated, joined to the wetness film; their ``total`` equals ``added`` (all mass ever
        put in) to round-off."""
        return (snapshot or self.snapshot()).mass_budget(self.added_mass)

    def counts(self, snapshot: PoolSnapshot | None = None) -> dict:
        """Droplets by phase now, and the event counters since the start."""
        return (snapshot or self.snapshot()).counts()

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

    def first_non_finite(self, snapshot: PoolSnapshot | None = None):
        """None, or (slot, id, phase, field) of the first live droplet with a NaN or infinite
        value (position, velocity, uv, mass)."""
        return (snapshot or self.snapshot()).first_non_finite()

    def check_finite(self, frame: int, snapshot: PoolSnapshot | None = None):
        """Raise :class:`NonFinite` naming the frame and the first live droplet with a NaN or
        infinite value (see :meth:`first_non_finite`)."""
        bad = self.first_non_finite(snapshot)
        if bad is not None:
            slot, did, phase, name = bad
            raise NonFinite(f"frame {frame}: droplet {did} ({phase}, slot {slot}) has a NaN or "
                            f"infinite {name}: the simulation blew up. Check the scene's extreme "
                            "values (gravity, wind, water, emitter velocities) or use a smaller "
                            "dt")

    # ------------------------------------------------------------------ checkpoints
    def get_state(self, snapshot: PoolSnapshot | None = None) -> dict:
        """Everything needed to continue the scene exactly (numpy arrays and plain values)."""
        return self.state.save(self.emitters, snapshot)

    def set_state(self, st: dict):
        """Restore a state from :meth:`get_state` into a scene built from the same spec; the
        stages forget what they kept (the next step writes every frame again)."""
        self.state.load(st, self.emitters)
        for stage in self.stages():
            stage.reset()
