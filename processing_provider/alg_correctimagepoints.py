"""``egsm:correctimagepoints``: image points between true and RPC-consistent coordinates."""

from __future__ import annotations

import os

from qgis.core import (
    QgsProcessingException,
    QgsProcessingOutputNumber,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFile,
    QgsProcessingParameterFileDestination,
    QgsProcessingParameterString,
)

from .base import EgsmAlgorithm

DIRECTIONS = ("to_rpc", "to_true")


class CorrectImagePointsAlgorithm(EgsmAlgorithm):
    """Apply (or remove) a correction grid to a CSV of image points."""

    INPUT = "INPUT"
    SAMPLE_FIELD = "SAMPLE_FIELD"
    LINE_FIELD = "LINE_FIELD"
    RPC = "RPC"
    GRID = "GRID"
    DIRECTION = "DIRECTION"
    OUTPUT = "OUTPUT"
    N_POINTS = "N_POINTS"
    MAX_CORRECTION = "MAX_CORRECTION_PX"

    _name = "correctimagepoints"
    _display_name = "Correct image points with a correction grid"
    _group = "RPC"
    _group_id = "rpc"
    _tags = ("rpc", "rfm", "correction grid", "image points", "tie points", "egsm")
    _short_help = (
        "For tools that only evaluate plain RPCs: converts image points between measured (true) "
        "image coordinates and RPC-consistent coordinates with a correction grid from "
        "egsm:regeneraterpc (true = r + grid(r)). 'Measured -> RPC-consistent' gives the "
        "coordinates to feed an RPC-only tool; 'RPC-consistent -> true' converts its results "
        "back.\n\n"
        "Input: CSV with a header line; sample/line columns in GDAL pixel coordinates ((0,0) = "
        "top-left corner of the top-left pixel). Output: the same CSV plus sample_rpc,line_rpc "
        "(or sample_true,line_true)."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(QgsProcessingParameterFile(
            self.INPUT, self.tr("Image points (CSV)"), extension="csv"))
        self.addParameter(QgsProcessingParameterString(
            self.SAMPLE_FIELD, self.tr("Sample column"), defaultValue="sample"))
        self.addParameter(QgsProcessingParameterString(
            self.LINE_FIELD, self.tr("Line column"), defaultValue="line"))
        self.addParameter(QgsProcessingParameterFile(self.RPC, self.tr("Refined RPC file")))
        self.addParameter(QgsProcessingParameterFile(self.GRID, self.tr("Correction grid"),
                                                     extension="tif"))
        self.addParameter(QgsProcessingParameterEnum(
            self.DIRECTION, self.tr("Direction"),
            options=[self.tr("Measured (true) -> RPC-consistent"),
                     self.tr("RPC-consistent -> true")], defaultValue=0))
        self.addParameter(QgsProcessingParameterFileDestination(
            self.OUTPUT, self.tr("Corrected points (CSV)"), fileFilter="CSV files (*.csv)"))
        self.addOutput(QgsProcessingOutputNumber(self.N_POINTS, self.tr("Number of points")))
        self.addOutput(QgsProcessingOutputNumber(self.MAX_CORRECTION,
                                                 self.tr("Largest correction (px)")))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.regen.apply import correct_points_csv
        from ..core.regen.grid import CorrectionGrid
        from ..core.rpc.model import RPCModel

        src = self.parameterAsFile(parameters, self.INPUT, context)
        rpc_path = self.parameterAsFile(parameters, self.RPC, context)
        grid_path = self.parameterAsFile(parameters, self.GRID, context)
        for name, p in (("INPUT", src), ("RPC", rpc_path), ("GRID", grid_path)):
            if not p or not os.path.exists(p):
                raise QgsProcessingException(self.tr("File not found: {} ({})").format(p, name))
        rpc = self.run_core(RPCModel.read, rpc_path)
        grid = self.run_core(CorrectionGrid.read, grid_path)
        out = self.parameterAsFileOutput(parameters, self.OUTPUT, context)
        direction = DIRECTIONS[self.parameterAsEnum(parameters, self.DIRECTION, context)]
        stats = self.run_core(
            correct_points_csv, src, out, (rpc, grid), direction,
            sample_column=self.parameterAsString(parameters, self.SAMPLE_FIELD, context),
            line_column=self.parameterAsString(parameters, self.LINE_FIELD, context),
        )
        feedback.pushInfo(self.tr("{} points, largest correction {:.3f} px").format(
            stats["n_points"], stats["max_correction_px"]))
        return {self.OUTPUT: out, self.N_POINTS: stats["n_points"],
                self.MAX_CORRECTION: stats["max_correction_px"]}
