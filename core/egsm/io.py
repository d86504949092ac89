"""Loading any sensor model file egsm writes or reads: EGSM JSON or an RPC file/image."""

from __future__ import annotations

import json
import os
from typing import Any

from ..errors import InputError
from .model import JSON_FORMAT, EgsmModel


def load_sensor_model(path: str | os.PathLike[str]) -> Any:
    """An :class:`EgsmModel` for an egsm model JSON, else an :class:`~egsm.core.RPCModel`.

    JSON files written by the block adjustment or the recovery (layout ``egsm-model/1``) give
    the model; any RPC source :meth:`RPCModel.read` accepts (raster with RPCs, ``_RPC.TXT``,
    ``.RPB``, DIMAP XML, ...) gives the RPC model. Raises :class:`InputError` /
    :class:`~egsm.core.errors.RPCFormatError` naming the file.
    """
    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError(f"{p}: file not found.")
    if p.lower().endswith(".json"):
        try:
            with open(p, encoding="utf-8") as fh:
                d = json.load(fh)
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"{p}: not a readable JSON file ({exc}).") from exc
        if isinstance(d, dict) and d.get("format") == JSON_FORMAT:
            return EgsmModel.from_dict(d)
        raise InputError(f"{p}: JSON without \"format\": \"{JSON_FORMAT}\"; give an egsm model "
                         "JSON (written by egsm:recoversensormodel / egsm:blockadjustment) or an "
                         "RPC file.")
    from ..rpc import RPCModel

    return RPCModel.read(p)
