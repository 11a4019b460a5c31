"""One read of the pool a frame: :class:`PoolSnapshot` serves the finite check, the air
droplets, the counts, the mass budget and the state checkpoint from the same host copy.

Reading a Warp array back costs a copy (and on CUDA a synchronisation); a frame used to read
the pool about 50 times (each query read the fields it needed). A snapshot reads every array
once, when it is made, and everything after that is numpy.
"""

from __future__ import annotations

import numpy as np

from ..backend import warp
from .pool import (AIR, BOOKKEEPING, EV_ATTACHED, EV_DETACHED, EV_LOST, EV_MERGED, FIELDS, FREE,
                   ST_ABSORBED, ST_ATTACHED, ST_FILM, ST_LOST, SURFACE, TRAIL, Pool)
from .shape import free_radius

wp = warp()

__all__ = ["PoolSnapshot", "SnapshotPool"]

#: the fields checked for NaN and infinity, in the order a problem is reported
FINITE_FIELDS = ("mass", "position", "velocity", "uv", "accel")


class PoolSnapshot:
    """Host copies of every array of a :class:`~dropsim.physics.pool.DropletPool`, read once.

    ``arrays`` is keyed as a state file keys them (``pool.phase``, ..., ``pool.attract``,
    ``stats``, ``events``); :meth:`field` gives one pool field by its name."""

    def __init__(self, pool):
        self.capacity = pool.capacity
        self.min_top = pool.min_top
        self.arrays = pool.state()
        ph = self.arrays["pool.phase"]
        self.surface = ph == SURFACE
        self.air = ph == AIR
        self.live = ph != FREE
        self.trail = self.surface & ((self.arrays["pool.flags"] & TRAIL) != 0)

    def field(self, name: str) -> np.ndarray:
        return self.arrays[f"pool.{name}"]

    def high_water(self) -> int:
        """The pool's ``high_water()`` when the snapshot was taken."""
        top = int(self.arrays["pool.free_top"][0])
        return max(self.capacity - min(self.min_top, top), 1)

    def as_pool(self) -> "SnapshotPool":
        """The snapshot as a pool that kernels read (host arrays, no copy): what the maps
        are painted from while the scene steps on."""
        return SnapshotPool(self)

    # ------------------------------------------------------------------ queries
    def counts(self) -> dict:
        """Droplets by phase now, and the event counters since the start."""
        ev = self.arrays["events"]
        return {"surface": int(self.surface.sum()), "trails": int(self.trail.sum()),
                "air": int(self.air.sum()), "free": int((~self.live).sum()),
                "detached_total": int(ev[EV_DETACHED]), "merged_total": int(ev[EV_MERGED]),
                "attached_total": int(ev[EV_ATTACHED]), "lost_total": int(ev[EV_LOST]),
                "trails_dropped_pool_full": int(self.field("overflow")[0])}

    def mass_budget(self, added: float) -> dict:
        """Where every kilogram is (float64 sums); ``total`` equals ``added`` to round-off."""
        m, st = self.field("mass"), self.arrays["stats"]
        out = {"surface": float(m[self.surface & ~self.trail].sum()),
               "trails": float(m[self.trail].sum()), "air": float(m[self.air].sum()),
               "lost": float(st[ST_LOST]), "evaporated": float(self.field("evaporated").sum()),
               "film": float(st[ST_FILM])}
        out["total"] = (out["surface"] + out["trails"] + out["air"] + out["lost"] +
                        out["evaporated"] + out["film"])
        out["added"] = added
        out["absorbed_momentum"] = float(st[ST_ABSORBED])
        out["attached_mass"] = float(st[ST_ATTACHED])
        return out

    def first_non_finite(self):
        """None, or (slot, id, phase, field) of the first live droplet with a NaN or infinite
        value among ``FINITE_FIELDS``."""
        bad = {}
        for name in FINITE_FIELDS:
            a = self.field(name)
            b = np.flatnonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1) & self.live)
            if len(b):
                bad[name] = int(b[0])
        if not bad:
            return None
        name = min(bad, key=bad.get)
        s = bad[name]
        return s, int(self.field("id")[s]), ("surface" if self.surface[s] else "air"), name

    def air_droplets(self, density: float):
        """(points (n, 3) world m, radii (n,) m of the free sphere, ids (n,)) of the air
        droplets in slot order, float32 / int32: what a frame's ``air.NNNN.npz`` holds."""
        a = self.air
        p = self.field("position")[a].astype(np.float32)
        r = free_radius(self.field("mass")[a], density).astype(np.float32)
        return p, r, self.field("id")[a].astype(np.int32)

    def live_fields(self) -> dict:
        """Every pool field of the live droplets (``slot`` added; ``evaporated`` whole)."""
        keep = self.live
        out = {k: (self.field(k).copy() if k == "evaporated" else self.field(k)[keep])
               for k in FIELDS}
        out["slot"] = np.flatnonzero(keep)
        return out

    def state(self) -> dict:
        """The pool's part of a checkpoint (:meth:`DropletPool.restore` reads it back)."""
        return dict(self.arrays)



class SnapshotPool:
    """A :class:`PoolSnapshot` seen as a CPU droplet pool, read-only by contract: ``struct``
    (the kernels' :class:`~dropsim.physics.pool.Pool` argument, its arrays the snapshot's own
    host arrays), ``high_water()``, ``capacity`` and ``device``. A painter reads a frame from
    it in one thread while the scene steps the next frame in another."""

    def __init__(self, snap: PoolSnapshot):
        self.capacity = snap.capacity
        self.device = wp.get_device("cpu")
        self._hw = snap.high_water()
        self.struct = Pool()
        for name, dtype in {**FIELDS, **{k: wp.int32 for k in BOOKKEEPING}}.items():
            setattr(self.struct, name, wp.array(snap.field(name), dtype=dtype,
                                                device=self.device, copy=False))

    def high_water(self) -> int:
        return self._hw
