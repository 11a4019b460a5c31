"""dropsim: water droplets on arbitrary 3D meshes, simulated in texture space.

The flat public namespace: ``load_mesh``, ``shapes``, ``bake``, ``Atlas``.
"""

__version__ = "0.1.0"

from .mesh import Mesh, MeshError, MeshWarning, load_mesh, from_arrays  # noqa: E402
from . import shapes  # noqa: E402


def __getattr__(name):
    # the atlas pulls in Warp; import it on first use so `import dropsim` stays light
    if name in ("Atlas", "bake", "bake_cached", "AtlasError"):
        from . import atlas

        return getattr(atlas, name)
    raise AttributeError(f"module 'dropsim' has no attribute {name!r}")


__all__ = ["Mesh", "MeshError", "MeshWarning", "load_mesh", "from_arrays", "shapes", "Atlas",
           "bake", "bake_cached", "AtlasError", "__version__"]
