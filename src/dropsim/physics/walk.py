"""Moving on the surface: points, normals and curvature on the model's faces, and the triangle
walk that follows a step across edges and seams.

``walk`` follows a 3D tangent step from (face, uv) triangle by triangle. At an interior edge the
rest of the step, and any vectors carried along (velocity, acceleration), are rotated about the
edge into the next triangle's plane (the hinge map). At a seam the walk continues from the twin
point on the partner island with the half-edge's hinge rotation, or, in the paper's mode
(``seam_mode="paper"``), by eq. 24: B' = P' + B - P in uv, vectors kept in uv. At an open border
it stops and reports it (the droplet leaves).
"""

from __future__ import annotations

from ..backend import warp
from ..geometry.raster import barycentric
from ..params import SurfaceParams, choice_code
from .model import SurfaceModel

wp = warp()

#: kernel codes of SurfaceParams.seam_mode
SEAM_CARRY = choice_code(SurfaceParams, "seam_mode", "carry")
SEAM_PAPER = choice_code(SurfaceParams, "seam_mode", "paper")

#: walk status
ARRIVED, LEFT_BORDER, GAVE_UP = 0, 1, 2

__all__ = ["interp_normal", "point_on_face", "face_bary", "normal_curvature", "tangent",
           "keep_speed_tangent", "hinge", "walk", "SEAM_CARRY", "SEAM_PAPER", "ARRIVED",
           "LEFT_BORDER", "GAVE_UP"]


@wp.func
def interp_normal(model: SurfaceModel, f: int, l: wp.vec3) -> wp.vec3:
    n = l[0] * model.corner_nrm[3 * f] + l[1] * model.corner_nrm[3 * f + 1] + l[2] * model.corner_nrm[3 * f + 2]
    return wp.normalize(n)


@wp.func
def point_on_face(model: SurfaceModel, f: int, l: wp.vec3) -> wp.vec3:
    return l[0] * model.corner_pos[3 * f] + l[1] * model.corner_pos[3 * f + 1] + l[2] * model.corner_pos[3 * f + 2]


@wp.func
def surface_velocity(model: SurfaceModel, f: int, l: wp.vec3) -> wp.vec3:
    """A deforming surface's own velocity at barycentrics l of face f (object frame; zero on
    a rigid body)."""
    return l[0] * model.corner_vel[3 * f] + l[1] * model.corner_vel[3 * f + 1] + l[2] * model.corner_vel[3 * f + 2]


@wp.func
def surface_accel(model: SurfaceModel, f: int, l: wp.vec3) -> wp.vec3:
    """A deforming surface's own acceleration at barycentrics l of face f (object frame)."""
    return l[0] * model.corner_acc[3 * f] + l[1] * model.corner_acc[3 * f + 1] + l[2] * model.corner_acc[3 * f + 2]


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
            if seam_mode == SEAM_CARRY:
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
