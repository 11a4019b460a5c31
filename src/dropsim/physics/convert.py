"""Conversions between the surface and the air (paper 3.3), with mass and momentum kept.

* :func:`detach` (surface -> air): the droplet's world position is its surface point lifted by
  its free-sphere radius along the normal; its world velocity is the tangential velocity plus
  the normal part of eq. (15) (the pull -F_N over the step) plus the rigid body's velocity at
  the point, v_origin + w x r.
* :func:`attach` (air -> surface): at a ray hit, a surface droplet with the tangential part of
  its velocity relative to the surface point (v_origin + w x r; eqs. 13-14); the normal momentum is absorbed and counted in
  ``pool.stats``.
"""

from __future__ import annotations

from ..backend import warp
from .model import BodyState, StepParams, SurfaceModel
from .pool import (AIR, EV_ATTACHED, EV_DETACHED, PINNED, ST_ABSORBED, ST_ATTACHED, SURFACE,
                   Pool)
from .shape import wp_free_radius
from .walk import face_bary, interp_normal, point_on_face, surface_velocity

wp = warp()

__all__ = ["detach", "attach"]


@wp.func
def detach(i: int, model: SurfaceModel, f: int, p: wp.vec2, v: wp.vec3, pull: float,
           m: wp.float64, body: int, bs: BodyState, sp: StepParams, pool: Pool, h: float):
    """Surface droplet i at (f, p) with object-space velocity v leaves the surface; ``pull``
    (-F_N) acted over the substep of h seconds."""
    l = face_bary(model, f, p)
    n = interp_normal(model, f, l)
    x = point_on_face(model, f, l)
    r_sphere = wp_free_radius(float(m), sp.rho)
    vn = wp.max(pull, 0.0) / float(m) * h
    R = bs.rot[body]
    pool.phase[i] = AIR
    pool.position[i] = R * (x + r_sphere * n) + bs.trans[body]
    # the surface's velocity at the point: v_origin + w x r, and a deforming surface's own
    # (object frame, then world)
    pool.velocity[i] = R * (v + vn * n + wp.cross(bs.omega[body], x)
                            + surface_velocity(model, f, l)) + bs.lin_vel[body]
    pool.flags[i] = pool.flags[i] & ~PINNED
    wp.atomic_add(pool.events, EV_DETACHED, 1)


@wp.func
def attach(i: int, pool: Pool, body: int, gf: int, l: wp.vec3, x_hit: wp.vec3, v_hit: wp.vec3,
           rot: wp.mat33, trans: wp.vec3, lin_vel: wp.vec3, ang_vel: wp.vec3,
           corner_uv: wp.array(dtype=wp.vec2), corner_nrm: wp.array(dtype=wp.vec3),
           corner_vel: wp.array(dtype=wp.vec3)):
    """Air droplet i lands on global face gf of ``body`` at barycentrics l, world point x_hit,
    world velocity v_hit; the body's frame is (rot, trans) moving at lin_vel and turning at
    ang_vel (world), so the surface point moves at lin_vel + ang_vel x (x_hit - trans)."""
    Rt = wp.transpose(rot)
    p = l[0] * corner_uv[3 * gf] + l[1] * corner_uv[3 * gf + 1] + l[2] * corner_uv[3 * gf + 2]
    n = wp.normalize(l[0] * corner_nrm[3 * gf] + l[1] * corner_nrm[3 * gf + 1] +
                     l[2] * corner_nrm[3 * gf + 2])
    # (relative to the surface point: the frame's motion, and a deforming surface's own)
    vs = l[0] * corner_vel[3 * gf] + l[1] * corner_vel[3 * gf + 1] + l[2] * corner_vel[3 * gf + 2]
    vo = Rt * (v_hit - lin_vel - wp.cross(ang_vel, x_hit - trans)) - vs
    vn = wp.dot(vo, n)
    m = float(pool.mass[i])
    pool.phase[i] = SURFACE
    pool.body[i] = body
    pool.face[i] = gf
    pool.uv[i] = p
    pool.position[i] = Rt * (x_hit - trans)
    pool.velocity[i] = vo - vn * n                      # eqs. (13)-(14)
    pool.accel[i] = wp.vec3(0.0)
    pool.flags[i] = 0
    pool.trail_acc[i] = 0.0
    pool.age[i] = wp.float32(0.0)        # (on the surface since now: coalescence's sweep)
    wp.atomic_add(pool.stats, ST_ABSORBED, wp.float64(m * wp.abs(vn)))
    wp.atomic_add(pool.stats, ST_ATTACHED, pool.mass[i])
    wp.atomic_add(pool.events, EV_ATTACHED, 1)
