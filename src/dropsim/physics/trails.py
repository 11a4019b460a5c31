"""Trails (paper 3.5): droplets left behind by fast ones.

The surface step writes a request into :class:`TrailRequests` each time a droplet faster than
``trail_speed`` has travelled ``trail_spacing`` contact radii; :func:`emit_trails` then lays
2^n - 1 trail droplets evenly along that stretch of path, behind the droplet's rear contact line
(distances a + s j / 2^n behind its centre, walked back along the surface), each taking
``trail_mass_fraction`` of its mass (taken from it, so mass is kept). Trails that do not fit in
the pool are counted in ``pool.overflow``.
"""

from __future__ import annotations

from ..backend import warp
from .model import BodyState, StepParams, SurfaceModel, body_contact_radius
from .pool import SURFACE, TRAIL, Pool
from .walk import ARRIVED, face_bary, point_on_face, walk

wp = warp()

__all__ = ["TrailRequests", "emit_trails", "Trails"]


@wp.struct
class TrailRequests:
    """Per slot: where the droplet was when it asked (face, uv), the direction behind it, and
    how many trail droplets to lay (0: none)."""

    face: wp.array(dtype=wp.int32)
    uv: wp.array(dtype=wp.vec2)
    back: wp.array(dtype=wp.vec3)
    count: wp.array(dtype=wp.int32)


@wp.kernel
def emit_trails(model: SurfaceModel, bs: BodyState, sp: StepParams, req: TrailRequests,
                pool: Pool):
    i = wp.tid()
    k = req.count[i]
    if k == 0:
        return
    f0 = req.face[i]
    p0 = req.uv[i]
    back = req.back[i]
    a = body_contact_radius(pool.mass[i], model.face_body[f0], bs, sp)
    span = sp.trail_spacing * a
    mt = pool.mass[i] * wp.float64(sp.trail_fraction)
    made = int(0)
    for j in range(k):
        dist = a + span * float(j + 1) / float(k + 1)
        ft, pt, _v, _u, st = walk(model, f0, p0, back * dist, wp.vec3(0.0), wp.vec3(0.0),
                                  sp.seam_mode, sp.max_walk)
        if st != ARRIVED:
            continue
        old = wp.atomic_sub(pool.free_top, 0, 1)
        if old <= 0:
            wp.atomic_add(pool.free_top, 0, 1)
            wp.atomic_add(pool.overflow, 0, 1)
            break
        s = pool.free_stack[old - 1]
        pool.phase[s] = SURFACE
        pool.face[s] = ft
        pool.uv[s] = pt
        pool.position[s] = point_on_face(model, ft, face_bary(model, ft, pt))
        pool.velocity[s] = wp.vec3(0.0)
        pool.accel[s] = wp.vec3(0.0)
        pool.mass[s] = mt
        pool.flags[s] = TRAIL
        pool.age[s] = wp.float32(0.0)
        pool.trail_acc[s] = wp.float32(0.0)
        pool.id[s] = wp.atomic_add(pool.next_id, 0, 1)
        made += 1
    pool.mass[i] = pool.mass[i] - wp.float64(made) * mt


class Trails:
    """The trail stage: owns the request arrays (one per pool slot) and launches the kernel."""

    def __init__(self, capacity: int, device):
        self.requests = TrailRequests()
        self.requests.face = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.requests.uv = wp.zeros(capacity, dtype=wp.vec2, device=device)
        self.requests.back = wp.zeros(capacity, dtype=wp.vec3, device=device)
        self.requests.count = wp.zeros(capacity, dtype=wp.int32, device=device)
        self.device = device

    def emit(self, model: SurfaceModel, bs: BodyState, sp: StepParams, pool: Pool, n: int):
        """Lay the trail droplets requested by the last surface step (slots < n)."""
        if sp.trail_count > 0:
            wp.launch(emit_trails, dim=n, inputs=[model, bs, sp, self.requests, pool],
                      device=self.device)
