"""Bad input never loses or leaks a user's files, never hangs, never shows a traceback.

One test per case of the reliability issue: run folders owned by dropsim (marker, lock,
``--overwrite`` removing only its own files), safe names, manifest paths inside the run
folder, validated resume, NaN guards, up-front memory refusals, only regular files, one-line
errors for I/O and format problems. Commands run in-process through Typer's CliRunner; an
error must be one ``error:`` line with exit code 2 (``problem:`` lines and exit 1 for info).
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from dropsim.cli.main import app
from dropsim.io.info import inspect
from dropsim.io.run import MARKER, RunError, run_to_folder
from dropsim.base.safety import FileProblem, FolderLock
from dropsim.io.scenefile import SceneError, load_scene, parse_scene
from conftest import records, rewrite_records

PLATE = """
name = "plate"
[simulation]
dt = 0.002
substeps = 5
frames = 3
seed = 1
capacity = 600
[[bodies]]
name = "plate"
mesh = "builtin:plane"
scale = 0.1
rotate = [0, 0, 30]
resolution = 32
[[emitters]]
type = "condensation"
body = "plate"
count = 20
median_diameter = 1e-3
[[emitters]]
type = "drops"
positions = [[0.0, 0.05, 0.0], [0.01, 0.06, 0.0]]
mass = 2e-5
"""


def cli(*args, env=None):
    """(exit code, output) of `dropsim ARGS` run in-process; never a traceback."""
    r = CliRunner().invoke(app, [str(a) for a in args], env=env)
    out = r.output
    assert "Traceback" not in out, out
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise AssertionError(f"uncaught {type(r.exception).__name__}: {r.exception}\n{out}")
    return r.exit_code, out


def flat(text: str) -> str:
    """A usage error's text without Rich's box and line breaks."""
    return " ".join(text.replace("│", " ").split())


def error_of(*args, env=None):
    """The one-line error of a command that must fail with exit code 2."""
    code, out = cli(*args, env=env)
    assert code == 2, out
    lines = [ln for ln in out.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, out
    return lines[0]


def scene_file(tmp_path, text=PLATE, name="plate.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture
def run(tmp_path):
    """A finished 3-frame run folder and its scene file."""
    s = scene_file(tmp_path)
    out = tmp_path / "run"
    code, text = cli("simulate", s, "-o", out)
    assert code == 0, text
    return s, out


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# ---------------------------------------------------------------------- 1. data loss
def test_overwrite_removes_only_dropsims_files(run, tmp_path):
    s, out = run
    (out / "notes.txt").write_text("mine")
    (out / "sub").mkdir()
    (out / "sub" / "keep.txt").write_text("also mine")
    code, text = cli("simulate", s, "-o", out, "--overwrite", "--frames", "2")
    assert code == 0, text
    assert "kept 2 files dropsim did not write" in text
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "sub" / "keep.txt").read_text() == "also mine"
    assert not (out / "plate_height.0003.exr").exists()      # the old run's frame 3 is gone
    assert (out / "plate_height.0002.exr").exists()


def test_overwrite_refuses_a_folder_dropsim_does_not_own(tmp_path):
    s = scene_file(tmp_path)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    (out / "plate_height.0001.exr").write_text("not ours either")
    before = snapshot(out)
    msg = error_of("simulate", s, "-o", out, "--overwrite")
    assert "not a dropsim run folder" in msg and "thesis.tex" in msg
    assert snapshot(out) == before


def test_scene_name_dotdot_is_refused_and_nothing_is_deleted(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = scene_file(tmp_path, PLATE.replace('name = "plate"\n[simulation]',
                                          'name = ".."\n[simulation]'))
    (tmp_path / "precious.txt").write_text("x")
    for _ in range(2):
        msg = error_of("simulate", s, "--overwrite")
        assert "name='..'" in msg
    assert (tmp_path / "precious.txt").exists() and s.exists()


def test_resume_of_a_finished_run_changes_nothing(run):
    s, out = run
    before = snapshot(out)
    for frames in ("3", "2"):
        code, text = cli("simulate", s, "-o", out, "--resume", "--frames", frames)
        assert code == 0, text
        assert "nothing changed" in text
        assert snapshot(out) == before
    code, text = cli("simulate", s, "-o", out, "--resume")
    assert code == 0 and snapshot(out) == before
    summary, problems = inspect(out)
    assert problems == [] and summary["frames"] == 3


def test_resume_extends_a_run_to_more_frames(run, tmp_path):
    s, out = run
    code, text = cli("simulate", s, "-o", out, "--resume", "--frames", "5")
    assert code == 0, text
    full = tmp_path / "full"
    assert cli("simulate", s, "-o", full, "--frames", "5")[0] == 0
    for f in range(1, 6):
        name = f"plate_normal.{f:04d}.png"
        assert (out / name).read_bytes() == (full / name).read_bytes(), name


def test_overwrite_and_resume_together_are_refused(run):
    s, out = run
    code, text = cli("simulate", s, "-o", out, "--resume", "--overwrite")
    assert code == 2 and "not both" in flat(text)


# ---------------------------------------------------------------------- 2. writes outside
@pytest.mark.parametrize("name", ["../x", "/tmp/abs", "a/b", "a\\b", "..", ".hidden", "",
                                  "x" * 65, "sp ace", "nul\x00"])
def test_unsafe_body_names_are_refused(tmp_path, name):
    text = PLATE.replace('name = "plate"\nmesh', f'name = {json.dumps(name)}\nmesh')
    with pytest.raises(SceneError, match="names become file names"):
        parse_scene(__import__("tomllib").loads(text))


@pytest.mark.parametrize("name", ["../../escape", "/etc", "a/b", "..", "~x"])
def test_unsafe_scene_names_are_refused(name):
    text = PLATE.replace('name = "plate"\n[simulation]', f'name = {json.dumps(name)}\n'
                         '[simulation]')
    with pytest.raises(SceneError, match="names become file names"):
        parse_scene(__import__("tomllib").loads(text))


def test_scene_file_stem_becomes_a_safe_name(tmp_path):
    s = scene_file(tmp_path, PLATE.replace('name = "plate"\n[simulation]', "[simulation]"),
                   name="rain test (v2).toml")
    assert load_scene(s).name == "rain_test__v2_"


@pytest.mark.parametrize("entry", ["../../../../etc/passwd", "/etc/passwd", "sub/../../x"])
def test_manifest_entries_outside_the_folder_are_not_read(run, tmp_path, entry):
    _, out = run
    recs = records(out)
    recs[0]["files"].append(entry)
    rewrite_records(out, recs)
    summary, problems = inspect(out)
    assert any("outside the run folder" in p or "absolute path" in p for p in problems), problems
    code, text = cli("info", out)
    assert code == 1 and ("outside the run folder" in text or "absolute path" in text)


@pytest.mark.parametrize("entry", ["../../../../etc/passwd", "/etc/passwd"])
def test_render_reads_no_map_outside_the_run(run, entry):
    from dropsim.render import video

    _, out = run
    with pytest.raises(FileProblem, match="outside the run folder|absolute path"):
        video._map_png(out, entry, 32)


# ---------------------------------------------------------------------- 3. lock
def test_a_second_run_into_a_locked_folder_is_refused(run):
    s, out = run
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / FolderLock.NAME).write_text(json.dumps({"pid": holder.pid,
                                                       "host": os.uname().nodename}))
        before = snapshot(out)
        msg = error_of("simulate", s, "-o", out, "--overwrite")
        assert f"PID {holder.pid}" in msg and "another dropsim run" in msg
        assert snapshot(out) == before
    finally:
        holder.kill()
        holder.wait()
    # its holder is gone: the lock is stale and taken over
    code, text = cli("simulate", s, "-o", out, "--overwrite")
    assert code == 0, text
    assert not (out / FolderLock.NAME).exists()


HOLD_AT_FRAME_2 = """
import sys, time
from pathlib import Path
from dropsim.io.run import run_to_folder
from dropsim.io.scenefile import load_scene

def on_file(frame, path):
    if frame == 2:
        Path(sys.argv[3]).write_text("ready")
        time.sleep(120)

run_to_folder(load_scene(sys.argv[1]), Path(sys.argv[2]), on_file=on_file)
"""


@pytest.mark.slow
def test_two_real_runs_into_one_folder_and_a_kill_9(tmp_path):
    """A run holds the lock while it writes; a second run is refused naming its PID; after
    the first is killed (-9) its lock is stale and the folder resumes."""
    s = scene_file(tmp_path)
    out, ready = tmp_path / "o", tmp_path / "ready"
    first = subprocess.Popen([sys.executable, "-c", HOLD_AT_FRAME_2, str(s), str(out),
                              str(ready)])
    try:
        for _ in range(600):
            if ready.exists() or first.poll() is not None:
                break
            __import__("time").sleep(0.1)
        assert ready.exists(), "the first run did not start"
        before = snapshot(out)
        for args in (["--overwrite"], ["--resume"], []):
            msg = error_of("simulate", s, "-o", out, *args)
            assert f"PID {first.pid}" in msg or "not empty" in msg, msg
        assert snapshot(out) == before
    finally:
        first.kill()
        first.wait()
    assert (out / FolderLock.NAME).exists()            # left behind by the killed run
    code, text = cli("simulate", s, "-o", out, "--resume")
    assert code == 0, text
    assert json.loads((out / "manifest.json").read_text())["frames"] == 3
    assert inspect(out)[1] == []


def test_lock_is_exclusive_in_one_process(tmp_path):
    with FolderLock(tmp_path):
        h = json.loads((tmp_path / FolderLock.NAME).read_text())
        assert h["pid"] == os.getpid()
    assert not (tmp_path / FolderLock.NAME).exists()


# ---------------------------------------------------------------------- 4. resume trusts nothing
@pytest.mark.parametrize("change, named", [
    (lambda t: t.replace("seed = 1", "seed = 2"), "seed"),
    (lambda t: t.replace("mass = 2e-5", "mass = 3e-5"), "emitters[1].mass"),
    (lambda t: t.replace("capacity = 600", "capacity = 700"), "capacity"),
    (lambda t: t.replace("resolution = 32", "resolution = 64"), "bodies[0].resolution"),
    (lambda t: t.replace('name = "plate"\nmesh', 'name = "board"\nmesh').replace(
        'body = "plate"', 'body = "board"'), "bodies"),
])
def test_resume_with_another_scene_is_refused(run, change, named):
    s, out = run
    s.write_text(change(PLATE))
    before = snapshot(out)
    msg = error_of("simulate", s, "-o", out, "--resume", "--frames", "5")
    assert "another scene" in msg and named in msg
    assert snapshot(out) == before


def _tamper(out, **arrays):
    with np.load(out / "state.npz") as z:
        d = {k: z[k] for k in z.files}
    for k, v in arrays.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v(d[k]) if callable(v) else v
    with open(out / "state.npz", "wb") as fh:
        np.savez(fh, **d)


def _first_surface(a, value):
    """pool.face with the first droplet's triangle set to ``value`` (slot 0 is on the
    surface: the condensation emitter fills it at the first step)."""
    a = a.copy()
    a[0] = value
    return a


@pytest.mark.parametrize("tamper, why", [
    ({"pool.face": lambda a: _first_surface(a, 10 ** 6)}, "triangle indices outside"),
    ({"pool.face": lambda a: _first_surface(a, -5)}, "triangle indices outside"),
    ({"pool.mass": lambda a: np.where(np.arange(len(a)) == 0, np.nan, a)}, "NaN"),
    ({"pool.mass": lambda a: np.where(np.arange(len(a)) == 0, -1.0, a)}, "negative"),
    ({"pool.id": lambda a: np.where(np.arange(len(a)) == 1, a[0], a)}, "ids"),
    ({"pool.mass": lambda a: a[:10]}, "this scene needs"),
    ({"pool.phase": lambda a: a.astype(np.float64)}, "this scene needs"),
    ({"pool.uv": None}, "missing"),
    ({"extra": np.zeros(3)}, "unexpected"),
    ({"pool.phase": lambda a: np.full_like(a, 7)}, "phase"),
    ({"pool.free_top": lambda a: a + 5}, "free"),
    ({"__meta__": np.array(json.dumps({"frame": 3}))}, "__meta__"),
    ({"__meta__": np.array("not json")}, "could not be read"),
])
def test_tampered_state_is_refused_before_it_reaches_a_kernel(run, tamper, why):
    s, out = run
    with np.load(out / "state.npz") as z:
        assert z["pool.phase"][0] == 1 and z["pool.phase"][1] == 1
    _tamper(out, **tamper)
    msg = error_of("simulate", s, "-o", out, "--resume", "--frames", "4")
    assert "state.npz" in msg and why in msg, msg


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 truncated", None])
def test_empty_truncated_or_garbage_state_is_refused(run, content):
    s, out = run
    st = out / "state.npz"
    if content is None:
        st.write_bytes(st.read_bytes()[: st.stat().st_size // 2])
    else:
        st.write_bytes(content)
    msg = error_of("simulate", s, "-o", out, "--resume", "--frames", "4")
    assert "state.npz" in msg


def test_zip_bomb_state_is_refused_unread(run):
    s, out = run
    import zipfile

    # a 4 GB array of zeros in a few MB: its header says so, and it is refused unloaded
    with zipfile.ZipFile(out / "state.npz", "w", zipfile.ZIP_DEFLATED) as z:
        with z.open("pool.mass.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(
                fh, {"descr": "<f8", "fortran_order": False, "shape": (500_000_000,)})
            fh.write(b"\0" * (1 << 20))
    msg = error_of("simulate", s, "-o", out, "--resume", "--frames", "4")
    assert "refusing to load it" in msg


def test_resume_needs_a_run(tmp_path):
    s = scene_file(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "nothing to resume" in error_of("simulate", s, "-o", empty, "--resume")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "a.txt").write_text("x")
    assert "not a dropsim run folder" in error_of("simulate", s, "-o", foreign, "--resume")


# ---------------------------------------------------------------------- 5. NaN guards
@pytest.mark.parametrize("table, line, key", [
    ("[water]", "air_density = 0.0", "air_density"),
    ("[water]", "viscosity = 0.0", "viscosity"),
    ("[water]", "surface_tension = 0.0", "surface_tension"),
    ("[environment]", "gravity = [0, -1e30, 0]", "gravity"),
    ("[environment]", "wind = [1e30, 0, 0]", "wind"),
])
def test_values_that_would_make_nan_are_refused(tmp_path, table, line, key):
    s = scene_file(tmp_path, PLATE + f"\n{table}\n{line}\n")
    msg = error_of("simulate", s, "-o", tmp_path / "o")
    assert key in msg
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").glob("*.exr"))


@pytest.mark.parametrize("emitter, key", [
    ('type = "drops"\npositions = [[0, 1, 0]]\nvelocity = [0, -1e30, 0]', "velocity"),
    ('type = "condensation"\nbody = "plate"\nsigma = 1e6', "sigma"),
    ('type = "condensation"\nbody = "plate"\ncount = 1000000000', "count"),
])
def test_emitter_values_that_would_make_nan_are_refused(tmp_path, emitter, key):
    s = scene_file(tmp_path, PLATE + f"\n[[emitters]]\n{emitter}\n")
    assert key in error_of("simulate", s, "-o", tmp_path / "o")


def test_a_frame_that_blows_up_stops_with_the_droplet_named(tmp_path, monkeypatch):
    from dropsim.stages import AirStep

    real = AirStep.step

    def blow_up(self, model, state, control, dt):
        real(self, model, state, control, dt)
        if state.steps == 7:       # in frame 2 (5 steps a frame)
            v = state.pool.velocity.numpy()
            v[:] = np.nan
            state.pool.velocity.assign(v)

    monkeypatch.setattr(AirStep, "step", blow_up)
    spec = load_scene(scene_file(tmp_path))
    out = tmp_path / "o"
    with pytest.raises(RunError, match=r"frame 2: droplet \d+ \((surface|air), slot \d+\) has a NaN or "
                       r"infinite (velocity|position|uv|accel)"):
        run_to_folder(spec, out)
    man = json.loads((out / "manifest.json").read_text())
    assert man["frames"] == 1 and not (out / "plate_height.0002.exr").exists()


def test_info_opens_npz_files_and_checks_finiteness(run):
    _, out = run
    with np.load(out / "air.0002.npz") as z:
        d = {k: z[k] for k in z.files}
    d["points"] = np.full((2, 3), np.nan, np.float32)
    d["radii"] = np.ones(2, np.float32)
    d["ids"] = np.arange(2, dtype=np.int32)
    np.savez(out / "air.0002.npz", **d)
    _tamper(out, **{"pool.mass": lambda a: np.where(np.arange(len(a)) == 3, np.inf, a)})
    _, problems = inspect(out)
    assert any("air.0002.npz" in p and "NaN" in p for p in problems), problems
    assert any("state.npz" in p and "pool.mass" in p for p in problems), problems


# ---------------------------------------------------------------------- 6. hangs
def test_fifo_as_scene_file_manifest_entry_or_info_target(run, tmp_path):
    s, out = run
    fifo = tmp_path / "scene.toml.fifo"
    os.mkfifo(fifo)
    assert "named pipe" in error_of("simulate", fifo, "-o", tmp_path / "o")
    os.mkfifo(tmp_path / "f.png")
    code, text = cli("info", tmp_path / "f.png")
    assert code == 1 and "named pipe" in text
    (out / "plate_normal.0002.png").unlink()
    os.mkfifo(out / "plate_normal.0002.png")
    _, problems = inspect(out)
    assert any("named pipe" in p for p in problems), problems
    from dropsim.render.video import _map_png

    with pytest.raises(FileProblem, match="named pipe"):
        _map_png(out, "plate_normal.0002.png", 32)


@pytest.mark.parametrize("dev", ["/dev/zero", "/dev/null"])
def test_device_as_scene_file(tmp_path, dev):
    assert "device" in error_of("simulate", dev, "-o", tmp_path / "o")


def test_folder_as_scene_file(tmp_path):
    assert "is a folder" in error_of("simulate", tmp_path, "-o", tmp_path / "o")


# ---------------------------------------------------------------------- 7. memory
LIMIT = {"DROPSIM_MEMORY_LIMIT": str(2 << 30)}


@pytest.mark.parametrize("change, what", [
    (("capacity = 600", "capacity = 100000000"), "capacity"),
    (("resolution = 32", "resolution = 16384"), "resolution"),
])
def test_scenes_that_cannot_fit_are_refused_up_front(tmp_path, change, what):
    s = scene_file(tmp_path, PLATE.replace(*change))
    msg = error_of("simulate", s, "-o", tmp_path / "o", env=LIMIT)
    assert "needs about" in msg and "GiB" in msg and what in msg


def test_emitter_that_cannot_fit_is_refused_up_front(tmp_path):
    s = scene_file(tmp_path, PLATE + '\n[[emitters]]\ntype = "source"\nbody = "plate"\n'
                   'uv = [0.5, 0.5]\nmass_rate = 1.0\ndroplet_mass = 1e-15\n')
    msg = error_of("simulate", s, "-o", tmp_path / "o")
    assert "emitters[2] (SurfaceSource)" in msg and "per step" in msg
    s = scene_file(tmp_path, PLATE + '\n[[emitters]]\ntype = "rain"\nintensity = 1000\n'
                   'size = [1000000, 1000000]\n')
    assert "emitters[2] (Rain)" in error_of("simulate", s, "-o", tmp_path / "o")
    s = scene_file(tmp_path, PLATE + '\n[[emitters]]\ntype = "condensation"\nbody = "plate"\n'
                   'count = 5000\n')
    assert "capacity 600" in error_of("simulate", s, "-o", tmp_path / "o")


def _png_header_only(path, w, h):
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    chunk = struct.pack(">I", 13) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk)


def test_huge_png_headers_are_refused_before_decoding(run, tmp_path):
    _, out = run
    big = tmp_path / "big.png"
    _png_header_only(big, 40000, 40000)
    code, text = cli("info", big)
    assert code == 1 and "refusing to decode" in text
    _png_header_only(out / "plate_normal.0001.png", 40000, 40000)
    from dropsim.render.video import _map_png

    from dropsim.render.gl import RenderError

    with pytest.raises(RenderError, match="40000x40000"):
        _map_png(out, "plate_normal.0001.png", 32)


# ---------------------------------------------------------------------- 8. named errors
@pytest.mark.slow
def test_file_size_limit_gives_one_line_and_resume_continues(tmp_path):
    s = scene_file(tmp_path)
    out = tmp_path / "o"
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000));"
            "from dropsim.cli.main import app; sys.argv = ['dropsim', 'simulate', sys.argv[1], "
            "'-o', sys.argv[2]]; app()")
    r = subprocess.run([sys.executable, "-c", code, str(s), str(out)], capture_output=True,
                       text=True)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "error:" in r.stderr
    assert "File too large" in r.stderr and "cannot write" in r.stderr
    assert len([ln for ln in r.stderr.splitlines() if ln.startswith("error:")]) == 1
    assert not list(out.glob(".*.part"))          # no half-written file left behind
    code2, text = cli("simulate", s, "-o", out, "--overwrite")
    assert code2 == 0, text


@pytest.mark.parametrize("target, why", [
    ("/proc/version/run", "cannot make the output folder"),
    ("/proc/dropsim-run", "cannot make the output folder"),
])
def test_unwritable_output_folder(tmp_path, target, why):
    s = scene_file(tmp_path)
    msg = error_of("simulate", s, "-o", target)
    assert target in msg and why in msg


def test_output_naming_an_existing_file(tmp_path):
    s = scene_file(tmp_path)
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert "is not a folder" in error_of("simulate", s, "-o", f)
    assert f.read_text() == "x"


@pytest.mark.parametrize("text, key", [
    ("simulation = 5", "simulation"),
    ("outputs = 7", "outputs"),
    ('[[emitters]]\ntype = ["rain"]', "type"),
    ("name = 5", "name"),
    ('[[bodies]]\nname = "b"\nmesh = 5', "mesh"),
    ("[outputs]\ndir = 5", "outputs.dir"),
    ("[simulation.surface]\ncoalescence = 1", "coalescence"),
    ("[maps]\nbridge = 0", "bridge"),
    ('[[bodies]]\nname = "b"\nmesh = "builtin:plane"\nunwrap = 1', "unwrap"),
    ("x = " + "[" * 2000 + "]" * 2000, "nested"),
    ("description = " + "[" * 400 + "]" * 400, "description"),
    ("[simulation.surface" + ".x" * 1500 + "]\ny = 1", "nested"),
    ("[simulation.surface" + ".x" * 20 + "]\ny = 1", "unknown key 'x'"),
    ("\xff\xfe garbage", "TOML"),
])
def test_malformed_scene_values_are_named(tmp_path, text, key):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    msg = error_of("simulate", p, "-o", tmp_path / "o")
    assert key in msg, msg


def test_non_utf8_scene_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_bytes(b"name = \"\xff\"\n")
    assert "not UTF-8" in error_of("simulate", p, "-o", tmp_path / "o")


@pytest.mark.parametrize("content", ["", "[]", "{", "5", '{"format": "dropsim-run"}',
                                     '{"format": "dropsim-run", "per_frame": 5}',
                                     '{"format": "dropsim-run", "per_frame": [{"frame": 1}]}',
                                     '{"format": "dropsim-run", "per_frame": [{"frame": 1, '
                                     '"files": "x", "mass_budget": {"added": "a"}}]}',
                                     '{"format": "dropsim-run", "bodies": 3}'])
def test_info_on_bad_manifests(tmp_path, content):
    (tmp_path / "manifest.json").write_text(content)
    code, text = cli("info", tmp_path)
    assert code == 1 and "problem:" in text


def test_info_on_truncated_images_and_bake_files(tmp_path):
    code, _ = cli("bake", "builtin:plane", "-r", "32", "-o", tmp_path / "b")
    assert code == 0
    b = tmp_path / "b"
    names = sorted(p.name for p in b.iterdir())
    for name in names:
        p = b / name
        data = p.read_bytes()
        p.write_bytes(data[: len(data) // 2])
        code, text = cli("info", p)
        assert code == 1 and "problem:" in text, (name, text)
        p.write_bytes(data)
    (b / "bake.json").write_text('{"format": "dropsim-bake", "files": ["a"]}')
    assert cli("info", b)[0] == 1
    (b / "atlas.npz").write_bytes(b"PK garbage")
    assert cli("info", b / "atlas.npz")[0] == 1


def test_corrupt_atlas_cache_in_bake_folder_is_rebaked(tmp_path):
    b = tmp_path / "b"
    assert cli("bake", "builtin:plane", "-r", "32", "-o", b)[0] == 0
    (b / "atlas.npz").write_bytes(b"\x00" * 100)
    code, text = cli("bake", "builtin:plane", "-r", "32", "-o", b)
    assert code == 0 and "baked" in text


def test_render_errors_are_named(run, tmp_path):
    _, out = run
    for opt, value in (("--fps", "-5"), ("--fps", "0"), ("--azimuth", "nan"),
                       ("--elevation", "inf")):
        code, text = cli("render", out, opt, value)
        assert code == 2 and opt in flat(text) and "finite number" in flat(text)
    man = json.loads((out / "manifest.json").read_text())
    del man["scene_data"]
    (out / "manifest.json").write_text(json.dumps(man))
    assert "scene_data" in error_of("render", out)
    (out / "manifest.json").write_text("[1, 2]")
    assert "not a dropsim run manifest" in error_of("render", out)
    from dropsim.render.video import _map_png

    (out / "plate_coverage.0002.png").unlink()
    from dropsim.render.gl import RenderError

    with pytest.raises(RenderError, match="plate_coverage.0002.png: missing; the run folder is "
                                          "incomplete"):
        _map_png(out, "plate_coverage.0002.png", 32)
    assert "no manifest.json" in error_of("render", tmp_path)


def test_render_wrong_size_map(run):
    from dropsim.base.files import write_png
    from dropsim.render.gl import RenderError
    from dropsim.render.video import _map_png

    _, out = run
    write_png(out / "plate_wetness.0002.png", np.zeros((16, 16)), bits=8)
    with pytest.raises(RenderError, match="16x16, but the body's maps are 32x32"):
        _map_png(out, "plate_wetness.0002.png", 32)
    _, problems = inspect(out)
    assert any("plate_wetness.0002.png: 16x16" in p for p in problems), problems


def test_huge_mesh_coordinates(tmp_path):
    p = tmp_path / "big.obj"
    p.write_text("v 0 0 0\nv 1e200 0 0\nv 0 1e200 0\nf 1 2 3\n")
    assert "farther than" in error_of("bake", p, "-r", "32", "-o", tmp_path / "b")
    p.write_text("v 0 0 0\nv 1e300 0 0\nv 0 1e300 0\nf 1 2 3\n")
    assert "infinite" in error_of("bake", p, "-r", "32", "-o", tmp_path / "b", "--scale", "1e10")


def test_internal_errors_are_one_line_unless_debug(tmp_path, monkeypatch):
    from dropsim.io import export

    def boom(*a, **k):
        raise KeyError("surprise")

    monkeypatch.setattr(export, "bake_to_folder", boom)
    code, text = cli("bake", "builtin:plane", "-o", tmp_path)
    assert code == 1 and "internal error" in text and "--debug" in text
    r = CliRunner().invoke(app, ["--debug", "bake", "builtin:plane", "-o", str(tmp_path)])
    assert isinstance(r.exception, KeyError)


# ---------------------------------------------------------------------- 9. accepted but wrong
@pytest.mark.parametrize("uvs", ["0 0\nvt 0 0\nvt 0 0", "0 0\nvt 0.5 0.5\nvt 1 1"])
def test_degenerate_uvs_are_unwrapped_with_a_warning(tmp_path, uvs):
    p = tmp_path / "flat.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
                 f"vt {uvs}\nvt 0.2 0.9\n"
                 "f 1/1 2/2 3/3\nf 2/2 4/4 3/3\n")
    code, text = cli("bake", p, "-r", "32", "-o", tmp_path / "b")
    assert code == 0 and "degenerate UVs" in text and "xatlas" in text
    from dropsim.geometry.atlas import Atlas

    a = Atlas.load(tmp_path / "b" / "atlas.npz")
    assert a.mask.mean() > 0.2            # the texels cover the surface


@pytest.mark.parametrize("scale", ["-1", "0", "nan", "inf"])
def test_non_positive_scale_is_refused(tmp_path, scale):
    assert "scale" in error_of("bake", "builtin:plane", "--scale", scale, "-o", tmp_path / "b")


@pytest.mark.parametrize("junk", [os.urandom(3000), b"\x00" * 500, b"solid x\nfacet nonsense\n"])
@pytest.mark.parametrize("ext", [".obj", ".stl", ".ply", ".glb", ".off"])
def test_garbage_meshes_are_named(tmp_path, junk, ext):
    p = tmp_path / f"junk{ext}"
    p.write_bytes(junk)
    msg = error_of("bake", p, "-r", "32", "-o", tmp_path / "b")
    assert "charset_normalizer" not in msg and str(p.name) in msg


def test_strict_booleans_in_the_python_api():
    from dropsim.params import ParameterError, SurfaceParams

    with pytest.raises(ParameterError, match="coalescence"):
        SurfaceParams(coalescence=1)


# ---------------------------------------------------------------------- 10. capacity
def test_pool_full_names_the_emitter(tmp_path):
    s = scene_file(tmp_path, PLATE.replace("capacity = 600", "capacity = 40") +
                   '\n[simulation.surface]\ncoalescence = false\n'
                   '\n[[emitters]]\ntype = "source"\nbody = "plate"\nuv = [0.5, 0.5]\n'
                   'mass_rate = 1e-3\ndroplet_mass = 1e-6\n')
    msg = error_of("simulate", s, "-o", tmp_path / "o")
    assert "emitters[2] (SurfaceSource)" in msg and "capacity" in msg and "pool full" in msg


def test_trails_that_do_not_fit_are_reported(tmp_path):
    text = (PLATE.replace("capacity = 600", "capacity = 8").replace("frames = 3", "frames = 6")
            .replace("rotate = [0, 0, 30]", "rotate = [0, 0, 60]")
            .replace("count = 20\nmedian_diameter = 1e-3", "count = 3\nmedian_diameter = 3e-3")
            .replace("[[bodies]]", "[simulation.surface]\ntrail_subdivision = 3\n"
                                   "trail_min_mass = 1e-9\n[[bodies]]")
            .replace("[[emitters]]", "[bodies.material]\npinning = 0.0\nbeta = 1.0\n"
                                     "[[emitters]]", 1))
    s = scene_file(tmp_path, text)
    code, out = cli("simulate", s, "-o", tmp_path / "o")
    assert code == 0, out
    dropped = records(tmp_path / "o")[-1]["counts"]["trails_dropped_pool_full"]
    assert dropped > 0
    assert f"{dropped} trail droplets were not made" in out


def test_trail_droplets_join_the_film_with_mass_kept(device):
    """Small old trail droplets leave the pool for the wetness film; the budget stays exact,
    and heavier or younger ones (and non-trail droplets) stay."""
    from dropsim.params import SurfaceParams
    from dropsim.physics.evaporate import joins_film
    from dropsim.physics.pool import TRAIL
    from dropsim.scene import Scene
    from tests.conftest import baked

    _, atlas = baked("plane")
    sp = SurfaceParams(film_mass=5e-8, film_age=0.05, coalescence=False)
    sc = Scene(capacity=64, params=sp, device=device)
    b = sc.add_body(atlas)
    uv = np.array([[0.2, 0.2], [0.4, 0.4], [0.6, 0.6], [0.8, 0.8]])
    slots = sc.add_droplets(b, uv, np.array([1e-8, 1e-7, 1e-8, 2e-8]))
    flags = np.array([TRAIL, TRAIL, 0, TRAIL])
    sc.pool.write(slots, flags=flags, age=np.array([0.0, 0.0, 0.0, 0.04]))
    for _ in range(30):
        sc.step(0.001)
    ph = sc.pool.phase.numpy()[slots]
    age = np.array([0.0, 0.0, 0.0, 0.04]) + 0.03
    want_gone = joins_film(flags == TRAIL, np.array([1e-8, 1e-7, 1e-8, 2e-8]), age + 0.001,
                           5e-8, 0.05)
    assert list(ph == 0) == list(want_gone) == [False, False, False, True]
    mb = sc.mass_budget()
    assert mb["film"] == pytest.approx(2e-8, rel=1e-12)
    assert mb["total"] == pytest.approx(mb["added"], rel=1e-12)
    for _ in range(30):
        sc.step(0.001)
    ph = sc.pool.phase.numpy()[slots]
    assert list(ph == 0) == [True, False, False, True]
    assert sc.mass_budget()["film"] == pytest.approx(3e-8, rel=1e-12)


@pytest.mark.slow
def test_sphere_scene_runs_past_the_frame_its_pool_used_to_fill():
    """The built-in `sphere` scene filled its 20,000 slots at frame 348 when trail droplets
    never left. The law that keeps it from filling: a trail droplet lighter than film_mass
    leaves for the wetness film at film_age, so none in the pool is older, and the trail count
    stops growing once the first ones leave (a 5-minute run is measured by
    benchmarks/pool_occupancy.py). Run at the scene's own step for 100 frames (3.3 s, past
    film_age = 2 s)."""
    from dropsim.io.builtins import builtin_scene
    from dropsim.io.scenefile import build_scene
    from dropsim.physics.pool import TRAIL

    spec = builtin_scene("sphere")[0]
    p, step = spec.surface, spec.dt
    assert p.film_mass > 0 and p.film_age == 2.0
    sc = build_scene(spec)
    trails, oldest = {}, 0.0
    for f in sc.run_frames(100, spec.dt, spec.substeps):
        if f % 10 == 0:
            d = sc.droplets()
            tr = (d["flags"] & TRAIL) != 0
            small = tr & (d["mass"] < p.film_mass)
            trails[f] = int(tr.sum())
            if small.any():
                oldest = max(oldest, float(d["age"][small].max()))
    assert p.film_age - 0.1 < oldest <= p.film_age + 1.01 * step, oldest   # none stays on
    assert trails[100] < 1.2 * trails[70], trails      # levelled off (~15 a frame before)
    c, mb = sc.counts(), sc.mass_budget()
    assert c["trails_dropped_pool_full"] == 0
    assert c["free"] > 0.9 * spec.capacity, c
    assert mb["film"] > 0
    assert abs(mb["total"] - mb["added"]) <= 1e-9 * mb["added"]


def test_marker_written_and_lock_released(run):
    _, out = run
    assert json.loads((out / MARKER).read_text())["bodies"] == ["plate"]
    assert not (out / FolderLock.NAME).exists()
