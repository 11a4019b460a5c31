"""The preview renderer, `dropsim render` and `dropsim demo` (headless EGL)."""

import numpy as np
import pytest
from typer.testing import CliRunner

from dropsim.cli.main import app
from dropsim.maps.painter import Painter
from dropsim.params import MapParams
from dropsim.render import RenderError, Renderer, orbit_camera
from dropsim.scene import Scene
from conftest import baked

runner = CliRunner()
W, H = 320, 240

try:
    _R = Renderer(W, H)
except RenderError as exc:  # pragma: no cover - machines without EGL
    _R = None
    _WHY = str(exc)
pytestmark = pytest.mark.skipif(_R is None, reason="no EGL: apt-get install libegl1 "
                                                   "libgl1-mesa-dri")


@pytest.fixture(scope="module")
def wet_bunny():
    _, atlas = baked("bunny", 512)
    sc = Scene(capacity=20000, seed=4)
    b = sc.add_body(atlas)
    sc.scatter(b, 2500, lambda rng, n: rng.uniform(3e-6, 3e-5, n))
    fm = Painter.for_body(sc, b).paint()
    big = Scene(capacity=2000, seed=5)                            # fewer, larger droplets
    bb = big.add_body(atlas)
    big.scatter(bb, 250, lambda rng, n: rng.uniform(8e-5, 2.5e-4, n))
    fm.plain = Painter.for_body(big, bb, MapParams(bridge=False)).paint()   # footprints only
    view = _R.body(atlas)
    cam = orbit_camera(atlas.vertices.mean(0), 0.32, azimuth=35, elevation=12)
    return atlas, view, fm, cam


def _luma(img):
    return img.astype(float) @ [0.299, 0.587, 0.114]


def test_render_is_not_blank_and_covers_the_body(wet_bunny):
    import cv2

    atlas, view, fm, cam = wet_bunny
    view.base = (0.8, 0.78, 0.7)
    a = _R.render(cam, [(view, np.eye(4))], wet=False)
    view.base = (0.2, 0.9, 0.3)
    b = _R.render(cam, [(view, np.eye(4))], wet=False)
    view.base = (0.82, 0.78, 0.72)
    assert a.std() > 20
    body = np.abs(a.astype(int) - b.astype(int)).sum(-1) > 30
    # the projected triangles, rasterised on the CPU, cover the same pixels
    px = cam.project(atlas.vertices, W, H)
    ref = np.zeros((H, W), np.uint8)
    for f in atlas.faces:
        cv2.fillConvexPoly(ref, np.round(px[f] * 16).astype(np.int32), 1, shift=4)
    ref = ref.astype(bool)
    iou = (body & ref).sum() / (body | ref).sum()
    assert iou > 0.95, iou


def test_wet_render_changes_where_the_droplets_are(wet_bunny):
    """Pixels that change between the dry and the wet render vs the droplets' footprints (the
    height map's support) projected by the same camera: IoU > 0.8."""
    atlas, view, fm, cam = wet_bunny
    p = fm.plain
    view.set_maps(p.normal, p.coverage, p.wetness)
    dry = _R.render(cam, [(view, np.eye(4))], wet=False)
    wet = _R.render(cam, [(view, np.eye(4))], wet=True)
    mask = _R.render(cam, [(view, np.eye(4))], wet=True, mode=1)[..., 0] > 127
    changed = np.abs(wet.astype(int) - dry.astype(int)).sum(-1) > 12   # > 4 grey levels
    iou = (changed & mask).sum() / (changed | mask).sum()
    assert mask.sum() > 500 and iou > 0.8, iou


def test_no_visible_seam(wet_bunny):
    """Measure: for each mesh edge whose two faces face the camera and meet within 12 degrees,
    the luminance step between
    points 1.5 px either side of its projected midpoint in the wet render, minus the same step
    in the dry render (what the water adds). Bound: the median over UV seams is at most 1.25 x
    the median over ordinary edges + 2 grey levels (medians: a few droplet rims that happen to
    sit on an edge give steps of 50+ either way)."""
    atlas, view, fm, cam = wet_bunny
    view.set_maps(fm.normal, fm.coverage, fm.wetness)
    img = _luma(_R.render(cam, [(view, np.eye(4))], wet=True))
    img_dry = _luma(_R.render(cam, [(view, np.eye(4))], wet=False))
    from dropsim.geometry.mesh import Mesh

    m = Mesh(vertices=atlas.vertices, faces=atlas.faces, uvs=atlas.uvs, face_uvs=atlas.face_uvs,
             uv_source=np.zeros(len(atlas.uvs), np.int64))
    e = m.edges
    h = np.flatnonzero((e.twin >= 0) & (np.arange(len(e.twin)) < e.twin))
    f1, f2 = h // 3, e.twin[h] // 3
    eye = np.asarray(cam.eye)
    cen = atlas.vertices[atlas.faces].mean(1)
    facing = np.sum(atlas.face_normals * (eye - cen), 1) > 0
    # xatlas cuts charts along creases, where water shades differently on the two sides of
    # any edge; compare like with like: edges whose faces meet within 12 degrees
    flat = np.sum(atlas.face_normals[f1] * atlas.face_normals[f2], 1) > np.cos(np.radians(12))
    ok = facing[f1] & facing[f2] & flat
    a, b = atlas.vertices[e.v[h, 0]], atlas.vertices[e.v[h, 1]]
    pa, pb = cam.project(a, W, H), cam.project(b, W, H)
    mid = (pa + pb) / 2
    d = pb - pa
    nrm = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    p1, p2 = np.round(mid + 1.5 * nrm).astype(int), np.round(mid - 1.5 * nrm).astype(int)
    inside = ok & (np.linalg.norm(d, axis=1) > 3)
    for p in (p1, p2):
        inside &= (p[:, 0] >= 0) & (p[:, 0] < W) & (p[:, 1] >= 0) & (p[:, 1] < H)
    def step(im):
        return np.abs(im[p1[inside, 1], p1[inside, 0]] - im[p2[inside, 1], p2[inside, 0]])

    added = np.abs(step(img) - step(img_dry))
    seam = ~e.uv_continuous[h][inside]
    assert seam.sum() > 30 and (~seam).sum() > 300
    s_med, n_med = np.median(added[seam]), np.median(added[~seam])
    assert s_med <= 1.25 * n_med + 2.0, (s_med, n_med)


@pytest.mark.slow
def test_render_command_and_short_demo(tmp_path):
    out = tmp_path / "o"
    r = runner.invoke(app, ["demo", "-o", str(out), "--seconds", "1", "--fps", "8", "--size",
                            "160x120", "-r", "128"])
    assert r.exit_code == 0, r.output
    for name in ("demo.mp4", "demo_sheet.png", "demo_still.png", "bake/contact_sheet.png",
                 "demo/manifest.json", "demo_windshield.png", "demo-windshield/manifest.json"):
        assert (out / name).exists() and (out / name).stat().st_size > 0, name
    frames = sorted((out / "demo" / "render").glob("frame.*.png"))
    assert len(frames) == 8
    # the windshield shot: the wipers' blades drawn dark over the frames (the way out of the
    # first stroke: frames 2-4 of 8 at 8 fps)
    from dropsim.base.files import read_png

    ws = [read_png(p, flip=False)[0] for p in
          sorted((out / "demo-windshield" / "render").glob("frame.*.png"))]
    assert len(ws) == 8
    assert max((im.max(axis=2) < 30).mean() for im in ws[1:4]) > 0.002
    head = (out / "demo.mp4").read_bytes()[:64]
    assert b"ftyp" in head
    # the video, the manifest and the time step agree on the frame rate exactly
    import json

    import imageio_ffmpeg

    man = json.loads((out / "demo" / "manifest.json").read_text())
    reader = imageio_ffmpeg.read_frames(str(out / "demo.mp4"))
    meta = next(reader)
    reader.close()
    assert man["fps"] == 8 and meta["fps"] == 8
    assert abs(man["dt"] * man["substeps"] * man["fps"] - 1) < 1e-12
    r = runner.invoke(app, ["render", str(out / "demo"), "-o", str(tmp_path / "again"),
                            "--size", "96x64", "--no-video"])
    assert r.exit_code == 0, r.output
    assert len(list((tmp_path / "again").glob("frame.*.png"))) == 8
    r = runner.invoke(app, ["render", str(tmp_path)])
    assert r.exit_code == 2 and "no manifest.json" in r.output


@pytest.mark.slow
def test_demo_scene_face_renders_the_tears_and_the_sweat(tmp_path):
    """dropsim demo --scene face: both face shots simulated and rendered, the face in the
    frame (skin-coloured pixels in the middle of the picture)."""
    out = tmp_path / "f"
    r = runner.invoke(app, ["demo", "--scene", "face", "-o", str(out), "--seconds", "0.5",
                            "--fps", "8", "--size", "96x64", "-r", "64"])
    assert r.exit_code == 0, r.output
    from dropsim.base.files import read_png

    for name in ("demo_tears.png", "demo_sweat.png", "demo.mp4", "demo-tears/manifest.json",
                 "demo-sweat/manifest.json", "bake/contact_sheet.png"):
        assert (out / name).stat().st_size > 0, name
    for name in ("demo_tears.png", "demo_sweat.png"):
        img = read_png(out / name, flip=False)[0].astype(float)
        mid = img[20:44, 30:66, :3]
        skin = (mid[..., 0] > mid[..., 2] + 25).mean()          # red over blue: skin
        assert skin > 0.5, (name, skin)
    r = runner.invoke(app, ["demo", "--scene", "faces", "-o", str(out)])
    assert r.exit_code == 2 and "face" in r.output


@pytest.mark.slow
def test_simulate_preview_renders_while_simulating(tmp_path):
    out = tmp_path / "p"
    r = runner.invoke(app, ["simulate", "--builtin", "two-surfaces", "--frames", "4", "-o",
                            str(out), "--preview"])
    assert r.exit_code == 0, r.output
    frames = sorted((out / "preview").glob("frame.*.png"))
    assert len(frames) == 4 and (out / "preview" / "video.mp4").stat().st_size > 0
    from dropsim.base.files import read_png

    img, _ = read_png(frames[-1], flip=False)
    assert img.std() > 10


@pytest.mark.slow
def test_light_follows_the_camera_round_the_bunny(wet_bunny):
    """Lit from the camera's side at every azimuth: the bunny's mean luminance varies by less
    than 30 % over 8 azimuths (a fixed world light left it almost black from behind)."""
    atlas, view, fm, _ = wet_bunny
    means = []
    for az in range(0, 360, 45):
        cam = orbit_camera(atlas.vertices.mean(0), 0.32, azimuth=az, elevation=12)
        view.base = (0.8, 0.78, 0.7)
        a = _R.render(cam, [(view, np.eye(4))], wet=False)
        view.base = (0.2, 0.9, 0.3)
        b = _R.render(cam, [(view, np.eye(4))], wet=False)
        body = np.abs(a.astype(int) - b.astype(int)).sum(-1) > 30
        assert body.sum() > 2000
        means.append(_luma(a)[body].mean())
    view.base = (0.82, 0.78, 0.72)
    means = np.array(means)
    assert (means.max() - means.min()) / means.max() < 0.30, means


def _drop_on_pane(theta, pattern, period, S=400):
    """One large drop on a glass pane facing the camera, a wall 0.5 m behind it."""
    from dropsim.geometry.transforms import rigid
    from dropsim.params import Material
    from dropsim.render import Camera
    from dropsim.render.gl import Stage

    R = Renderer(S, S)
    _, atlas = baked("plane", 512, size=0.1, n=8)
    sc = Scene(capacity=10)
    M = rigid((0, 0, 0), (90, 0, 0))                          # the plane turned to face +z
    b = sc.add_body(atlas, transform=M, material=Material(contact_angle=theta))
    sc.add_droplets(b, [[0.5, 0.5]], 3e-4)
    fm = Painter.for_body(sc, b, MapParams(bridge=False)).paint()
    view = R.body(atlas)
    view.glass = True
    view.set_maps(fm.normal, fm.coverage, fm.wetness, fm.height)
    cam = Camera(eye=(0, 0, 0.25), target=(0, 0, 0), fov=20, near=0.01, far=10)
    R.stage = Stage(kind="wall", wall_point=(0, 0, -0.5), wall_normal=(0, 0, 1),
                    pattern=pattern, period=period)
    img = R.render(cam, [(view, M)]).mean(-1)
    mask = R.render(cam, [(view, M)], mode=1)[..., 0] > 127
    return img, mask


@pytest.mark.parametrize("theta", [30.0, 60.0, 90.0])
def test_a_drop_on_glass_is_a_lens_that_inverts_what_is_behind(theta):
    """Black on the left, white on the right behind the pane: through the drop, white on the
    left of its centre and black on the right (the scene behind, upside down and mirrored,
    as in photos of rain on a window)."""
    img, mask = _drop_on_pane(theta, "split", 0.05)
    S = img.shape[0]
    c = S // 2
    assert img[c, 20] < 30 and img[c, S - 20] > 150                # the wall itself
    cols = np.nonzero(mask[c])[0]
    r = (cols.max() - cols.min()) / 2
    assert r > 15
    left = img[c, int(c - 0.7 * r):c - 3].mean()
    right = img[c, c + 3:int(c + 0.7 * r)].mean()
    assert left > right + 60, (left, right)


def test_a_drop_on_glass_shows_a_smaller_image_of_a_checker_behind():
    """A checker behind the pane is seen through the drop with a smaller period (a real,
    inverted, minified image) than around it: by at least a factor 2."""
    img, mask = _drop_on_pane(90.0, "checker", 0.01)
    c = img.shape[0] // 2
    cols = np.nonzero(mask[c])[0]
    r = (cols.max() - cols.min()) / 2

    def period(row):
        b = row > row.mean()
        edges = np.count_nonzero(b[1:] != b[:-1])
        return 2 * len(row) / max(edges, 1)

    inside = np.mean([period(img[j, int(c - 0.6 * r):int(c + 0.6 * r)])
                      for j in range(c - 3, c + 4)])
    outside = np.mean([period(img[j, 10:int(c - 1.5 * r)]) for j in range(c - 3, c + 4)])
    assert inside * 2 < outside, (inside, outside)


@pytest.mark.slow
def test_the_demo_pane_shot_shows_large_refracting_drops(tmp_path):
    """The demo's pane shot at its default 960x540 camera: the landed drops' median footprint
    is at least 8 px across (world radii through the camera), and the drops refract (pixels
    inside them differ from the dry render)."""
    from dropsim.io.builtins import pane_scene
    from dropsim.render.cameras import median_drop_pixels, pane_camera
    from dropsim.io.run import run_to_folder
    from dropsim.render.video import run_bodies, stage_for, views_for
    from dropsim.io.run import read_manifest
    from dropsim.base.files import read_exr, read_png

    W2, H2 = 960, 540
    spec = pane_scene(1.5, 30, 256)
    sc, man = run_to_folder(spec, tmp_path / "pane")
    cam = pane_camera(W2, H2)
    px = median_drop_pixels(sc, cam, W2, H2)
    assert px is not None and px >= 8, px
    R = Renderer(W2, H2)
    bodies = run_bodies(read_manifest(tmp_path / "pane"))
    R.stage = stage_for(bodies)
    views = views_for(R, bodies)
    f = man["frames"]
    for b in bodies:
        n, _ = read_png(tmp_path / "pane" / f"{b.name}_normal.{f:04d}.png")
        c, _ = read_png(tmp_path / "pane" / f"{b.name}_coverage.{f:04d}.png")
        w, _ = read_png(tmp_path / "pane" / f"{b.name}_wetness.{f:04d}.png")
        hgt = read_exr(tmp_path / "pane" / f"{b.name}_height.{f:04d}.exr")["Y"]
        views[b.name].set_maps(n[..., :3], c / 255.0, w / 255.0, hgt)
    pose = [(views[b.name], b.matrix(sc.time)) for b in bodies]
    wet = R.render(cam, pose).astype(int)
    dry = R.render(cam, pose, wet=False).astype(int)
    drops = R.render(cam, pose, mode=1)[..., 0] > 127
    assert drops.sum() > 2000
    changed = np.abs(wet - dry).sum(-1) > 12                  # > 4 grey levels
    assert changed[drops].mean() > 0.5, changed[drops].mean()     # 0.60 measured


def test_a_renderer_keeps_working_after_another_is_made_and_freed():
    """Each renderer makes its own GL context current before it draws or uploads: one made
    and garbage-collected in the same process (an in-process `dropsim render`, a sweep worker's
    thumbnails) left a released context current, and the first renderer drew nothing."""
    import gc

    _, atlas = baked("sphere", 64)
    cam = orbit_camera(atlas.vertices.mean(0), 3.0, azimuth=30, elevation=20)
    other = Renderer(64, 48, samples=1)
    other.render(cam, [(other.body(atlas), np.eye(4))], wet=False)
    del other
    gc.collect()
    view = _R.body(atlas)                              # made after the other one went
    view.base = (0.8, 0.78, 0.7)
    a = _R.render(cam, [(view, np.eye(4))], wet=False)
    view.base = (0.2, 0.9, 0.3)
    b = _R.render(cam, [(view, np.eye(4))], wet=False)
    assert (np.abs(a.astype(int) - b.astype(int)).sum(-1) > 30).mean() > 0.05


def test_the_drops_layer_is_the_water_alone_with_alpha_from_its_coverage(wet_bunny):
    """Renderer.render_drops: transparent where there is no water (the stage, dry skin);
    opaque where the maps are covered, and there its colour is the full render's; laid over
    the render without water (straight alpha) it gives the full render back where it is
    opaque or transparent."""
    atlas, view, fm, cam = wet_bunny
    view.set_maps(fm.normal, fm.coverage, fm.wetness, fm.height)
    full = _R.render(cam, [(view, np.eye(4))])
    layer = _R.render_drops(cam, [(view, np.eye(4))])
    assert layer.shape == full.shape[:2] + (4,)
    a = layer[:, :, 3]
    assert a[:8, :8].max() == 0 and a[-8:, -8:].max() == 0       # the stage's corners
    assert (a == 255).mean() > 0.005 and ((a > 0) & (a < 255)).any()
    opaque = a == 255
    np.testing.assert_array_equal(layer[:, :, :3][opaque], full[opaque])
    mask = _R.render(cam, [(view, np.eye(4))], mode=1)[:, :, 0]
    np.testing.assert_array_equal(a, mask)


def test_render_layer_drops_writes_rgba_frames_and_no_video(lit_run, tmp_path):
    r = runner.invoke(app, ["render", str(lit_run), "-o", str(tmp_path / "d"), "--size",
                            "96x72", "--layer", "drops"])
    assert r.exit_code == 0, r.output
    from dropsim.base.files import read_png

    frames = sorted((tmp_path / "d").glob("frame.*.png"))
    assert len(frames) == 3 and not list((tmp_path / "d").glob("*.mp4"))
    img = read_png(frames[-1], flip=False)[0]
    assert img.shape == (72, 96, 4) and img[:, :, 3].max() > 200 and img[0, 0, 3] == 0
    r = runner.invoke(app, ["render", str(lit_run), "--layer", "water"])
    assert r.exit_code == 2 and "give full or drops" in r.output
