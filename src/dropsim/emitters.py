"""Emitters, all seeded by the scene: rain, surface sources (tears, sweat), condensation.

Rain uses the Marshall-Palmer (1948) spectrum N(D) = N0 exp(-Lambda D) with
Lambda = 4.1 I^-0.21 mm^-1 for a rain rate I in mm/h. Drops cross a horizontal plane at the rate
N(D) v_t(D) dD per m^2 and second (v_t: the terminal velocity of our drag law), so drops are
spawned with diameters drawn from that flux spectrum, at their terminal velocity plus the wind.
With the literal N0 = 8000 m^-3 mm^-1 the spectrum carries 9-18 % more water than I (with Gunn &
Kinzer's velocities); by default (``normalise=True``) N0 is scaled so that the water flux is
exactly the intensity asked for, with Marshall-Palmer's shape kept. ``normalise=False`` keeps the
literal N0.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .params import ParameterError, check, param, short, vector
from .geometry.mesh import triangle_areas
from .physics.air import terminal_velocity

__all__ = ["AimWarning", "Rain", "SurfaceSource", "Condensation", "Drops", "Sweat",
           "marshall_palmer_lambda",
           "EMITTERS"]


class AimWarning(UserWarning):
    """Rain that the wind carries past the bodies."""


def marshall_palmer_lambda(intensity_mm_h: float) -> float:
    """Slope Lambda of the Marshall-Palmer spectrum, 1/mm."""
    return 4.1 * intensity_mm_h ** -0.21


@dataclass
class Rain:
    """Rain falling from a horizontal rectangle or disc at ``height`` (m, world y).

    intensity: mm/h. shape: 'rect' (``size`` = (x, z) extent, m) or 'disc' (``radius``, m), around
    ``center`` (x, z). Diameters between ``d_min`` and ``d_max`` (m).
    """

    intensity: float = param(10.0, "mm/h", 0.0, 1000.0, "rain rate", lo_open=True)
    height: float = param(2.0, "m", -1e6, 1e6, "world height the drops start from")
    center: tuple = vector((0.0, 0.0), 2, "(x, z) centre of the rectangle or disc", unit="m",
                           most=1e6)
    shape: str = param("rect", choices=("rect", "disc"), doc="'rect' (size) or 'disc' (radius)")
    size: tuple = vector((1.0, 1.0), 2, "(x, z) extents of the rectangle", unit="m",
                         most=1e6, positive=True)
    radius: float = param(0.5, "m", 0.0, 1e6, "radius of the disc", lo_open=True)
    d_min: float = param(0.1e-3, "m", 0.0, 0.02, "smallest drop diameter", lo_open=True)
    d_max: float = param(6.0e-3, "m", 0.0, 0.02, "largest drop diameter", lo_open=True)
    normalise: bool = param(True, choices=(True, False), doc="scale N0 so that the water flux "
                            "is exactly the intensity")
    start: float = param(0.0, "s", 0.0, None, "rain starts")
    stop: float = param(math.inf, "s", 0.0, None, "rain stops", inf_ok=True)
    aim: str = param("center", choices=("center", "upwind"), doc="'center': the drops start "
                     "above center; 'upwind': each drop starts upwind by its own drift in the "
                     "mean wind over its fall to the bodies' middle height (small drops fall "
                     "slowly and drift further), so that the rain lands around center")
    emitted: int = field(default=0, init=False)
    emitted_mass: float = field(default=0.0, init=False)

    def __post_init__(self):
        check(self)
        self._fall = None
        if not self.d_max > self.d_min:
            raise ParameterError(f"Rain.d_max={short(self.d_max)}: must be larger than d_min")

    @property
    def area(self) -> float:
        return self.size[0] * self.size[1] if self.shape == "rect" else math.pi * self.radius ** 2

    def bind(self, scene):
        env = scene.environment
        g = float(np.linalg.norm(env.gravity))
        D = np.linspace(self.d_min, self.d_max, 4001)
        self._vt_grid = D
        vt = terminal_velocity(D, env.drag_law, scene.water.density, scene.water.air_density,
                               g if g > 0 else 9.81, scene.water.air_viscosity)
        self._vt = vt
        lam = marshall_palmer_lambda(self.intensity) * 1e3          # 1/m
        n0 = 8000.0 * 1e3                                           # m^-3 m^-1
        flux = n0 * np.exp(-lam * D) * vt                           # drops / (m^2 s m)
        vol = np.trapezoid(flux * np.pi * D ** 3 / 6, D)             # m^3 / (m^2 s)
        want = self.intensity / 1000.0 / 3600.0
        if self.normalise:
            flux = flux * (want / vol)
        self._water_weight = flux * D ** 3 / max(float(np.trapezoid(flux * D ** 3, D)), 1e-300)
        self.number_flux = float(np.trapezoid(flux, D))             # drops / (m^2 s)
        self.water_flux = float(np.trapezoid(flux * np.pi * D ** 3 / 6, D))
        cdf = np.concatenate([[0.0], np.cumsum(0.5 * (flux[1:] + flux[:-1]) * np.diff(D))])
        self._cdf = cdf / cdf[-1]
        self._rng = np.random.default_rng(scene.rng.integers(1 << 62))

    def get_state(self):
        return {"rng": self._rng.bit_generator.state, "emitted": self.emitted,
                "emitted_mass": self.emitted_mass}

    def set_state(self, st):
        self._rng.bit_generator.state = st["rng"]
        self.emitted, self.emitted_mass = st["emitted"], st["emitted_mass"]

    def per_step(self, dt: float) -> float:
        """Expected droplets made in one step of ``dt`` (after :meth:`bind`)."""
        return self.number_flux * self.area * dt

    def sample_diameters(self, n, rng=None):
        return np.interp((rng or self._rng).random(n), self._cdf, self._vt_grid)

    def drift(self, scene) -> tuple[np.ndarray, float]:
        """(x, z) drift of the water (m) under the mean wind over its fall from ``height`` to
        the bodies' middle height, and that fall's water-weighted mean time (s)."""
        if not scene.bodies:
            return np.zeros(2), 0.0
        t = self._fall_height(scene) * float(np.trapezoid(self._water_weight / self._vt, self._vt_grid))
        w = np.asarray(scene.environment.wind, dtype=float)
        return w[[0, 2]] * t, t

    def _fall_height(self, scene) -> float:
        """Metres from ``height`` down to the bodies' middle height (0 if below it)."""
        lo, hi = scene.bodies_height_range()
        return max(self.height - 0.5 * (lo + hi), 0.0)

    def start_offsets(self, scene, D) -> np.ndarray:
        """(n, 2) (x, z) offsets of the start points of drops of diameters D from where they
        are meant to land: 0 with ``aim = "center"``; with ``"upwind"``, minus each drop's
        drift, mean wind x (height - the bodies' middle height) / its terminal velocity."""
        D = np.asarray(D, dtype=float)
        if self.aim != "upwind" or not scene.bodies:
            return np.zeros((len(D), 2))
        if self._fall is None:
            self._fall = self._fall_height(scene)
        w = np.asarray(scene.environment.wind, dtype=float)[[0, 2]]
        vt = np.interp(D, self._vt_grid, self._vt)
        return -w[None, :] * (self._fall / vt)[:, None]

    def hit_fraction(self, scene, wind=True, n: int = 2048) -> float:
        """Fraction of drops (a fixed sample, not the emitter's own) whose straight fall at the
        wind's drift meets a body (ray casts against each body's BVH at t = 0)."""
        from .geometry.bvh import ray_hits

        if not scene.bodies:
            return 0.0
        rng = np.random.default_rng(12345)
        D = self.sample_diameters(n, rng)
        xz = self._area_points(rng, n) + np.asarray(self.center, dtype=float)
        if wind:
            xz = xz + self.start_offsets(scene, D)
        vt = np.interp(D, self._vt_grid, self._vt)
        vel = np.zeros((n, 3))
        if wind:
            vel[:] = scene.environment.wind
        vel[:, 1] -= vt
        speed = np.linalg.norm(vel, axis=1)
        o = np.stack([xz[:, 0], np.full(n, self.height), xz[:, 1]], 1)
        d = vel / speed[:, None]
        reach = (self.height - scene.kill_height()) / vt * speed
        hit = np.zeros(n, bool)
        for b in scene.bodies:
            m = b.matrix(0.0)
            R, t = m[:3, :3], m[:3, 3]
            hit |= ray_hits(b.wp_mesh, (o - t) @ R, d @ R, reach, scene.device) >= 0
        return float(hit.mean())

    def _area_points(self, rng, n):
        if self.shape == "rect":
            return (rng.random((n, 2)) - 0.5) * np.asarray(self.size)
        r = self.radius * np.sqrt(rng.random(n))
        a = rng.random(n) * 2 * np.pi
        return np.stack([r * np.cos(a), r * np.sin(a)], 1)

    def check_aim(self, scene, where: str = "rain"):
        """Warn when the wind carries most of the drops that would land on a body off it."""
        w = np.asarray(scene.environment.wind, dtype=float)
        if not scene.bodies:
            return
        windy = self.hit_fraction(scene, wind=True)
        calm = self.hit_fraction(scene, wind=False) if np.hypot(w[0], w[2]) > 0 else windy
        if windy == 0 and calm == 0:
            warnings.warn(f"{where}: no drop falls onto a body (a sample of 2048 straight "
                          f"falls from the start area at height {self.height:g} m); move "
                          "center over the bodies, enlarge size, or tilt the bodies towards "
                          "the rain", AimWarning, stacklevel=3)
        elif calm > 0 and windy < 0.5 * calm:
            dxz, t = self.drift(scene)
            fix = ('set aim = "upwind"' if self.aim == "center" else
                   "enlarge size or move center")
            warnings.warn(f"{where}: with the wind {tuple(float(x) for x in w)} m/s about "
                          f"{100 * windy:.0f} % of the drops land on a body ({100 * calm:.0f} % "
                          f"without wind): they drift about {np.hypot(*dxz):.2g} m downwind in "
                          f"their {t:.2g} s fall; {fix}", AimWarning, stacklevel=3)

    def emit(self, scene, t, dt):
        if not (self.start <= t < self.stop):
            return
        n = int(self._rng.poisson(self.number_flux * self.area * dt))
        if n == 0:
            return
        D = self.sample_diameters(n)
        xz = self._area_points(self._rng, n) + np.asarray(self.center) + \
            self.start_offsets(scene, D)
        # spawned somewhere in the layer the drops cross in one step, so the flux is steady
        vt = np.interp(D, self._vt_grid, self._vt)
        y = self.height - self._rng.random(n) * vt * dt
        pos = np.stack([xz[:, 0], y, xz[:, 1]], 1)
        wind = scene.environment.wind_at(t)
        vel = np.tile(wind, (n, 1))
        vel[:, 1] -= vt
        m = scene.water.density * np.pi * D ** 3 / 6
        self.emitted += n
        self.emitted_mass += float(m.sum())
        return [scene.air_spawn(pos, vel, m)]


@dataclass
class SurfaceSource:
    """A source on a body (a tear duct, a pore): ``mass_rate`` kg/s released as droplets of
    ``droplet_mass`` kg at a uv point, or at the surface point nearest an object-space point."""

    body: object = field(default=0, metadata={"body": True, "doc": "body name or index"})
    uv: tuple | None = vector(None, 2, "uv point of the source (give uv or point)")
    point: tuple | None = vector(None, 3, unit="m", doc="object-space point; the source sits at "
                                 "the nearest surface point")
    mass_rate: float = param(1e-6, "kg/s", 0.0, 1.0, "water released per second", lo_open=True)
    droplet_mass: float = param(1e-6, "kg", 0.0, 1.0, "mass of each droplet", lo_open=True)
    start: float = param(0.0, "s", 0.0, None, "the source opens")
    stop: float = param(math.inf, "s", 0.0, None, "the source closes", inf_ok=True)
    emitted: int = field(default=0, init=False)
    emitted_mass: float = field(default=0.0, init=False)

    def __post_init__(self):
        check(self)
        if (self.uv is None) == (self.point is None):
            raise ParameterError("SurfaceSource: give exactly one of uv or point")

    def bind(self, scene):
        b = scene.body(self.body)
        if self.uv is not None:
            self._face = scene.locate_uv(b, [self.uv])
            self._uv = np.asarray([self.uv], float)
        else:
            from .geometry.bvh import closest_points

            f, bary = closest_points(b.wp_mesh, np.asarray([self.point], float), scene.device)
            a = b.atlas
            self._face = f
            self._uv = np.einsum("nk,nkd->nd", bary, a.uvs[a.face_uvs[f]])
        self._b = b
        self._acc = 0.0

    def per_step(self, dt: float) -> float:
        """Droplets made in one step of ``dt``."""
        return self.mass_rate * dt / self.droplet_mass

    def get_state(self):
        return {"acc": self._acc, "emitted": self.emitted, "emitted_mass": self.emitted_mass}

    def set_state(self, st):
        self._acc, self.emitted, self.emitted_mass = st["acc"], st["emitted"], st["emitted_mass"]

    def emit(self, scene, t, dt):
        if not (self.start <= t < self.stop):
            return
        self._acc += self.mass_rate * dt
        n = int(self._acc // self.droplet_mass)
        if n:
            self._acc -= n * self.droplet_mass
            self.emitted += n
            self.emitted_mass += n * self.droplet_mass
            return [scene.surface_spawn(self._b, np.repeat(self._face, n),
                                        np.repeat(self._uv, n, 0), self.droplet_mass)]


@dataclass
class Sweat:
    """Sweat: ``pores`` sources scattered (area-weighted, seeded) over the surface within
    ``radius`` m of an object-space ``point``, releasing ``mass_rate`` kg/s between them as
    droplets of ``droplet_mass`` kg. The droplets of a pore merge (with coalescence on) into a
    bead that grows until its weight beats pinning and it runs (the paper's figure 19)."""

    body: object = field(default=0, metadata={"body": True, "doc": "body name or index"})
    point: tuple = vector((0.0, 0.0, 0.0), 3, unit="m", doc="object-space centre of the "
                          "sweating patch (the pores lie on the surface within radius of it)")
    radius: float = param(0.02, "m", 0.0, 1e3, "radius of the patch", lo_open=True)
    pores: int = param(40, "pores", 1, 10 ** 6, "sources in the patch")
    mass_rate: float = param(2e-6, "kg/s", 0.0, 1.0, "water released per second by all the "
                             "pores together", lo_open=True)
    droplet_mass: float = param(1e-7, "kg", 0.0, 1.0, "mass of each droplet", lo_open=True)
    start: float = param(0.0, "s", 0.0, None, "sweating starts")
    stop: float = param(math.inf, "s", 0.0, None, "sweating stops", inf_ok=True)
    emitted: int = field(default=0, init=False)
    emitted_mass: float = field(default=0.0, init=False)

    def __post_init__(self):
        check(self)

    def bind(self, scene):
        b = scene.body(self.body)
        a = b.atlas
        tri = a.vertices[a.faces]
        c = np.asarray(self.point, float)
        near = np.linalg.norm(tri - c, axis=2).min(axis=1) <= self.radius
        if not near.any():
            d = float(np.linalg.norm(tri - c, axis=2).min())
            raise ParameterError(f"Sweat: no surface of body {b.name!r} within radius="
                                 f"{self.radius:g} m of point={list(self.point)} (the nearest "
                                 f"is {d:.4g} m away); move the point onto the body (object "
                                 "space, m) or widen the radius")
        # area-weighted points of the faces near the centre, kept where within the radius
        # (drawn from a generator of the scene's seed, so a pore layout is repeatable)
        rng = np.random.default_rng([scene.seed, 0x5EA7])
        idx = np.flatnonzero(near)
        area = triangle_areas(tri[idx])
        faces, uvs = [], []
        for _ in range(64):
            n = 4 * self.pores
            f = idx[rng.choice(len(idx), size=n, p=area / area.sum())]
            r1, r2 = rng.random(n), rng.random(n)
            s = np.sqrt(r1)
            bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)
            x = np.einsum("nk,nkd->nd", bary, tri[f])
            ok = np.linalg.norm(x - c, axis=1) <= self.radius
            faces.append(f[ok])
            uvs.append(np.einsum("nk,nkd->nd", bary[ok], a.uvs[a.face_uvs[f[ok]]]))
            if sum(len(q) for q in faces) >= self.pores:
                break
        self._face = np.concatenate(faces)[:self.pores]
        self._uv = np.concatenate(uvs)[:self.pores]
        if len(self._face) < self.pores:
            raise ParameterError(f"Sweat: could not place {self.pores} pores within radius="
                                 f"{self.radius:g} m of point={list(self.point)} on body "
                                 f"{b.name!r}; widen the radius")
        self._b = b
        self._acc = 0.0
        self._next = 0

    def per_step(self, dt: float) -> float:
        return self.mass_rate * dt / self.droplet_mass

    def get_state(self):
        return {"acc": self._acc, "next": self._next, "emitted": self.emitted,
                "emitted_mass": self.emitted_mass}

    def set_state(self, st):
        self._acc, self._next = st["acc"], st["next"]
        self.emitted, self.emitted_mass = st["emitted"], st["emitted_mass"]

    def emit(self, scene, t, dt):
        if not (self.start <= t < self.stop):
            return
        self._acc += self.mass_rate * dt
        n = int(self._acc // self.droplet_mass)
        if not n:
            return
        self._acc -= n * self.droplet_mass
        k = (self._next + np.arange(n)) % self.pores       # the pores in turn
        self._next = int((self._next + n) % self.pores)
        self.emitted += n
        self.emitted_mass += n * self.droplet_mass
        return [scene.surface_spawn(self._b, self._face[k], self._uv[k], self.droplet_mass)]


class _Once:
    """State of an emitter that fires once (condensation, explicit drops)."""

    def bind(self, scene):
        self._done = False

    def get_state(self):
        return {"done": self._done, "emitted": self.emitted, "emitted_mass": self.emitted_mass}

    def set_state(self, st):
        self._done, self.emitted, self.emitted_mass = st["done"], st["emitted"], st["emitted_mass"]


@dataclass
class Condensation(_Once):
    """An initial scatter of ``count`` droplets over a body (area-weighted), diameters of the
    equivalent spheres log-normal with median ``median_diameter`` (m) and geometric standard
    deviation ``sigma``; made once, at the first step."""

    body: object = field(default=0, metadata={"body": True, "doc": "body name or index"})
    count: int = param(1000, "droplets", 0, 10 ** 8, "droplets made")
    median_diameter: float = param(0.5e-3, "m", 0.0, 0.02, "median diameter of the equivalent "
                                   "spheres", lo_open=True)
    sigma: float = param(1.5, "", 1.0, 10.0, "geometric standard deviation of the diameters")
    emitted: int = field(default=0, init=False)
    emitted_mass: float = field(default=0.0, init=False)

    def __post_init__(self):
        check(self)

    def per_step(self, dt: float) -> float:
        """Droplets made in the step it fires."""
        return float(self.count)

    def emit(self, scene, t, dt):
        if self._done:
            return
        self._done = True
        rho = scene.water.density

        def masses(rng, n):
            D = self.median_diameter * np.exp(np.log(self.sigma) * rng.standard_normal(n))
            return rho * np.pi * D ** 3 / 6

        spawn = scene.scatter_spawn(self.body, self.count, masses)
        self.emitted = len(spawn)
        self.emitted_mass = float(spawn.mass.sum())
        return [spawn]


@dataclass
class Drops(_Once):
    """Air droplets released once, at ``time`` (s): world ``positions`` (m), one ``velocity``
    (m/s) and one ``mass`` (kg) for all."""

    positions: tuple = vector(((0.0, 1.0, 0.0),), 3, "world positions", many=True, unit="m",
                              most=1e6)
    velocity: tuple = vector((0.0, 0.0, 0.0), 3, "world velocity of every drop (length at most "
                             "1000)", unit="m/s", length=1000.0)
    mass: float = param(1e-5, "kg", 0.0, 1.0, "mass of every drop", lo_open=True)
    time: float = param(0.0, "s", 0.0, None, "release time")
    emitted: int = field(default=0, init=False)
    emitted_mass: float = field(default=0.0, init=False)

    def __post_init__(self):
        check(self)

    def per_step(self, dt: float) -> float:
        """Droplets made in the step it fires."""
        return float(len(self.positions))

    def emit(self, scene, t, dt):
        if self._done or t + dt <= self.time:
            return
        self._done = True
        p = np.asarray(self.positions, dtype=float)
        self.emitted = len(p)
        self.emitted_mass = self.mass * len(p)
        return [scene.air_spawn(p, np.asarray(self.velocity, float), self.mass)]


#: emitter classes by the ``type`` a scene file gives
EMITTERS = {"rain": Rain, "source": SurfaceSource, "condensation": Condensation, "drops": Drops,
            "sweat": Sweat}
