"""Coalescence on the WebGPU engine (``wgsl/coalesce_*.wgsl``): every surface droplet's
point, radius and group; the neighbour grid (:mod:`.grid`, rebuilt every search with cells
twice the largest contact radius); attraction with its cap, and merge partners; mutual
partners merged. It works on the slots of a :class:`~dropsim.webgpu.surface.SurfaceStep`
(the same buffer, the same model tables).
"""

from __future__ import annotations

import numpy as np

from ..params import SurfaceParams, choice_code
from .engine import line_groups
from .grid import Grid

__all__ = ["Coalesce", "fast_cell"]

_PAPER = choice_code(SurfaceParams, "radius_law", "paper")


def fast_cell(ext) -> np.float32:
    """The fast grid's cell edge (float32, as coalesce_setup.wgsl computes it in the page):
    a little wider than ``ext``, the widest box of a surface droplet's path
    (coalesce_fast.wgsl), so that no box spans more than two cells an axis."""
    return np.float32(1.02) * np.float32(ext) + np.float32(1e-9)


class Coalesce:
    """Coalescence over ``surface``'s slots (a SurfaceStep), a grid of at most ``dim``^3
    cells."""

    def __init__(self, surface, dim: int = 64):
        if dim < 4:
            raise ValueError(f"dim={dim}: at least 4 cells a side (a query spans 3)")
        self.s = surface
        e = self.engine = surface.engine
        cap = surface.capacity
        self.dim, self.capacity, self._grids = int(dim), cap, {}
        self.points = e.buffer(size=cap * 16)
        self.groups = e.buffer(size=cap * 4)
        self.partner = e.buffer(size=2 * cap * 4)     # [partners, bits of their distances]
        self.merged = e.buffer(size=cap * 4)
        self.a_max = e.buffer(size=4)
        self.fast = e.buffer(size=(cap + 1) * 4)       # [count, slots...]
        # the fast droplets' box centres in a grid of their own (coalesce_fast.wgsl)
        self.fast_points = e.buffer(size=cap * 16)
        self.fast_groups = e.buffer(size=cap * 4)
        self.ext = e.buffer(size=4)
        self.claim_met = e.buffer(size=cap * 4)
        self.claim_slot = e.buffer(size=cap * 4)
        self.claimed = e.buffer(size=cap * 4)

    def _grid(self, dim: int) -> Grid:
        if dim not in self._grids:
            self._grids[dim] = Grid(dim, self.capacity, self.engine)
        return self._grids[dim]

    def run(self, sp, bs, params) -> dict:
        """One search and merge over the slots uploaded to ``surface`` (its ``n``), with the
        step's ``sp``, the bodies' ``bs`` and the SurfaceParams ``params`` (attraction,
        merge_distance, coalesce_every, swept_merge). Returns the slots after
        (``read_slots``) with "partner" (each droplet's, claims counted) and "merged" (1: the
        slot was merged away)."""
        e, s = self.engine, self.s
        n = s.n
        bodies = e.buffer(s.bodies(bs))
        groups = line_groups(n)
        e.clear(self.a_max)
        e.clear(self.merged)
        e.run("coalesce_points", groups, e.uniform(int(n), int(sp.radius_law), float(sp.paper_k),
                                                   float(sp.rho)),
              s.slots, s.faces, bodies, self.points, self.groups, self.a_max)
        amax = float(e.read(self.a_max, np.float32, (1,))[0])
        if amax <= 0.0:                        # no surface droplet
            out = s.read_slots(n)
            out["attract"][:] = 0.0
            out.update(partner=np.full(n, -1, np.int32), merged=np.zeros(n, np.int32))
            return out
        cell = 2.0 * max(amax, 1e-7)
        # the grids' sizes from the slots searched (cells about as many as drops, 8 to dim a
        # side: on a small pool a 64^3 grid's clearing and scan cost more than the search;
        # the page sizes them the same way)
        D = min(8, self.dim)
        while D < self.dim and D ** 3 < n:
            D *= 2
        self.grid, self.fast_grid = self._grid(D), self._grid(max(4, D // 2))
        self.grid.build(self.points, self.groups, n, cell)
        interval = float(sp.dt) * int(params.coalesce_every)
        sweep = interval if params.swept_merge else 0.0
        n_fast = 0
        if sweep > 0.0:
            e.clear(self.fast)
            e.clear(self.ext)
            e.run("coalesce_fast", groups,
                  e.uniform(int(n), sweep, float(params.merge_distance), 0), s.slots,
                  self.points, self.groups, self.fast, self.fast_points, self.fast_groups,
                  self.ext)
            n_fast = int(e.read(self.fast, np.uint32, (1,))[0])
        u = e.uniform(int(n), self.grid.dim, cell, float(params.attraction),
                      float(params.merge_distance), interval, float(sp.gamma), float(sp.eta),
                      amax, sweep, int(s.capacity), 0.0)
        gr = self.grid
        e.run("coalesce_partners", groups, u, s.slots, self.points, self.groups, bodies,
              gr.starts, gr.counts, gr.sorted, self.partner)
        partner = self.partner
        if sweep > 0.0:
            if n_fast > 0:
                cf = fast_cell(e.read(self.ext, np.float32, (1,))[0])
                fg = self.fast_grid
                fg.build(self.fast_points, self.fast_groups, n, float(cf))
                e.run("coalesce_fast_partners", groups,
                      e.uniform(int(n), int(s.capacity), sweep, float(params.merge_distance),
                                fg.dim, float(cf), 0, 0),
                      s.slots, self.points, self.groups, fg.starts, fg.counts, fg.sorted,
                      self.partner)
            # with the sweep a pair may be found from one side only: claims (always: where
            # they are not needed they change nothing)
            e.clear(self.claim_met)
            e.clear(self.claim_slot)
            for mode in (0, 1, 2):
                e.run("coalesce_claim", groups, e.uniform(int(n), mode, int(s.capacity), 0),
                      self.partner, self.claim_met, self.claim_slot, self.claimed)
            partner = self.claimed
        e.run("coalesce_merge", groups, e.uniform(int(n), int(sp.seam_mode), int(sp.max_walk), 0),
              s.corners, s.faces, s.hes, s.slots, self.points, partner, self.merged)
        out = s.read_slots(n)
        out["partner"] = e.read(partner, np.int32, (s.capacity,))[:n]
        out["merged"] = e.read(self.merged, np.int32, (s.capacity,))[:n]
        return out
