"""A QGIS project (``.qgs``) of an egsm results folder, each layer styled from resources/styles.

File-name contract of a results folder (what the pipeline and the demo write; searched in the
folder and, unless ``recursive=False``, its sub-folders; hidden files and egsm temporary files are
skipped). Each GeoPackage may hold several layers; each becomes a project layer. From the top of
the layer tree (drawn last) to the bottom:

===================================  =========================  ================================
file name                            content                    style (``resources/styles``)
===================================  =========================  ================================
``points.gpkg``, ``points_*.gpkg``   GCP / check points (Point) ``control_points.qml``:
                                                                categorised by ``role``
                                                                (``control`` | ``gcp`` |
                                                                ``check``), colour and size by
                                                                ``residual_px``
``tie_points.gpkg``,                 tie points (Point)         ``tie_points.qml``: graduated
``tie_points_*.gpkg``                                           by ``n_views`` (2, 3, 4+)
``residuals.gpkg``,                  residual vectors           ``residual_vectors.qml``: arrows
``residuals_*.gpkg``                 (LineString: ground point  graduated by ``residual_px``
                                     -> exaggerated residual)
``footprints.gpkg``,                 image footprints (Polygon, ``footprint.qml``
``footprints_*.gpkg``                ``egsm:rpcfootprint``)
``*_ortho.tif`` / ``*_ortho.tiff``   orthoimages (GeoTIFF)      ``ortho.qml``: band 1 grey,
                                                                2-98 % cumulative-cut stretch
``dem.tif``, ``*_dem.tif``           DEM (GeoTIFF, metres)      ``dem.qml``: pseudocolour,
                                                                rescaled to the data range
===================================  =========================  ================================

Fields the styles read (a missing field does not fail, the layer is added with a warning):
``residual_px`` (float, image residual magnitude in pixels, >= 0), ``role`` (text) and
``n_views`` (integer, number of images a tie point is measured in). Everything else is free
(suggested: ``point_id``, ``image_id``, ``model`` = ``rfm`` | ``egsm``, ``dx_px``/``dy_px``
residual components in the GDAL (sample, line) convention, ``scale`` = exaggeration of a vector).

The project: CRS of the first orthoimage (sorted by path; else of the DEM, else of the first
vector layer); layers in the order above (several files of a kind sorted by path); data sources
stored relative to the project file (keep the ``.qgs`` in or near the results folder); default
view = the union of the layer extents. The raster styles' stored contrast limits are recomputed
from the data (a QML keeps fixed numbers). Uses its own ``QgsProject()`` object, never
``QgsProject.instance()``, so it is safe on a Processing worker thread.
"""

from __future__ import annotations

import fnmatch
import math
import os
from collections.abc import Iterable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from qgis.core import (
    QgsContrastEnhancement,
    QgsCoordinateReferenceSystem,
    QgsCoordinateTransform,
    QgsCsException,
    QgsMapLayer,
    QgsProject,
    QgsRasterLayer,
    QgsRectangle,
    QgsReferencedRectangle,
    QgsSingleBandGrayRenderer,
    QgsSingleBandPseudoColorRenderer,
    QgsVectorLayer,
    QgsWkbTypes,
)

from ..core.errors import InputError
from ..core.feedback import Feedback, ensure_feedback
from ..core.fileio import TEMP_MARKER, atomic_output
from . import style_path


@dataclass(frozen=True)
class ResultKind:
    """One kind of result file: name patterns, style, expected geometry, display name."""

    key: str
    patterns: tuple[str, ...]
    style: str
    title: str
    geometry: int | None  # QgsWkbTypes.GeometryType, None for rasters

    def matches(self, name: str) -> bool:
        return any(fnmatch.fnmatchcase(name.lower(), p) for p in self.patterns)


#: The contract, in layer-tree order (top first). See the module docstring.
RESULT_KINDS: tuple[ResultKind, ...] = (
    ResultKind("points", ("points.gpkg", "points_*.gpkg"), "control_points",
               "GCP / check points", QgsWkbTypes.PointGeometry),
    ResultKind("tie_points", ("tie_points.gpkg", "tie_points_*.gpkg"), "tie_points",
               "Tie points", QgsWkbTypes.PointGeometry),
    ResultKind("residuals", ("residuals.gpkg", "residuals_*.gpkg"), "residual_vectors",
               "Residual vectors", QgsWkbTypes.LineGeometry),
    ResultKind("footprints", ("footprints.gpkg", "footprints_*.gpkg"), "footprint",
               "Footprints", QgsWkbTypes.PolygonGeometry),
    ResultKind("ortho", ("*_ortho.tif", "*_ortho.tiff"), "ortho", "Ortho", None),
    ResultKind("dem", ("dem.tif", "*_dem.tif", "dem.tiff", "*_dem.tiff"), "dem", "DEM", None),
)


def find_result_files(folder: str | os.PathLike, recursive: bool = True
                      ) -> list[tuple[ResultKind, Path]]:
    """The result files of ``folder`` as ``(kind, path)`` in layer-tree order (top first)."""
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"Results folder not found: {root} (give the folder the egsm pipeline "
                         "or demo wrote).")
    candidates = root.rglob("*") if recursive else root.glob("*")
    files = sorted(
        p for p in candidates
        if p.is_file() and TEMP_MARKER not in p.name
        and not any(part.startswith(".") for part in p.relative_to(root).parts)
    )
    found: list[tuple[ResultKind, Path]] = []
    for kind in RESULT_KINDS:
        found.extend((kind, p) for p in files if kind.matches(p.name))
    return found


def _gpkg_layer_names(path: Path) -> list[str]:
    from osgeo import ogr

    ds = ogr.Open(str(path))
    if ds is None:
        return []
    return [ds.GetLayer(i).GetName() for i in range(ds.GetLayerCount())]


def _display_name(kind: ResultKind, path: Path, sublayer: str | None, n_sublayers: int) -> str:
    """``Tie points``, ``GCP / check points (egsm)`` for points_egsm.gpkg, ``Ortho nadir`` for
    nadir_ortho.tif; ``: <layer>`` appended for a GeoPackage holding several layers."""
    stem, low = path.stem, path.stem.lower()
    base = Path(kind.patterns[0]).stem.lstrip("*_")  # points, tie_points, ..., ortho, dem
    if low == base:
        label = ""
    elif low.startswith(base + "_"):
        label = stem[len(base) + 1:]
    elif low.endswith("_" + base):
        label = stem[: -len(base) - 1]
    else:
        label = stem
    if not label:
        name = kind.title
    elif kind.key == "ortho":
        name = f"{kind.title} {label}"
    else:
        name = f"{kind.title} ({label})"
    if sublayer and n_sublayers > 1:
        name = f"{name}: {sublayer}"
    return name


def _open_layers(kind: ResultKind, path: Path, fb: Feedback) -> list[QgsMapLayer]:
    """The valid layers of one result file (warnings for the ones that cannot be read)."""
    layers: list[QgsMapLayer] = []
    if kind.geometry is None:
        layer = QgsRasterLayer(str(path), _display_name(kind, path, None, 1), "gdal")
        if layer.isValid():
            layers.append(layer)
        else:
            fb.warning(f"{path}: not a readable raster; skipped.")
        return layers
    names = _gpkg_layer_names(path)
    if not names:
        fb.warning(f"{path}: not a readable GeoPackage (or it holds no layer); skipped.")
    for sub in names:
        layer = QgsVectorLayer(f"{path}|layername={sub}", _display_name(kind, path, sub,
                                                                        len(names)), "ogr")
        if not layer.isValid():
            fb.warning(f"{path} layer {sub}: cannot be opened; skipped.")
        elif layer.geometryType() != kind.geometry:
            fb.warning(f"{path} layer {sub}: geometry "
                       f"{QgsWkbTypes.geometryDisplayString(layer.geometryType())} is not the "
                       f"{QgsWkbTypes.geometryDisplayString(kind.geometry)} geometry of "
                       f"{kind.title.lower()}; added without the egsm style.")
            layers.append(layer)
        else:
            layers.append(layer)
    return layers


def _band_range(path: str, band: int) -> tuple[float, float] | None:
    """(min, max) of a raster band with GDAL, read-only: QGIS's bandStatistics would store the
    statistics in a ``.aux.xml`` beside the input. Approximate above 16 Mpixel."""
    from osgeo import gdal

    ds = gdal.OpenEx(path, gdal.OF_RASTER | gdal.OF_READONLY)
    if ds is None or not 1 <= band <= ds.RasterCount:
        return None
    rb = ds.GetRasterBand(band)
    approx = ds.RasterXSize * ds.RasterYSize > 16_000_000
    try:
        lo, hi = rb.ComputeRasterMinMax(approx)
    except (RuntimeError, TypeError):  # all nodata (exception or None, by GDAL's mode)
        return None
    return (float(lo), float(hi)) if math.isfinite(lo) and math.isfinite(hi) else None


def _rescale_raster_style(layer: QgsRasterLayer) -> None:
    """Recompute the QML's fixed contrast / colour-ramp limits from the layer's data."""
    renderer = layer.renderer()
    if isinstance(renderer, QgsSingleBandGrayRenderer):
        # the stored minMaxOrigin (cumulative cut 2-98 %) decides the limits
        layer.setContrastEnhancement(QgsContrastEnhancement.StretchToMinimumMaximum,
                                     renderer.minMaxOrigin().limits())
    elif isinstance(renderer, QgsSingleBandPseudoColorRenderer):
        data_range = _band_range(layer.source(), renderer.band())
        if data_range is None:
            return
        new_min, new_max = data_range
        old_min, old_max = renderer.classificationMin(), renderer.classificationMax()
        if not (old_max > old_min) or not (new_max > new_min):
            return
        shader_fn = renderer.shader().rasterShaderFunction()
        items = shader_fn.colorRampItemList()
        scale = (new_max - new_min) / (old_max - old_min)
        for item in items:
            item.value = new_min + (item.value - old_min) * scale
            item.label = f"{item.value:.1f}"
        shader_fn.setColorRampItemList(items)
        shader_fn.setMinimumValue(new_min)
        shader_fn.setMaximumValue(new_max)
        renderer.setClassificationMin(new_min)
        renderer.setClassificationMax(new_max)


def _apply_style(kind: ResultKind, layer: QgsMapLayer, fb: Feedback) -> bool:
    """Load ``resources/styles/<kind.style>.qml``; False (and a warning) when it did not apply."""
    if isinstance(layer, QgsVectorLayer) and layer.geometryType() != kind.geometry:
        return False
    qml = style_path(kind.style)
    message, ok = layer.loadNamedStyle(str(qml))
    if not ok:
        fb.warning(f"Could not apply style {qml} to {layer.source()}: {message}")
        return False
    if isinstance(layer, QgsRasterLayer):
        _rescale_raster_style(layer)
    elif isinstance(layer, QgsVectorLayer) and layer.renderer() is not None:
        from qgis.core import QgsRenderContext

        missing = set(layer.renderer().usedAttributes(QgsRenderContext())) - set(
            layer.fields().names())
        if missing:
            fb.warning(f"{layer.source()}: field(s) {', '.join(sorted(missing))} used by "
                       f"{qml.name} are missing; the layer may draw nothing (see the file-name "
                       "contract in egsm_plugin/project.py).")
    return True


def _project_crs(layers: Iterable[tuple[ResultKind, QgsMapLayer]]
                 ) -> QgsCoordinateReferenceSystem:
    pairs = list(layers)
    for wanted in ("ortho", "dem"):
        for kind, layer in pairs:
            if kind.key == wanted and layer.crs().isValid():
                return layer.crs()
    for _kind, layer in pairs:
        if layer.crs().isValid():
            return layer.crs()
    return QgsCoordinateReferenceSystem("EPSG:4326")


def _write_project(found: list[tuple[ResultKind, Path]], folder: Path, out: Path,
                   fb: Feedback) -> int:
    """Open, style and order the layers in a new ``QgsProject`` and write it; returns the
    number of layers. The project (and every dataset) is closed before returning."""
    project = QgsProject()
    try:
        loaded: list[tuple[ResultKind, QgsMapLayer]] = []
        for i, (kind, path) in enumerate(found):
            fb.check_cancel()
            for layer in _open_layers(kind, path, fb):
                styled = _apply_style(kind, layer, fb)
                fb.info(f"{layer.name()}: {path}" + ("" if styled else " (not styled)"))
                project.addMapLayer(layer, False)  # the project owns the layer from here on
                loaded.append((kind, layer))
            fb.set_progress(80.0 * (i + 1) / len(found))
        if not loaded:
            raise InputError(f"None of the result files in {folder} could be opened (see the "
                             "warnings).")

        crs = _project_crs(loaded)
        project.setCrs(crs)
        project.setTitle(f"egsm results: {folder.name}")
        project.writeEntryBool("Paths", "/Absolute", False)  # relative data sources
        root = project.layerTreeRoot()
        extent = QgsRectangle()
        extent.setMinimal()
        for _kind, layer in loaded:
            root.addLayer(layer)  # appended below the previous one: the first is drawn on top
            try:
                transform = QgsCoordinateTransform(layer.crs(), crs, project)
                extent.combineExtentWith(transform.transformBoundingBox(layer.extent()))
            except QgsCsException:  # an extent that does not transform: not in the view
                fb.warning(f"{layer.name()}: extent cannot be transformed to {crs.authid()}.")
        if not extent.isEmpty():
            project.viewSettings().setDefaultViewExtent(QgsReferencedRectangle(extent, crs))
        fb.check_cancel()

        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(out) as tmp:
            try:
                if not project.write(tmp):
                    raise InputError(f"{out}: cannot write the project ({project.error()}).")
            finally:
                Path(f"{tmp}~").unlink(missing_ok=True)  # QGIS's backup of the temporary file
        return len(loaded)
    finally:
        project.clear()  # closes the datasets (inside _no_gdal_sidecars)


@contextmanager
def _no_gdal_sidecars():
    """No ``.aux.xml`` beside the inputs: QGIS computes raster statistics when it opens a layer
    and GDAL would store them in a PAM sidecar. GDAL_PAM_ENABLED=NO is set thread-locally (the
    calling thread opens and closes every dataset) and read by GDAL at dataset open."""
    from osgeo import gdal

    previous = gdal.GetThreadLocalConfigOption("GDAL_PAM_ENABLED", None)
    gdal.SetThreadLocalConfigOption("GDAL_PAM_ENABLED", "NO")
    try:
        yield
    finally:
        gdal.SetThreadLocalConfigOption("GDAL_PAM_ENABLED", previous)


def build_project(folder: str | os.PathLike, out_path: str | os.PathLike,
                  feedback: Feedback | None = None, *, recursive: bool = True
                  ) -> tuple[str, int]:
    """Write a QGIS project of the egsm results in ``folder`` to ``out_path`` (``.qgs``).

    See the module docstring for the file-name contract, the styles and the layer order.
    Progress 0..100 and cancel through ``feedback`` (:mod:`egsm.core.feedback`). Raises
    :class:`~egsm.core.errors.InputError` when the folder holds no usable result file or the
    project cannot be written, :class:`~egsm.core.errors.Cancelled` on cancel.

    Returns ``(path of the written project, number of layers in it)``.
    """
    fb = ensure_feedback(feedback)
    folder = Path(folder)
    out = Path(out_path)
    if out.suffix.lower() != ".qgs":
        raise InputError(f"{out}: the project file name must end with .qgs (OUTPUT).")
    found = find_result_files(folder, recursive=recursive)
    if not found:
        expected = ", ".join(k.patterns[0] for k in RESULT_KINDS)
        raise InputError(f"No egsm result file in {folder} (expected any of: {expected}).")
    fb.info(f"{len(found)} result file(s) in {folder}")
    with _no_gdal_sidecars():
        n_layers = _write_project(found, folder, out, fb)
    fb.set_progress(100.0)
    return str(out), n_layers
