"""Make a skinned, animated glTF with Blender as a module (``pip install bpy``): an arm (a
capsule 0.6 m long, 5 cm thick, its own UVs) on two bones, waving. Usage::

    python make_arm.py OUT.glb [--evaluated FRAMES.npz]

``--evaluated`` also writes Blender's own deformed vertices (world space, metres, +Y up as
glTF) at a few frames, with the rest positions, for checking dropsim's skinning against it.
"""

import math
import sys

import bpy  # (first: it provides bmesh)
import bmesh
import numpy as np


def capsule(rings=16, segments=20, radius=0.05, length=0.6):
    bm = bmesh.new()
    verts = []
    for j in range(rings + 1):
        z = length * j / rings
        ring = [bm.verts.new((radius * math.cos(2 * math.pi * i / segments),
                              radius * math.sin(2 * math.pi * i / segments), z))
                for i in range(segments)]
        verts.append(ring)
    for j in range(rings):
        for i in range(segments):
            a, b = verts[j][i], verts[j][(i + 1) % segments]
            c, d = verts[j + 1][(i + 1) % segments], verts[j + 1][i]
            bm.faces.new((a, b, c, d))
    bot = bm.verts.new((0, 0, -radius * 0.8))
    top = bm.verts.new((0, 0, length + radius * 0.8))
    for i in range(segments):
        bm.faces.new((verts[0][(i + 1) % segments], verts[0][i], bot))
        bm.faces.new((verts[-1][i], verts[-1][(i + 1) % segments], top))
    bmesh.ops.triangulate(bm, faces=bm.faces[:])
    me = bpy.data.meshes.new("arm")
    bm.to_mesh(me)
    bm.free()
    return me


def main(out, evaluated=None):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    me = capsule()
    arm = bpy.data.objects.new("arm", me)
    scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    arm.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(island_margin=0.02)
    bpy.ops.object.mode_set(mode="OBJECT")

    rig_data = bpy.data.armatures.new("rig")
    rig = bpy.data.objects.new("rig", rig_data)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    upper = rig_data.edit_bones.new("upper")
    upper.head, upper.tail = (0, 0, 0), (0, 0, 0.3)
    fore = rig_data.edit_bones.new("fore")
    fore.head, fore.tail = (0, 0, 0.3), (0, 0, 0.6)
    fore.parent = upper
    bpy.ops.object.mode_set(mode="OBJECT")

    # skin by distance along the arm: smooth weights across the elbow
    arm.parent = rig
    mod = arm.modifiers.new("skin", "ARMATURE")
    mod.object = rig
    gu, gf = arm.vertex_groups.new(name="upper"), arm.vertex_groups.new(name="fore")
    for v in me.vertices:
        s = min(max((v.co.z - 0.22) / 0.16, 0.0), 1.0)
        gu.add([v.index], 1.0 - s, "REPLACE")
        gf.add([v.index], s, "REPLACE")

    # the wave: the upper arm swings 25 degrees, the forearm 70, over one second at 24 fps
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, 25
    pu, pf = rig.pose.bones["upper"], rig.pose.bones["fore"]
    for pb in (pu, pf):
        pb.rotation_mode = "XYZ"
    for frame, au, af in ((1, 0, 0), (7, 12, 40), (13, 25, 70), (19, 12, 40), (25, 0, 0)):
        pu.rotation_euler = (math.radians(au), 0, 0)
        pf.rotation_euler = (math.radians(af), 0, 0)
        pu.keyframe_insert("rotation_euler", frame=frame)
        pf.keyframe_insert("rotation_euler", frame=frame)
    bpy.ops.object.select_all(action="SELECT")
    bpy.ops.export_scene.gltf(filepath=out, export_format="GLB", export_animations=True,
                              export_skins=True, export_yup=True, export_apply=False)
    if evaluated:
        keep = {}
        rest = np.array([v.co[:] for v in me.vertices])
        keep["rest"] = np.stack([rest[:, 0], rest[:, 2], -rest[:, 1]], 1)      # +Y up
        for frame in (1, 5, 10, 13, 20):
            scene.frame_set(frame)
            dg = bpy.context.evaluated_depsgraph_get()
            ev = arm.evaluated_get(dg)
            m = ev.to_mesh()
            W = np.array(arm.matrix_world)
            P = np.array([v.co[:] for v in m.vertices])
            P = P @ W[:3, :3].T + W[:3, 3]
            keep[f"f{frame}"] = np.stack([P[:, 0], P[:, 2], -P[:, 1]], 1)
            ev.to_mesh_clear()
        np.savez(evaluated, **keep)


if __name__ == "__main__":
    args = sys.argv[1:]
    ev = None
    if "--evaluated" in args:
        k = args.index("--evaluated")
        ev = args[k + 1]
        del args[k:k + 2]
    main(args[0], ev)
    # (bpy 4.2 can crash while the interpreter shuts down, after everything is written:
    # leave at once, flushing first)
    import os

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
