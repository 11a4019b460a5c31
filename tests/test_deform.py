"""Deforming bodies (dropsim.deform): the surface as it is at each step, droplets that ride
with the material, the surface's motion as inertia and as relative air, landing on a surface
that moved, sequences and glTF skins, and refusals of a topology that changes.

Bounds: a rigid motion given as a deformation with the rigid fit (the default) goes through
the same frame machinery as a rigid body, so the droplets agree to float32 round-off (1e-6 m
here); without the fit (all of it residual deformation) a pure translation agrees to 2e-5 m
(the inertial force is the same law, interpolated at the corners). A pinned droplet on a
stretched plate stays at its uv to 1e-6 and at its material point to 1e-6 m. The pinning
threshold of a sideways-accelerated plate is the force balance's, mu_s F_N + gamma w dcos =
m a, held at 0.97 a* and broken at 1.03 a* in all three forms (rigid, deforming with and
without the fit).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dropsim.deform import DeformError, GltfAnimation, MeshSequence, read_raw_mesh, rigid_fit
from dropsim.geometry.mesh import from_arrays, subdivide
from dropsim.geometry.shapes import plane
from dropsim.geometry.transforms import euler_matrix
from dropsim.params import Material, ParameterError, SurfaceParams
from dropsim.physics import forces
from dropsim.physics.pool import AIR, SURFACE
from dropsim.physics.shape import droplet_contact_radius
from dropsim.scene import Scene

NO_MERGE = SurfaceParams(coalescence=False, trail_subdivision=0)


def _tilted(deg=30.0, size=0.3):
    p = plane(size)
    R = euler_matrix([0, 0, deg])
    return from_arrays(p.vertices @ R.T, p.faces, p.uvs, p.face_uvs, name="tilted")


def _motion(rotate: bool):
    def T(t):
        M = np.eye(4)
        if rotate:
            M[:3, :3] = euler_matrix([0, 20 * math.sin(2 * t), 5 * t])
        M[:3, 3] = [0.05 * math.sin(3 * t), 0.4 * t * t, -0.1 * t]
        return M
    return T


UV = np.array([[0.3, 0.3], [0.5, 0.6], [0.7, 0.4], [0.45, 0.8]])
MASS = np.array([3e-5, 5e-5, 2e-5, 8e-5])


def _run(mesh, mode, T, steps=60, dt=1 / 300):
    sc = Scene(capacity=100, params=NO_MERGE)
    if mode == "rigid":
        b = sc.add_body(mesh, resolution=128, material=Material(pinning=0.1), transform=T)
    else:
        b = sc.add_body(mesh, resolution=128, material=Material(pinning=0.1))
        rest = b.atlas.vertices.copy()
        sc.set_deformation(b, lambda t: rest @ T(t)[:3, :3].T + T(t)[:3, 3],
                           fit_rigid=(mode == "fit"))
    sc.add_droplets(b, UV, MASS)
    for _ in range(steps):
        sc.step(dt)
    d = sc.droplets()
    o = np.argsort(d["id"])
    return d["world"][o], d["phase"][o], sc


@pytest.mark.parametrize("rotate", [False, True])
def test_a_rigid_motion_given_as_a_deformation_gives_the_rigid_bodys_droplets(rotate):
    mesh = _tilted()
    T = _motion(rotate)
    ref, ph, _ = _run(mesh, "rigid", T)
    assert (ph == SURFACE).all()
    assert np.linalg.norm(ref - ref[0], axis=1).max() > 0.01       # they moved apart
    fit, ph2, _ = _run(mesh, "fit", T)
    assert (ph2 == SURFACE).all()
    assert np.abs(fit - ref).max() < 1e-6
    if not rotate:
        # (all of it as residual deformation: the inertial force at the corners)
        raw, ph3, _ = _run(mesh, "nofit", T)
        assert (ph3 == SURFACE).all()
        assert np.abs(raw - ref).max() < 2e-5


@pytest.mark.parametrize("rate", [0.5, 2.0])
@pytest.mark.parametrize("uv", [(0.7, 0.5), (0.25, 0.8)])
def test_a_stretched_plate_carries_a_pinned_droplet_with_its_material_point(rate, uv):
    sc = Scene(capacity=10, params=NO_MERGE)
    b = sc.add_body(plane(0.2), resolution=128, material=Material(pinning=1.0))
    rest = b.atlas.vertices.copy()

    def pts(t):
        X = rest.copy()
        X[:, 0] *= 1.0 + rate * t
        return X

    sc.set_deformation(b, pts, fit_rigid=False)
    sc.add_droplets(b, [uv], 5e-6)
    for _ in range(60):
        sc.step(1 / 300)
    d = sc.droplets()
    assert d["phase"][0] == SURFACE
    assert np.abs(d["uv"][0] - uv).max() < 1e-6
    # the material point: plane(0.2) maps u in [0, 1] to x in [-0.1, 0.1]
    want = np.array([(uv[0] - 0.5) * 0.2 * (1 + rate * sc.time), 0.0, (0.5 - uv[1]) * 0.2])
    got = d["world"][0]
    assert abs(got[0] - want[0]) < 1e-6 and abs(got[1]) < 1e-6
    assert abs(abs(got[2]) - abs(want[2])) < 1e-6
    # the surface model and the BVH are the stretched ones
    x = np.asarray(b.wp_mesh.points.numpy(), float)
    assert np.ptp(x[:, 0]) == pytest.approx(0.2 * (1 + rate * (sc.time - 1 / 300)), rel=1e-5)


def _threshold(m, mat: Material, sc: Scene) -> float:
    """a* of the force balance on a level plate: m a* = mu_s F_N + gamma w dcos."""
    w = sc.water
    a = float(droplet_contact_radius(np.array([m]), w.density,
                                     np.array([math.radians(mat.contact_angle)]),
                                     sc.params.radius_law, sc.params.paper_radius_per_mass)[0])
    fe = np.array([0.0, -9.81 * m, 0.0])
    fN = float(forces.normal_force(fe, np.array([0.0, 1.0, 0.0]), m, a, 0.0, 0.0, mat.adhesion,
                                   w.surface_tension))
    dc = forces.furmidge_delta_cos(mat.pinning, mat.receding_angle, mat.advancing_angle)
    return forces.pinning_hold(mat.mu_static, fN, w.surface_tension, 2 * a, dc) / m


@pytest.mark.parametrize("m", [5e-6, 4e-5])
def test_a_plate_accelerated_sideways_sheds_a_drop_at_the_rigid_bodys_acceleration(m):
    mat = Material(pinning=0.6, mu_static=0.2)
    probe = Scene(capacity=1)
    a_star = _threshold(m, mat, probe)
    assert 0.5 < a_star < 500

    def moved(mode, acc):
        sc = Scene(capacity=4, params=NO_MERGE)
        T = (lambda t: np.array([[1, 0, 0, 0.5 * acc * t * t], [0, 1, 0, 0], [0, 0, 1, 0],
                                 [0, 0, 0, 1.0]]))
        if mode == "rigid":
            b = sc.add_body(plane(0.2), resolution=64, material=mat, transform=T)
        else:
            b = sc.add_body(plane(0.2), resolution=64, material=mat)
            rest = b.atlas.vertices.copy()
            sc.set_deformation(b, lambda t: rest + T(t)[:3, 3], fit_rigid=mode == "fit")
        sc.add_droplets(b, [[0.5, 0.5]], m)
        for _ in range(20):
            sc.step(1 / 400)
        return float(np.abs(sc.droplets()["uv"][0] - 0.5).max())

    for mode in ("rigid", "fit", "nofit"):
        assert moved(mode, 0.97 * a_star) < 1e-7, mode
        assert moved(mode, 1.03 * a_star) > 1e-6, mode


def test_the_mass_budget_is_exact_on_a_deforming_body_in_rain():
    from dropsim.emitters import Rain

    sc = Scene(capacity=5000, seed=2)
    b = sc.add_body(subdivide(plane(0.3), 3), resolution=128, material=Material(pinning=0.2))
    rest = b.atlas.vertices.copy()

    def wave(t):
        X = rest.copy()
        X[:, 1] += 0.02 * np.sin(20 * X[:, 0] + 6 * t)
        return X

    sc.set_deformation(b, wave)
    sc.add_emitter(Rain(intensity=200.0, height=0.2, size=(0.3, 0.3), d_min=1e-3, d_max=3e-3))
    for _ in range(150):
        sc.step(1 / 300)
    mb = sc.mass_budget()
    c = sc.counts()
    assert c["attached_total"] > 20 and c["surface"] > 10
    assert mb["total"] == pytest.approx(mb["added"], rel=1e-12, abs=0)


@pytest.mark.parametrize("fit", [True, False])
def test_drops_land_on_a_surface_that_rose_to_meet_them(fit):
    """A plate rising at 2 m/s through slowly falling drops (released 5-45 mm above it):
    every drop lands, on the plate where it is when the drop meets it."""
    sc = Scene(capacity=100, params=NO_MERGE)
    b = sc.add_body(plane(0.3), resolution=64, material=Material(pinning=2.0))
    rest = b.atlas.vertices.copy()
    sc.set_deformation(b, lambda t: rest + [0.0, 2.0 * t, 0.0], fit_rigid=fit)
    x = np.linspace(-0.1, 0.1, 9)
    pos = np.stack([x, 0.005 + 0.005 * np.arange(9), np.zeros(9)], 1)
    sc.add_air_droplets(pos, np.zeros((9, 3)), 1e-6)
    dt = 1 / 600
    for _ in range(40):
        sc.step(dt)
    c = sc.counts()
    d = sc.droplets()
    assert c["attached_total"] == 9 and (d["phase"] == SURFACE).all()
    assert np.abs(d["world"][:, 1] - 2.0 * sc.time).max() < 1e-5


def test_air_drops_leave_a_flapping_plate_with_its_velocity():
    """A plate that flaps up and stops throws its drops: they leave with the surface's
    velocity, upwards."""
    sc = Scene(capacity=100, params=NO_MERGE)
    b = sc.add_body(plane(0.2), resolution=64, material=Material(pinning=0.0, adhesion=0.0,
                                                                  mu_static=0.0))
    rest = b.atlas.vertices.copy()

    def flap(t):                       # up at up to ~3 m/s for 0.05 s, then it stops sharply
        s = min(t, 0.05)
        return rest + [0.0, 3.0 * s - 30.0 * s * s * (t > 0.04), 0.0]

    sc.set_deformation(b, flap, fit_rigid=False)
    sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
    for _ in range(60):
        sc.step(1 / 600)
    d = sc.droplets()
    assert d["phase"][0] == AIR
    assert d["world"][0, 1] > 0.1                    # thrown above where the plate stopped


# ---------------------------------------------------------------------------- files
def _write_obj(path, V, F, UV=None):
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in V]
    if UV is not None:
        lines += [f"vt {u:.9f} {v:.9f}" for u, v in UV]
        lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in F]
    else:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    path.write_text("\n".join(lines) + "\n")


def _grid(n=6, size=0.2):
    u = np.linspace(0, 1, n)
    U, W = np.meshgrid(u, u)
    V = np.stack([(U - 0.5) * size, np.zeros_like(U), (0.5 - W) * size], -1).reshape(-1, 3)
    F = []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i
            F += [(a, a + 1, a + n + 1), (a, a + n + 1, a + n)]
    F = np.array(F)
    # (wound so that the normal is +y)
    t = V[F]
    if np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])[0, 1] < 0:
        F = F[:, ::-1]
    return V, F, np.stack([U, W], -1).reshape(-1, 2)


def test_a_mesh_sequence_is_read_interpolated_and_its_frames_checked(tmp_path):
    V, F, UV = _grid()
    for k in range(4):
        X = V.copy()
        X[:, 1] += 0.01 * k * (X[:, 0] + 0.1)            # bends up, more each frame
        _write_obj(tmp_path / f"bend.{k + 1:04d}.obj", X, F, UV)
    seq = MeshSequence(tmp_path / "bend.####.obj", fps=10.0)
    assert seq.times.tolist() == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert np.allclose(seq.points(0.1), seq.samples[1])
    mid = seq.points(0.15)
    assert np.allclose(mid[:, 1], 0.5 * (seq.samples[1][:, 1] + seq.samples[2][:, 1]), atol=1e-9)
    assert np.allclose(seq.points(5.0), seq.samples[-1])                   # held after
    # a frame with other triangles is refused, naming the file and the reason
    _write_obj(tmp_path / "bend.0005.obj", V, F[:-2], UV)
    with pytest.raises(DeformError, match=r"bend\.0005\.obj.*topology changes"):
        MeshSequence(tmp_path / "bend.####.obj", fps=10.0)
    _write_obj(tmp_path / "bend.0005.obj", V, np.roll(F, 1, axis=0), UV)
    with pytest.raises(DeformError, match="other vertex indices"):
        MeshSequence(tmp_path / "bend.####.obj", fps=10.0)
    with pytest.raises(DeformError, match="at least two"):
        MeshSequence(tmp_path / "none.####.obj", fps=10.0)
    with pytest.raises(ParameterError, match="fps"):
        MeshSequence(tmp_path / "bend.####.obj", fps=float("nan"))


def test_a_scene_file_body_from_a_mesh_sequence_runs_and_writes_its_points(tmp_path):
    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import load_scene

    V, F, UV = _grid()
    for k in range(6):
        X = V.copy()
        X[:, 1] += 0.004 * k * np.sin(10 * X[:, 0])
        _write_obj(tmp_path / f"leaf.{k:03d}.obj", X, F, UV)
    (tmp_path / "scene.toml").write_text(
        '[simulation]\nfps = 30\nsubsteps = 4\nframes = 6\ncapacity = 500\n'
        '[[bodies]]\nname = "leaf"\nmesh = "leaf.###.obj"\nsequence_fps = 30\n'
        'resolution = 64\n[bodies.material]\npinning = 1.0\n'
        '[[emitters]]\ntype = "condensation"\nbody = "leaf"\ncount = 30\n'
        'median_diameter = 2e-3\n')
    spec = load_scene(tmp_path / "scene.toml")
    out = tmp_path / "out"
    run_to_folder(spec, out)
    from dropsim.io.info import inspect

    summary, problems = inspect(out)                # (`dropsim info` calls the run valid)
    assert problems == [], problems
    assert inspect(out / "leaf_points.0003.npy")[0]["vertices"] == len(V)
    pts = np.load(out / "leaf_points.0003.npy")
    seq = MeshSequence(tmp_path / "leaf.###.obj", fps=30.0)
    X = seq.points(3 / 30)
    import json

    rec = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()][2]
    assert rec["frame"] == 3 and "leaf_points.0003.npy" in rec["files"]
    M = np.array(rec["transforms"]["leaf"]).reshape(4, 4)
    world = pts @ M[:3, :3].T + M[:3, 3]
    # (in the atlas's vertex order, which welds and sorts the file's: compare as point sets)
    key = lambda P: P[np.lexsort(np.round(P, 5).T[::-1])]
    assert np.abs(key(world) - key(X)).max() < 1e-6
    assert abs(M[1, 0]) > 1e-4                                # the fit turned the frame
    bad = tmp_path / "bad.toml"
    bad.write_text((tmp_path / "scene.toml").read_text().replace("leaf.###.obj", "leaf.####.obj"))
    from dropsim.io.scenefile import SceneError

    with pytest.raises(SceneError, match="leaf.####.obj"):
        load_scene(bad)


def test_read_raw_mesh_keeps_the_files_vertex_order(tmp_path):
    V, F, UV = _grid(4)
    _write_obj(tmp_path / "g.obj", V[::-1].copy(), (len(V) - 1 - F)[:, ::-1], UV[::-1].copy())
    V2, F2, UV2, FT2 = read_raw_mesh(tmp_path / "g.obj")
    assert np.allclose(V2, V[::-1]) and (F2 == (len(V) - 1 - F)[:, ::-1]).all()
    assert np.allclose(UV2, UV[::-1]) and (FT2 == F2).all()


def test_rigid_fit_recovers_a_rotation_and_translation():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(50, 3))
    R = euler_matrix([30, -20, 75])
    T = np.array([0.3, -1.0, 2.0])
    R2, T2 = rigid_fit(P, P @ R.T + T)
    assert np.allclose(R2, R, atol=1e-12) and np.allclose(T2, T, atol=1e-12)


@pytest.fixture(scope="module")
def wgpu_engine():
    pytest.importorskip("wgpu")
    from dropsim.webgpu import engine
    from dropsim.webgpu.engine import EngineError

    try:
        return engine()
    except EngineError as exc:
        pytest.skip(f"no WebGPU adapter here: {exc}")


def _waving(dev, fit, seed=4):
    sc = Scene(capacity=3000, seed=seed, device=dev,
               params=SurfaceParams(trail_subdivision=1))
    b = sc.add_body(subdivide(plane(0.3), 3), resolution=128,
                    material=Material(pinning=0.05, mu_static=0.05))
    rest = b.atlas.vertices.copy()

    def wave(t):                   # a travelling wave, tilting as it goes, and a sway
        X = rest.copy()
        X[:, 1] += 0.03 * np.sin(25 * X[:, 0] - 12 * t) + 0.3 * X[:, 0] + 0.2 * X[:, 2]
        X[:, 0] += 0.02 * np.sin(7 * t)
        return X

    sc.set_deformation(b, wave, fit_rigid=fit)
    sc.scatter(b, 600, lambda rng, k: rng.uniform(1e-6, 3e-5, k))
    sc.add_air_droplets(np.c_[np.linspace(-0.1, 0.1, 20), np.full(20, 0.08), np.zeros(20)],
                        np.zeros((20, 3)), 2e-6)
    return sc


@pytest.mark.parametrize("fit", [True, False])
def test_a_deforming_body_on_the_webgpu_engine_is_the_warp_engines(wgpu_engine, fit):
    """The surface step in WGSL (the corners' motion as inertia and relative air, the
    surface's velocity given to a drop that leaves), the deform stage's tables uploaded, the
    air step the Warp kernel's: a waving, swaying plate with drops sliding, merging, laying
    trails and landing. The same counts of every event, the mass budget exact, 99 % of the
    droplets within 1e-4 m of the Warp engine's (float32 in another order)."""
    out = {}
    for dev in ("cpu", "wgpu"):
        sc = _waving(dev, fit)
        for _ in range(60):
            sc.step(1 / 300)
        out[dev] = sc
    a, w = out["cpu"], out["wgpu"]
    assert w.engine == "wgpu"
    ca, cw = a.counts(), w.counts()
    assert ca["attached_total"] >= 10 and ca["merged_total"] > 5
    assert cw == ca
    for sc in (a, w):
        mb = sc.mass_budget()
        assert mb["total"] == pytest.approx(mb["added"], rel=1e-12, abs=0)
    da, dw = a.droplets(), w.droplets()
    oa, ow = np.argsort(da["id"]), np.argsort(dw["id"])
    assert (da["id"][oa] == dw["id"][ow]).all()
    near = np.linalg.norm(dw["world"][ow] - da["world"][oa], axis=1) <= 1e-4
    assert near.mean() >= 0.99, near.mean()


def test_a_flapping_plate_throws_its_drop_on_the_webgpu_engine_too(wgpu_engine):
    got = {}
    for dev in ("cpu", "wgpu"):
        sc = Scene(capacity=100, params=NO_MERGE, device=dev)
        b = sc.add_body(plane(0.2), resolution=64,
                        material=Material(pinning=0.0, adhesion=0.0, mu_static=0.0))
        rest = b.atlas.vertices.copy()
        sc.set_deformation(b, lambda t: rest + [0.0, 3.0 * min(t, 0.05) - 30.0 * min(
            t, 0.05) ** 2 * (t > 0.04), 0.0], fit_rigid=False)
        sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
        for _ in range(60):
            sc.step(1 / 600)
        got[dev] = sc.droplets()
    assert got["wgpu"]["phase"][0] == AIR == got["cpu"]["phase"][0]
    assert np.abs(got["wgpu"]["world"] - got["cpu"]["world"]).max() < 1e-4


def test_bad_deformations_are_refused_with_the_reason():
    sc = Scene(capacity=10)
    b = sc.add_body(plane(0.2), resolution=32)
    with pytest.raises(DeformError, match=r"shape \(3, 3\)"):
        sc.set_deformation(b, lambda t: np.zeros((3, 3)))
    with pytest.raises(DeformError, match="not finite"):
        sc.set_deformation(b, lambda t: b.atlas.vertices * np.nan)
    with pytest.raises(ParameterError, match="callable"):
        from dropsim.deform import PointsFunction

        PointsFunction(3, plane(0.2))
    with pytest.raises(DeformError, match="no such file"):
        GltfAnimation("/nonexistent.glb")


def test_a_body_made_rigid_again_is_its_rest_shape_with_nothing_moving():
    sc = Scene(capacity=10, params=NO_MERGE)
    b = sc.add_body(plane(0.2), resolution=32, material=Material(pinning=0.0, mu_static=0.0))
    rest = b.atlas.vertices.copy()
    sc.set_deformation(b, lambda t: rest + [0.0, 0.0, 3.0 * t * t])
    for _ in range(5):
        sc.step(1 / 300)
    sc.set_deformation(b, None)
    sl = sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
    for _ in range(5):
        sc.step(1 / 300)
    assert np.abs(sc.model.surface.corner_vel.numpy()).max() == 0.0
    assert np.allclose(b.wp_mesh.points.numpy(), rest)
    assert np.abs(sc.droplets()["uv"][0] - 0.5).max() < 1e-7 and len(sl) == 1


# ---------------------------------------------------------------------------- glTF
def _morph_glb(path, V, F, UV, delta, times, weights):
    """A glTF of one mesh with one morph target and a weights animation (written here)."""
    import json as _json

    from dropsim.base.files import glb_pack

    blobs, views, accs = [], [], []

    def add(arr, comp, kind, target=None):
        b = np.ascontiguousarray(arr).tobytes()
        off = sum(len(x) for x in blobs)
        blobs.append(b + b"\0" * (-len(b) % 4))
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(b),
                      **({"target": target} if target else {})})
        acc = {"bufferView": len(views) - 1, "componentType": comp,
               "count": len(arr), "type": kind}
        if kind == "VEC3" and comp == 5126:
            acc["min"] = np.asarray(arr).min(0).tolist()
            acc["max"] = np.asarray(arr).max(0).tolist()
        accs.append(acc)
        return len(accs) - 1

    p = add(V.astype(np.float32), 5126, "VEC3", 34962)
    t = add(UV.astype(np.float32), 5126, "VEC2", 34962)
    d = add(delta.astype(np.float32), 5126, "VEC3", 34962)
    i = add(F.reshape(-1).astype(np.uint32), 5125, "SCALAR", 34963)
    ti = add(np.asarray(times, np.float32), 5126, "SCALAR")
    wo = add(np.asarray(weights, np.float32), 5126, "SCALAR")
    accs[ti]["min"], accs[ti]["max"] = [float(min(times))], [float(max(times))]
    js = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
          "nodes": [{"mesh": 0, "translation": [0.0, 0.1, 0.0]}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": p, "TEXCOORD_0": t},
                                      "indices": i, "targets": [{"POSITION": d}]}],
                      "weights": [0.0]}],
          "animations": [{"name": "bump", "channels": [{"sampler": 0, "target": {
              "node": 0, "path": "weights"}}], "samplers": [{"input": ti, "output": wo,
                                                               "interpolation": "LINEAR"}]}],
          "buffers": [{"byteLength": sum(len(x) for x in blobs)}],
          "bufferViews": views, "accessors": accs}
    path.write_bytes(glb_pack(js, b"".join(blobs)))
    _json.dumps(js)


def test_gltf_morph_targets_play_their_weights_clip(tmp_path):
    V, F, UV = _grid(5)
    delta = np.zeros_like(V)
    delta[:, 1] = 0.03 * np.exp(-((V[:, 0] ** 2 + V[:, 2] ** 2) / 0.003))
    _morph_glb(tmp_path / "bump.glb", V, F, UV, delta, [0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
    g = GltfAnimation(tmp_path / "bump.glb", "bump", loop=False)
    assert g.duration == pytest.approx(2.0)
    for t, w in ((0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (1.5, 0.5), (9.0, 0.0)):
        assert np.allclose(g.points(t), V + [0, 0.1, 0] + w * delta, atol=1e-6), t
    assert np.allclose(g.uvs[:, 1], 1.0 - UV[:, 1], atol=1e-6)        # glTF's v runs down
    with pytest.raises(DeformError, match="no animation clip 'walk'.*'bump'"):
        GltfAnimation(tmp_path / "bump.glb", "walk")
    with pytest.raises(DeformError, match="clips"):
        GltfAnimation(tmp_path / "bump.glb", 3)


def _have_bpy():
    import importlib.util

    return importlib.util.find_spec("bpy") is not None


@pytest.fixture(scope="module")
def waving_arm(tmp_path_factory):
    """examples/character/make_arm.py run with Blender as a module (bpy): the GLB and
    Blender's own deformed vertices at a few frames."""
    if not _have_bpy():
        pytest.skip("bpy (Blender as a module) is not installed: pip install -e '.[test]'")
    import subprocess
    import sys
    from pathlib import Path

    d = tmp_path_factory.mktemp("arm")
    script = Path(__file__).resolve().parents[1] / "examples" / "character" / "make_arm.py"
    r = subprocess.run([sys.executable, str(script), str(d / "arm.glb"), "--evaluated",
                        str(d / "blender.npz")], capture_output=True, text=True, timeout=300,
                       cwd=d)
    assert r.returncode == 0, r.stderr[-2000:]
    return d


def test_a_gltf_skin_deforms_as_blender_deforms_it(waving_arm):
    g = GltfAnimation(waving_arm / "arm.glb")
    ev = np.load(waving_arm / "blender.npz")
    rest = ev["rest"]
    # each glTF vertex is one of Blender's (split at UV seams): match them by rest position
    key = {tuple(np.round(p, 6)): k for k, p in enumerate(rest)}
    idx = np.array([key[tuple(np.round(p, 6))] for p in g.base])
    for frame in (5, 10, 13, 20):
        want = ev[f"f{frame}"][idx]
        assert np.abs(want - rest[idx]).max() > 0.05                  # it moved
        assert np.abs(g.points((frame - 1) / 24.0) - want).max() < 1e-5


def test_rain_on_a_waving_skinned_arm_from_a_scene_file(waving_arm, tmp_path):
    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import build_scene, load_scene

    (tmp_path / "scene.toml").write_text(
        '[simulation]\nfps = 24\nsubsteps = 8\nframes = 12\ncapacity = 4000\nseed = 1\n'
        '[environment]\nkill_plane = -1.0\n'
        f'[[bodies]]\nname = "arm"\nmesh = "{waving_arm / "arm.glb"}"\n'
        'animation = "0"\nloop = true\nresolution = 128\n'
        '[bodies.material]\npinning = 0.8\n'
        '[[emitters]]\ntype = "rain"\nintensity = 400\nheight = 0.9\nsize = [0.3, 0.3]\n'
        'center = [0.0, 0.0]\nd_min = 1e-3\nd_max = 3e-3\n')
    spec = load_scene(tmp_path / "scene.toml")
    sc = build_scene(spec)
    assert sc.bodies[0].deformation is not None
    for _ in sc.run_frames(spec.frames, spec.dt, spec.substeps):
        pass
    c, mb = sc.counts(), sc.mass_budget()
    assert c["attached_total"] > 5
    assert mb["total"] == pytest.approx(mb["added"], rel=1e-12, abs=0)
    d = sc.droplets()
    on = d["phase"] == SURFACE
    assert on.any()
    # the drops on the arm are on its surface as it is now (within a drop's height)
    from dropsim.geometry.bvh import closest_points

    from dropsim.backend import warp

    wp = warp()
    body = sc.bodies[0]
    M = body.matrix(sc.time)
    obj = (d["world"][on] - M[:3, 3]) @ M[:3, :3]
    X = body.points(sc.time)
    now = wp.Mesh(points=wp.array(X.astype(np.float32), dtype=wp.vec3, device=sc.device),
                  indices=wp.array(body.atlas.faces.reshape(-1).astype(np.int32),
                                   dtype=wp.int32, device=sc.device))
    f, bary = closest_points(now, obj, sc.device)
    near = np.einsum("nk,nkd->nd", bary, X[body.atlas.faces[f]])
    assert np.linalg.norm(near - obj, axis=1).max() < 1e-4
    out = tmp_path / "run"
    run_to_folder(spec, out)
    assert (out / "arm_points.0012.npy").is_file()


def test_the_update_kernels_give_the_numpy_twins_tables_on_a_bent_bunny():
    """The surface model's rows of a deforming body from the kernels (float32) against
    :func:`dropsim.deform.deformed_tables` (numpy, float64) on the bunny's xatlas atlas (its
    seams' hinge rotations too), bent: positions and unit vectors within 1e-5, the Jacobians
    and their inverses within 1e-4 of their largest, the shape operators (curvature, 1/m)
    within 1e-3 of their largest."""
    from dropsim import shapes

    sc = Scene(capacity=10)
    b = sc.add_body(shapes.bunny(), resolution=128)
    rest = b.atlas.vertices.copy()
    ext = np.ptp(rest, axis=0).max()

    def bend(t):
        X = rest.copy()
        X[:, 1] += 0.1 * (X[:, 0] / ext) ** 2 * ext
        X[:, 2] *= 1.0 + 0.2 * X[:, 1] / ext
        return X

    d = sc.set_deformation(b, bend, fit_rigid=False)
    sc.step(1e-3)
    X = d.object_points(0.0)
    want = d.tables(X)
    s = sc.model.surface
    F = len(b.atlas.faces)
    for name, tol, rel in (("corner_pos", 1e-6, False), ("corner_nrm", 1e-5, False),
                           ("face_normal", 1e-5, False), ("face_T", 1e-5, False),
                           ("face_B", 1e-5, False), ("face_J", 1e-4, True),
                           ("face_pinv", 1e-4, True), ("face_shape", 1e-3, True),
                           ("he_rot", 1e-5, False)):
        got = getattr(s, name).numpy().astype(float)
        w = np.asarray(want[name], float).reshape(got.shape)
        scale = np.abs(w).max() if rel else 1.0
        assert np.abs(got - w).max() <= tol * scale, name
    assert len(b.atlas.he_face) > 100 and F > 3000
    # at rest the kernels give the baked tables
    sc2 = Scene(capacity=10)
    b2 = sc2.add_body(shapes.bunny(), resolution=128)
    baked = {k: getattr(sc2.model.surface, k).numpy().copy() for k in ("corner_nrm", "face_T",
                                                                         "face_shape", "he_rot")}
    sc2.set_deformation(b2, lambda t: b2.atlas.vertices, fit_rigid=False)
    sc2.step(1e-3)
    for k, v in baked.items():
        got = getattr(sc2.model.surface, k).numpy()
        assert np.abs(got - v).max() <= (1e-3 * np.abs(v).max() if k == "face_shape" else 1e-5), k


def test_the_viewer_streams_a_deforming_bodys_surface_each_frame(tmp_path):
    from dropsim.io.scenefile import load_scene
    from dropsim.viewer.session import LiveSim, unpack

    V, F, UV = _grid(8)
    for k in range(4):
        X = V.copy()
        X[:, 1] += 0.02 * k * np.sin(15 * X[:, 0])
        _write_obj(tmp_path / f"leaf.{k:03d}.obj", X, F, UV)
    (tmp_path / "scene.toml").write_text(
        '[simulation]\nfps = 10\nsubsteps = 3\nframes = 4\ncapacity = 200\n'
        '[[bodies]]\nname = "leaf"\nmesh = "leaf.###.obj"\nresolution = 64\n')
    sim = LiveSim(load_scene(tmp_path / "scene.toml"), resolution=64)
    mesh_head, mesh_blob = unpack(sim.mesh_message(0))
    rest = np.frombuffer(mesh_blob[slice(mesh_head["position"][0], sum(mesh_head["position"]))],
                         "<f4").reshape(-1, 3)
    got = []
    for _ in range(2):
        sim.step_frame()
        h, blob = unpack(sim.frame_message())
        b = h["bodies"][0]
        o, n = b["points"]
        P = np.frombuffer(blob[o:o + n], "<f4").reshape(-1, 3)
        assert P.shape == rest.shape
        o, n = b["normals"]
        N = np.frombuffer(blob[o:o + n], "<f4").reshape(-1, 3)
        assert np.allclose(np.linalg.norm(N, axis=1), 1.0, atol=1e-5)
        got.append(P)
    assert np.abs(got[1] - got[0]).max() > 1e-3            # it moved between the frames
    assert np.abs(got[0] - rest).max() > 1e-4


def _leaf_scene(tmp_path, extra="", mesh="leaf.###.obj", frames=6):
    V, F, UV = _grid(6)
    for k in range(5):
        X = V.copy()
        X[:, 1] += 0.01 * k * np.sin(12 * X[:, 0])
        _write_obj(tmp_path / f"leaf.{k:03d}.obj", X, F, UV)
    p = tmp_path / "scene.toml"
    p.write_text(f'[simulation]\nfps = 30\nsubsteps = 4\nframes = {frames}\ncapacity = 500\n'
                 '[outputs]\ncheckpoint_frames = 3\n'
                 f'[[bodies]]\nname = "leaf"\nmesh = "{mesh}"\nresolution = 64\n{extra}'
                 '[bodies.material]\npinning = 0.2\n'
                 '[[emitters]]\ntype = "condensation"\nbody = "leaf"\ncount = 40\n'
                 'median_diameter = 3e-3\n')
    return p


@pytest.mark.parametrize("extra, mesh, match", [
    ('sequence_fps = 0\n', "leaf.###.obj", "sequence_fps"),
    ('sequence_fps = nan\n', "leaf.###.obj", "sequence_fps"),
    ('sequence_fps = 24\n', "leaf.000.obj", "not a sequence"),
    ('animation = "walk"\n', "leaf.###.obj", "only a glTF"),
    ('loop = "yes"\n', "leaf.###.obj", "loop"),
    ('', "missing.####.obj", "0 file"),
    ('fit_rigid = 2\n', "leaf.###.obj", "fit_rigid"),
])
def test_a_bad_deforming_body_in_a_scene_file_is_refused_by_name(tmp_path, extra, mesh, match):
    from dropsim.io.scenefile import SceneError, load_scene

    p = _leaf_scene(tmp_path, extra, mesh)
    with pytest.raises(SceneError, match=match):
        load_scene(p)


def test_a_sequence_with_a_nan_frame_or_a_torn_surface_is_refused(tmp_path):
    from dropsim.io.scenefile import SceneError, build_scene, load_scene

    p = _leaf_scene(tmp_path)
    V, F, UV = _grid(6)
    X = V.copy()
    X[3, 1] = np.nan
    _write_obj(tmp_path / "leaf.004.obj", X, F, UV)
    with pytest.raises(SceneError, match=r"leaf\.004\.obj: NaN"):
        build_scene(load_scene(p))
    # two vertices that share a position in the first frame (a UV seam of a file that
    # splits them) come apart later: the surface tears, a topology change
    V2 = np.r_[V, V[[2]]]
    F2 = F.copy()
    F2[F2 == 2] = np.where(np.arange((F2 == 2).sum()) % 2 == 0, 2, len(V))
    UV2 = np.r_[UV, UV[[2]]]
    for k in range(5):
        X = V2.copy()
        X[-1, 1] += 0.01 * k
        _write_obj(tmp_path / f"leaf.{k:03d}.obj", X, F2, UV2)
    with pytest.raises(SceneError, match=r"leaf\.001\.obj vertices .* tears open"):
        build_scene(load_scene(p))


def test_a_deforming_run_resumes_byte_for_byte(tmp_path):
    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import load_scene

    spec = load_scene(_leaf_scene(tmp_path, "loop = true\n"))
    run_to_folder(spec, tmp_path / "a")
    run_to_folder(spec, tmp_path / "b", frames=3)
    run_to_folder(spec, tmp_path / "b", resume=True)
    for f in (4, 6):
        for name in (f"leaf_points.{f:04d}.npy", f"leaf_height.{f:04d}.exr"):
            assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_export_mesh_writes_a_deforming_body_as_it_is_at_a_frame(tmp_path):
    import trimesh

    from dropsim.base.safety import FileProblem
    from dropsim.cli.export_mesh import run_export_mesh
    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import load_scene

    spec = load_scene(_leaf_scene(tmp_path, frames=4))
    run_to_folder(spec, tmp_path / "run")
    paths = run_export_mesh(tmp_path / "run", tmp_path / "meshes", frame=4)
    assert sorted(p.name for p in paths) == ["leaf.0004.glb", "leaf.0004.obj"]
    pts = np.load(tmp_path / "run" / "leaf_points.0004.npy")
    m = trimesh.load(tmp_path / "meshes" / "leaf.0004.obj", process=False, force="mesh")
    # (the OBJ's vertices are the atlas's, in its order)
    assert np.abs(np.asarray(m.vertices) - pts).max() < 1e-6
    rest = run_export_mesh(tmp_path / "run", tmp_path / "rest")
    r = trimesh.load(rest[0], process=False, force="mesh")
    assert np.abs(np.asarray(r.vertices) - pts).max() > 1e-4          # the rest shape differs
    with pytest.raises(FileProblem, match="no frame 9"):
        run_export_mesh(tmp_path / "run", tmp_path / "x", frame=9)
    np.save(tmp_path / "run" / "leaf_points.0003.npy", np.zeros((3, 3), np.float32))
    with pytest.raises(FileProblem, match="damaged"):
        run_export_mesh(tmp_path / "run", tmp_path / "x", frame=3)


def _rigid_as_files(tmp_path, mesh, T, fps, frames):
    """One OBJ a frame of ``mesh`` moved by T (corners written per face, UVs with them, so
    the file keeps its vertex order), read back as a MeshSequence."""
    V, F = mesh.vertices, mesh.faces
    UVf = mesh.uvs[mesh.face_uvs]
    for k in range(frames):
        M = T(k / fps)
        X = V @ M[:3, :3].T + M[:3, 3]
        lines = [f"v {x:.12f} {y:.12f} {z:.12f}" for x, y, z in X]
        lines += [f"vt {u:.12f} {v:.12f}" for u, v in UVf.reshape(-1, 2)]
        lines += [f"f {a + 1}/{3 * i + 1} {b + 1}/{3 * i + 2} {c + 1}/{3 * i + 3}"
                  for i, (a, b, c) in enumerate(F)]
        (tmp_path / f"p{int(fps)}.{k:04d}.obj").write_text("\n".join(lines) + "\n")
    return MeshSequence(tmp_path / f"p{int(fps)}.####.obj", fps=fps)


def _rigid_vs_sequence(mesh, T, seq, steps=60, dt=1 / 300):
    from dropsim.params import Environment

    out = []
    for kind in ("rigid", "sequence"):
        sc = Scene(capacity=100, params=NO_MERGE, environment=Environment(kill_plane=-10.0))
        if kind == "rigid":
            b = sc.add_body(mesh, resolution=128, material=Material(pinning=0.1), transform=T)
        else:
            b = sc.add_body(seq.rest_mesh("p"), resolution=128, material=Material(pinning=0.1))
            sc.set_deformation(b, seq)
        sc.add_droplets(b, UV, MASS)
        for _ in range(steps):
            sc.step(dt)
        d = sc.droplets()
        o = np.argsort(d["id"])
        out.append((d["world"][o], d["phase"][o]))
    (a, pa), (s, ps) = out
    assert (pa == ps).all() and (pa == SURFACE).sum() >= 2
    return float(np.abs(s - a).max())


def test_a_uniformly_accelerated_plate_as_mesh_files_gives_the_rigid_bodys_droplets(tmp_path):
    """The sequence's cubics reproduce a uniform acceleration exactly (its end tangents the
    parabola's): a plate at 0.5 m/s accelerating at 2 m/s^2, one OBJ a frame at 30 fps,
    gives the droplets of the same motion as a rigid body within 1e-6 m after 0.2 s."""
    mesh = _tilted(25.0, 0.3)
    T = (lambda t: np.array([[1, 0, 0, 0.5 * t + t * t], [0, 1, 0, 0], [0, 0, 1, 0],
                             [0, 0, 0, 1.0]]))
    assert _rigid_vs_sequence(mesh, T, _rigid_as_files(tmp_path, mesh, T, 30.0, 16)) < 1e-6


def test_a_spinning_plate_as_mesh_files_converges_to_the_rigid_bodys_droplets(tmp_path):
    """A plate spinning at 3 rad/s (a Spin) written one OBJ a frame: between frames the cubics
    bend the turn a little, an error of the second order in the turn per frame in the frame's
    angular acceleration: the fitted pose is within 1e-4 of the Spin's at 30 fps (0.1 rad a
    frame) and 4 times closer (or more) at 60; the droplets agree with the rigid body's
    within 1 mm after 0.2 s (they travel 10 cm; sliding drops amplify float32 round-off: the
    same spin given as an exact function of time lands 0.2-0.3 mm off too)."""
    from dropsim.deform import DeformedBody
    from dropsim.geometry.atlas import bake
    from dropsim.geometry.transforms import Spin

    mesh = _tilted(25.0, 0.3)
    T = Spin((0.0, 3.0, 0.0))
    errs = []
    for fps, n in ((30.0, 16), (60.0, 31)):
        seq = _rigid_as_files(tmp_path, mesh, T, fps, n)
        d = DeformedBody(seq, bake(seq.rest_mesh("p"), 32))
        errs.append(max(np.abs(d.pose(t) - T(t)).max() for t in np.linspace(0, 0.3, 37)))
        assert _rigid_vs_sequence(mesh, T, seq) < 1e-3
    assert errs[0] < 1e-4 and errs[0] / errs[1] > 4.0, errs


def test_info_checks_a_deforming_bodys_points_and_names_what_is_wrong(tmp_path):
    """`dropsim info` on BODY_points.####.npy files: (V, 3) floats are valid; NaN, another
    shape, Python objects and a damaged file are each a problem naming the file and why."""
    from dropsim.io.info import inspect

    np.save(tmp_path / "ok.npy", np.zeros((5, 3), np.float32))
    assert inspect(tmp_path / "ok.npy") == ({"path": str(tmp_path / "ok.npy"),
                                             "kind": "deforming body's points", "vertices": 5}, [])
    np.save(tmp_path / "nan.npy", np.array([[np.nan, 0.0, 0.0]]))
    np.save(tmp_path / "flat.npy", np.zeros((4, 2)))
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    (tmp_path / "cut.npy").write_bytes(b"garbage")
    for name, why in (("nan", "NaN or infinite points"), ("flat", "of shape (4, 2)"),
                      ("obj", "holds object"), ("cut", "not a readable .npy")):
        _, probs = inspect(tmp_path / f"{name}.npy")
        assert len(probs) == 1 and f"{name}.npy" in probs[0] and why in probs[0], probs
