"""Property-based fuzzing (Hypothesis) of scene files and meshes through the command line.

For every generated scene file (``dropsim simulate``) and mesh file (``dropsim bake``) the
command must either run cleanly or stop with one ``error:`` line and exit code 2: never a
traceback, never an internal error, never a file written outside the run folder, never a
change to a file that was there before.

Scene files are made from the valid schema (every table and key dropsim reads, small values
that run in a fraction of a second) and then attacked: values swapped for hostile ones (NaN,
infinities, huge or negative numbers, wrong types, path-traversal strings, deep nesting), keys
dropped or misspelt, the text cut or corrupted. Meshes are OBJ text with random, degenerate,
out-of-range, NaN and huge vertices, faces and UVs, or binary junk as STL/PLY/GLB.

``DROPSIM_FUZZ_EXAMPLES`` sets the number of examples per property (default 120; the same
examples every run unless ``DROPSIM_FUZZ_RANDOM`` is set); the outcome
counts are printed (``pytest -s``) for the record.
"""

from __future__ import annotations

import collections
import json
import math
import os
import tempfile
from pathlib import Path
from unittest import mock

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from dropsim.cli.main import app

N = int(os.environ.get("DROPSIM_FUZZ_EXAMPLES", "120"))
FUZZ = settings(max_examples=N, deadline=None, database=None,
                derandomize="DROPSIM_FUZZ_RANDOM" not in os.environ,
                suppress_health_check=list(HealthCheck))
OUTCOMES: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
#: keep the fuzzer's runs small: scenes that need more are refused up front
ENV = {"DROPSIM_MEMORY_LIMIT": str(256 << 20)}


# ---------------------------------------------------------------------- TOML
def _key(k) -> str:
    return json.dumps(str(k))


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(doc: dict) -> str:
    return "".join(f"{_key(k)} = {toml_value(v)}\n" for k, v in doc.items())


# ---------------------------------------------------------------------- strategies
HOSTILE_TEXT = ["../x", "../../../../etc/passwd", "/etc/passwd", "a/b", "..", ".", "", " ",
                "C:\\x", "~", "builtin:nope", "builtin:plane", "nul\x00", "é", "x" * 300,
                "rain", "disc", "paper"]
scalars = st.one_of(
    st.integers(-3, 3), st.integers(-(10 ** 20), 10 ** 20), st.booleans(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1e30, 1e30, 5e-324, 0.5, 1e-3]),
    st.sampled_from(HOSTILE_TEXT), st.text(max_size=12))
hostile = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["a", "type", "name", "x"]),
                                                 inner, max_size=3)), max_leaves=8)


def vec(n, lo, hi):
    return st.lists(st.floats(lo, hi), min_size=n, max_size=n)


@st.composite
def valid_scene(draw):
    body = {"name": draw(st.sampled_from(["plate", "b1", "sphere"])),
            "mesh": draw(st.sampled_from(["builtin:plane", "builtin:cube", "builtin:sphere"])),
            "scale": draw(st.floats(0.05, 0.5)), "resolution": draw(st.sampled_from([8, 16, 32])),
            "rotate": draw(vec(3, -90, 90)), "translate": draw(vec(3, -0.1, 0.1)),
            "material": {"pinning": draw(st.floats(0, 2)), "mu_kinetic": draw(st.floats(0, 1)),
                         "contact_angle": draw(st.floats(20, 160))}}
    if draw(st.booleans()):
        body["keyframes"] = [{"time": 0.0, "rotate": [0, 0, 0]},
                             {"time": draw(st.floats(0.01, 1)), "rotate": draw(vec(3, -90, 90))}]
    emitters = draw(st.lists(st.sampled_from([
        {"type": "condensation", "body": body["name"], "count": 30},
        {"type": "drops", "positions": [[0.0, 0.3, 0.0], [0.02, 0.25, 0.0]], "mass": 1e-5},
        {"type": "rain", "intensity": 50.0, "height": 0.3, "size": [0.2, 0.2]},
        {"type": "source", "body": body["name"], "uv": [0.5, 0.5], "mass_rate": 1e-4,
         "droplet_mass": 1e-5}]), min_size=1, max_size=3))
    return {
        "name": draw(st.sampled_from(["fuzz", "scene-1", "a.b"])),
        "simulation": {"dt": draw(st.sampled_from([1e-3, 2e-3, 5e-4])),
                       "substeps": draw(st.integers(1, 6)), "frames": 2, "seed": draw(
                           st.integers(0, 2 ** 63)), "capacity": draw(st.integers(50, 3000)),
                       "surface": {"trail_subdivision": draw(st.integers(0, 2)),
                                   "coalescence": draw(st.booleans())}},
        "environment": {"gravity": draw(vec(3, -20, 20)), "wind": draw(vec(3, -10, 10)),
                        "kill_plane": -1.0},
        "water": {"density": draw(st.floats(500, 2000)), "air_density": draw(st.floats(0.01, 2))},
        "bodies": [body], "emitters": emitters,
        "maps": {"bridge": draw(st.booleans()), "normal_convention": draw(
            st.sampled_from(["opengl", "directx", "paper"]))},
        "outputs": {"ply": draw(st.booleans())},
    }


def _paths(doc, prefix=()):
    """Every (path, value) of a nested document (dict keys and list indices)."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield prefix + (k,), v
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield prefix + (i,), v
            yield from _paths(v, prefix + (i,))


def _set(doc, path, value):
    for k in path[:-1]:
        doc = doc[k]
    if value is _DROP:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


_DROP = object()


@st.composite
def attacked_scene(draw):
    """(label, TOML text): a valid scene with some of its values, keys or text attacked."""
    doc = draw(valid_scene())
    n = draw(st.integers(0, 4))
    for _ in range(n):
        paths = [p for p, _ in _paths(doc)]
        path = draw(st.sampled_from(paths))
        how = draw(st.sampled_from(["value", "value", "value", "drop", "misspell"]))
        try:
            if how == "value":
                _set(doc, path, draw(hostile))
            elif how == "drop":
                _set(doc, path, _DROP)
            elif isinstance(path[-1], str):
                parent = doc
                for k in path[:-1]:
                    parent = parent[k]
                parent[path[-1] + draw(st.sampled_from(["s", "_", "x"]))] = parent.pop(path[-1])
        except (KeyError, IndexError, TypeError):
            pass
    text = toml_text(doc)
    cut = draw(st.sampled_from(["none"] * 6 + ["truncate", "garbage", "nest"]))
    if cut == "truncate":
        text = text[:draw(st.integers(0, len(text)))]
    elif cut == "garbage":
        k = draw(st.integers(0, len(text)))
        text = text[:k] + draw(st.text(max_size=8)) + text[k:]
    elif cut == "nest":
        depth = draw(st.integers(50, 3000))
        text += '"description" = ' + "[" * depth + "]" * depth + "\n"
    return f"{n} attacks, {cut}", text


# ---------------------------------------------------------------------- the property
def _tree(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.stat().st_mtime_ns
            for p in root.rglob("*") if p.is_file()}


def _check(args, root: Path, allowed: list[Path], kind: str, label: str):
    before = _tree(root)
    r = CliRunner().invoke(app, [str(a) for a in args], env=ENV)
    out = r.output
    assert "Traceback" not in out, out
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise AssertionError(f"{type(r.exception).__name__}: {r.exception}\n{out}")
    assert r.exit_code in (0, 2), out
    if r.exit_code == 2:
        errors = [ln for ln in out.splitlines() if ln.startswith("error:")]
        usage = "Usage:" in out
        assert len(errors) == 1 or usage, out
        assert "internal error" not in out, out
        OUTCOMES[kind]["named error" if errors else "usage error"] += 1
    else:
        OUTCOMES[kind]["clean run"] += 1
    after = _tree(root)
    for name, mtime in before.items():
        assert after.get(name) == mtime, f"{name} was changed or removed ({label})"
    for name in set(after) - set(before):
        full = (root / name).resolve()
        assert any(full.is_relative_to(a.resolve()) for a in allowed), \
            f"{name} written outside the run folder ({label})"
    return r.exit_code, out


def _example_dir():
    d = tempfile.TemporaryDirectory(prefix="dropsim-fuzz-")
    root = Path(d.name)
    (root / "precious.txt").write_text("the user's file")
    (root / "etc").mkdir()
    (root / "etc" / "passwd").write_text("not yours")
    (root / "work").mkdir()
    return d, root


@pytest.mark.slow
@FUZZ
@given(case=attacked_scene(), use_o=st.booleans())
def test_fuzz_scene_files(case, use_o):
    label, text = case
    d, root = _example_dir()
    old = os.getcwd()
    try:
        work = root / "work"
        os.chdir(work)
        scene = work / "fuzz.toml"
        scene.write_text(text)
        if use_o:
            args, allowed = ["simulate", scene, "--frames", "1", "-o", work / "run"], [work / "run"]
        else:
            args, allowed = ["simulate", scene, "--frames", "1"], [work / "out", work]
        code, out = _check(args, root, allowed, "scene files", label)
        if not use_o and code == 0:
            # without -o, the run went to out/NAME or to outputs.dir, both inside work/
            assert (root / "precious.txt").read_text() == "the user's file"
    finally:
        os.chdir(old)
        d.cleanup()


# ---------------------------------------------------------------------- meshes
coord = st.one_of(st.floats(-2, 2), st.floats(allow_nan=True, allow_infinity=True),
                  st.sampled_from([0.0, 1e200, -1e200, 1e-300, 1e6, 3e6]))


@st.composite
def obj_text(draw):
    nv = draw(st.integers(0, 12))
    verts = [draw(st.lists(coord, min_size=3, max_size=3)) if draw(st.integers(0, 5))
             else [draw(st.floats(-1, 1)), 0.0, draw(st.floats(-1, 1))] for _ in range(nv)]
    lines = [f"v {x!r} {y!r} {z!r}".replace("nan", "nan") for x, y, z in verts]
    nt = draw(st.integers(0, 8))
    uv = [draw(st.lists(st.one_of(st.floats(0, 1), coord), min_size=2, max_size=2))
          for _ in range(nt)]
    lines += [f"vt {u!r} {v!r}" for u, v in uv]
    idx = st.integers(-3, nv + 2)
    for _ in range(draw(st.integers(0, 16))):
        a, b, c = draw(idx), draw(idx), draw(idx)
        if nt and draw(st.booleans()):
            t = st.integers(1, nt)
            lines.append(f"f {a}/{draw(t)} {b}/{draw(t)} {c}/{draw(t)}")
        else:
            lines.append(f"f {a} {b} {c}")
    if draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.text(max_size=20)))
    return "\n".join(lines) + "\n"


@st.composite
def mesh_file(draw):
    kind = draw(st.sampled_from(["obj"] * 3 + ["grid"] * 3 + ["stl", "ply", "glb", "off"]))
    if kind == "obj":
        return "mesh.obj", draw(obj_text()).encode("utf-8", "surrogatepass")
    if kind == "grid":      # a valid mesh with hostile UVs or scale folded into the vertices
        n = draw(st.integers(2, 4))
        s = draw(st.sampled_from([1.0, 1e-7, 1e5, -1.0]))
        lines = [f"v {i * s} 0 {j * s}" for j in range(n) for i in range(n)]
        uvs = draw(st.sampled_from(["none", "zero", "collinear", "fine", "outside"]))
        if uvs != "none":
            for j in range(n):
                for i in range(n):
                    u, v = {"zero": (0, 0), "collinear": (i / n, i / n), "fine": (i / n, j / n),
                            "outside": (i * 3.0, j * 3.0)}[uvs]
                    lines.append(f"vt {u} {v}")
        for j in range(n - 1):
            for i in range(n - 1):
                a, b, c, e = j * n + i + 1, j * n + i + 2, (j + 1) * n + i + 1, (j + 1) * n + i + 2
                for tri in ((a, c, b), (b, c, e)):
                    lines.append("f " + " ".join(f"{k}/{k}" if uvs != "none" else str(k)
                                                 for k in tri))
        return "grid.obj", ("\n".join(lines) + "\n").encode()
    return f"junk.{kind}", draw(st.binary(max_size=400))


@pytest.mark.slow
@FUZZ
@given(mesh=mesh_file(), scale=st.sampled_from(["1"] * 5 + ["0.01", "-1", "0", "nan", "1e300"]),
       unwrap=st.booleans())
def test_fuzz_meshes(mesh, scale, unwrap):
    name, data = mesh
    d, root = _example_dir()
    try:
        work = root / "work"
        p = work / name
        p.write_bytes(data)
        args = ["bake", p, "-r", "16", "-o", work / "bake", "--scale", scale] + (
            ["--unwrap"] if unwrap else [])
        code, out = _check(args, root, [work / "bake"], "meshes", name)
        if code == 0:
            from dropsim.io.info import inspect

            with mock.patch.dict(os.environ, ENV):
                summary, problems = inspect(work / "bake")
            assert problems == [], (problems, data[:200])
    finally:
        d.cleanup()


def teardown_module(module):
    for kind, c in OUTCOMES.items():
        print(f"\nfuzz {kind}: {sum(c.values())} cases: " +
              ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
