"""Frame textures: splat, liquid bridges, normal and wetness maps, and the run outputs."""

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from dropsim import shapes
from dropsim.geometry.atlas import bake
from dropsim.base.files import read_exr, read_png
from dropsim.geometry.mesh import from_arrays
from dropsim.maps.painter import Painter, encode_normal
from dropsim.params import MapParams, Material
from dropsim.scene import Scene
from conftest import baked, records

NO_BRIDGE = MapParams(bridge=False)


def _scene(atlas, material=None):
    sc = Scene(capacity=1000)
    b = sc.add_body(atlas, material=material or Material())
    return sc, b


def _texel_area(atlas):
    """Metric area of each texel, 0 for the conservative margin (see Atlas.interior)."""
    J = atlas.jacobian[np.maximum(atlas.tri, 0)]
    area = np.linalg.norm(np.cross(J[..., 0], J[..., 1]), axis=-1) / atlas.resolution ** 2
    return np.where(atlas.interior, area, 0.0)


def test_flat_height_gives_normal_up():
    _, atlas = baked("bunny", 256)
    sc, b = _scene(atlas)
    fm = Painter.for_body(sc, b).paint()
    assert fm.height.max() == 0 and fm.coverage.max() == 0
    np.testing.assert_allclose(fm.normal.reshape(-1, 3), np.tile([0, 0, 1], (256 * 256, 1)),
                               atol=1e-6)   # gutter texels are rotated into place (round-off)
    rgb = encode_normal(fm.normal)
    np.testing.assert_allclose(rgb, np.broadcast_to([0.5, 0.5, 1.0], rgb.shape))
    paper = encode_normal(fm.normal, "paper", height=fm.height)
    np.testing.assert_allclose(paper, np.broadcast_to([0.5, 0.5, 1.0, 1.0], paper.shape))


@pytest.mark.slow
def test_splat_integrates_to_the_volume():
    _, atlas = baked("plane", 1024, size=0.1, n=8)
    sc, b = _scene(atlas)
    m = 2e-5
    sc.add_droplets(b, [[0.5, 0.5]], m)
    fm = Painter.for_body(sc, b, NO_BRIDGE).paint()
    vol = float((fm.height * _texel_area(atlas)).sum())
    assert abs(vol - m / 1000) <= 0.02 * m / 1000


def test_splat_straddling_a_seam_sums_to_the_volume():
    _, atlas = baked("plane_two_islands", 1024, size=0.1, n=8)
    sc, b = _scene(atlas)
    m = 2e-5
    sc.add_droplets_at_points(b, [[0.0005, 0.0, 0.01]], m)    # just right of the cut x = 0
    fm = Painter.for_body(sc, b, NO_BRIDGE).paint()
    area = _texel_area(atlas)
    parts = [float((fm.height * area)[atlas.island == k].sum()) for k in (0, 1)]
    assert min(parts) > 0.2 * m / 1000                          # both islands got a part
    assert abs(sum(parts) - m / 1000) <= 0.02 * m / 1000


def test_droplet_on_a_stretched_island_is_round_on_the_model():
    src = shapes.plane(size=0.1, n=8)
    uv = src.uvs.copy()
    uv[:, 1] = 0.25 + 0.5 * uv[:, 1]                            # v squashed by 2
    mesh = from_arrays(src.vertices, src.faces, uv, src.face_uvs, name="stretched")
    atlas = bake(mesh, 1024)
    sc, b = _scene(atlas)
    sc.add_droplets(b, [[0.5, 0.5]], 2e-5)
    fm = Painter.for_body(sc, b, NO_BRIDGE).paint()
    pts = atlas.position[fm.coverage > 0.5]
    ex = np.ptp(pts[:, 0])
    ez = np.ptp(pts[:, 2])
    assert abs(ex / ez - 1.0) <= 0.05, (ex, ez)
    # ... while in the atlas it is an ellipse twice as wide as tall
    rows, cols = np.nonzero(fm.coverage > 0.5)
    assert 1.8 < np.ptp(cols) / np.ptp(rows) < 2.2


@pytest.mark.parametrize("gap_texels, regions", [(3.0, 1), (20.0, 2)])
def test_liquid_bridge_joins_close_droplets(gap_texels, regions):
    import cv2

    from dropsim.physics.shape import contact_radius

    _, atlas = baked("plane", 512, size=0.1, n=8)
    sc, b = _scene(atlas)
    m = 5e-6
    a = float(contact_radius(m / 1000))
    texel = 0.1 / 512
    d_uv = (2 * a + gap_texels * texel) / 0.1            # centre distance in uv
    sc.add_droplets(b, [[0.5 - d_uv / 2, 0.5], [0.5 + d_uv / 2, 0.5]], m)
    plain = Painter.for_body(sc, b, NO_BRIDGE).paint()
    n0, _ = cv2.connectedComponents((plain.coverage > 0.5).astype(np.uint8))
    assert n0 - 1 == 2                                    # apart before the bridge pass
    fm = Painter.for_body(sc, b).paint()
    n, _ = cv2.connectedComponents((fm.coverage > 0.5).astype(np.uint8))
    assert n - 1 == regions


def test_normal_map_of_a_cap_matches_the_analytic_normals():
    _, atlas = baked("plane", 1024, size=0.05, n=8)
    sc, b = _scene(atlas, Material(contact_angle=60.0))
    m = 5e-6
    sc.add_droplets(b, [[0.5, 0.5]], m)
    fm = Painter.for_body(sc, b, NO_BRIDGE).paint()
    th = math.radians(60.0)
    from dropsim.physics.shape import sphere_radius

    Rs = float(sphere_radius(m / 1000, th))
    a = Rs * math.sin(th)
    uv = atlas.texel_uv()
    dx = (uv[..., 0] - 0.5) * 0.05                         # along T = +x
    dy = (uv[..., 1] - 0.5) * 0.05                         # along B = dP/dv = -z
    r = np.hypot(dx, dy)
    inside = r < 0.85 * a
    n_true = np.stack([dx, dy, np.sqrt(np.maximum(Rs ** 2 - r ** 2, 0))], -1) / Rs
    cosang = np.sum(fm.normal[inside] * n_true[inside], -1)
    ang = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
    assert inside.sum() > 500 and ang.max() < 2.0, ang.max()


def test_numpy_and_warp_paths_give_the_same_maps():
    _, atlas = baked("bunny", 256)
    sc, b = _scene(atlas)
    sc.scatter(b, 300, lambda rng, n: rng.uniform(1e-7, 3e-6, n))
    a = Painter.for_body(sc, b, MapParams(backend="numpy")).paint(0.1)
    w = Painter.for_body(sc, b, MapParams(backend="warp")).paint(0.1)
    hmax = float(a.height.max())
    assert hmax > 0
    np.testing.assert_allclose(w.height, a.height, atol=1e-5 * hmax)
    np.testing.assert_allclose(w.coverage, a.coverage, atol=1e-5)
    np.testing.assert_allclose(w.normal, a.normal, atol=1e-4)
    np.testing.assert_allclose(w.wetness, a.wetness, atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["numpy", "warp"])
def test_repainting_only_changed_tiles_gives_the_same_maps(backend):
    """MapParams.repaint = 'changed' (tiles that droplets touched, followed through the gutter,
    the blur and the differences) gives the maps of repainting everything, frame after frame,
    while droplets rest, slide across seams, leave trails, merge and vanish. Tolerance: 1e-6
    of the highest height, 1e-6 in coverage, normal and wetness (float32 rounding; in practice
    they are equal)."""
    from dropsim.params import SurfaceParams

    _, atlas = baked("bunny", 256)
    sc = Scene(capacity=4000, params=SurfaceParams(trail_subdivision=1), seed=3)
    b = sc.add_body(atlas, material=Material(mu_kinetic=0.05, pinning=0.5))
    sc.scatter(b, 600, lambda rng, n: rng.uniform(2e-8, 3e-7, n))
    for _ in range(6):
        sc.step(1 / 60)
    changed = Painter.for_body(sc, b, MapParams(backend=backend))
    every = Painter.for_body(sc, b, MapParams(backend=backend, repaint="all"))
    changed.paint(), every.paint()
    movers = sc.scatter(b, 4, lambda rng, n: np.full(n, 4e-5))
    islands, partial, tiled, total = set(), 0, 0, None
    for f in range(14):
        if f == 9:                                            # one droplet vanishes
            sc.pool.write(np.asarray(movers)[:1], phase=0)
        sc.step(1 / 60)
        A, F = changed.paint(1 / 60), every.paint(1 / 60)
        hmax = float(F.height.max())
        assert hmax > 0
        np.testing.assert_allclose(A.height, F.height, atol=1e-6 * hmax, rtol=0)
        for k in ("coverage", "normal", "wetness"):
            np.testing.assert_allclose(getattr(A, k), getattr(F, k), atol=1e-6, rtol=0)
        st = changed.changed_tiles()
        total = st["tiles"]
        partial += 0 < st["splat"] < total
        if backend == "numpy":                 # the tile-by-tile passes ran, not the whole image
            tiled += 0 < st["normal"] < 0.3 * total
        islands |= set(sc.droplets()["island"][-4:].tolist())
    assert partial >= 8                    # most frames redrew only some tiles
    assert tiled >= 3 or backend == "warp"
    assert len(islands) > 2                # the movers crossed seams


def test_repaint_skips_a_frame_where_nothing_changed():
    _, atlas = baked("bunny", 256)
    sc, b = _scene(atlas)
    sc.scatter(b, 200, lambda rng, n: rng.uniform(1e-8, 1e-7, n))
    p = Painter.for_body(sc, b)
    first = p.paint()
    again = p.paint(0.0)
    assert p.changed_tiles()["splat"] == 0
    for k in ("height", "coverage", "normal", "wetness"):
        np.testing.assert_array_equal(getattr(first, k), getattr(again, k))
    p.wetness = np.zeros_like(p.wetness)           # a resumed run's wetness: gutter refilled
    np.testing.assert_array_equal(p.paint(0.0).wetness, first.wetness)


def test_wetness_decays_with_its_half_life():
    _, atlas = baked("plane", 256, size=0.1, n=8)
    sc, b = _scene(atlas)
    slots = sc.add_droplets(b, [[0.5, 0.5]], 2e-5)
    p = Painter.for_body(sc, b, MapParams(bridge=False, wetness_half_life=0.5))
    fm = p.paint()
    wet = fm.coverage > 0.5
    sc.pool.write(slots, phase=0)                          # the droplet is gone
    fm = p.paint(0.5)
    np.testing.assert_allclose(fm.wetness[wet], 0.5, rtol=1e-6)
    fm = p.paint(1.0)
    np.testing.assert_allclose(fm.wetness[wet], 0.125, rtol=1e-6)


def test_directx_flips_green():
    n = np.array([[[0.3, 0.4, math.sqrt(1 - 0.25)]]], np.float32)
    gl, dx = encode_normal(n, "opengl"), encode_normal(n, "directx")
    assert gl[0, 0, 1] == pytest.approx(0.7) and dx[0, 0, 1] == pytest.approx(0.3)
    assert gl[0, 0, 0] == dx[0, 0, 0]


SCENE = """
name = "drip"
[simulation]
dt = 0.001
substeps = 10
frames = 8
seed = 3
capacity = 4000
[simulation.surface]
trail_subdivision = 1
[[bodies]]
name = "plate"
mesh = "builtin:plane"
scale = 0.1
resolution = 128
[[emitters]]
type = "rain"
intensity = 80.0
height = 0.07
size = [0.1, 0.1]
[outputs]
ply = true
"""


def _simulate(args, env=None):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "dropsim", "simulate", *args],
                          capture_output=True, text=True, env=e)


KILL_AT_FRAME_4 = """
import os, sys
from pathlib import Path
from dropsim.io.run import run_to_folder
from dropsim.io.scenefile import load_scene

def on_file(frame, path):
    if frame == 4 and path.suffix == ".exr":
        os._exit(3)

run_to_folder(load_scene(sys.argv[1]), Path(sys.argv[2]), on_file=on_file)
"""


@pytest.mark.slow
def test_outputs_interrupted_run_and_resume(tmp_path):
    scene = tmp_path / "drip.toml"
    scene.write_text(SCENE)
    full, cut = tmp_path / "full", tmp_path / "cut"
    r = _simulate([str(scene), "-o", str(full)])
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in full.iterdir())
    for kind, ext in (("height", "exr"), ("normal", "png"), ("wetness", "png"),
                      ("coverage", "png")):
        assert [n for n in names if n.startswith(f"plate_{kind}.")] == [
            f"plate_{kind}.{f:04d}.{ext}" for f in range(1, 9)]
    assert "air.0008.ply" in names and "manifest.json" in names
    man = json.loads((full / "manifest.json").read_text())
    assert man["frames"] == 8 and man["seed"] == 3 and "warp" in man["versions"]
    # killed in the middle of frame 4 (by the run's file callback, right after the height map):
    # only whole files, the manifest says 3 frames
    r = subprocess.run([sys.executable, "-c", KILL_AT_FRAME_4, str(scene), str(cut)],
                       capture_output=True, text=True)
    assert r.returncode == 3, r.stderr
    man = json.loads((cut / "manifest.json").read_text())
    assert man["frames"] == 3
    for p in cut.iterdir():
        if p.suffix == ".png":
            read_png(p)
        elif p.suffix == ".exr":
            read_exr(p)
    r = _simulate([str(scene), "-o", str(cut)])
    assert r.returncode == 2 and "not empty" in r.stderr
    r = _simulate([str(scene), "-o", str(cut), "--resume"])
    assert r.returncode == 0, r.stderr
    # the same result as the uninterrupted run, file for file
    for name in names:
        if name in ("manifest.json", "summary.json", "state.npz"):
            continue
        a, b = full / name, cut / name
        if name.endswith(".exr"):
            for k, v in read_exr(a).items():
                np.testing.assert_array_equal(read_exr(b)[k], v, err_msg=name)
        else:
            assert a.read_bytes() == b.read_bytes(), name
    m1, m2 = records(full), records(cut)
    assert [r["mass_budget"] for r in m1] == [r["mass_budget"] for r in m2]
    # dropsim info validates the run
    from dropsim.io.info import inspect

    s, problems = inspect(cut)
    assert problems == [] and s["frames"] == 8
    h = read_exr(full / "plate_height.0008.exr")["Y"]
    assert h.max() > 0


@pytest.mark.slow
def test_usd_point_cache_and_ply(tmp_path):
    scene = tmp_path / "drip.toml"
    scene.write_text(SCENE.replace("ply = true", "ply = true\nusd = true").replace(
        "frames = 8", "frames = 4"))
    out = tmp_path / "run"
    r = _simulate([str(scene), "-o", str(out)])
    assert r.returncode == 0, r.stderr
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(out / "air.usdc"))
    pts = UsdGeom.Points(stage.GetPrimAtPath("/World/air_droplets"))
    for f in range(1, 5):
        with np.load(out / f"air.{f:04d}.npz") as z:
            want = z["points"]
            ids = z["ids"]
        got = np.asarray(pts.GetPointsAttr().Get(f))
        np.testing.assert_allclose(got, want, rtol=1e-6)
        np.testing.assert_array_equal(np.asarray(pts.GetIdsAttr().Get(f)), ids)
    assert len(want) > 0
    # a valid stage: UsdValidation finds no error; frame rates, units and extent are set
    from pxr import UsdShade
    from dropsim.io.usd import validate

    assert validate(out / "air.usdc") == []
    man = json.loads((out / "manifest.json").read_text())
    assert man["fps"] == 100.0                       # dt 0.001 x 10 substeps
    assert stage.GetTimeCodesPerSecond() == stage.GetFramesPerSecond() == man["fps"]
    assert stage.GetDefaultPrim().GetPath() == "/World"
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0 and UsdGeom.GetStageUpAxis(stage) == "Y"
    lo, hi = np.asarray(pts.GetExtentAttr().Get(4))
    assert (want >= lo).all() and (want <= hi).all()
    # the body as a mesh with the maps' UVs and its map sequences bound
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/plate"))
    st = np.asarray(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").Get())
    assert len(st) == 3 * len(np.asarray(mesh.GetFaceVertexCountsAttr().Get()))
    mat = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()[0]
    normal = UsdShade.Shader(stage.GetPrimAtPath(mat.GetPath().AppendChild("normal")))
    f2 = normal.GetInput("file").Get(2).path
    assert f2 == "./plate_normal.0002.png" and (out / f2).exists()
    # the PLY holds the same points
    raw = (out / "air.0004.ply").read_bytes()
    head, body = raw.split(b"end_header\n", 1)
    rec = np.frombuffer(body, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "<f4"),
                                     ("id", "<i4")])
    np.testing.assert_allclose(np.stack([rec["x"], rec["y"], rec["z"]], 1), want)
    # dropsim info reads every kind of file the run wrote
    from dropsim.io.info import inspect

    for name in ("air.usdc", "air.0004.ply", "air.0004.npz", "state.npz", "summary.json",
                 "manifest.json", "plate_height.0004.exr", "plate_normal.0004.png"):
        s, problems = inspect(out / name)
        assert problems == [], (name, problems)


@pytest.mark.slow
@pytest.mark.parametrize("res", [256, 512])
@pytest.mark.parametrize("theta, mass", [(40.0, 2e-6), (90.0, 2e-5), (120.0, 5e-6)])
@pytest.mark.parametrize("backend", ["numpy", "warp"])
def test_isolated_drop_has_no_brim(res, theta, mass, backend):
    """A lone drop's height falls monotonically from its centre to zero at its contact line:
    the liquid-bridge pass leaves it exactly as it is (no ring of blurred water round it)."""
    from dropsim.physics.shape import contact_radius

    _, atlas = baked("plane", res, size=0.05, n=8)
    sc, b = _scene(atlas, Material(contact_angle=theta))
    sc.add_droplets(b, [[0.5, 0.5]], mass)
    bare = Painter.for_body(sc, b, MapParams(bridge=False, backend=backend)).paint()
    fm = Painter.for_body(sc, b, MapParams(backend=backend)).paint()
    np.testing.assert_allclose(fm.height, bare.height, atol=1e-9)
    np.testing.assert_allclose(fm.coverage, bare.coverage, atol=1e-6)
    a = float(contact_radius(mass / 1000, np.radians(theta)))
    texel = 0.05 / res
    c = res / 2 - 0.5                                       # the centre, in texel indices
    for ang in np.linspace(0, 2 * np.pi, 16, endpoint=False):
        r = np.arange(0, 2.5 * a / texel)
        j = np.round(c + r * np.sin(ang)).astype(int)
        i = np.round(c + r * np.cos(ang)).astype(int)
        h = fm.height[j, i]
        assert h[0] > 0 and np.all(np.diff(h) <= 1e-12), (ang, h)
        assert np.all(h[r * texel > a + 1.5 * texel] == 0)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["numpy", "warp"])
def test_close_drops_are_joined_by_a_bridge_of_water(backend):
    """Two drops 3 texels apart: water (height and coverage) all along the line between their
    centres; 20 texels apart: dry between them."""
    from dropsim.physics.shape import contact_radius

    _, atlas = baked("plane", 512, size=0.1, n=8)
    m = 5e-6
    a = float(contact_radius(m / 1000))
    texel = 0.1 / 512
    for gap, joined in ((3.0, True), (20.0, False)):
        sc, b = _scene(atlas)
        d_uv = (2 * a + gap * texel) / 0.1
        sc.add_droplets(b, [[0.5 - d_uv / 2, 0.5], [0.5 + d_uv / 2, 0.5]], m)
        fm = Painter.for_body(sc, b, MapParams(backend=backend)).paint()
        j = int(0.5 * 512)
        i0, i1 = int((0.5 - d_uv / 2) * 512), int((0.5 + d_uv / 2) * 512)
        line = fm.height[j, i0:i1 + 1]
        mid = fm.height[j, (i0 + i1) // 2]
        if joined:
            assert (line > 0).all() and mid > 0.05 * line.max(), (mid, line.max())
        else:
            assert mid == 0


_STREAKS = [(30, 4e-5, 0), (60, 4e-5, 2), (90, 2e-5, 0), (75, 8e-5, 1)]


@pytest.mark.slow
@pytest.mark.parametrize("tilt, mass, sub, backend",
                         [c + ("numpy",) for c in _STREAKS] + [c + ("warp",) for c in
                                                               _STREAKS[1::2]])
def test_a_sliding_drop_leaves_one_continuous_wet_streak(tilt, mass, sub, backend):
    """Painted at 60 frames/s, a drop sliding several of its diameters per frame wets its
    whole path: the wet region is one connected component, as long as the path. (Warp's
    whole-image passes, which are all that differs between the engines here, and cost 1.5 s a
    frame on the CPU, run two of the cases; tests/test_maps.py compares the engines' maps.)"""
    import cv2

    from dropsim.geometry.transforms import rigid
    from dropsim.params import SurfaceParams

    _, atlas = baked("plane", 512, size=0.2, n=8)
    sc = Scene(capacity=5000, params=SurfaceParams(trail_subdivision=sub))
    b = sc.add_body(atlas, transform=rigid((0, 0, 0), (tilt, 0, 0)),
                    material=Material(mu_kinetic=0.02, pinning=0.3))
    sc.add_droplets(b, [[0.5, 0.6]], mass)
    p = Painter.for_body(sc, b, MapParams(backend=backend))
    start = None
    for f in range(10):
        for _ in range(17):
            sc.step(1 / (60 * 17))
        fm = p.paint(1 / 60)
        d = sc.droplets()
        if start is None:
            start = d["uv"][0].copy()
    end = d["uv"][0]
    w = fm.wetness > 0.05
    n, lab = cv2.connectedComponents(w.astype(np.uint8))
    assert n - 1 == 1, n - 1
    rows = np.nonzero(w)[0]
    path = abs(end[1] - start[1]) * 512
    assert path > 40 and np.ptp(rows) >= path          # the streak spans the whole path


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [12.0, 40.0])
def test_a_wide_bridge_closes_in_passes_that_agree_across_engines_and_with_the_disc(sigma):
    """A bridge_radius whose closing disc is wider than MAX_PASS_RADIUS closes in passes of
    smaller discs (cost linear in the radius, not its area): the numpy and Warp engines give
    the same maps; a lone drop is still left as it is; and the closing covers what the exact
    disc's closing covers to within 6 % of the texels it covers (a polygon close to the disc)."""
    import cv2

    from dropsim.maps.bridge import (MAX_PASS_RADIUS, close, closing_element, closing_parts,
                                     closing_radius)

    rc = closing_radius(sigma)
    parts = closing_parts(rc)
    assert rc > MAX_PASS_RADIUS and sum(parts) == rc and max(parts) <= MAX_PASS_RADIUS
    _, atlas = baked("plane", 256, size=0.1, n=8)
    sc, b = _scene(atlas)
    rng = np.random.default_rng(5)
    sc.add_droplets(b, rng.uniform(0.2, 0.8, (40, 2)), np.full(40, 3e-6))
    maps = {be: Painter.for_body(sc, b, MapParams(backend=be, bridge_radius=sigma)).paint()
            for be in ("numpy", "warp")}
    np.testing.assert_allclose(maps["numpy"].coverage, maps["warp"].coverage, atol=1e-4)  # f32 sums
    np.testing.assert_allclose(maps["numpy"].height, maps["warp"].height, atol=1e-6)
    img = np.zeros((256, 256), np.float32)
    for _ in range(40):
        y, x = rng.integers(0, 256, 2)
        cv2.circle(img, (int(x), int(y)), int(rng.integers(2, 6)), 1.0, -1)
    exact = cv2.morphologyEx(img, cv2.MORPH_CLOSE,
                             cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rc + 1,) * 2))
    ours = close(img, closing_element(sigma))
    assert np.all(ours >= img)                              # a closing only adds
    assert abs((ours > 0).sum() - (exact > 0).sum()) <= 0.06 * (exact > 0).sum()
    lone = np.zeros((256, 256), np.float32)
    cv2.circle(lone, (128, 128), 6, 1.0, -1)
    np.testing.assert_array_equal(close(lone, closing_element(sigma)), lone)


def _stroke_reference(strokes, radius, island, isl_img, wet):
    """The stroke law written out in numpy, texel by texel of each stroke's window: the
    larger of the wetness there and 0.85 * (a band of half-width max(r, 0.5) texels blurred
    by a Gaussian of sigma 1, at the texel's distance to the segment), on the stroke's
    island; a stroke longer than a quarter of the atlas (a jump) draws nothing."""
    from math import erf

    R = wet.shape[0]
    out = wet.copy()
    for (u0, v0, u1, v1), r, isl in zip(strokes, radius, island):
        p0, p1 = np.array([u0, v0]) * R - 0.5, np.array([u1, v1]) * R - 0.5
        rt = r * R
        if np.hypot(*(p1 - p0)) > 0.25 * R:
            continue
        rr = max(rt, 0.5)
        reach = rr + 3.0
        lo = np.maximum(np.floor(np.minimum(p0, p1) - reach).astype(int), 0)
        hi = np.minimum(np.ceil(np.maximum(p0, p1) + reach).astype(int) + 1, R)
        seg = p1 - p0
        for j in range(lo[1], hi[1]):
            for i in range(lo[0], hi[0]):
                if isl_img[j, i] != isl:
                    continue
                q = np.array([i, j], float) - p0
                t = np.clip(q @ seg / (seg @ seg), 0, 1) if seg @ seg > 0 else 0.0
                d = np.hypot(*(q - seg * t))
                if d < reach:
                    v = 0.85 * 0.5 * (erf((rr - d) / np.sqrt(2)) + erf((rr + d) / np.sqrt(2)))
                    out[j, i] = max(out[j, i], v)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("res", [64, 256])
def test_the_strokes_kernel_wets_what_the_stroke_law_says(res):
    """One launch over every stroke gives, to 1e-5, the texel-by-texel law: thin and wide
    strokes, still and long ones, strokes crossing each other and the islands' borders,
    over wetness already there; a jump is not drawn."""
    import warp as wp

    _, atlas = baked("bunny", res)
    sc, b = _scene(atlas)
    p = Painter.for_body(sc, b)
    fp = p.splatter.fp
    rng = np.random.default_rng(res)
    # strokes from a texel of some island to a point near it, radii 0.1 to 6 texels
    jj, ii = np.nonzero(atlas.island >= 0)
    pick = rng.integers(len(jj), size=60)
    start = (np.stack([ii[pick], jj[pick]], 1) + 0.5) / res
    step = rng.normal(0, 4, (60, 2)) / res * rng.choice([0, 1, 3], (60, 1))
    step[0] = [0.4, 0.0]                                   # a jump
    strokes = np.concatenate([start, start + step], 1).astype(np.float32)
    radius = (rng.uniform(0.1, 6.0, 60) / res).astype(np.float32)
    island = atlas.island[jj[pick], ii[pick]].astype(np.int32)
    fp.n_strokes.assign(np.array([60], np.int32))
    fp.stroke.numpy()[:60] = strokes
    fp.stroke_r.numpy()[:60] = radius
    fp.stroke_isl.numpy()[:60] = island
    wet0 = (rng.random((res, res)) * 0.5).astype(np.float32)
    wet = wet0.copy()
    p.splatter.sweep(wp.array(wet, dtype=float, device="cpu", copy=False))
    want = _stroke_reference(strokes[1:], radius[1:], island[1:], atlas.island, wet0)
    np.testing.assert_allclose(wet, want, atol=1e-5)
    assert (wet >= wet0).all() and (wet > wet0 + 0.1).sum() > 100
    assert np.array_equal(wet[atlas.island < 0], wet0[atlas.island < 0])   # islands only
    # a wide stroke's path is as wet as the film gets
    k = int(np.argmax(radius[1:] * res > 3)) + 1
    c = np.floor(strokes[k, :2] * res).astype(int)
    if atlas.island[c[1], c[0]] == island[k]:
        assert abs(wet[c[1], c[0]] - 0.85) < 1e-3


@pytest.mark.parametrize("n, R, path", [(3000, 128, "whole"), (40, 256, "tiles"),
                                         (6, 256, "tiled bridge")])
def test_maps_with_threads_are_the_maps_in_turn(n, R, path):
    """Painted with two threads (the passes beside the wet strokes, the height's blur and
    closing beside the coverage's) every map of every frame is the one painted with one
    thread, bit for bit: many sliding droplets (the whole-image passes), some (tiles, the
    bridge on the whole image) and a few (the bridge on groups of tiles too)."""
    from dropsim.base.threads import set_threads, threads
    from dropsim.params import SurfaceParams

    _, atlas = baked("bunny", R)
    sc = Scene(capacity=2 * n + 100, params=SurfaceParams(trail_subdivision=1), seed=3)
    b = sc.add_body(atlas, material=Material(mu_kinetic=0.05, pinning=0.0))
    sc.scatter(b, n, lambda rng, k: 2e-6 * np.exp(rng.uniform(-1, 1, k)))
    one, two = Painter.for_body(sc, b), Painter.for_body(sc, b)
    before = threads()
    try:
        for f in range(5):
            maps = []
            for p, k in ((one, 1), (two, 2)):
                set_threads(k)
                maps.append(p.paint(1 / 60))
            for key in ("height", "coverage", "normal", "wetness"):
                assert np.array_equal(getattr(maps[0], key), getattr(maps[1], key)), (f, key)
            st = two.changed_tiles()
            if f > 0:                        # (the first paint redraws everything)
                share = {k: st[k] / st["tiles"] for k in ("splat", "bridge")}
                assert {"whole": share["splat"] > 0.35,
                        "tiles": share["splat"] < 0.35 < share["bridge"],
                        "tiled bridge": share["bridge"] < 0.35}[path], st
            sc.step(1 / 60)
        assert maps[0].wetness.max() > 0.5
        assert one.changed_tiles()["splat"] > 0
    finally:
        set_threads(before)


def test_threads_refuses_what_is_not_a_count_of_threads(monkeypatch):
    from dropsim.base import threads as T

    before = T.threads()
    try:
        for bad in (0, -1, 257, 2.5, True, "2", None.__class__):
            with pytest.raises(ValueError, match=r"whole number of threads in \[1, 256\]"):
                T.set_threads(bad)
        assert T.threads() == before
        T._state["n"] = None
        for env in ("abc", "0", "1e9", "2.0"):
            monkeypatch.setenv("DROPSIM_THREADS", env)
            with pytest.raises(ValueError, match="DROPSIM_THREADS"):
                T.threads()
        monkeypatch.setenv("DROPSIM_THREADS", " 3 ")
        assert T.threads() == 3
        monkeypatch.delenv("DROPSIM_THREADS")
        assert T.set_threads(None) >= 1
        calls = []

        def boom(k):
            calls.append(k)
            if k == 1:
                raise RuntimeError("first")
            time.sleep(0.05)
            return k

        T.set_threads(2)
        assert T.side_by_side(lambda k: k * 10, (1,), (2,), (3,)) == [10, 20, 30]
        with pytest.raises(RuntimeError, match="first"):
            T.side_by_side(boom, (1,), (2,))
        assert sorted(calls) == [1, 2]           # the other call ran to its end
    finally:
        T.set_threads(before)


@pytest.mark.parametrize("r", range(1, 9))
def test_the_warp_closing_by_rows_is_opencvs_dilation_and_erosion(r):
    """The Warp engine's dilation and erosion (row runs widened step by step, then the disc's
    rows) give OpenCV's values exactly, borders included, for every disc a pass uses, on an
    image that is not square and has ties, zeros and isolated texels."""
    import cv2

    from dropsim.backend import warp
    from dropsim.maps.bridge import device_plan, disc_plan, morph_warp

    wp = warp()
    se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    rng = np.random.default_rng(r)
    img = np.where(rng.random((37, 53)) < 0.7, 0.0, rng.integers(0, 5, (37, 53)) / 4.0)
    img[0, 0], img[-1, -1], img[18, 26] = 2.0, 3.0, -1.0
    img = img.astype(np.float32)
    plan = disc_plan(se)
    assert sum(len(rows) for _, rows in plan) == int((se.sum(axis=1) > 0).sum())
    assert sum(d for d, _ in plan) == r and all(d <= 2 * r for d, _ in plan)
    x = wp.array(img, dtype=float, device="cpu")
    for erode, ref in ((0, cv2.dilate(img, se)), (1, cv2.erode(img, se))):
        got = morph_warp(x, device_plan(se, "cpu"), erode, "cpu").numpy()
        np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("sigma", [0.5, 2.0, 4.0, 9.0])
def test_the_coverage_closed_as_bytes_is_the_closing_of_floats(sigma):
    """The raw coverage holds only 0 and 1, so the bridge closes it as bytes: the same values
    as closing the float image, for discs of one pass and of several (sigma 9: radius 13, two
    passes), at the borders too."""
    from dropsim.maps.bridge import close, closing_element

    rng = np.random.default_rng(int(sigma * 10))
    img = (rng.random((61, 47)) < 0.3).astype(np.float32)
    img[0, :], img[:, -1] = 1.0, 0.0
    ses = closing_element(sigma)
    got = close(img, ses, binary=True)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, close(img, ses))


def test_the_painters_raw_coverage_is_zero_or_one_across_seams():
    """What the byte closing relies on: the splat draws coverage 1 inside a contact disc and 0
    elsewhere, on both sides of a seam (the gutter copies values, so the bridge's input is
    binary too)."""
    sc = Scene()
    body = sc.add_body(shapes.icosphere(0.05, 2), resolution=128)
    sc.put(sc.scatter_spawn(body, 400, lambda rng, n: rng.uniform(2e-6, 4e-5, n)))
    p = Painter.for_body(sc, body)
    p.paint()
    cov = p.splatter.cover.numpy()
    assert set(np.unique(cov)) == {0.0, 1.0}
    crossed = p.splatter.fp.disc_f.numpy()[:, 1:] >= 0
    assert crossed.any()                  # (some footprints are drawn across a seam)
    assert p._tiled is not None and set(np.unique(p._tiled.Cg)) == {0.0, 1.0}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_wet_strokes_are_the_stroke_profile_over_the_wetness_before(seed):
    """The strokes' kernel against the formula: each texel of a stroke's island within reach
    of its segment takes max(wetness, STROKE_PEAK (erf(a) + erf(b)) / 2); texels already at
    STROKE_PEAK or above are skipped, which must leave them as they were. Random strokes
    (short, long, thin, wide, still), random wetness below and above the peak."""
    from dropsim.backend import warp
    from dropsim.maps.splat import (STROKE_PEAK, STROKE_SOFT, Footprints, erf_table,
                                    sweep_strokes)

    wp = warp()
    R, n = 64, 12
    rng = np.random.default_rng(seed)
    island = (np.arange(R)[None, :] // 20 + np.zeros((R, 1), int)).astype(np.int32)
    wet0 = np.where(rng.random((R, R)) < 0.3, rng.uniform(0.86, 1.0, (R, R)),
                    rng.uniform(0.0, 0.6, (R, R))).astype(np.float32)
    st = np.concatenate([rng.uniform(0.1, 0.9, (n, 2)), np.zeros((n, 2))], 1)
    st[:, 2:] = st[:, :2] + rng.normal(0, 0.05, (n, 2)) * rng.integers(0, 2, (n, 1))
    r_uv = rng.uniform(0.2, 4.0, n) / R
    isl = island[(st[:, 1] * R).astype(int), (st[:, 0] * R).astype(int)]
    isl[:2] = (isl[:2] + 1) % 4           # (two strokes whose island is beside them)
    fp = Footprints()
    fp.n_strokes = wp.array([n], dtype=wp.int32, device="cpu")
    fp.stroke = wp.array(st.astype(np.float32), dtype=wp.vec4, device="cpu")
    fp.stroke_r = wp.array(r_uv.astype(np.float32), dtype=float, device="cpu")
    fp.stroke_isl = wp.array(isl.astype(np.int32), dtype=wp.int32, device="cpu")
    wet = wp.array(wet0, dtype=float, device="cpu")
    wp.launch(sweep_strokes, dim=n, inputs=[fp, R, wp.array(island, dtype=wp.int32,
                                                               device="cpu"),
                                            erf_table("cpu")], outputs=[wet], device="cpu")
    want = wet0.astype(np.float64).copy()
    jj, ii = np.mgrid[0:R, 0:R]
    for k in range(n):
        p0 = st[k, :2] * R - 0.5
        p1 = st[k, 2:] * R - 0.5
        r = r_uv[k] * R
        seg = p1 - p0
        L2 = seg @ seg
        q = np.stack([ii - p0[0], jj - p0[1]], -1)
        t = np.clip(q @ seg / L2, 0, 1) if L2 > 0 else np.zeros((R, R))
        d = np.linalg.norm(q - t[..., None] * seg, axis=-1)
        reach = max(r, 0.5) + 3 * STROKE_SOFT
        rr, s = max(r, 0.5), 1 / (math.sqrt(2) * STROKE_SOFT)
        erf = np.vectorize(math.erf)
        prof = STROKE_PEAK * 0.5 * (erf((rr - d) * s) + erf((rr + d) * s))
        on = (island == isl[k]) & (d < reach - 1e-4)
        want[on] = np.maximum(want[on], prof[on])
    got = wet.numpy()
    np.testing.assert_allclose(got, want, atol=2e-5)
    assert (got[wet0 >= STROKE_PEAK] == wet0[wet0 >= STROKE_PEAK]).all()
    assert (got > wet0).sum() > 50


@pytest.mark.parametrize("seconds, chosen", [({"ahead": 0.03, "in turn": 0.05, "alone": 0.04},
                                               "ahead"),
                                              ({"ahead": 0.05, "in turn": 0.03, "alone": 0.04},
                                               "in turn"),
                                              ({"ahead": 0.05, "in turn": 0.04, "alone": 0.03},
                                               "alone")])
def test_paint_ahead_tries_every_way_and_keeps_the_quickest(monkeypatch, seconds, chosen):
    """PaintAhead times the frames of each way (4 ahead, 4 in turn, 4 in turn with one thread,
    twice), keeps the way whose frames were shortest until the next trial, and hands back
    every frame's maps in order every way. A fake clock makes one way quickest; the frames
    painted alone see one thread."""
    import dropsim.base.threads as T
    import dropsim.maps.painter as P

    class Dev:
        is_cpu = True

    class Fake:
        device = Dev()

        def __init__(self):
            self.n = 0

        def paint(self, dt, copy=True, source=None, frame_time=None):
            self.n += 1
            seen.append(T.threads())
            return self.n

    class Snap:
        def as_pool(self):
            return None

    clock = [0.0]
    seen = []
    monkeypatch.setattr(P.time, "perf_counter", lambda: clock[0])
    monkeypatch.setattr(P, "threads", lambda: 2)
    monkeypatch.setattr(T, "_cores", lambda: 2)
    T.set_threads(None)
    fake = Fake()
    with P.PaintAhead({"b": fake}) as ahead:
        assert ahead.threaded and ahead.tune
        ahead.paint(Snap(), 0.1)                    # the first frame: at once
        got = []
        for f in range(40):
            ahead.start(Snap(), 0.1)
            way = ahead.ways[-1]
            clock[0] += seconds[way]
            got.append(ahead.result()["b"])
    assert got == list(range(2, 42))                 # every frame, in order
    trial = 6 * P.PaintAhead.TRIAL
    assert ahead.ways[:trial] == (["ahead"] * 4 + ["in turn"] * 4 + ["alone"] * 4) * 2
    assert ahead.way == chosen and set(ahead.ways[trial:]) == {chosen}
    alone = [s for s, w in zip(seen[1:], ahead.ways) if w == "alone"]
    others = [s for s, w in zip(seen[1:], ahead.ways) if w != "alone"]
    T.set_threads(None)
    assert alone and set(alone) == {1} and set(others) == {2}


@pytest.mark.parametrize("name, R", [("bunny", 256), ("sphere", 128), ("plane", 64),
                                     ("cylinder", 96), ("plane-two-islands", 64)])
def test_the_gradient_frames_kernel_is_its_numpy_twin_to_the_bit(name, R):
    """The per-texel gradient frames (the painter's set-up: what turns height differences
    into normals) from one float64 Warp kernel equal the numpy computation bit for bit, on
    meshes with seams, mirrored islands and stretched UVs; zero off the surface."""
    from dropsim.maps.normal import gradient_frames, gradient_frames_numpy

    _, atlas = baked(name, R)
    g = gradient_frames(atlas)
    np.testing.assert_array_equal(g, gradient_frames_numpy(atlas))
    assert (g[~atlas.mask] == 0).all() and np.abs(g[atlas.mask]).max() > 0
