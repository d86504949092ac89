"""Result layers of an adjustment for the project contract (``egsm_plugin/project.py``).

Three GeoPackages (EPSG:4326, one layer each, named after the file), written atomically:

- ``points.gpkg`` (Point): GCP / check points at their adjusted position; ``point_id``,
  ``role`` (control | check), ``residual_px`` (RMS over its non-rejected observations of the
  image residual magnitude, px), ``error_xy_m`` / ``error_z_m`` (adjusted minus published
  coordinates: horizontal distance and height difference, m).
- ``tie_points.gpkg`` (Point): ``point_id``, ``n_views`` (observations), ``sigma_m`` (a
  posteriori horizontal precision ``sqrt((s_e^2 + s_n^2) / 2)``, m), ``residual_px``,
  ``height`` (ellipsoidal, m).
- ``residuals.gpkg`` (LineString): one vector per observation from its adjusted ground point
  along the ground direction of its image residual ``(predicted - observed)``: the image
  residual mapped to the ground with the local inverse of the image model's (sample, line) /
  (east, north) Jacobian at the point, exaggerated ``scale`` times (default
  :data:`VECTOR_SCALE`: 1 px is drawn as 200 ground pixels); fields ``point_id``,
  ``image_id``, ``role``, ``residual_px``, ``rejected``, ``dx_px`` / ``dy_px`` (sample / line
  residual), ``scale``.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..fileio import atomic_gpkg_layer

#: Exaggeration of the residual vectors (ground pixels per image pixel of residual).
VECTOR_SCALE = 200.0
LAYER_FILES = ("points.gpkg", "tie_points.gpkg", "residuals.gpkg")
_M_PER_DEG = 111_320.0


def _point_residual_px(res: Any) -> np.ndarray:
    """RMS image residual (px) per point of ``res.points`` over its used observations."""
    r = res.residuals
    idx = res.points._index()
    k = np.array([idx.get(str(p), -1) for p in r.point_id])
    ok = (k >= 0) & ~r.rejected & np.isfinite(r.sample_res) & np.isfinite(r.line_res)
    n = len(res.points)
    s2 = np.bincount(k[ok], weights=r.sample_res[ok] ** 2 + r.line_res[ok] ** 2, minlength=n)
    cnt = np.bincount(k[ok], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, np.sqrt(s2 / np.maximum(cnt, 1)), np.nan)


def _ground_vectors(res: Any, k: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Ground offsets (dlon, dlat deg) of each observation's exaggerated image residual."""
    r = res.residuals
    p = res.points
    n = k.size
    dlon = np.zeros(n)
    dlat = np.zeros(n)
    ok_k = k >= 0
    for iid in np.unique(r.image_id):
        m = np.flatnonzero((r.image_id == iid) & ok_k)
        model = res.models.get(str(iid))
        if m.size == 0 or model is None:
            continue
        lon, lat, h = p.lon[k[m]], p.lat[k[m]], p.h[k[m]]
        cl = np.cos(np.radians(lat))
        step = 1.0  # m
        de, dn = step / (_M_PER_DEG * cl), step / _M_PER_DEG
        s0, l0 = (np.asarray(v, float) for v in model.project(lon, lat, h))
        se, le = (np.asarray(v, float) for v in model.project(lon + de, lat, h))
        sn, ln = (np.asarray(v, float) for v in model.project(lon, lat + dn, h))
        # A = d(s, l) / d(E, N) px per m; ground offset = A^-1 (residual)
        a, b, c, d = (se - s0) / step, (sn - s0) / step, (le - l0) / step, (ln - l0) / step
        det = a * d - b * c
        vs = r.sample_res[m] * scale
        vl = r.line_res[m] * scale
        with np.errstate(invalid="ignore", divide="ignore"):
            e = (d * vs - b * vl) / det
            nn = (-c * vs + a * vl) / det
        good = np.isfinite(e) & np.isfinite(nn)
        dlon[m] = np.where(good, e / (_M_PER_DEG * cl), 0.0)
        dlat[m] = np.where(good, nn / _M_PER_DEG, 0.0)
    return dlon, dlat


def _set(feat: Any, name: str, v: Any) -> None:
    if isinstance(v, float) and not np.isfinite(v):
        return  # NULL
    feat.SetField(name, v)


def write_result_layers(res: Any, out_dir: str, *, scale: float = VECTOR_SCALE
                        ) -> dict[str, str]:
    """Write ``points.gpkg``, ``tie_points.gpkg`` and ``residuals.gpkg`` of an
    :class:`~.core.AdjustmentResult` into ``out_dir`` (module docstring); returns
    ``{"points_gpkg": path, "tie_points_gpkg": path, "residuals_gpkg": path}``."""
    from osgeo import ogr

    os.makedirs(out_dir, exist_ok=True)
    p = res.points
    rpx = _point_residual_px(res)
    d = p.d_enu
    err_xy = np.hypot(d[:, 0], d[:, 1])
    files: dict[str, str] = {}
    # -- control / check points and tie points ---------------------------------------------
    specs = (
        ("points", lambda role: role != "tie",
         [("point_id", ogr.OFTString), ("role", ogr.OFTString), ("residual_px", ogr.OFTReal),
          ("error_xy_m", ogr.OFTReal), ("error_z_m", ogr.OFTReal)]),
        ("tie_points", lambda role: role == "tie",
         [("point_id", ogr.OFTString), ("n_views", ogr.OFTInteger), ("sigma_m", ogr.OFTReal),
          ("residual_px", ogr.OFTReal), ("height", ogr.OFTReal)]),
    )
    sig_h = np.sqrt(0.5 * (p.sigma_e ** 2 + p.sigma_n ** 2))
    for name, want, fields in specs:
        path = os.path.join(out_dir, f"{name}.gpkg")
        with atomic_gpkg_layer(path, name, ogr.wkbPoint, fields) as lyr:
            defn = lyr.GetLayerDefn()
            for k in np.flatnonzero([want(str(v)) for v in p.role]):
                if not (np.isfinite(p.lon[k]) and np.isfinite(p.lat[k])):
                    continue
                f = ogr.Feature(defn)
                f.SetField("point_id", str(p.point_id[k]))
                _set(f, "residual_px", float(rpx[k]))
                if name == "tie_points":
                    f.SetField("n_views", int(p.n_rays[k]))
                    _set(f, "sigma_m", float(sig_h[k]))
                    _set(f, "height", float(p.h[k]))
                else:
                    f.SetField("role", str(p.role[k]))
                    _set(f, "error_xy_m", float(err_xy[k]))
                    _set(f, "error_z_m", float(d[k, 2]))
                g = ogr.Geometry(ogr.wkbPoint)
                g.AddPoint_2D(float(p.lon[k]), float(p.lat[k]))
                f.SetGeometry(g)
                lyr.CreateFeature(f)
        files[f"{name}_gpkg"] = path
    # -- residual vectors --------------------------------------------------------------------
    r = res.residuals
    idx = p._index()
    k = np.array([idx.get(str(q), -1) for q in r.point_id], dtype=int)
    dlon, dlat = _ground_vectors(res, k, scale)
    mag = np.hypot(r.sample_res, r.line_res)
    path = os.path.join(out_dir, "residuals.gpkg")
    with atomic_gpkg_layer(path, "residuals", ogr.wkbLineString, [
        ("point_id", ogr.OFTString), ("image_id", ogr.OFTString), ("role", ogr.OFTString),
        ("residual_px", ogr.OFTReal), ("rejected", ogr.OFTInteger), ("dx_px", ogr.OFTReal),
        ("dy_px", ogr.OFTReal), ("scale", ogr.OFTReal)]) as lyr:
        defn = lyr.GetLayerDefn()
        for o in np.flatnonzero((k >= 0) & np.isfinite(mag)):
            j = k[o]
            lon, lat = float(p.lon[j]), float(p.lat[j])
            if not (np.isfinite(lon) and np.isfinite(lat)):
                continue
            f = ogr.Feature(defn)
            f.SetField("point_id", str(r.point_id[o]))
            f.SetField("image_id", str(r.image_id[o]))
            f.SetField("role", str(r.role[o]))
            f.SetField("residual_px", float(mag[o]))
            f.SetField("rejected", int(bool(r.rejected[o])))
            f.SetField("dx_px", float(r.sample_res[o]))
            f.SetField("dy_px", float(r.line_res[o]))
            f.SetField("scale", float(scale))
            g = ogr.Geometry(ogr.wkbLineString)
            g.AddPoint_2D(lon, lat)
            g.AddPoint_2D(lon + float(dlon[o]), lat + float(dlat[o]))
            f.SetGeometry(g)
            lyr.CreateFeature(f)
    files["residuals_gpkg"] = path
    return files
