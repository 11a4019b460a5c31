"""The face (MediaPipe's canonical face model, shipped with its licence) and the paper's face
experiments: tears from the inner corners of the eyes (figures 17-18) and sweat beading on the
forehead (figure 19). Bounds: a tear has run when its bead is 2 cm below its source within
4 s; the wind's push is the mean x shift of the running tears (> 2 mm towards +x at 10 m/s);
sweat beads have grown by merging to 20 pore droplets and the heaviest has run 5 mm below
the patch."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from dropsim.emitters import Sweat
from dropsim.geometry.shapes import FACE_LANDMARKS, face, face_landmark
from dropsim.io.builtins import builtin_scene
from dropsim.io.scenefile import build_scene
from dropsim.params import Material, ParameterError
from dropsim.physics.pool import SURFACE
from dropsim.scene import Scene


def test_the_face_is_the_canonical_model_in_metres_with_its_licence():
    m = face()
    assert (m.n_vertices, m.n_faces, m.n_islands) == (468, 898, 1)
    ext = np.ptp(m.vertices, axis=0)
    assert ext[0] == pytest.approx(0.1549, abs=2e-4)              # 15.5 cm across
    assert (m.face_normals[:, 2] > 0).mean() > 0.8                 # +z out of the face
    data = resources.files("dropsim") / "data"
    lic = (data / "LICENSE-mediapipe-apache-2.0.txt").read_text()
    assert "Apache License" in lic and "Version 2.0" in lic
    readme = (resources.files("dropsim").parent.parent / "README.md")
    if readme.is_file():
        assert "canonical face model from Google MediaPipe, Apache-2.0" in readme.read_text()
    # the landmarks are where a face has them: eyes either side, above the nose tip
    r, l = face_landmark("right_eye_inner"), face_landmark("left_eye_inner")
    nose = face_landmark("nose_tip")
    assert r[0] < 0 < l[0] and r[1] > nose[1] and face_landmark("forehead")[1] > r[1]
    assert set(FACE_LANDMARKS) >= {"right_eye_inner", "left_eye_inner", "forehead"}


def _run(scene, seconds):
    sc = build_scene(scene)
    n = int(round(seconds * scene.fps))
    for _ in sc.run_frames(n, scene.dt, scene.substeps):
        pass
    return sc


def _tears(sc):
    d = sc.droplets()
    on = (d["phase"] == SURFACE) & (d["mass"] > 3e-6)
    return d["world"][on], d["mass"][on]


def test_tears_run_down_the_cheeks_and_the_wind_pushes_them_sideways():
    still, windy = builtin_scene("tears")
    a = _run(still, 3.0)
    mb = a.mass_budget()
    assert mb["total"] == pytest.approx(mb["added"], rel=1e-12)
    src = face_landmark("right_eye_inner")[1] - 0.006
    d = a.droplets()
    low = d["world"][:, 1].min()
    assert low < src - 0.02                                   # a tear ran 2 cm and more
    # the wet tracks: trail droplets and film lie below both eyes (both tears ran)
    x = d["world"][:, 0][d["world"][:, 1] < src - 0.01]
    assert (x < 0).any() and (x > 0).any()
    b = _run(windy, 3.0)
    dw = b.droplets()
    ran_still = d["world"][:, 1] < src - 0.005
    ran_windy = dw["world"][:, 1] < src - 0.005
    assert ran_windy.any()
    # (+x wind: the right tear, x < 0, is pushed towards the nose, the left one away)
    assert np.mean(dw["world"][ran_windy, 0]) - np.mean(d["world"][ran_still, 0]) > 0.002


def test_sweat_beads_grow_by_merging_and_run():
    spec = builtin_scene("sweat")[0]
    sc = _run(spec, 5.0)
    sweat = next(e for e in sc.emitters if isinstance(e, Sweat))
    d = sc.droplets()
    on = d["phase"] == SURFACE
    assert d["mass"][on].max() > 20 * sweat.droplet_mass
    assert sc.counts()["merged_total"] > 100
    pores_y = sc.bodies[0].atlas.point_at(sweat._face, sweat._uv)[:, 1]
    assert d["world"][on & (d["mass"] > 10 * sweat.droplet_mass), 1].min() < \
        pores_y.min() - 0.005
    mb = sc.mass_budget()
    assert mb["total"] == pytest.approx(mb["added"], rel=1e-12)


def test_the_sweat_emitter_places_its_pores_and_refuses_a_patch_off_the_body():
    sc = Scene(capacity=1000, seed=5)
    b = sc.add_body(face(), resolution=128, material=Material())
    c = face_landmark("forehead")
    e = sc.add_emitter(Sweat(body=b.index, point=tuple(c), radius=0.02, pores=25,
                             mass_rate=1e-6, droplet_mass=1e-8))
    P = b.atlas.point_at(e._face, e._uv)
    assert len(P) == 25 and np.linalg.norm(P - c, axis=1).max() <= 0.02 + 1e-9
    # the same seed, the same pores; the pores take turns
    e2 = Sweat(body=b.index, point=tuple(c), radius=0.02, pores=25, mass_rate=1e-6,
               droplet_mass=1e-8)
    e2.bind(sc)
    assert np.array_equal(e2._face, e._face)
    sc.run(3, 1 / 100)
    assert e.emitted == 3 and e.get_state()["next"] == 3
    with pytest.raises(ParameterError, match=r"no surface .* within radius=0\.01 m"):
        sc.add_emitter(Sweat(body=b.index, point=(0.0, 0.0, 1.0), radius=0.01))
    with pytest.raises(ParameterError, match="pores"):
        Sweat(pores=0)
