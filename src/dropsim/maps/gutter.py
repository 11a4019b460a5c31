"""The gutter: texels just off an island, within the jump band, that stand for the partner
island across the seam.

Filled with the partner's values (:func:`fill_gutter`, :func:`dilate`), so the bridge blur and
the normal differences see across seams, and so a renderer's bilinear filtering at an island
border blends water with water, not with nothing. A normal-map value is a perturbation of its
own frame, so it is carried from the partner's frame into this island's by the rotation that
takes the partner's normal onto ours: M = F_this R F_partner^T (F: rows T, B, N).
"""

from __future__ import annotations

import numpy as np

from ..backend import warp
from ..geometry.atlas import hinge_rotation

wp = warp()

__all__ = ["fill_gutter", "gutter_source", "gutter_rotations", "rotate", "dilate"]


@wp.kernel
def fill_gutter(h: wp.array2d(dtype=float), gutter_src: wp.array2d(dtype=wp.int32),
                res: int, out: wp.array2d(dtype=float)):
    j, i = wp.tid()
    s = gutter_src[j, i]
    if s >= 0:
        out[j, i] = h[s // res, s % res]
    else:
        out[j, i] = h[j, i]


def gutter_source(atlas) -> np.ndarray:
    """(R, R) int32: per off-island band texel, the flat index of its partner texel (-1: none)."""
    a = atlas
    R = a.resolution
    has = np.flatnonzero((a.jump_side < 0) & (a.jump_edge >= 0) & (a.jump_uv[..., 0] >= 0))
    out = np.full(R * R, -1, np.int32)
    pr, pc = a.uv_to_texel(a.jump_uv.reshape(-1, 2)[has])     # (the band texels only)
    ok = a.mask[pr, pc]
    out[has[ok]] = (pr * R + pc)[ok]
    return out.reshape(R, R)


def gutter_rotations(atlas, src: np.ndarray):
    """(dst, src, table, which): flat gutter texels and their partner texels (int32), and the
    frame rotations that carry a tangent-space normal from the partner's frame into the
    gutter's: ``table[which[k]]`` (3, 3) for gutter texel k. A rotation depends only on the
    two triangles, so the table holds one per pair of triangles."""
    a = atlas
    g = np.flatnonzero(src.reshape(-1) >= 0)
    g_src = src.reshape(-1)[g]
    fa = a.he_face[a.jump_edge.reshape(-1)[g]].astype(np.int64)
    fb = a.tri.reshape(-1)[g_src].astype(np.int64)
    pairs, which = np.unique(fa * len(a.faces) + fb, return_inverse=True)
    fa, fb = pairs // len(a.faces), pairs % len(a.faces)
    na, nb = a.frame[fa][:, 2], a.frame[fb][:, 2]
    axis = np.cross(nb, na)
    par = np.linalg.norm(axis, axis=1) < 1e-12
    axis[par] = (1.0, 0.0, 0.0)
    Rm = hinge_rotation(axis, nb, na)
    Rm[par] = np.eye(3)
    table = np.einsum("nij,njk,nlk->nil", a.frame[fa], Rm, a.frame[fb]).astype(np.float32)
    return g.astype(np.int32), g_src.astype(np.int32), table, which.astype(np.int32)


def rotate(table, which, n):
    """(k, 3) normals ``n`` turned by ``table[which]``."""
    r = table[which]
    return r[:, :, 0] * n[:, :1] + r[:, :, 1] * n[:, 1:2] + r[:, :, 2] * n[:, 2:]


def dilate(height, coverage, normal, dst, src, table, which):
    """Fill the gutter of a frame's height, coverage and normal maps (in place) from the
    partner island's values."""
    for arr in (height, coverage):
        flat = arr.reshape(-1)
        flat[dst] = flat[src]
    n = normal.reshape(-1, 3)
    n[dst] = rotate(table, which, n[src])
