"""Exports: the paper's encodings, PNG/EXR round trips, the cache, `dropsim info` and the CLI."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from dropsim import shapes
from dropsim.geometry.atlas import Atlas, AtlasError, bake_cached
from dropsim.cli.main import app
from dropsim.io.export import (decode_coords, decode_sign_alpha, encode_coords,
                               encode_sign_alpha, export_bake)
from dropsim.base.files import atomic_path, read_exr, read_png, write_exr, write_png
from dropsim.physics.forces import force_field, wind_force
from dropsim.io.info import inspect
from conftest import baked

runner = CliRunner()


def test_table1_sign_encoding_round_trips_all_eight_combinations(tmp_path):
    signs = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], float)
    xyz = signs * np.array([0.3, 0.7, 0.2])
    a = encode_sign_alpha(xyz)
    # each alpha falls in its table-1 band, in the table's order
    lo = 0.1 * (np.arange(8) + 1)
    assert ((a >= lo) & (a <= lo + 0.09)).all()
    np.testing.assert_array_equal(decode_sign_alpha(a), signs)
    # and survives 8-bit quantisation through a PNG file
    rgba = encode_coords(xyz.reshape(2, 4, 3), np.ones((2, 4), bool), 1.0)
    write_png(tmp_path / "c.png", rgba, bits=8)
    back, bits = read_png(tmp_path / "c.png")
    assert bits == 8
    pos, mask = decode_coords(back / 255.0, 1.0)
    assert mask.all()
    np.testing.assert_array_equal(np.sign(pos.reshape(8, 3)), signs)
    np.testing.assert_allclose(pos.reshape(8, 3), xyz, atol=0.5 / 255)


def test_png_and_exr_round_trip(tmp_path, rng):
    img = rng.random((16, 8, 3))
    write_png(tmp_path / "a.png", img, bits=16)
    back, bits = read_png(tmp_path / "a.png")
    assert bits == 16 and back.shape == (16, 8, 3)
    np.testing.assert_allclose(back / 65535.0, img, atol=0.5 / 65535)
    ch = {"X": rng.normal(size=(16, 8)).astype(np.float32), "Y": rng.random((16, 8)).astype(np.float32)}
    write_exr(tmp_path / "a.exr", ch)
    got = read_exr(tmp_path / "a.exr")
    for k in ch:
        np.testing.assert_array_equal(got[k], ch[k])
    # orientation: row 0 of the array (v near 0) is the bottom row of the image
    raw, _ = read_png(tmp_path / "a.png", flip=False)
    np.testing.assert_array_equal(raw[-1], back[0])


def test_failed_write_keeps_the_previous_file(tmp_path):
    p = tmp_path / "keep.png"
    write_png(p, np.zeros((4, 4)), bits=8)
    before = p.read_bytes()
    with pytest.raises(ValueError, match="NaN"):
        write_png(p, np.full((4, 4), np.nan))
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_bytes(b"half a file")
            raise RuntimeError("killed")
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["keep.png"]


def test_export_bake_files_decode_back_to_the_atlas(tmp_path):
    mesh, a = baked("cube", 128)
    meta = export_bake(a, tmp_path, wind=(3.0, 0, 0), bits=16)
    assert set(meta["files"]) >= {"coords.png", "jump.png", "force.png", "force.exr",
                                  "position.exr", "normal.exr", "dpdu.exr", "dpdv.exr",
                                  "shape.exr", "ids.exr", "jump.exr", "jump_edge.exr",
                                  "jump_map.exr", "contact_sheet.png", "cube.obj", "cube.glb"}
    rgba, _ = read_png(tmp_path / "coords.png")
    pos, mask = decode_coords(rgba / 255.0, meta["v_max"])
    np.testing.assert_array_equal(mask, a.mask)
    np.testing.assert_allclose(pos[mask], a.position[mask], atol=meta["v_max"] / 255)
    # the exported jump texture agrees with the runtime's table
    jump, bits = read_png(tmp_path / "jump.png")
    has = (a.jump_edge >= 0) & (a.jump_uv[..., 0] >= 0)
    np.testing.assert_allclose(jump[has][:, :2] / 65535.0, a.jump_uv[has], atol=1e-4)
    np.testing.assert_array_equal(jump[..., 2] > 0, a.mask)
    ex = read_exr(tmp_path / "jump.exr")
    np.testing.assert_array_equal(ex["R"], a.jump_uv[..., 0])
    np.testing.assert_array_equal(ex["G"], a.jump_uv[..., 1])
    np.testing.assert_array_equal(ex["B"], a.jump_side)
    np.testing.assert_array_equal(ex["A"], a.mask)
    np.testing.assert_array_equal(read_exr(tmp_path / "jump_edge.exr")["Y"].astype(int),
                                  a.jump_edge)
    ids = read_exr(tmp_path / "ids.exr")
    np.testing.assert_array_equal(ids["R"].astype(int), a.island)
    np.testing.assert_array_equal(ids["G"].astype(int), a.tri)
    P = read_exr(tmp_path / "position.exr")
    for k, c in enumerate("RGB"):
        np.testing.assert_array_equal(P[c], a.position[..., k])
    N = read_exr(tmp_path / "normal.exr")
    np.testing.assert_array_equal(np.stack([N[c] for c in "RGB"], -1), a.normal)
    tri = np.maximum(a.tri, 0)
    for name, col in (("dpdu.exr", 0), ("dpdv.exr", 1)):
        J = read_exr(tmp_path / name)
        np.testing.assert_allclose(np.stack([J[c] for c in "RGB"], -1)[a.mask],
                                   a.jacobian[tri][a.mask][:, :, col], rtol=1e-6)
    F = read_exr(tmp_path / "force.exr")
    np.testing.assert_allclose(np.stack([F["R"], F["G"], F["B"]], -1),
                               force_field(a, wind=(3.0, 0, 0)), rtol=1e-6)
    # every EXR has channels that common readers map: R, G, B(, A) or Y alone
    for name, f in meta["files"].items():
        if name.endswith(".exr"):
            assert f["channels"] in (["Y"], ["R", "G", "B"], ["R", "G", "B", "A"]), name
            assert sorted(read_exr(tmp_path / name)) == sorted(f["channels"])
    s, problems = inspect(tmp_path / "bake.json")
    assert problems == []


def test_force_field_is_gravity_in_the_tangent_frame():
    mesh, a = baked("cube", 64)
    m = 2e-5
    F = force_field(a, gravity=(0, -9.81, 0), mass=m)
    on = a.mask
    # |F| = m g everywhere on the surface, and on the top face all of it is normal (F_n = -m g)
    np.testing.assert_allclose(np.linalg.norm(F[on], axis=1), m * 9.81, rtol=1e-5)
    top = on & (a.normal[..., 1] > 0.99)
    np.testing.assert_allclose(F[top][:, 2], -m * 9.81, rtol=1e-5)
    # the sides feel it all tangentially
    side = on & (np.abs(a.normal[..., 1]) < 1e-6)
    assert np.abs(F[side][:, 2]).max() < 1e-12


def test_wind_is_zero_on_the_lee_side():
    n = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    f = wind_force(1e-5, (10.0, 0, 0), n)
    assert np.all(f[0] == 0)                  # faces away from the wind
    assert f[1, 0] > 0                        # windward face is pushed downwind (into it)
    assert f[2, 0] > 0 and f[2, 1] == 0       # tangential wind drags along the surface


def test_cache_reused_when_unchanged_and_rebaked_when_not(tmp_path):
    mesh = shapes.cube(n=2)
    p = tmp_path / "atlas.npz"
    a1, reused = bake_cached(mesh, 64, path=p)
    assert not reused
    a2, reused = bake_cached(mesh, 64, path=p)
    assert reused and a2.key == a1.key
    np.testing.assert_array_equal(a2.jump_uv, a1.jump_uv)
    a3, reused = bake_cached(mesh, 64, band=6, path=p)
    assert not reused and a3.key != a1.key
    p.write_bytes(b"garbage")
    a4, reused = bake_cached(mesh, 64, band=6, path=p)
    assert not reused and Atlas.load(p).key == a3.key


def test_atlas_load_refuses_foreign_files(tmp_path):
    with pytest.raises(AtlasError, match="no such atlas"):
        Atlas.load(tmp_path / "none.npz")
    np.savez(tmp_path / "x.npz", a=np.zeros(3))
    with pytest.raises(AtlasError, match="not a readable dropsim atlas"):
        Atlas.load(tmp_path / "x.npz")


def test_info_reports_problems(tmp_path):
    s, pr = inspect(tmp_path / "missing.png")
    assert pr and "no such file" in pr[0]
    (tmp_path / "bad.png").write_bytes(b"\x89PNG not really")
    s, pr = inspect(tmp_path / "bad.png")
    assert pr and "not a PNG image" in pr[0]
    (tmp_path / "bake.json").write_text(json.dumps({"format": "other"}))
    s, pr = inspect(tmp_path / "bake.json")
    assert pr and "not a dropsim bake" in pr[0]


def test_cli_bake_info_and_errors(tmp_path):
    out = tmp_path / "b"
    r = runner.invoke(app, ["bake", "builtin:plane-two-islands", "-r", "64", "-o", str(out),
                            "--wind", "5,0,0"])
    assert r.exit_code == 0, r.output
    assert (out / "atlas.npz").exists() and (out / "contact_sheet.png").exists()
    r = runner.invoke(app, ["bake", "builtin:plane-two-islands", "-r", "64", "-o", str(out)])
    assert r.exit_code == 0 and "reused cached bake" in r.output
    for f in ["atlas.npz", "bake.json", "jump.png", "coords.png", "dpdu.exr", "jump.exr",
              "plane-two-islands.obj", "plane-two-islands.glb"]:
        r = runner.invoke(app, ["info", str(out / f)])
        assert r.exit_code == 0 and "valid" in r.output, (f, r.output)
    # a tampered texture is caught
    img, _ = read_png(out / "coords.png")
    img[..., 3][img[..., 3] > 0] = 250
    write_png(out / "coords.png", img, bits=8)
    r = runner.invoke(app, ["info", str(out / "coords.png")])
    assert r.exit_code == 1 and "table-1 sign bands" in r.output
    r = runner.invoke(app, ["bake", "builtin:cube", "--gravity", "0,nan,0", "-o", str(out)])
    assert r.exit_code == 2 and "--gravity" in r.output
    r = runner.invoke(app, ["bake", str(tmp_path / "none.obj"), "-o", str(out)])
    assert r.exit_code == 2 and "no such file" in r.output
    r = runner.invoke(app, ["bake", "builtin:cube", "-r", "4", "-o", str(out)])
    assert r.exit_code == 2 and "resolution=4" in r.output
