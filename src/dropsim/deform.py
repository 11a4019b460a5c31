"""Deforming bodies: a surface whose points move while its triangles and UVs stay.

Droplets live in the texture space, which does not change when the surface bends: only the
per-face data the step reads changes (positions, frames, normals, curvature, the Jacobians,
the seams' hinge rotations) and the BVH the air step casts against. A deforming body is

* a :class:`Deformation`: points (file order) as a function of time, from a sequence of mesh
  files (:class:`MeshSequence`, ``mesh = "walk.####.obj"``), a glTF skin and morph targets with
  one animation clip (:class:`GltfAnimation`), or any function (:class:`PointsFunction`);
* bound to a body's atlas as a :class:`DeformedBody`: the points in the atlas's vertex order,
  split into a rigid part (the least-squares rigid fit to the rest shape, Kabsch 1976) that
  goes through the rigid-body machinery (the frame's velocity, acceleration, spin: Coriolis,
  centrifugal and Euler terms, the landing cast along the relative path), and a residual
  deformation in the body's object frame, whose velocity and acceleration at each corner the
  surface step reads (:func:`deformed_tables`);
* refreshed before every step by :class:`DeformStage`.

A surface droplet keeps its (face, uv): it moves with the material. Its velocity is relative
to the surface; the surface's acceleration there enters as an inertial force (-m a), the air
it feels is the wind less the surface's velocity, and a droplet that leaves takes the
surface's velocity with it. Velocities and accelerations are central differences over the
step (h = dt) of the interpolated points. Left out: the Coriolis term of the residual motion
(-2 w x v_res, second order in the small deformation speed).
"""

from __future__ import annotations

import base64
import json
import math
import re
from pathlib import Path

import numpy as np

from .backend import host_write, warp
from .geometry.atlas import (face_jacobians, hinge_rotation, pinv_jacobian, shape_operators,
                             tangent_frames)
from .geometry.mesh import Mesh, MeshError, from_arrays
from .params import ParameterError

wp = warp()

__all__ = ["DeformError", "Deformation", "MeshSequence", "GltfAnimation", "PointsFunction",
           "DeformedBody", "DeformStage", "deformed_tables", "posed_atlas", "rigid_fit", "sequence_files",
           "read_raw_mesh"]


class DeformError(MeshError):
    """A deformation that cannot be used (files missing, topology that changes, a glTF
    without a skin, morph targets or the clip asked for)."""


# --------------------------------------------------------------------------- raw meshes
def read_raw_mesh(path) -> tuple:
    """(vertices (V, 3), faces (F, 3), uvs (U, 2) or None, face_uvs (F, 3) or None) of a mesh
    file in the file's own vertex order (nothing welded or removed; polygons fanned into
    triangles). OBJ is read here; other formats through trimesh without processing."""
    path = Path(path)
    if not path.is_file():
        raise DeformError(f"{path}: no such file")
    if path.suffix.lower() == ".obj":
        v, vt, f, ft = [], [], [], []
        for line in path.read_text(errors="replace").splitlines():
            s = line.split()
            if not s:
                continue
            if s[0] == "v":
                v.append(s[1:4])
            elif s[0] == "vt":
                vt.append(s[1:3])
            elif s[0] == "f":
                c = [x.split("/") for x in s[1:]]
                pi = [int(x[0]) for x in c]
                ti = [int(x[1]) if len(x) > 1 and x[1] else 0 for x in c]
                for k in range(1, len(c) - 1):
                    f.append((pi[0], pi[k], pi[k + 1]))
                    ft.append((ti[0], ti[k], ti[k + 1]))
        try:
            V = np.array(v, dtype=np.float64).reshape(-1, 3)
            UV = np.array(vt, dtype=np.float64).reshape(-1, 2) if vt else None
        except ValueError:
            raise DeformError(f"{path}: a vertex line does not read as numbers") from None
        F = np.array(f, dtype=np.int64).reshape(-1, 3)
        F = np.where(F < 0, F + len(V), F - 1)             # OBJ: 1-based, negative relative
        FT = None
        if UV is not None:
            FT = np.array(ft, dtype=np.int64).reshape(-1, 3)
            if (FT == 0).any():
                UV, FT = None, None                         # some corners without UVs
            else:
                FT = np.where(FT < 0, FT + len(UV), FT - 1)
        return V, F, UV, FT
    import trimesh

    try:
        tm = trimesh.load(str(path), process=False, force="mesh")
    except Exception as exc:                                # trimesh raises many kinds
        raise DeformError(f"{path}: cannot read ({exc})") from None
    uv = getattr(tm.visual, "uv", None)
    F = np.asarray(tm.faces, np.int64)
    if uv is None or len(uv) != len(tm.vertices):
        return np.asarray(tm.vertices, float), F, None, None
    return np.asarray(tm.vertices, float), F, np.asarray(uv, float), F.copy()


def sequence_files(pattern) -> list[tuple[int, Path]]:
    """[(frame number, path)] of the files a ``####`` pattern names (``walk.####.obj``: the
    run of #s stands for the frame number, zero-padded to at least that many digits), sorted
    by number."""
    pattern = Path(pattern)
    name = pattern.name
    m = re.search(r"#+", name)
    if m is None:
        raise DeformError(f"{pattern}: a mesh sequence names its frames with a run of # "
                          "(walk.####.obj)")
    rx = re.compile(re.escape(name[:m.start()]) + r"(\d{%d,})" % len(m.group())
                    + re.escape(name[m.end():]) + "$")
    folder = pattern.parent
    if not folder.is_dir():
        raise DeformError(f"{pattern}: no folder {folder}")
    found = sorted((int(mm.group(1)), p) for p in folder.iterdir()
                   if (mm := rx.match(p.name)) and p.is_file())
    if len(found) < 2:
        raise DeformError(f"{pattern}: {len(found)} file(s) match in {folder}; a mesh sequence "
                          "needs at least two frames")
    nums = [n for n, _ in found]
    if len(set(nums)) != len(nums):
        raise DeformError(f"{pattern}: two files have the same frame number")
    return found


# --------------------------------------------------------------------------- deformations
class Deformation:
    """Points of a surface in time (file order, metres, the body's object space before its
    own transform): ``points(t)`` (V, 3) float64; ``faces``, ``uvs``, ``face_uvs`` the
    topology and texture coordinates every time shares; ``rest`` the points the atlas is
    baked from. Subclasses set these and implement :meth:`points`."""

    faces: np.ndarray
    uvs: np.ndarray | None
    face_uvs: np.ndarray | None
    rest: np.ndarray
    name: str = "deformation"
    #: how long the motion lasts (s; it holds or loops after)
    duration: float = 0.0

    def points(self, t: float) -> np.ndarray:            # pragma: no cover (abstract)
        raise NotImplementedError

    def rest_mesh(self, name: str, unwrap: bool = False, crease_angle: float = 60.0) -> Mesh:
        """The rest shape as a validated :class:`Mesh` (the atlas is baked from it)."""
        return from_arrays(self.rest, self.faces, self.uvs, self.face_uvs, name=name,
                           unwrap=unwrap or self.uvs is None, crease_angle=crease_angle,
                           source=self.name)


def _tangent(P, ext_t, j):
    """d/dt at sample j of samples P(k) at times ext_t: Catmull-Rom inside (the difference
    over the neighbours), at an end the derivative of the parabola through the three end
    samples (exact for a uniformly accelerated motion, as the inner tangents are)."""
    last = len(ext_t) - 1
    if 0 < j < last:
        return (P(j + 1) - P(j - 1)) / (ext_t[j + 1] - ext_t[j - 1])
    if last < 2:
        return (P(1) - P(0)) / (ext_t[1] - ext_t[0])
    a, b, c = (0, 1, 2) if j == 0 else (last, last - 1, last - 2)
    ta, tb, tc = ext_t[a], ext_t[b], ext_t[c]
    return (P(a) * ((ta - tb) + (ta - tc)) / ((ta - tb) * (ta - tc))
            + P(b) * (ta - tc) / ((tb - ta) * (tb - tc))
            + P(c) * (ta - tb) / ((tc - ta) * (tc - tb)))


def _hermite(samples, times, t, loop):
    """Cubic Hermite interpolation of (K, V, 3) samples at ``times`` (increasing) at t, with
    the tangents of :func:`_tangent`: C1 in time, so the velocity is continuous and the
    acceleration finite, and a uniformly accelerated motion is reproduced exactly. Before the
    first sample it goes on along the parabola through the first three (the first frame is in
    motion: a difference across t = 0 sees no jolt); after the last it holds the last (``loop``: wraps,
    the last sample followed by the first one frame later)."""
    K = len(times)
    if loop:
        period = times[-1] - times[0] + (times[-1] - times[-2])
        t = times[0] + (t - times[0]) % period
        ext_t = np.concatenate([[times[-1] - period], times, [times[0] + period,
                                                             times[1] + period]])
        idx = np.r_[K - 1, np.arange(K), 0, 1]
    else:
        ext_t = times
        idx = np.arange(K)

    def P(j):
        return samples[idx[j]].astype(np.float64)

    if not loop:
        if t < times[0]:
            if K < 3:
                return P(0) + (t - times[0]) * _tangent(P, ext_t, 0)
            t0, t1, t2 = times[0], times[1], times[2]        # the first three's parabola
            return (P(0) * (t - t1) * (t - t2) / ((t0 - t1) * (t0 - t2))
                    + P(1) * (t - t0) * (t - t2) / ((t1 - t0) * (t1 - t2))
                    + P(2) * (t - t0) * (t - t1) / ((t2 - t0) * (t2 - t1)))
        if t >= times[-1]:
            return P(K - 1)
    k = int(np.searchsorted(ext_t, t, side="right") - 1)
    k = min(max(k, 0), len(ext_t) - 2)
    t0, t1 = ext_t[k], ext_t[k + 1]
    h = t1 - t0
    s = (t - t0) / h
    h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
    h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
    return (h00 * P(k) + h10 * h * _tangent(P, ext_t, k) + h01 * P(k + 1)
            + h11 * h * _tangent(P, ext_t, k + 1))


class MeshSequence(Deformation):
    """A sequence of mesh files, one per frame (``walk.####.obj``; any format the loader
    reads, each in its own vertex order, which must be the same in every file), at ``fps``
    frames a second from the first file's number, interpolated with C1 cubics between
    frames. Every file must have the first one's triangles (the same vertex indices): a
    sequence whose topology changes is refused, naming the file."""

    def __init__(self, pattern, fps: float, *, scale=1.0, loop: bool = False):
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not \
                math.isfinite(fps) or not 0 < fps <= 1e4:
            raise ParameterError(f"MeshSequence: fps={fps!r}; the sequence's frame rate must "
                                 "be a number in (0, 1e4] frames a second")
        if isinstance(pattern, (list, tuple)):
            files = [(k, Path(p)) for k, p in enumerate(pattern)]
            if len(files) < 2:
                raise DeformError("MeshSequence: give at least two mesh files")
        else:
            files = sequence_files(pattern)
        self.name = str(pattern if not isinstance(pattern, (list, tuple)) else files[0][1])
        sc = np.asarray(scale, np.float64)
        first = files[0][0]
        V0, F0, UV0, FT0 = read_raw_mesh(files[0][1])
        frames = [V0 * sc]
        for num, p in files[1:]:
            V, F, UV, FT = read_raw_mesh(p)
            if F.shape != F0.shape or len(V) != len(V0) or not np.array_equal(F, F0):
                raise DeformError(
                    f"{p}: {len(V)} vertices and {len(F)} triangles, but {files[0][1].name} "
                    f"has {len(V0)} and {len(F0)}" + (
                        "" if F.shape != F0.shape or len(V) != len(V0) else
                        " with other vertex indices") + ": the topology changes between "
                    "frames. A deforming body keeps its triangles and UVs; export every frame "
                    "from the same mesh (only the points may move), or make the frames "
                    "separate bodies")
            if not np.isfinite(V).all():
                raise DeformError(f"{p}: NaN or infinite vertex coordinates")
            frames.append(V * sc)
        self.faces, self.uvs, self.face_uvs = F0, UV0, FT0
        self.samples = np.stack(frames).astype(np.float64)
        self.times = np.array([(n - first) / float(fps) for n, _ in files])
        self.rest = self.samples[0]
        self.loop = bool(loop)
        self.fps = float(fps)
        self.duration = float(self.times[-1])
        self.files = [p for _, p in files]

    def points(self, t: float) -> np.ndarray:
        return _hermite(self.samples, self.times, float(t), self.loop)


class PointsFunction(Deformation):
    """A deformation given as a function: ``fn(t)`` -> (V, 3) points in the order of
    ``rest`` (the mesh the body is made from: its vertices, after the body's scale)."""

    def __init__(self, fn, mesh: Mesh, name="function"):
        if not callable(fn):
            raise ParameterError("PointsFunction: fn must be a callable of time returning "
                                 "(V, 3) points")
        self.fn, self.name = fn, name
        self.rest = np.asarray(mesh.vertices, float)
        self.faces, self.uvs, self.face_uvs = mesh.faces, mesh.uvs, mesh.face_uvs
        self.duration = math.inf

    def points(self, t: float) -> np.ndarray:
        return np.asarray(self.fn(float(t)), dtype=np.float64)


# --------------------------------------------------------------------------- glTF
_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
               5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_NORM = {np.int8: 127.0, np.uint8: 255.0, np.int16: 32767.0, np.uint16: 65535.0}


class _Gltf:
    """A glTF 2.0 file's JSON and buffers, and its accessors as numpy arrays."""

    def __init__(self, path):
        from .base.files import glb_unpack

        self.path = path = Path(path)
        if not path.is_file():
            raise DeformError(f"{path}: no such file")
        data = path.read_bytes()
        try:
            if path.suffix.lower() == ".glb" or data[:4] == b"glTF":
                self.js, binary = glb_unpack(data, str(path))
            else:
                self.js, binary = json.loads(data.decode("utf-8")), b""
        except (ValueError, UnicodeDecodeError) as exc:
            raise DeformError(f"{path}: not a readable glTF file ({exc})") from None
        self.buffers = []
        for k, b in enumerate(self.js.get("buffers", [])):
            uri = b.get("uri")
            if uri is None:
                self.buffers.append(binary)
            elif uri.startswith("data:"):
                self.buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            else:
                p = path.parent / uri
                if not p.is_file():
                    raise DeformError(f"{path}: buffer {k} names {uri}, which is not there")
                self.buffers.append(p.read_bytes())

    def accessor(self, i) -> np.ndarray:
        a = self.js["accessors"][i]
        dt = _COMPONENTS[a["componentType"]]
        w = _WIDTH[a["type"]]
        n = a["count"]
        out = np.zeros((n, w), dtype=dt)
        if "bufferView" in a:
            bv = self.js["bufferViews"][a["bufferView"]]
            buf = self.buffers[bv.get("buffer", 0)]
            off = bv.get("byteOffset", 0) + a.get("byteOffset", 0)
            item = np.dtype(dt).itemsize * w
            stride = bv.get("byteStride", item)
            raw = np.frombuffer(buf, dtype=np.uint8, count=stride * (n - 1) + item, offset=off)
            if stride == item:
                out = raw.view(dt).reshape(n, w).copy()
            else:
                rows = np.lib.stride_tricks.as_strided(raw, shape=(n, item), strides=(stride, 1))
                out = rows.copy().view(dt).reshape(n, w)
        sp = a.get("sparse")
        if sp:
            ii = sp["indices"]
            iv = self.js["bufferViews"][ii["bufferView"]]
            idt = _COMPONENTS[ii["componentType"]]
            idx = np.frombuffer(self.buffers[iv.get("buffer", 0)], dtype=idt, count=sp["count"],
                                offset=iv.get("byteOffset", 0) + ii.get("byteOffset", 0))
            vv = self.js["bufferViews"][sp["values"]["bufferView"]]
            vals = np.frombuffer(self.buffers[vv.get("buffer", 0)], dtype=dt,
                                 count=sp["count"] * w, offset=vv.get("byteOffset", 0)
                                 + sp["values"].get("byteOffset", 0)).reshape(-1, w)
            out = out.copy()
            out[idx.astype(np.int64)] = vals
        res = out.astype(np.float64) if dt == np.float32 else out
        if a.get("normalized") and dt in _NORM:
            res = np.maximum(out.astype(np.float64) / _NORM[dt], -1.0)
        return res


def _quat_to_matrix(q):
    x, y, z, w = q / max(np.linalg.norm(q), 1e-300)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _slerp(a, b, s):
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        q = a + s * (b - a)
    else:
        th = math.acos(min(d, 1.0))
        q = (math.sin((1 - s) * th) * a + math.sin(s * th) * b) / math.sin(th)
    return q / max(np.linalg.norm(q), 1e-300)


class GltfAnimation(Deformation):
    """A glTF 2.0 file's skinned or morphed mesh played through one animation clip: linear
    blend skinning from the skin's joints, inverse bind matrices and the vertices' JOINTS_0 /
    WEIGHTS_0, and morph targets weighted by the clip's (or the node's) weights; samplers
    LINEAR (slerp for rotations), STEP and CUBICSPLINE as the file says. The mesh is the first
    node with a skin (or else the first whose mesh has morph targets); its primitives are
    joined. A skinned mesh is placed by its joints (its node's own transform is ignored, as
    the glTF specification says); a morphed one by its node's world transform.
    ``animation``: the clip's name or index (None: the first). ``loop``: repeat the clip."""

    def __init__(self, path, animation=None, *, scale=1.0, loop: bool = True):
        g = self.g = _Gltf(path)
        js = g.js
        self.name = str(path)
        nodes = js.get("nodes", [])
        meshes = js.get("meshes", [])
        pick = [i for i, n in enumerate(nodes) if "mesh" in n and "skin" in n]
        if not pick:
            pick = [i for i, n in enumerate(nodes) if "mesh" in n and any(
                p.get("targets") for p in meshes[n["mesh"]].get("primitives", []))]
        if not pick:
            raise DeformError(f"{path}: no node has a skin or a mesh with morph targets: "
                              "nothing in the file deforms (for a rigid glTF body, leave "
                              "animation unset)")
        self.node = pick[0]
        node = nodes[self.node]
        mesh = meshes[node["mesh"]]
        pos, idx, uv, joints, weights, targets = [], [], [], [], [], []
        off = 0
        for k, p in enumerate(mesh.get("primitives", [])):
            if p.get("mode", 4) != 4:
                continue
            at = p.get("attributes", {})
            if "POSITION" not in at:
                continue
            P = g.accessor(at["POSITION"])
            I = (g.accessor(p["indices"]).reshape(-1) if "indices" in p
                 else np.arange(len(P))).astype(np.int64)
            pos.append(P)
            idx.append(I.reshape(-1, 3) + off)
            uv.append(g.accessor(at["TEXCOORD_0"]) if "TEXCOORD_0" in at else None)
            if "skin" in node:
                if "JOINTS_0" not in at or "WEIGHTS_0" not in at:
                    raise DeformError(f"{path}: mesh {mesh.get('name', node['mesh'])!r} "
                                      f"primitive {k} has no JOINTS_0 / WEIGHTS_0")
                joints.append(g.accessor(at["JOINTS_0"]).astype(np.int64))
                weights.append(g.accessor(at["WEIGHTS_0"]))
            targets.append([g.accessor(t["POSITION"]) if "POSITION" in t else np.zeros_like(P)
                            for t in p.get("targets", [])])
            off += len(P)
        if not pos:
            raise DeformError(f"{path}: the deforming mesh has no triangles")
        n_t = {len(t) for t in targets}
        if len(n_t) != 1:
            raise DeformError(f"{path}: its primitives have different numbers of morph targets")
        self.base = np.concatenate(pos)
        self.faces = np.concatenate(idx)
        self.uvs = np.concatenate(uv) if all(u is not None for u in uv) else None
        if self.uvs is not None:
            self.uvs = self.uvs.copy()
            self.uvs[:, 1] = 1.0 - self.uvs[:, 1]            # glTF's v runs down
        self.face_uvs = self.faces.copy() if self.uvs is not None else None
        nt = n_t.pop()
        self.targets = (np.stack([np.concatenate([t[j] for t in targets]) for j in range(nt)])
                        if nt else np.zeros((0,) + self.base.shape))
        self.scale = np.asarray(scale, np.float64)
        self.skin = None
        if "skin" in node:
            sk = js["skins"][node["skin"]]
            self.joints = list(sk["joints"])
            J = len(self.joints)
            self.ibm = (g.accessor(sk["inverseBindMatrices"]).reshape(J, 4, 4).transpose(0, 2, 1)
                        if "inverseBindMatrices" in sk else np.tile(np.eye(4), (J, 1, 1)))
            self.skin = (np.concatenate(joints), np.concatenate(weights))
            jj = self.skin[0]
            if jj.max() >= J:
                raise DeformError(f"{path}: a vertex names joint {int(jj.max())} of a skin "
                                  f"with {J}")
        anims = js.get("animations", [])
        if not anims:
            raise DeformError(f"{path}: no animation clips; give a file with one")
        if animation is None:
            k = 0
        elif isinstance(animation, int) and not isinstance(animation, bool):
            if not 0 <= animation < len(anims):
                raise DeformError(f"{path}: animation {animation}: the file has {len(anims)} "
                                  "clips (0-based)")
            k = animation
        else:
            names = [a.get("name", "") for a in anims]
            if animation not in names:
                raise DeformError(f"{path}: no animation clip {animation!r}; its clips are "
                                  f"{names}")
            k = names.index(animation)
        self.clip = anims[k]
        self.clip_name = self.clip.get("name", str(k))
        self.channels = []
        t_end = 0.0
        for ch in self.clip.get("channels", []):
            tgt = ch.get("target", {})
            if "node" not in tgt:
                continue
            s = self.clip["samplers"][ch["sampler"]]
            times = g.accessor(s["input"]).reshape(-1)
            vals = g.accessor(s["output"])
            kind = s.get("interpolation", "LINEAR")
            path_ = tgt["path"]
            if path_ == "weights":
                vals = vals.reshape(len(times) * (3 if kind == "CUBICSPLINE" else 1), -1)
            self.channels.append((tgt["node"], path_, times, vals, kind))
            t_end = max(t_end, float(times[-1]))
        self.t0 = min((float(c[2][0]) for c in self.channels), default=0.0)
        self.duration = t_end - self.t0
        self.loop = bool(loop)
        self.parent = {}
        for i, n in enumerate(nodes):
            for c in n.get("children", []):
                self.parent[c] = i
        self.rest = self.points(0.0)

    # -- evaluation
    def _sample(self, times, vals, kind, t, path):
        if kind == "CUBICSPLINE":
            K = len(times)
            v = vals.reshape(K, 3, -1)
            if t <= times[0]:
                out = v[0, 1]
            elif t >= times[-1]:
                out = v[-1, 1]
            else:
                k = int(np.searchsorted(times, t, side="right") - 1)
                h = times[k + 1] - times[k]
                s = (t - times[k]) / h
                out = ((2 * s ** 3 - 3 * s ** 2 + 1) * v[k, 1] + (s ** 3 - 2 * s ** 2 + s) * h
                       * v[k, 2] + (-2 * s ** 3 + 3 * s ** 2) * v[k + 1, 1]
                       + (s ** 3 - s ** 2) * h * v[k + 1, 0])
            return out / np.linalg.norm(out) if path == "rotation" else out
        if t <= times[0]:
            return vals[0]
        if t >= times[-1]:
            return vals[-1]
        k = int(np.searchsorted(times, t, side="right") - 1)
        if kind == "STEP":
            return vals[k]
        s = (t - times[k]) / (times[k + 1] - times[k])
        if path == "rotation":
            return _slerp(vals[k], vals[k + 1], s)
        return (1 - s) * vals[k] + s * vals[k + 1]

    def _local(self, trs, i):
        n = self.g.js["nodes"][i]
        if i not in trs and "matrix" in n:
            return np.array(n["matrix"], float).reshape(4, 4).T
        T = trs.get(i, {}).get("translation", n.get("translation", [0, 0, 0]))
        R = trs.get(i, {}).get("rotation", n.get("rotation", [0, 0, 0, 1]))
        S = trs.get(i, {}).get("scale", n.get("scale", [1, 1, 1]))
        M = np.eye(4)
        M[:3, :3] = _quat_to_matrix(np.asarray(R, float)) * np.asarray(S, float)
        M[:3, 3] = T
        return M

    def _world(self, trs, i, memo):
        if i not in memo:
            L = self._local(trs, i)
            memo[i] = (self._world(trs, self.parent[i], memo) @ L) if i in self.parent else L
        return memo[i]

    def points(self, t: float) -> np.ndarray:
        t = float(t)
        if self.loop and self.duration > 0:
            t = self.t0 + (t % self.duration)
        else:
            t = self.t0 + t
        trs, weights = {}, None
        for node, path, times, vals, kind in self.channels:
            v = self._sample(times, vals, kind, t, path)
            if path == "weights":
                if node == self.node:
                    weights = v
            else:
                trs.setdefault(node, {})[path] = v
        P = self.base.copy()
        if len(self.targets):
            n = self.g.js["nodes"][self.node]
            mesh = self.g.js["meshes"][n["mesh"]]
            if weights is None:
                weights = np.asarray(n.get("weights", mesh.get("weights", [0.0] * len(
                    self.targets))), float)
            P = P + np.einsum("k,kvd->vd", np.asarray(weights, float)[:len(self.targets)],
                              self.targets)
        memo = {}
        if self.skin is not None:
            jm = np.stack([self._world(trs, j, memo) for j in self.joints]) @ self.ibm
            jj, ww = self.skin
            ww = ww / np.maximum(ww.sum(axis=1, keepdims=True), 1e-300)
            Ph = np.concatenate([P, np.ones((len(P), 1))], axis=1)
            M = np.einsum("vk,vkij->vij", ww, jm[jj])
            P = np.einsum("vij,vj->vi", M, Ph)[:, :3]
        else:
            W = self._world(trs, self.node, memo)
            P = P @ W[:3, :3].T + W[:3, 3]
        return P * self.scale


# --------------------------------------------------------------------------- binding
def rigid_fit(rest: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, T) of the rigid motion that best takes ``rest`` points onto ``X`` (least squares,
    Kabsch 1976): X ~ rest R^T + T."""
    c0, c = rest.mean(axis=0), X.mean(axis=0)
    H = (rest - c0).T @ (X - c)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, c - R @ c0


class DeformedBody:
    """A :class:`Deformation` bound to a body's atlas: its points in the atlas's vertex order
    (the atlas welds the file's vertices that share a position: they must stay together),
    split into the rigid fit (:meth:`pose`, 4x4, composed with the body's own transform) and
    the object-space residual (:meth:`object_points`)."""

    def __init__(self, deformation: Deformation, atlas, fit_rigid: bool = True):
        self.deformation = deformation
        self.atlas = atlas
        self.fit_rigid = bool(fit_rigid)
        rest = np.asarray(deformation.rest, np.float64)
        V = np.asarray(atlas.vertices, np.float64)
        if len(rest) == len(V) and np.array_equal(rest, V):
            self.rep = self.inv = None                      # the same order
        else:
            uniq, first, inv = np.unique(rest, axis=0, return_index=True, return_inverse=True)
            if not np.array_equal(uniq, V):
                raise DeformError(f"{deformation.name}: its rest shape is not the mesh the "
                                  f"body was baked from ({len(rest)} points, {len(V)} atlas "
                                  "vertices); make the body from the deformation's rest_mesh()")
            self.rep, self.inv = first, inv.reshape(-1)
            for k, P in enumerate(getattr(deformation, "samples", ())):
                self._check_welds(P, f"{Path(deformation.files[k]).name}" if hasattr(
                    deformation, "files") else f"frame {k}")
        self.rest = V
        self._cache = {}
        self._mesh = Mesh(vertices=V, faces=atlas.faces, uvs=atlas.uvs, face_uvs=atlas.face_uvs,
                          uv_source=np.zeros(len(atlas.uvs), np.int64), name=atlas.name,
                          crease_angle=float(atlas.settings.get("crease_angle", 60.0)))
        self._mesh.edges                                   # (made once, shared)
        from .physics.surface_update import update_indices

        ix = update_indices(atlas)
        self._he_a, self._he_b, self._he_twin_face = ix["he_a"], ix["he_b"], ix["he_twin_face"]

    def _eval(self, t: float):
        key = float(t)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        P = self.deformation.points(key)
        if P.shape != (len(self.deformation.rest), 3) or not np.isfinite(P).all():
            raise DeformError(f"{self.deformation.name}: at t = {key:g} s the points are "
                              f"{'not finite' if P.ndim == 2 and P.shape[1:] == (3,) and len(P) == len(self.deformation.rest) else f'of shape {P.shape}'}"
                              f"; they must be ({len(self.deformation.rest)}, 3) finite")
        if self.rep is not None:
            X = self._check_welds(P, f"t = {key:g} s")
        else:
            X = P
        M = np.eye(4)
        if self.fit_rigid:
            R, T = rigid_fit(self.rest, X)
            M[:3, :3], M[:3, 3] = R, T
            X = (X - T) @ R
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[key] = (M, X)
        return M, X

    def _check_welds(self, P, where):
        """P in the atlas's order; refused if vertices the atlas welded have come apart."""
        X = P[self.rep]
        gap = np.linalg.norm(P - X[self.inv], axis=1).max()
        ext = float(np.ptp(X, axis=0).max()) or 1.0
        if gap > 1e-6 * ext:
            raise DeformError(f"{self.deformation.name}: at {where} vertices that share a "
                              f"position in the rest shape are {gap:.3g} m apart: the surface "
                              "tears open, a change of topology; a deforming body keeps its "
                              "triangles (weld them in the modelling tool)")
        return X

    def pose(self, t: float) -> np.ndarray:
        """The rigid part at t: world-from-object before the body's own transform."""
        return self._eval(t)[0]

    def object_points(self, t: float) -> np.ndarray:
        """(V, 3) the atlas's vertices at t in the body's object frame (the rigid part
        taken out)."""
        return self._eval(t)[1]

    def motion(self, t: float, h: float):
        """(points, velocity, acceleration) of the atlas's vertices in the object frame at t:
        central differences over h of the residual deformation."""
        Xm, X0, Xp = (self.object_points(t + s * h) for s in (-1.0, 0.0, 1.0))
        return X0, (Xp - Xm) / (2 * h), (Xp - 2 * X0 + Xm) / (h * h)

    def updater(self, device):
        """The kernels' fixed tables for this body on ``device`` (made once)."""
        upd = getattr(self, "_update", None)
        if upd is None or upd.device != device:
            from .physics.surface_update import SurfaceUpdate

            upd = self._update = SurfaceUpdate(self.atlas, self._mesh.crease_angle, device)
        return upd

    def tables(self, X: np.ndarray) -> dict:
        """The SurfaceModel fields of this body with its vertices at X (:func:`deformed_tables`)."""
        return deformed_tables(self.atlas, self._mesh.moved(X), self._he_a, self._he_b,
                               self._he_twin_face)


def posed_atlas(atlas, X):
    """The atlas with its vertices at X ((V, 3), its vertex order) and what the mesh writers
    read of them made again (corner normals, face normals, Jacobians, tangent frames): for
    writing a deforming body's mesh as it is at a frame."""
    import dataclasses

    m = Mesh(vertices=np.asarray(X, np.float64), faces=atlas.faces, uvs=atlas.uvs,
             face_uvs=atlas.face_uvs, uv_source=np.zeros(len(atlas.uvs), np.int64),
             name=atlas.name, crease_angle=float(atlas.settings.get("crease_angle", 60.0)))
    J = face_jacobians(m)
    return dataclasses.replace(atlas, vertices=m.vertices, corner_normals=m.corner_normals,
                               face_normals=m.face_normals, jacobian=J,
                               frame=tangent_frames(J, m.face_normals))


def deformed_tables(atlas, m: Mesh, he_a, he_b, he_twin_face) -> dict:
    """Every per-face field of the surface model for an atlas whose vertices are at X (the
    atlas's topology, UVs and seams kept): corner positions and crease-aware normals, face
    normals, tangent frames, shape operators (curvature), Jacobians and their pseudo-inverses,
    and the seams' hinge rotations. ``m``: the atlas's mesh with its vertices moved to X
    (:meth:`dropsim.geometry.mesh.Mesh.moved`). Each (count, ...), flattened per corner where
    the surface model is."""
    X = m.vertices
    J = face_jacobians(m)
    fn = m.face_normals
    frames = tangent_frames(J, fn)
    II = shape_operators(m, frames)
    has = atlas.he_twin >= 0
    rot = hinge_rotation(X[he_b] - X[he_a], fn[atlas.he_face], fn[he_twin_face])
    rot[~has] = np.eye(3)
    return {"corner_pos": m.triangles.reshape(-1, 3), "corner_nrm":
            m.corner_normals.reshape(-1, 3), "face_normal": fn, "face_T": frames[:, 0],
            "face_B": frames[:, 1], "face_shape": II, "face_J": J, "face_pinv": pinv_jacobian(J),
            "he_rot": rot}


class DeformStage:
    """Stage 1b (before the body frames): each deforming body's surface as it is at the
    step's start: the surface model's rows of its faces and seams written again by kernels
    (:mod:`dropsim.physics.surface_update`; :func:`deformed_tables` is their numpy twin), its
    corners' velocity and acceleration (the residual deformation's, object frame), its BVH
    refit."""

    def __init__(self):
        self.reset()

    def reset(self):
        pass

    def step(self, model, state, control, dt):
        if model.surface is None or all(mo.deform is None for mo in control.motions):
            return
        ho = 0
        for b, mo in zip(model.bodies, control.motions):
            d = mo.deform
            if d is not None:
                X, vel, acc = d.motion(state.time, dt)
                upd = d.updater(model.device)
                upd.run(model.surface, b.face_offset, ho, X, vel, acc)
                wp.copy(b.wp_mesh.points, upd.X)
                b.wp_mesh.refit()
                # (the air step casts a drop's path less the surface's motion near it)
                host_write(model.air_bodies.deform_speed,
                           float(np.linalg.norm(vel, axis=1).max()), b.index)
            ho += len(b.atlas.he_face)
