"""Warp set-up in one place: a quiet import, one-time init and the device argument."""

from __future__ import annotations

import functools
import os
import sys
import tempfile

_KNOWN_NOISE = ("Could not find or load the NVIDIA CUDA driver",)


@functools.lru_cache(maxsize=None)
def warp():
    """Import and initialise Warp once, without its banner, module-load lines or the CUDA-driver
    warning on a machine with no GPU (other messages printed during init are passed on)."""
    import warp as wp

    wp.config.log_level = getattr(wp, "LOG_WARNING", 30)
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        for line in tmp.read().decode(errors="replace").splitlines():
            if line.strip() and not any(k in line for k in _KNOWN_NOISE):
                print(line, file=sys.stderr)
    return wp


def device(name: str | None = None):
    """Resolve a device name ("cpu", "cuda", "cuda:0"; None means Warp's default)."""
    wp = warp()
    return wp.get_device(name) if name is not None else wp.get_preferred_device()


def cuda_available() -> bool:
    return warp().get_cuda_device_count() > 0
