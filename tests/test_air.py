"""Air droplets, conversions, emitters and scene files against known answers."""

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from dropsim.physics.air import GUNN_KINZER, terminal_velocity
from dropsim.cli.main import app
from dropsim.io.scenefile import SceneError, build_scene, load_scene, parse_scene
from dropsim.io.builtins import BUILTINS, builtin_scene
from dropsim.physics.pool import AIR, SURFACE
from dropsim.emitters import Rain, marshall_palmer_lambda
from dropsim.params import Environment, Material, SurfaceParams
from dropsim.scene import Scene
from dropsim.geometry.transforms import Keyframes, invert, rigid
from conftest import baked

runner = CliRunner()


def test_terminal_velocity_matches_gunn_kinzer(device):
    """Drops released at rest reach Gunn & Kinzer's terminal velocities within 5 % at every
    diameter of their table from 0.5 to 5 mm (the law's worst case is -2.8 % at 1.0 mm)."""
    sc = Scene(capacity=8, environment=Environment(kill_plane=-1e6, bounds=1e7), device=device)
    D = np.array(sorted(GUNN_KINZER))
    assert D.min() == 0.5e-3 and D.max() == 5e-3 and len(D) == 7
    sc.add_air_droplets(np.zeros((len(D), 3)), np.zeros((len(D), 3)), 1000 * np.pi * D ** 3 / 6)
    sc.run(3000, 2e-3)
    v = -sc.droplets()["velocity"][:, 1]
    gk = np.array([GUNN_KINZER[d] for d in D])
    np.testing.assert_allclose(v, gk, rtol=0.05)
    assert np.abs(v / gk - 1).max() < 0.03
    # the kernel's law and the host's terminal_velocity agree
    np.testing.assert_allclose(v, terminal_velocity(D), rtol=1e-3)


@pytest.mark.slow
def test_round_trip_air_surface_air_keeps_mass_and_tangential_velocity(device):
    """A droplet lands on a plane, slides off its open border, and flies on: mass to 1e-6,
    tangential velocity to 1e-5, position within the radius lift."""
    _, atlas = baked("plane", 256, size=1.0, n=8)
    env = Environment(gravity=(0, 0, 0), drag_law="none", drag_coefficient=0.0)
    sc = Scene(capacity=8, params=SurfaceParams(coalescence=False), environment=env,
               device=device)
    sc.add_body(atlas, material=Material(pinning=0.0, beta=0.0, mu_kinetic=0.0,
                                             adhesion=1.0))
    m = 2e-5
    sc.add_air_droplets([[0.1, 0.05, 0.2]], [[0.8, -1.0, 0.3]], m)
    phases = []
    for _ in range(1500):
        sc.step(1e-3)
        d = sc.droplets()
        phases.append(int(d["phase"][0]))
        if phases[-1] == SURFACE and len(set(phases)) == 2:
            v_surface = d["velocity"][0].astype(float)
    seq = [p for k, p in enumerate(phases) if k == 0 or p != phases[k - 1]]
    assert seq == [AIR, SURFACE, AIR]
    d = sc.droplets()
    assert abs(d["mass"][0] - m) <= 1e-6 * m
    np.testing.assert_allclose(v_surface, [0.8, 0.0, 0.3], atol=1e-5)
    np.testing.assert_allclose(d["velocity"][0], [0.8, 0.0, 0.3], atol=1e-5)
    # it left through the border x = 0.5, lifted by its radius along the normal (+y)
    r = (3 * m / (4 * math.pi * 1000)) ** (1 / 3)
    x = d["position"][0].astype(float)          # world = object space (identity transform)
    assert x[1] == pytest.approx(r, rel=1e-3)
    mb = sc.mass_budget()
    assert mb["absorbed_momentum"] == pytest.approx(m * 1.0, rel=1e-5)   # the normal momentum


@pytest.mark.slow
def test_two_surfaces_four_conversions_in_order():
    (spec,) = builtin_scene("two-surfaces")
    sc = build_scene(spec)
    phases = []
    for _ in range(spec.frames * spec.substeps):
        sc.step(spec.dt)
        d = sc.droplets()
        phases.append((int(d["phase"][0]), int(d["body"][0])) if len(d["phase"]) else ("lost",))
    seq = [p for k, p in enumerate(phases) if k == 0 or p != phases[k - 1]]
    names = [("air",) if p[0] == AIR else ("surface", p[1]) if p[0] == SURFACE else p for p in seq]
    assert names[:5] == [("air",), ("surface", 0), ("air",), ("surface", 1), ("air",)]
    c = sc.counts()
    assert c["attached_total"] == 2 and c["detached_total"] == 2


@pytest.mark.slow
def test_plate_under_rain_gathers_rate_times_area(device):
    """A horizontal 0.5 m x 0.5 m plate under 20 mm/h gathers rho I A per second within 5 %."""
    _, atlas = baked("plane", 256, size=0.5, n=8)
    sc = Scene(device=device, capacity=20000, params=SurfaceParams(coalesce_every=4), seed=5)
    sc.add_body(atlas)
    rain = sc.add_emitter(Rain(intensity=20.0, height=0.6, size=(0.5, 0.5)))
    sc.run(400, 1e-3)                                # first drops have landed
    m1, e1 = sc.mass_budget()["attached_mass"], rain.emitted
    sc.run(2500, 1e-3)
    m2, e2 = sc.mass_budget()["attached_mass"], rain.emitted
    want = 1000 * 20.0 / 1000 / 3600 * 0.25          # kg/s
    assert abs((m2 - m1) / 2.5 - want) <= 0.05 * want
    # spawned drops per second: the Marshall-Palmer flux for the intensity, within 5 %
    lam = marshall_palmer_lambda(20.0) * 1e3
    D = np.linspace(0.1e-3, 6e-3, 20001)
    flux = np.exp(-lam * D) * terminal_velocity(D)
    vol = np.trapezoid(flux * np.pi * D ** 3 / 6, D)
    n0 = (20.0 / 1000 / 3600) / vol                   # N0 that carries exactly 20 mm/h
    expected = n0 * np.trapezoid(flux, D) * 0.25
    assert abs((e2 - e1) / 2.5 - expected) <= 0.05 * expected
    assert 0.8 < n0 / 8e6 < 1.0                       # the literal N0 carries ~10-18 % more


@pytest.mark.slow
def test_mass_budget_over_a_1000_frame_rain_scene():
    spec = parse_scene({
        "simulation": {"dt": 2e-3, "substeps": 1, "frames": 1000, "capacity": 20000,
                       "surface": {"trail_subdivision": 1, "coalesce_every": 2,
                                   "evaporation": 1e-6}},
        "environment": {"kill_plane": -0.3, "wind": [2.0, 0, 0], "gust": [1.0, 0, 0.5]},
        "bodies": [{"mesh": "builtin:sphere", "scale": 0.08, "resolution": 256,
                    "material": {"pinning": 0.1}}],
        "emitters": [{"type": "rain", "intensity": 30.0, "height": 0.25, "shape": "disc",
                      "radius": 0.1}],
    })
    sc = build_scene(spec)
    for _ in range(spec.frames):
        sc.step(spec.dt)
    mb, c = sc.mass_budget(), sc.counts()
    assert abs(mb["total"] - mb["added"]) <= 1e-6 * mb["added"]
    assert mb["lost"] > 0 and mb["surface"] > 0 and mb["air"] > 0 and mb["evaporated"] > 0
    assert c["attached_total"] > 30 and c["detached_total"] > 0


def test_droplets_fall_from_one_body_onto_another():
    (spec,) = builtin_scene("two-surfaces")
    sc = build_scene(spec)
    sc.run(spec.frames * spec.substeps, spec.dt)
    assert sc.counts()["attached_total"] == 2      # landed on both plates


def test_keyframes_and_rigid_helpers():
    T = rigid((1, 2, 3), (90, 0, 0))
    np.testing.assert_allclose(T[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
    assert T[3, 3] == 1.0     # (the paper's eqs. 4-6 put 0 here)
    k = Keyframes([0, 1], [[0, 0, 0], [2, 0, 0]], [[0, 0, 0], [0, 90, 0]])
    np.testing.assert_allclose(k(0.5)[:3, 3], [1, 0, 0])
    np.testing.assert_allclose(k(0.5)[:3, :3], rigid(rotate=(0, 45, 0))[:3, :3], atol=1e-12)
    np.testing.assert_allclose(k(5.0), k(1.0))


def test_the_rotation_helpers_are_scipys_rotations():
    """dropsim's own Euler angles, rotation vectors and key interpolation (numpy: scipy.spatial
    took a second of every command's start) against scipy's Rotation and Slerp, at random and at
    the edge cases: 0, tiny, pi and gimbal-locked angles."""
    from scipy.spatial.transform import Rotation, Slerp

    from dropsim.geometry.transforms import (Spin, euler_angles, euler_matrix, rotation_vector,
                                             rotvec_matrix)

    rng = np.random.default_rng(7)
    eulers = list(rng.uniform(-180, 180, (200, 3))) + [
        np.zeros(3), [1e-9, 0, 0], [0, 90, 0], [30, -90, 10], [180, 0, 0], [0, 0, -180]]
    for e in eulers:
        R = euler_matrix(e)
        want = Rotation.from_euler("xyz", e, degrees=True)
        np.testing.assert_allclose(R, want.as_matrix(), atol=1e-13)
        np.testing.assert_allclose(euler_matrix(euler_angles(R)), R, atol=1e-12)
        rv = rotation_vector(R)
        assert np.linalg.norm(rv) <= np.pi + 1e-12
        np.testing.assert_allclose(rotvec_matrix(rv), R, atol=1e-12)   # (pi: either sign)
        if np.linalg.norm(want.as_rotvec()) < np.pi - 1e-6:
            np.testing.assert_allclose(rv, want.as_rotvec(), atol=1e-12)
    np.testing.assert_allclose(euler_angles(euler_matrix([10, 20, 30])), [10, 20, 30])
    for e in ([10, 20], [-35, 80]):
        np.testing.assert_allclose(euler_matrix(e, "xz"), Rotation.from_euler(
            "xz", e, degrees=True).as_matrix(), atol=1e-13)
    for r in list(rng.normal(size=(50, 3))) + [np.zeros(3), [1e-9, 0, 0], [0, np.pi, 0]]:
        np.testing.assert_allclose(rotvec_matrix(r), Rotation.from_rotvec(r).as_matrix(),
                                   atol=1e-13)
    times = [0.0, 0.4, 1.0, 1.5]
    rots = [[0, 0, 0], [30, 60, -20], [100, 10, 40], [120, -50, 0]]
    k = Keyframes(times, [[0, 0, 0]] * 4, rots)
    slerp = Slerp(times, Rotation.from_euler("xyz", rots, degrees=True))
    for t in np.linspace(0, 1.5, 31):
        np.testing.assert_allclose(k(t)[:3, :3], slerp([t]).as_matrix()[0], atol=1e-12)
    w = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(Spin(w)(0.7)[:3, :3], Rotation.from_rotvec(0.7 * w).as_matrix(),
                               atol=1e-13)


def _write(tmp_path, text):
    p = tmp_path / "scene.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, message", [
    ("[simulation]\ndt = 'fast'\n", "simulation.dt='fast': must be a number in [1e-06, 0.1] s"),
    ("[simulation]\nfrmes = 3\n", "unknown key 'frmes'; did you mean 'frames'"),
    ("[enviroment]\n", "unknown key 'enviroment'; did you mean 'environment'"),
    ("[environment]\ngravity = [0, 'x', 0]\n", "environment.gravity=[0, 'x', 0]: must be 3 finite numbers"),
    ("[[bodies]]\nmesh = 'nope.obj'\n", "bodies[0].mesh='nope.obj': no such file"),
    ("[[bodies]]\nname = 'a'\n", "bodies[0].mesh: missing"),
    ("[[bodies]]\nmesh = 'builtin:plane'\n[bodies.material]\nmu_kinetic = -1\n",
     "bodies[0].material.mu_kinetic=-1: must be in [0, 10]"),
    ("[[bodies]]\nmesh = 'builtin:plane'\n[bodies.material]\nfriction = 1\n",
     "unknown key 'friction'"),
    ("[[emitters]]\ntype = 'drops'\npositions = [[0, 1, 0]]\nmass = -1e-5\n",
     "emitters[0].mass=-1e-05: must be in (0, 1] kg"),
    ("[[emitters]]\ntype = 'rian'\n", "unknown emitter; did you mean 'rain'"),
    ("[[emitters]]\ntype = 'rain'\nintensty = 3\n", "unknown key 'intensty'; did you mean 'intensity'"),
    ("[[emitters]]\ntype = 'source'\nbody = 'x'\nuv = [0.5, 0.5]\n", "no such body"),
    ("[simulation\n", "not valid TOML"),
])
def test_bad_scene_files_give_named_errors(tmp_path, text, message):
    with pytest.raises(SceneError) as e:
        load_scene(_write(tmp_path, text))
    assert message in str(e.value)


def test_every_key_of_every_table_is_refused_by_its_path_in_the_file():
    """One walk, one validator: a wrong value at any key of any table (bodies, materials,
    keyframes, emitters, outputs included) is named by the key's path as the file spells it."""
    import dataclasses

    from dropsim.emitters import EMITTERS
    from dropsim.io.scenefile import BodySpec, Keyframe, OutputsSpec, parse_scene
    from dropsim.params import Environment, MapParams, Material, Simulation, SurfaceParams, Water

    body = {"mesh": "builtin:plane", "name": "p"}
    tables = [("simulation", Simulation, lambda v: {"simulation": v}),
              ("simulation.surface", SurfaceParams, lambda v: {"simulation": {"surface": v}}),
              ("environment", Environment, lambda v: {"environment": v}),
              ("water", Water, lambda v: {"water": v}), ("maps", MapParams, lambda v: {"maps": v}),
              ("bodies[0]", BodySpec, lambda v: {"bodies": [{**body, **v}]}),
              ("bodies[0].material", Material, lambda v: {"bodies": [{**body, "material": v}]}),
              ("bodies[0].keyframes[0]", Keyframe, lambda v: {"bodies": [{**body, "keyframes": [v]}]}),
              ("outputs", OutputsSpec, lambda v: {"outputs": v})]
    tables += [("emitters[0]", cls, lambda v, k=kind: {"bodies": [body],
                                                          "emitters": [{"type": k, **v}]})
               for kind, cls in EMITTERS.items()]
    tried = 0
    for path, cls, scene in tables:
        for f in dataclasses.fields(cls):
            md = f.metadata
            if not f.init or f.name in ("mesh", "name", "body") or not (
                    "unit" in md or "vector" in md or md.get("type") == "string"):
                continue
            for bad in (["x"], "x", float("nan")) if md.get("type") != "string" else ([1],):
                if bad == "x" and md.get("choices") and isinstance(md["choices"][0], str):
                    bad = "not-a-choice"
                with pytest.raises(SceneError) as e:
                    parse_scene(scene({f.name: bad}))
                msg = str(e.value)
                assert msg.startswith(f"{path}.{f.name}="), (path, f.name, bad, msg)
                assert "must" in msg and "\n" not in msg
                tried += 1
    assert tried > 150


def test_scene_file_runs_from_the_command_line(tmp_path):
    p = _write(tmp_path, """
name = "plate"
[simulation]
dt = 0.001
substeps = 10
frames = 5
seed = 4
[[bodies]]
name = "plate"
mesh = "builtin:plane"
scale = 0.3
resolution = 128
[[emitters]]
type = "rain"
intensity = 50.0
height = 0.1
size = [0.3, 0.3]
""")
    out = tmp_path / "run"
    r = runner.invoke(app, ["simulate", str(p), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "steps/s" in r.output and "mass (kg)" in r.output
    import json
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 50 and s["mass_error_rel"] < 1e-9 and s["frames"] == 5
    r = runner.invoke(app, ["simulate", str(tmp_path / "missing.toml")])
    assert r.exit_code == 2 and "no such scene file" in r.output


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BUILTINS))
def test_every_builtin_scene_runs_from_the_command_line(tmp_path, name):
    r = runner.invoke(app, ["simulate", "--builtin", name, "--frames", "2", "-o",
                            str(tmp_path / name)])
    assert r.exit_code == 0, r.output
    assert r.output.count("steps/s") == (len(BUILTINS[name]) if isinstance(BUILTINS[name], list)
                                         else 1)


def test_scenes_lists_builtins():
    r = runner.invoke(app, ["scenes"])
    assert r.exit_code == 0 and all(n in r.output for n in BUILTINS)
