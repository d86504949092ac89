"""egsm:blockadjustment with control points from an OGR layer (field choices) instead of
points.csv, image observations from a GeoPackage table (OBS_LAYER) instead of observations.csv,
GCPs from a QGIS georeferencer .points file, and the GCP sweep (GCP_SWEEP): each compared with
the run on the block folder as it is; bad fields / strings are clean errors."""

from __future__ import annotations

import csv
import os
import shutil

import numpy as np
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


def _write_csv(path, rows, fields):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fields)
        w.writeheader()
        w.writerows(rows)


def _read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def obs_block(blocks):
    """The full block without observations.csv rows; its observations in a GeoPackage table
    (no geometry) with other field names."""
    d = blocks
    if not (d / "noobs").exists():
        shutil.copytree(d / "full", d / "noobs")
        rows = _read_csv(d / "full" / "observations.csv")
        _write_csv(d / "noobs" / "observations.csv", [], list(rows[0]))
        ds = ogr.GetDriverByName("GPKG").CreateDataSource(str(d / "obs.gpkg"))
        lyr = ds.CreateLayer("measurements", None, ogr.wkbNone)
        for name, t in (("pt", ogr.OFTString), ("scene", ogr.OFTString), ("x_px", ogr.OFTReal),
                        ("y_px", ogr.OFTReal), ("sd_px", ogr.OFTReal)):
            lyr.CreateField(ogr.FieldDefn(name, t))
        ds.StartTransaction()
        for r in rows:
            f = ogr.Feature(lyr.GetLayerDefn())
            for k, v in (("pt", r["point_id"]), ("scene", r["image_id"]),
                         ("x_px", float(r["sample"])), ("y_px", float(r["line"])),
                         ("sd_px", float(r["sigma"]))):
                f.SetField(k, v)
            lyr.CreateFeature(f)
        ds.CommitTransaction()
        del lyr, ds
    return d


def test_observation_layer_gives_the_folder_result(processing, obs_block, tmp_path):
    d = obs_block
    ref = processing.run("egsm:blockadjustment", {
        "BLOCK": str(d / "full"), "MODEL": 1, "USE_DEM": True,
        "OUTPUT_FOLDER": str(tmp_path / "ref")})
    res = processing.run("egsm:blockadjustment", {
        "BLOCK": str(d / "noobs"), "MODEL": 1, "USE_DEM": True,
        "OUTPUT_FOLDER": str(tmp_path / "lyr"),
        "OBS_LAYER": f"{d / 'obs.gpkg'}|layername=measurements", "OBS_POINT_FIELD": "pt",
        "OBS_IMAGE_FIELD": "scene", "OBS_SAMPLE_FIELD": "x_px", "OBS_LINE_FIELD": "y_px",
        "OBS_SIGMA_FIELD": "sd_px"})
    for key in ("CHECK_RMSE_XY", "CHECK_RMSE_Z", "SIGMA0"):
        assert res[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), key
    assert len(_read_csv(tmp_path / "lyr" / "residuals.csv")) == len(
        _read_csv(d / "full" / "observations.csv"))
    with pytest.raises(QgsProcessingException, match="y_wrong"):
        processing.run("egsm:blockadjustment", {
            "BLOCK": str(d / "noobs"), "MODEL": 1, "OUTPUT_FOLDER": str(tmp_path / "bad"),
            "OBS_LAYER": str(d / "obs.gpkg"), "OBS_POINT_FIELD": "pt",
            "OBS_IMAGE_FIELD": "scene", "OBS_SAMPLE_FIELD": "x_px",
            "OBS_LINE_FIELD": "y_wrong"})


def test_gcp_sweep_outputs(processing, blocks, tmp_path):
    out = tmp_path / "sweep"
    res = processing.run("egsm:blockadjustment", {
        "BLOCK": str(blocks / "full"), "MODEL": 1, "GCP_SWEEP": "0, 1, all",
        "OUTPUT_FOLDER": str(out)})
    assert res["GCP_SWEEP_CSV"] == str(out / "gcp_sweep.csv")
    rows = _read_csv(res["GCP_SWEEP_CSV"])
    assert [(r["model"], r["requested"]) for r in rows] == [
        (m, c) for m in ("rfm-affine", "egsm") for c in ("0", "1", "all")]
    n_ctrl = sum(r["role"] == "control" for r in _read_csv(blocks / "full" / "points.csv"))
    n_chk = sum(r["role"] == "check" for r in _read_csv(blocks / "full" / "points.csv"))
    assert [int(r["n_gcp"]) for r in rows[:3]] == [0, 1, n_ctrl]
    assert all(int(r["n_check"]) == n_chk for r in rows)
    # the sweep's "all" row of the chosen model is the main run (same control, same checks)
    full = rows[2]
    assert float(full["XY_rmse"]) == pytest.approx(res["CHECK_RMSE_XY"], rel=1e-9)
    assert float(full["Z_rmse"]) == pytest.approx(res["CHECK_RMSE_Z"], rel=1e-9)
    assert float(full["sigma0_px"]) == pytest.approx(res["SIGMA0"], rel=1e-9)
    html = (out / "gcp_sweep.html").read_text(encoding="utf-8")
    assert "egsm block adjustment results" in html and "rfm-affine block adjustment" in html
    off = processing.run("egsm:blockadjustment", {
        "BLOCK": str(blocks / "full"), "MODEL": 1, "OUTPUT_FOLDER": str(tmp_path / "off")})
    assert off["GCP_SWEEP_CSV"] == "" and not (tmp_path / "off" / "gcp_sweep.csv").exists()
    for bad, match in (("0,one,4", "GCP_SWEEP.*0,1,4,8,all"), ("0,-1", "GCP_SWEEP"),
                       ("0,99", "GCP_SWEEP asks for 99")):
        with pytest.raises(QgsProcessingException, match=match):
            processing.run("egsm:blockadjustment", {
                "BLOCK": str(blocks / "full"), "MODEL": 1, "GCP_SWEEP": bad,
                "OUTPUT_FOLDER": str(tmp_path / "bad")})


@pytest.fixture(scope="module")
def points_blocks(blocks):
    """Two blocks whose GCPs are measured in one image only: ``pts_ref`` keeps them in
    points.csv (published heights), ``pts_file`` has them in a georeferencer .points file
    (QGIS 3.22 layout: #CRS WKT line, mapX,mapY,pixelX,pixelY,enable,dX,dY,residual, pixelY
    negative downwards), so its GCP heights come from the block DEM."""
    from pyproj import CRS

    d = blocks
    pts = _read_csv(d / "full" / "points.csv")
    obs = _read_csv(d / "full" / "observations.csv")
    ctrl = {r["point_id"]: r for r in pts if r["role"] == "control"}
    per_image = {}
    for r in obs:
        if r["point_id"] in ctrl:
            per_image.setdefault(r["image_id"], []).append(r)
    image = max(sorted(per_image), key=lambda i: len(per_image[i]))
    gcp_obs = per_image[image]
    used = {r["point_id"] for r in gcp_obs}
    for name in ("pts_ref", "pts_file"):
        if (d / name).exists():
            shutil.rmtree(d / name)
        shutil.copytree(d / "full", d / name)
    checks = [r for r in pts if r["role"] == "check"]
    tie_and_check = [r for r in obs if r["point_id"] not in ctrl]
    _write_csv(d / "pts_ref" / "points.csv", checks + [ctrl[p] for p in sorted(used)],
               list(pts[0]))
    _write_csv(d / "pts_ref" / "observations.csv", tie_and_check + gcp_obs, list(obs[0]))
    _write_csv(d / "pts_file" / "points.csv", checks, list(pts[0]))
    _write_csv(d / "pts_file" / "observations.csv", tie_and_check, list(obs[0]))
    lines = [f"#CRS: {CRS.from_epsg(4326).to_wkt()}",
             "mapX,mapY,pixelX,pixelY,enable,dX,dY,residual"]
    for r in gcp_obs:
        c = ctrl[r["point_id"]]
        lines.append(f"{c['lon']},{c['lat']},{r['sample']},{-float(r['line'])!r},1,0,0,0")
    (d / "gcps.points").write_text("\n".join(lines) + "\n")
    return d, image, [ctrl[r["point_id"]] for r in gcp_obs]


def test_georeferencer_points_file_end_to_end(processing, points_blocks, tmp_path):
    from egsm.core.dem import DemHeightSource

    d, image, gcps = points_blocks
    common = {"MODEL": 1, "GCP_SIGMA_XY": 0.1, "GCP_SIGMA_H": 0.1}
    ref = processing.run("egsm:blockadjustment", {
        **common, "BLOCK": str(d / "pts_ref"), "OUTPUT_FOLDER": str(tmp_path / "ref")})
    res = processing.run("egsm:blockadjustment", {
        **common, "BLOCK": str(d / "pts_file"), "OUTPUT_FOLDER": str(tmp_path / "pts"),
        "POINTS_FILE": str(d / "gcps.points"), "POINTS_IMAGE": image})
    # the control points used: one per .points row, measured where the file says
    used = [r for r in _read_csv(tmp_path / "pts" / "points.csv") if r["role"] == "control"]
    assert sorted(r["point_id"] for r in used) == sorted(
        f"{image}_gcp{k + 1}" for k in range(len(gcps)))
    resid = [r for r in _read_csv(tmp_path / "pts" / "residuals.csv") if r["role"] == "control"]
    assert {r["image_id"] for r in resid} == {image} and len(resid) == len(gcps)
    # the only difference to the points.csv run: GCP heights from the DEM instead of the
    # published ones. A height error dh of a GCP seen in one image moves the datum by at most
    # |dh| in Z and |dh| tan(off-nadir) < |dh| in XY; the check RMSEs agree within that.
    dem = DemHeightSource(str(d / "full" / "dem.tif"), "ellipsoid")
    lon = np.array([float(g["lon"]) for g in gcps])
    lat = np.array([float(g["lat"]) for g in gcps])
    dh = np.abs(dem.heights(lon, lat) - np.array([float(g["height"]) for g in gcps]))
    assert 0 < dh.max() < 5.0  # published = truth + 0.1 m noise; the DEM grid interpolates
    tol = float(dh.max()) + 1e-3
    assert abs(res["CHECK_RMSE_Z"] - ref["CHECK_RMSE_Z"]) <= tol
    assert abs(res["CHECK_RMSE_XY"] - ref["CHECK_RMSE_XY"]) <= tol
    assert res["SIGMA0"] == pytest.approx(ref["SIGMA0"], rel=0.05)
    # without the image id: a clean error naming POINTS_IMAGE
    with pytest.raises(QgsProcessingException, match="POINTS_IMAGE"):
        processing.run("egsm:blockadjustment", {
            **common, "BLOCK": str(d / "pts_file"), "OUTPUT_FOLDER": str(tmp_path / "x"),
            "POINTS_FILE": str(d / "gcps.points")})
    assert os.path.isfile(tmp_path / "pts" / "report.html")
