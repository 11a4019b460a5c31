"""Surface droplets: forces, implicit friction in substeps, the triangle walk and seam jumps.

A surface droplet is (face, uv) plus an object-space 3D velocity in the tangent plane of the
interpolated normal; kernel :func:`integrate_surface` takes one step of each (one thread per
droplet), :func:`integrate` is the stage's launch wrapper and :func:`substep_counts` tells on
the host how many substeps each droplet takes. The step's laws and substeps are described in
``docs/method.md`` ("The surface step").
"""

from __future__ import annotations

from ..backend import warp
from .convert import detach
from .evaporate import evaporate, join_film
from .forces import wp_friction, wp_normal_force, wp_pinning_hold, wp_wind_drag
from .model import BodyState, StepParams, SurfaceModel, body_contact_radius, flow_at, heat_at
from .pool import PINNED, SLEEP, SURFACE, Pool
from .trails import TrailRequests
from .walk import (LEFT_BORDER, face_bary, interp_normal, keep_speed_tangent, normal_curvature,
                   point_on_face, surface_accel, surface_velocity, tangent, walk)

wp = warp()

__all__ = ["integrate_surface", "integrate", "substep_counts", "transport"]


@wp.func
def curvature_along(model: SurfaceModel, f: int, v: wp.vec3, speed: float) -> float:
    """k_n along the velocity (0 at rest)."""
    kn = float(0.0)
    if speed > 0.0:
        kn = normal_curvature(model, f, v / speed)
    return kn


@wp.func
def transport(v: wp.vec3, n_from: wp.vec3, n_to: wp.vec3) -> wp.vec3:
    """Parallel transport of a tangent vector: the minimal rotation taking unit normal n_from
    to n_to, applied to v (never a projection, which would shrink it)."""
    c = wp.dot(n_from, n_to)
    ax = wp.cross(n_from, n_to)
    if c < -0.999:
        return keep_speed_tangent(v, n_to)
    return v * c + wp.cross(ax, v) + ax * (wp.dot(ax, v) / (1.0 + c))


@wp.func
def spin_accel(w: wp.vec3, al: wp.vec3, x: wp.vec3) -> wp.vec3:
    """The position-dependent frame terms at object point x: centrifugal -w x (w x x) and
    Euler -dw/dt x x."""
    return -wp.cross(w, wp.cross(w, x)) - wp.cross(al, x)


@wp.func
def frame_accel(x: wp.vec3, v: wp.vec3, n: wp.vec3, body: int, bs: BodyState) -> wp.vec3:
    """Acceleration of a droplet at object point x moving at v (tangent to n) in the body's
    frame from the frame's turning: centrifugal -w x (w x x), Euler -dw/dt x x, and the normal
    part of Coriolis -2 w x v. Coriolis' tangential part -2 (w . n) n x v only turns the
    velocity: :func:`substep` applies it as an exact rotation about n."""
    w = bs.omega[body]
    wt = w - wp.dot(w, n) * n
    return spin_accel(w, bs.alpha[body], x) - 2.0 * wp.cross(wt, v)


@wp.func
def air_drag(x: wp.vec3, v: wp.vec3, a: float, body: int, n: wp.vec3, bs: BodyState,
             sp: StepParams, vs: wp.vec3, uv: wp.vec2) -> wp.vec3:
    """Wind drag on the air's velocity relative to the droplet (the surface point moves with
    the body, w x x, and with its own deformation, vs), its tangential part in the boundary
    layer. With a flow texture the air over the surface at uv is the texture's (per unit
    free-stream speed, in the body's frame, relative to its surface) times the free stream's
    speed there, |wind - w x x|."""
    free = wp.vec3(0.0)
    rel = wp.vec3(0.0)
    if bs.flow_off[body] >= 0:
        u = wp.length(bs.wind[body] - wp.cross(bs.omega[body], x))
        free = u * flow_at(bs, body, uv) - vs
        rel = free - v
    else:
        free = bs.wind[body] - vs
        rel = free - wp.cross(bs.omega[body], x) - v
    return wp_wind_drag(a, bs.theta[body], bs.sin_theta[body], bs.cos_theta[body], n,
                        free, rel, sp.rho_air, sp.cd, sp.boundary_layer)


@wp.func
def radius_of_curvature(model: SurfaceModel, f: int) -> float:
    """1 / (largest normal curvature) of face f (Frobenius bound of its shape operator)."""
    S = model.face_shape[f]
    k = wp.sqrt(S[0, 0] * S[0, 0] + S[0, 1] * S[0, 1] + S[1, 0] * S[1, 0] + S[1, 1] * S[1, 1])
    return 1.0 / wp.max(k, 1.0e-6)


#: substep outcomes
MOVING, STOPPED, PINNED_AT_REST, LEFT = 0, 1, 2, 3


@wp.func
def substep(i: int, model: SurfaceModel, bs: BodyState, sp: StepParams, pool: Pool,
            f: int, p: wp.vec2, v: wp.vec3, h: float, m: wp.float64, a: float):
    """One substep of h seconds from (f, p) at velocity v (tangent at the interpolated normal).

    Forces at the start; friction and viscosity implicit: v' = e max(|v*| - F_c h / m, 0) /
    (1 + c h / m) with v* = v + F_t h / m, e = v* / |v*|, F_c = F_0 + mu_k F_N the velocity-
    independent resistance (Furmidge retention F_0 = gamma w dcos acts while sliding too, Li et
    al. 2023) and c = beta w eta; so friction can stop a droplet but never push it back, and a
    steady slide has no dt bias. The path is d = (v + v') h / 2, walked across edges and seams
    with the velocity carried by parallel transport. Returns (face, uv, v, drive, event)."""
    mf = float(m)
    body = model.face_body[f]
    w = 2.0 * a
    l = face_bary(model, f, p)
    n = interp_normal(model, f, l)
    x = point_on_face(model, f, l)
    drag = air_drag(x, v, a, body, n, bs, sp, surface_velocity(model, f, l), p)
    # (a deforming surface's own acceleration is an inertial force, as the frame's is)
    fe = mf * (bs.gravity[body] - surface_accel(model, f, l)
               + frame_accel(x, v, n, body, bs)) + drag
    speed = wp.length(v)
    # lift: a multiple of the tangential drag, off the surface (a drop is blown off when it
    # beats pressure and adhesion)
    fN = wp_normal_force(fe, n, m, a, speed, curvature_along(model, f, v, speed),
                         bs.adhesion[body], sp.gamma) - sp.lift_ratio * wp.length(
                             drag - wp.dot(drag, n) * n)
    if fN < 0.0:
        detach(i, model, f, p, v, -fN, m, body, bs, sp, pool, h)
        return f, p, v, wp.vec3(0.0), LEFT
    ft = tangent(fe + pool.attract[i], n)
    f0 = sp.gamma * w * bs.delta_cos[body]                 # Furmidge retention
    if speed <= sp.rest_speed:
        hold = wp_pinning_hold(bs.mu_s[body], fN, sp.gamma, w, bs.delta_cos[body])
        if wp.length(ft) <= hold:
            return f, p, wp.vec3(0.0), ft / mf, PINNED_AT_REST
    fc = wp_friction(bs.mu_k[body], fN, f0)
    visc = bs.beta[body] * w * sp.eta
    # Coriolis in the tangent plane turns the velocity by -2 (w . n) h about n (speed kept
    # exactly), split in halves around the kick of the other forces (Strang: second order)
    half = -wp.dot(bs.omega[body], n) * h
    vstar = v
    if half != 0.0:
        vstar = vstar * wp.cos(half) + wp.cross(n, vstar) * wp.sin(half)
    vstar = vstar + ft * (h / mf)
    if half != 0.0:
        vstar = vstar * wp.cos(half) + wp.cross(n, vstar) * wp.sin(half)
    s_star = wp.length(vstar)
    vnew = wp.vec3(0.0)
    event = STOPPED
    if s_star > fc * h / mf:
        vnew = vstar * ((1.0 - fc * h / (mf * s_star)) / (1.0 + visc * h / mf))
        event = MOVING
    d = 0.5 * (v + vnew) * h
    if wp.length(d) <= 0.0:
        return f, p, vnew, ft / mf, event
    nf = model.face_normal[f]
    f2, p2, v2, u2, status = walk(model, f, p, transport(d, n, nf), transport(vnew, n, nf),
                                  wp.vec3(0.0), sp.seam_mode, sp.max_walk)
    l2 = face_bary(model, f2, p2)
    n2 = interp_normal(model, f2, l2)
    v2 = transport(v2, model.face_normal[f2], n2)
    om = bs.omega[body]
    al = bs.alpha[body]
    if event == MOVING and (wp.length(om) > 0.0 or wp.length(al) > 0.0):
        # the centrifugal and Euler terms depend on position: trapezoidal in them (second
        # order), so a free droplet's path on a spinning body stays straight in the world
        x2 = point_on_face(model, f2, l2)
        c0 = transport(tangent(spin_accel(om, al, x), n), n, n2)
        c1 = tangent(spin_accel(om, al, x2), n2)
        v2 = v2 + 0.5 * h * (c1 - c0)
    if status == LEFT_BORDER:
        detach(i, model, f2, p2, v2, 0.0, m, model.face_body[f2], bs, sp, pool, h)
        return f2, p2, v2, wp.vec3(0.0), LEFT
    return f2, p2, v2, ft / mf, event


@wp.func
def substeps_for(model: SurfaceModel, f: int, speed: float, drive: float, dt: float, a: float,
                 sp: StepParams) -> int:
    """Substeps of a moving droplet: each moves at most substep_length contact radii and
    substep_curvature of the local radius of curvature."""
    L = speed * dt + 0.5 * drive * dt * dt
    lim = wp.min(wp.max(sp.substep_length * a, sp.substep_floor),
                 sp.substep_curvature * radius_of_curvature(model, f))
    n = int(wp.ceil(L / wp.max(lim, 1.0e-9)))
    return wp.clamp(n, 1, sp.max_substeps)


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
    was_pinned = (pool.flags[i] & PINNED) != 0
    pool.age[i] = pool.age[i] + wp.float32(dt)
    if join_film(i, sp, pool) == 1:
        return

    # asleep: pinned, and nothing that acts on it has changed since (its body's frame serial;
    # a search that changes its attraction, a merge or a landing clears the flag): it would
    # come out the same
    if (pool.flags[i] & SLEEP) != 0:
        if sp.sleep == 1 and bs.serial[body] == pool.sleep_serial[i]:
            pool.trail_acc[i] = 0.0
            return
        pool.flags[i] = pool.flags[i] & ~SLEEP
    # evaporation (diffusion-limited: dm/dt = -k a); the slot is freed when it is used up
    a = body_contact_radius(pool.mass[i], body, bs, sp)
    k_ev = sp.evaporation + heat_at(bs, body, p)           # (a heated zone adds to it)
    if k_ev > 0.0:
        if evaporate(i, a, k_ev, sp, pool) == 0:
            return
        a = body_contact_radius(pool.mass[i], body, bs, sp)
    m = pool.mass[i]
    n0 = interp_normal(model, f, face_bary(model, f, p))
    v = keep_speed_tangent(v, n0)
    speed0 = wp.length(v)
    nsub = int(1)
    if speed0 > sp.rest_speed or (pool.flags[i] & PINNED) == 0:
        drive = wp.length(pool.accel[i])
        nsub = substeps_for(model, f, speed0, drive, dt, a, sp)
    h = dt / float(nsub)
    path = float(0.0)
    fast = float(0.0)
    drive_acc = wp.vec3(0.0)
    event = MOVING
    for k in range(nsub):
        f0 = f
        p0 = p
        f, p, v, drive_acc, event = substep(i, model, bs, sp, pool, f, p, v, h, m, a)
        if event == LEFT:
            return
        if event == PINNED_AT_REST:
            break
        x0 = point_on_face(model, f0, face_bary(model, f0, p0))
        path = path + wp.length(point_on_face(model, f, face_bary(model, f, p)) - x0)
        fast = wp.max(fast, wp.length(v))
        if event == STOPPED:
            break
    pool.face[i] = f
    pool.uv[i] = p
    pool.velocity[i] = v
    pool.accel[i] = drive_acc
    l2 = face_bary(model, f, p)
    pool.position[i] = point_on_face(model, f, l2)
    if event == PINNED_AT_REST:
        pool.flags[i] = pool.flags[i] | PINNED
        # asleep only after a whole step at rest: a droplet that came to rest in this step
        # must first be seen by a neighbour search
        if sp.sleep == 1 and was_pinned and nsub == 1:
            pool.flags[i] = pool.flags[i] | SLEEP
            pool.sleep_serial[i] = bs.serial[body]
    else:
        pool.flags[i] = pool.flags[i] & ~PINNED
    # trails (section 3.5): after every trail_spacing of path, a request to lay 2^n - 1 trail
    # droplets along that stretch, behind the rear contact line (dropsim.physics.trails)
    if sp.trail_count > 0 and fast > sp.trail_speed and m > wp.float64(sp.trail_min_mass) \
            and wp.length(v) > 0.0:
        acc = pool.trail_acc[i] + path
        if acc >= sp.trail_spacing * a:
            acc = float(0.0)
            req.face[i] = f
            req.uv[i] = p
            req.back[i] = -wp.normalize(v)
            req.count[i] = sp.trail_count
        pool.trail_acc[i] = acc
    else:
        pool.trail_acc[i] = 0.0


def substep_counts(scene, dt: float):
    """Substeps each live surface droplet takes in its next step of ``dt`` (host twin of
    :func:`substeps_for`, from the droplets' speed and last drive; 1 for pinned droplets)."""
    import math

    import numpy as np

    from .pool import PINNED as _PINNED, SURFACE as _SURFACE
    from .shape import droplet_contact_radius

    d = scene.pool.numpy(live_only=True)
    surf = d["phase"] == _SURFACE
    if not surf.any():
        return np.zeros(0, dtype=int)
    p = scene.params
    face = d["face"][surf]
    shape = np.concatenate([b.atlas.shape for b in scene.bodies])[face]
    kmax = np.maximum(np.sqrt((shape ** 2).sum(axis=(1, 2))), 1e-6)
    body = scene.face_body(face)
    theta = np.array([math.radians(b.material.contact_angle) for b in scene.bodies])[body]
    a = droplet_contact_radius(d["mass"][surf], scene.water.density, theta, p.radius_law,
                               p.paper_radius_per_mass)
    speed = np.linalg.norm(d["velocity"][surf], axis=1)
    drive = np.linalg.norm(d["accel"][surf], axis=1)
    L = speed * dt + 0.5 * drive * dt * dt
    lim = np.minimum(np.maximum(p.substep_length * a, p.substep_floor), p.substep_curvature / kmax)
    n = np.clip(np.ceil(L / np.maximum(lim, 1e-9)), 1, p.max_substeps).astype(int)
    at_rest = (speed <= p.rest_speed) & ((d["flags"][surf] & _PINNED) != 0)
    n[at_rest] = 1
    return n


def integrate(model: SurfaceModel, bs: BodyState, sp: StepParams, pool: Pool,
              requests: TrailRequests, n: int, device):
    """The surface stage: every surface droplet among slots < n, one step of ``sp.dt``."""
    wp.launch(integrate_surface, dim=n, inputs=[model, bs, sp, pool, requests], device=device)
