"""egsm orthorectification engine: identical to ``gdalwarp -rpc -to RPC_DEM`` without a grid,
default output grid, DEM errors, cancel (nothing left behind), the misregistration measure."""

from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest
from osgeo import gdal
from scipy import ndimage

from egsm.core.dem import write_dem_geotiff
from egsm.core.errors import Cancelled, DEMError, InputError
from egsm.core.feedback import Feedback
from egsm.core.geodesy import utm_epsg_for
from egsm.core.ortho import measure_misregistration, orthorectify
from egsm.core.ortho.warp import warp_by_inverse_map
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    block = simulate_block("rendered_pair", d, render=True, n_tie=50, n_gcp=2, n_check=2,
                           width=800, lines=800)
    iid = block.image_ids[0]
    return {"dir": d, "block": block, "image": str(d / "images" / f"{iid}.tif"),
            "dem": str(d / "dem.tif"), "iid": iid}


def test_same_as_gdalwarp_rpc_dem(scene, tmp_path):
    o = orthorectify(scene["image"], tmp_path / "ours.tif", dem=scene["dem"])
    g = o.grid
    # default grid: local UTM, the image GSD (1.5 m in this scenario), whole pixels
    lon, lat = scene["block"].vendor_rpc(scene["iid"]).localize(400.0, 400.0, 400.0)
    assert g.epsg == utm_epsg_for(float(lon), float(lat))
    assert g.resolution[0] == pytest.approx(1.5, rel=0.1)
    assert g.geotransform[0] % g.resolution[0] == pytest.approx(0.0, abs=1e-6)
    xmin, ymin, xmax, ymax = g.bounds
    ref = tmp_path / "gdal.tif"
    subprocess.run(
        ["gdalwarp", "-q", "-rpc", "-to", f"RPC_DEM={scene['dem']}", "-t_srs", f"EPSG:{g.epsg}",
         "-te", repr(xmin), repr(ymin), repr(xmax), repr(ymax), "-tr", repr(g.resolution[0]),
         repr(g.resolution[1]), "-r", "bilinear", "-et", "0", "-wo", "XSCALE=1", "-wo",
         "YSCALE=1", "-dstnodata", "0", scene["image"], str(ref)], check=True)
    a = gdal.Open(o.path).ReadAsArray().astype(float)
    b = gdal.Open(str(ref)).ReadAsArray().astype(float)
    both = (a > 0) & (b > 0)
    assert both.sum() > 0.95 * max((a > 0).sum(), (b > 0).sum())  # same footprint
    d = np.abs(a - b)[both]
    assert d.mean() < 0.05 and np.percentile(d, 99.9) <= 1.0  # uint8 rounding only
    m = measure_misregistration(a, b, 128)
    assert m.n > 5 and m.max < 0.01
    ds = gdal.Open(o.path)
    assert ds.GetRasterBand(1).GetNoDataValue() == 0
    assert ds.GetSpatialRef().GetAuthorityCode(None) == str(g.epsg)


def test_dem_errors(scene, tmp_path):
    dem = gdal.Open(scene["dem"])
    arr = dem.ReadAsArray()
    gt = list(dem.GetGeoTransform())
    far = list(gt)
    far[0] += 3.0  # three degrees east: does not cover the image
    write_dem_geotiff(tmp_path / "far.tif", arr, far, 4326)
    with pytest.raises(DEMError, match="does not cover the image"):
        orthorectify(scene["image"], tmp_path / "o.tif", dem=tmp_path / "far.tif")
    write_dem_geotiff(tmp_path / "nocrs.tif", arr, gt, None)
    with pytest.raises(DEMError, match="no coordinate reference system"):
        orthorectify(scene["image"], tmp_path / "o.tif", dem=tmp_path / "nocrs.tif")
    with pytest.raises(DEMError, match="does not exist"):
        orthorectify(scene["image"], tmp_path / "o.tif", dem=tmp_path / "missing.tif")
    with pytest.raises(InputError, match="datum"):
        orthorectify(scene["image"], tmp_path / "o.tif", dem=scene["dem"], dem_datum="nad27")
    assert not os.path.exists(tmp_path / "o.tif")


class _CancelAfter(Feedback):
    def __init__(self, n):
        self.n, self.calls = n, 0

    def set_progress(self, percent):
        self.calls += 1

    def is_cancelled(self):
        return self.calls > self.n


def test_cancel_leaves_nothing(scene, tmp_path):
    with pytest.raises(Cancelled):
        orthorectify(scene["image"], tmp_path / "o.tif", dem=scene["dem"],
                     feedback=_CancelAfter(1))
    assert os.listdir(tmp_path) == []


def test_engine_reproduces_an_affine_map(tmp_path):
    """The geolocation-array warp: an affine output -> image map is reproduced exactly (a
    linear ramp image resampled bilinearly gives back the mapped coordinate)."""
    src = tmp_path / "ramp.tif"
    w, h = 300, 200
    jj, ii = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    ds = gdal.GetDriverByName("GTiff").Create(str(src), w, h, 2, gdal.GDT_Float64)
    ds.GetRasterBand(1).WriteArray(jj + 1000.0)
    ds.GetRasterBand(2).WriteArray(ii + 1000.0)
    ds = None

    def fn(col, row):
        return 1.3 * col + 0.2 * row + 10.0, -0.1 * col + 1.1 * row + 5.0

    out = tmp_path / "out.tif"
    warp_by_inverse_map(src, out, None, 150, 120, fn, step=8, nodata=0, tile=64)
    a = gdal.Open(str(out)).ReadAsArray()
    cc, rr = np.meshgrid(np.arange(150) + 0.5, np.arange(120) + 0.5)
    es, el = fn(cc, rr)
    inner = (es > 1) & (es < w - 1) & (el > 1) & (el < h - 1)
    assert inner.sum() > 10000
    assert np.max(np.abs(a[0] - 1000.0 - es)[inner]) < 1e-9
    assert np.max(np.abs(a[1] - 1000.0 - el)[inner]) < 1e-9
    assert np.all(a[0][(es < -1) | (es > w + 1)] == 0)  # nodata outside the source


def test_misregistration_recovers_a_known_shift():
    rng = np.random.default_rng(0)
    base = ndimage.gaussian_filter(rng.normal(0, 1, (400, 400)), 2.0)
    base = 120 + 40 * base / base.std()
    shifted = ndimage.shift(base, (0.3, -0.45), order=5, mode="nearest")
    m = measure_misregistration(base, shifted, 64, nodata=None)
    assert m.n >= 25
    # ndimage.shift moves content by (+0.3 rows, -0.45 cols): b(x + d) = a(x), d = (-0.45, 0.3)
    assert m.mean_dx == pytest.approx(-0.45, abs=0.005)
    assert m.mean_dy == pytest.approx(0.3, abs=0.005)
    assert np.std(m.dx) < 0.01


def test_grid_of_another_image_is_refused(scene, tmp_path):
    from egsm.core.regen import CorrectionGrid

    g = CorrectionGrid.from_nodes(0.0, 100.0, 0.0, 100.0, np.zeros((3, 3)), np.zeros((3, 3)),
                                  width=200, height=200, image_id="OTHER")
    with pytest.raises(InputError, match="belongs to a 200 x 200 px image"):
        orthorectify(scene["image"], tmp_path / "o.tif", dem=scene["dem"], grid=g)
