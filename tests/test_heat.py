"""Heated zones: a texture over a body's atlas adds evaporation where it is bright (a heated
windshield's grid), by the evaporation law dm/dt = -k a; drops elsewhere are untouched."""

import numpy as np
import pytest

from dropsim.params import Material, ParameterError, SurfaceParams, Water
from dropsim.physics.shape import droplet_contact_radius
from dropsim.scene import Scene
from conftest import baked

K = 1e-4                      # kg/(m s) where the image is white
M0 = 2e-5


def expected_loss(m0, k, t, steps, theta=np.radians(90.0)):
    """The mass lost in ``steps`` explicit steps of dm = -k a(m) dt (the kernel's update)."""
    m, dt = m0, t / steps
    for _ in range(steps):
        m -= k * float(droplet_contact_radius(m, Water().density, theta, "cap", 250.0)) * dt
    return m0 - m


def test_a_heated_zone_evaporates_the_drops_on_it_at_the_law_s_rate_and_no_others():
    """A level plate, its left half (u < 1/2) heated: over 1 s a resting drop there loses what
    dm/dt = -k a(m) gives (1e-4 of it, float32 in the kernel), one on the cold half nothing;
    the mass budget counts it evaporated; drops on the heat do not fall asleep (they would
    stop evaporating)."""
    _, atlas = baked("plane", 64, size=0.2, n=4)
    sc = Scene(capacity=8, params=SurfaceParams(coalescence=False, sleep=True), device="cpu")
    b = sc.add_body(atlas, material=Material(pinning=1.0))
    img = np.zeros((32, 32), np.float32)
    img[:, :16] = 1.0                                    # columns by u: the left half
    sc.set_heat(b, img, K)
    sc.add_droplets(b, [[0.25, 0.5], [0.75, 0.5]], M0)
    steps = 200
    sc.run(steps, 1.0 / steps)
    d = sc.droplets()
    k = np.argsort(d["id"])
    m = d["mass"][k]
    want = expected_loss(M0, K, 1.0, steps)
    assert want > 1e-8
    assert M0 - m[0] == pytest.approx(want, rel=1e-4)
    assert m[1] == M0
    mb = sc.mass_budget()
    assert mb["evaporated"] == pytest.approx(want, rel=1e-4)
    assert abs(mb["total"] - mb["added"]) <= 1e-12 * mb["added"]
    sc.set_heat(b, None, 0.0)                            # off again: nothing more goes
    sc.run(20, 1.0 / steps)
    assert sc.droplets()["mass"][np.argsort(sc.droplets()["id"])][0] == m[0]


def test_a_heat_image_in_a_scene_file_and_what_it_refuses(tmp_path):
    """A PNG's top row is v = 1 (as the maps): a drop under its white top half evaporates, one
    under its black bottom half does not; a non-square image, a missing file and a bad rate
    are refused with the reason."""
    import tomllib

    from dropsim.base.files import write_png
    from dropsim.io.scenefile import SceneError, build_scene, heat_image, parse_scene

    img = np.zeros((16, 16), np.float32)
    img[:8] = 1.0                                        # the picture's top half, white
    write_png(tmp_path / "heat.png", img, flip=False)
    a = heat_image(tmp_path / "heat.png")
    assert a[12, 3] == 1.0 and a[3, 3] == 0.0            # rows by v: v = 0.8 hot, 0.2 cold
    base = ('name = "h"\n[simulation]\nfps = 30\nsubsteps = 10\nframes = 3\n'
            '[simulation.surface]\ncoalescence = false\n[[bodies]]\nname = "glass"\n'
            'mesh = "builtin:plane"\nscale = 0.2\nresolution = 32\n')

    def parse(text):
        return parse_scene(tomllib.loads(text), tmp_path)

    sc = build_scene(parse(base + 'heat = "heat.png"\nheat_rate = 1e-4\n'))
    b = sc.bodies[0]
    sc.add_droplets(b, [[0.5, 0.8], [0.5, 0.2]], M0)
    sc.run(30, 1 / 300)
    d = sc.droplets()
    m = d["mass"][np.argsort(d["id"])]
    assert m[0] < M0 and m[1] == M0
    write_png(tmp_path / "wide.png", np.zeros((8, 16), np.float32), flip=False)
    with pytest.raises(SceneError, match="16 x 8 pixels; a heat image must be square"):
        build_scene(parse(base + 'heat = "wide.png"\n'))
    with pytest.raises(SceneError, match="no such file"):
        parse(base + 'heat = "nope.png"\n')
    with pytest.raises(SceneError, match="heat_rate=-1"):
        parse(base + 'heat = "heat.png"\nheat_rate = -1\n')
    sc = Scene(capacity=4, device="cpu")
    b = sc.add_body(baked("plane", 32, size=0.2, n=4)[1])
    with pytest.raises(ParameterError, match="square"):
        sc.set_heat(b, np.zeros((4, 5)), 1e-5)
    with pytest.raises(ParameterError, match=r"in \[0, 1\]"):
        sc.set_heat(b, np.full((4, 4), 2.0), 1e-5)
    with pytest.raises(ParameterError, match="heat rate"):
        sc.set_heat(b, np.zeros((4, 4)), float("nan"))


def _engines():
    from dropsim.webgpu.engine import EngineError

    try:
        Scene(capacity=4, device="wgpu")
    except (EngineError, ImportError):
        return ["cpu"]
    return ["cpu", "wgpu"]


@pytest.mark.parametrize("dev", _engines())
def test_a_heated_zone_works_the_same_on_both_engines(dev):
    """Two bodies, one heated by a gradient image (its texels' rates differ), the other not:
    12 drops at rest and sliding over both for 0.5 s lose what they lose on the Warp engine
    (on the WebGPU engine, float32 masses: within 2e-5 of each drop's loss), none on the cold
    body, and the mass budget counts it evaporated. (The wgpu run is compared with the cpu one
    made in the same test.)"""
    _, atlas = baked("plane", 64, size=0.2, n=4)

    def run(device):
        sc = Scene(capacity=32, device=device,
                   params=SurfaceParams(coalescence=False, trail_subdivision=0))
        hot = sc.add_body(atlas, material=Material(pinning=0.2))
        cold = sc.add_body(atlas, material=Material(pinning=0.2),
                           transform=np.array([[1, 0, 0, 0.5], [0, 1, 0, 0], [0, 0, 1, 0],
                                               [0, 0, 0, 1]], float))
        img = np.tile(np.linspace(0.0, 1.0, 32, dtype=np.float32), (32, 1))   # hotter by u
        sc.set_heat(hot, img, K)
        uv = np.array([[0.1, 0.5], [0.3, 0.3], [0.5, 0.7], [0.7, 0.5], [0.9, 0.2],
                       [0.6, 0.9]])
        sc.add_droplets(hot, uv, M0, velocity=[0.05, 0.0, 0.0])
        sc.add_droplets(cold, uv, M0)
        sc.run(100, 1 / 200)
        d = sc.droplets()
        k = np.argsort(d["id"])
        return d["mass"][k], d["body"][k], sc.mass_budget()

    m, body, mb = run(dev)
    lost = M0 - m
    assert (lost[body == 1] == 0).all() and (lost[body == 0] > 0).all()
    assert len(np.unique(np.round(lost[body == 0], 12))) > 3        # the gradient shows
    assert mb["evaporated"] == pytest.approx(lost.sum(), rel=1e-5)
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * mb["added"]
    if dev == "wgpu":
        m0, _, _ = run("cpu")
        np.testing.assert_allclose(lost, M0 - m0, rtol=2e-5, atol=1e-12)
