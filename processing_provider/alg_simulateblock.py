"""``egsm:simulateblock``: a synthetic satellite block with known truth, in the exchange format."""

from __future__ import annotations

import os

from qgis.core import (
    QgsProcessingException,
    QgsProcessingOutputFile,
    QgsProcessingOutputNumber,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFolderDestination,
    QgsProcessingParameterNumber,
)

from .base import EgsmAlgorithm

#: SCENARIO enum values in the order of the enum options (core scenario names; API forever).
SCENARIOS = ("zy3", "pleiades", "worldview2", "rendered_pair")
_TITLES = (
    "ZY-3-like three-line camera, two overlapping strips (6 images)",
    "Pleiades-like agile tri-stereo (3 images)",
    "WorldView-2-like off-nadir stereo pair (2 images)",
    "Small rendered stereo pair with pixels (2 images)",
)


class SimulateBlockAlgorithm(EgsmAlgorithm):
    """Simulate a block (rigorous push-broom truth, vendor RPCs, observations) into a folder."""

    SCENARIO = "SCENARIO"
    SEED = "SEED"
    NOISE_PX = "NOISE_PX"
    OUTLIER_FRACTION = "OUTLIER_FRACTION"
    N_TIE = "N_TIE"
    OUTPUT_FOLDER = "OUTPUT_FOLDER"
    IMAGES_CSV = "IMAGES_CSV"
    N_OBSERVATIONS = "N_OBSERVATIONS"

    _name = "simulateblock"
    _display_name = "Simulate satellite block"
    _group = "Simulation"
    _group_id = "simulation"
    _tags = ("simulation", "synthetic", "push-broom", "jitter", "rpc", "block", "test data")
    _short_help = (
        "Simulates a block of satellite images with known truth: a rigorous push-broom sensor "
        "model (circular sun-synchronous orbit, Earth rotation, platform attitude jitter shared "
        "by the images of a pass, CCD segment deformation) over a smooth synthetic terrain. "
        "Each image gets a vendor-style RPC fitted to its nominal model (no jitter, no "
        "deformation, small position/attitude biases), as level-1 products do; the "
        "observations are measured through the true model.\n\n"
        "Scenario: ZY-3-like three-line camera (two strips), Pleiades-like tri-stereo, "
        "WorldView-2-like off-nadir pair, or a small stereo pair with rendered pixels.\n"
        "Seed: the same seed gives the same block.\n"
        "Image noise: standard deviation of the image measurements, pixels.\n"
        "Outlier fraction: fraction of tie observations with a 5-30 px gross error.\n"
        "Number of tie points: 0 = the scenario default (5000, or 2000 for the rendered pair).\n"
        "Output folder: images.csv (image_id,path,sensor), observations.csv "
        "(point_id,image_id,sample,line,sigma; GDAL pixel convention), points.csv (control and "
        "check points: point_id,lon,lat,height,role,sigma_xy,sigma_h; WGS84 degrees, "
        "ellipsoidal metres), images/ (GeoTIFFs carrying the RPC), dem.tif (ellipsoidal "
        "heights) and truth/ (all sensor parameters, true ground and image coordinates)."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(
            QgsProcessingParameterEnum(
                self.SCENARIO, self.tr("Scenario"), options=[self.tr(t) for t in _TITLES],
                defaultValue=0,
            )
        )
        self.addParameter(
            QgsProcessingParameterNumber(
                self.SEED, self.tr("Random seed"), type=QgsProcessingParameterNumber.Integer,
                defaultValue=0, minValue=0,
            )
        )
        self.addParameter(
            QgsProcessingParameterNumber(
                self.NOISE_PX, self.tr("Image noise (standard deviation, px)"),
                type=QgsProcessingParameterNumber.Double, defaultValue=0.3, minValue=0.0,
                maxValue=100.0,
            )
        )
        self.addParameter(
            QgsProcessingParameterNumber(
                self.OUTLIER_FRACTION, self.tr("Outlier fraction of tie observations"),
                type=QgsProcessingParameterNumber.Double, defaultValue=0.0, minValue=0.0,
                maxValue=0.5,
            )
        )
        n_tie = QgsProcessingParameterNumber(
            self.N_TIE, self.tr("Number of tie points (0 = scenario default)"),
            type=QgsProcessingParameterNumber.Integer, defaultValue=0, minValue=0,
            maxValue=1_000_000,
        )
        n_tie.setFlags(n_tie.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(n_tie)
        self.addParameter(
            QgsProcessingParameterFolderDestination(self.OUTPUT_FOLDER, self.tr("Block folder"))
        )
        self.addOutput(QgsProcessingOutputFile(self.IMAGES_CSV, self.tr("images.csv")))
        self.addOutput(
            QgsProcessingOutputNumber(self.N_OBSERVATIONS, self.tr("Number of observations"))
        )

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.simulate import simulate_block

        scenario = SCENARIOS[self.parameterAsEnum(parameters, self.SCENARIO, context)]
        seed = self.parameterAsInt(parameters, self.SEED, context)
        noise = self.parameterAsDouble(parameters, self.NOISE_PX, context)
        outliers = self.parameterAsDouble(parameters, self.OUTLIER_FRACTION, context)
        n_tie = self.parameterAsInt(parameters, self.N_TIE, context)
        out = self.parameterAsFileOutput(parameters, self.OUTPUT_FOLDER, context)
        if not out:
            raise QgsProcessingException(self.tr("No output folder given (OUTPUT_FOLDER)."))
        try:
            os.makedirs(out, exist_ok=True)
        except OSError as exc:
            raise QgsProcessingException(
                self.tr("Cannot create the output folder {}: {}").format(out, exc)
            ) from exc
        feedback.pushInfo(self.tr("Simulating scenario {} (seed {}) into {}").format(
            scenario, seed, out))
        block = self.run_core(
            simulate_block, scenario, out, seed=seed, noise_px=noise,
            outlier_fraction=outliers, n_tie=n_tie or None,
            feedback=self.core_feedback(feedback),
        )
        summary = block.summary()
        feedback.pushInfo(self.tr(
            "{} images, {} tie points, {} control and {} check points, {} observations; "
            "vendor RPC fit error (max of the images) {:.2e} px RMS"
        ).format(len(summary["images"]), summary["n_tie"], summary["n_control"],
                 summary["n_check"], summary["n_observations"],
                 max(summary["rpc_check_rms_px"].values())))
        return {
            self.OUTPUT_FOLDER: out,
            self.IMAGES_CSV: block.files["images_csv"],
            self.N_OBSERVATIONS: block.n_observations,
        }
