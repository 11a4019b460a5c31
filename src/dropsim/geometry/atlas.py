"""The atlas: everything the surface simulation needs about a mesh, baked once into textures.

``bake(mesh, resolution)`` rasterises the mesh's UV layout and returns an :class:`Atlas` with

* per texel (R x R, row j is v = (j + 0.5) / R): owner triangle (conservative raster),
  barycentrics, object-space position (the paper's coordinate-transform texture, eq. 1),
  interpolated unit normal, island id, and the jump map (nearest island-border half-edge
  within the band, its partner uv and the side of the border the texel is on);
* per triangle: the Jacobian J = [dP/du, dP/dv] (3 x 2, metres per uv unit), an orthonormal
  tangent frame (T along dP/du, B towards dP/dv, N the face normal) and the shape operator
  II (2 x 2 in the (T, B) basis), so that the normal curvature along a unit tangent d is
  k_n(d) = [d.T, d.B] II [d.T, d.B]^T (positive where the surface bends away from N, 1/r on a
  sphere of radius r with outward normals);
* per island-border half-edge (the exact table the jump map encodes): its face, island, uv and
  3D end points, its twin (the same mesh edge on the other side of a seam, -1 on an open
  border), the twin's uv at the same end points, the hinge rotation R (3 x 3, about the edge,
  taking this face's plane onto the twin's) and the uv map M = pinv(J_twin) R J (2 x 2).

The jump map is the texture form of the half-edge table: a texel of an island within ``band``
texels of one of its border edges stores the twin of its nearest edge point (the same 3D
point); a texel on no island within the band stores where its overshoot lands on the partner
island (the hinge continuation). A runtime may read either; :func:`jump_lookup` is what a
shader computes and is tested against the table.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..base.safety import FileProblem, check_memory, memory_limit, npz_members
from ..version import __version__
from .mesh import Mesh, corner_average

FORMAT = "dropsim-atlas"
FORMAT_VERSION = 1

__all__ = ["Atlas", "bake", "bake_cached", "default_band", "hinge_rotation", "AtlasError",
           "uv_barycentric"]


class AtlasError(ValueError):
    """An atlas file that cannot be used (wrong format, version or content)."""


def default_band(resolution: int) -> int:
    """Default jump-band width in texels: 16 at 1024^2, scaling with resolution, at least 12
    (wide enough for the liquid-bridge blur, 3 sigma = 12 px by default, to see across seams)."""
    return min(max(12, int(resolution) // 64), int(resolution) // 2)


# ---------------------------------------------------------------------- per-face geometry
def face_jacobians(mesh: Mesh) -> np.ndarray:
    """(F, 3, 2) J = [dP/du, dP/dv] per triangle (zero for triangles with no UV area)."""
    t, u = mesh.triangles, mesh.uv_triangles
    E = np.stack([t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]], axis=2)          # (F, 3, 2)
    T = np.stack([u[:, 1] - u[:, 0], u[:, 2] - u[:, 0]], axis=2)          # (F, 2, 2)
    det = T[:, 0, 0] * T[:, 1, 1] - T[:, 0, 1] * T[:, 1, 0]
    ok = np.abs(det) > 1e-300
    Tinv = np.zeros_like(T)
    Tinv[ok, 0, 0] = T[ok, 1, 1] / det[ok]
    Tinv[ok, 1, 1] = T[ok, 0, 0] / det[ok]
    Tinv[ok, 0, 1] = -T[ok, 0, 1] / det[ok]
    Tinv[ok, 1, 0] = -T[ok, 1, 0] / det[ok]
    return E @ Tinv


def tangent_frames(J: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rows T, B, N: T = dP/du in the plane, B = dP/dv made orthogonal to T and N.

    B follows the v direction, so on a mirrored island (T, B, N) is left-handed, as the
    bitangent sign of a tangent-space normal map.
    """
    ju, jv = J[..., 0], J[..., 1]
    T = ju - np.sum(ju * n, axis=-1, keepdims=True) * n
    T /= np.maximum(np.linalg.norm(T, axis=-1, keepdims=True), 1e-300)
    B = jv - np.sum(jv * n, axis=-1, keepdims=True) * n - np.sum(jv * T, axis=-1, keepdims=True) * T
    B /= np.maximum(np.linalg.norm(B, axis=-1, keepdims=True), 1e-300)
    return np.stack([T, B, n], axis=-2)


def shape_operators(mesh: Mesh, frames: np.ndarray, smooth: bool = True) -> np.ndarray:
    """(F, 2, 2) second fundamental form per triangle in its (T, B) basis.

    Rusinkiewicz (2004): II maps an edge e (in the face basis) to the change of the corner
    normals along it, dn = II e; fitted to the three edges in the least-squares sense, then
    (``smooth``) averaged over the faces around each vertex to remove per-face noise.
    """
    t, cn = mesh.triangles, mesh.corner_normals
    T, B = frames[:, 0], frames[:, 1]
    rows, rhs = [], []
    for c in range(3):
        e = t[:, (c + 2) % 3] - t[:, (c + 1) % 3]
        dn = cn[:, (c + 2) % 3] - cn[:, (c + 1) % 3]
        x, y = np.sum(e * T, axis=1), np.sum(e * B, axis=1)
        z = np.zeros_like(x)
        # unknowns (e, f, g) of II = [[e, f], [f, g]]
        rows += [np.stack([x, y, z], 1), np.stack([z, x, y], 1)]
        rhs += [np.sum(dn * T, axis=1), np.sum(dn * B, axis=1)]
    A = np.stack(rows, axis=1)                       # (F, 6, 3)
    b = np.stack(rhs, axis=1)                        # (F, 6)
    AtA = np.einsum("fki,fkj->fij", A, A) + 1e-30 * np.eye(3)
    Atb = np.einsum("fki,fk->fi", A, b)
    efg = np.linalg.solve(AtA, Atb[..., None])[..., 0]
    II = np.empty((len(efg), 2, 2))
    II[:, 0, 0], II[:, 0, 1], II[:, 1, 0], II[:, 1, 1] = efg[:, 0], efg[:, 1], efg[:, 1], efg[:, 2]
    if not smooth:
        return II
    # Rusinkiewicz's vertex step: average the face tensors (as 3D tensors S = [T B] II [T B]^T)
    # around each vertex, within the crease angle, area-weighted; a face then takes the mean of
    # its three corners, projected into its own (T, B) basis.
    TB = frames[:, :2]                                           # (F, 2, 3)
    S = np.einsum("fai,fab,fbj->fij", TB, II, TB)                # (F, 3, 3)
    area = mesh.face_areas
    Sc = corner_average(mesh.faces, mesh.face_normals, mesh.crease_angle, S,
                        np.repeat(area[:, None], 3, 1))
    wsum = corner_average(mesh.faces, mesh.face_normals, mesh.crease_angle, np.ones(len(area)),
                          np.repeat(area[:, None], 3, 1))
    Sf = (Sc / np.maximum(wsum, 1e-300)[..., None, None]).mean(axis=1)
    return np.einsum("fai,fij,fbj->fab", TB, Sf, TB)


def hinge_rotation(axis: np.ndarray, n_from: np.ndarray, n_to: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations about unit ``axis`` that take normal ``n_from`` to ``n_to``.

    Both normals are perpendicular to the axis (they are face normals of the edge's two faces),
    so the rotation also takes the first face's plane onto the second's: a tangent vector keeps
    its length and its angle to the edge.
    """
    k = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    s = np.sum(np.cross(n_from, n_to) * k, axis=-1)
    c = np.sum(n_from * n_to, axis=-1)
    ang = np.arctan2(s, c)
    s, c = np.sin(ang), np.cos(ang)
    K = np.zeros(k.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -k[..., 2], k[..., 1]
    K[..., 1, 0], K[..., 1, 2] = k[..., 2], -k[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -k[..., 1], k[..., 0]
    I = np.broadcast_to(np.eye(3), K.shape)
    return I + s[..., None, None] * K + (1 - c)[..., None, None] * (K @ K)


def pinv_jacobian(J: np.ndarray) -> np.ndarray:
    """(N, 2, 3) pseudo-inverse (J^T J)^-1 J^T of (N, 3, 2) Jacobians."""
    JtJ = np.einsum("nki,nkj->nij", J, J)
    det = JtJ[:, 0, 0] * JtJ[:, 1, 1] - JtJ[:, 0, 1] ** 2
    inv = np.zeros_like(JtJ)
    ok = np.abs(det) > 1e-300
    inv[ok, 0, 0] = JtJ[ok, 1, 1] / det[ok]
    inv[ok, 1, 1] = JtJ[ok, 0, 0] / det[ok]
    inv[ok, 0, 1] = inv[ok, 1, 0] = -JtJ[ok, 0, 1] / det[ok]
    return inv @ np.swapaxes(J, 1, 2)


def uv_barycentric(tri_uv: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(..., 3) barycentrics of uv points in (..., 3, 2) uv triangles (extrapolated outside;
    NaN or inf for triangles with no uv area)."""
    e1 = tri_uv[..., 1, :] - tri_uv[..., 0, :]
    e2 = tri_uv[..., 2, :] - tri_uv[..., 0, :]
    d = uv - tri_uv[..., 0, :]
    den = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (d[..., 0] * e2[..., 1] - d[..., 1] * e2[..., 0]) / den
        l2 = (e1[..., 0] * d[..., 1] - e1[..., 1] * d[..., 0]) / den
    return np.stack([1 - l1 - l2, l1, l2], axis=-1)


# ---------------------------------------------------------------------- the atlas
#: peak bytes per texel of a bake (its textures and temporaries, measured with some margin)
BAKE_BYTES_PER_TEXEL = 120

_ARRAYS = (
    # mesh
    "vertices", "faces", "uvs", "face_uvs", "face_normals", "corner_normals", "face_island",
    # per face
    "jacobian", "frame", "shape",
    # per texel
    "tri", "bary", "position", "normal", "island", "jump_edge", "jump_side", "jump_uv",
    # per border half-edge
    "he_face", "he_corner", "he_island", "he_uv", "he_xyz", "he_twin", "he_twin_uv", "he_rot",
    "he_map",
)


@dataclass(eq=False)
class Atlas:
    """Baked textures and tables of one mesh at one resolution (numpy arrays, see module doc).

    Texture arrays are indexed ``[row, column]`` with row j at v = (j + 0.5) / R; images written
    to disk are flipped so that v = 1 is the top row, as in Blender and most engines.
    """

    resolution: int
    band: int
    name: str
    key: str
    vertices: np.ndarray        # (V, 3) f64 m
    faces: np.ndarray           # (F, 3) i64
    uvs: np.ndarray             # (U, 2) f64
    face_uvs: np.ndarray        # (F, 3) i64
    face_normals: np.ndarray    # (F, 3) f64
    corner_normals: np.ndarray  # (F, 3, 3) f64
    face_island: np.ndarray     # (F,) i32
    jacobian: np.ndarray        # (F, 3, 2) f64, m per uv unit
    frame: np.ndarray           # (F, 3, 3) f64, rows T, B, N
    shape: np.ndarray           # (F, 2, 2) f64, 1/m, in (T, B)
    tri: np.ndarray             # (R, R) i32, -1 off the surface
    bary: np.ndarray            # (R, R, 3) f32
    position: np.ndarray        # (R, R, 3) f32 m
    normal: np.ndarray          # (R, R, 3) f32
    island: np.ndarray          # (R, R) i32, -1 off the surface
    jump_edge: np.ndarray       # (R, R) i32 border half-edge index, -1 outside the band
    jump_side: np.ndarray       # (R, R) i8: +1 on the island, -1 off it, 0 outside the band
    jump_uv: np.ndarray         # (R, R, 2) f32 partner uv; -1 where the edge has no partner
    he_face: np.ndarray         # (H,) i64
    he_corner: np.ndarray       # (H,) i64 edge from corner c to c + 1
    he_island: np.ndarray       # (H,) i32
    he_uv: np.ndarray           # (H, 2, 2) f64 uv of the end points (a, b)
    he_xyz: np.ndarray          # (H, 2, 3) f64 object-space end points
    he_twin: np.ndarray         # (H,) i64 index of the twin border half-edge, -1 open border
    he_twin_uv: np.ndarray      # (H, 2, 2) f64 uv of a and b on the twin side
    he_rot: np.ndarray          # (H, 3, 3) f64 hinge rotation into the twin's plane
    he_map: np.ndarray          # (H, 2, 2) f64 uv step map into the twin's island
    settings: dict = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False)

    # -------------------------------------------------------------- derived
    @property
    def mask(self) -> np.ndarray:
        """(R, R) bool: texel is on the surface."""
        return self.tri >= 0

    @property
    def interior(self) -> np.ndarray:
        """(R, R) bool: texel centre inside its triangle. The conservative margin (texels up to
        half a texel beyond an island's edge) repeats the neighbouring surface for filtering,
        so integrals over the surface use only interior texels."""
        if "interior" not in self._cache:
            tri = np.maximum(self.tri, 0)
            uvt = self.uvs[self.face_uvs[tri]]                       # (R, R, 3, 2)
            back = np.einsum("rck,rckd->rcd", self.bary.astype(float), uvt)
            off = np.abs(back - self.texel_uv()).max(axis=-1)
            self._cache["interior"] = self.mask & (off < 1e-3 / self.resolution)
        return self._cache["interior"]

    @property
    def n_islands(self) -> int:
        return int(self.face_island.max()) + 1

    @property
    def v_max(self) -> float:
        """Largest absolute vertex coordinate (eq. 2's normaliser), metres."""
        return float(np.abs(self.vertices).max())

    @property
    def mean_curvature(self) -> np.ndarray:
        """(F,) mean curvature (k1 + k2) / 2 per triangle, 1/m."""
        return 0.5 * (self.shape[:, 0, 0] + self.shape[:, 1, 1])

    def texel_uv(self) -> np.ndarray:
        """(R, R, 2) uv of every texel centre."""
        R = self.resolution
        c = (np.arange(R) + 0.5) / R
        u, v = np.meshgrid(c, c)
        return np.stack([u, v], axis=-1)

    def texel_size(self) -> np.ndarray:
        """(F,) size of one texel on each triangle in metres (the longer of J's columns / R)."""
        return np.linalg.norm(self.jacobian, axis=1).max(axis=1) / self.resolution

    def uv_to_texel(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest texel (row, column) of uv points, clipped to the texture."""
        R = self.resolution
        ij = np.clip(np.floor(np.asarray(uv) * R).astype(np.int64), 0, R - 1)
        return ij[..., 1], ij[..., 0]

    def point_at(self, face: np.ndarray, uv: np.ndarray, vertices=None) -> np.ndarray:
        """Object-space points of uv on given faces (barycentric interpolation, extrapolated);
        ``vertices``: the atlas's vertices moved (a deforming body's, in its vertex order)."""
        face = np.asarray(face)
        lam = uv_barycentric(self.uvs[self.face_uvs[face]], uv)
        V = self.vertices if vertices is None else vertices
        return np.einsum("...k,...kd->...d", lam, V[self.faces[face]])

    def summary(self) -> dict:
        m = self.mask
        hs = self.jump_side
        return {
            "format": FORMAT, "version": FORMAT_VERSION, "name": self.name,
            "resolution": self.resolution, "band_texels": self.band, "key": self.key,
            "vertices": int(len(self.vertices)), "faces": int(len(self.faces)),
            "islands": self.n_islands, "coverage": float(m.mean()),
            "border_half_edges": int(len(self.he_face)),
            "seam_half_edges": int((self.he_twin >= 0).sum()),
            "open_half_edges": int((self.he_twin < 0).sum()),
            "band_texels_inside": int((hs > 0).sum()), "band_texels_outside": int((hs < 0).sum()),
            "v_max_m": self.v_max, "settings": self.settings,
        }

    # -------------------------------------------------------------- files
    def save(self, path) -> Path:
        """Write the atlas as an uncompressed ``.npz`` (temporary file, then rename)."""
        from ..base.files import set_default_mode
        from ..base.safety import writable_target

        path = writable_target(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"format": FORMAT, "version": FORMAT_VERSION, "dropsim": __version__,
                "resolution": self.resolution, "band": self.band, "name": self.name,
                "key": self.key, "settings": self.settings}
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)
            set_default_mode(tmp)
            os.replace(tmp, writable_target(path))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path) -> "Atlas":
        """Read an atlas written by :meth:`save`; refuses other files with a clear message."""
        path = Path(path)
        if not path.exists():
            raise AtlasError(f"{path}: no such atlas file; make one with `dropsim bake MESH -o DIR`")
        try:
            members = npz_members(path, memory_limit() // 2)
        except FileProblem as exc:
            raise AtlasError(f"{exc}; bake the mesh again") from None
        if "__meta__" not in members or members["__meta__"][0].kind != "U":
            raise AtlasError(f"{path}: not a readable dropsim atlas (no __meta__ record); bake it again")
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["__meta__"]))
                if not isinstance(meta, dict):
                    raise AtlasError(f"{path}: not a dropsim atlas (bad __meta__)")
                if meta.get("format") != FORMAT:
                    raise AtlasError(f"{path}: not a dropsim atlas (format {meta.get('format')!r})")
                if meta.get("version") != FORMAT_VERSION:
                    raise AtlasError(f"{path}: atlas format version {meta.get('version')}, this "
                                     f"dropsim reads {FORMAT_VERSION}; bake the mesh again")
                missing = [k for k in _ARRAYS if k not in z.files]
                if missing:
                    raise AtlasError(f"{path}: atlas is missing arrays {missing}; bake it again")
                arrays = {k: z[k] for k in _ARRAYS}
        except (OSError, ValueError, KeyError, EOFError, RecursionError) as exc:
            if isinstance(exc, AtlasError):
                raise
            raise AtlasError(f"{path}: not a readable dropsim atlas ({exc}); bake it again") \
                from None
        _check_loaded(path, meta, arrays)
        return cls(resolution=int(meta["resolution"]), band=int(meta["band"]), name=meta["name"],
                   key=meta["key"], settings=meta.get("settings", {}), **arrays)


def _check_loaded(path, meta, a):
    """Shapes, index ranges and finiteness of a loaded atlas (a damaged or tampered file must
    not reach a kernel)."""
    def bad(what):
        return AtlasError(f"{path}: {what}; the atlas is damaged, bake the mesh again")

    R = meta.get("resolution")
    if isinstance(R, bool) or not isinstance(R, int) or not 8 <= R <= 16384:
        raise bad(f"resolution {R!r} out of range")
    if not isinstance(meta.get("band"), int) or not isinstance(meta.get("key"), str) or \
            not isinstance(meta.get("name"), str):
        raise bad("band, key or name missing")
    F, V, U, H = len(a["faces"]), len(a["vertices"]), len(a["uvs"]), len(a["he_face"])
    shapes = {"vertices": (V, 3), "faces": (F, 3), "uvs": (U, 2), "face_uvs": (F, 3),
              "face_normals": (F, 3), "corner_normals": (F, 3, 3), "face_island": (F,),
              "jacobian": (F, 3, 2), "frame": (F, 3, 3), "shape": (F, 2, 2), "tri": (R, R),
              "bary": (R, R, 3), "position": (R, R, 3), "normal": (R, R, 3), "island": (R, R),
              "jump_edge": (R, R), "jump_side": (R, R), "jump_uv": (R, R, 2), "he_face": (H,),
              "he_corner": (H,), "he_island": (H,), "he_uv": (H, 2, 2), "he_xyz": (H, 2, 3),
              "he_twin": (H,), "he_twin_uv": (H, 2, 2), "he_rot": (H, 3, 3),
              "he_map": (H, 2, 2)}
    for k, s in shapes.items():
        if a[k].shape != s:
            raise bad(f"array {k} has shape {a[k].shape}, expected {s}")
        if a[k].dtype.kind == "f" and not np.isfinite(a[k]).all():
            raise bad(f"array {k} has NaN or infinite values")
    ranges = {"faces": (0, V), "face_uvs": (0, U), "tri": (-1, F), "jump_edge": (-1, H),
              "he_face": (0, F), "he_corner": (0, 3), "he_twin": (-1, H)}
    for k, (lo, hi) in ranges.items():
        if a[k].size and (a[k].min() < lo or a[k].max() >= hi):
            raise bad(f"array {k} has indices outside [{lo}, {hi})")


# ---------------------------------------------------------------------- the bake
def bake_key(mesh: Mesh, resolution: int, band: int, pad: float) -> str:
    h = hashlib.sha256()
    h.update(mesh.content_hash().encode())
    h.update(json.dumps({"r": int(resolution), "band": int(band), "pad": float(pad),
                         "v": FORMAT_VERSION}).encode())
    return h.hexdigest()


def bake(mesh: Mesh, resolution: int = 1024, band: int | None = None, *, pad: float = 0.5,
         device=None, timings: dict | None = None) -> Atlas:
    """Bake ``mesh`` into an :class:`Atlas` of ``resolution`` x ``resolution`` texels.

    ``band`` is the jump-band width in texels (default :func:`default_band`); it must be at
    least the largest per-step droplet move plus the largest droplet footprint. ``pad`` is the
    conservative-raster margin in texels. ``timings``, when given, receives the seconds spent in
    each phase.
    """
    import time

    from . import raster
    from ..backend import warp

    wp = warp()
    R = int(resolution)
    if not 8 <= R <= 16384:
        raise ValueError(f"resolution={R}: must be between 8 and 16384 texels")
    band = default_band(R) if band is None else int(band)
    if not 1 <= band <= R // 2:
        raise ValueError(f"band={band}: must be between 1 and {R // 2} texels")
    check_memory(f"baking {mesh.name} at {R}x{R}", R * R * BAKE_BYTES_PER_TEXEL,
                 "lower the resolution")
    F = mesh.n_faces
    uvt = mesh.uv_triangles
    clock = [time.perf_counter()]

    def lap(name):
        now = time.perf_counter()
        if timings is not None:
            timings[name] = timings.get(name, 0.0) + now - clock[0]
        clock[0] = now

    # -- per-face geometry
    J = face_jacobians(mesh)
    fn = mesh.face_normals
    frames = tangent_frames(J, fn)
    II = shape_operators(mesh, frames)
    isl = mesh.face_islands
    lap("geometry")
    # -- texels
    tri = raster.rasterize_triangles(uvt, R, pad, device=device)
    lap("raster")
    d = device
    owner = wp.array(tri, dtype=wp.int32, device=d)
    tri_w = wp.array(np.ascontiguousarray((uvt * R).reshape(-1, 2), np.float32), dtype=wp.vec2, device=d)
    cpos = wp.array(np.ascontiguousarray(mesh.triangles.reshape(-1, 3), np.float32), dtype=wp.vec3, device=d)
    cnrm = wp.array(np.ascontiguousarray(mesh.corner_normals.reshape(-1, 3), np.float32), dtype=wp.vec3, device=d)
    fisl = wp.array(isl.astype(np.int32), dtype=wp.int32, device=d)
    bary = wp.zeros((R, R), dtype=wp.vec3, device=d)
    pos = wp.zeros((R, R), dtype=wp.vec3, device=d)
    nrm = wp.zeros((R, R), dtype=wp.vec3, device=d)
    itex = wp.zeros((R, R), dtype=wp.int32, device=d)
    wp.launch(raster.resolve_texels, dim=(R, R), inputs=[owner, tri_w, cpos, cnrm, fisl],
              outputs=[bary, pos, nrm, itex], device=d)
    island_tex = itex.numpy()
    lap("texels")
    # -- border half-edges and their twins
    e = mesh.edges
    h_all = np.flatnonzero(e.border)
    he_face, he_corner = h_all // 3, h_all % 3
    index_of = np.full(F * 3, -1, dtype=np.int64)
    index_of[h_all] = np.arange(h_all.size)
    tw = e.twin[h_all]
    he_twin = np.where(tw >= 0, index_of[np.maximum(tw, 0)], -1)
    fuv = mesh.face_uvs
    he_uv = np.stack([mesh.uvs[fuv[he_face, he_corner]], mesh.uvs[fuv[he_face, (he_corner + 1) % 3]]], 1)
    va, vb = e.v[h_all, 0], e.v[h_all, 1]
    he_xyz = np.stack([mesh.vertices[va], mesh.vertices[vb]], 1)
    # twin's uv at this edge's a and b (the twin may run either way)
    has = he_twin >= 0
    t_idx = np.maximum(he_twin, 0)
    tva = e.v[h_all[t_idx], 0]
    same = tva == va
    tuv = he_uv[t_idx]
    he_twin_uv = np.where(same[:, None, None], tuv, tuv[:, ::-1])
    he_twin_uv[~has] = -1.0
    # hinge rotation and uv map
    axis = he_xyz[:, 1] - he_xyz[:, 0]
    nf = fn[he_face]
    nt = np.where(has[:, None], fn[he_face[t_idx]], nf)
    rot = hinge_rotation(axis, nf, nt)
    Jt = J[he_face[t_idx]]
    he_map = pinv_jacobian(Jt) @ rot @ J[he_face]
    he_map[~has] = 0.0
    rot[~has] = np.eye(3)
    lap("seams")
    # -- jump band
    jedge = raster.rasterize_band(he_uv * R, isl[he_face], island_tex, band, device=d)
    jw = wp.array(jedge, dtype=wp.int32, device=d)
    seg = wp.array(np.ascontiguousarray((he_uv * R).reshape(-1, 2), np.float32), dtype=wp.vec2, device=d)
    twuv = wp.array(np.ascontiguousarray(he_twin_uv.reshape(-1, 2), np.float32), dtype=wp.vec2, device=d)
    hast = wp.array(has.astype(np.int32), dtype=wp.int32, device=d)
    maps = wp.array(np.ascontiguousarray(he_map, np.float32), dtype=wp.mat22, device=d)
    partner = wp.full((R, R), wp.vec2(-1.0, -1.0), dtype=wp.vec2, device=d)
    side = wp.zeros((R, R), dtype=wp.int8, device=d)
    wp.launch(raster.resolve_jump, dim=(R, R), inputs=[jw, itex, seg, twuv, hast, maps, R],
              outputs=[partner, side], device=d)
    key = bake_key(mesh, R, band, pad)
    out = Atlas(
        resolution=R, band=band, name=mesh.name, key=key,
        vertices=mesh.vertices, faces=mesh.faces, uvs=mesh.uvs, face_uvs=mesh.face_uvs,
        face_normals=fn, corner_normals=mesh.corner_normals, face_island=isl.astype(np.int32),
        jacobian=J, frame=frames, shape=II,
        tri=tri.astype(np.int32), bary=bary.numpy(), position=pos.numpy(), normal=nrm.numpy(),
        island=island_tex, jump_edge=jedge.astype(np.int32), jump_side=side.numpy(),
        jump_uv=partner.numpy(),
        he_face=he_face, he_corner=he_corner, he_island=isl[he_face].astype(np.int32),
        he_uv=he_uv, he_xyz=he_xyz, he_twin=he_twin, he_twin_uv=he_twin_uv, he_rot=rot,
        he_map=he_map,
        settings={"resolution": R, "band": band, "pad": pad, "mesh": mesh.name,
                  "mesh_source": mesh.source, "crease_angle": mesh.crease_angle},
    )
    lap("jump")
    return out


def cache_dir() -> Path:
    """Where baked atlases are cached: $DROPSIM_CACHE, else $XDG_CACHE_HOME/dropsim."""
    env = os.environ.get("DROPSIM_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "dropsim"


def bake_cached(mesh: Mesh, resolution: int = 1024, band: int | None = None, *, pad: float = 0.5,
                path=None, device=None) -> tuple[Atlas, bool]:
    """Bake, or load the cached bake keyed by the mesh's content and the settings.

    ``path`` is the cache file (default: one per key in :func:`cache_dir`). Returns
    ``(atlas, reused)``.
    """
    band = default_band(resolution) if band is None else int(band)
    key = bake_key(mesh, resolution, band, pad)
    path = Path(path) if path is not None else cache_dir() / f"{mesh.name}-{key[:16]}.npz"
    if path.exists():
        try:
            atlas = Atlas.load(path)
            if atlas.key == key:
                return atlas, True
        except AtlasError:
            pass  # stale or foreign file: bake again and replace it
    atlas = bake(mesh, resolution, band, pad=pad, device=device)
    atlas.save(path)
    return atlas, False
