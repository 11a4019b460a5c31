"""Coalescence: neighbouring surface droplets attract and merge (paper 3.4).

Neighbours are found in object space with a hash grid, one group per body, so droplets on
either side of a seam meet. Two droplets closer than the sum of their contact radii attract with
F = attraction gamma min(w1, w2) along the line between them (kept in ``pool.attract`` until the
next search), limited so that over the time to that search it can draw a droplet at most to
the merge distance of its nearest neighbour, never past it; mutual nearest neighbours closer
than ``merge_distance`` times that sum merge into
one at their centre of mass, with mass and momentum conserved; with ``swept_merge`` (the
default) "closer" is by the least distance since the last search, fast drops' paths in a BVH
and claims for pairs found from one side (``docs/method.md``). :class:`Coalescer` is the
stage: it owns the grid, the BVH and the scratch arrays and launches the kernels.
"""

from __future__ import annotations

import numpy as np

from ..backend import warp
from .model import BodyState, StepParams, SurfaceModel, body_contact_radius
from .pool import EV_MERGED, SLEEP, SURFACE, TRAIL, Pool, free_slot
from .walk import ARRIVED, face_bary, point_on_face, walk

wp = warp()

__all__ = ["grid_points", "find_partners", "merge_pairs", "Coalescer"]

#: a droplet whose path since the last search is longer than this many times its contact
#: radius is fast: its path's box goes in a BVH (a slow one's search reaches farther by twice
#: its path instead)
FAST = wp.constant(1.0)


@wp.struct
class GridState:
    """What the hash grid holds: each slot's point and group when it was built (``built_*``);
    since then (``watch[0]``) the farthest a droplet still counted in it has moved (at most
    ``slack``); the droplets that joined a group since (trail droplets laid, landings) or
    moved farther than ``slack`` are listed in ``recent`` (``recent_count`` of them), and
    ``n_recent`` of them sit in a second, small grid (``recent_grid``) rebuilt every search.
    ``prev_*``: each slot's point, radius and group at the previous search."""

    built_points: wp.array(dtype=wp.vec3)
    built_groups: wp.array(dtype=wp.int32)
    n_built: int
    slack: float
    watch: wp.array(dtype=float)
    recent: wp.array(dtype=wp.int32)
    recent_count: wp.array(dtype=wp.int32)
    recent_points: wp.array(dtype=wp.vec3)
    recent_groups: wp.array(dtype=wp.int32)
    recent_grid: wp.uint64
    n_recent: int
    prev_points: wp.array(dtype=wp.vec3)
    prev_radius: wp.array(dtype=float)
    prev_groups: wp.array(dtype=wp.int32)


@wp.func
def sweep_window(pool: Pool, i: int, sweep: float) -> float:
    """How far back droplet i's path counts: the time since the last search, at most the
    time it has been on the surface (its age: a drop that landed since came from the air, a
    trail droplet laid since has not been crossed by the drop that laid it)."""
    return wp.min(sweep, float(pool.age[i]))


@wp.kernel
def grid_points(model: SurfaceModel, bs: BodyState, sp: StepParams, pool: Pool,
                gs: GridState, sweep: float, merge_distance: float,
                # outputs
                points: wp.array(dtype=wp.vec3), groups: wp.array(dtype=wp.int32),
                radius: wp.array(dtype=float), a_max: wp.array(dtype=float),
                fast_count: wp.array(dtype=wp.int32), fast: wp.array(dtype=wp.int32),
                lowers: wp.array(dtype=wp.vec3), uppers: wp.array(dtype=wp.vec3)):
    """Points, groups (body, -1 for no surface droplet) and contact radii for the hash grid;
    the largest radius into a_max[0] (zeroed before);
    against the grid as built: how far droplets have moved (gs.watch[0], a maximum) and which
    have joined a group since (gs.recent). With the sweep, the fast droplets, those whose
    path since the last search is longer than FAST times their contact radius, listed
    (``fast_count[0]`` of them, zeroed before) with the box of that path widened by
    merge_distance times their radius, for a BVH: two droplets met within the merge distance
    only if their boxes overlap."""
    i = wp.tid()
    x = pool.position[i]
    points[i] = x
    if pool.phase[i] == SURFACE:
        b = model.face_body[pool.face[i]]
        groups[i] = b
        a = body_contact_radius(pool.mass[i], b, bs, sp)
        radius[i] = a
        wp.atomic_max(a_max, 0, a)
        if sweep > 0.0:
            w = sweep_window(pool, i, sweep)
            v = pool.velocity[i]
            if wp.length(v) * w > FAST * a:
                k = wp.atomic_add(fast_count, 0, 1)
                y = x - w * v
                e = merge_distance * a
                fast[k] = i
                lowers[k] = wp.min(x, y) - wp.vec3(e, e, e)
                uppers[k] = wp.max(x, y) + wp.vec3(e, e, e)
        moved = float(1.0e30)
        if i < gs.n_built and gs.built_groups[i] == b:
            moved = wp.length(x - gs.built_points[i])
        if moved <= gs.slack:
            wp.atomic_max(gs.watch, 0, moved)
        else:
            k = wp.atomic_add(gs.recent_count, 0, 1)
            if k < gs.recent.shape[0]:
                gs.recent[k] = i
                gs.recent_points[k] = x
                gs.recent_groups[k] = b
    else:
        groups[i] = -1
        radius[i] = 0.0


@wp.func
def swept_distance(dx: wp.vec3, dv: wp.vec3, T: float) -> float:
    """The least distance over the last T seconds of two droplets now dx apart whose relative
    velocity is dv, their paths taken straight: min over tau in [-T, 0] of |dx + tau dv|
    (now, |dx|, when T = 0 or they do not move apart)."""
    vv = wp.dot(dv, dv)
    tau = float(0.0)
    if T > 0.0 and vv > 0.0:
        tau = wp.clamp(-wp.dot(dx, dv) / vv, -T, 0.0)
    return wp.length(dx + tau * dv)


@wp.func
def fast_candidates(bvh: wp.uint64, fast: wp.array(dtype=wp.int32), i: int, body: int,
                    xi: wp.vec3, ai: float, merge_distance: float, sweep: float, pool: Pool,
                    points: wp.array(dtype=wp.vec3), radius: wp.array(dtype=float),
                    groups: wp.array(dtype=wp.int32), best: float, bj: int):
    """The fast droplets droplet i met within the merge distance since the last search (the
    BVH of their paths' boxes, queried with the box of i's own path): the least distance and
    the lowest slot at it, with ``best``, ``bj`` so far."""
    w = sweep_window(pool, i, sweep)
    vi = pool.velocity[i]
    y = xi - w * vi
    e = merge_distance * ai
    q = wp.bvh_query_aabb(bvh, wp.min(xi, y) - wp.vec3(e, e, e), wp.max(xi, y) + wp.vec3(e, e, e))
    k = int(0)
    b = best
    c = bj
    while wp.bvh_query_next(q, k):
        j = fast[k]
        if j != i and groups[j] == body:
            reach = ai + radius[j]
            window = wp.min(w, sweep_window(pool, j, sweep))
            met = swept_distance(points[j] - xi, pool.velocity[j] - vi, window)
            if met < merge_distance * reach and (met < b or (met == b and j < c)):
                b = met
                c = j
    return b, c


@wp.func
def partner_candidate(i: int, j: int, body: int, xi: wp.vec3, ai: float, skip: int,
                      second: int, attraction: float, merge_distance: float, pool: Pool,
                      points: wp.array(dtype=wp.vec3), radius: wp.array(dtype=float),
                      groups: wp.array(dtype=wp.int32), sp: StepParams,
                      wake: wp.array(dtype=wp.int32), gs: GridState, from_recent: int,
                      sweep: float, force: wp.vec3, gap: float, best: float, bj: int):
    """One neighbour j of droplet i: its attraction, gap and merge candidacy added in (the
    candidacy by the least distance since the last search, ``sweep`` seconds ago: 0 = now)."""
    if j == i or groups[j] != body:         # itself, or a stale grid entry (freed, left)
        return force, gap, best, bj
    dx = points[j] - xi
    aj = radius[j]
    reach = ai + aj
    d2 = wp.dot(dx, dx)
    # (over the time both have been on the surface, their ages: a trail droplet laid since
    # the last search has not been crossed by the drop that laid it, a drop that landed
    # since came from the air)
    window = wp.min(sweep, float(wp.min(pool.age[i], pool.age[j])))
    met = swept_distance(dx, pool.velocity[j] - pool.velocity[i], window)
    if d2 >= reach * reach and met >= merge_distance * reach:
        return force, gap, best, bj
    if from_recent == 0 and wp.length(points[j] - gs.built_points[j]) > gs.slack:
        return force, gap, best, bj          # moved too far: found through the recent grid
    if second == 0 and skip == 1 and (pool.flags[j] & SLEEP) != 0:
        wake[j] = 1
    dist = wp.sqrt(d2)
    f = force
    g = gap
    if dist > 0.0 and d2 < reach * reach:
        f = force + attraction * sp.gamma * 2.0 * wp.min(ai, aj) * dx / dist
        g = wp.min(gap, dist - merge_distance * reach)
    b = best
    k = bj
    if met < merge_distance * reach:
        if met < best or (met == best and j < bj):
            b = met
            k = j
    return f, g, b, k


@wp.func
def wake_near(grid: wp.uint64, i: int, x: wp.vec3, a: float, body: int,
              a_max: wp.array(dtype=float), pool: Pool, points: wp.array(dtype=wp.vec3),
              radius: wp.array(dtype=float), groups: wp.array(dtype=wp.int32), gs: GridState,
              wake: wp.array(dtype=wp.int32)):
    """Mark the sleepers within reach of a droplet of radius a at x (where one was)."""
    q = wp.hash_grid_query(grid, x, a + a_max[0] + gs.watch[0], body)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        if j != i and groups[j] == body and (pool.flags[j] & SLEEP) != 0:
            d = points[j] - x
            r = a + radius[j]
            if wp.dot(d, d) < r * r:
                wake[j] = 1
    if gs.n_recent > 0:
        q2 = wp.hash_grid_query(gs.recent_grid, x, a + a_max[0], body)
        k = int(0)
        while wp.hash_grid_query_next(q2, k):
            j = gs.recent[k]
            if j != i and groups[j] == body and (pool.flags[j] & SLEEP) != 0:
                d = points[j] - x
                r = a + radius[j]
                if wp.dot(d, d) < r * r:
                    wake[j] = 1


@wp.kernel
def find_partners(
    grid: wp.uint64, model: SurfaceModel, bs: BodyState, sp: StepParams,
    a_max: wp.array(dtype=float), attraction: float, merge_distance: float, interval: float,
    sweep: float, pool: Pool,
    points: wp.array(dtype=wp.vec3), radius: wp.array(dtype=float),
    groups: wp.array(dtype=wp.int32), gs: GridState, skip: int, second: int,
    fast_bvh: wp.uint64, n_fast: int, fast: wp.array(dtype=wp.int32),
    # outputs
    partner: wp.array(dtype=wp.int32), best_met: wp.array(dtype=float),
    wake: wp.array(dtype=wp.int32), need_claims: wp.array(dtype=wp.int32),
):
    """Neighbours in object space (hash grid): attraction within the sum of contact radii
    (written to pool.attract), and the nearest neighbour within the merge distance as merge
    partner. How an older grid is queried, how the attraction is capped, and how sleepers
    skip the search: ``docs/method.md`` ("Coalescence: finding partners")."""
    t = wp.tid()
    i = t
    if t < gs.n_built:
        i = wp.hash_grid_point_id(grid, t)
    if second == 1:
        if wake[i] == 0:
            return
        wake[i] = 0
    elif skip == 1:
        # a droplet that left, moved or changed size since the last search wakes the
        # sleepers that were within its reach there
        pg = gs.prev_groups[i]
        x, x0 = points[i], gs.prev_points[i]
        if pg >= 0 and (groups[i] != pg or x[0] != x0[0] or x[1] != x0[1] or x[2] != x0[2] or
                        radius[i] != gs.prev_radius[i]):
            wake_near(grid, i, gs.prev_points[i], gs.prev_radius[i], pg, a_max, pool, points,
                      radius, groups, gs, wake)
    partner[i] = -1
    best_met[i] = 1.0e30
    if pool.phase[i] != SURFACE:
        pool.attract[i] = wp.vec3(0.0)
        return
    asleep = (pool.flags[i] & SLEEP) != 0
    body = groups[i]
    xi = points[i]
    ai = radius[i]
    best = float(1.0e30)
    bj = int(-1)
    # the fast droplets it met since the last search (a sleeper too: one may have run past)
    if n_fast > 0:
        best, bj = fast_candidates(fast_bvh, fast, i, body, xi, ai, merge_distance, sweep, pool,
                                   points, radius, groups, best, bj)
    if second == 0 and skip == 1 and asleep and bj < 0:
        return                              # its neighbours are as they were: nothing changes
    old = pool.attract[i]
    force = wp.vec3(0.0)
    gap = float(1.0e30)
    # (with the sweep, a slow droplet reaches twice its path farther: two slow droplets can
    # have come apart by at most their paths, so the one with the longer path finds the
    # other, which learns of it by its claim; a fast droplet's path is in the BVH, where a
    # slow one that it met finds it)
    swept = float(0.0)
    if sweep > 0.0:
        path = wp.length(pool.velocity[i]) * sweep_window(pool, i, sweep)
        if path <= FAST * ai:
            swept = 2.0 * path
    q = wp.hash_grid_query(grid, xi, ai + a_max[0] + gs.watch[0] + swept, body)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        force, gap, best, bj = partner_candidate(i, j, body, xi, ai, skip, second, attraction,
                                                 merge_distance, pool, points, radius, groups,
                                                 sp, wake, gs, 0, sweep, force, gap, best, bj)
    if gs.n_recent > 0:
        q2 = wp.hash_grid_query(gs.recent_grid, xi, ai + a_max[0] + swept, body)
        k = int(0)
        while wp.hash_grid_query_next(q2, k):
            force, gap, best, bj = partner_candidate(i, gs.recent[k], body, xi, ai, skip,
                                                     second, attraction, merge_distance, pool,
                                                     points, radius, groups, sp, wake, gs, 1,
                                                     sweep, force, gap, best, bj)
    partner[i] = bj
    best_met[i] = best
    # a partner found from this side only must be settled by the claims: one farther than
    # the merge distance now (only the sweep finds it), or one chosen in the second pass (it
    # may be a sleeper that did not search); one closer now, chosen in the first pass,
    # searched and found this one too
    if bj >= 0 and (second == 1 or
                    wp.length(points[bj] - xi) >= merge_distance * (ai + radius[bj])):
        need_claims[0] = 1
    # beyond the most that can hold the droplet (static friction under its weight and
    # adhesion, and the contact-line retention), at most what closes the gap in the interval
    m = float(pool.mass[i])
    hold = bs.mu_s[body] * (m * wp.length(bs.gravity[body]) +
                            bs.adhesion[body] * sp.gamma * 2.0 * ai) + \
        sp.gamma * 2.0 * ai * bs.delta_cos[body]
    # moving against the viscous drag c v (c = beta w eta), a force F carries it
    # (F / c) (T - tau (1 - e^(-T / tau))) in T, tau = m / c: at most the gap
    T = interval
    c = bs.beta[body] * 2.0 * ai * sp.eta
    reach_t = 0.5 * T * T / m                      # inertia only (tau >> T)
    if c * T > 1.0e-4 * m:
        tau = m / c
        reach_t = (T - tau * (1.0 - wp.exp(-T / tau))) / c
    fmax = hold + wp.max(gap, 0.0) / reach_t
    fl = wp.length(force)
    if fl > fmax:
        force = force * (fmax / fl)
    pool.attract[i] = force
    if asleep and (force[0] != old[0] or force[1] != old[1] or force[2] != old[2]):
        pool.flags[i] = pool.flags[i] & ~SLEEP


@wp.kernel
def claim_least(partner: wp.array(dtype=wp.int32), best_met: wp.array(dtype=float),
                claim_met: wp.array(dtype=float)):
    """Each droplet's partner learns the least distance at which a droplet chose it (with the
    sweep a pair may be found from one side only: the droplet that went farther searches
    farther back, and a slow droplet finds a fast one that ran past it in the BVH)."""
    i = wp.tid()
    j = partner[i]
    if j >= 0:
        wp.atomic_min(claim_met, j, best_met[i])


@wp.kernel
def claim_lowest(partner: wp.array(dtype=wp.int32), best_met: wp.array(dtype=float),
                 claim_met: wp.array(dtype=float), claim_slot: wp.array(dtype=wp.int32)):
    """... and the lowest slot that chose it at that distance."""
    i = wp.tid()
    j = partner[i]
    if j >= 0 and best_met[i] == claim_met[j]:
        wp.atomic_min(claim_slot, j, i)


@wp.kernel
def claimed_partner(partner: wp.array(dtype=wp.int32), best_met: wp.array(dtype=float),
                    claim_met: wp.array(dtype=float), claim_slot: wp.array(dtype=wp.int32),
                    none: int, eff: wp.array(dtype=wp.int32)):
    """Each droplet's partner: the nearer (then the lower slot) of the one it found and the one
    that chose it (``none``: no claim). Where every pair is found from both sides the claims
    change nothing: a droplet's own choice is at most as far as any that chose it."""
    i = wp.tid()
    p = partner[i]
    c = claim_slot[i]
    e = p
    if c != none:
        m = best_met[i]
        cm = claim_met[i]
        if p < 0 or cm < m or (cm == m and c < p):
            e = c
    eff[i] = e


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
    """The coalescence stage: hash grids and per-slot scratch arrays, allocated once.

    When sleepers skip the search (it runs every step), the big grid is rebuilt only when it
    has to be: when more than ``recent`` droplets have joined a group or moved more than
    ``slack`` cells since it was built (those sit in a second, small grid rebuilt every
    search), or when the largest radius has outgrown its cells. In between, queries reach
    ``watch[0]`` farther (see :func:`find_partners`); every neighbour is found either way.
    When everyone searches (``coalesce_every`` > 1, or no sleeping), the grid is built afresh
    every search: its tighter queries pay for the build. The largest contact radius (the query
    reach) stays on the device; the decision reads three numbers back, which costs nothing on
    a CPU; on a GPU the big grid is rebuilt every search and the cell size read back every
    ``refresh`` searches, so steps in between need no host read."""

    def __init__(self, capacity: int, device, refresh: int = 32, recent: int = 512,
                 slack: float = 0.25):
        d = device
        self.device = d
        self.partner = wp.zeros(capacity, dtype=wp.int32, device=d)
        # the sweep's fast droplets (their paths' boxes in a BVH) and the claims on partners
        self.best_met = wp.zeros(capacity, dtype=float, device=d)
        self.fast = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.fast_count = wp.zeros(1, dtype=wp.int32, device=d)
        self.fast_lowers = wp.zeros(capacity, dtype=wp.vec3, device=d)
        self.fast_uppers = wp.zeros(capacity, dtype=wp.vec3, device=d)
        self.fast_bvh = None
        self.n_fast = 0
        self.claim_met = wp.zeros(capacity, dtype=float, device=d)
        self.claim_slot = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.claimed = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.need_claims = wp.zeros(1, dtype=wp.int32, device=d)
        self.points = wp.zeros(capacity, dtype=wp.vec3, device=d)
        self.groups = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.radius = wp.zeros(capacity, dtype=float, device=d)
        self.wake = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.a_max = wp.zeros(1, dtype=float, device=d)   # the largest contact radius
        dim = 64 if capacity <= 1 << 20 else 128        # builds are rare: room over speed
        self.grid = wp.HashGrid(dim, dim, dim, device=d)
        self.recent_grid = wp.HashGrid(16, 16, 16, device=d)
        K = max(int(recent), 1)
        gs = GridState()
        gs.built_points = wp.zeros(capacity, dtype=wp.vec3, device=d)
        gs.built_groups = wp.full(capacity, -2, dtype=wp.int32, device=d)
        gs.n_built = 0
        gs.slack = 0.0
        gs.watch = wp.zeros(1, dtype=float, device=d)
        gs.recent = wp.zeros(K, dtype=wp.int32, device=d)
        gs.recent_count = wp.zeros(1, dtype=wp.int32, device=d)
        gs.recent_points = wp.zeros(K, dtype=wp.vec3, device=d)
        gs.recent_groups = wp.zeros(K, dtype=wp.int32, device=d)
        gs.recent_grid = self.recent_grid.id
        gs.n_recent = 0
        self._bufs = [(self.points, self.radius, self.groups),
                      (wp.zeros(capacity, dtype=wp.vec3, device=d),
                       wp.zeros(capacity, dtype=float, device=d),
                       wp.full(capacity, -1, dtype=wp.int32, device=d))]
        self.groups.fill_(-1)
        gs.prev_points, gs.prev_radius, gs.prev_groups = self._bufs[1]
        self.gs = gs
        self.refresh = max(int(refresh), 1)
        self.slack = float(slack)
        self.cell = None
        self.searches = 0
        self.builds = 0
        self.reuse = True           # False: rebuild the big grid every search (for tests)
        self.always_claims = False  # True: claims in every search with the sweep (for tests)

    def run(self, model: SurfaceModel, bs: BodyState, sp: StepParams, pool, n: int, params):
        """Attract and merge the surface droplets among slots < n."""
        d, ps, gs = self.device, pool.struct, self.gs
        # this search's points, radii and groups go where the last but one's were
        self._bufs.reverse()
        self.points, self.radius, self.groups = self._bufs[0]
        gs.prev_points, gs.prev_radius, gs.prev_groups = self._bufs[1]
        self.a_max.zero_()
        gs.watch.zero_()
        gs.recent_count.zero_()
        sweep = sp.dt * params.coalesce_every if params.swept_merge else 0.0
        self.fast_count.zero_()
        wp.launch(grid_points, dim=n, inputs=[model, bs, sp, ps, gs, sweep,
                                              params.merge_distance],
                  outputs=[self.points, self.groups, self.radius, self.a_max, self.fast_count,
                           self.fast, self.fast_lowers, self.fast_uppers], device=d)
        skip = int(sp.sleep == 1 and params.coalesce_every == 1)
        host = d.is_cpu                    # reading the counters back costs nothing there
        amax = float(self.a_max.numpy()[0]) if host else None
        joined = int(gs.recent_count.numpy()[0]) if host else 0
        if host and amax <= 0.0:           # no surface droplet
            pool.attract.zero_()
            self.cell = None
            return
        K = gs.recent.shape[0]
        # when everyone searches, a fresh grid's tighter queries pay for the build
        if (not self.reuse or not skip or self.cell is None or not host or n < gs.n_built or
                joined > K or 2.0 * amax > 1.5 * self.cell):
            if host or self.cell is None or self.searches % self.refresh == 0:
                if amax is None:
                    amax = float(self.a_max.numpy()[0])
                self.cell = 2.0 * max(amax, 1e-7)
            self.grid.build(self.points[:n], self.cell, groups=self.groups[:n])
            wp.copy(gs.built_points, self.points, count=n)
            wp.copy(gs.built_groups, self.groups, count=n)
            gs.n_built = n
            gs.slack = self.slack * self.cell
            gs.watch.zero_()
            gs.n_recent = 0
            self.builds += 1
        else:
            gs.n_recent = min(joined, K)
            if gs.n_recent > 0:
                self.recent_grid.build(gs.recent_points[:gs.n_recent], self.cell,
                                       groups=gs.recent_groups[:gs.n_recent])
        self.searches += 1
        n_fast, bvh = self._fast(sweep)
        self.need_claims.zero_()
        # sleepers skip the search only when it runs every step (then none has come within
        # reach of another unseen: see find_partners)
        for second in ((0, 1) if skip else (0,)):
            wp.launch(find_partners, dim=n,
                      inputs=[self.grid.id, model, bs, sp, self.a_max, params.attraction,
                              params.merge_distance, sp.dt * params.coalesce_every, sweep, ps,
                              self.points, self.radius, self.groups, gs, skip, second, bvh,
                              n_fast, self.fast],
                      outputs=[self.partner, self.best_met, self.wake, self.need_claims],
                      device=d)
        partner = self.partner
        # (on a GPU the claims run whenever the sweep is on: they change nothing where they
        # are not needed, and reading the flag back would cost a wait)
        if sweep > 0.0 and (not host or self.always_claims or self.need_claims.numpy()[0]):
            # with the sweep a pair is found by one of the two (the slower does not search as
            # far back as the faster went), which claims the other
            none = np.iinfo(np.int32).max
            self.claim_met.fill_(1.0e30)
            self.claim_slot.fill_(none)
            wp.launch(claim_least, dim=n, inputs=[self.partner, self.best_met],
                      outputs=[self.claim_met], device=d)
            wp.launch(claim_lowest, dim=n, inputs=[self.partner, self.best_met, self.claim_met],
                      outputs=[self.claim_slot], device=d)
            wp.launch(claimed_partner, dim=n, inputs=[self.partner, self.best_met,
                                                      self.claim_met, self.claim_slot, none],
                      outputs=[self.claimed], device=d)
            partner = self.claimed
        self.chosen = partner         # (each droplet's partner this search, claims counted)
        wp.launch(merge_pairs, dim=n, inputs=[model, sp, partner, self.points, ps], device=d)

    def _fast(self, sweep: float):
        """The fast droplets of this search (listed by grid_points) in a BVH of their paths'
        boxes: (count, its id); (0, 0) without the sweep or without one. The count is read
        back (on a GPU, one wait a search while the sweep is on)."""
        self.fast_bvh = None
        self.n_fast = 0
        if sweep <= 0.0:
            return 0, 0
        k = int(self.fast_count.numpy()[0])
        if k == 0:
            return 0, 0
        self.fast_bvh = wp.Bvh(self.fast_lowers[:k], self.fast_uppers[:k])
        self.n_fast = k
        return k, self.fast_bvh.id
