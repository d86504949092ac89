"""``egsm:orthorectify``: image + RPC + correction grid + DEM -> GeoTIFF, one resampling."""

from __future__ import annotations

import os

from qgis.core import (
    QgsProcessingException,
    QgsProcessingOutputNumber,
    QgsProcessingParameterCrs,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFile,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterDestination,
    QgsProcessingParameterRasterLayer,
)

from .base import EgsmAlgorithm

DEM_DATUMS = ("ellipsoid", "egm96", "egm2008")
RESAMPLINGS = ("near", "bilinear", "cubic", "cubicspline", "lanczos")


class OrthorectifyAlgorithm(EgsmAlgorithm):
    """Orthorectify one image through GDAL warp with the RPC + correction grid + DEM geometry."""

    INPUT = "INPUT"
    RPC = "RPC"
    GRID = "GRID"
    REFINED_FOLDER = "REFINED_FOLDER"
    DEM = "DEM"
    DEM_DATUM = "DEM_DATUM"
    CRS = "CRS"
    RESOLUTION = "RESOLUTION"
    ALIGN_TO = "ALIGN_TO"
    RESAMPLING = "RESAMPLING"
    NODATA = "NODATA"
    OUTPUT = "OUTPUT"
    WIDTH = "WIDTH"
    HEIGHT = "HEIGHT"
    MAP_STEP = "MAP_STEP_PX"
    VALID_FRACTION = "VALID_FRACTION"

    _name = "orthorectify"
    _display_name = "Orthorectify (RPC + correction grid + DEM)"
    _group = "Orthorectification"
    _group_id = "ortho"
    _tags = ("ortho", "orthorectification", "rpc", "dem", "warp", "correction grid", "egsm")
    _short_help = (
        "Orthorectifies a level-1 image with its RPC (or a refined RPC from "
        "egsm:regeneraterpc), an optional correction grid and a DEM, through GDAL warp with a "
        "single resampling: the output -> image map (output CRS -> WGS84 -> DEM height -> RPC + "
        "grid) is computed in closed form on a node lattice fine enough for 0.01 px and handed to "
        "GDAL as a geolocation array of the output. Nodata outside the footprint.\n\n"
        "Refined RPC: empty = the image's own RPC. Correction grid: <image_id>_grid.tif.\n"
        "DEM vertical datum: ellipsoidal heights, or EGM96 / EGM2008 geoid heights.\n"
        "CRS: empty = the local UTM zone. Resolution: 0 = the image GSD (CRS units).\n"
        "Numeric outputs: output size, node spacing of the map, valid fraction."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(QgsProcessingParameterRasterLayer(self.INPUT, self.tr("Image")))
        self.addParameter(QgsProcessingParameterFile(
            self.RPC, self.tr("Refined RPC file (empty = the image's RPC)"), optional=True))
        self.addParameter(QgsProcessingParameterFile(
            self.GRID, self.tr("Correction grid (optional)"), optional=True,
            extension="tif"))
        self.addParameter(QgsProcessingParameterFile(
            self.REFINED_FOLDER, self.tr("Or a folder with <image_id>_RPC.TXT [+ "
                                         "<image_id>_grid.tif] (egsm:regeneraterpc output)"),
            behavior=QgsProcessingParameterFile.Folder, optional=True))
        self.addParameter(QgsProcessingParameterRasterLayer(self.DEM, self.tr("DEM")))
        self.addParameter(QgsProcessingParameterEnum(
            self.DEM_DATUM, self.tr("DEM vertical datum"),
            options=[self.tr("Ellipsoid (WGS84)"), self.tr("EGM96 geoid"),
                     self.tr("EGM2008 geoid")], defaultValue=0))
        self.addParameter(QgsProcessingParameterCrs(
            self.CRS, self.tr("Output CRS (empty = local UTM)"), optional=True))
        self.addParameter(QgsProcessingParameterNumber(
            self.RESOLUTION, self.tr("Resolution (CRS units; 0 = image GSD)"),
            type=QgsProcessingParameterNumber.Double, defaultValue=0.0, minValue=0.0))
        align = QgsProcessingParameterRasterLayer(
            self.ALIGN_TO, self.tr("Output grid like this raster (CRS, extent, pixel size; "
                                   "overrides CRS and resolution)"), optional=True)
        align.setFlags(align.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(align)
        self.addParameter(QgsProcessingParameterEnum(
            self.RESAMPLING, self.tr("Resampling"), options=list(RESAMPLINGS), defaultValue=1))
        nd = QgsProcessingParameterNumber(self.NODATA, self.tr("Output nodata value"),
                                          type=QgsProcessingParameterNumber.Double,
                                          defaultValue=0.0)
        nd.setFlags(nd.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(nd)
        self.addParameter(QgsProcessingParameterRasterDestination(self.OUTPUT,
                                                                  self.tr("Orthoimage")))
        self.addOutput(QgsProcessingOutputNumber(self.WIDTH, self.tr("Width (px)")))
        self.addOutput(QgsProcessingOutputNumber(self.HEIGHT, self.tr("Height (px)")))
        self.addOutput(QgsProcessingOutputNumber(self.MAP_STEP, self.tr("Map node spacing (px)")))
        self.addOutput(QgsProcessingOutputNumber(self.VALID_FRACTION,
                                                 self.tr("Valid fraction")))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.ortho import orthorectify

        layer = self.parameterAsRasterLayer(parameters, self.INPUT, context)
        if layer is None:
            raise QgsProcessingException(self.invalidRasterError(parameters, self.INPUT))
        image = layer.source().split("|", 1)[0]
        dem_layer = self.parameterAsRasterLayer(parameters, self.DEM, context)
        if dem_layer is None:
            raise QgsProcessingException(self.invalidRasterError(parameters, self.DEM))
        dem = dem_layer.source().split("|", 1)[0]
        rpc = self.parameterAsFile(parameters, self.RPC, context) or None
        grid = self.parameterAsFile(parameters, self.GRID, context) or None
        folder = self.parameterAsFile(parameters, self.REFINED_FOLDER, context)
        if folder and not rpc:
            image_id = os.path.splitext(os.path.basename(image))[0]
            rpc = os.path.join(folder, f"{image_id}_RPC.TXT")
            if not os.path.exists(rpc):
                raise QgsProcessingException(self.tr(
                    "REFINED_FOLDER {} has no {}_RPC.TXT for image {}; run egsm:regeneraterpc "
                    "for this image into that folder.").format(folder, image_id, image))
            g = os.path.join(folder, f"{image_id}_grid.tif")
            if not grid and os.path.exists(g):
                grid = g
        for name, p in (("RPC", rpc), ("GRID", grid)):
            if p and not os.path.exists(p):
                raise QgsProcessingException(self.tr("File not found: {} ({})").format(p, name))
        crs = self.parameterAsCrs(parameters, self.CRS, context)
        crs_wkt = crs.toWkt() if crs.isValid() else None
        res = self.parameterAsDouble(parameters, self.RESOLUTION, context) or None
        bounds = None
        like = (self.parameterAsRasterLayer(parameters, self.ALIGN_TO, context)
                if parameters.get(self.ALIGN_TO) else None)
        if like is not None:
            if not like.crs().isValid():
                raise QgsProcessingException(self.tr(
                    "ALIGN_TO raster {} has no CRS; give a georeferenced raster.").format(
                        like.source()))
            crs_wkt = like.crs().toWkt()
            ext = like.extent()
            bounds = (ext.xMinimum(), ext.yMinimum(), ext.xMaximum(), ext.yMaximum())
            res = (like.rasterUnitsPerPixelX(), like.rasterUnitsPerPixelY())
        out = self.parameterAsOutputLayer(parameters, self.OUTPUT, context)
        result = self.run_core(
            orthorectify, image, out, rpc=rpc, grid=grid, dem=dem,
            dem_datum=DEM_DATUMS[self.parameterAsEnum(parameters, self.DEM_DATUM, context)],
            crs=crs_wkt, resolution=res, bounds=bounds,
            resampling=RESAMPLINGS[self.parameterAsEnum(parameters, self.RESAMPLING, context)],
            nodata=self.parameterAsDouble(parameters, self.NODATA, context),
            feedback=self.core_feedback(feedback),
        )
        feedback.pushInfo(self.tr("Ortho {} x {} px, map nodes every {} px (max error {:.1e} "
                                  "px), {:.0%} valid").format(
            result.grid.width, result.grid.height, result.map_step_px, result.map_error_px,
            result.valid_fraction))
        self._out = out
        return {self.OUTPUT: out, self.WIDTH: result.grid.width,
                self.HEIGHT: result.grid.height, self.MAP_STEP: result.map_step_px,
                self.VALID_FRACTION: result.valid_fraction}

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        """Main thread: style the orthoimage (resources/styles/ortho.qml) if it gets loaded."""
        out = getattr(self, "_out", None)
        if out and context.willLoadLayerOnCompletion(out):
            from ..egsm_plugin.postprocessors import StylePostProcessor

            name = os.path.splitext(os.path.basename(out))[0]
            context.layerToLoadOnCompletionDetails(out).setPostProcessor(
                StylePostProcessor.create("ortho", name))
        return {}
