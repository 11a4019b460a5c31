"""dropsim: water droplets on arbitrary 3D meshes, simulated in texture space.

The flat public namespace: ``load_mesh``, ``shapes``, ``bake``, ``Atlas``, ``Scene``. The
layers, bottom to top: ``backend``, ``params``, ``base`` (file primitives); ``geometry``;
``physics``; ``maps``; ``world``, ``stages``, ``scene``, ``emitters``; ``io`` (exports, scene
files, run layout, writers, records, info); ``render``, ``viewer``, ``sweep``; ``cli``. A module imports only from its own layer or below.
"""

from .version import __version__  # noqa: F401
from .geometry.mesh import Mesh, MeshError, MeshWarning, from_arrays  # noqa: E402
from .geometry.load import load_mesh  # noqa: E402
from .geometry import shapes  # noqa: E402

_LAZY = {"Atlas": "geometry.atlas", "bake": "geometry.atlas", "bake_cached": "geometry.atlas",
         "AtlasError": "geometry.atlas", "Scene": "scene"}


def __getattr__(name):
    # the atlas and the scene pull in Warp; import them on first use so `import dropsim` stays
    # light
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'dropsim' has no attribute {name!r}")


__all__ = ["Mesh", "MeshError", "MeshWarning", "load_mesh", "from_arrays", "shapes", "Atlas",
           "bake", "bake_cached", "AtlasError", "Scene", "__version__"]
