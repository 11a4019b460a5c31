"""`dropsim bench --quick` runs end to end at a tiny size (no timing asserted); the 3D SPH
rows are skipped with a reason that says what to install and what is missing."""

import json

from typer.testing import CliRunner

from dropsim.cli.main import app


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
    import importlib.util

    if importlib.util.find_spec("matplotlib") is not None:      # in the test extra
        assert (tmp_path / "bench.png").stat().st_size > 1000 and res["plot"].endswith("png")
    else:
        assert res["plot"].startswith("skipped") and "dropsim[bench]" in r.output
    r = CliRunner().invoke(app, ["bench", "--frames", "0"])
    assert r.exit_code != 0 and "--frames" in r.output


def test_sph_rows_are_skipped_with_the_reason_when_the_peer_is_missing(monkeypatch):
    import importlib.util

    from dropsim.baselines import splishsplash
    from dropsim.cli.bench import sph_row

    real = importlib.util.find_spec
    monkeypatch.setattr(splishsplash.importlib.util, "find_spec",
                        lambda name, *a: None if name == "pysplishsplash" else real(name, *a))
    r = sph_row(512, "plain", True, {})
    assert "fps" not in r and "pysplishsplash is not installed" in r["skipped"]
    assert "pip install pysplishsplash" in r["skipped"]
