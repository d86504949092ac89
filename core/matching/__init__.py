"""Automatic tie-point extraction: RPC-guided multi-level pyramid matching (paper Section V).

Entry point: :func:`extract_tie_points` (``block_or_images, out_dir=None, *, dem=None,
dem_datum="ellipsoid", pairs=None, grid_cells=None, window=None, search_px=None,
min_correlation=None, levels=None, feedback=None, options=None) -> TiePointResult``.

Modules: :mod:`.images` (inputs), :mod:`.pairs` (overlap, view geometry), :mod:`.features`
(pyramid, Foerstner points), :mod:`.correlate` (NCC, least-squares matching), :mod:`.tracks`
(triangulation, bias compensation, robust filter), :mod:`.extract` (pipeline and outputs).
"""

from .extract import MatchOptions, TieObservations, TiePointResult, TieTracks, extract_tie_points

__all__ = ["MatchOptions", "TieObservations", "TiePointResult", "TieTracks", "extract_tie_points"]
