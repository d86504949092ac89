"""``egsm:buildproject``: a QGIS project (.qgs) of an egsm results folder, styled layers."""

from __future__ import annotations

from qgis.core import (
    QgsProcessingException,
    QgsProcessingOutputNumber,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterFile,
    QgsProcessingParameterFileDestination,
)

from .base import EgsmAlgorithm


class BuildProjectAlgorithm(EgsmAlgorithm):
    """Collect the result files of a folder into a styled ``.qgs`` project (file-name contract in
    :mod:`egsm.egsm_plugin.project`)."""

    INPUT = "INPUT"
    RECURSIVE = "RECURSIVE"
    OUTPUT = "OUTPUT"
    N_LAYERS = "N_LAYERS"

    _name = "buildproject"
    _display_name = "Build QGIS project of results"
    _group = "Results"
    _group_id = "results"
    _tags = ("project", "qgs", "style", "results", "map", "residuals", "ortho", "report")
    _short_help = (
        "Writes a QGIS project file (.qgs) that opens every egsm result found in a folder, "
        "each layer styled from the plugin's resources/styles, with data sources relative to "
        "the project file (keep the .qgs in or next to the results folder).\n\n"
        "Results folder: the output folder of the egsm pipeline or demo. Recognised files, "
        "from the top of the layer tree down: points.gpkg / points_*.gpkg (GCP and check "
        "points; style by field role = control | gcp | check, colour and size by residual_px "
        "in pixels), tie_points.gpkg / tie_points_*.gpkg (tie points; by n_views), "
        "residuals.gpkg / residuals_*.gpkg (residual vectors as lines; arrows by residual_px), "
        "footprints.gpkg / footprints_*.gpkg (image footprints), *_ortho.tif (orthoimages; "
        "2-98 % stretch recomputed from the data) and dem.tif / *_dem.tif (DEM; colour ramp "
        "rescaled to its heights). Every layer of a GeoPackage is added. Files that cannot "
        "be read are skipped with a warning.\n"
        "Search sub-folders (advanced): also look for result files in sub-folders.\n"
        "Project CRS: that of the first orthoimage (else the DEM, else the first layer). The "
        "default view is the extent of all layers.\n"
        "Output: the .qgs file and N_LAYERS, the number of layers in the project."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(
            QgsProcessingParameterFile(
                self.INPUT, self.tr("Results folder"),
                behavior=QgsProcessingParameterFile.Folder,
            )
        )
        recursive = QgsProcessingParameterBoolean(
            self.RECURSIVE, self.tr("Search sub-folders"), defaultValue=True
        )
        recursive.setFlags(recursive.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(recursive)
        self.addParameter(
            QgsProcessingParameterFileDestination(
                self.OUTPUT, self.tr("QGIS project"), self.tr("QGIS project files (*.qgs)"),
            )
        )
        self.addOutput(QgsProcessingOutputNumber(self.N_LAYERS, self.tr("Number of layers")))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..egsm_plugin.project import build_project

        folder = self.parameterAsFile(parameters, self.INPUT, context)
        if not folder:
            raise QgsProcessingException(self.tr("No results folder given (INPUT)."))
        out = self.parameterAsFileOutput(parameters, self.OUTPUT, context)
        if not out:
            raise QgsProcessingException(self.tr("No project file given (OUTPUT)."))
        if not out.lower().endswith(".qgs"):
            out += ".qgs"
        recursive = self.parameterAsBoolean(parameters, self.RECURSIVE, context)
        path, n_layers = self.run_core(
            build_project, folder, out, feedback=self.core_feedback(feedback),
            recursive=recursive,
        )
        feedback.pushInfo(self.tr("Project with {} layer(s): {}").format(n_layers, path))
        return {self.OUTPUT: path, self.N_LAYERS: n_layers}
