"""The real desktop check: QGIS desktop under Xvfb with the plugin enabled in a private profile
(scripts/desktop_check.sh runs scripts/desktop_check.py inside QGIS). Asserts on the JSON it
writes and on the map-canvas screenshot, both kept under build/test-artifacts/desktop/."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "build" / "test-artifacts" / "desktop"
ALOS_TIF = "alos_avnir2/gdal_autotest/IMG-md_alos.tif"
BUDGET_S = 90.0


def _reference_style() -> dict:
    """Renderer type + symbol-layer properties of footprint.qml loaded on a scratch layer here
    (in the test process, independent of the desktop run)."""
    from qgis.core import QgsVectorLayer

    layer = QgsVectorLayer("Polygon?crs=EPSG:4326", "ref", "memory")
    message, ok = layer.loadNamedStyle(str(REPO / "resources" / "styles" / "footprint.qml"))
    assert ok, message
    symbol = layer.renderer().symbol()
    layers = [symbol.symbolLayer(i) for i in range(symbol.symbolLayerCount())]
    return {
        "renderer": layer.renderer().type(),
        "symbol_layers": [{"class": sl.layerType(), "props": sl.properties()} for sl in layers],
    }


def _gdal_corner_bbox(path: str) -> np.ndarray:
    """(xmin, ymin, xmax, ymax) of the image corners localized by GDAL's RPC transformer at the
    RPC height offset (the rpcfootprint default height)."""
    ds = gdal.Open(path)
    h = float(ds.GetMetadata("RPC")["HEIGHT_OFF"])
    tr = gdal.Transformer(ds, None, ["METHOD=RPC", f"RPC_HEIGHT={h}",
                                     "RPC_PIXEL_ERROR_THRESHOLD=1e-9", "RPC_MAX_ITERATIONS=100"])
    w, r = ds.RasterXSize, ds.RasterYSize
    pts = []
    for px, py in [(0, 0), (w, 0), (w, r), (0, r)]:
        ok, (lon, lat, _z) = tr.TransformPoint(0, float(px), float(py), 0.0)
        assert ok
        pts.append((lon, lat))
    pts = np.array(pts)
    return np.array([*pts.min(axis=0), *pts.max(axis=0)])


@pytest.fixture(scope="module")
def desktop_run(rpc_data, tmp_path_factory):
    """Run the desktop check once for the module: (result dict, wall time s, process)."""
    for tool in ("xvfb-run", "qgis"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not installed (Debian packages xvfb, qgis)")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    for name in ("desktop_check.json", "desktop_canvas.png"):
        (ARTIFACTS / name).unlink(missing_ok=True)
    env = dict(os.environ, EGSM_DESKTOP_PROFILE=str(tmp_path_factory.mktemp("profiles")),
               EGSM_DESKTOP_TIMEOUT="70")
    t0 = time.monotonic()
    proc = subprocess.run(
        ["bash", str(REPO / "scripts" / "desktop_check.sh"), str(ARTIFACTS),
         str(rpc_data / ALOS_TIF)],
        env=env, capture_output=True, text=True, timeout=BUDGET_S + 5,
    )
    wall = time.monotonic() - t0
    result_file = ARTIFACTS / "desktop_check.json"
    assert result_file.is_file(), (
        f"no result JSON (exit {proc.returncode})\nstdout:\n{proc.stdout[-3000:]}\n"
        f"stderr:\n{proc.stderr[-3000:]}")
    return json.loads(result_file.read_text(encoding="utf-8")), wall, proc


def test_desktop_ran_to_the_end(desktop_run):
    result, wall, proc = desktop_run
    assert result["error"] is None, result["error"]
    assert result["exit_code"] == 0
    assert proc.returncode == 0, proc.stderr[-3000:]  # QGIS quit cleanly (no crash on exit)
    assert wall < BUDGET_S
    assert result["iface"] is True
    assert result["qgis_version"].startswith("3.")
    assert result["modal_dialogs"] == []  # no first-run or error dialog popped up
    assert [s["name"] for s in result["steps"]] == ["registry", "task", "dialog", "screenshot"]


def test_provider_in_registry_and_toolbox(desktop_run):
    from egsm.processing_provider.provider import ALGORITHMS

    result, _wall, _proc = desktop_run
    expected = sorted(f"egsm:{cls._name}" for cls in ALGORITHMS)
    assert result["plugin_loaded"] and "egsm" in result["active_plugins"]
    assert result["provider"]["id"] == "egsm"
    assert result["provider"]["algorithms"] == expected
    assert result["toolbox_algorithms"] == expected  # listed in the Processing toolbox tree


def _check_footprint_layer(layer: dict, reference: dict, bbox: np.ndarray) -> None:
    assert layer["valid"] and layer["in_layer_tree"]
    assert layer["name"] == "RPC footprints"  # renamed by StylePostProcessor
    assert layer["crs"] == "EPSG:4326"
    assert layer["feature_count"] == 1
    # the footprint ring contains the GDAL-localized corners; its border is nearly straight, so
    # the bounding boxes agree to ~1 m (1e-5 deg; a pixel is ~10 m)
    assert np.allclose(layer["extent"], bbox, atol=1e-5, rtol=0), (layer["extent"], bbox)
    style = layer["style"]
    assert style["renderer"] == reference["renderer"]
    assert style["symbol_layers"] == reference["symbol_layers"]  # footprint.qml, applied


def test_task_path_loads_and_styles(desktop_run, rpc_data, qgis_app):
    result, _wall, _proc = desktop_run
    task = result["task"]
    assert task["finished"] and task["ok"] and task["loaded"]
    # processAlgorithm ran on a worker thread of the task manager (the dialog's threading)
    assert task["progress_on_worker_thread"] >= 1
    assert task["max_progress"] == pytest.approx(100.0)
    assert task["results"]["OUTPUT"].endswith("desktop_footprints.gpkg")
    assert task["layer"] is not None and task["layer"]["provider"] == "ogr"
    _check_footprint_layer(task["layer"], _reference_style(),
                           _gdal_corner_bbox(str(rpc_data / ALOS_TIF)))


def test_dialog_path_loads_and_styles(desktop_run, rpc_data, qgis_app):
    result, _wall, _proc = desktop_run
    dialog = result["dialog"]
    assert dialog["finished"] and dialog["ok"]
    assert len(dialog["layers"]) == 1
    layer = dialog["layers"][0]
    assert layer["id"] == dialog["results"]["OUTPUT"]  # TEMPORARY_OUTPUT -> memory layer
    assert layer["provider"] == "memory"
    _check_footprint_layer(layer, _reference_style(),
                           _gdal_corner_bbox(str(rpc_data / ALOS_TIF)))


def test_canvas_screenshot(desktop_run):
    result, _wall, _proc = desktop_run
    shot = result["screenshot"]
    png = ARTIFACTS / "desktop_canvas.png"
    assert shot["exists"] and png.is_file()
    assert result["canvas_laid_out"] and result["canvas_rendered"]
    ds = gdal.Open(str(png))
    assert ds is not None
    rgb = np.stack([ds.GetRasterBand(b + 1).ReadAsArray().astype(int) for b in range(3)], axis=-1)
    assert rgb.shape[0] > 300 and rgb.shape[1] > 300
    assert rgb.std() > 5.0  # not blank
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    white = (r > 245) & (g > 245) & (b > 245)
    orange = (r > 200) & (r > g + 15) & (g > b + 15)  # footprint.qml: orange fill and outline
    assert white.mean() > 0.2  # the background around the zoomed footprint
    assert orange.mean() > 0.05
    # the canvas is zoomed on the footprint: the orange area is centred
    rows, cols = np.nonzero(orange)
    centre = np.array([rows.mean() / rgb.shape[0], cols.mean() / rgb.shape[1]])
    assert np.all(np.abs(centre - 0.5) < 0.1), centre
