"""RPC regeneration on the simulator's ZY-3-like block: accuracy against the true / nominal
models, the correction grid, and that plain GDAL reads every RPC written."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from osgeo import gdal

from egsm.core.errors import InputError
from egsm.core.regen import regenerate_rpc, write_image_with_rpc
from egsm.core.rpc.model import RPCModel
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def zy3():
    """One ZY-3-like strip (3 images of 8192 / 5120 px, jitter ~1 px, CCD deformation 0.6 px)."""
    return simulate_block("zy3", None, n_tie=100, n_gcp=2, n_check=2, n_strips=1)


def _random_check(model, rpc, hr, n=4000, seed=5):
    """2-D image error (px) of ``rpc`` (with its grid) against ``model`` on random points: image
    points + heights uniform over the image / height range (independent of the fit and check
    grids), localized by the model, projected by the RPC."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(0, model.width, n)
    l_ = rng.uniform(0, model.height, n)
    h = rng.uniform(*hr, n)
    lon, lat = model.localize(s, l_, h)
    ps, pl = rpc.project(lon, lat, h)
    return np.hypot(ps - s, pl - l_)


def _jitter_px(model) -> float:
    """Amplitude (px) of the largest attitude jitter term of the model's pass."""
    return max(t.amplitude for t in model.attitude.jitter.terms) * model.focal_length


@pytest.mark.parametrize("image_id", ["S1_NAD", "S1_FWD"])
def test_nominal_model_rpc_only(zy3, tmp_path, image_id):
    hr = zy3.scenario.height_range
    nom = zy3.nominal_model(image_id)
    res = regenerate_rpc(nom, tmp_path, height_range=hr)
    # the smooth (nominal) model is held by the RPC alone: <= 0.01 px, no grid
    assert res.check_rms_px <= 0.01 and res.fit_rms_px <= 0.01
    assert not res.grid_written and res.grid_path is None and "no correction grid" in res.reason
    assert not os.path.exists(tmp_path / f"{image_id}_grid.tif")
    e = _random_check(nom, RPCModel.read(res.rpc_path), hr)
    assert np.sqrt(np.mean(e ** 2)) <= 0.01
    assert res.rpc_path == str(tmp_path / f"{image_id}_RPC.TXT")


@pytest.mark.parametrize("image_id", ["S1_NAD", "S1_FWD"])
def test_true_model_needs_grid(zy3, tmp_path, image_id):
    hr = zy3.scenario.height_range
    true = zy3.true_model(image_id)
    res = regenerate_rpc(true, tmp_path, height_range=hr, write_rpb=True)
    amp = _jitter_px(true)
    # the RPC alone leaves jitter-sized residuals (a sinusoid of amplitude A has RMS A/sqrt(2);
    # the cubic part is absorbed, the CCD steps add)
    assert 0.2 * amp < res.check_rms_px < 2.0 * amp
    assert res.grid_written and "exceeds the threshold" in res.reason
    assert res.grid_rms_px <= 0.02 and res.final_rms_px == res.grid_rms_px
    # the files, read back as a user would, on independent random points
    m = RPCModel.read(res.rpc_path, correction_grid=res.grid_path)
    e = _random_check(true, m, hr)
    assert np.sqrt(np.mean(e ** 2)) <= 0.02
    e_rpc = _random_check(true, RPCModel.read(res.rpc_path), hr)
    assert np.sqrt(np.mean(e_rpc ** 2)) > 5 * np.sqrt(np.mean(e ** 2))
    g = res.grid
    assert g.n_layers == 1  # the jitter/CCD residual hardly depends on height
    assert g.info["height_dependence_px"] < 0.05
    # the spacing resolves the jitter: several nodes per dominant period
    assert g.spacing[1] < g.info["dominant_line_period_px"] / 8
    # RPB written and equal
    rpb = RPCModel.read(res.rpb_path)
    assert np.allclose(np.vstack(rpb.coefficients), np.vstack(m.coefficients), rtol=1e-12)


def _gdal_project(ds, lon, lat, h):
    tr = gdal.Transformer(ds, None, ["METHOD=RPC", f"RPC_HEIGHT={h}"])
    pts, ok = tr.TransformPoints(1, [(float(a), float(b), 0.0) for a, b in zip(lon, lat,
                                                                               strict=True)])
    assert all(ok)
    return np.array(pts)[:, :2]


def test_gdal_reads_every_written_rpc(zy3, tmp_path):
    iid = "S1_BWD"
    hr = zy3.scenario.height_range
    true = zy3.true_model(iid)
    # an input image with the vendor RPC in a sidecar (old RPC), in its own folder
    src_dir = tmp_path / "input"
    src_dir.mkdir()
    src = src_dir / f"{iid}.tif"
    w, hgt = true.width, true.height
    gdal.GetDriverByName("GTiff").Create(str(src), w, hgt, 1, gdal.GDT_Byte,
                                         ["SPARSE_OK=TRUE", "TILED=YES"]).FlushCache()
    zy3.vendor_rpc(iid).write(src_dir / f"{iid}_RPC.TXT")
    before = {p: os.path.getmtime(p) for p in src_dir.iterdir()}
    out = tmp_path / "out"
    res = regenerate_rpc(true, out, height_range=hr, write_rpb=True, image_path=src,
                         image_copy="vrt")
    assert {p: os.path.getmtime(p) for p in src_dir.iterdir()} == before  # inputs untouched
    ours = RPCModel.read(res.rpc_path)
    rng = np.random.default_rng(7)
    s, l_ = rng.uniform(0, w, 200), rng.uniform(0, hgt, 200)
    h = 0.5 * (hr[0] + hr[1])
    lon, lat = ours.localize(s, l_, h)
    expect = np.column_stack([s, l_])
    # 1) the _RPC.TXT as the sidecar of a raster <image_id>.tif (a copy in a fresh folder)
    side = tmp_path / "sidecar"
    side.mkdir()
    shutil.copy(src, side / f"{iid}.tif")
    shutil.copy(res.rpc_path, side / f"{iid}_RPC.TXT")
    # 2) the .RPB the same way
    side2 = tmp_path / "rpb"
    side2.mkdir()
    shutil.copy(src, side2 / f"{iid}.tif")
    shutil.copy(res.rpb_path, side2 / f"{iid}.RPB")
    # 3) the VRT copy (must carry the refined RPC, not the input's vendor sidecar) and 4) a
    # GeoTIFF copy
    tif = write_image_with_rpc(src, ours, tmp_path / f"{iid}_copy.tif", vrt=False)
    for path in (side / f"{iid}.tif", side2 / f"{iid}.tif", res.image_path, tif):
        dsx = gdal.Open(str(path))
        got = _gdal_project(dsx, lon, lat, h)
        assert np.max(np.abs(got - expect)) < 1e-6, path
    vendor = _gdal_project(gdal.Open(str(src)), lon, lat, h)
    assert np.max(np.abs(vendor - expect)) > 1.0  # the old RPC is really different
    assert str(res.image_path).endswith(f"{iid}_refined.vrt")


def test_refuses_output_beside_a_raster_of_that_name(zy3, tmp_path):
    (tmp_path / "S1_NAD.tif").write_bytes(b"")
    with pytest.raises(InputError, match="GDAL would read"):
        regenerate_rpc(zy3.nominal_model("S1_NAD"), tmp_path,
                       height_range=zy3.scenario.height_range)
    with pytest.raises(InputError, match="height_range"):
        regenerate_rpc(zy3.nominal_model("S1_NAD"), tmp_path / "x")


def test_regenerate_from_an_rpc(zy3, tmp_path):
    rpc = zy3.vendor_rpc("S1_NAD")
    res = regenerate_rpc(rpc, tmp_path, image_id="vendor_refit")
    assert res.check_rms_px <= 0.01 and not res.grid_written
    assert res.height_range == pytest.approx(rpc.height_range)
