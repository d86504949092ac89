"""Which images to match: overlap of the RPC footprints and viewing geometry.

Each image's footprint is its boundary localized at the reference height (the mean height of the
scene: DEM mean or the RPC height offsets, :func:`egsm.core.footprint.rpc_footprint`). Two images
form a pair when the overlap of their footprints is at least ``min_overlap`` of the smaller one
(OGR polygon intersection in degrees: a ratio, so the lon/lat metric does not matter at one
latitude) and the convergence angle of their lines of sight at the image centres is at most
``max_convergence_deg`` (area matching degrades for very different views). The convergence angle
comes from the incidence and azimuth of each view (``Footprint.incidence_deg``/``azimuth_deg``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from osgeo import ogr

from ..errors import InputError
from ..footprint import Footprint, rpc_footprint
from .images import ImageEntry


@dataclass(frozen=True)
class ImagePair:
    """A pair to match: indices into the image list, overlap fraction (of the smaller
    footprint, 0..1) and convergence angle of the two lines of sight (degrees)."""

    i: int
    j: int
    overlap: float
    convergence_deg: float


def _polygon(fp: Footprint) -> ogr.Geometry:
    ring = ogr.Geometry(ogr.wkbLinearRing)
    for x, y in zip(fp.lon, fp.lat, strict=True):
        ring.AddPoint_2D(float(x), float(y))
    poly = ogr.Geometry(ogr.wkbPolygon)
    poly.AddGeometry(ring)
    return poly if poly.IsValid() else poly.Buffer(0)


def _view_vector(fp: Footprint) -> np.ndarray:
    """Unit vector towards the satellite in the local east-north-up frame."""
    inc, az = math.radians(fp.incidence_deg), math.radians(fp.azimuth_deg)
    return np.array([math.sin(inc) * math.sin(az), math.sin(inc) * math.cos(az), math.cos(inc)])


def footprints(images: Sequence[ImageEntry], height: float) -> list[Footprint]:
    """Footprints of every image at ``height`` (ellipsoidal m)."""
    return [rpc_footprint(im.model, height=height) for im in images]


def overlap_polygon(fps: Sequence[Footprint]) -> ogr.Geometry:
    """Intersection of the footprints (OGR polygon, lon/lat degrees)."""
    geom = _polygon(fps[0])
    for fp in fps[1:]:
        geom = geom.Intersection(_polygon(fp))
    return geom


def select_pairs(
    images: Sequence[ImageEntry],
    height: float,
    *,
    min_overlap: float,
    max_convergence_deg: float,
    pairs: Sequence[tuple[str, str]] | None = None,
) -> list[ImagePair]:
    """Image pairs to match (module docstring); ``pairs`` (image ids) restricts the choice.

    Raises:
        InputError: an unknown id in ``pairs``, or no pair overlaps.
    """
    fps = footprints(images, height)
    polys = [_polygon(fp) for fp in fps]
    views = [_view_vector(fp) for fp in fps]
    ids = [im.image_id for im in images]
    if pairs is not None:
        wanted = []
        for a, b in pairs:
            for x in (a, b):
                if x not in ids:
                    raise InputError(f"pairs: unknown image id {x!r}; images: {ids}.")
            i, j = sorted((ids.index(a), ids.index(b)))
            if i == j:
                raise InputError(f"pairs: ({a!r}, {b!r}) pairs an image with itself.")
            wanted.append((i, j))
        candidates = sorted(set(wanted))
    else:
        candidates = [(i, j) for i in range(len(images)) for j in range(i + 1, len(images))]
    out = []
    for i, j in candidates:
        inter = polys[i].Intersection(polys[j])
        a_min = min(polys[i].GetArea(), polys[j].GetArea())
        frac = inter.GetArea() / a_min if (inter is not None and a_min > 0) else 0.0
        conv = math.degrees(math.acos(float(np.clip(views[i] @ views[j], -1.0, 1.0))))
        if pairs is None and (frac < min_overlap or conv > max_convergence_deg):
            continue
        if frac <= 0.0:
            continue
        out.append(ImagePair(i, j, float(frac), float(conv)))
    if not out:
        raise InputError(
            f"no image pair overlaps by at least {min_overlap:.0%} with a convergence angle of at "
            f"most {max_convergence_deg:.0f} deg (images: {ids}); check the RPCs/height or "
            "lower min_overlap.")
    return out
