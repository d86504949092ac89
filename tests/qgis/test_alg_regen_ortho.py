"""egsm:regeneraterpc -> egsm:orthorectify -> egsm:correctimagepoints through Processing, on a
small rendered pair: outputs, files (checked with GDAL and the core), error paths."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest
from osgeo import gdal
from qgis.core import QgsApplication, QgsProcessingException, QgsRasterLayer


@pytest.fixture(scope="module")
def scene(tmp_path_factory, provider):
    from egsm.core.egsm.model import from_pushbroom
    from egsm.core.simulate import simulate_block

    d = tmp_path_factory.mktemp("regen_ortho")
    block = simulate_block("rendered_pair", d, render=True, n_tie=50, n_gcp=2, n_check=2,
                           width=800, lines=1600)
    iid = block.image_ids[0]
    egsm_json = from_pushbroom(block.true_model(iid)).write_json(d / f"{iid}_egsm.json")
    return {"dir": d, "block": block, "iid": iid, "json": str(egsm_json),
            "image": str(d / "images" / f"{iid}.tif"), "dem": str(d / "dem.tif")}


def test_registered(provider):
    reg = QgsApplication.processingRegistry()
    for name in ("regeneraterpc", "orthorectify", "correctimagepoints"):
        alg = reg.algorithmById(f"egsm:{name}")
        assert alg is not None and alg.shortHelpString() and alg.helpUrl().endswith(
            f"#egsm{name}")


def test_chain(processing, scene, tmp_path):
    from egsm.core.regen import CorrectionGrid
    from egsm.core.rpc.model import RPCModel

    hr = scene["block"].scenario.height_range
    iid = scene["iid"]
    # the image's vendor RPC, refitted over the same heights: no grid; a VRT with its tags
    out = str(tmp_path / "vendor")
    res = processing.run("egsm:regeneraterpc", {
        "INPUT": [scene["image"]], "OUTPUT_FOLDER": out, "HEIGHT_MIN": hr[0],
        "HEIGHT_MAX": hr[1], "IMAGE_COPY": 1})
    assert res["N_MODELS"] == 1 and res["N_GRIDS"] == 0 and not res["GRID_FILE"]
    assert res["CHECK_RMS_MAX"] <= 0.01
    vrt = os.path.join(out, f"{iid}_refined.vrt")
    assert gdal.Open(vrt).GetMetadata("RPC")["LINE_OFF"]
    # the EGSM (fit of the true model, CCD deformation kept): a grid is needed
    out2 = str(tmp_path / "rpc2")
    res2 = processing.run("egsm:regeneraterpc", {
        "INPUT": [scene["json"]], "OUTPUT_FOLDER": out2, "HEIGHT_MIN": hr[0],
        "HEIGHT_MAX": hr[1], "GRID_THRESHOLD": 0.05})
    assert res2["N_GRIDS"] == 1 and res2["GRID_FILE"] == os.path.join(out2, f"{iid}_grid.tif")
    assert res2["RPC_FILE"] == os.path.join(out2, f"{iid}_RPC.TXT")
    assert res2["CHECK_RMS_MAX"] > 0.05 and res2["FINAL_RMS_MAX"] <= 0.02
    assert CorrectionGrid.read(res2["GRID_FILE"]).image_id == iid

    ortho = str(tmp_path / "ortho.tif")
    r = processing.run("egsm:orthorectify", {
        "INPUT": scene["image"], "RPC": res2["RPC_FILE"], "GRID": res2["GRID_FILE"],
        "DEM": scene["dem"], "DEM_DATUM": 0, "RESAMPLING": 1, "OUTPUT": ortho})
    layer = QgsRasterLayer(r["OUTPUT"], "ortho")
    assert layer.isValid() and layer.crs().authid().startswith("EPSG:326")
    assert (r["WIDTH"], r["HEIGHT"]) == (layer.width(), layer.height())
    assert 0.2 < r["VALID_FRACTION"] <= 1.0 and r["MAP_STEP_PX"] >= 1
    # the same through the core: identical pixels
    from egsm.core.ortho import orthorectify

    o = orthorectify(scene["image"], tmp_path / "core.tif", rpc=res2["RPC_FILE"],
                     grid=res2["GRID_FILE"], dem=scene["dem"])
    assert np.array_equal(gdal.Open(ortho).ReadAsArray(), gdal.Open(o.path).ReadAsArray())

    # correct image points: measured -> RPC-consistent; the RPC alone then projects the ground
    # point onto them
    model = scene["block"].true_model(scene["iid"])
    rng = np.random.default_rng(3)
    s, l_ = rng.uniform(50, 750, 20), rng.uniform(50, 1550, 20)
    h = 0.5 * (hr[0] + hr[1])
    src = tmp_path / "pts.csv"
    with open(src, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["id", "x", "y"])
        w.writerows([[f"P{k}", repr(a), repr(b)] for k, (a, b) in enumerate(zip(s, l_,
                                                                             strict=True))])
    rc = processing.run("egsm:correctimagepoints", {
        "INPUT": str(src), "SAMPLE_FIELD": "x", "LINE_FIELD": "y", "RPC": res2["RPC_FILE"],
        "GRID": res2["GRID_FILE"], "DIRECTION": 0, "OUTPUT": str(tmp_path / "pts_rpc.csv")})
    assert rc["N_POINTS"] == 20 and 0 < rc["MAX_CORRECTION_PX"] < 5
    with open(rc["OUTPUT"], newline="") as fh:
        rows = list(csv.DictReader(fh))
    rs = np.array([float(r_["sample_rpc"]) for r_ in rows])
    rl = np.array([float(r_["line_rpc"]) for r_ in rows])
    from egsm.core.egsm.io import load_sensor_model

    egsm_model = load_sensor_model(scene["json"])
    lon, lat = egsm_model.localize(s, l_, h)
    ps, pl = RPCModel.read(res2["RPC_FILE"]).project(lon, lat, h)
    assert np.max(np.hypot(ps - rs, pl - rl)) < 0.05
    del model


def test_errors(processing, scene, tmp_path):
    with pytest.raises(QgsProcessingException, match="Several inputs have the image id"):
        processing.run("egsm:regeneraterpc", {"INPUT": [scene["json"], scene["image"]],
                                              "OUTPUT_FOLDER": str(tmp_path / "d")})
    with pytest.raises(QgsProcessingException, match="height"):
        processing.run("egsm:regeneraterpc", {"INPUT": [scene["json"]],
                                              "OUTPUT_FOLDER": str(tmp_path / "o")})
    with pytest.raises(QgsProcessingException, match="not found"):
        processing.run("egsm:regeneraterpc", {"INPUT": [str(tmp_path / "nope.json")],
                                              "OUTPUT_FOLDER": str(tmp_path / "o")})
    # a DEM elsewhere: clear DEM error
    dem = gdal.Open(scene["dem"])
    far = list(dem.GetGeoTransform())
    far[0] += 5.0
    from egsm.core.dem import write_dem_geotiff

    write_dem_geotiff(tmp_path / "far.tif", dem.ReadAsArray(), far, 4326)
    with pytest.raises(QgsProcessingException, match="does not cover"):
        processing.run("egsm:orthorectify", {"INPUT": scene["image"],
                                             "DEM": str(tmp_path / "far.tif"),
                                             "OUTPUT": str(tmp_path / "x.tif")})
    bad = tmp_path / "pts.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(QgsProcessingException, match="not an egsm correction grid"):
        processing.run("egsm:correctimagepoints", {
            "INPUT": str(bad), "RPC": scene["image"], "GRID": scene["dem"],
            "OUTPUT": str(tmp_path / "o.csv")})


def test_chain_by_folders_and_load_styled(processing, scene, tmp_path):
    """INPUT_FOLDER / REFINED_FOLDER chain like a model does, and the ortho loads styled."""
    from qgis.core import QgsProject

    hr = scene["block"].scenario.height_range
    iid = scene["iid"]
    models = tmp_path / "models"
    models.mkdir()
    os.symlink(scene["json"], models / f"{iid}_egsm.json")
    out = str(tmp_path / "refined")
    res = processing.run("egsm:regeneraterpc", {
        "INPUT_FOLDER": str(models), "OUTPUT_FOLDER": out, "HEIGHT_MIN": hr[0],
        "HEIGHT_MAX": hr[1]})
    assert res["N_MODELS"] == 1 and res["N_GRIDS"] == 1
    with open(os.path.join(out, "regeneration.json"), encoding="utf-8") as fh:
        summary = __import__("json").load(fh)
    assert summary[0]["image_id"] == iid and summary[0]["grid_written"] is True
    explicit = processing.run("egsm:orthorectify", {
        "INPUT": scene["image"], "RPC": res["RPC_FILE"], "GRID": res["GRID_FILE"],
        "DEM": scene["dem"], "OUTPUT": str(tmp_path / "a.tif")})
    by_folder = processing.run("egsm:orthorectify", {
        "INPUT": scene["image"], "REFINED_FOLDER": out, "DEM": scene["dem"],
        "OUTPUT": str(tmp_path / "b.tif")})
    assert np.array_equal(gdal.Open(explicit["OUTPUT"]).ReadAsArray(),
                          gdal.Open(by_folder["OUTPUT"]).ReadAsArray())
    with pytest.raises(QgsProcessingException, match="REFINED_FOLDER"):
        processing.run("egsm:orthorectify", {
            "INPUT": scene["image"], "REFINED_FOLDER": str(models), "DEM": scene["dem"],
            "OUTPUT": str(tmp_path / "c.tif")})
    with pytest.raises(QgsProcessingException, match="egsm.json"):
        processing.run("egsm:regeneraterpc", {"INPUT_FOLDER": out,
                                              "OUTPUT_FOLDER": str(tmp_path / "x")})
    # desktop path: the output loads on completion, styled by ortho.qml
    project = QgsProject.instance()
    before = set(project.mapLayers())
    processing.runAndLoadResults("egsm:orthorectify", {
        "INPUT": scene["image"], "REFINED_FOLDER": out, "DEM": scene["dem"],
        "OUTPUT": str(tmp_path / "d.tif")})
    new = [project.mapLayer(i) for i in set(project.mapLayers()) - before]
    try:
        assert len(new) == 1 and new[0].name() == "d"
        assert new[0].renderer().type() == "singlebandgray"
        assert new[0].resampleFilter().zoomedInResampler() is not None  # bilinear from qml
    finally:
        project.removeMapLayers([lyr.id() for lyr in new])
