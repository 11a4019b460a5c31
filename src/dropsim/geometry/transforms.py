"""Rigid 4 x 4 transforms (world-from-object) and keyframed animation.

The paper composes its model matrix from eqs. (3)-(8); its rotation matrices put 0 in the
homogeneous corner and its eq. (8) applies the model matrix where the inverse is needed. These
helpers build the matrix from a translation and Euler angles (extrinsic x, then y, then z, in
degrees) with scipy's rotations, and invert it as a rigid transform.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rigid", "invert", "Keyframes", "Spin", "rotation_vector", "angular_motion",
           "angular_differences"]


def rigid(translate=(0.0, 0.0, 0.0), rotate=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World-from-object matrix: rotate by Euler angles (deg, extrinsic x-y-z), then translate."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", np.asarray(rotate, float), degrees=True).as_matrix()
    T[:3, 3] = np.asarray(translate, float)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (object-from-world)."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def check_turns(rotations, where: str = "keyframes"):
    """Refuse two consecutive keys whose rotations (Euler degrees) differ by 180 degrees or more
    in any angle: between two keys a body turns the short way (slerp), so such a key would turn
    the other way than written (181 degrees yaws -179) or not at all (360)."""
    r = np.asarray(rotations, float).reshape(-1, 3)
    for k in range(len(r) - 1):
        d = r[k + 1] - r[k]
        i = int(np.argmax(np.abs(d)))
        if abs(d[i]) >= 180.0:
            raise ValueError(
                f"{where}[{k}] to [{k + 1}]: rotate[{i}] turns {d[i]:+g} degrees; a turn between "
                "two keys must be under 180 degrees (keys are interpolated the short way): add "
                "keys in between (every 90 degrees, say), or give angular_velocity for a steady "
                "spin")


class Keyframes:
    """A transform animated through keyframes: linear in translation, slerp in rotation, held
    constant before the first and after the last key (consecutive keys less than 180 degrees
    apart in each angle: :func:`check_turns`). Callable: ``Keyframes(...)(t) -> 4x4``."""

    def __init__(self, times, translations, rotations):
        from scipy.spatial.transform import Rotation, Slerp

        self.times = np.asarray(times, float)
        if self.times.ndim != 1 or len(self.times) < 1 or np.any(np.diff(self.times) <= 0):
            raise ValueError("keyframe times must be increasing")
        self.translations = np.asarray(translations, float).reshape(len(self.times), 3)
        check_turns(rotations)
        rots = Rotation.from_euler("xyz", np.asarray(rotations, float).reshape(-1, 3),
                                   degrees=True)
        self._single = len(self.times) == 1
        self._rots = rots
        self._slerp = None if self._single else Slerp(self.times, rots)

    def __call__(self, t: float) -> np.ndarray:
        tc = float(np.clip(t, self.times[0], self.times[-1]))
        T = np.eye(4)
        if self._single:
            T[:3, :3] = self._rots[0].as_matrix()
            T[:3, 3] = self.translations[0]
            return T
        T[:3, :3] = self._slerp([tc]).as_matrix()[0]
        T[:3, 3] = [np.interp(tc, self.times, self.translations[:, k]) for k in range(3)]
        return T


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Axis times angle (rad) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, float)).as_rotvec()


class Spin:
    """A body turning at a constant angular velocity ``omega`` (rad/s, world axes) about its
    origin, which sits at ``translate``; at t = 0 it is rotated by ``rotate`` (Euler degrees,
    extrinsic x-y-z). Callable like every transform; :func:`angular_motion` reads its exact
    angular velocity instead of differencing."""

    def __init__(self, omega, translate=(0.0, 0.0, 0.0), rotate=(0.0, 0.0, 0.0)):
        self.omega = np.asarray(omega, float).reshape(3)
        if not np.isfinite(self.omega).all():
            raise ValueError("Spin: omega must be three finite numbers (rad/s)")
        self.base = rigid(translate, rotate)

    def __call__(self, t: float) -> np.ndarray:
        from scipy.spatial.transform import Rotation

        T = self.base.copy()
        T[:3, :3] = Rotation.from_rotvec(self.omega * float(t)).as_matrix() @ self.base[:3, :3]
        return T

    def angular(self, t: float):
        """(angular velocity, angular acceleration), world frame."""
        return self.omega.copy(), np.zeros(3)


def angular_motion(transform, t: float, dt: float, rotations=None):
    """(angular velocity, angular acceleration) in world axes of a transform at time t: its own
    ``angular(t)`` when it has one, else central differences of its rotation over dt
    (zero for a fixed matrix). ``rotations``: its rotation matrices at t - dt, t, t + dt when
    the caller has them already."""
    if not callable(transform):
        return np.zeros(3), np.zeros(3)
    if hasattr(transform, "angular"):
        w, a = transform.angular(t)
        return np.asarray(w, float), np.asarray(a, float)
    if rotations is None:
        rotations = [np.asarray(transform(s), float)[:3, :3] for s in (t - dt, t, t + dt)]
    return angular_differences(*rotations, dt)


def angular_differences(Rm, R0, Rp, dt: float):
    """(angular velocity, angular acceleration), world axes, from the rotations at t - dt, t
    and t + dt (central differences of the rotation vectors)."""
    w_minus = rotation_vector(R0 @ Rm.T) / dt        # over [t - dt, t]
    w_plus = rotation_vector(Rp @ R0.T) / dt         # over [t, t + dt]
    return 0.5 * (w_minus + w_plus), (w_plus - w_minus) / dt
