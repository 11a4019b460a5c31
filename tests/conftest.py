import functools
import warnings

import numpy as np
import pytest

from dropsim import shapes
from dropsim.geometry.atlas import bake
from dropsim.backend import cuda_available

DEVICES = ["cpu"] + (["cuda:0"] if cuda_available() else [])


@functools.lru_cache(maxsize=None)
def baked(name: str, resolution: int = 256, **kw):
    """Bake a built-in mesh once per test session (atlases are read-only in the tests)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = shapes.builtin(name) if not kw else getattr(shapes, name.replace("-", "_"))(**kw)
    return mesh, bake(mesh, resolution)


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
