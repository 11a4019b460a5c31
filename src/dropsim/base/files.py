"""Files written safely and images read back: the bottom of the layers (anything may import it).

Every file is written to a temporary name in its folder and renamed into place
(:func:`atomic_path`), so a crash never leaves a half-written file nor destroys the previous one.

Orientation: arrays are indexed [row j, column i] with v = (j + 0.5) / R; images on disk have
v = 1 at the top row (Blender, Unity, OpenGL-style UVs). ``read_*`` flip back.
"""

from __future__ import annotations

import contextlib
import json
import os
import struct
import tempfile
from pathlib import Path

import numpy as np

from .safety import writable_target

__all__ = ["atomic_path", "set_default_mode", "write_png", "read_png", "write_exr", "read_exr",
           "write_json", "glb_unpack", "glb_pack"]


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.
    ``path`` must be missing or a regular file (:func:`~dropsim.base.safety.writable_target`:
    never a device, pipe, socket, folder or link), checked before and again just before the
    rename."""
    path = writable_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix + ".part",
                               dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        set_default_mode(tmp)
        writable_target(path)        # (made meanwhile: a FIFO or link put there during the write)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def set_default_mode(path):
    """Give a file made by mkstemp (mode 0600) the usual mode for new files (0666 & ~umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


# ---------------------------------------------------------------------- PNG
def write_png(path, img, bits: int = 8, flip: bool = True, level: int | None = None) -> Path:
    """Write a (H, W), (H, W, 3) or (H, W, 4) image of floats in [0, 1] (or uint8/uint16 as is).

    ``bits`` 8 or 16. 16-bit colour is written with pypng (Pillow cannot). ``level``: zlib's
    compression level, 1 (fastest) to 9; None: zlib's default (6). The pixels are the same at
    every level.
    """
    import png

    a = np.asarray(img)
    if bits not in (8, 16):
        raise ValueError(f"bits={bits}: PNG depth must be 8 or 16")
    if a.dtype.kind == "f":
        if not np.isfinite(a).all():
            raise ValueError(f"{path}: image has NaN or infinite values")
        a = np.round(np.clip(a, 0.0, 1.0) * (2 ** bits - 1))
    a = a.astype(np.uint16 if bits == 16 else np.uint8)
    if flip:
        a = a[::-1]
    h, w = a.shape[:2]
    planes = 1 if a.ndim == 2 else a.shape[2]
    if planes not in (1, 2, 3, 4):
        raise ValueError(f"{path}: {planes} channels; PNG holds 1 to 4")
    writer = png.Writer(w, h, greyscale=planes <= 2, alpha=planes in (2, 4), bitdepth=bits,
                        compression=level)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer.write(fh, a.reshape(h, w * planes))
    return Path(path)


def read_png(path, flip: bool = True):
    """Read a PNG as (array of uint, bit depth); channels last."""
    import png

    try:
        w, h, rows, info = png.Reader(filename=str(path)).read()
        planes = info["planes"]
        a = np.vstack([np.asarray(r, dtype=np.uint16) for r in rows]).reshape(h, w, planes)
    except (png.Error, EOFError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable PNG ({exc}); the file is damaged or "
                         "truncated") from None
    if planes == 1:
        a = a[..., 0]
    if flip:
        a = a[::-1]
    bits = info["bitdepth"]
    return (a.astype(np.uint8) if bits <= 8 else a), bits


# ---------------------------------------------------------------------- EXR
def write_exr(path, channels: dict, flip: bool = True) -> Path:
    """Write float32 channels {name: (H, W) array} to a lossless (ZIP) EXR."""
    import OpenEXR

    data = {}
    for k, v in channels.items():
        v = np.asarray(v, dtype=np.float32)
        data[k] = np.ascontiguousarray(v[::-1] if flip else v)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, data) as f:
            f.write(str(tmp))
    return Path(path)


def read_exr(path, flip: bool = True) -> dict:
    """Read an EXR into {channel name: (H, W) float32}."""
    import OpenEXR

    out = {}
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            for name, ch in f.channels().items():
                a = np.asarray(ch.pixels, dtype=np.float32)
                out[name] = a[::-1].copy() if flip else a
    except (RuntimeError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable EXR ({exc}); the file is damaged or "
                         "truncated") from None
    return out


def write_json(path, obj) -> Path:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n")
    return Path(path)


# ---------------------------------------------------------------------- GLB container
def glb_unpack(data: bytes, where="GLB file"):
    """(json dict, binary chunk) of a binary glTF 2.0 file's bytes; ValueError if it is not one."""
    if len(data) < 20 or data[:4] != b"glTF":
        raise ValueError(f"{where}: not a binary glTF (GLB) file")
    _, version, total = struct.unpack_from("<4sII", data, 0)
    if version != 2 or total > len(data):
        raise ValueError(f"{where}: GLB version {version}, length {total}: not a whole glTF 2.0 "
                         "file")
    off, js, binary = 12, None, b""
    while off + 8 <= total:
        ln, kind = struct.unpack_from("<I4s", data, off)
        chunk = data[off + 8: off + 8 + ln]
        if kind == b"JSON":
            try:
                js = json.loads(chunk.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ValueError(f"{where}: its JSON chunk does not read ({exc})") from None
        elif kind == b"BIN\x00":
            binary = chunk
        off += 8 + ln
    if not isinstance(js, dict):
        raise ValueError(f"{where}: GLB file without a JSON chunk")
    return js, binary


def glb_pack(gltf: dict, binary: bytes) -> bytes:
    """The bytes of a binary glTF 2.0 file with one JSON and one BIN chunk."""
    js = json.dumps(gltf, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    binary = binary + b"\x00" * (-len(binary) % 4)
    total = 12 + 8 + len(js) + (8 + len(binary) if binary else 0)
    out = struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
    if binary:
        out += struct.pack("<I4s", len(binary), b"BIN\x00") + binary
    return out
