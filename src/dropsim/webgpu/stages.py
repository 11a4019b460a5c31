"""The stages of a step on the WebGPU engine (``Scene(device="wgpu")``): the air step, the
surface step and coalescence run as WGSL programs (:mod:`.air`, :mod:`.surface`,
:mod:`.coalesce`) on the adapter wgpu picks; the pool stays in host memory (the CPU pool of
the Warp engine, its layout and its float64 masses) and each stage uploads the slots it
works on, runs, and reads them back. What a stage does to the pool's bookkeeping (a landing
attached, a slot freed onto the free stack in slot order, the event counters, the mass
budget's float64 sums) is done here on the host, as the Warp engine's kernels do it on the
CPU, so the run folder, checkpoints, the mass budget and ``--resume`` are the Warp engine's.
Emission, body frames and laying trails stay the Warp engine's (on the CPU). A deforming
body's rows of the GPU's tables and its corners' motion are made again each step by the WGSL
update (webgpu/deform.py, as the page does), from the deform stage's points and motion; the
deform stage's kernels still write the host model's rows, which the host's bookkeeping (a
landing's normal, the trees' points) reads. The air step and the wipers of a deforming body are
air.wgsl's and wipe.wgsl's too: its tree refit to the deform stage's points, its path cast
less the surface's own motion near the drop; the blades walk the surface as it is this step
and a shed drop leaves with the surface's own velocity.

The masses the programs see are float32; the pool's float64 masses change on the host only:
by evaporation (the program's float32 loss), merging (the float64 sum) and the conversions.
"""

from __future__ import annotations

import numpy as np

from ..physics.pool import (AIR, EV_ATTACHED, EV_DETACHED, EV_LOST, EV_MERGED, FREE,
                            ST_ABSORBED, ST_ATTACHED, ST_FILM, ST_LOST, SURFACE)
from ..stages import AirStep, CoalesceStep, SurfaceStep, TrailStep
from ..wipers import WipeStage
from .air import LANDED, LOST, AirStep as GpuAir
from .coalesce import Coalesce
from .engine import line_groups
from .surface import DETACHED, EVAPORATED, FILM, SurfaceStep as GpuSurface
from .trails import GpuTrails, lay

__all__ = ["WgpuAirStep", "WgpuSurfaceStep", "WgpuTrailStep", "WgpuCoalesceStep",
           "WgpuWipeStage", "free_slots"]

_FIELDS = ("phase", "face", "flags", "sleep_serial", "uv", "velocity", "accel", "position",
           "mass", "age", "trail_acc", "attract", "id")


def free_slots(pool, slots):
    """Empty ``slots`` (their mass counted elsewhere) and push them on the free stack in the
    order given (the Warp engine's CPU kernels free in slot order)."""
    slots = np.asarray(slots, np.int64)
    if len(slots) == 0:
        return
    pool.mass.numpy()[slots] = 0.0
    pool.phase.numpy()[slots] = FREE
    pool.id.numpy()[slots] = -1
    top = pool.free_top.numpy()
    t = int(top[0])
    pool.free_stack.numpy()[t:t + len(slots)] = slots
    top[0] = t + len(slots)


def _fields(pool, n):
    out = {k: getattr(pool, k).numpy()[:n] for k in _FIELDS}
    out["mass"] = out["mass"].astype(np.float32)
    return out


class _Cache:
    """A program object per model geometry (made again when a body is added)."""

    def __init__(self, make):
        self.make, self.key, self.obj = make, None, None

    def get(self, model, capacity):
        key = (model.geometry_version, capacity)
        if self.key != key:
            self.obj, self.key = self.make(model, capacity), key
        return self.obj


class WgpuAirStep(AirStep):
    """The air stage on the WebGPU engine (see the module docstring)."""

    def __init__(self):
        super().__init__()
        self._gpu = _Cache(lambda m, cap: GpuAir([(b.atlas.vertices, b.atlas.faces)
                                                  for b in m.bodies],
                                                 [b.face_offset for b in m.bodies], cap))

    def step(self, model, state, control, dt):
        ap = self.params(model, state, control, dt)
        pool = state.pool
        n = pool.high_water()
        ph = pool.phase.numpy()[:n]
        if not (ph == AIR).any():
            return
        ab = model.air_bodies
        frames = (ab.rot.numpy(), ab.trans.numpy(), ab.lin_vel.numpy(), ab.ang_vel.numpy())
        x, v, a = pool.position.numpy(), pool.velocity.numpy(), pool.accel.numpy()
        mass, age = pool.mass.numpy(), pool.age.numpy()
        gpu = self._gpu.get(model, pool.capacity)
        motion = self._deforming(model, control, gpu)
        r = gpu.step(ap, frames, x[:n], v[:n], mass[:n].astype(np.float32), ph, a[:n],
                     age[:n], motion)
        air = np.flatnonzero(ph == AIR)
        age[air] = r["age"][air]
        st = r["status"]
        fly = air[st[air] == 0]
        x[fly], v[fly], a[fly] = r["x"][fly], r["v"][fly], r["accel"][fly]
        land = air[st[air] == LANDED]
        if len(land):
            self._attach(model, pool, land, r, frames)
        lost = air[st[air] == LOST]
        if len(lost):
            stats, ev = pool.stats.numpy(), pool.events.numpy()
            stats[ST_LOST] += float(mass[lost].sum())
            v[lost] = 0.0
            free_slots(pool, lost)
            ev[EV_LOST] += len(lost)

    def _deforming(self, model, control, gpu):
        """A deforming body's tree refit to its surface this step (the deform stage's
        points) and the corners' motion for the cast (air.wgsl reads it: the path less the
        surface's own motion near the drop); a body rigid again back at rest. The motion
        table's GPU buffer, or None where no body deforms."""
        was = getattr(gpu, "deforming", set())
        now = {b.index for b, mo in zip(model.bodies, control.motions) if mo.deform is not None}
        speed = model.air_bodies.deform_speed.numpy() if now else None
        for b in model.bodies:
            if b.index in now:
                gpu.deform(b.index, b.wp_mesh.points.numpy(), float(speed[b.index]))
            elif b.index in was:
                gpu.deform(b.index, b.atlas.vertices, 0.0)
        gpu.deforming = now
        if not now:
            return None
        from .surface import motion_table

        return gpu.engine.buffer(motion_table(model.surface))

    @staticmethod
    def _attach(model, pool, land, r, frames):
        """convert.attach for the landed slots: a surface droplet at the hit with the
        tangential part of its velocity relative to the surface point."""
        rot, trans, lin_vel, omega = frames
        cuv, cn = (t.numpy() for t in model.corner_tables()[:2])
        gf = r["face"][land].astype(np.int64)
        b = r["body"][land].astype(np.int64)
        l = r["bary"][land].astype(np.float32)
        c = 3 * gf[:, None] + np.arange(3)
        p = np.einsum("nk,nkj->nj", l, cuv[c])
        nrm = np.einsum("nk,nkj->nj", l, cn[c])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        xh, vh = r["x"][land], r["v"][land]
        R = rot[b]
        rel = vh - lin_vel[b] - np.cross(omega[b], xh - trans[b])
        vo = np.einsum("nji,nj->ni", R, rel)
        vn = np.sum(vo * nrm, axis=1)
        m = pool.mass.numpy()[land]
        pool.phase.numpy()[land] = SURFACE
        pool.body.numpy()[land] = b
        pool.face.numpy()[land] = gf
        pool.uv.numpy()[land] = p
        pool.position.numpy()[land] = np.einsum("nji,nj->ni", R, xh - trans[b])
        pool.velocity.numpy()[land] = vo - vn[:, None] * nrm
        pool.accel.numpy()[land] = 0.0
        pool.flags.numpy()[land] = 0
        pool.trail_acc.numpy()[land] = 0.0
        pool.age.numpy()[land] = 0.0
        stats, ev = pool.stats.numpy(), pool.events.numpy()
        m32 = m.astype(np.float32)
        stats[ST_ABSORBED] += float(np.sum((m32 * np.abs(vn)).astype(np.float64)))
        stats[ST_ATTACHED] += float(m.sum())
        ev[EV_ATTACHED] += len(land)


class WgpuSurfaceStep(SurfaceStep):
    """The surface stage on the WebGPU engine (see the module docstring)."""

    def __init__(self, params, trails):
        super().__init__(params, trails)
        self.gpu = _Cache(lambda m, cap: GpuSurface(m.surface, cap))

    def step(self, model, state, control, dt):
        pool = state.pool
        n = pool.high_water()
        req = self.trails.requests
        req.count.numpy()[:n] = 0
        ph0 = pool.phase.numpy()[:n].copy()
        surf = np.flatnonzero(ph0 == SURFACE)
        if len(surf) == 0:
            return
        sp = self.params.get(model, control, dt)
        gpu = self.gpu.get(model, pool.capacity)
        deforming = [mo.deform is not None for mo in control.motions]
        if any(deforming) or gpu.deforming is not None:
            self._deform(model, state, control, dt, gpu, deforming)
        r = gpu.step(sp, model.body_structs, _fields(pool, n))
        ev = r["event"]
        keep = surf[ev[surf] == 0]
        det = surf[ev[surf] == DETACHED]
        gone = surf[ev[surf] == EVAPORATED]
        film = surf[ev[surf] == FILM]
        moved = np.concatenate([keep, det])
        for k in ("face", "uv", "velocity", "accel", "position", "flags", "sleep_serial",
                  "trail_acc"):
            getattr(pool, k).numpy()[moved] = r[k][moved]
        pool.age.numpy()[surf] = r["age"][surf]
        pool.phase.numpy()[det] = AIR
        mass, evap = pool.mass.numpy(), pool.evaporated.numpy()
        dm = r["evaporated"][moved].astype(np.float64)
        mass[moved] -= dm
        evap[moved] += dm
        stats, events = pool.stats.numpy(), pool.events.numpy()
        events[EV_DETACHED] += len(det)
        # freed in slot order, as the Warp kernel frees them
        freed = np.sort(np.concatenate([gone, film]))
        evap[gone] += mass[gone]
        stats[ST_FILM] += float(mass[film].sum())
        free_slots(pool, freed)
        asked = keep[r["trail_count"][keep] > 0]
        req.count.numpy()[asked] = r["trail_count"][asked]
        req.face.numpy()[asked] = r["trail_face"][asked]
        req.uv.numpy()[asked] = r["trail_uv"][asked]
        req.back.numpy()[asked] = r["trail_back"][asked]


    def _deform(self, model, state, control, dt, gpu, deforming):
        """A deforming body's rows of the GPU's tables made again by the WGSL update
        (webgpu/deform.py) from its points and their motion this step (the deform stage's,
        which wrote the host model's rows with the Warp kernels); trails, coalescence and the
        wipers read the same buffers after. A body no longer deforming: the host's rows
        uploaded once."""
        from .deform import GpuSurfaceUpdate

        was = gpu.deforming
        if was is not None and (np.asarray(deforming, bool) < (was > 0)).any():
            gpu.refresh(model.surface, deforming)
        ups = getattr(gpu, "updates", None)
        if ups is None:
            ups = gpu.updates = {}
        ho = 0
        for b, mo in zip(model.bodies, control.motions):
            if mo.deform is not None:
                up = ups.get(b.index)
                if up is None:
                    up = ups[b.index] = GpuSurfaceUpdate(
                        b.atlas, float(b.atlas.settings.get("crease_angle", 60.0)), gpu.engine)
                X, vel, acc = mo.deform.motion(state.time, dt)
                up.run(gpu.corners, gpu.faces, gpu.hes, gpu.motion, b.face_offset, ho, X, vel,
                       acc)
            ho += len(b.atlas.he_face)
        gpu.deforming = np.asarray(deforming, np.float32)


class WgpuCoalesceStep(CoalesceStep):
    """Coalescence on the WebGPU engine (see the module docstring)."""

    def __init__(self, params, coalescer, surface: WgpuSurfaceStep):
        super().__init__(params, coalescer)
        self.surface = surface

    def step(self, model, state, control, dt):
        p = model.params
        if not (p.coalescence and state.steps % p.coalesce_every == 0):
            return
        pool = state.pool
        n = pool.high_water()
        ph = pool.phase.numpy()[:n]
        if not (ph == SURFACE).any():
            pool.attract.numpy()[:n] = 0.0
            return
        gpu = self.surface.gpu.get(model, pool.capacity)
        if getattr(self, "_co_key", None) is not gpu:
            self._co, self._co_key = Coalesce(gpu), gpu
        gpu.write_slots(_fields(pool, n))
        r = self._co.run(self.params.get(model, control, dt), model.body_structs, p)
        pool.attract.numpy()[:n] = r["attract"]
        surf = np.flatnonzero(ph == SURFACE)
        pool.flags.numpy()[surf] = r["flags"][surf]
        gone = np.flatnonzero(r["merged"][:n] == 1)
        if len(gone) == 0:
            return
        keepers = r["partner"][gone].astype(np.int64)
        order = np.argsort(keepers, kind="stable")       # (freed as the keepers' order)
        gone, keepers = gone[order], keepers[order]
        mass = pool.mass.numpy()
        mass[keepers] = mass[keepers] + mass[gone]
        for k in ("face", "uv", "position", "velocity"):
            getattr(pool, k).numpy()[keepers] = r[k][keepers]
        pool.flags.numpy()[gone] = 0
        pool.velocity.numpy()[gone] = 0.0
        free_slots(pool, gone)
        pool.events.numpy()[EV_MERGED] += len(gone)


class WgpuTrailStep(TrailStep):
    """Laying trails on the WebGPU engine: the places walked in WGSL, the slots taken on the
    host in the Warp kernel's order (see the module docstring)."""

    def __init__(self, params, trails, surface: WgpuSurfaceStep):
        super().__init__(params, trails)
        self.surface = surface
        self._gpu = _Cache(lambda m, cap: GpuTrails(surface.gpu.get(m, cap)))

    def step(self, model, state, control, dt):
        sp = self.params.get(model, control, dt)
        if sp.trail_count <= 0:
            return
        pool = state.pool
        n = pool.high_water()
        req = self.trails.requests
        cnt = req.count.numpy()[:n]
        asked = np.flatnonzero(cnt > 0)               # (slot order: the Warp kernel's)
        if len(asked) == 0:
            return
        places = self._gpu.get(model, pool.capacity).places(
            sp, model.body_structs, asked, cnt[asked], req.face.numpy()[asked],
            req.uv.numpy()[asked], req.back.numpy()[asked],
            pool.mass.numpy()[asked].astype(np.float32))
        lay(pool, asked, cnt[asked], places, sp.trail_fraction)


class WgpuWipeStage(WipeStage):
    """The wipe stage on the WebGPU engine (``wgsl/wipe.wgsl``, on the surface step's tables
    and slots, a deforming body's as the surface stage uploaded them this step, with its
    corners' motion: a shed drop leaves with the surface's own velocity)."""

    def __init__(self, params, wipers: list, surface: "WgpuSurfaceStep"):
        super().__init__(params, wipers)
        self.surface = surface

    def step(self, model, state, control, dt):
        mo = self.motion(state.time, dt)
        if mo is None:
            return
        pool = state.pool
        n = pool.high_water()
        ph = pool.phase.numpy()[:n]
        if not (ph == SURFACE).any():
            return
        # (a deforming body's tables and corners' motion: the surface stage's upload this
        # step, which wipe.wgsl walks and sheds from)
        gpu = self.surface.gpu.get(model, pool.capacity)
        e = gpu.engine
        sp = self.params.get(model, control, dt)
        table = np.zeros((len(self.wipers), 32), np.float32)
        ti = table.view(np.int32)
        for k, bw in enumerate(self.wipers):
            st = bw.struct
            ti[k, 0] = bw.body
            table[k, 1:4], table[k, 4:7] = st.pivot, st.axis
            table[k, 7:10], table[k, 10:13] = st.e1, st.e2
            table[k, 13:16] = st.r_in, st.r_out, st.film
            table[k, 16:18] = mo[k]["phi0"], mo[k]["phi1"]
            table[k, 18:21], table[k, 21:24], table[k, 24:27] = (mo[k]["n0"], mo[k]["n1"],
                                                                 mo[k]["d0"])
            table[k, 27] = mo[k]["dt"]
        gpu.write_slots(_fields(pool, n))
        if getattr(self, "_outs", None) is None or self._outs[0] != pool.capacity:
            self._outs = (pool.capacity, e.buffer(size=pool.capacity * 16))
        outs = self._outs[1]
        u = e.uniform(int(n), len(self.wipers), int(sp.seam_mode), int(sp.max_walk),
                      float(sp.rho), float(sp.min_mass), int(sp.radius_law), float(sp.paper_k))
        e.run("wipe", line_groups(n), u, gpu.corners, gpu.faces, gpu.hes,
              e.buffer(gpu.bodies(model.body_structs)), gpu.slots, outs, e.buffer(table),
              gpu.motion)
        r = gpu.read_slots(n)
        o = e.read(outs, np.float32, (pool.capacity, 4))[:n]
        ev = o[:, 0].astype(np.int32)
        moved = np.flatnonzero((ev == 1) | (ev == 3))
        if len(moved) == 0 and not (ev == 2).any():
            return
        for k in ("face", "uv", "velocity", "accel", "position", "flags"):
            getattr(pool, k).numpy()[moved] = r[k][moved]
        mass, stats = pool.mass.numpy(), pool.stats.numpy()
        dm = o[moved, 1].astype(np.float64)
        mass[moved] -= dm
        stats[ST_FILM] += float(dm.sum())
        shed = np.flatnonzero(ev == 3)
        if len(shed):
            pool.phase.numpy()[shed] = AIR
            pool.events.numpy()[EV_DETACHED] += len(shed)
        gone = np.flatnonzero(ev == 2)
        if len(gone):
            stats[ST_FILM] += float(mass[gone].sum())
            pool.velocity.numpy()[gone] = 0.0
            free_slots(pool, gone)
