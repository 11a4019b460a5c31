"""The stages of a step, each with one signature: ``step(model, state, control, dt)`` and
``reset()`` (forget what it kept between steps: a scene that is loaded from a checkpoint or
started over resets its stages).

``model`` is the frozen :class:`dropsim.world.SceneModel`, ``state`` the
:class:`dropsim.world.DropletState`, ``control`` the :class:`dropsim.world.Control`. What a
stage keeps between steps is a copy of what it last wrote to the device (so that an unchanged
frame is not written again), keyed on values and version numbers, never on object identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .backend import host_write
from .physics import air, model as M, surface
from .physics.coalesce import Coalescer
from .physics.pool import AIR, SURFACE, PoolFull
from .physics.trails import Trails

__all__ = ["Emit", "BodyFrames", "FrameSet", "AirStep", "SurfaceStep", "TrailStep",
           "CoalesceStep", "StepParamsCache", "kill_height", "bodies_height_range"]


class Emit:
    """Stage 1: every emitter's droplets for the step starting now, scattered into the pool in
    one allocation (emitters return :class:`dropsim.world.Spawn` batches; ``context`` is what
    they read the scene through)."""

    def __init__(self, context, emitters: list):
        self.context, self.emitters = context, emitters

    def reset(self):
        pass

    def step(self, model, state, control, dt):
        batches = []
        for k, e in enumerate(self.emitters):
            for b in e.emit(self.context, state.time, dt) or ():
                batches.append((k, b))
        if not batches:
            return
        try:
            scatter(model, state, batches)
        except PoolFull as exc:
            k = exc.batch
            e = self.emitters[k]
            raise PoolFull(f"emitters[{k}] ({type(e).__name__}) at t = {state.time:.4g} s: "
                           f"{exc} or lower the emitter's rate "
                           f"({state.pool.capacity - state.pool.n_free} droplets alive: "
                           f"{self.context.counts_brief()})") from None


def scatter(model, state, batches):
    """Put spawn batches ((emitter index or None, Spawn), ...) into the pool at once: one
    allocation, one write of each field. Slots and ids are handed out in batch order."""
    sizes = [len(b) for _, b in batches]
    total = sum(sizes)
    if total == 0:
        return np.zeros(0, np.int32)
    pool = state.pool
    if total > pool.n_free:
        free = pool.n_free
        over = next(k for (k, _), c in zip(batches, np.cumsum(sizes)) if c > free)
        exc = PoolFull(f"droplet pool full: asked for {total} slots, {free} free of "
                       f"{pool.capacity}; raise the capacity ([simulation] capacity, or "
                       "Scene(capacity=...))")
        exc.batch = over         # the emitter (or caller's batch) that did not fit
        raise exc
    slots = pool.allocate(total)
    cols = {k: [] for k in ("phase", "body", "face", "uv", "position", "velocity", "mass")}
    for _, b in batches:
        n = len(b)
        on = b.body >= 0
        cols["phase"].append(np.full(n, SURFACE if on else AIR, np.int32))
        cols["body"].append(np.full(n, b.body if on else -1, np.int32))
        off = model.bodies[b.body].face_offset if on else 0
        cols["face"].append((np.asarray(b.face) + off) if on else np.full(n, -1))
        cols["uv"].append(np.asarray(b.uv, np.float32) if on else np.zeros((n, 2), np.float32))
        cols["position"].append(np.asarray(b.position, np.float32))
        cols["velocity"].append(np.asarray(b.velocity, np.float32))
        cols["mass"].append(np.asarray(b.mass, float))
        state.added_mass += float(np.asarray(b.mass, float).sum())
    pool.write(slots, **{k: np.concatenate(v) for k, v in cols.items()}, accel=0.0, flags=0,
               age=0.0, trail_acc=0.0)
    return slots


@dataclass
class FrameSet:
    """Each body's frame for one step (B bodies; object frame unless said): ``rot`` (B, 3, 3)
    world-from-object, ``trans`` (B, 3) world origin, ``lin_vel`` (B, 3) world velocity of the
    origin, ``gravity`` gravity minus the frame's acceleration, ``wind`` the air's velocity
    relative to the origin, ``omega`` / ``alpha`` angular velocity and acceleration, and
    ``omega_world`` the angular velocity in world axes."""

    rot: np.ndarray
    trans: np.ndarray
    lin_vel: np.ndarray
    gravity: np.ndarray
    wind: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    omega_world: np.ndarray

    def stacked(self) -> np.ndarray:
        """(B, 30) of every number, for comparing two frame sets body by body."""
        B = len(self.rot)
        return np.concatenate([self.rot.reshape(B, 9)] + [getattr(self, k) for k in (
            "trans", "lin_vel", "gravity", "wind", "omega", "alpha", "omega_world")], axis=1)


def body_frames(model, control, t, dt) -> FrameSet:
    B = len(model.bodies)
    fs = FrameSet(*(np.zeros((B, 3, 3)),) + tuple(np.zeros((B, 3)) for _ in range(7)))
    env = control.environment
    g = np.asarray(env.gravity)
    wind = env.wind_at(t)
    for i, mo in enumerate(control.motions):
        R0, t0, vel, acc, w, al = mo.motion(t, dt)
        fs.rot[i], fs.trans[i], fs.lin_vel[i] = R0, t0, vel
        fs.gravity[i] = R0.T @ (g - acc)    # droplets ride along: the frame's acceleration
        fs.wind[i] = R0.T @ (wind - vel)
        # turning frames: the surface step adds -w x (w x r) - dw/dt x r - 2 w x v
        fs.omega[i], fs.alpha[i] = R0.T @ w, R0.T @ al
        fs.omega_world[i] = w
    return fs


class BodyFrames:
    """Stage 2: each body's frame at this time, written to the device when it changed; a body
    whose frame (or material) changed wakes its sleeping droplets (its serial is bumped)."""

    def __init__(self):
        self.reset()

    def reset(self):
        self._structs_version = self._geometry_version = None
        self._written = self._air_written = None
        self._serial = np.zeros(0, np.int32)

    def step(self, model, state, control, dt):
        if not model.bodies:
            return
        fs = body_frames(model, control, state.time, dt)
        now = fs.stacked()
        if self._structs_version != model.structs_version:
            self._structs_version, self._written = model.structs_version, None
        deforming = any(mo.deform is not None for mo in control.motions)
        if self._written is None or deforming or not np.array_equal(now, self._written):
            M.write_frames(model.body_structs, fs)
            if self._written is None or len(self._serial) != len(now):
                changed = np.ones(len(now), bool)
            else:
                changed = ~np.all(now == self._written, axis=1)
            # (a deforming body changes every step: its droplets never sleep)
            changed |= np.array([mo.deform is not None for mo in control.motions], bool)
            if len(self._serial) != len(now):
                self._serial = np.zeros(len(now), np.int32)
            self._serial = (self._serial + changed).astype(np.int32)
            host_write(model.body_structs.serial, self._serial)
            self._written = now
        air_now = now[:, np.r_[0:15, 27:30]]           # rotation, origin, velocity, omega
        if self._geometry_version != model.geometry_version:
            self._geometry_version, self._air_written = model.geometry_version, None
        if self._air_written is None or not np.array_equal(air_now, self._air_written):
            M.write_air_frames(model.air_bodies, fs)
            self._air_written = air_now


def bodies_height_range(model) -> tuple[float, float]:
    """Lowest and highest world y (m) of the bodies at t = 0; a moving body (a callable
    transform) counts with its bounding sphere, since it may turn or move."""
    lows, highs = [], []
    for b in model.bodies:
        v = np.asarray(b.atlas.vertices)
        m = b.matrix(0.0)
        w = v @ m[:3, :3].T + m[:3, 3]
        lo, hi = w[:, 1].min(), w[:, 1].max()
        if b.deformation is not None:
            # a deforming body: its reach over its motion, sampled (a function's over 10 s)
            dur = b.deformation.deformation.duration
            for t in np.linspace(0.0, dur if np.isfinite(dur) else 10.0, 33)[1:]:
                m = b.matrix(t)
                y = (b.points(t) @ m[:3, :3].T + m[:3, 3])[:, 1]
                lo, hi = min(lo, y.min()), max(hi, y.max())
        if callable(b.transform):
            c = w.mean(0)
            r = np.linalg.norm(w - c, axis=1).max()
            lo, hi = min(lo, c[1] - r), max(hi, c[1] + r)
        lows.append(lo)
        highs.append(hi)
    return float(min(lows)), float(max(highs))


def kill_height(model, control) -> float:
    """Height (m, world y) below which air droplets are lost: ``Environment.kill_plane``,
    or, when that is None, just below the lowest body at t = 0 (5 % of the bodies'
    extent, at least 1 cm; a moving body's reach counted from its bounding sphere)."""
    if control.environment.kill_plane is not None:
        return float(control.environment.kill_plane)
    if not model.bodies:
        return -10.0
    lo, hi = bodies_height_range(model)
    return float(lo - max(0.01, 0.05 * (hi - lo)))


class AirStep:
    """Stage 3: air droplets: drag, Velocity-Verlet, ray casts against the bodies -> attach."""

    def __init__(self):
        self.reset()

    def reset(self):
        self._params_key = self._params = None
        self._kill_key = self._kill = None

    def kill_height(self, model, control) -> float:
        key = (model.geometry_version, control.motion_key, control.environment.kill_plane)
        if self._kill_key != key:
            self._kill, self._kill_key = kill_height(model, control), key
        return self._kill

    def params(self, model, state, control, dt) -> M.AirParams:
        """The step's AirParams (made again when what they are made of changes; the WebGPU
        engine's air step reads the same)."""
        env = control.environment
        key = (dt, env, model.water, tuple(env.wind_at(state.time)), len(model.bodies),
               self.kill_height(model, control))
        if self._params_key != key:
            self._params = M.air_params(env, model.water, state.time, dt, len(model.bodies),
                                        key[-1])
            self._params_key = key
        return self._params

    def step(self, model, state, control, dt):
        ap = self.params(model, state, control, dt)
        cuv, cn, cv = model.corner_tables()
        air.integrate(ap, model.air_bodies, cuv, cn, cv, state.pool.struct,
                      state.pool.high_water(), model.device)


class StepParamsCache:
    """The surface step's parameters for a dt (made again when dt, the parameters, the water
    or the environment change; the surface, trail and coalescence stages share it)."""

    def __init__(self):
        self.reset()

    def reset(self):
        self._key = self._sp = None

    def get(self, model, control, dt) -> M.StepParams:
        key = (dt, model.params, model.water, control.environment, model.heated)
        if self._key != key:
            self._sp = M.step_params(model.params, model.water, control.environment, dt)
            if model.heated:          # (a sleeping droplet would not evaporate in the heat)
                self._sp.sleep = 0
            self._key = key
        return self._sp


class SurfaceStep:
    """Stage 4: surface droplets: forces, Velocity-Verlet in uv, seam jumps, detachment; asks
    the trail stage for trail droplets behind fast ones."""

    def __init__(self, params: StepParamsCache, trails: Trails):
        self.params, self.trails = params, trails

    def reset(self):
        self.params.reset()

    def step(self, model, state, control, dt):
        surface.integrate(model.surface, model.body_structs, self.params.get(model, control, dt),
                          state.pool.struct, self.trails.requests, state.pool.high_water(),
                          model.device)


class TrailStep:
    """Stage 5: the trail droplets the surface stage asked for."""

    def __init__(self, params: StepParamsCache, trails: Trails):
        self.params, self.trails = params, trails

    def reset(self):
        pass

    def step(self, model, state, control, dt):
        self.trails.emit(model.surface, model.body_structs, self.params.get(model, control, dt),
                         state.pool.struct, state.pool.high_water())


class CoalesceStep:
    """Stage 6: attraction and merging of neighbours in object space (every
    ``coalesce_every`` steps)."""

    def __init__(self, params: StepParamsCache, coalescer: Coalescer):
        self.params, self.coalescer = params, coalescer

    def reset(self):
        self.coalescer.cell = None

    def step(self, model, state, control, dt):
        p = model.params
        if p.coalescence and state.steps % p.coalesce_every == 0:
            self.coalescer.run(model.surface, model.body_structs,
                               self.params.get(model, control, dt), state.pool,
                               state.pool.high_water(), p)
