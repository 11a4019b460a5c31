"""Liquid bridges (paper 3.7): where droplets nearly touch, water fills the gap.

The coverage is blurred (Gaussian, sigma ``bridge_radius`` texels), put through levels (black,
gamma, white on a 0-255 scale), and mixed back: coverage = max(C, L), height = max(H, L * local
mean height). The blur sees across seams: the gutter is filled from the partner island first.
Two implementations: :func:`bridge_numpy` (OpenCV, fastest on a CPU) and :func:`bridge_warp`
(Warp kernels, for CUDA); a test checks that they agree.
"""

from __future__ import annotations

import math

import numpy as np

from ..backend import warp
from .gutter import fill_gutter

wp = warp()

__all__ = ["levels", "gauss_weights", "blur_pass", "bridge_mix", "bridge_numpy", "bridge_warp"]


def levels(x255, black=11.0, gamma=2.35, white=255.0):
    """Photoshop-style levels on a 0-255 scale: ((x - black) / (white - black))^(1 / gamma)."""
    t = np.clip((np.asarray(x255, dtype=np.float32) - black) / (white - black), 0.0, 1.0)
    return t ** (1.0 / gamma)


def gauss_weights(sigma):
    r = max(int(math.ceil(3 * sigma)), 0)
    if r == 0:
        return np.ones(1, np.float32), 0
    x = np.arange(-r, r + 1, dtype=np.float64)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    return (w / w.sum()).astype(np.float32), r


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


def bridge_numpy(H, C, params, gutter_dst, gutter_src, mask):
    """(H, C) after the bridge pass (numpy arrays; ``mask`` float32 1 on the surface)."""
    import cv2

    p = params
    w, r = gauss_weights(p.bridge_radius)
    k = 2 * r + 1
    # the blur must see across seams: fill the gutter from the partner island first
    Cg, Hg = C.copy(), H.copy()
    for arr, src in ((Cg, C), (Hg, H)):
        arr.reshape(-1)[gutter_dst] = src.reshape(-1)[gutter_src]
    cb = cv2.GaussianBlur(Cg, (k, k), p.bridge_radius, borderType=cv2.BORDER_REPLICATE)
    hb = cv2.GaussianBlur(Hg, (k, k), p.bridge_radius, borderType=cv2.BORDER_REPLICATE)
    L = np.zeros_like(cb)
    lit = cb * 255.0 > p.levels_black
    x = (cb[lit] * 255.0 - p.levels_black) / (p.levels_white - p.levels_black)
    L[lit] = np.minimum(x, 1.0) ** (1.0 / p.levels_gamma)
    C = np.maximum(C, L) * mask
    H = np.maximum(H, L * hb / np.maximum(cb, 1e-6)) * mask
    return H, C


def bridge_warp(H, C, params, gutter_src, on, device):
    """(H, C) after the bridge pass (Warp arrays; ``on`` int32 1 on the surface)."""
    p, d = params, device
    R = H.shape[0]
    w, r = gauss_weights(p.bridge_radius)
    ww = wp.array(w, dtype=float, device=d)
    tmp = wp.zeros((R, R), dtype=float, device=d)

    def blur(x):
        out = wp.zeros((R, R), dtype=float, device=d)
        wp.launch(blur_pass, dim=(R, R), inputs=[x, ww, r, 0, tmp], device=d)
        wp.launch(blur_pass, dim=(R, R), inputs=[tmp, ww, r, 1, out], device=d)
        return out

    Cg = wp.zeros((R, R), dtype=float, device=d)
    Hg = wp.zeros((R, R), dtype=float, device=d)
    wp.launch(fill_gutter, dim=(R, R), inputs=[C, gutter_src, R, Cg], device=d)
    wp.launch(fill_gutter, dim=(R, R), inputs=[H, gutter_src, R, Hg], device=d)
    cb, hb = blur(Cg), blur(Hg)
    C2 = wp.zeros((R, R), dtype=float, device=d)
    H2 = wp.zeros((R, R), dtype=float, device=d)
    wp.launch(bridge_mix, dim=(R, R),
              inputs=[C, cb, H, hb, p.levels_black, 1.0 / p.levels_gamma, p.levels_white, on],
              outputs=[C2, H2], device=d)
    return H2, C2
