"""RPC self-consistency diagnostics, measurable from the RPC alone, and a classification.

A level-1 push-broom RPC describes, for every scan line, a pencil of straight rays through one
projection centre (seed Section IV-B assumptions 1-2). Measured on a grid over the RPC's
validity domain (its normalisation box):

- **LOS miss** (m): distance of each line of sight (the RPC's points at the lowest and highest
  height of its box) from the least-squares intersection of its scan line's rays. A perfect
  push-broom model gives ~0; > 1 m means the rays of one line do not meet.
- **Ray curvature** (px): distance of the mid-height ground point from the chord between the
  lowest and highest points of the same pixel, divided by the GSD. > 0.02 px means the RPC's
  rays are curved in height (an EGSM's rays are straight).
- **Ground axes**: angle between the ground directions of +1 sample and +1 line at the image
  centre, and the GSD ratio line / sample. Map-projected products have orthogonal axes and equal
  GSDs (and rows whose rays do not meet).
- **Centre travel ratio**: distance travelled by the intersected projection centres over the
  line domain divided by the ground distance of the line domain. A push-broom scan moves the
  centre (about 1.1 for a nadir scan, more for agile slow-down); a frame camera does not (~0).
  Also measured across the mean line of sight only (linear trend of the centres over the
  lines): robust to the depth scatter of the intersections of a noisy RPC.
- **Crop refit**: the RPC's sample domain spans a tiny field of view (< 0.003 rad): the
  polynomial was refitted over a crop, so f and y0 recovered from it are meaningless.

Classification (``Diagnostics.classification``): ``"frame"`` (either travel ratio < 0.2),
``"map-projected"`` (orthogonal axes within 0.05 deg, GSD ratio within 0.2 %, LOS miss > 1 m),
``"inconsistent"`` (LOS miss > 1 m or ray curvature > 0.02 px), else ``"pushbroom-l1"``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..geodesy import geodetic_to_ecef
from .rays import RayGrid, chebyshev_nodes, intersect_lines, sample_rays, sampling_domain

#: Thresholds of the classification (see the module docstring).
MISS_LIMIT_M = 1.0
CURVATURE_LIMIT_PX = 0.02
FRAME_TRAVEL_RATIO = 0.2
ORTHO_ANGLE_DEG = 0.05
GSD_RATIO_TOL = 2e-3
CROP_FOV_RAD = 3e-3
#: Extra lines / samples over a raster much smaller than the RPC's validity domain.
_CROP_NODES = 9

CLASSES = ("pushbroom-l1", "frame", "map-projected", "inconsistent")


@dataclass(frozen=True)
class Diagnostics:
    """RPC self-consistency measures (units in the names) and the resulting class."""

    source: str
    los_miss_rms_m: float
    los_miss_max_m: float
    los_miss_per_line_m: list[float]
    ray_curvature_max_px: float
    ray_curvature_rms_px: float
    axis_angle_deg: float
    gsd_sample_m: float
    gsd_line_m: float
    gsd_ratio: float
    centre_travel_ratio: float
    intersection_eig_ratio: float
    field_of_view_rad: float
    sample_domain_px: float
    crop_refit: bool
    classification: str
    notes: list[str] = field(default_factory=list)
    centre_travel_perp_ratio: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _ecef(lon, lat, h) -> np.ndarray:
    return np.stack(geodetic_to_ecef(lon, lat, h), axis=-1)


def analyse_rpc(
    rpc, *, n_lines: int = 31, n_samples: int = 31
) -> tuple[Diagnostics, RayGrid, np.ndarray]:
    """Diagnostics plus the ray grid and the per-line intersected centres (for the recovery)."""
    s0, l0, s1, l1, h0, h1 = sampling_domain(rpc)
    lines = chebyshev_nodes(l0, l1, n_lines)
    samples = np.linspace(s0, s1, n_samples)
    # a raster much smaller than the validity domain (a crop keeping the full scene's
    # polynomial) gets its own nodes too, so the recovered model is also fitted where it is used
    if rpc.width is not None and rpc.height is not None:
        w, h = float(rpc.width), float(rpc.height)
        if w < 0.5 * (s1 - s0) or h < 0.5 * (l1 - l0):
            lines = np.unique(np.concatenate([lines, chebyshev_nodes(0.0, h, _CROP_NODES)]))
            samples = np.unique(np.concatenate([samples, np.linspace(0.0, w, _CROP_NODES)]))
    heights = np.array([h0, 0.5 * (h0 + h1), h1])
    grid = sample_rays(rpc, lines, samples, heights)
    # scan lines with too few converged pixels are left out (corners of a skewed validity box)
    line_ok = np.count_nonzero(grid.valid, axis=1) >= max(5, samples.size // 2)
    if np.count_nonzero(line_ok) < 5:
        raise InputError(f"{rpc.source or 'RPC'}: the RPC localization fails on most of its "
                         "validity domain; not usable for an EGSM.")
    if not np.all(line_ok):
        grid = RayGrid(grid.lines[line_ok], grid.samples, grid.heights, grid.xyz[line_ok],
                       grid.valid[line_ok])
    lo, mid, hi = grid.xyz[:, :, 0], grid.xyz[:, :, 1], grid.xyz[:, :, 2]
    chord = hi - lo
    clen = np.linalg.norm(chord, axis=2)
    d = chord / clen[..., None]
    w = grid.valid.astype(float)
    centres, miss, ratio = intersect_lines(hi, np.where(grid.valid[..., None], d, 0.0), w)
    miss = np.where(grid.valid, miss, np.nan)
    # curvature: distance of the mid-height point from the chord (m)
    off = mid - lo
    perp = off - np.einsum("lsi,lsi->ls", off, d)[..., None] * d
    curv_m = np.where(grid.valid, np.linalg.norm(perp, axis=2), np.nan)

    # ground axes at the centre, mid height
    sc, lcn = 0.5 * (s0 + s1), 0.5 * (l0 + l1)
    hm = float(heights[1])
    r = rpc.localize_full(np.array([sc - 0.5, sc + 0.5, sc, sc]),
                          np.array([lcn, lcn, lcn - 0.5, lcn + 0.5]), np.full(4, hm))
    p = _ecef(r.lon, r.lat, np.full(4, hm))
    gs, gl = p[1] - p[0], p[3] - p[2]
    gsd_s, gsd_l = float(np.linalg.norm(gs)), float(np.linalg.norm(gl))
    cosang = float(np.dot(gs, gl) / (gsd_s * gsd_l)) if gsd_s > 0 and gsd_l > 0 else math.nan
    axis_angle = math.degrees(math.acos(max(-1.0, min(1.0, cosang)))) if math.isfinite(
        cosang) else math.nan
    gsd = math.sqrt(gsd_s * gsd_l) if gsd_s > 0 and gsd_l > 0 else math.nan

    # centre travel vs ground travel over the line domain (centre sample, mid height)
    jc = int(np.argmin(np.abs(grid.samples - 0.5 * (s0 + s1))))
    ground = mid[:, jc]
    ok = np.isfinite(ground).all(axis=1) & np.isfinite(centres).all(axis=1)
    if np.count_nonzero(ok) >= 2:
        i0, i1 = np.flatnonzero(ok)[[0, -1]]
        travel = float(np.linalg.norm(centres[i1] - centres[i0]))
        gtravel = float(np.linalg.norm(ground[i1] - ground[i0]))
        travel_ratio = travel / gtravel if gtravel > 0 else math.nan
    else:
        travel_ratio = math.nan
    # the same, perpendicular to the mean line of sight: the intersection depth is
    # ill-conditioned (noisy RPCs scatter the centres along the rays), the along-track motion of
    # a push-broom centre is across the rays (a linear trend over the lines)
    travel_perp = math.nan
    if np.count_nonzero(ok) >= 3 and math.isfinite(travel_ratio) and gtravel > 0:
        los = _unit_rows(centres[ok] - ground[ok]).mean(axis=0)
        los /= np.linalg.norm(los)
        dc = centres[ok] - centres[ok].mean(axis=0)
        perp = dc - np.outer(dc @ los, los)
        uu = (grid.lines[ok] - grid.lines[ok].mean()) / max(np.ptp(grid.lines[ok]), 1e-9)
        slope = (uu @ perp) / (uu @ uu)
        travel_perp = float(np.linalg.norm(slope)) / gtravel

    dist = np.nanmedian(np.linalg.norm(mid - centres[:, None, :], axis=2))
    fov = (s1 - s0) * gsd / dist if math.isfinite(gsd) and dist > 0 else math.nan
    crop = bool(math.isfinite(fov) and fov < CROP_FOV_RAD)

    miss_max = float(np.nanmax(miss))
    miss_rms = float(np.sqrt(np.nanmean(miss ** 2)))
    curv_px = curv_m / gsd if math.isfinite(gsd) and gsd > 0 else curv_m * math.nan
    curv_max = float(np.nanmax(curv_px))
    curv_rms = float(np.sqrt(np.nanmean(curv_px ** 2)))
    notes: list[str] = []
    ortho = (math.isfinite(axis_angle) and abs(axis_angle - 90.0) < ORTHO_ANGLE_DEG
             and abs(gsd_l / gsd_s - 1.0) < GSD_RATIO_TOL)
    if math.isfinite(travel_ratio) and travel_ratio < FRAME_TRAVEL_RATIO:
        cls = "frame"
        notes.append(f"projection centres do not move along the image (travel ratio "
                     f"{travel_ratio:.3f} < {FRAME_TRAVEL_RATIO}): frame camera")
    elif math.isfinite(travel_perp) and travel_perp < FRAME_TRAVEL_RATIO:
        cls = "frame"
        notes.append(f"projection centres do not move across the lines of sight (travel "
                     f"ratio across the rays {travel_perp:.3f} < {FRAME_TRAVEL_RATIO}; rows "
                     f"miss by up to {miss_max:.1f} m): frame camera")
    elif ortho and miss_max > MISS_LIMIT_M:
        cls = "map-projected"
        notes.append(f"orthogonal ground axes ({axis_angle:.3f} deg), equal GSDs and rows whose "
                     f"rays do not meet ({miss_max:.1f} m): map-projected product")
    elif miss_max > MISS_LIMIT_M or curv_max > CURVATURE_LIMIT_PX:
        cls = "inconsistent"
        if miss_max > MISS_LIMIT_M:
            notes.append(f"lines of sight of one scan line do not meet (max miss "
                         f"{miss_max:.2f} m > {MISS_LIMIT_M} m)")
        if curv_max > CURVATURE_LIMIT_PX:
            notes.append(f"rays curved in height (midpoint off the chord {curv_max:.3f} px > "
                         f"{CURVATURE_LIMIT_PX} px)")
    else:
        cls = "pushbroom-l1"
    if crop:
        notes.append(f"narrow validity domain (field of view {fov:.2e} rad < {CROP_FOV_RAD}): "
                     "crop-refitted RPC, f and y0 are not observable")
    diag = Diagnostics(
        source=str(rpc.source or ""), los_miss_rms_m=miss_rms, los_miss_max_m=miss_max,
        los_miss_per_line_m=[float(v) for v in np.nanmax(miss, axis=1)],
        ray_curvature_max_px=curv_max, ray_curvature_rms_px=curv_rms,
        axis_angle_deg=axis_angle, gsd_sample_m=gsd_s, gsd_line_m=gsd_l,
        gsd_ratio=gsd_l / gsd_s if gsd_s > 0 else math.nan,
        centre_travel_ratio=travel_ratio, intersection_eig_ratio=float(np.median(ratio)),
        field_of_view_rad=fov, sample_domain_px=float(s1 - s0), crop_refit=crop,
        classification=cls, notes=notes, centre_travel_perp_ratio=travel_perp,
    )
    return diag, grid, centres


def rpc_diagnostics(rpc, *, n_lines: int = 31, n_samples: int = 31) -> Diagnostics:
    """RPC self-consistency diagnostics and classification (see the module docstring)."""
    return analyse_rpc(rpc, n_lines=n_lines, n_samples=n_samples)[0]
