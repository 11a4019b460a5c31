"""Every example runs headless for a few steps, so examples cannot rot."""

import importlib.util
from pathlib import Path


from dropsim.base.files import read_png

EXAMPLES = Path(__file__).parent.parent / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bunny_tracks_example(tmp_path):
    mod = _load("bunny_tracks")
    path, crossings = mod.main(["--steps", "600", "--droplets", "30", "--resolution", "256",
                                "--out", str(tmp_path)])
    img, _ = read_png(path, flip=False)
    assert img.shape[0] == 900 and img.shape[2] == 3
    assert img.std() > 10            # not blank
    assert crossings > 0             # droplets crossed UV seams
