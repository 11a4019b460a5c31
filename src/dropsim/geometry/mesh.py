"""Triangle meshes with a UV atlas: validation, repair, unwrapping, subdivision (files are
read by :mod:`dropsim.geometry.load`).

A :class:`Mesh` keeps two index buffers over the same faces, as OBJ does:

* ``faces`` (F, 3) index ``vertices`` (V, 3): the 3D topology, one vertex per position, so
  that two faces that meet in space share an edge even when their UVs do not.
* ``face_uvs`` (F, 3) index ``uvs`` (U, 2): the texture topology, split at UV seams.

Files that store split vertices (an OBJ with ``vt``, a glTF primitive) are welded by exact
position on load, so that seams become edges whose two sides have different UVs.

Derived quantities (face normals, crease-aware corner normals, edges, UV islands) are computed
once and cached on the instance, as trimesh does.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Mesh",
    "MeshError",
    "MeshWarning",
    "from_arrays",
    "unwrap",
    "subdivide",
    "warn",
]


class MeshError(ValueError):
    """A mesh that cannot be used. The message names the problem, the count and the fix."""


class MeshWarning(UserWarning):
    """A mesh problem that was repaired; the message says what was done."""


@dataclass(eq=False)
class Mesh:
    """A validated triangle mesh with a UV atlas, in metres.

    Attributes
    ----------
    vertices : (V, 3) float64
        Object-space positions in metres, one per distinct position.
    faces : (F, 3) int64
        Counter-clockwise (outward normal) triangles into ``vertices``.
    uvs : (U, 2) float64
        Texture coordinates in [0, 1]; v points up (OBJ / OpenGL convention).
    face_uvs : (F, 3) int64
        Per-corner indices into ``uvs``.
    uv_source : (U,) int64
        For every UV vertex, the index in ``vertices`` it belongs to (the mapping back to the
        original vertices when the atlas was made by xatlas).
    name : str
        A label used in file names and messages.
    crease_angle : float
        Degrees. Vertex normals are averaged only over faces whose normals differ by less than
        this, so a cube keeps flat faces and a sphere is smooth.
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    face_uvs: np.ndarray
    uv_source: np.ndarray
    name: str = "mesh"
    crease_angle: float = 60.0
    source: str = ""
    _cache: dict = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------------ basics
    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def extent(self) -> float:
        """Largest side of the axis-aligned bounding box, metres."""
        return float(np.ptp(self.vertices, axis=0).max())

    def _cached(self, key, fn):
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    @property
    def triangles(self) -> np.ndarray:
        """(F, 3, 3) float64 corner positions."""
        return self._cached("triangles", lambda: self.vertices[self.faces])

    @property
    def uv_triangles(self) -> np.ndarray:
        """(F, 3, 2) float64 corner UVs."""
        return self._cached("uv_triangles", lambda: self.uvs[self.face_uvs])

    @property
    def face_normals(self) -> np.ndarray:
        """(F, 3) unit normals from the winding (right-hand rule)."""

        def make():
            t = self.triangles
            n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
            return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

        return self._cached("face_normals", make)

    @property
    def face_areas(self) -> np.ndarray:
        """(F,) triangle areas in square metres."""
        return triangle_areas(self.triangles)

    @property
    def uv_areas(self) -> np.ndarray:
        """(F,) signed UV areas (negative for mirrored triangles)."""
        return signed_uv_areas(self.uv_triangles)

    @property
    def corner_normals(self) -> np.ndarray:
        """(F, 3, 3) unit normals per face corner, angle-weighted within the crease angle."""
        return self._cached("corner_normals", lambda: corner_normals(self.faces, self.triangles,
                                                                     self.face_normals,
                                                                     self.crease_angle))

    def moved(self, vertices) -> "Mesh":
        """The same mesh with its vertices at ``vertices`` (V, 3): triangles, UVs and what
        depends on them alone (the edge table, the islands) shared, the rest made anew."""
        keep = {k: v for k, v in self._cache.items()
                if k in ("edges", "face_islands", "uv_triangles")}
        return Mesh(vertices=np.asarray(vertices, np.float64), faces=self.faces, uvs=self.uvs,
                    face_uvs=self.face_uvs, uv_source=self.uv_source, name=self.name,
                    crease_angle=self.crease_angle, source=self.source, _cache=keep)

    @property
    def edges(self) -> "EdgeTable":
        """Half-edge classification (interior, seam, border) and twins."""
        return self._cached("edges", lambda: edge_table(self))

    @property
    def face_islands(self) -> np.ndarray:
        """(F,) int32 UV island id of every face (connected through UV-continuous edges)."""
        return self._cached("face_islands", lambda: _islands(self))

    @property
    def n_islands(self) -> int:
        return int(self.face_islands.max()) + 1 if self.n_faces else 0

    def content_hash(self) -> str:
        """SHA-256 of the arrays that define the mesh (used to key the bake cache)."""
        h = hashlib.sha256()
        for a in (self.vertices, self.faces, self.uvs, self.face_uvs):
            a = np.ascontiguousarray(a)
            h.update(str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())
        h.update(repr(float(self.crease_angle)).encode())
        return h.hexdigest()

    def summary(self) -> dict:
        e = self.edges
        return {
            "name": self.name,
            "vertices": self.n_vertices,
            "faces": self.n_faces,
            "uv_vertices": int(self.uvs.shape[0]),
            "islands": self.n_islands,
            "seam_edges": int(e.n_seam),
            "border_edges": int(e.n_open),
            "extent_m": self.extent,
            "area_m2": float(self.face_areas.sum()),
        }


# ---------------------------------------------------------------------- derived data
def corner_angles(tris):
    """(F, 3) interior angle of every triangle corner, radians."""
    ang = np.empty(tris.shape[:2])
    for c in range(3):
        a = tris[:, (c + 1) % 3] - tris[:, c]
        b = tris[:, (c + 2) % 3] - tris[:, c]
        cosang = np.einsum("ij,ij->i", a, b) / np.maximum(
            np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
        ang[:, c] = np.arccos(np.clip(cosang, -1.0, 1.0))
    return ang


def corner_average(faces, fn, crease_deg, values, weights):
    """Per corner, the weighted sum of a per-face quantity over the faces around its vertex
    whose normals are within ``crease_deg`` of the corner's own face normal.

    ``values`` (F, ...) per face; ``weights`` (F, 3) per face corner (the weight a face gets at
    that corner's vertex). Returns (F, 3, ...) sums (not normalised).
    """
    F = faces.shape[0]
    vert = faces.reshape(-1)
    face = np.repeat(np.arange(F), 3)
    weight = np.asarray(weights, dtype=float).reshape(-1)
    order = np.argsort(vert, kind="stable")
    vs, fs, ws = vert[order], face[order], weight[order]
    starts = np.flatnonzero(np.r_[True, vs[1:] != vs[:-1]])
    counts = np.diff(np.r_[starts, vs.size])
    # all ordered pairs (i, j) of corners around the same vertex
    rep = np.repeat(counts, counts)
    i_idx = np.repeat(np.arange(vs.size), rep)
    grp_start = np.repeat(np.repeat(starts, counts), rep)
    offs = np.arange(i_idx.size) - np.repeat(np.cumsum(rep) - rep, rep)
    j_idx = grp_start + offs
    fi, fj = fs[i_idx], fs[j_idx]
    keep = np.einsum("ij,ij->i", fn[fi], fn[fj]) >= np.cos(np.radians(crease_deg)) - 1e-12
    vals = np.asarray(values)
    tail = vals.shape[1:]
    acc = np.zeros((vs.size,) + tail)
    w = ws[j_idx[keep]].reshape((-1,) + (1,) * len(tail))
    np.add.at(acc, i_idx[keep], vals[fj[keep]] * w)
    out = np.empty((F * 3,) + tail)
    out[order] = acc
    return out.reshape((F, 3) + tail)


def corner_normals(faces, tris, fn, crease_deg):
    """Angle-weighted vertex normals per corner, averaged only across faces within the crease."""
    out = corner_average(faces, fn, crease_deg, fn, corner_angles(tris))
    nrm = np.linalg.norm(out, axis=2, keepdims=True)
    bad = nrm[..., 0] < 1e-12
    out = out / np.maximum(nrm, 1e-300)
    if bad.any():  # isolated sliver: fall back to the face normal
        out[bad] = np.repeat(fn[:, None, :], 3, axis=1)[bad]
    return out


@dataclass
class EdgeTable:
    """Half-edges of a mesh, one per (face, corner c) for the edge corner c -> c+1.

    Attributes
    ----------
    v : (F*3, 2) int64   3D vertex ids of the half-edge, in face order.
    twin : (F*3,) int64  half-edge on the other face of the same 3D edge, -1 on an open border.
    uv_continuous : (F*3,) bool  twin exists and both ends have the same UVs on both sides.
    n_seam, n_open, n_nonmanifold : counts of undirected seam, open-border, non-manifold edges.
    inconsistent : int   edges whose two faces traverse them in the same direction.
    """

    v: np.ndarray
    twin: np.ndarray
    uv_continuous: np.ndarray
    n_seam: int
    n_open: int
    n_nonmanifold: int
    inconsistent: int

    @property
    def border(self) -> np.ndarray:
        """(F*3,) bool: half-edges on an island border (a seam or an open border)."""
        return ~self.uv_continuous


def edge_table(mesh: Mesh, uv_tol: float = 1e-9) -> EdgeTable:
    faces, fuv, uvs = mesh.faces, mesh.face_uvs, mesh.uvs
    F = faces.shape[0]
    a = faces.reshape(-1)
    b = faces[:, [1, 2, 0]].reshape(-1)
    ua = fuv.reshape(-1)
    ub = fuv[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo.astype(np.int64) * (int(mesh.vertices.shape[0]) + 1) + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    counts = np.diff(np.r_[starts, ks.size])
    twin = np.full(F * 3, -1, dtype=np.int64)
    pair_starts = starts[counts == 2]
    h1, h2 = order[pair_starts], order[pair_starts + 1]
    twin[h1], twin[h2] = h2, h1
    n_nonmanifold = int((counts > 2).sum())
    inconsistent = int((a[h1] == a[h2]).sum())
    # uv of vertex a and b, as seen from each side
    same_dir = a[h1] == a[h2]
    ua2 = np.where(same_dir, ua[h2], ub[h2])  # uv id on side 2 of side-1's vertex a
    ub2 = np.where(same_dir, ub[h2], ua[h2])
    cont = (np.abs(uvs[ua[h1]] - uvs[ua2]).max(axis=1) <= uv_tol) & (
        np.abs(uvs[ub[h1]] - uvs[ub2]).max(axis=1) <= uv_tol)
    uv_cont = np.zeros(F * 3, dtype=bool)
    uv_cont[h1[cont]] = True
    uv_cont[h2[cont]] = True
    return EdgeTable(
        v=np.stack([a, b], axis=1), twin=twin, uv_continuous=uv_cont,
        n_seam=int((~cont).sum()), n_open=int((counts == 1).sum()),
        n_nonmanifold=n_nonmanifold, inconsistent=inconsistent)


def _islands(mesh: Mesh) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = mesh.edges
    h = np.flatnonzero(e.uv_continuous)
    fa, fb = h // 3, e.twin[h] // 3
    F = mesh.n_faces
    g = coo_matrix((np.ones(h.size), (fa, fb)), shape=(F, F))
    n, labels = connected_components(g, directed=False)
    # number islands by their first face so the labelling is stable
    first = np.full(n, F, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(F))
    rank = np.empty(n, dtype=np.int64)
    rank[np.argsort(first)] = np.arange(n)
    return rank[labels].astype(np.int32)


# ---------------------------------------------------------------------- unwrapping
def _xatlas(v, faces, padding, resolution):
    import xatlas

    atlas = xatlas.Atlas()
    atlas.add_mesh(np.ascontiguousarray(v, dtype=np.float32),
                   np.ascontiguousarray(faces, dtype=np.uint32))
    po = xatlas.PackOptions()
    po.padding = int(padding)
    po.resolution = int(resolution)
    po.bilinear = True
    atlas.generate(pack_options=po)
    return atlas[0]


def _xatlas_child(conn, v, faces, padding, resolution):
    try:
        conn.send(("ok", _xatlas(v, faces, padding, resolution)))
    except BaseException as exc:  # report anything to the parent, which raises it
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


#: seconds xatlas may take for a mesh of F faces: XATLAS_SECONDS + F / XATLAS_FACES_PER_S
XATLAS_SECONDS, XATLAS_FACES_PER_S = 60.0, 2000.0


def _xatlas_guarded(v, faces, padding, resolution):
    """xatlas in a forked child with a time limit, tried twice. Its worker threads very
    rarely deadlock (seen once in thousands of fuzzed meshes); a hung child is killed and the
    unwrap tried again, instead of hanging the caller."""
    import multiprocessing as mp

    try:
        ctx = mp.get_context("fork")
    except ValueError:                       # no fork (Windows, macOS spawn-only builds)
        return _xatlas(v, faces, padding, resolution)
    if mp.current_process().daemon:          # a daemonic worker (a process pool's, Dask's)
        return _xatlas(v, faces, padding, resolution)    # may have no children: unguarded
    limit = XATLAS_SECONDS + len(faces) / XATLAS_FACES_PER_S
    for _ in range(2):
        parent, child = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_xatlas_child, args=(child, v, faces, padding, resolution),
                           daemon=True)
        with warnings.catch_warnings():       # fork in a process with threads: intended here
            warnings.simplefilter("ignore", DeprecationWarning)
            proc.start()
        child.close()
        try:
            if parent.poll(limit):
                kind, out = parent.recv()
                proc.join(5)
                if kind == "error":
                    raise MeshError(f"xatlas could not unwrap the mesh ({out})")
                return out
        except EOFError:
            pass                              # the child died without an answer: retry
        finally:
            parent.close()
            if proc.is_alive():
                proc.kill()
            proc.join(5)
    raise MeshError(f"xatlas did not finish unwrapping the mesh ({len(faces)} faces) in "
                    f"{limit:.0f} s, twice; give the mesh UVs of its own (export it with a UV "
                    "map) or simplify it")


def unwrap(vertices: np.ndarray, faces: np.ndarray, padding: int = 4, resolution: int = 1024):
    """Make a discontinuous UV atlas with xatlas.

    Returns ``(uvs, face_uvs, uv_source)``; ``uv_source`` maps each UV vertex back to its
    original vertex. ``padding`` texels are kept between charts at ``resolution``. xatlas runs
    in a child process with a time limit (see :func:`_xatlas_guarded`).
    """
    v = np.asarray(vertices, dtype=np.float64)
    ext = float(np.ptp(v, axis=0).max()) if len(v) else 1.0
    if ext > 0 and not 1e-2 <= ext <= 1e2:
        # tiny or huge meshes: unwrap a copy scaled by a power of two to about a metre (the
        # UVs do not depend on the scale; xatlas's tolerances do)
        v = (v - v.min(axis=0)) * 2.0 ** -round(math.log2(ext))
    vmapping, indices, uvs = _xatlas_guarded(v, np.asarray(faces), padding, resolution)
    if not np.array_equal(vmapping[indices], faces):
        raise MeshError("xatlas changed the face order; cannot map the atlas back to the mesh")
    return uvs.astype(np.float64), indices.astype(np.int64), vmapping.astype(np.int64)


# ---------------------------------------------------------------------- validation
_xatlas_unwrap = unwrap   # from_arrays' `unwrap` flag shadows the function's name there


def warn(msg):
    warnings.warn(msg, MeshWarning, stacklevel=3)


#: farthest a vertex may be from the origin, metres (beyond it float32 positions lose the
#: millimetre resolution droplets need, and products of coordinates overflow)
MAX_COORD = 1e6


def triangle_areas(t: np.ndarray) -> np.ndarray:
    """(F,) areas of (F, 3, 3) triangles."""
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def signed_uv_areas(t: np.ndarray) -> np.ndarray:
    """(F,) signed areas of (F, 3, 2) UV triangles (negative for mirrored ones)."""
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def _flat_uv_fraction(v, f, uvs, face_uvs) -> float:
    """Fraction of the 3D area whose triangles have (near) zero area in UV space."""
    a3 = triangle_areas(v[f])
    flat = np.abs(signed_uv_areas(uvs[face_uvs])) <= 1e-14
    return float(a3[flat].sum() / max(a3.sum(), 1e-300))


def from_arrays(vertices, faces, uvs=None, face_uvs=None, *, name="mesh", scale=1.0,
                unwrap=False, crease_angle=60.0, padding=4, source="",
                check_overlaps=True) -> Mesh:
    """Build a validated :class:`Mesh` from arrays, repairing what can be repaired.

    Repaired, with a :class:`MeshWarning`: degenerate triangles (removed), duplicate triangles
    (removed), UVs outside [0, 1] (the whole atlas rescaled into the unit square), missing UVs
    (an atlas is made with xatlas). Refused with a :class:`MeshError`: NaN or infinite
    coordinates, non-manifold edges, inconsistent winding, overlapping UV triangles.
    """
    try:
        sc = np.asarray(scale, dtype=np.float64)
    except (TypeError, ValueError):
        sc = np.array(np.nan)
    if isinstance(scale, bool) or sc.shape not in ((), (3,)) or not (
            np.isfinite(sc).all() and (sc > 0).all()):
        raise MeshError(f"{name}: scale={scale!r}; the scale converts the file's units to metres "
                        "and must be a finite number > 0, or three of them (x, y, z); a "
                        "negative scale would turn the mesh inside out (mirror it in the "
                        "modelling tool instead)")
    with np.errstate(over="ignore", invalid="ignore"):
        v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3) * sc
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or f.size == 0:
        raise MeshError(f"{name}: expected triangles as an (F, 3) index array, got shape "
                        f"{f.shape}; triangulate the mesh first")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(f"{name}: {int(((f < 0) | (f >= len(v))).any(axis=1).sum())} faces index "
                        f"vertices that do not exist (the mesh has {len(v)}); the file is broken")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise MeshError(f"{name}: {int(bad.sum())} vertices have NaN or infinite coordinates; "
                        "fix or remove them in the modelling tool")
    big = (np.abs(v) > MAX_COORD).any(axis=1)
    if big.any():
        raise MeshError(f"{name}: {int(big.sum())} vertices lie farther than {MAX_COORD:g} m from "
                        f"the origin (largest {float(np.abs(v).max()):.3g} m after scale "
                        f"{sc.tolist()}); check the file's units and the scale")
    has_uv = uvs is not None and face_uvs is not None and not unwrap
    if has_uv:
        uvs = np.asarray(uvs, dtype=np.float64).reshape(-1, 2)
        face_uvs = np.asarray(face_uvs).astype(np.int64).reshape(-1, 3)
        if face_uvs.shape != f.shape:
            raise MeshError(f"{name}: {face_uvs.shape[0]} UV faces for {f.shape[0]} faces")
        badu = ~np.isfinite(uvs).all(axis=1)
        if badu.any():
            raise MeshError(f"{name}: {int(badu.sum())} UV coordinates are NaN or infinite; "
                            "fix them, or pass --unwrap to make a new atlas")
    # -- weld split vertices by exact position (OBJ/glTF split at UV seams)
    uniq, inv = np.unique(v, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    if has_uv:
        uv_src_raw = np.full(len(uvs), -1, dtype=np.int64)
        uv_src_raw[face_uvs.reshape(-1)] = inv[f.reshape(-1)]
    f = inv[f]
    v = uniq
    # -- degenerate triangles: repeated index or (near) zero area
    ext = float(np.ptp(v, axis=0).max()) if len(v) else 0.0
    t = v[f]
    area2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    degen = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2]) | (
        area2 <= (1e-12 * ext) ** 2 + 1e-300)
    keep = ~degen
    if degen.any():
        warn(f"{name}: removed {int(degen.sum())} degenerate triangles (zero area or a repeated "
              "vertex)")
    # -- duplicate triangles (same three vertices, any order)
    sf = np.sort(f, axis=1)
    _, first = np.unique(sf[keep], axis=0, return_index=True)
    dup = np.ones(f.shape[0], dtype=bool)
    dup[np.flatnonzero(keep)[first]] = False
    dup &= keep
    if dup.any():
        warn(f"{name}: removed {int(dup.sum())} duplicate triangles")
    keep &= ~dup
    if not keep.any():
        raise MeshError(f"{name}: no valid triangles left after removing degenerate ones")
    f = f[keep]
    if has_uv:
        face_uvs = face_uvs[keep]
    # -- UVs
    if has_uv:
        flat = _flat_uv_fraction(v, f, uvs, face_uvs)
        if flat > 0.0:
            if flat > 0.01:
                warn(f"{name}: {flat:.0%} of the surface has degenerate UVs (triangles of zero "
                     "area in the atlas: droplets there could not move or be painted); made a "
                     "new discontinuous atlas with xatlas instead (unwrap = true / --unwrap "
                     "says so explicitly)")
                has_uv, uvs, face_uvs = False, None, None
                unwrap = True
            else:
                warn(f"{name}: {flat:.2%} of the surface has degenerate UVs (zero area in the "
                     "atlas); droplets cannot enter those triangles")
    if has_uv:
        used = np.unique(face_uvs)
        lo, hi = uvs[used].min(axis=0), uvs[used].max(axis=0)
        if (lo < -1e-9).any() or (hi > 1 + 1e-9).any():
            s = 1.0 / max(float((hi - lo).max()), 1e-300)
            uvs = (uvs - lo) * s
            warn(f"{name}: UVs outside [0, 1] (range {lo.round(4).tolist()} to "
                  f"{hi.round(4).tolist()}); rescaled the whole atlas by {s:.4g} into the unit "
                  "square (aspect kept)")
        uv_src = uv_src_raw
    else:
        if uvs is None and not unwrap:
            warn(f"{name}: no UVs; made a discontinuous atlas with xatlas")
        uvs, face_uvs, uv_src = _xatlas_unwrap(v, f, padding=padding)
    mesh = Mesh(vertices=v, faces=f, uvs=uvs, face_uvs=face_uvs, uv_source=uv_src, name=name,
                crease_angle=float(crease_angle), source=source)
    # -- topology
    e = mesh.edges
    if e.n_nonmanifold:
        raise MeshError(f"{name}: {e.n_nonmanifold} non-manifold edges (shared by more than two "
                        "faces); split or remove them in the modelling tool")
    if e.inconsistent:
        raise MeshError(f"{name}: {e.inconsistent} edges where neighbouring faces have opposite "
                        "winding; recalculate normals outside (Blender: Mesh > Normals > "
                        "Recalculate Outside)")
    if check_overlaps:
        n = uv_overlap_count(mesh)
        if n:
            raise MeshError(f"{name}: {n} triangles overlap other triangles in UV space (stacked "
                            "or mirrored UVs); pass --unwrap (unwrap=True) to make a new "
                            "non-overlapping atlas")
    return mesh


def uv_overlap_count(mesh: Mesh, resolution: int = 1024) -> int:
    """Number of triangles that share a texel centre with another triangle's interior.

    Checked by rasterising at ``resolution``: overlaps smaller than a texel go unnoticed.
    """
    from .raster import rasterize_overlaps

    return int(rasterize_overlaps(mesh.uv_triangles, resolution).sum())


def subdivide(mesh: Mesh, times: int = 1) -> Mesh:
    """Midpoint subdivision (each triangle into four), of the 3D and the UV topology alike, so
    the atlas, its islands and seams are kept. The surface stays the same piecewise-flat one."""
    v, f, uv, fuv = mesh.vertices, mesh.faces, mesh.uvs, mesh.face_uvs
    for _ in range(times):
        v, f, uv, fuv = _subdivide_once(v, f, uv, fuv)
    return from_arrays(v, f, uv, fuv, name=mesh.name, crease_angle=mesh.crease_angle,
                       source=mesh.source, check_overlaps=False)


def _midpoints(points, faces):
    """New points at unique edge midpoints; returns (points, (F, 3) ids of the mids of edges
    c -> c+1)."""
    a = faces.reshape(-1)
    b = faces[:, [1, 2, 0]].reshape(-1)
    key = np.minimum(a, b).astype(np.int64) * (len(points) + 1) + np.maximum(a, b)
    uk, inv = np.unique(key, return_inverse=True)
    lo, hi = uk // (len(points) + 1), uk % (len(points) + 1)
    mids = 0.5 * (points[lo] + points[hi])
    return np.concatenate([points, mids]), (len(points) + inv.reshape(-1, 3))


def _split(f, m):
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
    return np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                           np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)])


def _subdivide_once(v, f, uv, fuv):
    v2, mv = _midpoints(v, f)
    uv2, mu = _midpoints(uv, fuv)
    return v2, _split(f, mv), uv2, _split(fuv, mu)
