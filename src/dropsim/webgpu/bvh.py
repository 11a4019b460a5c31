"""Bounding volume hierarchies built on the host and flattened for WGSL (``air.wgsl``'s
landing ray cast): what Warp's ``wp.Mesh`` gives its kernels, as two storage buffers.

Nodes are 8 words: the box's min (3 f32), then ``a`` (i32 bits), the box's max (3 f32), then
``count`` (i32 bits). An inner node (count 0) has its two children at ``a`` and ``a + 1``; a
leaf holds triangles ``a .. a + count - 1`` of the reordered triangle list. Triangles are 12
words: v0 (3 f32), the mesh's face index (i32 bits), v1, 0, v2, 0. Several bodies' trees go
in one pair of buffers, each body's nodes and triangles from its own offsets (``roots``).
Built top-down by a median split of the triangles' centroids along the longest axis of
their box, at most ``LEAF`` triangles a leaf.
"""

from __future__ import annotations

import numpy as np

__all__ = ["flat_bvh", "join_bvhs", "refit_bvh", "LEAF"]

#: the most triangles a leaf holds
LEAF = 4


def flat_bvh(vertices, faces):
    """(nodes (N, 8) float32, tris (T, 12) float32) of one mesh (see the module docstring)."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    if len(F) == 0:
        raise ValueError("a BVH of a mesh with no triangles")
    tri = V[F]                                        # (T, 3, 3)
    lo_t, hi_t, cen = tri.min(1), tri.max(1), tri.mean(1)
    order = np.arange(len(F))
    nodes = []                                        # [lo, a, hi, count]
    stack = [(0, len(F), 0)]                          # (start, end, node index)
    nodes.append(None)
    while stack:
        s, e, k = stack.pop()
        idx = order[s:e]
        lo, hi = lo_t[idx].min(0), hi_t[idx].max(0)
        if e - s <= LEAF:
            nodes[k] = (lo, s, hi, e - s)
            continue
        c = cen[idx]
        axis = int(np.argmax(c.max(0) - c.min(0)))
        mid = (e - s) // 2
        part = np.argpartition(c[:, axis], mid)
        order[s:e] = idx[part]
        left = len(nodes)
        nodes.extend([None, None])
        nodes[k] = (lo, left, hi, 0)
        stack.append((s, s + mid, left))
        stack.append((s + mid, e, left + 1))
    out = np.zeros((len(nodes), 8), np.float32)
    iv = out.view(np.int32)
    for k, (lo, a, hi, n) in enumerate(nodes):
        # (the box widened by a float32 ulp or so: a ray along a face of the box still enters)
        out[k, 0:3] = np.nextafter(lo.astype(np.float32), -np.inf)
        out[k, 4:7] = np.nextafter(hi.astype(np.float32), np.inf)
        iv[k, 3], iv[k, 7] = a, n
    tris = np.zeros((len(F), 12), np.float32)
    t = tri[order].astype(np.float32)
    tris[:, 0:3], tris[:, 4:7], tris[:, 8:11] = t[:, 0], t[:, 1], t[:, 2]
    tris.view(np.int32)[:, 3] = order
    return out, tris


def join_bvhs(trees):
    """One (nodes, tris, roots) of several bodies' ``flat_bvh`` trees: roots (B, 4) int32 of
    (node offset, triangle offset, 0, 0); every index stays relative to its body's offsets."""
    nodes = np.concatenate([t[0] for t in trees])
    tris = np.concatenate([t[1] for t in trees])
    roots = np.zeros((len(trees), 4), np.int32)
    roots[1:, 0] = np.cumsum([len(t[0]) for t in trees])[:-1]
    roots[1:, 1] = np.cumsum([len(t[1]) for t in trees])[:-1]
    return nodes, tris, roots


def refit_bvh(nodes, tris, vertices, faces):
    """``flat_bvh``'s tree of a mesh whose vertices moved (a deforming body): the same nodes
    and triangle order, the triangles at ``vertices`` and every box made again bottom up (a
    node's children come after it), widened by a float32 ulp as flat_bvh widens them.
    Returns new (nodes, tris)."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    tris = np.array(tris, np.float32, copy=True)
    order = tris.view(np.int32)[:, 3].astype(np.int64)
    tri = V[F[order]]                                 # (T, 3, 3)
    t32 = tri.astype(np.float32)
    tris[:, 0:3], tris[:, 4:7], tris[:, 8:11] = t32[:, 0], t32[:, 1], t32[:, 2]
    lo_t, hi_t = tri.min(1), tri.max(1)
    nodes = np.array(nodes, np.float32, copy=True)
    iv = nodes.view(np.int32)
    lo, hi = np.zeros((len(nodes), 3)), np.zeros((len(nodes), 3))
    for k in range(len(nodes) - 1, -1, -1):
        a, n = int(iv[k, 3]), int(iv[k, 7])
        if n:
            lo[k], hi[k] = lo_t[a:a + n].min(0), hi_t[a:a + n].max(0)
        else:
            lo[k], hi[k] = np.minimum(lo[a], lo[a + 1]), np.maximum(hi[a], hi[a + 1])
    nodes[:, 0:3] = np.nextafter(lo.astype(np.float32), -np.inf)
    nodes[:, 4:7] = np.nextafter(hi.astype(np.float32), np.inf)
    return nodes, tris
