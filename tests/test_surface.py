"""Surface droplets against known answers (tolerances stated in each test)."""

import math

import numpy as np
import pytest

from dropsim.physics.pool import AIR, SURFACE, TRAIL
from dropsim.params import Environment, Material, ParameterError, SurfaceParams, Water
from dropsim.scene import Scene
from conftest import baked

G = 9.81
NO_DRAG = Environment(drag_coefficient=0.0)


def rot_z(deg):
    a = math.radians(deg)
    T = np.eye(4)
    T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return T


def rot_x(deg):
    a = math.radians(deg)
    T = np.eye(4)
    T[1:3, 1:3] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return T


def coulomb(mu):
    """Coulomb friction alone: no pinning, no contact-line friction, no adhesion."""
    return Material(mu_kinetic=mu, mu_static=mu, pinning=0.0, beta=0.0, adhesion=0.0)


def plane_scene(device="cpu", angle=30.0, material=None, size=6.0, params=None, env=NO_DRAG,
                capacity=64):
    _, atlas = baked("plane", 256, size=size, n=8)
    sc = Scene(capacity=capacity, params=params or SurfaceParams(coalescence=False),
               environment=env, device=device)
    b = sc.add_body(atlas, transform=rot_z(angle), material=material or coulomb(0.0))
    return sc, b


@pytest.mark.parametrize("mu", [0.0, 0.2, 0.45])
def test_incline_acceleration(device, mu):
    """a = g (sin a - mu cos a) within 1 %, fitted to the positions of 1 s of sliding."""
    alpha = 30.0
    sc, b = plane_scene(device, alpha, coulomb(mu))
    sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
    xs = []
    for _ in range(1000):
        sc.step(1e-3)
        xs.append(sc.droplets()["world"][0])
    xs = np.array(xs)
    s = np.linalg.norm(xs - xs[0], axis=1)
    t = np.arange(1000) * 1e-3
    a_fit = 2 * np.polyfit(t, s, 2)[0]
    a_true = G * (math.sin(math.radians(alpha)) - mu * math.cos(math.radians(alpha)))
    assert abs(a_fit - a_true) <= 0.01 * a_true, (a_fit, a_true)
    # it slides straight down the slope
    down = np.array([-math.cos(math.radians(alpha)), -math.sin(math.radians(alpha)), 0])
    np.testing.assert_allclose((xs[-1] - xs[0]) / s[-1], down, atol=1e-4)


@pytest.mark.parametrize("mu", [math.tan(math.radians(30.0)) + 1e-3, 0.8])
def test_incline_at_rest_stays_at_rest(device, mu):
    sc, b = plane_scene(device, 30.0, coulomb(mu))
    sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
    x0 = sc.droplets()["world"][0]
    sc.run(500, 1e-3)
    d = sc.droplets()
    assert np.linalg.norm(d["world"][0] - x0) < 1e-6 and np.linalg.norm(d["velocity"][0]) == 0


def _furmidge_mass(mat, water):
    """m g = gamma w (cos r - cos a), w = 2a, hemisphere a^3 = 3 m / (2 pi rho)."""
    dc = math.cos(math.radians(mat.receding_angle)) - math.cos(math.radians(mat.advancing_angle))
    k = water.surface_tension * 2 * dc
    a = math.sqrt(k / (water.density * 2 * math.pi / 3 * G))
    return water.density * 2 * math.pi / 3 * a ** 3


def test_furmidge_largest_pinned_droplet(device):
    """On a vertical plane the largest droplet that stays pinned has m g = gamma w (cos r - cos a)
    within 5 %; heavier ones slide, lighter ones stay."""
    mat = Material(mu_kinetic=0.0, mu_static=0.0, beta=0.0, adhesion=1.0, contact_angle=90.0)
    sc = Scene(capacity=64, params=SurfaceParams(coalescence=False), environment=NO_DRAG,
               device=device)
    _, atlas = baked("plane", 256, size=1.0, n=8)
    b = sc.add_body(atlas, transform=rot_x(90.0), material=mat)   # normal +Y -> +Z: vertical
    m_star = _furmidge_mass(mat, sc.water)
    ratios = np.linspace(0.8, 1.2, 41)
    uv = np.stack([np.linspace(0.05, 0.95, 41), np.full(41, 0.5)], 1)
    sc.add_droplets(b, uv, ratios * m_star)
    x0 = sc.droplets()["world"]
    sc.run(50, 1e-3)
    moved = np.linalg.norm(sc.droplets()["world"] - x0, axis=1) > 1e-6  # float32 round-off
    largest_pinned = ratios[~moved].max()
    assert abs(largest_pinned - 1.0) <= 0.05, largest_pinned
    assert moved[ratios > 1.01].all() and not moved[ratios < 0.99].any()


def _slide_path(name, seam_mode="carry", steps=1500):
    _, atlas = baked(name, 256, size=3.0, n=8)
    sc = Scene(capacity=8, params=SurfaceParams(coalescence=False, seam_mode=seam_mode),
               environment=NO_DRAG)
    b = sc.add_body(atlas, transform=rot_z(10.0), material=coulomb(0.0))
    sc.add_droplets_at_points(b, [[0.9, 0.0, 0.4]], 1e-5, velocity=[[0.0, 0.0, -0.6]])
    path = []
    for _ in range(steps):
        sc.step(1e-3)
        path.append(sc.droplets()["position"][0].astype(float))
    return np.array(path), atlas


@pytest.mark.slow
def test_seam_does_not_bend_the_path(record_property):
    """One island vs two islands (one rotated, one mirrored): the same 3D path within one texel
    over 2 m of travel; the paper's eq. (24) departs from it."""
    ref, a1 = _slide_path("plane")
    two, a2 = _slide_path("plane_two_islands")
    travel = np.linalg.norm(np.diff(ref, axis=0), axis=1).sum()
    assert travel > 2.0
    assert ref[0, 0] > 0 > ref[-1, 0]          # the path crosses the cut x = 0
    texel = a2.texel_size().min()
    err = np.linalg.norm(ref - two, axis=1).max()
    assert err <= texel, (err, texel)
    paper, _ = _slide_path("plane_two_islands", seam_mode="paper")
    dev = np.linalg.norm(ref - paper, axis=1).max()
    record_property("paper_eq24_departure_m", float(dev))   # plain float: xdist sends it
    assert dev > 10 * texel, dev


@pytest.mark.slow
def test_cube_round_the_edges_without_jumps(device):
    """No gravity, no friction: a droplet sent along +x on the top face goes over four edges
    round the cube and comes back to its start with the same speed."""
    _, atlas = baked("cube", 256)
    sc = Scene(device=device, capacity=4, params=SurfaceParams(coalescence=False),
               environment=Environment(gravity=(0, 0, 0), drag_coefficient=0.0))
    b = sc.add_body(atlas, material=Material(pinning=0.0, beta=0.0, adhesion=1.0))
    start = np.array([-0.2, 0.5, 0.1])
    sc.add_droplets_at_points(b, [start], 1e-5, velocity=[[1.0, 0, 0]])
    dt = 1e-3
    pos, speed = [], []
    for _ in range(4000):
        sc.step(dt)
        d = sc.droplets()
        assert d["phase"][0] == SURFACE
        pos.append(d["position"][0].astype(float))
        speed.append(np.linalg.norm(d["velocity"][0]))
    pos = np.array(pos)
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    # float32 positions at 0.5 m: each step length good to ~1e-7 m
    assert steps.max() <= 1.0 * dt * 1.0005 and steps.min() > 0.7 * dt  # corners cut a little
    np.testing.assert_allclose(speed, 1.0, atol=1e-4)
    # visited all four faces round the x axis and came back
    assert pos[:, 1].min() < -0.49 and abs(pos[:, 2]).max() < 0.1 + 1e-4
    texel = atlas.texel_size().max()
    assert np.linalg.norm(pos[-1] - start) < 3 * texel + 4 * (1 - 0.7) * dt


def test_cube_edge_with_gravity_keeps_speed(device):
    _, atlas = baked("cube", 256)
    sc = Scene(device=device, capacity=4, params=SurfaceParams(coalescence=False), environment=NO_DRAG)
    b = sc.add_body(atlas, material=Material(pinning=0.0, beta=0.0, adhesion=1.0))
    sc.add_droplets_at_points(b, [[0.45, 0.5, 0.0]], 1e-5, velocity=[[0.5, 0, 0]])
    v_prev, x_prev = None, None
    for _ in range(300):
        sc.step(1e-3)
        d = sc.droplets()
        v, x = d["velocity"][0].astype(float), d["position"][0].astype(float)
        if v_prev is not None:
            # speed changes by at most g dt per step, position by at most |v| dt
            assert abs(np.linalg.norm(v) - np.linalg.norm(v_prev)) <= G * 1e-3 * 1.01
            assert np.linalg.norm(x - x_prev) <= np.linalg.norm(v) * 1e-3 * 1.01 + 1e-7
        v_prev, x_prev = v, x
    assert x[0] > 0.5 - 1e-6 and x[1] < 0.4    # went over the edge and down the side
    assert v[1] < -0.5 and abs(v[0]) < 1e-3


def test_open_cylinder_border_detaches(device):
    _, atlas = baked("cylinder", 256)
    sc = Scene(device=device, capacity=64, params=SurfaceParams(coalescence=False), environment=NO_DRAG)
    b = sc.add_body(atlas, material=Material(pinning=0.0, beta=0.0, adhesion=1.0))
    uv = np.stack([np.linspace(0.05, 0.95, 12), np.linspace(0.3, 0.8, 12)], 1)
    sc.add_droplets(b, uv, 1e-5)
    at_detach = {}
    for _ in range(800):
        sc.step(1e-3)
        d = sc.droplets()
        for k in np.flatnonzero(d["phase"] == AIR):
            at_detach.setdefault(int(d["id"][k]), (d["position"][k].astype(float),
                                                   d["velocity"][k].astype(float)))
    assert len(at_detach) == 12 and sc.counts()["detached_total"] == 12
    ids = sorted(at_detach)
    x = np.array([at_detach[i][0] for i in ids])
    v = np.array([at_detach[i][1] for i in ids])
    np.testing.assert_allclose(x[:, 1], 0.0, atol=1e-3)              # at the rim y = 0
    assert (np.linalg.norm(x[:, [0, 2]], axis=1) > 0.5).all()        # lifted outwards
    # falling at the speed of a frictionless slide from its start height, sqrt(2 g h) (1 %)
    np.testing.assert_allclose(-v[:, 1], np.sqrt(2 * G * uv[:, 1]), rtol=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("dt, steps", [(1e-3, 2500), (1 / 60, 600)])
def test_mass_budget_constant_with_trails_merging_and_evaporation(device, dt, steps):
    """surface + trails + air + evaporated is constant to 1e-6 relative over 2.5 s of 1 ms
    steps and over 10 s of frame steps (float64 masses: the drift measured is ~1e-16)."""
    _, atlas = baked("bunny", 256)
    params = SurfaceParams(trail_subdivision=2, trail_speed=0.02, trail_mass_fraction=0.02,
                           trail_spacing=2.0, evaporation=2e-6, merge_distance=0.8)
    sc = Scene(device=device, capacity=3000, params=params, seed=3)
    b = sc.add_body(atlas, material=Material(mu_kinetic=0.05, pinning=0.2))
    sc.scatter(b, 60, lambda rng, n: rng.uniform(2e-6, 3e-5, n))
    m0 = sc.mass_budget()["total"]
    sc.run(steps, dt)
    mb, c = sc.mass_budget(), sc.counts()
    assert abs(mb["total"] - m0) <= 1e-6 * m0, (mb, m0)
    # every mechanism was exercised
    assert c["merged_total"] > 10 and mb["trails"] > 0 and mb["evaporated"] > 0
    assert c["trails"] > 10 and c["detached_total"] > 0


def test_merging_conserves_momentum(device):
    _, atlas = baked("plane", 256, size=1.0, n=8)
    sc = Scene(capacity=16, params=SurfaceParams(merge_distance=1.0, attraction=0.0),
               environment=Environment(gravity=(0, 0, 0), drag_coefficient=0.0), device=device)
    b = sc.add_body(atlas, material=Material(pinning=0.0, beta=0.0))
    m1, m2 = 1e-5, 3e-5
    sc.add_droplets(b, [[0.499, 0.5], [0.501, 0.5]], [m1, m2],
                    velocity=[[0.2, 0, 0.05], [-0.1, 0, 0.0]])
    p0 = m1 * np.array([0.2, 0, 0.05]) + m2 * np.array([-0.1, 0, 0.0])
    sc.step(1e-4)
    d = sc.droplets()
    assert len(d["mass"]) == 1 and sc.counts()["merged_total"] == 1
    assert abs(d["mass"][0] - (m1 + m2)) <= 1e-12 * (m1 + m2)
    p1 = d["mass"][0] * d["velocity"][0].astype(float)
    np.testing.assert_allclose(p1, p0, rtol=1e-6, atol=1e-6 * np.linalg.norm(p0))


@pytest.mark.parametrize("dt", [1e-3, 1 / 60])
@pytest.mark.parametrize("mass", [1e-9, 1e-7])
def test_attraction_draws_droplets_together_not_past(device, dt, mass):
    """Two resting droplets closer than the sum of their contact radii but beyond the merge
    distance: the attraction (beyond what holds a droplet, capped to close at most the gap in
    one search interval) brings them together and they merge near their midpoint within 30
    steps of 1 ms or of a frame. Uncapped,
    gamma 2 min(a1, a2) on a 1e-9 kg droplet is ~1e4 m/s^2, which flings it millimetres past."""
    from dropsim.physics.shape import droplet_contact_radius

    _, atlas = baked("plane", 256, size=0.2, n=8)
    sc = Scene(capacity=16, params=SurfaceParams(), device=device,
               environment=Environment(gravity=(0, 0, 0), drag_coefficient=0.0))
    b = sc.add_body(atlas, material=Material(pinning=0.0))
    a = float(droplet_contact_radius(mass, 1000.0, np.radians(Material().contact_angle),
                                     "cap", 0.0))
    gap = 1.6 * a                             # reach 2a, merge distance 0.5 * 2a = a
    du = gap / 0.2                            # plane of 0.2 m in uv [0, 1]
    sc.add_droplets(b, [[0.5 - du / 2, 0.5], [0.5 + du / 2, 0.5]], [mass, mass])
    x0 = sc.droplets()["position"].astype(float).mean(axis=0)
    for _ in range(30):
        sc.step(dt)
    d = sc.droplets()
    assert sc.counts()["merged_total"] == 1 and len(d["mass"]) == 1
    # the merged droplet sits within a contact radius of the midpoint and is nearly at rest
    assert np.linalg.norm(d["position"][0].astype(float) - x0) < a
    assert np.linalg.norm(d["velocity"][0].astype(float)) * dt < a


def test_droplets_on_either_side_of_a_seam_merge(device):
    _, atlas = baked("plane_two_islands", 256, size=1.0, n=8)
    sc = Scene(device=device, capacity=16, params=SurfaceParams(merge_distance=0.9),
               environment=Environment(gravity=(0, 0, 0), drag_coefficient=0.0))
    b = sc.add_body(atlas)
    sc.add_droplets_at_points(b, [[-0.0015, 0, 0.1], [0.0015, 0, 0.1]], [1e-5, 1e-5])
    d = sc.droplets()
    assert len(set(atlas.face_island[d["face"]])) == 2      # two islands
    sc.step(1e-4)
    d = sc.droplets()
    assert len(d["mass"]) == 1 and abs(d["mass"][0] - 2e-5) < 1e-15
    assert abs(d["position"][0][0]) < 1e-4


def test_same_seed_same_result_bit_for_bit(device):
    def run():
        _, atlas = baked("bunny", 256)
        sc = Scene(device=device, capacity=5000, params=SurfaceParams(trail_subdivision=1), seed=11)
        b = sc.add_body(atlas, material=Material(mu_kinetic=0.05, pinning=0.3))
        sc.scatter(b, 200, lambda rng, n: rng.uniform(1e-6, 2e-5, n))
        sc.run(300, 1e-3)
        return sc.pool.numpy(live_only=False)
    a, b = run(), run()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_scene_from_a_cached_bake_file(device, tmp_path):
    _, atlas = baked("cube", 64)
    atlas.save(tmp_path / "atlas.npz")
    sc = Scene(device=device, capacity=8)
    b = sc.add_body(tmp_path / "atlas.npz")
    assert b.atlas.key == atlas.key and len(b.atlas.faces) == len(atlas.faces)
    b2 = sc.add_body("builtin:plane", resolution=64)
    assert b2.index == 1 and b2.face_offset == len(atlas.faces)


def test_moving_body_carries_droplets(device):
    """A pinned droplet on a translating, rotating body follows its transform."""
    _, atlas = baked("plane", 256, size=1.0, n=8)

    def tf(t):
        T = rot_z(0.0)
        a = 0.3 * t
        T[:3, :3] = [[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]
        T[:3, 3] = [0.5 * t, 0.2, 0.0]
        return T

    sc = Scene(device=device, capacity=4, params=SurfaceParams(coalescence=False))
    b = sc.add_body(atlas, transform=tf, material=Material(mu_static=0.5))
    sc.add_droplets(b, [[0.7, 0.6]], 1e-6)
    local = sc.droplets()["position"][0].astype(float)
    sc.run(200, 1e-3)
    d = sc.droplets()
    T = tf(sc.time)
    np.testing.assert_allclose(d["world"][0], T[:3, :3] @ local + T[:3, 3], atol=1e-6)


def test_rotating_gravity_into_the_body_frame(device):
    """A plane tilted by its transform slides the same as gravity tilted the other way."""
    sc1, b1 = plane_scene(angle=20.0)
    g = 9.81
    a = math.radians(20.0)
    sc2 = Scene(device=device, capacity=4, params=SurfaceParams(coalescence=False),
                environment=Environment(gravity=(-g * math.sin(a), -g * math.cos(a), 0),
                                        drag_coefficient=0.0))
    _, atlas = baked("plane", 256, size=6.0, n=8)
    b2 = sc2.add_body(atlas, material=coulomb(0.0))
    for sc, b in ((sc1, b1), (sc2, b2)):
        sc.add_droplets(b, [[0.5, 0.5]], 1e-5)
        sc.run(300, 1e-3)
    np.testing.assert_allclose(sc1.droplets()["position"], sc2.droplets()["position"], atol=1e-6)


def test_trails_insert_evenly_spaced_droplets(device):
    """Each shedding lays 2^n - 1 = 3 trail droplets evenly along the last trail_spacing
    contact radii of path, behind the rear contact line, each taking 1 % of the mass."""
    from dropsim.physics.shape import contact_radius

    pin = Material(mu_kinetic=0.0, mu_static=0.0, beta=0.0, adhesion=0.0, pinning=1.0)
    sc, b = plane_scene(device, angle=30.0, material=pin,
                        params=SurfaceParams(coalescence=False, trail_subdivision=2,
                                             trail_speed=0.01, trail_mass_fraction=0.01,
                                             trail_spacing=2.0))
    m0 = 1e-4     # heavy enough to slide past pinning; its 1 % trails are pinned
    sc.add_droplets(b, [[0.5, 0.5]], m0)
    a0 = float(contact_radius(m0 / 1000))
    sc.run(300, 1e-3)
    d = sc.droplets()
    trail = (d["flags"] & TRAIL) != 0
    n = int(trail.sum())
    assert n >= 30 and n % 3 == 0
    assert abs(d["mass"].sum() - m0) < 1e-17            # mass kept exactly
    x = d["position"].astype(float)
    assert np.abs(x[:, 1:]).max() < 1e-6                  # all on the path (the line z = 0)
    parent = np.flatnonzero(~trail)[0]
    order = np.argsort(d["id"][trail])
    xt = x[trail][order, 0]
    assert (xt > x[parent, 0] + 0.9 * a0 * (0.97 ** (n / 3))).all()   # behind the parent
    groups = xt.reshape(-1, 3)
    gaps = np.diff(groups, axis=1)          # downhill is -x: later ones lie farther uphill
    np.testing.assert_allclose(gaps[:, 0], gaps[:, 1], rtol=2e-3)
    # spacing s / 2^n = 2a / 4 = a / 2, with a the parent's contact radius at the time
    assert (gaps <= 0.5 * a0 * 1.001).all() and (gaps >= 0.5 * a0 * 0.97 ** (n / 9) * 0.99).all()
    # trail droplets stay put (pinned by their size)
    sc.run(50, 1e-3)
    d2 = sc.droplets()
    where = {int(k): j for j, k in enumerate(d2["id"])}
    again = np.array([d2["position"][where[int(k)]] for k in d["id"][trail]], float)
    np.testing.assert_allclose(again, x[trail], atol=1e-6)


def test_cap_radius_scales_as_cube_root_of_mass():
    from dropsim.physics.shape import cap_height, contact_radius

    # hemisphere: a = h = (3 V / 2 pi)^(1/3)
    v = 1e-9
    assert abs(contact_radius(v) - (3 * v / (2 * math.pi)) ** (1 / 3)) < 1e-15
    assert abs(cap_height(v) - contact_radius(v)) < 1e-15
    a1, a2 = contact_radius(1e-6 / 1000), contact_radius(8e-6 / 1000)
    assert abs(a2 / a1 - 2.0) < 1e-9


def test_parameters_are_validated():
    with pytest.raises(ParameterError, match=r"Material.mu_kinetic=-1: must be in \[0, 10\]"):
        Material(mu_kinetic=-1)
    with pytest.raises(ParameterError, match="receding_angle"):
        Material(receding_angle=120, advancing_angle=100)
    with pytest.raises(ParameterError, match="seam_mode='x': must be one of 'carry', 'paper'"):
        SurfaceParams(seam_mode="x")
    with pytest.raises(ParameterError, match="trail_subdivision=1.5: must be a whole number"):
        SurfaceParams(trail_subdivision=1.5)
    with pytest.raises(ParameterError, match="gravity"):
        Environment(gravity=(0, float("nan"), 0))
    with pytest.raises(ParameterError, match="density=0"):
        Water(density=0)
    from dropsim.params import from_dict
    with pytest.raises(ParameterError, match="unknown key 'mu_kinetik'; did you mean 'mu_kinetic'"):
        from_dict(Material, {"mu_kinetik": 0.1})
    sc, b = plane_scene()
    with pytest.raises(ParameterError, match="dt=0"):
        sc.step(0)
    with pytest.raises(ParameterError, match="mass must be positive"):
        sc.add_droplets(b, [[0.5, 0.5]], -1.0)
    with pytest.raises(ValueError, match="not on the surface"):
        _, cube = baked("cube", 256)
        sc.add_body(cube)
        sc.add_droplets(1, [[0.01, 0.01]], 1e-6)
    with pytest.raises(ValueError, match="pool full"):
        sc.add_droplets(b, np.full((100, 2), 0.5), 1e-6)


def test_wind_drags_on_the_windward_side_only(device):
    """Wind with a tangential part moves droplets on a face that meets it, and none on the
    face that looks away from it (sheltered, the paper's back of the model)."""
    _, atlas = baked("cube", 256)
    env = Environment(gravity=(0, 0, 0), wind=(-8.0, 0.0, 4.0))
    sc = Scene(capacity=8, params=SurfaceParams(coalescence=False), environment=env,
               device=device)
    b = sc.add_body(atlas, material=Material(pinning=0.0, beta=0.0, adhesion=1.0))
    sc.add_droplets_at_points(b, [[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]], 1e-5)  # +x and -x faces
    x0 = sc.droplets()["position"].astype(float)
    sc.run(200, 1e-3)
    d = sc.droplets()
    dx = d["position"].astype(float) - x0
    assert dx[0, 2] > 1e-3 and abs(dx[0, 1]) < 1e-6     # windward: dragged along +z
    assert np.abs(dx[1]).max() < 1e-6                   # lee side: sheltered


def test_paper_radius_law_changes_who_sticks(device):
    """Under the cap law big drops slide down a wall and small ones stick; under the paper's
    linear radius law (eq. 26) pinning and weight both scale with m, so all stick or all slide."""
    ratios = np.array([0.3, 3.0])
    results = {}
    for law in ("cap", "paper"):
        mat = Material(mu_kinetic=0.0, mu_static=0.0, beta=0.0, adhesion=1.0)
        sc = Scene(device=device, capacity=8, params=SurfaceParams(coalescence=False, radius_law=law,
                                                    paper_radius_per_mass=250.0),
                   environment=NO_DRAG)
        _, atlas = baked("plane", 256, size=1.0, n=8)
        b = sc.add_body(atlas, transform=rot_x(90.0), material=mat)
        m_star = _furmidge_mass(mat, sc.water)
        sc.add_droplets(b, [[0.3, 0.5], [0.7, 0.5]], ratios * m_star)
        x0 = sc.droplets()["world"]
        sc.run(50, 1e-3)
        results[law] = np.linalg.norm(sc.droplets()["world"] - x0, axis=1) > 1e-6
    assert results["cap"].tolist() == [False, True]
    assert results["paper"].tolist() == [False, False]   # 2 gamma k dcos = 18.6 > g
