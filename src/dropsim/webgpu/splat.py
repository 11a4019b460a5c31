"""The splat and the wet strokes on the WebGPU engine (``wgsl/splat.wgsl``,
``wgsl/strokes.wgsl``): what :class:`~dropsim.maps.splat.Splatter` and its strokes do with
Warp, drawn afresh every frame (a GPU redraws 10,000 droplets faster than it could track which
tiles changed).

The atlas's tables go up once; each frame the droplets' phase, face, id, uv and mass go up as
8 words a slot (``pack``), and the slots as they were at the last paint go up beside them for
the strokes. What the strokes remember between frames (:meth:`GpuSplat.stroke_state`) is the
painter's checkpoint, in the Warp splatter's format.
"""

from __future__ import annotations

import numpy as np

from ..geometry.atlas import pinv_jacobian
from ..maps.splat import erf_table
from ..physics.pool import FREE, SURFACE
from .engine import engine as default_engine, line_groups

__all__ = ["GpuSplat", "pack_drops", "splat_tables", "DROP_WORDS"]

#: 32-bit words a slot takes in the drops buffer
DROP_WORDS = 8


def pack_drops(pool, n: int, pinv=None, face_offset: int = 0) -> np.ndarray:
    """(n, 8) float32 of the first ``n`` slots of a pool (or a snapshot's pool): phase, face,
    id (their int32 bits), u, v, mass (kg, rounded to float32 as the Warp kernels round it),
    and, with the body's Jacobians' pseudo-inverses ``pinv`` (F, 2, 3)
    (:func:`~dropsim.geometry.atlas.pinv_jacobian`; its faces from ``face_offset``), the
    velocity of those on it in their face's uv, J^+ v (J times it is v along the surface),
    for the stretched footprints."""
    s = pool.struct
    out = np.zeros((n, DROP_WORDS), np.float32)
    iv = out.view(np.int32)
    iv[:, 0] = s.phase.numpy()[:n]
    iv[:, 1] = s.face.numpy()[:n]
    iv[:, 2] = s.id.numpy()[:n]
    out[:, 3:5] = s.uv.numpy()[:n]
    out[:, 5] = s.mass.numpy()[:n].astype(np.float32)
    if pinv is not None:
        f = iv[:, 1] - face_offset
        on = (iv[:, 0] == SURFACE) & (f >= 0) & (f < len(pinv))
        v = s.velocity.numpy()[:n][on].astype(np.float64)
        out[on, 6:8] = np.einsum("nij,nj->ni", pinv[f[on]], v)
    return out


def splat_tables(atlas) -> dict:
    """The atlas's tables as splat.wgsl reads them: "texel" (2R, R) int32 (island, then jump
    edge), "face" (F, 8) and "he" (max(H, 1), 16) (layouts in the program's header)."""
    a = atlas
    F, H = len(a.faces), len(a.he_face)
    face = np.zeros((F, 8), np.float32)
    face[:, :6] = a.jacobian.astype(np.float32).reshape(F, 6)
    face.view(np.int32)[:, 6] = a.face_island
    he = np.zeros((max(H, 1), 16), np.float32)
    hi = he.view(np.int32)
    hi[:H, 0], hi[:H, 1], hi[:H, 2] = a.he_face, a.he_island, a.he_twin
    he[:H, 3:7] = a.he_uv.reshape(H, 4)
    he[:H, 7:11] = a.he_twin_uv.reshape(H, 4)
    he[:H, 11:15] = a.he_map.reshape(H, 4)
    return {"texel": np.concatenate([a.island.astype(np.int32), a.jump_edge.astype(np.int32)]),
            "face": face, "he": he}


class GpuSplat:
    """The raw coverage and height (two planes of one GPU buffer, ``raw``) and the strokes of
    one body's droplets. ``shape``: the painter's :class:`~dropsim.maps.splat.DropShape`;
    ``profile``: its kernel code."""

    def __init__(self, atlas, face_offset: int, shape, profile: int, capacity: int, eng=None):
        e = self.engine = eng or default_engine()
        a = atlas
        R = self.R = a.resolution
        self.face_offset, self.n_faces, self.capacity = int(face_offset), len(a.faces), capacity
        t = splat_tables(a)
        self.texel, self.face, self.he = (e.buffer(t["texel"].reshape(-1)), e.buffer(t["face"]),
                                          e.buffer(t["he"]))
        self.erf = e.buffer(erf_table("cpu").numpy())
        self.raw = e.buffer(size=2 * R * R * 4)
        self.wet = e.buffer(size=R * R * 4)
        words = capacity * DROP_WORDS * 4
        self.drops, self.prev = e.buffer(size=words), e.buffer(size=words)
        self.shape = (float(shape.rho), float(shape.cap_factor), float(shape.sin_theta),
                      float(shape.cos_theta), int(shape.radius_law), float(shape.paper_k))
        self.stretch = (float(shape.stretch), float(shape.ca_speed))
        # (the uv velocity of a stretched footprint's drop: J^+ v, the pseudo-inverses once)
        self.pinv = pinv_jacobian(np.asarray(a.jacobian, np.float64)) if shape.stretch > 0 \
            else None
        self.profile = int(profile)
        self.u_clear = e.uniform(2 * R * R, 0, 0, 0)
        self.last = np.zeros((0, DROP_WORDS), np.float32)     # the slots at the last paint
        self.n = 0

    def _uniform(self, n, tail):
        rho, capf, sin_t, cos_t, law, pk = self.shape
        return self.engine.uniform(self.R, self.n_faces, self.face_offset, n, rho, capf, sin_t,
                                   cos_t, law, pk, *tail)

    def splat(self, pool) -> object:
        """Draw the pool's surface droplets (its high-water slots) into ``raw``; returns it.
        The slots drawn become the strokes' "now" (:meth:`strokes`)."""
        e = self.engine
        n = min(max(int(pool.high_water()), self.n), self.capacity)
        self.n = int(pool.high_water())
        self.now = pack_drops(pool, n, self.pinv, self.face_offset)
        before = np.zeros_like(self.now)
        k = min(len(self.last), n)
        before[:k] = self.last[:k]
        e.write(self.drops, self.now)
        e.write(self.prev, before)
        e.run("clear", line_groups(2 * self.R * self.R), self.u_clear, self.raw)
        e.run("splat", line_groups(n), self._uniform(n, (self.profile, SURFACE,
                                                         *self.stretch, 0, 0)), self.texel,
              self.face, self.he, self.drops, self.raw)
        return self.raw

    def strokes(self, wet: np.ndarray):
        """Wet (in place: an (R, R) float32 array) the paths the droplets of the last
        :meth:`splat` took since the splat before."""
        e = self.engine
        n = len(self.now)
        e.write(self.wet, np.ascontiguousarray(wet, np.float32))
        e.run("strokes", line_groups(n), self._uniform(n, (SURFACE, 0)), self.texel,
              self.face, self.drops, self.prev, self.erf, self.wet)
        wet[...] = e.read(self.wet, np.float32, wet.shape)
        self.last = self.now

    # ------------------------------------------------------------------ checkpoint
    def stroke_state(self) -> dict:
        """What the strokes remember, as the Warp splatter keeps it: {"on", "id", "uv",
        "face"} a slot of the capacity (face: the body's own index)."""
        cap = self.capacity
        out = {"on": np.zeros(cap, np.int32), "id": np.full(cap, -1, np.int32),
               "uv": np.zeros((cap, 2), np.float32), "face": np.zeros(cap, np.int32)}
        L = self.last
        n = len(L)
        iv = L.view(np.int32)
        f = iv[:, 1] - self.face_offset
        on = (iv[:, 0] == SURFACE) & (f >= 0) & (f < self.n_faces)
        out["on"][:n] = on
        out["id"][:n] = iv[:, 2]
        out["uv"][:n] = L[:, 3:5]
        out["face"][:n] = np.where(on, f, 0)
        return out

    def set_stroke_state(self, st: dict):
        """Restore :meth:`stroke_state`."""
        on = np.asarray(st["on"]).astype(bool)
        L = np.zeros((len(on), DROP_WORDS), np.float32)
        iv = L.view(np.int32)
        iv[:, 0] = np.where(on, SURFACE, FREE)
        iv[:, 1] = np.asarray(st["face"]) + self.face_offset
        iv[:, 2] = st["id"]
        L[:, 3:5] = st["uv"]
        self.last = L
