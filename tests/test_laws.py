"""Each physical law is written once as a numpy function and once as its ``wp.func`` twin, side by
side in one module; here both are evaluated on random inputs and must agree to float32
round-off (tolerances per law below: the kernels run in float32, numpy in float64)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dropsim.backend import warp
from dropsim.params import Environment, SurfaceParams, Water, choice_code
from dropsim.physics import air, forces, model, shape

wp = warp()

N = 4096


@wp.kernel
def k_shape(m: wp.array(dtype=wp.float64), rho: float, cap_f: wp.array(dtype=float),
            th: wp.array(dtype=float), law: int, paper_k: float,
            a_out: wp.array(dtype=float), areas: wp.array(dtype=wp.vec2),
            dfree: wp.array(dtype=float), rfree: wp.array(dtype=float)):
    i = wp.tid()
    a = shape.wp_contact_radius(m[i], rho, cap_f[i], wp.sin(th[i]), law, paper_k)
    a_out[i] = a
    areas[i] = shape.wp_cap_areas(a, th[i], wp.sin(th[i]), wp.cos(th[i]))
    dfree[i] = shape.wp_free_diameter(float(m[i]), rho)
    rfree[i] = shape.wp_free_radius(float(m[i]), rho)


@wp.kernel
def k_forces(a: wp.array(dtype=float), th: wp.array(dtype=float), n: wp.array(dtype=wp.vec3),
             wind: wp.array(dtype=wp.vec3), rel: wp.array(dtype=wp.vec3),
             fe: wp.array(dtype=wp.vec3), m: wp.array(dtype=wp.float64),
             speed: wp.array(dtype=float), kn: wp.array(dtype=float), rho_air: float, cd: float,
             adhesion: float, gamma: float, mu: float, visc: float, dcos: float, delta: float,
             drag: wp.array(dtype=wp.vec3), fN: wp.array(dtype=float),
             fric: wp.array(dtype=float), hold: wp.array(dtype=float)):
    i = wp.tid()
    s = wp.sin(th[i])
    c = wp.cos(th[i])
    drag[i] = forces.wp_wind_drag(a[i], th[i], s, c, n[i], wind[i], rel[i], rho_air, cd,
                                  delta)
    f = forces.wp_normal_force(fe[i], n[i], m[i], a[i], speed[i], kn[i], adhesion, gamma)
    fN[i] = f
    fric[i] = forces.wp_friction(mu, f, visc)   # visc: a retention force F_0 here
    hold[i] = forces.wp_pinning_hold(mu, f, gamma, 2.0 * a[i], dcos)


@wp.kernel
def k_air_drag(v: wp.array(dtype=wp.vec3), m: wp.array(dtype=float), ap: model.AirParams,
               out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[i] = air.drag_force(v[i], m[i], ap)


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("radius_law", ["cap", "paper"])
def test_shape_law_twins(device, rng, radius_law):
    m = 10 ** rng.uniform(-9, -4, N)
    th = np.radians(rng.uniform(5, 175, N))
    rho, k = 1000.0, 250.0
    d = device
    arr = lambda x, t=float: wp.array(np.asarray(x), dtype=t, device=d)  # noqa: E731
    outs = [wp.zeros(N, dtype=float, device=d), wp.zeros(N, dtype=wp.vec2, device=d),
            wp.zeros(N, dtype=float, device=d), wp.zeros(N, dtype=float, device=d)]
    code = choice_code(SurfaceParams, "radius_law", radius_law)
    wp.launch(k_shape, dim=N, inputs=[arr(m, wp.float64), rho, arr(shape.cap_factor(th)),
                                      arr(th), code, k], outputs=outs, device=d)
    a, areas, dfree, rfree = (o.numpy() for o in outs)
    a_ref = np.array([shape.droplet_contact_radius(mi, rho, ti, radius_law, k)
                      for mi, ti in zip(m, th)])
    np.testing.assert_allclose(a, a_ref, rtol=3e-6)                    # float32 pow
    side, top = shape.cap_areas(a_ref, th)
    np.testing.assert_allclose(areas[:, 0], side, rtol=2e-5)
    np.testing.assert_allclose(areas[:, 1], top, rtol=2e-5)
    np.testing.assert_allclose(dfree, shape.free_diameter(m, rho), rtol=3e-6)
    np.testing.assert_allclose(rfree, shape.free_radius(m, rho), rtol=3e-6)
    # one law in two forms: diameter = 2 radius (float64)
    np.testing.assert_allclose(shape.free_diameter(m, rho), 2 * shape.free_radius(m, rho),
                               rtol=1e-14)
    # the cap law against its definition: V = cap_factor R^3, a = R sin
    if radius_law == "cap":
        R = a_ref / np.sin(th)
        np.testing.assert_allclose(shape.cap_factor(th) * R ** 3, m / rho, rtol=1e-10)
        np.testing.assert_allclose(shape.cap_height(m / rho, th), R * (1 - np.cos(th)),
                                   rtol=1e-12)


@pytest.mark.parametrize("delta", [0.0, 2e-3])
def test_force_law_twins(device, rng, delta):
    """The Warp forces are the numpy laws (drag without and with a boundary layer of 2 mm,
    about the caps' heights here, so both branches of its profile are taken)."""
    d = device
    a = 10 ** rng.uniform(-4, -2.3, N)
    th = np.radians(rng.uniform(10, 170, N))
    n = _unit(rng, N)
    wind = rng.normal(scale=5.0, size=(N, 3))
    rel = wind - rng.normal(scale=0.3, size=(N, 3))
    fe = rng.normal(scale=1e-4, size=(N, 3))
    m = 10 ** rng.uniform(-8, -5, N)
    speed = rng.uniform(0, 0.5, N)
    speed[:100] = 0.0
    kn = rng.normal(scale=20.0, size=N)
    rho_air, cd, adh, gamma, mu, visc, dcos = 1.2, 1.0, 1.3, 0.072, 0.3, 2e-6, 0.5
    v3 = lambda x: wp.array(np.asarray(x, np.float32), dtype=wp.vec3, device=d)  # noqa: E731
    f1 = lambda x, t=float: wp.array(np.asarray(x), dtype=t, device=d)  # noqa: E731
    outs = [wp.zeros(N, dtype=wp.vec3, device=d)] + [wp.zeros(N, dtype=float, device=d)
                                                    for _ in range(3)]
    wp.launch(k_forces, dim=N, inputs=[f1(a), f1(th), v3(n), v3(wind), v3(rel), v3(fe),
                                       f1(m, wp.float64), f1(speed), f1(kn), rho_air, cd, adh,
                                       gamma, mu, visc, dcos, delta], outputs=outs, device=d)
    drag, fN, fric, hold = (o.numpy() for o in outs)
    ref = forces.wind_drag(a, th, n, wind, rel, rho_air, cd, delta)
    scale = np.linalg.norm(ref, axis=1) + 1e-12
    assert np.all(np.linalg.norm(drag - ref, axis=1) <= 1e-4 * scale + 1e-12)
    assert (np.linalg.norm(ref, axis=1)[np.sum(wind * n, axis=1) > 0] == 0).all()   # lee side
    fN_ref = forces.normal_force(fe, n, m, a, speed, kn, adh, gamma)
    tol = 1e-5 * (np.abs(np.sum(fe * n, 1)) + adh * gamma * 2 * a + np.abs(kn * m * speed ** 2))
    assert np.all(np.abs(fN - fN_ref) <= tol + 1e-12)
    np.testing.assert_allclose(fric, forces.friction(mu, fN_ref, visc), rtol=1e-4,
                               atol=1e-9)
    np.testing.assert_allclose(hold, forces.pinning_hold(mu, fN_ref, gamma, 2 * a, dcos),
                               rtol=1e-4, atol=1e-9)


def test_the_boundary_layer_factor_is_the_mean_square_of_the_seventh_power_profile():
    """boundary_factor(h, delta)^2 is the mean of (u/U)^2 = min(y/delta, 1)^(2/7) over
    0 <= y <= h (integrated numerically, 1e-4 relative), continuous at h = delta, rising with
    h towards 1; 1 with no boundary layer. The lift is its ratio times the tangential drag."""
    delta = 0.02
    h = np.array([1e-5, 3e-4, 1e-3, 5e-3, 0.0199, 0.02, 0.0201, 0.05, 1.0])
    for hi, f in zip(h, forces.boundary_factor(h, delta)):
        y = np.linspace(0.0, hi, 200001)
        ms = np.trapezoid(np.minimum(y / delta, 1.0) ** (2 / 7), y) / hi
        assert abs(f * f - ms) <= 1e-4 * ms, (hi, f * f, ms)
    f = forces.boundary_factor(h, delta)
    assert np.all(np.diff(f) > 0) and f[-1] < 1.0 and abs(f[5] - np.sqrt(7 / 9)) < 1e-12
    assert np.all(forces.boundary_factor(h, 0.0) == 1.0)
    n = np.array([0.0, 1.0, 0.0])
    assert forces.lift([3.0, -2.0, 4.0], n, 0.5) == pytest.approx(2.5)     # 0.5 |(3, 0, 4)|
    # the drag's tangential part scales with the factor at the cap's height (90 degrees: h = a)
    a = 1e-3
    free = forces.wind_drag(a, np.pi / 2, n, [-10.0, 0, 0], [-10.0, 0, 0], 1.2, 1.0)
    bl = forces.wind_drag(a, np.pi / 2, n, [-10.0, 0, 0], [-10.0, 0, 0], 1.2, 1.0, delta)
    assert bl[0] / free[0] == pytest.approx(forces.boundary_factor(a, delta) ** 2, rel=1e-12)


@pytest.mark.parametrize("law", ["raindrop", "sphere", "none"])
def test_air_drag_twins(device, rng, law):
    d = device
    m = 1000 * np.pi / 6 * (10 ** rng.uniform(-4, -2.2, N)) ** 3      # 0.1 to 6 mm drops
    v = rng.normal(scale=4.0, size=(N, 3))
    env = Environment(drag_law=law, wind=(0.0, 0.0, 0.0))
    ap = model.air_params(env, Water(), 0.0, 1e-3, 0, -10.0)
    out = wp.zeros(N, dtype=wp.vec3, device=d)
    wp.launch(k_air_drag, dim=N, inputs=[wp.array(v.astype(np.float32), dtype=wp.vec3, device=d),
                                         wp.array(m.astype(np.float32), dtype=float, device=d),
                                         ap], outputs=[out], device=d)
    ref = air.drag_host(v, m, 1000.0, law)
    got = out.numpy()
    scale = np.linalg.norm(ref, axis=1)
    assert np.all(np.linalg.norm(got - ref, axis=1) <= 2e-4 * scale + 1e-15)
    if law == "none":
        assert not got.any()


def test_furmidge_hysteresis_factor():
    assert forces.furmidge_delta_cos(1.0, 70.0, 100.0) == pytest.approx(
        math.cos(math.radians(70)) - math.cos(math.radians(100)))
    assert forces.furmidge_delta_cos(0.0, 70.0, 100.0) == 0.0
