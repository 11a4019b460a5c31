"""Coalescence: neighbouring surface droplets attract and merge (paper 3.4).

Neighbours are found in object space with a hash grid, one group per body, so droplets on
either side of a seam meet. Two droplets closer than the sum of their contact radii attract with
F = attraction gamma min(w1, w2) along the line between them (kept in ``pool.attract`` until the
next search), limited so that over the time to that search it can draw a droplet at most to
the merge distance of its nearest neighbour, never past it; mutual nearest neighbours closer than ``merge_distance`` times that sum merge into
one at their centre of mass, with mass and momentum conserved. :class:`Coalescer` is the stage:
it owns the grid and the scratch arrays and launches the three kernels.
"""

from __future__ import annotations

from ..backend import warp
from .model import BodyState, StepParams, SurfaceModel, body_contact_radius
from .pool import EV_MERGED, SLEEP, SURFACE, TRAIL, Pool, free_slot
from .walk import ARRIVED, face_bary, point_on_face, walk

wp = warp()

__all__ = ["grid_points", "find_partners", "merge_pairs", "Coalescer"]


@wp.kernel
def grid_points(model: SurfaceModel, bs: BodyState, sp: StepParams, pool: Pool,
                # outputs
                points: wp.array(dtype=wp.vec3), groups: wp.array(dtype=wp.int32),
                radius: wp.array(dtype=float), a_max: wp.array(dtype=float)):
    """Points, groups (body, -1 for no surface droplet) and contact radii for the hash grid;
    the largest radius into a_max[0] (zeroed before)."""
    i = wp.tid()
    points[i] = pool.position[i]
    if pool.phase[i] == SURFACE:
        b = model.face_body[pool.face[i]]
        groups[i] = b
        radius[i] = body_contact_radius(pool.mass[i], b, bs, sp)
        wp.atomic_max(a_max, 0, radius[i])
    else:
        groups[i] = -1
        radius[i] = 0.0


@wp.kernel
def find_partners(
    grid: wp.uint64, model: SurfaceModel, sp: StepParams, a_max: wp.array(dtype=float),
    attraction: float, merge_distance: float, interval: float, pool: Pool,
    points: wp.array(dtype=wp.vec3), radius: wp.array(dtype=float), skip: int, second: int,
    # outputs
    partner: wp.array(dtype=wp.int32), wake: wp.array(dtype=wp.int32),
):
    """Neighbours in object space (hash grid): attraction within the sum of contact radii
    (written to pool.attract), and the nearest neighbour within the merge distance as merge
    partner.

    The attraction is held for ``interval`` (s, until the next search): its acceleration is
    capped at 2 gap / interval^2, gap = the distance the nearest attracting neighbour is from
    merging, so a droplet is drawn to that neighbour, not flung past it (a 1e-9 kg trail droplet
    feels ~1e4 m/s^2 uncapped, which at 1 ms carries it 5 mm past a 0.1 mm gap).

    A droplet whose attraction comes out different from the last search's is woken (flag
    SLEEP cleared): a sleeper stays asleep only while every force on it is what it was.

    With ``skip`` (searches every step): a sleeping droplet (flag SLEEP) with no attraction was
    at rest through a whole step after a search found no neighbour within its reach, and has
    not moved since, so only a droplet that searches can have come within its reach: the
    first pass (``second`` = 0) skips such sleepers, and a searching droplet that finds one
    within reach marks it in ``wake``; the second pass searches for the marked ones only. The
    result is that of searching for everyone.

    Threads take the droplets in the grid's cell order (``hash_grid_point_id``), so
    neighbouring threads read neighbouring droplets; each writes only its own slot's results
    (and wake flags), so the order changes nothing."""
    i = wp.hash_grid_point_id(grid, wp.tid())
    if second == 1:
        if wake[i] == 0:
            return
        wake[i] = 0
    old = pool.attract[i]
    partner[i] = -1
    pool.attract[i] = wp.vec3(0.0)
    if pool.phase[i] != SURFACE:
        return
    asleep = (pool.flags[i] & SLEEP) != 0
    if second == 0 and skip == 1 and asleep and wp.length(old) == 0.0:
        return
    body = model.face_body[pool.face[i]]
    xi = points[i]
    ai = radius[i]
    best = float(1.0e30)
    bj = int(-1)
    force = wp.vec3(0.0)
    gap = float(1.0e30)
    q = wp.hash_grid_query(grid, xi, ai + a_max[0], body)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        if j == i:
            continue
        dx = points[j] - xi
        aj = radius[j]
        reach = ai + aj
        d2 = wp.dot(dx, dx)
        if d2 >= reach * reach:
            continue
        if second == 0 and skip == 1 and (pool.flags[j] & SLEEP) != 0 and \
                wp.length(pool.attract[j]) == 0.0:
            wake[j] = 1
        dist = wp.sqrt(d2)
        if dist > 0.0:
            force = force + attraction * sp.gamma * 2.0 * wp.min(ai, aj) * dx / dist
            gap = wp.min(gap, dist - merge_distance * reach)
        if dist < merge_distance * reach:
            if dist < best or (dist == best and j < bj):
                best = dist
                bj = j
    partner[i] = bj
    fmax = 2.0 * wp.max(gap, 0.0) * float(pool.mass[i]) / (interval * interval)
    fl = wp.length(force)
    if fl > fmax:
        force = force * (fmax / fl)
    pool.attract[i] = force
    if asleep and (force[0] != old[0] or force[1] != old[1] or force[2] != old[2]):
        pool.flags[i] = pool.flags[i] & ~SLEEP


@wp.kernel
def merge_pairs(model: SurfaceModel, sp: StepParams, partner: wp.array(dtype=wp.int32),
                points: wp.array(dtype=wp.vec3), pool: Pool):
    """Mutual nearest partners merge (the lower slot keeps the droplet): mass and momentum are
    conserved; the droplet sits at the centre of mass, walked from the heavier one."""
    i = wp.tid()
    j = partner[i]
    if j < 0 or j < i or partner[j] != i:
        return
    mi = pool.mass[i]
    mj = pool.mass[j]
    m = mi + mj
    vi = pool.velocity[i]
    vj = pool.velocity[j]
    vel = (float(mi) * vi + float(mj) * vj) / float(m)
    # centre of mass: from the heavier droplet, towards the lighter, by m_light / m
    src = i
    dst = j
    ml = mj
    if mj > mi:
        src = j
        dst = i
        ml = mi
    d = (points[dst] - points[src]) * float(ml / m)
    fs, ps, _v, _u, st = walk(model, pool.face[src], pool.uv[src], d, wp.vec3(0.0),
                              wp.vec3(0.0), sp.seam_mode, sp.max_walk)
    if st != ARRIVED:
        fs = pool.face[src]
        ps = pool.uv[src]
    pool.face[i] = fs
    pool.uv[i] = ps
    pool.position[i] = point_on_face(model, fs, face_bary(model, fs, ps))
    pool.velocity[i] = vel
    pool.mass[i] = m
    # a merged droplet is a trail only if both were
    pool.flags[i] = (pool.flags[i] & pool.flags[j] & TRAIL)
    pool.flags[j] = 0
    pool.velocity[j] = wp.vec3(0.0)
    free_slot(pool, j)
    wp.atomic_add(pool.events, EV_MERGED, 1)


class Coalescer:
    """The coalescence stage: a hash grid and per-slot scratch arrays, allocated once.

    The largest contact radius (the query reach) stays on the device. The grid's cell size
    (twice it) is read back every step on a CPU, where that costs nothing, and every
    ``refresh`` searches on a GPU, so steps in between need no host read (a stale cell size
    costs speed, never a neighbour: the query reads the current radius)."""

    def __init__(self, capacity: int, device, refresh: int = 32):
        d = device
        self.device = d
        self.partner = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.points = wp.zeros(capacity, dtype=wp.vec3, device=d)
        self.groups = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.radius = wp.zeros(capacity, dtype=float, device=d)
        self.wake = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.a_max = wp.zeros(1, dtype=float, device=d)
        self.grid = wp.HashGrid(64, 64, 64, device=d)
        self.refresh = max(int(refresh), 1)
        self.cell = None
        self.searches = 0

    def run(self, model: SurfaceModel, bs: BodyState, sp: StepParams, pool, n: int, params,
            water=None, materials=None):
        """Attract and merge the surface droplets among slots < n."""
        d, ps = self.device, pool.struct
        self.a_max.zero_()
        wp.launch(grid_points, dim=n, inputs=[model, bs, sp, ps],
                  outputs=[self.points, self.groups, self.radius, self.a_max], device=d)
        if d.is_cpu or self.cell is None or self.searches % self.refresh == 0:
            amax = float(self.a_max.numpy()[0])
            if amax <= 0.0 and d.is_cpu:             # no surface droplet
                pool.attract.zero_()
                return
            self.cell = 2.0 * max(amax, 1e-7)
        self.searches += 1
        self.grid.build(self.points[:n], self.cell, groups=self.groups[:n])
        # sleepers skip the search only when it runs every step (then none has come within
        # reach of another unseen: see find_partners)
        skip = int(sp.sleep == 1 and params.coalesce_every == 1)
        for second in ((0, 1) if skip else (0,)):
            wp.launch(find_partners, dim=n,
                      inputs=[self.grid.id, model, sp, self.a_max, params.attraction,
                              params.merge_distance, sp.dt * params.coalesce_every, ps,
                              self.points, self.radius, skip, second],
                      outputs=[self.partner, self.wake], device=d)
        wp.launch(merge_pairs, dim=n, inputs=[model, sp, self.partner, self.points, ps],
                  device=d)
