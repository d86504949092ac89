"""Generate ``resources/models/egsm_pipeline.model3``: recovery -> adjustment -> regeneration ->
ortho as one Processing model (open it in the model designer, or run it with qgis_process).

Run with the QGIS interpreter: ``.venv/bin/python scripts/make_model.py [out.model3]``.

Model inputs (model parameter names are API, like algorithm parameter names):
    ``images``  block images (raster layers with RPCs) -> egsm:recoversensormodel INPUT
    ``block``   block folder in the exchange format -> egsm:blockadjustment BLOCK (its base
                models come from the recovery's output folder: MODELS_FOLDER)
    ``image``   the image to orthorectify (one of the block's images)
    ``dem``     DEM raster (ellipsoidal heights; see egsm:orthorectify for geoid DEMs)
Model outputs: ``ortho:orthoimage`` plus the stage folders (``recover:recovered_models``,
``adjust:adjusted_models``, ``regen:refined_rpcs``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "resources" / "models" / "egsm_pipeline.model3"


def build_model():
    from qgis.core import (
        QgsApplication,
        QgsProcessing,
        QgsProcessingModelAlgorithm,
        QgsProcessingModelChildAlgorithm,
        QgsProcessingModelChildParameterSource,
        QgsProcessingModelOutput,
        QgsProcessingModelParameter,
        QgsProcessingParameterDefinition,
        QgsProcessingParameterFile,
        QgsProcessingParameterMultipleLayers,
        QgsProcessingParameterRasterLayer,
    )
    from qgis.PyQt.QtCore import QPointF

    m = QgsProcessingModelAlgorithm("EGSM pipeline (recovery, adjustment, RPC, ortho)", "egsm",
                                    "egsm_pipeline")
    m.setHelpContent({"ALG_DESC": (
        "Recovers the EGSM of every block image from its RPCs, runs the EGSM self-calibration "
        "block adjustment, regenerates refined RPCs with correction grids and orthorectifies one "
        "image with them. Inputs: the block images, the block folder (exchange format), the "
        "image to orthorectify and a DEM (ellipsoidal heights).")})

    def param(defn, x, y):
        mp = QgsProcessingModelParameter(defn.name())
        mp.setPosition(QPointF(x, y))
        m.addModelParameter(defn, mp)

    param(QgsProcessingParameterMultipleLayers("images", "Block images (with RPCs)",
                                               QgsProcessing.TypeRaster), 120, 60)
    param(QgsProcessingParameterFile("block", "Block folder (images.csv, observations.csv, "
                                     "points.csv)", behavior=QgsProcessingParameterFile.Folder),
          420, 60)
    param(QgsProcessingParameterRasterLayer("image", "Image to orthorectify"), 720, 60)
    param(QgsProcessingParameterRasterLayer("dem", "DEM (ellipsoidal heights)"), 1000, 60)

    src = QgsProcessingModelChildParameterSource

    def child(cid, alg, desc, x, y, sources, outputs):
        c = QgsProcessingModelChildAlgorithm(alg)
        c.setChildId(cid)
        c.setDescription(desc)
        c.setPosition(QPointF(x, y))
        for name, s in sources.items():
            c.addParameterSources(name, [s])
        # every other mandatory input takes the algorithm's default (shown in the designer)
        alg_def = QgsApplication.processingRegistry().algorithmById(alg)
        for d in alg_def.parameterDefinitions():
            if d.isDestination() or d.name() in sources:
                continue
            if not (d.flags() & QgsProcessingParameterDefinition.FlagOptional):
                c.addParameterSources(d.name(), [src.fromStaticValue(d.defaultValue())])
        outs = {}
        for name, label in outputs.items():
            o = QgsProcessingModelOutput(label, label)
            o.setChildId(cid)
            o.setChildOutputName(name)
            outs[label] = o
        c.setModelOutputs(outs)
        m.addChildAlgorithm(c)

    child("recover", "egsm:recoversensormodel", "Recover EGSM from RPCs", 120, 200,
          {"INPUT": src.fromModelParameter("images")}, {"OUTPUT_FOLDER": "recovered_models"})
    child("adjust", "egsm:blockadjustment", "EGSM self-calibration block adjustment", 420, 320,
          {"BLOCK": src.fromModelParameter("block"),
           "MODELS_FOLDER": src.fromChildOutput("recover", "OUTPUT_FOLDER"),
           "MODEL": src.fromStaticValue(0), "USE_DEM": src.fromStaticValue(True)},
          {"OUTPUT_FOLDER": "adjusted_models"})
    child("regen", "egsm:regeneraterpc", "Regenerate RPCs + correction grids", 720, 440,
          {"INPUT_FOLDER": src.fromChildOutput("adjust", "OUTPUT_FOLDER")},
          {"OUTPUT_FOLDER": "refined_rpcs"})
    child("ortho", "egsm:orthorectify", "Orthorectify", 1000, 560,
          {"INPUT": src.fromModelParameter("image"),
           "REFINED_FOLDER": src.fromChildOutput("regen", "OUTPUT_FOLDER"),
           "DEM": src.fromModelParameter("dem"), "DEM_DATUM": src.fromStaticValue(0)},
          {"OUTPUT": "orthoimage"})
    return m


def main(out: str) -> int:
    from qgis.core import QgsApplication

    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    app = QgsApplication([], False)
    app.initQgis()
    sys.path.insert(0, "/usr/share/qgis/python/plugins")
    from processing.core.Processing import Processing

    Processing.initialize()
    from egsm.processing_provider.provider import EgsmProvider

    provider = EgsmProvider()
    QgsApplication.processingRegistry().addProvider(provider)
    model = build_model()
    ok, errors = model.validate()
    if not ok:
        print("model does not validate:", errors, file=sys.stderr)
        return 1
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    if not model.toFile(out):
        print(f"could not write {out}", file=sys.stderr)
        return 1
    print(f"written {out}")
    QgsApplication.processingRegistry().removeProvider(provider)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else str(DEFAULT_OUT)))
