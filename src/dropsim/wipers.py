"""Wipers: a blade on an arm that turns about a pivot on a body, pushing the droplets it meets.

The arm turns about ``axis`` through ``pivot`` (the body's object space); the blade covers
the radii ``arm - blade / 2`` to ``arm + blade / 2`` from the pivot. Its angle from ``rest``
follows, in each cycle of ``period + pause`` seconds from ``start``, one stroke out and back
that starts and ends at rest, phi(tau) = sweep (1 - cos(2 pi tau / period)) / 2 for
0 <= tau < period, then ``pause`` seconds at rest.

Each step (:class:`WipeStage`, after the surface step and before merging) every surface
droplet of the body that the blade passed over in the step (its angle about the pivot between
the blade's angles at the step's start and end, and its radius on the blade) is moved just
ahead of the blade (a contact radius), at the same radius, walked there along the surface
(across edges and seams, as the surface step walks), with no speed of its own (the blade moves
it; it may still slide under gravity and the air); it is woken, and
it gives up a film of ``film`` metres over the width it wiped and the path it was pushed
(counted in the mass budget's ``film``; a drop smaller than that joins the film whole). A
drop pushed over the glass's open edge is shed into the air with the blade's velocity. Drops
pushed together gather into a bead at the blade and merge (the coalescence stage); where the
stroke turns they are left behind, a bead at each end of the sweep. Drops the blade never
reaches are not touched.

The maps (:class:`dropsim.maps.wipe.TexelWipe`, in :class:`dropsim.maps.painter.Painter`):
every texel the blade passed over in the frame has its wetness set down to the residual film,
faint streaks along the blade's path (thin arcs, fixed per radius, at most ``streaks``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .backend import host_write, warp
from .maps.wipe import TexelWipe, about_pivot
from .params import ParameterError, check, param, short, vector
from .physics.convert import detach
from .physics.model import BodyState, StepParams, SurfaceModel, body_contact_radius
from .physics.pool import PINNED, SLEEP, ST_FILM, SURFACE, Pool, free_slot
from .physics.surface import transport
from .physics.walk import LEFT_BORDER, face_bary, interp_normal, point_on_face, tangent, walk

wp = warp()

__all__ = ["Wiper", "WipeStage", "BoundWiper", "wiper_angle", "wiper_frame", "blade_points"]


@dataclass
class Wiper:
    """A ``[[wipers]]`` table: a blade on an arm turning about a pivot on a body."""

    body: object = field(default=0, metadata={"body": True, "doc": "body name or index the "
                                                                    "blade wipes"})
    pivot: tuple = vector((0.0, 0.0, 0.0), 3, "where the arm turns, in the body's object "
                          "space (its mesh's coordinates, scaled)", unit="m", most=1e6)
    axis: tuple | None = vector(None, 3, "the axis the arm turns about (object space); "
                                "default: the surface's normal at the point nearest the pivot")
    rest: tuple = vector((1.0, 0.0, 0.0), 3, "the arm's direction at rest (object space; "
                         "its part across the axis is used)")
    arm: float = param(0.5, "m", 0.0, 1e3, "pivot to the blade's middle", lo_open=True)
    blade: float = param(0.5, "m", 0.0, 1e3, "length of the blade (it covers the radii arm "
                         "- blade/2 to arm + blade/2; at most 2 arm)", lo_open=True)
    sweep: float = param(110.0, "deg", -359.0, 359.0, "the stroke's angle from rest "
                         "(positive: counter-clockwise about the axis)")
    period: float = param(1.2, "s", 0.0, 1e4, "one stroke, out and back", lo_open=True)
    pause: float = param(0.0, "s", 0.0, 1e4, "at rest between strokes")
    start: float = param(0.0, "s", 0.0, 1e6, "when the first stroke starts")
    film: float = param(2e-6, "m", 0.0, 1e-3, "thickness of the water film the blade leaves "
                        "behind (taken from the drops it pushes)")
    streaks: float = param(0.12, "", 0.0, 1.0, "wetness of the faint streaks left where "
                           "the blade passed (the strongest; 0: none)")

    def __post_init__(self):
        check(self)
        if self.sweep == 0.0:
            raise ParameterError("Wiper.sweep=0: must not be 0 (a blade that never moves)")
        if self.blade > 2.0 * self.arm:
            raise ParameterError(f"Wiper.blade={short(self.blade)}: must be at most 2 arm "
                                 f"({short(2 * self.arm)}: the blade would cross the pivot)")
        if not np.linalg.norm(self.rest) > 0.0:
            raise ParameterError("Wiper.rest=(0, 0, 0): must be a direction")
        if self.axis is not None and not np.linalg.norm(self.axis) > 0.0:
            raise ParameterError("Wiper.axis=(0, 0, 0): must be a direction")

    @property
    def radii(self) -> tuple[float, float]:
        return self.arm - 0.5 * self.blade, self.arm + 0.5 * self.blade


def wiper_angle(w: Wiper, t):
    """The blade's angle from rest (rad) at time t (a float; an array of them for an array of
    times): a stroke out and back each cycle. (Plain floats: the wipe stage asks twice a step
    for each blade.)"""
    if not isinstance(t, (int, float)):
        return np.array([wiper_angle(w, float(x)) for x in np.ravel(t)]).reshape(np.shape(t))
    if t < w.start:
        return 0.0
    tau = math.fmod(t - w.start, w.period + w.pause)
    phase = min(tau / w.period, 1.0)
    return math.radians(w.sweep) * 0.5 * (1.0 - math.cos(2.0 * math.pi * phase))


def _frame(w: Wiper, axis):
    """Unit axis, and the rest direction e1 across it and e2 = axis x e1."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    r = np.asarray(w.rest, float)
    e1 = r - np.dot(r, a) * a
    if not np.linalg.norm(e1) > 1e-9 * np.linalg.norm(r):
        raise ParameterError(f"Wiper.rest={short(w.rest)}: lies along the axis "
                             f"{short(tuple(a))}; give a direction across it")
    e1 = e1 / np.linalg.norm(e1)
    return a, e1, np.cross(a, e1)


def wiper_frame(w: Wiper, atlas, mesh):
    """(unit axis, e1, e2) of a wiper on a body of ``atlas`` whose BVH is ``mesh`` (the axis
    the wiper's own, or the surface's normal nearest the pivot; e1 its rest direction across
    the axis, e2 = axis x e1)."""
    axis = w.axis
    if axis is None:
        from .geometry.bvh import closest_points

        f, _ = closest_points(mesh, np.asarray([w.pivot], float), mesh.device)
        axis = atlas.face_normals[f[0]]
    return _frame(w, axis)


def blade_points(w: Wiper, frame, mesh, atlas, t: float, n: int = 24):
    """(n, 3) object-space points along the blade at time t, on the surface (each the surface
    point nearest to where the blade would be on a flat plate), lifted 1 mm off it; and the
    arm's (2, 3) from the pivot to the blade's inner end."""
    from .geometry.bvh import closest_points

    axis, e1, e2 = frame
    phi = wiper_angle(w, t)
    d = math.cos(phi) * e1 + math.sin(phi) * e2
    lo, hi = w.radii
    p = np.asarray(w.pivot, float) + np.outer(np.linspace(lo, hi, n), d)
    f, bary = closest_points(mesh, p, mesh.device)
    tri = atlas.vertices[atlas.faces[f]]
    on = np.einsum("nk,nkj->nj", bary, tri) + 1e-3 * atlas.face_normals[f]
    return on, np.stack([np.asarray(w.pivot, float), on[0]])


@wp.struct
class WipeParams:
    body: int
    pivot: wp.vec3
    axis: wp.vec3
    e1: wp.vec3
    e2: wp.vec3
    r_in: float
    r_out: float
    film: float              # m


@wp.struct
class WipeMotion:
    """A blade's motion over one step."""

    phi0: float              # the blade's angle at the step's start and end (rad)
    phi1: float
    n0: wp.vec3              # the blade's direction turned a quarter forward, at phi0 and
    n1: wp.vec3              # at phi1 (the sides of the wedge it swept)
    d0: wp.vec3              # the blade's direction at phi0
    dt: float


@wp.func
def _wrap(x: float) -> float:
    """x taken into (-pi, pi]."""
    y = x - 6.283185307179586 * wp.floor((x + 3.141592653589793) / 6.283185307179586)
    if y <= -3.141592653589793:
        y = y + 6.283185307179586
    return y


@wp.func
def push(i: int, x: wp.vec3, w: WipeParams, mo: WipeMotion, model: SurfaceModel,
         bs: BodyState, sp: StepParams, pool: Pool) -> int:
    """Droplet i (at object point x) pushed ahead of blade w if the blade passed over it in
    this step; 1 if it was."""
    move = mo.phi1 - mo.phi0
    rel = x - w.pivot
    along = wp.dot(rel, w.axis)
    ra = rel - along * w.axis
    rho2 = wp.dot(ra, ra)
    if rho2 < w.r_in * w.r_in or rho2 > w.r_out * w.r_out or rho2 <= 0.0:
        return 0
    s = wp.sign(move)
    # first the wedge the blade swept, widened by the largest lead (2 cm), from its sides:
    # most drops stop here, before the angle is taken
    if wp.abs(move) < 1.5 and (wp.dot(ra, mo.n0) < -0.02 or wp.dot(ra, mo.n1) >= 0.02 or
                               wp.dot(ra, mo.d0) < 0.0):
        return 0
    rho = wp.sqrt(rho2)
    psi = mo.phi0 + _wrap(wp.atan2(wp.dot(ra, w.e2), wp.dot(ra, w.e1)) - mo.phi0)
    a = body_contact_radius(pool.mass[i], w.body, bs, sp)
    lead = wp.min(a, 0.02) / rho                     # ahead of the blade by a contact radius
    # passed over in this step: from a contact radius behind the blade's start to ahead of
    # its end
    if s * (psi - mo.phi0) < -lead or s * (psi - mo.phi1) >= lead:
        return 0
    turn = mo.phi1 + s * lead - psi
    q = wp.quat_from_axis_angle(w.axis, turn)
    target = w.pivot + wp.quat_rotate(q, rel)
    # along the surface to there (across edges and seams, as the surface step walks)
    f = pool.face[i]
    n = interp_normal(model, f, face_bary(model, f, pool.uv[i]))
    nf = model.face_normal[f]
    d = transport(tangent(target - x, n), n, nf)
    f2, p2, v2, u2, status = walk(model, f, pool.uv[i], d, wp.vec3(0.0), wp.vec3(0.0),
                                  sp.seam_mode, sp.max_walk)
    l2 = face_bary(model, f2, p2)
    x2 = point_on_face(model, f2, l2)
    # the blade's velocity there (what a drop shed over the edge flies off with; one kept on
    # the glass keeps no speed of its own: the blade moves it, friction would stop it)
    n2 = interp_normal(model, f2, l2)
    vb = wp.cross(w.axis * (move / mo.dt), x2 - w.pivot)
    vb = vb - wp.dot(vb, n2) * n2
    # the film left over the width wiped and the path pushed
    m = pool.mass[i]
    dm = wp.float64(sp.rho * w.film * 2.0 * a * wp.length(x2 - x))
    if m - dm <= wp.float64(sp.min_mass):
        wp.atomic_add(pool.stats, ST_FILM, m)
        pool.velocity[i] = wp.vec3(0.0)
        free_slot(pool, i)
        return 1
    if dm > wp.float64(0.0):
        pool.mass[i] = m - dm
        wp.atomic_add(pool.stats, ST_FILM, dm)
    pool.accel[i] = wp.vec3(0.0)
    pool.flags[i] = pool.flags[i] & ~(PINNED | SLEEP)
    if status == LEFT_BORDER:          # pushed over the glass's edge: shed, off with the blade
        detach(i, model, f2, p2, vb, 0.0, pool.mass[i], w.body, bs, sp, pool, mo.dt)
        return 1
    pool.face[i] = f2
    pool.uv[i] = p2
    pool.position[i] = x2
    pool.velocity[i] = wp.vec3(0.0)
    return 1


@wp.kernel
def wipe_kernel(ws: wp.array(dtype=WipeParams), motion: wp.array(dtype=WipeMotion), n_w: int,
                model: SurfaceModel, bs: BodyState, sp: StepParams, pool: Pool):
    i = wp.tid()
    if pool.phase[i] != SURFACE:
        return
    body = pool.body[i]
    x = pool.position[i]
    for k in range(n_w):
        if ws[k].body == body and motion[k].phi1 != motion[k].phi0:
            if push(i, x, ws[k], motion[k], model, bs, sp, pool) == 1:
                return


class WipeStage:
    """Stage 5b: every wiper pushes the droplets its blade passed over in the step."""

    def __init__(self, params, wipers: list):
        self.params, self.wipers = params, wipers
        self._arrays = None            # (wipers' count, device) -> the kernel's arrays
        self._dtype = np.dtype(WipeMotion.numpy_dtype())

    def reset(self):
        pass

    def _tables(self, device):
        key = (len(self.wipers), device)
        if self._arrays is None or self._arrays[0] != key:
            ws = wp.array([bw.struct for bw in self.wipers], dtype=WipeParams, device=device)
            motion = wp.zeros(len(self.wipers), dtype=WipeMotion, device=device)
            self._arrays = (key, ws, motion)
        return self._arrays[1:]

    def motion(self, t: float, dt: float):
        """Each blade's motion over the step from t (WipeMotion's fields, a numpy structured
        array), or None where no blade moves."""
        if not self.wipers:
            return None
        mo = np.zeros(len(self.wipers), dtype=self._dtype)
        for k, bw in enumerate(self.wipers):
            phi0, phi1 = wiper_angle(bw.wiper, t), wiper_angle(bw.wiper, t + dt)
            if phi0 == phi1:
                continue
            s = 1.0 if phi1 > phi0 else -1.0
            c0, s0, c1, s1 = math.cos(phi0), math.sin(phi0), math.cos(phi1), math.sin(phi1)
            # the wedge's sides' normals, pointing the way the blade goes: axis x d with
            # d = cos e1 + sin e2 is cos e2 - sin e1
            mo[k]["phi0"], mo[k]["phi1"], mo[k]["dt"] = phi0, phi1, dt
            mo[k]["n0"] = s * (c0 * bw.e2 - s0 * bw.e1)
            mo[k]["n1"] = s * (c1 * bw.e2 - s1 * bw.e1)
            mo[k]["d0"] = c0 * bw.e1 + s0 * bw.e2
        if not (mo["phi0"] != mo["phi1"]).any():
            return None
        return mo

    def step(self, model, state, control, dt):
        mo = self.motion(state.time, dt)
        if mo is None:
            return
        ws, motion = self._tables(model.device)
        host_write(motion, mo)
        wp.launch(wipe_kernel, dim=state.pool.high_water(),
                  inputs=[ws, motion, len(self.wipers), model.surface, model.body_structs,
                          self.params.get(model, control, dt), state.pool.struct],
                  device=model.device)


@dataclass
class BoundWiper:
    """A wiper on a body of a scene: its frame and its kernel's parameters."""

    wiper: Wiper
    body: int
    axis: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    struct: object

    @classmethod
    def bind(cls, w: Wiper, body, scene=None) -> "BoundWiper":
        """``body``: the scene's Body the blade wipes; a ValueError if the blade never meets
        its surface."""
        a, e1, e2 = wiper_frame(w, body.atlas, body.wp_mesh)
        atlas = body.atlas
        texels = atlas.position[atlas.mask]
        along, _, rho = about_pivot(texels, w.pivot, a)
        lo, hi = w.radii
        # (the blade follows the surface, curved or not; it must reach it within an arm)
        if not ((rho >= lo) & (rho <= hi) & (np.abs(along) <= w.arm)).any():
            reach = np.linalg.norm(texels - np.asarray(w.pivot, float), axis=1).min()
            raise ValueError(f"Wiper: its blade (radii {lo:.4g} to {hi:.4g} m from the pivot "
                             f"{tuple(float(x) for x in w.pivot)}) never meets the body "
                             f"{body.name!r} (its surface is {reach:.4g} m from the pivot at "
                             "the nearest); pivot, arm and blade are in the body's object "
                             "space, in metres")
        p = WipeParams()
        p.body = body.index
        p.pivot, p.axis = wp.vec3(*w.pivot), wp.vec3(*a)
        p.e1, p.e2 = wp.vec3(*e1), wp.vec3(*e2)
        p.r_in, p.r_out = w.radii
        p.film = w.film
        return cls(w, body.index, a, e1, e2, p)

    def texel_wipe(self, atlas) -> TexelWipe:
        """The blade's pass over the body's maps (:class:`dropsim.maps.wipe.TexelWipe`)."""
        w = self.wiper
        return TexelWipe(lambda t: wiper_angle(w, t), w.pivot, self.axis, self.e1, self.e2,
                         w.radii, w.streaks, atlas)
