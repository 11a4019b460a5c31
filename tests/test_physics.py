"""Curved, moving bodies and frame-rate steps against analytic mechanics (tolerances stated).

* geodesics: an exact polyhedral geodesic across a cube's edges (unfolded path); Clairaut's
  relation (axial angular momentum) on a torus with an xatlas atlas (seams);
* rotating bodies: a free droplet on a spinning frictionless plate moves straight in the world;
  a droplet leaving a spinning plate's rim has the rim's velocity; a pinned droplet lets go when
  the centrifugal force beats the Furmidge retention;
* the Li et al. (2023) sliding law U = (m g sin a - F_0) / (beta w eta), F_0 the retention;
* frame-rate steps: incline, steady slide, Furmidge threshold, sphere detachment at dt = 1/60
  and dt = 1e-4 alike; no creep from rest when mu_s < mu_k.
"""

import math

import numpy as np
import pytest

from dropsim import shapes
from dropsim.geometry.mesh import from_arrays
from dropsim.geometry.transforms import Spin, rigid
from dropsim.params import Environment, Material, SurfaceParams, Water
from dropsim.physics.pool import AIR, SURFACE
from dropsim.physics.shape import contact_radius
from dropsim.scene import Scene
from conftest import baked

G = 9.81
FREE = Environment(gravity=(0, 0, 0), drag_coefficient=0.0)
NO_DRAG = Environment(drag_coefficient=0.0)
NOMERGE = SurfaceParams(coalescence=False)


def slick(**kw):
    """No friction, no retention, adhesion kept (it holds droplets on convex surfaces)."""
    return Material(**{"mu_kinetic": 0.0, "mu_static": 0.0, "pinning": 0.0, "beta": 0.0,
                       "adhesion": 1.0, **kw})


def rot_z(deg):
    return rigid(rotate=(0, 0, deg))


# ---------------------------------------------------------------------- geodesics
def test_cube_path_is_the_unfolded_straight_line(device):
    """No forces: a droplet crossing a cube's edge at 20 degrees follows the unfolded straight
    line exactly (within a texel): polyhedral geodesic, speed kept."""
    _, atlas = baked("cube", 256)
    sc = Scene(capacity=4, params=NOMERGE, environment=FREE, device=device)
    b = sc.add_body(atlas, material=slick())
    phi = math.radians(20.0)
    x0, z0, speed = -0.3, -0.2, 0.5
    sc.add_droplets_at_points(b, [[x0, 0.5, z0]], 1e-5,
                              velocity=[[speed * math.cos(phi), 0, speed * math.sin(phi)]])
    dt, n = 1e-3, 2000
    sc.run(n, dt)
    d = sc.droplets()
    s = speed * n * dt                       # path length
    s1 = (0.5 - x0) / math.cos(phi)          # where it reaches the top's +x edge
    assert s > s1 and z0 + s * math.sin(phi) < 0.5   # on the +x face, not past it
    want = np.array([0.5, 0.5 - (s - s1) * math.cos(phi), z0 + s * math.sin(phi)])
    texel = atlas.texel_size().max()
    assert np.linalg.norm(d["position"][0] - want) < 2 * texel
    assert abs(np.linalg.norm(d["velocity"][0]) - speed) < 1e-4 * speed


def torus_arrays(R=0.3, r=0.1, n_major=96, n_minor=48):
    """Vertices and triangles of a torus about z (shared vertices: no seams)."""
    u = np.linspace(0, 2 * np.pi, n_major, endpoint=False)
    v = np.linspace(0, 2 * np.pi, n_minor, endpoint=False)
    U, V = np.meshgrid(u, v, indexing="ij")
    P = np.stack([(R + r * np.cos(V)) * np.cos(U), (R + r * np.cos(V)) * np.sin(U),
                  r * np.sin(V)], -1).reshape(-1, 3)
    idx = np.arange(n_major * n_minor).reshape(n_major, n_minor)
    a, b_ = idx, np.roll(idx, -1, 0)
    c, d = np.roll(idx, -1, 1), np.roll(np.roll(idx, -1, 0), -1, 1)
    F = np.concatenate([np.stack([a, b_, d], -1).reshape(-1, 3),
                        np.stack([a, d, c], -1).reshape(-1, 3)])
    return P, F


def polyhedral_geodesic(P, F, f, p, d, length, every):
    """Points every ``every`` metres along the straightest geodesic of the triangle mesh (P, F)
    from point p of face f in direction d (in f's plane): straight across each face, and at
    each edge the direction turned about the edge onto the next face (the face unfolded). An
    independent reference (numpy, no dropsim code)."""
    edges = {}
    for fi, tri in enumerate(F):
        for k in range(3):
            edges.setdefault(frozenset((tri[k], tri[(k + 1) % 3])), []).append(fi)
    N = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    N /= np.linalg.norm(N, axis=1)[:, None]
    d = d / np.linalg.norm(d)
    travelled, nxt, out, entry = 0.0, every, [], None
    while travelled < length:
        best, kb = np.inf, -1
        for k in range(3):
            if k == entry:
                continue
            a, e = P[F[f, k]], P[F[f, (k + 1) % 3]] - P[F[f, k]]
            (t, s_), *_ = np.linalg.lstsq(np.array([d, -e]).T, a - p, rcond=None)
            if 1e-12 < t < best and -1e-9 <= s_ <= 1 + 1e-9:
                best, kb = t, k
        while nxt <= travelled + best and nxt <= length + 1e-12:
            out.append(p + d * (nxt - travelled))
            nxt += every
        travelled, p = travelled + best, p + d * best
        ia, ib = F[f, kb], F[f, (kb + 1) % 3]
        g = next(x for x in edges[frozenset((ia, ib))] if x != f)
        e = (P[ib] - P[ia]) / np.linalg.norm(P[ib] - P[ia])
        ang = math.atan2(np.dot(np.cross(N[f], N[g]), e), np.dot(N[f], N[g]))
        d = d * math.cos(ang) + np.cross(e, d) * math.sin(ang) + e * np.dot(e, d) * (1 - math.cos(ang))
        d -= np.dot(d, N[g]) * N[g]
        d /= np.linalg.norm(d)
        tri = list(F[g])
        ja, jb = tri.index(ia), tri.index(ib)
        entry, f = (ja if (ja + 1) % 3 == jb else jb), g
    return np.array(out)


def torus(R=0.3, r=0.1, n_major=96, n_minor=48):
    P, F = torus_arrays(R, r, n_major, n_minor)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return from_arrays(P, F, name="torus", unwrap=True)


@pytest.mark.slow
def test_clairaut_on_a_torus(device):
    """No forces: on a torus about z the axial angular momentum L_z = x v_y - y v_x of a free
    droplet stays within 10 % of its start over several revolutions (~6 m of path, hundreds of
    edge and seam crossings)."""
    mesh = torus()
    sc = Scene(capacity=4, params=NOMERGE, environment=FREE, device=device)
    b = sc.add_body(mesh, resolution=512, material=slick())
    start = np.array([0.4, 0.0, 0.0])                 # outer equator
    v0 = np.array([0.0, 0.8, 0.6]) * 1.0              # toroidal and poloidal
    sc.add_droplets_at_points(b, [start], 1e-6, velocity=[v0])
    L0 = start[0] * v0[1] - start[1] * v0[0]
    Ls, turns = [], 0.0
    last_angle = 0.0
    for _ in range(600):
        sc.run(10, 1e-3)
        d = sc.droplets()
        assert d["phase"][0] == SURFACE
        x, v = d["position"][0].astype(float), d["velocity"][0].astype(float)
        Ls.append(x[0] * v[1] - x[1] * v[0])
        ang = math.atan2(x[1], x[0])
        turns += ((ang - last_angle + math.pi) % (2 * math.pi) - math.pi) / (2 * math.pi)
        last_angle = ang
    Ls = np.array(Ls)
    assert abs(turns) > 2.0                            # several revolutions about the axis
    assert np.abs(Ls / L0 - 1).max() < 0.10, (Ls.min() / L0, Ls.max() / L0)
    assert abs(np.linalg.norm(v) - 1.0) < 0.01         # speed kept


@pytest.mark.slow
@pytest.mark.parametrize("n_major, n_minor", [(48, 24), (32, 16)])
def test_clairaut_on_coarse_tori(n_major, n_minor):
    """On tori of 2,304 and 1,024 triangles (coarser than the test above's 9,216) a free
    droplet's path follows the faces it crosses (the walk unfolds each edge with a hinge
    rotation; the interpolated normal enters only the forces), so L_z stays within 7 % over
    ~4 m of path, where the straightest polyhedral geodesic keeps it within about 6 % (the
    reliability issue's yardstick; measured at 512 texels over 6 m: 5.9 % and 6.0 %)."""
    mesh = torus(n_major=n_major, n_minor=n_minor)
    sc = Scene(capacity=4, params=NOMERGE, environment=FREE, device="cpu")
    b = sc.add_body(mesh, resolution=256, material=slick())
    start = np.array([0.4, 0.0, 0.0])
    v0 = np.array([0.0, 0.8, 0.6])
    sc.add_droplets_at_points(b, [start], 1e-6, velocity=[v0])
    L0 = start[0] * v0[1]
    Ls = []
    for _ in range(400):
        sc.run(10, 1e-3)
        d = sc.droplets()
        assert d["phase"][0] == SURFACE
        x, v = d["position"][0].astype(float), d["velocity"][0].astype(float)
        Ls.append(x[0] * v[1] - x[1] * v[0])
    assert np.abs(np.array(Ls) / L0 - 1).max() < 0.07
    assert abs(np.linalg.norm(v) - 1.0) < 0.01


@pytest.mark.parametrize("n_major, n_minor, direction", [(48, 24, (0.0, 0.5, 0.87)),
                                                       (32, 32, (0.0, 0.3, 0.95)),
                                                       (24, 12, (0.0, 0.8, 0.6))])
def test_a_free_droplet_follows_the_straightest_polyhedral_geodesic(n_major, n_minor,
                                                                     direction):
    """On coarse tori (2,304, 2,048 and 576 triangles) a free droplet's path is the straightest
    geodesic of the mesh (straight on each face, unfolded across each edge; the interpolated
    normal enters only the forces): within 0.5 mm of an independent tracer over 1 m. (On such
    meshes L_z itself drifts 13-19 % for steep poloidal directions, the polyhedral geodesic's
    own drift: measured with the tracer.)"""
    P, F = torus_arrays(n_major=n_major, n_minor=n_minor)
    mesh = torus(n_major=n_major, n_minor=n_minor)
    f0 = 5
    c = P[F[f0]].mean(0)
    n = np.cross(P[F[f0, 1]] - P[F[f0, 0]], P[F[f0, 2]] - P[F[f0, 0]])
    n /= np.linalg.norm(n)
    v0 = np.array(direction) - np.dot(direction, n) * n
    v0 /= np.linalg.norm(v0)
    sc = Scene(capacity=4, params=NOMERGE, environment=FREE, device="cpu")
    b = sc.add_body(mesh, resolution=512, material=slick())
    sc.add_droplets_at_points(b, [c], 1e-6, velocity=[v0])
    got = []
    for _ in range(100):
        sc.run(10, 1e-3)                                  # 1 cm of path at 1 m/s
        got.append(sc.droplets()["position"][0].astype(float))
    # the droplet's velocity lives in the interpolated normal's tangent plane: its direction
    # on the face is that of its first centimetre (still on the start face), where the
    # reference's starts
    want = polyhedral_geodesic(P, F, f0, c, got[0] - c, 1.0, 0.01)
    err = np.linalg.norm(np.array(got) - want[:len(got)], axis=1)
    assert err.max() < 5e-4, err.max()


# ---------------------------------------------------------------------- rotating bodies
def plate(device, transform, material, env=NO_DRAG, size=1.0, capacity=8):
    _, atlas = baked("plane", 256, size=size, n=8)
    sc = Scene(capacity=capacity, params=NOMERGE, environment=env, device=device)
    b = sc.add_body(atlas, transform=transform, material=material)
    return sc, b


def keyframed_spin(omega):
    """The same spin as keyframes every 0.25 s (already turning before t = 0): its angular
    velocity comes from differences of the rotation."""
    from dropsim.geometry.transforms import Keyframes

    ts = np.arange(-0.5, 3.01, 0.25)
    return Keyframes(ts, [[0, 0, 0]] * len(ts), [[0, math.degrees(omega * t), 0] for t in ts])


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["spin", "keyframes"])
@pytest.mark.parametrize("omega", [2.0, 6.0])
def test_free_droplet_on_a_spinning_plate_moves_straight(device, omega, kind):
    """A frictionless droplet on a horizontal plate spinning about its normal moves on a
    straight line at constant velocity in the world (within 2 % of the distance travelled),
    whether the spin is given exactly (Spin) or differenced from keyframes."""
    tf = Spin((0, omega, 0)) if kind == "spin" else keyframed_spin(omega)
    sc, b = plate(device, tf, slick())
    x0 = np.array([0.1, 0.0, 0.05])
    u = np.array([0.05, 0.0, 0.12])                         # world velocity
    v_rel = u - np.cross([0, omega, 0], x0)                 # relative to the plate at t = 0
    sc.add_droplets_at_points(b, [x0], 1e-5, velocity=[v_rel])
    T = 2.0
    sc.run(int(T / 1e-3), 1e-3)
    d = sc.droplets()
    assert d["phase"][0] == SURFACE
    want = x0 + u * T
    dist = np.linalg.norm(u) * T
    assert np.linalg.norm(d["world"][0] - want) < 0.02 * dist, (d["world"][0], want)


@pytest.mark.slow
@pytest.mark.parametrize("omega", [4.0, 10.0])
def test_droplet_leaves_a_spinning_rim_with_the_rims_velocity(device, omega):
    """A droplet creeping outward on a spinning plate (strong contact-line friction) leaves the
    rim with the rim's velocity w R tangentially (within 1 %)."""
    sc, b = plate(device, Spin((0, omega, 0)), slick(beta=800.0),
                  env=Environment(drag_coefficient=0.0, kill_plane=-5.0))
    sc.add_droplets_at_points(b, [[0.47, 0.0, 0.0]], 2e-5)
    for _ in range(20000):
        sc.step(1e-3)
        d = sc.droplets()
        if d["phase"][0] == AIR:
            break
    assert d["phase"][0] == AIR
    p, v = d["position"][0].astype(float), d["velocity"][0].astype(float)
    r = math.hypot(p[0], p[2])
    tangent = np.cross([0, 1, 0], [p[0], 0, p[2]]) / r
    assert abs(v @ tangent - omega * r) <= 0.01 * omega * r, (v @ tangent, omega * r)


class SpinUp:
    """A plate about y spun up from rest at constant angular acceleration (rad/s^2)."""

    def __init__(self, alpha):
        self.alpha = alpha

    def __call__(self, t):
        return rigid(rotate=(0, math.degrees(0.5 * self.alpha * t * t), 0))

    def angular(self, t):
        return np.array([0, self.alpha * t, 0.0]), np.array([0, self.alpha, 0.0])


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [5.0, 10.0])
def test_pinned_droplet_lets_go_when_centrifugal_beats_retention(device, alpha):
    """A droplet at radius r on a horizontal plate spun up at alpha rad/s^2 is held while
    m r sqrt(w^4 + alpha^2) <= F_0 = gamma w_c dcos (Furmidge) and lets go at that w (5 %).
    (At these spin-ups the tangential term alpha^2 is 2-8 % of w^4: the law's both terms count;
    a slower spin-up, 0.5 rad/s^2, gave the same 0.02 % agreement in 10 times the steps.)"""
    mat = Material(mu_kinetic=0.0, mu_static=0.0, beta=50.0, pinning=1.0, adhesion=1.0,
                   contact_angle=90.0, advancing_angle=100.0, receding_angle=70.0)
    r, m = 0.3, 2e-5
    sc, b = plate(device, SpinUp(alpha), mat)
    sc.add_droplets_at_points(b, [[r, 0.0, 0.0]], m)
    w = Water()
    a = float(contact_radius(m / w.density, math.radians(90.0)))
    F0 = w.surface_tension * 2 * a * (math.cos(math.radians(70)) - math.cos(math.radians(100)))
    w_pred = ((F0 / (m * r)) ** 2 - alpha ** 2) ** 0.25
    dt = 1e-3
    while sc.time < 3 * w_pred / alpha:
        sc.step(dt)
        if np.linalg.norm(sc.droplets()["velocity"][0]) > 0:
            break
    w_release = alpha * sc.time
    assert abs(w_release - w_pred) <= 0.05 * w_pred, (w_release, w_pred)


def test_spin_in_scene_files_and_differenced_keyframes(tmp_path):
    """`angular_velocity` in a scene file makes a Spin; keyframed rotation gives the same
    angular velocity by differences."""
    from dropsim.geometry.transforms import Keyframes, angular_motion
    from dropsim.io.scenefile import build_bodies, parse_scene

    spec = parse_scene({"bodies": [{"name": "p", "mesh": "builtin:plane", "resolution": 16,
                                    "angular_velocity": [0, 3.0, 0]}]})
    (_, _, tf, _), = build_bodies(spec)
    np.testing.assert_allclose(angular_motion(tf, 0.4, 1e-3)[0], [0, 3.0, 0])
    kf = Keyframes([0, 1], [[0, 0, 0]] * 2, [[0, 0, 0], [0, math.degrees(3.0), 0]])
    w, al = angular_motion(kf, 0.5, 1e-3)
    np.testing.assert_allclose(w, [0, 3.0, 0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(al, 0, atol=1e-3)


# ---------------------------------------------------------------------- sliding law, frame rate
def li_speed(m, alpha_deg, mat, water=Water()):
    a = float(contact_radius(m / water.density, math.radians(mat.contact_angle)))
    w = 2 * a
    F0 = mat.pinning * water.surface_tension * w * (
        math.cos(math.radians(mat.receding_angle)) - math.cos(math.radians(mat.advancing_angle)))
    drive = m * G * math.sin(math.radians(alpha_deg))
    return (drive - F0) / (mat.beta * w * water.viscosity), F0, drive


@pytest.mark.parametrize("dt", [1e-3, 1 / 60])
@pytest.mark.parametrize("m, angle, beta", [(3e-5, 30.0, 50.0), (6e-5, 60.0, 100.0),
                                            (2e-5, 45.0, 30.0)])
def test_li_steady_sliding_speed(device, dt, m, angle, beta):
    """Steady speed on an incline = (m g sin a - F_0) / (beta w eta) within 2 %, at dt = 1 ms
    and at frame-rate steps."""
    mat = Material(mu_kinetic=0.0, mu_static=0.0, pinning=0.5, beta=beta, adhesion=1.0)
    U, F0, drive = li_speed(m, angle, mat)
    assert drive > 1.5 * F0 and U > 0
    sc = Scene(capacity=4, params=NOMERGE, environment=NO_DRAG, device=device)
    _, atlas = baked("plane", 256, size=40.0, n=8)
    b = sc.add_body(atlas, transform=rot_z(angle), material=mat)
    sc.add_droplets(b, [[0.5, 0.8]], m)
    tau = m / (beta * 2 * float(contact_radius(m / 1000, math.pi / 2)) * 1e-3)
    sc.run(int(max(8 * tau, 0.5) / dt), dt)
    v = np.linalg.norm(sc.droplets()["velocity"][0])
    assert abs(v - U) <= 0.02 * U, (v, U)


@pytest.mark.slow
@pytest.mark.parametrize("dt", [1e-4, 1 / 60])
@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_incline_acceleration_at_any_step(device, dt, mu):
    """a = g (sin a - mu cos a) within 2 % from the distance slid in 1 s."""
    alpha = 30.0
    mat = Material(mu_kinetic=mu, mu_static=mu, pinning=0.0, beta=0.0, adhesion=0.0)
    sc = Scene(capacity=4, params=NOMERGE, environment=NO_DRAG, device=device)
    _, atlas = baked("plane", 256, size=12.0, n=8)
    b = sc.add_body(atlas, transform=rot_z(alpha), material=mat)
    sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
    x0 = sc.droplets()["world"][0]
    n = int(round(1.0 / dt))
    sc.run(n, dt)
    s = np.linalg.norm(sc.droplets()["world"][0] - x0)
    a_true = G * (math.sin(math.radians(alpha)) - mu * math.cos(math.radians(alpha)))
    assert abs(2 * s / (n * dt) ** 2 - a_true) <= 0.02 * a_true


@pytest.mark.slow
@pytest.mark.parametrize("dt", [1e-4, 1 / 60])
def test_furmidge_threshold_at_any_step(device, dt):
    """On a vertical wall, the largest droplet that stays has m g = F_0 (within 5 %)."""
    w = Water()
    mat = Material(mu_kinetic=0.0, mu_static=0.0, beta=50.0, adhesion=1.0, contact_angle=90.0,
                   pinning=1.0)
    dc = math.cos(math.radians(mat.receding_angle)) - math.cos(math.radians(mat.advancing_angle))
    # m g = gamma 2 a dc with a the hemisphere radius: a^2 = 3 gamma dc / (pi rho g)
    a = math.sqrt(3 * w.surface_tension * dc / (math.pi * w.density * G))
    m_crit = w.density * 2 * math.pi / 3 * a ** 3
    masses = m_crit * np.array([0.9, 0.95, 1.05, 1.1])
    sc = Scene(capacity=8, params=NOMERGE, environment=NO_DRAG, device=device)
    _, atlas = baked("plane", 256, size=1.0, n=8)
    b = sc.add_body(atlas, transform=rot_z(90.0), material=mat)
    uv = np.array([[0.2, 0.8], [0.4, 0.8], [0.6, 0.8], [0.8, 0.8]])
    sc.add_droplets(b, uv, masses)
    x0 = sc.droplets()["world"]
    sc.run(int(round(0.5 / dt)), dt)
    moved = np.linalg.norm(sc.droplets()["world"] - x0, axis=1) > 1e-4
    assert list(moved) == [False, False, True, True]


@pytest.mark.slow
@pytest.mark.parametrize("dt", [1e-4, 5e-4, 1 / 60])
def test_sphere_detach_at_cos_two_thirds_at_any_step(device, dt):
    """A droplet sliding over the top of a frictionless sphere leaves it at cos(theta) = 2/3
    +- 0.02 (the curvature term of the normal balance; the issue asks 0.03) at every step size.
    It starts at theta0 = 0.35 rad, off the seam, with the speed it would have had from the top
    (v^2 = 2 g R (1 - cos theta0)), so the law is the released bead's and the run is short."""
    sph = shapes.uv_sphere(radius=1.0, n_lat=64, n_lon=128)
    sc = Scene(capacity=4, params=NOMERGE, environment=NO_DRAG, device=device)
    b = sc.add_body(sph, resolution=256, material=Material(mu_kinetic=0.0, mu_static=0.0,
                                                           pinning=0.0, beta=0.0, adhesion=0.0))
    th, phi, g = 0.35, 0.3, 9.81
    v = math.sqrt(2 * g * (1 - math.cos(th)))
    sc.add_droplets_at_points(b, [[math.sin(th) * math.cos(phi), math.cos(th),
                                   math.sin(th) * math.sin(phi)]], 1e-5,
                              velocity=[[v * math.cos(th) * math.cos(phi), -v * math.sin(th),
                                         v * math.cos(th) * math.sin(phi)]])
    last = None
    for _ in range(int(10 / dt)):
        sc.step(dt)
        d = sc.droplets()
        if d["phase"][0] != SURFACE:
            break
        last = d["position"][0].astype(float)
    assert d["phase"][0] == AIR
    cos_leave = last[1] / np.linalg.norm(last)
    assert abs(cos_leave - 2 / 3) <= 0.02, cos_leave


@pytest.mark.parametrize("dt", [1e-3, 1 / 60])
def test_no_creep_from_rest_when_static_below_kinetic(device, dt):
    """mu_s = 0 < mu_k with a drive below mu_k F_N: the droplet does not move at all."""
    mat = Material(mu_kinetic=0.8, mu_static=0.0, pinning=0.0, beta=0.0, adhesion=0.0)
    sc = Scene(capacity=4, params=NOMERGE, environment=NO_DRAG, device=device)
    _, atlas = baked("plane", 256, size=6.0, n=8)
    b = sc.add_body(atlas, transform=rot_z(30.0), material=mat)
    sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
    x0 = sc.droplets()["world"][0]
    sc.run(int(2 / dt), dt)
    assert np.linalg.norm(sc.droplets()["world"][0] - x0) < 1e-7


def test_moving_droplets_take_substeps_resting_ones_one(device):
    from dropsim.physics.surface import substep_counts

    mat = Material(mu_kinetic=0.0, mu_static=0.0, pinning=0.0, beta=0.0, adhesion=0.0)
    sc = Scene(capacity=4, params=NOMERGE, environment=NO_DRAG, device=device)
    _, atlas = baked("plane", 256, size=12.0, n=8)
    b = sc.add_body(atlas, transform=rot_z(30.0), material=mat)
    sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
    sc.run(30, 1 / 60)
    n = substep_counts(sc, 1 / 60)
    assert n[0] > 8


# ---------------------------------------------------------------------- API
def test_droplets_report_world_velocity_and_island(device):
    """A droplet resting on a spinning plate moves with the plate: world velocity w x r."""
    sc, b = plate(device, Spin((0, 2.0, 0)), Material(pinning=5.0, adhesion=1.0))
    sc.add_droplets_at_points(b, [[0.2, 0.0, 0.0]], 1e-6)
    sc.run(5, 1e-3)
    d = sc.droplets()
    r = d["world"][0]
    np.testing.assert_allclose(d["world_velocity"][0], np.cross([0, 2.0, 0], r), atol=1e-4)
    assert d["island"][0] == b.atlas.face_island[d["face"][0] - b.face_offset] >= 0


def test_constant_scale_in_a_transform_is_applied_at_load(device):
    mesh, _ = baked("plane", 64)
    S = np.diag([2.0, 1.0, 3.0, 1.0])
    sc = Scene(capacity=4, device=device)
    b = sc.add_body(mesh, resolution=64, transform=S)
    ext = np.ptp(b.atlas.vertices, axis=0)
    np.testing.assert_allclose(ext / np.ptp(mesh.vertices, axis=0).clip(1e-12)
                               * (np.ptp(mesh.vertices, axis=0) > 0), [2.0, 0.0, 3.0],
                               atol=1e-9)
    np.testing.assert_allclose(b.matrix(0.0), np.eye(4))
    from dropsim.params import ParameterError

    with pytest.raises(ParameterError, match="baked atlas cannot be rescaled"):
        sc.add_body(b.atlas, transform=S)
    with pytest.raises(ParameterError, match="scale that changes with time"):
        sc.add_body(mesh, resolution=64, transform=lambda t: np.diag([1 + t, 1, 1, 1]))
        sc.bodies[-1].matrix(1.0)


def test_landing_on_a_spinning_plate_keeps_the_world_velocity(device):
    """A drop falling straight down onto a spinning frictionless plate lands with the velocity
    relative to the surface point, -w x r: in the world it keeps its (zero) horizontal
    velocity (within 1 % of w r) and then moves straight."""
    omega = 3.0
    sc, b = plate(device, Spin((0, omega, 0)), slick())
    x = np.array([0.2, 0.01, 0.1])
    sc.add_air_droplets([x], [[0.0, -0.5, 0.0]], 1e-5)
    for _ in range(200):
        sc.step(1e-4)
        d = sc.droplets()
        if d["phase"][0] == SURFACE:
            break
    assert d["phase"][0] == SURFACE
    vw = d["world_velocity"][0]
    r = np.linalg.norm(d["world"][0][[0, 2]])
    assert np.hypot(vw[0], vw[2]) <= 0.01 * omega * r, (vw, omega * r)


@pytest.mark.slow
def test_helix_on_a_cylinder(device):
    """No forces: on the built-in cylinder (axis y) a free droplet follows a helix: its axial
    velocity and its angular momentum about the axis stay within 1 % (Clairaut, r constant)."""
    cyl = shapes.builtin("cylinder")
    sc = Scene(capacity=4, params=NOMERGE, environment=FREE, device=device)
    b = sc.add_body(cyl, resolution=512, material=slick())
    x0, v0 = np.array([0.5, 0.1, 0.0]), np.array([0.0, 0.05, 1.0])
    sc.add_droplets_at_points(b, [x0], 1e-6, velocity=[v0])
    L0 = x0[2] * v0[0] - x0[0] * v0[2]
    for _ in range(50):
        sc.run(100, 1e-3)
        d = sc.droplets()
        assert d["phase"][0] == SURFACE
        x, v = d["position"][0].astype(float), d["velocity"][0].astype(float)
        assert abs(v[1] - v0[1]) <= 0.01 * v0[1]
        assert abs((x[2] * v[0] - x[0] * v[2]) / L0 - 1) <= 0.01


# ---------------------------------------------------------------------- sleeping droplets
@pytest.mark.slow
@pytest.mark.parametrize("every", [1, 3])
@pytest.mark.parametrize("moving_body", [False, True])
def test_sleeping_droplets_change_nothing(device, moving_body, every):
    """Pinned droplets that sleep (skip the step while nothing acting on them changes) give the
    same trajectories and maps, bit for bit, as when every droplet is integrated and searched
    for neighbours: with rain landing and merging among them, with the body keyframed to tilt
    half-way through, with the neighbour search every step (sleepers skip it) and every third."""
    from dropsim.emitters import Condensation, Rain
    from dropsim.geometry.transforms import Keyframes
    from dropsim.maps.painter import Painter

    _, atlas = baked("plane", 256, size=0.3, n=8)
    out, sleepers = [], []
    for sleep in (True, False):
        params = SurfaceParams(sleep=sleep, trail_subdivision=1, coalesce_every=every)
        sc = Scene(capacity=3000, params=params, device=device, seed=5,
                   environment=Environment(wind=(1.0, 0, 0), kill_plane=-1.0))
        tf = (Keyframes([0.0, 0.15, 0.25], [[0, 0, 0]] * 3, [[0, 0, 10], [0, 0, 10], [0, 0, 40]])
              if moving_body else rigid(rotate=(0, 0, 10)))
        b = sc.add_body(atlas, transform=tf, material=Material(pinning=1.0))
        sc.add_emitter(Condensation(body=0, count=300, median_diameter=1.5e-3))
        sc.add_emitter(Rain(intensity=200.0, height=0.2, size=(0.25, 0.25)))
        p = Painter.for_body(sc, b)
        maps = []
        for _ in range(8):                            # 0.264 s: past the tilt
            sc.run(33, 1e-3)
            maps.append(p.paint(0.033).height.copy())
        d = sc.droplets()
        out.append((d, maps, sc.mass_budget(), sc.counts()))
        sleepers.append(int(((d["flags"] & 4) != 0).sum()))
    (d1, m1, b1, c1), (d2, m2, b2, c2) = out
    for k in ("position", "velocity", "mass", "face", "uv", "id", "accel"):
        np.testing.assert_array_equal(d1[k], d2[k], err_msg=k)
    for a, b_ in zip(m1, m2):
        np.testing.assert_array_equal(a, b_)
    assert b1 == b2 and c1 == c2
    assert c1["merged_total"] > 0 and c1["attached_total"] > 0
    assert sleepers[0] > 20 and sleepers[1] == 0    # some slept; without sleeping none do


@pytest.mark.slow
def test_reused_grid_and_sleepers_find_every_neighbour(device):
    """The neighbour search that reuses its hash grid (droplets that joined or moved far are
    found through a small second grid) and lets sleepers skip (woken by any neighbour that
    came, went, grew or merged) gives the merges and trajectories of searching for everyone
    in a fresh grid every step: the same merges, landings and counts, positions within 1e-6
    m (only the order of summing the attractions differs)."""
    from dropsim.emitters import Condensation, Rain

    _, atlas = baked("plane", 256, size=0.3, n=8)
    out, builds = [], []
    for fast in (True, False):
        params = SurfaceParams(sleep=fast, trail_subdivision=1)
        sc = Scene(capacity=4000, params=params, device=device, seed=7,
                   environment=Environment(kill_plane=-1.0))
        sc.add_body(atlas, transform=rigid(rotate=(0, 0, 25)), material=Material(pinning=0.6))
        sc.coalescer.reuse = fast
        sc.add_emitter(Condensation(body=0, count=600, median_diameter=1.2e-3))
        sc.add_emitter(Rain(intensity=300.0, height=0.2, size=(0.25, 0.25)))
        sc.run(300, 1e-3)
        d = sc.droplets()
        order = np.argsort(d["id"])
        out.append(({k: d[k][order] for k in ("id", "position", "mass", "face")},
                    sc.counts(), sc.mass_budget()))
        builds.append(sc.coalescer.builds)
    (d1, c1, b1), (d2, c2, b2) = out
    assert c1 == c2, (c1, c2)
    assert c1["merged_total"] > 50 and c1["attached_total"] > 0
    np.testing.assert_array_equal(d1["id"], d2["id"])
    np.testing.assert_array_equal(d1["face"], d2["face"])
    np.testing.assert_allclose(d1["position"], d2["position"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(d1["mass"], d2["mass"], rtol=1e-12)
    if str(device) == "cpu":
        assert builds[0] < 0.5 * builds[1], builds       # the grid was reused


def test_most_resting_droplets_sleep(device):
    from dropsim.emitters import Condensation

    _, atlas = baked("plane", 256, size=0.3, n=8)
    sc = Scene(capacity=1000, params=SurfaceParams(), device=device, seed=1)
    sc.add_body(atlas, transform=rigid(rotate=(0, 0, 10)), material=Material(pinning=1.0))
    sc.add_emitter(Condensation(body=0, count=300, median_diameter=1e-3))
    sc.run(50, 1e-3)
    d = sc.droplets()
    asleep = (d["flags"] & 4) != 0
    assert asleep.mean() > 0.5, asleep.mean()
