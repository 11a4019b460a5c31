"""Load a dropsim run folder into Blender and render a frame.

    blender --background --python examples/blender/load_run.py -- RUN_DIR [options]
    python examples/blender/load_run.py RUN_DIR [options]     # with the bpy module
                                                              # (pip install 'dropsim[blender]')

Options: --frame N (default: the last), --out PNG (default RUN_DIR/blender.NNNN.png),
--size WxH (640x480), --samples N (16), --light X,Y,Z (direction the sunlight comes from, in
the run's world axes, y up; default 1,2,1), --view top|orbit (top: orthographic from +y over
the bodies), --displace (real displacement from the height maps, with subdivision),
--blend FILE (also save the scene as a .blend).

For each body of the run it imports BODY.obj (the mesh with the UVs the maps use; the run
writes it) and builds a material:

- BODY_normal.####.png: Image Texture, Source Image Sequence, Non-Color -> Normal Map node
  (Tangent Space, UV map "UVMap") -> Normal of the Principled BSDF;
- BODY_wetness.####.png (Non-Color): darkens Base Color and lowers Roughness where wet;
- BODY_height.####.exr (Non-Color) -> Displacement node with Midlevel 0 and Scale 1 (the
  heights are metres above the surface) -> Material Output, used with --displace.

The bodies sit under an empty that turns the run's y-up world into Blender's z-up one, and
take their per-frame transforms from the run's records (frames.jsonl). Only the standard library and bpy are
used, so it runs inside Blender's own Python.
"""

from __future__ import annotations

import json
import math
import os
import sys


def parse(argv):
    import argparse

    ap = argparse.ArgumentParser(prog="load_run.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a folder written by dropsim simulate")
    ap.add_argument("--frame", type=int, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--light", default="1,2,1")
    ap.add_argument("--view", choices=("orbit", "top"), default="orbit")
    ap.add_argument("--displace", action="store_true")
    ap.add_argument("--blend", default=None)
    return ap.parse_args(argv)


def sequence(bpy, path, frames):
    img = bpy.data.images.load(path, check_existing=True)
    img.source = "SEQUENCE"
    img.colorspace_settings.name = "Non-Color"
    return img


def image_node(nodes, img, frames, x, y):
    n = nodes.new("ShaderNodeTexImage")
    n.image = img
    n.interpolation = "Linear"
    n.extension = "EXTEND"
    n.image_user.frame_duration = frames
    n.image_user.frame_start = 1
    n.image_user.frame_offset = 0
    n.image_user.use_auto_refresh = True
    n.location = (x, y)
    return n


def material(bpy, run, name, frames, displace):
    mat = bpy.data.materials.new(f"{name}_water")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = nodes["Principled BSDF"]
    out = nodes["Material Output"]
    normal = image_node(nodes, sequence(bpy, os.path.join(run, f"{name}_normal.0001.png"),
                                        frames), frames, -900, 0)
    nmap = nodes.new("ShaderNodeNormalMap")
    nmap.space = "TANGENT"
    nmap.uv_map = "UVMap"
    nmap.location = (-500, 0)
    links.new(normal.outputs["Color"], nmap.inputs["Color"])
    links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    # wetness: darker base colour, lower roughness where water has been
    wet = image_node(nodes, sequence(bpy, os.path.join(run, f"{name}_wetness.0001.png"),
                                     frames), frames, -900, 350)
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.location = (-400, 350)
    mix.inputs["A"].default_value = (0.6, 0.6, 0.6, 1.0)
    mix.inputs["B"].default_value = (0.3, 0.3, 0.32, 1.0)
    links.new(wet.outputs["Color"], mix.inputs["Factor"])
    links.new(mix.outputs["Result"], bsdf.inputs["Base Color"])
    rough = nodes.new("ShaderNodeMapRange")
    rough.location = (-400, 150)
    rough.inputs["To Min"].default_value = 0.6
    rough.inputs["To Max"].default_value = 0.05
    links.new(wet.outputs["Color"], rough.inputs["Value"])
    links.new(rough.outputs["Result"], bsdf.inputs["Roughness"])
    # height (metres): Displacement with Midlevel 0 (the default 0.5 would push the whole
    # surface out by half a metre) and Scale 1
    height = image_node(nodes, sequence(bpy, os.path.join(run, f"{name}_height.0001.exr"),
                                        frames), frames, -900, -350)
    disp = nodes.new("ShaderNodeDisplacement")
    disp.inputs["Midlevel"].default_value = 0.0
    disp.inputs["Scale"].default_value = 1.0
    disp.location = (-400, -350)
    links.new(height.outputs["Color"], disp.inputs["Height"])
    if displace:
        links.new(disp.outputs["Displacement"], out.inputs["Displacement"])
        mat.displacement_method = "DISPLACEMENT"
    return mat


def matrix(values):
    from mathutils import Matrix

    return Matrix([values[4 * r: 4 * r + 4] for r in range(4)])


def records(run, man):
    """The run's per-frame records: frames.jsonl, one JSON object a line (manifest version 2;
    the manifest says how many frames are whole), or a version-1 manifest's per_frame."""
    if "per_frame" in man:
        return man["per_frame"]
    out = []
    with open(os.path.join(run, man["records"])) as fh:
        for line in fh:
            if len(out) == int(man.get("frames", 0)):
                break
            out.append(json.loads(line))
    return out


def main(argv):
    import bpy
    from mathutils import Vector

    args = parse(argv)
    run = os.path.abspath(args.run)
    with open(os.path.join(run, "manifest.json")) as fh:
        man = json.load(fh)
    if man.get("format") != "dropsim-run":
        raise SystemExit(f"{run}: not a dropsim run folder")
    per = records(run, man)
    n = len(per)
    if n == 0:
        raise SystemExit(f"{run}: the run has no frames yet")
    frame = args.frame or n
    if not 1 <= frame <= n:
        raise SystemExit(f"--frame {frame}: the run has frames 1 to {n}")
    w, h = (int(x) for x in args.size.lower().split("x"))
    light = [float(x) for x in args.light.split(",")]

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, n
    fps = float(man.get("fps", 30))
    scene.render.fps = max(1, round(fps))
    scene.render.fps_base = scene.render.fps / fps
    world = bpy.data.objects.new("dropsim_world", None)     # y up (run) -> z up (Blender)
    world.rotation_euler = (math.pi / 2, 0.0, 0.0)
    scene.collection.objects.link(world)
    names = [b["name"] for b in man["bodies"]]
    objs = []
    for name in names:
        obj_path = os.path.join(run, f"{name}.obj")
        if not os.path.exists(obj_path):
            raise SystemExit(f"{obj_path}: missing; run `dropsim export-mesh {run}`")
        # the file's own axes (no conversion): the parent turns y-up into z-up
        bpy.ops.wm.obj_import(filepath=obj_path, forward_axis="Y", up_axis="Z")
        ob = bpy.context.selected_objects[0]
        ob.name = name
        ob.parent = world
        ob.data.shade_smooth()
        ob.data.materials.clear()
        ob.data.materials.append(material(bpy, run, name, n, args.displace))
        if args.displace:
            mod = ob.modifiers.new("subdivide", "SUBSURF")
            mod.subdivision_type = "SIMPLE"
            mod.levels = mod.render_levels = 3
        for k, rec in enumerate(per, start=1):
            tf = (rec.get("transforms") or {}).get(name)
            if tf is not None:
                ob.matrix_basis = matrix(tf)
                ob.keyframe_insert("location", frame=k)
                ob.keyframe_insert("rotation_euler", frame=k)
        objs.append(ob)
    scene.frame_set(frame)
    bpy.context.view_layer.update()
    # camera framing the bodies
    pts = [ob.matrix_world @ Vector(c) for ob in objs for c in ob.bound_box]
    lo = Vector((min(p.x for p in pts), min(p.y for p in pts), min(p.z for p in pts)))
    hi = Vector((max(p.x for p in pts), max(p.y for p in pts), max(p.z for p in pts)))
    centre, size = (lo + hi) / 2, max((hi - lo).length, 1e-6)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    if args.view == "top":
        cam.data.type = "ORTHO"
        cam.data.ortho_scale = max(hi.x - lo.x, (hi.y - lo.y) * w / h)
        cam.location = (centre.x, centre.y, hi.z + size)
        cam.rotation_euler = (0.0, 0.0, 0.0)
    else:
        d = Vector((math.cos(math.radians(35)), -math.sin(math.radians(35)), 0.45)).normalized()
        cam.location = centre + d * size * 1.6
        cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.clip_end = size * 100
    scene.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 4.0
    sun.data.angle = math.radians(2)
    lx, ly, lz = light                                         # run axes, y up
    direction = Vector((lx, -lz, ly)).normalized()             # Blender axes, z up
    sun.rotation_euler = direction.to_track_quat("Z", "Y").to_euler()
    scene.collection.objects.link(sun)
    wld = bpy.data.worlds.new("sky")
    wld.use_nodes = True
    wld.node_tree.nodes["Background"].inputs["Color"].default_value = (0.05, 0.06, 0.08, 1.0)
    wld.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.3
    scene.world = wld
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args.samples
    scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    out = args.out or os.path.join(run, f"blender.{frame:04d}.png")
    scene.render.filepath = os.path.abspath(out)
    if args.blend:
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.blend))
    bpy.ops.render.render(write_still=True)
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(argv)
    sys.stdout.flush()
    os._exit(0)     # bpy 4.2 with NumPy 2 may crash in the interpreter's clean-up
