"""Using a refined RPC and its correction grid with tools that only speak RFM.

- :func:`project_with_grid`: ground -> true image coordinates (RPC + grid).
- :func:`correct_image_points`: measured (true) image points <-> RPC-consistent coordinates: a
  tool that only evaluates the plain RPC gets exact results when it is fed the RPC-consistent
  coordinates of the measurements (and its outputs are converted back).
- :func:`resample_through_grid`: the seed paper's "resample the imagery": one GDAL resampling of
  the level-1 image so that the refined RPC *alone* describes the output.
- :func:`write_image_with_rpc`: a VRT (referencing the input pixels) or GeoTIFF copy carrying
  the refined RPC in its RPC metadata, for plain GDAL tools (``gdalwarp -rpc``).

Convention (:mod:`.grid`): ``true = RPC(ground) + grid(RPC(ground))``; GDAL pixel coordinates.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..errors import InputError
from ..feedback import Feedback, ensure_feedback
from .grid import CorrectionGrid, grid_from_any

__all__ = [
    "correct_image_points",
    "correct_points_csv",
    "project_with_grid",
    "resample_through_grid",
    "write_image_with_rpc",
]

#: ``direction`` values of :func:`correct_image_points`.
DIRECTIONS = ("to_rpc", "to_true")


def _split(model: Any, grid: Any = None) -> tuple[Any, CorrectionGrid | None]:
    """(plain RPC, grid) from an RPC with a grid attached, an (rpc, grid) pair or rpc + grid."""
    if isinstance(model, tuple):
        if len(model) != 2:
            raise InputError("expected an RPC model with a grid, or a pair (rpc, grid).")
        model, grid = model
    g = grid_from_any(grid) if grid is not None else getattr(model, "correction_grid", None)
    plain = model.with_correction_grid(None) if getattr(model, "correction_grid", None) else model
    return plain, g


def project_with_grid(
    rpc: Any, grid: Any, lon: Any, lat: Any, h: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Ground (lon, lat deg, h ellipsoidal m) -> true image (sample, line) px = RPC + grid(RPC).

    ``rpc``: an RPCModel (with or without a grid attached); ``grid``: CorrectionGrid, path, or
    ``None`` to use the one attached to ``rpc``.
    """
    plain, g = _split(rpc, grid)
    if hasattr(h, "heights"):  # a height source: heights at the ground points
        lon, lat = np.broadcast_arrays(np.asarray(lon, float), np.asarray(lat, float))
        h = np.asarray(h.heights(lon, lat), float)
    s, l_ = plain.project(lon, lat, h)
    if g is None:
        return s, l_
    return g.apply(s, l_, h if g.n_layers > 1 else None)


def correct_image_points(
    model: Any,
    sample: Any,
    line: Any,
    direction: str = "to_rpc",
    *,
    grid: Any = None,
    h: Any = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Convert image points between true (measured) and RPC-consistent coordinates.

    Args:
        model: an RPCModel with its grid attached, or a pair ``(rpc, grid)``; or an RPCModel and
            ``grid=``.
        sample, line: GDAL pixel coordinates (arrays broadcast together).
        direction: ``"to_rpc"``: measured (true) -> RPC-consistent ``r`` with
            ``r + grid(r) = measured`` (fixed point, converged to 1e-9 px); ``"to_true"``:
            RPC-consistent -> true, ``r + grid(r)``.
        h: ellipsoidal height (m) for height-layered grids (default: the middle layer height).

    Returns:
        (sample, line) arrays of the broadcast shape.
    """
    if direction not in DIRECTIONS:
        raise InputError(f"direction {direction!r} must be one of {DIRECTIONS}.")
    _, g = _split(model, grid)
    s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
    if g is None:
        return s.copy(), l_.copy()
    if direction == "to_true":
        return g.apply(s, l_, h)
    return g.remove(s, l_, h)


def write_image_with_rpc(
    image_path: str | os.PathLike,
    rpc: Any,
    out_path: str | os.PathLike,
    vrt: bool = True,
) -> str:
    """A raster carrying ``rpc`` (the plain RPC, no grid) as its RPC metadata.

    ``vrt=True``: a VRT referencing ``image_path``'s pixels (nothing copied); ``False``: a
    GeoTIFF copy. The name must end in ``.vrt`` / ``.tif``. The input image and its sidecars are
    never touched; the output carries the RPC in its own metadata (GDAL reads it before any
    ``_RPC.TXT``/``.RPB`` sidecar), so the old RPC of the input is not picked up.
    """
    out = os.fspath(out_path)
    low = out.lower()
    if vrt and not low.endswith(".vrt"):
        raise InputError(f"{out}: a VRT output needs a name ending in .vrt.")
    if not vrt and not low.endswith((".tif", ".tiff")):
        raise InputError(f"{out}: a GeoTIFF output needs a name ending in .tif.")
    src = os.fspath(image_path)
    if not os.path.exists(src):
        raise InputError(f"image {src} does not exist.")
    if os.path.exists(out) and os.path.samefile(src, out):
        raise InputError(f"{out}: would overwrite the input image; choose another name.")
    plain = rpc.with_correction_grid(None) if getattr(rpc, "correction_grid", None) else rpc
    from osgeo import gdal

    ds = gdal.OpenEx(src, gdal.OF_RASTER | gdal.OF_READONLY)
    if ds is None:
        raise InputError(f"GDAL cannot open {src}.")
    w, h = ds.RasterXSize, ds.RasterYSize
    ds = None
    if plain.width is None or plain.height is None:
        plain = plain.with_size(w, h)
    plain.write(out, source_raster=src)
    return out


def resample_through_grid(
    image_path: str | os.PathLike,
    rpc: Any,
    grid: Any,
    out_path: str | os.PathLike,
    *,
    resampling: str = "bilinear",
    nodata: float | None = 0,
    h: float | None = None,
    feedback: Feedback | None = None,
) -> str:
    """Resample the image through the grid so that the refined RPC alone describes the output.

    Output pixel at RPC coordinate ``r`` = input at ``r + grid(r)`` (one GDAL resampling through a
    destination geolocation array whose nodes are the grid's nodes, so GDAL's bilinear
    interpolation of them *is* the grid's bilinear interpolation). The output is a GeoTIFF of the
    input's size, bands and type carrying the plain refined RPC in its RPC tags. ``h``: height
    of the layer used for height-layered grids (default: the middle).
    """
    from ..ortho.warp import warp_by_inverse_map

    fb = ensure_feedback(feedback)
    plain, g = _split(rpc, grid)
    if g is None:
        raise InputError("resample_through_grid: no correction grid given.")
    from osgeo import gdal

    src = os.fspath(image_path)
    ds = gdal.OpenEx(src, gdal.OF_RASTER | gdal.OF_READONLY)
    if ds is None:
        raise InputError(f"GDAL cannot open {src}.")
    w, hh = ds.RasterXSize, ds.RasterYSize
    ds = None
    if plain.width is None or plain.height is None:
        plain = plain.with_size(w, hh)
    # geolocation nodes on the grid's own lattice when it is aligned to whole pixels (GDAL's
    # bilinear interpolation of identity + nodes is then exactly the grid's), else every pixel
    sp_s, sp_l = g.spacing
    s0, l0 = float(g.sample_nodes[0]), float(g.line_nodes[0])
    aligned = (float(sp_s).is_integer() and float(sp_l).is_integer() and s0 % sp_s == 0.0
               and l0 % sp_l == 0.0 and s0 <= 0.0 and l0 <= 0.0)
    step = (min(int(sp_s), 512), min(int(sp_l), 512)) if aligned else (1, 1)

    def fn(col: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return g.apply(col, row, h)

    warp_by_inverse_map(
        src, out_path, None, w, hh, fn, step=step, resampling=resampling, nodata=nodata,
        kernel_scale_one=True, rpc_metadata=plain.to_gdal_metadata(), feedback=fb,
    )
    return os.fspath(out_path)


def correct_points_csv(
    in_csv: str | os.PathLike,
    out_csv: str | os.PathLike,
    model: Any,
    direction: str = "to_rpc",
    *,
    sample_column: str = "sample",
    line_column: str = "line",
    grid: Any = None,
) -> dict[str, Any]:
    """:func:`correct_image_points` on a CSV table of image points (header line, any columns).

    The output CSV keeps every input column and adds ``sample_rpc,line_rpc`` (``to_rpc``) or
    ``sample_true,line_true`` (``to_true``), GDAL pixel coordinates (``%.6f``; empty where the
    input is not a number). Written atomically. Returns ``{"n_points", "max_correction_px"}``.
    """
    import csv
    import io

    from ..fileio import atomic_write_text

    src = os.fspath(in_csv)
    if not os.path.exists(src):
        raise InputError(f"point table {src} does not exist.")
    with open(src, newline="", encoding="utf-8-sig") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise InputError(f"point table {src} is empty (a header line is needed).")
    header = [h.strip() for h in rows[0]]
    for col in (sample_column, line_column):
        if col not in header:
            raise InputError(f"point table {src} has no column {col!r} (columns: "
                             f"{', '.join(header)}).")
    js, jl = header.index(sample_column), header.index(line_column)

    def num(row: list[str], j: int) -> float:
        try:
            return float(row[j])
        except (IndexError, ValueError):
            return float("nan")

    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    s = np.array([num(r, js) for r in body])
    l_ = np.array([num(r, jl) for r in body])
    cs, cl = correct_image_points(model, s, l_, direction, grid=grid)
    names = ("sample_rpc", "line_rpc") if direction == "to_rpc" else ("sample_true", "line_true")
    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(header + list(names))
    for r, a, b in zip(body, cs.tolist(), cl.tolist(), strict=True):
        wr.writerow(list(r) + [f"{a:.6f}" if np.isfinite(a) else "",
                               f"{b:.6f}" if np.isfinite(b) else ""])
    atomic_write_text(out_csv, buf.getvalue())
    d = np.hypot(cs - s, cl - l_)
    d = d[np.isfinite(d)]
    return {"n_points": int(len(body)), "max_correction_px": float(d.max()) if d.size else 0.0}
