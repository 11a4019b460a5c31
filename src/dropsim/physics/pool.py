"""The droplet pool: one structure-of-arrays of fixed capacity for every droplet in a scene.

Each slot has a ``phase``: FREE, SURFACE (on a body, in its texture space) or AIR (in world
space). Attaching or detaching flips the phase and rewrites a few fields in place; nothing in a
step allocates (a step still reads a few counters back on the CPU: the high-water mark, the
coalescence grid's size; on CUDA it visits the whole capacity instead). Free slots are kept on a stack
(``free_stack[:free_top]``) that kernels pop (trails) and push (merges, evaporation) with
atomics. Kernels take the whole pool as one :class:`Pool` struct (``DropletPool.struct``).

Fields (capacity N):

=========  ===========  =======  ==================================================
name       shape        dtype    meaning
=========  ===========  =======  ==================================================
phase      (N,)         int32    FREE 0, SURFACE 1, AIR 2
body       (N,)         int32    body index (SURFACE), or the body it left (AIR)
face       (N,)         int32    global triangle index (SURFACE)
uv         (N,)         vec2     texture coordinates on ``face`` (SURFACE)
position   (N,)         vec3     object space on a surface, world space in the air (m)
velocity   (N,)         vec3     object-space tangent vector on a surface, world in
                                 the air (m/s)
accel      (N,)         vec3     tangential acceleration of the drive at the current
                                 position (m/s^2, Velocity-Verlet state)
mass       (N,)         float64  kg
flags      (N,)         int32    PINNED 1, TRAIL 2
age        (N,)         float32  seconds since the droplet was made, or last landed
id         (N,)         int32    stable id, unique over the scene's life (-1 free)
evaporated (N,)         float64  kg evaporated by whatever occupied this slot (kept
                                 when the slot is freed, so the budget is exact)
trail_acc  (N,)         float32  path length (m) since the droplet last shed a trail
sleep_ser  (N,)         int32    ``sleep_serial``: its body's frame serial when it fell
                                 asleep (flag SLEEP 4: pinned, nothing has changed since)
=========  ===========  =======  ==================================================

Beside the slots: ``attract`` (N, vec3), the attraction force found by the last coalescence
pass; ``events`` (4, int32) counts of [detached, merged, attached, lost]; ``stats`` (4,
float64) [mass lost to the ground, absorbed normal momentum, attached mass, mass of trail droplets
that joined the wetness film].
"""

from __future__ import annotations

import numpy as np

from ..backend import host_write, warp

wp = warp()

FREE, SURFACE, AIR = 0, 1, 2
PINNED, TRAIL, SLEEP = 1, 2, 4
#: indices into DropletPool.events: [detached, merged, attached, lost]
EV_DETACHED, EV_MERGED, EV_ATTACHED, EV_LOST = 0, 1, 2, 3
#: indices into DropletPool.stats: [lost to the ground, absorbed normal momentum, attached mass,
#: mass of trail droplets that joined the wetness film]
ST_LOST, ST_ABSORBED, ST_ATTACHED, ST_FILM = 0, 1, 2, 3

FIELDS = {
    "phase": wp.int32, "body": wp.int32, "face": wp.int32, "uv": wp.vec2, "position": wp.vec3,
    "velocity": wp.vec3, "accel": wp.vec3, "mass": wp.float64, "flags": wp.int32,
    "age": wp.float32, "id": wp.int32, "evaporated": wp.float64, "trail_acc": wp.float32,
    "sleep_serial": wp.int32,
}


@wp.struct
class Pool:
    """Every array of a :class:`DropletPool`, as one kernel argument."""

    phase: wp.array(dtype=wp.int32)
    body: wp.array(dtype=wp.int32)
    face: wp.array(dtype=wp.int32)
    uv: wp.array(dtype=wp.vec2)
    position: wp.array(dtype=wp.vec3)
    velocity: wp.array(dtype=wp.vec3)
    accel: wp.array(dtype=wp.vec3)
    mass: wp.array(dtype=wp.float64)
    flags: wp.array(dtype=wp.int32)
    age: wp.array(dtype=wp.float32)
    id: wp.array(dtype=wp.int32)
    evaporated: wp.array(dtype=wp.float64)
    trail_acc: wp.array(dtype=wp.float32)
    sleep_serial: wp.array(dtype=wp.int32)
    free_stack: wp.array(dtype=wp.int32)
    free_top: wp.array(dtype=wp.int32)
    next_id: wp.array(dtype=wp.int32)
    overflow: wp.array(dtype=wp.int32)
    attract: wp.array(dtype=wp.vec3)
    events: wp.array(dtype=wp.int32)
    stats: wp.array(dtype=wp.float64)


@wp.func
def free_slot(pool: Pool, i: int):
    """Empty slot i (its mass already counted elsewhere) and push it on the free stack."""
    pool.mass[i] = wp.float64(0.0)
    pool.phase[i] = FREE
    pool.id[i] = -1
    slot = wp.atomic_add(pool.free_top, 0, 1)
    pool.free_stack[slot] = i


#: pool arrays beside FIELDS that a state file keeps as ``pool.NAME``
BOOKKEEPING = ("free_stack", "free_top", "next_id", "overflow")


class PoolFull(ValueError):
    """More droplets asked for than the pool has free slots."""


class DropletPool:
    """Fixed-capacity SoA droplet storage on one Warp device (see the module docstring)."""

    def __init__(self, capacity: int, device=None):
        if capacity < 1:
            raise ValueError(f"capacity={capacity}: must be at least 1")
        self.capacity = int(capacity)
        self.device = wp.get_device(device)
        device = self.device
        for name, dt in FIELDS.items():
            setattr(self, name, wp.zeros(self.capacity, dtype=dt, device=device))
        self.id.fill_(-1)
        # every slot free; popped from the top, so slot 0 is used first
        self.free_stack = wp.array(np.arange(self.capacity - 1, -1, -1, dtype=np.int32),
                                   dtype=wp.int32, device=device)
        self.free_top = wp.array([self.capacity], dtype=wp.int32, device=device)
        self.next_id = wp.zeros(1, dtype=wp.int32, device=device)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=device)  # trails not made: pool full
        self.attract = wp.zeros(self.capacity, dtype=wp.vec3, device=device)
        self.events = wp.zeros(4, dtype=wp.int32, device=device)
        self.stats = wp.zeros(4, dtype=wp.float64, device=device)
        self.min_top = self.capacity     # lowest free_top seen (see high_water)
        self.struct = Pool()
        for name in (*FIELDS, *BOOKKEEPING, "attract", "events", "stats"):
            setattr(self.struct, name, getattr(self, name))

    # ------------------------------------------------------------------ host access
    def numpy(self, live_only: bool = True) -> dict:
        """The pool as numpy arrays (copies); only occupied slots when ``live_only``."""
        out = {k: getattr(self, k).numpy().copy() for k in FIELDS}
        if live_only:
            keep = out["phase"] != FREE
            out = {k: (v if k == "evaporated" else v[keep]) for k, v in out.items()}
            out["slot"] = np.flatnonzero(keep)
        return out

    def high_water(self) -> int:
        """Slots that kernels must visit: every slot ever used (slots above it are all free).

        Free slots are popped from a stack whose bottom holds the never-used slots in
        descending order, so the never-used region is stack[:lowest top ever]. On CUDA the
        kernels visit the whole capacity instead, so a step needs no read-back.
        """
        if not self.device.is_cpu:
            return self.capacity
        top = int(self.free_top.numpy()[0])
        self.min_top = min(self.min_top, top)
        return max(self.capacity - self.min_top, 1)

    def state(self) -> dict:
        """Every array of the pool (copies), keyed as in a state file."""
        st = {f"pool.{k}": getattr(self, k).numpy().copy() for k in (*FIELDS, *BOOKKEEPING)}
        st.update({"pool.attract": self.attract.numpy().copy(),
                   "stats": self.stats.numpy().copy(),
                   "events": self.events.numpy().copy()})
        return st

    def restore(self, st: dict, min_top: int):
        """Load arrays saved by :meth:`state` (same capacity)."""
        for k in (*FIELDS, *BOOKKEEPING):
            getattr(self, k).assign(st[f"pool.{k}"])
        self.attract.assign(st["pool.attract"])
        self.stats.assign(st["stats"])
        self.events.assign(st["events"])
        self.min_top = int(min_top)

    @property
    def n_free(self) -> int:
        return int(self.free_top.numpy()[0])

    def allocate(self, n: int) -> np.ndarray:
        """Pop ``n`` free slots (host side, between steps) and give them fresh ids."""
        top = self.n_free
        if n > top:
            raise PoolFull(f"droplet pool full: asked for {n} slots, {top} free of "
                           f"{self.capacity}; raise the capacity ([simulation] capacity, or "
                           f"Scene(capacity=...))")
        stack = self.free_stack.numpy()
        slots = stack[top - n:top][::-1].copy()
        host_write(self.free_top, [top - n])
        nid = int(self.next_id.numpy()[0])
        host_write(self.id, np.arange(nid, nid + n, dtype=np.int32), slots)
        host_write(self.next_id, [nid + n])
        return slots

    def write(self, slots: np.ndarray, **fields):
        """Set fields of the given slots from numpy values (host side, between steps)."""
        for k, v in fields.items():
            host_write(getattr(self, k), v, slots)

