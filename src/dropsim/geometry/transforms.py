"""Rigid 4 x 4 transforms (world-from-object) and keyframed animation.

The paper composes its model matrix from eqs. (3)-(8); its rotation matrices put 0 in the
homogeneous corner and its eq. (8) applies the model matrix where the inverse is needed. These
helpers build the matrix from a translation and Euler angles (extrinsic x, then y, then z, in
degrees), and invert it as a rigid transform.

The rotation helpers (Euler angles, rotation vectors, interpolation between keys) are here, in
numpy, rather than scipy's ``Rotation``: importing ``scipy.spatial`` took a second of every
command's start. tests/test_air.py checks them against scipy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rigid", "invert", "Keyframes", "Spin", "rotation_vector", "angular_motion",
           "angular_differences", "euler_matrix", "euler_angles", "rotvec_matrix"]

_AXES = {"x": 0, "y": 1, "z": 2}


def _axis_matrix(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def euler_matrix(degrees, axes: str = "xyz") -> np.ndarray:
    """Rotation matrix of extrinsic Euler angles (deg): about world ``axes[0]`` first, then
    ``axes[1]``, ... (``"xyz"``: R = Rz Ry Rx)."""
    a = np.radians(np.asarray(degrees, float).reshape(len(axes)))
    R = np.eye(3)
    for ax, angle in zip(axes, a):
        R = _axis_matrix(_AXES[ax], angle) @ R
    return R


def euler_angles(R: np.ndarray) -> np.ndarray:
    """Extrinsic x-y-z Euler angles (deg) of a rotation matrix (the inverse of
    :func:`euler_matrix`); y in [-90, 90], and at y = +-90 (gimbal lock) z = 0."""
    R = np.asarray(R, float)
    b = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    if np.hypot(R[0, 0], R[1, 0]) > 1e-9:
        a = np.arctan2(R[2, 1], R[2, 2])
        c = np.arctan2(R[1, 0], R[0, 0])
    else:                                       # cos(y) = 0: only x - z (or x + z) is defined
        a, c = np.arctan2(-R[1, 2], R[1, 1]), 0.0
    return np.degrees([a, b, c])


def _quat_matrix(w, v) -> np.ndarray:
    x, y, z = v
    return np.array([[w * w + x * x - y * y - z * z, 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), w * w - x * x + y * y - z * z, 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), w * w - x * x - y * y + z * z]])


def rotvec_matrix(rotvec) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis times angle, rad), through its quaternion."""
    r = np.asarray(rotvec, float).reshape(3)
    theta = float(np.linalg.norm(r))
    half = np.sin(theta / 2) / theta if theta > 1e-6 else 0.5 - theta * theta / 48
    return _quat_matrix(np.cos(theta / 2), half * r)


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Axis times angle (rad, at most pi) of a rotation matrix."""
    R = np.asarray(R, float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    k = int(np.argmax([R[0, 0], R[1, 1], R[2, 2], tr]))
    if k == 3:                                  # (Shepperd: from the largest of w, x, y, z)
        w = 0.5 * np.sqrt(max(1.0 + tr, 0.0))
        v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (4 * w)
    else:
        i, j, l = k, (k + 1) % 3, (k + 2) % 3
        v = np.empty(3)
        v[i] = 0.5 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[l, l], 0.0))
        v[j] = (R[j, i] + R[i, j]) / (4 * v[i])
        v[l] = (R[l, i] + R[i, l]) / (4 * v[i])
        w = (R[l, j] - R[j, l]) / (4 * v[i])
    if w < 0:                                   # the short way
        w, v = -w, -v
    s = float(np.linalg.norm(v))
    theta = 2 * np.arctan2(s, w)
    return v * (theta / s if s > 1e-9 else 2 / w * (1 + s * s / (3 * w * w)))


def rigid(translate=(0.0, 0.0, 0.0), rotate=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World-from-object matrix: rotate by Euler angles (deg, extrinsic x-y-z), then translate."""
    T = np.eye(4)
    T[:3, :3] = euler_matrix(rotate)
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
        self.times = np.asarray(times, float)
        if self.times.ndim != 1 or len(self.times) < 1 or np.any(np.diff(self.times) <= 0):
            raise ValueError("keyframe times must be increasing")
        self.translations = np.asarray(translations, float).reshape(len(self.times), 3)
        check_turns(rotations)
        self._rots = [euler_matrix(r) for r in np.asarray(rotations, float).reshape(-1, 3)]
        if len(self._rots) != len(self.times):
            raise ValueError("keyframes need one rotation per time")
        # slerp: between keys k and k + 1, R_k turned by a share of the turn R_k^T R_k+1
        self._turns = [rotation_vector(a.T @ b) for a, b in zip(self._rots, self._rots[1:])]

    def __call__(self, t: float) -> np.ndarray:
        tc = float(np.clip(t, self.times[0], self.times[-1]))
        T = np.eye(4)
        k = min(int(np.searchsorted(self.times, tc, side="right")) - 1, len(self.times) - 2)
        if k < 0:                               # one key
            T[:3, :3] = self._rots[0]
        else:
            share = (tc - self.times[k]) / (self.times[k + 1] - self.times[k])
            T[:3, :3] = self._rots[k] @ rotvec_matrix(share * self._turns[k])
        T[:3, 3] = [np.interp(tc, self.times, self.translations[:, k]) for k in range(3)]
        return T


class Spin:
    """A body turning at a constant angular velocity ``omega`` (rad/s, world axes) about its
    origin, which sits at ``translate`` at t = 0 and moves at the constant ``velocity`` (m/s:
    a vehicle); at t = 0 it is rotated by ``rotate`` (Euler degrees, extrinsic x-y-z).
    Callable like every transform; :func:`angular_motion` reads its exact angular velocity
    instead of differencing."""

    def __init__(self, omega, translate=(0.0, 0.0, 0.0), rotate=(0.0, 0.0, 0.0),
                 velocity=(0.0, 0.0, 0.0)):
        self.omega = np.asarray(omega, float).reshape(3)
        self.velocity = np.asarray(velocity, float).reshape(3)
        if not np.isfinite(self.omega).all():
            raise ValueError("Spin: omega must be three finite numbers (rad/s)")
        if not np.isfinite(self.velocity).all():
            raise ValueError("Spin: velocity must be three finite numbers (m/s)")
        self.base = rigid(translate, rotate)

    def __call__(self, t: float) -> np.ndarray:
        T = self.base.copy()
        T[:3, :3] = rotvec_matrix(self.omega * float(t)) @ self.base[:3, :3]
        T[:3, 3] = self.base[:3, 3] + self.velocity * float(t)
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
