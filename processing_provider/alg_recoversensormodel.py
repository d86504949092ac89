"""``egsm:recoversensormodel``: equivalent push-broom sensor models (EGSM) recovered from RPCs."""

from __future__ import annotations

import math
import os

from qgis.core import (
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingOutputFile,
    QgsProcessingOutputNumber,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFileDestination,
    QgsProcessingParameterFolderDestination,
    QgsProcessingParameterMultipleLayers,
    QgsProcessingParameterNumber,
)

from .base import EgsmAlgorithm

#: CCD_DISTORTION enum values (core option), in the order of the enum options.
CCD_OPTIONS = ("auto", True, False)


class RecoverSensorModelAlgorithm(EgsmAlgorithm):
    """One EGSM JSON per input image / RPC file, an HTML report and Table III figures."""

    INPUT = "INPUT"
    ORBIT_ORDER = "ORBIT_ORDER"
    ATTITUDE_ORDER = "ATTITUDE_ORDER"
    CCD_DISTORTION = "CCD_DISTORTION"
    LINE_DELAY = "LINE_DELAY"
    EVALUATE = "EVALUATE"
    OUTPUT_FOLDER = "OUTPUT_FOLDER"
    REPORT = "REPORT"
    N_MODELS = "N_MODELS"
    RMSE_LINE_MAX = "RMSE_LINE_MAX"
    RMSE_SAMPLE_MAX = "RMSE_SAMPLE_MAX"
    RMSE_LINE_MEDIAN = "RMSE_LINE_MEDIAN"
    RMSE_SAMPLE_MEDIAN = "RMSE_SAMPLE_MEDIAN"

    _name = "recoversensormodel"
    _display_name = "Recover sensor model (EGSM) from RPCs"
    _group = "Sensor models"
    _group_id = "sensormodels"
    _tags = ("rpc", "egsm", "sensor model", "push-broom", "physical model", "orbit", "attitude",
             "focal length", "recovery")
    _short_help = (
        "Recovers, from the RPCs alone, an equivalent geometric sensor model (EGSM) of each "
        "level-1 push-broom image: focal length and principal point (pixels), the orbit of "
        "the projection centres (Chebyshev polynomial, ECEF metres) and the attitude "
        "(Chebyshev roll/pitch/yaw), following Cao et al. (JSTARS 2021) Section IV with a joint "
        "least-squares refinement.\n\n"
        "Input: images with RPC metadata or standalone RPC files (several at once). Each input "
        "is first checked for self-consistency (lines of sight of a scan line must meet, rays "
        "must be straight): frame cameras (SkySat/PlanetScope frames) and map-projected "
        "products are refused (listed in the report), inconsistent RPCs are recovered with a "
        "warning.\n"
        "Orbit / attitude order: Chebyshev orders (attitude 0 = automatic).\n"
        "CCD distortion: estimate a quadratic bending of the CCD line (curved scan lines).\n"
        "Line delay: estimate a per-detector line delay (the detectors of one image row are "
        "acquired at slightly different times: staggered CCDs, or an RPC refined by an "
        "image-space affine correction, whose rows' lines of sight do not meet). Automatic: "
        "tried when the rows' rays miss by more than 1 m, kept when significant.\n"
        "Evaluate: the paper's Table III protocol (101 x 101 points x 3 heights: RMSE, min, max "
        "of line and sample differences EGSM - RPC, pixels).\n"
        "Outputs: <image_id>_egsm.json per image in the output folder (layout egsm-model/1), "
        "an HTML report (Table III table, diagnostics, residual maps, recovered orbit and "
        "attitude curves), the number of models and the worst / median RMSE (px)."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(QgsProcessingParameterMultipleLayers(
            self.INPUT, self.tr("Images or RPC files"), QgsProcessing.TypeFile))
        self.addParameter(QgsProcessingParameterNumber(
            self.ORBIT_ORDER, self.tr("Orbit polynomial order"),
            type=QgsProcessingParameterNumber.Integer, defaultValue=4, minValue=1, maxValue=9))
        att = QgsProcessingParameterNumber(
            self.ATTITUDE_ORDER, self.tr("Attitude polynomial order (0 = automatic)"),
            type=QgsProcessingParameterNumber.Integer, defaultValue=0, minValue=0, maxValue=12)
        att.setFlags(att.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(att)
        ccd = QgsProcessingParameterEnum(
            self.CCD_DISTORTION, self.tr("CCD distortion (curved scan lines)"),
            options=[self.tr("Automatic"), self.tr("Estimate"), self.tr("None")], defaultValue=0)
        ccd.setFlags(ccd.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(ccd)
        delay = QgsProcessingParameterEnum(
            self.LINE_DELAY, self.tr("Per-detector line delay"),
            options=[self.tr("Automatic"), self.tr("Estimate"), self.tr("None")], defaultValue=0)
        delay.setFlags(delay.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(delay)
        self.addParameter(QgsProcessingParameterBoolean(
            self.EVALUATE, self.tr("Evaluate (Table III protocol)"), defaultValue=True))
        self.addParameter(QgsProcessingParameterFolderDestination(
            self.OUTPUT_FOLDER, self.tr("Output folder (EGSM JSON files)")))
        self.addParameter(QgsProcessingParameterFileDestination(
            self.REPORT, self.tr("HTML report"), self.tr("HTML files (*.html)"), optional=True,
            createByDefault=True))
        self.addOutput(QgsProcessingOutputNumber(self.N_MODELS, self.tr("Number of models")))
        self.addOutput(QgsProcessingOutputNumber(self.RMSE_LINE_MAX,
                                                 self.tr("Worst RMSE line (px)")))
        self.addOutput(QgsProcessingOutputNumber(self.RMSE_SAMPLE_MAX,
                                                 self.tr("Worst RMSE sample (px)")))
        self.addOutput(QgsProcessingOutputNumber(self.RMSE_LINE_MEDIAN,
                                                 self.tr("Median RMSE line (px)")))
        self.addOutput(QgsProcessingOutputNumber(self.RMSE_SAMPLE_MEDIAN,
                                                 self.tr("Median RMSE sample (px)")))
        self.addOutput(QgsProcessingOutputFile("REPORT_FILE", self.tr("Report file")))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.egsm.recover import recover_files

        sources = [s.split("|", 1)[0]
                   for s in self.parameterAsFileList(parameters, self.INPUT, context) if s]
        if not sources:
            raise QgsProcessingException(self.tr("No input image or RPC file given (INPUT)."))
        for path in sources:
            if not os.path.exists(path):
                raise QgsProcessingException(self.tr("Input file not found: {} (INPUT)").format(
                    path))
        out = self.parameterAsFileOutput(parameters, self.OUTPUT_FOLDER, context)
        if not out:
            raise QgsProcessingException(self.tr("No output folder given (OUTPUT_FOLDER)."))
        try:
            os.makedirs(out, exist_ok=True)
        except OSError as exc:
            raise QgsProcessingException(
                self.tr("Cannot create the output folder {}: {}").format(out, exc)) from exc
        report = self.parameterAsFileOutput(parameters, self.REPORT, context) or None
        att = self.parameterAsInt(parameters, self.ATTITUDE_ORDER, context)
        ccd = CCD_OPTIONS[self.parameterAsEnum(parameters, self.CCD_DISTORTION, context)]
        delay = CCD_OPTIONS[self.parameterAsEnum(parameters, self.LINE_DELAY, context)]
        feedback.pushInfo(self.tr("Recovering the EGSM of {} input(s) into {}").format(
            len(sources), out))
        res = self.run_core(
            recover_files, sources, out, report_path=report,
            evaluate=self.parameterAsBool(parameters, self.EVALUATE, context),
            orbit_order=self.parameterAsInt(parameters, self.ORBIT_ORDER, context),
            attitude_order=att or None, ccd_distortion=ccd, line_delay=delay,
            feedback=self.core_feedback(feedback),
        )

        def num(v):
            return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)

        return {
            self.OUTPUT_FOLDER: out,
            self.REPORT: report,
            "REPORT_FILE": report,
            self.N_MODELS: res["n_models"],
            self.RMSE_LINE_MAX: num(res["rmse_line_max"]),
            self.RMSE_SAMPLE_MAX: num(res["rmse_sample_max"]),
            self.RMSE_LINE_MEDIAN: num(res["rmse_line_median"]),
            self.RMSE_SAMPLE_MEDIAN: num(res["rmse_sample_median"]),
        }
