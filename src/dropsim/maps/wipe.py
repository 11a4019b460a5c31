"""The wipers' pass over a body's maps: texels a blade passed over in a frame get their
wetness set down to the residual film, faint streaks along the blade's path (thin arcs, fixed
per radius). The blade and its motion are :mod:`dropsim.wipers`'."""

from __future__ import annotations

import numpy as np

__all__ = ["TexelWipe", "about_pivot", "streak_levels", "STREAK_PITCH"]

#: the radial pitch of a worn blade's streaks (m): one level a ring this wide
STREAK_PITCH = 7e-4


def streak_levels(n: int) -> np.ndarray:
    """The first ``n`` streak levels (in [0, 1), a blade's fixed pattern: ring k from the
    inner radius gets level k), the same for every blade and run."""
    return np.random.default_rng(7).random(int(n)) ** 6


def about_pivot(points, pivot, axis):
    """Object-space points about a wiper's pivot: (along, across, rho), each point's offset
    along the unit ``axis``, its part across it (n, 3) and that part's length."""
    rel = np.asarray(points, float) - np.asarray(pivot, float)
    along = rel @ axis
    ra = rel - np.outer(along, axis)
    return along, ra, np.linalg.norm(ra, axis=1)


class TexelWipe:
    """One blade over one body's atlas. ``angle(t)``: the blade's angle from rest (rad) at
    times t; ``pivot``, unit ``axis`` and the rest frame ``e1``, ``e2`` (object space);
    ``radii``: the blade's (inner, outer) radius (m); ``streaks``: the strongest streak's
    wetness."""

    def __init__(self, angle, pivot, axis, e1, e2, radii, streaks, atlas):
        self.angle = angle
        on = np.flatnonzero(atlas.mask.reshape(-1))
        _, ra, rho = about_pivot(atlas.position.reshape(-1, 3)[on], pivot, axis)
        lo, hi = radii
        keep = (rho >= lo) & (rho <= hi)
        self.index = on[keep]
        self.psi = np.arctan2(ra[keep] @ e2, ra[keep] @ e1)
        # streaks: thin arcs, one level per 0.7 mm of radius (a worn blade's lines)
        levels = streak_levels(int(np.ceil((hi - lo) / STREAK_PITCH)) + 1)
        self.residual = (streaks * levels[((rho[keep] - lo) / STREAK_PITCH).astype(int)]
                         ).astype(np.float32)

    def apply(self, wet: np.ndarray, t0: float, t1: float):
        """Wipe ``wet`` (R, R, in place) where the blade passed between t0 and t1."""
        if t1 <= t0 or self.index.size == 0:
            return
        ts = np.linspace(t0, t1, max(2, int(np.ceil((t1 - t0) / 2e-3)) + 1))
        phi = np.asarray(self.angle(ts), float)
        lo, hi = float(phi.min()), float(phi.max())
        if hi <= lo:
            return
        mid = 0.5 * (lo + hi)
        psi = mid + (self.psi - mid + np.pi) % (2 * np.pi) - np.pi
        sel = (psi >= lo) & (psi <= hi)
        if not sel.any():
            return
        flat = wet.reshape(-1)
        k = self.index[sel]
        flat[k] = np.minimum(flat[k], self.residual[sel])
