"""Mesh loading (OBJ, PLY, STL, glTF/GLB), welding, unwrapping, and every bad-mesh message."""

import warnings

import numpy as np
import pytest
import trimesh

from dropsim import shapes
from dropsim.geometry.load import load_mesh
from dropsim.geometry.mesh import MeshError, MeshWarning, from_arrays


def _quad():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * 0.8 + 0.1
    return v, f, uv


def _write_obj(path, v, f, uv=None, fuv=None):
    lines = [f"v {x} {y} {z}" for x, y, z in v]
    if uv is not None:
        lines += [f"vt {a} {b}" for a, b in uv]
        lines += [f"f {a+1}/{p+1} {b+1}/{q+1} {c+1}/{r+1}" for (a, b, c), (p, q, r) in zip(f, fuv)]
    else:
        lines += [f"f {a+1} {b+1} {c+1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")


def test_obj_with_uvs_keeps_them_and_welds_seams(tmp_path):
    src = shapes.cube(n=2)
    p = tmp_path / "cube.obj"
    _write_obj(p, src.vertices, src.faces, src.uvs, src.face_uvs)
    m = load_mesh(p, scale=2.0)
    assert m.n_vertices == src.n_vertices and m.n_faces == src.n_faces
    assert m.n_islands == 6 and m.edges.n_seam == src.edges.n_seam
    np.testing.assert_allclose(m.extent, 2.0)
    # per-corner UVs unchanged
    np.testing.assert_allclose(m.uv_triangles, src.uv_triangles)


@pytest.mark.parametrize("ext", ["ply", "stl", "glb", "obj"])
def test_formats_without_uvs_are_unwrapped(tmp_path, ext):
    ico = trimesh.creation.icosphere(subdivisions=2)
    p = tmp_path / f"ico.{ext}"
    ico.export(p)
    with pytest.warns(MeshWarning, match="xatlas"):
        m = load_mesh(p, scale=0.5)
    assert m.n_faces == 320 and m.n_vertices == 162
    assert m.n_islands >= 2
    # the mapping back to the original vertices
    np.testing.assert_array_equal(m.vertices[m.uv_source[m.face_uvs]], m.vertices[m.faces])
    assert abs(m.extent - 1.0) < 1e-6


def test_gltf_with_uvs_and_transform(tmp_path):
    v, f, uv = _quad()
    tm = trimesh.Trimesh(v, f, visual=trimesh.visual.TextureVisuals(uv=uv), process=False)
    sc = trimesh.Scene()
    sc.add_geometry(tm, transform=trimesh.transformations.translation_matrix([0, 3, 0]))
    p = tmp_path / "quad.glb"
    sc.export(p)
    m = load_mesh(p)
    assert m.n_faces == 2 and m.n_islands == 1
    np.testing.assert_allclose(m.vertices[:, 1], 3.0)
    np.testing.assert_allclose(np.sort(m.uvs[:, 0]), np.sort(uv[:, 0]), atol=1e-6)


def test_unwrap_flag_replaces_uvs(tmp_path):
    src = shapes.plane(n=4)
    p = tmp_path / "plane.obj"
    _write_obj(p, src.vertices, src.faces, src.uvs, src.face_uvs)
    m = load_mesh(p, unwrap=True)
    assert not np.allclose(m.uv_triangles, src.uv_triangles)


def test_builtin_prefix():
    assert load_mesh("builtin:cube").n_islands == 6
    with pytest.raises(ValueError, match="did you mean 'cube'"):
        load_mesh("builtin:cub")


# ------------------------------------------------------------------ bad meshes
def test_nan_coordinates_refused():
    v, f, uv = _quad()
    v[2, 1] = np.nan
    with pytest.raises(MeshError, match="1 vertices have NaN or infinite"):
        from_arrays(v, f, uv, f)
    v[3, 0] = np.inf
    with pytest.raises(MeshError, match="2 vertices have NaN or infinite"):
        from_arrays(v, f, uv, f)


def test_degenerate_triangles_removed_with_warning():
    v, f, uv = _quad()
    f2 = np.vstack([f, [[0, 0, 1]], [[0, 1, 1]]])
    with pytest.warns(MeshWarning, match="removed 2 degenerate triangles"):
        m = from_arrays(v, f2, uv, f2)
    assert m.n_faces == 2


def test_zero_area_triangle_removed():
    v, f, uv = _quad()
    v = np.vstack([v, [[0.5, 0, 0]]])          # on the edge 0-1: collinear
    uv = np.vstack([uv, [[0.5, 0.1]]])
    f2 = np.vstack([f, [[0, 4, 1]]])
    with pytest.warns(MeshWarning, match="removed 1 degenerate"):
        m = from_arrays(v, f2, uv, f2, check_overlaps=False)
    assert m.n_faces == 2


def test_duplicate_triangles_removed_with_warning():
    v, f, uv = _quad()
    f2 = np.vstack([f, f[[0]], f[[1]][:, [1, 2, 0]]])
    with pytest.warns(MeshWarning, match="removed 2 duplicate triangles"):
        m = from_arrays(v, f2, uv, f2)
    assert m.n_faces == 2


def test_non_manifold_edges_refused():
    v, f, uv = _quad()
    v = np.vstack([v, [[0.5, 1, -0.5]], [[0.5, -1, -0.5]]])
    uv = np.vstack([uv, [[0.05, 0.05]], [[0.95, 0.95]]])
    f2 = np.vstack([f, [[0, 2, 4]], [[2, 0, 5]]])  # edge 0-2 now has four faces
    with pytest.raises(MeshError, match="1 non-manifold edges"):
        from_arrays(v, f2, None, None, unwrap=True)


def test_inconsistent_winding_refused():
    v, f, uv = _quad()
    f2 = f.copy()
    f2[1] = f2[1, ::-1]
    with pytest.raises(MeshError, match="opposite winding"):
        from_arrays(v, f2, uv, f2)


def test_uvs_outside_unit_square_rescaled():
    v, f, uv = _quad()
    with pytest.warns(MeshWarning, match="rescaled the whole atlas"):
        m = from_arrays(v, f, uv * 3 - 1, f)
    assert m.uvs.min() >= 0 and m.uvs.max() <= 1
    np.testing.assert_allclose(m.uvs, (uv * 3 - 1 - (uv * 3 - 1).min(0)) / (2.4))


def test_overlapping_uvs_refused_with_count():
    m = shapes.plane(n=4)
    fuv = m.face_uvs.copy()
    fuv[:4] = fuv[4:8]  # four triangles stacked on four others
    with pytest.raises(MeshError, match="8 triangles overlap"):
        from_arrays(m.vertices, m.faces, m.uvs, fuv)


def test_nan_uvs_refused():
    v, f, uv = _quad()
    uv[1, 0] = np.nan
    with pytest.raises(MeshError, match="UV coordinates are NaN"):
        from_arrays(v, f, uv, f)


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(MeshError, match="no such file.*builtin:bunny"):
        load_mesh(tmp_path / "nope.obj")
    p = tmp_path / "x.fbx"
    p.write_text("x")
    with pytest.raises(MeshError, match="unsupported file type '.fbx'"):
        load_mesh(p)
    p = tmp_path / "broken.obj"
    p.write_text("f 1 2 3\n")
    with pytest.raises(MeshError):
        load_mesh(p)


def test_clean_meshes_give_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in ["plane", "plane-two-islands", "cube", "sphere", "cylinder"]:
            shapes.builtin(name)


def test_corner_normals_respect_creases():
    c = shapes.cube(n=2)
    # every corner normal of a cube equals its face normal (90 degree creases are kept)
    np.testing.assert_allclose(c.corner_normals, np.repeat(c.face_normals[:, None], 3, 1), atol=1e-12)
    s = shapes.uv_sphere(radius=2.0)
    # a sphere's vertex normals point along the position
    p = s.triangles / 2.0
    assert np.abs(np.sum(s.corner_normals * p, -1) - 1).max() < 2e-3


@pytest.mark.slow
def test_xatlas_that_hangs_is_retried_then_refused(tmp_path, monkeypatch):
    """xatlas runs in a forked child with a time limit: a hang is killed and tried again, and
    a second hang is a MeshError, never a hung caller."""
    import time

    from dropsim.geometry import mesh as M

    real = M._xatlas
    flag = tmp_path / "hung-once"

    def first_hangs(v, f, padding, resolution):
        if not flag.exists():
            flag.write_text("x")
            time.sleep(60)
        return real(v, f, padding, resolution)

    m = shapes.builtin("cube")
    monkeypatch.setattr(M, "XATLAS_SECONDS", 1.0)
    monkeypatch.setattr(M, "_xatlas", first_hangs)
    t0 = time.perf_counter()
    uvs, fuv, src = M.unwrap(m.vertices, m.faces)
    assert flag.exists() and len(fuv) == len(m.faces) and time.perf_counter() - t0 < 20
    monkeypatch.setattr(M, "_xatlas", lambda *a: time.sleep(60))
    with pytest.raises(M.MeshError, match="did not finish"):
        M.unwrap(m.vertices, m.faces)
    # a tiny mesh (a micrometre across) unwraps like the same mesh at a metre
    monkeypatch.setattr(M, "_xatlas", real)
    small = M.unwrap(m.vertices * 1e-6, m.faces)
    big = M.unwrap(m.vertices, m.faces)
    np.testing.assert_allclose(small[0], big[0], atol=1e-4)


def test_the_bunny_is_unwrapped_once_and_read_back_from_the_cache(tmp_path, monkeypatch):
    """The built-in bunny is kept, unwrapped, in the bake cache: the second call reads it back
    (the same arrays, so the same bake key), and a cache file that is truncated, foreign or
    inconsistent is made again, never trusted; a cache folder that cannot be written is no
    error."""
    from dropsim.geometry.atlas import bake_key

    monkeypatch.setenv("DROPSIM_CACHE", str(tmp_path / "cache"))
    a = shapes.bunny()
    (cached,) = (tmp_path / "cache").glob("bunny-mesh-*.npz")
    b = shapes.bunny()
    for k in ("vertices", "faces", "uvs", "face_uvs", "uv_source"):
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and np.array_equal(x, y), k
    assert (a.name, a.source, a.crease_angle) == (b.name, b.source, b.crease_angle)
    assert bake_key(a, 256, 4, 0.5) == bake_key(b, 256, 4, 0.5)
    from dropsim.geometry.shapes import _bunny_cache

    data = b"the file's bytes"
    keys = {_bunny_cache(data, 1.0, 4, "bunny"), _bunny_cache(data, 2.0, 4, "bunny"),
            _bunny_cache(data, 1.0, 2, "bunny"), _bunny_cache(data + b" ", 1.0, 4, "bunny")}
    assert len(keys) == 4                                   # keyed by bytes and settings
    good = cached.read_bytes()
    bad_faces = dict(np.load(cached))
    bad_faces["faces"] = bad_faces["faces"] + len(a.vertices)          # out of range
    for broken in (good[:len(good) // 2], None):
        if broken is None:
            np.savez(cached, **bad_faces)
        else:
            cached.write_bytes(broken)
        c = shapes.bunny()
        assert np.array_equal(c.faces, a.faces) and np.array_equal(c.uvs, a.uvs)
        with np.load(cached) as z:                                    # made again
            assert np.array_equal(z["faces"], a.faces)
    monkeypatch.setenv("DROPSIM_CACHE", str(tmp_path / "file"))
    (tmp_path / "file").write_text("a file where the cache folder should be")
    assert np.array_equal(shapes.bunny().faces, a.faces)
