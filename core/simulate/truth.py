"""The simulated block in memory (:class:`SimulatedBlock`) and :func:`load_truth` (from a folder).

Truth API
    ``block.true_model(image_id)`` and ``block.nominal_model(image_id)`` return
    :class:`.sensor.PushbroomModel` objects with

    - ``project(lon, lat, h) -> (sample, line)`` and ``localize(sample, line, h) -> (lon, lat)``
      (GDAL pixels, WGS84 degrees, ellipsoidal metres; ``h`` may be a height source such as
      ``block.terrain`` or a :class:`egsm.core.dem.DemHeightSource`),
    - ``focal_length`` (px), ``principal_point`` ((x0, y0) px),
    - ``position(line)`` -> (n, 3) ECEF m, ``velocity(line)`` -> (n, 3) ECEF m/s,
    - ``rotation(line)`` -> (n, 3, 3) = ``R_s @ R_o``, mapping **ECEF components to camera
      components** (rows = camera axes in ECEF); ``orbital_rotation`` (R_o, ECEF -> orbital) and
      ``sensor_rotation`` (R_s, orbital -> camera) separately,
    - ``line_time(line)`` -> seconds since the pass epoch (``model.epoch_utc``; images of one pass
      share it, so their line times are on one axis).

    The **true** model carries the platform jitter and CCD deformation; the **nominal** one (the
    model the vendor RPC ``block.vendor_rpc(image_id)`` is fitted to) has neither but has the
    vendor's position/attitude biases.

Tables (numpy arrays of equal length; ids are str arrays)
    :class:`Points`: every point (tie, control, check) with its true ground coordinates and, for
    control/check points, the published coordinates (truth + the declared ground noise).
    :class:`Observations`: one row per (point, image): noisy GDAL image coordinates (what
    ``observations.csv`` holds), the noise-free true-model coordinates, sigma and outlier flag.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..rpc.fit import FitReport
from ..rpc.model import RPCModel
from .scenarios import Scenario, SimImage
from .sensor import PushbroomModel
from .terrain import Terrain

TRUTH_DIR = "truth"
BLOCK_JSON = "block.json"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Points:
    """All simulated points. Ground: WGS84 degrees, ellipsoidal metres.

    ``role``: "tie" | "control" | "check". ``lon_pub``/``lat_pub``/``height_pub``: the coordinates
    published in ``points.csv`` (control/check: truth + ground noise; NaN for ties);
    ``sigma_xy``/``sigma_h``: their declared standard deviations (m; NaN for ties).
    """

    point_id: np.ndarray
    lon: np.ndarray
    lat: np.ndarray
    height: np.ndarray
    role: np.ndarray
    lon_pub: np.ndarray
    lat_pub: np.ndarray
    height_pub: np.ndarray
    sigma_xy: np.ndarray
    sigma_h: np.ndarray

    def __len__(self) -> int:
        return int(self.point_id.size)

    def select(self, mask: np.ndarray) -> Points:
        """Rows where ``mask`` is True."""
        return Points(*(getattr(self, f)[mask] for f in self.__dataclass_fields__))

    def index(self) -> dict[str, int]:
        """point_id -> row."""
        return {str(p): i for i, p in enumerate(self.point_id)}


@dataclass(frozen=True)
class Observations:
    """Image observations (GDAL pixels): noisy ``sample``/``line`` and noise-free ``*_true``."""

    point_id: np.ndarray
    image_id: np.ndarray
    sample: np.ndarray
    line: np.ndarray
    sample_true: np.ndarray
    line_true: np.ndarray
    sigma: np.ndarray
    outlier: np.ndarray

    def __len__(self) -> int:
        return int(self.point_id.size)

    def select(self, mask: np.ndarray) -> Observations:
        """Rows where ``mask`` is True."""
        return Observations(*(getattr(self, f)[mask] for f in self.__dataclass_fields__))

    def of_image(self, image_id: str) -> Observations:
        """The observations of one image."""
        return self.select(self.image_id == image_id)


@dataclass
class SimulatedBlock:
    """A simulated block: scenario (models, terrain), vendor RPCs, points and observations.

    ``block_dir`` is the folder it was written to / loaded from (``None`` if in memory only);
    ``files`` maps logical names ("images_csv", "observations_csv", "points_csv", "dem",
    "dem_egm96", "truth_json", "orthophoto", "image:<id>") to paths.
    """

    scenario: Scenario
    vendor_rpcs: dict[str, RPCModel]
    fit_reports: dict[str, FitReport]
    points: Points
    observations: Observations
    options: dict[str, Any]
    block_dir: str | None = None
    files: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    #: rendered pixels per image id (uint8, rows x cols) when the block was rendered in memory
    rendered: dict[str, np.ndarray] | None = None
    #: truth orthophoto (uint8 array, GDAL geotransform of an EPSG:4326 grid) when rendered
    orthophoto: tuple[np.ndarray, Any] | None = None

    # -- accessors --------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        """Scenario name."""
        return self.scenario.name

    @property
    def seed(self) -> int:
        """Random seed."""
        return self.scenario.seed

    @property
    def terrain(self) -> Terrain:
        """The analytic true terrain (a height source, ellipsoidal metres)."""
        return self.scenario.terrain

    @property
    def image_ids(self) -> list[str]:
        """Image ids in block order."""
        return [im.image_id for im in self.scenario.images]

    def image(self, image_id: str) -> SimImage:
        """The :class:`.scenarios.SimImage` (id, sensor, true/nominal models)."""
        return self.scenario.image(image_id)

    def sensor(self, image_id: str) -> str:
        """Sensor (camera) name of an image, as in ``images.csv``."""
        return self.image(image_id).sensor

    def true_model(self, image_id: str) -> PushbroomModel:
        """The true model (jitter + CCD deformation) of an image."""
        return self.image(image_id).true_model

    def nominal_model(self, image_id: str) -> PushbroomModel:
        """The nominal (vendor) model of an image: no jitter/deformation, with biases."""
        return self.image(image_id).nominal_model

    def vendor_rpc(self, image_id: str) -> RPCModel:
        """The vendor RPC of an image (fitted to the nominal model)."""
        try:
            return self.vendor_rpcs[image_id]
        except KeyError:
            raise KeyError(f"unknown image {image_id!r}; images: {self.image_ids}") from None

    def passes(self) -> dict[str, list[str]]:
        """Pass id -> image ids of that pass (one platform, one jitter, one line-time axis)."""
        out: dict[str, list[str]] = {}
        for im in self.scenario.images:
            out.setdefault(im.true_model.pass_id, []).append(im.image_id)
        return out

    def truth_orthophoto(
        self,
        geotransform: tuple[float, float, float, float, float, float],
        shape: tuple[int, int],
        crs: int | str = 4326,
    ) -> np.ndarray:
        """The ground texture on any grid (uint8 rows x cols; GDAL geotransform, CRS): what a
        perfect orthorectification of the rendered images gives (rendered scenarios)."""
        from .block import texture_for
        from .render import render_orthophoto

        return render_orthophoto(self.terrain, texture_for(self.scenario), geotransform, shape,
                                 crs)

    def write(self, out_dir: str | os.PathLike[str], **kwargs: Any) -> dict[str, str]:
        """Write the block in the exchange format (see :func:`egsm.core.simulate.write_block`);
        sets ``block_dir`` and ``files`` and returns the files."""
        from .block import write_block

        kwargs.setdefault("rendered", self.rendered)
        kwargs.setdefault("ortho", self.orthophoto)
        kwargs.setdefault("geoid_dem", bool(self.options.get("geoid_dem", False)))
        files = write_block(self, out_dir, **kwargs)
        self.block_dir = os.fspath(out_dir)
        self.files = files
        return files

    @property
    def n_observations(self) -> int:
        """Number of rows of ``observations.csv``."""
        return len(self.observations)

    def truth_rms(self, models: Mapping[str, Any]) -> float:
        """RMS (px, 2-D) over every observation of the images in ``models`` of
        ``model.project(true ground point) - noise-free true image coordinate``: how close
        (adjusted) sensor models are to the true sensors. ``models``: image id -> any model
        with ``project(lon, lat, h)``; images not in it are skipped."""
        ob, pt = self.observations, self.points
        index = pt.index()
        rows = np.array([index[p] for p in ob.point_id])
        d2 = []
        for iid in self.image_ids:
            if iid not in models:
                continue
            m = ob.image_id == iid
            s, l_ = models[iid].project(pt.lon[rows[m]], pt.lat[rows[m]], pt.height[rows[m]])
            d2.append((s - ob.sample_true[m]) ** 2 + (l_ - ob.line_true[m]) ** 2)
        return float(np.sqrt(np.nanmean(np.concatenate(d2)))) if d2 else float("nan")

    def summary(self) -> dict[str, Any]:
        """Counts and fit statistics (JSON-able)."""
        roles = self.points.role
        return {
            "scenario": self.name,
            "seed": self.seed,
            "images": self.image_ids,
            "n_tie": int(np.sum(roles == "tie")),
            "n_control": int(np.sum(roles == "control")),
            "n_check": int(np.sum(roles == "check")),
            "n_observations": self.n_observations,
            "n_outliers": int(np.sum(self.observations.outlier)),
            "rpc_check_rms_px": {k: r.check_rms for k, r in self.fit_reports.items()},
            "rpc_check_max_px": {
                k: max(r.check_max_line or 0.0, r.check_max_sample or 0.0)
                for k, r in self.fit_reports.items()
            },
            "timings_s": dict(self.timings),
            "block_dir": self.block_dir,
        }


# ------------------------------------------------------------------------------------------------
# loading
# ------------------------------------------------------------------------------------------------
def _read_csv(path: str) -> dict[str, list[str]]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc}") from exc
    if not rows:
        raise InputError(f"{path} is empty (expected a header line).")
    header = rows[0]
    cols: dict[str, list[str]] = {h: [] for h in header}
    for r in rows[1:]:
        if not r:
            continue
        for h, v in zip(header, r, strict=False):
            cols[h].append(v)
    return cols


def _f(col: list[str]) -> np.ndarray:
    return np.array([float(v) if v != "" else np.nan for v in col], float)


def load_truth(block_dir: str | os.PathLike[str]) -> SimulatedBlock:
    """Rebuild the :class:`SimulatedBlock` (models, terrain, RPCs, points, observations) of a
    block folder written by :func:`egsm.core.simulate.simulate_block`.

    Raises:
        InputError: the folder has no ``truth/block.json`` or a file is unreadable.
    """
    block_dir = os.fspath(block_dir)
    jpath = os.path.join(block_dir, TRUTH_DIR, BLOCK_JSON)
    try:
        with open(jpath, encoding="utf-8") as fh:
            meta = json.load(fh)
    except OSError as exc:
        raise InputError(
            f"{jpath}: cannot read the simulator truth ({exc}); is {block_dir} a simulated block?"
        ) from exc
    terrain = Terrain.from_dict(meta["terrain"])
    images = []
    rpcs: dict[str, RPCModel] = {}
    reports: dict[str, FitReport] = {}
    for d in meta["images"]:
        true_m = PushbroomModel.from_dict(d["true_model"])
        nom_m = PushbroomModel.from_dict(d["nominal_model"])
        images.append(SimImage(d["image_id"], d["sensor"], true_m, nom_m))
        rpcs[d["image_id"]] = RPCModel.from_gdal_metadata(
            d["vendor_rpc"], width=true_m.width, height=true_m.height, sensor=d["sensor"],
            source=os.path.join(block_dir, d["path"]), fmt="simulated",
        )
        reports[d["image_id"]] = FitReport(**d["rpc_fit_report"])
    sc = Scenario(
        meta["scenario"], int(meta["seed"]), meta["params"], terrain, tuple(images),
        tuple(meta["region"]), tuple(meta["height_range"]),  # type: ignore[arg-type]
        bool(meta.get("render", False)),
    )
    pc = _read_csv(os.path.join(block_dir, TRUTH_DIR, "points.csv"))
    points = Points(
        np.array(pc["point_id"], dtype=str), _f(pc["lon"]), _f(pc["lat"]), _f(pc["height"]),
        np.array(pc["role"], dtype=str), _f(pc["lon_pub"]), _f(pc["lat_pub"]),
        _f(pc["height_pub"]), _f(pc["sigma_xy"]), _f(pc["sigma_h"]),
    )
    oc = _read_csv(os.path.join(block_dir, TRUTH_DIR, "observations.csv"))
    obs = Observations(
        np.array(oc["point_id"], dtype=str), np.array(oc["image_id"], dtype=str),
        _f(oc["sample_obs"]), _f(oc["line_obs"]), _f(oc["sample"]), _f(oc["line"]),
        _f(oc["sigma"]), np.array([v == "1" for v in oc["outlier"]], bool),
    )
    files = {k: os.path.join(block_dir, v) for k, v in meta.get("files", {}).items()}
    return SimulatedBlock(sc, rpcs, reports, points, obs, dict(meta.get("options", {})),
                          block_dir, files, dict(meta.get("timings_s", {})))

