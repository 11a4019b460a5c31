"""Headless preview renderer (moderngl through EGL: Mesa llvmpipe on a CPU machine, the GPU
driver where there is one). Importing dropsim never needs it; using it says what to install."""

from .gl import Camera, RenderError, Renderer, orbit_camera

__all__ = ["Renderer", "Camera", "RenderError", "orbit_camera"]
