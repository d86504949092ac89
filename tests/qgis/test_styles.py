"""Every QML in resources/styles loads on a layer of its geometry type (or a raster) without error,
reads only fields of the results file-name contract, and draws something."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal, osr
from qgis.core import (
    QgsFeature,
    QgsGeometry,
    QgsMapRendererSequentialJob,
    QgsMapSettings,
    QgsPointXY,
    QgsRasterLayer,
    QgsRectangle,
    QgsRenderContext,
    QgsVectorLayer,
)
from qgis.PyQt.QtCore import QSize
from qgis.PyQt.QtGui import QColor, QImage

REPO = Path(__file__).resolve().parents[2]
STYLES = sorted((REPO / "resources" / "styles").glob("*.qml"))

#: Fields of the results contract (egsm_plugin/project.py) + the rpcfootprint output fields.
CONTRACT_FIELDS = {"residual_px": "double", "role": "string", "n_views": "integer",
                   "point_id": "string", "image_id": "string", "model": "string"}


def qml_kind(path: Path) -> tuple[str, str]:
    """('raster', renderer type) or (geometry 'point'|'line'|'polygon', renderer type), read
    from the QML XML itself."""
    root = ET.parse(path).getroot()
    assert root.tag == "qgis"
    raster = root.find("./pipe/rasterrenderer")
    if raster is not None:
        return "raster", raster.get("type")
    renderer = root.find("renderer-v2")
    assert renderer is not None, f"{path.name}: neither a vector nor a raster style"
    symbol_types = {s.get("type") for s in renderer.iter("symbol")
                    if s.get("name", "").isdigit()}  # top-level symbols ("0", "1", ...)
    assert len(symbol_types) == 1, symbol_types
    geometry = {"marker": "point", "line": "line", "fill": "polygon"}[symbol_types.pop()]
    return geometry, renderer.get("type")


def test_styles_found():
    names = {p.stem for p in STYLES}
    assert {"footprint", "tie_points", "control_points", "residual_vectors", "ortho"} <= names


def test_every_style_is_used_by_the_plugin():
    """Each QML is used: by the results project (RESULT_KINDS) or named as a string literal in a
    post-processor call of an algorithm or plugin module."""
    from egsm.egsm_plugin.project import RESULT_KINDS

    code = "\n".join(p.read_text(encoding="utf-8") for folder in ("processing_provider",
                                                                   "egsm_plugin")
                     for p in (REPO / folder).glob("*.py"))
    used = {k.style for k in RESULT_KINDS}
    unused = [p.name for p in STYLES if p.stem not in used
              and f'"{p.stem}"' not in code and f"'{p.stem}'" not in code]
    assert not unused
    styles_dir = REPO / "resources" / "styles"
    assert all((styles_dir / f"{k.style}.qml").is_file() for k in RESULT_KINDS)


def _memory_layer(geometry: str) -> QgsVectorLayer:
    fields = "&".join(f"field={n}:{t}" for n, t in CONTRACT_FIELDS.items())
    wkb = {"point": "Point", "line": "LineString", "polygon": "Polygon"}[geometry]
    layer = QgsVectorLayer(f"{wkb}?crs=EPSG:4326&{fields}", "probe", "memory")
    assert layer.isValid()
    geoms = {
        "point": [QgsGeometry.fromPointXY(QgsPointXY(0.2 + 0.3 * i, 0.5)) for i in range(3)],
        "line": [QgsGeometry.fromPolylineXY([QgsPointXY(0.1, 0.2 + 0.3 * i),
                                             QgsPointXY(0.9, 0.25 + 0.3 * i)]) for i in range(3)],
        "polygon": [QgsGeometry.fromRect(QgsRectangle(0.1, 0.1, 0.9, 0.9))],
    }[geometry]
    features = []
    for i, geom in enumerate(geoms):
        f = QgsFeature(layer.fields())
        f.setGeometry(geom)
        f["residual_px"] = 0.4 + 1.5 * i
        f["role"] = ["control", "check", "gcp"][i % 3]
        f["n_views"] = 2 + i
        features.append(f)
    assert layer.dataProvider().addFeatures(features)[0]
    layer.updateExtents()
    return layer


def _raster_layer(tmp_path: Path) -> QgsRasterLayer:
    path = tmp_path / "probe.tif"
    ds = gdal.GetDriverByName("GTiff").Create(str(path), 32, 32, 1, gdal.GDT_UInt16)
    ds.SetGeoTransform((0.0, 1 / 32, 0.0, 1.0, 0.0, -1 / 32))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(4326)
    ds.SetProjection(srs.ExportToWkt())
    ds.GetRasterBand(1).WriteArray(np.add.outer(np.arange(32), np.arange(32)).astype(np.uint16)
                                   * 40)
    ds = None
    layer = QgsRasterLayer(str(path), "probe", "gdal")
    assert layer.isValid()
    return layer


def _render(layer) -> np.ndarray:
    settings = QgsMapSettings()
    settings.setLayers([layer])
    settings.setDestinationCrs(layer.crs())
    settings.setExtent(QgsRectangle(0, 0, 1, 1))
    settings.setOutputSize(QSize(120, 120))
    settings.setBackgroundColor(QColor(255, 255, 255))
    job = QgsMapRendererSequentialJob(settings)
    job.start()
    job.waitForFinished()
    image = job.renderedImage().convertToFormat(QImage.Format_RGB888)
    ptr = image.constBits()
    ptr.setsize(image.sizeInBytes())
    rows = np.frombuffer(ptr, np.uint8).reshape(image.height(), image.bytesPerLine())
    return rows[:, : 3 * image.width()].reshape(image.height(), image.width(), 3)


@pytest.mark.parametrize("qml", STYLES, ids=lambda p: p.stem)
def test_style_loads_and_draws(qgis_app, tmp_path, qml):
    kind, renderer_type = qml_kind(qml)
    assert qml.read_text(encoding="utf-8").count('version="3.22') >= 1  # written by QGIS 3.22
    layer = _raster_layer(tmp_path) if kind == "raster" else _memory_layer(kind)
    message, ok = layer.loadNamedStyle(str(qml))
    assert ok, message
    assert layer.renderer() is not None
    assert layer.renderer().type() == renderer_type
    if kind != "raster":
        used = set(layer.renderer().usedAttributes(QgsRenderContext()))
        assert used <= set(CONTRACT_FIELDS), used - set(CONTRACT_FIELDS)
        if renderer_type == "categorizedSymbol":
            values = {c.value() for c in layer.renderer().categories()}
            assert {"control", "check", ""} <= values  # GCP, check, and "all other values"
    drawn = (_render(layer) < 245).any(axis=2)  # not the white background
    assert drawn.sum() > 40, f"{qml.name} draws (almost) nothing"


def test_residual_vectors_are_arrows(qgis_app):
    layer = _memory_layer("line")
    ok = layer.loadNamedStyle(str(REPO / "resources" / "styles" / "residual_vectors.qml"))[1]
    assert ok
    ranges = layer.renderer().ranges()
    assert len(ranges) >= 3
    assert all(r.symbol().symbolLayer(0).layerType() == "ArrowLine" for r in ranges)
    # classes are contiguous, start at 0 px and the colour changes from class to class
    assert ranges[0].lowerValue() == 0.0
    assert all(a.upperValue() == b.lowerValue() for a, b in zip(ranges, ranges[1:], strict=False))
    colours = [r.symbol().color().name() for r in ranges]
    assert len(set(colours)) == len(colours)


def test_control_points_colour_and_size_follow_residual(qgis_app):
    """The data-defined colour and size of control_points.qml grow with residual_px."""
    from qgis.core import QgsExpressionContext, QgsExpressionContextUtils, QgsSymbolLayer

    layer = _memory_layer("point")
    assert layer.loadNamedStyle(str(REPO / "resources" / "styles" / "control_points.qml"))[1]
    cat = next(c for c in layer.renderer().categories() if c.value() == "check")
    sl = cat.symbol().symbolLayer(0)
    size_prop = sl.dataDefinedProperties().property(QgsSymbolLayer.PropertySize)
    colour_prop = sl.dataDefinedProperties().property(QgsSymbolLayer.PropertyFillColor)
    assert size_prop.isActive() and colour_prop.isActive()
    sizes, reds, greens = [], [], []
    for residual in (0.0, 1.0, 5.0):
        f = QgsFeature(layer.fields())
        f["residual_px"] = residual
        ctx = QgsExpressionContext(QgsExpressionContextUtils.globalProjectLayerScopes(layer))
        ctx.setFeature(f)
        sizes.append(size_prop.valueAsDouble(ctx, -1.0)[0])
        colour = colour_prop.valueAsColor(ctx, QColor())[0]
        reds.append(colour.red())
        greens.append(colour.green())
    assert sizes[0] < sizes[1] < sizes[2]
    assert greens[0] > reds[0] and reds[2] > greens[2]  # green for 0 px, red for large residuals
