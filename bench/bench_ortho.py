"""Orthorectification: egsm (RPC [+ grid] + DEM through one GDAL warp) vs ``gdalwarp -rpc -to
RPC_DEM=<dem>`` on the same output grid, in the same run; accuracy against the simulator's truth.

Cases
    - rendered pair (simulator, 2000 x 2000 px, true model with jitter and CCD deformation):
      timings, egsm vs gdalwarp difference without a grid, and misregistration against the
      truth orthophoto (windows of 128 px, sigma 1 px low-pass) for the vendor RPC, the RPC
      regenerated from the true model alone, and RPC + correction grid.
    - ZY-3-nadir-sized image (8192 x 8192 px, synthetic smooth texture on the simulated vendor
      RPC; DEM 3 arcsec): timings only.

gdalwarp is run in its exact mode (``-et 0``, the per-pixel RPC_DEM transform, what egsm
reproduces) and in its default approximate mode (``-et 0.125``: a linear approximation of the
transform over chunks, faster, up to ~0.1-0.2 px of geometric error). Both with ``-wo XSCALE=1
-wo YSCALE=1`` (nominal-size bilinear kernel, as egsm at the GSD).
"""

from __future__ import annotations

import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from osgeo import gdal


def _gdalwarp(image: str, dem: str, grid, out: str, et: str) -> float:
    xmin, ymin, xmax, ymax = grid.bounds
    cmd = ["gdalwarp", "-q", "-overwrite", "-rpc", "-to", f"RPC_DEM={dem}", "-t_srs",
           grid.crs_wkt, "-te", repr(xmin), repr(ymin), repr(xmax), repr(ymax), "-tr",
           repr(grid.resolution[0]), repr(grid.resolution[1]), "-r", "bilinear", "-et", et,
           "-wo", "XSCALE=1", "-wo", "YSCALE=1", "-dstnodata", "0", "-co", "TILED=YES",
           "-co", "COMPRESS=DEFLATE", image, out]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def _diff(a_path: str, b_path: str) -> tuple[float, float, float]:
    from egsm.core.ortho import measure_misregistration

    a = gdal.Open(a_path).ReadAsArray().astype(float)
    b = gdal.Open(b_path).ReadAsArray().astype(float)
    both = (a > 0) & (b > 0)
    m = measure_misregistration(a, b, 128)
    return float(np.abs(a - b)[both].mean()), m.rms, m.max


def _rendered_pair(tmp: Path) -> list[str]:
    from egsm.core.ortho import measure_misregistration, orthorectify
    from egsm.core.regen import regenerate_rpc
    from egsm.core.simulate import simulate_block

    block = simulate_block("rendered_pair", tmp / "pair", render=True, n_tie=50, n_gcp=2,
                           n_check=2)
    iid = block.image_ids[0]
    image = str(tmp / "pair" / "images" / f"{iid}.tif")
    dem = str(tmp / "pair" / "dem.tif")
    t = time.perf_counter()
    res = regenerate_rpc(block.true_model(iid), tmp / "pair" / "regen",
                         height_range=block.scenario.height_range)
    t_regen = time.perf_counter() - t
    tds = gdal.Open(str(tmp / "pair" / "truth" / "orthophoto.tif"))
    gt = tds.GetGeoTransform()
    w, h = tds.RasterXSize, tds.RasterYSize
    truth = tds.ReadAsArray().astype(float)
    kw = dict(crs=4326, resolution=(gt[1], -gt[5]),
              bounds=(gt[0], gt[3] + h * gt[5], gt[0] + w * gt[1], gt[3]), dem=dem)
    rows = []
    acc = {}
    for name, extra in (("vendor RPC", {}), ("refined RPC alone", {"rpc": res.rpc_path}),
                        ("refined RPC + grid", {"rpc": res.rpc_path, "grid": res.grid_path})):
        t = time.perf_counter()
        o = orthorectify(image, tmp / f"pair_{len(rows)}.tif", **kw, **extra)
        dt = time.perf_counter() - t
        m = measure_misregistration(truth, gdal.Open(o.path).ReadAsArray().astype(float), 128,
                                    smooth_sigma=1.0)
        acc[name] = (m.rms, m.max, m.n)
        rows.append((name, dt, o))
    lines = [
        f"Rendered pair {iid} (2000 x 2000 px), output = the truth orthophoto grid "
        f"({w} x {h} px, EPSG:4326). RPC regenerated from the true model in {t_regen:.1f} s: "
        f"{res.reason}.",
        "",
        "| geometry | egsm time (s) | map step (px) | vs truth RMS / max (px, windows) |",
        "|---|---|---|---|",
    ]
    for name, dt, o in rows:
        r, mx, n = acc[name]
        lines.append(f"| {name} | {dt:.2f} | {o.map_step_px} | {r:.3f} / {mx:.3f} ({n}) |")
    # gdalwarp on the same grid (vendor RPC: the image's own)
    ours = rows[0][2]
    lines += ["", "| tool (vendor RPC, no grid) | time (s) | mean abs diff vs egsm (DN) | "
              "shift vs egsm RMS / max (px) |", "|---|---|---|---|",
              f"| egsm orthorectify | {rows[0][1]:.2f} | - | - |"]
    for et in ("0", "0.125"):
        out = str(tmp / f"gdal_{et}.tif")
        tg = _gdalwarp(image, dem, ours.grid, out, et)
        d, sr, sm = _diff(ours.path, out)
        lines.append(f"| gdalwarp -rpc RPC_DEM -et {et} | {tg:.2f} | {d:.3f} | "
                     f"{sr:.4f} / {sm:.4f} |")
    return lines


def _zy3_large(tmp: Path) -> list[str]:
    from scipy import ndimage

    from egsm.core.ortho import orthorectify
    from egsm.core.regen import regenerate_rpc
    from egsm.core.simulate import simulate_block
    from egsm.core.simulate.block import write_raster_with_rpc

    block = simulate_block("zy3", tmp / "zy3", n_tie=100, n_gcp=2, n_check=2, n_strips=1)
    iid = "S1_NAD"
    rpc = block.vendor_rpc(iid)
    rng = np.random.default_rng(0)
    small = ndimage.gaussian_filter(rng.normal(0.0, 1.0, (2048, 2048)), 1.5)
    tex = ndimage.zoom(small, 4, order=1)
    img = np.clip(128 + 40 * tex / tex.std(), 1, 255).astype(np.uint8)
    image = str(tmp / "zy3_nad.tif")
    write_raster_with_rpc(image, rpc, img)
    dem = str(tmp / "zy3" / "dem.tif")
    res = regenerate_rpc(block.true_model(iid), tmp / "zy3" / "regen",
                         height_range=block.scenario.height_range)
    t = time.perf_counter()
    o = orthorectify(image, tmp / "zy3_ortho.tif", dem=dem)
    t_ours = time.perf_counter() - t
    t = time.perf_counter()
    og = orthorectify(image, tmp / "zy3_ortho_grid.tif", dem=dem, rpc=res.rpc_path,
                      grid=res.grid_path, bounds=o.grid.bounds)
    t_grid = time.perf_counter() - t
    lines = [
        "", f"ZY-3 nadir-sized image (8192 x 8192 px, synthetic pixels, vendor RPC), DEM 3\"; "
        f"output {o.grid.width} x {o.grid.height} px at {o.grid.resolution[0]:g} m "
        f"(EPSG:{o.grid.epsg}).", "",
        "| tool | time (s) | mean abs diff vs egsm (DN) | shift vs egsm RMS / max (px) |",
        "|---|---|---|---|",
        f"| egsm orthorectify, vendor RPC (map step {o.map_step_px} px) | {t_ours:.1f} | - | - |",
        f"| egsm orthorectify, refined RPC + grid (step {og.map_step_px} px) | {t_grid:.1f} | "
        "- | - |",
    ]
    for et in ("0", "0.125"):
        out = str(tmp / f"zy3_gdal_{et}.tif")
        tg = _gdalwarp(image, dem, o.grid, out, et)
        d, sr, sm = _diff(o.path, out)
        lines.append(f"| gdalwarp -rpc RPC_DEM -et {et} | {tg:.1f} | {d:.3f} | "
                     f"{sr:.4f} / {sm:.4f} |")
    return lines


def run() -> str:
    with tempfile.TemporaryDirectory(prefix="egsm_bench_ortho_") as d:
        tmp = Path(d)
        lines = ["## Orthorectification (bench/bench_ortho.py)", "",
                 "egsm: one GDAL warp through a destination geolocation array of the exact "
                 "output -> image map (RPC [+ grid] + DEM); gdalwarp: `-rpc -to RPC_DEM=dem`, "
                 "same output grid, bilinear. 2-core machine, wall times.", ""]
        lines += _rendered_pair(tmp)
        lines += _zy3_large(tmp)
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
