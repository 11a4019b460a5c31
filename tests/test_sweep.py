"""`dropsim sweep`: variants of a scene through dask.distributed. The runs are the same bytes
as running each variant alone; an interrupted sweep finishes only what is missing; a failing
variant is reported while the others complete; bad keys and values get the scene file's
messages; --print-commands prints command lines that run."""

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dropsim import sweep as S
from dropsim.cli.main import app
from dropsim.io.run import read_manifest, run_to_folder
from dropsim.io.scenefile import parse_scene
from conftest import records

SCENE = """name = "plate-rain"
[simulation]
fps = 30
substeps = 10
frames = FRAMES
capacity = CAPACITY
[environment]
kill_plane = -0.5
[[bodies]]
name = "plate"
mesh = "builtin:plane"
scale = 0.2
rotate = [0, 0, 30]
resolution = 64
[bodies.material]
mu_kinetic = 0.02
pinning = 0.2
[[emitters]]
type = "rain"
intensity = 50.0
height = 0.3
size = [0.2, 0.2]
"""


def scene_file(tmp_path, frames=4, capacity=4000):
    p = tmp_path / "rain.toml"
    p.write_text(SCENE.replace("FRAMES", str(frames)).replace("CAPACITY", str(capacity)))
    return p


def files_of(run: Path):
    """What must be identical: maps, air droplets, meshes, and the per-frame budgets."""
    out = {}
    for f in sorted(run.iterdir()):
        if f.suffix in (".png", ".exr", ".npz", ".obj", ".glb") and f.name != "state.npz":
            out[f.name] = f.read_bytes()
    out["budgets"] = json.dumps([(r["counts"], r["mass_budget"]) for r in records(run)])
    return out


@pytest.mark.slow
def test_four_variants_on_two_workers_are_the_runs_each_variant_makes_alone(tmp_path):
    p = scene_file(tmp_path)
    out = tmp_path / "sweep"
    r = CliRunner().invoke(app, ["sweep", str(p), "--set", "environment.wind=[0,0,0];[2,0,1]",
                                 "--set", "emitters.0.intensity=20;80", "--workers", "2",
                                 "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "2 workers" in r.output and "dashboard http" in r.output
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["workers"] == 2 and len(rec["variants"]) == 4
    names = [v["name"] for v in rec["variants"]]
    assert names == ["0000-wind=0,0,0_intensity=20", "0001-wind=0,0,0_intensity=80",
                     "0002-wind=2,0,1_intensity=20", "0003-wind=2,0,1_intensity=80"]
    base = S.load_table(p)
    for v, (w, i) in zip(rec["variants"], [([0, 0, 0], 20), ([0, 0, 0], 80), ([2, 0, 1], 20),
                                            ([2, 0, 1], 80)]):
        assert v["status"] == "done" and v["changes"] == {"environment.wind": w,
                                                          "emitters.0.intensity": i}
        assert v["mass_landed"] > 0 and v["counts"]["surface"] >= 0 and v["wall_s"] > 0
        # the same variant alone, in this process
        data = json.loads(json.dumps(base))
        data["environment"]["wind"] = w
        data["emitters"][0]["intensity"] = i
        spec = parse_scene(data, p.parent, name="rain", source=str(p))
        alone = tmp_path / "alone" / v["name"]
        run_to_folder(spec, alone)
        a, b = files_of(out / v["name"]), files_of(alone)
        assert a.keys() == b.keys() and len(a) > 10
        for k in a:
            assert a[k] == b[k], (v["name"], k)
    # more rain lands more water; the budgets differ between variants
    landed = [v["mass_landed"] for v in rec["variants"]]
    assert landed[1] > landed[0] and landed[3] > landed[2]
    assert (out / "sheet.png").stat().st_size > 5000 and rec["sheet"].startswith(str(out))


@pytest.mark.slow
def test_an_interrupted_sweep_finishes_only_what_was_missing(tmp_path):
    p = scene_file(tmp_path, frames=40)
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "dropsim", "sweep", str(p), "--set",
           "emitters.0.intensity=10;20;30;40", "--workers", "2", "--no-sheet", "-o", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    t0 = time.time()
    done = []
    while time.time() - t0 < 240:
        try:
            rec = json.loads((out / "sweep.json").read_text())
            done = [v["name"] for v in rec["variants"] if v["status"] == "done"]
        except (OSError, ValueError):
            pass
        if done:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)              # the sweep and its workers, mid-way
    proc.wait(30)
    assert done and len(done) < 4, done
    stamps = {n: (out / n / "manifest.json").stat().st_mtime_ns for n in done}
    r = CliRunner().invoke(app, ["sweep", str(p), "--set", "emitters.0.intensity=10;20;30;40",
                                 "--workers", "2", "--no-sheet", "-o", str(out)])
    assert r.exit_code == 0, r.output
    rec = json.loads((out / "sweep.json").read_text())
    assert all(v["status"] == "done" and v["frames"] == 40 for v in rec["variants"]), rec["variants"]
    for v in rec["variants"]:
        if v["name"] in done:                         # finished before: left alone
            assert v["state_before"] == "done"
            assert (out / v["name"] / "manifest.json").stat().st_mtime_ns == stamps[v["name"]]
        else:      # unfinished, or finished by its worker after the last record: either way
            assert v["state_before"] in ("fresh", "resume", "restart", "done")
    assert sum(v["state_before"] != "done" for v in rec["variants"]) >= 1   # some had to run
    assert f"({len(done)} were already)" in r.output or "were already" in r.output


@pytest.mark.slow
def test_a_failing_variant_is_reported_and_the_others_complete(tmp_path):
    p = scene_file(tmp_path)
    out = tmp_path / "sweep"
    # 3 droplets of capacity cannot hold one step of 80 mm/h rain: found when it runs
    r = CliRunner().invoke(app, ["sweep", str(p), "--set", "simulation.capacity=4000;3",
                                 "--workers", "2", "--no-sheet", "-o", str(out)])
    assert r.exit_code == 1, r.output
    rec = json.loads((out / "sweep.json").read_text())
    ok, bad = rec["variants"]
    assert ok["status"] == "done" and bad["status"] == "failed"
    assert "capacity" in bad["error"] and rec["failed"] == 1
    assert "failed:" in r.output and "capacity" in r.output
    assert "[simulation] capacity" in " ".join(r.output.split())     # not eaten as markup


@pytest.mark.parametrize("args, says", [
    (["--set", "environment.wnd=[1,0,0]"], "wnd"),
    (["--set", "emitters.3.intensity=5"], "emitters.3"),
    (["--set", "environment.wind=[1,2]"], "wind"),
    (["--set", "bodies.0.material.mu_kinetic=-1;0.1"], "mu_kinetic"),
    (["--set", "emitters.0.intensity=[1,2"], "not a TOML value"),
    (["--set", "environment.wind"], "KEY=VALUE"),
    (["--set", "environment..wind=1"], "key path"),
    (["--set", "bodies.x.scale=2"], "a list"),
    (["--set", "environment.wind=[0,0,0];[1,0,0]", "--set", "emitters.0.intensity=1;2;3",
      "--zip"], "as many values"),
    ([], "nothing to sweep"),
])
def test_bad_keys_and_values_get_the_scene_file_messages_before_anything_runs(tmp_path, args,
                                                                              says):
    p = scene_file(tmp_path)
    out = tmp_path / "sweep"
    r = CliRunner().invoke(app, ["sweep", str(p), *args, "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert says in r.output and "error" in r.output
    assert not out.exists()                               # nothing ran, nothing written


@pytest.mark.slow
def test_print_commands_writes_scene_files_whose_commands_run(tmp_path):
    p = scene_file(tmp_path, frames=2)
    out = tmp_path / "sweep"
    r = CliRunner().invoke(app, ["sweep", str(p), "--set", "bodies.0.material.mu_kinetic=0.01",
                                 "--set", "bodies.0.material.mu_kinetic=0.3", "--print-commands",
                                 "-o", str(out)])
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.output.splitlines() if ln.startswith("dropsim simulate")]
    assert len(lines) == 2
    argv = shlex.split(lines[1])
    res = subprocess.run([sys.executable, "-m", "dropsim", *argv[1:]], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    man = read_manifest(Path(argv[argv.index("-o") + 1]))
    assert man["frames"] == 2 and man["scene_data"]["bodies"][0]["material"]["mu_kinetic"] == 0.3


def test_a_sweep_file_and_an_existing_scheduler(tmp_path):
    from distributed import LocalCluster

    p = scene_file(tmp_path, frames=2)
    sw = tmp_path / "winds.toml"
    sw.write_text('scene = "rain.toml"\nmode = "zip"\n[set]\n"environment.wind" = '
                  '[[0, 0, 0], [1, 0, 0]]\n"simulation.seed" = [1, 2]\n'
                  '[[variants]]\n"bodies.0.rotate" = [0, 0, 10]\n')
    base, _, variants = S.plan_file(sw)
    assert base == p.resolve() and len(variants) == 3
    assert variants[1].changes == {"environment.wind": [1, 0, 0], "simulation.seed": 2}
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster:
        r = CliRunner().invoke(app, ["sweep", str(sw), "--scheduler", cluster.scheduler_address,
                                     "--no-sheet", "-o", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert rec["scheduler"] == cluster.scheduler_address and rec["workers"] == 1
    assert [v["status"] for v in rec["variants"]] == ["done"] * 3
    m = read_manifest(tmp_path / "out" / rec["variants"][2]["name"])
    assert m["scene_data"]["bodies"][0]["rotate"] == [0, 0, 10]
    r = CliRunner().invoke(app, ["sweep", str(sw), "--set", "x=1", "-o", str(tmp_path / "o2")])
    assert r.exit_code == 2 and "sweep file" in r.output


def _unwrap_child(conn):
    from dropsim.geometry import shapes

    try:
        m = shapes.icosphere(radius=0.1, subdivisions=1)
        conn.send(("ok", len(m.uvs)))
    except Exception as exc:                      # pragma: no cover (the failure reported)
        conn.send(("error", repr(exc)))


def test_meshes_unwrap_in_a_daemonic_worker_process():
    """Dask's and process pools' workers are daemonic and may not start children; the bake's
    guarded xatlas child then runs in-process instead of failing."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    a, b = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_unwrap_child, args=(b,), daemon=True)
    p.start()
    assert a.poll(120)
    kind, n = a.recv()
    p.join(10)
    assert kind == "ok" and n > 0, n


@pytest.mark.slow
def test_a_sweep_over_a_mesh_that_needs_unwrapping(tmp_path):
    p = tmp_path / "ico.toml"
    p.write_text('name = "ico"\n[simulation]\nfps = 30\nsubsteps = 5\nframes = 1\n'
                 'capacity = 100\n[[bodies]]\nname = "ball"\nmesh = "builtin:icosphere"\n'
                 'scale = 0.05\nresolution = 32\n')
    r = CliRunner().invoke(app, ["sweep", str(p), "--set", "bodies.0.material.mu_kinetic=0;0.1",
                                 "--workers", "2", "--no-sheet", "-o", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "o" / "sweep.json").read_text())
    assert [v["status"] for v in rec["variants"]] == ["done", "done"]


@pytest.mark.slow
def test_a_folder_with_another_sweep_is_refused_unless_overwrite(tmp_path):
    p = scene_file(tmp_path, frames=1)
    out = tmp_path / "sweep"
    args = ["sweep", str(p), "--workers", "1", "--no-sheet", "-o", str(out)]
    assert CliRunner().invoke(app, args + ["--set", "emitters.0.intensity=10;20"]).exit_code == 0
    before = (out / "sweep.json").read_text()
    r = CliRunner().invoke(app, args + ["--set", "emitters.0.intensity=30"])
    assert r.exit_code == 2 and "holds another sweep" in r.output and "--overwrite" in r.output
    assert (out / "sweep.json").read_text() == before            # the earlier record is kept
    r = CliRunner().invoke(app, args + ["--set", "emitters.0.intensity=30", "--overwrite"])
    assert r.exit_code == 0, r.output
    assert sorted(f.name for f in out.iterdir() if f.name[:1].isdigit()) == ["0000-intensity=30"]


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path):
    p = scene_file(tmp_path, frames=1)
    variants = S.plan(S.load_table(p), tmp_path, {"emitters.0.intensity": [5]})
    with pytest.raises(S.SweepError) as e:
        S.run_sweep(variants, tmp_path / "o", tmp_path, "rain", str(p),
                    scheduler="tcp://127.0.0.1:9", connect_timeout=1.0)
    assert "cannot reach a Dask scheduler" in str(e.value)
    assert "leave out --scheduler" in str(e.value)
    assert not (tmp_path / "o").exists()                      # nothing written


@pytest.mark.slow
@pytest.mark.parametrize("there", [False, True])
def test_a_ctrl_c_between_the_cluster_and_the_first_variant_leaves_no_folder_behind(
        tmp_path, there):
    """A Ctrl-C that lands after the cluster is up, while the sweep writes its scene files
    (no variant sent yet): the folder this sweep made is removed, so "nothing was run or
    written" is true; into a folder that was there, the message says what it now holds.
    (Each in a process of its own, as a sweep that is interrupted ends its process.)"""
    import subprocess
    import sys

    p = scene_file(tmp_path, frames=1)
    out = tmp_path / "o"
    if there:
        out.mkdir()
    code = f"""
import dropsim.sweep as S
from pathlib import Path
real = S.sweep_commands
def interrupted(*a, **k):
    real(*a, **k)
    raise KeyboardInterrupt
S.sweep_commands = interrupted
tmp = Path({str(tmp_path)!r})
v = S.plan(S.load_table(tmp / {p.name!r}), tmp, {{"emitters.0.intensity": [5, 10]}})
try:
    S.run_sweep(v, tmp / "o", tmp, "rain", {str(p)!r}, workers=1, thumbs=False)
except S.SweepInterrupted as exc:
    print("MESSAGE", exc)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    msg = [line for line in r.stdout.splitlines() if line.startswith("MESSAGE")]
    assert msg, r.stdout[-2000:] + r.stderr[-2000:]
    if there:
        assert "nothing was run; " in msg[0] and "holds this sweep's" in msg[0]
        assert out.is_dir()
    else:
        assert msg[0].endswith("nothing was run or written") and not out.exists()
