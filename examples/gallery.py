"""Stills of the paper's experiments from the built-in scenes, for docs/gallery/.

    python examples/gallery.py [--out docs/gallery] [--frames 45] [--size 640x360] [--only STEM ...]

Each scene is simulated (with its maps) for ``--frames`` frames at 30 fps and its last frame
rendered; ``README.md`` in the output folder captions each still with its scene and the
figure of Lin et al. 2022 it corresponds to.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from pathlib import Path

#: (file stem, built-in scene, variant, figure, caption, azimuth, elevation, margin)
SHOTS = [
    ("facet", "facet", 0, "Fig. 11 (a-c)", "condensation and a source on a tilted facet with "
     "continuous UVs: drops run down and leave trails", 20.0, 25.0, 0.75),
    ("bunny", "bunny", 0, "Fig. 11 (d-f), Fig. 16", "rain on the bunny's discontinuous "
     "xatlas atlas: tracks run on across the seams", 35.0, 14.0, 0.7),
    ("two-surfaces", "two-surfaces", 0, "Fig. 12-13", "a drop lands on a tilted plate, runs "
     "off onto a second plate and off again (air, surface, air, surface, air)", 30.0, 28.0, 0.7),
    ("sphere", "sphere", 0, "Fig. 15", "rain on a sphere: drops slide round it and fall from "
     "the underside", 30.0, 20.0, 0.8),
    ("wind-x10", "wind", 1, "Fig. 18", "the bunny under 10 m/s of wind along +x: the rain "
     "comes in slanted and the windward side gets the water", 35.0, 14.0, 0.7),
    ("bridges", None, 0, "Fig. 6-7", "condensation on a plate: drops that nearly touch are "
     "joined by liquid bridges, lone drops keep their round caps", 0.0, 55.0, 0.55),
    ("windshield", "windshield", 0, "beyond the paper", "driving at 25 m/s through heavy "
     "rain, from the driver's seat: drops land on the raked glass, run up it in the air's "
     "boundary layer and are blown off its top; two wipers gather them into the lines of "
     "beads at their blades; the road moves under the car", None, None, None),
    ("side-window", "side-window", 0, "beyond the paper", "the driver's side window at "
     "25 m/s through rain with a 3 m/s crosswind, seen from outside (the car's front to the "
     "left): the air runs along the glass and the drops run back along it, to the right, "
     "leaving streaks; the road moves past behind it", None, None, None),
    ("tears", "tears", 0, "Fig. 17", "tears well at the inner corners of both eyes of "
     "MediaPipe's canonical face, run down the cheeks leaving wet tracks, gather at the lips "
     "and drip off the chin; no wind", "face", None, None),
    ("tears-wind-x10", "tears", 1, "Fig. 18", "the same tears in 10 m/s of wind across the "
     "face (+x): they are pushed sideways along the nose and over the cheek", "face", None,
     None),
    ("sweat", "sweat", 0, "Fig. 19", "sweat beading on the forehead from 40 pores in 5 m/s of "
     "air at the face: the beads grow by merging, and the heaviest run down towards the "
     "brows", "face-sweat", None, None),
]

#: shots that need longer to show what they show (frames at 30 fps, when --frames is not
#: a quick test's few)
MIN_FRAMES = {"tears": 120, "tears-wind-x10": 120, "sweat": 150, "side-window": 90}


def bridge_scene(frames):
    from dropsim.io.scenefile import parse_scene

    return parse_scene({
        "name": "bridges",
        "simulation": {"fps": 30, "substeps": 10, "frames": frames, "seed": 3},
        "bodies": [{"name": "plate", "mesh": "builtin:plane", "scale": 0.08, "resolution": 512,
                    "material": {"contact_angle": 70.0, "pinning": 3.0}}],
        "emitters": [{"type": "condensation", "body": "plate", "count": 500,
                      "median_diameter": 1.6e-3, "sigma": 1.5}],
    }, name="bridges")


def main(argv=None):
    from dropsim.base.files import atomic_path
    from dropsim.io.run import read_manifest, run_to_folder
    from dropsim.io.builtins import builtin_scene
    from dropsim.render.video import frame_camera, render_run, run_bodies

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/gallery")
    ap.add_argument("--frames", type=int, default=45)
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--only", nargs="*", default=None, help="file stems to make")
    a = ap.parse_args(argv)
    w, h = (int(x) for x in a.size.lower().split("x"))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# Gallery", "",
             "Stills of the experiments of Lin et al. 2022 and of scenes beyond them, made by "
             "`python examples/gallery.py` from the built-in scenes ({} frames at 30 fps each; "
             "the side window 90, the face shots 120 and 150: tears and sweat take longer to "
             "run; the last one "
             "rendered by `dropsim.render`).".format(a.frames), ""]
    made = []
    with tempfile.TemporaryDirectory() as tmp:
        for stem, name, variant, fig, caption, az, el, margin in SHOTS:
            if a.only and stem not in a.only:
                continue
            spec = bridge_scene(a.frames) if name is None else builtin_scene(name)[variant]
            n = a.frames if a.frames < 20 else max(a.frames, MIN_FRAMES.get(stem, 0))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                run_to_folder(spec, Path(tmp) / stem, frames=n)
            bodies = run_bodies(read_manifest(Path(tmp) / stem))
            stage = None
            if name == "windshield":             # from the driver's seat, the road moving
                from dropsim.render.cameras import road_stage, windshield_camera

                cam, stage = windshield_camera(w, h), road_stage()
            elif name == "side-window":          # from outside, close to the glass
                from dropsim.render.cameras import road_stage, side_window_camera

                cam, stage = side_window_camera(w, h), road_stage()
            elif az in ("face", "face-sweat"):  # the face, from in front
                from dropsim.render.cameras import face_camera

                cam = face_camera("sweat" if az == "face-sweat" else "tears")
            else:
                cam = frame_camera(bodies, az, el, margin=margin)
            paths, _ = render_run(Path(tmp) / stem, Path(tmp) / f"{stem}-r", (w, h),
                                  camera=cam, video=False, stage=stage)
            from PIL import Image

            img = Image.open(paths[-1]).convert("RGB")
            target = out / f"{stem}.jpg"
            with atomic_path(target) as t:
                img.save(t, format="JPEG", quality=88)
            made.append(target)
            scene = f"`{spec.name}`" + ("" if name is None else f" (`dropsim simulate --builtin "
                                                                 f"{name}`)")
            lines += [f"## {stem}: {fig}", "", f"![{stem}]({target.name})", "",
                      f"{scene}: {caption}.", ""]
            print(f"wrote {target}", file=sys.stderr)
    if not a.only:
        with atomic_path(out / "README.md") as t:
            Path(t).write_text("\n".join(lines).rstrip() + "\n")
    return made


if __name__ == "__main__":
    main()
