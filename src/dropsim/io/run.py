"""Running a scene spec into an output folder: per-frame outputs, records, checkpoints, resume.

The folder's files are named in :mod:`dropsim.io.layout`; a frame's files are made by the
writers of :mod:`dropsim.io.writers`, in a thread of their own while the next frame is
simulated (:class:`_Writer`). Per frame: the outputs, then one line appended to
``frames.jsonl`` (and its offset to ``frames.idx``), then ``manifest.json`` (the run's header
and the count of whole frames, a constant size) is replaced. So a frame costs the same at
frame 10 and at frame 100,000.

The state (``state.npz``) is checkpointed every ``outputs.checkpoint_frames`` frames or
``outputs.checkpoint_seconds`` of wall time, whichever comes first, at the end of the run, and
when the run is stopped with Ctrl-C (SIGINT) or SIGTERM (the frame under way is finished
first; a second Ctrl-C stops at once). ``resume=True`` loads the last checkpoint, cuts the
records back to it and computes the frames after it again: the result is byte for byte that of
a run that was never stopped. Run folders of dropsim 0.1.0 (records in the manifest) are read
and resumed too.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import hashlib
import json
import platform
import signal
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from ..base.files import write_json
from ..base.safety import FileProblem, FolderLock, inside, read_json
from ..version import __version__
from . import layout
from .layout import MARKER
from .records import FrameRecords, RecordWriter, convert_legacy
from .state import load_state, save_state
from .writers import FrameOutput, write_frame, write_meshes, write_ply, writers_for

__all__ = ["run_to_folder", "RunError", "RunWarning", "RunInterrupted", "write_ply",
           "write_usd_points", "read_manifest", "read_records", "frames_done", "listed_files", "scene_hash",
           "run_summary", "air_droplets", "MARKER"]


class RunError(ValueError):
    """An output folder that cannot be used as asked (not empty, nothing to resume, ...)."""


class RunWarning(UserWarning):
    """Something about a run folder the user should know (files kept on --overwrite)."""


def _versions():
    import warp

    return {"dropsim": __version__, "warp": warp.config.version, "numpy": np.__version__,
            "python": platform.python_version()}


def write_usd_points(path, frames, fps, bodies=(), frame_dt=None):
    """The run's USD stage: air droplets as a point cache (and bodies with their maps); see
    :mod:`dropsim.io.usd`."""
    from .usd import UsdMissing, write_usd

    try:
        return write_usd(path, frames, fps, bodies, frame_dt)
    except UsdMissing as exc:
        raise RunError(str(exc)) from None


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C or SIGTERM after a whole frame, with its state checkpointed."""


def air_droplets(scene, snapshot=None):
    """(points (n, 3) world m, radii (n,) m of the free sphere, ids (n,)) of the scene's air
    droplets, float32 / int32: what every frame's ``air.NNNN.npz`` holds."""
    return (snapshot or scene.snapshot()).air_droplets(scene.water.density)


# ---------------------------------------------------------------------- the run folder
#: settings of a scene that a resumed run may change (they change no result)
_NOT_SCENE = (("simulation", "frames"), ("outputs", "checkpoint_frames"),
              ("outputs", "checkpoint_seconds"))


def scene_hash(spec) -> str:
    """SHA-256 of the scene's data without ``simulation.frames`` (a run may be extended)."""
    raw = copy.deepcopy(spec.raw)
    for table, key in _NOT_SCENE:
        if isinstance(raw.get(table), dict):
            raw[table].pop(key, None)
    text = json.dumps(raw, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def read_manifest(out: Path):
    """The manifest of a run folder, checked to be one; None when the folder has none."""
    p = out / layout.MANIFEST
    if not p.exists():
        return None
    man = read_json(p, "run manifest")
    if not isinstance(man, dict) or man.get("format") != "dropsim-run":
        raise RunError(f"{p}: not a dropsim run manifest")
    if "records" in man:
        if man["records"] != layout.RECORDS or man.get("records_index") != layout.INDEX:
            raise RunError(f"{p}: records must be in {layout.RECORDS} and {layout.INDEX}; the "
                           "manifest is damaged")
        return man
    per = man.get("per_frame", [])                     # dropsim 0.1.0: records in the manifest
    if not isinstance(per, list) or not all(isinstance(r, dict) for r in per):
        raise RunError(f"{p}: per_frame must be a list of frame records; the manifest is "
                       "damaged")
    return man


def frames_done(man) -> int:
    """Whole frames of a run folder whose manifest is ``man`` (0.1.0's and this layout's)."""
    if "records" not in man:
        return len(man.get("per_frame", []))
    n = man.get("frames", 0)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise RunError(f"manifest: frames={n!r} is not a count of frames; the manifest is damaged")
    return n


def read_records(out: Path, man) -> FrameRecords:
    """The frame records of a run folder whose manifest is ``man`` (see
    :class:`dropsim.io.records.FrameRecords`: frame n, the last one, or all of them in order)."""
    return FrameRecords(out, man)


def listed_files(out: Path, man) -> list[Path]:
    """Every file a manifest lists, each checked to lie inside the run folder."""
    out_files = []
    if not man:
        return out_files
    try:
        records = read_records(out, man)
    except FileProblem:
        records = []             # the records are damaged: the file patterns still find ours
    for r in records:
        files = r.get("files", [])
        if not isinstance(files, list):
            raise RunError(f"{out / layout.MANIFEST}: frame {r.get('frame')!r}: files must be "
                           "a list; the manifest is damaged")
        out_files += [inside(out, f, "manifest entry") for f in files]
    return out_files


def _marker(out: Path):
    p = out / MARKER
    if not p.exists():
        return None
    try:
        m = read_json(p, "run folder marker")
    except FileProblem:
        return {}
    return m if isinstance(m, dict) else {}


def _owned(out: Path, man, marker) -> set[Path]:
    """Files of ``out`` that dropsim wrote: the manifest's, the fixed names, per-frame files of
    the bodies the folder's marker names, temporary files, preview and render frames."""
    owned = {f for f in listed_files(out, man) if f.parent == out and (
        layout.FRAME_FILE.match(f.name) or layout.AIR_FILE.match(f.name))}
    bodies = set((marker or {}).get("bodies", []) if isinstance(marker, dict) else [])
    bodies |= {b.get("name") for b in (man or {}).get("bodies", []) if isinstance(b, dict)}
    for f in out.iterdir():
        m = layout.FRAME_FILE.match(f.name) or layout.MESH_FILE.match(f.name)
        if f.name in layout.FIXED or layout.AIR_FILE.match(f.name) or (m and m["body"] in bodies) or (
                f.name.startswith(".") and f.name.endswith(".part")):
            owned.add(f)
    for sub in layout.RENDER_DIRS:
        d = out / sub
        if d.is_dir() and not d.is_symlink():
            owned |= {f for f in d.iterdir() if layout.RENDER_FILE.match(f.name) or
                      f.name == layout.RENDER_MARKER or (
                f.name.startswith(".") and ".tmp" in f.name)}
    return {f for f in owned if f.is_symlink() or f.is_file()}


def _foreign(out: Path, owned) -> list[str]:
    keep = []
    for f in sorted(out.rglob("*")):
        if f.name == FolderLock.NAME or f in owned or (f.is_dir() and not f.is_symlink()):
            continue
        keep.append(str(f.relative_to(out)))
    return keep


def _open_folder(out: Path, spec, overwrite: bool, resume: bool):
    """Make or check the run folder and lock it; returns (lock, manifest or None)."""
    if overwrite and resume:
        raise RunError("give --overwrite (start over) or --resume (continue), not both")
    if out.exists() and not out.is_dir():
        raise RunError(f"{out}: exists and is not a folder; choose another output folder (-o)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"{out}: cannot make the output folder ({exc.strerror or exc}); check "
                       "the parent folder's permissions or choose another -o") from None
    lock = FolderLock(out).acquire()
    try:
        entries = [f for f in out.iterdir() if f.name not in (FolderLock.NAME, MARKER)]
        man = None
        if entries:
            marker = _marker(out)
            try:
                man = read_manifest(out)
            except (RunError, FileProblem):
                if resume or marker is None:
                    raise
                man = None        # a damaged manifest in our own folder: overwrite may go on
            if not (overwrite or resume):
                raise RunError(f"{out} is not empty; pass --overwrite to replace the run in it "
                               "or --resume to continue an interrupted run")
            owned = _owned(out, man, marker) if overwrite and (
                marker is not None or man is not None) else set()
            if marker is None and man is None:
                foreign = _foreign(out, owned)
                raise RunError(f"{out}: not a dropsim run folder, and it holds files dropsim did "
                               f"not write ({', '.join(foreign[:5])}"
                               f"{', ...' if len(foreign) > 5 else ''}); refusing to "
                               f"{'overwrite' if overwrite else 'resume'} it. Choose another "
                               "output folder (-o)")
            if overwrite:
                for f in owned:
                    f.unlink(missing_ok=True)
                for sub in layout.RENDER_DIRS:
                    d = out / sub
                    if d.is_dir() and not d.is_symlink() and not any(d.iterdir()):
                        d.rmdir()
                foreign = _foreign(out, set())
                if foreign:
                    warnings.warn(f"{out}: kept {len(foreign)} files dropsim did not write "
                                  f"({', '.join(foreign[:5])}{', ...' if len(foreign) > 5 else ''})",
                                  RunWarning, stacklevel=3)
                man = None
        elif resume:
            raise RunError(f"{out}: nothing to resume (the folder is empty); run without --resume")
        if not resume:
            write_json(out / MARKER, {"format": "dropsim-run-folder", "dropsim": __version__,
                                      "bodies": [b.name for b in spec.bodies]})
        return lock, man
    except BaseException:
        lock.release()
        raise


def _check_resumable(out: Path, man, spec, sc):
    if man is None:
        raise RunError(f"{out}: nothing to resume (no manifest.json); run without --resume")
    if not (out / layout.STATE).exists():
        raise RunError(f"{out}: nothing to resume (no state.npz); run without --resume")
    diffs = []
    if man.get("scene_hash") not in (None, scene_hash(spec)):
        diffs = _differences(man.get("scene_data"), spec.raw) or ["the scene data"]
    for key, now in (("seed", spec.seed), ("capacity", spec.capacity)):
        if key in man and man[key] != now:
            diffs.append(f"{key} {man[key]!r} -> {now!r}")
    names = [b.get("name") for b in man.get("bodies", []) if isinstance(b, dict)]
    if names != [b.name for b in sc.bodies]:
        diffs.append(f"bodies {names} -> {[b.name for b in sc.bodies]}")
    if diffs:
        raise RunError(f"{out}: the run was made with another scene ({'; '.join(diffs[:6])}); "
                       "resume it with the scene it was made with, or start over with "
                       "--overwrite")


def _differences(a, b, where="", out=None, limit=6):
    """Dotted keys where two scene mappings differ (``simulation.frames`` ignored)."""
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            key = f"{where}.{k}" if where else str(k)
            if tuple(key.split(".")) in _NOT_SCENE:
                continue
            if k not in a or k not in b:
                out.append(f"{key} {'added' if k in b else 'removed'}")
            else:
                _differences(a[k], b[k], key, out, limit)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for k, (x, y) in enumerate(zip(a, b)):
            _differences(x, y, f"{where}[{k}]", out, limit)
    elif a != b:
        out.append(f"{where or 'scene'} {a!r:.40} -> {b!r:.40}")
    return out[:limit]


def run_to_folder(spec, out, *, overwrite=False, resume=False, frames=None, device=None,
                  progress=None, on_file=None):
    """Run ``spec`` writing every output to ``out``; returns (scene, manifest).

    The folder is dropsim's: it gets a marker file and, while the run lasts, a lock
    (:class:`dropsim.base.safety.FolderLock`). ``overwrite`` removes only what dropsim wrote
    there; ``resume`` checks that the scene is the one the run was made with and validates
    ``state.npz`` before loading it, then goes on from that checkpoint. Resuming a run whose
    checkpoint already has the frames asked for changes nothing (the manifest returned has
    ``"unchanged": True``).

    ``progress(frame, frames, counts)`` is called, in the calling thread, after each whole
    frame is written (the files are written in a thread of their own while the next frame is
    simulated, so the calls come up to two frames late, in order, all of them before this
    returns); ``on_file(frame, path)`` after each file is written (a
    test uses it to kill a run in the middle of a frame; with it, each frame is written at
    once, in the calling thread).
    Ctrl-C or SIGTERM (in the main thread) finish the frame under way, checkpoint and raise
    :class:`RunInterrupted`.
    """
    from ..maps.painter import Painter
    from .scenefile import build_scene

    out = Path(out)
    n_frames = frames or spec.frames
    existed = out.exists()
    lock, man = _open_folder(out, spec, overwrite, resume)
    try:
        try:
            sc = build_scene(spec, device=device)
        except BaseException:
            if not existed:        # leave no trace of a run that never started
                lock.release()
                (out / MARKER).unlink(missing_ok=True)
                with contextlib.suppress(OSError):
                    out.rmdir()
            raise
        painters = ({b.name: Painter.for_body(sc, b, spec.maps) for b in sc.bodies}
                    if spec.write_maps else {})
        start, records = 0, None
        if resume:
            _check_resumable(out, man, spec, sc)
            meta, arrays = load_state(out / layout.STATE, sc, painters)
            st = {k: v for k, v in arrays.items() if not k.startswith(("wetness.", "strokes."))}
            st["meta"] = meta
            try:
                sc.set_state(st)
            except (KeyError, TypeError, ValueError) as exc:
                raise FileProblem(f"{out / layout.STATE}: the random generators' or emitters' "
                                  f"state is damaged ({type(exc).__name__}: {exc}); start over "
                                  "with --overwrite") from None
            for name, p in painters.items():
                p.wetness = arrays[f"wetness.{name}"].copy()
                if f"strokes.{name}.id" in arrays:
                    p.set_stroke_state({k: arrays[f"strokes.{name}.{k}"]
                                        for k in p.STROKE_FIELDS})
            start = meta["frame"]
            records = meta["records"] if "records" in meta else meta["records_bytes"]
            if start >= n_frames:
                man = dict(man)
                if "records" in man and (man.get("frames") != start or
                                         man.get("checkpoint") != start):
                    # stopped between the checkpoint and the manifest naming it: say so now
                    man.update(frames=start, checkpoint=start)
                    write_json(out / layout.MANIFEST, man)
                man["unchanged"] = True
                return sc, man
            for f in out.iterdir():   # leftovers of the interrupted frame
                if f.name.startswith(".") and f.name.endswith(".part"):
                    f.unlink()
        return sc, _run(spec, sc, painters, out, n_frames, records, start, progress, on_file)
    finally:
        lock.release()


def _header(spec, sc, n_frames) -> dict:
    return {
        "format": "dropsim-run", "version": 2, "scene": spec.name, "source": spec.source,
        "scene_data": spec.raw, "scene_dir": spec.base_dir, "scene_hash": scene_hash(spec),
        "seed": spec.seed, "capacity": spec.capacity,
        "versions": _versions(), "frames_planned": n_frames, "dt": spec.dt,
        "substeps": spec.substeps, "fps": spec.fps,
        "bodies": [{"name": b.name, "resolution": b.atlas.resolution} for b in sc.bodies],
        "maps": {"normal_convention": spec.maps.normal_convention,
                 "normal_bits": spec.maps.normal_bits, "height_unit": "m",
                 "orientation": "row 0 is v = 1 (top)", "profile": spec.maps.profile},
        "outputs": {"maps": spec.write_maps, "ply": spec.write_ply, "usd": spec.write_usd},
        "records": layout.RECORDS, "records_index": layout.INDEX,
        **_engine_of(sc),
    }


def _engine_of(sc) -> dict:
    """The engine that ran the scene, and for the WebGPU engine the adapter it got."""
    engine = getattr(sc, "engine", "warp")
    if engine != "wgpu":
        return {"engine": engine, "device": str(sc.device)}
    from ..webgpu import engine as wgpu_engine

    return {"engine": engine, "adapter": wgpu_engine().name}


class _Stop:
    """SIGINT / SIGTERM while a run lasts: the first asks the frame loop to stop after the
    frame under way, a second Ctrl-C stops at once. Only in the main thread (elsewhere, as in
    a sweep's workers, the signals are not ours to take)."""

    def __init__(self):
        self.signal = None
        self._old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signum

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)


class _Checkpoints:
    """When to write the state: every ``frames`` frames or ``seconds`` of wall time."""

    def __init__(self, frames: int, seconds: float, last: int):
        self.frames, self.seconds = frames, seconds
        self.last, self.t = last, time.monotonic()

    def due(self, f: int) -> bool:
        return (self.frames > 0 and f - self.last >= self.frames) or (
            self.seconds > 0 and time.monotonic() - self.t >= self.seconds)

    def done(self, f: int):
        self.last, self.t = f, time.monotonic()


class _Writer:
    """A frame's outputs, its record and the manifest, written in a thread of their own while
    the next frame is simulated (one frame waiting at most, so at most two frames of maps are
    held), in frame order and in the order of a frame written in turn: the files, then the
    record, then the manifest. PNG's and EXR's compression and the file writes let the GIL go,
    so the writing overlaps the physics. ``threaded=False`` writes at once (for an ``on_file``
    callback, which may need the main thread). An error in the thread comes back from the next
    :meth:`put` or :meth:`wait`; leaving the block waits for the job under way and drops the
    ones not started when it is left by an exception (a frame not written is not counted: the
    manifest is its last step)."""

    def __init__(self, threaded: bool):
        import queue

        self.threaded = threaded
        self._q = queue.Queue(maxsize=1)
        self._error = None
        self._drop = False
        self._thread = None
        if threaded:
            self._thread = threading.Thread(target=self._loop, name="dropsim-writer",
                                            daemon=True)
            self._thread.start()

    def _loop(self):
        from ..base.threads import background

        background()                    # (the thread stepping the scene goes first)
        while True:
            job = self._q.get()
            try:
                if job is None:
                    return
                if self._error is None and not self._drop:
                    job()
            except BaseException as exc:          # (given to the main thread)
                self._error = exc
            finally:
                self._q.task_done()

    def _raise(self):
        if self._error is not None:
            exc, self._error = self._error, None
            raise exc

    def put(self, job):
        self._raise()
        if self._thread is None:
            job()
        else:
            self._q.put(job)

    def wait(self):
        """Until every frame handed over is written (or its error raised here)."""
        if self._thread is not None:
            self._q.join()
        self._raise()

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if self._thread is not None:
            self._drop = kind is not None
            self._q.put(None)
            self._thread.join()
            self._thread = None
        if kind is None:
            self._raise()


def _run(spec, sc, painters, out, n_frames, records, start, progress, on_file):
    from ..maps.painter import PaintAhead

    frame_dt = spec.dt * spec.substeps
    manifest = _header(spec, sc, n_frames)
    writers = writers_for({"maps": spec.write_maps, "ply": spec.write_ply})
    if spec.write_maps:                 # the mesh with the UVs the maps use, once per run
        manifest["meshes"] = write_meshes(out, sc.bodies)
    if isinstance(records, list):       # a 0.1.0 run: its records move out of the state
        rec = convert_legacy(out, records)
    else:
        rec = RecordWriter(out, start, records or 0)
    every = _Checkpoints(spec.checkpoint_frames, spec.checkpoint_seconds, start)
    t0 = time.perf_counter()
    done = [start]                      # the last frame whose manifest is written

    def checkpoint(f, snap=None):
        rec.sync()
        save_state(out / layout.STATE, sc, painters, f, rec.bytes, snap)
        manifest["checkpoint"] = f
        write_json(out / layout.MANIFEST, manifest)
        every.done(f)

    def write(f, fo, head, transforms):
        files = write_frame(out, fo, writers, on_file=None if on_file is None else
                            (lambda name: on_file(f, out / name)))
        rec.append({"frame": f, **head, "files": files, "transforms": transforms})
        manifest.update({"frames": f, "wall_s": time.perf_counter() - t0})
        # the manifest counts the frame before a checkpoint can name it: a state file is
        # never ahead of the manifest
        write_json(out / layout.MANIFEST, manifest)
        done[0] = f

    waiting = {}                        # frame: its counts, until it is written

    def report():
        for g in sorted(g for g in waiting if g <= done[0]):
            c = waiting.pop(g)
            if progress is not None:
                progress(g, n_frames, c)

    manifest.update({"frames": start, "checkpoint": start, "wall_s": 0.0})
    pending = []                        # the frame whose maps are being painted

    def emit(item, maps):
        f, snap, head, transforms = item
        fo = FrameOutput(f, maps, snap.air_droplets(sc.water.density), spec.maps,
                         {b.name: b.points(snap.time) for b in sc.bodies
                          if b.deformation is not None})
        writer.put(functools.partial(write, f, fo, head, transforms))
        waiting[f] = head["counts"]

    def flush():
        if pending:
            emit(pending.pop(), ahead.result())

    try:
        with rec, _Stop() as stop, _Writer(threaded=on_file is None) as writer, \
                PaintAhead(painters) as ahead:
            if start == 0:
                checkpoint(0)            # a run stopped before its first checkpoint resumes
            else:
                write_json(out / layout.MANIFEST, manifest)
            # frame f's maps are painted (from its snapshot) while frame f + 1 is simulated,
            # and written while f + 2 is: the physics, the maps and the files side by side
            for f in sc.run_frames(n_frames, spec.dt, spec.substeps, start):
                snap = sc.snapshot()
                try:
                    sc.check_finite(f, snap)
                except ValueError as exc:
                    flush()
                    writer.wait()
                    raise RunError(f"{exc}. Frames 1-{done[0]} in {out} are kept") from None
                c, mb = snap.counts(), snap.mass_budget(sc.added_mass)
                item = (f, snap, {"time": sc.time, "counts": c, "mass_budget": mb},
                        {b.name: [float(x) for x in b.matrix(sc.time).reshape(-1)]  # world
                         for b in sc.bodies})                           # from object, by rows
                flush()
                # (the painters' own arrays when written at once; copies for the thread)
                saving = every.due(f) or f == n_frames
                if saving or stop.signal is not None:
                    # a frame the run may end on is painted now: its state is saved before
                    # the scene steps on
                    emit(item, ahead.paint(snap, frame_dt, copy=writer.threaded))
                else:
                    ahead.start(snap, frame_dt, copy=writer.threaded)
                    pending.append(item)
                if saving:
                    writer.wait()
                    checkpoint(f, snap)
                report()
                if stop.signal is not None and not pending:     # came in by this frame
                    writer.wait()
                    report()
                    if manifest["checkpoint"] != f:
                        checkpoint(f, snap)
                    name = "Ctrl-C" if stop.signal == signal.SIGINT else "SIGTERM"
                    raise RunInterrupted(f"{out}: stopped by {name} after frame {f}; the state "
                                         "is saved: continue with --resume")
            flush()
            writer.wait()
            report()
        if spec.write_usd:
            data = []
            for f in range(1, n_frames + 1):
                with np.load(inside(out, layout.air_file(f)), allow_pickle=False) as z:
                    data.append((z["points"], z["radii"], z["ids"]))
            bodies = [(b.name, b.atlas, b.matrix, b.points if b.deformation is not None else
                       None) for b in sc.bodies] if spec.write_maps else []
            write_usd_points(out / layout.USD, data, spec.fps, bodies, frame_dt)
            manifest["usd"] = layout.USD
            write_json(out / layout.MANIFEST, manifest)
    except OSError as exc:
        where = exc.filename or out
        raise RunError(f"{where}: cannot write ({exc.strerror or exc}); free disk space or fix "
                       f"the folder's permissions. Frames 1-{done[0]} are complete; continue "
                       "with --resume") from None
    return manifest


def run_summary(spec, sc, manifest) -> dict:
    """The summary of a finished run (``summary.json``): totals and the last frame's mass
    budget and counts; the per-frame rows are the run's records (``frames.jsonl``)."""
    snap = sc.snapshot()
    mb, c = snap.mass_budget(sc.added_mass), snap.counts()
    wall = manifest.get("wall_s", 0.0)
    steps = sc.steps
    return {
        "scene": spec.name, "source": spec.source, "description": spec.description,
        "seed": spec.seed, "frames": manifest.get("frames", 0), "dt": spec.dt,
        "substeps": spec.substeps, "fps": spec.fps, "simulated_s": sc.time, "steps": steps,
        "wall_s": wall, "steps_per_s": steps / wall if wall > 0 else 0.0,
        "mass_budget": mb, "counts": c,
        "mass_error_rel": abs(mb["total"] - mb["added"]) / mb["added"] if mb["added"] else 0.0,
        "records": layout.RECORDS,
    }
