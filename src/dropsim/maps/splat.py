"""Splat (paper 3.6): every surface droplet of a body drawn into its atlas as its profile over
its contact disc.

The profile is the droplet's spherical cap, or the paper's cone (eqs. 26-29), with the
footprint measured in metres through J, so droplets on stretched islands come out round on the
model. The part of a footprint that falls off its island is drawn on the partner island
(eq. 25), around the droplet's centre carried across the seam by the hinge map. Overlaps keep
the higher surface. The droplet's size comes from the shape law of
:mod:`dropsim.physics.shape` with the body's material (:func:`drop_shape`).
"""

from __future__ import annotations

import math

import numpy as np

from ..backend import warp
from ..params import MapParams, SurfaceParams, choice_code
from ..physics.model import mat32
from ..physics.pool import SURFACE, Pool
from ..physics.shape import cap_factor, wp_contact_radius

wp = warp()

#: kernel codes of MapParams.profile
PROFILE_CAP = choice_code(MapParams, "profile", "cap")
PROFILE_PAPER = choice_code(MapParams, "profile", "paper")

__all__ = ["PaintModel", "DropShape", "paint_model", "drop_shape", "splat_droplets", "splat"]


@wp.struct
class PaintModel:
    res: int
    n_faces: int
    face_offset: int
    island: wp.array2d(dtype=wp.int32)
    jump_edge: wp.array2d(dtype=wp.int32)
    face_island: wp.array(dtype=wp.int32)
    face_J: wp.array(dtype=mat32)
    he_face: wp.array(dtype=wp.int32)
    he_island: wp.array(dtype=wp.int32)
    he_twin: wp.array(dtype=wp.int32)
    he_uv: wp.array(dtype=wp.vec2)
    he_twin_uv: wp.array(dtype=wp.vec2)
    he_map: wp.array(dtype=wp.mat22)


@wp.struct
class DropShape:
    """The shape law of one body's droplets: mass -> contact radius, cap height."""

    rho: float
    cap_factor: float
    sin_theta: float
    cos_theta: float
    radius_law: int
    paper_k: float


def drop_shape(material, water, surface) -> DropShape:
    """The :class:`DropShape` of droplets on a body of ``material``."""
    th = math.radians(material.contact_angle)
    sh = DropShape()
    sh.rho = water.density
    sh.cap_factor = float(cap_factor(th))
    sh.sin_theta, sh.cos_theta = math.sin(th), math.cos(th)
    sh.radius_law = choice_code(SurfaceParams, "radius_law", surface.radius_law)
    sh.paper_k = surface.paper_radius_per_mass
    return sh


def paint_model(atlas, face_offset: int, device) -> PaintModel:
    """The atlas tables the splat reads, on ``device``; the body's faces are
    ``face_offset .. face_offset + F - 1`` in the pool."""
    a, d = atlas, device
    pm = PaintModel()
    pm.res, pm.n_faces, pm.face_offset = a.resolution, len(a.faces), face_offset
    pm.island = wp.array(a.island.astype(np.int32), dtype=wp.int32, device=d)
    pm.jump_edge = wp.array(a.jump_edge.astype(np.int32), dtype=wp.int32, device=d)
    pm.face_island = wp.array(a.face_island.astype(np.int32), dtype=wp.int32, device=d)
    pm.face_J = wp.array(a.jacobian.astype(np.float32), dtype=mat32, device=d)
    pm.he_face = wp.array(a.he_face.astype(np.int32), dtype=wp.int32, device=d)
    pm.he_island = wp.array(a.he_island.astype(np.int32), dtype=wp.int32, device=d)
    pm.he_twin = wp.array(a.he_twin.astype(np.int32), dtype=wp.int32, device=d)
    pm.he_uv = wp.array(a.he_uv.reshape(-1, 2).astype(np.float32), dtype=wp.vec2, device=d)
    pm.he_twin_uv = wp.array(a.he_twin_uv.reshape(-1, 2).astype(np.float32), dtype=wp.vec2,
                             device=d)
    pm.he_map = wp.array(a.he_map.astype(np.float32), dtype=wp.mat22, device=d)
    return pm


@wp.func
def cap_profile(d: float, a: float, Rs: float, h0: float, profile: int) -> float:
    if profile == PROFILE_PAPER:
        return h0 * (1.0 - d / a)
    return wp.sqrt(wp.max(Rs * Rs - d * d, 0.0)) - (Rs - h0)


@wp.func
def splat_disc(pm: PaintModel, c: wp.vec2, J: mat32, isl: int, a: float, Rs: float, h0: float,
               profile: int, height: wp.array2d(dtype=float), cover: wp.array2d(dtype=float)):
    """Draw one contact disc of metric radius a centred at uv c, on the texels of island isl."""
    ju = wp.vec3(J[0, 0], J[1, 0], J[2, 0])
    jv = wp.vec3(J[0, 1], J[1, 1], J[2, 1])
    g00 = wp.dot(ju, ju)
    g01 = wp.dot(ju, jv)
    g11 = wp.dot(jv, jv)
    tr = g00 + g11
    det = g00 * g11 - g01 * g01
    lam = 0.5 * tr - wp.sqrt(wp.max(0.25 * tr * tr - det, 0.0))
    if lam <= 0.0:
        return
    res = pm.res
    r_t = int(wp.ceil(a / wp.sqrt(lam) * float(res))) + 1
    ci = int(wp.floor(c[0] * float(res)))
    cj = int(wp.floor(c[1] * float(res)))
    j0 = wp.max(cj - r_t, 0)
    j1 = wp.min(cj + r_t, res - 1)
    i0 = wp.max(ci - r_t, 0)
    i1 = wp.min(ci + r_t, res - 1)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            if pm.island[j, i] != isl:
                continue
            du = (float(i) + 0.5) / float(res) - c[0]
            dv = (float(j) + 0.5) / float(res) - c[1]
            d = wp.length(ju * du + jv * dv)
            if d < a:
                wp.atomic_max(height, j, i, cap_profile(d, a, Rs, h0, profile))
                wp.atomic_max(cover, j, i, 1.0)


@wp.kernel
def splat_droplets(pm: PaintModel, shape: DropShape, profile: int, pool: Pool,
                   # outputs
                   height: wp.array2d(dtype=float), cover: wp.array2d(dtype=float)):
    i = wp.tid()
    if pool.phase[i] != SURFACE:
        return
    f = pool.face[i] - pm.face_offset
    if f < 0 or f >= pm.n_faces:
        return
    a = wp_contact_radius(pool.mass[i], shape.rho, shape.cap_factor, shape.sin_theta,
                          shape.radius_law, shape.paper_k)
    Rs = a / shape.sin_theta
    h0 = Rs * (1.0 - shape.cos_theta)
    J = pm.face_J[f]
    isl = pm.face_island[f]
    c = pool.uv[i]
    splat_disc(pm, c, J, isl, a, Rs, h0, profile, height, cover)
    # parts of the footprint beyond the island's border: find the border edges under its rim
    ju = wp.vec3(J[0, 0], J[1, 0], J[2, 0])
    jv = wp.vec3(J[0, 1], J[1, 1], J[2, 1])
    res = pm.res
    e1 = int(-1)
    e2 = int(-1)
    for k in range(12):
        phi = float(k) * 0.5235987755982988
        e = wp.vec2(wp.cos(phi), wp.sin(phi))
        L = wp.length(ju * e[0] + jv * e[1])
        if L <= 0.0:
            continue
        q = c + e * (0.999 * a / L)
        ti = wp.clamp(int(wp.floor(q[0] * float(res))), 0, res - 1)
        tj = wp.clamp(int(wp.floor(q[1] * float(res))), 0, res - 1)
        if pm.island[tj, ti] == isl:
            continue
        h = pm.jump_edge[tj, ti]
        if h < 0:
            continue
        if pm.he_island[h] != isl or pm.he_twin[h] < 0:
            continue
        if h == e1 or h == e2:
            continue
        if e1 < 0:
            e1 = h
        elif e2 < 0:
            e2 = h
    for n in range(2):
        h = e1
        if n == 1:
            h = e2
        if h < 0:
            continue
        tw = pm.he_twin[h]
        ua = pm.he_uv[2 * h]
        ub = pm.he_uv[2 * h + 1]
        ab = ub - ua
        t = wp.clamp(wp.dot(c - ua, ab) / wp.dot(ab, ab), 0.0, 1.0)
        Q = ua + t * ab
        Q2 = pm.he_twin_uv[2 * h] + t * (pm.he_twin_uv[2 * h + 1] - pm.he_twin_uv[2 * h])
        c2 = Q2 + pm.he_map[h] * (c - Q)
        f2 = pm.he_face[tw]
        splat_disc(pm, c2, pm.face_J[f2], pm.face_island[f2], a, Rs, h0, profile, height, cover)


def splat(pm: PaintModel, shape: DropShape, profile: str, pool, n: int, device):
    """(height, coverage) Warp arrays of the body's surface droplets among slots < n."""
    R = pm.res
    h = wp.zeros((R, R), dtype=float, device=device)
    c = wp.zeros((R, R), dtype=float, device=device)
    wp.launch(splat_droplets, dim=n,
              inputs=[pm, shape, choice_code(MapParams, "profile", profile), pool.struct],
              outputs=[h, c], device=device)
    return h, c
