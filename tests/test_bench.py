"""`dropsim bench --quick` runs end to end at a tiny size (no timing asserted); the 3D SPH
rows are skipped with a reason that says what to install and what is missing."""

import json

import pytest

from typer.testing import CliRunner

from dropsim.cli.main import app


@pytest.mark.slow
def test_bench_quick_writes_both_tables_with_every_row(tmp_path):
    r = CliRunner().invoke(app, ["bench", "--quick", "--frames", "1", "-o", str(tmp_path)])
    assert r.exit_code == 0, r.output
    res = json.loads((tmp_path / "bench.json").read_text())
    assert res["format"] == "dropsim-bench" and len(res["table2"]) == 2 == len(res["table3"])
    for table in ("table2", "table3"):
        for row in res[table]:
            rows = row["rows"]
            assert rows["dropsim, physics"]["ratio_to_dropsim"] == 1.0
            for name in ("dropsim, physics + maps", "texture-space SPH"):
                assert rows[name]["fps"] > 0 and rows[name]["frame_s"] > 0
            assert rows["texture-space SPH"]["steps_per_frame"] > 1     # its CFL step
            for name in ("3D SPH plain (SPlisHSPlasH)", "3D SPH improved (SPlisHSPlasH)"):
                if "fps" in rows[name]:                    # pysplishsplash is installed
                    assert rows[name]["fps"] > 0 and rows[name]["steps_per_frame"] == 33
                else:
                    assert rows[name]["skipped"].startswith(("skipped", "failed"))
    assert "Table 2" in r.output and "Table 3" in r.output
    # figures 15 and 16: every method measured (3D SPH when its extra is installed)
    f15 = res["figure15"]
    for name in ("texture-space SPH", "dropsim"):
        m = f15["methods"][name]
        assert m["kept"][0] == 1.0 and len(m["t"]) == len(m["kept"]) == len(m["angle_deg"])
        assert m["angle_deg"][-1] > m["angle_deg"][0]           # the water slides downhill
    assert f15["methods"]["dropsim"]["kept"][-1] == 1.0       # nothing leaves in 0.1 s
    for name in ("3D SPH plain", "3D SPH improved"):
        m = f15["methods"][name]
        assert ("kept" in m and m["kept"][0] > 0.99) or "pysplishsplash" in m["skipped"]
    f16 = res["figure16"]["methods"]
    assert f16["texture-space SPH"]["removed_at_borders"] > 0        # no seam handling: leaks
    d = f16["dropsim"]
    assert d["lost_at_seams"] == 0.0 and abs(d["kept"][-1] + d["air"] + d["fell"] - 1) < 1e-6
    assert "figure15" in r.output and "figure16" in r.output
    import importlib.util

    if importlib.util.find_spec("matplotlib") is not None:      # in the test extra
        assert (tmp_path / "bench.png").stat().st_size > 1000 and res["plot"].endswith("png")
        for fig in ("figure15", "figure16"):
            assert (tmp_path / f"{fig}.png").stat().st_size > 10000
            assert res[fig]["figure"].endswith(f"{fig}.png")
    else:
        assert res["plot"].startswith("skipped") and "dropsim[bench]" in r.output
        assert res["figure15"]["figure"].startswith("skipped")
    r = CliRunner().invoke(app, ["bench", "--frames", "0"])
    assert r.exit_code != 0 and "--frames" in r.output


def test_sph_rows_are_skipped_with_the_reason_when_the_peer_is_missing(monkeypatch):
    import importlib.util

    from dropsim.baselines import splishsplash
    from dropsim.bench.tables import sph_row

    real = importlib.util.find_spec
    monkeypatch.setattr(splishsplash.importlib.util, "find_spec",
                        lambda name, *a: None if name == "pysplishsplash" else real(name, *a))
    r = sph_row(512, "plain", True, {})
    assert "fps" not in r and "pysplishsplash is not installed" in r["skipped"]
    assert "pip install pysplishsplash" in r["skipped"]


def test_the_frictionless_bead_leaves_the_sphere_where_energy_says():
    """The figure-15 reference: from rest at 30 degrees, theta'' = (g/R) sin theta; energy
    gives v^2 = 2 g R (cos theta0 - cos theta), and the bead leaves at cos = 2/3 cos theta0."""
    import math

    import numpy as np

    from dropsim.bench.figures import bead_angle

    for R in (0.1, 0.5, 2.0):
        t = np.linspace(0, 3 * math.sqrt(R / 9.81), 400)
        th = bead_angle(t, R)
        ok = np.isfinite(th)
        assert 10 < ok.sum() < len(t)                     # it leaves within the window
        last = th[ok][-1]
        assert abs(math.cos(last) - 2 / 3 * math.cos(math.radians(30))) < 0.02
        early = t < 0.05 * math.sqrt(R / 9.81)            # theta0 + (g/R) sin(theta0) t^2 / 2
        small = math.radians(30) + 9.81 / R * 0.5 * t[early] ** 2 / 2
        assert np.allclose(th[early], small, rtol=1e-4)
        v2 = (np.gradient(th[ok], t[ok]) * R) ** 2
        e = 2 * 9.81 * R * (math.cos(math.radians(30)) - np.cos(th[ok]))
        assert np.allclose(v2[5:-5], e[5:-5], rtol=0.02, atol=1e-4 * 9.81 * R)


@pytest.mark.slow
def test_the_peer_runs_on_any_mesh_and_reports_positions(tmp_path):
    """SPlisHSPlasH on the bunny (scaled to a 0.5 m bounding radius), cubes placed over it;
    the positions it reports start above the mesh and fall under gravity."""
    import pytest

    from dropsim.baselines import splishsplash

    if splishsplash.available():
        pytest.skip(splishsplash.available())            # the optional bench extra
    from dropsim.geometry import shapes

    r = splishsplash.run_peer(1024, "plain", warm=0, timed=60, mesh=shapes.bunny(),
                              mesh_name="bunny", positions=True, sample_every=20,
                              map_resolution=16)       # (a coarse volume map builds fast)
    assert r["particles"] == 1024 and r["nan_particles"] == 0 and r["mesh"] == "bunny"
    assert len(r["samples"]) == 3 and r["initial"].shape == (1024, 3)
    drop = r["initial"][:, 1].mean() - r["final"][:, 1].mean()
    assert abs(drop - 0.5 * 9.81 * 0.03 ** 2) < 0.3 * 0.5 * 9.81 * 0.03 ** 2   # free fall
    with pytest.raises(ValueError, match="variant"):
        splishsplash.scene(tmp_path, 512, "fancy")


@pytest.mark.slow
def test_bench_frame_while_it_rains_prints_table_d_with_one_thread_against_all(tmp_path):
    """`bench_frame.py --rain-only` measures the raining and the sliding case with the memory
    floor and one thread against all (the benchmark itself checks that both paint the same
    maps on every frame, and fails if not); no timing is asserted."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).parent.parent
    out = tmp_path / "frame.json"
    r = subprocess.run([sys.executable, str(root / "benchmarks" / "bench_frame.py"),
                        "--rain-only", "--sizes", "64", "--frames", "1", "--rain-seconds", "0.4",
                        "--out", str(out)],
                       capture_output=True, text=True, timeout=600,
                       env={**__import__("os").environ, "DROPSIM_THREADS": "2"})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "D. while it rains" in r.stdout and "2 threads vs 1" in r.stdout
    rows = json.loads(out.read_text())["while_raining"]
    assert [(x["case"], x["R"]) for x in rows] == [("rain", 64), ("sliding", 64)]
    for x in rows:
        assert x["threads"] == 2 and x["alive"] > 0 and x["memory_floor_s"] > 0
        assert x["physics_s"] > 0 and x["maps_1thread_s"] > 0
        # the three whole frames (one thread; in turn and ahead with two); simulate's is the
        # quickest of them
        three = (x["frame_1thread_s"], x["frame_in_turn_s"], x["frame_ahead_s"])
        assert min(three) > 0 and x["frame_all_threads_s"] == min(three)
    assert rows[1]["moved"] > 1000                     # sliding: most droplets move
