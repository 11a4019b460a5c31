"""The maps' image passes on the WebGPU engine (``MapParams.backend = "wgpu"``).

What :func:`~dropsim.maps.bridge.bridge_numpy` and :func:`~dropsim.maps.normal.normals_numpy`
do, as WGSL programs (``wgsl/``): the raw coverage and height go up as the two planes of one
buffer; the gutter is filled from the partner island (``gutter_fill``), blurred along rows and
columns (``blur``), closed by the bridge's discs (dilation by each disc, then erosion by
each: ``morph_widen`` and ``morph_rows`` in the steps of :func:`~dropsim.maps.bridge.disc_plan`,
as the Warp engine's closing), mixed (``bridge_mix``); the result's gutter is filled again and its normals
taken (``normals``). One submission a frame; the height, coverage and normals come back.
The closing is exact (max and min); the blur's and the levels' float32 sums and powers round
as the GPU rounds them (a test bounds the difference from the numpy engine).
"""

from __future__ import annotations

import numpy as np

from ..maps.bridge import closing_element, disc_plan, gauss_weights
from .engine import engine as default_engine

__all__ = ["MapPasses", "morph_steps", "run_morph"]

_WG = 8            # the programs' workgroups are 8 x 8


def morph_steps(e, se, R: int, erode: int) -> list:
    """The dispatches of a dilation (``erode`` 0) or erosion (1) by the OpenCV disc ``se`` on
    R x R planes: :func:`~dropsim.maps.bridge.disc_plan`'s steps as ("widen", uniform) and
    ("rows", uniform, dys buffer), for :func:`run_morph`."""
    out, first = [], 1
    for d, rows in disc_plan(se):
        if d:
            out.append(("widen", e.uniform(R, d, erode, 0)))
        if rows:
            out.append(("rows", e.uniform(R, erode, first, len(rows)),
                        e.buffer(np.asarray(rows, np.int32))))
            first = 0
    return out


def run_morph(e, groups, steps, x, y, wide):
    """The extreme of ``x`` over a disc into ``y`` by :func:`morph_steps`' ``steps``; ``wide``:
    two spare buffers of x's size for the widened runs (neither x nor y)."""
    runs = x
    for step in steps:
        if step[0] == "widen":
            wider = wide[0] if runs is not wide[0] else wide[1]
            e.run("morph_widen", groups, step[1], runs, wider)
            runs = wider
        else:
            e.run("morph_rows", groups, step[1], runs, step[2], y)


class MapPasses:
    """Bridge and normals of one atlas on the WebGPU engine. ``gutter_src``: (R, R) int32
    partner texel of each gutter texel (-1: none); ``G``: the four (R, R) gradient-frame
    planes; ``params``: the MapParams."""

    def __init__(self, atlas, gutter_src, G, params, eng=None):
        e = self.engine = eng or default_engine()
        R = self.R = atlas.resolution
        n = R * R
        self.p = params
        self.groups = ((R + _WG - 1) // _WG, (R + _WG - 1) // _WG)
        self.on = e.buffer(atlas.mask.astype(np.int32).reshape(-1))
        self.src = e.buffer(np.asarray(gutter_src, np.int32).reshape(-1))
        self.valid = e.buffer((np.asarray(gutter_src) >= 0).astype(np.int32).reshape(-1))
        self.island = e.buffer(atlas.island.astype(np.int32).reshape(-1))
        self.G = e.buffer(np.concatenate([np.asarray(g, np.float32).reshape(-1) for g in G]))
        two = 2 * n * 4
        self.raw, self.g, self.tmp, self.blurred, self.out, self.og = (
            e.buffer(size=two) for _ in range(6))
        self.spare = [e.buffer(size=two), e.buffer(size=two)]
        self.N = e.buffer(size=3 * n * 4)
        self.bridge = bool(params.bridge and params.bridge_radius > 0)
        self.u_res = e.uniform(R, 0, 0, 0)
        if self.bridge:
            w, r = gauss_weights(params.bridge_radius)
            self.w = e.buffer(np.asarray(w, np.float32))
            self.u_blur = [e.uniform(R, r, axis, 0) for axis in (0, 1)]
            discs = closing_element(params.bridge_radius)
            self.discs = [[morph_steps(e, se, R, erode) for erode in (0, 1)] for se in discs]
            self.wide = [e.buffer(size=two), e.buffer(size=two)]
            self.u_mix = e.uniform(R, float(params.levels_black), 1.0 / params.levels_gamma,
                                   float(params.levels_white))
        self.u_normal = e.uniform(R, 1, float(params.normal_strength), 0.0)

    def run(self, H, C):
        """(height, coverage, normal) numpy arrays of the frame from the raw images ``H``,
        ``C`` ((R, R) float32), gutter not yet filled (as the Warp engine's passes give)."""
        self.engine.write(self.raw, np.concatenate([np.asarray(C, np.float32).reshape(-1),
                                                    np.asarray(H, np.float32).reshape(-1)]))
        return self.run_raw(self.raw)

    def run_raw(self, raw):
        """:meth:`run` from a GPU buffer holding the raw coverage and height as two planes
        (what :class:`~dropsim.webgpu.splat.GpuSplat` draws), without a trip to the host."""
        e, R, gr = self.engine, self.R, self.groups
        two = (*gr, 2)
        if self.bridge:
            e.run("gutter_fill", two, self.u_res, raw, self.src, self.g)
            e.run("blur", two, self.u_blur[0], self.g, self.w, self.tmp)
            e.run("blur", two, self.u_blur[1], self.tmp, self.w, self.blurred)
            x, k = self.g, 0
            for erode in (0, 1):             # dilation by each disc, then erosion by each
                for steps in self.discs:
                    y = self.spare[k % 2]
                    run_morph(e, two, steps[erode], x, y, self.wide)
                    x, k = y, k + 1
            e.run("bridge_mix", gr, self.u_mix, raw, self.blurred, x, self.on, self.out)
            result = self.out
        else:
            result = raw
        e.run("gutter_fill", two, self.u_res, result, self.src, self.og)
        e.run("normals", gr, self.u_normal, self.og, self.valid, self.island, self.G, self.N)
        CH = e.read(result, np.float32, (2, R, R))
        N = e.read(self.N, np.float32, (R, R, 3))
        return CH[1].copy(), CH[0].copy(), N
