"""Frame timing (fps exact, dt derived), the kill plane's default, and rain under wind (the
warning, aim = "upwind")."""

import math
import warnings

import numpy as np
import pytest

from dropsim.emitters import AimWarning, Rain
from dropsim.geometry.transforms import Spin, rigid
from dropsim.io.scenefile import SceneError, SceneWarning, build_scene, parse_scene
from dropsim.params import Environment, ParameterError, Simulation
from dropsim.physics.air import terminal_velocity
from dropsim.scene import Scene
from conftest import baked


def _timing(sim):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s = parse_scene({"simulation": sim})
    return (s.dt, s.substeps, s.fps), [w for w in caught if issubclass(w.category, SceneWarning)]


@pytest.mark.parametrize("fps,sub", [(30, 33), (24, 10), (60, 1), (25, 7), (29.97, 40)])
def test_fps_and_substeps_give_dt_exactly(fps, sub):
    (dt, s, f), warned = _timing({"fps": fps, "substeps": sub})
    assert (s, f) == (sub, fps) and not warned
    assert dt == 1.0 / (fps * sub)
    assert abs(dt * s * f - 1.0) < 1e-15                     # frames exactly 1/fps apart


@pytest.mark.parametrize("fps,dt", [(30, 1e-3), (24, 5e-4), (60, 1 / 60), (50, 3e-3)])
def test_fps_with_a_largest_step_derives_substeps(fps, dt):
    (d, s, f), _ = _timing({"fps": fps, "dt": dt})
    assert f == fps and d <= dt * (1 + 1e-12)
    assert s == math.ceil(1 / (fps * dt) - 1e-9) and d == 1.0 / (fps * s)


def test_defaults_are_30_fps_and_at_most_a_millisecond():
    (dt, s, f), _ = _timing({})
    assert f == 30.0 and s == 34 and dt == 1 / 1020
    assert Simulation().timing() == (dt, s, f)


def test_dt_and_substeps_without_fps_keep_their_frame_and_warn_when_not_whole():
    (dt, s, f), warned = _timing({"dt": 0.001, "substeps": 33})
    assert (dt, s) == (0.001, 33) and abs(f - 1000 / 33) < 1e-12
    assert warned and "30.303" in str(warned[0].message) and "fps = 30" in str(warned[0].message)
    (_, _, f), warned = _timing({"dt": 0.002, "substeps": 1})
    assert f == 500.0 and not warned


def test_inconsistent_or_impossible_timing_is_refused():
    with pytest.raises(SceneError, match="disagree"):
        parse_scene({"simulation": {"fps": 30, "substeps": 33, "dt": 0.001}})
    parse_scene({"simulation": {"fps": 25, "substeps": 40, "dt": 0.001}})  # agree: fine
    with pytest.raises(SceneError, match="fps"):
        parse_scene({"simulation": {"fps": 0}})
    with pytest.raises(SceneError, match="steps must be in"):
        parse_scene({"simulation": {"fps": 1000, "substeps": 100000}})
    with pytest.raises(SceneError, match="steps must be in"):
        parse_scene({"simulation": {"fps": 1, "substeps": 1}})
    with pytest.raises(ParameterError):
        Simulation(fps=float("nan"))
    with pytest.raises(SceneError, match="steps a frame"):
        parse_scene({"simulation": {"fps": 1e-300}})       # would take 1e303 steps a frame


# ---------------------------------------------------------------------- kill plane
def _scene(transform, kill=None):
    _, a = baked("plane", 64)
    sc = Scene(capacity=16, environment=Environment(kill_plane=kill))
    sc.add_body(a, transform=transform)
    return sc


def test_kill_plane_defaults_to_just_below_the_lowest_body():
    sc = _scene(rigid((0, 1.0, 0), (30, 0, 0)))               # a 1 m plane tilted 30 deg
    lo = 1.0 - 0.5 * math.sin(math.radians(30))
    hi = 1.0 + 0.5 * math.sin(math.radians(30))
    assert sc.bodies_height_range() == pytest.approx((lo, hi), abs=1e-9)
    assert sc.kill_height() == pytest.approx(lo - 0.05 * (hi - lo), abs=1e-9)
    flat = _scene(rigid((0, 2.0, 0), (0, 0, 0)))
    assert flat.kill_height() == pytest.approx(2.0 - 0.01)  # at least 1 cm below
    assert _scene(rigid((0, 2.0, 0), (0, 0, 0)), kill=-3.0).kill_height() == -3.0
    spin = _scene(Spin((0, 0, 2.0), (0, 1.0, 0), (0, 0, 0)))  # turns: its bounding sphere
    assert spin.kill_height() < 1.0 - 0.7
    assert Scene(capacity=4).kill_height() == -10.0


def test_air_droplets_below_the_default_kill_plane_go_to_the_ground():
    sc = _scene(rigid((0, 1.0, 0), (0, 0, 0)))
    sc.add_air_droplets(np.array([[3.0, 1.2, 0.0]]), np.zeros((1, 3)), np.array([1e-6]))
    for _ in range(400):
        sc.step(1e-3)
    mb = sc.mass_budget()
    assert mb["lost"] == pytest.approx(1e-6) and mb["air"] == 0


# ---------------------------------------------------------------------- rain under wind
PANE = {
    "simulation": {"fps": 30, "substeps": 33, "frames": 15, "seed": 1, "capacity": 30000},
    "environment": {"wind": [0.0, 0.0, -3.0]},
    "bodies": [{"name": "pane", "mesh": "builtin:plane", "scale": 0.5, "rotate": [60, 0, 0],
                "resolution": 64}],
    "emitters": [{"type": "rain", "intensity": 30.0, "height": 0.6, "size": [0.5, 0.5]}],
}


def _pane(aim=None, wind=None, d=None):
    import copy

    data = copy.deepcopy(PANE)
    if aim:
        data["emitters"][0]["aim"] = aim
    if wind is not None:
        data["environment"]["wind"] = wind
    if d:
        data["emitters"][0].update(d_min=d, d_max=d * 1.001)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = build_scene(parse_scene(data))
    return sc, [w for w in caught if issubclass(w.category, AimWarning)]


@pytest.mark.parametrize("d", [1e-3, 2.5e-3])
@pytest.mark.parametrize("wind", [[0.0, 0.0, -3.0], [2.0, 0.0, -2.0]])
def test_drift_is_the_wind_times_the_fall_time(d, wind):
    sc, _ = _pane(wind=wind, d=d)
    rain = sc.emitters[0]
    lo, hi = sc.bodies_height_range()
    vt = float(terminal_velocity(np.array([d]))[0])
    dxz, t = rain.drift(sc)
    assert t == pytest.approx((0.6 - 0.5 * (lo + hi)) / vt, rel=2e-3)
    np.testing.assert_allclose(dxz, np.array(wind)[[0, 2]] * t, rtol=2e-3)


@pytest.mark.slow
def test_rain_the_wind_carries_off_warns_and_upwind_aim_lands_it():
    sc, warned = _pane()
    assert warned and 'aim = "upwind"' in str(warned[0].message)
    calm = sc.emitters[0].hit_fraction(sc, wind=False)
    windy = sc.emitters[0].hit_fraction(sc, wind=True)
    up, warned_up = _pane(aim="upwind")
    aimed = up.emitters[0].hit_fraction(up, wind=True)
    assert not warned_up and windy < 0.5 * calm and aimed > 0.8 * calm
    # and in the simulation: several times more drops land on the pane when aimed (small
    # drops fall slowly and drift most; large ones land either way, so by mass less)
    landed, mass = [], []
    for s in (sc, up):
        for _ in s.run_frames(15, 1 / 990, 33):
            pass
        landed.append(s.counts()["attached_total"])
        mass.append(s.mass_budget()["attached_mass"])
    assert landed[1] > 2.5 * landed[0] > 0 and mass[1] > 1.3 * mass[0]


def test_rain_that_cannot_reach_any_body_warns():
    import copy

    data = copy.deepcopy(PANE)
    data["bodies"][0]["rotate"] = [90, 0, 0]                 # upright, edge-on to the rain
    data["environment"]["wind"] = [3.0, 0.0, 0.0]            # blowing along it
    with pytest.warns(AimWarning, match="no drop falls onto a body"):
        build_scene(parse_scene(data))
    # a calm scene over a flat plate does not warn
    data["bodies"][0]["rotate"] = [0, 0, 0]
    data["environment"]["wind"] = [0.0, 0.0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", AimWarning)
        build_scene(parse_scene(data))


def test_aim_is_a_checked_choice():
    with pytest.raises(ParameterError, match="aim"):
        Rain(aim="downwind")
    data = dict(PANE, emitters=[{"type": "rain", "aim": 3}])
    with pytest.raises(SceneError, match="aim"):
        parse_scene(data)


@pytest.mark.slow
@pytest.mark.parametrize("wind", [[3.0, 0.0, 0.0], [-2.0, 0.0, 4.0]])
def test_upwind_aim_lands_the_rain_where_it_would_land_without_wind(wind):
    """On a flat plate, rain aimed upwind lands around its centre under any wind (each drop
    starts upwind by its own drift); aimed at the centre, it lands a drift downwind."""
    def landed(aim, w):
        data = {"simulation": {"fps": 30, "substeps": 20, "capacity": 20000, "seed": 4},
                "environment": {"wind": w},
                "bodies": [{"name": "plate", "mesh": "builtin:plane", "scale": 2.0,
                            "resolution": 64, "material": {"pinning": 5.0, "mu_kinetic": 10.0,
                                                           "beta": 1000.0}}],
                "emitters": [{"type": "rain", "intensity": 1000.0, "height": 0.6,
                              "size": [0.1, 0.1], "center": [0.2, -0.1], "aim": aim,
                              "d_min": 0.5e-3, "d_max": 2.5e-3, "stop": 0.4}]}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AimWarning)
            sc = build_scene(parse_scene(data))
        for _ in sc.run_frames(21, 1 / 600, 20):
            pass
        d = sc.droplets()
        on = d["phase"] == 1
        assert on.sum() > 30 and sc.counts()["air"] == 0
        return np.average(d["world"][on][:, [0, 2]], axis=0, weights=d["mass"][on])

    calm = landed("center", [0.0, 0.0, 0.0])
    np.testing.assert_allclose(calm, [0.2, -0.1], atol=0.01)
    np.testing.assert_allclose(landed("upwind", wind), calm, atol=0.012)
    off = landed("center", wind) - calm
    assert np.dot(off, np.array(wind)[[0, 2]]) > 0.05       # blown downwind without aim
