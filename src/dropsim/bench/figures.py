"""Figures 15 and 16 of Lin et al. 2022, measured: what each method does with the same water.

**Figure 15** (the sphere): water starts at rest 30 degrees from the top of a sphere of radius
0.5 m (20,480 triangles; a coarser one with ``quick``), on both sides, and falls/slides for
``seconds``. Four methods:

- 3D SPH, plain and improved (SPlisHSPlasH, :mod:`dropsim.baselines.splishsplash`): one cube
  of 512 particles (r 1 cm, 0.17 m a side) each side, 5 cm above the surface;
- texture-space SPH (:mod:`dropsim.baselines.texture_sph`) and dropsim: a 4 x 4 patch of
  drops of radius 3 mm, 4 cm apart, each side, on the surface.

Each panel is a side view (x, y) at 0.4 s (the end with ``quick``), the start in grey; under them, the
mass-weighted mean polar angle of the water that is on the surface, and the fraction of the
water on the surface, against time, with the frictionless bead's analytic slide (from rest at
30 degrees: theta'' = (g / R) sin theta until it leaves at cos theta = 2/3 cos 30 degrees) as
the upper bound of how fast water can slide. "On the surface" is, for 3D SPH, a particle
within 0.3 m of the sphere (the cube's diagonal extent and the 5 cm it starts above); for texture-space SPH, a particle still on its
island; for dropsim, a surface droplet (trails included).

**Figure 16** (the bunny's discontinuous atlas): the same drops (radius 2.5 mm, at the centres
of random upward-facing triangles, where rain would sit) for texture-space SPH and dropsim on the bunny's xatlas atlas, gravity
down, for ``seconds``; the atlas in uv with its island borders in white, the water at the end,
and the fraction on the surface against time. Texture-space SPH removes a particle that leaves
its island (no seam handling, as in the paper's comparison); dropsim jumps it to the twin
island, so it only loses water that detaches and falls, which is counted apart.
"""

from __future__ import annotations

import math

import numpy as np

from ..baselines.splishsplash import PEER_MAP_QUICK

THETA0 = math.radians(30.0)
G = 9.81
BAND = 0.3         # m: 3D SPH water within this of the sphere is on it (a cube and its drop)
SNAP = 0.4         # s: the moment the figure-15 panels show


def bead_angle(t, radius, theta0=THETA0, g=G):
    """Polar angle (rad) of a frictionless bead sliding from rest at ``theta0`` on the outside
    of a sphere, at times ``t`` (NaN once it has left the surface, at cos = 2/3 cos theta0)."""
    from scipy.integrate import solve_ivp

    t = np.atleast_1d(np.asarray(t, float))
    leave = math.acos(2.0 / 3.0 * math.cos(theta0))

    def off(_, y):
        return y[0] - leave
    off.terminal = True
    sol = solve_ivp(lambda _, y: [y[1], g / radius * math.sin(y[0])], (0.0, float(t.max())),
                    [theta0, 0.0], dense_output=True, events=off, rtol=1e-9, atol=1e-12)
    out = sol.sol(t)[0]
    t_leave = sol.t_events[0][0] if len(sol.t_events[0]) else np.inf
    return np.where(t <= t_leave, out, np.nan)


def _polar(p):
    r = np.linalg.norm(p, axis=1)
    return np.arccos(np.clip(p[:, 1] / np.maximum(r, 1e-12), -1.0, 1.0))


def _patch(radius, n_side=4, gap=0.04):
    """Points of a n x n patch of drops ``gap`` apart round each of the two start points."""
    pts = []
    for s in (1.0, -1.0):
        c = np.array([s * math.sin(THETA0), math.cos(THETA0), 0.0])
        t1 = np.array([s * math.cos(THETA0), -math.sin(THETA0), 0.0])
        t2 = np.array([0.0, 0.0, 1.0])
        for i in range(n_side):
            for j in range(n_side):
                d = c * radius + ((i - (n_side - 1) / 2) * t1 + (j - (n_side - 1) / 2) * t2) * gap
                pts.append(d / np.linalg.norm(d) * radius)
    return np.array(pts)


def _finite(xs):
    """Floats, None where not finite (JSON has no NaN)."""
    return [float(x) if np.isfinite(x) else None for x in xs]


def _summary(times, kept, angle):
    return {"t": _finite(times), "kept": _finite(kept),
            "angle_deg": _finite(np.degrees(np.asarray(angle, float)))}


def _hemisphere_radius(mass):
    """Radius (m) of a hemisphere of water of ``mass`` kg (the drops these figures place)."""
    return (3.0 * np.asarray(mass, float) / (2.0 * math.pi * 1000.0)) ** (1.0 / 3.0)


def _dropsim_run(atlas, points, drop_r, seconds, samples):
    """dropsim with drops at ``points`` (object space); returns (times, kept, angle, frames:
    (world positions, radii) of the surface droplets at each sample, end radii, end uv,
    budget with ``crossed_seams``)."""
    from ..physics.pool import SURFACE
    from ..scene import Scene

    sc = Scene(capacity=4000, seed=3)
    b = sc.add_body(atlas)
    m = 1000.0 * 2.0 / 3.0 * math.pi * drop_r ** 3
    slots = sc.add_droplets_at_points(b, points, np.full(len(points), m))
    start = sc.droplets()["world"]
    island0 = atlas.face_island[sc.pool.face.numpy()[slots]]
    per = max(1, round(seconds / samples / (1.0 / 60.0)))
    dt = seconds / samples / per
    times, kept, angle = [0.0], [1.0], [float(_polar(start).mean())]
    frames = [(start, np.full(len(start), drop_r))]
    for k in range(samples):
        for _ in range(per):
            sc.step(dt)
        d = sc.droplets()
        on = d["phase"] == SURFACE
        frames.append((d["world"][on], _hemisphere_radius(d["mass"][on])))
        bud = sc.mass_budget()
        times.append((k + 1) * per * dt)
        kept.append((bud["surface"] + bud["trails"]) / bud["added"])
        w = d["mass"][on]
        angle.append(float((_polar(d["world"][on]) * w).sum() / w.sum()) if on.any()
                     else np.nan)
    still = sc.pool.phase.numpy()[slots] == SURFACE          # d, on, bud: the last sample's
    bud["crossed_seams"] = int((atlas.face_island[sc.pool.face.numpy()[slots]][still]
                                != island0[still]).sum())
    return times, kept, angle, frames, frames[-1][1], d["uv"][on], bud


def _tsph_run(atlas, points, drop_r, seconds, samples):
    """Texture-space SPH with a disc of particles round each of ``points``."""
    from ..baselines.texture_sph import TextureSPH
    from ..scene import Scene

    loc = Scene(capacity=len(points) + 1)
    b = loc.add_body(atlas)
    loc.add_droplets_at_points(b, points, np.full(len(points), 1e-6))
    uvs = loc.droplets()["uv"]
    s = TextureSPH(atlas, gravity=(0.0, -G, 0.0), spacing=1e-3)
    for uv in uvs:
        try:
            s.add_drop(uv, drop_r)
        except ValueError:
            pass
    n0 = s.n
    start = s.world_points()
    start_uv = s.uv.copy()
    times, kept, angle = [0.0], [1.0], [float(_polar(start).mean())]
    frames = [(start, None)]
    t = 0.0
    for k in range(samples):
        t_end = (k + 1) * seconds / samples
        while t < t_end - 1e-12:
            dt = min(s.stable_dt(), t_end - t)
            s.step(dt)
            t += dt
        times.append(t)
        kept.append(s.n / max(n0, 1))
        angle.append(float(_polar(s.world_points()).mean()) if s.n else np.nan)
        frames.append((s.world_points(), None))
    return times, kept, angle, frames, start_uv, s.uv.copy(), n0, s.leaked


def _sph3d_run(variant, seconds, samples, folder, subdivisions, map_resolution=40):
    """The SPlisHSPlasH peer: a cube each side at 30 degrees; (times, kept, angle, start, end)
    or the peer's reason for not running."""
    import trimesh

    from ..baselines.splishsplash import run_peer

    R, band, dt = 0.5, BAND, 5e-4
    steps = round(seconds / dt)
    every = max(1, steps // samples)
    dirs = [[math.sin(THETA0), math.cos(THETA0), 0.0], [-math.sin(THETA0), math.cos(THETA0), 0.0]]
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=R)
    r = run_peer(0, variant, warm=0, timed=steps, dt=dt, mesh=sphere,
                 mesh_name=f"icosphere-{subdivisions}", directions=dirs, folder=folder,
                 positions=True, sample_every=every, map_resolution=map_resolution)
    if "steps_per_s" not in r:
        return r
    times, kept, angle = [], [], []
    positions = [r["initial"]] + r["samples"]
    for k, p in enumerate(positions):
        ok = np.isfinite(p).all(1)
        on = ok & (np.linalg.norm(p, axis=1) - R < band)
        times.append(k * every * dt)
        kept.append(on.sum() / len(p))
        angle.append(float(_polar(p[on]).mean()) if on.any() else np.nan)
    return {"times": times, "kept": kept, "angle": angle,
            "frames": [(p, None) for p in positions], "blew_up": r.get("blew_up")}


def figure15(out_png, quick=False, folder=None):
    """Run the four methods on the sphere, draw the figure; returns the measured summary."""
    from ..geometry import shapes
    from ..geometry.atlas import bake_cached

    R = 0.5
    sub = 3 if quick else 5
    seconds = 0.05 if quick else 1.0
    samples = 4 if quick else 30
    atlas = bake_cached(shapes.icosphere(radius=R, subdivisions=sub), 256 if quick else 1024)[0]
    pts = _patch(R, 2 if quick else 4)
    res = {"sphere_radius_m": R, "triangles": len(atlas.faces), "seconds": seconds,
           "start_polar_deg": 30.0, "methods": {}}
    panels = {}
    snap = min(samples, round(SNAP / seconds * samples))
    res["snapshot_s"] = snap * seconds / samples
    res["snapshot_index"] = snap
    for variant, name in (("plain", "3D SPH plain"), ("improved", "3D SPH improved")):
        # (quick: the peer on the tables' icosphere-2, whose volume map it has built already)
        r = _sph3d_run(variant, seconds, samples, folder, 2 if quick else sub,
                       PEER_MAP_QUICK if quick else 40)     # (the tables' quick volume map)
        if "times" not in r:
            res["methods"][name] = {"skipped": r.get("skipped") or r.get("failed")}
            continue
        res["methods"][name] = {**_summary(r["times"], r["kept"], r["angle"]),
                                "what": "2 cubes of 512 particles (r 1 cm), 0.5 ms steps",
                                "mesh": f"icosphere-{2 if quick else sub}",
                                "blew_up": r["blew_up"]}
        panels[name] = (r["frames"][0][0], *r["frames"][min(snap, len(r["frames"]) - 1)])
    t, k, a, frames, _, _, n0, leaked = _tsph_run(atlas, pts, 3e-3, seconds, samples)
    res["methods"]["texture-space SPH"] = {**_summary(t, k, a), "particles": n0,
                                           "removed_at_borders": leaked,
                                           "what": f"{len(pts)} discs of r 3 mm, 1 mm spacing"}
    panels["texture-space SPH"] = (frames[0][0], *frames[snap])
    t, k, a, frames, _, _, bud = _dropsim_run(atlas, pts, 3e-3, seconds, samples)
    res["methods"]["dropsim"] = {**_summary(t, k, a), "what": f"{len(pts)} drops of r 3 mm",
                                 "air": bud["air"] / bud["added"],
                                 "fell": bud["lost"] / bud["added"]}
    panels["dropsim"] = (frames[0][0], *frames[snap])
    tt = np.linspace(0.0, seconds, 200)
    res["bead_angle_deg"] = {"t": _finite(tt[::10]),
                             "angle": _finite(np.degrees(bead_angle(tt, R))[::10])}
    res["figure"] = _draw_or_skip(_draw15, out_png, res, panels, tt,
                                  np.degrees(bead_angle(tt, R)), R)
    return res


ORDER15 = ("3D SPH plain", "3D SPH improved", "texture-space SPH", "dropsim")


def _draw_or_skip(draw, path, *args):
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        return "skipped: matplotlib is not installed (pip install 'dropsim[bench]')"
    draw(path, *args)
    return str(path)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    from ..base.files import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def _draw15(path, res, panels, tt, bead, R):
    plt = _plt()
    fig = plt.figure(figsize=(13, 7.2))
    gs = fig.add_gridspec(2, 4, height_ratios=[1.25, 1])
    snap = res["snapshot_index"]
    for c, name in enumerate(ORDER15):
        ax = fig.add_subplot(gs[0, c])
        ax.add_patch(plt.Circle((0, 0), 1.0, color="#c8ccd4", zorder=0))
        m = res["methods"][name]
        if name in panels:
            s, e, rad = panels[name]
            size = 3 if rad is None else np.clip((rad / 3e-3) ** 2 * 14, 2, 60)
            ax.scatter(s[:, 0] / R, s[:, 1] / R, s=3, c="#9aa0a8", lw=0)
            fin = np.isfinite(e).all(1)
            ax.scatter(e[fin, 0] / R, e[fin, 1] / R, s=size, c="#1f6fd6", lw=0)
            title = (f"{name}\non the surface: {100 * m['kept'][snap]:.0f} % at "
                     f"{res['snapshot_s']:.2g} s, {100 * m['kept'][-1]:.0f} % at "
                     f"{res['seconds']:g} s")
            if m.get("blew_up"):
                title += " (blew up)"
        else:
            ax.text(0, 0, "\n".join(_wrap(m["skipped"], 34)), ha="center", va="center",
                    fontsize=7)
            title = f"{name}\nnot run"
        ax.set_title(title, fontsize=9)
        ax.set_xlim(-1.6, 1.6)
        ax.set_ylim(-1.9, 1.5)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    ax1 = fig.add_subplot(gs[1, :2])
    ax2 = fig.add_subplot(gs[1, 2:])
    ax1.plot(tt, bead, "k--", lw=1, label="frictionless bead (analytic)")
    for name in ORDER15:
        m = res["methods"][name]
        if "t" in m:
            ax1.plot(m["t"], [np.nan if a is None else a for a in m["angle_deg"]], marker=".",
                     label=name)
            ax2.plot(m["t"], np.array(m["kept"]) * 100, marker=".", label=name)
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("mean polar angle of the water on the surface (deg)")
    ax1.legend(fontsize=7)
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("water on the surface (%)")
    ax2.set_ylim(-5, 105)
    ax2.legend(fontsize=7)
    fig.suptitle(f"Figure 15: water released 30 deg from the top of a sphere "
                 f"(R {R:g} m, {res['triangles']:,} triangles); grey: start, blue: "
                 f"{res['snapshot_s']:.2g} s later", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _wrap(text, width):
    import textwrap

    return textwrap.wrap(str(text), width)


def figure16(out_png, quick=False):
    """Texture-space SPH against dropsim on the bunny's discontinuous atlas."""
    from ..geometry import shapes
    from ..geometry.atlas import bake_cached

    atlas = bake_cached(shapes.bunny(), 256 if quick else 512)[0]
    n = 20 if quick else 150
    seconds = 0.05 if quick else 1.0
    samples = 4 if quick else 20
    rng = np.random.default_rng(16)
    F = len(atlas.faces)
    up = np.flatnonzero(atlas.face_normals[:, 1] > 0.3)      # where rain would sit
    faces = rng.choice(up, min(n, len(up)), replace=False)
    n = len(faces)
    pts = atlas.vertices[atlas.faces[faces]].mean(1)
    res = {"mesh": "bunny", "triangles": F, "islands": atlas.n_islands, "seconds": seconds,
           "drops": n, "methods": {}}
    t, k, _, _, uv0, uv1, n0, leaked = _tsph_run(atlas, pts, 2.5e-3, seconds, samples)
    res["methods"]["texture-space SPH"] = {"t": _finite(t), "kept": _finite(k),
                                           "particles": n0, "removed_at_borders": leaked}
    t2, k2, _, _, rad, uvd, bud = _dropsim_run(atlas, pts, 2.5e-3, seconds, samples)
    res["methods"]["dropsim"] = {"t": _finite(t2), "kept": _finite(k2),
                                 "air": bud["air"] / bud["added"],
                                 "fell": bud["lost"] / bud["added"],
                                 "lost_at_seams": 0.0,
                                 "crossed_seams": bud["crossed_seams"]}
    res["figure"] = _draw_or_skip(_draw16, out_png, res, atlas, uv0, uv1, uvd, rad)
    return res


def _draw16(path, res, atlas, uv0, uv1, uvd, rad):
    from matplotlib.collections import LineCollection

    plt = _plt()
    fig = plt.figure(figsize=(13, 5.4))
    gs = fig.add_gridspec(1, 3, width_ratios=[1, 1, 0.8])
    seg = atlas.he_uv
    ts, ds = res["methods"]["texture-space SPH"], res["methods"]["dropsim"]
    for c, (name, pts, size) in enumerate(
            (("texture-space SPH", uv1, 2), ("dropsim", uvd,
                                              np.clip((rad / 2.5e-3) ** 2 * 10, 1, 40)))):
        ax = fig.add_subplot(gs[0, c])
        ax.set_facecolor("#15181d")
        ax.add_collection(LineCollection(seg, colors="white", linewidths=0.5))
        ax.scatter(uv0[:, 0], uv0[:, 1], s=1, c="#5a606a", lw=0)
        ax.scatter(pts[:, 0], pts[:, 1], s=size, c="#4aa3ff", lw=0)
        m = res["methods"][name]
        extra = (f"{m['removed_at_borders']} of {m['particles']} particles removed at island "
                 "borders" if name.startswith("texture") else
                 f"{100 * m['air']:.0f} % in the air, {100 * m['fell']:.0f} % fell off; "
                 f"{m['crossed_seams']} drops crossed seams, none lost there")
        ax.set_title(f"{name}: {100 * m['kept'][-1]:.0f} % on the surface after "
                     f"{res['seconds']:g} s\n{extra}", fontsize=9)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    ax = fig.add_subplot(gs[0, 2])
    ax.plot(ts["t"], np.array(ts["kept"]) * 100, marker=".", label="texture-space SPH")
    ax.plot(ds["t"], np.array(ds["kept"]) * 100, marker=".", label="dropsim")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("water on the surface (%)")
    ax.set_ylim(-5, 105)
    ax.legend(fontsize=8)
    fig.suptitle(f"Figure 16: {res['drops']} drops on the bunny's atlas ({res['islands']} "
                 "islands, borders in white; grey: start, blue: end)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
