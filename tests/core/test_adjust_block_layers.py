"""Image observations from OGR layers (field choices), Block.with_observations and the QGIS
georeferencer ``.points`` reader.

Truth: the block folder's observations.csv (read by the CSV reader) and the adjustment of the
folder as it is; the layers hold the same rows under other field names (plus rows the drop rules
must remove), so the adjustment must be the same to 1e-9. ``.points`` files are written here in
QGIS's two header spellings, with the map coordinates in WGS84 and in UTM (pyproj reprojects).
"""

from __future__ import annotations

import csv

import numpy as np
import pyproj
import pytest
from osgeo import ogr, osr

from egsm.core.adjustment import adjust_block, read_block
from egsm.core.adjustment.block import read_observation_layer, read_qgis_points
from egsm.core.errors import InputError
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("obs_layer") / "block"
    simulate_block("zy3", out, seed=3, n_tie=300, n_gcp=6, n_check=6)
    return out


@pytest.fixture(scope="module")
def obs_rows(folder):
    with open(folder / "observations.csv", newline="") as fh:
        return list(csv.DictReader(fh))


#: rows the drop rules must remove: an unknown image, a point outside its image, a tie point
#: seen by one image only
EXTRA = [("T_unknown", "NO_SUCH_IMAGE", 10.0, 10.0, 0.3), ("T000001", "S1_BWD", -50.0, 10.0, 0.3),
         ("T_single", "S1_NAD", 100.0, 100.0, 0.3)]


def write_gpkg(path, rows, *, text_numbers=False):
    """An attribute-only GeoPackage table ``obs`` with other field names."""
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(str(path))
    lyr = ds.CreateLayer("obs", None, ogr.wkbNone)
    num = ogr.OFTString if text_numbers else ogr.OFTReal
    for name, t in (("PID", ogr.OFTString), ("img", ogr.OFTString), ("col_px", num),
                    ("row_px", num), ("sd", num)):
        lyr.CreateField(ogr.FieldDefn(name, t))
    ds.StartTransaction()
    for pid, img, s, l_, sd in rows:
        f = ogr.Feature(lyr.GetLayerDefn())
        f.SetField("PID", pid)
        f.SetField("img", img)
        for k, v in (("col_px", s), ("row_px", l_), ("sd", sd)):
            if v is not None:
                f.SetField(k, v if text_numbers else float(v))
        lyr.CreateFeature(f)
    ds.CommitTransaction()
    del lyr, ds
    return path


FIELDS = dict(point_field="pid", image_field="IMG", sample_field="col_px",
              line_field="row_px", sigma_field="sd")


@pytest.fixture(scope="module")
def gpkg(folder, obs_rows, tmp_path_factory):
    rows = [(r["point_id"], r["image_id"], float(r["sample"]), float(r["line"]),
             float(r["sigma"])) for r in obs_rows] + EXTRA
    return write_gpkg(tmp_path_factory.mktemp("gpkg") / "obs.gpkg", rows)


def test_reader_returns_the_csv_rows(gpkg, obs_rows):
    pid, img, s, l_, sig = read_observation_layer(f"{gpkg}|layername=obs", **FIELDS)
    n = len(obs_rows)
    assert pid.size == n + len(EXTRA)
    assert pid[:n].tolist() == [r["point_id"] for r in obs_rows]
    assert img[:n].tolist() == [r["image_id"] for r in obs_rows]
    np.testing.assert_array_equal(s[:n], [float(r["sample"]) for r in obs_rows])
    np.testing.assert_array_equal(l_[:n], [float(r["line"]) for r in obs_rows])
    np.testing.assert_array_equal(sig[:n], [float(r["sigma"]) for r in obs_rows])
    # without a sigma field: NaN (the adjustment's default)
    assert np.all(np.isnan(read_observation_layer(gpkg, **{**FIELDS, "sigma_field": None})[4]))


def test_layer_adjustment_equals_the_folder(folder, gpkg):
    ref_blk = read_block(folder)
    before = ref_blk.obs_sample.copy()
    blk = ref_blk.with_observations(*read_observation_layer(gpkg, **FIELDS), source="obs.gpkg")
    np.testing.assert_array_equal(ref_blk.obs_sample, before)  # input block untouched
    # the three extra rows are dropped by the adjustment's rules, counted per reason
    assert blk.drops == {"unknown_image": 1, "outside_image": 1, "single_image_point": 1}
    assert any("obs.gpkg" in m for m in blk.messages)
    assert blk.n_observations == ref_blk.n_observations
    for dem in (None, True):
        ref = adjust_block(ref_blk, "rfm-affine", dem=dem)
        res = adjust_block(blk, "rfm-affine", dem=dem)
        assert res.sigma0 == pytest.approx(ref.sigma0, rel=1e-9, abs=1e-12)
        for c in ("X", "Y", "XY", "Z"):
            for k in ("mean", "std", "rmse"):
                assert res.check_stats[c][k] == pytest.approx(ref.check_stats[c][k], rel=1e-9,
                                                              abs=1e-9), (dem, c, k)
        assert res.check_stats["XY"]["n"] == ref.check_stats["XY"]["n"] == 6


def test_append_mode_replaces_pairs(folder):
    blk = read_block(folder)
    k = 5
    moved = blk.obs_sample[k] + 0.25
    out = blk.with_observations([blk.obs_point[k], "T_new", "T_new"],
                                [blk.obs_image[k], "S1_NAD", "S1_FWD"],
                                [moved, 500.0, 600.0], [blk.obs_line[k], 700.0, 800.0],
                                mode="append", validate=False)
    assert out.n_observations == blk.n_observations + 2
    m = (out.obs_point == blk.obs_point[k]) & (out.obs_image == blk.obs_image[k])
    assert m.sum() == 1 and out.obs_sample[m][0] == moved
    with pytest.raises(InputError, match="mode"):
        blk.with_observations([], [], [], [], mode="merge")
    with pytest.raises(InputError, match="no usable observation"):
        blk.with_observations(["a", "a"], ["X", "Y"], [1.0, 2.0], [1.0, 2.0])


def test_csv_table_through_ogr_and_messages(tmp_path, gpkg):
    p = tmp_path / "obs.csv"
    p.write_text("pt,im,x,y\nA,S1_NAD,1.5,2.5\nA,S1_FWD,3,4\nB,S1_NAD,abc,5\n")
    with pytest.raises(InputError, match=r"field 'x' row 3: 'abc' is not a number"):
        read_observation_layer(p, point_field="pt", image_field="im", sample_field="x",
                               line_field="y")
    p.write_text("pt,im,x,y\nA,S1_NAD,1.5,2.5\nA,S1_FWD,3,4\n")
    pid, img, s, l_, _ = read_observation_layer(p, point_field="pt", image_field="im",
                                                sample_field="x", line_field="y")
    assert pid.tolist() == ["A", "A"] and img.tolist() == ["S1_NAD", "S1_FWD"]
    np.testing.assert_array_equal(s, [1.5, 3.0])
    np.testing.assert_array_equal(l_, [2.5, 4.0])
    # a missing field is named with the available ones
    with pytest.raises(InputError, match=r"'nope'.*fields: \['PID', 'img'"):
        read_observation_layer(gpkg, **{**FIELDS, "line_field": "nope"})
    # text fields holding non-numbers in a GeoPackage: the row is named
    bad = write_gpkg(tmp_path / "bad.gpkg", [("A", "S1_NAD", "1", "2", "0.3"),
                                             ("A", "S1_FWD", "x1", "2", "0.3")],
                     text_numbers=True)
    with pytest.raises(InputError, match=r"'col_px' row 2: 'x1'"):
        read_observation_layer(bad, **FIELDS)
    with pytest.raises(InputError, match="cannot open"):
        read_observation_layer(tmp_path / "none.gpkg", **FIELDS)


def _points_file(path, header, rows, crs_line=None):
    lines = ([f"#CRS: {crs_line}"] if crs_line else []) + [header]
    lines += [",".join(repr(float(v)) if not isinstance(v, str) else v for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_qgis_points_both_headers_and_crs(tmp_path):
    lon = np.array([116.01, 116.2, 116.05])
    lat = np.array([39.9, 39.95, 40.1])
    sample = np.array([100.25, 2000.5, 3000.0])
    line = np.array([50.5, 4000.25, 6000.0])
    wkt = pyproj.CRS.from_epsg(4326).to_wkt()
    utm = pyproj.CRS.from_epsg(32650)
    e, n = pyproj.Transformer.from_crs(4326, utm, always_xy=True).transform(lon, lat)
    cases = [
        ("mapX,mapY,pixelX,pixelY,enable,dX,dY,residual", lon, lat, wkt),  # QGIS 3.22
        ("mapX,mapY,sourceX,sourceY,enable,dX,dY,residual", lon, lat, None),  # QGIS >= 3.26
        ("mapX,mapY,sourceX,sourceY,enable,dX,dY,residual", e, n, utm.to_wkt()),
    ]
    for k, (header, x, y, crs) in enumerate(cases):
        rows = [(x[i], y[i], sample[i], -line[i], "1" if i != 1 else "0", 0, 0, 0)
                for i in range(3)]
        p = _points_file(tmp_path / f"g{k}.points", header, rows, crs)
        g = read_qgis_points(str(p), "S1_NAD", height=123.0)
        keep = [0, 2]
        assert g["point_id"].tolist() == ["S1_NAD_gcp1", "S1_NAD_gcp3"]
        np.testing.assert_array_equal(g["sample"], sample[keep])
        np.testing.assert_array_equal(g["line"], line[keep])  # pixelY is negative downwards
        np.testing.assert_allclose(g["lon"], lon[keep], atol=1e-9)  # 1e-9 deg ~ 0.1 mm
        np.testing.assert_allclose(g["lat"], lat[keep], atol=1e-9)
        assert np.all(g["height"] == 123.0)
    with pytest.raises(InputError, match="pixelX"):
        read_qgis_points(str(_points_file(tmp_path / "bad.points", "a,b,c,d", [(1, 2, 3, 4)])),
                         "S1_NAD", height=0.0)
    with pytest.raises(InputError, match="heights"):
        read_qgis_points(str(tmp_path / "g0.points"), "S1_NAD")


def test_point_layer_obs_mode_uses_the_same_reader(gpkg):
    from egsm.core.adjustment.block import read_point_layer

    d = read_point_layer(str(gpkg), point_field="PID", image_field="img", sample_field="col_px",
                         line_field="row_px")
    pid, img, s, l_, _ = read_observation_layer(gpkg, **FIELDS)
    assert d["point_id"].tolist() == pid.tolist() and d["image_id"].tolist() == img.tolist()
    np.testing.assert_array_equal(d["sample"], s)
    np.testing.assert_array_equal(d["line"], l_)


def test_gcp_layer_height_field_message(tmp_path):
    from egsm.core.adjustment.block import read_point_layer

    srs = osr.SpatialReference()
    srs.ImportFromEPSG(4326)
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(str(tmp_path / "g.gpkg"))
    lyr = ds.CreateLayer("g", srs, ogr.wkbPoint)
    lyr.CreateField(ogr.FieldDefn("pid", ogr.OFTString))
    lyr.CreateField(ogr.FieldDefn("h", ogr.OFTString))
    for pid, h in (("G1", "100.5"), ("G2", "high")):
        f = ogr.Feature(lyr.GetLayerDefn())
        f.SetField("pid", pid)
        f.SetField("h", h)
        g = ogr.Geometry(ogr.wkbPoint)
        g.AddPoint_2D(116.0, 40.0)
        f.SetGeometry(g)
        lyr.CreateFeature(f)
    del lyr, ds
    with pytest.raises(InputError, match=r"'h' row 2: 'high'"):
        read_point_layer(str(tmp_path / "g.gpkg"), point_field="pid", height_field="h",
                         sample_field=None, line_field=None)
