"""A run as a USD stage (``air.usdc``): the air droplets as a point cache and, when the run
wrote maps, each body as a mesh with its normal, wetness and height sequences bound in a
UsdPreviewSurface material, so the file opens as a scene in usdview, Omniverse, Houdini or
Blender.

Layout (``/World`` is the default prim; metres, y up, frames 1..N at the run's fps)::

    /World                      Xform
    /World/air_droplets         Points: points, widths (diameters), ids, extent per frame
    /World/BODY                 Mesh: the mesh with the maps' UVs (primvars:st), normals; its
                                transform per frame
    /World/Looks/BODY_water     Material: UsdPreviewSurface; normalMap <- BODY_normal.####.png
                                (raw, scale 2, bias -1), roughness <- wetness (wet is glossy),
                                displacement <- BODY_height.####.exr (metres)

Texture paths are relative (``./BODY_normal.0001.png``) and time-sampled, one per frame.
``validate(path)`` runs every registered ``UsdValidation`` validator and returns its errors.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..base.files import set_default_mode
from ..base.safety import writable_target
from . import layout

__all__ = ["write_usd", "validate", "UsdMissing"]


class UsdMissing(ValueError):
    """USD output was asked for and usd-core is not installed."""


def _pxr():
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt
    except ImportError as exc:
        raise UsdMissing("USD output needs usd-core: pip install 'dropsim[usd]' "
                         f"({exc})") from None
    return Gf, Sdf, Usd, UsdGeom, UsdShade, Vt


def _extent(p, r):
    if len(p) == 0:
        return np.zeros((2, 3), np.float32)
    p = np.asarray(p, np.float32)
    r = np.asarray(r, np.float32)[:, None]
    return np.stack([(p - r).min(0), (p + r).max(0)]).astype(np.float32)


def _mesh(stage, path, atlas, matrices, frames, points=None):
    """A UsdGeom.Mesh of the atlas's triangles with st (face-varying, v up) and normals;
    ``points``: a deforming body's vertices at each frame ([(V, 3)]), time-sampled with their
    normals and extent."""
    Gf, Sdf, _, UsdGeom, _, Vt = _pxr()

    mesh = UsdGeom.Mesh.Define(stage, Sdf.Path(path))
    V = np.asarray(atlas.vertices, np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(V))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(atlas.faces), 3,
                                                                  np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
        np.asarray(atlas.faces, np.int32).reshape(-1)))
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([V.min(0), V.max(0)])))
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(
        np.asarray(atlas.corner_normals, np.float32).reshape(-1, 3)))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.faceVarying)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                 UsdGeom.Tokens.faceVarying)
    st.Set(Vt.Vec2fArray.FromNumpy(np.asarray(atlas.uvs, np.float32)[
        np.asarray(atlas.face_uvs).reshape(-1)]))
    if points is not None:
        from ..geometry.mesh import corner_normals

        cn = mesh.GetNormalsAttr()
        ext = mesh.GetExtentAttr()
        for f, P in zip(frames, points):
            P = np.asarray(P, np.float64)
            tri = P[atlas.faces]
            fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
            crease = float(atlas.settings.get("crease_angle", 60.0))
            N = corner_normals(atlas.faces, tri, fn, crease)
            P32 = P.astype(np.float32)
            mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(P32), f)
            cn.Set(Vt.Vec3fArray.FromNumpy(np.asarray(N, np.float32).reshape(-1, 3)), f)
            ext.Set(Vt.Vec3fArray.FromNumpy(np.stack([P32.min(0), P32.max(0)])), f)
    op = mesh.AddTransformOp()
    mats = [np.asarray(m, float) for m in matrices]
    if all(np.array_equal(mats[0], m) for m in mats):
        op.Set(Gf.Matrix4d(mats[0].T.tolist()))            # USD: row vectors
    else:
        for f, m in zip(frames, mats):
            op.Set(Gf.Matrix4d(m.T.tolist()), f)
    return mesh


def _texture(stage, path, st_out, files, frames, fallback, raw_scale=None, raw_bias=None,
             color_space="raw"):
    Gf, Sdf, _, _, UsdShade, _ = _pxr()

    tex = UsdShade.Shader.Define(stage, Sdf.Path(path))
    tex.CreateIdAttr("UsdUVTexture")
    fa = tex.CreateInput("file", Sdf.ValueTypeNames.Asset)
    for f, name in zip(frames, files):
        fa.Set(Sdf.AssetPath(f"./{name}"), f)
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st_out)
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(color_space)
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*fallback))
    if raw_scale is not None:
        tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*raw_scale))
        tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*raw_bias))
    return tex


def _material(stage, root, name, frames):
    """UsdPreviewSurface reading the body's map sequences."""
    _, Sdf, _, _, UsdShade, _ = _pxr()

    mpath = f"{root}/Looks/{name}_water"
    mat = UsdShade.Material.Define(stage, Sdf.Path(mpath))
    surf = UsdShade.Shader.Define(stage, Sdf.Path(f"{mpath}/surface"))
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set((0.55, 0.55, 0.55))
    surf.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    surf.CreateInput("ior", Sdf.ValueTypeNames.Float).Set(1.33)
    reader = UsdShade.Shader.Define(stage, Sdf.Path(f"{mpath}/st"))
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    st_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    normal = _texture(stage, f"{mpath}/normal", st_out,
                      [layout.map_file(name, "normal", f) for f in frames], frames,
                      (0.5, 0.5, 1.0, 1.0), (2.0, 2.0, 2.0, 1.0), (-1.0, -1.0, -1.0, 0.0))
    surf.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
        normal.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    # wet is glossy: roughness 0.6 dry, 0.1 fully wet
    wet = _texture(stage, f"{mpath}/wetness", st_out,
                   [layout.map_file(name, "wetness", f) for f in frames], frames,
                   (0.0, 0.0, 0.0, 1.0), (-0.5, -0.5, -0.5, 1.0), (0.6, 0.6, 0.6, 0.0))
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).ConnectToSource(
        wet.CreateOutput("r", Sdf.ValueTypeNames.Float))
    height = _texture(stage, f"{mpath}/height", st_out,
                      [layout.map_file(name, "height", f) for f in frames], frames,
                      (0.0, 0.0, 0.0, 1.0))
    surf.CreateInput("displacement", Sdf.ValueTypeNames.Float).ConnectToSource(
        height.CreateOutput("r", Sdf.ValueTypeNames.Float))
    out = surf.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    mat.CreateSurfaceOutput().ConnectToSource(out)
    mat.CreateDisplacementOutput().ConnectToSource(
        surf.CreateOutput("displacement", Sdf.ValueTypeNames.Token))
    return mat


def write_usd(path, air_frames, fps: float, bodies=(), frame_dt: float | None = None):
    """Write the run's stage to ``path`` (atomically).

    ``air_frames``: [(points, radii, ids)] per frame, frame 1 first. ``bodies``: [(name,
    atlas, transform(t) -> 4x4[, points(t) -> (V, 3) of a deforming body or None])] to add as meshes with their map sequences (files named as
    ``dropsim simulate`` writes them, beside the stage); ``frame_dt`` the seconds per frame.
    """
    Gf, Sdf, Usd, UsdGeom, UsdShade, Vt = _pxr()
    path = writable_target(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")  # USD needs the suffix
    n = max(len(air_frames), 1)
    frames = list(range(1, n + 1))
    try:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetStartTimeCode(1)
        stage.SetEndTimeCode(n)
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
        root = UsdGeom.Xform.Define(stage, Sdf.Path("/World"))
        stage.SetDefaultPrim(root.GetPrim())
        Usd.ModelAPI(root.GetPrim()).SetKind("assembly")
        pts = UsdGeom.Points.Define(stage, Sdf.Path("/World/air_droplets"))
        for k, (p, r, i) in enumerate(air_frames, start=1):
            p = np.asarray(p, np.float32).reshape(-1, 3)
            r = np.asarray(r, np.float32).reshape(-1)
            pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), k)
            pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(2 * r), k)
            pts.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(np.asarray(i, np.int64)), k)
            pts.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(_extent(p, r)), k)
        for body in bodies:
            name, atlas, transform = body[:3]
            points = body[3] if len(body) > 3 else None
            mats = [transform(f * (frame_dt or 0.0)) for f in frames]
            mesh = _mesh(stage, f"/World/{name}", atlas, mats, frames, None if points is None
                         else [points(f * (frame_dt or 0.0)) for f in frames])
            mat = _material(stage, "/World", name, frames)
            UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
        stage.GetRootLayer().Save()
        del stage
        set_default_mode(tmp)
        os.replace(tmp, writable_target(path))
    finally:
        tmp.unlink(missing_ok=True)
    return path


def validate(path) -> list[str]:
    """Errors of every registered UsdValidation validator on the stage at ``path``."""
    _pxr()
    from pxr import Usd, UsdValidation

    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    stage = Usd.Stage.Open(str(path))
    return [f"{e.GetName()}: {e.GetMessage()}" for e in ctx.Validate(stage)
            if e.GetType() == UsdValidation.ValidationErrorType.Error]
