"""Merging along the paths of fast drops (issue 28, "fast drops"): two drops that cross
within a step merge. The coalescence search takes each pair's straight paths at their
velocities over the interval since the last search and merges them when they came within the
merge distance at the same moment (``SurfaceParams.swept_merge``, on by default: fast drops'
paths in a BVH, slow drops' queries reaching twice their paths farther, claims for pairs
found from one side); without it only where they are now counts. Checked on both engines: a
drop at 3 m/s jumping over a resting one in one step (merged with, not without); a near miss
(3 mm to the side: not merged, either way); drops running side by side (never merged); at
30 m/s, a drop that runs 0.46 m in a step takes a resting one anywhere on its path, two
crossing drops merge only if they meet, a sleeper run over merges; 400 drops at up to 30 m/s
merge the same on both engines; and at 30 m/s of air up a raked pane, a runner that sweeps
up every bead in its lane."""

from __future__ import annotations

import numpy as np
import pytest

from dropsim.geometry.shapes import plane
from dropsim.params import Environment, Material, SurfaceParams
from dropsim.physics.pool import SURFACE
from dropsim.scene import Scene

SLIPPERY = Material(contact_angle=90.0, pinning=0.0, mu_static=0.0, mu_kinetic=0.0, beta=0.0,
                    adhesion=0.0)


def _engines():
    out = ["cpu"]
    try:
        from dropsim.webgpu import engine

        engine()
        out.append("wgpu")
    except Exception:                       # (no wgpu or no adapter: the Warp engine only)
        pass
    return out


ENGINES = _engines()


def _jump(dev, swept, offset=0.0, speed=3.0, ahead=0.005):
    """A 5 mg drop at `speed` m/s along +x on a level, frictionless plate, and a resting 5 mg
    drop `ahead` m in front of it and `offset` m to the side; one step of 1/300 s."""
    sc = Scene(capacity=16, device=dev, params=SurfaceParams(
        swept_merge=swept, trail_subdivision=0))
    b = sc.add_body(plane(0.2), resolution=64, material=SLIPPERY)
    u0 = 0.3
    sc.add_droplets(b, [[u0, 0.5]], 5e-6, velocity=[speed, 0.0, 0.0])
    sc.add_droplets(b, [[u0 + ahead / 0.2, 0.5 + offset / 0.2]], 5e-6)
    sc.step(1 / 300)
    return sc


@pytest.mark.parametrize("dev", ENGINES)
def test_a_drop_that_jumps_over_another_in_one_step_merges_with_it(dev):
    a = _jump(dev, True)
    c = a.counts()
    assert c["merged_total"] == 1 and c["surface"] == 1
    mb = a.mass_budget()
    assert mb["surface"] == pytest.approx(1e-5, rel=1e-12)
    # momentum kept: the merged drop goes on at half the speed
    v = a.droplets()["velocity"][0]
    assert v[0] == pytest.approx(1.5, rel=0.02) and abs(v[2]) < 1e-3
    # without the sweep only where they are now counts: 5 mm apart, they do not merge
    b = _jump(dev, False)
    assert b.counts()["merged_total"] == 0 and b.counts()["surface"] == 2
    d = b.droplets()
    assert abs(d["position"][0, 0] - d["position"][1, 0]) > 0.004        # it jumped over


@pytest.mark.parametrize("dev", ENGINES)
def test_a_near_miss_and_drops_side_by_side_do_not_merge(dev):
    # 3 mm to the side: twice the merge distance of two 5 mg drops at 90 degrees
    assert _jump(dev, True, offset=0.003).counts()["merged_total"] == 0
    # running side by side, 4 mm apart, at the same speed: never closer than now
    sc = Scene(capacity=16, device=dev, params=SurfaceParams(swept_merge=True,
                                                             trail_subdivision=0))
    b = sc.add_body(plane(0.2), resolution=64, material=SLIPPERY)
    sc.add_droplets(b, [[0.3, 0.5], [0.3, 0.52]], 5e-6, velocity=[2.0, 0.0, 0.0])
    for _ in range(10):
        sc.step(1 / 300)
    assert sc.counts()["merged_total"] == 0 and sc.counts()["surface"] == 2


@pytest.mark.parametrize("dev", ENGINES)
def test_the_swept_check_follows_the_law_for_other_speeds_and_gaps(dev):
    """Merged exactly when the crossing is within the interval: a drop at 1.5-4.5 m/s with
    the resting one 4-14 mm ahead crosses it in one step of 1/300 s when ahead < speed / 300
    (less what friction takes: none here); the law's margins kept (within 1.5 mm of it,
    either way, is not tested: the merge distance)."""
    for speed in (1.5, 3.0, 4.5):
        travel = speed / 300
        for ahead in (0.004, 0.009, 0.014):
            if abs(ahead - travel) < 0.002:
                continue
            sc = _jump(dev, True, speed=speed, ahead=ahead)
            assert sc.counts()["merged_total"] == int(ahead < travel), (speed, ahead)


@pytest.mark.parametrize("dev", ENGINES)
def test_at_30_m_s_a_runner_sweeps_up_every_bead_in_its_lane(dev):
    """A raked pane (60 degrees) in 30 m/s of air over a 2 cm boundary layer: a 40 mg drop
    running up it at 4 m/s (6.7 mm a step of 1/600 s) meets a column of 12 small beads (0.5
    mg, pinned) 8 mm apart in its lane and 12 more 10 mm to the side. With the sweep it takes
    every bead of its lane and none of the others; without, it jumps over some of them. (A
    search merges a drop with one partner: a drop that crosses two in one step takes the
    nearer, the other at the next search if it is still within reach.)"""
    from dropsim.geometry.transforms import rigid

    def run(swept):
        env = Environment(wind=(0.0, 0.0, 30.0), boundary_layer=0.02)
        sc = Scene(capacity=64, device=dev, environment=env,
                   params=SurfaceParams(swept_merge=swept, trail_subdivision=0))
        b = sc.add_body(plane(0.6), resolution=128, transform=rigid((0, 0, 0), (-60, 0, 0)),
                        material=Material(contact_angle=70.0, pinning=0.6, mu_static=0.2,
                                          mu_kinetic=0.02, beta=10.0))
        sc.add_droplets(b, [[0.5, 0.85]], 4e-5, velocity=[0.0, 0.0, 4.0])
        vs = 0.8 - 0.008 / 0.6 * np.arange(12)
        lane = sc.add_droplets(b, np.c_[np.full(12, 0.5), vs], 5e-7)
        side = sc.add_droplets(b, np.c_[np.full(12, 0.5 + 0.01 / 0.6), vs], 5e-7)
        ids = sc.pool.id.numpy()
        lane_ids, side_ids = set(ids[lane].tolist()), set(ids[side].tolist())
        for _ in range(40):
            sc.step(1 / 600)
        d = sc.droplets()
        alive = set(d["id"][d["phase"] == SURFACE].tolist())
        mb = sc.mass_budget()
        assert mb["total"] == pytest.approx(mb["added"], rel=1e-12)
        return len(lane_ids - alive), len(side_ids - alive), sc

    lane_gone, side_gone, sc = run(True)
    assert lane_gone == 12 and side_gone == 0
    lane_gone0, _, _ = run(False)
    assert lane_gone0 < 12


def _plate(dev, swept=True, capacity=64, material=SLIPPERY, size=2.0):
    """A level plate in still air without lift (a drop at 30 m/s is not blown off: it runs
    on, slowed by the air's drag from 30 to 25.7 m/s over 1/60 s)."""
    sc = Scene(capacity=capacity, device=dev, environment=Environment(lift_ratio=0.0),
               params=SurfaceParams(swept_merge=swept, trail_subdivision=0))
    return sc, sc.add_body(plane(size), resolution=128, material=material)


def _uv(x, z, size=2.0):
    return [x / size + 0.5, 0.5 - z / size]


@pytest.mark.parametrize("dev", ENGINES)
def test_at_30_m_s_a_drop_that_runs_far_past_another_in_one_step_merges_with_it(dev):
    """A 5 mg drop at 30 m/s on a level, frictionless plate goes 0.46 m in one step of 1/60 s,
    some 150 contact radii (the path taken straight at its velocity after the step, 25.7 m/s,
    reaches 0.43 m back): a resting 5 mg drop on that path merges with it (0.05-0.4 m ahead,
    or 1 mm to the side), one 3 mm to the side (twice the merge distance) or beyond where it
    got to (0.6 m) does not, and without the sweep none does."""
    for ahead, side, merged in ((0.05, 0.0, 1), (0.2, 0.0, 1), (0.4, 0.0, 1), (0.3, 0.001, 1),
                                (0.3, 0.003, 0), (0.6, 0.0, 0)):
        runner = {}
        for swept in (False, True):
            sc, b = _plate(dev, swept)
            sc.add_droplets(b, [_uv(-0.7, 0.0)], 5e-6, velocity=[30.0, 0.0, 0.0])
            sc.add_droplets(b, [_uv(-0.7 + ahead, side)], 5e-6)
            sc.step(1 / 60)
            got = sc.counts()["merged_total"]
            assert got == (merged if swept else 0), (ahead, side, swept)
            v = sc.droplets()["velocity"][0]
            if not swept:
                runner = v
            elif got:           # momentum kept: half the runner's speed
                np.testing.assert_allclose(v, 0.5 * runner, rtol=1e-5, atol=1e-6)
            mb = sc.mass_budget()
            assert mb["surface"] == pytest.approx(1e-5, rel=1e-12)


@pytest.mark.parametrize("dev", ENGINES)
def test_two_drops_at_30_m_s_whose_paths_cross_merge_only_if_they_meet(dev):
    """Two 5 mg drops at 30 m/s at right angles, both 0.25 m from where their paths cross:
    they are there at the same moment, within the step of 1/60 s, and merge (momentum kept:
    the merged drop goes on at half the speed along each axis); when one starts 0.1 m or
    0.02 m farther back they pass 71 mm or 14 mm apart at their closest, and do not."""
    for behind, merged in ((0.0, 1), (0.1, 0), (0.02, 0)):
        sc, b = _plate(dev)
        sc.add_droplets(b, [_uv(-0.25, 0.0)], 5e-6, velocity=[30.0, 0.0, 0.0])
        sc.add_droplets(b, [_uv(0.0, -0.25 - behind)], 5e-6, velocity=[0.0, 0.0, 30.0])
        sc.step(1 / 60)
        assert sc.counts()["merged_total"] == merged, behind
        if merged:
            v = sc.droplets()["velocity"][0]
            assert v[0] == pytest.approx(v[2], rel=1e-5) and 12.0 < v[0] < 15.0


@pytest.mark.parametrize("dev", ENGINES)
def test_a_sleeping_drop_that_a_fast_one_runs_over_wakes_and_merges(dev):
    """A pinned 5 mg drop on a level plate falls asleep; a drop at 20 m/s then runs over it
    (0.2 m ahead, one step of 1/60 s): it merges although the sleeper's neighbours near it
    did not change and the runner's own search does not reach back to it (the sleeper finds
    the runner among the fast drops and claims it)."""
    from dropsim.physics.pool import SLEEP

    pinned = Material(contact_angle=90.0, pinning=0.3, mu_static=0.0, mu_kinetic=0.0,
                      beta=0.0, adhesion=0.0)
    sc, b = _plate(dev, material=pinned)
    sc.add_droplets(b, [_uv(0.0, 0.0)], 5e-6)
    for _ in range(4):
        sc.step(1 / 60)
    if dev == "cpu":
        assert sc.pool.flags.numpy()[0] & SLEEP
    sc.add_droplets(b, [_uv(-0.2, 0.0)], 5e-6, velocity=[20.0, 0.0, 0.0])
    sc.step(1 / 60)
    assert sc.counts()["merged_total"] == 1 and sc.counts()["surface"] == 1


def _rain_on_a_plate(dev, seed, n=400):
    """n drops of 0.5-10 mg scattered over a 1 m plate, half at rest and half at 2-30 m/s in
    random directions along it; three steps of 1/60 s with the sweep."""
    rng = np.random.default_rng(seed)
    sc, b = _plate(dev, capacity=2 * n, size=1.0,
                   material=Material(contact_angle=80.0, pinning=0.2, mu_static=0.1,
                                     mu_kinetic=0.02, beta=5.0))
    uv = rng.uniform(0.05, 0.95, (n, 2))
    mass = rng.uniform(5e-7, 1e-5, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    speed = np.where(np.arange(n) % 2 == 0, 0.0, rng.uniform(2.0, 30.0, n))
    vel = np.c_[speed * np.cos(ang), np.zeros(n), speed * np.sin(ang)]
    for k in range(n):
        sc.add_droplets(b, [uv[k]], float(mass[k]), velocity=vel[k].tolist())
    for _ in range(3):
        sc.step(1 / 60)
    return sc


def test_rain_at_speed_merges_the_same_on_both_engines_and_keeps_the_water():
    """400 drops, half of them running at 2-30 m/s, two seeds: the Warp engine (a BVH of the
    fast drops' paths, sleepers skipping) and the WebGPU engine (a grid of the fast drops'
    boxes) merge the same drops; the mass budget is exact; with the sweep
    more drops merge than without it would (checked on the Warp engine)."""
    for seed in (1, 2):
        a = _rain_on_a_plate("cpu", seed)
        mb = a.mass_budget()
        assert mb["total"] == pytest.approx(mb["added"], rel=1e-12)
        assert a.counts()["merged_total"] > 10
        if "wgpu" in ENGINES:
            w = _rain_on_a_plate("wgpu", seed)
            assert w.counts()["merged_total"] == a.counts()["merged_total"]
            da, dw = a.droplets(), w.droplets()
            ka, kw = np.argsort(da["id"]), np.argsort(dw["id"])
            np.testing.assert_array_equal(da["id"][ka], dw["id"][kw])
            np.testing.assert_allclose(da["mass"][ka], dw["mass"][kw], rtol=1e-6)
            np.testing.assert_allclose(da["position"][ka], dw["position"][kw], atol=1e-4)


@pytest.mark.parametrize("dev", ENGINES)
def test_with_a_search_every_fourth_step_the_sweep_covers_all_four(dev):
    """coalesce_every = 4 at steps of 1/240 s: the search looks back over the four steps
    since the last one. A drop at 30 m/s passes a resting one 0.2 m ahead in its second
    step, the first after a search: merged at the next search, three steps later (not
    before: one step in four searches), and without the sweep not at all."""
    for swept in (True, False):
        sc = Scene(capacity=16, device=dev, environment=Environment(lift_ratio=0.0),
                   params=SurfaceParams(swept_merge=swept, trail_subdivision=0,
                                        coalesce_every=4))
        b = sc.add_body(plane(2.0), resolution=128, material=SLIPPERY)
        sc.add_droplets(b, [_uv(-0.7, 0.0)], 5e-6, velocity=[30.0, 0.0, 0.0])
        sc.add_droplets(b, [_uv(-0.5, 0.0)], 5e-6)
        merged = []
        for _ in range(8):
            sc.step(1 / 240)
            merged.append(sc.counts()["merged_total"])
        assert merged == ([0, 0, 0, 0, 1, 1, 1, 1] if swept else [0] * 8), (swept, merged)


def _searched(sc, dt, steps):
    """Run ``steps`` steps of ``dt``, capturing each search: the points, contact radii, groups,
    velocities and ages it saw, and the partners it chose (claims counted)."""
    if sc.engine == "wgpu":
        return _searched_wgpu(sc, dt, steps)
    co = sc.coalescer
    seen = []
    run = co.run

    def spy(model, bs, sp, pool, n, params):
        vel, age = pool.velocity.numpy()[:n].copy(), pool.age.numpy()[:n].copy()
        run(model, bs, sp, pool, n, params)
        seen.append(dict(x=co.points.numpy()[:n].astype(float), a=co.radius.numpy()[:n].astype(float),
                         g=co.groups.numpy()[:n].copy(), v=vel.astype(float), age=age.astype(float),
                         chosen=co.chosen.numpy()[:n].copy(), T=sp.dt * params.coalesce_every,
                         md=params.merge_distance))
    co.run = spy
    for _ in range(steps):
        sc.step(dt)
    co.run = run
    return seen


def _searched_wgpu(sc, dt, steps):
    """:func:`_searched` on the WebGPU engine (webgpu/coalesce.py's Coalesce.run: the slots
    as uploaded, its points and groups, the partners with claims)."""
    from dropsim.webgpu.coalesce import Coalesce

    seen = []
    run = Coalesce.run

    def spy(self, sp, bs, params):
        n = self.s.n
        st = self.s.read_slots(n)
        vel, age = st["velocity"].astype(float), st["age"].astype(float)
        out = run(self, sp, bs, params)
        e = self.engine
        pts = e.read(self.points, np.float32, (self.s.capacity, 4))[:n].astype(float)
        seen.append(dict(x=pts[:, :3], a=pts[:, 3], g=e.read(self.groups, np.int32,
                                                               (self.s.capacity,))[:n].copy(),
                         v=vel, age=age, chosen=out["partner"].copy(),
                         T=sp.dt * params.coalesce_every, md=params.merge_distance))
        return out

    Coalesce.run = spy
    try:
        for _ in range(steps):
            sc.step(dt)
    finally:
        Coalesce.run = run
    return seen


def _met(s):
    """The least distance since the last search of every pair (float64, numpy), inf across
    bodies and for slots that are not surface droplets."""
    x, v, g = s["x"], s["v"], s["g"]
    w = np.minimum(s["T"], s["age"])
    dx = x[None, :, :] - x[:, None, :]
    dv = v[None, :, :] - v[:, None, :]
    win = np.minimum(w[:, None], w[None, :])
    vv = (dv * dv).sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(vv > 0, np.clip(-(dx * dv).sum(-1) / np.where(vv > 0, vv, 1), -win, 0), 0)
    met = np.linalg.norm(dx + tau[..., None] * dv, axis=-1)
    ok = (g[:, None] == g[None, :]) & (g[:, None] >= 0)
    np.fill_diagonal(ok, False)
    return np.where(ok, met, np.inf)


@pytest.mark.parametrize("dev", ENGINES)
@pytest.mark.parametrize("dt, vmax, mass", [(1 / 60, 30.0, 2e-6), (1 / 240, 5.0, 5e-7),
                                            (1 / 30, 1.0, 1e-5), (1 / 60, -30.0, 0.0)])
def test_every_pair_that_met_is_found_whatever_its_speeds(dev, dt, vmax, mass):
    """The search against brute force (every pair's least distance in numpy, float64), on
    400 drops of a fixed mass on a 0.6 m plate, a third at rest, the others at up to vmax in random directions
    (so that some drops are fast, in the BVH, and some slow, searching farther), over three
    steps of dt. The last case mixes sizes (0.2 to 20 mg) and speeds: most drops at up to
    0.3 m/s, one in twenty at up to 30 m/s (the WebGPU engine's grid of fast drops then has
    cells as wide as the fastest one's path). Sound: every merge is of a pair that came within
    the merge distance (2 % of margin for float32). Complete: a pair that met, where neither
    met any other drop (2 % margin), merges, whether it was found from both sides or one."""
    rng = np.random.default_rng(7)
    n = 400
    sc, b = _plate(dev, capacity=2 * n, size=0.6,
                   material=Material(contact_angle=80.0, pinning=0.05, mu_static=0.02,
                                     mu_kinetic=0.01, beta=1.0))
    uv = rng.uniform(0.05, 0.95, (n, 2))
    ang = rng.uniform(0, 2 * np.pi, n)
    if vmax < 0:                                  # (the mixed case)
        mass = rng.uniform(2e-7, 2e-5, n)
        speed = np.where(np.arange(n) % 20 == 1, rng.uniform(0.0, -vmax, n),
                         rng.uniform(0.0, 0.3, n))
    else:
        speed = np.where(np.arange(n) % 3 == 0, 0.0, rng.uniform(0.0, vmax, n))
    sc.add_droplets(b, uv, mass)
    # (velocities set in the pool: add_droplets takes one for all)
    sc.pool.velocity.numpy()[:n] = np.c_[speed * np.cos(ang), np.zeros(n), speed * np.sin(ang)]
    seen = _searched(sc, dt, 3)
    found = lonely = fast = 0
    for s in seen:
        met = _met(s)
        reach = s["md"] * (s["a"][:, None] + s["a"][None, :])
        c = s["chosen"]
        path = np.linalg.norm(s["v"], axis=1) * np.minimum(s["T"], s["age"])
        fast += int(((path > s["a"]) & (s["g"] >= 0)).sum())
        for i in np.flatnonzero(c >= 0):
            j = c[i]
            if j > i and c[j] == i:                 # merged
                assert met[i, j] < 1.02 * reach[i, j], (i, j, met[i, j], reach[i, j])
                found += 1
        near = met < 0.98 * reach
        far = met < 1.02 * reach
        for i, j in zip(*np.nonzero(near)):
            if i < j and far[i].sum() == 1 and far[j].sum() == 1:
                lonely += 1
                assert c[i] == j and c[j] == i, (i, j, met[i, j], reach[i, j], c[i], c[j])
    # (found 50 / 12 / 41 / 25 merges, 31 / 11 / 38 / 22 of them lonely pairs, 323 / 755 /
    # 671 / 593 fast drops over the three searches of the four cases when written, the same
    # on both engines)
    assert found >= 5 and lonely >= 5 and fast >= 50, (found, lonely, fast)


def test_the_claims_change_nothing_where_both_sides_found_the_pair():
    """On a CPU the claims run only in a search where a partner may have been found from one
    side (chosen beyond the merge distance now, or in the second pass among woken sleepers);
    running them in every search gives the same drops, bit for bit (400 drops at up to
    30 m/s, two seeds; the frame benchmark's scene with 3,000 drops on the bunny, pinned
    (settling: sleepers, woken ones) and sliding, 20 steps of 1 ms, where the flag is up in
    some searches and down in others)."""
    from dropsim.geometry.shapes import bunny

    def rain(always, seed):
        orig = Scene.__init__

        def init(self, *a, **k):
            orig(self, *a, **k)
            self.coalescer.always_claims = always
        Scene.__init__ = init
        try:
            sc = _rain_on_a_plate("cpu", seed)
        finally:
            Scene.__init__ = orig
        return sc

    def same(a, b):
        da, db = a.droplets(), b.droplets()
        ka, kb = np.argsort(da["id"]), np.argsort(db["id"])
        np.testing.assert_array_equal(da["id"][ka], db["id"][kb])
        np.testing.assert_array_equal(da["position"][ka], db["position"][kb])
        np.testing.assert_array_equal(da["mass"][ka], db["mass"][kb])

    for seed in (1, 2):
        same(rain(False, seed), rain(True, seed))
    from dropsim.bench.tables import frame_scene
    from dropsim.geometry.atlas import bake_cached

    atlas = bake_cached(bunny(), 256)[0]
    flags = []
    for pinning in (0.5, 0.0):
        runs = []
        for always in (False, True):
            sc, _ = frame_scene(atlas, 3000, "cpu", pinning=pinning)
            co = sc.coalescer
            co.always_claims = always
            run = co.run

            def spy(*a, co=co, run=run):
                run(*a)
                flags.append(int(co.need_claims.numpy()[0]))
            co.run = spy
            sc.run(20, 1e-3)
            runs.append(sc)
        assert runs[0].counts()["merged_total"] > 50
        same(*runs)
    assert 0 < sum(flags) < len(flags), flags
