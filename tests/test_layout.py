"""The package's layers: imports point down only, no import circles, no use of another module's
private names; every kernel module compiles for CUDA (NVRTC, no GPU needed)."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import dropsim

ROOT = Path(dropsim.__file__).parent

#: layer of each module (by dotted prefix, longest match wins); a module may import only from
#: its own layer or below
LAYERS = {
    "dropsim.version": 0, "dropsim.backend": 0, "dropsim.params": 0, "dropsim.base": 0,
    "dropsim.geometry": 1,
    "dropsim.physics": 2,
    "dropsim.maps": 3,
    "dropsim.scene": 4, "dropsim.world": 4, "dropsim.stages": 4, "dropsim.emitters": 4, "dropsim.baselines": 4,
    "dropsim.wipers": 4, "dropsim.deform": 4,
    "dropsim.io": 5,
    "dropsim.render": 6, "dropsim.viewer": 6, "dropsim.sweep": 6, "dropsim.bench": 6,
    "dropsim.cli": 7, "dropsim.__main__": 7,
    # the WebGPU engine: its device and the grid beside the Warp set-up, each stage's program
    # on the layer of the stage it mirrors
    "dropsim.webgpu": 0, "dropsim.webgpu.engine": 0, "dropsim.webgpu.grid": 0,
    "dropsim.webgpu.bvh": 1,
    "dropsim.webgpu.air": 2, "dropsim.webgpu.surface": 2, "dropsim.webgpu.coalesce": 2,
    "dropsim.webgpu.trails": 2, "dropsim.webgpu.deform": 2,
    "dropsim.webgpu.maps": 3, "dropsim.webgpu.splat": 3, "dropsim.webgpu.stages": 4,
    "dropsim": 8,          # the package's own __init__ (the public namespace) is on top
}


def layer(mod: str) -> int:
    best = max((k for k in LAYERS if mod == k or mod.startswith(k + ".")), key=len)
    return LAYERS[best]


def modules():
    out = {}
    for p in ROOT.rglob("*.py"):
        rel = p.relative_to(ROOT.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def imports_of(name: str, path: Path):
    """(module imported, imported names, line) for every import in a module, resolved."""
    tree = ast.parse(path.read_text())
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("dropsim"):
                    yield a.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("dropsim"):
                continue
            names = [a.name for a in node.names]
            mods = modules()
            if target in mods and not node.module and node.level:
                yield target, names, node.lineno
            # `from . import x` imports the submodule x
            subs = [n for n in names if f"{target}.{n}" in mods]
            for s in subs:
                yield f"{target}.{s}", [], node.lineno
            rest = [n for n in names if n not in subs]
            if rest or not subs:
                yield target, rest, node.lineno


def test_imports_point_down_and_use_no_private_names():
    mods = modules()
    bad = []
    for name, path in mods.items():
        for target, names, line in imports_of(name, path):
            if target == "dropsim" and names == ["__version__"]:
                bad.append(f"{name}:{line} imports the version from the package top; use "
                           "dropsim.version")
            if layer(target) > layer(name):
                bad.append(f"{name}:{line} imports {target} (layer {layer(target)} > "
                           f"{layer(name)})")
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append(f"{name}:{line} imports private {target}.{n}")
    assert not bad, "\n".join(bad)


def test_lower_layers_import_nothing_above_them():
    """geometry, physics and maps import only their own layer, the ones below and the base
    (the file primitives included: they live in dropsim.base)."""
    bad = []
    for name, path in modules().items():
        if not name.startswith(("dropsim.geometry", "dropsim.physics", "dropsim.maps")):
            continue
        for target, _, line in imports_of(name, path):
            if layer(target) > layer(name) or target.startswith(("dropsim.io", "dropsim.scene")):
                bad.append(f"{name}:{line} imports {target}")
    assert not bad, "\n".join(bad)


def test_scene_keeps_no_identity_keyed_cache_and_its_step_is_short():
    """No id() anywhere in the scene, its model, state, control or stages (caches are keyed on
    values and version numbers), and Scene.step reads at a glance (at most 40 lines)."""
    for mod in ("scene", "world", "stages"):
        tree = ast.parse((ROOT / f"{mod}.py").read_text())
        calls = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and isinstance(n.func, ast.Name) and n.func.id == "id"]
        assert not calls, f"dropsim/{mod}.py calls id() on lines {calls}"
    tree = ast.parse((ROOT / "scene.py").read_text())
    scene = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Scene")
    step = next(n for n in scene.body if isinstance(n, ast.FunctionDef) and n.name == "step")
    assert step.end_lineno - step.lineno + 1 <= 40


def test_no_import_circles():
    mods = modules()
    graph = {n: {t for t, _, _ in imports_of(n, p) if t in mods and t != n} for n, p in
             mods.items()}
    # the package __init__ files only re-export; a cycle through one of them is not a real one
    inits = {n for n, p in mods.items() if p.name == "__init__.py"}
    graph = {n: {t for t in ts if t not in inits} for n, ts in graph.items() if n not in inits}
    seen, stack, cycles = set(), [], []

    def visit(n):
        if n in stack:
            cycles.append(stack[stack.index(n):] + [n])
            return
        if n in seen:
            return
        seen.add(n)
        stack.append(n)
        for t in sorted(graph.get(n, ())):
            visit(t)
        stack.pop()

    for n in sorted(graph):
        visit(n)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_no_module_reaches_into_another_objects_private_attributes():
    """``obj._name`` only on self/cls (a class's own state), never on another object (the
    standard library's documented ``os._exit`` aside)."""
    public = {("os", "_exit")}
    bad = []
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__")
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
                    and not (isinstance(node.value, ast.Name)
                             and (node.value.id, node.attr) in public)):
                bad.append(f"{name}:{node.lineno} .{node.attr}")
    assert not bad, "\n".join(bad)


def test_every_module_says_what_it_holds():
    missing = [n for n, p in modules().items()
               if not ast.get_docstring(ast.parse(p.read_text())) and p.stat().st_size > 0]
    assert not missing, missing


def kernel_modules():
    from dropsim.backend import warp

    warp()   # initialise Warp before importing kernel modules
    out = []
    for info in pkgutil.walk_packages(dropsim.__path__, "dropsim."):
        if info.name.startswith(("dropsim.cli", "dropsim.render", "dropsim.__main__")):
            continue
        m = importlib.import_module(info.name)
        if any(type(v).__name__ == "Kernel" and v.module.name == m.__name__
               for v in vars(m).values()):
            out.append(info.name)
    return out


def test_kernel_modules_are_found():
    names = kernel_modules()
    for expected in ("dropsim.physics.surface", "dropsim.physics.air", "dropsim.physics.trails",
                     "dropsim.physics.coalesce", "dropsim.maps.splat", "dropsim.geometry.raster"):
        assert expected in names


@pytest.mark.slow
@pytest.mark.parametrize("name", kernel_modules())
def test_kernel_module_compiles_for_cuda(name):
    """Every kernel of the module, compiled to PTX for sm_90 with NVRTC (catches CUDA-only
    compile errors on a machine without a GPU). Into Warp's kernel cache, keyed by the hash of
    the module's kernels and options: a module compiled before, unchanged, is not compiled
    again (its PTX is there only because that compile succeeded)."""
    from dropsim.backend import warp

    wp = warp()
    m = importlib.import_module(name)
    paths = wp.compile_aot_module(m, arch=90, use_ptx=True)
    assert paths and all(Path(p).stat().st_size > 0 for p in paths)
