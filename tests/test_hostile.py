"""Hostile and careless input against every writer and the commands that own folders (the
data-loss half of the reliability issue): no device, pipe, socket or link is ever replaced by a
file; names read back from dropsim's own records are checked before they become paths;
`render` and `sweep` own their output folders as `simulate` does; the viewer never writes
through a dangling link and says why a save cannot happen. Commands run in-process through
Typer's CliRunner (one `error:` line, exit code 2) unless a signal is part of the case."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dropsim.base.files import atomic_path, write_json
from dropsim.base.safety import FileProblem, writable_target
from test_reliability import cli, error_of, flat, scene_file

TARGET_MESSAGE = "dropsim writes only regular files"


def _kinds(tmp_path):
    """Paths of every kind of thing that is not a regular file or missing."""
    out = {}
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    out["a named pipe (FIFO)"] = fifo
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nothing-here")
    out["a symbolic link to nothing"] = dangling
    target = tmp_path / "target.txt"
    target.write_text("the user's")
    link = tmp_path / "link"
    link.symlink_to(target)
    out["a symbolic link"] = link
    folder = tmp_path / "folder"
    folder.mkdir()
    out["a folder"] = folder
    sock = tmp_path / "sock"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(sock))
    s.close()
    out["a socket"] = sock
    if os.geteuid() == 0:     # a character device like /dev/full, made here (never the real one)
        dev = tmp_path / "full"
        os.mknod(dev, stat.S_IFCHR | 0o600, os.makedev(1, 7))
        out["a device"] = dev
    return out


def _fingerprint(p: Path):
    st = os.lstat(p)
    return stat.S_IFMT(st.st_mode), st.st_ino, os.readlink(p) if p.is_symlink() else None


def test_every_writer_refuses_what_is_not_a_regular_file_with_one_message(tmp_path):
    for kind, p in _kinds(tmp_path).items():
        before = _fingerprint(p)
        with pytest.raises(FileProblem) as e:
            with atomic_path(p) as tmp:
                Path(tmp).write_text("x")
        assert f"{p}: is {kind};" in str(e.value) and TARGET_MESSAGE in str(e.value)
        with pytest.raises(FileProblem, match=TARGET_MESSAGE):
            write_json(p, {"a": 1})
        assert _fingerprint(p) == before, kind               # untouched
    assert (tmp_path / "target.txt").read_text() == "the user's"
    assert not list(tmp_path.glob(".*.part"))                 # no temporary file left
    assert writable_target(tmp_path / "new.json") == tmp_path / "new.json"
    (tmp_path / "plain.json").write_text("{}")
    write_json(tmp_path / "plain.json", {"b": 2})             # a regular file is replaced
    assert json.loads((tmp_path / "plain.json").read_text()) == {"b": 2}


def test_a_target_that_becomes_a_link_during_the_write_is_refused(tmp_path):
    p = tmp_path / "out.json"
    with pytest.raises(FileProblem, match="symbolic link"):
        with atomic_path(p) as tmp:
            Path(tmp).write_text("new")
            p.symlink_to(tmp_path / "elsewhere")              # made while the file is written
    assert p.is_symlink() and not (tmp_path / "elsewhere").exists()


@pytest.mark.parametrize("command", [["scene-reference", "-o"], ["export-mesh", "RUN", "-o"]])
def test_commands_refuse_a_device_or_pipe_as_output(tmp_path, command):
    kinds = _kinds(tmp_path)
    for kind in ("a device", "a named pipe (FIFO)", "a symbolic link to nothing"):
        if kind not in kinds:
            continue
        p = kinds[kind]
        before = _fingerprint(p)
        args = [a if a != "RUN" else "builtin:plane" for a in command]
        if command[0] == "export-mesh":
            code, out = cli("bake", "builtin:plane", "-r", "32", "-o", tmp_path / "b")
            assert code == 0, out
            args = ["export-mesh", tmp_path / "b", "-o"]
            target = tmp_path / "o"
            target.mkdir(exist_ok=True)
            if (target / "plane.obj").exists() or (target / "plane.obj").is_symlink():
                (target / "plane.obj").unlink()
            os.symlink(p, target / "plane.obj") if kind != "a symbolic link to nothing" else \
                (target / "plane.obj").symlink_to(tmp_path / "gone")
            line = error_of(*args, target)
            assert TARGET_MESSAGE in flat(line)
            assert (target / "plane.obj").is_symlink()
        else:
            line = error_of(*args, p)
            assert f"is {kind}" in flat(line) and TARGET_MESSAGE in flat(line), line
            assert "wrote" not in line
        assert _fingerprint(p) == before


# ---------------------------------------------------------------------- sweeps
SWEEP_SCENE = """name = "s"
[simulation]
fps = 30
substeps = 5
frames = 1
capacity = 500
[[bodies]]
name = "plate"
mesh = "builtin:plane"
scale = 0.1
resolution = 32
[[emitters]]
type = "rain"
intensity = 5.0
height = 0.2
size = [0.1, 0.1]
"""


@pytest.mark.parametrize("name", ["..", ".", "../x", "/etc", "a/b", "0000-ok/../..", "", 5,
                                  None, "0000-" + "x" * 300])
def test_a_forged_variant_name_in_sweep_json_touches_nothing(tmp_path, name):
    myrun = tmp_path / "myrun"
    myrun.mkdir()
    (myrun / ".dropsim-run").write_text("{}")                 # the parent is a run folder
    (myrun / "precious.txt").write_text("keep me")
    sweeps = myrun / "sweeps"
    sweeps.mkdir()
    forged = {"format": "dropsim-sweep", "version": 1,
              "variants": [{"index": 0, "name": name, "changes": {}}]}
    (sweeps / "sweep.json").write_text(json.dumps(forged))
    s = scene_file(tmp_path, SWEEP_SCENE, "s.toml")
    line = error_of("sweep", s, "--set", "emitters.0.intensity=5;10", "--overwrite", "-o", sweeps)
    assert "variant name" in line and "is not one dropsim makes" in line, line
    assert (myrun / "precious.txt").read_text() == "keep me"
    assert (sweeps / "sweep.json").read_text() == json.dumps(forged)


def test_a_sweep_never_writes_over_a_users_files_in_its_folder(tmp_path):
    s = scene_file(tmp_path, SWEEP_SCENE, "s.toml")
    out = tmp_path / "out"
    for rel in ("sheet.png", "frames/0000-intensity=5.png", "scenes/0001-intensity=10.toml"):
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(f"the user's {rel}")
        for extra in ([], ["--overwrite"]):
            line = error_of("sweep", s, "--set", "emitters.0.intensity=5;10", "-o", out, *extra)
            assert "holds files this sweep would write" in line and rel in line, line
        assert (out / rel).read_text() == f"the user's {rel}"
        (out / rel).unlink()
    # --print-commands writes the scene files too: the same refusal
    (out / "scenes" / "0000-intensity=5.toml").write_text("mine")
    line = error_of("sweep", s, "--set", "emitters.0.intensity=5;10", "--print-commands", "-o",
                    out)
    assert "scenes/0000-intensity=5.toml" in line
    assert (out / "scenes" / "0000-intensity=5.toml").read_text() == "mine"


@pytest.mark.parametrize("text,why", [
    ("variants = 5", "write [[variants]] tables"),
    ("variants = [1, 2]", "write [[variants]] tables"),
    ("mode = 3\n[set]\n\"emitters.0.intensity\" = [1, 2]", "mode = "),
    ("mode = \"diagonal\"\n[set]\n\"emitters.0.intensity\" = [1, 2]", "use \"product\""),
    ("[set]\n\"emitters.0.intensity\" = []", "at least one value"),
    ("[set]\n\"../../x\" = [1]", "not a scene-file key path"),
    ("[[variants]]\n\"a b\" = 1", "not a scene-file key path"),
    ("[set\n", "not valid TOML"),
])
def test_sweep_files_are_validated(tmp_path, text, why):
    scene_file(tmp_path, SWEEP_SCENE, "s.toml")
    p = tmp_path / "sweep.toml"
    p.write_text(f'scene = "s.toml"\n{text}\n')
    line = error_of("sweep", p, "-o", tmp_path / "out")
    assert why in line and "sweep.toml" in line, line
    assert not (tmp_path / "out").exists()


def test_an_invalid_toml_scene_is_named_not_nothing_to_sweep(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('name = "x"\n[simulation\n')
    line = error_of("sweep", p, "--set", "emitters.0.intensity=5", "-o", tmp_path / "o")
    assert "not valid TOML" in line and "bad.toml" in line


@pytest.mark.parametrize("value,why", [("-5GB", "at least 256 MiB"), ("1B", "at least 256 MiB"),
                                       ("", "give a size"), ("lots", "give a size"),
                                       ("0.5", "at least 256 MiB"), ("1e400GB", "give a size")])
def test_memory_limits_are_validated_before_a_cluster_starts(tmp_path, value, why):
    s = scene_file(tmp_path, SWEEP_SCENE, "s.toml")
    t = time.perf_counter()
    line = error_of("sweep", s, "--set", "emitters.0.intensity=5", "--memory-limit", value,
                    "-o", tmp_path / "o")
    assert "--memory-limit" in line and why in line, line
    assert time.perf_counter() - t < 30                       # refused, not a hang
    assert not (tmp_path / "o").exists()


def test_memory_limit_values_that_are_accepted():
    from dropsim.sweep import check_memory_limit

    assert check_memory_limit("auto") == "auto" and check_memory_limit(" AUTO ") == "auto"
    assert check_memory_limit("2GB") == 2_000_000_000
    assert check_memory_limit("512MiB") == 512 << 20


def _long_sweep(tmp_path):
    """A sweep of four 20,000-frame variants, started in its own process group."""
    long = SWEEP_SCENE.replace("frames = 1", "frames = 20000").replace("capacity = 500",
                                                                     "capacity = 20000")
    s = scene_file(tmp_path, long, "s.toml")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "dropsim", "sweep", str(s), "--set",
           "emitters.0.intensity=5;10;15;20", "--workers", "2", "--no-sheet", "-o", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=dict(os.environ, PYTHONUNBUFFERED="1", COLUMNS="200"),
                         start_new_session=True, preexec_fn=_as_in_a_terminal)
    return p, out


def _as_in_a_terminal():
    """Ctrl-C as a terminal's foreground job has it: a test run started in the background of
    a non-interactive shell (`cmd &`) has SIGINT ignored, which its children inherit (and
    then rightly ignore Ctrl-C)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _ctrl_c(p):
    """Ctrl-C as a terminal sends it (to the whole process group); the output, and the time
    the sweep took to stop. Every process it had started is gone after it."""
    import psutil

    kids = psutil.Process(p.pid).children(recursive=True)
    t = time.time()
    os.killpg(p.pid, signal.SIGINT)
    try:
        text, _ = p.communicate(timeout=120)
        took = time.time() - t
        _, alive = psutil.wait_procs(kids, timeout=10)
        assert not alive, [k.cmdline() for k in alive]
    finally:                                 # (whatever is left, for the next tests)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
    return text, took


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_with_one_line_and_keeps_what_was_done(tmp_path):
    p, out = _long_sweep(tmp_path)
    t0 = time.time()
    while time.time() - t0 < 180 and not any(out.glob("*/.dropsim-run")):   # runs started
        time.sleep(0.2)
    time.sleep(2.0)                          # the variants are under way (20,000 frames each)
    text, took = _ctrl_c(p)
    assert p.returncode == 130, text
    assert took < 30, took                   # (a worker's close waited for its run)
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    assert "interrupted:" in text and "rerun the same command" in text, text
    rec = json.loads((out / "sweep.json").read_text())
    assert {v["status"] for v in rec["variants"]} <= {"pending", "done"}
    assert any(v["status"] == "pending" for v in rec["variants"])


@pytest.mark.slow
@pytest.mark.parametrize("when", ["before", "spawning"])
def test_ctrl_c_while_the_workers_start_stops_the_sweep(tmp_path, when):
    """A Ctrl-C pressed while the local cluster starts is not lost (the workers start with
    SIGINT ignored, which once made this process ignore it too): the sweep stops as soon
    as the cluster is up, having written nothing. ``before``: pressed before any worker
    process exists; ``spawning``: as soon as the first worker process is forked (a third
    process in the tree, after multiprocessing's resource tracker and fork server: a fixed
    wait was before the workers on a slow machine and after them on a fast one). Not
    covered: a Ctrl-C in the few milliseconds while the fork server itself starts, when this
    process ignores SIGINT so that the server and the workers it forks inherit the ignore;
    that one is lost (press it again)."""
    import psutil

    p, out = _long_sweep(tmp_path)
    assert "variants of s.toml" in p.stdout.readline()        # run_sweep is next
    if when == "spawning":
        me, t0 = psutil.Process(p.pid), time.time()
        while len(me.children(recursive=True)) < 3 and time.time() - t0 < 60:
            time.sleep(0.01)
        assert len(me.children(recursive=True)) >= 3, "no worker forked within 60 s"
    text, took = _ctrl_c(p)
    assert p.returncode == 130, text
    assert took < 60, took
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    assert "Task exception" not in text, text
    assert "interrupted before any variant started: nothing was run or written" in text, text
    assert not out.exists()


# ---------------------------------------------------------------------- render
@pytest.fixture
def lit(lit_run, tmp_path):
    """A private copy of the 3-frame run folder (tests change it)."""
    run = tmp_path / "run"
    shutil.copytree(lit_run, run)
    return run


@pytest.mark.parametrize("name", ["video.mp4", "frame.0001.png"])
def test_render_never_replaces_a_users_files_in_its_folder(lit, tmp_path, name):
    h = tmp_path / "h"
    h.mkdir()
    (h / name).write_text("the user's")
    for extra in ([], ["--overwrite"]):
        line = error_of("render", lit, "-o", h, "--size", "64x48", *extra)
        assert name in line and "dropsim did not write" in line, line
    assert (h / name).read_text() == "the user's"


@pytest.mark.slow
def test_render_owns_its_folder_as_simulate_does(lit, tmp_path):
    h = tmp_path / "h"
    code, out = cli("render", lit, "-o", h, "--size", "64x48", "--no-video")
    assert code == 0, out
    assert sorted(p.name for p in h.iterdir()) == [".dropsim-render", "frame.0001.png",
                                                   "frame.0002.png", "frame.0003.png"]
    line = error_of("render", lit, "-o", h, "--size", "64x48", "--no-video")
    assert "an earlier render" in line and "--overwrite" in line
    (h / "notes.txt").write_text("mine")
    (h / "frame.0009.png").write_bytes((h / "frame.0001.png").read_bytes())   # a stale frame
    code, out = cli("render", lit, "-o", h, "--size", "64x48", "--no-video", "--overwrite")
    assert code == 0, out
    assert (h / "notes.txt").read_text() == "mine"             # kept
    assert not (h / "frame.0009.png").exists()                 # its own stale frame went
    # the run's own render folder is re-rendered in place
    for _ in range(2):
        code, out = cli("render", lit, "--size", "64x48", "--no-video")
        assert code == 0, out


def test_render_refuses_an_empty_run(lit):
    man = json.loads((lit / "manifest.json").read_text())
    man["frames"] = 0
    man["checkpoint"] = 0
    (lit / "manifest.json").write_text(json.dumps(man))
    line = error_of("render", lit, "--size", "64x48")
    assert "no finished frame" in line
    assert not (lit / "render").exists()


def test_render_refuses_a_fifo_or_a_missing_height_map_by_name(lit):
    h = next(lit.glob("*_height.0002.exr"))
    h.unlink()
    line = error_of("render", lit, "--size", "64x48", "--no-video")
    assert f"{h.name}: missing" in line
    os.mkfifo(h)
    t = time.perf_counter()
    line = error_of("render", lit, "--size", "64x48", "--no-video")
    assert h.name in line and "named pipe" in line
    assert time.perf_counter() - t < 60


@pytest.mark.parametrize("key,value", [
    ("scale", float("nan")), ("translate", [0.0, float("nan"), 0.0]),
    ("rotate", [float("inf"), 0.0, 0.0]),
    ("keyframes", [{"time": 0.0, "translate": [0.0, 0.0, 0.0]},
                   {"time": 1.0, "translate": [float("nan"), 0.0, 0.0]}])])
def test_render_refuses_nan_in_the_scene_it_ran(lit, key, value):
    man = json.loads((lit / "manifest.json").read_text())
    man["scene_data"]["bodies"][0][key] = value
    (lit / "manifest.json").write_text(json.dumps(man))
    line = error_of("render", lit, "--size", "64x48")
    assert key in line and "finite" in line, line
    assert not (lit / "render").exists()


# ---------------------------------------------------------------------- the viewer's saves
def test_the_viewer_never_saves_through_a_dangling_link_and_says_why_it_cannot_save(tmp_path):
    from dropsim.viewer.session import CommandError, LiveSim
    from test_viewer import plane_spec

    out = tmp_path / "saves"
    out.mkdir()
    sim = LiveSim(plane_spec(), resolution=32, out_dir=out)
    stem = f"{sim.spec.name}-frame{sim.frame:05d}"
    (out / f"{stem}.toml").symlink_to(tmp_path / "elsewhere.toml")
    name = sim.save_scene()
    assert name == f"{stem}-1.toml" and (out / name).is_file()
    assert not (tmp_path / "elsewhere.toml").exists()
    assert (out / f"{stem}.toml").is_symlink()
    shutil.rmtree(out)
    out.write_text("a file where the folder was")
    for save in (sim.save_scene, sim.save_maps):
        with pytest.raises(CommandError, match="cannot save"):
            save()
    assert out.read_text() == "a file where the folder was"


# ---------------------------------------------------------------------- ranges that hold
def test_the_contact_angle_range_ends_where_the_law_holds():
    from dropsim.io.scenefile import SceneError, parse_scene
    from dropsim.viewer.session import CommandError, LiveSim
    from test_viewer import plane_spec

    def body(**mat):
        return {"bodies": [{"name": "p", "mesh": "builtin:plane", "resolution": 16,
                            "material": mat}]}
    for key in ("contact_angle", "advancing_angle", "receding_angle"):
        with pytest.raises(SceneError, match=r"\[1, 170\]"):
            parse_scene(body(**{key: 171.0}))
    parse_scene(body(contact_angle=170.0, advancing_angle=170.0, receding_angle=160.0))
    sim = LiveSim(plane_spec(), resolution=32)
    with pytest.raises(CommandError, match="170"):
        sim.set("contact_angle", 179)


@pytest.mark.slow
@pytest.mark.parametrize("tilt", [10.0, 35.0])
def test_droplets_at_the_top_of_the_contact_angle_range_stay_finite_and_run_downhill(tilt):
    """At 170 degrees (the range's end) on a tilted plate under rain, 150 frames at 30 fps stay
    finite and the droplets that move go down the slope."""
    import numpy as np

    from dropsim.io.scenefile import build_scene, parse_scene

    data = {"name": "beads", "simulation": {"fps": 30, "substeps": 4, "frames": 150,
                                            "capacity": 4000, "seed": 3},
            "environment": {"kill_plane": -1.0},
            "bodies": [{"name": "plate", "mesh": "builtin:plane", "scale": 0.2,
                        "rotate": [0, 0, tilt], "resolution": 64,
                        "material": {"contact_angle": 170.0, "advancing_angle": 170.0,
                                     "receding_angle": 160.0, "mu_kinetic": 0.02}}],
            "emitters": [{"type": "rain", "intensity": 60.0, "height": 0.15,
                          "size": [0.15, 0.15]}]}
    spec = parse_scene(data, None, name="beads")
    sc = build_scene(spec)
    for f in sc.run_frames(150, spec.dt, spec.substeps):
        sc.check_finite(f)
    d = sc.droplets()
    on = (d["phase"] == 1) & (d["mass"] > 1e-7)
    assert on.sum() > 20
    v = d["world_velocity"][on]
    moving = np.linalg.norm(v, axis=1) > 1e-3
    if moving.any():
        assert (v[moving][:, 1] <= 1e-6).mean() > 0.9        # downhill: y falls


def test_keyframes_that_turn_180_degrees_or_more_are_refused_and_less_is_taken_as_written():
    import math

    import numpy as np
    from scipy.spatial.transform import Rotation

    from dropsim.geometry.transforms import Keyframes
    from dropsim.io.scenefile import SceneError, parse_scene

    for turn in (180.0, 181.0, 360.0, -200.0):
        with pytest.raises(ValueError, match="must be under 180 degrees"):
            Keyframes([0, 1], [[0, 0, 0]] * 2, [[0, 0, 0], [0, turn, 0]])
        with pytest.raises(SceneError, match=r"keyframes\[0\] to \[1\]: rotate\[1\]"):
            parse_scene({"bodies": [{"name": "p", "mesh": "builtin:plane", "resolution": 16,
                                     "keyframes": [{"time": 0, "rotate": [0, 0, 0]},
                                                   {"time": 1, "rotate": [0, turn, 0]}]}]})
    for turn in (179.0, -179.0, 90.0):
        k = Keyframes([0, 1], [[0, 0, 0]] * 2, [[0, 0, 0], [0, turn, 0]])
        yaw = Rotation.from_matrix(k(0.5)[:3, :3]).as_euler("xyz", degrees=True)[1]
        assert math.isclose(yaw, turn / 2, abs_tol=1e-6), (turn, yaw)
    # a full turn written as keys under 180 degrees apart turns all the way
    k = Keyframes([0, 1, 2, 3, 4], [[0, 0, 0]] * 5, [[0, a, 0] for a in (0, 90, 180, 270, 360)])
    R = [k(t)[:3, :3] for t in (0.5, 1.5, 2.5, 3.5)]
    yaws = [math.degrees(math.atan2(r[0, 2], r[0, 0])) % 360 for r in R]
    np.testing.assert_allclose(yaws, [45, 135, 225, 315], atol=1e-6)


def test_any_sweep_file_plans_or_is_refused_with_a_message(tmp_path):
    """Hypothesis over sweep files: any table of scene/mode/set/variants (hostile values
    included) gives variants or a SweepError/SceneError, never another exception."""
    import tomli_w
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from dropsim import sweep as S
    from dropsim.io.scenefile import SceneError

    scene_file(tmp_path, SWEEP_SCENE, "s.toml")
    scalars = (st.booleans() | st.integers(-10 ** 30, 10 ** 30) | st.floats(allow_nan=False)
               | st.text(max_size=12))
    values = st.recursive(scalars, lambda v: st.lists(v, max_size=3)
                          | st.dictionaries(st.text(max_size=6), v, max_size=3), max_leaves=6)
    keys = st.sampled_from(["emitters.0.intensity", "environment.wind", "simulation.frames",
                            "bodies.0.material.mu_kinetic", "bodies.0.name", "emitters.9.x",
                            "../x", "a..b", "", "bodies.0"]) | st.text(max_size=12)
    table = st.fixed_dictionaries({}, optional={
        "scene": st.sampled_from(["s.toml", "missing.toml", "../s.toml", ""]) | values,
        "mode": st.sampled_from(["product", "zip"]) | values,
        "set": st.dictionaries(keys, st.lists(values, max_size=3) | values, max_size=3),
        "variants": st.lists(st.dictionaries(keys, values, max_size=2), max_size=3) | values,
        "extra": values})

    @settings(max_examples=150, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(t=table)
    def check(t):
        p = tmp_path / "sweep.toml"
        try:
            p.write_text(tomli_w.dumps(t))
        except (TypeError, ValueError):
            return
        try:
            _, _, variants = S.plan_file(p)
        except (S.SweepError, SceneError) as exc:
            assert str(exc) and "Traceback" not in str(exc)
            return
        assert variants and all(S.VARIANT_NAME.match(v.name) for v in variants)
    check()


def test_a_host_that_is_not_an_address_here_is_one_line(tmp_path):
    line = error_of("view", "--builtin", "facet", "--resolution", "32", "--host", "not a host!!",
                    "-o", tmp_path / "v")
    assert "cannot listen on not a host!!" in line and "internal error" not in line


def test_render_says_when_a_runs_mesh_copy_is_damaged(lit):
    obj = lit / "plate.obj"
    assert obj.exists()
    code, out = cli("render", lit, "--size", "64x48", "--no-video")
    assert code == 0 and "warning" not in out, out
    obj.write_text("v 0 0 0\nf 1 2 3\ngarbage\n")
    code, out = cli("render", lit, "--size", "64x48", "--no-video")
    assert code == 0, out
    assert "warning:" in out and "plate.obj" in flat(out) and "scene's mesh" in flat(out), out


def test_the_viewers_saves_are_capped(tmp_path, monkeypatch):
    from dropsim.viewer import session
    from dropsim.viewer.session import CommandError, LiveSim
    from test_viewer import plane_spec

    monkeypatch.setattr(session, "MAX_SAVES", 3)
    sim = LiveSim(plane_spec(), resolution=32, out_dir=tmp_path / "saves")
    names = [sim.save_scene() for _ in range(3)]
    assert len(set(names)) == 3
    with pytest.raises(CommandError, match="saved 3 files, the most one session may"):
        sim.save_maps()
    monkeypatch.setattr(session, "MAX_SAVES", 100)
    monkeypatch.setattr(session, "MAX_SAVE_BYTES", 10)
    with pytest.raises(CommandError, match="the most one session may"):
        sim.save_scene()
    assert len(list((tmp_path / "saves").iterdir())) == 3


@pytest.mark.slow
def test_warnings_in_workers_print_as_warning_lines(tmp_path):
    windy = SWEEP_SCENE + "[environment]\nwind = [6.0, 0.0, 0.0]\n"
    s = scene_file(tmp_path, windy.replace("height = 0.2", "height = 0.6"), "s.toml")
    code, out = cli("sweep", s, "--set", "emitters.0.intensity=5", "--workers", "1",
                    "--no-sheet", "-o", tmp_path / "o")
    assert code == 0, out
    text = flat(out)
    assert "warning: 0000-intensity=5:" in text and "aim" in text, out
    assert "AimWarning" not in out and ".py:" not in out        # not a raw Python warning
    rec = json.loads((tmp_path / "o" / "sweep.json").read_text())
    assert rec["variants"][0]["warnings"]
