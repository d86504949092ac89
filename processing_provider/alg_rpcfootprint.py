"""``egsm:rpcfootprint``: image footprints of RPC models as a polygon layer (EPSG:4326)."""

from __future__ import annotations

import os

from qgis.core import (
    QgsCoordinateReferenceSystem,
    QgsFeature,
    QgsFeatureSink,
    QgsField,
    QgsFields,
    QgsGeometry,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterMultipleLayers,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterLayer,
    QgsWkbTypes,
)
from qgis.PyQt.QtCore import QVariant

from .base import EgsmAlgorithm

#: DEM_DATUM enum values, in the order of the enum options (passed to the core as strings).
DEM_DATUMS = ("ellipsoid", "egm96", "egm2008")

#: Output attribute table: (field name, QVariant type, Footprint attribute).
FIELDS = (
    ("source", QVariant.String, "source"),
    ("image_id", QVariant.String, "image_id"),
    ("sensor", QVariant.String, "sensor"),
    ("width", QVariant.Int, "width"),
    ("height", QVariant.Int, "height"),
    ("gsd_m", QVariant.Double, "gsd_m"),
    ("h_min", QVariant.Double, "h_min"),
    ("h_max", QVariant.Double, "h_max"),
    ("h_ref", QVariant.Double, "ref_height"),
    ("incidence_deg", QVariant.Double, "incidence_deg"),
    ("azimuth_deg", QVariant.Double, "azimuth_deg"),
    ("format", QVariant.String, "fmt"),
)


def footprint_fields() -> QgsFields:
    """The attribute fields of the footprint layer."""
    fields = QgsFields()
    for name, vtype, _attr in FIELDS:
        fields.append(QgsField(name, vtype))
    return fields


class RpcFootprintAlgorithm(EgsmAlgorithm):
    """Footprint polygon and RPC summary of each input image or RPC file."""

    INPUT = "INPUT"
    HEIGHT = "HEIGHT"
    DEM = "DEM"
    DEM_DATUM = "DEM_DATUM"
    OUTPUT = "OUTPUT"

    _name = "rpcfootprint"
    _display_name = "RPC footprints"
    _group = "RPC"
    _group_id = "rpc"
    _tags = ("rpc", "footprint", "satellite", "rfm", "extent", "coverage")
    _short_help = (
        "Computes the ground footprint of one or more images from their RPC (rational "
        "polynomial camera) models and writes one polygon per image (EPSG:4326) with an RPC "
        "summary: sensor, image size (pixels), GSD estimate at the image centre (m), the RPC "
        "height range h_min..h_max (m), the height h_ref the footprint was computed at (m), the "
        "viewing incidence angle (from the local vertical) and the azimuth towards the "
        "satellite (clockwise from north) at the image centre (degrees), and the RPC format.\n\n"
        "Input: images with RPC metadata (GeoTIFF RPC tags, .RPB / _RPC.TXT sidecars, NITF "
        "RPC00B, DIMAP...) or standalone RPC files (text/XML). For a standalone RPC file the "
        "image extent is the RPC normalisation box.\n"
        "Height: constant ellipsoidal height in metres for the footprint; empty = the RPC "
        "height offset (HEIGHT_OFF) of each model.\n"
        "DEM: optional raster; when set, the image border is intersected with the DEM "
        "instead of a constant height.\n"
        "DEM vertical datum: heights of the DEM are ellipsoidal, or EGM96 / EGM2008 geoid "
        "heights (converted with PROJ geoid grids, which must be installed).\n"
        "Output: polygon layer (EPSG:4326)."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(
            QgsProcessingParameterMultipleLayers(
                self.INPUT,
                self.tr("Images or RPC files"),
                QgsProcessing.TypeFile,
            )
        )
        self.addParameter(
            QgsProcessingParameterNumber(
                self.HEIGHT,
                self.tr("Height (ellipsoidal, m); empty = RPC height offset"),
                type=QgsProcessingParameterNumber.Double,
                optional=True,
            )
        )
        self.addParameter(
            QgsProcessingParameterRasterLayer(
                self.DEM, self.tr("DEM (optional)"), optional=True
            )
        )
        self.addParameter(
            QgsProcessingParameterEnum(
                self.DEM_DATUM,
                self.tr("DEM vertical datum"),
                options=[self.tr("Ellipsoid (WGS84)"), self.tr("EGM96 geoid"),
                         self.tr("EGM2008 geoid")],
                defaultValue=0,
            )
        )
        self.addParameter(
            QgsProcessingParameterFeatureSink(
                self.OUTPUT, self.tr("Footprints"), QgsProcessing.TypeVectorPolygon
            )
        )

    # ------------------------------------------------------------------------------------
    def _sources(self, parameters, context) -> list[str]:
        sources = [s for s in self.parameterAsFileList(parameters, self.INPUT, context) if s]
        if not sources:
            raise QgsProcessingException(self.tr("No input image or RPC file given (INPUT)."))
        # A layer source may carry GDAL options ("path|layername=..."); the core needs the path.
        paths = [s.split("|", 1)[0] for s in sources]
        for path in paths:
            if not os.path.exists(path):
                raise QgsProcessingException(
                    self.tr("Input file not found: {} (INPUT)").format(path)
                )
        return paths

    def _height(self, parameters, context) -> float | None:
        value = parameters.get(self.HEIGHT)
        if value is None or (isinstance(value, str) and not value.strip()):
            return None
        return self.parameterAsDouble(parameters, self.HEIGHT, context)

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.footprint import rpc_footprints

        sources = self._sources(parameters, context)
        height = self._height(parameters, context)
        dem_layer = self.parameterAsRasterLayer(parameters, self.DEM, context)
        if parameters.get(self.DEM) and dem_layer is None:
            raise QgsProcessingException(self.invalidRasterError(parameters, self.DEM))
        dem = dem_layer.source() if dem_layer is not None else None
        datum = DEM_DATUMS[self.parameterAsEnum(parameters, self.DEM_DATUM, context)]

        feedback.pushInfo(self.tr("Computing the footprints of {} input(s)").format(len(sources)))
        footprints = self.run_core(
            rpc_footprints,
            sources,
            height=height,
            dem=dem,
            dem_datum=datum,
            feedback=self.core_feedback(feedback),
        )

        fields = footprint_fields()
        sink, dest_id = self.parameterAsSink(
            parameters,
            self.OUTPUT,
            context,
            fields,
            QgsWkbTypes.Polygon,
            QgsCoordinateReferenceSystem("EPSG:4326"),
        )
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))

        for fp in footprints:
            if feedback.isCanceled():
                break
            feature = QgsFeature(fields)
            geometry = QgsGeometry.fromWkt(fp.wkt)
            if geometry.isNull():
                raise QgsProcessingException(
                    self.tr("Invalid footprint geometry for {}").format(fp.source)
                )
            feature.setGeometry(geometry)
            feature.setAttributes([_attribute(getattr(fp, attr)) for _n, _t, attr in FIELDS])
            if not sink.addFeature(feature, QgsFeatureSink.FastInsert):
                raise QgsProcessingException(self.writeFeatureError(sink, parameters, self.OUTPUT))

        self._dest_id = dest_id
        return {self.OUTPUT: dest_id}

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        """Main thread: attach the footprint style to the output if it gets loaded."""
        dest_id = getattr(self, "_dest_id", None)
        if dest_id and context.willLoadLayerOnCompletion(dest_id):
            from ..egsm_plugin.postprocessors import StylePostProcessor

            details = context.layerToLoadOnCompletionDetails(dest_id)
            details.setPostProcessor(
                StylePostProcessor.create("footprint", self.tr("RPC footprints"))
            )
        return {}  # empty: keep the results of processAlgorithm


def _attribute(value):
    """numpy scalars -> plain Python for QgsFeature attributes."""
    item = getattr(value, "item", None)
    return item() if callable(item) else value
