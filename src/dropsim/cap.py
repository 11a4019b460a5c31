"""Spherical-cap geometry of a droplet resting on a surface.

A droplet of volume V = m / rho sits as a spherical cap of sphere radius R meeting the surface
at contact angle theta (90 degrees: a hemisphere):

    V = pi R^3 (2 - 3 cos(theta) + cos(theta)^3) / 3
    contact radius a = R sin(theta),   height h = R (1 - cos(theta))

All functions take and return SI units and broadcast over numpy arrays.
"""

from __future__ import annotations

import numpy as np

RHO_WATER = 1000.0      # kg / m^3
RHO_AIR = 1.2           # kg / m^3
GAMMA_WATER = 0.072     # N / m


def _shape_factor(theta):
    c = np.cos(theta)
    return np.pi * (2.0 - 3.0 * c + c ** 3) / 3.0


def sphere_radius(volume, theta=np.pi / 2):
    """Radius R (m) of the sphere whose cap at contact angle ``theta`` (rad) holds ``volume``."""
    return np.cbrt(np.asarray(volume, dtype=float) / _shape_factor(theta))


def contact_radius(volume, theta=np.pi / 2):
    """Radius a (m) of the wetted disc."""
    return sphere_radius(volume, theta) * np.sin(theta)


def cap_height(volume, theta=np.pi / 2):
    return sphere_radius(volume, theta) * (1.0 - np.cos(theta))


def side_area(volume, theta=np.pi / 2):
    """Silhouette area (m^2) of the cap seen along the surface (a circular segment)."""
    R = sphere_radius(volume, theta)
    return R ** 2 * (theta - np.sin(theta) * np.cos(theta))


def top_area(volume, theta=np.pi / 2):
    """Area (m^2) of the wetted disc, the cap seen along the normal."""
    return np.pi * contact_radius(volume, theta) ** 2
