"""RPC projection / localization throughput: egsm vs GDAL's RPC transformer, same points, same run.

GDAL baseline: ``gdal.Transformer(ds, None, ['METHOD=RPC']).TransformPoints`` (what a Python user
gets). Points: image points uniform over the image normalisation box (+-1) at heights uniform over
the RPC height range, and their ground points. Our localization
converges to 1e-10 deg; GDAL's iterative inverse stops at its own threshold (~0.1 px); the residual
of each is reported in pixels through our forward model.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
from osgeo import gdal

from egsm.core.rpc.model import RPCModel

HERE = Path(__file__).resolve().parent
SHARED = HERE.parent.parent / "shared" / "data" / "rpc"
CASES = [
    "worldview3/asp_plot_stereo_pair_20220417/1040010074793300.xml",
    "worldview2/asp_stereo_pair_20140619/wv_mvp_1.xml",
    "pleiades/s2p_history/toulouse/RPC_PHR1A_P_201205071041566_SEN_IPU_20120529_1513-001.XML",
    "pleiades_neo/asp_plot_pair_20211107/RPC_PNEO3_202111071029126_PAN_trimmed.XML",
    "skysat/rpcm/20191015_073816_ssc1d3_0011_basic_l1a_panchromatic_dn_RPC.TXT",
]


def _model_files() -> list[Path]:
    return [SHARED / c for c in CASES if (SHARED / c).exists()]


def _time(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def bench_model(model: RPCModel, n: int, rng: np.random.Generator) -> dict[str, float]:
    # image points uniform over the image normalisation box, heights over the height range;
    # their ground points (our localization, checked by GDAL in the tests) feed the forward timing
    u, v = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    s0 = u * model.samp_scale + model.samp_off + 0.5
    l0 = v * model.line_scale + model.line_off + 0.5
    h = rng.uniform(*model.height_range, n)
    ref = model.localize_full(s0, l0, h)
    keep = ref.converged
    lon, lat, h = ref.lon[keep], ref.lat[keep], h[keep]
    n = lon.size
    w, hgt = model.raster_size()
    ds = gdal.GetDriverByName("MEM").Create("", w, hgt, 1)
    ds.SetMetadata(model.to_gdal_metadata(), "RPC")
    tr = gdal.Transformer(ds, None, ["METHOD=RPC"])
    ground = np.column_stack([lon, lat, h])
    model.project(lon[:10], lat[:10], h[:10])  # JIT warm-up (cached on disk after the first run)
    model.localize_full(np.full(3, 10.0), np.full(3, 10.0), np.full(3, model.height_off))
    t_ours = _time(lambda: model.project(lon, lat, h))
    t_gdal = _time(lambda: tr.TransformPoints(1, ground), repeat=2)
    s, line = model.project(lon, lat, h)
    pix = np.column_stack([s, line, h])
    t_loc = _time(lambda: model.localize_full(s, line, h))
    t_gloc = _time(lambda: tr.TransformPoints(0, pix), repeat=2)
    res = model.localize_full(s, line, h)
    gout = np.asarray(tr.TransformPoints(0, pix)[0])
    gs, gl = model.project(gout[:, 0], gout[:, 1], h)
    os.environ["EGSM_NO_NUMBA"] = "1"
    try:
        t_np = _time(lambda: model.project(lon, lat, h), repeat=1)
        t_nploc = _time(lambda: model.localize_full(s, line, h), repeat=1)
    finally:
        del os.environ["EGSM_NO_NUMBA"]
    err_ours = np.hypot(*(np.array(model.project(res.lon, res.lat, h)) - np.array([s, line])))
    return {
        "n": n,
        "project_mpts": n / t_ours / 1e6, "gdal_project_mpts": n / t_gdal / 1e6,
        "localize_mpts": n / t_loc / 1e6, "gdal_localize_mpts": n / t_gloc / 1e6,
        "numpy_project_mpts": n / t_np / 1e6, "numpy_localize_mpts": n / t_nploc / 1e6,
        "converged": float(res.converged.mean()),
        "ours_loc_err_px_max": float(np.nanmax(err_ours)),
        "gdal_loc_err_px_max": float(np.nanmax(np.hypot(gs - s, gl - line))),
        "gdal_loc_err_px_median": float(np.nanmedian(np.hypot(gs - s, gl - line))),
    }


def run(n: int = 2_000_000) -> str:
    rng = np.random.default_rng(0)
    lines = [
        "## RPC projection / localization (bench/bench_rpc.py)",
        "",
        f"{n:,} image points uniform over the image box (and their ground points), all heights; "
        "best of 3 (GDAL best of 2); "
        "M points/s; 2-core machine.",
        "",
        "| model | project | GDAL project | ratio | localize | GDAL localize | ratio | "
        "numpy project / localize | our loc. error max (px) | GDAL loc. error median / max (px) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for f in _model_files():
        model = RPCModel.read(f)
        r = bench_model(model, n, rng)
        lines.append(
            f"| {f.parent.name}/{f.name} | {r['project_mpts']:.1f} | {r['gdal_project_mpts']:.2f} "
            f"| {r['project_mpts'] / r['gdal_project_mpts']:.1f}x | {r['localize_mpts']:.2f} "
            f"| {r['gdal_localize_mpts']:.2f} | "
            f"{r['localize_mpts'] / r['gdal_localize_mpts']:.1f}x | "
            f"{r['numpy_project_mpts']:.1f} / {r['numpy_localize_mpts']:.2f} | "
            f"{r['ours_loc_err_px_max']:.1e} | {r['gdal_loc_err_px_median']:.1e} / "
            f"{r['gdal_loc_err_px_max']:.1e} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
