"""Wipers: one stroke clears its swept area (>= 90 % of the water there), the water is all in
the mass budget (pushed, shed at the stroke's ends, or left as film), drops outside the sweep
are untouched, the wetness the blade passes is cleared to its faint streaks, and a wiper is
read from a scene file with every bad value named."""

import math

import numpy as np
import pytest

from dropsim.maps.painter import Painter
from dropsim.params import Material, ParameterError, SurfaceParams
from dropsim.physics.pool import SURFACE
from dropsim.scene import Scene
from dropsim.wipers import Wiper, wiper_angle
from conftest import baked


def rot_x(deg):
    a = math.radians(deg)
    T = np.eye(4)
    T[1:3, 1:3] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return T


def pane(tilt=0.0, n=4000, seed=1, material=None, coalescence=True):
    """A 1 m plate (normal +y in object space; tilt about x, degrees) strewn with n drops."""
    _, atlas = baked("plane", 256, size=1.0, n=8)
    sc = Scene(capacity=20000, seed=seed, device="cpu",
               params=SurfaceParams(coalescence=coalescence, trail_subdivision=0))
    b = sc.add_body(atlas, transform=rot_x(tilt),
                    material=material or Material(pinning=1.0, mu_static=0.3))
    sc.scatter(b, n, lambda rng, k: rng.uniform(1e-7, 4e-6, k))
    return sc, b


def polar(w, pos):
    """(radius, angle from rest in degrees) of object-space points about the wiper's pivot
    (axis +y, rest +x: the angle turns from +x towards -z)."""
    rel = np.asarray(pos, float) - np.asarray(w.pivot)
    return np.hypot(rel[:, 0], rel[:, 2]), np.degrees(np.arctan2(-rel[:, 2], rel[:, 0]))


WIPER = dict(body=0, pivot=(0.0, 0.0, 0.45), rest=(1.0, 0.0, 0.0), arm=0.28, blade=0.3,
             period=1.0)


@pytest.mark.parametrize("tilt,sweep", [(0.0, 150.0), (-70.0, 120.0), (-90.0, -100.0)])
def test_one_stroke_clears_its_sweep_and_keeps_every_kilogram(tilt, sweep):
    """Level, raked 70 degrees and vertical panes, strokes both ways: after the blade's way
    out, the sector it swept (away from the stroke's ends, where the water it gathered is
    shed) holds <= 10 % of the water it had; the mass budget balances to 1e-12 with the film
    the blade left > 0; on the level pane every drop outside the blade's radii is where the
    physics alone puts it (the same run without the wiper; on a tilted pane the beads shed
    at the ends slide down through the others)."""
    w = Wiper(sweep=sweep, **{**WIPER, "pivot": (0.0, 0.0, math.copysign(0.45, sweep))})
    lo, hi = w.radii
    runs = {}
    held = Material(pinning=5.0, mu_static=0.5)       # (held on the tilted panes)
    for wiped in (True, False):
        sc, b = pane(tilt, material=held)
        if wiped:
            sc.add_wiper(w)
        d0 = sc.pool.numpy(live_only=True)
        sc.run(500, 1e-3)                       # half the period: the way out
        runs[wiped] = (sc, d0, sc.pool.numpy(live_only=True))
    sc, d0, d1 = runs[True]
    assert abs(math.degrees(wiper_angle(w, sc.time)) - sweep) < 1e-6

    def sector(d):
        r, a = polar(w, d["position"])
        a = a * np.sign(sweep)
        return (d["phase"] == SURFACE) & (r > lo + 0.01) & (r < hi - 0.01) & \
            (a > 10.0) & (a < abs(sweep) - 10.0)
    before = d0["mass"][sector(d0)].sum()
    after = d1["mass"][sector(d1)].sum()
    assert before > 1e-4 and after <= 0.1 * before, (before, after)
    mb = sc.mass_budget()
    assert abs(mb["total"] - mb["added"]) <= 1e-12 * mb["added"] and mb["film"] > 0
    if tilt != 0.0:
        return
    # on the level pane, outside the blade's radii: exactly as without it (by id)
    sc2, _, e1 = runs[False]
    r1, _ = polar(w, d1["position"])
    out = (d1["phase"] == SURFACE) & ((r1 < lo - 0.02) | (r1 > hi + 0.02))
    ids = d1["id"][out]
    k2 = {i: j for j, i in enumerate(e1["id"])}
    j = np.array([k2[i] for i in ids if i in k2])
    assert len(j) > 200 and len(j) == out.sum()
    np.testing.assert_array_equal(d1["position"][out], e1["position"][j])
    np.testing.assert_array_equal(d1["mass"][out], e1["mass"][j])


def test_the_water_gathers_at_the_blade_and_is_shed_at_the_stroke_s_end():
    """The water the blade meets goes where the blade goes: a quarter of the way out, the
    swept drops sit at the blade (within 2 degrees ahead of it); at the end of the way out the
    sector's water lies in a band at the stroke's end, beads merged from many drops (fewer
    drops there than were swept)."""
    w = Wiper(sweep=150.0, **WIPER)
    lo, hi = w.radii
    sc, b = pane(0.0)
    sc.add_wiper(w)
    d0 = sc.pool.numpy(live_only=True)
    r0, a0 = polar(w, d0["position"])
    # (away from the blade's tips, where a drop that strays past the end is let go)
    swept0 = (r0 > lo + 0.005) & (r0 < hi - 0.005) & (a0 > 1.0) & (a0 < 149.0)
    sc.run(250, 1e-3)
    blade = math.degrees(wiper_angle(w, sc.time))
    d = sc.pool.numpy(live_only=True)
    r, a = polar(w, d["position"])
    moved = {i for i in d0["id"][swept0 & (a0 < blade - 2.0)]}
    sel = np.isin(d["id"], list(moved)) & (d["phase"] == SURFACE)
    assert sel.sum() > 50 and (a[sel] > blade - 0.5).all() and (a[sel] < blade + 2.0).all()
    sc.run(250, 1e-3)
    d = sc.pool.numpy(live_only=True)
    r, a = polar(w, d["position"])
    # (a bead sits ahead of the blade by its own contact radius: up to 25 degrees here)
    band = (d["phase"] == SURFACE) & (r > lo - 0.02) & (r < hi + 0.02) & (a > 145.0) & \
        (a < 175.0)
    assert d["mass"][band].sum() > 0.9 * d0["mass"][swept0].sum() - 1e-9
    assert band.sum() < 0.5 * swept0.sum()            # merged into beads


def test_the_blade_clears_the_wetness_it_passes_down_to_faint_streaks():
    """The painter of a body with a wiper: after a frame in which the blade swept half its
    sector, the wetness there is at most the streaks' level (and not all zero: streaks), and
    unchanged where it has not passed yet."""
    w = Wiper(sweep=150.0, streaks=0.12, **WIPER)
    sc, b = pane(0.0, n=6000)
    sc.add_wiper(w)
    p = Painter.for_body(sc, b)
    p.wetness = np.ones_like(p.wetness)                  # wet all over, as after rain
    sc.run(500, 1e-3)
    fm = p.paint(0.5, frame_time=sc.time)
    a = b.atlas
    r, ang = polar(w, a.position.reshape(-1, 3))
    wet = fm.wetness.reshape(-1)
    on = a.mask.reshape(-1)
    lo, hi = w.radii
    # away from the drops gathered at the end, and from the gutter
    passed = on & (r > lo + 0.01) & (r < hi - 0.01) & (ang > 5) & (ang < 140)
    assert passed.sum() > 1000
    cov = fm.coverage.reshape(-1) > 0
    assert wet[passed & ~cov].max() <= 0.12 + 1e-6 and wet[passed & ~cov].max() > 0.0
    beyond = on & (r > hi + 0.01)
    assert np.all(wet[beyond] >= 0.5 ** 0.25 - 1e-6)   # only aged (half-life 2 s, 0.5 s)
    with pytest.raises(ValueError, match="never meets the body"):
        sc.add_wiper(Wiper(body=0, pivot=(0.0, 0.0, 5.0), arm=0.5, blade=0.5))


def test_a_wiper_from_a_scene_file_and_the_values_it_refuses(tmp_path):
    import tomllib

    from dropsim.io.scenefile import SceneError, build_scene, parse_scene

    def parse(text):
        return parse_scene(tomllib.loads(text), tmp_path)

    base = ('name = "w"\n[[bodies]]\nname = "glass"\nmesh = "builtin:plane"\n'
            'resolution = 32\n')
    spec = parse(base + '[[wipers]]\nbody = "glass"\npivot = [0.0, 0.0, 0.45]\narm = 0.3\n'
                        'blade = 0.3\nsweep = 100\nperiod = 1.5\npause = 0.5\n')
    sc = build_scene(spec)
    (bw,), = [sc.wipers]
    assert bw.wiper.period == 1.5 and bw.wiper.pause == 0.5
    np.testing.assert_allclose(bw.axis, [0.0, 1.0, 0.0], atol=1e-6)   # the plate's normal
    # rest between strokes: the blade is back at rest for the pause, then goes again
    t = np.array([0.0, 0.75, 1.5, 1.8, 2.0, 2.75])
    np.testing.assert_allclose(np.degrees(wiper_angle(bw.wiper, t)),
                               [0.0, 100.0, 0.0, 0.0, 0.0, 100.0], atol=1e-9)
    for bad, match in [('body = "door"', r"wipers\[0\].body='door': no such body"),
                       ("sweep = 0", "sweep=0: must not be 0"),
                       ("blade = 2.0\narm = 0.5", "blade=2.0: must be at most 2 arm"),
                       ("period = -1", "period=-1"),
                       ("rest = [0.0, 1.0, 0.0]", "rest=.*lies along the axis"),
                       ("axis = [0.0, 0.0, 0.0]", "axis=.*must be a direction"),
                       ("pivot = [0.0, 9.0, 0.0]", "never meets the body"),
                       ("arm = nan", "arm=nan"), ("wiper_speed = 2", "unknown key")]:
        with pytest.raises((SceneError, ParameterError), match=match):
            text = base + "[[wipers]]\n" + ("" if "body" in bad else "body = 0\n") + bad + "\n"
            build_scene(parse(text))


@pytest.mark.slow
@pytest.mark.parametrize("case", ["sector", "over the edge", "over the edge, waving"])
def test_the_wipers_on_the_webgpu_engine_are_the_warp_engines(case):
    """The same pane and wiper on both engines (the WebGPU engine's blade in wipe.wgsl on its
    own slots): the sector is cleared on both, and they agree drop for drop (the same ones
    left, the same ones shed into the air, each within 1e-5 m of the other: the engines'
    float32 round differently) and on the film the blade left (1e-5 of it: the sum of many
    float32 paths; measured 6e-6 over the edge, 1e-7 in the sector). "over the edge":
    a blade that reaches past a 0.6 m pane's sides pushes drops off it, and they fly;
    "waving": the pane deforms too (a travelling wave, all of it deformation), so the blade
    walks the surface as it is each step and a shed drop leaves with the surface's own
    velocity as well (wipe.wgsl reads the corners' motion)."""
    from dropsim.webgpu import engine
    from dropsim.webgpu.engine import EngineError

    try:
        engine()
    except EngineError as exc:
        pytest.skip(f"no WebGPU adapter here: {exc}")
    if case == "sector":
        _, atlas = baked("plane", 128, size=1.0, n=8)
        w = Wiper(sweep=150.0, **WIPER)
    else:
        _, atlas = baked("plane", 128, size=0.6, n=8)
        w = Wiper(body=0, pivot=(0.0, 0.0, 0.0), rest=(1.0, 0.0, 0.0), arm=0.3, blade=0.3,
                  period=1.0, sweep=150.0)
    lo, hi = w.radii
    got = {}
    for dev in ("cpu", "wgpu"):
        sc = Scene(capacity=5000, seed=1, device=dev, params=SurfaceParams(trail_subdivision=0))
        b = sc.add_body(atlas, material=Material(pinning=1.0, mu_static=0.3))
        sc.scatter(b, 1000, lambda rng, k: rng.uniform(1e-7, 4e-6, k))
        sc.add_wiper(w)
        if case.endswith("waving"):
            rest = b.atlas.vertices.copy()
            sc.set_deformation(b, lambda t: rest + np.c_[np.zeros(len(rest)), 0.01 * np.sin(
                8.0 * rest[:, 0] - 6.0 * t), np.zeros(len(rest))], fit_rigid=False)
        sc.run(100, 5e-3)                     # the way out
        d = sc.pool.numpy(live_only=True)
        r, a = polar(w, d["position"])
        sel = (d["phase"] == SURFACE) & (r > lo + 0.01) & (r < hi - 0.01) & (a > 10) & (a < 140)
        k = np.argsort(d["id"])
        got[dev] = (d["mass"][sel].sum(), sc.mass_budget()["film"], sc.counts(),
                    {f: d[f][k] for f in ("id", "phase", "position")})
    assert got["cpu"][0] == 0.0 and got["wgpu"][0] == 0.0
    assert got["cpu"][2] == got["wgpu"][2]
    if case.startswith("over the edge"):
        assert got["cpu"][2]["detached_total"] > 5, got["cpu"][2]
    # (on the waving pane the blade walks a surface whose rows change every step: its paths
    # are summed from more float32 steps; measured 3e-4 of the film)
    tol = 1e-3 if case.endswith("waving") else 1e-5
    assert got["cpu"][1] > 0 and abs(got["cpu"][1] - got["wgpu"][1]) <= tol * got["cpu"][1]
    dc, dw = got["cpu"][3], got["wgpu"][3]
    np.testing.assert_array_equal(dc["id"], dw["id"])
    np.testing.assert_array_equal(dc["phase"], dw["phase"])
    if case.endswith("waving"):      # (one drop in 700 a quarter of a millimetre apart)
        d = np.linalg.norm(dc["position"] - dw["position"], axis=1)
        assert (d <= 1e-5).mean() >= 0.995 and d.max() <= 1e-3, np.sort(d)[-5:]
        return
    np.testing.assert_allclose(dc["position"], dw["position"], atol=1e-5)


WIPER_SCENE = """
name = "wiped"
[simulation]
fps = 30
substeps = 10
frames = 8
seed = 4
[environment]
wind = [0.0, 0.0, 20.0]
boundary_layer = 0.02
[[bodies]]
name = "glass"
mesh = "builtin:windshield"
rotate = [-30, 0, 0]
translate = [0.0, 1.1, 0.0]
resolution = 64
[[wipers]]
body = "glass"
pivot = [0.0, -0.02, -0.4]
rest = [1.0, 0.0, 0.0]
arm = 0.47
blade = 0.56
sweep = -105
period = 0.4
pause = 0.05
[[emitters]]
type = "rain"
intensity = 60.0
height = 1.8
size = [1.8, 0.6]
aim = "upwind"
[outputs]
checkpoint_frames = 1
"""


@pytest.mark.slow
def test_a_run_with_wipers_resumed_is_byte_for_byte_the_run_that_never_stopped(tmp_path):
    """The wipers keep nothing between steps but the time: a run stopped after frame 3 and
    resumed from its checkpoint writes the same maps (the wetness the blades cleared too), air
    droplets and state as the run that went straight through its 8 frames."""
    import dataclasses
    import tomllib

    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import parse_scene

    spec = parse_scene(tomllib.loads(WIPER_SCENE), tmp_path)
    run_to_folder(spec, tmp_path / "full")
    run_to_folder(dataclasses.replace(spec, frames=3), tmp_path / "cut")
    _, man = run_to_folder(spec, tmp_path / "cut", resume=True)
    assert man["frames"] == 8
    from conftest import records

    assert records(tmp_path / "full")[-1]["mass_budget"]["film"] > 0   # the blades pushed
    names = sorted(p.name for p in (tmp_path / "full").iterdir()
                   if p.suffix in (".exr", ".png", ".npz") and p.name != "state.npz")
    assert any(n.startswith("glass_wetness") for n in names) and len(names) > 30
    for n in names:
        if n.startswith("air."):
            with np.load(tmp_path / "full" / n) as a, np.load(tmp_path / "cut" / n) as b:
                assert sorted(a.files) == sorted(b.files)
                for k in a.files:
                    np.testing.assert_array_equal(a[k], b[k], err_msg=f"{n}:{k}")
        else:
            assert (tmp_path / "full" / n).read_bytes() == (tmp_path / "cut" / n).read_bytes(), n
    with np.load(tmp_path / "full" / "state.npz") as a, \
            np.load(tmp_path / "cut" / "state.npz") as b:
        for k in a.files:
            if k.startswith("pool."):
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
