"""The device model and its packing: the structs kernels read, and the code that fills them from
atlases, materials and parameters.

* :class:`SurfaceModel`: every body's faces and island-border half-edges, concatenated (built
  once from the atlases by :func:`build_model`);
* :class:`BodyState`: per body, the material constants and the frame (rotation, translation,
  velocity, effective gravity, relative wind): :func:`pack_materials` once, :func:`write_frames`
  every step the frames change;
* :class:`StepParams`: the surface step's parameters (:func:`step_params`);
* :class:`AirParams`, :class:`AirBodies`: the air step's (:func:`air_params`,
  :func:`air_bodies`).

Named choices reach kernels as the integer codes of :func:`dropsim.params.choice_code`.
"""

from __future__ import annotations

import math

import numpy as np

from ..backend import host_write, warp
from ..params import Environment, SurfaceParams, choice_code
from .forces import furmidge_delta_cos
from .shape import cap_factor, wp_contact_radius

wp = warp()

mat23 = wp.types.matrix(shape=(2, 3), dtype=wp.float32)
mat32 = wp.types.matrix(shape=(3, 2), dtype=wp.float32)

__all__ = ["SurfaceModel", "BodyState", "StepParams", "AirParams", "AirBodies", "build_model",
           "pack_materials", "write_frames", "step_params", "air_params", "air_bodies",
           "write_air_frames", "body_contact_radius", "mat23", "mat32"]


@wp.struct
class SurfaceModel:
    """Every body's faces and island-border half-edges, concatenated (global indices)."""

    corner_pos: wp.array(dtype=wp.vec3)     # (3F) object space
    corner_uv: wp.array(dtype=wp.vec2)      # (3F)
    corner_nrm: wp.array(dtype=wp.vec3)     # (3F) crease-aware vertex normals
    face_normal: wp.array(dtype=wp.vec3)    # (F)
    face_T: wp.array(dtype=wp.vec3)         # (F) tangent frame
    face_B: wp.array(dtype=wp.vec3)
    face_shape: wp.array(dtype=wp.mat22)    # (F) II in (T, B)
    face_J: wp.array(dtype=mat32)           # (F) [dP/du, dP/dv]
    face_pinv: wp.array(dtype=mat23)        # (F) (J^T J)^-1 J^T
    face_body: wp.array(dtype=wp.int32)     # (F)
    nbr: wp.array(dtype=wp.int32)           # (3F) face across edge c -> c+1 if UV-continuous
    nbr_corner: wp.array(dtype=wp.int32)    # (3F) that edge's corner in the neighbour
    border: wp.array(dtype=wp.int32)        # (3F) border half-edge id, -1 if interior
    he_face: wp.array(dtype=wp.int32)       # (H)
    he_corner: wp.array(dtype=wp.int32)     # (H)
    he_uv: wp.array(dtype=wp.vec2)          # (2H) uv of a, b
    he_twin: wp.array(dtype=wp.int32)       # (H) -1: open border
    he_twin_uv: wp.array(dtype=wp.vec2)     # (2H) twin's uv of a, b
    he_rot: wp.array(dtype=wp.mat33)        # (H) hinge rotation
    # a deforming body's surface motion in its object frame (zero on rigid bodies): each
    # corner's velocity and acceleration (dropsim.deform)
    corner_vel: wp.array(dtype=wp.vec3)     # (3F)
    corner_acc: wp.array(dtype=wp.vec3)     # (3F)


@wp.struct
class BodyState:
    """Per body (B): material and the frame, refreshed from the host every step."""

    rot: wp.array(dtype=wp.mat33)           # world-from-object rotation
    trans: wp.array(dtype=wp.vec3)          # world position of the object origin
    lin_vel: wp.array(dtype=wp.vec3)        # world velocity of the object origin
    gravity: wp.array(dtype=wp.vec3)        # effective gravity in the object frame (g - a_body)
    wind: wp.array(dtype=wp.vec3)           # air velocity relative to the body origin, object
    omega: wp.array(dtype=wp.vec3)          # angular velocity, object frame (rad/s)
    alpha: wp.array(dtype=wp.vec3)          # angular acceleration, object frame (rad/s^2)
    serial: wp.array(dtype=wp.int32)        # bumped whenever the frame changes (wakes sleepers)
    mu_k: wp.array(dtype=float)
    mu_s: wp.array(dtype=float)
    cap_factor: wp.array(dtype=float)       # V = cap_factor R^3
    sin_theta: wp.array(dtype=float)
    cos_theta: wp.array(dtype=float)
    theta: wp.array(dtype=float)
    delta_cos: wp.array(dtype=float)        # pinning * (cos theta_r - cos theta_a)
    beta: wp.array(dtype=float)
    adhesion: wp.array(dtype=float)
    # heated zones: each body's texture of extra evaporation (kg/(m s) at 1), flattened into
    # heat_tex at heat_off (-1: none), heat_res texels a side, scaled by heat_rate
    heat_off: wp.array(dtype=wp.int32)
    heat_res: wp.array(dtype=wp.int32)
    heat_rate: wp.array(dtype=float)
    heat_tex: wp.array(dtype=float)
    # flow textures: each body's air over its surface per unit free-stream speed (object
    # frame, relative to the surface), flattened into flow_tex at flow_off (-1: none)
    flow_off: wp.array(dtype=wp.int32)
    flow_res: wp.array(dtype=wp.int32)
    flow_tex: wp.array(dtype=wp.vec3)


@wp.struct
class StepParams:
    dt: float
    rho: float
    gamma: float
    eta: float
    rho_air: float
    cd: float
    radius_law: int          # choice_code(SurfaceParams, "radius_law", ...)
    paper_k: float
    seam_mode: int           # choice_code(SurfaceParams, "seam_mode", ...)
    rest_speed: float
    trail_speed: float
    trail_count: int         # 2^n - 1
    trail_fraction: float
    trail_min_mass: float
    trail_spacing: float
    evaporation: float
    min_mass: float
    max_walk: int
    film_mass: float
    film_age: float
    sleep: int               # 1: pinned droplets whose forces cannot have changed skip the step
    substep_length: float    # a substep moves at most this many contact radii
    substep_floor: float      # ... but at least this many metres
    substep_curvature: float  # ... and this fraction of the local radius of curvature
    max_substeps: int
    boundary_layer: float     # m: the air's boundary layer over the bodies (0: none)
    lift_ratio: float         # lift on a surface droplet / its tangential drag


@wp.struct
class AirParams:
    dt: float
    rho: float
    rho_air: float
    mu_air: float
    gravity: wp.vec3
    wind: wp.vec3
    drag_law: int          # choice_code(Environment, "drag_law", ...)
    kill_y: float
    lo: wp.vec3
    hi: wp.vec3
    n_bodies: int


@wp.struct
class AirBodies:
    mesh: wp.array(dtype=wp.uint64)
    deform_speed: wp.array(dtype=float)   # a deforming body's fastest corner (m/s, object
                                          # frame); 0 for a rigid body
    rot: wp.array(dtype=wp.mat33)        # world-from-object
    trans: wp.array(dtype=wp.vec3)
    lin_vel: wp.array(dtype=wp.vec3)
    ang_vel: wp.array(dtype=wp.vec3)     # world frame (rad/s)
    face_offset: wp.array(dtype=wp.int32)


@wp.func
def body_contact_radius(m: wp.float64, body: int, bs: BodyState, sp: StepParams) -> float:
    """Contact radius (m) of a droplet of mass m on body ``body`` (the shape law of
    :mod:`dropsim.physics.shape` with the body's material)."""
    return wp_contact_radius(m, sp.rho, bs.cap_factor[body], bs.sin_theta[body], sp.radius_law,
                             sp.paper_k)


# --------------------------------------------------------------------------- the surface model
def _warr(a, dtype, device):
    return wp.array(np.ascontiguousarray(a, dtype=np.float32 if dtype not in (wp.int32,) else np.int32),
                    dtype=dtype, device=device)


#: each SurfaceModel field and its Warp dtype (build_model gathers a numpy array per field)
SURFACE_MODEL_FIELDS = {
    "corner_pos": wp.vec3, "corner_uv": wp.vec2, "corner_nrm": wp.vec3,
    "face_normal": wp.vec3, "face_T": wp.vec3, "face_B": wp.vec3, "face_shape": wp.mat22,
    "face_J": mat32, "face_pinv": mat23, "face_body": wp.int32, "nbr": wp.int32,
    "nbr_corner": wp.int32, "border": wp.int32, "he_face": wp.int32, "he_corner": wp.int32,
    "he_uv": wp.vec2, "he_twin": wp.int32, "he_twin_uv": wp.vec2, "he_rot": wp.mat33,
    "corner_vel": wp.vec3, "corner_acc": wp.vec3,
}


def build_model(atlases, device=None):
    """Concatenate the atlases of every body into one :class:`SurfaceModel` on ``device``.

    Returns (model, face_offsets, he_offsets): body b's face f is global face face_offsets[b] + f.
    """
    from ..geometry.atlas import pinv_jacobian
    from ..geometry.mesh import Mesh

    parts = {name: [] for name in SURFACE_MODEL_FIELDS}
    foff, hoff = [0], [0]
    for b, a in enumerate(atlases):
        F, H = len(a.faces), len(a.he_face)
        fo, ho = foff[-1], hoff[-1]
        m = Mesh(vertices=a.vertices, faces=a.faces, uvs=a.uvs, face_uvs=a.face_uvs,
                 uv_source=np.zeros(len(a.uvs), np.int64), name=a.name)
        e = m.edges
        parts["corner_pos"].append(a.vertices[a.faces].reshape(-1, 3))
        parts["corner_uv"].append(a.uvs[a.face_uvs].reshape(-1, 2))
        parts["corner_nrm"].append(a.corner_normals.reshape(-1, 3))
        parts["face_normal"].append(a.face_normals)
        parts["face_T"].append(a.frame[:, 0])
        parts["face_B"].append(a.frame[:, 1])
        parts["face_shape"].append(a.shape)
        parts["face_J"].append(a.jacobian)
        parts["face_pinv"].append(pinv_jacobian(a.jacobian))
        parts["face_body"].append(np.full(F, b))
        cont = e.uv_continuous
        nbr = np.where(cont, e.twin // 3 + fo, -1)
        nbrc = np.where(cont, e.twin % 3, -1)
        parts["nbr"].append(nbr)
        parts["nbr_corner"].append(nbrc)
        border = np.full(3 * F, -1)
        border[a.he_face * 3 + a.he_corner] = np.arange(H) + ho
        parts["border"].append(border)
        parts["he_face"].append(a.he_face + fo)
        parts["he_corner"].append(a.he_corner)
        parts["he_uv"].append(a.he_uv.reshape(-1, 2))
        parts["he_twin"].append(np.where(a.he_twin >= 0, a.he_twin + ho, -1))
        parts["he_twin_uv"].append(a.he_twin_uv.reshape(-1, 2))
        parts["he_rot"].append(a.he_rot)
        parts["corner_vel"].append(np.zeros((3 * F, 3)))
        parts["corner_acc"].append(np.zeros((3 * F, 3)))
        foff.append(fo + F)
        hoff.append(ho + H)
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    md = SurfaceModel()
    for name, dtype in SURFACE_MODEL_FIELDS.items():
        setattr(md, name, _warr(cat[name], dtype, device))
    return md, np.array(foff), np.array(hoff)


# --------------------------------------------------------------------------- packing
def _f32(a, dtype, device):
    return wp.array(np.asarray(a, np.float32), dtype=dtype, device=device)


def pack_materials(materials, device, heats=None, flows=None) -> BodyState:
    """A :class:`BodyState` for bodies with these materials (frames zero until
    :func:`write_frames`); ``heats``: per body None or (image (R, R) float32 in [0, 1], rows
    by v, rate kg/(m s)); ``flows``: per body None or an (R, R, 3) flow texture, rows by v."""
    B = len(materials)
    cols = {k: np.zeros(B) for k in ("mu_k", "mu_s", "cap", "sin", "cos", "th", "dc", "beta",
                                     "adh")}
    for i, m in enumerate(materials):
        th = math.radians(m.contact_angle)
        cols["mu_k"][i], cols["mu_s"][i] = m.mu_kinetic, m.mu_static
        cols["cap"][i] = cap_factor(th)
        cols["sin"][i], cols["cos"][i], cols["th"][i] = math.sin(th), math.cos(th), th
        cols["dc"][i] = furmidge_delta_cos(m.pinning, m.receding_angle, m.advancing_angle)
        cols["beta"][i], cols["adh"][i] = m.beta, m.adhesion
    bs = BodyState()
    z3 = np.zeros((B, 3))
    bs.rot = _f32(np.zeros((B, 3, 3)), wp.mat33, device)
    bs.trans, bs.lin_vel = _f32(z3, wp.vec3, device), _f32(z3, wp.vec3, device)
    bs.gravity, bs.wind = _f32(z3, wp.vec3, device), _f32(z3, wp.vec3, device)
    bs.omega, bs.alpha = _f32(z3, wp.vec3, device), _f32(z3, wp.vec3, device)
    bs.serial = wp.zeros(B, dtype=wp.int32, device=device)
    bs.mu_k, bs.mu_s = _f32(cols["mu_k"], float, device), _f32(cols["mu_s"], float, device)
    bs.cap_factor = _f32(cols["cap"], float, device)
    bs.sin_theta = _f32(cols["sin"], float, device)
    bs.cos_theta, bs.theta = _f32(cols["cos"], float, device), _f32(cols["th"], float, device)
    bs.delta_cos, bs.beta = _f32(cols["dc"], float, device), _f32(cols["beta"], float, device)
    bs.adhesion = _f32(cols["adh"], float, device)
    off, res, rate, tex, n = np.full(B, -1), np.zeros(B), np.zeros(B), [], 0
    for i, h in enumerate(heats or [None] * B):
        if h is None:
            continue
        img, r = h
        off[i], res[i], rate[i] = n, img.shape[0], r
        tex.append(np.asarray(img, np.float32).reshape(-1))
        n += img.size
    bs.heat_off = wp.array(off.astype(np.int32), dtype=wp.int32, device=device)
    bs.heat_res = wp.array(res.astype(np.int32), dtype=wp.int32, device=device)
    bs.heat_rate = _f32(rate, float, device)
    bs.heat_tex = _f32(np.concatenate(tex) if tex else np.zeros(1), float, device)
    off, res, tex, n = np.full(B, -1), np.zeros(B), [], 0
    for i, fl in enumerate(flows or [None] * B):
        if fl is None:
            continue
        off[i], res[i] = n, fl.shape[0]
        tex.append(np.asarray(fl, np.float32).reshape(-1, 3))
        n += fl.shape[0] * fl.shape[1]
    bs.flow_off = wp.array(off.astype(np.int32), dtype=wp.int32, device=device)
    bs.flow_res = wp.array(res.astype(np.int32), dtype=wp.int32, device=device)
    bs.flow_tex = _f32(np.concatenate(tex) if tex else np.zeros((1, 3)), wp.vec3, device)
    return bs


@wp.func
def heat_at(bs: BodyState, body: int, uv: wp.vec2) -> float:
    """The extra evaporation rate (kg/(m s)) of a heated zone at uv on a body (0: none): its
    texture's nearest texel, times its rate."""
    o = bs.heat_off[body]
    if o < 0:
        return 0.0
    R = bs.heat_res[body]
    i = wp.clamp(int(uv[0] * float(R)), 0, R - 1)
    j = wp.clamp(int(uv[1] * float(R)), 0, R - 1)
    return bs.heat_rate[body] * bs.heat_tex[o + j * R + i]


@wp.func
def flow_at(bs: BodyState, body: int, uv: wp.vec2) -> wp.vec3:
    """The air over a body's surface at uv per unit free-stream speed (object frame) from its
    flow texture's nearest texel; only for a body that has one (bs.flow_off[body] >= 0)."""
    o = bs.flow_off[body]
    R = bs.flow_res[body]
    i = wp.clamp(int(uv[0] * float(R)), 0, R - 1)
    j = wp.clamp(int(uv[1] * float(R)), 0, R - 1)
    return bs.flow_tex[o + j * R + i]


def write_frames(bs: BodyState, frames):
    """Write each body's frame (a :class:`dropsim.stages.FrameSet`: rotation, translation,
    velocity, effective gravity, relative wind, angular velocity and acceleration in the object
    frame) into a BodyState."""
    for name in ("rot", "trans", "lin_vel", "gravity", "wind", "omega", "alpha"):
        host_write(getattr(bs, name), getattr(frames, name))


def step_params(surface: SurfaceParams, water, env: Environment, dt: float) -> StepParams:
    """The surface step's parameters."""
    p, w = surface, water
    sp = StepParams()
    sp.dt, sp.rho, sp.gamma, sp.eta = dt, w.density, w.surface_tension, w.viscosity
    sp.rho_air, sp.cd = w.air_density, env.drag_coefficient
    sp.radius_law = choice_code(SurfaceParams, "radius_law", p.radius_law)
    sp.paper_k = p.paper_radius_per_mass
    sp.seam_mode = choice_code(SurfaceParams, "seam_mode", p.seam_mode)
    sp.rest_speed, sp.trail_speed = p.rest_speed, p.trail_speed
    sp.trail_count = (1 << p.trail_subdivision) - 1
    sp.trail_fraction, sp.trail_min_mass = p.trail_mass_fraction, p.trail_min_mass
    sp.trail_spacing = p.trail_spacing
    sp.evaporation, sp.min_mass, sp.max_walk = p.evaporation, p.min_mass, p.max_walk
    sp.film_mass, sp.film_age = p.film_mass, p.film_age
    sp.sleep = int(p.sleep and p.evaporation == 0.0)
    sp.substep_length, sp.substep_curvature = p.substep_length, p.substep_curvature
    sp.substep_floor = p.substep_floor
    sp.max_substeps = p.max_substeps
    sp.boundary_layer, sp.lift_ratio = env.boundary_layer, env.lift_ratio
    return sp


def air_params(env: Environment, water, t: float, dt: float, n_bodies: int,
               kill_y: float) -> AirParams:
    """The air step's parameters at time t (``kill_y``: the kill plane's height, m)."""
    ap = AirParams()
    ap.dt, ap.rho, ap.rho_air, ap.mu_air = dt, water.density, water.air_density, \
        water.air_viscosity
    ap.gravity = wp.vec3(*env.gravity)
    ap.wind = wp.vec3(*env.wind_at(t))
    ap.drag_law = choice_code(Environment, "drag_law", env.drag_law)
    ap.kill_y = kill_y
    ap.lo, ap.hi = wp.vec3(-env.bounds, -env.bounds, -env.bounds), wp.vec3(*(env.bounds,) * 3)
    ap.n_bodies = n_bodies
    return ap


def air_bodies(mesh_ids, face_offsets, device) -> AirBodies:
    """The bodies as the air step sees them: BVHs (``wp.Mesh`` ids), face offsets, frames."""
    B = max(len(mesh_ids), 1)
    ab = AirBodies()
    ab.mesh = wp.array(np.array(list(mesh_ids) or [0], np.uint64), dtype=wp.uint64,
                       device=device)
    ab.deform_speed = wp.zeros(B, dtype=float, device=device)
    ab.face_offset = wp.array(np.array(list(face_offsets) or [0], np.int32), dtype=wp.int32,
                              device=device)
    ab.rot = wp.zeros(B, dtype=wp.mat33, device=device)
    ab.trans = wp.zeros(B, dtype=wp.vec3, device=device)
    ab.lin_vel = wp.zeros(B, dtype=wp.vec3, device=device)
    ab.ang_vel = wp.zeros(B, dtype=wp.vec3, device=device)
    return ab


def write_air_frames(ab: AirBodies, frames):
    """Write the rotation, translation, velocity and (world) angular velocity of each body's
    frame (a :class:`dropsim.stages.FrameSet`) into AirBodies."""
    host_write(ab.rot, frames.rot)
    host_write(ab.trans, frames.trans)
    host_write(ab.lin_vel, frames.lin_vel)
    host_write(ab.ang_vel, frames.omega_world)
