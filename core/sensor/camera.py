"""Linear-array (push-broom) camera: focal length, principal point and CCD segment deformation.

Shared by the simulator (true and nominal cameras), the recovered EGSM and the block
adjustment (whose per-CCD-segment additional parameters, the paper's eq. (8), are the segment
polynomials below).

Camera frame (the paper's eq. (1), everything in pixels)
    ``x`` along track (flight direction), ``y`` along the CCD line (the sample increases along
    ``+y``), ``z`` up, away from the ground (the camera looks along ``-z``). An image point is the
    vector ``(x, y, -f)`` on the (virtual, non-inverting) image plane at ``z = -f`` in front of the
    projection centre; a ground point ``P`` is imaged where ``(x, y, -f) = lambda * R (P - C)``,
    ``lambda > 0``.

Where detector ``s`` looks
    ``s`` is the GDAL sample coordinate (continuous; the centre of detector ``j`` is at
    ``s = j + 0.5``). The ideal detector at ``s`` sits at ``(x, y) = (-x0, s - y0)``; the real one
    at ``(-x0 + dx(s), s - y0 + dy(s))``: ``dx`` (across the CCD = along track) and ``dy`` (along
    the CCD) are the **segment deformation**, in pixels, a small shift of where detector ``s``
    images. The line of sight of detector ``s`` in the camera frame is therefore
    ``u(s) = (-x0 + dx(s), s - y0 + dy(s), -f)``. Each CCD segment ``k`` covers
    ``[first_k, last_k)`` in ``s`` and has its own quadratic deformation in the normalised
    coordinate ``q = (s - mid_k) / half_k`` (``mid_k``, ``half_k`` = centre and half length of the
    segment, so the coefficients are pixels at the segment end)::

        dx(s) = ax0 + ax1 q + ax2 q^2     (offset, rotation of the segment, bending)
        dy(s) = ay0 + ay1 q + ay2 q^2     (offset, scale error, bending)

    A nominal camera (``deformed=False`` / :meth:`Camera.nominal`) has ``dx = dy = 0``.

Ground -> sample
    A ground direction with image-plane coordinate ``y_img`` (``y`` of ``lambda R (P - C)`` on the
    plane ``z = -f``) is seen by the detector ``s`` with ``s - y0 + dy(s) = y_img``. Segments may
    leave gaps or overlaps of a fraction of a pixel at their joints; there the first segment (in
    ``s``) whose solution lies inside its own interval wins, and in a gap the nearest segment
    (extrapolated) is used. Outside ``[0, width)`` the end segments are extrapolated.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np


@dataclass(frozen=True)
class CCDSegment:
    """One CCD segment: detectors ``first <= s < last`` (GDAL sample px) and their deformation.

    ``dx``, ``dy``: quadratic coefficients (px) in ``q = (s - mid) / half`` (see module doc).
    """

    first: float
    last: float
    dx: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def mid(self) -> float:
        """Centre of the segment, GDAL sample px."""
        return 0.5 * (self.first + self.last)

    @property
    def half(self) -> float:
        """Half length of the segment, px."""
        return 0.5 * (self.last - self.first)

    def deformation(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dx, dy) px of this segment's polynomial at samples ``s`` (extrapolated outside)."""
        q = (np.asarray(s, float) - self.mid) / self.half
        dx = self.dx[0] + q * (self.dx[1] + q * self.dx[2])
        dy = self.dy[0] + q * (self.dy[1] + q * self.dy[2])
        return dx, dy

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters."""
        return {"first": self.first, "last": self.last, "dx_px": list(self.dx),
                "dy_px": list(self.dy)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CCDSegment:
        """Inverse of :meth:`to_dict`."""
        return cls(float(d["first"]), float(d["last"]),
                   tuple(float(v) for v in d["dx_px"]),  # type: ignore[arg-type]
                   tuple(float(v) for v in d["dy_px"]))  # type: ignore[arg-type]


@dataclass(frozen=True)
class Camera:
    """A push-broom camera (one physical sensor; images of one camera share it).

    Attributes:
        name: sensor name written to ``images.csv`` (e.g. ``"ZY3-NAD"``).
        focal_length: ``f``, pixels.
        width: number of detectors (image width, px).
        x0: principal point along track, px (the CCD sits at camera ``x = -x0``); usually 0.
        y0: principal point along the CCD, GDAL sample px (``s = y0`` looks along the optical axis
            in the (y, z) plane).
        mount: (roll, pitch, yaw) radians of the camera on the platform, ``R_mount =
            rotation_matrix(*mount)`` (see :mod:`.attitude`; pitch > 0 looks forward).
        segments: CCD segments in increasing ``s`` covering ``[0, width)``.
    """

    name: str
    focal_length: float
    width: int
    x0: float = 0.0
    y0: float | None = None
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)
    segments: tuple[CCDSegment, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.y0 is None:
            object.__setattr__(self, "y0", self.width / 2.0)
        if not self.segments:
            object.__setattr__(self, "segments", (CCDSegment(0.0, float(self.width)),))
        firsts = np.array([s.first for s in self.segments])
        if np.any(np.diff(firsts) <= 0):
            raise ValueError(f"camera {self.name}: segments must be sorted by their first sample")

    @property
    def principal_point(self) -> tuple[float, float]:
        """``(x0, y0)`` px: along-track offset and GDAL sample of the principal point."""
        return float(self.x0), float(self.y0)  # type: ignore[arg-type]

    @property
    def deformed(self) -> bool:
        """True when any segment has a non-zero deformation."""
        return any(any(s.dx) or any(s.dy) for s in self.segments)

    def nominal(self) -> Camera:
        """The same camera without CCD deformation (same segment layout)."""
        return replace(self, segments=tuple(
            CCDSegment(s.first, s.last) for s in self.segments
        ))

    # -- deformation ------------------------------------------------------------------------------
    def segment_index(self, s: np.ndarray) -> np.ndarray:
        """Index of the segment owning each sample ``s`` (end segments extended outward)."""
        firsts = np.array([seg.first for seg in self.segments])
        return np.clip(np.searchsorted(firsts, np.asarray(s, float), side="right") - 1,
                       0, len(self.segments) - 1)

    def deformation(
        self, s: np.ndarray, segment: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(dx, dy) px at GDAL samples ``s``: shift of where detector ``s`` images.

        ``segment``: optional segment index per sample (as returned by
        :meth:`sample_from_image_y`), default the segment owning ``s``.
        """
        s = np.asarray(s, float)
        dx = np.zeros(s.shape)
        dy = np.zeros(s.shape)
        if not self.deformed:
            return dx, dy
        idx = self.segment_index(s) if segment is None else np.asarray(segment)
        for k, seg in enumerate(self.segments):
            m = idx == k
            if np.any(m):
                dx[m], dy[m] = seg.deformation(s[m])
        return dx, dy

    def look_vectors(self, s: np.ndarray) -> np.ndarray:
        """Camera-frame lines of sight ``(-x0 + dx, s - y0 + dy, -f)`` (px, not unit); (n, 3)."""
        s = np.atleast_1d(np.asarray(s, float)).ravel()
        dx, dy = self.deformation(s)
        return np.stack([-self.x0 + dx, s - self.y0 + dy, np.full(s.shape, -self.focal_length)],
                        axis=1)

    def sample_from_image_y(self, y_img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GDAL sample ``s`` of the detector seeing image-plane coordinate ``y_img`` (px), and the
        index of its segment.

        Solves ``s - y0 + dy(s) = y_img`` per segment (fixed point; ``|dy'|`` << 1) and picks the
        owning segment as described in the module docstring. The segment index is returned
        because ``s`` may land a rounding error outside its segment at a joint.
        """
        y_img = np.asarray(y_img, float)
        s_ideal = y_img + self.y0
        if not self.deformed:
            return s_ideal, self.segment_index(s_ideal)
        if not any(any(seg.dy) for seg in self.segments):
            return s_ideal, self.segment_index(s_ideal)
        nseg = len(self.segments)
        cand = np.empty((nseg,) + s_ideal.shape)
        dist = np.empty_like(cand)
        for k, seg in enumerate(self.segments):
            s = s_ideal.copy()
            for _ in range(6):
                s = s_ideal - seg.deformation(s)[1]
            cand[k] = s
            lo = -np.inf if k == 0 else seg.first
            hi = np.inf if k == nseg - 1 else seg.last
            dist[k] = np.maximum(lo - s, 0.0) + np.maximum(s - hi, 0.0)
        inside = dist == 0.0
        first_inside = np.argmax(inside, axis=0)
        nearest = np.argmin(dist, axis=0)
        pick = np.where(inside.any(axis=0), first_inside, nearest)
        s_out = np.take_along_axis(cand, pick[None], axis=0)[0]
        # a solution a rounding error outside its own segment is put back inside it, so that the
        # sample alone identifies the segment again (image -> ground uses segment_index(s))
        d_out = np.take_along_axis(dist, pick[None], axis=0)[0]
        lo = np.array([seg.first for seg in self.segments])[pick]
        hi = np.nextafter(np.array([seg.last for seg in self.segments])[pick], -np.inf)
        near = (d_out > 0) & (d_out < 1e-6)
        s_out = np.where(near, np.clip(s_out, lo, hi), s_out)
        return s_out, pick

    # -- serialisation ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters (px, rad)."""
        return {
            "name": self.name,
            "focal_length_px": self.focal_length,
            "width_px": self.width,
            "x0_px": self.x0,
            "y0_px": self.y0,
            "mount_rad": list(self.mount),
            "mount_rotation": "R_mount = Rx(roll) @ Ry(pitch) @ Rz(yaw), platform -> camera",
            "deformation_model": (
                "dx, dy (px) = c0 + c1 q + c2 q^2, q = (s - mid)/half per segment; "
                "line of sight (-x0 + dx, s - y0 + dy, -f)"
            ),
            "segments": [s.to_dict() for s in self.segments],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Camera:
        """Inverse of :meth:`to_dict`."""
        return cls(
            name=str(d["name"]),
            focal_length=float(d["focal_length_px"]),
            width=int(d["width_px"]),
            x0=float(d["x0_px"]),
            y0=float(d["y0_px"]),
            mount=tuple(float(v) for v in d["mount_rad"]),  # type: ignore[arg-type]
            segments=tuple(CCDSegment.from_dict(s) for s in d["segments"]),
        )
