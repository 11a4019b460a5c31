"""A deforming body's rows of the :class:`~dropsim.physics.model.SurfaceModel` made again from
its vertices, in kernels (one thread a face, a corner or a seam half-edge), the twin of
:func:`dropsim.deform.deformed_tables` (numpy, float64), which the tests compare them with:

1. per face: the corners' positions, the unit normal, the Jacobian J = E T^-1 (T^-1 of the
   corners' UVs, fixed, given), the tangent frame (T along dP/du, B along dP/dv made
   orthogonal), (J^T J)^-1 J^T, each corner's angle and the area;
2. per corner: the crease-aware vertex normal (angle-weighted over the faces around the
   vertex whose normals are within the crease angle of the corner's face);
3. per face: the second fundamental form fitted to the edges' changes of the corner normals
   (Rusinkiewicz 2004), as a 3D tensor;
4. per corner: those tensors averaged over the faces around the vertex (area-weighted, within
   the crease angle);
5. per face: the mean of its corners' tensors in its own (T, B) basis;
6. per seam half-edge: the hinge rotation about the edge taking this face's normal to its
   twin's;
7. per corner: the residual motion's velocity and acceleration (given per vertex).

The faces around a vertex come as a CSR list of corners (``vstart``, ``vcorner``), made once.
"""

from __future__ import annotations

import numpy as np

from ..backend import warp
from .model import SurfaceModel, mat23, mat32

wp = warp()

__all__ = ["SurfaceUpdate", "uv_edge_inverses", "update_indices"]


@wp.kernel
def face_pass(X: wp.array(dtype=wp.vec3), faces: wp.array(dtype=wp.int32),
              uv_inv: wp.array(dtype=wp.mat22), fo: int, model: SurfaceModel,
              angle: wp.array(dtype=float), area: wp.array(dtype=float)):
    f = wp.tid()
    g = fo + f
    p0 = X[faces[3 * f]]
    p1 = X[faces[3 * f + 1]]
    p2 = X[faces[3 * f + 2]]
    model.corner_pos[3 * g] = p0
    model.corner_pos[3 * g + 1] = p1
    model.corner_pos[3 * g + 2] = p2
    e1 = p1 - p0
    e2 = p2 - p0
    c = wp.cross(e1, e2)
    a2 = wp.length(c)
    n = c / wp.max(a2, 1.0e-30)
    model.face_normal[g] = n
    area[f] = 0.5 * a2
    Ti = uv_inv[f]
    ju = e1 * Ti[0, 0] + e2 * Ti[1, 0]
    jv = e1 * Ti[0, 1] + e2 * Ti[1, 1]
    model.face_J[g] = mat32(ju[0], jv[0], ju[1], jv[1], ju[2], jv[2])
    T = ju - wp.dot(ju, n) * n
    T = T / wp.max(wp.length(T), 1.0e-30)
    B = jv - wp.dot(jv, n) * n - wp.dot(jv, T) * T
    B = B / wp.max(wp.length(B), 1.0e-30)
    model.face_T[g] = T
    model.face_B[g] = B
    # (J^T J)^-1 J^T (zero where J^T J is singular, as the numpy twin)
    a = wp.dot(ju, ju)
    b = wp.dot(ju, jv)
    d = wp.dot(jv, jv)
    det = a * d - b * b
    P = mat23(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if wp.abs(det) > 1.0e-30:
        r0 = (ju * d - jv * b) / det
        r1 = (jv * a - ju * b) / det
        P = mat23(r0[0], r0[1], r0[2], r1[0], r1[1], r1[2])
    model.face_pinv[g] = P
    for k in range(3):
        pk = X[faces[3 * f + k]]
        qa = X[faces[3 * f + (k + 1) % 3]] - pk
        qb = X[faces[3 * f + (k + 2) % 3]] - pk
        cs = wp.dot(qa, qb) / wp.max(wp.length(qa) * wp.length(qb), 1.0e-30)
        angle[3 * f + k] = wp.acos(wp.clamp(cs, -1.0, 1.0))


@wp.kernel
def corner_normal_pass(corner_vert: wp.array(dtype=wp.int32), vstart: wp.array(dtype=wp.int32),
                       vcorner: wp.array(dtype=wp.int32), angle: wp.array(dtype=float),
                       cos_crease: float, fo: int, model: SurfaceModel):
    i = wp.tid()
    f = i / 3
    v = corner_vert[i]
    nf = model.face_normal[fo + f]
    acc = wp.vec3(0.0)
    for k in range(vstart[v], vstart[v + 1]):
        j = vcorner[k]
        nj = model.face_normal[fo + j / 3]
        if wp.dot(nf, nj) >= cos_crease - 1.0e-6:
            acc = acc + nj * angle[j]
    L = wp.length(acc)
    if L < 1.0e-12:
        acc = nf
    else:
        acc = acc / L
    model.corner_nrm[3 * fo + i] = acc


@wp.kernel
def tensor_pass(fo: int, model: SurfaceModel, S: wp.array(dtype=wp.mat33)):
    f = wp.tid()
    g = fo + f
    T = model.face_T[g]
    B = model.face_B[g]
    # least squares for (e, f, g) of II = [[e, f], [f, g]]: dn = II e over the three edges
    A = wp.mat33(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    r = wp.vec3(0.0)
    for c in range(3):
        e = model.corner_pos[3 * g + (c + 2) % 3] - model.corner_pos[3 * g + (c + 1) % 3]
        dn = model.corner_nrm[3 * g + (c + 2) % 3] - model.corner_nrm[3 * g + (c + 1) % 3]
        x = wp.dot(e, T)
        y = wp.dot(e, B)
        u = wp.dot(dn, T)
        w = wp.dot(dn, B)
        # rows (x, y, 0) -> u and (0, x, y) -> w
        A = A + wp.mat33(x * x, x * y, 0.0, x * y, y * y + x * x, x * y, 0.0, x * y, y * y)
        r = r + wp.vec3(x * u, y * u + x * w, y * w)
    efg = wp.vec3(0.0)
    if wp.abs(wp.determinant(A)) > 1.0e-30:
        efg = wp.inverse(A) * r
    # as a 3D tensor [T B] II [T B]^T
    S[f] = (wp.outer(T, T) * efg[0] + (wp.outer(T, B) + wp.outer(B, T)) * efg[1]
            + wp.outer(B, B) * efg[2])


@wp.kernel
def tensor_average_pass(corner_vert: wp.array(dtype=wp.int32), vstart: wp.array(dtype=wp.int32),
                        vcorner: wp.array(dtype=wp.int32), S: wp.array(dtype=wp.mat33),
                        area: wp.array(dtype=float), cos_crease: float, fo: int,
                        model: SurfaceModel, Sc: wp.array(dtype=wp.mat33)):
    i = wp.tid()
    f = i / 3
    v = corner_vert[i]
    nf = model.face_normal[fo + f]
    acc = wp.mat33(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ws = float(0.0)
    for k in range(vstart[v], vstart[v + 1]):
        j = vcorner[k]
        fj = j / 3
        if wp.dot(nf, model.face_normal[fo + fj]) >= cos_crease - 1.0e-6:
            acc = acc + S[fj] * area[fj]
            ws = ws + area[fj]
    Sc[i] = acc / wp.max(ws, 1.0e-30)


@wp.kernel
def shape_pass(Sc: wp.array(dtype=wp.mat33), fo: int, model: SurfaceModel):
    f = wp.tid()
    g = fo + f
    M = (Sc[3 * f] + Sc[3 * f + 1] + Sc[3 * f + 2]) / 3.0
    T = model.face_T[g]
    B = model.face_B[g]
    MT = M * T
    MB = M * B
    model.face_shape[g] = wp.mat22(wp.dot(T, MT), wp.dot(T, MB), wp.dot(B, MT), wp.dot(B, MB))


@wp.kernel
def hinge_pass(X: wp.array(dtype=wp.vec3), he_a: wp.array(dtype=wp.int32),
               he_b: wp.array(dtype=wp.int32), he_face: wp.array(dtype=wp.int32),
               he_twin_face: wp.array(dtype=wp.int32), has_twin: wp.array(dtype=wp.int32),
               fo: int, ho: int, model: SurfaceModel):
    h = wp.tid()
    R = wp.identity(n=3, dtype=float)
    if has_twin[h] != 0:
        k = wp.normalize(X[he_b[h]] - X[he_a[h]])
        n0 = model.face_normal[fo + he_face[h]]
        n1 = model.face_normal[fo + he_twin_face[h]]
        ang = wp.atan2(wp.dot(wp.cross(n0, n1), k), wp.dot(n0, n1))
        K = wp.skew(k)
        R = R + K * wp.sin(ang) + (K * K) * (1.0 - wp.cos(ang))
    model.he_rot[ho + h] = R


@wp.kernel
def motion_pass(faces: wp.array(dtype=wp.int32), vel: wp.array(dtype=wp.vec3),
                acc: wp.array(dtype=wp.vec3), fo: int, model: SurfaceModel):
    i = wp.tid()
    model.corner_vel[3 * fo + i] = vel[faces[i]]
    model.corner_acc[3 * fo + i] = acc[faces[i]]


def _inv2(T):
    det = T[:, 0, 0] * T[:, 1, 1] - T[:, 0, 1] * T[:, 1, 0]
    ok = np.abs(det) > 1e-300
    out = np.zeros_like(T)
    out[ok, 0, 0] = T[ok, 1, 1] / det[ok]
    out[ok, 1, 1] = T[ok, 0, 0] / det[ok]
    out[ok, 0, 1] = -T[ok, 0, 1] / det[ok]
    out[ok, 1, 0] = -T[ok, 1, 0] / det[ok]
    return out


def uv_edge_inverses(atlas) -> np.ndarray:
    """(F, 2, 2) float64: the inverse of each face's uv edge matrix [uv1 - uv0, uv2 - uv0]
    (zero where it is singular): J = E T^-1 with E the face's 3D edges."""
    uv = atlas.uvs[atlas.face_uvs]
    return _inv2(np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], axis=2))


def update_indices(atlas) -> dict:
    """The update's index tables of an atlas (int64 numpy): "corner_vert" (3F) each corner's
    vertex; "vstart" (V + 1) and "vcorner" (3F) the corners about each vertex (CSR, corners
    in their order); and per seam half-edge (H) "he_a", "he_b" its edge's vertices, "he_face"
    its face, "he_twin_face" its twin's face (its own where it has none) and "has_twin".
    The Warp kernels (:class:`SurfaceUpdate`), the WGSL programs
    (:func:`dropsim.webgpu.deform.deform_tables`) and the numpy twin read the same."""
    faces = np.asarray(atlas.faces, np.int64)
    vert = faces.reshape(-1)
    counts = np.bincount(vert, minlength=len(atlas.vertices))
    f, c = np.asarray(atlas.he_face, np.int64), np.asarray(atlas.he_corner, np.int64)
    twin = np.asarray(atlas.he_twin, np.int64)
    has = twin >= 0
    return {"corner_vert": vert, "vstart": np.r_[0, np.cumsum(counts)],
            "vcorner": np.argsort(vert, kind="stable"), "he_a": faces[f, c],
            "he_b": faces[f, (c + 1) % 3], "he_face": f,
            "he_twin_face": np.where(has, f[np.maximum(twin, 0)], f), "has_twin": has}


class SurfaceUpdate:
    """The fixed tables of one body's update (its faces, the UVs' inverse, the CSR list of the
    corners around each vertex, its seams) and its scratch arrays, on ``device``;
    :meth:`run` writes the body's rows of a surface model from its vertices."""

    def __init__(self, atlas, crease_angle: float, device):
        F = len(atlas.faces)
        self.F, self.H, self.device = F, len(atlas.he_face), device
        self.cos_crease = float(np.cos(np.radians(crease_angle)))
        faces = np.asarray(atlas.faces, np.int64)

        def arr(a, dtype):
            return wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)

        self.faces = arr(faces.reshape(-1).astype(np.int32), wp.int32)
        self.uv_inv = arr(uv_edge_inverses(atlas).astype(np.float32), wp.mat22)
        ix = update_indices(atlas)
        for k in ("vstart", "vcorner", "corner_vert"):
            setattr(self, k, arr(ix[k].astype(np.int32), wp.int32))
        H = max(self.H, 1)
        for k in ("he_a", "he_b", "he_face", "he_twin_face", "has_twin"):
            a = ix[k].astype(np.int32)
            setattr(self, k, arr(np.r_[a, np.zeros(H - len(a), np.int32)], wp.int32))
        V = len(atlas.vertices)
        self.X = wp.zeros(V, dtype=wp.vec3, device=device)
        self.vel = wp.zeros(V, dtype=wp.vec3, device=device)
        self.acc = wp.zeros(V, dtype=wp.vec3, device=device)
        self.angle = wp.zeros(3 * F, dtype=float, device=device)
        self.area = wp.zeros(F, dtype=float, device=device)
        self.S = wp.zeros(F, dtype=wp.mat33, device=device)
        self.Sc = wp.zeros(3 * F, dtype=wp.mat33, device=device)

    def run(self, model: SurfaceModel, fo: int, ho: int, X, vel, acc):
        """Write the rows of faces fo.. and seam half-edges ho.. of ``model`` for vertices X
        moving at vel with acceleration acc ((V, 3) numpy, object space)."""
        from ..backend import host_write

        host_write(self.X, np.asarray(X, np.float32))
        host_write(self.vel, np.asarray(vel, np.float32))
        host_write(self.acc, np.asarray(acc, np.float32))
        d, F = self.device, self.F
        wp.launch(face_pass, dim=F, inputs=[self.X, self.faces, self.uv_inv, fo, model,
                                            self.angle, self.area], device=d)
        wp.launch(corner_normal_pass, dim=3 * F, inputs=[self.corner_vert, self.vstart,
                                                         self.vcorner, self.angle,
                                                         self.cos_crease, fo, model], device=d)
        wp.launch(tensor_pass, dim=F, inputs=[fo, model, self.S], device=d)
        wp.launch(tensor_average_pass, dim=3 * F, inputs=[self.corner_vert, self.vstart,
                                                          self.vcorner, self.S, self.area,
                                                          self.cos_crease, fo, model, self.Sc],
                  device=d)
        wp.launch(shape_pass, dim=F, inputs=[self.Sc, fo, model], device=d)
        if self.H:
            wp.launch(hinge_pass, dim=self.H, inputs=[self.X, self.he_a, self.he_b,
                                                      self.he_face, self.he_twin_face,
                                                      self.has_twin, fo, ho, model], device=d)
        wp.launch(motion_pass, dim=3 * F, inputs=[self.faces, self.vel, self.acc, fo, model],
                  device=d)
