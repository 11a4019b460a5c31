"""How many threads dropsim's own work may use, and the pool it runs side-by-side work in.

The maps' image passes have independent halves (the height's blur and closing, and the
coverage's): with two threads or more they run at once (OpenCV, numpy's ufuncs and Warp's CPU
launches let go of the interpreter lock while they work), with one they run in turn; the
result is the same bit for bit. The default is the number of cores this process may run on;
``DROPSIM_THREADS`` or :func:`set_threads` (``--threads`` on the command line) change it.
"""

from __future__ import annotations

import contextlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["threads", "set_threads", "side_by_side", "at_once", "alone", "background",
           "MAX_THREADS", "BACKGROUND_NICE"]

#: the most threads dropsim takes
MAX_THREADS = 256

_lock = threading.Lock()
_state: dict = {"n": None, "pool": None}
_local = threading.local()              # (alone(): this thread's own count)


def _cores() -> int:
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return max(os.cpu_count() or 1, 1)


def _check(n, where) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_THREADS:
        raise ValueError(f"{where} = {n!r}: give a whole number of threads in "
                         f"[1, {MAX_THREADS}] (1: everything in turn)")
    return n


def threads() -> int:
    """The threads dropsim's own work may use (set, else ``DROPSIM_THREADS``, else the cores;
    1 inside :func:`alone`)."""
    mine = getattr(_local, "n", None)
    if mine is not None:
        return mine
    if _state["n"] is None:
        env = os.environ.get("DROPSIM_THREADS", "").strip()
        if env:
            try:
                value = int(env)
            except ValueError:
                value = env
            _state["n"] = _check(value, "DROPSIM_THREADS")
        else:
            _state["n"] = _cores()
    return _state["n"]


def set_threads(n: int | None) -> int:
    """Use ``n`` threads from now on (None: the default again); returns the number in use."""
    with _lock:
        _state["n"] = None if n is None else _check(n, "threads")
        pool, _state["pool"] = _state["pool"], None
    if pool is not None:
        pool.shutdown(wait=True)
    return threads()


#: how much lower than the caller's a helper thread's priority is (Linux nice steps): the
#: thread that steps the physics goes first, the maps painted ahead, a pass's second half and
#: the file writer take the time it leaves (the next frame's physics is on the critical path
#: when the maps are quicker; when they are slower the physics ends early and leaves them
#: the cores)
BACKGROUND_NICE = 5


def background():
    """Lower the calling thread's priority by :data:`BACKGROUND_NICE` (Linux; elsewhere a
    no-op): for threads that work beside the one stepping the scene. Only the thread is
    affected (Linux priorities are per thread); it is never raised again (that would need
    privileges), so call it in threads of dropsim's own only."""
    try:
        tid = threading.get_native_id()
        now = os.getpriority(os.PRIO_PROCESS, tid)
        os.setpriority(os.PRIO_PROCESS, tid, min(now + BACKGROUND_NICE, 19))
    except (AttributeError, OSError):
        pass


def _pool() -> ThreadPoolExecutor:
    with _lock:
        if _state["pool"] is None:
            _state["pool"] = ThreadPoolExecutor(max_workers=threads(),   # (calls nest)
                                                thread_name_prefix="dropsim",
                                                initializer=background)
        return _state["pool"]


@contextlib.contextmanager
def alone():
    """Inside the block, the calling thread's dropsim work runs in turn (one thread), as with
    ``set_threads(1)``; other threads keep theirs."""
    before = getattr(_local, "n", None)
    _local.n = 1
    try:
        yield
    finally:
        _local.n = before


def side_by_side(fn, *args_list):
    """``[fn(*args) for args in args_list]``, run as :func:`at_once` runs calls."""
    return at_once(*[(lambda a=a: fn(*a)) for a in args_list])


def at_once(*calls):
    """``[call() for call in calls]``, the first in this thread and the others in the pool at
    the same time (in turn with one thread). An exception is raised here, after every call
    has ended."""
    if threads() == 1 or len(calls) < 2:
        return [c() for c in calls]
    futures = [_pool().submit(c) for c in calls[1:]]
    try:
        first = calls[0]()
    finally:
        rest, err = [], None
        for f in futures:
            try:
                rest.append(f.result())
            except BaseException as exc:      # noqa: BLE001 (raised below, after the others)
                err = err or exc
    if err is not None:
        raise err
    return [first] + rest
