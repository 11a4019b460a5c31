"""Make the Blender-exported test meshes in this folder (run with the `bpy` module or
`blender --background --python make_meshes.py -- OUT_DIR`).

A UV sphere (16 segments, 8 rings, radius 0.1 m) unwrapped with Smart UV Project, exported
with UVs and *no material*: as OBJ (wm.obj_export), as glTF binary (export_scene.gltf) and as
ASCII PLY with s, t texture coordinates (wm.ply_export).
tests/test_interop.py checks that dropsim keeps these UVs, and, when bpy installs, makes the
files again with it and checks those too.
"""

import os
import sys

import bpy


def main(out):
    os.makedirs(out, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=0.1)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(island_margin=0.02)
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.object.material_slot_remove_unused()
    bpy.ops.export_scene.gltf(filepath=f"{out}/sphere.glb", export_format="GLB",
                              export_materials="NONE")
    bpy.ops.wm.obj_export(filepath=f"{out}/sphere.obj", export_materials=False)
    bpy.ops.wm.ply_export(filepath=f"{out}/sphere.ply", export_uv=True, ascii_format=True)


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(argv[0] if argv else ".")
    # the bpy 4.2 wheel with NumPy 2 crashes at interpreter exit after a glTF export (the
    # files are whole by then): leave without the interpreter's clean-up
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
