"""BVH queries on a body's mesh (``wp.Mesh``): closest surface points."""

from __future__ import annotations

import numpy as np

from ..backend import warp

wp = warp()

__all__ = ["mesh_bvh", "closest_points", "ray_hits"]


def mesh_bvh(atlas, device):
    """A ``wp.Mesh`` (BVH) of the atlas's triangles in object space."""
    return wp.Mesh(points=wp.array(atlas.vertices.astype(np.float32), dtype=wp.vec3,
                                   device=device),
                   indices=wp.array(atlas.faces.reshape(-1).astype(np.int32), dtype=wp.int32,
                                    device=device))


@wp.kernel
def closest_kernel(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), face: wp.array(dtype=wp.int32),
                   bary: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    q = wp.mesh_query_point_no_sign(mesh, pts[i], 1.0e10)
    face[i] = q.face
    bary[i] = wp.vec3(q.u, q.v, 1.0 - q.u - q.v)


def closest_points(bvh, pts: np.ndarray, device):
    """(faces, barycentrics) of the surface points closest to object-space points."""
    n = len(pts)
    face = wp.zeros(n, dtype=wp.int32, device=device)
    bary = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(closest_kernel, dim=n, inputs=[bvh.id, wp.array(pts.astype(np.float32),
                                                              dtype=wp.vec3, device=device)],
              outputs=[face, bary], device=device)
    return face.numpy().astype(np.int64), bary.numpy().astype(float)


@wp.kernel
def ray_kernel(mesh: wp.uint64, origin: wp.array(dtype=wp.vec3), direction: wp.array(dtype=wp.vec3),
               max_t: wp.array(dtype=float), hit_t: wp.array(dtype=float)):
    i = wp.tid()
    q = wp.mesh_query_ray(mesh, origin[i], direction[i], max_t[i])
    if q.result:
        hit_t[i] = q.t
    else:
        hit_t[i] = -1.0


def ray_hits(bvh, origins: np.ndarray, directions: np.ndarray, max_t: np.ndarray, device):
    """Distance along each object-space ray (unit ``directions``) to its first hit, -1 for a
    miss within ``max_t``."""
    n = len(origins)
    out = wp.zeros(n, dtype=float, device=device)
    wp.launch(ray_kernel, dim=n, inputs=[
        bvh.id, wp.array(origins.astype(np.float32), dtype=wp.vec3, device=device),
        wp.array(directions.astype(np.float32), dtype=wp.vec3, device=device),
        wp.array(np.asarray(max_t, np.float32), dtype=float, device=device)],
        outputs=[out], device=device)
    return out.numpy().astype(float)
