"""The neighbour grid on the WebGPU engine: a counting sort of points into the cells of a
periodic grid, with a work-efficient prefix sum (``scan_block.wgsl``, ``scan_add.wgsl``:
a raking scan of 512-element blocks, two barriers a block), deterministic whatever order the
GPU runs the points in (each cell's points in index order). What coalescence and the splat's neighbour queries read: for cell c, the
points ``sorted[starts[c] : starts[c] + counts[c]]``.

Integer atomics only (WGSL has no float atomics): a point's cell and its place in the cell
are counted with atomicAdd on u32, which is exact.
"""

from __future__ import annotations

import numpy as np

from .engine import MAX_GROUPS, engine as default_engine, line_groups

__all__ = ["scan", "Grid", "SCAN_BLOCK"]

#: elements a workgroup of scan_block.wgsl scans
SCAN_BLOCK = 512


def scan(buf, n: int, eng=None, _tmp=None):
    """Record the exclusive prefix sum of the first ``n`` u32 of ``buf``, in place (u32
    arithmetic: totals wrap past 2^32). Levels of 512-element blocks, each scanned in one
    workgroup, the blocks' totals scanned the same way and added back."""
    e = eng or default_engine()
    blocks = (int(n) + SCAN_BLOCK - 1) // SCAN_BLOCK
    if n <= 0:
        return
    if blocks > MAX_GROUPS:
        raise ValueError(f"scan of {n} elements: at most {MAX_GROUPS * SCAN_BLOCK}")
    sums = e.buffer(size=blocks * 4)
    u = e.uniform(int(n), 0, 0, 0)
    e.run("scan_block", (blocks, 1, 1), u, buf, sums)
    if blocks > 1:
        scan(sums, blocks, e)
        e.run("scan_add", (blocks, 1, 1), u, buf, sums)


class Grid:
    """A periodic grid of ``dim``^3 cells on the engine, rebuilt by :meth:`build`."""

    def __init__(self, dim: int, capacity: int, eng=None):
        if not 1 <= int(dim) <= 1024:
            raise ValueError(f"grid dim={dim}: give 1 to 1024 cells a side")
        e = self.engine = eng or default_engine()
        self.dim, self.cells, self.capacity = int(dim), int(dim) ** 3, int(capacity)
        c4 = self.cells * 4
        self.counts, self.starts, self.fill = (e.buffer(size=c4) for _ in range(3))
        self.cell_of = e.buffer(size=self.capacity * 4)
        self.sorted = e.buffer(size=self.capacity * 4)
        self.scattered = e.buffer(size=self.capacity * 4)
        self.n = 0

    def build(self, points, groups, n: int, cell: float):
        """Sort the first ``n`` points (a buffer of vec4 f32, or an (N, 3) array) into cells
        of edge ``cell``; a point whose group (buffer of i32, or array) is negative is left
        out."""
        e = self.engine
        if not (np.isfinite(cell) and cell > 0):
            raise ValueError(f"grid cell={cell!r}: must be a positive, finite length")
        if n > self.capacity:
            raise ValueError(f"{n} points: the grid was made for {self.capacity}")
        if isinstance(points, np.ndarray):
            p4 = np.zeros((max(n, 1), 4), np.float32)
            p4[:n, :3] = points[:n]
            points = e.buffer(p4)
        if isinstance(groups, np.ndarray):
            groups = e.buffer(np.asarray(groups[:max(n, 1)], np.int32))
        self.n = int(n)
        e.clear(self.counts)
        e.clear(self.fill)
        e.run("grid_count", line_groups(n), e.uniform(int(n), self.dim, float(cell), 0),
              points, groups, self.counts, self.cell_of)
        e.copy(self.counts, self.starts)
        scan(self.starts, self.cells, e)
        un = e.uniform(int(n), 0, 0, 0)
        e.run("grid_scatter", line_groups(n), un, self.cell_of, self.starts, self.fill,
              self.scattered)
        e.run("grid_rank", line_groups(n), un, self.cell_of, self.starts, self.counts,
              self.scattered, self.sorted)

    def read(self) -> dict:
        """The grid on the host: starts, counts (per cell), sorted (point indices), cell_of."""
        e, n = self.engine, self.n
        return {"starts": e.read(self.starts, np.uint32, (self.cells,)),
                "counts": e.read(self.counts, np.uint32, (self.cells,)),
                "sorted": e.read(self.sorted, np.uint32, (self.capacity,))[:n],
                "cell_of": e.read(self.cell_of, np.int32, (self.capacity,))[:n]}
