"""Correction grid: convention, GeoTIFF round trip, RPCModel hook, point correction, bad files."""

from __future__ import annotations

import numpy as np
import pytest
from osgeo import gdal

from egsm.core.errors import InputError, RPCFormatError
from egsm.core.regen import CorrectionGrid, correct_image_points, project_with_grid
from egsm.core.regen.apply import correct_points_csv
from egsm.core.rpc.model import RPCModel
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def rpc_model():
    """A vendor-style RPC of a small simulated image (2000 x 2000 px)."""
    block = simulate_block("rendered_pair", None, render=False, n_tie=50, n_gcp=2, n_check=2)
    return block.vendor_rpc(block.image_ids[0]), block


def smooth_grid(w=2000, h=2000, step=(50, 100), layers=None):
    """A grid sampling an analytic smooth field (px): ds = 0.3 sin, dl = 0.2 cos."""
    sn = np.arange(0, w + step[0], step[0], dtype=float)
    ln = np.arange(0, h + step[1], step[1], dtype=float)
    ss, ll = np.meshgrid(sn, ln)
    ds = 0.3 * np.sin(2 * np.pi * ll / 1200.0) + 1e-4 * ss
    dl = 0.2 * np.cos(2 * np.pi * ss / 900.0) - 5e-5 * ll
    if layers:
        ds = np.stack([ds * (1 + 0.1 * k) for k in range(len(layers))])
        dl = np.stack([dl + 0.01 * k for k in range(len(layers))])
    return CorrectionGrid.from_nodes(0.0, step[0], 0.0, step[1], ds, dl, width=w, height=h,
                                     heights=layers, image_id="IMG")


def test_bilinear_exact_on_linear_field_and_clamped():
    # a linear field is reproduced exactly by bilinear interpolation; beyond the nodes it is
    # clamped (constant)
    sn = np.arange(0, 101, 10.0)
    ln = np.arange(0, 61, 20.0)
    ss, ll = np.meshgrid(sn, ln)
    g = CorrectionGrid.from_nodes(0.0, 10.0, 0.0, 20.0, 0.01 * ss - 0.02 * ll, 0.5 + 0.001 * ll)
    rng = np.random.default_rng(1)
    s, l_ = rng.uniform(0, 100, 500), rng.uniform(0, 60, 500)
    ds, dl = g.correction(s, l_)
    assert np.allclose(ds, 0.01 * s - 0.02 * l_, atol=1e-12)
    assert np.allclose(dl, 0.5 + 0.001 * l_, atol=1e-12)
    ds_out, dl_out = g.correction(np.array([-50.0, 500.0]), np.array([-10.0, 900.0]))
    assert np.allclose(ds_out, [0.0, 0.01 * 100 - 0.02 * 60])
    assert np.allclose(dl_out, [0.5, 0.5 + 0.001 * 60])
    # node positions follow the geotransform (nodes at cell centres)
    assert g.geotransform[0] == -5.0 and g.geotransform[3] == -10.0
    assert np.allclose(g.sample_nodes, sn) and np.allclose(g.line_nodes, ln)
    nan_s, _ = g.correction(np.nan, 3.0)
    assert np.isnan(nan_s)


def test_write_read_roundtrip_gdal_sees_convention(tmp_path):
    g = smooth_grid()
    p = g.write(tmp_path / "IMG_grid.tif")
    ds = gdal.Open(p)
    assert ds.RasterCount == 2 and ds.GetSpatialRef() is None
    gt = ds.GetGeoTransform()
    assert gt == pytest.approx(g.geotransform)
    # GDAL's own view: band 1 at cell (col, row) is the sample correction of the node at image
    # (gt0 + (col + 0.5) gt1, gt3 + (row + 0.5) gt5)
    col, row = 7, 3
    b1 = ds.GetRasterBand(1).ReadAsArray()[row, col]
    b2 = ds.GetRasterBand(2).ReadAsArray()[row, col]
    s, l_ = gt[0] + (col + 0.5) * gt[1], gt[3] + (row + 0.5) * gt[5]
    assert b1 == pytest.approx(0.3 * np.sin(2 * np.pi * l_ / 1200.0) + 1e-4 * s)
    assert b2 == pytest.approx(0.2 * np.cos(2 * np.pi * s / 900.0) - 5e-5 * l_)
    md = ds.GetMetadata()
    assert md["EGSM_FORMAT"] == "egsm-correction-grid" and "RPC(lon, lat, h)" in md[
        "EGSM_GRID_CONVENTION"]
    r = CorrectionGrid.read(p)
    assert np.array_equal(r.ds, g.ds) and np.array_equal(r.dl, g.dl)
    assert r.geotransform == g.geotransform and (r.width, r.height) == (2000, 2000)
    assert r.image_id == "IMG"


def test_layered_grid_roundtrip_and_height_interpolation(tmp_path):
    g = smooth_grid(layers=(100.0, 300.0, 700.0))
    r = CorrectionGrid.read(g.write(tmp_path / "g.tif"))
    assert r.n_layers == 3 and r.heights == (100.0, 300.0, 700.0)
    s, l_ = np.array([333.0, 1500.0]), np.array([444.0, 10.0])
    d0 = g.correction(s, l_, 100.0)
    d1 = g.correction(s, l_, 300.0)
    mid = g.correction(s, l_, 200.0)
    assert np.allclose(mid[0], 0.5 * (d0[0] + d1[0])) and np.allclose(mid[1], 0.5 * (d0[1] +
                                                                                      d1[1]))
    assert np.allclose(g.correction(s, l_, -1e4)[0], d0[0])  # clamped below
    assert np.allclose(r.correction(s, l_, 650.0)[1], g.correction(s, l_, 650.0)[1])


def test_rpcmodel_hook_projects_and_localizes_through_grid(rpc_model, tmp_path):
    rpc, _ = rpc_model
    g = smooth_grid()
    rpc_path = tmp_path / "IMG_RPC.TXT"
    rpc.write(rpc_path)
    grid_path = g.write(tmp_path / "IMG_grid.tif")
    m = RPCModel.read(rpc_path, correction_grid=grid_path)
    rng = np.random.default_rng(2)
    s, l_ = rng.uniform(0, 2000, 300), rng.uniform(0, 2000, 300)
    h = rng.uniform(*rpc.height_range, 300)
    lon, lat = rpc.localize(s, l_, h)
    ps, pl = m.project(lon, lat, h)
    ds, dl = g.correction(s, l_)
    # true = RPC(ground) + grid(RPC(ground)); RPC(ground) = (s, l) by construction
    assert np.max(np.abs(ps - (s + ds))) < 1e-6 and np.max(np.abs(pl - (l_ + dl))) < 1e-6
    ts, tl = project_with_grid(rpc, g, lon, lat, h)
    assert np.allclose(ts, ps, atol=1e-9) and np.allclose(tl, pl, atol=1e-9)
    lon2, lat2 = m.localize(ps, pl, h)  # localize inverts project (1e-9 deg ~ 0.1 mm)
    assert np.max(np.abs(lon2 - lon)) < 1e-9 and np.max(np.abs(lat2 - lat)) < 1e-9


def test_correct_image_points_roundtrip(rpc_model, tmp_path):
    rpc, _ = rpc_model
    g = smooth_grid()
    rng = np.random.default_rng(3)
    ms, ml = rng.uniform(0, 2000, 1000), rng.uniform(0, 2000, 1000)
    rs, rl = correct_image_points((rpc, g), ms, ml, "to_rpc")
    ds, dl = g.correction(rs, rl)
    assert np.max(np.abs(rs + ds - ms)) < 1e-8 and np.max(np.abs(rl + dl - ml)) < 1e-8
    ts, tl = correct_image_points(rpc.with_correction_grid(g), rs, rl, "to_true")
    assert np.max(np.abs(ts - ms)) < 1e-8 and np.max(np.abs(tl - ml)) < 1e-8
    with pytest.raises(InputError, match="direction"):
        correct_image_points((rpc, g), ms, ml, "sideways")
    # CSV front end
    src = tmp_path / "pts.csv"
    src.write_text("id,sample,line\n" + "".join(f"P{k},{a!r},{b!r}\n" for k, (a, b) in
                                                enumerate(zip(ms[:5], ml[:5], strict=True))))
    stats = correct_points_csv(src, tmp_path / "out.csv", (rpc, g), "to_rpc")
    rows = (tmp_path / "out.csv").read_text().splitlines()
    assert rows[0] == "id,sample,line,sample_rpc,line_rpc" and len(rows) == 6
    vals = np.array([[float(x) for x in r.split(",")[3:]] for r in rows[1:]])
    assert np.allclose(vals[:, 0], rs[:5], atol=1e-6) and np.allclose(vals[:, 1], rl[:5],
                                                                      atol=1e-6)
    assert stats["n_points"] == 5
    with pytest.raises(InputError, match="no column 'x'"):
        correct_points_csv(src, tmp_path / "o2.csv", (rpc, g), sample_column="x")


def test_bad_grid_files(tmp_path, rpc_model):
    with pytest.raises(InputError, match="does not exist"):
        CorrectionGrid.read(tmp_path / "missing.tif")
    # a DEM (has a CRS, one band, no egsm metadata)
    dem = tmp_path / "dem.tif"
    ds = gdal.GetDriverByName("GTiff").Create(str(dem), 10, 10, 1, gdal.GDT_Float32)
    ds.SetGeoTransform((116.0, 0.001, 0, 40.0, 0, -0.001))
    ds.SetProjection('GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]]'
                     ',PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]]')
    ds = None
    with pytest.raises(RPCFormatError, match="not an egsm correction grid"):
        CorrectionGrid.read(dem)
    # an egsm-looking file with a CRS / wrong band count
    g = smooth_grid()
    p = g.write(tmp_path / "g.tif")
    ds = gdal.Open(p, gdal.GA_Update)
    ds.SetProjection(gdal.Open(str(dem)).GetProjection())
    ds = None
    with pytest.raises(RPCFormatError, match="has a CRS"):
        CorrectionGrid.read(p)
    one = tmp_path / "one.tif"
    ds = gdal.GetDriverByName("GTiff").Create(str(one), 4, 4, 3, gdal.GDT_Float64)
    ds.SetGeoTransform((0, 1, 0, 0, 0, 1))
    ds.SetMetadata({"EGSM_FORMAT": "egsm-correction-grid"})
    ds = None
    with pytest.raises(RPCFormatError, match="3 band"):
        CorrectionGrid.read(one)
    txt = tmp_path / "notes.tif"
    txt.write_text("not a raster")
    with pytest.raises(RPCFormatError, match="cannot open"):
        CorrectionGrid.read(txt)
    rpc, _ = rpc_model
    rpc.write(tmp_path / "X_RPC.TXT")
    with pytest.raises(RPCFormatError):
        RPCModel.read(tmp_path / "X_RPC.TXT", correction_grid=dem)
