"""Guards for everything dropsim reads and writes on a user's disk (bottom layer, stdlib + numpy).

* :func:`safe_name`: names that become parts of file names (bodies, scenes) use a safe
  character set, no separators, no ``..``.
* :func:`regular_file`, :func:`read_text`: only regular files are opened (a FIFO or a device
  would hang or never end), with a size limit checked before reading.
* :func:`inside`: a path read from a manifest must resolve inside its run folder.
* :class:`FolderLock`: one run per folder at a time (an exclusive lock file holding the PID;
  a lock whose process is gone is stale and taken over).
* :func:`check_memory`: an up-front estimate refused when it cannot fit in the memory there is.
* :func:`png_header`, :func:`npz_members`: image sizes and array shapes read from headers,
  before anything is decoded or loaded.

Every failure raises :class:`FileProblem` (a ``ValueError``) or :class:`ResourceProblem` whose
message names the path or the quantity and says how to fix it.
"""

from __future__ import annotations

import json
import os
import re
import socket
import stat
import struct
import time
import zipfile
from pathlib import Path

import numpy as np

__all__ = ["NAME_PATTERN", "UserError", "FileProblem", "ResourceProblem", "safe_name", "regular_file",
           "writable_target", "read_text",
           "inside", "FolderLock", "check_memory", "memory_limit", "png_header",
           "npz_members", "MAX_TEXT_BYTES"]

#: largest scene file, manifest or sidecar read as text
MAX_TEXT_BYTES = 64 << 20

#: a name that may be part of a path: 1 to 64 of A-Z a-z 0-9 _ . -, not starting with . or -
NAME_PATTERN = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}$")


class UserError(Exception):
    """Mixin of every error a user can fix (the command line shows its message, exit code 2)."""


class FileProblem(ValueError):
    """A file or folder that cannot be used as asked; the message names it and the fix."""


class ResourceProblem(ValueError):
    """A request that cannot fit (memory); the message gives the estimate and the limit."""


def safe_name(where: str, name) -> str:
    """``name`` if it can be part of a file name: 1 to 64 of A-Z a-z 0-9 _ . - (not starting
    with . or -), no ``..``; else a FileProblem naming ``where``."""
    if not isinstance(name, str) or not NAME_PATTERN.match(name) or ".." in name:
        raise FileProblem(f"{where}={name!r}: names become file names; use 1 to 64 letters, "
                          "digits, '_', '.' or '-' (not starting with '.' or '-', no '..', no "
                          "'/' or '\\')")
    return name


def _stat(path: Path, what: str):
    try:
        return os.stat(path)
    except FileNotFoundError:
        raise FileProblem(f"{path}: no such {what}") from None
    except NotADirectoryError:
        raise FileProblem(f"{path}: no such {what} (a part of the path is not a folder)") from None
    except PermissionError:
        raise FileProblem(f"{path}: permission denied; check the {what}'s permissions") from None
    except OSError as exc:
        raise FileProblem(f"{path}: cannot be read ({exc.strerror or exc})") from None


def regular_file(path, what: str = "file", max_bytes: int | None = None) -> Path:
    """``path`` if it is a regular file (symbolic links followed) of at most ``max_bytes``."""
    p = Path(path)
    st = _stat(p, what)
    if stat.S_ISDIR(st.st_mode):
        raise FileProblem(f"{p}: is a folder; give a {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a named pipe (FIFO)" if stat.S_ISFIFO(st.st_mode) else
                "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise FileProblem(f"{p}: is {kind}; give a regular {what}")
    if max_bytes is not None and st.st_size > max_bytes:
        raise FileProblem(f"{p}: {st.st_size:,} bytes, more than the {max_bytes:,} a {what} may "
                          "have; is this the right file?")
    return p


def writable_target(path) -> Path:
    """``path`` if dropsim may write a file there: a missing path or a regular file (which is
    replaced whole). A device, named pipe, socket, folder or symbolic link (dangling or not) is
    refused with one message for every writer: renaming a new file over it would destroy it (a
    device node replaced by a file), or write where the user did not ask (a link's target)."""
    p = Path(path)
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        return p
    except NotADirectoryError:
        raise FileProblem(f"{p}: cannot be written (a part of the path is a file, not a "
                          "folder); choose another output path") from None
    except OSError as exc:
        raise FileProblem(f"{p}: cannot be written ({exc.strerror or exc})") from None
    if stat.S_ISREG(st.st_mode):
        return p
    if stat.S_ISLNK(st.st_mode):
        kind = "a symbolic link" + ("" if os.path.exists(p) else " to nothing")
    elif stat.S_ISDIR(st.st_mode):
        kind = "a folder"
    else:
        kind = ("a named pipe (FIFO)" if stat.S_ISFIFO(st.st_mode) else
                "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
    raise FileProblem(f"{p}: is {kind}; dropsim writes only regular files (a new file renamed "
                      "into place) and will not replace it: remove it or choose another "
                      "output path")


def read_text(path, what: str = "file", max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``."""
    p = regular_file(path, what, max_bytes)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise FileProblem(f"{p}: cannot be read ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileProblem(f"{p}: not UTF-8 text (byte {exc.start}); is this the right "
                          f"{what}?") from None


def read_json(path, what: str = "file"):
    """A JSON document of a regular file, or a FileProblem naming it."""
    text = read_text(path, what)
    try:
        return json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise FileProblem(f"{path}: not valid JSON ({exc}); the {what} is damaged") from None


def inside(root, rel, what: str = "path") -> Path:
    """``root / rel`` if it resolves inside ``root`` (symbolic links followed); ``rel`` must be
    a relative path string."""
    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise FileProblem(f"{root}: {what} {rel!r} is not a file name")
    r = Path(rel)
    root = Path(root)
    if r.is_absolute():
        raise FileProblem(f"{root}: {what} {rel!r} is an absolute path; a run folder lists only "
                          "its own files")
    full = (root / r).resolve()
    try:
        full.relative_to(root.resolve())
    except ValueError:
        raise FileProblem(f"{root}: {what} {rel!r} points outside the run folder; refusing to "
                          "read it") from None
    return root / r


# ---------------------------------------------------------------------- lock
def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this machine (a zombie, killed but not yet reaped by
    its parent, as killed workers are in containers whose PID 1 reaps nothing, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:
        return False
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat[stat.rindex(")") + 2:][:1] not in ("Z", "X")
    except (OSError, ValueError):
        return True


class FolderLock:
    """An exclusive lock on a folder: the file ``NAME`` made with O_EXCL, holding the PID, host
    and time of its holder. A lock whose holder (same host) no longer runs is stale: it is
    replaced. Use as a context manager."""

    NAME = ".dropsim.lock"

    def __init__(self, folder):
        self.path = Path(folder) / self.NAME
        self.held = False

    def holder(self):
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None

    def acquire(self):
        me = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                h = self.holder()
                pid = h.get("pid") if isinstance(h, dict) else None
                same_host = isinstance(h, dict) and h.get("host") == me["host"]
                if isinstance(pid, int) and (not same_host or _alive(pid)) and pid != me["pid"]:
                    where = "" if same_host else f" on {h.get('host')}"
                    raise FileProblem(
                        f"{self.path.parent}: another dropsim run (PID {pid}{where}) is writing "
                        f"this folder; wait for it, or use another -o folder. If no such run "
                        f"exists, delete {self.path}") from None
                if h is None and time.time() - self._mtime() < 5.0:
                    time.sleep(0.2)          # being written right now
                    continue
                self.path.unlink(missing_ok=True)     # stale: its holder is gone
                continue
            except OSError as exc:
                raise FileProblem(f"{self.path.parent}: cannot write to the folder "
                                  f"({exc.strerror or exc}); check its permissions or choose "
                                  "another -o folder") from None
            with os.fdopen(fd, "w") as fh:
                json.dump(me, fh)
            self.held = True
            return self
        raise FileProblem(f"{self.path}: could not take the lock; delete it if no dropsim run "
                          "is using the folder")

    def _mtime(self):
        try:
            return self.path.stat().st_mtime
        except OSError:
            return 0.0

    def release(self):
        if self.held:
            h = self.holder()
            if isinstance(h, dict) and h.get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


# ---------------------------------------------------------------------- memory
def memory_limit() -> int:
    """Bytes a run may plan to use: ``DROPSIM_MEMORY_LIMIT`` (bytes) when set, else 80 % of the
    memory available now (``MemAvailable``), else of the physical memory."""
    env = os.environ.get("DROPSIM_MEMORY_LIMIT")
    if env:
        try:
            return max(int(float(env)), 0)
        except ValueError:
            raise FileProblem(f"DROPSIM_MEMORY_LIMIT={env!r}: must be a number of bytes") \
                from None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(int(line.split()[1]) * 1024 * 0.8)
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") * 0.8)
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def _gib(n: float) -> str:
    return f"{n / 2 ** 30:.3g} GiB" if n >= 2 ** 30 else f"{n / 2 ** 20:.3g} MiB"


def check_memory(what: str, nbytes: float, fix: str, limit: int | None = None):
    """Refuse ``nbytes`` of ``what`` when more than the limit, with the estimate and the fix."""
    lim = memory_limit() if limit is None else limit
    if not nbytes <= lim:
        where = ("DROPSIM_MEMORY_LIMIT allows" if os.environ.get("DROPSIM_MEMORY_LIMIT") and
                 limit is None else "this machine has free")
        raise ResourceProblem(f"{what} needs about {_gib(nbytes)}, more than the {_gib(lim)} "
                              f"{where}; {fix}")


# ---------------------------------------------------------------------- headers
def png_header(path) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from a PNG's IHDR, without decoding."""
    p = regular_file(path, "PNG image")
    with open(p, "rb") as fh:
        head = fh.read(33)
    if len(head) < 33 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise FileProblem(f"{p}: not a PNG image (bad signature or header)")
    w, h, bits, ctype = struct.unpack(">IIBB", head[16:26])
    if w == 0 or h == 0:
        raise FileProblem(f"{p}: PNG header says {w}x{h}; the image is damaged")
    return w, h, bits, ctype


def npz_members(path, max_bytes: int) -> dict[str, tuple[np.dtype, tuple]]:
    """{name: (dtype, shape)} of the arrays in an ``.npz``, read from their headers only; refused
    when not a zip of .npy arrays, when an array holds Python objects, or when the arrays would
    take more than ``max_bytes`` once loaded (a zip bomb)."""
    p = regular_file(path, "array file (.npz)")
    out, total = {}, 0
    try:
        with zipfile.ZipFile(p) as z:
            for info in z.infolist():
                if not info.filename.endswith(".npy"):
                    raise FileProblem(f"{p}: member {info.filename!r} is not an array")
                with z.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                    elif version == (2, 0):
                        shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
                    else:
                        raise FileProblem(f"{p}: array {info.filename!r} has an unknown "
                                          f"format version {version}")
                if dtype.hasobject:
                    raise FileProblem(f"{p}: array {info.filename!r} holds Python objects; "
                                      "dropsim never writes those")
                total += int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
                out[info.filename[:-4]] = (dtype, tuple(shape))
    except (zipfile.BadZipFile, EOFError, ValueError, OSError, KeyError) as exc:
        if isinstance(exc, FileProblem):
            raise
        raise FileProblem(f"{p}: not a readable .npz ({type(exc).__name__}: {exc}); the file "
                          "is damaged or truncated") from None
    if total > max_bytes:
        raise FileProblem(f"{p}: its arrays would take {_gib(total)} once loaded, more than the "
                          f"{_gib(max_bytes)} expected; refusing to load it")
    return out
