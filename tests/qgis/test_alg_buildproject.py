"""egsm:buildproject and egsm_plugin.project.build_project on a synthetic results folder:
the saved project re-opens (also after moving the folder: relative paths), every layer valid and
styled from resources/styles, layer order, CRS of the first ortho, raster limits from the data."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal, ogr, osr
from qgis.core import (
    QgsApplication,
    QgsProcessingException,
    QgsProject,
    QgsRasterLayer,
    QgsVectorLayer,
)

from egsm.core.errors import Cancelled, InputError

REPO = Path(__file__).resolve().parents[2]
STYLES = REPO / "resources" / "styles"
RNG = np.random.default_rng(7)

#: Layer names expected from the synthetic folder, top of the layer tree first.
EXPECTED_ORDER = [
    "GCP / check points: egsm",  # points.gpkg, two layers (sorted by OGR's listing order)
    "GCP / check points: rfm",
    "Tie points",
    "Residual vectors",
    "Footprints",
    "Ortho a",  # a_ortho.tif (EPSG:32650), first ortho -> project CRS
    "Ortho b",  # b_ortho.tif (EPSG:32651)
    "DEM",
]


def _srs(epsg: int) -> osr.SpatialReference:
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(epsg)
    srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    return srs


def _write_gpkg(path: Path, layers: dict[str, tuple[int, list[tuple[str, int]], list]]) -> None:
    """layers: name -> (ogr geometry type, [(field, ogr type)], [(wkt, {field: value})])."""
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(str(path))
    for name, (gtype, fields, rows) in layers.items():
        lyr = ds.CreateLayer(name, _srs(4326), gtype)
        for fname, ftype in fields:
            lyr.CreateField(ogr.FieldDefn(fname, ftype))
        for wkt, values in rows:
            feat = ogr.Feature(lyr.GetLayerDefn())
            feat.SetGeometry(ogr.CreateGeometryFromWkt(wkt))
            for k, v in values.items():
                feat.SetField(k, v)
            assert lyr.CreateFeature(feat) == 0
    ds = None


def _write_tif(path: Path, data: np.ndarray, epsg: int, origin: tuple[float, float],
               pixel: float, gdal_type: int) -> None:
    ds = gdal.GetDriverByName("GTiff").Create(str(path), data.shape[1], data.shape[0], 1,
                                              gdal_type)
    ds.SetGeoTransform((origin[0], pixel, 0.0, origin[1], 0.0, -pixel))
    ds.SetProjection(_srs(epsg).ExportToWkt())
    ds.GetRasterBand(1).WriteArray(data)
    ds = None


def make_results(folder: Path) -> Path:
    """A results folder following the file-name contract, plus files that must be ignored."""
    (folder / "ortho").mkdir(parents=True)
    lon0, lat0 = 114.30, 30.50
    pts = [(lon0 + 0.01 * i, lat0 + 0.005 * (i % 3)) for i in range(8)]
    point_fields = [("point_id", ogr.OFTString), ("role", ogr.OFTString),
                    ("residual_px", ogr.OFTReal)]

    def point_rows(scale):
        return [(f"POINT ({x} {y})", {"point_id": f"p{i}",
                                      "role": "control" if i % 2 else "check",
                                      "residual_px": scale * (i + 1)})
                for i, (x, y) in enumerate(pts)]

    _write_gpkg(folder / "points.gpkg", {
        "egsm": (ogr.wkbPoint, point_fields, point_rows(0.1)),
        "rfm": (ogr.wkbPoint, point_fields, point_rows(0.5)),
    })
    _write_gpkg(folder / "tie_points.gpkg", {"tie_points": (
        ogr.wkbPoint, [("n_views", ogr.OFTInteger)],
        [(f"POINT ({x + 0.002} {y + 0.001})", {"n_views": 2 + i % 3})
         for i, (x, y) in enumerate(pts)])})
    _write_gpkg(folder / "residuals.gpkg", {"residuals": (
        ogr.wkbLineString, [("residual_px", ogr.OFTReal)],
        [(f"LINESTRING ({x} {y}, {x + 0.001 * i} {y + 0.0005})", {"residual_px": 0.4 * i})
         for i, (x, y) in enumerate(pts)])})
    _write_gpkg(folder / "footprints.gpkg", {"footprints": (
        ogr.wkbPolygon, [("image_id", ogr.OFTString)],
        [(f"POLYGON (({lon0 - 0.01} {lat0 - 0.01}, {lon0 + 0.09} {lat0 - 0.01}, "
          f"{lon0 + 0.09} {lat0 + 0.03}, {lon0 - 0.01} {lat0 + 0.03}, "
          f"{lon0 - 0.01} {lat0 - 0.01}))", {"image_id": "nad"})])})
    # orthos: UTM 50N / 51N, uint16 with a skewed distribution (so that 2-98 % != min-max)
    ortho = (RNG.gamma(2.0, 300.0, size=(60, 80)) + 100).astype(np.uint16)
    _write_tif(folder / "ortho" / "a_ortho.tif", ortho, 32650, (236000.0, 3380000.0), 10.0,
               gdal.GDT_UInt16)
    _write_tif(folder / "ortho" / "b_ortho.tif", ortho[::-1], 32651, (-340000.0, 3390000.0),
               10.0, gdal.GDT_UInt16)
    dem = (50.0 + 400.0 * RNG.random((30, 40))).astype(np.float32)
    _write_tif(folder / "dem.tif", dem, 4326, (lon0 - 0.02, lat0 + 0.04), 0.0025,
               gdal.GDT_Float32)
    # not results: a level-1 image, notes, an egsm temporary file, a hidden folder
    (folder / "images").mkdir()
    _write_tif(folder / "images" / "scene.tif", ortho, 32650, (236000.0, 3380000.0), 10.0,
               gdal.GDT_UInt16)
    (folder / "notes.txt").write_text("not a layer\n")
    _write_tif(folder / ".x.egsm-tmp-0123456789_ortho.tif", ortho, 32650, (0.0, 0.0), 1.0,
               gdal.GDT_UInt16)
    (folder / ".hidden").mkdir()
    shutil.copy(folder / "points.gpkg", folder / ".hidden" / "points.gpkg")
    return folder


@pytest.fixture
def results(tmp_path) -> Path:
    return make_results(tmp_path / "results")


def _tree_layers(project: QgsProject):
    return [node.layer() for node in project.layerTreeRoot().findLayers()]


def _reference_renderer_dump(qml: str, layer) -> str:
    """The renderer of ``qml`` loaded on a fresh layer of the same source, as text."""
    if isinstance(layer, QgsVectorLayer):
        ref = QgsVectorLayer(layer.source(), "ref", "ogr")
    else:
        ref = QgsRasterLayer(layer.source(), "ref", "gdal")
    assert ref.isValid()
    message, ok = ref.loadNamedStyle(str(STYLES / f"{qml}.qml"))
    assert ok, message
    return ref.renderer().dump() if isinstance(ref, QgsVectorLayer) else ref.renderer().type()


def _check_project(path: Path, folder: Path) -> None:
    project = QgsProject()
    assert project.read(str(path)), project.error()
    layers = _tree_layers(project)
    assert [lyr.name() for lyr in layers] == EXPECTED_ORDER
    assert all(lyr.isValid() for lyr in layers), [lyr.name() for lyr in layers if not lyr.isValid()]
    assert project.crs().authid() == "EPSG:32650"  # CRS of the first ortho
    by_name = {lyr.name(): lyr for lyr in layers}
    styles = {"GCP / check points: egsm": "control_points", "GCP / check points: rfm":
              "control_points", "Tie points": "tie_points", "Residual vectors":
              "residual_vectors", "Footprints": "footprint"}
    for name, qml in styles.items():
        assert by_name[name].renderer().dump() == _reference_renderer_dump(qml, by_name[name]), name
    assert by_name["GCP / check points: rfm"].renderer().classAttribute() == "role"
    assert by_name["Tie points"].renderer().classAttribute() == "n_views"
    assert by_name["Residual vectors"].renderer().classAttribute() == "residual_px"
    assert by_name["GCP / check points: rfm"].featureCount() == 8
    # source files
    assert Path(by_name["Ortho a"].source()).resolve() == (folder / "ortho" / "a_ortho.tif"
                                                            ).resolve()
    # rasters: grey 2-98 % cumulative cut and DEM ramp rescaled, both from the data
    for name in ("Ortho a", "Ortho b"):
        lyr = by_name[name]
        assert lyr.renderer().type() == "singlebandgray"
        data = gdal.Open(lyr.source()).ReadAsArray().astype(float)
        lo, hi = np.percentile(data, [2, 98])
        ce = lyr.renderer().contrastEnhancement()
        span = data.max() - data.min()
        assert ce.minimumValue() == pytest.approx(lo, abs=0.01 * span)
        assert ce.maximumValue() == pytest.approx(hi, abs=0.01 * span)
        assert ce.maximumValue() < data.max() - 0.05 * span  # not a plain min-max stretch
    dem_layer = by_name["DEM"]
    assert dem_layer.renderer().type() == "singlebandpseudocolor"
    dem = gdal.Open(dem_layer.source()).ReadAsArray()
    assert dem_layer.renderer().classificationMin() == pytest.approx(float(dem.min()), abs=1e-3)
    assert dem_layer.renderer().classificationMax() == pytest.approx(float(dem.max()), abs=1e-3)
    items = dem_layer.renderer().shader().rasterShaderFunction().colorRampItemList()
    assert items[0].value == pytest.approx(float(dem.min()), abs=1e-3)
    assert items[-1].value == pytest.approx(float(dem.max()), abs=1e-3)
    # default view covers the data (project CRS)
    view = project.viewSettings().defaultViewExtent()
    for lyr in layers:
        assert view.contains(_in_project_crs(lyr, project)), lyr.name()


def _in_project_crs(layer, project):
    from qgis.core import QgsCoordinateTransform

    tr = QgsCoordinateTransform(layer.crs(), project.crs(), project)
    return tr.transformBoundingBox(layer.extent()).buffered(-1e-6)


def test_buildproject_algorithm(processing, results, tmp_path):
    out = results / "egsm.qgs"
    before = QgsProject.instance().count()
    files_before = sorted(p.relative_to(results) for p in results.rglob("*"))
    res = processing.run("egsm:buildproject", {"INPUT": str(results), "OUTPUT": str(out)})
    assert res["OUTPUT"] == str(out) and out.is_file()
    assert res["N_LAYERS"] == len(EXPECTED_ORDER)
    assert QgsProject.instance().count() == before  # the global project is untouched
    # inputs untouched: the only new file is the project (no temp file, no .aux.xml sidecar)
    files_after = sorted(p.relative_to(results) for p in results.rglob("*"))
    assert files_after == sorted([*files_before, Path("egsm.qgs")])
    _check_project(out, results)

    # relative data sources: no absolute path in the file, and the folder can be moved
    root = ET.parse(out).getroot()
    sources = [e.text for e in root.iter("datasource") if e.text]
    assert len(sources) >= len(EXPECTED_ORDER)
    assert all(s.startswith("./") for s in sources), sources
    assert str(tmp_path) not in out.read_text(encoding="utf-8")
    moved = tmp_path / "elsewhere" / "copy"
    shutil.copytree(results, moved)
    shutil.rmtree(results)
    _check_project(moved / "egsm.qgs", moved)


def test_build_project_function_progress_and_warnings(qgis_app, results, tmp_path):
    from egsm.egsm_plugin.project import build_project

    # a points layer without residual_px: added, with a warning naming the missing field
    _write_gpkg(results / "points_extra.gpkg", {"extra": (
        ogr.wkbPoint, [("role", ogr.OFTString)], [("POINT (114.3 30.5)", {"role": "check"})])})

    class Recorder:
        def __init__(self):
            self.progress, self.warnings, self.infos = [], [], []

        def set_progress(self, p):
            self.progress.append(p)

        def is_cancelled(self):
            return False

        def info(self, m):
            self.infos.append(m)

        def warning(self, m):
            self.warnings.append(m)

        def check_cancel(self):
            pass

    rec = Recorder()
    path, n = build_project(results, tmp_path / "p.qgs", rec)
    assert n == len(EXPECTED_ORDER) + 1 and Path(path).is_file()
    assert rec.progress[-1] == 100.0 and rec.progress == sorted(rec.progress)
    assert any("residual_px" in w and "points_extra.gpkg" in w for w in rec.warnings), rec.warnings
    project = QgsProject()
    assert project.read(path)
    names = [lyr.name() for lyr in _tree_layers(project)]
    assert names.index("GCP / check points (extra)") < names.index("Tie points")

    # not recursive: the orthos in ortho/ are not found
    _path, n_flat = build_project(results, tmp_path / "flat.qgs", recursive=False)
    assert n_flat == n - 2


def test_build_project_cancel(qgis_app, results, tmp_path):
    from egsm.core.feedback import Feedback
    from egsm.egsm_plugin.project import build_project

    class CancelNow(Feedback):
        def is_cancelled(self):
            return True

    with pytest.raises(Cancelled):
        build_project(results, tmp_path / "c.qgs", CancelNow())
    assert not (tmp_path / "c.qgs").exists()


def test_errors(processing, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "readme.txt").write_text("nothing here")
    with pytest.raises(QgsProcessingException, match="No egsm result file in .*empty"):
        processing.run("egsm:buildproject", {"INPUT": str(empty),
                                             "OUTPUT": str(tmp_path / "x.qgs")})
    from egsm.egsm_plugin.project import build_project

    with pytest.raises(InputError, match="not found"):
        build_project(tmp_path / "missing", tmp_path / "x.qgs")
    with pytest.raises(InputError, match=r"\.qgs"):
        build_project(empty, tmp_path / "x.qgz")
    # an unreadable GeoPackage is skipped with a warning; nothing usable -> InputError
    (empty / "points.gpkg").write_bytes(b"not a geopackage")
    with pytest.raises(InputError, match="could be opened"):
        build_project(empty, tmp_path / "x.qgs")
    assert not (tmp_path / "x.qgs").exists()


def test_background_task(provider, results, task_runner, tmp_path):
    """The toolbox dialog's path: processAlgorithm (own QgsProject) on a worker thread."""
    out = tmp_path / "task.qgs"
    done = task_runner("egsm:buildproject", {"INPUT": str(results), "OUTPUT": str(out)},
                       timeout_s=60)
    assert done.get("ok") is True, done
    assert done["results"]["N_LAYERS"] == len(EXPECTED_ORDER)
    project = QgsProject()
    assert project.read(str(out))
    assert [lyr.name() for lyr in _tree_layers(project)] == EXPECTED_ORDER


def test_registered_with_numeric_output(provider):
    alg = QgsApplication.processingRegistry().algorithmById("egsm:buildproject")
    assert alg is not None
    assert alg.outputDefinition("N_LAYERS").type() == "outputNumber"
    assert alg.parameterDefinition("RECURSIVE").flags() & alg.parameterDefinition(
        "RECURSIVE").FlagAdvanced
