"""Built-in test meshes, made procedurally (and the bundled Stanford bunny and MediaPipe's
canonical face).

Each has a known answer somewhere in the tests: a plane with one island; the same plane cut in
two islands placed rotated and mirrored in the atlas; a cube with six islands; a UV sphere; an
icosphere unwrapped by xatlas; a cylinder open at both ends (true borders); a car's curved
windshield. All in metres,
+Y up, outward normals.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from .mesh import Mesh, from_arrays

__all__ = ["plane", "plane_two_islands", "cube", "uv_sphere", "icosphere", "cylinder", "bunny",
           "windshield", "face", "face_landmark", "FACE_LANDMARKS",
           "builtin", "builtin_names", "BUNNY_SCALE"]

#: the bundled bunny is about 10 units across; this makes it about 20 cm
BUNNY_SCALE = 0.02


def _grid(n_u: int, n_v: int):
    """Faces of an (n_u + 1) x (n_v + 1) vertex grid (index = j * (n_u + 1) + i), CCW in (i, j)."""
    i, j = np.meshgrid(np.arange(n_u), np.arange(n_v))
    a = (j * (n_u + 1) + i).reshape(-1)
    b, c, d = a + 1, a + n_u + 2, a + n_u + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _patches(patches, name):
    """Concatenate (positions, uvs, faces) patches with split vertices and weld them."""
    P, U, Fc, off = [], [], [], 0
    for pos, uv, f in patches:
        P.append(pos)
        U.append(uv)
        Fc.append(f + off)
        off += len(pos)
    f = np.concatenate(Fc)
    return from_arrays(np.concatenate(P), f, np.concatenate(U), f, name=name, source=f"builtin:{name}")


def plane(size: float = 1.0, n: int = 8, name: str = "plane") -> Mesh:
    """Square of side ``size`` in the XZ plane (normal +Y), one island filling the atlas.

    u = x / size + 1/2, v = 1/2 - z / size.
    """
    k = np.arange(n + 1)
    s = k / n - 0.5
    x, z = np.meshgrid(s * size, -s * size)
    pos = np.stack([x, np.zeros_like(x), z], -1).reshape(-1, 3)
    uu, vv = np.meshgrid(k / n, k / n)
    uv = np.stack([uu, vv], -1).reshape(-1, 2)
    return _patches([(pos, uv, _grid(n, n))], name)


def plane_two_islands(size: float = 1.0, n: int = 8, name: str = "plane-two-islands") -> Mesh:
    """The :func:`plane`, cut along x = 0 into two islands: the x < 0 half rotated by 90 degrees
    in the atlas (top), the x > 0 half mirrored (bottom). Same 3D surface as :func:`plane`."""
    if n % 2:
        raise ValueError("n must be even so that the cut runs along grid lines")
    h = n // 2
    kz = np.arange(n + 1)
    kx = np.arange(h + 1)
    patches = []
    for half in (0, 1):
        xi = kx + half * h                         # integer lattice, shared at the cut
        X, Z = np.meshgrid((xi / n - 0.5) * size, -(kz / n - 0.5) * size)
        pos = np.stack([X, np.zeros_like(X), Z], -1).reshape(-1, 3)
        s, t = np.meshgrid(kx / h, kz / n)         # s across the half, t along z (downwards)
        if half == 0:   # rotated by 90 degrees: u follows -z, v follows -x
            uv = np.stack([0.06 + 0.88 * t, 0.96 - 0.44 * s], -1)
        else:           # mirrored: u follows -z, v follows +x
            uv = np.stack([0.06 + 0.88 * t, 0.04 + 0.44 * s], -1)
        patches.append((pos, uv.reshape(-1, 2), _grid(h, n)))
    return _patches(patches, name)


def cube(size: float = 1.0, n: int = 8, name: str = "cube") -> Mesh:
    """Axis-aligned cube of side ``size`` centred at the origin; each face is its own island,
    laid out in a 3 x 2 grid of the atlas."""
    faces = [  # (normal axis, sign, u axis, v axis) with u x v = outward normal
        (0, +1, (2, -1), (1, +1)), (0, -1, (2, +1), (1, +1)),
        (1, +1, (0, +1), (2, -1)), (1, -1, (0, +1), (2, +1)),
        (2, +1, (0, +1), (1, +1)), (2, -1, (0, -1), (1, +1)),
    ]
    k = np.arange(n + 1)
    patches = []
    for idx, (ax, sg, (ua, us), (va, vs)) in enumerate(faces):
        a, b = np.meshgrid(k, k)
        lat = np.zeros(a.shape + (3,), dtype=np.int64)
        lat[..., ax] = n if sg > 0 else 0
        lat[..., ua] = a if us > 0 else n - a
        lat[..., va] = b if vs > 0 else n - b
        pos = (lat / n - 0.5) * size
        cu, cv = idx % 3, idx // 3
        uv = np.stack([(cu + 0.05 + 0.9 * a / n) / 3, (cv + 0.05 + 0.9 * b / n) / 2], -1)
        patches.append((pos.reshape(-1, 3), uv.reshape(-1, 2), _grid(n, n)))
    return _patches(patches, name)


def uv_sphere(radius: float = 1.0, n_lat: int = 32, n_lon: int = 64, name: str = "sphere") -> Mesh:
    """Latitude-longitude sphere: one island, a seam along longitude 0 and fans at the poles."""
    th = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    ph = np.arange(n_lon) * 2 * np.pi / n_lon
    T, P = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(T) * np.cos(P), np.cos(T), -np.sin(T) * np.sin(P)], -1).reshape(-1, 3)
    verts = np.concatenate([[[0, 1, 0]], ring, [[0, -1, 0]]]) * radius
    top, bot = 0, len(verts) - 1

    def vid(i, j):  # ring i (0 .. n_lat - 2), column j (wraps)
        return 1 + i * n_lon + (j % n_lon)

    # UV vertices: grid of (n_lat - 1) rings x (n_lon + 1) columns, plus one per pole column
    uu, vv = np.meshgrid(np.arange(n_lon + 1) / n_lon, 1 - np.arange(1, n_lat) / n_lat)
    uv_grid = np.stack([uu, vv], -1).reshape(-1, 2)
    pole_u = (np.arange(n_lon) + 0.5) / n_lon
    uvs = np.concatenate([uv_grid, np.stack([pole_u, np.ones(n_lon)], 1),
                          np.stack([pole_u, np.zeros(n_lon)], 1)])
    n_grid = len(uv_grid)

    def uid(i, j):
        return i * (n_lon + 1) + j

    F, FU = [], []
    j = np.arange(n_lon)
    F.append(np.stack([np.full(n_lon, top), vid(0, j), vid(0, j + 1)], 1))
    FU.append(np.stack([n_grid + j, uid(0, j), uid(0, j + 1)], 1))
    for i in range(n_lat - 2):
        a, b, c, d = vid(i, j), vid(i, j + 1), vid(i + 1, j + 1), vid(i + 1, j)
        ua, ub, uc, ud = uid(i, j), uid(i, j + 1), uid(i + 1, j + 1), uid(i + 1, j)
        F += [np.stack([a, d, c], 1), np.stack([a, c, b], 1)]
        FU += [np.stack([ua, ud, uc], 1), np.stack([ua, uc, ub], 1)]
    last = n_lat - 2
    F.append(np.stack([vid(last, j), np.full(n_lon, bot), vid(last, j + 1)], 1))
    FU.append(np.stack([uid(last, j), n_grid + n_lon + j, uid(last, j + 1)], 1))
    return from_arrays(verts, np.concatenate(F), uvs, np.concatenate(FU), name=name,
                       source=f"builtin:{name}")


def icosphere(radius: float = 1.0, subdivisions: int = 3, name: str = "icosphere") -> Mesh:
    """Subdivided icosahedron projected on a sphere, unwrapped into a discontinuous atlas by xatlas."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return from_arrays(ico.vertices, ico.faces, name=name, unwrap=True, source=f"builtin:{name}")


def cylinder(radius: float = 0.5, height: float = 1.0, n_around: int = 48, n_up: int = 16,
             name: str = "cylinder") -> Mesh:
    """Tube along +Y from y = 0 to ``height``, open at both ends (true borders); one island with
    a seam at angle 0. u = angle / 2 pi, v = y / height."""
    ka, ku = np.arange(n_around + 1), np.arange(n_up + 1)
    A, Y = np.meshgrid(ka % n_around * (2 * np.pi / n_around), ku / n_up * height)
    pos = np.stack([radius * np.cos(A), Y, -radius * np.sin(A)], -1).reshape(-1, 3)
    uu, vv = np.meshgrid(ka / n_around, ku / n_up)
    uv = np.stack([uu, vv], -1).reshape(-1, 2)
    return _patches([(pos, uv, _grid(n_around, n_up))], name)


def windshield(width: float = 1.6, top_width: float = 1.35, height: float = 0.85,
               radius_across: float = 2.2, radius_up: float = 7.0, n: int = 24,
               name: str = "windshield") -> Mesh:
    """A car's windshield: a trapezoid of glass ``width`` m wide at the bottom (z = -height/2)
    and ``top_width`` at the top (z = +height/2), ``height`` m along its slope, curved back
    towards its edges (radii of curvature ``radius_across`` and ``radius_up``, m), outward
    normal +Y at its middle; one island, u across (0 left, 1 right) and v up the glass.
    Placed raked in a scene (``rotate = [-30, 0, 0]`` leans it 60 degrees from upright, its
    top towards +z)."""
    k = np.arange(n + 1) / n
    uu, vv = np.meshgrid(k, k)
    z = (vv - 0.5) * height
    half = 0.5 * (width + (top_width - width) * vv)
    x = (uu - 0.5) * 2.0 * half
    y = -x * x / (2.0 * radius_across) - z * z / (2.0 * radius_up)
    pos = np.stack([x, y, z], -1).reshape(-1, 3)
    uv = np.stack([uu, vv], -1).reshape(-1, 2)
    # (v up the glass is +z; _grid's faces turn counter-clockwise in (u, v), so flip them to
    # keep the normal outward, +Y)
    f = _grid(n, n)[:, ::-1]
    return _patches([(pos, uv, f)], name)


def bunny(scale: float = BUNNY_SCALE, unwrap_padding: int = 4, name: str = "bunny") -> Mesh:
    """The Stanford bunny (3,674 triangles), in metres, with an xatlas atlas (no UVs in the file).

    The unwrapped mesh is kept in the bake cache (:func:`~dropsim.geometry.atlas.cache_dir`),
    keyed by the file's bytes, the settings and xatlas's version: later calls read it back
    instead of loading the file with trimesh and unwrapping it again (1.5 to 2 s of every
    command that used the bunny)."""
    data = (resources.files("dropsim") / "data" / "bunny.obj").read_bytes()
    path = _bunny_cache(data, scale, unwrap_padding, name)
    m = _read_mesh_cache(path, name, "builtin:bunny") if path is not None else None
    if m is not None:
        return m
    import trimesh

    with resources.as_file(resources.files("dropsim") / "data" / "bunny.obj") as p:
        tm = trimesh.load(str(p), process=False, force="mesh")
    m = from_arrays(tm.vertices, tm.faces, name=name, scale=scale, unwrap=True,
                    padding=unwrap_padding, source="builtin:bunny")
    if path is not None:
        _write_mesh_cache(path, m)
    return m


def _bunny_cache(data: bytes, scale, padding, name):
    import hashlib
    from importlib import metadata

    from .atlas import cache_dir

    try:
        xa = metadata.version("xatlas")
    except metadata.PackageNotFoundError:           # pragma: no cover
        return None
    key = hashlib.sha256(data + repr((float(scale), int(padding), name, xa, 1)).encode())
    return cache_dir() / f"{name}-mesh-{key.hexdigest()[:16]}.npz"


def _read_mesh_cache(path, name, source):
    """The cached mesh at ``path``, or None when it is missing or not a whole, consistent one."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            v, f = z["vertices"].astype(np.float64), z["faces"].astype(np.int64)
            uv, fu = z["uvs"].astype(np.float64), z["face_uvs"].astype(np.int64)
            src, crease = z["uv_source"].astype(np.int64), float(z["crease_angle"])
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None
    ok = (v.ndim == 2 and v.shape[1:] == (3,) and f.ndim == 2 and f.shape[1:] == (3,)
          and uv.ndim == 2 and uv.shape[1:] == (2,) and fu.shape == f.shape
          and src.shape == (len(uv),) and len(f) > 0 and np.isfinite(v).all()
          and np.isfinite(uv).all() and 0 <= f.min() and f.max() < len(v)
          and 0 <= fu.min() and fu.max() < len(uv) and (len(src) == 0 or (
              0 <= src.min() and src.max() < len(v))))
    if not ok:
        return None
    return Mesh(v, f, uv, fu, src, name=name, crease_angle=crease, source=source)


def _write_mesh_cache(path, m: Mesh):
    """Keep ``m`` at ``path`` (temporary file, then rename); a cache that cannot be written is
    left alone (the mesh is made again next time)."""
    import os
    import tempfile

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, vertices=m.vertices, faces=m.faces, uvs=m.uvs,
                         face_uvs=m.face_uvs, uv_source=m.uv_source,
                         crease_angle=np.float64(m.crease_angle))
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        pass


#: the canonical face is in centimetres
FACE_SCALE = 0.01


def face(scale: float = FACE_SCALE, name: str = "face") -> Mesh:
    """MediaPipe's canonical face model (468 vertices, 898 triangles, its own UVs; an open
    surface with holes at the eyes and the mouth), in metres: about 15.5 cm across, +y up, +z
    out of the face, the tip of the nose at z = 7.6 cm. From Google MediaPipe
    (``mediapipe/modules/face_geometry/data/``), Apache License 2.0 (``data/LICENSE-mediapipe-
    apache-2.0.txt``)."""
    text = (resources.files("dropsim") / "data" / "canonical_face_model.obj").read_text()
    v, vt, f, ft = [], [], [], []
    for line in text.splitlines():
        s = line.split()
        if not s:
            continue
        if s[0] == "v":
            v.append([float(x) for x in s[1:4]])
        elif s[0] == "vt":
            vt.append([float(x) for x in s[1:3]])
        elif s[0] == "f":
            f.append([int(c.split("/")[0]) - 1 for c in s[1:]])
            ft.append([int(c.split("/")[1]) - 1 for c in s[1:]])
    return from_arrays(np.array(v), np.array(f), np.array(vt), np.array(ft), name=name,
                       scale=scale, source="builtin:face")


#: MediaPipe face-mesh landmarks (vertex indices of the canonical face): the inner corners of
#: the eyes (the subject's right, then left) and the middle of the forehead
FACE_LANDMARKS = {"right_eye_inner": 133, "left_eye_inner": 362, "forehead": 151,
                  "forehead_top": 10, "nose_tip": 4, "chin": 152}


def face_landmark(name: str, scale: float = FACE_SCALE) -> np.ndarray:
    """Object-space point (m) of a landmark of :func:`face` (see :data:`FACE_LANDMARKS`)."""
    text = (resources.files("dropsim") / "data" / "canonical_face_model.obj").read_text()
    rows = [line.split()[1:4] for line in text.splitlines() if line.startswith("v ")]
    return np.array(rows[FACE_LANDMARKS[name]], float) * scale


_BUILTINS = {
    "plane": plane, "plane-two-islands": plane_two_islands, "cube": cube, "sphere": uv_sphere,
    "icosphere": icosphere, "cylinder": cylinder, "bunny": bunny, "windshield": windshield,
    "face": face,
}


def builtin_names() -> list[str]:
    return list(_BUILTINS)


def builtin(name: str) -> Mesh:
    """A built-in mesh by name (see :func:`builtin_names`)."""
    try:
        return _BUILTINS[name]()
    except KeyError:
        import difflib

        near = difflib.get_close_matches(name, _BUILTINS, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else "."
        raise ValueError(f"unknown built-in mesh {name!r}{hint} Choose from: "
                         f"{', '.join(_BUILTINS)}.") from None

