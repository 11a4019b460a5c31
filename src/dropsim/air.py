"""Air droplets: gravity, buoyancy and drag in world space, Velocity-Verlet, ray casts that
attach them to bodies, and the kill plane / scene bounds.

Drag law (``drag_law="raindrop"``): the drag of a falling drop of volume-equivalent diameter D
is that of a rigid sphere (Clift and Gauvin 1971, C_d(Re) = 24/Re (1 + 0.15 Re^0.687) +
0.42 / (1 + 42500 Re^-1.16)) times (2 - b/a), on the frontal area of the oblate spheroid the drop
flattens into, b/a = 1.03 - 0.062 D[mm] for D > 1 mm (Pruppacher and Beard 1970). Terminal
velocities come out within 5 % of Gunn and Kinzer (1949) from 0.2 to 5 mm (tested within 10 %
at 0.5 to 4 mm). ``drag_law="sphere"`` is the rigid sphere alone.

One step (kernel :func:`integrate_air`, one thread per air droplet): a(v) = g (1 - rho_a/rho)
+ F_d(v - wind) / m; x' = x + v dt + a dt^2 / 2; v' = v + (a(v) + a(v + a dt)) dt / 2. The
segment x -> x' is ray-cast against every body's BVH in its object space; the first hit turns
the droplet into a surface droplet at the hit (uv from the triangle's barycentrics) with the
tangential part of its velocity relative to the body (eqs. 13-14); the normal part of its
momentum is absorbed and counted. Below the kill plane or outside the scene bounds it is
removed and its mass counted as lost to the ground.
"""

from __future__ import annotations

import numpy as np

from ._warp import warp
from .droplets import AIR, FREE, SURFACE

wp = warp()

MU_AIR = 1.81e-5  # Pa s, air at 20 C

#: Gunn and Kinzer (1949), terminal velocity of water drops in still air at sea level (m/s)
GUNN_KINZER = {0.5e-3: 2.06, 1.0e-3: 4.03, 2.0e-3: 6.49, 3.0e-3: 8.06, 4.0e-3: 8.83}


@wp.struct
class AirParams:
    dt: float
    rho: float
    rho_air: float
    mu_air: float
    gravity: wp.vec3
    wind: wp.vec3
    drag_law: int          # 0 raindrop, 1 sphere, 2 none
    kill_y: float
    lo: wp.vec3
    hi: wp.vec3
    n_bodies: int


@wp.struct
class AirBodies:
    mesh: wp.array(dtype=wp.uint64)
    rot: wp.array(dtype=wp.mat33)        # world-from-object
    trans: wp.array(dtype=wp.vec3)
    lin_vel: wp.array(dtype=wp.vec3)
    face_offset: wp.array(dtype=wp.int32)


@wp.func
def drag_force(v_rel: wp.vec3, m: float, ap: AirParams) -> wp.vec3:
    """Drag on a drop of mass m moving at v_rel through the air (N)."""
    s = wp.length(v_rel)
    if s <= 0.0 or ap.drag_law == 2:
        return wp.vec3(0.0)
    D = wp.pow(6.0 * m / (3.141592653589793 * ap.rho), 1.0 / 3.0)
    Re = ap.rho_air * s * D / ap.mu_air
    cd = 24.0 / Re * (1.0 + 0.15 * wp.pow(Re, 0.687)) + 0.42 / (1.0 + 42500.0 * wp.pow(Re, -1.16))
    area = 0.25 * 3.141592653589793 * D * D
    if ap.drag_law == 0:
        dmm = D * 1000.0
        ar = float(1.0)
        if dmm > 1.0:
            ar = wp.max(1.03 - 0.062 * dmm, 0.3)
        area = area * wp.pow(ar, -2.0 / 3.0)     # equatorial radius (D/2) ar^(-1/3)
        cd = cd * (2.0 - ar)
    return -0.5 * ap.rho_air * cd * area * s * v_rel


@wp.func
def air_accel(v: wp.vec3, m: float, ap: AirParams) -> wp.vec3:
    return ap.gravity * (1.0 - ap.rho_air / ap.rho) + drag_force(v - ap.wind, m, ap) / m


@wp.kernel
def integrate_air(
    ap: AirParams, bodies: AirBodies, corner_uv: wp.array(dtype=wp.vec2),
    corner_nrm: wp.array(dtype=wp.vec3),
    # outputs (and state)
    phase: wp.array(dtype=wp.int32), body: wp.array(dtype=wp.int32), face: wp.array(dtype=wp.int32),
    uv: wp.array(dtype=wp.vec2), position: wp.array(dtype=wp.vec3),
    velocity: wp.array(dtype=wp.vec3), accel: wp.array(dtype=wp.vec3),
    mass: wp.array(dtype=wp.float64), flags: wp.array(dtype=wp.int32),
    age: wp.array(dtype=wp.float32), ids: wp.array(dtype=wp.int32),
    trail_acc: wp.array(dtype=wp.float32), free_stack: wp.array(dtype=wp.int32),
    free_top: wp.array(dtype=wp.int32), stats: wp.array(dtype=wp.float64),
    events: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if phase[i] != AIR:
        return
    dt = ap.dt
    x = position[i]
    v = velocity[i]
    m = float(mass[i])
    age[i] = age[i] + wp.float32(dt)
    a0 = air_accel(v, m, ap)
    x1 = x + v * dt + 0.5 * a0 * (dt * dt)
    a1 = air_accel(v + a0 * dt, m, ap)
    v1 = v + 0.5 * (a0 + a1) * dt
    # first hit of the segment x -> x1 on any body (in the body's object space)
    seg = x1 - x
    L = wp.length(seg)
    best = float(2.0)
    hb = int(-1)
    hf = int(-1)
    hu = float(0.0)
    hv = float(0.0)
    if L > 0.0:
        for b in range(ap.n_bodies):
            R = bodies.rot[b]
            Rt = wp.transpose(R)
            o = Rt * (x - bodies.trans[b])
            dvec = Rt * seg / L
            q = wp.mesh_query_ray(bodies.mesh[b], o, dvec, L)
            if q.result:
                frac = q.t / L
                if frac < best:
                    best = frac
                    hb = b
                    hf = q.face
                    hu = q.u
                    hv = q.v
    if hb >= 0:
        # attach: surface droplet at the hit, tangential velocity relative to the body
        R = bodies.rot[hb]
        Rt = wp.transpose(R)
        gf = bodies.face_offset[hb] + hf
        l = wp.vec3(hu, hv, 1.0 - hu - hv)
        p = l[0] * corner_uv[3 * gf] + l[1] * corner_uv[3 * gf + 1] + l[2] * corner_uv[3 * gf + 2]
        n = wp.normalize(l[0] * corner_nrm[3 * gf] + l[1] * corner_nrm[3 * gf + 1] + l[2] * corner_nrm[3 * gf + 2])
        v_hit = v + (a0 + (a1 - a0) * (0.5 * best)) * (best * dt)
        vo = Rt * (v_hit - bodies.lin_vel[hb])
        vn = wp.dot(vo, n)
        phase[i] = SURFACE
        body[i] = hb
        face[i] = gf
        uv[i] = p
        position[i] = Rt * (x + seg * best - bodies.trans[hb])
        velocity[i] = vo - vn * n                      # eqs. (13)-(14)
        accel[i] = wp.vec3(0.0)
        flags[i] = 0
        trail_acc[i] = 0.0
        wp.atomic_add(stats, 1, wp.float64(m * wp.abs(vn)))
        wp.atomic_add(stats, 2, mass[i])
        wp.atomic_add(events, 2, 1)
        return
    out = x1[1] < ap.kill_y
    for k in range(3):
        if x1[k] < ap.lo[k] or x1[k] > ap.hi[k]:
            out = True
    if out:
        wp.atomic_add(stats, 0, mass[i])
        mass[i] = wp.float64(0.0)
        phase[i] = FREE
        ids[i] = -1
        velocity[i] = wp.vec3(0.0)
        slot = wp.atomic_add(free_top, 0, 1)
        free_stack[slot] = i
        wp.atomic_add(events, 3, 1)
        return
    position[i] = x1
    velocity[i] = v1
    accel[i] = a1


# --------------------------------------------------------------------------- host helpers
def _cd_sphere(Re):
    Re = np.maximum(Re, 1e-12)
    return 24.0 / Re * (1.0 + 0.15 * Re ** 0.687) + 0.42 / (1.0 + 42500.0 * Re ** -1.16)


def drag_numpy(speed, D, law="raindrop", rho_air=1.2, mu_air=MU_AIR):
    """Drag force magnitude (N) on drops of diameter D (m) at ``speed`` (m/s); numpy twin of
    the kernel's law, used for terminal velocities on the host."""
    speed, D = np.asarray(speed, float), np.asarray(D, float)
    Re = rho_air * speed * D / mu_air
    cd = _cd_sphere(Re)
    area = 0.25 * np.pi * D * D
    if law == "raindrop":
        dmm = D * 1000.0
        ar = np.where(dmm > 1.0, np.maximum(1.03 - 0.062 * dmm, 0.3), 1.0)
        area = area * ar ** (-2.0 / 3.0)
        cd = cd * (2.0 - ar)
    elif law == "none":
        return np.zeros_like(speed * D)
    return 0.5 * rho_air * cd * area * speed * speed


def terminal_velocity(D, law="raindrop", rho=1000.0, rho_air=1.2, g=9.81, mu_air=MU_AIR):
    """Terminal fall speed (m/s) of water drops of diameter D (m), by bisection on the drag
    balance m g (1 - rho_a / rho) = F_d(v)."""
    D = np.atleast_1d(np.asarray(D, float))
    if law == "none":
        return np.full(D.shape, np.inf)
    w = rho * np.pi * D ** 3 / 6 * g * (1 - rho_air / rho)
    lo, hi = np.zeros_like(D), np.full_like(D, 60.0)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        heavy = drag_numpy(mid, D, law, rho_air, mu_air) < w
        lo, hi = np.where(heavy, mid, lo), np.where(heavy, hi, mid)
    return 0.5 * (lo + hi)


__all__ = ["AirParams", "AirBodies", "integrate_air", "terminal_velocity", "drag_numpy",
           "GUNN_KINZER", "MU_AIR"]
