"""The renderer: backdrop, bodies with their frame maps, air droplets as instanced spheres.

Two passes, as the paper's section 3.7 describes: the backdrop and the dry bodies are drawn into
a texture first; then the final image is drawn with the water on the bodies looking that texture
up with an offset from the droplet normals (refraction), mixed with a Fresnel reflection of a
sky and a specular highlight; wetness darkens the base colour. Shaders are the files in
``dropsim/render/shaders``. The normal map is applied in the tangent frame the maps were made in
(T = dP/du, B towards dP/dv, N), taken per corner from the atlas.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import numpy as np

from ..io.safety import UserError

__all__ = ["Renderer", "Camera", "RenderError", "orbit_camera", "BodyView"]


class RenderError(UserError, RuntimeError):
    """Rendering is not possible here; the message says what to install."""


def _shader(name: str) -> str:
    return (resources.files("dropsim.render") / "shaders" / name).read_text()


@dataclass
class Camera:
    eye: tuple
    target: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov: float = 35.0
    near: float = 0.01
    far: float = 100.0

    def view(self) -> np.ndarray:
        e, t, u = (np.asarray(x, float) for x in (self.eye, self.target, self.up))
        f = t - e
        f /= np.linalg.norm(f)
        s = np.cross(f, u)
        s /= np.linalg.norm(s)
        uu = np.cross(s, f)
        M = np.eye(4)
        M[0, :3], M[1, :3], M[2, :3] = s, uu, -f
        M[:3, 3] = -M[:3, :3] @ e
        return M

    def projection(self, aspect: float) -> np.ndarray:
        f = 1.0 / np.tan(np.radians(self.fov) / 2)
        n, fa = self.near, self.far
        P = np.zeros((4, 4))
        P[0, 0], P[1, 1] = f / aspect, f
        P[2, 2], P[2, 3] = (fa + n) / (n - fa), 2 * fa * n / (n - fa)
        P[3, 2] = -1.0
        return P

    def view_proj(self, aspect: float) -> np.ndarray:
        return self.projection(aspect) @ self.view()

    def project(self, points, width, height) -> np.ndarray:
        """Pixel coordinates (x right, y down) of world points."""
        p = np.c_[np.atleast_2d(points), np.ones(len(np.atleast_2d(points)))]
        c = p @ self.view_proj(width / height).T
        ndc = c[:, :3] / c[:, 3:4]
        return np.stack([(ndc[:, 0] + 1) / 2 * width, (1 - ndc[:, 1]) / 2 * height], 1)


def orbit_camera(target, distance, azimuth=30.0, elevation=15.0, fov=35.0) -> Camera:
    """Camera on a sphere round ``target``; angles in degrees, azimuth from +z towards +x."""
    a, e = np.radians(azimuth), np.radians(elevation)
    d = np.array([np.sin(a) * np.cos(e), np.sin(e), np.cos(a) * np.cos(e)])
    t = np.asarray(target, float)
    return Camera(eye=tuple(t + distance * d), target=tuple(t), fov=fov,
                  near=distance / 100, far=distance * 100)


def _mat(m):
    return np.ascontiguousarray(np.asarray(m, np.float32).T).tobytes()  # column-major


class BodyView:
    """GPU copies of one body: corner vertices, and the current maps as textures."""

    def __init__(self, ctx, atlas, base_color=(0.82, 0.78, 0.72)):
        self.ctx = ctx
        tri = atlas.vertices[atlas.faces]                         # (F, 3, 3)
        nrm = atlas.corner_normals
        uv = atlas.uvs[atlas.face_uvs]
        T = np.repeat(atlas.frame[:, None, 0], 3, 1)
        B = np.repeat(atlas.frame[:, None, 1], 3, 1)
        sign = np.sign(np.sum(np.cross(nrm, T) * B, -1, keepdims=True))
        sign[sign == 0] = 1
        data = np.concatenate([tri, nrm, T, sign, uv], -1).reshape(-1, 12).astype(np.float32)
        self.vbo = ctx.buffer(data.tobytes())
        self.n = len(data)
        R = atlas.resolution
        self.res = R
        self.base = base_color
        flat = np.zeros((R, R, 3), np.uint8)
        flat[..., :2], flat[..., 2] = 128, 255
        self.t_normal = ctx.texture((R, R), 3, flat.tobytes())
        self.t_cov = ctx.texture((R, R), 1, np.zeros((R, R), np.uint8).tobytes())
        self.t_wet = ctx.texture((R, R), 1, np.zeros((R, R), np.uint8).tobytes())
        for t in (self.t_normal, self.t_cov, self.t_wet):
            t.repeat_x = t.repeat_y = False
        self.vaos = {}

    def vao(self, prog):
        key = id(prog)
        if key not in self.vaos:
            self.vaos[key] = self.ctx.vertex_array(
                prog, [(self.vbo, "3f 3f 4f 2f", "in_pos", "in_normal", "in_tangent",
                        "in_uv")])
        return self.vaos[key]

    def set_maps(self, normal=None, coverage=None, wetness=None):
        """Upload maps: ``normal`` (R, R, 3) unit tangent-space normals or 0..255 RGB,
        ``coverage`` and ``wetness`` (R, R) in [0, 1]; rows run along +v (as the arrays are)."""
        if normal is not None:
            n = np.asarray(normal)
            if n.dtype != np.uint8:
                n = np.clip(np.round((0.5 + 0.5 * n) * 255), 0, 255).astype(np.uint8)
            self.t_normal.write(np.ascontiguousarray(n).tobytes())
        for arr, tex in ((coverage, self.t_cov), (wetness, self.t_wet)):
            if arr is not None:
                a = np.asarray(arr)
                if a.dtype != np.uint8:
                    a = np.clip(np.round(a * 255), 0, 255).astype(np.uint8)
                tex.write(np.ascontiguousarray(a).tobytes())


class Renderer:
    """Off-screen renderer of ``width`` x ``height`` with ``samples``-times MSAA."""

    def __init__(self, width=640, height=480, samples=4):
        try:
            import moderngl
        except ImportError as exc:
            raise RenderError("rendering needs moderngl: pip install moderngl "
                              f"({exc})") from None
        try:
            self.ctx = moderngl.create_standalone_context(backend="egl")
        except Exception as exc:  # no EGL / no GL driver
            raise RenderError("could not create a headless OpenGL context through EGL "
                              f"({exc}); on Debian/Ubuntu: apt-get install libegl1 "
                              "libgl1-mesa-dri") from None
        ctx = self.ctx
        self.size = (int(width), int(height))
        self.samples = int(samples)
        self.p_back = ctx.program(vertex_shader=_shader("backdrop.vert"),
                                  fragment_shader=_shader("backdrop.frag"))
        self.p_body = ctx.program(vertex_shader=_shader("body.vert"),
                                  fragment_shader=_shader("body.frag"))
        self.p_drop = ctx.program(vertex_shader=_shader("drop.vert"),
                                  fragment_shader=_shader("drop.frag"))
        self.vao_back = ctx.vertex_array(self.p_back, [])
        w, h = self.size
        self.t_bg = ctx.texture((w, h), 3)
        self.fbo_bg = ctx.framebuffer([self.t_bg], ctx.depth_renderbuffer((w, h)))
        s = self.samples if self.samples > 1 else 0
        self.fbo_ms = ctx.framebuffer([ctx.renderbuffer((w, h), 3, samples=s)],
                                      ctx.depth_renderbuffer((w, h), samples=s))
        self.fbo_out = ctx.framebuffer([ctx.renderbuffer((w, h), 3)])
        # unit icosphere for air droplets
        import trimesh

        ico = trimesh.creation.icosphere(subdivisions=2)
        v = ico.vertices[ico.faces].reshape(-1, 3).astype(np.float32)
        self.vbo_sphere = ctx.buffer(v.tobytes())
        self.n_sphere = len(v)
        self.vbo_inst = ctx.buffer(reserve=16 * 4)
        self.vao_drop = None
        #: the key light's direction: in camera axes (x right, y up, z towards the viewer)
        #: when ``light_space == "camera"`` (the default: the light moves with the camera,
        #: from above and to the left of it), else in world axes
        self.light = (-0.3, 0.8, 0.55)
        self.light_space = "camera"
        self.refraction = 0.06

    def light_dir(self, camera: Camera) -> tuple:
        """The key light's world direction for ``camera``."""
        L = np.asarray(self.light, float)
        if self.light_space == "camera":
            M = camera.view()[:3, :3]            # rows: right, up, back (towards the eye)
            L = M.T @ L
        return tuple(map(float, L / max(np.linalg.norm(L), 1e-30)))

    def body(self, atlas, base_color=(0.82, 0.78, 0.72)) -> BodyView:
        return BodyView(self.ctx, atlas, base_color)

    def _draw_bodies(self, bodies, camera, wet, mode=0):
        w, h = self.size
        vp = camera.view_proj(w / h)
        p = self.p_body
        p["u_view_proj"].write(_mat(vp))
        p["u_eye"].value = tuple(map(float, camera.eye))
        p["u_light"].value = self.light_dir(camera)
        p["u_size"].value = (float(w), float(h))
        p["u_wet"].value = int(wet)   # 0 dry, 1 with water, 2 wet surface under the water
        p["u_mode"].value = int(mode)
        p["u_refraction"].value = float(self.refraction)
        for name, unit in (("u_normal_map", 0), ("u_coverage", 1), ("u_wetness", 2),
                           ("u_background", 3)):
            p[name].value = unit
        self.t_bg.use(3)
        for view, model in bodies:
            p["u_model"].write(_mat(model))
            p["u_base"].value = tuple(map(float, view.base))
            view.t_normal.use(0)
            view.t_cov.use(1)
            view.t_wet.use(2)
            view.vao(p).render()

    def _draw_backdrop(self):
        self.p_back["u_size"].value = (float(self.size[0]), float(self.size[1]))
        self.vao_back.render(vertices=3)

    def render(self, camera: Camera, bodies, air=None, wet=True, mode=0) -> np.ndarray:
        """(H, W, 3) uint8 image. ``bodies``: [(BodyView, 4x4 model matrix)]; ``air``:
        (positions (n, 3), radii (n,)) in world space. ``mode=1`` draws the water coverage
        mask only (white where the maps hold water)."""
        import moderngl

        ctx = self.ctx
        ctx.enable(moderngl.DEPTH_TEST)
        # pass 1: what is behind the water
        self.fbo_bg.use()
        ctx.clear(0.0, 0.0, 0.0, 1.0)
        self._draw_backdrop()
        self._draw_bodies(bodies, camera, wet=2 if wet else 0)
        # pass 2: the final image
        self.fbo_ms.use()
        ctx.clear(0.0, 0.0, 0.0, 1.0)
        if mode == 0:
            self._draw_backdrop()
        self._draw_bodies(bodies, camera, wet=wet, mode=mode)
        if air is not None and len(air[0]) and mode == 0:
            inst = np.c_[np.asarray(air[0], np.float32), np.asarray(air[1], np.float32)]
            inst = inst.astype(np.float32)
            if self.vbo_inst.size < inst.nbytes:
                self.vbo_inst = ctx.buffer(reserve=inst.nbytes * 2)
                self.vao_drop = None
            self.vbo_inst.write(inst.tobytes())
            if self.vao_drop is None:
                self.vao_drop = ctx.vertex_array(self.p_drop, [
                    (self.vbo_sphere, "3f", "in_pos"), (self.vbo_inst, "4f/i", "in_inst")])
            w, h = self.size
            pd = self.p_drop
            pd["u_view_proj"].write(_mat(camera.view_proj(w / h)))
            pd["u_eye"].value = tuple(map(float, camera.eye))
            pd["u_light"].value = self.light_dir(camera)
            pd["u_size"].value = (float(w), float(h))
            pd["u_refraction"].value = float(self.refraction)
            pd["u_background"].value = 3
            self.t_bg.use(3)
            self.vao_drop.render(instances=len(inst), vertices=self.n_sphere)
        ctx.copy_framebuffer(self.fbo_out, self.fbo_ms)
        w, h = self.size
        img = np.frombuffer(self.fbo_out.read(components=3), np.uint8).reshape(h, w, 3)
        return img[::-1].copy()    # GL's first row is the bottom
