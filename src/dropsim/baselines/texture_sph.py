"""A dimension-reduced SPH baseline: weakly compressible SPH in an atlas's texture space.

The comparison [23] of Lin et al. 2022 (Xiao et al. 2015): the fluid is a set of particles
that live on the surface, each at a uv point of the atlas; the SPH sums run over metric
distances between the particles' surface points (a 2D cubic-spline kernel of support ``h``),
with a Tait equation of state, Monaghan's artificial viscosity and a cohesion force for surface
tension; gravity and the wind's drag are projected into each particle's tangent plane. As in
the paper's comparison, there is **no seam handling**: particles only see neighbours on their
own UV island, and a particle whose uv leaves its island (or the surface) is removed and its
mass counted as ``leaked``. That is the failure the paper's figure 16 shows.

Velocities are object-space tangent vectors; a step moves a particle by pinv(J) v dt in uv
(J = dP/duv of the triangle it is in), so the baseline pays the same texture-space costs as
dropsim, without its seam map. Numpy and SciPy (a k-d tree for the neighbours) only.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TextureSPH"]


def _w2(r, h):
    """2D cubic-spline kernel (support h) and its derivative dW/dr."""
    q = r / h
    s = 40.0 / (7.0 * math.pi * h * h)
    w = np.where(q < 0.5, s * (6 * q ** 3 - 6 * q ** 2 + 1),
                 np.where(q < 1.0, s * 2 * (1 - q) ** 3, 0.0))
    dw = np.where(q < 0.5, s * (18 * q ** 2 - 12 * q) / h,
                  np.where(q < 1.0, -s * 6 * (1 - q) ** 2 / h, 0.0))
    return w, dw


class TextureSPH:
    """Particles of water on one body's atlas (object space; ``gravity`` and ``wind`` in the
    body's frame).

    ``spacing``: particle spacing (m); each particle carries ``rho0 * spacing**2 * depth`` kg
    (a film ``depth`` thick). ``stiffness`` (Pa-like, per unit of (rho/rho0)^7 - 1), ``alpha``
    artificial viscosity, ``cohesion`` surface-tension strength, ``drag`` of the wind (1/s)."""

    def __init__(self, atlas, gravity=(0.0, -9.81, 0.0), wind=(0.0, 0.0, 0.0), spacing=1e-3,
                 depth=1e-3, rho0=1000.0, stiffness=None, gamma=7.0, alpha=0.08, cohesion=0.5,
                 drag=0.0):
        self.atlas = atlas
        self.g = np.asarray(gravity, float)
        self.wind = np.asarray(wind, float)
        self.dx = float(spacing)
        self.h = 2.0 * self.dx
        self.rho0 = float(rho0)
        self.m = self.rho0 * self.dx ** 2            # area density: kg per m^2 of surface
        self.mass_per_particle = self.rho0 * self.dx ** 2 * float(depth)
        g = float(np.linalg.norm(self.g)) or 9.81
        # speed of sound 10x the fastest expected speed (a 5 cm slide under g)
        c = 10.0 * math.sqrt(2 * g * 0.05)
        self.stiffness = float(stiffness) if stiffness is not None else self.rho0 * c * c / gamma
        self.gamma, self.alpha, self.c = float(gamma), float(alpha), c
        self.cohesion, self.drag = float(cohesion), float(drag)
        self.uv = np.zeros((0, 2))
        self.vel = np.zeros((0, 3))
        self.island = np.zeros(0, np.int64)
        self.leaked = 0                                   # particles removed at island borders
        self.time = 0.0
        self.steps = 0
        self._fuv = atlas.uvs[atlas.face_uvs]               # (F, 3, 2)
        self._fxyz = atlas.vertices[atlas.faces]            # (F, 3, 3)
        self._pinv = np.linalg.pinv(atlas.jacobian)         # (F, 2, 3)

    # ------------------------------------------------------------------ state
    @property
    def n(self) -> int:
        return len(self.uv)

    def total_mass(self) -> float:
        return self.n * self.mass_per_particle

    def kinetic_energy(self) -> float:
        return 0.5 * self.mass_per_particle * float((self.vel ** 2).sum())

    def _lookup(self, uv):
        """(face, barycentrics, island, on-surface) of uv points (nearest texel's triangle)."""
        a = self.atlas
        R = a.resolution
        i = np.clip((uv[:, 0] * R).astype(int), 0, R - 1)
        j = np.clip((uv[:, 1] * R).astype(int), 0, R - 1)
        f = a.tri[j, i].astype(np.int64)
        on = (f >= 0) & (uv >= 0).all(1) & (uv <= 1).all(1)
        f = np.maximum(f, 0)
        t = self._fuv[f]
        d0, d1, d2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0], uv - t[:, 0]
        den = d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]
        den = np.where(np.abs(den) < 1e-30, 1e-30, den)
        b1 = (d2[:, 0] * d1[:, 1] - d2[:, 1] * d1[:, 0]) / den
        b2 = (d0[:, 0] * d2[:, 1] - d0[:, 1] * d2[:, 0]) / den
        bary = np.stack([1 - b1 - b2, b1, b2], 1)
        return f, bary, np.where(on, a.island[j, i], -1), on

    def add_drop(self, uv, radius, velocity=(0.0, 0.0, 0.0)):
        """Seed a disc of particles of ``radius`` metres round a uv point, on a square lattice
        of the spacing in the tangent plane; returns how many were added."""
        a = self.atlas
        c = np.asarray(uv, float).reshape(1, 2)
        f, _, isl, on = self._lookup(c)
        if not on[0]:
            raise ValueError(f"uv {c[0].tolist()} is not on the surface")
        J = a.jacobian[f[0]]                                   # (3, 2)
        T = J[:, 0] / np.linalg.norm(J[:, 0])
        N = a.face_normals[f[0]]
        B = np.cross(N, T)
        k = int(math.ceil(radius / self.dx))
        g = np.arange(-k, k + 1) * self.dx
        X, Y = np.meshgrid(g, g)
        keep = X ** 2 + Y ** 2 <= radius ** 2
        d3 = X[keep, None] * T + Y[keep, None] * B              # tangent offsets (m)
        duv = d3 @ self._pinv[f[0]].T
        new = c + duv
        _, _, nisl, non = self._lookup(new)
        ok = non & (nisl == isl[0])
        self.uv = np.concatenate([self.uv, new[ok]])
        self.vel = np.concatenate([self.vel, np.tile(np.asarray(velocity, float),
                                                     (int(ok.sum()), 1))])
        self.island = np.concatenate([self.island, nisl[ok]])
        return int(ok.sum())

    def stable_dt(self) -> float:
        """The CFL step (0.25 h / (c + the fastest particle)) the scheme needs to stay
        stable; larger steps make the drop ring and blow up."""
        vmax = float(np.sqrt((self.vel ** 2).sum(1)).max()) if self.n else 0.0
        return 0.25 * self.h / (self.c + vmax)

    # ------------------------------------------------------------------ the step
    def step(self, dt: float):
        """One symplectic-Euler step of ``dt`` seconds."""
        from scipy.spatial import cKDTree

        a = self.atlas
        if self.n == 0:
            self.time += dt
            self.steps += 1
            return
        f, bary, isl, on = self._lookup(self.uv)
        P = np.einsum("nk,nkd->nd", bary, self._fxyz[f])
        N = a.face_normals[f]
        tree = cKDTree(P)
        pairs = tree.query_pairs(self.h, output_type="ndarray")
        if len(pairs):
            same = self.island[pairs[:, 0]] == self.island[pairs[:, 1]]   # no seam handling
            pairs = pairs[same]
        i, j = (pairs[:, 0], pairs[:, 1]) if len(pairs) else (np.zeros(0, int),) * 2
        d = P[i] - P[j]
        r = np.linalg.norm(d, axis=1)
        w, dw = _w2(r, self.h)
        w0, _ = _w2(np.zeros(1), self.h)
        rho = np.full(self.n, self.m * w0[0])
        np.add.at(rho, i, self.m * w)
        np.add.at(rho, j, self.m * w)
        p = self.stiffness * ((rho / self.rho0) ** self.gamma - 1.0)
        p = np.maximum(p, 0.0)                    # no tensile pull (cohesion does that)
        acc = np.zeros((self.n, 3))
        if len(i):
            e = d / np.maximum(r, 1e-12)[:, None]
            # pressure, symmetric form
            fp = -self.m * (p[i] / rho[i] ** 2 + p[j] / rho[j] ** 2) * dw
            # Monaghan artificial viscosity
            vij = self.vel[i] - self.vel[j]
            vr = (vij * d).sum(1)
            mu = self.h * vr / (r ** 2 + 0.01 * self.h ** 2)
            pi_ = np.where(vr < 0, -self.alpha * self.c * mu / (0.5 * (rho[i] + rho[j])), 0.0)
            fv = -self.m * pi_ * dw
            # cohesion (surface tension): a pull towards neighbours within the support
            q = r / self.h
            coh = self.cohesion * 9.81 * np.where(q < 1.0, np.sin(np.pi * q), 0.0)
            fij = (fp + fv)[:, None] * e - coh[:, None] * e
            np.add.at(acc, i, fij)
            np.add.at(acc, j, -fij)
        ext = self.g + self.drag * (self.wind - self.vel)
        acc += ext
        acc -= (acc * N).sum(1, keepdims=True) * N               # in the tangent plane
        v = self.vel + acc * dt
        v -= (v * N).sum(1, keepdims=True) * N
        uv = self.uv + np.einsum("nij,nj->ni", self._pinv[f], v) * dt
        _, _, nisl, non = self._lookup(uv)
        stay = non & (nisl == self.island)                        # off the island: removed
        self.leaked += int((~stay).sum())
        self.uv, self.vel, self.island = uv[stay], v[stay], self.island[stay]
        self.time += dt
        self.steps += 1

    def world_points(self, transform=None):
        """(n, 3) object-space (or, with a 4x4 ``transform``, world) positions."""
        f, bary, _, _ = self._lookup(self.uv)
        P = np.einsum("nk,nkd->nd", bary, self._fxyz[f])
        if transform is None:
            return P
        M = np.asarray(transform, float)
        return P @ M[:3, :3].T + M[:3, 3]
