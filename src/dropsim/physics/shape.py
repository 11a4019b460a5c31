"""The droplet's shape law: how big a droplet of a given mass is, on a surface and in the air.

On a surface a droplet of volume V = m / rho sits as a spherical cap of sphere radius R meeting
the surface at contact angle theta (90 degrees: a hemisphere)::

    V = cap_factor(theta) R^3,   cap_factor = pi (2 - 3 cos(theta) + cos(theta)^3) / 3
    contact radius a = R sin(theta),   height h = R (1 - cos(theta))

or, with the paper's radius law (eq. 26), a = paper_radius_per_mass * m. In the air a droplet is
the sphere of the same volume, radius (3 V / (4 pi))^(1/3).

Each law is written twice, side by side: a numpy function (host, float64, broadcasting) and its
``wp.func`` twin (kernels, float32); ``tests/test_laws.py`` compares them on random inputs.
All SI units.
"""

from __future__ import annotations

import numpy as np

from ..backend import warp
from ..params import SurfaceParams, choice_code

wp = warp()

PI = 3.141592653589793

#: kernel codes of SurfaceParams.radius_law
RADIUS_CAP = choice_code(SurfaceParams, "radius_law", "cap")
RADIUS_PAPER = choice_code(SurfaceParams, "radius_law", "paper")

__all__ = ["cap_factor", "sphere_radius", "contact_radius", "cap_height", "side_area",
           "top_area", "free_radius", "free_diameter", "droplet_contact_radius",
           "wp_contact_radius", "wp_free_radius", "wp_free_diameter", "wp_cap_areas",
           "RADIUS_CAP", "RADIUS_PAPER"]


# --------------------------------------------------------------------------- numpy
def cap_factor(theta):
    """V / R^3 of a spherical cap meeting the surface at ``theta`` (rad)."""
    c = np.cos(theta)
    return np.pi * (2.0 - 3.0 * c + c ** 3) / 3.0


def sphere_radius(volume, theta=np.pi / 2):
    """Radius R (m) of the sphere whose cap at contact angle ``theta`` (rad) holds ``volume``."""
    return np.cbrt(np.asarray(volume, dtype=float) / cap_factor(theta))


def contact_radius(volume, theta=np.pi / 2):
    """Radius a (m) of the wetted disc of a cap of ``volume`` (m^3)."""
    return sphere_radius(volume, theta) * np.sin(theta)


def droplet_contact_radius(mass, rho, theta, radius_law="cap", paper_k=250.0):
    """Contact radius (m) of a surface droplet of ``mass`` (kg) under a radius law (host twin of
    :func:`wp_contact_radius`)."""
    if radius_law == "paper":
        return paper_k * np.asarray(mass, dtype=float)
    return contact_radius(np.asarray(mass, dtype=float) / rho, theta)


def cap_height(volume, theta=np.pi / 2):
    return sphere_radius(volume, theta) * (1.0 - np.cos(theta))


def side_area(volume, theta=np.pi / 2):
    """Silhouette area (m^2) of the cap seen along the surface (a circular segment)."""
    R = sphere_radius(volume, theta)
    return R ** 2 * (theta - np.sin(theta) * np.cos(theta))


def top_area(volume, theta=np.pi / 2):
    """Area (m^2) of the wetted disc, the cap seen along the normal."""
    return np.pi * contact_radius(volume, theta) ** 2


def cap_areas(a, theta):
    """(side, top) silhouette areas (m^2) of the cap of contact radius ``a`` (host twin of
    :func:`wp_cap_areas`)."""
    a = np.asarray(a, dtype=float)
    R = a / np.sin(theta)
    return R * R * (theta - np.sin(theta) * np.cos(theta)), np.pi * a * a


def free_diameter(mass, rho):
    """Diameter (m) of the sphere of the droplet's volume (an air droplet)."""
    return np.cbrt(6.0 * np.asarray(mass, dtype=float) / (np.pi * rho))


def free_radius(mass, rho):
    """Radius (m) of the sphere of the droplet's volume (an air droplet)."""
    return np.cbrt(3.0 * np.asarray(mass, dtype=float) / (4.0 * np.pi * rho))


# --------------------------------------------------------------------------- Warp twins
@wp.func
def wp_contact_radius(m: wp.float64, rho: float, cap_f: float, sin_theta: float,
                      radius_law: int, paper_k: float) -> float:
    """Contact radius a (m): the spherical cap of the body's contact angle, or eq. 26."""
    if radius_law == RADIUS_PAPER:
        return paper_k * float(m)
    vol = float(m) / rho
    R = wp.pow(vol / cap_f, 1.0 / 3.0)
    return R * sin_theta


@wp.func
def wp_cap_areas(a: float, theta: float, sin_theta: float, cos_theta: float) -> wp.vec2:
    """(side, top) silhouette areas of the cap of contact radius a."""
    R = a / sin_theta
    return wp.vec2(R * R * (theta - sin_theta * cos_theta), PI * a * a)


@wp.func
def wp_free_diameter(m: float, rho: float) -> float:
    """Diameter of the sphere of the droplet's volume."""
    return wp.pow(6.0 * m / (PI * rho), 1.0 / 3.0)


@wp.func
def wp_free_radius(m: float, rho: float) -> float:
    """Radius of the sphere of the droplet's volume."""
    return wp.pow(3.0 * m / (4.0 * PI * rho), 1.0 / 3.0)
