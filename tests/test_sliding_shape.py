"""A sliding drop's footprint in the maps (MapParams.elongation): stretched along its velocity
by the aspect law of dropsim.maps.splat.footprint_axes (length over width growing linearly
with the capillary number to the corner threshold, the tail longer than the front), at the
cap's height, with its volume kept; round again when it stops."""

import math

import numpy as np
import pytest

from dropsim.maps.painter import Painter
from dropsim.maps.splat import corner_speed, footprint_axes
from dropsim.params import MapParams, Material, SurfaceParams, Water
from dropsim.scene import Scene
from conftest import baked

MAT = Material(contact_angle=60.0, advancing_angle=75.0, receding_angle=40.0)
M = 2e-5                                     # kg: a 20 uL drop, 5.4 mm across at rest


def footprint(speed, elongation=1.8, direction=(1.0, 0.0, 0.0), backend="auto"):
    """(length along the direction, width across it, rear extent, front extent, max height,
    volume) of one drop's painted footprint on a 5 cm plate at 512^2 (0.1 mm texels)."""
    _, atlas = baked("plane", 512, size=0.05, n=4)
    sc = Scene(capacity=4, params=SurfaceParams(coalescence=False), device="cpu")
    b = sc.add_body(atlas, material=MAT)
    d = np.asarray(direction, float)
    sc.add_droplets(b, [[0.5, 0.5]], M, velocity=[speed * d])
    p = Painter.for_body(sc, b, MapParams(elongation=elongation, bridge=False,
                                          backend=backend))
    fm = p.paint()
    on = fm.coverage > 0
    P = atlas.position[on].astype(float)
    c = sc.droplets()["position"][0].astype(float)
    across = np.cross([0.0, 1.0, 0.0], d)
    x, y = (P - c) @ d, (P - c) @ across
    texel = (0.05 / 512) ** 2
    vol = float(fm.height[on].sum()) * texel
    return dict(L=x.max() - x.min() + 0.05 / 512, W=y.max() - y.min() + 0.05 / 512,
                rear=-x.min(), front=x.max(), h=float(fm.height.max()), vol=vol, p=p, sc=sc)


def test_the_corner_speed_is_the_cox_voinov_threshold():
    """Ca* = theta_r^3 / (9 ln(L/l)) with ln(L/l) = 10: for water at a 40 degree receding
    angle, 0.27 m/s."""
    w = Water()
    want = math.radians(40.0) ** 3 / 90.0 * w.surface_tension / w.viscosity
    assert corner_speed(MAT, w) == pytest.approx(want, rel=1e-12)
    assert 0.2 < want < 0.35


@pytest.mark.parametrize("frac", [0.0, 0.5, 1.0, 2.0])
def test_a_sliding_drop_is_longer_and_thinner_with_its_volume_and_height_kept(frac):
    """At 0, 1/2, 1 and 2 times the corner speed: length / width is the law's aspect A =
    1 + 0.8 min(frac, 1) within 4 % (texels of 0.1 mm on a footprint of 5 mm), the rear
    reaches farther than the front by the law's ratio within 6 %, the height is the round
    cap's within 1 %, and the volume the drop's within 2 % (as the round one's is)."""
    U = corner_speed(MAT, Water())
    r = footprint(frac * U)
    A = 1.0 + 0.8 * min(frac, 1.0)
    assert r["L"] / r["W"] == pytest.approx(A, rel=0.04), (r["L"], r["W"])
    front, rear, _ = footprint_axes(frac * U, 0.8, U)
    if frac > 0:
        assert r["rear"] / r["front"] == pytest.approx(rear / front, rel=0.06)
    still = footprint(0.0)
    assert r["h"] == pytest.approx(still["h"], rel=0.01)
    assert r["vol"] == pytest.approx(M / 1000.0, rel=0.02)


def test_the_stretch_follows_the_velocity_and_relaxes_when_the_drop_stops():
    """Along a diagonal the footprint stretches the same way; when the drop's velocity is
    set to zero, the next paint (only what changed is redrawn) makes it round again."""
    U = corner_speed(MAT, Water())
    d = np.array([1.0, 0.0, 1.0]) / math.sqrt(2.0)
    r = footprint(U, direction=d)
    assert r["L"] / r["W"] == pytest.approx(1.8, rel=0.05)
    sc, p = r["sc"], r["p"]
    sc.pool.velocity.numpy()[:] = 0.0
    fm = p.paint()
    on = fm.coverage > 0
    P = sc.bodies[0].atlas.position[on].astype(float)
    c = sc.droplets()["position"][0].astype(float)
    x, y = (P - c) @ d, (P - c) @ np.cross([0.0, 1.0, 0.0], d)
    assert (x.max() - x.min()) / (y.max() - y.min()) == pytest.approx(1.0, abs=0.04)


def test_without_elongation_the_footprint_is_round_at_any_speed():
    U = corner_speed(MAT, Water())
    r = footprint(2 * U, elongation=1.0)
    assert r["L"] / r["W"] == pytest.approx(1.0, abs=0.02)


def _has_wgpu():
    from dropsim.webgpu.engine import EngineError

    try:
        Scene(capacity=4, device="wgpu")
    except (EngineError, ImportError):
        return False
    return True


@pytest.mark.parametrize("frac, direction", [(0.5, (1.0, 0.0, 0.0)), (1.0, (0.6, 0.0, 0.8)),
                                             (2.0, (0.0, 0.0, -1.0))])
def test_the_wgpu_maps_stretch_a_sliding_drop_as_the_cpu_maps_do(frac, direction):
    """The wgpu maps (splat.wgsl) draw the stretched footprint the CPU's draw: at 1/2, 1 and 2
    times the corner speed, along three directions, the coverage differs in at most 0.5 % of
    the footprint's texels (its rim: the two round a texel's distance differently), the
    height within 1e-6 m, and the aspect is the law's within 4 %."""
    if not _has_wgpu():
        pytest.skip("no WebGPU adapter here")
    U = corner_speed(MAT, Water())
    cpu = footprint(frac * U, direction=direction, backend="numpy")
    gpu = footprint(frac * U, direction=direction, backend="wgpu")
    assert gpu["p"]._backend() == "wgpu"
    A = 1.0 + 0.8 * min(frac, 1.0)
    assert gpu["L"] / gpu["W"] == pytest.approx(A, rel=0.04)
    fc, fg = cpu["p"].paint(), gpu["p"].paint()
    on = fc.coverage > 0
    assert (fc.coverage != fg.coverage).sum() <= 0.005 * on.sum()
    assert np.abs(fc.height - fg.height).max() < 1e-6
    assert gpu["vol"] == pytest.approx(cpu["vol"], rel=0.01)


def test_on_the_webgpu_engine_stretched_footprints_are_painted_by_the_wgpu_maps():
    """A scene of the WebGPU engine paints with the wgpu maps, stretched footprints too."""
    if not _has_wgpu():
        pytest.skip("no WebGPU adapter here")
    sc = Scene(capacity=4, device="wgpu")
    b = sc.add_body(baked("plane", 64, size=0.05, n=4)[1], material=MAT)
    assert Painter.for_body(sc, b)._backend() == "wgpu"
    assert Painter.for_body(sc, b, MapParams(elongation=1.5))._backend() == "wgpu"
