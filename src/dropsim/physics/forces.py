"""Forces on a surface droplet, each law once as a numpy function and its ``wp.func`` twin:

* wind drag on the sessile cap, zero on the lee side, its tangential part scaled in the air's
  boundary layer over the body (``wind_drag`` / ``wp_wind_drag``, ``boundary_factor``);
* aerodynamic lift, a multiple of the tangential drag, taken from the normal force: drops
  are blown off when it beats pressure and adhesion (``lift``);
* the normal balance F_N = P + F_a - m k_n(v) |v|^2 with P = -(F_e . N) and adhesion
  F_a = adhesion gamma w (``normal_force`` / ``wp_normal_force``);
* friction while sliding (Li et al. 2023): the velocity-independent resistance F_c = F_0 +
  mu_k F_N, F_0 = gamma w dcos the Furmidge retention of the contact line (``friction`` /
  ``wp_friction``), plus contact-line viscous friction beta w eta |v|, both against the
  velocity (the surface step treats them implicitly); the steady slide down a drive F_t is
  U = (F_t - F_c) / (beta w eta) (``steady_speed``);
* static pinning (Furmidge): the largest tangential force a resting droplet withstands,
  mu_s F_N + gamma w (cos theta_r - cos theta_a) (``pinning_hold`` / ``wp_pinning_hold``);

and the force-field texture of the paper's eq. (12) for a fixed gravity and wind (an export: the
runtime computes forces per droplet every step). ``tests/test_laws.py`` compares the twins.
"""

from __future__ import annotations

import math

import numpy as np

from ..backend import warp
from ..params import Environment, Water
from .shape import cap_areas, contact_radius, wp_cap_areas

wp = warp()

__all__ = ["wind_drag", "wind_force", "boundary_factor", "lift", "normal_force", "friction", "steady_speed", "pinning_hold",
           "furmidge_delta_cos", "force_field", "wp_wind_drag", "wp_normal_force",
           "wp_friction", "wp_pinning_hold", "wp_boundary_factor"]


# --------------------------------------------------------------------------- numpy
def boundary_factor(h, delta):
    """Fraction of the free stream's tangential speed a surface droplet of cap height ``h``
    (m) feels in a turbulent boundary layer of thickness ``delta`` (m): the 1/7-power profile
    u(y) = U (y / delta)^(1/7) (Prandtl; Schlichting, *Boundary-Layer Theory*, ch. 21), with
    u^2 averaged over the drop's height (drag goes as u^2 on a silhouette of about even
    width): sqrt(7/9) (h / delta)^(1/7) for h <= delta, sqrt(1 - 2 delta / (9 h)) above it.
    1 where ``delta`` is 0 (no boundary layer)."""
    h = np.asarray(h, dtype=float)
    d = float(delta)
    if d <= 0.0:
        return np.ones_like(h)
    hh = np.maximum(h, 1e-300)
    return np.where(hh <= d, math.sqrt(7.0 / 9.0) * (hh / d) ** (1.0 / 7.0),
                    np.sqrt(np.maximum(1.0 - 2.0 * d / (9.0 * hh), 0.0)))


def wind_drag(a, theta, normal, wind, rel, rho_air, cd, delta=0.0):
    """Drag (N) of the air on a sessile cap of contact radius ``a`` (m) at contact angle
    ``theta`` (rad): F = 1/2 rho_air c_d |u| (A_side u_t + A_top u_n n), u = ``rel`` the air's
    velocity relative to the droplet, u_t and u_n its tangential and normal parts, A_side and
    A_top the cap's silhouettes along and across the surface. In a boundary layer of thickness
    ``delta`` > 0 the air near the surface flows along it: u_t is scaled by
    :func:`boundary_factor` of the cap's height and the normal part drops out (where the free
    stream meets the surface it turns into a pressure on drop and glass alike, which does not
    press the drop on). Zero where the surface faces away from the
    ``wind`` (w . n > 0: the lee side, sheltered). Vectors broadcast over (..., 3)."""
    n = np.asarray(normal, dtype=float)
    w = np.broadcast_to(np.asarray(wind, dtype=float), n.shape)
    u = np.broadcast_to(np.asarray(rel, dtype=float), n.shape)
    a_side, a_top = cap_areas(a, theta)
    a_side = np.asarray(a_side)[..., None]
    a_top = np.asarray(a_top)[..., None]
    un = np.sum(u * n, axis=-1, keepdims=True)
    ut = u - un * n
    if delta > 0.0:
        h = np.asarray(a, dtype=float) * (1.0 - np.cos(theta)) / np.sin(theta)   # cap height
        ut = ut * boundary_factor(h, delta)[..., None]
        un = np.zeros_like(un)        # in the layer the air flows along the surface
        u = ut
    speed = np.linalg.norm(u, axis=-1, keepdims=True)
    f = 0.5 * rho_air * cd * speed * (a_side * ut + a_top * un * n)
    return np.where(np.sum(w * n, axis=-1, keepdims=True) <= 0.0, f, 0.0)


def wind_force(mass, wind, normal, theta=np.pi / 2, cd=None, rho=None, rho_air=None, delta=0.0):
    """:func:`wind_drag` on a droplet of ``mass`` (kg) at rest (defaults: water at 20 C and
    ``Environment.drag_coefficient``)."""
    rho = Water().density if rho is None else rho
    rho_air = Water().air_density if rho_air is None else rho_air
    cd = Environment().drag_coefficient if cd is None else cd
    a = contact_radius(np.asarray(mass, dtype=float) / rho, theta)
    return wind_drag(a, theta, normal, wind, wind, rho_air, cd, delta)


def lift(drag, normal, ratio):
    """Aerodynamic lift (N, away from the surface) on a surface droplet: ``ratio`` times the
    tangential part of its drag (``Environment.lift_ratio``). It is taken from F_N: a drop is
    blown off (the detachment law, F_N < 0) when it beats pressure and adhesion."""
    d = np.asarray(drag, dtype=float)
    n = np.asarray(normal, dtype=float)
    dt = d - np.sum(d * n, axis=-1, keepdims=True) * n
    return ratio * np.linalg.norm(dt, axis=-1)


def normal_force(fe, n, m, a, speed, kn, adhesion, gamma):
    """F_N (N): pressure -(F_e . n) + adhesion gamma 2a - m k_n speed^2 (k_n: the normal
    curvature along the velocity)."""
    P = -np.sum(np.asarray(fe, float) * np.asarray(n, float), axis=-1)
    return P + adhesion * gamma * 2.0 * a - kn * m * speed * speed


def friction(mu_k, fN, f0):
    """Velocity-independent sliding resistance (N): F_0 + mu_k F_N (F_0 the retention)."""
    return f0 + mu_k * np.maximum(fN, 0.0)


def steady_speed(drive, mu_k, fN, f0, visc):
    """Steady sliding speed (m/s) under a tangential drive (N): (F_t - F_c) / (beta w eta),
    zero when the drive does not beat the resistance (Li et al. 2023)."""
    return np.maximum(drive - friction(mu_k, fN, f0), 0.0) / visc


def pinning_hold(mu_s, fN, gamma, w, delta_cos):
    """Largest tangential force (N) a droplet at rest withstands (Furmidge)."""
    return mu_s * fN + gamma * w * delta_cos


def furmidge_delta_cos(pinning, receding_deg, advancing_deg):
    """pinning (cos theta_r - cos theta_a), the contact-angle hysteresis factor of Furmidge's law."""
    return pinning * (math.cos(math.radians(receding_deg)) -
                      math.cos(math.radians(advancing_deg)))


def force_field(atlas, gravity=(0.0, -9.81, 0.0), wind=(0.0, 0.0, 0.0), mass=1e-5,
                theta=np.pi / 2) -> np.ndarray:
    """(R, R, 3) external force F_e = m g + F_wind at every texel in its tangent frame (eq. 12).

    Channels (F_u, F_v, F_n): components along T (dP/du), B (towards dP/dv) and the outward
    normal N of the texel; the pressure on the surface is -F_n. Zero off the surface. Forces in
    newtons for a droplet of ``mass`` kg; the object frame is taken as the world frame.
    """
    from ..geometry.atlas import tangent_frames

    m = atlas.mask
    n = atlas.normal[m].astype(float)
    J = atlas.jacobian[atlas.tri[m]]
    fr = tangent_frames(J, n)
    fe = mass * np.asarray(gravity, dtype=float) + wind_force(mass, wind, n, theta)
    out = np.zeros(atlas.tri.shape + (3,), dtype=np.float32)
    out[m] = np.einsum("nij,nj->ni", fr, fe)
    return out


# --------------------------------------------------------------------------- Warp twins
@wp.func
def wp_boundary_factor(h: float, delta: float) -> float:
    """:func:`boundary_factor`: the tangential air a cap of height h feels."""
    if delta <= 0.0:
        return 1.0
    hh = wp.max(h, 1.0e-30)
    if hh <= delta:
        return 0.8819171036881969 * wp.pow(hh / delta, 1.0 / 7.0)      # sqrt(7/9)
    return wp.sqrt(1.0 - 2.0 * delta / (9.0 * hh))


@wp.func
def wp_wind_drag(a: float, theta: float, sin_theta: float, cos_theta: float, n: wp.vec3,
                 wind: wp.vec3, rel: wp.vec3, rho_air: float, cd: float,
                 delta: float) -> wp.vec3:
    """Drag of the relative air velocity on the cap (its tangential part in the boundary
    layer); zero where the surface faces away."""
    if wp.dot(wind, n) > 0.0:
        return wp.vec3(0.0)
    areas = wp_cap_areas(a, theta, sin_theta, cos_theta)
    rn = wp.dot(rel, n)
    rt = rel - rn * n
    speed = wp.length(rel)
    if delta > 0.0:             # in the layer the air flows along the surface
        rt = rt * wp_boundary_factor(a * (1.0 - cos_theta) / sin_theta, delta)
        rn = 0.0
        speed = wp.length(rt)
    return 0.5 * rho_air * cd * speed * (areas[0] * rt + areas[1] * rn * n)


@wp.func
def wp_normal_force(fe: wp.vec3, n: wp.vec3, m: wp.float64, a: float, speed: float, kn: float,
                    adhesion: float, gamma: float) -> float:
    """F_N = P + F_a - m k_n |v|^2 with P = -(F_e . N), F_a = adhesion gamma 2a."""
    P = -wp.dot(fe, n)
    Fa = adhesion * gamma * 2.0 * a
    curv = kn * float(m) * speed * speed
    return P + Fa - curv


@wp.func
def wp_friction(mu_k: float, fN: float, f0: float) -> float:
    return f0 + mu_k * wp.max(fN, 0.0)


@wp.func
def wp_pinning_hold(mu_s: float, fN: float, gamma: float, w: float, delta_cos: float) -> float:
    return mu_s * fN + gamma * w * delta_cos
