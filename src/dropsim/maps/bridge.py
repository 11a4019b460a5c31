"""Liquid bridges (paper 3.7): where droplets nearly touch, water fills the gap.

The coverage is blurred (Gaussian, sigma ``bridge_radius`` texels), put through levels (black,
gamma, white on a 0-255 scale), and mixed back: coverage = max(C, min(L, close(C))), height =
max(H, min(L * local mean height, close(H))). ``close`` is a morphological closing (a dilation
then an erosion) with a disc of radius ``closing_radius`` (half the blur's reach): it fills
the gaps between droplets narrower than about its diameter and leaves a lone droplet exactly
as it is (a closing does not change a profile that falls from its centre), so an isolated
drop keeps a height that falls monotonically to zero at its contact line, with no brim of
blurred water round it, while two drops close together are joined by a bridge. The blur and
the closing see across seams: the gutter is filled from the partner island first.
Two implementations: :func:`bridge_numpy` (OpenCV, fastest on a CPU) and :func:`bridge_warp`
(Warp kernels, for CUDA); a test checks that they agree.
"""

from __future__ import annotations

import math

import numpy as np

from ..backend import warp
from .gutter import fill_gutter

wp = warp()

__all__ = ["levels", "gauss_weights", "closing_radius", "closing_element", "blur_pass",
           "morph_warp", "disc_plan", "device_plan", "bridge_mix", "bridge_numpy", "bridge_warp",
           "mix_levels"]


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


def closing_radius(sigma) -> int:
    """Radius (texels) of the bridge's closing disc: half the blur's reach (3 sigma), so that
    the closing (reach twice its radius) needs no wider border than the blur."""
    return gauss_weights(sigma)[1] // 2


#: the widest disc the closing takes in one pass: a wider one is a sequence of discs whose
#: radii add up to its radius (dilating by one disc and then another dilates by the disc of
#: their summed radius, to a texel), so the closing's cost grows with its radius, not with its
#: area (a 64-texel bridge_radius took 3.3 s a frame at 512^2 with one 193x193 disc)
MAX_PASS_RADIUS = 8


def closing_parts(rc: int) -> list[int]:
    """Radii of the discs, each at most :data:`MAX_PASS_RADIUS`, that add up to ``rc``."""
    if rc <= 0:
        return []
    n = -(-rc // MAX_PASS_RADIUS)
    return [rc // n + (1 if k < rc % n else 0) for k in range(n)]


def closing_element(sigma):
    """The closing's discs as OpenCV makes them (uint8, 2 r + 1 squares), one a pass
    (:func:`closing_parts`)."""
    import cv2

    return [cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            for r in closing_parts(closing_radius(sigma))]


def close(img, ses, binary: bool = False):
    """Morphological closing with OpenCV: dilation by each disc of ``ses`` in turn, then
    erosion by each; outside the image counts as nothing (neither raises a maximum nor lowers
    a minimum), as in :func:`morph_warp`. ``binary``: ``img`` holds only 0 and 1 (the raw
    coverage), and the closing runs on bytes (the same values, about 4x fewer bytes moved;
    an image with another value gives a wrong result: the caller vouches for it)."""
    import cv2

    if not ses:
        return img
    out = (img != 0).view(np.uint8) if binary else img
    for se in ses:
        out = cv2.dilate(out, se)                        # the default border is neutral
    for se in ses:
        out = cv2.erode(out, se)
    return out.astype(np.float32) if binary else out


def mix_levels(h0, c0, cb, hb, hc, cc, params):
    """The bridge's mix: levels L of the blurred coverage ``cb``; coverage max(c0, min(L,
    cc)), height max(h0, min(L hb / cb, hc)) with ``cc``, ``hc`` the closings."""
    p = params
    # (unlit texels, cb * 255 <= black, have x <= 0: clipped to 0, they give L = 0)
    L = cb * 255.0
    L -= p.levels_black
    L /= p.levels_white - p.levels_black
    np.clip(L, 0.0, 1.0, out=L)
    np.power(L, 1.0 / p.levels_gamma, out=L)
    # (the same operations in the same order, into three buffers: at 2048^2 each temporary
    # is 16 MB of memory traffic)
    c2 = np.minimum(L, cc)
    np.maximum(c0, c2, out=c2)
    mean = np.maximum(cb, 1e-6)
    np.multiply(L, hb, out=L)
    np.divide(L, mean, out=L)
    np.minimum(L, hc, out=L)
    return c2, np.maximum(h0, L, out=L)


@wp.func
def _extreme(a: float, b: float, erode: int):
    if erode == 0:
        return wp.max(a, b)
    return wp.min(a, b)


@wp.kernel
def widen_rows(src: wp.array2d(dtype=float), d: int, erode: int, dst: wp.array2d(dtype=float)):
    """``dst[j, i]`` = the extreme of ``src[j, i - d]``, ``src[j, i]``, ``src[j, i + d]``: a row
    extreme over half-width w' made one over w' + d (exact while d <= 2 w' + 1). An index past
    the border is clamped to it, which is exact: the clamped texel's run lies inside the wider
    one and inside the image."""
    j, i = wp.tid()
    n = src.shape[1]
    a = src[j, wp.max(i - d, 0)]
    b = src[j, wp.min(i + d, n - 1)]
    dst[j, i] = _extreme(_extreme(a, src[j, i], erode), b, erode)


@wp.kernel
def extreme_rows(runs: wp.array2d(dtype=float), dys: wp.array(dtype=int), erode: int,
                 first: int, out: wp.array2d(dtype=float)):
    """``out[j, i]`` = the extreme of itself (none when ``first``) and of ``runs[j + dy, i]``
    for the disc's rows ``dy`` whose run has the half-width ``runs`` was made with; rows outside
    the image are left out, as OpenCV's default morphology border."""
    j, i = wp.tid()
    n = runs.shape[0]
    acc = out[j, i]
    if first == 1:
        acc = 3.0e38
        if erode == 0:
            acc = -3.0e38
    for k in range(dys.shape[0]):
        jj = j + dys[k]
        if jj >= 0 and jj < n:
            acc = _extreme(acc, runs[jj, i], erode)
    out[j, i] = acc


def disc_plan(se) -> list[tuple[int, list[int]]]:
    """How :func:`morph_warp` takes the extreme over a disc (an OpenCV element whose every row
    is one run of texels centred on the middle column): [(d, rows)], widening the row runs by
    d (:func:`widen_rows`) and then taking the rows ``rows`` (offsets dy) whose run has the
    half-width reached (empty for a step on the way). About 3 reads a step and one a row,
    instead of one per texel of the disc (about 200 at radius 8); the same values."""
    r = se.shape[0] // 2
    by_width = {}
    for y in range(se.shape[0]):
        xs = np.nonzero(se[y])[0]
        if len(xs):
            assert xs.min() + xs.max() == 2 * r and len(xs) == xs.max() - xs.min() + 1, se
            by_width.setdefault(int(xs.max()) - r, []).append(y - r)
    plan, w = [], 0
    for target in sorted(by_width):
        while w < target:
            d = min(target - w, 2 * w + 1)
            w += d
            plan.append((d, by_width[w] if w == target else []))
        if target == 0:
            plan.append((0, by_width[0]))
    return plan


def morph_warp(x, plan, erode: int, device):
    """Dilation (``erode`` 0: the maximum) or erosion (1: the minimum) of the Warp array ``x`` by
    a disc, given by its :func:`device_plan`, as ``cv2.dilate``/``cv2.erode`` with their default
    border."""
    R0, R1 = x.shape
    out = wp.empty((R0, R1), dtype=float, device=device)
    spare = [wp.empty((R0, R1), dtype=float, device=device) for _ in range(2)]
    runs, first = x, 1
    for d, rows in plan:
        if d:                                 # (the runs into whichever spare they are not)
            wider = spare[0] if runs is not spare[0] else spare[1]
            wp.launch(widen_rows, dim=(R0, R1), inputs=[runs, d, erode, wider], device=device)
            runs = wider
        if rows is not None:
            wp.launch(extreme_rows, dim=(R0, R1), inputs=[runs, rows, erode, first, out],
                      device=device)
            first = 0
    return out


def device_plan(se, device):
    """:func:`disc_plan` with each step's rows as a Warp array on ``device`` (None: none)."""
    return [(d, wp.array(np.asarray(rows, np.int32), dtype=int, device=device) if rows else None)
            for d, rows in disc_plan(se)]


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
               cclose: wp.array2d(dtype=float), hclose: wp.array2d(dtype=float),
               black: float, inv_gamma: float, white: float, on: wp.array2d(dtype=wp.int32),
               # outputs
               cov_out: wp.array2d(dtype=float), h_out: wp.array2d(dtype=float)):
    j, i = wp.tid()
    if on[j, i] == 0:
        cov_out[j, i] = 0.0
        h_out[j, i] = 0.0
        return
    L = float(0.0)
    if cblur[j, i] * 255.0 > black:
        x = wp.min((cblur[j, i] * 255.0 - black) / (white - black), 1.0)
        L = wp.pow(x, inv_gamma)
    mean_h = hblur[j, i] / wp.max(cblur[j, i], 1.0e-6)
    cov_out[j, i] = wp.max(cov[j, i], wp.min(L, cclose[j, i]))
    h_out[j, i] = wp.max(height[j, i], wp.min(L * mean_h, hclose[j, i]))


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
    se = closing_element(p.bridge_radius)
    C2, H2 = mix_levels(H, C, cb, hb, close(Hg, se), close(Cg, se, binary=True), p)
    return H2 * mask, C2 * mask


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
    plans = [device_plan(se, d) for se in closing_element(p.bridge_radius)]

    def closing(x):
        for erode in (0, 1):                 # dilation by each disc, then erosion by each
            for plan in plans:
                x = morph_warp(x, plan, erode, d)
        return x

    C2 = wp.zeros((R, R), dtype=float, device=d)
    H2 = wp.zeros((R, R), dtype=float, device=d)
    wp.launch(bridge_mix, dim=(R, R),
              inputs=[C, cb, H, hb, closing(Cg), closing(Hg), p.levels_black,
                      1.0 / p.levels_gamma, p.levels_white, on],
              outputs=[C2, H2], device=d)
    return H2, C2
