"""egsm:rpcfootprint through Processing: golden values against GDAL, error paths, the toolbox's
background-thread path (QgsProcessingAlgRunnerTask) and loading + styling of the result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyproj
import pytest
from osgeo import gdal
from qgis.core import (
    QgsApplication,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingFeedback,
    QgsProject,
    QgsVectorLayer,
)

ALOS_TIF = "alos_avnir2/gdal_autotest/IMG-md_alos.tif"
WV3_RPB = "worldview3/gdal_autotest/md_dg.RPB"

FIELD_NAMES = ["source", "image_id", "sensor", "width", "height", "gsd_m", "h_min", "h_max",
               "h_ref", "incidence_deg", "azimuth_deg", "format"]


def gdal_corners(path: str, height: float) -> np.ndarray:
    """Image corners (0,0), (W,0), (W,H), (0,H) localized by GDAL's own RPC transformer at a
    constant height, iterated to 1e-9 px (GDAL's default stops at 0.1 px). Returns (4, 2)."""
    ds = gdal.Open(path)
    assert ds is not None
    width, rows = ds.RasterXSize, ds.RasterYSize
    tr = gdal.Transformer(ds, None, ["METHOD=RPC", f"RPC_HEIGHT={height}",
                                     "RPC_PIXEL_ERROR_THRESHOLD=1e-9", "RPC_MAX_ITERATIONS=100"])
    out = []
    for px, py in [(0, 0), (width, 0), (width, rows), (0, rows)]:
        ok, (lon, lat, _z) = tr.TransformPoint(0, float(px), float(py), 0.0)
        assert ok
        out.append((lon, lat))
    return np.array(out)


def gdal_project(path: str, lon: np.ndarray, lat: np.ndarray, h: float) -> np.ndarray:
    """Ground -> pixel with GDAL's RPC transformer (exact, no iteration). Returns (n, 2)."""
    ds = gdal.Open(path)
    tr = gdal.Transformer(ds, None, ["METHOD=RPC"])
    xyz = [(float(x), float(y), h) for x, y in zip(lon, lat, strict=True)]
    pts, ok = tr.TransformPoints(1, xyz)
    assert all(ok)
    return np.array(pts)[:, :2]


def read_layer(path) -> QgsVectorLayer:
    layer = QgsVectorLayer(str(path), "footprints", "ogr")
    assert layer.isValid(), path
    return layer


def ring(feature) -> np.ndarray:
    geom = feature.geometry()
    assert not geom.isMultipart()
    return np.array([(p.x(), p.y()) for p in geom.asPolygon()[0]])


def rpc_heights(path: str) -> tuple[float, float]:
    """(HEIGHT_OFF, HEIGHT_SCALE) of the RPC, as GDAL reads them."""
    md = gdal.Open(path).GetMetadata("RPC")
    return float(md["HEIGHT_OFF"]), float(md["HEIGHT_SCALE"])


def gdal_view_geometry(path: str, x: float, y: float, h: float, dh: float):
    """(gsd_m, incidence_deg, azimuth_deg) at pixel (x, y) from GDAL localizations + pyproj ECEF.

    GSD: sqrt of the ground area of one pixel at height h; the line of sight joins the ground
    points of (x, y) at h - dh and h + dh (towards the satellite)."""
    ds = gdal.Open(path)
    opts = ["METHOD=RPC", "RPC_PIXEL_ERROR_THRESHOLD=1e-9", "RPC_MAX_ITERATIONS=100"]
    pts = []
    for px, py, hh in [(x, y, h), (x + 1, y, h), (x, y + 1, h), (x, y, h - dh), (x, y, h + dh)]:
        tr = gdal.Transformer(ds, None, [*opts, f"RPC_HEIGHT={hh}"])
        ok, (lon, lat, _z) = tr.TransformPoint(0, px, py, 0.0)
        assert ok
        pts.append((lon, lat, hh))
    to_ecef = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    ecef = np.array([to_ecef.transform(*p) for p in pts])
    lon0, lat0 = np.radians(pts[0][0]), np.radians(pts[0][1])
    east = np.array([-np.sin(lon0), np.cos(lon0), 0.0])
    north = np.array([-np.sin(lat0) * np.cos(lon0), -np.sin(lat0) * np.sin(lon0), np.cos(lat0)])
    up = np.array([np.cos(lat0) * np.cos(lon0), np.cos(lat0) * np.sin(lon0), np.sin(lat0)])
    enu = np.vstack([east, north, up])
    d_s, d_l = enu @ (ecef[1] - ecef[0]), enu @ (ecef[2] - ecef[0])
    gsd = np.sqrt(abs(d_s[0] * d_l[1] - d_s[1] * d_l[0]))
    los = enu @ (ecef[4] - ecef[3])
    los /= np.linalg.norm(los)
    incidence = np.degrees(np.arccos(los[2]))
    azimuth = np.degrees(np.arctan2(los[0], los[1])) % 360.0
    return gsd, incidence, azimuth


# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("height", [None, 500.0])
def test_footprint_matches_gdal_corners(processing, rpc_data, tmp_path, height):
    src = str(rpc_data / ALOS_TIF)
    params = {"INPUT": [src], "OUTPUT": str(tmp_path / "fp.gpkg")}
    if height is not None:
        params["HEIGHT"] = height
    h_off, h_scale = rpc_heights(src)
    h = h_off if height is None else height  # default: the RPC's HEIGHT_OFF

    result = processing.run("egsm:rpcfootprint", params)
    layer = read_layer(result["OUTPUT"])
    assert layer.crs().authid() == "EPSG:4326"
    assert layer.fields().names()[-len(FIELD_NAMES):] == FIELD_NAMES
    features = list(layer.getFeatures())
    assert len(features) == 1
    feat = features[0]
    xy = ring(feat)
    assert np.allclose(xy[0], xy[-1])  # closed ring

    # each GDAL corner is a vertex of the footprint ring (1e-7 deg ~ 1 cm; half a pixel is 5e-5)
    corners = gdal_corners(src, h)
    dist = np.hypot(*(xy[None, :, :] - corners[:, None, :]).transpose(2, 0, 1))
    assert dist.min(axis=1).max() < 1e-7, dist.min(axis=1)

    # every vertex lies on the image border at height h (GDAL forward projection)
    pix = gdal_project(src, xy[:, 0], xy[:, 1], h)
    on_border = np.minimum.reduce([np.abs(pix[:, 0]), np.abs(pix[:, 0] - 50),
                                   np.abs(pix[:, 1]), np.abs(pix[:, 1] - 50)])
    assert on_border.max() < 1e-5, on_border
    assert np.all((pix > -1e-5) & (pix < 50 + 1e-5))

    attrs = dict(zip(layer.fields().names(), feat.attributes(), strict=True))
    assert attrs["source"] == src
    assert (attrs["width"], attrs["height"]) == (50, 50)
    assert attrs["h_min"] == pytest.approx(h_off - h_scale)  # the RPC's height range
    assert attrs["h_max"] == pytest.approx(h_off + h_scale)
    assert attrs["h_ref"] == pytest.approx(h)
    gsd, incidence, azimuth = gdal_view_geometry(src, 25.0, 25.0, h, h_scale)
    assert 5.0 < gsd < 20.0  # ALOS AVNIR-2: 10 m
    assert attrs["gsd_m"] == pytest.approx(gsd, rel=1e-3)
    assert attrs["incidence_deg"] == pytest.approx(incidence, abs=0.01)
    assert attrs["azimuth_deg"] == pytest.approx(azimuth, abs=0.05)
    assert attrs["format"]


def test_footprint_several_inputs(processing, rpc_data, tmp_path):
    srcs = [str(rpc_data / ALOS_TIF), str(rpc_data / WV3_RPB)]
    result = processing.run("egsm:rpcfootprint", {"INPUT": srcs, "HEIGHT": 0.0,
                                                  "OUTPUT": str(tmp_path / "fp.gpkg")})
    layer = read_layer(result["OUTPUT"])
    by_source = {f["source"]: f for f in layer.getFeatures()}
    assert sorted(by_source) == sorted(srcs)
    for feat in by_source.values():
        assert feat.geometry().isGeosValid()
        assert feat["h_ref"] == pytest.approx(0.0)
        assert feat["h_min"] < feat["h_max"]
    # ALOS near Smolensk (55.8 N 32.1 E), WorldView-3 over Rome (41.9 N 12.6 E)
    assert not by_source[srcs[0]].geometry().intersects(by_source[srcs[1]].geometry())


def test_missing_file_raises(processing, tmp_path):
    missing = tmp_path / "does_not_exist.tif"
    with pytest.raises(QgsProcessingException, match="does_not_exist.tif"):
        processing.run("egsm:rpcfootprint", {"INPUT": [str(missing)],
                                             "OUTPUT": str(tmp_path / "fp.gpkg")})


def test_file_without_rpc_raises(processing, tmp_path):
    plain = tmp_path / "no_rpc.tif"
    ds = gdal.GetDriverByName("GTiff").Create(str(plain), 10, 10, 1, gdal.GDT_Byte)
    ds.SetGeoTransform((10.0, 0.001, 0.0, 50.0, 0.0, -0.001))
    ds = None
    with pytest.raises(QgsProcessingException, match="no_rpc.tif"):
        processing.run("egsm:rpcfootprint", {"INPUT": [str(plain)],
                                             "OUTPUT": str(tmp_path / "fp.gpkg")})


def test_text_file_without_rpc_raises(processing, tmp_path):
    junk = tmp_path / "junk_RPC.TXT"
    junk.write_text("this is not an RPC file\n")
    with pytest.raises(QgsProcessingException, match="junk_RPC.TXT"):
        processing.run("egsm:rpcfootprint", {"INPUT": [str(junk)],
                                             "OUTPUT": str(tmp_path / "fp.gpkg")})


def test_check_parameter_values_and_direct_run(provider, rpc_data, tmp_path):
    alg = QgsApplication.processingRegistry().createAlgorithmById("egsm:rpcfootprint")
    context, feedback = QgsProcessingContext(), QgsProcessingFeedback()
    ok, _msg = alg.checkParameterValues({"OUTPUT": str(tmp_path / "x.gpkg")}, context)
    assert not ok  # INPUT is mandatory
    params = {"INPUT": [str(rpc_data / ALOS_TIF)], "OUTPUT": str(tmp_path / "fp.gpkg")}
    ok, msg = alg.checkParameterValues(params, context)
    assert ok, msg
    results, ok = alg.run(params, context, feedback)
    assert ok
    assert read_layer(results["OUTPUT"]).featureCount() == 1


def test_background_task(provider, rpc_data, task_runner, tmp_path):
    """The toolbox dialog's path: processAlgorithm on a worker thread of the task manager."""
    out = str(tmp_path / "fp.gpkg")
    params = {"INPUT": [str(rpc_data / ALOS_TIF)], "OUTPUT": out}
    done = task_runner("egsm:rpcfootprint", params, timeout_s=60)
    assert done.get("ok") is True, done
    assert done["results"]["OUTPUT"] == out
    assert read_layer(out).featureCount() == 1


def test_run_and_load_results_applies_style(processing, rpc_data, qgis_new_project):
    """Loaded on completion: the post-processor renames the layer and applies footprint.qml."""
    result = processing.runAndLoadResults(
        "egsm:rpcfootprint",
        {"INPUT": [str(rpc_data / ALOS_TIF)], "OUTPUT": "TEMPORARY_OUTPUT"},
    )
    layer = QgsProject.instance().mapLayer(result["OUTPUT"])
    assert layer is not None and layer.featureCount() == 1
    assert layer.name() == "RPC footprints"
    symbol = layer.renderer().symbol()
    assert symbol.color().alpha() < 255  # semi-transparent fill from resources/styles
    assert symbol.symbolLayer(0).strokeColor().name() == "#e6550d"


def _constant_dem(path, value: float) -> str:
    """A 0.5 x 0.3 degree EPSG:4326 GeoTIFF of constant height around the ALOS crop."""
    ds = gdal.GetDriverByName("GTiff").Create(str(path), 50, 30, 1, gdal.GDT_Float32)
    ds.SetGeoTransform((31.45, 0.01, 0.0, 56.40, 0.0, -0.01))
    ds.SetProjection(pyproj.CRS("EPSG:4326").to_wkt())
    ds.GetRasterBand(1).Fill(value)
    ds = None
    return str(path)


@pytest.mark.parametrize("datum", [0, 1])
def test_footprint_on_dem(processing, rpc_data, tmp_path, datum):
    """On a constant DEM the footprint is the one at that height; an EGM96 DEM adds the geoid
    undulation N (pyproj, EPSG:4326+5773 -> EPSG:4979) to every height."""
    src = str(rpc_data / ALOS_TIF)
    dem = _constant_dem(tmp_path / "dem.tif", 500.0)
    result = processing.run("egsm:rpcfootprint", {"INPUT": [src], "DEM": dem, "DEM_DATUM": datum,
                                                  "OUTPUT": str(tmp_path / "fp.gpkg")})
    feat = next(read_layer(result["OUTPUT"]).getFeatures())
    xy = ring(feat)
    if datum == 0:
        h = np.full(len(xy), 500.0)
    else:
        if not pyproj.datadir.get_data_dir() or not any(
            (Path(d) / "egm96_15.gtx").exists() for d in pyproj.datadir.get_data_dir().split(":")
        ):
            pytest.skip("EGM96 grid egm96_15.gtx not installed (Debian package proj-data)")
        geoid = pyproj.Transformer.from_crs("EPSG:4326+5773", "EPSG:4979", always_xy=True)
        h = np.array(geoid.transform(xy[:, 0], xy[:, 1], np.full(len(xy), 500.0))[2])
        assert np.all(np.abs(h - 500.0) > 1.0)  # the undulation is not negligible here
    # every vertex projects (GDAL, exact direction) onto the image border at its DEM height
    ds = gdal.Open(src)
    tr = gdal.Transformer(ds, None, ["METHOD=RPC"])
    pix, ok = tr.TransformPoints(1, [(float(x), float(y), float(z))
                                     for (x, y), z in zip(xy, h, strict=True)])
    assert all(ok)
    pix = np.array(pix)[:, :2]
    on_border = np.minimum.reduce([np.abs(pix[:, 0]), np.abs(pix[:, 0] - 50),
                                   np.abs(pix[:, 1]), np.abs(pix[:, 1] - 50)])
    assert on_border.max() < 1e-3, on_border
    assert feat["h_ref"] == pytest.approx(float(np.mean(h[:-1])), abs=0.05)
