"""The run folder's layout: records appended with an index, checkpoints, resume byte for byte
from any checkpoint (a kill, Ctrl-C, SIGTERM), folders of the previous layout, and runs of
100,000 frames opened without reading what is not needed."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dropsim.base.safety import FileProblem
from dropsim.io import layout
from dropsim.io.records import FrameRecords, RecordWriter
from dropsim.io.run import read_manifest, read_records, run_to_folder
from dropsim.io.scenefile import SceneError, load_scene

SCENE = """
name = "drip"
[simulation]
fps = 30
substeps = 4
frames = {frames}
seed = 5
capacity = 3000
[simulation.surface]
trail_subdivision = 1
[[bodies]]
mesh = "builtin:plane"
name = "plate"
resolution = 64
rotate = [60, 0, 0]
[[emitters]]
type = "condensation"
body = "plate"
count = 60
median_diameter = 0.004
[[emitters]]
type = "source"
body = "plate"
uv = [0.5, 0.8]
mass_rate = 0.0004
droplet_mass = 0.00002
[outputs]
checkpoint_frames = {every}
ply = true
"""


def scene(tmp_path, frames=9, every=3, name="drip.toml"):
    p = tmp_path / name
    p.write_text(SCENE.format(frames=frames, every=every))
    return p


def outputs(run: Path) -> dict:
    """Every byte a run wrote that is a result (not the timing in the manifest)."""
    out = {}
    for f in sorted(run.iterdir()):
        if f.name not in (layout.MANIFEST, layout.STATE, layout.SUMMARY, layout.MARKER) \
                and f.is_file() and not f.name.startswith("."):
            out[f.name] = f.read_bytes()
    return out


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("full")
    run_to_folder(load_scene(scene(tmp)), tmp / "run")
    return tmp / "run"


def test_records_and_index_give_each_frame(full):
    man = read_manifest(full)
    assert man["records"] == "frames.jsonl" and man["frames"] == 9 and "per_frame" not in man
    recs = read_records(full, man)
    allr = list(recs)
    assert [r["frame"] for r in allr] == list(range(1, 10))
    for n in (1, 5, 9):
        assert recs.frame(n) == allr[n - 1]
    assert recs.last() == allr[-1]
    assert (full / "frames.idx").stat().st_size == 8 * 9
    offs = np.frombuffer((full / "frames.idx").read_bytes(), "<u8")
    lines = (full / "frames.jsonl").read_bytes().splitlines(keepends=True)
    assert list(offs) == list(np.cumsum([0] + [len(x) for x in lines[:-1]]))
    for bad in (0, 10, True, 2.0):
        with pytest.raises(IndexError):
            recs.frame(bad)
    b = allr[-1]["mass_budget"]
    assert abs(b["total"] - b["added"]) <= 1e-9 * b["added"]
    # the manifest is a header: its size does not grow with the frames
    assert len((full / "manifest.json").read_bytes()) < 6000


def test_a_damaged_index_or_record_is_named(full, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(full, run)
    man = read_manifest(run)
    idx = bytearray((run / "frames.idx").read_bytes())
    idx[8 * 4: 8 * 5] = np.uint64(10 ** 9).tobytes()
    (run / "frames.idx").write_bytes(bytes(idx))
    with pytest.raises(FileProblem, match="frame 5's record is at byte"):
        read_records(run, man).frame(5)
    (run / "frames.idx").write_bytes(bytes(idx[:16]))
    with pytest.raises(FileProblem, match="indexes 2 frames, the manifest says 9"):
        read_records(run, man)
    shutil.copy(full / "frames.idx", run / "frames.idx")
    text = (run / "frames.jsonl").read_bytes().replace(b'{"frame":3,', b'{"frame":7,')
    (run / "frames.jsonl").write_bytes(text)
    with pytest.raises(FileProblem, match="not frame 3's"):
        read_records(run, man).frame(3)
    from dropsim.io.info import inspect

    _, problems = inspect(run)
    assert any("not frame 3's" in p for p in problems), problems


KILL = """
import os, sys
from pathlib import Path
from dropsim.io.run import run_to_folder
from dropsim.io.scenefile import load_scene

def on_file(frame, path):
    if frame == int(sys.argv[3]) and path.name.startswith("plate_normal"):
        os._exit(3)

run_to_folder(load_scene(Path(sys.argv[1])), Path(sys.argv[2]), on_file=on_file)
"""


@pytest.mark.slow
@pytest.mark.parametrize("kill_at, every", [(8, 3), (2, 3), (5, 1), (9, 100)])
def test_resume_from_the_last_checkpoint_is_byte_for_byte_the_full_run(full, tmp_path, kill_at,
                                                                       every):
    s = scene(tmp_path, every=every)
    cut = tmp_path / "cut"
    r = subprocess.run([sys.executable, "-c", KILL, str(s), str(cut), str(kill_at)],
                       capture_output=True, text=True)
    assert r.returncode == 3, r.stderr
    man = read_manifest(cut)
    ckpt = man["checkpoint"]
    assert man["frames"] == kill_at - 1
    assert ckpt == (0 if every >= kill_at else (kill_at - 1) // every * every)
    # the records hold what the manifest says; the state is the checkpoint
    assert len(read_records(cut, man)) == kill_at - 1
    sc, man2 = run_to_folder(load_scene(s), cut, resume=True)
    assert man2["frames"] == 9 and man2["checkpoint"] == 9
    a, b = outputs(full), outputs(cut)
    assert sorted(a) == sorted(b)
    for name in a:
        assert a[name] == b[name], name


KILL_AFTER_STATE = """
import os, sys
from pathlib import Path
from dropsim.io import run
from dropsim.io.scenefile import load_scene

real = run.save_state

def save_then_die(path, scene, painters, frame, *a, **k):
    real(path, scene, painters, frame, *a, **k)
    if frame == int(sys.argv[3]):
        os._exit(3)              # the state is written, the manifest does not name it yet

run.save_state = save_then_die
run.run_to_folder(load_scene(Path(sys.argv[1])), Path(sys.argv[2]))
"""


@pytest.mark.slow
@pytest.mark.parametrize("frame", [6, 9])
def test_a_kill_between_the_checkpoint_and_the_manifest_resumes_right(full, tmp_path, frame):
    """The state may be a checkpoint ahead of what the manifest says (killed in between): a
    resume goes on from the state (at the last frame: nothing to run, the manifest is put
    right), with the full run's result."""
    s = scene(tmp_path, every=3)
    cut = tmp_path / "cut"
    r = subprocess.run([sys.executable, "-c", KILL_AFTER_STATE, str(s), str(cut), str(frame)],
                       capture_output=True, text=True)
    assert r.returncode == 3, r.stderr
    assert read_manifest(cut)["frames"] == frame        # counted before the checkpoint
    _, man = run_to_folder(load_scene(s), cut, resume=True)
    assert man["frames"] == 9 and man["checkpoint"] == 9
    assert read_manifest(cut)["frames"] == 9
    assert outputs(full) == outputs(cut)


def test_resume_of_a_finished_run_changes_nothing_and_a_longer_one_goes_on(full, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(full, run)
    before = outputs(run)
    _, man = run_to_folder(load_scene(scene(tmp_path)), run, resume=True)
    assert man.get("unchanged") and outputs(run) == before
    _, man = run_to_folder(load_scene(scene(tmp_path, frames=12)), run, resume=True)
    assert man["frames"] == 12 and len(read_records(run, man)) == 12
    # changing only the checkpoint cadence is still the same scene
    _, man = run_to_folder(load_scene(scene(tmp_path, frames=13, every=7)), run, resume=True)
    assert man["frames"] == 13


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_and_sigterm_stop_after_a_whole_frame_with_a_checkpoint(tmp_path, sig):
    # (60 frames: long enough that the signal, sent after the first, lands in the run)
    s = scene(tmp_path, frames=60, every=1000)
    ref = tmp_path / "ref"
    run_to_folder(load_scene(scene(tmp_path, frames=60, every=1000, name="ref.toml")), ref)
    cut = tmp_path / "cut"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen([sys.executable, "-m", "dropsim", "simulate", str(s), "-o", str(cut)],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:          # wait for the first whole frame
        m = cut / "manifest.json"
        try:
            if m.exists() and json.loads(m.read_text()).get("frames", 0) >= 1:
                break
        except ValueError:
            pass
        time.sleep(0.05)
    p.send_signal(sig)
    text, _ = p.communicate(timeout=120)
    if p.returncode == 0 or (p.returncode == -sig and read_manifest(cut)["frames"] == 60):
        pytest.skip("the run ended before the signal")   # (or as the interpreter exited)
    assert p.returncode == 130, text
    assert "stopped by" in text and "--resume" in text and "Traceback" not in text
    man = read_manifest(cut)
    assert man["checkpoint"] == man["frames"] >= 1
    r = subprocess.run([sys.executable, "-m", "dropsim", "simulate", str(s), "-o", str(cut),
                        "--resume"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    a, b = outputs(ref), outputs(cut)
    assert a == b


def test_checkpoint_settings_are_validated(tmp_path):
    for bad, key in (("-1", "checkpoint_frames"), ("2.5", "checkpoint_frames"),
                     ('"often"', "checkpoint_seconds"), ("1e9", "checkpoint_seconds"),
                     ("true", "checkpoint_frames")):
        text = SCENE.format(frames=2, every=bad if key == "checkpoint_frames" else 3)
        if key == "checkpoint_seconds":
            text += f"checkpoint_seconds = {bad}\n"
        p = tmp_path / "s.toml"
        p.write_text(text)
        with pytest.raises(SceneError, match=f"outputs.{key}"):
            load_scene(p)


def to_version_1(run: Path):
    """Rewrite a run folder as dropsim 0.1.0 wrote it: records in the manifest and in the
    state, no frames.jsonl, no stroke state."""
    man = json.loads((run / "manifest.json").read_text())
    recs = list(read_records(run, man))
    for k in ("records", "records_index", "checkpoint"):
        man.pop(k)
    man["version"] = 1
    man["per_frame"] = recs
    (run / "manifest.json").write_text(json.dumps(man))
    (run / "frames.jsonl").unlink()
    (run / "frames.idx").unlink()
    with np.load(run / "state.npz") as z:
        arrays = {("ext" if k == "pool.attract" else k): z[k] for k in z.files
                  if not k.startswith("strokes.")}
    meta = json.loads(str(arrays.pop("__meta__")))
    meta.pop("records_bytes")
    meta["records"] = recs[: meta["frame"]]
    with open(run / "state.npz", "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)


def test_a_run_of_the_previous_layout_opens_and_resumes(full, tmp_path):
    from dropsim.io.info import inspect

    run = tmp_path / "old"
    run_to_folder(load_scene(scene(tmp_path, frames=6)), run)
    to_version_1(run)
    summary, problems = inspect(run)
    assert problems == [] and summary["frames"] == 6
    recs = read_records(run, read_manifest(run))
    assert recs.legacy and len(recs) == 6 and recs.last()["frame"] == 6
    _, man = run_to_folder(load_scene(scene(tmp_path, frames=9)), run, resume=True)
    assert man["frames"] == 9 and "per_frame" not in man
    recs = list(read_records(run, read_manifest(run)))
    assert [r["frame"] for r in recs] == list(range(1, 10))
    full_recs = list(read_records(full, read_manifest(full)))
    assert recs[:6] == full_recs[:6]         # the records came over unchanged
    # maps of the resumed frames match, but for the wetness strokes of frame 7 (0.1.0 kept no
    # stroke state): the mass budgets are those of the full run
    assert [r["mass_budget"] for r in recs] == [r["mass_budget"] for r in full_recs]
    assert inspect(run)[1] == []


def synthetic_long_run(full, tmp_path, n=100_000):
    """A copy of a real run whose records say it has n frames (frame n's files are frame
    9's), its checkpoint at frame n."""
    run = tmp_path / "long"
    shutil.copytree(full, run)
    recs = list(read_records(full, read_manifest(full)))
    (run / "frames.jsonl").unlink()
    (run / "frames.idx").unlink()
    last = recs[-1]
    with RecordWriter(run) as w:
        for f in range(1, n + 1):
            r = dict(recs[(f - 1) % len(recs)])
            r["frame"] = f
            if f == n:
                r = dict(last, frame=n, files=[x.replace(".0009.", f".{n:04d}.")
                                               for x in last["files"]])
            w.append(r)
        size = w.bytes
    for x in last["files"]:
        shutil.copy(run / x, run / x.replace(".0009.", f".{n:04d}."))
    man = json.loads((run / "manifest.json").read_text())
    man.update(frames=n, checkpoint=n, frames_planned=n)
    man["scene_data"]["simulation"]["frames"] = n
    (run / "manifest.json").write_text(json.dumps(man))
    with np.load(run / "state.npz") as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("__meta__")))
    meta.update(frame=n, records_bytes=size)
    with open(run / "state.npz", "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)
    return run


@pytest.mark.slow
def test_100000_frames_open_without_reading_every_record(full, tmp_path, monkeypatch):
    from dropsim.io import info
    from dropsim.io.info import inspect

    monkeypatch.setattr(info, "RECORDS_CHECKED", 40)   # each checked record's files are decoded
    RECORDS_CHECKED = 40
    n = 100_000
    run = synthetic_long_run(full, tmp_path, n)
    assert (run / "manifest.json").stat().st_size < 6000
    lines = []
    real_line = FrameRecords._line

    def counting(self, k):
        lines.append(k)
        return real_line(self, k)

    def no_iteration(self):
        raise AssertionError("every record was read")

    monkeypatch.setattr(FrameRecords, "_line", counting)
    monkeypatch.setattr(FrameRecords, "__iter__", no_iteration)
    # info: the header, both ends of the records, the last frame's files
    summary, problems = inspect(run)
    assert summary["frames"] == n and "frames_checked" in summary
    assert len(lines) == 2 * RECORDS_CHECKED
    assert problems == [], problems[:5]
    # one frame's record, found through the index
    lines.clear()
    assert read_records(run, read_manifest(run)).frame(n)["frame"] == n and lines == [n]
    # resume: the checkpoint's byte count cuts the records, nothing is read back
    lines.clear()
    spec = load_scene(scene(tmp_path, frames=n + 1))
    _, man = run_to_folder(spec, run, resume=True, frames=n + 1)
    assert man["frames"] == n + 1 and lines == []
    assert read_records(run, read_manifest(run)).frame(n + 1)["frame"] == n + 1


@pytest.mark.slow
def test_render_reads_only_the_header_of_a_long_run(full, tmp_path, monkeypatch):
    pytest.importorskip("moderngl")
    from dropsim.render.gl import RenderError
    from dropsim.render.video import render_frame

    run = synthetic_long_run(full, tmp_path, 100_000)
    monkeypatch.setattr(FrameRecords, "__init__", lambda *a, **k: (_ for _ in ()).throw(
        AssertionError("render read the records")))
    try:
        img = render_frame(run, 100_000, size=(64, 48))
    except RenderError as exc:
        pytest.skip(f"no OpenGL here: {exc}")
    assert img.shape == (48, 64, 3) and img.std() > 0
    with pytest.raises(RenderError, match="frames 1-100000"):
        render_frame(run, 100_001, size=(64, 48))


def test_records_writer_refuses_what_is_not_a_regular_file(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "frames.jsonl").mkdir()
    with pytest.raises(FileProblem, match="not a regular file"):
        RecordWriter(tmp_path / "a")
    (tmp_path / "b").mkdir()
    with RecordWriter(tmp_path / "b") as w:
        with pytest.raises(ValueError, match="record of frame 3 after frame 0"):
            w.append({"frame": 3})
        with pytest.raises(ValueError):
            w.append({"frame": 1, "x": float("nan")})
    with pytest.raises(FileProblem, match="shorter than the checkpoint"):
        RecordWriter(tmp_path / "b", frames=5, records_bytes=100)


def test_frames_written_in_their_own_thread_are_the_frames_written_in_turn(full, tmp_path):
    """The writer thread (the default) and writing each frame at once (as with an ``on_file``
    callback) give the same bytes: maps, air droplets, PLY, records and the mesh files."""
    seen = []
    run_to_folder(load_scene(scene(tmp_path)), tmp_path / "in-turn",
                  on_file=lambda f, path: seen.append((f, path.name)))
    assert outputs(tmp_path / "in-turn") == outputs(full)
    assert [f for f, _ in seen] == sorted(f for f, _ in seen) and seen[-1][0] == 9


@pytest.mark.parametrize("fail_at", [1, 4, 9])
def test_a_write_that_fails_in_the_writer_thread_stops_the_run_and_resume_completes_it(
        full, tmp_path, monkeypatch, fail_at):
    """A disk error while the writer thread writes frame k: the run stops with one message
    naming frames 1..k-1 as complete, the manifest counts exactly those, and --resume gives
    the run that never failed, byte for byte."""
    import errno

    from dropsim.io import run as run_mod
    from dropsim.io.run import RunError

    real = run_mod.write_frame

    def failing(out, fo, writers, on_file=None):
        if fo.frame == fail_at:
            raise OSError(errno.ENOSPC, "No space left on device", str(out / "x.png"))
        return real(out, fo, writers, on_file)

    monkeypatch.setattr(run_mod, "write_frame", failing)
    out = tmp_path / "run"
    with pytest.raises(RunError) as e:
        run_to_folder(load_scene(scene(tmp_path)), out)
    assert f"Frames 1-{fail_at - 1} are complete" in str(e.value)
    assert "No space left" in str(e.value) and "--resume" in str(e.value)
    man = read_manifest(out)
    assert man["frames"] == fail_at - 1
    assert [r["frame"] for r in read_records(out, man)] == list(range(1, fail_at))
    monkeypatch.setattr(run_mod, "write_frame", real)
    run_to_folder(load_scene(scene(tmp_path)), out, resume=True)
    assert outputs(out) == outputs(full)


def test_progress_comes_after_each_frame_is_written_in_order(tmp_path):
    """``progress(f)`` (what ``--preview`` renders from) is called once a frame, in order,
    only once frame f's files and record are written, all before the run returns."""
    out = tmp_path / "run"
    calls = []

    def progress(f, total, counts):
        names = layout.map_files("plate", f)
        assert all((out / n).exists() for n in names.values()), f
        assert read_manifest(out)["frames"] >= f
        calls.append((f, total, counts["surface"] >= 0))

    run_to_folder(load_scene(scene(tmp_path)), out, progress=progress)
    assert calls == [(f, 9, True) for f in range(1, 10)]


@pytest.mark.slow
def test_maps_painted_while_the_next_frame_is_simulated_are_the_maps_painted_in_turn(
        full, tmp_path, monkeypatch):
    """With two threads a frame's maps are painted from its snapshot in a thread of their own
    while the scene steps the next frame; with one, every frame is stepped and painted in
    turn. Both give the same bytes (maps, air droplets, PLY, records, mesh files) and the same
    checkpoint, and with two threads the frames between checkpoints were painted in the
    background."""
    import threading

    from dropsim.base.threads import set_threads, threads
    from dropsim.maps.painter import PaintAhead, Painter

    where = []
    real = Painter.paint

    def spy(self, *a, **k):
        where.append(threading.current_thread().name.startswith("dropsim-maps"))
        return real(self, *a, **k)

    monkeypatch.setattr(Painter, "paint", spy)
    monkeypatch.setattr(PaintAhead, "TRIAL", 0)    # (no trial of the two ways: always ahead)
    before = threads()
    runs = {}
    try:
        for n in (1, 2):
            set_threads(n)
            where.clear()
            runs[n] = tmp_path / f"threads-{n}"
            run_to_folder(load_scene(scene(tmp_path)), runs[n])
            # checkpoints every 3 frames: 1 (the first), 3, 6, 9 are painted at once
            assert where == ([False] * 9 if n == 1 else
                             [False, True, False, True, True, False, True, True, False]), n
    finally:
        set_threads(before)
    assert outputs(runs[1]) == outputs(runs[2]) == outputs(full)
    with np.load(runs[1] / layout.STATE) as a, np.load(runs[2] / layout.STATE) as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            if k != "__meta__":
                assert np.array_equal(a[k], b[k]), k
