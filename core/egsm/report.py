"""HTML report of an EGSM recovery run: Table III, diagnostics, residual maps, orbit and attitude.

Rendering only: the numbers come from :func:`.recover.recover_egsm` (``meta["recovery"]``) and
:mod:`.evaluate`. Figures are matplotlib ``Figure`` objects on the Agg backend embedded as PNG
(:class:`egsm.core.report.HtmlReport`): the file opens offline.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .evaluate import FitStats, residual_grid, stats_from_grid

#: At most this many images get figures (the tables list every image).
MAX_FIGURE_IMAGES = 24


@dataclass
class RecoveryResult:
    """One image of a recovery run (``model`` None with ``error`` set when it was refused)."""

    image_id: str
    rpc: Any
    model: Any = None
    stats: FitStats | None = None
    residuals: dict[str, np.ndarray] | None = None
    error: str | None = None
    output: str | None = None


def evaluate_result(image_id: str, rpc, model, *, n_lines: int = 101, n_samples: int = 101,
                    n_heights: int = 3) -> RecoveryResult:
    """Table III statistics and residual grid of a recovered model, as a :class:`RecoveryResult`."""
    g = residual_grid(model, rpc, n_lines=n_lines, n_samples=n_samples, n_heights=n_heights)
    return RecoveryResult(image_id, rpc, model, stats_from_grid(g, rpc.image_domain()), g)


def _residual_figure(r: RecoveryResult):
    from ..report import new_figure

    g = r.residuals
    fig = new_figure(figsize=(9.0, 3.6))
    mid = g["d_line"].shape[0] // 2
    ext = [g["sample"][0, 0, 0], g["sample"][0, 0, -1], g["line"][0, -1, 0], g["line"][0, 0, 0]]
    for k, (key, title) in enumerate((("d_line", "line"), ("d_sample", "sample"))):
        ax = fig.add_subplot(1, 2, k + 1)
        data = g[key][mid]
        v = float(np.nanmax(np.abs(data))) if np.any(np.isfinite(data)) else 1.0
        im = ax.imshow(data, extent=ext, cmap="RdBu_r", vmin=-v, vmax=v, aspect="auto")
        ax.set_title(f"{title} difference EGSM - RPC (px), h = {g['height'][mid, 0, 0]:.0f} m",
                     fontsize=8)
        ax.set_xlabel("sample (px)", fontsize=8)
        ax.set_ylabel("line (px)", fontsize=8)
        ax.tick_params(labelsize=7)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    return fig


def _orbit_attitude_figure(model):
    from ..report import new_figure

    lines = np.linspace(0.0, model.height, 201)
    u = model.normalised_line(lines)
    pos = model.position(lines)
    lin = model.orbit[0][None, :] + u[:, None] * model.orbit[1][None, :]
    dev = np.einsum("nij,nj->ni", model.orbital_rotation(lines), pos - lin)
    ang = model.attitude_angles(lines)
    fig = new_figure(figsize=(9.0, 3.4))
    ax = fig.add_subplot(1, 2, 1)
    for k, lab in enumerate(("x_o (along)", "y_o (across)", "z_o (radial)")):
        ax.plot(lines, dev[:, k], label=lab)
    ax.set_title("orbit minus its linear part (m, orbital frame)", fontsize=8)
    ax.set_xlabel("line (px)", fontsize=8)
    ax.legend(fontsize=7)
    ax.tick_params(labelsize=7)
    ax = fig.add_subplot(1, 2, 2)
    arcsec = 180.0 / math.pi * 3600.0
    for k, lab in enumerate(("roll", "pitch", "yaw")):
        a = ang[:, k]
        ax.plot(lines, (a - a.mean()) * arcsec,
                label=f"{lab} (mean {math.degrees(a.mean()):.3f} deg)")
    ax.set_title("attitude R_s minus its mean (arcsec)", fontsize=8)
    ax.set_xlabel("line (px)", fontsize=8)
    ax.legend(fontsize=7)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    return fig


def _delay_span(model) -> float | None:
    """max - min of the model's per-detector line delay over the CCD (lines), None without."""
    if not getattr(model, "has_line_delay", False):
        return None
    d = model.line_delay_px(np.linspace(0.0, float(model.width), 101))
    return float(np.ptp(d))


def write_recovery_report(results: Sequence[RecoveryResult], path: str | os.PathLike[str],
                          *, title: str = "EGSM recovery from RPCs") -> str:
    """Write the HTML report of a recovery run (atomic); returns the path."""
    from ..report import HtmlReport

    rep = HtmlReport(title, "equivalent push-broom sensor models recovered from RPCs alone "
                            "(seed paper Section IV; accuracy by the Table III protocol)")
    ok = [r for r in results if r.model is not None]
    bad = [r for r in results if r.model is None]
    rep.heading("Accuracy (Table III protocol)")
    rep.paragraph("101 scan lines x 101 points per line evenly over each image, three height "
                  "planes over the RPC height range; ground points by the RPC, reprojected by "
                  "the EGSM; differences EGSM - RPC in pixels. The paper's worst row: RMSE <= "
                  "0.005 px, max 0.066 px.")
    rows = []
    for r in ok:
        st = r.stats
        rec = r.model.meta.get("recovery", {})
        rows.append([r.image_id, rec.get("class", ""),
                     *(([st.rmse_line, st.rmse_sample, st.min_line, st.min_sample, st.max_line,
                         st.max_sample, "yes" if st.meets_paper() else "no"]) if st else
                       ["", "", "", "", "", "", ""])])
    rep.table(["image", "class", "RMSE line", "RMSE sample", "min line", "min sample",
               "max line", "max sample", "within paper"], rows,
              caption="Table III statistics (px)")
    rep.heading("Recovered parameters and reliability")
    rows = []
    for r in ok:
        m, rec = r.model, r.model.meta.get("recovery", {})
        fit = rec.get("fit", {})
        rows.append([r.image_id, m.focal_length, m.principal_point[1],
                     fit.get("sigma_f_px"), fit.get("sigma_y0_px"),
                     "yes" if rec.get("f_reliable") else "no",
                     "yes" if rec.get("y0_reliable") else "no",
                     rec.get("orbit_order"), rec.get("attitude_order"),
                     rec.get("ccd_bending_px"), _delay_span(m), rec.get("conditioning"),
                     rec.get("timings_s", {}).get("total_s")])
    rep.table(["image", "f (px)", "y0 (px)", "sigma f", "sigma y0", "f reliable",
               "y0 reliable", "orbit order", "attitude order", "CCD bending (px)",
               "line delay span (lines)", "condition", "time (s)"], rows,
              caption="sigma: formal standard deviations of the joint refinement (px); "
                      "line delay span: max - min over the CCD of the per-detector line delay "
                      "(empty: none; rows whose rays do not meet, e.g. RPCs refined by an "
                      "image-space affine correction); condition: of the column-scaled "
                      "Jacobian")
    rep.heading("RPC self-consistency diagnostics")
    rows = []
    for r in results:
        rec = r.model.meta.get("recovery", {}) if r.model is not None else {}
        d = rec.get("diagnostics") or getattr(r, "diagnostics", None) or {}
        rows.append([r.image_id, d.get("classification", "refused" if r.error else ""),
                     d.get("los_miss_max_m"), d.get("ray_curvature_max_px"),
                     d.get("axis_angle_deg"), d.get("gsd_ratio"),
                     d.get("centre_travel_ratio"), d.get("field_of_view_rad"),
                     "; ".join(rec.get("notes", [])) or (r.error or "")])
    rep.table(["image", "class", "LOS miss max (m)", "ray curvature (px)", "axis angle (deg)",
               "GSD ratio", "centre travel ratio", "field of view (rad)", "notes"], rows,
              caption="LOS miss > 1 m: rays of one scan line do not meet; curvature > 0.02 px: "
                      "rays curved in height; travel ratio < 0.2: frame camera")
    if any(r.model is not None and r.model.meta.get("recovery", {}).get(
            "diagnostics", {}).get("crop_refit") for r in results):
        rep.paragraph("Crop-refitted RPCs (narrow validity domain): the recovered f and y0 are "
                      "meaningless; only the model as a whole is equivalent to the RPC.",
                      note=True)
    if bad:
        rep.heading("Refused inputs")
        rep.table(["image", "reason"], [[r.image_id, r.error] for r in bad])
    for r in ok[:MAX_FIGURE_IMAGES]:
        rep.heading(f"{r.image_id}", level=3)
        if r.residuals is not None:
            rep.figure(_residual_figure(r), caption="residual maps at the middle height plane")
        rep.figure(_orbit_attitude_figure(r.model),
                   caption="recovered orbit (deviation from its linear part) and attitude")
    if len(ok) > MAX_FIGURE_IMAGES:
        rep.paragraph(f"Figures shown for the first {MAX_FIGURE_IMAGES} of {len(ok)} images.",
                      note=True)
    return rep.write(path)
