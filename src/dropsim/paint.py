"""Frame textures (paper 3.6-3.7): height, coverage, liquid bridges, normal and wetness maps.

``Painter(scene, body).paint()`` draws every surface droplet of a body into its atlas:

1. **splat** (Warp kernel, one thread per droplet): the droplet's profile (its spherical cap, or
   the paper's cone, eqs. 26-29) over its contact disc, with the footprint measured in metres
   through J, so droplets on stretched islands come out round on the model. The part of a
   footprint that falls off its island is drawn on the partner island (eq. 25), around the
   droplet's centre carried across the seam by the hinge map. Overlaps keep the higher surface.
2. **liquid bridge**: Gaussian blur of the coverage, levels (black, gamma, white on a 0-255
   scale), then mixed back: coverage = max(C, L), height = max(H, L * local mean height).
3. **normal** by central differences (eqs. 30-31) of the height in metres, as a tangent-space
   normal in the frame T = dP/du, B towards dP/dv, N. Heights across an island border are read
   from the partner island (the jump map fills the gutter), so seams do not show.
4. **wetness**: where water has been, decaying with a half-life.

The image passes run with OpenCV/numpy (``backend="numpy"``, fastest on a CPU) or Warp kernels
(``backend="warp"``, for CUDA); a test checks that both give the same maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._warp import warp
from .droplets import SURFACE
from .params import MapParams
from .surface import BodyState, StepParams, contact_radius, mat32

wp = warp()

__all__ = ["Painter", "FrameMaps", "encode_normal", "levels"]


@wp.struct
class PaintModel:
    res: int
    n_faces: int
    face_offset: int
    island: wp.array2d(dtype=wp.int32)
    jump_edge: wp.array2d(dtype=wp.int32)
    face_island: wp.array(dtype=wp.int32)
    face_J: wp.array(dtype=mat32)
    he_face: wp.array(dtype=wp.int32)
    he_island: wp.array(dtype=wp.int32)
    he_twin: wp.array(dtype=wp.int32)
    he_uv: wp.array(dtype=wp.vec2)
    he_twin_uv: wp.array(dtype=wp.vec2)
    he_map: wp.array(dtype=wp.mat22)


@wp.func
def cap_profile(d: float, a: float, Rs: float, h0: float, profile: int) -> float:
    if profile == 1:
        return h0 * (1.0 - d / a)
    return wp.sqrt(wp.max(Rs * Rs - d * d, 0.0)) - (Rs - h0)


@wp.func
def splat_disc(pm: PaintModel, c: wp.vec2, J: mat32, isl: int, a: float, Rs: float, h0: float,
               profile: int, height: wp.array2d(dtype=float), cover: wp.array2d(dtype=float)):
    """Draw one contact disc of metric radius a centred at uv c, on the texels of island isl."""
    ju = wp.vec3(J[0, 0], J[1, 0], J[2, 0])
    jv = wp.vec3(J[0, 1], J[1, 1], J[2, 1])
    g00 = wp.dot(ju, ju)
    g01 = wp.dot(ju, jv)
    g11 = wp.dot(jv, jv)
    tr = g00 + g11
    det = g00 * g11 - g01 * g01
    lam = 0.5 * tr - wp.sqrt(wp.max(0.25 * tr * tr - det, 0.0))
    if lam <= 0.0:
        return
    res = pm.res
    r_t = int(wp.ceil(a / wp.sqrt(lam) * float(res))) + 1
    ci = int(wp.floor(c[0] * float(res)))
    cj = int(wp.floor(c[1] * float(res)))
    j0 = wp.max(cj - r_t, 0)
    j1 = wp.min(cj + r_t, res - 1)
    i0 = wp.max(ci - r_t, 0)
    i1 = wp.min(ci + r_t, res - 1)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            if pm.island[j, i] != isl:
                continue
            du = (float(i) + 0.5) / float(res) - c[0]
            dv = (float(j) + 0.5) / float(res) - c[1]
            d = wp.length(ju * du + jv * dv)
            if d < a:
                wp.atomic_max(height, j, i, cap_profile(d, a, Rs, h0, profile))
                wp.atomic_max(cover, j, i, 1.0)


@wp.kernel
def splat_droplets(pm: PaintModel, bs: BodyState, sp: StepParams, body: int, profile: int,
                   phase: wp.array(dtype=wp.int32), face: wp.array(dtype=wp.int32),
                   uv: wp.array(dtype=wp.vec2), mass: wp.array(dtype=wp.float64),
                   # outputs
                   height: wp.array2d(dtype=float), cover: wp.array2d(dtype=float)):
    i = wp.tid()
    if phase[i] != SURFACE:
        return
    f = face[i] - pm.face_offset
    if f < 0 or f >= pm.n_faces:
        return
    a = contact_radius(mass[i], body, bs, sp)
    Rs = a / bs.sin_theta[body]
    h0 = Rs * (1.0 - bs.cos_theta[body])
    J = pm.face_J[f]
    isl = pm.face_island[f]
    c = uv[i]
    splat_disc(pm, c, J, isl, a, Rs, h0, profile, height, cover)
    # parts of the footprint beyond the island's border: find the border edges under its rim
    ju = wp.vec3(J[0, 0], J[1, 0], J[2, 0])
    jv = wp.vec3(J[0, 1], J[1, 1], J[2, 1])
    res = pm.res
    e1 = int(-1)
    e2 = int(-1)
    for k in range(12):
        phi = float(k) * 0.5235987755982988
        e = wp.vec2(wp.cos(phi), wp.sin(phi))
        L = wp.length(ju * e[0] + jv * e[1])
        if L <= 0.0:
            continue
        q = c + e * (0.999 * a / L)
        ti = wp.clamp(int(wp.floor(q[0] * float(res))), 0, res - 1)
        tj = wp.clamp(int(wp.floor(q[1] * float(res))), 0, res - 1)
        if pm.island[tj, ti] == isl:
            continue
        h = pm.jump_edge[tj, ti]
        if h < 0:
            continue
        if pm.he_island[h] != isl or pm.he_twin[h] < 0:
            continue
        if h == e1 or h == e2:
            continue
        if e1 < 0:
            e1 = h
        elif e2 < 0:
            e2 = h
    for n in range(2):
        h = e1
        if n == 1:
            h = e2
        if h < 0:
            continue
        tw = pm.he_twin[h]
        ua = pm.he_uv[2 * h]
        ub = pm.he_uv[2 * h + 1]
        ab = ub - ua
        t = wp.clamp(wp.dot(c - ua, ab) / wp.dot(ab, ab), 0.0, 1.0)
        Q = ua + t * ab
        Q2 = pm.he_twin_uv[2 * h] + t * (pm.he_twin_uv[2 * h + 1] - pm.he_twin_uv[2 * h])
        c2 = Q2 + pm.he_map[h] * (c - Q)
        f2 = pm.he_face[tw]
        splat_disc(pm, c2, pm.face_J[f2], pm.face_island[f2], a, Rs, h0, profile, height, cover)


# --------------------------------------------------------------------------- image passes (Warp)
@wp.kernel
def blur_pass(src: wp.array2d(dtype=float), weights: wp.array(dtype=float), radius: int,
              axis: int, dst: wp.array2d(dtype=float)):
    """One separable Gaussian pass with clamped borders (as OpenCV's BORDER_REPLICATE)."""
    j, i = wp.tid()
    n = src.shape[0]
    acc = float(0.0)
    for k in range(-radius, radius + 1):
        jj = j
        ii = i
        if axis == 0:
            ii = wp.clamp(i + k, 0, n - 1)
        else:
            jj = wp.clamp(j + k, 0, n - 1)
        acc += weights[k + radius] * src[jj, ii]
    dst[j, i] = acc


@wp.kernel
def bridge_mix(cov: wp.array2d(dtype=float), cblur: wp.array2d(dtype=float),
               height: wp.array2d(dtype=float), hblur: wp.array2d(dtype=float),
               black: float, inv_gamma: float, white: float, on: wp.array2d(dtype=wp.int32),
               # outputs
               cov_out: wp.array2d(dtype=float), h_out: wp.array2d(dtype=float)):
    j, i = wp.tid()
    if on[j, i] == 0:
        cov_out[j, i] = 0.0
        h_out[j, i] = 0.0
        return
    x = wp.clamp((cblur[j, i] * 255.0 - black) / (white - black), 0.0, 1.0)
    L = wp.pow(x, inv_gamma)
    mean_h = hblur[j, i] / wp.max(cblur[j, i], 1.0e-6)
    cov_out[j, i] = wp.max(cov[j, i], L)
    h_out[j, i] = wp.max(height[j, i], L * mean_h)


@wp.kernel
def fill_gutter(h: wp.array2d(dtype=float), gutter_src: wp.array2d(dtype=wp.int32),
                res: int, out: wp.array2d(dtype=float)):
    j, i = wp.tid()
    s = gutter_src[j, i]
    if s >= 0:
        out[j, i] = h[s // res, s % res]
    else:
        out[j, i] = h[j, i]


@wp.func
def _diff(hf: wp.array2d(dtype=float), ok_m: int, ok_p: int, hm: float, hc: float, hp: float,
          step: float) -> float:
    if ok_m == 1 and ok_p == 1:
        return (hp - hm) / (2.0 * step)
    if ok_p == 1:
        return (hp - hc) / step
    if ok_m == 1:
        return (hc - hm) / step
    return 0.0


@wp.kernel
def normal_from_height(hf: wp.array2d(dtype=float), valid: wp.array2d(dtype=wp.int32),
                       island: wp.array2d(dtype=wp.int32), gradT: wp.array2d(dtype=wp.mat22),
                       strength: float,
                       # outputs
                       normal: wp.array2d(dtype=wp.vec3)):
    """Tangent-space normal from central differences; gradT maps (dh/du, dh/dv) to the
    (T, B) components of the 3D height gradient (rows 0, 1)."""
    j, i = wp.tid()
    n = hf.shape[0]
    isl = island[j, i]
    if isl < 0:
        normal[j, i] = wp.vec3(0.0, 0.0, 1.0)
        return
    im = wp.max(i - 1, 0)
    ip = wp.min(i + 1, n - 1)
    jm = wp.max(j - 1, 0)
    jp = wp.min(j + 1, n - 1)
    ok_im = int(0)
    ok_ip = int(0)
    ok_jm = int(0)
    ok_jp = int(0)
    if im != i and (island[j, im] == isl or (island[j, im] < 0 and valid[j, im] == 1)):
        ok_im = 1
    if ip != i and (island[j, ip] == isl or (island[j, ip] < 0 and valid[j, ip] == 1)):
        ok_ip = 1
    if jm != j and (island[jm, i] == isl or (island[jm, i] < 0 and valid[jm, i] == 1)):
        ok_jm = 1
    if jp != j and (island[jp, i] == isl or (island[jp, i] < 0 and valid[jp, i] == 1)):
        ok_jp = 1
    step = 1.0 / float(n)
    du = _diff(hf, ok_im, ok_ip, hf[j, im], hf[j, i], hf[j, ip], step)
    dv = _diff(hf, ok_jm, ok_jp, hf[jm, i], hf[j, i], hf[jp, i], step)
    G = gradT[j, i]
    gT = G[0, 0] * du + G[0, 1] * dv
    gB = G[1, 0] * du + G[1, 1] * dv
    normal[j, i] = wp.normalize(wp.vec3(-strength * gT, -strength * gB, 1.0))


# --------------------------------------------------------------------------- host side
@dataclass
class FrameMaps:
    """One body's maps for one frame, arrays [row j = v, column i = u]."""

    height: np.ndarray      # (R, R) float32, metres
    coverage: np.ndarray    # (R, R) float32 in [0, 1]
    normal: np.ndarray      # (R, R, 3) float32 unit tangent-space normals
    wetness: np.ndarray     # (R, R) float32 in [0, 1]


def levels(x255, black=11.0, gamma=2.35, white=255.0):
    """Photoshop-style levels on a 0-255 scale: ((x - black) / (white - black))^(1 / gamma)."""
    t = np.clip((np.asarray(x255, dtype=np.float32) - black) / (white - black), 0.0, 1.0)
    return t ** (1.0 / gamma)


def encode_normal(n, convention="opengl", height=None):
    """RGB(A) image in [0, 1] from tangent-space normals.

    'opengl': 0.5 + n / 2; 'directx': green flipped; 'paper': eqs. 30-31, (dx, dy, 1, 1) with
    dx = (l - r + 1) / 2, dy = (u - d + 1) / 2 on the height normalised to [0, 1] (needs
    ``height``).
    """
    if convention == "paper":
        if height is None:
            raise ValueError("the paper's normal encoding needs the height map")
        h = np.asarray(height, np.float32)
        g = h / max(float(h.max()), 1e-30)
        p = np.pad(g, 1, mode="edge")
        left, right = p[1:-1, :-2], p[1:-1, 2:]
        up, down = p[2:, 1:-1], p[:-2, 1:-1]
        out = np.ones(h.shape + (4,), np.float32)
        out[..., 0] = (left - right + 1) / 2
        out[..., 1] = (up - down + 1) / 2
        return out
    rgb = 0.5 + 0.5 * np.asarray(n, np.float32)
    if convention == "directx":
        rgb[..., 1] = 1.0 - rgb[..., 1]
    return rgb


def _gauss_weights(sigma):
    r = max(int(math.ceil(3 * sigma)), 0)
    if r == 0:
        return np.ones(1, np.float32), 0
    x = np.arange(-r, r + 1, dtype=np.float64)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    return (w / w.sum()).astype(np.float32), r


class Painter:
    """Paints one body of a scene; keeps the per-texel frame data and the wetness map."""

    def __init__(self, scene, body, params: MapParams | None = None):
        self.scene = scene
        self.body = scene._body(body)
        self.params = params or MapParams()
        a = self.body.atlas
        self.atlas = a
        R = a.resolution
        d = scene.device
        self.device = d
        pm = PaintModel()
        pm.res, pm.n_faces, pm.face_offset = R, len(a.faces), self.body.face_offset
        pm.island = wp.array(a.island.astype(np.int32), dtype=wp.int32, device=d)
        pm.jump_edge = wp.array(a.jump_edge.astype(np.int32), dtype=wp.int32, device=d)
        pm.face_island = wp.array(a.face_island.astype(np.int32), dtype=wp.int32, device=d)
        pm.face_J = wp.array(a.jacobian.astype(np.float32), dtype=mat32, device=d)
        pm.he_face = wp.array(a.he_face.astype(np.int32), dtype=wp.int32, device=d)
        pm.he_island = wp.array(a.he_island.astype(np.int32), dtype=wp.int32, device=d)
        pm.he_twin = wp.array(a.he_twin.astype(np.int32), dtype=wp.int32, device=d)
        pm.he_uv = wp.array(a.he_uv.reshape(-1, 2).astype(np.float32), dtype=wp.vec2, device=d)
        pm.he_twin_uv = wp.array(a.he_twin_uv.reshape(-1, 2).astype(np.float32), dtype=wp.vec2,
                                 device=d)
        pm.he_map = wp.array(a.he_map.astype(np.float32), dtype=wp.mat22, device=d)
        self.pm = pm
        # gutter: off-island band texels read the height at their partner texel
        has = (a.jump_side < 0) & (a.jump_edge >= 0) & (a.jump_uv[..., 0] >= 0)
        pr, pc = a.uv_to_texel(a.jump_uv)
        src = np.where(has & a.mask[pr, pc], pr * R + pc, -1).astype(np.int32)
        self.gutter_src = src
        self.gutter_valid = (src >= 0).astype(np.int32)
        # per texel: (T, B) components of the gradient from (dh/du, dh/dv): rows T, B of
        # pinv(J)^T applied, i.e. [T; B] . pinv(J)^T
        tri = np.maximum(a.tri, 0)
        from .atlas import pinv_jacobian, tangent_frames

        J = a.jacobian[tri]                                   # (R, R, 3, 2)
        fr = tangent_frames(J, a.normal.astype(float))        # (R, R, 3, 3)
        P = pinv_jacobian(J.reshape(-1, 3, 2)).reshape(R, R, 2, 3)
        G = np.einsum("rcai,rcbi->rcab", fr[..., :2, :], P)   # (R, R, 2, 2): T . pinv^T
        G[~a.mask] = 0.0
        self.gradT = G.astype(np.float32)
        self.wetness = np.zeros((R, R), np.float32)
        self._wp_cache = None
        # gutter dilation for filtering: off-island band texels take their partner's values;
        # a normal-map value is a perturbation of its own frame, so it is carried from the
        # partner's frame into this island's by the rotation that takes the partner's normal
        # onto ours: M = F_this R F_partner^T (F: rows T, B, N), and M (0, 0, 1) = (0, 0, 1)
        from .atlas import hinge_rotation

        g = np.flatnonzero(src.reshape(-1) >= 0)
        self._g_dst, self._g_src = g, src.reshape(-1)[g]
        he = a.jump_edge.reshape(-1)[g]
        fa = a.he_face[he]
        fb = a.tri.reshape(-1)[self._g_src]
        na, nb = a.frame[fa][:, 2], a.frame[fb][:, 2]
        axis = np.cross(nb, na)
        par = np.linalg.norm(axis, axis=1) < 1e-12
        axis[par] = (1.0, 0.0, 0.0)
        Rm = hinge_rotation(axis, nb, na)
        Rm[par] = np.eye(3)
        self._g_rot = np.einsum("nij,njk,nlk->nil", a.frame[fa], Rm, a.frame[fb]).astype(
            np.float32)

    # ------------------------------------------------------------------ passes
    def splat(self):
        """(height, coverage) of the body's surface droplets, before bridging."""
        sc, P, R, d = self.scene, self.scene.pool, self.atlas.resolution, self.device
        h = wp.zeros((R, R), dtype=float, device=d)
        c = wp.zeros((R, R), dtype=float, device=d)
        bs = sc._body_state(1e-3)
        sp = sc._step_params(1e-3)
        n = sc.high_water()
        wp.launch(splat_droplets, dim=n,
                  inputs=[self.pm, bs, sp, self.body.index,
                          1 if self.params.profile == "paper" else 0, P.phase, P.face, P.uv,
                          P.mass], outputs=[h, c], device=d)
        return h, c

    def _backend(self):
        b = self.params.backend
        if b == "auto":
            return "numpy" if self.device.is_cpu else "warp"
        return b

    def paint(self, dt_frame: float = 0.0) -> FrameMaps:
        """Maps of the current state; ``dt_frame`` (s) since the last call ages the wetness."""
        hw, cw = self.splat()
        p = self.params
        if self._backend() == "numpy":
            H, C, N = self._passes_numpy(hw.numpy(), cw.numpy())
        else:
            H, C, N = self._passes_warp(hw, cw)
        if dt_frame > 0:
            self.wetness *= np.float32(0.5 ** (dt_frame / p.wetness_half_life))
        np.maximum(self.wetness, C, out=self.wetness)
        return self._dilate(FrameMaps(height=H, coverage=C, normal=N,
                                      wetness=self.wetness.copy()))

    def _dilate(self, fm: FrameMaps) -> FrameMaps:
        """Fill the gutter beyond each seam with the partner island's values, so a renderer's
        bilinear filtering at an island border blends water with water, not with nothing."""
        d, s_ = self._g_dst, self._g_src
        for arr in (fm.height, fm.coverage, fm.wetness):
            flat = arr.reshape(-1)
            flat[d] = flat[s_]
        n = fm.normal.reshape(-1, 3)
        n[d] = np.einsum("nij,nj->ni", self._g_rot, n[s_])
        return fm

    def _stencils(self):
        """Per on-surface texel, flat indices and factors of its u and v differences (central
        where both neighbours are usable, one-sided where one is, none where neither is); a
        neighbour is usable when on the same island, or a gutter texel filled from the partner.
        Static for an atlas, so computed once."""
        if getattr(self, "_st", None) is not None:
            return self._st
        a = self.atlas
        R = a.resolution
        isl = a.island
        on = np.flatnonzero(a.mask.reshape(-1))
        jj, ii = on // R, on % R
        valid_off = (isl < 0) & (self.gutter_valid == 1)

        def usable(j2, i2):
            inside = (j2 >= 0) & (j2 < R) & (i2 >= 0) & (i2 < R)
            j2c, i2c = np.clip(j2, 0, R - 1), np.clip(i2, 0, R - 1)
            return inside & ((isl[j2c, i2c] == isl[jj, ii]) | valid_off[j2c, i2c]), j2c * R + i2c

        out = {"on": on}
        step = 1.0 / R
        for name, (dj, di) in (("u", (0, 1)), ("v", (1, 0))):
            okm, im = usable(jj - dj, ii - di)
            okp, ip = usable(jj + dj, ii + di)
            fix = ~(okm & okp)     # where the full-image central difference is not right
            lo = np.where(okm, im, on)[fix]
            hi = np.where(okp, ip, on)[fix]
            k = np.where(okm | okp, 1 / step, 0.0)[fix]
            out[name] = (on[fix], lo, hi, k.astype(np.float32))
        out["G"] = [np.ascontiguousarray(self.gradT[..., a_, b_]) for a_ in (0, 1) for b_ in (0, 1)]
        g = self.gutter_src.reshape(-1)
        out["gutter_dst"] = np.flatnonzero(g >= 0)
        out["gutter_src"] = g[out["gutter_dst"]]
        out["mask"] = a.mask.astype(np.float32)
        self._st = out
        return out

    def _passes_numpy(self, H, C):
        import cv2

        p, a = self.params, self.atlas
        st = self._stencils()
        R = a.resolution
        if p.bridge and p.bridge_radius > 0:
            w, r = _gauss_weights(p.bridge_radius)
            k = 2 * r + 1
            # the blur must see across seams: fill the gutter from the partner island first
            Cg, Hg = C.copy(), H.copy()
            for arr, src in ((Cg, C), (Hg, H)):
                arr.reshape(-1)[st["gutter_dst"]] = src.reshape(-1)[st["gutter_src"]]
            cb = cv2.GaussianBlur(Cg, (k, k), p.bridge_radius, borderType=cv2.BORDER_REPLICATE)
            hb = cv2.GaussianBlur(Hg, (k, k), p.bridge_radius, borderType=cv2.BORDER_REPLICATE)
            L = np.zeros_like(cb)
            lit = cb * 255.0 > p.levels_black
            x = (cb[lit] * 255.0 - p.levels_black) / (p.levels_white - p.levels_black)
            L[lit] = np.minimum(x, 1.0) ** (1.0 / p.levels_gamma)
            mask = st["mask"]
            C = np.maximum(C, L) * mask
            H = np.maximum(H, L * hb / np.maximum(cb, 1e-6)) * mask
        # normals: gutter filled from the partner island; central differences on the whole
        # image (OpenCV), then one-sided ones at the island borders (precomputed stencils)
        hf = H.reshape(-1).copy()
        hf[st["gutter_dst"]] = hf[st["gutter_src"]]
        img = hf.reshape(R, R)
        half = np.float32(R / 2.0)
        du = cv2.filter2D(img, -1, np.array([[-half, 0, half]], np.float32),
                          borderType=cv2.BORDER_REPLICATE)
        dv = cv2.filter2D(img, -1, np.array([[-half], [0], [half]], np.float32),
                          borderType=cv2.BORDER_REPLICATE)
        for d_, key in ((du, "u"), (dv, "v")):
            idx, lo, hi, k = st[key]
            d_.reshape(-1)[idx] = (hf[hi] - hf[lo]) * k
        g00, g01, g10, g11 = st["G"]
        ms = np.float32(-p.normal_strength)
        gT = (g00 * du + g01 * dv) * ms
        gB = (g10 * du + g11 * dv) * ms
        inv = 1.0 / np.sqrt(gT * gT + gB * gB + 1.0)
        N = np.empty((R, R, 3), np.float32)
        N[..., 0], N[..., 1], N[..., 2] = gT * inv, gB * inv, inv
        return H.astype(np.float32), C.astype(np.float32), N

    def _passes_warp(self, hw, cw):
        p, a, d = self.params, self.atlas, self.device
        R = a.resolution
        if self._wp_cache is None:
            self._wp_cache = {
                "on": wp.array(a.mask.astype(np.int32), dtype=wp.int32, device=d),
                "src": wp.array(self.gutter_src, dtype=wp.int32, device=d),
                "valid": wp.array(self.gutter_valid, dtype=wp.int32, device=d),
                "gradT": wp.array(np.ascontiguousarray(self.gradT), dtype=wp.mat22, device=d),
            }
        cache = self._wp_cache
        H, C = hw, cw
        if p.bridge and p.bridge_radius > 0:
            w, r = _gauss_weights(p.bridge_radius)
            ww = wp.array(w, dtype=float, device=d)
            tmp = wp.zeros((R, R), dtype=float, device=d)

            def blur(x):
                out = wp.zeros((R, R), dtype=float, device=d)
                wp.launch(blur_pass, dim=(R, R), inputs=[x, ww, r, 0, tmp], device=d)
                wp.launch(blur_pass, dim=(R, R), inputs=[tmp, ww, r, 1, out], device=d)
                return out

            # the blur must see across seams: fill the gutter from the partner island first
            Cg = wp.zeros((R, R), dtype=float, device=d)
            Hg = wp.zeros((R, R), dtype=float, device=d)
            wp.launch(fill_gutter, dim=(R, R), inputs=[C, cache["src"], R, Cg], device=d)
            wp.launch(fill_gutter, dim=(R, R), inputs=[H, cache["src"], R, Hg], device=d)
            cb, hb = blur(Cg), blur(Hg)
            C2 = wp.zeros((R, R), dtype=float, device=d)
            H2 = wp.zeros((R, R), dtype=float, device=d)
            wp.launch(bridge_mix, dim=(R, R),
                      inputs=[C, cb, H, hb, p.levels_black, 1.0 / p.levels_gamma,
                              p.levels_white, cache["on"]], outputs=[C2, H2], device=d)
            H, C = H2, C2
        hf = wp.zeros((R, R), dtype=float, device=d)
        wp.launch(fill_gutter, dim=(R, R), inputs=[H, cache["src"], R, hf], device=d)
        N = wp.zeros((R, R), dtype=wp.vec3, device=d)
        isl = self.pm.island
        wp.launch(normal_from_height, dim=(R, R),
                  inputs=[hf, cache["valid"], isl, cache["gradT"], p.normal_strength],
                  outputs=[N], device=d)
        return H.numpy(), C.numpy(), N.numpy()
