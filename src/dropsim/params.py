"""Parameters as validated dataclasses, with units and valid ranges.

Every field is declared with :func:`param`, which records its unit, range and help text; the
docstring of each class lists them. A wrong value raises :class:`ParameterError` naming the
class, the field, the value and the allowed range. Scene files (TOML) map onto these one to one.

Each force law can be switched off by setting its coefficient to zero, so a validation can test
one law at a time. Where the paper's own formula differs from ours, the choice is named
(``radius_law="paper"``, ``seam_mode="paper"``) so a user can reproduce the paper.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field

__all__ = ["ParameterError", "param", "Water", "Material", "SurfaceParams", "Simulation",
           "check", "is_number", "short", "from_dict", "choices", "vector", "choice_code", "check_dt"]


class ParameterError(ValueError):
    """A parameter outside its valid range, of the wrong type, or unknown."""


def short(value, n: int = 60) -> str:
    """``repr(value)``, cut to about ``n`` characters (error messages quote user values)."""
    r = repr(value)
    return r if len(r) <= n else f"{r[: n - 4]} ..."


def param(default, unit: str = "", lo=None, hi=None, doc: str = "", choices=None,
          lo_open=False, hi_open=False, inf_ok=False, auto: str = ""):
    """A dataclass field with unit, range [lo, hi] (open where told) or choices, and help.
    ``inf_ok``: infinity is a valid value (an emitter that never stops). ``auto``: the field
    may be None (its default), chosen as this text says."""
    return field(default=default, metadata={"unit": unit, "lo": lo, "hi": hi, "doc": doc,
                                            "choices": choices, "lo_open": lo_open,
                                            "hi_open": hi_open, "inf_ok": inf_ok, "auto": auto})


def vector(default, n: int, doc: str = "", many: bool = False, unit: str = "", most=None,
           positive: bool = False, lo=None, hi=None, length=None):
    """A dataclass field holding ``n`` numbers (or, with ``many``, a list of n-vectors);
    :func:`check` turns lists into tuples of floats and checks them. ``most``: each number's
    largest magnitude; ``positive``: each must be > 0; ``lo``, ``hi``: each number's range;
    ``length``: the vector's largest length."""
    return field(default=default, metadata={"vector": n, "many": many, "doc": doc,
                                            "vunit": unit, "most": most, "positive": positive,
                                            "lo": lo, "hi": hi, "length": length})


def choices(cls, name: str) -> tuple:
    """The allowed values of a named choice (``choices(SurfaceParams, "radius_law")``)."""
    for f in dataclasses.fields(cls):
        if f.name == name and f.metadata.get("choices"):
            return tuple(f.metadata["choices"])
    raise KeyError(f"{cls.__name__}.{name} is not a named choice")


def choice_code(cls, name: str, value) -> int:
    """The integer a kernel sees for a named choice: its index in the field's ``choices``.

    Choices are declared once, on the dataclass field; kernels compare against constants made
    with this function, never against literal numbers."""
    opts = choices(cls, name)
    if value not in opts:
        raise ParameterError(f"{cls.__name__}.{name}={short(value)}: must be one of "
                             f"{', '.join(repr(o) for o in opts)}")
    return opts.index(value)


def _range_text(md):
    if md["choices"]:
        return "one of " + ", ".join(repr(c) for c in md["choices"])
    lo = "-inf" if md["lo"] is None else f"{md['lo']:g}"
    hi = "inf" if md["hi"] is None else f"{md['hi']:g}"
    lb = "(" if md["lo_open"] or md["lo"] is None else "["
    rb = ")" if md["hi_open"] or md["hi"] is None else "]"
    unit = f" {md['unit']}" if md["unit"] else ""
    return f"{lb}{lo}, {hi}{rb}{unit}"


def is_number(v) -> bool:
    """A real number that fits a float (a 400-digit integer does not)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        float(v)
    except OverflowError:
        return False
    return True


def _vector_value(cls, f, v):
    """The tuple of floats of a vector field's value (``vector()``, or ``param()`` with a
    tuple default: a 3-vector whose length is at most ``hi``), or ParameterError."""
    md = f.metadata
    n = md.get("vector", 3)
    lo, hi = md.get("lo"), md.get("hi")
    unit = md.get("vunit") or md.get("unit") or ""
    u = f" {unit}" if unit else ""
    where = f"{cls}.{f.name}={short(v)}"

    def one(x, label):
        if not isinstance(x, (list, tuple)) or len(x) != n or not all(
                is_number(c) and math.isfinite(c) for c in x):
            raise ParameterError(f"{where}: {label}must be {n} finite numbers"
                                 + (" (x, y, z)" if n == 3 else ""))
        t = tuple(float(c) for c in x)
        most = md.get("most")
        if most is not None and any(abs(c) > most for c in t):
            raise ParameterError(f"{where}: each number must be within [-{most:g}, {most:g}]{u}")
        if md.get("positive") and not all(c > 0 for c in t):
            raise ParameterError(f"{where}: each number must be > 0")
        if "vector" in md and ((lo is not None and any(c < lo for c in t)) or
                               (hi is not None and any(c > hi for c in t))):
            raise ParameterError(f"{where}: each number must be in [{lo:g}, {hi:g}]{u}")
        length = md.get("length") if "vector" in md else hi
        if length is not None and math.sqrt(sum(c * c for c in t)) > length:
            raise ParameterError(f"{where}: its length must be at most {length:g}{u}")
        return t

    if md.get("many"):
        if not isinstance(v, (list, tuple)) or not v:
            raise ParameterError(f"{where}: must be a non-empty list of {n}-vectors")
        return tuple(one(x, f"item {k} ") for k, x in enumerate(v))
    return one(v, "")


def check(obj):
    """Validate every field of a parameter dataclass instance against its metadata: named
    choices, numbers (whole where the default is, finite unless ``inf_ok``, in range) and
    vectors (``vector()`` fields and tuple-valued ``param()`` fields: length, finiteness,
    per-number bounds, largest length); a vector is stored as a tuple of floats. Every message
    reads ``Class.field=value: must be ...``."""
    cls = type(obj).__name__
    for f in dataclasses.fields(obj):
        md = f.metadata
        v = getattr(obj, f.name)
        is_vec = "vector" in md or ("unit" in md and isinstance(f.default, tuple))
        if "unit" not in md and not is_vec:
            continue
        if v is None and (md.get("auto") or (is_vec and f.default is None)):
            continue
        if is_vec:
            object.__setattr__(obj, f.name, _vector_value(cls, f, v))
            continue
        if md["choices"]:
            if v not in md["choices"] or type(v) is not type(md["choices"][0]):
                raise ParameterError(f"{cls}.{f.name}={short(v)}: must be {_range_text(md)}")
            continue
        if not is_number(v):
            raise ParameterError(f"{cls}.{f.name}={short(v)}: must be a number in {_range_text(md)}")
        if isinstance(f.default, int) and not isinstance(f.default, bool) and not isinstance(v, int):
            raise ParameterError(f"{cls}.{f.name}={short(v)}: must be a whole number in "
                                 f"{_range_text(md)}")
        if not math.isfinite(v) and not (md.get("inf_ok") and v == math.inf):
            raise ParameterError(f"{cls}.{f.name}={short(v)}: must be a finite number in "
                                 f"{_range_text(md)}")
        lo, hi = md["lo"], md["hi"]
        bad = (lo is not None and (v < lo or (md["lo_open"] and v == lo))) or (
            hi is not None and (v > hi or (md["hi_open"] and v == hi)))
        if bad:
            raise ParameterError(f"{cls}.{f.name}={short(v)}: must be in {_range_text(md)}")


def unknown_key(where: str, key, allowed) -> str:
    """Message for an unknown key, with the nearest valid name when there is one."""
    near = difflib.get_close_matches(str(key), list(allowed), n=1)
    hint = f"; did you mean {near[0]!r}?" if near else "."
    return f"{where}: unknown key {key!r}{hint} Valid keys: {', '.join(sorted(allowed))}."


def from_dict(cls, data: dict):
    """Build a parameter dataclass from a mapping; unknown keys are refused with a suggestion."""
    names = [f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")]
    for k in data:
        if k not in names:
            raise ParameterError(unknown_key(cls.__name__, k, names))
    return cls(**data)


def _doc(cls):
    lines = [cls.__doc__.rstrip(), "", "    Fields", "    ------"]
    for f in dataclasses.fields(cls):
        md = f.metadata
        if "unit" in md:
            default = f"auto: {md['auto']}" if md.get("auto") else f"default {f.default!r}"
            lines.append(f"    {f.name} : {_range_text(md)}, {default}")
            lines.append(f"        {md['doc']}")
    cls.__doc__ = "\n".join(lines)
    return cls


class _Validated:
    def __post_init__(self):
        check(self)

    def replace(self, **kw):
        return dataclasses.replace(self, **kw)


@_doc
@dataclass(frozen=True)
class Water(_Validated):
    """Properties of the liquid (water at 20 C by default)."""

    density: float = param(1000.0, "kg/m^3", 1.0, 30000.0, "liquid density rho")
    surface_tension: float = param(0.072, "N/m", 1e-4, 1.0, "surface tension gamma (liquids "
                                   "have 0.01-0.6 N/m)")
    viscosity: float = param(1.0e-3, "Pa s", 1e-6, 10.0, "dynamic viscosity eta")
    air_density: float = param(1.2, "kg/m^3", 1e-3, 100.0, "density of the surrounding air "
                               "(0.02 on Mars; drag and the Reynolds number divide by it)")
    air_viscosity: float = param(1.81e-5, "Pa s", 1e-7, 1.0, "dynamic viscosity of the air "
                                 "(20 C); sets the Reynolds number of air droplets")


@_doc
@dataclass(frozen=True)
class Material(_Validated):
    """How water behaves on one body's surface.

    Pinning (Furmidge): a droplet at rest stays while |F_t| <= mu_static F_N + F_pin, with
    F_pin = pinning * gamma * w * (cos(receding) - cos(advancing)), w = 2a the contact width.
    Moving: kinetic friction mu_kinetic F_N and contact-line friction beta * w * eta * |v|
    (Li et al. 2023) oppose the velocity. Adhesion F_a = adhesion * gamma * w pushes the
    droplet onto the surface (it is what lets small drops hang under a ceiling).
    """

    mu_kinetic: float = param(0.0, "", 0.0, 10.0, "Coulomb friction coefficient while sliding "
                              "(eq. 17); the paper's only friction")
    mu_static: float = param(0.0, "", 0.0, 10.0, "Coulomb friction coefficient at rest")
    contact_angle: float = param(90.0, "deg", 1.0, 170.0, "static contact angle theta: the cap "
                                 "shape, and so the contact radius, of a droplet (at most 170: "
                                 "superhydrophobic coatings reach 160-170; near 180 the contact "
                                 "disc vanishes and a frame-rate step is no longer stable)")
    advancing_angle: float = param(100.0, "deg", 1.0, 170.0, "advancing contact angle")
    receding_angle: float = param(70.0, "deg", 1.0, 170.0, "receding contact angle (<= advancing)")
    pinning: float = param(1.0, "", 0.0, 100.0, "scale of the Furmidge pinning force (0: off)")
    beta: float = param(50.0, "", 0.0, 1000.0, "contact-line friction coefficient (20-200 for "
                        "water, Li et al. 2023; 0: off)")
    adhesion: float = param(1.0, "", 0.0, 100.0, "adhesion coefficient: F_a = adhesion gamma w "
                            "(0: off)")

    def __post_init__(self):
        super().__post_init__()
        if self.receding_angle > self.advancing_angle:
            raise ParameterError(f"Material.receding_angle={short(self.receding_angle)}: must be <= "
                                 f"advancing_angle={short(self.advancing_angle)}")


@_doc
@dataclass(frozen=True)
class SurfaceParams(_Validated):
    """Settings of the surface simulation (shared by all bodies)."""

    radius_law: str = param("cap", choices=("cap", "paper"), doc="contact radius from mass: "
                            "'cap' = spherical cap of the material's contact angle; 'paper' = "
                            "linear in mass (eq. 26), r = paper_radius_per_mass * m")
    paper_radius_per_mass: float = param(250.0, "m/kg", 0.0, 1e9, "slope of the paper's linear "
                                         "radius law", lo_open=True)
    seam_mode: str = param("carry", choices=("carry", "paper"), doc="seam crossing: 'carry' maps "
                           "the rest of the step and the velocity through the hinge (METHOD.md); "
                           "'paper' is eq. 24, B' = P' + B - P, with the velocity kept in uv")
    rest_speed: float = param(1e-5, "m/s", 0.0, 1.0, "below this speed a droplet counts as at "
                              "rest (static pinning applies)")
    trail_speed: float = param(0.05, "m/s", 0.0, 1e3, "droplets faster than this shed trails "
                               "(section 3.5)")
    trail_subdivision: int = param(0, "", 0, 6, "trail subdivision n: each time a fast droplet has "
                                   "travelled trail_spacing, 2^n - 1 trail droplets are laid "
                                   "evenly along that stretch of its path, behind its rear "
                                   "contact line (0: off)")
    trail_spacing: float = param(3.0, "", 0.1, 100.0, "length of path per trail shedding, in "
                                 "contact radii of the droplet")
    trail_mass_fraction: float = param(0.003, "", 0.0, 0.5, "mass fraction of the droplet each "
                                       "trail droplet takes")
    trail_min_mass: float = param(1e-7, "kg", 0.0, 1.0, "no trails from droplets lighter than this")
    coalescence: bool = param(True, choices=(True, False), doc="attract and merge neighbours")
    coalesce_every: int = param(1, "steps", 1, 1000, "run the neighbour search every this many "
                                "steps (droplets move a small part of their radius per step; "
                                "the attraction found is applied until the next search)")
    attraction: float = param(1.0, "", 0.0, 100.0, "attraction between droplets closer than the "
                              "sum of their contact radii: F = attraction gamma min(w1, w2)")
    merge_distance: float = param(0.5, "", 0.0, 1.0, "merge when closer than this fraction of "
                                  "the sum of the contact radii")
    swept_merge: bool = param(True, choices=(True, False), doc="merge two drops that came "
                              "within the merge distance at the same moment since the last "
                              "search, their paths taken straight at their velocities now (two "
                              "fast drops that cross within a step merge, however far they "
                              "went); false: only where they are now")
    evaporation: float = param(0.0, "kg/(m s)", 0.0, 1.0, "evaporation rate per metre of contact "
                               "radius: dm/dt = -evaporation * a (diffusion-limited; 0: off)")
    min_mass: float = param(1e-10, "kg", 0.0, 1.0, "droplets lighter than this evaporate away")
    film_mass: float = param(3e-8, "kg", 0.0, 1.0, "trail droplets lighter than this (a 0.39 mm "
                             "sphere) join the wetness film once older than film_age; their "
                             "mass is counted as 'film' (0: off)")
    film_age: float = param(2.0, "s", 0.0, 1e6, "age at which a small trail droplet joins the "
                            "wetness film")
    max_walk: int = param(32, "", 1, 1024, "most triangle edges one droplet crosses in a substep")
    substep_length: float = param(0.5, "", 0.01, 100.0, "a moving droplet splits a step into "
                                  "substeps that each move at most this many contact radii")
    substep_floor: float = param(5e-4, "m", 0.0, 1.0, "... but never less than this many metres "
                                 "(tiny droplets pulled by attraction do not need more)")
    substep_curvature: float = param(0.05, "", 0.001, 10.0, "... and at most this fraction of "
                                     "the local radius of curvature of the surface")
    max_substeps: int = param(64, "", 1, 4096, "most substeps of one droplet in one step (a "
                              "resting droplet takes one)")
    sleep: bool = param(True, choices=(True, False), doc="a pinned droplet whose forces cannot "
                        "have changed (same body frame, wind and attraction, no neighbour "
                        "coming, leaving or merging, no evaporation) skips the step and the "
                        "neighbour search; the results are the same either way")


@_doc
@dataclass(frozen=True)
class Environment(_Validated):
    """What acts on every droplet: gravity and wind, in the world frame (+Y up)."""

    gravity: tuple = param((0.0, -9.81, 0.0), "m/s^2", hi=1000.0,
                           doc="gravitational acceleration (length at most 100 g)")
    wind: tuple = param((0.0, 0.0, 0.0), "m/s", hi=300.0, doc="mean air velocity")
    gust: tuple = param((0.0, 0.0, 0.0), "m/s", hi=300.0, doc="gust amplitude: wind(t) = wind + "
                        "gust sin(2 pi t / gust_period)")
    gust_period: float = param(2.0, "s", 0.0, 1e6, "period of the gusts", lo_open=True)
    drag_coefficient: float = param(1.0, "", 0.0, 10.0, "drag coefficient of a sessile cap in "
                                    "the wind")
    boundary_layer: float = param(0.0, "m", 0.0, 10.0, "thickness delta of the air's boundary "
                                  "layer over the bodies: a surface droplet of cap height h "
                                  "feels the tangential air scaled by sqrt(7/9) (h/delta)^(1/7) "
                                  "(the 1/7-power turbulent profile, u^2 averaged over the "
                                  "drop's height; sqrt(1 - 2 delta / (9 h)) above it), and "
                                  "the air's normal part is a pressure that does not press it "
                                  "on; about 0.37 x (U x / nu)^(-1/5) at x metres behind the "
                                  "leading edge (2-3 cm on a windshield at 25 m/s); 0: the "
                                  "free stream reaches the drops")
    lift_ratio: float = param(1.0, "", 0.0, 100.0, "aerodynamic lift on a surface droplet, "
                              "as a multiple of the tangential drag on it, pulling it off the "
                              "surface: a drop is blown off when lift_ratio |F_drag,t| beats "
                              "what holds it on (pressure + adhesion; 1: when the drag beats "
                              "adhesion); 0: no lift")
    drag_law: str = param("raindrop", choices=("raindrop", "sphere", "none"), doc="drag on air "
                          "droplets: 'raindrop' (sphere drag on the flattened drop, matches "
                          "Gunn & Kinzer), 'sphere' (rigid sphere), 'none'")
    kill_plane: float | None = param(None, "m", -1e6, 1e6, "air droplets below this height "
                                     "are lost to the ground",
                                     auto="just below the lowest body (5 % of the bodies' "
                                          "extent, at least 1 cm); -10 m with no bodies")
    bounds: float = param(1000.0, "m", 0.0, 1e9, "air droplets farther than this from the "
                          "origin along any axis are lost", lo_open=True)

    def wind_at(self, t: float):
        """Air velocity at time t (m/s)."""
        import numpy as _np

        return _np.asarray(self.wind) + _np.asarray(self.gust) * math.sin(
            2 * math.pi * t / self.gust_period)


__all__.append("Environment")


@_doc
@dataclass(frozen=True)
class MapParams(_Validated):
    """How surface droplets become textures (paper 3.6-3.7)."""

    profile: str = param("cap", choices=("cap", "paper"), doc="height profile: 'cap' = the "
                         "droplet's spherical cap; 'paper' = eqs. 26-29, a cone of the same "
                         "contact radius and height")
    bridge: bool = param(True, choices=(True, False), doc="liquid bridges: blur + levels of "
                         "the coverage, mixed back into the height")
    bridge_radius: float = param(4.0, "px", 0.0, 64.0, "Gaussian blur radius (sigma) of the "
                                 "bridge pass")
    levels_black: float = param(11.0, "", 0.0, 254.0, "levels black point (0-255 scale)")
    levels_gamma: float = param(2.35, "", 0.01, 10.0, "levels gamma")
    levels_white: float = param(255.0, "", 1.0, 255.0, "levels white point (0-255 scale)")
    normal_strength: float = param(1.0, "", 0.0, 100.0, "multiplies the height slopes")
    normal_convention: str = param("opengl", choices=("opengl", "directx", "paper"),
                                   doc="'opengl' (+Y green: Blender, Unity, Godot, three.js, "
                                   "glTF), 'directx' (-Y green: Unreal), 'paper' (eqs. 30-31)")
    normal_bits: int = param(8, "", 8, 16, "normal map PNG depth (8 or 16)")
    elongation: float = param(1.0, "", 1.0, 4.0, "length over width of a sliding drop's "
                              "footprint at the corner threshold Ca* = theta_r^3 / (9 ln "
                              "(L/l)) (Cox-Voinov, ln(L/l) = 10; theta_r the receding angle): "
                              "the aspect grows linearly with the capillary number eta U / "
                              "gamma up to it, at the cap's height and area (so its volume), "
                              "the tail longer than the front; round at rest (Le Grand, Daerr "
                              "& Limat 2005: sliding drops grow longer and thinner at constant "
                              "height); 1: always round")
    wetness_half_life: float = param(2.0, "s", 0.0, 1e6, "wetness left where water passed "
                                     "halves in this time", lo_open=True)
    repaint: str = param("changed", choices=("changed", "all"), doc="'changed': a frame redraws "
                         "only the tiles that droplets which moved, grew, appeared or left touch "
                         "(the same maps, faster); 'all': every texel every frame")
    backend: str = param("auto", choices=("auto", "numpy", "warp", "wgpu"), doc="image "
                         "passes: 'numpy' (OpenCV/numpy, fastest on CPU), 'warp' (Warp kernels, "
                         "for CUDA), 'wgpu' (WGSL on the WebGPU engine: any GPU wgpu finds, or "
                         "Mesa's lavapipe on a CPU), 'auto' picks by device (numpy or warp)")

    def __post_init__(self):
        super().__post_init__()
        if self.normal_bits not in (8, 16):
            raise ParameterError(f"MapParams.normal_bits={short(self.normal_bits)}: must be 8 or 16")
        if self.levels_white <= self.levels_black:
            raise ParameterError(f"MapParams.levels_white={short(self.levels_white)}: must be above "
                                 f"levels_black={short(self.levels_black)}")


__all__.append("MapParams")


@_doc
@dataclass(frozen=True)
class Simulation(_Validated):
    """Time stepping and size of a run (a scene file's ``[simulation]`` table).

    Frames come at exactly ``fps`` per second. Each frame is ``substeps`` equal steps of
    dt = 1 / (fps substeps); with ``substeps = 0`` (the default) it takes as many as keep the
    step at most ``dt``. :meth:`timing` gives the (dt, substeps, fps) a run uses."""

    fps: float = param(30.0, "1/s", 0.0, 1000.0, "output frames per second (exact: video, USD "
                       "and manifest use it)", lo_open=True)
    substeps: int = param(0, "steps", 0, 100000, "steps per output frame; 0: as many as keep "
                          "each step at most dt")
    dt: float = param(1e-3, "s", 1e-6, 0.1, "largest time step (the step used is "
                      "1 / (fps substeps))")
    frames: int = param(30, "", 1, 10 ** 7, "frames to run")
    seed: int = param(0, "", 0, 2 ** 63, "seed of every random choice (emitters, scatter)")
    capacity: int = param(100_000, "droplets", 1, 10 ** 8, "most droplets alive at once")

    def timing(self) -> tuple[float, int, float]:
        """(dt, substeps, fps): dt = 1 / (fps substeps) exactly."""
        most = _field_md(Simulation, "substeps")["hi"]
        want = 1.0 / (self.fps * self.dt)
        if not self.substeps and not want <= most:
            raise ParameterError(f"Simulation: fps={short(self.fps)} with steps of at most "
                                 f"dt={short(self.dt)} s needs {want:.3g} steps a frame, more "
                                 f"than {most}; raise fps or dt")
        sub = self.substeps or max(1, math.ceil(want - 1e-9))
        dt = 1.0 / (self.fps * sub)
        md = _field_md(Simulation, "dt")
        if not md["lo"] <= dt <= md["hi"]:
            raise ParameterError(f"Simulation: fps={short(self.fps)} with substeps={sub} gives "
                                 f"steps of {dt:.3g} s; steps must be in {_range_text(md)}, so "
                                 "change fps or substeps")
        return dt, sub, float(self.fps)


def _field_md(cls, name):
    return next(f for f in dataclasses.fields(cls) if f.name == name).metadata


__all__.append("Simulation")

_DT = _field_md(Simulation, "dt")


def check_dt(dt) -> float:
    """A time step in Simulation.dt's range (the one range for scene files and ``Scene.step``)."""
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or not (
            _DT["lo"] <= dt <= _DT["hi"]):
        raise ParameterError(f"dt={short(dt)}: must be in {_range_text(_DT)}")
    return float(dt)
