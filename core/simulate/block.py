"""Simulated blocks: points and observations from the true models, and the block exchange format.

Exchange format (every later egsm algorithm reads it; all CSV files UTF-8 with a header line)
    ``images.csv``        ``image_id,path,sensor`` - ``path`` relative to the block folder (a
                          size-only GeoTIFF carrying the vendor RPC in its RPC tags, or the
                          rendered GeoTIFF); ``sensor`` = camera name (images of one camera share
                          its calibration, e.g. both ZY-3 nadir images are ``ZY3-NAD``).
    ``observations.csv``  ``point_id,image_id,sample,line,sigma`` - measured image coordinates,
                          GDAL pixel convention ((0, 0) = top-left corner of the top-left pixel),
                          ``sigma`` = a priori standard deviation in px (the simulated noise,
                          floored at 0.01 px). Tie points, control and check points alike.
    ``points.csv``        ``point_id,lon,lat,height,role,sigma_xy,sigma_h`` - control/check
                          points only (``role`` = ``control`` | ``check``): WGS84 degrees,
                          ellipsoidal metres, sigmas in metres.
    ``dem.tif``           the terrain, WGS84 ellipsoidal heights (EPSG:4326 grid, Float32);
                          ``dem_egm96.tif`` (optional) the same as EGM96 orthometric heights.
    ``images/``           the image rasters.
    ``truth/``            ``block.json`` (scenario, options, every sensor's generating parameters:
                          camera f / principal point / CCD segments and deformation, orbit,
                          attitude incl. jitter and biases, line timing, vendor RPC and its fit
                          report, terrain), ``points.csv`` (true ground coordinates of every
                          point incl. tie points, published coordinates, role tie|control|check),
                          ``observations.csv`` (noise-free true image coordinates ``sample,line``,
                          the measured ``sample_obs,line_obs``, nominal-model coordinates, outlier
                          flag), ``<image_id>_orbit.csv`` (true projection centres/velocities
                          per 64 lines), ``<image_id>_attitude.csv`` (true platform roll, pitch,
                          yaw and their jitter part per 16 lines), ``orthophoto.tif`` (rendered
                          scenario).

Observations
    Ground points are drawn uniformly over the block region, heights from the analytic terrain, and
    projected through every image's **true** model; a point is observed in an image when its true
    coordinates are at least ``margin_px`` inside it. Tie points need >= 2 images; control and
    check points are chosen among the points seen by the most images (>= 2), spread by farthest-
    point sampling and alternated control/check. Measured coordinates = true + N(0, noise_px^2) per
    coordinate; with ``outlier_fraction`` > 0 that fraction of the **tie** observations gets a gross
    error of 5..30 px in a random direction (kept inside the image).
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
import uuid
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from osgeo import gdal

from ..dem import write_dem_geotiff
from ..errors import EgsmError, InputError
from ..feedback import Feedback, ensure_feedback
from ..fileio import atomic_write_text, jsonable
from ..rpc.fit import FitReport
from ..rpc.model import RPCModel
from .render import Texture, ortho_grid, render_image, render_orthophoto
from .scenarios import _S_NOISE, _S_POINTS, _S_TEXTURE, Scenario, _rng, build_scenario
from .sensor import PushbroomModel
from .terrain import write_terrain_dem
from .truth import BLOCK_JSON, FORMAT_VERSION, TRUTH_DIR, Observations, Points, SimulatedBlock
from .vendor import vendor_rpc

_log = logging.getLogger(__name__)

__all__ = ["simulate_block", "generate_points", "write_block"]


# ------------------------------------------------------------------------------------------------
# points and observations
# ------------------------------------------------------------------------------------------------
def _visibility(
    scenario: Scenario, lon: np.ndarray, lat: np.ndarray, h: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True (sample, line) per image (n_img, n) and the in-image mask."""
    n_img = len(scenario.images)
    s = np.full((n_img, lon.size), np.nan)
    l_ = np.full((n_img, lon.size), np.nan)
    for k, im in enumerate(scenario.images):
        s[k], l_[k] = im.true_model.project(lon, lat, h)
    w = np.array([im.width for im in scenario.images], float)[:, None]
    hh = np.array([im.height for im in scenario.images], float)[:, None]
    with np.errstate(invalid="ignore"):
        vis = (s >= margin) & (s <= w - margin) & (l_ >= margin) & (l_ <= hh - margin)
    return s, l_, vis


def _random_ground(scenario: Scenario, rng: np.random.Generator, n: int):
    lo0, la0, lo1, la1 = scenario.region
    lon = rng.uniform(lo0, lo1, n)
    lat = rng.uniform(la0, la1, n)
    return lon, lat, scenario.terrain.heights(lon, lat)


def _farthest_points(x: np.ndarray, y: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    """Indices of ``k`` well spread points (greedy farthest-point sampling)."""
    k = min(k, x.size)
    chosen = [start]
    d = np.hypot(x - x[start], y - y[start])
    for _ in range(1, k):
        j = int(np.argmax(d))
        chosen.append(j)
        d = np.minimum(d, np.hypot(x - x[j], y - y[j]))
    return np.array(chosen, int)


def generate_points(
    scenario: Scenario,
    *,
    n_tie: int,
    n_gcp: int,
    n_check: int,
    noise_px: float,
    outlier_fraction: float,
    gcp_sigma_m: tuple[float, float] = (0.1, 0.1),
    margin_px: float = 2.0,
) -> tuple[Points, Observations]:
    """Draw tie/control/check points and their observations (see the module docstring)."""
    rng_p = _rng(scenario.seed, _S_POINTS)
    n_img = len(scenario.images)
    if n_img < 2:
        raise InputError("a block needs at least two images")
    # tie points: oversample, keep the ones seen by >= 2 images
    lon_l, lat_l, h_l, s_l, l_l, v_l = [], [], [], [], [], []
    have = 0
    accept = 0.6  # expected fraction of candidates in >= 2 images (updated from each round)
    for _round in range(12):
        need = n_tie - have
        if need <= 0:
            break
        n_c = int(1.2 * need / max(accept, 0.01)) + 64
        lon, lat, h = _random_ground(scenario, rng_p, n_c)
        s, l_, vis = _visibility(scenario, lon, lat, h, margin_px)
        ok2 = np.flatnonzero(vis.sum(axis=0) >= 2)
        accept = max(ok2.size / n_c, 1e-3)
        keep = ok2[:need]
        lon_l.append(lon[keep])
        lat_l.append(lat[keep])
        h_l.append(h[keep])
        s_l.append(s[:, keep])
        l_l.append(l_[:, keep])
        v_l.append(vis[:, keep])
        have += keep.size
    if have < n_tie:
        raise EgsmError(f"only {have} of {n_tie} tie points fall in two or more images")
    t_lon, t_lat, t_h = (np.concatenate(a) for a in (lon_l, lat_l, h_l))
    t_s, t_l, t_v = (np.concatenate(a, axis=1) for a in (s_l, l_l, v_l))

    # control + check points: spread over the points seen by the most images
    n_gc = n_gcp + n_check
    if n_gc > 0:
        lon, lat, h = _random_ground(scenario, rng_p, max(4000, 40 * n_gc))
        s, l_, vis = _visibility(scenario, lon, lat, h, max(margin_px, 20.0))
        nv = vis.sum(axis=0)
        need_views = max(2, min(3, int(nv.max())))
        pool = np.flatnonzero(nv >= need_views)
        if pool.size < n_gc:
            pool = np.flatnonzero(nv >= 2)
        if pool.size < n_gc:
            raise EgsmError(f"only {pool.size} candidate control points in two or more images")
        x, y = scenario.terrain.local_xy(lon[pool], lat[pool])
        pick = pool[_farthest_points(x, y, n_gc, start=int(np.argmin(x + y)))]
        g_lon, g_lat, g_h = lon[pick], lat[pick], h[pick]
        g_s, g_l, g_v = s[:, pick], l_[:, pick], vis[:, pick]
    else:
        g_lon = g_lat = g_h = np.zeros(0)
        g_s = g_l = np.zeros((n_img, 0))
        g_v = np.zeros((n_img, 0), bool)
    roles: list[str] = []
    for k in range(n_gc):  # alternate along the spread order, then fill with what is left
        n_c, n_k = roles.count("control"), roles.count("check")
        roles.append("control" if (n_c < n_gcp and (k % 2 == 0 or n_k >= n_check)) else "check")
    roles_gc = np.array(roles, dtype=object)
    ic = ig = 0
    gid = []
    for r in roles_gc:
        if r == "control":
            ic += 1
            gid.append(f"G{ic:03d}")
        else:
            ig += 1
            gid.append(f"C{ig:03d}")
    tid = [f"T{k + 1:06d}" for k in range(t_lon.size)]

    point_id = np.array(tid + gid, dtype=str)
    lon_all = np.concatenate([t_lon, g_lon])
    lat_all = np.concatenate([t_lat, g_lat])
    h_all = np.concatenate([t_h, g_h])
    role = np.array(["tie"] * t_lon.size + list(roles_gc), dtype=str)
    # published control/check coordinates: truth + N(0, sigma) (metres -> degrees)
    rng_n = _rng(scenario.seed, _S_NOISE)
    sxy, sh = (float(v) for v in gcp_sigma_m)
    n_t = t_lon.size
    lon_pub = np.full(lon_all.size, np.nan)
    lat_pub = np.full(lon_all.size, np.nan)
    h_pub = np.full(lon_all.size, np.nan)
    sig_xy = np.full(lon_all.size, np.nan)
    sig_h = np.full(lon_all.size, np.nan)
    if n_gc:
        e = rng_n.normal(0.0, 1.0, (3, n_gc))
        x, y = scenario.terrain.local_xy(g_lon, g_lat)
        plon, plat = scenario.terrain.lonlat(x + sxy * e[0], y + sxy * e[1])
        lon_pub[n_t:], lat_pub[n_t:], h_pub[n_t:] = plon, plat, g_h + sh * e[2]
        sig_xy[n_t:], sig_h[n_t:] = sxy, sh
    points = Points(point_id, lon_all, lat_all, h_all, role, lon_pub, lat_pub, h_pub, sig_xy,
                    sig_h)

    # observations
    s_all = np.concatenate([t_s, g_s], axis=1)
    l_all = np.concatenate([t_l, g_l], axis=1)
    v_all = np.concatenate([t_v, g_v], axis=1)
    img_idx, pt_idx = np.nonzero(v_all)
    order = np.lexsort((img_idx, pt_idx))  # grouped by point, then image
    img_idx, pt_idx = img_idx[order], pt_idx[order]
    st = s_all[img_idx, pt_idx]
    lt = l_all[img_idx, pt_idx]
    noise = rng_n.normal(0.0, float(noise_px), (2, st.size)) if noise_px > 0 else np.zeros(
        (2, st.size))
    so, lo = st + noise[0], lt + noise[1]
    outlier = np.zeros(st.size, bool)
    if outlier_fraction > 0:
        tie_rows = np.flatnonzero(pt_idx < n_t)
        n_out = int(round(outlier_fraction * tie_rows.size))
        rows = rng_n.choice(tie_rows, size=n_out, replace=False) if n_out else np.zeros(0, int)
        mag = rng_n.uniform(5.0, 30.0, rows.size)
        ang = rng_n.uniform(0.0, 2 * math.pi, rows.size)
        w = np.array([im.width for im in scenario.images], float)[img_idx[rows]]
        hh = np.array([im.height for im in scenario.images], float)[img_idx[rows]]
        so[rows] = np.clip(so[rows] + mag * np.cos(ang), 0.5, w - 0.5)
        lo[rows] = np.clip(lo[rows] + mag * np.sin(ang), 0.5, hh - 0.5)
        outlier[rows] = True
    ids = np.array([im.image_id for im in scenario.images], dtype=str)
    sigma = np.full(st.size, max(float(noise_px), 0.01))
    obs = Observations(point_id[pt_idx], ids[img_idx], so, lo, st, lt, sigma, outlier)
    return points, obs


# ------------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------------
def _atomic_csv(path: str, header: Sequence[str], columns: Sequence[Iterable[str]]) -> None:
    lines = [",".join(header)]
    lines.extend(",".join(row) for row in zip(*columns, strict=True))
    atomic_write_text(path, "\n".join(lines) + "\n")


def _fmt(values: np.ndarray, spec: str) -> list[str]:
    """Format floats (NaN/inf -> empty field)."""
    isf = math.isfinite
    return [format(v, spec) if isf(v) else "" for v in np.asarray(values, float).tolist()]


def write_raster_with_rpc(
    path: str, rpc: RPCModel, array: np.ndarray | None = None
) -> None:
    """A GeoTIFF carrying ``rpc`` in its RPC tag: size-only (sparse) or with the ``array`` pixels
    (uint8, rows x cols), through :func:`egsm.core.rpc.io.write_raster_with_rpc` (atomic)."""
    from ..rpc import io as rpc_io

    w, h = rpc.raster_size()
    if array is None:
        rpc_io.write_raster_with_rpc(path, rpc.to_gdal_metadata(), width=w, height=h)
        return
    mem = f"/vsimem/egsm_render_{uuid.uuid4().hex}.tif"
    try:
        ds = gdal.GetDriverByName("GTiff").Create(mem, w, h, 1, gdal.GDT_Byte)
        if ds is None or ds.GetRasterBand(1).WriteArray(np.asarray(array, np.uint8)) != 0:
            raise EgsmError(f"cannot stage the pixels of {path}: {gdal.GetLastErrorMsg()}")
        ds = None
        rpc_io.write_raster_with_rpc(path, rpc.to_gdal_metadata(), width=w, height=h,
                                     source_raster=mem)
    finally:
        gdal.Unlink(mem)


def _orbit_csv(path: str, model: PushbroomModel) -> None:
    lines = np.unique(np.r_[np.arange(0, model.height, 64), model.height].astype(float))
    p = model.position(lines)
    v = model.velocity(lines)
    t = model.line_time(lines)
    cols = [_fmt(lines, ".1f"), _fmt(t, ".9f")] + [_fmt(p[:, k], ".6f") for k in range(3)] + [
        _fmt(v[:, k], ".9f") for k in range(3)]
    _atomic_csv(path, ["line", "time_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s"], cols)


def _attitude_csv(path: str, model: PushbroomModel) -> None:
    lines = np.unique(np.r_[np.arange(0, model.height, 16), model.height].astype(float))
    t = model.line_time(lines)
    a = model.attitude.angles(t)
    j = model.attitude.jitter.angles(t)
    cols = [_fmt(lines, ".1f"), _fmt(t, ".9f")] + [_fmt(a[:, k], ".15e") for k in range(3)] + [
        _fmt(j[:, k], ".15e") for k in range(3)]
    _atomic_csv(path, ["line", "time_s", "roll_rad", "pitch_rad", "yaw_rad", "jitter_roll_rad",
                       "jitter_pitch_rad", "jitter_yaw_rad"], cols)


_README = """egsm simulated block ({scenario}, seed {seed})

images.csv        image_id,path,sensor
observations.csv  point_id,image_id,sample,line,sigma   (GDAL pixels: (0,0) = top-left corner)
points.csv        point_id,lon,lat,height,role,sigma_xy,sigma_h   (WGS84 deg, ellipsoidal m;
                  role = control | check)
dem.tif           terrain, WGS84 ellipsoidal heights (dem_egm96.tif: EGM96 heights, if written)
images/           rasters carrying the vendor RPC (RPC tags)
truth/            simulator truth: block.json (all sensor parameters), points.csv (all points incl.
                  tie points), observations.csv (noise-free true image coordinates), per-image
                  orbit/attitude samples. Load it with egsm.core.simulate.load_truth(folder).
"""


def write_block(
    block: SimulatedBlock,
    out_dir: str | os.PathLike[str],
    *,
    dem_spacing_deg: float | None = None,
    geoid_dem: bool = False,
    rendered: dict[str, np.ndarray] | None = None,
    ortho: tuple[np.ndarray, Sequence[float]] | None = None,
    feedback: Feedback | None = None,
) -> dict[str, str]:
    """Write the exchange format (see the module docstring) into ``out_dir``; returns the files.

    Existing files of the same names are replaced (each written atomically); other files in the
    folder are left alone.
    """
    fb = ensure_feedback(feedback)
    out = os.fspath(out_dir)
    os.makedirs(os.path.join(out, "images"), exist_ok=True)
    os.makedirs(os.path.join(out, TRUTH_DIR), exist_ok=True)
    files: dict[str, str] = {}
    sc = block.scenario

    # images
    rows_img = []
    for k, im in enumerate(sc.images):
        fb.check_cancel()
        rel = f"images/{im.image_id}.tif"
        arr = None if rendered is None else rendered.get(im.image_id)
        write_raster_with_rpc(os.path.join(out, rel), block.vendor_rpc(im.image_id), arr)
        files[f"image:{im.image_id}"] = rel
        rows_img.append((im.image_id, rel, im.sensor))
        fb.set_progress(30.0 * (k + 1) / len(sc.images))
    _atomic_csv(os.path.join(out, "images.csv"), ["image_id", "path", "sensor"],
                list(zip(*rows_img, strict=True)))
    files["images_csv"] = "images.csv"

    # observations / points
    ob = block.observations
    _atomic_csv(os.path.join(out, "observations.csv"),
                ["point_id", "image_id", "sample", "line", "sigma"],
                [ob.point_id, ob.image_id, _fmt(ob.sample, ".6f"), _fmt(ob.line, ".6f"),
                 _fmt(ob.sigma, ".4f")])
    files["observations_csv"] = "observations.csv"
    pt = block.points
    gc = pt.role != "tie"
    _atomic_csv(os.path.join(out, "points.csv"),
                ["point_id", "lon", "lat", "height", "role", "sigma_xy", "sigma_h"],
                [pt.point_id[gc], _fmt(pt.lon_pub[gc], ".11f"), _fmt(pt.lat_pub[gc], ".11f"),
                 _fmt(pt.height_pub[gc], ".4f"), pt.role[gc], _fmt(pt.sigma_xy[gc], ".3f"),
                 _fmt(pt.sigma_h[gc], ".3f")])
    files["points_csv"] = "points.csv"
    fb.set_progress(45)

    # DEM(s)
    spacing = dem_spacing_deg or float(sc.params.get("dem_spacing_deg", 1.0 / 3600.0))
    lo0, la0, lo1, la1 = sc.region
    pad = 4 * spacing
    bounds = (lo0 - pad, la0 - pad, lo1 + pad, la1 + pad)
    write_terrain_dem(sc.terrain, os.path.join(out, "dem.tif"), bounds, spacing)
    files["dem"] = "dem.tif"
    if geoid_dem:
        write_terrain_dem(sc.terrain, os.path.join(out, "dem_egm96.tif"), bounds, spacing,
                          datum="egm96")
        files["dem_egm96"] = "dem_egm96.tif"
    fb.set_progress(60)

    # truth
    tdir = os.path.join(out, TRUTH_DIR)
    nom_s = np.full(len(ob), np.nan)
    nom_l = np.full(len(ob), np.nan)
    pidx = pt.index()
    rows = np.array([pidx[p] for p in ob.point_id], int)
    for im in sc.images:
        m = ob.image_id == im.image_id
        r = rows[m]
        nom_s[m], nom_l[m] = im.nominal_model.project(pt.lon[r], pt.lat[r], pt.height[r])
    _atomic_csv(os.path.join(tdir, "observations.csv"),
                ["point_id", "image_id", "sample", "line", "sample_obs", "line_obs",
                 "sample_nominal", "line_nominal", "sigma", "outlier"],
                [ob.point_id, ob.image_id, _fmt(ob.sample_true, ".9f"),
                 _fmt(ob.line_true, ".9f"), _fmt(ob.sample, ".6f"), _fmt(ob.line, ".6f"),
                 _fmt(nom_s, ".9f"), _fmt(nom_l, ".9f"), _fmt(ob.sigma, ".4f"),
                 ["1" if o else "0" for o in ob.outlier]])
    _atomic_csv(os.path.join(tdir, "points.csv"),
                ["point_id", "lon", "lat", "height", "role", "lon_pub", "lat_pub", "height_pub",
                 "sigma_xy", "sigma_h"],
                [pt.point_id, _fmt(pt.lon, ".12f"), _fmt(pt.lat, ".12f"),
                 _fmt(pt.height, ".6f"), pt.role, _fmt(pt.lon_pub, ".12f"),
                 _fmt(pt.lat_pub, ".12f"), _fmt(pt.height_pub, ".6f"),
                 _fmt(pt.sigma_xy, ".3f"), _fmt(pt.sigma_h, ".3f")])
    files["truth_points_csv"] = f"{TRUTH_DIR}/points.csv"
    files["truth_observations_csv"] = f"{TRUTH_DIR}/observations.csv"
    for im in sc.images:
        _orbit_csv(os.path.join(tdir, f"{im.image_id}_orbit.csv"), im.true_model)
        _attitude_csv(os.path.join(tdir, f"{im.image_id}_attitude.csv"), im.true_model)
    if ortho is not None:
        write_dem_geotiff(os.path.join(tdir, "orthophoto.tif"),
                          np.asarray(ortho[0], np.uint8), tuple(ortho[1]), 4326)
        files["orthophoto"] = f"{TRUTH_DIR}/orthophoto.tif"
    fb.set_progress(85)
    files["truth_json"] = f"{TRUTH_DIR}/{BLOCK_JSON}"
    meta = {
        "format": "egsm-simulated-block",
        "format_version": FORMAT_VERSION,
        "scenario": sc.name,
        "seed": sc.seed,
        "params": jsonable(sc.params),
        "options": jsonable(block.options),
        "region": list(sc.region),
        "height_range": list(sc.height_range),
        "render": sc.render,
        "terrain": sc.terrain.to_dict(),
        "conventions": {
            "pixels": "GDAL: (0,0) = top-left corner of the top-left pixel; pixel centre i+0.5",
            "ground": "WGS84 lon/lat degrees, ellipsoidal heights metres; ECEF EPSG:4978",
            "collinearity": "[-x0+dx(s), s-y0+dy(s), -f] = lambda R_s(l) R_o(l) (X - Xs(l))",
            "time": "t(l) = t0 + l*dt seconds since the pass epoch (epoch_utc)",
            "eci": "ECEF axes frozen at the pass epoch; ECEF = Rz(-omega_E t) ECI",
            "orbital_frame": "z radial, x towards the motion in the (p, v_ecef) plane, y = z x x",
            "rotation": "R_s = R_mount Rx(roll) Ry(pitch) Rz(yaw); model.rotation = R_s R_o "
                        "maps ECEF components to camera components",
        },
        "images": [
            {
                "image_id": im.image_id,
                "sensor": im.sensor,
                "path": files[f"image:{im.image_id}"],
                "true_model": im.true_model.to_dict(),
                "nominal_model": im.nominal_model.to_dict(),
                "vendor_rpc": block.vendor_rpc(im.image_id).to_gdal_metadata(),
                "rpc_fit_report": block.fit_reports[im.image_id].to_dict(),
                "gsd_m": im.true_model.ground_sample_distance(),
            }
            for im in sc.images
        ],
        "files": files,
        "timings_s": block.timings,
    }
    atomic_write_text(os.path.join(tdir, BLOCK_JSON), json.dumps(meta, indent=1))
    readme = _README.format(scenario=sc.name, seed=sc.seed)
    atomic_write_text(os.path.join(out, "README.txt"), readme)
    fb.set_progress(100)
    return {k: os.path.join(out, v) for k, v in files.items()}


# ------------------------------------------------------------------------------------------------
# facade
# ------------------------------------------------------------------------------------------------
def simulate_block(
    scenario: str | Scenario,
    out_dir: str | os.PathLike[str] | None = None,
    *,
    seed: int = 0,
    noise_px: float = 0.3,
    outlier_fraction: float = 0.0,
    n_tie: int | None = None,
    n_gcp: int | None = None,
    n_check: int | None = None,
    gcp_sigma_m: tuple[float, float] = (0.1, 0.1),
    render: bool | None = None,
    geoid_dem: bool = False,
    rpc_grid: tuple[int, int, int] = (21, 21, 7),
    feedback: Feedback | None = None,
    **scenario_params: Any,
) -> SimulatedBlock:
    """Simulate a block with known truth and (optionally) write it in the exchange format.

    Args:
        scenario: a name of :data:`egsm.core.simulate.SCENARIOS` ("zy3", "pleiades",
            "worldview2", "rendered_pair") or a :class:`Scenario` from :func:`build_scenario`.
        out_dir: block folder to write (created if needed), or ``None`` for in memory only.
        seed: random seed: the same seed and arguments give identical blocks.
        noise_px: standard deviation of the Gaussian image noise per coordinate, px.
        outlier_fraction: fraction (0..0.5) of tie observations given a 5-30 px gross error.
        n_tie, n_gcp, n_check: number of tie / control / check points (scenario defaults: 5000 or
            2000, 20, 20).
        gcp_sigma_m: (planimetric, height) standard deviation of the control/check coordinates,
            metres: the published coordinates get that noise and points.csv declares it.
        render: render the images' pixels (default: the scenario's choice; only sensible for
            small images).
        geoid_dem: also write ``dem_egm96.tif`` (EGM96 orthometric heights).
        rpc_grid: (nx, ny, nz) virtual control grid of the vendor RPC fit.
        feedback: progress (0..100), cancel and messages.
        scenario_params: overrides of the scenario parameters (``build_scenario`` keywords, e.g.
            ``nadir_lines=32768``, ``n_strips=1``, ``jitter=[("roll", 0.6, 1.0)]``).

    Returns:
        The :class:`SimulatedBlock` (with ``block_dir``/``files`` set when written).

    Raises:
        InputError: bad arguments; Cancelled: the feedback asked to stop.
    """
    fb = ensure_feedback(feedback)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    if not (0.0 <= outlier_fraction <= 0.5):
        raise InputError(f"outlier_fraction {outlier_fraction} must be within [0, 0.5].")
    if not (noise_px >= 0.0 and math.isfinite(noise_px)):
        raise InputError(f"noise_px {noise_px} must be a finite number >= 0.")
    if isinstance(scenario, str):
        sc = build_scenario(scenario, seed, **scenario_params)
    else:
        if scenario_params:
            raise InputError("scenario parameters can only be given with a scenario name.")
        sc = scenario
    p = sc.params
    n_tie = int(p["n_tie"] if n_tie is None else n_tie)
    n_gcp = int(p["n_gcp"] if n_gcp is None else n_gcp)
    n_check = int(p["n_check"] if n_check is None else n_check)
    if min(n_tie, n_gcp, n_check) < 0:
        raise InputError("n_tie, n_gcp and n_check must be >= 0.")
    do_render = sc.render if render is None else bool(render)
    n_pix = sum(im.width * im.height for im in sc.images)
    if do_render and n_pix > 64_000_000:
        raise InputError(
            f"render=True renders every pixel ({n_pix / 1e6:.0f} Mpx here, ~2 s per Mpx); it is "
            "meant for small images: reduce width/lines or leave render off."
        )
    timings["models"] = time.perf_counter() - t_start
    fb.set_progress(5)
    fb.check_cancel()

    # vendor RPCs
    t = time.perf_counter()
    rpcs: dict[str, RPCModel] = {}
    reports: dict[str, FitReport] = {}
    for k, im in enumerate(sc.images):
        fb.check_cancel()
        rpcs[im.image_id], reports[im.image_id] = vendor_rpc(
            im.nominal_model, sc.height_range, grid=rpc_grid, sensor=im.sensor)
        fb.set_progress(5 + 20 * (k + 1) / len(sc.images))
    timings["vendor_rpc"] = time.perf_counter() - t
    worst = max(r.check_rms or 0.0 for r in reports.values())
    fb.info(f"vendor RPCs fitted to the nominal models: worst check RMS {worst:.2e} px")

    # points
    t = time.perf_counter()
    fb.check_cancel()
    points, obs = generate_points(sc, n_tie=n_tie, n_gcp=n_gcp, n_check=n_check,
                                  noise_px=noise_px, outlier_fraction=outlier_fraction,
                                  gcp_sigma_m=gcp_sigma_m)
    timings["points"] = time.perf_counter() - t
    fb.set_progress(40)
    options = {
        "noise_px": noise_px, "outlier_fraction": outlier_fraction, "n_tie": n_tie,
        "n_gcp": n_gcp, "n_check": n_check, "gcp_sigma_m": list(gcp_sigma_m),
        "render": do_render, "geoid_dem": geoid_dem, "rpc_grid": list(rpc_grid),
    }
    block = SimulatedBlock(sc, rpcs, reports, points, obs, options, None, {}, timings)

    rendered = None
    ortho = None
    if do_render:
        t = time.perf_counter()
        tex = texture_for(sc)
        rendered = {}
        n = len(sc.images)
        for k, im in enumerate(sc.images):
            sub = fb.scaled(40 + 40 * k / n, 40 + 40 * (k + 1) / n) if out_dir else fb.scaled(
                40 + 60 * k / n, 40 + 60 * (k + 1) / n)
            rendered[im.image_id] = render_image(im.true_model, sc.terrain, tex, feedback=sub)
        gsd = min(im.true_model.ground_sample_distance() for im in sc.images)
        gt, shape = ortho_grid(sc.region, gsd)
        ortho = (render_orthophoto(sc.terrain, tex, gt, shape), gt)
        timings["render"] = time.perf_counter() - t
        block.rendered = rendered
        block.orthophoto = ortho
    if out_dir is not None:
        t = time.perf_counter()
        files = write_block(block, out_dir, geoid_dem=geoid_dem, rendered=rendered, ortho=ortho,
                            feedback=fb.scaled(80 if do_render else 40, 100))
        timings["write"] = time.perf_counter() - t
        block.block_dir = os.fspath(out_dir)
        block.files = files
    timings["total"] = time.perf_counter() - t_start
    fb.set_progress(100)
    return block


def texture_for(scenario: Scenario) -> Texture:
    """The deterministic ground texture of a scenario (from its seed)."""
    seed = int(_rng(scenario.seed, _S_TEXTURE).integers(0, 2**31 - 1))
    return Texture(seed=seed, octaves=int(scenario.params.get("texture_octaves", 7)))

