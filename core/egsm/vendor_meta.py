"""Vendor physical-model metadata and its comparison with a recovered EGSM (seed Fig. 7).

Readers (no maths on the files beyond unit conversion):

- **Maxar/DigitalGlobe XML** (``<isd>`` with ``IMD``, ``EPH``, ``ATT``, ``GEO``): ephemeris
  (ECEF m, m/s; ``STARTTIME + (k - 1) TIMEINTERVAL``), attitude quaternions ``q1 q2 q3 q4``
  (``q4`` scalar; spacecraft body -> ECEF), the line time (a linear fit of the ``TLCLIST``
  (row, seconds after ``TLCTIME``) pairs, which also covers reverse scans; else
  ``FIRSTLINETIME + i / AVGLINERATE`` for row ``i``) and the camera
  (``PRINCIPAL_DISTANCE`` mm, ``DETECTOR_MOUNTING``: ``DETORIGINX/Y`` mm, ``DETPITCH`` mm,
  ``CAMERA_ATTITUDE`` quaternion camera -> body).
- **CNES DIMAP** ephemeris: v2/v3 (Pleiades, SPOT 6/7, Pleiades Neo: ``Point`` with
  ``LOCATION_XYZ``, ``VELOCITY_XYZ``, ``TIME``), SPOT DIMAP v1 (``Point`` with ``Location``/
  ``Velocity`` ``X Y Z``, ``TIME``) and the PHR system-product DIMAP v1 (``Doris_Point``:
  ``LOCATION_VALUES`` cm, ``VELOCITY_VALUES`` mm/s, ``TAI_TIME``); the line period
  (``LINE_PERIOD`` / ``PA_LINE_PERIOD``) and, for SPOT 1-5, ``SCENE_CENTER_TIME`` /
  ``SCENE_CENTER_LINE`` (1-based).

Comparison (:func:`compare_with_vendor`), every ~1 % of the image lines:

- ``f`` (px): Maxar ``PD / DETPITCH``; principal point ``y0`` (GDAL sample where the detector
  line crosses the camera's principal axis): ``DETORIGINY / DETPITCH + 0.5`` (Basic1B column 0 =
  detector 0; single detector array). DIMAP: not in the metadata (``nan``).
- Projection centre: vendor ephemeris at the line time (cubic Hermite through positions and
  velocities) minus ``EgsmModel.position(l)``, ECEF m and in the EGSM's orbital frame (along
  track ``x``, across ``y``, radial ``z``). Without an explicit line time (DIMAP v2/v3 and the
  PHR system product) the time of each line is the one of the nearest vendor orbit point, a
  line time ``t0 + l dt`` is fitted to them (``dt`` is reported against the vendor's line
  period) and the differences are taken at that fitted time: the along-track difference then
  only shows what a linear time axis cannot absorb.
- Attitude (Maxar): for every line the rotation best mapping the EGSM's lines of sight of the
  line onto the vendor's (camera vector ``(DETORIGINX, DETORIGINY - c DETPITCH, PD)`` of
  detector ``c``, rotated camera -> body -> ECEF; the sign conventions are chosen once per file
  as those whose ground points best match the RPC, reported as ``vendor_vs_rpc_m``), as
  roll/pitch/yaw about the EGSM's orbital axes, arcsec. The EGSM's equivalent ``f`` differs
  from the vendor's on WorldView (refraction and aberration are in the RPC), so a part of the
  difference is that scale, not the pointing.
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError

#: TAI - UTC (s) after 2017-01-01 (PHR system products time-stamp their ephemeris in TAI).
TAI_MINUS_UTC_2017 = 37.0


@dataclass(frozen=True)
class VendorMetadata:
    """Physical-model metadata of one image (times: seconds since ``epoch_utc``).

    Attributes:
        source: metadata file.
        kind: ``"maxar-xml"`` or ``"dimap"``.
        epoch_utc: ISO UTC time of ``t = 0`` (the first ephemeris point).
        eph_t, eph_pos, eph_vel: ephemeris times (s), ECEF positions (m) and velocities (m/s).
        att_t, att_quat: attitude times (s), quaternions ``(x, y, z, w)`` body -> ECEF (Maxar),
            or empty.
        line_t0, line_dt: time (s) of GDAL line ``l`` is ``line_t0 + l line_dt``; ``line_t0``
            NaN when the metadata only gives the line period ``line_dt`` (or nothing).
        focal_px, y0_px: camera focal length and principal point (GDAL sample), NaN if absent.
        x0_px: along-track offset of the detector line (px), NaN if absent.
        camera_quat: camera -> body quaternion ``(x, y, z, w)`` (Maxar), identity otherwise.
        detector: Maxar detector mounting (``origin_x_mm``, ``origin_y_mm``, ``pitch_mm``,
            ``pd_mm``), empty otherwise.
        satellite: satellite id.
        notes: remarks (time scale, assumptions).
    """

    source: str
    kind: str
    epoch_utc: str
    eph_t: np.ndarray
    eph_pos: np.ndarray
    eph_vel: np.ndarray
    att_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    att_quat: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    line_t0: float = math.nan
    line_dt: float = math.nan
    focal_px: float = math.nan
    y0_px: float = math.nan
    x0_px: float = math.nan
    camera_quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    detector: dict[str, float] = field(default_factory=dict)
    satellite: str = ""
    notes: tuple[str, ...] = ()

    @property
    def has_line_time(self) -> bool:
        """True when the time of every line is given (not only the line period)."""
        return math.isfinite(self.line_t0) and math.isfinite(self.line_dt)

    def position_at(self, t: np.ndarray) -> np.ndarray:
        """Ephemeris position (n, 3) ECEF m at times ``t`` (s): cubic Hermite interpolation."""
        from scipy.interpolate import CubicHermiteSpline

        spline = CubicHermiteSpline(self.eph_t, self.eph_pos, self.eph_vel, axis=0)
        return spline(np.asarray(t, float))

    def velocity_at(self, t: np.ndarray) -> np.ndarray:
        """Ephemeris velocity (n, 3) m/s at times ``t``."""
        from scipy.interpolate import CubicHermiteSpline

        spline = CubicHermiteSpline(self.eph_t, self.eph_pos, self.eph_vel, axis=0)
        return spline.derivative()(np.asarray(t, float))

    def body_to_ecef(self, t: np.ndarray):
        """Attitude (scipy ``Rotation``, body -> ECEF) at times ``t`` (Slerp); InputError
        without attitude data."""
        from scipy.spatial.transform import Rotation, Slerp

        if self.att_t.size < 2:
            raise InputError(f"{self.source}: no attitude quaternions in the metadata.")
        slerp = Slerp(self.att_t, Rotation.from_quat(self.att_quat))
        return slerp(np.clip(np.asarray(t, float), self.att_t[0], self.att_t[-1]))


# ------------------------------------------------------------------------------------------------
# readers
# ------------------------------------------------------------------------------------------------
def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _iso_to_datetime64(s: str) -> np.datetime64:
    s = s.strip().rstrip("Z")
    return np.datetime64(s, "ns")


def _seconds(times: list[np.datetime64], epoch: np.datetime64) -> np.ndarray:
    return np.array([(t - epoch) / np.timedelta64(1, "ns") for t in times], float) * 1e-9


def _find_text(root: ET.Element, name: str) -> str | None:
    for el in root.iter():
        if _local(el.tag) == name and el.text and el.text.strip():
            return el.text.strip()
    return None


def _float(root: ET.Element, name: str) -> float:
    txt = _find_text(root, name)
    try:
        return float(txt) if txt is not None else math.nan
    except ValueError:
        return math.nan


def _consistent_velocities(t: np.ndarray, pos: np.ndarray, vel: np.ndarray
                           ) -> tuple[np.ndarray, str]:
    """Velocities for the Hermite interpolation: the vendor's when they are the time derivative
    of the positions (within 1 m/s of a cubic spline's), else the spline's (PHR system DIMAP
    lists inertial velocities beside ECEF positions: ~450 m/s apart)."""
    from scipy.interpolate import CubicSpline

    if t.size < 4:
        return vel, ""
    dv = CubicSpline(t, pos, axis=0)(t, 1)
    if not np.all(np.isfinite(vel)):
        return dv, "velocities from a cubic spline of the positions (none in the file)"
    gap = float(np.max(np.linalg.norm(dv - vel, axis=1)))
    if gap > 1.0:
        return dv, (f"vendor velocities differ from the derivative of the positions by up to "
                    f"{gap:.0f} m/s (not ECEF velocities): positions interpolated by a cubic "
                    "spline")
    return vel, ""


def _read_maxar(root: ET.Element, path: str, light: bool = False) -> VendorMetadata:
    eph = next(el for el in root.iter() if _local(el.tag) == "EPH")
    start = _iso_to_datetime64(_find_text(eph, "STARTTIME") or "")
    step = _float(eph, "TIMEINTERVAL")
    rows = [np.array(el.text.split(), float) for el in eph.iter()
            if _local(el.tag) == "EPHEMLIST" and el.text]
    if not rows or not math.isfinite(step):
        raise InputError(f"{path}: Maxar XML without a usable EPH block.")
    e = np.vstack(rows)
    eph_t = (e[:, 0] - 1.0) * step
    notes = []
    vel, note = (e[:, 4:7], "") if light else _consistent_velocities(eph_t, e[:, 1:4],
                                                                      e[:, 4:7])
    if note:
        notes.append(note)
    att_t = np.zeros(0)
    att_q = np.zeros((0, 4))
    att = next((el for el in root.iter() if _local(el.tag) == "ATT"), None)
    if att is not None:
        a_start = _iso_to_datetime64(_find_text(att, "STARTTIME") or "")
        a_step = _float(att, "TIMEINTERVAL")
        arows = [np.array(el.text.split(), float) for el in att.iter()
                 if _local(el.tag) == "ATTLIST" and el.text]
        if arows and math.isfinite(a_step):
            a = np.vstack(arows)
            att_t = (a[:, 0] - 1.0) * a_step + _seconds([a_start], start)[0]
            att_q = a[:, 1:5] / np.linalg.norm(a[:, 1:5], axis=1, keepdims=True)
    imd = next((el for el in root.iter() if _local(el.tag) == "IMD"), root)
    first = _find_text(imd, "FIRSTLINETIME")
    rate = _float(imd, "AVGLINERATE")
    line_t0 = line_dt = math.nan
    tlc_time = _find_text(imd, "TLCTIME")
    tlc = [np.array(el.text.split(), float) for el in imd.iter()
           if _local(el.tag) == "TLCLIST" and el.text]
    if tlc_time and len(tlc) >= 2:
        # time-line correspondences (row, s after TLCTIME): reverse scans have dt < 0
        tl = np.vstack(tlc)
        slope, icpt = np.polyfit(tl[:, 0], tl[:, 1], 1)
        dev = float(np.max(np.abs(np.polyval([slope, icpt], tl[:, 0]) - tl[:, 1])))
        if dev > 1e-6:
            notes.append(f"TLC list not linear ({dev:.2e} s): its linear fit is used")
        line_dt = float(slope)
        line_t0 = _seconds([_iso_to_datetime64(tlc_time)], start)[0] + icpt - 0.5 * line_dt
    elif first and math.isfinite(rate) and rate > 0:
        line_dt = 1.0 / rate
        # row i (GDAL line i + 0.5) at FIRSTLINETIME + i / rate
        line_t0 = _seconds([_iso_to_datetime64(first)], start)[0] - 0.5 * line_dt
    geo = next((el for el in root.iter() if _local(el.tag) == "GEO"), None)
    focal = y0 = x0 = math.nan
    det: dict[str, float] = {}
    cam_q = (0.0, 0.0, 0.0, 1.0)
    if geo is not None:
        pd_mm = _float(geo, "PD")
        pitch = _float(geo, "DETPITCH")
        ox, oy = _float(geo, "DETORIGINX"), _float(geo, "DETORIGINY")
        n_arrays = sum(1 for el in geo.iter() if _local(el.tag) == "DETECTOR_ARRAY")
        if math.isfinite(pd_mm) and math.isfinite(pitch) and pitch > 0:
            focal = pd_mm / pitch
            y0 = oy / pitch + 0.5
            x0 = ox / pitch
            det = {"origin_x_mm": ox, "origin_y_mm": oy, "pitch_mm": pitch, "pd_mm": pd_mm}
        if n_arrays > 1:
            notes.append(f"{n_arrays} detector arrays: only the first one is used")
        q = [_float(geo, k) for k in ("QCS1", "QCS2", "QCS3", "QCS4")]
        if all(math.isfinite(v) for v in q):
            cam_q = tuple(float(v) for v in np.asarray(q) / np.linalg.norm(q))  # type: ignore
    return VendorMetadata(
        source=path, kind="maxar-xml", epoch_utc=str(start) + "Z", eph_t=eph_t,
        eph_pos=e[:, 1:4], eph_vel=vel, att_t=att_t, att_quat=att_q, line_t0=line_t0,
        line_dt=line_dt, focal_px=focal, y0_px=y0, x0_px=x0, camera_quat=cam_q, detector=det,
        satellite=_find_text(root, "SATID") or "", notes=tuple(notes))


_UNIT = {"cm": 1e-2, "mm": 1e-3, "m": 1.0, "dm": 1e-1, "km": 1e3, "mm/s": 1e-3, "cm/s": 1e-2,
         "m/s": 1.0, "dm/s": 1e-1}


def _vec(el: ET.Element) -> list[float]:
    scale = _UNIT.get((el.attrib.get("unit") or "m").strip().lower(), 1.0)
    return [float(v) * scale for v in el.text.split()]


def _dimap_point(pt: ET.Element) -> tuple[str, list[float], list[float], bool] | None:
    """(time, position m, velocity m/s, time in TAI) of one ephemeris point, or None."""
    kids = {_local(c.tag): c for c in pt}
    nan3 = [math.nan] * 3
    if "LOCATION_XYZ" in kids and "TIME" in kids:
        v = _vec(kids["VELOCITY_XYZ"]) if "VELOCITY_XYZ" in kids else nan3
        return kids["TIME"].text, _vec(kids["LOCATION_XYZ"]), v, False
    if "LOCATION_VALUES" in kids and ("TAI_TIME" in kids or "UTC_TIME" in kids):
        v = _vec(kids["VELOCITY_VALUES"]) if "VELOCITY_VALUES" in kids else nan3
        if "UTC_TIME" in kids:
            return kids["UTC_TIME"].text, _vec(kids["LOCATION_VALUES"]), v, False
        return kids["TAI_TIME"].text, _vec(kids["LOCATION_VALUES"]), v, True
    if "Location" in kids and "TIME" in kids:
        loc = {_local(c.tag): float(c.text) for c in kids["Location"]}
        v = nan3
        if "Velocity" in kids:
            vv = {_local(c.tag): float(c.text) for c in kids["Velocity"]}
            v = [vv["X"], vv["Y"], vv["Z"]]
        return kids["TIME"].text, [loc["X"], loc["Y"], loc["Z"]], v, False
    return None


def _read_dimap(root: ET.Element, path: str, light: bool = False) -> VendorMetadata:
    # the longest list of ephemeris points (ECEF, |position| > 6000 km) among the point lists;
    # UTC-stamped lists preferred to TAI ones
    lists: list[tuple[int, bool, list]] = []
    for parent in root.iter():
        pts = [_dimap_point(c) for c in parent if _local(c.tag) in ("Point", "Doris_Point")]
        pts = [q for q in pts if q is not None and 6.0e6 < np.linalg.norm(q[1]) < 5.0e7]
        if len(pts) >= 4:
            tai_l = any(q[3] for q in pts)
            lists.append((len(pts) - (10 ** 6 if tai_l else 0), tai_l, pts))
    times: list[np.datetime64] = []
    pos: list[list[float]] = []
    vel: list[list[float]] = []
    tai = False
    if lists:
        _, tai, pts = max(lists, key=lambda x: x[0])
        for t, p, v, _ in pts:
            times.append(_iso_to_datetime64(t))
            pos.append(p)
            vel.append(v)
    if len(times) < 4:
        raise InputError(f"{path}: DIMAP file without an ephemeris (Point list).")
    order = np.argsort(np.array(times))
    times = [times[i] for i in order]
    # drop duplicated time stamps
    keep = [0] + [i for i in range(1, len(times)) if times[i] > times[i - 1]]
    times = [times[i] for i in keep]
    p_arr = np.asarray(pos, float)[order][keep]
    v_arr = np.asarray(vel, float)[order][keep]
    notes = []
    if tai:
        # ephemeris stamped in TAI: shift to UTC
        shift = np.timedelta64(int(TAI_MINUS_UTC_2017 * 1e9), "ns")
        times = [t - shift for t in times]
        notes.append(f"ephemeris times converted from TAI (TAI - UTC = {TAI_MINUS_UTC_2017} s)")
    epoch = times[0]
    eph_t = _seconds(times, epoch)
    v_arr, note = (v_arr, "") if light else _consistent_velocities(eph_t, p_arr, v_arr)
    if note:
        notes.append(note)
    period = math.nan
    for el in root.iter():
        nm = _local(el.tag)
        if nm in ("LINE_PERIOD", "PA_LINE_PERIOD") and el.text:
            unit = (el.attrib.get("unit") or "").lower()
            val = float(el.text)
            period = val * {"microsecond": 1e-6, "ms": 1e-3, "s": 1.0}.get(
                unit, 1e-3 if nm == "PA_LINE_PERIOD" else 1.0)
            break
    line_t0 = math.nan
    c_time = _find_text(root, "SCENE_CENTER_TIME")
    c_line = _float(root, "SCENE_CENTER_LINE")
    if c_time and math.isfinite(c_line) and math.isfinite(period):
        # SPOT 1-5: 1-based line numbers (line k centre at GDAL k - 0.5)
        line_t0 = _seconds([_iso_to_datetime64(c_time)], epoch)[0] - (c_line - 0.5) * period
    sat = _find_text(root, "MISSION") or _find_text(root, "MISSION_INDEX") or ""
    return VendorMetadata(
        source=path, kind="dimap", epoch_utc=str(epoch) + "Z", eph_t=eph_t, eph_pos=p_arr,
        eph_vel=v_arr, line_t0=line_t0, line_dt=period, satellite=sat, notes=tuple(notes))


def read_vendor_metadata(path: str | os.PathLike[str], *, light: bool = False
                         ) -> VendorMetadata:
    """Read a Maxar/DigitalGlobe XML or a CNES DIMAP file with an ephemeris.

    ``light``: skip the check of the listed velocities against the positions (enough for the
    line time).

    Raises:
        InputError: unreadable file, or no ephemeris in it.
    """
    path = os.fspath(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"{path}: cannot read the vendor metadata XML ({exc}).") from exc
    names = {_local(el.tag) for el in root.iter()}
    if "EPH" in names and "EPHEMLIST" in names:
        return _read_maxar(root, path, light)
    if names & {"Point", "Doris_Point"}:
        return _read_dimap(root, path, light)
    raise InputError(f"{path}: no ephemeris found (neither a Maxar XML with EPH nor a DIMAP "
                     "file with an ephemeris Point list).")


def find_vendor_metadata(rpc_source: str | None) -> str | None:
    """The metadata file with an ephemeris belonging to an RPC file, or None.

    Tried in order: the RPC file itself (Maxar XML, PHR system DIMAP), the DIMAP companion of a
    DIMAP RPC (``RPC_<id>.XML`` -> ``DIM_<id>.XML``), ``METADATA.DIM`` / ``*_METADATA.DIM`` next
    to it.
    """
    if not rpc_source or not os.path.isfile(rpc_source):
        return None
    folder, base = os.path.split(rpc_source)
    cands = [rpc_source]
    if base.upper().startswith("RPC_"):
        cands.append(os.path.join(folder, "DIM_" + base[4:]))
    stem = os.path.splitext(base)[0]
    stem = re.sub(r"_RPC$", "", stem, flags=re.I)
    cands += [os.path.join(folder, "METADATA.DIM"), os.path.join(folder, stem + "_METADATA.DIM")]
    try:
        cands += [os.path.join(folder, f) for f in sorted(os.listdir(folder))
                  if f.upper().endswith("_METADATA.DIM")]
    except OSError:
        pass
    for c in cands:
        if not os.path.isfile(c) or os.path.getsize(c) > 64 << 20:
            continue
        if not c.lower().endswith((".xml", ".dim")):
            continue
        try:
            with open(c, "rb") as fh:
                head = fh.read(1 << 20)
        except OSError:
            continue
        if b"<EPHEMLIST>" in head or b"<EPH>" in head or re.search(
                rb"<(Doris_Point|Point)>", head) or b"<Ephemeris>" in head:
            return c
    return None


# ------------------------------------------------------------------------------------------------
# comparison
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VendorComparison:
    """EGSM vs vendor metadata (units in the names; NaN where not available)."""

    source: str
    kind: str
    f_vendor_px: float
    f_egsm_px: float
    f_diff_ppm: float
    y0_vendor_px: float
    y0_egsm_px: float
    y0_diff_px: float
    timing: str
    line_dt_vendor_s: float
    line_dt_used_s: float
    position_rms_m: float
    position_mean_aca_m: tuple[float, float, float]
    position_rms_aca_m: tuple[float, float, float]
    position_max_m: float
    attitude_rms_arcsec: tuple[float, float, float]
    attitude_mean_arcsec: tuple[float, float, float]
    vendor_vs_rpc_m: float
    n_lines: int
    lines: list[float] = field(default_factory=list)
    d_position_aca_m: list[list[float]] = field(default_factory=list)
    d_attitude_arcsec: list[list[float]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (NaN -> None)."""
        def clean(v):
            if isinstance(v, float):
                return v if math.isfinite(v) else None
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            return v
        return {k: clean(v) for k, v in asdict(self).items()}


def _nearest_times(meta: VendorMetadata, xyz: np.ndarray, t_guess: np.ndarray) -> np.ndarray:
    """Times of the vendor orbit points nearest to ``xyz`` (Newton on the along-track
    component)."""
    # start: the nearest ephemeris sample, then Newton steps
    dist = np.linalg.norm(xyz[:, None, :] - meta.eph_pos[None, :, :], axis=2)
    t = meta.eph_t[np.argmin(dist, axis=1)].astype(float)
    for _ in range(12):
        p = meta.position_at(t)
        v = meta.velocity_at(t)
        step = np.einsum("ij,ij->i", xyz - p, v) / np.einsum("ij,ij->i", v, v)
        t = np.clip(t + step, meta.eph_t[0], meta.eph_t[-1])
        if np.max(np.abs(step)) < 1e-9:
            break
    return t


def _vendor_los(meta: VendorMetadata, samples: np.ndarray, t: np.ndarray,
                conv: tuple[int, int, bool]) -> np.ndarray:
    """Vendor ECEF unit lines of sight (n_t, n_s, 3) of GDAL samples at times ``t`` under a
    sign convention ``(sx, sy, inverse)``."""
    from scipy.spatial.transform import Rotation

    d = meta.detector
    sx, sy, inv = conv
    c = samples - 0.5  # detector index (0-based centre)
    v = np.stack([np.full_like(c, sx * d["origin_x_mm"]),
                  sy * (d["origin_y_mm"] - c * d["pitch_mm"]),
                  np.full_like(c, d["pd_mm"])], axis=1)
    v = Rotation.from_quat(meta.camera_quat).apply(v)
    rot = meta.body_to_ecef(t)
    if inv:
        rot = rot.inv()
    out = np.stack([rot.apply(np.broadcast_to(vi, (t.size, 3))) for vi in v], axis=1)
    return out / np.linalg.norm(out, axis=2, keepdims=True)


def compare_with_vendor(
    model, meta: VendorMetadata, rpc_model=None, *, n_lines: int = 101, n_samples: int = 21
) -> VendorComparison:
    """Compare an :class:`~egsm.core.egsm.model.EgsmModel` with vendor metadata (module doc).

    ``rpc_model`` (optional) is used to choose the Maxar camera sign conventions (and reported
    as the vendor-model vs RPC ground distance).
    """
    from ..geodesy import geodetic_to_ecef
    from ..sensor.pushbroom import ray_height_intersection

    notes = list(meta.notes)
    height = float(model.height)
    lines = np.linspace(0.5, height - 0.5, n_lines)
    pos = model.position(lines)
    ro = model.orbital_rotation(lines)
    if meta.has_line_time:
        t = meta.line_t0 + lines * meta.line_dt
        timing = "vendor line time"
        dt_used = meta.line_dt
    else:
        t_mid = 0.5 * (meta.eph_t[0] + meta.eph_t[-1])
        t_n = _nearest_times(meta, pos, np.full(lines.size, t_mid))
        a = np.polyfit(lines, t_n, 1)
        t = np.polyval(a, lines)
        dt_used = float(a[0])
        timing = "fitted to the nearest vendor orbit points (no line time in the metadata)"
    inside = (t >= meta.eph_t[0]) & (t <= meta.eph_t[-1])
    if np.count_nonzero(inside) < 3:
        raise InputError(f"{meta.source}: the image lines fall outside the ephemeris time span.")
    if not np.all(inside):
        notes.append(f"{int(np.count_nonzero(~inside))} lines outside the ephemeris span left "
                     "out")
    lines, t, pos, ro = lines[inside], t[inside], pos[inside], ro[inside]
    d = meta.position_at(t) - pos
    aca = np.einsum("nij,nj->ni", ro, d)
    att_rms = att_mean = (math.nan, math.nan, math.nan)
    d_att: list[list[float]] = []
    vendor_rpc = math.nan
    if meta.att_t.size >= 2 and meta.detector:
        samples = np.linspace(0.5, model.width - 0.5, n_samples)
        convs = [(sx, sy, inv) for sx in (1, -1) for sy in (1, -1) for inv in (False, True)]
        best = None
        if rpc_model is not None:
            h0 = float(np.mean(rpc_model.height_range))
            lk = lines[:: max(1, lines.size // 11)]
            tk = meta.line_t0 + lk * meta.line_dt if meta.has_line_time else np.interp(
                lk, lines, t)
            ss, ll = np.meshgrid(samples, lk)
            lon, lat = rpc_model.localize(ss.ravel(), ll.ravel(), np.full(ss.size, h0))
            g = np.stack(geodetic_to_ecef(lon, lat, np.full(ss.size, h0)), axis=1)
            o = np.repeat(meta.position_at(tk), samples.size, axis=0)
            for cv in convs:
                los = _vendor_los(meta, samples, tk, cv).reshape(-1, 3)
                _, p = ray_height_intersection(o, los, np.full(o.shape[0], h0))
                e2 = np.sum((p - g) ** 2, axis=1)
                if not np.any(np.isfinite(e2)):
                    continue
                err = float(np.sqrt(np.nanmean(e2)))
                if math.isfinite(err) and (best is None or err < best[0]):
                    best = (err, cv)
        if best is not None:
            vendor_rpc, conv = best
            if vendor_rpc > 1e3:
                notes.append(f"the vendor camera model misses the RPC by {vendor_rpc:.0f} m: "
                             "attitude not compared")
            else:
                los_v = _vendor_los(meta, samples, t, conv)
                _, los_e = model.lines_of_sight(np.tile(samples, lines.size),
                                                np.repeat(lines, samples.size))
                los_e = los_e.reshape(lines.size, samples.size, 3)
                # Kabsch per line: rotation R with R los_e ~ los_v, as a rotation vector
                h = np.einsum("lsi,lsj->lij", los_v, los_e)
                u, _, vt = np.linalg.svd(h)
                dm = np.ones((lines.size, 3))
                dm[:, 2] = np.sign(np.linalg.det(u @ vt))
                r = np.einsum("lij,lj,ljk->lik", u, dm, vt)
                from scipy.spatial.transform import Rotation
                rv = Rotation.from_matrix(r).as_rotvec()  # ECEF axes
                rv_o = np.einsum("nij,nj->ni", ro, rv)  # about the orbital axes
                arc = np.degrees(rv_o) * 3600.0
                att_rms = tuple(float(v) for v in np.sqrt(np.mean(arc ** 2, axis=0)))
                att_mean = tuple(float(v) for v in np.mean(arc, axis=0))
                d_att = arc.tolist()
    f_v, y0_v = meta.focal_px, meta.y0_px
    f_e, y0_e = float(model.focal_length), float(model.principal_point[1])
    return VendorComparison(
        source=meta.source, kind=meta.kind, f_vendor_px=f_v, f_egsm_px=f_e,
        f_diff_ppm=(f_e - f_v) / f_v * 1e6 if math.isfinite(f_v) else math.nan,
        y0_vendor_px=y0_v, y0_egsm_px=y0_e,
        y0_diff_px=y0_e - y0_v if math.isfinite(y0_v) else math.nan,
        timing=timing, line_dt_vendor_s=meta.line_dt, line_dt_used_s=dt_used,
        position_rms_m=float(np.sqrt(np.mean(np.sum(d * d, axis=1)))),
        position_mean_aca_m=tuple(float(v) for v in aca.mean(axis=0)),
        position_rms_aca_m=tuple(float(v) for v in np.sqrt(np.mean(aca ** 2, axis=0))),
        position_max_m=float(np.max(np.linalg.norm(d, axis=1))),
        attitude_rms_arcsec=att_rms, attitude_mean_arcsec=att_mean,
        vendor_vs_rpc_m=vendor_rpc, n_lines=int(lines.size), lines=lines.tolist(),
        d_position_aca_m=aca.tolist(), d_attitude_arcsec=d_att, notes=notes)


def vendor_time(rpc_model) -> tuple[float, float, str, str]:
    """``(t0, dt, epoch_utc, source)`` of the RPC's image lines from its vendor metadata
    (``t(l) = t0 + l dt`` s since ``epoch_utc``); NaNs and ``""`` when no metadata with a line
    time is found."""
    path = find_vendor_metadata(getattr(rpc_model, "source", None))
    if path is None:
        return math.nan, math.nan, "", ""
    try:
        meta = read_vendor_metadata(path, light=True)
    except InputError:
        return math.nan, math.nan, "", ""
    if not meta.has_line_time:
        return math.nan, math.nan, "", ""
    return float(meta.line_t0), float(meta.line_dt), meta.epoch_utc, path
