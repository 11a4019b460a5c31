"""The air step on the WebGPU engine (``wgsl/air.wgsl``): drag, Velocity-Verlet and the
landing ray cast against the bodies' BVHs (:mod:`.bvh`), for the air droplets of a pool
given as arrays. It returns each slot's new state and what happened to it (flying, landed
with its body, face and barycentrics, or lost); attaching and freeing are the pool's.
"""

from __future__ import annotations

import numpy as np

from ..physics.pool import AIR
from .bvh import flat_bvh, join_bvhs, refit_bvh
from .engine import engine as default_engine, line_groups

__all__ = ["AirStep", "FLYING", "LANDED", "LOST"]

FLYING, LANDED, LOST = 0, 1, 2


def _vec(v):
    return [float(v[0]), float(v[1]), float(v[2])]


class AirStep:
    """The air step of bodies given by their object-space meshes (``meshes``: (vertices,
    faces) each, in the scene's body order) with global face offsets ``face_offsets``, for
    pools of up to ``capacity`` slots."""

    def __init__(self, meshes, face_offsets, capacity: int, eng=None):
        e = self.engine = eng or default_engine()
        self.n_bodies = len(meshes)
        self.capacity = int(capacity)
        if meshes:
            self.trees = [flat_bvh(v, f) for v, f in meshes]
            self.faces = [f for _, f in meshes]
            nodes, tris, self.roots = join_bvhs(self.trees)
        else:
            nodes, tris = np.zeros((1, 8), np.float32), np.zeros((1, 12), np.float32)
            self.roots = np.zeros((0, 4), np.int32)
        self.nodes, self.tris = e.buffer(nodes), e.buffer(tris)
        self.face_offsets = np.asarray(face_offsets, np.int32)
        self.drops = e.buffer(size=self.capacity * 12 * 4)
        #: each body's fastest vertex (m/s) while it deforms (deform), 0 while rigid
        self.fastest = np.zeros(max(self.n_bodies, 1), np.float32)
        self.hits = e.buffer(size=self.capacity * 8 * 4)

    def deform(self, b: int, vertices, fastest: float):
        """Body ``b`` deforms: its tree refit to its ``vertices`` now (object space) and the
        speed of its fastest vertex (m/s) for the cast (0: rigid again)."""
        nodes, tris = refit_bvh(*self.trees[b], vertices, self.faces[b])
        self.engine.write_at(self.nodes, int(self.roots[b, 0]) * 32, nodes)
        self.engine.write_at(self.tris, int(self.roots[b, 1]) * 48, tris)
        self.fastest[b] = fastest

    def step(self, ap, frames, x, v, mass, phase, accel, age, motion=None):
        """One step of the Warp engine's ``AirParams`` ``ap`` for slots given by arrays (x, v,
        accel (n, 3); mass, phase, age (n,)); ``frames``: (rot (B, 3, 3) world from object,
        trans, lin_vel, omega_world (B, 3)); ``motion``: a GPU buffer of the corners' motion
        (surface.wgsl's), read for the bodies :meth:`deform` made deform. Returns {"x", "v",
        "accel", "age", "status", "body", "face", "bary" (n, 3), "frac"} (a landed slot's x
        and v at its hit, v less a deforming surface's own velocity there)."""
        e = self.engine
        n = len(x)
        if n > self.capacity:
            raise ValueError(f"{n} slots: the air step was made for {self.capacity}")
        d = np.zeros((max(n, 1), 12), np.float32)
        d[:n, 0:3], d[:n, 3], d[:n, 4:7] = x, mass, v
        d.view(np.int32)[:n, 7] = phase
        d[:n, 8:11], d[:n, 11] = accel, age
        B = max(self.n_bodies, 1)
        bod = np.zeros((B, 24), np.float32)
        rot, trans, lin_vel, omega = frames
        for b in range(self.n_bodies):
            bod[b, 0:9] = np.asarray(rot[b], np.float32).reshape(9)
            bod[b, 9:12], bod[b, 12:15], bod[b, 15:18] = trans[b], lin_vel[b], omega[b]
            iv = bod[b].view(np.int32)
            iv[18], iv[19], iv[20] = self.face_offsets[b], self.roots[b, 0], self.roots[b, 1]
            if motion is not None:
                bod[b, 21] = self.fastest[b]
        e.write(self.drops, d)
        u = e.uniform(float(ap.dt), float(ap.rho), float(ap.rho_air), float(ap.mu_air),
                      *_vec(ap.gravity), *_vec(ap.wind),
                      int(ap.drag_law), float(ap.kill_y), *_vec(ap.lo), *_vec(ap.hi),
                      int(self.n_bodies), int(n))
        if getattr(self, "_still", None) is None:     # (no body deforms here: no motion read)
            self._still = e.buffer(np.zeros(8, np.float32))
        e.run("air", line_groups(n), u, self.drops, e.buffer(bod),
              self.nodes, self.tris, self.hits, self._still if motion is None else motion)
        out = e.read(self.drops, np.float32, (self.capacity, 12))[:n]
        h = e.read(self.hits, np.float32, (self.capacity, 8))[:n]
        hi = h.view(np.int32)
        status = np.where(np.asarray(phase) == AIR, h[:, 0].astype(np.int32), FLYING)
        bu, bv = h[:, 3], h[:, 4]
        return {"x": out[:, 0:3], "v": out[:, 4:7], "accel": out[:, 8:11], "age": out[:, 11],
                "status": status, "body": np.where(status == LANDED, hi[:, 1], -1),
                "face": np.where(status == LANDED, hi[:, 2], -1),
                "bary": np.stack([bu, bv, 1.0 - bu - bv], 1), "frac": h[:, 5]}
