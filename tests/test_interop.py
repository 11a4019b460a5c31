"""Files for other tools: the mesh with the maps' UVs (OBJ, glTF), meshes from Blender keeping
their UVs, Draco, EXR channels OpenCV reads, and (with bpy) Blender itself."""

import os

os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")   # before OpenCV's first EXR read

import importlib.util
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import dropsim
from dropsim.geometry.atlas import bake
from dropsim.geometry.mesh import MeshError
from dropsim.io.export import export_bake
from dropsim.base.files import glb_pack, glb_unpack, read_exr
from dropsim.io.meshfile import export_mesh
from conftest import LIT_XZ, baked

DATA = Path(__file__).parent / "data" / "blender"
HAS_BPY = importlib.util.find_spec("bpy") is not None


# ---------------------------------------------------------------------- readers of our own
def obj_corners(path):
    """(positions (F, 3, 3), uvs (F, 3, 2)) of an OBJ's triangles, read line by line."""
    v, vt, faces = [], [], []
    for line in Path(path).read_text().splitlines():
        p = line.split()
        if not p:
            continue
        if p[0] == "v":
            v.append([float(x) for x in p[1:4]])
        elif p[0] == "vt":
            vt.append([float(x) for x in p[1:3]])
        elif p[0] == "f":
            c = [tuple(int(i) - 1 for i in q.split("/")[:2]) for q in p[1:]]
            for k in range(1, len(c) - 1):            # fan-triangulate polygons
                faces.append([c[0], c[k], c[k + 1]])
    f = np.array(faces)
    return np.array(v)[f[..., 0]], np.array(vt)[f[..., 1]]


def ply_corners(path):
    """(positions (F, 3, 3), uvs (F, 3, 2)) of an ASCII PLY with x y z s t vertices."""
    lines = Path(path).read_text().splitlines()
    end = lines.index("end_header")
    props = [ln.split()[-1] for ln in lines[:end] if ln.startswith("property float")]
    nv = int(next(ln.split()[-1] for ln in lines if ln.startswith("element vertex")))
    rows = np.array([[float(x) for x in ln.split()] for ln in lines[end + 1:end + 1 + nv]])
    col = {p: k for k, p in enumerate(props)}
    xyz, st = rows[:, [col["x"], col["y"], col["z"]]], rows[:, [col["s"], col["t"]]]
    faces = []
    for ln in lines[end + 1 + nv:]:
        c = [int(x) for x in ln.split()[1:]]
        faces += [[c[0], c[k], c[k + 1]] for k in range(1, len(c) - 1)]
    f = np.array(faces)
    return xyz[f], st[f]


_COMP = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "u1"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def glb_attribute(gltf, binary, acc_index):
    acc = gltf["accessors"][acc_index]
    view = gltf["bufferViews"][acc["bufferView"]]
    n = _NCOMP[acc["type"]]
    dt = np.dtype(_COMP[acc["componentType"]])
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride", dt.itemsize * n)
    raw = np.frombuffer(binary, np.uint8, count=stride * (acc["count"] - 1) + dt.itemsize * n,
                        offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (acc["count"], dt.itemsize * n), (stride, 1))
    return np.ascontiguousarray(rows).view(dt).reshape(acc["count"], n).astype(np.float64)


def glb_corners(path):
    """(positions, uvs with v up, tangents, normals, indices) of a GLB's first primitive."""
    gltf, binary = glb_unpack(Path(path).read_bytes())
    prim = gltf["meshes"][0]["primitives"][0]
    a = prim["attributes"]
    idx = glb_attribute(gltf, binary, prim["indices"]).astype(int).reshape(-1, 3)
    pos = glb_attribute(gltf, binary, a["POSITION"])
    uv = glb_attribute(gltf, binary, a["TEXCOORD_0"])
    uv[:, 1] = 1.0 - uv[:, 1]
    tan = glb_attribute(gltf, binary, a["TANGENT"]) if "TANGENT" in a else None
    nrm = glb_attribute(gltf, binary, a["NORMAL"]) if "NORMAL" in a else None
    return pos, uv, tan, nrm, idx


def canon(p, uv):
    """Triangles as sorted rows of (position, uv) corners, each rotated to its smallest corner:
    equal for two meshes with the same triangles whatever their order or triangulation start."""
    c = np.round(np.concatenate([p, uv], -1), 5)              # (F, 3, 5)
    out = []
    for tri in c:
        k = min(range(3), key=lambda i: tuple(tri[i]))
        out.append(np.roll(tri, -k, axis=0).reshape(-1))
    out = np.array(out)
    return out[np.lexsort(out.T[::-1])]


def loaded_corners(path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = dropsim.load_mesh(path)
    assert not any("no UVs" in str(w.message) for w in caught), [str(w.message) for w in caught]
    return m, m.vertices[m.faces], m.uvs[m.face_uvs]


# ---------------------------------------------------------------------- our mesh files
@pytest.mark.parametrize("name", ["bunny", "cube", "sphere"])
def test_written_meshes_carry_the_atlas_uvs_and_a_consistent_tangent_frame(tmp_path, name):
    _, a = baked(name, 64)
    obj, glb = export_mesh(a, tmp_path)
    assert (obj.name, glb.name) == (f"{name}.obj", f"{name}.glb")
    want_p, want_uv = a.vertices[a.faces], a.uvs[a.face_uvs]
    p, uv = obj_corners(obj)
    np.testing.assert_allclose(p, want_p, atol=1e-8)
    np.testing.assert_allclose(uv, want_uv, atol=1e-8)
    pos, uv, tan, nrm, idx = glb_corners(glb)
    np.testing.assert_allclose(pos[idx], want_p, atol=1e-6)
    np.testing.assert_allclose(uv[idx], want_uv, atol=1e-6)
    # glTF: unit tangents orthogonal to the normal, w = +-1, bitangent cross(N, T) w along dP/dv
    np.testing.assert_allclose(np.linalg.norm(tan[:, :3], axis=1), 1, atol=1e-5)
    assert np.abs((tan[:, :3] * nrm).sum(1)).max() < 1e-5
    assert set(np.unique(tan[:, 3])) <= {-1.0, 1.0}
    bt = np.cross(nrm, tan[:, :3]) * tan[:, 3:]
    tang_u = a.jacobian[:, :, 0]
    tang_v = a.jacobian[:, :, 1]
    for c in range(3):
        vi = idx[:, c]
        assert ((tan[vi, :3] * tang_u).sum(1) > 0).mean() > 0.99
        assert ((bt[vi] * tang_v).sum(1) > 0).mean() > 0.99
    # and dropsim reads both back with the same UVs (no re-unwrap)
    for f in (obj, glb):
        m, p2, uv2 = loaded_corners(f)
        np.testing.assert_allclose(uv2, want_uv, atol=1e-6)


def test_bake_and_run_write_the_mesh_and_info_checks_it(tmp_path):
    from typer.testing import CliRunner

    from dropsim.cli.main import app

    r = CliRunner().invoke(app, ["bake", "builtin:cube", "-r", "32", "-o", str(tmp_path / "b")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "b" / "cube.obj").exists() and (tmp_path / "b" / "cube.glb").exists()
    (tmp_path / "b" / "cube.obj").unlink()
    r = CliRunner().invoke(app, ["export-mesh", str(tmp_path / "b"), "-o", str(tmp_path / "m")])
    assert r.exit_code == 0, r.output
    _, uv = obj_corners(tmp_path / "m" / "cube.obj")
    a = dropsim.geometry.atlas.Atlas.load(tmp_path / "b" / "atlas.npz")
    np.testing.assert_allclose(uv, a.uvs[a.face_uvs], atol=1e-8)
    # a damaged mesh file is reported by info
    (tmp_path / "b" / "cube.glb").write_bytes(b"glTF broken")
    r = CliRunner().invoke(app, ["info", str(tmp_path / "b")])
    assert r.exit_code == 1 and "cube.glb" in r.output, r.output


# ---------------------------------------------------------------------- files from Blender
def file_corners(path):
    if path.suffix == ".obj":
        return obj_corners(path)
    if path.suffix == ".ply":
        return ply_corners(path)
    pos, puv, _, _, idx = glb_corners(path)
    return pos[idx], puv[idx]


@pytest.mark.parametrize("fname", ["sphere.obj", "sphere.glb", "sphere.ply"])
def test_blender_exports_keep_their_uvs(fname):
    path = DATA / fname
    m, p, uv = loaded_corners(path)
    fp, fuv = file_corners(path)
    assert len(fp) == m.n_faces
    # the file's layout, not xatlas's (same triangles, same corners, same uvs)
    np.testing.assert_allclose(canon(p, uv), canon(fp, fuv), atol=2e-5)
    a = bake(m, 64)                                          # and the atlas keeps it
    np.testing.assert_allclose(canon(a.vertices[a.faces], a.uvs[a.face_uvs]), canon(fp, fuv),
                               atol=2e-5)


def test_draco_gltf_is_decoded_and_refused_by_name_without_a_decoder(tmp_path, monkeypatch):
    import trimesh

    pytest.importorskip("DracoPy")
    src = trimesh.load(str(DATA / "sphere.obj"), process=False)
    src.export(str(tmp_path / "d.glb"), extension_draco=True)
    gltf, _ = glb_unpack((tmp_path / "d.glb").read_bytes())
    assert "KHR_draco_mesh_compression" in gltf["extensionsRequired"]
    m, p, uv = loaded_corners(tmp_path / "d.glb")
    fp, fuv = obj_corners(DATA / "sphere.obj")
    assert m.n_faces == len(fp)
    assert np.abs(m.vertices).max() > 0.09                  # not placeholder zeros
    np.testing.assert_allclose(np.sort(uv.reshape(-1, 2), 0), np.sort(fuv.reshape(-1, 2), 0),
                               atol=2e-3)                    # Draco quantises the UVs
    monkeypatch.setitem(sys.modules, "DracoPy", None)        # as if it were not installed
    with pytest.raises(MeshError, match="Draco-compressed.*pip install DracoPy"):
        dropsim.load_mesh(tmp_path / "d.glb")


def test_gltf_requiring_an_unknown_extension_is_refused_by_name(tmp_path):
    gltf, binary = glb_unpack((DATA / "sphere.glb").read_bytes())
    gltf["extensionsRequired"] = gltf["extensionsUsed"] = ["EXT_meshopt_compression"]
    (tmp_path / "m.glb").write_bytes(glb_pack(gltf, binary))
    with pytest.raises(MeshError, match="EXT_meshopt_compression"):
        dropsim.load_mesh(tmp_path / "m.glb")
    (tmp_path / "j.gltf").write_text("{not json")
    with pytest.raises(MeshError, match="not a readable glTF"):
        dropsim.load_mesh(tmp_path / "j.gltf")


# ---------------------------------------------------------------------- OpenCV reads the EXRs
def test_opencv_reads_every_exr_dropsim_writes(tmp_path, lit_run):
    cv2 = pytest.importorskip("cv2")
    if "OpenEXR:                     NO" in cv2.getBuildInformation() or \
            "OpenEXR: NO" in " ".join(cv2.getBuildInformation().split()):
        pytest.fail("this OpenCV is built without OpenEXR; dropsim pins opencv<5 for that")
    _, a = baked("bunny", 64)
    meta = export_bake(a, tmp_path, sheet=False, mesh=False)
    exrs = [n for n in meta["files"] if n.endswith(".exr")]
    assert len(exrs) >= 10
    for name in exrs:
        img = cv2.imread(str(tmp_path / name), cv2.IMREAD_UNCHANGED)
        assert img is not None, name
        ch = read_exr(tmp_path / name, flip=False)
        names = meta["files"][name]["channels"]
        want = np.stack([ch[c] for c in names], -1)
        got = img[..., None] if img.ndim == 2 else img
        if len(names) >= 3:                                  # OpenCV gives BGR(A)
            got = got[..., [2, 1, 0, 3][:len(names)]]
        assert got.shape == want.shape, name
        np.testing.assert_array_equal(got, want, err_msg=name)
    # and a run's height maps (channel Y: one float channel, metres)
    h = cv2.imread(str(lit_run / "plate_height.0003.exr"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(h, read_exr(lit_run / "plate_height.0003.exr", flip=False)["Y"])
    assert h.dtype == np.float32 and h.max() > 1e-4


# ---------------------------------------------------------------------- Blender (bpy)
@pytest.mark.skipif(not HAS_BPY, reason="bpy (Blender as a module) is not installed; it is in "
                                        "the test extra for Python 3.11 on x86_64")
def test_meshes_made_by_blender_now_keep_their_uvs(tmp_path):
    subprocess.run([sys.executable, str(DATA / "make_meshes.py"), "--", str(tmp_path)],
                   check=True, capture_output=True, timeout=300)
    for fname in ("sphere.obj", "sphere.glb", "sphere.ply"):
        m, p, uv = loaded_corners(tmp_path / fname)
        fp, fuv = file_corners(tmp_path / fname)
        np.testing.assert_allclose(canon(p, uv), canon(fp, fuv), atol=2e-5)


def _blender(args, timeout=300):
    script = Path(__file__).parent.parent / "examples" / "blender" / "load_run.py"
    return subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
@pytest.mark.skipif(not HAS_BPY, reason="bpy (Blender as a module) is not installed; it is in "
                                        "the test extra for Python 3.11 on x86_64")
def test_blender_renders_the_drops_lit_from_the_lights_side(lit_run, tmp_path):
    from PIL import Image

    S, r = 256, 6                       # image size; pixels from a centre, inside a droplet
    man = json.loads((lit_run / "manifest.json").read_text())
    assert man["meshes"]["plate"] == ["plate.obj", "plate.glb"]
    shots = {}
    for light in ("1,0.6,0", "-1,0.6,0", "0,0.6,-1", "0,0.6,1"):
        out = tmp_path / f"lit{light}.png"
        res = _blender([str(lit_run), "--view", "top", f"--size={S}x{S}", f"--light={light}",
                        "--samples", "8", "--out", str(out), "--frame", "3"])
        assert res.returncode == 0 and out.exists(), res.stdout[-2000:] + res.stderr[-2000:]
        shots[light] = np.asarray(Image.open(out).convert("L"), dtype=float)
    for (x, z) in LIT_XZ:
        u, v = x / 0.1 + 0.5, 0.5 - z / 0.1
        c, j = int(u * S), int((1 - v) * S)                  # top view: u right, v up
        east, west = (shots[k][j, c + r] - shots[k][j, c - r] for k in ("1,0.6,0", "-1,0.6,0"))
        assert east > 40 and west < -40, (x, z, east, west)     # lit on the light's side
        north, south = (shots[k][j - r, c] - shots[k][j + r, c] for k in ("0,0.6,-1",
                                                                          "0,0.6,1"))
        assert north > 40 and south < -40, (x, z, north, south)
    flat = shots["1,0.6,0"][[8, 8, S - 8, S - 8], [8, S - 8, 8, S - 8]]
    assert np.ptp(flat) < 4                                   # the plate away from drops: flat


@pytest.mark.slow
@pytest.mark.skipif(not HAS_BPY, reason="bpy (Blender as a module) is not installed")
def test_blender_material_is_built_as_documented(lit_run, tmp_path):
    blend = tmp_path / "scene.blend"
    res = _blender([str(lit_run), "--size=32x32", "--samples", "1", "--out",
                    str(tmp_path / "x.png"), "--blend", str(blend), "--displace"])
    assert res.returncode == 0, res.stderr[-2000:]
    probe = f"""
import bpy, json, os
bpy.ops.wm.open_mainfile(filepath={str(blend)!r})
m = bpy.data.materials["plate_water"]
n = m.node_tree.nodes
imgs = {{x.image.name: [x.image.source, x.image.colorspace_settings.name,
                       x.image_user.frame_duration] for x in n if x.type == "TEX_IMAGE"}}
d = [x for x in n if x.type == "DISPLACEMENT"][0]
nm = [x for x in n if x.type == "NORMAL_MAP"][0]
print(json.dumps({{"imgs": imgs, "mid": d.inputs["Midlevel"].default_value,
                  "scale": d.inputs["Scale"].default_value, "space": nm.space,
                  "method": m.displacement_method, "fps": bpy.context.scene.render.fps}}))
os._exit(0)
"""
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120)
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info["mid"] == 0.0 and info["scale"] == 1.0 and info["space"] == "TANGENT"
    assert info["method"] == "DISPLACEMENT" and info["fps"] == 30
    for kind in ("normal", "wetness", "height"):
        src, cs, frames = next(v for k, v in info["imgs"].items() if kind in k)
        assert (src, cs, frames) == ("SEQUENCE", "Non-Color", 3), (kind, src, cs, frames)


def test_text_gltf_with_an_external_buffer_keeps_its_uvs(tmp_path):
    gltf, binary = glb_unpack((DATA / "sphere.glb").read_bytes())
    assert all("material" not in p for m in gltf["meshes"] for p in m["primitives"])
    (tmp_path / "sphere.bin").write_bytes(binary)
    gltf["buffers"][0]["uri"] = "sphere.bin"
    (tmp_path / "sphere.gltf").write_text(json.dumps(gltf))
    m, p, uv = loaded_corners(tmp_path / "sphere.gltf")
    fp, fuv = file_corners(DATA / "sphere.glb")
    np.testing.assert_allclose(canon(p, uv), canon(fp, fuv), atol=2e-5)
