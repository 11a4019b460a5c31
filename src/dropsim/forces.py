"""External forces on a surface droplet: gravity and sheltered wind drag; the force-field
texture of the paper's eq. (12).

The runtime computes these per droplet from the frame every step (gravity, wind and the body's
rotation may change every frame); the texture is an export for a fixed gravity and wind.
"""

from __future__ import annotations

import numpy as np

from . import cap

DRAG_COEFFICIENT_CAP = 1.0  # bluff-body drag of a sessile cap, order one


def wind_force(mass, wind, normal, theta=np.pi / 2, cd=DRAG_COEFFICIENT_CAP,
               rho=cap.RHO_WATER, rho_air=cap.RHO_AIR):
    """Drag of the air moving at ``wind`` (m/s, object frame) on a sessile cap (N).

    F = 1/2 rho_air c_d |w| (A_side w_t + A_top w_n), with w_t and w_n the tangential and normal
    parts of the wind, A_side and A_top the cap's silhouettes along and across the surface.
    Zero where the surface faces away from the wind (w . N > 0: the lee side, sheltered).
    Broadcasts: ``normal`` (..., 3), ``wind`` (3,) or (..., 3), ``mass`` scalar or (...).
    """
    n = np.asarray(normal, dtype=float)
    w = np.broadcast_to(np.asarray(wind, dtype=float), n.shape)
    vol = np.asarray(mass, dtype=float) / rho
    wn = np.sum(w * n, axis=-1, keepdims=True)
    wt = w - wn * n
    speed = np.linalg.norm(w, axis=-1, keepdims=True)
    a_side = np.asarray(cap.side_area(vol, theta))[..., None]
    a_top = np.asarray(cap.top_area(vol, theta))[..., None]
    f = 0.5 * rho_air * cd * speed * (a_side * wt + a_top * wn * n)
    return np.where(wn <= 0.0, f, 0.0)


def force_field(atlas, gravity=(0.0, -9.81, 0.0), wind=(0.0, 0.0, 0.0), mass=1e-5,
                theta=np.pi / 2) -> np.ndarray:
    """(R, R, 3) external force F_e = m g + F_wind at every texel in its tangent frame (eq. 12).

    Channels (F_u, F_v, F_n): components along T (dP/du), B (towards dP/dv) and the outward
    normal N of the texel; the pressure on the surface is -F_n. Zero off the surface. Forces in
    newtons for a droplet of ``mass`` kg; the object frame is taken as the world frame.
    """
    m = atlas.mask
    n = atlas.normal[m].astype(float)
    J = atlas.jacobian[atlas.tri[m]]
    from .atlas import tangent_frames

    fr = tangent_frames(J, n)
    fe = mass * np.asarray(gravity, dtype=float) + wind_force(mass, wind, n, theta)
    out = np.zeros(atlas.tri.shape + (3,), dtype=np.float32)
    out[m] = np.einsum("nij,nj->ni", fr, fe)
    return out
