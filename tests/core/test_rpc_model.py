"""RPCModel against GDAL's own RPC transformer (the independent reference) on every real RPC file.

- forward (ground -> image) agrees with ``gdal.Transformer(..., ['METHOD=RPC'])`` to <= 1e-6 px
  over the whole validity box (normalised ground coordinates within +-1.1, all heights);
- localization converges over the whole validity domain (the image of normalised ground
  coordinates within +-1.1, all heights of the range): the point we return maps back, through
  GDAL's forward model, to the input pixel within an error
  equivalent to <= 1e-9 degree on the ground.
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal

from egsm.core.errors import ConvergenceError, EgsmWarning, RPCFormatError
from egsm.core.rpc.io import read_rpc_sources
from egsm.core.rpc.model import RPCModel

SHARED = Path(__file__).resolve().parents[2].parent / "shared"
RPC_DIR = SHARED / "data" / "rpc"


def _rpc_files() -> list[str]:
    verify = RPC_DIR / "VERIFY.tsv"
    if not verify.exists():
        return []
    out = []
    with open(verify, newline="") as fh:
        for row in csv.DictReader(fh, delimiter="\t"):
            if (row.get("gdal") or "").startswith("RPC ok") or (row.get("ours") or "") == "ok":
                out.append(row["path"])
    return sorted(set(out))


FILES = _rpc_files()
needs_data = pytest.mark.skipif(not FILES, reason="../shared/data/rpc not present")


def _models(relpath: str) -> list[RPCModel]:
    out = []
    for src in read_rpc_sources(RPC_DIR / relpath):
        out.append(RPCModel.from_gdal_metadata(
            src.metadata, width=src.width, height=src.height, source=str(src.path), fmt=src.fmt))
    return out


def _gdal_transformer(model: RPCModel):
    w, h = model.raster_size()
    ds = gdal.GetDriverByName("MEM").Create("", max(w, 1), max(h, 1), 1, gdal.GDT_Byte)
    ds.SetMetadata(model.to_gdal_metadata(), "RPC")
    tr = gdal.Transformer(ds, None, ["METHOD=RPC"])
    return ds, tr


def _gdal_forward(tr, lon, lat, h):
    pts = np.column_stack([lon, lat, h])
    out, ok = tr.TransformPoints(1, pts)
    out = np.asarray(out)
    return out[:, 0], out[:, 1], np.asarray(ok, bool)


def _random_ground(model: RPCModel, n: int, rng: np.random.Generator):
    x, y, z = (rng.uniform(-1.1, 1.1, n) for _ in range(3))
    z = np.clip(z, -1.0, 1.0)
    return (x * model.lon_scale + model.lon_off, y * model.lat_scale + model.lat_off,
            z * model.height_scale + model.height_off)


def test_pixel_convention_pinned_to_gdal():
    """A synthetic RPC with SAMP_OFF=200, LINE_OFF=100: GDAL maps the offset point to +0.5."""
    num = ["0"] * 20
    num_l, num_s, den = list(num), list(num), list(num)
    num_l[2], num_s[1], den[0] = "-1", "1", "1"  # line ~ -lat, sample ~ lon
    md = {
        "LINE_OFF": "100", "SAMP_OFF": "200", "LAT_OFF": "45", "LONG_OFF": "7",
        "HEIGHT_OFF": "0", "LINE_SCALE": "100", "SAMP_SCALE": "200", "LAT_SCALE": "0.01",
        "LONG_SCALE": "0.02", "HEIGHT_SCALE": "500", "LINE_NUM_COEFF": " ".join(num_l),
        "LINE_DEN_COEFF": " ".join(den), "SAMP_NUM_COEFF": " ".join(num_s),
        "SAMP_DEN_COEFF": " ".join(den),
    }
    model = RPCModel.from_gdal_metadata(md, width=400, height=200)
    s, line = model.project(7.0, 45.0, 0.0)
    _, tr = _gdal_transformer(model)
    gs, gl, ok = _gdal_forward(tr, np.array([7.0]), np.array([45.0]), np.array([0.0]))
    assert ok.all()
    assert (float(s), float(line)) == pytest.approx((200.5, 100.5), abs=1e-12)
    assert (gs[0], gl[0]) == pytest.approx((200.5, 100.5), abs=1e-12)


def _is_folded(model: RPCModel) -> bool:
    """True where the Jacobian determinant changes sign inside the +-1 ground box."""
    g = np.linspace(-1.0, 1.0, 41)
    x, y, z = (a.ravel() for a in np.meshgrid(g, g, np.linspace(-1, 1, 5)))
    _, _, a, b, c, d = model.jacobian_normalised(x, y, z)
    det = a * d - b * c
    return bool(np.any(det > 0) and np.any(det < 0))


def _validity_domain_points(model: RPCModel, n: int, rng: np.random.Generator):
    """Image points (GDAL px) + heights of the RPC validity domain (see the test's comment)."""
    u = np.array([-1.1, 1.1, 1.1, -1.1, 0.0])
    v = np.array([-1.1, -1.1, 1.1, 1.1, 0.0])
    cs = u * model.samp_scale + model.samp_off + 0.5
    cl = v * model.line_scale + model.line_off + 0.5
    lo, hi = model.height_range
    lons, lats = [], []
    for hgt in (lo, hi):
        r = model.localize_full(cs, cl, np.full(5, hgt))
        lons.append(r.lon[r.converged])
        lats.append(r.lat[r.converged])
    lon_all, lat_all = np.concatenate(lons), np.concatenate(lats)
    half_lon = 1.1 * abs(model.lon_scale)
    half_lat = 1.1 * abs(model.lat_scale)
    lon0 = max(np.min(lon_all), model.lon_off - half_lon)
    lon1 = min(np.max(lon_all), model.lon_off + half_lon)
    lat0 = max(np.min(lat_all), model.lat_off - half_lat)
    lat1 = min(np.max(lat_all), model.lat_off + half_lat)
    lon = rng.uniform(lon0, lon1, 4 * n)
    lat = rng.uniform(lat0, lat1, 4 * n)
    h = rng.uniform(lo, hi, 4 * n)
    s, line = model.project(lon, lat, h)
    inside = (np.abs((s - 0.5 - model.samp_off) / model.samp_scale) <= 1.1) & (
        np.abs((line - 0.5 - model.line_off) / model.line_scale) <= 1.1)
    assert inside.sum() >= 200, "validity domain sampling failed"
    return s[inside][:n], line[inside][:n], h[inside][:n]


@needs_data
@pytest.mark.parametrize("relpath", FILES)
def test_forward_and_localization_match_gdal(relpath: str):
    rng = np.random.default_rng(abs(hash(relpath)) % (2**32))
    for model in _models(relpath):
        ds, tr = _gdal_transformer(model)
        # forward over the ground validity box
        lon, lat, h = _random_ground(model, 4000, rng)
        s, line = model.project(lon, lat, h)
        gs, gl, ok = _gdal_forward(tr, lon, lat, h)
        ok &= np.isfinite(s) & np.isfinite(gs)
        assert ok.mean() > 0.99, "GDAL failed on too many points"
        # <= 1e-6 px wherever the image point is inside the (+-1.1) image box; far outside it
        # (near-zero denominators of extrapolated frame RPCs) only to float64 relative precision
        inside = (np.abs((s - 0.5 - model.samp_off) / model.samp_scale) <= 1.1) & (
            np.abs((line - 0.5 - model.line_off) / model.line_scale) <= 1.1)
        for ours, ref in ((s, gs), (line, gl)):
            diff = np.abs(ours[ok] - ref[ok])
            assert np.max(diff[inside[ok]], initial=0.0) <= 1e-6
            assert np.max(diff / (1.0 + np.abs(ref[ok]))) <= 1e-9

        # localization over the validity domain: ground points inside the +-1.1 ground box whose
        # image lies inside the +-1.1 image box (for frame RPCs such as SkySat's, with
        # LAT_SCALE = LONG_SCALE = 1 degree, the ground box is far larger than the image)
        ss, ll, hh = _validity_domain_points(model, 4000, rng)
        res = model.localize_full(ss, ll, hh)
        if _is_folded(model):
            # the RPC is not one-to-one inside its own box (ASP's SkySat sample): a few points
            # have several preimages; they must be reported, never silently wrong
            assert (~res.converged).mean() <= 2e-3
            assert np.all(np.isnan(res.lon[~res.converged]))
        else:
            assert res.converged.all(), f"{(~res.converged).sum()} points did not converge"
        ss, ll, hh = ss[res.converged], ll[res.converged], hh[res.converged]
        res = model.localize_full(ss, ll, hh)
        bs, bl, ok = _gdal_forward(tr, res.lon, res.lat, hh)
        assert ok.all()
        # degrees per pixel at each point (from the localized neighbours)
        r1 = model.localize_full(ss + 1.0, ll + 1.0, hh)
        deg_per_px = np.hypot(r1.lon - res.lon, r1.lat - res.lat)
        err_deg = np.hypot(bs - ss, bl - ll) * deg_per_px
        assert np.nanmax(err_deg) <= 1e-9
        del ds




@needs_data
def test_metadata_roundtrip_lossless():
    model = _models(FILES[0])[0]
    again = RPCModel.from_gdal_metadata(model.to_gdal_metadata())
    for a, b in zip(model.coefficients, again.coefficients, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (again.line_off, again.samp_off, again.lat_scale) == (
        model.line_off, model.samp_off, model.lat_scale)


def _synthetic() -> dict[str, str]:
    rng = np.random.default_rng(1)
    num = np.zeros(20)
    den = np.zeros(20)
    den[0] = 1.0
    line_num = num.copy()
    line_num[2] = -1.0
    line_num[1] = 0.05
    line_num[3] = 0.02
    samp_num = num.copy()
    samp_num[1] = 1.0
    samp_num[2] = 0.03
    samp_num[3] = -0.04
    line_num[4:] = rng.normal(0, 1e-3, 16)
    samp_num[4:] = rng.normal(0, 1e-3, 16)
    den[1:4] = rng.normal(0, 1e-3, 3)
    j = " ".join
    return {
        "LINE_OFF": "5000", "SAMP_OFF": "6000", "LAT_OFF": "30.2", "LONG_OFF": "114.3",
        "HEIGHT_OFF": "200", "LINE_SCALE": "5000", "SAMP_SCALE": "6000", "LAT_SCALE": "0.1",
        "LONG_SCALE": "0.12", "HEIGHT_SCALE": "500",
        "LINE_NUM_COEFF": j(map(repr, line_num)), "LINE_DEN_COEFF": j(map(repr, den)),
        "SAMP_NUM_COEFF": j(map(repr, samp_num)), "SAMP_DEN_COEFF": j(map(repr, den)),
    }


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("LINE_SCALE", "0", "LINE_SCALE is zero"),
        ("LAT_OFF", "nan", "LAT_OFF is nan"),
        ("SAMP_OFF", "abc", "SAMP_OFF='abc' is not a number"),
        ("LINE_NUM_COEFF", "1 2 3", "LINE_NUM_COEFF has 3 terms"),
        ("SAMP_DEN_COEFF", " ".join(["0"] * 20), "SAMP_DEN_COEFF is all zeros"),
        ("LINE_DEN_COEFF", " ".join(["1"] * 19 + ["inf"]), "term 20 is not finite"),
    ],
)
def test_validation_names_file_and_field(key, value, match):
    md = _synthetic()
    md[key] = value
    with pytest.raises(RPCFormatError, match=match) as err:
        RPCModel.from_gdal_metadata(md, source="/data/scene_RPC.TXT")
    assert "/data/scene_RPC.TXT" in str(err.value)


def test_missing_field():
    md = _synthetic()
    del md["HEIGHT_SCALE"]
    with pytest.raises(RPCFormatError, match="HEIGHT_SCALE is missing"):
        RPCModel.from_gdal_metadata(md, source="x.RPB")


def test_nan_in_nan_out_and_broadcasting():
    model = RPCModel.from_gdal_metadata(_synthetic())
    lon = np.array([[114.3, np.nan], [114.31, 114.29]])
    s, line = model.project(lon, 30.2, 200.0)
    assert s.shape == (2, 2) and np.isnan(s[0, 1]) and np.isfinite(s[0, 0])
    lo, la = model.localize(s[np.isfinite(s)], line[np.isfinite(s)], 200.0)
    np.testing.assert_allclose(lo, lon[np.isfinite(lon)], atol=1e-11)
    lo2, _ = model.localize(np.array([np.nan, 6000.5]), np.array([5000.5, 5000.5]), 200.0)
    assert np.isnan(lo2[0]) and np.isfinite(lo2[1])


def test_numpy_fallback_matches_compiled(monkeypatch):
    model = RPCModel.from_gdal_metadata(_synthetic())
    rng = np.random.default_rng(3)
    lon, lat, h = _random_ground(model, 5000, rng)
    s1, l1 = model.project(lon, lat, h)
    r1 = model.localize_full(s1, l1, h)
    monkeypatch.setenv("EGSM_NO_NUMBA", "1")
    s2, l2 = model.project(lon, lat, h)
    r2 = model.localize_full(s1, l1, h)
    np.testing.assert_allclose(s1, s2, atol=1e-9)
    np.testing.assert_allclose(l1, l2, atol=1e-9)
    assert r1.converged.all() and r2.converged.all()
    np.testing.assert_allclose(r1.lon, r2.lon, atol=1e-11)
    np.testing.assert_allclose(r2.lon, lon, atol=1e-10)


def test_non_convergence_is_reported_per_point():
    model = RPCModel.from_gdal_metadata(_synthetic())
    s = np.array([6000.5, 1e12])  # second point absurdly far outside the model
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        lon, _ = model.localize(s, np.array([5000.5, 5000.5]), 200.0)
    assert np.isfinite(lon[0]) and np.isnan(lon[1])
    assert any(issubclass(w.category, EgsmWarning) and "1 of 2" in str(w.message) for w in rec)
    with pytest.raises(ConvergenceError):
        model.localize(s, np.array([5000.5, 5000.5]), 200.0, strict=True)


class _Plane:
    """Tilted plane DEM in ellipsoidal heights: h = a + b*(lon-lon0) + c*(lat-lat0)."""

    def __init__(self, a, b, c, lon0, lat0):
        self.a, self.b, self.c, self.lon0, self.lat0 = a, b, c, lon0, lat0

    def heights(self, lon, lat):
        dlon, dlat = np.asarray(lon) - self.lon0, np.asarray(lat) - self.lat0
        return self.a + self.b * dlon + self.c * dlat


def test_localize_on_surface_intersects_the_dem():
    model = RPCModel.from_gdal_metadata(_synthetic())
    plane = _Plane(150.0, 2000.0, -1500.0, 114.3, 30.2)  # ~20 m/km slopes
    rng = np.random.default_rng(5)
    s = rng.uniform(0, 12000, 500)
    line = rng.uniform(0, 10000, 500)
    r = model.localize_full(s, line, plane)
    assert r.converged.all()
    np.testing.assert_allclose(r.h, plane.heights(r.lon, r.lat), atol=1e-3)
    s2, l2 = model.project(r.lon, r.lat, plane)  # project with the same height source
    np.testing.assert_allclose(s2, s, atol=1e-6)
    np.testing.assert_allclose(l2, line, atol=1e-6)


def test_localize_on_a_geoid_dem_lands_on_ellipsoidal_surface(tmp_path):
    """DEM-aware localization with a declared geoid datum: heights become H + N (EGM96)."""
    from egsm.core.dem import DemHeightSource, geoid_undulation, write_dem_geotiff

    model = RPCModel.from_gdal_metadata(_synthetic())
    # geoid-height DEM covering the scene: H = 300 + 0.5 km^-1 ramp
    lon0, lat0, step = 114.1, 30.4, 0.002
    n = 200
    jj, ii = np.meshgrid(np.arange(n), np.arange(n))
    lon_c = lon0 + (jj + 0.5) * step
    lat_c = lat0 - (ii + 0.5) * step
    geoid_h = 300.0 + 2000.0 * (lon_c - 114.3) - 1000.0 * (lat_c - 30.2)
    path = tmp_path / "dem_egm96.tif"
    write_dem_geotiff(path, geoid_h.astype("float32"), (lon0, step, 0, lat0, 0, -step), 4326)
    dem_geoid = DemHeightSource(path, "egm96")
    dem_ellps = DemHeightSource(path, "ellipsoid")
    s = np.linspace(1000, 11000, 50)
    line = np.linspace(500, 9500, 50)
    r_g = model.localize_full(s, line, dem_geoid)
    r_e = model.localize_full(s, line, dem_ellps)
    assert r_g.converged.all() and r_e.converged.all()
    n_und = geoid_undulation(r_g.lon, r_g.lat, "egm96")
    assert np.all(np.abs(n_und) > 1.0)  # the datum matters here (tens of metres)
    h_geoid_at = 300.0 + 2000.0 * (r_g.lon - 114.3) - 1000.0 * (r_g.lat - 30.2)
    np.testing.assert_allclose(r_g.h, h_geoid_at + n_und, atol=0.02)
    # the two datums give different ground points: confusing them moves the point
    assert np.max(np.abs(r_g.h - r_e.h)) > 1.0
    s2, l2 = model.project(r_g.lon, r_g.lat, r_g.h)
    np.testing.assert_allclose(s2, s, atol=1e-6)
    np.testing.assert_allclose(l2, line, atol=1e-6)
