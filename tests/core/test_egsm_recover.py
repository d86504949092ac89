"""EGSM recovery from RPCs: simulator truth, GDAL's RPC transformer, and real vendor files.

Truth: the simulator's vendor RPC is fitted to the *nominal* push-broom model (no jitter, no CCD
deformation) to ~1e-6 px, so an EGSM recovered from it must give back that model's focal length,
principal point, projection centres and rotations (issue 4 targets: f within 1e-4 relative,
centres 0.5 m RMS, attitude 0.1 arcsec) and reproduce the RPC far below the paper's Table III.
Real files: the EGSM is checked against GDAL's own RPC transformer (independent of our RPC code):
ground points of the EGSM, projected by GDAL, must land on the EGSM's pixel within 0.05 px
(issue target for files passing the diagnostics).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal

from egsm.core.egsm import EgsmModel, evaluate_egsm, recover_egsm
from egsm.core.errors import Cancelled, InputError
from egsm.core.feedback import Feedback
from egsm.core.rpc.model import RPCModel
from egsm.core.simulate import simulate_block

RPC_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rpc"
ARCSEC = math.pi / 180.0 / 3600.0

# (file, sensor) one or two per sensor / format, full-scene level-1 RPCs passing the diagnostics
REAL = [
    "pleiades/s2p_history/calanques/RPC_PHR1A_P_201304171037198_SEN_616226101-001.XML",
    "pleiades/s2p_history/cannes/RPC_PHR1A_MS_201112241032540_SEN_IPU_20120529_1536-002.XML",
    "worldview2/asp_stereo_pair_20140619/wv_mvp_1.xml",
    "worldview1/asp_plot_stereo_pair_20210201/"
    "WV01_20210201005130_10200100A1865800_21FEB01005130-P1BS-016263048010_01_P001.xml",
    "worldview3/dfc2019_jax_vissat_track/000_20141005160138.json",
]


@pytest.fixture(scope="module")
def sim():
    return {name: simulate_block(name, None, seed=5, n_tie=20, n_gcp=2, n_check=2)
            for name in ("pleiades", "zy3")}


def _rotation_angle(ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    d = ra @ np.transpose(rb, (0, 2, 1))
    return np.arccos(np.clip((np.trace(d, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))


@pytest.mark.parametrize("scenario,image", [("pleiades", "PHR_1"), ("pleiades", "PHR_3"),
                                            ("zy3", "S1_FWD"), ("zy3", "S1_NAD")])
def test_simulator_truth(sim, scenario, image):
    block = sim[scenario]
    rpc, nom = block.vendor_rpc(image), block.nominal_model(image)
    model = recover_egsm(rpc)
    assert isinstance(model, EgsmModel)
    assert model.meta["recovery"]["class"] == "pushbroom-l1"
    assert abs(model.focal_length / nom.focal_length - 1.0) < 1e-4
    # y0: a wrong y0 is compensated by roll; 0.1 arcsec of roll is f * 4.8e-7 px
    assert abs(model.principal_point[1] - nom.principal_point[1]) < 0.1 * ARCSEC * nom.focal_length
    lines = np.linspace(0.0, nom.height, 41)
    pe, re = model._pose(lines)
    pn, rn = nom._pose(lines)
    assert np.sqrt(np.mean(np.sum((pe - pn) ** 2, axis=1))) < 0.5
    assert np.sqrt(np.mean(_rotation_angle(re, rn) ** 2)) < 0.1 * ARCSEC
    st = evaluate_egsm(model, rpc, n_lines=21, n_samples=21)
    # the RPC reproduces the nominal model to ~1e-6 px (vendor fit report); allow 100x that
    assert st.n_failed == 0 and st.max_abs < 1e-4, st


def test_recovered_model_json_round_trip(sim, tmp_path):
    rpc = sim["pleiades"].vendor_rpc("PHR_2")
    model = recover_egsm(rpc, attitude_order=5, ccd_distortion=False)
    assert model.meta["recovery"]["attitude_order"] == 5
    path = model.write_json(tmp_path / "m_egsm.json")
    back = EgsmModel.read_json(path)
    s, line = np.meshgrid(np.linspace(0, model.width, 7), np.linspace(0, model.height, 7))
    lon, lat = model.localize(s, line, 400.0)
    s2, l2 = back.project(lon, lat, 400.0)
    assert np.max(np.abs(s2 - s)) < 1e-6 and np.max(np.abs(l2 - line)) < 1e-6
    assert back.meta["recovery"]["fit"]["n_obs"] == model.meta["recovery"]["fit"]["n_obs"]


def test_time_axis_from_vendor_metadata(sim):
    rpc = sim["zy3"].vendor_rpc("S1_BWD")
    model = recover_egsm(rpc)
    assert math.isnan(model.t0) and math.isnan(model.dt)
    from dataclasses import replace

    rpc2 = replace(rpc, extras={"t0": "12.5", "dt": "0.0003", "epoch_utc": "2022-03-01T03:00:00Z"})
    model2 = recover_egsm(rpc2)
    assert model2.t0 == 12.5 and model2.dt == 0.0003 and model2.epoch_utc.startswith("2022")


def test_cancel_and_bad_options(sim):
    rpc = sim["zy3"].vendor_rpc("S1_NAD")

    class Stop(Feedback):
        def is_cancelled(self) -> bool:
            return True

    with pytest.raises(Cancelled):
        recover_egsm(rpc, feedback=Stop())
    with pytest.raises(InputError, match="orbit_order"):
        recover_egsm(rpc, orbit_order=0)
    with pytest.raises(InputError, match="ccd_distortion"):
        recover_egsm(rpc, ccd_distortion="yes")


# ------------------------------------------------------------------------------------------------
# real files
# ------------------------------------------------------------------------------------------------
def _gdal_project(rpc: RPCModel, lon, lat, h):
    w, hh = rpc.raster_size()
    ds = gdal.GetDriverByName("MEM").Create("", max(w, 1), max(hh, 1), 1, gdal.GDT_Byte)
    ds.SetMetadata(rpc.to_gdal_metadata(), "RPC")
    tr = gdal.Transformer(ds, None, ["METHOD=RPC"])
    out, ok = tr.TransformPoints(1, np.column_stack([lon, lat, h]))
    out = np.asarray(out)
    return out[:, 0], out[:, 1], np.asarray(ok, bool)


@pytest.mark.parametrize("rel", REAL)
def test_real_files_against_gdal(rel):
    path = RPC_DIR / rel
    if not path.exists():
        pytest.skip(f"{path} not present")
    rpc = RPCModel.read(path)
    model = recover_egsm(rpc)
    rec = model.meta["recovery"]
    assert rec["class"] == "pushbroom-l1", rec["diagnostics"]["notes"]
    # ground points of the EGSM over the image at 3 heights, projected by GDAL's RPC transformer
    s0, l0, s1, l1 = rpc.image_domain()
    s, line = np.meshgrid(np.linspace(s0 + 0.5, s1 - 0.5, 15), np.linspace(l0 + 0.5, l1 - 0.5, 15))
    worst = 0.0
    for h in np.linspace(*rpc.height_range, 3):
        lon, lat = model.localize(s.ravel(), line.ravel(), h)
        gs, gl, ok = _gdal_project(rpc, lon, lat, np.full(lon.size, h))
        assert ok.all()
        worst = max(worst, float(np.max(np.abs(gs - s.ravel()))),
                    float(np.max(np.abs(gl - line.ravel()))))
    assert worst <= 0.05
    # physical plausibility: orbit 400..900 km above the ground, f positive and finite
    alt = np.linalg.norm(model.position([0.5 * model.height])[0]) - 6.37e6
    assert 3.5e5 < alt < 9.5e5
    assert rec["f_reliable"] and rec["conditioning"] > 1


def test_crop_keeping_the_full_scene_polynomial():
    """An 800x800 WorldView-3 crop whose RPC keeps the full scene's polynomial: recovered over
    the validity domain, it reproduces the RPC on the crop."""
    path = RPC_DIR / "worldview3/dfc2019_jax068_satnerf/rpcs_raw/JAX_068_001_RGB.json"
    if not path.exists():
        pytest.skip("crop RPC not present")
    rpc = RPCModel.read(path)
    model = recover_egsm(rpc)
    dom = model.meta["recovery"]["sample_domain_px"]
    assert dom[1] - dom[0] > 10 * rpc.raster_size()[0]
    st = evaluate_egsm(model, rpc, n_lines=21, n_samples=21)
    assert st.max_abs <= 0.05


def test_crop_refit_says_f_is_meaningless():
    path = RPC_DIR / "worldview3/dfc2019_jax068_satnerf/rpcs_ba_v2/JAX_068_001_RGB.json"
    if not path.exists():
        pytest.skip("crop-refitted RPC not present")
    model = recover_egsm(RPCModel.read(path))
    rec = model.meta["recovery"]
    assert rec["diagnostics"]["crop_refit"] and not rec["f_reliable"]
    assert any("meaningless" in n for n in rec["notes"])


def test_frame_sensor_is_refused():
    path = RPC_DIR / "skysat/rpcm/20191015_073816_ssc1d3_0011_basic_l1a_panchromatic_dn_RPC.TXT"
    if not path.exists():
        pytest.skip("SkySat RPC not present")
    with pytest.raises(InputError, match="frame camera"):
        recover_egsm(RPCModel.read(path))



# ------------------------------------------------------------------------------------------------
# per-detector line delay (additive EgsmModel feature)
# ------------------------------------------------------------------------------------------------
def _delayed(sim, delay=(0.0, 4.0, -1.5)):
    from dataclasses import replace

    from egsm.core.egsm import from_pushbroom

    nom = sim["zy3"].nominal_model("S1_NAD")
    base = from_pushbroom(nom)
    return base, replace(base, line_delay=delay)


def test_line_delay_model_geometry(sim, tmp_path):
    base, model = _delayed(sim)
    assert not base.has_line_delay and model.has_line_delay
    s, line = np.meshgrid(np.linspace(0, model.width, 9), np.linspace(0, model.height, 9))
    s, line = s.ravel(), line.ravel()
    # each pixel is seen from the pose of its acquisition line l + delta(s)
    q = (s - 0.5 * model.width) / (0.5 * model.width)
    acq = line + 4.0 * q - 1.5 * q * q
    np.testing.assert_allclose(model.acquisition_line(s, line), acq, atol=1e-12)
    o, d = model.lines_of_sight(s, line)
    ob, db = base.lines_of_sight(s, acq)
    np.testing.assert_allclose(o, ob, atol=1e-6)
    np.testing.assert_allclose(d, db, atol=1e-12)
    # ground -> image inverts image -> ground, at two heights
    for h in (0.0, 1500.0):
        lon, lat = model.localize(s, line, h)
        s2, l2 = model.project(lon, lat, h)
        assert np.max(np.abs(s2 - s)) < 1e-6 and np.max(np.abs(l2 - line)) < 1e-6
    # the delay moves the image of a ground point by about delta(s) lines
    lon, lat = base.localize(s, line, 0.0)
    _, l3 = model.project(lon, lat, 0.0)
    assert np.max(np.abs((line - l3) - (4.0 * q - 1.5 * q * q))) < 0.05
    back = EgsmModel.read_json(model.write_json(tmp_path / "d.json"))
    assert back.line_delay == model.line_delay
    assert EgsmModel.read_json(base.write_json(tmp_path / "b.json")).line_delay == ()
    with pytest.raises(InputError, match="line delay"):
        model.lines_of_sight_grid(np.arange(3.0), np.arange(3.0))


def test_line_delay_recovered_from_an_rpc(sim):
    """RPC fitted to a model whose detectors are acquired up to 5.5 lines apart: the rows' rays
    do not meet; the recovery finds the delay and reproduces the RPC far below Table III."""
    from egsm.core.rpc.fit import fit_rpc_to_model

    _, model = _delayed(sim)
    rpc, rep = fit_rpc_to_model(model, height_range=(0.0, 2000.0))
    assert max(rep.check_max_line, rep.check_max_sample) < 1e-3
    rec = recover_egsm(rpc)
    assert rec.meta["recovery"]["diagnostics"]["los_miss_max_m"] > 1.0
    assert rec.meta["recovery"]["line_delay"]["kept"] and rec.has_line_delay
    s = np.linspace(0, model.width, 11)
    # delta(s) up to a constant (a constant delay is a time shift absorbed by the orbit)
    dd = rec.line_delay_px(s) - model.line_delay_px(s)
    assert np.ptp(dd) < 0.01, dd
    assert abs(rec.focal_length / model.focal_length - 1.0) < 1e-6
    lines = np.linspace(0.0, model.height, 21)
    assert np.sqrt(np.mean(np.sum((rec.position(lines) - model.position(lines)) ** 2, 1))) < 0.5
    st = evaluate_egsm(rec, rpc, n_lines=21, n_samples=21)
    plain = recover_egsm(rpc, line_delay=False)
    st0 = evaluate_egsm(plain, rpc, n_lines=21, n_samples=21)
    # the RPC reproduces the delayed model to < 1e-3 px; without the delay ~0.01 px remain
    assert st.max_abs < 1e-3 and st.max_abs < 0.1 * st0.max_abs, (st, st0)


def test_zy3_refined_rpc_needs_the_line_delay():
    """WHU-TLC ZY-3 RPCs (refined by an image-space affine correction): rays of a row miss by
    ~20 m; with the line delay the EGSM meets the paper's worst row and GDAL agrees."""
    path = RPC_DIR / "zy3_tlc/whu_tlc_satmvs_re/rpc/0/base0126block0066.rpc"
    if not path.exists():
        pytest.skip("ZY-3 RPC not present")
    rpc = RPCModel.read(path)
    model = recover_egsm(rpc)
    assert model.has_line_delay
    st = evaluate_egsm(model, rpc, n_lines=31, n_samples=31)
    assert st.meets_paper(), st
    s0, l0, s1, l1 = rpc.image_domain()
    s, line = np.meshgrid(np.linspace(s0 + 0.5, s1 - 0.5, 9), np.linspace(l0 + 0.5, l1 - 0.5, 9))
    h = float(np.mean(rpc.height_range))
    lon, lat = model.localize(s.ravel(), line.ravel(), h)
    gs, gl, ok = _gdal_project(rpc, lon, lat, np.full(lon.size, h))
    assert ok.all() and max(np.max(np.abs(gs - s.ravel())), np.max(np.abs(gl - line.ravel()))) \
        < 0.05


def test_corner_crop_of_a_full_scene_polynomial():
    """A 500x500 WorldView-3 crop at the corner of its RPC's 42000x36000 domain: the raster's
    own nodes and weights keep the fit on the image (paper's worst row met)."""
    path = RPC_DIR / "worldview3/shareloc_buenos_aires/wv3_20.NTF"
    if not path.exists():
        pytest.skip("crop not present")
    rpc = RPCModel.read(path)
    st = evaluate_egsm(recover_egsm(rpc), rpc, n_lines=31, n_samples=31)
    assert st.meets_paper(), st


def test_noisy_frame_rpc_is_refused():
    """SkySat L1B RPC whose rows miss by ~70 m: the centres scatter in depth but do not move
    across the rays: a frame camera."""
    path = RPC_DIR / "skysat/rpcm_vrt/rpc_unsupported.xml"
    if not path.exists():
        pytest.skip("SkySat RPC not present")
    with pytest.raises(InputError, match="frame camera"):
        recover_egsm(RPCModel.read(path))
