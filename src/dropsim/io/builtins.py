"""The built-in scenes (``dropsim simulate --builtin NAME``: the paper's experiments) and the
demo's two shots (``dropsim demo``), as scene specs."""

from __future__ import annotations

import copy
import difflib
import math

from .scenefile import SceneError, SceneSpec, parse_scene

__all__ = ["BUILTINS", "builtin_scene", "describe_builtins", "demo_scene", "pane_scene",
           "windshield_scene", "face_scenes", "RAIN_MATERIAL", "SKIN_MATERIAL", "PANE_TILT", "PANE_SIZE", "PANE_CENTRE",
           "WINDSHIELD_RAKE", "WINDSHIELD_CENTRE", "DRIVE", "SIDE_WINDOW_LEAN",
           "SIDE_WINDOW_CENTRE", "side_window_scene"]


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


#: the windshield: raked 60 degrees from upright (its top towards +z, the driver), its middle
#: 1.1 m up; the car drives towards -z at DRIVE m/s, so the scene (simulated in the car's
#: frame) has the air, and the rain in it, coming at the glass at that speed
WINDSHIELD_RAKE, WINDSHIELD_CENTRE, DRIVE = -30.0, (0.0, 1.1, 0.0), 25.0


#: a car's glass: water beads on it at 60 degrees, pinned until the air or a blade moves it
CAR_GLASS = {"contact_angle": 60.0, "advancing_angle": 75.0, "receding_angle": 40.0,
             "mu_kinetic": 0.05, "mu_static": 0.3, "pinning": 1.0, "beta": 40.0}
#: the car scenes' surface settings: trails (their many tiny drops kept in check by spacing
#: and the film), merging every second step
CAR_SURFACE = {"trail_subdivision": 1, "coalesce_every": 2, "trail_spacing": 15.0,
               "film_age": 0.5}


def _windshield(seconds: float = 3.0, fps: float = 30.0, resolution: int = 512) -> dict:
    """Driving at 25 m/s (90 km/h) through rain with two wipers going: a car's windshield,
    in the car's frame (the air and the rain come at it at the car's speed; the drops feel
    the boundary layer over the glass, run up it and are blown off its top), and the hood
    in front of it."""
    frames = max(int(round(seconds * fps)), 1)
    cx, cy, cz = WINDSHIELD_CENTRE
    a = math.radians(WINDSHIELD_RAKE)
    # the glass's bottom edge (object z = -0.425) in the world: the hood starts there
    by, bz = cy + 0.425 * math.sin(a), cz - 0.425 * math.cos(a)
    # (parked along the bottom edge pointing right, they sweep up and over to the left: a
    # left-hand-drive car's tandem wipers, seen from the driver's seat)
    wiper = {"body": "windshield", "arm": 0.47, "blade": 0.56, "sweep": -105.0,
             "period": 1.1, "pause": 0.25, "rest": [1.0, 0.0, 0.0]}
    return {
        "name": "windshield",
        "description": "driving at 25 m/s through rain, two wipers going, seen from the "
                       "driver's seat",
        "simulation": {"fps": fps, "substeps": 17, "frames": frames, "seed": 5,
                       "capacity": 60000,
                       "surface": dict(CAR_SURFACE)},
        "environment": {"wind": [0.0, 0.0, DRIVE], "boundary_layer": 0.02, "lift_ratio": 1.0,
                        "kill_plane": 0.3},
        "maps": {"elongation": 1.6},          # drops running up the glass drawn long
        "bodies": [
            {"name": "windshield", "mesh": "builtin:windshield", "resolution": resolution,
             "rotate": [WINDSHIELD_RAKE, 0, 0], "translate": list(WINDSHIELD_CENTRE),
             "look": "glass",
             "material": dict(CAR_GLASS)},
            # (the hood in front, and on under the glass as the dashboard, where no rain gets)
            {"name": "hood", "mesh": "builtin:plane", "scale": [1.8, 1.0, 2.4],
             "resolution": max(resolution // 4, 64), "rotate": [-4.0, 0, 0],
             "translate": [0.0, by - 0.05, bz - 0.7], "color": [0.30, 0.05, 0.06],
             "material": {"contact_angle": 85.0, "pinning": 0.5}}],
        "wipers": [{**wiper, "pivot": [0.0, -0.02, -0.40]},
                   {**wiper, "pivot": [-0.62, -0.02, -0.40]}],
        "emitters": [{"type": "rain", "intensity": 60.0, "height": cy + 0.7,
                      "size": [1.8, 0.6], "center": [0.0, cz], "d_min": 1.0e-3,
                      "d_max": 4.5e-3, "aim": "upwind"}],
    }


BUILTINS["windshield"] = _windshield()

#: the driver's side window: 0.9 m long and 0.45 m high, its top leaning 15 degrees in (the
#: glass faces out, -x, and a little up), beside and behind the windshield
SIDE_WINDOW_LEAN, SIDE_WINDOW_CENTRE = 15.0, (-0.8, 1.05, 0.55)


def _side_window(seconds: float = 3.0, fps: float = 30.0, resolution: int = 512,
                 crosswind: float = 3.0) -> dict:
    """The driver's side window at 25 m/s through rain with a ``crosswind`` (m/s, from the
    left: it brings the rain onto the window), in the car's frame: the air runs along the
    glass, rearwards, and drags the drops back along it (they run sideways across the pane,
    not down it); its boundary layer has grown over the 2 m of car in front (about 4 cm)."""
    frames = max(int(round(seconds * fps)), 1)
    cx, cy, cz = SIDE_WINDOW_CENTRE
    return {
        "name": "side-window",
        "description": "a car's side window at 25 m/s through rain: the drops run back along "
                       "the glass",
        "simulation": {"fps": fps, "substeps": 17, "frames": frames, "seed": 7,
                       "capacity": 40000,
                       "surface": dict(CAR_SURFACE)},
        "environment": {"wind": [crosswind, 0.0, DRIVE], "boundary_layer": 0.04,
                        "lift_ratio": 1.0, "kill_plane": 0.3},
        "maps": {"elongation": 1.6},
        "bodies": [
            # (the plane's x is up the glass, its z along the car, its normal out)
            {"name": "side-window", "mesh": "builtin:plane", "scale": [0.45, 1.0, 0.9],
             "resolution": resolution, "rotate": [0, 0, 90.0 - SIDE_WINDOW_LEAN],
             "translate": [cx, cy, cz], "look": "glass",
             "material": dict(CAR_GLASS)}],
        "emitters": [{"type": "rain", "intensity": 60.0, "height": cy + 0.6,
                      "size": [0.5, 1.0], "center": [cx, cz], "d_min": 1.0e-3,
                      "d_max": 4.5e-3, "aim": "upwind"}],
    }


BUILTINS["side-window"] = _side_window()


#: skin: a contact angle near 90 degrees (sebum), drops held back by the skin's texture
SKIN_MATERIAL = {"contact_angle": 85.0, "advancing_angle": 95.0, "receding_angle": 65.0,
                 "mu_kinetic": 0.05, "mu_static": 0.15, "pinning": 0.5, "beta": 40.0,
                 "adhesion": 1.5}


def _face_body(resolution=512, **material):
    return {"name": "face", "mesh": "builtin:face", "resolution": resolution,
            "color": [0.80, 0.60, 0.50], "material": {**SKIN_MATERIAL, **material}}


def _below(landmark, dy):
    from ..geometry.shapes import face_landmark

    p = face_landmark(landmark)
    return [float(p[0]), float(p[1] - dy), float(p[2])]


def _tears(wind=(0.0, 0.0, 0.0), name="tears", seconds=4.0, fps=30.0, resolution=512):
    """Tears welling at the inner corners of both eyes and running down the cheeks (the
    paper's figures 17 and 18: no wind, and 10 m/s across the face)."""
    tear = {"type": "source", "body": "face", "mass_rate": 1e-5, "droplet_mass": 1.5e-6}
    return {"name": name,
            "description": f"tears from the inner corners of the eyes running down the cheeks, "
                           f"wind {list(wind)} m/s",
            "simulation": {"fps": fps, "substeps": 17, "frames": max(int(round(seconds * fps)),
                                                                      1),
                           "seed": 3, "capacity": 20000,
                           "surface": {"trail_subdivision": 1, "coalesce_every": 1}},
            "environment": {"wind": list(wind), "kill_plane": -0.3},
            "bodies": [_face_body(resolution)],
            "emitters": [{**tear, "point": _below("right_eye_inner", 0.006)},
                         {**tear, "point": _below("left_eye_inner", 0.006), "start": 0.4}]}


def _sweat(wind=(0.0, 0.0, 5.0), name="sweat", seconds=6.0, fps=30.0, resolution=512):
    """Sweat beading on the forehead and running (the paper's figure 19: 5 m/s of air at the
    face). The pores give about ten times a heavy real sweat rate (some 0.1 mg/(cm^2 s) on a
    forehead), so that the beads grow and run within seconds; wet skin holds them less."""
    from ..geometry.shapes import face_landmark

    fh = face_landmark("forehead")
    return {"name": name,
            "description": f"sweat beading on the forehead and running, wind {list(wind)} m/s",
            "simulation": {"fps": fps, "substeps": 17, "frames": max(int(round(seconds * fps)),
                                                                      1),
                           "seed": 4, "capacity": 40000,
                           "surface": {"trail_subdivision": 1, "coalesce_every": 1}},
            "environment": {"wind": list(wind), "kill_plane": -0.3},
            "bodies": [_face_body(resolution, pinning=0.35)],
            "emitters": [{"type": "sweat", "body": "face", "point": [float(x) for x in fh],
                          "radius": 0.035, "pores": 40, "mass_rate": 4e-5,
                          "droplet_mass": 2e-7},
                         {"type": "condensation", "body": "face", "count": 400,
                          "median_diameter": 0.4e-3, "sigma": 1.3}]}


BUILTINS["tears"] = [_tears(), _tears((10.0, 0.0, 0.0), "tears-wind-x10")]
BUILTINS["sweat"] = _sweat()


def face_scenes(seconds: float, fps: float, resolution: int):
    """The face shots of ``dropsim demo --scene face``: tears (figure 17) and sweat (19)."""
    return [parse_scene(_tears(seconds=seconds, fps=fps, resolution=resolution), name="tears",
                        source="dropsim demo"),
            parse_scene(_sweat(seconds=seconds, fps=fps, resolution=resolution), name="sweat",
                        source="dropsim demo")]


def windshield_scene(seconds: float, fps: float, resolution: int):
    """The windshield shot (see :func:`_windshield`)."""
    return parse_scene(_windshield(seconds, fps, resolution), name="windshield",
                       source="dropsim demo")


def side_window_scene(seconds: float, fps: float, resolution: int, crosswind: float = 3.0):
    """The side window (see :func:`_side_window`)."""
    return parse_scene(_side_window(seconds, fps, resolution, crosswind), name="side-window",
                       source="builtin:side-window")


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
