"""The scene-file reference (``docs/scene-reference.md``), generated from the dataclasses the
scene file maps onto, so that it cannot drift from the code (a test compares the file with
:func:`scene_reference`). ``dropsim scene-reference -o docs/scene-reference.md`` rewrites it.
"""

from __future__ import annotations

import dataclasses
import math

from ..emitters import EMITTERS
from ..params import Environment, MapParams, Material, Simulation, SurfaceParams, Water
from ..wipers import Wiper
from .scenefile import BodySpec, OutputsSpec

__all__ = ["scene_reference", "TABLES"]

#: (heading, dataclass, what it is) in the order a scene file reads
TABLES = [
    ("[simulation]", Simulation, "frames, time step, seed and pool size"),
    ("[simulation.surface]", SurfaceParams, "the surface step: friction model switches, "
                                            "trails, merging, evaporation, sleeping"),
    ("[environment]", Environment, "gravity, wind and gusts, drag, kill plane (world frame, +y "
                                   "up)"),
    ("[water]", Water, "the liquid and the air"),
    ("[[bodies]]", BodySpec, "one table per body"),
    ("[bodies.material]", Material, "the surface's wetting and friction"),
    *[(f'[[emitters]] type = "{kind}"', cls, (cls.__doc__ or "").strip().split("\n\n")[0])
      for kind, cls in EMITTERS.items()],
    ("[[wipers]]", Wiper, "a blade on an arm turning about a pivot on a body: it pushes the "
                          "drops it meets and clears the wetness it passes"),
    ("[maps]", MapParams, "how droplets become the per-frame textures"),
    ("[outputs]", OutputsSpec, "which files a run writes"),
]


def _num(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return f"{x:g}"
    return str(x)


def _value(v) -> str:
    if v is None:
        return "(none)"
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, (tuple, list)):
        return "`[" + ", ".join(_value(x).strip("`") for x in v) + "]`"
    return f"`{_num(v)}`"


def _type(f) -> str:
    md = f.metadata
    if "type" in md:
        return md["type"]
    if md.get("body"):
        return "string or integer (a body)"
    if "vector" in md:
        n = md["vector"]
        return f"list of [{n} numbers]" if md.get("many") else f"{n} numbers"
    if md.get("choices"):
        c = md["choices"]
        return "true / false" if isinstance(c[0], bool) else "string"
    d = f.default
    if isinstance(d, tuple):
        return f"{len(d)} numbers"
    if isinstance(d, bool):
        return "true / false"
    if isinstance(d, int):
        return "integer"
    return "number"


def _range(f) -> str:
    md = f.metadata
    if md.get("most") is not None:
        lo = "(0" if md.get("positive") else f"[-{_num(md['most'])}"
        return f"each in {lo}, {_num(md['most'])}]"
    if isinstance(f.default, tuple) and "vector" not in md and md.get("hi") is not None:
        return f"length <= {_num(md['hi'])}"
    if "vector" in md and md.get("length") is not None:
        return f"length <= {_num(md['length'])}"
    if "vector" in md and (md.get("lo") is not None or md.get("hi") is not None):
        lo = "-inf" if md["lo"] is None else _num(md["lo"])
        hi = "inf" if md["hi"] is None else _num(md["hi"])
        return f"each in [{lo}, {hi}]"
    if md.get("choices"):
        c = md["choices"]
        return "" if isinstance(c[0], bool) else " ".join(f'`"{x}"`' for x in c)
    if "lo" not in md or (md["lo"] is None and md["hi"] is None):
        return ""
    lo = "-inf" if md["lo"] is None else _num(md["lo"])
    hi = "inf" if md["hi"] is None else _num(md["hi"])
    lb = "(" if md.get("lo_open") or md["lo"] is None else "["
    rb = ")" if md.get("hi_open") or md["hi"] is None else "]"
    return f"{lb}{lo}, {hi}{rb}"


def _default(f) -> str:
    md = f.metadata
    if md.get("shown"):
        return md["shown"]
    if md.get("auto"):
        return f"auto: {md['auto']}"
    if f.default is dataclasses.MISSING:
        return "(a table)" if f.default_factory is not dataclasses.MISSING else "required"
    return _value(f.default)


def _cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def scene_reference() -> str:
    """The reference as Markdown."""
    out = ["# Scene file reference", "",
           "Generated from the parameter dataclasses by `dropsim scene-reference` (a test "
           "checks that this file matches the code). Every key is optional unless it says "
           "required; a wrong value is refused naming the key, the value and its range; an "
           "unknown key is refused with the nearest valid name. Units are SI (m, s, kg); "
           "angles in degrees where the unit says deg. Ranges: `[a, b]` closed, `(a, b]` open "
           "at a.", ""]
    for heading, cls, what in TABLES:
        what = " ".join(what.split()).replace("``", "`").rstrip(".")
        out += [f"## `{heading}`", "", f"{what[:1].upper()}{what[1:]}. "
                f"(`{cls.__module__}.{cls.__name__}`)",
                "", "| key | type | unit | default | range | meaning |",
                "|---|---|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            if not f.init or f.name.startswith("_"):
                continue
            md = f.metadata
            out.append(f"| `{f.name}` | {_type(f)} | {md.get('unit', md.get('vunit', ''))} | "
                       f"{_cell(_default(f))} | {_range(f)} | {_cell(md.get('doc', ''))} |")
        if cls is BodySpec:
            out += ["", "A keyframe is `{time = s, translate = [x, y, z], rotate = [x, y, z]}`."]
        if cls is Simulation:
            out += ["", "Give `fps` and `substeps` (dt = 1 / (fps substeps) exactly), or `fps` "
                        "and `dt` (substeps = the fewest that keep each step at most dt). A "
                        "file with `dt` and `substeps` but no `fps` keeps the frame time "
                        "dt x substeps (with a warning when that is not a whole frame rate); "
                        "all three must agree."]
        out.append("")
    return "\n".join(out).rstrip() + "\n"
