"""egsm:blockadjustment through Processing: outputs, files, numeric results, errors."""

from __future__ import annotations

import os

import pytest
from qgis.core import QgsApplication, QgsProcessingException

ALG = "egsm:blockadjustment"


@pytest.fixture(scope="module")
def block_dir(tmp_path_factory):
    from egsm.core.egsm.model import from_pushbroom
    from egsm.core.simulate import simulate_block

    out = tmp_path_factory.mktemp("adj") / "block"
    sim = simulate_block("zy3", out, seed=5, n_tie=600, n_gcp=8, n_check=8)
    for iid in sim.image_ids:  # EGSMs of the vendor (nominal) models next to the rasters
        from_pushbroom(sim.nominal_model(iid)).write_json(out / "images" / f"{iid}_egsm.json")
    return str(out)


def test_registered(provider):
    assert QgsApplication.processingRegistry().algorithmById(ALG) is not None


@pytest.mark.parametrize("model", [0, 1])
def test_run_both_models(processing, provider, block_dir, tmp_path, model):
    out = str(tmp_path / f"out{model}")
    res = processing.run(ALG, {"BLOCK": block_dir, "MODEL": model, "ATTITUDE_ORDER": 4,
                               "OUTPUT_FOLDER": out})
    assert 0.2 < res["SIGMA0"] < (0.4 if model == 0 else 0.9)
    assert res["CHECK_RMSE_XY"] > 0 and res["CHECK_RMSE_Z"] > 0
    assert os.path.isfile(res["REPORT"])
    for name in ("residuals.csv", "points.csv", "adjustment.gpkg", "points.gpkg",
                 "tie_points.gpkg", "residuals.gpkg"):
        assert os.path.isfile(os.path.join(out, name))
    for key in ("POINTS_LAYER", "TIE_POINTS_LAYER", "RESIDUALS_LAYER"):
        assert res[key].split("|")[0].startswith(out)
    suffix = "_egsm.json" if model == 0 else ("_RPC.TXT", "_rpc_affine.json")
    files = os.listdir(out)
    assert sum(f.endswith(suffix) for f in files) == 6


def test_bad_ccd_segments(processing, provider, block_dir, tmp_path):
    with pytest.raises(QgsProcessingException, match="CCD segments"):
        processing.run(ALG, {"BLOCK": block_dir, "CCD_SEGMENTS": "three",
                             "OUTPUT_FOLDER": str(tmp_path / "x")})


def test_compare_writes_both_models(processing, provider, block_dir, tmp_path):
    out = str(tmp_path / "cmp")
    res = processing.run(ALG, {"BLOCK": block_dir, "MODEL": 0, "ATTITUDE_ORDER": 4,
                               "COMPARE": True, "OUTPUT_FOLDER": out})
    html = open(res["REPORT"], encoding="utf-8").read()
    assert "Model: egsm" in html and "Model: rfm-affine" in html
    assert os.path.isfile(os.path.join(out, "rfm-affine", "residuals.csv"))


def test_result_layers_load_styled(processing, provider, block_dir, tmp_path):
    """runAndLoadResults: the three result layers load with the project-contract styles, one
    feature per control/check point, tie point and observation."""
    import csv

    from qgis.core import QgsProject

    project = QgsProject.instance()
    before = set(project.mapLayers())
    out = str(tmp_path / "loaded")
    res = processing.runAndLoadResults(ALG, {"BLOCK": block_dir, "MODEL": 0,
                                             "ATTITUDE_ORDER": 4, "PASS_SHARED": 2,
                                             "OUTPUT_FOLDER": out})
    new = {project.mapLayer(i).name(): project.mapLayer(i)
           for i in set(project.mapLayers()) - before}
    try:
        with open(os.path.join(out, "points.csv"), newline="") as fh:
            pts = list(csv.DictReader(fh))
        with open(os.path.join(out, "residuals.csv"), newline="") as fh:
            n_obs = sum(1 for _ in csv.DictReader(fh))
        n_gc = sum(r["role"] != "tie" for r in pts)
        expect = {"Control and check points": ("categorizedSymbol", "role", n_gc),
                  "Adjusted tie points": ("graduatedSymbol", "n_views", len(pts) - n_gc),
                  "Residual vectors": ("graduatedSymbol", "residual_px", n_obs)}
        for name, (rtype, attr, count) in expect.items():
            lyr = new[name]
            assert lyr.isValid() and lyr.featureCount() == count, name
            assert lyr.renderer().type() == rtype, name
            assert lyr.renderer().classAttribute() == attr, name
        # a check point's error_xy_m is the distance adjusted - published of points.csv
        lyr = new["Control and check points"]
        feats = {f["point_id"]: f for f in lyr.getFeatures()}
        for r in pts:
            if r["role"] == "check":
                d = (float(r["d_e_m"]) ** 2 + float(r["d_n_m"]) ** 2) ** 0.5
                assert abs(feats[r["point_id"]]["error_xy_m"] - d) < 1e-3
                assert abs(feats[r["point_id"]]["error_z_m"] - float(r["d_u_m"])) < 1e-3
        assert res["SIGMA0"] > 0
    finally:
        project.removeMapLayers([lyr.id() for lyr in new.values()])


def test_huber_option_reaches_the_adjustment(processing, provider, block_dir, tmp_path):
    base = {"BLOCK": block_dir, "MODEL": 1}
    plain = processing.run(ALG, {**base, "OUTPUT_FOLDER": str(tmp_path / "plain")})
    hub = processing.run(ALG, {**base, "HUBER": True, "OUTPUT_FOLDER": str(tmp_path / "hub")})
    # the RFM affine model leaves the jitter in the residuals (heavy tails): Huber weights
    # change the solution and its sigma0 (corrected for the weights, so of the same size)
    assert hub["SIGMA0"] != pytest.approx(plain["SIGMA0"], rel=1e-4)
    assert 0.7 * plain["SIGMA0"] < hub["SIGMA0"] < 1.1 * plain["SIGMA0"]
