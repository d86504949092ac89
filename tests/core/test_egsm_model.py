"""EgsmModel: parameterisation, conversions and JSON, against the simulator's rigorous models."""

from __future__ import annotations

import numpy as np
import pytest

from egsm.core.egsm import EgsmModel, PeriodicTerm, from_pushbroom, load_sensor_model
from egsm.core.errors import InputError
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def block():
    return simulate_block("zy3", None, seed=3, n_tie=20, n_gcp=2, n_check=2)


def _grid(model, n=21):
    return np.meshgrid(np.linspace(0, model.width, n), np.linspace(0, model.height, n))


@pytest.mark.parametrize("image", ["S1_FWD", "S1_NAD"])
def test_from_pushbroom_reproduces_smooth_model(block, image):
    nom = block.nominal_model(image)
    egsm = from_pushbroom(nom)
    s0, l0 = _grid(nom)
    for h in (300.0, 1100.0):
        lon, lat = nom.localize(s0, l0, h)
        s, line = egsm.project(lon, lat, h)
        assert np.nanmax(np.abs(s - s0)) < 1e-6 and np.nanmax(np.abs(line - l0)) < 1e-6
        lon2, lat2 = egsm.localize(s0, l0, h)
        assert np.max(np.abs(lon2 - lon)) < 1e-10 and np.max(np.abs(lat2 - lat)) < 1e-10
    # projection centres and focal length are the model's (a physical, not only equivalent, fit)
    lines = np.linspace(0, nom.height, 7)
    assert np.max(np.linalg.norm(egsm.position(lines) - nom.position(lines), axis=1)) < 1e-3
    assert egsm.focal_length == nom.focal_length


def test_corrections_move_the_image_as_the_frames_say(block):
    """A roll correction d moves the image by +f d in sample, a radial offset changes nothing
    at the principal point (the camera looks down the radial)."""
    egsm = from_pushbroom(block.nominal_model("S1_NAD"))
    s0, l0 = np.array([egsm.principal_point[1]]), np.array([0.5 * egsm.height])
    lon, lat = egsm.localize(s0, l0, 500.0)
    d = 1e-6
    rolled = egsm.with_corrections(attitude_correction=[[d, 0.0, 0.0]])
    s1, l1 = rolled.project(lon, lat, 500.0)
    assert s1[0] - s0[0] == pytest.approx(egsm.focal_length * d, rel=2e-2)
    assert abs(l1[0] - l0[0]) < 0.05 * egsm.focal_length * d
    up = egsm.with_corrections(position_correction=[[0.0, 0.0, 10.0]])
    s2, _ = up.project(lon, lat, 500.0)
    assert abs(s2[0] - s0[0]) < 1e-3


def test_json_round_trip_and_loader(block, tmp_path):
    egsm = from_pushbroom(block.true_model("S2_BWD"), camera=block.true_model("S2_BWD").camera)
    egsm = egsm.with_corrections(
        position_correction=[[1.0, -2.0, 3.0], [0.1, 0.2, 0.3]],
        attitude_correction=[[1e-6, 2e-6, -1e-6]],
        periodic=(PeriodicTerm(0, 0.6, 2e-6, 1e-6),),
    )
    path = egsm.write_json(tmp_path / "m.json")
    back = load_sensor_model(path)
    assert isinstance(back, EgsmModel)
    s0, l0 = _grid(egsm, 9)
    lon, lat = egsm.localize(s0, l0, 700.0)
    s, line = back.project(lon, lat, 700.0)
    assert np.nanmax(np.abs(s - s0)) < 1e-6 and np.nanmax(np.abs(line - l0)) < 1e-6


def test_bad_json_names_the_problem(tmp_path):
    p = tmp_path / "x.json"
    p.write_text('{"format": "something-else"}')
    with pytest.raises(InputError, match="egsm model JSON"):
        load_sensor_model(p)
    with pytest.raises(InputError, match="not found"):
        load_sensor_model(tmp_path / "missing.json")
