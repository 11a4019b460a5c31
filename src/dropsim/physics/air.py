"""Air droplets: gravity, buoyancy and drag in world space, Velocity-Verlet, ray casts that
attach them to bodies, and the kill plane / scene bounds.

Drag law (``drag_law="raindrop"``): the drag of a falling drop of volume-equivalent diameter D
is that of a rigid sphere (Clift and Gauvin 1971, C_d(Re) = 24/Re (1 + 0.15 Re^0.687) +
0.42 / (1 + 42500 Re^-1.16)) on the frontal area of the oblate spheroid the drop flattens into
(area ratio (b/a)^(-2/3), axis ratio b/a of Beard and Chuang 1987), with C_d times
0.94 (1 + 1.25 (1 - b/a)): the 0.94 for a water drop's mobile surface, the second factor for the
spheroid's bluntness; the two constants are fitted to Gunn and Kinzer (1949). Terminal
velocities then agree with Gunn and Kinzer within 3 % at every diameter of their table from 0.5
to 5.0 mm (worst: -2.8 % at 1.0 mm; tested within 5 %). ``drag_law="sphere"`` is the rigid
sphere alone (20-30 % too fast above 3 mm).

One step (kernel :func:`integrate_air`, one thread per air droplet): a(v) = g (1 - rho_a/rho)
+ F_d(v - wind) / m; x' = x + v dt + a dt^2 / 2; v' = v + (a(v) + a(v + a dt)) dt / 2. The
path x -> x' relative to each body (x at its pose now, x' at its pose after the step, moved
by its velocity and turned by its spin) is ray-cast against its BVH in its object space, so
that a fast or spinning body cannot pass through a drop in one step; the first hit turns
the droplet into a surface droplet at the hit (uv from the triangle's barycentrics) with the
tangential part of its velocity relative to the body (eqs. 13-14); the normal part of its
momentum is absorbed and counted. Below the kill plane or outside the scene bounds it is
removed and its mass counted as lost to the ground. :func:`integrate` is the stage's launch
wrapper; the drag law is written as a numpy function and its ``wp.func`` twin.
"""

from __future__ import annotations

import numpy as np

from ..backend import warp
from ..params import Environment, Water, choice_code
from .convert import attach
from .model import AirBodies, AirParams
from .pool import AIR, EV_LOST, ST_LOST, Pool, free_slot
from .shape import free_diameter, wp_free_diameter

wp = warp()

#: kernel codes of Environment.drag_law
DRAG_RAINDROP = choice_code(Environment, "drag_law", "raindrop")
DRAG_SPHERE = choice_code(Environment, "drag_law", "sphere")
DRAG_NONE = choice_code(Environment, "drag_law", "none")

#: Gunn and Kinzer (1949), terminal velocity of water drops in still air at sea level (m/s)
GUNN_KINZER = {0.5e-3: 2.06, 1.0e-3: 4.03, 1.4e-3: 5.17, 2.0e-3: 6.49, 3.0e-3: 8.06,
               4.0e-3: 8.83, 5.0e-3: 9.09}

#: the raindrop law's fitted constants: C_d = C_d,sphere * MOBILE * (1 + BLUNT (1 - b/a))
MOBILE, BLUNT = 0.94, 1.25


def axis_ratio(D):
    """b/a of a falling raindrop of diameter D (m): Beard and Chuang (1987), 1 for small drops."""
    d = np.asarray(D, float) * 100.0                      # cm
    return np.clip(1.0048 + 0.0057 * d - 2.628 * d ** 2 + 3.682 * d ** 3 - 1.677 * d ** 4,
                   0.3, 1.0)

__all__ = ["integrate_air", "integrate", "terminal_velocity", "drag_numpy", "drag_force",
           "GUNN_KINZER"]


# --------------------------------------------------------------------------- the drag law
def _cd_sphere(Re):
    Re = np.maximum(Re, 1e-12)
    return 24.0 / Re * (1.0 + 0.15 * Re ** 0.687) + 0.42 / (1.0 + 42500.0 * Re ** -1.16)


def drag_numpy(speed, D, law="raindrop", rho_air=None, mu_air=None):
    """Drag force magnitude (N) on drops of diameter D (m) at ``speed`` (m/s); numpy twin of
    :func:`drag_force` (defaults: the air of :class:`dropsim.params.Water`)."""
    rho_air = Water().air_density if rho_air is None else rho_air
    mu_air = Water().air_viscosity if mu_air is None else mu_air
    speed, D = np.asarray(speed, float), np.asarray(D, float)
    Re = rho_air * speed * D / mu_air
    cd = _cd_sphere(Re)
    area = 0.25 * np.pi * D * D
    if law == "raindrop":
        ar = axis_ratio(D)
        area = area * ar ** (-2.0 / 3.0)
        cd = cd * MOBILE * (1.0 + BLUNT * (1.0 - ar))
    elif law == "none":
        return np.zeros_like(speed * D)
    return 0.5 * rho_air * cd * area * speed * speed


def terminal_velocity(D, law="raindrop", rho=None, rho_air=None, g=9.81, mu_air=None):
    """Terminal fall speed (m/s) of water drops of diameter D (m), by bisection on the drag
    balance m g (1 - rho_a / rho) = F_d(v)."""
    rho = Water().density if rho is None else rho
    rho_air = Water().air_density if rho_air is None else rho_air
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


def drag_host(v_rel, m, rho, law="raindrop", rho_air=None, mu_air=None):
    """Drag force vector (N) on drops of mass m (kg) moving at v_rel (m/s, (..., 3)) through the
    air: :func:`drag_numpy` along -v_rel (host twin of :func:`drag_force`)."""
    v = np.asarray(v_rel, float)
    s = np.linalg.norm(v, axis=-1)
    F = drag_numpy(s, free_diameter(m, rho), law, rho_air, mu_air)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((s > 0)[..., None], -(F / np.where(s > 0, s, 1.0))[..., None] * v, 0.0)


@wp.func
def drag_force(v_rel: wp.vec3, m: float, ap: AirParams) -> wp.vec3:
    """Drag on a drop of mass m moving at v_rel through the air (N)."""
    s = wp.length(v_rel)
    if s <= 0.0 or ap.drag_law == DRAG_NONE:
        return wp.vec3(0.0)
    D = wp_free_diameter(m, ap.rho)
    Re = ap.rho_air * s * D / ap.mu_air
    cd = 24.0 / Re * (1.0 + 0.15 * wp.pow(Re, 0.687)) + 0.42 / (1.0 + 42500.0 * wp.pow(Re, -1.16))
    area = 0.25 * 3.141592653589793 * D * D
    if ap.drag_law == DRAG_RAINDROP:
        d = D * 100.0                            # cm
        ar = wp.clamp(1.0048 + 0.0057 * d - 2.628 * d * d + 3.682 * d * d * d
                      - 1.677 * d * d * d * d, 0.3, 1.0)
        area = area * wp.pow(ar, -2.0 / 3.0)     # equatorial radius (D/2) ar^(-1/3)
        cd = cd * MOBILE * (1.0 + BLUNT * (1.0 - ar))
    return -0.5 * ap.rho_air * cd * area * s * v_rel


@wp.func
def air_accel(v: wp.vec3, m: float, ap: AirParams) -> wp.vec3:
    return ap.gravity * (1.0 - ap.rho_air / ap.rho) + drag_force(v - ap.wind, m, ap) / m


# --------------------------------------------------------------------------- the step
@wp.kernel
def integrate_air(ap: AirParams, bodies: AirBodies, corner_uv: wp.array(dtype=wp.vec2),
                  corner_nrm: wp.array(dtype=wp.vec3), corner_vel: wp.array(dtype=wp.vec3),
                  pool: Pool):
    i = wp.tid()
    if pool.phase[i] != AIR:
        return
    dt = ap.dt
    x = pool.position[i]
    v = pool.velocity[i]
    m = float(pool.mass[i])
    pool.age[i] = pool.age[i] + wp.float32(dt)
    a0 = air_accel(v, m, ap)
    x1 = x + v * dt + 0.5 * a0 * (dt * dt)
    a1 = air_accel(v + a0 * dt, m, ap)
    v1 = v + 0.5 * (a0 + a1) * dt
    # first hit on any body of the step's path relative to it: in the body's object space,
    # from x at the body's pose now to x1 at its pose after dt (moved by its velocity, turned
    # by its spin: first order in dt), so that a fast body cannot pass through a drop
    best = float(2.0)
    hb = int(-1)
    hf = int(-1)
    hu = float(0.0)
    hv = float(0.0)
    hseg = wp.vec3(0.0)
    seg = x1 - x
    for b in range(ap.n_bodies):
        R = bodies.rot[b]
        Rt = wp.transpose(R)
        T = bodies.trans[b]
        o = Rt * (x - T)
        # the path relative to the body, in the world axes of its pose now (x1 less the
        # body's motion over the step); a still body's is the segment itself
        segw = seg - (bodies.lin_vel[b] + wp.cross(bodies.ang_vel[b], x1 - T)) * dt
        if bodies.deform_speed[b] > 0.0:
            # a deforming body: less its surface's own motion, taken at the surface point
            # nearest the drop (exact where the surface moves as one, first order elsewhere)
            reach = wp.length(segw) + bodies.deform_speed[b] * dt
            qp = wp.mesh_query_point_no_sign(bodies.mesh[b], o, reach)
            if qp.result:
                g = 3 * (bodies.face_offset[b] + qp.face)
                vs = qp.u * corner_vel[g] + qp.v * corner_vel[g + 1] + (
                    1.0 - qp.u - qp.v) * corner_vel[g + 2]
                segw = segw - (R * vs) * dt
        L = wp.length(segw)
        if L > 0.0:
            q = wp.mesh_query_ray(bodies.mesh[b], o, Rt * segw / L, L)
            if q.result:
                frac = q.t / L
                if frac < best:
                    best = frac
                    hb = b
                    hf = q.face
                    hu = q.u
                    hv = q.v
                    hseg = segw
    if hb >= 0:
        gf = bodies.face_offset[hb] + hf
        v_hit = v + (a0 + (a1 - a0) * (0.5 * best)) * (best * dt)
        # (the hit point in the world at the body's pose now: attach takes it back)
        attach(i, pool, hb, gf, wp.vec3(hu, hv, 1.0 - hu - hv), x + hseg * best, v_hit,
               bodies.rot[hb], bodies.trans[hb], bodies.lin_vel[hb], bodies.ang_vel[hb],
               corner_uv, corner_nrm, corner_vel)
        return
    out = x1[1] < ap.kill_y
    for k in range(3):
        if x1[k] < ap.lo[k] or x1[k] > ap.hi[k]:
            out = True
    if out:
        wp.atomic_add(pool.stats, ST_LOST, pool.mass[i])
        pool.velocity[i] = wp.vec3(0.0)
        free_slot(pool, i)
        wp.atomic_add(pool.events, EV_LOST, 1)
        return
    pool.position[i] = x1
    pool.velocity[i] = v1
    pool.accel[i] = a1


def integrate(ap: AirParams, bodies: AirBodies, corner_uv, corner_nrm, corner_vel, pool: Pool,
              n: int, device):
    """The air stage: every air droplet among slots < n, one step of ``ap.dt``."""
    wp.launch(integrate_air, dim=n, inputs=[ap, bodies, corner_uv, corner_nrm, corner_vel, pool],
              device=device)
