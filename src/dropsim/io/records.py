"""A run's per-frame records: appended to ``frames.jsonl``, found through ``frames.idx``.

Writing a frame appends one line to the records file and one uint64 (the line's byte offset) to
the index, so frame 100,000 costs what frame 10 costs. Reading frame N reads 16 bytes of the
index and that one line; :meth:`FrameRecords.last` reads one line; iteration streams.

Run folders of dropsim 0.1.0 kept their records in the manifest (``per_frame``) and in
``state.npz``; :class:`FrameRecords` reads those as well, and :func:`convert_legacy` writes
them out in this layout when such a run is resumed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..base.safety import FileProblem, regular_file
from . import layout

__all__ = ["FrameRecords", "RecordWriter", "MAX_RECORD_BYTES"]

#: the longest record line read back (a frame of a scene with 64 bodies is ~20 KB)
MAX_RECORD_BYTES = 1 << 20


def _damaged(path, what):
    return FileProblem(f"{path}: {what}; the run's records are damaged. Start over with "
                       "--overwrite, or resume (the records after the last checkpoint are "
                       "written again)")


class FrameRecords:
    """The frame records of a run folder, 1-based by frame: ``records.frame(n)``,
    ``records.last()``, ``len(records)``, ``for r in records``.

    ``manifest`` is the folder's manifest (read by the caller); the records counted are the
    frames it says are done. A manifest with ``per_frame`` (dropsim 0.1.0) is read as it is.
    """

    def __init__(self, folder, manifest: dict):
        self.folder = Path(folder)
        self.manifest = manifest
        self._legacy = manifest.get("per_frame") if "records" not in manifest else None
        if self._legacy is not None:
            self._n = len(self._legacy)
            return
        frames = manifest.get("frames", 0)
        if isinstance(frames, bool) or not isinstance(frames, int) or frames < 0:
            raise _damaged(self.folder / layout.MANIFEST, f"frames={frames!r} is not a count")
        self.path = self.folder / layout.RECORDS
        self.index = self.folder / layout.INDEX
        if frames == 0 and not self.index.exists():
            self._n = 0
            return
        regular_file(self.index, "record index")
        regular_file(self.path, "records file")
        n_index = os.stat(self.index).st_size // 8
        if n_index < frames:
            raise _damaged(self.index, f"indexes {n_index} frames, the manifest says {frames}")
        self._n = frames

    @property
    def legacy(self) -> bool:
        """Whether the records are a 0.1.0 manifest's ``per_frame`` list."""
        return self._legacy is not None

    def __len__(self) -> int:
        return self._n

    def _line(self, n: int) -> bytes:
        """Frame n's line: from its offset in the index to the next newline."""
        with open(self.index, "rb") as fh:
            fh.seek(8 * (n - 1))
            raw = fh.read(8)
        start = int(np.frombuffer(raw, "<u8")[0]) if len(raw) == 8 else -1
        if not 0 <= start < os.stat(self.path).st_size:
            raise _damaged(self.index, f"frame {n}'s record is at byte {start}, outside the "
                                       "records file")
        with open(self.path, "rb") as fh:
            fh.seek(start)
            raw = fh.readline(MAX_RECORD_BYTES + 1)
        if len(raw) > MAX_RECORD_BYTES or not raw.endswith(b"\n"):
            raise _damaged(self.path, f"frame {n}'s record is cut or too long")
        return raw

    def _parse(self, raw: bytes, n: int) -> dict:
        try:
            rec = json.loads(raw)
        except (ValueError, RecursionError) as exc:
            raise _damaged(self.path, f"frame {n}'s record is not JSON ({exc})") from None
        if not isinstance(rec, dict) or rec.get("frame") != n:
            raise _damaged(self.path, f"the record at frame {n}'s place is not frame {n}'s")
        return rec

    def frame(self, n: int) -> dict:
        """The record of frame ``n`` (1 .. len)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= self._n:
            raise IndexError(f"frame {n!r}: the run has frames 1-{self._n}")
        n = int(n)
        if self._legacy is not None:
            return self._legacy[n - 1]
        return self._parse(self._line(n), n)

    def last(self) -> dict | None:
        """The last frame's record, or None when no frame is done."""
        return self.frame(self._n) if self._n else None

    def __iter__(self):
        if self._legacy is not None:
            yield from self._legacy
            return
        if not self._n:
            return
        with open(self.path, "rb") as fh:
            for n in range(1, self._n + 1):
                raw = fh.readline(MAX_RECORD_BYTES + 1)
                if len(raw) > MAX_RECORD_BYTES or not raw.endswith(b"\n"):
                    raise _damaged(self.path, f"frame {n}'s record is cut or too long")
                yield self._parse(raw, n)


class RecordWriter:
    """Appends frame records to a run folder's ``frames.jsonl`` and ``frames.idx``.

    ``frames`` records are kept (a resumed run keeps those up to its checkpoint and writes the
    later ones again); the files are cut to them. :attr:`bytes` is the records file's length,
    saved with each checkpoint."""

    def __init__(self, folder, frames: int = 0, records_bytes: int = 0):
        self.folder = Path(folder)
        self.path = self.folder / layout.RECORDS
        self.index = self.folder / layout.INDEX
        for p in (self.path, self.index):
            if p.is_symlink() or (p.exists() and not p.is_file()):
                raise FileProblem(f"{p}: is not a regular file; dropsim keeps its records there. "
                                  "Move it away or start over with --overwrite")
        if frames:
            size = self.path.stat().st_size if self.path.exists() else -1
            isize = self.index.stat().st_size if self.index.exists() else -1
            if size < records_bytes or isize < 8 * frames:
                raise _damaged(self.path, f"shorter than the checkpoint's {frames} frames "
                                          f"({records_bytes} bytes)")
        self._fh = open(self.path, "r+b" if self.path.exists() else "w+b")
        self._ih = open(self.index, "r+b" if self.index.exists() else "w+b")
        self._fh.truncate(records_bytes)
        self._ih.truncate(8 * frames)
        self._fh.seek(records_bytes)
        self._ih.seek(8 * frames)
        self.frames = frames
        self.bytes = records_bytes

    def append(self, record: dict):
        """Append one frame's record (its ``frame`` must be the next one)."""
        if record.get("frame") != self.frames + 1:
            raise ValueError(f"record of frame {record.get('frame')!r} after frame {self.frames}")
        line = (json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n").encode()
        self._ih.write(np.uint64(self.bytes).astype("<u8").tobytes())
        self._fh.write(line)
        self._fh.flush()
        self._ih.flush()
        self.frames += 1
        self.bytes += len(line)

    def sync(self):
        """Put what was appended on disk (before a checkpoint names it)."""
        for fh in (self._fh, self._ih):
            fh.flush()
            os.fsync(fh.fileno())

    def close(self):
        for fh in (self._fh, self._ih):
            if not fh.closed:
                fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def convert_legacy(folder, records: list) -> RecordWriter:
    """A writer holding a 0.1.0 run's records (read from its state file), in this layout."""
    w = RecordWriter(folder)
    for r in records:
        w.append(r)
    return w
