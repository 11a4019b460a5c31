"""Cameras of the demo's shots, and how large a drop looks through a camera."""

from __future__ import annotations

from ..io.builtins import (DRIVE, PANE_CENTRE, SIDE_WINDOW_CENTRE, SIDE_WINDOW_LEAN,
                           WINDSHIELD_CENTRE)

__all__ = ["pane_camera", "bunny_camera", "windshield_camera", "face_camera", "road_stage",
           "median_drop_pixels"]


def pane_camera(width: int, height: int):
    """Close in front of the glass, looking through it at the bunny."""
    from .gl import Camera

    cx, cy, cz = PANE_CENTRE
    return Camera(eye=(cx + 0.01, cy + 0.01, cz + 0.15), target=(cx, cy - 0.02, cz - 0.3),
                  fov=36.0, near=0.005, far=5.0)


def windshield_camera(width: int, height: int):
    """The driver's eyes (left-hand drive), leaning in 0.4 m behind the middle of the glass,
    looking down the road through it and the wipers' sweep (a 36-degree view: the drops a few
    pixels across at 960 x 540)."""
    from .gl import Camera

    cx, cy, cz = WINDSHIELD_CENTRE
    return Camera(eye=(cx - 0.3, cy + 0.06, cz + 0.42), target=(cx - 0.2, cy - 0.3, cz - 4.0),
                  fov=36.0, near=0.02, far=400.0)


def side_window_camera(width: int, height: int):
    """Outside the driver's side window, 0.3 m off the glass, a little below and behind its
    middle, looking at it (the car's front to the left of the frame): a 36-degree view that
    shows about 0.2 m of the pane, its drops several pixels across at 640 x 360."""
    import math

    from .gl import Camera

    cx, cy, cz = SIDE_WINDOW_CENTRE
    lean = math.radians(SIDE_WINDOW_LEAN)
    n = (-math.cos(lean), math.sin(lean), 0.0)          # the glass's outward normal
    eye = (cx + 0.3 * n[0], cy + 0.3 * n[1] - 0.06, cz + 0.1)
    return Camera(eye=eye, target=(cx, cy + 0.02, cz + 0.05), fov=36.0, near=0.02, far=400.0)


def road_stage(speed: float = DRIVE):
    """A wet road under grey skies that moves under the car at ``speed`` m/s: a function of the
    frame's time, for :func:`dropsim.render.video.render_run`."""
    from .gl import Stage

    return lambda t: Stage(kind="road", floor_y=0.0, period=-1.75, scroll=speed * t,
                           overcast=0.85)


def median_drop_pixels(scene, camera, width, height, body=0):
    """Median width in pixels of the landed drops (trail beads left out) on a body, from
    their world positions and contact radii through the camera; None without drops."""
    import numpy as np

    from ..physics.pool import SURFACE, TRAIL
    from ..physics.shape import droplet_contact_radius

    d = scene.droplets()
    on = (d["phase"] == SURFACE) & (d["body"] == body) & ((d["flags"] & TRAIL) == 0)
    if not on.any():
        return None
    b = scene.bodies[body]
    m = b.material
    a = droplet_contact_radius(d["mass"][on], scene.water.density,
                               np.radians(m.contact_angle), scene.params.radius_law,
                               scene.params.paper_radius_per_mass)
    right = np.asarray(camera.view()[0, :3])
    p = d["world"][on]
    px = camera.project(np.concatenate([p - right * a[:, None], p + right * a[:, None]]),
                        width, height)
    n = len(p)
    return float(np.median(np.linalg.norm(px[n:] - px[:n], axis=1)))


def face_camera(shot: str = "tears"):
    """In front of the face, a little to its side and above (tears: the eyes and cheeks;
    sweat: the forehead)."""
    from .gl import Camera

    if shot == "sweat":
        return Camera(eye=(0.09, 0.09, 0.30), target=(0.0, 0.035, 0.04), fov=34.0,
                      near=0.01, far=5.0)
    return Camera(eye=(0.10, 0.05, 0.30), target=(0.0, 0.0, 0.04), fov=36.0, near=0.01,
                  far=5.0)


def bunny_camera(bodies):
    from .video import frame_camera

    return frame_camera(bodies, azimuth=35.0, elevation=28.0, margin=0.56)
