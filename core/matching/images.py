"""Input images of the matcher: a block folder (exchange format) or a list of raster paths.

A block folder holds ``images.csv`` (``image_id,path,sensor``; ``path`` relative to the folder,
see :mod:`egsm.core.simulate.block`). A list of rasters gives the ids from the file names
(:func:`egsm.core.footprint.image_id_from_path`, made unique with a ``_2``, ``_3`` ... suffix).
Every raster must carry an RPC GDAL can read (GeoTIFF RPC tags, .RPB / _RPC.TXT sidecars, ...).

Grey values: the mean of all bands as float32 (a colour image matches on its luminance); pixels
outside the raster's GDAL mask (nodata) are flagged invalid.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from osgeo import gdal

from ..errors import InputError
from ..footprint import image_id_from_path
from ..rpc.model import RPCModel

#: Largest image read whole into memory (pixels); larger ones must be cropped first.
MAX_PIXELS = 400_000_000


@dataclass(frozen=True)
class ImageEntry:
    """One input image: id, raster path (absolute), sensor name and its RPC model."""

    image_id: str
    path: str
    sensor: str
    model: RPCModel

    @property
    def width(self) -> int:
        """Samples, px."""
        return int(self.model.raster_size()[0])

    @property
    def height(self) -> int:
        """Lines, px."""
        return int(self.model.raster_size()[1])


def _read_model(path: str) -> RPCModel:
    if not os.path.exists(path):
        raise InputError(f"image {path} not found; check the path (images.csv paths are relative "
                         "to the block folder).")
    model = RPCModel.read(path)
    if model.width is None or model.height is None:
        raise InputError(f"{path}: this is an RPC file without pixels; the matcher needs the "
                         "image raster carrying the RPC.")
    return model


def read_images_csv(block_dir: str) -> list[ImageEntry]:
    """The images of a block folder (``images.csv``), models read from the rasters."""
    path = os.path.join(block_dir, "images.csv")
    if not os.path.isfile(path):
        raise InputError(f"{block_dir}: no images.csv; give a block folder in the exchange format "
                         "or a list of image files.")
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or not {"image_id", "path"} <= set(rows[0]):
        raise InputError(f"{path}: needs the columns image_id,path[,sensor] and one row per image.")
    out = []
    seen: set[str] = set()
    for k, row in enumerate(rows, start=2):
        iid = (row.get("image_id") or "").strip()
        rel = (row.get("path") or "").strip()
        if not iid or not rel:
            raise InputError(f"{path} line {k}: empty image_id or path.")
        if iid in seen:
            raise InputError(f"{path} line {k}: duplicate image_id {iid!r}.")
        seen.add(iid)
        full = rel if os.path.isabs(rel) else os.path.normpath(os.path.join(block_dir, rel))
        model = _read_model(full)
        sensor = (row.get("sensor") or "").strip() or (model.sensor or "")
        out.append(ImageEntry(iid, os.path.abspath(full), sensor, model))
    return out


def images_from_paths(paths: Sequence[str | os.PathLike[str]]) -> list[ImageEntry]:
    """Entries of a list of rasters (ids from the file names, unique)."""
    out = []
    used: dict[str, int] = {}
    for p in paths:
        full = os.path.abspath(os.fspath(p))
        model = _read_model(full)
        base = image_id_from_path(full)
        n = used.get(base, 0) + 1
        used[base] = n
        iid = base if n == 1 else f"{base}_{n}"
        out.append(ImageEntry(iid, full, model.sensor or "", model))
    return out


def load_images(block_or_images: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]
                ) -> tuple[list[ImageEntry], str | None]:
    """(entries, block folder or None) from a block folder or a list of image paths."""
    if isinstance(block_or_images, (str, os.PathLike)):
        p = os.fspath(block_or_images)
        if os.path.isdir(p):
            return read_images_csv(p), os.path.abspath(p)
        return images_from_paths([p]), None
    paths = list(block_or_images)
    if not paths:
        raise InputError("no input images given.")
    return images_from_paths(paths), None


def read_pixels(entry: ImageEntry) -> tuple[np.ndarray, np.ndarray | None]:
    """(grey values float32 (rows, cols), valid mask or None when every pixel is valid)."""
    ds = gdal.Open(entry.path, gdal.GA_ReadOnly)
    if ds is None:
        raise InputError(f"cannot open {entry.path}: {gdal.GetLastErrorMsg()}")
    w, h, nb = ds.RasterXSize, ds.RasterYSize, ds.RasterCount
    if w * h > MAX_PIXELS:
        raise InputError(f"{entry.path}: {w} x {h} pixels is more than the {MAX_PIXELS:.0e} read "
                         "into memory; crop the images to the overlap first (gdal_translate "
                         "-srcwin keeps the RPC valid for the crop).")
    if nb < 1:
        raise InputError(f"{entry.path}: no raster band.")
    acc = np.zeros((h, w), np.float32)
    valid = None
    for b in range(1, nb + 1):
        band = ds.GetRasterBand(b)
        arr = band.ReadAsArray()
        if arr is None:
            raise InputError(f"{entry.path}: cannot read band {b}: {gdal.GetLastErrorMsg()}")
        acc += arr.astype(np.float32)
        if band.GetMaskFlags() != gdal.GMF_ALL_VALID:
            m = band.GetMaskBand().ReadAsArray() > 0
            valid = m if valid is None else valid & m
    acc /= np.float32(nb)
    return acc, valid
