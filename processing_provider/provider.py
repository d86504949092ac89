"""The ``egsm`` Processing provider."""

from __future__ import annotations

from qgis.core import QgsProcessingProvider
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

from ..egsm_plugin import ICON_PATH, plugin_version
from .alg_blockadjustment import BlockAdjustmentAlgorithm
from .alg_buildproject import BuildProjectAlgorithm
from .alg_correctimagepoints import CorrectImagePointsAlgorithm
from .alg_extracttiepoints import ExtractTiePointsAlgorithm
from .alg_orthorectify import OrthorectifyAlgorithm
from .alg_recoversensormodel import RecoverSensorModelAlgorithm
from .alg_regeneraterpc import RegenerateRpcAlgorithm
from .alg_rpcfootprint import RpcFootprintAlgorithm
from .alg_simulateblock import SimulateBlockAlgorithm

#: Every algorithm class of the provider (each file ``alg_*.py`` adds its class here).
ALGORITHMS = (RpcFootprintAlgorithm, SimulateBlockAlgorithm, BuildProjectAlgorithm,
              BlockAdjustmentAlgorithm, RecoverSensorModelAlgorithm, RegenerateRpcAlgorithm,
              OrthorectifyAlgorithm, CorrectImagePointsAlgorithm, ExtractTiePointsAlgorithm)


class EgsmProvider(QgsProcessingProvider):
    """Provider id ``egsm``: stable forever (stored in models and ``qgis_process`` ids)."""

    PROVIDER_ID = "egsm"

    def id(self) -> str:
        return self.PROVIDER_ID

    def name(self) -> str:
        return QCoreApplication.translate("EgsmProvider", "EGSM")

    def longName(self) -> str:  # noqa: N802
        return QCoreApplication.translate(
            "EgsmProvider", "EGSM equivalent sensor model tools {}"
        ).format(plugin_version())

    def versionInfo(self) -> str:  # noqa: N802
        return plugin_version()

    def icon(self) -> QIcon:
        return QIcon(str(ICON_PATH))

    def svgIconPath(self) -> str:  # noqa: N802
        return str(ICON_PATH)

    def loadAlgorithms(self) -> None:  # noqa: N802
        for alg_class in ALGORITHMS:
            self.addAlgorithm(alg_class())
