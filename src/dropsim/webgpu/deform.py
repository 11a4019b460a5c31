"""A deforming body's update on the WebGPU engine (``wgsl/deform_*.wgsl``): the body's rows of
the surface step's tables (``corners``, ``faces``, ``hes`` and the corners' ``motion``, the
layouts of ``surface.wgsl``) made again on the GPU from its vertices, their velocity and
their acceleration, as :mod:`dropsim.physics.surface_update`'s kernels make the Warp
engine's rows (its numbered passes, the same operations in float32): faces (positions,
normal, Jacobian, tangent frame, pseudo-inverse, angles, area, the corners' motion), the
corners' crease-aware normals, each face's curvature tensor, the corners' averages, the
faces' shape operators, and the seams' hinge rotations. The browser package runs the same
programs for a deforming body in the page (its tables from :func:`deform_tables`)."""

from __future__ import annotations

import numpy as np

from .engine import engine as default_engine, line_groups

__all__ = ["GpuSurfaceUpdate", "deform_tables"]


def deform_tables(atlas) -> dict:
    """The fixed tables of the update of ``atlas`` (32-bit words, ints as their bits):
    "fixed" (F, 8): each face's vertices and the inverse of its uv edge matrix (float32 of
    the Warp engine's float64 inverse); "csr" (V + 1 + 3F, 1): the corners about each vertex
    (its CSR start, then the corners, in the Warp engine's order); "hinge" (max(H, 1), 4):
    each border half-edge's edge vertices, its face and its twin's face (-1: none)."""
    from ..physics.surface_update import update_indices, uv_edge_inverses

    faces = np.asarray(atlas.faces, np.int64)
    F = len(faces)
    fixed = np.zeros((F, 8), np.float32)
    fixed.view(np.int32)[:, 0:3] = faces
    fixed[:, 4:8] = uv_edge_inverses(atlas).astype(np.float32).reshape(F, 4)
    ix = update_indices(atlas)
    csr = np.concatenate([ix["vstart"], ix["vcorner"]]).astype(np.int32)
    H = len(ix["he_face"])
    hinge = np.zeros((max(H, 1), 4), np.int32)
    if H:
        hinge[:H, 0], hinge[:H, 1], hinge[:H, 2] = ix["he_a"], ix["he_b"], ix["he_face"]
        hinge[:H, 3] = np.where(ix["has_twin"], ix["he_twin_face"], -1)
    return {"fixed": fixed, "csr": csr.view(np.float32).reshape(-1, 1), "hinge": hinge}


class GpuSurfaceUpdate:
    """One body's update (its fixed tables on the GPU and its scratch buffers); :meth:`run`
    writes its rows of the surface tables."""

    def __init__(self, atlas, crease_angle: float, eng=None):
        e = self.engine = eng or default_engine()
        t = deform_tables(atlas)
        self.F, self.V, self.H = len(atlas.faces), len(atlas.vertices), len(atlas.he_face)
        self.cos_crease = float(np.cos(np.radians(crease_angle)))
        self.fixed, self.csr, self.hinge = (e.buffer(t["fixed"]), e.buffer(t["csr"]),
                                            e.buffer(t["hinge"]))
        self.points = e.buffer(size=self.V * 48)
        self.scratch = e.buffer(size=self.F * 16)
        self.S = e.buffer(size=self.F * 36)
        self.Sc = e.buffer(size=self.F * 108)

    def run(self, corners, faces, hes, motion, fo: int, ho: int, X, vel, acc):
        """Write the rows of faces fo.. and border half-edges ho.. of the tables (GPU
        buffers in surface.wgsl's layouts) and of ``motion`` for vertices X moving at vel
        with acceleration acc ((V, 3), object space). Recorded, not waited for."""
        e, F = self.engine, self.F
        pts = np.zeros((self.V, 3, 4), np.float32)
        pts[:, 0, :3], pts[:, 1, :3], pts[:, 2, :3] = X, vel, acc
        e.write(self.points, pts)
        u = {n: e.uniform(int(n), int(fo), int(ho), self.V, self.cos_crease)
             for n in (F, 3 * F, max(self.H, 1))}
        e.run("deform_faces", line_groups(F), u[F], self.points, self.fixed, corners, faces,
              motion, self.scratch)
        e.run("deform_normals", line_groups(3 * F), u[3 * F], self.fixed, self.csr, faces,
              self.scratch, corners)
        e.run("deform_tensor", line_groups(F), u[F], corners, faces, self.S)
        e.run("deform_average", line_groups(3 * F), u[3 * F], self.fixed, self.csr, faces,
              self.scratch, self.S, self.Sc)
        e.run("deform_shape", line_groups(F), u[F], self.Sc, faces)
        if self.H:
            e.run("deform_hinge", line_groups(self.H), u[max(self.H, 1)], self.points,
                  self.hinge, faces, hes)
