"""The built-in windshield: driving through rain with two wipers, and the road the renderer
moves under the car."""

import math

import numpy as np
import pytest

from dropsim.io.builtins import WINDSHIELD_RAKE, windshield_scene
from dropsim.io.scenefile import build_scene
from dropsim.physics.pool import SURFACE, TRAIL
from dropsim.wipers import wiper_angle


@pytest.mark.slow
def test_driving_through_rain_the_drops_run_up_the_glass_and_the_wipers_clear_it():
    """The windshield scene (30 fps, 17 substeps), 0.3 s of rain, then the wipers' first
    stroke out: the rain lands on the glass (the air meets it at 25 m/s), the drops that move
    on it move up the slope (the air's boundary layer drags them harder than gravity pulls),
    the sectors the blades swept hold at most 15 % of the water they hold after the same
    drive without wipers, and the mass budget balances."""
    import dataclasses

    spec = windshield_scene(0.6, 30.0, 128)
    # (0.3 s of rain, then the first stroke: what the blades meet is what had landed)
    spec = dataclasses.replace(spec, wipers=[{**w, "start": 0.3} for w in spec.wipers],
                               emitters=[(k, {**kw, "stop": 0.3}) for k, kw in spec.emitters])
    sc = build_scene(spec)
    w0 = sc.wipers[0].wiper
    t_out = 0.3 + w0.period / 2                      # the blades at the end of the way out
    steps = int(round(t_out * 30 * spec.substeps))
    sc.run(steps, spec.dt)
    assert abs(math.degrees(wiper_angle(w0, sc.time)) - w0.sweep) < 2.0   # at the way out's end
    c = sc.counts()
    assert c["attached_total"] > 300, c
    d = sc.droplets()
    glass = (d["phase"] == SURFACE) & (d["body"] == 0)
    # up the glass in the world: the object +z turned by the rake
    a = math.radians(WINDSHIELD_RAKE)
    up = np.array([0.0, -math.sin(a), math.cos(a)])
    v = d["world_velocity"][glass & ((d["flags"] & TRAIL) == 0)]
    moving = np.linalg.norm(v, axis=1) > 0.02
    assert moving.sum() > 20
    assert np.mean(v[moving] @ up > 0) > 0.8, np.mean(v[moving] @ up > 0)
    # the water in the sectors the blades swept (away from their ends), against the same
    # drive without wipers (the same rain: the scene's seed)
    dry = build_scene(dataclasses.replace(spec, wipers=[]))
    dry.run(steps, spec.dt)

    def in_sectors(d):
        on = (d["phase"] == SURFACE) & (d["body"] == 0)
        P = d["position"][on].astype(float)
        sel = np.zeros(len(P), bool)
        for bw in sc.wipers:
            w = bw.wiper
            rel = P - np.asarray(w.pivot)
            ra = rel - np.outer(rel @ bw.axis, bw.axis)
            r = np.linalg.norm(ra, axis=1)
            ang = np.degrees(np.arctan2(ra @ bw.e2, ra @ bw.e1)) * np.sign(w.sweep)
            lo, hi = w.radii
            sel |= (r > lo + 0.02) & (r < hi - 0.02) & (ang > 10) & (ang < abs(w.sweep) - 15)
        return d["mass"][on][sel].sum()
    wiped, unwiped = in_sectors(d), in_sectors(dry.droplets())
    # (<= 15 %: drops the air runs up the glass come into a sector after its blade passed)
    assert unwiped > 0 and wiped <= 0.15 * unwiped, (wiped, unwiped)
    mb = sc.mass_budget()
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * mb["added"]


def test_the_road_moves_under_the_car_and_the_sky_stays():
    """The road stage: its lane markings are on the road (bright texels below the horizon),
    a scroll of 6 m moves them (the road's pixels change) and leaves the sky as it was."""
    from dropsim.render.cameras import road_stage, windshield_camera
    from dropsim.render.gl import RenderError, Renderer

    try:
        r = Renderer(320, 180, samples=1)
    except RenderError as exc:
        pytest.skip(f"no EGL here: {exc}")
    cam = windshield_camera(320, 180)
    stage = road_stage()
    r.stage = stage(0.0)
    a = r.render(cam, []).astype(float)
    r.stage = stage(6.0 / 25.0)                  # 6 m on at 25 m/s: half a dash period
    b = r.render(cam, []).astype(float)
    diff = np.abs(a - b).max(axis=2)
    rows = np.flatnonzero(diff.max(axis=1) > 30)
    assert len(rows) > 10 and rows.min() > 70     # only below the horizon (the road)
    assert diff[:60].max() == 0                   # the sky and the trees are still
    road = a[120:, :, :].mean(axis=2)
    assert (road > 150).mean() > 0.002            # white paint on the dark asphalt
    assert np.median(road) < 110


@pytest.mark.parametrize("crosswind", [0.0, 3.0])
def test_on_the_side_window_the_air_drives_the_drops_back_along_the_glass(crosswind):
    """The built-in side window (upright, its top leaning 15 degrees in), 25 m/s along it
    and a crosswind of 0 or 3 m/s onto it, 0.6 s of rain: the rain lands on it, and at
    least 80 % of the drops that move run rearwards (+z, the air's way) faster than they
    run down (gravity pulls them down the pane, the boundary layer's drag back along it,
    and the drag wins); the mass budget balances."""
    from dropsim.io.builtins import side_window_scene

    spec = side_window_scene(0.6, 30.0, 128, crosswind=crosswind)
    sc = build_scene(spec)
    sc.run(int(round(0.6 * 30 * spec.substeps)), spec.dt)
    assert sc.counts()["attached_total"] > 30, sc.counts()
    d = sc.droplets()
    on = (d["phase"] == SURFACE) & ((d["flags"] & TRAIL) == 0)
    v = d["world_velocity"][on]
    moving = np.linalg.norm(v, axis=1) > 0.02
    assert moving.sum() > 10
    back = v[moving][:, 2] > np.abs(v[moving][:, 1])
    assert back.mean() >= 0.8, back.mean()
    mb = sc.mass_budget()
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * mb["added"]


def test_the_side_window_camera_looks_at_the_outside_of_the_glass():
    """The gallery's side-window camera stands outside the glass (on its outward normal's
    side), 0.2-0.5 m off it, looking at the pane: its centre is within 10 degrees of the
    view's axis."""
    from dropsim.io.builtins import SIDE_WINDOW_CENTRE, SIDE_WINDOW_LEAN
    from dropsim.render.cameras import side_window_camera

    cam = side_window_camera(640, 360)
    c = np.asarray(SIDE_WINDOW_CENTRE)
    lean = math.radians(SIDE_WINDOW_LEAN)
    n = np.array([-math.cos(lean), math.sin(lean), 0.0])
    eye, target = np.asarray(cam.eye), np.asarray(cam.target)
    off = (eye - c) @ n
    assert 0.2 < off < 0.5
    axis = (target - eye) / np.linalg.norm(target - eye)
    to_c = (c - eye) / np.linalg.norm(c - eye)
    assert math.degrees(math.acos(np.clip(axis @ to_c, -1, 1))) < 10.0
