"""Block description for the adjustment: images, image observations, control/check points.

A :class:`Block` is what :func:`egsm.core.adjustment.adjust_block` adjusts. Build it with
:func:`read_block` (a folder in the block exchange format of :mod:`egsm.core.simulate.block`:
``images.csv``, ``observations.csv``, ``points.csv``, optional ``dem.tif``), with
:meth:`Block.from_simulated` (an in-memory :class:`~egsm.core.simulate.SimulatedBlock`), or
directly from arrays. Extra readers: :func:`read_point_layer` (any OGR point/table layer with
field choices), :func:`read_observation_layer` (image observations from any OGR table, e.g. a
GeoPackage; :meth:`Block.with_observations` puts them in a block) and :func:`read_qgis_points`
(QGIS georeferencer ``.points`` GCP files).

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

__all__ = ["BlockImage", "Block", "as_block", "read_block", "read_point_layer",
           "read_observation_layer", "read_qgis_points"]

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
            sig = np.asarray(observations.get("sigma", np.full(op.size, np.nan)), float)
            (blk.obs_point, blk.obs_image, blk.obs_sample, blk.obs_line,
             blk.obs_sigma) = self._merged_observations(
                op, oi, np.asarray(observations["sample"], float),
                np.asarray(observations["line"], float), sig)
        blk.__post_init__()
        return blk

    def _merged_observations(
        self, op: np.ndarray, oi: np.ndarray, sample: np.ndarray, line: np.ndarray,
        sigma: np.ndarray,
    ) -> tuple[np.ndarray, ...]:
        """This block's observation columns with ``op, oi, sample, line, sigma`` appended; an
        old row of an appended (point, image) pair is left out (the new one replaces it)."""
        new_key = np.char.add(np.char.add(op.astype(str), "\x00"), oi.astype(str))
        old_key = np.char.add(np.char.add(self.obs_point.astype(str), "\x00"),
                              self.obs_image.astype(str))
        keep = ~np.isin(old_key, new_key)
        return (np.concatenate([self.obs_point[keep], op]),
                np.concatenate([self.obs_image[keep], oi]),
                np.concatenate([self.obs_sample[keep], sample]),
                np.concatenate([self.obs_line[keep], line]),
                np.concatenate([self.obs_sigma[keep], sigma]))

    def with_observations(
        self,
        point_id: Any,
        image_id: Any,
        sample: Any,
        line: Any,
        sigma: Any = None,
        *,
        mode: str = "replace",
        validate: bool = True,
        source: str | None = None,
    ) -> Block:
        """A copy whose image observations come from these arrays (e.g. an observation layer).

        Args:
            point_id, image_id: one id per observation (str; matched to ``points.csv`` and
                the image list).
            sample, line: image coordinates, px, in the convention of ``observations.csv``
                (GDAL pixels, (0, 0) = top-left corner of the top-left pixel).
            sigma: a priori sigma per observation (px); None / NaN = the median of the
                others (1 px when none is given), as for ``observations.csv``.
            mode: "replace" (default: the block's observations are replaced, what a user
                giving a layer expects) or "append" (added to the block's observations; a
                (point, image) pair already in the block is replaced by the new row).
            validate: apply :meth:`validated` (the drop rules of every adjustment: unknown
                image ids, coordinates outside the image, duplicates, points seen by one image
                only; counts in ``drops``, one message per reason) before returning; a block
                with no usable observation left raises InputError.
            source: name of the origin for the message (e.g. the layer path).

        Control/check points and images are unchanged; the block is not modified.
        """
        if mode not in ("replace", "append"):
            raise InputError(f"with_observations: mode {mode!r}; choose replace or append.")
        op = np.asarray(point_id, dtype=object).astype(str).ravel()
        oi = np.asarray(image_id, dtype=object).astype(str).ravel()
        n = op.size
        cols = {}
        for name, v in (("image_id", oi), ("sample", sample), ("line", line)):
            a = np.asarray(v, dtype=object if name == "image_id" else float).ravel()
            if a.size != n:
                raise InputError(f"with_observations: {name} has {a.size} values for {n} "
                                 "point ids; every observation needs one of each.")
            cols[name] = a
        sig = (np.full(n, np.nan) if sigma is None
               else np.broadcast_to(np.asarray(sigma, float), (n,)).astype(float))
        if mode == "append":
            arrays = self._merged_observations(op, oi, cols["sample"], cols["line"], sig)
        else:
            arrays = (op, oi, cols["sample"], cols["line"], sig)
        what = f" from {source}" if source else ""
        msg = (f"observations replaced by {n} row(s){what}" if mode == "replace"
               else f"{n} observation row(s) appended{what}")
        blk = replace(self, obs_point=arrays[0], obs_image=arrays[1], obs_sample=arrays[2],
                      obs_line=arrays[3], obs_sigma=arrays[4], drops=dict(self.drops),
                      messages=list(self.messages) + [msg])
        return blk.validated() if validate else blk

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
        with np.errstate(invalid="ignore"):  # sigma <= 0 or missing: the median of the others
            out.obs_sigma = np.where(out.obs_sigma > 0, out.obs_sigma, np.nan)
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


def _floats(col: list[Any], path: str, name: str, *, first_row: int = 2,
            kind: str = "column") -> np.ndarray:
    """Numbers of one table column: ``""`` / None = NaN, anything else must parse as a float
    (InputError naming ``path``, the column and the row: ``first_row`` = number of the first
    value's row, 2 for a CSV file with a header line, 1 for the features of a layer)."""
    out = np.empty(len(col))
    for k, v in enumerate(col):
        if v is None or v == "":
            out[k] = math.nan
            continue
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{path}: {kind} {name!r} row {k + first_row}: {v!r} is not a "
                             "number.") from None
    return out


def as_block(block: Any) -> Block:
    """A :class:`Block` from a block folder (:func:`read_block`), a Block (returned as is) or a
    :class:`~egsm.core.simulate.SimulatedBlock` (:meth:`Block.from_simulated`)."""
    if isinstance(block, Block):
        return block
    if isinstance(block, (str, os.PathLike)):
        return read_block(block)
    if hasattr(block, "nominal_model") and hasattr(block, "observations"):
        return Block.from_simulated(block)
    raise InputError(f"block must be a folder, a Block or a SimulatedBlock, got "
                     f"{type(block).__name__}.")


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


def _open_layer(source: Any, layer: str | int | None) -> tuple[Any, Any, str, list[str]]:
    """Open an OGR layer: ``source`` a path or a QGIS OGR layer source
    (``/path/file.gpkg|layername=obs``); ``layer`` a name or index (default: the source's
    ``layername``/``layerid``, else the first layer). Returns (dataset, layer, label, field
    names); the dataset must be kept alive while the layer is used."""
    from osgeo import ogr

    text = os.fspath(source)
    path, _, opts = text.partition("|")
    for item in opts.split("|") if opts else []:
        key, _, val = item.partition("=")
        if layer is None and key.strip().lower() == "layername" and val:
            layer = val
        elif layer is None and key.strip().lower() == "layerid" and val.strip().isdigit():
            layer = int(val)
    ds = ogr.Open(path)
    if ds is None:
        raise InputError(f"{path}: cannot open as a vector layer or table (OGR); give a "
                         "GeoPackage, CSV, shapefile or another file OGR reads.")
    lyr = ds.GetLayer(layer if layer is not None else 0)
    if lyr is None:
        names = [ds.GetLayer(i).GetName() for i in range(ds.GetLayerCount())]
        raise InputError(f"{path}: no layer {layer!r}; layers: {names}.")
    label = path if layer is None else f"{path} (layer {layer})"
    defn = lyr.GetLayerDefn()
    names = [defn.GetFieldDefn(i).GetName() for i in range(defn.GetFieldCount())]
    return ds, lyr, label, names


def _field_finder(label: str, names: list[str]) -> Any:
    """``find(name, what, required)`` -> the layer's field name (case-insensitive match), None
    when absent and not required; InputError naming the field and the available ones."""
    lower = {n.lower(): n for n in names}

    def find(name: str | None, what: str, required: bool) -> str | None:
        if not name:
            if required:
                raise InputError(f"{label}: no field given for the {what}; fields: {names}.")
            return None
        if name.lower() in lower:
            return lower[name.lower()]
        if required:
            raise InputError(f"{label}: field {name!r} ({what}) not found; fields: {names}.")
        return None

    return find


def _id_text(v: Any) -> str:
    """An id field value as text (integers stored as reals lose their ``.0``)."""
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return "" if v is None else str(v).strip()


def _layer_columns(lyr: Any, fields: list[str]) -> dict[str, list[Any]]:
    """The raw values of ``fields`` over all features, in feature order."""
    defn = lyr.GetLayerDefn()
    idx = [defn.GetFieldIndex(f) for f in fields]
    cols: dict[str, list[Any]] = {f: [] for f in fields}
    lyr.ResetReading()
    for feat in lyr:
        for f, i in zip(fields, idx, strict=True):
            cols[f].append(feat.GetField(i) if feat.IsFieldSetAndNotNull(i) else None)
    return cols


def read_observation_layer(
    source: Any,
    *,
    layer: str | int | None = None,
    point_field: str = "point_id",
    image_field: str = "image_id",
    sample_field: str = "sample",
    line_field: str = "line",
    sigma_field: str | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Image observations from any OGR layer or table (GeoPackage, CSV, shapefile .dbf, ...).

    One row per measurement, like ``observations.csv``; no geometry needed (a geometry is
    ignored). Field names are matched case-insensitively; the defaults are the column names of
    ``observations.csv``.

    Args:
        source: file path or QGIS OGR layer source (``/path/obs.gpkg|layername=obs``).
        layer: layer name or index (default: the source's layername, else the first layer).
        point_field, image_field: point id / image id fields (text or integer).
        sample_field, line_field: image coordinates, px, in the convention of
            ``observations.csv`` (GDAL pixels, (0, 0) = top-left corner of the top-left pixel);
            numeric fields or text holding numbers.
        sigma_field: a priori sigma (px) per observation, or None (NaN: the adjustment uses
            the median of the given sigmas, 1 px when there is none).

    Returns:
        ``(point_id, image_id, sample, line, sigma)`` arrays (str, str, float px, float px,
        float px), in feature order; empty numbers are NaN (dropped later by
        :meth:`Block.validated`).

    Raises:
        InputError: unreadable source, missing field (named with the available ones), a
        non-numeric value (field and row, 1 = the first feature), an empty id, no rows.
    """
    ds, lyr, label, names = _open_layer(source, layer)
    find = _field_finder(label, names)
    pf = find(point_field, "point id", True)
    imf = find(image_field, "image id", True)
    sf = find(sample_field, "sample (px)", True)
    lf = find(line_field, "line (px)", True)
    sgf = find(sigma_field, "sigma (px)", True) if sigma_field else None
    cols = _layer_columns(lyr, [f for f in (pf, imf, sf, lf, sgf) if f])
    del lyr, ds
    n = len(cols[pf])
    if n == 0:
        raise InputError(f"{label}: no observation rows.")
    out_ids = []
    for f, what in ((pf, "point id"), (imf, "image id")):
        ids = np.array([_id_text(v) for v in cols[f]], dtype=object)
        empty = np.flatnonzero(ids == "")
        if empty.size:
            raise InputError(f"{label}: field {f!r} ({what}) is empty in row(s) "
                             f"{(empty[:5] + 1).tolist()}.")
        out_ids.append(ids.astype(str))
    num = [_floats(cols[f], label, f, first_row=1, kind="field") for f in (sf, lf)]
    sig = (_floats(cols[sgf], label, sgf, first_row=1, kind="field") if sgf
           else np.full(n, np.nan))
    return out_ids[0], out_ids[1], num[0], num[1], sig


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
    ``image_id``, ``sample``, ``line``; :func:`read_observation_layer`); otherwise ground
    points from the geometry (lon/lat, reprojected to WGS84) and ``height_field``. Returns a
    dict of arrays; InputError naming the missing field and the available ones.
    """
    from osgeo import osr

    ds, lyr, label, names = _open_layer(path, layer)
    find = _field_finder(label, names)
    pf = find(point_field, "point id", True)
    sf = find(sample_field, "sample (px)", False)
    lf = find(line_field, "line (px)", False)
    if sf is not None and lf is not None:
        del lyr, ds
        pid, iid, s_, l_, _ = read_observation_layer(
            path, layer=layer, point_field=pf, image_field=image_field or "image_id",
            sample_field=sf, line_field=lf)
        return {"point_id": pid, "image_id": iid, "sample": s_, "line": l_}
    out: dict[str, list[Any]] = {"point_id": [], "lon": [], "lat": [], "height": [], "role": []}
    ct = None
    srs = lyr.GetSpatialRef()
    if srs is not None:
        wgs = osr.SpatialReference()
        wgs.ImportFromEPSG(4326)
        wgs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
        srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
        ct = osr.CoordinateTransformation(srs, wgs)
    hf = find(height_field, "height (m)", False)
    rf = find(role_field, "role", False)
    for k, f in enumerate(lyr, start=1):
        out["point_id"].append(_id_text(f.GetField(pf)))
        g = f.GetGeometryRef()
        if g is None:
            raise InputError(f"{label}: feature {f.GetFID()} has no geometry.")
        x, y = g.GetX(), g.GetY()
        z = g.GetZ() if g.Is3D() else math.nan
        if ct is not None:
            x, y, _ = ct.TransformPoint(x, y)
        out["lon"].append(x)
        out["lat"].append(y)
        hv = f.GetField(hf) if hf else None
        out["height"].append(z if hv is None else _floats([hv], label, hf, first_row=k,
                                                           kind="field")[0])
        out["role"].append(str(f.GetField(rf)).lower() if rf else "control")
    return {k: np.asarray(v) for k, v in out.items()}


def read_qgis_points(
    path: str, image_id: str, *, height: Any = None, image_height: int | None = None
) -> dict[str, np.ndarray]:
    """GCPs of a QGIS georeferencer ``.points`` file of one image.

    Format (QGIS writes it; QGIS 3.22 names the pixel columns ``pixelX,pixelY``, 3.26 and later
    ``sourceX,sourceY``; both are read)::

        #CRS: <WKT or authority id of the map coordinates' CRS>      (optional line)
        mapX,mapY,pixelX,pixelY,enable,dX,dY,residual
        116.1234,39.9876,1520.25,-3310.5,1,0,0,0

    ``mapX``/``mapY``: map coordinates in the ``#CRS`` (WGS84 lon/lat without that line;
    reprojected to WGS84 lon/lat through pyproj otherwise). ``pixelX``/``pixelY``: the
    georeferencer's pixel coordinates of the unreferenced raster, x right from the left edge
    and y **negative** downwards from the top edge, so ``sample = pixelX`` and ``line =
    -pixelY`` in the GDAL convention ((0, 0) = top-left corner of the top-left pixel).
    ``enable`` 0 drops the row. Heights come from ``height`` (a number or a height source such
    as a DEM; required, the file has none). Point ids are ``<image_id>_gcp<row>`` (1-based
    over all rows, disabled ones included).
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
    for new_name, old_name in (("sourcex", "pixelx"), ("sourcey", "pixely")):
        if new_name not in header and old_name in header:
            header[header.index(old_name)] = new_name
    for c in ("mapx", "mapy", "sourcex", "sourcey"):
        if c not in header:
            raise InputError(f"{path}: missing column {c!r} (header {header}); a georeferencer "
                             ".points file starts with mapX,mapY,pixelX,pixelY,enable (or "
                             "mapX,mapY,sourceX,sourceY,enable).")
    vals = [[v.strip() for v in r.split(",")] for r in rows[1:]]
    if not vals:
        raise InputError(f"{path}: no GCP in the .points file (header only).")
    col = {h: [v[i] if i < len(v) else "" for v in vals] for i, h in enumerate(header)}
    x, y, sx, sy = (_floats(col[c], path, c, kind="column") for c in
                    ("mapx", "mapy", "sourcex", "sourcey"))
    en = np.array([v.strip().lower() not in ("0", "false") for v in
                   col.get("enable", ["1"] * len(vals))], bool)
    bad = en & ~(np.isfinite(x) & np.isfinite(y) & np.isfinite(sx) & np.isfinite(sy))
    if np.any(bad):
        raise InputError(f"{path}: row(s) {(np.flatnonzero(bad)[:5] + 2).tolist()} lack map or "
                         "pixel coordinates.")
    if crs:
        import pyproj

        try:
            src = pyproj.CRS.from_user_input(crs)
        except pyproj.exceptions.CRSError as exc:
            raise InputError(f"{path}: unreadable #CRS line ({exc}).") from exc
        if not src.equals(pyproj.CRS.from_epsg(4326), ignore_axis_order=True):
            tr = pyproj.Transformer.from_crs(src, 4326, always_xy=True)
            x, y = tr.transform(x, y)
    if height is None:
        raise InputError(f"{path}: a .points file has no heights; give a DEM or a height.")
    h = height.heights(x, y) if hasattr(height, "heights") else np.full(x.size, float(height))
    ids = np.array([f"{image_id}_gcp{k + 1}" for k in range(x.size)], dtype=object)
    return {"point_id": ids[en], "image_id": np.full(int(en.sum()), image_id, dtype=object),
            "sample": sx[en], "line": -sy[en], "lon": np.asarray(x, float)[en],
            "lat": np.asarray(y, float)[en], "height": np.asarray(h, float)[en]}
