"""The WebGPU engine: one adapter and device, WGSL programs by file name, buffers, dispatch.

``engine()`` picks an adapter the first time it is called and keeps it for the process:
discrete GPU, then integrated, then virtual, then CPU (Mesa's lavapipe on a machine without a
GPU); among equals Vulkan, Metal and Direct3D 12 before OpenGL. ``DROPSIM_WGPU_ADAPTER`` (a
part of the adapter's name, any case) picks one by name instead. ``Engine.name`` says which
adapter it got.

A program is one ``wgsl/NAME.wgsl`` file with one ``@compute`` entry point ``main``, its
bindings in group 0, numbered in the order :meth:`Engine.run` takes them. Dispatches are
recorded into one command encoder until :meth:`Engine.flush` (or a read) submits them, so a
sequence of passes costs one submission.
"""

from __future__ import annotations

import functools
import os
import threading
from pathlib import Path

import numpy as np

from ..base.safety import UserError

__all__ = ["Engine", "EngineError", "engine", "wgsl_source", "line_groups", "WGSL_DIR",
           "ADAPTER_ORDER", "INCLUDE", "MAX_GROUPS"]

#: the WGSL files (the browser package loads the same files)
WGSL_DIR = Path(__file__).with_name("wgsl")

#: adapter types in the order they are preferred
ADAPTER_ORDER = ("DiscreteGPU", "IntegratedGPU", "VirtualGPU", "CPU")
_BACKEND_ORDER = ("Vulkan", "Metal", "D3D12")


class EngineError(UserError, RuntimeError):
    """No WebGPU here (no wgpu, no adapter, an adapter name that matches none), or a program
    that does not build: one line that says which and what to do (the command line prints it
    as an error, exit code 2)."""


#: a line that includes another file of ``wgsl/`` (WGSL has no imports; the browser package
#: resolves the same line the same way)
INCLUDE = "//! include "


def wgsl_source(name: str, _seen=None) -> str:
    """The text of ``wgsl/NAME.wgsl`` with each ``//! include FILE.wgsl`` line replaced by
    that file's text (once a program; includes may include)."""
    seen = set() if _seen is None else _seen
    path = WGSL_DIR / (name if name.endswith(".wgsl") else f"{name}.wgsl")
    if not path.is_file():
        raise EngineError(f"no WGSL program {name!r} (looked for {path})")
    out = []
    for line in path.read_text().splitlines():
        if line.startswith(INCLUDE):
            inc = line[len(INCLUDE):].strip()
            if inc not in seen:
                seen.add(inc)
                out.append(wgsl_source(inc, seen))
            continue
        out.append(line)
    return "\n".join(out) + "\n"


def _wgpu():
    try:
        import wgpu
    except ImportError as exc:
        raise EngineError(
            f"the WebGPU engine needs the wgpu package ({exc}): pip install wgpu; on a machine "
            "without a GPU also a Vulkan driver that runs on the CPU (Debian/Ubuntu: apt install "
            "mesa-vulkan-drivers)") from None
    return wgpu


def _rank(info: dict) -> tuple:
    kind = str(info.get("adapter_type", ""))
    backend = str(info.get("backend_type", ""))
    return (ADAPTER_ORDER.index(kind) if kind in ADAPTER_ORDER else len(ADAPTER_ORDER),
            _BACKEND_ORDER.index(backend) if backend in _BACKEND_ORDER else len(_BACKEND_ORDER))


def _label(info: dict) -> str:
    return (f"{info.get('device') or info.get('vendor') or 'unknown adapter'} "
            f"({info.get('backend_type', '?')}, {info.get('adapter_type', '?')})")


def _locked(method):
    """Run an Engine method under the engine's lock: the maps painted in one thread and the
    physics stepped in another record into the one encoder in turn, each thread's commands
    in its own order."""
    @functools.wraps(method)
    def wrapper(self, *a, **k):
        with self._lock:
            return method(self, *a, **k)
    return wrapper


class Engine:
    """One WebGPU device: programs, buffers and dispatches (see the module docstring). Its
    methods may be called from several threads (they take the engine's lock)."""

    def __init__(self, want: str | None = None):
        wgpu = self.wgpu = _wgpu()
        try:
            adapters = list(wgpu.gpu.enumerate_adapters_sync())
        except Exception as exc:          # noqa: BLE001 (the driver's own error, named)
            raise EngineError(f"WebGPU found no adapter: {exc}") from None
        infos = [dict(a.info) for a in adapters]
        if want:
            pick = [k for k, i in enumerate(infos) if want.lower() in _label(i).lower()]
            if not pick:
                names = "; ".join(_label(i) for i in infos) or "none"
                raise EngineError(f"DROPSIM_WGPU_ADAPTER={want!r} matches no adapter (there "
                                  f"are: {names})")
        else:
            pick = sorted(range(len(infos)), key=lambda k: _rank(infos[k]))
        if not pick:
            raise EngineError("WebGPU found no adapter: install a GPU driver, or a Vulkan "
                              "driver that runs on the CPU (Debian/Ubuntu: apt install "
                              "mesa-vulkan-drivers)")
        self.adapter = adapters[pick[0]]
        self.info = infos[pick[0]]
        self.name = _label(self.info)
        lim = self.adapter.limits
        self.device = self.adapter.request_device_sync(required_limits={
            "max-storage-buffers-per-shader-stage":
                lim["max-storage-buffers-per-shader-stage"],
            "max-storage-buffer-binding-size": lim["max-storage-buffer-binding-size"],
            "max-buffer-size": lim["max-buffer-size"]})
        self.max_storage = int(lim["max-storage-buffers-per-shader-stage"])
        self._programs = {}
        self._lock = threading.RLock()
        self._encoder = None
        self._pass = None
        self.dispatches = 0

    # ------------------------------------------------------------------ programs
    def source(self, name: str) -> str:
        """The WGSL text of program ``name`` (``wgsl/NAME.wgsl``), its includes resolved."""
        return wgsl_source(name)

    @_locked
    def program(self, name: str):
        """The compute pipeline of ``wgsl/NAME.wgsl`` (built once)."""
        p = self._programs.get(name)
        if p is None:
            try:
                module = self.device.create_shader_module(code=self.source(name), label=name)
                p = self.device.create_compute_pipeline(
                    layout="auto", compute={"module": module, "entry_point": "main"},
                    label=name)
            except EngineError:
                raise
            except Exception as exc:      # noqa: BLE001 (the compiler's message, named)
                raise EngineError(f"WGSL program {name!r} does not build: {exc}") from None
            self._programs[name] = p
        return p

    # ------------------------------------------------------------------ buffers
    @_locked
    def buffer(self, data=None, *, size: int | None = None):
        """A storage buffer (readable, writable, copyable) holding ``data`` (a numpy array,
        its bytes as they are) or ``size`` zero bytes."""
        u = self.wgpu.BufferUsage
        usage = u.STORAGE | u.COPY_SRC | u.COPY_DST
        if data is not None:
            a = np.ascontiguousarray(data)
            if a.nbytes == 0:
                a = np.zeros(4, np.uint8)
            return self.device.create_buffer_with_data(data=memoryview(a).cast("B"),
                                                       usage=usage)
        return self.device.create_buffer(size=max(int(size), 4), usage=usage)

    @_locked
    def uniform(self, *values) -> object:
        """A uniform buffer of 32-bit values (ints as i32, floats as f32, in order), padded
        to 16 bytes."""
        words = []
        for v in values:
            if isinstance(v, (bool, int, np.integer)):
                words.append(np.array([v], np.int32).view(np.uint32)[0])
            else:
                words.append(np.array([v], np.float32).view(np.uint32)[0])
        while len(words) % 4:
            words.append(np.uint32(0))
        u = self.wgpu.BufferUsage
        return self.device.create_buffer_with_data(
            data=memoryview(np.array(words, np.uint32)).cast("B"),
            usage=u.UNIFORM | u.COPY_DST)

    @_locked
    def write(self, buf, data):
        """Copy a numpy array into ``buf`` (after the dispatches recorded so far)."""
        self.flush()
        a = np.ascontiguousarray(data)
        self.device.queue.write_buffer(buf, 0, memoryview(a).cast("B"))

    @_locked
    def write_at(self, buf, offset: int, data):
        """Copy a numpy array into ``buf`` from byte ``offset`` (after the dispatches recorded
        so far)."""
        self.flush()
        a = np.ascontiguousarray(data)
        self.device.queue.write_buffer(buf, int(offset), memoryview(a).cast("B"))

    @_locked
    def read(self, buf, dtype, shape) -> np.ndarray:
        """``buf``'s bytes as a numpy array of ``dtype`` and ``shape`` (submits what is
        recorded, waits for it)."""
        self.flush()
        n = int(np.prod(shape)) * np.dtype(dtype).itemsize
        raw = self.device.queue.read_buffer(buf, 0, n)
        return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()

    # ------------------------------------------------------------------ dispatch
    @_locked
    def run(self, name: str, groups, *bindings):
        """Record one dispatch of program ``name`` over ``groups`` workgroups ((x, y, z),
        missing ones 1), binding ``bindings`` to group 0's bindings 0, 1, ... in order (a
        uniform buffer where the program declares one)."""
        p = self.program(name)
        layout = p.get_bind_group_layout(0)
        entries = [{"binding": k, "resource": {"buffer": b, "offset": 0, "size": b.size}}
                   for k, b in enumerate(bindings)]
        try:
            bg = self.device.create_bind_group(layout=layout, entries=entries)
        except Exception as exc:          # noqa: BLE001
            raise EngineError(f"{name}: its {len(bindings)} bindings do not fit the "
                              f"program: {exc}") from None
        if self._encoder is None:
            self._encoder = self.device.create_command_encoder()
        if self._pass is None:
            self._pass = self._encoder.begin_compute_pass()
        g = tuple(int(x) for x in groups) + (1, 1)
        self._pass.set_pipeline(p)
        self._pass.set_bind_group(0, bg)
        self._pass.dispatch_workgroups(max(g[0], 1), max(g[1], 1), max(g[2], 1))
        self.dispatches += 1

    def _outside_pass(self):
        if self._encoder is None:
            self._encoder = self.device.create_command_encoder()
        if self._pass is not None:
            self._pass.end()
            self._pass = None
        return self._encoder

    @_locked
    def copy(self, src, dst, nbytes: int | None = None):
        """Record a copy of ``nbytes`` (all of ``src``) from ``src`` to ``dst``, in order with
        the dispatches."""
        n = src.size if nbytes is None else int(nbytes)
        self._outside_pass().copy_buffer_to_buffer(src, 0, dst, 0, n)

    @_locked
    def clear(self, buf):
        """Record zeroing ``buf``, in order with the dispatches."""
        self._outside_pass().clear_buffer(buf, 0, buf.size)

    @_locked
    def flush(self):
        """Submit the dispatches recorded so far."""
        if self._encoder is not None:
            if self._pass is not None:
                self._pass.end()
            self.device.queue.submit([self._encoder.finish()])
            self._encoder = self._pass = None


#: the most workgroups a dispatch takes along one axis (WebGPU's default limit)
MAX_GROUPS = 65535


def line_groups(n: int, per: int = 64) -> tuple:
    """Workgroups for ``n`` invocations of a program whose workgroups are ``per`` wide and
    that numbers them ``g.y * 65535 * per + g.x`` (x up to :data:`MAX_GROUPS`, then y)."""
    g = (max(int(n), 1) + per - 1) // per
    return (min(g, MAX_GROUPS), (g + MAX_GROUPS - 1) // MAX_GROUPS, 1)


_ENGINE: dict = {}


def engine() -> Engine:
    """The process's engine (made at the first call; see the module docstring)."""
    want = os.environ.get("DROPSIM_WGPU_ADAPTER", "").strip() or None
    e = _ENGINE.get(want)
    if e is None:
        e = _ENGINE[want] = Engine(want)
    return e
