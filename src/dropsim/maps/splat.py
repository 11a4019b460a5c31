"""Splat (paper 3.6): every surface droplet of a body drawn into its atlas as its profile over
its contact disc.

A sliding drop's footprint is stretched along its velocity (``MapParams.elongation``,
:func:`footprint_axes`): longer and thinner at the same height as the capillary number grows
(Le Grand, Daerr & Limat 2005), its area and volume kept, round again when it stops.

The profile is the droplet's spherical cap, or the paper's cone (eqs. 26-29), with the
footprint measured in metres through J, so droplets on stretched islands come out round on the
model. The part of a footprint that falls off its island is drawn on the partner island
(eq. 25), around the droplet's centre carried across the seam by the hinge map. Overlaps keep
the higher surface. The droplet's size comes from the shape law of
:mod:`dropsim.physics.shape` with the body's material (:func:`drop_shape`).
"""

from __future__ import annotations

import math

import numpy as np

from ..backend import warp
from ..params import MapParams, SurfaceParams, choice_code
from ..physics.model import mat32
from ..physics.pool import SURFACE, Pool
from ..physics.shape import cap_factor, wp_contact_radius

wp = warp()

#: kernel codes of MapParams.profile
PROFILE_CAP = choice_code(MapParams, "profile", "cap")
PROFILE_PAPER = choice_code(MapParams, "profile", "paper")

__all__ = ["PaintModel", "DropShape", "Footprints", "Splatter", "paint_model", "drop_shape",
           "find_changes", "splat_droplets", "footprint_axes", "corner_speed"]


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


@wp.struct
class DropShape:
    """The shape law of one body's droplets: mass -> contact radius, cap height."""

    rho: float
    cap_factor: float
    sin_theta: float
    cos_theta: float
    radius_law: int
    paper_k: float
    stretch: float           # MapParams.elongation - 1 (0: round at every speed)
    ca_speed: float          # m/s: the speed of the corner threshold, gamma Ca* / eta


#: ln(L / l) of the Cox-Voinov law (the drop's size over the contact line's microscopic cut-off)
COX_VOINOV_LOG = 10.0


def corner_speed(material, water) -> float:
    """Speed (m/s) at which a sliding drop's rear would form a corner: the capillary number
    Ca* = theta_r^3 / (9 ln(L/l)) at which the receding dynamic angle of the Cox-Voinov law,
    theta_d^3 = theta_r^3 - 9 Ca ln(L/l), vanishes (Le Grand, Daerr & Limat 2005 see the
    corner there), times gamma / eta."""
    th_r = math.radians(material.receding_angle)
    return th_r ** 3 / (9.0 * COX_VOINOV_LOG) * water.surface_tension / water.viscosity


def drop_shape(material, water, surface, params: MapParams | None = None) -> DropShape:
    """The :class:`DropShape` of droplets on a body of ``material``."""
    th = math.radians(material.contact_angle)
    sh = DropShape()
    sh.rho = water.density
    sh.cap_factor = float(cap_factor(th))
    sh.sin_theta, sh.cos_theta = math.sin(th), math.cos(th)
    sh.radius_law = choice_code(SurfaceParams, "radius_law", surface.radius_law)
    sh.paper_k = surface.paper_radius_per_mass
    sh.stretch = (params.elongation - 1.0) if params is not None else 0.0
    sh.ca_speed = corner_speed(material, water)
    return sh


def footprint_axes(speed, stretch, ca_speed):
    """(front, rear, across) scale factors of a sliding drop's footprint (host twin of
    :func:`wp_footprint_axes`; ``stretch`` and ``ca_speed`` as in :class:`DropShape`). Its
    aspect, length over width, is A = 1 + stretch min(speed /
    ca_speed, 1): 1 at rest, growing linearly with the capillary number up to the corner
    threshold (corners and pearls past it are not drawn). The footprint is two half-ellipses
    on the drop's direction, with semi-axes a front and a rear along it and a / across
    across it (a the round footprint's contact radius): across = sqrt(A), front + rear =
    2 sqrt(A), the rear longer by TAIL of the stretch (a rounded front, a tapering tail).
    Its area is the round footprint's, so at the cap's height its volume is the drop's."""
    A = 1.0 + stretch * min(float(speed) / ca_speed, 1.0) if ca_speed > 0 else 1.0
    sc = math.sqrt(A)
    k = TAIL * (sc - 1.0) / sc
    return sc * (1.0 - k), sc * (1.0 + k), sc


#: how much longer a sliding drop's tail is than its front, at the aspect's growth
TAIL = 0.5


@wp.func
def wp_footprint_axes(speed: float, shape: DropShape) -> wp.vec3:
    """(front, rear, across) of :func:`footprint_axes`."""
    A = float(1.0)
    if shape.ca_speed > 0.0:
        A = 1.0 + shape.stretch * wp.min(speed / shape.ca_speed, 1.0)
    sc = wp.sqrt(A)
    k = TAIL * (sc - 1.0) / sc
    return wp.vec3(sc * (1.0 - k), sc * (1.0 + k), sc)


def paint_model(atlas, face_offset: int, device) -> PaintModel:
    """The atlas tables the splat reads, on ``device``; the body's faces are
    ``face_offset .. face_offset + F - 1`` in the pool."""
    a, d = atlas, device
    pm = PaintModel()
    pm.res, pm.n_faces, pm.face_offset = a.resolution, len(a.faces), face_offset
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
    return pm


@wp.func
def cap_profile(d: float, a: float, Rs: float, h0: float, profile: int) -> float:
    if profile == PROFILE_PAPER:
        return h0 * (1.0 - d / a)
    return wp.sqrt(wp.max(Rs * Rs - d * d, 0.0)) - (Rs - h0)


@wp.func
def disc_box(pm: PaintModel, c: wp.vec2, J: mat32, a: float) -> wp.vec4i:
    """Texel window (i0, i1, j0, j1) holding a contact disc of metric radius a centred at uv c
    (empty, i1 < i0, where the face's metric is degenerate)."""
    ju = wp.vec3(J[0, 0], J[1, 0], J[2, 0])
    jv = wp.vec3(J[0, 1], J[1, 1], J[2, 1])
    g00 = wp.dot(ju, ju)
    g01 = wp.dot(ju, jv)
    g11 = wp.dot(jv, jv)
    tr = g00 + g11
    det = g00 * g11 - g01 * g01
    lam = 0.5 * tr - wp.sqrt(wp.max(0.25 * tr * tr - det, 0.0))
    if lam <= 0.0:
        return wp.vec4i(0, -1, 0, -1)
    res = pm.res
    r_t = int(wp.ceil(a / wp.sqrt(lam) * float(res))) + 1
    ci = int(wp.floor(c[0] * float(res)))
    cj = int(wp.floor(c[1] * float(res)))
    return wp.vec4i(wp.max(ci - r_t, 0), wp.min(ci + r_t, res - 1), wp.max(cj - r_t, 0),
                    wp.min(cj + r_t, res - 1))


@wp.func
def splat_disc(pm: PaintModel, c: wp.vec2, J: mat32, isl: int, a: float, Rs: float, h0: float,
               profile: int, box: wp.vec4i, dirty: wp.array2d(dtype=wp.int32), tile: int,
               t: wp.vec3, axes: wp.vec3,
               height: wp.array2d(dtype=float), cover: wp.array2d(dtype=float)):
    """Draw one contact disc of metric radius a centred at uv c, on the texels of island isl
    inside ``box`` that lie in dirty tiles; a sliding drop's (``axes`` (front, rear, across)
    not 1) is stretched along its direction ``t`` (object space): the distance from the
    centre measured in the half-ellipse's axes."""
    ju = wp.vec3(J[0, 0], J[1, 0], J[2, 0])
    jv = wp.vec3(J[0, 1], J[1, 1], J[2, 1])
    res = pm.res
    round_ = axes[2] == 1.0
    for j in range(box[2], box[3] + 1):
        for i in range(box[0], box[1] + 1):
            if pm.island[j, i] != isl or dirty[j // tile, i // tile] == 0:
                continue
            du = (float(i) + 0.5) / float(res) - c[0]
            dv = (float(j) + 0.5) / float(res) - c[1]
            o = ju * du + jv * dv
            d = float(0.0)
            if round_:
                d = wp.length(o)
            else:
                x = wp.dot(o, t)
                y2 = wp.max(wp.dot(o, o) - x * x, 0.0)
                sx = axes[0]
                if x < 0.0:
                    sx = axes[1]
                d = wp.sqrt((x / sx) * (x / sx) + y2 * axes[2] * axes[2])
            if d < a:
                wp.atomic_max(height, j, i, cap_profile(d, a, Rs, h0, profile))
                wp.atomic_max(cover, j, i, 1.0)


@wp.func
def mark_box(box: wp.vec4i, tile: int, dirty: wp.array2d(dtype=wp.int32)):
    if box[1] < box[0]:
        return
    for tj in range(box[2] // tile, box[3] // tile + 1):
        for ti in range(box[0] // tile, box[1] // tile + 1):
            dirty[tj, ti] = 1


@wp.func
def box_is_dirty(box: wp.vec4i, tile: int, dirty: wp.array2d(dtype=wp.int32)) -> int:
    if box[1] < box[0]:
        return 0
    for tj in range(box[2] // tile, box[3] // tile + 1):
        for ti in range(box[0] // tile, box[1] // tile + 1):
            if dirty[tj, ti] != 0:
                return 1
    return 0


@wp.struct
class Footprints:
    """What the painter drew of each slot at its last paint: whether it was drawn (on), the
    state it was drawn from (uv, mass, face of the body) and its discs (up to 3: its own and
    the parts carried across seams; face -1 = none) with their texel windows."""

    on: wp.array(dtype=wp.int32)
    uv: wp.array(dtype=wp.vec2)
    mass: wp.array(dtype=wp.float64)
    face: wp.array(dtype=wp.int32)
    disc_c: wp.array2d(dtype=wp.vec2)
    disc_f: wp.array2d(dtype=wp.int32)
    box: wp.array2d(dtype=wp.vec4i)
    id: wp.array(dtype=wp.int32)
    # a sliding drop's footprint: its direction (object space) and (front, rear, across)
    dir: wp.array(dtype=wp.vec3)
    axes: wp.array(dtype=wp.vec3)
    # strokes: a droplet that moved on its island since the last paint, from its old to its
    # new uv, with its contact radius in uv units (for the wetness it leaves on the way)
    n_strokes: wp.array(dtype=wp.int32)
    stroke: wp.array(dtype=wp.vec4)
    stroke_r: wp.array(dtype=float)
    stroke_isl: wp.array(dtype=wp.int32)


@wp.func
def seam_edge(pm: PaintModel, c: wp.vec2, ju: wp.vec3, jv: wp.vec3, a: float, isl: int,
              skip: int) -> int:
    """A border edge of island isl under the rim of the disc (not ``skip``; -1: none)."""
    res = pm.res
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
        if h == skip:
            continue
        return h
    return -1


@wp.func
def across(pm: PaintModel, h: int, c: wp.vec2) -> wp.vec2:
    """The disc centre c carried across border edge h onto the partner island (eq. 25)."""
    ua = pm.he_uv[2 * h]
    ub = pm.he_uv[2 * h + 1]
    ab = ub - ua
    t = wp.clamp(wp.dot(c - ua, ab) / wp.dot(ab, ab), 0.0, 1.0)
    Q = ua + t * ab
    Q2 = pm.he_twin_uv[2 * h] + t * (pm.he_twin_uv[2 * h + 1] - pm.he_twin_uv[2 * h])
    return Q2 + pm.he_map[h] * (c - Q)


@wp.kernel
def find_changes(pm: PaintModel, shape: DropShape, pool: Pool, full: int, tile: int,
                 fp: Footprints, dirty: wp.array2d(dtype=wp.int32)):
    """Per slot: if what it would draw differs from what it drew (moved, grew, appeared, left,
    ``full``), mark the tiles of its old and new discs dirty and record the new footprint."""
    i = wp.tid()
    on = int(0)
    f = int(-1)
    if pool.phase[i] == SURFACE:
        f = pool.face[i] - pm.face_offset
        if f >= 0 and f < pm.n_faces:
            on = 1
    axes = wp.vec3(1.0)
    tdir = wp.vec3(0.0)
    if on == 1 and shape.stretch > 0.0:
        v = pool.velocity[i]
        sp = wp.length(v)
        if sp > 0.0:
            axes = wp_footprint_axes(sp, shape)
            tdir = v / sp
    if full == 0 and on == fp.on[i]:
        if on == 0:
            return
        if pool.uv[i] == fp.uv[i] and pool.mass[i] == fp.mass[i] and f == fp.face[i] and \
                axes == fp.axes[i] and tdir == fp.dir[i]:
            return
    if fp.on[i] == 1:
        for k in range(3):
            if fp.disc_f[i, k] >= 0:
                mark_box(fp.box[i, k], tile, dirty)
        # the same droplet, still on the same island: a stroke of wetness along its path
        if on == 1 and fp.id[i] == pool.id[i] and fp.face[i] >= 0:
            isl = pm.face_island[f]
            moved = wp.length(pool.uv[i] - fp.uv[i]) > 0.0
            if pm.face_island[fp.face[i]] == isl and moved:
                J = pm.face_J[f]
                ju = wp.vec3(J[0, 0], J[1, 0], J[2, 0])
                jv = wp.vec3(J[0, 1], J[1, 1], J[2, 1])
                scale = wp.sqrt(wp.max(wp.length(wp.cross(ju, jv)), 1.0e-30))   # m per uv
                a0 = wp_contact_radius(pool.mass[i], shape.rho, shape.cap_factor,
                                       shape.sin_theta, shape.radius_law, shape.paper_k)
                k = wp.atomic_add(fp.n_strokes, 0, 1)
                if k < fp.stroke.shape[0]:
                    o = fp.uv[i]
                    c0 = pool.uv[i]
                    fp.stroke[k] = wp.vec4(o[0], o[1], c0[0], c0[1])
                    fp.stroke_r[k] = a0 / scale
                    fp.stroke_isl[k] = isl
    fp.on[i] = on
    fp.id[i] = pool.id[i]
    for k in range(3):
        fp.disc_f[i, k] = -1
    if on == 0:
        return
    c = pool.uv[i]
    fp.uv[i] = c
    fp.mass[i] = pool.mass[i]
    fp.face[i] = f
    fp.axes[i] = axes
    fp.dir[i] = tdir
    # (the windows and the seams' search reach the footprint's longest semi-axis)
    a = wp_contact_radius(pool.mass[i], shape.rho, shape.cap_factor, shape.sin_theta,
                          shape.radius_law, shape.paper_k) * wp.max(axes[1], 1.0)
    J = pm.face_J[f]
    fp.disc_c[i, 0] = c
    fp.disc_f[i, 0] = f
    fp.box[i, 0] = disc_box(pm, c, J, a)
    mark_box(fp.box[i, 0], tile, dirty)
    # parts of the footprint beyond the island's border: the border edges under its rim
    ju = wp.vec3(J[0, 0], J[1, 0], J[2, 0])
    jv = wp.vec3(J[0, 1], J[1, 1], J[2, 1])
    isl = pm.face_island[f]
    e1 = seam_edge(pm, c, ju, jv, a, isl, -1)
    e2 = int(-1)
    if e1 >= 0:
        e2 = seam_edge(pm, c, ju, jv, a, isl, e1)
    for n in range(2):
        h = e1
        if n == 1:
            h = e2
        if h < 0:
            continue
        c2 = across(pm, h, c)
        f2 = pm.he_face[pm.he_twin[h]]
        fp.disc_c[i, n + 1] = c2
        fp.disc_f[i, n + 1] = f2
        fp.box[i, n + 1] = disc_box(pm, c2, pm.face_J[f2], a)
        mark_box(fp.box[i, n + 1], tile, dirty)


@wp.kernel
def clear_dirty(dirty: wp.array2d(dtype=wp.int32), tile: int, height: wp.array2d(dtype=float),
                cover: wp.array2d(dtype=float)):
    j, i = wp.tid()
    if dirty[j // tile, i // tile] != 0:
        height[j, i] = 0.0
        cover[j, i] = 0.0


@wp.kernel
def splat_droplets(pm: PaintModel, shape: DropShape, profile: int, fp: Footprints, tile: int,
                   dirty: wp.array2d(dtype=wp.int32),
                   # outputs
                   height: wp.array2d(dtype=float), cover: wp.array2d(dtype=float)):
    """Draw the recorded footprints of every slot into the dirty tiles (overlaps keep the
    higher surface)."""
    i = wp.tid()
    if fp.on[i] == 0:
        return
    a = float(-1.0)
    Rs = float(0.0)
    h0 = float(0.0)
    for k in range(3):
        f = fp.disc_f[i, k]
        if f < 0:
            continue
        box = fp.box[i, k]
        if box_is_dirty(box, tile, dirty) == 0:
            continue
        if a < 0.0:
            a = wp_contact_radius(fp.mass[i], shape.rho, shape.cap_factor, shape.sin_theta,
                                  shape.radius_law, shape.paper_k)
            Rs = a / shape.sin_theta
            h0 = Rs * (1.0 - shape.cos_theta)
        splat_disc(pm, fp.disc_c[i, k], pm.face_J[f], pm.face_island[f], a, Rs, h0, profile,
                   box, dirty, tile, fp.dir[i], fp.axes[i], height, cover)


#: the wet film a moving droplet leaves: its peak (a film, a little less than where water
#: stands) and the blur of its edges (texels)
STROKE_PEAK, STROKE_SOFT = 0.85, 1.0


#: the stroke profile's erf, tabulated on [0, ERF_TOP] in ERF_STEPS steps and interpolated
#: linearly (error < 5e-7; two erf calls a texel were two thirds of the strokes' time)
ERF_TOP, ERF_STEPS = 4.0, 2048


def erf_numbers() -> np.ndarray:
    """erf on [0, ERF_TOP] at ERF_STEPS + 2 points (the last repeated), float32."""
    x = np.linspace(0.0, ERF_TOP, ERF_STEPS + 1)
    return np.array([math.erf(t) for t in x] + [math.erf(ERF_TOP)], np.float32)


def erf_table(device):
    """:func:`erf_numbers` on ``device``."""
    return wp.array(erf_numbers(), dtype=float, device=device)


@wp.func
def erf_lookup(table: wp.array(dtype=float), x: float) -> float:
    """erf(x) from :func:`erf_table` (1 beyond the table: erf(4) = 1 - 1.5e-8)."""
    a = wp.abs(x)
    if a >= ERF_TOP:
        return wp.sign(x)
    u = a * (float(ERF_STEPS) / ERF_TOP)
    k = int(u)
    f = u - float(k)
    e = table[k] + f * (table[k + 1] - table[k])
    if x < 0.0:
        return -e
    return e


@wp.func
def stroke_wetness(d: float, r: float, table: wp.array(dtype=float)) -> float:
    """The wetness of a stroke of half-width r at distance d (texels) from its path: a band
    of width 2 r blurred by a Gaussian of sigma STROKE_SOFT, across its length (at least a
    texel wide)."""
    rr = wp.max(r, 0.5)
    s = 1.0 / (1.4142135623730951 * STROKE_SOFT)
    a = (rr - d) * s
    b = (rr + d) * s
    if a > ERF_TOP:                          # (inside the band)
        return STROKE_PEAK
    return STROKE_PEAK * 0.5 * (erf_lookup(table, a) + erf_lookup(table, b))


@wp.kernel
def sweep_strokes(fp: Footprints, res: int, island: wp.array2d(dtype=wp.int32),
                  table: wp.array(dtype=float), wet: wp.array2d(dtype=float)):
    """Wet the path of each stroke (:class:`Footprints`): every texel of the stroke's island
    within reach of the segment from its old to its new centre takes the larger of its
    wetness and :func:`stroke_wetness` (a max: the order of the strokes does not matter)."""
    k = wp.tid()
    if k >= wp.min(fp.n_strokes[0], fp.stroke.shape[0]):
        return
    st = fp.stroke[k]
    R = float(res)
    p0 = wp.vec2(st[0] * R - 0.5, st[1] * R - 0.5)
    p1 = wp.vec2(st[2] * R - 0.5, st[3] * R - 0.5)
    r = fp.stroke_r[k] * R
    seg = p1 - p0
    L2 = wp.dot(seg, seg)
    if not (wp.isfinite(r) and wp.isfinite(L2)) or r <= 0.0 or L2 > (0.25 * R) * (0.25 * R):
        return                               # (a jump, not a slide)
    isl = fp.stroke_isl[k]
    reach = wp.max(r, 0.5) + 3.0 * STROKE_SOFT
    i0 = wp.max(int(wp.floor(wp.min(p0[0], p1[0]) - reach)), 0)
    i1 = wp.min(int(wp.ceil(wp.max(p0[0], p1[0]) + reach)) + 1, res)
    j0 = wp.max(int(wp.floor(wp.min(p0[1], p1[1]) - reach)), 0)
    j1 = wp.min(int(wp.ceil(wp.max(p0[1], p1[1]) + reach)) + 1, res)
    for j in range(j0, j1):
        for i in range(i0, i1):
            # (a stroke is never wetter than STROKE_PEAK: where the wetness is already that,
            # the max leaves it as it is)
            if island[j, i] != isl or wet[j, i] >= STROKE_PEAK:
                continue
            q = wp.vec2(float(i), float(j)) - p0
            t = float(0.0)
            if L2 > 0.0:
                t = wp.clamp(wp.dot(q, seg) / L2, 0.0, 1.0)
            d = wp.length(q - seg * t)
            if d < reach:
                wp.atomic_max(wet, j, i, stroke_wetness(d, r, table))


class Splatter:
    """The splat stage of one painter: the raw (height, coverage) images, kept between frames,
    and what each slot drew. :meth:`update` redraws only the tiles (``tile`` texels square)
    that a changed slot touches, before or after its change, unless ``full``."""

    def __init__(self, pm: PaintModel, shape: DropShape, profile: str, capacity: int, device,
                 tile: int = 32):
        d, R = device, pm.res
        self.pm, self.shape, self.device, self.tile = pm, shape, d, int(tile)
        self.profile = choice_code(MapParams, "profile", profile)
        nt = (R + self.tile - 1) // self.tile
        self.dirty = wp.zeros((nt, nt), dtype=wp.int32, device=d)
        self.height = wp.zeros((R, R), dtype=float, device=d)
        self.cover = wp.zeros((R, R), dtype=float, device=d)
        fp = Footprints()
        fp.on = wp.zeros(capacity, dtype=wp.int32, device=d)
        fp.uv = wp.zeros(capacity, dtype=wp.vec2, device=d)
        fp.mass = wp.zeros(capacity, dtype=wp.float64, device=d)
        fp.face = wp.zeros(capacity, dtype=wp.int32, device=d)
        fp.disc_c = wp.zeros((capacity, 3), dtype=wp.vec2, device=d)
        fp.disc_f = wp.full((capacity, 3), -1, dtype=wp.int32, device=d)
        fp.box = wp.zeros((capacity, 3), dtype=wp.vec4i, device=d)
        fp.id = wp.full(capacity, -1, dtype=wp.int32, device=d)
        fp.dir = wp.zeros(capacity, dtype=wp.vec3, device=d)
        fp.axes = wp.full(capacity, wp.vec3(1.0), dtype=wp.vec3, device=d)
        fp.n_strokes = wp.zeros(1, dtype=wp.int32, device=d)
        fp.stroke = wp.zeros(capacity, dtype=wp.vec4, device=d)
        fp.stroke_r = wp.zeros(capacity, dtype=float, device=d)
        fp.stroke_isl = wp.zeros(capacity, dtype=wp.int32, device=d)
        self.fp = fp
        self.capacity = capacity
        self.n = 0                 # slots looked at by the last update
        self.fresh = True          # nothing drawn yet: the first update is full
        self._erf = None           # the strokes' erf table (made at the first stroke)

    def update(self, pool, full: bool = False, slots: int | None = None):
        """Bring the raw images up to date with the pool's first ``slots`` slots (default: the
        pool's high-water mark); the dirty tiles stay marked in ``self.dirty`` (int32, 1 =
        redrawn) until the next update."""
        d = self.device
        full = bool(full or self.fresh)
        self.fresh = False
        hw = pool.high_water() if slots is None else int(slots)
        n = min(max(hw, self.n), self.capacity)
        self.n = hw
        if full:
            self.dirty.fill_(1)
        else:
            self.dirty.zero_()
        self.fp.n_strokes.zero_()
        args = [self.pm, self.shape]
        if n > 0:
            wp.launch(find_changes, dim=n,
                      inputs=[*args, pool.struct, int(full), self.tile, self.fp, self.dirty],
                      device=d)
        R, T = self.pm.res, self.tile
        if d.is_cpu:
            # on the host: skip what nothing touched, clear tile by tile
            dt = np.flatnonzero(self.dirty.numpy().reshape(-1))
            if len(dt) == 0:
                return self.height, self.cover
            nt = self.dirty.shape[1]
            for img in (self.height.numpy(), self.cover.numpy()):
                if R % T == 0:
                    img.reshape(nt, T, nt, T).swapaxes(1, 2)[dt // nt, dt % nt] = 0.0
                else:
                    for t in dt:
                        img[(t // nt) * T:(t // nt + 1) * T, (t % nt) * T:(t % nt + 1) * T] = 0
        else:
            wp.launch(clear_dirty, dim=(R, R), inputs=[self.dirty, T, self.height,
                                                       self.cover], device=d)
        if n > 0:
            wp.launch(splat_droplets, dim=n,
                      inputs=[*args, self.profile, self.fp, self.tile, self.dirty],
                      outputs=[self.height, self.cover], device=d)
        return self.height, self.cover


    def sweep(self, wet):
        """Wet the strokes of the last :meth:`update` into ``wet`` (an (R, R) float Warp array
        on the device) in one launch."""
        if int(self.fp.n_strokes.numpy()[0]) == 0:
            return
        if self._erf is None:
            self._erf = erf_table(self.device)
        wp.launch(sweep_strokes, dim=self.capacity, inputs=[self.fp, self.pm.res,
                                                            self.pm.island, self._erf],
                  outputs=[wet], device=self.device)
