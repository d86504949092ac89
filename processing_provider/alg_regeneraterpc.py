"""``egsm:regeneraterpc``: refined RPC00B (+ correction grid when needed) from sensor models."""

from __future__ import annotations

import glob
import json
import os

from qgis.core import (
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingOutputFile,
    QgsProcessingOutputNumber,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFile,
    QgsProcessingParameterFolderDestination,
    QgsProcessingParameterMultipleLayers,
    QgsProcessingParameterNumber,
)

from .base import EgsmAlgorithm

#: IMAGE_COPY enum values in the order of the options (core ``image_copy`` argument).
IMAGE_COPIES = (None, "vrt", "tif")


def load_model(path: str):
    """A sensor model from a file: EGSM JSON (block adjustment / recovery) or any RPC source."""
    if path.lower().endswith(".json"):
        try:
            from ..core.egsm.io import load_sensor_model
        except ImportError as exc:  # the EGSM loader is not installed in this build
            raise QgsProcessingException(
                f"{path}: EGSM model JSON files need egsm.core.egsm.io (not available)."
            ) from exc
        return load_sensor_model(path)
    from ..core.rpc.model import RPCModel

    return RPCModel.read(path)


class RegenerateRpcAlgorithm(EgsmAlgorithm):
    """Regenerate refined RPCs (Tao & Hu 2001 terrain-independent fit) and correction grids."""

    INPUT = "INPUT"
    INPUT_FOLDER = "INPUT_FOLDER"
    OUTPUT_FOLDER = "OUTPUT_FOLDER"
    HEIGHT_MIN = "HEIGHT_MIN"
    HEIGHT_MAX = "HEIGHT_MAX"
    GRID_THRESHOLD = "GRID_THRESHOLD"
    GRID_SPACING = "GRID_SPACING"
    WRITE_RPB = "WRITE_RPB"
    IMAGE_COPY = "IMAGE_COPY"
    RPC_FILE = "RPC_FILE"
    GRID_FILE = "GRID_FILE"
    N_MODELS = "N_MODELS"
    N_GRIDS = "N_GRIDS"
    CHECK_RMS_MAX = "CHECK_RMS_MAX"
    FINAL_RMS_MAX = "FINAL_RMS_MAX"

    _name = "regeneraterpc"
    _display_name = "Regenerate refined RPCs and correction grids"
    _group = "RPC"
    _group_id = "rpc"
    _tags = ("rpc", "rfm", "regenerate", "refine", "correction grid", "jitter", "egsm")
    _short_help = (
        "Regenerates an RPC00B model for each input sensor model by the terrain-independent "
        "method (Tao & Hu 2001): a 3-D grid of virtual control points over the image and the "
        "height range, regularised least squares, checked on an independent denser grid. When "
        "the RPC cannot hold the model (attitude jitter, CCD segment steps: its check RMS "
        "exceeds the grid threshold), a correction grid is written too: a 2-band GeoTIFF in "
        "image space (no CRS), true (sample, line) = RPC(ground) + grid(RPC(ground)), band 1 = "
        "sample, band 2 = line correction in pixels, bilinear.\n\n"
        "Inputs: EGSM model JSON files (egsm:blockadjustment, egsm:recoversensormodel) or RPC "
        "files / images with RPCs.\n"
        "Height range (ellipsoidal m): the RPC's validity; empty = the model's own.\n"
        "Output folder: <image_id>_RPC.TXT (GDAL reads it as the RPC of <image_id>.tif in that "
        "folder), <image_id>_grid.tif when needed, optionally <image_id>.RPB and "
        "<image_id>_refined.vrt/.tif (the input image with the refined RPC tags, for plain GDAL "
        "tools). Inputs are never modified.\n"
        "Numeric outputs: number of models and grids, worst RPC-alone check RMS and worst final "
        "(RPC + grid) RMS, pixels."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(QgsProcessingParameterMultipleLayers(
            self.INPUT, self.tr("Sensor models (EGSM JSON) or RPC files / images"),
            QgsProcessing.TypeFile, optional=True))
        self.addParameter(QgsProcessingParameterFile(
            self.INPUT_FOLDER, self.tr("Or a folder of <image_id>_egsm.json models (e.g. the "
                                       "block adjustment's output folder)"),
            behavior=QgsProcessingParameterFile.Folder, optional=True))
        self.addParameter(QgsProcessingParameterFolderDestination(
            self.OUTPUT_FOLDER, self.tr("Output folder")))
        for key, label in ((self.HEIGHT_MIN, "Minimum height (ellipsoidal, m); empty = model's"),
                           (self.HEIGHT_MAX, "Maximum height (ellipsoidal, m); empty = model's")):
            p = QgsProcessingParameterNumber(key, self.tr(label),
                                             type=QgsProcessingParameterNumber.Double,
                                             optional=True)
            self.addParameter(p)
        self.addParameter(QgsProcessingParameterNumber(
            self.GRID_THRESHOLD, self.tr("Correction grid threshold (RPC check RMS, px)"),
            type=QgsProcessingParameterNumber.Double, defaultValue=0.05, minValue=0.0))
        sp = QgsProcessingParameterNumber(
            self.GRID_SPACING, self.tr("Grid spacing (px; 0 = automatic)"),
            type=QgsProcessingParameterNumber.Integer, defaultValue=0, minValue=0)
        sp.setFlags(sp.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(sp)
        rpb = QgsProcessingParameterBoolean(self.WRITE_RPB, self.tr("Also write <image_id>.RPB"),
                                            defaultValue=False)
        rpb.setFlags(rpb.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(rpb)
        self.addParameter(QgsProcessingParameterEnum(
            self.IMAGE_COPY, self.tr("Image with the refined RPC (image inputs)"),
            options=[self.tr("None"), self.tr("VRT referencing the input pixels"),
                     self.tr("GeoTIFF copy")], defaultValue=0))
        self.addOutput(QgsProcessingOutputFile(self.RPC_FILE, self.tr("Refined RPC (first)")))
        self.addOutput(QgsProcessingOutputFile(self.GRID_FILE,
                                               self.tr("Correction grid (first, if any)")))
        self.addOutput(QgsProcessingOutputNumber(self.N_MODELS, self.tr("Number of models")))
        self.addOutput(QgsProcessingOutputNumber(self.N_GRIDS, self.tr("Number of grids")))
        self.addOutput(QgsProcessingOutputNumber(self.CHECK_RMS_MAX,
                                                 self.tr("Worst RPC check RMS (px)")))
        self.addOutput(QgsProcessingOutputNumber(self.FINAL_RMS_MAX,
                                                 self.tr("Worst RPC + grid RMS (px)")))

    def _height_range(self, parameters, context):
        vals = []
        for key in (self.HEIGHT_MIN, self.HEIGHT_MAX):
            v = parameters.get(key)
            vals.append(None if v is None or (isinstance(v, str) and not v.strip())
                        else self.parameterAsDouble(parameters, key, context))
        if vals[0] is None and vals[1] is None:
            return None
        if None in vals:
            raise QgsProcessingException(self.tr("Give both HEIGHT_MIN and HEIGHT_MAX, or none."))
        return (vals[0], vals[1])

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.regen import regenerate_rpc

        paths = [s.split("|", 1)[0] for s in
                 self.parameterAsFileList(parameters, self.INPUT, context) if s]
        folder = self.parameterAsFile(parameters, self.INPUT_FOLDER, context)
        if folder:
            if not os.path.isdir(folder):
                raise QgsProcessingException(self.tr("INPUT_FOLDER {} is not a folder.").format(
                    folder))
            found = sorted(glob.glob(os.path.join(folder, "*_egsm.json")))
            if not found:
                raise QgsProcessingException(self.tr(
                    "INPUT_FOLDER {} holds no <image_id>_egsm.json model; give the output "
                    "folder of egsm:blockadjustment or egsm:recoversensormodel.").format(folder))
            paths += found
        if not paths:
            raise QgsProcessingException(self.tr(
                "No input model given: set INPUT (files) or INPUT_FOLDER."))
        for p in paths:
            if not os.path.exists(p):
                raise QgsProcessingException(self.tr("Input file not found: {} (INPUT)").format(p))
        out = self.parameterAsFileOutput(parameters, self.OUTPUT_FOLDER, context)
        if not out:
            raise QgsProcessingException(self.tr("No output folder given (OUTPUT_FOLDER)."))
        hr = self._height_range(parameters, context)
        threshold = self.parameterAsDouble(parameters, self.GRID_THRESHOLD, context)
        spacing = self.parameterAsInt(parameters, self.GRID_SPACING, context) or None
        rpb = self.parameterAsBool(parameters, self.WRITE_RPB, context)
        copy = IMAGE_COPIES[self.parameterAsEnum(parameters, self.IMAGE_COPY, context)]
        fb = self.core_feedback(feedback)
        from ..core.regen.regenerate import model_image_id

        models = [self.run_core(load_model, p) for p in paths]
        ids = [self.run_core(model_image_id, m, None) for m in models]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise QgsProcessingException(self.tr(
                "Several inputs have the image id {}: their files would overwrite each other "
                "in {}; run them into different folders.").format(", ".join(dup), out))
        results = []
        for k, (path, model) in enumerate(zip(paths, models, strict=True)):
            if feedback.isCanceled():
                raise QgsProcessingException("Cancelled")
            is_image = copy is not None and not path.lower().endswith((".json", ".txt", ".rpb",
                                                                        ".xml"))
            res = self.run_core(
                regenerate_rpc, model, out, height_range=hr, grid_threshold_px=threshold,
                grid_spacing=spacing, write_rpb=rpb, image_path=path if is_image else None,
                image_copy=copy if is_image else None,
                feedback=fb.scaled(100 * k / len(paths), 100 * (k + 1) / len(paths)),
            )
            feedback.pushInfo(f"{res.image_id}: {res.reason}")
            results.append(res)
        grids = [r.grid_path for r in results if r.grid_path]
        # a machine-readable summary beside the files (reports and models read it)
        from ..core.fileio import atomic_write_text

        atomic_write_text(os.path.join(out, "regeneration.json"),
                          json.dumps([r.to_dict() for r in results], indent=1, default=str))
        return {
            self.OUTPUT_FOLDER: out,
            self.RPC_FILE: results[0].rpc_path,
            self.GRID_FILE: grids[0] if grids else None,
            self.N_MODELS: len(results),
            self.N_GRIDS: len(grids),
            self.CHECK_RMS_MAX: max(r.check_rms_px for r in results),
            self.FINAL_RMS_MAX: max(r.final_rms_px for r in results),
        }
