"""Scene files (TOML) and the built-in scenes.

A scene file maps one to one onto the parameter dataclasses::

    [simulation]             dropsim.params.Simulation (fps, substeps, dt, frames, seed,
                             capacity)
    [simulation.surface]     dropsim.params.SurfaceParams
    [environment]            dropsim.params.Environment (gravity, wind, gust, gust_period, ...)
    [water]                  dropsim.params.Water
    [[bodies]]               name, mesh (path relative to the file, or builtin:NAME), scale
                             (one number or [x, y, z], applied at load), unwrap, resolution,
                             translate, rotate (deg, x-y-z), and either
                             angular_velocity = [wx, wy, wz] (rad/s, world axes, about the
                             body's origin) or keyframes = [{time, translate, rotate}, ...]
    [bodies.material]        dropsim.params.Material
    [[emitters]]             type = "rain" | "source" | "condensation" | "drops" | "sweat", and the
                             fields of its dataclass (dropsim.emitters.EMITTERS)
    [[wipers]]               body, pivot, axis, rest, arm, blade, sweep, period, pause, ...
                             (dropsim.wipers.Wiper)
    [maps]                   dropsim.params.MapParams (profile, bridge, normal convention, ...)
    [outputs]                dir, maps (true), ply (false), usd (false), checkpoint_frames
                             (100), checkpoint_seconds (60)

Every key is checked: a wrong value names the key, the value and the allowed range; an unknown
key is refused with the nearest valid name. Keys and ranges come from the dataclasses' fields
(``dataclasses.fields``), so each parameter has one range, declared once.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from ..emitters import EMITTERS
from ..geometry.transforms import check_turns
from ..base.safety import NAME_PATTERN, FileProblem, check_memory, read_text, safe_name
from ..params import (Environment, MapParams, Material, ParameterError, Simulation,
                      SurfaceParams, Water, check, is_number, param, short, unknown_key, vector)

__all__ = ["SceneError", "SceneWarning", "SceneSpec", "load_scene", "parse_scene", "build_scene",
           "build_bodies"]


class SceneError(ValueError):
    """A scene file that cannot be run; the message names the key and the fix."""


class SceneWarning(UserWarning):
    """A scene that runs, but maybe not as its author meant (a frame rate, rain that misses)."""


#: largest scene file read (bytes)
MAX_SCENE_BYTES = 4 << 20
MAX_FLOW_TEXELS = 2048         # a flow texture's side at most (2048^2 x 3 float32: 48 MiB)

#: bytes per pool slot (the pool's fields, the free stack, trail and coalescence scratch), and
#: per texel of a body (atlas textures, painter buffers and the bake's temporaries), measured
#: on CPU with some margin; used to refuse a scene that cannot fit before allocating it
BYTES_PER_SLOT = 320
BYTES_PER_TEXEL = 400


def estimate_bytes(spec: "SceneSpec") -> dict:
    """Memory a spec needs, by part (bytes): the pool and each body's textures."""
    out = {"pool": spec.capacity * BYTES_PER_SLOT}
    for b in spec.bodies:
        out[f"body {b.name}"] = b.resolution ** 2 * BYTES_PER_TEXEL
    return out


def check_fits(spec: "SceneSpec"):
    """Refuse a spec whose pool and textures cannot fit in the memory available."""
    est = estimate_bytes(spec)
    big = max(est, key=est.get)
    fix = ("lower [simulation] capacity" if big == "pool" else
           f"lower the resolution of {big}")
    parts = ", ".join(f"{k} {v / 2 ** 20:.0f} MiB" for k, v in est.items())
    try:
        check_memory(f"scene {spec.name!r} ({parts})", sum(est.values()), fix)
    except ValueError as exc:
        raise SceneError(str(exc)) from None


def _unknown(where, keys, allowed):
    for k in keys:
        if k not in allowed:
            raise SceneError(unknown_key(where, k, allowed))


def _named(where, cls, exc) -> str:
    """A validator's message with the key path as the scene file spells it:
    ``Material.mu_kinetic=-1: ...`` read from [bodies.material] becomes
    ``bodies[0].material.mu_kinetic=-1: ...``; a message about the table as a whole
    (two fields that disagree) is prefixed with the table's path."""
    msg = str(exc)
    head = f"{cls.__name__}."
    return f"{where}.{msg[len(head):]}" if msg.startswith(head) else f"{where}: {msg}"


def _walk(where, cls, data, hooks=None, skip=()) -> dict:
    """The keyword arguments of ``cls`` in a TOML table: each key one of the dataclass's
    fields (else refused with the nearest name); a key with a hook read by it (a path, a body,
    a name: what the field's declaration cannot say); a string field checked to be one; a
    nested parameter table (``[bodies.material]``) walked the same way; every other value left
    for :func:`dropsim.params.check`, which the caller runs on the built object."""
    if not isinstance(data, dict):
        raise SceneError(f"{where}: must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_")}
    _unknown(where, data, set(fields) | set(skip))
    hooks = hooks or {}
    kw = {}
    for name, v in data.items():
        if name in skip:
            continue
        f, w = fields[name], f"{where}.{name}"
        if name in hooks:
            kw[name] = hooks[name](w, v)
        elif f.metadata.get("type") == "string":
            if not isinstance(v, str):
                raise SceneError(f"{w}={short(v)}: must be a string")
            kw[name] = v
        elif f.metadata.get("type") == "table":
            kw[name] = _table(w, f.default_factory, v)
        else:
            kw[name] = v
    return kw


def _table(where, cls, data, hooks=None, skip=()):
    """``cls`` built from a TOML table by :func:`_walk` and validated by
    :func:`dropsim.params.check` (one validator: the fields' declared ranges)."""
    kw = _walk(where, cls, data, hooks, skip)
    try:
        obj = cls(**kw)
        check(obj)
    except ParameterError as exc:
        raise SceneError(_named(where, cls, exc)) from None
    except TypeError as exc:
        raise SceneError(f"{where}: {exc}") from None
    return obj


@dataclass
class Keyframe:
    """One of a body's ``keyframes``: ``{time, translate, rotate}``."""

    time: float = param(0.0, "s", 0.0, 1e9, "the key's time")
    translate: tuple = vector((0.0, 0.0, 0.0), 3, "position of the body's origin", unit="m")
    rotate: tuple = vector((0.0, 0.0, 0.0), 3, "rotation about x, then y, then z", unit="deg")


@dataclass
class BodySpec:
    """A ``[[bodies]]`` table (the scene reference is generated from these fields)."""

    name: str = field(default="", metadata={"doc": "the body's name (letters, digits, _ . -): "
                                                   "file names, messages", "type": "string",
                                            "shown": "bodyN (N: its index)"})
    mesh: str = field(default="", metadata={"doc": "mesh file (OBJ, PLY, STL, glTF, GLB), "
                                                   "relative to the scene file, or "
                                                   "builtin:NAME; a run of # names a "
                                                   "sequence of files, one per frame "
                                                   "(walk.####.obj: a deforming body, "
                                                   "see sequence_fps)", "type": "string",
                                            "shown": "required"})
    sequence_fps: float | None = param(None, "frames/s", 0.0, 1e4, "frame rate of a mesh "
                                       "sequence (mesh = \"walk.####.obj\"; the first file "
                                       "is t = 0, interpolated between frames)", lo_open=True,
                                       auto="the simulation's fps")
    animation: str | None = field(default=None, metadata={
        "doc": "a deforming glTF body: the clip (name, or its index as a string) that plays "
               "the file's skin and morph targets", "type": "string", "shown": "none (rigid)"})
    loop: bool = param(False, choices=(False, True), doc="a deforming body's motion repeats "
                       "(else it holds its last frame)")
    fit_rigid: bool = param(True, choices=(True, False), doc="a deforming body's "
                            "least-squares rigid motion goes through its frame (exact "
                            "rotating-frame terms); false: all of it is deformation")
    scale: float = param(1.0, "", 1e-9, 1e9, "multiplies the file's coordinates to get metres "
                         "(one number, or [x, y, z]); applied when the mesh is loaded")
    unwrap: bool = param(False, choices=(False, True), doc="make a new atlas with xatlas even "
                         "if the mesh has UVs")
    resolution: int = param(512, "texels", 8, 16384, "size of the body's atlas and maps")
    translate: tuple = vector((0.0, 0.0, 0.0), 3, "position of the body's origin", unit="m")
    rotate: tuple = vector((0.0, 0.0, 0.0), 3, "rotation about x, then y, then z", unit="deg")
    keyframes: list | None = field(default=None, metadata={
        "doc": "[{time, translate, rotate}, ...]: a moving body, interpolated between keys "
               "(times increasing; linear in translate, the short way in rotate, so consecutive "
               "keys must differ by less than 180 degrees in each angle: more is refused, add "
               "keys in between)", "type": "array of tables"})
    angular_velocity: tuple | None = vector(None, 3, "about the body's origin, world axes: a "
                                            "spinning body (length at most 1e4; not with "
                                            "keyframes)", unit="rad/s", length=1e4)
    velocity: tuple | None = vector(None, 3, "a body moving at this constant velocity (its "
                                    "origin at translate + velocity t; with angular_velocity "
                                    "too, both): the air its drops meet is the wind minus its "
                                    "motion (not with keyframes; to ride with a vehicle, keep "
                                    "it still and set the wind to minus its velocity)",
                                    unit="m/s", length=1e4)
    material: Material = field(default_factory=Material, metadata={
        "doc": "[bodies.material]: see Material", "type": "table"})
    heat: str | None = field(default=None, metadata={
        "doc": "a heated zone: a square greyscale PNG over the body's atlas (top row v = 1, "
               "as its maps), relative to the scene file; white adds heat_rate to the "
               "evaporation there", "type": "string",
        "shown": "none"})
    heat_rate: float = param(2e-6, "kg/(m s)", 0.0, 1.0, "evaporation added where the heat "
                             "image is white: dm/dt = -(evaporation + heat_rate x image) a")
    flow: str | None = field(default=None, metadata={
        "doc": "a flow texture: a .npy file of shape (R, R, 3) over the body's atlas (row 0 "
               "at v = 0), the air over the surface per unit free-stream speed in the body's "
               "frame (from a CFD run), relative to the scene file; its drops meet that times "
               "the wind's speed relative to the body instead of the free stream",
        "type": "string", "shown": "none"})
    look: str = param("opaque", choices=("opaque", "glass"), doc="how `dropsim render` draws "
                      "it: 'opaque', or 'glass' (a clear pane: the scene behind shows through, "
                      "its drops are lenses)")
    color: tuple = vector((0.82, 0.78, 0.72), 3, "base colour in `dropsim render` (linear RGB, "
                          "each 0-1)", lo=0.0, hi=1.0)


@dataclass
class OutputsSpec:
    """The ``[outputs]`` table."""

    dir: str | None = field(default=None, metadata={
        "doc": "output folder, a relative path under the current folder (-o overrides)",
        "type": "string", "shown": "out/NAME (the scene's name)"})
    maps: bool = param(True, choices=(True, False), doc="write the per-frame maps and the "
                       "mesh with their UVs")
    ply: bool = param(False, choices=(False, True), doc="air droplets as PLY point clouds too")
    usd: bool = param(False, choices=(False, True), doc="the run as a USD stage (air.usdc; "
                      "needs usd-core)")
    checkpoint_frames: int = param(100, "frames", 0, 10 ** 7, "write the state (state.npz, what "
                                   "--resume starts from) every this many frames; 0: only "
                                   "at the end, on Ctrl-C or after checkpoint_seconds")
    checkpoint_seconds: float = param(60.0, "s", 0.0, 1e6, "... and after this many seconds of "
                                      "wall time since the last checkpoint; 0: off")


@dataclass
class SceneSpec:
    name: str = "scene"
    dt: float = 1.0 / 990.0
    substeps: int = 33
    fps: float = 30.0
    frames: int = 30
    seed: int = 0
    capacity: int = 100_000
    surface: SurfaceParams = field(default_factory=SurfaceParams)
    environment: Environment = field(default_factory=Environment)
    water: Water = field(default_factory=Water)
    bodies: list = field(default_factory=list)
    emitters: list = field(default_factory=list)     # (type, kwargs)
    wipers: list = field(default_factory=list)       # kwargs of dropsim.wipers.Wiper
    out_dir: str | None = None
    source: str = ""
    description: str = ""
    maps: MapParams = field(default_factory=MapParams)
    write_maps: bool = True
    write_ply: bool = False
    write_usd: bool = False
    checkpoint_frames: int = 100
    checkpoint_seconds: float = 60.0
    raw: dict = field(default_factory=dict)
    base_dir: str = "."


_TOP = {"simulation", "environment", "water", "bodies", "emitters", "wipers", "outputs", "name",
        "description", "maps"}
_SIM = {f.name for f in dataclasses.fields(Simulation)} | {"surface"}
_BODY = {f.name for f in dataclasses.fields(BodySpec)}
_OUTPUTS = {f.name for f in dataclasses.fields(OutputsSpec)}


def _emitter_keys(cls):
    return {f.name for f in dataclasses.fields(cls) if f.init} | {"type"}


_EMIT = {kind: _emitter_keys(cls) for kind, cls in EMITTERS.items()}


def _list(where, v, what):
    if not isinstance(v, list):
        raise SceneError(f"{where}: must be an array of tables ({what})")
    return v


def parse_scene(data: dict, base_dir: Path | None = None, name: str = "scene",
                source: str = "") -> SceneSpec:
    """Validate a scene mapping (as read from TOML) into a :class:`SceneSpec`: each table is
    walked over its dataclass's fields (:func:`_table`), so every key is checked against the
    one declaration of its range."""
    base = Path(base_dir) if base_dir is not None else Path(".")
    where = source or name
    if not isinstance(data, dict):
        raise SceneError(f"{where}: a scene is a table of tables")
    _unknown(where, data, _TOP)
    for k in ("name", "description"):
        if k in data and not isinstance(data[k], str):
            raise SceneError(f"{k}={short(data[k])}: must be a string")
    spec = SceneSpec(name=_safe("name", data.get("name", name), where), source=source,
                     description=data.get("description", ""), raw=copy.deepcopy(data),
                     base_dir=str(base))
    spec.maps = _table("maps", MapParams, data.get("maps", {}))
    sim = data.get("simulation", {})
    run = _table("simulation", Simulation, sim, skip={"surface"})
    spec.dt, spec.substeps, spec.fps = _timing(run, sim)
    spec.frames, spec.seed, spec.capacity = run.frames, run.seed, run.capacity
    spec.surface = _table("simulation.surface", SurfaceParams, sim.get("surface", {}))
    spec.environment = _table("environment", Environment, data.get("environment", {}))
    spec.water = _table("water", Water, data.get("water", {}))
    for i, b in enumerate(_list("bodies", data.get("bodies", []), "[[bodies]]")):
        spec.bodies.append(_body(f"bodies[{i}]", i, b, base, [x.name for x in spec.bodies]))
    names = [b.name for b in spec.bodies]
    for i, e in enumerate(_list("emitters", data.get("emitters", []), "[[emitters]]")):
        spec.emitters.append(_emitter(f"emitters[{i}]", e, names))
    for i, e in enumerate(_list("wipers", data.get("wipers", []), "[[wipers]]")):
        spec.wipers.append(_wiper(f"wipers[{i}]", e, names))
    o = _table("outputs", OutputsSpec, data.get("outputs", {}), hooks={"dir": _out_dir})
    spec.out_dir = o.dir
    spec.write_maps, spec.write_ply, spec.write_usd = o.maps, o.ply, o.usd
    spec.checkpoint_frames, spec.checkpoint_seconds = o.checkpoint_frames, o.checkpoint_seconds
    return spec


def _safe(where, v, prefix=""):
    try:
        return safe_name(where, v)
    except FileProblem as exc:
        raise SceneError(f"{prefix}: {exc}" if prefix else str(exc)) from None


def _body(w, i, b, base, taken) -> BodySpec:
    """A ``[[bodies]]`` table: its mesh found, its name free, its scale one number or three,
    its keyframes walked as :class:`Keyframe` tables."""

    def located(where, v, there):
        """The file ``v`` names, relative to the scene file, if ``there(path)``."""
        p = Path(v) if Path(v).is_absolute() else base / v
        if not there(p):
            raise SceneError(f"{where}={short(v)}: no such file ({p}); paths are relative to "
                             "the scene file")
        return str(p)

    def mesh(where, m):
        if not isinstance(m, str) or not m or "\x00" in m:
            raise SceneError(f"{where}={short(m)}: must be a file path or builtin:NAME")
        if "#" in Path(m).name and not m.startswith("builtin:"):
            from ..deform import DeformError, sequence_files

            p = Path(m) if Path(m).is_absolute() else base / m
            try:
                sequence_files(p)
            except DeformError as exc:
                raise SceneError(f"{where}={short(m)}: {exc}") from None
            return str(p)
        return m if m.startswith("builtin:") else located(where, m, Path.exists)

    def heat(where, h):
        if not isinstance(h, str) or not h or "\x00" in h:
            raise SceneError(f"{where}={short(h)}: must be a PNG file's path")
        return located(where, h, Path.is_file)

    def flow(where, h):
        if not isinstance(h, str) or not h or "\x00" in h:
            raise SceneError(f"{where}={short(h)}: must be a .npy file's path")
        if Path(h).suffix.lower() != ".npy":
            raise SceneError(f"{where}={short(h)}: must be a .npy file (numpy.save of an "
                             "(R, R, 3) float array)")
        return located(where, h, Path.is_file)

    def scale(where, v):
        if not isinstance(v, list):
            return v                                  # one number: checked as the field
        lo, hi = _BODY_SCALE["lo"], _BODY_SCALE["hi"]
        if not (len(v) == 3 and all(is_number(x) and math.isfinite(x) for x in v)):
            raise SceneError(f"{where}={short(v)}: must be a number or a list of 3 finite "
                             "numbers")
        if not all(lo <= x <= hi for x in v):
            raise SceneError(f"{where}={short(v)}: each must be in [{lo:g}, {hi:g}]")
        return tuple(float(x) for x in v)

    def keyframes(where, keys):
        if not isinstance(keys, list) or not keys:
            raise SceneError(f"{where}: must be a non-empty array of tables")
        kf = [_table(f"{where}[{k}]", Keyframe, key) for k, key in enumerate(keys)]
        if any(b2.time <= a2.time for a2, b2 in zip(kf, kf[1:])):
            raise SceneError(f"{where}: times must increase")
        try:
            check_turns([key.rotate for key in kf], where)
        except ValueError as exc:
            raise SceneError(str(exc)) from None
        return [(key.time, key.translate, key.rotate) for key in kf]

    if not isinstance(b, dict):
        raise SceneError(f"{w}: must be a table")
    _unknown(w, b, _BODY)
    if "mesh" not in b:
        raise SceneError(f"{w}.mesh: missing; give a mesh file or builtin:NAME")
    given = {**b, "name": _safe(f"{w}.name", b.get("name", f"body{i}"))}
    per_axis = isinstance(b.get("scale"), list)
    bs = _table(w, BodySpec, {**given, "scale": 1.0} if per_axis else given,
                hooks={"mesh": mesh, "keyframes": keyframes, "heat": heat, "flow": flow})
    if per_axis:
        bs.scale = scale(f"{w}.scale", b["scale"])
    seq = "#" in Path(bs.mesh).name and not bs.mesh.startswith("builtin:")
    if bs.animation is not None and (seq or Path(bs.mesh).suffix.lower() not in (".gltf",
                                                                                ".glb")):
        raise SceneError(f"{w}.animation: only a glTF/GLB mesh has animation clips")
    if bs.sequence_fps is not None and not seq:
        raise SceneError(f"{w}.sequence_fps: the mesh is not a sequence (name its frames "
                         "with a run of #: walk.####.obj)")
    if bs.keyframes is not None and bs.angular_velocity is not None:
        raise SceneError(f"{w}: give keyframes or angular_velocity, not both")
    if bs.keyframes is not None and bs.velocity is not None:
        raise SceneError(f"{w}: give keyframes or velocity, not both (keyframes move the body "
                         "already)")
    if bs.name in taken:
        raise SceneError(f"{w}.name={short(bs.name)}: two bodies have this name")
    return bs


_BODY_SCALE = next(f.metadata for f in dataclasses.fields(BodySpec) if f.name == "scale")


def _emitter(w, e, names):
    """An ``[[emitters]]`` table: its type, then the fields of that emitter's dataclass; a body
    given by name or index must be one of the scene's. Returns (type, validated keywords)."""
    if not isinstance(e, dict) or "type" not in e:
        raise SceneError(f"{w}: must be a table with a type ({', '.join(_EMIT)})")
    kind = e["type"]
    if not isinstance(kind, str) or kind not in _EMIT:
        near = difflib.get_close_matches(str(kind), _EMIT, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else "."
        raise SceneError(f"{w}.type={short(kind)}: unknown emitter{hint} Types: "
                         f"{', '.join(_EMIT)}.")

    body = _body_ref(names)
    cls = EMITTERS[kind]
    hooks = {f.name: body for f in dataclasses.fields(cls) if f.metadata.get("body")}
    em = _table(w, cls, {k: v for k, v in e.items() if k != "type"}, hooks=hooks)
    given = [k for k in e if k != "type"]
    return kind, {k: getattr(em, k) for k in given}


def _body_ref(names):
    def body(where, v):
        if v not in names and not (isinstance(v, int) and not isinstance(v, bool)
                                   and 0 <= v < len(names)):
            raise SceneError(f"{where}={short(v)}: no such body (bodies: {names})")
        return v
    return body


def _wiper(w, e, names) -> dict:
    """A ``[[wipers]]`` table: the validated keywords of a :class:`dropsim.wipers.Wiper`."""
    from ..wipers import Wiper

    if not isinstance(e, dict):
        raise SceneError(f"{w}: must be a table (body, pivot, arm, blade, sweep, period, ...)")
    wi = _table(w, Wiper, e, hooks={"body": _body_ref(names)})
    return {k: getattr(wi, k) for k in e}


def _out_dir(where, d):
    parts = Path(d).parts if isinstance(d, str) else ()
    if not isinstance(d, str) or not parts or Path(d).is_absolute() or "\\" in d or not all(
            NAME_PATTERN.match(x) for x in parts):
        raise SceneError(f"{where}={short(d)}: must be a relative folder path of safe names "
                         "(letters, digits, '_', '.', '-'; no '..', not absolute), resolved "
                         "from the current folder; pass -o to write anywhere else")
    return d


def _timing(run: Simulation, given: dict):
    """(dt, substeps, fps) of a [simulation] table. fps (default 30) with substeps, or with dt
    (substeps derived); dt and substeps without fps keep the frame time dt x substeps, with a
    warning when that is not a whole number of frames per second."""
    if "dt" in given and "substeps" in given and given["substeps"] != 0:
        frame = run.dt * run.substeps
        if "fps" not in given:
            fps = 1.0 / frame
            if abs(fps - round(fps)) > 1e-6 * fps:
                warnings.warn(f"simulation: dt = {run.dt:g} s x substeps = {run.substeps} gives "
                              f"{fps:.6g} frames per second; give fps = {round(fps)} and "
                              "substeps (dt is derived) for a whole frame rate", SceneWarning,
                              stacklevel=4)
            return run.dt, run.substeps, fps
        if abs(frame * run.fps - 1.0) > 1e-9:
            raise SceneError(f"simulation: fps = {run.fps:g}, substeps = {run.substeps} and dt = "
                             f"{run.dt:g} s disagree (1 / (fps substeps) = "
                             f"{1.0 / (run.fps * run.substeps):.6g} s); give two of them")
    try:
        return run.timing()
    except ParameterError as exc:
        raise SceneError(str(exc)) from None


def _make_emitter(kind, kw):
    return EMITTERS[kind](**kw)


def load_scene(path) -> SceneSpec:
    """Read and validate a TOML scene file."""
    p = Path(path)
    try:
        text = read_text(p, "scene file", MAX_SCENE_BYTES)
    except FileProblem as exc:
        raise SceneError(str(exc)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{p}: not valid TOML ({exc})") from None
    except RecursionError:
        raise SceneError(f"{p}: tables or arrays nested too deep to be a scene file") from None
    stem = re.sub(r"[^A-Za-z0-9_.\-]", "_", p.stem).lstrip(".-").replace("..", "_")[:64]
    try:
        return parse_scene(data, p.parent, name=stem or "scene", source=str(p))
    except RecursionError:
        raise SceneError(f"{p}: tables or arrays nested too deep to be a scene file") from None


def scene_toml(data: dict, base_dir=None, header: str = "") -> str:
    """A scene table as scene-file text (tomli-w), loadable from any folder: relative mesh
    paths made absolute against ``base_dir`` (where the scene came from); None values left
    out (a key's absence is its automatic value) and so are infinities (the defaults that are
    infinite)."""
    import tomli_w

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()
                    if v is not None and not (isinstance(v, float) and math.isinf(v))}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x

    data = clean(copy.deepcopy(data))
    for b in data.get("bodies", []) if isinstance(data.get("bodies"), list) else []:
        m = b.get("mesh") if isinstance(b, dict) else None
        if isinstance(m, str) and m and not m.startswith("builtin:") and \
                not Path(m).is_absolute():
            b["mesh"] = str((Path(base_dir or ".") / m).resolve())
    text = tomli_w.dumps(data)
    return (f"# {header}\n" if header else "") + text


def build_scene(spec: SceneSpec, device=None):
    """Make a :class:`dropsim.scene.Scene` from a spec (meshes loaded and baked, cached)."""
    from ..scene import Scene

    check_fits(spec)
    sc = Scene(capacity=spec.capacity, params=spec.surface, environment=spec.environment,
               water=spec.water, device=device, seed=spec.seed)
    for b, atlas, tf, deformation in build_bodies(spec):
        body = sc.add_body(atlas, transform=tf, material=b.material, name=b.name)
        if deformation is not None:
            from ..deform import DeformError

            try:
                sc.set_deformation(body, deformation, fit_rigid=b.fit_rigid)
            except (DeformError, ValueError) as exc:
                raise SceneError(f"{b.name}: {exc}") from None
        if b.flow is not None:
            try:
                sc.set_flow(body, flow_texture(b.flow))
            except ValueError as exc:
                raise SceneError(f"{b.name}.flow: {exc}") from None
        if b.heat is not None:
            try:
                sc.set_heat(body, heat_image(b.heat), b.heat_rate)
            except ValueError as exc:
                raise SceneError(f"{b.name}.heat: {exc}") from None
    for kind, kw in spec.emitters:
        sc.add_emitter(_make_emitter(kind, copy.deepcopy(kw)))
    from ..wipers import Wiper

    for i, kw in enumerate(spec.wipers):
        try:
            sc.add_wiper(Wiper(**kw))
        except ValueError as exc:
            raise SceneError(f"wipers[{i}]: {exc}") from None
    try:
        sc.check_emitters(spec.dt)
    except ValueError as exc:
        raise SceneError(str(exc)) from None
    return sc


def flow_texture(path) -> "np.ndarray":
    """A flow texture file (.npy, (R, R, 3) floats, rows by v) as float32; a ValueError that
    names what is wrong with it."""
    import numpy as np

    try:
        a = np.load(path, mmap_mode="r", allow_pickle=False)    # (its shape before its data)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a numpy .npy file ({exc})") from None
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiu":
        raise ValueError(f"{path}: holds {getattr(a, 'dtype', type(a).__name__)} values; a "
                         "flow texture is numbers")
    if a.ndim == 3 and a.shape[0] > MAX_FLOW_TEXELS:
        raise ValueError(f"{path}: {a.shape[0]} texels a side; a flow texture has at most "
                         f"{MAX_FLOW_TEXELS} (the air varies over centimetres, not texels)")
    return np.array(a, np.float32)


def heat_image(path) -> "np.ndarray":
    """A heat image file as (R, R) float32 in [0, 1], rows by v (a PNG's top row is v = 1):
    greyscale, or the mean of its colour channels (alpha ignored)."""
    import numpy as np

    from ..base.files import read_png

    a, bits = read_png(path, flip=True)
    a = a.astype(np.float32) / float(2 ** bits - 1)
    if a.ndim == 3:
        a = a[..., :3].mean(axis=2) if a.shape[2] >= 3 else a[..., 0]
    if a.shape[0] != a.shape[1]:
        raise ValueError(f"{path}: {a.shape[1]} x {a.shape[0]} pixels; a heat image must be "
                         "square (it covers the body's square atlas)")
    return a


def body_deformation(b: "BodySpec", fps: float):
    """The :class:`dropsim.deform.Deformation` a body's table asks for (a mesh sequence, a
    glTF clip), or None for a rigid body."""
    from ..deform import GltfAnimation, MeshSequence

    if "#" in Path(b.mesh).name and not b.mesh.startswith("builtin:"):
        return MeshSequence(b.mesh, b.sequence_fps or fps, scale=b.scale, loop=b.loop)
    if b.animation is not None:
        clip = int(b.animation) if b.animation.isdigit() else b.animation
        return GltfAnimation(b.mesh, clip, scale=b.scale, loop=b.loop)
    return None


def build_bodies(spec: SceneSpec):
    """[(BodySpec, Atlas, transform, deformation or None)] of a spec: meshes loaded and baked
    (cached), transforms and deformations made; nothing else (no pool, no BVH), for readers
    such as the renderer."""
    from ..geometry.atlas import bake_cached
    from ..geometry.load import load_mesh
    from ..geometry.mesh import MeshError
    from ..geometry.transforms import Keyframes, Spin, rigid

    out = []
    for i, b in enumerate(spec.bodies):
        try:
            deformation = body_deformation(b, spec.fps)
            if deformation is not None:
                mesh = deformation.rest_mesh(b.name, unwrap=b.unwrap)
            else:
                mesh = load_mesh(b.mesh, scale=b.scale, unwrap=b.unwrap)
        except MeshError as exc:
            raise SceneError(f"bodies[{i}].mesh: {exc}") from None
        atlas, _ = bake_cached(mesh, b.resolution)
        if b.keyframes:
            tf = Keyframes([k[0] for k in b.keyframes], [k[1] for k in b.keyframes],
                           [k[2] for k in b.keyframes])
        elif b.angular_velocity is not None or b.velocity is not None:
            tf = Spin(b.angular_velocity or (0.0, 0.0, 0.0), b.translate, b.rotate,
                      b.velocity or (0.0, 0.0, 0.0))
        else:
            tf = rigid(b.translate, b.rotate)
        out.append((b, atlas, tf, deformation))
    return out

