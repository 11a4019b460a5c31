"""`dropsim view [SCENE.toml | MESH | --builtin NAME]`: the simulation live in the browser."""

from __future__ import annotations

import asyncio
import signal
from pathlib import Path

import typer

from . import common
from .common import console, user_errors

MESH_SUFFIXES = {".obj", ".ply", ".stl", ".gltf", ".glb", ".off"}


def mesh_scene(path: Path):
    """A scene for a bare mesh file: the mesh as it is (metres, +Y up), the bunny's material,
    10 mm/h of rain over its footprint, no wind."""
    from ..geometry.load import load_mesh
    from ..io.scenefile import parse_scene
    from ..io.builtins import RAIN_MATERIAL

    mesh = load_mesh(str(path))
    v = mesh.vertices
    lo, hi = v.min(0), v.max(0)
    ext = hi - lo
    size = max(float(ext[[0, 2]].max()), 1e-3)
    data = {"name": path.stem[:64] or "mesh",
            "description": f"{path.name} under 10 mm/h rain",
            "simulation": {"fps": 30, "substeps": 33, "capacity": 20000,
                           "surface": {"trail_subdivision": 1, "coalesce_every": 2}},
            "bodies": [{"name": "body", "mesh": str(path.resolve()), "resolution": 512,
                        "material": dict(RAIN_MATERIAL)}],
            "emitters": [{"type": "rain", "intensity": 10.0,
                          "height": float(hi[1] + max(0.3, ext[1])),
                          "size": [1.1 * size, 1.1 * size],
                          "center": [float(0.5 * (lo[0] + hi[0])), float(0.5 * (lo[2] + hi[2]))]}]}
    return parse_scene(data, path.parent, name=data["name"], source=str(path))


def load_target(target: str | None, builtin: str | None):
    """(SceneSpec, note) for what the user named."""
    from ..io.scenefile import SceneError, load_scene
    from ..io.builtins import builtin_scene

    if (target is None) == (builtin is None):
        raise typer.BadParameter("give a scene file, a mesh file or --builtin NAME (one of them)")
    if builtin is not None:
        specs = builtin_scene(builtin)
        note = (f"built-in scene {builtin!r} has {len(specs)} variants; showing the first, "
                f"{specs[0].name!r}") if len(specs) > 1 else ""
        return specs[0], note
    p = Path(target)
    if not p.exists():
        raise SceneError(f"{p}: no such file (give a scene .toml, a mesh file, or --builtin "
                         "NAME; `dropsim scenes` lists the built-in scenes)")
    if p.suffix.lower() == ".toml":
        return load_scene(p), ""
    if p.suffix.lower() in MESH_SUFFIXES:
        return mesh_scene(p), "a bare mesh: 10 mm/h of rain over it (change it on the page)"
    raise SceneError(f"{p}: not a scene (.toml) or a mesh file "
                     f"({', '.join(sorted(MESH_SUFFIXES))})")


def main(target: str = typer.Argument(None, help="A scene file (.toml) or a mesh file.",
                                      show_default=False),
         builtin: str = typer.Option(None, "--builtin", "-b", help="A built-in scene "
                                     "(`dropsim scenes` lists them)."),
         port: int = typer.Option(0, "--port", help="Port to listen on (0: a free one)."),
         host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on; other "
                                  "than this machine's loopback, anyone who can reach it can "
                                  "drive the simulation."),
         open_browser: bool = typer.Option(False, "--open", help="Open the page in a browser."),
         resolution: int = typer.Option(512, "--resolution", help="Most texels a side of the "
                                        "live maps (the scene's own resolution if lower)."),
         paused: bool = typer.Option(False, "--paused", help="Start paused."),
         device: str = typer.Option(None, "--device", help="Engine: a Warp device (cpu, cuda:0) or wgpu (WGSL on the WebGPU adapter wgpu picks)."),
         out: Path = typer.Option(Path("out/view"), "-o", "--out", help="Folder for what the "
                                  "page's save buttons write."),
         client: bool = typer.Option(False, "--client", help="Simulate in the page on WebGPU "
                                     "(dropsim's WGSL programs in the browser); this server "
                                     "only hands out the files.")):
    """Run a scene live and watch and steer it in the browser (three.js, WebSocket)."""
    if not 0 <= port <= 65535:
        raise typer.BadParameter(f"{port}: must be in [0, 65535]", param_hint="--port")
    if not 8 <= resolution <= 4096:
        raise typer.BadParameter(f"{resolution}: must be in [8, 4096]", param_hint="--resolution")
    with user_errors():
        from ..viewer.server import static_files
        from ..viewer.session import LiveSim

        static_files()                     # the front end is there, or say how to get it
        spec, note = load_target(target, builtin)
        if note:
            console.print(note)
        if host not in ("127.0.0.1", "localhost", "::1"):
            console.print(f"[yellow]warning:[/] listening on {host}: anyone who can reach this "
                          "address can drive the simulation and download what it saved")
        console.print(f"baking and starting {spec.name!r}...")
        if client:
            from ..viewer.client import ClientServer

            server = ClientServer(spec, host, port, resolution)
            for n in server.notes:
                console.print(f"note: {n}")
            asyncio.run(_serve_files(server, open_browser))
        else:
            sim = LiveSim(spec, resolution=resolution, device=device, out_dir=out)
            asyncio.run(_serve(sim, host, port, paused, open_browser))
    # stopped: what the page saved is on disk (written whole, then renamed) and the server is
    # closed; the command line may leave without the interpreter's teardown (common.leave_now)
    common.LEAVE_AT_ONCE = True


async def _serve(sim, host, port, paused, open_browser):
    from ..viewer.server import Viewer

    await _until_stopped(Viewer(sim, host, port, paused), open_browser)


async def _serve_files(server, open_browser):
    await _until_stopped(server, open_browser, " (the page simulates; Ctrl-C to stop)")


async def _until_stopped(v, open_browser, what="  (Ctrl-C to stop)"):
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for s in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(s, stop.set)
    url = await v.start()
    console.print(f"dropsim view: {url}{what}", highlight=False)
    if open_browser:
        import webbrowser

        webbrowser.open(url)
    try:
        await stop.wait()
    finally:
        await v.stop()
        console.print("stopped")
