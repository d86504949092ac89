"""``egsm:extracttiepoints``: automatic multi-view tie points (RPC-guided pyramid matching)."""

from __future__ import annotations

import os

from qgis.core import (
    QgsProcessing,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingOutputFile,
    QgsProcessingOutputNumber,
    QgsProcessingOutputVectorLayer,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFile,
    QgsProcessingParameterFolderDestination,
    QgsProcessingParameterMultipleLayers,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterLayer,
)

from .base import EgsmAlgorithm

#: DEM_DATUM enum values, in the order of the enum options (passed to the core as strings).
DEM_DATUMS = ("ellipsoid", "egm96", "egm2008")


class ExtractTiePointsAlgorithm(EgsmAlgorithm):
    """Match tie points between images with RPCs; write the block exchange files + a layer."""

    BLOCK = "BLOCK"
    IMAGES = "IMAGES"
    DEM = "DEM"
    DEM_DATUM = "DEM_DATUM"
    GRID_CELLS = "GRID_CELLS"
    SEARCH_PX = "SEARCH_PX"
    WINDOW = "WINDOW"
    MIN_CORRELATION = "MIN_CORRELATION"
    LEVELS = "LEVELS"
    OUTPUT_FOLDER = "OUTPUT_FOLDER"
    TIE_POINTS = "TIE_POINTS"
    OBSERVATIONS_CSV = "OBSERVATIONS_CSV"
    N_POINTS = "N_POINTS"
    N_OBSERVATIONS = "N_OBSERVATIONS"
    MEDIAN_SCORE = "MEDIAN_SCORE"
    MEDIAN_RESIDUAL = "MEDIAN_RESIDUAL"

    _name = "extracttiepoints"
    _display_name = "Extract tie points (RPC-guided matching)"
    _group = "Adjustment"
    _group_id = "adjustment"
    _tags = ("tie points", "matching", "correlation", "least squares matching", "pyramid",
             "rpc", "stereo", "tri-stereo", "block", "keypoints")
    _short_help = (
        "Finds tie points between overlapping satellite images that carry RPCs, for the block "
        "adjustment (seed paper Section V, Fig. 6: multilevel pyramid matching).\n\n"
        "Input: a block folder in the egsm exchange format (images.csv) or image layers with "
        "RPC metadata. Image pairs are chosen from the overlap of the RPC footprints and the "
        "convergence of the lines of sight.\n"
        "Method: one interest point (Foerstner operator) per grid cell of each image; its "
        "position in the other images predicted through the RPCs on the DEM (without a DEM, on "
        "heights of seed points matched along the epipolar curves over the RPC height range); "
        "normalised cross-correlation from a coarse pyramid level down to full resolution, "
        "least-squares matching (affine + radiometry) to a few hundredths of a pixel, forward/"
        "backward check; multi-view tracks (a tri-stereo point is one tie point) triangulated "
        "with the RPCs and a per-image affine bias correction; mismatches removed by a robust "
        "filter against the neighbouring residuals.\n"
        "DEM: optional, for the prediction only; its vertical datum (ellipsoid or EGM96 / "
        "EGM2008 geoid heights).\n"
        "Grid cells: cells along the longer image side (one point per cell).\n"
        "Search radius: the RPC prediction error to cover, pixels (plus the relief parallax "
        "when no DEM is given).\n"
        "Outputs (output folder): observations.csv (point_id,image_id,sample,line,sigma; GDAL "
        "pixel convention), images.csv when the folder has none, tie_points.gpkg (points with "
        "score, n_views, residual_px, height_m) and tie_points.json (options, pairs, "
        "statistics). The tie-point layer is loaded into the map."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(QgsProcessingParameterFile(
            self.BLOCK, self.tr("Block folder (images.csv); or give image layers below"),
            behavior=QgsProcessingParameterFile.Folder, optional=True))
        self.addParameter(QgsProcessingParameterMultipleLayers(
            self.IMAGES, self.tr("Images with RPCs (when no block folder is given)"),
            QgsProcessing.TypeRaster, optional=True))
        self.addParameter(QgsProcessingParameterRasterLayer(
            self.DEM, self.tr("DEM (optional, for the prediction)"), optional=True))
        self.addParameter(QgsProcessingParameterEnum(
            self.DEM_DATUM, self.tr("DEM vertical datum"),
            options=[self.tr("Ellipsoid (WGS84)"), self.tr("EGM96 geoid"),
                     self.tr("EGM2008 geoid")], defaultValue=0))
        self.addParameter(QgsProcessingParameterNumber(
            self.GRID_CELLS, self.tr("Grid cells along the longer image side"),
            type=QgsProcessingParameterNumber.Integer, defaultValue=32, minValue=1,
            maxValue=1000))
        self.addParameter(QgsProcessingParameterNumber(
            self.SEARCH_PX, self.tr("Search radius around the RPC prediction (px)"),
            type=QgsProcessingParameterNumber.Double, defaultValue=40.0, minValue=1.0,
            maxValue=2000.0))
        adv = [
            QgsProcessingParameterNumber(
                self.WINDOW, self.tr("Matching window (px, odd)"),
                type=QgsProcessingParameterNumber.Integer, defaultValue=21, minValue=7,
                maxValue=101),
            QgsProcessingParameterNumber(
                self.MIN_CORRELATION, self.tr("Minimum correlation"),
                type=QgsProcessingParameterNumber.Double, defaultValue=0.8, minValue=0.0,
                maxValue=0.999),
            QgsProcessingParameterNumber(
                self.LEVELS, self.tr("Pyramid levels (-1 = automatic)"),
                type=QgsProcessingParameterNumber.Integer, defaultValue=-1, minValue=-1,
                maxValue=10),
        ]
        for p in adv:
            p.setFlags(p.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
            self.addParameter(p)
        self.addParameter(QgsProcessingParameterFolderDestination(
            self.OUTPUT_FOLDER, self.tr("Output folder")))
        self.addOutput(QgsProcessingOutputVectorLayer(
            self.TIE_POINTS, self.tr("Tie points"), QgsProcessing.TypeVectorPoint))
        self.addOutput(QgsProcessingOutputFile(self.OBSERVATIONS_CSV,
                                               self.tr("observations.csv")))
        for key, text in ((self.N_POINTS, "Number of tie points"),
                          (self.N_OBSERVATIONS, "Number of observations"),
                          (self.MEDIAN_SCORE, "Median correlation score"),
                          (self.MEDIAN_RESIDUAL, "Median triangulation residual (px)")):
            self.addOutput(QgsProcessingOutputNumber(key, self.tr(text)))

    def _inputs(self, parameters, context):
        folder = self.parameterAsFile(parameters, self.BLOCK, context)
        layers = self.parameterAsLayerList(parameters, self.IMAGES, context) or []
        if folder:
            if not os.path.isdir(folder):
                raise QgsProcessingException(
                    self.tr("Block folder not found: {} (BLOCK)").format(folder))
            if layers:
                raise QgsProcessingException(self.tr(
                    "Give either a block folder (BLOCK) or image layers (IMAGES), not both."))
            return folder
        paths = [lyr.source().split("|", 1)[0] for lyr in layers]
        if len(paths) < 2:
            raise QgsProcessingException(self.tr(
                "Give a block folder (BLOCK) or at least two image layers with RPCs (IMAGES)."))
        for p in paths:
            if not os.path.exists(p):
                raise QgsProcessingException(self.tr("Image file not found: {}").format(p))
        return paths

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.matching import extract_tie_points

        source = self._inputs(parameters, context)
        dem_layer = self.parameterAsRasterLayer(parameters, self.DEM, context)
        if parameters.get(self.DEM) and dem_layer is None:
            raise QgsProcessingException(self.invalidRasterError(parameters, self.DEM))
        dem = dem_layer.source() if dem_layer is not None else None
        datum = DEM_DATUMS[self.parameterAsEnum(parameters, self.DEM_DATUM, context)]
        levels = self.parameterAsInt(parameters, self.LEVELS, context)
        out = self.parameterAsFileOutput(parameters, self.OUTPUT_FOLDER, context)
        if not out:
            raise QgsProcessingException(self.tr("No output folder given (OUTPUT_FOLDER)."))
        feedback.pushInfo(self.tr("Extracting tie points into {}").format(out))
        res = self.run_core(
            extract_tie_points, source, out, dem=dem, dem_datum=datum,
            grid_cells=self.parameterAsInt(parameters, self.GRID_CELLS, context),
            window=self.parameterAsInt(parameters, self.WINDOW, context),
            search_px=self.parameterAsDouble(parameters, self.SEARCH_PX, context),
            min_correlation=self.parameterAsDouble(parameters, self.MIN_CORRELATION, context),
            levels=None if levels < 0 else levels,
            feedback=self.core_feedback(feedback))
        feedback.pushInfo(self.tr(
            "{} tie points ({} observations; views {}), median score {:.3f}, median residual "
            "{:.3f} px").format(res.n_points, len(res.observations),
                                res.stats["views_histogram"], res.median_score,
                                res.stats["median_residual_px"]))
        gpkg = res.files["tie_points_gpkg"]
        uri = f"{gpkg}|layername=tie_points"
        details = QgsProcessingContext.LayerDetails(self.tr("Tie points"), context.project(),
                                                    self.TIE_POINTS)
        context.addLayerToLoadOnCompletion(uri, details)
        self._tie_uri = uri
        return {
            self.OUTPUT_FOLDER: out,
            self.TIE_POINTS: uri,
            self.OBSERVATIONS_CSV: res.files["observations_csv"],
            self.N_POINTS: res.n_points,
            self.N_OBSERVATIONS: len(res.observations),
            self.MEDIAN_SCORE: res.median_score,
            self.MEDIAN_RESIDUAL: res.stats["median_residual_px"],
        }

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        """Main thread: style the tie-point layer (graduated by n_views) when it is loaded."""
        uri = getattr(self, "_tie_uri", None)
        if uri and context.willLoadLayerOnCompletion(uri):
            from ..egsm_plugin.postprocessors import StylePostProcessor

            context.layerToLoadOnCompletionDetails(uri).setPostProcessor(
                StylePostProcessor.create("tie_points", self.tr("Tie points")))
        return {}
