"""A run's ``state.npz``: written after each whole frame, validated before it is resumed.

The file holds ``__meta__`` (JSON: time, steps, the random generators, the emitters' state, the
frame and the length of ``frames.jsonl`` at that frame; dropsim 0.1.0 kept every record there
instead) and every array of :meth:`dropsim.scene.Scene.get_state`
(``pool.*``, ``stats``, ``events``) plus ``wetness.BODY`` per painted body.

:func:`load_state` trusts nothing: the arrays' names, dtypes and shapes are read from their
headers and compared with those of the scene being resumed before anything is loaded (so a
zip bomb or a file of another scene is refused unread); then values are checked (finite, in
range, the free-slot stack consistent with the phases, ids unique) before anything reaches a
kernel. Every problem is a :class:`dropsim.base.safety.FileProblem` naming the file, what is
wrong and the fix.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..physics.pool import AIR, FREE, PINNED, SLEEP, SURFACE, TRAIL
from ..base.files import atomic_path
from ..base.safety import FileProblem, npz_members

__all__ = ["save_state", "load_state", "template"]

_META_BYTES = 256 << 20
#: array names of dropsim 0.1.0's state files, and their names now
LEGACY_NAMES = {"ext": "pool.attract"}


def template(scene, painters) -> dict:
    """{key: (dtype, shape)} of the state file of ``scene`` with these painters."""
    st = scene.get_state()
    st.pop("meta")
    out = {k: (v.dtype, v.shape) for k, v in st.items()}
    for name, p in painters.items():
        out[f"wetness.{name}"] = (p.wetness.dtype, p.wetness.shape)
        for k, v in p.stroke_state().items():
            out[f"strokes.{name}.{k}"] = (v.dtype, v.shape)
    return out


def save_state(path, scene, painters, frame, records_bytes, snapshot=None):
    """The checkpoint at ``frame`` (``records_bytes``: the records file's length then;
    ``snapshot``: the frame's pool snapshot, when the caller has one)."""
    st = scene.get_state(snapshot)
    meta = st.pop("meta")
    arrays = dict(st)
    for name, p in painters.items():
        arrays[f"wetness.{name}"] = p.wetness
        for k, v in p.stroke_state().items():
            arrays[f"strokes.{name}.{k}"] = v
    meta.update({"frame": frame, "records_bytes": int(records_bytes)})
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)


def _bad(path, what):
    return FileProblem(f"{path}: {what}; the state does not belong to this run or is damaged. "
                       "Run again without --resume (with --overwrite) to start over")


def load_state(path, scene, painters) -> tuple[dict, dict]:
    """(meta, arrays) of a state file checked against ``scene`` and ``painters``."""
    want = template(scene, painters)
    limit = sum(int(np.prod(s)) * d.itemsize for d, s in want.values()) + _META_BYTES
    have = npz_members(path, limit)
    if not any(k.startswith("strokes.") for k in have):     # dropsim 0.1.0 kept none
        want = {k: v for k, v in want.items() if not k.startswith("strokes.")}
    # names of dropsim 0.1.0: the attraction was kept as "ext"
    old = {k: n for k, n in LEGACY_NAMES.items() if k in have and n not in have}
    have = {old.get(k, k): v for k, v in have.items()}
    missing = sorted(set(want) - set(have))
    extra = sorted(set(have) - set(want) - {"__meta__"})
    if "__meta__" not in have:
        raise _bad(path, "no __meta__ record")
    if missing or extra:
        raise _bad(path, "arrays " + ", ".join(
            ([f"missing {missing[:4]}"] if missing else []) +
            ([f"unexpected {extra[:4]}"] if extra else [])))
    for k, (dt, shape) in want.items():
        hd, hs = have[k]
        if hd != dt or hs != shape:
            raise _bad(path, f"array {k} is {hd}{list(hs)}, this scene needs {dt}{list(shape)}"
                       + (" (another capacity?)" if k.startswith("pool.") else ""))
    md, ms = have["__meta__"]
    if md.kind != "U" or ms != ():
        raise _bad(path, "__meta__ is not a text record")
    try:
        with np.load(path, allow_pickle=False) as z:
            back = {n: k for k, n in old.items()}
            arrays = {k: z[back.get(k, k)] for k in want}
            meta = json.loads(str(z["__meta__"]))
    except (OSError, ValueError, EOFError) as exc:
        raise _bad(path, f"could not be read ({type(exc).__name__}: {exc})") from None
    _check_meta(path, meta, scene)
    _check_arrays(path, arrays, scene, painters)
    return meta, arrays


def _num(v, lo=0, integer=False):
    if isinstance(v, bool):
        return False
    if integer:
        return isinstance(v, int) and v >= lo
    return isinstance(v, (int, float)) and math.isfinite(v) and v >= lo


def _check_meta(path, meta, scene):
    if not isinstance(meta, dict):
        raise _bad(path, "__meta__ is not a mapping")
    cap = scene.pool.capacity
    checks = [("time", _num(meta.get("time"))), ("steps", _num(meta.get("steps"), integer=True)),
              ("added_mass", _num(meta.get("added_mass"))),
              ("min_top", _num(meta.get("min_top"), integer=True) and meta["min_top"] <= cap),
              ("frame", _num(meta.get("frame"), integer=True)),
              ("rng", isinstance(meta.get("rng"), dict)),
              ("emitters", isinstance(meta.get("emitters"), list)
               and len(meta["emitters"]) == len(scene.emitters)
               and all(isinstance(e, dict) for e in meta["emitters"])),
              ("records" if "records" in meta else "records_bytes",
               (isinstance(meta.get("records"), list)          # dropsim 0.1.0
                and len(meta["records"]) == meta.get("frame")
                and all(isinstance(r, dict) for r in meta["records"])) if "records" in meta
               else _num(meta.get("records_bytes"), integer=True))]
    for k, ok in checks:
        if not ok:
            raise _bad(path, f"__meta__.{k} is missing or out of range ({meta.get(k)!r:.80})")


def _check_arrays(path, a, scene, painters):
    cap = scene.pool.capacity
    for k, v in a.items():
        if v.dtype.kind == "f" and not np.isfinite(v).all():
            raise _bad(path, f"{k} has NaN or infinite values (slot "
                             f"{int(np.flatnonzero(~np.isfinite(v.reshape(len(v), -1)).all(1))[0])})")
    phase = a["pool.phase"]
    if not np.isin(phase, (FREE, SURFACE, AIR)).all():
        raise _bad(path, "pool.phase has values other than free, surface and air")
    live = phase != FREE
    surf = phase == SURFACE
    n_faces = int(sum(len(b.atlas.faces) for b in scene.bodies))
    n_bodies = len(scene.bodies)
    face, body = a["pool.face"], a["pool.body"]
    if surf.any() and (face[surf].min() < 0 or face[surf].max() >= n_faces):
        raise _bad(path, f"pool.face has triangle indices outside [0, {n_faces})")
    if live.any() and (body[live].min() < -1 or body[live].max() >= n_bodies):
        raise _bad(path, f"pool.body has body indices outside [-1, {n_bodies})")
    m = a["pool.mass"]
    if (m[live] <= 0).any() or (m < 0).any():
        raise _bad(path, "pool.mass has negative masses, or live droplets without mass")
    if (a["pool.evaporated"] < 0).any():
        raise _bad(path, "pool.evaporated has negative values")
    if (a["pool.flags"] & ~(PINNED | TRAIL | SLEEP)).any():
        raise _bad(path, "pool.flags has unknown bits")
    top = int(a["pool.free_top"][0])
    if not 0 <= top <= cap:
        raise _bad(path, f"pool.free_top={top} outside [0, {cap}]")
    free = a["pool.free_stack"][:top]
    if (free < 0).any() or (free >= cap).any() or len(np.unique(free)) != top or not \
            np.array_equal(np.sort(free), np.flatnonzero(~live)):
        raise _bad(path, "the free-slot stack does not match the free slots")
    ids, nid = a["pool.id"], int(a["pool.next_id"][0])
    li = ids[live]
    if nid < 0 or (li.size and (li.min() < 0 or li.max() >= nid or len(np.unique(li)) != li.size)):
        raise _bad(path, "droplet ids are negative, repeated or beyond next_id")
    if (a["events"] < 0).any() or int(a["pool.overflow"][0]) < 0:
        raise _bad(path, "event counters are negative")
    for name, p in painters.items():
        if f"strokes.{name}.on" in a:
            on, face = a[f"strokes.{name}.on"], a[f"strokes.{name}.face"]
            nf = len(p.atlas.faces)
            if not np.isin(on, (0, 1)).all() or (face < -1).any() or (face >= nf).any():
                raise _bad(path, f"strokes.{name} has flags other than 0 and 1 or triangle "
                                 f"indices outside [-1, {nf})")
        w = a[f"wetness.{name}"]
        if (w < 0).any() or (w > 1).any():
            raise _bad(path, f"wetness.{name} has values outside [0, 1]")
