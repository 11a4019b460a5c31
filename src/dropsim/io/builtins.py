"""The built-in scenes (``dropsim simulate --builtin NAME``: the paper's experiments) and the
demo's two shots (``dropsim demo``), as scene specs."""

from __future__ import annotations

import copy
import difflib
import math

from .scenefile import SceneError, SceneSpec, parse_scene

__all__ = ["BUILTINS", "builtin_scene", "describe_builtins", "demo_scene", "pane_scene",
           "RAIN_MATERIAL", "PANE_TILT", "PANE_SIZE", "PANE_CENTRE"]


RAIN_MATERIAL = {"mu_kinetic": 0.02, "pinning": 0.3, "beta": 30.0, "adhesion": 1.5}


def _bunny_body(**material):
    return {"name": "bunny", "mesh": "builtin:bunny", "resolution": 1024,
            "material": {**RAIN_MATERIAL, **material}}


def _bunny_rain(intensity, wind=(0, 0, 0), frames=90, name="bunny"):
    return {"name": name,
            "description": f"the bunny (discontinuous UVs) under {intensity} mm/h rain, wind "
                           f"{list(wind)} m/s",
            "simulation": {"fps": 30, "substeps": 33, "frames": frames, "capacity": 20000,
                           "surface": {"trail_subdivision": 1, "coalesce_every": 2}},
            "environment": {"wind": list(wind), "kill_plane": -0.5},
            "bodies": [_bunny_body()],
            "emitters": [{"type": "rain", "intensity": intensity, "height": 0.35,
                          "size": [0.3, 0.25], "center": [-0.015, 0.0],
                          **({"aim": "upwind"} if any(wind) else {})}]}


BUILTINS = {
    "facet": {
        "description": "droplets on a tilted plane with continuous UVs: condensation plus a source "
                       "at the top (the paper's facet experiment)",
        "simulation": {"fps": 30, "substeps": 33, "frames": 60, "surface": {"trail_subdivision": 2}},
        "bodies": [{"name": "facet", "mesh": "builtin:plane", "scale": 0.3, "rotate": [0, 0, 35],
                    "resolution": 512, "material": {"mu_kinetic": 0.02, "pinning": 0.5}}],
        "emitters": [{"type": "condensation", "body": "facet", "count": 300,
                      "median_diameter": 2.5e-3, "sigma": 1.4},
                     {"type": "source", "body": "facet", "uv": [0.9, 0.5], "mass_rate": 2e-4,
                      "droplet_mass": 2e-5}]},
    "bunny": _bunny_rain(10.0),
    "two-surfaces": {
        "description": "one droplet falls on a tilted plate, runs off onto a second plate below and "
                       "off again: the four conversions of the paper's figure 12",
        "simulation": {"fps": 30, "substeps": 33, "frames": 60, "capacity": 64,
                       "surface": {"coalescence": False}},
        "environment": {"kill_plane": -1.0},
        "bodies": [{"name": "upper", "mesh": "builtin:plane", "scale": 0.2, "translate": [0, 0.5, 0],
                    "rotate": [0, 0, -25], "material": {"pinning": 0.0, "mu_kinetic": 0.05,
                                                         "beta": 0.0}},
                   {"name": "lower", "mesh": "builtin:plane", "scale": 0.2,
                    "translate": [0.2, 0.2, 0], "rotate": [0, 0, 25],
                    "material": {"pinning": 0.0, "mu_kinetic": 0.05, "beta": 0.0}}],
        "emitters": [{"type": "drops", "positions": [[-0.04, 0.6, 0.0]], "mass": 3e-5}]},
    "sphere": {
        "description": "rain on a sphere: drops slide round it and fall from the underside",
        "simulation": {"fps": 30, "substeps": 33, "frames": 60, "capacity": 20000,
                       "surface": {"trail_subdivision": 1, "coalesce_every": 2}},
        "environment": {"kill_plane": -0.5},
        "bodies": [{"name": "sphere", "mesh": "builtin:sphere", "scale": 0.1, "resolution": 512,
                    "material": {"mu_kinetic": 0.02, "pinning": 0.2, "adhesion": 1.0}}],
        "emitters": [{"type": "rain", "intensity": 25.0, "height": 0.3, "shape": "disc",
                      "radius": 0.12}]},
    "wind": [
        {**_bunny_rain(10.0, (0, 0, 0), 60, "wind-0")},
        {**_bunny_rain(10.0, (10, 0, 0), 60, "wind-x10")},
        {**_bunny_rain(10.0, (0, 0, 5), 60, "wind-z5")},
    ],
    "rain-levels": [
        _bunny_rain(2.5, frames=60, name="rain-light"),
        _bunny_rain(10.0, frames=60, name="rain-moderate"),
        _bunny_rain(50.0, frames=60, name="rain-heavy"),
    ],
}


def builtin_scene(name: str) -> list[SceneSpec]:
    """The built-in scene ``name`` as a list of specs (one per variant)."""
    if name not in BUILTINS:
        near = difflib.get_close_matches(name, BUILTINS, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else "."
        raise SceneError(f"unknown built-in scene {name!r}{hint} Choose from: "
                         f"{', '.join(BUILTINS)}.")
    data = BUILTINS[name]
    variants = data if isinstance(data, list) else [data]
    out = []
    for v in variants:
        d = {k: val for k, val in copy.deepcopy(v).items()}
        out.append(parse_scene(d, name=d.get("name", name), source=f"builtin:{name}"))
    return out


def describe_builtins() -> list[tuple[str, str]]:
    rows = []
    for k, v in BUILTINS.items():
        if isinstance(v, list):
            rows.append((k, "; ".join(x["description"] for x in v)))
        else:
            rows.append((k, v["description"]))
    return rows


#: the pane: 0.3 m of glass standing upright, tilted 12 degrees back, its centre 0.17 m up
PANE_TILT, PANE_SIZE, PANE_CENTRE = 78.0, 0.3, (0.0, 0.17, 0.0)


def demo_scene(seconds: float, fps: float, resolution: int):
    """The bunny shot: moderate rain and a breeze."""
    substeps = 17
    frames = max(int(round(seconds * fps)), 1)
    return parse_scene({
        "name": "demo",
        "description": "a downpour with a breeze on the Stanford bunny",
        "simulation": {"fps": fps, "substeps": substeps, "frames": frames,
                       "seed": 7, "capacity": 40000,
                       "surface": {"trail_subdivision": 1, "coalesce_every": 2}},
        "environment": {"wind": [1.5, 0.0, 0.4], "gust": [1.0, 0.0, 0.0], "gust_period": 3.0,
                        "kill_plane": -0.3},
        "bodies": [{"name": "bunny", "mesh": "builtin:bunny", "resolution": resolution,
                    "material": {"mu_kinetic": 0.03, "pinning": 1.2, "beta": 40.0,
                                 "adhesion": 1.5}}],
        "emitters": [{"type": "rain", "intensity": 120.0, "height": 0.35, "size": [0.28, 0.22],
                      "center": [-0.03, 0.0], "d_min": 1.0e-3, "d_max": 5e-3,
                      "aim": "upwind"}],
    }, name="demo", source="dropsim demo")


def pane_scene(seconds: float, fps: float, resolution: int):
    """The pane shot: heavy, large-drop rain blown onto a glass pane, the bunny behind it."""
    frames = max(int(round(seconds * fps)), 1)
    return parse_scene({
        "name": "demo-pane",
        "description": "rain blown onto a window pane, the bunny behind the glass",
        "simulation": {"fps": fps, "substeps": 17, "frames": frames, "seed": 11,
                       "capacity": 40000,
                       "surface": {"trail_subdivision": 1, "coalesce_every": 2}},
        "environment": {"wind": [0.3, 0.0, -4.0], "gust": [0.0, 0.0, -1.5], "gust_period": 2.5},
        "bodies": [
            {"name": "pane", "mesh": "builtin:plane", "scale": PANE_SIZE,
             "resolution": resolution, "rotate": [PANE_TILT, 0, 0],
             "translate": list(PANE_CENTRE), "look": "glass",
             "material": {"contact_angle": 75.0, "advancing_angle": 85.0,
                          "receding_angle": 55.0, "mu_kinetic": 0.02, "pinning": 0.6,
                          "beta": 30.0}},
            {"name": "bunny", "mesh": "builtin:bunny", "resolution": max(resolution // 2, 64),
             "translate": [0.0, PANE_CENTRE[1] - 0.5 * PANE_SIZE * math.sin(math.radians(
                 PANE_TILT)) + 1e-4, -0.32], "rotate": [0, 25, 0],
             "color": [0.78, 0.62, 0.45]}],
        "emitters": [{"type": "rain", "intensity": 250.0, "height": 0.7, "size": [0.34, 0.12],
                      "center": [0.0, 0.0], "d_min": 1.3e-3, "d_max": 4.5e-3,
                      "aim": "upwind"}],
    }, name="demo-pane", source="dropsim demo")
