"""egsm:blockadjustment with control points from an OGR layer (field choices) instead of
points.csv: the same adjustment as with points.csv; bad fields are clean errors."""

from __future__ import annotations

import csv
import shutil

import pytest
from osgeo import ogr, osr
from qgis.core import QgsProcessingException


@pytest.fixture(scope="module")
def blocks(tmp_path_factory, provider):
    from egsm.core.simulate import simulate_block

    d = tmp_path_factory.mktemp("gcp_layer")
    simulate_block("zy3", d / "full", seed=4, n_tie=400, n_gcp=8, n_check=6)
    # the same block without points.csv rows; its points in a GeoPackage with other field names
    shutil.copytree(d / "full", d / "nopts")
    with open(d / "full" / "points.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    with open(d / "nopts" / "points.csv", "w", newline="") as fh:
        csv.writer(fh).writerow(list(rows[0]))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(4326)
    srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(str(d / "gcps.gpkg"))
    lyr = ds.CreateLayer("gcps", srs, ogr.wkbPoint)
    for name, t in (("pid", ogr.OFTString), ("h_ell", ogr.OFTReal), ("kind", ogr.OFTString)):
        lyr.CreateField(ogr.FieldDefn(name, t))
    for r in rows:
        f = ogr.Feature(lyr.GetLayerDefn())
        f.SetField("pid", r["point_id"])
        f.SetField("h_ell", float(r["height"]))
        f.SetField("kind", r["role"])
        g = ogr.Geometry(ogr.wkbPoint)
        g.AddPoint_2D(float(r["lon"]), float(r["lat"]))
        f.SetGeometry(g)
        lyr.CreateFeature(f)
    del lyr, ds
    return d


def test_gcp_layer_gives_the_points_csv_result(processing, blocks, tmp_path):
    ref = processing.run("egsm:blockadjustment", {
        "BLOCK": str(blocks / "full"), "MODEL": 1, "OUTPUT_FOLDER": str(tmp_path / "a")})
    res = processing.run("egsm:blockadjustment", {
        "BLOCK": str(blocks / "nopts"), "MODEL": 1, "OUTPUT_FOLDER": str(tmp_path / "b"),
        "GCP_LAYER": str(blocks / "gcps.gpkg"), "GCP_ID_FIELD": "pid",
        "GCP_HEIGHT_FIELD": "h_ell", "GCP_ROLE_FIELD": "kind", "GCP_SIGMA_XY": 0.1,
        "GCP_SIGMA_H": 0.1})
    for key in ("CHECK_RMSE_XY", "CHECK_RMSE_Z", "SIGMA0"):
        assert res[key] == pytest.approx(ref[key], rel=1e-6, abs=1e-9), key
    # published coordinates carry 0.1 m noise: the check points land on the metre level
    assert 0 < res["CHECK_RMSE_XY"] < 5


def test_bad_field_is_a_clean_error(processing, blocks, tmp_path):
    with pytest.raises(QgsProcessingException, match="h_wrong|field"):
        processing.run("egsm:blockadjustment", {
            "BLOCK": str(blocks / "nopts"), "MODEL": 1, "OUTPUT_FOLDER": str(tmp_path / "c"),
            "GCP_LAYER": str(blocks / "gcps.gpkg"), "GCP_ID_FIELD": "pid",
            "GCP_HEIGHT_FIELD": "h_wrong"})
    with pytest.raises(QgsProcessingException, match="POINTS_IMAGE"):
        processing.run("egsm:blockadjustment", {
            "BLOCK": str(blocks / "full"), "MODEL": 1, "OUTPUT_FOLDER": str(tmp_path / "d"),
            "POINTS_FILE": str(blocks / "x.points")})
