"""Equivalent geometric sensor models (seed Section IV): model, recovery, evaluation, I/O."""

from .io import load_sensor_model
from .model import JSON_FORMAT, EgsmModel, PeriodicTerm, from_pushbroom

__all__ = ["EgsmModel", "PeriodicTerm", "from_pushbroom", "load_sensor_model", "JSON_FORMAT"]
