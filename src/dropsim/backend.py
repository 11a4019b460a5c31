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


def host_write(arr, values, where=Ellipsis):
    """``arr[where] = values`` for a Warp array, between launches (``values`` cast to its
    dtype): in place on the host, where a launch reads the arrays only while it runs (an
    ``assign`` stages a copy, about 0.1 ms a call, and some arrays are written every step);
    on a GPU an upload, through a host copy of the whole array for a part of it."""
    import numpy as np

    if arr.device.is_cpu:
        arr.numpy()[where] = values
    elif where is Ellipsis:
        arr.assign(np.asarray(values))
    else:
        a = arr.numpy().copy()
        a[where] = values
        arr.assign(a)
