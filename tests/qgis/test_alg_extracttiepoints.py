"""egsm:extracttiepoints through Processing: a small rendered block (folder and image layers),
numeric outputs against the written files, loading + styling of the tie-point layer, the
toolbox's background-thread path and the input checks."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest
from qgis.core import (
    QgsApplication,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingFeedback,
    QgsProject,
    QgsRasterLayer,
    QgsVectorLayer,
)

ALG = "egsm:extracttiepoints"


@pytest.fixture(scope="module")
def block(provider, tmp_path_factory):
    from egsm.core.simulate import simulate_block

    assert QgsApplication.processingRegistry().algorithmById(ALG) is not None
    out = tmp_path_factory.mktemp("pair")
    return simulate_block("rendered_pair", out, seed=6, width=420, lines=420, n_tie=10,
                          render=True)


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_block_folder_with_dem(processing, block, tmp_path):
    out = str(tmp_path / "ties")
    res = processing.run(ALG, {"BLOCK": block.block_dir, "DEM": block.files["dem"],
                               "GRID_CELLS": 20, "OUTPUT_FOLDER": out})
    assert set(res) >= {"OUTPUT_FOLDER", "TIE_POINTS", "OBSERVATIONS_CSV", "N_POINTS",
                        "N_OBSERVATIONS", "MEDIAN_SCORE", "MEDIAN_RESIDUAL"}
    obs = _rows(res["OBSERVATIONS_CSV"])
    assert res["N_OBSERVATIONS"] == len(obs)
    assert res["N_POINTS"] == len({r["point_id"] for r in obs}) > 150
    layer = QgsVectorLayer(res["TIE_POINTS"], "ties", "ogr")
    assert layer.isValid() and layer.featureCount() == res["N_POINTS"]
    assert layer.crs().authid() == "EPSG:4326"
    scores = np.array([f["score"] for f in layer.getFeatures()], float)
    assert res["MEDIAN_SCORE"] == pytest.approx(np.median(scores))
    assert 0.9 < res["MEDIAN_SCORE"] <= 1.0 and res["MEDIAN_RESIDUAL"] < 0.5
    # the tie points lie on the truth terrain's footprint: heights near the simulated terrain
    h = np.array([f["height_m"] for f in layer.getFeatures()], float)
    lo, hi = block.terrain.height_range()
    assert np.all((h > lo - 30) & (h < hi + 30))
    assert os.path.exists(os.path.join(out, "images.csv"))


def test_image_layers_without_dem(processing, block, tmp_path):
    layers = [QgsRasterLayer(block.files[f"image:{i}"], i) for i in block.image_ids]
    assert all(lyr.isValid() for lyr in layers)
    out = str(tmp_path / "ties_layers")
    res = processing.run(ALG, {"IMAGES": layers, "GRID_CELLS": 20, "OUTPUT_FOLDER": out})
    assert res["N_POINTS"] > 150
    assert [r["image_id"] for r in _rows(os.path.join(out, "images.csv"))] == block.image_ids


def test_run_and_load_results_applies_style(processing, block, tmp_path, qgis_new_project):
    res = processing.runAndLoadResults(ALG, {"BLOCK": block.block_dir, "GRID_CELLS": 12,
                                             "OUTPUT_FOLDER": str(tmp_path / "loaded")})
    layers = [lyr for lyr in QgsProject.instance().mapLayers().values()
              if lyr.source() == res["TIE_POINTS"] or lyr.name() == "Tie points"]
    assert len(layers) == 1
    layer = layers[0]
    assert layer.name() == "Tie points" and layer.featureCount() == res["N_POINTS"]
    assert layer.renderer().type() == "graduatedSymbol"
    assert layer.renderer().classAttribute() == "n_views"


def test_background_task(block, task_runner, tmp_path):
    params = {"BLOCK": block.block_dir, "GRID_CELLS": 10, "OUTPUT_FOLDER": str(tmp_path / "t")}
    done = task_runner(ALG, params, timeout_s=120)
    assert done.get("ok") is True, done
    assert done["results"]["N_POINTS"] > 30


def test_input_errors(block, tmp_path):
    alg = QgsApplication.processingRegistry().createAlgorithmById(ALG)
    ctx, fb = QgsProcessingContext(), QgsProcessingFeedback()
    with pytest.raises(QgsProcessingException, match="block folder"):
        alg.processAlgorithm({"OUTPUT_FOLDER": str(tmp_path / "x")}, ctx, fb)
    lyr = QgsRasterLayer(block.files[f"image:{block.image_ids[0]}"], "one")
    ctx.temporaryLayerStore().addMapLayer(lyr)
    with pytest.raises(QgsProcessingException, match="not both"):
        alg.processAlgorithm({"BLOCK": block.block_dir, "IMAGES": [lyr],
                              "OUTPUT_FOLDER": str(tmp_path / "y")}, ctx, fb)
    # core errors come back as QgsProcessingException: the input block folder is not an output
    with pytest.raises(QgsProcessingException, match="never overwritten"):
        alg.processAlgorithm({"BLOCK": block.block_dir, "OUTPUT_FOLDER": block.block_dir},
                             ctx, fb)
