"""Automatic tie-point extraction: RPC-guided multilevel pyramid matching (paper Sec. V, Fig. 6).

Pipeline (:func:`extract_tie_points`)
    1. Images and RPCs (:mod:`.images`), pairs from footprint overlap and view geometry
       (:mod:`.pairs`).
    2. Per image: grey values (band mean) smoothed by a Gaussian of ``smooth_sigma`` px (an
       anti-aliasing step: point-sampled or sharpened images otherwise bias sub-pixel matching at
       step edges), the 2 x 2 mean pyramid and the cubic-spline coefficients (:mod:`.features`,
       :mod:`.correlate`).
    3. Per reference image, in input order: one Foerstner point per grid cell (cells already
       holding an observation of an earlier track are skipped, so a ground feature becomes one
       multi-view track, not several). Each point is localized through the RPC on the DEM (or at
       the mean height) and projected into every partner image: the predicted position and the
       local affine between the views (from the RPCs at that height). The search radius
       ``search_px`` only has to cover the RPC error (and, without a DEM, the relief parallax).
    4. Coarse-to-fine NCC from the pyramid level where the radius is a few pixels, then
       least-squares matching at full resolution (:func:`.correlate.match_points`).
    5. Forward/backward consistency: the matched target point is matched back into the reference
       from its own RPC prediction (an independent search); it must land within ``max_fb_px``.
       The LSM correlation must reach ``min_correlation`` and its standard deviation stay below
       ``max_sigma_px``.
    6. Tracks (the reference point and all its matches) are triangulated with the RPCs and a
       per-image affine bias compensation, and mismatches removed by the robust local-consistency
       filter of :mod:`.tracks`.

Outputs (``out_dir``; inputs are never modified)
    ``observations.csv`` (exchange format: ``point_id,image_id,sample,line,sigma``, tie points
    only, ``sigma`` = the LSM standard deviation floored at :data:`MIN_SIGMA_PX`),
    ``images.csv`` when the folder has none (paths relative to ``out_dir``), ``tie_points.gpkg``
    (point layer ``tie_points``, EPSG:4326, fields ``point_id, n_views, score, residual_px,
    height_m, images``) and ``tie_points.json`` (effective options, pairs, statistics, bias
    corrections).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from osgeo import ogr
from scipy import ndimage
from scipy.spatial import cKDTree

from ..errors import InputError
from ..feedback import Feedback, ensure_feedback
from ..fileio import atomic_gpkg_layer, atomic_write_text, jsonable
from .correlate import match_points, spline_coefficients
from .features import InterestPoints, build_pyramid, interest_points
from .images import ImageEntry, load_images, read_pixels
from .pairs import select_pairs
from .tracks import solve_tracks, track_rms, triangulate

_log = logging.getLogger(__name__)

__all__ = ["MatchOptions", "TieObservations", "TiePointResult", "TieTracks", "extract_tie_points"]

#: Floor of the a priori sigma written for a tie observation (px). The LSM's formal precision
#: ignores interpolation, aliasing and non-affine relief inside the window: on the simulator's
#: rendered pair it is 3-4x below the true error (median 0.03 px against 0.04 px RMS on
#: textured ground and ~0.15 px at aliased edges); 0.1 px is the measured overall error there.
MIN_SIGMA_PX = 0.1

#: File names written into ``out_dir``.
OBSERVATIONS_CSV = "observations.csv"
IMAGES_CSV = "images.csv"
TIE_POINTS_GPKG = "tie_points.gpkg"
TIE_POINTS_JSON = "tie_points.json"
#: Layer name inside the GeoPackage.
TIE_LAYER = "tie_points"


#: Automatic pyramid depth: the coarsest level searches at most this radius (level px). Coarser
#: levels than needed lose the fine texture that keeps the NCC peak distinct (measured on the
#: rendered pair: 12 px keeps ~10 % more points in smooth areas than 6 px, for ~30 % more time).
TOP_SEARCH_PX = 12.0


@dataclass(frozen=True)
class MatchOptions:
    """Options of :func:`extract_tie_points` (pixels are full-resolution image pixels).

    Attributes:
        grid_cells: interest-point grid cells along the longer image side (one point per cell).
        window: matching window size, px (odd, >= 7), at every pyramid level and for LSM.
        search_px: search radius around the RPC prediction, px: the RPC error plus, without a
            DEM, the parallax of the relief (height range x base-to-height ratio / GSD).
        min_correlation: minimum LSM correlation coefficient (0..1).
        levels: pyramid levels above full resolution; ``None`` = the smallest number at which
            the search radius is at most :data:`TOP_SEARCH_PX` level pixels (and the image
            still >= 3 windows).
        coarse_correlation: minimum NCC on the pyramid levels.
        min_contrast: minimum grey-value standard deviation over a window (grey values).
        smooth_sigma: Gaussian pre-smoothing of both images, px (0 = none).
        min_overlap: minimum footprint overlap of a pair (fraction of the smaller footprint).
        max_convergence_deg: maximum convergence angle of the two lines of sight of a pair.
        max_fb_px: forward/backward consistency limit, px.
        max_sigma_px: maximum LSM standard deviation of a matched position, px.
        k_sigma: local-consistency filter threshold in robust standard deviations.
        min_filter_px: the filter threshold is never below this, px.
        max_residual_px: absolute triangulation residual limit after bias compensation, px.
        compensate_bias: solve a per-image affine bias in the triangulation (RFM affine model).
    """

    grid_cells: int = 32
    window: int = 21
    search_px: float = 40.0
    min_correlation: float = 0.8
    levels: int | None = None
    coarse_correlation: float = 0.5
    min_contrast: float = 1.0
    smooth_sigma: float = 0.7
    min_overlap: float = 0.05
    max_convergence_deg: float = 45.0
    max_fb_px: float = 0.3
    max_sigma_px: float = 0.3
    k_sigma: float = 4.0
    min_filter_px: float = 0.5
    max_residual_px: float = 5.0
    compensate_bias: bool = True

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> None:
            raise InputError(f"option {name}={getattr(self, name)!r}: {why}.")

        if not (isinstance(self.grid_cells, (int, np.integer)) and 1 <= self.grid_cells <= 1000):
            bad("grid_cells", "must be an integer in 1..1000")
        if not (isinstance(self.window, (int, np.integer)) and self.window >= 7
                and self.window % 2 == 1 and self.window <= 101):
            bad("window", "must be an odd integer in 7..101")
        if not (math.isfinite(self.search_px) and 1.0 <= self.search_px <= 2000.0):
            bad("search_px", "must be within 1..2000 px")
        for name in ("min_correlation", "coarse_correlation"):
            if not (0.0 <= getattr(self, name) < 1.0):
                bad(name, "must be within [0, 1)")
        if self.levels is not None and not (isinstance(self.levels, (int, np.integer))
                                            and 0 <= self.levels <= 10):
            bad("levels", "must be None (automatic) or an integer in 0..10")
        if not (0.0 <= self.smooth_sigma <= 5.0):
            bad("smooth_sigma", "must be within 0..5 px")
        if not (0.0 <= self.min_overlap <= 1.0):
            bad("min_overlap", "must be within 0..1")
        if not (0.0 < self.max_convergence_deg <= 180.0):
            bad("max_convergence_deg", "must be within (0, 180]")
        for name in ("max_fb_px", "max_sigma_px", "k_sigma", "min_filter_px", "max_residual_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                bad(name, "must be a positive number")
        if self.min_contrast < 0:
            bad("min_contrast", "must be >= 0")

    def pyramid_levels(self, min_side: int) -> int:
        """Levels used for images whose smaller side is ``min_side`` px."""
        if self.levels is not None:
            lv = int(self.levels)
        else:
            lv = (max(0, math.ceil(math.log2(self.search_px / TOP_SEARCH_PX)))
                  if self.search_px > TOP_SEARCH_PX else 0)
        while lv > 0 and min_side / 2**lv < 3 * self.window:
            lv -= 1
        return lv


@dataclass(frozen=True)
class TieObservations:
    """One row per (tie point, image): ids, GDAL pixel coordinates, a priori sigma (px) and the
    triangulation residual ``RPC(X) - (o + bias(o))`` after the affine bias compensation (px)."""

    point_id: np.ndarray
    image_id: np.ndarray
    sample: np.ndarray
    line: np.ndarray
    sigma: np.ndarray
    residual_sample: np.ndarray
    residual_line: np.ndarray

    def __len__(self) -> int:
        return int(self.point_id.size)


@dataclass(frozen=True)
class TieTracks:
    """One row per tie point: id, number of views, correlation score (mean LSM correlation of
    its matches), RMS triangulation residual (px, after bias compensation), ground point (WGS84
    deg, ellipsoidal m) and the ids of the images it is seen in (``;``-separated)."""

    point_id: np.ndarray
    n_views: np.ndarray
    correlation: np.ndarray
    residual_px: np.ndarray
    lon: np.ndarray
    lat: np.ndarray
    h: np.ndarray
    images: np.ndarray

    def __len__(self) -> int:
        return int(self.point_id.size)


@dataclass(frozen=True)
class TiePointResult:
    """Result of :func:`extract_tie_points`.

    ``observations`` / ``tracks``: see :class:`TieObservations`, :class:`TieTracks`;
    ``image_ids``, ``image_paths``: the images (input order); ``pairs``: (id_a, id_b, overlap
    fraction, convergence deg) matched; ``bias``: per image id the 2 x 3 affine correction
    (rows sample, line: c0, c1, c2 px; see :mod:`.tracks`); ``stats``: counts per stage;
    ``options``: the effective :class:`MatchOptions`; ``files``: written files (name -> path);
    ``timings``: seconds per stage.
    """

    observations: TieObservations
    tracks: TieTracks
    image_ids: tuple[str, ...]
    image_paths: tuple[str, ...]
    pairs: tuple[tuple[str, str, float, float], ...]
    bias: dict[str, list[list[float]]]
    stats: dict[str, Any]
    options: MatchOptions
    out_dir: str | None = None
    files: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def n_points(self) -> int:
        """Number of tie points (tracks)."""
        return len(self.tracks)

    @property
    def median_score(self) -> float:
        """Median correlation score of the tie points (NaN without points)."""
        c = self.tracks.correlation
        return float(np.median(c)) if c.size else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (no per-point arrays)."""
        return {
            "n_points": self.n_points,
            "n_observations": len(self.observations),
            "median_score": self.median_score,
            "images": list(self.image_ids),
            "image_paths": list(self.image_paths),
            "pairs": [{"a": a, "b": b, "overlap": o, "convergence_deg": c}
                      for a, b, o, c in self.pairs],
            "bias_px": self.bias,
            "stats": self.stats,
            "options": asdict(self.options),
            "timings_s": self.timings,
            "files": self.files,
        }


# ------------------------------------------------------------------------------------------------
# per-image preparation and RPC prediction
# ------------------------------------------------------------------------------------------------
@dataclass
class _Prepared:
    pyramid: list[np.ndarray]
    coeffs: np.ndarray
    valid: np.ndarray | None


def _prepare(entry: ImageEntry, levels: int, sigma: float) -> _Prepared:
    img, valid = read_pixels(entry)
    if sigma > 0:
        img = ndimage.gaussian_filter(img, sigma, mode="nearest")
    return _Prepared(build_pyramid(img, levels), spline_coefficients(img), valid)


class SeedHeights:
    """A height source interpolated from matched points (the matcher's own coarse DEM).

    Inverse-distance weighting (power 2) of the ``k`` nearest points in a local metric frame
    (equirectangular at the mean latitude: distances of a few km need no better); ellipsoidal
    metres. Used for the prediction when no DEM is given.
    """

    def __init__(self, lon: np.ndarray, lat: np.ndarray, h: np.ndarray, k: int = 6) -> None:
        ok = np.isfinite(lon) & np.isfinite(lat) & np.isfinite(h)
        self.lon, self.lat, self.h = lon[ok], lat[ok], h[ok]
        self.k = int(k)
        self._lat0 = float(np.mean(self.lat)) if self.lat.size else 0.0
        self._tree = cKDTree(np.column_stack(self._xy(self.lon, self.lat))) if self.h.size \
            else None

    def _xy(self, lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (np.asarray(lon) * (111_320.0 * math.cos(math.radians(self._lat0))),
                np.asarray(lat) * 110_574.0)

    def __len__(self) -> int:
        return int(self.h.size)

    def merged(self, lon: np.ndarray, lat: np.ndarray, h: np.ndarray) -> SeedHeights:
        """A new source with these points added."""
        return SeedHeights(np.r_[self.lon, lon], np.r_[self.lat, lat], np.r_[self.h, h], self.k)

    def heights(self, lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
        """IDW heights (m) at lon/lat (deg); NaN without points or for NaN input."""
        lon_a, lat_a = np.broadcast_arrays(np.asarray(lon, float), np.asarray(lat, float))
        out = np.full(lon_a.shape, np.nan)
        fin = np.isfinite(lon_a) & np.isfinite(lat_a)
        if self._tree is None or not fin.any():
            return out
        k = min(self.k, self.h.size)
        x, y = self._xy(lon_a[fin], lat_a[fin])
        d, i = self._tree.query(np.column_stack([x, y]), k=k)
        d = np.asarray(d, float).reshape(x.size, k)
        i = np.asarray(i).reshape(x.size, k)
        w = 1.0 / np.maximum(d, 1e-3) ** 2
        out[fin] = (w * self.h[i]).sum(axis=1) / w.sum(axis=1)
        return out


class _Ground:
    """Ground points of image points: on the height source where it answers, else at the mean
    height."""

    def __init__(self, surface: Any, h_mean: float) -> None:
        self.surface = surface
        self.h_mean = float(h_mean)

    def localize(self, model, s: np.ndarray, l: np.ndarray):  # noqa: E741
        h = np.full(s.shape, self.h_mean)
        if self.surface is not None and (not isinstance(self.surface, SeedHeights)
                                         or len(self.surface)):
            r = model.localize_full(s, l, self.surface)
            ok = r.converged & np.isfinite(r.h)
            h = np.where(ok, r.h, h)
        r = model.localize_full(s, l, h)
        return r.lon, r.lat, h, r.converged


def _transfer(src: ImageEntry, dst: ImageEntry, s: np.ndarray, l: np.ndarray,  # noqa: E741
              h: np.ndarray):
    """``src`` points at heights ``h`` seen in ``dst``: (ts, tl, affine (n, 2, 2)).

    The affine is the derivative of the transfer at constant height (one source pixel along
    the sample and the line axis), from the two RPCs.
    """
    r0 = src.model.localize_full(np.r_[s, s + 1.0, s], np.r_[l, l, l + 1.0], np.r_[h, h, h])
    ps, pl = dst.model.project(r0.lon, r0.lat, np.r_[h, h, h])
    n = s.size
    ts, tl = ps[:n], pl[:n]
    a = np.empty((n, 2, 2))
    a[:, 0, 0], a[:, 0, 1] = ps[n:2 * n] - ts, ps[2 * n:] - ts
    a[:, 1, 0], a[:, 1, 1] = pl[n:2 * n] - tl, pl[2 * n:] - tl
    bad = ~r0.converged.reshape(3, n).all(axis=0) | ~np.all(np.isfinite(a.reshape(-1, 4)),
                                                             axis=1) | ~np.isfinite(ts + tl)
    return np.where(bad, np.nan, ts), np.where(bad, np.nan, tl), a


def _inside(entry: ImageEntry, s: np.ndarray, l: np.ndarray, margin: float) -> np.ndarray:  # noqa: E741
    with np.errstate(invalid="ignore"):
        return ((s >= margin) & (s <= entry.width - margin) & (l >= margin)
                & (l <= entry.height - margin))


@dataclass
class _PairMatch:
    """Matches of reference points into one target: point indices and target coordinates."""

    k: np.ndarray
    s: np.ndarray
    l: np.ndarray  # noqa: E741
    corr: np.ndarray
    sigma: np.ndarray


def _match_pair(ei: ImageEntry, pi: _Prepared, ej: ImageEntry, pj: _Prepared,
                ps: np.ndarray, pl: np.ndarray, hs: np.ndarray, opts: MatchOptions,
                n_levels: int, ground: _Ground, stats: dict[str, Any] | None,
                heights: np.ndarray | None = None) -> _PairMatch:
    """Forward match of points (ps, pl) of ``ei`` (at heights ``hs``) into ``ej``, then the
    independent backward match and the consistency / precision checks.

    ``heights`` (K,): instead of one height per point, search around the K positions of the
    points at these heights (the epipolar curve; used for the seeds). The backward match then
    searches the same heights.
    """
    margin = opts.window // 2 + 2
    n = ps.size
    if heights is None:
        ts, tl, a = _transfer(ei, ej, ps, pl, hs)
        cs, cl, ca = ts, tl, a
    else:
        kk = heights.size
        rep = np.repeat(heights[None, :], n, axis=0).ravel()
        ts, tl, a = _transfer(ei, ej, np.repeat(ps, kk), np.repeat(pl, kk), rep)
        cs, cl, ca = ts.reshape(n, kk), tl.reshape(n, kk), a.reshape(n, kk, 2, 2)
        with np.errstate(invalid="ignore"):
            cs = np.where(_inside(ej, cs, cl, 0.0), cs, np.nan)
    ins = _inside(ej, cs, cl, margin) if cs.ndim == 1 else np.isfinite(cs).any(axis=1)
    k_in = np.flatnonzero(ins)
    empty = _PairMatch(np.zeros(0, int), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    if stats is not None:
        stats["predicted_inside"] += int(k_in.size)
    if k_in.size == 0:
        return empty
    common = dict(window=opts.window, search_px=opts.search_px, levels=n_levels,
                  min_correlation=opts.min_correlation,
                  coarse_correlation=opts.coarse_correlation)
    fwd = match_points(pi.pyramid, pi.coeffs, pj.pyramid, pj.coeffs, ps[k_in], pl[k_in],
                       cs[k_in], cl[k_in], ca[k_in], **common)
    if stats is not None:
        for name, code in (("outside", 1), ("ncc", 2), ("lsm", 3), ("correlation", 4)):
            stats["forward_stage"][name] += int(np.count_nonzero(fwd.stage == code))
    kf = np.flatnonzero(fwd.ok)
    if stats is not None:
        stats["matched_forward"] += int(kf.size)
    if kf.size == 0:
        return empty
    # backward: an independent search from the RPC prediction of each target point
    fs, fl = fwd.s[kf], fwd.l[kf]
    if heights is None:
        _, _, hb, _ = ground.localize(ej.model, fs, fl)
        bs, bl, ba = _transfer(ej, ei, fs, fl, hb)
    else:
        m = kf.size
        kk = heights.size
        rep = np.repeat(heights[None, :], m, axis=0).ravel()
        bs, bl, ba = _transfer(ej, ei, np.repeat(fs, kk), np.repeat(fl, kk), rep)
        bs, bl, ba = bs.reshape(m, kk), bl.reshape(m, kk), ba.reshape(m, kk, 2, 2)
        with np.errstate(invalid="ignore"):
            bs = np.where(_inside(ei, bs, bl, 0.0), bs, np.nan)
    okb = _inside(ei, bs, bl, margin) if bs.ndim == 1 else np.isfinite(bs).any(axis=1)
    good = np.zeros(kf.size, bool)
    kb = np.flatnonzero(okb)
    if kb.size:
        bwd = match_points(pj.pyramid, pj.coeffs, pi.pyramid, pi.coeffs, fs[kb], fl[kb],
                           bs[kb], bl[kb], ba[kb], **common)
        d = np.hypot(bwd.s - ps[k_in][kf][kb], bwd.l - pl[k_in][kf][kb])
        good[kb] = bwd.ok & (d <= opts.max_fb_px)
    sig_ok = fwd.sigma[kf] <= opts.max_sigma_px
    if stats is not None:
        stats["failed_fb"] += int(np.count_nonzero(~good))
        stats["failed_sigma"] += int(np.count_nonzero(good & ~sig_ok))
    good &= sig_ok
    sel = kf[good]
    if stats is not None:
        stats["matched"] += int(sel.size)
    return _PairMatch(k_in[sel], fwd.s[sel], fwd.l[sel], fwd.correlation[sel], fwd.sigma[sel])


#: Seed points per reference image (a macro grid of this many cells per side, strongest each).
SEED_GRID = 8
#: Plausible ellipsoidal heights on Earth (m): the seed search never leaves this range.
EARTH_HEIGHTS = (-500.0, 9000.0)


def _seed_points(ei: ImageEntry, ej: ImageEntry, pi: _Prepared, pj: _Prepared,
                 ip: InterestPoints, opts: MatchOptions, n_levels: int, ground: _Ground
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground points (lon, lat, h) of a few strong points matched along the epipolar curves.

    The strongest interest point of each of ``SEED_GRID^2`` macro cells is searched in ``ej``
    around its positions for heights spanning the RPC height box of ``ei`` (clipped to
    :data:`EARTH_HEIGHTS`), spaced so that the coarsest-level search areas overlap; matches pass
    the same checks as all others and are triangulated by the two RPCs. Heights that disagree
    with their neighbours (more than max(5 robust sigma, 50 m) from the median of the 6
    nearest) are dropped.
    """
    empty = (np.zeros(0), np.zeros(0), np.zeros(0))
    if len(ip) == 0:
        return empty
    mx = np.clip((ip.sample / ei.width * SEED_GRID).astype(int), 0, SEED_GRID - 1)
    my = np.clip((ip.line / ei.height * SEED_GRID).astype(int), 0, SEED_GRID - 1)
    macro = my * SEED_GRID + mx
    order = np.lexsort((-ip.strength, macro))
    first = np.r_[True, macro[order][1:] != macro[order][:-1]]
    pick = order[first]
    ps, pl = ip.sample[pick], ip.line[pick]
    h_lo, h_hi = ei.model.height_range
    h_lo, h_hi = max(h_lo, EARTH_HEIGHTS[0]), min(h_hi, EARTH_HEIGHTS[1])
    if not h_hi > h_lo:
        h_lo, h_hi = ground.h_mean - 100.0, ground.h_mean + 100.0
    # spacing of the heights: candidate centres at most 1.5 search radii apart (top level)
    t0s, t0l, _ = _transfer(ei, ej, ps, pl, np.full(ps.size, h_lo))
    t1s, t1l, _ = _transfer(ei, ej, ps, pl, np.full(ps.size, h_hi))
    par = np.hypot(t1s - t0s, t1l - t0l)
    par = float(np.nanmax(par)) if np.isfinite(par).any() else 0.0
    f_top = 2.0 ** n_levels
    radius = (math.ceil(opts.search_px / f_top) + 1) * f_top
    n_h = int(min(256, max(2, math.ceil(par / (1.5 * radius)) + 1)))
    heights = np.linspace(h_lo, h_hi, n_h)
    pm = _match_pair(ei, pi, ej, pj, ps, pl, np.zeros(ps.size), opts, n_levels, ground, None,
                     heights=heights)
    if pm.k.size == 0:
        return empty
    kk = pm.k
    lon0, lat0, h0, _ = ground.localize(ei.model, ps[kk], pl[kk])
    m = kk.size
    track = np.r_[np.arange(m), np.arange(m)]
    image = np.r_[np.zeros(m, int), np.ones(m, int)]
    lon, lat, h, _, _ = triangulate([ei.model, ej.model], track, image, np.r_[ps[kk], pm.s],
                                    np.r_[pl[kk], pm.l], lon0, lat0, h0, n_iter=8)
    ok = np.isfinite(h) & (h >= h_lo - 100.0) & (h <= h_hi + 100.0)
    lon, lat, h = lon[ok], lat[ok], h[ok]
    if h.size >= 4:
        src = SeedHeights(lon, lat, h, k=7)
        x, y = src._xy(lon, lat)
        _, nb = src._tree.query(np.column_stack([x, y]), k=min(7, h.size))
        med = np.median(h[nb[:, 1:]], axis=1)
        dev = h - med
        thr = max(5.0 * 1.4826 * float(np.median(np.abs(dev))), 50.0)
        keep = np.abs(dev) <= thr
        lon, lat, h = lon[keep], lat[keep], h[keep]
    return lon, lat, h


# ------------------------------------------------------------------------------------------------
# the entry point
# ------------------------------------------------------------------------------------------------
def extract_tie_points(
    block_or_images: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    dem: Any = None,
    dem_datum: str = "ellipsoid",
    pairs: Sequence[tuple[str, str]] | None = None,
    grid_cells: int | None = None,
    window: int | None = None,
    search_px: float | None = None,
    min_correlation: float | None = None,
    levels: int | None = None,
    feedback: Feedback | None = None,
    options: MatchOptions | None = None,
) -> TiePointResult:
    """Extract multi-view tie points from images with RPCs (module docstring).

    Args:
        block_or_images: a block folder (``images.csv`` in the exchange format) or a list of
            raster paths carrying RPCs.
        out_dir: folder for the outputs (created if needed); ``None`` = in memory only. It may
            not hold the input's ``observations.csv`` (inputs are never overwritten).
        dem: DEM raster path or a height source (``heights(lon, lat)``, ellipsoidal m) for the
            prediction; ``None`` = heights from seed points matched along the epipolar curves
            over the RPC height range (then refined by every matched tie point).
        dem_datum: vertical datum of a DEM path: "ellipsoid", "egm96" or "egm2008".
        pairs: image-id pairs to match (default: chosen from overlap and view geometry).
        grid_cells, window, search_px, min_correlation, levels: see :class:`MatchOptions`
            (``None`` = the value of ``options``, else the default).
        feedback: progress 0..100, cancel, messages.
        options: all other settings (:class:`MatchOptions`).

    Returns:
        :class:`TiePointResult` (with ``files`` when ``out_dir`` is given).

    Raises:
        InputError: unreadable images/RPC/DEM, no overlapping pair, bad options, an output that
            would overwrite an input, no tie point found. Cancelled: the feedback asked to stop.
    """
    fb = ensure_feedback(feedback)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    opts = options or MatchOptions()
    over = {k: v for k, v in (("grid_cells", grid_cells), ("window", window),
                              ("search_px", search_px), ("min_correlation", min_correlation),
                              ("levels", levels)) if v is not None}
    if over:
        opts = replace(opts, **over)
    entries, block_dir = load_images(block_or_images)
    if len(entries) < 2:
        raise InputError(f"tie points need at least two images; got {len(entries)}.")
    out = None if out_dir is None else os.path.abspath(os.fspath(out_dir))
    if out is not None:
        _check_output(out, block_dir, [e.image_id for e in entries])
    fb.check_cancel()

    # height source: the DEM, else seeds matched on the way
    surface: Any = None
    if dem is not None:
        if isinstance(dem, (str, os.PathLike)):
            from ..dem import DemHeightSource

            surface = DemHeightSource(dem, dem_datum)
        else:
            surface = dem
    h_mean = float(np.mean([e.model.height_off for e in entries]))
    if surface is not None:
        lon_c, lat_c = [], []
        for e in entries:
            lo, la = e.model.localize(np.array([e.width / 2.0]), np.array([e.height / 2.0]),
                                      h_mean)
            lon_c.append(lo[0])
            lat_c.append(la[0])
        with np.errstate(invalid="ignore"):
            hs = np.asarray(surface.heights(np.array(lon_c), np.array(lat_c)), float)
        if np.isfinite(hs).any():
            h_mean = float(np.nanmean(hs))
    seeds = SeedHeights(np.zeros(0), np.zeros(0), np.zeros(0)) if surface is None else None
    ground = _Ground(surface if surface is not None else seeds, h_mean)
    fb.set_progress(2)

    # pairs
    t = time.perf_counter()
    pair_list = select_pairs(entries, h_mean, min_overlap=opts.min_overlap,
                             max_convergence_deg=opts.max_convergence_deg, pairs=pairs)
    partners: dict[int, list[int]] = {k: [] for k in range(len(entries))}
    overlap: dict[tuple[int, int], float] = {}
    for p in pair_list:
        partners[p.i].append(p.j)
        partners[p.j].append(p.i)
        overlap[(p.i, p.j)] = overlap[(p.j, p.i)] = p.overlap
    used = sorted({k for p in pair_list for k in (p.i, p.j)})
    timings["pairs"] = time.perf_counter() - t
    fb.info(f"{len(pair_list)} image pair(s) to match among {len(entries)} images")
    fb.set_progress(5)

    # pixels
    t = time.perf_counter()
    min_side = min(min(entries[k].width, entries[k].height) for k in used)
    n_levels = opts.pyramid_levels(min_side)
    prep: dict[int, _Prepared] = {}
    for c, k in enumerate(used):
        fb.check_cancel()
        prep[k] = _prepare(entries[k], n_levels, opts.smooth_sigma)
        fb.set_progress(5 + 10 * (c + 1) / len(used))
    timings["read"] = time.perf_counter() - t

    # matching, one reference image after the other
    t = time.perf_counter()
    obs: dict[str, list[np.ndarray]] = {k: [] for k in ("track", "image", "s", "l", "corr",
                                                        "sigma")}
    trk: dict[str, list[np.ndarray]] = {"lon": [], "lat": [], "h": []}
    n_tracks = 0
    stats: dict[str, Any] = {"candidates": 0, "predicted_inside": 0, "matched_forward": 0,
                             "failed_fb": 0, "failed_sigma": 0, "matched": 0,
                             "forward_stage": {"outside": 0, "ncc": 0, "lsm": 0,
                                               "correlation": 0},
                             "levels": n_levels, "seed_points": 0}
    margin = opts.window // 2 + 2
    span = 70.0
    refs = [k for k in used if partners[k]]
    models = [e.model for e in entries]
    for c, i in enumerate(refs):
        fb.check_cancel()
        ei, pi = entries[i], prep[i]
        ip = interest_points(pi.pyramid[0], opts.grid_cells, margin=margin, window=opts.window,
                             min_contrast=opts.min_contrast, valid=pi.valid)
        ip = _skip_busy_cells(ip, ei, i, obs)
        n = len(ip)
        stats["candidates"] += n
        if n == 0:
            continue
        parts = sorted(partners[i], key=lambda j: -overlap[(i, j)])
        if seeds is not None and _seeds_inside(seeds, ei, margin) < SEED_GRID * SEED_GRID // 4:
            # no DEM and few known heights here: match seeds along the epipolar curves
            lo, la, hh = _seed_points(ei, entries[parts[0]], pi, prep[parts[0]], ip, opts,
                                      n_levels, ground)
            stats["seed_points"] += int(hh.size)
            if hh.size:
                seeds = seeds.merged(lo, la, hh)
                ground = _Ground(seeds, h_mean)
            fb.info(f"{ei.image_id}: {hh.size} seed heights from {entries[parts[0]].image_id}")
        lon0, lat0, h0, ok0 = ground.localize(ei.model, ip.sample, ip.line)
        matches: list[tuple[int, _PairMatch]] = []
        for pj, j in enumerate(parts):
            fb.check_cancel()
            sub = fb.scaled(15 + span * (c + pj / len(parts)) / len(refs),
                            15 + span * (c + (pj + 1) / len(parts)) / len(refs))
            sel = np.flatnonzero(ok0)
            pm = _match_pair(ei, pi, entries[j], prep[j], ip.sample[sel], ip.line[sel], h0[sel],
                             opts, n_levels, ground, stats)
            pm.k = sel[pm.k]
            matches.append((j, pm))
            sub.set_progress(100)
        found = np.zeros(n, int)
        for _, pm in matches:
            found[pm.k] += 1
        new = np.flatnonzero(found >= 1)
        if new.size == 0:
            continue
        tid = np.full(n, -1)
        tid[new] = n_tracks + np.arange(new.size)
        best = np.full(n, np.inf)
        for _, pm in matches:
            np.minimum.at(best, pm.k, pm.sigma)
        # the reference observation defines the point (exact); its sigma = its best match's
        obs["track"] += [tid[new]] + [tid[pm.k] for _, pm in matches]
        obs["image"] += [np.full(new.size, i)] + [np.full(pm.k.size, j) for j, pm in matches]
        obs["s"] += [ip.sample[new]] + [pm.s for _, pm in matches]
        obs["l"] += [ip.line[new]] + [pm.l for _, pm in matches]
        obs["corr"] += [np.full(new.size, np.nan)] + [pm.corr for _, pm in matches]
        obs["sigma"] += [best[new]] + [pm.sigma for _, pm in matches]
        if seeds is not None:
            # refine the prediction heights with this reference's tracks (plain RPC triangulation)
            tr = np.concatenate([np.arange(new.size)] + [np.searchsorted(new, pm.k)
                                                        for _, pm in matches])
            im = np.concatenate([np.zeros(new.size, int)] + [np.full(pm.k.size, q + 1)
                                                            for q, (_, pm) in enumerate(matches)])
            ss = np.concatenate([ip.sample[new]] + [pm.s for _, pm in matches])
            ll = np.concatenate([ip.line[new]] + [pm.l for _, pm in matches])
            lo, la, hh, _, _ = triangulate([ei.model] + [models[j] for j, _ in matches], tr, im,
                                           ss, ll, lon0[new], lat0[new], h0[new], n_iter=5)
            lon0[new], lat0[new], h0[new] = lo, la, hh
            seeds = seeds.merged(lo, la, hh)
            ground = _Ground(seeds, h_mean)
        trk["lon"].append(lon0[new])
        trk["lat"].append(lat0[new])
        trk["h"].append(h0[new])
        n_tracks += new.size
        fb.info(f"{ei.image_id}: {n} interest points, {new.size} new tie points")
    timings["match"] = time.perf_counter() - t
    fb.set_progress(85)

    # triangulation + robust filter
    t = time.perf_counter()
    fb.check_cancel()
    if n_tracks == 0:
        raise InputError("no tie point was matched: check that the images overlap, that the RPCs "
                         "are within search_px of each other, and the texture/min_correlation.")
    track, image, s_all, l_all, corr, sig = (np.concatenate(obs[k]) for k in (
        "track", "image", "s", "l", "corr", "sigma"))
    sol = solve_tracks(models, track, image, s_all, l_all, np.concatenate(trk["lon"]),
                       np.concatenate(trk["lat"]), np.concatenate(trk["h"]),
                       k_sigma=opts.k_sigma, min_px=opts.min_filter_px,
                       max_residual_px=opts.max_residual_px, compensate=opts.compensate_bias)
    timings["filter"] = time.perf_counter() - t
    fb.set_progress(95)
    result = _assemble(entries, pair_list, opts, stats, sol, track, image, s_all, l_all, corr,
                       sig, n_tracks, out, timings)
    if out is not None:
        t = time.perf_counter()
        files = write_outputs(result, entries, out)
        timings["write"] = time.perf_counter() - t
        result = replace(result, files=files)
    timings["total"] = time.perf_counter() - t_start
    fb.info(f"{result.n_points} tie points ({len(result.observations)} observations), median "
            f"score {result.median_score:.3f}, median residual "
            f"{result.stats['median_residual_px']:.3f} px")
    fb.set_progress(100)
    return result


def _seeds_inside(seeds: SeedHeights, entry: ImageEntry, margin: float) -> int:
    if len(seeds) == 0:
        return 0
    s, l_ = entry.model.project(seeds.lon, seeds.lat, seeds.h)
    return int(np.count_nonzero(_inside(entry, s, l_, margin)))


def _skip_busy_cells(ip: InterestPoints, ei: ImageEntry, i: int,
                     obs: dict[str, list[np.ndarray]]) -> InterestPoints:
    """Drop the interest points of cells that already hold an observation of an earlier track
    (one ground feature = one multi-view track)."""
    if not obs["image"]:
        return ip
    allim = np.concatenate(obs["image"])
    m = allim == i
    if not m.any():
        return ip
    cx, cy = ip.cells_x, ip.cells_y
    es = np.concatenate(obs["s"])[m]
    el = np.concatenate(obs["l"])[m]
    ch = int(np.ceil(ei.height / cy))  # the cell rule of interest_points (ceil-sized cells)
    cw = int(np.ceil(ei.width / cx))
    busy = np.zeros(cx * cy, bool)
    busy[np.clip((el // ch).astype(int), 0, cy - 1) * cx
         + np.clip((es // cw).astype(int), 0, cx - 1)] = True
    return ip.select(~busy[ip.cell])


def _assemble(entries, pair_list, opts, stats, sol, track, image, s_all, l_all, corr, sig,
              n_tracks, out, timings) -> TiePointResult:
    """Result tables: kept tracks renumbered TP000001..., observations by point then image."""
    ids = [e.image_id for e in entries]
    keep_t = np.flatnonzero(sol.track_keep)
    new_index = np.full(n_tracks, -1)
    new_index[keep_t] = np.arange(keep_t.size)
    keep_o = np.flatnonzero(sol.obs_keep)
    o_tr = new_index[track[keep_o]]
    order = np.lexsort((image[keep_o], o_tr))
    keep_o = keep_o[order]
    o_tr = o_tr[order]
    pid = np.array([f"TP{k + 1:06d}" for k in range(keep_t.size)], dtype=str)
    rms = track_rms(track, sol.obs_keep, sol.res_s, sol.res_l, n_tracks)[keep_t]
    n_views = np.bincount(o_tr, minlength=keep_t.size)
    csum = np.bincount(o_tr, weights=np.nan_to_num(corr[keep_o]), minlength=keep_t.size)
    ccnt = np.bincount(o_tr, weights=np.isfinite(corr[keep_o]).astype(float),
                       minlength=keep_t.size)
    score = np.where(ccnt > 0, csum / np.maximum(ccnt, 1.0), np.nan)
    id_arr = np.array(ids, dtype=str)
    img_lists: list[list[str]] = [[] for _ in range(keep_t.size)]
    for t_k, im in zip(o_tr.tolist(), image[keep_o].tolist(), strict=True):
        img_lists[t_k].append(ids[im])
    observations = TieObservations(
        pid[o_tr], id_arr[image[keep_o]], s_all[keep_o], l_all[keep_o],
        np.maximum(np.nan_to_num(sig[keep_o], nan=MIN_SIGMA_PX, posinf=MIN_SIGMA_PX),
                   MIN_SIGMA_PX),
        sol.res_s[keep_o], sol.res_l[keep_o])
    tracks = TieTracks(pid, n_views, score, rms, sol.lon[keep_t], sol.lat[keep_t],
                       sol.h[keep_t], np.array([";".join(x) for x in img_lists], dtype=str))
    stats = dict(stats)
    stats.update({
        "tracks_before_filter": int(n_tracks), "tie_points": int(keep_t.size),
        "observations": int(keep_o.size), "filter_removed_observations": int(sol.removed),
        "filter_rounds": int(sol.rounds), "sigma_local_px": sol.sigma_local,
        "gauge_image": ids[sol.gauge],
        "views_histogram": {str(v): int(c) for v, c in enumerate(np.bincount(n_views)) if c},
        "median_residual_px": float(np.median(rms)) if rms.size else float("nan"),
    })
    bias = {ids[k]: sol.bias[k].tolist() for k in range(len(ids))}
    return TiePointResult(
        observations, tracks, tuple(ids), tuple(e.path for e in entries),
        tuple((ids[p.i], ids[p.j], p.overlap, p.convergence_deg) for p in pair_list),
        bias, stats, opts, out, {}, timings)


# ------------------------------------------------------------------------------------------------
# outputs
# ------------------------------------------------------------------------------------------------
def _check_output(out: str, block_dir: str | None, image_ids: Sequence[str]) -> None:
    """Refuse outputs that would overwrite an input or mix with another block's images.csv."""
    if block_dir is not None and os.path.isdir(out) and os.path.samefile(out, block_dir) \
            and os.path.exists(os.path.join(out, OBSERVATIONS_CSV)):
        raise InputError(f"out_dir {out} is the input block folder and holds its "
                         f"{OBSERVATIONS_CSV}; inputs are never overwritten: choose another "
                         "output folder.")
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"out_dir {out} exists and is not a folder.")
    img_csv = os.path.join(out, IMAGES_CSV)
    if os.path.exists(img_csv):
        missing = set(image_ids) - _existing_image_ids(img_csv)
        if missing:
            raise InputError(f"{img_csv} exists but lacks the image(s) {sorted(missing)}; "
                             "choose an empty output folder.")


def _existing_image_ids(path: str) -> set[str]:
    with open(path, newline="", encoding="utf-8") as fh:
        return {(r.get("image_id") or "").strip() for r in csv.DictReader(fh)}


def write_outputs(result: TiePointResult, entries: Sequence[ImageEntry],
                  out: str) -> dict[str, str]:
    """Write observations.csv, images.csv (when missing), tie_points.gpkg and tie_points.json."""
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder {out}: {exc}") from exc
    files: dict[str, str] = {}
    ob = result.observations
    lines = ["point_id,image_id,sample,line,sigma"]
    lines += [f"{p},{i},{s:.6f},{l_:.6f},{g:.4f}" for p, i, s, l_, g in zip(
        ob.point_id.tolist(), ob.image_id.tolist(), ob.sample.tolist(), ob.line.tolist(),
        ob.sigma.tolist(), strict=True)]
    path = os.path.join(out, OBSERVATIONS_CSV)
    atomic_write_text(path, "\n".join(lines) + "\n")
    files["observations_csv"] = path
    img_csv = os.path.join(out, IMAGES_CSV)
    _check_output(out, None, result.image_ids)
    if not os.path.exists(img_csv):
        rows = ["image_id,path,sensor"]
        for e in entries:
            try:
                rel = os.path.relpath(e.path, out)
            except ValueError:  # other drive (Windows)
                rel = e.path
            rows.append(f"{e.image_id},{rel.replace(os.sep, '/')},{e.sensor}")
        atomic_write_text(img_csv, "\n".join(rows) + "\n")
        files["images_csv"] = img_csv
    gpkg = os.path.join(out, TIE_POINTS_GPKG)
    write_tie_layer(result.tracks, gpkg)
    files["tie_points_gpkg"] = gpkg
    js = os.path.join(out, TIE_POINTS_JSON)
    files["tie_points_json"] = js
    summary = result.to_dict()
    summary["files"] = files
    atomic_write_text(js, json.dumps(jsonable(summary), indent=1))
    return files


#: GeoPackage fields: (name, OGR type, TieTracks attribute).
GPKG_FIELDS = (
    ("point_id", ogr.OFTString, "point_id"),
    ("n_views", ogr.OFTInteger, "n_views"),
    ("score", ogr.OFTReal, "correlation"),
    ("residual_px", ogr.OFTReal, "residual_px"),
    ("height_m", ogr.OFTReal, "h"),
    ("images", ogr.OFTString, "images"),
)


def write_tie_layer(tracks: TieTracks, path: str) -> None:
    """The tie points as a GeoPackage point layer (EPSG:4326), written atomically."""
    fields = [(name, ftype) for name, ftype, _ in GPKG_FIELDS]
    with atomic_gpkg_layer(path, TIE_LAYER, ogr.wkbPoint, fields) as layer:
        defn = layer.GetLayerDefn()
        cols = [getattr(tracks, attr) for _, _, attr in GPKG_FIELDS]
        for k in range(len(tracks)):
            feat = ogr.Feature(defn)
            for (name, ftype, _), col in zip(GPKG_FIELDS, cols, strict=True):
                v = col[k]
                if ftype == ogr.OFTInteger:
                    feat.SetField(name, int(v))
                elif ftype == ogr.OFTReal:
                    if math.isfinite(float(v)):
                        feat.SetField(name, float(v))
                else:
                    feat.SetField(name, str(v))
            geom = ogr.Geometry(ogr.wkbPoint)
            geom.AddPoint_2D(float(tracks.lon[k]), float(tracks.lat[k]))
            feat.SetGeometry(geom)
            if layer.CreateFeature(feat) != 0:
                raise InputError(f"cannot write tie point {tracks.point_id[k]} to {path}.")

