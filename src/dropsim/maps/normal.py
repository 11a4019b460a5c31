"""Normal maps (paper 3.7, eqs. 30-31): tangent-space normals from the height in metres.

Central differences of the height (one-sided at island borders, where a neighbour is off the
island and not a filled gutter texel), taken to the frame T = dP/du, B towards dP/dv, N through
pinv(J). Two implementations, :func:`normals_numpy` (OpenCV) and the Warp kernel
:func:`normal_from_height`; and the encodings users ask for (:func:`encode_normal`: OpenGL +Y,
DirectX -Y, the paper's).
"""

from __future__ import annotations

import numpy as np

from ..backend import warp
from ..geometry.atlas import pinv_jacobian, tangent_frames
from .gutter import fill_gutter

wp = warp()

__all__ = ["encode_normal", "normal_from_height", "gradient_frames", "gradient_frames_numpy",
           "gradient_frame_texels", "gradient_planes",
           "normal_stencils",
           "normals_numpy", "normals_warp"]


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


@wp.kernel
def gradient_frame_texels(on: wp.array(dtype=wp.int32), tri: wp.array(dtype=wp.int32),
                          normal: wp.array(dtype=wp.vec3), J: wp.array(dtype=wp.mat33d),
                          P: wp.array(dtype=wp.mat33d), out: wp.array(dtype=wp.vec4)):
    """:func:`gradient_frames` for surface texels ``on``: float64 as the numpy twin computes
    them, in its order of operations (J's columns ju, jv and pinv(J)'s rows in the first two
    columns / rows of 3x3 matrices), stored float32 as (G00, G01, G10, G11)."""
    k = wp.tid()
    t = on[k]
    f = tri[t]
    n32 = normal[t]
    n = wp.vec3d(wp.float64(n32[0]), wp.float64(n32[1]), wp.float64(n32[2]))   # (exact)
    Jf = J[f]
    ju = wp.vec3d(Jf[0, 0], Jf[1, 0], Jf[2, 0])
    jv = wp.vec3d(Jf[0, 1], Jf[1, 1], Jf[2, 1])
    T = ju - (ju[0] * n[0] + ju[1] * n[1] + ju[2] * n[2]) * n
    lt = wp.sqrt(T[0] * T[0] + T[1] * T[1] + T[2] * T[2])
    T = T / wp.max(lt, wp.float64(1.0e-300))
    B = jv - (jv[0] * n[0] + jv[1] * n[1] + jv[2] * n[2]) * n - \
        (jv[0] * T[0] + jv[1] * T[1] + jv[2] * T[2]) * T
    lb = wp.sqrt(B[0] * B[0] + B[1] * B[1] + B[2] * B[2])
    B = B / wp.max(lb, wp.float64(1.0e-300))
    Pf = P[f]
    g00 = T[0] * Pf[0, 0] + T[1] * Pf[0, 1] + T[2] * Pf[0, 2]
    g01 = T[0] * Pf[1, 0] + T[1] * Pf[1, 1] + T[2] * Pf[1, 2]
    g10 = B[0] * Pf[0, 0] + B[1] * Pf[0, 1] + B[2] * Pf[0, 2]
    g11 = B[0] * Pf[1, 0] + B[1] * Pf[1, 1] + B[2] * Pf[1, 2]
    out[t] = wp.vec4(wp.float32(g00), wp.float32(g01), wp.float32(g10), wp.float32(g11))


def gradient_frames(atlas, chunk: int = 1 << 20, device="cpu") -> np.ndarray:
    """(R, R, 2, 2) per texel: the (T, B) components of the 3D height gradient from
    (dh/du, dh/dv), i.e. rows T, B of the frame applied to pinv(J)^T (zero off the surface).

    pinv(J) is per triangle; the frame follows the texel's interpolated normal. One Warp
    kernel over the surface texels, in float64 (:func:`gradient_frames_numpy` is its numpy
    twin, ``chunk`` texels at a time), stored float32."""
    a = atlas
    R = a.resolution
    on = np.flatnonzero(a.mask.reshape(-1)).astype(np.int32)
    G = np.zeros((R * R, 2, 2), np.float32)
    if len(on) == 0:
        return G.reshape(R, R, 2, 2)
    F = len(a.jacobian)
    J3 = np.zeros((F, 3, 3))
    J3[:, :, :2] = a.jacobian
    P3 = np.zeros((F, 3, 3))
    P3[:, :2, :] = pinv_jacobian(a.jacobian)
    d = wp.get_device(device)
    # on the host the kernel reads the atlas's arrays and writes G where they are (no copies
    # of 4096^2 images); on a GPU they go up and G comes back
    host = d.is_cpu
    tri = np.ascontiguousarray(a.tri.reshape(-1), np.int32)
    nrm = np.ascontiguousarray(a.normal.reshape(-1, 3), np.float32)
    out = (wp.array(G.reshape(-1, 4), dtype=wp.vec4, device=d, copy=False) if host else
           wp.zeros(R * R, dtype=wp.vec4, device=d))
    wp.launch(gradient_frame_texels, dim=len(on), inputs=[
        wp.array(on, dtype=wp.int32, device=d),
        wp.array(tri, dtype=wp.int32, device=d, copy=not host),
        wp.array(nrm, dtype=wp.vec3, device=d, copy=not host),
        wp.array(J3, dtype=wp.mat33d, device=d), wp.array(P3, dtype=wp.mat33d, device=d)],
        outputs=[out], device=d)
    if not host:
        G[:] = out.numpy().reshape(-1, 2, 2)
    else:
        wp.synchronize_device(d)
    return G.reshape(R, R, 2, 2)


def gradient_frames_numpy(atlas, chunk: int = 1 << 20) -> np.ndarray:
    """:func:`gradient_frames` with numpy, ``chunk`` texels at a time (float64, stored
    float32): the reference the kernel is tested against."""
    a = atlas
    R = a.resolution
    G = np.zeros((R * R, 2, 2), np.float32)
    on = np.flatnonzero(a.mask.reshape(-1))
    tri_all = a.tri.reshape(-1)
    normal = a.normal.reshape(-1, 3)
    P = pinv_jacobian(a.jacobian)                          # (F, 2, 3)
    for k in range(0, len(on), chunk):
        idx = on[k:k + chunk]
        f = tri_all[idx]
        fr = tangent_frames(a.jacobian[f], normal[idx].astype(float))   # (m, 3, 3)
        Pf = P[f]
        for r in (0, 1):
            for c in (0, 1):
                G[idx, r, c] = np.sum(fr[:, r, :] * Pf[:, c, :], axis=1)
    return G.reshape(R, R, 2, 2)


def normal_stencils(atlas, gutter_src, G, gutter=None) -> dict:
    """Per on-surface texel where the plain central difference is not right, flat indices and
    factors of its u and v differences (one-sided where one neighbour is usable, none where
    neither is); a neighbour is usable when on the same island, or a gutter texel filled from
    the partner. ``G``: the gradient frames as four (R, R) planes G00, G01, G10, G11 (kept, not
    copied); ``gutter``: (dst, src) flat gutter texels, if already at hand. Static for an
    atlas, so computed once."""
    a = atlas
    R = a.resolution
    isl = a.island
    on = np.flatnonzero(a.mask.reshape(-1))
    valid_off = (isl < 0) & (gutter_src >= 0)

    def usable(dj, di):
        """(R, R) bool: the neighbour (j + dj, i + di) is inside the image and on the same
        island or a filled gutter texel (whole-image shifts, no gathers)."""
        ok = np.zeros((R, R), bool)
        dst = (slice(max(-dj, 0), R - max(dj, 0)), slice(max(-di, 0), R - max(di, 0)))
        src = (slice(max(dj, 0), R - max(-dj, 0)), slice(max(di, 0), R - max(-di, 0)))
        ok[dst] = (isl[src] == isl[dst]) | valid_off[src]
        return ok.reshape(-1)

    out = {}
    step = 1.0 / R
    for name, (dj, di) in (("u", (0, 1)), ("v", (1, 0))):
        okm, okp = usable(-dj, -di)[on], usable(dj, di)[on]
        fix = ~(okm & okp)     # where the full-image central difference is not right
        d = dj * R + di        # (flat step to the neighbour: inside the image where usable)
        lo = np.where(okm, on - d, on)[fix]
        hi = np.where(okp, on + d, on)[fix]
        k = np.where(okm | okp, 1 / step, 0.0)[fix]
        out[name] = (on[fix].astype(np.int32), lo.astype(np.int32), hi.astype(np.int32),
                     k.astype(np.float32))
    out["G"] = list(G)
    if gutter is None:
        g = gutter_src.reshape(-1)
        dst = np.flatnonzero(g >= 0).astype(np.int32)
        gutter = (dst, g[dst])
    out["gutter_dst"], out["gutter_src"] = gutter
    out["mask"] = a.mask
    return out


def gradient_planes(gradT):
    """The four (R, R) contiguous planes G00, G01, G10, G11 of (R, R, 2, 2) gradient frames."""
    return [np.ascontiguousarray(gradT[..., a_, b_]) for a_ in (0, 1) for b_ in (0, 1)]


def normals_numpy(H, st, strength):
    """(R, R, 3) unit tangent-space normals of the height H (numpy, stencils ``st``)."""
    import cv2

    R = H.shape[0]
    # gutter filled from the partner island; central differences on the whole image (OpenCV),
    # then one-sided ones at the island borders (precomputed stencils)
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
    ms = np.float32(-strength)
    gT = (g00 * du + g01 * dv) * ms
    gB = (g10 * du + g11 * dv) * ms
    inv = 1.0 / np.sqrt(gT * gT + gB * gB + 1.0)
    N = np.empty((R, R, 3), np.float32)
    N[..., 0], N[..., 1], N[..., 2] = gT * inv, gB * inv, inv
    return N


def normals_warp(H, gutter_src, valid, island, gradT, strength, device):
    """(R, R) vec3 Warp array of unit tangent-space normals of the height H (Warp kernels)."""
    R = H.shape[0]
    hf = wp.zeros((R, R), dtype=float, device=device)
    wp.launch(fill_gutter, dim=(R, R), inputs=[H, gutter_src, R, hf], device=device)
    N = wp.zeros((R, R), dtype=wp.vec3, device=device)
    wp.launch(normal_from_height, dim=(R, R), inputs=[hf, valid, island, gradT, strength],
              outputs=[N], device=device)
    return N
