"""The renderer: a stage (sky and a floor in perspective, or a wall), bodies with their frame
maps, air droplets as instanced, motion-blurred spheres.

Two passes, as the paper's section 3.7 describes: the stage and the bodies without their water
(glass bodies left out) are drawn into a texture first, with the world position of every pixel;
then the final image is drawn with the water as a lens: the view ray refracts into each drop's
surface (normal and height maps, index of refraction 1.33) and is followed to what is under
it (an opaque body) or, through a glass body, out of the back face to what is behind, looked
up in the first pass where it lands, so a thick drop on a pane shows the scene behind it
inverted. Fresnel reflection of a procedural sky whose sun is the key light (it moves with the
camera), a sharp highlight, a dark rim where light cannot leave; wetness is a darker, glossier
film; a gentle filmic tone curve. Shaders are the files in ``dropsim/render/shaders``
(``common.glsl`` is prepended to each fragment shader). The normal map is applied in the
tangent frame the maps were made in (T = dP/du, B towards dP/dv, N), per corner from the atlas.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import numpy as np

from ..base.safety import UserError

__all__ = ["Renderer", "Camera", "RenderError", "orbit_camera", "BodyView", "Stage"]


class RenderError(UserError, RuntimeError):
    """Rendering is not possible here; the message says what to install."""


def _shader(name: str) -> str:
    text = (resources.files("dropsim.render") / "shaders" / name).read_text()
    if name.endswith(".frag"):
        common = (resources.files("dropsim.render") / "shaders" / "common.glsl").read_text()
        body = "\n".join(ln for ln in text.splitlines() if not ln.startswith("#version"))
        text = "#version 330\n" + common + "\n" + body
    return text


@dataclass
class Stage:
    """What is behind the bodies. ``kind``: "ground" (a checker floor at ``floor_y`` in
    perspective under the sky, with soft contact ``shadows`` (x, z, radius, strength) under the
    bodies), "wall" (a vertical wall through ``wall_point`` facing ``wall_normal``, with a
    ``pattern``: "checker" or "split", black where its x < 0 and white elsewhere), "road" (a
    wet two-lane road along z at ``floor_y``, its centre line at x = ``period``, moved by
    ``scroll`` m towards +z: under a car driving towards -z) or "screen" (the old flat checker).
    ``period``: checker squares in metres. ``overcast``: 0 a clear sky with the sun, 1 grey
    rain clouds (the sky the water reflects too)."""

    kind: str = "ground"
    floor_y: float = 0.0
    period: float = 0.05
    shadows: tuple = ()
    wall_point: tuple = (0.0, 0.0, -1.0)
    wall_normal: tuple = (0.0, 0.0, 1.0)
    pattern: str = "checker"
    scroll: float = 0.0
    overcast: float = 0.0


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


def _set(prog, name, value):
    """Set a uniform the program uses (the GLSL compiler drops unused ones)."""
    if name in prog:
        prog[name].value = value


def _mat(m):
    return np.ascontiguousarray(np.asarray(m, np.float32).T).tobytes()  # column-major


class BodyView:
    """GPU copies of one body: corner vertices, and the current maps as textures."""

    def __init__(self, ctx, atlas, base_color=(0.82, 0.78, 0.72)):
        self.ctx = ctx
        self.atlas = atlas
        data = self._vertices(atlas.vertices[atlas.faces], atlas.corner_normals,
                              atlas.frame[:, 0], atlas.frame[:, 1])
        self.vbo = ctx.buffer(data.tobytes())
        self.n = len(data)
        R = atlas.resolution
        self.res = R
        self.base = base_color
        self.glass = False          # a transparent pane: the scene behind shows through
        self.t_height = ctx.texture((R, R), 1, np.zeros((R, R), np.float32).tobytes(),
                                    dtype="f4")
        flat = np.zeros((R, R, 3), np.uint8)
        flat[..., :2], flat[..., 2] = 128, 255
        self.t_normal = ctx.texture((R, R), 3, flat.tobytes())
        self.t_cov = ctx.texture((R, R), 1, np.zeros((R, R), np.uint8).tobytes())
        self.t_wet = ctx.texture((R, R), 1, np.zeros((R, R), np.uint8).tobytes())
        for t in (self.t_normal, self.t_cov, self.t_wet, self.t_height):
            t.repeat_x = t.repeat_y = False
        self.vaos = {}

    def _vertices(self, tri, nrm, T, B):
        uv = self.atlas.uvs[self.atlas.face_uvs]
        T = np.repeat(T[:, None], 3, 1)
        B = np.repeat(B[:, None], 3, 1)
        sign = np.sign(np.sum(np.cross(nrm, T) * B, -1, keepdims=True))
        sign[sign == 0] = 1
        return np.concatenate([tri, nrm, T, sign, uv], -1).reshape(-1, 12).astype(np.float32)

    def set_points(self, X):
        """Move the body's vertices to X ((V, 3), object space: a deforming body's shape at
        a frame); normals and tangents follow."""
        from ..geometry.atlas import face_jacobians, tangent_frames
        from ..geometry.mesh import Mesh

        a = self.atlas
        m = Mesh(vertices=np.asarray(X, np.float64), faces=a.faces, uvs=a.uvs,
                 face_uvs=a.face_uvs, uv_source=np.zeros(len(a.uvs), np.int64), name=a.name,
                 crease_angle=float(a.settings.get("crease_angle", 60.0)))
        fr = tangent_frames(face_jacobians(m), m.face_normals)
        self.vbo.write(self._vertices(m.triangles, m.corner_normals, fr[:, 0],
                                      fr[:, 1]).tobytes())

    def vao(self, prog):
        key = id(prog)
        if key not in self.vaos:
            self.vaos[key] = self.ctx.vertex_array(
                prog, [(self.vbo, "3f 3f 4f 2f", "in_pos", "in_normal", "in_tangent",
                        "in_uv")])
        return self.vaos[key]

    def set_maps(self, normal=None, coverage=None, wetness=None, height=None):
        """Upload maps: ``normal`` (R, R, 3) unit tangent-space normals or 0..255 RGB,
        ``coverage`` and ``wetness`` (R, R) in [0, 1], ``height`` (R, R) metres; rows run
        along +v (as the arrays are)."""
        current(self.ctx)
        if height is not None:
            self.t_height.write(np.ascontiguousarray(height, dtype=np.float32).tobytes())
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


def current(ctx):
    """``ctx`` made the current GL context (and returned). Every entry point that touches GL
    calls it first: another renderer made in this process, or one garbage-collected since
    (its context released while current), would otherwise get this one's calls."""
    ctx.__enter__()
    return ctx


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
        self.t_pos = ctx.texture((w, h), 4, dtype="f4")
        self.t_pos.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.fbo_bg = ctx.framebuffer([self.t_bg, self.t_pos], ctx.depth_renderbuffer((w, h)))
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
        self.vbo_inst = ctx.buffer(reserve=28 * 4)
        self.vao_drop = None
        self.stage = Stage()
        self.ior = 1.33
        self.shutter = 1.0 / 60.0       # s: the streak a falling drop leaves in one image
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
        return BodyView(current(self.ctx), atlas, base_color)

    def _draw_bodies(self, bodies, camera, wet, mode=0, scale=1.0):
        w, h = self.size
        vp = camera.view_proj(w / h)
        p = self.p_body
        p["u_view_proj"].write(_mat(vp))
        _set(p, "u_eye", tuple(map(float, camera.eye)))
        _set(p, "u_light", self.light_dir(camera))
        _set(p, "u_overcast", float(self.stage.overcast))
        _set(p, "u_size", (float(w), float(h)))
        _set(p, "u_wet", int(wet))   # 0 dry, 1 with water, 2 wet surface under the water
        _set(p, "u_mode", int(mode))
        _set(p, "u_ior", float(self.ior))
        _set(p, "u_scene_scale", float(scale))
        for name, unit in (("u_normal_map", 0), ("u_coverage", 1), ("u_wetness", 2),
                           ("u_background", 3), ("u_height", 4), ("u_bgpos", 5)):
            _set(p, name, unit)
        self.t_bg.use(3)
        self.t_pos.use(5)
        for view, model in bodies:
            p["u_model"].write(_mat(model))
            _set(p, "u_base", tuple(map(float, view.base)))
            _set(p, "u_glass", int(view.glass))
            view.t_normal.use(0)
            view.t_cov.use(1)
            view.t_wet.use(2)
            view.t_height.use(4)
            view.vao(p).render()

    def _draw_backdrop(self, camera):
        w, h = self.size
        p, st = self.p_back, self.stage
        kind = {"ground": 0, "wall": 1, "screen": 2, "road": 3}[st.kind]
        _set(p, "u_size", (float(w), float(h)))
        _set(p, "u_kind", kind)
        _set(p, "u_light", self.light_dir(camera))
        _set(p, "u_overcast", float(self.stage.overcast))
        if kind != 2:
            p["u_inv_view_proj"].write(_mat(np.linalg.inv(camera.view_proj(w / h))))
            _set(p, "u_eye", tuple(map(float, camera.eye)))
            _set(p, "u_floor_y", float(st.floor_y))
            _set(p, "u_period", float(st.period))
            _set(p, "u_scroll", float(st.scroll))
            n = np.asarray(st.wall_normal, float)
            n = n / max(np.linalg.norm(n), 1e-30)
            _set(p, "u_wall", (*map(float, n), float(n @ np.asarray(st.wall_point, float))))
            x = np.cross((0.0, 1.0, 0.0), n)
            x = x / max(np.linalg.norm(x), 1e-30)
            _set(p, "u_wall_x", tuple(map(float, x)))
            _set(p, "u_pattern", 1 if st.pattern == "split" else 0)
            sh = list(st.shadows)[:8]
            _set(p, "u_n_shadows", len(sh))
            if sh:
                arr = np.zeros((8, 4), np.float32)
                arr[:len(sh)] = np.asarray(sh, np.float32)
                p["u_shadows"].write(arr.tobytes())
        self.vao_back.render(vertices=3)

    def render_drops(self, camera: Camera, bodies) -> np.ndarray:
        """(H, W, 4) uint8: the surface water alone, for compositing over a render of one's
        own: its colour (refraction of what is behind it, reflection of the sky, highlight,
        rim) as :meth:`render` draws it, straight (not premultiplied) alpha from the maps'
        coverage, 0 where there is no water (the dry bodies and the stage are transparent;
        what the drops refract is this renderer's stage and bodies)."""
        rgb = self.render(camera, bodies)
        mask = self.render(camera, bodies, mode=1)[:, :, 0]
        return np.dstack([rgb, mask])

    def render(self, camera: Camera, bodies, air=None, wet=True, mode=0) -> np.ndarray:
        """(H, W, 3) uint8 image. ``bodies``: [(BodyView, 4x4 model matrix)]; ``air``:
        (positions (n, 3), radii (n,)) in world space. ``mode=1`` draws the water coverage
        mask only (white where the maps hold water)."""
        import moderngl

        ctx = current(self.ctx)
        ctx.enable(moderngl.DEPTH_TEST)
        scale = float(camera.far) / 100.0
        # pass 1: what is behind the water (glass bodies are see-through: left out)
        self.fbo_bg.use()
        ctx.clear(0.0, 0.0, 0.0, 1.0)
        self._draw_backdrop(camera)
        self._draw_bodies([b for b in bodies if not b[0].glass], camera, wet=2 if wet else 0,
                          scale=scale)
        # pass 2: the final image
        self.fbo_ms.use()
        ctx.clear(0.0, 0.0, 0.0, 1.0)
        if mode == 0:
            self._draw_backdrop(camera)
        self._draw_bodies(bodies, camera, wet=wet, mode=mode, scale=scale)
        if air is not None and len(air[0]) and mode == 0:
            vel = np.asarray(air[2], np.float32) if len(air) > 2 and air[2] is not None else \
                np.zeros((len(air[0]), 3), np.float32)
            inst = np.c_[np.asarray(air[0], np.float32), np.asarray(air[1], np.float32), vel]
            inst = inst.astype(np.float32)
            if self.vbo_inst.size < inst.nbytes:
                self.vbo_inst = ctx.buffer(reserve=inst.nbytes * 2)
                self.vao_drop = None
            self.vbo_inst.write(inst.tobytes())
            if self.vao_drop is None:
                self.vao_drop = ctx.vertex_array(self.p_drop, [
                    (self.vbo_sphere, "3f", "in_pos"),
                    (self.vbo_inst, "4f 3f/i", "in_inst", "in_vel")])
            w, h = self.size
            pd = self.p_drop
            pd["u_view_proj"].write(_mat(camera.view_proj(w / h)))
            _set(pd, "u_eye", tuple(map(float, camera.eye)))
            _set(pd, "u_light", self.light_dir(camera))
            _set(pd, "u_overcast", float(self.stage.overcast))
            _set(pd, "u_size", (float(w), float(h)))
            _set(pd, "u_refraction", float(self.refraction))
            _set(pd, "u_shutter", float(self.shutter))
            _set(pd, "u_background", 3)
            self.t_bg.use(3)
            ctx.enable(moderngl.BLEND)
            ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
            self.vao_drop.render(instances=len(inst), vertices=self.n_sphere)
            ctx.disable(moderngl.BLEND)
        ctx.copy_framebuffer(self.fbo_out, self.fbo_ms)
        w, h = self.size
        img = np.frombuffer(self.fbo_out.read(components=3), np.uint8).reshape(h, w, 3)
        return img[::-1].copy()    # GL's first row is the bottom
