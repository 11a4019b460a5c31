"""Air flowing over the glass: drops start to run when the drag beats pinning, run the way the
air's tangential part points, and are blown off when the lift beats pressure and adhesion.

Each threshold is the force balance of the laws in ``dropsim.physics.forces`` (drag on the
cap in the boundary layer, the normal force with lift, Furmidge pinning), solved for the air
speed by bisection; the simulation must hold the drop at 0.97 of it and move it (or blow it
off) at 1.03, for two contact angles and two drop sizes."""

import math

import numpy as np
import pytest

from dropsim.params import Environment, Material, SurfaceParams, Water
from dropsim.physics import forces, shape
from dropsim.physics.pool import AIR, EV_ATTACHED, SURFACE
from dropsim.scene import Scene
from conftest import baked

G = np.array([0.0, -9.81, 0.0])
DELTA = 0.01                        # m: the boundary layer
MAT = dict(mu_kinetic=0.2, mu_static=0.3, pinning=1.0, advancing_angle=120.0,
           receding_angle=50.0, adhesion=1.0, beta=50.0)


def tilt(deg):
    """The plane (normal +y) turned about z by deg: its uphill direction and its normal."""
    a = math.radians(deg)
    T = np.eye(4)
    T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return T


def balance(U, direction, m, theta_deg, normal, mat, env, water=Water()):
    """(tangential force, pinning hold, F_N) on a drop at rest of mass m in air at U along
    ``direction`` (the laws the step uses, in numpy)."""
    th = math.radians(theta_deg)
    a = float(shape.droplet_contact_radius(m, water.density, th, "cap", 250.0))
    wind = U * np.asarray(direction, float)
    n = np.asarray(normal, float)
    drag = forces.wind_drag(a, th, n, wind, wind, water.air_density, env.drag_coefficient,
                            env.boundary_layer)
    fe = m * G + drag
    fN = float(forces.normal_force(fe, n, m, a, 0.0, 0.0, mat.adhesion, water.surface_tension)
               - forces.lift(drag, n, env.lift_ratio))
    ft = fe - np.dot(fe, n) * n
    dcos = forces.furmidge_delta_cos(mat.pinning, mat.receding_angle, mat.advancing_angle)
    hold = float(forces.pinning_hold(mat.mu_static, fN, water.surface_tension, 2 * a, dcos))
    return ft, hold, fN


def threshold(fn, lo=0.0, hi=299.0):
    """The smallest air speed at which fn(U) turns true (bisection; fn false at lo)."""
    assert not fn(lo) and fn(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if fn(mid) else (mid, hi)
    return hi


def run(U, direction, m, theta_deg, deg, env_kw, steps=60, mat=MAT):
    """The drop after ``steps`` of 1 ms at air speed U: (phase, displacement, velocity)."""
    _, atlas = baked("plane", 256, size=2.0, n=8)
    env = Environment(wind=tuple(U * np.asarray(direction, float)), **env_kw)
    sc = Scene(capacity=4, params=SurfaceParams(coalescence=False, trail_subdivision=0),
               environment=env, device="cpu")
    b = sc.add_body(atlas, transform=tilt(deg), material=Material(contact_angle=theta_deg, **mat))
    sc.add_droplets(b, [[0.5, 0.5]], m)
    x0 = sc.droplets()["world"][0].astype(float)
    sc.run(steps, 1e-3)
    d = sc.pool.numpy(live_only=True)
    return int(d["phase"][0]), d["position"][0].astype(float) - x0, d["velocity"][0]


CASES = [(theta, m) for theta in (60.0, 100.0) for m in (5e-6, 4e-5)]


@pytest.mark.parametrize("theta,m", CASES)
def test_a_drop_starts_to_run_where_the_drag_beats_pinning(theta, m):
    """On a level plate in a 1 cm boundary layer, air along +x: at rest at 0.97 of the onset
    speed, running downwind at 1.03 (along the air, not across it)."""
    env_kw = dict(boundary_layer=DELTA)
    env, mat = Environment(**env_kw), Material(contact_angle=theta, **MAT)
    n, x = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])

    def moves(U):
        ft, hold, fN = balance(U, x, m, theta, n, mat, env)
        return np.linalg.norm(ft) > hold or fN < 0
    U = threshold(moves)
    assert 2.0 < U < 60.0, U             # (the laws give a few to tens of m/s here)
    ph, dx, _ = run(0.97 * U, x, m, theta, 0.0, env_kw)
    assert ph == SURFACE and np.abs(dx).max() < 1e-7, (U, dx)
    ph, dx, _ = run(1.03 * U, x, m, theta, 0.0, env_kw)
    assert ph == SURFACE and dx[0] > 1e-5 and abs(dx[2]) < 1e-3 * dx[0], (U, dx)


@pytest.mark.parametrize("theta,m", CASES)
def test_a_drop_is_blown_off_where_the_lift_beats_pressure_and_adhesion(theta, m):
    """The same plate, pinning too strong to slide first: on the surface at 0.97 of the
    blow-off speed, in the air at 1.03 and carried downwind by it."""
    env_kw = dict(boundary_layer=DELTA, lift_ratio=1.0)
    env = Environment(**env_kw)
    strong = dict(MAT, mu_static=5.0, pinning=20.0)
    mat = Material(contact_angle=theta, **strong)
    n, x = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    U = threshold(lambda U: balance(U, x, m, theta, n, mat, env)[2] < 0)
    ft, hold, _ = balance(0.97 * U, x, m, theta, n, mat, env)
    assert np.linalg.norm(ft) < hold                      # it cannot slide first
    ph, dx, _ = run(0.97 * U, x, m, theta, 0.0, env_kw, steps=20, mat=strong)
    assert ph == SURFACE and np.abs(dx).max() < 1e-7, (U, dx)
    ph, dx, v = run(1.03 * U, x, m, theta, 0.0, env_kw, steps=20, mat=strong)
    assert ph == AIR and dx[1] > 0 and v[0] > 0.2, (U, dx, v)    # off, and going with the air
    # without lift the same air never blows it off
    ph, _, _ = run(1.03 * U, x, m, theta, 0.0, dict(boundary_layer=DELTA, lift_ratio=0.0),
                   steps=20, mat=strong)
    assert ph == SURFACE


@pytest.mark.parametrize("theta,m", [(60.0, 4e-5), (100.0, 5e-6)])
def test_air_up_a_raked_pane_runs_the_drop_up_against_gravity(theta, m):
    """A pane raked 60 degrees from level, facing the air coming at it level along -x (a
    windshield): the air's tangential part points up the glass. Below the speed where it
    beats gravity's pull and pinning the drop stays (or slides down, as without air); above
    it the drop runs up the slope."""
    env_kw = dict(boundary_layer=DELTA, lift_ratio=0.0)
    env, mat = Environment(**env_kw), Material(contact_angle=theta, **MAT)
    deg = 60.0                              # the plane's normal turned from +y towards -x
    a = math.radians(deg)
    n = np.array([-math.sin(a), math.cos(a), 0.0])
    up = np.array([math.cos(a), math.sin(a), 0.0])  # up the slope
    air = np.array([1.0, 0.0, 0.0])              # meets the face (air . n < 0)

    def runs_up(U):
        ft, hold, _ = balance(U, air, m, theta, n, mat, env)
        return np.linalg.norm(ft) > hold and np.dot(ft, up) > 0
    U = threshold(runs_up, lo=0.0)
    _, dx, _ = run(0.97 * U, air, m, theta, deg, env_kw)
    assert np.dot(dx, up) <= 1e-9, (U, dx)
    _, dx, _ = run(1.03 * U, air, m, theta, deg, env_kw)
    assert np.dot(dx, up) > 1e-5 and abs(dx[2]) < 1e-3 * np.dot(dx, up), (U, dx)


# --------------------------------------------------------------------------- fast bodies
def _cloud(rng, n, lo, hi):
    return np.column_stack([rng.uniform(lo[k], hi[k], n) for k in range(3)])


@pytest.mark.parametrize("dt", [1e-3, 1 / 240])
def test_a_pane_driven_at_30_m_s_through_still_drops_catches_every_one(dt):
    """A 0.6 m pane moving at 30 m/s (Spin with a velocity: 3-12 cm a step, tens of drop
    diameters) through 400 drops hanging still in its path (no gravity, no drag): every drop
    lands on it, on the face it meets, with the pane's velocity taken off (relative velocity
    -30 m/s along its normal absorbed), none left behind it in the air."""
    from dropsim.geometry.transforms import Spin

    _, atlas = baked("plane", 128, size=0.6, n=4)
    sc = Scene(capacity=512, environment=Environment(gravity=(0, 0, 0), drag_law="none"),
               params=SurfaceParams(coalescence=False, trail_subdivision=0), device="cpu")
    # the plane's normal +y turned to +x: the pane faces the way it drives
    b = sc.add_body(atlas, transform=Spin((0, 0, 0), translate=(0, 0, 0), rotate=(0, 0, -90),
                                          velocity=(30.0, 0, 0)))
    rng = np.random.default_rng(3)
    x = _cloud(rng, 400, (0.05, -0.25, -0.25), (0.9, 0.25, 0.25))
    sc.add_air_droplets(x, np.zeros_like(x), 1e-6)
    steps = int(math.ceil(1.0 / 30 / dt)) + 2           # the pane has passed x = 1 m
    sc.run(steps, dt)
    d = sc.pool.numpy(live_only=True)
    assert len(d["phase"]) == 400 and (d["phase"] == SURFACE).all()
    assert (d["body"] == b.index).all()
    # on the pane's front (object +y side: every hit point on its plane, within the pane)
    assert np.abs(d["position"][:, 1]).max() < 1e-4
    assert np.abs(d["position"][:, [0, 2]]).max() <= 0.3 + 1e-6


def test_a_rotor_with_30_m_s_tips_catches_the_drops_in_its_disc():
    """A 0.6 m slab 2 cm thick spinning at 100 rad/s about an axis through its middle along
    its length (a two-bladed rotor: tips at 30 m/s, 3 cm a step) through drops hanging still
    in the cylinder it sweeps: all land; drops beyond its tips do not."""
    import dataclasses

    from dropsim.geometry import shapes
    from dropsim.geometry.atlas import bake
    from dropsim.geometry.transforms import Spin

    cube = shapes.cube(1.0, n=4)
    slab = dataclasses.replace(cube, vertices=cube.vertices * [0.6, 0.02, 0.6])
    sc = Scene(capacity=512, environment=Environment(gravity=(0, 0, 0), drag_law="none"),
               params=SurfaceParams(coalescence=False, trail_subdivision=0), device="cpu")
    # (pinned hard, so that what lands is not flung off again at 1000 g)
    b = sc.add_body(bake(slab, 128), transform=Spin((100.0, 0, 0)),
                    material=Material(pinning=100.0, mu_static=10.0))
    rng = np.random.default_rng(4)
    r = np.sqrt(rng.uniform(0.02 ** 2, 0.28 ** 2, 600))
    a = rng.uniform(0, 2 * np.pi, 600)
    x = np.column_stack([rng.uniform(-0.28, 0.28, 600), r * np.cos(a), r * np.sin(a)])
    x = x[np.abs(x[:, 1]) > 0.015][:300]          # (none inside the slab at t = 0)
    x = np.vstack([x, [[0.0, 0.4, 0.0], [0.1, 0.0, -0.45]]])     # beyond the tips
    sc.add_air_droplets(x, np.zeros_like(x), 1e-6)
    sc.run(40, 1e-3)                                     # 4 rad: every angle swept
    d = sc.pool.numpy(live_only=True)
    # every drop in the cylinder landed once (a few of those are flung off again at 1000 g
    # near the slab's edges: in the air, but not where they started); the two beyond stay
    assert sc.pool.events.numpy()[EV_ATTACHED] == 300
    assert (d["phase"] == SURFACE).sum() >= 290 and (d["body"][d["phase"] == SURFACE] == 0).all()
    k = np.argsort(d["id"])                              # (ids in the order put in)
    air_, pos = d["phase"][k] == AIR, d["position"][k]
    still = air_ & (np.linalg.norm(pos - x, axis=1) < 1e-6)     # (float32)
    assert still.sum() == 2 and still[-2:].all()


def test_a_moving_body_in_a_scene_file(tmp_path):
    """[[bodies]] velocity moves the body at that velocity (with angular_velocity too, both);
    with keyframes it is refused, and a bad value is named."""
    import tomllib

    from dropsim.io.scenefile import SceneError, build_bodies, parse_scene as _parse

    def parse_scene(text, where):
        return _parse(tomllib.loads(text), where)

    base = 'name = "v"\n[[bodies]]\nmesh = "builtin:plane"\nresolution = 16\n'
    spec = parse_scene(base + "velocity = [25.0, 0.0, -1.0]\ntranslate = [1.0, 0.0, 0.0]\n",
                       tmp_path)
    (_, _, tf, _), = build_bodies(spec)
    np.testing.assert_allclose(tf(2.0)[:3, 3], [51.0, 0.0, -2.0])
    spec = parse_scene(base + "velocity = [0.0, 1.0, 0.0]\nangular_velocity = [0, 2, 0]\n",
                       tmp_path)
    (_, _, tf, _), = build_bodies(spec)
    np.testing.assert_allclose(tf(0.5)[:3, 3], [0.0, 0.5, 0.0])
    assert abs(tf(0.5)[0, 0] - math.cos(1.0)) < 1e-12
    with pytest.raises(SceneError, match="keyframes or velocity, not both"):
        parse_scene(base + "velocity = [1.0, 0.0, 0.0]\nkeyframes = [{time = 0.0}, "
                    "{time = 1.0, translate = [1.0, 0.0, 0.0]}]\n", tmp_path)
    with pytest.raises(SceneError, match="velocity"):
        parse_scene(base + "velocity = [1.0, 0.0]\n", tmp_path)


def _flow_engines():
    try:
        Scene(capacity=4, device="wgpu")
    except Exception:                       # (no wgpu or no adapter)
        return ["cpu"]
    return ["cpu", "wgpu"]


def _flow_plate(dev, flow, wind=(0.0, -12.0, 0.0), delta=0.0):
    """A level plate (normal +y) with a flow texture, the air coming straight down at it
    (no tangential part of its own: without the texture nothing drives the drops), drops
    of 5 and 20 mg on its four quadrants, on glass with no pinning or friction; one step of
    1 ms."""
    _, atlas = baked("plane", 64, size=0.4, n=4)
    env = Environment(wind=wind, boundary_layer=delta, lift_ratio=0.0)
    sc = Scene(capacity=16, device=dev, environment=env,
               params=SurfaceParams(coalescence=False, trail_subdivision=0, sleep=False))
    b = sc.add_body(atlas, material=Material(contact_angle=70.0, pinning=0.0, mu_static=0.0,
                                             mu_kinetic=0.0, beta=0.0, adhesion=1.0))
    if flow is not None:
        sc.set_flow(b, flow)
    uv = [[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]]
    sc.add_droplets(b, uv, 5e-6)
    sc.add_droplets(b, uv, 2e-5)
    sc.step(1e-3)
    d = sc.droplets()
    k = np.argsort(d["id"])
    return {key: d[key][k] for key in ("velocity", "mass", "uv")}, sc


def _quadrant_flow(R=16):
    """Per unit free-stream speed, rows by v: left half (u < 1/2) +x at 2, right half -z at
    1 below v = 1/2 and +x at 0.5 above it."""
    f = np.zeros((R, R, 3), np.float32)
    f[:, : R // 2] = [2.0, 0.0, 0.0]
    f[: R // 2, R // 2:] = [0.0, 0.0, -1.0]
    f[R // 2:, R // 2:] = [0.5, 0.0, 0.0]
    return f


@pytest.mark.parametrize("dev", _flow_engines())
@pytest.mark.parametrize("delta", [0.0, 0.01])
def test_a_flow_texture_drives_each_drop_with_the_air_at_its_texel(dev, delta):
    """The air over the plate from a flow texture (per unit free-stream speed, 12 m/s): each
    drop starts to move along its texel's flow, with the acceleration the drag law gives for
    that air (numpy's wind_drag, in and out of a 1 cm boundary layer): within 2 %; without
    the texture the drops stay put (the free stream has no tangential part)."""
    r, _ = _flow_plate(dev, _quadrant_flow(), delta=delta)
    rest, _ = _flow_plate(dev, None, delta=delta)
    assert np.abs(rest["velocity"]).max() < 1e-9
    water = Water()
    th = math.radians(70.0)
    for k in range(8):
        u, v = r["uv"][k]
        want_dir = (np.array([2.0, 0, 0]) if u < 0.5 else
                    np.array([0, 0, -1.0]) if v < 0.5 else np.array([0.5, 0, 0]))
        m = float(r["mass"][k])
        a = float(shape.droplet_contact_radius(m, water.density, th, "cap", 250.0))
        air = 12.0 * want_dir
        F = forces.wind_drag(a, th, np.array([0.0, 1.0, 0.0]), air, air, water.air_density,
                             Environment().drag_coefficient, delta)
        want = F / m * 1e-3
        np.testing.assert_allclose(r["velocity"][k], want, rtol=0.02,
                                   atol=0.02 * np.linalg.norm(want))


def test_a_flow_texture_on_both_engines_is_the_same_and_bad_ones_are_refused(tmp_path):
    """The WebGPU engine's drops with a flow texture are the Warp engine's (velocities within
    1e-5 m/s); a texture of the wrong shape, with NaN, or beyond 10 times the free stream is
    refused with the reason, and in a scene file a missing file, a file that is not .npy and
    one that does not hold numbers are too."""
    from dropsim.io.scenefile import SceneError, build_scene, parse_scene
    from dropsim.params import ParameterError

    if "wgpu" in _flow_engines():
        a, _ = _flow_plate("cpu", _quadrant_flow())
        w, _ = _flow_plate("wgpu", _quadrant_flow())
        np.testing.assert_allclose(w["velocity"], a["velocity"], atol=1e-5)
    _, sc = _flow_plate("cpu", None)
    b = sc.bodies[0]
    for bad, msg in ((np.zeros((4, 5, 3)), "square"), (np.zeros((4, 4)), "square"),
                     (np.full((4, 4, 3), np.nan), "finite"), (np.full((4, 4, 3), 50.0),
                                                                 "at most a few times")):
        with pytest.raises(ParameterError, match=msg):
            sc.set_flow(b, bad)
    np.save(tmp_path / "flow.npy", _quadrant_flow())
    np.save(tmp_path / "words.npy", np.array(["a", "b"]))
    (tmp_path / "flow.png").write_bytes(b"not a png")
    base = {"name": "f", "simulation": {"fps": 30, "substeps": 2, "frames": 1},
            "environment": {"wind": [0.0, -12.0, 0.0], "lift_ratio": 0.0},
            "bodies": [{"name": "glass", "mesh": "builtin:plane", "scale": 0.2,
                        "resolution": 32, "material": {"pinning": 0.0, "mu_static": 0.0,
                                                       "mu_kinetic": 0.0}}]}

    def with_flow(f):
        d = {**base, "bodies": [{**base["bodies"][0], "flow": f}]}
        return parse_scene(d, tmp_path)

    sc2 = build_scene(with_flow("flow.npy"))
    sc2.add_droplets(sc2.bodies[0], [[0.25, 0.5]], 5e-6)
    sc2.step(1e-3)
    assert sc2.droplets()["velocity"][0][0] > 0        # the left half's +x air
    with pytest.raises(SceneError, match="no such file"):
        with_flow("nope.npy")
    with pytest.raises(SceneError, match="must be a .npy file"):
        with_flow("flow.png")
    with pytest.raises(SceneError, match="glass.flow"):
        build_scene(with_flow("words.npy"))
    big = np.lib.format.open_memmap(tmp_path / "big.npy", mode="w+", dtype=np.float32,
                                    shape=(4096, 4096, 3))       # (sparse: never written)
    del big
    with pytest.raises(SceneError, match="at most 2048"):
        build_scene(with_flow("big.npy"))


def test_view_client_sends_the_flow_texture_and_the_heat_to_the_page(tmp_path):
    """`dropsim view --client` on a scene whose body has a flow texture and a heated zone:
    the page's options carry both (as the scene file gives them, thinned to 128 and 256
    texels a side when larger, with a note), so that the page's setFlow and setHeat get
    them; a scene without them sends neither."""
    from dropsim.base.files import write_png
    from dropsim.io.scenefile import parse_scene
    from dropsim.viewer.client import client_scene

    np.save(tmp_path / "flow.npy", _quadrant_flow())
    big = np.zeros((300, 300, 3), np.float32)
    big[:, :150] = [1.0, 0.0, 0.0]
    np.save(tmp_path / "big.npy", big)
    img = np.zeros((16, 16), np.float32)
    img[8:] = 1.0
    write_png(tmp_path / "heat.png", img, flip=False)

    def scene(**extra):
        return parse_scene({"name": "f", "bodies": [{"name": "glass", "mesh": "builtin:plane",
                                                     **extra}]}, tmp_path)

    opts, notes = client_scene(scene(flow="flow.npy", heat="heat.png", heat_rate=1e-5))
    glass = opts["bodies"][0]                   # (each body's textures in its own entry)
    np.testing.assert_array_equal(np.array(glass["flow"], np.float32), _quadrant_flow())
    assert glass["heat"]["rate"] == 1e-5 and np.array(glass["heat"]["rows"]).shape == (16, 16)
    assert not any("flow" in n or "heat" in n for n in notes), notes
    opts, notes = client_scene(scene(flow="big.npy"))
    f = np.array(opts["bodies"][0]["flow"])
    assert f.shape == (100, 100, 3) and f[0, 0, 0] == 1.0 and f[0, -1, 0] == 0.0
    assert any("one texel in 3 each way (300 -> 100 a side)" in n for n in notes), notes
    opts, notes = client_scene(scene())
    assert "flow" not in opts["bodies"][0] and "heat" not in opts["bodies"][0]
