"""Ortho accuracy on the simulator's rendered pair (true model with jitter and CCD deformation):
refined RPC + correction grid regenerated from the true model vs the truth orthophoto, measured
by correlation over a grid of windows; vendor RPC and refined RPC without grid clearly worse."""

from __future__ import annotations

import os

import numpy as np
import pytest
from osgeo import gdal

from egsm.core.ortho import measure_misregistration, orthorectify
from egsm.core.regen import regenerate_rpc, resample_through_grid
from egsm.core.simulate import simulate_block

#: Correlation windows (px) and the low-pass applied first (px): see measure_misregistration.
WINDOW, SIGMA = 128, 1.0


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("pair")
    block = simulate_block("rendered_pair", d, render=True, n_tie=50, n_gcp=2, n_check=2,
                           width=1000, lines=2000)
    iid = block.image_ids[0]
    res = regenerate_rpc(block.true_model(iid), d / "regen",
                         height_range=block.scenario.height_range)
    tds = gdal.Open(str(d / "truth" / "orthophoto.tif"))
    gt = tds.GetGeoTransform()
    w, h = tds.RasterXSize, tds.RasterYSize
    grid = dict(crs=4326, resolution=(gt[1], -gt[5]),
                bounds=(gt[0], gt[3] + h * gt[5], gt[0] + w * gt[1], gt[3]))
    return {"dir": d, "block": block, "iid": iid, "regen": res,
            "image": str(d / "images" / f"{iid}.tif"), "dem": str(d / "dem.tif"),
            "truth": tds.ReadAsArray().astype(float), "grid": grid}


def _shifts(pair, path):
    a = gdal.Open(str(path)).ReadAsArray().astype(float)
    return measure_misregistration(pair["truth"], a, WINDOW, smooth_sigma=SIGMA)


def test_refined_rpc_and_grid_match_truth(pair, tmp_path):
    res = pair["regen"]
    assert res.grid_written  # jitter 0.5 px @ 4 Hz + CCD deformation: the RPC cannot hold them
    o = orthorectify(pair["image"], tmp_path / "o.tif", rpc=res.rpc_path, grid=res.grid_path,
                     dem=pair["dem"], dem_datum="ellipsoid", **pair["grid"])
    assert o.grid_applied and o.map_error_px <= 0.01
    m = _shifts(pair, o.path)
    assert m.n >= 20
    assert m.rms <= 0.1 and m.max <= 0.1, (m.rms, m.max)

    # without the grid (refined RPC alone) and with the vendor RPC: clearly worse
    o2 = orthorectify(pair["image"], tmp_path / "nogrid.tif", rpc=res.rpc_path,
                      dem=pair["dem"], **pair["grid"])
    m2 = _shifts(pair, o2.path)
    assert not o2.grid_applied
    assert m2.rms > 2 * m.rms and m2.max > 0.1, (m2.rms, m2.max)
    o3 = orthorectify(pair["image"], tmp_path / "vendor.tif", dem=pair["dem"], **pair["grid"])
    m3 = _shifts(pair, o3.path)
    assert m3.rms > 1.0, m3.rms  # the vendor RPC carries the nominal model's biases
    print(f"ortho vs truth (window {WINDOW}): RPC+grid rms {m.rms:.3f} max {m.max:.3f}; RPC "
          f"alone rms {m2.rms:.3f} max {m2.max:.3f}; vendor rms {m3.rms:.2f} px")


def test_resample_through_grid_then_plain_rpc(pair, tmp_path):
    """The paper's "resample the imagery": after it, the refined RPC alone describes the image.

    Truth: the image the plain refined RPC would see, rendered directly (each pixel centre
    localized through the plain RPC on the analytic terrain, radiance of the ground texture
    there), on a 512 x 512 crop; the resampled image must match it as the ortho does."""
    from egsm.core.simulate.block import texture_for

    res = pair["regen"]
    out = resample_through_grid(pair["image"], res.rpc, None, tmp_path / "resampled.tif")
    ds = gdal.Open(out)
    assert (ds.RasterXSize, ds.RasterYSize) == (1000, 2000)
    md = ds.GetMetadata("RPC")  # GDAL reads the plain refined RPC from the output
    assert float(md["LINE_OFF"]) == pytest.approx(res.rpc.line_off)
    assert np.allclose([float(v) for v in md["LINE_NUM_COEFF"].split()], res.rpc.line_num,
                       rtol=1e-13, atol=0)
    block = pair["block"]
    plain = res.rpc.with_correction_grid(None)
    r0, c0, n = 744, 244, 512
    jj, ii = np.meshgrid(c0 + np.arange(n) + 0.5, r0 + np.arange(n) + 0.5)
    lon, lat = plain.localize(jj.ravel(), ii.ravel(), block.terrain)
    truth = np.rint(texture_for(block.scenario).radiance(block.terrain, lon, lat)).reshape(n, n)
    got = ds.ReadAsArray()[r0:r0 + n, c0:c0 + n].astype(float)
    m = measure_misregistration(truth, got, WINDOW, smooth_sigma=SIGMA)
    assert m.n >= 9 and m.rms <= 0.1 and m.max <= 0.1, (m.rms, m.max)
    # and the original image against the same truth is off by the grid's correction
    orig = gdal.Open(pair["image"]).ReadAsArray()[r0:r0 + n, c0:c0 + n].astype(float)
    m0 = measure_misregistration(truth, orig, WINDOW, smooth_sigma=SIGMA)
    assert m0.rms > 2 * m.rms, (m0.rms, m.rms)
    print(f"resampled through the grid vs plain-RPC truth: rms {m.rms:.3f} max {m.max:.3f}; "
          f"original image: rms {m0.rms:.3f} px")
    assert os.path.getsize(pair["image"]) > 0
