"""Block adjustment: EGSM self-calibration (seed Section V) and the RFM affine baseline.

Facade: :func:`adjust_block` (``block`` = a block folder in the exchange format, a
:class:`~.block.Block` or a :class:`~egsm.core.simulate.SimulatedBlock`)
-> :class:`AdjustmentResult`.
"""

from __future__ import annotations

from . import block
from .block import Block, BlockImage, read_block, read_point_layer, read_qgis_points
from .core import AdjustmentResult, adjust_block
from .layers import write_result_layers
from .sweep import SweepResult, gcp_sweep

__all__ = ["adjust_block", "AdjustmentResult", "Block", "BlockImage", "read_block",
           "read_point_layer", "read_qgis_points", "write_result_layers"]
read_observation_layer = block.read_observation_layer
__all__ += ["gcp_sweep", "SweepResult", "read_observation_layer"]
