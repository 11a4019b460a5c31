"""The bake: known answers for position, frame, curvature, islands, seams and the jump band."""

import numpy as np
import pytest

from dropsim.geometry.atlas import bake
from conftest import baked

ALL = ["plane", "plane-two-islands", "cube", "sphere", "cylinder", "bunny", "icosphere"]


def _texel_uv_of(atlas, rows, cols):
    R = atlas.resolution
    return np.stack([(cols + 0.5) / R, (rows + 0.5) / R], -1)


@pytest.mark.parametrize("name", ALL)
def test_position_is_barycentric_interpolation(name):
    mesh, a = baked(name)
    rows, cols = np.nonzero(a.mask)
    f = a.tri[rows, cols]
    b = a.bary[rows, cols].astype(float)
    # barycentrics reproduce the texel centre for texels inside their triangle (decided here
    # in float64, independently of the kernel)
    t = mesh.uv_triangles[f]
    c = _texel_uv_of(a, rows, cols)
    e1, e2, d = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0], c - t[:, 0]
    den = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    l1 = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / den
    l2 = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / den
    inside = (l1 >= 1e-9) & (l2 >= 1e-9) & (1 - l1 - l2 >= 1e-9)
    assert inside.mean() > 0.8
    uv = np.einsum("nk,nkd->nd", b, mesh.uv_triangles[f])
    np.testing.assert_allclose(uv[inside], _texel_uv_of(a, rows, cols)[inside], atol=1e-5)
    # position texture = eq. (1) with the same barycentrics, and = an independent evaluation
    p = np.einsum("nk,nkd->nd", b, mesh.triangles[f])
    tol = 1e-5 * mesh.extent
    np.testing.assert_allclose(a.position[rows, cols], p, atol=tol)
    q = a.point_at(f[inside], _texel_uv_of(a, rows, cols)[inside])
    np.testing.assert_allclose(a.position[rows, cols][inside], q, atol=tol)
    # conservative texels (centre outside every triangle) sit on their triangle's boundary
    assert (b.min(axis=1) >= 0).all()


def test_conservative_raster_covers_half_texel_margin():
    mesh, a = baked("cube", 128)
    # every texel whose centre lies within half a texel of a face is claimed
    R = a.resolution
    for isl in range(6):
        f = np.flatnonzero(mesh.face_islands == isl)
        lo = mesh.uv_triangles[f].reshape(-1, 2).min(0) * R
        hi = mesh.uv_triangles[f].reshape(-1, 2).max(0) * R
        c = np.arange(R) + 0.5
        ci = (c >= lo[0] - 0.5) & (c <= hi[0] + 0.5)
        cj = (c >= lo[1] - 0.5) & (c <= hi[1] + 0.5)
        block = a.island[np.ix_(cj, ci)]
        assert (block == isl).all()
        # and nothing farther than half a texel
        cj2 = (c < lo[1] - 0.5 - 1e-6) | (c > hi[1] + 0.5 + 1e-6)
        assert not (a.island[np.ix_(cj2, ci)] == isl).any()


@pytest.mark.parametrize("name", ["sphere", "bunny", "cube", "plane-two-islands"])
def test_jacobian_matches_finite_differences(name):
    mesh, a = baked(name, 512)
    R = a.resolution
    t = a.tri
    c = t[1:-1, 1:-1]
    same = (c >= 0) & (t[1:-1, 2:] == c) & (t[1:-1, :-2] == c) & (t[2:, 1:-1] == c) & (t[:-2, 1:-1] == c)
    inner = (a.bary > 1e-3).all(-1)  # not a conservative texel clamped onto an edge
    same &= inner[1:-1, 1:-1] & inner[1:-1, 2:] & inner[1:-1, :-2] & inner[2:, 1:-1] & inner[:-2, 1:-1]
    jj, ii = np.nonzero(same)
    jj, ii = jj + 1, ii + 1
    assert len(jj) > 100
    P = a.position.astype(np.float64)
    du = (P[jj, ii + 1] - P[jj, ii - 1]) * R / 2
    dv = (P[jj + 1, ii] - P[jj - 1, ii]) * R / 2
    J = a.jacobian[t[jj, ii]]
    scale = np.linalg.norm(J, axis=1).max(axis=1, keepdims=True)
    np.testing.assert_allclose(du / scale, J[:, :, 0] / scale, atol=2e-3)
    np.testing.assert_allclose(dv / scale, J[:, :, 1] / scale, atol=2e-3)


def _kn(a, faces, d):
    """Normal curvature along 3D tangent directions d (normalised here) on faces."""
    fr = a.frame[faces]
    d = d - np.sum(d * fr[:, 2], axis=1, keepdims=True) * fr[:, 2]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    x = np.stack([np.sum(d * fr[:, 0], 1), np.sum(d * fr[:, 1], 1)], 1)
    return np.einsum("ni,nij,nj->n", x, a.shape[faces], x)


def test_curvature_sphere_is_one_over_r_in_every_direction(rng):
    r = 0.3
    mesh, a = baked("uv_sphere", 256, radius=r)
    F = len(mesh.faces)
    for _ in range(4):
        d = rng.normal(size=(F, 3))
        k = _kn(a, np.arange(F), d)
        np.testing.assert_allclose(k, 1 / r, rtol=0.05)
    _, ico = baked("icosphere", 256, radius=r)
    k = _kn(ico, np.arange(len(ico.faces)), rng.normal(size=(len(ico.faces), 3)))
    np.testing.assert_allclose(k, 1 / r, rtol=0.05)


def test_curvature_plane_is_zero(rng):
    mesh, a = baked("plane")
    assert np.abs(a.shape).max() < 1e-9
    _, c = baked("cube")  # flat faces stay flat: creases are not smoothed
    assert np.abs(c.shape).max() < 1e-9


def test_curvature_cylinder_around_and_along():
    r = 0.5
    mesh, a = baked("cylinder")
    F = len(mesh.faces)
    cen = mesh.triangles.mean(axis=1)
    around = np.stack([-cen[:, 2], np.zeros(F), cen[:, 0]], 1) * -1.0
    along = np.tile([0.0, 1.0, 0.0], (F, 1))
    np.testing.assert_allclose(_kn(a, np.arange(F), around), 1 / r, rtol=0.05)
    assert np.abs(_kn(a, np.arange(F), along)).max() < 0.05 / r


def test_islands_and_seams_of_builtins():
    expect = {"plane": (1, 0, 32), "plane-two-islands": (2, 8, 32), "cube": (6, 96, 0),
              "cylinder": (1, 16, 96), "sphere": (1, 158, 0)}
    for name, (isl, seams, borders) in expect.items():
        mesh, a = baked(name)
        s = mesh.summary()
        assert (s["islands"], s["seam_edges"], s["border_edges"]) == (isl, seams, borders), name
        assert a.n_islands == isl


def test_interior_edges_are_not_seams():
    # on the cube, an edge is a seam exactly when its two faces are not coplanar
    mesh, _ = baked("cube")
    e = mesh.edges
    h = np.flatnonzero(e.twin >= 0)
    f1, f2 = h // 3, e.twin[h] // 3
    coplanar = np.einsum("ij,ij->i", mesh.face_normals[f1], mesh.face_normals[f2]) > 0.999
    np.testing.assert_array_equal(e.uv_continuous[h], coplanar)
    # on the two-island plane, exactly the edges on the cut x = 0 are seams
    mesh, _ = baked("plane-two-islands")
    e = mesh.edges
    seam = np.flatnonzero((e.twin >= 0) & ~e.uv_continuous)
    xs = mesh.vertices[e.v[seam]][..., 0]
    assert np.abs(xs).max() < 1e-12 and len(seam) == 16


def test_open_borders_have_no_partner():
    mesh, a = baked("cylinder")
    ys = a.he_xyz[..., 1]
    open_ = a.he_twin < 0
    # exactly the rims y = 0 and y = height are open
    rim = (np.abs(ys) < 1e-12).all(1) | (np.abs(ys - 1.0) < 1e-12).all(1)
    np.testing.assert_array_equal(open_, rim)
    band = a.jump_edge >= 0
    on_open = band & open_[np.maximum(a.jump_edge, 0)]
    assert on_open.sum() > 0
    assert (a.jump_uv[on_open] == -1).all()
    assert (a.jump_uv[band & ~on_open] >= 0).all()


def _nearest_border_point(a, rows, cols):
    """Brute force: nearest point on a border half-edge of the texel's own island (uv)."""
    p = _texel_uv_of(a, rows, cols)
    isl = a.island[rows, cols]
    best = np.full(len(p), np.inf)
    h_best = np.zeros(len(p), dtype=int)
    t_best = np.zeros(len(p))
    for h in range(len(a.he_face)):
        sel = np.flatnonzero(isl == a.he_island[h])
        A, B = a.he_uv[h, 0], a.he_uv[h, 1]
        ab = B - A
        t = np.clip(((p[sel] - A) @ ab) / (ab @ ab), 0, 1)
        d = np.linalg.norm(p[sel] - (A + t[:, None] * ab), axis=1)
        better = d < best[sel]
        best[sel[better]], h_best[sel[better]], t_best[sel[better]] = d[better], h, t[better]
    return h_best, t_best, best


@pytest.mark.parametrize("name", ["bunny", "cube", "plane-two-islands", "sphere", "icosphere"])
def test_partner_is_the_same_3d_point_as_the_nearest_seam_point(name):
    mesh, a = baked(name)
    R = a.resolution
    sel = (a.jump_side > 0) & (a.jump_uv[..., 0] >= 0)
    rows, cols = np.nonzero(sel)
    h, t, d = _nearest_border_point(a, rows, cols)
    assert d.max() * R <= a.band + 1e-4
    q3 = a.he_xyz[h, 0] + t[:, None] * (a.he_xyz[h, 1] - a.he_xyz[h, 0])
    partner = a.jump_uv[rows, cols].astype(float)
    he = a.jump_edge[rows, cols]
    twin_face = a.he_face[a.he_twin[he]]
    size = np.maximum(a.texel_size()[a.he_face[he]], a.texel_size()[twin_face])
    # exact: the partner uv evaluated on the twin's triangle
    p3 = a.point_at(twin_face, partner)
    err = np.linalg.norm(p3 - q3, axis=1)
    assert (err <= size).all(), f"{(err > size).sum()} of {len(err)} texels off by > 1 texel"
    # as a shader would: nearest-texel lookup of the position texture at the partner uv; the
    # looked-up texel centre is up to half a texel diagonal from the partner point, so the bound
    # is one texel diagonal
    pr, pc = a.uv_to_texel(partner)
    on = a.mask[pr, pc]
    assert on.mean() > 0.9
    err2 = np.linalg.norm(a.position[pr, pc][on] - q3[on], axis=1)
    assert (err2 <= np.sqrt(2) * size[on]).all()


@pytest.mark.parametrize("name", ["cube", "bunny", "plane-two-islands", "sphere"])
def test_vector_carried_across_seam_keeps_length_and_angle_to_edge(name, rng):
    mesh, a = baked(name)
    h = np.flatnonzero(a.he_twin >= 0)
    fa, fb = a.he_face[h], a.he_face[a.he_twin[h]]
    fr = a.frame[fa]
    c = rng.normal(size=(len(h), 2))
    x = c[:, :1] * fr[:, 0] + c[:, 1:] * fr[:, 1]
    y = np.einsum("nij,nj->ni", a.he_rot[h], x)
    e = a.he_xyz[h, 1] - a.he_xyz[h, 0]
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    nx = np.linalg.norm(x, axis=1)
    np.testing.assert_allclose(np.linalg.norm(y, axis=1), nx, rtol=1e-4)
    np.testing.assert_allclose(np.sum(y * e, 1) / nx, np.sum(x * e, 1) / nx, atol=1e-4)
    # it lies in the partner's tangent plane, on the same side of the edge
    assert np.abs(np.sum(y * a.face_normals[fb], 1) / nx).max() < 1e-4
    # the uv map M takes a uv step to the partner's uv step of the same carried 3D vector
    duv = rng.normal(size=(len(h), 2)) * 1e-3
    lhs = np.einsum("nij,nj->ni", a.jacobian[fb], np.einsum("nij,nj->ni", a.he_map[h], duv))
    rhs = np.einsum("nij,nj->ni", a.he_rot[h], np.einsum("nij,nj->ni", a.jacobian[fa], duv))
    np.testing.assert_allclose(lhs, rhs, atol=1e-9 * (1 + np.abs(rhs).max()))


def test_outside_band_continues_onto_the_partner_island():
    # two-island plane: an overshoot of d beyond the cut lands d inside the other island
    mesh, a = baked("plane-two-islands")
    out = (a.jump_side < 0) & (a.jump_uv[..., 0] >= 0)
    rows, cols = np.nonzero(out)
    he = a.jump_edge[rows, cols]
    src = a.he_face[he]
    p_uv = _texel_uv_of(a, rows, cols)
    # the 3D point of the texel, extrapolated in its source triangle's plane
    p_src = a.point_at(src, p_uv)
    tw = a.he_face[a.he_twin[he]]
    p_dst = a.point_at(tw, a.jump_uv[rows, cols].astype(float))
    # corners excepted (the continuation is exact along the edge's span)
    t = np.einsum("nd,nd->n", p_uv - a.he_uv[he, 0], a.he_uv[he, 1] - a.he_uv[he, 0]) / np.sum(
        (a.he_uv[he, 1] - a.he_uv[he, 0]) ** 2, 1)
    mid = (t > 0) & (t < 1)
    assert mid.sum() > 100
    err = np.linalg.norm(p_src[mid] - p_dst[mid], axis=1)
    assert err.max() < 1e-5


def test_bake_is_deterministic_and_same_on_every_device(device):
    mesh, ref = baked("bunny")
    again = bake(mesh, 256, device=device)
    for k in ("tri", "island", "jump_edge", "jump_side"):
        np.testing.assert_array_equal(getattr(again, k), getattr(ref, k), err_msg=k)
    for k in ("bary", "position", "normal", "jump_uv"):
        np.testing.assert_allclose(getattr(again, k), getattr(ref, k), atol=1e-6, err_msg=k)
