"""Outputs of an adjustment: models, CSV tables, GeoPackage layers and the HTML report.

Report figures (seed Figs. 2/3/9/10): binned mean residuals along the CCD line (sample) and
along the flight line (line) per image, and the recovered attitude perturbation curves
(adjusted minus initial roll/pitch/yaw along the line, in pixels of image effect ``f * angle``)
for EGSM results. ``write_report(result, path, other=...)`` puts a second result (e.g. the RFM
affine baseline) side by side.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..report import HtmlReport, new_figure
from .stats import binned_means

N_BINS = 24


def write_outputs(res: Any, out_dir: str, *, report: bool = True, layers: bool = True,
                  other: Any = None) -> dict[str, str]:
    """Write every output of ``res`` into ``out_dir`` (created); returns name -> path."""
    from .core import points_csv, residuals_csv, write_text

    os.makedirs(out_dir, exist_ok=True)
    files: dict[str, str] = {}
    for iid, m in res.models.items():
        if hasattr(m, "write_json"):
            files[f"model:{iid}"] = m.write_json(os.path.join(out_dir, f"{iid}_egsm.json"))
        else:
            files[f"model:{iid}"] = m.write(out_dir)
    files["residuals_csv"] = write_text(os.path.join(out_dir, "residuals.csv"),
                                        residuals_csv(res))
    files["points_csv"] = write_text(os.path.join(out_dir, "points.csv"), points_csv(res))
    if layers:
        from .layers import write_result_layers

        files["gpkg"] = write_gpkg(res, os.path.join(out_dir, "adjustment.gpkg"))
        files.update(write_result_layers(res, out_dir))
    if report:
        files["report"] = write_report(res, os.path.join(out_dir, "report.html"), other=other)
    return files


def write_gpkg(res: Any, path: str) -> str:
    """GeoPackage with layers ``points`` (adjusted points, precision, differences) and
    ``residuals`` (observations at their adjusted ground point, residuals px); atomic
    (:func:`~egsm.core.fileio.atomic_gpkg`)."""
    from osgeo import ogr

    from ..fileio import atomic_gpkg, wgs84_lonlat_srs

    p = res.points
    r = res.residuals
    idx = p._index()
    with atomic_gpkg(path) as ds:
        srs = wgs84_lonlat_srs()
        lyr = ds.CreateLayer("points", srs, ogr.wkbPoint25D)
        for name, t in (("point_id", ogr.OFTString), ("role", ogr.OFTString),
                        ("height", ogr.OFTReal), ("sigma_e_m", ogr.OFTReal),
                        ("sigma_n_m", ogr.OFTReal), ("sigma_u_m", ogr.OFTReal),
                        ("n_rays", ogr.OFTInteger), ("d_e_m", ogr.OFTReal),
                        ("d_n_m", ogr.OFTReal), ("d_u_m", ogr.OFTReal)):
            lyr.CreateField(ogr.FieldDefn(name, t))
        ds.StartTransaction()
        for k in range(len(p)):
            f = ogr.Feature(lyr.GetLayerDefn())
            vals = [str(p.point_id[k]), str(p.role[k]), float(p.h[k]), float(p.sigma_e[k]),
                    float(p.sigma_n[k]), float(p.sigma_u[k]), int(p.n_rays[k])] + [
                float(v) for v in p.d_enu[k]]
            for j, v in enumerate(vals):
                if isinstance(v, float) and not np.isfinite(v):
                    continue
                f.SetField(j, v)
            g = ogr.Geometry(ogr.wkbPoint25D)
            g.AddPoint(float(p.lon[k]), float(p.lat[k]), float(p.h[k]))
            f.SetGeometry(g)
            lyr.CreateFeature(f)
        ds.CommitTransaction()
        lyr = ds.CreateLayer("residuals", srs, ogr.wkbPoint)
        for name, t in (("point_id", ogr.OFTString), ("image_id", ogr.OFTString),
                        ("role", ogr.OFTString), ("sample", ogr.OFTReal), ("line", ogr.OFTReal),
                        ("res_sample_px", ogr.OFTReal), ("res_line_px", ogr.OFTReal),
                        ("rejected", ogr.OFTInteger)):
            lyr.CreateField(ogr.FieldDefn(name, t))
        ds.StartTransaction()
        for k in range(len(r)):
            f = ogr.Feature(lyr.GetLayerDefn())
            vals = [str(r.point_id[k]), str(r.image_id[k]), str(r.role[k]), float(r.sample[k]),
                    float(r.line[k]), float(r.sample_res[k]), float(r.line_res[k]),
                    int(r.rejected[k])]
            for j, v in enumerate(vals):
                if isinstance(v, float) and not np.isfinite(v):
                    continue
                f.SetField(j, v)
            j = idx[str(r.point_id[k])]
            g = ogr.Geometry(ogr.wkbPoint)
            g.AddPoint_2D(float(p.lon[j]), float(p.lat[j]))
            f.SetGeometry(g)
            lyr.CreateFeature(f)
        ds.CommitTransaction()
    return path


def _binned_figure(results: list[tuple[Any, str, str]], ids: list[str], coord: str) -> Any:
    """Binned mean residuals (sample and line components, px) per image along the CCD line
    (``coord="sample"``) or the flight line, one subplot per image; ``results``: (adjustment
    result, line style, legend prefix) overlaid."""
    fig = new_figure(figsize=(9, 1.6 * len(ids) + 0.6))
    for k, iid in enumerate(ids):
        ax = fig.add_subplot(len(ids), 1, k + 1)
        for rr, ls, prefix in results:
            r = rr.residuals
            m = (r.image_id == iid) & ~r.rejected & (r.role != "check")
            w, h = rr.image_sizes.get(iid, (None, None))
            x = r.sample[m] if coord == "sample" else r.line[m]
            hi = float((w if coord == "sample" else h) or (np.max(x) if x.size else 1.0))
            for comp, col, lab in ((r.sample_res, "tab:blue", "sample"),
                                   (r.line_res, "tab:red", "line")):
                c, mean, cnt = binned_means(x, comp[m], 0.0, hi, N_BINS)
                ax.plot(c, np.where(cnt > 0, mean, np.nan), color=col, ls=ls, marker=".",
                        label=prefix + lab)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylabel(f"{iid}\npx", fontsize=7)
        ax.tick_params(labelsize=7)
        if k == 0:
            ax.legend(fontsize=7 if len(results) == 1 else 6, loc="upper right",
                      ncol=len(results))
    fig.axes[-1].set_xlabel(f"{coord} (px)")
    return fig


def _residual_figure(res: Any, coord: str) -> Any:
    return _binned_figure([(res, "-", "")], list(res.models), coord)


def _attitude_figure(res: Any) -> Any | None:
    ids = [i for i, m in res.models.items() if hasattr(m, "attitude_angles")]
    if not ids or not res.initial_models:
        return None
    fig = new_figure(figsize=(9, 1.6 * len(ids) + 0.6))
    for k, iid in enumerate(ids):
        ax = fig.add_subplot(len(ids), 1, k + 1)
        m, m0 = res.models[iid], res.initial_models[iid]
        lines = np.linspace(0, m.height, 400)
        da = (m.attitude_angles(lines) - m0.attitude_angles(lines)) * m.focal_length
        for j, (lab, col) in enumerate((("roll", "tab:blue"), ("pitch", "tab:red"),
                                        ("yaw", "tab:green"))):
            ax.plot(lines, da[:, j] - np.mean(da[:, j]), color=col, label=lab)
        ax.set_ylabel(f"{iid}\npx", fontsize=7)
        ax.tick_params(labelsize=7)
        if k == 0:
            ax.legend(fontsize=7, loc="upper right")
    fig.axes[-1].set_xlabel("line (px)")
    return fig


def _section(rep: HtmlReport, res: Any) -> None:
    rep.heading(f"Model: {res.model}")
    s = res.summary()
    rep.table(["sigma0 (px)", "iterations", "converged", "observations", "rejected",
               "median |v| (px)"],
              [[res.sigma0, res.iterations, res.converged, s["n_observations"],
                s["n_rejected"], s["median_residual_px"]]], caption=res.reason)
    rows = []
    for name, tab in (("check", res.check_stats), ("control", res.control_stats)):
        for comp in ("X", "Y", "XY", "Z"):
            t = tab[comp]
            rows.append([name, comp, t["n"], t["mean"], t["std"], t["rmse"], t["max"]])
    rep.table(["points", "component", "n", "mean (m)", "std (m)", "RMSE (m)", "max (m)"], rows,
              caption="Ground differences estimated - published (X east, Y north, Z height); "
                      "like the seed's Tables I and IV")
    rows = []
    for iid, v in res.image_stats.items():
        o = res.orders.get(iid, {})
        rows.append([iid, res.sensors.get(iid, ""), v["n_obs"], v["n_rejected"],
                     v["rms_sample_px"], v["rms_line_px"],
                     " ".join(f"{k}={x}" for k, x in o.items())])
    rep.table(["image", "sensor", "obs", "rejected", "RMS sample (px)", "RMS line (px)",
               "orders"], rows, caption="Per-image residuals and adopted orders")
    rep.figure(_residual_figure(res, "sample"),
               caption="Mean residuals along the CCD line (cf. seed Figs. 2, 3, 9)")
    rep.figure(_residual_figure(res, "line"),
               caption="Mean residuals along the flight line (cf. seed Figs. 2, 3, 9)")
    fa = _attitude_figure(res)
    if fa is not None:
        rep.figure(fa, caption="Recovered attitude perturbation (adjusted - initial, mean "
                               "removed, px of image effect; cf. seed Fig. 10)")
    if getattr(res, "variance_components", None):
        rep.table(["image", "weight factor", "a posteriori sigma (px)"],
                  [[iid, v["weight_factor"], v["sigma_px"]]
                   for iid, v in res.variance_components.items()],
                  caption="Variance components per image (p_i = sigma_0^2 / sigma_i^2)")
    if res.jitter:
        rows = [[g, t["frequency_hz"], t["axis"], t["amplitude_rad"] * 1e6, t["phase_rad"]]
                for g, terms in res.jitter.items() for t in terms]
        rep.table(["pass", "frequency (Hz)", "axis", "amplitude (urad)", "phase (rad)"], rows,
                  caption="Pass-shared jitter (body axes, A sin(2 pi f t + phase))")
    if res.messages:
        rep.heading("Messages", 3)
        for m in res.messages:
            rep.paragraph(m, note=True)


def _comparison_figure(res: Any, other: Any, coord: str) -> Any:
    """Binned mean residuals of both models per image, overlaid (solid: ``res``, dashed:
    ``other``), along the CCD line (``coord="sample"``) or the flight line."""
    return _binned_figure([(res, "-", f"{res.model} "), (other, "--", f"{other.model} ")],
                          [i for i in res.models if i in other.models], coord)


def _comparison(rep: HtmlReport, res: Any, other: Any) -> None:
    rep.heading(f"Side by side: {res.model} vs {other.model}")
    rows = []
    for rr in (res, other):
        s = rr.summary()
        rows.append([rr.model, rr.sigma0, s["median_residual_px"], s["n_rejected"],
                     rr.check_stats["XY"]["rmse"], rr.check_stats["Z"]["rmse"],
                     rr.check_stats["XY"]["n"]])
    rep.table(["model", "sigma0 (px)", "median |v| (px)", "rejected", "check RMSE XY (m)",
               "check RMSE Z (m)", "check points"], rows,
              caption="Both models on the same observations and control")
    rep.figure(_comparison_figure(res, other, "sample"),
               caption=f"Mean residuals along the CCD line, {res.model} (solid) and "
                       f"{other.model} (dashed) (cf. seed Figs. 2, 3, 9)")
    rep.figure(_comparison_figure(res, other, "line"),
               caption=f"Mean residuals along the flight line, {res.model} (solid) and "
                       f"{other.model} (dashed) (cf. seed Figs. 2, 3, 9)")


def write_report(res: Any, path: str, *, other: Any = None) -> str:
    """The HTML report of ``res``; with ``other`` (e.g. the RFM affine baseline) a side-by-side
    comparison (table, overlaid residual curves) first, then each model's own section."""
    rep = HtmlReport("egsm block adjustment", subtitle=res.model if other is None else
                     f"{res.model} vs {other.model}")
    if other is not None:
        _comparison(rep, res, other)
    _section(rep, res)
    if other is not None:
        _section(rep, other)
    return rep.write(path)
