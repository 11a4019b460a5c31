"""The droplet pool: one structure-of-arrays of fixed capacity for every droplet in a scene.

Each slot has a ``phase``: FREE, SURFACE (on a body, in its texture space) or AIR (in world
space; in this release a droplet that leaves a surface becomes AIR and stays where it left,
with its 3D position and velocity, until the air step exists). Attaching or detaching flips the
phase and rewrites a few fields in place; nothing in a step allocates, so a CUDA graph can
capture a step. Free slots are kept on a stack (``free_stack[:free_top]``) that kernels pop
(trails) and push (merges, evaporation) with atomics.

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
age        (N,)         float32  seconds since the droplet was made
id         (N,)         int32    stable id, unique over the scene's life (-1 free)
evaporated (N,)         float64  kg evaporated by whatever occupied this slot (kept
                                 when the slot is freed, so the budget is exact)
trail_acc  (N,)         float32  path length (m) since the droplet last shed a trail
=========  ===========  =======  ==================================================
"""

from __future__ import annotations

import numpy as np

from ._warp import warp

wp = warp()

FREE, SURFACE, AIR = 0, 1, 2
PINNED, TRAIL = 1, 2

FIELDS = {
    "phase": wp.int32, "body": wp.int32, "face": wp.int32, "uv": wp.vec2, "position": wp.vec3,
    "velocity": wp.vec3, "accel": wp.vec3, "mass": wp.float64, "flags": wp.int32,
    "age": wp.float32, "id": wp.int32, "evaporated": wp.float64, "trail_acc": wp.float32,
}


class DropletPool:
    """Fixed-capacity SoA droplet storage on one Warp device (see the module docstring)."""

    def __init__(self, capacity: int, device=None):
        if capacity < 1:
            raise ValueError(f"capacity={capacity}: must be at least 1")
        self.capacity = int(capacity)
        self.device = device
        for name, dt in FIELDS.items():
            setattr(self, name, wp.zeros(self.capacity, dtype=dt, device=device))
        self.id.fill_(-1)
        # every slot free; popped from the top, so slot 0 is used first
        self.free_stack = wp.array(np.arange(self.capacity - 1, -1, -1, dtype=np.int32),
                                   dtype=wp.int32, device=device)
        self.free_top = wp.array([self.capacity], dtype=wp.int32, device=device)
        self.next_id = wp.zeros(1, dtype=wp.int32, device=device)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=device)  # trails not made: pool full

    # ------------------------------------------------------------------ host access
    def numpy(self, live_only: bool = True) -> dict:
        """The pool as numpy arrays (copies); only occupied slots when ``live_only``."""
        out = {k: getattr(self, k).numpy().copy() for k in FIELDS}
        if live_only:
            keep = out["phase"] != FREE
            out = {k: (v if k == "evaporated" else v[keep]) for k, v in out.items()}
            out["slot"] = np.flatnonzero(keep)
        return out

    @property
    def n_free(self) -> int:
        return int(self.free_top.numpy()[0])

    def allocate(self, n: int) -> np.ndarray:
        """Pop ``n`` free slots (host side, between steps) and give them fresh ids."""
        top = self.n_free
        if n > top:
            raise ValueError(f"droplet pool full: asked for {n} slots, {top} free of "
                             f"{self.capacity}; make the scene with a larger capacity")
        stack = self.free_stack.numpy()
        slots = stack[top - n:top][::-1].copy()
        self.free_top.assign(np.array([top - n], dtype=np.int32))
        nid = int(self.next_id.numpy()[0])
        ids = self.id.numpy().copy()
        ids[slots] = np.arange(nid, nid + n, dtype=np.int32)
        self.id.assign(ids)
        self.next_id.assign(np.array([nid + n], dtype=np.int32))
        return slots

    def write(self, slots: np.ndarray, **fields):
        """Set fields of the given slots from numpy values (host side, between steps)."""
        for k, v in fields.items():
            arr = getattr(self, k)
            a = arr.numpy().copy()
            a[slots] = v
            arr.assign(a)
