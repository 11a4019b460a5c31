"""dropsim's WebGPU engine: the method's stages as WGSL compute shaders (``wgsl/``, loaded
unchanged by the browser package), run from Python through ``wgpu`` on any adapter it offers
(a discrete GPU first, then an integrated or virtual one, then a CPU one such as Mesa's
lavapipe). :func:`engine` gives the process's engine. The programs: the maps (:mod:`.maps`,
:mod:`.splat`), the neighbour grid (:mod:`.grid`), the air step (:mod:`.air` with
:mod:`.bvh`), the surface step (:mod:`.surface`) and coalescence (:mod:`.coalesce`);
:mod:`.stages` runs a scene's step with them (``Scene(device="wgpu")``)."""

from .engine import WGSL_DIR, Engine, EngineError, engine

__all__ = ["Engine", "EngineError", "engine", "WGSL_DIR"]
