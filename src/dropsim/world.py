"""What a scene is made of, split as Newton splits a simulation:

* :class:`SceneModel`: frozen; the bodies (atlas, mesh BVH, face offset), their materials, the
  surface model (every body's faces and seams on the device), the air step's view of the
  bodies, the surface parameters and the water. Made by :class:`ModelBuilder`, the one place
  that changes a body, a material or a parameter: each change rebuilds the parts that depend
  on it, and nothing is cached on an object's identity.
* :class:`DropletState`: what changes every step: the pool, time, step count, the random
  generator, the mass put in, and the emitters' own state; it saves and loads itself.
* :class:`Control`: what a user or the viewer steers while the scene runs: the environment
  (gravity, wind), each body's motion (its transform: fixed, keyframed, spinning, the
  viewer's tilt and spin).

Stages (:mod:`dropsim.stages`) take ``step(model, state, control, dt)``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from .backend import warp
from .geometry.atlas import Atlas, bake_cached
from .geometry.bvh import mesh_bvh
from .geometry.mesh import Mesh
from .geometry.transforms import angular_motion
from .params import Environment, Material, ParameterError, SurfaceParams, Water
from .physics import model as M
from .physics.pool import DropletPool
from .physics.snapshot import PoolSnapshot

wp = warp()

__all__ = ["BodyMotion", "Body", "SceneModel", "ModelBuilder", "DropletState", "Control",
           "Spawn", "load_body_source"]


def _rigid(m):
    return m[:3, :3], m[:3, 3]


class BodyMotion:
    """A body's transform: a 4x4 world-from-object matrix (checked once, when set) or a
    callable of time returning one (checked at every call)."""

    def __init__(self, name: str, transform=None):
        self.name = name
        self.version = 0          # bumped whenever the transform is replaced
        #: a deforming body's :class:`dropsim.deform.DeformedBody` (its rigid fit composes
        #: with the transform), or None
        self.deform = None
        self.set(np.eye(4) if transform is None else transform)

    def set(self, transform):
        if callable(transform):
            self.transform, self._fixed = transform, None
        else:
            self._fixed = self._check(transform, 0.0)
            self.transform = self._fixed.copy()
        self.version += 1

    @property
    def moving(self) -> bool:
        return self._fixed is None or self.deform is not None

    def _check(self, m, t):
        m = np.asarray(m, dtype=float)
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise ParameterError(f"body {self.name!r}: transform must be a finite 4x4 matrix")
        R = m[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or abs(np.linalg.det(R) - 1) > 1e-6:
            raise ParameterError(f"body {self.name!r}: the transform at t = {t:g} s is not rigid "
                                 "(rotation and translation); a constant scale is applied when "
                                 "the body is added, a scale that changes with time cannot be")
        return m

    def matrix(self, t: float) -> np.ndarray:
        if self.deform is not None:
            base = self._fixed if self._fixed is not None else self._check(self.transform(t), t)
            return base @ self.deform.pose(t)
        if self._fixed is not None:
            return self._fixed
        return self._check(self.transform(t), t)

    def motion(self, t: float, dt: float):
        """(R, origin, velocity, acceleration, angular velocity, angular acceleration) of the
        body's frame at t, world axes: central differences over dt for a callable transform
        or a deforming body's rigid fit (angular ones exact where the transform gives them),
        zero motion for a fixed one."""
        R0, t0 = _rigid(self.matrix(t))
        if not self.moving:
            z = np.zeros(3)
            return R0, t0, z, z, z, z
        Rm, tm = _rigid(self.matrix(t - dt))
        Rp, tp = _rigid(self.matrix(t + dt))
        vel, acc = (tp - tm) / (2 * dt), (tp - 2 * t0 + tm) / (dt * dt)
        tf = self.transform if self.deform is None else self.matrix
        w, al = angular_motion(tf, t, dt, rotations=(Rm, R0, Rp))
        return R0, t0, vel, acc, w, al


@dataclass(eq=False)
class Body:
    """One object of a scene: its atlas and mesh BVH (fixed), its material (changed through
    the scene's builder) and its motion (steered through the scene's control).

    ``body.material = m`` and ``body.transform = T`` work and go through those; the body's
    index and face offset place it in the scene's global face numbering."""

    atlas: Atlas
    name: str
    index: int
    face_offset: int
    wp_mesh: object = field(repr=False)
    _motion: BodyMotion = field(repr=False)
    _builder: "ModelBuilder" = field(repr=False)

    @property
    def material(self) -> Material:
        return self._builder.materials[self.index]

    @material.setter
    def material(self, m: Material):
        self._builder.set_material(self.index, m)

    @property
    def transform(self):
        return self._motion.transform

    @transform.setter
    def transform(self, T):
        self._motion.set(T)

    def matrix(self, t: float) -> np.ndarray:
        return self._motion.matrix(t)

    def motion(self, t: float, dt: float):
        return self._motion.motion(t, dt)

    @property
    def deformation(self):
        """The body's :class:`dropsim.deform.DeformedBody` (None: a rigid body)."""
        return self._motion.deform

    def points(self, t: float) -> np.ndarray:
        """(V, 3) the atlas's vertices at t in the object frame (a rigid body's are fixed)."""
        d = self._motion.deform
        return self.atlas.vertices if d is None else d.object_points(t)


@dataclass(frozen=True, eq=False)
class SceneModel:
    """The frozen part of a scene (see the module docstring); the version numbers tell the
    stages which of its device tables were made again.

    ``body_structs`` carries the materials on the device, and the per-body frame slots that the
    body-frame stage writes each step (rotation, translation, velocity, gravity and wind in the
    body frame, angular velocity and acceleration)."""

    device: object
    geometry_version: int     # bumped when a body is added (faces, seams, BVHs)
    structs_version: int      # bumped when body_structs is made again (a material changed)
    bodies: tuple
    materials: tuple
    params: SurfaceParams
    water: Water
    surface: M.SurfaceModel | None
    body_structs: M.BodyState | None
    air_bodies: M.AirBodies
    no_uv: object = field(repr=False)      # corner tables while there is no body
    no_nrm: object = field(repr=False)
    heated: bool = False                   # a body has a heated zone (no droplet sleeps)

    def corner_tables(self):
        """(corner uv, corner normal, corner velocity of a deforming surface) of every face,
        as the air step ray-casts them."""
        if self.surface is None:
            return self.no_uv, self.no_nrm, self.no_nrm
        return self.surface.corner_uv, self.surface.corner_nrm, self.surface.corner_vel


def load_body_source(source, transform, name):
    """(Mesh or Atlas, rigid transform or callable) of what :meth:`ModelBuilder.add_body` takes:
    a constant scale in the transform is applied to the mesh before baking."""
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
    return source, transform


class ModelBuilder:
    """Builds and rebuilds a :class:`SceneModel`. Each change marks the parts it touches;
    :meth:`finalize` rebuilds only those and returns the model (the same object while nothing
    changed)."""

    def __init__(self, device, params: SurfaceParams, water: Water):
        self.device = device
        self.params, self.water = params, water
        self.bodies: list[Body] = []
        self.materials: list[Material] = []
        self.heats: list = []              # per body None or (image, rate): heated zones
        self.flows: list = []              # per body None or (R, R, 3): flow textures
        self._model = None
        self._geometry = self._structs = None
        self._geometry_version = self._structs_version = 0
        self._stale_geometry = self._stale_materials = True
        self._no_uv = wp.zeros(3, dtype=wp.vec2, device=device)
        self._no_nrm = wp.zeros(3, dtype=wp.vec3, device=device)

    def add_body(self, source, *, resolution: int, transform, material, name, control) -> Body:
        source, transform = load_body_source(source, transform, name)
        if isinstance(source, Mesh):
            atlas, _ = bake_cached(source, resolution)
        elif isinstance(source, Atlas):
            atlas = source
        else:
            raise TypeError("add_body takes a dropsim Mesh or Atlas")
        material = material or Material()
        if not isinstance(material, Material):
            raise ParameterError(f"body {name or atlas.name!r}: material must be a "
                                 f"dropsim.params.Material, not {type(material).__name__}")
        name = name or atlas.name
        motion = BodyMotion(name, transform)      # validated now
        off = sum(len(b.atlas.faces) for b in self.bodies)
        body = Body(atlas=atlas, name=name, index=len(self.bodies), face_offset=off,
                    wp_mesh=mesh_bvh(atlas, self.device), _motion=motion, _builder=self)
        self.bodies.append(body)
        self.materials.append(material)
        self.heats.append(None)
        self.flows.append(None)
        control.motions.append(motion)
        self._stale_geometry = self._stale_materials = True
        self._model = None
        return body

    def geometry_changed(self):
        """The surface model and the air step's tables are made again from the atlases (a
        deforming body made rigid again)."""
        self._stale_geometry = True
        self._model = None

    def set_material(self, index: int, material: Material):
        if not isinstance(material, Material):
            raise ParameterError(f"material must be a dropsim.params.Material, not "
                                 f"{type(material).__name__}")
        if material != self.materials[index]:
            self.materials[index] = material
            self._stale_materials = True
            self._model = None

    def set_heat(self, index: int, image, rate: float):
        """A heated zone on body ``index``: ``image`` (R, R) in [0, 1], rows by v (row 0 at
        v = 0; a file's top row is v = 1), adding ``rate`` x image kg/(m s) to the
        evaporation there; None removes it."""
        if image is None:
            heat = None
        else:
            img = np.asarray(image, dtype=np.float32)
            if img.ndim != 2 or img.shape[0] != img.shape[1] or img.shape[0] < 1:
                raise ParameterError(f"heat image of shape {img.shape}: give a square (R, R) "
                                     "image of values in [0, 1]")
            if not np.isfinite(img).all() or img.min() < 0.0 or img.max() > 1.0:
                raise ParameterError("heat image: its values must be finite and in [0, 1] "
                                     f"(they are in [{float(np.nanmin(img)):.4g}, "
                                     f"{float(np.nanmax(img)):.4g}])")
            if isinstance(rate, bool) or not isinstance(rate, (int, float)) or \
                    not np.isfinite(rate) or not 0.0 <= rate <= 1.0:
                raise ParameterError(f"heat rate={rate!r}: must be a number in [0, 1] "
                                     "kg/(m s) (the evaporation added where the image is 1)")
            heat = (img, float(rate))
        self.heats[index] = heat
        self._stale_materials = True
        self._model = None

    def set_flow(self, index: int, flow):
        """A flow texture on body ``index``: (R, R, 3), rows by v (row 0 at v = 0), the air
        over its surface per unit free-stream speed, in the body's frame and relative to its
        surface; None removes it."""
        if flow is not None:
            f = np.asarray(flow, dtype=np.float64)
            if f.ndim != 3 or f.shape[0] != f.shape[1] or f.shape[0] < 1 or f.shape[2] != 3:
                raise ParameterError(f"flow texture of shape {f.shape}: give a square (R, R, 3) "
                                     "array of the air's velocity over the surface per unit "
                                     "free-stream speed (x, y, z in the body's frame)")
            if not np.isfinite(f).all():
                raise ParameterError("flow texture: its values must be finite (it has NaN or "
                                     "inf)")
            big = float(np.abs(f).max())
            if big > 10.0:
                raise ParameterError(f"flow texture: a value of {big:.4g} times the free "
                                     "stream; the air over a surface is at most a few times "
                                     "it (give it per unit free-stream speed, |values| <= 10)")
            flow = f.astype(np.float32)
        self.flows[index] = flow
        self._stale_materials = True
        self._model = None

    def set_params(self, params: SurfaceParams):
        if not isinstance(params, SurfaceParams):
            raise ParameterError(f"params must be a dropsim.params.SurfaceParams, not "
                                 f"{type(params).__name__}")
        if params != self.params:
            self.params = params
            self._model = None

    def set_water(self, water: Water):
        if not isinstance(water, Water):
            raise ParameterError(f"water must be a dropsim.params.Water, not "
                                 f"{type(water).__name__}")
        if water != self.water:
            self.water = water
            self._model = None

    def finalize(self) -> SceneModel:
        if self._model is not None:
            return self._model
        if self._stale_geometry:
            self._geometry = (M.build_model([b.atlas for b in self.bodies],
                                            device=self.device)[0] if self.bodies else None)
            self._air = M.air_bodies([b.wp_mesh.id for b in self.bodies],
                                     [b.face_offset for b in self.bodies], self.device)
            self._stale_geometry = False
            self._geometry_version += 1
        if self._stale_materials:
            self._structs = (M.pack_materials(self.materials, self.device, self.heats,
                                              self.flows)
                             if self.bodies else None)
            self._stale_materials = False
            self._structs_version += 1
        self._model = SceneModel(device=self.device, geometry_version=self._geometry_version,
                                 structs_version=self._structs_version,
                                 bodies=tuple(self.bodies), materials=tuple(self.materials),
                                 params=self.params, water=self.water, surface=self._geometry,
                                 body_structs=self._structs, air_bodies=self._air,
                                 no_uv=self._no_uv, no_nrm=self._no_nrm,
                                 heated=any(h is not None for h in self.heats))
        return self._model


@dataclass
class Spawn:
    """Droplets an emitter makes in one step, to be scattered into the pool at once: on a body
    (``body`` >= 0: body-local ``face``, ``uv``, object-space ``position``, tangent
    ``velocity``) or in the air (``body`` = -1: world ``position`` and ``velocity``)."""

    body: int
    position: np.ndarray
    velocity: np.ndarray
    mass: np.ndarray
    face: np.ndarray | None = None
    uv: np.ndarray | None = None

    def __len__(self):
        return len(self.mass)


class DropletState:
    """The pool and everything else a step changes; :meth:`save` and :meth:`load` give and take
    a checkpoint (numpy arrays and plain values)."""

    def __init__(self, capacity: int, device, seed: int):
        self.pool = DropletPool(capacity, device=device)
        self.time = 0.0
        self.steps = 0
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.added_mass = 0.0          # every kilogram ever put into the scene

    def snapshot(self) -> PoolSnapshot:
        """The pool read once (see :class:`dropsim.physics.snapshot.PoolSnapshot`), with the
        time it was read at (``time``, s)."""
        snap = PoolSnapshot(self.pool)
        snap.time = self.time
        return snap

    def save(self, emitters, snapshot: PoolSnapshot | None = None) -> dict:
        st = (snapshot or self.snapshot()).state()
        st["meta"] = {"time": self.time, "steps": self.steps, "added_mass": self.added_mass,
                      "min_top": self.pool.min_top, "rng": self.rng.bit_generator.state,
                      "emitters": [e.get_state() for e in emitters]}
        return st

    def load(self, st: dict, emitters):
        m = st["meta"]
        self.pool.restore(st, m["min_top"])
        self.time, self.steps, self.added_mass = m["time"], m["steps"], m["added_mass"]
        self.rng.bit_generator.state = m["rng"]
        for e, es in zip(emitters, m["emitters"]):
            e.set_state(es)


class Control:
    """What is steered while the scene runs: the environment (gravity, wind, gusts, kill plane)
    and each body's motion (``motions[i]``, the transform of body i)."""

    def __init__(self, environment: Environment):
        self.environment = environment
        self.motions: list[BodyMotion] = []

    @property
    def environment(self) -> Environment:
        return self._environment

    @environment.setter
    def environment(self, env: Environment):
        if not isinstance(env, Environment):
            raise ParameterError(f"environment must be a dropsim.params.Environment, not "
                                 f"{type(env).__name__}")
        self._environment = env

    def set_wind(self, wind):
        """Replace the mean wind (m/s, world axes; validated as a scene file's)."""
        self.environment = self.environment.replace(wind=tuple(float(x) for x in wind))

    def set_gravity(self, gravity):
        self.environment = self.environment.replace(gravity=tuple(float(x) for x in gravity))

    def set_transform(self, body: int, transform):
        self.motions[body].set(transform)

    def moved(self, body: int):
        """Say that body's callable transform changed its own settings (the viewer's tilt):
        what depends on its reach (the automatic kill plane) is worked out again."""
        self.motions[body].version += 1

    @property
    def motion_key(self) -> tuple:
        """Changes whenever a body's transform is replaced."""
        return tuple(m.version for m in self.motions)
