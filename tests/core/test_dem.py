"""Tests of egsm.core.dem: bilinear DEM heights, vertical datums, errors, GeoTIFF writing.

Independent truths: analytic planes/quadratics, scipy's RegularGridInterpolator, pyproj/GDAL for the
horizontal CRSs, the EGM96 grid file read directly with GDAL (own bilinear) and PROJ's ``cs2cs``
command line for the geoid undulation.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyproj
import pytest
from osgeo import gdal, osr

from egsm.core.dem import (
    ConstantHeight,
    DemHeightSource,
    HeightSource,
    geoid_undulation,
    write_dem_geotiff,
)
from egsm.core.errors import DEMError, EgsmWarning

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

GT_GEO = (10.0, 0.002, 0.0, 46.0, 0.0, -0.0015)  # lon 10..10.8, lat 45.55..46 (400 x 300)
NX, NY = 400, 300


def _node_coords(gt: tuple[float, ...], nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """CRS coordinates of the pixel centres (GDAL pixel-is-area geotransform)."""
    c, r = np.meshgrid(np.arange(nx) + 0.5, np.arange(ny) + 0.5)
    return gt[0] + c * gt[1] + r * gt[2], gt[3] + c * gt[4] + r * gt[5]


def _plane_geo(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    return 250.0 + 400.0 * (lon - 10.0) - 300.0 * (lat - 45.5)


def _random_inside(gt: tuple[float, ...], nx: int, ny: int, n: int, seed: int) -> tuple:
    """Random CRS points inside the hull of the pixel centres, and their pixel coordinates."""
    rng = np.random.default_rng(seed)
    col = rng.uniform(0.5, nx - 0.5, n)
    row = rng.uniform(0.5, ny - 0.5, n)
    x = gt[0] + col * gt[1] + row * gt[2]
    y = gt[3] + col * gt[4] + row * gt[5]
    return x, y, col, row


def _proj_grid_dir() -> Path:
    return Path(pyproj.datadir.get_data_dir())


def _egm96_grid_file() -> Path:
    for name in ("us_nga_egm96_15.tif", "egm96_15.gtx"):
        for d in (_proj_grid_dir(), Path(pyproj.datadir.get_user_data_dir())):
            if (d / name).is_file():
                return d / name
    pytest.fail("EGM96 grid missing: install the Debian package proj-data (ships egm96_15.gtx)")


def _egm96_from_grid_file(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """EGM96 undulation by our own bilinear on the PROJ grid file read by GDAL (not PROJ)."""
    ds = gdal.Open(str(_egm96_grid_file()))
    grid = ds.GetRasterBand(1).ReadAsArray().astype(np.float64)
    gt = ds.GetGeoTransform()
    ds = None
    nx = grid.shape[1]
    # continuous node index: node i at pixel centre
    ci = (lon - (gt[0] + 0.5 * gt[1])) / gt[1]
    ri = (lat - (gt[3] + 0.5 * gt[5])) / gt[5]
    c0 = np.floor(ci).astype(int)
    r0 = np.floor(ri).astype(int)
    fc, fr = ci - c0, ri - r0
    c0w, c1w = c0 % nx, (c0 + 1) % nx  # global grid: wrap in longitude
    r1 = np.minimum(r0 + 1, grid.shape[0] - 1)
    return (
        grid[r0, c0w] * (1 - fc) * (1 - fr)
        + grid[r0, c1w] * fc * (1 - fr)
        + grid[r1, c0w] * (1 - fc) * fr
        + grid[r1, c1w] * fc * fr
    )


def _cs2cs_undulation(lon: np.ndarray, lat: np.ndarray, vert_epsg: int) -> np.ndarray:
    """Undulation from PROJ's command line tool (EPSG:4326 axis order: lat lon)."""
    exe = shutil.which("cs2cs")
    if exe is None:
        pytest.skip("cs2cs (Debian package proj-bin) not installed")
    text = "".join(f"{la:.12f} {lo:.12f} 0\n" for lo, la in zip(lon, lat, strict=True))
    out = subprocess.run(
        [exe, "-d", "6", f"EPSG:4326+{vert_epsg}", "EPSG:4979"],
        input=text, capture_output=True, text=True, check=True,
    ).stdout
    return np.array([float(line.split()[2]) for line in out.strip().splitlines()])


@pytest.fixture(scope="module")
def geo_plane_tif(tmp_path_factory: pytest.TempPathFactory) -> Path:
    x, y = _node_coords(GT_GEO, NX, NY)
    path = tmp_path_factory.mktemp("dem") / "plane_4326.tif"
    write_dem_geotiff(path, _plane_geo(x, y), GT_GEO, 4326)
    return path


# --------------------------------------------------------------------------------------------
# bilinear interpolation
# --------------------------------------------------------------------------------------------


def test_plane_epsg4326_exact(geo_plane_tif: Path) -> None:
    dem = DemHeightSource(geo_plane_tif, "ellipsoid")
    assert isinstance(dem, HeightSource)
    lon, lat, _, _ = _random_inside(GT_GEO, NX, NY, 200_000, seed=1)
    h = dem.heights(lon, lat)
    np.testing.assert_allclose(h, _plane_geo(lon, lat), rtol=0, atol=1e-9)
    x, y = _node_coords(GT_GEO, NX, NY)
    np.testing.assert_allclose(dem.heights(x, y), _plane_geo(x, y), rtol=0, atol=1e-9)
    assert dem.covers(lon, lat).all()
    # shape is kept
    assert dem.heights(lon[:12].reshape(3, 4), lat[:12].reshape(3, 4)).shape == (3, 4)
    assert dem.heights(10.3, 45.8).shape == ()


def test_quadratic_nodes_exact_and_bilinear_like_scipy(tmp_path: Path) -> None:
    from scipy.interpolate import RegularGridInterpolator

    x, y = _node_coords(GT_GEO, NX, NY)
    z = 100.0 + 3e4 * (x - 10.4) ** 2 - 2e4 * (x - 10.4) * (y - 45.8) + 5e4 * (y - 45.7) ** 2
    path = write_dem_geotiff(tmp_path / "quad.tif", z.astype(np.float64), GT_GEO, 4326)
    dem = DemHeightSource(path, "ellipsoid")
    np.testing.assert_allclose(dem.heights(x, y), z, rtol=0, atol=1e-9)
    lon, lat, _, _ = _random_inside(GT_GEO, NX, NY, 50_000, seed=2)
    ref = RegularGridInterpolator((y[::-1, 0], x[0]), z[::-1], method="linear")(
        np.column_stack([lat, lon])
    )
    np.testing.assert_allclose(dem.heights(lon, lat), ref, rtol=0, atol=1e-8)
    # a quadratic is NOT reproduced between nodes (the test would catch a nearest/cubic kernel)
    exact = 100.0 + 3e4 * (lon - 10.4) ** 2 - 2e4 * (lon - 10.4) * (lat - 45.8)
    exact += 5e4 * (lat - 45.7) ** 2
    assert np.max(np.abs(dem.heights(lon, lat) - exact)) > 1e-3


def test_plane_utm_rotated_and_int16(tmp_path: Path) -> None:
    epsg = 32632
    e0, n0 = 650000.0, 5100000.0
    # 30 m pixels, geotransform rotated by 10 degrees
    a = np.radians(10.0)
    gt = (e0, 30 * np.cos(a), 30 * np.sin(a), n0, 30 * np.sin(a), -30 * np.cos(a))
    nx, ny = 250, 200
    x, y = _node_coords(gt, nx, ny)
    z = 800.0 + 0.05 * (x - e0) - 0.03 * (y - n0)
    path = write_dem_geotiff(tmp_path / "utm.tif", z, gt, epsg)
    dem = DemHeightSource(path, "ellipsoid")
    ex, ny_, _, _ = _random_inside(gt, nx, ny, 100_000, seed=3)
    to_geo = pyproj.Transformer.from_crs(epsg, 4326, always_xy=True)
    lon, lat = to_geo.transform(ex, ny_)
    np.testing.assert_allclose(dem.heights(lon, lat), 800.0 + 0.05 * (ex - e0) - 0.03 * (ny_ - n0),
                               rtol=0, atol=1e-6)
    # bounds: compare with GDAL/OSR on densified footprint edges
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(epsg)
    wgs = osr.SpatialReference()
    wgs.ImportFromEPSG(4326)
    wgs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    ct = osr.CoordinateTransformation(srs, wgs)
    corners = [gt[0] + c * gt[1] + r * gt[2] for c, r in ((0, 0), (nx, 0), (0, ny), (nx, ny))]
    cornersy = [gt[3] + c * gt[4] + r * gt[5] for c, r in ((0, 0), (nx, 0), (0, ny), (nx, ny))]
    s = np.linspace(0, 1, 2001)
    xmin, xmax, ymin, ymax = min(corners), max(corners), min(cornersy), max(cornersy)
    ring = np.concatenate([
        np.column_stack([xmin + s * (xmax - xmin), np.full_like(s, ymin)]),
        np.column_stack([xmin + s * (xmax - xmin), np.full_like(s, ymax)]),
        np.column_stack([np.full_like(s, xmin), ymin + s * (ymax - ymin)]),
        np.column_stack([np.full_like(s, xmax), ymin + s * (ymax - ymin)]),
    ])
    pts = np.array(ct.TransformPoints(ring.tolist()))
    ref = (pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max())
    np.testing.assert_allclose(dem.bounds_lonlat(), ref, rtol=0, atol=1e-6)
    # integer DEM with nodata, scale kept as int16 on disk
    zi = np.round(z).astype(np.int16)
    zi[0, 0] = -32768
    path_i = write_dem_geotiff(tmp_path / "utm_i16.tif", zi, gt, epsg, nodata=-32768)
    dem_i = DemHeightSource(path_i, "ellipsoid")
    xi, yi = _node_coords(gt, nx, ny)
    lon_n, lat_n = to_geo.transform(xi, yi)
    h_nodes = dem_i.heights(lon_n, lat_n)
    assert np.isnan(h_nodes[0, 0])
    np.testing.assert_allclose(h_nodes.ravel()[1:], zi.ravel()[1:].astype(float), atol=1e-6)


def test_outside_nodata_and_rim(tmp_path: Path) -> None:
    gt = (20.0, 0.01, 0.0, 10.0, 0.0, -0.01)
    z = np.arange(48, dtype=np.float32).reshape(6, 8) * 2.0
    z[2, 3] = -9999.0
    path = write_dem_geotiff(tmp_path / "nodata.tif", z, gt, 4326, nodata=-9999.0)
    dem = DemHeightSource(path, "ellipsoid")

    def at(col: float, row: float) -> float:
        return float(dem.heights(gt[0] + col * gt[1], gt[3] + row * gt[5]))

    assert np.isnan(at(3.5, 2.5))  # the nodata node itself
    assert at(2.5, 2.5) == pytest.approx(z[2, 2], abs=1e-9)  # zero weight on the nodata node
    assert at(2.5, 2.0) == pytest.approx(0.5 * (z[1, 2] + z[2, 2]), abs=1e-9)  # edge next to it
    assert np.isnan(at(3.0, 2.5))  # between a valid and the nodata node
    assert np.isnan(at(2.7, 2.9))  # the nodata node has a non-zero weight
    assert at(6.0, 5.0) == pytest.approx(0.25 * (z[4, 5] + z[4, 6] + z[5, 5] + z[5, 6]), abs=1e-9)
    # outer half-pixel rim: constant extrapolation of the nearest centres
    assert at(0.1, 0.5) == pytest.approx(z[0, 0], abs=1e-9)
    assert at(7.9, 5.9) == pytest.approx(z[5, 7], abs=1e-9)
    assert at(0.2, 1.0) == pytest.approx(0.5 * (z[0, 0] + z[1, 0]), abs=1e-9)
    # outside the footprint
    lon = np.array([19.999, 20.081, 20.04, 20.04, np.nan, 200.0])
    lat = np.array([9.97, 9.97, 10.001, 9.939, 9.97, 9.97])
    assert np.isnan(dem.heights(lon, lat)).all()
    assert not dem.covers(lon, lat).any()
    assert dem.covers(np.array([20.001, 20.035]), np.array([9.941, 9.975])).tolist() == [
        True, False
    ]
    valid = z[z != -9999.0].astype(float)
    assert dem.height_range() == (valid.min(), valid.max())
    assert dem.mean_height() == pytest.approx(valid.mean(), abs=1e-9)
    assert dem.bounds_lonlat() == pytest.approx((20.0, 9.94, 20.08, 10.0), abs=1e-12)


def test_nan_nodata_float_and_single_row(tmp_path: Path) -> None:
    gt = (0.0, 1.0, 0.0, 1.0, 0.0, -1.0)
    z = np.array([[1.0, 3.0, np.nan, 7.0]])
    path = write_dem_geotiff(tmp_path / "row.tif", z, gt, 4326, nodata=float("nan"))
    dem = DemHeightSource(path, "ellipsoid")
    h = dem.heights(np.array([0.5, 1.0, 2.5, 3.5, 3.9]), np.array([0.5, 0.1, 0.5, 0.9, 0.5]))
    np.testing.assert_array_equal(h[[0, 1, 3, 4]], [1.0, 2.0, 7.0, 7.0])
    assert np.isnan(h[2])


def test_pixel_is_point_geotiff(tmp_path: Path) -> None:
    path = str(tmp_path / "point.tif")
    z = np.arange(12.0).reshape(3, 4)
    ds = gdal.GetDriverByName("GTiff").Create(path, 4, 3, 1, gdal.GDT_Float64)
    ds.SetMetadataItem("AREA_OR_POINT", "Point")
    ds.SetGeoTransform((10.0, 0.1, 0.0, 50.0, 0.0, -0.1))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(4326)
    ds.SetProjection(srs.ExportToWkt())
    ds.GetRasterBand(1).WriteArray(z)
    ds = None
    # the raw GeoTIFF tie point (pixel-is-point) is the centre of the first pixel
    gdal.SetConfigOption("GTIFF_POINT_GEO_IGNORE", "YES")
    try:
        raw = gdal.Open(path).GetGeoTransform()
    finally:
        gdal.SetConfigOption("GTIFF_POINT_GEO_IGNORE", None)
    assert raw[0] == pytest.approx(10.05) and raw[3] == pytest.approx(49.95)
    dem = DemHeightSource(path, "ellipsoid")
    lon = raw[0] + np.arange(4) * raw[1]
    lat = raw[3] + np.arange(3) * raw[5]
    lon_g, lat_g = np.meshgrid(lon, lat)
    np.testing.assert_allclose(dem.heights(lon_g, lat_g), z, atol=1e-9)


def test_geographic_dem_across_antimeridian(tmp_path: Path) -> None:
    gt = (179.0, 0.01, 0.0, 1.0, 0.0, -0.01)  # lon 179 .. 181 (= -179)
    x, y = _node_coords(gt, 200, 100)
    path = write_dem_geotiff(tmp_path / "am.tif", 10.0 * (x - 179.0) + y, gt, 4326)
    dem = DemHeightSource(path, "ellipsoid")
    lon = np.array([179.5, -179.5, 180.5, -180.0, 180.0])
    np.testing.assert_allclose(dem.heights(lon, 0.5), [5.5, 15.5, 15.5, 10.5, 10.5], atol=1e-9)
    assert dem.bounds_lonlat() == pytest.approx((179.0, 0.0, 181.0, 1.0))


def test_throughput_millions_per_second(geo_plane_tif: Path) -> None:
    dem = DemHeightSource(geo_plane_tif, "ellipsoid")
    lon, lat, _, _ = _random_inside(GT_GEO, NX, NY, 1_000_000, seed=4)
    dem.heights(lon[:1000], lat[:1000])
    best = min(_timed(dem.heights, lon, lat) for _ in range(3))
    # ~0.1 s (10 M points/s) on the 2-core reference machine
    assert 1e6 / best > 1e6, f"{1e6 / best:.3g} points/s"


def _timed(fn: Callable[..., object], *args: object) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


# --------------------------------------------------------------------------------------------
# vertical datums
# --------------------------------------------------------------------------------------------


def test_egm96_value_and_sign_at_origin() -> None:
    # published EGM96 undulation at 0N 0E: +17.16 m (geoid above the ellipsoid)
    n = geoid_undulation(0.0, 0.0, "egm96")
    assert float(n) == pytest.approx(17.16, abs=0.01)
    assert float(_egm96_from_grid_file(np.array([0.0]), np.array([0.0]))[0]) == pytest.approx(
        17.16, abs=0.01
    )


def test_egm96_undulation_vs_grid_file_and_cs2cs() -> None:
    rng = np.random.default_rng(5)
    lon = np.concatenate([rng.uniform(-180, 180, 2000), [179.9, -179.9, 0.1, 45.0]])
    lat = np.concatenate([rng.uniform(-89, 89, 2000), [10.0, -10.0, 89.9, -89.9]])
    n = geoid_undulation(lon, lat, "egm96")
    np.testing.assert_allclose(n, _egm96_from_grid_file(lon, lat), rtol=0, atol=1e-6)
    np.testing.assert_allclose(n[:50], _cs2cs_undulation(lon[:50], lat[:50], 5773), atol=2e-6)
    assert np.ptp(n) > 150.0  # the real model spans about -105 .. +85 m


@pytest.mark.parametrize("crs", ["geo", "utm"])
def test_egm96_dem_adds_undulation(tmp_path: Path, crs: str) -> None:
    if crs == "geo":
        gt, epsg = (7.0, 0.001, 0.0, 46.5, 0.0, -0.001), 4326  # 111 m pixels in the Alps
    else:
        gt, epsg = (350000.0, 30.0, 0.0, 5150000.0, 0.0, -30.0), 32632
    nx, ny = 300, 200
    x, y = _node_coords(gt, nx, ny)
    z = 1500.0 + 0.02 * (x - x.mean()) / gt[1] + 0.5 * np.sin(y / gt[1] / 7.0)
    path = write_dem_geotiff(tmp_path / f"egm96_{crs}.tif", z.astype(np.float32), gt, epsg)
    ell = DemHeightSource(path, "ellipsoid")
    geo = DemHeightSource(path, "EGM96")
    assert geo.datum == "egm96"
    px, py, _, _ = _random_inside(gt, nx, ny, 20_000, seed=6)
    lon, lat = pyproj.Transformer.from_crs(epsg, 4326, always_xy=True).transform(px, py)
    n_ref = _egm96_from_grid_file(lon, lat)
    diff = geo.heights(lon, lat) - ell.heights(lon, lat)
    np.testing.assert_allclose(diff, n_ref, rtol=0, atol=0.01)
    assert 40.0 < float(np.mean(diff)) < 55.0  # EGM96 over the Alps is ~ +47 m
    lon_n, lat_n = pyproj.Transformer.from_crs(epsg, 4326, always_xy=True).transform(x, y)
    h_nodes = z.astype(np.float32).astype(float) + _egm96_from_grid_file(lon_n, lat_n)
    lo, hi = geo.height_range()
    assert lo == pytest.approx(h_nodes.min(), abs=0.01)
    assert hi == pytest.approx(h_nodes.max(), abs=0.01)
    assert geo.mean_height() == pytest.approx(h_nodes.mean(), abs=0.01)


def _fake_proj_dir(tmp: Path, drop: tuple[str, ...]) -> Path:
    """A PROJ data dir with the real proj.db etc. (symlinks) minus the files in ``drop``."""
    d = tmp / "proj"
    d.mkdir()
    for f in _proj_grid_dir().iterdir():
        if f.name not in drop:
            (d / f.name).symlink_to(f)
    return d


def _run_isolated(code: str, proj_dir: Path, tmp: Path) -> subprocess.CompletedProcess[str]:
    """Run python code with PROJ pointed to ``proj_dir`` only (no user dir, no network)."""
    env = dict(os.environ)
    env.update(
        PROJ_DATA=str(proj_dir), PROJ_LIB=str(proj_dir), XDG_DATA_HOME=str(tmp / "xdg"),
        PROJ_NETWORK="OFF", PYTHONPATH=os.pathsep.join(p for p in sys.path if p),
    )
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True, text=True,
        timeout=120,
    )


_GEOID_FILES = ("egm96_15.gtx", "us_nga_egm96_15.tif", "us_nga_egm08_25.tif", "egm08_25.gtx")


def test_missing_geoid_grid_raises_clear_error(tmp_path: Path, geo_plane_tif: Path) -> None:
    proj_dir = _fake_proj_dir(tmp_path, _GEOID_FILES)
    code = f"""
        import pyproj
        assert pyproj.datadir.get_data_dir() == {str(proj_dir)!r}, pyproj.datadir.get_data_dir()
        from egsm.core.dem import DemHeightSource, geoid_undulation
        from egsm.core.errors import DEMError
        d = DemHeightSource({str(geo_plane_tif)!r}, "ellipsoid")   # no grid needed
        print("ELLIPSOID_OK", float(d.heights(10.2, 45.7)))
        for model in ("egm96", "egm2008"):
            try:
                DemHeightSource({str(geo_plane_tif)!r}, model)
            except DEMError as exc:
                print("DEMERROR", model, exc)
            else:
                print("NO_ERROR", model)
            try:
                geoid_undulation(0.0, 0.0, model)
            except DEMError as exc:
                print("DEMERROR_N", model)
    """
    res = _run_isolated(code, proj_dir, tmp_path)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "ELLIPSOID_OK" in out
    assert "NO_ERROR" not in out
    lines = {ln.split()[1]: ln for ln in out.splitlines() if ln.startswith("DEMERROR ")}
    assert "install the Debian package proj-data" in lines["egm96"]
    assert "egm96_15.gtx" in lines["egm96"]
    assert "us_nga_egm08_25.tif" in lines["egm2008"]
    assert "Debian does not package" in lines["egm2008"]
    assert out.count("DEMERROR_N") == 2


def test_egm2008_path_with_substitute_grid(tmp_path: Path) -> None:
    # The real EGM2008 grid is not packaged by Debian: check the whole EGM2008 code path (EPSG
    # code, PROJ pipeline, sign, node conversion) with a substitute grid of a known analytic field.
    proj_dir = _fake_proj_dir(tmp_path, _GEOID_FILES)
    glon = np.arange(-180.0, 180.01, 1.0)
    glat = np.arange(90.0, -90.01, -1.0)
    lon_g, lat_g = np.meshgrid(glon, glat)
    field = (17.0 + 0.05 * lon_g - 0.1 * lat_g).astype(np.float32)
    write_dem_geotiff(proj_dir / "us_nga_egm08_25.tif", field, (-180.5, 1, 0, 90.5, 0, -1), 4326)
    gt = (10.0, 0.001, 0.0, 46.0, 0.0, -0.001)
    x, y = _node_coords(gt, 300, 200)
    dem_path = write_dem_geotiff(tmp_path / "h.tif", 300.0 + 100.0 * (x - 10.0), gt, 4326)
    code = f"""
        import numpy as np
        from egsm.core.dem import DemHeightSource, geoid_undulation
        rng = np.random.default_rng(7)
        lon = rng.uniform(10.0005, 10.2995, 5000)
        lat = rng.uniform(45.8005, 45.9995, 5000)
        d = (DemHeightSource({str(dem_path)!r}, "egm2008").heights(lon, lat)
             - DemHeightSource({str(dem_path)!r}, "ellipsoid").heights(lon, lat))
        ref = 17.0 + 0.05 * lon - 0.1 * lat
        print("MAXERR", np.max(np.abs(d - ref)))
        print("N0", float(geoid_undulation(0.0, 0.0, "egm08")))
    """
    res = _run_isolated(code, proj_dir, tmp_path)
    assert res.returncode == 0, res.stderr
    vals = dict(ln.split() for ln in res.stdout.splitlines())
    assert float(vals["MAXERR"]) < 1e-4
    assert float(vals["N0"]) == pytest.approx(17.0, abs=1e-5)


def test_egm2008_real_grid_if_installed() -> None:
    try:
        n = geoid_undulation(np.array([0.0, 10.0, -75.0]), np.array([0.0, 45.0, -12.0]), "egm2008")
    except DEMError as exc:
        assert "us_nga_egm08_25.tif" in str(exc)
        pytest.skip(f"EGM2008 grid not installed (not packaged by Debian): {exc}")
    ref = _cs2cs_undulation(np.array([0.0, 10.0, -75.0]), np.array([0.0, 45.0, -12.0]), 3855)
    np.testing.assert_allclose(n, ref, atol=2e-6)
    assert float(n[0]) == pytest.approx(17.2, abs=0.3)


def test_declared_datum_checked_against_file_vertical_crs(tmp_path: Path) -> None:
    path = write_dem_geotiff(tmp_path / "c.tif", np.full((3, 4), 5.0), (10, 0.1, 0, 50, 0, -0.1),
                             "EPSG:4326+5773")
    with pytest.warns(EgsmWarning, match="EGM96"):
        DemHeightSource(path, "ellipsoid")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DemHeightSource(path, "egm96")


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------


def test_dem_without_crs_names_file_and_fix(tmp_path: Path) -> None:
    path = write_dem_geotiff(tmp_path / "nocrs.tif", np.ones((4, 4)), (0, 1, 0, 4, 0, -1), None)
    with pytest.raises(DEMError) as err:
        DemHeightSource(path, "ellipsoid")
    msg = str(err.value)
    assert "nocrs.tif" in msg and "no coordinate reference system" in msg
    assert "-a_srs" in msg


def test_other_errors(tmp_path: Path, geo_plane_tif: Path) -> None:
    with pytest.raises(DEMError, match="unknown vertical datum 'navd88'.*ellipsoid, egm96"):
        DemHeightSource(geo_plane_tif, "navd88")
    with pytest.raises(DEMError, match="missing.tif"):
        DemHeightSource(tmp_path / "missing.tif", "ellipsoid")
    with pytest.raises(DEMError, match="crop it"):
        DemHeightSource(geo_plane_tif, "ellipsoid", max_cells=1000)
    with pytest.raises(DEMError, match="band 2"):
        DemHeightSource(geo_plane_tif, "ellipsoid", band=2)
    allnan = write_dem_geotiff(tmp_path / "nan.tif", np.full((2, 2), -1.0), GT_GEO, 4326, nodata=-1)
    with pytest.raises(DEMError, match="no valid height"):
        DemHeightSource(allnan, "ellipsoid")
    with pytest.raises(DEMError, match="geoid"):
        geoid_undulation(0.0, 0.0, "ellipsoid")


# --------------------------------------------------------------------------------------------
# constant height and writing
# --------------------------------------------------------------------------------------------


def test_constant_height() -> None:
    src = ConstantHeight(123.5)
    assert isinstance(src, HeightSource)
    h = src.heights(np.array([[1.0, np.nan]]), np.array([2.0]))
    assert h.shape == (1, 2) and h[0, 0] == 123.5 and np.isnan(h[0, 1])
    assert src.covers(np.array([1.0, np.nan]), 0.0).tolist() == [True, False]
    assert src.height_range() == (123.5, 123.5) and src.mean_height() == 123.5
    assert src.bounds_lonlat() == (-180.0, -90.0, 180.0, 90.0)
    with pytest.raises(DEMError, match="finite"):
        ConstantHeight(float("nan"))


def test_write_dem_geotiff_roundtrip_and_atomic(tmp_path: Path) -> None:
    z = np.random.default_rng(8).normal(size=(7, 9)).astype(np.float32)
    gt = (500000.0, 10.0, 0.0, 4000000.0, 0.0, -10.0)
    out = tmp_path / "w.tif"
    assert write_dem_geotiff(out, z, gt, 32633, nodata=-9999.0) == str(out)
    ds = gdal.Open(str(out))
    np.testing.assert_array_equal(ds.GetRasterBand(1).ReadAsArray(), z)
    assert ds.GetGeoTransform() == gt
    assert ds.GetSpatialRef().GetAuthorityCode(None) == "32633"
    assert ds.GetRasterBand(1).GetNoDataValue() == -9999.0
    ds = None
    write_dem_geotiff(out, z * 2, gt, 32633)  # overwrite in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.tif"]  # no temp file left
    with pytest.raises(DEMError):
        write_dem_geotiff(tmp_path / "no_such_dir" / "x.tif", z, gt, 32633)
    with pytest.raises(DEMError, match="2-D"):
        write_dem_geotiff(tmp_path / "bad.tif", np.zeros(3), gt, 32633)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.tif"]
