"""The image passes of the maps on the tiles that changed (numpy/OpenCV backend).

The splat (:class:`~dropsim.maps.splat.Splatter`) marks the tiles whose raw height or coverage
it redrew. A change spreads: across seams through the gutter (a gutter texel reads its partner
texel, which can lie anywhere in the atlas), by the bridge blur's radius, and by one texel for
the normal differences. :class:`TiledPasses` follows it stage by stage and recomputes each
stage on the tiles it reached only, keeping every intermediate image between frames:

    raw  --gutter-->  Hg, Cg  --blur, levels, mix-->  H, C (surface texels)  --gutter-->  H, C
         --differences of H-->  N (surface texels)  --gutter, rotated-->  N

H, C and N are the frame's maps themselves: a stage writes only its own texels (the surface's,
or the gutter's), so no image is kept twice.

Each tile is cut out with a border as wide as the blur (indices clamped at the image's edges,
which is OpenCV's BORDER_REPLICATE), the cut-outs are stacked into one tall image and blurred
in one call; only their centres are kept. Where most tiles changed, the whole image is blurred
instead. The result equals that of the whole-image passes (a test compares them).
"""

from __future__ import annotations

import math

import numpy as np

from ..base.threads import side_by_side
from .bridge import close, closing_element, gauss_weights, mix_levels

__all__ = ["TiledPasses", "tile_size"]


def tile_size(resolution: int) -> int | None:
    """The tile edge (texels) the passes use at ``resolution``: 16, 32 or 8, whichever first
    divides it; None when none does (then every pass runs on the whole image)."""
    for t in (16, 32, 8):
        if resolution % t == 0 and resolution >= 2 * t:
            return t
    return None


class TiledPasses:
    """Bridge, normals and gutter of one atlas, recomputed on changed tiles.

    ``st``: the normal stencils (:func:`~dropsim.maps.normal.normal_stencils`); ``gutter``:
    (dst, src, table, which), the gutter texels, their partner texels and the normal
    rotations (:func:`~dropsim.maps.gutter.gutter_rotations`); ``mask``: (R, R) bool, the
    surface texels; ``tile``: the tile edge (it divides R).
    """

    #: above this fraction of tiles a stage runs on the whole image (cheaper than gathers)
    WHOLE = 0.35

    def __init__(self, R: int, tile: int, params, st: dict, gutter, mask):
        self.R, self.T, self.p = R, tile, params
        n = self.n = R // tile
        self.st = st
        # gutter pairs sorted by the tile of their gutter texel, with each tile's range
        g_dst, g_src, self.g_table, g_which = gutter
        dst_tile = self._tile_of(g_dst)
        order = np.argsort(dst_tile, kind="stable")
        self.g_dst, self.g_src, self.g_which = g_dst[order], g_src[order], g_which[order]
        # (as numpy's own index type, and each gutter texel's rotation as three contiguous
        # columns: a gather of neither at every frame)
        self._dst, self._src = self.g_dst.astype(np.intp), self.g_src.astype(np.intp)
        rot = self.g_table[self.g_which]
        self._rot = np.ascontiguousarray(rot.transpose(1, 2, 0))     # (3, 3, pairs)
        self._ch = None
        self.g_start = np.searchsorted(dst_tile[order], np.arange(n * n + 1)).astype(np.int64)
        dep = np.unique(self._tile_of(g_src) * (n * n) + dst_tile)
        self.dep_src, self.dep_dst = dep // (n * n), dep % (n * n)
        self.fix = {k: self._tile_of(st[k][0]) for k in ("u", "v")}
        self.bridge = bool(params.bridge and params.bridge_radius > 0)
        self.r = gauss_weights(params.bridge_radius)[1] if self.bridge else 0
        self.se = closing_element(params.bridge_radius) if self.bridge else None
        self.mask = mask
        self.mask3 = np.repeat(mask[..., None], 3, axis=2)     # (for the normals' copyto)
        self.G = st["G"]
        f32 = np.float32
        z = lambda *s: np.zeros((R, R) + s, f32)     # noqa: E731
        self.Hg, self.Cg = (z(), z()) if self.bridge else (None, None)
        self.du, self.dv = z(), z()
        self.H, self.C, self.N = z(), z(), z(3)        # the frame's maps (gutter filled)
        self.N[..., 2] = 1.0
        self.stats = {"tiles": n * n, "splat": 0, "bridge": 0, "normal": 0}

    # ------------------------------------------------------------------ tiles
    def _tile_of(self, flat):
        flat = np.asarray(flat, np.int64)
        return (flat // self.R // self.T) * self.n + (flat % self.R) // self.T

    def _view(self, img):
        n, T = self.n, self.T
        return img.reshape((n, T, n, T) + img.shape[2:]).swapaxes(1, 2)

    def _spread(self, D):
        """Tiles D and the tiles whose gutter reads from them."""
        out = D.copy()
        out[self.dep_dst[D[self.dep_src]]] = True
        return out

    def _grow(self, D, k):
        if k <= 0:
            return D
        import cv2

        img = D.reshape(self.n, self.n).astype(np.uint8)
        img = cv2.dilate(img, np.ones((2 * k + 1, 2 * k + 1), np.uint8))
        return img.reshape(-1).astype(bool)

    def _crops(self, img, ty, tx, pad):
        """(m, T + 2 pad, T + 2 pad) cut-outs of tiles (ty, tx), borders clamped."""
        a = np.arange(-pad, self.T + pad)
        rows = np.clip(ty[:, None] * self.T + a, 0, self.R - 1)
        cols = np.clip(tx[:, None] * self.T + a, 0, self.R - 1)
        return img[rows[:, :, None], cols[:, None, :]]

    def _many(self, D) -> bool:
        """Whether a stage is cheaper on the whole image than tile by tile."""
        return D.sum() > self.WHOLE * D.size

    def _snap(self, arrs, D):
        """Copies of arrays ``arrs`` on tiles D (the whole arrays when D is most of them)."""
        if self._many(D):
            return [a.copy() for a in arrs]
        t = np.flatnonzero(D)
        return [self._view(a)[t // self.n, t % self.n] for a in arrs]

    def _changed(self, before, arrs, D):
        """Tiles of D where any of ``arrs`` differs from its snapshot ``before``."""
        out = np.zeros(self.n * self.n, bool)
        if not D.any():
            return out
        if self._many(D):
            for b, a in zip(before, arrs):
                ne = (b != a).reshape(self.n, self.T, self.n, self.T, -1)
                out |= ne.any(axis=(1, 3, 4)).reshape(-1)
            return out & D
        t = np.flatnonzero(D)
        for b, a in zip(before, arrs):
            now = self._view(a)[t // self.n, t % self.n]
            out[t[(b != now).reshape(len(t), -1).any(axis=1)]] = True
        return out

    def _affected(self, before, arrs, D, k):
        """Tiles within k texels of a texel of tiles D where any of ``arrs`` differs from its
        snapshot ``before`` (k <= T: the change's extent in its tile decides which
        neighbours it reaches)."""
        n, T = self.n, self.T
        out = np.zeros(n * n, bool)
        if not D.any():
            return out
        if self._many(D):
            ne = np.zeros((self.R, self.R), bool)
            for b, a in zip(before, arrs):
                d = b != a
                ne |= d if d.ndim == 2 else d.any(axis=-1)
            if k > 0:
                import cv2

                ne = cv2.dilate(ne.view(np.uint8), np.ones((2 * k + 1, 2 * k + 1), np.uint8))
            return ne.reshape(n, T, n, T).any(axis=(1, 3)).reshape(-1)
        t = np.flatnonzero(D)
        ne = np.zeros((len(t), T, T), bool)
        for b, a in zip(before, arrs):
            d = b != self._view(a)[t // n, t % n]
            ne |= d if d.ndim == 3 else d.any(axis=-1)
        rows, cols = ne.any(axis=2), ne.any(axis=1)
        has = rows.any(axis=1)
        t, rows, cols = t[has], rows[has], cols[has]
        if k > T:
            out[t] = True
            return self._grow(out, int(math.ceil(k / T)))
        r0, r1 = rows.argmax(1), T - 1 - rows[:, ::-1].argmax(1)
        c0, c1 = cols.argmax(1), T - 1 - cols[:, ::-1].argmax(1)
        ty, tx = t // n, t % n
        reach_y = {-1: r0 - k < 0, 0: np.ones(len(t), bool), 1: r1 + k > T - 1}
        reach_x = {-1: c0 - k < 0, 0: np.ones(len(t), bool), 1: c1 + k > T - 1}
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                y, x = ty + dy, tx + dx
                ok = reach_y[dy] & reach_x[dx] & (y >= 0) & (y < n) & (x >= 0) & (x < n)
                out[y[ok] * n + x[ok]] = True
        return out

    def _gutter_pairs(self, D):
        """(dst, src, sel) of the gutter texels in tiles D: flat texel indices, and which of
        the gutter's pairs they are (None: all, when D is most of the tiles)."""
        if self._many(D):
            return self._dst, self._src, None
        t = np.flatnonzero(D)
        lo, hi = self.g_start[t], self.g_start[t + 1]
        ln = hi - lo
        sel = np.repeat(lo - np.cumsum(ln) + ln, ln) + np.arange(ln.sum())
        return self._dst[sel], self._src[sel], sel

    def _gutter(self, img, D, rotated=False, src_img=None):
        """Gutter texels of ``img`` in tiles D take their partner texel's value, in ``img``
        itself or in ``src_img`` (normals: rotated into the gutter's frame, as
        :func:`.gutter.rotate` does)."""
        dst, src, sel = self._gutter_pairs(D)
        src_img = img if src_img is None else src_img
        if rotated:           # a channel at a time: numpy gathers (k, 3) rows slowly
            if sel is None:   # (the whole gutter's channel indices, made once: half the time)
                if self._ch is None:
                    self._ch = ([self._src * 3 + c for c in range(3)],
                                [self._dst * 3 + c for c in range(3)])
                r, (sc, dc) = self._rot, self._ch
            else:
                r = self._rot[:, :, sel]
                sc, dc = [src * 3 + c for c in range(3)], [dst * 3 + c for c in range(3)]
            flat, out = src_img.reshape(-1), img.reshape(-1)
            n0, n1, n2 = flat[sc[0]], flat[sc[1]], flat[sc[2]]
            for c in range(3):
                out[dc[c]] = r[c, 0] * n0 + r[c, 1] * n1 + r[c, 2] * n2
        else:
            img.reshape(-1)[dst] = src_img.reshape(-1)[src]

    def _put(self, img, D, values):
        """Surface texels of tiles D (or of the whole image) take ``values``."""
        if values.shape[:2] == img.shape[:2]:
            np.copyto(img, values, where=self.mask if img.ndim == 2 else self.mask3)
            return
        t = np.flatnonzero(D)
        ty, tx = t // self.n, t % self.n
        m = self._view(self.mask)[ty, tx]
        v = self._view(img)
        v[ty, tx] = np.where(m if img.ndim == 2 else m[..., None], values, v[ty, tx])

    # ------------------------------------------------------------------ passes
    def run(self, H, C, dirty):
        """Update every stage from the raw images ``H``, ``C`` ((R, R) float32) where the tiles
        of ``dirty`` ((n, n) bool or int) were redrawn; returns (height, coverage, normal) of
        the frame, the passes' own arrays (valid until the next call).

        A stage is recomputed on the tiles that an actual change of the stage before can
        reach (its output is compared before and after), so a redraw that changed nothing
        goes no further."""
        redrawn = np.asarray(dirty).reshape(-1) != 0
        st = self.stats
        # tile masks ((n * n,) bool): redrawn by the splat; near_redraw, within the bridge's
        # reach of it; bridged, where the bridge output may change; near_change, within a
        # tile of a changed one; normals_due, where the normals must be made again
        st["splat"] = int(redrawn.sum())
        st["bridge"] = st["normal"] = 0
        if not redrawn.any():
            return self.H, self.C, self.N
        if self._many(redrawn):                    # most of it: every stage on the whole image
            return self._run_whole(H, C)
        if self.bridge:
            near_redraw = self._spread(redrawn)
            before = self._snap([self.Hg, self.Cg], near_redraw)
            for dst, src in ((self.Hg, H), (self.Cg, C)):
                self._copy(dst, src, redrawn)
                self._gutter(dst, near_redraw, src_img=src)
            bridged = self._affected(before, [self.Hg, self.Cg], near_redraw, self.r)
            before = self._snap([self.H, self.C], bridged)
            self._bridge(H, C, bridged)
        else:
            bridged = redrawn
            before = self._snap([self.H, self.C], bridged)
            for dst, src in ((self.H, H), (self.C, C)):
                self._put(dst, bridged,
                          src if self._many(bridged) else self._tiles(src, bridged))
        st["bridge"] = int(bridged.sum())
        normals_due = self._affected(before[:1], [self.H], bridged, 1)   # what the change reaches
        changed = self._changed(before, [self.H, self.C], bridged)     # tiles that changed
        near_change = self._spread(changed)
        before = self._snap([self.H], near_change)
        self._gutter(self.H, near_change)
        self._gutter(self.C, near_change)
        normals_due |= self._affected(before, [self.H], near_change, 1)
        st["normal"] = int(normals_due.sum())
        before = self._snap([self.N], normals_due)
        self._normals(normals_due)
        normals_changed = self._changed(before, [self.N], normals_due)
        self._gutter(self.N, self._spread(normals_changed), rotated=True)
        return self.H, self.C, self.N

    def _run_whole(self, H, C):
        """Every stage on the whole image, nothing compared."""
        every = np.ones(self.n * self.n, bool)
        self.stats["bridge"] = self.stats["normal"] = int(every.sum())
        if self.bridge:
            for dst, src in ((self.Hg, H), (self.Cg, C)):
                np.copyto(dst, src)
                self._gutter(dst, every, src_img=src)
            self._bridge(H, C, every)
        else:
            np.copyto(self.H, H, where=self.mask)
            np.copyto(self.C, C, where=self.mask)
        self._gutter(self.H, every)
        self._gutter(self.C, every)
        self._normals(every)
        self._gutter(self.N, every, rotated=True)
        return self.H, self.C, self.N

    def _tiles(self, img, D):
        t = np.flatnonzero(D)
        return self._view(img)[t // self.n, t % self.n]

    def _copy(self, dst, src, D):
        """dst = src on tiles D."""
        if self._many(D):
            np.copyto(dst, src)
            return
        t = np.flatnonzero(D)
        self._view(dst)[t // self.n, t % self.n] = self._view(src)[t // self.n, t % self.n]

    def _bridge(self, H, C, B):
        """H, C on the surface texels of tiles B: blur of the gutter-filled coverage and
        height, levels, mixed with the raw H, C."""
        import cv2

        p, r, T = self.p, self.r, self.T
        k = 2 * r + 1
        if not B.any():
            return
        def blur_close(img, binary):      # (the raw coverage is 0 or 1: closed as bytes)
            return (cv2.GaussianBlur(img, (k, k), p.bridge_radius,
                                     borderType=cv2.BORDER_REPLICATE),
                    close(img, self.se, binary))

        if self._many(B):                 # the whole image; coverage and height side by side
            (cb, cc), (hb, hc) = side_by_side(blur_close, (self.Cg, True), (self.Hg, False))
            c2, h2 = mix_levels(H, C, cb, hb, hc, cc, p)
            self._put(self.C, B, c2)
            self._put(self.H, B, h2)
            return
        # each connected group of tiles: its bounding box, with a border as wide as the blur
        # (clamped at the image's edges, where OpenCV replicates as on the whole image)
        n, R = self.n, self.R
        Bt = B.reshape(n, n)
        count, _, boxes, _ = cv2.connectedComponentsWithStats(Bt.view(np.uint8), connectivity=8)
        for x0, y0, w, h, _ in boxes[1:count]:
            rs, re, cs, ce = y0 * T, (y0 + h) * T, x0 * T, (x0 + w) * T
            pr0, pr1, pc0, pc1 = max(rs - r, 0), min(re + r, R), max(cs - r, 0), min(ce + r, R)
            inner = (slice(rs - pr0, re - pr0), slice(cs - pc0, ce - pc0))
            cut = [np.ascontiguousarray(img[pr0:pr1, pc0:pc1]) for img in (self.Cg, self.Hg)]
            (cb, cc), (hb, hc) = ((b[inner], c[inner]) for b, c in
                                  side_by_side(blur_close, (cut[0], True), (cut[1], False)))
            box = (slice(rs, re), slice(cs, ce))
            c2, h2 = mix_levels(H[box], C[box], cb, hb, hc, cc, p)
            put = self.mask[box] & np.repeat(np.repeat(Bt[y0:y0 + h, x0:x0 + w], T, 0), T, 1)
            np.copyto(self.C[box], c2, where=put)
            np.copyto(self.H[box], h2, where=put)

    def _normals(self, Dn):
        """N on the surface texels of tiles Dn: central differences of H (one-sided at island
        borders), to the tangent frame."""
        if not Dn.any():
            return
        half = np.float32(self.R / 2.0)
        whole = self._many(Dn)
        if whole:
            x = np.pad(self.H, 1, mode="edge")
            np.multiply(x[1:-1, 2:] - x[1:-1, :-2], half, out=self.du)
            np.multiply(x[2:, 1:-1] - x[:-2, 1:-1], half, out=self.dv)
        else:
            tn = np.flatnonzero(Dn)
            ty, tx = tn // self.n, tn % self.n
            x = self._crops(self.H, ty, tx, 1)
            self._view(self.du)[ty, tx] = (x[:, 1:-1, 2:] - x[:, 1:-1, :-2]) * half
            self._view(self.dv)[ty, tx] = (x[:, 2:, 1:-1] - x[:, :-2, 1:-1]) * half
        hf = self.H.reshape(-1)
        for d_, key in ((self.du, "u"), (self.dv, "v")):
            idx, lo, hi, kk = self.st[key]
            if not whole:
                sel = Dn[self.fix[key]]
                idx, lo, hi, kk = idx[sel], lo[sel], hi[sel], kk[sel]
            d_.reshape(-1)[idx] = (hf[hi] - hf[lo]) * kk
        if whole:
            du, dv, (g00, g01, g10, g11) = self.du, self.dv, self.G
        else:
            du, dv = self._view(self.du)[ty, tx], self._view(self.dv)[ty, tx]
            g00, g01, g10, g11 = (self._view(g)[ty, tx] for g in self.G)
        ms = np.float32(-self.p.normal_strength)
        gT = (g00 * du + g01 * dv) * ms
        gB = (g10 * du + g11 * dv) * ms
        inv = 1.0 / np.sqrt(gT * gT + gB * gB + 1.0)
        out = np.empty(gT.shape + (3,), np.float32)
        out[..., 0], out[..., 1], out[..., 2] = gT * inv, gB * inv, inv
        self._put(self.N, Dn, out)
