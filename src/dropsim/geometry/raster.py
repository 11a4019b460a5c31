"""Conservative rasterisation of UV triangles and of island-border bands (Warp kernels).

Texel (row j, column i) of an R x R texture has its centre at uv = ((i + 0.5) / R,
(j + 0.5) / R): rows run along +v. Kernels work in texel units (uv * R).

Every texel is owned by at most one element (triangle or border edge). Ownership is decided in
two passes so that the result does not depend on thread order (CPU and CUDA agree bit for bit):
pass 0 takes the smallest distance of any candidate to the texel (``atomic_min``), pass 1 takes
the smallest element id among the candidates at exactly that distance.
"""

from __future__ import annotations

import numpy as np

from ..backend import warp

wp = warp()

BIG = 1.0e30
NONE = 2147483647  # "no owner" marker while resolving (int32 max); turned into -1 after


@wp.func
def cross2(a: wp.vec2, b: wp.vec2) -> float:
    return a[0] * b[1] - a[1] * b[0]


@wp.func
def closest_on_segment(p: wp.vec2, a: wp.vec2, b: wp.vec2) -> float:
    """Parameter t in [0, 1] of the point of segment a-b closest to p."""
    ab = b - a
    l2 = wp.dot(ab, ab)
    t = float(0.0)
    if l2 > 0.0:
        t = wp.clamp(wp.dot(p - a, ab) / l2, 0.0, 1.0)
    return t


@wp.func
def segment_distance(p: wp.vec2, a: wp.vec2, b: wp.vec2) -> float:
    t = closest_on_segment(p, a, b)
    return wp.length(p - (a + t * (b - a)))


@wp.func
def inside_triangle(p: wp.vec2, a: wp.vec2, b: wp.vec2, c: wp.vec2, eps: float) -> bool:
    """p inside (or on, for eps = 0) triangle abc of either winding; false for zero area."""
    area = cross2(b - a, c - a)
    w0 = cross2(c - b, p - b)
    w1 = cross2(a - c, p - c)
    w2 = cross2(b - a, p - a)
    e = eps * wp.abs(area)
    inside = False
    if area > 0.0:
        inside = w0 >= e and w1 >= e and w2 >= e
    if area < 0.0:
        inside = w0 <= -e and w1 <= -e and w2 <= -e
    return inside


@wp.func
def triangle_distance(p: wp.vec2, a: wp.vec2, b: wp.vec2, c: wp.vec2) -> float:
    """0 inside the triangle, else the distance to its nearest edge."""
    if inside_triangle(p, a, b, c, 0.0):
        return 0.0
    return wp.min(segment_distance(p, a, b),
                  wp.min(segment_distance(p, b, c), segment_distance(p, c, a)))


@wp.func
def barycentric(p: wp.vec2, a: wp.vec2, b: wp.vec2, c: wp.vec2) -> wp.vec3:
    area = cross2(b - a, c - a)
    if area == 0.0:
        return wp.vec3(1.0, 0.0, 0.0)
    l0 = cross2(b - p, c - p) / area
    l1 = cross2(c - p, a - p) / area
    return wp.vec3(l0, l1, 1.0 - l0 - l1)


@wp.func
def closest_on_triangle(p: wp.vec2, a: wp.vec2, b: wp.vec2, c: wp.vec2) -> wp.vec2:
    if inside_triangle(p, a, b, c, 0.0):
        return p
    t0 = closest_on_segment(p, a, b)
    q0 = a + t0 * (b - a)
    t1 = closest_on_segment(p, b, c)
    q1 = b + t1 * (c - b)
    t2 = closest_on_segment(p, c, a)
    q2 = c + t2 * (a - c)
    q = q0
    d = wp.length(p - q0)
    if wp.length(p - q1) < d:
        q = q1
        d = wp.length(p - q1)
    if wp.length(p - q2) < d:
        q = q2
    return q


@wp.func
def texel_window(lo: wp.vec2, hi: wp.vec2, pad: float, res: int):
    """(i0, i1, j0, j1): the texels whose centres may lie within ``pad`` of the box lo..hi."""
    i0 = wp.max(int(wp.floor(lo[0] - pad - 0.5)), 0)
    i1 = wp.min(int(wp.ceil(hi[0] + pad - 0.5)), res - 1)
    j0 = wp.max(int(wp.floor(lo[1] - pad - 0.5)), 0)
    j1 = wp.min(int(wp.ceil(hi[1] + pad - 0.5)), res - 1)
    return i0, i1, j0, j1


@wp.func
def claim(best: wp.array2d(dtype=float), owner: wp.array2d(dtype=wp.int32), j: int, i: int,
          d: float, pass_id: int, who: int):
    """Two-pass claim of texel (j, i) at distance d: pass 0 keeps the least distance, pass 1
    gives the texel to the lowest id at that distance (deterministic under races)."""
    if pass_id == 0:
        wp.atomic_min(best, j, i, d)
    elif d == best[j, i]:
        wp.atomic_min(owner, j, i, who)


@wp.kernel
def raster_triangles(tri: wp.array(dtype=wp.vec2), res: int, pad: float, pass_id: int,
                     # outputs
                     best: wp.array2d(dtype=float), owner: wp.array2d(dtype=wp.int32)):
    """One thread per triangle: claim texels whose centre is within ``pad`` texels of it."""
    f = wp.tid()
    a = tri[3 * f]
    b = tri[3 * f + 1]
    c = tri[3 * f + 2]
    i0, i1, j0, j1 = texel_window(wp.min(a, wp.min(b, c)), wp.max(a, wp.max(b, c)), pad, res)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            p = wp.vec2(float(i) + 0.5, float(j) + 0.5)
            d = triangle_distance(p, a, b, c)
            if d <= pad:
                claim(best, owner, j, i, d, pass_id, f)


@wp.kernel
def count_cover(tri: wp.array(dtype=wp.vec2), res: int, pass_id: int,
                # outputs
                cover: wp.array2d(dtype=wp.int32), overlapping: wp.array(dtype=wp.int32)):
    """Pass 0 counts the triangles strictly containing each texel centre; pass 1 flags the
    triangles that contain a centre claimed more than once."""
    f = wp.tid()
    a = tri[3 * f]
    b = tri[3 * f + 1]
    c = tri[3 * f + 2]
    i0, i1, j0, j1 = texel_window(wp.min(a, wp.min(b, c)), wp.max(a, wp.max(b, c)), 0.0, res)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            p = wp.vec2(float(i) + 0.5, float(j) + 0.5)
            if inside_triangle(p, a, b, c, 1.0e-4):
                if pass_id == 0:
                    wp.atomic_add(cover, j, i, 1)
                elif cover[j, i] > 1:
                    overlapping[f] = 1


@wp.kernel
def resolve_texels(owner: wp.array2d(dtype=wp.int32), tri: wp.array(dtype=wp.vec2),
                   corner_pos: wp.array(dtype=wp.vec3), corner_nrm: wp.array(dtype=wp.vec3),
                   face_island: wp.array(dtype=wp.int32),
                   # outputs
                   bary: wp.array2d(dtype=wp.vec3), position: wp.array2d(dtype=wp.vec3),
                   normal: wp.array2d(dtype=wp.vec3), island: wp.array2d(dtype=wp.int32)):
    """One thread per texel: barycentrics (of the closest point on the owner, for texels just
    outside it), object-space position (eq. 1) and interpolated normal."""
    j, i = wp.tid()
    f = owner[j, i]
    if f < 0:
        island[j, i] = -1
        return
    a = tri[3 * f]
    b = tri[3 * f + 1]
    c = tri[3 * f + 2]
    q = closest_on_triangle(wp.vec2(float(i) + 0.5, float(j) + 0.5), a, b, c)
    l = barycentric(q, a, b, c)
    # clamp round-off so the point stays on the triangle
    l = wp.vec3(wp.max(l[0], 0.0), wp.max(l[1], 0.0), wp.max(l[2], 0.0))
    l = l / (l[0] + l[1] + l[2])
    bary[j, i] = l
    position[j, i] = l[0] * corner_pos[3 * f] + l[1] * corner_pos[3 * f + 1] + l[2] * corner_pos[3 * f + 2]
    n = l[0] * corner_nrm[3 * f] + l[1] * corner_nrm[3 * f + 1] + l[2] * corner_nrm[3 * f + 2]
    normal[j, i] = wp.normalize(n)
    island[j, i] = face_island[f]


@wp.kernel
def raster_band(seg: wp.array(dtype=wp.vec2), seg_island: wp.array(dtype=wp.int32),
                island: wp.array2d(dtype=wp.int32), res: int, width: float, pass_id: int,
                # outputs
                best: wp.array2d(dtype=float), owner: wp.array2d(dtype=wp.int32)):
    """One thread per border half-edge: claim the texels of its own island, and the texels on
    no island, within ``width`` texels of it."""
    h = wp.tid()
    a = seg[2 * h]
    b = seg[2 * h + 1]
    isl = seg_island[h]
    i0, i1, j0, j1 = texel_window(wp.min(a, b), wp.max(a, b), width, res)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            t = island[j, i]
            if t == isl or t < 0:
                d = segment_distance(wp.vec2(float(i) + 0.5, float(j) + 0.5), a, b)
                if d <= width:
                    claim(best, owner, j, i, d, pass_id, h)


@wp.kernel
def resolve_jump(owner: wp.array2d(dtype=wp.int32), island: wp.array2d(dtype=wp.int32),
                 seg: wp.array(dtype=wp.vec2), twin_uv: wp.array(dtype=wp.vec2),
                 has_twin: wp.array(dtype=wp.int32), uv_map: wp.array(dtype=wp.mat22),
                 res: int,
                 # outputs
                 partner: wp.array2d(dtype=wp.vec2), side: wp.array2d(dtype=wp.int8)):
    """One thread per texel of the band: its partner uv on the twin edge.

    Inside the island the partner is the twin of the nearest edge point Q (the same 3D point);
    outside it is Q' + M (p - Q), the hinge continuation of the overshoot onto the partner
    island (M carries a uv step across the seam, see :mod:`dropsim.geometry.atlas`).
    """
    j, i = wp.tid()
    h = owner[j, i]
    if h < 0:
        return
    p = wp.vec2(float(i) + 0.5, float(j) + 0.5)
    a = seg[2 * h]
    b = seg[2 * h + 1]
    t = closest_on_segment(p, a, b)
    inside = island[j, i] >= 0
    if inside:
        side[j, i] = wp.int8(1)
    else:
        side[j, i] = wp.int8(-1)
    if has_twin[h] == 0:
        partner[j, i] = wp.vec2(-1.0, -1.0)
        return
    q = (a + t * (b - a)) / float(res)
    qt = twin_uv[2 * h] + t * (twin_uv[2 * h + 1] - twin_uv[2 * h])
    if inside:
        partner[j, i] = qt
    else:
        partner[j, i] = qt + uv_map[h] * (p / float(res) - q)


# --------------------------------------------------------------------------- drivers
def _two_pass(kernel, dim, inputs, res, device):
    best = wp.full((res, res), BIG, dtype=float, device=device)
    owner = wp.full((res, res), NONE, dtype=wp.int32, device=device)
    for pass_id in (0, 1):
        wp.launch(kernel, dim=dim, inputs=[*inputs, pass_id], outputs=[best, owner], device=device)
    o = owner.numpy()
    o[o == NONE] = -1
    return o


def rasterize_triangles(uv_tris: np.ndarray, res: int, pad: float = 0.5, device=None):
    """(R, R) int32 owner triangle per texel, -1 where none (conservative by ``pad`` texels)."""
    tri = wp.array(np.ascontiguousarray((uv_tris * res).reshape(-1, 2), dtype=np.float32),
                   dtype=wp.vec2, device=device)
    return _two_pass(raster_triangles, len(uv_tris), [tri, int(res), float(pad)], res, device)


def rasterize_overlaps(uv_tris: np.ndarray, res: int, device=None) -> np.ndarray:
    """(F,) bool: triangles that strictly contain a texel centre another triangle contains."""
    tri = wp.array(np.ascontiguousarray((uv_tris * res).reshape(-1, 2), dtype=np.float32),
                   dtype=wp.vec2, device=device)
    cover = wp.zeros((res, res), dtype=wp.int32, device=device)
    flag = wp.zeros(len(uv_tris), dtype=wp.int32, device=device)
    for pass_id in (0, 1):
        wp.launch(count_cover, dim=len(uv_tris), inputs=[tri, int(res), pass_id],
                  outputs=[cover, flag], device=device)
    return flag.numpy().astype(bool)


def rasterize_band(seg_texels: np.ndarray, seg_island: np.ndarray, island: np.ndarray,
                   width: float, device=None) -> np.ndarray:
    """(R, R) int32 owning border half-edge per texel within ``width`` texels, -1 elsewhere."""
    res = island.shape[0]
    if len(seg_island) == 0:
        return np.full((res, res), -1, dtype=np.int32)
    seg = wp.array(np.ascontiguousarray(seg_texels.reshape(-1, 2), dtype=np.float32),
                   dtype=wp.vec2, device=device)
    isl = wp.array(np.ascontiguousarray(seg_island, dtype=np.int32), dtype=wp.int32, device=device)
    itex = wp.array(np.ascontiguousarray(island, dtype=np.int32), dtype=wp.int32, device=device)
    return _two_pass(raster_band, len(seg_island), [seg, isl, itex, int(res), float(width)], res,
                     device)
