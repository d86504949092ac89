"""RPC fitting (Tao & Hu 2001) against independent truth: an exactly representable RPC evaluated by
RPCModel, the simulator's nominal sensor models on an independent grid, and GDAL's RPC transformer.
"""

from __future__ import annotations

import numpy as np
import pytest
from osgeo import gdal

from egsm.core.errors import InputError
from egsm.core.rpc.fit import fit_rpc, fit_rpc_to_model, rpc_grid_points
from egsm.core.rpc.model import RPCModel
from egsm.core.simulate import SCENARIOS, build_scenario


def _synthetic_rpc() -> RPCModel:
    """A sane RPC with non-trivial cubic numerators and denominators (not fitted by us)."""
    rng = np.random.default_rng(42)
    ln = np.zeros(20)
    sn = np.zeros(20)
    ld = np.zeros(20)
    sd = np.zeros(20)
    ln[[0, 1, 2, 3]] = [0.002, -0.03, -1.01, 0.02]
    sn[[0, 1, 2, 3]] = [-0.001, 1.02, 0.02, -0.015]
    ln[4:] = rng.normal(0, 2e-3, 16)
    sn[4:] = rng.normal(0, 2e-3, 16)
    ld[0] = sd[0] = 1.0
    ld[1:] = rng.normal(0, 3e-3, 19)
    sd[1:] = rng.normal(0, 3e-3, 19)
    md = {
        "LINE_OFF": "2047.5", "SAMP_OFF": "1535.5", "LAT_OFF": "40.0", "LONG_OFF": "116.0",
        "HEIGHT_OFF": "500", "LINE_SCALE": "2048", "SAMP_SCALE": "1536", "LAT_SCALE": "0.04",
        "LONG_SCALE": "0.05", "HEIGHT_SCALE": "700",
        "LINE_NUM_COEFF": ln, "LINE_DEN_COEFF": ld, "SAMP_NUM_COEFF": sn, "SAMP_DEN_COEFF": sd,
    }
    return RPCModel.from_gdal_metadata(md, width=3072, height=4096)


def test_fit_recovers_a_representable_rpc_exactly():
    truth = _synthetic_rpc()
    # 3-D grid of ground points inside the normalisation box (not the same normalisation as the
    # fit will choose: the fitted coefficients differ, the function must not)
    g = np.linspace(-0.9, 0.9, 9)
    x, y, z = (a.ravel() for a in np.meshgrid(g, g, np.linspace(-0.9, 0.9, 5), indexing="ij"))
    lon = truth.lon_off + x * truth.lon_scale
    lat = truth.lat_off + y * truth.lat_scale
    h = truth.height_off + z * truth.height_scale
    s, l_ = truth.project(lon, lat, h)
    fitted, rep = fit_rpc(lon, lat, h, s, l_, width=3072, height=4096)
    assert rep.n_points == lon.size
    # independent check points: random inside the box
    rng = np.random.default_rng(7)
    xc, yc, zc = rng.uniform(-0.85, 0.85, (3, 2000))
    lc = truth.lon_off + xc * truth.lon_scale
    pc = truth.lat_off + yc * truth.lat_scale
    hc = truth.height_off + zc * truth.height_scale
    s0, l0 = truth.project(lc, pc, hc)
    s1, l1 = fitted.project(lc, pc, hc)
    err = np.hypot(s1 - s0, l1 - l0)
    print(f"representable RPC: fit RMS {rep.rms:.2e} px, check max {err.max():.2e} px")
    assert err.max() < 1e-5
    assert rep.rms < 1e-6


def test_normalisation_follows_gdal_raw_pixel_convention():
    truth = _synthetic_rpc()
    gx, gy, gz = rpc_grid_points((-0.9, -0.8, 0.9, 0.8), (-1.0, 1.0), (9, 9, 4))
    lon = truth.lon_off + gx * truth.lon_scale
    lat = truth.lat_off + gy * truth.lat_scale
    hh = 500.0 + 500.0 * gz
    s, l_ = truth.project(lon, lat, hh)
    fitted, _ = fit_rpc(lon, lat, hh, s, l_, width=3072, height=4096)
    assert fitted.samp_off == pytest.approx(3072 / 2 - 0.5)
    assert fitted.line_off == pytest.approx(4096 / 2 - 0.5)
    assert fitted.samp_scale == pytest.approx(1536.0)
    assert fitted.line_scale == pytest.approx(2048.0)
    assert fitted.lon_off == pytest.approx(0.5 * (lon.min() + lon.max()))
    assert fitted.lat_scale == pytest.approx(0.5 * (lat.max() - lat.min()))
    assert fitted.height_off == pytest.approx(500.0)
    assert fitted.height_scale == pytest.approx(500.0)
    # without the raster size: centre / half range of the raw (pixel - 0.5) image coordinates
    free, _ = fit_rpc(lon, lat, hh, s, l_)
    assert free.samp_off == pytest.approx(0.5 * (s.min() + s.max()) - 0.5)
    assert free.line_scale == pytest.approx(0.5 * (l_.max() - l_.min()))


@pytest.mark.parametrize("name", SCENARIOS)
def test_terrain_independent_fit_to_nominal_models(name):
    sc = build_scenario(name, seed=3)
    worst = 0.0
    for im in sc.images:
        m = im.nominal_model
        rpc, rep = fit_rpc_to_model(m, height_range=sc.height_range, grid=(21, 21, 7))
        # the report's check grid is independent of the fit grid; verify it once more on random
        # points (model localize -> RPC project)
        rng = np.random.default_rng(11)
        s = rng.uniform(0, m.width, 3000)
        l_ = rng.uniform(0, m.height, 3000)
        h = rng.uniform(*sc.height_range, 3000)
        lon, lat = m.localize(s, l_, h)
        ps, pl = rpc.project(lon, lat, h)
        rms = float(np.sqrt(np.mean((ps - s) ** 2 + (pl - l_) ** 2)))
        mx = float(np.max(np.hypot(ps - s, pl - l_)))
        print(f"{name} {im.image_id}: {rep.summary()}; random RMS {rms:.2e} max {mx:.2e} px")
        assert rep.n_check > 10 * rep.n_points / 2
        assert rep.check_rms <= 0.01 and rms <= 0.01
        assert max(rep.check_max_line, rep.check_max_sample) <= 0.02 and mx <= 0.02
        worst = max(worst, rms)
    assert worst < 1e-3  # what the smooth nominal models actually reach (~1e-6 px)


def test_fitted_rpc_agrees_with_gdal_transformer():
    sc = build_scenario("zy3", seed=1, n_strips=1)
    im = sc.images[0]
    rpc, _ = fit_rpc_to_model(im.nominal_model, height_range=sc.height_range)
    ds = gdal.GetDriverByName("MEM").Create("", rpc.width, rpc.height, 1, gdal.GDT_Byte)
    assert ds.SetMetadata(rpc.to_gdal_metadata(), "RPC") == 0
    tr = gdal.Transformer(ds, None, ["METHOD=RPC"])
    rng = np.random.default_rng(5)
    s = rng.uniform(0, rpc.width, 500)
    l_ = rng.uniform(0, rpc.height, 500)
    h = rng.uniform(*sc.height_range, 500)
    lon, lat = im.nominal_model.localize(s, l_, h)
    pts, ok = tr.TransformPoints(1, list(zip(lon.tolist(), lat.tolist(), h.tolist(), strict=True)))
    assert all(ok)
    g = np.array(pts)[:, :2]
    ps, pl = rpc.project(lon, lat, h)
    d = np.max(np.abs(np.column_stack([ps, pl]) - g))
    print(f"GDAL RPC transformer vs fitted RPC: max {d:.2e} px")
    assert d < 1e-6


def test_bad_inputs_raise_input_error():
    x = np.zeros(10)
    with pytest.raises(InputError, match="at least 39"):
        fit_rpc(x, x, x, x, x)
    with pytest.raises(InputError, match="same length"):
        fit_rpc(np.zeros(50), np.zeros(49), np.zeros(50), np.zeros(50), np.zeros(50))
    with pytest.raises(InputError, match="iterations"):
        fit_rpc(*np.random.default_rng(0).normal(size=(5, 60)), iterations=0)
    with pytest.raises(InputError, match="unknown normalization"):
        fit_rpc(*np.random.default_rng(0).normal(size=(5, 60)), normalization={"FOO": 1.0})
