"""Block description for the adjustment: images, image observations, control/check points.

A :class:`Block` is what :func:`egsm.core.adjustment.adjust_block` adjusts. Build it with
:func:`read_block` (a folder in the block exchange format of :mod:`egsm.core.simulate.block`:
``images.csv``, ``observations.csv``, ``points.csv``, optional ``dem.tif``), with
:meth:`Block.from_simulated` (an in-memory :class:`~egsm.core.simulate.SimulatedBlock`), or
directly from arrays. Extra readers: :func:`read_point_layer` (any OGR point/table layer with
field choices) and :func:`read_qgis_points` (QGIS georeferencer ``.points`` GCP files).

Conventions: image coordinates are GDAL pixels ``(sample, line)`` ((0, 0) = top-left corner of
the top-left pixel); ground WGS84 lon/lat degrees, ellipsoidal heights metres; sigmas px / m.

:meth:`Block.validated` drops what cannot be adjusted (observations of unknown images,
observations outside their image, duplicate observations, tie points seen by fewer than two
images) and records the counts in ``Block.drops`` with a readable message per reason.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["BlockImage", "Block", "read_block", "read_point_layer", "read_qgis_points"]

#: Margin (px) outside the image within which an observation is still accepted.
OUTSIDE_TOLERANCE_PX = 0.5


@dataclass
class BlockImage:
    """One image of a block.

    ``rpc``: its RPC model (RPC input / RFM affine baseline); ``model``: a sensor model with
    ``project`` (e.g. an :class:`~egsm.core.egsm.EgsmModel`), recovered from the RPC when
    missing; ``width``/``height`` px (from the raster, the RPC or the model).
    """

    image_id: str
    sensor: str
    path: str | None = None
    rpc: Any = None
    model: Any = None
    width: int | None = None
    height: int | None = None

    def size(self) -> tuple[int | None, int | None]:
        """(width, height) px when known."""
        w, h = self.width, self.height
        for src in (self.model, self.rpc):
            if src is None:
                continue
            if w is None:
                w = getattr(src, "width", None)
            if h is None:
                h = getattr(src, "height", None)
        return (None if w is None else int(w)), (None if h is None else int(h))


@dataclass
class Block:
    """Images + observations + control/check points (see module docstring).

    Observation arrays (one row per image measurement): ``obs_point``, ``obs_image`` (str),
    ``obs_sample``, ``obs_line`` (px), ``obs_sigma`` (px, a priori). Ground points (control or
    check points only; tie points have no ground coordinates): ``pt_id``, ``pt_lon``,
    ``pt_lat``, ``pt_h``, ``pt_role`` ("control" | "check"), ``pt_sigma_xy``, ``pt_sigma_h``
    (m; NaN = use the adjustment default). ``dem``: path of a DEM (WGS84 ellipsoidal heights) or
    a height source, optional.
    """

    images: list[BlockImage]
    obs_point: np.ndarray
    obs_image: np.ndarray
    obs_sample: np.ndarray
    obs_line: np.ndarray
    obs_sigma: np.ndarray
    pt_id: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))
    pt_lon: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pt_lat: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pt_h: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pt_role: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))
    pt_sigma_xy: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pt_sigma_h: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dem: Any = None
    folder: str | None = None
    drops: dict[str, int] = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.obs_point = np.asarray(self.obs_point, dtype=object).astype(str)
        self.obs_image = np.asarray(self.obs_image, dtype=object).astype(str)
        n = self.obs_point.size
        self.obs_sample = np.asarray(self.obs_sample, float).ravel()
        self.obs_line = np.asarray(self.obs_line, float).ravel()
        self.obs_sigma = np.broadcast_to(np.asarray(self.obs_sigma, float), (n,)).copy()
        for name in ("obs_image", "obs_sample", "obs_line"):
            if getattr(self, name).size != n:
                raise InputError(f"block: {name} has {getattr(self, name).size} rows, "
                                 f"obs_point {n}; every observation column needs one value "
                                 "per row.")
        self.pt_id = np.asarray(self.pt_id, dtype=object).astype(str)
        m = self.pt_id.size
        for name in ("pt_lon", "pt_lat", "pt_h", "pt_sigma_xy", "pt_sigma_h"):
            arr = np.asarray(getattr(self, name), float).ravel()
            if arr.size != m:
                arr = np.broadcast_to(arr, (m,)).copy() if arr.size == 1 else arr
            if arr.size != m:
                raise InputError(f"block: {name} has {arr.size} rows for {m} points.")
            setattr(self, name, arr)
        self.pt_role = np.asarray(self.pt_role, dtype=object).astype(str)
        if self.pt_role.size != m:
            raise InputError(f"block: pt_role has {self.pt_role.size} rows for {m} points.")
        ids = [im.image_id for im in self.images]
        if len(set(ids)) != len(ids):
            raise InputError("block: duplicate image ids in the image list.")

    # -- accessors -----------------------------------------------------------------------------
    @property
    def image_ids(self) -> list[str]:
        """Image ids in block order."""
        return [im.image_id for im in self.images]

    def image(self, image_id: str) -> BlockImage:
        """The image with this id (InputError naming the known ids otherwise)."""
        for im in self.images:
            if im.image_id == image_id:
                return im
        raise InputError(f"block: unknown image {image_id!r}; images: {self.image_ids}.")

    @property
    def n_observations(self) -> int:
        """Number of image observations."""
        return int(self.obs_point.size)

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def from_simulated(cls, sim: Any, *, models: str = "nominal") -> Block:
        """A block from an in-memory :class:`~egsm.core.simulate.SimulatedBlock`.

        ``models``: "nominal" attaches the EGSM of each nominal (vendor) model
        (``from_pushbroom(nominal)``: what an EGSM recovery from the vendor RPC gives) and the
        vendor RPC; "rpc" attaches the vendor RPCs only (the EGSM is recovered on demand).
        """
        from ..egsm.model import from_pushbroom

        images = []
        for iid in sim.image_ids:
            rpc = sim.vendor_rpc(iid)
            model = from_pushbroom(sim.nominal_model(iid)) if models == "nominal" else None
            tm = sim.true_model(iid)
            images.append(BlockImage(iid, sim.sensor(iid), None, rpc, model, tm.width,
                                     tm.height))
        ob, pt = sim.observations, sim.points
        gc = pt.role != "tie"
        return cls(images, ob.point_id, ob.image_id, ob.sample, ob.line, ob.sigma,
                   pt.point_id[gc], pt.lon_pub[gc], pt.lat_pub[gc], pt.height_pub[gc],
                   pt.role[gc], pt.sigma_xy[gc], pt.sigma_h[gc], dem=sim.terrain,
                   folder=sim.block_dir)

    def select_observations(self, mask: np.ndarray) -> Block:
        """A copy keeping the observation rows where ``mask`` is True (points unchanged)."""
        mask = np.asarray(mask, bool)
        return replace(self, obs_point=self.obs_point[mask], obs_image=self.obs_image[mask],
                       obs_sample=self.obs_sample[mask], obs_line=self.obs_line[mask],
                       obs_sigma=self.obs_sigma[mask], drops=dict(self.drops),
                       messages=list(self.messages))

    def with_points(
        self,
        points: dict[str, Any] | None = None,
        observations: dict[str, Any] | None = None,
        *,
        role: str = "control",
        sigma_xy: float = float("nan"),
        sigma_h: float = float("nan"),
    ) -> Block:
        """A copy with extra control/check points and image observations merged in.

        ``points``: arrays ``point_id``, ``lon``, ``lat``, ``height`` [, ``role``] (as
        :func:`read_point_layer` / :func:`read_qgis_points` return them); a point id already in
        the block is replaced. ``observations``: ``point_id``, ``image_id``, ``sample``,
        ``line`` [, ``sigma``]; appended (an identical point/image pair replaces the old row).
        ``role``: role of points without one; sigmas (m) for the new points (NaN = the
        adjustment default).
        """
        import dataclasses

        blk = dataclasses.replace(self)
        if points:
            pid = np.asarray(points["point_id"]).astype(str)
            keep = ~np.isin(self.pt_id, pid)
            new_role = (np.asarray(points["role"]).astype(str) if "role" in points
                        else np.full(pid.size, role))
            bad = sorted(set(new_role) - {"control", "check"})
            if bad:
                raise InputError(f"point roles must be control or check; got {bad}.")
            blk.pt_id = np.concatenate([self.pt_id[keep], pid])
            blk.pt_lon = np.concatenate([self.pt_lon[keep], np.asarray(points["lon"], float)])
            blk.pt_lat = np.concatenate([self.pt_lat[keep], np.asarray(points["lat"], float)])
            blk.pt_h = np.concatenate([self.pt_h[keep], np.asarray(points["height"], float)])
            blk.pt_role = np.concatenate([self.pt_role[keep], new_role])
            blk.pt_sigma_xy = np.concatenate([self.pt_sigma_xy[keep], np.full(pid.size,
                                                                              sigma_xy)])
            blk.pt_sigma_h = np.concatenate([self.pt_sigma_h[keep], np.full(pid.size, sigma_h)])
            if not np.all(np.isfinite(blk.pt_h)):
                raise InputError("new control points need heights (a height field, or a DEM "
                                 "for georeferencer .points files).")
        if observations:
            op = np.asarray(observations["point_id"]).astype(str)
            oi = np.asarray(observations["image_id"]).astype(str)
            unknown = sorted(set(oi) - set(self.image_ids))
            if unknown:
                raise InputError(f"observations of unknown images {unknown[:5]}; the block's "
                                 f"images are {self.image_ids}.")
            old = {(a, b) for a, b in zip(op, oi, strict=True)}
            keep = np.array([(a, b) not in old for a, b in zip(self.obs_point, self.obs_image,
                                                                 strict=True)], bool)
            sig = np.asarray(observations.get("sigma", np.full(op.size, np.nan)), float)
            blk.obs_point = np.concatenate([self.obs_point[keep], op])
            blk.obs_image = np.concatenate([self.obs_image[keep], oi])
            blk.obs_sample = np.concatenate([self.obs_sample[keep],
                                             np.asarray(observations["sample"], float)])
            blk.obs_line = np.concatenate([self.obs_line[keep],
                                           np.asarray(observations["line"], float)])
            blk.obs_sigma = np.concatenate([self.obs_sigma[keep], sig])
        blk.__post_init__()
        return blk

    def validated(self) -> Block:
        """A copy without the observations that cannot be used (counts in ``drops``)."""
        keep = np.ones(self.n_observations, bool)
        drops = dict(self.drops)
        msgs = list(self.messages)

        def drop(mask: np.ndarray, key: str, text: str) -> None:
            n = int(np.count_nonzero(mask & keep))
            if n:
                drops[key] = drops.get(key, 0) + n
                msgs.append(f"{n} observation(s) dropped: {text}")
            keep[mask] = False

        known = set(self.image_ids)
        unknown = ~np.isin(self.obs_image, list(known))
        if np.any(unknown):
            names = sorted(set(self.obs_image[unknown].tolist()))[:5]
            drop(unknown, "unknown_image",
                 f"unknown image id, not in the image list (e.g. {names})")
        bad = ~(np.isfinite(self.obs_sample) & np.isfinite(self.obs_line))
        drop(bad, "not_finite", "sample/line missing or not a number")
        sig_bad = ~(self.obs_sigma > 0)
        if np.any(sig_bad):
            self.obs_sigma = np.where(sig_bad, np.nan, self.obs_sigma)
        outside = np.zeros(self.n_observations, bool)
        for im in self.images:
            w, h = im.size()
            if w is None or h is None:
                continue
            m = self.obs_image == im.image_id
            t = OUTSIDE_TOLERANCE_PX
            with np.errstate(invalid="ignore"):
                outside |= m & ((self.obs_sample < -t) | (self.obs_sample > w + t)
                                | (self.obs_line < -t) | (self.obs_line > h + t))
        drop(outside, "outside_image", "coordinates outside their image")
        key = np.char.add(np.char.add(self.obs_point.astype(str), "\x00"),
                          self.obs_image.astype(str))
        _, first = np.unique(key, return_index=True)
        dup = np.ones(self.n_observations, bool)
        dup[first] = False
        drop(dup, "duplicate", "the same point measured twice in one image (first kept)")
        # points seen by fewer than two images (GCPs too: one ray cannot be intersected, but a
        # control point in one image still constrains it; keep single-image control points)
        ctrl = set(self.pt_id[self.pt_role == "control"].tolist())
        pts, inv, counts = np.unique(self.obs_point[keep], return_inverse=True,
                                     return_counts=True)
        single = np.zeros(self.n_observations, bool)
        idx = np.flatnonzero(keep)
        one = counts[inv] < 2
        is_ctrl = np.isin(pts[inv], list(ctrl)) if ctrl else np.zeros(idx.size, bool)
        single[idx[one & ~is_ctrl]] = True
        drop(single, "single_image_point", "tie/check point seen by one image only")
        out = self.select_observations(keep)
        out.drops, out.messages = drops, msgs
        out.obs_sigma = np.where(np.isfinite(out.obs_sigma), out.obs_sigma,
                                 np.nanmedian(out.obs_sigma) if np.any(
                                     np.isfinite(out.obs_sigma)) else 1.0)
        if out.n_observations == 0:
            raise InputError("block: no usable observation left (" + "; ".join(msgs) + ").")
        return out


# ------------------------------------------------------------------------------------------------
# readers
# ------------------------------------------------------------------------------------------------
def _read_csv(path: str, required: tuple[str, ...], what: str) -> dict[str, list[str]]:
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            rd = csv.reader(fh)
            rows = [r for r in rd if r and not r[0].startswith("#")]
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc}).") from exc
    if not rows:
        raise InputError(f"{path}: empty {what}; expected a header line "
                         f"{','.join(required)}.")
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {missing} (header: {header}); the {what} "
                         f"needs {','.join(required)}.")
    cols: dict[str, list[str]] = {h: [] for h in header}
    for k, r in enumerate(rows[1:], start=2):
        if len(r) < len(header):
            r = r + [""] * (len(header) - len(r))
        for h, v in zip(header, r, strict=False):
            cols[h].append(v.strip())
        if len(r) > len(header) and any(x.strip() for x in r[len(header):]):
            raise InputError(f"{path}: line {k} has {len(r)} fields for {len(header)} columns.")
    return cols


def _floats(col: list[str], path: str, name: str) -> np.ndarray:
    out = np.empty(len(col))
    for k, v in enumerate(col):
        if v == "":
            out[k] = math.nan
            continue
        try:
            out[k] = float(v)
        except ValueError:
            raise InputError(f"{path}: column {name!r} row {k + 2}: {v!r} is not a number."
                             ) from None
    return out


def read_block(
    folder: str | os.PathLike[str],
    *,
    models: bool = True,
    models_dir: str | os.PathLike[str] | None = None,
) -> Block:
    """Read a block folder in the exchange format (see :mod:`egsm.core.simulate.block`).

    ``images.csv`` paths may point at rasters carrying RPC tags or at RPC files; an EGSM JSON
    ``<image_id>_egsm.json`` in ``models_dir`` (e.g. the output folder of the recovery), else
    next to the raster (or a ``model`` column naming one) is attached as the image's model when
    ``models`` is True. ``dem.tif`` in the folder is attached as the
    block DEM (used only when asked).
    """
    from ..rpc.model import RPCModel

    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: not a block folder (expected images.csv, "
                         "observations.csv, points.csv inside).")
    p_img = os.path.join(folder, "images.csv")
    cols = _read_csv(p_img, ("image_id", "path", "sensor"), "image list")
    images = []
    for k, (iid, rel, sensor) in enumerate(zip(cols["image_id"], cols["path"], cols["sensor"],
                                               strict=True)):
        if not iid:
            raise InputError(f"{p_img}: row {k + 2} has an empty image_id.")
        path = rel if os.path.isabs(rel) else os.path.join(folder, rel)
        try:
            rpc = RPCModel.read(path)
        except Exception as exc:  # noqa: BLE001 - reported with the file name
            raise InputError(f"{p_img}: image {iid!r}: cannot read an RPC from {path} ({exc})."
                             ) from exc
        model = None
        mcol = cols.get("model", [""] * len(cols["image_id"]))[k]
        cand = [os.path.join(folder, mcol)] if mcol else [
            os.path.join(os.path.dirname(path), f"{iid}_egsm.json")]
        if models_dir is not None:
            cand.insert(0, os.path.join(os.fspath(models_dir), f"{iid}_egsm.json"))
        if models:
            for c in cand:
                if os.path.isfile(c):
                    from ..egsm.model import EgsmModel

                    model = EgsmModel.read_json(c)
                    break
        width, height = rpc.raster_size()  # the raster's, else the RPC normalisation box
        images.append(BlockImage(iid, sensor or "sensor", path, rpc, model, width, height))
    p_obs = os.path.join(folder, "observations.csv")
    oc = _read_csv(p_obs, ("point_id", "image_id", "sample", "line"), "observation table")
    n = len(oc["point_id"])
    sig = _floats(oc["sigma"], p_obs, "sigma") if "sigma" in oc else np.full(n, np.nan)
    p_pts = os.path.join(folder, "points.csv")
    if os.path.isfile(p_pts):
        pc = _read_csv(p_pts, ("point_id", "lon", "lat", "height"), "point table")
        m = len(pc["point_id"])
        role = np.array([r.lower() or "control" for r in pc.get("role", ["control"] * m)],
                        dtype=object)
        badr = sorted(set(role.tolist()) - {"control", "check", "gcp"})
        if badr:
            raise InputError(f"{p_pts}: unknown role(s) {badr}; use control or check.")
        role = np.where(role == "gcp", "control", role)
        pts = (np.array(pc["point_id"], dtype=object), _floats(pc["lon"], p_pts, "lon"),
               _floats(pc["lat"], p_pts, "lat"), _floats(pc["height"], p_pts, "height"), role,
               _floats(pc["sigma_xy"], p_pts, "sigma_xy") if "sigma_xy" in pc else np.full(
                   m, np.nan),
               _floats(pc["sigma_h"], p_pts, "sigma_h") if "sigma_h" in pc else np.full(
                   m, np.nan))
        bad = ~(np.isfinite(pts[1]) & np.isfinite(pts[2]) & np.isfinite(pts[3]))
        if np.any(bad):
            raise InputError(f"{p_pts}: {int(bad.sum())} point(s) without lon/lat/height "
                             f"(e.g. {pts[0][bad][:3].tolist()}).")
    else:
        pts = (np.zeros(0, dtype=object), np.zeros(0), np.zeros(0), np.zeros(0),
               np.zeros(0, dtype=object), np.zeros(0), np.zeros(0))
    dem = os.path.join(folder, "dem.tif")
    return Block(images, oc["point_id"], oc["image_id"], _floats(oc["sample"], p_obs, "sample"),
                 _floats(oc["line"], p_obs, "line"), sig, *pts,
                 dem=dem if os.path.isfile(dem) else None, folder=folder)


def read_point_layer(
    path: str,
    *,
    layer: str | int | None = None,
    point_field: str = "point_id",
    image_field: str | None = "image_id",
    sample_field: str | None = "sample",
    line_field: str | None = "line",
    height_field: str | None = "height",
    role_field: str | None = "role",
) -> dict[str, np.ndarray]:
    """Read observations or ground points from any OGR layer (GeoPackage, CSV, shapefile, ...).

    With ``sample_field``/``line_field`` present the rows are observations (``point_id``,
    ``image_id``, ``sample``, ``line``); otherwise ground points from the geometry (lon/lat,
    reprojected to WGS84) and ``height_field``. Returns a dict of arrays; InputError naming the
    missing field and the available ones.
    """
    from osgeo import ogr, osr

    ds = ogr.Open(os.fspath(path))
    if ds is None:
        raise InputError(f"{path}: cannot open as a vector layer (OGR).")
    lyr = ds.GetLayer(layer if layer is not None else 0)
    if lyr is None:
        raise InputError(f"{path}: no layer {layer!r}.")
    defn = lyr.GetLayerDefn()
    names = [defn.GetFieldDefn(i).GetName() for i in range(defn.GetFieldCount())]
    lower = {n.lower(): n for n in names}

    def fld(name: str | None, required: bool) -> str | None:
        if name is None:
            return None
        if name.lower() in lower:
            return lower[name.lower()]
        if required:
            raise InputError(f"{path}: field {name!r} not found; fields: {names}.")
        return None

    pf = fld(point_field, True)
    sf, lf = fld(sample_field, False), fld(line_field, False)
    obs_mode = sf is not None and lf is not None
    imf = fld(image_field, obs_mode)
    out: dict[str, list[Any]] = {"point_id": []}
    if obs_mode:
        out.update(image_id=[], sample=[], line=[])
    else:
        out.update(lon=[], lat=[], height=[], role=[])
    ct = None
    srs = lyr.GetSpatialRef()
    if not obs_mode and srs is not None:
        wgs = osr.SpatialReference()
        wgs.ImportFromEPSG(4326)
        wgs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
        srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
        ct = osr.CoordinateTransformation(srs, wgs)
    hf, rf = fld(height_field, False), fld(role_field, False)
    for f in lyr:
        out["point_id"].append(str(f.GetField(pf)))
        if obs_mode:
            out["image_id"].append(str(f.GetField(imf)))
            out["sample"].append(float(f.GetField(sf)))
            out["line"].append(float(f.GetField(lf)))
        else:
            g = f.GetGeometryRef()
            if g is None:
                raise InputError(f"{path}: feature {f.GetFID()} has no geometry.")
            x, y = g.GetX(), g.GetY()
            z = g.GetZ() if g.Is3D() else math.nan
            if ct is not None:
                x, y, _ = ct.TransformPoint(x, y)
            out["lon"].append(x)
            out["lat"].append(y)
            out["height"].append(float(f.GetField(hf)) if hf and f.GetField(hf) is not None
                                 else z)
            out["role"].append(str(f.GetField(rf)).lower() if rf else "control")
    return {k: np.asarray(v) for k, v in out.items()}


def read_qgis_points(
    path: str, image_id: str, *, height: Any = None, image_height: int | None = None
) -> dict[str, np.ndarray]:
    """GCPs of a QGIS georeferencer ``.points`` file (``mapX,mapY,sourceX,sourceY,enable,...``).

    ``mapX``/``mapY`` must be WGS84 lon/lat (a ``#CRS:`` header naming another CRS is
    reprojected through pyproj); ``sourceY`` is negative in the georeferencer (pixel rows
    downwards) and becomes ``line = -sourceY``. Heights come from ``height`` (a number or a
    height source such as a DEM; required, the file has none). Disabled rows are dropped.
    """
    crs = None
    rows = []
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for raw in fh:
                s = raw.strip()
                if not s:
                    continue
                if s.startswith("#"):
                    if s.upper().startswith("#CRS:"):
                        crs = s[5:].strip()
                    continue
                rows.append(s)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the .points file ({exc}).") from exc
    if not rows:
        raise InputError(f"{path}: no GCP in the .points file.")
    header = [h.strip().lower() for h in rows[0].split(",")]
    need = ("mapx", "mapy", "sourcex", "sourcey")
    for c in need:
        if c not in header:
            raise InputError(f"{path}: missing column {c!r} (header {header}).")
    vals = [[v.strip() for v in r.split(",")] for r in rows[1:]]
    col = {h: [v[i] if i < len(v) else "" for v in vals] for i, h in enumerate(header)}
    x = np.array(col["mapx"], float)
    y = np.array(col["mapy"], float)
    en = np.array([v != "0" for v in col.get("enable", ["1"] * len(vals))], bool)
    if crs and crs.upper() not in ("EPSG:4326", ""):
        import pyproj

        tr = pyproj.Transformer.from_crs(pyproj.CRS.from_user_input(crs), 4326, always_xy=True)
        x, y = tr.transform(x, y)
    if height is None:
        raise InputError(f"{path}: a .points file has no heights; give a DEM or a height.")
    h = height.heights(x, y) if hasattr(height, "heights") else np.full(x.size, float(height))
    ids = np.array([f"{image_id}_gcp{k + 1}" for k in range(x.size)], dtype=object)
    line = -np.array(col["sourcey"], float)
    return {"point_id": ids[en], "image_id": np.full(int(en.sum()), image_id, dtype=object),
            "sample": np.array(col["sourcex"], float)[en], "line": line[en], "lon": x[en],
            "lat": y[en], "height": np.asarray(h, float)[en]}
