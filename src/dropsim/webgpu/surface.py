"""The surface step on the WebGPU engine (``wgsl/surface.wgsl``): every surface droplet's
step of forces, pinning, implicit friction, substeps, the walk across edges and seams,
evaporation, the film, sleeping and trail requests, for a pool given as arrays. The model's
tables (the Warp engine's ``SurfaceModel``) go up once; the bodies' state and the step's
parameters each step. It returns each slot's new state and what happened to it; what the
pool does with a detached, evaporated or film droplet and with a trail request is the pool's
(its free stack and counters).
"""

from __future__ import annotations

import numpy as np

from .engine import engine as default_engine, line_groups

__all__ = ["SurfaceStep", "tables", "NONE", "DETACHED", "EVAPORATED", "FILM"]

NONE, DETACHED, EVAPORATED, FILM = 0, 1, 2, 3

#: StepParams fields in the order of surface.wgsl's uniform (ints as i32)
_STEP = ("dt", "rho", "gamma", "eta", "rho_air", "cd", "radius_law", "paper_k", "seam_mode",
         "rest_speed", "trail_speed", "trail_count", "trail_min_mass", "trail_spacing",
         "evaporation", "min_mass", "max_walk", "film_mass", "film_age", "sleep",
         "substep_length", "substep_floor", "substep_curvature", "max_substeps")
_INTS = {"radius_law", "seam_mode", "trail_count", "max_walk", "sleep", "max_substeps"}


def _np(a):
    return np.asarray(a.numpy())


def tables(sm) -> dict:
    """The model's tables as surface.wgsl reads them (float32 words, ints as their bits):
    "corners" (3F, 8), "faces" (F, 36) and "hes" (max(H, 1), 20) of the Warp engine's
    ``SurfaceModel`` ``sm`` (the layouts are in the program's header). The browser package
    reads the same tables from ``dropsim export-web``'s file."""
    pos, uv, nrm = _np(sm.corner_pos), _np(sm.corner_uv), _np(sm.corner_nrm)
    corners = np.zeros((len(pos), 8), np.float32)
    corners[:, 0:3], corners[:, 3:5], corners[:, 5:8] = pos, uv, nrm
    F = len(_np(sm.face_normal))
    faces = np.zeros((F, 36), np.float32)
    faces[:, 0:3], faces[:, 3:6], faces[:, 6:9] = (_np(sm.face_normal), _np(sm.face_T),
                                                   _np(sm.face_B))
    faces[:, 9:13] = _np(sm.face_shape).reshape(F, 4)
    faces[:, 13:19] = _np(sm.face_J).reshape(F, 6)
    faces[:, 19:25] = _np(sm.face_pinv).reshape(F, 6)
    fi = faces.view(np.int32)
    fi[:, 25] = _np(sm.face_body)
    for c in range(3):
        fi[:, 26 + 3 * c] = _np(sm.nbr).reshape(F, 3)[:, c]
        fi[:, 27 + 3 * c] = _np(sm.nbr_corner).reshape(F, 3)[:, c]
        fi[:, 28 + 3 * c] = _np(sm.border).reshape(F, 3)[:, c]
    H = len(_np(sm.he_face))
    hes = np.zeros((max(H, 1), 20), np.float32)
    hi = hes.view(np.int32)
    if H:
        hi[:H, 0], hi[:H, 1], hi[:H, 2] = _np(sm.he_face), _np(sm.he_corner), _np(sm.he_twin)
        hes[:H, 3:7] = _np(sm.he_uv).reshape(H, 4)
        hes[:H, 7:11] = _np(sm.he_twin_uv).reshape(H, 4)
        hes[:H, 11:20] = _np(sm.he_rot).reshape(H, 9)
    return {"corners": corners, "faces": faces, "hes": hes}


def motion_table(sm) -> np.ndarray:
    """(3F, 8) float32: each corner's surface velocity (3), 0, acceleration (3), 0 (a
    deforming body's; zero on a rigid one), as surface.wgsl's ``motion`` reads them."""
    vel, acc = _np(sm.corner_vel), _np(sm.corner_acc)
    out = np.zeros((max(len(vel), 1), 8), np.float32)
    out[:len(vel), 0:3], out[:len(vel), 4:7] = vel, acc
    return out


def heat_table(bs) -> np.ndarray:
    """The heated zones and flow textures of the Warp engine's ``BodyState`` as surface.wgsl's
    ``heat`` reads them: per body (1 + where its heat texture starts, texels a side, rate,
    1 + where its flow texture starts, texels a side), then the textures; zeros where no body
    has either."""
    off, res, rate = _np(bs.heat_off), _np(bs.heat_res), _np(bs.heat_rate)
    foff, fres = _np(bs.flow_off), _np(bs.flow_res)
    B = len(off)
    head = np.zeros((B, 5), np.float32)
    if (off < 0).all() and (foff < 0).all():
        return head.reshape(-1) if B else np.zeros(4, np.float32)
    heat = _np(bs.heat_tex).astype(np.float32) if (off >= 0).any() else np.zeros(0, np.float32)
    hi = head.view(np.int32)
    hi[:, 0] = np.where(off >= 0, off + 5 * B + 1, 0)
    hi[:, 1] = res
    head[:, 2] = rate
    hi[:, 3] = np.where(foff >= 0, 3 * foff + 5 * B + len(heat) + 1, 0)
    hi[:, 4] = fres
    flow = (_np(bs.flow_tex).astype(np.float32).reshape(-1) if (foff >= 0).any()
            else np.zeros(0, np.float32))
    return np.concatenate([head.reshape(-1), heat, flow])


class SurfaceStep:
    """The surface step of a scene model's ``SurfaceModel`` ``sm`` for pools of up to
    ``capacity`` slots."""

    def __init__(self, sm, capacity: int, eng=None):
        e = self.engine = eng or default_engine()
        self.capacity = int(capacity)
        t = tables(sm)
        self.corners, self.faces, self.hes = (e.buffer(t["corners"]), e.buffer(t["faces"]),
                                              e.buffer(t["hes"]))
        self.motion = e.buffer(motion_table(sm))
        self.heat, self._heat_of = e.buffer(np.zeros(4, np.float32)), None
        #: per body: 1.0 where it deforms (surface.wgsl then reads its corners' motion)
        self.deforming = None
        self.slots = e.buffer(size=self.capacity * 24 * 4)
        self.n = 0
        self.outs = e.buffer(size=self.capacity * 8 * 4)

    def refresh(self, sm, deforming):
        """Upload the model's tables again (a deforming body changed them this step) and its
        corners' motion; ``deforming``: per body, whether it deforms."""
        t = tables(sm)
        for k in ("corners", "faces", "hes"):
            self.engine.write(getattr(self, k), t[k])
        self.engine.write(self.motion, motion_table(sm))
        self.deforming = np.asarray(deforming, np.float32)

    def bodies(self, bs) -> np.ndarray:
        """(B, 40) float32 of the Warp engine's ``BodyState``."""
        g = _np(bs.gravity)
        B = len(g)
        out = np.zeros((B, 40), np.float32)
        out[:, 0:3], out[:, 3:6], out[:, 6:9], out[:, 9:12] = (g, _np(bs.wind), _np(bs.omega),
                                                               _np(bs.alpha))
        out.view(np.int32)[:, 12] = _np(bs.serial)
        for k, name in enumerate(("mu_k", "mu_s", "cap_factor", "sin_theta", "cos_theta",
                                  "theta", "delta_cos", "beta", "adhesion")):
            out[:, 13 + k] = _np(getattr(bs, name))
        out[:, 22:31] = _np(bs.rot).reshape(B, 9)
        out[:, 31:34], out[:, 34:37] = _np(bs.trans), _np(bs.lin_vel)
        if self.deforming is not None:
            out[:, 37] = self.deforming
        return out

    def write_slots(self, st: dict) -> int:
        """Upload slots given as the pool's field arrays (phase, face, flags, sleep_serial, uv,
        velocity, accel, position, mass, age, trail_acc, attract, id); returns their count."""
        n = len(st["phase"])
        if n > self.capacity:
            raise ValueError(f"{n} slots: the surface step was made for {self.capacity}")
        s = np.zeros((max(n, 1), 24), np.float32)
        si = s.view(np.int32)
        si[:n, 0], si[:n, 1], si[:n, 2], si[:n, 3] = (st["phase"], st["face"], st["flags"],
                                                      st["sleep_serial"])
        s[:n, 4:6], s[:n, 6:9], s[:n, 9:12] = st["uv"], st["velocity"], st["accel"]
        s[:n, 12:15], s[:n, 15], s[:n, 16] = st["position"], st["mass"], st["age"]
        s[:n, 17], s[:n, 18:21] = st["trail_acc"], st["attract"]
        si[:n, 22] = st["id"]
        self.engine.write(self.slots, s)
        self.n = n
        return n

    def read_slots(self, n: int | None = None) -> dict:
        """The slots on the GPU as the pool's field arrays (and "evaporated", this step's)."""
        n = self.n if n is None else n
        r = self.engine.read(self.slots, np.float32, (self.capacity, 24))[:n]
        ri = r.view(np.int32)
        return {"phase": ri[:, 0], "face": ri[:, 1], "flags": ri[:, 2], "sleep_serial": ri[:, 3],
                "uv": r[:, 4:6], "velocity": r[:, 6:9], "accel": r[:, 9:12],
                "position": r[:, 12:15], "mass": r[:, 15], "age": r[:, 16],
                "trail_acc": r[:, 17], "attract": r[:, 18:21], "evaporated": r[:, 21],
                "id": ri[:, 22]}

    def step(self, sp, bs, st: dict | None = None) -> dict:
        """One step of ``sp`` (StepParams) with bodies ``bs`` (BodyState) for the slots ``st``
        (uploaded first; None: those on the GPU). Returns the slots after the step
        (:meth:`read_slots`) and "event", "trail_count", "trail_face", "trail_uv",
        "trail_back"."""
        e = self.engine
        n = self.write_slots(st) if st is not None else self.n
        vals = [int(getattr(sp, k)) if k in _INTS else float(getattr(sp, k)) for k in _STEP]
        u = e.uniform(*vals, int(n), float(sp.boundary_layer), float(sp.lift_ratio), 0)
        if self._heat_of is not bs:            # (the bodies' structs are made again when a
            self.heat, self._heat_of = e.buffer(heat_table(bs)), bs   # heat or material changes)
        e.run("surface", line_groups(n), u, self.corners, self.faces,
              self.hes, e.buffer(self.bodies(bs)), self.slots, self.outs, self.motion,
              self.heat)
        out = self.read_slots(n)
        o = e.read(self.outs, np.float32, (self.capacity, 8))[:n]
        oi = o.view(np.int32)
        out.update({"event": o[:, 0].astype(np.int32), "trail_count": o[:, 1].astype(np.int32),
                    "trail_face": oi[:, 2], "trail_uv": o[:, 3:5], "trail_back": o[:, 5:8]})
        return out
