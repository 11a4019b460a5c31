"""The WebGPU engine (``dropsim.webgpu``): its adapter choice, its errors, and the maps' image
passes in WGSL against the numpy engine (the reference) on the same raw images: the closing
to the bit, the blur, levels and normals to float32 round-off.

They run on whatever adapter wgpu offers: on a machine without a GPU, Mesa's lavapipe
(Debian's mesa-vulkan-drivers, which CI installs); where there is none at all they are
skipped with the reason."""

from __future__ import annotations

import numpy as np
import pytest

from dropsim.params import MapParams
from dropsim.maps.painter import Painter
from dropsim.scene import Scene
from dropsim.webgpu.engine import ADAPTER_ORDER, Engine, EngineError, _rank

from conftest import baked


@pytest.fixture(scope="module")
def eng():
    from dropsim.webgpu import engine

    try:
        return engine()
    except EngineError as exc:
        pytest.skip(f"no WebGPU adapter here: {exc}")


def test_adapters_are_ranked_discrete_integrated_virtual_cpu_and_native_apis_first():
    infos = [{"adapter_type": "CPU", "backend_type": "Vulkan"},
             {"adapter_type": "IntegratedGPU", "backend_type": "OpenGL"},
             {"adapter_type": "IntegratedGPU", "backend_type": "Metal"},
             {"adapter_type": "DiscreteGPU", "backend_type": "D3D12"},
             {"adapter_type": "Unknown", "backend_type": "Vulkan"},
             {"adapter_type": "VirtualGPU", "backend_type": "Vulkan"}]
    order = sorted(range(len(infos)), key=lambda k: _rank(infos[k]))
    assert [infos[k]["adapter_type"] for k in order] == [
        "DiscreteGPU", "IntegratedGPU", "IntegratedGPU", "VirtualGPU", "CPU", "Unknown"]
    assert infos[order[1]]["backend_type"] == "Metal"        # Metal before OpenGL
    assert ADAPTER_ORDER[0] == "DiscreteGPU"


def test_the_engine_says_which_adapter_it_got_and_refuses_a_name_that_matches_none(eng):
    assert eng.name and "(" in eng.name and eng.info.get("adapter_type") in (
        *ADAPTER_ORDER, "Unknown")
    with pytest.raises(EngineError, match=r"DROPSIM_WGPU_ADAPTER='no such gpu' matches no "
                                          r"adapter \(there are: .+\)"):
        Engine("no such gpu")
    with pytest.raises(EngineError, match="no WGSL program 'nothing'"):
        eng.program("nothing")


def test_a_program_runs_and_reads_back_what_it_wrote(eng):
    """gutter_fill on a hand-made image: a gutter texel takes its partner's value, the others
    keep theirs, plane by plane."""
    R = 8
    img = np.arange(2 * R * R, dtype=np.float32)
    src = np.full(R * R, -1, np.int32)
    src[3], src[17] = 60, 5
    e = eng
    a, s, out = e.buffer(img), e.buffer(src), e.buffer(size=img.nbytes)
    e.run("gutter_fill", (1, 1, 2), e.uniform(R, 0, 0, 0), a, s, out)
    got = e.read(out, np.float32, (2, R * R))
    want = img.reshape(2, -1).copy()
    want[:, 3], want[:, 17] = want[:, 60], want[:, 5]
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("r", range(1, 9))
def test_the_wgsl_closing_is_opencvs_dilation_and_erosion_to_the_bit(eng, r):
    """morph_widen.wgsl and morph_rows.wgsl in the steps of bridge.py's disc_plan, with
    OpenCV's disc of radius r (every radius one pass uses), against cv2.dilate and cv2.erode on
    an image with ties, zeros, negative and isolated texels, the borders included."""
    import cv2

    from dropsim.webgpu.maps import morph_steps, run_morph

    R = 37
    se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    rng = np.random.default_rng(r)
    img = np.where(rng.random((R, R)) < 0.7, 0.0, rng.integers(0, 5, (R, R)) / 4.0)
    img[0, 0], img[-1, -1], img[18, 26] = 2.0, 3.0, -1.0
    img = img.astype(np.float32)
    e = eng
    x, y = e.buffer(img), e.buffer(size=img.nbytes)
    wide = [e.buffer(size=img.nbytes), e.buffer(size=img.nbytes)]
    groups = ((R + 7) // 8, (R + 7) // 8, 1)
    for erode, ref in ((0, cv2.dilate(img, se)), (1, cv2.erode(img, se))):
        run_morph(e, groups, morph_steps(e, se, R, erode), x, y, wide)
        np.testing.assert_array_equal(e.read(y, np.float32, (R, R)), ref)


def _maps(atlas, n, seed, mass, **kw):
    sc = Scene(capacity=2000, seed=seed)
    b = sc.add_body(atlas)
    sc.scatter(b, n, lambda rng, k: rng.uniform(mass / 30, mass, k))
    return {be: Painter.for_body(sc, b, MapParams(backend=be, **kw)).paint(0.1)
            for be in ("numpy", "wgpu")}


@pytest.mark.slow
@pytest.mark.parametrize("mesh, R, mass, kw", [
    ("bunny", 256, 3e-6, {}),                                # seams everywhere
    ("icosphere", 100, 4e-5, {"bridge_radius": 2.5}),        # a size no tile divides
    ("bunny", 128, 3e-5, {"bridge_radius": 12.0}),           # a closing in two discs
    ("icosphere", 128, 4e-5, {"bridge": False, "normal_strength": 3.0}),
])
def test_wgsl_maps_are_the_numpy_engines_maps(eng, mesh, R, mass, kw):
    """The painter with backend="wgpu" (splat, bridge, normals in WGSL) against
    backend="numpy" on the same droplets, every texel, the gutter included: within float32
    round-off (the splat's cube root and square roots are the GPU's) but for contact-line
    texels (see _close_enough)."""
    _, atlas = (baked(mesh, R, radius=0.05, subdivisions=3) if mesh == "icosphere" else
                baked(mesh, R))
    m = _maps(atlas, 300, 4, mass, **kw)
    a, w = m["numpy"], m["wgpu"]
    assert float(a.height.max()) > 0 and (a.coverage > 0).sum() > 200
    _close_enough(a, w, mesh, 1)
    assert np.abs(a.normal[..., :2]).max() > 0.05          # (the normals do tilt)


def test_every_wgsl_program_builds_with_one_main_and_its_bindings_in_group_0(eng):
    """Every program in webgpu/wgsl/ (the lib_*.wgsl files are included by others) compiles
    on the adapter (naga, then the driver) with its includes, has one ``@compute fn main``
    and at most 8 storage buffers (a browser's default limit)."""
    import re

    from dropsim.webgpu import WGSL_DIR

    from dropsim.webgpu.engine import wgsl_source

    files = [f for f in sorted(WGSL_DIR.glob("*.wgsl")) if not f.name.startswith("lib_")]
    assert len(files) >= 5
    for f in files:
        text = wgsl_source(f.stem)
        assert len(re.findall(r"@compute", text)) == 1 and "fn main(" in text, f.name
        assert len(re.findall(r"var<storage", text)) <= 8, f.name
        assert all(g == "0" for g in re.findall(r"@group\((\d+)\)", text)), f.name
        eng.program(f.stem)


def _close_enough(a, w, what, frame, flips=5e-4):
    """The WGSL maps against the numpy ones: float32 round-off everywhere (height within
    1e-4 of its peak, normals within 3e-4, coverage and wetness within 1e-4), except at most a
    fraction ``flips`` of the texels, on contact lines, where the two engines round ``d < a``
    (a texel's distance against the contact radius) differently."""
    hmax = max(float(a.height.max()), 1e-30)
    for key, tol in (("height", 1e-4 * hmax), ("coverage", 1e-4), ("normal", 3e-4),
                     ("wetness", 1e-4)):
        x, y = getattr(a, key), getattr(w, key)
        bad = np.abs(x - y) > tol
        if bad.ndim == 3:
            bad = bad.any(axis=-1)
        assert bad.mean() <= flips, f"{what}, frame {frame}: {key} differs at {bad.sum()} texels"


@pytest.mark.slow
@pytest.mark.parametrize("mesh, R, profile", [("bunny", 128, "cap"), ("icosphere", 96, "paper")])
def test_the_wgsl_painter_follows_the_numpy_painter_while_droplets_slide(eng, mesh, R, profile):
    """Splat, strokes, bridge, normals, gutter and wetness all in WGSL, frame after frame
    while unpinned droplets slide, merge and cross seams, against the numpy engine painting
    the same frames (which redraws only what changed)."""
    from dropsim.params import Material

    _, atlas = (baked(mesh, R, radius=0.05, subdivisions=3) if mesh == "icosphere" else
                baked(mesh, R))
    sc = Scene(capacity=3000, seed=2)
    b = sc.add_body(atlas, material=Material(pinning=0.0))
    sc.scatter(b, 400, lambda rng, n: rng.uniform(1e-7, 2e-5, n))
    pa = Painter.for_body(sc, b, MapParams(backend="numpy", profile=profile))
    pw = Painter.for_body(sc, b, MapParams(backend="wgpu", profile=profile))
    moved = 0
    for f in range(5):
        before = sc.pool.uv.numpy().copy()
        for _ in range(3):
            sc.step(1 / 180)
        moved += int((sc.pool.uv.numpy() != before).any(axis=1).sum())
        a, w = pa.paint(1 / 60), pw.paint(1 / 60)
        _close_enough(a, w, mesh, f)
    assert moved > 200 and (a.wetness > a.coverage + 0.05).sum() > 100    # (strokes drawn)
    assert pw.changed_tiles()["splat"] == pw.changed_tiles()["tiles"]


@pytest.mark.slow
def test_a_wgpu_run_resumed_from_its_checkpoint_is_the_run_that_never_stopped(eng, tmp_path):
    """`[maps] backend = "wgpu"` in a scene file: `simulate` paints every frame in WGSL; a
    run stopped at its checkpoint and resumed (the strokes' memory restored from state.npz)
    writes the bytes of the run that went straight through."""
    import shutil

    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import load_scene

    text = """
name = "gpu"
[simulation]
fps = 30
substeps = 3
frames = {frames}
seed = 4
capacity = 2000
[[bodies]]
mesh = "builtin:plane"
name = "plate"
resolution = 64
rotate = [60, 0, 0]
[bodies.material]
pinning = 0.0
[[emitters]]
type = "condensation"
body = "plate"
count = 80
median_diameter = 0.004
[maps]
backend = "wgpu"
[outputs]
checkpoint_frames = 3
"""

    def scene(frames):
        p = tmp_path / f"gpu{frames}.toml"
        p.write_text(text.format(frames=frames))
        return load_scene(p)

    def outputs(run):
        skip = ("manifest.json", "state.npz", "summary.json", ".dropsim-run")
        return {f.name: f.read_bytes() for f in sorted(run.iterdir())
                if f.is_file() and f.name not in skip}

    run_to_folder(scene(6), tmp_path / "straight")
    run_to_folder(scene(3), tmp_path / "cut")
    run_to_folder(scene(6), tmp_path / "cut", resume=True)
    a, b = outputs(tmp_path / "straight"), outputs(tmp_path / "cut")
    assert sorted(a) == sorted(b) and len([k for k in a if k.startswith("plate_")]) == 24
    assert a == b
    shutil.rmtree(tmp_path / "cut")


@pytest.mark.parametrize("n", [1, 255, 512, 513, 4097, 300_001])
def test_the_wgsl_prefix_sum_is_numpys_exclusive_cumsum(eng, n):
    """scan_block + scan_add (one, two and three levels of 512-element blocks) against
    numpy on random counts, sizes on and off the block edges."""
    from dropsim.webgpu.grid import scan

    x = np.random.default_rng(n).integers(0, 9, n).astype(np.uint32)
    buf = eng.buffer(x)
    scan(buf, n, eng)
    want = np.concatenate([[0], np.cumsum(x)[:-1]]).astype(np.uint32)
    np.testing.assert_array_equal(eng.read(buf, np.uint32, (n,)), want)


@pytest.mark.parametrize("case", ["scattered", "clustered", "one cell", "wrapped", "groups"])
def test_the_wgsl_grid_holds_each_cells_points_in_index_order(eng, case):
    """The counting sort against numpy's grouping: every cell's start, count and points (in
    index order, so the same on every run), points of negative group left out; points kept a
    twentieth of a cell away from cell borders (the GPU's division may round 2.5 ulp)."""
    from dropsim.webgpu.grid import Grid

    rng = np.random.default_rng(len(case))
    dim, cell, n = 8, 0.01, 3000
    if case == "one cell":
        idx = np.zeros((n, 3), int) + 3
    elif case == "clustered":
        idx = np.clip(rng.normal(4, 0.8, (n, 3)).astype(int), 0, 7)
    elif case == "wrapped":                   # cells beyond the grid and below zero wrap
        idx = rng.integers(-20, 20, (n, 3))
    else:
        idx = rng.integers(0, dim, (n, 3))
    pts = ((idx + rng.uniform(0.05, 0.95, (n, 3))) * cell).astype(np.float32)
    groups = np.zeros(n, np.int32)
    if case == "groups":
        groups[rng.random(n) < 0.3] = -1
    g = Grid(dim, n + 10, eng)
    for _ in range(2):                        # (built twice: the same grid)
        g.build(pts, groups, n, cell)
        got = g.read()
        w = np.mod(idx, dim)
        key = w[:, 0] + dim * (w[:, 1] + dim * w[:, 2])
        key[groups < 0] = -1
        np.testing.assert_array_equal(got["cell_of"], key)
        counts = np.bincount(key[key >= 0], minlength=dim ** 3)
        np.testing.assert_array_equal(got["counts"], counts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        np.testing.assert_array_equal(got["starts"], starts)
        keep = np.flatnonzero(key >= 0)
        want = keep[np.argsort(key[keep], kind="stable")]
        np.testing.assert_array_equal(got["sorted"][:len(want)], want)
    with pytest.raises(ValueError, match="cell=0.0"):
        g.build(pts, groups, n, 0.0)


def _air_case(seed, drag_law, wind, spin):
    """A scene of a tilted plate and the bunny (spinning or not) with air droplets of 0.05 to
    40 mg scattered above and around them, some falling fast, some rising, some leaving the
    scene's bounds; its pool arrays before one air step."""
    from dropsim import shapes
    from dropsim.geometry.transforms import Spin, rigid
    from dropsim.params import Environment

    rng = np.random.default_rng(seed)
    sc = Scene(capacity=4000, seed=seed,
               environment=Environment(drag_law=drag_law, wind=wind, bounds=1.0))
    plate = rigid((0.0, 0.1, 0.0), (35.0, 0.0, 10.0))
    plate[:3, :3] *= 0.4
    sc.add_body(shapes.builtin("plane"), resolution=64, transform=plate)
    sc.add_body(shapes.builtin("bunny"), resolution=64,
                transform=(Spin((0.0, 3.0, 0.5), translate=(0.25, 0.2, 0.1),
                                velocity=(5.0, 25.0, 0.0) if spin == "moving" else (0, 0, 0))
                           if spin else rigid((0.25, 0.2, 0.1))))
    n = 3000
    x = np.column_stack([rng.uniform(-0.3, 0.45, n), rng.uniform(0.1, 0.6, n),
                         rng.uniform(-0.25, 0.35, n)])
    x[:50, 0] = rng.uniform(0.995, 0.9999, 50)                # about to leave the bounds
    for b, k in ((0, slice(100, 900)), (1, slice(900, 1700))):   # just above the surfaces
        M = sc.bodies[b].matrix(0.0)
        vs = sc.bodies[b].atlas.vertices[rng.integers(0, len(sc.bodies[b].atlas.vertices),
                                                      k.stop - k.start)]
        x[k] = vs @ M[:3, :3].T + M[:3, 3] + np.column_stack(
            [rng.normal(0, 0.003, k.stop - k.start), rng.uniform(0.001, 0.03, k.stop - k.start),
             rng.normal(0, 0.003, k.stop - k.start)])
    v = np.column_stack([rng.normal(0, 1.5, n), rng.uniform(-40, 3, n), rng.normal(0, 1.5, n)])
    v[:50, 0] = rng.uniform(8.0, 20.0, 50)
    m = 10 ** rng.uniform(-7.3, -4.4, n)
    sc.add_air_droplets(x, v, m)
    return sc


@pytest.mark.slow
@pytest.mark.parametrize("seed, drag_law, wind, spin", [
    (1, "raindrop", (0.0, 0.0, 0.0), False),
    (2, "sphere", (3.0, 0.0, -1.0), True),
    (3, "none", (0.0, 0.0, 0.0), False),
    (4, "raindrop", (0.0, 0.0, 0.0), "moving"),       # the bunny rising at 25 m/s, turning
])
def test_the_wgsl_air_step_is_the_warp_air_step(eng, seed, drag_law, wind, spin):
    """One air step in WGSL against the Warp engine's on 3,000 droplets (every drag law, wind,
    a spinning body, one rising at 25 m/s, 1 ms and 20 ms steps): the same droplets land on the same bodies and
    faces at the same points (within 1e-5 m, barycentrics within 1e-4) with the same hit
    velocity, the same are lost, and the rest fly on to the same state (relative 1e-5)."""
    from dropsim.physics.pool import AIR, FREE, SURFACE
    from dropsim.webgpu.air import FLYING, LANDED, LOST, AirStep

    for dt in (1e-3, 2e-2):
        sc = _air_case(seed, drag_law, wind, spin)
        m_, s_, c_ = sc.model, sc.state, sc.control
        sc.emit.step(m_, s_, c_, dt)
        sc.body_frames.step(m_, s_, c_, dt)
        pool = sc.pool
        before = {k: getattr(pool, k).numpy().copy()
                  for k in ("position", "velocity", "mass", "phase", "accel", "age")}
        ab = m_.air_bodies
        frames = (ab.rot.numpy(), ab.trans.numpy(), ab.lin_vel.numpy(), ab.ang_vel.numpy())
        sc.air.step(m_, s_, c_, dt)
        ap = sc.air.params(m_, s_, c_, dt)
        meshes = [(b.atlas.vertices, b.atlas.faces) for b in sc.bodies]
        gpu = AirStep(meshes, [b.face_offset for b in sc.bodies], pool.capacity, eng)
        got = gpu.step(ap, frames, before["position"], before["velocity"],
                       before["mass"].astype(np.float32), before["phase"], before["accel"],
                       before["age"])
        was_air = before["phase"] == AIR
        ph = pool.phase.numpy()
        landed, lost, flying = (was_air & (ph == SURFACE), was_air & (ph == FREE),
                                was_air & (ph == AIR))
        assert landed.sum() > 100 and flying.sum() > 100 and lost.sum() >= 50, dt
        np.testing.assert_array_equal(got["status"][landed], LANDED)
        np.testing.assert_array_equal(got["status"][lost], LOST)
        np.testing.assert_array_equal(got["status"][flying], FLYING)
        np.testing.assert_array_equal(got["face"][landed], pool.face.numpy()[landed])
        np.testing.assert_array_equal(got["body"][landed], pool.body.numpy()[landed])
        # the hit point, in each body's object space as the Warp engine keeps it
        pos = pool.position.numpy()
        for b in range(len(sc.bodies)):
            sel = landed & (got["body"] == b)
            obj = (got["x"][sel] - frames[1][b]) @ frames[0][b]
            np.testing.assert_allclose(obj, pos[sel], atol=1e-5)
        cuv = m_.corner_tables()[0].numpy().reshape(-1, 3, 2)
        f = got["face"][landed]
        uv = np.einsum("nk,nkj->nj", got["bary"][landed], cuv[f])
        np.testing.assert_allclose(uv, pool.uv.numpy()[landed], atol=1e-4)
        for k, key in (("x", "position"), ("v", "velocity"), ("accel", "accel")):
            want = getattr(pool, key).numpy()[flying]
            scale = np.abs(want).max()
            np.testing.assert_allclose(got[k][flying], want, atol=1e-5 * scale, rtol=1e-5)
        np.testing.assert_allclose(got["age"][was_air], before["age"][was_air] + dt, rtol=1e-6)


@pytest.mark.slow
def test_drops_falling_in_wgsl_reach_gunn_and_kinzers_terminal_velocities(eng):
    """The raindrop drag law in WGSL, integrated for 4 s in still air from rest (5 ms
    steps): every diameter of Gunn and Kinzer's table (0.5-5 mm) falls at its measured
    terminal speed within 5 %."""
    from types import SimpleNamespace

    from dropsim.physics.air import DRAG_RAINDROP, GUNN_KINZER
    from dropsim.webgpu.air import FLYING, AirStep

    D = np.array(sorted(GUNN_KINZER))
    m = 1000.0 * np.pi * D ** 3 / 6
    n = len(D)
    ap = SimpleNamespace(dt=0.005, rho=1000.0, rho_air=1.2, mu_air=1.81e-5,
                         gravity=(0.0, -9.81, 0.0), wind=(0.0, 0.0, 0.0),
                         drag_law=DRAG_RAINDROP, kill_y=-1e9, lo=(-1e9,) * 3, hi=(1e9,) * 3)
    gpu = AirStep([], [], n, eng)
    x, v, a = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    age = np.zeros(n)
    for _ in range(800):
        r = gpu.step(ap, ((), (), (), ()), x, v, m.astype(np.float32), np.full(n, 2), a, age)
        assert (r["status"] == FLYING).all()
        x, v, a, age = r["x"], r["v"], r["accel"], r["age"]
    speed = -v[:, 1]
    want = np.array([GUNN_KINZER[d] for d in D])
    np.testing.assert_allclose(speed, want, rtol=0.05)
    assert np.abs(v[:, [0, 2]]).max() == 0.0 and np.allclose(age, 4.0, rtol=1e-4)


_SURFACE_FIELDS = ("phase", "face", "flags", "sleep_serial", "uv", "velocity", "accel",
                   "position", "mass", "age", "trail_acc", "attract", "id")


def _surface_case(case):
    """Scenes whose surface droplets slide, cross seams, pin, detach, evaporate and shed
    trails; each stepped twice (so they move) before the step compared."""
    from dropsim import shapes
    from dropsim.geometry.transforms import Spin, rigid
    from dropsim.params import Environment, Material, SurfaceParams

    if case == "bunny sliding":
        sc = Scene(capacity=6000, seed=3, params=SurfaceParams(trail_subdivision=1))
        b = sc.add_body(shapes.builtin("bunny"), resolution=64,
                        material=Material(pinning=0.0))
        sc.scatter(b, 2500, lambda rng, k: rng.uniform(2e-7, 4e-5, k))
    elif case == "spinning sphere":
        sc = Scene(capacity=6000, seed=4)
        b = sc.add_body(shapes.icosphere(0.05, 3), resolution=64,
                        transform=Spin((0.0, 14.0, 3.0), translate=(0.0, 0.2, 0.0)))
        sc.scatter(b, 2000, lambda rng, k: rng.uniform(1e-6, 6e-5, k))
    elif case == "pane at speed":    # air at 30 m/s in a boundary layer: runs up, blown off
        sc = Scene(capacity=6000, seed=6, params=SurfaceParams(trail_subdivision=1),
                   environment=Environment(wind=(30.0, 0.0, 3.0), boundary_layer=0.02,
                                           lift_ratio=1.0))
        pane = rigid((0.0, 0.0, 0.0), (0.0, 0.0, 60.0))
        pane[:3, :3] *= 0.3
        b = sc.add_body(shapes.builtin("plane"), resolution=64, transform=pane,
                        material=Material(contact_angle=80.0, mu_static=0.3))
        sc.scatter(b, 2000, lambda rng, k: rng.uniform(2e-7, 6e-5, k))
    else:                       # a plate in wind, the paper's seams, evaporation, trails
        sc = Scene(capacity=6000, seed=5,
                   params=SurfaceParams(seam_mode="paper", evaporation=2e-5,
                                        trail_subdivision=2, min_mass=1e-7),
                   environment=Environment(wind=(4.0, 0.0, -2.0)))
        plate = rigid((0.0, 0.0, 0.0), (70.0, 0.0, 20.0))
        plate[:3, :3] *= 0.2
        b = sc.add_body(shapes.builtin("plane"), resolution=64, transform=plate,
                        material=Material(pinning=0.3, contact_angle=75.0))
        sc.scatter(b, 2000, lambda rng, k: rng.uniform(2e-7, 5e-5, k))
    for _ in range(2):
        sc.step(1 / 60)
    return sc


@pytest.mark.slow
@pytest.mark.parametrize("case", ["bunny sliding", "spinning sphere", "plate in wind",
                                  "pane at speed"])
def test_the_wgsl_surface_step_is_the_warp_surface_step(eng, case):
    """One surface step (1/60 s, adaptive substeps) in WGSL against the Warp engine's on the
    same droplets: the same droplets detach, evaporate away and ask for trails, the same come
    to rest; the others end on the same face at the same point (within 1e-6 m on the model)
    with the same velocity (within 1e-5 m/s and 1e-4 of itself); flags, ages and trail
    distances agree."""
    from dropsim.physics.pool import AIR, FREE, SURFACE
    from dropsim.webgpu.surface import DETACHED, EVAPORATED, SurfaceStep

    sc = _surface_case(case)
    m_, s_, c_ = sc.model, sc.state, sc.control
    dt = 1 / 60
    sc.emit.step(m_, s_, c_, dt)
    sc.body_frames.step(m_, s_, c_, dt)
    pool = sc.pool
    st = {k: getattr(pool, k).numpy().copy() for k in _SURFACE_FIELDS}
    st["mass"] = st["mass"].astype(np.float32)
    sp = sc.surface.params.get(m_, c_, dt)
    gpu = SurfaceStep(m_.surface, pool.capacity, eng)
    got = gpu.step(sp, m_.body_structs, st)
    sc.surface.step(m_, s_, c_, dt)
    ph = pool.phase.numpy()
    was = st["phase"] == SURFACE
    stayed = was & (ph == SURFACE)
    assert stayed.sum() > 500
    np.testing.assert_array_equal(got["event"][was & (ph == AIR)], DETACHED)
    np.testing.assert_array_equal(got["event"][was & (ph == FREE)], EVAPORATED)
    np.testing.assert_array_equal(got["phase"][stayed], SURFACE)
    req = sc.surface.trails.requests.count.numpy()
    np.testing.assert_array_equal(got["trail_count"][was], req[was])
    if case != "spinning sphere":
        asked = was & (req > 0)
        assert asked.sum() > 5                   # (trails asked for, by the same droplets)
        np.testing.assert_array_equal(got["trail_face"][asked],
                                      sc.surface.trails.requests.face.numpy()[asked])
        np.testing.assert_allclose(got["trail_back"][asked],
                                   sc.surface.trails.requests.back.numpy()[asked], atol=1e-4)
    moved = (pool.uv.numpy() != st["uv"]).any(axis=1) & stayed
    assert moved.sum() > 100
    np.testing.assert_array_equal(got["face"][stayed], pool.face.numpy()[stayed])
    np.testing.assert_array_equal(got["flags"][stayed], pool.flags.numpy()[stayed])
    np.testing.assert_allclose(got["position"][stayed], pool.position.numpy()[stayed],
                               atol=1e-6, rtol=0)
    v = pool.velocity.numpy()[stayed]
    np.testing.assert_allclose(got["velocity"][stayed], v, atol=1e-5, rtol=1e-4)
    np.testing.assert_allclose(got["age"][was], pool.age.numpy()[was], rtol=1e-6)
    np.testing.assert_allclose(got["trail_acc"][stayed], pool.trail_acc.numpy()[stayed],
                               atol=1e-6)
    det = was & (ph == AIR)
    if det.any():                               # the detached: world position and velocity
        np.testing.assert_allclose(got["position"][det], pool.position.numpy()[det], atol=1e-5)
        np.testing.assert_allclose(got["velocity"][det], pool.velocity.numpy()[det],
                                   atol=1e-4, rtol=1e-4)
    if case in ("spinning sphere", "pane at speed"):
        assert det.sum() > 20                    # (thrown off by the spin, blown off)
    if case == "plate in wind":
        np.testing.assert_allclose(got["mass"][stayed], pool.mass.numpy()[stayed], rtol=1e-5)
        assert (got["evaporated"][stayed] > 0).all()


@pytest.mark.slow
@pytest.mark.parametrize("case", ["bunny sliding", "plate in wind", "two bodies at rest"])
def test_wgsl_coalescence_is_the_warp_engines(eng, case):
    """One search and merge in WGSL (its grid rebuilt, every droplet searching) against the
    Warp engine's coalescence stage (its grid reused, sleepers skipping) on the same droplets:
    the same pairs merge (the lower slot keeping the droplet, at the same face and point with
    the summed mass and momentum), every droplet's attraction is the same (within 1e-4 of the
    largest: float sums in another order), and the same sleepers wake."""
    from dropsim import shapes
    from dropsim.geometry.transforms import rigid
    from dropsim.params import Material
    from dropsim.physics.pool import FREE, SURFACE
    from dropsim.webgpu.coalesce import Coalesce
    from dropsim.webgpu.surface import SurfaceStep

    if case == "two bodies at rest":
        sc = Scene(capacity=8000, seed=7)
        plate = rigid((0.0, 0.0, 0.0), (10.0, 0.0, 0.0))
        plate[:3, :3] *= 0.15
        for b in (sc.add_body(shapes.builtin("plane"), resolution=64, transform=plate),
                  sc.add_body(shapes.builtin("bunny"), resolution=64,
                              transform=rigid((0.0, 0.0, 0.0)), material=Material())):
            sc.scatter(b, 3000, lambda rng, k: rng.uniform(2e-7, 3e-5, k))
        for _ in range(3):
            sc.step(1 / 60)
    else:
        sc = _surface_case(case)
    m_, s_, c_ = sc.model, sc.state, sc.control
    dt = 1 / 60
    sp = sc.surface.params.get(m_, c_, dt)
    pool = sc.pool
    st = {k: getattr(pool, k).numpy().copy() for k in _SURFACE_FIELDS}
    mass0 = st["mass"].copy()
    st["mass"] = st["mass"].astype(np.float32)
    gpu = SurfaceStep(m_.surface, pool.capacity, eng)
    gpu.write_slots(st)
    got = Coalesce(gpu).run(sp, m_.body_structs, m_.params)
    sc.coalesce.step(m_, s_, c_, dt)
    ph = pool.phase.numpy()
    was = st["phase"] == SURFACE
    gone = was & (ph == FREE)
    assert gone.sum() > 5, case
    np.testing.assert_array_equal(got["merged"][was], gone[was].astype(np.int32))
    keep = was & (ph == SURFACE)
    grew = keep & (pool.mass.numpy() != mass0)
    assert grew.sum() == gone.sum()
    np.testing.assert_array_equal(got["face"][keep], pool.face.numpy()[keep])
    np.testing.assert_allclose(got["uv"][keep], pool.uv.numpy()[keep], atol=2e-6)
    np.testing.assert_allclose(got["mass"][keep], pool.mass.numpy()[keep], rtol=1e-6)
    np.testing.assert_allclose(got["velocity"][keep], pool.velocity.numpy()[keep],
                               atol=1e-6, rtol=1e-5)
    att = pool.attract.numpy()[keep]
    assert np.abs(att).max() > 0
    np.testing.assert_allclose(got["attract"][keep], att, atol=1e-4 * np.abs(att).max(),
                               rtol=1e-4)
    # flags: the same, but a sleeper may wake here whose force, summed in another order than
    # the Warp engine's (whose sum it was), differs from it by round-off only (an engine's own
    # sum of an unchanged neighbourhood is the same to the bit, so that does not happen
    # within one engine)
    ours, theirs = got["flags"][keep], pool.flags.numpy()[keep]
    differ = ours != theirs
    assert ((ours ^ theirs)[differ] == 4).all() and differ.mean() < 0.01
    old = st["attract"][keep][differ]
    new = got["attract"][keep][differ]
    assert (np.linalg.norm(new - old, axis=1) <= 1e-5 * np.linalg.norm(old, axis=1)).all()


def _run_both(make, steps, dt):
    out = {}
    for dev in ("cpu", "wgpu"):
        sc = make(dev)
        for _ in range(steps):
            sc.step(dt)
        out[dev] = sc
    return out


def _by_id(sc):
    d = sc.droplets()
    order = np.argsort(d["id"])
    return {k: v[order] for k, v in d.items() if isinstance(v, np.ndarray) and len(v) == len(order)}


@pytest.mark.slow
def test_a_scene_on_the_webgpu_engine_is_the_scene_on_the_warp_engine(eng):
    """Scene(device="wgpu") (air, surface, trails and coalescence in WGSL, the maps too) against the
    Warp engine on the same scenes: rain on the demo's bunny (landings, detachments, losses,
    trails) and droplets sliding and merging on the bunny. The same counts of every event,
    the mass budget exact on both (to 1e-12), the same droplets (by id) with the same masses,
    and 99 % of them at the same place within 1e-4 m (float32 rounded in another order)."""
    import warnings

    from dropsim import shapes
    from dropsim.io.builtins import demo_scene
    from dropsim.io.scenefile import build_scene
    from dropsim.params import Material

    spec = demo_scene(1.0, 60.0, 64)

    def rain(dev):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return build_scene(spec, device=dev)

    def sliding(dev):
        from dropsim.params import SurfaceParams

        sc = Scene(capacity=6000, seed=9, device=dev, params=SurfaceParams(trail_subdivision=2))
        b = sc.add_body(shapes.builtin("bunny"), resolution=64, material=Material(pinning=0.0))
        sc.scatter(b, 2500, lambda rng, k: rng.uniform(1e-6, 4e-5, k))
        return sc

    for make, steps, dt in ((rain, 60, spec.dt), (sliding, 8, 1 / 60)):
        both = _run_both(make, steps, dt)
        a, w = both["cpu"], both["wgpu"]
        assert w.engine == "wgpu" and a.engine == "warp"
        assert w.counts() == a.counts()
        c = a.counts()
        if make is rain:
            assert c["attached_total"] > 0 and c["air"] > 10
        else:                                    # (trails laid in WGSL, slots on the host)
            assert c["trails"] > 10 and c["merged_total"] > 20
        for sc in (a, w):
            mb = sc.mass_budget()
            assert abs(mb["total"] - mb["added"]) <= 1e-12 * mb["added"]
        da, dw = _by_id(a), _by_id(w)
        np.testing.assert_array_equal(da["id"], dw["id"])
        np.testing.assert_array_equal(da["phase"], dw["phase"])
        # (a droplet at a threshold, pinned or not, may round the other way and go its own
        # way: at most 1 % of them)
        near = np.linalg.norm(dw["world"] - da["world"], axis=1) <= 1e-4
        assert near.mean() >= 0.99, near.mean()
        np.testing.assert_allclose(dw["mass"], da["mass"], rtol=1e-9)


@pytest.mark.slow
def test_simulate_on_the_webgpu_engine_writes_a_run_that_resumes_byte_for_byte(eng, tmp_path):
    """`dropsim simulate --device wgpu`: a run folder whose maps are painted in WGSL; `dropsim
    info`'s check finds it whole with its mass conserved; a run of the same scene stopped at
    a checkpoint and resumed is the run that went straight through, byte for byte."""
    import subprocess
    import sys

    text = """
name = "gpu"
[simulation]
fps = 30
substeps = 4
frames = {frames}
seed = 2
capacity = 3000
[[bodies]]
mesh = "builtin:plane"
name = "plate"
resolution = 64
rotate = [50, 0, 0]
[[emitters]]
type = "rain"
intensity = 60
size = [0.6, 0.6]
height = 0.3
[outputs]
checkpoint_frames = 3
"""
    for frames in (6, 3):
        (tmp_path / f"s{frames}.toml").write_text(text.format(frames=frames))

    def cli(*args):
        r = subprocess.run([sys.executable, "-m", "dropsim", *args], capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        return r.stdout + r.stderr

    from dropsim.io.run import run_to_folder
    from dropsim.io.scenefile import load_scene

    said = cli("simulate", str(tmp_path / "s6.toml"), "--device", "wgpu", "-o",
               str(tmp_path / "a"))
    from dropsim.io.run import read_manifest
    from dropsim.webgpu import engine

    assert f"WebGPU adapter: {engine().name}" in said           # (it says which it got)
    man = read_manifest(tmp_path / "a")
    assert man["engine"] == "wgpu" and man["adapter"] == engine().name
    # (the cut run and its resume in this process: the same engine, without two start-ups)
    run_to_folder(load_scene(tmp_path / "s3.toml"), tmp_path / "b", device="wgpu")
    run_to_folder(load_scene(tmp_path / "s6.toml"), tmp_path / "b", device="wgpu", resume=True)
    from dropsim.io.info import inspect

    summary, problems = inspect(tmp_path / "a", all_frames=True)
    assert problems == [], problems

    def files(run):
        skip = ("manifest.json", "state.npz", "summary.json", ".dropsim-run")
        return {f.name: f.read_bytes() for f in sorted(run.iterdir())
                if f.is_file() and f.name not in skip}

    a, b = files(tmp_path / "a"), files(tmp_path / "b")
    assert len([k for k in a if k.startswith("plate_")]) == 24 and a == b


@pytest.mark.slow
def test_an_adapter_that_is_not_there_is_one_error_line_before_anything_is_written(tmp_path):
    """`simulate --device wgpu` with DROPSIM_WGPU_ADAPTER naming no adapter: exit code 2, one
    `error:` line naming the variable and the adapters there are, no run folder."""
    import os
    import subprocess
    import sys

    (tmp_path / "s.toml").write_text('name = "x"\n[simulation]\nframes = 2\n[[bodies]]\n'
                                     'mesh = "builtin:plane"\nresolution = 32\n')
    r = subprocess.run([sys.executable, "-m", "dropsim", "simulate", str(tmp_path / "s.toml"),
                        "--device", "wgpu", "-o", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=300,
                       env={**os.environ, "DROPSIM_WGPU_ADAPTER": "no such gpu"})
    assert r.returncode == 2, r.stdout + r.stderr
    said = r.stdout + r.stderr
    assert "error: DROPSIM_WGPU_ADAPTER='no such gpu' matches no adapter (there are: " in said
    assert "internal error" not in said and not (tmp_path / "out").exists()


@pytest.mark.parametrize("case", ["bunny bent", "plate waving beside the bunny"])
def test_the_wgsl_deforming_update_is_the_warp_kernels(eng, case):
    """deform_*.wgsl (webgpu/deform.py's GpuSurfaceUpdate) against physics/surface_update.py's
    kernels on the same deformed vertices: the body's rows of the surface tables made again
    on the GPU from its vertices, their velocity and acceleration. The second body of a model
    of two (its rows after the first's: fo, ho > 0) on the second case, the other body's rows
    untouched. float32 on two compilers: corners' positions and the motion exactly, unit
    vectors (normals, T, B, hinge rotations) within 1e-5, the Jacobian and its pseudo-inverse
    within 1e-5 of their largest, the shape operator (curvature fitted by least squares)
    within 1e-4 of its largest."""
    from dropsim.geometry import shapes
    from dropsim.geometry.atlas import bake_cached
    from dropsim.physics.model import build_model
    from dropsim.physics.surface_update import SurfaceUpdate
    from dropsim.webgpu.deform import GpuSurfaceUpdate
    from dropsim.webgpu.surface import motion_table, tables

    bunny = bake_cached(shapes.builtin("bunny"), 64)[0]
    if case == "bunny bent":
        atlases, k = [bunny], 0
    else:
        atlases, k = [bunny, bake_cached(shapes.plane(size=0.3, n=12), 64)[0]], 1
    a = atlases[k]
    sms = build_model(atlases, device="cpu")
    sm = sms[0]
    fo = sum(len(x.faces) for x in atlases[:k])
    ho = sum(len(x.he_face) for x in atlases[:k])
    V = np.asarray(a.vertices, np.float64)
    rng = np.random.default_rng(3)
    c = V.mean(0)
    # a smooth bend (each point turned about z by an angle growing with its height) and a
    # wave: vertices, velocity and acceleration all move
    ang = 0.8 * (V[:, 1] - V[:, 1].min()) / max(np.ptp(V[:, 1]), 1e-9)
    X = V.copy()
    X[:, 0] = c[0] + (V[:, 0] - c[0]) * np.cos(ang) - (V[:, 1] - c[1]) * np.sin(ang)
    X[:, 1] = c[1] + (V[:, 0] - c[0]) * np.sin(ang) + (V[:, 1] - c[1]) * np.cos(ang)
    X[:, 2] += 0.02 * np.sin(20.0 * V[:, 0])
    X[:, 1] += 0.01 * np.cos(15.0 * V[:, 2]) * np.sin(11.0 * V[:, 0])
    vel = rng.normal(0, 0.3, V.shape) + np.cos(9.0 * V)
    acc = rng.normal(0, 2.0, V.shape)
    before = tables(sm)
    bufs = {key: eng.buffer(v) for key, v in before.items()}
    bufs["motion"] = eng.buffer(motion_table(sm))
    crease = float(a.settings.get("crease_angle", 60.0))
    GpuSurfaceUpdate(a, crease, eng).run(bufs["corners"], bufs["faces"], bufs["hes"],
                                         bufs["motion"], fo, ho, X, vel, acc)
    got = {key: eng.read(b, np.float32, before[key].shape if key != "motion" else
                         motion_table(sm).shape) for key, b in bufs.items()}
    SurfaceUpdate(a, crease, "cpu").run(sm, fo, ho, X, vel, acc)
    want, wmot = tables(sm), motion_table(sm)
    F = len(a.faces)
    rows = slice(fo, fo + F)
    crn = slice(3 * fo, 3 * (fo + F))
    # (the other body's rows as they were)
    other = np.ones(len(want["faces"]), bool)
    other[rows] = False
    np.testing.assert_array_equal(got["faces"][other], before["faces"][other])
    gc, wc = got["corners"][crn], want["corners"][crn]
    np.testing.assert_array_equal(gc[:, 0:5], wc[:, 0:5])                 # positions, uvs
    # (the corners' normals weight the faces by their angles there, acos of float32 cosines:
    # its slope near 0 and pi turns a last-bit difference of the cosine into 1e-4 of a weight)
    np.testing.assert_allclose(gc[:, 5:8], wc[:, 5:8], rtol=0, atol=2e-4)  # normals
    np.testing.assert_array_equal(got["motion"][crn], wmot[crn])
    gf, wf = got["faces"][rows], want["faces"][rows]
    np.testing.assert_allclose(gf[:, 0:9], wf[:, 0:9], rtol=0, atol=1e-5)  # normal, T, B
    for lo, hi, tol, what in ((13, 19, 1e-5, "J"), (19, 25, 1e-5, "pinv"), (9, 13, 1e-4, "II")):
        big = np.abs(wf[:, lo:hi]).max()
        assert big > 0
        err = np.abs(gf[:, lo:hi] - wf[:, lo:hi]).max() / big
        assert err <= tol, (what, err)
    np.testing.assert_array_equal(gf.view(np.int32)[:, 25:], wf.view(np.int32)[:, 25:])
    H = len(a.he_face)
    if H:
        gh, wh = got["hes"][ho:ho + H], want["hes"][ho:ho + H]
        np.testing.assert_array_equal(gh[:, :11], wh[:, :11])
        np.testing.assert_allclose(gh[:, 11:], wh[:, 11:], rtol=0, atol=1e-5)
        if (np.asarray(a.he_twin) >= 0).any():                           # (the seams turned)
            assert np.abs(wh[:, 11:] - np.eye(3).reshape(-1)).max() > 1e-3
