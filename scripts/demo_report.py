"""The demo's final step: accuracy against the simulator's truth, result layers and report.html.

Usage: ``demo_report.py <demo folder>`` (the folder ``scripts/demo.sh`` fills). Reads only the
stage outputs and the simulator's ``truth/`` folders, measures

- Table III: each recovered EGSM against its vendor RPC (the paper's protocol),
- Tables I/IV: check-point errors of the RFM affine and EGSM self-calibration adjustments,
- image-space accuracy against the truth: true ground points projected by the vendor RPCs, the
  RFM affine models and the adjusted EGSMs, against their noise-free true image coordinates,
- the regenerated RPC / correction-grid fits, and the ortho misregistration of the rendered pair
  against the truth orthophoto (vendor RPC, refined RPC alone, refined RPC + grid),

then copies the adjustment's result layers (``points.gpkg``, ``tie_points.gpkg``,
``residuals.gpkg``) and writes ``report.html`` and ``figures.txt`` into ``<demo>/results``.
"""

from __future__ import annotations

import csv
import glob
import json
import os
import shutil
import sys
from collections import defaultdict

import numpy as np
from osgeo import gdal

from egsm.core import RPCModel
from egsm.core.adjustment.rfm_affine import RpcAffineModel
from egsm.core.egsm import EgsmModel, evaluate_egsm
from egsm.core.fileio import atomic_output, atomic_write_text
from egsm.core.ortho.measure import measure_misregistration
from egsm.core.report import HtmlReport, new_figure

ARCSEC = np.pi / 180 / 3600


def read_csv(path: str) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def image_paths(block: str) -> dict[str, str]:
    out = {}
    for row in read_csv(os.path.join(block, "images.csv")):
        p = row["path"]
        out[row["image_id"]] = p if os.path.isabs(p) else os.path.join(block, p)
    return out


def load_rfm(path: str) -> RpcAffineModel:
    d = json.load(open(path, encoding="utf-8"))
    rpc = RPCModel.from_gdal_metadata(d["rpc"], width=d["width"], height=d["height"])
    return RpcAffineModel(d["image_id"], rpc, tuple(d["affine"]["a"] + d["affine"]["b"]),
                          int(d["width"]), int(d["height"]))


def adjusted_models(folder: str) -> dict[str, object]:
    models: dict[str, object] = {}
    for p in glob.glob(os.path.join(folder, "*_egsm.json")):
        m = EgsmModel.read_json(p)
        models[m.image_id] = m
    for p in glob.glob(os.path.join(folder, "*_rpc_affine.json")):
        m = load_rfm(p)
        models[m.image_id] = m
    for p in glob.glob(os.path.join(folder, "*_RPC.TXT")):
        iid = os.path.basename(p)[: -len("_RPC.TXT")]
        models.setdefault(iid, RPCModel.read(p))
    return models


def check_stats(points_csv: str) -> dict[str, dict[str, float]]:
    """Tables I/IV: mean, std, RMSE of the check-point errors X (east), Y (north), XY, Z (m)."""
    rows = [r for r in read_csv(points_csv) if r["role"] == "check" and r["d_e_m"]]
    d = np.array([[float(r["d_e_m"]), float(r["d_n_m"]), float(r["d_u_m"])] for r in rows])
    if d.size == 0:
        return {}
    xy = np.hypot(d[:, 0], d[:, 1])
    out = {}
    for name, v in (("X", d[:, 0]), ("Y", d[:, 1]), ("XY", xy), ("Z", d[:, 2])):
        out[name] = {"mean": float(v.mean()), "std": float(v.std()),
                     "rmse": float(np.sqrt(np.mean(v * v))), "n": int(v.size)}
    return out


def truth_accuracy(block: str, models: dict[str, object]) -> dict[str, float]:
    """RMS (px, 2-D) per image of model(true ground) - true image coordinates."""
    pts = {r["point_id"]: r for r in read_csv(os.path.join(block, "truth", "points.csv"))}
    obs = defaultdict(list)
    for r in read_csv(os.path.join(block, "truth", "observations.csv")):
        obs[r["image_id"]].append(r)
    out = {}
    for iid, rows in obs.items():
        if iid not in models:
            continue
        p = [pts[r["point_id"]] for r in rows]
        lon = np.array([float(q["lon"]) for q in p])
        lat = np.array([float(q["lat"]) for q in p])
        h = np.array([float(q["height"]) for q in p])
        s, line = models[iid].project(lon, lat, h)
        ts = np.array([float(r["sample"]) for r in rows])
        tl = np.array([float(r["line"]) for r in rows])
        out[iid] = float(np.sqrt(np.nanmean((s - ts) ** 2 + (line - tl) ** 2)))
    return out


def copy_layers(adjust: str, results: str) -> None:
    """The adjustment's result layers (points.gpkg, tie_points.gpkg, residuals.gpkg: written by
    ``AdjustmentResult.write``) into the results folder the QGIS project is built from."""
    for name in ("points.gpkg", "tie_points.gpkg", "residuals.gpkg"):
        src = os.path.join(adjust, name)
        if os.path.exists(src):
            with atomic_output(os.path.join(results, name)) as tmp:
                shutil.copyfile(src, tmp)


def residual_figure(rfm: str, egsm: str, axis: str, title: str):
    """Figs. 2/3 (RFM affine) and 9/10 style: binned mean residuals along the CCD (sample) or
    the flight line (line), per image, RFM affine vs EGSM side by side."""
    fig = new_figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2, sharey=True)
    models = (("RFM affine", rfm), ("EGSM self-calibration", egsm))
    for ax, (label, folder) in zip(axes, models, strict=True):
        rows = [r for r in read_csv(os.path.join(folder, "residuals.csv")) if r["rejected"] == "0"]
        by_img = defaultdict(list)
        for r in rows:
            by_img[r["image_id"]].append(r)
        for iid, rr in sorted(by_img.items()):
            x = np.array([float(r[axis]) for r in rr])
            comp = "res_line_px" if axis == "sample" else "res_sample_px"
            y = np.array([float(r[comp]) for r in rr])
            edges = np.linspace(x.min(), x.max(), 41)
            idx = np.clip(np.digitize(x, edges) - 1, 0, 39)
            cnt = np.bincount(idx, minlength=40)
            mean = np.bincount(idx, y, minlength=40) / np.maximum(cnt, 1)
            mid = 0.5 * (edges[1:] + edges[:-1])
            ax.plot(mid[cnt > 3], mean[cnt > 3], lw=1.2, label=iid)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title(label)
        ax.set_xlabel(f"{axis} (px)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(("line" if axis == "sample" else "sample") + " residual, bin mean (px)")
    axes[1].legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    return fig


def attitude_figure(recovery: str, egsm: str, block: str):
    """Figs. 9/10: recovered roll/pitch perturbations (adjusted - recovered EGSM attitude) per
    image against the simulated jitter (truth, shifted to zero mean per image)."""
    fig = new_figure(figsize=(11, 5))
    axes = fig.subplots(2, 1, sharex=True)
    for p in sorted(glob.glob(os.path.join(egsm, "*_egsm.json")))[:3]:
        adj = EgsmModel.read_json(p)
        base_p = os.path.join(recovery, f"{adj.image_id}_egsm.json")
        if not os.path.exists(base_p):
            continue
        base = EgsmModel.read_json(base_p)
        lines = np.linspace(0, adj.height, 800)
        d = (adj.attitude_angles(lines) - base.attitude_angles(lines)) / ARCSEC
        tru = read_csv(os.path.join(block, "truth", f"{adj.image_id}_attitude.csv"))
        tl = np.array([float(r["line"]) for r in tru])
        for k, ax in enumerate(axes):
            (ln,) = ax.plot(lines, d[:, k] - d[:, k].mean(), lw=1.2,
                            label=f"{adj.image_id} recovered")
            j = np.array([float(r[f"jitter_{('roll', 'pitch')[k]}_rad"]) for r in tru]) / ARCSEC
            ax.plot(tl, j - j.mean(), "--", lw=0.8, color=ln.get_color(),
                    label=f"{adj.image_id} simulated jitter")
    for k, ax in enumerate(axes):
        ax.set_ylabel(f"{('roll', 'pitch')[k]} (arcsec)")
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("line (px)")
    axes[0].legend(fontsize=7, ncol=3)
    fig.suptitle("Recovered attitude perturbations vs simulated jitter (zero-mean per image)")
    return fig


def main(out: str) -> int:
    results = os.path.join(out, "results")
    block, pair = os.path.join(out, "block"), os.path.join(out, "pair")
    figures: list[str] = []
    rep = HtmlReport("egsm demo: EGSM recovery, block adjustment, RPC regeneration, ortho",
                     subtitle=f"demo folder {out}")
    rep.paragraph("Simulated ZY-3-like block (two strips x forward/nadir/backward cameras, "
                  "platform jitter ~1 px, CCD segment deformation ~0.6 px, 0.3 px image noise, "
                  "1% gross tie errors) and a rendered agile stereo pair; vendor RPCs fitted "
                  "to nominal (jitter-free) models, as a vendor would."
                  " All figures are measured against the "
                  "simulator's truth.")

    # Table III
    vendor = {iid: RPCModel.read(p) for iid, p in image_paths(block).items()}
    rows, worst = [], 0.0
    for iid, rpc in sorted(vendor.items()):
        m = EgsmModel.read_json(os.path.join(out, "recovery", f"{iid}_egsm.json"))
        st = evaluate_egsm(m, rpc).as_row()
        rows.append([iid, m.focal_length, m.principal_point[1], st["rmse_line"], st["min_line"],
                     st["max_line"], st["rmse_sample"], st["min_sample"], st["max_sample"]])
        worst = max(worst, st["rmse_line"], st["rmse_sample"])
    rep.heading("Table III: EGSM recovered from the vendor RPCs")
    rep.table(["image", "f (px)", "y0 (px)", "RMSE line", "min line", "max line", "RMSE sample",
               "min sample", "max sample"], rows,
              caption="EGSM vs RPC, 101 x 101 points x 3 height planes (px)")
    figures.append(f"EGSM fit to the vendor RPCs (Table III): worst RMSE {worst:.1e} px")

    # Tables I/IV and truth accuracy
    tables = {}
    acc = {"vendor RPC": truth_accuracy(block, vendor)}
    for label, folder in (("RFM affine", "adjust_rfm"), ("EGSM self-calibration", "adjust_egsm")):
        tables[label] = check_stats(os.path.join(out, folder, "points.csv"))
        acc[label] = truth_accuracy(block, adjusted_models(os.path.join(out, folder)))
    rep.heading("Tables I / IV: check points (m)")
    rows = []
    for label, t in tables.items():
        for comp in ("X", "Y", "XY", "Z"):
            if comp in t:
                rows.append([label, comp, t[comp]["mean"], t[comp]["std"], t[comp]["rmse"],
                             t[comp]["n"]])
    rep.table(["model", "component", "mean", "std", "RMSE", "n"], rows)
    sig = {}
    for label, folder in (("RFM affine", "adjust_rfm"), ("EGSM self-calibration", "adjust_egsm")):
        rr = [r for r in read_csv(os.path.join(out, folder, "residuals.csv"))
              if r["rejected"] == "0"]
        v = np.array([[float(r["res_sample_px"]), float(r["res_line_px"])] for r in rr])
        sig[label] = float(np.sqrt(np.mean(v * v)))
    rep.heading("Image-space accuracy against the truth (px)")
    ids = sorted(vendor)
    rep.table(["model", "residual RMS (px)"] + ids,
              [[k, sig.get(k)] + [v.get(i) for i in ids] for k, v in acc.items()],
              caption="RMS of model(true ground point) - true image coordinate, per image; "
                      "residual RMS = adjustment residuals per coordinate")
    for label in ("RFM affine", "EGSM self-calibration"):
        t = tables.get(label, {})
        figures.append(
            f"{label}: residual RMS {sig[label]:.3f} px, check RMSE XY {t['XY']['rmse']:.2f} m, "
            f"Z {t['Z']['rmse']:.2f} m, vs truth {np.mean(list(acc[label].values())):.3f} px "
            f"(vendor RPC {np.mean(list(acc['vendor RPC'].values())):.2f} px)")
    rep.heading("Figs. 2, 3, 9, 10: residuals along the CCD and the flight line")
    rep.figure(residual_figure(os.path.join(out, "adjust_rfm"), os.path.join(out, "adjust_egsm"),
                               "sample", "Line residuals along the CCD"),
               caption="RFM affine leaves the CCD segment deformation; EGSM absorbs it")
    rep.figure(residual_figure(os.path.join(out, "adjust_rfm"), os.path.join(out, "adjust_egsm"),
                               "line", "Sample residuals along the flight line"),
               caption="RFM affine leaves the attitude jitter; EGSM absorbs it")
    rep.figure(attitude_figure(os.path.join(out, "recovery"), os.path.join(out, "adjust_egsm"),
                               block), caption="Recovered attitude perturbations")

    # regeneration
    rep.heading("Regenerated RPCs and correction grids")
    rows = []
    for folder in ("regen", "pair_regen"):
        p = os.path.join(out, folder, "regeneration.json")
        for r in json.load(open(p, encoding="utf-8")) if os.path.exists(p) else []:
            rows.append([r["image_id"], r["check_rms_px"], r["check_max_px"], r["grid_written"],
                         r["final_rms_px"], r["final_max_px"]])
    rep.table(["image", "RPC alone RMS", "RPC alone max", "grid", "RPC+grid RMS",
               "RPC+grid max"], rows, caption="vs the adjusted EGSM on an independent grid (px)")
    if rows:
        figures.append("regenerated RPC (+grid) vs adjusted EGSM: worst RMS "
                       f"{max(r[4] for r in rows):.3f} px ({sum(bool(r[3]) for r in rows)} grids)")

    # ortho misregistration
    truth = gdal.Open(os.path.join(pair, "truth", "orthophoto.tif")).ReadAsArray().astype(float)
    rows = []
    for iid in sorted(image_paths(pair)):
        for label, suffix in (("vendor RPC", "_vendor_ortho"), ("refined RPC", "_refined_nogrid"
                              "_ortho"), ("refined RPC + grid", "_ortho")):
            p = os.path.join(results, f"{iid}{suffix}.tif")
            if not os.path.exists(p):
                continue
            a = gdal.Open(p).ReadAsArray().astype(float)
            m = measure_misregistration(truth, a, window=128, smooth_sigma=1.0)
            rows.append([iid, label, m.rms, m.max, m.n])
    rep.heading("Ortho misregistration against the truth orthophoto (px)")
    rep.table(["image", "geometry", "RMS", "max", "windows"], rows,
              caption="local shifts by correlation, 128 px windows")
    for iid in sorted({r[0] for r in rows}):
        d = {r[1]: r for r in rows if r[0] == iid}
        figures.append(f"ortho {iid} vs truth: RPC+grid {d['refined RPC + grid'][2]:.3f} px RMS "
                       f"(max {d['refined RPC + grid'][3]:.3f}), refined RPC alone "
                       f"{d['refined RPC'][2]:.2f}, vendor RPC {d['vendor RPC'][2]:.2f}")
    rep.paragraph("Stage reports: recovery/report.html, adjust_rfm/report.html, "
                  "adjust_egsm/report.html.", note=True)
    copy_layers(os.path.join(out, "adjust_egsm"), results)
    rep.write(os.path.join(results, "report.html"))
    atomic_write_text(os.path.join(results, "figures.txt"),
                      "".join(f"demo: {f}\n" for f in figures))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
