"""The texture-space SPH baseline (the paper's comparison [23]): the validations its issue
asks for, each against a known answer."""

import math

import numpy as np
import pytest

from dropsim.baselines.texture_sph import TextureSPH
from conftest import baked


def _plane():
    return baked("plane", 256, size=0.2, n=8)[1]


@pytest.mark.slow
@pytest.mark.parametrize("radius", [3e-3, 5e-3])
def test_mass_is_conserved_and_a_resting_drop_settles(radius):
    s = TextureSPH(_plane(), gravity=(0.0, -9.81, 0.0), spacing=1e-3)   # gravity along -N
    n0 = s.add_drop([0.5, 0.5], radius)
    m0 = s.total_mass()
    ke = []
    dt = s.stable_dt()                     # the CFL step (about 50 us here)
    for _ in range(2000):
        s.step(dt)
        ke.append(s.kinetic_energy())
    assert s.n == n0 and s.leaked == 0 and s.total_mass() == m0      # nothing left: exact
    assert max(ke) > 0 and ke[-1] < 0.05 * max(ke)                   # settles (decays > 20x)
    ext = np.ptp(s.world_points(), axis=0)
    assert ext[0] < 3 * 2 * radius and ext[2] < 3 * 2 * radius       # stays a drop


@pytest.mark.slow
@pytest.mark.parametrize("tilt", [20.0, 45.0])
def test_a_drop_slides_down_a_tilted_plane_at_g_sin_theta(tilt):
    th = math.radians(tilt)
    g = 9.81 * np.array([math.sin(th), -math.cos(th), 0.0])        # the plane's own frame
    s = TextureSPH(_plane(), gravity=g, spacing=1e-3)
    s.add_drop([0.5, 0.5], 4e-3)
    p0 = s.world_points().mean(0)
    dt = s.stable_dt()
    steps = int(0.08 / dt)
    for _ in range(steps):
        s.step(dt)
    t = steps * dt
    moved = s.world_points().mean(0) - p0
    np.testing.assert_allclose(moved[0], 0.5 * 9.81 * math.sin(th) * t * t, rtol=0.05)
    assert abs(moved[2]) < 1e-6


def test_particles_that_leave_their_island_are_removed_and_counted():
    """No seam handling (as in the paper's comparison): a drop sliding over the cut between
    the two islands of plane-two-islands loses the particles that cross it."""
    a = baked("plane-two-islands", 256, size=0.2, n=8)[1]
    s = TextureSPH(a, gravity=(9.81, 0.0, 0.0), spacing=1e-3)       # slides towards +x
    # a uv point on the x < 0 half, 1 cm from the cut (the half rotated in the atlas)
    xs = a.vertices[a.faces][:, :, 0]
    f = np.flatnonzero((xs.max(1) <= 1e-9) & (xs.min(1) >= -0.026))[0]   # next to the cut
    uv = a.uvs[a.face_uvs[f]].mean(0)
    n0 = s.add_drop(uv, 3e-3)
    for _ in range(3000):
        s.step(5e-5)
    assert s.leaked > 0 and s.n + s.leaked == n0
    assert s.total_mass() == pytest.approx((n0 - s.leaked) * s.mass_per_particle)


def test_a_drop_off_the_surface_is_refused():
    s = TextureSPH(baked("plane-two-islands", 256, size=0.2, n=8)[1])
    with pytest.raises(ValueError, match="not on the surface"):
        s.add_drop([0.5, 0.5], 2e-3)
