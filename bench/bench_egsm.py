"""EGSM recovery from every real RPC file in ../shared/data/rpc: Table III accuracy and timings.

For each RPC model (multi-model containers: the first model, as SOURCES.md counts them):
diagnostics class, recovery time, f, y0, Table III statistics (101 x 101 x 3 checkpoints over
the image: RMSE / max |line| and |sample| differences EGSM - RPC, px) and evaluation time.
Summary over the level-1 push-broom files (class ``pushbroom-l1`` or ``inconsistent``, not crop
refits): median RMSE, share within the paper's worst Table III row (RMSE <= 0.005 px, |max| <=
0.066 px), and |max| of the files passing the diagnostics.

Run alone: ``.venv/bin/python bench/bench_egsm.py [--limit N] [--tsv out.tsv]``.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SHARED = HERE.parent.parent / "shared" / "data" / "rpc"


def rpc_files() -> list[str]:
    """Relative paths of the files VERIFY.tsv lists with a parsed RPC."""
    verify = SHARED / "VERIFY.tsv"
    if not verify.exists():
        return []
    out = []
    with open(verify, newline="") as fh:
        for row in csv.DictReader(fh, delimiter="\t"):
            if (row.get("gdal") or "").startswith("RPC ok") or (row.get("ours") or "") == "ok":
                out.append(row["path"])
    return sorted(set(out))


def models(limit: int | None = None):
    """Yield (relative path, RPCModel or exception) for every file (first model of containers
    with more than two models)."""
    from egsm.core.rpc.io import read_rpc_sources
    from egsm.core.rpc.model import RPCModel

    for k, rel in enumerate(rpc_files()):
        if limit is not None and k >= limit:
            break
        try:
            srcs = read_rpc_sources(SHARED / rel)
        except Exception as exc:  # noqa: BLE001 - reported in the table
            yield rel, exc
            continue
        if len(srcs) > 2:
            srcs = srcs[:1]
        for i, src in enumerate(srcs):
            name = rel if len(srcs) == 1 else f"{rel}#{i}"
            try:
                yield name, RPCModel.from_gdal_metadata(
                    src.metadata, width=src.width, height=src.height, sensor=src.sensor,
                    source=str(src.path), fmt=src.fmt, extras=src.extras)
            except Exception as exc:  # noqa: BLE001
                yield name, exc


def vendor_row(rel: str, rpc, model) -> dict | None:
    """EGSM vs vendor metadata (seed Fig. 7) when the file has an ephemeris, else None."""
    from egsm.core.egsm.vendor_meta import (
        compare_with_vendor,
        find_vendor_metadata,
        read_vendor_metadata,
    )
    from egsm.core.errors import EgsmError

    path = find_vendor_metadata(getattr(rpc, "source", None))
    if path is None:
        return None
    try:
        c = compare_with_vendor(model, read_vendor_metadata(path), rpc)
    except EgsmError as exc:
        return {"file": rel, "error": str(exc)[:120]}
    return {"file": rel, "kind": c.kind, "f_ppm": c.f_diff_ppm, "y0_px": c.y0_diff_px,
            "along": c.position_rms_aca_m[0], "across": c.position_rms_aca_m[1],
            "radial_mean": c.position_mean_aca_m[2], "radial": c.position_rms_aca_m[2],
            "att": c.attitude_rms_arcsec, "vendor_rpc_m": c.vendor_vs_rpc_m,
            "timing": "vendor" if c.timing.startswith("vendor") else "fitted"}


#: Files with vendor ephemeris whose RPC VERIFY.tsv does not count (PHR system products):
#: compared with the vendor metadata only, not in the level-1 statistics.
VENDOR_ONLY = (
    "pleiades/shareloc/dimap_v1_full_metadata/PHRDIMAP_P1BP--2017030824934340CP.XML",
    "pleiades/shareloc/dimap_v1_full_metadata/PHRDIMAP_P1BP--2018122638935449CP.XML",
)


def vendor_only_rows() -> list[dict]:
    from egsm.core.egsm.recover import recover_egsm
    from egsm.core.errors import EgsmError
    from egsm.core.rpc.model import RPCModel

    out = []
    for rel in VENDOR_ONLY:
        if not (SHARED / rel).exists():
            continue
        try:
            rpc = RPCModel.read(SHARED / rel)
            r = vendor_row(rel, rpc, recover_egsm(rpc))
        except EgsmError as exc:
            r = {"file": rel, "error": str(exc)[:120]}
        if r:
            out.append(r)
    return out


def vendor_table(vrows: list[dict]) -> list[str]:
    out = ["## EGSM vs vendor metadata (seed Fig. 7)", "",
           "Position differences vendor - EGSM in the EGSM's orbital frame (RMS over 101 lines, "
           "m); radial also as mean; attitude: RMS roll/pitch/yaw of the rotation between the "
           "EGSM's and the vendor's lines of sight (arcsec, Maxar only); vendor-RPC: distance "
           "of the vendor camera model's ground points from the RPC's (m). timing: vendor line "
           "time, or fitted to the nearest orbit points.", "",
           "| file | kind | df ppm | dy0 px | along m | across m | radial m (mean) | att r/p/y "
           "arcsec | vendor-RPC m | timing |", "|" + "---|" * 10]
    for r in vrows:
        if "error" in r:
            out.append(f"| {r['file']} | error: {r['error']} |" + " |" * 8)
            continue
        att = "/".join(_fmt(v, ".2f") for v in r["att"]) if any(
            isinstance(v, float) and math.isfinite(v) for v in r["att"]) else ""
        out.append(f"| {r['file']} | {r['kind']} | {_fmt(r['f_ppm'], '.0f')} | "
                   f"{_fmt(r['y0_px'], '.1f')} | {_fmt(r['along'], '.2f')} | "
                   f"{_fmt(r['across'], '.2f')} | {_fmt(r['radial'], '.1f')} "
                   f"({_fmt(r['radial_mean'], '.1f')}) | {att} | "
                   f"{_fmt(r['vendor_rpc_m'], '.1f')} | {r['timing']} |")
    return out


def run_one(rel: str, rpc) -> dict:
    from egsm.core.egsm.diagnostics import rpc_diagnostics
    from egsm.core.egsm.evaluate import evaluate_egsm
    from egsm.core.egsm.recover import recover_egsm
    from egsm.core.errors import EgsmError

    row: dict = {"file": rel, "sensor": getattr(rpc, "sensor", None) or ""}
    if isinstance(rpc, Exception):
        row.update(cls="unreadable", error=str(rpc)[:120])
        return row
    w, h = rpc.raster_size()
    row["size"] = f"{w}x{h}"
    try:
        t = time.perf_counter()
        model = recover_egsm(rpc)
        row["t_recover_s"] = time.perf_counter() - t
    except EgsmError as exc:
        try:
            d = rpc_diagnostics(rpc)
            row["cls"] = d.classification
            row["crop"] = d.crop_refit
        except EgsmError:
            row["cls"] = "error"
        row["error"] = str(exc)[:160]
        return row
    except Exception as exc:  # noqa: BLE001 - a bug: reported, the run goes on
        row.update(cls="BUG", error=f"{type(exc).__name__}: {exc}"[:160])
        return row
    rec = model.meta["recovery"]
    row.update(cls=rec["class"], crop=rec["diagnostics"]["crop_refit"], f=model.focal_length,
               y0=model.principal_point[1], n_a=rec["attitude_order"],
               a2=rec["ccd_bending_px"], miss_m=rec["diagnostics"]["los_miss_max_m"],
               curv_px=rec["diagnostics"]["ray_curvature_max_px"],
               f_ok=rec["f_reliable"], y0_ok=rec["y0_reliable"])
    t = time.perf_counter()
    st = evaluate_egsm(model, rpc)
    row["t_eval_s"] = time.perf_counter() - t
    try:
        row["vendor"] = vendor_row(rel, rpc, model)
    except Exception as exc:  # noqa: BLE001 - a bug: reported, the run goes on
        row["vendor"] = {"file": rel, "error": f"{type(exc).__name__}: {exc}"[:120]}
    row.update(rmse_l=st.rmse_line, rmse_s=st.rmse_sample,
               max_l=max(abs(st.min_line), abs(st.max_line)),
               max_s=max(abs(st.min_sample), abs(st.max_sample)), failed=st.n_failed,
               paper=st.meets_paper())
    return row


def _fmt(v, spec: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return format(v, spec)


def summarise(rows: list[dict]) -> list[str]:
    l1 = [r for r in rows if r.get("cls") in ("pushbroom-l1", "inconsistent")
          and not r.get("crop")]
    for r in l1:  # refused inconsistent RPCs count as failures
        r.setdefault("rmse_l", math.inf)
        r.setdefault("rmse_s", math.inf)
        r.setdefault("paper", False)
    passing = [r for r in l1 if r["cls"] == "pushbroom-l1"]
    out = []
    if l1:
        rmse = np.array([max(r["rmse_l"], r["rmse_s"]) for r in l1])
        rmse = np.where(np.isfinite(rmse), rmse, np.inf)
        paper = np.array([bool(r["paper"]) for r in l1])
        out.append(f"- level-1 push-broom files (not crop refits): {len(l1)}; median RMSE "
                   f"{np.median(rmse):.5f} px; within the paper's worst row (RMSE <= 0.005, "
                   f"|max| <= 0.066 px): {paper.sum()} ({100 * paper.mean():.1f} %)")
    if passing:
        mx = np.array([max(r.get("max_l", math.inf), r.get("max_s", math.inf)) for r in passing])
        out.append(f"- files passing the diagnostics: {len(passing)}; worst |max| "
                   f"{mx.max():.4f} px; within 0.05 px: {(mx <= 0.05).sum()}")
    tr = [r["t_recover_s"] for r in rows if "t_recover_s" in r]
    if tr:
        out.append(f"- recovery time per image: median {np.median(tr):.3f} s, max "
                   f"{np.max(tr):.3f} s ({len(tr)} recoveries)")
    cls: dict[str, int] = {}
    for r in rows:
        cls[r.get("cls", "?")] = cls.get(r.get("cls", "?"), 0) + 1
    out.append("- classes: " + ", ".join(f"{k} {v}" for k, v in sorted(cls.items())))
    return out


def table(rows: list[dict]) -> list[str]:
    head = ("| file | sensor | size | class | f px | y0 px | RMSE l | RMSE s | max l | max s "
            "| t rec s |")
    out = [head, "|" + "---|" * 11]
    for r in rows:
        out.append(
            f"| {r['file']} | {r.get('sensor', '')} | {r.get('size', '')} | {r.get('cls', '')}"
            f"{' crop' if r.get('crop') else ''} | {_fmt(r.get('f'), '.1f')} | "
            f"{_fmt(r.get('y0'), '.1f')} | {_fmt(r.get('rmse_l'), '.4f')} | "
            f"{_fmt(r.get('rmse_s'), '.4f')} | {_fmt(r.get('max_l'), '.4f')} | "
            f"{_fmt(r.get('max_s'), '.4f')} | {_fmt(r.get('t_recover_s'), '.3f')} |")
    return out


def run(limit: int | None = None, tsv: str | None = None) -> str:
    """Markdown section for bench/results.md."""
    rows = []
    if not SHARED.exists():
        return ("## EGSM recovery (bench/bench_egsm.py)\n\n"
                "../shared/data/rpc not present: skipped.\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for rel, rpc in models(limit):
            rows.append(run_one(rel, rpc))
    vrows = [r.pop("vendor") for r in rows if r.get("vendor")]
    vrows += vendor_only_rows()
    if tsv:
        keys = sorted({k for r in rows for k in r})
        with open(tsv, "w", newline="") as fh:
            wr = csv.DictWriter(fh, keys, delimiter="\t")
            wr.writeheader()
            wr.writerows(rows)
    parts = ["## EGSM recovery from RPCs (bench/bench_egsm.py; Table III protocol, all real "
             "files)", ""]
    parts += summarise(rows)
    parts += ["", *table(rows), ""]
    if vrows:
        parts += [*vendor_table(vrows), ""]
    return "\n".join(parts)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--tsv", default=None)
    a = ap.parse_args()
    print(run(a.limit, a.tsv))
