"""Equivalent geometric sensor models (seed Section IV): model, recovery, evaluation, I/O."""

from .diagnostics import Diagnostics, rpc_diagnostics
from .evaluate import FitStats, evaluate_egsm
from .io import load_sensor_model
from .model import JSON_FORMAT, EgsmModel, PeriodicTerm, from_pushbroom
from .recover import recover_egsm
from .vendor_meta import (
    VendorComparison,
    VendorMetadata,
    compare_with_vendor,
    find_vendor_metadata,
    read_vendor_metadata,
)

__all__ = ["EgsmModel", "PeriodicTerm", "from_pushbroom", "load_sensor_model", "JSON_FORMAT",
           "recover_egsm", "rpc_diagnostics", "Diagnostics", "evaluate_egsm", "FitStats",
           "write_recovery_report", "VendorMetadata", "VendorComparison",
           "read_vendor_metadata", "find_vendor_metadata", "compare_with_vendor"]


def __getattr__(name: str):  # the report pulls matplotlib: import on first use
    if name == "write_recovery_report":
        from .report import write_recovery_report

        return write_recovery_report
    raise AttributeError(name)
