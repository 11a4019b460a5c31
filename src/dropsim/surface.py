"""Surface droplets: forces, Velocity-Verlet in texture space, the triangle walk and seam jumps.

A surface droplet is (face, uv) plus an object-space 3D velocity in the tangent plane. One step
(kernel :func:`integrate_surface`, one thread per droplet):

1. forces at the current position (``surface_forces``): external F_e = m g + F_wind (drag on the
   air's velocity relative to the droplet, zero on the lee side); pressure P = -(F_e . N); normal
   balance F_N = P + F_a - m k_n(v) |v|^2 (eq. 16 with the curvature term written so that a
   frictionless droplet leaves a sphere at cos = 2/3); the tangential drive F_t; kinetic friction
   mu F_N (eqs. 17-18) and contact-line friction beta w eta |v| (Li et al. 2023) against the
   velocity; static pinning mu_s F_N + gamma w (cos theta_r - cos theta_a) (Furmidge);
2. leave the surface if F_N < 0;
3. move by d = v dt + a dt^2 / 2 (eq. 20) along the surface: ``walk`` follows the step across
   triangles; at an interior edge the rest of the step and the velocity are rotated about the
   edge into the next triangle's plane (the hinge map); at a seam the walk continues from the
   twin point on the partner island with the same hinge rotation (or, in the paper's mode,
   eq. 24: B' = P' + B - P in uv, the velocity kept in uv); at an open border the droplet leaves;
4. forces again at the new position; v <- v + (a_n + a_n+1) dt / 2 (eq. 21), then the friction
   impulse, which can stop the droplet but never reverse it; velocity re-projected on the local
   tangent plane with its speed kept.

Trail requests (section 3.5) are written for :func:`emit_trails`; attraction from the previous
coalescence pass enters as an extra tangential force.
"""

from __future__ import annotations

import numpy as np

from ._warp import warp
from .droplets import AIR, FREE, PINNED, SURFACE, TRAIL
from .raster import barycentric

wp = warp()

mat23 = wp.types.matrix(shape=(2, 3), dtype=wp.float32)
mat32 = wp.types.matrix(shape=(3, 2), dtype=wp.float32)

PI = 3.141592653589793


@wp.struct
class SurfaceModel:
    """Every body's faces and island-border half-edges, concatenated (global indices)."""

    corner_pos: wp.array(dtype=wp.vec3)     # (3F) object space
    corner_uv: wp.array(dtype=wp.vec2)      # (3F)
    corner_nrm: wp.array(dtype=wp.vec3)     # (3F) crease-aware vertex normals
    face_normal: wp.array(dtype=wp.vec3)    # (F)
    face_T: wp.array(dtype=wp.vec3)         # (F) tangent frame
    face_B: wp.array(dtype=wp.vec3)
    face_shape: wp.array(dtype=wp.mat22)    # (F) II in (T, B)
    face_J: wp.array(dtype=mat32)           # (F) [dP/du, dP/dv]
    face_pinv: wp.array(dtype=mat23)        # (F) (J^T J)^-1 J^T
    face_body: wp.array(dtype=wp.int32)     # (F)
    nbr: wp.array(dtype=wp.int32)           # (3F) face across edge c -> c+1 if UV-continuous
    nbr_corner: wp.array(dtype=wp.int32)    # (3F) that edge's corner in the neighbour
    border: wp.array(dtype=wp.int32)        # (3F) border half-edge id, -1 if interior
    he_face: wp.array(dtype=wp.int32)       # (H)
    he_corner: wp.array(dtype=wp.int32)     # (H)
    he_uv: wp.array(dtype=wp.vec2)          # (2H) uv of a, b
    he_twin: wp.array(dtype=wp.int32)       # (H) -1: open border
    he_twin_uv: wp.array(dtype=wp.vec2)     # (2H) twin's uv of a, b
    he_rot: wp.array(dtype=wp.mat33)        # (H) hinge rotation


@wp.struct
class BodyState:
    """Per body (B): material and the frame, refreshed from the host every step."""

    rot: wp.array(dtype=wp.mat33)           # world-from-object rotation
    trans: wp.array(dtype=wp.vec3)          # world position of the object origin
    lin_vel: wp.array(dtype=wp.vec3)        # world velocity of the object origin
    gravity: wp.array(dtype=wp.vec3)        # effective gravity in the object frame (g - a_body)
    wind: wp.array(dtype=wp.vec3)           # air velocity relative to the body, object frame
    mu_k: wp.array(dtype=float)
    mu_s: wp.array(dtype=float)
    cap_factor: wp.array(dtype=float)       # V = cap_factor R^3
    sin_theta: wp.array(dtype=float)
    cos_theta: wp.array(dtype=float)
    theta: wp.array(dtype=float)
    delta_cos: wp.array(dtype=float)        # pinning * (cos theta_r - cos theta_a)
    beta: wp.array(dtype=float)
    adhesion: wp.array(dtype=float)


@wp.struct
class StepParams:
    dt: float
    rho: float
    gamma: float
    eta: float
    rho_air: float
    cd: float
    radius_law: int          # 0 cap, 1 paper
    paper_k: float
    seam_mode: int           # 0 carry, 1 paper
    rest_speed: float
    trail_speed: float
    trail_count: int         # 2^n - 1
    trail_fraction: float
    trail_min_mass: float
    trail_spacing: float
    evaporation: float
    min_mass: float
    max_walk: int


# --------------------------------------------------------------------------- helpers
@wp.func
def contact_radius(m: wp.float64, body: int, bs: BodyState, sp: StepParams) -> float:
    """Contact radius a (m): spherical cap of the body's contact angle, or the paper's eq. 26."""
    if sp.radius_law == 1:
        return sp.paper_k * float(m)
    vol = float(m) / sp.rho
    R = wp.pow(vol / bs.cap_factor[body], 1.0 / 3.0)
    return R * bs.sin_theta[body]


@wp.func
def interp_normal(model: SurfaceModel, f: int, l: wp.vec3) -> wp.vec3:
    n = l[0] * model.corner_nrm[3 * f] + l[1] * model.corner_nrm[3 * f + 1] + l[2] * model.corner_nrm[3 * f + 2]
    return wp.normalize(n)


@wp.func
def point_on_face(model: SurfaceModel, f: int, l: wp.vec3) -> wp.vec3:
    return l[0] * model.corner_pos[3 * f] + l[1] * model.corner_pos[3 * f + 1] + l[2] * model.corner_pos[3 * f + 2]


@wp.func
def face_bary(model: SurfaceModel, f: int, p: wp.vec2) -> wp.vec3:
    return barycentric(p, model.corner_uv[3 * f], model.corner_uv[3 * f + 1], model.corner_uv[3 * f + 2])


@wp.func
def normal_curvature(model: SurfaceModel, f: int, d: wp.vec3) -> float:
    """k_n along unit tangent d: [d.T, d.B] II [d.T, d.B]^T."""
    x = wp.vec2(wp.dot(d, model.face_T[f]), wp.dot(d, model.face_B[f]))
    return wp.dot(x, model.face_shape[f] * x)


@wp.func
def tangent(v: wp.vec3, n: wp.vec3) -> wp.vec3:
    return v - wp.dot(v, n) * n


@wp.func
def keep_speed_tangent(v: wp.vec3, n: wp.vec3) -> wp.vec3:
    """Project v on the plane of n and restore its length (METHOD: re-projection keeps speed)."""
    s = wp.length(v)
    t = tangent(v, n)
    lt = wp.length(t)
    if lt > 1.0e-20:
        return t * (s / lt)
    return wp.vec3(0.0)


@wp.func
def hinge(axis: wp.vec3, n_from: wp.vec3, n_to: wp.vec3) -> wp.quat:
    """Rotation about the edge that takes one face's normal to the other's."""
    k = wp.normalize(axis)
    ang = wp.atan2(wp.dot(wp.cross(n_from, n_to), k), wp.dot(n_from, n_to))
    return wp.quat_from_axis_angle(k, ang)


@wp.func
def wind_drag(m: wp.float64, a: float, body: int, n: wp.vec3, rel: wp.vec3, bs: BodyState,
              sp: StepParams) -> wp.vec3:
    """Drag of the relative air velocity on the cap; zero where the surface faces away."""
    w = bs.wind[body]
    if wp.dot(w, n) > 0.0:
        return wp.vec3(0.0)
    th = bs.theta[body]
    R = a / bs.sin_theta[body]
    a_side = R * R * (th - bs.sin_theta[body] * bs.cos_theta[body])
    a_top = PI * a * a
    rn = wp.dot(rel, n)
    rt = rel - rn * n
    return 0.5 * sp.rho_air * sp.cd * wp.length(rel) * (a_side * rt + a_top * rn * n)


@wp.func
def normal_force(model: SurfaceModel, f: int, n: wp.vec3, fe: wp.vec3, m: wp.float64, a: float,
                 v: wp.vec3, body: int, bs: BodyState, sp: StepParams) -> float:
    """F_N = P + F_a - m k_n(v) |v|^2 with P = -(F_e . N)."""
    P = -wp.dot(fe, n)
    Fa = bs.adhesion[body] * sp.gamma * 2.0 * a
    s = wp.length(v)
    curv = float(0.0)
    if s > 0.0:
        curv = normal_curvature(model, f, v / s) * float(m) * s * s
    return P + Fa - curv


@wp.func
def walk(model: SurfaceModel, f0: int, p0: wp.vec2, d0: wp.vec3, v0: wp.vec3, u0: wp.vec3,
         seam_mode: int, max_walk: int):
    """Follow a 3D tangent step d0 from (f0, p0) across triangles, seams and borders, carrying
    two tangent vectors (v0, u0: velocity and acceleration) the same way.

    Returns (face, uv, v, u, status): status 0 arrived, 1 left through an open border (at the
    returned point), 2 gave up after ``max_walk`` edges.
    """
    f = f0
    p = p0
    d = d0
    v = v0
    u = u0
    status = int(2)
    entry = int(-1)
    for it in range(max_walk):
        a = model.corner_uv[3 * f]
        b = model.corner_uv[3 * f + 1]
        c = model.corner_uv[3 * f + 2]
        n = model.face_normal[f]
        L = wp.length(d)
        dt3 = tangent(d, n)
        lt = wp.length(dt3)
        if lt > 1.0e-30:
            d = dt3 * (L / lt)
        duv = model.face_pinv[f] * d
        q = p + duv
        l1 = barycentric(q, a, b, c)
        if l1[0] >= 0.0 and l1[1] >= 0.0 and l1[2] >= 0.0:
            p = q
            status = 0
            break
        l0 = barycentric(p, a, b, c)
        best = float(2.0)
        kb = int(-1)
        for k in range(3):
            if l1[k] < 0.0 and k != entry:
                den = l0[k] - l1[k]
                t = float(0.0)
                if den > 0.0:
                    t = wp.clamp(l0[k] / den, 0.0, 1.0)
                if t < best:
                    best = t
                    kb = k
        if kb < 0:  # only the entry edge is behind: numerically on it, step on inside
            p = q
            status = 0
            break
        t = best
        P = p + t * duv
        ce = (kb + 1) % 3
        hid = 3 * f + ce
        rest = d * (1.0 - t)
        nb = model.nbr[hid]
        if nb >= 0:
            e = model.corner_pos[3 * f + (ce + 1) % 3] - model.corner_pos[3 * f + ce]
            q_r = hinge(e, n, model.face_normal[nb])
            rest = wp.quat_rotate(q_r, rest)
            v = wp.quat_rotate(q_r, v)
            u = wp.quat_rotate(q_r, u)
            entry = (model.nbr_corner[hid] + 2) % 3
            f = nb
            p = P
        else:
            h = model.border[hid]
            tw = model.he_twin[h]
            if tw < 0:
                p = P
                status = 1
                break
            ua = model.he_uv[2 * h]
            ub = model.he_uv[2 * h + 1]
            e2 = ub - ua
            s = wp.clamp(wp.dot(P - ua, e2) / wp.dot(e2, e2), 0.0, 1.0)
            P2 = model.he_twin_uv[2 * h] + s * (model.he_twin_uv[2 * h + 1] - model.he_twin_uv[2 * h])
            nf = model.he_face[tw]
            if seam_mode == 0:
                R = model.he_rot[h]
                rest = R * rest
                v = R * v
                u = R * u
            else:  # eq. (24): the uv remainder and the uv velocity are kept as they are
                rest = model.face_J[nf] * (duv * (1.0 - t))
                v = model.face_J[nf] * (model.face_pinv[f] * v)
                u = model.face_J[nf] * (model.face_pinv[f] * u)
            entry = (model.he_corner[tw] + 2) % 3
            f = nf
            p = P2
        d = rest
    return f, p, v, u, status


@wp.func
def detach(i: int, model: SurfaceModel, f: int, p: wp.vec2, v: wp.vec3, pull: float,
           m: wp.float64, body: int, bs: BodyState, sp: StepParams,
           phase: wp.array(dtype=wp.int32), position: wp.array(dtype=wp.vec3),
           velocity: wp.array(dtype=wp.vec3), flags: wp.array(dtype=wp.int32)):
    """Surface -> air: world position lifted by the droplet's radius along the normal; world
    velocity = tangential velocity + the normal part of eq. (15) + the body's velocity."""
    l = face_bary(model, f, p)
    n = interp_normal(model, f, l)
    x = point_on_face(model, f, l)
    r_sphere = wp.pow(3.0 * float(m) / (4.0 * PI * sp.rho), 1.0 / 3.0)
    vn = wp.max(pull, 0.0) / float(m) * sp.dt
    R = bs.rot[body]
    phase[i] = AIR
    position[i] = R * (x + r_sphere * n) + bs.trans[body]
    velocity[i] = R * (v + vn * n) + bs.lin_vel[body]
    flags[i] = flags[i] & ~PINNED


# --------------------------------------------------------------------------- kernels
@wp.kernel
def integrate_surface(
    model: SurfaceModel, bs: BodyState, sp: StepParams,
    ext_force: wp.array(dtype=wp.vec3),
    # outputs (and state)
    phase: wp.array(dtype=wp.int32), face: wp.array(dtype=wp.int32), uv: wp.array(dtype=wp.vec2),
    position: wp.array(dtype=wp.vec3), velocity: wp.array(dtype=wp.vec3),
    accel: wp.array(dtype=wp.vec3), mass: wp.array(dtype=wp.float64),
    flags: wp.array(dtype=wp.int32), age: wp.array(dtype=wp.float32), ids: wp.array(dtype=wp.int32),
    evaporated: wp.array(dtype=wp.float64), trail_acc: wp.array(dtype=wp.float32),
    free_stack: wp.array(dtype=wp.int32),
    free_top: wp.array(dtype=wp.int32), trail_face: wp.array(dtype=wp.int32),
    trail_uv: wp.array(dtype=wp.vec2), trail_d: wp.array(dtype=wp.vec3),
    trail_n: wp.array(dtype=wp.int32), events: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    trail_n[i] = 0
    if phase[i] != SURFACE:
        return
    dt = sp.dt
    f = face[i]
    p = uv[i]
    v = velocity[i]
    m = mass[i]
    body = model.face_body[f]
    age[i] = age[i] + wp.float32(dt)

    # evaporation (diffusion-limited: dm/dt = -k a)
    a = contact_radius(m, body, bs, sp)
    if sp.evaporation > 0.0:
        dm = wp.float64(sp.evaporation * a * dt)
        if m - dm < wp.float64(sp.min_mass):
            evaporated[i] = evaporated[i] + m
            mass[i] = wp.float64(0.0)
            phase[i] = FREE
            ids[i] = -1
            slot = wp.atomic_add(free_top, 0, 1)
            free_stack[slot] = i
            return
        m = m - dm
        evaporated[i] = evaporated[i] + dm
        mass[i] = m
        a = contact_radius(m, body, bs, sp)
    mf = float(m)
    w = 2.0 * a
    g = bs.gravity[body]

    # forces at the current position
    l = face_bary(model, f, p)
    n = interp_normal(model, f, l)
    v = keep_speed_tangent(v, n)
    fe = mf * g + wind_drag(m, a, body, n, bs.wind[body] - v, bs, sp)
    fN = normal_force(model, f, n, fe, m, a, v, body, bs, sp)
    if fN < 0.0:
        detach(i, model, f, p, v, -fN, m, body, bs, sp, phase, position, velocity, flags)
        wp.atomic_add(events, 0, 1)
        return
    ft = tangent(fe + ext_force[i], n)
    speed = wp.length(v)
    if speed <= sp.rest_speed:
        hold = bs.mu_s[body] * fN + sp.gamma * w * bs.delta_cos[body]
        if wp.length(ft) <= hold:
            velocity[i] = wp.vec3(0.0)
            accel[i] = wp.vec3(0.0)
            flags[i] = flags[i] | PINNED
            position[i] = point_on_face(model, f, l)
            return
    flags[i] = flags[i] & ~PINNED
    # direction of motion (or of the drive, when starting from rest)
    dirv = wp.vec3(0.0)
    if speed > 0.0:
        dirv = v / speed
    elif wp.length(ft) > 0.0:
        dirv = wp.normalize(ft)
    visc = bs.beta[body] * w * sp.eta
    fric0 = bs.mu_k[body] * fN + visc * speed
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
    face[i] = f2
    uv[i] = p2
    if status == 1:
        detach(i, model, f2, p2, vrot, 0.0, m, body, bs, sp, phase, position, velocity, flags)
        wp.atomic_add(events, 0, 1)
        return
    body2 = model.face_body[f2]
    l2 = face_bary(model, f2, p2)
    n2 = interp_normal(model, f2, l2)
    position[i] = point_on_face(model, f2, l2)
    # trails (section 3.5): after every trail_spacing of path, a request to lay 2^n - 1 trail
    # droplets along that stretch, behind the rear contact line (emit_trails)
    if sp.trail_count > 0 and speed > sp.trail_speed and m > wp.float64(sp.trail_min_mass):
        acc = trail_acc[i] + wp.length(d)
        if acc >= sp.trail_spacing * a:
            acc = float(0.0)
            trail_face[i] = f2
            trail_uv[i] = p2
            trail_d[i] = -wp.normalize(vrot)
            trail_n[i] = sp.trail_count
        trail_acc[i] = acc
    else:
        trail_acc[i] = 0.0
    if stops:
        velocity[i] = wp.vec3(0.0)
        accel[i] = wp.vec3(0.0)
        return
    # forces at the new position (eq. 21)
    v1 = keep_speed_tangent(vrot, n2)
    fe2 = mf * g + wind_drag(m, a, body2, n2, bs.wind[body2] - v1, bs, sp)
    a_drive2 = tangent(fe2 + ext_force[i], n2) / mf
    vnew = v1 + 0.5 * (tangent(a_rot, n2) + a_drive2) * dt
    fN2 = normal_force(model, f2, n2, fe2, m, a, vnew, body2, bs, sp)
    s_new = wp.length(vnew)
    if s_new > 0.0:
        fric1 = bs.mu_k[body2] * wp.max(fN2, 0.0) + visc * s_new
        imp = 0.5 * (fric0 + fric1) / mf * dt
        if imp >= s_new:
            vnew = wp.vec3(0.0)
        else:
            vnew = vnew * (1.0 - imp / s_new)
    vnew = keep_speed_tangent(vnew, n2)
    velocity[i] = vnew
    accel[i] = a_drive2
    if fN2 < 0.0:
        detach(i, model, f2, p2, vnew, -fN2, m, body2, bs, sp, phase, position, velocity, flags)
        wp.atomic_add(events, 0, 1)


@wp.kernel
def emit_trails(
    model: SurfaceModel, bs: BodyState, sp: StepParams,
    trail_face: wp.array(dtype=wp.int32), trail_uv: wp.array(dtype=wp.vec2),
    trail_d: wp.array(dtype=wp.vec3), trail_n: wp.array(dtype=wp.int32),
    # outputs
    phase: wp.array(dtype=wp.int32), face: wp.array(dtype=wp.int32), uv: wp.array(dtype=wp.vec2),
    position: wp.array(dtype=wp.vec3), velocity: wp.array(dtype=wp.vec3),
    accel: wp.array(dtype=wp.vec3), mass: wp.array(dtype=wp.float64),
    flags: wp.array(dtype=wp.int32), age: wp.array(dtype=wp.float32), ids: wp.array(dtype=wp.int32),
    trail_acc: wp.array(dtype=wp.float32),
    free_stack: wp.array(dtype=wp.int32), free_top: wp.array(dtype=wp.int32),
    next_id: wp.array(dtype=wp.int32), overflow: wp.array(dtype=wp.int32),
):
    """Section 3.5: 2^n - 1 trail droplets laid evenly along the last ``trail_spacing`` contact
    radii of path behind the droplet's rear contact line (distances a + s j / 2^n behind its
    centre, walked back along the surface), each taking ``trail_fraction`` of its mass (taken
    from it, so mass is kept)."""
    i = wp.tid()
    k = trail_n[i]
    if k == 0:
        return
    f0 = trail_face[i]
    p0 = trail_uv[i]
    back = trail_d[i]
    a = contact_radius(mass[i], model.face_body[f0], bs, sp)
    span = sp.trail_spacing * a
    mt = mass[i] * wp.float64(sp.trail_fraction)
    made = int(0)
    for j in range(k):
        dist = a + span * float(j + 1) / float(k + 1)
        ft, pt, _v, _u, st = walk(model, f0, p0, back * dist, wp.vec3(0.0), wp.vec3(0.0),
                                  sp.seam_mode, sp.max_walk)
        if st != 0:
            continue
        old = wp.atomic_sub(free_top, 0, 1)
        if old <= 0:
            wp.atomic_add(free_top, 0, 1)
            wp.atomic_add(overflow, 0, 1)
            break
        s = free_stack[old - 1]
        phase[s] = SURFACE
        face[s] = ft
        uv[s] = pt
        position[s] = point_on_face(model, ft, face_bary(model, ft, pt))
        velocity[s] = wp.vec3(0.0)
        accel[s] = wp.vec3(0.0)
        mass[s] = mt
        flags[s] = TRAIL
        age[s] = wp.float32(0.0)
        trail_acc[s] = wp.float32(0.0)
        ids[s] = wp.atomic_add(next_id, 0, 1)
        made += 1
    mass[i] = mass[i] - wp.float64(made) * mt


@wp.kernel
def grid_points(model: SurfaceModel, bs: BodyState, sp: StepParams,
                phase: wp.array(dtype=wp.int32), face: wp.array(dtype=wp.int32),
                position: wp.array(dtype=wp.vec3), mass: wp.array(dtype=wp.float64),
                # outputs
                points: wp.array(dtype=wp.vec3), groups: wp.array(dtype=wp.int32),
                radius: wp.array(dtype=float)):
    """Points, groups (body, -1 for no surface droplet) and contact radii for the hash grid."""
    i = wp.tid()
    points[i] = position[i]
    if phase[i] == SURFACE:
        b = model.face_body[face[i]]
        groups[i] = b
        radius[i] = contact_radius(mass[i], b, bs, sp)
    else:
        groups[i] = -1
        radius[i] = 0.0


@wp.kernel
def find_partners(
    grid: wp.uint64, model: SurfaceModel, sp: StepParams, a_max: float,
    attraction: float, merge_distance: float,
    phase: wp.array(dtype=wp.int32), face: wp.array(dtype=wp.int32),
    points: wp.array(dtype=wp.vec3), radius: wp.array(dtype=float),
    # outputs
    partner: wp.array(dtype=wp.int32), ext_force: wp.array(dtype=wp.vec3),
):
    """Neighbours in object space (hash grid): attraction within the sum of contact radii,
    and the nearest neighbour within the merge distance as merge partner."""
    i = wp.tid()
    partner[i] = -1
    ext_force[i] = wp.vec3(0.0)
    if phase[i] != SURFACE:
        return
    body = model.face_body[face[i]]
    xi = points[i]
    ai = radius[i]
    best = float(1.0e30)
    bj = int(-1)
    force = wp.vec3(0.0)
    q = wp.hash_grid_query(grid, xi, ai + a_max, body)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        if j == i:
            continue
        dx = points[j] - xi
        aj = radius[j]
        reach = ai + aj
        d2 = wp.dot(dx, dx)
        if d2 >= reach * reach:
            continue
        dist = wp.sqrt(d2)
        if dist > 0.0:
            force = force + attraction * sp.gamma * 2.0 * wp.min(ai, aj) * dx / dist
        if dist < merge_distance * reach:
            if dist < best or (dist == best and j < bj):
                best = dist
                bj = j
    partner[i] = bj
    ext_force[i] = force


@wp.kernel
def merge_pairs(
    model: SurfaceModel, sp: StepParams, partner: wp.array(dtype=wp.int32),
    points: wp.array(dtype=wp.vec3),
    # outputs
    phase: wp.array(dtype=wp.int32), face: wp.array(dtype=wp.int32), uv: wp.array(dtype=wp.vec2),
    position: wp.array(dtype=wp.vec3), velocity: wp.array(dtype=wp.vec3),
    mass: wp.array(dtype=wp.float64), flags: wp.array(dtype=wp.int32),
    ids: wp.array(dtype=wp.int32), free_stack: wp.array(dtype=wp.int32),
    free_top: wp.array(dtype=wp.int32), events: wp.array(dtype=wp.int32),
):
    """Mutual nearest partners merge (the lower slot keeps the droplet): mass and momentum are
    conserved; the droplet sits at the centre of mass, walked from the heavier one."""
    i = wp.tid()
    j = partner[i]
    if j < 0 or j < i or partner[j] != i:
        return
    mi = mass[i]
    mj = mass[j]
    m = mi + mj
    vi = velocity[i]
    vj = velocity[j]
    vel = (float(mi) * vi + float(mj) * vj) / float(m)
    # centre of mass: from the heavier droplet, towards the lighter, by m_light / m
    src = i
    dst = j
    ml = mj
    if mj > mi:
        src = j
        dst = i
        ml = mi
    d = (points[dst] - points[src]) * float(ml / m)
    fs, ps, _v, _u, st = walk(model, face[src], uv[src], d, wp.vec3(0.0), wp.vec3(0.0),
                              sp.seam_mode, sp.max_walk)
    if st != 0:
        fs = face[src]
        ps = uv[src]
    face[i] = fs
    uv[i] = ps
    position[i] = point_on_face(model, fs, face_bary(model, fs, ps))
    velocity[i] = vel
    mass[i] = m
    # a merged droplet is a trail only if both were
    flags[i] = (flags[i] & flags[j] & TRAIL)
    phase[j] = FREE
    mass[j] = wp.float64(0.0)
    ids[j] = -1
    flags[j] = 0
    velocity[j] = wp.vec3(0.0)
    slot = wp.atomic_add(free_top, 0, 1)
    free_stack[slot] = j
    wp.atomic_add(events, 1, 1)


# --------------------------------------------------------------------------- model building
def _warr(a, dtype, device):
    return wp.array(np.ascontiguousarray(a, dtype=np.float32 if dtype not in (wp.int32,) else np.int32),
                    dtype=dtype, device=device)


#: SurfaceModel field, the key of its concatenated numpy array in build_model, Warp dtype
_MODEL_FIELDS = [
    ("corner_pos", "cpos", wp.vec3), ("corner_uv", "cuv", wp.vec2), ("corner_nrm", "cnrm", wp.vec3),
    ("face_normal", "fn", wp.vec3), ("face_T", "T", wp.vec3), ("face_B", "B", wp.vec3),
    ("face_shape", "II", wp.mat22), ("face_J", "J", mat32), ("face_pinv", "pinv", mat23),
    ("face_body", "body", wp.int32), ("nbr", "nbr", wp.int32), ("nbr_corner", "nbrc", wp.int32),
    ("border", "border", wp.int32), ("he_face", "hef", wp.int32), ("he_corner", "hec", wp.int32),
    ("he_uv", "heuv", wp.vec2), ("he_twin", "het", wp.int32), ("he_twin_uv", "hetuv", wp.vec2),
    ("he_rot", "her", wp.mat33),
]


def build_model(atlases, device=None):
    """Concatenate the atlases of every body into one :class:`SurfaceModel` on ``device``.

    Returns (model, face_offsets, he_offsets): body b's face f is global face face_offsets[b] + f.
    """
    from .atlas import pinv_jacobian
    from .mesh import Mesh

    parts = {key: [] for _, key, _ in _MODEL_FIELDS}
    foff, hoff = [0], [0]
    for b, a in enumerate(atlases):
        F, H = len(a.faces), len(a.he_face)
        fo, ho = foff[-1], hoff[-1]
        m = Mesh(vertices=a.vertices, faces=a.faces, uvs=a.uvs, face_uvs=a.face_uvs,
                 uv_source=np.zeros(len(a.uvs), np.int64), name=a.name)
        e = m.edges
        parts["cpos"].append(a.vertices[a.faces].reshape(-1, 3))
        parts["cuv"].append(a.uvs[a.face_uvs].reshape(-1, 2))
        parts["cnrm"].append(a.corner_normals.reshape(-1, 3))
        parts["fn"].append(a.face_normals)
        parts["T"].append(a.frame[:, 0])
        parts["B"].append(a.frame[:, 1])
        parts["II"].append(a.shape)
        parts["J"].append(a.jacobian)
        parts["pinv"].append(pinv_jacobian(a.jacobian))
        parts["body"].append(np.full(F, b))
        cont = e.uv_continuous
        nbr = np.where(cont, e.twin // 3 + fo, -1)
        nbrc = np.where(cont, e.twin % 3, -1)
        parts["nbr"].append(nbr)
        parts["nbrc"].append(nbrc)
        border = np.full(3 * F, -1)
        border[a.he_face * 3 + a.he_corner] = np.arange(H) + ho
        parts["border"].append(border)
        parts["hef"].append(a.he_face + fo)
        parts["hec"].append(a.he_corner)
        parts["heuv"].append(a.he_uv.reshape(-1, 2))
        parts["het"].append(np.where(a.he_twin >= 0, a.he_twin + ho, -1))
        parts["hetuv"].append(a.he_twin_uv.reshape(-1, 2))
        parts["her"].append(a.he_rot)
        foff.append(fo + F)
        hoff.append(ho + H)
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    md = SurfaceModel()
    for name, key, dtype in _MODEL_FIELDS:
        setattr(md, name, _warr(cat[key], dtype, device))
    return md, np.array(foff), np.array(hoff)


__all__ = ["SurfaceModel", "BodyState", "StepParams", "build_model", "integrate_surface",
           "emit_trails", "find_partners", "merge_pairs", "grid_points", "walk", "FREE", "AIR",
           "SURFACE", "TRAIL", "PINNED"]
