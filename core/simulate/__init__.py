"""Rigorous push-broom simulator: synthetic blocks with known truth (the demo data, the oracle).

Entry points:

- :func:`simulate_block` (``scenario, out_dir=None, *, seed=0, noise_px=0.3, outlier_fraction=0.0,
  n_tie=None, n_gcp=None, n_check=None, gcp_sigma_m=(0.1, 0.1), render=None, geoid_dem=False,
  rpc_grid=(21, 21, 7), feedback=None, **scenario_params) -> SimulatedBlock``;
- :func:`load_truth` (``block_dir -> SimulatedBlock``);
- :func:`build_scenario` / :data:`SCENARIOS` / :data:`SCENARIO_DEFAULTS`;
- the physics: :class:`PushbroomModel` (:mod:`.sensor`), :mod:`.orbit`, :mod:`.attitude`,
  :mod:`.camera`, :mod:`.terrain`, :mod:`.render`, :mod:`.vendor`.

Conventions: see :mod:`.sensor` (collinearity, line time), :mod:`.attitude` (frames, rotation
order), :mod:`.camera` (CCD segments), :mod:`.orbit` (ECI/ECEF), :mod:`.block` (exchange format).
"""

from .block import simulate_block, write_block
from .scenarios import SCENARIO_DEFAULTS, SCENARIO_TITLES, SCENARIOS, Scenario, build_scenario
from .sensor import PushbroomModel
from .truth import Observations, Points, SimulatedBlock, load_truth

__all__ = [
    "SCENARIOS", "SCENARIO_DEFAULTS", "SCENARIO_TITLES", "Observations", "Points",
    "PushbroomModel", "Scenario", "SimulatedBlock", "build_scenario", "load_truth",
    "simulate_block", "write_block",
]
