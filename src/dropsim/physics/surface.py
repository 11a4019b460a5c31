"""Surface droplets: forces, Velocity-Verlet in texture space, the triangle walk and seam jumps.

A surface droplet is (face, uv) plus an object-space 3D velocity in the tangent plane. One step
(kernel :func:`integrate_surface`, one thread per droplet):

1. forces at the current position (the laws of :mod:`dropsim.physics.forces`): external F_e = m g + F_wind (drag on the
   air's velocity relative to the droplet, zero on the lee side); pressure P = -(F_e . N); normal
   balance F_N = P + F_a - m k_n(v) |v|^2 (eq. 16 with the curvature term written so that a
   frictionless droplet leaves a sphere at cos = 2/3); the tangential drive F_t; kinetic friction
   mu F_N (eqs. 17-18) and contact-line friction beta w eta |v| (Li et al. 2023) against the
   velocity; static pinning mu_s F_N + gamma w (cos theta_r - cos theta_a) (Furmidge);
2. leave the surface if F_N < 0;
3. move by d = v dt + a dt^2 / 2 (eq. 20) along the surface (:func:`dropsim.physics.walk.walk`:
   edges and seams by the hinge map, or eq. 24 in the paper's seam mode); at an open border the
   droplet leaves (:func:`dropsim.physics.convert.detach`);
4. forces again at the new position; v <- v + (a_n + a_n+1) dt / 2 (eq. 21), then the friction
   impulse, which can stop the droplet but never reverse it; velocity re-projected on the local
   tangent plane with its speed kept.

Trail requests (section 3.5) are written for :mod:`dropsim.physics.trails`; attraction from
the previous coalescence pass (``pool.attract``) enters as an extra tangential force.
:func:`integrate` is the stage's launch wrapper.
"""

from __future__ import annotations

from ..backend import warp
from .convert import detach
from .evaporate import evaporate, join_film
from .forces import wp_friction, wp_normal_force, wp_pinning_hold, wp_wind_drag
from .model import BodyState, StepParams, SurfaceModel, body_contact_radius
from .pool import PINNED, SURFACE, Pool
from .trails import TrailRequests
from .walk import (LEFT_BORDER, face_bary, interp_normal, keep_speed_tangent, normal_curvature,
                   point_on_face, tangent, walk)

wp = warp()

__all__ = ["integrate_surface", "integrate"]


@wp.func
def curvature_along(model: SurfaceModel, f: int, v: wp.vec3, speed: float) -> float:
    """k_n along the velocity (0 at rest)."""
    kn = float(0.0)
    if speed > 0.0:
        kn = normal_curvature(model, f, v / speed)
    return kn


@wp.func
def external_force(mf: float, g: wp.vec3, a: float, body: int, n: wp.vec3, v: wp.vec3,
                   bs: BodyState, sp: StepParams) -> wp.vec3:
    """F_e = m g + wind drag on the relative air velocity."""
    return mf * g + wp_wind_drag(a, bs.theta[body], bs.sin_theta[body], bs.cos_theta[body], n,
                                 bs.wind[body], bs.wind[body] - v, sp.rho_air, sp.cd)


@wp.kernel
def integrate_surface(model: SurfaceModel, bs: BodyState, sp: StepParams, pool: Pool,
                      req: TrailRequests):
    i = wp.tid()
    req.count[i] = 0
    if pool.phase[i] != SURFACE:
        return
    dt = sp.dt
    f = pool.face[i]
    p = pool.uv[i]
    v = pool.velocity[i]
    body = model.face_body[f]
    pool.age[i] = pool.age[i] + wp.float32(dt)
    if join_film(i, sp, pool) == 1:
        return

    # evaporation (diffusion-limited: dm/dt = -k a); the slot is freed when it is used up
    a = body_contact_radius(pool.mass[i], body, bs, sp)
    if sp.evaporation > 0.0:
        if evaporate(i, a, sp, pool) == 0:
            return
        a = body_contact_radius(pool.mass[i], body, bs, sp)
    m = pool.mass[i]
    mf = float(m)
    w = 2.0 * a
    g = bs.gravity[body]

    # forces at the current position
    l = face_bary(model, f, p)
    n = interp_normal(model, f, l)
    v = keep_speed_tangent(v, n)
    fe = external_force(mf, g, a, body, n, v, bs, sp)
    speed = wp.length(v)
    fN = wp_normal_force(fe, n, m, a, speed, curvature_along(model, f, v, speed),
                         bs.adhesion[body], sp.gamma)
    if fN < 0.0:
        detach(i, model, f, p, v, -fN, m, body, bs, sp, pool)
        return
    ft = tangent(fe + pool.attract[i], n)
    if speed <= sp.rest_speed:
        hold = wp_pinning_hold(bs.mu_s[body], fN, sp.gamma, w, bs.delta_cos[body])
        if wp.length(ft) <= hold:
            pool.velocity[i] = wp.vec3(0.0)
            pool.accel[i] = wp.vec3(0.0)
            pool.flags[i] = pool.flags[i] | PINNED
            pool.position[i] = point_on_face(model, f, l)
            return
    pool.flags[i] = pool.flags[i] & ~PINNED
    # direction of motion (or of the drive, when starting from rest)
    dirv = wp.vec3(0.0)
    if speed > 0.0:
        dirv = v / speed
    elif wp.length(ft) > 0.0:
        dirv = wp.normalize(ft)
    visc = bs.beta[body] * w * sp.eta
    fric0 = wp_friction(bs.mu_k[body], fN, visc, speed)
    a_drive = ft / mf
    a_tot = a_drive - (fric0 / mf) * dirv
    # no reversal within the step: if friction would stop the droplet, it covers half its
    # current velocity's distance and stops
    vpred = v + a_tot * dt
    d = v * dt + 0.5 * a_tot * (dt * dt)
    stops = speed > 0.0 and wp.dot(vpred, dirv) < 0.0 and wp.length(a_drive) * mf <= fric0
    if stops:
        d = 0.5 * v * dt

    # move along the surface
    # (the drive a_n is carried into the new frame the same way as the velocity)
    f2, p2, vrot, a_rot, status = walk(model, f, p, d, v, a_drive, sp.seam_mode, sp.max_walk)
    pool.face[i] = f2
    pool.uv[i] = p2
    if status == LEFT_BORDER:
        detach(i, model, f2, p2, vrot, 0.0, m, body, bs, sp, pool)
        return
    body2 = model.face_body[f2]
    l2 = face_bary(model, f2, p2)
    n2 = interp_normal(model, f2, l2)
    pool.position[i] = point_on_face(model, f2, l2)
    # trails (section 3.5): after every trail_spacing of path, a request to lay 2^n - 1 trail
    # droplets along that stretch, behind the rear contact line (dropsim.physics.trails)
    if sp.trail_count > 0 and speed > sp.trail_speed and m > wp.float64(sp.trail_min_mass):
        acc = pool.trail_acc[i] + wp.length(d)
        if acc >= sp.trail_spacing * a:
            acc = float(0.0)
            req.face[i] = f2
            req.uv[i] = p2
            req.back[i] = -wp.normalize(vrot)
            req.count[i] = sp.trail_count
        pool.trail_acc[i] = acc
    else:
        pool.trail_acc[i] = 0.0
    if stops:
        pool.velocity[i] = wp.vec3(0.0)
        pool.accel[i] = wp.vec3(0.0)
        return
    # forces at the new position (eq. 21)
    v1 = keep_speed_tangent(vrot, n2)
    fe2 = external_force(mf, g, a, body2, n2, v1, bs, sp)
    a_drive2 = tangent(fe2 + pool.attract[i], n2) / mf
    vnew = v1 + 0.5 * (tangent(a_rot, n2) + a_drive2) * dt
    s_new = wp.length(vnew)
    fN2 = wp_normal_force(fe2, n2, m, a, s_new, curvature_along(model, f2, vnew, s_new),
                          bs.adhesion[body2], sp.gamma)
    if s_new > 0.0:
        fric1 = wp_friction(bs.mu_k[body2], wp.max(fN2, 0.0), visc, s_new)
        imp = 0.5 * (fric0 + fric1) / mf * dt
        if imp >= s_new:
            vnew = wp.vec3(0.0)
        else:
            vnew = vnew * (1.0 - imp / s_new)
    vnew = keep_speed_tangent(vnew, n2)
    pool.velocity[i] = vnew
    pool.accel[i] = a_drive2
    if fN2 < 0.0:
        detach(i, model, f2, p2, vnew, -fN2, m, body2, bs, sp, pool)


def integrate(model: SurfaceModel, bs: BodyState, sp: StepParams, pool: Pool,
              requests: TrailRequests, n: int, device):
    """The surface stage: every surface droplet among slots < n, one step of ``sp.dt``."""
    wp.launch(integrate_surface, dim=n, inputs=[model, bs, sp, pool, requests], device=device)
