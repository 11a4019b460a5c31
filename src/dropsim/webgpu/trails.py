"""Trails on the WebGPU engine (``wgsl/trails.wgsl``): where each requested trail droplet
goes, walked back along the surface from the droplet that asked. Which slots they take, their
ids and the mass they take from the droplet are the pool's (:func:`lay`, on the host, in the
order the Warp engine's CPU kernel lays them).
"""

from __future__ import annotations

import numpy as np

from ..physics.pool import SURFACE, TRAIL
from .engine import line_groups

__all__ = ["GpuTrails", "lay", "MAX_TRAILS"]

#: the most trail droplets one request lays (2^6 - 1: trail_subdivision <= 6)
MAX_TRAILS = 64


class GpuTrails:
    """Trail places over the model tables of a :class:`~dropsim.webgpu.surface.SurfaceStep`."""

    def __init__(self, surface):
        self.s = surface
        self.engine = surface.engine

    def places(self, sp, bs, slots, count, face, uv, back, mass) -> dict:
        """For requests (slot, count, face, uv, back, mass: arrays, one a request), the
        (r, j) places: "arrived" (r, 64) bool, "face", "uv" (r, 64, 2), "position"."""
        e, s = self.engine, self.s
        n = len(slots)
        q = np.zeros((max(n, 1), 12), np.float32)
        qi = q.view(np.int32)
        qi[:n, 0], qi[:n, 1], qi[:n, 2] = slots, count, face
        q[:n, 3:5], q[:n, 5:8], q[:n, 8] = uv, back, mass
        outs = e.buffer(size=max(n, 1) * MAX_TRAILS * 8 * 4)
        u = e.uniform(int(n), int(sp.seam_mode), int(sp.max_walk), int(sp.radius_law),
                      float(sp.paper_k), float(sp.rho), float(sp.trail_spacing), 0.0)
        e.run("trails", line_groups(n), u, s.corners, s.faces, s.hes,
              e.buffer(s.bodies(bs)), e.buffer(q), outs)
        o = e.read(outs, np.float32, (max(n, 1), MAX_TRAILS, 8))[:n]
        return {"arrived": o[..., 0] == 1.0, "face": o.view(np.int32)[..., 1],
                "uv": o[..., 2:4], "position": o[..., 4:7]}


def lay(pool, requesters, count, places, fraction: float):
    """Lay the trail droplets of ``places`` into ``pool`` (host arrays) as the Warp kernel
    does on the CPU: requests in slot order, each's droplets in order, each taking the next
    slot off the free stack and ``fraction`` of the requester's mass (taken from it); a
    request that meets an empty pool counts one overflow and stops."""
    top = pool.free_top.numpy()
    stack = pool.free_stack.numpy()
    mass = pool.mass.numpy()
    nid = pool.next_id.numpy()
    fields = {k: getattr(pool, k).numpy() for k in ("phase", "face", "uv", "position",
                                                     "velocity", "accel", "flags", "age",
                                                     "trail_acc", "id")}
    frac = float(np.float32(fraction))         # (a float32 field of the step's parameters)
    for r, i in enumerate(requesters):
        k = int(count[r])
        mt = mass[i] * frac
        made = 0
        for j in np.flatnonzero(places["arrived"][r, :k]):
            if top[0] <= 0:
                pool.overflow.numpy()[0] += 1
                break
            s = int(stack[top[0] - 1])
            top[0] -= 1
            fields["phase"][s] = SURFACE
            fields["face"][s] = places["face"][r, j]
            fields["uv"][s] = places["uv"][r, j]
            fields["position"][s] = places["position"][r, j]
            fields["velocity"][s] = 0.0
            fields["accel"][s] = 0.0
            mass[s] = mt
            fields["flags"][s] = TRAIL
            fields["age"][s] = 0.0
            fields["trail_acc"][s] = 0.0
            fields["id"][s] = nid[0]
            nid[0] += 1
            made += 1
        mass[i] = mass[i] - float(made) * mt
