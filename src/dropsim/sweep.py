"""Variations of a scene, run in parallel through Dask (``dask.distributed``): ``dropsim sweep``.

A sweep is a base scene and a list of variants, each a set of changes ``{key: value}`` where a
key is a scene-file path (``environment.wind``, ``emitters.0.intensity``,
``bodies.0.material.mu_kinetic``, ``simulation.frames``) and a value is what the scene file
would hold there. :func:`plan` makes the variants (Cartesian product of the values given per
key, or paired with ``zip``) and validates every one with the scene-file parser before
anything runs, so a bad key or value gets the scene file's message.

Each variant is an ordinary run folder ``DIR/NNNN-LABEL/`` (:func:`dropsim.io.run.run_to_folder`)
with its manifest; ``DIR/sweep.json`` records the variants, their status, times and summary
figures, rewritten (atomically) as each one ends; ``DIR/sheet.png`` is a contact sheet of each
variant's last frame, rendered, labelled with its values; ``DIR/scenes/NNNN-LABEL.toml`` is
the scene file of each variant (``--print-commands`` prints ``dropsim simulate`` lines that
run them).

Running it again with the same arguments skips the variants whose run is complete (manifest
with every frame and the same scene), resumes the interrupted ones from their last whole frame
(``state.npz``) and starts the others; a variant that fails is recorded with its error and
the others go on.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import json
import math
import os
import re
import shutil
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .base.safety import read_json, writable_target
from .io.scenefile import SceneError, parse_scene, scene_toml

__all__ = ["SweepError", "Variant", "parse_set", "plan", "plan_file", "run_variant", "label",
           "run_sweep", "sweep_commands"]

FORMAT = "dropsim-sweep"
MAX_VARIANTS = 10000


class SweepError(SceneError):
    """A sweep that cannot run as given (the message says why and what to write)."""


@dataclass
class Variant:
    index: int
    changes: dict                     # key -> value
    data: dict = field(repr=False)    # the scene table with the changes made
    name: str = ""                    # NNNN-LABEL: its folder and scene file


# ---------------------------------------------------------------------- parsing --set
def _split_values(text: str) -> list[str]:
    """Split at ';' outside brackets and quotes."""
    out, cur, depth, quote = [], [], 0, None
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
            cur.append(ch)
        elif ch in "[{":
            depth += 1
            cur.append(ch)
        elif ch in "]}":
            depth -= 1
            cur.append(ch)
        elif ch == ";" and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return [v.strip() for v in out]


def toml_value(text: str, where: str):
    """A TOML literal (a bare word is taken as a string)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", text):
            return text
        raise SweepError(f"{where}: {text!r} is not a TOML value (numbers 5 or 2.5e-3, "
                         f"vectors [5, 0, 0], strings \"disc\", true/false)") from None


#: a scene-file key path: table names and list indices, dotted
KEY_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.([A-Za-z_][A-Za-z0-9_]*|\d+))*")


def parse_set(items: list[str]) -> dict:
    """{key: [values]} from ``--set KEY=V1;V2;...`` options (a key given twice adds values)."""
    out: dict[str, list] = {}
    for item in items:
        if "=" not in item:
            raise SweepError(f"--set {item!r}: write KEY=VALUE[;VALUE...], e.g. "
                             "--set 'environment.wind=[0,0,0];[5,0,0]'")
        key, text = item.split("=", 1)
        key = key.strip()
        if not KEY_PATH.fullmatch(key):
            raise SweepError(f"--set {item!r}: {key!r} is not a scene-file key path such as "
                             "environment.wind, emitters.0.intensity or "
                             "bodies.0.material.mu_kinetic")
        values = [toml_value(v, f"--set {key}") for v in _split_values(text) if v != ""]
        if not values:
            raise SweepError(f"--set {item!r}: no values after '='")
        out.setdefault(key, []).extend(values)
    return out


# ---------------------------------------------------------------------- applying changes
def apply_change(data: dict, key: str, value):
    """Set ``key`` (a dotted path, list indices as numbers) in the scene table, in place."""
    parts = key.split(".")
    node = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit():
                raise SweepError(f"{key}: {'.'.join(parts[:depth]) or 'it'} is a list; "
                                 f"index it with a number ({parts[depth - 1]}.0)")
            i = int(part)
            if i >= len(node):
                raise SweepError(f"{key}: the scene has {len(node)} "
                                 f"{parts[depth - 1]} (indices 0 to {len(node) - 1})")
            if last:
                node[i] = value
            else:
                node = node[i]
            continue
        if not isinstance(node, dict):
            raise SweepError(f"{key}: {'.'.join(parts[:depth])} is a value, not a table")
        if part.isdigit():
            raise SweepError(f"{key}: {'.'.join(parts[:depth])} is a table, not a list")
        if last:
            node[part] = value
        else:
            if part not in node:
                if parts[depth + 1].isdigit():
                    raise SweepError(f"{key}: the scene has no {'.'.join(parts[:depth + 1])}")
                node[part] = {}
            node = node[part]


def label(changes: dict, limit: int = 60) -> str:
    """A file-safe label of a variant's values: leaf key names and values."""
    bits = []
    for k, v in changes.items():
        leaf = k.split(".")[-1]
        if isinstance(v, (list, tuple)):
            s = ",".join(_short(x) for x in v)
        else:
            s = _short(v)
        bits.append(f"{leaf}={s}")
    text = re.sub(r"[^A-Za-z0-9_.,=+\-]", "_", "_".join(bits))
    return text[:limit].strip("._") or "variant"


def _short(x):
    if isinstance(x, float):
        return f"{x:g}"
    return str(x)


def plan(base: dict, base_dir, sets: dict | None = None, mode: str = "product",
         variants: list[dict] | None = None, name: str = "scene",
         source: str = "") -> list[Variant]:
    """The variants of ``base`` (a scene table), each validated as a scene file would be.

    ``sets``: {key: [values]}: every combination (``mode = "product"``) or the i-th value of
    each key together (``"zip"``, equal lengths); ``variants``: explicit [{key: value}, ...]
    (added after those of ``sets``)."""
    if mode not in ("product", "zip"):
        raise SweepError(f"mode {mode!r}: use 'product' (every combination) or 'zip' (pairs)")
    combos: list[dict] = []
    if sets:
        keys = list(sets)
        if mode == "zip":
            n = {len(sets[k]) for k in keys}
            if len(n) != 1:
                raise SweepError("--zip pairs the values of each key, so every key needs as "
                                 "many values: " + ", ".join(f"{k} has {len(sets[k])}"
                                                             for k in keys))
            combos += [dict(zip(keys, vals)) for vals in zip(*(sets[k] for k in keys))]
        else:
            total = math.prod(len(sets[k]) for k in keys)
            if total > MAX_VARIANTS:
                raise SweepError(f"{total} variants: at most {MAX_VARIANTS} in one sweep")
            combos += [dict(zip(keys, vals))
                       for vals in itertools.product(*(sets[k] for k in keys))]
    for v in variants or []:
        if not isinstance(v, dict) or not v:
            raise SweepError(f"a variant is a table of key = value changes, not {v!r}")
        combos.append(dict(v))
    if not combos:
        raise SweepError("nothing to sweep: give --set KEY=V1;V2 (or a sweep file with "
                         "[set] or [[variants]])")
    if len(combos) > MAX_VARIANTS:
        raise SweepError(f"{len(combos)} variants: at most {MAX_VARIANTS} in one sweep")
    out = []
    for i, ch in enumerate(combos):
        data = copy.deepcopy(base)
        for k, v in ch.items():
            apply_change(data, k, v)
        if isinstance(data.get("outputs"), dict):
            data["outputs"].pop("dir", None)        # the sweep says where each run goes
        what = ", ".join(f"{k}={_short(v) if not isinstance(v, list) else v}"
                         for k, v in ch.items())
        try:
            parse_scene(copy.deepcopy(data), base_dir, name=name, source=source)
        except SceneError as exc:
            raise SweepError(f"variant {i} ({what}): {exc}") from None
        out.append(Variant(i, ch, data, f"{i:04d}-{label(ch)}"))
    return out


def plan_file(path) -> tuple[Path, dict, list[Variant]]:
    """A sweep file: ``scene = "base.toml"`` (relative to the sweep file), optional
    ``mode = "product" | "zip"``, a ``[set]`` table of ``"key" = [values]`` and/or
    ``[[variants]]`` tables of ``"key" = value``. Returns (scene path, its table, variants)."""
    p = Path(path)
    data = _toml(p)
    unknown = set(data) - {"scene", "mode", "set", "variants"}
    if unknown:
        raise SweepError(f"{p}: unknown key(s) {sorted(unknown)}; a sweep file has scene, "
                         "mode, [set] and [[variants]]")
    if not isinstance(data.get("scene"), str):
        raise SweepError(f"{p}: scene = \"BASE.toml\" names the scene to vary")
    sets = data.get("set", {})
    if not isinstance(sets, dict) or not all(isinstance(v, list) and v for v in sets.values()):
        raise SweepError(f"{p}: [set] holds \"key\" = [value, value, ...] (at least one "
                         "value a key)")
    for k in sets:
        _check_key(k, f"{p}: [set] {k!r}")
    variants = data.get("variants", [])
    if not isinstance(variants, list) or not all(isinstance(v, dict) and v for v in variants):
        raise SweepError(f"{p}: variants = {str(variants)[:60]}: write [[variants]] tables of "
                         "\"key\" = value (one table a variant)")
    for v in variants:
        for k in v:
            _check_key(k, f"{p}: [[variants]] {k!r}")
    mode = data.get("mode", "product")
    if mode not in ("product", "zip"):
        raise SweepError(f"{p}: mode = {str(mode)[:40]!r}: use \"product\" (every combination) "
                         "or \"zip\" (the i-th values together)")
    scene = (p.parent / data["scene"]).resolve()
    base = load_table(scene)
    return scene, base, plan(base, scene.parent, sets, mode, variants, name=scene.stem,
                             source=str(scene))


def _toml(p: Path) -> dict:
    """The table of a TOML file, or a SweepError naming the file and the TOML error."""
    from .base.safety import read_text

    try:
        return tomllib.loads(read_text(p, "sweep or scene file"))
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{p}: not valid TOML ({exc})") from None


def _check_key(key, where):
    if not isinstance(key, str) or not KEY_PATH.fullmatch(key):
        raise SweepError(f"{where}: not a scene-file key path such as environment.wind, "
                         "emitters.0.intensity or bodies.0.material.mu_kinetic")


def load_table(path) -> dict:
    """The raw table of a scene file (validated once as a scene)."""
    from .io.scenefile import load_scene

    spec = load_scene(path)
    return copy.deepcopy(spec.raw)


def is_sweep_file(path) -> bool:
    """Whether ``path`` is a sweep file (TOML with scene = and [set] or [[variants]]); a file
    that is not valid TOML is a SweepError naming the error (a scene file would be too)."""
    data = _toml(Path(path))
    return isinstance(data.get("scene"), str) and ("set" in data or "variants" in data)


# ---------------------------------------------------------------------- one variant
def variant_state(folder: Path, spec) -> str:
    """'done' (every frame, same scene), 'resume' (a state to go on from), 'fresh'
    (nothing there) or 'restart' (a folder of ours that never finished a frame)."""
    from .io import layout
    from .io.run import frames_done, read_manifest, scene_hash

    if not folder.exists():
        return "fresh"
    try:
        man = read_manifest(folder)
        n = frames_done(man) if man is not None else 0
    except Exception:               # a damaged manifest: that run starts over
        man, n = None, 0
    if man is None or not n:
        return "restart"
    if man.get("scene_hash") != scene_hash(spec):
        return "changed"
    if int(man.get("frames", 0)) >= int(man.get("frames_planned", spec.frames)) and \
            man.get("frames_planned") == spec.frames:
        return "done"
    return "resume" if (folder / layout.STATE).exists() else "restart"


def run_variant(data: dict, base_dir: str, name: str, source: str, folder: str,
                device=None, thumb: str | None = None, thumb_size=(480, 270)) -> dict:
    """Run (or resume) one variant into ``folder``; returns its summary. Runs in a Dask
    worker (a plain function of plain arguments)."""
    from .io.run import read_manifest, read_records, run_to_folder

    import warnings

    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        # the worker's warnings go back with its result (the command line prints them as
        # `warning:` lines), not to the worker's stderr
        warnings.simplefilter("default")
        spec = parse_scene(copy.deepcopy(data), Path(base_dir), name=name, source=source)
        out = Path(folder)
        state = variant_state(out, spec)
        if state == "changed":
            raise SweepError(f"{out}: holds a run of a different scene (the base scene or the "
                             "variant changed since); give another -o, or --overwrite")
        if state != "done":
            run_to_folder(spec, out, overwrite=state == "restart", resume=state == "resume",
                          device=device)
    man = read_manifest(out)
    last = read_records(out, man).last()
    res = {"state_before": state, "frames": man["frames"], "wall_s": time.perf_counter() - t0,
           "run_wall_s": man.get("wall_s"), "counts": last["counts"],
           "mass_budget": last["mass_budget"],
           "mass_landed": last["mass_budget"].get("attached_mass", 0.0),
           "mass_lost": last["mass_budget"].get("lost", 0.0),
           "warnings": list(dict.fromkeys(str(w.message) for w in caught))}
    if thumb is not None:
        res["thumb"] = _thumbnail(out, Path(thumb), thumb_size)
    return res


def _thumbnail(run: Path, path: Path, size) -> str:
    """Render the run's last frame (or say why not)."""
    try:
        from .base.files import write_png
        from .render.video import render_frame

        img = render_frame(run, size=size, elevation=35.0)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_png(path, img, bits=8, flip=False)
        return str(path)
    except Exception as exc:          # no EGL, no maps: the sheet says so, the run is fine
        return f"skipped: {type(exc).__name__}: {exc}"


# ---------------------------------------------------------------------- the sweep
def sweep_commands(variants, out: Path, base_dir, frames=None) -> list[str]:
    """Write each variant's scene file to OUT/scenes/ and return one ``dropsim simulate``
    command line a variant."""
    import shlex

    from .base.files import atomic_path

    d = Path(out) / "scenes"
    theirs = [f"scenes/{v.name}.toml" for v in variants
              if os.path.lexists(d / f"{v.name}.toml") and not _ours(d / f"{v.name}.toml")]
    if theirs:
        raise SweepError(f"{out}: holds {', '.join(theirs[:3])}{', ...' if len(theirs) > 3 else ''}"
                         ", which dropsim sweep did not write; refusing to replace them: move "
                         "them away or give another -o")
    d.mkdir(parents=True, exist_ok=True)
    lines = []
    for v in variants:
        p = d / f"{v.name}.toml"
        with atomic_path(p) as tmp:
            Path(tmp).write_text(scene_toml(v.data, base_dir, f"dropsim sweep variant {v.index}:"
                                            f" {json.dumps(v.changes)}"))
        cmd = ["dropsim", "simulate", str(p), "-o", str(Path(out) / v.name)]
        if frames:
            cmd += ["--frames", str(frames)]
        lines.append(" ".join(shlex.quote(c) for c in cmd))
    return lines


#: a variant's name (and so its folder's, scene file's and thumbnail's): its index, then its
#: label (:func:`label`); names read back from a sweep.json must look like this too
VARIANT_NAME = re.compile(r"^\d{4,}-[A-Za-z0-9_.,=+\-]{1,80}$")


def variant_folder(out: Path, name, where) -> Path:
    """``out / name`` for a variant name read from a record, after checking that it is a
    variant name (one path part, :data:`VARIANT_NAME`) and that the folder is inside ``out``."""
    if not isinstance(name, str) or not VARIANT_NAME.match(name) or ".." in name:
        raise SweepError(f"{where}: variant name {str(name)[:80]!r} is not one dropsim makes "
                         "(NNNN-label); the record was changed by hand or damaged: move it "
                         "away or give another -o")
    f = Path(out) / name
    if f.resolve().parent != Path(out).resolve():
        raise SweepError(f"{where}: variant folder {name!r} points outside {out}; refusing to "
                         "touch it")
    return f


def _sweep_files(variants) -> list[str]:
    """The files a sweep writes beside its run folders (relative to its folder)."""
    return ["sweep.json", "sheet.png"] + [f"frames/{v.name}.png" for v in variants] + \
        [f"scenes/{v.name}.toml" for v in variants]


def _ours(scene: Path) -> bool:
    """Whether a variant's scene file is one :func:`sweep_commands` wrote (its first line)."""
    try:
        with open(writable_target(scene), "rb") as fh:
            return fh.readline(200).startswith(b"# dropsim sweep variant ")
    except (OSError, ValueError):
        return False


def check_folder(out, variants, overwrite: bool = False):
    """Refuse a folder that holds another sweep (a different list of variants), unless
    ``overwrite``: then the other sweep's run folders (dropsim's, by their marker) go. A folder
    with no sweep.json is not a sweep's: files of the user's where the sweep would write (its
    sheet, thumbnails, scene files or run folders) are refused, with or without
    ``overwrite``."""
    out = Path(out)
    p = out / "sweep.json"
    if not os.path.lexists(p):
        if out.is_dir():
            taken = [n for n in _sweep_files(variants) if os.path.lexists(out / n)] + \
                [f"{v.name}/" for v in variants if os.path.lexists(out / v.name)]
            if taken:
                raise SweepError(f"{out}: holds files this sweep would write ({', '.join(taken[:4])}"
                                 f"{', ...' if len(taken) > 4 else ''}) and no sweep.json, so "
                                 "they are not a sweep's; refusing to replace them: move them "
                                 "away or give another -o")
        return
    try:
        old = read_json(p, "sweep record")
        same = old.get("format") == FORMAT and \
            [(v["name"], v["changes"]) for v in old["variants"]] == \
            [(v.name, json.loads(json.dumps(v.changes))) for v in variants]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        raise SweepError(f"{p}: not a sweep record dropsim can read; move it away or give "
                         "another -o") from None
    olds = [variant_folder(out, v.get("name") if isinstance(v, dict) else v, p)
            for v in old["variants"]]
    if same:
        return
    if not overwrite:
        first = ", ".join(v["name"] for v in old["variants"][:3])
        raise SweepError(f"{out} holds another sweep ({len(old['variants'])} variants: "
                         f"{first}{', ...' if len(old['variants']) > 3 else ''}); give another "
                         "-o, or --overwrite to replace it")
    for f in olds:
        if f.is_dir() and not f.is_symlink():
            _remove_run(f)


def run_sweep(variants, out, base_dir, name, source, *, scheduler=None, workers=None,
              memory_limit="auto", device=None, frames=None, overwrite=False, progress=None,
              on_client=None, on_start=None, thumbs=True,
              connect_timeout: float = 10.0) -> dict:
    """Run every variant through dask.distributed (a LocalCluster of one single-threaded
    worker process per core unless ``scheduler`` names a cluster); returns the sweep record
    (also ``OUT/sweep.json``). ``on_start()`` first, ``on_client(client, record)`` once
    connected, ``progress(done, total, record)`` after each variant."""

    # till the cluster is up, a Ctrl-C is noted, then acted on (a cluster half started
    # cannot be closed cleanly, and one that is up closes at once)
    with _sigint_noted() as asked:
        if on_start is not None:
            on_start()
        from distributed import Client, as_completed

        from .base.files import write_json

        out = Path(out)
        memory_limit = check_memory_limit(memory_limit)
        check_folder(out, variants, overwrite)
        record = {"format": FORMAT, "version": 1, "scene": source, "out": str(out),
                  "variants": [{"index": v.index, "name": v.name, "folder": v.name,
                                "changes": v.changes, "status": "pending"} for v in variants]}
        t0 = time.perf_counter()
        cluster, futures = None, {}
        if scheduler is None:
            cluster = _local_cluster(int(workers or os.cpu_count() or 1), memory_limit)
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout=f"{connect_timeout}s")
            except (OSError, ValueError, TypeError) as exc:
                raise SweepError(f"--scheduler {scheduler}: cannot reach a Dask scheduler "
                                 f"there ({type(exc).__name__}: {exc}); start one (`dask "
                                 "scheduler` and `dask worker ADDRESS`) or leave out "
                                 "--scheduler for a local cluster") from None
    interrupted = bool(asked)
    made_out = wrote = False
    try:
        if interrupted:
            raise KeyboardInterrupt
        # the cluster is there: now write (a sweep that cannot start leaves nothing behind)
        made_out, wrote = not out.exists(), True
        out.mkdir(parents=True, exist_ok=True)
        sweep_commands(variants, out, base_dir, frames)      # the variants' scene files
        if frames:
            for v in variants:
                v.data.setdefault("simulation", {})["frames"] = int(frames)
        if overwrite:
            for v in variants:
                if (out / v.name).exists():
                    _remove_run(out / v.name)
        record["scheduler"] = scheduler or "LocalCluster"
        record["workers"] = len(client.scheduler_info().get("workers", {}))
        record["dashboard"] = client.dashboard_link
        if on_client is not None:
            on_client(client, record)
        write_json(out / "sweep.json", record)
        futures = {}
        for v in variants:
            thumb = str(out / "frames" / f"{v.name}.png") if thumbs else None
            f = client.submit(run_variant, v.data, str(base_dir), name, source,
                              str((out / v.name).resolve()), device, thumb,
                              key=f"dropsim-variant-{v.index}-{time.time_ns()}", pure=False)
            futures[f] = v
        done = 0
        for f in as_completed(futures):
            v = futures[f]
            rec = record["variants"][v.index]
            try:
                res = f.result()
                rec.update(status="done", **res)
            except Exception as exc:               # a failed variant: recorded, others go on
                rec.update(status="failed", error=_error_text(exc))
            done += 1
            record["wall_s"] = time.perf_counter() - t0
            write_json(out / "sweep.json", record)
            if progress is not None:
                progress(done, len(variants), rec)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        with _sigint_ignored():         # a second Ctrl-C does not break the clean-up
            if interrupted:
                with contextlib.suppress(Exception):
                    client.cancel(list(futures))
                if cluster is not None:  # a worker closing waits for its variant: stop ours
                    for nanny in list(cluster.workers.values()):
                        with contextlib.suppress(Exception):
                            nanny.close_gracefully()   # (a nanny restarts a killed worker)
                    _stop_children()
            with contextlib.suppress(Exception):
                client.close(timeout=5)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=10)
                if interrupted:         # whatever started meanwhile (this process's exit
                    _stop_children()    # would wait for a non-daemonic worker)
    record["wall_s"] = time.perf_counter() - t0
    if interrupted:
        if not futures:         # (no variant was sent: an earlier record stays)
            if wrote and made_out:      # the folder this run made a moment ago, and only it
                shutil.rmtree(out, ignore_errors=True)
            elif wrote:
                raise SweepInterrupted(
                    f"interrupted before any variant started: nothing was run; {out} holds "
                    "this sweep's scene files and record (rerun the same command to run it)")
            kept = f" ({out} is as it was)" if out.is_dir() else ""
            raise SweepInterrupted("interrupted before any variant started: nothing was run "
                                   f"or written{kept}")
        write_json(out / "sweep.json", record)
        n_done = sum(r["status"] == "done" for r in record["variants"])
        raise SweepInterrupted(f"interrupted: {n_done} of {len(variants)} variants done and "
                               f"kept in {out}; rerun the same command to finish the others")
    record["failed"] = sum(r["status"] == "failed" for r in record["variants"])
    if thumbs:
        record["sheet"] = _sheet(record, out)
    write_json(out / "sweep.json", record)
    return record


def _local_cluster(n: int, memory_limit):
    """A LocalCluster of ``n`` single-threaded worker processes that ignore Ctrl-C. A Ctrl-C
    in a terminal reaches the whole process group; this process alone handles it, and stops
    the workers. They are forked from multiprocessing's fork server, started with SIGINT
    ignored, which every worker forked from it inherits; this process ignores SIGINT only
    while the fork server starts (a Ctrl-C in those milliseconds is lost) and has its own
    handler again before the workers are forked (see :func:`run_sweep`)."""
    import logging
    import multiprocessing.forkserver

    import dask
    from distributed import LocalCluster
    from distributed.utils import get_mp_context

    # non-daemonic workers may start children (the bake runs xatlas in a guarded child)
    with dask.config.set({"distributed.worker.daemon": False,
                          "distributed.worker.multiprocessing-method": "forkserver"}):
        get_mp_context()                    # (sets the fork server's preloaded modules)
        with _sigint_ignored():
            multiprocessing.forkserver.ensure_running()
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                            memory_limit=memory_limit, dashboard_address=":0",
                            silence_logs=logging.CRITICAL)   # a failure is ours to report


@contextlib.contextmanager
def _sigint_noted():
    """In the block, Ctrl-C is noted in the yielded list instead of raised, and so is SIGTERM
    where the caller gave it a handler (``dropsim sweep`` makes it a Ctrl-C); a signal that
    is ignored stays ignored (as `nohup` or `&` leave SIGINT)."""
    import signal

    asked: list = []
    sigs = [sig for sig in (signal.SIGINT, signal.SIGTERM) if callable(signal.getsignal(sig))]
    with _handled(sigs, lambda signum, frame: asked.append(signum)):
        yield asked


def _stop_children():
    """Kill this process's child processes (the local cluster's workers, whose close would
    wait for the variant under way; a killed run resumes from its last checkpoint) and wait
    for them to go."""
    import psutil

    gone = []
    for ch in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):
            if "resource_tracker" not in " ".join(ch.cmdline()):   # (multiprocessing's own)
                ch.kill()
                gone.append(ch)
    psutil.wait_procs(gone, timeout=5)


class SweepInterrupted(SweepError):
    """Ctrl-C (or SIGTERM) stopped a sweep; the finished variants are kept and recorded."""


def _sigint_ignored():
    """SIGINT ignored in the block, so that child processes started in it inherit the
    ignore."""
    import signal

    return _handled([signal.SIGINT], signal.SIG_IGN)


@contextlib.contextmanager
def _handled(sigs, handler):
    """``handler`` for each of the signals ``sigs`` in the block, the old ones after (in the
    main thread; elsewhere nothing changes)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, handler) for sig in sigs}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


#: the least memory a local worker may be given (it imports Warp and bakes meshes)
MIN_WORKER_MEMORY = 256 << 20


def check_memory_limit(text) -> str | int:
    """``--memory-limit``: "auto" (an equal share of this machine's memory) or a size (4GB,
    512MiB, bytes) of at least :data:`MIN_WORKER_MEMORY`; else a SweepError saying so."""
    if text is None or (isinstance(text, str) and text.strip().lower() == "auto"):
        return "auto"
    from dask.utils import parse_bytes

    t = str(text).strip()
    try:
        n = parse_bytes(t) if t else None
    except (ValueError, TypeError, OverflowError):
        n = None
    if n is None or not re.search(r"\d", t):
        raise SweepError(f"--memory-limit {str(text)[:40]!r}: give a size such as 4GB or 512MiB "
                         "(a worker's memory), or auto")
    if n < MIN_WORKER_MEMORY:
        raise SweepError(f"--memory-limit {t}: {n:,} bytes; a worker needs at least "
                         f"{MIN_WORKER_MEMORY >> 20} MiB (give e.g. 2GB, or auto)")
    return int(n)


def _error_text(exc) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return ("its worker process died (out of memory or a crash) every time it was tried; "
                "lower the capacity or resolution, or give the workers more memory")
    return f"{name}: {exc}"


def _remove_run(folder: Path):
    """Remove a run folder dropsim wrote (its marker file says so); refuse anything else."""
    from .io.run import MARKER

    if folder.is_symlink() or not (folder / MARKER).is_file():
        raise SweepError(f"{folder}: not a run folder dropsim wrote (no {MARKER}); move it "
                         "away or choose another -o")
    shutil.rmtree(folder)


def _sheet(record, out: Path) -> str:
    """DIR/sheet.png: each variant's last frame, labelled with its values."""
    import numpy as np
    from PIL import Image, ImageDraw

    from .base.files import atomic_path
    from .render.video import contact_sheet_of

    tiles = []
    for r in record["variants"]:
        t = r.get("thumb", "")
        img = None
        if r["status"] == "done" and t and not t.startswith("skipped"):
            try:
                img = Image.open(t).convert("RGB")
            except OSError:
                img = None
        if img is None:
            img = Image.new("RGB", (480, 270), (40, 20, 20) if r["status"] == "failed"
                            else (30, 30, 30))
        d = ImageDraw.Draw(img)
        text = f"{r['index']}: " + ", ".join(f"{k.split('.')[-1]}={v}" for k, v in
                                             r["changes"].items())
        if r["status"] == "failed":
            text += "  FAILED"
        d.rectangle([0, 0, img.width, 15], fill=(0, 0, 0))
        d.text((4, 2), text[:80], fill=(255, 255, 255))
        tiles.append(np.asarray(img))
    if not tiles:
        return "skipped: no variants"
    h, w = tiles[0].shape[:2]
    sheet = contact_sheet_of([im[:h, :w] for im in tiles],
                             cols=min(4, math.ceil(math.sqrt(len(tiles)))))
    path = out / "sheet.png"
    with atomic_path(path) as tmp:
        Image.fromarray(sheet).save(tmp, format="PNG")
    skipped = [r.get("thumb") for r in record["variants"]
               if str(r.get("thumb", "")).startswith("skipped")]
    return str(path) + (f" (frames not rendered: {skipped[0]})" if skipped else "")
