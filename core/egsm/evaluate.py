"""Accuracy of an EGSM against its RPC: the seed paper's Table III protocol.

``n_lines`` scan lines x ``n_samples`` points per line evenly over the image (pixel centres from
the first to the last; the RPC's image domain: the raster when its size is known, else the
normalisation box), ``n_heights`` height planes evenly over the RPC height range; ground points
by the RPC (``localize``), reprojected by the EGSM (``project``); differences EGSM - RPC image
coordinates in pixels: RMSE, minimum and maximum of line and sample (101 x 101 x 3 = 30 603
checkpoints by default, as in the paper).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class FitStats:
    """Table III statistics (px): differences EGSM - RPC."""

    rmse_line: float
    rmse_sample: float
    min_line: float
    min_sample: float
    max_line: float
    max_sample: float
    n_points: int
    n_failed: int
    domain: tuple[float, float, float, float]

    @property
    def max_abs(self) -> float:
        """max(|line|, |sample|) difference, px."""
        return max(abs(self.min_line), abs(self.max_line), abs(self.min_sample),
                   abs(self.max_sample))

    @property
    def rmse(self) -> float:
        """max(RMSE line, RMSE sample), px."""
        return max(self.rmse_line, self.rmse_sample)

    def meets_paper(self, rmse: float = 0.005, max_abs: float = 0.066) -> bool:
        """Within the paper's worst Table III row (RMSE <= 0.005 px, |max| <= 0.066 px)."""
        return self.rmse <= rmse and self.max_abs <= max_abs and self.n_failed == 0

    def as_row(self) -> dict[str, Any]:
        """Flat dict for tables (Table III columns)."""
        return {"rmse_line": self.rmse_line, "rmse_sample": self.rmse_sample,
                "min_line": self.min_line, "min_sample": self.min_sample,
                "max_line": self.max_line, "max_sample": self.max_sample,
                "n_points": self.n_points, "n_failed": self.n_failed}

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        d = asdict(self)
        d["domain"] = list(self.domain)
        return d


def residual_grid(
    model, rpc_model, *, n_lines: int = 101, n_samples: int = 101, n_heights: int = 3,
    domain: tuple[float, float, float, float] | None = None,
) -> dict[str, np.ndarray]:
    """The Table III checkpoints and their differences: arrays of shape (n_h, n_l, n_s).

    Keys: ``sample``, ``line`` (RPC image coordinates), ``height`` (m), ``d_sample``,
    ``d_line`` (EGSM - RPC, px; NaN where the RPC localization or the EGSM projection failed).
    """
    s0, l0, s1, l1 = domain if domain is not None else rpc_model.image_domain()
    lines = np.linspace(l0 + 0.5, l1 - 0.5, n_lines)
    samples = np.linspace(s0 + 0.5, s1 - 0.5, n_samples)
    h_lo, h_hi = rpc_model.height_range
    heights = np.linspace(h_lo, h_hi, n_heights)
    hh, ll, ss = np.meshgrid(heights, lines, samples, indexing="ij")
    r = rpc_model.localize_full(ss, ll, hh)
    lon = np.where(r.converged, r.lon, np.nan)
    lat = np.where(r.converged, r.lat, np.nan)
    ok = np.isfinite(lon)
    ps = np.full(ss.shape, np.nan)
    pl = np.full(ss.shape, np.nan)
    if np.any(ok):
        a, b = model.project(lon[ok], lat[ok], hh[ok])
        ps[ok], pl[ok] = a, b
    return {"sample": ss, "line": ll, "height": hh, "d_sample": ps - ss, "d_line": pl - ll}


def evaluate_egsm(
    model, rpc_model, *, n_lines: int = 101, n_samples: int = 101, n_heights: int = 3,
    domain: tuple[float, float, float, float] | None = None,
) -> FitStats:
    """Table III statistics of ``model`` (anything with ``project``) against ``rpc_model``."""
    g = residual_grid(model, rpc_model, n_lines=n_lines, n_samples=n_samples,
                      n_heights=n_heights, domain=domain)
    return stats_from_grid(g, domain if domain is not None else rpc_model.image_domain())


def stats_from_grid(g: dict[str, np.ndarray], domain) -> FitStats:
    """:class:`FitStats` of a :func:`residual_grid` result."""
    dl, ds = g["d_line"].ravel(), g["d_sample"].ravel()
    ok = np.isfinite(dl) & np.isfinite(ds)
    n_failed = int(ok.size - np.count_nonzero(ok))
    if not np.any(ok):
        nan = math.nan
        return FitStats(nan, nan, nan, nan, nan, nan, int(ok.size), n_failed,
                        tuple(float(v) for v in domain))
    dl, ds = dl[ok], ds[ok]
    return FitStats(
        rmse_line=float(np.sqrt(np.mean(dl ** 2))), rmse_sample=float(np.sqrt(np.mean(ds ** 2))),
        min_line=float(dl.min()), min_sample=float(ds.min()), max_line=float(dl.max()),
        max_sample=float(ds.max()), n_points=int(ok.size), n_failed=n_failed,
        domain=tuple(float(v) for v in domain),
    )
